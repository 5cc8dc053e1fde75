//! Every message that crosses a process boundary of the graph.
//!
//! Each is `#[repr(C)]`, [`ZeroCopySend`] with a stable type name that carries its version
//! (`aware.TaskEvent.v1`), free of heap memory (fixed capacities), and serde-serialisable for
//! the codec. Enumerations travel as `u8` codes and are checked on the way in
//! ([`MessageError`]): a process never trusts shared memory to hold a valid Rust enum.
//! Constructors zero-initialise every field, so unused capacity carries no stale bytes.

use aware_core::agent::{HumanOutput, RobotOutput};
use aware_core::belief::BeliefFilter;
use aware_core::rules::{Event, GatherKind, HumanAction, Screen, ScreenContent};
use aware_core::sa::{Assessment, MissingPiece};
use aware_core::task::{
    Actor, BoardLayout, Colour, Edge, EdgeId, StateId, TaskError, TaskGraph, TaskSpec,
};
use iceoryx2::prelude::ZeroCopySend;
pub use iceoryx2_bb_container::vector::{StaticVec, Vector};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The most states a task may have to travel in a message.
pub const MSG_MAX_STATES: usize = 128;
/// The most edges a task may have to travel in a message.
pub const MSG_MAX_EDGES: usize = 256;
/// Code for "no colour".
pub const NO_COLOUR: u8 = u8::MAX;
/// Code of [`ScreenMsg::turn`] for "nobody's turn" (the goal).
pub const NO_TURN: u8 = 2;

/// A field of a message that is out of range, or a message that cannot carry its content.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MessageError {
    #[error("{field} = {value} is out of range")]
    OutOfRange { field: &'static str, value: u64 },
    #[error("the task has {n} {what}; a message carries at most {max}")]
    TooLarge {
        what: &'static str,
        n: usize,
        max: usize,
    },
    #[error("the task in the message is invalid: {0}")]
    InvalidTask(#[from] TaskError),
}

/// An enumeration that travels as a `u8`: its code is its position in [`Code::ALL`], and
/// every code that comes in is checked ([`Code::from_code`]).
pub trait Code: Copy + PartialEq + 'static {
    /// Every value, in the order of their codes.
    const ALL: &'static [Self];

    /// The code of `self`.
    fn code(self) -> u8 {
        // Every value is in ALL (a test checks each type), so the fallback is never taken.
        Self::ALL
            .iter()
            .position(|v| *v == self)
            .map_or(u8::MAX, |i| i as u8)
    }

    /// The value of `code`, or [`MessageError::OutOfRange`] naming `field`.
    fn from_code(field: &'static str, code: u8) -> Result<Self, MessageError> {
        Self::ALL
            .get(usize::from(code))
            .copied()
            .ok_or(MessageError::OutOfRange {
                field,
                value: u64::from(code),
            })
    }
}

macro_rules! codes {
    ($($ty:ty = [$($value:expr),* $(,)?];)*) => {
        $(impl Code for $ty {
            const ALL: &'static [Self] = &[$($value),*];
        })*
    };
}

/// The kind of a [`TaskEventMsg`], in the order of [`Event`]'s variants.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    PreviewStart,
    PreviewEnd,
    HumanPress,
    Mistake,
    GatherStart,
    GatherDisplay,
    GatherEnd,
    RobotMotionStart,
    RobotPress,
    Transition,
    EpisodeEnd,
    Shown,
    Aborted,
}

impl EventKind {
    pub fn of(event: &Event) -> EventKind {
        match event {
            Event::PreviewStart => EventKind::PreviewStart,
            Event::PreviewEnd => EventKind::PreviewEnd,
            Event::HumanPress { .. } => EventKind::HumanPress,
            Event::Mistake { .. } => EventKind::Mistake,
            Event::GatherStart { .. } => EventKind::GatherStart,
            Event::GatherDisplay { .. } => EventKind::GatherDisplay,
            Event::GatherEnd { .. } => EventKind::GatherEnd,
            Event::RobotMotionStart { .. } => EventKind::RobotMotionStart,
            Event::RobotPress { .. } => EventKind::RobotPress,
            Event::Transition { .. } => EventKind::Transition,
            Event::EpisodeEnd { .. } => EventKind::EpisodeEnd,
            Event::Shown { .. } => EventKind::Shown,
            Event::Aborted { .. } => EventKind::Aborted,
        }
    }
}

/// What a [`ButtonMsg`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ButtonKind {
    /// A colour button was pressed.
    Press,
    /// A gathering button is now held.
    Hold,
    /// A gathering button was released.
    Release,
    /// The person left the board (its input ended): the session ends, the running episode
    /// is aborted.
    Leave,
}

/// What a [`RobotMotionMsg`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionKind {
    MotionStart,
    Press,
}

/// What a [`ControlMsg`] says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControlKind {
    /// The launcher: every process is ready, begin the session.
    Start,
    /// The task server: the last episode has ended.
    SessionEnd,
    /// The task server: the experimenter paused the session; no episode begins until it
    /// resumes (an episode under way runs to its end).
    Paused,
    /// The task server: the experimenter resumed the session.
    Resumed,
}

/// What an [`ExperimenterMsg`] asks or notes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExperimenterKind {
    /// Hold the session before its next episode.
    Pause,
    /// Go on.
    Resume,
    /// A mark in the record, with a note: "the participant sneezed".
    Mark,
}

codes! {
    Colour = [
        Colour::Red, Colour::Orange, Colour::Yellow, Colour::Green, Colour::LightBlue,
        Colour::DarkBlue, Colour::Purple, Colour::Rose, Colour::Brown,
    ];
    GatherKind = [GatherKind::Task, GatherKind::State, GatherKind::Robot];
    Actor = [Actor::Robot, Actor::Human];
    MissingPiece = [
        MissingPiece::None, MissingPiece::State, MissingPiece::Task, MissingPiece::Robot,
    ];
    ScreenContent = [
        ScreenContent::Blank, ScreenContent::Task, ScreenContent::State, ScreenContent::Robot,
    ];
    EventKind = [
        EventKind::PreviewStart, EventKind::PreviewEnd, EventKind::HumanPress,
        EventKind::Mistake, EventKind::GatherStart, EventKind::GatherDisplay,
        EventKind::GatherEnd, EventKind::RobotMotionStart, EventKind::RobotPress,
        EventKind::Transition, EventKind::EpisodeEnd, EventKind::Shown, EventKind::Aborted,
    ];
    ButtonKind = [ButtonKind::Press, ButtonKind::Hold, ButtonKind::Release, ButtonKind::Leave];
    MotionKind = [MotionKind::MotionStart, MotionKind::Press];
    ControlKind = [
        ControlKind::Start, ControlKind::SessionEnd, ControlKind::Paused, ControlKind::Resumed,
    ];
    ExperimenterKind = [ExperimenterKind::Pause, ExperimenterKind::Resume, ExperimenterKind::Mark];
}

/// The code of a colour that may be absent ([`NO_COLOUR`]).
fn colour_or_none(c: Option<Colour>) -> u8 {
    c.map_or(NO_COLOUR, Code::code)
}

/// A colour that may be absent, checked.
fn colour_opt(field: &'static str, code: u8) -> Result<Option<Colour>, MessageError> {
    match code {
        NO_COLOUR => Ok(None),
        c => Colour::from_code(field, c).map(Some),
    }
}

/// One edge of a task graph.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend,
)]
#[repr(C)]
pub struct EdgeMsg {
    pub from: u16,
    pub to: u16,
    pub actor: u8,
    pub colour: u8,
}

/// The task of an episode, published by the task server when an episode begins.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend)]
#[type_name("aware.TaskGraph.v1")]
#[repr(C)]
pub struct TaskGraphMsg {
    pub participant: u32,
    pub episode: u32,
    pub n_states: u16,
    pub start: u16,
    pub goal: u16,
    #[schemars(with = "Vec<EdgeMsg>")]
    pub edges: StaticVec<EdgeMsg, MSG_MAX_EDGES>,
    pub human_board: [u8; 9],
    pub robot_board: [u8; 9],
}

impl TaskGraphMsg {
    pub fn from_task(
        participant: u32,
        episode: u32,
        task: &TaskGraph,
    ) -> Result<Self, MessageError> {
        if task.n_states() > MSG_MAX_STATES {
            return Err(MessageError::TooLarge {
                what: "states",
                n: task.n_states(),
                max: MSG_MAX_STATES,
            });
        }
        if task.edges().len() > MSG_MAX_EDGES {
            return Err(MessageError::TooLarge {
                what: "edges",
                n: task.edges().len(),
                max: MSG_MAX_EDGES,
            });
        }
        let mut msg = TaskGraphMsg {
            participant,
            episode,
            n_states: task.n_states() as u16,
            start: task.start().0,
            goal: task.goal().0,
            ..Default::default()
        };
        for e in task.edges() {
            // Capacity was checked above.
            let _ = msg.edges.push(EdgeMsg {
                from: e.from.0,
                to: e.to.0,
                actor: e.actor.code(),
                colour: e.colour.code(),
            });
        }
        for i in 0..9 {
            msg.human_board[i] = task.human_board().buttons[i].code();
            msg.robot_board[i] = task.robot_board().buttons[i].code();
        }
        Ok(msg)
    }

    /// The validated task.
    pub fn to_task(&self) -> Result<TaskGraph, MessageError> {
        let board = |codes: &[u8; 9], field| -> Result<BoardLayout, MessageError> {
            let mut buttons = [Colour::Red; 9];
            for (b, &c) in buttons.iter_mut().zip(codes.iter()) {
                *b = Colour::from_code(field, c)?;
            }
            Ok(BoardLayout { buttons })
        };
        let edges = self
            .edges
            .iter()
            .map(|e| {
                Ok(Edge {
                    from: StateId(e.from),
                    to: StateId(e.to),
                    actor: Actor::from_code("actor", e.actor)?,
                    colour: Colour::from_code("edge colour", e.colour)?,
                })
            })
            .collect::<Result<Vec<_>, MessageError>>()?;
        Ok(TaskGraph::new(TaskSpec {
            n_states: usize::from(self.n_states),
            start: StateId(self.start),
            goal: StateId(self.goal),
            edges,
            human_board: board(&self.human_board, "human_board")?,
            robot_board: board(&self.robot_board, "robot_board")?,
        })?)
    }
}

/// One event of the authoritative, sequenced stream of the task server.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend,
)]
#[type_name("aware.TaskEvent.v1")]
#[repr(C)]
pub struct TaskEventMsg {
    /// Position in the stream, from 0, without gaps.
    pub seq: u64,
    /// Experiment time.
    pub t_ns: u64,
    pub participant: u32,
    pub episode: u32,
    /// An [`EventKind`] code.
    pub kind: u8,
    pub actor: u8,
    pub colour: u8,
    pub gather: u8,
    pub from: u16,
    pub to: u16,
    pub edge: u16,
    pub mistakes: u32,
    pub duration_ns: u64,
    pub score: f64,
    /// For an event caused by an input: the input's own stamp (when its sender published it,
    /// experiment time), for latency measurements; 0 otherwise.
    pub input_ns: u64,
}

impl TaskEventMsg {
    pub fn from_event(seq: u64, t_ns: u64, participant: u32, episode: u32, event: &Event) -> Self {
        let mut m = TaskEventMsg {
            seq,
            t_ns,
            participant,
            episode,
            kind: EventKind::of(event).code(),
            colour: NO_COLOUR,
            ..Default::default()
        };
        match *event {
            Event::PreviewStart | Event::PreviewEnd => {}
            Event::HumanPress { colour } | Event::RobotPress { colour } => {
                m.colour = colour.code();
            }
            Event::Mistake { state, colour } => {
                m.from = state.0;
                m.colour = colour.code();
            }
            Event::GatherStart { kind }
            | Event::GatherDisplay { kind }
            | Event::GatherEnd { kind }
            | Event::Shown { kind } => m.gather = kind.code(),
            Event::RobotMotionStart {
                target,
                duration_ns,
            } => {
                m.colour = target.code();
                m.duration_ns = duration_ns;
            }
            Event::Transition {
                edge,
                from,
                to,
                actor,
            } => {
                m.edge = edge.0;
                m.from = from.0;
                m.to = to.0;
                m.actor = actor.code();
            }
            Event::EpisodeEnd {
                mistakes,
                duration_ns,
                score,
            } => {
                m.mistakes = mistakes;
                m.duration_ns = duration_ns;
                m.score = score;
            }
            Event::Aborted {
                mistakes,
                duration_ns,
            } => {
                m.mistakes = mistakes;
                m.duration_ns = duration_ns;
            }
        }
        m
    }

    /// The kind of the event (a checked code).
    pub fn event_kind(&self) -> Result<EventKind, MessageError> {
        EventKind::from_code("kind", self.kind)
    }

    /// The core event; every code is checked.
    pub fn to_event(&self) -> Result<Event, MessageError> {
        let colour = || Colour::from_code("colour", self.colour);
        let gather = || GatherKind::from_code("gather", self.gather);
        Ok(match self.event_kind()? {
            EventKind::PreviewStart => Event::PreviewStart,
            EventKind::PreviewEnd => Event::PreviewEnd,
            EventKind::HumanPress => Event::HumanPress { colour: colour()? },
            EventKind::Mistake => Event::Mistake {
                state: StateId(self.from),
                colour: colour()?,
            },
            EventKind::GatherStart => Event::GatherStart { kind: gather()? },
            EventKind::GatherDisplay => Event::GatherDisplay { kind: gather()? },
            EventKind::GatherEnd => Event::GatherEnd { kind: gather()? },
            EventKind::Shown => Event::Shown { kind: gather()? },
            EventKind::RobotMotionStart => Event::RobotMotionStart {
                target: colour()?,
                duration_ns: self.duration_ns,
            },
            EventKind::RobotPress => Event::RobotPress { colour: colour()? },
            EventKind::Transition => Event::Transition {
                edge: EdgeId(self.edge),
                from: StateId(self.from),
                to: StateId(self.to),
                actor: Actor::from_code("actor", self.actor)?,
            },
            EventKind::EpisodeEnd => Event::EpisodeEnd {
                mistakes: self.mistakes,
                duration_ns: self.duration_ns,
                score: self.score,
            },
            EventKind::Aborted => Event::Aborted {
                mistakes: self.mistakes,
                duration_ns: self.duration_ns,
            },
        })
    }
}

/// A button of the human board, as the board I/O reports it.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend,
)]
#[type_name("aware.Button.v1")]
#[repr(C)]
pub struct ButtonMsg {
    /// The board's own counter, to detect lost messages.
    pub seq: u64,
    /// When the board saw it (experiment time).
    pub t_ns: u64,
    /// A [`ButtonKind`] code.
    pub kind: u8,
    pub colour: u8,
    pub gather: u8,
}

/// What a board message asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ButtonInput {
    Press(Colour),
    Hold(GatherKind),
    Release(GatherKind),
    /// The person left: the session ends.
    Leave,
}

impl From<&HumanOutput> for ButtonInput {
    fn from(out: &HumanOutput) -> Self {
        match *out {
            HumanOutput::Press(c, _) => ButtonInput::Press(c),
            HumanOutput::Hold(k, _) => ButtonInput::Hold(k),
            HumanOutput::Release(k) => ButtonInput::Release(k),
        }
    }
}

impl ButtonMsg {
    pub fn new(seq: u64, t_ns: u64, input: ButtonInput) -> Self {
        let mut m = ButtonMsg {
            seq,
            t_ns,
            colour: NO_COLOUR,
            ..Default::default()
        };
        match input {
            ButtonInput::Press(c) => {
                m.kind = ButtonKind::Press.code();
                m.colour = c.code();
            }
            ButtonInput::Hold(k) => {
                m.kind = ButtonKind::Hold.code();
                m.gather = k.code();
            }
            ButtonInput::Release(k) => {
                m.kind = ButtonKind::Release.code();
                m.gather = k.code();
            }
            ButtonInput::Leave => m.kind = ButtonKind::Leave.code(),
        }
        m
    }

    pub fn input(&self) -> Result<ButtonInput, MessageError> {
        let gather = || GatherKind::from_code("gather", self.gather);
        Ok(match ButtonKind::from_code("kind", self.kind)? {
            ButtonKind::Press => ButtonInput::Press(Colour::from_code("colour", self.colour)?),
            ButtonKind::Hold => ButtonInput::Hold(gather()?),
            ButtonKind::Release => ButtonInput::Release(gather()?),
            ButtonKind::Leave => ButtonInput::Leave,
        })
    }
}

/// What the screen shows, published by the task server whenever it changes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend)]
#[type_name("aware.Screen.v1")]
#[repr(C)]
pub struct ScreenMsg {
    /// The event this screen follows.
    pub seq: u64,
    pub t_ns: u64,
    /// A [`ScreenContent`] code.
    pub content: u8,
    /// The colour of the last action, or [`NO_COLOUR`].
    pub last_colour: u8,
    /// The robot's target, or [`NO_COLOUR`] if it is not moving.
    pub robot_target: u8,
    /// Whose turn it is in `state`: an [`Actor`] code, or [`NO_TURN`] (the goal).
    pub turn: u8,
    pub state: u16,
    /// Colours of the next actions from `state`.
    #[schemars(with = "Vec<u8>")]
    pub next_colours: StaticVec<u8, 9>,
}

/// The screen's message (its `seq` and `t_ns` are the caller's: `ScreenMsg { seq, t_ns,
/// ..(&screen).into() }`). More than nine next colours cannot be: a state has one edge per
/// colour.
impl From<&Screen> for ScreenMsg {
    fn from(s: &Screen) -> Self {
        let mut m = ScreenMsg {
            content: s.content.code(),
            last_colour: colour_or_none(s.last_colour),
            robot_target: colour_or_none(s.robot_target),
            turn: s.turn.map_or(NO_TURN, Code::code),
            state: s.state.0,
            ..Default::default()
        };
        for c in &s.next_colours {
            let _ = m.next_colours.push(c.code());
        }
        m
    }
}

impl TryFrom<&ScreenMsg> for Screen {
    type Error = MessageError;

    fn try_from(m: &ScreenMsg) -> Result<Self, MessageError> {
        Ok(Screen {
            content: ScreenContent::from_code("content", m.content)?,
            state: StateId(m.state),
            turn: match m.turn {
                NO_TURN => None,
                t => Some(Actor::from_code("turn", t)?),
            },
            last_colour: colour_opt("last_colour", m.last_colour)?,
            next_colours: m
                .next_colours
                .iter()
                .map(|&c| Colour::from_code("next_colours", c))
                .collect::<Result<_, _>>()?,
            robot_target: colour_opt("robot_target", m.robot_target)?,
        })
    }
}

/// The arm's report: a motion began, or a button was pressed (the sound).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend,
)]
#[type_name("aware.RobotMotion.v1")]
#[repr(C)]
pub struct RobotMotionMsg {
    pub seq: u64,
    pub t_ns: u64,
    /// A [`MotionKind`] code.
    pub kind: u8,
    pub colour: u8,
    pub duration_ns: u64,
}

/// The arm's output as a message (its `seq` and `t_ns` are the caller's).
impl From<&RobotOutput> for RobotMotionMsg {
    fn from(out: &RobotOutput) -> Self {
        let (kind, colour, duration_ns) = match *out {
            RobotOutput::MotionStart {
                target,
                duration_ns,
            } => (MotionKind::MotionStart, target, duration_ns),
            RobotOutput::Press(c) => (MotionKind::Press, c, 0),
        };
        RobotMotionMsg {
            kind: kind.code(),
            colour: colour.code(),
            duration_ns,
            ..Default::default()
        }
    }
}

impl TryFrom<&RobotMotionMsg> for RobotOutput {
    type Error = MessageError;

    fn try_from(m: &RobotMotionMsg) -> Result<Self, MessageError> {
        let kind = MotionKind::from_code("kind", m.kind)?;
        let colour = Colour::from_code("colour", m.colour)?;
        Ok(match kind {
            MotionKind::MotionStart => RobotOutput::MotionStart {
                target: colour,
                duration_ns: m.duration_ns,
            },
            MotionKind::Press => RobotOutput::Press(colour),
        })
    }
}

/// The belief filter's estimate of the human's belief after one event.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend)]
#[type_name("aware.BeliefEstimate.v1")]
#[repr(C)]
pub struct BeliefEstimateMsg {
    /// The event after which this holds.
    pub seq: u64,
    pub t_ns: u64,
    /// p(μ_s = s) for every state s.
    #[schemars(with = "Vec<f64>")]
    pub p_state: StaticVec<f64, MSG_MAX_STATES>,
    /// E[α_s].
    pub alpha_s_mean: f64,
    /// For every edge, the probability that the human knows its button.
    #[schemars(with = "Vec<f64>")]
    pub p_edge_known: StaticVec<f64, MSG_MAX_EDGES>,
    /// The probability that the human knows the robot's current choice.
    pub p_robot_known: f64,
}

/// The filter's current estimate (its `seq` and `t_ns` are the caller's). Tasks beyond the
/// message's capacity are truncated, the rest is exact.
impl From<&BeliefFilter> for BeliefEstimateMsg {
    fn from(filter: &BeliefFilter) -> Self {
        let est = filter.estimate();
        let mut m = BeliefEstimateMsg {
            alpha_s_mean: est.alpha_s_mean,
            p_robot_known: est.p_robot_known,
            ..Default::default()
        };
        for &p in est.p_state.iter().take(MSG_MAX_STATES) {
            let _ = m.p_state.push(p);
        }
        for &p in est.p_edge_known.iter().take(MSG_MAX_EDGES) {
            let _ = m.p_edge_known.push(p);
        }
        m
    }
}

/// The filter's prediction of the human's next action after one event.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend,
)]
#[type_name("aware.ActionPrediction.v1")]
#[repr(C)]
pub struct ActionPredictionMsg {
    pub seq: u64,
    pub t_ns: u64,
    /// Probability of each human action, in [`HumanAction`] index order.
    pub p_action: [f64; HumanAction::COUNT],
}

/// The filter's current prediction (its `seq` and `t_ns` are the caller's).
impl From<&BeliefFilter> for ActionPredictionMsg {
    fn from(filter: &BeliefFilter) -> Self {
        ActionPredictionMsg {
            p_action: filter.predict(),
            ..Default::default()
        }
    }
}

/// What the filter publishes after the event `seq` at `t_ns`: its prediction and its
/// estimate (the belief process does, and the arbiter when it runs the filter for it).
pub fn filter_outputs(
    filter: &BeliefFilter,
    seq: u64,
    t_ns: u64,
) -> (ActionPredictionMsg, BeliefEstimateMsg) {
    (
        ActionPredictionMsg {
            seq,
            t_ns,
            ..filter.into()
        },
        BeliefEstimateMsg {
            seq,
            t_ns,
            ..filter.into()
        },
    )
}

/// The SA arbiter's assessment of the human's situation awareness after one event.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend,
)]
#[type_name("aware.SaAssessment.v2")]
#[repr(C)]
pub struct SaAssessmentMsg {
    pub seq: u64,
    pub t_ns: u64,
    /// Expected regret of the human's action under its inferred belief (in mistakes).
    pub regret: f64,
    /// The probability that the human's next choice has no regret.
    pub p_aware: f64,
    /// The regret that knowing each piece would remove (mistakes), in the order state, task,
    /// robot: the value of telling the human that piece.
    pub voi: [f64; 3],
    /// 1 if the human is judged situation aware.
    pub aware: u8,
    /// A [`MissingPiece`] code.
    pub missing: u8,
}

/// The assessment as a message (its `seq` and `t_ns` are the caller's).
impl From<&Assessment> for SaAssessmentMsg {
    fn from(a: &Assessment) -> Self {
        SaAssessmentMsg {
            regret: a.regret,
            p_aware: a.p_aware,
            voi: a.voi,
            aware: u8::from(a.aware),
            missing: a.missing.code(),
            ..Default::default()
        }
    }
}

/// What the arbiter tells the human.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend)]
#[type_name("aware.Intervention.v1")]
#[repr(C)]
pub struct InterventionMsg {
    pub seq: u64,
    pub t_ns: u64,
    /// A [`MissingPiece`] code: what is shown.
    pub shows: u8,
    pub state: u16,
    #[schemars(with = "Vec<u8>")]
    pub colours: StaticVec<u8, 9>,
}

impl InterventionMsg {
    /// An intervention after event `seq` that shows the human `kind`.
    pub fn showing(seq: u64, t_ns: u64, kind: GatherKind) -> InterventionMsg {
        InterventionMsg {
            seq,
            t_ns,
            shows: MissingPiece::of(kind).code(),
            ..Default::default()
        }
    }

    /// What it shows (a checked code).
    pub fn kind(&self) -> Result<GatherKind, MessageError> {
        match MissingPiece::from_code("shows", self.shows)? {
            MissingPiece::State => Ok(GatherKind::State),
            MissingPiece::Task => Ok(GatherKind::Task),
            MissingPiece::Robot => Ok(GatherKind::Robot),
            MissingPiece::None => Err(MessageError::OutOfRange {
                field: "shows",
                value: u64::from(self.shows),
            }),
        }
    }
}

/// Session control between the launcher and the task server.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend,
)]
#[type_name("aware.Control.v1")]
#[repr(C)]
pub struct ControlMsg {
    /// A [`ControlKind`] code, or [`ControlMsg::CHILD_EXITED`].
    pub kind: u8,
    /// Events published so far (with SESSION_END).
    pub events: u64,
}

impl ControlMsg {
    /// The launcher's wake-up of its own loop when a child exits (no process acts on it).
    pub const CHILD_EXITED: u8 = 200;

    /// Every process is ready: begin the session.
    pub fn start() -> ControlMsg {
        ControlMsg {
            kind: ControlKind::Start.code(),
            events: 0,
        }
    }

    /// The last episode has ended, after `events` events.
    pub fn session_end(events: u64) -> ControlMsg {
        ControlMsg {
            kind: ControlKind::SessionEnd.code(),
            events,
        }
    }

    /// Whether this message says `kind`.
    pub fn is(&self, kind: ControlKind) -> bool {
        self.kind == kind.code()
    }
}

/// The experimenter's monitor (`aware monitor`) asks the session to pause or resume, or marks
/// a moment of it; the recorder keeps every one.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend)]
#[type_name("aware.Experimenter.v1")]
#[repr(C)]
pub struct ExperimenterMsg {
    /// The monitor's own count of its messages.
    pub seq: u64,
    /// Experiment time (the graph's clock, as the monitor reads it).
    pub t_ns: u64,
    /// The last event of the stream the monitor had seen.
    pub after_seq: u64,
    /// An [`ExperimenterKind`] code.
    pub kind: u8,
    #[schemars(with = "String")]
    pub note: iceoryx2_bb_container::string::StaticString<64>,
}

impl ExperimenterMsg {
    pub fn new(seq: u64, t_ns: u64, after_seq: u64, kind: ExperimenterKind, note: &str) -> Self {
        ExperimenterMsg {
            seq,
            t_ns,
            after_seq,
            kind: kind.code(),
            note: iceoryx2_bb_container::string::StaticString::from_str_truncated(note)
                .unwrap_or_default(),
        }
    }

    pub fn kind(&self) -> Result<ExperimenterKind, MessageError> {
        ExperimenterKind::from_code("kind", self.kind)
    }
}

/// A process tells the launcher that its ports are up.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend)]
#[type_name("aware.Ready.v1")]
#[repr(C)]
pub struct ReadyMsg {
    pub pid: u32,
    #[schemars(with = "String")]
    pub name: iceoryx2_bb_container::string::StaticString<64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec;
    use aware_core::generate::{TaskGenConfig, generate_task};

    fn round_trip<T>(msg: &T)
    where
        T: Serialize + serde::de::DeserializeOwned + PartialEq + std::fmt::Debug,
    {
        let bytes = codec::encode(msg).unwrap();
        let back: T = codec::decode(&bytes).unwrap();
        assert_eq!(&back, msg);
    }

    #[test]
    fn every_message_type_round_trips_through_the_codec() {
        let task = generate_task(4, &TaskGenConfig::default()).unwrap();
        let graph = TaskGraphMsg::from_task(2, 3, &task).unwrap();
        round_trip(&graph);
        assert_eq!(graph.to_task().unwrap(), task);

        let events = [
            Event::PreviewStart,
            Event::PreviewEnd,
            Event::HumanPress {
                colour: Colour::Rose,
            },
            Event::Mistake {
                state: StateId(3),
                colour: Colour::Brown,
            },
            Event::GatherStart {
                kind: GatherKind::State,
            },
            Event::GatherDisplay {
                kind: GatherKind::Robot,
            },
            Event::GatherEnd {
                kind: GatherKind::Task,
            },
            Event::RobotMotionStart {
                target: Colour::Green,
                duration_ns: 4_500_000_000,
            },
            Event::RobotPress {
                colour: Colour::Green,
            },
            Event::Transition {
                edge: EdgeId(4),
                from: StateId(2),
                to: StateId(5),
                actor: Actor::Robot,
            },
            Event::EpisodeEnd {
                mistakes: 2,
                duration_ns: 17_000_000_000,
                score: -7.666,
            },
            Event::Shown {
                kind: GatherKind::Robot,
            },
            Event::Aborted {
                mistakes: 1,
                duration_ns: 9_000_000_000,
            },
        ];
        for (i, e) in events.iter().enumerate() {
            // The interventions' message as well.
            let shown = InterventionMsg::showing(i as u64, 5, GatherKind::Task);
            assert_eq!(shown.kind().unwrap(), GatherKind::Task);
            let m = TaskEventMsg::from_event(i as u64, 10 * i as u64, 1, 0, e);
            assert_eq!(
                usize::from(m.kind),
                i,
                "kind codes follow the variant order"
            );
            round_trip(&m);
            assert_eq!(m.to_event().unwrap(), *e);
        }

        for input in [
            ButtonInput::Press(Colour::LightBlue),
            ButtonInput::Hold(GatherKind::Robot),
            ButtonInput::Release(GatherKind::Robot),
            ButtonInput::Leave,
        ] {
            let m = ButtonMsg::new(5, 6, input);
            round_trip(&m);
            assert_eq!(m.input().unwrap(), input);
        }

        let mut screen = ScreenMsg {
            seq: 9,
            t_ns: 10,
            content: ScreenContent::State.code(),
            last_colour: 3,
            robot_target: NO_COLOUR,
            state: 4,
            ..Default::default()
        };
        screen.next_colours.push(2).unwrap();
        screen.next_colours.push(7).unwrap();
        round_trip(&screen);

        round_trip(&RobotMotionMsg {
            seq: 1,
            t_ns: 2,
            kind: MotionKind::Press.code(),
            colour: 4,
            duration_ns: 3_000_000_000,
        });

        let mut belief = BeliefEstimateMsg {
            seq: 3,
            t_ns: 4,
            alpha_s_mean: 0.75,
            p_robot_known: 0.25,
            ..Default::default()
        };
        for p in [0.5, 0.25, 0.25] {
            belief.p_state.push(p).unwrap();
        }
        for p in [1.0, 0.0, 0.125] {
            belief.p_edge_known.push(p).unwrap();
        }
        round_trip(&belief);

        let mut p_action = [0.0; HumanAction::COUNT];
        p_action[10] = 0.75;
        p_action[2] = 0.25;
        round_trip(&ActionPredictionMsg {
            seq: 1,
            t_ns: 2,
            p_action,
        });
        round_trip(&SaAssessmentMsg {
            seq: 1,
            t_ns: 2,
            regret: 0.4,
            p_aware: 0.6,
            voi: [0.0, 0.1, 0.4],
            aware: 0,
            missing: MissingPiece::Robot.code(),
        });
        let mut iv = InterventionMsg {
            seq: 1,
            t_ns: 2,
            shows: MissingPiece::State.code(),
            state: 3,
            ..Default::default()
        };
        iv.colours.push(5).unwrap();
        round_trip(&iv);
        round_trip(&ControlMsg::session_end(1234));
        round_trip(&ExperimenterMsg::new(
            3,
            4,
            5,
            ExperimenterKind::Mark,
            "the participant sneezed",
        ));
        round_trip(&ReadyMsg {
            pid: 77,
            name: "belief".try_into().unwrap(),
        });
    }

    /// Every code of the wire, pinned: these bytes are in recordings and must not change.
    #[test]
    fn the_codes_are_positions_and_do_not_change() {
        fn check<T: Code + std::fmt::Debug>(field: &'static str, expected: &[(T, u8)]) {
            assert_eq!(
                T::ALL.len(),
                expected.len(),
                "{field}: every value is pinned"
            );
            for (i, &(v, code)) in expected.iter().enumerate() {
                assert_eq!(v.code(), code, "{field}: {v:?}");
                assert_eq!(usize::from(code), i, "{field}: codes are positions");
                assert_eq!(T::from_code(field, code), Ok(v));
            }
            let bad = expected.len() as u8;
            assert_eq!(
                T::from_code(field, bad),
                Err(MessageError::OutOfRange {
                    field,
                    value: u64::from(bad)
                })
            );
        }
        let colours: Vec<(Colour, u8)> =
            Colour::ALL.iter().map(|&c| (c, c.index() as u8)).collect();
        check("colour", &colours);
        check(
            "gather",
            &[
                (GatherKind::Task, 0),
                (GatherKind::State, 1),
                (GatherKind::Robot, 2),
            ],
        );
        check("actor", &[(Actor::Robot, 0), (Actor::Human, 1)]);
        check(
            "missing",
            &[
                (MissingPiece::None, 0),
                (MissingPiece::State, 1),
                (MissingPiece::Task, 2),
                (MissingPiece::Robot, 3),
            ],
        );
        check(
            "content",
            &[
                (ScreenContent::Blank, 0),
                (ScreenContent::Task, 1),
                (ScreenContent::State, 2),
                (ScreenContent::Robot, 3),
            ],
        );
        check(
            "button",
            &[
                (ButtonKind::Press, 0),
                (ButtonKind::Hold, 1),
                (ButtonKind::Release, 2),
                (ButtonKind::Leave, 3),
            ],
        );
        check(
            "motion",
            &[(MotionKind::MotionStart, 0), (MotionKind::Press, 1)],
        );
        check(
            "control",
            &[
                (ControlKind::Start, 0),
                (ControlKind::SessionEnd, 1),
                (ControlKind::Paused, 2),
                (ControlKind::Resumed, 3),
            ],
        );
        check(
            "experimenter",
            &[
                (ExperimenterKind::Pause, 0),
                (ExperimenterKind::Resume, 1),
                (ExperimenterKind::Mark, 2),
            ],
        );
        let kinds: Vec<(EventKind, u8)> = EventKind::ALL
            .iter()
            .enumerate()
            .map(|(i, &k)| (k, i as u8))
            .collect();
        check("kind", &kinds);
        assert_eq!(EventKind::Shown.code(), 11);
        assert_eq!(EventKind::Aborted.code(), 12);
    }

    #[test]
    fn screens_motions_and_assessments_convert_both_ways() {
        let screen = Screen {
            content: ScreenContent::State,
            state: StateId(4),
            turn: Some(Actor::Human),
            last_colour: Some(Colour::Green),
            next_colours: vec![Colour::Yellow, Colour::Rose],
            robot_target: None,
        };
        let m = ScreenMsg {
            seq: 9,
            t_ns: 10,
            ..(&screen).into()
        };
        assert_eq!((m.content, m.turn, m.state), (2, 1, 4));
        assert_eq!((m.last_colour, m.robot_target), (3, NO_COLOUR));
        assert_eq!(m.next_colours.as_slice(), &[2, 7]);
        round_trip(&m);
        assert_eq!(Screen::try_from(&m), Ok(screen.clone()));
        let goal = Screen {
            turn: None,
            ..screen
        };
        assert_eq!(ScreenMsg::from(&goal).turn, NO_TURN);
        let mut bad = m.clone();
        bad.turn = 7;
        assert!(Screen::try_from(&bad).is_err());

        for out in [
            RobotOutput::MotionStart {
                target: Colour::Purple,
                duration_ns: 4_000,
            },
            RobotOutput::Press(Colour::Purple),
        ] {
            let m = RobotMotionMsg::from(&out);
            assert_eq!(RobotOutput::try_from(&m), Ok(out));
        }
        let mut m = RobotMotionMsg::from(&RobotOutput::Press(Colour::Red));
        m.colour = 12;
        assert!(RobotOutput::try_from(&m).is_err());

        let a = Assessment {
            regret: 0.5,
            aware: false,
            missing: MissingPiece::Task,
            voi: [0.0, 0.5, 0.1],
            p_aware: 0.25,
        };
        let m = SaAssessmentMsg::from(&a);
        assert_eq!((m.aware, m.missing, m.voi), (0, 2, a.voi));
    }

    #[test]
    fn out_of_range_codes_are_refused_not_trusted() {
        let mut m = TaskEventMsg::from_event(
            0,
            0,
            0,
            0,
            &Event::HumanPress {
                colour: Colour::Red,
            },
        );
        m.colour = 9;
        assert_eq!(
            m.to_event(),
            Err(MessageError::OutOfRange {
                field: "colour",
                value: 9
            })
        );
        m.kind = 200;
        assert!(m.to_event().is_err());
        let mut b = ButtonMsg::new(0, 0, ButtonInput::Hold(GatherKind::Task));
        b.gather = 3;
        assert!(b.input().is_err());
    }

    #[test]
    fn type_names_are_unique_and_versioned() {
        // SAFETY: ZeroCopySend::type_name only returns the string given in #[type_name].
        #[allow(unsafe_code)]
        let names = unsafe {
            [
                <TaskGraphMsg as iceoryx2::prelude::ZeroCopySend>::type_name(),
                <TaskEventMsg as iceoryx2::prelude::ZeroCopySend>::type_name(),
                <ButtonMsg as iceoryx2::prelude::ZeroCopySend>::type_name(),
                <ScreenMsg as iceoryx2::prelude::ZeroCopySend>::type_name(),
                <RobotMotionMsg as iceoryx2::prelude::ZeroCopySend>::type_name(),
                <BeliefEstimateMsg as iceoryx2::prelude::ZeroCopySend>::type_name(),
                <ActionPredictionMsg as iceoryx2::prelude::ZeroCopySend>::type_name(),
                <SaAssessmentMsg as iceoryx2::prelude::ZeroCopySend>::type_name(),
                <InterventionMsg as iceoryx2::prelude::ZeroCopySend>::type_name(),
                <ControlMsg as iceoryx2::prelude::ZeroCopySend>::type_name(),
                <ReadyMsg as iceoryx2::prelude::ZeroCopySend>::type_name(),
                <ExperimenterMsg as iceoryx2::prelude::ZeroCopySend>::type_name(),
            ]
        };
        let mut sorted = names.to_vec();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), names.len());
        for n in names {
            let version = n.rsplit_once(".v").and_then(|(_, v)| v.parse::<u32>().ok());
            assert!(
                n.starts_with("aware.") && version.is_some_and(|v| v >= 1),
                "{n}: aware.<Type>.v<N>"
            );
        }
        // Every message type has exactly one service, and every service one message type.
        let mut served: Vec<&str> = crate::services::ALL.iter().map(|s| s.type_name).collect();
        served.sort_unstable();
        assert_eq!(served, sorted);
    }
}
