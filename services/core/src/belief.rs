//! The paper's model-based online belief filter (sections II and III.C): a distribution p(θ)
//! over the parameters θ = (μ_s, α_s, T_H, α_T, μ_R) of the human's belief, kept as exact
//! weighted hypotheses and updated by every event of the sequenced stream.
//!
//! One hypothesis holds the human's most probable state μ_s and its probability α_s, the
//! buttons the human knows (edges with their confidence α_T,i, at most `n_mem`: the chosen
//! path C_T enters through which buttons a task observation puts there), and whether the human
//! knows the robot's current choice (μ_R). The parametrised human belief is
//! q(s | θ) = α_s at μ_s and (1 − α_s) spread evenly over the other states.
//!
//! Updates (see `services/core/docs/belief-filter.md` for the reading of each):
//! - task display (the 3 s preview, task gathering): the human picks a path from μ_s, each
//!   branch alike, and knows the first `n_mem` human buttons along it (Eq. 1, reliable);
//! - state display: μ_s and the next buttons become the true ones, α_s = 1 (Eq. 1);
//! - robot display while the arm moves: μ_R becomes the true target (Eq. 1);
//! - the robot's press sound: weighted by p(o | θ) = Σ_s q(s | θ) [s is a robot state]
//!   (Eq. 1), then moved through p(a_R | μ_R) (Eq. 4): to the seen target, or split evenly
//!   over the robot's branches, each split lowering α_s;
//! - a human action: weighted by its softmax probability p(a_H | θ) ∝ exp(τ Q) (Eq. 2–3);
//!   then the transition the human expects (Eq. 4), or the buzz of a mistake (state kept).
//!
//! Hypotheses equal in every parameter are merged after each update; past
//! `max_hypotheses` only the heaviest are kept (the bounded approximation for large tasks).
//! Nothing allocates after [`BeliefFilter::start_episode`], and the same events give the same
//! outputs bit for bit.

use nalgebra::DMatrix;

use crate::q::{QContext, QModel};
use crate::rules::{Event, GatherKind, HumanAction};
use crate::task::{Actor, Colour, EdgeId, StateId, TaskGraph};

/// The most buttons a hypothesis can hold (the paper varies n_mem from 2 to 8).
pub const MAX_MEM: usize = 8;

/// All hyperparameters of the filter. Defaults are the paper's (III.C).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// Buttons the human can remember (paper: 4).
    pub n_mem: usize,
    /// Rationality: p(a | θ) ∝ exp(τ Q(a, θ)) (paper: 3).
    pub tau: f64,
    /// Discount of the future benefit of task gathering (paper: 0.5).
    pub gamma: f64,
    /// The error-to-time weight w (paper: "w = 3/s"); see `cost_unit` for how it is read.
    pub w: f64,
    /// How gathering delays become costs.
    pub cost_unit: CostUnit,
    /// Display delays (paper: task 0.5 s, state 1 s, robot 0 s).
    pub task_delay_s: f64,
    pub state_delay_s: f64,
    pub robot_delay_s: f64,
    /// Which action-value function.
    pub q_model: QModel,
    /// How the paper's task-gathering term `α_s(1 + γ α_T,2)` is read (paper Q only).
    pub task_term: TaskTerm,
    /// Weigh hypotheses by how expected the robot's sound was under them (Eq. 1); off, the
    /// sound only moves the state belief (Eq. 4).
    pub sound_evidence: bool,
    /// The human hears the buzz of a mistake and sees that a press worked, and updates α_s.
    pub press_feedback: bool,
    /// Median time a remembered button lasts; `None`: buttons are never forgotten (paper).
    pub memory_half_life_s: Option<f64>,
    /// Past this many hypotheses, only the heaviest are kept.
    pub max_hypotheses: usize,
    /// Lesion: gathering is ignored (no observation, no action evidence).
    pub ignore_gathering: bool,
    /// Lesion: the human always knows the true state (α_s = 1 at the true state).
    pub knows_true_state: bool,
    /// Mean time of one human press and of one robot press, for the cost-to-go Q.
    pub press_s: f64,
    pub robot_press_s: f64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        FilterConfig {
            n_mem: 4,
            tau: 3.0,
            gamma: 0.5,
            w: 3.0,
            cost_unit: CostUnit::SecondsPerError,
            task_delay_s: 0.5,
            state_delay_s: 1.0,
            robot_delay_s: 0.0,
            q_model: QModel::Paper,
            task_term: TaskTerm::UncertaintyRemoved,
            sound_evidence: true,
            press_feedback: true,
            memory_half_life_s: None,
            max_hypotheses: 512,
            ignore_gathering: false,
            knows_true_state: false,
            press_s: 1.0,
            robot_press_s: 4.0,
        }
    }
}

/// The reading of the paper's `Q(task) = α_s(1 + γ α_T,2) − c_task`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskTerm {
    /// `α_s(1 + γ(1 − α_T,2)) − c_task`: the bonus is the future uncertainty removed (default).
    UncertaintyRemoved,
    /// `α_s(1 + γ α_T,2) − c_task`, as printed.
    Literal,
}

/// How the paper's "w = 3/s" turns a delay into a cost in units of one mistake.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CostUnit {
    /// w seconds cost as much as one mistake: cost = delay / w (default; with w = 3 a 1 s
    /// state gathering costs 1/3, which reproduces the paper's Fig. 4 predictions).
    SecondsPerError,
    /// One second costs w mistakes: cost = delay × w (the literal "3/s"; it makes every
    /// gathering at a state where the human could progress cost more than pressing blind).
    ErrorsPerSecond,
}

impl FilterConfig {
    /// The cost (in mistakes) of a gathering action's delay.
    pub fn cost(&self, kind: GatherKind) -> f64 {
        let delay = match kind {
            GatherKind::Task => self.task_delay_s,
            GatherKind::State => self.state_delay_s,
            GatherKind::Robot => self.robot_delay_s,
        };
        self.time_cost(delay)
    }

    /// The cost of `seconds` of time, in mistakes.
    pub fn time_cost(&self, seconds: f64) -> f64 {
        match self.cost_unit {
            CostUnit::SecondsPerError => seconds / self.w.max(1e-9),
            CostUnit::ErrorsPerSecond => seconds * self.w,
        }
    }

    /// Checks the ranges; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        if !(1..=MAX_MEM).contains(&self.n_mem) {
            return Err(format!("n_mem = {} must lie in 1..={MAX_MEM}", self.n_mem));
        }
        for (key, v) in [
            ("tau", self.tau),
            ("gamma", self.gamma),
            ("w", self.w),
            ("task_delay_s", self.task_delay_s),
            ("state_delay_s", self.state_delay_s),
            ("robot_delay_s", self.robot_delay_s),
            ("press_s", self.press_s),
            ("robot_press_s", self.robot_press_s),
        ] {
            if !v.is_finite() || v < 0.0 {
                return Err(format!("{key} = {v} must be a finite number >= 0"));
            }
        }
        if self.w <= 0.0 {
            return Err("w must be > 0".into());
        }
        if self.max_hypotheses < 1 {
            return Err("max_hypotheses must be at least 1".into());
        }
        if let Some(hl) = self.memory_half_life_s
            && (!hl.is_finite() || hl <= 0.0)
        {
            return Err(format!("memory_half_life_s = {hl} must be > 0"));
        }
        Ok(())
    }
}

/// The buttons one hypothesis says the human knows, in edge order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Known {
    len: u8,
    edges: [u16; MAX_MEM],
    since_ns: [u64; MAX_MEM],
}

impl Known {
    const EMPTY: Known = Known {
        len: 0,
        edges: [0; MAX_MEM],
        since_ns: [0; MAX_MEM],
    };

    pub(crate) fn iter(&self) -> impl Iterator<Item = (EdgeId, u64)> + '_ {
        (0..usize::from(self.len)).map(|i| (EdgeId(self.edges[i]), self.since_ns[i]))
    }

    fn position(&self, e: EdgeId) -> Option<usize> {
        self.edges[..usize::from(self.len)]
            .iter()
            .position(|&x| x == e.0)
    }

    pub(crate) fn contains(&self, e: EdgeId) -> Option<u64> {
        self.position(e).map(|i| self.since_ns[i])
    }

    fn remove(&mut self, e: EdgeId) {
        if let Some(i) = self.position(e) {
            let n = usize::from(self.len);
            self.edges.copy_within(i + 1..n, i);
            self.since_ns.copy_within(i + 1..n, i);
            // Clear the vacated slot: equal sets must compare equal, whole arrays included.
            self.edges[n - 1] = 0;
            self.since_ns[n - 1] = 0;
            self.len -= 1;
        }
    }

    /// Adds (or refreshes) `e`; when full, the oldest is forgotten.
    fn insert(&mut self, e: EdgeId, t_ns: u64, capacity: usize) {
        self.remove(e);
        if usize::from(self.len) >= capacity {
            let n = usize::from(self.len);
            if n == 0 {
                return;
            }
            let oldest = (0..n)
                .min_by_key(|&i| (self.since_ns[i], self.edges[i]))
                .unwrap_or(0);
            self.remove(EdgeId(self.edges[oldest]));
        }
        // Keep edge order so that equal sets compare equal.
        let n = usize::from(self.len);
        let at = self.edges[..n].iter().position(|&x| x > e.0).unwrap_or(n);
        self.edges.copy_within(at..n, at + 1);
        self.since_ns.copy_within(at..n, at + 1);
        self.edges[at] = e.0;
        self.since_ns[at] = t_ns;
        self.len += 1;
    }
}

/// One weighted hypothesis θ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Hypothesis {
    pub(crate) weight: f64,
    pub(crate) mu_s: StateId,
    pub(crate) alpha_s: f64,
    pub(crate) robot_known: bool,
    pub(crate) known: Known,
}

impl Hypothesis {
    fn same_parameters(&self, other: &Hypothesis) -> bool {
        self.mu_s == other.mu_s
            && self.alpha_s.to_bits() == other.alpha_s.to_bits()
            && self.robot_known == other.robot_known
            && self.known == other.known
    }

    fn order(&self, other: &Hypothesis) -> std::cmp::Ordering {
        self.mu_s
            .cmp(&other.mu_s)
            .then(self.alpha_s.total_cmp(&other.alpha_s))
            .then(self.robot_known.cmp(&other.robot_known))
            .then(self.known.len.cmp(&other.known.len))
            .then(self.known.edges.cmp(&other.known.edges))
            .then(self.known.since_ns.cmp(&other.known.since_ns))
    }
}

/// Tables of one task, computed once per episode.
#[derive(Debug, Clone, Default)]
pub(crate) struct TaskTables {
    /// For each state, the human edge of each colour.
    pub(crate) human_edge: Vec<[Option<EdgeId>; 9]>,
    /// How many states have a human edge of each colour.
    human_colour_states: [usize; 9],
    /// The distinct targets of the human edges of each colour.
    colour_targets: Vec<Vec<StateId>>,
    pub(crate) robot_states: usize,
    /// The most probable states after a robot press from an unknown robot state, and their
    /// probability (the robot picks uniformly, each robot state alike).
    robot_modes: Vec<StateId>,
    robot_mode_p: f64,
    /// For each state: the human-button prefixes a task display leads the human to memorise
    /// (each path branch alike), with their probability.
    memorise: Vec<Vec<(f64, Vec<EdgeId>)>>,
    /// The cost to go from each state when every button is known (for the cost-to-go Q).
    pub(crate) value_all_known: Vec<f64>,
}

impl TaskTables {
    fn build(task: &TaskGraph, config: &FilterConfig, max_prefixes: usize) -> TaskTables {
        let n_mem = config.n_mem;
        let n = task.n_states();
        let mut human_edge = vec![[None; 9]; n];
        let mut human_colour_states = [0usize; 9];
        let mut colour_targets = vec![Vec::new(); 9];
        for (i, e) in task.edges().iter().enumerate() {
            if e.actor == Actor::Human {
                human_edge[e.from.index()][e.colour.index()] = Some(EdgeId(i as u16));
                human_colour_states[e.colour.index()] += 1;
                if !colour_targets[e.colour.index()].contains(&e.to) {
                    colour_targets[e.colour.index()].push(e.to);
                }
            }
        }
        for t in colour_targets.iter_mut() {
            t.sort_unstable();
        }
        let robot: Vec<StateId> = (0..n)
            .map(|s| StateId(s as u16))
            .filter(|&s| task.actor_at(s) == Some(Actor::Robot))
            .collect();
        let mut after_robot = vec![0.0; n];
        for &s in &robot {
            let out = task.outgoing(s);
            for &e in out {
                after_robot[task.edge(e).to.index()] += 1.0 / (out.len() * robot.len()) as f64;
            }
        }
        let best = after_robot.iter().copied().fold(0.0, f64::max);
        let robot_modes: Vec<StateId> = (0..n)
            .filter(|&s| best > 0.0 && after_robot[s] >= best - 1e-12)
            .map(|s| StateId(s as u16))
            .collect();
        let memorise = (0..n)
            .map(|s| prefixes(task, StateId(s as u16), n_mem, max_prefixes))
            .collect();
        let mut value_all_known = vec![0.0; n];
        crate::q::cost_to_go(task, config, &|_| 1.0, &mut value_all_known);
        TaskTables {
            human_edge,
            human_colour_states,
            colour_targets,
            robot_states: robot.len(),
            robot_modes,
            robot_mode_p: best,
            memorise,
            value_all_known,
        }
    }
}

/// The first `n_mem` human edges along every path from `from` (each branch alike), merged
/// when equal, at most `max` of them (the most probable).
fn prefixes(task: &TaskGraph, from: StateId, n_mem: usize, max: usize) -> Vec<(f64, Vec<EdgeId>)> {
    let mut done: Vec<(f64, Vec<EdgeId>)> = Vec::new();
    let mut stack: Vec<(StateId, f64, Vec<EdgeId>)> = vec![(from, 1.0, Vec::new())];
    while let Some((s, p, got)) = stack.pop() {
        let out = task.outgoing(s);
        if got.len() >= n_mem || out.is_empty() {
            match done.iter_mut().find(|(_, g)| *g == got) {
                Some((q, _)) => *q += p,
                None => done.push((p, got)),
            }
            continue;
        }
        // Bound the exploration for huge tasks: the rest is merged into what we have.
        if stack.len() > 4 * max {
            done.push((p, got));
            continue;
        }
        for &e in out.iter().rev() {
            let mut g = got.clone();
            if task.edge(e).actor == Actor::Human {
                g.push(e);
            }
            stack.push((task.edge(e).to, p / out.len() as f64, g));
        }
    }
    done.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    done.truncate(max.max(1));
    let total: f64 = done.iter().map(|(p, _)| p).sum();
    for (p, _) in done.iter_mut() {
        *p /= total;
    }
    done
}

/// What the filter says after an event.
#[derive(Debug, Clone, PartialEq)]
pub struct BeliefEstimate {
    /// p(μ_s = s) for every state.
    pub p_state: Vec<f64>,
    /// E[α_s].
    pub alpha_s_mean: f64,
    /// For every edge, the probability that the human knows its button (E[α_T,i]).
    pub p_edge_known: Vec<f64>,
    /// T_H: the expected adjacency of the human's task belief, entry (from, to) = the
    /// probability that the human knows the button of that edge.
    pub t_h: DMatrix<f64>,
    /// The probability that the human knows the robot's current choice.
    pub p_robot_known: f64,
    /// How many hypotheses carry the distribution.
    pub hypotheses: usize,
}

/// The expected regret now and with each piece known ([`BeliefFilter::regret_report`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegretReport<const N: usize> {
    pub regret: f64,
    /// The probability that the human's choice has no regret.
    pub p_no_regret: f64,
    /// The regret if the human knew each piece asked about.
    pub knowing: [f64; N],
}

/// The belief filter. Feed it one episode at a time: [`BeliefFilter::start_episode`], then
/// [`BeliefFilter::update`] for each event of the stream, in order.
#[derive(Debug, Clone)]
pub struct BeliefFilter {
    config: FilterConfig,
    task: Option<TaskGraph>,
    tables: TaskTables,
    hyps: Vec<Hypothesis>,
    scratch: Vec<Hypothesis>,
    /// What the robot knows of the world.
    true_state: StateId,
    robot_target: Option<Colour>,
    display: Option<(GatherKind, bool)>,
    last_press: Option<Colour>,
    t_ns: u64,
    memo: std::cell::RefCell<Vec<f64>>,
}

/// A hypothesis with less weight than this (relative) is dropped.
const PRUNE: f64 = 1e-12;

impl BeliefFilter {
    /// A filter with `config` (checked with [`FilterConfig::validate`] by the caller).
    pub fn new(config: FilterConfig) -> BeliefFilter {
        let cap = config.max_hypotheses.max(1) * 4 + 64;
        BeliefFilter {
            config,
            task: None,
            tables: TaskTables::default(),
            hyps: Vec::with_capacity(cap),
            scratch: Vec::with_capacity(cap),
            true_state: StateId(0),
            robot_target: None,
            display: None,
            last_press: None,
            t_ns: 0,
            memo: std::cell::RefCell::new(Vec::new()),
        }
    }

    pub fn config(&self) -> &FilterConfig {
        &self.config
    }

    /// Begins an episode of `task`: the human is at the start, certain, and knows nothing yet.
    pub fn start_episode(&mut self, task: &TaskGraph) {
        let max_prefixes = (self.config.max_hypotheses / 4).clamp(4, 64);
        self.tables = TaskTables::build(task, &self.config, max_prefixes);
        self.memo.borrow_mut().reserve(task.n_states());
        self.task = Some(task.clone());
        self.true_state = task.start();
        self.robot_target = None;
        self.display = None;
        self.last_press = None;
        self.t_ns = 0;
        self.hyps.clear();
        self.hyps.push(Hypothesis {
            weight: 1.0,
            mu_s: task.start(),
            alpha_s: 1.0,
            robot_known: false,
            known: Known::EMPTY,
        });
    }

    /// Applies one event of the stream.
    pub fn update(&mut self, t_ns: u64, event: &Event) {
        let Some(task) = self.task.take() else {
            return;
        };
        self.t_ns = t_ns;
        let gathering_on = !self.config.ignore_gathering;
        match *event {
            Event::PreviewStart => {}
            Event::PreviewEnd => self.see_task(t_ns),
            Event::HumanPress { colour } => {
                self.evidence(&task, HumanAction::Press(colour));
                self.last_press = Some(colour);
            }
            Event::Mistake { colour, .. } => {
                if self.config.press_feedback {
                    self.press_outcome(&task, colour, false);
                }
                self.last_press = None;
            }
            Event::GatherStart { kind } => {
                if gathering_on {
                    self.evidence(&task, HumanAction::Gather(kind));
                }
                self.display = Some((kind, false));
            }
            Event::GatherDisplay { kind } => {
                self.display = Some((kind, true));
                if gathering_on {
                    match kind {
                        GatherKind::Task => self.see_task(t_ns),
                        GatherKind::State => self.see_state(&task, t_ns),
                        GatherKind::Robot => {
                            if self.robot_target.is_some() {
                                self.see_robot();
                            }
                        }
                    }
                }
            }
            Event::GatherEnd { .. } => self.display = None,
            // An intervention: the information reached the human unasked (no action evidence).
            Event::Shown { kind } => match kind {
                GatherKind::Task => self.see_task(t_ns),
                GatherKind::State => self.see_state(&task, t_ns),
                GatherKind::Robot => {
                    if self.robot_target.is_some() {
                        self.see_robot();
                    }
                }
            },
            Event::RobotMotionStart { target, .. } => {
                self.robot_target = Some(target);
                if gathering_on && self.display == Some((GatherKind::Robot, true)) {
                    self.see_robot();
                }
            }
            Event::RobotPress { .. } => self.hear_robot(&task),
            Event::Transition { to, actor, .. } => {
                self.true_state = to;
                match actor {
                    Actor::Robot => {
                        self.robot_target = None;
                        if gathering_on && self.display == Some((GatherKind::State, true)) {
                            self.see_state(&task, t_ns);
                        }
                    }
                    Actor::Human => {
                        if let Some(c) = self.last_press.take() {
                            self.press_outcome(&task, c, true);
                        }
                    }
                }
            }
            Event::EpisodeEnd { .. } => {}
        }
        if self.config.knows_true_state {
            for h in self.hyps.iter_mut() {
                h.mu_s = self.true_state;
                h.alpha_s = 1.0;
            }
        }
        self.task = Some(task);
        self.normalise_and_merge();
    }

    /// The predicted distribution over the 12 human actions (in [`HumanAction`] order).
    pub fn predict(&self) -> [f64; HumanAction::COUNT] {
        let mut out = [0.0; HumanAction::COUNT];
        let Some(task) = &self.task else {
            return out;
        };
        let ctx = self.q_context(task);
        for h in &self.hyps {
            let p = ctx.policy(h);
            for (o, q) in out.iter_mut().zip(p.iter()) {
                *o += h.weight * q;
            }
        }
        let total: f64 = out.iter().sum();
        if total > 0.0 {
            for o in out.iter_mut() {
                *o /= total;
            }
        }
        out
    }

    /// The belief estimate now.
    pub fn estimate(&self) -> BeliefEstimate {
        let n = self.task.as_ref().map_or(0, |t| t.n_states());
        let m = self.task.as_ref().map_or(0, |t| t.edges().len());
        let mut p_state = vec![0.0; n];
        let mut p_edge_known = vec![0.0; m];
        let mut alpha = 0.0;
        let mut robot = 0.0;
        for h in &self.hyps {
            p_state[h.mu_s.index()] += h.weight;
            alpha += h.weight * h.alpha_s;
            robot += h.weight * f64::from(u8::from(h.robot_known));
            for (e, since) in h.known.iter() {
                p_edge_known[e.index()] += h.weight * self.recall(since);
            }
        }
        let mut t_h = DMatrix::zeros(n, n);
        if let Some(task) = &self.task {
            for (i, e) in task.edges().iter().enumerate() {
                t_h[(e.from.index(), e.to.index())] = p_edge_known[i];
            }
        }
        BeliefEstimate {
            p_state,
            alpha_s_mean: alpha,
            p_edge_known,
            t_h,
            p_robot_known: robot,
            hypotheses: self.hyps.len(),
        }
    }

    /// The number of hypotheses.
    pub fn hypotheses(&self) -> usize {
        self.hyps.len()
    }

    /// The true state as the stream told it.
    pub fn true_state(&self) -> StateId {
        self.true_state
    }

    /// The robot's current target as the stream told it.
    pub fn robot_target(&self) -> Option<Colour> {
        self.robot_target
    }

    /// The buttons a fully informed human knows: the human buttons nearest ahead of the true
    /// state, breadth first, as many as memory holds.
    fn known_ahead(&self, task: &TaskGraph) -> Known {
        let mut known = Known::EMPTY;
        let mut frontier = std::collections::VecDeque::from([self.true_state]);
        let mut seen = vec![false; task.n_states()];
        while let Some(s) = frontier.pop_front() {
            if seen[s.index()] || usize::from(known.len) >= MAX_MEM {
                continue;
            }
            seen[s.index()] = true;
            for &e in task.outgoing(s) {
                if task.edge(e).actor == Actor::Human && usize::from(known.len) < MAX_MEM {
                    known.insert(e, self.t_ns, MAX_MEM);
                }
                frontier.push_back(task.edge(e).to);
            }
        }
        known
    }

    /// `h` with the pieces of `fixed` set to the truth.
    fn with_truth(&self, h: &Hypothesis, ahead: Known, fixed: &[GatherKind]) -> Hypothesis {
        let mut g = *h;
        for kind in fixed {
            match kind {
                GatherKind::State => {
                    g.mu_s = self.true_state;
                    g.alpha_s = 1.0;
                }
                GatherKind::Task => g.known = ahead,
                GatherKind::Robot => g.robot_known = true,
            }
        }
        g
    }

    /// Q of the 12 actions for a human who knows everything that matters: the true state,
    /// the next buttons ahead (as many as memory holds), and the robot's choice.
    pub fn q_with_full_knowledge(&self) -> [f64; HumanAction::COUNT] {
        let Some(task) = &self.task else {
            return [0.0; HumanAction::COUNT];
        };
        let h = Hypothesis {
            weight: 1.0,
            mu_s: self.true_state,
            alpha_s: 1.0,
            robot_known: true,
            known: self.known_ahead(task),
        };
        self.q_context(task).values(&h)
    }

    /// The human's expected regret (paper II.E): Q*(the best action) − E over the belief
    /// hypotheses of Q*(the action each one would choose), where Q* is the Q of a fully
    /// informed human and a hypothesis chooses its own best action; beside it, the regret if
    /// the human knew each piece of `pieces` (that piece of every hypothesis set to the truth),
    /// and the probability mass of hypotheses whose choice has no regret. One pass: Q* and the
    /// buttons ahead are computed once.
    pub fn regret_report<const N: usize>(&self, pieces: [GatherKind; N]) -> RegretReport<N> {
        let mut out = RegretReport {
            regret: 0.0,
            p_no_regret: 1.0,
            knowing: [0.0; N],
        };
        let Some(task) = &self.task else {
            return out;
        };
        let q_star = self.q_with_full_knowledge();
        let best = q_star.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let ahead = self.known_ahead(task);
        let ctx = self.q_context(task);
        let regret_of = |g: &Hypothesis| -> f64 {
            let chosen = crate::eval::argmax(&ctx.values(g));
            (best - q_star[chosen]).max(0.0)
        };
        let (mut regret, mut fine, mut total) = (0.0, 0.0, 0.0);
        let mut knowing = [0.0; N];
        for h in &self.hyps {
            let r = regret_of(h);
            regret += h.weight * r;
            if r <= 1e-9 {
                fine += h.weight;
            }
            total += h.weight;
            for (k, piece) in knowing.iter_mut().zip(pieces) {
                *k += h.weight * regret_of(&self.with_truth(h, ahead, &[piece]));
            }
        }
        if total > 0.0 {
            out.regret = regret / total;
            out.p_no_regret = fine / total;
            for (o, k) in out.knowing.iter_mut().zip(knowing) {
                *o = k / total;
            }
        }
        out
    }

    /// The probability, under the filter, that the human knows each piece: its state (μ_s is
    /// the true state), the next human button(s) from the true state, and the robot's current
    /// choice (1 when the robot is not moving: nothing to know).
    pub fn p_knows(&self) -> [(GatherKind, f64); 3] {
        let Some(task) = &self.task else {
            return [
                (GatherKind::State, 1.0),
                (GatherKind::Task, 1.0),
                (GatherKind::Robot, 1.0),
            ];
        };
        let next: Vec<EdgeId> = task
            .outgoing(self.true_state)
            .iter()
            .copied()
            .filter(|&e| task.edge(e).actor == Actor::Human)
            .collect();
        let (mut state, mut buttons, mut robot, mut total) = (0.0, 0.0, 0.0, 0.0);
        for h in &self.hyps {
            total += h.weight;
            if h.mu_s == self.true_state {
                state += h.weight;
            }
            let knows_next = next.is_empty()
                || next
                    .iter()
                    .any(|&e| h.known.contains(e).is_some_and(|t| self.recall(t) > 0.5));
            if knows_next {
                buttons += h.weight;
            }
            if self.robot_target.is_none() || h.robot_known {
                robot += h.weight;
            }
        }
        let p = |x: f64| if total > 0.0 { x / total } else { 1.0 };
        [
            (GatherKind::State, p(state)),
            (GatherKind::Task, p(buttons)),
            (GatherKind::Robot, p(robot)),
        ]
    }

    pub(crate) fn recall(&self, since_ns: u64) -> f64 {
        match self.config.memory_half_life_s {
            None => 1.0,
            Some(hl) => {
                let age_s = self.t_ns.saturating_sub(since_ns) as f64 * 1e-9;
                0.5f64.powf(age_s / hl)
            }
        }
    }

    fn q_context<'a>(&'a self, task: &'a TaskGraph) -> QContext<'a> {
        QContext {
            task,
            tables: &self.tables,
            config: &self.config,
            t_ns: self.t_ns,
            robot_target: self.robot_target,
            memo: &self.memo,
        }
    }

    /// Eq. 2–3: weigh each hypothesis by the probability of the action it explains.
    fn evidence(&mut self, task: &TaskGraph, action: HumanAction) {
        let ctx = QContext {
            task,
            tables: &self.tables,
            config: &self.config,
            t_ns: self.t_ns,
            robot_target: self.robot_target,
            memo: &self.memo,
        };
        for h in self.hyps.iter_mut() {
            h.weight *= ctx.policy(h)[action.index()];
        }
        if self.hyps.iter().all(|h| h.weight <= 0.0) {
            // No hypothesis explains the action (cannot happen with a softmax, but keep the
            // filter alive): fall back to the prior.
            for h in self.hyps.iter_mut() {
                h.weight = 1.0;
            }
        }
    }

    /// A task display: each hypothesis splits over the button prefixes of the paths from its
    /// μ_s; those buttons become known with certainty (earlier ones are kept while room).
    fn see_task(&mut self, t_ns: u64) {
        self.scratch.clear();
        let cap = self.config.n_mem;
        for h in &self.hyps {
            for (p, edges) in &self.tables.memorise[h.mu_s.index()] {
                let mut g = *h;
                g.weight *= p;
                // Seen last, so older buttons are the ones forgotten when memory is full.
                for &e in edges {
                    g.known.insert(e, t_ns, cap);
                }
                self.scratch.push(g);
            }
        }
        std::mem::swap(&mut self.hyps, &mut self.scratch);
    }

    /// A state display: the true state, certain, and its next (human) buttons.
    fn see_state(&mut self, task: &TaskGraph, t_ns: u64) {
        let s = self.true_state;
        for h in self.hyps.iter_mut() {
            h.mu_s = s;
            h.alpha_s = 1.0;
            for &e in task.outgoing(s) {
                if task.edge(e).actor == Actor::Human {
                    h.known.insert(e, t_ns, self.config.n_mem);
                }
            }
        }
    }

    fn see_robot(&mut self) {
        for h in self.hyps.iter_mut() {
            h.robot_known = true;
        }
    }

    /// The robot's press sound: Eq. 1 (how expected it was) and Eq. 4 (where it leads).
    fn hear_robot(&mut self, task: &TaskGraph) {
        let n = task.n_states();
        let r_total = self.tables.robot_states as f64;
        let target = self.robot_target;
        self.scratch.clear();
        for h in &self.hyps {
            let at_robot = task.actor_at(h.mu_s) == Some(Actor::Robot);
            let r_mu = f64::from(u8::from(at_robot));
            let rest = if n > 1 {
                (r_total - r_mu) / (n - 1) as f64
            } else {
                0.0
            };
            let z = h.alpha_s * r_mu + (1.0 - h.alpha_s) * rest;
            let mut base = *h;
            base.robot_known = false;
            if self.config.sound_evidence {
                base.weight *= z.max(1e-6);
            }
            if at_robot && z > 0.0 {
                let mass = h.alpha_s / z;
                let seen = if h.robot_known {
                    target.and_then(|c| task.transition(h.mu_s, Actor::Robot, c))
                } else {
                    None
                };
                match seen {
                    Some(e) => {
                        let mut g = base;
                        g.mu_s = task.edge(e).to;
                        g.alpha_s = mass.min(1.0);
                        self.scratch.push(g);
                    }
                    None => {
                        let out = task.outgoing(h.mu_s);
                        let k = out.len() as f64;
                        for &e in out {
                            let mut g = base;
                            g.weight /= k;
                            g.mu_s = task.edge(e).to;
                            g.alpha_s = (mass / k).min(1.0);
                            self.scratch.push(g);
                        }
                    }
                }
            } else {
                // The human thought it was its own turn: all it knows is that some robot
                // state pressed.
                let modes = &self.tables.robot_modes;
                if modes.is_empty() {
                    // A task without robot states: nothing to move to; keep the hypothesis.
                    self.scratch.push(base);
                    continue;
                }
                let k = modes.len() as f64;
                for &s in modes {
                    let mut g = base;
                    g.weight /= k;
                    g.mu_s = s;
                    g.alpha_s = self.tables.robot_mode_p;
                    self.scratch.push(g);
                }
            }
        }
        std::mem::swap(&mut self.hyps, &mut self.scratch);
    }

    /// The outcome of a human press of `colour`: it worked (the transition the human expects,
    /// Eq. 4) or it buzzed (a mistake: the state is kept).
    fn press_outcome(&mut self, task: &TaskGraph, colour: Colour, worked: bool) {
        let n = task.n_states();
        let c = colour.index();
        let count = self.tables.human_colour_states[c] as f64;
        self.scratch.clear();
        for h in &self.hyps {
            let edge = self.tables.human_edge[h.mu_s.index()][c];
            let valid_mu = f64::from(u8::from(edge.is_some()));
            let rest = if n > 1 {
                (count - valid_mu) / (n - 1) as f64
            } else {
                0.0
            };
            let mut g = *h;
            if worked {
                match edge {
                    Some(e) => {
                        let p = h.alpha_s * valid_mu + (1.0 - h.alpha_s) * rest;
                        g.mu_s = task.edge(e).to;
                        if self.config.press_feedback && p > 0.0 {
                            g.alpha_s = (h.alpha_s / p).min(1.0);
                        }
                        g.known.remove(e);
                        self.scratch.push(g);
                    }
                    None => {
                        // It pressed a colour its mode state lacks and it worked: the human
                        // now only knows it followed some edge of that colour.
                        let targets = &self.tables.colour_targets[c];
                        let k = targets.len().max(1) as f64;
                        for &s in targets {
                            let mut g = g;
                            g.weight /= k;
                            g.mu_s = s;
                            g.alpha_s = 1.0 / k;
                            self.scratch.push(g);
                        }
                    }
                }
            } else {
                match edge {
                    None => {
                        let p = h.alpha_s + (1.0 - h.alpha_s) * (1.0 - rest);
                        if p > 0.0 {
                            g.alpha_s = (h.alpha_s / p).min(1.0);
                        }
                        self.scratch.push(g);
                    }
                    Some(e) => {
                        // The press would have worked at μ_s: the human learns μ_s is wrong
                        // and mistrusts that button.
                        g.known.remove(e);
                        g.alpha_s = if n > 1 { 1.0 / (n - 1) as f64 } else { 1.0 };
                        self.scratch.push(g);
                    }
                }
            }
        }
        std::mem::swap(&mut self.hyps, &mut self.scratch);
    }

    /// Normalises, merges equal hypotheses, drops negligible ones and bounds their number.
    fn normalise_and_merge(&mut self) {
        let total: f64 = self.hyps.iter().map(|h| h.weight).sum();
        if total.is_nan() || total <= 0.0 || !total.is_finite() {
            let n = self.hyps.len().max(1) as f64;
            for h in self.hyps.iter_mut() {
                h.weight = 1.0 / n;
            }
        } else {
            for h in self.hyps.iter_mut() {
                h.weight /= total;
            }
        }
        self.hyps.sort_unstable_by(|a, b| a.order(b));
        let mut out = 0;
        for i in 0..self.hyps.len() {
            if out > 0 && self.hyps[out - 1].same_parameters(&self.hyps[i]) {
                self.hyps[out - 1].weight += self.hyps[i].weight;
            } else {
                self.hyps[out] = self.hyps[i];
                out += 1;
            }
        }
        self.hyps.truncate(out);
        self.hyps.retain(|h| h.weight > PRUNE);
        let max = self.config.max_hypotheses.max(1);
        if self.hyps.len() > max {
            self.hyps.select_nth_unstable_by(max - 1, |a, b| {
                b.weight.total_cmp(&a.weight).then(a.order(b))
            });
            self.hyps.truncate(max);
            self.hyps.sort_unstable_by(|a, b| a.order(b));
        }
        let total: f64 = self.hyps.iter().map(|h| h.weight).sum();
        if total > 0.0 {
            for h in self.hyps.iter_mut() {
                h.weight /= total;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::{BoardLayout, Edge, TaskSpec};

    const S: u64 = 1_000_000_000;

    fn task(edges: &[(u16, u16, Actor, Colour)], n: usize) -> TaskGraph {
        TaskGraph::new(TaskSpec {
            n_states: n,
            start: StateId(0),
            goal: StateId(n as u16 - 1),
            edges: edges
                .iter()
                .map(|&(from, to, actor, colour)| Edge {
                    from: StateId(from),
                    to: StateId(to),
                    actor,
                    colour,
                })
                .collect(),
            human_board: BoardLayout::CANONICAL,
            robot_board: BoardLayout::CANONICAL,
        })
        .unwrap()
    }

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
        HumanAction::from_index(crate::eval::argmax(p)).unwrap()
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

    fn feed(f: &mut BeliefFilter, events: &[(u64, Event)]) {
        for (t, e) in events {
            f.update(*t, e);
        }
    }

    #[test]
    fn the_story_of_fig_4() {
        let t = fig4();
        let mut f = BeliefFilter::new(FilterConfig::default());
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
        let mut f = BeliefFilter::new(FilterConfig::default());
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
        let mut f = BeliefFilter::new(config.clone());
        f.start_episode(&t);
        f.update(3 * S, &Event::PreviewEnd);
        let est = f.estimate();
        assert!(
            (est.p_edge_known[0] - 0.5).abs() < 1e-12 && (est.p_edge_known[1] - 0.5).abs() < 1e-12
        );
        // θ_red: Q(red) = α_s α_T,1 = 1; every other colour 0; Q(state) = 1 - 1/3;
        // Q(task) = α_s (1 + γ (1 - α_T,2)) - 0.5/3 with α_T,2 = 1 (the goal follows the
        // robot, nothing more to know) = 1 - 1/6; Q(robot) = 0.
        let tau = config.tau;
        let z =
            (tau * 1.0).exp() + 8.0 + (tau * (2.0 / 3.0)).exp() + (tau * (5.0 / 6.0)).exp() + 1.0;
        let p_red_given_red = (tau * 1.0).exp() / z;
        // θ_green: the same numbers with red at 0 and green at 1.
        let p_red_given_green = 1.0 / z;
        let expected = p_red_given_red / (p_red_given_red + p_red_given_green);
        let predicted = f.predict();
        assert!(
            (predicted[Red.index()] - 0.5 * (p_red_given_red + p_red_given_green)).abs() < 1e-12
        );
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
        let mut f = BeliefFilter::new(FilterConfig::default());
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
        use crate::sim::{SessionConfig, default_population, simulate};
        let config = SessionConfig {
            habituation_episodes: 0,
            episodes: 2,
            ..Default::default()
        };
        let eps = simulate(&default_population()[..3], &config, 4).unwrap();
        let run = || {
            let mut f = BeliefFilter::new(FilterConfig::default());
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
        let mut f = BeliefFilter::new(FilterConfig {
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
        k.insert(EdgeId(3), 5, 4);
        k.insert(EdgeId(1), 6, 4);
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
        use crate::sa::{MissingPiece, assess};
        let t = fig4();
        let mut f = BeliefFilter::new(FilterConfig::default());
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
}
