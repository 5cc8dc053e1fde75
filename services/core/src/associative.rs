//! The sixth simulated participant model, `associative`: written blind to the belief filter
//! (its code, its documentation, its figures and its history unread) so that it is held-out
//! data nobody tuned on. It follows the paper's account of people — the task is too much to
//! remember from the 3 s preview, people look at the task or the state when unsure, they must
//! track what the randomly choosing robot does, about 5 % of presses are wrong — with
//! mechanics none of the other five models has:
//!
//! - **The task is remembered as links, not as a sequence.** A link says "after colour X (or
//!   at the start), the button is Y, and it is mine / the robot's": an associative chain, cued
//!   by the last button it heard or pressed (its colour and whose it was), not positions,
//!   places or chunks. Reading the task (the preview, the task display) writes one link of
//!   its way per `read_ms` of looking, each with probability `encode_p`; the state display
//!   writes the link of the shown state (its last button to the next button of its way) at
//!   `state_strength`.
//! - **Links live in a fixed number of slots, lost by random replacement.** `slots` slots; a
//!   new link takes a free slot if there is one, else overwrites a slot drawn at random (not
//!   the oldest, not the weakest): reading more can cost any of what it held. Time alone
//!   forgets nothing. Links whose cue is a colour survive into the next episode with
//!   probability `carry_p` (at 0.3 of their strength): a colour that meant something in the
//!   last task may cue a stale button (proactive interference).
//! - **Retrieval is a competition among the links of a cue.** With cue X, link ℓ wins with
//!   probability `S_ℓ / (Σ S + noise)` over the links of X (nothing comes with `noise / (Σ S +
//!   noise)`): a colour that leads to two buttons in two places of the graph (or of the last
//!   task) confuses it (cue overload), unless the cue before helps: a link remembers the cue
//!   before its own when it was read, and pulls with only `mismatch` of its strength when the
//!   cue before is known now and another (a compound cue). A press that worked strengthens
//!   its link by `gain`; a buzz multiplies it by `unlearn` and moves its belief off that cue.
//! - **Where it is: a belief over cues.** Its own press that worked makes the cue its colour;
//!   the robot's sound makes it what it saw on the robot display, or else what its *model of
//!   the robot* predicts from the robot links of each cue: at a branch it noticed when
//!   reading, the link on its planned way gets its `trust` that the robot goes its way, and
//!   the rest, `1 − trust`, goes to the other robot links of that cue it knows and to a way it
//!   does not know ("lost"); elsewhere the robot does what its links say. Trust moves by
//!   `trust_rate` towards whether the robot went its way whenever it sees the robot's choice
//!   at a branch (robot display, or the state display's last button): it rises and falls
//!   with the robot's behaviour over the session.
//! - **Gathering from the entropy of its own reconstruction.** The predicted next button
//!   (the retrieval mixed over its cue belief, what it cannot retrieve spread over the nine
//!   colours, and "the robot's turn") has an entropy `H` in bits; it looks with probability
//!   `σ((H − θ) / temp_bits)`, where `θ = threshold_bits / (1 + caution) × (1 + s / hurry_s)`:
//!   a mistake adds `caution_step` to its caution (each press that works keeps `relax` of it),
//!   and time pressure (`s` seconds into the episode) makes it look less. A look goes to the
//!   task display with probability `task_pref × (1 − u)` (`u`: its doubt about the cue), else
//!   to the state display. `task_pref` is learnt over the session from which display's links
//!   paid off in correct presses (`pref_rate`); while the robot's turn is part of its
//!   prediction, half of that part of its looks go to the robot display. When it goes on and
//!   nothing comes to mind, it knows it does not know (nine colours, `log2 9` bits) and looks
//!   or guesses by the same threshold.
//! - **At the robot's turn** it waits; at a branch it watches the robot display with
//!   probability `watch_p × (1 − 0.8 trust)` a decision; it may anticipate — press its own
//!   next button before the robot's sound (`anticipate_p`, scaled by trust, full once it has
//!   seen the target); the robot still for `patience_ms` makes it check the state.
//! - **Biases**: a guess (nothing retrieved) favours the button it pressed last
//!   (`perseverate`) and one side of the board (`side`: negative left, positive right); at a
//!   branch of its reading it takes the shortest way with probability `shortest_p`, else a
//!   side-weighted choice; rare lapses (`lapse_p`, any of the 12 actions).
//! - **Timing is a mixture** of fast automatic responses (Weibull, `fast_ms`, `fast_shape`)
//!   and slow deliberate ones (Weibull, `slow_ms`, `slow_shape`), fast with the probability of
//!   its confidence `1 − H / log2 10`, after a non-decision time `t0_ms` that shrinks with
//!   practice.
//! - People are drawn per seed around four presets (linker, confirmer, truster, skimmer),
//!   their numbers varied log-normally or uniformly, their slots by one either way, their
//!   side drawn by a coin.
//!
//! Its policy is a sum over the causes of each choice (which link of which cue, a guess, an
//! early press, a look, a lapse); a chosen action draws its cause from that sum, to learn from
//! the outcome. A wait changes nothing (its patience and its threshold run on the clock), so
//! the waits the ideal observer marks after events leave a copy as the person would be.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Weibull};

use crate::person::{self, ActionPolicy, BeliefSnapshot, Delay, Person, WorldView};
use crate::rules::{Event, GatherKind, HumanAction};
use crate::task::{Actor, Colour, EdgeId, StateId, TaskGraph};

/// The label of an associative person's style; the numbers make it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkStyle {
    /// Reads the task and keeps many links; moderate trust in the robot.
    Linker,
    /// Few slots, a low threshold, leans on the state display.
    Confirmer,
    /// Trusts the robot to go its way: rarely watches, anticipates.
    Truster,
    /// Reads fast and little, a high threshold, guesses with perseveration and a side.
    Skimmer,
    Custom,
}

impl LinkStyle {
    pub fn name(self) -> &'static str {
        match self {
            LinkStyle::Linker => "linker",
            LinkStyle::Confirmer => "confirmer",
            LinkStyle::Truster => "truster",
            LinkStyle::Skimmer => "skimmer",
            LinkStyle::Custom => "custom",
        }
    }
}

/// What makes one associative person.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkParams {
    pub style: LinkStyle,
    /// Memory slots for links.
    pub slots: usize,
    /// Looking time per link read off the task (preview or display), before practice.
    pub read_ms: f64,
    /// Chance that a link read is written to memory.
    pub encode_p: f64,
    /// Strength of a link written from the state display (a read link has 1).
    pub state_strength: f64,
    /// Retrieval noise: nothing comes with `noise / (Σ S + noise)`.
    pub noise: f64,
    /// Factor on a link whose context (the cue before its cue) is not the one it has now.
    pub mismatch: f64,
    /// Strength added to a link whose press worked.
    pub gain: f64,
    /// Factor on a link whose press buzzed.
    pub unlearn: f64,
    /// Chance that a colour-cued link survives into the next episode.
    pub carry_p: f64,
    /// Entropy (bits) of its prediction at which it looks half the time.
    pub threshold_bits: f64,
    /// Softness of that threshold (bits).
    pub temp_bits: f64,
    /// Caution a mistake adds (the threshold is divided by 1 + caution).
    pub caution_step: f64,
    /// Share of caution kept after a press that worked.
    pub relax: f64,
    /// Seconds into an episode at which the threshold has doubled (time pressure).
    pub hurry_s: f64,
    /// Starting preference of the task display over the state display.
    pub task_pref: f64,
    /// Learning rate of that preference, from the presses each display's links won.
    pub pref_rate: f64,
    /// Starting trust that the robot takes the branch of its way.
    pub trust: f64,
    pub trust_rate: f64,
    /// Chance a decision at the robot's branch is a look at the robot display (untrusting).
    pub watch_p: f64,
    /// Chance a decision at the robot's turn presses its own next button early.
    pub anticipate_p: f64,
    /// A robot still this long on the robot's turn makes it check the state.
    pub patience_ms: f64,
    /// Extra weight of the last pressed button in a guess.
    pub perseverate: f64,
    /// Side preference on the board: weight `exp(side × (column − 1))`.
    pub side: f64,
    /// Chance of any of the 12 actions at random.
    pub lapse_p: f64,
    /// Chance to take the shortest way at a branch when reading.
    pub shortest_p: f64,
    /// Non-decision time, shrinking with practice.
    pub t0_ms: f64,
    /// Scale and shape of the fast (automatic) Weibull component.
    pub fast_ms: f64,
    pub fast_shape: f64,
    /// Scale and shape of the slow (deliberate) Weibull component.
    pub slow_ms: f64,
    pub slow_shape: f64,
    /// Extra time after the robot's sound.
    pub reaction_ms: f64,
    /// Links it means to read on a look at the task display.
    pub want_links: f64,
    pub read_state_ms: f64,
    pub read_robot_ms: f64,
    /// Mean time until it reconsiders while waiting.
    pub recheck_ms: f64,
    /// Practice: times and reading shrink as `(1 + episodes)^(−practice)`.
    pub practice: f64,
}

impl LinkParams {
    /// Reads the task and keeps many links; moderate trust in the robot.
    pub fn linker() -> LinkParams {
        LinkParams {
            style: LinkStyle::Linker,
            slots: 6,
            read_ms: 650.0,
            encode_p: 0.85,
            state_strength: 1.5,
            noise: 0.12,
            mismatch: 0.15,
            gain: 0.6,
            unlearn: 0.3,
            carry_p: 0.15,
            threshold_bits: 1.9,
            temp_bits: 0.25,
            caution_step: 0.5,
            relax: 0.7,
            hurry_s: 40.0,
            task_pref: 0.8,
            pref_rate: 0.15,
            trust: 0.5,
            trust_rate: 0.2,
            watch_p: 0.45,
            anticipate_p: 0.03,
            patience_ms: 8_000.0,
            perseverate: 1.5,
            side: 0.3,
            lapse_p: 0.004,
            shortest_p: 0.8,
            t0_ms: 250.0,
            fast_ms: 450.0,
            fast_shape: 2.2,
            slow_ms: 1_400.0,
            slow_shape: 1.6,
            reaction_ms: 350.0,
            want_links: 4.0,
            read_state_ms: 700.0,
            read_robot_ms: 500.0,
            recheck_ms: 1_200.0,
            practice: 0.08,
        }
    }

    /// Few slots, a low threshold, leans on the state display and keeps to it.
    pub fn confirmer() -> LinkParams {
        LinkParams {
            style: LinkStyle::Confirmer,
            slots: 4,
            read_ms: 900.0,
            threshold_bits: 1.4,
            task_pref: 0.15,
            pref_rate: 0.05,
            trust: 0.3,
            watch_p: 0.5,
            anticipate_p: 0.01,
            read_state_ms: 800.0,
            ..LinkParams::linker()
        }
    }

    /// Trusts the robot to go its way: rarely watches, anticipates its sound.
    pub fn truster() -> LinkParams {
        LinkParams {
            style: LinkStyle::Truster,
            trust: 0.9,
            trust_rate: 0.08,
            watch_p: 0.2,
            anticipate_p: 0.05,
            task_pref: 0.6,
            ..LinkParams::linker()
        }
    }

    /// Reads fast and little, looks late, guesses with perseveration and a side.
    pub fn skimmer() -> LinkParams {
        LinkParams {
            style: LinkStyle::Skimmer,
            slots: 5,
            read_ms: 500.0,
            encode_p: 0.75,
            threshold_bits: 2.0,
            hurry_s: 30.0,
            want_links: 3.0,
            perseverate: 3.0,
            side: 0.8,
            lapse_p: 0.008,
            watch_p: 0.25,
            fast_ms: 350.0,
            slow_ms: 1_000.0,
            ..LinkParams::linker()
        }
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Option<LinkParams> {
        match name {
            "linker" => Some(LinkParams::linker()),
            "confirmer" => Some(LinkParams::confirmer()),
            "truster" => Some(LinkParams::truster()),
            "skimmer" => Some(LinkParams::skimmer()),
            _ => None,
        }
    }

    /// A person of the associative population: the `i`-th of the rotation linker, confirmer,
    /// truster, skimmer, its numbers scaled by log-normal or uniform factors drawn from
    /// `seed`, its slots one fewer, the same or one more, its side drawn by a coin.
    pub fn drawn(i: usize, seed: u64) -> LinkParams {
        const ROTATION: [fn() -> LinkParams; 4] = [
            LinkParams::linker,
            LinkParams::confirmer,
            LinkParams::truster,
            LinkParams::skimmer,
        ];
        let mut p = ROTATION[i % ROTATION.len()]();
        let mut rng = ChaCha8Rng::seed_from_u64(seed.rotate_left(23) ^ 0x0A55_0C1A_7105_0006);
        let shift: usize = rng.random_range(0..3);
        p.slots = (p.slots + shift).saturating_sub(1).clamp(3, 8);
        if rng.random::<bool>() {
            p.side = -p.side;
        }
        let mut ln = |x: f64, sigma: f64| person::vary_log_normal(&mut rng, x, sigma);
        p.read_ms = ln(p.read_ms, 0.15);
        p.encode_p = ln(p.encode_p, 0.1).clamp(0.4, 1.0);
        p.state_strength = ln(p.state_strength, 0.15);
        p.noise = ln(p.noise, 0.25);
        p.mismatch = ln(p.mismatch, 0.3).clamp(0.0, 1.0);
        p.gain = ln(p.gain, 0.3);
        p.unlearn = ln(p.unlearn, 0.3).clamp(0.0, 0.9);
        p.carry_p = ln(p.carry_p, 0.4).clamp(0.0, 0.6);
        p.threshold_bits = ln(p.threshold_bits, 0.1);
        p.caution_step = ln(p.caution_step, 0.3);
        p.hurry_s = ln(p.hurry_s, 0.3);
        p.task_pref = ln(p.task_pref, 0.2).clamp(0.02, 0.98);
        p.pref_rate = ln(p.pref_rate, 0.3).clamp(0.0, 0.5);
        p.trust_rate = ln(p.trust_rate, 0.3).clamp(0.0, 0.5);
        p.watch_p = ln(p.watch_p, 0.25).clamp(0.0, 0.9);
        p.anticipate_p = ln(p.anticipate_p, 0.3).clamp(0.0, 0.3);
        p.patience_ms = ln(p.patience_ms, 0.2);
        p.perseverate = ln(p.perseverate, 0.3);
        p.lapse_p = ln(p.lapse_p, 0.3).clamp(0.0, 0.03);
        p.t0_ms = ln(p.t0_ms, 0.15);
        p.fast_ms = ln(p.fast_ms, 0.15);
        p.slow_ms = ln(p.slow_ms, 0.2);
        p.reaction_ms = ln(p.reaction_ms, 0.2);
        p.read_state_ms = ln(p.read_state_ms, 0.15);
        p.read_robot_ms = ln(p.read_robot_ms, 0.15);
        p.recheck_ms = ln(p.recheck_ms, 0.2);
        let mut un = |x: f64, spread: f64| person::vary_uniform(&mut rng, x, spread);
        p.trust = un(p.trust, 0.15).clamp(0.05, 0.95);
        p.side = un(p.side, 0.3);
        p.shortest_p = un(p.shortest_p, 0.15).clamp(0.0, 1.0);
        p.want_links = un(p.want_links, 0.2).max(1.0);
        p
    }
}

/// Cues: 0 the start, 1..=9 "after my colour i − 1", 10..=18 "after the robot's colour
/// i − 10", 19 lost (no cue at all).
const START: usize = 0;
const LOST: usize = 19;
const N_CUES: usize = 20;

fn cue_of(c: Colour, actor: Actor) -> usize {
    match actor {
        Actor::Human => 1 + c.index(),
        Actor::Robot => 10 + c.index(),
    }
}

/// Where a link came from (for learning which display pays).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    Preview,
    Task,
    State,
    Learnt,
}

/// "After cue, `actor` presses `colour`".
#[derive(Debug, Clone, Copy, PartialEq)]
struct Link {
    cue: usize,
    colour: Colour,
    actor: Actor,
    strength: f64,
    /// It noticed that this link's state branches.
    branch: bool,
    source: Source,
    /// The cue before its cue when it was written (a compound cue), if it knew it.
    context: Option<usize>,
}

/// Why it did what it did (drawn at commit from the policy's parts).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Cause {
    Recalled { cue: usize, colour: Colour },
    Guess,
    Anticipated,
    Look,
    Wait,
    Lapse,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Atom {
    action: Option<HumanAction>,
    p: f64,
    cause: Cause,
}

/// The retrieval at a moment, mixed over its cue belief.
#[derive(Debug, Clone, Default)]
struct Recall {
    /// (cue, colour, probability) of its own links that would win.
    human: Vec<(usize, Colour, f64)>,
    /// (cue, colour, probability, branch) of robot links that would win.
    robot: Vec<(usize, Colour, f64, bool)>,
    /// Nothing retrieved (or lost).
    none: f64,
}

impl Recall {
    /// Entropy (bits) of the next button predicted: nine colours and "the robot's turn".
    fn entropy(&self) -> f64 {
        let mut d = [self.none / 9.0; 10];
        for &(_, c, q) in &self.human {
            d[c.index()] += q;
        }
        d[9] = self.robot.iter().map(|r| r.2).sum();
        -d.iter()
            .filter(|&&x| x > 0.0)
            .map(|&x| x * x.log2())
            .sum::<f64>()
    }
}

const MAX_BITS: f64 = std::f64::consts::LOG2_10;

fn logistic(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// A simulated person of the associative model.
#[derive(Debug, Clone)]
pub struct Associative {
    params: Arc<LinkParams>,
    // Boxed: copies of a person are many (the ideal observer's particles) and small.
    rng: Box<ChaCha8Rng>,
    timing: Box<ChaCha8Rng>,
    task: Option<Arc<TaskGraph>>,
    slots: Vec<Option<Link>>,
    /// Belief over cues (sums to one).
    cues: [f64; N_CUES],
    /// For each cue it may be at, the cue before it, if it knows it.
    context: [Option<usize>; N_CUES],
    /// The way it read last (edges to the goal).
    way: Vec<EdgeId>,
    last_edge: Option<EdgeId>,
    last_pressed: Option<Colour>,
    seen_target: Option<Colour>,
    /// Robot branch states whose choice it has learnt from this episode.
    branches_seen: Vec<StateId>,
    caution: f64,
    trust: f64,
    task_pref: f64,
    episodes: u32,
    preview_since_ns: u64,
    running_since_ns: u64,
    turn_since_ns: u64,
    display: Option<(GatherKind, u64)>,
    pending: Option<Cause>,
    /// Presses won by links of the task display and of the state display this episode.
    credit: [f64; 2],
}

const TIMING_SALT: u64 = 0x7153_A550_C1A7_1BE5;

impl Associative {
    pub fn new(params: LinkParams, seed: u64) -> Associative {
        let slots = vec![None; params.slots.max(1)];
        Associative {
            rng: Box::new(ChaCha8Rng::seed_from_u64(seed)),
            timing: Box::new(ChaCha8Rng::seed_from_u64(seed ^ TIMING_SALT)),
            task: None,
            slots,
            cues: one_hot(START),
            context: [None; N_CUES],
            way: Vec::new(),
            last_edge: None,
            last_pressed: None,
            seen_target: None,
            branches_seen: Vec::new(),
            caution: 0.0,
            trust: params.trust,
            task_pref: params.task_pref,
            episodes: 0,
            preview_since_ns: 0,
            running_since_ns: 0,
            turn_since_ns: 0,
            display: None,
            pending: None,
            credit: [0.0; 2],
            params: Arc::new(params),
        }
    }

    pub fn params(&self) -> &LinkParams {
        &self.params
    }

    /// Its trust that the robot goes its way.
    pub fn trust(&self) -> f64 {
        self.trust
    }

    /// Links held now.
    pub fn links_held(&self) -> usize {
        self.slots.iter().flatten().count()
    }

    fn practised(&self) -> f64 {
        (1.0 + f64::from(self.episodes)).powf(-self.params.practice)
    }

    fn threshold_now(&self, t_ns: u64) -> f64 {
        let s = t_ns.saturating_sub(self.running_since_ns) as f64 * 1e-9;
        self.params.threshold_bits / (1.0 + self.caution) * (1.0 + s / self.params.hurry_s.max(1.0))
    }

    fn recall(&self) -> Recall {
        let mut r = Recall::default();
        let noise = self.params.noise.max(1e-6);
        for (cue, &b) in self.cues.iter().enumerate() {
            if b <= 0.0 {
                continue;
            }
            if cue == LOST {
                r.none += b;
                continue;
            }
            let z: f64 = self.links_of(cue).map(|l| self.weight(l)).sum::<f64>() + noise;
            for l in self.links_of(cue) {
                let q = b * self.weight(l) / z;
                match l.actor {
                    Actor::Human => r.human.push((cue, l.colour, q)),
                    Actor::Robot => r.robot.push((cue, l.colour, q, l.branch)),
                }
            }
            r.none += b * noise / z;
        }
        r
    }

    /// A link's pull now: its strength, less if its context is not the one it has now.
    fn weight(&self, l: &Link) -> f64 {
        match (l.context, self.context[l.cue]) {
            (Some(a), Some(b)) if a != b => l.strength * self.params.mismatch,
            _ => l.strength,
        }
    }

    fn links_of(&self, cue: usize) -> impl Iterator<Item = &Link> {
        self.slots.iter().flatten().filter(move |l| l.cue == cue)
    }

    /// How sure it is of its next button: `1 − H / log2 10`.
    fn confidence(&self) -> f64 {
        (1.0 - self.recall().entropy() / MAX_BITS).clamp(0.0, 1.0)
    }

    /// Doubt about the cue: one minus its most probable real cue's belief.
    fn cue_doubt(&self) -> f64 {
        1.0 - self.cues[..LOST].iter().copied().fold(0.0, f64::max)
    }

    fn guess_weights(&self, task: &TaskGraph) -> [f64; 9] {
        let mut w = [0.0; 9];
        for (i, &c) in Colour::ALL.iter().enumerate() {
            let (_, col) = task.human_board().position(c);
            let persev = if self.last_pressed == Some(c) {
                1.0 + self.params.perseverate
            } else {
                1.0
            };
            w[i] = (self.params.side * (col as f64 - 1.0)).exp() * persev;
        }
        let total: f64 = w.iter().sum();
        for x in w.iter_mut() {
            *x /= total;
        }
        w
    }

    /// Every cause of every choice now, with its probability.
    fn atoms(&self, task: &TaskGraph, t_ns: u64) -> Vec<Atom> {
        let p = &self.params;
        let r = self.recall();
        let g = logistic((r.entropy() - self.threshold_now(t_ns)) / p.temp_bits.max(1e-3));
        let lapse = p.lapse_p.clamp(1e-4, 0.5);
        let keep = 1.0 - lapse;
        let mut atoms = Vec::with_capacity(40);
        let mut push = |action: Option<HumanAction>, q: f64, cause: Cause| {
            if q > 0.0 {
                atoms.push(Atom {
                    action,
                    p: q * keep,
                    cause,
                });
            }
        };
        // Unsure: a look.
        let q_robot: f64 = r.robot.iter().map(|x| x.2).sum();
        let watch_share = if self.seen_target.is_none() {
            0.5 * q_robot
        } else {
            0.0
        };
        let p_task = self.task_pref * (1.0 - self.cue_doubt());
        push(
            Some(HumanAction::Gather(GatherKind::Robot)),
            g * watch_share,
            Cause::Look,
        );
        push(
            Some(HumanAction::Gather(GatherKind::Task)),
            g * (1.0 - watch_share) * p_task,
            Cause::Look,
        );
        push(
            Some(HumanAction::Gather(GatherKind::State)),
            g * (1.0 - watch_share) * (1.0 - p_task),
            Cause::Look,
        );
        // Sure enough: what it retrieved.
        for &(cue, colour, q) in &r.human {
            push(
                Some(HumanAction::Press(colour)),
                (1.0 - g) * q,
                Cause::Recalled { cue, colour },
            );
        }
        // Nothing came: now it knows it does not know (the entropy of nine colours), and
        // looks or guesses by the same threshold.
        let theta = self.threshold_now(t_ns);
        let g_fail = logistic((9f64.log2() - theta) / p.temp_bits.max(1e-3));
        let failed = (1.0 - g) * r.none;
        push(
            Some(HumanAction::Gather(GatherKind::Task)),
            failed * g_fail * p_task,
            Cause::Look,
        );
        push(
            Some(HumanAction::Gather(GatherKind::State)),
            failed * g_fail * (1.0 - p_task),
            Cause::Look,
        );
        let guesses = self.guess_weights(task);
        for (i, &w) in guesses.iter().enumerate() {
            push(
                Some(HumanAction::Press(Colour::ALL[i])),
                failed * (1.0 - g_fail) * w,
                Cause::Guess,
            );
        }
        // The robot's turn, as it retrieved it.
        let dt_ms = t_ns.saturating_sub(self.turn_since_ns) as f64 * 1e-6;
        let patience = p.patience_ms.max(1.0);
        let p_check = if dt_ms > patience {
            1.0 - (-(dt_ms - patience) / patience).exp()
        } else {
            0.0
        };
        let noise = p.noise.max(1e-6);
        for &(_, colour, q, branch) in &r.robot {
            let m = (1.0 - g) * q;
            push(
                Some(HumanAction::Gather(GatherKind::State)),
                m * p_check,
                Cause::Look,
            );
            let m = m * (1.0 - p_check);
            let watch = if self.seen_target.is_none() {
                let at = if branch { 1.0 - 0.8 * self.trust } else { 0.1 };
                (p.watch_p * at).clamp(0.0, 1.0)
            } else {
                0.0
            };
            push(
                Some(HumanAction::Gather(GatherKind::Robot)),
                m * watch,
                Cause::Look,
            );
            let m = m * (1.0 - watch);
            // Its own next button, after the one it expects of the robot.
            let expected = self.seen_target.unwrap_or(colour);
            let sure = if self.seen_target.is_some() {
                1.0
            } else {
                self.trust
            };
            let ant = (p.anticipate_p * sure).clamp(0.0, 1.0);
            let next = cue_of(expected, Actor::Robot);
            let z: f64 = self.links_of(next).map(|l| self.weight(l)).sum::<f64>() + noise;
            let mut early = 0.0;
            for l in self.links_of(next).filter(|l| l.actor == Actor::Human) {
                let q2 = ant * self.weight(l) / z;
                early += q2;
                push(
                    Some(HumanAction::Press(l.colour)),
                    m * q2,
                    Cause::Anticipated,
                );
            }
            push(None, m * (1.0 - early), Cause::Wait);
        }
        // Lapses: any action.
        for a in HumanAction::all() {
            atoms.push(Atom {
                action: Some(a),
                p: lapse / HumanAction::COUNT as f64,
                cause: Cause::Lapse,
            });
        }
        atoms
    }

    /// Writes `link`: refreshes the same link, else a free slot, else a random one.
    fn write(&mut self, link: Link) {
        if let Some(l) = self
            .slots
            .iter_mut()
            .flatten()
            .find(|l| l.cue == link.cue && l.colour == link.colour && l.actor == link.actor)
        {
            l.strength = l.strength.max(link.strength);
            l.branch |= link.branch;
            l.source = link.source;
            return;
        }
        let j = match self.slots.iter().position(|s| s.is_none()) {
            Some(free) => free,
            None => self.rng.random_range(0..self.slots.len()),
        };
        self.slots[j] = Some(link);
    }

    /// Side weight of `colour` on `actor`'s board.
    fn side_weight(&self, task: &TaskGraph, actor: Actor, colour: Colour) -> f64 {
        let (_, col) = task.board(actor).position(colour);
        (self.params.side * (col as f64 - 1.0)).exp()
    }

    /// Its way from `from` to the goal, chosen branch by branch.
    fn plan(&mut self, task: &TaskGraph, from: StateId) -> Vec<EdgeId> {
        let mut way = Vec::new();
        let mut s = from;
        while s != task.goal() && way.len() < task.n_states() {
            let outs = task.outgoing(s);
            let Some(&first) = outs.first() else { break };
            let e = if outs.len() == 1 {
                first
            } else if person::uniform(&mut *self.rng) < self.params.shortest_p {
                *outs
                    .iter()
                    .min_by(|&&a, &&b| {
                        let la = task.path_length_range(task.edge(a).to).0;
                        let lb = task.path_length_range(task.edge(b).to).0;
                        la.cmp(&lb).then_with(|| {
                            let ea = task.edge(a);
                            let eb = task.edge(b);
                            self.side_weight(task, eb.actor, eb.colour)
                                .total_cmp(&self.side_weight(task, ea.actor, ea.colour))
                        })
                    })
                    .unwrap_or(&first)
            } else {
                let w: Vec<f64> = outs
                    .iter()
                    .map(|&e| {
                        let ed = task.edge(e);
                        self.side_weight(task, ed.actor, ed.colour)
                    })
                    .collect();
                let u = person::uniform(&mut *self.rng) * w.iter().sum::<f64>();
                let mut acc = 0.0;
                let k = w
                    .iter()
                    .position(|&x| {
                        acc += x;
                        u < acc
                    })
                    .unwrap_or(outs.len() - 1);
                outs[k]
            };
            way.push(e);
            s = task.edge(e).to;
        }
        way
    }

    /// Reads its way off the task for `duration_ns`, from where it locates itself.
    fn read_task(&mut self, task: &TaskGraph, duration_ns: u64, source: Source) {
        let read_ms = (self.params.read_ms * self.practised()).max(50.0);
        let n = (duration_ns as f64 * 1e-6 / read_ms + person::uniform(&mut *self.rng)).floor()
            as usize;
        let n = n.max(1);
        // It finds its last button in the graph: the most probable real cue.
        let (cue, _) =
            self.cues[..LOST]
                .iter()
                .copied()
                .enumerate()
                .fold(
                    (START, 0.0),
                    |best, (c, b)| if b > best.1 { (c, b) } else { best },
                );
        let from = if cue == START || self.cues[cue] <= 0.0 {
            Some(task.start())
        } else {
            let all: Vec<StateId> = task
                .edges()
                .iter()
                .filter(|e| cue_of(e.colour, e.actor) == cue && e.to != task.goal())
                .map(|e| e.to)
                .collect();
            // The cue before helps it find the right one of several.
            let fits: Vec<StateId> = match self.context[cue] {
                Some(ctx) => all
                    .iter()
                    .copied()
                    .filter(|&s| {
                        task.incoming(s).iter().any(|&f| {
                            let e = task.edge(f);
                            cue_of(e.colour, e.actor) == cue
                                && (if ctx == START {
                                    e.from == task.start()
                                } else {
                                    task.incoming(e.from).iter().any(|&g| {
                                        cue_of(task.edge(g).colour, task.edge(g).actor) == ctx
                                    })
                                })
                        })
                    })
                    .collect(),
                None => Vec::new(),
            };
            let into = if fits.is_empty() { all } else { fits };
            if into.is_empty() {
                None
            } else {
                Some(into[self.rng.random_range(0..into.len())])
            }
        };
        let (from, mut cue) = match from {
            Some(s) => (s, cue),
            None => (task.start(), START),
        };
        let mut context = if cue == START {
            None
        } else {
            self.context[cue]
        };
        let way = self.plan(task, from);
        for &e in way.iter().take(n) {
            let edge = *task.edge(e);
            if person::uniform(&mut *self.rng) < self.params.encode_p {
                self.write(Link {
                    cue,
                    colour: edge.colour,
                    actor: edge.actor,
                    strength: 1.0,
                    branch: task.outgoing(edge.from).len() > 1,
                    source,
                    context,
                });
            }
            context = Some(cue);
            cue = cue_of(edge.colour, edge.actor);
        }
        self.way = way;
    }

    /// The state display (or an intervention showing it): where it is and what comes next.
    fn read_state(&mut self, task: &TaskGraph, state: StateId) {
        let cue = match self.last_edge {
            Some(e) if task.edge(e).to == state => cue_of(task.edge(e).colour, task.edge(e).actor),
            _ => START,
        };
        // What came before the shown state it knows only if it was there already.
        let kept = if mode_cue(&self.cues) == Some(cue) {
            self.context[cue]
        } else {
            None
        };
        self.cues = one_hot(cue);
        self.context = [None; N_CUES];
        self.context[cue] = kept;
        if let Some(e) = self.last_edge
            && task.edge(e).to == state
            && task.edge(e).actor == Actor::Robot
        {
            self.learn_trust(task, e);
        }
        if state == task.goal() {
            return;
        }
        let next = match self.way.iter().position(|&e| task.edge(e).from == state) {
            Some(k) => {
                self.way.drain(..k);
                self.way[0]
            }
            None => {
                self.way = self.plan(task, state);
                match self.way.first() {
                    Some(&e) => e,
                    None => return,
                }
            }
        };
        let edge = *task.edge(next);
        self.write(Link {
            cue,
            colour: edge.colour,
            actor: edge.actor,
            strength: self.params.state_strength,
            branch: task.outgoing(state).len() > 1,
            source: Source::State,
            context: kept,
        });
    }

    /// It saw which way the robot went at the branch `edge` leaves: trust follows.
    fn learn_trust(&mut self, task: &TaskGraph, edge: EdgeId) {
        let from = task.edge(edge).from;
        if task.outgoing(from).len() < 2 || self.branches_seen.contains(&from) {
            return;
        }
        if !self.way.iter().any(|&e| task.edge(e).from == from) {
            return;
        }
        self.branches_seen.push(from);
        let followed = if self.way.contains(&edge) { 1.0 } else { 0.0 };
        self.trust += self.params.trust_rate * (followed - self.trust);
        self.trust = self.trust.clamp(0.01, 0.99);
    }

    /// It saw the robot's target on the display.
    fn saw_target(&mut self, task: &TaskGraph, view: &WorldView) {
        self.seen_target = view.robot_target;
        if let Some(target) = view.robot_target
            && let Some(e) = task.transition(view.state, Actor::Robot, target)
        {
            self.learn_trust(task, e);
        }
    }

    /// The robot's sound: where it now thinks it is.
    fn heard_robot(&mut self) {
        if let Some(c) = self.seen_target.take() {
            let before = mode_cue(&self.cues);
            let cue = cue_of(c, Actor::Robot);
            self.cues = one_hot(cue);
            self.context = [None; N_CUES];
            self.context[cue] = before;
            return;
        }
        let mut next = [0.0; N_CUES];
        // For each cue it may now be at, the cue that sent it the most belief.
        let mut from: [(Option<usize>, f64); N_CUES] = [(None, 0.0); N_CUES];
        let on_way = |c: Colour, task: &Option<Arc<TaskGraph>>, way: &[EdgeId]| {
            task.as_ref().is_some_and(|t| {
                way.iter()
                    .any(|&e| t.edge(e).actor == Actor::Robot && t.edge(e).colour == c)
            })
        };
        for (cue, &b) in self.cues.iter().enumerate() {
            if b <= 0.0 {
                continue;
            }
            if cue == LOST {
                next[LOST] += 0.5 * b;
                continue;
            }
            let robot: Vec<&Link> = self
                .links_of(cue)
                .filter(|l| l.actor == Actor::Robot)
                .collect();
            if robot.is_empty() {
                // It did not expect the robot here: less likely where it thought it pressed.
                let own = self.links_of(cue).any(|l| l.actor == Actor::Human);
                next[LOST] += b * if own { 0.1 } else { 0.5 };
                continue;
            }
            // Its model of the robot: at a branch it noticed, the robot goes its way with
            // its trust; the rest goes to the other links it knows of that cue and to a way
            // it does not know (lost). Elsewhere the robot does what its links say.
            let branch = robot.iter().any(|l| l.branch);
            let planned: Vec<bool> = robot
                .iter()
                .map(|l| on_way(l.colour, &self.task, &self.way))
                .collect();
            let mut w: Vec<(usize, f64)> = Vec::with_capacity(robot.len() + 1);
            if branch && planned.iter().any(|&x| x) {
                let s_way: f64 = robot
                    .iter()
                    .zip(&planned)
                    .filter(|(_, on)| **on)
                    .map(|(l, _)| l.strength)
                    .sum();
                let s_off: f64 = robot
                    .iter()
                    .zip(&planned)
                    .filter(|(_, on)| !**on)
                    .map(|(l, _)| l.strength)
                    .sum::<f64>()
                    + 1.0;
                for (l, &on) in robot.iter().zip(&planned) {
                    let x = if on {
                        self.trust * l.strength / s_way
                    } else {
                        (1.0 - self.trust) * l.strength / s_off
                    };
                    w.push((cue_of(l.colour, Actor::Robot), x));
                }
                w.push((LOST, (1.0 - self.trust) / s_off));
            } else {
                for l in &robot {
                    w.push((cue_of(l.colour, Actor::Robot), l.strength));
                }
                w.push((LOST, if branch { 1.0 } else { 0.05 }));
            }
            let z: f64 = w.iter().map(|x| x.1).sum();
            for (c, x) in w {
                next[c] += b * x / z;
                if b * x / z > from[c].1 {
                    from[c] = (Some(cue), b * x / z);
                }
            }
        }
        self.cues = normalised(next);
        for (ctx, f) in self.context.iter_mut().zip(from) {
            *ctx = f.0;
        }
    }

    fn forget_cue(&mut self, cue: usize) {
        let moved = self.cues[cue] * 0.7;
        self.cues[cue] -= moved;
        self.cues[LOST] += 0.5 * moved;
        self.cues = normalised(self.cues);
    }
}

/// Its most probable real cue, if it has one.
fn mode_cue(cues: &[f64; N_CUES]) -> Option<usize> {
    cues[..LOST]
        .iter()
        .copied()
        .enumerate()
        .filter(|&(_, b)| b > 0.0)
        .fold(None, |m: Option<(usize, f64)>, (c, b)| match m {
            Some((_, mb)) if mb >= b => m,
            _ => Some((c, b)),
        })
        .map(|(c, _)| c)
}

fn one_hot(cue: usize) -> [f64; N_CUES] {
    let mut c = [0.0; N_CUES];
    c[cue] = 1.0;
    c
}

fn normalised(mut c: [f64; N_CUES]) -> [f64; N_CUES] {
    let total: f64 = c.iter().sum();
    if total > 0.0 && total.is_finite() {
        for x in c.iter_mut() {
            *x /= total;
        }
        c
    } else {
        one_hot(LOST)
    }
}

impl Person for Associative {
    fn begin_episode(&mut self, task: &TaskGraph) {
        self.task = Some(Arc::new(task.clone()));
        // Colour-cued links may linger into the new task; the start is new.
        for s in self.slots.iter_mut() {
            let keep = match s {
                Some(l) if l.cue != START => {
                    l.strength *= 0.3;
                    l.source = Source::Learnt;
                    person::uniform(&mut *self.rng) < self.params.carry_p
                }
                _ => false,
            };
            if !keep {
                *s = None;
            }
        }
        self.cues = one_hot(START);
        self.context = [None; N_CUES];
        self.way.clear();
        self.last_edge = None;
        self.last_pressed = None;
        self.seen_target = None;
        self.branches_seen.clear();
        self.caution *= 0.5;
        self.display = None;
        self.pending = None;
        self.credit = [0.0; 2];
    }

    fn end_episode(&mut self, _task: &TaskGraph, _mistakes: u32) {
        self.episodes += 1;
        let total = self.credit[0] + self.credit[1];
        if total > 0.0 {
            let share = self.credit[0] / total;
            self.task_pref += self.params.pref_rate * (share - self.task_pref);
            self.task_pref = self.task_pref.clamp(0.02, 0.98);
        }
    }

    fn perceive(&mut self, task: &TaskGraph, view: &WorldView, t_ns: u64, event: &Event) {
        match *event {
            Event::PreviewStart => self.preview_since_ns = t_ns,
            Event::PreviewEnd => {
                self.running_since_ns = t_ns;
                self.turn_since_ns = t_ns;
                let d = t_ns.saturating_sub(self.preview_since_ns);
                self.read_task(task, d, Source::Preview);
            }
            Event::GatherStart { .. } => {}
            Event::GatherDisplay { kind } => {
                self.display = Some((kind, t_ns));
                match kind {
                    GatherKind::State => self.read_state(task, view.state),
                    GatherKind::Robot => self.saw_target(task, view),
                    GatherKind::Task => {}
                }
            }
            Event::Shown { kind } => match kind {
                GatherKind::State => self.read_state(task, view.state),
                GatherKind::Robot => self.saw_target(task, view),
                GatherKind::Task => {
                    let d = (self.params.want_links * self.params.read_ms * 1e6) as u64;
                    self.read_task(task, d, Source::Task);
                }
            },
            Event::GatherEnd { kind } => {
                if let Some((GatherKind::Task, since)) = self.display
                    && kind == GatherKind::Task
                {
                    self.read_task(task, t_ns.saturating_sub(since), Source::Task);
                }
                self.display = None;
            }
            Event::RobotMotionStart { .. } => {
                if view.showing(GatherKind::Robot) {
                    self.saw_target(task, view);
                }
            }
            Event::RobotPress { .. } => self.heard_robot(),
            Event::Transition { edge, actor, .. } => {
                self.last_edge = Some(edge);
                self.turn_since_ns = t_ns;
                if actor == Actor::Human {
                    let colour = task.edge(edge).colour;
                    let before = self.cues;
                    let before_ctx = self.context;
                    let new = cue_of(colour, Actor::Human);
                    self.cues = one_hot(new);
                    self.context = [None; N_CUES];
                    self.context[new] = match self.pending {
                        Some(Cause::Recalled { cue, .. }) => Some(cue),
                        _ => mode_cue(&before),
                    };
                    self.caution *= self.params.relax;
                    match self.pending.take() {
                        Some(Cause::Recalled { cue, colour: c }) => {
                            let gain = self.params.gain;
                            let mut source = None;
                            if let Some(l) =
                                self.slots.iter_mut().flatten().find(|l| {
                                    l.cue == cue && l.colour == c && l.actor == Actor::Human
                                })
                            {
                                l.strength += gain;
                                source = Some(l.source);
                            }
                            match source {
                                Some(Source::Task) => self.credit[0] += 1.0,
                                Some(Source::State) => self.credit[1] += 1.0,
                                _ => {}
                            }
                        }
                        _ => {
                            // A press that worked without a link: it learns one from its
                            // most probable cue.
                            let (cue, b) = before[..LOST]
                                .iter()
                                .copied()
                                .enumerate()
                                .fold((START, 0.0), |m, (c, b)| if b > m.1 { (c, b) } else { m });
                            if b > 0.0 && person::uniform(&mut *self.rng) < self.params.encode_p {
                                self.write(Link {
                                    cue,
                                    colour,
                                    actor: Actor::Human,
                                    strength: 1.0,
                                    branch: false,
                                    source: Source::Learnt,
                                    context: before_ctx[cue],
                                });
                            }
                        }
                    }
                }
            }
            Event::Mistake { .. } => {
                self.caution = (self.caution + self.params.caution_step).min(5.0);
                if let Some(Cause::Recalled { cue, colour }) = self.pending.take() {
                    let unlearn = self.params.unlearn;
                    for s in self.slots.iter_mut() {
                        if let Some(l) = s
                            && l.cue == cue
                            && l.colour == colour
                            && l.actor == Actor::Human
                        {
                            l.strength *= unlearn;
                            if l.strength < 0.1 {
                                *s = None;
                            }
                        }
                    }
                    self.forget_cue(cue);
                }
            }
            Event::HumanPress { .. } => {}
            Event::EpisodeEnd { .. } | Event::Aborted { .. } => {
                self.display = None;
                self.pending = None;
            }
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

    /// An action draws its cause from the policy's parts (which link it pressed from, a
    /// guess, an early press, a lapse), to learn from the outcome; a wait changes nothing, so
    /// a wait marked from outside (the ideal observer's, after every event) is harmless: its
    /// patience and its threshold run on the clock, not on decisions.
    fn commit(&mut self, task: &TaskGraph, t_ns: u64, chosen: Option<HumanAction>) {
        let Some(action) = chosen else {
            return;
        };
        let atoms: Vec<Atom> = self
            .atoms(task, t_ns)
            .into_iter()
            .filter(|a| a.action == chosen && a.p > 0.0)
            .collect();
        let total: f64 = atoms.iter().map(|a| a.p).sum();
        let u = person::uniform(&mut *self.rng) * total;
        let mut acc = 0.0;
        let cause = atoms
            .iter()
            .find(|a| {
                acc += a.p;
                u < acc
            })
            .or(atoms.last())
            .map_or(Cause::Lapse, |a| a.cause);
        if let HumanAction::Press(c) = action {
            self.last_pressed = Some(c);
            self.pending = Some(cause);
        }
    }

    fn uniform(&mut self) -> f64 {
        person::uniform(&mut *self.rng)
    }

    fn delay_ns(&mut self, delay: Delay) -> u64 {
        let p = &self.params;
        let practised = self.practised();
        let weibull = |scale: f64, shape: f64, rng: &mut ChaCha8Rng| -> f64 {
            Weibull::new(scale.max(1.0), shape.max(0.2)).map_or(scale, |w| w.sample(rng))
        };
        let ms = match delay {
            Delay::Act | Delay::Reaction => {
                let fast = self.confidence().clamp(0.05, 0.95);
                let body = if person::uniform(&mut *self.timing) < fast {
                    weibull(p.fast_ms * practised, p.fast_shape, &mut self.timing)
                } else {
                    weibull(p.slow_ms * practised, p.slow_shape, &mut self.timing)
                };
                let extra = if delay == Delay::Reaction {
                    p.reaction_ms
                } else {
                    0.0
                };
                p.t0_ms * practised + body + extra
            }
            Delay::Read(GatherKind::Task) => {
                weibull(p.want_links * p.read_ms * practised, 2.5, &mut self.timing)
            }
            Delay::Read(GatherKind::State) => weibull(p.read_state_ms, 2.5, &mut self.timing),
            Delay::Read(GatherKind::Robot) => weibull(p.read_robot_ms, 2.0, &mut self.timing),
            Delay::Recheck => return person::recheck_ns(&mut self.timing, p.recheck_ms),
        };
        (ms.clamp(50.0, 30_000.0) * 1e6) as u64
    }

    fn snapshot(&self, _t_ns: u64) -> BeliefSnapshot {
        let Some(task) = self.task.as_deref() else {
            return BeliefSnapshot {
                states: vec![(StateId(0), 1.0)],
                mu_s: StateId(0),
                alpha_s: 1.0,
                path: Vec::new(),
                memory: Vec::new(),
                robot_target: self.seen_target,
            };
        };
        let n = task.n_states();
        let mut mass = vec![0.0; n];
        let spread_all = |mass: &mut Vec<f64>, b: f64| {
            let open: Vec<usize> = (0..n).filter(|&s| s != task.goal().index()).collect();
            for &s in &open {
                mass[s] += b / open.len().max(1) as f64;
            }
        };
        for (cue, &b) in self.cues.iter().enumerate() {
            if b <= 0.0 {
                continue;
            }
            if cue == START {
                mass[task.start().index()] += b;
                continue;
            }
            let into: Vec<usize> = if cue == LOST {
                Vec::new()
            } else {
                let mut v: Vec<usize> = task
                    .edges()
                    .iter()
                    .filter(|e| cue_of(e.colour, e.actor) == cue)
                    .map(|e| e.to.index())
                    .collect();
                v.sort_unstable();
                v.dedup();
                v
            };
            if into.is_empty() {
                spread_all(&mut mass, b);
            } else {
                for &s in &into {
                    mass[s] += b / into.len() as f64;
                }
            }
        }
        let total: f64 = mass.iter().sum();
        let states: Vec<(StateId, f64)> = mass
            .iter()
            .enumerate()
            .filter(|&(_, &m)| m > 0.0)
            .map(|(s, &m)| (StateId(s as u16), m / total))
            .collect();
        let (mu_s, alpha_s) = states
            .iter()
            .copied()
            .fold((task.start(), 0.0), |m, x| if x.1 > m.1 { x } else { m });
        let path = match self.way.iter().position(|&e| task.edge(e).from == mu_s) {
            Some(k) => self.way[k..].to_vec(),
            None => self.way.clone(),
        };
        let noise = self.params.noise.max(1e-6);
        let mut memory = Vec::new();
        for l in self.slots.iter().flatten() {
            let z: f64 = self.links_of(l.cue).map(|x| self.weight(x)).sum::<f64>() + noise;
            let conf = self.weight(l) / z;
            for (i, e) in task.edges().iter().enumerate() {
                if e.colour != l.colour || e.actor != l.actor {
                    continue;
                }
                let cued = if l.cue == START {
                    e.from == task.start()
                } else {
                    task.incoming(e.from)
                        .iter()
                        .any(|&f| cue_of(task.edge(f).colour, task.edge(f).actor) == l.cue)
                };
                if cued {
                    memory.push((EdgeId(i as u16), l.colour, conf));
                }
            }
        }
        BeliefSnapshot {
            states,
            mu_s,
            alpha_s,
            path,
            memory,
            robot_target: self.seen_target,
        }
    }

    fn reseed(&mut self, seed: u64) {
        *self.rng = ChaCha8Rng::seed_from_u64(seed);
        *self.timing = ChaCha8Rng::seed_from_u64(seed ^ TIMING_SALT);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::{PopulationModel, SessionConfig, population};

    const MS: u64 = 1_000_000;

    use crate::task::fixtures::{five_presses as chain, task};

    /// The robot branches first (red -> 1, green -> 2), then the human presses yellow from 1
    /// or orange from 2 into the goal.
    fn robot_branch() -> TaskGraph {
        task(
            &[
                (0, 1, Actor::Robot, Colour::Red),
                (0, 2, Actor::Robot, Colour::Green),
                (1, 3, Actor::Human, Colour::Yellow),
                (2, 3, Actor::Human, Colour::Orange),
            ],
            4,
        )
    }

    fn feed(p: &mut Associative, task: &TaskGraph, view: &mut WorldView, t_ns: u64, e: Event) {
        view.apply(&e);
        p.perceive(task, view, t_ns, &e);
    }

    fn after_preview(
        params: LinkParams,
        task: &TaskGraph,
        preview_ms: u64,
        seed: u64,
    ) -> (Associative, WorldView) {
        let mut p = Associative::new(params, seed);
        let mut view = WorldView::new(task);
        p.begin_episode(task);
        feed(&mut p, task, &mut view, 0, Event::PreviewStart);
        feed(&mut p, task, &mut view, preview_ms * MS, Event::PreviewEnd);
        (p, view)
    }

    fn link(cue: usize, colour: Colour) -> Link {
        Link {
            cue,
            colour,
            actor: Actor::Human,
            strength: 1.0,
            branch: false,
            source: Source::Task,
            context: None,
        }
    }

    fn p_gather(policy: &ActionPolicy) -> f64 {
        GatherKind::ALL
            .iter()
            .map(|&k| policy.joint[HumanAction::Gather(k).index()])
            .sum()
    }

    #[test]
    fn a_full_memory_loses_a_random_link_to_a_new_one_and_a_free_slot_loses_none() {
        let params = LinkParams {
            slots: 4,
            ..LinkParams::linker()
        };
        let old = [Colour::Red, Colour::Orange, Colour::Yellow, Colour::Green];
        let mut lost = [0usize; 4];
        for seed in 0..400 {
            let mut p = Associative::new(params.clone(), seed);
            for (i, &c) in old.iter().enumerate() {
                p.write(link(cue_of(Colour::ALL[i + 4], Actor::Human), c));
            }
            assert_eq!(p.links_held(), 4);
            // The same link again refreshes it: nothing lost.
            p.write(link(cue_of(Colour::LightBlue, Actor::Human), Colour::Red));
            assert_eq!(p.links_held(), 4);
            p.write(link(START, Colour::Brown));
            assert_eq!(p.links_held(), 4, "a new link takes the place of one");
            let held: Vec<Colour> = p.slots.iter().flatten().map(|l| l.colour).collect();
            assert!(held.contains(&Colour::Brown));
            let gone: Vec<usize> = (0..4).filter(|&i| !held.contains(&old[i])).collect();
            assert_eq!(gone.len(), 1);
            lost[gone[0]] += 1;
        }
        // Random replacement: every slot is as likely to go, not the oldest nor the weakest.
        for &n in &lost {
            assert!((60..=140).contains(&n), "{lost:?}");
        }
        // With a free slot nothing is lost.
        let mut p = Associative::new(params, 1);
        p.write(link(START, Colour::Red));
        p.write(link(cue_of(Colour::Red, Actor::Human), Colour::Orange));
        assert_eq!(p.links_held(), 2);
    }

    #[test]
    fn a_cue_with_two_links_confuses_and_strengths_learn_from_outcomes() {
        let t = chain();
        let params = LinkParams {
            noise: 0.01,
            threshold_bits: 1.2,
            ..LinkParams::linker()
        };
        let mut p = Associative::new(params, 3);
        p.begin_episode(&t);
        p.slots.iter_mut().for_each(|s| *s = None);
        p.write(link(START, Colour::Red));
        let one = p.policy(&t, 3_100 * MS);
        let h1 = p.recall().entropy();
        p.write(link(START, Colour::Purple));
        let two = p.policy(&t, 3_100 * MS);
        assert!(p.recall().entropy() > h1 + 0.5);
        let red = HumanAction::Press(Colour::Red).index();
        let purple = HumanAction::Press(Colour::Purple).index();
        assert!(two.joint[red] < one.joint[red], "{one:?} {two:?}");
        assert!(two.joint[purple] > 0.2);
        assert!(
            p_gather(&two) > p_gather(&one),
            "overload raises the entropy: {one:?} {two:?}"
        );
        // A press of purple that buzzes unlearns purple and moves the belief off the cue.
        let mut view = WorldView::new(&t);
        view.running = true;
        p.commit(&t, 3_100 * MS, Some(HumanAction::Press(Colour::Purple)));
        let before = p.cues[START];
        let mistake = Event::Mistake {
            state: StateId(0),
            colour: Colour::Purple,
        };
        if let Some(Cause::Recalled { .. }) = p.pending {
            feed(&mut p, &t, &mut view, 3_200 * MS, mistake);
            let s = p
                .links_of(START)
                .find(|l| l.colour == Colour::Purple)
                .map_or(0.0, |l| l.strength);
            assert!(s < 1.0 && p.cues[START] < before, "{s} {:?}", p.cues);
        }
        assert!(p.caution > 0.0 || p.pending.is_none());
    }

    #[test]
    fn gathering_rises_with_the_uncertainty_of_its_reconstruction() {
        let t = chain();
        let mut p = Associative::new(LinkParams::linker(), 5);
        p.begin_episode(&t);
        p.running_since_ns = 3_000 * MS;
        p.turn_since_ns = 3_000 * MS;
        p.slots.iter_mut().for_each(|s| *s = None);
        // No link at all for a certain cue: it looks, mostly.
        let empty = p.policy(&t, 3_100 * MS);
        // One strong link: it presses, mostly.
        p.write(Link {
            strength: 2.0,
            ..link(START, Colour::Red)
        });
        let sure = p.policy(&t, 3_100 * MS);
        // The cue in doubt between the link's cue and lost.
        p.cues = [0.0; N_CUES];
        p.cues[START] = 0.5;
        p.cues[LOST] = 0.5;
        let doubt = p.policy(&t, 3_100 * MS);
        let (ge, gs, gd) = (p_gather(&empty), p_gather(&sure), p_gather(&doubt));
        assert!(ge > 0.8 && gs < 0.1 && gs < gd && gd < ge, "{ge} {gs} {gd}");
        // In doubt of its cue it turns to the state display; sure of it, to its preference.
        let task_i = HumanAction::Gather(GatherKind::Task).index();
        let state_i = HumanAction::Gather(GatherKind::State).index();
        assert!(doubt.joint[state_i] > doubt.joint[task_i]);
        assert!(
            empty.joint[task_i] > empty.joint[state_i],
            "linker prefers the task"
        );
        // A mistake lowers the threshold: more looks in the same doubt; time raises it.
        p.caution = 2.0;
        let cautious = p.policy(&t, 3_100 * MS);
        assert!(p_gather(&cautious) > gd);
        p.caution = 0.0;
        let late = p.policy(&t, 60_000 * MS);
        assert!(p_gather(&late) < gd, "time pressure: fewer looks");
    }

    #[test]
    fn every_action_has_some_probability_and_the_policy_is_a_distribution() {
        for (t, ms) in [(chain(), 3_000), (robot_branch(), 3_000), (chain(), 200)] {
            for name in ["linker", "confirmer", "truster", "skimmer"] {
                for seed in 0..20 {
                    let (p, _) = after_preview(LinkParams::preset(name).unwrap(), &t, ms, seed);
                    for at in [3_100, 8_000, 20_000, 120_000] {
                        let pol = p.policy(&t, at * MS);
                        let total = pol.joint.iter().sum::<f64>() + pol.p_wait;
                        assert!((total - 1.0).abs() < 1e-9, "{pol:?}");
                        assert!(pol.p_wait < 1.0);
                        let acting = pol.given_acting();
                        assert!((acting.iter().sum::<f64>() - 1.0).abs() < 1e-9);
                        assert!(
                            acting.iter().all(|&x| x > 0.0 && x.is_finite()),
                            "{acting:?}"
                        );
                        // policy changes nothing
                        assert_eq!(p.policy(&t, at * MS), pol);
                    }
                }
            }
        }
    }

    #[test]
    fn the_robot_model_trust_and_watching() {
        let t = robot_branch();
        let watch = HumanAction::Gather(GatherKind::Robot).index();
        let mut seen_any = false;
        for seed in 0..40 {
            let (mut p, mut view) = after_preview(LinkParams::linker(), &t, 3_000, seed);
            if !p.links_of(START).any(|l| l.actor == Actor::Robot) {
                continue;
            }
            seen_any = true;
            let pol = p.policy(&t, 3_500 * MS);
            assert!(
                pol.p_wait > 0.3,
                "at the robot's turn it mostly waits: {pol:?}"
            );
            // A trusting person watches less.
            p.trust = 0.95;
            let trusting = p.policy(&t, 3_500 * MS);
            p.trust = 0.05;
            let doubting = p.policy(&t, 3_500 * MS);
            assert!(trusting.joint[watch] < doubting.joint[watch]);
            // Patience runs out: it checks the state.
            let late = p.policy(&t, 30_000 * MS);
            let state = HumanAction::Gather(GatherKind::State).index();
            assert!(late.joint[state] > doubting.joint[state]);
            // It watches: the robot went the other way from its plan: trust falls.
            p.trust = 0.5;
            let planned = p.way.first().map(|&e| t.edge(e).colour).unwrap();
            let other = if planned == Colour::Red {
                Colour::Green
            } else {
                Colour::Red
            };
            feed(
                &mut p,
                &t,
                &mut view,
                3_300 * MS,
                Event::RobotMotionStart {
                    target: other,
                    duration_ns: 3_000 * MS,
                },
            );
            feed(
                &mut p,
                &t,
                &mut view,
                3_400 * MS,
                Event::GatherStart {
                    kind: GatherKind::Robot,
                },
            );
            feed(
                &mut p,
                &t,
                &mut view,
                3_400 * MS,
                Event::GatherDisplay {
                    kind: GatherKind::Robot,
                },
            );
            assert!(p.trust() < 0.5, "{}", p.trust());
            assert_eq!(p.seen_target, Some(other));
            feed(
                &mut p,
                &t,
                &mut view,
                3_900 * MS,
                Event::GatherEnd {
                    kind: GatherKind::Robot,
                },
            );
            feed(
                &mut p,
                &t,
                &mut view,
                6_300 * MS,
                Event::RobotPress { colour: other },
            );
            assert_eq!(
                p.cues[cue_of(other, Actor::Robot)],
                1.0,
                "it knows what the robot did"
            );
        }
        assert!(seen_any);
        // Unseen, the sound moves its belief by its trust.
        let (mut p, _) = after_preview(LinkParams::truster(), &t, 3_000, 1);
        p.slots.iter_mut().for_each(|s| *s = None);
        p.way = vec![EdgeId(0), EdgeId(2)];
        p.write(Link {
            actor: Actor::Robot,
            branch: true,
            ..link(START, Colour::Red)
        });
        p.trust = 0.9;
        p.heard_robot();
        let trusting = p.cues[cue_of(Colour::Red, Actor::Robot)];
        p.cues = one_hot(START);
        p.trust = 0.2;
        p.heard_robot();
        let doubting = p.cues[cue_of(Colour::Red, Actor::Robot)];
        assert!(
            trusting > doubting && doubting > 0.0,
            "{trusting} {doubting}"
        );
        assert!(p.cues[LOST] > 0.0);
    }

    #[test]
    fn the_same_seed_gives_the_same_person_and_reseed_restarts_its_stream() {
        let t = chain();
        let run = |seed: u64| {
            let (mut p, _) = after_preview(LinkParams::skimmer(), &t, 3_000, seed);
            let mut out = Vec::new();
            for k in 0..20 {
                let d = p.decide(&t, (3_100 + 700 * k) * MS);
                out.push((d.chosen, p.delay_ns(Delay::Act), p.links_held()));
            }
            out
        };
        assert_eq!(run(9), run(9));
        assert_ne!(run(9), run(10));
        let mut a = Associative::new(LinkParams::linker(), 1);
        let mut b = a.clone();
        a.reseed(77);
        b.reseed(77);
        let xs: Vec<f64> = (0..5).map(|_| a.uniform()).collect();
        let ys: Vec<f64> = (0..5).map(|_| b.uniform()).collect();
        assert_eq!(xs, ys);
        a.reseed(77);
        assert_eq!(a.uniform(), xs[0]);
        assert_eq!(
            a.delay_ns(Delay::Recheck),
            b.clone().delay_ns(Delay::Recheck)
        );
    }

    #[test]
    fn timing_mixes_fast_and_slow_responses_by_confidence() {
        let t = chain();
        let mut p = Associative::new(LinkParams::linker(), 2);
        p.begin_episode(&t);
        p.slots.iter_mut().for_each(|s| *s = None);
        let mean = |p: &mut Associative| {
            (0..2000)
                .map(|_| p.delay_ns(Delay::Act) as f64)
                .sum::<f64>()
                / 2000.0
                / 1e6
        };
        let unsure = mean(&mut p);
        p.write(Link {
            strength: 5.0,
            ..link(START, Colour::Red)
        });
        let sure = mean(&mut p);
        assert!(sure < unsure - 300.0, "{sure} {unsure}");
        let mut q = p.clone();
        let xs: Vec<u64> = (0..500).map(|_| q.delay_ns(Delay::Act)).collect();
        assert!(xs.iter().all(|&x| (50 * MS..=30_000 * MS).contains(&x)));
    }

    #[test]
    fn params_round_trip_and_presets_are_named_and_drawn_in_rotation() {
        for name in ["linker", "confirmer", "truster", "skimmer"] {
            let p = LinkParams::preset(name).unwrap();
            assert_eq!(p.style.name(), name);
            let json = serde_json::to_string(&p).unwrap();
            let back: LinkParams = serde_json::from_str(&json).unwrap();
            assert_eq!(back, p);
            let any = crate::people::PersonParams::Associative(p.clone());
            let json = serde_json::to_string(&any).unwrap();
            assert!(json.contains("\"model\":\"associative\""), "{json}");
            let back: crate::people::PersonParams = serde_json::from_str(&json).unwrap();
            assert_eq!(back, any);
            assert_eq!(any.model(), "associative");
            assert_eq!(any.strategy(), name);
        }
        assert!(LinkParams::preset("nobody").is_none());
        let a: Vec<LinkParams> = (0..8)
            .map(|i| LinkParams::drawn(i, 100 + i as u64))
            .collect();
        for (i, p) in a.iter().enumerate() {
            assert_eq!(p.style, LinkParams::drawn(i % 4, 0).style);
            assert_eq!(p, &LinkParams::drawn(i, 100 + i as u64));
            assert_ne!(p, &LinkParams::drawn(i, 1_000 + i as u64));
            assert!((3..=8).contains(&p.slots) && (0.4..=1.0).contains(&p.encode_p));
        }
        assert_eq!(
            PopulationModel::from_name("associative"),
            Some(PopulationModel::Associative)
        );
        assert_eq!(PopulationModel::Associative.name(), "associative");
        let people = population(PopulationModel::Associative, 8, 4);
        assert_eq!(people.len(), 8);
        assert_ne!(people, population(PopulationModel::Associative, 8, 5));
    }

    fn session() -> (
        Vec<crate::experiment::ParticipantSpec>,
        Vec<crate::EpisodeRecord>,
    ) {
        let config = SessionConfig {
            habituation_episodes: 2,
            episodes: 8,
            ..Default::default()
        };
        let people = population(PopulationModel::Associative, 8, 11);
        let episodes = crate::sim::simulate(&people, &config, 11).unwrap();
        (people, episodes)
    }

    #[test]
    fn a_session_completes_with_plausible_mistakes_and_some_looks() {
        let (people, a) = session();
        let (_, b) = session();
        assert_eq!(a, b, "the same seed, the same sessions");
        let mut counts = crate::summary::Counts::default();
        let mut decisions = 0;
        let mut looks = 0;
        for ep in &a {
            assert!(!ep.timed_out, "{} {}", ep.participant, ep.index);
            counts.add(ep);
            for d in ep.events.iter().filter_map(|e| e.decision.as_ref()) {
                decisions += 1;
                assert!((0.0..1.0).contains(&d.p_wait), "{d:?}");
                assert!((d.policy.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{d:?}");
                let chosen = d.chosen.map(|c| d.policy[c.index()]);
                assert!(chosen.is_some_and(|p| p > 0.0), "{d:?}");
                if matches!(d.chosen, Some(HumanAction::Gather(_))) {
                    looks += 1;
                }
            }
        }
        assert_eq!(counts.completed(), people.len() * 10);
        let rate = counts.mistake_rate();
        let gathers = counts.gatherings_per_episode();
        let share = f64::from(looks) / f64::from(decisions);
        eprintln!(
            "mistake rate {rate:.3}, gatherings/episode {gathers:.2} {:?}, task actions/episode {:.2}, look share {share:.2}, mean episode {:.1} s",
            counts.gatherings,
            counts.task_actions_per_episode(),
            counts.mean_episode_s()
        );
        assert!((0.01..0.15).contains(&rate), "{rate}");
        assert!((0.5..8.0).contains(&gathers), "{gathers}");
        assert!((0.1..0.8).contains(&share), "{share}");
        assert!(
            counts.gatherings.iter().all(|&g| g > 0),
            "{:?}",
            counts.gatherings
        );
    }

    #[test]
    fn the_ideal_observer_gives_every_action_a_positive_probability() {
        let (people, episodes) = session();
        let ideal = crate::ideal::IdealConfig {
            particles: 64,
            ..Default::default()
        };
        let mut actions = 0;
        for spec in &people {
            let mut observer = crate::ideal::IdealObserver::new(&spec.params, spec.id, ideal);
            for ep in episodes.iter().filter(|e| e.participant == spec.id) {
                observer.start_episode(&ep.task);
                for e in &ep.events {
                    let action = match e.event {
                        Event::HumanPress { colour } => Some(HumanAction::Press(colour)),
                        Event::GatherStart { kind } => Some(HumanAction::Gather(kind)),
                        _ => None,
                    };
                    if let Some(a) = action {
                        actions += 1;
                        let p = observer.predict_at(e.t_ns)[a.index()];
                        assert!(p > 0.0 && p.is_finite(), "participant {}: {p}", spec.id);
                    }
                    observer.update(e.t_ns, &e.event);
                    assert!(observer.effective_particles() > 0.0);
                }
            }
            assert_eq!(observer.surprises, 0, "participant {}", spec.id);
        }
        assert!(actions > 200, "{actions}");
    }
}

/// Whole populations over whole sessions: slower, run by hand (`--ignored`).
#[cfg(test)]
mod population_checks {
    use super::*;
    use crate::experiment::{PopulationModel, SessionConfig, population};

    #[test]
    #[ignore]
    fn the_ideal_observer_explains_whole_sessions_of_sixteen() {
        for seed in [2u64, 3] {
            let people = population(PopulationModel::Associative, 16, seed);
            let eps = crate::sim::simulate(&people, &SessionConfig::default(), seed).unwrap();
            let cfg = crate::ideal::IdealConfig {
                particles: 128,
                ..Default::default()
            };
            let (mut ll, mut n, mut worst) = (0.0, 0, 1.0f64);
            for spec in &people {
                let mut obs = crate::ideal::IdealObserver::new(&spec.params, spec.id, cfg);
                for ep in eps.iter().filter(|e| e.participant == spec.id) {
                    obs.start_episode(&ep.task);
                    for e in &ep.events {
                        let a = match e.event {
                            Event::HumanPress { colour } => Some(HumanAction::Press(colour)),
                            Event::GatherStart { kind } => Some(HumanAction::Gather(kind)),
                            _ => None,
                        };
                        if let Some(a) = a {
                            let p = obs.predict_at(e.t_ns)[a.index()];
                            assert!(p > 0.0 && p.is_finite());
                            worst = worst.min(p);
                            ll += p.ln();
                            n += 1;
                        }
                        obs.update(e.t_ns, &e.event);
                    }
                }
                assert_eq!(obs.surprises, 0, "seed {seed} participant {}", spec.id);
            }
            eprintln!(
                "seed {seed}: {n} actions, mean likelihood {:.3}, worst {worst:.2e}",
                (ll / n as f64).exp()
            );
        }
    }

    #[test]
    #[ignore]
    fn the_styles_differ_over_whole_sessions() {
        for seed in [2u64, 3] {
            let people = population(PopulationModel::Associative, 16, seed);
            let eps = crate::sim::simulate(&people, &SessionConfig::default(), seed).unwrap();
            let (per, all) = crate::summary::summarise(&eps, |e| !e.habituation);
            for spec in &people {
                let c = &per[&spec.id];
                eprintln!(
                    "seed {seed} p{:2} {:9} mistakes {:.3} gathers/ep {:.2} {:?} actions/ep {:.2} {:.1} s",
                    spec.id,
                    spec.params.strategy(),
                    c.mistake_rate(),
                    c.gatherings_per_episode(),
                    c.gatherings,
                    c.task_actions_per_episode(),
                    c.mean_episode_s()
                );
            }
            eprintln!(
                "seed {seed} all: mistakes {:.3} gathers/ep {:.2} {:?} actions/ep {:.2} timed out {}",
                all.mistake_rate(),
                all.gatherings_per_episode(),
                all.gatherings,
                all.task_actions_per_episode(),
                all.timed_out
            );
        }
    }
}
