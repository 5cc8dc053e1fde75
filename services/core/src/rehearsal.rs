//! The fifth simulated participant model, `rehearsal`: written blind to the belief filter (its
//! code, its documentation and its figures unread) so that it is held-out data nobody tuned
//! on. It follows the paper's account of people — memory is the limit, people learn the game
//! in a habituation phase and go on learning, some come to rely on the state display ("a local
//! optimum in the human learning process"), a few presses are wrong — with mechanics none of
//! the other four models has. The reason for the set: a person who keeps the buttons alive by
//! saying them over to itself must choose, while the robot is slow, between watching the arm
//! and rehearsing, and what it learns from its own successes and mistakes is which of its
//! habits pay; so a filter that assumes a fixed person, or episodes independent of each other,
//! meets a person who changes from episode to episode and carries the last one into the next.
//!
//! - **Memory is a rehearsal loop.** A look at the task (the preview, the task display) reads
//!   the way it plans edge by edge, `read_ms` an edge (faster with practice); each of its own
//!   buttons read enters the loop by its serial position: `encode_p × primacy^k` for the
//!   `k`-th, the last one read at least `recency` (primacy and recency of a list learnt from
//!   a description). While it rehearses, an item is lost at a rate set by the loop's cycle,
//!   `c = n × rehearse_ms` for `n` items: `(c / span_ms)^4` a cycle — one or two items hold,
//!   five leak fast (what can be said in about two seconds). While it does not rehearse —
//!   reading a display, watching the arm, or with its mind wandering — each item is lost with
//!   a mean life of `unrehearsed_ms`, so a slow robot costs memory to a person who is not
//!   rehearsing. A state display puts the button of the shown state into the loop.
//! - **Learning the game: values learnt from its own outcomes.** Every choice is scored in a
//!   context — at its turn the button is recalled (`Known`), not recalled (`Unknown`), or it
//!   is unsure of the state (`Lost`); while the robot moves at a branch it has not seen
//!   (`Watch`); while the robot moves and it holds nothing (`Idle`) — by a value `Q` per
//!   context and choice (press, look at the state, look at the task, watch the robot, wait).
//!   It chooses by a softmax with inverse temperature `beta × (1 + episodes)^beta_growth` (it
//!   explores less as it learns), and each value moves by `learn_rate` towards the return of
//!   the choice: its next `horizon` steps — `+1` for a press that worked, `−1` for a buzz,
//!   `−time_cost` a second of a display held (errors per second, the paper's w) — discounted
//!   by `discount` a press. Starting values (`q_*`) make the styles:
//!   a person who starts out trusting the state display is rewarded by it and may stay there.
//! - **Attention tied to the robot's motion, with fatigue.** At the start of each robot turn
//!   its mind wanders with probability `wander_p × (1 + fatigue × progress)` (progress: the
//!   share of `fatigue_episodes` played, at most one), till the robot's press is heard: it
//!   neither watches nor rehearses, and it reacts late (`return_ms` more). At its own turn an
//!   action slip (a random button) has probability `slip_p × (1 + fatigue × progress)`.
//! - **The last episode lingers.** At a branch (its own, or the robot's when it plans) it takes
//!   an edge with weight `1 + familiar_pull` if its colour is one it pressed in the previous
//!   episode, else `1`: the way that sounds familiar, not the nearest, the shortest or a
//!   colour order. A guess (a press of a button not recalled) is the button it pressed at the
//!   same place of the previous episode's order with probability `intrusion_p` (proactive
//!   interference), else any button but the last one it pressed.
//! - **State by its own inference.** It tracks a set of candidate states: a press that works
//!   moves each candidate along its edge of that colour, a buzz removes the candidates where
//!   the colour would have worked, the robot's press moves every robot candidate along each
//!   robot edge it did not see taken (its guess: the edge of its way). Unsure, it is `Lost`;
//!   a robot that keeps still `patience_ms` on what it thinks is the robot's turn makes it
//!   `Lost` too.
//! - **Timing is gamma**: an action's time is `t0_ms` (shorter with practice) plus `scan_ms`
//!   per item in the loop (a serial scan of the loop) plus a gamma variate of shape
//!   `gamma_shape` and mean `act_mean_ms`; reading times are gamma around their means.
//! - People are drawn per seed around four presets (rehearser, glancer, gambler, wanderer),
//!   their numbers varied log-normally.

use std::sync::Arc;

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp, Gamma};

use crate::person::{self, ActionPolicy, BeliefSnapshot, Decision, Delay, Person, WorldView};
use crate::rules::{Event, GatherKind, HumanAction};
use crate::task::{Actor, Colour, EdgeId, StateId, TaskGraph};

/// The label of a rehearsal person's style; the numbers make it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RehearsalStyle {
    /// Reads the task, rehearses well, values planning.
    Rehearser,
    /// Starts out trusting the state display and learns slowly: stays there.
    Glancer,
    /// Starts out valuing a guess, watches little, learns fast from its buzzes.
    Gambler,
    /// Its mind wanders while the robot moves, more and more as the session goes on.
    Wanderer,
    Custom,
}

impl RehearsalStyle {
    pub fn name(self) -> &'static str {
        match self {
            RehearsalStyle::Rehearser => "rehearser",
            RehearsalStyle::Glancer => "glancer",
            RehearsalStyle::Gambler => "gambler",
            RehearsalStyle::Wanderer => "wanderer",
            RehearsalStyle::Custom => "custom",
        }
    }
}

/// What makes one rehearsal person.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RehearsalParams {
    pub style: RehearsalStyle,
    /// Looking time per edge of the way read off the task (preview or display), before
    /// practice.
    pub read_ms: f64,
    /// Edges it means to read on a look at the task display.
    pub want_edges: f64,
    /// Chance that the first of its own buttons read enters the loop; each later one has
    /// `primacy` times the chance of the one before; the last one read at least `recency`.
    pub encode_p: f64,
    pub primacy: f64,
    pub recency: f64,
    /// Time to say one item over: the loop's cycle is the items held times this.
    pub rehearse_ms: f64,
    /// The cycle at which an item is lost about once a cycle.
    pub span_ms: f64,
    /// Mean life of an item while it does not rehearse.
    pub unrehearsed_ms: f64,
    /// At a branch: the extra weight of an edge whose colour it pressed in the last episode.
    pub familiar_pull: f64,
    /// A guess is the last episode's button at the same place in the order.
    pub intrusion_p: f64,
    /// Starting values: pressing a recalled button, pressing a guess, looking at the state,
    /// looking at the task, watching the robot, waiting. A look when the button is recalled
    /// starts at the look's value less `q_known − q_guess` (worth less what it already has).
    pub q_known: f64,
    pub q_guess: f64,
    pub q_state: f64,
    pub q_task: f64,
    pub q_watch: f64,
    pub q_wait: f64,
    /// How far a value moves towards a return.
    pub learn_rate: f64,
    /// A return's discount per press, and how many steps it counts (a step: a press's
    /// outcome or a display held).
    pub discount: f64,
    pub horizon: u32,
    /// Errors per second of a display held (the subjective w).
    pub time_cost: f64,
    /// Inverse temperature of the softmax, and its growth with the episodes played.
    pub beta: f64,
    pub beta_growth: f64,
    /// Power-law practice: reading and the non-decision time shrink by `(1 + episodes)^−this`.
    pub practice: f64,
    /// Mind-wandering at the start of a robot turn; an action slip at its own turn; how much
    /// both grow by the end of `fatigue_episodes` episodes (times `1 + fatigue`).
    pub wander_p: f64,
    pub slip_p: f64,
    pub fatigue: f64,
    pub fatigue_episodes: f64,
    /// Mean extra reaction time when its mind was wandering.
    pub return_ms: f64,
    /// The robot's turn (as it thinks) and nothing heard this long: it is lost.
    pub patience_ms: f64,
    /// Non-decision time, time per item of the loop scanned, the gamma's shape and mean.
    pub t0_ms: f64,
    pub scan_ms: f64,
    pub gamma_shape: f64,
    pub act_mean_ms: f64,
    /// Non-decision time of a reaction to the robot's press.
    pub reaction_ms: f64,
    pub read_state_ms: f64,
    pub read_robot_ms: f64,
    /// Mean time between reconsiderations while waiting.
    pub recheck_ms: f64,
}

impl RehearsalParams {
    /// Reads the task, rehearses well, values planning.
    pub fn rehearser() -> RehearsalParams {
        RehearsalParams {
            style: RehearsalStyle::Rehearser,
            read_ms: 550.0,
            want_edges: 5.0,
            encode_p: 0.95,
            primacy: 0.85,
            recency: 0.7,
            rehearse_ms: 380.0,
            span_ms: 1_900.0,
            unrehearsed_ms: 7_000.0,
            familiar_pull: 1.5,
            intrusion_p: 0.35,
            q_known: 1.4,
            q_guess: 0.0,
            q_state: 0.7,
            q_task: 0.9,
            q_watch: 1.0,
            q_wait: 0.8,
            learn_rate: 0.15,
            discount: 0.5,
            horizon: 4,
            time_cost: 1.0 / 3.0,
            beta: 4.0,
            beta_growth: 0.3,
            practice: 0.12,
            wander_p: 0.08,
            slip_p: 0.008,
            fatigue: 0.8,
            fatigue_episodes: 25.0,
            return_ms: 700.0,
            patience_ms: 9_000.0,
            t0_ms: 320.0,
            scan_ms: 60.0,
            gamma_shape: 3.0,
            act_mean_ms: 550.0,
            reaction_ms: 280.0,
            read_state_ms: 450.0,
            read_robot_ms: 350.0,
            recheck_ms: 900.0,
        }
    }

    /// Starts out trusting the state display and learns slowly: stays there (the paper's
    /// participants 2-4).
    pub fn glancer() -> RehearsalParams {
        RehearsalParams {
            style: RehearsalStyle::Glancer,
            encode_p: 0.8,
            primacy: 0.7,
            rehearse_ms: 450.0,
            span_ms: 1_700.0,
            q_known: 1.2,
            q_state: 1.3,
            q_task: 0.3,
            q_watch: 0.7,
            learn_rate: 0.06,
            beta: 5.0,
            beta_growth: 0.2,
            ..RehearsalParams::rehearser()
        }
    }

    /// Starts out valuing a guess, watches little, learns fast from its buzzes.
    pub fn gambler() -> RehearsalParams {
        RehearsalParams {
            style: RehearsalStyle::Gambler,
            q_guess: 0.6,
            q_state: 0.6,
            q_task: 0.6,
            q_watch: 0.4,
            q_wait: 1.0,
            learn_rate: 0.3,
            time_cost: 0.45,
            beta: 3.0,
            beta_growth: 0.4,
            slip_p: 0.012,
            t0_ms: 240.0,
            act_mean_ms: 380.0,
            ..RehearsalParams::rehearser()
        }
    }

    /// Its mind wanders while the robot moves, more and more as the session goes on.
    pub fn wanderer() -> RehearsalParams {
        RehearsalParams {
            style: RehearsalStyle::Wanderer,
            unrehearsed_ms: 5_000.0,
            wander_p: 0.25,
            fatigue: 1.5,
            slip_p: 0.01,
            return_ms: 1_200.0,
            q_state: 0.9,
            ..RehearsalParams::rehearser()
        }
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Option<RehearsalParams> {
        match name {
            "rehearser" => Some(RehearsalParams::rehearser()),
            "glancer" => Some(RehearsalParams::glancer()),
            "gambler" => Some(RehearsalParams::gambler()),
            "wanderer" => Some(RehearsalParams::wanderer()),
            _ => None,
        }
    }

    /// A person of the rehearsal population: the `i`-th of the rotation rehearser, glancer,
    /// gambler, wanderer, its numbers scaled by log-normal factors drawn from `seed`.
    pub fn drawn(i: usize, seed: u64) -> RehearsalParams {
        const ROTATION: [fn() -> RehearsalParams; 4] = [
            RehearsalParams::rehearser,
            RehearsalParams::glancer,
            RehearsalParams::gambler,
            RehearsalParams::wanderer,
        ];
        let mut p = ROTATION[i % ROTATION.len()]();
        let mut rng = ChaCha8Rng::seed_from_u64(seed.rotate_left(17) ^ 0x00E4_EA25_A150_0005);
        let mut scale = |x: f64, sigma: f64| person::vary_log_normal(&mut rng, x, sigma);
        p.read_ms = scale(p.read_ms, 0.15);
        p.encode_p = scale(p.encode_p, 0.1).clamp(0.4, 1.0);
        p.primacy = scale(p.primacy, 0.1).clamp(0.4, 1.0);
        p.recency = scale(p.recency, 0.15).clamp(0.2, 1.0);
        p.rehearse_ms = scale(p.rehearse_ms, 0.15);
        p.span_ms = scale(p.span_ms, 0.15);
        p.unrehearsed_ms = scale(p.unrehearsed_ms, 0.25);
        p.familiar_pull = scale(p.familiar_pull, 0.3);
        p.intrusion_p = scale(p.intrusion_p, 0.3).clamp(0.0, 0.8);
        // Starting values: shifted, not scaled (they may be near zero).
        p.q_state += 0.15 * scale(1.0, 1.0).ln();
        p.q_task += 0.15 * scale(1.0, 1.0).ln();
        p.q_guess += 0.15 * scale(1.0, 1.0).ln();
        p.q_watch += 0.15 * scale(1.0, 1.0).ln();
        p.learn_rate = scale(p.learn_rate, 0.3).clamp(0.0, 0.6);
        p.time_cost = scale(p.time_cost, 0.3);
        p.beta = scale(p.beta, 0.2);
        p.wander_p = scale(p.wander_p, 0.3).clamp(0.0, 0.6);
        p.slip_p = scale(p.slip_p, 0.3).clamp(0.0, 0.05);
        p.fatigue = scale(p.fatigue, 0.3);
        p.t0_ms = scale(p.t0_ms, 0.15);
        p.act_mean_ms = scale(p.act_mean_ms, 0.2);
        p
    }
}

/// Where a choice is made, for its value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ctx {
    /// Its turn, the state sure, the button recalled.
    Known,
    /// Its turn, the state sure, the button not recalled.
    Unknown,
    /// Its turn (as it thinks), the state unsure.
    Lost,
    /// The robot moves at a branch it has not seen.
    Watch,
    /// The robot moves, and it holds nothing for its next press.
    Idle,
}

/// What it chooses, for its value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Choice {
    Press,
    State,
    Task,
    Watch,
    Wait,
}

/// One button in the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Item {
    edge: EdgeId,
    colour: Colour,
}

/// A choice whose return is still being counted.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Open {
    ctx: Ctx,
    choice: Choice,
    steps: u32,
    presses: u32,
    ret: f64,
}

/// The latent cause of one atom of the policy: what the commit must make true.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Atom {
    p: f64,
    action: Option<HumanAction>,
    /// The choice it stands for (`None`: a slip or a wait that is no choice).
    valued: Option<(Ctx, Choice)>,
    /// Whether the button needed now was still in the loop (`None`: not resolved here).
    held: Option<bool>,
}

/// A gathering button it holds: kind, since when, since when shown.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Holding {
    kind: GatherKind,
    start_ns: u64,
    shown_ns: Option<u64>,
}

/// A simulated person of the rehearsal model.
#[derive(Debug, Clone)]
pub struct Rehearsal {
    /// Shared, not copied: the ideal observer clones a person for every particle.
    params: Arc<RehearsalParams>,
    /// Its hidden state's draws and its decisions.
    rng: ChaCha8Rng,
    /// Its timing's draws (kept apart so that timing never moves its memory).
    timing: SplitMix,
    episodes_done: u32,
    q: [[f64; 5]; 5],
    /// The buttons it pressed with success in the last episode, in order.
    previous: Vec<Colour>,
    // The episode.
    items: Vec<Item>,
    way: Vec<EdgeId>,
    /// The state each edge of the way leaves from.
    way_from: Vec<StateId>,
    candidates: Vec<StateId>,
    guess: StateId,
    pressed: Vec<Colour>,
    last_press: Option<Colour>,
    seen_target: Option<Colour>,
    holding: Option<Holding>,
    wandering: bool,
    was_wandering: bool,
    settled: bool,
    running: bool,
    preview_start_ns: u64,
    turn_start_ns: u64,
    last_update_ns: u64,
    open: Vec<Open>,
}

fn ctx_index(c: Ctx) -> usize {
    c as usize
}

fn choice_index(c: Choice) -> usize {
    c as usize
}

/// The three choices of its own turn, in the order of their atoms.
const OWN: [Choice; 3] = [Choice::Press, Choice::State, Choice::Task];

impl Rehearsal {
    pub fn new(params: RehearsalParams, seed: u64) -> Rehearsal {
        let mut q = [[0.0; 5]; 5];
        for ctx in [Ctx::Known, Ctx::Unknown, Ctx::Lost] {
            let row = &mut q[ctx_index(ctx)];
            row[choice_index(Choice::Press)] = if ctx == Ctx::Known {
                params.q_known
            } else {
                params.q_guess
            };
            // A look when it already has the button is worth a look less what it has.
            let known = if ctx == Ctx::Known {
                params.q_guess - params.q_known
            } else {
                0.0
            };
            row[choice_index(Choice::State)] = params.q_state + known;
            row[choice_index(Choice::Task)] = params.q_task + known;
        }
        q[ctx_index(Ctx::Watch)][choice_index(Choice::Watch)] = params.q_watch;
        q[ctx_index(Ctx::Watch)][choice_index(Choice::Wait)] = params.q_wait;
        q[ctx_index(Ctx::Idle)][choice_index(Choice::Wait)] = params.q_wait;
        q[ctx_index(Ctx::Idle)][choice_index(Choice::Task)] = params.q_task;
        Rehearsal {
            params: Arc::new(params),
            rng: ChaCha8Rng::seed_from_u64(seed),
            timing: SplitMix(seed ^ TIMING_SALT),
            episodes_done: 0,
            q,
            previous: Vec::new(),
            items: Vec::new(),
            way: Vec::new(),
            way_from: Vec::new(),
            candidates: vec![StateId(0)],
            guess: StateId(0),
            pressed: Vec::new(),
            last_press: None,
            seen_target: None,
            holding: None,
            wandering: false,
            was_wandering: false,
            settled: false,
            running: false,
            preview_start_ns: 0,
            turn_start_ns: 0,
            last_update_ns: 0,
            open: Vec::new(),
        }
    }

    pub fn params(&self) -> &RehearsalParams {
        &self.params
    }

    fn value(&self, ctx: Ctx, choice: Choice) -> f64 {
        self.q[ctx_index(ctx)][choice_index(choice)]
    }

    /// The softmax's inverse temperature now.
    fn beta_now(&self) -> f64 {
        self.params.beta * (1.0 + f64::from(self.episodes_done)).powf(self.params.beta_growth)
    }

    /// Practice's factor on reading and on the non-decision time.
    fn practised(&self) -> f64 {
        (1.0 + f64::from(self.episodes_done)).powf(-self.params.practice)
    }

    /// Fatigue's factor on lapses of attention.
    fn tired(&self) -> f64 {
        let progress =
            (f64::from(self.episodes_done) / self.params.fatigue_episodes.max(1.0)).min(1.0);
        1.0 + self.params.fatigue * progress
    }

    fn wander_now(&self) -> f64 {
        (self.params.wander_p * self.tired()).clamp(0.0, 0.95)
    }

    fn slip_now(&self) -> f64 {
        (self.params.slip_p * self.tired()).clamp(0.0, 0.5)
    }

    /// Whether it is saying its items over now.
    fn rehearsing(&self) -> bool {
        self.running && self.holding.is_none() && !self.wandering
    }

    /// The chance that one item survives `dt_ns` with `n` items in the loop, rehearsing or
    /// not.
    fn survival(&self, dt_ns: u64, n: usize, rehearsing: bool) -> f64 {
        let dt_ms = dt_ns as f64 / 1e6;
        if dt_ms <= 0.0 || n == 0 {
            return 1.0;
        }
        if rehearsing {
            let cycle = n as f64 * self.params.rehearse_ms.max(1.0);
            let per_cycle = (cycle / self.params.span_ms.max(1.0)).powi(4);
            (-dt_ms / cycle * per_cycle).exp()
        } else {
            (-dt_ms / self.params.unrehearsed_ms.max(1.0)).exp()
        }
    }

    /// Loses items to the time since the last update (the hazard set by the loop as it was),
    /// keeping `keep` whatever happens.
    fn advance(&mut self, t_ns: u64, keep: Option<EdgeId>) {
        let dt = t_ns.saturating_sub(self.last_update_ns);
        if dt > 0 && !self.items.is_empty() {
            let p = self.survival(dt, self.items.len(), self.rehearsing());
            let mut kept = Vec::with_capacity(self.items.len());
            for item in std::mem::take(&mut self.items) {
                let u = person::uniform(&mut self.rng);
                if Some(item.edge) == keep || u < p {
                    kept.push(item);
                }
            }
            self.items = kept;
        }
        self.last_update_ns = self.last_update_ns.max(t_ns);
    }

    /// The edge of its way from its guessed state.
    fn way_edge(&self, task: &TaskGraph) -> Option<EdgeId> {
        self.way
            .iter()
            .copied()
            .find(|&e| task.edge(e).from == self.guess)
    }

    /// The item in the loop for the press its way asks for now.
    fn current_item(&self, task: &TaskGraph) -> Option<Item> {
        let edge = self.way_edge(task)?;
        self.items.iter().copied().find(|i| i.edge == edge)
    }

    /// An edge of `state`, weighted by familiarity with the last episode's colours.
    fn pick_edge(&mut self, task: &TaskGraph, state: StateId) -> Option<EdgeId> {
        let outs = task.outgoing(state);
        let weight = |e: EdgeId| {
            if self.previous.contains(&task.edge(e).colour) {
                1.0 + self.params.familiar_pull.max(0.0)
            } else {
                1.0
            }
        };
        let total: f64 = outs.iter().map(|&e| weight(e)).sum();
        let u = person::uniform(&mut self.rng) * total;
        let mut acc = 0.0;
        for &e in outs {
            acc += weight(e);
            if u < acc {
                return Some(e);
            }
        }
        outs.last().copied()
    }

    /// A way from `from` to the goal, chosen branch by branch.
    fn plan_from(&mut self, task: &TaskGraph, from: StateId) -> Vec<EdgeId> {
        let mut way = Vec::new();
        let mut s = from;
        while let Some(e) = self.pick_edge(task, s) {
            way.push(e);
            s = task.edge(e).to;
        }
        way
    }

    /// Takes `way` as its way; the items off it go (the plan they belonged to is given up).
    fn set_way(&mut self, task: &TaskGraph, way: Vec<EdgeId>) {
        self.items.retain(|i| way.contains(&i.edge));
        self.way_from = way.iter().map(|&e| task.edge(e).from).collect();
        self.way = way;
    }

    /// Keeps a way through its guessed state: a new one if the old one misses it (the items
    /// off the new way go: the plan they belonged to is given up).
    fn ensure_way(&mut self, task: &TaskGraph) {
        if task.outgoing(self.guess).is_empty() || self.way_edge(task).is_some() {
            return;
        }
        let way = self.plan_from(task, self.guess);
        self.set_way(task, way);
    }

    /// Reads its way off the task for `duration_ns` from its guessed state: its own buttons
    /// enter the loop by their serial position.
    fn encode(&mut self, task: &TaskGraph, duration_ns: u64) {
        self.ensure_way(task);
        let read_ms = (self.params.read_ms * self.practised()).max(1.0);
        let n_edges = (duration_ns as f64 / 1e6 / read_ms).floor() as usize;
        let start = self
            .way
            .iter()
            .position(|&e| task.edge(e).from == self.guess)
            .unwrap_or(self.way.len());
        let own: Vec<EdgeId> = self.way[start..]
            .iter()
            .take(n_edges)
            .copied()
            .filter(|&e| task.edge(e).actor == Actor::Human)
            .collect();
        for (k, &edge) in own.iter().enumerate() {
            if self.items.iter().any(|i| i.edge == edge) {
                continue;
            }
            let mut p = self.params.encode_p * self.params.primacy.powi(k as i32);
            if k + 1 == own.len() {
                p = p.max(self.params.recency);
            }
            if person::uniform(&mut self.rng) < p.clamp(0.0, 1.0) {
                self.items.push(Item {
                    edge,
                    colour: task.edge(edge).colour,
                });
            }
        }
        let way = &self.way;
        self.items
            .sort_by_key(|i| way.iter().position(|&e| e == i.edge).unwrap_or(usize::MAX));
    }

    /// Sets its guess to `guess` if it is a candidate, else to the first candidate.
    fn settle_guess(&mut self, task: &TaskGraph, preferred: Option<StateId>) {
        self.candidates.sort();
        self.candidates.dedup();
        self.guess = match preferred {
            Some(s) if self.candidates.contains(&s) => s,
            _ => self.candidates.first().copied().unwrap_or(task.start()),
        };
        self.ensure_way(task);
    }

    /// A new turn begins at `t_ns` as it believes: the robot's turn may take its mind away.
    fn begin_turn(&mut self, task: &TaskGraph, t_ns: u64) {
        self.turn_start_ns = t_ns;
        self.settled = false;
        self.seen_target = None;
        self.wandering = task.actor_at(self.guess) == Some(Actor::Robot)
            && person::uniform(&mut self.rng) < self.wander_now();
    }

    /// The shown state is its state, and the shown next button is in the loop.
    fn read_state(&mut self, task: &TaskGraph, state: StateId, t_ns: u64) {
        self.candidates = vec![state];
        self.settle_guess(task, Some(state));
        self.turn_start_ns = t_ns;
        if let Some(edge) = self.way_edge(task)
            && task.edge(edge).actor == Actor::Human
            && !self.items.iter().any(|i| i.edge == edge)
        {
            self.items.insert(
                0,
                Item {
                    edge,
                    colour: task.edge(edge).colour,
                },
            );
        }
    }

    /// It saw the robot's target: its way goes along that edge.
    fn saw_robot(&mut self, task: &TaskGraph, target: Option<Colour>) {
        let Some(colour) = target else {
            return;
        };
        self.seen_target = Some(colour);
        let Some(edge) = task.transition(self.guess, Actor::Robot, colour) else {
            return;
        };
        if self.way_edge(task) != Some(edge) {
            let mut way = vec![edge];
            way.extend(self.plan_from(task, task.edge(edge).to));
            self.set_way(task, way);
        }
    }

    /// One step of every open return: a press's outcome (`+1` it worked, `−1` a buzz) or a
    /// display held (its seconds times `time_cost`, negative), discounted by the presses
    /// before it; a return of `horizon` steps closes and moves its value.
    fn step(&mut self, reward: f64, reward_is_press: bool) {
        let (discount, horizon, rate) = (
            self.params.discount,
            self.params.horizon.max(1),
            self.params.learn_rate,
        );
        let mut still = Vec::with_capacity(self.open.len());
        for mut o in std::mem::take(&mut self.open) {
            o.ret += discount.powi(o.presses as i32) * reward;
            o.steps += 1;
            if reward_is_press {
                o.presses += 1;
            }
            if o.steps >= horizon {
                let q = &mut self.q[ctx_index(o.ctx)][choice_index(o.choice)];
                *q += rate * (o.ret - *q);
            } else {
                still.push(o);
            }
        }
        self.open = still;
    }

    /// Closes every open return as it stands (the episode is over).
    fn close_all(&mut self) {
        let rate = self.params.learn_rate;
        for o in std::mem::take(&mut self.open) {
            let q = &mut self.q[ctx_index(o.ctx)][choice_index(o.choice)];
            *q += rate * (o.ret - *q);
        }
    }

    /// The softmax of the values of `choices` in `ctx`.
    fn softmax(&self, ctx: Ctx, choices: &[Choice]) -> Vec<f64> {
        let beta = self.beta_now();
        let v: Vec<f64> = choices.iter().map(|&c| beta * self.value(ctx, c)).collect();
        let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let e: Vec<f64> = v.iter().map(|x| (x - max).exp()).collect();
        let total: f64 = e.iter().sum();
        e.into_iter().map(|x| x / total).collect()
    }

    /// A guess: the last episode's button at this place of the order, else any but the last
    /// pressed.
    fn guesses(&self) -> Vec<(Colour, f64)> {
        let mut out = Vec::with_capacity(9);
        let intruder = self.previous.get(self.pressed.len()).copied();
        let rest = match intruder {
            Some(_) => 1.0 - self.params.intrusion_p.clamp(0.0, 1.0),
            None => 1.0,
        };
        let others: Vec<Colour> = Colour::ALL
            .into_iter()
            .filter(|&c| Some(c) != self.last_press)
            .collect();
        for &c in &others {
            out.push((c, rest / others.len() as f64));
        }
        if let Some(c) = intruder {
            let p = self.params.intrusion_p.clamp(0.0, 1.0);
            match out.iter_mut().find(|(x, _)| *x == c) {
                Some(slot) => slot.1 += p,
                None => out.push((c, p)),
            }
        }
        out
    }

    /// The atoms of its own turn's choice: a slip, or a choice in its context.
    fn own_atoms(&self, task: &TaskGraph, t_ns: u64, lost: bool, atoms: &mut Vec<Atom>) {
        let slip = self.slip_now();
        for c in Colour::ALL {
            atoms.push(Atom {
                p: slip / 9.0,
                action: Some(HumanAction::Press(c)),
                valued: None,
                held: None,
            });
        }
        let item = self.current_item(task);
        let dt = t_ns.saturating_sub(self.last_update_ns);
        let r = item.map_or(0.0, |_| {
            self.survival(dt, self.items.len(), self.rehearsing())
        });
        let gather = [
            HumanAction::Gather(GatherKind::State),
            HumanAction::Gather(GatherKind::Task),
        ];
        let push_context = |ctx: Ctx, w: f64, held: Option<bool>, atoms: &mut Vec<Atom>| {
            if w <= 0.0 {
                return;
            }
            let p = self.softmax(ctx, &OWN);
            let press = w * p[0];
            match (ctx, item) {
                (Ctx::Known, Some(i)) => atoms.push(Atom {
                    p: press,
                    action: Some(HumanAction::Press(i.colour)),
                    valued: Some((ctx, Choice::Press)),
                    held,
                }),
                (Ctx::Lost, Some(i)) => {
                    atoms.push(Atom {
                        p: press * r,
                        action: Some(HumanAction::Press(i.colour)),
                        valued: Some((ctx, Choice::Press)),
                        held: Some(true),
                    });
                    for (c, g) in self.guesses() {
                        atoms.push(Atom {
                            p: press * (1.0 - r) * g,
                            action: Some(HumanAction::Press(c)),
                            valued: Some((ctx, Choice::Press)),
                            held: Some(false),
                        });
                    }
                }
                _ => {
                    for (c, g) in self.guesses() {
                        atoms.push(Atom {
                            p: press * g,
                            action: Some(HumanAction::Press(c)),
                            valued: Some((ctx, Choice::Press)),
                            held,
                        });
                    }
                }
            }
            for (k, action) in gather.into_iter().enumerate() {
                atoms.push(Atom {
                    p: w * p[k + 1],
                    action: Some(action),
                    valued: Some((ctx, OWN[k + 1])),
                    held,
                });
            }
        };
        let rest = 1.0 - slip;
        if lost {
            push_context(Ctx::Lost, rest, None, atoms);
        } else {
            push_context(Ctx::Known, rest * r, Some(true), atoms);
            push_context(Ctx::Unknown, rest * (1.0 - r), Some(false), atoms);
        }
    }

    /// Every way its decision at `t_ns` could go, with its probability and its cause.
    fn atoms(&self, task: &TaskGraph, t_ns: u64) -> Vec<Atom> {
        let mut atoms = Vec::new();
        let wait = |p: f64, valued: Option<(Ctx, Choice)>| Atom {
            p,
            action: None,
            valued,
            held: None,
        };
        if !self.running || self.holding.is_some() {
            atoms.push(wait(1.0, None));
            return atoms;
        }
        let unsure = self.candidates.len() > 1;
        match task.actor_at(self.guess) {
            Some(Actor::Robot) => {
                let waited = t_ns.saturating_sub(self.turn_start_ns) as f64 / 1e6;
                if waited > self.params.patience_ms {
                    self.own_atoms(task, t_ns, true, &mut atoms);
                } else if self.settled || self.wandering {
                    atoms.push(wait(1.0, None));
                } else if task.outgoing(self.guess).len() > 1 && self.seen_target.is_none() {
                    let p = self.softmax(Ctx::Watch, &[Choice::Watch, Choice::Wait]);
                    atoms.push(Atom {
                        p: p[0],
                        action: Some(HumanAction::Gather(GatherKind::Robot)),
                        valued: Some((Ctx::Watch, Choice::Watch)),
                        held: None,
                    });
                    atoms.push(wait(p[1], Some((Ctx::Watch, Choice::Wait))));
                } else if self.items.is_empty() {
                    let p = self.softmax(Ctx::Idle, &[Choice::Wait, Choice::Task]);
                    atoms.push(wait(p[0], Some((Ctx::Idle, Choice::Wait))));
                    atoms.push(Atom {
                        p: p[1],
                        action: Some(HumanAction::Gather(GatherKind::Task)),
                        valued: Some((Ctx::Idle, Choice::Task)),
                        held: None,
                    });
                } else {
                    atoms.push(wait(1.0, None));
                }
            }
            Some(Actor::Human) => self.own_atoms(task, t_ns, unsure, &mut atoms),
            // It thinks it is at the goal and the episode goes on: it is lost.
            None => self.own_atoms(task, t_ns, true, &mut atoms),
        }
        atoms
    }
}

const TIMING_SALT: u64 = 0x7E4E_A25A_1000_0005;

/// The timing's own stream, SplitMix64: small beside ChaCha, and it only draws delays.
#[derive(Debug, Clone)]
struct SplitMix(u64);

impl RngCore for SplitMix {
    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn fill_bytes(&mut self, dst: &mut [u8]) {
        for chunk in dst.chunks_mut(8) {
            let bytes = self.next_u64().to_le_bytes();
            chunk.copy_from_slice(&bytes[..chunk.len()]);
        }
    }
}

impl Person for Rehearsal {
    fn begin_episode(&mut self, task: &TaskGraph) {
        self.items.clear();
        self.way.clear();
        self.way_from.clear();
        self.candidates = vec![task.start()];
        self.guess = task.start();
        self.pressed.clear();
        self.last_press = None;
        self.seen_target = None;
        self.holding = None;
        self.wandering = false;
        self.was_wandering = false;
        self.settled = false;
        self.running = false;
        self.open.clear();
    }

    fn end_episode(&mut self, _task: &TaskGraph, _mistakes: u32) {
        self.close_all();
        self.episodes_done += 1;
        self.previous = std::mem::take(&mut self.pressed);
    }

    fn perceive(&mut self, task: &TaskGraph, view: &WorldView, t_ns: u64, event: &Event) {
        match *event {
            Event::PreviewStart => {
                self.running = false;
                self.preview_start_ns = t_ns;
                self.last_update_ns = t_ns;
            }
            Event::PreviewEnd => {
                let way = self.plan_from(task, self.guess);
                self.set_way(task, way);
                self.encode(task, t_ns.saturating_sub(self.preview_start_ns));
                self.running = true;
                self.last_update_ns = t_ns;
                self.begin_turn(task, t_ns);
            }
            Event::GatherStart { kind } => {
                self.advance(t_ns, None);
                self.holding = Some(Holding {
                    kind,
                    start_ns: t_ns,
                    shown_ns: None,
                });
            }
            Event::GatherDisplay { kind } => {
                self.advance(t_ns, None);
                if let Some(h) = self.holding.as_mut() {
                    h.shown_ns = Some(t_ns);
                }
                match kind {
                    GatherKind::State => self.read_state(task, view.state, t_ns),
                    GatherKind::Robot => self.saw_robot(task, view.robot_target),
                    GatherKind::Task => {}
                }
            }
            Event::GatherEnd { kind } => {
                self.advance(t_ns, None);
                if let Some(h) = self.holding.take() {
                    if kind == GatherKind::Task
                        && let Some(shown) = h.shown_ns
                    {
                        self.encode(task, t_ns.saturating_sub(shown));
                    }
                    let seconds = t_ns.saturating_sub(h.start_ns) as f64 / 1e9;
                    self.step(-self.params.time_cost * seconds, false);
                }
            }
            Event::Shown { kind } => {
                self.advance(t_ns, None);
                match kind {
                    GatherKind::State => self.read_state(task, view.state, t_ns),
                    GatherKind::Robot => self.saw_robot(task, view.robot_target),
                    GatherKind::Task => {
                        let ms = self.params.want_edges * self.params.read_ms * self.practised();
                        self.encode(task, (ms * 1e6) as u64);
                    }
                }
            }
            Event::RobotMotionStart { target, .. } => {
                self.advance(t_ns, None);
                if view.showing(GatherKind::Robot) {
                    self.saw_robot(task, Some(target));
                }
            }
            Event::HumanPress { colour } => {
                self.advance(t_ns, None);
                self.last_press = Some(colour);
            }
            Event::Mistake { colour, .. } => {
                self.advance(t_ns, None);
                self.step(-1.0, true);
                // The colour is wrong where it would have worked; the item is doubted.
                self.items.retain(|i| i.colour != colour);
                let before = self.candidates.clone();
                self.candidates
                    .retain(|&s| task.transition(s, Actor::Human, colour).is_none());
                if self.candidates.is_empty() {
                    self.candidates = (0..task.n_states())
                        .map(|s| StateId(s as u16))
                        .filter(|&s| task.actor_at(s) == Some(Actor::Human) && !before.contains(&s))
                        .collect();
                    if self.candidates.is_empty() {
                        self.candidates = before;
                    }
                }
                let guess = self.guess;
                self.settle_guess(task, Some(guess));
                self.turn_start_ns = t_ns;
            }
            Event::Transition {
                actor: Actor::Human,
                ..
            } => {
                self.advance(t_ns, None);
                self.step(1.0, true);
                let Some(colour) = self.last_press else {
                    return;
                };
                self.pressed.push(colour);
                let planned = self
                    .way_edge(task)
                    .filter(|&e| task.edge(e).colour == colour)
                    .map(|e| task.edge(e).to);
                let mut next: Vec<StateId> = self
                    .candidates
                    .iter()
                    .filter_map(|&s| task.transition(s, Actor::Human, colour))
                    .map(|e| task.edge(e).to)
                    .collect();
                if next.is_empty() {
                    next = task
                        .edges()
                        .iter()
                        .filter(|e| e.actor == Actor::Human && e.colour == colour)
                        .map(|e| e.to)
                        .collect();
                }
                self.items.retain(|i| i.colour != colour);
                self.candidates = next;
                self.settle_guess(task, planned);
                self.begin_turn(task, t_ns);
            }
            Event::Transition {
                actor: Actor::Robot,
                ..
            } => {
                self.advance(t_ns, None);
                self.was_wandering = self.wandering;
                self.wandering = false;
                let seen = self.seen_target;
                let planned = self.way_edge(task).map(|e| task.edge(e).to);
                let mut next: Vec<StateId> = Vec::new();
                for &s in &self.candidates {
                    for &e in task.outgoing(s) {
                        let edge = task.edge(e);
                        if edge.actor == Actor::Robot && seen.is_none_or(|c| c == edge.colour) {
                            next.push(edge.to);
                        }
                    }
                }
                if next.is_empty() {
                    next = task
                        .edges()
                        .iter()
                        .filter(|e| e.actor == Actor::Robot && seen.is_none_or(|c| c == e.colour))
                        .map(|e| e.to)
                        .collect();
                }
                self.candidates = next;
                self.settle_guess(task, planned);
                self.begin_turn(task, t_ns);
            }
            Event::EpisodeEnd { .. } | Event::Aborted { .. } => {
                self.advance(t_ns, None);
                self.running = false;
                self.holding = None;
            }
            Event::RobotPress { .. } => self.advance(t_ns, None),
        }
    }

    fn policy(&self, task: &TaskGraph, t_ns: u64) -> ActionPolicy {
        let mut joint = [0.0; HumanAction::COUNT];
        let mut p_wait = 0.0;
        for a in self.atoms(task, t_ns) {
            match a.action {
                Some(action) => joint[action.index()] += a.p,
                None => p_wait += a.p,
            }
        }
        ActionPolicy::tidy(joint, p_wait)
    }

    /// An action changes it (the cause drawn, the loop brought up to now, the choice's
    /// return opened); a wait changes nothing: the ideal observer marks one after every
    /// event where the person may or may not have decided anything, and the stream never
    /// tells. What a wait it really decided on does is [`Person::decide`]'s.
    fn commit(&mut self, task: &TaskGraph, t_ns: u64, chosen: Option<HumanAction>) {
        if chosen.is_none() {
            return;
        }
        let atoms: Vec<Atom> = self
            .atoms(task, t_ns)
            .into_iter()
            .filter(|a| a.action == chosen && a.p > 0.0)
            .collect();
        let total: f64 = atoms.iter().map(|a| a.p).sum();
        // The cause of the choice, drawn from its posterior (none: a choice its policy did
        // not offer, taken as it stands).
        let atom = if total > 0.0 {
            let u = person::uniform(&mut self.rng) * total;
            let mut acc = 0.0;
            atoms
                .iter()
                .copied()
                .find(|a| {
                    acc += a.p;
                    u < acc
                })
                .or(atoms.last().copied())
        } else {
            None
        };
        let current = self.current_item(task).map(|i| i.edge);
        match atom.and_then(|a| a.held) {
            Some(true) => self.advance(t_ns, current),
            Some(false) => {
                self.advance(t_ns, None);
                self.items.retain(|i| Some(i.edge) != current);
            }
            None => self.advance(t_ns, None),
        }
        if let Some((ctx, choice)) = atom.and_then(|a| a.valued) {
            self.open.push(Open {
                ctx,
                choice,
                steps: 0,
                presses: 0,
                ret: 0.0,
            });
        }
    }

    /// Draws from its policy as every model does; a wait it decides on settles it for the
    /// turn (it does not reconsider till the next turn, a look's end or its patience) and
    /// opens the wait's return. Both are facts of when it thought, which the stream does not
    /// show: they change only whether it acts at the robot's turn, never what it does given
    /// that it acts (an action seen there shows it had not settled), so the ideal observer's
    /// particles, which commit to waits at the events and are asked only about acting, go
    /// without them. The loop is not brought up to the wait either: it decays between the
    /// events and the actions alike in the simulation and in a particle.
    fn decide(&mut self, task: &TaskGraph, t_ns: u64) -> Decision {
        let policy = self.policy(task, t_ns);
        let chosen = policy.pick(self.uniform());
        match chosen {
            Some(_) => self.commit(task, t_ns, chosen),
            None => {
                self.settled = true;
                let valued = self
                    .atoms(task, t_ns)
                    .into_iter()
                    .find(|a| a.action.is_none() && a.p > 0.0)
                    .and_then(|a| a.valued);
                if let Some((ctx, choice)) = valued {
                    self.open.push(Open {
                        ctx,
                        choice,
                        steps: 0,
                        presses: 0,
                        ret: 0.0,
                    });
                }
            }
        }
        Decision {
            chosen,
            policy: policy.given_acting(),
            p_wait: policy.p_wait,
            belief: self.snapshot(t_ns),
        }
    }

    fn uniform(&mut self) -> f64 {
        person::uniform(&mut self.rng)
    }

    fn delay_ns(&mut self, delay: Delay) -> u64 {
        let shape = self.params.gamma_shape.max(0.1);
        let gamma = |mean: f64, rng: &mut SplitMix| -> f64 {
            Gamma::new(shape, mean.max(1.0) / shape).map_or(mean, |g| g.sample(rng))
        };
        let ms = match delay {
            Delay::Act => {
                self.params.t0_ms * self.practised()
                    + self.params.scan_ms * self.items.len() as f64
                    + gamma(self.params.act_mean_ms, &mut self.timing)
            }
            Delay::Reaction => {
                let back = if std::mem::take(&mut self.was_wandering) {
                    let mean = self.params.return_ms.max(1.0);
                    Exp::new(1.0 / mean).map_or(mean, |d| d.sample(&mut self.timing))
                } else {
                    0.0
                };
                self.params.reaction_ms * self.practised()
                    + 0.6 * gamma(self.params.act_mean_ms, &mut self.timing)
                    + back
            }
            Delay::Read(GatherKind::Task) => gamma(
                self.params.want_edges * self.params.read_ms * self.practised(),
                &mut self.timing,
            ),
            Delay::Read(GatherKind::State) => gamma(self.params.read_state_ms, &mut self.timing),
            Delay::Read(GatherKind::Robot) => gamma(self.params.read_robot_ms, &mut self.timing),
            Delay::Recheck => return person::recheck_ns(&mut self.timing, self.params.recheck_ms),
        };
        (ms.clamp(50.0, 30_000.0) * 1e6) as u64
    }

    fn snapshot(&self, t_ns: u64) -> BeliefSnapshot {
        let n = self.candidates.len().max(1) as f64;
        let states: Vec<(StateId, f64)> = self.candidates.iter().map(|&s| (s, 1.0 / n)).collect();
        let dt = t_ns.saturating_sub(self.last_update_ns);
        let p = self.survival(dt, self.items.len(), self.rehearsing());
        BeliefSnapshot {
            states,
            mu_s: self.guess,
            alpha_s: 1.0 / n,
            path: {
                let from = self.way_from.iter().position(|&s| s == self.guess);
                from.map_or_else(Vec::new, |k| self.way[k..].to_vec())
            },
            memory: self.items.iter().map(|i| (i.edge, i.colour, p)).collect(),
            robot_target: self.seen_target,
        }
    }

    fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.timing = SplitMix(seed ^ TIMING_SALT);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::{PopulationModel, SessionConfig, population};

    use crate::task::fixtures::{five_presses as chain, task};

    /// Feeds `event` at `t_ns` as the agent does: the view first, then the person.
    fn feed(p: &mut Rehearsal, task: &TaskGraph, view: &mut WorldView, t_ns: u64, event: Event) {
        view.apply(&event);
        p.perceive(task, view, t_ns, &event);
    }

    /// A person of `params` at the end of a preview of `preview_ms` of `task`.
    fn after_preview(
        params: RehearsalParams,
        task: &TaskGraph,
        preview_ms: u64,
        seed: u64,
    ) -> (Rehearsal, WorldView) {
        let mut p = Rehearsal::new(params, seed);
        let mut view = WorldView::new(task);
        p.begin_episode(task);
        feed(&mut p, task, &mut view, 0, Event::PreviewStart);
        feed(
            &mut p,
            task,
            &mut view,
            preview_ms * 1_000_000,
            Event::PreviewEnd,
        );
        (p, view)
    }

    fn p_press(policy: &ActionPolicy, colour: Colour) -> f64 {
        policy.joint[HumanAction::Press(colour).index()]
    }

    #[test]
    fn every_decision_is_a_distribution_and_a_session_is_deterministic() {
        let config = SessionConfig {
            habituation_episodes: 2,
            episodes: 6,
            ..Default::default()
        };
        let people = population(PopulationModel::Rehearsal, 4, 7);
        let a = crate::sim::simulate(&people, &config, 7).unwrap();
        let b = crate::sim::simulate(&people, &config, 7).unwrap();
        assert_eq!(a, b, "the same seed, the same sessions");
        let mut decisions = 0;
        for ep in &a {
            assert!(!ep.timed_out, "{} {}", ep.participant, ep.index);
            for d in ep.events.iter().filter_map(|e| e.decision.as_ref()) {
                decisions += 1;
                assert!((0.0..1.0).contains(&d.p_wait), "{d:?}");
                assert!(d.policy.iter().all(|&x| (0.0..=1.0).contains(&x)), "{d:?}");
                assert!((d.policy.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{d:?}");
                let chosen = d.chosen.map(|c| d.policy[c.index()]);
                assert!(chosen.is_some_and(|p| p > 0.0), "{d:?}");
            }
        }
        assert!(decisions > 100, "{decisions}");
        // A person's policy is a distribution at any moment, and waiting is one of its parts.
        let t = chain();
        let (p, _) = after_preview(RehearsalParams::wanderer(), &t, 3000, 1);
        for ms in [3_100, 5_000, 60_000] {
            let pol = p.policy(&t, ms * 1_000_000);
            let total = pol.joint.iter().sum::<f64>() + pol.p_wait;
            assert!((total - 1.0).abs() < 1e-12, "{ms}: {pol:?}");
            assert!(pol.joint.iter().all(|&x| x >= 0.0));
        }
    }

    #[test]
    fn the_ideal_observer_can_explain_every_action_it_takes() {
        // The observer runs copies of the person on the stream, marks a wait after the
        // events where the person may or may not have thought, and asks each copy's policy
        // at an action's time; a choice its copies all say it could not make starts the
        // weights again (a surprise). Watching the arm and looking at the task during the
        // robot's turn once went so: the marks settled every copy into waiting.
        let config = SessionConfig {
            habituation_episodes: 2,
            episodes: 8,
            ..Default::default()
        };
        let people = population(PopulationModel::Rehearsal, 8, 3);
        let episodes = crate::sim::simulate(&people, &config, 3).unwrap();
        let ideal = crate::ideal::IdealConfig {
            particles: 64,
            ..Default::default()
        };
        let mut robot_turn_looks = 0;
        for spec in &people {
            let mut observer = crate::ideal::IdealObserver::new(&spec.params, spec.id, ideal);
            for ep in episodes.iter().filter(|e| e.participant == spec.id) {
                observer.start_episode(&ep.task);
                let mut state = ep.task.start();
                for e in &ep.events {
                    if matches!(e.event, Event::GatherStart { .. })
                        && ep.task.actor_at(state) == Some(Actor::Robot)
                    {
                        robot_turn_looks += 1;
                    }
                    if let Event::Transition { to, .. } = e.event {
                        state = to;
                    }
                    observer.update(e.t_ns, &e.event);
                }
            }
            assert_eq!(observer.surprises, 0, "participant {}", spec.id);
        }
        assert!(robot_turn_looks > 20, "{robot_turn_looks}");
    }

    #[test]
    fn a_wait_it_decides_on_settles_it_and_a_wait_marked_from_outside_does_not() {
        // The robot moves first at a branch: at the preview's end it may watch the arm.
        let t = task(
            &[
                (0, 1, Actor::Robot, Colour::Red),
                (0, 2, Actor::Robot, Colour::Green),
                (1, 3, Actor::Human, Colour::Yellow),
                (2, 3, Actor::Human, Colour::Orange),
            ],
            4,
        );
        let params = RehearsalParams {
            wander_p: 0.0,
            ..RehearsalParams::rehearser()
        };
        let watch = HumanAction::Gather(GatherKind::Robot);
        for seed in 0..50 {
            let (mut p, _) = after_preview(params.clone(), &t, 3_000, seed);
            // What the ideal observer does after the preview's end: the choice stays open.
            p.commit(&t, 3_000_000_000, None);
            let open = p.policy(&t, 3_500_000_000);
            assert!(
                open.joint[watch.index()] > 0.0 && open.p_wait < 1.0,
                "{open:?}"
            );
            assert_eq!(open.given_acting()[watch.index()], 1.0);
            // What the simulation does: it decides, and a wait holds till the turn's end.
            let d = p.decide(&t, 3_500_000_000);
            let later = p.policy(&t, 4_000_000_000);
            match d.chosen {
                None => assert_eq!(later.p_wait, 1.0, "{later:?}"),
                Some(a) => assert_eq!(a, watch),
            }
        }
    }

    #[test]
    fn buzzes_teach_it_to_guess_less_and_without_learning_nothing_changes() {
        // One human press of red; it encodes nothing, so at its turn it must guess or look (and
        // a guess is no intrusion of the last episode's red).
        let t = TaskGraph::single_press();
        let blank = |learn_rate: f64| RehearsalParams {
            encode_p: 0.0,
            recency: 0.0,
            intrusion_p: 0.0,
            slip_p: 0.0,
            fatigue: 0.0,
            beta_growth: 0.0,
            practice: 0.0,
            learn_rate,
            ..RehearsalParams::gambler()
        };
        let p_guess = |p: &Rehearsal| -> f64 {
            let (mut probe, _) = (p.clone(), ());
            let mut view = WorldView::new(&t);
            probe.begin_episode(&t);
            feed(&mut probe, &t, &mut view, 0, Event::PreviewStart);
            feed(&mut probe, &t, &mut view, 3_000_000_000, Event::PreviewEnd);
            let pol = probe.policy(&t, 4_000_000_000);
            Colour::ALL.iter().map(|&c| p_press(&pol, c)).sum()
        };
        let play = |p: &mut Rehearsal| {
            let mut view = WorldView::new(&t);
            p.begin_episode(&t);
            feed(p, &t, &mut view, 0, Event::PreviewStart);
            let mut now = 3_000_000_000;
            feed(p, &t, &mut view, now, Event::PreviewEnd);
            for _ in 0..200 {
                now += 700_000_000;
                match p.decide(&t, now).chosen {
                    Some(HumanAction::Press(colour)) => {
                        feed(p, &t, &mut view, now, Event::HumanPress { colour });
                        if colour == Colour::Red {
                            let to = StateId(1);
                            let ev = Event::Transition {
                                edge: EdgeId(0),
                                from: StateId(0),
                                to,
                                actor: Actor::Human,
                            };
                            feed(p, &t, &mut view, now, ev);
                            p.end_episode(&t, 0);
                            return;
                        }
                        let ev = Event::Mistake {
                            state: StateId(0),
                            colour,
                        };
                        feed(p, &t, &mut view, now, ev);
                    }
                    Some(HumanAction::Gather(kind)) => {
                        feed(p, &t, &mut view, now, Event::GatherStart { kind });
                        now += 1_000_000_000;
                        feed(p, &t, &mut view, now, Event::GatherDisplay { kind });
                        now += 500_000_000;
                        feed(p, &t, &mut view, now, Event::GatherEnd { kind });
                    }
                    None => {}
                }
            }
            panic!("the episode never ended");
        };
        let mut learner = Rehearsal::new(blank(0.3), 11);
        let mut fixed = Rehearsal::new(blank(0.0), 11);
        let (before, fixed_before) = (p_guess(&learner), p_guess(&fixed));
        assert!(before > 0.2, "the gambler starts out guessing: {before}");
        for _ in 0..30 {
            play(&mut learner);
            play(&mut fixed);
        }
        let after = p_guess(&learner);
        assert!(after < before / 2.0, "{before} -> {after}");
        assert!((p_guess(&fixed) - fixed_before).abs() < 1e-12);
    }

    #[test]
    fn a_way_at_a_branch_leans_to_the_last_episodes_colours_and_so_do_guesses() {
        // The human branches at the start: purple to 1, light blue to 2, the robot on to 3.
        let t = task(
            &[
                (0, 1, Actor::Human, Colour::Purple),
                (0, 2, Actor::Human, Colour::LightBlue),
                (1, 3, Actor::Robot, Colour::Green),
                (2, 3, Actor::Robot, Colour::Red),
            ],
            4,
        );
        let share = |previous: Vec<Colour>| {
            let params = RehearsalParams {
                familiar_pull: 3.0,
                ..RehearsalParams::rehearser()
            };
            let mut p = Rehearsal::new(params, 5);
            p.previous = previous;
            let n = 4000;
            let blue = (0..n)
                .filter(|_| t.edge(p.plan_from(&t, StateId(0))[0]).colour == Colour::LightBlue)
                .count();
            blue as f64 / f64::from(n)
        };
        let pulled = share(vec![Colour::Brown, Colour::LightBlue]);
        assert!((pulled - 0.8).abs() < 0.03, "{pulled}");
        let even = share(Vec::new());
        assert!((even - 0.5).abs() < 0.03, "{even}");
        // A guess is the last episode's button at this place of the order (here the first).
        let mut p = Rehearsal::new(RehearsalParams::rehearser(), 5);
        p.previous = vec![Colour::Rose, Colour::Yellow];
        let g = p.guesses();
        let rose = g
            .iter()
            .find(|(c, _)| *c == Colour::Rose)
            .map_or(0.0, |x| x.1);
        let other = g
            .iter()
            .find(|(c, _)| *c == Colour::Yellow)
            .map_or(0.0, |x| x.1);
        assert!((g.iter().map(|x| x.1).sum::<f64>() - 1.0).abs() < 1e-12);
        let ip = p.params.intrusion_p;
        assert!((rose - (ip + (1.0 - ip) / 9.0)).abs() < 1e-12, "{g:?}");
        assert!(rose > 3.0 * other, "{g:?}");
    }

    #[test]
    fn encoding_has_primacy_and_recency_and_the_loop_leaks_with_its_load() {
        let t = chain();
        let params = RehearsalParams {
            encode_p: 0.9,
            primacy: 0.6,
            recency: 0.8,
            read_ms: 500.0,
            ..RehearsalParams::rehearser()
        };
        // Reading 2.5 s takes in the five buttons; count which enter the loop.
        let mut held = [0u32; 5];
        for seed in 0..2000 {
            let (p, _) = after_preview(params.clone(), &t, 2_500, seed);
            for i in &p.items {
                held[i.edge.index()] += 1;
            }
        }
        assert!(
            held[0] > held[1] && held[1] > held[2] && held[2] > held[3],
            "{held:?}"
        );
        assert!(held[4] > 2 * held[3], "the last one read: {held:?}");
        let share0 = f64::from(held[0]) / 2000.0;
        assert!((share0 - 0.9).abs() < 0.03, "{share0}");
        // Rehearsed, one item holds and five leak; unrehearsed, two decay faster than
        // rehearsed.
        let p = Rehearsal::new(RehearsalParams::rehearser(), 1);
        let s5 = 5_000_000_000;
        assert!(p.survival(s5, 1, true) > 0.95);
        assert!(p.survival(s5, 5, true) < 0.5);
        assert!(p.survival(s5, 2, false) < p.survival(s5, 2, true));
        // The policy reads the same law: with all five held the first one leaks away while
        // it waits to press it.
        let all = RehearsalParams {
            encode_p: 1.0,
            primacy: 1.0,
            slip_p: 0.0,
            ..params
        };
        let (p, _) = after_preview(all, &t, 2_500, 3);
        assert_eq!(p.items.len(), 5);
        let soon = p_press(&p.policy(&t, 2_600_000_000), Colour::Red);
        let late = p_press(&p.policy(&t, 12_500_000_000), Colour::Red);
        assert!(soon > 0.9 && late < 0.5 * soon, "{soon} {late}");
    }

    #[test]
    fn timing_is_gamma_and_scans_the_loop() {
        let params = RehearsalParams {
            practice: 0.0,
            ..RehearsalParams::rehearser()
        };
        let t = chain();
        let stats = |p: &mut Rehearsal| {
            let n = 6000;
            let xs: Vec<f64> = (0..n)
                .map(|_| p.delay_ns(Delay::Act) as f64 / 1e6)
                .collect();
            let mean = xs.iter().sum::<f64>() / f64::from(n);
            let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / f64::from(n);
            (mean, var, xs.iter().copied().fold(f64::INFINITY, f64::min))
        };
        let mut empty = Rehearsal::new(params.clone(), 9);
        let (mean, var, min) = stats(&mut empty);
        let expect = params.t0_ms + params.act_mean_ms;
        assert!((mean - expect).abs() < 0.03 * expect, "{mean} vs {expect}");
        // Gamma: the variance of the variable part is mean² / shape.
        let expect_var = params.act_mean_ms.powi(2) / params.gamma_shape;
        assert!(
            (var / expect_var - 1.0).abs() < 0.1,
            "{var} vs {expect_var}"
        );
        assert!(min >= params.t0_ms, "{min}");
        let full = RehearsalParams {
            encode_p: 1.0,
            primacy: 1.0,
            ..params.clone()
        };
        let (mut loaded, _) = after_preview(full, &t, 3_000, 9);
        assert_eq!(loaded.items.len(), 5);
        let (loaded_mean, _, _) = stats(&mut loaded);
        let gap = loaded_mean - mean;
        assert!((gap - 5.0 * params.scan_ms).abs() < 40.0, "{gap}");
    }

    #[test]
    fn fatigue_makes_its_mind_wander_more_as_the_session_goes_on() {
        // The robot moves first: a robot turn begins at the preview's end.
        let t = task(
            &[
                (0, 1, Actor::Robot, Colour::Red),
                (1, 2, Actor::Human, Colour::Green),
            ],
            3,
        );
        let params = RehearsalParams::wanderer();
        let share = |episodes_done: u32| {
            let n = 3000u32;
            let wandered = (0..u64::from(n))
                .filter(|&seed| {
                    let mut p = Rehearsal::new(params.clone(), seed);
                    p.episodes_done = episodes_done;
                    let mut view = WorldView::new(&t);
                    p.begin_episode(&t);
                    feed(&mut p, &t, &mut view, 0, Event::PreviewStart);
                    feed(&mut p, &t, &mut view, 3_000_000_000, Event::PreviewEnd);
                    // Wandering, it neither watches nor looks: it surely waits.
                    let waits = p.policy(&t, 3_500_000_000).p_wait == 1.0;
                    assert!(!p.wandering || waits);
                    p.wandering
                })
                .count();
            f64::from(wandered as u32) / f64::from(n)
        };
        let (fresh, tired) = (share(0), share(25));
        assert!((fresh - params.wander_p).abs() < 0.03, "{fresh}");
        let expect = params.wander_p * (1.0 + params.fatigue);
        assert!((tired - expect).abs() < 0.04, "{tired} vs {expect}");
    }

    #[test]
    fn people_are_drawn_anew_for_every_seed_around_the_four_presets() {
        for i in 0..8 {
            let a = RehearsalParams::drawn(i, 3);
            assert_eq!(a, RehearsalParams::drawn(i, 3));
            assert_ne!(a, RehearsalParams::drawn(i, 4));
            let preset = ["rehearser", "glancer", "gambler", "wanderer"][i % 4];
            assert_eq!(a.style.name(), preset);
            assert_ne!(Some(a.clone()), RehearsalParams::preset(preset));
            assert!((0.4..=1.0).contains(&a.encode_p) && a.slip_p <= 0.05);
            assert!(a.learn_rate <= 0.6 && a.wander_p <= 0.6);
        }
        let people = population(PopulationModel::Rehearsal, 4, 3);
        assert_ne!(people, population(PopulationModel::Rehearsal, 4, 4));
        assert_eq!(people, population(PopulationModel::Rehearsal, 4, 3));
    }
}
