//! The third simulated participant model, `chunked`: written after the adaptive filter had
//! been measured on the other two for many rounds, so that it is data nobody tuned on. Like
//! them it follows the paper's account of people — memory is the limit, some rely on the task
//! display and some on the state display, a few presses are wrong, people learn the game —
//! but with mechanics neither of them (nor the filter) has:
//!
//! - **Memory is chunks, lost to interference, not to time.** A look at the task encodes the
//!   human buttons of the chosen way in chunks of `chunk` buttons, one chunk per `chunk_ms`
//!   of looking, at most `slots` chunks (the oldest goes). A chunk is retrieved whole or not
//!   at all: with probability `(1 − interference)^k`, where `k` counts the buttons encoded
//!   after it (a state display's buttons count too: looking at the state harms the plan).
//!   Time alone forgets nothing.
//! - **Retrieval runs on.** Once a chunk is retrieved for a press, its next button is at
//!   hand (`in_focus_p`) for the next press; a look at a display breaks the focus. A
//!   retrieved button is sometimes swapped with the one after it in its chunk
//!   (`transpose_p`: a serial-order error, a button of the way, not a board neighbour).
//! - **State is what it expects.** After the robot's press at a branch it did not see, a
//!   person whose way goes through that branch believes the robot took it (`optimism`),
//!   confidently and perhaps wrongly; otherwise it is unsure of where it is and, at its turn,
//!   checks the state (`verify_p`) or presses for a guess. A buzz makes it doubt everything:
//!   it checks the state (`recover_p`).
//! - **Lookups by distance.** An unknown button is looked up on the task display when the
//!   way on is long (at least `short_way` own presses) with probability `lookup_task`, on the
//!   state display otherwise; or pressed blind, more often the longer the episode has run
//!   (`blind_p + hurry_per_s` × seconds since the preview, at most 0.6).
//! - **Learning over the session**: an episode without mistakes makes its chunks larger
//!   (`chunk_growth` of a button per episode, up to five); an episode with mistakes moves
//!   its lookup preference towards an even split of the two displays (`shift`: lose-shift).
//! - **Timing** is log-normal (median and spread of its logarithm), faster with practice.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::person::{self, ActionPolicy, BeliefSnapshot, Delay, Person, WorldView};
use crate::rules::{Event, GatherKind, HumanAction};
use crate::task::{Actor, Colour, EdgeId, StateId, TaskGraph};

/// A log-normal duration: its median and the standard deviation of its logarithm.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogNormal {
    pub median_ms: f64,
    pub sigma: f64,
}

impl LogNormal {
    const fn new(median_ms: f64, sigma: f64) -> LogNormal {
        LogNormal { median_ms, sigma }
    }

    fn sample_ns(&self, rng: &mut ChaCha8Rng, speed: f64) -> u64 {
        let z: f64 = StandardNormal.sample(rng);
        let ms = self.median_ms.max(1.0) * (self.sigma.max(0.0) * z).exp() * speed;
        (ms.clamp(120.0, 60_000.0) * 1e6) as u64
    }
}

/// The label of a chunked person's style; the numbers make it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ChunkStyle {
    /// Reads long chunks ahead and expects the robot to follow its way.
    Grouper,
    /// Holds little, checks the state after every branch it did not see.
    Verifier,
    /// Expects, and rarely checks.
    Optimist,
    /// Presses blind more and more as an episode drags on.
    Hurrier,
    Custom,
}

impl ChunkStyle {
    pub fn name(self) -> &'static str {
        match self {
            ChunkStyle::Grouper => "grouper",
            ChunkStyle::Verifier => "verifier",
            ChunkStyle::Optimist => "optimist",
            ChunkStyle::Hurrier => "hurrier",
            ChunkStyle::Custom => "custom",
        }
    }
}

/// What makes one chunked person.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChunkParams {
    pub style: ChunkStyle,
    /// Buttons per chunk at the start of the session.
    pub chunk: usize,
    /// Looking time per chunk encoded.
    pub chunk_ms: f64,
    /// A chunk looked at is encoded with this probability (attention wanders); the state
    /// display's buttons always are.
    pub encode_p: f64,
    /// The most chunks it holds.
    pub slots: usize,
    /// A chunk's availability lost per button encoded after it.
    pub interference: f64,
    /// The next button of a chunk just used is at hand with this probability.
    pub in_focus_p: f64,
    /// A retrieved button is swapped with the next one of its chunk.
    pub transpose_p: f64,
    /// For an unknown button on a long way: the task display rather than the state display.
    pub lookup_task: f64,
    /// Own presses left below which a way counts as short (the state display serves).
    pub short_way: usize,
    /// Unsure of its state at its turn: checks it.
    pub verify_p: f64,
    /// After an unseen robot branch on its way: believes the robot took its way.
    pub optimism: f64,
    /// After a buzz: checks the state before anything else.
    pub recover_p: f64,
    /// For an unknown button: presses blind, and this much more per second of the episode.
    pub blind_p: f64,
    pub hurry_per_s: f64,
    /// While the robot moves at a branch its way goes through: looks at the robot display.
    pub watch_p: f64,
    /// Buttons a chunk grows by per episode without a mistake (up to five).
    pub chunk_growth: f64,
    /// How far an episode with mistakes moves `lookup_task` towards an even split.
    pub shift: f64,
    /// Waiting this long (for the robot, or at what it thinks is the goal), it checks.
    pub patience_ms: f64,
    /// Responses speed up by (1 + episodes)^(−practice).
    pub practice: f64,
    pub act_rt: LogNormal,
    pub reaction_rt: LogNormal,
    pub read_state: LogNormal,
    pub read_robot: LogNormal,
    /// Reading the task: this long per chunk it means to take in, times a log-normal spread.
    pub read_spread: f64,
    /// Mean time between reconsiderations while waiting.
    pub recheck_ms: f64,
}

impl ChunkParams {
    /// Long chunks, expects the robot to follow.
    pub fn grouper() -> ChunkParams {
        ChunkParams {
            style: ChunkStyle::Grouper,
            chunk: 3,
            chunk_ms: 1400.0,
            encode_p: 0.9,
            slots: 2,
            interference: 0.12,
            in_focus_p: 0.95,
            transpose_p: 0.04,
            lookup_task: 0.85,
            short_way: 2,
            verify_p: 0.3,
            optimism: 0.6,
            recover_p: 0.7,
            blind_p: 0.04,
            hurry_per_s: 0.001,
            watch_p: 0.5,
            chunk_growth: 0.15,
            shift: 0.1,
            patience_ms: 7000.0,
            practice: 0.06,
            act_rt: LogNormal::new(700.0, 0.35),
            reaction_rt: LogNormal::new(500.0, 0.3),
            read_state: LogNormal::new(500.0, 0.3),
            read_robot: LogNormal::new(400.0, 0.3),
            read_spread: 0.25,
            recheck_ms: 1500.0,
        }
    }

    /// Small chunks, checks after every unseen branch.
    pub fn verifier() -> ChunkParams {
        ChunkParams {
            style: ChunkStyle::Verifier,
            chunk: 2,
            chunk_ms: 1200.0,
            slots: 1,
            interference: 0.2,
            lookup_task: 0.3,
            short_way: 3,
            verify_p: 0.9,
            optimism: 0.05,
            recover_p: 0.9,
            watch_p: 0.2,
            chunk_growth: 0.05,
            shift: 0.05,
            ..ChunkParams::grouper()
        }
    }

    /// Expects, rarely checks.
    pub fn optimist() -> ChunkParams {
        ChunkParams {
            style: ChunkStyle::Optimist,
            chunk: 2,
            slots: 2,
            interference: 0.15,
            transpose_p: 0.07,
            lookup_task: 0.6,
            verify_p: 0.1,
            optimism: 0.9,
            recover_p: 0.4,
            blind_p: 0.1,
            watch_p: 0.1,
            act_rt: LogNormal::new(600.0, 0.3),
            ..ChunkParams::grouper()
        }
    }

    /// Hurries as the episode drags on.
    pub fn hurrier() -> ChunkParams {
        ChunkParams {
            style: ChunkStyle::Hurrier,
            chunk: 2,
            chunk_ms: 1000.0,
            slots: 2,
            interference: 0.18,
            lookup_task: 0.5,
            verify_p: 0.4,
            optimism: 0.4,
            blind_p: 0.08,
            hurry_per_s: 0.012,
            watch_p: 0.3,
            patience_ms: 4000.0,
            act_rt: LogNormal::new(520.0, 0.4),
            ..ChunkParams::grouper()
        }
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Option<ChunkParams> {
        match name {
            "grouper" => Some(ChunkParams::grouper()),
            "verifier" => Some(ChunkParams::verifier()),
            "optimist" => Some(ChunkParams::optimist()),
            "hurrier" => Some(ChunkParams::hurrier()),
            _ => None,
        }
    }

    /// A person of the chunked population: the `i`-th style of the rotation grouper,
    /// verifier, optimist, hurrier, with its numbers varied around the style by `seed`.
    pub fn drawn(i: usize, seed: u64) -> ChunkParams {
        const ROTATION: [fn() -> ChunkParams; 4] = [
            ChunkParams::grouper,
            ChunkParams::verifier,
            ChunkParams::optimist,
            ChunkParams::hurrier,
        ];
        let mut p = ROTATION[i % ROTATION.len()]();
        let mut rng =
            ChaCha8Rng::seed_from_u64(seed ^ (i as u64).wrapping_mul(0xD1B5_4A32_D192_ED03));
        let mut vary = |x: f64, spread: f64| person::vary_uniform(&mut rng, x, spread);
        p.chunk_ms = vary(p.chunk_ms, 0.3);
        p.encode_p = vary(p.encode_p, 0.1).clamp(0.5, 1.0);
        p.interference = vary(p.interference, 0.4).clamp(0.0, 0.6);
        p.transpose_p = vary(p.transpose_p, 0.5).clamp(0.0, 0.3);
        p.lookup_task = vary(p.lookup_task, 0.3).clamp(0.02, 0.98);
        p.verify_p = vary(p.verify_p, 0.3).clamp(0.0, 0.98);
        p.optimism = vary(p.optimism, 0.3).clamp(0.0, 0.98);
        p.blind_p = vary(p.blind_p, 0.5).clamp(0.0, 0.5);
        p.watch_p = vary(p.watch_p, 0.4).clamp(0.0, 0.98);
        p.act_rt.median_ms = vary(p.act_rt.median_ms, 0.25);
        let more = rng.random::<f64>();
        if more < 0.3 {
            p.chunk = (p.chunk + 1).min(5);
        } else if more > 0.8 {
            p.slots = (p.slots + 1).min(3);
        }
        p
    }
}

/// One chunk of buttons along the way, in the order they are pressed.
#[derive(Debug, Clone, PartialEq)]
struct Chunk {
    buttons: Vec<(EdgeId, Colour)>,
    /// The episode's count of buttons encoded when its last one was.
    encoded: u32,
}

/// The chunked participant. See the module documentation.
#[derive(Debug, Clone)]
pub struct Chunked {
    params: ChunkParams,
    rng: ChaCha8Rng,
    // What it has learnt over the session.
    lookup_task: f64,
    growth: f64,
    episodes: u32,
    // This episode.
    candidates: Vec<StateId>,
    /// The fewest own presses from each state of this episode's task to its goal (once per
    /// episode: the policy reads it at every decision).
    presses: Vec<usize>,
    path: Vec<EdgeId>,
    chunks: Vec<Chunk>,
    /// Buttons encoded so far this episode (the interference's count).
    encoded: u32,
    /// The chunk and the position of the button at hand after a press from memory.
    focus: Option<(usize, usize)>,
    /// The press it committed to came from this chunk and position.
    pending: Option<(usize, usize)>,
    robot_seen: Option<Colour>,
    robot_moving: bool,
    unsure_after_robot: bool,
    buzzed: bool,
    mistakes: u32,
    started_ns: Option<u64>,
    preview_from: Option<u64>,
    display_from: Option<(GatherKind, u64)>,
    waiting_since: Option<u64>,
}

impl Chunked {
    pub fn new(params: ChunkParams, seed: u64) -> Chunked {
        Chunked {
            lookup_task: params.lookup_task,
            params,
            rng: ChaCha8Rng::seed_from_u64(seed),
            growth: 0.0,
            episodes: 0,
            candidates: Vec::new(),
            presses: Vec::new(),
            path: Vec::new(),
            chunks: Vec::new(),
            encoded: 0,
            focus: None,
            pending: None,
            robot_seen: None,
            robot_moving: false,
            unsure_after_robot: false,
            buzzed: false,
            mistakes: 0,
            started_ns: None,
            preview_from: None,
            display_from: None,
            waiting_since: None,
        }
    }

    pub fn params(&self) -> &ChunkParams {
        &self.params
    }

    /// Buttons per chunk now.
    fn chunk_size(&self) -> usize {
        (self.params.chunk.max(1) + self.growth as usize).min(5)
    }

    /// How probably chunk `k` is retrieved now.
    fn available(&self, k: usize) -> f64 {
        let after = self.encoded.saturating_sub(self.chunks[k].encoded);
        (1.0 - self.params.interference.clamp(0.0, 1.0)).powi(after as i32)
    }

    /// Where the button of `edge` is held: its chunk and position.
    fn find(&self, edge: EdgeId) -> Option<(usize, usize)> {
        self.chunks.iter().enumerate().find_map(|(k, c)| {
            c.buttons
                .iter()
                .position(|&(e, _)| e == edge)
                .map(|i| (k, i))
        })
    }

    /// The edge it means to take from `state`: the one of its way, the only one, or one it
    /// holds.
    fn next_edge(&self, task: &TaskGraph, state: StateId) -> Option<EdgeId> {
        let out = task.outgoing(state);
        if let Some(&e) = self.path.iter().find(|&&e| task.edge(e).from == state) {
            return Some(e);
        }
        if out.len() == 1 {
            return Some(out[0]);
        }
        out.iter().copied().find(|&e| self.find(e).is_some())
    }

    /// Encodes `buttons` as chunks of the current size, each with probability `p`; the
    /// oldest chunks make room.
    fn encode(&mut self, buttons: &[(EdgeId, Colour)], p: f64) {
        let size = self.chunk_size();
        for group in buttons.chunks(size) {
            if p < 1.0 && !self.rng.random_bool(p.clamp(0.0, 1.0)) {
                continue;
            }
            // A button held already is encoded again where it is now.
            for &(e, _) in group {
                for c in &mut self.chunks {
                    c.buttons.retain(|&(x, _)| x != e);
                }
            }
            self.chunks.retain(|c| !c.buttons.is_empty());
            if self.chunks.len() >= self.params.slots.max(1) {
                self.chunks.remove(0);
            }
            self.encoded += group.len() as u32;
            self.chunks.push(Chunk {
                buttons: group.to_vec(),
                encoded: self.encoded,
            });
        }
        self.focus = None;
    }

    /// The way from `from`: the fewest own presses for a grouper or an optimist, the highest
    /// colour at each branch for the others.
    fn choose_path(&self, task: &TaskGraph, from: StateId) -> Vec<EdgeId> {
        let presses = &self.presses;
        let shortest = matches!(
            self.params.style,
            ChunkStyle::Grouper | ChunkStyle::Optimist
        );
        let mut path = Vec::new();
        let mut at = from;
        while at != task.goal() && path.len() < task.edges().len() {
            let out = task.outgoing(at);
            let pick = if shortest {
                out.iter().copied().min_by_key(|&e| {
                    let edge = task.edge(e);
                    (
                        presses
                            .get(edge.to.index())
                            .copied()
                            .unwrap_or(usize::MAX)
                            .saturating_add(usize::from(edge.actor == Actor::Human)),
                        edge.colour.index(),
                    )
                })
            } else {
                out.iter()
                    .copied()
                    .max_by_key(|&e| task.edge(e).colour.index())
            };
            let Some(e) = pick else { break };
            path.push(e);
            at = task.edge(e).to;
        }
        path
    }

    /// The task was looked at from `from_ns` to `to_ns`.
    fn read_task(&mut self, task: &TaskGraph, from_ns: u64, to_ns: u64) {
        let from = match self.candidates.len() {
            0 => task.start(),
            1 => self.candidates[0],
            n => self.candidates[self.rng.random_range(0..n)],
        };
        self.path = self.choose_path(task, from);
        let looked_ms = to_ns.saturating_sub(from_ns) as f64 * 1e-6;
        let chunks =
            ((looked_ms / self.params.chunk_ms.max(1.0)) as usize).min(self.params.slots.max(1));
        let human: Vec<(EdgeId, Colour)> = self
            .path
            .iter()
            .filter(|&&e| task.edge(e).actor == Actor::Human)
            .take(chunks * self.chunk_size())
            .map(|&e| (e, task.edge(e).colour))
            .collect();
        self.encode(&human, self.params.encode_p);
    }

    /// The state display: the true state, and its buttons as a chunk of their own.
    fn see_state(&mut self, task: &TaskGraph, state: StateId) {
        self.candidates = vec![state];
        self.unsure_after_robot = false;
        self.buzzed = false;
        let out: Vec<(EdgeId, Colour)> = task
            .outgoing(state)
            .iter()
            .filter(|&&e| task.edge(e).actor == Actor::Human)
            .map(|&e| (e, task.edge(e).colour))
            .collect();
        if !out.is_empty() {
            self.encode(&out, 1.0);
        }
        if task.actor_at(state) == Some(Actor::Human)
            && !self.path.iter().any(|&e| task.edge(e).from == state)
        {
            self.path.clear();
        }
    }

    /// The robot's press, not seen on the state display.
    fn hear_robot(&mut self, task: &TaskGraph) {
        let mut next: Vec<StateId> = Vec::new();
        let mut expected = None;
        for &s in &self.candidates {
            if task.actor_at(s) != Some(Actor::Robot) {
                continue;
            }
            if let Some(e) = self
                .robot_seen
                .and_then(|c| task.transition(s, Actor::Robot, c))
            {
                next.push(task.edge(e).to);
                continue;
            }
            if let Some(&e) = self.path.iter().find(|&&e| task.edge(e).from == s) {
                expected = Some(task.edge(e).to);
            }
            next.extend(task.outgoing(s).iter().map(|&e| task.edge(e).to));
        }
        if next.is_empty() {
            // It thought it was its own turn: the robot went somewhere.
            next.extend(
                task.edges()
                    .iter()
                    .filter(|e| e.actor == Actor::Robot)
                    .map(|e| e.to),
            );
        }
        next.sort_unstable();
        next.dedup();
        if next.len() > 1 {
            if let Some(x) = expected
                && self.rng.random_bool(self.params.optimism.clamp(0.0, 1.0))
            {
                next = vec![x];
            } else {
                self.unsure_after_robot = true;
            }
        }
        self.candidates = next;
    }

    /// Its policy at a state `state` it believes is its own, given `mass` of its action.
    fn decide_at(
        &self,
        task: &TaskGraph,
        state: StateId,
        t_ns: u64,
        joint: &mut [f64; HumanAction::COUNT],
        mass: f64,
    ) {
        let prm = &self.params;
        let check = if self.buzzed { prm.recover_p } else { 0.0 };
        joint[HumanAction::Gather(GatherKind::State).index()] += mass * check;
        let rest = mass * (1.0 - check);
        let next = self.next_edge(task, state);
        let held = next.and_then(|e| self.find(e));
        let retrieved = match held {
            Some((k, i)) if self.focus == Some((k, i)) => prm.in_focus_p,
            Some((k, _)) => self.available(k),
            None => 0.0,
        };
        if let Some((k, i)) = held {
            let buttons = &self.chunks[k].buttons;
            let own = buttons[i].1;
            let swapped = buttons.get(i + 1).map_or(own, |b| b.1);
            let t = if swapped == own { 0.0 } else { prm.transpose_p };
            joint[own.index()] += rest * retrieved * (1.0 - t);
            joint[swapped.index()] += rest * retrieved * t;
        }
        let unknown = rest * (1.0 - retrieved);
        let elapsed_s = self
            .started_ns
            .map_or(0.0, |s| t_ns.saturating_sub(s) as f64 * 1e-9);
        let blind = (prm.blind_p + prm.hurry_per_s * elapsed_s).min(0.6);
        for v in joint[..9].iter_mut() {
            *v += unknown * blind / 9.0;
        }
        let long = self
            .presses
            .get(state.index())
            .is_some_and(|&n| n != usize::MAX && n >= prm.short_way);
        let task_share = if long {
            self.lookup_task
        } else {
            self.lookup_task * 0.3
        };
        joint[HumanAction::Gather(GatherKind::Task).index()] +=
            unknown * (1.0 - blind) * task_share;
        joint[HumanAction::Gather(GatherKind::State).index()] +=
            unknown * (1.0 - blind) * (1.0 - task_share);
    }

    fn waited(&self, t_ns: u64) -> u64 {
        t_ns.saturating_sub(self.waiting_since.unwrap_or(t_ns))
    }
}

/// A small share of any action at all (fidgets, misreadings): nothing is impossible.
const FIDGET: f64 = 0.005;

impl Person for Chunked {
    fn begin_episode(&mut self, task: &TaskGraph) {
        self.candidates = vec![task.start()];
        self.presses = task.own_presses();
        self.path.clear();
        self.chunks.clear();
        self.encoded = 0;
        self.focus = None;
        self.pending = None;
        self.robot_seen = None;
        self.robot_moving = false;
        self.unsure_after_robot = false;
        self.buzzed = false;
        self.mistakes = 0;
        self.started_ns = None;
        self.preview_from = None;
        self.display_from = None;
        self.waiting_since = None;
    }

    fn end_episode(&mut self, _task: &TaskGraph, mistakes: u32) {
        let prm = &self.params;
        if mistakes == 0 && self.mistakes == 0 {
            self.growth += prm.chunk_growth;
        } else {
            // Lose-shift: the display it relied on looks worse.
            self.lookup_task += prm.shift * (0.5 - self.lookup_task);
            self.lookup_task = self.lookup_task.clamp(0.02, 0.98);
        }
        self.episodes += 1;
    }

    fn perceive(&mut self, task: &TaskGraph, view: &WorldView, t_ns: u64, event: &Event) {
        match *event {
            Event::PreviewStart => self.preview_from = Some(t_ns),
            Event::PreviewEnd => {
                let from = self.preview_from.take().unwrap_or(t_ns);
                self.read_task(task, from, t_ns);
                self.started_ns = Some(t_ns);
            }
            Event::GatherDisplay { kind } => {
                self.display_from = Some((kind, t_ns));
                self.focus = None;
                match kind {
                    GatherKind::State => self.see_state(task, view.state),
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
                GatherKind::Task => {
                    let look = (self.params.chunk_ms * self.params.slots as f64 * 1e6) as u64;
                    self.read_task(task, t_ns, t_ns + look);
                }
                GatherKind::State => self.see_state(task, view.state),
                GatherKind::Robot => self.robot_seen = view.robot_target,
            },
            Event::RobotMotionStart { target, .. } => {
                self.robot_moving = true;
                if view.showing(GatherKind::Robot) {
                    self.robot_seen = Some(target);
                }
            }
            Event::Mistake { .. } => {
                self.mistakes += 1;
                self.buzzed = true;
                // The chunk that gave the wrong button is not trusted any more.
                if let Some((k, _)) = self.pending.take()
                    && k < self.chunks.len()
                {
                    self.chunks.remove(k);
                }
                self.focus = None;
            }
            Event::Transition { actor, to, .. } => match actor {
                Actor::Human => {
                    self.candidates = vec![to];
                    self.buzzed = false;
                    self.focus = self.pending.take().and_then(|(k, i)| {
                        (k < self.chunks.len() && i + 1 < self.chunks[k].buttons.len())
                            .then_some((k, i + 1))
                    });
                    self.waiting_since = None;
                }
                Actor::Robot => {
                    self.robot_moving = false;
                    if view.showing(GatherKind::State) {
                        self.see_state(task, to);
                    } else {
                        self.hear_robot(task);
                    }
                    self.robot_seen = None;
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
        let state_look = HumanAction::Gather(GatherKind::State).index();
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
                // Unsure where it is: check, or act for one of them.
                let verify = if self.unsure_after_robot {
                    prm.verify_p
                } else {
                    0.5
                };
                joint[state_look] += verify;
                let each = (1.0 - verify) / human.len() as f64;
                for &s in &human {
                    self.decide_at(task, s, t_ns, &mut joint, each);
                }
            }
        } else if at_goal {
            let look = (self.waited(t_ns) as f64 * 1e-6 / prm.patience_ms.max(1.0)).min(1.0);
            joint[state_look] = look;
            p_wait = 1.0 - look;
        } else {
            // The robot's turn: it waits, watches a branch of its way, or checks.
            let on_way_branch = self.candidates.iter().any(|&s| {
                task.actor_at(s) == Some(Actor::Robot)
                    && task.outgoing(s).len() > 1
                    && self.path.iter().any(|&e| task.edge(e).from == s)
            });
            let watch = if self.robot_moving && self.robot_seen.is_none() {
                if on_way_branch {
                    prm.watch_p
                } else {
                    prm.watch_p * 0.1
                }
            } else {
                0.0
            };
            let bored: f64 = if self.waited(t_ns) as f64 * 1e-6 > prm.patience_ms {
                0.5
            } else {
                0.02
            };
            let unsure = if self.candidates.len() > 1 { 0.2 } else { 0.0 };
            joint[HumanAction::Gather(GatherKind::Robot).index()] = watch;
            joint[state_look] = (1.0 - watch) * (bored + unsure).min(0.9);
            p_wait = 1.0 - watch - joint[state_look];
        }
        // Fidgets: a little of every action whenever it acts.
        let acting: f64 = joint.iter().sum();
        if acting > 0.0 {
            for v in joint.iter_mut() {
                *v = *v * (1.0 - FIDGET) + acting * FIDGET / HumanAction::COUNT as f64;
            }
        }
        ActionPolicy::tidy(joint, p_wait)
    }

    fn commit(&mut self, task: &TaskGraph, t_ns: u64, chosen: Option<HumanAction>) {
        match chosen {
            None => {
                self.waiting_since.get_or_insert(t_ns);
                return;
            }
            Some(HumanAction::Press(c)) => {
                // From memory if the button it holds for the way on has this colour (or the
                // one after it, transposed).
                let sure = (self.candidates.len() == 1).then(|| self.candidates[0]);
                self.pending = sure
                    .and_then(|s| self.next_edge(task, s))
                    .and_then(|e| self.find(e))
                    .filter(|&(k, i)| {
                        let b = &self.chunks[k].buttons;
                        b[i].1 == c || b.get(i + 1).is_some_and(|x| x.1 == c)
                    });
            }
            Some(HumanAction::Gather(_)) => {
                self.focus = None;
                self.pending = None;
            }
        }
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
            Delay::Read(GatherKind::Task) => {
                // About as long as the chunks it means to take in need.
                LogNormal::new(
                    prm.chunk_ms * prm.slots.max(1) as f64 * 1.15,
                    prm.read_spread,
                )
            }
            Delay::Read(GatherKind::State) => prm.read_state,
            Delay::Read(GatherKind::Robot) => prm.read_robot,
            Delay::Recheck => return crate::person::recheck_ns(&mut self.rng, prm.recheck_ms),
        };
        timing.sample_ns(&mut self.rng, speed)
    }

    fn snapshot(&self, _t_ns: u64) -> BeliefSnapshot {
        let (states, mu_s, alpha_s) = crate::person::even_over(&self.candidates);
        let memory = self
            .chunks
            .iter()
            .enumerate()
            .flat_map(|(k, c)| {
                let a = self.available(k);
                c.buttons.iter().map(move |&(e, colour)| (e, colour, a))
            })
            .collect();
        BeliefSnapshot {
            states,
            mu_s,
            alpha_s,
            path: self.path.clone(),
            memory,
            robot_target: self.robot_seen,
        }
    }

    fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::{BoardLayout, Edge, TaskSpec};

    const S: u64 = 1_000_000_000;

    /// Four human presses in a row (red, green, dark blue, yellow), then the robot's purple into
    /// the goal.
    fn chain() -> TaskGraph {
        let colours = [Colour::Red, Colour::Green, Colour::DarkBlue, Colour::Yellow];
        let mut edges: Vec<Edge> = colours
            .iter()
            .enumerate()
            .map(|(i, &colour)| Edge {
                from: StateId(i as u16),
                to: StateId(i as u16 + 1),
                actor: Actor::Human,
                colour,
            })
            .collect();
        edges.push(Edge {
            from: StateId(4),
            to: StateId(5),
            actor: Actor::Robot,
            colour: Colour::Purple,
        });
        TaskGraph::new(TaskSpec {
            n_states: 6,
            start: StateId(0),
            goal: StateId(5),
            edges,
            human_board: BoardLayout::CANONICAL,
            robot_board: BoardLayout::CANONICAL,
        })
        .expect("the chain is a valid task")
    }

    /// A person who encodes every chunk it looks at, never fidgets into a swap.
    fn sure(p: ChunkParams) -> ChunkParams {
        ChunkParams {
            encode_p: 1.0,
            transpose_p: 0.0,
            blind_p: 0.0,
            hurry_per_s: 0.0,
            ..p
        }
    }

    fn press_p(p: &Chunked, task: &TaskGraph, t_ns: u64, c: Colour) -> f64 {
        p.policy(task, t_ns).given_acting()[c.index()]
    }

    #[test]
    fn time_alone_forgets_nothing_but_what_is_encoded_after_does() {
        let task = chain();
        let prm = ChunkParams {
            chunk: 2,
            slots: 2,
            interference: 0.2,
            ..sure(ChunkParams::grouper())
        };
        let mut p = Chunked::new(prm.clone(), 1);
        p.begin_episode(&task);
        // A long look: two chunks, red-green and blue-yellow.
        p.read_task(&task, 0, 10 * S);
        assert_eq!(p.chunks.len(), 2);
        let now = press_p(&p, &task, 10 * S, Colour::Red);
        let later = press_p(&p, &task, 70 * S, Colour::Red);
        assert_eq!(now, later, "a minute of waiting changed the recall");
        // The first chunk had two buttons encoded after it.
        let expected = (1.0 - 0.2f64).powi(2);
        assert!((p.available(0) - expected).abs() < 1e-12);
        assert!((p.available(1) - 1.0).abs() < 1e-12);
        // A state display encodes its buttons as another chunk: the oldest goes, and what
        // is left lost a button's worth of availability.
        p.see_state(&task, StateId(0));
        assert_eq!(p.chunks.len(), 2);
        assert_eq!(p.chunks[0].buttons[0].1, Colour::DarkBlue);
        assert!((p.available(0) - 0.8).abs() < 1e-12, "{}", p.available(0));
    }

    #[test]
    fn a_chunk_retrieved_for_a_press_runs_on_to_its_next_button() {
        let task = chain();
        let prm = ChunkParams {
            chunk: 3,
            slots: 1,
            interference: 0.3,
            in_focus_p: 0.97,
            ..sure(ChunkParams::grouper())
        };
        let mut p = Chunked::new(prm, 1);
        p.begin_episode(&task);
        p.read_task(&task, 0, 3 * S);
        let first = press_p(&p, &task, 3 * S, Colour::Red);
        assert!(first > 0.9, "{first}");
        p.commit(&task, 3 * S, Some(HumanAction::Press(Colour::Red)));
        let mut view = WorldView::new(&task);
        let step = Event::Transition {
            actor: Actor::Human,
            edge: EdgeId(0),
            from: StateId(0),
            to: StateId(1),
        };
        view.apply(&step);
        p.perceive(&task, &view, 4 * S, &step);
        assert_eq!(p.focus, Some((0, 1)));
        let next = press_p(&p, &task, 4 * S, Colour::Green);
        // In focus: 0.97 of its action, whatever the chunk's availability.
        let fidget = FIDGET / HumanAction::COUNT as f64;
        assert!(
            (next - (0.97 * (1.0 - FIDGET) + fidget)).abs() < 1e-9,
            "{next}"
        );
        // A look at the state breaks the focus.
        p.perceive(
            &task,
            &view,
            5 * S,
            &Event::GatherDisplay {
                kind: GatherKind::State,
            },
        );
        assert_eq!(p.focus, None);
    }

    #[test]
    fn a_transposed_button_is_the_next_of_the_way_not_a_neighbour() {
        let task = chain();
        let prm = ChunkParams {
            chunk: 2,
            slots: 1,
            ..sure(ChunkParams::grouper())
        };
        let mut p = Chunked::new(
            ChunkParams {
                transpose_p: 0.2,
                ..prm
            },
            1,
        );
        p.begin_episode(&task);
        p.read_task(&task, 0, 3 * S);
        let q = p.policy(&task, 3 * S).given_acting();
        let red = q[Colour::Red.index()];
        let green = q[Colour::Green.index()];
        assert!((green / (red + green) - 0.2).abs() < 0.01, "{red} {green}");
        assert!((q.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn an_optimist_believes_the_robot_took_its_way_and_a_doubter_does_not() {
        let task = crate::task::fixtures::diamond();
        for (optimism, expect) in [(1.0, 1), (0.0, 2)] {
            let mut p = Chunked::new(
                ChunkParams {
                    optimism,
                    ..sure(ChunkParams::grouper())
                },
                3,
            );
            p.begin_episode(&task);
            p.read_task(&task, 0, 3 * S);
            p.hear_robot(&task);
            assert_eq!(p.candidates.len(), expect, "optimism {optimism}");
            assert_eq!(p.unsure_after_robot, expect == 2);
        }
    }

    #[test]
    fn every_decision_of_a_session_is_a_distribution_and_each_seed_its_own_people() {
        use crate::experiment::{PopulationModel, population};
        let people = population(PopulationModel::Chunked, 4, 7);
        assert_eq!(people, population(PopulationModel::Chunked, 4, 7));
        assert_ne!(people, population(PopulationModel::Chunked, 4, 8));
        let styles: Vec<&str> = people.iter().map(|p| p.params.strategy()).collect();
        assert_eq!(styles, ["grouper", "verifier", "optimist", "hurrier"]);
        let config = crate::SessionConfig {
            habituation_episodes: 1,
            episodes: 4,
            ..Default::default()
        };
        let episodes = crate::sim::simulate(&people, &config, 7).expect("simulation runs");
        let mut decisions = 0;
        let mut kinds = [0usize; 4];
        for ep in &episodes {
            for e in &ep.events {
                if let Some(d) = &e.decision {
                    decisions += 1;
                    let sum: f64 = d.policy.iter().sum();
                    assert!((sum - 1.0).abs() < 1e-9, "{:?}", d.policy);
                    assert!(d.policy.iter().all(|&x| x >= 0.0));
                    if let Some(a) = d.chosen {
                        kinds[a.index().saturating_sub(8)] += 1;
                    }
                }
            }
        }
        assert!(decisions > 50, "{decisions}");
        // They press, and look at each display.
        assert!(kinds.iter().all(|&k| k > 0), "{kinds:?}");
    }
}
