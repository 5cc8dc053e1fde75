//! The fourth simulated participant model, `spatial`: written blind to the belief filter (its
//! code, its documentation and its figures on this model unread) so that it is held-out data
//! nobody tuned on. It follows the paper's account of people — memory is the limit, some
//! presses are wrong, people check the displays when unsure — with mechanics none of the other
//! three models has:
//!
//! - **Memory of places, not colours.** A look at the task stores where on the 3x3 board the
//!   next buttons of its way are (one place per `encode_ms` of the preview; a look at the task
//!   display takes in `ceil(span)` places). The store has no fixed bound: a newly encoded place
//!   pushes the oldest out with probability `push × (held / span)²` (displacement). Time alone
//!   loses nothing, but a place held for `age` drifts: it is recalled as one of its board
//!   neighbours with probability `drift_max × (1 − exp(−age / drift_tau_ms))`, and that
//!   neighbour's colour is pressed.
//! - **Decisions are a race** between pressing and checking (a drift-diffusion between two
//!   bounds `±a`): the drift is `gain × (sureness − criterion)`, where sureness is the chance
//!   the place is recalled where it was (zero for a place not held), so `P(press) = 1 / (1 +
//!   exp(−2·drift·a))`. The bound is `threshold + caution`; a mistake adds `caution_step` to
//!   the caution and each correct press keeps `relax` of it: it becomes cautious, then
//!   confident again. A check is a look at the task display.
//! - **Decision times come out of the same race**: a non-decision time plus `unit_ms` times a
//!   first-passage time, drawn from a Wald (inverse-Gaussian) law with mean `a / |drift|` and
//!   shape `a²`. Slow presses are unsure ones, and a cautious person is slow.
//! - **State by dead reckoning.** It counts the robot presses it hears and advances along the
//!   robot edge it expects (the one it saw on the robot display, else the one of the way it
//!   planned); its own presses advance it along the edge it pressed. It looks at the state
//!   display only when it is lost — its count disagrees with the task (the robot pressed on
//!   what it counted as its own turn, a press worked that its state has no edge for, it
//!   thinks it is at the goal, the robot keeps still for `patience_ms` on the robot's turn) —
//!   with probability `look_p`, and after a buzz with probability `doubt_p`. It rarely looks
//!   at the robot display (`watch_p`, while the arm moves at a robot branch).
//! - **Ways by proximity.** At a branch of its own it takes the button nearest on the board
//!   to the one it pressed last (ties broken by a lateral bias, left or right); it expects the
//!   robot to do likewise on the robot's board. Not the fewest presses, not colours.
//! - People are drawn per seed around four presets (mapper, drifter, cautious, hasty), their
//!   numbers varied log-normally and their lateral bias drawn by a coin.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::person::{self, ActionPolicy, BeliefSnapshot, Delay, Person, WorldView};
use crate::rules::{Event, GatherKind, HumanAction};
use crate::task::{Actor, BoardLayout, Colour, EdgeId, StateId, TaskGraph};

/// Which way a spatial person breaks a tie between equally near buttons.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Lateral {
    Left,
    Right,
}

/// The label of a spatial person's style; the numbers make it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpatialStyle {
    /// Holds several places that hardly drift.
    Mapper,
    /// Holds few places, and they drift fast.
    Drifter,
    /// A high bound that a mistake raises a lot and that relaxes slowly.
    Cautious,
    /// A low bound: fast, and it presses what it is not sure of.
    Hasty,
    Custom,
}

impl SpatialStyle {
    pub fn name(self) -> &'static str {
        match self {
            SpatialStyle::Mapper => "mapper",
            SpatialStyle::Drifter => "drifter",
            SpatialStyle::Cautious => "cautious",
            SpatialStyle::Hasty => "hasty",
            SpatialStyle::Custom => "custom",
        }
    }
}

/// What makes one spatial person.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpatialParams {
    pub style: SpatialStyle,
    /// Places held at which a new one surely displaces the oldest (a soft size: 2-4).
    pub span: f64,
    /// Strength of displacement: the oldest goes with `push × (held / span)²`.
    pub push: f64,
    /// Looking time per place encoded (the preview; a task look is as long as its places).
    pub encode_ms: f64,
    /// The most a held place drifts to a neighbour, and how fast it gets there.
    pub drift_max: f64,
    pub drift_tau_ms: f64,
    pub lateral: Lateral,
    /// The race's drift per unit of sureness, and the sureness where it turns to checking.
    pub gain: f64,
    pub criterion: f64,
    /// The race's bound when it is not cautious; what a mistake adds; what a correct press
    /// keeps of the addition.
    pub threshold: f64,
    pub caution_step: f64,
    pub relax: f64,
    /// Non-decision times (of an action, of a reaction to the robot's press) and the length
    /// of one unit of the race's time.
    pub t0_ms: f64,
    pub reaction_t0_ms: f64,
    pub unit_ms: f64,
    /// After a robot branch it did not see, how sure it is that the robot took the edge it
    /// expected (the race's sureness is scaled by it, and its check is then of the state).
    pub trust: f64,
    /// Lost: looks at the state display (else presses a guess).
    pub look_p: f64,
    /// After a buzz: looks at the state display before anything else.
    pub doubt_p: f64,
    /// While the arm moves at a robot branch it did not see: looks at the robot display.
    pub watch_p: f64,
    /// The robot's turn and the arm still this long: its count must be wrong.
    pub patience_ms: f64,
    pub read_state_ms: f64,
    pub read_robot_ms: f64,
    /// Mean time between reconsiderations while waiting.
    pub recheck_ms: f64,
}

impl SpatialParams {
    /// The race's drift at `sure` (the chance that the place it holds is right): towards
    /// pressing above the criterion, towards checking below it.
    fn drift(&self, sure: f64) -> f64 {
        self.gain * (sure - self.criterion)
    }

    /// Several places that hardly drift.
    pub fn mapper() -> SpatialParams {
        SpatialParams {
            style: SpatialStyle::Mapper,
            span: 3.5,
            push: 0.8,
            encode_ms: 750.0,
            drift_max: 0.12,
            drift_tau_ms: 15_000.0,
            lateral: Lateral::Left,
            gain: 4.0,
            criterion: 0.5,
            threshold: 1.0,
            caution_step: 0.6,
            relax: 0.75,
            t0_ms: 380.0,
            reaction_t0_ms: 260.0,
            unit_ms: 420.0,
            trust: 0.55,
            look_p: 0.8,
            doubt_p: 0.3,
            watch_p: 0.08,
            patience_ms: 6000.0,
            read_state_ms: 600.0,
            read_robot_ms: 450.0,
            recheck_ms: 1500.0,
        }
    }

    /// Few places, drifting fast.
    pub fn drifter() -> SpatialParams {
        SpatialParams {
            style: SpatialStyle::Drifter,
            span: 2.2,
            push: 1.0,
            encode_ms: 900.0,
            drift_max: 0.3,
            drift_tau_ms: 6000.0,
            lateral: Lateral::Right,
            ..SpatialParams::mapper()
        }
    }

    /// Slow to press, slower after a mistake.
    pub fn cautious() -> SpatialParams {
        SpatialParams {
            style: SpatialStyle::Cautious,
            span: 3.0,
            criterion: 0.65,
            trust: 0.4,
            threshold: 1.4,
            caution_step: 1.0,
            relax: 0.9,
            look_p: 0.95,
            doubt_p: 0.7,
            watch_p: 0.2,
            patience_ms: 4500.0,
            ..SpatialParams::mapper()
        }
    }

    /// Fast, and it presses what it is not sure of.
    pub fn hasty() -> SpatialParams {
        SpatialParams {
            style: SpatialStyle::Hasty,
            span: 2.6,
            drift_max: 0.2,
            drift_tau_ms: 9000.0,
            lateral: Lateral::Right,
            criterion: 0.35,
            trust: 0.8,
            threshold: 0.7,
            caution_step: 0.3,
            relax: 0.5,
            t0_ms: 300.0,
            unit_ms: 320.0,
            look_p: 0.55,
            doubt_p: 0.12,
            watch_p: 0.03,
            patience_ms: 8000.0,
            ..SpatialParams::mapper()
        }
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Option<SpatialParams> {
        match name {
            "mapper" => Some(SpatialParams::mapper()),
            "drifter" => Some(SpatialParams::drifter()),
            "cautious" => Some(SpatialParams::cautious()),
            "hasty" => Some(SpatialParams::hasty()),
            _ => None,
        }
    }

    /// A person of the spatial population: the `i`-th of the rotation mapper, drifter,
    /// cautious, hasty, its numbers scaled by log-normal factors drawn from `seed` and its
    /// lateral bias by a coin.
    pub fn drawn(i: usize, seed: u64) -> SpatialParams {
        const ROTATION: [fn() -> SpatialParams; 4] = [
            SpatialParams::mapper,
            SpatialParams::drifter,
            SpatialParams::cautious,
            SpatialParams::hasty,
        ];
        let mut p = ROTATION[i % ROTATION.len()]();
        let mut rng = ChaCha8Rng::seed_from_u64(seed.rotate_left(29) ^ 0x5A7A_11E5_0F00_0004);
        let mut scale = |x: f64, sigma: f64| person::vary_log_normal(&mut rng, x, sigma);
        p.span = scale(p.span, 0.15).clamp(2.0, 4.0);
        p.push = scale(p.push, 0.15).clamp(0.3, 1.0);
        p.encode_ms = scale(p.encode_ms, 0.2);
        p.drift_max = scale(p.drift_max, 0.3).clamp(0.02, 0.7);
        p.drift_tau_ms = scale(p.drift_tau_ms, 0.3);
        p.gain = scale(p.gain, 0.2);
        p.criterion = scale(p.criterion, 0.15).clamp(0.2, 0.85);
        p.threshold = scale(p.threshold, 0.2);
        p.caution_step = scale(p.caution_step, 0.3);
        p.trust = scale(p.trust, 0.2).clamp(0.2, 0.95);
        p.look_p = scale(p.look_p, 0.15).clamp(0.05, 0.98);
        p.doubt_p = scale(p.doubt_p, 0.3).clamp(0.0, 0.95);
        p.watch_p = scale(p.watch_p, 0.4).clamp(0.0, 0.6);
        p.unit_ms = scale(p.unit_ms, 0.2);
        if rng.random::<bool>() {
            p.lateral = match p.lateral {
                Lateral::Left => Lateral::Right,
                Lateral::Right => Lateral::Left,
            };
        }
        p
    }
}

/// One remembered place: where on the board the button of `edge` was, and since when.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Place {
    edge: EdgeId,
    /// `row * 3 + column` on the human board.
    cell: usize,
    colour: Colour,
    encoded_ns: u64,
}

/// What the person faces at a decision.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    Wait,
    /// The arm moves at a robot branch it did not see.
    Watch,
    /// Its count disagrees with the task.
    Lost,
    /// Its turn, the next edge of its way.
    Own(EdgeId),
}

/// The spatial participant. See the module documentation.
#[derive(Debug, Clone)]
pub struct Spatial {
    params: SpatialParams,
    rng: ChaCha8Rng,
    /// Added to the race's bound by mistakes, relaxed by correct presses (over the session).
    caution: f64,
    /// The cell of its last press (the reference of its next way; kept across episodes).
    last_cell: Option<usize>,
    // This episode.
    believed: StateId,
    way: Vec<EdgeId>,
    places: Vec<Place>,
    lost: bool,
    buzzed: bool,
    /// The other states the robot's last press may have led to, if it guessed the branch.
    unsure_of: Vec<StateId>,
    non_goal: Vec<StateId>,
    /// The robot-board cell of the robot's last press as it believes it.
    robot_cell: usize,
    robot_seen: Option<Colour>,
    robot_moving: bool,
    running: bool,
    pressed: Option<Colour>,
    preview_from: Option<u64>,
    /// Since when nothing has happened to it but waiting: the last event after which it
    /// thinks again (the preview's end, a transition, a buzz, a release, a display shown)
    /// since its last action, the robot's last press or its last look at the state. Its
    /// patience runs from here.
    waiting_since: Option<u64>,
    now_ns: u64,
    /// The race's drift for its next decision, as the last event or choice left it (its
    /// timing has no task to work it out from).
    next_drift: f64,
}

const CENTRE: usize = 4;

fn cell(board: &BoardLayout, colour: Colour) -> usize {
    let (r, c) = board.position(colour);
    r * 3 + c
}

/// Nearness of `to` to `from` on a board, then the lateral bias, then the top row first: the
/// smaller the nearer.
fn nearness(from: usize, to: usize, lateral: Lateral) -> (usize, usize, usize) {
    let (dr, dc) = ((from / 3).abs_diff(to / 3), (from % 3).abs_diff(to % 3));
    let side = match lateral {
        Lateral::Left => to % 3,
        Lateral::Right => 2 - to % 3,
    };
    (dr * dr + dc * dc, side, to / 3)
}

/// A first-passage time of a diffusion to a bound: Wald with `mean` and `shape`, by the
/// transformation of Michael, Schucany and Haas.
fn wald(rng: &mut ChaCha8Rng, mean: f64, shape: f64) -> f64 {
    let z: f64 = StandardNormal.sample(rng);
    let y = z * z;
    let x = mean + mean * mean * y / (2.0 * shape)
        - mean / (2.0 * shape) * (4.0 * mean * shape * y + mean * mean * y * y).sqrt();
    if rng.random::<f64>() <= mean / (mean + x) {
        x
    } else {
        mean * mean / x
    }
}

impl Spatial {
    pub fn new(params: SpatialParams, seed: u64) -> Spatial {
        Spatial {
            params,
            rng: ChaCha8Rng::seed_from_u64(seed),
            caution: 0.0,
            last_cell: None,
            believed: StateId(0),
            way: Vec::new(),
            places: Vec::new(),
            lost: false,
            buzzed: false,
            unsure_of: Vec::new(),
            non_goal: Vec::new(),
            robot_cell: CENTRE,
            robot_seen: None,
            robot_moving: false,
            running: false,
            pressed: None,
            preview_from: None,
            waiting_since: None,
            now_ns: 0,
            next_drift: 1.0,
        }
    }

    pub fn params(&self) -> &SpatialParams {
        &self.params
    }

    /// The race's bound now.
    fn bound(&self) -> f64 {
        (self.params.threshold + self.caution).max(0.05)
    }

    /// The chance that a place held since `encoded_ns` has drifted by `t_ns`.
    fn drift_p(&self, encoded_ns: u64, t_ns: u64) -> f64 {
        let age_ms = t_ns.saturating_sub(encoded_ns) as f64 / 1e6;
        let tau = self.params.drift_tau_ms.max(1.0);
        self.params.drift_max.clamp(0.0, 1.0) * (1.0 - (-age_ms / tau).exp())
    }

    fn place(&self, edge: EdgeId) -> Option<&Place> {
        self.places.iter().find(|p| p.edge == edge)
    }

    /// How sure it is of the place of `edge` at `t_ns` (0 if it holds none), and of being
    /// where it counts itself.
    fn sureness(&self, edge: EdgeId, t_ns: u64) -> f64 {
        let state = if self.unsure_of.is_empty() {
            1.0
        } else {
            self.params.trust.clamp(0.0, 1.0)
        };
        state
            * self
                .place(edge)
                .map_or(0.0, |p| 1.0 - self.drift_p(p.encoded_ns, t_ns))
    }

    /// The way from `from` to the goal: at each branch the button nearest to the previous
    /// press of the same actor (its own last press, the robot's believed one).
    fn plan(&self, task: &TaskGraph, from: StateId) -> Vec<EdgeId> {
        let mut refs = [self.last_cell.unwrap_or(CENTRE), self.robot_cell];
        let mut way = Vec::new();
        let mut s = from;
        while let Some(actor) = task.actor_at(s) {
            let (board, r) = match actor {
                Actor::Human => (task.human_board(), 0),
                Actor::Robot => (task.robot_board(), 1),
            };
            let from_cell = refs[r];
            let Some(&e) = task.outgoing(s).iter().min_by_key(|&&e| {
                nearness(
                    from_cell,
                    cell(board, task.edge(e).colour),
                    self.params.lateral,
                )
            }) else {
                break;
            };
            refs[r] = cell(board, task.edge(e).colour);
            way.push(e);
            s = task.edge(e).to;
        }
        way
    }

    /// It moves its believed state along `edge`, keeping its way if the edge is on it.
    fn advance(&mut self, task: &TaskGraph, edge: EdgeId) {
        self.believed = task.edge(edge).to;
        if self.way.first() == Some(&edge) {
            self.way.remove(0);
        } else {
            self.way = self.plan(task, self.believed);
        }
    }

    /// It encodes the places of the next `n` own buttons of its way at `t_ns`: a place it
    /// holds is refreshed, a new one may displace the oldest.
    fn encode(&mut self, task: &TaskGraph, n: usize, t_ns: u64) {
        let own: Vec<EdgeId> = self
            .way
            .iter()
            .copied()
            .filter(|&e| task.edge(e).actor == Actor::Human)
            .take(n)
            .collect();
        for edge in own {
            let colour = task.edge(edge).colour;
            let place = Place {
                edge,
                cell: cell(task.human_board(), colour),
                colour,
                encoded_ns: t_ns,
            };
            if let Some(i) = self.places.iter().position(|p| p.edge == edge) {
                self.places.remove(i);
            } else {
                let held = self.places.len() as f64 / self.params.span.max(0.5);
                let p_out = (self.params.push * held * held).min(1.0);
                if !self.places.is_empty() && self.rng.random::<f64>() < p_out {
                    self.places.remove(0);
                }
            }
            self.places.push(place);
        }
    }

    /// Places a look at the task display takes in.
    fn look_places(&self) -> usize {
        self.params.span.ceil().max(1.0) as usize
    }

    fn mode(&self, task: &TaskGraph, t_ns: u64) -> Mode {
        if !self.running {
            return Mode::Wait;
        }
        let actor = task.actor_at(self.believed);
        if self.robot_moving {
            let unseen_branch = actor == Some(Actor::Robot)
                && task.outgoing(self.believed).len() > 1
                && self.robot_seen.is_none();
            return if unseen_branch && !self.lost {
                Mode::Watch
            } else {
                Mode::Wait
            };
        }
        let waited = self
            .waiting_since
            .is_some_and(|w| t_ns.saturating_sub(w) as f64 / 1e6 >= self.params.patience_ms);
        match (self.lost, actor, self.way.first()) {
            (false, Some(Actor::Robot), _) if !waited => Mode::Wait,
            (false, Some(Actor::Human), Some(&e)) => Mode::Own(e),
            _ => Mode::Lost,
        }
    }

    /// Adds `weight` of pressing the place of `edge` as recalled at `t_ns` (where it was, or
    /// a neighbour), or of a blind press next to the last one if it holds no place.
    fn add_press(
        &self,
        task: &TaskGraph,
        edge: Option<EdgeId>,
        t_ns: u64,
        weight: f64,
        joint: &mut [f64],
    ) {
        let board = task.human_board();
        match edge.and_then(|e| self.place(e)) {
            Some(p) => {
                let colour = board.buttons[p.cell];
                let d = self.drift_p(p.encoded_ns, t_ns);
                let (near, n) = board.neighbours(colour);
                joint[colour.index()] += weight * (1.0 - d);
                for c in &near[..n] {
                    joint[c.index()] += weight * d / n as f64;
                }
            }
            None => {
                let from = self.last_cell.unwrap_or(CENTRE);
                let guess = (0..9)
                    .filter(|&c| self.last_cell != Some(c))
                    .min_by_key(|&c| nearness(from, c, self.params.lateral))
                    .unwrap_or(CENTRE);
                joint[board.buttons[guess].index()] += weight;
            }
        }
    }

    /// The race's drift for the next decision as it stands (pressing positive).
    fn race_drift(&self, task: &TaskGraph) -> f64 {
        let p = &self.params;
        let sure = match (self.pressed, self.mode(task, self.now_ns)) {
            // Just pressed: the next decision is at the next own button, if it follows.
            (Some(_), Mode::Own(_)) => match self.way.get(1) {
                Some(&e) if task.edge(e).actor == Actor::Human => self.sureness(e, self.now_ns),
                _ => 1.0,
            },
            (None, Mode::Own(e)) => self.sureness(e, self.now_ns),
            _ => 1.0,
        };
        p.drift(sure)
    }

    fn uniform_ms(&mut self, ms: f64, spread: f64) -> u64 {
        let f = 1.0 + spread * (self.rng.random::<f64>() * 2.0 - 1.0);
        ((ms * f).clamp(100.0, 60_000.0) * 1e6) as u64
    }
}

impl Person for Spatial {
    fn begin_episode(&mut self, task: &TaskGraph) {
        self.believed = task.start();
        self.robot_cell = CENTRE;
        self.way = self.plan(task, task.start());
        self.places.clear();
        self.lost = false;
        self.buzzed = false;
        self.unsure_of.clear();
        self.non_goal = task
            .topological_order()
            .iter()
            .copied()
            .filter(|&s| s != task.goal())
            .collect();
        self.robot_seen = None;
        self.robot_moving = false;
        self.running = false;
        self.pressed = None;
        self.preview_from = None;
        self.waiting_since = None;
    }

    fn perceive(&mut self, task: &TaskGraph, view: &WorldView, t_ns: u64, event: &Event) {
        self.now_ns = t_ns;
        match *event {
            Event::PreviewStart => self.preview_from = Some(t_ns),
            Event::PreviewEnd => {
                self.running = true;
                let looked_ms = t_ns.saturating_sub(self.preview_from.unwrap_or(t_ns)) as f64 / 1e6;
                let n = (looked_ms / self.params.encode_ms.max(1.0))
                    .floor()
                    .clamp(1.0, 8.0);
                self.encode(task, n as usize, t_ns);
            }
            Event::GatherDisplay {
                kind: GatherKind::Task,
            }
            | Event::Shown {
                kind: GatherKind::Task,
            } => {
                let n = self.look_places();
                self.encode(task, n, t_ns);
            }
            Event::GatherDisplay {
                kind: GatherKind::State,
            }
            | Event::Shown {
                kind: GatherKind::State,
            } => {
                // The display shows where it is and the next buttons: its count starts over.
                self.believed = view.state;
                self.way = self.plan(task, view.state);
                self.lost = false;
                self.buzzed = false;
                self.unsure_of.clear();
                self.waiting_since = None;
                if task.actor_at(view.state) == Some(Actor::Human) {
                    self.encode(task, 1, t_ns);
                }
            }
            Event::GatherDisplay {
                kind: GatherKind::Robot,
            }
            | Event::Shown {
                kind: GatherKind::Robot,
            } => self.robot_seen = view.robot_target,
            Event::RobotMotionStart { target, .. } => {
                self.robot_moving = true;
                if view.showing(GatherKind::Robot) {
                    self.robot_seen = Some(target);
                }
            }
            Event::RobotPress { .. } => {
                // Heard, not seen: one more robot press on its count.
                self.robot_moving = false;
                self.waiting_since = None;
                if task.actor_at(self.believed) == Some(Actor::Robot) {
                    let s = self.believed;
                    let seen = self
                        .robot_seen
                        .and_then(|c| task.transition(s, Actor::Robot, c));
                    let planned = self
                        .way
                        .first()
                        .copied()
                        .filter(|e| task.outgoing(s).contains(e));
                    if let Some(e) = seen.or(planned).or(task.outgoing(s).first().copied()) {
                        // A branch it did not see: the other ways stay possible to it.
                        self.unsure_of = match seen {
                            Some(_) => Vec::new(),
                            None => task
                                .outgoing(s)
                                .iter()
                                .map(|&o| task.edge(o).to)
                                .filter(|&to| to != task.edge(e).to)
                                .fold(Vec::new(), |mut v, to| {
                                    if !v.contains(&to) {
                                        v.push(to);
                                    }
                                    v
                                }),
                        };
                        self.robot_cell = cell(task.robot_board(), task.edge(e).colour);
                        self.advance(task, e);
                    }
                } else {
                    self.lost = true;
                }
                self.robot_seen = None;
            }
            Event::HumanPress { colour } => {
                self.pressed = Some(colour);
                self.last_cell = Some(cell(task.human_board(), colour));
            }
            Event::Transition {
                actor: Actor::Human,
                ..
            } => {
                self.caution *= self.params.relax.clamp(0.0, 1.0);
                self.buzzed = false;
                let s = self.believed;
                match self
                    .pressed
                    .and_then(|c| task.transition(s, Actor::Human, c))
                {
                    Some(e) => {
                        self.places.retain(|p| p.edge != e);
                        self.lost = false;
                        self.unsure_of.clear();
                        self.advance(task, e);
                    }
                    // The press worked where it thought it had no such button.
                    None => self.lost = true,
                }
                self.pressed = None;
            }
            Event::Mistake { .. } => {
                self.caution += self.params.caution_step.max(0.0);
                self.buzzed = true;
                // It takes the place it pressed for wrong.
                if let Some(&e) = self.way.first() {
                    self.places.retain(|p| p.edge != e);
                }
                self.pressed = None;
            }
            Event::EpisodeEnd { .. } | Event::Aborted { .. } => self.running = false,
            Event::Transition { .. } | Event::GatherStart { .. } | Event::GatherEnd { .. } => {}
        }
        // Its waiting starts at the events after which it thinks again, not at a decision
        // to wait: the ideal observer's copies of it hold every event, but not when it
        // thought (a wait they are told of is only a mark).
        if matches!(
            event,
            Event::PreviewEnd
                | Event::Transition { .. }
                | Event::Mistake { .. }
                | Event::GatherEnd { .. }
                | Event::Shown { .. }
        ) {
            self.waiting_since.get_or_insert(t_ns);
        }
        self.next_drift = self.race_drift(task);
    }

    fn policy(&self, task: &TaskGraph, t_ns: u64) -> ActionPolicy {
        let p = &self.params;
        let mut joint = [0.0; HumanAction::COUNT];
        let state = HumanAction::Gather(GatherKind::State).index();
        let mut p_wait = 0.0;
        let mut rest = 1.0;
        if self.buzzed && self.running {
            let doubt = p.doubt_p.clamp(0.0, 1.0);
            joint[state] += doubt;
            rest -= doubt;
        }
        match self.mode(task, t_ns) {
            Mode::Wait => p_wait = rest,
            Mode::Watch => {
                let watch = p.watch_p.clamp(0.0, 1.0);
                joint[HumanAction::Gather(GatherKind::Robot).index()] += rest * watch;
                p_wait = rest * (1.0 - watch);
            }
            Mode::Lost => {
                let look = p.look_p.clamp(0.0, 1.0);
                joint[state] += rest * look;
                let next = self.way.first().copied();
                self.add_press(task, next, t_ns, rest * (1.0 - look), &mut joint);
            }
            Mode::Own(e) => {
                let drift = p.drift(self.sureness(e, t_ns));
                let act = 1.0 / (1.0 + (-2.0 * drift * self.bound()).exp());
                // Unsure of the branch the robot took, it checks where it is; else the place.
                let check = if self.unsure_of.is_empty() {
                    GatherKind::Task
                } else {
                    GatherKind::State
                };
                joint[HumanAction::Gather(check).index()] += rest * (1.0 - act);
                self.add_press(task, Some(e), t_ns, rest * act, &mut joint);
            }
        }
        ActionPolicy::tidy(joint, p_wait)
    }

    /// An action starts its count of waiting again and ends its doubt; a wait changes
    /// nothing (its waiting runs from the last event it perceived): the ideal observer marks
    /// one after events where the person may or may not have thought.
    fn commit(&mut self, task: &TaskGraph, t_ns: u64, chosen: Option<HumanAction>) {
        self.now_ns = t_ns;
        if chosen.is_some() {
            self.waiting_since = None;
            self.buzzed = false;
        }
        if let Some(HumanAction::Press(c)) = chosen {
            self.pressed = Some(c);
        }
        self.next_drift = self.race_drift(task);
    }

    fn uniform(&mut self) -> f64 {
        person::uniform(&mut self.rng)
    }

    fn delay_ns(&mut self, delay: Delay) -> u64 {
        let p = &self.params;
        match delay {
            Delay::Act | Delay::Reaction => {
                // The next decision's race: its first-passage time, after a non-decision time.
                let t0 = if delay == Delay::Act {
                    p.t0_ms
                } else {
                    p.reaction_t0_ms
                };
                let unit_ms = p.unit_ms;
                // A drift near zero would take for ever: the person gives up on the race.
                let drift = self.next_drift.abs().max(0.25);
                let a = self.bound();
                let fpt = wald(&mut self.rng, a / drift, a * a);
                ((t0 + unit_ms * fpt).clamp(150.0, 30_000.0) * 1e6) as u64
            }
            Delay::Read(GatherKind::Task) => {
                let ms = p.encode_ms * self.look_places() as f64;
                self.uniform_ms(ms, 0.2)
            }
            Delay::Read(GatherKind::State) => {
                let ms = p.read_state_ms;
                self.uniform_ms(ms, 0.3)
            }
            Delay::Read(GatherKind::Robot) => {
                let ms = p.read_robot_ms;
                self.uniform_ms(ms, 0.3)
            }
            Delay::Recheck => {
                let ms = p.recheck_ms;
                person::recheck_ns(&mut self.rng, ms)
            }
        }
    }

    fn snapshot(&self, t_ns: u64) -> BeliefSnapshot {
        let (states, mu_s, alpha_s) = if self.lost {
            person::even_over(&self.non_goal)
        } else if self.unsure_of.is_empty() {
            (vec![(self.believed, 1.0)], self.believed, 1.0)
        } else {
            let trust = self.params.trust.clamp(0.0, 1.0);
            let other = (1.0 - trust) / self.unsure_of.len() as f64;
            let mut states: Vec<(StateId, f64)> =
                self.unsure_of.iter().map(|&s| (s, other)).collect();
            states.push((self.believed, trust));
            states.sort_by_key(|&(s, _)| s);
            let (mu_s, alpha_s) = states
                .iter()
                .copied()
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap_or((self.believed, 1.0));
            (states, mu_s, alpha_s)
        };
        BeliefSnapshot {
            states,
            mu_s,
            alpha_s,
            path: self.way.clone(),
            memory: self
                .places
                .iter()
                .map(|p| (p.edge, p.colour, 1.0 - self.drift_p(p.encoded_ns, t_ns)))
                .collect(),
            robot_target: self.robot_seen,
        }
    }

    fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::experiment::{PopulationModel, SessionConfig, population};
    use crate::task::{Edge, TaskSpec};

    const MS: u64 = 1_000_000;

    /// A task of `n` human presses in a row, colours in board order, boards canonical.
    fn chain(n: usize) -> TaskGraph {
        let edges = (0..n)
            .map(|i| Edge {
                from: StateId(i as u16),
                to: StateId(i as u16 + 1),
                actor: Actor::Human,
                colour: Colour::ALL[i],
            })
            .collect();
        TaskGraph::new(TaskSpec {
            n_states: n + 1,
            start: StateId(0),
            goal: StateId(n as u16),
            edges,
            human_board: BoardLayout::CANONICAL,
            robot_board: BoardLayout::CANONICAL,
        })
        .unwrap()
    }

    /// A person of `params` after the preview of `task` (`preview_ms` long).
    fn after_preview(params: SpatialParams, task: &TaskGraph, preview_ms: u64) -> Spatial {
        let mut p = Spatial::new(params, 7);
        p.begin_episode(task);
        let mut view = WorldView::new(task);
        for (t, e) in [
            (0, Event::PreviewStart),
            (preview_ms * MS, Event::PreviewEnd),
        ] {
            view.apply(&e);
            p.perceive(task, &view, t, &e);
        }
        p
    }

    #[test]
    fn displacement_loses_places_but_time_alone_does_not() {
        let task = chain(8);
        let sure = SpatialParams {
            span: 2.0,
            push: 1.0,
            encode_ms: 500.0,
            ..SpatialParams::mapper()
        };
        // Eight places looked at, a store of two that surely pushes at two: the last two stay.
        let p = after_preview(sure.clone(), &task, 4000);
        let held: Vec<EdgeId> = p.places.iter().map(|x| x.edge).collect();
        assert_eq!(held, vec![EdgeId(6), EdgeId(7)]);
        // Without displacement all eight stay; a minute later still all eight, less sure.
        let kept = after_preview(SpatialParams { push: 0.0, ..sure }, &task, 4000);
        let now = kept.snapshot(4000 * MS).memory;
        let later = kept.snapshot(64_000 * MS).memory;
        assert_eq!((now.len(), later.len()), (8, 8));
        assert!(later.iter().zip(&now).all(|(l, n)| l.2 < n.2), "{later:?}");
    }

    #[test]
    fn a_held_place_drifts_to_board_neighbours_only_and_more_with_time() {
        let task = chain(5);
        let params = SpatialParams {
            drift_max: 0.6,
            push: 0.0,
            ..SpatialParams::mapper()
        };
        let p = after_preview(params, &task, 3000);
        // Its first place, red, in the corner: its neighbours are orange and green.
        let press = |t_ms: u64| p.policy(&task, t_ms * MS).joint;
        let (soon, late) = (press(3100), press(60_000));
        let neighbours = [Colour::Orange.index(), Colour::Green.index()];
        for joint in [soon, late] {
            for (i, &x) in joint[..9].iter().enumerate() {
                let allowed = i == Colour::Red.index() || neighbours.contains(&i);
                assert!(allowed || x == 0.0, "{i}: {joint:?}");
            }
        }
        let drifted = |j: [f64; 12]| neighbours.iter().map(|&i| j[i]).sum::<f64>();
        assert!(drifted(late) > 5.0 * drifted(soon), "{soon:?} {late:?}");
        assert!(late[Colour::Red.index()] < soon[Colour::Red.index()]);
    }

    #[test]
    fn a_mistake_raises_the_bound_and_slows_decisions_correct_presses_relax_it() {
        let task = chain(5);
        let mut p = after_preview(SpatialParams::mapper(), &task, 3000);
        let mean_ms = |p: &mut Spatial| {
            p.reseed(11);
            (0..2000)
                .map(|_| p.delay_ns(Delay::Act) as f64 / 1e6)
                .sum::<f64>()
                / 2000.0
        };
        let (bound, before) = (p.bound(), mean_ms(&mut p));
        let mut view = WorldView::new(&task);
        view.running = true;
        let wrong = [
            Event::HumanPress {
                colour: Colour::Brown,
            },
            Event::Mistake {
                state: StateId(0),
                colour: Colour::Brown,
            },
        ];
        for e in &wrong {
            p.perceive(&task, &view, 4000 * MS, e);
        }
        let (raised, after) = (p.bound(), mean_ms(&mut p));
        assert!(
            raised > bound + 0.5 && after > before * 1.1,
            "{before} -> {after}"
        );
        // Correct presses relax it back towards its threshold.
        for k in 0..3u16 {
            let colour = Colour::ALL[usize::from(k)];
            p.perceive(&task, &view, 5000 * MS, &Event::HumanPress { colour });
            let edge = EdgeId(k);
            let (from, to) = (StateId(k), StateId(k + 1));
            let t = Event::Transition {
                edge,
                from,
                to,
                actor: Actor::Human,
            };
            p.perceive(&task, &view, 5000 * MS, &t);
        }
        assert!(p.bound() < raised && p.bound() > bound, "{}", p.bound());
        assert_eq!(p.believed, StateId(3));
    }

    /// A human branch at the start to red (top left), yellow (top right), light blue (the
    /// middle) and dark blue (middle right), all on to the goal.
    fn branch() -> TaskGraph {
        let colours = [
            Colour::Red,
            Colour::Yellow,
            Colour::LightBlue,
            Colour::DarkBlue,
        ];
        let edges = colours
            .iter()
            .map(|&colour| Edge {
                from: StateId(0),
                to: StateId(1),
                actor: Actor::Human,
                colour,
            })
            .collect();
        TaskGraph::new(TaskSpec {
            n_states: 2,
            start: StateId(0),
            goal: StateId(1),
            edges,
            human_board: BoardLayout::CANONICAL,
            robot_board: BoardLayout::CANONICAL,
        })
        .unwrap()
    }

    #[test]
    fn at_a_branch_the_button_nearest_the_last_press_is_taken_ties_by_the_lateral_bias() {
        let task = branch();
        let colour = |p: &Spatial| task.edge(p.plan(&task, task.start())[0]).colour;
        let mut p = Spatial::new(SpatialParams::mapper(), 1);
        // After a press of rose (bottom middle): light blue, right above it.
        p.last_cell = Some(cell(task.human_board(), Colour::Rose));
        assert_eq!(colour(&p), Colour::LightBlue);
        // After orange (top middle): red, light blue and yellow are as near; the bias decides.
        p.last_cell = Some(cell(task.human_board(), Colour::Orange));
        assert_eq!(colour(&p), Colour::Red);
        p.params.lateral = Lateral::Right;
        assert_eq!(colour(&p), Colour::Yellow);
        // After brown (bottom right): dark blue, above it; nearness wins over a left bias.
        p.params.lateral = Lateral::Left;
        p.last_cell = Some(cell(task.human_board(), Colour::Brown));
        assert_eq!(colour(&p), Colour::DarkBlue);
    }

    #[test]
    fn the_ideal_observer_can_explain_every_action_it_takes() {
        // The observer runs copies of the person on the stream, marks a wait after the
        // events where the person may or may not have thought, and asks each copy's policy
        // at an action's time; a choice its copies all say it could not make starts the
        // weights again (a surprise). A second guess after one pressed wrong at what it took
        // for the robot's turn once went so: its patience ran from its own decision to wait,
        // which the copies never see, so after the buzz they waited for good while it grew
        // impatient and guessed again.
        let config = SessionConfig::default();
        let ideal = crate::ideal::IdealConfig {
            particles: 64,
            ..Default::default()
        };
        let mut impatient = 0;
        for seed in 2..6 {
            let people = population(PopulationModel::Spatial, 9, seed);
            let episodes = crate::sim::simulate(&people, &config, seed).unwrap();
            for spec in &people {
                let mut observer = crate::ideal::IdealObserver::new(&spec.params, spec.id, ideal);
                for ep in episodes.iter().filter(|e| e.participant == spec.id) {
                    observer.start_episode(&ep.task);
                    let mut state = ep.task.start();
                    for e in &ep.events {
                        // An action at the robot's turn it took for its own: it lost patience.
                        if let Some(d) = &e.decision
                            && d.belief.mu_s != state
                            && ep.task.actor_at(d.belief.mu_s) == Some(Actor::Robot)
                        {
                            impatient += 1;
                        }
                        if let Event::Transition { to, .. } = e.event {
                            state = to;
                        }
                        observer.update(e.t_ns, &e.event);
                    }
                }
                assert_eq!(
                    observer.surprises, 0,
                    "seed {seed}, participant {}",
                    spec.id
                );
            }
        }
        assert!(impatient > 20, "{impatient}");
    }

    #[test]
    fn its_patience_runs_from_the_last_event_whether_or_not_a_wait_is_marked() {
        // The robot's turn at the start and the arm still: after its patience it is lost.
        let edges = vec![
            Edge {
                from: StateId(0),
                to: StateId(1),
                actor: Actor::Robot,
                colour: Colour::Red,
            },
            Edge {
                from: StateId(1),
                to: StateId(2),
                actor: Actor::Human,
                colour: Colour::Green,
            },
        ];
        let task = TaskGraph::new(TaskSpec {
            n_states: 3,
            start: StateId(0),
            goal: StateId(2),
            edges,
            human_board: BoardLayout::CANONICAL,
            robot_board: BoardLayout::CANONICAL,
        })
        .unwrap();
        let params = SpatialParams::mapper();
        let patience = params.patience_ms as u64;
        let quiet = after_preview(params, &task, 3000);
        let mut marked = quiet.clone();
        marked.commit(&task, 3000 * MS, None);
        let mut decided_later = quiet.clone();
        decided_later.commit(&task, 5000 * MS, None);
        let state = HumanAction::Gather(GatherKind::State).index();
        for t_ms in [
            3500,
            3000 + patience - 1,
            3000 + patience + 1,
            3000 + 2 * patience,
        ] {
            let t = t_ms * MS;
            let p = quiet.policy(&task, t);
            assert_eq!(p, marked.policy(&task, t), "{t_ms}");
            assert_eq!(p, decided_later.policy(&task, t), "{t_ms}");
            let lost = t_ms > 3000 + patience;
            assert_eq!(p.joint[state] > 0.0, lost, "{t_ms}: {p:?}");
        }
    }

    #[test]
    fn every_decision_of_a_session_is_a_distribution_and_seeds_differ() {
        let people = population(PopulationModel::Spatial, 4, 3);
        let others = population(PopulationModel::Spatial, 4, 4);
        assert_ne!(people[0].params, others[0].params);
        assert_eq!(
            people[0].params,
            population(PopulationModel::Spatial, 1, 3)[0].params
        );
        let config = SessionConfig {
            episodes: 4,
            habituation_episodes: 1,
            ..SessionConfig::default()
        };
        let episodes = crate::sim::simulate(&people, &config, 3).unwrap();
        let mut decisions = 0;
        for d in episodes
            .iter()
            .flat_map(|e| &e.events)
            .filter_map(|e| e.decision.as_ref())
        {
            let acting: f64 = d.policy.iter().sum();
            assert!((acting - 1.0).abs() < 1e-9, "{d:?}");
            assert!((0.0..=1.0).contains(&d.p_wait), "{d:?}");
            let belief: f64 = d.belief.states.iter().map(|s| s.1).sum();
            assert!((belief - 1.0).abs() < 1e-9, "{d:?}");
            decisions += 1;
        }
        assert!(decisions > 20, "{decisions}");
        assert!(episodes.iter().all(|e| !e.timed_out), "a session got stuck");
    }
}
