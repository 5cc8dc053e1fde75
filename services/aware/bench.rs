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
    /// Pin each process to one of the CPUs, round robin, instead of letting them share all
    #[arg(long)]
    pin: bool,
    /// Also run the fused graph: the arbiter publishes the filter's outputs, no belief process
    #[arg(long)]
    fused: bool,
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
            let ping = rt.subscriber::<BenchPingMsg>(services::BENCH_PING)?;
            let pong = rt.publisher::<BenchPongMsg>(services::BENCH_PONG)?;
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
fn floor(mode: &str, pings: u64, rate: f64, cpus: &[usize], dir: &Path) -> Result<Vec<f64>> {
    // Paced like the graph's load: back-to-back pings keep both cores awake and measure a
    // wake-up the graph never gets.
    let gap = Duration::from_secs_f64(1.0 / rate.max(0.001));
    let domain = format!("bench{}-{mode}", std::process::id());
    let socket = dir.join("floor").to_string_lossy().into_owned();
    let me = std::env::current_exe()?;
    let mut child_cmd = Command::new(me);
    child_cmd
        .args([
            "bench", "pong", "--mode", mode, "--domain", &domain, "--socket", &socket,
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null());
    let cpus_child = cpus.to_vec();
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: only the async-signal-safe sched_setaffinity runs between fork and exec.
        #[allow(unsafe_code)]
        unsafe {
            child_cmd.pre_exec(move || set_affinity(&cpus_child));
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
            let ready = rt.subscriber::<ReadyMsg>(services::LAUNCH_READY)?;
            let ping = rt.publisher::<BenchPingMsg>(services::BENCH_PING)?;
            let pong = rt.subscriber::<BenchPongMsg>(services::BENCH_PONG)?;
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

fn latency(args: LatencyArgs) -> Result<ExitCode> {
    set_affinity(&args.cpus).context("restricting the benchmark to its CPUs")?;
    let dir = tempfile::tempdir()?;
    let uds = floor("uds", args.pings, args.rate, &args.cpus, dir.path())?;
    let iox = floor("iox", args.pings, args.rate, &args.cpus, dir.path())?;
    let (uds_p50, uds_p99, _) = percentiles(&uds).unwrap_or_default();
    let (iox_p50, iox_p99, _) = percentiles(&iox).unwrap_or_default();
    // The graph's hops are iceoryx2 event wake-ups: its floor is theirs.
    let floor_us = iox_p50.max(1e-3);

    let mut runs = vec![run_graph(&args, dir.path(), false, 0, floor_us)?];
    if args.hog {
        runs.push(run_graph(&args, dir.path(), true, 0, floor_us)?);
    }
    for &spin in &args.spin_us {
        runs.push(run_graph(&args, dir.path(), false, spin, floor_us)?);
    }
    if args.fused {
        let mut fused = run_graph_with(&args, dir.path(), false, 0, floor_us, true)?;
        fused.fused = true;
        runs.push(fused);
    }
    if args.json {
        let out = serde_json::json!({
            "floor_one_way_us": {
                "unix_datagram": {"p50": uds_p50, "p99": uds_p99},
                "iceoryx2_event": {"p50": iox_p50, "p99": iox_p99},
            },
            "runs": runs.iter().map(|r| r.json()).collect::<Vec<_>>(),
        });
        println!("{out:#}");
    } else {
        println!(
            "floor, one hop between two processes (one way, {} pings at {} Hz): unix datagram p50 {uds_p50:.1} µs p99 {uds_p99:.1} µs; iceoryx2 events p50 {iox_p50:.1} µs p99 {iox_p99:.1} µs",
            args.pings, args.rate
        );
        for r in &runs {
            r.print();
        }
    }
    Ok(ExitCode::SUCCESS)
}

struct RunReport {
    fused: bool,
    hog: bool,
    spin_us: u64,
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
    fn print(&self) {
        println!(
            "\n{} presses at the board{} in {:.1} s; lost: {} events, {} predictions, {} assessments",
            self.sent,
            if self.hog {
                ", the other core busy"
            } else {
                ""
            },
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
            let mut v = s.samples.clone();
            v.sort_by(|a, b| a.total_cmp(b));
            if v.is_empty() {
                continue;
            }
            let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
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
                let mut v = s.samples.clone();
                v.sort_by(|a, b| a.total_cmp(b));
                let at = |q: f64| {
                    if v.is_empty() {
                        f64::NAN
                    } else {
                        v[((v.len() - 1) as f64 * q).round() as usize]
                    }
                };
                serde_json::json!({
                    "stage": s.name, "hops": s.hops, "n": v.len(),
                    "p50_us": at(0.5), "p90_us": at(0.9), "p99_us": at(0.99), "max_us": v.last(),
                    "p50_over_hops_floor": at(0.5) / (f64::from(s.hops) * self.floor_us),
                })
            })
            .collect();
        serde_json::json!({
            "hog": self.hog, "fused": self.fused, "spin_us": self.spin_us, "presses": self.sent, "seconds": self.seconds,
            "lost": {"events": self.lost_events, "predictions": self.lost_predictions, "assessments": self.lost_assessments},
            "stages": stages,
            "cpu_idle_percent": self.idle_cpu.iter().map(|(n, p)| serde_json::json!({"process": n, "percent": p})).collect::<Vec<_>>(),
            "cpu_load_percent": self.load_cpu.iter().map(|(n, p)| serde_json::json!({"process": n, "percent": p})).collect::<Vec<_>>(),
        })
    }
}

fn run_graph(
    args: &LatencyArgs,
    dir: &Path,
    hog: bool,
    spin_us: u64,
    floor_us: f64,
) -> Result<RunReport> {
    run_graph_with(args, dir, hog, spin_us, floor_us, false)
}

fn run_graph_with(
    args: &LatencyArgs,
    dir: &Path,
    hog: bool,
    spin_us: u64,
    floor_us: f64,
    fused: bool,
) -> Result<RunReport> {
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
            args.events,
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
        p.cpus = if args.pin && !args.cpus.is_empty() {
            vec![args.cpus[i % args.cpus.len()]]
        } else {
            args.cpus.clone()
        };
        if spin_us > 0 {
            p.env.insert("AWARE_SPIN_US".into(), spin_us.to_string());
        }
    }
    let rt = Runtime::new("bench", &plan.domain)?;
    let ready = rt.subscriber::<ReadyMsg>(services::LAUNCH_READY)?;
    let control = rt.publisher::<ControlMsg>(services::LAUNCH_CONTROL)?;
    let events = rt.subscriber::<TaskEventMsg>(services::TASK_EVENTS)?;
    let predictions = rt.subscriber::<ActionPredictionMsg>(services::BELIEF_PREDICTION)?;
    let assessments = rt.subscriber::<SaAssessmentMsg>(services::SA_ASSESSMENT)?;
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
    // Idle: one second before the session starts.
    let tick = 100.0;
    let before: Vec<u64> = pids.iter().map(|(_, p)| cpu_ticks(*p)).collect();
    std::thread::sleep(Duration::from_secs(1));
    let idle_cpu: Vec<(String, f64)> = pids
        .iter()
        .zip(&before)
        .map(|((n, p), b)| (n.clone(), (cpu_ticks(*p) - b) as f64 / tick * 100.0))
        .collect();
    let hog_child = if hog {
        let me = std::env::current_exe()?;
        let secs = args.events as f64 / args.rate + 5.0;
        let mut cmd = Command::new(me);
        cmd.args(["bench", "hog", "--seconds", &secs.to_string()]);
        let last = *args.cpus.last().unwrap_or(&1);
        {
            use std::os::unix::process::CommandExt;
            // SAFETY: only the async-signal-safe sched_setaffinity runs between fork and exec.
            #[allow(unsafe_code)]
            unsafe {
                cmd.pre_exec(move || set_affinity(&[last]));
            }
        }
        Some(cmd.spawn()?)
    } else {
        None
    };
    let started = Instant::now();
    let before: Vec<u64> = pids.iter().map(|(_, p)| cpu_ticks(*p)).collect();
    control.send(ControlMsg {
        kind: control_kind::START,
        events: 0,
    })?;
    let mut sent_at: Vec<u64> = Vec::new();
    let mut press_seq: Vec<u64> = Vec::new();
    let mut at_server: Vec<f64> = Vec::new();
    let mut event_seen: Vec<f64> = Vec::new();
    let mut prediction_seen: BTreeMap<u64, u64> = BTreeMap::new();
    let mut assessment_seen: BTreeMap<u64, u64> = BTreeMap::new();
    let clock = aware_runtime::ExperimentClock::new(origin, 1.0);
    let expected = args.events;
    let limit = Duration::from_secs_f64(args.events as f64 / args.rate + 10.0);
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
            if e.kind == event_kind::HUMAN_PRESS {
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
        fused: false,
        hog,
        spin_us,
        sent: args.events,
        lost_events: args.events.saturating_sub(press_seq.len() as u64),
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
        floor_us,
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
