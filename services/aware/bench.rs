//! `aware bench`: the command line of the benchmarks (`aware_bench`; the filter's own work,
//! `bench_filter`), and the latency chart.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Result, bail};
use aware_bench::latency::LatencyArgs;
use aware_bench::report::RunReport;
use aware_core::stats::{quantile, sorted};

#[derive(Debug, clap::Subcommand)]
pub enum BenchCommand {
    /// Latency of the process graph, and the machine's floor
    Latency(LatencyArgs),
    /// What the belief filter's own work costs per event on simulated sessions: the CPU's
    /// instruction and cycle counters (steady from run to run where time is not), the time,
    /// and a digest of its predictions (the same digest: the same predictions, bit for bit)
    Filter(crate::bench_filter::FilterBenchArgs),
    /// Throughput of the recorder process under the graph's message mix
    Record {
        /// Messages to publish
        #[arg(long, default_value_t = 200_000)]
        messages: u64,
        /// Keep the recording here (default: a temporary file)
        #[arg(short, long = "out", alias = "output")]
        output: Option<PathBuf>,
        /// Print JSON instead of text
        #[arg(long)]
        json: bool,
    },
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
    /// What a drawing of the belief costs (the Foxglove view's `/aware/belief/figure`): the
    /// SVG and its PNG, on the default task
    Figure {
        /// Drawings to time
        #[arg(long, default_value_t = 50)]
        n: u32,
    },
    /// Keeps one core busy (the benchmark's contention run starts it)
    #[command(hide = true)]
    Hog {
        #[arg(long)]
        seconds: f64,
    },
}

pub fn run(cmd: BenchCommand) -> Result<ExitCode> {
    match cmd {
        BenchCommand::Latency(args) => {
            let console = crate::progress::Live::new("bench latency", args.json);
            let report = aware_bench::latency::latency(&args, &console);
            console.finish();
            let report = report?;
            if let Some(path) = &args.plot {
                plot_runs(&report.runs, path)?;
            }
            if args.json {
                println!("{:#}", report.json());
            } else {
                print!("{}", report.text());
            }
        }
        BenchCommand::Filter(args) => crate::bench_filter::run(&args)?,
        BenchCommand::Record {
            messages,
            output,
            json,
        } => {
            let dir = tempfile::tempdir()?;
            let output = output.unwrap_or_else(|| dir.path().join("bench.mcap"));
            let console = crate::progress::Live::new("bench record", json);
            aware_launcher::Console::progress(
                &console,
                &format!("{messages} messages through the recorder"),
            );
            let report = aware_bench::record::record_bench(messages, &output);
            console.finish();
            let report = report?;
            if json {
                println!("{}", report.json());
            } else {
                println!("{}", report.text());
            }
            if !report.lossless() {
                bail!("the recorder lost messages or did not finish its file");
            }
        }
        BenchCommand::Pong {
            mode,
            domain,
            socket,
        } => {
            aware_bench::floor::pong(&mode, &domain, &socket)?;
        }
        BenchCommand::Ports { n } => {
            for (what, us) in aware_bench::ports::ports(n)? {
                println!("{what:<50} {us:>8.2} µs");
            }
        }
        BenchCommand::Figure { n } => figure_cost(n.max(1))?,
        BenchCommand::Hog { seconds } => aware_bench::floor::hog(seconds),
    }
    Ok(ExitCode::SUCCESS)
}

/// Times `n` drawings of a belief on the default task, as the Foxglove view makes them.
fn figure_cost(n: u32) -> Result<()> {
    use aware_figures::{Rasteriser, Snapshot, belief_lines, belief_snapshot};
    let task = aware_core::generate::generate_task(1, &Default::default())?;
    let p_state: Vec<f64> = (0..task.n_states())
        .map(|s| 1.0 / (1.0 + s as f64))
        .collect();
    let p_edge_known: Vec<f64> = task.edges().iter().map(|_| 0.4).collect();
    let started = std::time::Instant::now();
    let raster = Rasteriser::new();
    let fonts = started.elapsed();
    let snap = Snapshot {
        task: &task,
        p_state: &p_state,
        p_edge_known: &p_edge_known,
        true_state: task.start(),
        title: "participant 1, episode 0: belief after event 3 (transition)".into(),
        lines: belief_lines(0.9, 0.1, &[1.0 / 12.0; 12]),
    };
    let (mut svg_s, mut png_s, mut bytes) = (Vec::new(), Vec::new(), 0);
    for _ in 0..n {
        let t = std::time::Instant::now();
        let svg = belief_snapshot(&snap, 1100, 520)?;
        svg_s.push(t.elapsed().as_secs_f64() * 1e3);
        let t = std::time::Instant::now();
        bytes = raster.png(&svg)?.len();
        png_s.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let p50 = |v: &[f64]| quantile(&sorted(v), 0.5);
    println!(
        "{n} drawings of the belief (1100 x 520): SVG p50 {:.2} ms, PNG p50 {:.2} ms (max {:.2}), {bytes} bytes; fonts read once in {:.0} ms",
        p50(&svg_s),
        p50(&png_s),
        png_s.iter().copied().fold(0.0, f64::max),
        fonts.as_secs_f64() * 1e3
    );
    Ok(())
}

/// The distribution of each run's latency from the board, as cumulative shares of the presses
/// (log x): to the assessment, and to the task server's sequenced event.
fn plot_runs(runs: &[RunReport], path: &Path) -> Result<()> {
    use aware_figures::{PALETTE, Panel, Series, YAxis, line_panels, write_svg_and_png};
    const SHARES: [f64; 15] = [
        0.01, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99, 0.995, 0.999,
    ];
    let panel = |stage: &str, title: &str| Panel {
        title: title.into(),
        x_label: "µs after the board's publish (log)".into(),
        y_label: "share of presses".into(),
        y: YAxis::Rate,
        log_x: true,
        series: runs
            .iter()
            .enumerate()
            .filter_map(|(i, r)| {
                let s = r.stages.iter().find(|s| s.name.starts_with(stage))?;
                let v = sorted(&s.samples);
                if v.is_empty() {
                    return None;
                }
                let points = SHARES
                    .iter()
                    .map(|&q| (quantile(&v, q).max(0.1), q))
                    .collect();
                Some(
                    Series::line(
                        r.variant.describe().replacen("placement ", "", 1),
                        points,
                        PALETTE[i % PALETTE.len()],
                    )
                    .dashed(r.variant.realtime),
                )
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
