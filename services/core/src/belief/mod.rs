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
//! Nothing allocates after [`PaperFilter::start_episode`], and the same events give the same
//! outputs bit for bit.

use nalgebra::DMatrix;

pub mod adaptive;
mod config;
mod filter;
mod hypothesis;
pub mod q;
mod tables;

pub use config::{CostUnit, FilterConfig, FilterModel, MAX_MEM, TaskTerm};
pub use filter::BeliefFilter;
pub(crate) use hypothesis::{Hypothesis, Known, source};
pub(crate) use tables::TaskTables;

use crate::rules::{Event, GatherKind, HumanAction};
use crate::task::{Actor, Colour, EdgeId, StateId, TaskGraph};
use q::QContext;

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

/// The expected regret now and with each piece known ([`PaperFilter::regret_report`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegretReport<const N: usize> {
    pub regret: f64,
    /// The probability that the human's choice has no regret.
    pub p_no_regret: f64,
    /// The regret if the human knew each piece asked about.
    pub knowing: [f64; N],
}

/// The paper's filter. Feed it one episode at a time: [`PaperFilter::start_episode`], then
/// [`PaperFilter::update`] for each event of the stream, in order.
#[derive(Debug, Clone)]
pub struct PaperFilter {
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
    /// How probably the human takes each edge at a branch when it picks its path on a task
    /// display (one per edge; empty, the paper's reading: every branch alike). The adaptive
    /// filter learns it.
    choice: Vec<f64>,
    /// The same after the edge's actor pressed each colour before it on the way (nine
    /// times `choice`, colour-major; empty: as `choice`).
    choice_after: Vec<f64>,
}

/// What another model of the human's choices sees when it weighs a hypothesis by an action:
/// the task, the time, and what the robot knows of the world.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Scene<'a> {
    pub(crate) task: &'a TaskGraph,
    pub(crate) t_ns: u64,
    pub(crate) robot_target: Option<Colour>,
    pub(crate) true_state: StateId,
}

/// Weighs the hypotheses by how probable each makes a human action (Eq. 2–3 of another
/// model of the human).
pub(crate) trait ActionEvidence {
    fn weigh(&mut self, scene: &Scene<'_>, hyps: &mut [Hypothesis], action: HumanAction);
}

/// A hypothesis with less weight than this (relative) is dropped.
const PRUNE: f64 = 1e-12;

impl PaperFilter {
    /// A filter with `config` (checked with [`FilterConfig::validate`] by the caller).
    pub fn new(config: FilterConfig) -> PaperFilter {
        let cap = config.max_hypotheses.max(1) * 4 + 64;
        PaperFilter {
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
            choice: Vec::new(),
            choice_after: Vec::new(),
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
        self.choice.clear();
        self.choice_after.clear();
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
        self.update_with(t_ns, event, None);
    }

    /// Applies one event; a human action is weighed by `evidence` if given (the adaptive
    /// filter's person model), else by this filter's own policy (Eq. 2–3).
    pub(crate) fn update_with(
        &mut self,
        t_ns: u64,
        event: &Event,
        mut evidence: Option<&mut dyn ActionEvidence>,
    ) {
        let Some(task) = self.task.take() else {
            return;
        };
        self.t_ns = t_ns;
        let gathering_on = !self.config.ignore_gathering;
        let mut weigh = |f: &mut PaperFilter, action: HumanAction| match evidence.as_deref_mut() {
            Some(e) => {
                let scene = Scene {
                    task: &task,
                    t_ns: f.t_ns,
                    robot_target: f.robot_target,
                    true_state: f.true_state,
                };
                e.weigh(&scene, &mut f.hyps, action);
            }
            None => f.evidence(&task, action),
        };
        match *event {
            Event::PreviewStart => {}
            Event::PreviewEnd => self.see_task(t_ns, source::PREVIEW),
            Event::HumanPress { colour } => {
                weigh(self, HumanAction::Press(colour));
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
                    weigh(self, HumanAction::Gather(kind));
                }
                self.display = Some((kind, false));
            }
            Event::GatherDisplay { kind } => {
                self.display = Some((kind, true));
                if gathering_on {
                    match kind {
                        GatherKind::Task => self.see_task(t_ns, source::TASK),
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
                GatherKind::Task => self.see_task(t_ns, source::TASK),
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
            Event::EpisodeEnd { .. } | Event::Aborted { .. } => {}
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

    /// Sets how probably the human takes each edge at a branch (one value per edge of the
    /// task) when it picks its path at the next task displays.
    pub(crate) fn set_choice(&mut self, choice: &[f64]) {
        self.choice.clear();
        self.choice.extend_from_slice(choice);
    }

    /// The same after each colour its actor pressed before on the way (nine times the edges,
    /// colour-major; empty: as the choice): read by the task displays from now on.
    pub(crate) fn set_choice_after(&mut self, after: &[f64]) {
        self.choice_after.clear();
        self.choice_after.extend_from_slice(after);
    }

    /// The weighted hypotheses.
    pub(crate) fn hyps(&self) -> &[Hypothesis] {
        &self.hyps
    }

    /// What the filter knows of the world now, with its task (None before an episode).
    pub(crate) fn scene(&self) -> Option<Scene<'_>> {
        Some(Scene {
            task: self.task.as_ref()?,
            t_ns: self.t_ns,
            robot_target: self.robot_target,
            true_state: self.true_state,
        })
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
                    known.insert(e, self.t_ns, MAX_MEM, source::tag(source::TRUTH, 0));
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
            let chosen = crate::stats::argmax(&ctx.values(g));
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
        let (p, _) = self.knowledge(&|h, next| {
            let known = next
                .iter()
                .any(|&e| h.known.contains(e).is_some_and(|t| self.recall(t) > 0.5));
            f64::from(u8::from(known))
        });
        [
            (GatherKind::State, p[0]),
            (GatherKind::Task, p[1]),
            (GatherKind::Robot, p[2]),
        ]
    }

    /// The probability that the human knows all three pieces at once (SAGAT's "aware").
    pub fn p_aware(&self) -> f64 {
        self.knowledge(&|h, next| {
            let known = next
                .iter()
                .any(|&e| h.known.contains(e).is_some_and(|t| self.recall(t) > 0.5));
            f64::from(u8::from(known))
        })
        .1
    }

    /// The probability of each piece being known — the state (μ_s is the true state), the
    /// next button (`knows_next` of a hypothesis and the human edges out of the true state;
    /// nothing to know at the goal), the robot's choice (nothing to know while it does not
    /// move) — and of all three at once.
    pub(crate) fn knowledge(
        &self,
        knows_next: &dyn Fn(&Hypothesis, &[EdgeId]) -> f64,
    ) -> ([f64; 3], f64) {
        let Some(task) = &self.task else {
            return ([1.0; 3], 1.0);
        };
        let mut next = [EdgeId(0); 9];
        let mut n = 0;
        for &e in task.outgoing(self.true_state) {
            if task.edge(e).actor == Actor::Human && n < next.len() {
                next[n] = e;
                n += 1;
            }
        }
        let next = &next[..n];
        let (mut piece, mut all, mut total) = ([0.0; 3], 0.0, 0.0);
        for h in &self.hyps {
            total += h.weight;
            let state = f64::from(u8::from(h.mu_s == self.true_state));
            let button = if next.is_empty() {
                1.0
            } else {
                knows_next(h, next)
            };
            let robot = f64::from(u8::from(self.robot_target.is_none() || h.robot_known));
            piece[0] += h.weight * state;
            piece[1] += h.weight * button;
            piece[2] += h.weight * robot;
            all += h.weight * state * button * robot;
        }
        if total <= 0.0 {
            return ([1.0; 3], 1.0);
        }
        (piece.map(|x| x / total), all / total)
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
    fn see_task(&mut self, t_ns: u64, from: u8) {
        self.scratch.clear();
        let cap = self.config.n_mem;
        for h in &self.hyps {
            for prefix in &self.tables.memorise[h.mu_s.index()] {
                let mut g = *h;
                g.weight *= if self.choice.is_empty() {
                    prefix.p
                } else {
                    prefix.chosen(&self.choice, &self.choice_after)
                };
                // A new plan replaces the old one.
                g.known.clear_path();
                // Seen last, so older buttons are the ones forgotten when memory is full.
                for (i, &e) in prefix.edges.iter().enumerate() {
                    g.known
                        .insert(e, t_ns, cap, source::tag(from, i) | source::ON_PATH);
                }
                self.scratch.push(g);
            }
        }
        std::mem::swap(&mut self.hyps, &mut self.scratch);
    }

    /// A state display: the true state, certain, and its next (human) buttons.
    fn see_state(&mut self, task: &TaskGraph, t_ns: u64) {
        let s = self.true_state;
        let drop = self.config.drop_plan_off_way && task.actor_at(s) == Some(Actor::Human);
        for h in self.hyps.iter_mut() {
            if drop && off_way(task, &h.known, s) {
                h.known.clear_path();
            }
            h.mu_s = s;
            h.alpha_s = 1.0;
            for (i, &e) in task.outgoing(s).iter().enumerate() {
                if task.edge(e).actor == Actor::Human {
                    h.known
                        .insert(e, t_ns, self.config.n_mem, source::tag(source::STATE, i));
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
                        if self.config.doubt_after_mistake {
                            // A slip leaves the memory as it was; a wrong memory is doubted.
                            let mut doubt = g;
                            for &e in task.outgoing(h.mu_s) {
                                doubt.known.remove(e);
                            }
                            if doubt.known != g.known {
                                doubt.weight *= 0.5;
                                g.weight *= 0.5;
                                self.scratch.push(doubt);
                            }
                        }
                        self.scratch.push(g);
                    }
                    Some(e) => {
                        // The press would have worked at μ_s: the human learns μ_s is wrong
                        // and mistrusts that button.
                        g.known.remove(e);
                        // Unsure which way the robot went: the other ways where the press
                        // fails are what it is left with.
                        if self.config.narrow_after_mistake
                            && let Some(r) = self.branch_of(task, h.mu_s, self.true_state)
                        {
                            let left = |s: StateId| {
                                s != h.mu_s && self.tables.human_edge[s.index()][c].is_none()
                            };
                            let out = task.outgoing(r);
                            let k = out.iter().filter(|&&x| left(task.edge(x).to)).count();
                            for &x in out {
                                let to = task.edge(x).to;
                                if left(to) {
                                    let mut left_with = g;
                                    left_with.weight /= k as f64;
                                    left_with.mu_s = to;
                                    left_with.alpha_s = 1.0 / k as f64;
                                    self.scratch.push(left_with);
                                }
                            }
                            continue;
                        }
                        g.alpha_s = if n > 1 { 1.0 / (n - 1) as f64 } else { 1.0 };
                        self.scratch.push(g);
                    }
                }
            }
        }
        std::mem::swap(&mut self.hyps, &mut self.scratch);
    }

    /// A robot state with a way to `a` and another to `b` (`a` ≠ `b`): the branch whose ways
    /// a human who did not see the robot's choice holds possible.
    fn branch_of(&self, task: &TaskGraph, a: StateId, b: StateId) -> Option<StateId> {
        if a == b {
            return None;
        }
        (0..task.n_states()).map(|i| StateId(i as u16)).find(|&r| {
            task.actor_at(r) == Some(Actor::Robot) && {
                let out = task.outgoing(r);
                out.iter().any(|&x| task.edge(x).to == a)
                    && out.iter().any(|&x| task.edge(x).to == b)
            }
        })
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

/// Whether `known` holds a way the human planned (a button of it) and none of its buttons
/// leads into or out of `state`: the human, there, is off its way.
fn off_way(task: &TaskGraph, known: &Known, state: StateId) -> bool {
    let mut planned = known
        .items()
        .filter(|&(_, _, tag)| source::on_path(tag))
        .peekable();
    planned.peek().is_some()
        && planned.all(|(e, _, _)| {
            let edge = task.edge(e);
            edge.from != state && edge.to != state
        })
}

#[cfg(test)]
mod tests;
