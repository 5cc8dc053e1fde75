//! The simulated participant models, one type for all: [`PersonParams`] says which model a
//! person follows and its parameters (as a population file or a log's `participant` line
//! gives them), [`AnyPerson`] runs it. Six models, written apart so that each can serve as
//! held-out data for a filter tuned on the others:
//! - `memory_limited` ([`crate::participant`]): subjective utilities of pressing and of each
//!   gathering kind in a softmax, exponential forgetting, encoding confusions and lapses;
//! - `habitual` ([`crate::habitual`]): decays of activation with rehearsal, retrieval at
//!   decision time, a decision list of habits that it learns over the session, candidate-set
//!   state tracking, spatial slips and ex-Gaussian timing;
//! - `chunked` ([`crate::chunked`]): chunks of buttons lost to interference rather than
//!   time, retrieval that runs on from press to press, serial-order errors, a state belief
//!   that expects the robot to follow its way, lookups by the way's length, log-normal
//!   timing. Written after the filter had been measured on the other two: data nobody tuned
//!   on;
//! - `spatial` ([`crate::spatial`]): places on the board rather than colours, lost to
//!   displacement and drifting to neighbours with time, press-or-check decisions as a
//!   drift-diffusion race whose bound rises after a mistake (its first-passage time is the
//!   decision time), a state kept by counting presses, ways by proximity on the board.
//!   Written blind to the filter: data nobody tuned on;
//! - `rehearsal` ([`crate::rehearsal`]): a rehearsal loop whose items leak with its load and
//!   decay while it does not rehearse (reading, watching the arm, its mind wandering), serial
//!   position at encoding, values of its choices learnt from its own presses' outcomes (it
//!   changes from episode to episode), lapses of attention that grow with fatigue, ways and
//!   guesses pulled by the last episode's buttons, gamma timing with a scan of the loop.
//!   Written blind to the filter: data nobody tuned on;
//! - `associative` ([`crate::associative`]): the task as links cued by the last button
//!   ("after X, Y"), held in a fixed number of slots and lost by random replacement,
//!   retrieved by competition among a cue's links, a belief over cues moved by a learnt model
//!   of the robot (trust that rises and falls with what it sees the robot do), looks decided
//!   by the entropy of its own reconstruction against a threshold that caution lowers and
//!   time pressure raises, anticipation, perseveration and a side bias, and a mixture of fast
//!   and slow Weibull timing. Written blind to the filter: data nobody tuned on.

use crate::associative::{Associative, LinkParams};
use crate::chunked::{ChunkParams, Chunked};
use crate::habitual::{HabitParams, Habitual};
use crate::participant::{Participant, ParticipantParams};
use crate::person::{ActionPolicy, BeliefSnapshot, Decision, Delay, Person, WorldView};
use crate::rehearsal::{Rehearsal, RehearsalParams};
use crate::rules::{Event, HumanAction};
use crate::spatial::{Spatial, SpatialParams};
use crate::task::TaskGraph;

/// Which model a simulated person follows, with its parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum PersonParams {
    MemoryLimited(ParticipantParams),
    Habitual(HabitParams),
    Chunked(ChunkParams),
    Spatial(SpatialParams),
    Rehearsal(RehearsalParams),
    Associative(LinkParams),
}

impl PersonParams {
    /// The model's name (as in population files and logs).
    pub fn model(&self) -> &'static str {
        match self {
            PersonParams::MemoryLimited(_) => "memory_limited",
            PersonParams::Habitual(_) => "habitual",
            PersonParams::Chunked(_) => "chunked",
            PersonParams::Spatial(_) => "spatial",
            PersonParams::Rehearsal(_) => "rehearsal",
            PersonParams::Associative(_) => "associative",
        }
    }

    /// The person's strategy label.
    pub fn strategy(&self) -> &'static str {
        match self {
            PersonParams::MemoryLimited(p) => p.strategy.name(),
            PersonParams::Habitual(p) => p.style.name(),
            PersonParams::Chunked(p) => p.style.name(),
            PersonParams::Spatial(p) => p.style.name(),
            PersonParams::Rehearsal(p) => p.style.name(),
            PersonParams::Associative(p) => p.style.name(),
        }
    }

    /// A new person with these parameters, drawing from `seed`.
    pub fn person(&self, seed: u64) -> AnyPerson {
        match self {
            PersonParams::MemoryLimited(p) => {
                AnyPerson::MemoryLimited(Participant::new(p.clone(), seed))
            }
            PersonParams::Habitual(p) => AnyPerson::Habitual(Habitual::new(p.clone(), seed)),
            PersonParams::Chunked(p) => AnyPerson::Chunked(Chunked::new(p.clone(), seed)),
            PersonParams::Spatial(p) => AnyPerson::Spatial(Spatial::new(p.clone(), seed)),
            PersonParams::Rehearsal(p) => AnyPerson::Rehearsal(Rehearsal::new(p.clone(), seed)),
            PersonParams::Associative(p) => {
                AnyPerson::Associative(Associative::new(p.clone(), seed))
            }
        }
    }
}

/// A simulated person of either model.
#[derive(Debug, Clone)]
pub enum AnyPerson {
    MemoryLimited(Participant),
    Habitual(Habitual),
    Chunked(Chunked),
    Spatial(Spatial),
    Rehearsal(Rehearsal),
    Associative(Associative),
}

macro_rules! each {
    ($self:ident, $p:ident => $e:expr) => {
        match $self {
            AnyPerson::MemoryLimited($p) => $e,
            AnyPerson::Habitual($p) => $e,
            AnyPerson::Chunked($p) => $e,
            AnyPerson::Spatial($p) => $e,
            AnyPerson::Rehearsal($p) => $e,
            AnyPerson::Associative($p) => $e,
        }
    };
}

impl Person for AnyPerson {
    fn begin_episode(&mut self, task: &TaskGraph) {
        each!(self, p => Person::begin_episode(p, task))
    }

    fn end_episode(&mut self, task: &TaskGraph, mistakes: u32) {
        each!(self, p => Person::end_episode(p, task, mistakes))
    }

    fn perceive(&mut self, task: &TaskGraph, view: &WorldView, t_ns: u64, event: &Event) {
        each!(self, p => p.perceive(task, view, t_ns, event))
    }

    fn policy(&self, task: &TaskGraph, t_ns: u64) -> ActionPolicy {
        each!(self, p => Person::policy(p, task, t_ns))
    }

    fn commit(&mut self, task: &TaskGraph, t_ns: u64, chosen: Option<HumanAction>) {
        each!(self, p => p.commit(task, t_ns, chosen))
    }

    // A model may do more on a decision of its own than `policy` and `commit` say (the
    // rehearsal person's settling into a wait): the simulation decides through it.
    fn decide(&mut self, task: &TaskGraph, t_ns: u64) -> Decision {
        each!(self, p => Person::decide(p, task, t_ns))
    }

    fn uniform(&mut self) -> f64 {
        each!(self, p => p.uniform())
    }

    fn delay_ns(&mut self, delay: Delay) -> u64 {
        each!(self, p => p.delay_ns(delay))
    }

    fn snapshot(&self, t_ns: u64) -> BeliefSnapshot {
        each!(self, p => Person::snapshot(p, t_ns))
    }

    fn reseed(&mut self, seed: u64) {
        each!(self, p => p.reseed(seed))
    }
}
