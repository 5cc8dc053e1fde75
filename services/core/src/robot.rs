//! The robot's policy: which of its outgoing edges it presses in a robot state.
//!
//! The paper's robot "randomly presses one of the next buttons from the task", and the
//! participants are told so. Later policies (a belief-aware one) are added beside it.

use rand::Rng;

use crate::task::{Actor, EdgeId, StateId, TaskGraph};

/// Which rule the robot uses to choose among its edges.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotPolicy {
    /// Uniformly at random among the robot's outgoing edges (the paper).
    #[default]
    UniformRandom,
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
        let options = task.outgoing(state);
        match self {
            RobotPolicy::UniformRandom => Some(options[rng.random_range(0..options.len())]),
        }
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
        let human = task.branch_states(Actor::Human).next().unwrap();
        assert_eq!(
            RobotPolicy::UniformRandom.choose(&task, human, &mut rng),
            None
        );
    }
}
