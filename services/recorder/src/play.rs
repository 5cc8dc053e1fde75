//! The player: publishes a recording's topics with the recorded pacing (scaled by a rate, or
//! as fast as the subscribers take them), in place of the processes that published them. The
//! rest of the graph cannot tell the difference: the messages are the recorded ones, byte for
//! byte, on the same services. The launcher's START and the processes' ready messages are never
//! replayed; of the recorded control messages only the session's end is.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use aware_interfaces::codec;
use aware_interfaces::messages::{Code, ControlKind, ControlMsg, TaskEventMsg};
use aware_interfaces::services;
use aware_runtime::{
    Exit, ExperimentClock, Next, Ports, Process, ProcessDef, ProcessError, Runtime, RuntimeError,
    ServiceArgs, ServiceFile, announce_ready, run_loop,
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
    /// In a graph with a live task server: play each message once the live server has
    /// sequenced the recorded event that preceded it, after the recorded delay (experiment
    /// time on the graph's clock), instead of on the recorded wall-clock schedule. A press
    /// then lands in the state it was made in however the machine's load shifts the live
    /// episodes (`rate` and `max` pace only what came before the first event).
    pub follow_events: bool,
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
            follow_events: false,
        }
    }
}

/// The player in the process table: `--replace` puts it in place of a process.
pub const PROCESS: ProcessDef =
    ProcessDef::new::<PlayerProcess>("player", "publishes a recording's topics");

/// The process: [`play`] with its settings and the graph's clock from the launcher.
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
        Some(args.clock()),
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
                && codec::decode::<ControlMsg>(&m.data).is_ok_and(|c| c.is(ControlKind::Start))
        })
        .or(recording.messages.first())
        .map_or(0, |m| m.log_time)
}

/// A recorded message's place after the live stream of task events: it is played `after_ns`
/// of experiment time after the live event `seq`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Gate {
    pub seq: u64,
    pub after_ns: u64,
}

/// For each of `messages` (of `recording`), the last recorded task event stamped strictly
/// before it, and how long after it the message was stamped. A message without an experiment
/// time, or before the first event, has no gate. Events are placed by their stamps, not by the
/// recorder's log times: the recorder takes its topics in turn, so a press may be logged after
/// the event it caused, never stamped after it.
pub fn gates<'a>(
    recording: &Recording,
    messages: impl IntoIterator<Item = &'a file::RecordedMessage>,
) -> Vec<Option<Gate>> {
    let topic_of: std::collections::HashMap<u16, &str> = recording
        .topics()
        .map(|(id, c)| (id, c.topic.as_str()))
        .collect();
    let mut events: Vec<(u64, u64)> = recording
        .messages_of(services::TASK_EVENTS.name())
        .filter_map(|m| codec::decode::<TaskEventMsg>(&m.data).ok())
        .map(|e| (e.t_ns, e.seq))
        .collect();
    events.sort_unstable();
    messages
        .into_iter()
        .map(|m| {
            let topic = topic_of.get(&m.channel)?;
            let t = crate::ports::stamp_of(topic, &m.data).ok()?.t_ns?;
            let before = events.partition_point(|&(te, _)| te < t);
            let &(te, seq) = events.get(before.checked_sub(1)?)?;
            Some(Gate {
                seq,
                after_ns: t - te,
            })
        })
        .collect()
}

/// Plays `recording` into the domain of `rt` until its end (or a signal). In a launched graph
/// `clock` is the graph's (the player then announces itself ready and can follow the live task
/// events); `paused` holds the playback while set.
pub fn play(
    rt: &Runtime,
    recording: &Recording,
    config: &PlayerConfig,
    clock: Option<ExperimentClock>,
    paused: &Arc<AtomicBool>,
) -> Result<Played, PlayerError> {
    let topics = check(recording, config)?;
    let follow = match (config.follow_events, clock) {
        (false, _) => None,
        (true, Some(clock)) => Some((clock, rt.subscriber(services::TASK_EVENTS)?)),
        (true, None) => {
            return Err(PlayerError::Refused(
                "following the live task events needs the graph's clock (a launched player)".into(),
            ));
        }
    };
    let mut ports: Vec<(u16, Box<dyn PlayPort>)> = Vec::new();
    for t in &topics {
        if let Some(id) = recording.channel_of(t) {
            ports.push((id, publish(rt, t)?));
        }
    }
    let control = rt.subscriber(services::LAUNCH_CONTROL)?;
    let _ready = if clock.is_some() {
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
    let gated = match follow {
        Some(_) => gates(recording, queue.iter().map(|(_, m)| *m)),
        None => vec![None; queue.len()],
    };
    // The live events seen so far: seq -> experiment time.
    let mut live: std::collections::BTreeMap<u64, u64> = std::collections::BTreeMap::new();
    tracing::info!(
        file = %recording.path.display(),
        messages = queue.len(),
        topics = ports.len(),
        follow = follow.is_some(),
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
    let mut listeners = vec![control.listener()];
    if let Some((_, events)) = &follow {
        listeners.push(events.listener());
    }
    let exit = run_loop(&listeners, || {
        control.drain(|c| {
            if c.is(ControlKind::Start) && started.is_none() {
                started = Some(Instant::now());
            }
        })?;
        if let Some((_, events)) = &follow {
            events.drain(|e| {
                live.insert(e.seq, e.t_ns);
            })?;
        }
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
            if let (Some(gate), Some((clock, _))) = (gated[next], &follow) {
                // After the live event the recorded one stands for (the first live one at or
                // past its number, should the live stream have skipped it).
                let Some((_, &t)) = live.range(gate.seq..).next() else {
                    return Ok(Next::Wait(None));
                };
                let wait = clock.until(t.saturating_add(gate.after_ns));
                if !wait.is_zero() {
                    return Ok(Next::Wait(Some(wait)));
                }
            } else {
                let when = due(m, *t0);
                let now = Instant::now();
                if when > now {
                    return Ok(Next::Wait(Some(when - now)));
                }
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::file::{About, Writer};
    use aware_core::task::Colour;
    use aware_interfaces::messages::{ButtonInput, ButtonMsg};
    use aware_interfaces::services::{Message, Stamp};

    #[test]
    fn each_press_waits_for_the_event_stamped_before_it_not_the_one_logged_before_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.mcap");
        let mut w = Writer::create(&path, &About::default()).unwrap();
        let find = |t: &str| services::find(t).unwrap();
        let ev = w
            .add_channel::<TaskEventMsg>(find(services::TASK_EVENTS.name()))
            .unwrap();
        let bt = w
            .add_channel::<ButtonMsg>(find(services::BOARD_BUTTONS.name()))
            .unwrap();
        let event = |seq: u64, t_ns: u64| TaskEventMsg {
            seq,
            t_ns,
            ..Default::default()
        };
        let press =
            |seq: u64, t_ns: u64| ButtonMsg::new(seq, t_ns, ButtonInput::Press(Colour::Red));
        // (channel, message, log time): a press before any event; a press at 150 after events
        // 0 (t 100) and 1 (t 120); the event 2 it caused (t 155) logged *before* it.
        let early = press(0, 50);
        let late = press(1, 150);
        let msgs: Vec<(usize, Stamp, Vec<u8>, u64)> = vec![
            (bt, early.stamp(), codec::encode(&early).unwrap(), 50),
            (
                ev,
                event(0, 100).stamp(),
                codec::encode(&event(0, 100)).unwrap(),
                100,
            ),
            (
                ev,
                event(1, 120).stamp(),
                codec::encode(&event(1, 120)).unwrap(),
                120,
            ),
            (
                ev,
                event(2, 155).stamp(),
                codec::encode(&event(2, 155)).unwrap(),
                156,
            ),
            (bt, late.stamp(), codec::encode(&late).unwrap(), 157),
        ];
        for (ch, stamp, bytes, log) in &msgs {
            w.write(*ch, *stamp, *log, *log, bytes).unwrap();
        }
        w.finish(&[]).unwrap();
        let r = file::read(&path).unwrap();
        let buttons = r.channel_of(services::BOARD_BUTTONS.name()).unwrap();
        let presses: Vec<_> = r.messages.iter().filter(|m| m.channel == buttons).collect();
        assert_eq!(
            gates(&r, presses),
            vec![
                None,
                Some(Gate {
                    seq: 1,
                    after_ns: 30
                })
            ]
        );
    }
}
