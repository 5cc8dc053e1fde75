//! `aware bench ports`: what each port operation costs in one process, nobody waiting on the
//! other side.

use std::time::Instant;

use aware_runtime::Runtime;

use crate::BenchError;
use crate::messages::{BENCH_PING, BenchPingMsg};

/// Runs every operation `n` times; returns each one's mean cost, in µs.
pub fn ports(n: u64) -> Result<Vec<(&'static str, f64)>, BenchError> {
    let domain = format!("bench{}-ports", std::process::id());
    let rt = Runtime::new("bench-ports", &domain)?;
    let ping = rt.publisher(BENCH_PING)?;
    let subs: Vec<_> = (0..3)
        .map(|_| rt.subscriber(BENCH_PING))
        .collect::<Result<_, _>>()?;
    let mut out = Vec::new();
    let mut time = |what: &'static str, f: &mut dyn FnMut()| {
        let t = Instant::now();
        for _ in 0..n {
            f();
        }
        out.push((what, t.elapsed().as_secs_f64() * 1e6 / n.max(1) as f64));
    };
    let msg = BenchPingMsg { seq: 1, sent_ns: 2 };
    time("clock read (monotonic_ns)", &mut || {
        std::hint::black_box(aware_runtime::monotonic_ns());
    });
    time("send + notify, 3 subscribers, then 3 drains", &mut || {
        let _ = ping.send(msg);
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
        let _ = ping.send(msg);
        for s in &subs {
            let _ = s.listener().try_wait(|_| {});
            let _ = s.drain(|_| {});
        }
    });
    drop((ping, subs, rt));
    aware_runtime::remove_domain(&domain);
    Ok(out)
}
