//! Per-participant statistics of a set of episodes, as `aware simulate` prints them and as the
//! paper reports them (III.B: mistakes, task actions and gatherings per episode).

use std::collections::BTreeMap;

use crate::record::EpisodeRecord;
use crate::rules::{Event, GatherKind};

/// Counts over some episodes of one participant (or of everybody).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Counts {
    pub episodes: usize,
    /// Human colour presses, mistakes included.
    pub task_actions: usize,
    /// Gathering starts by kind: task, state, robot.
    pub gatherings: [usize; 3],
    pub mistakes: usize,
    /// Episodes that were cut off before the goal.
    pub timed_out: usize,
    /// Episodes that the session's end cut off before the goal (the person left).
    pub aborted: usize,
    /// Sum of episode durations (preview end to goal) over completed episodes.
    pub total_duration_ns: u64,
    pub total_score: f64,
}

impl Counts {
    pub fn add(&mut self, ep: &EpisodeRecord) {
        self.episodes += 1;
        self.timed_out += usize::from(ep.timed_out);
        for e in &ep.events {
            match e.event {
                Event::HumanPress { .. } => self.task_actions += 1,
                Event::Mistake { .. } => self.mistakes += 1,
                Event::GatherStart { kind } => self.gatherings[gather_slot(kind)] += 1,
                Event::Aborted { .. } => self.aborted += 1,
                Event::EpisodeEnd {
                    duration_ns, score, ..
                } => {
                    self.total_duration_ns += duration_ns;
                    self.total_score += score;
                }
                _ => {}
            }
        }
    }

    pub fn merge(&mut self, other: &Counts) {
        self.episodes += other.episodes;
        self.task_actions += other.task_actions;
        for (a, b) in self.gatherings.iter_mut().zip(other.gatherings) {
            *a += b;
        }
        self.mistakes += other.mistakes;
        self.timed_out += other.timed_out;
        self.aborted += other.aborted;
        self.total_duration_ns += other.total_duration_ns;
        self.total_score += other.total_score;
    }

    pub fn all_gatherings(&self) -> usize {
        self.gatherings.iter().sum()
    }

    fn per_episode(&self, x: usize) -> f64 {
        x as f64 / self.episodes.max(1) as f64
    }

    pub fn task_actions_per_episode(&self) -> f64 {
        self.per_episode(self.task_actions)
    }

    pub fn gatherings_per_episode(&self) -> f64 {
        self.per_episode(self.all_gatherings())
    }

    /// Share of task presses that were mistakes.
    pub fn mistake_rate(&self) -> f64 {
        self.mistakes as f64 / self.task_actions.max(1) as f64
    }

    /// Episodes that reached their goal.
    pub fn completed(&self) -> usize {
        self.episodes.saturating_sub(self.timed_out + self.aborted)
    }

    /// Mean duration of completed episodes, in seconds.
    pub fn mean_episode_s(&self) -> f64 {
        self.total_duration_ns as f64 * 1e-9 / self.completed().max(1) as f64
    }

    pub fn mean_score(&self) -> f64 {
        self.total_score / self.completed().max(1) as f64
    }
}

fn gather_slot(kind: GatherKind) -> usize {
    match kind {
        GatherKind::Task => 0,
        GatherKind::State => 1,
        GatherKind::Robot => 2,
    }
}

/// Counts per participant (in id order) and over all, of the episodes `include` accepts.
pub fn summarise<'a>(
    episodes: impl IntoIterator<Item = &'a EpisodeRecord>,
    include: impl Fn(&EpisodeRecord) -> bool,
) -> (BTreeMap<u32, Counts>, Counts) {
    let mut per: BTreeMap<u32, Counts> = BTreeMap::new();
    for ep in episodes.into_iter().filter(|e| include(e)) {
        per.entry(ep.participant).or_default().add(ep);
    }
    let mut all = Counts::default();
    for c in per.values() {
        all.merge(c);
    }
    (per, all)
}
