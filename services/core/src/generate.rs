//! The seeded task generator (paper III.B): tasks of `n_states` states (8 by default) with
//! random branching and merging points, branch points of both actors, paths of different
//! lengths, and new colour-to-button mappings on both boards for every task.
//!
//! Only integer arithmetic on a ChaCha8 stream touches the result, so the same seed gives the
//! same task on every machine and every platform.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::task::{
    Actor, BoardLayout, Colour, Edge, MAX_STATES, StateId, TaskError, TaskGraph, TaskSpec,
};

/// How tasks are generated.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskGenConfig {
    /// Number of states, start and goal included (paper: 8).
    pub n_states: usize,
    /// Probability that a state belongs to the robot (the rest are the human's).
    pub robot_state_p: f64,
    /// How far back (in topological order) a state may attach to an earlier one; larger
    /// values give longer skips, so paths of more different lengths.
    pub reach_back: usize,
    /// Require at least one robot branch, one human branch, one merge and paths of different
    /// lengths (the paper's properties); only for tasks of at least 6 states.
    pub require_paper_properties: bool,
}

impl Default for TaskGenConfig {
    fn default() -> Self {
        TaskGenConfig {
            n_states: 8,
            robot_state_p: 0.4,
            reach_back: 3,
            require_paper_properties: true,
        }
    }
}

/// Why no task could be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GenerateError {
    #[error("a task needs between 2 and {MAX_STATES} states, not {0}")]
    Size(usize),
    #[error("robot_state_p must lie in [0, 1], not {0}")]
    RobotShare(f64),
    #[error("reach_back must be at least 1")]
    ReachBack,
    #[error(
        "no task with the paper's properties found in {0} attempts; relax require_paper_properties"
    )]
    Exhausted(usize),
    #[error("generated an invalid task (a bug in the generator): {0}")]
    Invalid(#[from] TaskError),
}

const ATTEMPTS: usize = 10_000;

/// Generates the task for `seed`.
pub fn generate_task(seed: u64, config: &TaskGenConfig) -> Result<TaskGraph, GenerateError> {
    let n = config.n_states;
    if !(2..=MAX_STATES).contains(&n) {
        return Err(GenerateError::Size(n));
    }
    if !(0.0..=1.0).contains(&config.robot_state_p) {
        return Err(GenerateError::RobotShare(config.robot_state_p));
    }
    if config.reach_back == 0 {
        return Err(GenerateError::ReachBack);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let required = config.require_paper_properties && n >= 6;
    for _ in 0..ATTEMPTS {
        let spec = candidate(&mut rng, config);
        let task = TaskGraph::new(spec)?;
        if !required || has_paper_properties(&task) {
            return Ok(task);
        }
    }
    Err(GenerateError::Exhausted(ATTEMPTS))
}

/// Whether `task` has a robot branch, a human branch, a merge and paths of different lengths.
pub fn has_paper_properties(task: &TaskGraph) -> bool {
    let (shortest, longest) = task.path_length_range(task.start());
    task.branch_states(Actor::Robot).next().is_some()
        && task.branch_states(Actor::Human).next().is_some()
        && task.merge_states().next().is_some()
        && shortest < longest
}

/// One random graph: states 0..n in topological order, start 0, goal n-1. Every state but the
/// start hangs from an earlier parent (so all are reachable); every state without a successor
/// then jumps forward to a later state (so all reach the goal, and these jumps are the merges).
fn candidate(rng: &mut ChaCha8Rng, config: &TaskGenConfig) -> TaskSpec {
    let n = config.n_states;
    let goal = n - 1;
    let mut links: Vec<(usize, usize)> = Vec::new();
    let mut out_degree = vec![0usize; n];
    for child in 1..n {
        let lo = child.saturating_sub(config.reach_back);
        let open: Vec<usize> = (lo..child)
            .filter(|&p| out_degree[p] < 2 && p != goal)
            .collect();
        let parent = if open.is_empty() {
            child - 1
        } else {
            open[rng.random_range(0..open.len())]
        };
        links.push((parent, child));
        out_degree[parent] += 1;
    }
    for (s, degree) in out_degree.iter_mut().enumerate().take(goal) {
        if *degree == 0 {
            let hi = (s + config.reach_back).min(goal);
            let to = rng.random_range(s + 1..=hi);
            links.push((s, to));
            *degree += 1;
        }
    }
    links.sort_unstable();
    links.dedup();
    let actors: Vec<Actor> = (0..n)
        .map(|_| {
            if rng.random_bool(config.robot_state_p) {
                Actor::Robot
            } else {
                Actor::Human
            }
        })
        .collect();
    let mut edges = Vec::with_capacity(links.len());
    for (s, &actor) in actors.iter().enumerate().take(goal) {
        let mut palette = Colour::ALL;
        palette.shuffle(rng);
        for (k, &(_, to)) in links.iter().filter(|(from, _)| *from == s).enumerate() {
            edges.push(Edge {
                from: StateId(s as u16),
                to: StateId(to as u16),
                actor,
                colour: palette[k],
            });
        }
    }
    let mut human = Colour::ALL;
    human.shuffle(rng);
    let mut robot = Colour::ALL;
    robot.shuffle(rng);
    TaskSpec {
        n_states: n,
        start: StateId(0),
        goal: StateId(goal as u16),
        edges,
        human_board: BoardLayout { buttons: human },
        robot_board: BoardLayout { buttons: robot },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn the_same_seed_gives_the_same_task() {
        let config = TaskGenConfig::default();
        let a = generate_task(7, &config).unwrap();
        let b = generate_task(7, &config).unwrap();
        assert_eq!(a, b);
        let c = generate_task(8, &config).unwrap();
        assert_ne!(a, c);
    }

    #[test]
    fn the_task_for_seed_1_is_pinned() {
        // Pins the generator across machines and releases: a change here changes every
        // recorded experiment's tasks, so it must be deliberate.
        let task = generate_task(1, &TaskGenConfig::default()).unwrap();
        let summary: Vec<String> = task
            .edges()
            .iter()
            .map(|e| format!("{}>{}{}{}", e.from, e.to, &e.actor.name()[..1], e.colour))
            .collect();
        let expected = include_str!("../tests/data/task_seed_1.txt").trim();
        assert_eq!(
            summary.join(" "),
            expected,
            "generator output for seed 1 changed"
        );
    }

    #[test]
    fn bad_configs_are_refused() {
        let mut c = TaskGenConfig {
            n_states: 1,
            ..Default::default()
        };
        assert_eq!(generate_task(0, &c), Err(GenerateError::Size(1)));
        c.n_states = 8;
        c.robot_state_p = 1.5;
        assert_eq!(generate_task(0, &c), Err(GenerateError::RobotShare(1.5)));
        c.robot_state_p = 0.5;
        c.reach_back = 0;
        assert_eq!(generate_task(0, &c), Err(GenerateError::ReachBack));
        // All-robot tasks can never have a human branch.
        c.reach_back = 3;
        c.robot_state_p = 1.0;
        assert_eq!(
            generate_task(0, &c),
            Err(GenerateError::Exhausted(ATTEMPTS))
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        #[test]
        fn generated_tasks_have_the_papers_properties(seed in any::<u64>(), n in 6usize..40) {
            let config = TaskGenConfig { n_states: n, ..Default::default() };
            let task = generate_task(seed, &config).unwrap();
            prop_assert_eq!(task.n_states(), n);
            prop_assert!(has_paper_properties(&task));
            // Validation passed inside generate_task; the invariants it promises hold.
            for s in 0..n {
                let state = StateId(s as u16);
                let out = task.outgoing(state);
                // Parents take at most two children unless all nearby states are full.
                prop_assert!(out.len() <= 3);
                if state != task.goal() {
                    prop_assert!(!out.is_empty());
                }
            }
            prop_assert!(task.outgoing(task.goal()).is_empty());
        }

        #[test]
        fn small_and_unconstrained_tasks_are_valid(seed in any::<u64>(), n in 2usize..6) {
            let config = TaskGenConfig { n_states: n, ..Default::default() };
            let task = generate_task(seed, &config).unwrap();
            let (shortest, longest) = task.path_length_range(task.start());
            prop_assert!(shortest >= 1 && shortest <= longest && longest < n);
        }
    }
}
