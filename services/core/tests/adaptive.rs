//! The adaptive filter and the ideal observer on hand-made participants and on simulated
//! populations: what each must get right, whatever the tuning.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::collections::BTreeMap;

use aware_core::belief::adaptive::{AdaptiveConfig, AdaptiveFilter, Part, Profile};
use aware_core::belief::{BeliefFilter, FilterConfig};
use aware_core::eval::{
    Ends, Moment, filter_predictions, ideal_predictions, moments, online_predictions, score,
};
use aware_core::experiment::{ParticipantSpec, SessionConfig};
use aware_core::ideal::IdealConfig;
use aware_core::participant::ParticipantParams;
use aware_core::people::PersonParams;
use aware_core::rules::{GatherKind, HumanAction};
use aware_core::sim::simulate;
use aware_core::stats::argmax;
use aware_core::task::{Actor, BoardLayout, Colour, Edge, StateId, TaskGraph, TaskSpec};
use aware_core::{EpisodeRecord, TaskGenConfig};

/// A chain of states, human and robot alternating by `actors`, so that every path is the path.
fn chain(actors: &[Actor]) -> TaskGraph {
    let edges = actors
        .iter()
        .enumerate()
        .map(|(i, &actor)| Edge {
            from: StateId(i as u16),
            to: StateId(i as u16 + 1),
            actor,
            colour: Colour::ALL[(i * 4 + 1) % 9],
        })
        .collect();
    TaskGraph::new(TaskSpec {
        n_states: actors.len() + 1,
        start: StateId(0),
        goal: StateId(actors.len() as u16),
        edges,
        human_board: BoardLayout::CANONICAL,
        robot_board: BoardLayout::CANONICAL,
    })
    .unwrap()
}

fn one(id: u32, params: ParticipantParams) -> Vec<ParticipantSpec> {
    vec![ParticipantSpec {
        id,
        params: PersonParams::MemoryLimited(params),
    }]
}

/// Simulates `people` on `config`, every episode on `task` if given.
fn session(
    people: &[ParticipantSpec],
    config: &SessionConfig,
    seed: u64,
    task: Option<&TaskGraph>,
) -> Vec<EpisodeRecord> {
    match task {
        None => simulate(people, config, seed).unwrap(),
        Some(task) => {
            let tasks: Vec<(u64, TaskGraph)> = (0..config.habituation_episodes + config.episodes)
                .map(|k| (k as u64, task.clone()))
                .collect();
            people
                .iter()
                .flat_map(|p| {
                    aware_core::sim::simulate_participant(p, config, seed, &tasks).unwrap()
                })
                .collect()
        }
    }
}

/// A participant without noise: it learns the whole display, forgets nothing, never slips,
/// chooses sharply.
fn deterministic() -> ParticipantParams {
    ParticipantParams {
        preview_encode_p: 1.0,
        task_encode_p: 1.0,
        memory_half_life_s: 1e9,
        confuse_p: 0.0,
        lapse_p: 0.0,
        beta: 2000.0,
        ..ParticipantParams::planner()
    }
}

#[test]
fn the_ideal_observer_predicts_a_deterministic_participant_perfectly() {
    use Actor::*;
    let task = chain(&[Human, Robot, Human, Human, Robot, Human]);
    let config = SessionConfig {
        habituation_episodes: 1,
        episodes: 4,
        ..Default::default()
    };
    let people = one(1, deterministic());
    let eps = session(&people, &config, 7, Some(&task));
    let params: BTreeMap<u32, PersonParams> =
        people.iter().map(|p| (p.id, p.params.clone())).collect();
    let ideal = ideal_predictions(
        &eps,
        &params,
        IdealConfig {
            particles: 32,
            ..IdealConfig::default()
        },
    )
    .unwrap();
    let ms = moments(&eps);
    assert!(ms.len() >= 20, "{} actions", ms.len());
    let s = score(&ms, &ideal, |_| true, 0, 1);
    assert_eq!(
        s.hit_rate, 1.0,
        "the ideal observer missed a deterministic participant"
    );
    assert!(s.likelihood > 0.99, "likelihood {}", s.likelihood);
}

#[test]
fn a_person_who_loses_patience_between_events_is_explained_only_at_the_actions_time() {
    // Spatial people who think it is the robot's turn look or guess once their patience runs
    // out, with no event in between: at the last event every copy of them surely waits.
    let config = SessionConfig::default();
    let (mut at_event, mut at_action) = (0, 0);
    for seed in 2..4 {
        let people = aware_core::experiment::population(
            aware_core::experiment::PopulationModel::Spatial,
            9,
            seed,
        );
        let eps = simulate(&people, &config, seed).unwrap();
        let params: BTreeMap<u32, PersonParams> =
            people.iter().map(|p| (p.id, p.params.clone())).collect();
        let ms = moments(&eps);
        for (at, count) in [(false, &mut at_event), (true, &mut at_action)] {
            let c = IdealConfig {
                particles: 32,
                at_action: at,
                ..IdealConfig::default()
            };
            let ideal = ideal_predictions(&eps, &params, c).unwrap();
            *count += score(&ms, &ideal, |_| true, 0, 1).unexplained;
        }
    }
    assert!(at_event > 0, "no impatient action to explain");
    assert_eq!(at_action, 0, "{at_event} unexplained at the last event");
}

/// A participant that never remembers a button: it looks at the state before every press.
fn state_checker_by_rote() -> ParticipantParams {
    ParticipantParams {
        preview_encode_p: 0.0,
        task_encode_p: 0.0,
        cost_task: 3.0,
        cost_state: 0.0,
        cost_robot: 3.0,
        plan_value: 0.0,
        track_value: 0.0,
        lapse_p: 0.0,
        confuse_p: 0.0,
        beta: 50.0,
        ..ParticipantParams::state_checker()
    }
}

#[test]
fn a_participant_that_always_gathers_the_state_is_predicted_to_after_three_episodes() {
    let config = SessionConfig {
        habituation_episodes: 0,
        episodes: 8,
        ..Default::default()
    };
    let eps = session(&one(1, state_checker_by_rote()), &config, 3, None);
    let ms = moments(&eps);
    let p = filter_predictions(&eps, &FilterConfig::default());
    let gathers: Vec<(&Moment, usize)> = ms
        .iter()
        .zip(&p)
        .filter(|(m, _)| m.actual == HumanAction::Gather(GatherKind::State))
        .map(|(m, p)| (m, argmax(p)))
        .collect();
    let late: Vec<_> = gathers
        .iter()
        .filter(|(m, _)| m.session_episode >= 3)
        .collect();
    assert!(
        late.len() >= 10,
        "{} state gatherings from episode 3 on",
        late.len()
    );
    let missed: Vec<_> = late
        .iter()
        .filter(|(_, a)| *a != HumanAction::Gather(GatherKind::State).index())
        .map(|(m, a)| (m.session_episode, m.turn, *a))
        .collect();
    // From episode 3 on it is the predicted action (all but two of 32 here: where it looked
    // at the state again and again at a branch, a press it held likelier once it had seen
    // the buttons several times), and given most of the probability.
    assert!(
        missed.len() * 10 <= late.len(),
        "from episode 3 on, state gathering is predicted: missed {missed:?} of {}",
        late.len()
    );
    let state = HumanAction::Gather(GatherKind::State).index();
    let mean: f64 = ms
        .iter()
        .zip(&p)
        .filter(|(m, _)| m.session_episode >= 3 && m.actual.index() == state)
        .map(|(_, p)| p[state])
        .sum::<f64>()
        / late.len() as f64;
    assert!(mean > 0.6, "mean probability of the state gathering {mean}");
    // In the first episode it is not yet known for one.
    let first: Vec<_> = gathers
        .iter()
        .filter(|(m, _)| m.session_episode == 0)
        .collect();
    assert!(!first.is_empty());
}

/// Posterior means of the costs of task and state gathering.
fn learnt_costs(eps: &[EpisodeRecord]) -> (f64, f64) {
    let mut f = AdaptiveFilter::new(AdaptiveConfig::default());
    let _ = online_predictions(eps, &mut f);
    let mean = |get: fn(&Profile) -> f64| -> f64 {
        f.profiles()
            .iter()
            .zip(f.posterior())
            .map(|(p, w)| w * get(p))
            .sum()
    };
    (mean(|p| p.cost_task), mean(|p| p.cost_state))
}

/// The memory posterior's mass on looks that need 1.1 s or more a button.
fn slow_looks(eps: &[EpisodeRecord]) -> f64 {
    let mut f = AdaptiveFilter::new(AdaptiveConfig::default());
    let _ = online_predictions(eps, &mut f);
    f.memory_posterior()
        .filter(|(m, _)| m.encode_s >= 1.1)
        .map(|(_, w)| w)
        .sum()
}

#[test]
fn the_memory_posterior_recovers_who_needs_long_looks() {
    use aware_core::habitual::HabitParams;
    let config = SessionConfig::default();
    let person = |encode_ms: f64| {
        vec![ParticipantSpec {
            id: 1,
            params: PersonParams::Habitual(HabitParams {
                encode_ms,
                span: 5,
                ..HabitParams::sequencer()
            }),
        }]
    };
    let mut right = 0;
    let mut seen = Vec::new();
    for seed in 1..=4u64 {
        let slow = slow_looks(&session(&person(1600.0), &config, seed, None));
        let fast = slow_looks(&session(&person(300.0), &config, seed, None));
        seen.push((slow, fast));
        if slow > fast + 0.2 {
            right += 1;
        }
    }
    assert!(
        right >= 3,
        "mass on slow looks (slow, fast person): {seen:?}"
    );
}

#[test]
fn the_person_posterior_recovers_who_plans_and_who_checks() {
    let config = SessionConfig::default();
    let mut right = 0;
    let seeds = 1..=5u64;
    for seed in seeds.clone() {
        let planner = session(&one(1, ParticipantParams::planner()), &config, seed, None);
        let checker = session(
            &one(2, ParticipantParams::state_checker()),
            &config,
            seed,
            None,
        );
        let (pt, ps) = learnt_costs(&planner);
        let (ct, cs) = learnt_costs(&checker);
        // The planner's task gathering is cheap against its state gathering; the checker's
        // the other way round.
        if pt - ps < ct - cs && pt < ps && cs < ct {
            right += 1;
        }
    }
    assert!(right >= 4, "recovered in {right} of 5 seeds");
}

#[test]
fn the_adaptive_filter_is_a_pure_function_of_the_stream() {
    let config = SessionConfig {
        habituation_episodes: 1,
        episodes: 3,
        task: TaskGenConfig::default(),
        ..Default::default()
    };
    let eps = simulate(&aware_core::default_population()[..3], &config, 11).unwrap();
    // `settle` after every event, as the services do once their outputs are out, or never;
    // or the belief alone first (as the arbiter does), the regret read, then `settle`.
    let run = |settle: bool, belief_first: bool| {
        let mut f = BeliefFilter::new(FilterConfig::default());
        let mut out: Vec<u64> = Vec::new();
        for ep in &eps {
            f.start_episode_of(ep.participant, &ep.task);
            let memory = f.adaptive().unwrap().memory_posterior();
            out.extend(memory.map(|(_, w)| w.to_bits()));
            for e in &ep.events {
                if belief_first {
                    f.update_belief(e.t_ns, &e.event);
                } else {
                    f.update(e.t_ns, &e.event);
                }
                let regret = f.regret_report(aware_core::sa::PIECES);
                out.push(regret.regret.to_bits());
                out.push(regret.p_no_regret.to_bits());
                if belief_first {
                    f.settle();
                }
                out.extend(f.predict().iter().map(|x| x.to_bits()));
                out.extend(f.estimate().p_edge_known.iter().map(|x| x.to_bits()));
                out.push(f.p_aware().to_bits());
                if settle {
                    f.settle();
                }
            }
        }
        out
    };
    let (a, b, c) = (run(false, false), run(false, false), run(true, false));
    assert!(a.len() > 1000);
    assert!(a == b, "two runs over the same stream differ");
    assert!(
        a == c,
        "settling the deferred weighing early changed an output"
    );
    assert!(
        a == run(false, true),
        "the belief first and the rest after changed an output"
    );
    // And the offline evaluation's predictions are those of the same stream.
    let offline = filter_predictions(&eps, &FilterConfig::default());
    assert!(!offline.is_empty());
}

#[test]
fn with_the_true_parameters_fixed_the_person_model_predicts_better_than_learning_them() {
    let people = vec![
        ParticipantSpec {
            id: 1,
            params: PersonParams::MemoryLimited(ParticipantParams::planner()),
        },
        ParticipantSpec {
            id: 2,
            params: PersonParams::MemoryLimited(ParticipantParams::state_checker()),
        },
    ];
    let eps = simulate(&people, &SessionConfig::default(), 4).unwrap();
    let params: BTreeMap<u32, PersonParams> =
        people.iter().map(|p| (p.id, p.params.clone())).collect();
    let config = AdaptiveConfig::default();
    let known = aware_core::eval::known_params_predictions(
        &eps,
        &params,
        &config,
        &Ends::default(),
        &Part::ALL,
    )
    .unwrap();
    let mut f = AdaptiveFilter::new(config.clone());
    let learnt = online_predictions(&eps, &mut f);
    let ms = moments(&eps);
    let (k, l) = (
        score(&ms, &known, |_| true, 0, 1),
        score(&ms, &learnt, |_| true, 0, 1),
    );
    assert!(
        k.log_loss < l.log_loss && k.likelihood > l.likelihood,
        "known {k:?} learnt {l:?}"
    );
    // The pinned filter's person posterior stays where it was put.
    let p = aware_core::eval::known_profile(&params[&1]).unwrap();
    let mut pinned = AdaptiveFilter::new(config);
    pinned.start_participant();
    pinned.pin(p);
    let _ = online_predictions(&eps[..3], &mut pinned);
    for (u, _) in pinned.posterior_points().points {
        assert_eq!(u, p.coords());
    }
    let (memory, w) = pinned
        .memory_posterior()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    assert_eq!((memory.n_mem, w), (4, 1.0));
    // A model it cannot express has no known parameters.
    let habitual = PersonParams::Habitual(aware_core::habitual::HabitParams::guesser());
    assert!(aware_core::eval::known_profile(&habitual).is_none());
}

#[test]
fn a_part_pinned_alone_stays_on_the_truth_and_the_rest_is_learnt() {
    let people = vec![ParticipantSpec {
        id: 1,
        params: PersonParams::MemoryLimited(ParticipantParams::state_checker()),
    }];
    let eps = simulate(&people, &SessionConfig::default(), 5).unwrap();
    let p = aware_core::eval::known_profile(&people[0].params).unwrap();
    let u = p.coords();
    let config = AdaptiveConfig::default();
    let pinned = |parts: &[Part]| {
        let mut f = AdaptiveFilter::new(config.clone());
        f.start_participant();
        f.pin_parts(p, parts);
        let preds = online_predictions(&eps, &mut f);
        (f.posterior_points(), preds)
    };
    // The costs alone: every profile's costs stay on the truth through the session (its
    // rejuvenations too); the values are still the design's and the memory is learnt.
    let (costs, _) = pinned(&[Part::Costs]);
    for (x, _) in &costs.points {
        for d in [0, 1, 2, 6] {
            assert_eq!(x[d], u[d], "coordinate {d}");
        }
    }
    assert!(costs.points.iter().any(|(x, _)| x[3] != u[3]));
    let top = costs.memory.iter().copied().fold(0.0, f64::max);
    assert!(top < 0.99, "the memory posterior {top} was not learnt");
    // The memory alone: on the truth's (4 buttons held), the profiles the design's.
    let (memory, _) = pinned(&[Part::Memory]);
    let (m, w) = memory
        .memories()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    assert_eq!((m.n_mem, w), (4, 1.0));
    assert!(memory.points.iter().any(|(x, _)| x[1] != u[1]));
    // The parts cover every coordinate: all of them, pinned one after another, are the
    // truth's profile.
    let mut f = AdaptiveFilter::new(config);
    f.start_participant();
    for part in Part::ALL {
        f.pin_parts(p, &[part]);
    }
    let _ = online_predictions(&eps[..2], &mut f);
    for (x, _) in f.posterior_points().points {
        assert_eq!(x, u);
    }
}
