//! The latency benchmark's results: each run's stages with their quantiles against the floor,
//! as text tables or one JSON object.

use std::fmt::Write;

use aware_core::stats::{quantile, sorted};
use serde_json::json;

use crate::latency::Variant;

/// One stage of the pipeline, measured from the board's publish.
#[derive(Debug, Clone)]
pub struct Stage {
    pub name: &'static str,
    /// Wake-ups between the board and this stage.
    pub hops: u32,
    /// Latencies (µs).
    pub samples: Vec<f64>,
    /// The p50 of each round's samples (µs), in the order the rounds ran.
    pub round_p50: Vec<f64>,
}

/// The floor's samples (µs, one way), pooled over the rounds.
#[derive(Debug, Default, Clone)]
pub struct Floors {
    pub uds: Vec<f64>,
    pub iox: Vec<f64>,
    pub across: Vec<f64>,
    pub iox_realtime: Vec<f64>,
    /// A put between two Zenoh sessions over loopback TCP (the bridge's hop), one core.
    pub zenoh: Vec<f64>,
}

/// One variant of the graph, over all its rounds.
#[derive(Debug, Clone)]
pub struct RunReport {
    pub variant: Variant,
    pub sent: u64,
    pub stages: Vec<Stage>,
    pub lost_events: u64,
    pub lost_predictions: u64,
    pub lost_assessments: u64,
    pub idle_cpu: Vec<(String, f64)>,
    pub load_cpu: Vec<(String, f64)>,
    /// The p50 of the floor of its scheduling class (µs).
    pub floor_us: f64,
    /// Behind a bridge: how far (µs) the bridge's estimate of the board's clock put each
    /// press (the stages are measured with the true stamps).
    pub clock_error_us: Vec<f64>,
    pub seconds: f64,
}

/// The whole benchmark.
#[derive(Debug, Clone)]
pub struct LatencyReport {
    pub rounds: u64,
    /// Round trips of the floor, in all.
    pub pings: u64,
    /// Presses (and pings) per second.
    pub rate: f64,
    /// The first and the last CPU of the benchmark.
    pub cpus: (usize, usize),
    pub floors: Floors,
    pub runs: Vec<RunReport>,
}

fn p50(v: &[f64]) -> f64 {
    quantile(&sorted(v), 0.5)
}

fn p99(v: &[f64]) -> f64 {
    quantile(&sorted(v), 0.99)
}

impl RunReport {
    /// The samples of board → assessment.
    fn assessment(&self) -> Option<&[f64]> {
        self.stages
            .iter()
            .find(|s| s.name.starts_with("arbiter assessment"))
            .map(|s| s.samples.as_slice())
    }

    /// Marks what it holds as one round: each stage's p50 of it, for the pairing of runs
    /// round by round ([`LatencyReport::paper_pairs`]).
    pub fn close_round(&mut self) {
        for s in &mut self.stages {
            s.round_p50 = vec![p50(&s.samples)];
        }
    }

    /// Adds another round of the same variant.
    pub fn merge(&mut self, other: RunReport) {
        let (a, b) = (self.seconds, other.seconds);
        for ((_, p), (_, q)) in self.load_cpu.iter_mut().zip(&other.load_cpu) {
            *p = (*p * a + q * b) / (a + b).max(1e-9);
        }
        if self.idle_cpu.is_empty() {
            self.idle_cpu = other.idle_cpu;
        }
        for (s, o) in self.stages.iter_mut().zip(other.stages) {
            s.samples.extend(o.samples);
            s.round_p50.extend(o.round_p50);
        }
        self.clock_error_us.extend(other.clock_error_us);
        self.sent += other.sent;
        self.lost_events += other.lost_events;
        self.lost_predictions += other.lost_predictions;
        self.lost_assessments += other.lost_assessments;
        self.seconds += other.seconds;
    }

    /// The run as a text table.
    pub fn text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "\n{}: {} presses at the board in {:.1} s; lost: {} events, {} predictions, {} assessments",
            self.variant.describe(),
            self.sent,
            self.seconds,
            self.lost_events,
            self.lost_predictions,
            self.lost_assessments
        );
        let _ = writeln!(
            s,
            "{:<40} {:>4} {:>9} {:>9} {:>9} {:>9} {:>12}",
            "stage (from the board's publish)",
            "hops",
            "p50 µs",
            "p90 µs",
            "p99 µs",
            "max µs",
            "p50/(hops*iox floor)"
        );
        for stage in &self.stages {
            let v = sorted(&stage.samples);
            let Some(max) = v.last() else {
                continue;
            };
            let at = |q: f64| quantile(&v, q);
            let _ = writeln!(
                s,
                "{:<40} {:>4} {:>9.0} {:>9.0} {:>9.0} {:>9.0} {:>12.2}",
                stage.name,
                stage.hops,
                at(0.5),
                at(0.9),
                at(0.99),
                max,
                at(0.5) / (f64::from(stage.hops) * self.floor_us)
            );
        }
        let cpu = |v: &[(String, f64)]| {
            v.iter()
                .map(|(n, p)| format!("{n} {p:.1}%"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        if let (Some(lo), Some(hi)) = (
            self.clock_error_us.iter().copied().reduce(f64::min),
            self.clock_error_us.iter().copied().reduce(f64::max),
        ) {
            let _ = writeln!(
                s,
                "the robot's bridge read the board's clock {:+.1} µs off (p50; {lo:+.1} to {hi:+.1}); the stages are from the board's true stamps",
                p50(&self.clock_error_us)
            );
        }
        let _ = writeln!(s, "CPU (of one core) idle: {}", cpu(&self.idle_cpu));
        let _ = writeln!(s, "CPU (of one core) under load: {}", cpu(&self.load_cpu));
        s
    }

    pub fn json(&self) -> serde_json::Value {
        let stages: Vec<serde_json::Value> = self
            .stages
            .iter()
            .map(|s| {
                let v = sorted(&s.samples);
                let at = |q: f64| quantile(&v, q);
                json!({
                    "stage": s.name, "hops": s.hops, "n": v.len(),
                    "p50_us": at(0.5), "p90_us": at(0.9), "p99_us": at(0.99), "max_us": v.last(),
                    "p50_over_hops_floor": at(0.5) / (f64::from(s.hops) * self.floor_us),
                })
            })
            .collect();
        let cpu = |v: &[(String, f64)]| -> Vec<serde_json::Value> {
            v.iter()
                .map(|(n, p)| json!({"process": n, "percent": p}))
                .collect()
        };
        let v = &self.variant;
        json!({
            "placement": v.placement.name(), "realtime": v.realtime, "recorded": v.record,
            "foxglove": v.foxglove, "bridge": v.bridge,
            "hog": v.hog, "fused": v.fused, "paper": v.paper, "spin_us": v.spin_us, "nice": v.nice,
            "presses": self.sent, "seconds": self.seconds,
            "lost": {"events": self.lost_events, "predictions": self.lost_predictions, "assessments": self.lost_assessments},
            "stages": stages,
            "clock_error_us": (!self.clock_error_us.is_empty()).then(|| json!({
                "p50": p50(&self.clock_error_us),
                "min": self.clock_error_us.iter().copied().reduce(f64::min),
                "max": self.clock_error_us.iter().copied().reduce(f64::max),
            })),
            "cpu_idle_percent": cpu(&self.idle_cpu),
            "cpu_load_percent": cpu(&self.load_cpu),
        })
    }
}

impl LatencyReport {
    /// The floor, then every run, as text.
    pub fn text(&self) -> String {
        let f = &self.floors;
        let (first, last) = self.cpus;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "floor, one wake-up between two processes on one core (one way, {} pings at {} Hz in {} rounds): unix datagram p50 {:.1} µs p99 {:.1} µs; iceoryx2 events p50 {:.1} µs p99 {:.1} µs",
            self.pings,
            self.rate,
            self.rounds,
            p50(&f.uds),
            p99(&f.uds),
            p50(&f.iox),
            p99(&f.iox)
        );
        if !f.across.is_empty() {
            let _ = writeln!(
                s,
                "across two cores (CPU {first} to CPU {last}), iceoryx2 events: p50 {:.1} µs p99 {:.1} µs",
                p50(&f.across),
                p99(&f.across)
            );
        }
        if !f.iox_realtime.is_empty() {
            let _ = writeln!(
                s,
                "on one core at real-time priority, iceoryx2 events: p50 {:.1} µs p99 {:.1} µs (the floor of the real-time runs)",
                p50(&f.iox_realtime),
                p99(&f.iox_realtime)
            );
        }
        if !f.zenoh.is_empty() {
            let _ = writeln!(
                s,
                "Zenoh, a put between two sessions over loopback TCP on one core (half a round trip): p50 {:.1} µs p99 {:.1} µs (the floor of the bridge's hop)",
                p50(&f.zenoh),
                p99(&f.zenoh)
            );
        }
        for r in &self.runs {
            s.push_str(&r.text());
        }
        for (adaptive, paper) in self.paper_pairs() {
            let _ = writeln!(
                s,
                "\nthe adaptive filter against the paper's, {}, round by round ({} rounds; p50 of the adaptive's round − p50 of the paper's in the same round: median [least, greatest]):",
                paper.variant.describe().replace(", the paper's filter", ""),
                adaptive.stages.first().map_or(0, |x| x.round_p50.len())
            );
            for (name, mid, lo, hi) in LatencyReport::paired(adaptive, paper) {
                let _ = writeln!(s, "  {name:<38} {mid:+6.1} µs  [{lo:+.1}, {hi:+.1}]");
            }
            let _ = writeln!(
                s,
                "  (the server's stamp comes before either filter runs: its spread is the rounds' own scatter)"
            );
        }
        for (bridged, direct) in self.bridged_pairs() {
            let a = |r: &RunReport| r.assessment().unwrap_or(&[]).to_vec();
            let (b, d) = (a(bridged), a(direct));
            let _ = writeln!(
                s,
                "\nthe bridge, {}: board → assessment p50 {:.0} µs and p99 {:.0} µs, against {:.0} µs and {:.0} µs direct in the same rounds: {:+.0} µs at p50, {:+.0} µs at p99 ({:.1} Zenoh floors at p50)",
                direct.variant.describe(),
                p50(&b),
                p99(&b),
                p50(&d),
                p99(&d),
                p50(&b) - p50(&d),
                p99(&b) - p99(&d),
                (p50(&b) - p50(&d)) / p50(&f.zenoh).max(1e-3)
            );
        }
        s
    }

    /// Each run of the default (adaptive) filter with the run of the paper's filter that is
    /// otherwise the same (`--paper`).
    pub fn paper_pairs(&self) -> Vec<(&RunReport, &RunReport)> {
        self.runs
            .iter()
            .filter(|r| !r.variant.paper)
            .filter_map(|a| {
                let p = self.runs.iter().find(|p| {
                    let (v, w) = (&p.variant, &a.variant);
                    v.paper
                        && v.placement == w.placement
                        && (v.hog, v.fused, v.realtime, v.record, v.foxglove, v.bridge)
                            == (w.hog, w.fused, w.realtime, w.record, w.foxglove, w.bridge)
                        && (v.spin_us, v.nice) == (w.spin_us, w.nice)
                })?;
                Some((a, p))
            })
            .collect()
    }

    /// Each stage of a pair, round by round: the rounds' p50 differences (`a` − `b`, µs) as
    /// their median, least and greatest. The rounds ran in turn, so the machine's drift
    /// touched both alike; a stage the difference cannot reach (the server's stamp, which
    /// comes before the filter) shows how far the rounds scatter by themselves.
    pub fn paired(a: &RunReport, b: &RunReport) -> Vec<(&'static str, f64, f64, f64)> {
        a.stages
            .iter()
            .zip(&b.stages)
            .map(|(x, y)| {
                let d: Vec<f64> = x
                    .round_p50
                    .iter()
                    .zip(&y.round_p50)
                    .map(|(p, q)| p - q)
                    .collect();
                let s = sorted(&d);
                let (lo, hi) = (
                    s.first().copied().unwrap_or(f64::NAN),
                    s.last().copied().unwrap_or(f64::NAN),
                );
                (x.name, quantile(&s, 0.5), lo, hi)
            })
            .collect()
    }

    /// Each run behind the bridge with the direct run of the same placement and scheduling.
    fn bridged_pairs(&self) -> Vec<(&RunReport, &RunReport)> {
        self.runs
            .iter()
            .filter(|r| r.variant.bridge)
            .filter_map(|b| {
                let direct = self.runs.iter().find(|d| {
                    let (v, w) = (&d.variant, &b.variant);
                    !v.bridge
                        && v.placement == w.placement
                        && v.realtime == w.realtime
                        && !(v.hog || v.fused || v.record || v.foxglove || v.paper)
                        && (v.spin_us, v.nice) == (0, 0)
                })?;
                Some((b, direct))
            })
            .collect()
    }

    pub fn json(&self) -> serde_json::Value {
        let f = &self.floors;
        let both = |v: &[f64]| json!({"p50": p50(v), "p99": p99(v)});
        json!({
            "rounds": self.rounds,
            "floor_one_way_us": {
                "unix_datagram": both(&f.uds),
                "iceoryx2_event": both(&f.iox),
                "iceoryx2_event_across_cores": both(&f.across),
                "iceoryx2_event_realtime": both(&f.iox_realtime),
                "zenoh_loopback": both(&f.zenoh),
            },
            "runs": self.runs.iter().map(RunReport::json).collect::<Vec<_>>(),
            "adaptive_minus_paper_by_round_us": self.paper_pairs().iter().map(|(a, p)| {
                let v = p.variant;
                json!({
                    "placement": v.placement.name(), "realtime": v.realtime, "fused": v.fused,
                    "hog": v.hog, "rounds": a.stages.first().map_or(0, |x| x.round_p50.len()),
                    "stages": LatencyReport::paired(a, p).iter().map(|(name, mid, lo, hi)| json!({
                        "stage": name, "median": mid, "least": lo, "greatest": hi,
                    })).collect::<Vec<_>>(),
                })
            }).collect::<Vec<_>>(),
            "bridge_added_us": self.bridged_pairs().iter().map(|(b, d)| {
                let v = d.variant;
                let (b, d) = (b.assessment().unwrap_or(&[]), d.assessment().unwrap_or(&[]));
                json!({
                    "placement": v.placement.name(), "realtime": v.realtime,
                    "p50": p50(b) - p50(d), "p99": p99(b) - p99(d),
                })
            }).collect::<Vec<_>>(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::latency::Placement;

    fn run(paper: bool, rounds: &[[f64; 2]]) -> RunReport {
        let variant = Variant {
            placement: Placement::Together,
            hog: false,
            spin_us: 0,
            fused: false,
            realtime: true,
            record: false,
            foxglove: false,
            bridge: false,
            paper,
            nice: 0,
        };
        // Each round's samples: three around its p50 per stage.
        let mut all: Option<RunReport> = None;
        for r in rounds {
            let stage = |name, hops, at: f64| Stage {
                name,
                hops,
                samples: vec![at - 1.0, at, at + 1.0],
                round_p50: Vec::new(),
            };
            let mut part = RunReport {
                variant,
                sent: 3,
                stages: vec![
                    stage("sequenced event (server's stamp)", 1, r[0]),
                    stage("filter prediction (seen here)", 3, r[1]),
                ],
                lost_events: 0,
                lost_predictions: 0,
                lost_assessments: 0,
                idle_cpu: Vec::new(),
                load_cpu: Vec::new(),
                floor_us: 10.0,
                clock_error_us: Vec::new(),
                seconds: 1.0,
            };
            part.close_round();
            match &mut all {
                Some(a) => a.merge(part),
                None => all = Some(part),
            }
        }
        all.expect("at least one round")
    }

    #[test]
    fn the_adaptive_and_the_paper_filter_are_compared_round_by_round() {
        let adaptive = run(false, &[[50.0, 210.0], [61.0, 190.0], [55.0, 260.0]]);
        let paper = run(true, &[[52.0, 200.0], [60.0, 185.0], [55.0, 248.0]]);
        let report = LatencyReport {
            rounds: 3,
            pings: 0,
            rate: 500.0,
            cpus: (0, 1),
            floors: Floors::default(),
            runs: vec![adaptive, paper],
        };
        let pairs = report.paper_pairs();
        assert_eq!(pairs.len(), 1);
        let paired = LatencyReport::paired(pairs[0].0, pairs[0].1);
        // The server's stamp: −2, +1, 0; the prediction: +10, +5, +12.
        assert_eq!(
            paired[0],
            ("sequenced event (server's stamp)", 0.0, -2.0, 1.0)
        );
        assert_eq!(
            paired[1],
            ("filter prediction (seen here)", 10.0, 5.0, 12.0)
        );
        let text = report.text();
        assert!(text.contains("round by round (3 rounds"), "{text}");
        assert!(text.contains("+10.0 µs  [+5.0, +12.0]"), "{text}");
        let json = report.json();
        let stages = &json["adaptive_minus_paper_by_round_us"][0]["stages"];
        assert_eq!(stages[1]["median"], 10.0);
        assert_eq!(stages[0]["least"], -2.0);
        // With the belief process lowered (`--nice`) too, each pairs with its own kind.
        let nice = |paper| {
            let mut r = run(paper, &[[50.0, 100.0]]);
            r.variant.nice = 10;
            r
        };
        let report = LatencyReport {
            runs: vec![
                nice(false),
                run(false, &[[1.0, 2.0]]),
                run(true, &[[1.0, 2.0]]),
                nice(true),
            ],
            ..report
        };
        let pairs = report.paper_pairs();
        assert_eq!(pairs.len(), 2);
        for (a, p) in pairs {
            assert_eq!(a.variant.nice, p.variant.nice);
            assert!(!a.variant.paper && p.variant.paper);
        }
    }
}
