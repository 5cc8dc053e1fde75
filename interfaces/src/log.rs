//! The JSON Lines session log: the interchange format of aware (`aware simulate` writes it,
//! `aware eval` reads it, a lab converts its own recordings into it). Its JSON Schema is
//! `interfaces/schema/session-log.schema.json`; the README documents it.
//!
//! One JSON object per line, told apart by `"type"`:
//! - `header` (first line): format name and version, what made the log;
//! - `participant` (optional): a participant's strategy and parameters;
//! - `episode`: the task graph and both boards of one episode, before its events;
//! - `event`: one sequenced event of an episode; human actions may carry the participant's
//!   `policy` (probability of each of the 12 actions), `p_wait` and internal `belief`, which
//!   only a simulator knows: they are optional, and nothing else depends on them.
//!
//! Unknown fields are ignored, so that a lab may carry its own; unknown `type`s, `kind`s,
//! colours and gathering kinds are errors.

use std::collections::BTreeMap;
use std::io::{BufRead, Write};

use aware_core::Decision;
use aware_core::participant::BeliefSnapshot;
use aware_core::record::{EpisodeRecord, LoggedEvent};
use aware_core::rules::{Event, GatherKind, HumanAction};
use aware_core::task::{
    Actor, BoardLayout, Colour, Edge, EdgeId, StateId, TaskError, TaskGraph, TaskSpec,
};
use serde::{Deserialize, Serialize};

/// The value of `header.format`.
pub const LOG_FORMAT: &str = "aware.session-log";
/// The version of the format this build reads and writes.
pub const LOG_VERSION: u32 = 1;

/// One line of the log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum LogLine {
    Header(HeaderLine),
    Participant(ParticipantLine),
    Episode(EpisodeLine),
    Event(EventLine),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeaderLine {
    pub format: String,
    pub version: u32,
    /// What wrote the log, e.g. `aware 0.1.0 simulate`.
    #[serde(default)]
    pub created_by: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// How the log was made (any JSON; the simulator writes its whole configuration).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<serde_json::Value>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticipantLine {
    pub participant: u32,
    /// The simulated participant's model (`memory_limited`, `habitual`, `chunked`, `spatial`,
    /// `rehearsal`); absent in logs of people and in logs written before there were two models
    /// (then: `memory_limited`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strategy: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params: Option<serde_json::Value>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeLine {
    pub participant: u32,
    pub episode: u32,
    #[serde(default)]
    pub habituation: bool,
    pub start_ns: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task_seed: Option<u64>,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub timed_out: bool,
    pub task: TaskRecord,
}

/// A task graph as data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct TaskRecord {
    pub n_states: usize,
    pub start: u16,
    pub goal: u16,
    pub edges: Vec<EdgeRecord>,
    /// The colour of each human button, row by row.
    pub human_board: Vec<ColourName>,
    /// The colour of each robot button, row by row.
    pub robot_board: Vec<ColourName>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct EdgeRecord {
    pub from: u16,
    pub to: u16,
    pub actor: ActorName,
    pub colour: ColourName,
}

// The log keeps serde mirrors of the core's enumerations rather than deriving serde in the
// core: the core serialises only its configuration (see ARCHITECTURE.md), and the mirrors are
// the log's own vocabulary, which its JSON Schema lists. Their names are the core's (`name()`),
// which a test checks, so the two never drift apart.
macro_rules! mirror {
    ($(#[$doc:meta])* $name:ident = $core:ident { $($variant:ident),* $(,)? }) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
        #[serde(rename_all = "snake_case")]
        pub enum $name {
            $($variant),*
        }

        impl From<$core> for $name {
            fn from(v: $core) -> Self {
                match v {
                    $($core::$variant => $name::$variant),*
                }
            }
        }

        impl From<$name> for $core {
            fn from(v: $name) -> Self {
                match v {
                    $($name::$variant => $core::$variant),*
                }
            }
        }
    };
}

mirror! {
    /// A colour by its name in the log.
    ColourName = Colour {
        Red, Orange, Yellow, Green, LightBlue, DarkBlue, Purple, Rose, Brown,
    }
}

mirror! {
    /// Who pressed, by name in the log.
    ActorName = Actor { Robot, Human }
}

mirror! {
    /// A gathering button by its name in the log.
    GatherName = GatherKind { Task, State, Robot }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventLine {
    pub participant: u32,
    pub episode: u32,
    /// Position in the participant's authoritative event stream (strictly increasing).
    pub seq: u64,
    pub t_ns: u64,
    #[serde(flatten)]
    pub kind: EventKind,
    /// The participant's probability of each action, given that it acted (simulator only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy: Option<BTreeMap<String, f64>>,
    /// The participant's probability of waiting instead (simulator only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p_wait: Option<f64>,
    /// The participant's internal belief when it acted (simulator only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub belief: Option<BeliefRecord>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum EventKind {
    PreviewStart,
    PreviewEnd,
    HumanPress {
        colour: ColourName,
    },
    Mistake {
        state: u16,
        colour: ColourName,
    },
    GatherStart {
        gather: GatherName,
    },
    GatherDisplay {
        gather: GatherName,
    },
    GatherEnd {
        gather: GatherName,
    },
    Shown {
        gather: GatherName,
    },
    RobotMotionStart {
        target: ColourName,
        duration_ns: u64,
    },
    RobotPress {
        colour: ColourName,
    },
    Transition {
        edge: u16,
        from: u16,
        to: u16,
        actor: ActorName,
    },
    EpisodeEnd {
        mistakes: u32,
        duration_ns: u64,
        score: f64,
    },
    /// The session ended before this episode's goal (the person left).
    Aborted {
        mistakes: u32,
        duration_ns: u64,
    },
}

impl From<Event> for EventKind {
    fn from(e: Event) -> Self {
        match e {
            Event::PreviewStart => EventKind::PreviewStart,
            Event::PreviewEnd => EventKind::PreviewEnd,
            Event::HumanPress { colour } => EventKind::HumanPress {
                colour: colour.into(),
            },
            Event::Mistake { state, colour } => EventKind::Mistake {
                state: state.0,
                colour: colour.into(),
            },
            Event::GatherStart { kind } => EventKind::GatherStart {
                gather: kind.into(),
            },
            Event::GatherDisplay { kind } => EventKind::GatherDisplay {
                gather: kind.into(),
            },
            Event::GatherEnd { kind } => EventKind::GatherEnd {
                gather: kind.into(),
            },
            Event::Shown { kind } => EventKind::Shown {
                gather: kind.into(),
            },
            Event::RobotMotionStart {
                target,
                duration_ns,
            } => EventKind::RobotMotionStart {
                target: target.into(),
                duration_ns,
            },
            Event::RobotPress { colour } => EventKind::RobotPress {
                colour: colour.into(),
            },
            Event::Transition {
                edge,
                from,
                to,
                actor,
            } => EventKind::Transition {
                edge: edge.0,
                from: from.0,
                to: to.0,
                actor: actor.into(),
            },
            Event::EpisodeEnd {
                mistakes,
                duration_ns,
                score,
            } => EventKind::EpisodeEnd {
                mistakes,
                duration_ns,
                score,
            },
            Event::Aborted {
                mistakes,
                duration_ns,
            } => EventKind::Aborted {
                mistakes,
                duration_ns,
            },
        }
    }
}

impl EventKind {
    /// The core event, checked against `task` (states and edges must exist and agree).
    pub fn to_event(self, task: &TaskGraph) -> Result<Event, String> {
        let state = |s: u16| {
            if usize::from(s) < task.n_states() {
                Ok(StateId(s))
            } else {
                Err(format!(
                    "state {s} does not exist (the task has states 0..{})",
                    task.n_states()
                ))
            }
        };
        Ok(match self {
            EventKind::PreviewStart => Event::PreviewStart,
            EventKind::PreviewEnd => Event::PreviewEnd,
            EventKind::HumanPress { colour } => Event::HumanPress {
                colour: colour.into(),
            },
            EventKind::Mistake { state: s, colour } => Event::Mistake {
                state: state(s)?,
                colour: colour.into(),
            },
            EventKind::GatherStart { gather } => Event::GatherStart {
                kind: gather.into(),
            },
            EventKind::GatherDisplay { gather } => Event::GatherDisplay {
                kind: gather.into(),
            },
            EventKind::GatherEnd { gather } => Event::GatherEnd {
                kind: gather.into(),
            },
            EventKind::Shown { gather } => Event::Shown {
                kind: gather.into(),
            },
            EventKind::RobotMotionStart {
                target,
                duration_ns,
            } => Event::RobotMotionStart {
                target: target.into(),
                duration_ns,
            },
            EventKind::RobotPress { colour } => Event::RobotPress {
                colour: colour.into(),
            },
            EventKind::Transition {
                edge,
                from,
                to,
                actor: a,
            } => {
                let (from, to) = (state(from)?, state(to)?);
                let Some(e) = task.edges().get(usize::from(edge)) else {
                    return Err(format!(
                        "edge {edge} does not exist (the task has edges 0..{})",
                        task.edges().len()
                    ));
                };
                if e.from != from || e.to != to || e.actor != Actor::from(a) {
                    return Err(format!(
                        "transition {from} -> {to} by the {} does not match edge {edge} ({} -> {} by the {})",
                        Actor::from(a),
                        e.from,
                        e.to,
                        e.actor
                    ));
                }
                Event::Transition {
                    edge: EdgeId(edge),
                    from,
                    to,
                    actor: a.into(),
                }
            }
            EventKind::EpisodeEnd {
                mistakes,
                duration_ns,
                score,
            } => Event::EpisodeEnd {
                mistakes,
                duration_ns,
                score,
            },
            EventKind::Aborted {
                mistakes,
                duration_ns,
            } => Event::Aborted {
                mistakes,
                duration_ns,
            },
        })
    }
}

/// The participant's internal belief (see [`BeliefSnapshot`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BeliefRecord {
    /// `[state, probability]` pairs.
    pub states: Vec<(u16, f64)>,
    pub mu_s: u16,
    pub alpha_s: f64,
    /// Edges of the chosen path.
    pub path: Vec<u16>,
    pub memory: Vec<MemoryRecord>,
    pub robot_target: Option<ColourName>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MemoryRecord {
    pub edge: u16,
    pub colour: ColourName,
    pub confidence: f64,
}

impl From<&BeliefSnapshot> for BeliefRecord {
    fn from(b: &BeliefSnapshot) -> Self {
        BeliefRecord {
            states: b.states.iter().map(|&(s, p)| (s.0, p)).collect(),
            mu_s: b.mu_s.0,
            alpha_s: b.alpha_s,
            path: b.path.iter().map(|e| e.0).collect(),
            memory: b
                .memory
                .iter()
                .map(|&(e, c, confidence)| MemoryRecord {
                    edge: e.0,
                    colour: c.into(),
                    confidence,
                })
                .collect(),
            robot_target: b.robot_target.map(Into::into),
        }
    }
}

impl BeliefRecord {
    fn to_snapshot(&self, task: &TaskGraph) -> Result<BeliefSnapshot, String> {
        let n = task.n_states();
        let m = task.edges().len();
        let state = |s: u16| {
            (usize::from(s) < n)
                .then_some(StateId(s))
                .ok_or_else(|| format!("belief names state {s}, the task has states 0..{n}"))
        };
        let edge = |e: u16| {
            (usize::from(e) < m)
                .then_some(EdgeId(e))
                .ok_or_else(|| format!("belief names edge {e}, the task has edges 0..{m}"))
        };
        Ok(BeliefSnapshot {
            states: self
                .states
                .iter()
                .map(|&(s, p)| Ok((state(s)?, p)))
                .collect::<Result<_, String>>()?,
            mu_s: state(self.mu_s)?,
            alpha_s: self.alpha_s,
            path: self
                .path
                .iter()
                .map(|&e| edge(e))
                .collect::<Result<_, _>>()?,
            memory: self
                .memory
                .iter()
                .map(|m| Ok((edge(m.edge)?, m.colour.into(), m.confidence)))
                .collect::<Result<_, String>>()?,
            robot_target: self.robot_target.map(Into::into),
        })
    }
}

impl From<&TaskGraph> for TaskRecord {
    fn from(t: &TaskGraph) -> Self {
        TaskRecord {
            n_states: t.n_states(),
            start: t.start().0,
            goal: t.goal().0,
            edges: t
                .edges()
                .iter()
                .map(|e| EdgeRecord {
                    from: e.from.0,
                    to: e.to.0,
                    actor: e.actor.into(),
                    colour: e.colour.into(),
                })
                .collect(),
            human_board: t.human_board().buttons.iter().map(|&c| c.into()).collect(),
            robot_board: t.robot_board().buttons.iter().map(|&c| c.into()).collect(),
        }
    }
}

/// Why a task record is not a task.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TaskRecordError {
    #[error("the {board} board has {len} buttons; a board has 9")]
    BoardSize { board: Actor, len: usize },
    #[error(transparent)]
    Invalid(#[from] TaskError),
}

impl TaskRecord {
    /// The validated task graph.
    pub fn to_task(&self) -> Result<TaskGraph, TaskRecordError> {
        let board = |who: Actor, colours: &[ColourName]| -> Result<BoardLayout, TaskRecordError> {
            let buttons: [Colour; 9] = colours
                .iter()
                .map(|&c| Colour::from(c))
                .collect::<Vec<_>>()
                .try_into()
                .map_err(|_| TaskRecordError::BoardSize {
                    board: who,
                    len: colours.len(),
                })?;
            Ok(BoardLayout { buttons })
        };
        Ok(TaskGraph::new(TaskSpec {
            n_states: self.n_states,
            start: StateId(self.start),
            goal: StateId(self.goal),
            edges: self
                .edges
                .iter()
                .map(|e| Edge {
                    from: StateId(e.from),
                    to: StateId(e.to),
                    actor: e.actor.into(),
                    colour: e.colour.into(),
                })
                .collect(),
            human_board: board(Actor::Human, &self.human_board)?,
            robot_board: board(Actor::Robot, &self.robot_board)?,
        })?)
    }
}

fn policy_record(d: &Decision) -> BTreeMap<String, f64> {
    HumanAction::all()
        .map(|a| (a.name().to_string(), d.policy[a.index()]))
        .collect()
}

/// Writes a whole log: the header, the participants, then each episode and its events.
/// `seq` numbers each participant's events from 0 across its episodes.
pub fn write_log<W: Write>(
    mut w: W,
    header: &HeaderLine,
    participants: &[ParticipantLine],
    episodes: &[EpisodeRecord],
) -> std::io::Result<()> {
    let mut line = |l: &LogLine| -> std::io::Result<()> {
        serde_json::to_writer(&mut w, l)?;
        w.write_all(b"\n")
    };
    line(&LogLine::Header(header.clone()))?;
    for p in participants {
        line(&LogLine::Participant(p.clone()))?;
    }
    let mut seq: BTreeMap<u32, u64> = BTreeMap::new();
    for ep in episodes {
        line(&LogLine::Episode(EpisodeLine {
            participant: ep.participant,
            episode: ep.index,
            habituation: ep.habituation,
            start_ns: ep.start_ns,
            task_seed: Some(ep.task_seed),
            timed_out: ep.timed_out,
            task: TaskRecord::from(&ep.task),
        }))?;
        let next = seq.entry(ep.participant).or_insert(0);
        for e in &ep.events {
            line(&LogLine::Event(EventLine {
                participant: ep.participant,
                episode: ep.index,
                seq: *next,
                t_ns: e.t_ns,
                kind: e.event.into(),
                policy: e.decision.as_ref().map(policy_record),
                p_wait: e.decision.as_ref().map(|d| d.p_wait),
                belief: e.decision.as_ref().map(|d| BeliefRecord::from(&d.belief)),
            }))?;
            *next += 1;
        }
    }
    Ok(())
}

/// A problem found while reading a log, at a 1-based line number.
#[derive(Debug, Clone, PartialEq)]
pub struct LogProblem {
    pub line: usize,
    pub message: String,
}

impl std::fmt::Display for LogProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "line {}: {}", self.line, self.message)
    }
}

/// A log as read: every episode that was whole and valid, and every problem found. An
/// episode with a bad line is skipped whole (and counted), the rest is kept.
#[derive(Debug, Clone, Default)]
pub struct LoadedLog {
    pub header: Option<HeaderLine>,
    pub participants: Vec<ParticipantLine>,
    pub episodes: Vec<EpisodeRecord>,
    pub problems: Vec<LogProblem>,
    /// (participant, episode) of every skipped episode.
    pub skipped: Vec<(u32, u32)>,
    pub lines: usize,
}

struct Building {
    record: EpisodeRecord,
    bad: bool,
    last_seq: Option<u64>,
}

/// Reads a log, keeping every valid episode and recording every problem with its line.
pub fn read_log<R: BufRead>(reader: R) -> std::io::Result<LoadedLog> {
    let mut log = LoadedLog::default();
    let mut open: BTreeMap<(u32, u32), Building> = BTreeMap::new();
    let mut order: Vec<(u32, u32)> = Vec::new();
    let mut last_seq: BTreeMap<u32, u64> = BTreeMap::new();
    // Lines as bytes: a line that is not UTF-8 is a problem of that line, not of the log.
    for (i, line) in reader.split(b'\n').enumerate() {
        let line_no = i + 1;
        let bytes = line?;
        log.lines = line_no;
        let bytes = bytes.strip_suffix(b"\r").unwrap_or(&bytes);
        let text = match std::str::from_utf8(bytes) {
            Ok(text) => text,
            Err(e) => {
                let whose = mark_bad(&mut open, &String::from_utf8_lossy(bytes));
                push(
                    &mut log.problems,
                    line_no,
                    format!(
                        "not valid UTF-8 (at byte {} of the line){whose}",
                        e.valid_up_to() + 1
                    ),
                );
                continue;
            }
        };
        if text.trim().is_empty() {
            continue;
        }
        let parsed: LogLine = match serde_json::from_str(text) {
            Ok(l) => l,
            Err(e) => {
                let whose = mark_bad(&mut open, text);
                push(
                    &mut log.problems,
                    line_no,
                    format!("{}{whose}", clean_serde_error(&e)),
                );
                continue;
            }
        };
        match parsed {
            LogLine::Header(h) => {
                if line_no != 1 && log.header.is_none() {
                    push(
                        &mut log.problems,
                        line_no,
                        "the header must be the first line".into(),
                    );
                }
                if h.format != LOG_FORMAT {
                    push(
                        &mut log.problems,
                        line_no,
                        format!("format is {:?}, expected {LOG_FORMAT:?}", h.format),
                    );
                } else if h.version != LOG_VERSION {
                    push(
                        &mut log.problems,
                        line_no,
                        format!(
                            "log format version {} is not supported (this build reads version {LOG_VERSION})",
                            h.version
                        ),
                    );
                }
                log.header = Some(h);
            }
            LogLine::Participant(p) => log.participants.push(p),
            LogLine::Episode(e) => {
                let key = (e.participant, e.episode);
                if open.contains_key(&key) {
                    push(
                        &mut log.problems,
                        line_no,
                        format!(
                            "participant {} episode {} appears twice",
                            e.participant, e.episode
                        ),
                    );
                    if let Some(b) = open.get_mut(&key) {
                        b.bad = true;
                    }
                    continue;
                }
                let (task, bad) = match e.task.to_task() {
                    Ok(t) => (t, false),
                    Err(err) => {
                        push(
                            &mut log.problems,
                            line_no,
                            format!(
                                "participant {} episode {}: invalid task: {err}",
                                e.participant, e.episode
                            ),
                        );
                        // A stand-in: the episode is skipped anyway.
                        (TaskGraph::single_press(), true)
                    }
                };
                order.push(key);
                open.insert(
                    key,
                    Building {
                        record: EpisodeRecord {
                            participant: e.participant,
                            index: e.episode,
                            habituation: e.habituation,
                            task_seed: e.task_seed.unwrap_or(0),
                            task,
                            start_ns: e.start_ns,
                            events: Vec::new(),
                            timed_out: e.timed_out,
                        },
                        bad,
                        last_seq: None,
                    },
                );
            }
            LogLine::Event(ev) => {
                let key = (ev.participant, ev.episode);
                let Some(b) = open.get_mut(&key) else {
                    push(
                        &mut log.problems,
                        line_no,
                        format!(
                            "event for participant {} episode {}, which has no episode line before it",
                            ev.participant, ev.episode
                        ),
                    );
                    continue;
                };
                if b.bad {
                    continue;
                }
                match check_event(b, &ev, last_seq.get(&ev.participant).copied()) {
                    Ok(logged) => {
                        b.last_seq = Some(ev.seq);
                        last_seq.insert(ev.participant, ev.seq);
                        b.record.events.push(logged);
                    }
                    Err(msg) => {
                        b.bad = true;
                        push(
                            &mut log.problems,
                            line_no,
                            format!(
                                "participant {} episode {} seq {}: {msg}",
                                ev.participant, ev.episode, ev.seq
                            ),
                        );
                    }
                }
            }
        }
    }
    if log.header.is_none() {
        log.problems.push(LogProblem {
            line: 1,
            message: format!(
                "no header line (expected {{\"type\":\"header\",\"format\":\"{LOG_FORMAT}\",...}})"
            ),
        });
    }
    for key in order {
        if let Some(b) = open.remove(&key) {
            if b.bad {
                log.skipped.push(key);
            } else {
                log.episodes.push(b.record);
            }
        }
    }
    Ok(log)
}

/// Attributes a bad line to its episode, if its ids can still be read, and marks that episode
/// bad; returns the attribution for the message.
fn mark_bad(open: &mut BTreeMap<(u32, u32), Building>, text: &str) -> String {
    let ids = serde_json::from_str::<serde_json::Value>(text)
        .ok()
        .and_then(|v| {
            Some((
                v.get("participant")?.as_u64()? as u32,
                v.get("episode")?.as_u64()? as u32,
            ))
        });
    match ids {
        Some((p, k)) => {
            if let Some(b) = open.get_mut(&(p, k)) {
                b.bad = true;
            }
            format!(" (participant {p}, episode {k})")
        }
        None => String::new(),
    }
}

fn push(problems: &mut Vec<LogProblem>, line: usize, message: String) {
    problems.push(LogProblem { line, message });
}

fn check_event(
    b: &Building,
    ev: &EventLine,
    stream_seq: Option<u64>,
) -> Result<LoggedEvent, String> {
    if let Some(prev) = stream_seq
        && ev.seq <= prev
    {
        return Err(format!("seq {} is not after the previous {prev}", ev.seq));
    }
    if let Some(prev) = b.record.events.last()
        && ev.t_ns < prev.t_ns
    {
        return Err(format!(
            "event at {} ns is earlier than the previous one at {} ns (events out of order)",
            ev.t_ns, prev.t_ns
        ));
    }
    let task = &b.record.task;
    let event = ev.kind.to_event(task)?;
    let decision = match (&ev.policy, &ev.belief) {
        (None, _) => None,
        (Some(policy), belief) => {
            let mut p = [0.0; HumanAction::COUNT];
            for (name, &v) in policy {
                let a = HumanAction::from_name(name)
                    .ok_or_else(|| format!("policy names unknown action {name:?}"))?;
                // A writer's rounding (1 − p_wait below the one action's share) is not an
                // error: within 1e-9 of [0, 1] is taken as its end.
                if !(-1e-9..=1.0 + 1e-9).contains(&v) {
                    return Err(format!(
                        "policy probability of {name} is {v}, outside [0, 1]"
                    ));
                }
                p[a.index()] = v.clamp(0.0, 1.0);
            }
            let total: f64 = p.iter().sum();
            if (total - 1.0).abs() > 1e-6 {
                return Err(format!("policy probabilities sum to {total}, not 1"));
            }
            let snapshot = match belief {
                Some(b) => b.to_snapshot(task)?,
                None => BeliefSnapshot {
                    states: Vec::new(),
                    mu_s: task.start(),
                    alpha_s: 0.0,
                    path: Vec::new(),
                    memory: Vec::new(),
                    robot_target: None,
                },
            };
            let chosen = match event {
                Event::HumanPress { colour } => Some(HumanAction::Press(colour)),
                Event::GatherStart { kind } => Some(HumanAction::Gather(kind)),
                _ => None,
            };
            Some(Decision {
                chosen,
                policy: p,
                p_wait: ev.p_wait.unwrap_or(0.0),
                belief: snapshot,
            })
        }
    };
    Ok(LoggedEvent {
        t_ns: ev.t_ns,
        event,
        decision,
    })
}

/// serde_json appends "at line 1 column N" (of the one-line document); keep the column only.
fn clean_serde_error(e: &serde_json::Error) -> String {
    let text = e.to_string();
    match text.rfind(" at line ") {
        Some(i) => format!("{} (column {})", &text[..i], e.column()),
        None => text,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aware_core::sim::simulate;
    use aware_core::{SessionConfig, default_population};

    fn sample() -> (HeaderLine, Vec<EpisodeRecord>) {
        let config = SessionConfig {
            habituation_episodes: 1,
            episodes: 2,
            ..Default::default()
        };
        let episodes = simulate(&default_population()[..3], &config, 11).unwrap();
        let header = HeaderLine {
            format: LOG_FORMAT.into(),
            version: LOG_VERSION,
            created_by: "test".into(),
            seed: Some(11),
            config: None,
        };
        (header, episodes)
    }

    fn text(header: &HeaderLine, episodes: &[EpisodeRecord]) -> String {
        let mut buf = Vec::new();
        write_log(&mut buf, header, &[], episodes).unwrap();
        String::from_utf8(buf).unwrap()
    }

    #[test]
    fn a_log_round_trips_exactly() {
        let (header, episodes) = sample();
        let written = text(&header, &episodes);
        let log = read_log(written.as_bytes()).unwrap();
        assert!(log.problems.is_empty(), "{:?}", log.problems);
        assert_eq!(log.episodes.len(), episodes.len());
        // Floats are printed shortest-round-trip, so the records are equal bit for bit.
        for (i, (a, b)) in log.episodes.iter().zip(&episodes).enumerate() {
            assert!(a == b, "episode {i} differs after the round trip");
        }
        assert_eq!(text(&header, &log.episodes), written);
    }

    #[test]
    fn a_bad_line_names_its_line_and_only_its_episode_is_skipped() {
        let (header, episodes) = sample();
        let written = text(&header, &episodes);
        let mut lines: Vec<String> = written.lines().map(String::from).collect();
        // Break one event of the second episode: an unknown colour.
        let first_ep2 = lines
            .iter()
            .position(|l| l.contains("\"type\":\"episode\"") && l.contains("\"episode\":1"))
            .unwrap();
        let victim = (first_ep2 + 1..lines.len())
            .find(|&i| lines[i].contains("\"kind\":\"human_press\""))
            .unwrap();
        lines[victim] = lines[victim].replacen("\"colour\":\"", "\"colour\":\"ultra", 1);
        let broken = lines.join("\n");
        let log = read_log(broken.as_bytes()).unwrap();
        only_episode_1_1_is_skipped(&log, victim + 1, "unknown variant", episodes.len());
    }

    /// `log` has one problem, at `line`, saying `what` of participant 1's episode 1, which
    /// alone of `episodes` is skipped.
    fn only_episode_1_1_is_skipped(log: &LoadedLog, line: usize, what: &str, episodes: usize) {
        assert_eq!(log.problems.len(), 1, "{:?}", log.problems);
        let p = &log.problems[0];
        assert_eq!(p.line, line);
        assert!(p.message.contains(what), "{}", p.message);
        assert!(
            p.message.contains("participant 1, episode 1"),
            "{}",
            p.message
        );
        assert_eq!(log.skipped, vec![(1, 1)]);
        assert_eq!(log.episodes.len(), episodes - 1);
    }

    #[test]
    fn a_line_that_is_not_utf8_is_a_problem_of_its_line_and_its_episode_alone() {
        let (header, episodes) = sample();
        let written = text(&header, &episodes);
        let mut lines: Vec<Vec<u8>> = written.lines().map(|l| l.as_bytes().to_vec()).collect();
        let first_ep2 = lines
            .iter()
            .position(|l| {
                let l = String::from_utf8_lossy(l);
                l.contains("\"type\":\"episode\"") && l.contains("\"episode\":1")
            })
            .unwrap();
        let victim = first_ep2 + 2;
        // One byte that is not UTF-8 inside the event's kind.
        let at = lines[victim]
            .windows(6)
            .position(|w| w == b"\"kind\"")
            .unwrap()
            + 2;
        lines[victim][at] = 0xff;
        let broken = lines.join(&b'\n');
        let log = read_log(&broken[..]).unwrap();
        only_episode_1_1_is_skipped(&log, victim + 1, "not valid UTF-8", episodes.len());
    }

    #[test]
    fn events_out_of_order_and_unknown_states_are_reported() {
        let (header, episodes) = sample();
        let written = text(&header, &episodes[..1]);
        let mut lines: Vec<serde_json::Value> = written
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        let n = lines.len();
        lines[n - 1]["t_ns"] = serde_json::json!(0);
        let log = read_log(join(&lines).as_bytes()).unwrap();
        assert!(
            log.problems[0].message.contains("out of order"),
            "{:?}",
            log.problems
        );
        assert_eq!(log.problems[0].line, n);

        let mut lines: Vec<serde_json::Value> = written
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        let t = lines
            .iter()
            .position(|l| l["kind"] == "transition")
            .unwrap();
        lines[t]["to"] = serde_json::json!(99);
        let log = read_log(join(&lines).as_bytes()).unwrap();
        assert!(
            log.problems[0].message.contains("state 99 does not exist"),
            "{:?}",
            log.problems
        );
        assert_eq!(log.skipped.len(), 1);
    }

    #[test]
    fn a_policy_a_rounding_above_one_is_read_as_one_and_more_is_refused() {
        let (header, episodes) = sample();
        let written = text(&header, &episodes[..1]);
        let with = |v: f64| {
            let mut lines: Vec<serde_json::Value> = written
                .lines()
                .map(|l| serde_json::from_str(l).unwrap())
                .collect();
            let i = lines.iter().position(|l| l["policy"].is_object()).unwrap();
            let policy = lines[i]["policy"].as_object_mut().unwrap();
            for (name, p) in policy.iter_mut() {
                *p = serde_json::json!(if name == "gather_state" { v } else { 0.0 });
            }
            read_log(join(&lines).as_bytes()).unwrap()
        };
        let log = with(1.0000000000000002);
        assert!(log.problems.is_empty(), "{:?}", log.problems);
        let first = log.episodes[0]
            .events
            .iter()
            .find_map(|e| e.decision.as_ref())
            .unwrap();
        assert_eq!(
            first.policy[HumanAction::Gather(GatherKind::State).index()],
            1.0
        );
        let log = with(1.01);
        assert!(
            log.problems[0].message.contains("outside [0, 1]"),
            "{:?}",
            log.problems
        );
    }

    #[test]
    fn a_wrong_version_or_missing_header_is_reported() {
        let (mut header, episodes) = sample();
        header.version = 7;
        let log = read_log(text(&header, &episodes[..1]).as_bytes()).unwrap();
        assert!(
            log.problems[0]
                .message
                .contains("version 7 is not supported")
        );
        let log = read_log("".as_bytes()).unwrap();
        assert!(log.problems[0].message.contains("no header line"));
    }

    fn join(lines: &[serde_json::Value]) -> String {
        lines
            .iter()
            .map(|l| l.to_string())
            .collect::<Vec<_>>()
            .join("\n")
    }

    #[test]
    fn the_log_names_of_colours_actors_and_gathering_buttons_are_the_cores() {
        fn json<T: Serialize>(v: T) -> String {
            serde_json::to_value(v)
                .unwrap()
                .as_str()
                .unwrap()
                .to_string()
        }
        for c in Colour::ALL {
            assert_eq!(json(ColourName::from(c)), c.name());
        }
        for a in [Actor::Robot, Actor::Human] {
            assert_eq!(json(ActorName::from(a)), a.name());
        }
        for k in GatherKind::ALL {
            assert_eq!(json(GatherName::from(k)), k.name());
        }
    }

    #[test]
    fn the_json_schema_names_exactly_the_kinds_and_colours_of_this_build() {
        let schema: serde_json::Value =
            serde_json::from_str(include_str!("../schema/session-log.schema.json")).unwrap();
        let names = |v: &serde_json::Value| -> Vec<String> {
            v.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_str().unwrap().to_string())
                .collect()
        };
        let kinds = names(&schema["$defs"]["event"]["properties"]["kind"]["enum"]);
        let (header, episodes) = sample();
        let mut seen: Vec<String> = Vec::new();
        for line in text(&header, &episodes).lines() {
            let v: serde_json::Value = serde_json::from_str(line).unwrap();
            if let Some(k) = v["kind"].as_str()
                && !seen.iter().any(|s| s == k)
            {
                seen.push(k.to_string());
            }
        }
        for k in &seen {
            assert!(kinds.contains(k), "kind {k} is missing from the schema");
        }
        let all_kinds = [
            Event::PreviewStart,
            Event::PreviewEnd,
            Event::HumanPress {
                colour: Colour::Red,
            },
            Event::Mistake {
                state: StateId(0),
                colour: Colour::Red,
            },
            Event::GatherStart {
                kind: GatherKind::Task,
            },
            Event::GatherDisplay {
                kind: GatherKind::Task,
            },
            Event::GatherEnd {
                kind: GatherKind::Task,
            },
            Event::RobotMotionStart {
                target: Colour::Red,
                duration_ns: 0,
            },
            Event::RobotPress {
                colour: Colour::Red,
            },
            Event::Transition {
                edge: EdgeId(0),
                from: StateId(0),
                to: StateId(1),
                actor: Actor::Robot,
            },
            Event::EpisodeEnd {
                mistakes: 0,
                duration_ns: 0,
                score: 0.0,
            },
            Event::Shown {
                kind: GatherKind::State,
            },
            Event::Aborted {
                mistakes: 0,
                duration_ns: 0,
            },
        ];
        let expected: Vec<String> = all_kinds
            .iter()
            .map(|e| e.kind_name().to_string())
            .collect();
        assert_eq!(kinds, expected);
        let colours = names(&schema["$defs"]["colour"]["enum"]);
        let expected: Vec<String> = Colour::ALL.iter().map(|c| c.name().to_string()).collect();
        assert_eq!(colours, expected);
    }
}
