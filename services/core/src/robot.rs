//! The robot's policy: which of its outgoing edges it presses in a robot state.
//!
//! The paper's robot "randomly presses one of the next buttons from the task", and the
//! participants are told so. Beside it, a belief-aware policy (the SA issue): at a branch, the
//! robot takes the branch after which the human is most likely to know the next button(s),
//! by the belief filter's estimate — the path the human has memorised costs no mistakes and no
//! gathering.

use rand::Rng;

use crate::task::{Actor, EdgeId, StateId, TaskGraph};

/// Which rule the robot uses to choose among its edges.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotPolicy {
    /// Uniformly at random among the robot's outgoing edges (the paper).
    #[default]
    UniformRandom,
    /// The branch whose next human buttons the human most probably knows (by the filter's
    /// `p_edge_known`); ties, and no estimate, uniformly at random.
    BeliefAware,
}

impl RobotPolicy {
    /// The edge the robot presses in `state`, or `None` if it is not the robot's turn.
    pub fn choose<R: Rng + ?Sized>(
        self,
        task: &TaskGraph,
        state: StateId,
        rng: &mut R,
    ) -> Option<EdgeId> {
        if task.actor_at(state) != Some(Actor::Robot) {
            return None;
        }
        self.choose_with_belief(task, state, &[], rng)
    }

    /// As [`RobotPolicy::choose`], with the filter's probability that the human knows each
    /// edge's button (`p_edge_known`, by edge index; empty: unknown).
    pub fn choose_with_belief<R: Rng + ?Sized>(
        self,
        task: &TaskGraph,
        state: StateId,
        p_edge_known: &[f64],
        rng: &mut R,
    ) -> Option<EdgeId> {
        if task.actor_at(state) != Some(Actor::Robot) {
            return None;
        }
        let options = task.outgoing(state);
        if self == RobotPolicy::UniformRandom || p_edge_known.len() != task.edges().len() {
            return Some(options[rng.random_range(0..options.len())]);
        }
        // How well the human knows what it must press after each branch (nothing to press:
        // nothing to know).
        let known_after = |e: EdgeId| -> f64 {
            let next: Vec<EdgeId> = task
                .outgoing(task.edge(e).to)
                .iter()
                .copied()
                .filter(|&n| task.edge(n).actor == Actor::Human)
                .collect();
            if next.is_empty() {
                return 1.0;
            }
            next.iter().map(|n| p_edge_known[n.index()]).sum::<f64>() / next.len() as f64
        };
        let best = options
            .iter()
            .map(|&e| known_after(e))
            .fold(f64::NEG_INFINITY, f64::max);
        let ties: Vec<EdgeId> = options
            .iter()
            .copied()
            .filter(|&e| known_after(e) >= best - 1e-9)
            .collect();
        Some(ties[rng.random_range(0..ties.len())])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::{TaskGenConfig, generate_task};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn uniform_policy_uses_every_branch_about_equally() {
        let task = generate_task(3, &TaskGenConfig::default()).unwrap();
        let branch = task.branch_states(Actor::Robot).next().unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut counts = [0usize; 2];
        for _ in 0..4000 {
            let e = RobotPolicy::UniformRandom
                .choose(&task, branch, &mut rng)
                .unwrap();
            let k = task.outgoing(branch).iter().position(|&x| x == e).unwrap();
            counts[k] += 1;
        }
        assert!(
            counts.iter().all(|&c| (1800..2200).contains(&c)),
            "{counts:?}"
        );
        // Belief-aware: the branch after which the human knows its button.
        let mut known = vec![0.0; task.edges().len()];
        let chosen = task.outgoing(branch)[1];
        for &n in task.outgoing(task.edge(chosen).to) {
            known[n.index()] = 1.0;
        }
        for _ in 0..50 {
            let e = RobotPolicy::BeliefAware
                .choose_with_belief(&task, branch, &known, &mut rng)
                .unwrap();
            let after = task.edge(e).to;
            let knows = task
                .outgoing(after)
                .iter()
                .all(|&n| task.edge(n).actor != Actor::Human || known[n.index()] == 1.0);
            assert!(knows, "it takes the known branch");
        }
        let human = task.branch_states(Actor::Human).next().unwrap();
        assert_eq!(
            RobotPolicy::UniformRandom.choose(&task, human, &mut rng),
            None
        );
    }
}
