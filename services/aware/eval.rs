//! `aware eval`: predict every human action of a session from the events before it, and
//! score the belief filter against the paper's filter, baselines, lesions, the ideal observer
//! and the participant's own policy. Without a file, simulated populations (by default the
//! memory-limited one and the habitual one, written apart from the first; `--model` names
//! others, such as the chunked, rehearsal and associative ones kept out of tuning) are simulated
//! and evaluated side by side.

use aware_launcher::counted;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use aware_core::EpisodeRecord;
use aware_core::QModel;
use aware_core::associative::LinkParams;
use aware_core::belief::adaptive::{HALF_LIVES_S, Memory, Part, Profile};
use aware_core::belief::{FilterConfig, FilterModel};
use aware_core::chunked::ChunkParams;
use aware_core::eval::{
    ActionKind, Ends, Moment, PressAt, Score, Slice, adaptive_predictions_lopo,
    best_fixed_predictions, confusion, filter_predictions, frequency_predictions,
    ideal_predictions, known_params_predictions, known_profile, known_profiles, moments,
    rule_predictions, score, slice_nats,
};
use aware_core::experiment::{PopulationModel, SessionConfig, drawn_population, population};
use aware_core::habitual::HabitParams;
use aware_core::ideal::IdealConfig;
use aware_core::participant::ParticipantParams;
use aware_core::people::PersonParams;
use aware_core::rehearsal::RehearsalParams;
use aware_core::rules::HumanAction;
use aware_core::spatial::SpatialParams;
use aware_interfaces::log::{ParticipantLine, read_log};
use serde_json::json;

use aware_figures::{PALETTE, Panel, Series, YAxis, line_grid, write_svg_and_png};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The session: a JSON Lines log, or an MCAP recording (`aware launch --record`); without
    /// one, the simulated populations of `--model` are simulated and evaluated
    file: Option<PathBuf>,
    /// Filter settings (TOML; see launch/filter.toml); default: the adaptive filter, and the
    /// paper's values for the paper's filter
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Print one JSON object instead of tables
    #[arg(long)]
    json: bool,
    /// Also score the habituation episodes (every predictor follows them either way)
    #[arg(long)]
    with_habituation: bool,
    /// Bootstrap resamples for the 95% intervals (0 to skip)
    #[arg(long, default_value_t = 1000)]
    bootstrap: usize,
    /// Without a file: the seed of the simulated sessions (held-out seeds: anything but 1)
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Without a file: the simulated populations to score, comma-separated (memory_limited,
    /// habitual, chunked, spatial, rehearsal, associative — the fourth to the sixth written
    /// blind to the filter, the fifth and the sixth still held out: people nobody tuned on);
    /// default: the first two
    #[arg(
        long = "model",
        value_name = "MODELS",
        value_delimiter = ',',
        value_parser = crate::simulate::parse_model,
        conflicts_with = "file"
    )]
    models: Vec<PopulationModel>,
    /// Particles of the ideal observer, per participant (0: no ideal observer)
    #[arg(long, default_value_t = 256)]
    particles: usize,
    /// When the ideal observer predicts an action: at the action's own time (`action`: the
    /// time since the last event known, what the person does not; a person who acts on time
    /// alone, as when its patience runs out, is explained only so), or at the last event, as
    /// every other predictor does (`event`: the ceiling of stops 1–36, which gave some actions
    /// no chance)
    #[arg(long, value_enum, default_value = "action")]
    ideal_at: IdealAt,
    /// Also run the adaptive filter with each person's prior fitted to the other people of the
    /// session (leave-one-participant-out), beside the default prior of the people before
    #[arg(long)]
    lopo: bool,
    /// Also run the adaptive filter with each person's prior fitted to the other people of the
    /// session and to a pilot cohort: the same simulated population at these seeds (e.g.
    /// 101,102; keep them apart from the seeds evaluated; the memory-limited people drawn
    /// around the nine, as `simulate --draw` does), each pilot person followed alone.
    /// What a lab gains from fitting the population prior on earlier people (`filter_pilot`)
    #[arg(
        long,
        value_name = "SEEDS",
        value_delimiter = ',',
        conflicts_with = "file"
    )]
    pilot: Vec<u64>,
    /// Also draw the learning curve (hit rate and likelihood by episode of the session) as
    /// SVG, with a PNG beside it
    #[arg(long = "plot", alias = "curve", value_name = "FILE.svg")]
    curve: Option<PathBuf>,
    /// Also write every action with its context and each predictor's probabilities, one row
    /// per action (habituation included, marked), as CSV for pandas or R
    #[arg(long, value_name = "FILE.csv")]
    predictions: Option<PathBuf>,
    /// Also show where the filter loses most to the ideal observer (to the rule predictor
    /// where there is no ideal): the N slices of the actions (previous action → this one,
    /// who moved last) with the most excess nats, each predictor's mean nats in them
    #[arg(long, value_name = "N", num_args = 0..=1, default_missing_value = "12")]
    slices: Option<usize>,
    /// Also pin the adaptive filter on each person's best of N fixed profiles, chosen on that
    /// person's own scored actions (`filter_best_fixed`: in-sample, an optimistic bound of
    /// what learning could reach with the person model; slow, N runs per person), and the
    /// exact Bayesian mixture of the same N (`filter_bayes_fixed`: online, no hindsight)
    #[arg(long, value_name = "N", num_args = 0..=1, default_missing_value = "200", default_value_t = 0)]
    best_fixed: usize,
    /// Also show what the adaptive filter learnt of each person, followed alone from the
    /// design prior: its posterior mean profile and heaviest memories at the end of the
    /// session, beside its reading of the person's true parameters where the log's model
    /// has one (memory-limited people)
    #[arg(long)]
    learnt: bool,
    /// Also run the adaptive filter with one part of each person's true parameters fixed at a
    /// time (the costs, the values, β and lapses, the learning of displays, the memory), the
    /// rest learnt: which part's learning costs the most of the gap between the filter and
    /// `filter_known` (memory-limited people, whose parameters the filter can express)
    #[arg(long)]
    known_parts: bool,
}

/// Reads a filter config file (TOML, unknown keys refused) and validates it.
pub fn load_filter_config(path: Option<&Path>) -> Result<FilterConfig> {
    let mut config: FilterConfig = match path {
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
    aware_interfaces::prior::resolve(&mut config)?;
    Ok(config)
}

/// A session to evaluate: its episodes in order (habituation included), and what is known
/// of its participants' true models (a simulator's log says; people's logs do not).
pub struct Session {
    pub episodes: Vec<EpisodeRecord>,
    pub params: BTreeMap<u32, PersonParams>,
    pub skipped: usize,
    /// A pilot cohort of the same population (`--pilot`), one session per seed; none: empty.
    pub pilot: Vec<Vec<EpisodeRecord>>,
}

/// A participant line's model and parameters, if it has them and they parse.
fn person_params(line: &ParticipantLine) -> Option<PersonParams> {
    let params = line.params.clone()?;
    match line.model.as_deref().unwrap_or("memory_limited") {
        "memory_limited" => serde_json::from_value::<ParticipantParams>(params)
            .ok()
            .map(PersonParams::MemoryLimited),
        "habitual" => serde_json::from_value::<HabitParams>(params)
            .ok()
            .map(PersonParams::Habitual),
        "chunked" => serde_json::from_value::<ChunkParams>(params)
            .ok()
            .map(PersonParams::Chunked),
        "spatial" => serde_json::from_value::<SpatialParams>(params)
            .ok()
            .map(PersonParams::Spatial),
        "rehearsal" => serde_json::from_value::<RehearsalParams>(params)
            .ok()
            .map(PersonParams::Rehearsal),
        "associative" => serde_json::from_value::<LinkParams>(params)
            .ok()
            .map(PersonParams::Associative),
        _ => None,
    }
}

/// Loads the session of a log or recording, reporting problems on stderr (the bad episodes
/// are skipped).
pub fn load_session(file: &Path) -> Result<Session> {
    // A file named .mcap is read as one, so that a damaged one is called what it is.
    let named_mcap = file.extension().is_some_and(|e| e == "mcap");
    let (episodes, skipped, params) = if named_mcap || crate::recording::is_mcap(file) {
        let recording = crate::recording::open(file)?;
        let session = aware_recorder::episodes::session(&recording);
        for p in &session.problems {
            eprintln!("{}: {p}", file.display());
        }
        (session.episodes, 0, BTreeMap::new())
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
        let params = log
            .participants
            .iter()
            .filter_map(|l| Some((l.participant, person_params(l)?)))
            .collect();
        (log.episodes, log.skipped.len(), params)
    };
    if episodes.is_empty() {
        bail!("{}: no episode to evaluate", file.display());
    }
    Ok(Session {
        episodes,
        params,
        skipped,
        pilot: Vec::new(),
    })
}

/// Loads the episodes of a log, reporting problems on stderr (the bad episodes are skipped).
pub fn load_episodes(file: &Path, with_habituation: bool) -> Result<(Vec<EpisodeRecord>, usize)> {
    let session = load_session(file)?;
    let episodes: Vec<EpisodeRecord> = session
        .episodes
        .into_iter()
        .filter(|e| with_habituation || !e.habituation)
        .collect();
    if episodes.is_empty() {
        bail!("{}: no episode to evaluate", file.display());
    }
    Ok((episodes, session.skipped))
}

/// One predictor's predictions, with its name and what it is.
pub struct Predictor {
    pub name: &'static str,
    pub what: &'static str,
    pub predictions: Vec<[f64; HumanAction::COUNT]>,
}

/// When the ideal observer predicts an action (`--ideal-at`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum IdealAt {
    /// At the last event, as every other predictor.
    Event,
    /// At the action's own time.
    Action,
}

/// The adaptive filter's runs beside its default one, each only if asked for.
#[derive(Debug, Clone, Copy, Default)]
pub struct Extra<'a> {
    /// Each person's prior from the other people (`filter_lopo`).
    pub lopo: bool,
    /// The ideal observer predicts each action at the last event (`--ideal-at event`), not
    /// at the action's own time.
    pub ideal_at_event: bool,
    /// Each person pinned on its best of this many fixed profiles (`filter_best_fixed`).
    pub best_fixed: usize,
    /// A pilot cohort's sessions, whose people join the others' in the prior (`filter_pilot`).
    pub pilot: &'a [Vec<EpisodeRecord>],
    /// What each person turned out to be, followed alone, is wanted (`--learnt`).
    pub ends: bool,
    /// Each [`Part`] of the true parameters fixed alone (`filter_known_costs` ...).
    pub known_parts: bool,
}

/// The name and description of the predictor with `part` of the true parameters fixed.
fn part_predictor(part: Part) -> (&'static str, &'static str) {
    match part {
        Part::Costs => (
            "filter_known_costs",
            "the adaptive filter with each participant's true costs fixed (cost_task, cost_state, cost_robot, wait_factor), the rest learnt",
        ),
        Part::Values => (
            "filter_known_values",
            "the adaptive filter with each participant's true values fixed (value_plan, value_track, value_state), the rest learnt",
        ),
        Part::Choice => (
            "filter_known_choice",
            "the adaptive filter with each participant's true rationality and lapse rate fixed (beta, lapse), the rest learnt",
        ),
        Part::Learning => (
            "filter_known_learn",
            "the adaptive filter with how reliably each participant learns displays fixed on the truth (learn_preview, learn_task, chain), the rest learnt",
        ),
        Part::Memory => (
            "filter_known_memory",
            "the adaptive filter with each participant's true memory fixed (n_mem, half_life, encode_s), the rest learnt",
        ),
    }
}

/// Every predictor of `episodes` (all of them, habituation included, in order; each
/// prediction aligned with [`moments`] of them), computed on both cores; and what each person
/// turned out to be followed alone (with a prior file's people), where the adaptive filter's
/// extra runs or `extra.ends` needed it (else empty).
pub fn all_predictors(
    episodes: &[EpisodeRecord],
    params: &BTreeMap<u32, PersonParams>,
    config: &FilterConfig,
    particles: usize,
    extra: &Extra,
    scored: &(dyn Fn(&Moment) -> bool + Sync),
) -> (Vec<Predictor>, Ends) {
    let Extra {
        lopo,
        ideal_at_event,
        best_fixed,
        pilot,
        ends: want_ends,
        known_parts,
    } = *extra;
    let ms = moments(episodes);
    let paper = config.paper();
    let with = |f: &dyn Fn(&mut FilterConfig)| {
        let mut c = paper.clone();
        f(&mut c);
        filter_predictions(episodes, &c)
    };
    let other_q = match paper.q_model {
        QModel::Paper => QModel::CostToGo,
        QModel::CostToGo => QModel::Paper,
    };
    let adaptive = config.model == FilterModel::Adaptive;
    // The slow ones on the other core.
    let (filter, lopo, ideal) = std::thread::scope(|s| {
        let ideal = s.spawn(|| {
            (particles > 0)
                .then(|| {
                    let c = IdealConfig {
                        particles,
                        at_action: !ideal_at_event,
                        ..IdealConfig::default()
                    };
                    ideal_predictions(episodes, params, c)
                })
                .flatten()
        });
        let lopo = s.spawn(|| {
            // What each person turned out to be alone: the others' population prior.
            let pinnable = known_profiles(episodes, params).is_some();
            let with_pilot = adaptive && !pilot.is_empty();
            // The people of a prior's file (`--config`) join everybody's population, as they
            // do the default filter's.
            let ends =
                if adaptive && (lopo || pinnable || best_fixed > 0 || with_pilot || want_ends) {
                    Ends::of(episodes, &config.adaptive).with_people(&config.population)
                } else {
                    Ends::default()
                };
            let lopo = (adaptive && lopo)
                .then(|| adaptive_predictions_lopo(episodes, &config.adaptive, &ends));
            let piloted = with_pilot.then(|| {
                let ends = pilot.iter().fold(ends.clone(), |all, session| {
                    all.with_pilot(&Ends::of(session, &config.adaptive))
                });
                adaptive_predictions_lopo(episodes, &config.adaptive, &ends)
            });
            let known = adaptive
                .then(|| {
                    known_params_predictions(episodes, params, &config.adaptive, &ends, &Part::ALL)
                })
                .flatten();
            let parts: Vec<(Part, Vec<[f64; HumanAction::COUNT]>)> = if adaptive && known_parts {
                Part::ALL
                    .iter()
                    .filter_map(|&part| {
                        let p = &[part];
                        known_params_predictions(episodes, params, &config.adaptive, &ends, p)
                            .map(|preds| (part, preds))
                    })
                    .collect()
            } else {
                Vec::new()
            };
            let best = (adaptive && best_fixed > 0).then(|| {
                let tried =
                    |id, n| eprintln!("best fixed profile: participant {id}, {n} profiles tried");
                best_fixed_predictions(
                    episodes,
                    &config.adaptive,
                    &ends,
                    best_fixed,
                    scored,
                    &tried,
                )
            });
            (lopo, known, best, piloted, parts, ends)
        });
        let filter = filter_predictions(episodes, config);
        (
            filter,
            lopo.join().unwrap_or_default(),
            ideal.join().ok().flatten(),
        )
    });
    let (lopo, known, best, piloted, parts, ends) = lopo;
    let mut list = vec![Predictor {
        name: "filter",
        what: if adaptive {
            "the adaptive filter (default): each person's parameters learnt online, prior from the people before"
        } else {
            "the paper's filter, as configured"
        },
        predictions: filter,
    }];
    if let Some(p) = lopo {
        list.push(Predictor {
            name: "filter_lopo",
            what: "the adaptive filter, each person's prior fitted to the other people (leave-one-participant-out)",
            predictions: p,
        });
    }
    if let Some(p) = piloted {
        list.push(Predictor {
            name: "filter_pilot",
            what: "the adaptive filter, each person's prior fitted to the other people and to a pilot cohort of the same population (`--pilot`)",
            predictions: p,
        });
    }
    if let Some(p) = known {
        list.push(Predictor {
            name: "filter_known",
            what: "the adaptive filter with each participant's true parameters fixed (where its person model can express them): the gap to the ideal left to the model",
            predictions: p,
        });
    }
    for (part, p) in parts {
        let (name, what) = part_predictor(part);
        list.push(Predictor {
            name,
            what,
            predictions: p,
        });
    }
    if let Some(fixed) = best {
        list.push(Predictor {
            name: "filter_best_fixed",
            what: "the adaptive filter pinned on each person's best fixed profile of those tried, chosen on that person's own scored actions (in-sample: an optimistic bound of what learning could reach)",
            predictions: fixed.best,
        });
        list.push(Predictor {
            name: "filter_bayes_fixed",
            what: "the exact Bayesian mixture of the same fixed profiles' filters, each weighed from a uniform prior by how well it predicted the person so far (online: what learning over them reaches without hindsight)",
            predictions: fixed.bayes,
        });
    }
    if adaptive {
        list.push(Predictor {
            name: "paper",
            what: "the paper's filter with its hand-made values (model = \"paper\")",
            predictions: filter_predictions(episodes, &paper),
        });
    }
    list.extend([
        Predictor {
            name: match other_q {
                QModel::Paper => "paper_q_paper",
                QModel::CostToGo => "paper_q_cost_to_go",
            },
            what: "the paper's filter with the other Q model",
            predictions: with(&|c| c.q_model = other_q),
        },
        Predictor {
            name: "lesion_no_gathering",
            what: "the paper's filter ignoring gathering",
            predictions: with(&|c| c.ignore_gathering = true),
        },
        Predictor {
            name: "lesion_knows_state",
            what: "the paper's filter assuming the human always knows the true state",
            predictions: with(&|c| c.knows_true_state = true),
        },
        Predictor {
            name: "rules",
            what: "a hand-written rule predictor (press after looking, else look; track the robot at branches)",
            predictions: rule_predictions(episodes),
        },
    ]);
    // The frequency baselines are fitted on the scored actions themselves, as the paper's are.
    let scored_ms: Vec<Moment> = ms.iter().filter(|m| scored(m)).cloned().collect();
    let fitted = |by_turn: bool| {
        let f = frequency_predictions(&scored_ms, by_turn);
        let mut it = f.into_iter();
        ms.iter()
            .map(|m| {
                if scored(m) {
                    it.next().unwrap_or([0.0; HumanAction::COUNT])
                } else {
                    [1.0 / 12.0; HumanAction::COUNT]
                }
            })
            .collect()
    };
    list.push(Predictor {
        name: "frequency",
        what: "most frequent action / relative frequencies",
        predictions: fitted(false),
    });
    list.push(Predictor {
        name: "frequency_by_turn",
        what: "most frequent action per state kind (human's or robot's turn)",
        predictions: fitted(true),
    });
    if let Some(p) = ideal {
        list.push(Predictor {
            name: "ideal",
            what: if ideal_at_event {
                IDEAL_AT_EVENT
            } else {
                IDEAL_AT_ACTION
            },
            predictions: p,
        });
    }
    if ms.iter().all(|m| m.oracle.is_some()) {
        list.push(Predictor {
            name: "oracle",
            what: "the participant's own policy (sees its memory: unreachable)",
            predictions: ms.iter().map(|m| m.oracle.unwrap_or([0.0; 12])).collect(),
        });
    }
    (list, ends)
}

/// One evaluated population: its name, its session, the scored moments and the predictors'
/// predictions on them.
struct Evaluated {
    name: String,
    /// A short name for tables: the population's model, or `session` for a file.
    key: String,
    episodes: usize,
    skipped: usize,
    participants: Vec<u32>,
    /// Every moment and prediction, habituation included (the learning curve).
    all_ms: Vec<Moment>,
    all: Vec<Predictor>,
    /// The scored ones.
    ms: Vec<Moment>,
    predictors: Vec<Predictor>,
    /// What the adaptive filter learnt of each person (`--learnt`; empty otherwise).
    learnt: Vec<Learnt>,
}

/// What the adaptive filter learnt of one person by the end of its session, followed alone
/// from the design prior (`--learnt`).
struct Learnt {
    participant: u32,
    /// The posterior mean of each parameter of [`Learnt::NAMES`] (over the profiles, in the
    /// parameter's own units).
    mean: [f64; Learnt::N],
    /// The heaviest memories, heaviest first, with their posterior weights.
    memories: Vec<(Memory, f64)>,
    /// The filter's reading of the person's true parameters, memory included, where the
    /// log's model has one ([`known_profile`]).
    truth: Option<Profile>,
}

impl Learnt {
    /// The memories shown.
    const MEMORIES: usize = 3;
    const N: usize = 11;
    /// The parameters shown, as the JSON names them ([`Profile`]'s fields) and as the
    /// table's columns do.
    const NAMES: [&'static str; Learnt::N] = [
        "beta",
        "lapse",
        "cost_task",
        "cost_state",
        "cost_robot",
        "value_plan",
        "value_track",
        "value_state",
        "wait_factor",
        "learn_preview",
        "learn_task",
    ];
    const COLUMNS: [&'static str; Learnt::N] = [
        "β", "lapse", "c_task", "c_state", "c_robot", "v_plan", "v_track", "v_state", "wait",
        "l_prev", "l_task",
    ];

    /// Every person of the session among `ends` (not a prior file's), in the order they came.
    fn all(ends: &Ends, session: &Session, participants: &[u32]) -> Vec<Learnt> {
        ends.people()
            .iter()
            .filter(|(id, _)| participants.contains(id))
            .map(|(id, end)| {
                let mut memories: Vec<(Memory, f64)> = end.memories().collect();
                memories.sort_by(|a, b| b.1.total_cmp(&a.1));
                memories.truncate(Learnt::MEMORIES);
                let total: f64 = end.points.iter().map(|(_, w)| w).sum();
                let total = total.max(f64::MIN_POSITIVE);
                let mut mean = [0.0; Learnt::N];
                for (u, w) in &end.points {
                    for (m, v) in mean.iter_mut().zip(Learnt::numbers(&Profile::at(u))) {
                        *m += v * w / total;
                    }
                }
                Learnt {
                    participant: *id,
                    mean,
                    memories,
                    truth: session.params.get(id).and_then(known_profile),
                }
            })
            .collect()
    }

    /// A memory as buttons × half-life / looking time a button: `4×20s/1.1s` (`/∞` where
    /// the time of a look does not limit it).
    fn describe(m: &Memory) -> String {
        let look = if m.encode_s > 0.0 {
            format!("{:.1}s", m.encode_s)
        } else {
            "∞".to_string()
        };
        format!("{}×{:.0}s/{look}", m.n_mem, HALF_LIVES_S[m.half_life])
    }

    /// The parameters of [`Learnt::NAMES`] of a profile, in that order.
    fn numbers(p: &Profile) -> [f64; Learnt::N] {
        [
            p.beta,
            p.lapse,
            p.cost_task,
            p.cost_state,
            p.cost_robot,
            p.value_plan,
            p.value_track,
            p.value_state,
            p.wait_factor,
            p.learn_preview,
            p.learn_task,
        ]
    }

    /// The table: two rows a person where the truth is known, the learnt and the true.
    fn print(people: &[Learnt]) {
        println!(
            "\nwhat the adaptive filter learnt of each person (alone from the design prior; posterior means, and its reading of the true parameters):"
        );
        print!("  {:<18}", "participant");
        for h in Learnt::COLUMNS {
            print!(" {h:>7}");
        }
        println!("  memory (weight)");
        for l in people {
            let row = |label: String, numbers: [f64; Learnt::N], memory: String| {
                print!("  {label:<18}");
                for v in numbers {
                    print!(" {v:>7.3}");
                }
                println!("  {memory}");
            };
            let memories: Vec<String> = l
                .memories
                .iter()
                .map(|(m, w)| format!("{} ({w:.2})", Learnt::describe(m)))
                .collect();
            row(
                format!("{} learnt", l.participant),
                l.mean,
                memories.join("; "),
            );
            if let Some(t) = &l.truth {
                let memory = Learnt::describe(&t.memory());
                row(
                    format!("{} true", l.participant),
                    Learnt::numbers(t),
                    memory,
                );
            }
        }
        println!(
            "  (β: rationality; lapse: a random press; c_: the cost of a look at the task, the state, the robot, in mistakes;\n   v_: the value of the plan, of tracking the robot, of certainty while waiting; wait: a look's cost while the robot acts, as a share;\n   l_: how probably a button of the preview, of a task display is learnt; memory: buttons × half-life / looking time a button, ∞: not limited)"
        );
    }

    /// The JSON: per person its posterior means, memories and the truth (null where unknown).
    fn json(people: &[Learnt]) -> serde_json::Value {
        let named = |numbers: [f64; Learnt::N]| {
            Learnt::NAMES
                .iter()
                .zip(numbers)
                .map(|(k, v)| (k.to_string(), json!(v)))
                .collect::<serde_json::Map<_, _>>()
        };
        let memory = |m: &Memory| json!({"n_mem": m.n_mem, "half_life_s": HALF_LIVES_S[m.half_life], "encode_s": m.encode_s});
        json!(people
            .iter()
            .map(|l| json!({
                "participant": l.participant,
                "learnt": named(l.mean),
                "memories": l.memories.iter().map(|(m, w)| json!({"memory": memory(m), "weight": w})).collect::<Vec<_>>(),
                "true": l.truth.as_ref().map(|t| {
                    let mut v = named(Learnt::numbers(t));
                    v.insert("memory".into(), memory(&t.memory()));
                    v
                }),
            }))
            .collect::<Vec<_>>())
    }
}

impl Evaluated {
    fn new(
        name: String,
        key: String,
        session: &Session,
        config: &FilterConfig,
        args: &Args,
    ) -> Evaluated {
        let with_habituation = args.with_habituation;
        let scored = |m: &Moment| with_habituation || !m.habituation;
        let all_ms = moments(&session.episodes);
        let (all, ends) = all_predictors(
            &session.episodes,
            &session.params,
            config,
            args.particles,
            &Extra {
                lopo: args.lopo,
                ideal_at_event: args.ideal_at == IdealAt::Event,
                best_fixed: args.best_fixed,
                pilot: &session.pilot,
                ends: args.learnt,
                known_parts: args.known_parts,
            },
            &scored,
        );
        let keep: Vec<bool> = all_ms.iter().map(scored).collect();
        let ms: Vec<Moment> = all_ms.iter().filter(|m| scored(m)).cloned().collect();
        let predictors = all
            .iter()
            .map(|p| Predictor {
                name: p.name,
                what: p.what,
                predictions: p
                    .predictions
                    .iter()
                    .zip(&keep)
                    .filter(|(_, k)| **k)
                    .map(|(p, _)| *p)
                    .collect(),
            })
            .collect();
        let mut participants: Vec<u32> = all_ms.iter().map(|m| m.participant).collect();
        participants.sort_unstable();
        participants.dedup();
        if args.known_parts && !all.iter().any(|p| p.name == part_predictor(Part::Costs).0) {
            eprintln!(
                "note: --known-parts: {name}: its people's true parameters are not ones the adaptive filter can express (the memory-limited model's are): no part fixed"
            );
        }
        // (`run` refused `--learnt` without the adaptive filter.)
        let learnt = if args.learnt {
            Learnt::all(&ends, session, &participants)
        } else {
            Vec::new()
        };
        Evaluated {
            name,
            key,
            episodes: session
                .episodes
                .iter()
                .filter(|e| with_habituation || !e.habituation)
                .count(),
            skipped: session.skipped,
            participants,
            all_ms,
            all,
            ms,
            predictors,
            learnt,
        }
    }
}

pub fn run(args: Args) -> Result<ExitCode> {
    let config = load_filter_config(args.config.as_deref())?;
    if args.learnt && config.model != FilterModel::Adaptive {
        bail!(
            "--learnt shows what the adaptive filter learnt: the filter settings ask for model = \"{}\"",
            config.model.name()
        );
    }
    if args.known_parts && config.model != FilterModel::Adaptive {
        bail!(
            "--known-parts fixes parts of what the adaptive filter learns: the filter settings ask for model = \"{}\"",
            config.model.name()
        );
    }
    if args.pilot.contains(&args.seed) {
        bail!(
            "--pilot {}: the pilot cohort must be other people than those evaluated (--seed {})",
            args.seed,
            args.seed
        );
    }
    let started = Instant::now();
    let sessions: Vec<(String, String, Session)> = match &args.file {
        Some(file) => vec![(
            file.display().to_string(),
            "session".to_string(),
            load_session(file)?,
        )],
        None => {
            let mut models = args.models.clone();
            if models.is_empty() {
                models = vec![PopulationModel::MemoryLimited, PopulationModel::Habitual];
            }
            let mut seen = Vec::new();
            models.retain(|m| {
                let first = !seen.contains(m);
                seen.push(*m);
                first
            });
            models
        }
        .into_iter()
        .map(|model| {
            let people = population(model, 9, args.seed);
            let episodes = aware_core::sim::simulate(&people, &SessionConfig::default(), args.seed)
                .context("simulation failed")?;
            let name = format!("simulated {} population, seed {}", model.name(), args.seed);
            let params = people.iter().map(|p| (p.id, p.params.clone())).collect();
            let pilot = args
                .pilot
                .iter()
                .map(|&seed| {
                    // The memory-limited population is the same nine at every seed: its
                    // pilot is drawn around them (`simulate --draw`), or it would be the
                    // people evaluated again.
                    let people = match model {
                        PopulationModel::MemoryLimited => drawn_population(9, seed),
                        PopulationModel::Habitual
                        | PopulationModel::Chunked
                        | PopulationModel::Spatial
                        | PopulationModel::Rehearsal
                        | PopulationModel::Associative => population(model, 9, seed),
                    };
                    aware_core::sim::simulate(&people, &SessionConfig::default(), seed)
                        .with_context(|| format!("the pilot's simulation (seed {seed}) failed"))
                })
                .collect::<Result<_>>()?;
            Ok((
                name,
                model.name().to_string(),
                Session {
                    episodes,
                    params,
                    skipped: 0,
                    pilot,
                },
            ))
        })
        .collect::<Result<_>>()?,
    };
    // The populations at once, each on a thread of its own (each spreads its slow
    // predictors over threads too): on two cores the default two take the time of the
    // larger, not of both.
    let evaluated: Vec<Evaluated> = std::thread::scope(|scope| {
        let jobs: Vec<_> = sessions
            .iter()
            .map(|(name, key, s)| {
                let (config, args) = (&config, &args);
                scope.spawn(move || Evaluated::new(name.clone(), key.clone(), s, config, args))
            })
            .collect();
        jobs.into_iter()
            .map(|job| job.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    let elapsed = started.elapsed().as_secs_f64();
    let seed = 1;
    if let Some(path) = &args.curve {
        draw_curve(&evaluated, path)?;
    }
    if let Some(path) = &args.predictions {
        write_predictions(&evaluated, path)?;
    }
    let reports: Vec<Report> = evaluated
        .iter()
        .map(|e| Report::new(e, args.bootstrap, seed, args.slices))
        .collect();
    if args.json {
        // A file gives one report; the simulated populations are keyed by name, however many.
        let mut out = if args.file.is_some() && reports.len() == 1 {
            reports[0].json(&config)
        } else {
            json!({
                "populations": reports.iter().map(|r| (r.e.name.clone(), r.json(&config))).collect::<serde_json::Map<_, _>>(),
            })
        };
        out["elapsed_s"] = elapsed.into();
        println!("{out:#}");
    } else {
        for (i, r) in reports.iter().enumerate() {
            if args.file.is_none() {
                println!("{}== {}\n", if i > 0 { "\n" } else { "" }, r.e.name);
            }
            r.print();
        }
        print_paper();
        println!("\nevaluated in {elapsed:.3} s");
        if let Some(path) = &args.curve {
            println!(
                "wrote {} and {}",
                path.display(),
                path.with_extension("png").display()
            );
        }
        if let Some(path) = &args.predictions {
            let rows: usize = evaluated.iter().map(|e| e.all_ms.len()).sum();
            println!("wrote {}: {rows} actions", path.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// A probability for the CSV: six decimals, or six significant digits where that would round
/// it away, so that a log-loss computed from the file is `aware eval`'s.
fn probability(v: f64) -> String {
    if v == 0.0 || v >= 1e-3 {
        format!("{v:.6}")
    } else {
        format!("{v:.5e}")
    }
}

/// Every action of every evaluated population, one CSV row each: where it happened (the
/// population, participant, episode of the session, habituation or not, time), whose turn it
/// truly was, the participant's own certainty where a simulator logged it, the action and its
/// kind, and for each predictor its probability of every action, of the actual one, its
/// argmax and whether that hit. Columns of a predictor are named `predictor.column`.
fn write_predictions(evaluated: &[Evaluated], path: &Path) -> Result<()> {
    use std::io::Write;
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    // Every predictor of any population (one may have a predictor another has not, as
    // `filter_known`): where a population lacks one, its cells are empty.
    let mut names: Vec<&str> = Vec::new();
    for p in evaluated.iter().flat_map(|e| &e.all) {
        if !names.contains(&p.name) {
            names.push(p.name);
        }
    }
    let width = HumanAction::COUNT + 3;
    let mut header = vec![
        "population".to_string(),
        "participant".into(),
        "episode".into(),
        "habituation".into(),
        "t_s".into(),
        "turn".into(),
        "own_alpha_s".into(),
        "actual".into(),
        "actual_kind".into(),
    ];
    for name in &names {
        for a in HumanAction::all() {
            header.push(format!("{name}.{}", a.name()));
        }
        for col in ["p_actual", "predicted", "hit"] {
            header.push(format!("{name}.{col}"));
        }
    }
    let write = |w: &mut std::io::BufWriter<File>, row: &[String]| writeln!(w, "{}", row.join(","));
    let fail = |e: std::io::Error| anyhow::anyhow!("cannot write {}: {e}", path.display());
    write(&mut w, &header).map_err(fail)?;
    for e in evaluated {
        for (k, m) in e.all_ms.iter().enumerate() {
            let mut row = vec![
                e.key.clone(),
                m.participant.to_string(),
                m.session_episode.to_string(),
                u8::from(m.habituation).to_string(),
                format!("{:.3}", m.t_ns as f64 * 1e-9),
                m.turn.map_or("goal", |a| a.name()).to_string(),
                m.own_alpha_s.map_or(String::new(), |a| format!("{a:.4}")),
                m.actual.name().to_string(),
                ActionKind::of(m.actual).name().replace(' ', "_"),
            ];
            for name in &names {
                let Some(p) = e.all.iter().find(|p| p.name == *name) else {
                    row.extend(std::iter::repeat_n(String::new(), width));
                    continue;
                };
                let q = &p.predictions[k];
                row.extend(q.iter().map(|&v| probability(v)));
                let best = aware_core::stats::argmax(q);
                let actual = m.actual.index();
                row.push(probability(q[actual]));
                row.push(
                    HumanAction::from_index(best)
                        .map_or("", HumanAction::name)
                        .to_string(),
                );
                row.push(u8::from(best == actual).to_string());
            }
            write(&mut w, &row).map_err(fail)?;
        }
    }
    w.flush().map_err(fail)?;
    Ok(())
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

fn print_paper() {
    println!("\nthe paper's figures, measured on 9 real people x 20 episodes (not on this data):");
    for (what, v) in PAPER {
        println!("  {what:<42} {:>5.0}%", 100.0 * v);
    }
}

/// Episodes of a session in the blocks of the learning curve's table.
const BLOCKS: [(u32, u32); 5] = [(0, 5), (5, 10), (10, 15), (15, 20), (20, 25)];

/// What the ideal observer's row is, by the moment it predicts at (`--ideal-at`).
macro_rules! ideal_what {
    ($moment:literal) => {
        concat!(
            "the ideal observer: a particle filter with the participant's true model and parameters, ",
            "seeing what the robot sees, predicting at ",
            $moment
        )
    };
}
const IDEAL_AT_EVENT: &str = ideal_what!("the last event");
const IDEAL_AT_ACTION: &str = ideal_what!("each action's time");

/// Which predictors the learning curve shows.
const CURVE: [&str; 5] = ["filter", "paper", "rules", "ideal", "oracle"];

/// A predictor's name as a chart's legend says it.
pub fn label_of(name: &str) -> &str {
    match name {
        "filter" => "adaptive filter (default)",
        "filter_lopo" => "adaptive filter, prior from the other people",
        "filter_pilot" => "adaptive filter, prior from the others and a pilot",
        "paper" => "the paper's filter",
        "rules" => "rule predictor",
        "frequency" => "relative frequencies",
        "frequency_by_turn" => "frequencies by whose turn",
        "ideal" => "ideal observer (knows the true model)",
        "oracle" => "the participant's own policy (unreachable)",
        other => other,
    }
}

struct Report<'a> {
    e: &'a Evaluated,
    overall: Vec<Score>,
    bootstrap: usize,
    seed: u64,
    slices: Option<Slices>,
    parts: Option<Parts>,
}

/// What learning each part of the person costs (`--known-parts`): the filter with that part
/// of each person's true parameters fixed and the rest learnt, between the filter (all
/// learnt) and `filter_known` (all fixed).
struct Parts {
    /// The log-loss of the filter and of `filter_known`, and the ideal observer's if it ran.
    learnt: f64,
    known: f64,
    ideal: Option<f64>,
    participants: Vec<u32>,
    /// Each part: its log-loss, and the nats it saves over the filter per participant.
    rows: Vec<(Part, f64, Vec<f64>)>,
}

impl Parts {
    fn new(r: &Report<'_>) -> Option<Parts> {
        let (f, k) = (r.index("filter")?, r.index("filter_known")?);
        let nats = |i: usize, id: u32| {
            let s = r.by(i, |m| m.participant == id);
            s.log_loss * s.n as f64
        };
        let participants = r.e.participants.clone();
        // The filter's nats per participant, once for every part.
        let learnt: Vec<f64> = participants.iter().map(|&id| nats(f, id)).collect();
        let rows: Vec<(Part, f64, Vec<f64>)> = Part::ALL
            .iter()
            .filter_map(|&part| {
                let i = r.index(part_predictor(part).0)?;
                let saved = participants
                    .iter()
                    .zip(&learnt)
                    .map(|(&id, l)| l - nats(i, id))
                    .collect();
                Some((part, r.overall[i].log_loss, saved))
            })
            .collect();
        (!rows.is_empty()).then(|| Parts {
            learnt: r.overall[f].log_loss,
            known: r.overall[k].log_loss,
            ideal: r.ideal().map(|i| i.log_loss),
            participants,
            rows,
        })
    }

    /// The share of the gap between the filter and `filter_known` that `log_loss` closes.
    fn closed(&self, log_loss: f64) -> f64 {
        (self.learnt - log_loss) / (self.learnt - self.known)
    }

    fn print(&self) {
        let vs = |x: f64| {
            self.ideal
                .map_or(String::new(), |i| format!(" ({:.3} × the ideal's)", x / i))
        };
        println!(
            "\nwhat learning each part of the person costs (that part of each participant's true parameters fixed, the rest learnt):\n  log-loss all learnt {:.3}{}, all fixed {:.3}{}",
            self.learnt,
            vs(self.learnt),
            self.known,
            vs(self.known)
        );
        print!(
            "  {:<8} {:<46} {:>8} {:>8} {:>7} ",
            "part", "parameters", "log-loss", "vs ideal", "closed"
        );
        for id in &self.participants {
            print!(" {:>5}", format!("p{id}"));
        }
        println!();
        for (part, log_loss, saved) in &self.rows {
            let ratio = self
                .ideal
                .map_or("-".to_string(), |i| format!("{:.3}", log_loss / i));
            print!(
                "  {:<8} {:<46} {log_loss:>8.3} {ratio:>8} {:>6.0}% ",
                part.name(),
                part.parameters(),
                100.0 * self.closed(*log_loss),
            );
            for v in saved {
                print!(" {v:>5.0}");
            }
            println!();
        }
        println!(
            "  (closed: the share of the gap between all learnt and all fixed that fixing this part alone closes — the parts\n   need not add up to it: fixing any part also leaves fewer to learn; p1 …: the nats it saves over the filter on each participant)"
        );
    }

    fn json(&self) -> serde_json::Value {
        json!({
            "filter_log_loss": self.learnt,
            "known_log_loss": self.known,
            "ideal_log_loss": self.ideal,
            "parts": self.rows.iter().map(|(part, log_loss, saved)| json!({
                "part": part.name(),
                "parameters": part.parameters(),
                "predictor": part_predictor(*part).0,
                "log_loss": log_loss,
                "vs_ideal": self.ideal.map(|i| log_loss / i),
                "gap_closed": self.closed(*log_loss),
                "nats_saved": self.participants.iter().zip(saved).map(|(id, v)| (id.to_string(), json!(v))).collect::<serde_json::Map<_, _>>(),
            })).collect::<Vec<_>>(),
        })
    }
}

/// Where the filter loses most: the slices with the most excess nats over a reference.
struct Slices {
    /// The predictors compared: the filter first, the reference last.
    names: Vec<&'static str>,
    /// (slice, actions, summed nats per predictor), most excess first, at most the N asked.
    rows: Vec<(Slice, usize, Vec<f64>)>,
    /// The filter's whole excess over the reference, in nats.
    excess: f64,
}

impl Slices {
    fn new(e: &Evaluated, top: usize) -> Option<Slices> {
        let reference = ["ideal", "rules"]
            .into_iter()
            .find(|n| e.predictors.iter().any(|p| p.name == *n))?;
        let compared: Vec<&Predictor> = [
            "filter",
            "filter_known",
            "filter_best_fixed",
            "filter_bayes_fixed",
            reference,
        ]
        .into_iter()
        .filter_map(|n| e.predictors.iter().find(|p| p.name == n))
        .collect();
        let names: Vec<&'static str> = compared.iter().map(|p| p.name).collect();
        let predictions: Vec<&[[f64; HumanAction::COUNT]]> =
            compared.iter().map(|p| p.predictions.as_slice()).collect();
        let last = names.len() - 1;
        let mut rows = slice_nats(&e.ms, &predictions, |_| true);
        let excess = rows.iter().map(|r| r.2[0] - r.2[last]).sum();
        rows.sort_by(|a, b| (b.2[0] - b.2[last]).total_cmp(&(a.2[0] - a.2[last])));
        rows.truncate(top);
        Some(Slices {
            names,
            rows,
            excess,
        })
    }

    fn print(&self) {
        let last = self.names.len() - 1;
        println!(
            "
where the filter loses most to the {} ({:.0} excess nats in all; mean nats per action):",
            self.names[last], self.excess
        );
        print!(
            "  {:<58} {:>5}",
            "previous → this action, who moved last", "n"
        );
        for name in &self.names {
            print!(" {name:>12}");
        }
        println!(" {:>8} {:>6}", "excess", "share");
        for (slice, n, nats) in &self.rows {
            print!("  {:<58} {n:>5}", slice.describe());
            for v in nats {
                print!(" {:>12.3}", v / *n as f64);
            }
            let excess = nats[0] - nats[last];
            println!(
                " {excess:>8.1} {:>5.1}%",
                100.0 * excess / self.excess.max(f64::MIN_POSITIVE)
            );
        }
    }

    fn json(&self) -> serde_json::Value {
        let last = self.names.len() - 1;
        json!({
            "reference": self.names[last],
            "excess_nats": self.excess,
            "rows": self.rows.iter().map(|(slice, n, nats)| json!({
                "slice": slice.describe(),
                "previous": slice.previous.map(|k| k.name()),
                "kind": slice.kind.name(),
                "last_mover": slice.last_mover.map(|a| format!("{a:?}").to_lowercase()),
                "n": n,
                "mean_nats": self.names.iter().zip(nats).map(|(name, v)| (name.to_string(), json!(v / *n as f64))).collect::<serde_json::Map<_, _>>(),
                "excess_nats": nats[0] - nats[last],
            })).collect::<Vec<_>>(),
        })
    }
}

impl<'a> Report<'a> {
    fn new(e: &'a Evaluated, bootstrap: usize, seed: u64, slices: Option<usize>) -> Self {
        let overall = e
            .predictors
            .iter()
            .map(|p| score(&e.ms, &p.predictions, |_| true, bootstrap, seed))
            .collect();
        let mut r = Report {
            e,
            overall,
            bootstrap,
            seed,
            slices: slices.and_then(|top| Slices::new(e, top)),
            parts: None,
        };
        r.parts = Parts::new(&r);
        r
    }

    /// A breakdown of one predictor (no intervals: the tables do not show them).
    fn by(&self, predictor: usize, include: impl Fn(&Moment) -> bool) -> Score {
        score(
            &self.e.ms,
            &self.e.predictors[predictor].predictions,
            include,
            0,
            self.seed,
        )
    }

    /// The same with bootstrap intervals (for the JSON).
    fn by_ci(&self, predictor: usize, include: impl Fn(&Moment) -> bool) -> Score {
        score(
            &self.e.ms,
            &self.e.predictors[predictor].predictions,
            include,
            self.bootstrap,
            self.seed,
        )
    }

    fn index(&self, name: &str) -> Option<usize> {
        self.e.predictors.iter().position(|p| p.name == name)
    }

    /// The ideal observer's overall score, if it ran.
    fn ideal(&self) -> Option<&Score> {
        self.index("ideal").map(|i| &self.overall[i])
    }

    /// Hit rate and likelihood of `name` over the whole session by blocks of episodes.
    fn curve(&self, name: &str) -> Option<Vec<(f64, f64, usize)>> {
        let p = self.e.all.iter().find(|p| p.name == name)?;
        Some(
            BLOCKS
                .iter()
                .map(|&(lo, hi)| {
                    let s = score(
                        &self.e.all_ms,
                        &p.predictions,
                        |m| (lo..hi).contains(&m.session_episode),
                        0,
                        1,
                    );
                    (s.hit_rate, s.likelihood, s.n)
                })
                .collect(),
        )
    }

    fn print(&self) {
        let e = self.e;
        println!(
            "{} over {} of {}{}",
            counted(e.ms.len() as u64, "prediction"),
            counted(e.episodes as u64, "episode"),
            counted(e.participants.len() as u64, "participant"),
            if e.skipped > 0 {
                format!(" ({} episodes skipped)", e.skipped)
            } else {
                String::new()
            }
        );
        let ideal = self.ideal();
        println!(
            "\n{:<20} {:>20} {:>20} {:>9} {:>14}  what",
            "predictor",
            "hit rate [95% CI]",
            "likelihood [95% CI]",
            "log-loss",
            if ideal.is_some() { "vs ideal" } else { "" }
        );
        for (p, s) in e.predictors.iter().zip(&self.overall) {
            let ci = |(lo, hi): (f64, f64)| {
                if lo.is_nan() {
                    "            ".to_string()
                } else {
                    format!("[{:>4.1}, {:>4.1}]", 100.0 * lo, 100.0 * hi)
                }
            };
            let ratio = ideal.map_or(String::new(), |i| {
                format!(
                    "{:.2} {:.2} {:.2}",
                    s.hit_rate / i.hit_rate,
                    s.likelihood / i.likelihood,
                    s.log_loss / i.log_loss
                )
            });
            println!(
                "{:<20} {:>6.1}% {} {:>6.1}% {} {:>9.3} {:>14}  {}",
                p.name,
                100.0 * s.hit_rate,
                ci(s.hit_rate_ci),
                100.0 * s.likelihood,
                ci(s.likelihood_ci),
                s.log_loss,
                ratio,
                p.what
            );
        }
        if let Some(i) = ideal {
            println!(
                "  (vs ideal: hit rate, likelihood and log-loss as ratios to the ideal observer's)"
            );
            if i.unexplained > 0 {
                println!(
                    "  (the ideal observer gave less than {:e} to {} of its {} actions: its model does not explain them, each costs it up to {:.1} nats, and the log-loss ratios flatter every predictor)",
                    aware_core::eval::UNEXPLAINED,
                    i.unexplained,
                    i.n,
                    -(1e-12f64).ln()
                );
            }
        }
        if e.ms.iter().any(|m| m.own_alpha_s.is_some_and(|a| a < 0.99)) {
            let unsure = |m: &Moment| m.own_alpha_s.is_some_and(|a| a < 0.99);
            println!(
                "\nwhere the participant itself was unsure of the state (its own alpha_s < 1, from the log):"
            );
            for (i, p) in e.predictors.iter().enumerate() {
                let s = self.by(i, unsure);
                println!(
                    "  {:<20} n = {:>4}  hit rate {:>5.1}%  likelihood {:>5.1}%",
                    p.name,
                    s.n,
                    100.0 * s.hit_rate,
                    100.0 * s.likelihood
                );
            }
        }
        println!("\nby action kind (hit rate / likelihood):");
        let kinds_of = ["filter", "paper", "ideal"];
        print!("  {:<16} {:>5}", "", "n");
        for name in kinds_of.iter().filter(|n| self.index(n).is_some()) {
            print!(" {:>16}", name);
        }
        println!();
        for kind in ActionKind::ALL {
            let n =
                e.ms.iter()
                    .filter(|m| ActionKind::of(m.actual) == kind)
                    .count();
            print!("  {:<16} {n:>5}", kind.name());
            for i in kinds_of.iter().filter_map(|n| self.index(n)) {
                let s = self.by(i, |m| ActionKind::of(m.actual) == kind);
                print!(
                    " {:>7.1}% /{:>5.1}%",
                    100.0 * s.hit_rate,
                    100.0 * s.likelihood
                );
            }
            println!();
        }
        println!("\ntask presses by where they were made (hit rate / likelihood / log-loss):");
        print!("  {:<16} {:>5}", "", "n");
        for name in kinds_of.iter().filter(|n| self.index(n).is_some()) {
            print!(" {:>23}", name);
        }
        println!();
        for at in PressAt::ALL {
            let n = e.ms.iter().filter(|m| m.press_at == Some(at)).count();
            print!("  {:<16} {n:>5}", at.name());
            for i in kinds_of.iter().filter_map(|n| self.index(n)) {
                let s = self.by(i, |m| m.press_at == Some(at));
                print!(
                    " {:>6.1}% /{:>5.1}% / {:>5.2}",
                    100.0 * s.hit_rate,
                    100.0 * s.likelihood,
                    s.log_loss
                );
            }
            println!();
        }
        println!(
            "\nlearning curve: hit rate / likelihood by episode of the session (habituation first):"
        );
        print!("  {:<20}", "episodes");
        for (lo, hi) in BLOCKS {
            print!(" {:>13}", format!("{lo}-{}", hi - 1));
        }
        println!();
        for name in CURVE {
            if let Some(c) = self.curve(name) {
                print!("  {name:<20}");
                for (h, l, n) in c {
                    if n == 0 {
                        print!(" {:>13}", "-");
                    } else {
                        print!(" {:>13}", format!("{:.1}/{:.1}", 100.0 * h, 100.0 * l));
                    }
                }
                println!();
            }
        }
        // In blocks of a few predictors, so that a line fits a terminal of 100 columns.
        const PER_BLOCK: usize = 4;
        println!("\nper participant (hit rate / likelihood):");
        for (b, block) in e.predictors.chunks(PER_BLOCK).enumerate() {
            if b > 0 {
                println!();
            }
            print!("  {:<6}", "id");
            for p in block {
                print!(" {:>20}", p.name);
            }
            println!();
            for &id in &e.participants {
                print!("  {id:<6}");
                for i in b * PER_BLOCK..b * PER_BLOCK + block.len() {
                    let s = self.by(i, |m| m.participant == id);
                    print!(
                        " {:>9.1}% /{:>6.1}%",
                        100.0 * s.hit_rate,
                        100.0 * s.likelihood
                    );
                }
                println!();
            }
        }
        let c = confusion(&e.ms, &e.predictors[0].predictions);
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
        if let Some(slices) = &self.slices {
            slices.print();
        }
        if let Some(parts) = &self.parts {
            parts.print();
        }
        if !e.learnt.is_empty() {
            Learnt::print(&e.learnt);
        }
    }

    fn json(&self, config: &FilterConfig) -> serde_json::Value {
        let e = self.e;
        let score_json = |s: &Score| {
            json!({
                "n": s.n, "hit_rate": s.hit_rate, "likelihood": s.likelihood, "log_loss": s.log_loss,
                "unexplained": s.unexplained,
                "hit_rate_ci95": [s.hit_rate_ci.0, s.hit_rate_ci.1],
                "likelihood_ci95": [s.likelihood_ci.0, s.likelihood_ci.1],
            })
        };
        let ideal = self.ideal();
        let predictors: serde_json::Map<String, serde_json::Value> = e
            .predictors
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let per_participant: serde_json::Map<String, serde_json::Value> = e
                    .participants
                    .iter()
                    .map(|&id| (id.to_string(), score_json(&self.by_ci(i, |m| m.participant == id))))
                    .collect();
                let per_kind: serde_json::Map<String, serde_json::Value> = ActionKind::ALL
                    .iter()
                    .map(|&k| {
                        (
                            k.name().replace(' ', "_"),
                            score_json(&self.by_ci(i, |m| ActionKind::of(m.actual) == k)),
                        )
                    })
                    .collect();
                let per_press: serde_json::Map<String, serde_json::Value> = PressAt::ALL
                    .iter()
                    .map(|&at| {
                        (
                            at.key().to_string(),
                            score_json(&self.by_ci(i, |m| m.press_at == Some(at))),
                        )
                    })
                    .collect();
                let unsure = self.by(i, |m| m.own_alpha_s.is_some_and(|a| a < 0.99));
                let s = &self.overall[i];
                let curve = self.curve(p.name).map(|c| {
                    c.iter()
                        .zip(BLOCKS)
                        .map(|(&(h, l, n), (lo, hi))| {
                            let (h, l) = if n > 0 { (Some(h), Some(l)) } else { (None, None) };
                            json!({"episodes": [lo, hi - 1], "n": n, "hit_rate": h, "likelihood": l})
                        })
                        .collect::<Vec<_>>()
                });
                (
                    p.name.to_string(),
                    json!({
                        "what": p.what,
                        "overall": score_json(s),
                        "vs_ideal": ideal.map(|i| json!({
                            "hit_rate": s.hit_rate / i.hit_rate,
                            "likelihood": s.likelihood / i.likelihood,
                            "log_loss": s.log_loss / i.log_loss,
                        })),
                        "learning_curve": curve,
                        "participant_unsure_of_state": score_json(&unsure),
                        "per_participant": per_participant,
                        "per_kind": per_kind,
                        "per_press": per_press,
                    }),
                )
            })
            .collect();
        let kinds: Vec<&str> = ActionKind::ALL.iter().map(|k| k.name()).collect();
        let mut out = json!({
            "session": e.name,
            "predictions": e.ms.len(),
            "episodes": e.episodes,
            "skipped_episodes": e.skipped,
            "participants": e.participants,
            "filter_config": config,
            "predictors": predictors,
            "confusion": { "kinds": kinds, "rows_actual_columns_predicted": confusion(&e.ms, &e.predictors[0].predictions) },
            "paper_real_people": PAPER.iter().map(|(k, v)| json!({"figure": k, "value": v})).collect::<Vec<_>>(),
            "bootstrap": { "resamples": self.bootstrap, "unit": "episode", "seed": self.seed },
        });
        if let Some(slices) = &self.slices {
            out["slices"] = slices.json();
        }
        if let Some(parts) = &self.parts {
            out["known_parts"] = parts.json();
        }
        if !e.learnt.is_empty() {
            out["learnt"] = Learnt::json(&e.learnt);
        }
        out
    }
}

/// The learning curve as a chart: hit rate and likelihood by episode of the session, one
/// line per predictor, a panel pair per population.
fn draw_curve(evaluated: &[Evaluated], path: &Path) -> Result<()> {
    let mut panels = Vec::new();
    for e in evaluated {
        let episodes = e
            .all_ms
            .iter()
            .map(|m| m.session_episode)
            .max()
            .unwrap_or(0);
        for (metric, label) in [
            (true, "hit rate"),
            (false, "likelihood of the actual action"),
        ] {
            let series = CURVE
                .iter()
                .enumerate()
                .filter_map(|(k, name)| {
                    let p = e.all.iter().find(|p| p.name == *name)?;
                    let (points, bands) = (0..=episodes)
                        .filter_map(|ep| {
                            let s = score(
                                &e.all_ms,
                                &p.predictions,
                                |m| m.session_episode == ep,
                                200,
                                1,
                            );
                            let (value, ci) = if metric {
                                (s.hit_rate, s.hit_rate_ci)
                            } else {
                                (s.likelihood, s.likelihood_ci)
                            };
                            (s.n > 0).then_some(((f64::from(ep), value), ci))
                        })
                        .unzip();
                    // Intervals on the filter only: five sets of bars would hide the lines.
                    let bands = if *name == "filter" { bands } else { Vec::new() };
                    Some(
                        Series::line(label_of(name), points, PALETTE[k])
                            .dashed(*name == "oracle" || *name == "ideal")
                            .with_bands(bands),
                    )
                })
                .collect();
            panels.push(Panel {
                title: format!("{label}: {}", e.name),
                x_label: "episode of the session (0-4 habituation)".into(),
                y_label: label.into(),
                y: YAxis::Rate,
                log_x: false,
                series,
            });
        }
    }
    let rows = panels.len().div_ceil(2).max(1) as u32;
    let svg = line_grid(
        "does the filter learn the person? by episode of the session (bars: the adaptive filter's 95% interval)",
        &panels,
        2,
        1400,
        40 + 420 * rows,
    )?;
    write_svg_and_png(&svg, path)
}
