//! `aware sweep`: the paper's hyperparameter analysis (III.D) — n_mem, τ, γ and w varied one
//! at a time around the given config, for both Q models — as a CSV table and a chart.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use aware_core::QModel;
use aware_core::belief::FilterConfig;
use aware_core::eval::{filter_predictions, moments, score};

use crate::eval::{load_episodes, load_filter_config};
use aware_figures::{PALETTE, Panel, Series, YAxis, line_panels, write_svg_and_png};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The session: a JSON Lines log, or an MCAP recording (`aware launch --record`)
    file: PathBuf,
    /// The config the sweep varies around (TOML); defaults are the paper's (the sweep is of the
    /// paper's filter)
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Where to write the table
    #[arg(
        short,
        long = "out",
        alias = "output",
        value_name = "FILE",
        default_value = "sweep.csv"
    )]
    output: PathBuf,
    /// Where to write the chart (SVG, and PNG beside it)
    #[arg(long, value_name = "FILE", default_value = "sweep.svg")]
    plot: PathBuf,
    /// Include the habituation episodes
    #[arg(long)]
    with_habituation: bool,
    /// Print one JSON object (every row) instead of the table
    #[arg(long)]
    json: bool,
}

/// One hyperparameter and the values it takes.
struct Axis {
    /// What the panel's title says the parameter is.
    what: &'static str,
    name: &'static str,
    log: bool,
    values: Vec<f64>,
    set: fn(&mut FilterConfig, f64),
}

fn axes() -> Vec<Axis> {
    vec![
        Axis {
            name: "n_mem",
            what: "n_mem: buttons the human can remember",
            log: false,
            values: (2..=8).map(f64::from).collect(),
            set: |c, v| c.n_mem = v as usize,
        },
        Axis {
            name: "tau",
            what: "τ: rationality of the choice (log)",
            log: true,
            values: vec![0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0],
            set: |c, v| c.tau = v,
        },
        Axis {
            name: "gamma",
            what: "γ: discount of task gathering",
            log: false,
            values: vec![0.0, 0.25, 0.5, 0.75, 1.0],
            set: |c, v| c.gamma = v,
        },
        Axis {
            name: "w",
            what: "w: weight of a mistake against time (log)",
            log: true,
            values: vec![0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0],
            set: |c, v| c.w = v,
        },
    ]
}

pub fn run(args: Args) -> Result<ExitCode> {
    // The sweep is of the paper's hyperparameters: it runs the paper's filter.
    let base = load_filter_config(args.config.as_deref())?.paper();
    let (episodes, _) = load_episodes(&args.file, args.with_habituation)?;
    let ms = moments(&episodes);
    let axes = axes();
    let models = [QModel::Paper, QModel::CostToGo];
    let total: usize = axes.iter().map(|a| a.values.len()).sum::<usize>() * models.len();
    let bar = crate::progress::bar("sweep", total as u64);
    let mut rows = Vec::new();
    for axis in &axes {
        for &model in &models {
            for &v in &axis.values {
                let mut c = base.clone();
                c.q_model = model;
                (axis.set)(&mut c, v);
                bar.set_message(format!("{} = {v} ({model:?})", axis.name));
                let p = filter_predictions(&episodes, &c);
                let s = score(&ms, &p, |_| true, 0, 1);
                rows.push((axis.name, v, model, s));
                bar.inc(1);
            }
        }
    }
    bar.finish_and_clear();

    let mut f = std::fs::File::create(&args.output)
        .with_context(|| format!("cannot create {}", args.output.display()))?;
    writeln!(f, "param,value,q_model,n,hit_rate,likelihood,log_loss")?;
    for (name, v, model, s) in &rows {
        let m = match model {
            QModel::Paper => "paper",
            QModel::CostToGo => "cost_to_go",
        };
        writeln!(
            f,
            "{name},{v},{m},{},{:.6},{:.6},{:.6}",
            s.n, s.hit_rate, s.likelihood, s.log_loss
        )?;
    }

    let panels: Vec<Panel> = axes
        .iter()
        .map(|axis| {
            let mut series = Vec::new();
            for (k, &model) in models.iter().enumerate() {
                let pick = |hit: bool| -> Vec<(f64, f64)> {
                    rows.iter()
                        .filter(|r| r.0 == axis.name && r.2 == model)
                        .map(|r| (r.1, if hit { r.3.hit_rate } else { r.3.likelihood }))
                        .collect()
                };
                let name = match model {
                    QModel::Paper => "paper Q",
                    QModel::CostToGo => "cost-to-go Q",
                };
                series.push(Series::line(
                    format!("{name}: hit rate"),
                    pick(true),
                    PALETTE[k],
                ));
                series.push(
                    Series::line(format!("{name}: likelihood"), pick(false), PALETTE[k])
                        .dashed(true),
                );
            }
            Panel {
                title: axis.what.to_string(),
                x_label: axis.name.to_string(),
                y_label: "hit rate, likelihood".into(),
                y: YAxis::Rate,
                log_x: axis.log,
                series,
            }
        })
        .collect();
    let title = format!(
        "the paper's filter: its hyperparameters varied one at a time, on {} ({} predictions)",
        args.file.display(),
        ms.len()
    );
    let svg = line_panels(&title, &panels, 1400, 420)?;
    write_svg_and_png(&svg, &args.plot)?;

    if args.json {
        let rows: Vec<serde_json::Value> = rows
            .iter()
            .map(|(name, v, model, s)| {
                serde_json::json!({"param": name, "value": v, "q_model": format!("{model:?}"),
                    "hit_rate": s.hit_rate, "likelihood": s.likelihood, "log_loss": s.log_loss})
            })
            .collect();
        println!(
            "{}",
            serde_json::json!({"rows": rows, "csv": args.output, "plot": args.plot})
        );
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{:<6} {:>7} {:>11} {:>9} {:>11}",
        "param", "value", "q_model", "hit rate", "likelihood"
    );
    for (name, v, model, s) in &rows {
        println!(
            "{name:<6} {v:>7} {:>11} {:>8.1}% {:>10.1}%",
            format!("{model:?}"),
            100.0 * s.hit_rate,
            100.0 * s.likelihood
        );
    }
    println!(
        "\nwrote {}, {} and {}",
        args.output.display(),
        args.plot.display(),
        args.plot.with_extension("png").display()
    );
    Ok(ExitCode::SUCCESS)
}
