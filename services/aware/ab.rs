//! `aware ab`: does the SA arbiter help? The experiment of a launch file simulated with the
//! arbiter in the loop (offline, in virtual time, the same code the graph runs), under the same
//! seeds in each condition: the arbiter only watching, the arbiter intervening, the belief-aware
//! robot, and both. Per condition: mistakes, episode time, score, interventions per episode and
//! how long the participant stayed unaware (its true belief, which the simulator knows), with
//! episode-bootstrap 95 % intervals; the arbiter's estimates scored SAGAT-style against the
//! participant's true knowledge; and a sweep of the interruption cost.

use aware_launcher::counted;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use aware_core::rules::Event;
use aware_core::sa::ArbiterConfig;
use aware_core::sim::{LoopConfig, LoopEpisode, simulate_closed_loop};
use aware_core::stats::{binary_scores, mean_ci};
use aware_core::{FilterConfig, RobotPolicy};
use serde_json::json;

use crate::launch::{ExperimentOverrides, Overrides, load_plan};
use aware_figures::{PALETTE, Panel, Series, YAxis, line_panels, write_svg_and_png};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The launch file: its experiment and its arbiter's settings (threshold, interruption_cost,
    /// min_spacing_s, filter)
    #[arg(default_value = "launch/sim.toml")]
    file: PathBuf,
    /// How many seeds (from the launch file's seed on), each a whole session per condition
    #[arg(long, default_value_t = 3)]
    seeds: u64,
    /// Interruption costs of the sweep (mistakes)
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0,0.05,0.1,0.2,0.3,0.5,0.8,1.2"
    )]
    costs: Vec<f64>,
    /// Where to write the sweep chart (SVG, and PNG beside it)
    #[arg(long, value_name = "FILE", default_value = "ab.svg")]
    plot: PathBuf,
    /// Bootstrap resamples for the intervals
    #[arg(long, default_value_t = 1000)]
    bootstrap: usize,
    /// Print JSON instead of tables
    #[arg(long)]
    json: bool,
    /// Write every SAGAT probe of the arbiter-off sessions (the launch file's people, the
    /// habitual and the chunked ones) to this CSV: where it was, what the participant had just
    /// done, what it truly knew and the filter's probabilities
    #[arg(long, value_name = "FILE.csv")]
    probes: Option<PathBuf>,
    #[command(flatten)]
    over: ExperimentOverrides,
}

/// The arbiter's settings in the launch file (its `[process]` table).
#[derive(Debug, Default, serde::Deserialize)]
#[serde(default)]
struct ArbiterSection {
    threshold: Option<f64>,
    interruption_cost: Option<f64>,
    min_spacing_s: Option<f64>,
    filter: Option<FilterConfig>,
}

/// One condition's figures.
#[derive(Debug, Clone, serde::Serialize)]
struct Figures {
    condition: String,
    episodes: usize,
    mistakes: (f64, (f64, f64)),
    episode_s: (f64, (f64, f64)),
    score: (f64, (f64, f64)),
    interventions: (f64, (f64, f64)),
    /// Mean time from becoming truly unaware to aware again (s), over the spans that ended.
    recovery_s: (f64, (f64, f64)),
    unaware_spans_per_episode: f64,
    /// Interventions per episode by what they showed: state, task, robot.
    shown_per_episode: [f64; 3],
    /// Share of probes at which the participant was truly unaware.
    unaware_share: f64,
}

fn figures(name: &str, eps: &[&LoopEpisode], reps: usize) -> Figures {
    let recorded: Vec<&LoopEpisode> = eps
        .iter()
        .copied()
        .filter(|e| !e.record.habituation)
        .collect();
    let per =
        |f: &dyn Fn(&LoopEpisode) -> f64| -> Vec<f64> { recorded.iter().map(|e| f(e)).collect() };
    let end = |e: &LoopEpisode| {
        e.record.events.iter().rev().find_map(|l| match l.event {
            Event::EpisodeEnd {
                mistakes,
                duration_ns,
                score,
            } => Some((f64::from(mistakes), duration_ns as f64 * 1e-9, score)),
            _ => None,
        })
    };
    let (mut spans, mut unaware, mut probes) = (Vec::new(), 0usize, 0usize);
    let mut span_count = 0usize;
    let mut shown = [0usize; 3];
    for e in &recorded {
        for l in &e.record.events {
            if let Event::Shown { kind } = l.event {
                let i = aware_core::sa::PIECES
                    .iter()
                    .position(|&k| k == kind)
                    .unwrap_or(0);
                shown[i] += 1;
            }
        }
        let mut since: Option<u64> = None;
        for p in &e.probes {
            probes += 1;
            match (p.truly_aware(), since) {
                (false, None) => {
                    since = Some(p.t_ns);
                    span_count += 1;
                    unaware += 1;
                }
                (false, Some(_)) => unaware += 1,
                (true, Some(t0)) => {
                    spans.push((p.t_ns - t0) as f64 * 1e-9);
                    since = None;
                }
                (true, None) => {}
            }
        }
    }
    Figures {
        condition: name.to_string(),
        episodes: recorded.len(),
        mistakes: mean_ci(&per(&|e| end(e).map_or(f64::NAN, |x| x.0)), reps, 1),
        episode_s: mean_ci(&per(&|e| end(e).map_or(f64::NAN, |x| x.1)), reps, 2),
        score: mean_ci(&per(&|e| end(e).map_or(f64::NAN, |x| x.2)), reps, 3),
        interventions: mean_ci(&per(&|e| f64::from(e.interventions)), reps, 4),
        recovery_s: mean_ci(&spans, reps, 5),
        unaware_spans_per_episode: span_count as f64 / recorded.len().max(1) as f64,
        shown_per_episode: shown.map(|n| n as f64 / recorded.len().max(1) as f64),
        unaware_share: unaware as f64 / probes.max(1) as f64,
    }
}

/// Reliability of probabilistic predictions: in ten bins of the predicted probability, the
/// mean prediction, how often it was true, and how many fell in the bin.
fn calibration(pairs: &[(f64, bool)]) -> Vec<serde_json::Value> {
    (0..10)
        .filter_map(|b| {
            let (lo, hi) = (b as f64 / 10.0, (b + 1) as f64 / 10.0);
            let inside: Vec<&(f64, bool)> = pairs
                .iter()
                .filter(|(p, _)| *p >= lo && (*p < hi || (b == 9 && *p <= 1.0)))
                .collect();
            if inside.is_empty() {
                return None;
            }
            let n = inside.len() as f64;
            let mean = inside.iter().map(|(p, _)| p).sum::<f64>() / n;
            let rate = inside.iter().filter(|(_, t)| *t).count() as f64 / n;
            Some(json!({"bin": [lo, hi], "n": inside.len(), "predicted": mean, "observed": rate}))
        })
        .collect()
}

/// The episodes of seeded sessions without their seeds (what the tables read).
fn plain(eps: &[(u64, LoopEpisode)]) -> Vec<&LoopEpisode> {
    eps.iter().map(|(_, e)| e).collect()
}

/// The sessions of one population, each episode with the seed it was simulated under.
struct Seeded {
    name: &'static str,
    episodes: Vec<(u64, LoopEpisode)>,
}

/// Where a probe fell in its episode.
struct ProbeContext {
    /// The last event before it (a gathering's with its kind).
    last: String,
    /// How many of the human's actions came since the robot's last press.
    since: usize,
    /// Whether that press left a branch of the robot's.
    branch: bool,
    /// Whether the human saw the robot's choice (a robot display while it moved).
    seen: bool,
    /// Whether the last button pressed is, for its presser, a button into more than one state.
    ambiguous: bool,
}

fn probe_context(e: &LoopEpisode, t_ns: u64) -> ProbeContext {
    let events: Vec<&Event> = e
        .record
        .events
        .iter()
        .take_while(|l| l.t_ns <= t_ns)
        .map(|l| &l.event)
        .collect();
    let last = events.last().map_or("none".to_string(), |ev| match ev {
        Event::GatherStart { kind } | Event::GatherDisplay { kind } | Event::GatherEnd { kind } => {
            format!("{}_{}", ev.kind_name(), kind.name())
        }
        Event::Shown { kind } => format!("shown_{}", kind.name()),
        other => other.kind_name().to_string(),
    });
    // Whether the last button pressed (by either) leads into more than one state of the task:
    // then that button alone does not say where the task is.
    let task = &e.record.task;
    let ambiguous = events.iter().rev().find_map(|ev| match ev {
        Event::Transition { edge, .. } => {
            let last = task.edge(*edge);
            let mut into: Vec<_> = task
                .edges()
                .iter()
                .filter(|x| x.colour == last.colour && x.actor == last.actor)
                .map(|x| x.to)
                .collect();
            into.sort_unstable();
            into.dedup();
            Some(into.len() > 1)
        }
        _ => None,
    });
    let context = |since, branch, seen| ProbeContext {
        last: last.clone(),
        since,
        branch,
        seen,
        ambiguous: ambiguous.unwrap_or(false),
    };
    let robot_at = events
        .iter()
        .rposition(|ev| matches!(ev, Event::RobotPress { .. }));
    let Some(r) = robot_at else {
        return context(0, false, false);
    };
    let since = events[r..]
        .iter()
        .filter(|ev| matches!(ev, Event::HumanPress { .. } | Event::GatherStart { .. }))
        .count();
    let branch = events[r..].iter().find_map(|ev| match ev {
        Event::Transition { from, actor, .. } if *actor == aware_core::task::Actor::Robot => {
            Some(e.record.task.outgoing(*from).len() > 1)
        }
        _ => None,
    });
    let moved = events[..r]
        .iter()
        .rposition(|ev| matches!(ev, Event::RobotMotionStart { .. }))
        .unwrap_or(0);
    let seen = events[moved..r].iter().any(|ev| {
        matches!(
            ev,
            Event::GatherDisplay {
                kind: aware_core::rules::GatherKind::Robot
            } | Event::Shown {
                kind: aware_core::rules::GatherKind::Robot
            }
        )
    });
    context(since, branch.unwrap_or(false), seen)
}

/// Every probe of `populations`, one CSV row each.
fn write_probes(populations: &[Seeded], path: &std::path::Path) -> Result<usize> {
    use std::fmt::Write as _;
    let mut out = String::from(
        "population,seed,participant,episode,t_s,last_event,actions_since_robot_press,robot_branch,robot_seen,last_button_ambiguous,knew_state,knew_next,knew_robot,p_state,p_next,p_robot,p_all,p_no_regret\n",
    );
    let mut rows = 0;
    for pop in populations {
        for (seed, e) in pop.episodes.iter().filter(|(_, e)| !e.record.habituation) {
            for p in &e.probes {
                let c = probe_context(e, p.t_ns);
                let t_s = p.t_ns.saturating_sub(e.record.start_ns) as f64 * 1e-9;
                let b = |x: bool| u8::from(x);
                let _ = writeln!(
                    out,
                    "{},{seed},{},{},{t_s:.4},{},{},{},{},{},{},{},{},{:.6},{:.6},{:.6},{:.6},{:.6}",
                    pop.name,
                    e.record.participant,
                    e.record.index,
                    c.last,
                    c.since,
                    b(c.branch),
                    b(c.seen),
                    b(c.ambiguous),
                    b(p.truth[0]),
                    b(p.truth[1]),
                    b(p.truth[2]),
                    p.p_knows[0],
                    p.p_knows[1],
                    p.p_knows[2],
                    p.p_all,
                    p.p_aware
                );
                rows += 1;
            }
        }
    }
    std::fs::write(path, out).with_context(|| format!("writing {}", path.display()))?;
    Ok(rows)
}

/// SAGAT-style: the arbiter's probabilities against the participant's true knowledge.
fn sagat(eps: &[&LoopEpisode]) -> serde_json::Value {
    let probes: Vec<_> = eps
        .iter()
        .filter(|e| !e.record.habituation)
        .flat_map(|e| e.probes.iter())
        .collect();
    let score = |pairs: Vec<(f64, bool)>| {
        let truth_rate = pairs.iter().filter(|p| p.1).count() as f64 / pairs.len().max(1) as f64;
        let (accuracy, brier, auroc) = binary_scores(&pairs);
        json!({"n": pairs.len(), "truly_known": truth_rate, "accuracy": accuracy, "brier": brier, "auroc": auroc, "calibration": calibration(&pairs)})
    };
    let mut out = serde_json::Map::new();
    for (i, piece) in ["state", "task", "robot"].iter().enumerate() {
        out.insert(
            piece.to_string(),
            score(probes.iter().map(|p| (p.p_knows[i], p.truth[i])).collect()),
        );
    }
    // SAGAT's "aware": knows all three; the filter's probability of exactly that, and
    // beside it the arbiter's own notion (no regret), which is a different construct.
    out.insert(
        "aware".into(),
        score(probes.iter().map(|p| (p.p_all, p.truly_aware())).collect()),
    );
    out.insert(
        "no_regret".into(),
        score(
            probes
                .iter()
                .map(|p| (p.p_aware, p.truly_aware()))
                .collect(),
        ),
    );
    serde_json::Value::Object(out)
}

fn ci(x: &(f64, (f64, f64)), digits: usize) -> String {
    format!("{:.d$} [{:.d$}, {:.d$}]", x.0, x.1.0, x.1.1, d = digits)
}

pub fn run(args: Args) -> Result<ExitCode> {
    let over = Overrides {
        experiment: args.over.clone(),
        ..Default::default()
    };
    let plan = load_plan(&args.file, &over)?;
    let experiment = plan.experiment().clone();
    let section: ArbiterSection = match plan.builtin_config("arbiter") {
        Some(table) => toml::Value::Table(table)
            .try_into()
            .with_context(|| format!("{}: the arbiter's config", args.file.display()))?,
        None => ArbiterSection::default(),
    };
    let defaults = ArbiterConfig::default();
    let arbiter = ArbiterConfig {
        threshold: section.threshold.unwrap_or(defaults.threshold),
        interventions: false,
        interruption_cost: section
            .interruption_cost
            .unwrap_or(defaults.interruption_cost),
        min_spacing_s: section.min_spacing_s.unwrap_or(defaults.min_spacing_s),
    };
    arbiter.validate().map_err(anyhow::Error::msg)?;
    let mut filter = section.filter.unwrap_or_default();
    filter.validate().map_err(anyhow::Error::msg)?;
    aware_interfaces::prior::resolve(&mut filter)?;
    if args.seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    let population = experiment.population();
    let conditions: Vec<(&str, bool, RobotPolicy)> = vec![
        ("arbiter off", false, RobotPolicy::UniformRandom),
        ("interventions", true, RobotPolicy::UniformRandom),
        ("belief-aware robot", false, RobotPolicy::BeliefAware),
        ("both", true, RobotPolicy::BeliefAware),
    ];
    let total = (conditions.len() + args.costs.len()) as u64 * args.seeds;
    let bar = crate::progress::bar("ab", total);
    let started = std::time::Instant::now();
    let run_condition = |name: &str, lc: &LoopConfig| -> Result<Vec<(u64, LoopEpisode)>> {
        let mut all = Vec::new();
        for k in 0..args.seeds {
            let seed = experiment.seed + k;
            bar.set_message(format!("{name}, seed {seed}"));
            let eps = simulate_closed_loop(&population, &experiment.session, seed, lc)?;
            all.extend(eps.into_iter().map(|e| (seed, e)));
            bar.inc(1);
        }
        Ok(all)
    };
    let mut results = Vec::new();
    let mut sagat_off = serde_json::Value::Null;
    // SAGAT on the held-out populations as well: the arbiter watching habitual people, and
    // chunked ones (the model kept out of tuning).
    let held_out = |model| -> Result<Vec<(u64, LoopEpisode)>> {
        let people =
            aware_core::experiment::population(model, experiment.participants, experiment.seed);
        let mut eps = Vec::new();
        for k in 0..args.seeds {
            let seed = experiment.seed + k;
            let lc = LoopConfig {
                filter: filter.clone(),
                arbiter: arbiter.clone(),
                robot: RobotPolicy::UniformRandom,
            };
            let these = simulate_closed_loop(&people, &experiment.session, seed, &lc)?;
            eps.extend(these.into_iter().map(|e| (seed, e)));
        }
        Ok(eps)
    };
    let habitual = held_out(aware_core::experiment::PopulationModel::Habitual)?;
    let chunked = held_out(aware_core::experiment::PopulationModel::Chunked)?;
    let sagat_habitual = sagat(&plain(&habitual));
    let sagat_chunked = sagat(&plain(&chunked));
    let mut probed = vec![
        Seeded {
            name: "habitual",
            episodes: habitual,
        },
        Seeded {
            name: "chunked",
            episodes: chunked,
        },
    ];
    for (name, interventions, robot) in &conditions {
        let lc = LoopConfig {
            filter: filter.clone(),
            arbiter: ArbiterConfig {
                interventions: *interventions,
                ..arbiter.clone()
            },
            robot: *robot,
        };
        let seeded = run_condition(name, &lc)?;
        let eps = plain(&seeded);
        results.push(figures(name, &eps, args.bootstrap));
        if sagat_off.is_null() {
            sagat_off = sagat(&eps);
            probed.insert(
                0,
                Seeded {
                    name: "launch_file",
                    episodes: seeded,
                },
            );
        }
    }
    let mut sweep = Vec::new();
    for &cost in &args.costs {
        let lc = LoopConfig {
            filter: filter.clone(),
            arbiter: ArbiterConfig {
                interventions: true,
                interruption_cost: cost,
                ..arbiter.clone()
            },
            robot: RobotPolicy::UniformRandom,
        };
        let seeded = run_condition(&format!("cost {cost}"), &lc)?;
        let eps = plain(&seeded);
        // Intervals for the chart's error bars (fewer resamples than the table's: a point each).
        sweep.push((
            cost,
            figures(&format!("cost {cost}"), &eps, args.bootstrap.min(200)),
        ));
    }
    bar.finish_and_clear();
    let elapsed = started.elapsed().as_secs_f64();
    if let Some(path) = &args.probes {
        let rows = write_probes(&probed, path)?;
        eprintln!("wrote {}: {rows} probes", path.display());
    }

    // The chart: mistakes and unaware share against interventions, one point per cost.
    let off = &results[0];
    let points = |f: &dyn Fn(&Figures) -> f64| -> Vec<(f64, f64)> {
        std::iter::once((0.0, f(off)))
            .chain(sweep.iter().rev().map(|(_, s)| (s.interventions.0, f(s))))
            .collect()
    };
    let mistake_bands: Vec<(f64, f64)> = std::iter::once(off.mistakes.1)
        .chain(sweep.iter().rev().map(|(_, s)| s.mistakes.1))
        .collect();
    let panels = [
        Panel {
            title: "mistakes per episode".into(),
            x_label: "interventions per episode (0 = off; cost falling →)".into(),
            y_label: "mistakes per episode".into(),
            y: YAxis::Fit,
            log_x: false,
            series: vec![
                Series::line(
                    "with the arbiter's interventions (95% interval)",
                    points(&|f| f.mistakes.0),
                    PALETTE[0],
                )
                .with_bands(mistake_bands),
            ],
        },
        Panel {
            title: "share of probes truly unaware".into(),
            x_label: "interventions per episode (0 = off; cost falling →)".into(),
            y_label: "share of probes".into(),
            y: YAxis::Rate,
            log_x: false,
            series: vec![Series::line(
                "share of SAGAT probes at which the participant was unaware",
                points(&|f| f.unaware_share),
                PALETTE[1],
            )],
        },
    ];
    let svg = line_panels(
        "SA arbiter: interruption cost sweep (simulated participants)",
        &panels,
        1000,
        420,
    )?;
    write_svg_and_png(&svg, &args.plot)?;

    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({
                "experiment": {"seed": experiment.seed, "seeds": args.seeds, "participants": experiment.participants, "episodes": experiment.session.episodes, "habituation": experiment.session.habituation_episodes},
                "arbiter": arbiter,
                "conditions": results,
                "sagat_arbiter_off": sagat_off,
                "sagat_habitual_population": sagat_habitual,
                "sagat_chunked_population": sagat_chunked,
                "sweep": sweep.iter().map(|(c, f)| json!({"interruption_cost": c, "figures": f})).collect::<Vec<_>>(),
                "elapsed_s": elapsed,
            }))?
        );
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{} x {} x {} per condition (threshold {}, interruption cost {}, spacing {} s); 95 % episode-bootstrap intervals\n",
        counted(experiment.participants, "participant"),
        counted(experiment.session.episodes as u64, "recorded episode"),
        counted(args.seeds, "seed"),
        arbiter.threshold,
        arbiter.interruption_cost,
        arbiter.min_spacing_s
    );
    println!(
        "{:<20} {:>22} {:>22} {:>24} {:>20} {:>22} {:>9}",
        "condition",
        "mistakes/episode",
        "episode time (s)",
        "score",
        "interventions/ep.",
        "unaware -> aware (s)",
        "unaware"
    );
    for f in &results {
        println!(
            "{:<20} {:>22} {:>22} {:>24} {:>20} {:>22} {:>8.1}%",
            f.condition,
            ci(&f.mistakes, 3),
            ci(&f.episode_s, 2),
            ci(&f.score, 2),
            ci(&f.interventions, 2),
            ci(&f.recovery_s, 2),
            f.unaware_share * 100.0
        );
    }
    for f in results.iter().filter(|f| f.interventions.0 > 0.0) {
        println!(
            "  {}: per episode {:.2} shown the state, {:.2} the task, {:.2} the robot's choice",
            f.condition, f.shown_per_episode[0], f.shown_per_episode[1], f.shown_per_episode[2]
        );
    }
    for (who, table) in [
        ("the launch file's population", &sagat_off),
        ("the habitual population (held out)", &sagat_habitual),
        (
            "the chunked population (kept out of tuning)",
            &sagat_chunked,
        ),
    ] {
        println!(
            "\nSAGAT-style, arbiter off, {who}: the filter's probabilities against what the participant truly knew"
        );
        println!(
            "{:<10} {:>8} {:>12} {:>9} {:>7} {:>7}  calibration (predicted -> observed, per decile)",
            "piece", "probes", "truly known", "accuracy", "Brier", "AUROC"
        );
        for piece in ["state", "task", "robot", "aware", "no_regret"] {
            let s = &table[piece];
            let bins: Vec<String> = s["calibration"]
                .as_array()
                .map(|b| {
                    b.iter()
                        .map(|x| {
                            format!(
                                "{:.2}->{:.2}",
                                x["predicted"].as_f64().unwrap_or(f64::NAN),
                                x["observed"].as_f64().unwrap_or(f64::NAN)
                            )
                        })
                        .collect()
                })
                .unwrap_or_default();
            println!(
                "{piece:<10} {:>8} {:>11.1}% {:>8.1}% {:>7.3} {:>7.3}  {}",
                s["n"],
                s["truly_known"].as_f64().unwrap_or(f64::NAN) * 100.0,
                s["accuracy"].as_f64().unwrap_or(f64::NAN) * 100.0,
                s["brier"].as_f64().unwrap_or(f64::NAN),
                s["auroc"].as_f64().unwrap_or(f64::NAN),
                bins.join(" ")
            );
        }
    }
    println!(
        "  (aware: knows all three, the filter's probability of that; no_regret: the arbiter's own p_aware, a different construct)"
    );
    println!("\ninterruption cost sweep (interventions on):");
    println!(
        "{:>6} {:>18} {:>18} {:>10}",
        "cost", "interventions/ep.", "mistakes/episode", "unaware"
    );
    for (c, f) in &sweep {
        println!(
            "{c:>6} {:>18.2} {:>18.3} {:>9.1}%",
            f.interventions.0,
            f.mistakes.0,
            f.unaware_share * 100.0
        );
    }
    eprintln!("wrote {} (and .png); {:.1} s", args.plot.display(), elapsed);
    Ok(ExitCode::SUCCESS)
}
