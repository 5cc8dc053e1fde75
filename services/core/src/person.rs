//! What every simulated participant model offers, so that the simulation, the board process
//! and the ideal observer drive any of them the same way: it perceives the events of the
//! stream as the screen, the sounds and the board show them ([`WorldView`]), gives the exact
//! distribution of what it would do now ([`Person::policy`]) without deciding, and commits
//! to an action. Its hidden state (memory, path, beliefs) is its own; a snapshot of it goes
//! into the log for the oracle and the SAGAT probes.

use rand::Rng;

use crate::rules::{Event, GatherKind, HumanAction};
use crate::task::{Colour, EdgeId, StateId, TaskGraph};

/// What the world looks like from the event stream: the true state, the robot's target, the
/// held gathering button and whether its display is up. The screen shows the state and the
/// target from this.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldView {
    pub state: StateId,
    pub robot_target: Option<Colour>,
    pub held: Option<GatherKind>,
    pub shown: bool,
    pub running: bool,
}

impl WorldView {
    pub fn new(task: &TaskGraph) -> WorldView {
        WorldView {
            state: task.start(),
            robot_target: None,
            held: None,
            shown: false,
            running: false,
        }
    }

    /// Follows one event.
    pub fn apply(&mut self, event: &Event) {
        match *event {
            Event::PreviewStart => self.running = false,
            Event::PreviewEnd => self.running = true,
            Event::GatherStart { kind } => {
                self.held = Some(kind);
                self.shown = false;
            }
            Event::GatherDisplay { .. } => self.shown = true,
            Event::GatherEnd { .. } => {
                self.held = None;
                self.shown = false;
            }
            Event::RobotMotionStart { target, .. } => self.robot_target = Some(target),
            Event::Transition { to, .. } => {
                self.state = to;
                self.robot_target = None;
            }
            Event::EpisodeEnd { .. } | Event::Aborted { .. } => {
                self.running = false;
                self.held = None;
            }
            Event::HumanPress { .. }
            | Event::Mistake { .. }
            | Event::RobotPress { .. }
            | Event::Shown { .. } => {}
        }
    }

    /// Whether the display of `kind` is on the screen.
    pub fn showing(&self, kind: GatherKind) -> bool {
        self.held == Some(kind) && self.shown
    }
}

/// The participant's own belief at one moment, as logged with its decisions.
#[derive(Debug, Clone, PartialEq)]
pub struct BeliefSnapshot {
    /// Distribution over the state it thinks it is in (sorted by state, sums to 1).
    pub states: Vec<(StateId, f64)>,
    /// μ_s: the most probable state.
    pub mu_s: StateId,
    /// α_s: its probability.
    pub alpha_s: f64,
    /// The chosen path (edges from some state to the goal).
    pub path: Vec<EdgeId>,
    /// Remembered buttons with their confidence now.
    pub memory: Vec<(EdgeId, Colour, f64)>,
    /// The robot's target, if it has seen it.
    pub robot_target: Option<Colour>,
}

/// One decision of the participant: what it did and what it could have done.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// The action taken, or `None` for waiting (for the robot).
    pub chosen: Option<HumanAction>,
    /// Probability of each of the 12 actions given that it acts now (sums to 1).
    pub policy: [f64; HumanAction::COUNT],
    /// Probability that it chose to wait instead.
    pub p_wait: f64,
    /// Its belief when deciding.
    pub belief: BeliefSnapshot,
}

/// The joint distribution of a decision: each of the 12 actions, and waiting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActionPolicy {
    /// Probability of each action (not conditioned on acting).
    pub joint: [f64; HumanAction::COUNT],
    pub p_wait: f64,
}

impl ActionPolicy {
    /// `joint` and `p_wait` scaled to add up to one (numerical tidying of a policy built up
    /// in parts).
    pub fn tidy(mut joint: [f64; HumanAction::COUNT], mut p_wait: f64) -> ActionPolicy {
        let total: f64 = joint.iter().sum::<f64>() + p_wait;
        if total > 0.0 {
            for v in joint.iter_mut() {
                *v /= total;
            }
            p_wait /= total;
        }
        ActionPolicy { joint, p_wait }
    }

    /// The distribution given that it acts now (all zero if it surely waits).
    pub fn given_acting(&self) -> [f64; HumanAction::COUNT] {
        let acting = 1.0 - self.p_wait;
        let mut out = [0.0; HumanAction::COUNT];
        if acting > 0.0 {
            for (o, j) in out.iter_mut().zip(self.joint.iter()) {
                // 1 − p_wait may round below the only action's share: never above one.
                *o = (j / acting).min(1.0);
            }
        }
        out
    }

    /// The action a uniform draw `u` in [0, 1) picks from the joint distribution (`None`:
    /// waiting); a distribution that cannot wait takes its last possible action when rounding
    /// leaves `u` beyond the total.
    pub fn pick(&self, u: f64) -> Option<HumanAction> {
        let mut acc = 0.0;
        for (i, &p) in self.joint.iter().enumerate() {
            acc += p;
            if u < acc {
                return HumanAction::from_index(i);
            }
        }
        if self.p_wait <= 0.0 {
            return self
                .joint
                .iter()
                .enumerate()
                .rev()
                .find(|(_, p)| **p > 0.0)
                .and_then(|(i, _)| HumanAction::from_index(i));
        }
        None
    }
}

/// The delays a person's timing draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delay {
    /// From the previous action (or the preview end) to the next.
    Act,
    /// From hearing the robot's press to the next action.
    Reaction,
    /// Reading a gathering display before releasing its button.
    Read(GatherKind),
    /// Until it reconsiders while waiting.
    Recheck,
}

/// A simulated participant model.
pub trait Person {
    /// A new episode of `task` begins: it is at the start and remembers nothing of the task.
    fn begin_episode(&mut self, task: &TaskGraph);
    /// The episode ended with `mistakes` (a model that learns over the session does so here).
    fn end_episode(&mut self, task: &TaskGraph, mistakes: u32) {
        let _ = (task, mistakes);
    }
    /// It perceives `event` (the world as it is after the event is `view`).
    fn perceive(&mut self, task: &TaskGraph, view: &WorldView, t_ns: u64, event: &Event);
    /// What it would do if it decided at `t_ns`, exactly; nothing changes.
    fn policy(&self, task: &TaskGraph, t_ns: u64) -> ActionPolicy;
    /// It decided at `t_ns` and chose `chosen` (`None`: to wait): what the choice changes in it.
    fn commit(&mut self, task: &TaskGraph, t_ns: u64, chosen: Option<HumanAction>);
    /// A uniform number in [0, 1) from its own stream.
    fn uniform(&mut self) -> f64;
    /// A delay of its timing, drawn from its own stream.
    fn delay_ns(&mut self, delay: Delay) -> u64;
    /// Its belief now.
    fn snapshot(&self, t_ns: u64) -> BeliefSnapshot;
    /// Restarts its random stream from `seed` (the ideal observer's particles diverge so).
    fn reseed(&mut self, seed: u64);

    /// Decides at `t_ns`: draws from its policy and commits to the choice.
    fn decide(&mut self, task: &TaskGraph, t_ns: u64) -> Decision {
        let policy = self.policy(task, t_ns);
        let chosen = policy.pick(self.uniform());
        self.commit(task, t_ns, chosen);
        Decision {
            chosen,
            policy: policy.given_acting(),
            p_wait: policy.p_wait,
            belief: self.snapshot(t_ns),
        }
    }
}

/// A uniform draw in [0, 1) from `rng` (the one way every model draws its decisions).
pub(crate) fn uniform(rng: &mut impl Rng) -> f64 {
    rng.random()
}

/// A preset's parameter varied for one drawn person by a uniform factor in
/// [1 − `spread`, 1 + `spread`).
pub(crate) fn vary_uniform(rng: &mut impl Rng, x: f64, spread: f64) -> f64 {
    x * (1.0 + spread * (rng.random::<f64>() * 2.0 - 1.0))
}

/// A preset's parameter varied for one drawn person by a log-normal factor, e^(σz) with the
/// standard normal z kept within ±2.
pub(crate) fn vary_log_normal(rng: &mut impl Rng, x: f64, sigma: f64) -> f64 {
    use rand_distr::{Distribution, StandardNormal};
    let z: f64 = StandardNormal.sample(rng);
    x * (sigma * z.clamp(-2.0, 2.0)).exp()
}

/// The wait until it reconsiders while waiting: exponential with mean `recheck_ms`, between
/// 50 ms and 30 s.
pub(crate) fn recheck_ns(rng: &mut impl Rng, recheck_ms: f64) -> u64 {
    use rand_distr::{Distribution, Exp};
    let mean_s = recheck_ms.max(1.0) / 1e3;
    let s = Exp::new(1.0 / mean_s).map_or(mean_s, |d| d.sample(rng));
    (s.clamp(0.05, 30.0) * 1e9) as u64
}

/// A belief spread evenly over `candidates` (sorted by state), its most probable state and
/// that state's probability: what a model that holds a set of candidate states logs.
pub(crate) fn even_over(candidates: &[StateId]) -> (Vec<(StateId, f64)>, StateId, f64) {
    let n = candidates.len().max(1) as f64;
    let mut states: Vec<(StateId, f64)> = candidates.iter().map(|&s| (s, 1.0 / n)).collect();
    states.sort_by_key(|&(s, _)| s);
    let (mu_s, alpha_s) = states.first().copied().unwrap_or((StateId(0), 1.0));
    (states, mu_s, alpha_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_policy_given_acting_never_exceeds_one() {
        // 1 − (1 − look) rounds below look for many looks: the one action's share stays 1.
        for i in 1..1000 {
            let look = f64::from(i) / 1000.0 * 0.37;
            let mut joint = [0.0; HumanAction::COUNT];
            joint[HumanAction::Gather(GatherKind::State).index()] = look;
            let p = ActionPolicy {
                joint,
                p_wait: 1.0 - look,
            }
            .given_acting();
            assert!(p.iter().all(|&x| (0.0..=1.0).contains(&x)), "{look}: {p:?}");
            assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }
}
