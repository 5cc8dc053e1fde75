//! Development harness (not shipped): simulate populations and score predictors.
use std::collections::BTreeMap;

use aware_core::eval::{ActionKind, filter_predictions, ideal_predictions, moments, score};
use aware_core::experiment::{PopulationModel, SessionConfig, population};
use aware_core::ideal::IdealConfig;
use aware_core::sim::simulate;
use aware_core::FilterConfig;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let model = PopulationModel::from_name(args.get(1).map_or("memory_limited", |s| s)).unwrap();
    let seed: u64 = args.get(2).map_or(1, |s| s.parse().unwrap());
    let particles: usize = args.get(3).map_or(256, |s| s.parse().unwrap());
    let config = SessionConfig::default();
    let people = population(model, 9, seed);
    let t = std::time::Instant::now();
    let eps = simulate(&people, &config, seed).unwrap();
    let sim_s = t.elapsed().as_secs_f64();
    let ms = moments(&eps);
    let params: BTreeMap<u32, _> = people.iter().map(|p| (p.id, p.params.clone())).collect();
    let recorded = |m: &aware_core::eval::Moment| !m.habituation;
    let mut rows = Vec::new();
    let t = std::time::Instant::now();
    let filter = filter_predictions(&eps, &FilterConfig::default());
    rows.push(("filter(paper)", filter, t.elapsed().as_secs_f64()));
    let t = std::time::Instant::now();
    let ideal = ideal_predictions(&eps, &params, IdealConfig { particles, ..Default::default() }).unwrap();
    rows.push(("ideal", ideal, t.elapsed().as_secs_f64()));
    let t = std::time::Instant::now();
    let mut cfg: aware_core::belief::adaptive::AdaptiveConfig = Default::default();
    if let Ok(v) = std::env::var("PROFILES") { cfg.profiles = v.parse().unwrap(); }
    if let Ok(v) = std::env::var("TEMPER") { cfg.tempering = v.parse().unwrap(); }
    if let Ok(v) = std::env::var("HABITS") { cfg.habits = v == "1"; }
    let mut ad = aware_core::belief::adaptive::AdaptiveFilter::new(cfg.clone());
    let adaptive = aware_core::eval::online_predictions(&eps, &mut ad);
    rows.push(("adaptive", adaptive, t.elapsed().as_secs_f64()));
    let t = std::time::Instant::now();
    let lopo = aware_core::eval::adaptive_predictions_lopo(&eps, &cfg);
    rows.push(("adaptive_lopo", lopo, t.elapsed().as_secs_f64()));
    if model == PopulationModel::MemoryLimited {
        use aware_core::belief::adaptive::{AdaptiveFilter, Profile};
        struct Known { by: BTreeMap<u32, Profile>, f: Option<AdaptiveFilter>, habits: bool }
        impl Drop for Known { fn drop(&mut self) {} }
        impl aware_core::eval::OnlinePredictor for Known {
            fn start_participant(&mut self, p: u32) {
                if let Some(f) = &self.f { if std::env::var("MIXTRUTH").is_ok() { eprintln!("truth weight at end: {:.3}", f.last_weight()); } }
                let mut c: aware_core::belief::adaptive::AdaptiveConfig = Default::default();
                c.habits = self.habits;
                let mut design = if std::env::var("MIXTRUTH").is_ok() { Profile::design(47) } else { vec![] };
                design.push(self.by[&p]);
                c.habits = self.habits || std::env::var("MIXTRUTH").is_ok();
                let mut f = AdaptiveFilter::with_profiles(c, design);
                f.start_participant();
                self.f = Some(f);
            }
            fn start_episode(&mut self, t: &aware_core::TaskGraph) { self.f.as_mut().unwrap().start_episode(t) }
            fn update(&mut self, t: u64, e: &aware_core::Event) { self.f.as_mut().unwrap().update(t, e) }
            fn predict(&self) -> [f64; 12] { self.f.as_ref().unwrap().predict() }
        }
        let by = people.iter().map(|s| {
            let aware_core::people::PersonParams::MemoryLimited(p) = &s.params else { panic!() };
            let hl = if p.memory_half_life_s < 13.0 { 0 } else if p.memory_half_life_s < 40.0 { 1 } else { 2 };
            (s.id, Profile { cost_task: p.cost_task, cost_state: p.cost_state, cost_robot: p.cost_robot, value_plan: p.plan_value,
                value_track: p.track_value, value_state: p.state_value, wait_factor: p.wait_cost_factor, beta: p.beta, lapse: p.lapse_p,
                n_mem: p.n_mem, half_life: hl, learn_preview: p.preview_encode_p, learn_task: p.task_encode_p, chain: 0.0 })
        }).collect();
        let mut k = Known { by, f: None, habits: false };
        let known = aware_core::eval::online_predictions(&eps, &mut k);
        rows.push(("adaptive@truth", known, 0.0));
    }
    let oracle: Vec<_> = ms.iter().map(|m| m.oracle.unwrap()).collect();
    rows.push(("oracle", oracle, 0.0));
    if std::env::var("WORST").is_ok() {
        let a = &rows.iter().find(|r| r.0 == "adaptive").unwrap().1;
        let i = &rows.iter().find(|r| r.0 == "ideal").unwrap().1;
        let mut n = 0;
        for (k, m) in ms.iter().enumerate() {
            if !m.habituation && a[k][m.actual.index()] < 0.03 && n < 40 {
                n += 1;
                println!("p{} ep {} t {:6.2} {:?} actual {:<12} pa {:.3} pi {:.3} | adaptive {} | ideal {}", m.participant, m.session_episode, m.t_ns as f64 * 1e-9, m.turn, m.actual.name(), a[k][m.actual.index()], i[k][m.actual.index()], top3(&a[k]), top3(&i[k]));
            }
        }
    }
    if std::env::var("TRACE").is_ok() {
        let who: u32 = std::env::var("TRACE").unwrap().parse().unwrap();
        let a = &rows.iter().find(|r| r.0 == std::env::var("WHO").unwrap_or("adaptive".into())).unwrap().1;
        let i = &rows.iter().find(|r| r.0 == std::env::var("VS").unwrap_or("ideal".into())).unwrap().1;
        for (k, m) in ms.iter().enumerate() {
            if m.participant == who && m.session_episode >= 5 && m.session_episode < 8 {
                println!("ep {} t {:6.2} {:?} actual {:<12} | adaptive {} | ideal {}", m.session_episode, m.t_ns as f64 * 1e-9, m.turn, m.actual.name(), top3(&a[k]), top3(&i[k]));
            }
        }
    }
    println!("{} seed {seed}: {} actions scored ({} simulated in {sim_s:.3}s)", model.name(), ms.iter().filter(|m| recorded(m)).count(), eps.len());
    for (name, p, secs) in &rows {
        let s = score(&ms, p, recorded, 0, 1);
        let press = score(&ms, p, |m| recorded(m) && ActionKind::of(m.actual) == ActionKind::TaskPress, 0, 1);
        let mut kinds = String::new();
        for k in ActionKind::ALL {
            let sk = score(&ms, p, |m| recorded(m) && ActionKind::of(m.actual) == k, 0, 1);
            kinds += &format!(" {}:{:.0}%/{}", &k.name()[..5], 100.0 * sk.hit_rate, sk.n);
        }
        let c = aware_core::eval::confusion(&ms, p);
        if *name == "adaptive" || *name == "ideal" { println!("   confusion {c:?}"); }
        if std::env::var("HIST").is_ok() {
            let mut b = [0usize; 6]; let mut lossb = [0.0f64; 6];
            for (m, q) in ms.iter().zip(p.iter()) { if m.habituation { continue; } let x = q[m.actual.index()];
                let i = if x < 0.01 {0} else if x < 0.05 {1} else if x < 0.15 {2} else if x < 0.4 {3} else if x < 0.7 {4} else {5};
                b[i] += 1; lossb[i] += -(x.max(1e-12)).ln(); }
            println!("   p(actual) <.01 {} ({:.0}) <.05 {} ({:.0}) <.15 {} ({:.0}) <.4 {} ({:.0}) <.7 {} ({:.0}) rest {} ({:.0})", b[0], lossb[0], b[1], lossb[1], b[2], lossb[2], b[3], lossb[3], b[4], lossb[4], b[5], lossb[5]);
        }
        if std::env::var("CURVE").is_ok() { println!("   curve{}", curve(&ms, p)); }
        println!("{name:<16} hit {:5.1}% lik {:5.1}% ll {:.3} press {:5.1}% | {kinds} ({secs:.2}s)", 100.0 * s.hit_rate, 100.0 * s.likelihood, s.log_loss, 100.0 * press.hit_rate);
    }
}

#[allow(dead_code)]
pub fn top3(p: &[f64; 12]) -> String {
    let mut idx: Vec<usize> = (0..12).collect();
    idx.sort_by(|&a, &b| p[b].total_cmp(&p[a]));
    idx[..3]
        .iter()
        .map(|&i| format!("{}:{:.2}", aware_core::HumanAction::from_index(i).unwrap().name(), p[i]))
        .collect::<Vec<_>>()
        .join(" ")
}

#[allow(dead_code)]
pub fn curve(ms: &[aware_core::eval::Moment], p: &[[f64; 12]]) -> String {
    let mut out = String::new();
    for (lo, hi) in [(0, 5), (5, 10), (10, 15), (15, 20), (20, 25)] {
        let s = aware_core::eval::score(ms, p, |m| m.session_episode >= lo && m.session_episode < hi, 0, 1);
        out += &format!(" e{lo}-{}: {:.0}/{:.0}", hi - 1, 100.0 * s.hit_rate, 100.0 * s.likelihood);
    }
    out
}
