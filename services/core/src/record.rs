//! What one episode of the experiment was: its task and its events in order, each human
//! action with the decision that produced it where a simulator knows it. The offline
//! simulation writes these, the session log and recordings are read into them, and the
//! evaluation and summaries take them.

use crate::experiment::{ExperimentConfig, task_seed};
use crate::participant::Decision;
use crate::rules::Event;
use crate::task::TaskGraph;

/// One logged event, with the participant's decision if the event is one of its actions.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedEvent {
    pub t_ns: u64,
    pub event: Event,
    pub decision: Option<Decision>,
}

/// One simulated episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRecord {
    pub participant: u32,
    /// Episode number within the session, habituation included, from 0.
    pub index: u32,
    pub habituation: bool,
    pub task_seed: u64,
    pub task: TaskGraph,
    pub start_ns: u64,
    pub events: Vec<LoggedEvent>,
    /// Cut off at `max_episode_ms` before reaching the goal.
    pub timed_out: bool,
}

impl EpisodeRecord {
    /// Episode `index` of `participant` in `experiment`, begun at `start_ns` with `task`, no
    /// events yet; whether it is a habituation episode, and its task's seed, follow from the
    /// experiment.
    pub fn begin(
        experiment: &ExperimentConfig,
        (participant, index): (u32, u32),
        task: TaskGraph,
        start_ns: u64,
    ) -> EpisodeRecord {
        EpisodeRecord {
            participant,
            index,
            habituation: (index as usize) < experiment.session.habituation_episodes,
            task_seed: task_seed(experiment.seed, index as usize),
            task,
            start_ns,
            events: Vec::new(),
            timed_out: false,
        }
    }
}
