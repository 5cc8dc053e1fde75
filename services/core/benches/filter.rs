//! Belief filter speed: one update (the event and the new prediction) of the adaptive filter
//! (the default, with its person-level mixture) and of the paper's filter, for tasks of 8, 64,
//! 256 and 1024 states; the accuracy of the paper filter's bound against its exact self; and
//! the SA assessment after an update (what the arbiter adds per event); and the adaptive
//! filter's hot path (the update and its prediction, without what it leaves for after).
//!
//! `cargo bench -p aware-core --bench filter`; criterion reports the time per event.
#![allow(clippy::expect_used)] // a benchmark with bad input may panic

use std::hint::black_box;

use aware_core::belief::{BeliefFilter, FilterConfig};
use aware_core::sim::simulate;
use aware_core::stats::argmax;
use aware_core::task::StateId;
use aware_core::{EpisodeRecord, SessionConfig, default_population};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};

/// Simulated episodes of `n_states`-state tasks.
fn episodes(n_states: usize, count: usize) -> Vec<EpisodeRecord> {
    let mut config = SessionConfig {
        habituation_episodes: 0,
        episodes: count,
        max_episode_ms: u64::MAX / 4_000_000,
        ..Default::default()
    };
    config.task.n_states = n_states;
    simulate(&default_population()[..1], &config, 42).expect("simulation runs")
}

fn run(filter: &mut BeliefFilter, episodes: &[EpisodeRecord]) -> f64 {
    let mut acc = 0.0;
    for ep in episodes {
        filter.start_episode_of(ep.participant, &ep.task);
        for e in &ep.events {
            filter.update(e.t_ns, &e.event);
            acc += filter.predict()[0];
        }
    }
    acc
}

/// The time of `episodes`' updates with their predictions alone, the work each leaves for
/// after its outputs are out (`settle`, as the services do) done untimed.
fn hot_path(filter: &mut BeliefFilter, episodes: &[EpisodeRecord]) -> std::time::Duration {
    let mut timed = std::time::Duration::ZERO;
    for ep in episodes {
        filter.start_episode_of(ep.participant, &ep.task);
        for e in &ep.events {
            let t = std::time::Instant::now();
            filter.update(e.t_ns, &e.event);
            black_box(filter.predict());
            timed += t.elapsed();
            filter.settle();
        }
    }
    timed
}

/// Mean total-variation distance and argmax agreement of `bounded` against `exact`.
fn accuracy(
    episodes: &[EpisodeRecord],
    exact: &FilterConfig,
    bounded: &FilterConfig,
) -> (f64, f64, usize) {
    let (mut a, mut b) = (
        BeliefFilter::new(exact.clone()),
        BeliefFilter::new(bounded.clone()),
    );
    let (mut tv, mut agree, mut n) = (0.0, 0usize, 0usize);
    let mut most = 0;
    for ep in episodes {
        a.start_episode(&ep.task);
        b.start_episode(&ep.task);
        for e in &ep.events {
            a.update(e.t_ns, &e.event);
            b.update(e.t_ns, &e.event);
            most = most.max(a.hypotheses());
            let (pa, pb) = (a.predict(), b.predict());
            tv += 0.5
                * pa.iter()
                    .zip(pb.iter())
                    .map(|(x, y)| (x - y).abs())
                    .sum::<f64>();
            agree += usize::from(argmax(&pa) == argmax(&pb));
            n += 1;
        }
    }
    (tv / n as f64, agree as f64 / n as f64, most)
}

fn bench(c: &mut Criterion) {
    let sizes = [8usize, 64, 256, 1024];
    let bounded = FilterConfig {
        max_hypotheses: 64,
        ..Default::default()
    }
    .paper();
    // Accuracy of the bound where the exact filter still runs.
    for n in [8usize, 64] {
        let eps = episodes(n, if n == 8 { 20 } else { 3 });
        let exact = FilterConfig {
            max_hypotheses: 1 << 20,
            ..Default::default()
        }
        .paper();
        let (tv, agree, most) = accuracy(&eps, &exact, &bounded);
        eprintln!(
            "accuracy of max_hypotheses = 64 against the exact filter on {n}-state tasks: \
             mean total-variation distance {tv:.4}, same argmax {:.1}% (the exact filter needed up to {most} hypotheses)",
            100.0 * agree
        );
    }
    for (name, large) in [
        ("adaptive_update", FilterConfig::default()),
        ("paper_update", bounded.clone()),
    ] {
        let mut group = c.benchmark_group(name);
        group.sample_size(20);
        for n in sizes {
            let eps = episodes(n, if n == 8 { 10 } else { 1 });
            let events: usize = eps.iter().map(|e| e.events.len()).sum();
            let config = if n == 8 {
                FilterConfig {
                    model: large.model,
                    ..FilterConfig::default()
                }
            } else {
                let mut c = large.clone();
                c.adaptive.max_hypotheses = 64;
                c
            };
            let mut filter = BeliefFilter::new(config);
            // Warm: the person posterior has met the participant.
            run(&mut filter, &eps);
            group.throughput(Throughput::Elements(events as u64));
            group.bench_with_input(BenchmarkId::from_parameter(n), &eps, |b, eps| {
                b.iter(|| black_box(run(&mut filter, eps)))
            });
            let _ = StateId(0);
        }
        group.finish();
    }

    // What waits for the prediction: the update and the prediction, without the weighing
    // the services do after their outputs are out.
    let mut group = c.benchmark_group("adaptive_hot_path");
    group.sample_size(20);
    for n in [8usize, 1024] {
        let eps = episodes(n, if n == 8 { 10 } else { 1 });
        let events: usize = eps.iter().map(|e| e.events.len()).sum();
        let mut config = FilterConfig::default();
        if n > 8 {
            config.adaptive.max_hypotheses = 64;
        }
        let mut filter = BeliefFilter::new(config);
        run(&mut filter, &eps);
        group.throughput(Throughput::Elements(events as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n), &eps, |b, eps| {
            b.iter_custom(|iters| (0..iters).map(|_| hot_path(&mut filter, eps)).sum())
        });
    }
    group.finish();

    let mut group = c.benchmark_group("sa_assess");
    group.sample_size(20);
    for n in [8usize, 64] {
        let eps = episodes(n, if n == 8 { 10 } else { 1 });
        let events: usize = eps.iter().map(|e| e.events.len()).sum();
        let config = if n == 8 {
            FilterConfig::default()
        } else {
            bounded.clone()
        };
        let mut filter = BeliefFilter::new(config);
        group.throughput(Throughput::Elements(events as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n), &eps, |b, eps| {
            b.iter(|| {
                let mut acc = 0.0;
                for ep in eps {
                    filter.start_episode(&ep.task);
                    for e in &ep.events {
                        filter.update(e.t_ns, &e.event);
                        acc += aware_core::sa::assess(&filter, 0.25).regret;
                    }
                }
                black_box(acc)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
