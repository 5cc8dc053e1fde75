//! The named form of every message: what a person reads (`aware topic echo`, `aware export
//! --mcap-json`, a viewer). The wire form carries codes (`"colour": 4`); the named form says
//! `"colour": "light_blue"`, keys each action's probability by its name, and leaves out the
//! fields an event kind does not use. Each named form has its JSON Schema (derived, so it
//! cannot drift from the form). A message whose codes are out of range has no named form: the
//! error names the field.

use std::collections::BTreeMap;

use aware_core::rules::{HumanAction, Screen, ScreenContent};
use aware_core::sa::MissingPiece;
use schemars::JsonSchema;
use serde::Serialize;

use crate::log::{ActorName, ColourName, EventKind, GatherName, TaskRecord};
use crate::messages::{
    ActionPredictionMsg, BeliefEstimateMsg, ButtonInput, ButtonMsg, Code, ControlKind, ControlMsg,
    ExperimenterKind, ExperimenterMsg, InterventionMsg, MessageError, MotionKind, ReadyMsg,
    RobotMotionMsg, SaAssessmentMsg, ScreenMsg, TaskEventMsg, TaskGraphMsg,
};

/// A message's named form.
pub trait Named {
    type View: Serialize + JsonSchema;
    /// The named form, or the field whose code is out of range.
    fn named(&self) -> Result<Self::View, MessageError>;
}

/// A task for one episode.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct TaskView {
    pub participant: u32,
    pub episode: u32,
    #[serde(flatten)]
    pub task: TaskRecord,
}

impl Named for TaskGraphMsg {
    type View = TaskView;
    fn named(&self) -> Result<TaskView, MessageError> {
        Ok(TaskView {
            participant: self.participant,
            episode: self.episode,
            task: TaskRecord::from(&self.to_task()?),
        })
    }
}

/// One event of the sequenced stream, as the session log writes it (its kind and the fields
/// of that kind), with the time its input arrived.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct EventView {
    pub seq: u64,
    pub t_ns: u64,
    pub input_ns: u64,
    pub participant: u32,
    pub episode: u32,
    #[serde(flatten)]
    pub event: EventKind,
}

impl Named for TaskEventMsg {
    type View = EventView;
    fn named(&self) -> Result<EventView, MessageError> {
        Ok(EventView {
            seq: self.seq,
            t_ns: self.t_ns,
            input_ns: self.input_ns,
            participant: self.participant,
            episode: self.episode,
            event: self.to_event()?.into(),
        })
    }
}

/// What a board reports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum InputView {
    Press { colour: ColourName },
    Hold { gather: GatherName },
    Release { gather: GatherName },
    Leave,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct ButtonView {
    pub seq: u64,
    pub t_ns: u64,
    #[serde(flatten)]
    pub input: InputView,
}

impl From<InputView> for ButtonInput {
    fn from(v: InputView) -> Self {
        match v {
            InputView::Press { colour } => ButtonInput::Press(colour.into()),
            InputView::Hold { gather } => ButtonInput::Hold(gather.into()),
            InputView::Release { gather } => ButtonInput::Release(gather.into()),
            InputView::Leave => ButtonInput::Leave,
        }
    }
}

/// A board input as another language writes it (the Zenoh bridge's JSON import of
/// `aware/board/buttons`): the named form, whose counter and time the bridge fills in when
/// they are left out — `{"kind": "press", "colour": "red"}`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, JsonSchema)]
pub struct ButtonJson {
    #[serde(default)]
    pub seq: Option<u64>,
    #[serde(default)]
    pub t_ns: Option<u64>,
    #[serde(flatten)]
    pub input: InputView,
}

impl ButtonJson {
    /// Parses a named button input (`kind`: press with `colour`, hold or release with
    /// `gather`, or leave).
    pub fn parse(bytes: &[u8]) -> Result<ButtonJson, String> {
        serde_json::from_slice(bytes).map_err(|e| e.to_string())
    }

    /// The message, with `seq` and `t_ns` where the input left them out.
    pub fn message(&self, seq: u64, t_ns: u64) -> ButtonMsg {
        ButtonMsg::new(
            self.seq.unwrap_or(seq),
            self.t_ns.unwrap_or(t_ns),
            self.input.into(),
        )
    }
}

impl Named for ButtonMsg {
    type View = ButtonView;
    fn named(&self) -> Result<ButtonView, MessageError> {
        let input = match self.input()? {
            ButtonInput::Press(c) => InputView::Press { colour: c.into() },
            ButtonInput::Hold(k) => InputView::Hold { gather: k.into() },
            ButtonInput::Release(k) => InputView::Release { gather: k.into() },
            ButtonInput::Leave => InputView::Leave,
        };
        Ok(ButtonView {
            seq: self.seq,
            t_ns: self.t_ns,
            input,
        })
    }
}

/// What a display shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ContentName {
    Blank,
    Task,
    State,
    Robot,
}

impl From<ScreenContent> for ContentName {
    fn from(c: ScreenContent) -> Self {
        match c {
            ScreenContent::Blank => ContentName::Blank,
            ScreenContent::Task => ContentName::Task,
            ScreenContent::State => ContentName::State,
            ScreenContent::Robot => ContentName::Robot,
        }
    }
}

/// The screen: what it shows, the state with whose turn it is (none: the goal), the last
/// action's colour and the next ones, the robot's target while it moves.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct ScreenView {
    pub seq: u64,
    pub t_ns: u64,
    pub content: ContentName,
    pub state: u16,
    pub turn: Option<ActorName>,
    pub last_colour: Option<ColourName>,
    pub next_colours: Vec<ColourName>,
    pub robot_target: Option<ColourName>,
}

impl Named for ScreenMsg {
    type View = ScreenView;
    fn named(&self) -> Result<ScreenView, MessageError> {
        let s = Screen::try_from(self)?;
        Ok(ScreenView {
            seq: self.seq,
            t_ns: self.t_ns,
            content: s.content.into(),
            state: s.state.0,
            turn: s.turn.map(ActorName::from),
            last_colour: s.last_colour.map(ColourName::from),
            next_colours: s.next_colours.iter().map(|&c| c.into()).collect(),
            robot_target: s.robot_target.map(ColourName::from),
        })
    }
}

/// The arm: a motion towards a button begins (with how long it takes), or it presses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum MotionView {
    MotionStart {
        target: ColourName,
        duration_ns: u64,
    },
    Press {
        colour: ColourName,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct RobotMotionView {
    pub seq: u64,
    pub t_ns: u64,
    #[serde(flatten)]
    pub motion: MotionView,
}

impl Named for RobotMotionMsg {
    type View = RobotMotionView;
    fn named(&self) -> Result<RobotMotionView, MessageError> {
        let colour = aware_core::task::Colour::from_code("colour", self.colour)?.into();
        let motion = match MotionKind::from_code("kind", self.kind)? {
            MotionKind::MotionStart => MotionView::MotionStart {
                target: colour,
                duration_ns: self.duration_ns,
            },
            MotionKind::Press => MotionView::Press { colour },
        };
        Ok(RobotMotionView {
            seq: self.seq,
            t_ns: self.t_ns,
            motion,
        })
    }
}

/// The filter's estimate: the probability of each state (by index), the mean certainty, the
/// probability that each edge's button is known (by edge index), that the robot's choice is.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct EstimateView {
    pub seq: u64,
    pub t_ns: u64,
    pub p_state: Vec<f64>,
    pub alpha_s_mean: f64,
    pub p_edge_known: Vec<f64>,
    pub p_robot_known: f64,
}

impl Named for BeliefEstimateMsg {
    type View = EstimateView;
    fn named(&self) -> Result<EstimateView, MessageError> {
        Ok(EstimateView {
            seq: self.seq,
            t_ns: self.t_ns,
            p_state: self.p_state.iter().copied().collect(),
            alpha_s_mean: self.alpha_s_mean,
            p_edge_known: self.p_edge_known.iter().copied().collect(),
            p_robot_known: self.p_robot_known,
        })
    }
}

/// The filter's prediction of the human's next action: each action's probability by its name
/// (`red` … `brown`, `gather_task`, `gather_state`, `gather_robot`).
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct PredictionView {
    pub seq: u64,
    pub t_ns: u64,
    pub p_action: BTreeMap<String, f64>,
}

impl Named for ActionPredictionMsg {
    type View = PredictionView;
    fn named(&self) -> Result<PredictionView, MessageError> {
        Ok(PredictionView {
            seq: self.seq,
            t_ns: self.t_ns,
            p_action: HumanAction::all()
                .map(|a| (a.name().to_string(), self.p_action[a.index()]))
                .collect(),
        })
    }
}

/// A piece of situation awareness.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PieceName {
    None,
    State,
    Task,
    Robot,
}

impl From<MissingPiece> for PieceName {
    fn from(p: MissingPiece) -> Self {
        match p {
            MissingPiece::None => PieceName::None,
            MissingPiece::State => PieceName::State,
            MissingPiece::Task => PieceName::Task,
            MissingPiece::Robot => PieceName::Robot,
        }
    }
}

/// The regret that knowing each piece would remove (mistakes).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct VoiView {
    pub state: f64,
    pub task: f64,
    pub robot: f64,
}

/// The arbiter's assessment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct AssessmentView {
    pub seq: u64,
    pub t_ns: u64,
    pub regret: f64,
    pub p_aware: f64,
    pub aware: bool,
    pub missing: PieceName,
    pub voi: VoiView,
}

impl Named for SaAssessmentMsg {
    type View = AssessmentView;
    fn named(&self) -> Result<AssessmentView, MessageError> {
        if self.aware > 1 {
            return Err(MessageError::OutOfRange {
                field: "aware",
                value: u64::from(self.aware),
            });
        }
        Ok(AssessmentView {
            seq: self.seq,
            t_ns: self.t_ns,
            regret: self.regret,
            p_aware: self.p_aware,
            aware: self.aware == 1,
            missing: MissingPiece::from_code("missing", self.missing)?.into(),
            voi: VoiView {
                state: self.voi[0],
                task: self.voi[1],
                robot: self.voi[2],
            },
        })
    }
}

/// What the arbiter shows the human, after the event `seq`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct InterventionView {
    pub seq: u64,
    pub t_ns: u64,
    pub shows: GatherName,
}

impl Named for InterventionMsg {
    type View = InterventionView;
    fn named(&self) -> Result<InterventionView, MessageError> {
        Ok(InterventionView {
            seq: self.seq,
            t_ns: self.t_ns,
            shows: GatherName::from(self.kind()?),
        })
    }
}

/// Session control.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ControlName {
    /// Every process is ready: the session begins.
    Start,
    /// The last episode has ended.
    SessionEnd,
    /// The experimenter paused the session (before its next episode).
    Paused,
    /// The experimenter resumed it.
    Resumed,
    /// The launcher wakes its own loop: a child exited.
    ChildExited,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct ControlView {
    pub kind: ControlName,
    /// Events published so far (with `session_end`).
    pub events: u64,
}

impl Named for ControlMsg {
    type View = ControlView;
    fn named(&self) -> Result<ControlView, MessageError> {
        let kind = if self.kind == ControlMsg::CHILD_EXITED {
            ControlName::ChildExited
        } else {
            match ControlKind::from_code("kind", self.kind)? {
                ControlKind::Start => ControlName::Start,
                ControlKind::SessionEnd => ControlName::SessionEnd,
                ControlKind::Paused => ControlName::Paused,
                ControlKind::Resumed => ControlName::Resumed,
            }
        };
        Ok(ControlView {
            kind,
            events: self.events,
        })
    }
}

/// What the experimenter asked or marked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ExperimenterName {
    Pause,
    Resume,
    Mark,
}

#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct ExperimenterView {
    pub seq: u64,
    pub t_ns: u64,
    pub after_seq: u64,
    pub kind: ExperimenterName,
    pub note: String,
}

impl Named for ExperimenterMsg {
    type View = ExperimenterView;
    fn named(&self) -> Result<ExperimenterView, MessageError> {
        Ok(ExperimenterView {
            seq: self.seq,
            t_ns: self.t_ns,
            after_seq: self.after_seq,
            kind: match self.kind()? {
                ExperimenterKind::Pause => ExperimenterName::Pause,
                ExperimenterKind::Resume => ExperimenterName::Resume,
                ExperimenterKind::Mark => ExperimenterName::Mark,
            },
            note: self.note.to_string(),
        })
    }
}

/// A process says its ports are up.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct ReadyView {
    pub pid: u32,
    pub name: String,
}

impl Named for ReadyMsg {
    type View = ReadyView;
    fn named(&self) -> Result<ReadyView, MessageError> {
        Ok(ReadyView {
            pid: self.pid,
            name: self.name.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aware_core::rules::{Event, GatherKind};
    use aware_core::task::Colour;

    #[test]
    fn codes_become_words_and_a_bad_code_names_its_field() {
        let press = TaskEventMsg::from_event(
            7,
            1_000,
            1,
            2,
            &Event::HumanPress {
                colour: Colour::LightBlue,
            },
        );
        let v = serde_json::to_value(press.named().unwrap()).unwrap();
        assert_eq!(v["kind"], "human_press");
        assert_eq!(v["colour"], "light_blue");
        assert_eq!(v["seq"], 7);
        assert!(v.get("gather").is_none(), "{v}");

        let mut bad = ButtonMsg::new(0, 0, ButtonInput::Press(Colour::Red));
        bad.colour = 42;
        let e = bad.named().unwrap_err();
        assert_eq!(e.to_string(), "colour = 42 is out of range");

        let hold = ButtonMsg::new(1, 2, ButtonInput::Hold(GatherKind::State));
        let v = serde_json::to_value(hold.named().unwrap()).unwrap();
        assert_eq!(
            (v["kind"].as_str(), v["gather"].as_str()),
            (Some("hold"), Some("state"))
        );

        let mut p = ActionPredictionMsg::default();
        p.p_action[HumanAction::Gather(GatherKind::Task).index()] = 0.75;
        let v = serde_json::to_value(p.named().unwrap()).unwrap();
        assert_eq!(v["p_action"]["gather_task"], 0.75);
        assert_eq!(v["p_action"].as_object().unwrap().len(), 12);

        let a = SaAssessmentMsg {
            missing: MissingPiece::Task.code(),
            voi: [0.0, 0.5, 0.0],
            ..Default::default()
        };
        let v = serde_json::to_value(a.named().unwrap()).unwrap();
        assert_eq!(v["missing"], "task");
        assert_eq!(v["aware"], false);
        assert_eq!(v["voi"]["task"], 0.5);
    }

    #[test]
    fn each_named_schema_lists_the_words() {
        let schema = serde_json::to_string(&schemars::schema_for!(EventView)).unwrap();
        for word in ["human_press", "light_blue", "gather_start", "episode_end"] {
            assert!(schema.contains(word), "{word} in {schema}");
        }
        let schema = serde_json::to_string(&schemars::schema_for!(AssessmentView)).unwrap();
        assert!(schema.contains("\"robot\""), "{schema}");
    }
}
