//! The pure model of aware: the task graph and its generator, the experiment rules, the robot
//! policy and motion model, the simulated participant, and the offline simulation of sessions.
//!
//! Architecture invariant: nothing here does I/O, reads a clock, or touches shared memory.
//! Time is an argument (experiment nanoseconds); randomness comes from seeded streams. The
//! processes of the graph and the offline tools call this same code.
#![forbid(unsafe_code)]

pub mod agent;
pub mod belief;
pub mod eval;
pub mod generate;
pub mod participant;
pub mod q;
pub mod robot;
pub mod rules;
pub mod sa;
pub mod sim;
pub mod summary;
pub mod task;

pub use belief::{BeliefEstimate, BeliefFilter, CostUnit, FilterConfig};
pub use generate::{GenerateError, TaskGenConfig, generate_task};
pub use participant::{BeliefSnapshot, Decision, Participant, ParticipantParams, Strategy};
pub use q::QModel;
pub use robot::RobotPolicy;
pub use rules::{
    Episode, Event, GatherKind, HumanAction, MotionModel, Rejected, RulesConfig, TimedEvent,
};
pub use sim::{
    EpisodeRecord, LoggedEvent, LoopConfig, LoopEpisode, ParticipantSpec, Probe, SessionConfig,
    SimError, default_population, simulate, simulate_closed_loop,
};
pub use task::{Actor, BoardLayout, Colour, Edge, EdgeId, StateId, TaskError, TaskGraph, TaskSpec};
