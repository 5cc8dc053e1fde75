//! `aware bench latency`: the real process graph under a stream of human presses, every process
//! restricted to the given CPUs, measured per press from the board publishing it to the task
//! server's sequenced event, the filter's prediction and the arbiter's assessment; beside it the
//! machine's floor ([`crate::floor`]), so that every stage reads as a ratio to hops × floor.
//! With `--bridge`, also with the board in a second domain behind a Zenoh bridge, as
//! `launch/split/` places it, against the same round's direct graph and a Zenoh ping.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use aware_core::experiment::ExperimentConfig;
use aware_core::task::TaskGraph;
use aware_interfaces::log::TaskRecord;
use aware_interfaces::messages::EventKind;
use aware_interfaces::services::{BELIEF_PREDICTION, BOARD_BUTTONS, SA_ASSESSMENT, TASK_EVENTS};
use aware_launcher::Console;
use aware_launcher::plan::{Plan, ProcessPlan, Scheduling};
use aware_launcher::spawn::{set_affinity, set_realtime, usable_cpus};
use aware_runtime::{ExperimentClock, Next, run_loop};

use crate::report::{Floors, LatencyReport, RunReport, Stage};
use crate::{BenchError, io, me, start_ready};

#[derive(Debug, Clone, clap::Args)]
pub struct LatencyArgs {
    /// Human presses to inject
    #[arg(long, default_value_t = 10_000)]
    pub events: u64,
    /// Presses per second
    #[arg(long, default_value_t = 500.0)]
    pub rate: f64,
    /// Round trips of the floor measurement
    #[arg(long, default_value_t = 1_000)]
    pub pings: u64,
    /// CPUs every process is restricted to
    #[arg(long, value_delimiter = ',', default_value = "0,1")]
    pub cpus: Vec<usize>,
    /// Also run with the other core loaded by a busy loop
    #[arg(long)]
    pub hog: bool,
    /// Print one JSON object instead of tables
    #[arg(long)]
    pub json: bool,
    /// Also run with every process spinning this long (µs) before it sleeps (repeatable)
    #[arg(long)]
    pub spin_us: Vec<u64>,
    /// Where the processes run (repeatable, comma-separated): `together` — the graph and its
    /// consumer on the first CPU, so that every wake-up stays on one core; `shared` — every
    /// process may use every CPU and the kernel decides; `spread` — one CPU each, round robin
    #[arg(long, value_enum, value_delimiter = ',', default_value = "together")]
    pub placement: Vec<Placement>,
    /// Also run the fused graph: the arbiter publishes the filter's outputs, no belief process
    #[arg(long)]
    pub fused: bool,
    /// Also run every placement at real-time priorities rising along the pipeline (SCHED_FIFO:
    /// board 10, task server and filter 11, arbiter 12, the consumer 13), so that each stage
    /// runs as soon as its input arrives; needs root or CAP_SYS_NICE
    #[arg(long)]
    pub realtime: bool,
    /// Split every run and the floor into this many rounds, interleaved, so that a drift of a
    /// shared machine touches every variant alike
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..))]
    pub rounds: u64,
    /// Also run every placement with the paper's filter (`model = "paper"`, the default before
    /// the adaptive filter) in the belief process and the arbiter, to compare the two in one run
    #[arg(long)]
    pub paper: bool,
    /// Also run every placement at ordinary priorities with the belief process at this
    /// niceness (1-19; no privileges needed), so that the kernel runs the arbiter, whose
    /// assessment ends the pipeline, before the filter's prediction (with `--paper`, the
    /// paper's filter so too)
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u8).range(1..=19))]
    pub nice: Option<u8>,
    /// Also run every placement with the recorder recording every topic (when the placement
    /// pins the graph to one core, on the cores it leaves free, as `aware launch --record`)
    #[arg(long)]
    pub record: bool,
    /// Also run every placement with the live Foxglove view serving every topic (placed as
    /// `aware launch --foxglove` places it; no client connected)
    #[arg(long)]
    pub foxglove: bool,
    /// Also run every placement with the board behind a Zenoh bridge: the board and a bridge in
    /// a second domain, linked over loopback TCP to a bridge in the graph's (as
    /// launch/split/board.toml and robot.toml place them), and measure a Zenoh ping's floor
    #[arg(long)]
    pub bridge: bool,
    /// Also draw each run's latency distribution (SVG, and PNG beside it)
    #[arg(long, value_name = "FILE.svg")]
    pub plot: Option<std::path::PathBuf>,
}

/// Where the graph's processes (and the harness, their consumer) run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Placement {
    /// All on the first CPU: a wake-up never crosses cores.
    Together,
    /// All on every CPU: the kernel places each wake-up.
    Shared,
    /// One CPU each, round robin: every hop crosses cores.
    Spread,
}

impl Placement {
    pub fn name(self) -> &'static str {
        match self {
            Placement::Together => "together",
            Placement::Shared => "shared",
            Placement::Spread => "spread",
        }
    }

    /// The CPUs of the `i`-th process (the harness is process 0).
    fn cpus(self, all: &[usize], i: usize) -> Vec<usize> {
        match (self, all) {
            (_, []) => Vec::new(),
            (Placement::Together, [first, ..]) => vec![*first],
            (Placement::Shared, _) => all.to_vec(),
            (Placement::Spread, _) => vec![all[i % all.len()]],
        }
    }
}

/// One run of the graph: where it runs and how.
#[derive(Debug, Clone, Copy)]
pub struct Variant {
    pub placement: Placement,
    pub hog: bool,
    pub spin_us: u64,
    pub fused: bool,
    pub realtime: bool,
    pub record: bool,
    /// The Foxglove view serves the graph.
    pub foxglove: bool,
    /// The board is in another domain, behind two Zenoh bridges.
    pub bridge: bool,
    /// The paper's filter instead of the default (adaptive) one.
    pub paper: bool,
    /// The belief process's niceness (0: as every other).
    pub nice: u8,
}

impl Variant {
    pub fn describe(&self) -> String {
        let mut s = format!("placement {}", self.placement.name());
        if self.realtime {
            s.push_str(", real-time priorities");
        }
        if self.paper {
            s.push_str(", the paper's filter");
        }
        if self.nice > 0 {
            s.push_str(&format!(", the belief process at nice {}", self.nice));
        }
        if self.fused {
            s.push_str(", fused belief + arbiter");
        }
        if self.record {
            s.push_str(", recorded");
        }
        if self.foxglove {
            s.push_str(", served to Foxglove");
        }
        if self.bridge {
            s.push_str(", the board behind a Zenoh bridge");
        }
        if self.hog {
            s.push_str(", the other core busy");
        }
        if self.spin_us > 0 {
            s.push_str(&format!(", spinning {} µs before sleeping", self.spin_us));
        }
        s
    }
}

/// The variants `args` asks for, in the order they run in each round.
fn variants(args: &LatencyArgs) -> Vec<Variant> {
    let mut variants = Vec::new();
    for &placement in &args.placement {
        for realtime in [false, true] {
            if realtime && !args.realtime {
                continue;
            }
            let base = Variant {
                placement,
                hog: false,
                spin_us: 0,
                fused: false,
                realtime,
                record: false,
                foxglove: false,
                bridge: false,
                paper: false,
                nice: 0,
            };
            variants.push(base);
            if args.paper {
                variants.push(Variant {
                    paper: true,
                    ..base
                });
            }
            if let Some(nice) = args.nice.filter(|_| !realtime) {
                variants.push(Variant { nice, ..base });
                if args.paper {
                    variants.push(Variant {
                        nice,
                        paper: true,
                        ..base
                    });
                }
            }
            if args.fused {
                variants.push(Variant {
                    fused: true,
                    ..base
                });
            }
            if args.hog {
                variants.push(Variant { hog: true, ..base });
            }
            if args.record {
                variants.push(Variant {
                    record: true,
                    ..base
                });
                if args.fused {
                    variants.push(Variant {
                        record: true,
                        fused: true,
                        ..base
                    });
                }
            }
            if args.foxglove {
                variants.push(Variant {
                    foxglove: true,
                    ..base
                });
            }
            if args.bridge {
                variants.push(Variant {
                    bridge: true,
                    ..base
                });
            }
            for &spin_us in &args.spin_us {
                variants.push(Variant { spin_us, ..base });
            }
        }
    }
    variants
}

/// The SCHED_FIFO priority of a process of the benchmark's graph at `--realtime`: rising along
/// the pipeline, so that a stage preempts the one that fed it and its consumer runs before
/// what is left of the stages behind it. A separate filter runs at the server's priority: were
/// it above, whichever of filter and arbiter the server wakes first (the one that joined the
/// event service first, a start-up race) would preempt the server before the other is woken;
/// this way the arbiter, whose assessment ends the pipeline, always goes first.
fn pipeline_priority(name: &str) -> i32 {
    match name {
        "board" | "zenoh" => 10,
        "task-server" | "belief" => 11,
        "arbiter" => 12,
        _ => CONSUMER_PRIORITY,
    }
}

/// The harness's own priority at `--realtime`: it stands for the assessment's consumer.
pub(crate) const CONSUMER_PRIORITY: i32 = 13;

/// Puts the calling thread back to ordinary scheduling when dropped.
pub(crate) struct OrdinaryAgain;

impl Drop for OrdinaryAgain {
    fn drop(&mut self) {
        let _ = set_realtime(None);
    }
}

/// Runs the benchmark; `console` hears of each run as it starts.
pub fn latency(args: &LatencyArgs, console: &dyn Console) -> Result<LatencyReport, BenchError> {
    let (Some(&first), Some(&last)) = (args.cpus.first(), args.cpus.last()) else {
        return Err(BenchError::Refused("--cpus needs at least one CPU".into()));
    };
    let usable = usable_cpus();
    if let Some(bad) = args.cpus.iter().find(|c| !usable.contains(c)) {
        return Err(BenchError::Refused(format!(
            "--cpus: CPU {bad} is not one this process may use (usable: {usable:?})"
        )));
    }
    set_affinity(&args.cpus).map_err(io(format!(
        "restricting the benchmark to CPUs {:?}",
        args.cpus
    )))?;
    if args.realtime && !aware_launcher::spawn::realtime_allowed() {
        return Err(BenchError::Refused(
            "--realtime: SCHED_FIFO is refused here (it needs root or CAP_SYS_NICE)".into(),
        ));
    }
    let dir = tempfile::tempdir().map_err(io("cannot make a temporary directory"))?;
    let variants = variants(args);
    // Each round: the floor, then every variant once, with an equal share of the presses.
    let rounds = args.rounds.min(args.events.max(1));
    let pings = (args.pings / rounds).max(20);
    let mut floors = Floors::default();
    let mut runs: Vec<Option<RunReport>> = variants.iter().map(|_| None).collect();
    for round in 0..rounds {
        let events = args.events / rounds + u64::from(round < args.events % rounds);
        // The floor: one wake-up between two processes on one core (the cheapest there is),
        // across two cores (what a hop costs when its ends are apart), and on one core at a
        // real-time priority (the floor of the --realtime runs).
        let ping = |mode: &str, cpus: (usize, usize), priority: Option<i32>| {
            crate::floor::floor(mode, pings, args.rate, cpus, priority, dir.path())
        };
        floors.uds.extend(ping("uds", (first, first), None)?);
        floors.iox.extend(ping("iox", (first, first), None)?);
        if first != last {
            floors.across.extend(ping("iox", (first, last), None)?);
        }
        if args.realtime {
            floors
                .iox_realtime
                .extend(ping("iox", (first, first), Some(CONSUMER_PRIORITY))?);
        }
        if args.bridge {
            floors.zenoh.extend(ping("zenoh", (first, first), None)?);
        }
        for (i, v) in variants.iter().enumerate() {
            console.progress(&format!(
                "round {}/{rounds}, run {}/{}: {} ({events} presses at {} Hz)",
                round + 1,
                i + 1,
                variants.len(),
                v.describe(),
                args.rate
            ));
            let mut part = run_graph(args, dir.path(), *v, events, round == 0)?;
            part.close_round();
            match &mut runs[i] {
                Some(r) => r.merge(part),
                slot => *slot = Some(part),
            }
        }
    }
    set_affinity(&args.cpus).map_err(io("restoring the benchmark's CPUs"))?;
    let floor = |v: &[f64]| aware_core::stats::quantile(&aware_core::stats::sorted(v), 0.5);
    let mut runs: Vec<RunReport> = runs.into_iter().flatten().collect();
    for r in &mut runs {
        // Each run against the floor of its own scheduling class.
        let f = if r.variant.realtime {
            &floors.iox_realtime
        } else {
            &floors.iox
        };
        r.floor_us = floor(f).max(1e-3);
    }
    Ok(LatencyReport {
        rounds,
        pings: pings * rounds,
        rate: args.rate,
        cpus: (first, last),
        floors,
        runs,
    })
}

/// Clock ticks (user + system) of `pid`.
fn cpu_ticks(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            let rest = s.rsplit(')').next()?.to_string();
            let f: Vec<&str> = rest.split_whitespace().collect();
            Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
        })
        .unwrap_or(0)
}

/// The graphs of a run: the graph under test, and for a bridge's run the board's own.
struct Plans {
    graph: Plan,
    board: Option<Plan>,
}

/// The bridges of a bridge's run, as launch/split/ has them: the robot's side listens and
/// waits for the board's, which connects; each carries what the other needs.
fn bridges(site: &str, endpoint: String) -> (aware_zenoh::Settings, aware_zenoh::Settings) {
    let strings = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let robot = aware_zenoh::Settings {
        site: site.into(),
        side: "robot".into(),
        listen: vec![endpoint.clone()],
        export: strings(&["aware/task/*", "aware/launch/control"]),
        import: strings(&["aware/board/buttons"]),
        wait_for: strings(&["board"]),
        ..Default::default()
    };
    let board = aware_zenoh::Settings {
        site: site.into(),
        side: "board".into(),
        connect: vec![endpoint],
        export: strings(&["aware/board/buttons"]),
        import: strings(&["aware/task/*", "aware/launch/control"]),
        required: strings(&["robot"]),
        ..Default::default()
    };
    (robot, board)
}

/// The graph of a run: one episode that never ends (the human's only button is red, the
/// board presses brown at the given rate), the filter and the arbiter, placed and prioritised
/// as the variant says; for a bridge's run, the board in a graph of its own.
fn plan(
    args: &LatencyArgs,
    dir: &Path,
    variant: Variant,
    presses: u64,
) -> Result<Plans, BenchError> {
    let task = dir.join("bench-task.json");
    let record = TaskRecord::from(&TaskGraph::single_press());
    let text = serde_json::to_string(&record)
        .map_err(|e| BenchError::Refused(format!("the benchmark's task: {e}")))?;
    std::fs::write(&task, text).map_err(io(format!("cannot write {}", task.display())))?;
    let mut experiment = ExperimentConfig {
        participants: 1,
        ..Default::default()
    };
    experiment.session.habituation_episodes = 0;
    experiment.session.episodes = 1;
    experiment.session.rules.preview_ms = 0;
    let task_server = aware_task_server::Settings {
        task_file: Some(task.to_string_lossy().into_owned()),
        ..Default::default()
    };
    let board = crate::board::Settings {
        events: presses,
        rate_hz: args.rate,
        colour: "brown".into(),
    };
    let mut plan = Plan::new(experiment.clone()).with(&aware_task_server::PROCESS, &task_server)?;
    let mut board_plan = None;
    if variant.bridge {
        let endpoint = format!("tcp/127.0.0.1:{}", crate::free_port()?);
        let site = format!("bench{}", std::process::id());
        let (robot, board_side) = bridges(&site, endpoint);
        plan = plan.with(&aware_zenoh::PROCESS, &robot)?;
        board_plan = Some(
            Plan::new(experiment)
                .with(&aware_zenoh::PROCESS, &board_side)?
                .with_as(&crate::board::PROCESS, "board", &board)?
                .ordered()?,
        );
    } else {
        plan = plan.with_as(&crate::board::PROCESS, "board", &board)?;
    }
    let filter = if variant.paper {
        aware_core::FilterConfig::default().paper()
    } else {
        aware_core::FilterConfig::default()
    };
    let arbiter = aware_arbiter::Settings {
        filter: filter.clone(),
        publish_filter: variant.fused,
        ..Default::default()
    };
    let plan = if variant.fused {
        plan.with(&aware_arbiter::PROCESS, &arbiter)?
    } else {
        plan.with(&aware_belief::PROCESS, &filter)?
            .with(&aware_arbiter::PROCESS, &arbiter)?
    };
    let mut plan = plan.ordered()?;
    let board_side = board_plan.iter_mut().flat_map(|b| b.processes.iter_mut());
    for (i, p) in plan.processes.iter_mut().chain(board_side).enumerate() {
        p.cpus = variant.placement.cpus(&args.cpus, i + 1);
        if variant.realtime {
            p.scheduling = Scheduling::Fifo(pipeline_priority(&p.name));
        }
        if variant.nice > 0 && p.name == "belief" {
            p.scheduling = Scheduling::Nice(i32::from(variant.nice));
        }
        if variant.spin_us > 0 {
            p.env
                .insert("AWARE_SPIN_US".into(), variant.spin_us.to_string());
        }
        // The bridges' news (up, linked, and the link lost when the first graph stops) is
        // the benchmark's noise; what goes wrong still shows as lost presses.
        if p.name == "zenoh" && std::env::var_os("RUST_LOG").is_none() {
            p.env.insert("RUST_LOG".into(), "error".into());
        }
    }
    if variant.record {
        // After the placement: the recorder goes where the graph is not.
        plan.add_recorder(
            &dir.join("bench.mcap"),
            Vec::new(),
            Vec::new(),
            "aware bench latency --record".into(),
        )?;
    }
    if variant.foxglove {
        // Likewise the view, on a port the system picks.
        let mut settings = toml::Table::new();
        settings.insert("port".into(), toml::Value::Integer(0));
        plan.add_watcher(&aware_foxglove::PROCESS, "foxglove", settings)
            .map_err(|e| BenchError::Refused(format!("--foxglove: {e}")))?;
    }
    Ok(Plans {
        graph: plan,
        board: board_plan,
    })
}

/// [`plan`], made with this process on all the benchmark's CPUs: a watcher (the recorder, the
/// view) goes on the CPUs the graph leaves free of those this process may use, and the floor
/// and the last run left it on one (the watchers then shared the hot core).
fn plan_placed(
    args: &LatencyArgs,
    dir: &Path,
    variant: Variant,
    presses: u64,
) -> Result<Plans, BenchError> {
    set_affinity(&args.cpus).map_err(io(format!(
        "restricting the benchmark to CPUs {:?}",
        args.cpus
    )))?;
    plan(args, dir, variant, presses)
}

/// One run of the graph with `presses` presses; `measure_idle` also measures the CPU of the
/// idle graph (a second before the presses).
fn run_graph(
    args: &LatencyArgs,
    dir: &Path,
    variant: Variant,
    presses: u64,
    measure_idle: bool,
) -> Result<RunReport, BenchError> {
    let plans = plan_placed(args, dir, variant, presses)?;
    // The harness is the graph's consumer: it runs where the placement puts process 0.
    let mine = variant.placement.cpus(&args.cpus, 0);
    set_affinity(&mine).map_err(io(format!("running the harness on CPUs {mine:?}")))?;
    // The board's side first, begun at once (its bridge is on the link from its session's
    // start, as `aware launch launch/split/board.toml` does): the robot's bridge is ready once
    // the board's is linked.
    let board_graph = match &plans.board {
        Some(p) => {
            let g = start_ready(p, Duration::from_secs(20))?;
            g.begin_session()?;
            Some(g)
        }
        None => None,
    };
    let mut graph = start_ready(&plans.graph, Duration::from_secs(20))?;
    let mut pids = graph.pids();
    if let Some(b) = &board_graph {
        for (n, _) in &mut pids {
            if n == "zenoh" {
                *n = "zenoh (robot)".into();
            }
        }
        pids.extend(b.pids().into_iter().map(|(n, p)| match n.as_str() {
            "zenoh" => ("zenoh (board)".into(), p),
            _ => (n, p),
        }));
    }
    // The harness subscribes after the graph is up, so that a publisher wakes it after the
    // graph's own consumers (iceoryx2 notifies listeners in the order they joined): measuring
    // the sequenced event must not delay the filter and the arbiter that also wait for it.
    let rt = graph.runtime();
    let events = rt.subscriber(TASK_EVENTS)?;
    let predictions = rt.subscriber(BELIEF_PREDICTION)?;
    let assessments = rt.subscriber(SA_ASSESSMENT)?;
    // Behind the bridge, the press's stamp reaches the graph moved by the bridge's estimate of
    // the board's clock; the board's own stamps (read here without a listener, so the board
    // wakes no one more) and the two graphs' origins (one machine, one monotonic clock) give
    // the true one.
    let board_buttons = match &board_graph {
        Some(b) => Some(b.runtime().subscriber(BOARD_BUTTONS)?),
        None => None,
    };
    // Idle: one second before the session starts (in the first round; later ones settle for
    // a fifth of that).
    let tick = 100.0;
    let before: Vec<u64> = pids.iter().map(|(_, p)| cpu_ticks(*p)).collect();
    std::thread::sleep(Duration::from_millis(if measure_idle { 1000 } else { 200 }));
    let idle_cpu: Vec<(String, f64)> = if measure_idle {
        pids.iter()
            .zip(&before)
            .map(|((n, p), b)| (n.clone(), (cpu_ticks(*p) - b) as f64 / tick * 100.0))
            .collect()
    } else {
        Vec::new()
    };
    // The harness stands for the assessment's consumer: at --realtime it is the last stage.
    let _realtime = if variant.realtime {
        set_realtime(Some(CONSUMER_PRIORITY))
            .map_err(io("running the harness at a real-time priority"))?;
        Some(OrdinaryAgain)
    } else {
        None
    };
    if variant.hog {
        let secs = presses as f64 / args.rate + 5.0;
        let hog = ProcessPlan {
            cpus: vec![*args.cpus.last().unwrap_or(&1)],
            // An ordinary process, whatever the harness is: a real-time busy loop would
            // starve the graph's processes on that core instead of competing with them.
            scheduling: Scheduling::Ordinary,
            ..ProcessPlan::exec(
                "hog",
                me()?,
                vec![
                    "bench".into(),
                    "hog".into(),
                    "--seconds".into(),
                    secs.to_string(),
                ],
            )
        };
        graph.add(hog)?;
    }
    let started = Instant::now();
    let before: Vec<u64> = pids.iter().map(|(_, p)| cpu_ticks(*p)).collect();
    graph.begin_session()?;
    let mut seen: Vec<Press> = Vec::new();
    let mut board_stamps: Vec<u64> = Vec::new();
    let mut prediction_seen: BTreeMap<u64, u64> = BTreeMap::new();
    let mut assessment_seen: BTreeMap<u64, u64> = BTreeMap::new();
    let clock = ExperimentClock::new(graph.origin_ns(), 1.0);
    let limit = Duration::from_secs_f64(presses as f64 / args.rate + 10.0);
    // The harness does not listen to the board: the sequenced event carries the press's own
    // stamp (input_ns), so the board wakes nobody but the task server.
    let listeners = [
        events.listener(),
        predictions.listener(),
        assessments.listener(),
    ];
    run_loop(&listeners, || {
        let now = clock.now_ns();
        events.drain(|e| {
            if e.event_kind() == Ok(EventKind::HumanPress) {
                seen.push(Press {
                    seq: e.seq,
                    input_ns: e.input_ns,
                    server_ns: e.t_ns,
                    seen_ns: now,
                });
            }
        })?;
        predictions.drain(|p| {
            prediction_seen.insert(p.seq, now);
        })?;
        assessments.drain(|a| {
            assessment_seen.insert(a.seq, now);
        })?;
        if let Some(b) = &board_buttons {
            b.drain(|m| board_stamps.push(m.t_ns))?;
        }
        let done = seen.len() as u64 >= presses
            && seen.iter().all(|p| {
                prediction_seen.contains_key(&p.seq) && assessment_seen.contains_key(&p.seq)
            });
        Ok(if done || started.elapsed() > limit {
            Next::Stop
        } else {
            Next::Wait(Some(Duration::from_millis(500)))
        })
    })?;
    let seconds = started.elapsed().as_secs_f64();
    let load_cpu: Vec<(String, f64)> = pids
        .iter()
        .zip(&before)
        .map(|((n, p), b)| {
            (
                n.clone(),
                (cpu_ticks(*p) - b) as f64 / tick * 100.0 / seconds,
            )
        })
        .collect();
    let mut clock_error_us = Vec::new();
    if let (Some(b), Some(bg)) = (&board_buttons, &board_graph) {
        b.drain(|m| board_stamps.push(m.t_ns))?;
        // In this graph's experiment time, the board's is ahead by the difference of origins.
        let offset = bg.origin_ns() as i64 - graph.origin_ns() as i64;
        clock_error_us = true_stamps(&mut seen, &board_stamps, offset)?;
    }
    let lag = |seen_at: &BTreeMap<u64, u64>| -> Vec<f64> {
        seen.iter()
            .filter_map(|p| {
                seen_at
                    .get(&p.seq)
                    .map(|t| t.saturating_sub(p.input_ns) as f64 / 1e3)
            })
            .collect()
    };
    let missing = |seen_at: &BTreeMap<u64, u64>| {
        seen.iter()
            .filter(|p| !seen_at.contains_key(&p.seq))
            .count() as u64
    };
    let since_input = |t: fn(&Press) -> u64| -> Vec<f64> {
        seen.iter()
            .map(|p| t(p).saturating_sub(p.input_ns) as f64 / 1e3)
            .collect()
    };
    let report = RunReport {
        variant,
        sent: presses,
        lost_events: presses.saturating_sub(seen.len() as u64),
        lost_predictions: missing(&prediction_seen),
        lost_assessments: missing(&assessment_seen),
        stages: vec![
            Stage {
                name: "sequenced event (server's stamp)",
                hops: 1,
                samples: since_input(|p| p.server_ns),
                round_p50: Vec::new(),
            },
            Stage {
                name: "sequenced event (seen here)",
                hops: 2,
                samples: since_input(|p| p.seen_ns),
                round_p50: Vec::new(),
            },
            Stage {
                name: "filter prediction (seen here)",
                hops: 3,
                samples: lag(&prediction_seen),
                round_p50: Vec::new(),
            },
            Stage {
                name: "arbiter assessment (seen here)",
                hops: 3,
                samples: lag(&assessment_seen),
                round_p50: Vec::new(),
            },
        ],
        idle_cpu,
        load_cpu,
        floor_us: f64::NAN,
        clock_error_us,
        seconds,
    };
    graph.stop();
    drop((events, predictions, assessments, board_buttons));
    graph.close();
    if let Some(mut b) = board_graph {
        b.stop();
        b.close();
    }
    Ok(report)
}

/// A human press as the harness saw it: its sequenced event's number, the press's stamp, the
/// server's stamp, and when the event arrived here (experiment time of the graph).
#[derive(Debug, Clone, Copy)]
struct Press {
    seq: u64,
    input_ns: u64,
    server_ns: u64,
    seen_ns: u64,
}

/// Puts the true stamp of each press behind the bridge in place of the one the bridge moved
/// into this graph's clock: the board's own stamps, in order (the task server sequences the
/// presses in the order they came, and every press is sequenced), moved by `offset`, the
/// board's experiment time in this graph's. Returns, per press, how far (µs) the bridge's
/// estimate of the board's clock put it.
fn true_stamps(seen: &mut [Press], board: &[u64], offset: i64) -> Result<Vec<f64>, BenchError> {
    if board.len() != seen.len() {
        return Err(BenchError::Refused(format!(
            "behind the bridge the board sent {} presses and the graph sequenced {}: the presses cannot be paired with their stamps",
            board.len(),
            seen.len()
        )));
    }
    Ok(seen
        .iter_mut()
        .zip(board)
        .map(|(p, &stamp)| {
            let truth = stamp.saturating_add_signed(offset);
            let error = p.input_ns as f64 - truth as f64;
            p.input_ns = truth;
            error / 1e3
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn press(input_ns: u64) -> Press {
        Press {
            seq: 0,
            input_ns,
            server_ns: input_ns + 1_000,
            seen_ns: input_ns + 2_000,
        }
    }

    #[test]
    fn the_true_stamps_behind_the_bridge_replace_the_estimated_ones() {
        // The board's clock is 5 ms behind the graph's; the bridge thought 5.02 ms.
        let mut seen = vec![press(5_020_000 + 100), press(5_020_000 + 300)];
        let errors = true_stamps(&mut seen, &[100, 300], 5_000_000).unwrap();
        assert_eq!(errors, vec![20.0, 20.0]);
        assert_eq!(seen[0].input_ns, 5_000_100);
        assert_eq!(seen[1].input_ns, 5_000_300);
        // A board that started later than the graph: its clock is behind, the offset negative.
        let mut seen = vec![press(900)];
        assert_eq!(true_stamps(&mut seen, &[1_000], -100).unwrap(), vec![0.0]);
        // Unpaired presses are refused, not measured against the wrong stamp.
        let err = true_stamps(&mut seen, &[1, 2], 0).unwrap_err().to_string();
        assert!(
            err.contains("sent 2 presses and the graph sequenced 1"),
            "{err}"
        );
    }

    /// A short benchmark of one placement on `cpus`, nothing added.
    fn small(placement: Placement, cpus: Vec<usize>) -> LatencyArgs {
        LatencyArgs {
            events: 10,
            rate: 100.0,
            pings: 20,
            cpus,
            hog: false,
            json: false,
            spin_us: Vec::new(),
            placement: vec![placement],
            fused: false,
            realtime: false,
            rounds: 1,
            paper: false,
            nice: None,
            record: false,
            foxglove: false,
            bridge: false,
            plot: None,
        }
    }

    #[test]
    fn a_bridge_run_splits_the_graph_and_the_bridges_carry_what_the_other_side_needs() {
        let args = LatencyArgs {
            bridge: true,
            ..small(Placement::Shared, vec![0])
        };
        let kinds = variants(&args);
        assert_eq!(kinds.len(), 2);
        assert!(kinds[1].bridge && !kinds[0].bridge);
        let dir = tempfile::tempdir().unwrap();
        let plans = plan(&args, dir.path(), kinds[1], 10).unwrap();
        let names = |p: &Plan| {
            p.processes
                .iter()
                .map(|p| p.name.clone())
                .collect::<Vec<_>>()
        };
        let graph = names(&plans.graph);
        assert!(graph.contains(&"zenoh".to_string()), "{graph:?}");
        assert!(!graph.contains(&"board".to_string()), "{graph:?}");
        let board = plans.board.as_ref().unwrap();
        assert_eq!(names(board), vec!["zenoh", "board"]);
        assert_ne!(board.domain, plans.graph.domain);
        assert_eq!(board.experiment(), plans.graph.experiment());
        // What the board needs (the task, the control) comes over; its buttons go back.
        let (robot, board_side) = bridges("s", "tcp/127.0.0.1:1".into());
        for service in [
            "aware/task/graph",
            "aware/task/events",
            "aware/launch/control",
        ] {
            assert!(
                robot
                    .export
                    .iter()
                    .any(|p| aware_zenoh::wire::matches(p, service))
            );
            assert!(
                board_side
                    .import
                    .iter()
                    .any(|p| aware_zenoh::wire::matches(p, service))
            );
        }
        assert_eq!(board_side.export, robot.import);
        assert_eq!(robot.wait_for, vec!["board"]);
    }

    #[test]
    fn a_nice_run_lowers_the_belief_process_alone_and_pairs_with_the_papers_at_the_same_niceness() {
        let args = LatencyArgs {
            paper: true,
            nice: Some(10),
            ..small(Placement::Together, vec![0])
        };
        let kinds = variants(&args);
        let nices: Vec<(bool, u8)> = kinds.iter().map(|v| (v.paper, v.nice)).collect();
        assert_eq!(nices, vec![(false, 0), (true, 0), (false, 10), (true, 10)]);
        assert!(
            kinds[2]
                .describe()
                .contains("the belief process at nice 10")
        );
        let dir = tempfile::tempdir().unwrap();
        let plans = plan(&args, dir.path(), kinds[2], 10).unwrap();
        for p in &plans.graph.processes {
            let expected = if p.name == "belief" {
                Scheduling::Nice(10)
            } else {
                Scheduling::Inherit
            };
            assert_eq!(p.scheduling, expected, "{}", p.name);
        }
        assert!(plans.graph.processes.iter().any(|p| p.name == "belief"));
    }

    #[test]
    fn the_view_and_the_recorder_run_off_the_core_of_a_graph_placed_together() {
        let usable = aware_launcher::spawn::usable_cpus();
        if usable.len() < 2 {
            return; // nothing to place it on apart
        }
        let args = LatencyArgs {
            record: true,
            foxglove: true,
            ..small(Placement::Together, usable[..2].to_vec())
        };
        let dir = tempfile::tempdir().unwrap();
        for v in variants(&args)
            .into_iter()
            .filter(|v| v.record || v.foxglove)
        {
            // Where the floor and the harness of the last run leave this process.
            set_affinity(&args.cpus[..1]).unwrap();
            let plans = plan_placed(&args, dir.path(), v, 10).unwrap();
            for p in &plans.graph.processes {
                let watcher = p.name == "recorder" || p.name == "foxglove";
                let want = if watcher { args.cpus[1] } else { args.cpus[0] };
                assert_eq!(p.cpus, vec![want], "{} in {}", p.name, v.describe());
            }
        }
        set_affinity(&usable).unwrap();
    }
}
