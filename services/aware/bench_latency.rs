//! `cargo bench --bench latency`: runs `aware bench latency` (the process graph against the
//! machine's floor, with the contention and fused runs) and prints its report.

use std::process::Command;

fn main() {
    // `cargo bench` passes `--bench`; any further arguments go to the benchmark.
    let extra: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let status = Command::new(env!("CARGO_BIN_EXE_aware"))
        .args(["bench", "latency", "--hog", "--fused"])
        .args(&extra)
        .status();
    match status {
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
