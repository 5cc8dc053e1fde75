//! `aware eval`: predict every human action of a session log from the events before it, and
//! score the belief filter against baselines, lesions and the participant's own policy.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use aware_core::EpisodeRecord;
use aware_core::QModel;
use aware_core::belief::FilterConfig;
use aware_core::eval::{
    ActionKind, Moment, Score, confusion, filter_predictions, frequency_predictions, moments, score,
};
use aware_core::rules::HumanAction;
use aware_interfaces::log::read_log;
use serde_json::json;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The session: a JSON Lines log, or an MCAP recording (`aware launch --record`)
    file: PathBuf,
    /// Filter hyperparameters (TOML; see launch/filter.toml); defaults are the paper's
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Print one JSON object instead of tables
    #[arg(long)]
    json: bool,
    /// Include the habituation episodes (by default only recorded episodes are evaluated)
    #[arg(long)]
    with_habituation: bool,
    /// Bootstrap resamples for the 95% intervals (0 to skip)
    #[arg(long, default_value_t = 1000)]
    bootstrap: usize,
}

/// Reads a filter config file (TOML, unknown keys refused) and validates it.
pub fn load_filter_config(path: Option<&Path>) -> Result<FilterConfig> {
    let config: FilterConfig = match path {
        None => FilterConfig::default(),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read {}", p.display()))?;
            toml::from_str(&text).with_context(|| format!("in {}", p.display()))?
        }
    };
    if let Err(e) = config.validate() {
        bail!(
            "{}: {e}",
            path.map_or("the filter config".into(), |p| p.display().to_string())
        );
    }
    Ok(config)
}

/// Loads the episodes of a log, reporting problems on stderr (the bad episodes are skipped).
pub fn load_episodes(file: &Path, with_habituation: bool) -> Result<(Vec<EpisodeRecord>, usize)> {
    let (all, skipped) = if crate::recording::is_mcap(file) {
        let recording = crate::recording::open(file)?;
        let session = aware_recorder::episodes::session(&recording);
        for p in &session.problems {
            eprintln!("{}: {p}", file.display());
        }
        (session.episodes, 0)
    } else {
        let f = File::open(file).with_context(|| format!("cannot open {}", file.display()))?;
        let log = read_log(BufReader::new(f))
            .with_context(|| format!("cannot read {}", file.display()))?;
        for p in &log.problems {
            eprintln!("{}:{p}", file.display());
        }
        if !log.skipped.is_empty() {
            eprintln!(
                "{}: {} episodes skipped because of the problems above; evaluating the other {}",
                file.display(),
                log.skipped.len(),
                log.episodes.len()
            );
        }
        (log.episodes, log.skipped.len())
    };
    let episodes: Vec<EpisodeRecord> = all
        .into_iter()
        .filter(|e| with_habituation || !e.habituation)
        .collect();
    if episodes.is_empty() {
        bail!("{}: no episode to evaluate", file.display());
    }
    Ok((episodes, skipped))
}

/// One predictor's predictions, with its name and what it is.
pub struct Predictor {
    pub name: &'static str,
    pub what: &'static str,
    pub predictions: Vec<[f64; HumanAction::COUNT]>,
}

pub fn run(args: Args) -> Result<ExitCode> {
    let config = load_filter_config(args.config.as_deref())?;
    let started = Instant::now();
    let (episodes, skipped) = load_episodes(&args.file, args.with_habituation)?;
    let ms = moments(&episodes);
    let predictors = all_predictors(&episodes, &ms, &config);
    let elapsed = started.elapsed();
    let seed = 1;
    let report = Report::new(&ms, &predictors, args.bootstrap, seed);
    if args.json {
        println!(
            "{:#}",
            report.json(&episodes, skipped, &config, elapsed.as_secs_f64())
        );
    } else {
        report.print(&episodes, skipped, elapsed.as_secs_f64());
    }
    Ok(ExitCode::SUCCESS)
}

pub fn all_predictors(
    episodes: &[EpisodeRecord],
    ms: &[Moment],
    config: &FilterConfig,
) -> Vec<Predictor> {
    let with = |f: &dyn Fn(&mut FilterConfig)| {
        let mut c = config.clone();
        f(&mut c);
        filter_predictions(episodes, &c)
    };
    let other_q = match config.q_model {
        QModel::Paper => QModel::CostToGo,
        QModel::CostToGo => QModel::Paper,
    };
    let mut list = vec![
        Predictor {
            name: "filter",
            what: "the belief filter with the given config",
            predictions: filter_predictions(episodes, config),
        },
        Predictor {
            name: match other_q {
                QModel::Paper => "filter_q_paper",
                QModel::CostToGo => "filter_q_cost_to_go",
            },
            what: "the same filter with the other Q model",
            predictions: with(&|c| c.q_model = other_q),
        },
        Predictor {
            name: "lesion_no_gathering",
            what: "filter that ignores gathering",
            predictions: with(&|c| c.ignore_gathering = true),
        },
        Predictor {
            name: "lesion_knows_state",
            what: "filter that assumes the human always knows the true state",
            predictions: with(&|c| c.knows_true_state = true),
        },
        Predictor {
            name: "frequency",
            what: "most frequent action / relative frequencies",
            predictions: frequency_predictions(ms, false),
        },
        Predictor {
            name: "frequency_by_turn",
            what: "most frequent action per state kind (human's or robot's turn)",
            predictions: frequency_predictions(ms, true),
        },
    ];
    if ms.iter().all(|m| m.oracle.is_some()) {
        list.push(Predictor {
            name: "oracle",
            what: "the participant's own policy (upper bound)",
            predictions: ms.iter().map(|m| m.oracle.unwrap_or([0.0; 12])).collect(),
        });
    }
    list
}

struct Report<'a> {
    ms: &'a [Moment],
    predictors: &'a [Predictor],
    overall: Vec<Score>,
    bootstrap: usize,
    seed: u64,
}

/// The paper's figures (III.D, Fig. 5), measured on 9 real people x 20 episodes.
const PAPER: [(&str, f64); 7] = [
    ("hit rate", 0.56),
    ("mean likelihood", 0.51),
    ("hit rate on task actions", 0.82),
    ("most-frequent baseline (task gathering)", 0.26),
    ("human expert's hit rate", 0.59),
    ("hit rate at w = 0.1 (sweep)", 0.52),
    ("hit rate at w = 100 (sweep)", 0.59),
];

impl<'a> Report<'a> {
    fn new(ms: &'a [Moment], predictors: &'a [Predictor], bootstrap: usize, seed: u64) -> Self {
        let overall = predictors
            .iter()
            .map(|p| score(ms, &p.predictions, |_| true, bootstrap, seed))
            .collect();
        Report {
            ms,
            predictors,
            overall,
            bootstrap,
            seed,
        }
    }

    fn participants(&self) -> Vec<u32> {
        let mut ids: Vec<u32> = self.ms.iter().map(|m| m.participant).collect();
        ids.sort_unstable();
        ids.dedup();
        ids
    }

    fn by(&self, predictor: usize, include: impl Fn(&Moment) -> bool) -> Score {
        score(
            self.ms,
            &self.predictors[predictor].predictions,
            include,
            self.bootstrap,
            self.seed,
        )
    }

    fn print(&self, episodes: &[EpisodeRecord], skipped: usize, elapsed_s: f64) {
        println!(
            "{} predictions over {} episodes of {} participants{}",
            self.ms.len(),
            episodes.len(),
            self.participants().len(),
            if skipped > 0 {
                format!(" ({skipped} episodes skipped)")
            } else {
                String::new()
            }
        );
        println!(
            "\n{:<22} {:>20} {:>20} {:>9}  what",
            "predictor", "hit rate [95% CI]", "likelihood [95% CI]", "log-loss"
        );
        for (p, s) in self.predictors.iter().zip(&self.overall) {
            let ci = |(lo, hi): (f64, f64)| {
                if lo.is_nan() {
                    "            ".to_string()
                } else {
                    format!("[{:>4.1}, {:>4.1}]", 100.0 * lo, 100.0 * hi)
                }
            };
            println!(
                "{:<22} {:>6.1}% {} {:>6.1}% {} {:>9.3}  {}",
                p.name,
                100.0 * s.hit_rate,
                ci(s.hit_rate_ci),
                100.0 * s.likelihood,
                ci(s.likelihood_ci),
                s.log_loss,
                p.what
            );
        }
        if self
            .ms
            .iter()
            .any(|m| m.own_alpha_s.is_some_and(|a| a < 0.99))
        {
            let unsure = |m: &Moment| m.own_alpha_s.is_some_and(|a| a < 0.99);
            println!(
                "\nwhere the participant itself was unsure of the state (its own alpha_s < 1, from the log):"
            );
            for (i, p) in self.predictors.iter().enumerate() {
                let s = self.by(i, unsure);
                println!(
                    "  {:<22} n = {:>4}  hit rate {:>5.1}%  likelihood {:>5.1}%",
                    p.name,
                    s.n,
                    100.0 * s.hit_rate,
                    100.0 * s.likelihood
                );
            }
        }
        println!("\nfilter by action kind:");
        for kind in ActionKind::ALL {
            let s = self.by(0, |m| ActionKind::of(m.actual) == kind);
            println!(
                "  {:<16} n = {:>5}  hit rate {:>5.1}%  likelihood {:>5.1}%",
                kind.name(),
                s.n,
                100.0 * s.hit_rate,
                100.0 * s.likelihood
            );
        }
        println!("\nper participant (hit rate / likelihood):");
        print!("  {:<6}", "id");
        for p in self.predictors {
            print!(" {:>20}", p.name);
        }
        println!();
        for id in self.participants() {
            print!("  {id:<6}");
            for i in 0..self.predictors.len() {
                let s = self.by(i, |m| m.participant == id);
                print!(
                    " {:>9.1}% /{:>6.1}%",
                    100.0 * s.hit_rate,
                    100.0 * s.likelihood
                );
            }
            println!();
        }
        let c = confusion(self.ms, &self.predictors[0].predictions);
        println!("\nfilter confusion (rows: actual, columns: predicted):");
        print!("  {:<16}", "");
        for k in ActionKind::ALL {
            print!(" {:>15}", k.name());
        }
        println!();
        for k in ActionKind::ALL {
            print!("  {:<16}", k.name());
            for count in c[k.index()] {
                print!(" {count:>15}");
            }
            println!();
        }
        println!(
            "\nthe paper's figures, measured on 9 real people x 20 episodes (not on this data):"
        );
        for (what, v) in PAPER {
            println!("  {what:<42} {:>5.0}%", 100.0 * v);
        }
        println!("\nevaluated in {elapsed_s:.3} s");
    }

    fn json(
        &self,
        episodes: &[EpisodeRecord],
        skipped: usize,
        config: &FilterConfig,
        elapsed_s: f64,
    ) -> serde_json::Value {
        let score_json = |s: &Score| {
            json!({
                "n": s.n, "hit_rate": s.hit_rate, "likelihood": s.likelihood, "log_loss": s.log_loss,
                "hit_rate_ci95": [s.hit_rate_ci.0, s.hit_rate_ci.1],
                "likelihood_ci95": [s.likelihood_ci.0, s.likelihood_ci.1],
            })
        };
        let predictors: serde_json::Map<String, serde_json::Value> = self
            .predictors
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let per_participant: serde_json::Map<String, serde_json::Value> = self
                    .participants()
                    .into_iter()
                    .map(|id| {
                        (
                            id.to_string(),
                            score_json(&self.by(i, |m| m.participant == id)),
                        )
                    })
                    .collect();
                let per_kind: serde_json::Map<String, serde_json::Value> = ActionKind::ALL
                    .iter()
                    .map(|&k| {
                        (
                            k.name().replace(' ', "_"),
                            score_json(&self.by(i, |m| ActionKind::of(m.actual) == k)),
                        )
                    })
                    .collect();
                let unsure = self.by(i, |m| m.own_alpha_s.is_some_and(|a| a < 0.99));
                (
                    p.name.to_string(),
                    json!({
                        "what": p.what,
                        "overall": score_json(&self.overall[i]),
                        "participant_unsure_of_state": score_json(&unsure),
                        "per_participant": per_participant,
                        "per_kind": per_kind,
                    }),
                )
            })
            .collect();
        let kinds: Vec<&str> = ActionKind::ALL.iter().map(|k| k.name()).collect();
        json!({
            "predictions": self.ms.len(),
            "episodes": episodes.len(),
            "skipped_episodes": skipped,
            "participants": self.participants(),
            "filter_config": config,
            "predictors": predictors,
            "confusion": { "kinds": kinds, "rows_actual_columns_predicted": confusion(self.ms, &self.predictors[0].predictions) },
            "paper_real_people": PAPER.iter().map(|(k, v)| json!({"figure": k, "value": v})).collect::<Vec<_>>(),
            "bootstrap": { "resamples": self.bootstrap, "unit": "episode", "seed": self.seed },
            "elapsed_s": elapsed_s,
        })
    }
}
