//! The machine's floor: the one-way latency of a blocking ping between two processes, over a
//! Unix datagram socket, over iceoryx2 events, and (for the bridge's runs) over Zenoh on
//! loopback TCP, paced like the graph's load. The echo ([`pong`]) is `aware bench pong`,
//! started as a one-process plan; [`hog`] is the busy loop of the contention runs.

use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::time::{Duration, Instant};

use aware_interfaces::services::LAUNCH_READY;
use aware_launcher::plan::{Plan, ProcessPlan, Scheduling};
use aware_launcher::spawn::{set_affinity, set_realtime};
use aware_launcher::{Silent, supervise};
use aware_runtime::{Exit, Next, Runtime, run_loop};

use crate::latency::OrdinaryAgain;
use crate::messages::{BENCH_PING, BENCH_PONG, BenchPingMsg, BenchPongMsg};
use crate::{BenchError, io, me};

fn now_ns() -> u64 {
    aware_runtime::monotonic_ns()
}

/// The echo: answers every ping at once with its one-way time (the ping's stamp is
/// CLOCK_MONOTONIC, one clock for the whole machine), until the last ping.
pub fn pong(mode: &str, domain: &str, socket: &str) -> Result<Exit, BenchError> {
    match mode {
        "uds" => {
            let me = UnixDatagram::bind(format!("{socket}.pong"))
                .map_err(io("binding the pong socket"))?;
            let mut buf = [0u8; 16];
            loop {
                let n = me.recv(&mut buf).map_err(io("receiving a ping"))?;
                let arrived = now_ns();
                if n == 1 {
                    return Ok(Exit::Done);
                }
                let mut stamp = [0u8; 8];
                stamp.copy_from_slice(&buf[..8]);
                let one_way = arrived.saturating_sub(u64::from_le_bytes(stamp));
                me.send_to(&one_way.to_le_bytes(), format!("{socket}.ping"))
                    .map_err(io("answering a ping"))?;
            }
        }
        "iox" => {
            let rt = Runtime::new("bench-pong", domain)?;
            let ping = rt.subscriber(BENCH_PING)?;
            let pong = rt.publisher(BENCH_PONG)?;
            let _ready = aware_runtime::announce_ready(&rt)?;
            let mut stop = false;
            Ok(run_loop(&[ping.listener()], || {
                let arrived = now_ns();
                ping.drain(|p| {
                    if p.seq == u64::MAX {
                        stop = true;
                    } else {
                        let _ = pong.send(BenchPongMsg {
                            seq: p.seq,
                            sent_ns: arrived.saturating_sub(p.sent_ns),
                        });
                    }
                })?;
                Ok(if stop { Next::Stop } else { Next::Wait(None) })
            })?)
        }
        "zenoh" => {
            // The socket is the endpoint to listen on; the domain names the keys.
            aware_zenoh::ping::echo(socket, &format!("aware-bench/{domain}"))
                .map_err(BenchError::Refused)?;
            Ok(Exit::Done)
        }
        other => Err(BenchError::Refused(format!("unknown mode {other}"))),
    }
}

/// Keeps one core busy for `seconds`.
pub fn hog(seconds: f64) {
    let until = Instant::now() + Duration::from_secs_f64(seconds);
    let mut x = 0u64;
    while Instant::now() < until {
        x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
    }
}

/// One-way latency samples (µs) of a blocking ping between two processes: the echo stamps
/// the arrival against the ping's CLOCK_MONOTONIC stamp, so each sample is one wake-up of a
/// process that slept since the last ping, as in the graph.
pub fn floor(
    mode: &str,
    pings: u64,
    rate: f64,
    (ping_cpu, pong_cpu): (usize, usize),
    priority: Option<i32>,
    dir: &Path,
) -> Result<Vec<f64>, BenchError> {
    set_affinity(&[ping_cpu]).map_err(io(format!("running the ping on CPU {ping_cpu}")))?;
    set_realtime(priority).map_err(io("setting the ping's priority"))?;
    let _ordinary = OrdinaryAgain;
    // Paced like the graph's load: back-to-back pings keep both cores awake and measure a
    // wake-up the graph never gets.
    let gap = Duration::from_secs_f64(1.0 / rate.max(0.001));
    let socket = if mode == "zenoh" {
        format!("tcp/127.0.0.1:{}", crate::free_port()?)
    } else {
        let socket = dir.join("floor").to_string_lossy().into_owned();
        // Every round binds the same two names afresh.
        for end in ["ping", "pong"] {
            let _ = std::fs::remove_file(format!("{socket}.{end}"));
        }
        socket
    };
    let mut plan = Plan::new(Default::default());
    plan.domain = format!("bench{}-{mode}-{ping_cpu}-{pong_cpu}", std::process::id());
    let args = ["bench", "pong", "--mode", mode, "--domain", &plan.domain];
    let mut args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    args.extend(["--socket".to_string(), socket.clone()]);
    plan.add(ProcessPlan {
        cpus: vec![pong_cpu],
        scheduling: priority.map_or(Scheduling::Inherit, Scheduling::Fifo),
        ..ProcessPlan::exec("pong", me()?, args)
    })?;
    let mut samples = Vec::with_capacity(pings as usize);
    let total = pings + 100;
    match mode {
        "uds" => {
            let me =
                UnixDatagram::bind(format!("{socket}.ping")).map_err(io("binding the ping"))?;
            let graph = supervise::start(&plan, &Silent, Duration::from_secs(5))?;
            let target = format!("{socket}.pong");
            let deadline = Instant::now() + Duration::from_secs(5);
            while !Path::new(&target).exists() {
                if Instant::now() > deadline {
                    return Err(BenchError::Refused(format!(
                        "the pong process did not bind {target}"
                    )));
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            let mut buf = [0u8; 16];
            let send = |bytes: &[u8]| me.send_to(bytes, &target).map_err(io("sending a ping"));
            for i in 0..total {
                std::thread::sleep(gap);
                send(&now_ns().to_le_bytes())?;
                let n = me.recv(&mut buf).map_err(io("receiving a pong"))?;
                if i >= 100 && n >= 8 {
                    let mut v = [0u8; 8];
                    v.copy_from_slice(&buf[..8]);
                    samples.push(u64::from_le_bytes(v) as f64 / 1e3);
                }
            }
            send(&[0u8])?;
            graph.close();
        }
        "zenoh" => {
            let graph = supervise::start(&plan, &Silent, Duration::from_secs(5))?;
            let prefix = format!("aware-bench/{}", plan.domain);
            let patience = Duration::from_secs(10);
            let measured = aware_zenoh::ping::ping(&socket, &prefix, pings, 100, gap, patience);
            graph.close();
            samples = measured.map_err(BenchError::Refused)?;
        }
        _ => {
            // Subscribed before the echo starts: its ready message is not kept for latecomers.
            let rt = Runtime::new("bench-ping", &plan.domain)?;
            let ready = rt.subscriber(LAUNCH_READY)?;
            let ping = rt.publisher(BENCH_PING)?;
            let pong = rt.subscriber(BENCH_PONG)?;
            let graph = supervise::start(&plan, &Silent, Duration::from_secs(5))?;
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
                return Err(BenchError::Refused(
                    "the pong process did not come up".into(),
                ));
            }
            // Wait for each answer in a WaitSet, as every process of the graph does.
            let mut i = 0u64;
            let mut t0 = Instant::now();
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
            drop((ready, ping, pong, rt));
            graph.close();
        }
    }
    Ok(samples)
}
