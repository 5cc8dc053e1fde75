//! The second simulated participant model, `habitual`: written apart from
//! [`crate::participant`] (and from the filter) so that each can be held-out data for what is
//! tuned on the other. It follows the paper's account of its participants — memory is the
//! limit, people differ in relying on the task or on the state display, that reliance is a
//! habit formed in the learning process, about 5 % of presses are wrong — with mechanics of
//! its own:
//!
//! - **Memory** is a chain of traces along the path it chose, encoded one button per
//!   `encode_ms` of looking at the task display (the 3 s preview holds a few, a long look
//!   more, at most `span`). A trace's activation is the log of the summed power-law decay of
//!   its presentations (`A = ln Σ (age + 0.05 s)^(−decay)`, as in ACT-R's base level); it is
//!   recalled at the moment of deciding with probability `1 / (1 + exp(−(A − threshold) /
//!   noise))`, and each recall, state display or press is another presentation. A recalled
//!   colour may be a neighbour's on the board (`swap_p`), a press may land on a neighbouring
//!   button (`slip_p`).
//! - **State** is a set of candidate states: the robot's press moves it along every robot
//!   edge it did not see taken, and after such a branch it may commit to one guess at once
//!   (`commit_guess_p`), unaware that it guessed.
//! - **Decisions** follow a list of habits, not a softmax of utilities: a ritual check of the
//!   state after the robot's press (`check_after_robot`), a check before every press after a
//!   mistake (`caution`), a recalled button pressed, an unknown one looked up — on the task
//!   display with probability `task_pref`, else on the state display — or pressed blind
//!   (`blind_p`, preferring the colour it pressed last); while the robot moves at a branch it
//!   looks at the robot display with probability `track_p`; waiting, it checks the state
//!   after `patience_ms`.
//! - **Learning over the session**: a habit that is used strengthens (`habit_gain`);
//!   `task_pref` moves towards the display that paid off (`learn_rate`: an episode that
//!   needed many state checks makes planning more attractive, a planned button that failed
//!   less); caution fades; responses speed up with practice (`practice`).
//! - **Timing** is ex-Gaussian (normal plus exponential), the usual fit of choice reaction
//!   times.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp, Normal};

use crate::person::{self, ActionPolicy, BeliefSnapshot, Delay, Person, WorldView};
use crate::rules::{Event, GatherKind, HumanAction};
use crate::task::{Actor, Colour, EdgeId, StateId, TaskGraph};

/// An ex-Gaussian duration: normal (mean, sd) plus exponential (mean `tau_ms`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExGauss {
    pub mu_ms: f64,
    pub sigma_ms: f64,
    pub tau_ms: f64,
}

impl ExGauss {
    const fn new(mu_ms: f64, sigma_ms: f64, tau_ms: f64) -> ExGauss {
        ExGauss {
            mu_ms,
            sigma_ms,
            tau_ms,
        }
    }

    fn sample_ns(&self, rng: &mut ChaCha8Rng, speed: f64) -> u64 {
        let n =
            Normal::new(self.mu_ms, self.sigma_ms.max(0.0)).map_or(self.mu_ms, |d| d.sample(rng));
        let e = Exp::new(1.0 / self.tau_ms.max(1e-3)).map_or(self.tau_ms, |d| d.sample(rng));
        ((n + e) * speed).clamp(150.0, 60_000.0) as u64 * 1_000_000
    }
}

/// The label of a habitual person's style; the numbers make it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Style {
    /// Reads the task ahead and follows the robot.
    Sequencer,
    /// Looks at the state after every robot press (the ritual of the paper's 2-4).
    Checker,
    /// Commits to a guess after an unseen robot branch and presses on.
    Guesser,
    /// Starts as a checker and learns to plan over the session.
    Learner,
    Custom,
}

impl Style {
    pub fn name(self) -> &'static str {
        match self {
            Style::Sequencer => "sequencer",
            Style::Checker => "checker",
            Style::Guesser => "guesser",
            Style::Learner => "learner",
            Style::Custom => "custom",
        }
    }
}

/// What makes one habitual person.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HabitParams {
    pub style: Style,
    /// The most traces it holds.
    pub span: usize,
    /// Looking time the task display needs per button encoded.
    pub encode_ms: f64,
    /// A button looked at is encoded with this probability (attention wanders).
    pub encode_p: f64,
    /// Encoding strength varies from trace to trace: a normal offset of its activation.
    pub strength_sd: f64,
    /// Power-law decay of a presentation's activation.
    pub decay: f64,
    /// Activation at which recall succeeds half the time, and the spread of that threshold.
    pub threshold: f64,
    pub noise: f64,
    /// A recalled colour is a board neighbour's.
    pub swap_p: f64,
    /// A press lands on a neighbouring button.
    pub slip_p: f64,
    /// For an unknown button: the task display rather than the state display.
    pub task_pref: f64,
    /// How fast `task_pref` follows what paid off.
    pub learn_rate: f64,
    /// The habit of checking the state after the robot's press, at the start of the session.
    pub check_after_robot: f64,
    /// How much one use strengthens a habit.
    pub habit_gain: f64,
    /// After a mistake in the episode: checks the state before a press.
    pub caution: f64,
    /// While the robot moves at a branch it did not see taken: looks at the robot display.
    pub track_p: f64,
    /// After an unseen robot branch: commits to one branch as if it knew.
    pub commit_guess_p: f64,
    /// For an unknown button: presses blind instead of looking.
    pub blind_p: f64,
    /// Blind, it presses the colour it pressed last with this probability.
    pub perseveration: f64,
    /// Waiting for the robot this long, it checks the state.
    pub patience_ms: f64,
    /// Responses speed up by (1 + episodes)^(−practice).
    pub practice: f64,
    pub act_rt: ExGauss,
    pub reaction_rt: ExGauss,
    pub read_task: ExGauss,
    pub read_state: ExGauss,
    pub read_robot: ExGauss,
    /// Mean time between reconsiderations while waiting.
    pub recheck_ms: f64,
}

impl HabitParams {
    /// Reads ahead and follows the robot.
    pub fn sequencer() -> HabitParams {
        HabitParams {
            style: Style::Sequencer,
            span: 5,
            encode_ms: 1000.0,
            encode_p: 0.85,
            strength_sd: 0.35,
            decay: 0.45,
            threshold: -1.6,
            noise: 0.35,
            swap_p: 0.03,
            slip_p: 0.01,
            task_pref: 0.85,
            learn_rate: 0.05,
            check_after_robot: 0.1,
            habit_gain: 0.1,
            caution: 0.5,
            track_p: 0.6,
            commit_guess_p: 0.1,
            blind_p: 0.05,
            perseveration: 0.3,
            patience_ms: 8000.0,
            practice: 0.08,
            act_rt: ExGauss::new(650.0, 120.0, 250.0),
            reaction_rt: ExGauss::new(450.0, 90.0, 200.0),
            read_task: ExGauss::new(2000.0, 400.0, 700.0),
            read_state: ExGauss::new(450.0, 100.0, 150.0),
            read_robot: ExGauss::new(350.0, 80.0, 120.0),
            recheck_ms: 1200.0,
        }
    }

    /// Checks the state after every robot press.
    pub fn checker() -> HabitParams {
        HabitParams {
            style: Style::Checker,
            span: 3,
            encode_ms: 1300.0,
            encode_p: 0.75,
            decay: 0.55,
            threshold: -1.2,
            task_pref: 0.15,
            learn_rate: 0.0,
            check_after_robot: 0.8,
            habit_gain: 0.15,
            caution: 0.8,
            track_p: 0.15,
            commit_guess_p: 0.0,
            blind_p: 0.03,
            ..HabitParams::sequencer()
        }
    }

    /// Guesses and presses on.
    pub fn guesser() -> HabitParams {
        HabitParams {
            style: Style::Guesser,
            span: 4,
            encode_ms: 1100.0,
            encode_p: 0.8,
            decay: 0.5,
            threshold: -1.4,
            swap_p: 0.06,
            slip_p: 0.03,
            task_pref: 0.5,
            learn_rate: 0.03,
            check_after_robot: 0.05,
            caution: 0.3,
            track_p: 0.2,
            commit_guess_p: 0.7,
            blind_p: 0.25,
            perseveration: 0.5,
            patience_ms: 6000.0,
            act_rt: ExGauss::new(520.0, 100.0, 180.0),
            ..HabitParams::sequencer()
        }
    }

    /// Starts as a checker, learns to plan.
    pub fn learner() -> HabitParams {
        HabitParams {
            style: Style::Learner,
            task_pref: 0.2,
            learn_rate: 0.25,
            check_after_robot: 0.5,
            habit_gain: 0.05,
            span: 4,
            ..HabitParams::checker()
        }
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Option<HabitParams> {
        match name {
            "sequencer" => Some(HabitParams::sequencer()),
            "checker" => Some(HabitParams::checker()),
            "guesser" => Some(HabitParams::guesser()),
            "learner" => Some(HabitParams::learner()),
            _ => None,
        }
    }

    /// A person of the habitual population: the `i`-th style of the rotation sequencer,
    /// checker, checker, learner, guesser, sequencer, checker, learner, guesser, with its
    /// numbers varied around the style by `seed` (each seed its own people).
    pub fn drawn(i: usize, seed: u64) -> HabitParams {
        const ROTATION: [fn() -> HabitParams; 9] = [
            HabitParams::sequencer,
            HabitParams::checker,
            HabitParams::checker,
            HabitParams::learner,
            HabitParams::guesser,
            HabitParams::sequencer,
            HabitParams::checker,
            HabitParams::learner,
            HabitParams::guesser,
        ];
        let mut p = ROTATION[i % ROTATION.len()]();
        let mut rng =
            ChaCha8Rng::seed_from_u64(seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let mut vary = |x: f64, spread: f64| person::vary_uniform(&mut rng, x, spread);
        p.encode_ms = vary(p.encode_ms, 0.25);
        p.encode_p = vary(p.encode_p, 0.1).clamp(0.3, 1.0);
        p.decay = vary(p.decay, 0.15);
        p.threshold = vary(p.threshold, 0.15);
        p.task_pref = vary(p.task_pref, 0.3).clamp(0.02, 0.98);
        p.check_after_robot = vary(p.check_after_robot, 0.3).clamp(0.0, 0.98);
        p.track_p = vary(p.track_p, 0.3).clamp(0.0, 0.98);
        p.blind_p = vary(p.blind_p, 0.4).clamp(0.0, 0.9);
        p.act_rt.mu_ms = vary(p.act_rt.mu_ms, 0.2);
        p.patience_ms = vary(p.patience_ms, 0.2);
        let span_shift = (rng.random::<f64>() * 3.0) as usize; // 0, 1 or 2
        p.span = (p.span + span_shift).saturating_sub(1).clamp(2, 7);
        p
    }
}

/// One remembered button: what colour it recalls and when it was presented.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Trace {
    edge: EdgeId,
    colour: Colour,
    /// Its encoding strength: added to its activation.
    offset: f64,
    /// The most recent presentations (ns), newest last; `n` of them are set.
    presented: [u64; 6],
    n: u8,
}

impl Trace {
    fn new(edge: EdgeId, colour: Colour, offset: f64, t_ns: u64) -> Trace {
        let mut presented = [0; 6];
        presented[0] = t_ns;
        Trace {
            edge,
            colour,
            offset,
            presented,
            n: 1,
        }
    }

    fn present(&mut self, t_ns: u64) {
        let n = usize::from(self.n);
        if n < self.presented.len() {
            self.presented[n] = t_ns;
            self.n += 1;
        } else {
            self.presented.copy_within(1.., 0);
            self.presented[n - 1] = t_ns;
        }
    }

    fn activation(&self, t_ns: u64, decay: f64) -> f64 {
        let sum: f64 = self.presented[..usize::from(self.n)]
            .iter()
            .map(|&p| (t_ns.saturating_sub(p) as f64 * 1e-9 + 0.05).powf(-decay))
            .sum();
        sum.max(1e-12).ln() + self.offset
    }
}

/// The habitual participant. See the module documentation.
#[derive(Debug, Clone)]
pub struct Habitual {
    params: HabitParams,
    rng: ChaCha8Rng,
    // What it has learnt over the session.
    task_pref: f64,
    check_habit: f64,
    caution: f64,
    episodes: u32,
    // This episode.
    candidates: Vec<StateId>,
    path: Vec<EdgeId>,
    traces: Vec<Trace>,
    robot_seen: Option<Colour>,
    robot_moving: bool,
    just_heard_robot: bool,
    checked_at: Option<StateId>,
    mistakes: u32,
    state_checks_at_human: u32,
    planned_failures: u32,
    used_check_ritual: bool,
    preview_from: Option<u64>,
    display_from: Option<(GatherKind, u64)>,
    waiting_since: Option<u64>,
    last_colour: Option<Colour>,
    /// The colour it means with its press, and whether it came from memory.
    pending_press: Option<(Colour, Option<EdgeId>)>,
}

impl Habitual {
    pub fn new(params: HabitParams, seed: u64) -> Habitual {
        Habitual {
            task_pref: params.task_pref,
            check_habit: params.check_after_robot,
            caution: params.caution,
            params,
            rng: ChaCha8Rng::seed_from_u64(seed),
            episodes: 0,
            candidates: Vec::new(),
            path: Vec::new(),
            traces: Vec::new(),
            robot_seen: None,
            robot_moving: false,
            just_heard_robot: false,
            checked_at: None,
            mistakes: 0,
            state_checks_at_human: 0,
            planned_failures: 0,
            used_check_ritual: false,
            preview_from: None,
            display_from: None,
            waiting_since: None,
            last_colour: None,
            pending_press: None,
        }
    }

    pub fn params(&self) -> &HabitParams {
        &self.params
    }

    fn recall_p(&self, trace: &Trace, t_ns: u64) -> f64 {
        let a = trace.activation(t_ns, self.params.decay);
        1.0 / (1.0 + (-(a - self.params.threshold) / self.params.noise.max(1e-3)).exp())
    }

    fn trace(&self, edge: EdgeId) -> Option<&Trace> {
        self.traces.iter().find(|t| t.edge == edge)
    }

    /// The edge it means to take from `state`: the one on its path, the only human one, or
    /// none (a branch it did not plan).
    fn next_edge(&self, task: &TaskGraph, state: StateId) -> Option<EdgeId> {
        if let Some(&e) = self.path.iter().find(|&&e| task.edge(e).from == state) {
            return Some(e);
        }
        let out = task.outgoing(state);
        if out.len() == 1 {
            return Some(out[0]);
        }
        // An unplanned branch: the one it remembers, if any.
        out.iter().copied().find(|&e| self.trace(e).is_some())
    }

    fn remember(&mut self, edge: EdgeId, colour: Colour, t_ns: u64) {
        if let Some(t) = self.traces.iter_mut().find(|t| t.edge == edge) {
            t.present(t_ns);
            return;
        }
        if self.traces.len() >= self.params.span.max(1) {
            // The weakest goes.
            let decay = self.params.decay;
            if let Some(weakest) = (0..self.traces.len()).min_by(|&a, &b| {
                self.traces[a]
                    .activation(t_ns, decay)
                    .total_cmp(&self.traces[b].activation(t_ns, decay))
            }) {
                self.traces.remove(weakest);
            }
        }
        let sd = self.params.strength_sd.max(0.0);
        let offset = Normal::new(0.0, sd).map_or(0.0, |d| d.sample(&mut self.rng));
        self.traces.push(Trace::new(edge, colour, offset, t_ns));
    }

    /// Adds `p` for a press meant for `colour`: mostly that button, sometimes a neighbour.
    fn add_press(
        task: &TaskGraph,
        joint: &mut [f64; HumanAction::COUNT],
        colour: Colour,
        p: f64,
        slip: f64,
    ) {
        let (near, n) = task.human_board().neighbours(colour);
        joint[colour.index()] += p * (1.0 - slip);
        for c in &near[..n] {
            joint[c.index()] += p * slip / n as f64;
        }
    }

    /// Adds `p` for a blind press: the last colour again, else any.
    fn add_blind(&self, joint: &mut [f64; HumanAction::COUNT], p: f64) {
        let stay = match self.last_colour {
            Some(c) => {
                joint[c.index()] += p * self.params.perseveration;
                self.params.perseveration
            }
            None => 0.0,
        };
        for v in joint[..9].iter_mut() {
            *v += p * (1.0 - stay) / 9.0;
        }
    }

    /// Adds `p` for not knowing the next button: look it up, or press blind.
    fn add_unknown(&self, joint: &mut [f64; HumanAction::COUNT], p: f64) {
        let blind = self.params.blind_p;
        self.add_blind(joint, p * blind);
        joint[9] += p * (1.0 - blind) * self.task_pref;
        joint[10] += p * (1.0 - blind) * (1.0 - self.task_pref);
    }

    /// At a state it believes is its own, sure of it.
    fn decide_at(
        &self,
        task: &TaskGraph,
        state: StateId,
        t_ns: u64,
        joint: &mut [f64; HumanAction::COUNT],
        mass: f64,
    ) {
        let prm = &self.params;
        let ritual = if self.just_heard_robot {
            self.check_habit
        } else {
            0.0
        };
        let careful = if self.mistakes > 0 && self.checked_at != Some(state) {
            self.caution
        } else {
            0.0
        };
        let check = 1.0 - (1.0 - ritual) * (1.0 - careful);
        joint[10] += mass * check;
        let rest = mass * (1.0 - check);
        let recalled = self
            .next_edge(task, state)
            .and_then(|e| self.trace(e))
            .map(|t| (t.colour, self.recall_p(t, t_ns)));
        match recalled {
            Some((colour, r)) => {
                // A recalled colour may be a neighbour's.
                let (near, n) = task.human_board().neighbours(colour);
                Habitual::add_press(
                    task,
                    joint,
                    colour,
                    rest * r * (1.0 - prm.swap_p),
                    prm.slip_p,
                );
                for c in &near[..n] {
                    Habitual::add_press(
                        task,
                        joint,
                        *c,
                        rest * r * prm.swap_p / n as f64,
                        prm.slip_p,
                    );
                }
                self.add_unknown(joint, rest * (1.0 - r));
            }
            None => self.add_unknown(joint, rest),
        }
    }

    fn waited(&self, t_ns: u64) -> u64 {
        t_ns.saturating_sub(self.waiting_since.unwrap_or(t_ns))
    }
}

impl Person for Habitual {
    fn begin_episode(&mut self, task: &TaskGraph) {
        self.candidates = vec![task.start()];
        self.path.clear();
        self.traces.clear();
        self.robot_seen = None;
        self.robot_moving = false;
        self.just_heard_robot = false;
        self.checked_at = None;
        self.mistakes = 0;
        self.state_checks_at_human = 0;
        self.planned_failures = 0;
        self.used_check_ritual = false;
        self.preview_from = None;
        self.display_from = None;
        self.waiting_since = None;
        self.last_colour = None;
        self.pending_press = None;
    }

    fn end_episode(&mut self, _task: &TaskGraph, _mistakes: u32) {
        let prm = &self.params;
        // Many state checks where planning would have served: planning looks better.
        if self.state_checks_at_human >= 2 {
            self.task_pref += prm.learn_rate * (1.0 - self.task_pref);
        }
        // A planned button that failed: the plan looks worse.
        if self.planned_failures > 0 {
            self.task_pref -= prm.learn_rate * 0.5 * self.task_pref;
        }
        self.task_pref = self.task_pref.clamp(0.02, 0.98);
        if !self.used_check_ritual {
            self.check_habit *= 1.0 - prm.habit_gain * 0.5;
        }
        self.caution *= 0.9;
        self.episodes += 1;
    }

    fn perceive(&mut self, task: &TaskGraph, view: &WorldView, t_ns: u64, event: &Event) {
        match *event {
            Event::PreviewStart => self.preview_from = Some(t_ns),
            Event::PreviewEnd => {
                let from = self.preview_from.take().unwrap_or(t_ns);
                self.read_task(task, from, t_ns);
            }
            Event::GatherDisplay { kind } => {
                self.display_from = Some((kind, t_ns));
                match kind {
                    GatherKind::State => self.see_state(task, view.state, t_ns),
                    GatherKind::Robot => self.robot_seen = view.robot_target,
                    GatherKind::Task => {}
                }
            }
            Event::GatherEnd { kind } => {
                if let Some((shown, from)) = self.display_from.take()
                    && shown == kind
                    && kind == GatherKind::Task
                {
                    self.read_task(task, from, t_ns);
                }
            }
            Event::Shown { kind } => match kind {
                // Shown unasked: a glance of the usual reading time.
                GatherKind::Task => {
                    let look = (self.params.read_task.mu_ms * 1e6) as u64;
                    self.read_task(task, t_ns, t_ns + look);
                }
                GatherKind::State => self.see_state(task, view.state, t_ns),
                GatherKind::Robot => self.robot_seen = view.robot_target,
            },
            Event::RobotMotionStart { target, .. } => {
                self.robot_moving = true;
                if view.showing(GatherKind::Robot) {
                    self.robot_seen = Some(target);
                }
            }
            Event::Mistake { colour, .. } => {
                self.mistakes += 1;
                self.caution = self.caution.max(self.params.caution);
                if let Some((c, meant)) = self.pending_press.take()
                    && c == colour
                {
                    match meant {
                        // Its memory was wrong: the trace goes.
                        Some(e) => {
                            self.traces.retain(|t| t.edge != e);
                            if self.path.contains(&e) {
                                self.planned_failures += 1;
                            }
                        }
                        // A blind press: that colour is not it from here.
                        None => {
                            let keep: Vec<StateId> = self
                                .candidates
                                .iter()
                                .copied()
                                .filter(|&s| task.transition(s, Actor::Human, colour).is_none())
                                .collect();
                            if !keep.is_empty() {
                                self.candidates = keep;
                            }
                        }
                    }
                }
            }
            Event::Transition {
                actor, edge, to, ..
            } => match actor {
                Actor::Human => {
                    self.pending_press = None;
                    self.candidates = vec![to];
                    self.traces.retain(|t| t.edge != edge);
                    // Pressing primes the next button of the chain.
                    if let Some(next) = self.next_edge(task, to)
                        && let Some(t) = self.traces.iter_mut().find(|t| t.edge == next)
                    {
                        t.present(t_ns);
                    }
                    self.waiting_since = None;
                }
                Actor::Robot => {
                    self.robot_moving = false;
                    if view.showing(GatherKind::State) {
                        self.see_state(task, to, t_ns);
                    } else {
                        self.hear_robot(task);
                    }
                    self.robot_seen = None;
                    self.just_heard_robot = true;
                    self.waiting_since = None;
                }
            },
            _ => {}
        }
    }

    fn policy(&self, task: &TaskGraph, t_ns: u64) -> ActionPolicy {
        let prm = &self.params;
        let mut joint = [0.0; HumanAction::COUNT];
        let mut p_wait = 0.0;
        let human: Vec<StateId> = self
            .candidates
            .iter()
            .copied()
            .filter(|&s| task.actor_at(s) == Some(Actor::Human))
            .collect();
        let at_goal = self.candidates.iter().all(|&s| s == task.goal());
        if !human.is_empty() && human.len() == self.candidates.len() {
            if human.len() == 1 {
                self.decide_at(task, human[0], t_ns, &mut joint, 1.0);
            } else {
                // Unsure of its state: look, or press for one of them at random.
                let guess = prm.blind_p.max(prm.commit_guess_p * 0.5);
                joint[10] += 1.0 - guess;
                let each = guess / human.len() as f64;
                for &s in &human {
                    self.decide_at(task, s, t_ns, &mut joint, each);
                }
            }
        } else if at_goal {
            // Done, it thinks; the longer nothing happens the likelier it looks.
            let look = (self.waited(t_ns) as f64 * 1e-6 / prm.patience_ms).min(1.0);
            joint[10] = look;
            p_wait = 1.0 - look;
        } else {
            // The robot's turn (or a mix it cannot tell apart): it waits, watches, or checks.
            let branching = self
                .candidates
                .iter()
                .any(|&s| task.actor_at(s) == Some(Actor::Robot) && task.outgoing(s).len() > 1);
            let track = if branching && self.robot_moving && self.robot_seen.is_none() {
                prm.track_p
            } else {
                0.0
            };
            let bored: f64 = if self.waited(t_ns) as f64 * 1e-6 > prm.patience_ms {
                0.6
            } else {
                0.02
            };
            let unsure = if self.candidates.len() > 1 { 0.3 } else { 0.0 };
            joint[11] = track;
            joint[10] = (1.0 - track) * (bored + unsure).min(0.9);
            p_wait = 1.0 - joint[11] - joint[10];
        }
        // Numerical tidying: the parts add up to one.
        ActionPolicy::tidy(joint, p_wait)
    }

    fn commit(&mut self, task: &TaskGraph, t_ns: u64, chosen: Option<HumanAction>) {
        let sure = (self.candidates.len() == 1).then(|| self.candidates[0]);
        match chosen {
            None => {
                self.waiting_since.get_or_insert(t_ns);
                return;
            }
            Some(HumanAction::Press(c)) => {
                // Was it a recall? Then it was a presentation of that trace.
                let meant = sure
                    .and_then(|s| self.next_edge(task, s))
                    .filter(|&e| self.trace(e).is_some_and(|t| t.colour == c));
                if let Some(e) = meant
                    && let Some(t) = self.traces.iter_mut().find(|t| t.edge == e)
                {
                    t.present(t_ns);
                }
                self.pending_press = Some((c, meant));
                self.last_colour = Some(c);
            }
            Some(HumanAction::Gather(GatherKind::State)) => {
                if self.just_heard_robot {
                    self.used_check_ritual = true;
                    self.check_habit += self.params.habit_gain * (1.0 - self.check_habit);
                }
                if sure.is_some_and(|s| task.actor_at(s) == Some(Actor::Human)) {
                    self.state_checks_at_human += 1;
                }
            }
            Some(HumanAction::Gather(_)) => {}
        }
        self.just_heard_robot = false;
        self.waiting_since = None;
    }

    fn uniform(&mut self) -> f64 {
        crate::person::uniform(&mut self.rng)
    }

    fn delay_ns(&mut self, delay: Delay) -> u64 {
        let speed = (1.0 + f64::from(self.episodes)).powf(-self.params.practice);
        let prm = &self.params;
        let timing = match delay {
            Delay::Act => prm.act_rt,
            Delay::Reaction => prm.reaction_rt,
            Delay::Read(GatherKind::Task) => prm.read_task,
            Delay::Read(GatherKind::State) => prm.read_state,
            Delay::Read(GatherKind::Robot) => prm.read_robot,
            Delay::Recheck => return crate::person::recheck_ns(&mut self.rng, prm.recheck_ms),
        };
        timing.sample_ns(&mut self.rng, speed)
    }

    fn snapshot(&self, t_ns: u64) -> BeliefSnapshot {
        let (states, mu_s, alpha_s) = crate::person::even_over(&self.candidates);
        BeliefSnapshot {
            states,
            mu_s,
            alpha_s,
            path: self.path.clone(),
            memory: self
                .traces
                .iter()
                .map(|t| (t.edge, t.colour, self.recall_p(t, t_ns)))
                .collect(),
            robot_target: self.robot_seen,
        }
    }

    fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }
}

impl Habitual {
    /// The task display was on from `from_ns` to `to_ns`: it picks a path from where it
    /// thinks it is and encodes the buttons along it, one per `encode_ms`.
    fn read_task(&mut self, task: &TaskGraph, from_ns: u64, to_ns: u64) {
        let from = match self.candidates.len() {
            0 => task.start(),
            1 => self.candidates[0],
            n => self.candidates[self.rng.random_range(0..n)],
        };
        self.path = self.choose_path(task, from);
        let looked_ms = to_ns.saturating_sub(from_ns) as f64 * 1e-6;
        let can = (looked_ms / self.params.encode_ms.max(1.0)) as usize;
        let human: Vec<EdgeId> = self
            .path
            .iter()
            .copied()
            .filter(|&e| task.edge(e).actor == Actor::Human)
            .take(can.min(self.params.span))
            .collect();
        let step = (self.params.encode_ms * 1e6) as u64;
        for (i, e) in human.into_iter().enumerate() {
            if !self.rng.random_bool(self.params.encode_p.clamp(0.0, 1.0)) {
                continue;
            }
            let at = from_ns
                .saturating_add(step.saturating_mul(i as u64 + 1))
                .min(to_ns);
            self.remember(e, task.edge(e).colour, at);
        }
    }

    /// The state display: the true state and its next buttons.
    fn see_state(&mut self, task: &TaskGraph, state: StateId, t_ns: u64) {
        self.candidates = vec![state];
        self.checked_at = Some(state);
        for &e in task.outgoing(state) {
            if task.edge(e).actor == Actor::Human {
                self.remember(e, task.edge(e).colour, t_ns);
            }
        }
        if task.actor_at(state) == Some(Actor::Human)
            && !self.path.iter().any(|&e| task.edge(e).from == state)
        {
            // Off its plan: the way on is whatever the display shows first.
            self.path.clear();
        }
    }

    /// The robot's press: along the edge it saw it go for, or every robot edge; perhaps it
    /// commits to one of them at once.
    fn hear_robot(&mut self, task: &TaskGraph) {
        let mut next: Vec<StateId> = Vec::new();
        for &s in &self.candidates {
            if task.actor_at(s) != Some(Actor::Robot) {
                continue;
            }
            let seen = self
                .robot_seen
                .and_then(|c| task.transition(s, Actor::Robot, c));
            match seen {
                Some(e) => next.push(task.edge(e).to),
                None => next.extend(task.outgoing(s).iter().map(|&e| task.edge(e).to)),
            }
        }
        if next.is_empty() {
            // It thought it was its own turn: somewhere after some robot press.
            next.extend(
                task.edges()
                    .iter()
                    .filter(|e| e.actor == Actor::Robot)
                    .map(|e| e.to),
            );
        }
        next.sort_unstable();
        next.dedup();
        if next.len() > 1
            && self
                .rng
                .random_bool(self.params.commit_guess_p.clamp(0.0, 1.0))
        {
            let pick = next[self.rng.random_range(0..next.len())];
            next = vec![pick];
        }
        self.candidates = next;
    }

    /// A path from `from` to the goal: the fewest own presses for a sequencer, else the
    /// branch listed first on the display (the lowest colour) — a habit, not a plan.
    fn choose_path(&mut self, task: &TaskGraph, from: StateId) -> Vec<EdgeId> {
        let presses = task.own_presses();
        let shortest = self.params.style == Style::Sequencer;
        let mut path = Vec::new();
        let mut at = from;
        while at != task.goal() {
            let out = task.outgoing(at);
            let pick = if shortest {
                out.iter().copied().min_by_key(|&e| {
                    let edge = task.edge(e);
                    (
                        presses[edge.to.index()] + usize::from(edge.actor == Actor::Human),
                        edge.colour.index(),
                    )
                })
            } else {
                out.iter()
                    .copied()
                    .min_by_key(|&e| task.edge(e).colour.index())
            };
            let Some(e) = pick else { break };
            path.push(e);
            at = task.edge(e).to;
        }
        path
    }
}
