//! The pure model of aware: the task graph and its generator, the experiment rules, the robot
//! policy and motion model, the simulated participant, the experiment's definition and seeds,
//! the belief filter and its action values, situation awareness, the evaluation of predictors,
//! and the offline simulation of sessions.
//!
//! Modules in the order they build on each other (each uses only those before it): `stats`,
//! `task`, `generate`, `rules`, `robot`, `person`, `participant`, `habitual`, `chunked`, `spatial`, `rehearsal`, `associative`, `people`, `agent`, `experiment`, `record`,
//! `belief` (with its action values, `belief::q`), `sa`, `ideal`, `eval`, `sim`, `summary`.
//!
//! Architecture invariant: nothing here does I/O, reads a clock, or touches shared memory.
//! Time is an argument (experiment nanoseconds); randomness comes from seeded streams. The
//! processes of the graph and the offline tools call this same code.
#![forbid(unsafe_code)]

pub mod agent;
pub mod associative;
pub mod belief;
pub mod chunked;
pub mod eval;
pub mod experiment;
pub mod generate;
pub mod habitual;
pub mod ideal;
pub mod participant;
pub mod people;
pub mod person;
pub mod record;
pub mod rehearsal;
pub mod robot;
pub mod rules;
pub mod sa;
pub mod sim;
pub mod spatial;
pub mod stats;
pub mod summary;
pub mod task;

pub use belief::q::QModel;
pub use belief::{BeliefEstimate, BeliefFilter, CostUnit, FilterConfig};
pub use experiment::{ExperimentConfig, ParticipantSpec, SessionConfig, default_population};
pub use generate::{GenerateError, TaskGenConfig, generate_task};
pub use participant::{BeliefSnapshot, Decision, Participant, ParticipantParams, Strategy};
pub use record::{EpisodeRecord, LoggedEvent};
pub use robot::RobotPolicy;
pub use rules::{
    Episode, Event, GatherKind, HumanAction, MotionModel, Rejected, RulesConfig, Screen,
    ScreenContent, TimedEvent,
};
pub use sim::{LoopConfig, LoopEpisode, Probe, SimError, simulate, simulate_closed_loop};
pub use task::{Actor, BoardLayout, Colour, Edge, EdgeId, StateId, TaskError, TaskGraph, TaskSpec};
