//! The launcher as a library: what `aware launch`, `aware graph`, `aware bench` and the tests
//! use to run a process graph.
//!
//! - [`plan`]: the launch file and its validation (errors name the file and line), and the
//!   typed [`plan::Plan`] that a launch file or code builds;
//! - [`spawn`]: fork and exec, CPUs, real-time priority, signals — every `unsafe` of aware
//!   outside the runtime;
//! - [`supervise`]: start in dependency order, readiness, restarts with backoff, stop in
//!   reverse order;
//! - [`watch`]: the live output of a session and its end-of-session checks;
//! - [`describe`]: the dry run's text and the DOT drawing.
//!
//! The processes it can start are not its own: the binary hands it the one table of built-ins
//! ([`plan::Registry`]).

pub mod describe;
pub mod plan;
pub mod spawn;
pub mod supervise;
pub mod watch;

use aware_runtime::RuntimeError;

/// `n` and `noun`, the noun in the plural unless there is one: "1 participant", "9 participants".
pub fn counted(n: impl Into<u64>, noun: &str) -> String {
    match n.into() {
        1 => format!("1 {noun}"),
        n => format!("{n} {noun}s"),
    }
}

/// What can go wrong in planning or running a graph.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// A launch file or plan that cannot run, with where.
    #[error("{0}")]
    Plan(String),
    /// The graph could not be run as planned.
    #[error("{0}")]
    Failed(String),
    #[error("{what}")]
    Io {
        what: String,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
}

impl LaunchError {
    /// An I/O error with what was being done.
    pub fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> LaunchError {
        let what = what.into();
        move |source| LaunchError::Io { what, source }
    }
}

/// Where the launcher's lines go: the CLI prints them on stderr, a benchmark keeps quiet.
pub trait Console {
    /// Progress a person watching may want (a quiet run leaves it out).
    fn progress(&self, line: &str);
    /// What is said even in a quiet run: deaths, restarts, the session's summary.
    fn notice(&self, line: &str);
    /// `done` of the session's `total` episodes have ended (for a progress bar).
    fn episodes(&self, _done: usize, _total: usize) {}
}

impl std::fmt::Debug for dyn Console + '_ {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Console")
    }
}

/// A console that says nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Console for Silent {
    fn progress(&self, _: &str) {}
    fn notice(&self, _: &str) {}
}

#[cfg(test)]
mod tests;
