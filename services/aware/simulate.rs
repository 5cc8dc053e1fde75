//! `aware simulate` and `aware check`: the offline experiment and the log checker.

use aware_launcher::counted;
use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use aware_core::associative::LinkParams;
use aware_core::chunked::ChunkParams;
use aware_core::experiment::{
    ParticipantSpec, PopulationModel, SessionConfig, drawn_population, population,
};
use aware_core::habitual::HabitParams;
use aware_core::participant::ParticipantParams;
use aware_core::people::PersonParams;
use aware_core::rehearsal::RehearsalParams;
use aware_core::sim::simulate;
use aware_core::spatial::SpatialParams;
use aware_core::summary::{Counts, summarise};
use aware_interfaces::log::{
    HeaderLine, LOG_FORMAT, LOG_VERSION, ParticipantLine, read_log, write_log,
};

/// Options of `aware simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// How many participants of the default population (1-9; more repeat its strategies)
    #[arg(long, default_value_t = 9, value_parser = clap::value_parser!(u32).range(1..=1000))]
    participants: u32,
    /// The participant model: `memory_limited` (the default nine people), `habitual` (a
    /// second model written apart from the first, its people drawn anew for every seed),
    /// `chunked` (a third, written after the filter was tuned on the other two: people
    /// nobody tuned on, drawn anew for every seed), `spatial` (a fourth, written blind to
    /// the filter: places on the board, a decision race, counting; drawn anew for every seed),
    /// `rehearsal` (a fifth, written blind to the filter: a rehearsal loop, values learnt
    /// over the session, lapses of attention; drawn anew for every seed) or `associative` (a
    /// sixth, written blind to the filter: links cued by the last button in slots lost by
    /// random replacement, looks by the entropy of its reconstruction, trust in the robot;
    /// drawn anew for every seed)
    #[arg(long, default_value = "memory_limited", value_parser = parse_model)]
    model: PopulationModel,
    /// Draw the memory-limited people anew from the seed, each around one of the default
    /// nine (its costs, values, rationality, lapses, memory and learning varied): people the
    /// filter was not tuned on, for held-out evaluation (`aware eval` of the log)
    #[arg(long)]
    draw: bool,
    /// Recorded episodes per participant
    #[arg(long)]
    episodes: Option<usize>,
    /// Habituation episodes before the recorded ones
    #[arg(long)]
    habituation: Option<usize>,
    /// Seed of the whole run: same seed, same sessions, on every machine [default: 1]
    #[arg(long)]
    seed: Option<u64>,
    /// States per task
    #[arg(long)]
    states: Option<usize>,
    /// A TOML file with the session config and the participants (see README)
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Write the JSON Lines session log here
    #[arg(short, long = "out", alias = "output", value_name = "FILE")]
    output: Option<PathBuf>,
    /// Print the summary as one JSON object instead of a table
    #[arg(long)]
    json: bool,
}

/// Options of `aware check`.
#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// The JSON Lines session log
    file: PathBuf,
    /// Print one JSON object (the counts and every problem with its line) instead of lines
    #[arg(long)]
    json: bool,
}

/// The simulator's config file: everything optional, unknown keys refused.
#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SimFile {
    seed: Option<u64>,
    #[serde(default)]
    session: SessionConfig,
    /// Each: `id`, `preset` (planner, state_checker, hurried) and any parameter to override.
    #[serde(default)]
    participants: Vec<toml::Table>,
}

pub(crate) fn parse_model(name: &str) -> std::result::Result<PopulationModel, String> {
    PopulationModel::from_name(name).ok_or_else(|| {
        format!("{name:?} is not a participant model (memory_limited, habitual, chunked, spatial, rehearsal, associative)")
    })
}

/// A preset of `model` as a TOML table (its parameters), and the names of the presets.
fn preset(model: PopulationModel, name: &str) -> Result<Option<toml::Table>> {
    let table = match model {
        PopulationModel::MemoryLimited => match name {
            "planner" => Some(ParticipantParams::planner()),
            "state_checker" => Some(ParticipantParams::state_checker()),
            "hurried" => Some(ParticipantParams::hurried()),
            _ => None,
        }
        .map(|p| toml::Table::try_from(&p)),
        PopulationModel::Habitual => HabitParams::preset(name).map(|p| toml::Table::try_from(&p)),
        PopulationModel::Chunked => ChunkParams::preset(name).map(|p| toml::Table::try_from(&p)),
        PopulationModel::Spatial => SpatialParams::preset(name).map(|p| toml::Table::try_from(&p)),
        PopulationModel::Rehearsal => {
            RehearsalParams::preset(name).map(|p| toml::Table::try_from(&p))
        }
        PopulationModel::Associative => LinkParams::preset(name).map(|p| toml::Table::try_from(&p)),
    };
    table.transpose().context("serialising a preset")
}

fn preset_names(model: PopulationModel) -> &'static str {
    match model {
        PopulationModel::MemoryLimited => "planner, state_checker, hurried",
        PopulationModel::Habitual => "sequencer, checker, guesser, learner",
        PopulationModel::Chunked => "grouper, verifier, optimist, hurrier",
        PopulationModel::Spatial => "mapper, drifter, cautious, hasty",
        PopulationModel::Rehearsal => "rehearser, glancer, gambler, wanderer",
        PopulationModel::Associative => "linker, confirmer, truster, skimmer",
    }
}

fn participant_from_table(i: usize, mut table: toml::Table) -> Result<ParticipantSpec> {
    let at = format!("participants[{i}]");
    let id = match table.remove("id") {
        Some(toml::Value::Integer(id)) if id > 0 && id <= i64::from(u32::MAX) => id as u32,
        Some(other) => bail!("{at}.id must be a positive integer, not {other}"),
        None => i as u32 + 1,
    };
    let model = match table.remove("model") {
        Some(toml::Value::String(s)) => {
            parse_model(&s).map_err(|e| anyhow::anyhow!("{at}.model: {e}"))?
        }
        Some(other) => bail!("{at}.model must be a string, not {other}"),
        None => PopulationModel::MemoryLimited,
    };
    let default_preset = match model {
        PopulationModel::MemoryLimited => "planner",
        PopulationModel::Habitual => "sequencer",
        PopulationModel::Chunked => "grouper",
        PopulationModel::Spatial => "mapper",
        PopulationModel::Rehearsal => "rehearser",
        PopulationModel::Associative => "linker",
    };
    let preset_name = match table.remove("preset") {
        Some(toml::Value::String(s)) => s,
        Some(other) => bail!("{at}.preset must be a string, not {other}"),
        None => default_preset.to_string(),
    };
    let mut merged = preset(model, &preset_name)?.with_context(|| {
        format!(
            "{at}.preset = {preset_name:?} is not one of {} (model {})",
            preset_names(model),
            model.name()
        )
    })?;
    for (k, v) in table {
        check_number(&format!("{at}.{k}"), &k, &v)?;
        if !merged.contains_key(&k) {
            bail!(
                "{at}: unknown key {k:?}; participant parameters of the {} model are: {}",
                model.name(),
                merged.keys().cloned().collect::<Vec<_>>().join(", ")
            );
        }
        merged.insert(k, v);
    }
    let context = || format!("{at} (model {}, preset {preset_name})", model.name());
    let params = match model {
        PopulationModel::MemoryLimited => {
            PersonParams::MemoryLimited(merged.try_into().with_context(context)?)
        }
        PopulationModel::Habitual => {
            PersonParams::Habitual(merged.try_into().with_context(context)?)
        }
        PopulationModel::Chunked => PersonParams::Chunked(merged.try_into().with_context(context)?),
        PopulationModel::Spatial => PersonParams::Spatial(merged.try_into().with_context(context)?),
        PopulationModel::Rehearsal => {
            PersonParams::Rehearsal(merged.try_into().with_context(context)?)
        }
        PopulationModel::Associative => {
            PersonParams::Associative(merged.try_into().with_context(context)?)
        }
    };
    Ok(ParticipantSpec { id, params })
}

/// A participant's number `key = value` (at `at`) is refused where no model could mean it: a
/// number that is not finite, a probability (a key ending in `_p`) outside [0, 1], a
/// duration (ending in `_ms` or `_s`) or a spread (`sigma`) below zero. Tables are checked
/// key by key. What else is out of range is the model's to say (its mechanics clamp).
fn check_number(at: &str, key: &str, value: &toml::Value) -> Result<()> {
    let x = match value {
        toml::Value::Float(x) => *x,
        toml::Value::Integer(n) => *n as f64,
        toml::Value::Table(t) => {
            for (k, v) in t {
                check_number(&format!("{at}.{k}"), k, v)?;
            }
            return Ok(());
        }
        _ => return Ok(()),
    };
    if !x.is_finite() {
        bail!("{at} = {x}: a participant's numbers must be finite");
    }
    if key.ends_with("_p") && !(0.0..=1.0).contains(&x) {
        bail!("{at} = {x}: a probability must lie in [0, 1]");
    }
    if (key.ends_with("_ms") || key.ends_with("_s")) && x < 0.0 {
        bail!("{at} = {x}: a duration cannot be negative");
    }
    if key == "sigma" && x < 0.0 {
        bail!("{at} = {x}: a spread cannot be negative");
    }
    Ok(())
}

fn load_config(path: &Path) -> Result<SimFile> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    toml::from_str(&text).with_context(|| format!("in {}", path.display()))
}

pub fn run(args: Args) -> Result<ExitCode> {
    let file = match &args.config {
        Some(path) => load_config(path)?,
        None => SimFile::default(),
    };
    let mut config = file.session;
    if let Some(e) = args.episodes {
        config.episodes = e;
    }
    if let Some(h) = args.habituation {
        config.habituation_episodes = h;
    }
    if let Some(n) = args.states {
        config.task.n_states = n;
    }
    let seed = args.seed.or(file.seed).unwrap_or(1);
    let path = args.config.as_deref().unwrap_or(Path::new("?"));
    let people = if file.participants.is_empty() {
        match (args.draw, args.model) {
            (true, PopulationModel::MemoryLimited) => drawn_population(args.participants, seed),
            (
                true,
                model @ (PopulationModel::Habitual
                | PopulationModel::Chunked
                | PopulationModel::Spatial
                | PopulationModel::Rehearsal
                | PopulationModel::Associative),
            ) => {
                bail!(
                    "--draw is for the memory-limited model: the {} people are drawn from the seed anyway",
                    model.name()
                )
            }
            (false, model) => population(model, args.participants, seed),
        }
    } else if args.draw {
        bail!(
            "--draw draws the memory-limited people, but {} names its own participants",
            path.display()
        );
    } else {
        file.participants
            .into_iter()
            .enumerate()
            .map(|(i, t)| participant_from_table(i, t))
            .collect::<Result<Vec<_>>>()
            .with_context(|| format!("in {}", path.display()))?
    };

    let started = Instant::now();
    let episodes = simulate(&people, &config, seed).context("simulation failed")?;
    let elapsed = started.elapsed();
    tracing::info!(episodes = episodes.len(), ?elapsed, "simulated");

    if let Some(path) = &args.output {
        let header = HeaderLine {
            format: LOG_FORMAT.into(),
            version: LOG_VERSION,
            created_by: format!("aware {} simulate", env!("CARGO_PKG_VERSION")),
            seed: Some(seed),
            config: Some(serde_json::to_value(&config).context("serialising the config")?),
        };
        let participants: Vec<ParticipantLine> = people
            .iter()
            .map(|p| ParticipantLine {
                participant: p.id,
                model: Some(p.params.model().into()),
                strategy: Some(p.params.strategy().into()),
                params: params_json(&p.params),
            })
            .collect();
        let f = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut w = BufWriter::new(f);
        write_log(&mut w, &header, &participants, &episodes)
            .and_then(|()| w.flush())
            .with_context(|| format!("cannot write {}", path.display()))?;
    }

    let (per, all) = summarise(&episodes, |e| !e.habituation);
    let strategy = |id: u32| {
        people
            .iter()
            .find(|p| p.id == id)
            .map_or("?", |p| p.params.strategy())
    };
    if args.json {
        let rows: Vec<serde_json::Value> = per
            .iter()
            .map(|(id, c)| {
                let mut v = counts_json(c);
                v["participant"] = (*id).into();
                v["strategy"] = strategy(*id).into();
                v
            })
            .collect();
        let out = serde_json::json!({
            "seed": seed,
            "participants": rows,
            "all": counts_json(&all),
            "simulated_episodes": episodes.len(),
            "elapsed_s": elapsed.as_secs_f64(),
        });
        println!("{out:#}");
    } else {
        print_table(&per, &all, strategy);
        println!(
            "\n{} ({} habituation, not counted above) of {} simulated in {:.3} s{}",
            counted(episodes.len() as u64, "episode"),
            episodes.iter().filter(|e| e.habituation).count(),
            counted(people.len() as u64, "participant"),
            elapsed.as_secs_f64(),
            args.output
                .as_ref()
                .map(|p| format!("; log written to {}", p.display()))
                .unwrap_or_default()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// A person's parameters as the log's `params` object (the model is named beside it).
fn params_json(p: &PersonParams) -> Option<serde_json::Value> {
    match p {
        PersonParams::MemoryLimited(p) => serde_json::to_value(p).ok(),
        PersonParams::Habitual(p) => serde_json::to_value(p).ok(),
        PersonParams::Chunked(p) => serde_json::to_value(p).ok(),
        PersonParams::Spatial(p) => serde_json::to_value(p).ok(),
        PersonParams::Rehearsal(p) => serde_json::to_value(p).ok(),
        PersonParams::Associative(p) => serde_json::to_value(p).ok(),
    }
}

fn counts_json(c: &Counts) -> serde_json::Value {
    serde_json::json!({
        "episodes": c.episodes,
        "task_actions": c.task_actions,
        "gather_task": c.gatherings[0],
        "gather_state": c.gatherings[1],
        "gather_robot": c.gatherings[2],
        "mistakes": c.mistakes,
        "mistake_rate": c.mistake_rate(),
        "task_actions_per_episode": c.task_actions_per_episode(),
        "gatherings_per_episode": c.gatherings_per_episode(),
        "mean_episode_s": c.mean_episode_s(),
        "mean_score": c.mean_score(),
        "timed_out": c.timed_out,
    })
}

fn print_table(
    per: &std::collections::BTreeMap<u32, Counts>,
    all: &Counts,
    strategy: impl Fn(u32) -> &'static str,
) {
    println!(
        "{:>3} {:<13} {:>4} {:>6} {:>6} {:>6} {:>6} {:>9} {:>8} {:>7}",
        "id",
        "strategy",
        "eps",
        "task",
        "g.task",
        "g.state",
        "g.robot",
        "mistakes",
        "time/ep",
        "score"
    );
    let row = |name: String, strat: &str, c: &Counts| {
        println!(
            "{:>3} {:<13} {:>4} {:>6} {:>6} {:>7} {:>7} {:>4} {:>3.0}% {:>7.1}s {:>7.2}",
            name,
            strat,
            c.episodes,
            c.task_actions,
            c.gatherings[0],
            c.gatherings[1],
            c.gatherings[2],
            c.mistakes,
            100.0 * c.mistake_rate(),
            c.mean_episode_s(),
            c.mean_score(),
        );
    };
    for (id, c) in per {
        row(id.to_string(), strategy(*id), c);
    }
    row("all".into(), "", all);
    println!(
        "\nper episode: {:.2} task actions (paper 2.4), {:.2} gatherings (paper 3), {:.1}% of task presses wrong (paper ~5%){}",
        all.task_actions_per_episode(),
        all.gatherings_per_episode(),
        100.0 * all.mistake_rate(),
        if all.timed_out > 0 {
            format!("; {} episodes timed out", all.timed_out)
        } else {
            String::new()
        }
    );
    println!("(paper figures were measured on 9 real people x 20 episodes)");
}

pub fn check(args: CheckArgs) -> Result<ExitCode> {
    let f =
        File::open(&args.file).with_context(|| format!("cannot open {}", args.file.display()))?;
    let log = read_log(BufReader::new(f))
        .with_context(|| format!("cannot read {}", args.file.display()))?;
    let events: usize = log.episodes.iter().map(|e| e.events.len()).sum();
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "file": args.file.display().to_string(),
                "lines": log.lines,
                "episodes": log.episodes.len(),
                "events": events,
                "skipped": log.skipped.len(),
                "problems": log.problems.iter().map(|p| p.to_string()).collect::<Vec<_>>(),
            })
        );
    } else {
        for p in &log.problems {
            println!("{}:{p}", args.file.display());
        }
        print_check_summary(&args, &log, events);
    }
    Ok(if log.problems.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

fn print_check_summary(args: &CheckArgs, log: &aware_interfaces::log::LoadedLog, events: usize) {
    println!(
        "{}: {} lines, {} episodes valid ({} events), {} skipped, {} problems",
        args.file.display(),
        log.lines,
        log.episodes.len(),
        events,
        log.skipped.len(),
        log.problems.len()
    );
}
