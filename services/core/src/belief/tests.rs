//! The filter's unit tests: the paper's Fig. 4 story and hand-computed updates.

use super::*;
use crate::task::fixtures::task;

const S: u64 = 1_000_000_000;

/// The paper's Fig. 4: the human presses purple, the robot can press dark blue or rose
/// (two branches that merge again), then a run of human buttons longer than n_mem.
fn fig4() -> TaskGraph {
    use Actor::*;
    use Colour::*;
    task(
        &[
            (0, 1, Human, Purple),
            (1, 2, Robot, DarkBlue),
            (1, 3, Robot, Rose),
            (2, 4, Human, Purple),
            (3, 4, Human, LightBlue),
            (4, 5, Human, Yellow),
            (5, 6, Human, Green),
            (6, 7, Human, Red),
            (7, 8, Human, Orange),
        ],
        9,
    )
}

fn best(p: &[f64; 12]) -> HumanAction {
    HumanAction::from_index(crate::stats::argmax(p)).unwrap()
}

/// Fig. 4's episode in steps: the preview; the human's purple press; the robot moving to
/// and pressing dark blue (unseen); the human gathering the state.
fn preview() -> Vec<(u64, Event)> {
    vec![(0, Event::PreviewStart), (3 * S, Event::PreviewEnd)]
}

fn purple() -> Vec<(u64, Event)> {
    vec![
        (
            4 * S,
            Event::HumanPress {
                colour: Colour::Purple,
            },
        ),
        (
            4 * S,
            Event::Transition {
                edge: EdgeId(0),
                from: StateId(0),
                to: StateId(1),
                actor: Actor::Human,
            },
        ),
    ]
}

fn robot_dark_blue() -> Vec<(u64, Event)> {
    vec![
        (
            4 * S + 300_000_000,
            Event::RobotMotionStart {
                target: Colour::DarkBlue,
                duration_ns: 3 * S,
            },
        ),
        (
            7 * S,
            Event::RobotPress {
                colour: Colour::DarkBlue,
            },
        ),
        (
            7 * S,
            Event::Transition {
                edge: EdgeId(1),
                from: StateId(1),
                to: StateId(2),
                actor: Actor::Robot,
            },
        ),
    ]
}

fn gather_state() -> Vec<(u64, Event)> {
    let kind = GatherKind::State;
    vec![
        (8 * S, Event::GatherStart { kind }),
        (9 * S, Event::GatherDisplay { kind }),
        (9 * S + S / 2, Event::GatherEnd { kind }),
    ]
}

fn feed(f: &mut PaperFilter, events: &[(u64, Event)]) {
    for (t, e) in events {
        f.update(*t, e);
    }
}

#[test]
fn the_story_of_fig_4() {
    let t = fig4();
    let mut f = PaperFilter::new(FilterConfig::default());
    f.start_episode(&t);
    feed(&mut f, &preview());
    // b) the human presses purple and moves on.
    feed(&mut f, &purple());
    // c) concentrated on state 1, where the robot branches: track the robot.
    let est = f.estimate();
    assert!((est.p_state[1] - 1.0).abs() < 1e-12, "{:?}", est.p_state);
    assert_eq!(best(&f.predict()), HumanAction::Gather(GatherKind::Robot));
    // d) it does not; the robot presses dark blue.
    feed(&mut f, &robot_dark_blue());
    // e) the state belief splits over both branches, α_s drops, state gathering is next.
    let est = f.estimate();
    assert!(
        (est.p_state[2] - 0.5).abs() < 1e-9 && (est.p_state[3] - 0.5).abs() < 1e-9,
        "{:?}",
        est.p_state
    );
    assert!(
        (est.alpha_s_mean - 0.5).abs() < 1e-9,
        "{}",
        est.alpha_s_mean
    );
    assert_eq!(best(&f.predict()), HumanAction::Gather(GatherKind::State));
    // The literal reading of "w = 3/s" (3 mistakes per second) predicts a blind press here.
    let mut literal = f.clone();
    literal.config.cost_unit = CostUnit::ErrorsPerSecond;
    assert!(matches!(best(&literal.predict()), HumanAction::Press(_)));
    // f) it gathers the state ...
    feed(&mut f, &gather_state());
    // g) ... and the belief is on the true state, whose next button it knows.
    let est = f.estimate();
    assert!((est.p_state[2] - 1.0).abs() < 1e-12);
    assert!((est.alpha_s_mean - 1.0).abs() < 1e-12);
    assert!((est.p_edge_known[3] - 1.0).abs() < 1e-12);
    assert_eq!(best(&f.predict()), HumanAction::Press(Colour::Purple));
    // The remembered buttons run out down the line: task gathering becomes likely.
    let presses = [
        (3u16, 4u16, Colour::Purple),
        (5, 5, Colour::Yellow),
        (6, 6, Colour::Green),
    ];
    for (i, &(edge, to, colour)) in presses.iter().enumerate() {
        let t_ns = (10 + i as u64) * S;
        f.update(t_ns, &Event::HumanPress { colour });
        let from = t.edge(EdgeId(edge)).from;
        assert_eq!(t.edge(EdgeId(edge)).to.0, if edge == 3 { 4 } else { to });
        f.update(
            t_ns,
            &Event::Transition {
                edge: EdgeId(edge),
                from,
                to: t.edge(EdgeId(edge)).to,
                actor: Actor::Human,
            },
        );
    }
    let est = f.estimate();
    // Four buttons were memorised at the preview (purple, then one branch's, yellow, green):
    // at state 6 red is unknown.
    assert!(est.p_edge_known[7] < 1e-12, "{:?}", est.p_edge_known);
    assert_eq!(best(&f.predict()), HumanAction::Gather(GatherKind::Task));
}

#[test]
fn a_seen_robot_target_keeps_the_state_certain() {
    let t = fig4();
    let mut f = PaperFilter::new(FilterConfig::default());
    f.start_episode(&t);
    f.update(3 * S, &Event::PreviewEnd);
    f.update(
        4 * S,
        &Event::HumanPress {
            colour: Colour::Purple,
        },
    );
    f.update(
        4 * S,
        &Event::Transition {
            edge: EdgeId(0),
            from: StateId(0),
            to: StateId(1),
            actor: Actor::Human,
        },
    );
    f.update(
        5 * S,
        &Event::RobotMotionStart {
            target: Colour::Rose,
            duration_ns: 3 * S,
        },
    );
    f.update(
        5 * S,
        &Event::GatherStart {
            kind: GatherKind::Robot,
        },
    );
    f.update(
        5 * S,
        &Event::GatherDisplay {
            kind: GatherKind::Robot,
        },
    );
    assert!((f.estimate().p_robot_known - 1.0).abs() < 1e-12);
    f.update(
        6 * S,
        &Event::GatherEnd {
            kind: GatherKind::Robot,
        },
    );
    f.update(
        8 * S,
        &Event::RobotPress {
            colour: Colour::Rose,
        },
    );
    f.update(
        8 * S,
        &Event::Transition {
            edge: EdgeId(2),
            from: StateId(1),
            to: StateId(3),
            actor: Actor::Robot,
        },
    );
    let est = f.estimate();
    assert!((est.p_state[3] - 1.0).abs() < 1e-12, "{:?}", est.p_state);
    assert!((est.alpha_s_mean - 1.0).abs() < 1e-12);
    assert!(est.p_robot_known.abs() < 1e-12, "the choice is spent");
}

/// Eq. 2-3 by hand: at a human branch with two paths the preview leaves p = 1/2 on each
/// path's button; pressing one button multiplies each hypothesis by p(press | θ).
#[test]
fn action_evidence_is_the_softmax_probability() {
    use Actor::*;
    use Colour::*;
    let t = task(
        &[
            (0, 1, Human, Red),
            (0, 2, Human, Green),
            (1, 3, Robot, Yellow),
            (2, 3, Robot, Brown),
        ],
        4,
    );
    let config = FilterConfig::default();
    let mut f = PaperFilter::new(config.clone());
    f.start_episode(&t);
    f.update(3 * S, &Event::PreviewEnd);
    let est = f.estimate();
    assert!((est.p_edge_known[0] - 0.5).abs() < 1e-12 && (est.p_edge_known[1] - 0.5).abs() < 1e-12);
    // θ_red: Q(red) = α_s α_T,1 = 1; every other colour 0; Q(state) = 1 - 1/3;
    // Q(task) = α_s (1 + γ (1 - α_T,2)) - 0.5/3 with α_T,2 = 1 (the goal follows the
    // robot, nothing more to know) = 1 - 1/6; Q(robot) = 0.
    let tau = config.tau;
    let z = (tau * 1.0).exp() + 8.0 + (tau * (2.0 / 3.0)).exp() + (tau * (5.0 / 6.0)).exp() + 1.0;
    let p_red_given_red = (tau * 1.0).exp() / z;
    // θ_green: the same numbers with red at 0 and green at 1.
    let p_red_given_green = 1.0 / z;
    let expected = p_red_given_red / (p_red_given_red + p_red_given_green);
    let predicted = f.predict();
    assert!((predicted[Red.index()] - 0.5 * (p_red_given_red + p_red_given_green)).abs() < 1e-12);
    f.update(4 * S, &Event::HumanPress { colour: Red });
    let est = f.estimate();
    assert!(
        (est.p_edge_known[0] - expected).abs() < 1e-12,
        "{} vs {expected}",
        est.p_edge_known[0]
    );
    assert!((est.p_edge_known[1] - (1.0 - expected)).abs() < 1e-12);
}

#[test]
fn a_mistake_keeps_the_state_and_raises_certainty_a_little() {
    let t = fig4();
    let mut f = PaperFilter::new(FilterConfig::default());
    f.start_episode(&t);
    f.update(3 * S, &Event::PreviewEnd);
    f.update(
        4 * S,
        &Event::HumanPress {
            colour: Colour::Brown,
        },
    );
    f.update(
        4 * S,
        &Event::Mistake {
            state: StateId(0),
            colour: Colour::Brown,
        },
    );
    let est = f.estimate();
    assert!((est.p_state[0] - 1.0).abs() < 1e-12);
    assert!((est.alpha_s_mean - 1.0).abs() < 1e-12);
}

#[test]
fn the_same_events_give_bit_identical_outputs() {
    use crate::experiment::{SessionConfig, default_population};
    use crate::sim::simulate;
    let config = SessionConfig {
        habituation_episodes: 0,
        episodes: 2,
        ..Default::default()
    };
    let eps = simulate(&default_population()[..3], &config, 4).unwrap();
    let run = || {
        let mut f = PaperFilter::new(FilterConfig::default());
        let mut bits = Vec::new();
        for ep in &eps {
            f.start_episode(&ep.task);
            for e in &ep.events {
                f.update(e.t_ns, &e.event);
                bits.extend(f.predict().iter().map(|p| p.to_bits()));
                let est = f.estimate();
                bits.extend(est.p_state.iter().map(|p| p.to_bits()));
                bits.extend(est.p_edge_known.iter().map(|p| p.to_bits()));
            }
        }
        bits
    };
    assert_eq!(run(), run());
}

#[test]
fn the_bounded_filter_keeps_at_most_its_budget() {
    use crate::generate::{TaskGenConfig, generate_task};
    let t = generate_task(
        5,
        &TaskGenConfig {
            n_states: 64,
            ..Default::default()
        },
    )
    .unwrap();
    let mut f = PaperFilter::new(FilterConfig {
        max_hypotheses: 16,
        ..Default::default()
    });
    f.start_episode(&t);
    f.update(3 * S, &Event::PreviewEnd);
    assert!(f.hypotheses() <= 16);
    let total: f64 = f.estimate().p_state.iter().sum();
    assert!((total - 1.0).abs() < 1e-9);
}

#[test]
fn a_known_set_emptied_by_removal_equals_the_empty_set() {
    let mut k = Known::EMPTY;
    k.insert(EdgeId(3), 5, 4, 0);
    k.insert(EdgeId(1), 6, 4, 0);
    k.remove(EdgeId(1));
    k.remove(EdgeId(3));
    assert_eq!(k, Known::EMPTY);
}

#[test]
fn bad_configs_name_the_key() {
    let c = FilterConfig {
        n_mem: 9,
        ..Default::default()
    };
    assert!(c.validate().unwrap_err().contains("n_mem"));
    let c = FilterConfig {
        tau: f64::NAN,
        ..Default::default()
    };
    assert!(c.validate().unwrap_err().contains("tau"));
}

/// Fig. 4 again, as the SA arbiter sees it: aware after the preview; after the unseen robot press not aware (regret 1/3: it would
/// gather the state), the state missing (knowing it removes the most regret); aware again once it has
/// gathered the state.
#[test]
fn regret_after_an_unseen_robot_press_and_after_state_gathering() {
    use crate::sa::MissingPiece;
    let assess =
        |f: &PaperFilter, th: f64| crate::sa::assess_report(f.regret_report(crate::sa::PIECES), th);
    let t = fig4();
    let mut f = PaperFilter::new(FilterConfig::default());
    f.start_episode(&t);
    feed(&mut f, &preview());
    // After the preview it remembers the first buttons only: it would look at the task
    // again before the long run of buttons, at worst a task gathering of regret — aware.
    let a = assess(&f, 0.25);
    assert!(a.aware && a.regret <= 0.25, "{a:?}");
    assert_eq!(a.missing, MissingPiece::None);
    feed(&mut f, &purple());
    let moving = robot_dark_blue();
    feed(&mut f, &moving[..1]);
    // While the robot moves unseen, watching it is what a fully informed human would do
    // too (the actions have no "wait"): no regret, and knowing its target is worth nothing
    // yet in this task. Its value shows after the press, as the state.
    let a = assess(&f, 0.25);
    assert!(a.aware && a.regret < 1e-9 && a.voi[2] < 1e-9, "{a:?}");
    feed(&mut f, &moving[1..]);
    let a = assess(&f, 0.25);
    assert!(!a.aware, "{a:?}");
    assert_eq!(a.missing, MissingPiece::State, "{a:?}");
    assert!((a.regret - 1.0 / 3.0).abs() < 1e-6, "{a:?}");
    assert!(
        a.voi[0] > 0.2 && a.voi[0] > a.voi[1] && a.voi[0] > a.voi[2],
        "knowing the state removes the most: {a:?}"
    );
    assert!(a.p_aware < 1e-9, "{a:?}");
    let p = f.p_knows();
    assert!(
        (p[0].1 - 0.5).abs() < 1e-9,
        "half the mass on the true state: {p:?}"
    );
    // An intervention that shows the state does what gathering it would.
    let mut shown = f.clone();
    shown.update(
        7 * S + S / 2,
        &Event::Shown {
            kind: GatherKind::State,
        },
    );
    assert!(assess(&shown, 0.25).aware);
    feed(&mut f, &gather_state());
    let a = assess(&f, 0.25);
    assert!(a.aware && a.regret < 1e-9, "{a:?}");
}

#[test]
fn a_buzz_where_it_guessed_the_robots_way_narrows_the_belief_to_the_other_way() {
    let t = fig4();
    // The robot takes rose (to 3) unseen; the human presses purple, the button of the other
    // way (2), and it buzzes.
    let mut events = vec![(3 * S, Event::PreviewEnd)];
    events.extend(purple());
    events.extend([
        (
            6 * S,
            Event::RobotPress {
                colour: Colour::Rose,
            },
        ),
        (
            6 * S,
            Event::Transition {
                edge: EdgeId(2),
                from: StateId(1),
                to: StateId(3),
                actor: Actor::Robot,
            },
        ),
        (
            7 * S,
            Event::HumanPress {
                colour: Colour::Purple,
            },
        ),
        (
            7 * S,
            Event::Mistake {
                state: StateId(3),
                colour: Colour::Purple,
            },
        ),
    ]);
    let run = |narrow: bool| {
        let mut f = PaperFilter::new(FilterConfig {
            narrow_after_mistake: narrow,
            ..FilterConfig::default()
        });
        f.start_episode(&t);
        for (t_ns, e) in &events {
            f.update(*t_ns, e);
        }
        f.estimate()
    };
    // Crossing off the way it guessed, it is left with the other: certain, and right.
    let narrowed = run(true);
    assert!(narrowed.p_state[3] > 0.99, "{:?}", narrowed.p_state);
    // (Those that had guessed rose all along hold what the buzz says of their own guess.)
    assert!(narrowed.alpha_s_mean > 0.85, "{}", narrowed.alpha_s_mean);
    // The paper's reading: lost where it thought it was.
    let lost = run(false);
    assert!(lost.p_state[2] > 0.5, "{:?}", lost.p_state);
    assert!(
        lost.alpha_s_mean < narrowed.alpha_s_mean - 0.3,
        "{}",
        lost.alpha_s_mean
    );
}

/// A state display that shows the human off the way it planned: with `drop_plan_off_way`
/// every hypothesis of the other way drops it (it picks on the spot from there), those of the
/// way through the state keep theirs; without, the other way is kept for where it leads again.
#[test]
fn a_state_display_off_the_planned_way_drops_the_way_where_so_configured() {
    let t = fig4();
    let planned_off = |drop: bool| {
        let mut f = PaperFilter::new(FilterConfig {
            drop_plan_off_way: drop,
            ..Default::default()
        });
        f.start_episode(&t);
        feed(&mut f, &preview());
        feed(&mut f, &purple());
        feed(&mut f, &robot_dark_blue());
        let before: Vec<f64> = f.hyps().iter().map(|h| h.weight).collect();
        feed(&mut f, &gather_state());
        let touches = |e: EdgeId| {
            let edge = t.edge(e);
            edge.from == StateId(2) || edge.to == StateId(2)
        };
        // Every hypothesis of a planned way: does it lead through state 2, where it is?
        let (mut through, mut off) = (0, 0);
        for h in f.hyps() {
            let way: Vec<EdgeId> = h
                .known
                .items()
                .filter(|&(_, _, tag)| source::on_path(tag))
                .map(|(e, _, _)| e)
                .collect();
            if way.is_empty() {
                continue;
            }
            if way.iter().any(|&e| touches(e)) {
                through += 1;
            } else {
                off += 1;
            }
        }
        (before.len(), through, off)
    };
    let (n, through, off) = planned_off(false);
    assert!(n >= 2, "the preview split the ways: {n}");
    assert!(through > 0 && off > 0, "kept: {through} through, {off} off");
    let (_, through_dropped, off_dropped) = planned_off(true);
    assert_eq!(off_dropped, 0, "the way through rose was dropped");
    assert_eq!(
        through_dropped, through,
        "the way through dark blue is kept"
    );
    // The paper's filter keeps its ways.
    assert!(!FilterConfig::default().drop_plan_off_way);
}
