//! Every message that crosses a process boundary of the graph.
//!
//! Each is `#[repr(C)]`, [`ZeroCopySend`] with a stable type name that carries its version
//! (`aware.TaskEvent.v1`), free of heap memory (fixed capacities), and serde-serialisable for
//! the codec. Enumerations travel as `u8` codes and are checked on the way in
//! ([`MessageError`]): a process never trusts shared memory to hold a valid Rust enum.
//! Constructors zero-initialise every field, so unused capacity carries no stale bytes.

use aware_core::rules::{Event, GatherKind, HumanAction};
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

fn colour_code(c: Colour) -> u8 {
    c.index() as u8
}

fn colour_from(field: &'static str, code: u8) -> Result<Colour, MessageError> {
    Colour::from_index(usize::from(code)).ok_or(MessageError::OutOfRange {
        field,
        value: u64::from(code),
    })
}

fn gather_code(k: GatherKind) -> u8 {
    k as u8
}

fn gather_from(code: u8) -> Result<GatherKind, MessageError> {
    GatherKind::ALL
        .get(usize::from(code))
        .copied()
        .ok_or(MessageError::OutOfRange {
            field: "gather",
            value: u64::from(code),
        })
}

fn actor_code(a: Actor) -> u8 {
    match a {
        Actor::Robot => 0,
        Actor::Human => 1,
    }
}

fn actor_from(code: u8) -> Result<Actor, MessageError> {
    match code {
        0 => Ok(Actor::Robot),
        1 => Ok(Actor::Human),
        _ => Err(MessageError::OutOfRange {
            field: "actor",
            value: u64::from(code),
        }),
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
                actor: actor_code(e.actor),
                colour: colour_code(e.colour),
            });
        }
        for i in 0..9 {
            msg.human_board[i] = colour_code(task.human_board().buttons[i]);
            msg.robot_board[i] = colour_code(task.robot_board().buttons[i]);
        }
        Ok(msg)
    }

    /// The validated task.
    pub fn to_task(&self) -> Result<TaskGraph, MessageError> {
        let board = |codes: &[u8; 9], field| -> Result<BoardLayout, MessageError> {
            let mut buttons = [Colour::Red; 9];
            for (b, &c) in buttons.iter_mut().zip(codes.iter()) {
                *b = colour_from(field, c)?;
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
                    actor: actor_from(e.actor)?,
                    colour: colour_from("edge colour", e.colour)?,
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

/// The codes of [`TaskEventMsg::kind`], in the order of [`Event`]'s variants.
pub mod event_kind {
    pub const PREVIEW_START: u8 = 0;
    pub const PREVIEW_END: u8 = 1;
    pub const HUMAN_PRESS: u8 = 2;
    pub const MISTAKE: u8 = 3;
    pub const GATHER_START: u8 = 4;
    pub const GATHER_DISPLAY: u8 = 5;
    pub const GATHER_END: u8 = 6;
    pub const ROBOT_MOTION_START: u8 = 7;
    pub const ROBOT_PRESS: u8 = 8;
    pub const TRANSITION: u8 = 9;
    pub const EPISODE_END: u8 = 10;
    pub const SHOWN: u8 = 11;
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
    /// One of [`event_kind`].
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
        use event_kind::*;
        let mut m = TaskEventMsg {
            seq,
            t_ns,
            participant,
            episode,
            colour: NO_COLOUR,
            ..Default::default()
        };
        match *event {
            Event::PreviewStart => m.kind = PREVIEW_START,
            Event::PreviewEnd => m.kind = PREVIEW_END,
            Event::HumanPress { colour } => {
                m.kind = HUMAN_PRESS;
                m.colour = colour_code(colour);
            }
            Event::Mistake { state, colour } => {
                m.kind = MISTAKE;
                m.from = state.0;
                m.colour = colour_code(colour);
            }
            Event::GatherStart { kind } => {
                m.kind = GATHER_START;
                m.gather = gather_code(kind);
            }
            Event::GatherDisplay { kind } => {
                m.kind = GATHER_DISPLAY;
                m.gather = gather_code(kind);
            }
            Event::GatherEnd { kind } => {
                m.kind = GATHER_END;
                m.gather = gather_code(kind);
            }
            Event::Shown { kind } => {
                m.kind = SHOWN;
                m.gather = gather_code(kind);
            }
            Event::RobotMotionStart {
                target,
                duration_ns,
            } => {
                m.kind = ROBOT_MOTION_START;
                m.colour = colour_code(target);
                m.duration_ns = duration_ns;
            }
            Event::RobotPress { colour } => {
                m.kind = ROBOT_PRESS;
                m.colour = colour_code(colour);
            }
            Event::Transition {
                edge,
                from,
                to,
                actor,
            } => {
                m.kind = TRANSITION;
                m.edge = edge.0;
                m.from = from.0;
                m.to = to.0;
                m.actor = actor_code(actor);
            }
            Event::EpisodeEnd {
                mistakes,
                duration_ns,
                score,
            } => {
                m.kind = EPISODE_END;
                m.mistakes = mistakes;
                m.duration_ns = duration_ns;
                m.score = score;
            }
        }
        m
    }

    /// The core event; every code is checked.
    pub fn to_event(&self) -> Result<Event, MessageError> {
        use event_kind::*;
        let colour = || colour_from("colour", self.colour);
        Ok(match self.kind {
            PREVIEW_START => Event::PreviewStart,
            PREVIEW_END => Event::PreviewEnd,
            HUMAN_PRESS => Event::HumanPress { colour: colour()? },
            MISTAKE => Event::Mistake {
                state: StateId(self.from),
                colour: colour()?,
            },
            GATHER_START => Event::GatherStart {
                kind: gather_from(self.gather)?,
            },
            GATHER_DISPLAY => Event::GatherDisplay {
                kind: gather_from(self.gather)?,
            },
            GATHER_END => Event::GatherEnd {
                kind: gather_from(self.gather)?,
            },
            SHOWN => Event::Shown {
                kind: gather_from(self.gather)?,
            },
            ROBOT_MOTION_START => Event::RobotMotionStart {
                target: colour()?,
                duration_ns: self.duration_ns,
            },
            ROBOT_PRESS => Event::RobotPress { colour: colour()? },
            TRANSITION => Event::Transition {
                edge: EdgeId(self.edge),
                from: StateId(self.from),
                to: StateId(self.to),
                actor: actor_from(self.actor)?,
            },
            EPISODE_END => Event::EpisodeEnd {
                mistakes: self.mistakes,
                duration_ns: self.duration_ns,
                score: self.score,
            },
            other => {
                return Err(MessageError::OutOfRange {
                    field: "kind",
                    value: u64::from(other),
                });
            }
        })
    }
}

/// The codes of [`ButtonMsg::kind`].
pub mod button_kind {
    /// A colour button was pressed.
    pub const PRESS: u8 = 0;
    /// A gathering button is now held.
    pub const HOLD: u8 = 1;
    /// A gathering button was released.
    pub const RELEASE: u8 = 2;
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
    /// One of [`button_kind`].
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
                m.kind = button_kind::PRESS;
                m.colour = colour_code(c);
            }
            ButtonInput::Hold(k) => {
                m.kind = button_kind::HOLD;
                m.gather = gather_code(k);
            }
            ButtonInput::Release(k) => {
                m.kind = button_kind::RELEASE;
                m.gather = gather_code(k);
            }
        }
        m
    }

    pub fn input(&self) -> Result<ButtonInput, MessageError> {
        match self.kind {
            button_kind::PRESS => Ok(ButtonInput::Press(colour_from("colour", self.colour)?)),
            button_kind::HOLD => Ok(ButtonInput::Hold(gather_from(self.gather)?)),
            button_kind::RELEASE => Ok(ButtonInput::Release(gather_from(self.gather)?)),
            other => Err(MessageError::OutOfRange {
                field: "kind",
                value: u64::from(other),
            }),
        }
    }
}

/// The codes of [`ScreenMsg::content`].
pub mod screen_content {
    pub const BLANK: u8 = 0;
    /// The whole task (preview or task gathering).
    pub const TASK: u8 = 1;
    /// The current state with its last and next actions.
    pub const STATE: u8 = 2;
    /// The robot's target (or that it is not moving).
    pub const ROBOT: u8 = 3;
}

/// What the screen shows, published by the task server whenever it changes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend)]
#[type_name("aware.Screen.v1")]
#[repr(C)]
pub struct ScreenMsg {
    /// The event this screen follows.
    pub seq: u64,
    pub t_ns: u64,
    /// One of [`screen_content`].
    pub content: u8,
    /// The colour of the last action, or [`NO_COLOUR`].
    pub last_colour: u8,
    /// The robot's target, or [`NO_COLOUR`] if it is not moving.
    pub robot_target: u8,
    /// Whose turn it is in `state`: 0 the robot's, 1 the human's, 2 none (the goal).
    pub turn: u8,
    pub state: u16,
    /// Colours of the next actions from `state`.
    #[schemars(with = "Vec<u8>")]
    pub next_colours: StaticVec<u8, 9>,
}

/// The codes of [`RobotMotionMsg::kind`].
pub mod motion_kind {
    pub const MOTION_START: u8 = 0;
    pub const PRESS: u8 = 1;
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
    /// One of [`motion_kind`].
    pub kind: u8,
    pub colour: u8,
    pub duration_ns: u64,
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

/// The codes of [`SaAssessmentMsg::missing`].
pub mod missing_piece {
    pub const NONE: u8 = 0;
    pub const STATE: u8 = 1;
    pub const TASK: u8 = 2;
    pub const ROBOT: u8 = 3;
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
    /// One of [`missing_piece`].
    pub missing: u8,
}

/// What the arbiter tells the human.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend)]
#[type_name("aware.Intervention.v1")]
#[repr(C)]
pub struct InterventionMsg {
    pub seq: u64,
    pub t_ns: u64,
    /// One of [`missing_piece`]: what is shown.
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
            shows: match kind {
                GatherKind::State => missing_piece::STATE,
                GatherKind::Task => missing_piece::TASK,
                GatherKind::Robot => missing_piece::ROBOT,
            },
            ..Default::default()
        }
    }

    /// What it shows (a checked code).
    pub fn kind(&self) -> Result<GatherKind, MessageError> {
        match self.shows {
            missing_piece::STATE => Ok(GatherKind::State),
            missing_piece::TASK => Ok(GatherKind::Task),
            missing_piece::ROBOT => Ok(GatherKind::Robot),
            other => Err(MessageError::OutOfRange {
                field: "shows",
                value: u64::from(other),
            }),
        }
    }
}

/// The codes of [`ControlMsg::kind`].
pub mod control_kind {
    /// The launcher: every process is ready, begin the session.
    pub const START: u8 = 0;
    /// The task server: the last episode has ended.
    pub const SESSION_END: u8 = 1;
}

/// Session control between the launcher and the task server.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend,
)]
#[type_name("aware.Control.v1")]
#[repr(C)]
pub struct ControlMsg {
    /// One of [`control_kind`].
    pub kind: u8,
    /// Events published so far (with SESSION_END).
    pub events: u64,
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

/// A ping or pong of the latency benchmark's floor measurement.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend,
)]
#[type_name("aware.BenchPing.v1")]
#[repr(C)]
pub struct BenchPingMsg {
    pub seq: u64,
    pub sent_ns: u64,
}

/// The answer to a [`BenchPingMsg`].
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend,
)]
#[type_name("aware.BenchPong.v1")]
#[repr(C)]
pub struct BenchPongMsg {
    pub seq: u64,
    pub sent_ns: u64,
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
        ] {
            let m = ButtonMsg::new(5, 6, input);
            round_trip(&m);
            assert_eq!(m.input().unwrap(), input);
        }

        let mut screen = ScreenMsg {
            seq: 9,
            t_ns: 10,
            content: screen_content::STATE,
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
            kind: motion_kind::PRESS,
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
            missing: missing_piece::ROBOT,
        });
        let mut iv = InterventionMsg {
            seq: 1,
            t_ns: 2,
            shows: missing_piece::STATE,
            state: 3,
            ..Default::default()
        };
        iv.colours.push(5).unwrap();
        round_trip(&iv);
        round_trip(&ControlMsg {
            kind: control_kind::SESSION_END,
            events: 1234,
        });
        round_trip(&BenchPingMsg { seq: 3, sent_ns: 4 });
        round_trip(&BenchPongMsg { seq: 3, sent_ns: 4 });
        round_trip(&ReadyMsg {
            pid: 77,
            name: "belief".try_into().unwrap(),
        });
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
                <BenchPingMsg as iceoryx2::prelude::ZeroCopySend>::type_name(),
                <BenchPongMsg as iceoryx2::prelude::ZeroCopySend>::type_name(),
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
