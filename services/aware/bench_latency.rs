//! `cargo bench --bench latency`: runs `aware bench latency` (the process graph against the
//! machine's floor: the hot path on one core and shared by the kernel, fused and not, the other
//! core busy, and at real-time priorities where this machine allows them) and prints its report.

use std::process::Command;

fn main() {
    // `cargo bench` passes `--bench`; any further arguments go to the benchmark.
    let extra: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_aware"));
    cmd.args([
        "bench",
        "latency",
        "--placement",
        "together,shared",
        "--fused",
        "--hog",
    ]);
    if aware_launcher::spawn::realtime_allowed() {
        cmd.arg("--realtime");
    } else {
        eprintln!("(no --realtime runs: SCHED_FIFO needs root or CAP_SYS_NICE)");
    }
    match cmd.args(&extra).status() {
        Ok(s) if s.success() => {}
        Ok(s) => {
            eprintln!("aware bench latency failed: {s}");
            std::process::exit(1);
        }
        Err(e) => {
            eprintln!("cannot run aware: {e}");
            std::process::exit(1);
        }
    }
}
