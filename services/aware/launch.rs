//! `aware launch`, `aware graph`, `aware service` and `aware clean`: the command line of the
//! launcher library (`aware_launcher`) and the entry point of each built-in process.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use aware_launcher::plan::{self, Plan};
use aware_launcher::watch::SessionWatch;
use aware_launcher::{describe, supervise};
use aware_runtime::{Exit, ServiceArgs};

use crate::processes::PROCESSES;

/// Overrides from the command line.
#[derive(Debug, Default, Clone, clap::Args)]
pub struct Overrides {
    /// The iceoryx2 domain (default: the launch file's, else a new one per run)
    #[arg(long)]
    pub domain: Option<String>,
    /// Experiment time runs this many times faster than real time
    #[arg(long)]
    pub speed: Option<f64>,
    #[command(flatten)]
    pub experiment: ExperimentOverrides,
}

/// Overrides of the experiment a launch file defines (for the commands that run it offline
/// too: they have no domain and no speed).
#[derive(Debug, Default, Clone, clap::Args)]
pub struct ExperimentOverrides {
    /// Participants of the experiment
    #[arg(long)]
    participants: Option<u32>,
    /// Recorded episodes per participant
    #[arg(long)]
    episodes: Option<usize>,
    /// Habituation episodes per participant
    #[arg(long)]
    habituation: Option<usize>,
    /// Seed of the experiment
    #[arg(long)]
    seed: Option<u64>,
}

/// The plan of the launch file at `path`, with the command line's overrides.
pub(crate) fn load_plan(path: &std::path::Path, over: &Overrides) -> Result<Plan> {
    let over = plan::Overrides {
        domain: over.domain.clone(),
        speed: over.speed,
        participants: over.experiment.participants,
        episodes: over.experiment.episodes,
        habituation: over.experiment.habituation,
        seed: over.experiment.seed,
    };
    Ok(plan::load(path, &over, PROCESSES)?)
}

/// Recording and replacing, from the command line.
#[derive(Debug, Default, Clone, clap::Args)]
pub struct RecordOptions {
    /// Record every topic to this MCAP file (without a value: recordings/aware-<time>.mcap)
    #[arg(long, value_name = "FILE", num_args = 0..=1, default_missing_value = "")]
    record: Option<PathBuf>,
    /// Record only these topics (exact names, or prefixes ending in '*'); repeatable
    #[arg(long, value_name = "PATTERN", requires = "record")]
    record_include: Vec<String>,
    /// Do not record these topics; repeatable
    #[arg(long, value_name = "PATTERN", requires = "record")]
    record_exclude: Vec<String>,
    /// Start players of a recording in place of these processes (comma-separated names)
    #[arg(long, value_name = "NAMES", value_delimiter = ',', requires = "from")]
    replace: Vec<String>,
    /// The recording the players play (with --replace)
    #[arg(long, value_name = "FILE", requires = "replace")]
    from: Option<PathBuf>,
    /// Players' pacing: recorded time runs this many times faster
    #[arg(long, default_value_t = 1.0, requires = "replace")]
    rate: f64,
    /// Players publish as fast as the graph takes the messages (none is dropped)
    #[arg(long, requires = "replace")]
    max: bool,
    /// Serve every topic live to the Foxglove app over its WebSocket protocol, on 127.0.0.1
    /// and this port (default 8765; launch/foxglove-layout.json arranges the panels)
    #[arg(long, value_name = "PORT", num_args = 0..=1, default_missing_value = "8765")]
    foxglove: Option<u16>,
}

/// Turns the named processes into players of the recording, and adds the recorder.
fn apply_record_options(plan: &mut Plan, o: &RecordOptions) -> Result<()> {
    if let Some(from) = &o.from {
        let recording = crate::recording::open(from)?;
        plan.replace_with_players(&o.replace, &recording, from, o.rate, o.max)?;
    }
    if let Some(out) = &o.record {
        let out = if out.as_os_str().is_empty() {
            crate::recording::default_name()
        } else {
            out.clone()
        };
        if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
        let created_by = std::env::args().collect::<Vec<_>>().join(" ");
        plan.add_recorder(
            &out,
            o.record_include.clone(),
            o.record_exclude.clone(),
            created_by,
        )?;
    }
    if let Some(port) = o.foxglove {
        let mut settings = toml::Table::new();
        settings.insert("port".into(), toml::Value::Integer(i64::from(port)));
        plan.add_watcher(&aware_foxglove::PROCESS, "foxglove", settings)
            .map_err(|e| anyhow::anyhow!("--foxglove: {e}"))?;
    }
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct GraphArgs {
    /// The launch file
    file: PathBuf,
    /// Write the DOT here instead of standard output
    #[arg(short, long)]
    output: Option<PathBuf>,
}

pub fn graph(args: GraphArgs) -> Result<ExitCode> {
    let plan = load_plan(&args.file, &Overrides::default())?;
    let text = describe::dot(&plan);
    match args.output {
        Some(p) => {
            std::fs::write(&p, text).with_context(|| format!("cannot write {}", p.display()))?
        }
        None => print!("{text}"),
    }
    Ok(ExitCode::SUCCESS)
}

#[derive(Debug, clap::Args)]
pub struct ServiceCmd {
    /// The built-in service (see `aware launch --dry-run` of a launch file)
    service: String,
    /// The iceoryx2 domain
    #[arg(long)]
    domain: String,
    /// The experiment clock's origin (CLOCK_MONOTONIC ns)
    #[arg(long)]
    origin_ns: u64,
    /// Experiment time speed
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// The process name (default: the service)
    #[arg(long)]
    name: Option<String>,
    /// It is a restart, joining a running session (the launcher says so)
    #[arg(long)]
    rejoin: bool,
}

pub fn service(cmd: ServiceCmd) -> Result<ExitCode> {
    let Some(def) = PROCESSES.iter().find(|d| d.name == cmd.service) else {
        let names: Vec<&str> = PROCESSES.iter().map(|d| d.name).collect();
        bail!(
            "unknown service {:?} (one of {})",
            cmd.service,
            names.join(", ")
        )
    };
    let args = ServiceArgs {
        name: cmd.name.clone().unwrap_or_else(|| cmd.service.clone()),
        domain: cmd.domain,
        origin_ns: cmd.origin_ns,
        speed: cmd.speed,
        config: std::env::var("AWARE_CONFIG").unwrap_or_default(),
        rejoining: cmd.rejoin,
    };
    let exit = def
        .run(&args)
        .map_err(|e| anyhow!(e))
        .with_context(|| format!("{} failed", args.name))?;
    tracing::info!(process = args.name, ?exit, "stopped");
    // Stopped by a signal is not a normal end: the launcher must not take it for one.
    Ok(match exit {
        Exit::Done => ExitCode::SUCCESS,
        Exit::Signal => ExitCode::from(130),
    })
}

#[derive(Debug, clap::Args)]
pub struct LaunchArgs {
    /// The launch file (TOML; see launch/sim.toml)
    file: PathBuf,
    #[command(flatten)]
    over: Overrides,
    #[command(flatten)]
    rec: RecordOptions,
    /// Print the resolved graph and exit
    #[arg(long)]
    dry_run: bool,
    /// Write the session log (JSON Lines) of the authoritative stream here
    #[arg(long, value_name = "FILE")]
    log: Option<PathBuf>,
    /// Write every live prediction of the filter here (JSON Lines: seq, p_action)
    #[arg(long, value_name = "FILE")]
    predictions: Option<PathBuf>,
    /// Print only the summary
    #[arg(long)]
    quiet: bool,
    /// Give up if the graph is not ready after this many seconds
    #[arg(long, default_value_t = 30)]
    ready_timeout_s: u64,
    /// Open the web board's page in this machine's browser (as `open = true` in its config)
    #[arg(long)]
    open: bool,
}

/// `--open`: every web board of the plan opens its page (its settings, then its configuration,
/// made again from them). A plan without a web board is refused: the flag would do nothing.
fn open_web_boards(plan: &mut Plan) -> Result<()> {
    let web = |p: &plan::ProcessPlan| {
        p.builtin_name() == Some("board")
            && p.settings.get("backend").and_then(|b| b.as_str()) == Some("web")
    };
    let boards: Vec<usize> = (0..plan.processes.len())
        .filter(|&i| web(&plan.processes[i]))
        .collect();
    if boards.is_empty() {
        bail!(
            "--open: {} has no web board (a board with backend = \"web\", as in launch/web.toml)",
            plan.source()
        );
    }
    for i in boards {
        let p = &plan.processes[i];
        let (Some(def), mut settings) = (p.builtin, p.settings.clone()) else {
            continue;
        };
        settings.insert("open".to_string(), toml::Value::Boolean(true));
        let made = plan
            .builtin(def, &p.name, settings)
            .map_err(|e| anyhow!("--open: {e}"))?;
        let p = &mut plan.processes[i];
        p.config = made.config;
        p.settings = made.settings;
    }
    Ok(())
}

pub fn launch(args: LaunchArgs) -> Result<ExitCode> {
    let mut plan = load_plan(&args.file, &args.over)?;
    apply_record_options(&mut plan, &args.rec)?;
    if args.open {
        open_web_boards(&mut plan)?;
    }
    if args.dry_run {
        print!("{}", describe::describe(&plan));
        return Ok(ExitCode::SUCCESS);
    }
    supervise::clean_abandoned(&plan.domain);
    // No bar when a process speaks on the launcher's terminal: it is a person's screen.
    let shared = plan
        .processes
        .iter()
        .any(|p| p.stdio == plan::StdioMode::Inherit);
    let total = aware_launcher::watch::total_episodes(&plan) as u64;
    let console = crate::progress::Live::episodes("launch", total, args.quiet, shared);
    let ready_timeout = Duration::from_secs(args.ready_timeout_s);
    let mut graph = supervise::start(&plan, &console, ready_timeout)?;
    // Only now the watch's subscribers: had the launcher opened these services first, "the
    // services a process needs exist" would hold before their publishers started. The session
    // starts after every process is ready, so nothing is missed.
    let watch = SessionWatch::open(
        graph.runtime(),
        &plan,
        &console,
        args.predictions.as_deref(),
    )?;
    let mut exit = graph.wait_ready(ready_timeout)?;
    if exit == Exit::Done && graph.failure().is_none() {
        graph.begin_session()?;
        exit = graph.run(&watch)?;
    }
    let elapsed = graph.elapsed();
    console.finish();
    graph.stop();
    let session = watch.finish()?;
    let failure = graph.failure().map(str::to_string);
    graph.close();
    if exit == Exit::Signal {
        eprintln!("interrupted; the graph is stopped");
    }
    if let Some(path) = &args.log {
        session.write_log(&plan, path)?;
    }
    // A graph that failed before its first event has no session to sum up.
    if failure.is_none() || session.events > 0 {
        for line in session.summary(&plan, elapsed) {
            eprintln!("{line}");
        }
    }
    if let Some(path) = &plan.recording {
        match aware_recorder::file::read(path) {
            Ok(r) => eprintln!(
                "recorded {}: {} messages, {} bytes{}",
                path.display(),
                r.messages.len(),
                r.size,
                if r.complete {
                    ""
                } else {
                    " (not finished: see aware info)"
                }
            ),
            Err(e) => eprintln!("warning: the recording is not readable: {e}"),
        }
    }
    // A session that ran to its end but lost answers on the way is no success either.
    let lost = (exit == Exit::Done).then(|| session.lost(&plan)).flatten();
    if let Some(f) = failure.or(lost) {
        eprintln!("error: {f}");
        return Ok(ExitCode::from(1));
    }
    Ok(if exit == Exit::Signal {
        ExitCode::from(130)
    } else {
        ExitCode::SUCCESS
    })
}

#[derive(Debug, clap::Args)]
pub struct DomainsArgs {
    /// Print one JSON object instead of the table
    #[arg(long)]
    json: bool,
}

/// `aware domains`: each domain with files on this machine, its live processes (name, pid),
/// and how to attach to it.
pub fn domains(args: DomainsArgs) -> Result<ExitCode> {
    let rows: Vec<(String, Vec<(String, u32)>)> = aware_runtime::domains()
        .into_iter()
        .map(|d| {
            let mut alive = aware_runtime::alive_nodes(&d);
            alive.sort();
            (d, alive)
        })
        .collect();
    if args.json {
        let domains: Vec<serde_json::Value> = rows
            .iter()
            .map(|(d, alive)| {
                serde_json::json!({
                    "domain": d,
                    "running": !alive.is_empty(),
                    "processes": alive
                        .iter()
                        .map(|(name, pid)| serde_json::json!({"name": name, "pid": pid}))
                        .collect::<Vec<_>>(),
                })
            })
            .collect();
        println!("{:#}", serde_json::json!({ "domains": domains }));
        return Ok(ExitCode::SUCCESS);
    }
    if rows.is_empty() {
        println!("no aware domain on this machine");
    }
    for (d, alive) in &rows {
        if alive.is_empty() {
            println!("{d}: nothing running (left behind; `aware clean --domain {d}` removes it)");
            continue;
        }
        let launcher = alive.iter().find(|(n, _)| n == "launcher").map_or_else(
            || "no launcher".to_string(),
            |(_, pid)| format!("launcher pid {pid}"),
        );
        let names: Vec<String> = alive
            .iter()
            .filter(|(n, _)| n != "launcher")
            .map(|(n, pid)| format!("{n} ({pid})"))
            .collect();
        let count = match names.len() {
            1 => "1 process".to_string(),
            n => format!("{n} processes"),
        };
        println!("{d}: {launcher}; {count}: {}", names.join(", "));
        println!("  attach: aware record --domain {d} -o FILE.mcap");
    }
    Ok(ExitCode::SUCCESS)
}

#[derive(Debug, clap::Args)]
pub struct CleanArgs {
    /// Clean this domain (refused while a process of it lives); default: every abandoned one
    #[arg(long)]
    domain: Option<String>,
}

/// Who holds a domain: the launcher of pid `pid` (0: one taking it).
fn holder(pid: u32) -> String {
    if pid == 0 {
        "a launcher that is taking it".to_string()
    } else {
        format!("its launcher (pid {pid})")
    }
}

/// `aware clean`: removes the shared memory and files of domains whose processes are all dead.
pub fn clean(args: CleanArgs) -> Result<ExitCode> {
    let explicit = args.domain.is_some();
    let domains = match args.domain {
        Some(d) => {
            aware_runtime::domain_config(&d)?;
            if let Some(pid) = aware_runtime::launcher_holding(&d) {
                bail!(
                    "domain {d} is held by {}; stop its graph first",
                    holder(pid)
                );
            }
            let alive = aware_runtime::live_nodes(&d);
            if alive > 0 {
                bail!("domain {d} has {alive} live processes; stop its graph first");
            }
            vec![d]
        }
        None => aware_runtime::abandoned_domains(Duration::ZERO),
    };
    for d in &domains {
        let removed = match aware_runtime::remove_domain_unheld(d) {
            Ok(n) => n,
            Err(pid) => {
                if explicit {
                    bail!(
                        "domain {d} is held by {}; stop its graph first",
                        holder(pid)
                    );
                }
                println!("domain {d}: held by {}, left alone", holder(pid));
                continue;
            }
        };
        println!(
            "domain {d}: removed {}",
            aware_launcher::counted(removed as u64, "file")
        );
    }
    // What a process killed while it made its node leaves: an empty folder of no domain.
    let folders = aware_runtime::remove_empty_node_folders(Duration::from_secs(60));
    if folders > 0 {
        println!(
            "removed {} of killed nodes",
            aware_launcher::counted(folders as u64, "empty folder")
        );
    }
    if domains.is_empty() && folders == 0 {
        println!("nothing to clean");
    }
    Ok(ExitCode::SUCCESS)
}
