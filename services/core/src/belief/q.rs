//! Action values Q(a, θ) of the 12 human actions under one belief hypothesis, and the softmax
//! policy p(a | θ) ∝ exp(τ Q(a, θ)) of Eq. 2.
//!
//! Two models, chosen by [`QModel`] (see `services/core/docs/belief-filter.md` for the full reading):
//!
//! **Paper** (III.C.3, whose formulas are partly garbled). Q is the success probability of the
//! human's next own press after the action, plus the discounted value of future uncertainty
//! removed, minus the action's cost — a gathering's delay costs only where the human could
//! progress (a human state), not while it waits for the robot:
//! - press μ_T,1: `α_s α_T,1` (0 for any other colour; `α_s / 9` for each colour if the human
//!   knows no next button);
//! - state: `1 − c_state`;
//! - task: `α_s (1 + γ (1 − α_T,2)) − c_task` (the text's `α_s(1 + γα_T,2)` would reward
//!   gathering the task most when the second button is already known; we read it as the
//!   benefit of the uncertainty it removes, `1 − α_T,2`);
//! - robot: at a robot branch the human has not tracked, `α_T,1 α_s + c_state` (the text's
//!   formula: the next press keeps its odds and a state gathering is saved); elsewhere it
//!   changes nothing and costs `c_robot`.
//!
//! While the robot acts, the next press comes after the robot's move: its success is divided
//! by the number of branches unless the human saw the robot's target, a colour press now is a
//! mistake (Q = 0), and state gathering makes the state certain but not the coming branch.
//!
//! **CostToGo**: Q(a) = −(expected cost of a + expected cost from there to the goal), in
//! mistakes, computed on the task under the hypothesis' knowledge: a known button costs a
//! press and the risk `1 − α` of a mistake, an unknown one the cheapest gathering first; the
//! robot's presses cost their mean time; a robot branch the human did not track costs a state
//! gathering afterwards; the path is the cheapest one.

use super::{FilterConfig, Hypothesis, TaskTables};
use crate::rules::{GatherKind, HumanAction};
use crate::stats::softmax;
use crate::task::{Actor, EdgeId, StateId, TaskGraph};

/// Which action-value function the filter uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QModel {
    /// The paper's hand-made values, as read in the module documentation.
    #[default]
    Paper,
    /// Expected cost to the goal under the believed task.
    CostToGo,
}

const TASK: usize = 9;
const STATE: usize = 10;
const ROBOT: usize = 11;

/// Everything Q needs besides the hypothesis.
pub(crate) struct QContext<'a> {
    pub(crate) task: &'a TaskGraph,
    pub(crate) tables: &'a TaskTables,
    pub(crate) config: &'a FilterConfig,
    pub(crate) t_ns: u64,
    /// The robot's current target (what a human who tracked it saw).
    pub(crate) robot_target: Option<crate::task::Colour>,
    /// Scratch space for the cost-to-go (one value per state), reused across calls.
    pub(crate) memo: &'a std::cell::RefCell<Vec<f64>>,
}

impl QContext<'_> {
    /// p(a | θ) for the 12 actions.
    pub(crate) fn policy(&self, h: &Hypothesis) -> [f64; HumanAction::COUNT] {
        softmax(&self.values(h), self.config.tau)
    }

    /// Q(a, θ) for the 12 actions.
    pub(crate) fn values(&self, h: &Hypothesis) -> [f64; HumanAction::COUNT] {
        match self.config.q_model {
            QModel::Paper => self.q_paper(h),
            QModel::CostToGo => self.q_cost_to_go(h),
        }
    }

    fn recall(&self, since_ns: u64) -> f64 {
        match self.config.memory_half_life_s {
            None => 1.0,
            Some(hl) => {
                let age_s = self.t_ns.saturating_sub(since_ns) as f64 * 1e-9;
                0.5f64.powf(age_s / hl)
            }
        }
    }

    fn known(&self, h: &Hypothesis, e: EdgeId) -> f64 {
        h.known.contains(e).map_or(0.0, |since| self.recall(since))
    }

    /// The best-known human edge out of `s` and its confidence.
    fn best_known(&self, h: &Hypothesis, s: StateId) -> Option<(EdgeId, f64)> {
        let mut best: Option<(EdgeId, f64)> = None;
        for &e in self.task.outgoing(s) {
            if self.task.edge(e).actor != Actor::Human {
                continue;
            }
            let a = self.known(h, e);
            if a > 0.0 && best.is_none_or(|(_, b)| a > b) {
                best = Some((e, a));
            }
        }
        best
    }

    /// Confidence in the next human button from `s` (through at most one robot move; the goal
    /// needs none).
    fn next_alpha(&self, h: &Hypothesis, s: StateId, depth: u8) -> f64 {
        match self.task.actor_at(s) {
            None => 1.0,
            Some(Actor::Human) => self.best_known(h, s).map_or(0.0, |(_, a)| a),
            Some(Actor::Robot) if depth > 0 => {
                let out = self.task.outgoing(s);
                out.iter()
                    .map(|&e| self.next_alpha(h, self.task.edge(e).to, depth - 1))
                    .sum::<f64>()
                    / out.len() as f64
            }
            Some(Actor::Robot) => 0.0,
        }
    }

    /// Confidence in the human button after the next one from `s`.
    fn second_alpha(&self, h: &Hypothesis, s: StateId) -> f64 {
        match self.task.actor_at(s) {
            None => 1.0,
            Some(Actor::Human) => match self.best_known(h, s) {
                Some((e, _)) => self.next_alpha(h, self.task.edge(e).to, 1),
                None => 0.0,
            },
            Some(Actor::Robot) => {
                let out = self.task.outgoing(s);
                out.iter()
                    .map(|&e| self.second_alpha_human(h, self.task.edge(e).to))
                    .sum::<f64>()
                    / out.len() as f64
            }
        }
    }

    fn second_alpha_human(&self, h: &Hypothesis, s: StateId) -> f64 {
        match self.task.actor_at(s) {
            Some(Actor::Human) => match self.best_known(h, s) {
                Some((e, _)) => self.next_alpha(h, self.task.edge(e).to, 1),
                None => 0.0,
            },
            None => 1.0,
            Some(Actor::Robot) => 0.0,
        }
    }

    /// The robot's successors of `s` the human considers, and the share of each.
    fn robot_split(&self, h: &Hypothesis, s: StateId) -> f64 {
        let k = self.task.outgoing(s).len();
        if k > 1 && !h.robot_known {
            1.0 / k as f64
        } else {
            1.0
        }
    }

    fn q_paper(&self, h: &Hypothesis) -> [f64; HumanAction::COUNT] {
        let cfg = self.config;
        let mut q = [0.0; HumanAction::COUNT];
        let a_s = h.alpha_s;
        let gamma = cfg.gamma;
        match self.task.actor_at(h.mu_s) {
            Some(Actor::Human) => {
                let c_state = cfg.cost(GatherKind::State);
                let c_task = cfg.cost(GatherKind::Task);
                let c_robot = cfg.cost(GatherKind::Robot);
                match self.best_known(h, h.mu_s) {
                    Some((e, a1)) => q[self.task.edge(e).colour.index()] = a_s * a1,
                    None => {
                        for v in q[..9].iter_mut() {
                            *v = a_s / 9.0;
                        }
                    }
                }
                let a2 = self.second_alpha(h, h.mu_s);
                q[STATE] = 1.0 - c_state;
                q[TASK] = a_s * (1.0 + gamma * self.future(a2)) - c_task;
                q[ROBOT] = -c_robot;
            }
            Some(Actor::Robot) => {
                let split = self.robot_split(h, h.mu_s);
                let out = self.task.outgoing(h.mu_s);
                let tracked = if h.robot_known {
                    self.tracked_target(h)
                } else {
                    None
                };
                let successors = || {
                    out.iter()
                        .map(|&e| self.task.edge(e).to)
                        .filter(move |&to| tracked.is_none_or(|t| t == to))
                };
                let n = successors().count().max(1) as f64;
                let a1 = successors().map(|s| self.next_alpha(h, s, 0)).sum::<f64>() / n;
                let a2 = successors()
                    .map(|s| self.second_alpha_human(h, s))
                    .sum::<f64>()
                    / n;
                q[STATE] = split * a1;
                q[TASK] = a_s * split * (1.0 + gamma * self.future(a2));
                q[ROBOT] = if split < 1.0 {
                    a1 * a_s + cfg.cost(GatherKind::State)
                } else {
                    a1 * a_s
                };
            }
            None => {}
        }
        q
    }

    /// The future term of task gathering, per the configured reading.
    fn future(&self, a2: f64) -> f64 {
        match self.config.task_term {
            super::TaskTerm::UncertaintyRemoved => 1.0 - a2,
            super::TaskTerm::Literal => a2,
        }
    }

    /// Where the human saw the robot go, if it did and its μ_s has that edge.
    fn tracked_target(&self, h: &Hypothesis) -> Option<StateId> {
        let c = self.robot_target?;
        let e = self.task.transition(h.mu_s, Actor::Robot, c)?;
        Some(self.task.edge(e).to)
    }

    fn q_cost_to_go(&self, h: &Hypothesis) -> [f64; HumanAction::COUNT] {
        let cfg = self.config;
        let press = cfg.time_cost(cfg.press_s);
        let c_state = cfg.cost(GatherKind::State);
        let c_task = cfg.cost(GatherKind::Task);
        let c_robot = cfg.cost(GatherKind::Robot);
        let a_s = h.alpha_s;
        let mut memo = self.memo.borrow_mut();
        self.fill_values(h, &mut memo);
        let v = |s: StateId| memo[s.index()];
        let all = |s: StateId| self.tables.value_all_known[s.index()];
        let mut q = [0.0; HumanAction::COUNT];
        // Resolving a doubtful state later costs a state gathering.
        let doubt = (1.0 - a_s) * c_state;
        match self.task.actor_at(h.mu_s) {
            Some(Actor::Human) => {
                let here = v(h.mu_s);
                for (c, slot) in q[..9].iter_mut().enumerate() {
                    let edge = self.tables.human_edge[h.mu_s.index()][c];
                    let (p, next) = match edge {
                        Some(e) if self.known(h, e) > 0.0 => {
                            (a_s * self.known(h, e), v(self.task.edge(e).to))
                        }
                        Some(e) => (a_s / 9.0, v(self.task.edge(e).to)),
                        None => (0.0, here),
                    };
                    *slot = -(press + p * next + (1.0 - p) * (1.0 + here + doubt));
                }
                let next_known = self
                    .task
                    .outgoing(h.mu_s)
                    .iter()
                    .map(|&e| press + v(self.task.edge(e).to))
                    .fold(f64::INFINITY, f64::min);
                q[STATE] = -(c_state + next_known);
                q[TASK] = -(c_task + doubt + all(h.mu_s));
                q[ROBOT] = -(c_robot + doubt + here);
            }
            Some(Actor::Robot) => {
                let here = v(h.mu_s);
                let untracked = if self.robot_split(h, h.mu_s) < 1.0 {
                    c_state
                } else {
                    0.0
                };
                for slot in q[..9].iter_mut() {
                    *slot = -(press + 1.0 + here + untracked + doubt);
                }
                q[ROBOT] = -(here + doubt);
                q[STATE] = -(here + untracked);
                q[TASK] = -(all(h.mu_s) + untracked + doubt);
            }
            None => {}
        }
        q
    }

    /// The expected cost from every state to the goal with the hypothesis' buttons.
    fn fill_values(&self, h: &Hypothesis, memo: &mut Vec<f64>) {
        memo.clear();
        memo.resize(self.task.n_states(), 0.0);
        let config = self.config;
        let known = |e: EdgeId| self.known(h, e);
        cost_to_go(self.task, config, &known, memo);
    }
}

/// Fills `values[s]` with the expected cost (in mistakes) from `s` to the goal when the human
/// knows each button `e` with confidence `known(e)`: a known button costs a press and the
/// risk `1 − α` of a mistake and a gathering, an unknown one the cheapest gathering and a
/// press; a robot press costs its mean time, and a robot branch the cost of tracking it; the
/// human takes the cheapest path.
pub(crate) fn cost_to_go(
    task: &TaskGraph,
    cfg: &FilterConfig,
    known: &dyn Fn(EdgeId) -> f64,
    values: &mut [f64],
) {
    let press = cfg.time_cost(cfg.press_s);
    let gather = cfg.cost(GatherKind::Task).min(cfg.cost(GatherKind::State));
    let robot = cfg.time_cost(cfg.robot_press_s);
    for &s in task.topological_order().iter().rev() {
        let out = task.outgoing(s);
        values[s.index()] = if out.is_empty() {
            0.0
        } else if task.actor_at(s) == Some(Actor::Robot) {
            let track = if out.len() > 1 {
                cfg.cost(GatherKind::Robot)
            } else {
                0.0
            };
            robot
                + track
                + out
                    .iter()
                    .map(|&e| values[task.edge(e).to.index()])
                    .sum::<f64>()
                    / out.len() as f64
        } else {
            out.iter()
                .map(|&e| {
                    let a = known(e);
                    let step = if a > 0.0 {
                        press + (1.0 - a) * (1.0 + gather)
                    } else {
                        press + gather
                    };
                    step + values[task.edge(e).to.index()]
                })
                .fold(f64::INFINITY, f64::min)
        };
    }
}
