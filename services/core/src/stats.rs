//! Small statistics shared by the model, the evaluation and the tools: the argmax of a
//! distribution, the softmax, quantiles of samples, and bootstrap intervals. Deterministic:
//! every resampling draws from a seeded stream.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The index of the largest value (the first on ties; 0 for an empty slice).
pub fn argmax(p: &[f64]) -> usize {
    let mut best = 0;
    for i in 1..p.len() {
        if p[i] > p[best] {
            best = i;
        }
    }
    best
}

/// `p_i ∝ exp(beta · u_i)`, computed stably. A non-finite utility (−∞: not an option) gets
/// probability 0; if no utility is finite, every probability is 0.
pub fn softmax<const N: usize>(utility: &[f64; N], beta: f64) -> [f64; N] {
    let max = utility
        .iter()
        .copied()
        .filter(|u| u.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    let mut out = [0.0; N];
    if !max.is_finite() {
        return out;
    }
    let mut total = 0.0;
    for (o, &u) in out.iter_mut().zip(utility.iter()) {
        *o = if u.is_finite() {
            (beta * (u - max)).exp()
        } else {
            0.0
        };
        total += *o;
    }
    for o in out.iter_mut() {
        *o /= total;
    }
    out
}

/// The `q`-quantile of samples sorted ascending (nearest rank; NaN when there are none).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        n => sorted[((n - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize],
    }
}

/// `v` sorted ascending (NaNs last).
pub fn sorted(v: &[f64]) -> Vec<f64> {
    let mut v = v.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    v
}

/// The 2.5 % and 97.5 % quantiles of `v` (sorted in place): a 95 % interval.
pub fn interval95(v: &mut [f64]) -> (f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    (quantile(v, 0.025), quantile(v, 0.975))
}

/// The mean of `values` with a bootstrap 95 % interval (`reps` resamples of the values).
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
    (mean, interval95(&mut means))
}

/// Bootstrap 95 % intervals of ratios of sums over groups: each group (an episode, a
/// participant) has its sums `num[k][g]` for every numerator `k` and its count `den[g]`; the
/// groups in `used` are resampled `reps` times and each ratio Σ num / Σ den recomputed.
pub fn grouped_ratio_ci<const K: usize>(
    used: &[usize],
    num: [&[f64]; K],
    den: &[f64],
    reps: usize,
    seed: u64,
) -> [(f64, f64); K] {
    if used.is_empty() || reps == 0 {
        return [(f64::NAN, f64::NAN); K];
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut draws: [Vec<f64>; K] = std::array::from_fn(|_| Vec::with_capacity(reps));
    for _ in 0..reps {
        let mut sums = [0.0; K];
        let mut count = 0.0;
        for _ in 0..used.len() {
            let g = used[rng.random_range(0..used.len())];
            for (s, n) in sums.iter_mut().zip(num.iter()) {
                *s += n[g];
            }
            count += den[g];
        }
        for (d, s) in draws.iter_mut().zip(sums) {
            d.push(s / count);
        }
    }
    draws.map(|mut d| interval95(&mut d))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_takes_the_first_of_ties() {
        assert_eq!(argmax(&[0.1, 0.4, 0.4, 0.1]), 1);
        assert_eq!(argmax(&[]), 0);
    }

    #[test]
    fn softmax_sums_to_one_and_leaves_out_what_is_not_an_option() {
        let p = softmax(&[1.0, 2.0, f64::NEG_INFINITY], 3.0);
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert_eq!(p[2], 0.0);
        assert!((p[1] / p[0] - 3f64.exp()).abs() < 1e-9);
        assert_eq!(softmax(&[f64::NEG_INFINITY; 2], 1.0), [0.0, 0.0]);
        // Large values do not overflow.
        let p = softmax(&[1e6, 1e6 - 1.0], 1.0);
        assert!(p.iter().all(|x| x.is_finite()));
    }

    #[test]
    fn quantiles_by_nearest_rank() {
        let v = sorted(&[5.0, 1.0, 3.0, 2.0, 4.0]);
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, 1.0), 5.0);
        assert!(quantile(&[], 0.5).is_nan());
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

    #[test]
    fn grouped_intervals_contain_the_ratio() {
        let hits = [1.0, 2.0, 0.0, 3.0];
        let n = [2.0, 2.0, 2.0, 4.0];
        let [(lo, hi)] = grouped_ratio_ci(&[0, 1, 2, 3], [&hits], &n, 400, 7);
        let ratio = 6.0 / 10.0;
        assert!(lo <= ratio && ratio <= hi, "{lo} {hi}");
        assert!(grouped_ratio_ci::<1>(&[], [&hits], &n, 10, 1)[0].0.is_nan());
    }
}
