//! `aware bench latency`: the real process graph under a stream of human presses, every process
//! restricted to the 2 cores, measured per press from the board publishing it to the task
//! server's sequenced event, the filter's prediction and the arbiter's assessment; beside it the
//! machine's floor, a one-hop blocking ping between two processes (a Unix datagram socket and
//! iceoryx2 events), so that every stage reads as a ratio to hops × floor.

use std::collections::BTreeMap;
use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::process::{Command, ExitCode, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use aware_interfaces::messages::*;
use aware_interfaces::services;
use aware_runtime::{Next, Runtime, run_loop};

use crate::launch::{Notice, Overrides, load_plan, percentiles, set_affinity, spawn, stop_all};

#[derive(Debug, clap::Subcommand)]
pub enum BenchCommand {
    /// Latency of the process graph, and the machine's floor
    Latency(LatencyArgs),
    /// Throughput of the recorder process under the graph's message mix
    Record(crate::bench_record::RecordBenchArgs),
    /// The echo side of the floor measurement (the benchmark starts it)
    #[command(hide = true)]
    Pong {
        #[arg(long)]
        mode: String,
        #[arg(long)]
        domain: String,
        #[arg(long)]
        socket: String,
    },
    /// What each port operation costs in one process (send, drain, try_wait)
    Ports {
        /// Repetitions of each operation
        #[arg(long, default_value_t = 100_000)]
        n: u64,
    },
    /// Keeps one core busy (the benchmark's contention run starts it)
    #[command(hide = true)]
    Hog {
        #[arg(long)]
        seconds: f64,
    },
}

#[derive(Debug, clap::Args)]
pub struct LatencyArgs {
    /// Human presses to inject
    #[arg(long, default_value_t = 10_000)]
    events: u64,
    /// Presses per second
    #[arg(long, default_value_t = 500.0)]
    rate: f64,
    /// Round trips of the floor measurement
    #[arg(long, default_value_t = 1_000)]
    pings: u64,
    /// CPUs every process is restricted to
    #[arg(long, value_delimiter = ',', default_value = "0,1")]
    cpus: Vec<usize>,
    /// Also run with the other core loaded by a busy loop
    #[arg(long)]
    hog: bool,
    /// Print one JSON object instead of tables
    #[arg(long)]
    json: bool,
    /// Also run with every process spinning this long (µs) before it sleeps (repeatable)
    #[arg(long)]
    spin_us: Vec<u64>,
    /// Where the processes run (repeatable, comma-separated): `together` — the graph and its
    /// consumer on the first CPU, so that every wake-up stays on one core; `shared` — every
    /// process may use every CPU and the kernel decides; `spread` — one CPU each, round robin
    #[arg(long, value_enum, value_delimiter = ',', default_value = "together")]
    placement: Vec<Placement>,
    /// Also run the fused graph: the arbiter publishes the filter's outputs, no belief process
    #[arg(long)]
    fused: bool,
    /// Also run every placement at real-time priorities rising along the pipeline (SCHED_FIFO:
    /// board 10, task server and filter 11, arbiter 12, the consumer 13), so that each stage
    /// runs as soon as its input arrives; needs root or CAP_SYS_NICE
    #[arg(long)]
    realtime: bool,
    /// Split every run and the floor into this many rounds, interleaved, so that a drift of a
    /// shared machine touches every variant alike
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..))]
    rounds: u64,
    /// Also run every placement with the recorder recording every topic (when the placement
    /// pins the graph to one core, on the cores it leaves free, as `aware launch --record`)
    #[arg(long)]
    record: bool,
    /// Also draw each run's latency distribution (SVG, and PNG beside it)
    #[arg(long, value_name = "FILE.svg")]
    plot: Option<std::path::PathBuf>,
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
    fn name(self) -> &'static str {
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

pub fn run(cmd: BenchCommand) -> Result<ExitCode> {
    match cmd {
        BenchCommand::Latency(args) => latency(args),
        BenchCommand::Record(args) => crate::bench_record::record_bench(args),
        BenchCommand::Pong {
            mode,
            domain,
            socket,
        } => pong(&mode, &domain, &socket),
        BenchCommand::Ports { n } => ports(n),
        BenchCommand::Hog { seconds } => {
            let until = Instant::now() + Duration::from_secs_f64(seconds);
            let mut x = 0u64;
            while Instant::now() < until {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// Per-operation costs of the ports, in one process, nobody waiting on the other side.
fn ports(n: u64) -> Result<ExitCode> {
    let domain = format!("bench{}-ports", std::process::id());
    let rt = Runtime::new("bench-ports", &domain)?;
    let ping = rt.publisher(services::BENCH_PING)?;
    let subs: Vec<_> = (0..3)
        .map(|_| rt.subscriber(services::BENCH_PING))
        .collect::<Result<_, _>>()?;
    let time = |what: &str, f: &mut dyn FnMut()| {
        let t = Instant::now();
        for _ in 0..n {
            f();
        }
        println!(
            "{what:<50} {:>8.2} µs",
            t.elapsed().as_secs_f64() * 1e6 / n as f64
        );
    };
    time("clock read (monotonic_ns)", &mut || {
        std::hint::black_box(now_ns());
    });
    time("send + notify, 3 subscribers, then 3 drains", &mut || {
        let _ = ping.send(BenchPingMsg { seq: 1, sent_ns: 2 });
        for s in &subs {
            let _ = s.drain(|_| {});
        }
    });
    time("3 drains, nothing there", &mut || {
        for s in &subs {
            let _ = s.drain(|_| {});
        }
    });
    time("try_wait, nothing there", &mut || {
        let _ = subs[0].listener().try_wait(|_| {});
    });
    time("send + notify + try_wait x3 + drain x3", &mut || {
        let _ = ping.send(BenchPingMsg { seq: 1, sent_ns: 2 });
        for s in &subs {
            let _ = s.listener().try_wait(|_| {});
            let _ = s.drain(|_| {});
        }
    });
    drop((ping, subs, rt));
    aware_runtime::remove_domain(&domain);
    Ok(ExitCode::SUCCESS)
}

fn now_ns() -> u64 {
    aware_runtime::monotonic_ns()
}

/// The echo: answers every ping at once.
fn pong(mode: &str, domain: &str, socket: &str) -> Result<ExitCode> {
    match mode {
        "uds" => {
            let me =
                UnixDatagram::bind(format!("{socket}.pong")).context("binding the pong socket")?;
            let mut buf = [0u8; 16];
            loop {
                let n = me.recv(&mut buf)?;
                let arrived = now_ns();
                if n == 1 {
                    return Ok(ExitCode::SUCCESS);
                }
                // Answer with the one-way time: the ping's stamp is CLOCK_MONOTONIC, shared.
                let mut stamp = [0u8; 8];
                stamp.copy_from_slice(&buf[..8]);
                let one_way = arrived.saturating_sub(u64::from_le_bytes(stamp));
                me.send_to(&one_way.to_le_bytes(), format!("{socket}.ping"))?;
            }
        }
        "iox" => {
            let rt = Runtime::new("bench-pong", domain)?;
            let ping = rt.subscriber(services::BENCH_PING)?;
            let pong = rt.publisher(services::BENCH_PONG)?;
            let _ready = aware_runtime::announce_ready(&rt)?;
            let mut stop = false;
            run_loop(&[ping.listener()], || {
                let arrived = now_ns();
                ping.drain(|p| {
                    if p.seq == u64::MAX {
                        stop = true;
                    } else {
                        // Answer with the one-way time (shared CLOCK_MONOTONIC).
                        let _ = pong.send(BenchPongMsg {
                            seq: p.seq,
                            sent_ns: arrived.saturating_sub(p.sent_ns),
                        });
                    }
                })?;
                Ok(if stop { Next::Stop } else { Next::Wait(None) })
            })?;
            Ok(ExitCode::SUCCESS)
        }
        other => bail!("unknown mode {other}"),
    }
}

/// One-way latency samples (µs) of a blocking ping between two processes: the echo stamps
/// the arrival against the ping's CLOCK_MONOTONIC stamp (one clock for the whole machine), so
/// each sample is one wake-up of a process that slept since the last ping, as in the graph.
fn floor(
    mode: &str,
    pings: u64,
    rate: f64,
    (ping_cpu, pong_cpu): (usize, usize),
    priority: Option<i32>,
    dir: &Path,
) -> Result<Vec<f64>> {
    set_affinity(&[ping_cpu]).with_context(|| format!("running the ping on CPU {ping_cpu}"))?;
    crate::launch::set_realtime(priority).context("setting the ping's priority")?;
    let _ordinary = OrdinaryAgain;
    // Paced like the graph's load: back-to-back pings keep both cores awake and measure a
    // wake-up the graph never gets.
    let gap = Duration::from_secs_f64(1.0 / rate.max(0.001));
    let domain = format!("bench{}-{mode}-{ping_cpu}-{pong_cpu}", std::process::id());
    let socket = dir.join("floor").to_string_lossy().into_owned();
    // Every round binds the same two names afresh.
    for end in ["ping", "pong"] {
        let _ = std::fs::remove_file(format!("{socket}.{end}"));
    }
    let me = std::env::current_exe()?;
    let mut child_cmd = Command::new(me);
    child_cmd
        .args([
            "bench", "pong", "--mode", mode, "--domain", &domain, "--socket", &socket,
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null());
    let cpus_child = vec![pong_cpu];
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: only the async-signal-safe sched_setaffinity and sched_setscheduler run
        // between fork and exec.
        #[allow(unsafe_code)]
        unsafe {
            child_cmd.pre_exec(move || {
                set_affinity(&cpus_child)?;
                if priority.is_some() {
                    crate::launch::set_realtime(priority)?;
                }
                Ok(())
            });
        }
    }
    let mut samples = Vec::with_capacity(pings as usize);
    match mode {
        "uds" => {
            let me = UnixDatagram::bind(format!("{socket}.ping"))?;
            let mut child = child_cmd.spawn()?;
            let target = format!("{socket}.pong");
            let deadline = Instant::now() + Duration::from_secs(5);
            while !Path::new(&target).exists() {
                if Instant::now() > deadline {
                    bail!("the pong process did not bind {target}");
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            let mut buf = [0u8; 16];
            for i in 0..pings + 100 {
                std::thread::sleep(gap);
                me.send_to(&now_ns().to_le_bytes(), &target)?;
                let n = me.recv(&mut buf)?;
                if i >= 100 && n >= 8 {
                    let mut v = [0u8; 8];
                    v.copy_from_slice(&buf[..8]);
                    samples.push(u64::from_le_bytes(v) as f64 / 1e3);
                }
            }
            me.send_to(&[0u8], &target)?;
            let _ = child.wait();
        }
        _ => {
            let rt = Runtime::new("bench-ping", &domain)?;
            let ready = rt.subscriber(services::LAUNCH_READY)?;
            let ping = rt.publisher(services::BENCH_PING)?;
            let pong = rt.subscriber(services::BENCH_PONG)?;
            let mut child = child_cmd.spawn()?;
            let mut up = false;
            run_loop(&[ready.listener()], || {
                ready.drain(|_| up = true)?;
                Ok(if up {
                    Next::Stop
                } else {
                    Next::Wait(Some(Duration::from_secs(5)))
                })
            })?;
            if !up {
                bail!("the pong process did not come up");
            }
            // Wait for each answer in a WaitSet, as every process of the graph does.
            let mut i = 0u64;
            let mut t0 = Instant::now();
            let total = pings + 100;
            ping.send(BenchPingMsg {
                seq: 0,
                sent_ns: now_ns(),
            })?;
            run_loop(&[pong.listener()], || {
                let mut got = false;
                pong.drain(|_| got = true)?;
                if got {
                    if i >= 100 {
                        samples.push(t0.elapsed().as_secs_f64() * 1e6 / 2.0);
                    }
                    i += 1;
                    if i >= total {
                        return Ok(Next::Stop);
                    }
                    std::thread::sleep(gap);
                    t0 = Instant::now();
                    ping.send(BenchPingMsg {
                        seq: i,
                        sent_ns: now_ns(),
                    })?;
                }
                Ok(Next::Wait(Some(Duration::from_secs(5))))
            })?;
            ping.send(BenchPingMsg {
                seq: u64::MAX,
                sent_ns: 0,
            })?;
            let _ = child.wait();
            drop((ready, ping, pong, rt));
            aware_runtime::remove_domain(&domain);
        }
    }
    Ok(samples)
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

struct Stage {
    name: &'static str,
    hops: u32,
    samples: Vec<f64>,
}

impl Stage {
    /// The samples in ascending order.
    fn sorted(&self) -> Vec<f64> {
        let mut v = self.samples.clone();
        v.sort_by(|a, b| a.total_cmp(b));
        v
    }
}

/// The `q`-quantile of ascending samples (NaN when there are none).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        n => sorted[((n - 1) as f64 * q).round() as usize],
    }
}

/// One run of the graph: where it runs and how.
#[derive(Debug, Clone, Copy)]
struct Variant {
    placement: Placement,
    hog: bool,
    spin_us: u64,
    fused: bool,
    realtime: bool,
    record: bool,
}

impl Variant {
    fn describe(&self) -> String {
        let mut s = format!("placement {}", self.placement.name());
        if self.realtime {
            s.push_str(", real-time priorities");
        }
        if self.fused {
            s.push_str(", fused belief + arbiter");
        }
        if self.record {
            s.push_str(", recorded");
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

/// The SCHED_FIFO priority of a process of the benchmark's graph at `--realtime`: rising along
/// the pipeline, so that a stage preempts the one that fed it and its consumer runs before
/// what is left of the stages behind it. A separate filter runs at the server's priority: were
/// it above, whichever of filter and arbiter the server wakes first (the one that joined the
/// event service first, a start-up race) would preempt the server before the other is woken;
/// this way the arbiter, whose assessment ends the pipeline, always goes first.
fn pipeline_priority(name: &str) -> i32 {
    match name {
        "board" => 10,
        "task-server" | "belief" => 11,
        "arbiter" => 12,
        _ => CONSUMER_PRIORITY,
    }
}

/// The harness's own priority at `--realtime`: it stands for the assessment's consumer.
const CONSUMER_PRIORITY: i32 = 13;

fn latency(args: LatencyArgs) -> Result<ExitCode> {
    let (Some(&first), Some(&last)) = (args.cpus.first(), args.cpus.last()) else {
        bail!("--cpus needs at least one CPU");
    };
    let usable = crate::launch::usable_cpus();
    if let Some(bad) = args.cpus.iter().find(|c| !usable.contains(c)) {
        bail!("--cpus: CPU {bad} is not one this process may use (usable: {usable:?})");
    }
    set_affinity(&args.cpus)
        .with_context(|| format!("restricting the benchmark to CPUs {:?}", args.cpus))?;
    if args.realtime {
        crate::launch::set_realtime(Some(1))
            .and_then(|()| crate::launch::set_realtime(None))
            .context("--realtime: SCHED_FIFO is refused here (it needs root or CAP_SYS_NICE)")?;
    }
    let dir = tempfile::tempdir()?;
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
            };
            variants.push(base);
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
            for &spin_us in &args.spin_us {
                variants.push(Variant { spin_us, ..base });
            }
        }
    }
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
            floor(mode, pings, args.rate, cpus, priority, dir.path())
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
        for (i, v) in variants.iter().enumerate() {
            if !args.json {
                eprintln!(
                    "round {}/{rounds}, run {}/{}: {} ({events} presses at {} Hz)",
                    round + 1,
                    i + 1,
                    variants.len(),
                    v.describe(),
                    args.rate
                );
            }
            let part = run_graph(&args, dir.path(), *v, events, round == 0)?;
            match &mut runs[i] {
                Some(r) => r.merge(part),
                slot => *slot = Some(part),
            }
        }
    }
    set_affinity(&args.cpus)?;
    let p50 = |v: &[f64]| percentiles(v).map_or(f64::NAN, |p| p.0);
    let p99 = |v: &[f64]| percentiles(v).map_or(f64::NAN, |p| p.1);
    let mut runs: Vec<RunReport> = runs.into_iter().flatten().collect();
    for r in &mut runs {
        // Each run against the floor of its own scheduling class.
        let f = if r.variant.realtime {
            &floors.iox_realtime
        } else {
            &floors.iox
        };
        r.floor_us = p50(f).max(1e-3);
    }
    if let Some(path) = &args.plot {
        plot_runs(&runs, path)?;
    }
    if args.json {
        let out = serde_json::json!({
            "rounds": rounds,
            "floor_one_way_us": {
                "unix_datagram": {"p50": p50(&floors.uds), "p99": p99(&floors.uds)},
                "iceoryx2_event": {"p50": p50(&floors.iox), "p99": p99(&floors.iox)},
                "iceoryx2_event_across_cores": {"p50": p50(&floors.across), "p99": p99(&floors.across)},
                "iceoryx2_event_realtime": {"p50": p50(&floors.iox_realtime), "p99": p99(&floors.iox_realtime)},
            },
            "runs": runs.iter().map(|r| r.json()).collect::<Vec<_>>(),
        });
        println!("{out:#}");
    } else {
        println!(
            "floor, one wake-up between two processes on one core (one way, {} pings at {} Hz in {rounds} rounds): unix datagram p50 {:.1} µs p99 {:.1} µs; iceoryx2 events p50 {:.1} µs p99 {:.1} µs",
            pings * rounds,
            args.rate,
            p50(&floors.uds),
            p99(&floors.uds),
            p50(&floors.iox),
            p99(&floors.iox)
        );
        if !floors.across.is_empty() {
            println!(
                "across two cores (CPU {first} to CPU {last}), iceoryx2 events: p50 {:.1} µs p99 {:.1} µs",
                p50(&floors.across),
                p99(&floors.across)
            );
        }
        if !floors.iox_realtime.is_empty() {
            println!(
                "on one core at real-time priority, iceoryx2 events: p50 {:.1} µs p99 {:.1} µs (the floor of the real-time runs)",
                p50(&floors.iox_realtime),
                p99(&floors.iox_realtime)
            );
        }
        for r in &runs {
            r.print();
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The distribution of each run's latency from the board, as cumulative shares of the presses
/// (log x): to the assessment, and to the task server's sequenced event.
fn plot_runs(runs: &[RunReport], path: &Path) -> Result<()> {
    use crate::plot::{PALETTE, Panel, Series, line_panels, write_svg_and_png};
    const SHARES: [f64; 15] = [
        0.01, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99, 0.995, 0.999,
    ];
    let panel = |stage: &str, title: &str| Panel {
        title: title.into(),
        x_label: "µs after the board's publish (log)".into(),
        log_x: true,
        series: runs
            .iter()
            .enumerate()
            .filter_map(|(i, r)| {
                let v = r
                    .stages
                    .iter()
                    .find(|s| s.name.starts_with(stage))?
                    .sorted();
                if v.is_empty() {
                    return None;
                }
                Some(Series {
                    label: r.variant.describe().replacen("placement ", "", 1),
                    points: SHARES
                        .iter()
                        .map(|&q| (quantile(&v, q).max(0.1), q))
                        .collect(),
                    colour: PALETTE[i % PALETTE.len()],
                    dashed: r.variant.realtime,
                })
            })
            .collect(),
    };
    let panels = [
        panel(
            "arbiter assessment",
            "board → SA assessment: share of presses within x",
        ),
        panel(
            "sequenced event (server's stamp)",
            "board → sequenced event (1 hop)",
        ),
    ];
    let svg = line_panels(
        "aware bench latency (dashed: real-time priorities)",
        &panels,
        1200,
        520,
    )?;
    write_svg_and_png(&svg, path)?;
    eprintln!(
        "wrote {} and {}",
        path.display(),
        path.with_extension("png").display()
    );
    Ok(())
}

/// The floor's samples (µs, one way), pooled over the rounds.
#[derive(Debug, Default)]
struct Floors {
    uds: Vec<f64>,
    iox: Vec<f64>,
    across: Vec<f64>,
    iox_realtime: Vec<f64>,
}

struct RunReport {
    variant: Variant,
    sent: u64,
    stages: Vec<Stage>,
    lost_events: u64,
    lost_predictions: u64,
    lost_assessments: u64,
    idle_cpu: Vec<(String, f64)>,
    load_cpu: Vec<(String, f64)>,
    floor_us: f64,
    seconds: f64,
}

impl RunReport {
    /// Adds another round of the same variant.
    fn merge(&mut self, other: RunReport) {
        let (a, b) = (self.seconds, other.seconds);
        for ((_, p), (_, q)) in self.load_cpu.iter_mut().zip(&other.load_cpu) {
            *p = (*p * a + q * b) / (a + b).max(1e-9);
        }
        if self.idle_cpu.is_empty() {
            self.idle_cpu = other.idle_cpu;
        }
        for (s, o) in self.stages.iter_mut().zip(other.stages) {
            s.samples.extend(o.samples);
        }
        self.sent += other.sent;
        self.lost_events += other.lost_events;
        self.lost_predictions += other.lost_predictions;
        self.lost_assessments += other.lost_assessments;
        self.seconds += other.seconds;
    }

    fn print(&self) {
        println!(
            "\n{}: {} presses at the board in {:.1} s; lost: {} events, {} predictions, {} assessments",
            self.variant.describe(),
            self.sent,
            self.seconds,
            self.lost_events,
            self.lost_predictions,
            self.lost_assessments
        );
        println!(
            "{:<40} {:>4} {:>9} {:>9} {:>9} {:>9} {:>12}",
            "stage (from the board's publish)",
            "hops",
            "p50 µs",
            "p90 µs",
            "p99 µs",
            "max µs",
            "p50/(hops*iox floor)"
        );
        for s in &self.stages {
            let v = s.sorted();
            if v.is_empty() {
                continue;
            }
            let at = |q: f64| quantile(&v, q);
            println!(
                "{:<40} {:>4} {:>9.0} {:>9.0} {:>9.0} {:>9.0} {:>12.2}",
                s.name,
                s.hops,
                at(0.5),
                at(0.9),
                at(0.99),
                v[v.len() - 1],
                at(0.5) / (f64::from(s.hops) * self.floor_us)
            );
        }
        let cpu = |v: &[(String, f64)]| {
            v.iter()
                .map(|(n, p)| format!("{n} {p:.1}%"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        println!("CPU (of one core) idle: {}", cpu(&self.idle_cpu));
        println!("CPU (of one core) under load: {}", cpu(&self.load_cpu));
    }

    fn json(&self) -> serde_json::Value {
        let stages: Vec<serde_json::Value> = self
            .stages
            .iter()
            .map(|s| {
                let v = s.sorted();
                let at = |q: f64| quantile(&v, q);
                serde_json::json!({
                    "stage": s.name, "hops": s.hops, "n": v.len(),
                    "p50_us": at(0.5), "p90_us": at(0.9), "p99_us": at(0.99), "max_us": v.last(),
                    "p50_over_hops_floor": at(0.5) / (f64::from(s.hops) * self.floor_us),
                })
            })
            .collect();
        serde_json::json!({
            "placement": self.variant.placement.name(), "realtime": self.variant.realtime,
            "recorded": self.variant.record,
            "hog": self.variant.hog, "fused": self.variant.fused,
            "spin_us": self.variant.spin_us, "presses": self.sent, "seconds": self.seconds,
            "lost": {"events": self.lost_events, "predictions": self.lost_predictions, "assessments": self.lost_assessments},
            "stages": stages,
            "cpu_idle_percent": self.idle_cpu.iter().map(|(n, p)| serde_json::json!({"process": n, "percent": p})).collect::<Vec<_>>(),
            "cpu_load_percent": self.load_cpu.iter().map(|(n, p)| serde_json::json!({"process": n, "percent": p})).collect::<Vec<_>>(),
        })
    }
}

/// Puts the calling thread back to ordinary scheduling when dropped.
struct OrdinaryAgain;

impl Drop for OrdinaryAgain {
    fn drop(&mut self) {
        let _ = crate::launch::set_realtime(None);
    }
}

/// One run of the graph with `events` presses; `measure_idle` also measures the CPU of the
/// idle graph (a second before the presses).
fn run_graph(
    args: &LatencyArgs,
    dir: &Path,
    variant: Variant,
    presses: u64,
    measure_idle: bool,
) -> Result<RunReport> {
    let Variant {
        placement,
        hog,
        spin_us,
        fused,
        realtime,
        record,
    } = variant;
    // The harness is the graph's consumer: it runs where the placement puts process 0.
    let mine = placement.cpus(&args.cpus, 0);
    set_affinity(&mine).with_context(|| format!("running the harness on CPUs {mine:?}"))?;
    // One episode that never ends: the human's only button is red, the board presses brown.
    let task = dir.join("bench-task.json");
    std::fs::write(
        &task,
        r#"{"n_states":2,"start":0,"goal":1,"edges":[{"from":0,"to":1,"actor":"human","colour":"red"}],
            "human_board":["red","orange","yellow","green","light_blue","dark_blue","purple","rose","brown"],
            "robot_board":["red","orange","yellow","green","light_blue","dark_blue","purple","rose","brown"]}"#,
    )?;
    let launch = dir.join("bench.toml");
    std::fs::write(
        &launch,
        format!(
            "[experiment]\nparticipants = 1\nhabituation = 0\nepisodes = 1\nspeed = 1.0\n[experiment.session.rules]\npreview_ms = 0\n\n\
             [[process]]\nname = \"task-server\"\nservice = \"task-server\"\nconfig = {{ task_file = {:?} }}\n\n\
             [[process]]\nname = \"board\"\nservice = \"board\"\nconfig = {{ backend = \"bench\", events = {}, rate_hz = {}, colour = \"brown\" }}\n\n\
             {}",
            task.to_string_lossy(),
            presses,
            args.rate,
            if fused {
                "[[process]]\nname = \"arbiter\"\nservice = \"arbiter\"\nconfig = { publish_filter = true }\n"
            } else {
                "[[process]]\nname = \"belief\"\nservice = \"belief\"\n\n[[process]]\nname = \"arbiter\"\nservice = \"arbiter\"\n"
            }
        ),
    )?;
    let over = Overrides::default();
    let mut plan = load_plan(&launch, &over)?;
    for (i, p) in plan.processes.iter_mut().enumerate() {
        p.cpus = placement.cpus(&args.cpus, i + 1);
        if realtime {
            p.priority = Some(pipeline_priority(&p.name));
        }
        if spin_us > 0 {
            p.env.insert("AWARE_SPIN_US".into(), spin_us.to_string());
        }
    }
    if record {
        // After the placement: the recorder goes where the graph is not.
        let mut o = crate::launch::RecordOptions::default();
        o.record = Some(dir.join("bench.mcap"));
        crate::launch::apply_record_options(&mut plan, &o)?;
    }
    let rt = Runtime::new("bench", &plan.domain)?;
    let ready = rt.subscriber(services::LAUNCH_READY)?;
    let control = rt.publisher(services::LAUNCH_CONTROL)?;
    let origin = now_ns();
    let (tx, rx) = mpsc::channel::<Notice>();
    let wake = crate::launch::WakeSender::new(&plan.domain);
    let mut children = Vec::new();
    for p in &plan.processes {
        let pid = spawn(p, &plan.domain, origin, 1.0, tx.clone(), wake.clone())?;
        children.push(crate::launch::Child::started(p.clone(), pid));
    }
    let pids: Vec<(String, u32)> = children
        .iter()
        .filter_map(|c| c.pid().map(|p| (c.name().to_string(), p)))
        .collect();
    let mut up: Vec<String> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    run_loop(&[ready.listener()], || {
        ready.drain(|r| up.push(r.name.to_string()))?;
        Ok(
            if up.len() >= plan.processes.len() || Instant::now() > deadline {
                Next::Stop
            } else {
                Next::Wait(Some(Duration::from_millis(200)))
            },
        )
    })?;
    if up.len() < plan.processes.len() {
        bail!("the graph did not come up: only {up:?}");
    }
    // The harness subscribes after the graph is up, so that a publisher wakes it after the
    // graph's own consumers (iceoryx2 notifies listeners in the order they joined): measuring
    // the sequenced event must not delay the filter and the arbiter that also wait for it.
    let events = rt.subscriber(services::TASK_EVENTS)?;
    let predictions = rt.subscriber(services::BELIEF_PREDICTION)?;
    let assessments = rt.subscriber(services::SA_ASSESSMENT)?;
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
    let _realtime = if realtime {
        crate::launch::set_realtime(Some(CONSUMER_PRIORITY))
            .context("running the harness at a real-time priority")?;
        Some(OrdinaryAgain)
    } else {
        None
    };
    let hog_child = if hog {
        let me = std::env::current_exe()?;
        let secs = presses as f64 / args.rate + 5.0;
        let mut cmd = Command::new(me);
        cmd.args(["bench", "hog", "--seconds", &secs.to_string()]);
        let last = *args.cpus.last().unwrap_or(&1);
        {
            use std::os::unix::process::CommandExt;
            // SAFETY: only the async-signal-safe sched_setaffinity and sched_setscheduler run
            // between fork and exec.
            #[allow(unsafe_code)]
            unsafe {
                cmd.pre_exec(move || {
                    set_affinity(&[last])?;
                    // An ordinary process, whatever the harness is: a real-time busy loop would
                    // starve the graph's processes on that core instead of competing with them.
                    crate::launch::set_realtime(None)
                });
            }
        }
        Some(cmd.spawn()?)
    } else {
        None
    };
    let started = Instant::now();
    let before: Vec<u64> = pids.iter().map(|(_, p)| cpu_ticks(*p)).collect();
    control.send(ControlMsg::start())?;
    let mut sent_at: Vec<u64> = Vec::new();
    let mut press_seq: Vec<u64> = Vec::new();
    let mut at_server: Vec<f64> = Vec::new();
    let mut event_seen: Vec<f64> = Vec::new();
    let mut prediction_seen: BTreeMap<u64, u64> = BTreeMap::new();
    let mut assessment_seen: BTreeMap<u64, u64> = BTreeMap::new();
    let clock = aware_runtime::ExperimentClock::new(origin, 1.0);
    let expected = presses;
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
                press_seq.push(e.seq);
                sent_at.push(e.input_ns);
                at_server.push(e.t_ns.saturating_sub(e.input_ns) as f64 / 1e3);
                event_seen.push(now.saturating_sub(e.input_ns) as f64 / 1e3);
            }
        })?;
        predictions.drain(|p| {
            prediction_seen.insert(p.seq, now);
        })?;
        assessments.drain(|a| {
            assessment_seen.insert(a.seq, now);
        })?;
        let done = press_seq.len() as u64 >= expected
            && press_seq
                .iter()
                .all(|s| prediction_seen.contains_key(s) && assessment_seen.contains_key(s));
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
    let lag = |seen: &BTreeMap<u64, u64>| -> Vec<f64> {
        press_seq
            .iter()
            .zip(&sent_at)
            .filter_map(|(s, sent)| seen.get(s).map(|t| t.saturating_sub(*sent) as f64 / 1e3))
            .collect()
    };
    let prediction_lag = lag(&prediction_seen);
    let assessment_lag = lag(&assessment_seen);
    let report = RunReport {
        variant,
        sent: presses,
        lost_events: presses.saturating_sub(press_seq.len() as u64),
        lost_predictions: press_seq
            .iter()
            .filter(|s| !prediction_seen.contains_key(s))
            .count() as u64,
        lost_assessments: press_seq
            .iter()
            .filter(|s| !assessment_seen.contains_key(s))
            .count() as u64,
        stages: vec![
            Stage {
                name: "sequenced event (server's stamp)",
                hops: 1,
                samples: at_server,
            },
            Stage {
                name: "sequenced event (seen here)",
                hops: 2,
                samples: event_seen,
            },
            Stage {
                name: "filter prediction (seen here)",
                hops: 3,
                samples: prediction_lag,
            },
            Stage {
                name: "arbiter assessment (seen here)",
                hops: 3,
                samples: assessment_lag,
            },
        ],
        idle_cpu,
        load_cpu,
        floor_us: f64::NAN,
        seconds,
    };
    if let Some(mut h) = hog_child {
        let _ = h.kill();
        let _ = h.wait();
    }
    wake.close();
    stop_all(&mut children, &rx, Duration::from_secs(2), true);
    drop((ready, control, events, predictions, assessments, rt));
    aware_runtime::remove_domain(&plan.domain);
    Ok(report)
}
