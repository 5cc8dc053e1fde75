//! The player: publishes a recording's topics with the recorded pacing (scaled by a rate, or
//! as fast as the subscribers take them), in place of the processes that published them. The
//! rest of the graph cannot tell the difference: the messages are the recorded ones, byte for
//! byte, on the same services. The launcher's START and the processes' ready messages are never
//! replayed; of the recorded control messages only the session's end is.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use aware_interfaces::messages::{Code, ControlKind, ControlMsg};
use aware_interfaces::services;
use aware_runtime::{
    Exit, Next, Ports, Process, ProcessDef, ProcessError, Runtime, RuntimeError, ServiceArgs,
    ServiceFile, announce_ready, run_loop,
};

use crate::file::{self, Recording};
use crate::ports::{PlayError, PlayPort, publish, select};

/// What the player plays and how (`[process]` of its configuration).
#[derive(Debug, Clone, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlayerConfig {
    /// The recording.
    pub file: String,
    /// Topics to play: exact names or prefixes ending in `*` (empty: every recorded topic).
    pub topics: Vec<String>,
    /// Topics not to play.
    pub exclude: Vec<String>,
    /// Pacing: recorded time runs this many times faster.
    pub rate: f64,
    /// As fast as the subscribers take them (no drops: publishers wait for full buffers).
    pub max: bool,
    /// Skip this much recorded time (seconds after the session's start).
    pub start_offset_s: f64,
    /// Start again from the beginning at the end.
    #[serde(rename = "loop")]
    pub repeat: bool,
    /// Wait for the launcher's START (in a launched graph) instead of starting at once.
    pub wait_start: bool,
    /// Leave at the end instead of waiting for a signal.
    pub exit_at_end: bool,
    /// Before leaving at the end, keep the publishers this long: iceoryx2 drops what a
    /// subscriber has not yet taken when its publisher goes away.
    pub linger_ms: u64,
}

impl Default for PlayerConfig {
    fn default() -> Self {
        PlayerConfig {
            file: String::new(),
            topics: Vec::new(),
            exclude: Vec::new(),
            rate: 1.0,
            max: false,
            start_offset_s: 0.0,
            repeat: false,
            wait_start: false,
            exit_at_end: false,
            linger_ms: 0,
        }
    }
}

/// The player in the process table: `--replace` puts it in place of a process.
pub const PROCESS: ProcessDef =
    ProcessDef::new::<PlayerProcess>("player", "publishes a recording's topics");

/// The process: [`play`] with its settings from the launcher.
#[derive(Debug)]
pub struct PlayerProcess;

impl Process for PlayerProcess {
    type Settings = PlayerConfig;

    /// It publishes the services its topics select (every one, until the recording is read,
    /// when none are named), and waits for the launcher's START.
    fn ports(config: &ServiceFile<PlayerConfig>) -> Ports {
        let all = services::ALL.iter().map(|s| s.name);
        let playable = select(all, &config.process.topics, &config.process.exclude)
            .into_iter()
            .filter(|t| *t != services::LAUNCH_READY.name());
        Ports {
            publishes: playable.collect(),
            ..Ports::default()
        }
        .subscribes(services::LAUNCH_CONTROL)
    }

    fn run(args: &ServiceArgs, config: ServiceFile<PlayerConfig>) -> Result<Exit, ProcessError> {
        Ok(run(args, &config.process)?)
    }
}

/// How a playback ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Played {
    pub messages: u64,
    pub exit: Exit,
}

/// Why a recording cannot be played.
#[derive(Debug, thiserror::Error)]
pub enum PlayerError {
    #[error(transparent)]
    File(#[from] file::RecordingError),
    #[error("{0}")]
    Refused(String),
    #[error(transparent)]
    Play(#[from] PlayError),
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
}

/// The topics of `recording` that `config` plays: never the ready messages.
pub fn topics_to_play(recording: &Recording, config: &PlayerConfig) -> Vec<String> {
    let recorded: Vec<&str> = recording.topics().map(|(_, c)| c.topic.as_str()).collect();
    select(recorded, &config.topics, &config.exclude)
        .into_iter()
        .filter(|t| *t != services::LAUNCH_READY.name())
        .map(str::to_string)
        .collect()
}

/// Checks that `recording` can be played with `config`: the topics asked for were recorded,
/// and their message types and versions are this build's.
pub fn check(recording: &Recording, config: &PlayerConfig) -> Result<Vec<String>, PlayerError> {
    if !(config.rate.is_finite() && config.rate > 0.0) {
        return Err(PlayerError::Refused(format!(
            "rate {} must be > 0",
            config.rate
        )));
    }
    for t in &config.topics {
        if !t.ends_with('*') && recording.channel_of(t).is_none() {
            let recorded: Vec<&str> = recording.topics().map(|(_, c)| c.topic.as_str()).collect();
            return Err(PlayerError::Refused(format!(
                "{}: no topic {t} in the recording (it has {})",
                recording.path.display(),
                recorded.join(", ")
            )));
        }
    }
    let topics = topics_to_play(recording, config);
    if topics.is_empty() {
        return Err(PlayerError::Refused(format!(
            "{}: nothing to play (no recorded topic is selected)",
            recording.path.display()
        )));
    }
    recording
        .check_versions(topics.iter().map(String::as_str))
        .map_err(|e| {
            PlayerError::Refused(format!(
                "{}: refused, message versions differ: {e}",
                recording.path.display()
            ))
        })?;
    Ok(topics)
}

/// Runs the player as a process of a launched graph.
pub fn run(args: &ServiceArgs, config: &PlayerConfig) -> Result<Exit, PlayerError> {
    let recording = file::read(std::path::Path::new(&config.file))?;
    if let Some(report) = recording.damage_report() {
        tracing::warn!("{report}");
    }
    let rt = args.runtime()?;
    let played = play(
        &rt,
        &recording,
        config,
        true,
        &Arc::new(AtomicBool::new(false)),
    )?;
    Ok(played.exit)
}

/// When (in recorded log time) the session started: the launcher's START, else the first message.
fn session_start(recording: &Recording) -> u64 {
    let control = recording.channel_of(services::LAUNCH_CONTROL.name());
    recording
        .messages
        .iter()
        .find(|m| {
            Some(m.channel) == control
                && aware_interfaces::codec::decode::<ControlMsg>(&m.data)
                    .is_ok_and(|c| c.is(ControlKind::Start))
        })
        .or(recording.messages.first())
        .map_or(0, |m| m.log_time)
}

/// Plays `recording` into the domain of `rt` until its end (or a signal). `paused` holds the
/// playback while set.
pub fn play(
    rt: &Runtime,
    recording: &Recording,
    config: &PlayerConfig,
    announce: bool,
    paused: &Arc<AtomicBool>,
) -> Result<Played, PlayerError> {
    let topics = check(recording, config)?;
    let mut ports: Vec<(u16, Box<dyn PlayPort>)> = Vec::new();
    for t in &topics {
        if let Some(id) = recording.channel_of(t) {
            ports.push((id, publish(rt, t)?));
        }
    }
    let control = rt.subscriber(services::LAUNCH_CONTROL)?;
    let _ready = if announce {
        Some(announce_ready(rt)?)
    } else {
        None
    };
    // Pacing is relative to the session's start; what was logged just before it (the recorder
    // reads its topics in turn, so the first task may precede START in the file) plays at once.
    let offset_ns = (config.start_offset_s.max(0.0) * 1e9) as u64;
    let anchor = session_start(recording).saturating_add(offset_ns);
    let queue: Vec<(usize, &file::RecordedMessage)> = recording
        .messages
        .iter()
        .filter(|m| offset_ns == 0 || m.log_time >= anchor)
        .filter_map(|m| {
            let i = ports.iter().position(|(id, _)| *id == m.channel)?;
            // Of the control messages, only the session's end.
            match ports[i].1.control_kind(&m.data) {
                Some(k) if k != ControlKind::SessionEnd.code() => None,
                _ => Some((i, m)),
            }
        })
        .collect();
    tracing::info!(
        file = %recording.path.display(),
        messages = queue.len(),
        topics = ports.len(),
        "playing"
    );
    let mut started: Option<Instant> = (!config.wait_start).then(Instant::now);
    let mut next = 0usize;
    let mut sent = 0u64;
    let mut paused_at: Option<Instant> = None;
    let mut failure: Option<PlayerError> = None;
    let due = |m: &file::RecordedMessage, t0: Instant| -> Instant {
        if config.max {
            return t0;
        }
        let offset_ns = m.log_time.saturating_sub(anchor) as f64 / config.rate;
        t0 + Duration::from_nanos(offset_ns as u64)
    };
    let exit = run_loop(&[control.listener()], || {
        control.drain(|c| {
            if c.is(ControlKind::Start) && started.is_none() {
                started = Some(Instant::now());
            }
        })?;
        let Some(t0) = started.as_mut() else {
            return Ok(Next::Wait(None));
        };
        if paused.load(Ordering::Relaxed) {
            paused_at.get_or_insert_with(Instant::now);
            return Ok(Next::Wait(Some(Duration::from_millis(50))));
        }
        if let Some(at) = paused_at.take() {
            *t0 += at.elapsed();
        }
        // A bounded batch per step, so that a signal is seen even at --max.
        for _ in 0..4096 {
            let Some(&(i, m)) = queue.get(next) else {
                break;
            };
            let when = due(m, *t0);
            let now = Instant::now();
            if when > now {
                return Ok(Next::Wait(Some(when - now)));
            }
            if let Err(e) = ports[i].1.send(&m.data) {
                failure = Some(e.into());
                return Ok(Next::Stop);
            }
            sent += 1;
            next += 1;
        }
        if next < queue.len() {
            return Ok(Next::Wait(Some(Duration::ZERO)));
        }
        if config.repeat && !queue.is_empty() {
            next = 0;
            *t0 = Instant::now();
            return Ok(Next::Wait(Some(Duration::ZERO)));
        }
        Ok(if config.exit_at_end {
            Next::Stop
        } else {
            Next::Wait(None)
        })
    })?;
    if let Some(e) = failure {
        return Err(e);
    }
    if exit == Exit::Done && config.linger_ms > 0 {
        std::thread::sleep(Duration::from_millis(config.linger_ms));
    }
    Ok(Played {
        messages: sent,
        exit,
    })
}
