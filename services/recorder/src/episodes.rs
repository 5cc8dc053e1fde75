//! A recording's authoritative stream (the task server's tasks and sequenced events) as the
//! episodes of a session, so that everything that reads a JSON Lines log (`aware eval`,
//! `aware export --jsonl`) reads a recording the same way.

use std::collections::BTreeMap;

use aware_core::experiment::ExperimentConfig;
use aware_core::record::{EpisodeRecord, LoggedEvent};
use aware_core::rules::Event;
use aware_core::task::TaskGraph;

use aware_interfaces::services;

use crate::file::{META_EXPERIMENT, Recording};

/// The session of a recording.
#[derive(Debug, Clone, Default)]
pub struct Session {
    /// The experiment as recorded (None: the recording does not say; defaults were used).
    pub experiment: Option<ExperimentConfig>,
    pub episodes: Vec<EpisodeRecord>,
    /// Episodes that were cut off by the end of the recording (kept, flagged here).
    pub unfinished: usize,
    /// Episodes that the session's end cut off (an `aborted` event): closed, not unfinished.
    pub aborted: usize,
    /// What could not be used, in words.
    pub problems: Vec<String>,
}

/// The experiment configuration a recording was made with.
pub fn experiment_of(recording: &Recording) -> Option<ExperimentConfig> {
    let json = recording.metadata_named(META_EXPERIMENT)?.get("json")?;
    serde_json::from_str(json).ok()
}

/// Rebuilds the episodes of `recording` from its task graphs and events.
pub fn session(recording: &Recording) -> Session {
    let experiment = experiment_of(recording);
    let known = experiment.clone().unwrap_or_default();
    let mut out = Session {
        experiment,
        ..Default::default()
    };
    let (graphs, bad_graphs) = recording.decode_all(services::TASK_GRAPH);
    let (events, bad_events) = recording.decode_all(services::TASK_EVENTS);
    if bad_graphs + bad_events > 0 {
        out.problems.push(format!(
            "{bad_graphs} task graphs and {bad_events} events do not decode and were skipped"
        ));
    }
    let mut tasks: BTreeMap<(u32, u32), TaskGraph> = BTreeMap::new();
    for g in &graphs {
        match g.to_task() {
            Ok(t) => {
                tasks.insert((g.participant, g.episode), t);
            }
            Err(e) => out.problems.push(format!(
                "task of participant {} episode {}: {e}",
                g.participant, g.episode
            )),
        }
    }
    let mut current: Option<EpisodeRecord> = None;
    let mut finished = false;
    let mut last_seq: Option<u64> = None;
    for e in &events {
        if let Some(prev) = last_seq
            && e.seq != prev + 1
        {
            out.problems
                .push(format!("events {} to {} are missing", prev + 1, e.seq));
        }
        last_seq = Some(e.seq);
        let event = match e.to_event() {
            Ok(ev) => ev,
            Err(err) => {
                out.problems.push(format!("event {}: {err}", e.seq));
                continue;
            }
        };
        if matches!(event, Event::PreviewStart) {
            if let Some(done) = current.take() {
                out.unfinished += usize::from(!finished);
                out.episodes.push(done);
            }
            finished = false;
            match tasks.get(&(e.participant, e.episode)) {
                Some(task) => {
                    let at = (e.participant, e.episode);
                    current = Some(EpisodeRecord::begin(&known, at, task.clone(), e.t_ns))
                }
                None => out.problems.push(format!(
                    "event {}: the task of participant {} episode {} is not in the recording",
                    e.seq, e.participant, e.episode
                )),
            }
        }
        let Some(ep) = current.as_mut() else { continue };
        if (ep.participant, ep.index) != (e.participant, e.episode) {
            out.problems.push(format!(
                "event {} belongs to participant {} episode {}, which has not started",
                e.seq, e.participant, e.episode
            ));
            continue;
        }
        match event {
            Event::EpisodeEnd { .. } => finished = true,
            Event::Aborted { .. } => {
                finished = true;
                out.aborted += 1;
            }
            _ => {}
        }
        ep.events.push(LoggedEvent {
            t_ns: e.t_ns,
            event,
            decision: None,
        });
    }
    if let Some(done) = current.take() {
        out.unfinished += usize::from(!finished);
        out.episodes.push(done);
    }
    out
}
