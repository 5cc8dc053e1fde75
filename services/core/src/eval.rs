//! Offline evaluation of action prediction (paper III.D): every human action of a set of
//! episodes (each press, mistakes included, and each gathering start) is predicted from the
//! events before it, and predictors are scored by hit rate (argmax = actual), mean likelihood
//! (probability given to the actual action) and log-loss, with bootstrap confidence intervals
//! that resample whole episodes.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::belief::{BeliefFilter, FilterConfig};
use crate::rules::{Event, GatherKind, HumanAction};
use crate::sim::EpisodeRecord;
use crate::task::Actor;

/// The kind of a human action, as the paper breaks results down.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ActionKind {
    TaskPress,
    GatherTask,
    GatherState,
    GatherRobot,
}

impl ActionKind {
    pub const ALL: [ActionKind; 4] = [
        ActionKind::TaskPress,
        ActionKind::GatherTask,
        ActionKind::GatherState,
        ActionKind::GatherRobot,
    ];

    pub fn of(a: HumanAction) -> ActionKind {
        match a {
            HumanAction::Press(_) => ActionKind::TaskPress,
            HumanAction::Gather(GatherKind::Task) => ActionKind::GatherTask,
            HumanAction::Gather(GatherKind::State) => ActionKind::GatherState,
            HumanAction::Gather(GatherKind::Robot) => ActionKind::GatherRobot,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            ActionKind::TaskPress => "task press",
            ActionKind::GatherTask => "task gathering",
            ActionKind::GatherState => "state gathering",
            ActionKind::GatherRobot => "robot gathering",
        }
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

/// One human action and what the evaluated predictors said just before it.
#[derive(Debug, Clone, PartialEq)]
pub struct Moment {
    pub participant: u32,
    /// Index of the episode in the evaluated set (for the bootstrap).
    pub episode: usize,
    pub t_ns: u64,
    pub actual: HumanAction,
    /// Whose turn it truly was.
    pub turn: Option<Actor>,
    /// The participant's own policy, where the log has it.
    pub oracle: Option<[f64; HumanAction::COUNT]>,
    /// The participant's own α_s (certainty about the state), where the log has it.
    pub own_alpha_s: Option<f64>,
}

/// Runs `config`'s filter over `episodes` and returns, for every human action, the filter's
/// prediction just before it.
pub fn filter_predictions(
    episodes: &[EpisodeRecord],
    config: &FilterConfig,
) -> Vec<[f64; HumanAction::COUNT]> {
    let mut filter = BeliefFilter::new(config.clone());
    let mut out = Vec::new();
    for ep in episodes {
        filter.start_episode(&ep.task);
        for e in &ep.events {
            if action_of(&e.event).is_some() {
                out.push(filter.predict());
            }
            filter.update(e.t_ns, &e.event);
        }
    }
    out
}

/// The human action an event is, if it is one.
pub fn action_of(event: &Event) -> Option<HumanAction> {
    match *event {
        Event::HumanPress { colour } => Some(HumanAction::Press(colour)),
        Event::GatherStart { kind } => Some(HumanAction::Gather(kind)),
        _ => None,
    }
}

/// Every human action of `episodes`, in order, with its context.
pub fn moments(episodes: &[EpisodeRecord]) -> Vec<Moment> {
    let mut out = Vec::new();
    for (i, ep) in episodes.iter().enumerate() {
        let mut state = ep.task.start();
        for e in &ep.events {
            if let Some(actual) = action_of(&e.event) {
                out.push(Moment {
                    participant: ep.participant,
                    episode: i,
                    t_ns: e.t_ns,
                    actual,
                    turn: ep.task.actor_at(state),
                    oracle: e.decision.as_ref().map(|d| d.policy),
                    own_alpha_s: e
                        .decision
                        .as_ref()
                        .filter(|d| !d.belief.states.is_empty())
                        .map(|d| d.belief.alpha_s),
                });
            }
            if let Event::Transition { to, .. } = e.event {
                state = to;
            }
        }
    }
    out
}

/// Frequency baselines fitted on the evaluated actions themselves (as the paper's are).
pub fn frequency_predictions(moments: &[Moment], by_turn: bool) -> Vec<[f64; HumanAction::COUNT]> {
    let slot = |m: &Moment| -> usize {
        if !by_turn {
            0
        } else {
            match m.turn {
                Some(Actor::Human) => 0,
                Some(Actor::Robot) => 1,
                None => 2,
            }
        }
    };
    let mut counts = [[0.0f64; HumanAction::COUNT]; 3];
    for m in moments {
        counts[slot(m)][m.actual.index()] += 1.0;
    }
    for row in counts.iter_mut() {
        let total: f64 = row.iter().sum();
        if total > 0.0 {
            for v in row.iter_mut() {
                *v /= total;
            }
        }
    }
    moments.iter().map(|m| counts[slot(m)]).collect()
}

/// Hit rate, likelihood and log-loss of one predictor over some moments.
#[derive(Debug, Clone, PartialEq)]
pub struct Score {
    pub n: usize,
    pub hit_rate: f64,
    pub likelihood: f64,
    /// Mean −ln p(actual), with p floored at 1e-12.
    pub log_loss: f64,
    /// Bootstrap 95% intervals (resampling episodes).
    pub hit_rate_ci: (f64, f64),
    pub likelihood_ci: (f64, f64),
}

/// The index of the largest probability (the first on ties).
pub fn argmax(p: &[f64; HumanAction::COUNT]) -> usize {
    let mut best = 0;
    for i in 1..p.len() {
        if p[i] > p[best] {
            best = i;
        }
    }
    best
}

/// Scores `predictions` (aligned with `moments`) on the moments `include` keeps.
pub fn score(
    moments: &[Moment],
    predictions: &[[f64; HumanAction::COUNT]],
    include: impl Fn(&Moment) -> bool,
    bootstrap: usize,
    seed: u64,
) -> Score {
    // Per episode sums, for the bootstrap.
    let episodes = moments.iter().map(|m| m.episode + 1).max().unwrap_or(0);
    let mut hits = vec![0.0; episodes];
    let mut lik = vec![0.0; episodes];
    let mut count = vec![0.0; episodes];
    let (mut h, mut l, mut ll, mut n) = (0.0, 0.0, 0.0, 0usize);
    for (m, p) in moments.iter().zip(predictions) {
        if !include(m) {
            continue;
        }
        let a = m.actual.index();
        let hit = f64::from(u8::from(argmax(p) == a));
        h += hit;
        l += p[a];
        ll -= p[a].max(1e-12).ln();
        n += 1;
        hits[m.episode] += hit;
        lik[m.episode] += p[a];
        count[m.episode] += 1.0;
    }
    let used: Vec<usize> = (0..episodes).filter(|&i| count[i] > 0.0).collect();
    let (hit_rate_ci, likelihood_ci) = bootstrap_ci(&used, &hits, &lik, &count, bootstrap, seed);
    let nf = n.max(1) as f64;
    Score {
        n,
        hit_rate: h / nf,
        likelihood: l / nf,
        log_loss: ll / nf,
        hit_rate_ci,
        likelihood_ci,
    }
}

fn bootstrap_ci(
    used: &[usize],
    hits: &[f64],
    lik: &[f64],
    count: &[f64],
    reps: usize,
    seed: u64,
) -> ((f64, f64), (f64, f64)) {
    if used.is_empty() || reps == 0 {
        return ((f64::NAN, f64::NAN), (f64::NAN, f64::NAN));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut hr = Vec::with_capacity(reps);
    let mut lr = Vec::with_capacity(reps);
    for _ in 0..reps {
        let (mut h, mut l, mut c) = (0.0, 0.0, 0.0);
        for _ in 0..used.len() {
            let i = used[rng.random_range(0..used.len())];
            h += hits[i];
            l += lik[i];
            c += count[i];
        }
        hr.push(h / c);
        lr.push(l / c);
    }
    (percentiles(&mut hr), percentiles(&mut lr))
}

/// The mean of `values` with an episode-bootstrap 95 % interval (`reps` resamples).
pub fn mean_ci(values: &[f64], reps: usize, seed: u64) -> (f64, (f64, f64)) {
    if values.is_empty() {
        return (f64::NAN, (f64::NAN, f64::NAN));
    }
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    if reps == 0 {
        return (mean, (f64::NAN, f64::NAN));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut means: Vec<f64> = (0..reps)
        .map(|_| {
            (0..values.len())
                .map(|_| values[rng.random_range(0..values.len())])
                .sum::<f64>()
                / values.len() as f64
        })
        .collect();
    (mean, percentiles(&mut means))
}

/// Accuracy (p ≥ 0.5 against the truth), Brier score, and the area under the ROC curve
/// (the probability that a true case scores above a false one, ties half; NaN when only one
/// class occurs) of probabilistic predictions.
pub fn binary_scores(pairs: &[(f64, bool)]) -> (f64, f64, f64) {
    if pairs.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let n = pairs.len() as f64;
    let accuracy = pairs.iter().filter(|(p, t)| (*p >= 0.5) == *t).count() as f64 / n;
    let brier = pairs
        .iter()
        .map(|(p, t)| (p - f64::from(u8::from(*t))).powi(2))
        .sum::<f64>()
        / n;
    // Mann–Whitney: average ranks, ties shared.
    let mut sorted: Vec<(f64, bool)> = pairs.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut rank_sum_true = 0.0;
    let mut i = 0;
    while i < sorted.len() {
        let mut j = i;
        while j < sorted.len() && sorted[j].0 == sorted[i].0 {
            j += 1;
        }
        let rank = (i + j + 1) as f64 / 2.0; // ranks i+1 ..= j, averaged
        rank_sum_true += rank * sorted[i..j].iter().filter(|x| x.1).count() as f64;
        i = j;
    }
    let positives = pairs.iter().filter(|x| x.1).count() as f64;
    let negatives = n - positives;
    let auroc = if positives == 0.0 || negatives == 0.0 {
        f64::NAN
    } else {
        (rank_sum_true - positives * (positives + 1.0) / 2.0) / (positives * negatives)
    };
    (accuracy, brier, auroc)
}

fn percentiles(v: &mut [f64]) -> (f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.025), at(0.975))
}

/// Counts of (actual kind, predicted kind) of the argmax prediction.
pub fn confusion(moments: &[Moment], predictions: &[[f64; HumanAction::COUNT]]) -> [[usize; 4]; 4] {
    let mut m = [[0usize; 4]; 4];
    for (moment, p) in moments.iter().zip(predictions) {
        let predicted =
            HumanAction::from_index(argmax(p)).map_or(ActionKind::TaskPress, ActionKind::of);
        m[ActionKind::of(moment.actual).index()][predicted.index()] += 1;
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{SessionConfig, default_population, simulate};

    #[test]
    fn a_perfect_predictor_scores_one_and_a_uniform_one_a_twelfth() {
        let config = SessionConfig {
            habituation_episodes: 0,
            episodes: 3,
            ..Default::default()
        };
        let eps = simulate(&default_population()[..2], &config, 3).unwrap();
        let ms = moments(&eps);
        assert!(!ms.is_empty());
        let perfect: Vec<_> = ms
            .iter()
            .map(|m| {
                let mut p = [0.0; 12];
                p[m.actual.index()] = 1.0;
                p
            })
            .collect();
        let s = score(&ms, &perfect, |_| true, 200, 1);
        assert_eq!((s.hit_rate, s.likelihood, s.n), (1.0, 1.0, ms.len()));
        assert_eq!(s.hit_rate_ci, (1.0, 1.0));
        let uniform = vec![[1.0 / 12.0; 12]; ms.len()];
        let s = score(&ms, &uniform, |_| true, 200, 1);
        assert!((s.likelihood - 1.0 / 12.0).abs() < 1e-12);
        assert!((s.log_loss - 12f64.ln()).abs() < 1e-9);
        let c = confusion(&ms, &perfect);
        let diagonal: usize = (0..4).map(|i| c[i][i]).sum();
        assert_eq!(diagonal, ms.len());
    }

    #[test]
    fn the_frequency_baseline_predicts_the_most_frequent_action() {
        let config = SessionConfig {
            habituation_episodes: 0,
            episodes: 4,
            ..Default::default()
        };
        let eps = simulate(&default_population(), &config, 2).unwrap();
        let ms = moments(&eps);
        let f = frequency_predictions(&ms, false);
        let mut counts = [0usize; 12];
        for m in &ms {
            counts[m.actual.index()] += 1;
        }
        let top = (0..12)
            .max_by_key(|&i| (counts[i], std::cmp::Reverse(i)))
            .unwrap();
        let s = score(&ms, &f, |_| true, 0, 1);
        assert!((s.hit_rate - counts[top] as f64 / ms.len() as f64).abs() < 1e-12);
    }

    #[test]
    fn binary_scores_by_hand() {
        // Perfectly ranked: AUROC 1; one of four on the wrong side of 0.5.
        let pairs = [(0.9, true), (0.6, true), (0.55, false), (0.1, false)];
        let (acc, brier, auc) = binary_scores(&pairs);
        assert!((acc - 0.75).abs() < 1e-12);
        let b = (0.01 + 0.16 + 0.3025 + 0.01) / 4.0;
        assert!((brier - b).abs() < 1e-12);
        assert!((auc - 1.0).abs() < 1e-12);
        // All tied: chance.
        let (_, _, auc) = binary_scores(&[(0.5, true), (0.5, false)]);
        assert!((auc - 0.5).abs() < 1e-12);
        assert!(binary_scores(&[(0.3, true)]).2.is_nan());
        let (m, (lo, hi)) = mean_ci(&[1.0, 2.0, 3.0, 4.0], 500, 1);
        assert!((m - 2.5).abs() < 1e-12 && lo < m && m < hi && lo >= 1.0 && hi <= 4.0);
    }
}
