//! Situation awareness, first version (paper II.E): the human is situation aware if the best
//! action under its inferred belief is not much worse than the best action under perfect
//! knowledge. Both are judged by the Q of a fully informed human, so the regret is in the
//! same units as Q (mistakes).

use crate::belief::BeliefFilter;
use crate::eval::argmax;
use crate::rules::{GatherKind, HumanAction};

/// What the human lacks when it is not aware.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissingPiece {
    None,
    State,
    Task,
    Robot,
}

/// The assessment after one event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Assessment {
    /// Q(best action with full knowledge) − Q(the action the human is predicted to take).
    pub regret: f64,
    pub aware: bool,
    pub missing: MissingPiece,
}

/// Assesses the human from the filter's current prediction; `threshold` is the regret still
/// counted as aware.
pub fn assess(filter: &BeliefFilter, threshold: f64) -> Assessment {
    let q = filter.q_with_full_knowledge();
    let predicted = argmax(&filter.predict());
    let best = argmax(&q);
    let regret = (q[best] - q[predicted]).max(0.0);
    let aware = regret <= threshold;
    let missing = if aware {
        MissingPiece::None
    } else {
        match HumanAction::from_index(predicted) {
            Some(HumanAction::Gather(GatherKind::State)) => MissingPiece::State,
            Some(HumanAction::Gather(GatherKind::Robot)) => MissingPiece::Robot,
            _ => MissingPiece::Task,
        }
    };
    Assessment {
        regret,
        aware,
        missing,
    }
}
