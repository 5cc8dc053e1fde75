//! The benchmarks of aware: [`latency`] (the real process graph under paced presses, against
//! the machine's one-hop floor, [`floor`]), [`record`] (the recorder's throughput) and
//! [`ports`] (what each port operation costs in one process), with their reports
//! ([`report`]). Graphs are planned with the launcher's typed `Plan` and run with its
//! `supervise` functions, like any other. What only the benchmarks use lives here too: the
//! load-generating [`board`] (a process of the table) and the ping and pong [`messages`].

pub mod board;
pub mod floor;
pub mod latency;
pub mod messages;
pub mod ports;
pub mod record;
pub mod report;

use aware_launcher::LaunchError;
use aware_recorder::file::RecordingError;
use aware_runtime::RuntimeError;

/// Why a benchmark could not run, or failed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// It cannot run as asked, or what it measured is not what it should be.
    #[error("{0}")]
    Refused(String),
    /// A launcher's error, or an I/O error (`LaunchError::Io`).
    #[error(transparent)]
    Launch(#[from] LaunchError),
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    #[error(transparent)]
    Recording(#[from] RecordingError),
}

/// An I/O error with what was being done.
fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> BenchError {
    let io = LaunchError::io(what);
    move |source| BenchError::Launch(io(source))
}

/// Starts `plan` and waits until it is ready, or says why it is not.
fn start_ready<'a>(
    plan: &'a aware_launcher::plan::Plan,
    timeout: std::time::Duration,
) -> Result<aware_launcher::supervise::Graph<'a>, BenchError> {
    let mut graph = aware_launcher::supervise::start(plan, &aware_launcher::Silent, timeout)?;
    graph.wait_ready(timeout)?;
    match graph.failure() {
        Some(why) => Err(BenchError::Refused(format!(
            "the graph did not come up: {why}"
        ))),
        None => Ok(graph),
    }
}

/// A TCP port on 127.0.0.1 that nothing listens on now (for a Zenoh endpoint of a run).
fn free_port() -> Result<u16, BenchError> {
    let probe = std::net::TcpListener::bind("127.0.0.1:0")
        .map_err(io("cannot find a free TCP port on 127.0.0.1"))?;
    Ok(probe
        .local_addr()
        .map_err(io("cannot find a free TCP port on 127.0.0.1"))?
        .port())
}

/// The `aware` binary, which runs every process of a benchmark.
fn me() -> Result<std::path::PathBuf, BenchError> {
    std::env::current_exe().map_err(io("cannot find the aware binary itself"))
}
