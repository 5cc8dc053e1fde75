//! The simulated participant: a generative, memory-limited agent that plays the human side.
//!
//! It keeps its own belief in the terms of the paper's parametrisation: a distribution over the
//! state it thinks it is in (whose mode and mass are μ_s and α_s), the path it chose, up to
//! `n_mem` remembered buttons along it whose confidence decays with time, and what it knows of
//! the robot's current choice. It assumes it knows the shape of the graph (which states follow
//! which, and whose turn each is); the colours are what it must remember or gather.
//!
//! At every decision it scores its options with strategy-specific subjective costs, draws one
//! from a softmax, and returns the exact probability of every action it could have taken
//! together with a snapshot of its belief, so that the best possible predictor can be computed
//! from a log. Its mistakes come from forgotten or mis-recalled buttons (recall is right with
//! the item's confidence), from a wrong state belief, and from lapses (a random colour).
//!
//! Response times are log-normal: `ln(rt)` is normal with mean `ln(median)` and standard
//! deviation `sigma`, the shape commonly fitted to human choice reaction times.

use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp, LogNormal};

use crate::person::{ActionPolicy, Delay, Person, WorldView};
pub use crate::person::{BeliefSnapshot, Decision};
use crate::rules::{Event, GatherKind, HumanAction};
use crate::stats::softmax;
use crate::task::{Actor, Colour, EdgeId, StateId, TaskGraph};

/// A log-normal duration: median and log-space standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timing {
    pub median_ms: f64,
    pub sigma: f64,
}

impl Timing {
    const fn new(median_ms: f64, sigma: f64) -> Timing {
        Timing { median_ms, sigma }
    }

    fn sample_ns(&self, rng: &mut ChaCha8Rng) -> u64 {
        let ms = match LogNormal::new(self.median_ms.max(1e-3).ln(), self.sigma.max(0.0)) {
            Ok(d) => d.sample(rng),
            Err(_) => self.median_ms,
        };
        (ms.clamp(1.0, 60_000.0) * 1e6) as u64
    }
}

/// The label of a strategy; the numbers in [`ParticipantParams`] are what make it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Strategy {
    /// Gathers the task to plan ahead and tracks the robot at its branches.
    Planner,
    /// Relies on state gathering for the next button (the paper's participants 2-4).
    StateChecker,
    /// Gathers little, guesses more, makes more mistakes.
    Hurried,
    /// Half planner, half state checker (the paper's participant 5).
    Mixed,
    /// Anything else, from a config file.
    Custom,
}

impl Strategy {
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Planner => "planner",
            Strategy::StateChecker => "state_checker",
            Strategy::Hurried => "hurried",
            Strategy::Mixed => "mixed",
            Strategy::Custom => "custom",
        }
    }
}

/// What makes one simulated person. Costs and values are in units of one mistake.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticipantParams {
    pub strategy: Strategy,
    /// How many buttons it can hold in memory (paper: 4).
    pub n_mem: usize,
    /// Probability of encoding each button of its path during the 3 s preview.
    pub preview_encode_p: f64,
    /// Probability of encoding each button of its path during task gathering.
    pub task_encode_p: f64,
    /// Median time a button stays in memory; lifetimes are exponential, so after this time
    /// half the buttons are forgotten. A forgotten button is known to be forgotten.
    pub memory_half_life_s: f64,
    /// Probability that a button memorised from the task display is encoded with a wrong
    /// colour (and trusted all the same).
    pub confuse_p: f64,
    /// Subjective cost of task gathering.
    pub cost_task: f64,
    /// Subjective cost of state gathering.
    pub cost_state: f64,
    /// Subjective cost of robot gathering.
    pub cost_robot: f64,
    /// Gathering while waiting for the robot costs only this fraction (no time is lost).
    pub wait_cost_factor: f64,
    /// Value of task gathering per unknown future button of its path, per n_mem buttons.
    pub plan_value: f64,
    /// Value of seeing the robot's target at a robot branch.
    pub track_value: f64,
    /// Value of certainty about the state while waiting.
    pub state_value: f64,
    /// Softmax inverse temperature over the options.
    pub beta: f64,
    /// Probability that a press goes to a random colour (a slip).
    pub lapse_p: f64,
    /// Prefers the path with the fewest own presses (else a random path).
    pub prefers_short_paths: bool,
    /// From the previous action (or the preview end) to a press or a gathering start.
    pub act_rt: Timing,
    /// From hearing the robot's press to the next action.
    pub reaction_rt: Timing,
    /// Reading time of the task display before releasing.
    pub read_task: Timing,
    /// Reading time of the state display.
    pub read_state: Timing,
    /// Reading time of the robot display.
    pub read_robot: Timing,
    /// Mean time between reconsiderations while waiting for the robot.
    pub recheck_mean_ms: f64,
}

impl ParticipantParams {
    /// A participant who gathers the task to plan ahead and tracks the robot's branches.
    pub fn planner() -> ParticipantParams {
        ParticipantParams {
            strategy: Strategy::Planner,
            n_mem: 4,
            preview_encode_p: 0.6,
            task_encode_p: 0.9,
            memory_half_life_s: 20.0,
            confuse_p: 0.04,
            cost_task: 0.15,
            cost_state: 0.5,
            cost_robot: 0.05,
            wait_cost_factor: 0.3,
            plan_value: 0.8,
            track_value: 0.8,
            state_value: 0.8,
            beta: 20.0,
            lapse_p: 0.01,
            prefers_short_paths: true,
            act_rt: Timing::new(850.0, 0.35),
            reaction_rt: Timing::new(600.0, 0.3),
            read_task: Timing::new(1400.0, 0.3),
            read_state: Timing::new(500.0, 0.3),
            read_robot: Timing::new(450.0, 0.3),
            recheck_mean_ms: 1500.0,
        }
    }

    /// A participant who relies on state gathering (the paper's participants 2-4).
    pub fn state_checker() -> ParticipantParams {
        ParticipantParams {
            strategy: Strategy::StateChecker,
            preview_encode_p: 0.45,
            task_encode_p: 0.8,
            memory_half_life_s: 10.0,
            cost_task: 0.7,
            cost_state: 0.12,
            cost_robot: 0.3,
            plan_value: 0.3,
            track_value: 0.3,
            state_value: 1.0,
            prefers_short_paths: false,
            ..ParticipantParams::planner()
        }
    }

    /// A participant who gathers little and guesses more.
    pub fn hurried() -> ParticipantParams {
        ParticipantParams {
            strategy: Strategy::Hurried,
            n_mem: 3,
            preview_encode_p: 0.6,
            task_encode_p: 0.8,
            memory_half_life_s: 12.0,
            confuse_p: 0.08,
            cost_task: 0.5,
            cost_state: 0.7,
            cost_robot: 0.5,
            plan_value: 0.5,
            track_value: 0.5,
            state_value: 0.5,
            beta: 12.0,
            lapse_p: 0.03,
            act_rt: Timing::new(600.0, 0.35),
            read_task: Timing::new(1000.0, 0.3),
            ..ParticipantParams::planner()
        }
    }
}

/// One remembered button: the edge and the colour it recalls (wrong if it was confused at
/// encoding), how much it trusts it, and when it will be forgotten.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemoryItem {
    pub edge: EdgeId,
    pub colour: Colour,
    pub strength: f64,
    pub encoded_ns: u64,
    pub forgotten_at_ns: u64,
}

/// The simulated participant. See the module documentation.
#[derive(Debug, Clone)]
pub struct Participant {
    params: ParticipantParams,
    rng: ChaCha8Rng,
    states: Vec<(StateId, f64)>,
    path: Vec<EdgeId>,
    memory: Vec<MemoryItem>,
    robot_target: Option<Colour>,
    /// When it began to wait for the robot in its believed state.
    waiting_since_ns: Option<u64>,
    /// The colour of its last press and the edge it meant, to learn from a buzz.
    last_press: Option<(Colour, Option<EdgeId>)>,
}

/// How long one waits for a robot press before doubting the state belief.
const ROBOT_PATIENCE_NS: u64 = 7_000_000_000;

impl Participant {
    pub fn new(params: ParticipantParams, seed: u64) -> Participant {
        Participant {
            params,
            rng: ChaCha8Rng::seed_from_u64(seed),
            states: Vec::new(),
            path: Vec::new(),
            memory: Vec::new(),
            robot_target: None,
            waiting_since_ns: None,
            last_press: None,
        }
    }

    pub fn params(&self) -> &ParticipantParams {
        &self.params
    }

    /// A new episode of `task`: it knows it is at the start and remembers nothing of the task.
    pub fn begin_episode(&mut self, task: &TaskGraph) {
        self.states = vec![(task.start(), 1.0)];
        self.path.clear();
        self.memory.clear();
        self.robot_target = None;
        self.waiting_since_ns = None;
        self.last_press = None;
    }

    /// The whole task is on the screen (the preview, or task gathering).
    pub fn see_task(&mut self, task: &TaskGraph, t_ns: u64, preview: bool) {
        let p = if preview {
            self.params.preview_encode_p
        } else {
            self.params.task_encode_p
        };
        let from = self.mode().0;
        self.path = self.choose_path(task, from);
        let human_edges: Vec<EdgeId> = self
            .path
            .iter()
            .copied()
            .filter(|&e| task.edge(e).actor == Actor::Human)
            .take(self.params.n_mem)
            .collect();
        for e in human_edges {
            if self.rng.random_bool(p.clamp(0.0, 1.0)) {
                self.remember(task, e, t_ns, true);
            }
        }
    }

    /// The state display: the true state with its next actions.
    pub fn see_state(&mut self, task: &TaskGraph, state: StateId, t_ns: u64) {
        if self.mode().0 != state {
            self.waiting_since_ns = None;
        }
        self.states = vec![(state, 1.0)];
        for &e in task.outgoing(state) {
            if task.edge(e).actor == Actor::Human {
                // Read off the screen next to the current state: not confused.
                self.remember(task, e, t_ns, false);
            }
        }
    }

    /// The robot display: the button the robot is moving to, if it is moving.
    pub fn see_robot(&mut self, target: Option<Colour>) {
        if target.is_some() {
            self.robot_target = target;
        }
    }

    /// It heard the robot press a button: the believed state moves along the robot's edges,
    /// to the one it saw the robot go for, or to each branch alike if it did not see.
    pub fn hear_robot_press(&mut self, task: &TaskGraph) {
        let mut next: Vec<(StateId, f64)> = Vec::new();
        for &(s, p) in &self.states {
            if task.actor_at(s) != Some(Actor::Robot) {
                continue;
            }
            let known = self
                .robot_target
                .and_then(|c| task.transition(s, Actor::Robot, c));
            match known {
                Some(e) => add_mass(&mut next, task.edge(e).to, p),
                None => {
                    let out = task.outgoing(s);
                    for &e in out {
                        add_mass(&mut next, task.edge(e).to, p / out.len() as f64);
                    }
                }
            }
        }
        if next.is_empty() {
            // It thought it was its own turn: any robot transition could have happened.
            for e in task.edges().iter().filter(|e| e.actor == Actor::Robot) {
                add_mass(&mut next, e.to, 1.0);
            }
        }
        self.states = normalised(next);
        self.robot_target = None;
        self.waiting_since_ns = None;
    }

    /// The outcome of its own press: a transition (no buzz) or a mistake (the board buzzes).
    pub fn press_outcome(&mut self, task: &TaskGraph, colour: Colour, mistake: bool) {
        let mut next: Vec<(StateId, f64)> = Vec::new();
        for &(s, p) in &self.states {
            match (task.transition(s, Actor::Human, colour), mistake) {
                (Some(e), false) => add_mass(&mut next, task.edge(e).to, p),
                (None, true) => add_mass(&mut next, s, p),
                _ => {}
            }
        }
        if next.is_empty() {
            if mistake {
                next = self.states.clone();
            } else {
                for e in task.edges().iter() {
                    if e.actor == Actor::Human && e.colour == colour {
                        add_mass(&mut next, e.to, 1.0);
                    }
                }
            }
        }
        self.states = normalised(next);
        self.waiting_since_ns = None;
        if let Some((c, meant)) = self.last_press.take() {
            if mistake {
                // Its recall (or its state) was wrong: trust that memory less.
                for m in self
                    .memory
                    .iter_mut()
                    .filter(|m| Some(m.edge) == meant || m.colour == c)
                {
                    m.strength *= 0.3;
                }
            } else if let Some(e) = meant {
                self.memory.retain(|m| m.edge != e);
            }
        }
    }

    /// The remembered item of `edge` that is still alive at `t_ns`.
    fn alive(&self, edge: EdgeId, t_ns: u64) -> Option<&MemoryItem> {
        self.memory
            .iter()
            .find(|m| m.edge == edge)
            .filter(|m| t_ns < m.forgotten_at_ns)
    }

    /// The exact distribution of its decision at `t_ns` (see the module documentation).
    pub fn policy_at(&self, task: &TaskGraph, t_ns: u64) -> ActionPolicy {
        let (mu, alpha_s) = self.mode();
        let prm = &self.params;
        // Options: 0 press, 1 task, 2 state, 3 robot, 4 wait.
        let mut utility = [f64::NEG_INFINITY; 5];
        let mut colours = [1.0 / 9.0; 9];
        match task.actor_at(mu) {
            Some(Actor::Human) => {
                let target = self.next_edge_at(task, mu, t_ns);
                let k = target.map_or(0.0, |e| self.confidence(e, t_ns));
                // What it believes is right: its recalled colour (which may be wrong).
                let recalled = target.and_then(|e| self.alive(e, t_ns)).map(|m| m.colour);
                if let Some(c) = recalled {
                    colours = [(1.0 - k) / 8.0; 9];
                    colours[c.index()] = k;
                }
                for c in colours.iter_mut() {
                    *c = (1.0 - prm.lapse_p) * *c + prm.lapse_p / 9.0;
                }
                let right = recalled.map_or(1.0 / 9.0, |c| colours[c.index()]);
                let unknown = self.unknown_future(task, mu, t_ns, true);
                utility[0] = -(1.0 - alpha_s * right);
                utility[1] = -prm.cost_task - (1.0 - alpha_s)
                    + prm.plan_value * unknown as f64 / prm.n_mem as f64;
                utility[2] = -prm.cost_state;
                utility[3] = -prm.cost_robot - 1.0;
            }
            Some(Actor::Robot) => {
                let since = self.waiting_since_ns.unwrap_or(t_ns);
                let waited = t_ns.saturating_sub(since);
                let doubt = if waited > ROBOT_PATIENCE_NS {
                    ((waited - ROBOT_PATIENCE_NS) as f64 / 3e9).min(2.0)
                } else {
                    0.0
                };
                let branches = task.outgoing(mu).len();
                let unknown = self.unknown_future(task, mu, t_ns, false);
                let f = prm.wait_cost_factor;
                utility[0] = -1.5;
                utility[1] =
                    prm.plan_value * unknown as f64 / prm.n_mem as f64 - prm.cost_task * f - 0.25;
                utility[2] = (1.0 - alpha_s) * prm.state_value + doubt - prm.cost_state * f - 0.1;
                utility[3] = if branches > 1 && self.robot_target.is_none() {
                    prm.track_value * (1.0 - 1.0 / branches as f64) - prm.cost_robot
                } else {
                    -prm.cost_robot - 0.6
                };
                utility[4] = 0.0;
            }
            None => {
                // It believes the task is done; the longer nothing happens, the more it doubts.
                let since = self.waiting_since_ns.unwrap_or(t_ns);
                let doubt = (t_ns.saturating_sub(since) as f64 / 2e9).min(3.0);
                utility[2] = doubt - prm.cost_state;
                utility[4] = 0.0;
            }
        }
        let share = softmax(&utility, prm.beta);
        let mut joint = [0.0; HumanAction::COUNT];
        for (i, c) in colours.iter().enumerate() {
            joint[i] = share[0] * c;
        }
        joint[9] = share[1];
        joint[10] = share[2];
        joint[11] = share[3];
        ActionPolicy {
            joint,
            p_wait: share[4],
        }
    }

    /// What deciding at `t_ns` changes: forgotten buttons are gone, waiting for the robot
    /// has begun, and a press remembers which edge it meant (to learn from a buzz).
    fn commit_choice(&mut self, task: &TaskGraph, t_ns: u64, chosen: Option<HumanAction>) {
        let meant = self.next_edge_at(task, self.mode().0, t_ns);
        self.memory.retain(|m| t_ns < m.forgotten_at_ns);
        let mu = self.mode().0;
        match task.actor_at(mu) {
            Some(Actor::Human) => self.waiting_since_ns = None,
            Some(Actor::Robot) | None => {
                self.waiting_since_ns.get_or_insert(t_ns);
            }
        }
        if let Some(HumanAction::Press(c)) = chosen {
            self.last_press = Some((c, meant));
        }
    }

    /// Decides what to do at `t_ns` and returns the decision with its full distribution.
    pub fn decide(&mut self, task: &TaskGraph, t_ns: u64) -> Decision {
        Person::decide(self, task, t_ns)
    }

    /// A response time before the next action.
    pub fn act_delay_ns(&mut self) -> u64 {
        self.params.act_rt.sample_ns(&mut self.rng)
    }

    /// A reaction time after hearing the robot.
    pub fn reaction_delay_ns(&mut self) -> u64 {
        self.params.reaction_rt.sample_ns(&mut self.rng)
    }

    /// How long it reads a gathering display before releasing the button.
    pub fn read_time_ns(&mut self, kind: GatherKind) -> u64 {
        let timing = match kind {
            GatherKind::Task => self.params.read_task,
            GatherKind::State => self.params.read_state,
            GatherKind::Robot => self.params.read_robot,
        };
        timing.sample_ns(&mut self.rng)
    }

    /// Time until it reconsiders while waiting.
    pub fn recheck_delay_ns(&mut self) -> u64 {
        let mean_s = self.params.recheck_mean_ms.max(1.0) / 1e3;
        let s = Exp::new(1.0 / mean_s).map_or(mean_s, |d| d.sample(&mut self.rng));
        (s.clamp(0.05, 30.0) * 1e9) as u64
    }

    /// Its belief now.
    pub fn snapshot(&self, t_ns: u64) -> BeliefSnapshot {
        let (mu_s, alpha_s) = self.mode();
        BeliefSnapshot {
            states: self.states.clone(),
            mu_s,
            alpha_s,
            path: self.path.clone(),
            memory: self
                .memory
                .iter()
                .map(|m| (m.edge, m.colour, self.confidence(m.edge, t_ns)))
                .collect(),
            robot_target: self.robot_target,
        }
    }

    fn mode(&self) -> (StateId, f64) {
        self.states.iter().copied().fold(
            (StateId(0), -1.0),
            |best, (s, p)| if p > best.1 { (s, p) } else { best },
        )
    }

    fn remember(&mut self, task: &TaskGraph, edge: EdgeId, t_ns: u64, confusable: bool) {
        self.memory.retain(|m| m.edge != edge);
        if self.memory.len() >= self.params.n_mem {
            // Forget the oldest.
            if let Some(oldest) = (0..self.memory.len()).min_by_key(|&i| self.memory[i].encoded_ns)
            {
                self.memory.remove(oldest);
            }
        }
        if self.params.n_mem > 0 {
            let mut colour = task.edge(edge).colour;
            if confusable && self.rng.random_bool(self.params.confuse_p.clamp(0.0, 1.0)) {
                let k = self.rng.random_range(1..9);
                colour = Colour::ALL[(colour.index() + k) % 9];
            }
            // Exponential lifetime with median memory_half_life_s.
            let u: f64 = self.rng.random_range(f64::EPSILON..1.0);
            let life_s = self.params.memory_half_life_s.max(1e-3) * (-u.log2());
            let life_ns = (life_s.min(1e6) * 1e9) as u64;
            self.memory.push(MemoryItem {
                edge,
                colour,
                strength: 1.0,
                encoded_ns: t_ns,
                forgotten_at_ns: t_ns.saturating_add(life_ns),
            });
        }
    }

    fn confidence(&self, edge: EdgeId, t_ns: u64) -> f64 {
        self.memory
            .iter()
            .find(|m| m.edge == edge)
            .filter(|m| t_ns < m.forgotten_at_ns)
            .map_or(0.0, |m| m.strength)
    }

    /// The edge it means to press in `state` at `t_ns`: the only one, the one on its path, or
    /// the one it remembers best.
    fn next_edge_at(&self, task: &TaskGraph, state: StateId, t_ns: u64) -> Option<EdgeId> {
        let out = task.outgoing(state);
        if out.len() == 1 {
            return Some(out[0]);
        }
        if let Some(&e) = self.path.iter().find(|&&e| task.edge(e).from == state) {
            return Some(e);
        }
        out.iter()
            .copied()
            .filter(|&e| self.alive(e, t_ns).is_some())
            .max_by(|&a, &b| {
                let (ca, cb) = (
                    self.confidence(a, u64::MAX / 2),
                    self.confidence(b, u64::MAX / 2),
                );
                ca.total_cmp(&cb)
            })
    }

    /// How many of the next `n_mem` human buttons from `state` along its path it does not
    /// know well (confidence below one half); a state off its path counts as all unknown.
    fn unknown_future(
        &self,
        task: &TaskGraph,
        state: StateId,
        t_ns: u64,
        skip_first: bool,
    ) -> usize {
        let n = self.params.n_mem;
        let Some(start) = self.path.iter().position(|&e| task.edge(e).from == state) else {
            if task.outgoing(state).len() == 1 && task.actor_at(state) == Some(Actor::Robot) {
                // Unplanned, but the way on is clear: plan from the next state.
                let next = task.edge(task.outgoing(state)[0]).to;
                if next != task.goal() && self.path.iter().any(|&e| task.edge(e).from == next) {
                    return self.unknown_future(task, next, t_ns, false);
                }
            }
            return n;
        };
        self.path[start..]
            .iter()
            .copied()
            .filter(|&e| task.edge(e).actor == Actor::Human)
            .skip(usize::from(
                skip_first && task.actor_at(state) == Some(Actor::Human),
            ))
            .take(n)
            .filter(|&e| self.confidence(e, t_ns) < 0.5)
            .count()
    }

    /// A path from `from` to the goal: the one with the fewest own presses (ties at random)
    /// for a participant who prefers short paths, else a random one.
    fn choose_path(&mut self, task: &TaskGraph, from: StateId) -> Vec<EdgeId> {
        let presses = task.own_presses();
        let mut path = Vec::new();
        let mut at = from;
        while at != task.goal() {
            let out = task.outgoing(at);
            let options: Vec<EdgeId> = if self.params.prefers_short_paths {
                let best = out
                    .iter()
                    .map(|&e| {
                        let edge = task.edge(e);
                        presses[edge.to.index()] + usize::from(edge.actor == Actor::Human)
                    })
                    .min()
                    .unwrap_or(0);
                out.iter()
                    .copied()
                    .filter(|&e| {
                        let edge = task.edge(e);
                        presses[edge.to.index()] + usize::from(edge.actor == Actor::Human) == best
                    })
                    .collect()
            } else {
                out.to_vec()
            };
            if options.is_empty() {
                break;
            }
            let e = options[self.rng.random_range(0..options.len())];
            path.push(e);
            at = task.edge(e).to;
        }
        path
    }
}

impl Person for Participant {
    fn begin_episode(&mut self, task: &TaskGraph) {
        Participant::begin_episode(self, task);
    }

    fn perceive(&mut self, task: &TaskGraph, view: &WorldView, t_ns: u64, event: &Event) {
        match *event {
            Event::PreviewEnd => self.see_task(task, t_ns, true),
            // A display it asked for, or one the SA arbiter showed it unasked.
            Event::GatherDisplay { kind } | Event::Shown { kind } => match kind {
                GatherKind::Task => self.see_task(task, t_ns, false),
                GatherKind::State => self.see_state(task, view.state, t_ns),
                GatherKind::Robot => self.see_robot(view.robot_target),
            },
            // The robot display updates live.
            Event::RobotMotionStart { target, .. } if view.showing(GatherKind::Robot) => {
                self.see_robot(Some(target));
            }
            Event::Mistake { colour, .. } => self.press_outcome(task, colour, true),
            Event::Transition {
                actor, edge, to, ..
            } => match actor {
                Actor::Human => self.press_outcome(task, task.edge(edge).colour, false),
                // The state display updates live; otherwise it only hears the press.
                Actor::Robot if view.showing(GatherKind::State) => self.see_state(task, to, t_ns),
                Actor::Robot => self.hear_robot_press(task),
            },
            _ => {}
        }
    }

    fn policy(&self, task: &TaskGraph, t_ns: u64) -> ActionPolicy {
        self.policy_at(task, t_ns)
    }

    fn commit(&mut self, task: &TaskGraph, t_ns: u64, chosen: Option<HumanAction>) {
        self.commit_choice(task, t_ns, chosen);
    }

    fn uniform(&mut self) -> f64 {
        crate::person::uniform(&mut self.rng)
    }

    fn delay_ns(&mut self, delay: Delay) -> u64 {
        match delay {
            Delay::Act => self.act_delay_ns(),
            Delay::Reaction => self.reaction_delay_ns(),
            Delay::Read(kind) => self.read_time_ns(kind),
            Delay::Recheck => self.recheck_delay_ns(),
        }
    }

    fn snapshot(&self, t_ns: u64) -> BeliefSnapshot {
        Participant::snapshot(self, t_ns)
    }

    fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }
}

fn add_mass(dist: &mut Vec<(StateId, f64)>, state: StateId, p: f64) {
    match dist.iter_mut().find(|(s, _)| *s == state) {
        Some((_, q)) => *q += p,
        None => dist.push((state, p)),
    }
}

fn normalised(mut dist: Vec<(StateId, f64)>) -> Vec<(StateId, f64)> {
    dist.retain(|&(_, p)| p > 0.0);
    let total: f64 = dist.iter().map(|&(_, p)| p).sum();
    if total > 0.0 {
        for (_, p) in dist.iter_mut() {
            *p /= total;
        }
    }
    dist.sort_by_key(|&(s, _)| s);
    dist
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    fn diamond() -> TaskGraph {
        crate::task::fixtures::diamond()
    }

    #[test]
    fn an_unseen_robot_branch_splits_the_state_belief() {
        let task = diamond();
        let mut p = Participant::new(ParticipantParams::planner(), 1);
        p.begin_episode(&task);
        p.hear_robot_press(&task);
        let b = p.snapshot(0);
        assert_eq!(b.states, vec![(StateId(1), 0.5), (StateId(2), 0.5)]);
        assert_eq!(b.alpha_s, 0.5);
    }

    #[test]
    fn a_seen_robot_target_keeps_the_state_certain() {
        let task = diamond();
        let mut p = Participant::new(ParticipantParams::planner(), 1);
        p.begin_episode(&task);
        p.see_robot(Some(Colour::Red));
        p.hear_robot_press(&task);
        assert_eq!(p.snapshot(0).states, vec![(StateId(2), 1.0)]);
        assert_eq!(p.snapshot(0).robot_target, None);
    }

    #[test]
    fn state_gathering_makes_state_and_next_button_certain() {
        let task = diamond();
        let mut p = Participant::new(ParticipantParams::state_checker(), 1);
        p.begin_episode(&task);
        p.hear_robot_press(&task);
        p.see_state(&task, StateId(2), 5 * S);
        let b = p.snapshot(5 * S);
        assert_eq!(b.states, vec![(StateId(2), 1.0)]);
        assert_eq!(b.memory, vec![(EdgeId(3), Colour::LightBlue, 1.0)]);
        // Now pressing is by far its best option.
        let d = p.decide(&task, 5 * S);
        let right = d.policy[Colour::LightBlue.index()];
        assert!(right > 0.8, "{:?}", d.policy);
        assert!((d.policy.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn half_the_buttons_are_forgotten_after_the_half_life() {
        let task = diamond();
        let params = ParticipantParams::planner();
        let hl = (params.memory_half_life_s * 1e9) as u64;
        let mut p = Participant::new(params, 1);
        let mut alive = 0;
        for _ in 0..4000 {
            p.begin_episode(&task);
            p.see_state(&task, StateId(1), 0);
            assert_eq!(p.confidence(EdgeId(2), 0), 1.0);
            alive += usize::from(p.confidence(EdgeId(2), hl) > 0.0);
        }
        assert!((1850..2150).contains(&alive), "{alive} of 4000");
    }

    #[test]
    fn after_a_split_it_prefers_to_gather_over_guessing() {
        let task = diamond();
        let mut p = Participant::new(ParticipantParams::state_checker(), 1);
        p.begin_episode(&task);
        p.hear_robot_press(&task);
        let d = p.decide(&task, 4 * S);
        let press: f64 = d.policy[..9].iter().sum();
        assert!(d.policy[10] > press, "{:?}", d.policy);
    }

    #[test]
    fn a_buzz_keeps_the_state_and_weakens_the_memory() {
        let task = diamond();
        let mut p = Participant::new(ParticipantParams::planner(), 1);
        p.begin_episode(&task);
        p.see_state(&task, StateId(1), 0);
        p.last_press = Some((Colour::Purple, Some(EdgeId(2))));
        p.press_outcome(&task, Colour::Red, true);
        assert_eq!(p.snapshot(0).states, vec![(StateId(1), 1.0)]);
        assert!(p.confidence(EdgeId(2), 0) < 0.5);
    }
}
