//! `aware bench filter`: what the belief filter's own work costs on simulated sessions — the
//! CPU's counters of the instructions and cycles of its updates and predictions (where the
//! kernel lets a process count its own), its time, and a digest of what it predicted.
//!
//! On a shared machine the time of one build swings by a third from one hour to the next;
//! the instructions it retires on the same stream do not (a fraction of a percent), so two
//! builds are compared by them, and the digest says whether the two predict the same, bit
//! for bit.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use aware_core::belief::FilterConfig;
use aware_core::eval::filter_predictions;
use aware_core::experiment::{PopulationModel, SessionConfig, population};
use aware_core::record::EpisodeRecord;
use aware_core::stats::{quantile, sorted};
use perf_event::events::Hardware;
use perf_event::{Builder, Counter, Group};

#[derive(Debug, clap::Args)]
pub struct FilterBenchArgs {
    /// The simulated populations whose sessions the filter follows, comma-separated (nine
    /// people each, the default session)
    #[arg(
        long = "model",
        value_name = "MODELS",
        value_delimiter = ',',
        value_parser = crate::simulate::parse_model,
        default_value = "memory_limited,habitual"
    )]
    models: Vec<PopulationModel>,
    /// The seed of the simulated sessions
    #[arg(long, default_value_t = 3)]
    seed: u64,
    /// Runs of the filter over every session (each counted and timed; the median is reported)
    #[arg(long, default_value_t = 5)]
    rounds: u32,
    /// Filter settings (TOML; see launch/filter.toml); default: the adaptive filter
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Print one JSON object instead of text
    #[arg(long)]
    json: bool,
}

/// One run of the filter over every session.
#[derive(Debug, Clone, Copy, serde::Serialize)]
struct Round {
    ns: u64,
    instructions: Option<u64>,
    cycles: Option<u64>,
}

/// The CPU's instruction and cycle counters of this thread, user space only.
struct Counters {
    group: Group,
    instructions: Counter,
    cycles: Counter,
}

impl Counters {
    fn open() -> std::io::Result<Counters> {
        let mut group = Group::new()?;
        let instructions = group.add(&Builder::new(Hardware::INSTRUCTIONS))?;
        let cycles = group.add(&Builder::new(Hardware::CPU_CYCLES))?;
        Ok(Counters {
            group,
            instructions,
            cycles,
        })
    }

    /// Counts `work`; `None` where the counters were not on the CPU the whole time (the
    /// kernel shared them with another user: a count scaled up would be a guess).
    fn count<T>(&mut self, work: impl FnOnce() -> T) -> std::io::Result<(T, Option<(u64, u64)>)> {
        self.group.reset()?;
        self.group.enable()?;
        let out = work();
        self.group.disable()?;
        let data = self.group.read()?;
        let whole = data.time_enabled() == data.time_running();
        let counts = whole.then(|| (data[&self.instructions], data[&self.cycles]));
        Ok((out, counts))
    }
}

/// Why the counters cannot be read here, for the report.
fn unavailable(e: &std::io::Error) -> String {
    let paranoid = std::fs::read_to_string("/proc/sys/kernel/perf_event_paranoid")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unreadable".into());
    format!(
        "perf_event_open: {e}; /proc/sys/kernel/perf_event_paranoid is {paranoid} (2 or less lets a process count its own user-space work; a virtual machine may have no counters)"
    )
}

/// The crc32 of every prediction's bits, in order.
fn digest(predictions: &[Vec<[f64; aware_core::rules::HumanAction::COUNT]>]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    for p in predictions.iter().flatten().flatten() {
        h.update(&p.to_bits().to_le_bytes());
    }
    h.finalize()
}

pub fn run(args: &FilterBenchArgs) -> Result<()> {
    if args.rounds == 0 {
        bail!("--rounds must be at least 1");
    }
    let config: FilterConfig = crate::eval::load_filter_config(args.config.as_deref())?;
    let mut sessions: Vec<(PopulationModel, Vec<EpisodeRecord>)> = Vec::new();
    for &model in &args.models {
        if sessions.iter().any(|(m, _)| *m == model) {
            continue;
        }
        let people = population(model, 9, args.seed);
        let episodes = aware_core::sim::simulate(&people, &SessionConfig::default(), args.seed)
            .with_context(|| format!("the simulation of the {} people failed", model.name()))?;
        sessions.push((model, episodes));
    }
    let events: usize = sessions
        .iter()
        .flat_map(|(_, eps)| eps)
        .map(|e| e.events.len())
        .sum();
    let mut counters = Counters::open().map_err(|e| unavailable(&e));
    let console = crate::progress::Live::new("bench filter", args.json);
    let mut rounds = Vec::new();
    let mut digests = Vec::new();
    let mut predictions = 0;
    for r in 0..args.rounds {
        aware_launcher::Console::progress(
            &console,
            &format!("round {}/{}: {events} events", r + 1, args.rounds),
        );
        let started = Instant::now();
        let work = || -> Vec<_> {
            sessions
                .iter()
                .map(|(_, eps)| filter_predictions(eps, &config))
                .collect()
        };
        let (out, counts) = match counters.as_mut() {
            Ok(c) => c.count(work).context("reading the CPU's counters")?,
            Err(_) => (work(), None),
        };
        let ns = started.elapsed().as_nanos() as u64;
        predictions = out.iter().map(Vec::len).sum();
        digests.push(digest(&out));
        rounds.push(Round {
            ns,
            instructions: counts.map(|c| c.0),
            cycles: counts.map(|c| c.1),
        });
    }
    console.finish();
    if digests.iter().any(|&d| d != digests[0]) {
        bail!(
            "the filter predicted differently from one round to the next (crc32 {digests:08x?}): it must be a pure function of the stream"
        );
    }
    let report = Report {
        models: sessions.iter().map(|(m, _)| m.name()).collect(),
        seed: args.seed,
        model: config.model.name(),
        events,
        predictions,
        rounds,
        digest: format!("{:08x}", digests[0]),
        counters: counters.err(),
    };
    if args.json {
        println!("{:#}", report.json());
    } else {
        print!("{}", report.text());
    }
    Ok(())
}

struct Report {
    models: Vec<&'static str>,
    seed: u64,
    model: &'static str,
    events: usize,
    predictions: usize,
    rounds: Vec<Round>,
    digest: String,
    /// Why the counters were not read, if they were not.
    counters: Option<String>,
}

impl Report {
    /// Median, least and greatest of one figure per event over the rounds that have it.
    fn per_event(&self, of: impl Fn(&Round) -> Option<u64>) -> Option<[f64; 3]> {
        let v: Vec<f64> = self
            .rounds
            .iter()
            .filter_map(&of)
            .map(|x| x as f64 / self.events.max(1) as f64)
            .collect();
        if v.is_empty() {
            return None;
        }
        let v = sorted(&v);
        Some([quantile(&v, 0.5), v[0], v[v.len() - 1]])
    }

    fn json(&self) -> serde_json::Value {
        let per = |f: Option<[f64; 3]>| {
            f.map(|[m, lo, hi]| serde_json::json!({"median": m, "least": lo, "greatest": hi}))
        };
        serde_json::json!({
            "filter": self.model,
            "populations": self.models,
            "seed": self.seed,
            "events": self.events,
            "predictions": self.predictions,
            "rounds": self.rounds,
            "instructions_per_event": per(self.per_event(|r| r.instructions)),
            "cycles_per_event": per(self.per_event(|r| r.cycles)),
            "ns_per_event": per(self.per_event(|r| Some(r.ns))),
            "digest_crc32": self.digest,
            "counters_unavailable": self.counters,
        })
    }

    fn text(&self) -> String {
        let mut s = format!(
            "the {} filter over the simulated {} people of seed {} (nine each): {} events, {} predictions, {} rounds\n",
            self.model,
            self.models.join(" and "),
            self.seed,
            self.events,
            self.predictions,
            self.rounds.len()
        );
        s += &format!(
            "{:<24}{:>14}{:>14}{:>14}\n",
            "per event", "median", "least", "greatest"
        );
        let mut row = |name: &str, f: Option<[f64; 3]>, digits: usize| {
            if let Some(v) = f {
                s += &format!(
                    "{name:<24}{:>14.digits$}{:>14.digits$}{:>14.digits$}\n",
                    v[0], v[1], v[2]
                );
            }
        };
        row("instructions", self.per_event(|r| r.instructions), 0);
        row("cycles", self.per_event(|r| r.cycles), 0);
        row(
            "µs (wall)",
            self.per_event(|r| Some(r.ns)).map(|v| v.map(|x| x / 1e3)),
            2,
        );
        if let Some(why) = &self.counters {
            s += &format!("instructions and cycles not counted: {why}\n");
        } else if self.rounds.iter().any(|r| r.instructions.is_none()) {
            s += "some rounds not counted: the kernel shared the counters with another user during them\n";
        }
        s += &format!(
            "predictions: crc32 {} in every round (two builds with the same digest predict the same, bit for bit)\n",
            self.digest
        );
        s
    }
}
