//! The experiment as the paper defines it, shared by the live processes and the offline
//! simulation: the session settings (episodes, rules, motion, task generator, robot policy),
//! the participants, the seeds of every random stream, and the tasks of a session.
//!
//! Seeds: the task of episode `k` depends only on the session seed and `k`, so every
//! participant of a run meets the same tasks; each participant and each robot draw from their
//! own stream derived from the seed and the participant id.

use crate::associative::LinkParams;
use crate::chunked::ChunkParams;
use crate::generate::{GenerateError, TaskGenConfig, generate_task};
use crate::habitual::HabitParams;
use crate::participant::ParticipantParams;
use crate::people::PersonParams;
use crate::rehearsal::RehearsalParams;
use crate::robot::RobotPolicy;
use crate::rules::{MotionModel, RulesConfig};
use crate::spatial::SpatialParams;
use crate::task::TaskGraph;

/// Everything about a simulated session but the participants.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SessionConfig {
    /// Episodes before the recorded ones, to learn the game (paper: 5).
    pub habituation_episodes: usize,
    /// Recorded episodes (paper: 20).
    pub episodes: usize,
    /// Pause between episodes.
    pub episode_gap_ms: u64,
    /// An episode still running after this long is cut off (and marked so).
    pub max_episode_ms: u64,
    pub task: TaskGenConfig,
    pub rules: RulesConfig,
    pub motion: MotionModel,
    pub robot: RobotPolicy,
}

impl Default for SessionConfig {
    fn default() -> Self {
        SessionConfig {
            habituation_episodes: 5,
            episodes: 20,
            episode_gap_ms: 2_000,
            max_episode_ms: 180_000,
            task: TaskGenConfig::default(),
            rules: RulesConfig::default(),
            motion: MotionModel::default(),
            robot: RobotPolicy::default(),
        }
    }
}

/// A whole experiment: the session settings, how many participants (the first of the default
/// population, repeated if more), and the seed.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExperimentConfig {
    pub seed: u64,
    pub participants: u32,
    /// Which simulated participant model the population follows.
    pub model: PopulationModel,
    pub session: SessionConfig,
}

/// The simulated participant models a population can be drawn from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PopulationModel {
    /// [`default_population`]: nine fixed people of the memory-limited model.
    #[default]
    MemoryLimited,
    /// People of the habitual model, their styles in a fixed rotation and their numbers
    /// drawn anew for every seed ([`HabitParams::drawn`]).
    Habitual,
    /// People of the chunked model, written after the filter was tuned on the other two (a
    /// population nobody tuned on), its styles in a fixed rotation and its numbers drawn
    /// anew for every seed ([`ChunkParams::drawn`]).
    Chunked,
    /// People of the spatial model, written blind to the filter (a population nobody tuned
    /// on), its presets in a fixed rotation and its numbers drawn anew for every seed
    /// ([`SpatialParams::drawn`]).
    Spatial,
    /// People of the rehearsal model, written blind to the filter (a population nobody
    /// tuned on), its presets in a fixed rotation and its numbers drawn anew for every seed
    /// ([`RehearsalParams::drawn`]).
    Rehearsal,
    /// People of the associative model, written blind to the filter (a population nobody
    /// tuned on), its presets in a fixed rotation and its numbers drawn anew for every seed
    /// ([`LinkParams::drawn`]).
    Associative,
}

impl PopulationModel {
    pub fn name(self) -> &'static str {
        match self {
            PopulationModel::MemoryLimited => "memory_limited",
            PopulationModel::Habitual => "habitual",
            PopulationModel::Chunked => "chunked",
            PopulationModel::Spatial => "spatial",
            PopulationModel::Rehearsal => "rehearsal",
            PopulationModel::Associative => "associative",
        }
    }

    pub fn from_name(name: &str) -> Option<PopulationModel> {
        match name {
            "memory_limited" => Some(PopulationModel::MemoryLimited),
            "habitual" => Some(PopulationModel::Habitual),
            "chunked" => Some(PopulationModel::Chunked),
            "spatial" => Some(PopulationModel::Spatial),
            "rehearsal" => Some(PopulationModel::Rehearsal),
            "associative" => Some(PopulationModel::Associative),
            _ => None,
        }
    }
}

/// `n` people of `model` for a run with `seed`: the default nine (repeated with new ids if
/// more are asked for), or habitual people drawn from the seed.
pub fn population(model: PopulationModel, n: u32, seed: u64) -> Vec<ParticipantSpec> {
    match model {
        PopulationModel::MemoryLimited => {
            let base = default_population();
            (0..n as usize)
                .map(|i| ParticipantSpec {
                    id: i as u32 + 1,
                    params: base[i % base.len()].params.clone(),
                })
                .collect()
        }
        PopulationModel::Habitual => drawn_people(n, seed, TAG_PEOPLE, |i, s| {
            PersonParams::Habitual(HabitParams::drawn(i, s))
        }),
        PopulationModel::Chunked => drawn_people(n, seed, TAG_CHUNKED, |i, s| {
            PersonParams::Chunked(ChunkParams::drawn(i, s))
        }),
        PopulationModel::Spatial => drawn_people(n, seed, TAG_SPATIAL, |i, s| {
            PersonParams::Spatial(SpatialParams::drawn(i, s))
        }),
        PopulationModel::Rehearsal => drawn_people(n, seed, TAG_REHEARSAL, |i, s| {
            PersonParams::Rehearsal(RehearsalParams::drawn(i, s))
        }),
        PopulationModel::Associative => drawn_people(n, seed, TAG_ASSOCIATIVE, |i, s| {
            PersonParams::Associative(LinkParams::drawn(i, s))
        }),
    }
}

/// `n` people, the `i`-th drawn by `draw` from its own seed (derived from `seed` and `tag`).
fn drawn_people(
    n: u32,
    seed: u64,
    tag: u64,
    draw: impl Fn(usize, u64) -> PersonParams,
) -> Vec<ParticipantSpec> {
    (0..n as usize)
        .map(|i| ParticipantSpec {
            id: i as u32 + 1,
            params: draw(i, derive_seed(seed, tag, i as u64, 0)),
        })
        .collect()
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        ExperimentConfig {
            seed: 1,
            participants: 9,
            model: PopulationModel::MemoryLimited,
            session: SessionConfig::default(),
        }
    }
}

impl ExperimentConfig {
    /// The participants of the experiment.
    pub fn population(&self) -> Vec<ParticipantSpec> {
        population(self.model, self.participants, self.seed)
    }
}

/// One simulated person.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticipantSpec {
    pub id: u32,
    pub params: PersonParams,
}

/// The default population of 9: participants 2-4 rely on state gathering and 5 partly does
/// (as the paper observed), 1 and 6-7 plan with task gathering, 8-9 are hurried. Each gets
/// small individual differences so that no two are alike.
pub fn default_population() -> Vec<ParticipantSpec> {
    let base = [
        ParticipantParams::planner(),
        ParticipantParams::state_checker(),
        ParticipantParams::state_checker(),
        ParticipantParams::state_checker(),
        mixed(),
        ParticipantParams::planner(),
        ParticipantParams::planner(),
        ParticipantParams::hurried(),
        ParticipantParams::hurried(),
    ];
    // Individual differences: memory and speed, spread symmetrically around the type.
    let spread = [1.0, 0.9, 1.1, 1.0, 1.0, 1.15, 0.85, 1.0, 1.1];
    base.into_iter()
        .zip(spread)
        .enumerate()
        .map(|(i, (mut params, f))| {
            params.memory_half_life_s *= f;
            params.act_rt.median_ms /= f;
            ParticipantSpec {
                id: i as u32 + 1,
                params: PersonParams::MemoryLimited(params),
            }
        })
        .collect()
}

/// `n` people of the memory-limited model drawn anew from `seed`, each around the default
/// nine's `i`-th (repeated in turn): its costs, values, rationality, lapses, memory and
/// learning varied so that no seed's people are the nine the filter is tuned on — held-out
/// people for `aware simulate --draw`. The same seed gives the same people.
pub fn drawn_population(n: u32, seed: u64) -> Vec<ParticipantSpec> {
    use rand::{Rng, SeedableRng};
    let base = default_population();
    (0..n as usize)
        .map(|i| {
            let PersonParams::MemoryLimited(mut p) = base[i % base.len()].params.clone() else {
                unreachable!("the default population is memory-limited")
            };
            let mut rng =
                rand_chacha::ChaCha8Rng::seed_from_u64(derive_seed(seed, TAG_DRAWN, i as u64, 0));
            // x times a factor between lo and hi, even on a log scale.
            let mut scale = |x: f64, lo: f64, hi: f64| {
                x * (lo.ln() + (hi.ln() - lo.ln()) * rng.random::<f64>()).exp()
            };
            p.cost_task = scale(p.cost_task, 0.5, 2.0);
            p.cost_state = scale(p.cost_state, 0.5, 2.0);
            p.cost_robot = scale(p.cost_robot, 0.5, 2.0);
            p.plan_value = scale(p.plan_value, 0.7, 1.4);
            p.track_value = scale(p.track_value, 0.7, 1.4);
            p.state_value = scale(p.state_value, 0.7, 1.4);
            p.beta = scale(p.beta, 0.5, 1.5);
            p.lapse_p = scale(p.lapse_p, 0.5, 3.0).min(0.1);
            p.confuse_p = scale(p.confuse_p, 0.25, 2.0).min(0.12);
            p.memory_half_life_s = scale(p.memory_half_life_s, 0.5, 2.5);
            p.preview_encode_p = scale(p.preview_encode_p, 0.7, 1.4).min(0.95);
            p.task_encode_p = scale(p.task_encode_p, 0.8, 1.2).min(1.0);
            let shift = rng.random_range(0..3usize); // one less, the same, one more
            p.n_mem = (p.n_mem + shift).saturating_sub(1).clamp(3, 6);
            ParticipantSpec {
                id: i as u32 + 1,
                params: PersonParams::MemoryLimited(p),
            }
        })
        .collect()
}

/// Half planner, half state checker (the paper's participant 5).
fn mixed() -> ParticipantParams {
    let p = ParticipantParams::planner();
    let s = ParticipantParams::state_checker();
    ParticipantParams {
        strategy: crate::participant::Strategy::Mixed,
        cost_task: (p.cost_task + s.cost_task) / 2.0,
        cost_state: (p.cost_state + s.cost_state) / 2.0,
        cost_robot: (p.cost_robot + s.cost_robot) / 2.0,
        plan_value: (p.plan_value + s.plan_value) / 2.0,
        track_value: (p.track_value + s.track_value) / 2.0,
        ..p
    }
}

/// A task of the session could not be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("episode {episode}: {source}")]
pub struct SessionTaskError {
    pub episode: usize,
    #[source]
    pub source: GenerateError,
}

/// A seed for stream `tag` of `(a, b)`, by SplitMix64 mixing (identical on every machine).
pub fn derive_seed(seed: u64, tag: u64, a: u64, b: u64) -> u64 {
    let mut z = seed;
    for x in [tag, a, b] {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15).wrapping_add(x);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
    }
    z
}

const TAG_TASK: u64 = 1;
const TAG_PARTICIPANT: u64 = 2;
const TAG_ROBOT: u64 = 3;
const TAG_PEOPLE: u64 = 4;
const TAG_DRAWN: u64 = 5;
const TAG_CHUNKED: u64 = 6;
const TAG_SPATIAL: u64 = 7;
const TAG_REHEARSAL: u64 = 8;
const TAG_ASSOCIATIVE: u64 = 9;

/// The seed of the task of episode `episode` in a run with `seed`.
pub fn task_seed(seed: u64, episode: usize) -> u64 {
    derive_seed(seed, TAG_TASK, episode as u64, 0)
}
/// The seed of participant `id`'s own stream in a run with `seed`.
pub fn participant_seed(seed: u64, id: u32) -> u64 {
    derive_seed(seed, TAG_PARTICIPANT, u64::from(id), 0)
}

/// The seed of the robot's stream for participant `id`'s session in a run with `seed`.
pub fn robot_seed(seed: u64, id: u32) -> u64 {
    derive_seed(seed, TAG_ROBOT, u64::from(id), 0)
}

/// The tasks of a session: one per episode, habituation first.
pub fn session_tasks(
    config: &SessionConfig,
    seed: u64,
) -> Result<Vec<(u64, TaskGraph)>, SessionTaskError> {
    (0..config.habituation_episodes + config.episodes)
        .map(|k| {
            let s = task_seed(seed, k);
            generate_task(s, &config.task)
                .map(|t| (s, t))
                .map_err(|source| SessionTaskError { episode: k, source })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_are_mixed_and_stable() {
        assert_eq!(derive_seed(1, 1, 0, 0), derive_seed(1, 1, 0, 0));
        assert_ne!(derive_seed(1, 1, 0, 0), derive_seed(1, 1, 1, 0));
        assert_ne!(derive_seed(1, 1, 0, 0), derive_seed(2, 1, 0, 0));
    }

    #[test]
    fn drawn_people_are_the_seeds_own_around_the_nine_and_in_range() {
        let params = |seed: u64| -> Vec<ParticipantParams> {
            drawn_population(18, seed)
                .into_iter()
                .map(|p| match p.params {
                    PersonParams::MemoryLimited(p) => p,
                    other => panic!("{other:?}"),
                })
                .collect()
        };
        let a = params(7);
        assert_eq!(a, params(7), "the same seed, the same people");
        let b = params(8);
        let base = default_population();
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            assert_ne!(x, y, "person {i}: each seed its own");
            let PersonParams::MemoryLimited(nine) = &base[i % 9].params else {
                unreachable!()
            };
            assert_ne!(x, nine, "person {i} is not one of the nine");
            assert_eq!(x.strategy, nine.strategy);
            assert!((3..=6).contains(&x.n_mem), "{}", x.n_mem);
            assert!(x.n_mem.abs_diff(nine.n_mem) <= 1);
            let ratio = x.cost_task / nine.cost_task;
            assert!((0.5..=2.0).contains(&ratio), "{ratio}");
            assert!(x.lapse_p <= 0.1 && x.confuse_p <= 0.12 && x.task_encode_p <= 1.0);
            assert!(x.preview_encode_p <= 0.95 && x.beta > 0.0);
        }
        // Repeated in turn: the tenth is drawn around the first, not the same as it.
        assert_eq!(a[9].strategy, a[0].strategy);
        assert_ne!(a[9], a[0]);
        // Spread: the costs of the 18 are not all on one side of the nine's.
        let above = a
            .iter()
            .enumerate()
            .filter(|(i, x)| {
                let PersonParams::MemoryLimited(nine) = &base[i % 9].params else {
                    unreachable!()
                };
                x.cost_state > nine.cost_state
            })
            .count();
        assert!((3..=15).contains(&above), "{above} of 18 above");
    }
}
