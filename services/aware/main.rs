//! `aware`: the one command-line tool of the project. Each subcommand lives in its own module;
//! this file only parses the command line, installs tracing, and turns errors into exit codes.

mod ab;
mod bench;
mod bench_filter;
mod eval;
mod launch;
mod monitor;
mod plot_cmd;
mod prior_cmd;
mod processes;
mod progress;
mod recording;
mod simulate;
mod sweep;
mod task_cmd;
mod topic;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "aware",
    version,
    about = "Online inference of a human partner's belief and situation awareness",
    long_about = "Online inference of a human partner's belief and situation awareness, after \
                  Buehler & Weisswange, \"Online inference of human belief for cooperative robots\". \
                  Set RUST_LOG (e.g. RUST_LOG=debug) for more detail on stderr."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulate whole sessions of the experiment offline, in virtual time
    Simulate(simulate::Args),
    /// Generate, check and draw tasks
    #[command(subcommand)]
    Task(task_cmd::TaskCommand),
    /// Check a JSON Lines session log and report every problem with its line
    Check(simulate::CheckArgs),
    /// Predict every human action of a session log and score the filter against baselines
    Eval(eval::Args),
    /// Fit the adaptive filter's population prior on the sessions of people run before
    Prior(prior_cmd::Args),
    /// Vary n_mem, tau, gamma and w (both Q models) and write a CSV table and a chart
    Sweep(sweep::Args),
    /// Draw Fig. 5 (per-participant hit rate and likelihood) and a Fig. 4 belief snapshot
    Plot(plot_cmd::Args),
    /// Does the SA arbiter help? The experiment simulated with the arbiter in the loop, A/B
    Ab(ab::Args),
    /// Start the process graph of a launch file, supervise it, and stop it in order
    Launch(launch::LaunchArgs),
    /// Record a running graph's topics to an MCAP file (attach by domain)
    Record(recording::RecordArgs),
    /// Publish a recording into a graph with the recorded pacing
    Play(recording::PlayArgs),
    /// Topics, counts, duration, episodes, drops and how a recording was made
    Info(recording::InfoArgs),
    /// Convert a recording to a JSON Lines session log or to JSON-encoded MCAP
    Export(recording::ExportArgs),
    /// Compare the messages of two recordings, byte for byte (exit 1 if they differ)
    Compare(recording::CompareArgs),
    /// Write the process graph of a launch file as Graphviz DOT
    Graph(launch::GraphArgs),
    /// Remove what crashed graphs left in shared memory
    Clean(launch::CleanArgs),
    /// A running graph's topics: `list`, `info`, `echo`, `hz` (like `ros2 topic`)
    #[command(subcommand)]
    Topic(topic::TopicCommand),
    /// The experimenter's view of a running session in the terminal: belief, prediction, SA,
    /// episodes; keys to pause the session and to mark a moment
    Monitor(monitor::Args),
    /// Write the iceoryx2 configuration of a domain, for iceoryx2's own CLI (`iox2`)
    #[command(name = "iox2-config")]
    Iox2Config(topic::Iox2ConfigArgs),
    /// The domains on this machine: running graphs (their launcher and processes) and leftovers
    Domains(launch::DomainsArgs),
    /// Benchmarks: `aware bench latency` (the graph against the machine's floor), `aware bench filter`
    /// (the filter's own work per event), `aware bench record`
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Run one built-in process of the graph (the launcher starts these)
    #[command(hide = true)]
    Service(launch::ServiceCmd),
}

fn main() -> ExitCode {
    aware_launcher::spawn::restore_sigpipe();
    init_tracing();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate(args) => simulate::run(args),
        Command::Task(cmd) => task_cmd::run(cmd),
        Command::Check(args) => simulate::check(args),
        Command::Eval(args) => eval::run(args),
        Command::Prior(args) => prior_cmd::run(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Plot(args) => plot_cmd::run(args),
        Command::Ab(args) => ab::run(args),
        Command::Launch(args) => launch::launch(args),
        Command::Graph(args) => launch::graph(args),
        Command::Record(args) => recording::record(args),
        Command::Play(args) => recording::play(args),
        Command::Info(args) => recording::info(args),
        Command::Export(args) => recording::export(args),
        Command::Compare(args) => recording::compare(args),
        Command::Service(args) => launch::service(args),
        Command::Clean(args) => launch::clean(args),
        Command::Domains(args) => launch::domains(args),
        Command::Topic(cmd) => topic::run(cmd),
        Command::Iox2Config(args) => topic::iox2_config(args),
        Command::Monitor(args) => monitor::run(args),
        Command::Bench(cmd) => bench::run(cmd),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(1)
        }
    }
}

/// The one place that installs a tracing subscriber: `RUST_LOG` filters, stderr receives.
fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn,aware_zenoh=info"));
    use std::io::IsTerminal;
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        // Colours only for a person at a terminal, not in logs and pipes.
        .with_ansi(std::io::stderr().is_terminal())
        .init();
}
