//! The adaptive filter: the paper's belief filter, with the person's own parameters inferred
//! online from the habituation episodes on and across the episodes of a session.
//!
//! **Two levels.** Within an episode, hypotheses over what the human believes (its state and
//! certainty, the buttons it learnt with when and how, whether it saw the robot's choice) as
//! in [`PaperFilter`]: the same structure, task displays, state displays, the robot's sound,
//! press outcomes. Across episodes, a posterior over *person-level* parameters — a
//! [`Profile`]: the cost of each gathering kind, the value of planning ahead, of tracking
//! the robot and of certainty while waiting, rationality, lapses, how reliably a display is
//! learnt — kept as weights over a design of profiles that spans
//! the plausible range; and apart from them, exactly, a posterior over the person's
//! [`Memory`] (how many buttons it holds, how long they last, how long a look takes per
//! button) on a small grid, whose every point is weighed by every action. All are updated
//! by every human action (assumed-density filtering: the joint of profile, memory and
//! hypothesis after an action is projected back onto the product of its marginals, the
//! KL-closest product).
//!
//! **Action values** come from the believed task with the person's costs: pressing risks a
//! mistake by what it does not know (its state, the button), each gathering costs the
//! person's price for it and is worth what it reveals — the next button, the buttons ahead on
//! the way, the state, the robot's choice at a branch (value of information), not the paper's
//! hand-written formulas.
//!
//! **People change**: at every episode start the person posterior is tempered towards the
//! prior and a share of the prior is mixed back in, so that it follows a drifting person
//! instead of freezing. **A new person** starts from a population prior (uniform over the
//! design, or fitted to other people: [`AdaptiveFilter::set_prior`], leave-one-participant-out
//! in `aware eval`). **Wrong models degrade gracefully**: a model-free component (per person,
//! the frequency of each kind of action in a few contexts of the stream, with the model's own
//! choice of colour) is mixed in with a weight learnt online, and lapses put a floor under
//! every colour. Beside the profiles, per person: how it picks its way at branches (rules of
//! thumb, for ways planned and ways picked on the spot), how often a press slips onto a
//! neighbouring button, where its presses at random land (anywhere, on its last button again,
//! next to its hand: [`Guesses`]), and how often it looks at the state first thing after the
//! robot's press whatever the model says (a ritual, mixed in before the model-free
//! component).
//!
//! Pure function of the stream: no clock, no randomness; the same events give the same
//! outputs bit for bit. Nothing allocates per update once an episode has begun.

use super::hypothesis::source;
use super::{ActionEvidence, FilterConfig, FilterModel, Hypothesis, PaperFilter, Scene};
use crate::rules::{Event, GatherKind, HumanAction};
use crate::task::{Actor, StateId, TaskGraph};

/// How long a button lasts in each half-life class (s).
pub const HALF_LIVES_S: [f64; 3] = [8.0, 20.0, 60.0];

/// The most profiles the prediction mixes (the heaviest); the others are too light to count.
/// With up to 256 profiles and 2 memories it mixes every profile that is not negligible:
/// the posterior's tail is what gives the unusual actions their probability (at most 12
/// profiles, 24 pairs, predicted worse: log-loss 1.1834 against 1.1703 × the ideal's on the
/// memory-limited population, odd seeds 3–17; 1.2171 against 1.2021 on even seeds 2–16; and
/// 128 profiles of which 32 mixed were worse than 32, where all 128 mixed are better).
const ACTIVE: usize = 256;
/// The most memories it mixes, and the most (profile, memory) pairs.
const ACTIVE_MEMORY: usize = 2;
const PAIRS: usize = 512;

/// The most buttons a hypothesis's feature table holds ahead of the human.
const AHEAD: usize = 8;
/// The most next buttons from one state.
const NEXT: usize = 4;

/// The coordinates of a profile in the unit cube (its memory apart).
pub const DIMS: usize = 12;

/// The looking times per button of the memory grid (s; 0: the time does not limit it).
pub const ENCODE_S: [f64; 4] = [0.0, 0.7, 1.1, 1.6];

/// How much of a button each button learnt after it, at a later look, takes away: beside
/// what time takes, every memory keeps `(1 − INTERFERENCE)^k` of a button after `k` learnt
/// since (what a person learns later overwrites what it held: a state display's buttons harm
/// the plan of the preview). Stop 47, against none: chunked 2–17 −0.037 ± 0.009 of the
/// log-loss ratio to the ideal (14 of 16 seeds better), 18–33 −0.025 ± 0.005 (14 of 16);
/// the memory-limited people, who forget by time alone, +0.001 ± 0.002 and −0.003 ± 0.003,
/// every other population within its noise. 0.05, 0.1 and 0.3 gained less on the chunked; a
/// grid learning it per person ({0, 0.2}, 72 memories) did worse everywhere (chunked −0.013,
/// spatial +0.033, memory-limited +0.006): the memory posterior, spread over twice the
/// memories, settles later.
pub const INTERFERENCE: f64 = 0.2;

/// How a person's memory works, as the filter's model reads it: how many buttons it holds,
/// how long they last, how long a look takes per button. The filter holds a posterior over
/// every memory of [`Memory::grid`] exactly, apart from the profiles: what a person can
/// hold is what decides whether it presses or looks, and a small exact grid settles on it
/// within a few episodes where a design of profiles over every parameter at once does not.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Memory {
    /// Buttons it holds.
    pub n_mem: usize,
    /// Index into [`HALF_LIVES_S`].
    pub half_life: usize,
    /// Looking time per button learnt along the way (s; 0, not limited): [`Profile::encode_s`].
    pub encode_s: f64,
}

impl Default for Memory {
    fn default() -> Self {
        Memory {
            n_mem: 4,
            half_life: 1,
            encode_s: 0.0,
        }
    }
}

impl Memory {
    /// Every memory the filter considers: 3, 4 or 5 buttons × each half-life × each looking
    /// time of [`ENCODE_S`], in an order where neighbours differ in every parameter (the
    /// prediction evaluates the heaviest first, ties in this order).
    pub fn grid() -> Vec<Memory> {
        let mut all = Vec::new();
        for n_mem in 3..=5 {
            for half_life in 0..HALF_LIVES_S.len() {
                for encode_s in ENCODE_S {
                    all.push(Memory {
                        n_mem,
                        half_life,
                        encode_s,
                    });
                }
            }
        }
        let n = all.len() as u64;
        let mut order: Vec<usize> = (0..all.len()).collect();
        // A stride coprime with the size walks the cross product across all of its factors.
        order.sort_by_key(|&i| (i as u64 * 7) % n);
        order.iter().map(|&i| all[i]).collect()
    }
}

/// One person, as the filter's model of the human sees it. Costs and values are in mistakes.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Profile {
    pub cost_task: f64,
    pub cost_state: f64,
    pub cost_robot: f64,
    /// Value of knowing the buttons ahead (all `n_mem` of them unknown: this much).
    pub value_plan: f64,
    /// Value of seeing the robot's choice at a branch it is taking.
    pub value_track: f64,
    /// Value of certainty about the state while the robot acts.
    pub value_state: f64,
    /// Gathering while waiting for the robot costs this share of its price.
    pub wait_factor: f64,
    /// Rationality: choices ∝ exp(beta · value).
    pub beta: f64,
    /// A press is a random colour.
    pub lapse: f64,
    /// Buttons it holds. (This, `half_life` and `encode_s` are the profile's [`Memory`]: the
    /// filter mixes each profile with the memories of their own posterior, [`Profile::with`].)
    pub n_mem: usize,
    /// Index into [`HALF_LIVES_S`].
    pub half_life: usize,
    /// A button on the preview, and one on a task display it asked for, is learnt with this
    /// probability.
    pub learn_preview: f64,
    pub learn_task: f64,
    /// How much a press refreshes the memory of the next button of the path (priming of a
    /// learnt sequence): 0, none; 1, as if just learnt.
    pub chain: f64,
    /// Looking time a display of the task needs per button learnt from it, along the way
    /// (s): a look of 3 s holds three buttons at 1 s each; 0, the time does not limit it.
    pub encode_s: f64,
}

impl Profile {
    /// The profile at a point `u` of the unit cube, with the memory `Memory::default()` (the
    /// filter holds a person's memory apart: [`Memory`]).
    pub fn at(u: &[f64; DIMS]) -> Profile {
        let lin = |x: f64, a: f64, b: f64| a + (b - a) * x;
        let log = |x: f64, a: f64, b: f64| (a.ln() + (b.ln() - a.ln()) * x).exp();
        let m = Memory::default();
        Profile {
            cost_task: lin(u[0], 0.0, 1.2),
            cost_state: lin(u[1], 0.0, 1.2),
            cost_robot: lin(u[2], 0.0, 1.0),
            value_plan: lin(u[3], 0.0, 1.6),
            value_track: lin(u[4], 0.0, 1.6),
            value_state: lin(u[5], 0.0, 1.6),
            wait_factor: lin(u[6], 0.1, 1.0),
            beta: log(u[7], 2.0, 30.0),
            lapse: log(u[8], 0.003, 0.12),
            learn_preview: lin(u[9], 0.3, 1.0),
            learn_task: lin(u[10], 0.5, 1.0),
            chain: u[11],
            n_mem: m.n_mem,
            half_life: m.half_life,
            encode_s: m.encode_s,
        }
    }

    /// This profile with memory `m`.
    pub fn with(self, m: Memory) -> Profile {
        Profile {
            n_mem: m.n_mem,
            half_life: m.half_life,
            encode_s: m.encode_s,
            ..self
        }
    }

    /// Its memory.
    pub fn memory(&self) -> Memory {
        Memory {
            n_mem: self.n_mem,
            half_life: self.half_life,
            encode_s: self.encode_s,
        }
    }

    /// Where the profile lies in the unit cube ([`Profile::at`] inverted; its memory is
    /// not in the cube).
    pub fn coords(&self) -> [f64; DIMS] {
        let lin = |v: f64, a: f64, b: f64| ((v - a) / (b - a)).clamp(0.0, 1.0);
        let log = |v: f64, a: f64, b: f64| {
            ((v.max(1e-12).ln() - a.ln()) / (b.ln() - a.ln())).clamp(0.0, 1.0)
        };
        [
            lin(self.cost_task, 0.0, 1.2),
            lin(self.cost_state, 0.0, 1.2),
            lin(self.cost_robot, 0.0, 1.0),
            lin(self.value_plan, 0.0, 1.6),
            lin(self.value_track, 0.0, 1.6),
            lin(self.value_state, 0.0, 1.6),
            lin(self.wait_factor, 0.1, 1.0),
            log(self.beta, 2.0, 30.0),
            log(self.lapse, 0.003, 0.12),
            lin(self.learn_preview, 0.3, 1.0),
            lin(self.learn_task, 0.5, 1.0),
            self.chain.clamp(0.0, 1.0),
        ]
    }

    /// The design: `n` points of a Halton sequence in the unit cube of the parameters, so
    /// that any region of it is near some profile. The same `n` gives the same design.
    /// (Its first points rise together in the largest primes — i/31, i/37 — so that a small
    /// design ties those parameters; a digit-scrambled sequence was measured and did no
    /// better, within the noise of the evaluation.)
    pub fn design_points(n: usize) -> Vec<[f64; DIMS]> {
        const PRIMES: [u64; DIMS] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37];
        (1..=n as u64)
            .map(|i| {
                let mut u = [0.0; DIMS];
                for (x, &p) in u.iter_mut().zip(PRIMES.iter()) {
                    *x = halton(i + 20, p);
                }
                u
            })
            .collect()
    }

    /// The profiles of [`Profile::design_points`].
    pub fn design(n: usize) -> Vec<Profile> {
        Profile::design_points(n).iter().map(Profile::at).collect()
    }

    fn learnt(&self, tag: u8) -> f64 {
        match source::of(tag) {
            source::PREVIEW => self.learn_preview,
            source::TASK => self.learn_task,
            _ => 1.0,
        }
    }
}

/// A part of what the filter learns of a person, to be fixed on the truth alone
/// ([`AdaptiveFilter::pin_parts`]): the parameters of a [`Profile`] in groups that decide
/// different actions, and the [`Memory`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// What each look costs, and the share of it while the robot acts.
    Costs,
    /// What the plan, tracking the robot and certainty while waiting are worth.
    Values,
    /// How sharply it chooses (β) and how often a press is random (lapse).
    Choice,
    /// How reliably the preview and a task display are learnt, and the priming of a press.
    Learning,
    /// How many buttons it holds, how long they last, how long a look takes a button.
    Memory,
}

impl Part {
    pub const ALL: [Part; 5] = [
        Part::Costs,
        Part::Values,
        Part::Choice,
        Part::Learning,
        Part::Memory,
    ];

    /// Its name (as `aware eval` writes it).
    pub fn name(self) -> &'static str {
        match self {
            Part::Costs => "costs",
            Part::Values => "values",
            Part::Choice => "choice",
            Part::Learning => "learn",
            Part::Memory => "memory",
        }
    }

    /// Its parameters, by their [`Profile`] field names.
    pub fn parameters(self) -> &'static str {
        match self {
            Part::Costs => "cost_task, cost_state, cost_robot, wait_factor",
            Part::Values => "value_plan, value_track, value_state",
            Part::Choice => "beta, lapse",
            Part::Learning => "learn_preview, learn_task, chain",
            Part::Memory => "n_mem, half_life, encode_s",
        }
    }

    /// Its coordinates in the unit cube of [`Profile::at`] (none: the memory is apart).
    fn dims(self) -> &'static [usize] {
        match self {
            Part::Costs => &[0, 1, 2, 6],
            Part::Values => &[3, 4, 5],
            Part::Choice => &[7, 8],
            Part::Learning => &[9, 10, 11],
            Part::Memory => &[],
        }
    }
}

/// The `i`-th element of the van der Corput sequence in base `b`.
fn halton(mut i: u64, b: u64) -> f64 {
    let (mut f, mut r) = (1.0, 0.0);
    while i > 0 {
        f /= b as f64;
        r += f * (i % b) as f64;
        i /= b;
    }
    r
}

/// All settings of the adaptive filter.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptiveConfig {
    /// Profiles in the design of the person posterior.
    pub profiles: usize,
    /// At each episode start the posterior is raised to this power (towards the prior):
    /// 1 freezes what was learnt, 0 forgets it.
    pub tempering: f64,
    /// And this share of the prior is mixed back in.
    pub prior_share: f64,
    /// The model-free component: per person, a bias of each kind of action in contexts of
    /// the stream, learnt online (its learning rate, and how fast a bias fades unused).
    pub habits: bool,
    pub habit_rate: f64,
    pub habit_fade: f64,
    /// Past this many hypotheses, only the heaviest are kept.
    pub max_hypotheses: usize,
    /// The prediction mixes the heaviest profiles that hold all but this share of the person
    /// posterior (at most 256), each with the heaviest memories that hold all but this
    /// share of theirs (at most two); the other profiles take the mixture's likelihood of
    /// each action.
    pub negligible: f64,
    /// Move the profiles towards where the posterior is (resample and jitter, Liu–West)
    /// at an episode start when the effective number of profiles has fallen below this share.
    pub rejuvenate_below: f64,
    /// The shrinkage of the jitter (Liu–West's a: 1 keeps the profiles where they are).
    pub shrinkage: f64,
    /// One more rule of thumb for the way at a branch: the button nearest the person's own
    /// last press on its board (where its hand is), learnt per person like the others from a
    /// small prior (`Choice::NEAREST_SHARE`); off, the filter of stops 39–43.
    pub nearest: bool,
    /// A press at random may land again on the person's last button or next to its hand,
    /// as much as this person's random presses did ([`Guesses`]); off, anywhere (the filter
    /// of stops 37–47).
    pub guesses: bool,
}

impl Default for AdaptiveConfig {
    fn default() -> Self {
        AdaptiveConfig {
            profiles: 32,
            tempering: 0.9,
            prior_share: 0.02,
            habits: true,
            habit_rate: 0.3,
            habit_fade: 0.01,
            max_hypotheses: 96,
            negligible: 0.005,
            rejuvenate_below: 0.5,
            shrinkage: 0.9,
            nearest: true,
            guesses: true,
        }
    }
}

impl AdaptiveConfig {
    /// How many earlier people a new person's prior holds as profiles of their own (their
    /// posterior means) beside the quarter of the design it keeps
    /// ([`AdaptiveFilter::set_population`]).
    pub fn people_held(&self) -> usize {
        let k = self.profiles.max(1);
        k - k / 4
    }

    /// The fewest profiles whose prior holds `people` people ([`AdaptiveConfig::people_held`]).
    pub fn profiles_holding(people: usize) -> usize {
        (people.max(1)..)
            .find(|&k| k - k / 4 >= people)
            .unwrap_or(people)
    }

    /// Checks the ranges; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        if !(1..=1024).contains(&self.profiles) {
            return Err(format!("profiles = {} must lie in 1..=1024", self.profiles));
        }
        for (key, v) in [
            ("tempering", self.tempering),
            ("prior_share", self.prior_share),
            ("habit_rate", self.habit_rate),
            ("habit_fade", self.habit_fade),
            ("negligible", self.negligible),
            ("rejuvenate_below", self.rejuvenate_below),
            ("shrinkage", self.shrinkage),
        ] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(format!("{key} = {v} must lie in [0, 1]"));
            }
        }
        if self.max_hypotheses < 1 {
            return Err("max_hypotheses must be at least 1".into());
        }
        Ok(())
    }

    /// The configuration of the hypothesis structure under the person model.
    fn structure(&self) -> FilterConfig {
        FilterConfig {
            model: FilterModel::Paper,
            n_mem: super::MAX_MEM,
            max_hypotheses: self.max_hypotheses,
            doubt_after_mistake: true,
            narrow_after_mistake: true,
            drop_plan_off_way: true,
            ..FilterConfig::default()
        }
    }
}

/// Whose turn a hypothesis believes it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
enum Turn {
    #[default]
    Human,
    Robot,
    Goal,
}

/// One learnt button as the person model reads it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Item {
    tag: u8,
    /// Its rank among what the hypothesis holds (0: the last learnt).
    rank: u8,
    /// How many of those were learnt after it, at a later look ([`INTERFERENCE`]).
    after: u8,
    /// 2^(−age / half-life) for each half-life class.
    decay: [f64; 3],
    /// How long the display it was learnt from was looked at so far (s; infinite where
    /// the time does not limit it).
    looked_s: f64,
}

impl Item {
    /// How probably profile `p` recalls it, unprimed (the policy reads it through [`Held`]).
    #[cfg(test)]
    fn recall(&self, p: &Profile) -> f64 {
        self.held(p) * self.decay[p.half_life]
    }

    /// How probably `p` recalls it, primed as `primed` (2^(−age / half-life) since the press
    /// that primed it) says: `chain` of the way from its own decay to that.
    fn recall_primed(&self, p: &Profile, primed: &[f64; 3]) -> f64 {
        let c = p.half_life;
        self.held(p) * (self.decay[c] + p.chain * (primed[c] - self.decay[c]))
    }

    /// What of it `p` holds before it fades: 0 beyond its memory or past what the look held,
    /// else the share the look held of it times how probably it was learnt.
    fn held(&self, p: &Profile) -> f64 {
        self.share(&p.memory()) * p.learnt(self.tag)
    }

    /// The share of it memory `m` holds (a profile's [`Item::held`] but for how probably it
    /// was learnt): 0 beyond the memory or past what the look held, and of the rest what the
    /// buttons learnt after it left ([`INTERFERENCE`]). (Where it is 0, so is the product:
    /// the learning probability is positive.)
    fn share(&self, m: &Memory) -> f64 {
        if usize::from(self.rank) >= m.n_mem {
            return 0.0;
        }
        // The look held this many buttons along the way: the next ones were not learnt.
        let held = if m.encode_s > 0.0 {
            self.looked_s / m.encode_s - f64::from(source::position(self.tag))
        } else {
            f64::INFINITY
        };
        if held <= 0.0 {
            return 0.0;
        }
        held.min(1.0) * (1.0 - INTERFERENCE).powi(i32::from(self.after))
    }
}

/// What of a column's learnt buttons one memory holds, and how they fade for it: each
/// button's [`Item::share`] and its decay in the memory's half-life class (for a next button
/// also its decay since the press that primed it). Computed once per column and memory for
/// all the profiles mixed with that memory, so that the policy of a row only multiplies in
/// how probably the profile learnt each button ([`Held::recall`]): the same products, in the
/// same order, as [`Item::recall`] and [`Next::recall`].
#[derive(Debug, Clone, Copy, Default)]
struct Held {
    /// Share, decay and primed decay of each next button (0s where it is not learnt).
    next: [[f64; 3]; NEXT],
    /// Share and decay of each button ahead.
    ahead: [[f64; 2]; AHEAD],
}

impl Held {
    fn of(m: &Memory, f: &Features) -> Held {
        let c = m.half_life;
        let mut held = Held::default();
        for (h, (_, next, _)) in held.next.iter_mut().zip(&f.next[..usize::from(f.n_next)]) {
            if let Some(n) = next {
                *h = [n.item.share(m), n.item.decay[c], n.primed[c]];
            }
        }
        for (h, item) in held
            .ahead
            .iter_mut()
            .zip(&f.ahead[..usize::from(f.n_ahead)])
        {
            *h = [item.share(m), item.decay[c]];
        }
        held
    }

    /// [`Item::recall`] of the `k`-th button ahead, tagged `tag`, for profile `p`.
    fn ahead(&self, k: usize, tag: u8, p: &Profile) -> f64 {
        let [share, decay] = self.ahead[k];
        share * p.learnt(tag) * decay
    }

    /// [`Next::recall`] of the `j`-th next button, tagged `tag`, for profile `p`.
    fn next(&self, j: usize, tag: u8, p: &Profile) -> f64 {
        let [share, decay, primed] = self.next[j];
        share * p.learnt(tag) * (decay + p.chain * (primed - decay))
    }
}

/// A next button as the person model reads it: the learnt button, and its decay since the
/// press that primed it (the next button of the path after a step along it; else its own).
/// Only a next button is ever primed, so only it carries this.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Next {
    item: Item,
    primed: [f64; 3],
}

impl Next {
    fn recall(&self, p: &Profile) -> f64 {
        self.item.recall_primed(p, &self.primed)
    }
}

/// What the person model needs of one hypothesis, computed once per event. Hypotheses
/// that differ only in what the person model does not read have equal features, and the
/// policy is computed once for them all.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Features {
    turn: Turn,
    alpha: f64,
    /// The human edges out of μ_s: colour, the learnt button if it is one, and how probably
    /// this person takes it when it picks on the spot among buttons it knows.
    next: [(u8, Option<Next>, f64); NEXT],
    n_next: u8,
    /// Learnt buttons further ahead.
    ahead: [Item; AHEAD],
    n_ahead: u8,
    /// How many own buttons its way on holds after the next one (the path it chose, else
    /// the fewest there are).
    remaining: u8,
    /// At a robot branch while the arm moves, not seen.
    track: bool,
}

/// What the person model's policy under `f` takes of a profile beside its memory, computed
/// once for all the memories it is mixed with: the exponentials of its choices.
#[derive(Debug, Clone, Copy)]
enum Prepared {
    /// Knowing the next button, and not knowing it.
    Human {
        know: Odds,
        unknown: Odds,
    },
    Robot(Odds),
    /// Nothing depends on the memory.
    Goal([f64; HumanAction::COUNT]),
}

/// The exponentials of the values of a profile's choices that do not depend on the
/// hypothesis (nor on its memory): e^(β·value) of each option, computed once per profile and
/// event for all the hypotheses' features. (The softmax takes them unnormalised: β ≤ 30 and
/// values within a few units keep them far from overflow and underflow.)
#[derive(Debug, Clone, Copy, PartialEq)]
struct Exps {
    /// At the own turn: the task gathering before what the not-knowing adds, the state and
    /// the robot gathering.
    task: f64,
    state: f64,
    robot: f64,
    /// While the robot acts: the press, the task and the state gathering before what the
    /// state's uncertainty is worth, the robot gathering not tracking and tracking.
    wait_press: f64,
    wait_task: f64,
    wait_state: f64,
    wait_robot: f64,
    wait_track: f64,
}

impl Exps {
    fn of(p: &Profile) -> Exps {
        let e = |v: f64| (p.beta * v).exp();
        let w = p.wait_factor;
        Exps {
            task: e(-p.cost_task),
            state: e(-p.cost_state),
            robot: e(-p.cost_robot - 1.0),
            wait_press: e(-1.5),
            wait_task: e(-w * p.cost_task),
            wait_state: e(-w * p.cost_state),
            wait_robot: e(-w * p.cost_robot - 0.3),
            wait_track: e(p.value_track - w * p.cost_robot - 0.3),
        }
    }
}

impl Prepared {
    #[cfg(test)]
    fn new(p: &Profile, f: &Features) -> Prepared {
        Prepared::with(p, &Exps::of(p), f)
    }

    /// Whether [`Prepared::with`] gives the same under features `f` and `g`: it reads whose
    /// turn it is, α (but at the goal) and, while the robot acts, whether it tracks it.
    fn alike(f: &Features, g: &Features) -> bool {
        f.turn == g.turn
            && (f.turn == Turn::Goal
                || (f.alpha.to_bits() == g.alpha.to_bits()
                    && (f.turn != Turn::Robot || f.track == g.track)))
    }

    /// What the policy under `f` takes of profile `p`, whose exponentials are `e`.
    fn with(p: &Profile, e: &Exps, f: &Features) -> Prepared {
        let a = f.alpha;
        match f.turn {
            Turn::Human => {
                // The values: a press −(1 − α) knowing the next button, −(1 − α/9) not
                // (a blind press risks a mistake); a task display its cost and −(1 − α);
                // the state and the robot display their costs (the robot's and 1).
                let unsure = (-p.beta * (1.0 - a)).exp();
                let blind = (-p.beta * (1.0 - a / 9.0)).exp();
                let task = e.task * unsure;
                Prepared::Human {
                    // Knowing it: press, or look further ahead.
                    know: Odds {
                        rest: [unsure, e.state, e.robot],
                        task,
                    },
                    // Not knowing it: a blind press risks a mistake; each display reveals it.
                    unknown: Odds {
                        rest: [blind, e.state, e.robot],
                        task,
                    },
                }
            }
            // Given that it acts while the robot acts: a press −1.5; each display its cost
            // at the wait's share, the state's worth its uncertainty, the robot's its
            // choice at a branch not seen; and the robot display 0.3 more.
            Turn::Robot => Prepared::Robot(Odds {
                rest: [
                    e.wait_press,
                    e.wait_state * (p.beta * p.value_state * (1.0 - a)).exp(),
                    if f.track { e.wait_track } else { e.wait_robot },
                ],
                task: e.wait_task,
            }),
            Turn::Goal => {
                // It thinks it is done: if it acts, it looks.
                let share = crate::stats::softmax(
                    &[
                        -1.5,
                        -p.cost_task - 0.5,
                        -p.cost_state * 0.3,
                        -p.cost_robot - 0.5,
                    ],
                    p.beta,
                );
                let mut out = [0.0; HumanAction::COUNT];
                spread(&mut out, [share[0], share[1], share[2], share[3]], 1.0);
                lapses(&mut out, p.lapse);
                Prepared::Goal(out)
            }
        }
    }
}

/// The person model's policy for profile `p` (with its memory) under `f`, given what
/// [`Prepared::new`] computed for the profile.
#[cfg(test)]
fn policy_with(p: &Profile, prep: &Prepared, f: &Features) -> [f64; HumanAction::COUNT] {
    policy_gaining(p, plan_gain(p), prep, f)
}

/// How much more a display of the task is worth for each of the buttons it could hold ahead
/// it lacks, as a factor of its exponential: e^(β · value_plan / n_mem).
fn plan_gain(p: &Profile) -> f64 {
    (p.beta * p.value_plan / p.n_mem as f64).exp()
}

/// [`policy_with`] given the profile's [`plan_gain`].
fn policy_gaining(
    p: &Profile,
    gain: f64,
    prep: &Prepared,
    f: &Features,
) -> [f64; HumanAction::COUNT] {
    let mut out = [0.0; HumanAction::COUNT];
    policy_into(&mut out, p, gain, prep, f, &Held::of(&p.memory(), f));
    out
}

/// [`policy_gaining`] written into `out` (the table's row, without a copy). Returns how
/// surely it knows the next button, at the own turn (the best recall of one; else 0).
/// `held` is what of `f`'s buttons `p`'s memory holds ([`Held::of`]).
fn policy_into(
    out: &mut [f64; HumanAction::COUNT],
    p: &Profile,
    gain: f64,
    prep: &Prepared,
    f: &Features,
    held: &Held,
) -> f64 {
    if let Prepared::Goal(q) = prep {
        *out = *q;
        return 0.0;
    }
    let mut best = 0.0;
    *out = [0.0; HumanAction::COUNT];
    // How many of the buttons it could hold ahead it does not know, as a distribution: a
    // display of the task is worth more the more of them it lacks.
    let mut counts = [0.0; AHEAD + 1];
    let window = unknown_ahead(p, f, held, &mut counts);
    let counts = &counts[..=window];
    match prep {
        Prepared::Goal(_) => {}
        Prepared::Robot(share) => spread(out, share.by_count(gain, 1.0, counts), 1.0),
        Prepared::Human { know, unknown } => {
            // The button it means to press: the one on the path it chose, else one it knows,
            // picked as it picks paths; and how surely it knows it.
            let next = &f.next[..usize::from(f.n_next)];
            let planned = next
                .iter()
                .filter(|(_, i, _)| i.is_some_and(|i| source::on_path(i.item.tag)))
                .min_by_key(|(_, i, _)| i.map_or(u8::MAX, |i| i.item.rank));
            let mut intend = [0.0; NEXT];
            let recall: [f64; NEXT] = std::array::from_fn(|j| {
                next.get(j)
                    .and_then(|(_, i, _)| *i)
                    .map_or(0.0, |i| held.next(j, i.item.tag, p))
            });
            match planned {
                Some(plan) => {
                    let j = next.iter().position(|x| x.0 == plan.0).unwrap_or(0);
                    intend[j] = recall[j];
                }
                None => {
                    let pref = |j: usize| next[j].2;
                    let known: f64 = (0..next.len()).map(|j| pref(j) * recall[j]).sum();
                    let none: f64 = recall[..next.len()].iter().map(|r| 1.0 - r).product();
                    if known > 0.0 {
                        for j in 0..next.len() {
                            intend[j] = (1.0 - none) * pref(j) * recall[j] / known;
                        }
                    }
                }
            }
            best = recall[..next.len()].iter().copied().fold(0.0, f64::max);
            let r: f64 = intend.iter().sum();
            let know = know.by_count(gain, 1.0, counts);
            // A display of the task also reveals the next button it lacks.
            let unknown = unknown.by_count(gain, gain, counts);
            for (j, (c, _, _)) in next.iter().enumerate() {
                out[usize::from(*c)] += intend[j] * know[0];
            }
            let mixed: [f64; 4] = std::array::from_fn(|k| r * know[k] + (1.0 - r) * unknown[k]);
            // A blind press is a random colour.
            spread(
                out,
                [(1.0 - r) * unknown[0], mixed[1], mixed[2], mixed[3]],
                1.0,
            );
        }
    }
    lapses(out, p.lapse);
    best
}

/// Adds a share of four options to `out`: the press (`press_share` of it as a random colour;
/// the rest is the caller's) and the three gatherings, set.
fn spread(out: &mut [f64; HumanAction::COUNT], share: [f64; 4], press_share: f64) {
    for v in out[..9].iter_mut() {
        *v += press_share * share[0] / 9.0;
    }
    out[9] = share[1];
    out[10] = share[2];
    out[11] = share[3];
}

/// A press is a random colour with probability `lapse`.
fn lapses(out: &mut [f64; HumanAction::COUNT], lapse: f64) {
    for v in out[..9].iter_mut() {
        *v = (1.0 - lapse) * *v + lapse / 9.0;
    }
    for v in out[9..].iter_mut() {
        *v *= 1.0 - lapse;
    }
}

/// The distribution of how many of the own buttons it could hold ahead (its window: the
/// next `n_mem − 1` of its way on) it does not know — each learnt one known with its recall,
/// independently; those it never learnt surely unknown — and the window's size.
fn unknown_ahead(p: &Profile, f: &Features, held: &Held, dist: &mut [f64; AHEAD + 1]) -> usize {
    let window = usize::from(f.remaining)
        .min(p.n_mem.saturating_sub(1))
        .min(AHEAD);
    let learnt = usize::from(f.n_ahead).min(window);
    // Each learnt button moves the counts up by one with its miss, the whole array at once
    // by value: updated in place, each step's wide loads waited on the last step's narrow
    // stores (not forwarded), a quarter of the policy's time. An entry past the last learnt
    // button is 0 and stays 0.
    let mut d = [0.0; AHEAD + 1];
    d[0] = 1.0;
    for (k, item) in f.ahead[..learnt].iter().enumerate() {
        let miss = 1.0 - held.ahead(k, item.tag, p);
        let hit = 1.0 - miss;
        d = std::array::from_fn(|c| {
            if c == 0 {
                d[0] * hit
            } else {
                d[c] * hit + d[c - 1] * miss
            }
        });
    }
    *dist = d;
    // The rest of the window it never learnt: the counts move up by that many (element by
    // element over the fixed array, where `copy_within` called memmove).
    let sure = window - learnt;
    if sure > 0 {
        let learnt_dist = *dist;
        for (c, d) in dist.iter_mut().enumerate() {
            *d = if c < sure || c > window {
                0.0
            } else {
                learnt_dist[c - sure]
            };
        }
    }
    window
}

/// A softmax over four options (press, task, state, robot gathering) whose second, task
/// gathering, gains for every button ahead it lacks: the exponentials of the values, so
/// that the distribution over that number can be averaged over by multiplications.
#[derive(Debug, Clone, Copy)]
struct Odds {
    /// exp(β·(value − max)) of the press, the state and the robot gathering; and of the task
    /// gathering lacking nothing.
    rest: [f64; 3],
    task: f64,
}

impl Odds {
    #[cfg(test)]
    fn new(values: [f64; 4], beta: f64) -> Odds {
        let m = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let e = |v: f64| (beta * (v - m)).exp();
        Odds {
            rest: [e(values[0]), e(values[2]), e(values[3])],
            task: e(values[1]),
        }
    }

    /// The softmax averaged over the distribution `counts` of how many buttons ahead it
    /// lacks, the task gathering's exponential multiplied by `gain` for each of them (e^(β ·
    /// the value of one)) and by `extra` once.
    fn by_count(&self, gain: f64, extra: f64, counts: &[f64]) -> [f64; 4] {
        let z_rest = self.rest[0] + self.rest[1] + self.rest[2];
        let mut task = self.task * extra;
        let mut out = [0.0; 4];
        for &pc in counts {
            if pc > 0.0 {
                let z = pc / (z_rest + task);
                out[0] += z * self.rest[0];
                out[1] += z * task;
                out[2] += z * self.rest[1];
                out[3] += z * self.rest[2];
            }
            task *= gain;
        }
        out
    }
}

/// Presses that land next to the button meant on the board: a motor slip, or a colour
/// recalled as its neighbour's. How often this person does it is learnt online: a Beta
/// posterior fed, at every press, how probably that press was a slip.
#[derive(Debug, Clone, Copy)]
struct Slips {
    /// The board neighbours (up, down, left, right) of each colour.
    near: [[u8; 4]; 9],
    n_near: [u8; 9],
    slips: f64,
    presses: f64,
}

impl Slips {
    /// The prior: half a slip in twenty presses.
    const PRIOR_SLIPS: f64 = 0.5;
    const PRIOR_PRESSES: f64 = 20.0;

    fn new() -> Slips {
        Slips {
            near: [[0; 4]; 9],
            n_near: [0; 9],
            slips: 0.0,
            presses: 0.0,
        }
    }

    /// A new person: what was learnt of the last one goes (the board stays).
    fn forget(&mut self) {
        self.slips = 0.0;
        self.presses = 0.0;
    }

    fn rate(&self) -> f64 {
        (Slips::PRIOR_SLIPS + self.slips) / (Slips::PRIOR_PRESSES + self.presses)
    }

    fn set_board(&mut self, board: &crate::task::BoardLayout) {
        for c in crate::task::Colour::ALL {
            let (near, n) = board.neighbours(c);
            for (slot, x) in self.near[c.index()].iter_mut().zip(&near[..n]) {
                *slot = x.index() as u8;
            }
            self.n_near[c.index()] = n as u8;
        }
    }

    /// What reaches colour `c` from its neighbours when the presses meant are `q`.
    fn arriving(&self, q: &[f64; HumanAction::COUNT], c: usize) -> f64 {
        self.near[c][..usize::from(self.n_near[c])]
            .iter()
            .map(|&n| q[usize::from(n)] / f64::from(self.n_near[usize::from(n)].max(1)))
            .sum()
    }

    /// The probability of action `a` when the presses meant are `q` and a share `s` of
    /// them slips ([`Slips::rate`], computed once by the caller).
    fn at(&self, q: &[f64; HumanAction::COUNT], a: usize, s: f64) -> f64 {
        if a >= 9 {
            return q[a];
        }
        (1.0 - s) * q[a] + s * self.arriving(q, a)
    }

    /// `q` with this person's slips.
    fn apply(&self, q: &[f64; HumanAction::COUNT]) -> [f64; HumanAction::COUNT] {
        let s = self.rate();
        std::array::from_fn(|a| self.at(q, a, s))
    }

    /// A press of colour `c` where `q` was meant: how probably it was a slip.
    fn learn(&mut self, q: &[f64; HumanAction::COUNT], c: usize) {
        let s = self.rate();
        let slip = s * self.arriving(q, c);
        let total = (1.0 - s) * q[c] + slip;
        if total > 0.0 {
            self.slips += slip / total;
        }
        self.presses += 1.0;
    }
}

/// Where a press at random lands — a blind press, a lapse: anywhere on the board (the
/// model's), or again on the button the person pressed last this episode (perseveration),
/// or next to where its hand is (the nearest to reach). How this person spreads its random
/// presses is learnt online: a Dirichlet over the three, fed at every press how probably it
/// was a random press of each. The model's random mass is what every colour has at least
/// (nine times the least colour's probability): the rest is meant.
#[derive(Debug, Clone, Copy)]
struct Guesses {
    /// Random presses of each kind so far (expected): anywhere, the last again, near it.
    counts: [f64; 3],
    /// The colour of its last press this episode.
    last: Option<u8>,
    /// As of the prediction: the random mass, the colours next to the hand, and each
    /// colour's probability with the guesses.
    random: f64,
    near: [u8; 4],
    n_near: u8,
    at: [f64; 9],
}

impl Guesses {
    const KINDS: usize = 3;

    /// The prior: two random presses, most of them anywhere.
    const PRIOR: [f64; 3] = [1.6, 0.2, 0.2];

    /// A new person's start: the random presses of the people before, as many as one of
    /// them made (a person makes a few a session, too few to learn from alone; their sum
    /// would be sure of a population whose people differ). Stop 48, seeds 2–17, the mean
    /// against a start from the prior alone: log-loss ratio to the ideal spatial −0.0023,
    /// memory-limited −0.0004 (half the cost of the guesses to people who guess anywhere),
    /// habitual +0.0009; their sum gave back half of the habitual people's gain (+0.0028).
    fn population(people: &[&PersonPosterior]) -> Guesses {
        let mut g = Guesses::new();
        let ended: Vec<&[f64]> = people
            .iter()
            .map(|p| p.guesses.as_slice())
            .filter(|c| c.len() == Guesses::KINDS)
            .collect();
        let share = 1.0 / ended.len().max(1) as f64;
        for c in ended {
            for (x, v) in g.counts.iter_mut().zip(c) {
                *x += share * v;
            }
        }
        g
    }

    fn new() -> Guesses {
        Guesses {
            counts: [0.0; 3],
            last: None,
            random: 0.0,
            near: [0; 4],
            n_near: 0,
            at: [0.0; 9],
        }
    }

    /// The shares of a random press that go to the last button and next to the hand (none
    /// where there is no such press yet).
    fn rates(&self) -> (f64, f64) {
        let c: [f64; 3] = std::array::from_fn(|k| Guesses::PRIOR[k] + self.counts[k]);
        let total: f64 = c.iter().sum();
        (
            if self.last.is_some() {
                c[1] / total
            } else {
                0.0
            },
            if self.n_near > 0 { c[2] / total } else { 0.0 },
        )
    }

    /// Moves `q`'s random presses (board `board`, the hand at `hand`: the row and column of
    /// the person's last press, this episode or the last) as this person spreads them.
    fn apply(
        &mut self,
        q: &mut [f64; HumanAction::COUNT],
        board: &crate::task::BoardLayout,
        hand: Option<(usize, usize)>,
    ) {
        self.n_near = 0;
        if let Some((r, c)) = hand {
            let (near, n) = board.neighbours(board.buttons[r * 3 + c]);
            for (slot, x) in self.near.iter_mut().zip(&near[..n]) {
                *slot = x.index() as u8;
            }
            self.n_near = n as u8;
        }
        self.random = 9.0 * q[..9].iter().copied().fold(f64::INFINITY, f64::min);
        let (same, near) = self.rates();
        if self.random > 0.0 && same + near > 0.0 {
            let u = self.random;
            for v in q[..9].iter_mut() {
                *v -= (same + near) * u / 9.0;
            }
            if let Some(l) = self.last {
                q[usize::from(l)] += same * u;
            }
            let n = usize::from(self.n_near);
            for &c in &self.near[..n] {
                q[usize::from(c)] += near * u / n as f64;
            }
        }
        self.at.copy_from_slice(&q[..9]);
    }

    /// A press of colour `c`, as predicted by the last [`Guesses::apply`]: how probably it
    /// was a random press of each kind. Then its last press is `c`.
    fn learn(&mut self, c: usize) {
        let p = self.at[c];
        if self.random > 0.0 && p > 0.0 {
            let (same, near) = self.rates();
            let u = self.random / p;
            let n = usize::from(self.n_near);
            self.counts[0] += (1.0 - same - near) * u / 9.0;
            if self.last == Some(c as u8) {
                self.counts[1] += same * u;
            }
            if self.near[..n].contains(&(c as u8)) {
                self.counts[2] += near * u / n as f64;
            }
        }
        self.last = Some(c as u8);
    }
}

/// A ritual: looking at the state display first thing after the robot's press, whatever the
/// person believes (the paper's participants 2–4 did). How often this person does it is
/// learnt online, as slips are: a Beta posterior fed, at every first action of the human's
/// turn after the robot's press, how probably that action was the ritual; between episodes
/// it fades, for a person whose habits change.
#[derive(Debug, Clone, Copy)]
struct Ritual {
    checks: f64,
    chances: f64,
}

impl Ritual {
    /// The prior: half a ritual in five chances.
    const PRIOR_CHECKS: f64 = 0.5;
    const PRIOR_CHANCES: f64 = 5.0;
    /// The state display in [`HumanAction`] order.
    const STATE: usize = 10;

    fn new() -> Ritual {
        Ritual {
            checks: 0.0,
            chances: 0.0,
        }
    }

    fn rate(&self) -> f64 {
        (Ritual::PRIOR_CHECKS + self.checks) / (Ritual::PRIOR_CHANCES + self.chances)
    }

    fn fade(&mut self, keep: f64) {
        self.checks *= keep;
        self.chances *= keep;
    }

    /// The probability of action `a` when the person model gives `q` and the ritual, at
    /// rate `r` (0 out of its moment), comes first.
    fn at(q: f64, a: usize, r: f64) -> f64 {
        (1.0 - r) * q + if a == Ritual::STATE { r } else { 0.0 }
    }

    /// Action `a` at the ritual's moment, where the person model gave it `q`.
    fn learn(&mut self, q: f64, a: usize) {
        let r = self.rate();
        if a == Ritual::STATE {
            let total = r + (1.0 - r) * q;
            if total > 0.0 {
                self.checks += r / total;
            }
        }
        self.chances += 1.0;
    }
}

/// The kinds of action the model-free component tells apart.
const KINDS: usize = 4;
/// Its coarse contexts: whose turn it truly is (3) × just after the robot's press (2); its
/// fine ones also whether the model thinks the human knows its next button (below 0.3, to
/// 0.7, above: 3) × the kind of its last action this episode (none yet, a press, each
/// gathering: 5) × whether it made a mistake this episode (2).
const COARSE: usize = 6;
const FINE: usize = 180;

fn kind_of_index(i: usize) -> usize {
    i.saturating_sub(8)
}

/// The model-free component: what this person tends to do that the model does not explain,
/// as a bias of each kind of action in coarse and fine contexts, multiplying the model's
/// prediction (a log-linear correction, learnt by a gradient step on the log-likelihood of
/// every action; unused biases fade towards none).
///
/// Beside it, for a person the model does not fit at all, plain frequencies: how often this
/// person took each kind of action in each coarse context (the colour of a press by the
/// model), mixed in with a weight that follows how well each part predicts (Bayes, kept
/// between a floor and a ceiling so that neither part is ever shut out or trusted alone).
#[derive(Debug, Clone)]
struct Habits {
    coarse: [[f64; KINDS]; COARSE],
    fine: [[f64; KINDS]; FINE],
    /// Where unused biases fade to: the population's ([`Habits::population`]; none for a
    /// first person).
    home_coarse: [[f64; KINDS]; COARSE],
    home_fine: [[f64; KINDS]; FINE],
    counts: [[f64; KINDS]; COARSE],
    /// Each coarse bias's recent gradients: their running mean and mean square
    /// ([`Habits::step`]).
    trend: [[(f64, f64); KINDS]; COARSE],
    weight: f64,
}

impl Habits {
    const FLOOR: f64 = 0.01;
    const CEILING: f64 = 0.6;
    /// A coarse context's step, as shares of a fine one's: from the first while its recent
    /// gradients scatter around nothing to the second while they agree ([`Habits::step`]).
    const COARSE_STEP: (f64, f64) = (0.25, 0.75);
    /// How much of a coarse bias's running gradients each new one replaces.
    const TREND: f64 = 0.1;

    /// The step of the coarse bias of kind `k` in coarse context `c` for gradient `g`, as a
    /// share of the fine one's. Every action of its turn moves a coarse bias: where the model
    /// is right on average its gradients scatter and a full step only follows the last few
    /// actions; where the model is off for this person they agree and the bias should move.
    /// So the step follows the gradients' signal to noise, |mean| / √(mean square) over about
    /// the last ten (1 for the first). Until stop 38 it was half a fine step always; paired
    /// over 16 logs of each population (seeds 2–17), the log-loss ratio to the ideal moved by
    /// −0.0028 ± 0.0003 (memory-limited) and −0.0013 ± 0.0003 (habitual), the likelihood by
    /// +0.0005 ± 0.0002 and −0.0002 ± 0.0002; on fresh seeds 18–25 by −0.0027 ± 0.0004 and
    /// −0.0011 ± 0.0004, +0.0006 ± 0.0001 and −0.0003 ± 0.0004. A fixed quarter step gave
    /// the memory-limited log-loss more (−0.0066) for the habitual likelihood (−0.0052).
    fn step(&mut self, c: usize, k: usize, g: f64) -> f64 {
        let (m, v) = &mut self.trend[c][k];
        *m += Habits::TREND * (g - *m);
        *v += Habits::TREND * (g * g - *v);
        let agree = if *v > 0.0 {
            (m.abs() / v.sqrt()).min(1.0)
        } else {
            1.0
        };
        let (lo, hi) = Habits::COARSE_STEP;
        lo + (hi - lo) * agree
    }

    fn new() -> Habits {
        Habits {
            coarse: [[0.0; KINDS]; COARSE],
            fine: [[0.0; KINDS]; FINE],
            home_coarse: [[0.0; KINDS]; COARSE],
            home_fine: [[0.0; KINDS]; FINE],
            counts: [[0.5; KINDS]; COARSE],
            trend: [[(0.0, 0.0); KINDS]; COARSE],
            weight: Habits::FLOOR,
        }
    }

    /// The biases, flat: the coarse contexts, then the fine ones, [`KINDS`] each.
    fn biases(&self) -> Vec<f64> {
        self.coarse
            .iter()
            .chain(self.fine.iter())
            .flat_map(|b| b.iter().copied())
            .collect()
    }

    /// A new person's start: the mean of the biases other people ended their sessions with
    /// (those of the right size; none, no biases), which their biases also fade back to.
    /// What the person model gets wrong of everybody in a population is then corrected from
    /// the first action on, and what is this person's own is learnt on top.
    fn population(people: &[&PersonPosterior]) -> Habits {
        let mut h = Habits::new();
        let ended: Vec<&[f64]> = people
            .iter()
            .map(|p| p.habits.as_slice())
            .filter(|b| b.len() == (COARSE + FINE) * KINDS)
            .collect();
        let share = 1.0 / ended.len().max(1) as f64;
        for b in ended {
            let rows = h.home_coarse.iter_mut().chain(h.home_fine.iter_mut());
            for (row, from) in rows.zip(b.chunks_exact(KINDS)) {
                for (x, v) in row.iter_mut().zip(from) {
                    *x += share * v;
                }
            }
        }
        h.coarse = h.home_coarse;
        h.fine = h.home_fine;
        h
    }

    /// The frequencies' prediction in coarse context `c`, the colour of a press by `model`.
    fn frequencies(
        &self,
        model: &[f64; HumanAction::COUNT],
        c: usize,
    ) -> [f64; HumanAction::COUNT] {
        let total: f64 = self.counts[c].iter().sum();
        let press: f64 = model[..9].iter().sum();
        std::array::from_fn(|i| {
            let kind = self.counts[c][kind_of_index(i)] / total;
            if i < 9 {
                kind * if press > 0.0 {
                    model[i] / press
                } else {
                    1.0 / 9.0
                }
            } else {
                kind
            }
        })
    }

    /// The whole model-free component: the biased model mixed with the frequencies.
    fn predict(
        &self,
        model: &[f64; HumanAction::COUNT],
        ctx: (usize, usize),
    ) -> [f64; HumanAction::COUNT] {
        let biased = self.apply(model, ctx);
        let free = self.frequencies(model, ctx.0);
        let w = self.weight;
        std::array::from_fn(|i| (1.0 - w) * biased[i] + w * free[i])
    }

    /// The model's prediction with the biases of context `(coarse, fine)`.
    fn apply(
        &self,
        model: &[f64; HumanAction::COUNT],
        ctx: (usize, usize),
    ) -> [f64; HumanAction::COUNT] {
        let factor: [f64; KINDS] =
            std::array::from_fn(|k| (self.coarse[ctx.0][k] + self.fine[ctx.1][k]).exp());
        let mut out: [f64; HumanAction::COUNT] =
            std::array::from_fn(|i| model[i] * factor[kind_of_index(i)]);
        normalise(&mut out);
        out
    }

    fn learn(
        &mut self,
        model: &[f64; HumanAction::COUNT],
        ctx: (usize, usize),
        a: HumanAction,
        rate: f64,
        fade: f64,
    ) {
        let p = self.apply(model, ctx);
        let free = self.frequencies(model, ctx.0);
        let (pb, pf) = (p[a.index()].max(1e-12), free[a.index()].max(1e-12));
        let w = self.weight;
        self.weight = (w * pf / (w * pf + (1.0 - w) * pb)).clamp(Habits::FLOOR, Habits::CEILING);
        self.counts[ctx.0][kind_of_index(a.index())] += 1.0;
        let mut q = [0.0; KINDS];
        for (i, v) in p.iter().enumerate() {
            q[kind_of_index(i)] += v;
        }
        let actual = kind_of_index(a.index());
        for (k, qk) in q.iter().enumerate() {
            let g = f64::from(u8::from(k == actual)) - qk;
            let step = self.step(ctx.0, k, g);
            let (coarse, home) = (&mut self.coarse[ctx.0][k], self.home_coarse[ctx.0][k]);
            *coarse += step * rate * g - fade * (*coarse - home);
            let (fine, home) = (&mut self.fine[ctx.1][k], self.home_fine[ctx.1][k]);
            *fine += rate * g - fade * (*fine - home);
        }
    }
}

/// A person's posterior as it ended (for the population prior of the next).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PersonPosterior {
    /// Points of the unit cube of the profiles, with their weights.
    pub points: Vec<([f64; DIMS], f64)>,
    /// The weight of each memory of [`Memory::grid`].
    pub memory: Vec<f64>,
    /// The model-free component's biases as they ended (opaque: for
    /// [`AdaptiveFilter::set_population`]; empty, none).
    pub habits: Vec<f64>,
    /// How the person chose its ways, planned and on the spot (opaque, as `habits`).
    pub choice: Vec<f64>,
    /// Where its random presses landed: anywhere, on its last button, next to its hand
    /// (expected counts; empty, none).
    pub guesses: Vec<f64>,
}

impl PersonPosterior {
    /// Whether this could be what a filter of this build ended with (one read from a file may
    /// not be): points in the unit cube with finite weights >= 0 that add up to more than 0, a
    /// weight for each memory of [`Memory::grid`], and the model-free parts empty or whole.
    pub fn check(&self) -> Result<(), String> {
        if self.points.is_empty() {
            return Err("no profiles (points)".into());
        }
        for (i, (u, w)) in self.points.iter().enumerate() {
            if let Some(x) = u.iter().find(|x| !(0.0..=1.0).contains(*x)) {
                return Err(format!("point {i}: coordinate {x} is outside 0..=1"));
            }
            if !w.is_finite() || *w < 0.0 {
                return Err(format!("point {i}: weight {w} is not a finite number >= 0"));
            }
        }
        if self.points.iter().map(|p| p.1).sum::<f64>() <= 0.0 {
            return Err("the points' weights add up to 0".into());
        }
        let m = Memory::grid().len();
        if self.memory.len() != m {
            return Err(format!(
                "memory has {} weights; this build's grid has {m}",
                self.memory.len()
            ));
        }
        if self.memory.iter().any(|w| !w.is_finite() || *w < 0.0) {
            return Err("memory: a weight is not a finite number >= 0".into());
        }
        let habits = (COARSE + FINE) * KINDS;
        if !self.habits.is_empty() && self.habits.len() != habits {
            return Err(format!(
                "habits has {} values; this build's has {habits} (or none)",
                self.habits.len()
            ));
        }
        let choice = 2 * Choice::VARIANTS;
        if !self.choice.is_empty() && self.choice.len() != choice {
            return Err(format!(
                "choice has {} values; this build's has {choice} (or none)",
                self.choice.len()
            ));
        }
        if !self.guesses.is_empty() && self.guesses.len() != Guesses::KINDS {
            return Err(format!(
                "guesses has {} values; this build's has {} (or none)",
                self.guesses.len(),
                Guesses::KINDS
            ));
        }
        if self.guesses.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
            return Err("guesses: a count is not a finite number >= 0".into());
        }
        if self
            .habits
            .iter()
            .chain(&self.choice)
            .any(|x| !x.is_finite())
        {
            return Err("habits or choice: a value is not finite".into());
        }
        Ok(())
    }

    /// The same read from a build before the nearest rule ([`AdaptiveConfig::nearest`]),
    /// whose `choice` lacks its variants: they are given 0, as that build had them.
    pub fn upgraded(mut self) -> PersonPosterior {
        let old = Choice::WITHOUT_NEAREST;
        if self.choice.len() == 2 * old {
            let new = Choice::VARIANTS - old;
            let spot = self.choice.split_off(old);
            self.choice.extend(std::iter::repeat_n(0.0, new));
            self.choice.extend(spot);
            self.choice.extend(std::iter::repeat_n(0.0, new));
        }
        self
    }

    /// Each memory of [`Memory::grid`] with its weight.
    pub fn memories(&self) -> impl Iterator<Item = (Memory, f64)> + '_ {
        Memory::grid().into_iter().zip(self.memory.iter().copied())
    }

    /// The posterior mean of the profiles' points (the centre of the cube if none weigh).
    pub fn mean_point(&self) -> [f64; DIMS] {
        let total: f64 = self.points.iter().map(|x| x.1).sum();
        if !total.is_finite() || total <= 0.0 {
            return [0.5; DIMS];
        }
        let mut mean = [0.0; DIMS];
        for (u, w) in &self.points {
            for (m, x) in mean.iter_mut().zip(u) {
                *m += x * w / total;
            }
        }
        mean
    }
}

/// The adaptive filter. Feed it sessions: [`AdaptiveFilter::start_participant`], then per
/// episode [`AdaptiveFilter::start_episode`] and [`AdaptiveFilter::update`] for its events.
#[derive(Debug, Clone)]
pub struct AdaptiveFilter {
    config: AdaptiveConfig,
    structure: PaperFilter,
    profiles: Vec<Profile>,
    /// Each profile's exponentials (kept with it: [`AdaptiveFilter::profiles_at_points`]).
    exps: Vec<Exps>,
    /// Where each profile lies in the unit cube, and those a new person starts from.
    points: Vec<[f64; DIMS]>,
    start_points: Vec<[f64; DIMS]>,
    /// The stream of the rejuvenation's draws (seeded from how many people and episodes it
    /// has seen: a pure function of the stream).
    people: u64,
    /// The person posterior (sums to 1) and the prior it is tempered towards.
    person: Vec<f64>,
    prior: Vec<f64>,
    /// Apart from it, the posterior over the person's memory (over [`Memory::grid`]), and
    /// its prior.
    memories: Vec<Memory>,
    memory: Vec<f64>,
    memory_prior: Vec<f64>,
    habits: Habits,
    /// What a new person's model-free component starts from: the population's.
    habits_start: Habits,
    guesses_start: Guesses,
    choice_start: Choice,
    spot_start: Choice,
    /// For each state, the states reachable from it (bit sets).
    reach: Vec<Vec<u64>>,
    // Per event: features of each hypothesis; the column of the table each takes (one
    // column per distinct features: hypotheses that differ only in what the person model
    // does not read share one), and the hypothesis whose features each column holds.
    features: Vec<Features>,
    column: Vec<usize>,
    columns: Vec<usize>,
    /// Each column's weight (its hypotheses'), and how surely its features know the next
    /// button (over the rows: the best recall of a next button; 0 but at the own turn).
    column_w: Vec<f64>,
    know_next: Vec<f64>,
    /// The profiles and the memories heavy enough to count now (ascending), each active
    /// profile with each active memory (a row: profile-major), and the person model's
    /// policy of each row under each column's features (a row of columns per row).
    active: Vec<usize>,
    active_memory: Vec<usize>,
    rows: Vec<Profile>,
    /// The weight of each active profile and memory within the active mass, and of each row.
    profile_w: [f64; ACTIVE],
    memory_w: [f64; ACTIVE_MEMORY],
    row_w: Vec<f64>,
    /// Each row's [`plan_gain`] (an exponential per row that only the rows change).
    row_gain: Vec<f64>,
    /// The heaviest profile (every memory's likelihood is taken with it).
    lead: usize,
    /// What the active profiles, memories and rows were last chosen from: the two
    /// posteriors, and how many times the profiles had moved ([`AdaptiveFilter::moved`]).
    /// Only an action's weighing and an episode's or a person's start change them; the
    /// events between choose the same again.
    chosen_from: (Vec<f64>, Vec<f64>, u64),
    /// How many times the profiles have moved (a new person, a rejuvenation, a pin).
    moved: u64,
    /// The choosing's scratch: weights with their indices, sorted ([`heaviest`]).
    order: Vec<(f64, usize)>,
    table: Vec<[f64; HumanAction::COUNT]>,
    /// What each column's buttons are to each active memory (column-major).
    held: Vec<Held>,
    /// For each column, the first column alike in what [`Prepared::with`] reads, and the
    /// profile's prepared policy under each (the table's scratch).
    prepared_at: Vec<usize>,
    prepared: Vec<Prepared>,
    /// The context of the model-free component now (coarse, fine), and the model's own
    /// prediction (before the model-free component).
    context: (usize, usize),
    model: [f64; HumanAction::COUNT],
    /// The model's prediction before slips, and this person's slips.
    intended: [f64; HumanAction::COUNT],
    slips: Slips,
    guesses: Guesses,
    /// This person's ritual, and its rate now (0 out of its moment: the first action of the
    /// human's turn after the robot's press).
    ritual: Ritual,
    ritual_now: f64,
    after_robot: bool,
    /// The kind of the human's last action this episode (0: none yet; 1 a press; 2, 3, 4
    /// a task, state, robot gathering).
    last_kind: u8,
    /// A mistake this episode.
    mistaken: bool,
    /// When the human's last press took it on (for the priming of the next button).
    last_step_ns: Option<u64>,
    /// The looks at the task this episode.
    looks: Looks,
    /// How many episodes of this person it has seen.
    episodes: u32,
    /// How this person chooses the way it plans from a task display, and for each edge of
    /// this episode's task its choice features and how probably it is planned at its branch.
    choice: Choice,
    /// And how it picks on the spot, at a branch it did not plan (from the buttons it knows,
    /// say a state display's), with its probabilities.
    spot: Choice,
    spot_p: Vec<f64>,
    edge_features: Vec<[f64; CHOICE_FEATURES]>,
    /// What the rules of thumb but the nearest make of this task's branches.
    picks: Vec<Picks>,
    /// The same for the ways it plans: a button's nearness from the last own press before
    /// its state where every way there has the same one ([`last_own_presses`]), else from
    /// where the hand is now.
    plan_features: Vec<[f64; CHOICE_FEATURES]>,
    last_own: Vec<Option<crate::task::Colour>>,
    /// Where on its board (row, column) the person's hand is: its own last press, this
    /// episode or the last one (none before its first).
    hand: Option<(usize, usize)>,
    /// The same of the robot's presses (on the robot's board), for the ways the person plans:
    /// where every way into a state agrees on its last press, and its last press this episode.
    last_robot: Vec<Option<crate::task::Colour>>,
    robot_hand: Option<(usize, usize)>,
    choice_p: Vec<f64>,
    /// The same after each colour pressed before on the way ([`choices_after`]), and room
    /// for its features.
    choice_after: Vec<f64>,
    after_x: Vec<[f64; CHOICE_FEATURES]>,
    /// The fewest own presses from each state to the goal, and each state's place in the
    /// topological order.
    presses: Vec<usize>,
    topo: Vec<usize>,
    scratch: Vec<f64>,
    /// Each row's likelihood of the action under each column, and each column's over the
    /// rows (the weighing's).
    liks: Vec<f64>,
    deferred: Deferred,
    /// The refresh after the last event is due ([`AdaptiveFilter::update_belief`]): done by
    /// [`AdaptiveFilter::settle`], else first thing at the next action.
    stale: bool,
}

impl AdaptiveFilter {
    /// An adaptive filter (`config` checked with [`AdaptiveConfig::validate`] by the caller).
    pub fn new(config: AdaptiveConfig) -> AdaptiveFilter {
        let points = Profile::design_points(config.profiles.max(1));
        let profiles: Vec<Profile> = points.iter().map(Profile::at).collect();
        let k = profiles.len();
        let memories = Memory::grid();
        let m = memories.len();
        let structure = PaperFilter::new(config.structure());
        let cap = config.max_hypotheses.max(1) * 4 + 64;
        // The most rows it mixes with this many profiles.
        let pairs = PAIRS.min(k * ACTIVE_MEMORY);
        let scratch = (k + m + pairs) * 2;
        AdaptiveFilter {
            habits: Habits::new(),
            habits_start: Habits::new(),
            guesses_start: Guesses::new(),
            choice_start: Choice::new(config.nearest),
            spot_start: Choice::new(config.nearest),
            person: vec![1.0 / k as f64; k],
            prior: vec![1.0 / k as f64; k],
            memory: vec![1.0 / m as f64; m],
            memory_prior: vec![1.0 / m as f64; m],
            memories,
            exps: profiles.iter().map(Exps::of).collect(),
            profiles,
            start_points: points.clone(),
            points,
            people: 0,
            structure,
            reach: Vec::new(),
            features: Vec::with_capacity(cap),
            column: Vec::with_capacity(cap),
            columns: Vec::with_capacity(cap),
            column_w: Vec::with_capacity(cap),
            know_next: Vec::with_capacity(cap),
            active: Vec::with_capacity(k),
            active_memory: Vec::with_capacity(m),
            rows: Vec::with_capacity(pairs),
            profile_w: [0.0; ACTIVE],
            memory_w: [0.0; ACTIVE_MEMORY],
            row_w: Vec::with_capacity(pairs),
            row_gain: Vec::with_capacity(pairs),
            lead: 0,
            table: Vec::with_capacity(pairs * cap),
            held: Vec::with_capacity(ACTIVE_MEMORY * cap),
            prepared_at: Vec::with_capacity(cap),
            prepared: Vec::with_capacity(cap),
            context: (0, 0),
            model: [0.0; HumanAction::COUNT],
            intended: [0.0; HumanAction::COUNT],
            slips: Slips::new(),
            guesses: Guesses::new(),
            ritual: Ritual::new(),
            ritual_now: 0.0,
            after_robot: false,
            last_kind: 0,
            mistaken: false,
            last_step_ns: None,
            looks: Looks::default(),
            episodes: 0,
            choice: Choice::new(config.nearest),
            spot: Choice::new(config.nearest),
            spot_p: Vec::new(),
            edge_features: Vec::new(),
            picks: Vec::new(),
            plan_features: Vec::new(),
            last_own: Vec::new(),
            hand: None,
            last_robot: Vec::new(),
            robot_hand: None,
            choice_p: Vec::new(),
            choice_after: Vec::new(),
            after_x: Vec::new(),
            presses: Vec::new(),
            topo: Vec::new(),
            scratch: Vec::with_capacity(scratch),
            liks: Vec::with_capacity(pairs * cap),
            deferred: Deferred {
                weights: Vec::with_capacity(cap),
                features: Vec::with_capacity(cap),
                before: Vec::with_capacity(m),
                outside: Vec::with_capacity(m),
                factors: Vec::with_capacity(m),
                ..Deferred::default()
            },
            stale: false,
            chosen_from: (Vec::with_capacity(k), Vec::with_capacity(m), u64::MAX),
            moved: 0,
            order: Vec::with_capacity(k.max(m)),
            config,
        }
    }

    pub fn config(&self) -> &AdaptiveConfig {
        &self.config
    }

    /// The design of person profiles.
    pub fn profiles(&self) -> &[Profile] {
        &self.profiles
    }

    /// The weight of the last profile of the design (diagnostics).
    pub fn last_weight(&self) -> f64 {
        self.person.last().copied().unwrap_or(0.0)
    }

    /// The person posterior over [`AdaptiveFilter::profiles`].
    pub fn posterior(&self) -> &[f64] {
        &self.person
    }

    /// The filter of the belief structure (its hypotheses carry this filter's weights).
    pub fn structure(&self) -> &PaperFilter {
        &self.structure
    }

    /// The population prior over the profiles for the next person (normalised; the uniform
    /// one if `prior` has the wrong length or no mass). A share of the uniform prior is kept
    /// so that no profile is ruled out.
    pub fn set_prior(&mut self, prior: &[f64]) {
        let k = self.profiles.len();
        let total: f64 = prior.iter().sum();
        if prior.len() != k || !(total > 0.0 && total.is_finite()) {
            self.prior = vec![1.0 / k as f64; k];
            return;
        }
        self.prior = prior
            .iter()
            .map(|p| 0.9 * p / total + 0.1 / k as f64)
            .collect();
    }

    /// The person posterior as points of the unit cube with their weights, and the memory
    /// posterior (for a population prior of other people: [`AdaptiveFilter::set_population`]).
    pub fn posterior_points(&self) -> PersonPosterior {
        PersonPosterior {
            points: self
                .points
                .iter()
                .copied()
                .zip(self.person.iter().copied())
                .collect(),
            memory: self.memory.clone(),
            habits: self.habits.biases(),
            choice: self
                .choice
                .weight
                .iter()
                .chain(&self.spot.weight)
                .copied()
                .collect(),
            guesses: self.guesses.counts.to_vec(),
        }
    }

    /// Fixes what the filter learns of the person on `p`: every profile of the design at
    /// it (a new person's too) and the memory posterior on its memory, or the nearest one
    /// of the grid. The rest — the belief, the model-free component, slips, the ritual, how
    /// it chooses ways — is learnt as always. For measuring what is left of the gap to the
    /// ideal observer once the person's parameters are known (`aware eval`'s
    /// `filter_known`): the person model itself. Call it after
    /// [`AdaptiveFilter::set_population`] and [`AdaptiveFilter::start_participant`].
    pub fn pin(&mut self, p: Profile) {
        self.pin_parts(p, &Part::ALL);
    }

    /// [`AdaptiveFilter::pin`] for the `parts` of `p` only: those coordinates of every
    /// profile (a new person's too) at `p`'s, and the memory posterior on `p`'s memory if
    /// [`Part::Memory`] is one; the rest learnt as always (which part's learning costs the
    /// most: `aware eval --known-parts`). The person posterior starts afresh, uniform.
    pub fn pin_parts(&mut self, p: Profile, parts: &[Part]) {
        let u = p.coords();
        for x in self.points.iter_mut().chain(self.start_points.iter_mut()) {
            for d in parts.iter().flat_map(|part| part.dims()) {
                x[*d] = u[*d];
            }
        }
        self.profiles_at_points();
        let k = self.person.len();
        self.person.fill(1.0 / k as f64);
        self.prior.clone_from(&self.person);
        if !parts.contains(&Part::Memory) {
            return;
        }
        let m = p.memory();
        let near = |q: &Memory| {
            let dn = q.n_mem.abs_diff(m.n_mem) as f64;
            let dh = q.half_life.abs_diff(m.half_life) as f64;
            (dn * 100.0 + dh * 10.0 + (q.encode_s - m.encode_s).abs(), *q)
        };
        let best = self
            .memories
            .iter()
            .map(near)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|x| x.1);
        for (w, q) in self.memory_prior.iter_mut().zip(&self.memories) {
            *w = f64::from(u8::from(Some(*q) == best));
        }
        self.memory.clone_from(&self.memory_prior);
    }

    /// The memory posterior over [`Memory::grid`].
    pub fn memory_posterior(&self) -> impl Iterator<Item = (Memory, f64)> + '_ {
        self.memories
            .iter()
            .copied()
            .zip(self.memory.iter().copied())
    }

    /// The population prior a new person starts from: the posteriors of other people (each
    /// person alike) — each person's posterior mean first, then draws from their posteriors
    /// in turn, to the design's size — with a quarter of the design kept so that nobody is
    /// ruled out; and their memories' mean, with a quarter of the uniform prior. Nothing
    /// given: the design alone. More people than the design has room for: the means of
    /// people spread evenly over the whole list (not the first ones: a prior fitted on
    /// several sessions would otherwise leave out the last sessions' people).
    pub fn set_population(&mut self, people: &[PersonPosterior]) {
        use rand::{Rng, SeedableRng};
        let k = self.points.len();
        let design = Profile::design_points(k);
        let m = self.memories.len();
        self.memory_prior = vec![1.0 / m as f64; m];
        let people: Vec<&PersonPosterior> =
            people.iter().filter(|p| !p.points.is_empty()).collect();
        self.habits_start = Habits::population(&people);
        self.guesses_start = Guesses::population(&people);
        let nearest = self.config.nearest;
        self.choice_start = Choice::population(&people, 0, nearest, false);
        self.spot_start = Choice::population(&people, Choice::VARIANTS, nearest, true);
        if people.is_empty() {
            self.start_points = design;
            return;
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x9091);
        let (slots, n) = (self.config.people_held(), people.len());
        let mut points = design[..k - slots].to_vec();
        // A person's best single guess, which a draw from its (tempered, broad) posterior
        // seldom lands near.
        if n <= slots {
            points.extend(people.iter().map(|p| p.mean_point()));
        } else {
            // The middle of each of `slots` equal stretches of the list.
            points.extend((0..slots).map(|i| people[(2 * i + 1) * n / (2 * slots)].mean_point()));
        }
        while points.len() < k {
            let who = &people[points.len() % people.len()].points;
            // One draw from that person's posterior.
            let total: f64 = who.iter().map(|x| x.1).sum();
            let mut u = rng.random::<f64>() * total;
            let mut pick = who[who.len() - 1].0;
            for (p, w) in who.iter() {
                if u < *w {
                    pick = *p;
                    break;
                }
                u -= w;
            }
            points.push(pick);
        }
        self.start_points = points;
        self.prior = vec![1.0 / k as f64; k];
        let share = 0.75 / people.len() as f64;
        for w in self.memory_prior.iter_mut() {
            *w *= 0.25;
        }
        for who in people.iter().filter(|p| p.memory.len() == m) {
            for (w, x) in self.memory_prior.iter_mut().zip(&who.memory) {
                *w += share * x;
            }
        }
        normalise(&mut self.memory_prior);
    }

    /// The profiles at their points, each with its exponentials ([`Exps`]).
    fn profiles_at_points(&mut self) {
        self.moved += 1;
        for ((p, e), u) in self
            .profiles
            .iter_mut()
            .zip(&mut self.exps)
            .zip(&self.points)
        {
            *p = Profile::at(u);
            *e = Exps::of(p);
        }
    }

    /// A new person's session begins: the person posterior starts from the prior.
    pub fn start_participant(&mut self) {
        self.apply_deferred();
        self.points.clone_from(&self.start_points);
        self.profiles_at_points();
        self.people += 1;
        self.person.clone_from(&self.prior);
        self.memory.clone_from(&self.memory_prior);
        self.habits.clone_from(&self.habits_start);
        self.slips.forget();
        self.guesses = self.guesses_start;
        self.ritual = Ritual::new();
        self.hand = None;
        self.episodes = 0;
        self.choice = self.choice_start.clone();
        self.spot = self.spot_start.clone();
    }

    /// Begins an episode of `task`. What was learnt of the person is carried over, tempered.
    pub fn start_episode(&mut self, task: &TaskGraph) {
        self.apply_deferred();
        let ess = 1.0 / self.person.iter().map(|w| w * w).sum::<f64>().max(1e-300);
        if self.episodes > 0 && ess < self.config.rejuvenate_below * self.person.len() as f64 {
            self.rejuvenate();
        } else if self.episodes > 0 {
            temper(&mut self.person, &self.prior, &self.config);
        }
        if self.episodes > 0 {
            temper(&mut self.memory, &self.memory_prior, &self.config);
            self.ritual.fade(self.config.tempering);
        }
        self.episodes += 1;
        self.structure.start_episode(task);
        self.slips.set_board(task.human_board());
        self.guesses.last = None;
        self.reach = reachability(task);
        self.edge_features = choice_features(task);
        self.picks = Choice::picks(task, &self.edge_features);
        // Room for the ways' table of the task displays: no update of the episode allocates.
        self.after_x.clear();
        self.after_x.reserve(task.edges().len());
        self.choice_after.clear();
        self.choice_after.reserve(9 * task.edges().len());
        self.plan_features = self.edge_features.clone();
        self.last_own = last_own_presses(task);
        self.last_robot = last_presses(task, Actor::Robot);
        self.robot_hand = None;
        if self.config.nearest {
            // The hand stays where the last episode's last press left it, on the board's
            // place of that button (the buttons of a new task may lie elsewhere).
            near_hand(
                task,
                (self.hand, &self.last_own),
                (self.robot_hand, &self.last_robot),
                &mut self.edge_features,
                &mut self.plan_features,
            );
        }
        self.presses = task.own_presses();
        self.topo = vec![0; task.n_states()];
        for (i, s) in task.topological_order().iter().enumerate() {
            self.topo[s.index()] = i;
        }
        if self.episodes > 1 {
            self.choice.temper();
            self.spot.temper();
        }
        self.choice_p = vec![1.0; task.edges().len()];
        self.spot_p = vec![1.0; task.edges().len()];
        self.choice
            .probabilities(task, &self.picks, &self.plan_features, &mut self.choice_p);
        self.spot
            .probabilities(task, &self.picks, &self.edge_features, &mut self.spot_p);
        self.structure.set_choice(&self.choice_p);
        self.after_robot = false;
        self.mistaken = false;
        self.last_step_ns = None;
        self.looks.clear();
        self.refresh();
    }

    /// Resample-move (Liu and West): profiles are drawn by their posterior weight and each
    /// is moved a little — shrunk towards the posterior mean and jittered by the posterior
    /// spread — so that the design follows the person instead of staying where it began; a
    /// share of them start afresh from the prior, for a person who changes.
    fn rejuvenate(&mut self) {
        use rand::{Rng, SeedableRng};
        let k = self.person.len();
        let seed = crate::experiment::derive_seed(0xada, 1, self.people, u64::from(self.episodes));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut mean = [0.0; DIMS];
        let mut var = [0.0; DIMS];
        for (u, &w) in self.points.iter().zip(&self.person) {
            for d in 0..DIMS {
                mean[d] += w * u[d];
            }
        }
        for (u, &w) in self.points.iter().zip(&self.person) {
            for d in 0..DIMS {
                var[d] += w * (u[d] - mean[d]).powi(2);
            }
        }
        let same: [bool; DIMS] =
            std::array::from_fn(|d| self.points.iter().all(|u| u[d] == self.points[0][d]));
        let a = self.config.shrinkage;
        let spread = (1.0 - a * a).sqrt();
        let fresh = ((k as f64) * self.config.prior_share).ceil() as usize;
        // Systematic resampling.
        let step = 1.0 / k as f64;
        let mut target = rng.random::<f64>() * step;
        let (mut acc, mut i) = (self.person[0], 0);
        let mut chosen = Vec::with_capacity(k);
        for _ in 0..k {
            while target > acc && i + 1 < k {
                i += 1;
                acc += self.person[i];
            }
            chosen.push(self.points[i]);
            target += step;
        }
        for (j, u) in chosen.iter_mut().enumerate() {
            if j < fresh {
                // Afresh from where people start.
                *u = self.start_points[rng.random_range(0..self.start_points.len())];
                continue;
            }
            for d in 0..DIMS {
                let z: f64 =
                    rand_distr::Distribution::sample(&rand_distr::StandardNormal, &mut rng);
                // Where every profile agrees (a part pinned) it stays exactly there.
                if !same[d] {
                    u[d] = (a * u[d] + (1.0 - a) * mean[d] + spread * var[d].sqrt() * z)
                        .clamp(0.0, 1.0);
                }
            }
        }
        self.points = chosen;
        self.profiles_at_points();
        self.person.fill(step);
    }

    /// Does the weighing of the memories outside the prediction that the last action left
    /// for later ([`Deferred`]), if any: call it when there is time, after the prediction is
    /// out. Whether and when it is called changes no output; what it leaves undone the next
    /// action does first.
    pub fn settle(&mut self) {
        self.fresh();
        let d = &mut self.deferred;
        if !d.pending || d.settled {
            return;
        }
        let Some(lead) = d.lead else {
            return;
        };
        // The likelihoods first, then each as its factor.
        d.factors.clear();
        d.factors.resize(self.memories.len(), 0.0);
        memory_likelihoods(
            &lead,
            &self.memories,
            &d.outside,
            &d.weights,
            &d.features,
            &self.slips,
            (d.action, d.rate, d.ritual),
            &mut d.factors,
        );
        let (mut mass, mut mixed) = (d.mass, d.mixed);
        for &k in &d.outside {
            mass += d.before[k];
            mixed += d.before[k] * d.factors[k];
        }
        let light = mixed / mass.max(1e-300) / d.provisional;
        // The active heavy memories were weighed at the action already (`outside` ascends).
        for (k, f) in d.factors.iter_mut().enumerate() {
            *f = if d.before[k] < d.heavy {
                light
            } else if d.outside.binary_search(&k).is_ok() {
                *f / d.provisional
            } else {
                1.0
            };
        }
        d.settled = true;
    }

    /// Whether [`AdaptiveFilter::settle`] has work to do.
    pub fn unsettled(&self) -> bool {
        self.stale || (self.deferred.pending && !self.deferred.settled)
    }

    /// Does the refresh [`AdaptiveFilter::update_belief`] left, if any.
    fn fresh(&mut self) {
        if self.stale {
            self.refresh();
        }
    }

    /// Applies the deferred weighing to the memory posterior (settling it first).
    fn apply_deferred(&mut self) {
        if !self.deferred.pending {
            return;
        }
        self.settle();
        let d = &mut self.deferred;
        for (w, f) in self.memory.iter_mut().zip(&d.factors) {
            *w *= f;
        }
        normalise_or_uniform(&mut self.memory);
        d.pending = false;
        d.settled = false;
    }

    /// Applies one event of the stream.
    pub fn update(&mut self, t_ns: u64, event: &Event) {
        self.apply(t_ns, event);
        self.refresh();
    }

    /// Applies one event to the belief the hypotheses carry (what
    /// [`PaperFilter::regret_report`] reads of [`AdaptiveFilter::structure`]) and leaves the
    /// rest — the person model's policies under the new belief, which the prediction, the
    /// knowledge and the weighing of the next action read — for [`AdaptiveFilter::settle`],
    /// or the next action, whichever comes first (an event between makes it moot: the
    /// refresh after that one is what counts). Call `settle` before reading those
    /// ([`AdaptiveFilter::predict`], [`AdaptiveFilter::p_knows`] ...). The outputs are those
    /// of [`AdaptiveFilter::update`], bit for bit: the refresh reads only the state the
    /// event left, which nothing changes till then.
    pub fn update_belief(&mut self, t_ns: u64, event: &Event) {
        self.apply(t_ns, event);
        self.stale = true;
    }

    /// Applies one event but the refresh after it.
    fn apply(&mut self, t_ns: u64, event: &Event) {
        let action = match *event {
            Event::HumanPress { colour } => Some(HumanAction::Press(colour)),
            Event::GatherStart { kind } => Some(HumanAction::Gather(kind)),
            _ => None,
        };
        // The refresh the last event left (`update_belief`) is read by an action's weighing
        // and by what the episode's end applies; any other event leaves it to whoever reads
        // it next, which then computes it from the state as it is: nothing a refresh
        // computes depends on the refresh before it.
        if action.is_some() {
            self.fresh();
        }
        if action.is_some() || matches!(event, Event::EpisodeEnd { .. } | Event::Aborted { .. }) {
            self.apply_deferred();
        }
        if let Some(a) = action {
            if self.ritual_now > 0.0 {
                self.ritual
                    .learn(self.model_free_of_ritual(a.index()), a.index());
            }
            self.learn_habit(a);
            if let HumanAction::Press(c) = a {
                let learnt = self.learn_path_choice(c);
                self.hand_on(Actor::Human, c);
                if learnt || self.config.nearest {
                    self.choose_ways();
                }
            }
        }
        if matches!(
            event,
            Event::PreviewEnd
                | Event::GatherDisplay {
                    kind: GatherKind::Task
                }
                | Event::Shown {
                    kind: GatherKind::Task
                }
        ) {
            self.ways_after();
        }
        let mut weigh = Weigh {
            person: &mut self.person,
            memory: &mut self.memory,
            active: &self.active,
            active_memory: &self.active_memory,
            profile_w: &self.profile_w,
            memory_w: &self.memory_w,
            lead: self.profiles[self.lead],
            lead_active: self.active.iter().position(|&j| j == self.lead),
            memories: &self.memories,
            features: &self.features,
            column: &self.column,
            column_w: &mut self.column_w,
            table: &self.table,
            slips: &self.slips,
            ritual: self.ritual_now,
            scratch: &mut self.scratch,
            liks: &mut self.liks,
            deferred: &mut self.deferred,
        };
        self.structure.update_with(t_ns, event, Some(&mut weigh));
        // What the deferred weighing needs of this action's features, before the refresh
        // replaces them (a weighing left by this action: the one before was applied).
        if action.is_some() && self.deferred.pending {
            std::mem::swap(&mut self.features, &mut self.deferred.features);
        }
        // The slips learn from the press after it weighed the hypotheses with the rate the
        // prediction used (`intended` is still the prediction before it).
        if let Some(HumanAction::Press(c)) = action {
            self.slips.learn(&self.intended, c.index());
            self.guesses.learn(c.index());
        }
        // A look at the task shown unasked lasts until the human acts.
        if action.is_some() {
            self.looks.end_unasked(t_ns);
        }
        match event {
            Event::Transition {
                actor: Actor::Robot,
                ..
            } => {
                self.after_robot = true;
                self.last_step_ns = None;
            }
            Event::RobotPress { colour } => {
                self.after_robot = true;
                if self.config.nearest {
                    self.hand_on(Actor::Robot, *colour);
                    self.choose_ways();
                }
            }
            Event::HumanPress { .. } | Event::PreviewStart => {
                self.after_robot = false;
                self.last_kind = u8::from(matches!(event, Event::HumanPress { .. }));
                if matches!(event, Event::PreviewStart) {
                    self.looks.preview_start = Some(t_ns);
                }
            }
            Event::GatherStart { kind } => {
                self.after_robot = false;
                self.last_kind = 1 + HumanAction::Gather(*kind).index() as u8 - 8;
            }
            Event::Mistake { .. } => self.mistaken = true,
            Event::PreviewEnd => {
                // A preview it did not see begin (joined mid-stream): not limited.
                let lasted = self
                    .looks
                    .preview_start
                    .take()
                    .map_or(u64::MAX, |s| t_ns.saturating_sub(s));
                self.looks.push(t_ns, Some(lasted), false);
            }
            Event::GatherDisplay {
                kind: crate::rules::GatherKind::Task,
            } => self.looks.push(t_ns, None, false),
            Event::Shown {
                kind: crate::rules::GatherKind::Task,
            } => self.looks.push(t_ns, None, true),
            Event::GatherEnd {
                kind: crate::rules::GatherKind::Task,
            } => self.looks.end(t_ns),
            Event::Transition {
                actor: Actor::Human,
                ..
            } => self.last_step_ns = Some(t_ns),
            _ => {}
        }
    }

    /// The predicted distribution over the 12 human actions (in [`HumanAction`] order).
    pub fn predict(&self) -> [f64; HumanAction::COUNT] {
        debug_assert!(
            !self.stale,
            "update_belief left the refresh: settle() before reading"
        );
        if !self.config.habits {
            return self.model;
        }
        self.habits.predict(&self.model, self.context)
    }

    /// Chooses the profiles and memories that count now: the heaviest that hold all but
    /// `negligible` of each posterior, at most [`ACTIVE_MEMORY`] memories and [`ACTIVE`]
    /// profiles, and at most [`PAIRS`] of them together; and builds the rows.
    fn choose_active(&mut self) {
        let (person, memory, moved) = &self.chosen_from;
        if *moved == self.moved && *person == self.person && *memory == self.memory {
            return;
        }
        self.chosen_from.0.clone_from(&self.person);
        self.chosen_from.1.clone_from(&self.memory);
        self.chosen_from.2 = self.moved;
        let negligible = self.config.negligible;
        let km = heaviest(
            &self.memory,
            negligible,
            ACTIVE_MEMORY,
            &mut self.order,
            &mut self.active_memory,
        );
        let most = (PAIRS / km.max(1)).clamp(1, ACTIVE);
        heaviest(
            &self.person,
            negligible,
            most,
            &mut self.order,
            &mut self.active,
        );
        self.lead = (0..self.person.len())
            .max_by(|&a, &b| self.person[a].total_cmp(&self.person[b]).then(b.cmp(&a)))
            .unwrap_or(0);
        // Each one's weight within the active mass, and each row's.
        let mp: f64 = self.active.iter().map(|&j| self.person[j]).sum();
        let mm: f64 = self.active_memory.iter().map(|&m| self.memory[m]).sum();
        let (mp, mm) = (mp.max(1e-300), mm.max(1e-300));
        for (w, &j) in self.profile_w.iter_mut().zip(&self.active) {
            *w = self.person[j] / mp;
        }
        for (w, &m) in self.memory_w.iter_mut().zip(&self.active_memory) {
            *w = self.memory[m] / mm;
        }
        self.rows.clear();
        self.row_w.clear();
        self.row_gain.clear();
        for &j in &self.active {
            for &m in &self.active_memory {
                let row = self.profiles[j].with(self.memories[m]);
                self.rows.push(row);
                self.row_w.push(self.person[j] / mp * self.memory[m] / mm);
                self.row_gain.push(plan_gain(&row));
            }
        }
    }

    /// The person model's prediction: the mixture over persons and hypotheses.
    fn model_prediction(&mut self) -> [f64; HumanAction::COUNT] {
        let hyps = self.structure.hyps();
        let stride = self.columns.len();
        let km = self.active_memory.len();
        // Every entry is written below (`policy_into` sets the whole row): no need to clear.
        self.table
            .resize(self.rows.len() * stride, [0.0; HumanAction::COUNT]);
        // What each column's buttons are to each active memory, once for all its profiles.
        self.held.clear();
        for &h in &self.columns {
            for &m in &self.active_memory {
                self.held
                    .push(Held::of(&self.memories[m], &self.features[h]));
            }
        }
        // Columns alike in what `Prepared::with` reads share what it computes (each profile's
        // exponentials of α): the first such column's.
        self.prepared_at.clear();
        for (i, &h) in self.columns.iter().enumerate() {
            let f = &self.features[h];
            let first = self.columns[..i]
                .iter()
                .position(|&g| Prepared::alike(&self.features[g], f))
                .unwrap_or(i);
            self.prepared_at.push(first);
        }
        self.prepared.clear();
        self.prepared
            .resize(stride, Prepared::Goal([0.0; HumanAction::COUNT]));
        // What the policy takes of a profile beside its memory, once for all its memories.
        for (r0, profile) in self.rows.chunks(km).enumerate() {
            let exps = self.exps[self.active[r0]];
            debug_assert_eq!(
                exps,
                Exps::of(&profile[0]),
                "profiles moved without their exps"
            );
            let gains = &self.row_gain[r0 * km..(r0 + 1) * km];
            for (i, &h) in self.columns.iter().enumerate() {
                let f = &self.features[h];
                // Computed at the first column of its kind and read there by the others (a
                // copy of it into every column was a tenth of the refresh's time).
                let first = self.prepared_at[i];
                if first == i {
                    self.prepared[i] = Prepared::with(&profile[0], &exps, f);
                }
                let prep = &self.prepared[first];
                for (k, p) in profile.iter().enumerate() {
                    let r = r0 * km + k;
                    let best = policy_into(
                        &mut self.table[r * stride + i],
                        p,
                        gains[k],
                        prep,
                        f,
                        &self.held[i * km + k],
                    );
                    // Over the rows in their order, as a sum over them alone would be.
                    if f.turn == Turn::Human {
                        self.know_next[i] += self.row_w[r] * best;
                    }
                }
            }
        }
        // Each column's weight: its hypotheses'.
        let column_w = &mut self.column_w;
        column_w.clear();
        column_w.resize(stride, 0.0);
        for (h, &i) in hyps.iter().zip(&self.column) {
            column_w[i] += h.weight;
        }
        let mut model = [0.0; HumanAction::COUNT];
        for (r, &w) in self.row_w.iter().enumerate() {
            for (&cw, q) in column_w
                .iter()
                .zip(&self.table[r * stride..(r + 1) * stride])
            {
                for (o, v) in model.iter_mut().zip(q) {
                    *o += w * cw * v;
                }
            }
        }
        normalise(&mut model);
        model
    }

    /// The model's probability of action `a` now but for the ritual.
    fn model_free_of_ritual(&self, a: usize) -> f64 {
        let r = self.ritual_now;
        let ritual = if a == Ritual::STATE { r } else { 0.0 };
        ((self.model[a] - ritual) / (1.0 - r).max(1e-12)).clamp(0.0, 1.0)
    }

    /// The model-free component learns from the action in its context.
    fn learn_habit(&mut self, a: HumanAction) {
        if self.config.habits {
            let (rate, fade) = (self.config.habit_rate, self.config.habit_fade);
            self.habits.learn(&self.model, self.context, a, rate, fade);
        }
    }

    /// How probably the human recalls `edge` as a hypothesis's `learnt` says, over the
    /// person posterior (the profiles and memories that count).
    fn recall_of(&self, learnt: &Learnt, edge: crate::task::EdgeId) -> f64 {
        let Some(i) = learnt.find(edge.0) else {
            return 0.0;
        };
        let item = learnt.next(i, self.last_step_ns, &mut Decays::at(learnt.t_ns));
        self.rows
            .iter()
            .zip(&self.row_w)
            .map(|(p, w)| w * item.recall(p))
            .sum()
    }

    /// For every edge, the probability that the human knows its button.
    pub fn p_edge_known(&self) -> Vec<f64> {
        debug_assert!(
            !self.stale,
            "update_belief left the refresh: settle() before reading"
        );
        let Some(scene) = self.structure.scene() else {
            return Vec::new();
        };
        let mut out = vec![0.0; scene.task.edges().len()];
        for h in self.structure.hyps() {
            let learnt = Learnt::of(h, scene.t_ns, &self.looks);
            for (e, _, _) in h.known.items() {
                out[e.index()] += h.weight * self.recall_of(&learnt, e);
            }
        }
        out
    }

    /// The probability that the human knows each piece: its state, the next button (it
    /// recalls one of the buttons out of the true state), the robot's current choice.
    pub fn p_knows(&self) -> [(crate::rules::GatherKind, f64); 3] {
        use crate::rules::GatherKind;
        let (p, _) = self.knowledge();
        [
            (GatherKind::State, p[0]),
            (GatherKind::Task, p[1]),
            (GatherKind::Robot, p[2]),
        ]
    }

    /// The probability that the human knows all three at once (SAGAT's "aware").
    pub fn p_aware(&self) -> f64 {
        self.knowledge().1
    }

    fn knowledge(&self) -> ([f64; 3], f64) {
        debug_assert!(
            !self.stale,
            "update_belief left the refresh: settle() before reading"
        );
        let t_ns = self.structure.scene().map_or(0, |s| s.t_ns);
        self.structure.knowledge(&|h, next| {
            let learnt = Learnt::of(h, t_ns, &self.looks);
            // It knows one of them: one minus the chance that it recalls none.
            1.0 - next
                .iter()
                .map(|&e| 1.0 - self.recall_of(&learnt, e))
                .product::<f64>()
        })
    }

    /// A press at a branch of the human's own: how does this person choose? (Whether it
    /// was one: then the ways' probabilities are to be chosen anew, [`Self::choose_ways`].)
    fn learn_path_choice(&mut self, colour: crate::task::Colour) -> bool {
        let Some(scene) = self.structure.scene() else {
            return false;
        };
        let task = scene.task;
        let out = task.outgoing(scene.true_state);
        let Some(e) = task.transition(scene.true_state, Actor::Human, colour) else {
            return false;
        };
        if out.len() < 2 {
            return false;
        }
        // Was it following a plan here? The weight of the hypotheses that hold a plan out of
        // this state (a way chosen, whether or not its button is still recalled: a person
        // who lost the button of its way looks it up and goes on along it): each way of
        // choosing learns by that share of the choice.
        let (mut planned, mut total) = (0.0, 0.0);
        for h in self.structure.hyps() {
            total += h.weight;
            if on_way(task, &self.reach, h, scene.true_state) {
                planned += h.weight;
            }
        }
        let planned = if total > 0.0 { planned / total } else { 0.0 };
        self.choice.learn(out, e, &self.edge_features, planned);
        self.spot.learn(out, e, &self.edge_features, 1.0 - planned);
        true
    }

    /// `actor`'s hand is now on `colour`'s button of its board (its press); with the nearest
    /// rule, its features from there — the person's on the spot and in the ways it plans,
    /// the robot's in those ways (then [`Self::choose_ways`]).
    fn hand_on(&mut self, actor: Actor, colour: crate::task::Colour) {
        let Some(scene) = self.structure.scene() else {
            return;
        };
        let task = scene.task;
        let at = Some(task.board(actor).position(colour));
        match actor {
            Actor::Human => self.hand = at,
            Actor::Robot => self.robot_hand = at,
        }
        if !self.config.nearest {
            return;
        }
        near_hand(
            task,
            (self.hand, &self.last_own),
            (self.robot_hand, &self.last_robot),
            &mut self.edge_features,
            &mut self.plan_features,
        );
    }

    /// The ways' probabilities from the choices and features as they are now, planned and
    /// on the spot, given to the hypothesis structure.
    fn choose_ways(&mut self) {
        let Some(scene) = self.structure.scene() else {
            return;
        };
        let task = scene.task;
        self.choice
            .probabilities(task, &self.picks, &self.plan_features, &mut self.choice_p);
        self.spot
            .probabilities(task, &self.picks, &self.edge_features, &mut self.spot_p);
        self.structure.set_choice(&self.choice_p);
    }

    /// With the nearest rule, the planned ways' choices past their first branch, read from
    /// the last press on each way ([`choices_after`]), given to the hypothesis structure:
    /// computed for a task display alone, the only reader.
    fn ways_after(&mut self) {
        let Some(scene) = self.structure.scene() else {
            return;
        };
        choices_after(
            self.config.nearest.then_some(&self.choice),
            scene.task,
            &self.picks,
            &self.plan_features,
            &mut self.after_x,
            &mut self.choice_after,
        );
        self.structure.set_choice_after(&self.choice_after);
    }

    /// Recomputes the features of every hypothesis and the model-free context.
    fn refresh(&mut self) {
        self.stale = false;
        self.features.clear();
        self.column.clear();
        self.columns.clear();
        self.ritual_now = 0.0;
        self.choose_active();
        let Some(scene) = self.structure.scene() else {
            return;
        };
        let mut p_know_next = 0.0;
        let course = Course {
            reach: &self.reach,
            choice_p: &self.spot_p,
            plan_p: &self.choice_p,
            presses: &self.presses,
            topo: &self.topo,
            last_step_ns: self.last_step_ns,
            looks: &self.looks,
        };
        let mut decays = Decays::at(scene.t_ns);
        for h in self.structure.hyps() {
            let f = features(&scene, &course, h, &mut decays);
            let seen = self.columns.iter().position(|&c| self.features[c] == f);
            let col = seen.unwrap_or_else(|| {
                self.columns.push(self.features.len());
                self.columns.len() - 1
            });
            self.column.push(col);
            self.features.push(f);
        }
        let turn = match scene.task.actor_at(scene.true_state) {
            Some(Actor::Human) => 0,
            Some(Actor::Robot) => 1,
            None => 2,
        };
        // How surely each column's features know the next button: the table's policy reads
        // the same recalls (`model_prediction`).
        self.know_next.clear();
        self.know_next.resize(self.columns.len(), 0.0);
        self.intended = self.model_prediction();
        for (h, &col) in self.structure.hyps().iter().zip(&self.column) {
            if self.features[self.columns[col]].turn == Turn::Human {
                p_know_next += h.weight * self.know_next[col];
            }
        }
        let coarse = turn * 2 + usize::from(self.after_robot);
        let know = if p_know_next < 0.3 {
            0
        } else if p_know_next < 0.7 {
            1
        } else {
            2
        };
        let fine = ((coarse * 3 + know) * 5 + usize::from(self.last_kind)) * 2
            + usize::from(self.mistaken);
        self.context = (coarse, fine);
        self.model = self.slips.apply(&self.intended);
        if self.config.guesses
            && let Some(scene) = self.structure.scene()
        {
            self.guesses
                .apply(&mut self.model, scene.task.human_board(), self.hand);
        }
        self.ritual_now = if turn == 0 && self.after_robot {
            self.ritual.rate()
        } else {
            0.0
        };
        let r = self.ritual_now;
        for (a, v) in self.model.iter_mut().enumerate() {
            *v = Ritual::at(*v, a, r);
        }
    }
}

/// Features of an edge as a choice among the edges of its branch: on a path with the fewest
/// own presses; the lowest and the highest colour there; its button's row and column; the
/// first of them listed (the order a display shows them in); how near its button lies to
/// the person's own last press (0 before one: [`hand_at`]).
const CHOICE_FEATURES: usize = 7;

/// How a person chooses among branches: by a rule of thumb, held as a posterior over a
/// few rules — at random; the way with the fewest own presses; the lowest or the highest
/// colour; the top, bottom, left or right button on the board; the button listed first;
/// where [`AdaptiveConfig::nearest`], the button nearest its own last press —
/// each followed strictly or loosely (the rest at random), updated by Bayes from the
/// branches it took (each counted by the share this way of choosing made it: the filter
/// keeps one for ways planned and one for ways picked on the spot) and tempered at each
/// episode start so that it follows a person who changes its way. A new person starts from
/// the population's: [`Choice::population`].
#[derive(Debug, Clone)]
struct Choice {
    weight: [f64; Choice::VARIANTS],
    /// What it fades towards: the prior, or the population's.
    home: [f64; Choice::VARIANTS],
}

impl Default for Choice {
    fn default() -> Choice {
        Choice::new(false)
    }
}

impl Choice {
    /// The rules: the first at random; then (feature of [`choice_features`], the highest
    /// wins?) for the others, and for the last three a second feature that breaks the first
    /// one's ties (the way with the fewest own presses, and of those the lowest colour, the
    /// highest, or the first listed): a person who counts presses still picks one way where
    /// two are as short.
    const RULES: [(Key, Option<Key>); 13] = [
        ((0, true), None),
        ((0, true), None),
        ((1, true), None),
        ((2, true), None),
        ((3, false), None),
        ((3, true), None),
        ((4, false), None),
        ((4, true), None),
        ((5, true), None),
        ((0, true), Some((1, true))),
        ((0, true), Some((2, true))),
        ((0, true), Some((5, true))),
        ((6, true), None),
    ];
    /// The variants of the rules but the last, [`AdaptiveConfig::nearest`]'s.
    const WITHOUT_NEAREST: usize = Choice::VARIANTS - 2;
    /// How much less than the first feature the tie-breaking one counts (the features lie in
    /// 0..=1).
    const TIE_BREAK: f64 = 0.01;
    /// How loosely each rule is followed: this share of choices at random.
    const LOOSE: [f64; 2] = [0.04, 0.3];
    pub(crate) const VARIANTS: usize = 1 + (Choice::RULES.len() - 1) * 2;
    /// The prior share of choosing at random.
    const RANDOM: f64 = 0.3;
    /// The nearest rule's prior share: small, so that a person who does not choose by
    /// where its hand is pays for it almost nothing, and one who does is still learnt
    /// in some ten branches alone (stop 44: 0.0005–0.054 measured; at 0.054, the share of any
    /// other rule, the memory-limited people lost 0.007 of the log-loss ratio, at 0.002
    /// nothing past the noise while the spatial people keep three quarters of its gain).
    const NEAREST_SHARE: f64 = 0.002;
    /// A rule of thumb is a habit: it fades slowly (0.9 was measured worse, 0.97–1 alike).
    const TEMPER: f64 = 0.97;
    /// The prior's share in a population's start (0.1 and 0.2 measured alike, 0.02 and 0.5
    /// worse).
    const PRIOR_SHARE: f64 = 0.2;

    /// A new person's start: the mean of the weights other people ended with (from `at` in
    /// their flat `choice`: 0 for the planned ways, [`Choice::VARIANTS`] for the spot's),
    /// with [`Choice::PRIOR_SHARE`] of the prior so that no rule is ruled out; it fades back
    /// to this, not to the prior. Nobody before: the prior. With `pool`, instead of their
    /// mean the prior times every person's evidence (its posterior over the prior): for the
    /// choices on the spot, two or three a person, too few for the mean of its people to
    /// learn from (stop 47: spatial −0.008 ± 0.002 and −0.007 ± 0.003 of the log-loss ratio
    /// on seeds 2–17 and 18–33, 15 of 16 each, every other population within ±0.003; pooling
    /// the planned ways' too cost everywhere, chunked +0.10).
    fn population(people: &[&PersonPosterior], at: usize, nearest: bool, pool: bool) -> Choice {
        let (prior, share) = (Choice::prior_for(nearest), Choice::PRIOR_SHARE);
        let ended: Vec<&[f64]> = people
            .iter()
            .filter_map(|p| p.choice.get(at..at + Choice::VARIANTS))
            .collect();
        if ended.is_empty() {
            return Choice::new(nearest);
        }
        let n = ended.len() as f64;
        let mut weight: [f64; Choice::VARIANTS] = std::array::from_fn(|v| share * prior[v]);
        if pool {
            // Each person's evidence as the ratio of its posterior to the prior, multiplied.
            let log = |x: f64| x.max(1e-300).ln();
            let mut sum: [f64; Choice::VARIANTS] = std::array::from_fn(|v| log(prior[v]));
            for w in &ended {
                for (v, x) in w.iter().enumerate() {
                    sum[v] += log(*x) - log(prior[v]);
                }
            }
            let top = sum.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let mut pooled: [f64; Choice::VARIANTS] = std::array::from_fn(|v| (sum[v] - top).exp());
            normalise(&mut pooled);
            for (x, p) in weight.iter_mut().zip(pooled) {
                *x += (1.0 - share) * p;
            }
        } else {
            for w in ended {
                for (x, v) in weight.iter_mut().zip(w) {
                    *x += (1.0 - share) * v / n;
                }
            }
        }
        // People who ended with the nearest rule, read by a filter without it.
        if !nearest {
            weight[Choice::WITHOUT_NEAREST..].fill(0.0);
        }
        normalise(&mut weight);
        Choice {
            weight,
            home: weight,
        }
    }

    /// A new person's start, with the nearest rule or not.
    fn new(nearest: bool) -> Choice {
        let prior = Choice::prior_for(nearest);
        Choice {
            weight: prior,
            home: prior,
        }
    }

    /// The prior without the nearest rule.
    #[cfg(test)]
    fn prior() -> [f64; Choice::VARIANTS] {
        Choice::prior_for(false)
    }

    /// At random [`Choice::RANDOM`], the rest alike over the other variants; with the
    /// nearest rule its two variants share [`Choice::NEAREST_SHARE`] and the others give it
    /// up in proportion; without it its variants are 0 (they stay 0: every update
    /// multiplies) and the others as they were before it was written.
    fn prior_for(nearest: bool) -> [f64; Choice::VARIANTS] {
        let old = Choice::WITHOUT_NEAREST;
        let (kept, near) = if nearest {
            let s = Choice::NEAREST_SHARE;
            (1.0 - s, s / (Choice::VARIANTS - old) as f64)
        } else {
            (1.0, 0.0)
        };
        let rest = (1.0 - Choice::RANDOM) / (old - 1) as f64;
        std::array::from_fn(|v| match v {
            0 => Choice::RANDOM * kept,
            v if v < old => rest * kept,
            _ => near,
        })
    }

    /// What rule variant `v` makes of `edges`: how loosely it is followed, the best key
    /// among them and how many share it, and the key of an edge.
    fn rule(
        v: usize,
        edges: &[crate::task::EdgeId],
        x: &[[f64; CHOICE_FEATURES]],
    ) -> (f64, f64, f64, impl Fn(crate::task::EdgeId) -> f64) {
        debug_assert!(v > 0, "variant 0 is the random rule");
        let ((k, high), then) = Choice::RULES[1 + (v - 1) / 2];
        let loose = Choice::LOOSE[(v - 1) % 2];
        let sign = |high: bool| if high { 1.0 } else { -1.0 };
        let key = move |e: crate::task::EdgeId| {
            let x = &x[e.index()];
            sign(high) * x[k] + then.map_or(0.0, |(k2, h2)| Choice::TIE_BREAK * sign(h2) * x[k2])
        };
        let best = edges
            .iter()
            .map(|&e| key(e))
            .fold(f64::NEG_INFINITY, f64::max);
        let ties = edges.iter().filter(|&&e| key(e) >= best - 1e-9).count() as f64;
        (loose, best, ties, key)
    }

    /// The probability that rule variant `v` takes `e` among `edges`.
    fn rule_p(
        v: usize,
        edges: &[crate::task::EdgeId],
        e: crate::task::EdgeId,
        x: &[[f64; CHOICE_FEATURES]],
    ) -> f64 {
        let n = edges.len() as f64;
        if v == 0 {
            return 1.0 / n;
        }
        let (loose, best, ties, key) = Choice::rule(v, edges, x);
        let picked = f64::from(u8::from(key(e) >= best - 1e-9));
        (1.0 - loose) * picked / ties + loose / n
    }

    /// What each rule variant but the nearest's makes of every edge of `task` at its branch
    /// (their features, `x` but the nearness, are the task's own: computed once an episode;
    /// variant 0, at random, unused; 0 for an edge without a sibling).
    fn picks(task: &TaskGraph, x: &[[f64; CHOICE_FEATURES]]) -> Vec<Picks> {
        let mut out = vec![[0.0; Choice::WITHOUT_NEAREST]; task.edges().len()];
        for s in 0..task.n_states() {
            let edges = task.outgoing(StateId(s as u16));
            if edges.len() < 2 {
                continue;
            }
            let n = edges.len() as f64;
            for v in 1..Choice::WITHOUT_NEAREST {
                let (loose, best, ties, key) = Choice::rule(v, edges, x);
                for &e in edges {
                    let picked = f64::from(u8::from(key(e) >= best - 1e-9));
                    if let Some(slot) = out[e.index()].get_mut(v) {
                        *slot = (1.0 - loose) * picked / ties + loose / n;
                    }
                }
            }
        }
        out
    }

    /// For every edge at a branch, the probability that it is taken there (1 elsewhere):
    /// the task's `picks` of every rule but the nearest's, which reads the nearness of `x`.
    fn probabilities(
        &self,
        task: &TaskGraph,
        picks: &[Picks],
        x: &[[f64; CHOICE_FEATURES]],
        out: &mut [f64],
    ) {
        self.without_nearest(task, picks, out);
        self.add_nearest(task, x, out);
    }

    /// [`Choice::probabilities`]' share of every rule but the nearest's (the random one
    /// first, then in the variants' order, as a sum over all of them alone would be).
    fn without_nearest(&self, task: &TaskGraph, picks: &[Picks], out: &mut [f64]) {
        for s in 0..task.n_states() {
            let edges = task.outgoing(StateId(s as u16));
            let n = edges.len() as f64;
            for &e in edges {
                out[e.index()] = if edges.len() < 2 {
                    1.0
                } else {
                    let p = &picks[e.index()][1..];
                    let w = &self.weight[1..Choice::WITHOUT_NEAREST];
                    w.iter()
                        .zip(p)
                        .fold(self.weight[0] / n, |o, (w, x)| o + w * x)
                };
            }
        }
    }

    /// The nearest rule's share added to `out` at every branch, its nearness read from `x`.
    fn add_nearest(&self, task: &TaskGraph, x: &[[f64; CHOICE_FEATURES]], out: &mut [f64]) {
        for s in 0..task.n_states() {
            let edges = task.outgoing(StateId(s as u16));
            if edges.len() < 2 {
                continue;
            }
            let n = edges.len() as f64;
            for v in Choice::WITHOUT_NEAREST..Choice::VARIANTS {
                let (loose, best, ties, key) = Choice::rule(v, edges, x);
                let w = self.weight[v];
                for &e in edges {
                    let picked = f64::from(u8::from(key(e) >= best - 1e-9));
                    out[e.index()] += w * ((1.0 - loose) * picked / ties + loose / n);
                }
            }
        }
    }

    /// One observed choice of `chosen` among `edges` (Bayes), counted as `share` of one
    /// (the probability that this way of choosing made it).
    fn learn(
        &mut self,
        edges: &[crate::task::EdgeId],
        chosen: crate::task::EdgeId,
        x: &[[f64; CHOICE_FEATURES]],
        share: f64,
    ) {
        for (v, w) in self.weight.iter_mut().enumerate() {
            *w *= Choice::rule_p(v, edges, chosen, x).powf(share);
        }
        normalise(&mut self.weight);
    }

    /// An episode begins: what was learnt fades a little towards the start (the prior, or
    /// the population's).
    fn temper(&mut self) {
        for (w, p) in self.weight.iter_mut().zip(self.home) {
            *w = w.max(1e-300).powf(Choice::TEMPER) * p.powf(1.0 - Choice::TEMPER);
        }
        normalise(&mut self.weight);
    }
}

/// What every rule variant but the nearest's makes of one edge at its branch ([`Choice::picks`]).
type Picks = [f64; Choice::WITHOUT_NEAREST];

/// A key of a rule of thumb for the way at a branch: a feature of [`choice_features`], and
/// whether its highest value wins.
type Key = (usize, bool);

/// The choice features of every edge of `task` (see [`CHOICE_FEATURES`]).
fn choice_features(task: &TaskGraph) -> Vec<[f64; CHOICE_FEATURES]> {
    let presses = task.own_presses();
    task.edges()
        .iter()
        .enumerate()
        .map(|(id, e)| {
            let own = usize::from(e.actor == Actor::Human);
            let short = presses[e.to.index()].saturating_add(own) == presses[e.from.index()];
            let siblings = task.outgoing(e.from);
            let colours = siblings.iter().map(|&x| task.edge(x).colour.index());
            let (lo, hi) = (colours.clone().min(), colours.max());
            let (row, col) = task.board(e.actor).position(e.colour);
            [
                f64::from(u8::from(short)),
                f64::from(u8::from(Some(e.colour.index()) == lo)),
                f64::from(u8::from(Some(e.colour.index()) == hi)),
                row as f64 / 2.0,
                col as f64 / 2.0,
                f64::from(u8::from(siblings.first().map(|x| x.index()) == Some(id))),
                0.0,
            ]
        })
        .collect()
}

/// For every state, the colour of the person's last own press on the way into it, where every
/// way into it has the same one (else, and before any own press, `None`).
fn last_own_presses(task: &TaskGraph) -> Vec<Option<crate::task::Colour>> {
    last_presses(task, Actor::Human)
}

/// For every state, the colour of `actor`'s last press on the way into it, where every way
/// into it has the same one (else, and before any of its presses, `None`).
fn last_presses(task: &TaskGraph, actor: Actor) -> Vec<Option<crate::task::Colour>> {
    let mut sets = vec![0u16; task.n_states()];
    sets[task.start().index()] = 1 << 9;
    for &s in task.topological_order() {
        for &e in task.outgoing(s) {
            let edge = task.edge(e);
            let add = if edge.actor == actor {
                1 << edge.colour.index()
            } else {
                sets[s.index()]
            };
            sets[edge.to.index()] |= add;
        }
    }
    sets.iter()
        .map(|&m| {
            (m.count_ones() == 1 && m < (1 << 9))
                .then(|| crate::task::Colour::ALL[m.trailing_zeros() as usize])
        })
        .collect()
}

/// The nearness of each human edge's button to where the person's hand is when it stands at
/// the edge's state, 1 on the same button and 0 at the far corner of the 3 × 3 board (the
/// straight distance between the buttons): the hand on the button of `last_own`'s press of
/// the edge's state where given and known, else at `hand` (the row and column of its own last
/// press; none yet: 0). The robot's edges 0.
fn hand_at(
    task: &TaskGraph,
    hand: Option<(usize, usize)>,
    last_own: Option<&[Option<crate::task::Colour>]>,
    x: &mut [[f64; CHOICE_FEATURES]],
) {
    let board = task.human_board();
    for (e, f) in task.edges().iter().zip(x.iter_mut()) {
        let hand = last_own
            .and_then(|l| l[e.from.index()])
            .map(|c| board.position(c))
            .or(hand);
        f[6] = match (e.actor, hand) {
            (Actor::Human, Some(at)) => nearness(at, board.position(e.colour)),
            _ => 0.0,
        };
    }
}

/// With the nearest rule (`choice`), the planned ways' choices after each colour, into `out`
/// (colour-major; `x`: room for the features): at a branch past the first of a way the hand
/// of the edge's actor is where its last press on that way left it, whichever way led there
/// ([`Choice::probabilities`] with the nearest rule's feature measured from that colour's
/// button on the actor's board; the other rules' share computed once for all nine). The first branch of a way keeps the plan's own choice (from
/// where every way into it agrees, else the hand). Without the rule, empty.
fn choices_after(
    choice: Option<&Choice>,
    task: &TaskGraph,
    picks: &[Picks],
    plan: &[[f64; CHOICE_FEATURES]],
    x: &mut Vec<[f64; CHOICE_FEATURES]>,
    out: &mut Vec<f64>,
) {
    out.clear();
    let Some(choice) = choice else {
        return;
    };
    let n = plan.len();
    out.resize(9 * n, 1.0);
    // The other rules do not read the hand: their share is the same after every colour.
    let (first, rest) = out.split_at_mut(n);
    choice.without_nearest(task, picks, first);
    for block in rest.chunks_exact_mut(n) {
        block.copy_from_slice(first);
    }
    x.clear();
    x.extend_from_slice(plan);
    for (colour, block) in crate::task::Colour::ALL.iter().zip(out.chunks_exact_mut(n)) {
        for (e, f) in task.edges().iter().zip(x.iter_mut()) {
            let board = task.board(e.actor);
            f[6] = nearness(board.position(*colour), board.position(e.colour));
        }
        choice.add_nearest(task, x, block);
    }
}

/// How near two buttons of a 3 × 3 board are: 1 on the same one, 0 at opposite corners (the
/// straight distance between them).
fn nearness((r, c): (usize, usize), (s, d): (usize, usize)) -> f64 {
    let (dr, dc) = (r.abs_diff(s) as f64, c.abs_diff(d) as f64);
    1.0 - (dr * dr + dc * dc).sqrt() / 8f64.sqrt()
}

/// The nearest rule's features with the hand at `hand`: on the spot (`spot`) and in the ways
/// the person plans (`plan`, from `last_own` where the ways into a state agree). In a plan the
/// robot is expected to choose as the person would: its edges' nearness is to the robot's own
/// last press on its board (`robot`: where every way into the state agrees, else its last
/// press this episode).
fn near_hand(
    task: &TaskGraph,
    (hand, last_own): (Option<(usize, usize)>, &[Option<crate::task::Colour>]),
    robot: (Option<(usize, usize)>, &[Option<crate::task::Colour>]),
    spot: &mut [[f64; CHOICE_FEATURES]],
    plan: &mut [[f64; CHOICE_FEATURES]],
) {
    hand_at(task, hand, None, spot);
    hand_at(task, hand, Some(last_own), plan);
    let board = task.robot_board();
    for (e, f) in task.edges().iter().zip(plan.iter_mut()) {
        if e.actor != Actor::Robot {
            continue;
        }
        let from = robot.1[e.from.index()]
            .map(|c| board.position(c))
            .or(robot.0);
        f[6] = from.map_or(0.0, |at| nearness(at, board.position(e.colour)));
    }
}

/// The ADF weighing of the hypotheses, the person posterior and the memory posterior by one
/// action.
struct Weigh<'a> {
    person: &'a mut Vec<f64>,
    memory: &'a mut Vec<f64>,
    /// The profiles and memories that count (ascending), and the policy of each row (each
    /// active profile with each active memory, profile-major) under each column's features
    /// as the last refresh computed it (a row of columns per row).
    active: &'a [usize],
    active_memory: &'a [usize],
    /// Each hypothesis's column of the table, and a place for each column's weight.
    column: &'a [usize],
    column_w: &'a mut Vec<f64>,
    table: &'a [[f64; HumanAction::COUNT]],
    /// Each active profile's and memory's weight within the active mass (as the refresh
    /// computed them).
    profile_w: &'a [f64; ACTIVE],
    memory_w: &'a [f64; ACTIVE_MEMORY],
    /// For every memory's likelihood: the heaviest profile, the memories, the features of
    /// each hypothesis.
    lead: Profile,
    /// Its place among the active profiles (the heaviest is one of them).
    lead_active: Option<usize>,
    memories: &'a [Memory],
    features: &'a [Features],
    slips: &'a Slips,
    /// The ritual's rate at this action (0 out of its moment).
    ritual: f64,
    scratch: &'a mut Vec<f64>,
    liks: &'a mut Vec<f64>,
    /// What the weighing of the memories outside the prediction needs, for later.
    deferred: &'a mut Deferred,
}

/// The weighing of the heavy memories the prediction does not mix, deferred from an action
/// to when the filter has time ([`AdaptiveFilter::settle`]) and applied to the memory
/// posterior before the next action, or at the episode's end, whichever comes first; so
/// that the prediction after a press does not wait for it. Till then those memories, and the
/// light ones, take the active memories' likelihood; once applied the posterior is what
/// weighing every memory at once gives (to rounding). The outputs do not depend on when
/// `settle` is called: a memory that would overtake an active one enters the prediction at
/// the next action, not at this one.
#[derive(Debug, Clone, Default)]
struct Deferred {
    /// A weighing waits to be applied; and its factors are computed.
    pending: bool,
    settled: bool,
    /// The action, the heaviest profile, the slips' rate and the ritual's it was weighed
    /// with; the hypotheses' weights (0 for those too light to count) and their features.
    action: usize,
    lead: Option<Profile>,
    rate: f64,
    ritual: f64,
    weights: Vec<f64>,
    features: Vec<Features>,
    /// The memory posterior before the action, the threshold of a heavy memory, the active
    /// heavy memories' mass and their weighted likelihood, and the likelihood the others
    /// took meanwhile.
    before: Vec<f64>,
    heavy: f64,
    mass: f64,
    mixed: f64,
    provisional: f64,
    /// The heavy memories outside the prediction, and per memory what its weight is to be
    /// multiplied by when applied.
    outside: Vec<usize>,
    factors: Vec<f64>,
}

impl ActionEvidence for Weigh<'_> {
    fn weigh(&mut self, _scene: &Scene<'_>, hyps: &mut [Hypothesis], action: HumanAction) {
        let a = action.index();
        let (kp, km) = (self.active.len(), self.active_memory.len());
        let rows = kp * km;
        if rows == 0 {
            return;
        }
        let stride = self.table.len() / rows;
        let m = self.column.len().min(hyps.len());
        let (slips, rate, ritual) = (self.slips, self.slips.rate(), self.ritual);
        // Each row's likelihood of the action under each column, and so each hypothesis's.
        self.liks.clear();
        self.liks.extend(
            self.table
                .iter()
                .map(|q| Ritual::at(slips.at(q, a, rate), a, ritual)),
        );
        let (wp, wm) = (self.profile_w, self.memory_w);
        // Each column's weight (its hypotheses'), and its likelihood over the rows.
        let column_w = &mut *self.column_w;
        column_w.clear();
        column_w.resize(stride, 0.0);
        for (h, &i) in hyps.iter().zip(&self.column[..m]) {
            column_w[i] += h.weight;
        }
        let column_w = &*column_w;
        for i in 0..stride {
            let lik: f64 = (0..rows)
                .map(|r| wp[r / km] * wm[r % km] * self.liks[r * stride + i])
                .sum();
            self.liks.push(lik);
        }
        let (liks, column) = (&*self.liks, self.column);
        let l = |r: usize, i: usize| liks[r * stride + column[i]];
        // The likelihood of each row uses the hypotheses' weights before this action, the
        // hypotheses' the rows': the marginals of the joint.
        self.scratch.clear();
        self.scratch.resize(kp + self.memories.len(), 0.0);
        let mut overall = 0.0;
        for r in 0..rows {
            let lik: f64 = (0..stride)
                .map(|i| liks[r * stride + i] * column_w[i])
                .sum();
            let (p, k) = (r / km, r % km);
            // A profile's likelihood is over the memories that count.
            self.scratch[p] += wm[k] * lik;
            overall += wp[p] * wm[k] * lik;
        }
        // Every memory's likelihood, with the heaviest profile: a memory the prediction does
        // not mix yet must still gain on what it explains, or the posterior never finds it.
        // (Hypotheses below a thousandth of the heaviest change nothing here; memories below
        // a hundredth of the heaviest take the others' mixture likelihood, as light profiles
        // do.) The active memories are weighed now; the other heavy ones after the prediction
        // is out ([`Deferred`]), the others taking the active ones' likelihood till then.
        let (lead, memories) = (self.lead, self.memories);
        let top = hyps[..m].iter().map(|h| h.weight).fold(0.0, f64::max);
        let heavy = self.memory.iter().copied().fold(0.0, f64::max) * 1e-2;
        let later = &mut *self.deferred;
        later.weights.clear();
        later.weights.extend(
            hyps[..m]
                .iter()
                .map(|h| if h.weight < top * 1e-3 { 0.0 } else { h.weight }),
        );
        // The active heavy memories, weighed now.
        let (mut now_set, mut n_now) = ([0; ACTIVE_MEMORY], 0);
        for &k in self
            .active_memory
            .iter()
            .filter(|&&k| self.memory[k] >= heavy)
        {
            now_set[n_now] = k;
            n_now += 1;
        }
        let now_set = &now_set[..n_now];
        if let Some(p) = self.lead_active {
            // The lead's rows of the table are its policy with each active memory: what
            // `memory_likelihoods` would compute, summed in its order.
            // (The active memories in their order, the light ones left out: the row of each.)
            for (j, &k) in self.active_memory.iter().enumerate() {
                if self.memory[k] < heavy {
                    continue;
                }
                let r = p * km + j;
                let out = &mut self.scratch[kp + k];
                for (i, &w) in later.weights.iter().enumerate() {
                    if w > 0.0 {
                        *out += w * l(r, i);
                    }
                }
            }
        } else {
            memory_likelihoods(
                &lead,
                memories,
                now_set,
                &later.weights,
                &self.features[..m],
                slips,
                (a, rate, ritual),
                &mut self.scratch[kp..],
            );
        }
        let (mut mass, mut mixed) = (0.0, 0.0);
        for &k in now_set {
            let w = self.memory[k];
            mass += w;
            mixed += w * self.scratch[kp + k];
        }
        let now = mixed / mass.max(1e-300);
        // Till then: a share the normalisation can carry (none if the active memories
        // explain nothing).
        let provisional = if now > 1e-300 && now.is_finite() {
            now
        } else {
            1.0
        };
        later.before.clone_from(self.memory);
        later.heavy = heavy;
        later.mass = mass;
        later.mixed = mixed;
        later.provisional = provisional;
        later.lead = Some(lead);
        later.action = a;
        later.rate = rate;
        later.ritual = ritual;
        later.settled = false;
        later.outside.clear();
        for (k, &w) in self.memory.iter().enumerate() {
            let active = self.active_memory.contains(&k);
            if !(active && w >= heavy) {
                self.scratch[kp + k] = provisional;
            }
            if !active && w >= heavy {
                later.outside.push(k);
            }
        }
        later.pending = !later.outside.is_empty();
        // Nothing heavy outside the prediction: the light ones' share is already the
        // mixture's.
        if !later.pending {
            for (k, &w) in self.memory.iter().enumerate() {
                if w < heavy {
                    self.scratch[kp + k] = now;
                }
            }
        }
        let by_column = &liks[rows * stride..];
        for (h, &i) in hyps.iter_mut().zip(&column[..m]) {
            h.weight *= by_column[i];
        }
        // Profiles too light to count take the mixture's likelihood: they neither gain nor
        // lose on what nobody asked them about.
        let (profile_lik, memory_lik) = self.scratch.split_at(kp);
        reweigh(self.person, self.active, profile_lik, overall);
        for (w, l) in self.memory.iter_mut().zip(memory_lik) {
            *w *= l;
        }
        normalise_or_uniform(self.memory);
        if hyps.iter().all(|h| h.weight <= 0.0) {
            for h in hyps.iter_mut() {
                h.weight = 1.0;
            }
        }
    }
}

/// Adds to `out[k]`, for each memory `k` of `which`, its likelihood of action `a` under the
/// heaviest profile `lead`: the hypotheses' `weights` (0: too light to count) times the
/// policy under their `features`, with the slips' `rate` and the ritual's. What the policy
/// takes of the profile beside its memory is computed once per hypothesis.
#[allow(clippy::too_many_arguments)]
fn memory_likelihoods(
    lead: &Profile,
    memories: &[Memory],
    which: &[usize],
    weights: &[f64],
    features: &[Features],
    slips: &Slips,
    (a, rate, ritual): (usize, f64, f64),
    out: &mut [f64],
) {
    let exps = Exps::of(lead);
    for (&w, f) in weights.iter().zip(features) {
        if w <= 0.0 {
            continue;
        }
        let prep = Prepared::with(lead, &exps, f);
        for &k in which {
            let p = lead.with(memories[k]);
            let q = policy_gaining(&p, plan_gain(&p), &prep, f);
            out[k] += w * Ritual::at(slips.at(&q, a, rate), a, ritual);
        }
    }
}

/// Multiplies the weights of `active` by their likelihoods and the others by `overall`, and
/// normalises (to the uniform if nothing is left).
fn reweigh(weights: &mut [f64], active: &[usize], lik: &[f64], overall: f64) {
    let mut r = 0;
    for (j, w) in weights.iter_mut().enumerate() {
        if r < active.len() && active[r] == j {
            *w *= lik[r];
            r += 1;
        } else {
            *w *= overall;
        }
    }
    normalise_or_uniform(weights);
}

/// A posterior raised to the power `tempering` towards its prior, with `prior_share` of
/// the prior mixed back in.
fn temper(posterior: &mut [f64], prior: &[f64], config: &AdaptiveConfig) {
    let (t, s) = (config.tempering, config.prior_share);
    for (w, p) in posterior.iter_mut().zip(prior) {
        *w = (1.0 - s) * w.max(1e-300).powf(t) * p.max(1e-300).powf(1.0 - t) + s * p;
    }
    normalise(posterior);
}

/// The indices of the heaviest weights that hold all but `negligible` of them, at most
/// `most` (at least one), into `out` in ascending order; ties go to the lower index. Returns
/// how many. `order` is its scratch: the weights with their indices, sorted (a sort of
/// pairs, not of indices that look their weights up).
fn heaviest(
    weights: &[f64],
    negligible: f64,
    most: usize,
    order: &mut Vec<(f64, usize)>,
    out: &mut Vec<usize>,
) -> usize {
    order.clear();
    order.extend(weights.iter().copied().zip(0..));
    order.sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let mut mass = 0.0;
    let mut keep = 0;
    for &(w, _) in order.iter() {
        if keep >= most || mass >= 1.0 - negligible {
            break;
        }
        mass += w;
        keep += 1;
    }
    out.clear();
    out.extend(order[..keep.max(1).min(order.len())].iter().map(|x| x.1));
    out.sort_unstable();
    out.len()
}

fn normalise(v: &mut [f64]) {
    let total: f64 = v.iter().sum();
    if total > 0.0 && total.is_finite() {
        for x in v.iter_mut() {
            *x /= total;
        }
    }
}

/// [`normalise`], or the uniform if nothing (or no finite mass) is left.
fn normalise_or_uniform(v: &mut [f64]) {
    let total: f64 = v.iter().sum();
    if total > 0.0 && total.is_finite() {
        normalise(v);
    } else {
        let n = v.len() as f64;
        v.fill(1.0 / n);
    }
}

/// For each state, the set of states reachable from it (itself excluded), as bit sets.
fn reachability(task: &TaskGraph) -> Vec<Vec<u64>> {
    let n = task.n_states();
    let words = n.div_ceil(64);
    let mut reach = vec![vec![0u64; words]; n];
    for &s in task.topological_order().iter().rev() {
        let mut set = vec![0u64; words];
        for &e in task.outgoing(s) {
            let to = task.edge(e).to.index();
            set[to / 64] |= 1 << (to % 64);
            for (a, b) in set.iter_mut().zip(&reach[to]) {
                *a |= b;
            }
        }
        reach[s.index()] = set;
    }
    reach
}

fn reaches(reach: &[Vec<u64>], from: StateId, to: StateId) -> bool {
    let t = to.index();
    from == to || reach[from.index()][t / 64] & (1 << (t % 64)) != 0
}

/// The looks at the task this episode (the preview, each task display asked for and each
/// shown unasked): when what it taught counts as learnt, and how long it lasted (`None`:
/// still on). A display asked for lasts until its button is released, one shown unasked
/// until the human's next action.
#[derive(Debug, Clone, Default)]
struct Looks {
    list: Vec<(u64, Option<u64>)>,
    /// The look still on was shown unasked.
    unasked: bool,
    preview_start: Option<u64>,
}

impl Looks {
    /// The most looks kept (the oldest go first; what they taught is then not limited).
    const CAP: usize = 32;

    fn clear(&mut self) {
        self.list.clear();
        self.list.reserve(Looks::CAP);
        self.unasked = false;
        self.preview_start = None;
    }

    fn push(&mut self, since: u64, lasted: Option<u64>, unasked: bool) {
        // One look at a time: a new one ends the last.
        self.end(since);
        if self.list.len() >= Looks::CAP {
            self.list.remove(0);
        }
        self.list.push((since, lasted));
        self.unasked = unasked;
    }

    /// The last look ends at `t_ns`, if it is still on.
    fn end(&mut self, t_ns: u64) {
        if let Some((since, lasted @ None)) = self.list.last_mut() {
            *lasted = Some(t_ns.saturating_sub(*since));
        }
        self.unasked = false;
    }

    /// The human acts: a look shown unasked is over.
    fn end_unasked(&mut self, t_ns: u64) {
        if self.unasked {
            self.end(t_ns);
        }
    }

    /// How long the look that taught a button (learnt at `since` from `tag`'s source) had
    /// lasted by `t_ns` (s); infinite for other sources and for looks it does not know.
    fn looked_s(&self, since: u64, tag: u8, t_ns: u64) -> f64 {
        let from = source::of(tag);
        if from != source::PREVIEW && from != source::TASK {
            return f64::INFINITY;
        }
        match self.list.iter().rev().find(|x| x.0 == since) {
            Some(&(_, Some(u64::MAX))) => f64::INFINITY,
            Some(&(_, Some(lasted))) => lasted as f64 * 1e-9,
            Some(&(s, None)) => t_ns.saturating_sub(s) as f64 * 1e-9,
            None => f64::INFINITY,
        }
    }
}

/// What a hypothesis says the human learnt, as the person model reads it.
struct Learnt<'a> {
    items: [(u16, u64, u8); super::MAX_MEM],
    n: usize,
    t_ns: u64,
    looks: &'a Looks,
}

impl Learnt<'_> {
    fn of<'a>(h: &Hypothesis, t_ns: u64, looks: &'a Looks) -> Learnt<'a> {
        let mut items = [(0, 0, 0); super::MAX_MEM];
        let mut n = 0;
        for (e, since, tag) in h.known.items() {
            items[n] = (e.0, since, tag);
            n += 1;
        }
        Learnt {
            items,
            n,
            t_ns,
            looks,
        }
    }

    fn find(&self, e: u16) -> Option<usize> {
        self.items[..self.n].iter().position(|x| x.0 == e)
    }

    /// The `i`-th learnt button, primed at `primed_at` if it is the next of its path (its
    /// decays from `decays`, of this time).
    fn next(&self, i: usize, primed_at: Option<u64>, decays: &mut Decays) -> Next {
        let item = self.item(i, decays);
        let since = self.items[i].1;
        Next {
            item,
            primed: match primed_at {
                Some(t) if t > since && source::on_path(item.tag) => decays.of(t),
                _ => item.decay,
            },
        }
    }

    /// The `i`-th learnt button: ranked the last learnt first (ties: the first along the
    /// path first).
    fn item(&self, i: usize, decays: &mut Decays) -> Item {
        let (_, since, tag) = self.items[i];
        // Those learnt after it (at a later look), and those ranked before it: the later ones
        // and those before it along its own look.
        let (mut rank, mut after) = (0u8, 0u8);
        for &(_, s2, t2) in &self.items[..self.n] {
            if s2 > since {
                after += 1;
                rank += 1;
            } else if s2 == since && source::position(t2) < source::position(tag) {
                rank += 1;
            }
        }
        Item {
            tag,
            rank,
            after,
            looked_s: self.looks.looked_s(since, tag, self.t_ns),
            decay: decays.of(since),
        }
    }
}

/// The decays at one time of what was learnt at the times met so far (2^(−age / half-life)
/// of each class): the hypotheses share when they learnt, so that of the three exponentials
/// per button of each hypothesis an event computes those of each time once. (At most
/// [`Decays::CAP`] times are kept; the others are computed where they are asked for.)
#[derive(Debug, Clone, Copy)]
struct Decays {
    t_ns: u64,
    n: usize,
    at: [(u64, [f64; 3]); Decays::CAP],
}

impl Decays {
    const CAP: usize = 16;

    fn at(t_ns: u64) -> Decays {
        Decays {
            t_ns,
            n: 0,
            at: [(0, [0.0; 3]); Decays::CAP],
        }
    }

    /// The decays of something learnt at `since`.
    fn of(&mut self, since: u64) -> [f64; 3] {
        if let Some(&(_, d)) = self.at[..self.n].iter().find(|x| x.0 == since) {
            return d;
        }
        let age_s = self.t_ns.saturating_sub(since) as f64 * 1e-9;
        let d = std::array::from_fn(|c| (-age_s * std::f64::consts::LN_2 / HALF_LIVES_S[c]).exp());
        if self.n < Decays::CAP {
            self.at[self.n] = (since, d);
            self.n += 1;
        }
        d
    }
}

/// What the features of a hypothesis read of the episode beside the scene: which states
/// reach which, how probably each edge is picked on the spot, the fewest own presses from
/// each state, the topological order, the last step along the way, the looks at the task.
#[derive(Clone, Copy)]
struct Course<'a> {
    reach: &'a [Vec<u64>],
    choice_p: &'a [f64],
    plan_p: &'a [f64],
    presses: &'a [usize],
    topo: &'a [usize],
    last_step_ns: Option<u64>,
    looks: &'a Looks,
}

/// Whether hypothesis `h` holds a way it chose from a display of the task that goes through
/// `state`: a button of it out of `state`, or one before `state` (the way goes on from there
/// to the goal, chosen the same way at every branch).
fn on_way(task: &TaskGraph, reach: &[Vec<u64>], h: &Hypothesis, state: StateId) -> bool {
    h.known.items().any(|(e, _, tag)| {
        let edge = task.edge(e);
        source::on_path(tag) && (edge.from == state || reaches(reach, edge.to, state))
    })
}

/// The features of hypothesis `h` in `scene`.
fn features(
    scene: &Scene<'_>,
    course: &Course<'_>,
    h: &Hypothesis,
    decays: &mut Decays,
) -> Features {
    let Course {
        reach,
        choice_p,
        plan_p,
        presses,
        topo,
        last_step_ns,
        looks,
    } = *course;
    let task = scene.task;
    let mut f = Features {
        turn: match task.actor_at(h.mu_s) {
            Some(Actor::Human) => Turn::Human,
            Some(Actor::Robot) => Turn::Robot,
            None => Turn::Goal,
        },
        alpha: h.alpha_s,
        ..Features::default()
    };
    let learnt = Learnt::of(h, scene.t_ns, looks);
    let (items, n) = (&learnt.items, learnt.n);
    let find = |e: u16| learnt.find(e);
    if f.turn == Turn::Human {
        // On a way it chose from a display of the task, it picks among the buttons it knows
        // as it plans; off any, as it picks on the spot.
        let pick = if on_way(task, reach, h, h.mu_s) {
            plan_p
        } else {
            choice_p
        };
        for &e in task.outgoing(h.mu_s) {
            if usize::from(f.n_next) < NEXT {
                let c = task.edge(e).colour.index() as u8;
                let it = find(e.0).map(|i| learnt.next(i, last_step_ns, decays));
                f.next[usize::from(f.n_next)] = (c, it, pick[e.index()]);
                f.n_next += 1;
            }
        }
    }
    // The buttons ahead that count: those of its plan if it has one, else all it learnt.
    let ahead = |i: usize| {
        let edge = task.edge(crate::task::EdgeId(items[i].0));
        let next = edge.from == h.mu_s && f.turn == Turn::Human;
        !next && reaches(reach, h.mu_s, edge.from)
    };
    let planned = (0..n)
        .filter(|&i| ahead(i) && source::on_path(items[i].2))
        .count();
    // In the order of the way on (the topological position of where each is pressed).
    let mut order: [(usize, usize); super::MAX_MEM] = [(0, 0); super::MAX_MEM];
    let mut m = 0;
    for (i, it) in items.iter().enumerate().take(n) {
        if ahead(i) && (planned == 0 || source::on_path(it.2)) {
            let from = task.edge(crate::task::EdgeId(it.0)).from;
            order[m] = (topo[from.index()], i);
            m += 1;
        }
    }
    order[..m].sort_unstable();
    for &(_, i) in &order[..m.min(AHEAD)] {
        f.ahead[usize::from(f.n_ahead)] = learnt.item(i, decays);
        f.n_ahead += 1;
    }
    f.remaining = if planned > 0 {
        planned as u8
    } else {
        // No plan: the fewest own presses from here, less the next one.
        let own = presses[h.mu_s.index()];
        let own = if own == usize::MAX { 0 } else { own };
        let mine = usize::from(f.turn == Turn::Human);
        own.saturating_sub(mine).min(255) as u8
    };
    f.track = f.turn == Turn::Robot
        && task.outgoing(h.mu_s).len() > 1
        && scene.robot_target.is_some()
        && !h.robot_known;
    f
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rules::GatherKind;
    use crate::task::{BoardLayout, Colour, EdgeId};

    /// The mixture's probability that `e` is taken among `edges`.
    fn p_of(c: &Choice, edges: &[EdgeId], e: EdgeId, x: &[[f64; CHOICE_FEATURES]]) -> f64 {
        (0..Choice::VARIANTS)
            .map(|v| c.weight[v] * Choice::rule_p(v, edges, e, x))
            .sum()
    }

    /// Branches of two or three ways, with the lowest colour at a different place each time
    /// and the other features mixed.
    fn branches() -> Vec<(Vec<EdgeId>, Vec<[f64; CHOICE_FEATURES]>, usize)> {
        (0..12)
            .map(|i| {
                let n = 2 + i % 2;
                let lowest = (i * 7) % n;
                let x = (0..n)
                    .map(|j| {
                        let short = f64::from(u8::from((i + j) % 2 == 0));
                        let lo = f64::from(u8::from(j == lowest));
                        let hi = f64::from(u8::from(j == (lowest + 1) % n));
                        [
                            short,
                            lo,
                            hi,
                            ((i + j) % 3) as f64 / 2.0,
                            (j % 3) as f64 / 2.0,
                            f64::from(u8::from(j == (lowest + n - 1) % n)),
                            0.0,
                        ]
                    })
                    .collect();
                ((0..n as u16).map(EdgeId).collect(), x, lowest)
            })
            .collect()
    }

    #[test]
    fn a_person_who_always_takes_the_lowest_colour_is_learnt_in_a_few_branches() {
        let mut c = Choice::default();
        let b = branches();
        // (Six branches held it at 0.89 once the rules that break ties of the fewest presses
        // came in: more rules, more to rule out.)
        for (edges, x, lowest) in &b[..7] {
            c.learn(edges, edges[*lowest], x, 1.0);
        }
        for (edges, x, lowest) in &b[7..] {
            let p = p_of(&c, edges, edges[*lowest], x);
            assert!(p > 0.9, "p(lowest colour) = {p} after seven branches");
        }
        // Probabilities of one branch sum to one.
        let (edges, x, _) = &b[5];
        let total: f64 = edges.iter().map(|&e| p_of(&c, edges, e, x)).sum();
        assert!((total - 1.0).abs() < 1e-9);
    }

    #[test]
    fn a_person_who_takes_the_fewest_presses_and_of_those_the_lowest_colour_is_learnt() {
        // Three ways, two of them as short. In the first kind of branch the lowest colour is
        // one of the short ways, and it is taken; in the second the lowest colour is the long
        // way, and the person takes a short one (the lower of them, which the features do
        // not tell apart from the other). Neither rule alone says both.
        let branch = |i: usize, lowest_short: bool| {
            let long = i % 3;
            let lowest = if lowest_short {
                (long + 1 + i % 2) % 3
            } else {
                long
            };
            let highest = (0..3)
                .find(|&j| j != lowest && j != (long + 1) % 3)
                .unwrap_or(0);
            let x: Vec<[f64; CHOICE_FEATURES]> = (0..3)
                .map(|j| {
                    let b = |c: bool| f64::from(u8::from(c));
                    [
                        b(j != long),
                        b(j == lowest),
                        b(j == highest),
                        0.5,
                        j as f64 / 2.0,
                        b(j == 0),
                        0.0,
                    ]
                })
                .collect();
            let short: Vec<usize> = (0..3).filter(|&j| j != long).collect();
            let taken = if lowest_short { lowest } else { short[i % 2] };
            ((0..3u16).map(EdgeId).collect::<Vec<_>>(), x, taken)
        };
        let mut c = Choice::default();
        for i in 0..8 {
            let (edges, x, taken) = branch(i, i % 2 == 0);
            c.learn(&edges, edges[taken], &x, 1.0);
        }
        for i in 8..14 {
            let (edges, x, taken) = branch(i, true);
            let p = p_of(&c, &edges, edges[taken], &x);
            assert!(
                p > 0.85,
                "p(the short way of the lowest colour) = {p} at branch {i}"
            );
        }
        // The rule alone that would have taken the lowest colour is ruled out by the
        // branches where it is the long way.
        let lowest_alone = 2 * 2 - 1;
        let rule = Choice::RULES
            .iter()
            .position(|r| *r == ((0, true), Some((1, true))))
            .unwrap();
        let composite = 1 + 2 * (rule - 1);
        assert!(c.weight[composite] > 20.0 * c.weight[lowest_alone]);
    }

    #[test]
    fn a_person_who_chooses_at_random_keeps_the_ways_near_even() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut c = Choice::default();
        let b = branches();
        for _ in 0..3 {
            for (edges, x, _) in &b {
                let pick = edges[rng.random_range(0..edges.len())];
                c.learn(edges, pick, x, 1.0);
            }
        }
        assert!(c.weight[0] > 0.5, "at random: weight {}", c.weight[0]);
        for (edges, x, _) in &b {
            let even = 1.0 / edges.len() as f64;
            for &e in edges {
                let p = p_of(&c, edges, e, x);
                assert!((p - even).abs() < 0.2, "p = {p} against {even}");
            }
        }
    }

    #[test]
    fn a_person_who_takes_the_button_nearest_its_hand_is_learnt_with_the_nearest_rule_only() {
        // The button nearest the hand at a place of its own each time, which no other rule
        // follows.
        let b: Vec<_> = branches()
            .into_iter()
            .enumerate()
            .map(|(i, (edges, mut x, _))| {
                let n = edges.len();
                let near = (i * 5 + 2) % n;
                for (j, f) in x.iter_mut().enumerate() {
                    f[6] = if j == near {
                        1.0
                    } else {
                        0.25 * (1 + j % 2) as f64
                    };
                }
                (edges, x, near)
            })
            .collect();
        let learnt = |nearest: bool| {
            let mut c = Choice::new(nearest);
            for (edges, x, near) in b[..7].iter().cycle().take(14) {
                c.learn(edges, edges[*near], x, 1.0);
            }
            b[7..]
                .iter()
                .map(|(edges, x, near)| p_of(&c, edges, edges[*near], x))
                .fold(1.0, f64::min)
        };
        let (with, without) = (learnt(true), learnt(false));
        assert!(with > 0.9, "p(nearest) = {with} after fourteen branches");
        assert!(without < 0.75, "p(nearest) = {without} without the rule");
    }

    #[test]
    fn without_the_nearest_rule_its_variants_stay_0_and_the_others_are_as_before_it() {
        let off = Choice::prior_for(false);
        assert!(off[Choice::WITHOUT_NEAREST..].iter().all(|&w| w == 0.0));
        let rest = (1.0 - Choice::RANDOM) / (Choice::WITHOUT_NEAREST - 1) as f64;
        assert!(off[1..Choice::WITHOUT_NEAREST].iter().all(|&w| w == rest));
        let on = Choice::prior_for(true);
        assert!(on.iter().all(|&w| w > 0.0));
        assert!((on.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let share: f64 = on[Choice::WITHOUT_NEAREST..].iter().sum();
        assert!(
            (share - Choice::NEAREST_SHARE).abs() < 1e-15,
            "the rule's prior {share}"
        );
        for (a, b) in on.iter().zip(&off).take(Choice::WITHOUT_NEAREST) {
            assert!((a / b - (1.0 - Choice::NEAREST_SHARE)).abs() < 1e-12);
        }
        // A person who ended with the rule, read by a filter without it.
        let mut taught = Choice::new(true);
        for (i, (edges, mut x, _)) in branches().into_iter().enumerate() {
            let near = (i * 5 + 2) % edges.len();
            for (j, f) in x.iter_mut().enumerate() {
                f[6] = f64::from(u8::from(j == near));
            }
            taught.learn(&edges, edges[near], &x, 1.0);
        }
        assert!(taught.weight[Choice::WITHOUT_NEAREST..].iter().sum::<f64>() > 0.1);
        let people = [ended(&taught, &Habits::new())];
        let refs: Vec<&PersonPosterior> = people.iter().collect();
        for nearest in [false, true] {
            let start = Choice::population(&refs, 0, nearest, false);
            let tail: f64 = start.weight[Choice::WITHOUT_NEAREST..].iter().sum();
            assert_eq!(tail > 0.0, nearest, "the rule's share {tail}");
            assert!((start.weight.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn a_prior_of_a_build_before_the_nearest_rule_is_read_with_the_rule_at_0() {
        let old = Choice::WITHOUT_NEAREST;
        let planned: Vec<f64> = (0..old).map(|v| (v + 1) as f64).collect();
        let spot: Vec<f64> = (0..old).map(|v| (100 + v) as f64).collect();
        let p = PersonPosterior {
            points: vec![([0.5; DIMS], 1.0)],
            memory: vec![1.0; Memory::grid().len()],
            choice: planned.iter().chain(&spot).copied().collect(),
            ..PersonPosterior::default()
        };
        assert!(p.check().is_err(), "the old layout is not this build's");
        let up = p.upgraded();
        up.check().unwrap();
        let v = Choice::VARIANTS;
        assert_eq!(&up.choice[..old], &planned[..]);
        assert!(up.choice[old..v].iter().all(|&w| w == 0.0));
        assert_eq!(&up.choice[v..v + old], &spot[..]);
        assert!(up.choice[v + old..].iter().all(|&w| w == 0.0));
        // This build's layout is left as it is.
        assert_eq!(up.clone().upgraded(), up);
    }

    #[test]
    fn a_button_loses_a_share_to_each_learnt_after_it_at_a_later_look_not_to_its_own_look() {
        let p = Profile::at(&[0.5; DIMS]);
        let tag = source::tag(source::PREVIEW, 0) | source::ON_PATH;
        let item = |rank: u8, after: u8| Item {
            tag,
            rank,
            after,
            decay: [1.0; 3],
            looked_s: f64::INFINITY,
        };
        // Two learnt since, within what the memory holds: (1 − i)² of it is left.
        let fresh = item(0, 0).recall(&p);
        assert!(fresh > 0.0);
        let kept = (1.0 - INTERFERENCE).powi(2);
        assert!((item(2, 2).recall(&p) - kept * fresh).abs() < 1e-12);
        // Further along its own look (ranked after two of it, none learnt later): all of it.
        assert_eq!(item(2, 0).recall(&p), fresh);
        // What counts is a later look: the buttons of one look do not interfere.
        let e = crate::task::EdgeId;
        let mut h = Hypothesis {
            weight: 1.0,
            mu_s: StateId(0),
            alpha_s: 1.0,
            robot_known: false,
            known: super::super::hypothesis::Known::EMPTY,
        };
        let s = 1_000_000_000;
        h.known.insert(e(0), s, 5, source::tag(source::PREVIEW, 0));
        h.known.insert(e(1), s, 5, source::tag(source::PREVIEW, 1));
        h.known
            .insert(e(2), 3 * s, 5, source::tag(source::STATE, 0));
        let looks = Looks::default();
        let learnt = Learnt::of(&h, 4 * s, &looks);
        let mut decays = Decays::at(4 * s);
        let mut after = |x: u16| learnt.item(learnt.find(x).unwrap(), &mut decays).after;
        assert_eq!((after(0), after(1), after(2)), (1, 1, 0));
    }

    #[test]
    fn the_hand_is_where_the_last_own_press_on_every_way_into_a_state_was() {
        let edge = |from, to, actor, colour| crate::task::Edge {
            from: StateId(from),
            to: StateId(to),
            actor,
            colour,
        };
        // Red, then the robot, then a branch of the person's (orange or brown), each way
        // one more press of its own to a second branch of its own.
        let task = TaskGraph::new(crate::task::TaskSpec {
            n_states: 7,
            start: StateId(0),
            goal: StateId(6),
            edges: vec![
                edge(0, 1, Actor::Human, Colour::Red),
                edge(1, 2, Actor::Robot, Colour::Yellow),
                edge(2, 3, Actor::Human, Colour::Orange),
                edge(2, 4, Actor::Human, Colour::Brown),
                edge(3, 5, Actor::Human, Colour::Green),
                edge(4, 5, Actor::Human, Colour::Purple),
                edge(5, 6, Actor::Human, Colour::Rose),
                edge(5, 6, Actor::Human, Colour::LightBlue),
            ],
            human_board: BoardLayout::CANONICAL,
            robot_board: BoardLayout::CANONICAL,
        })
        .unwrap();
        let last = last_own_presses(&task);
        assert_eq!(
            last,
            [
                None,
                Some(Colour::Red),
                Some(Colour::Red),
                Some(Colour::Orange),
                Some(Colour::Brown),
                None,
                None
            ]
        );
        let board = task.human_board();
        let near = |a: Colour, b: Colour| {
            let ((r, c), (s, d)) = (board.position(a), board.position(b));
            let (dr, dc) = (r as f64 - s as f64, c as f64 - d as f64);
            1.0 - (dr * dr + dc * dc).sqrt() / 8f64.sqrt()
        };
        let mut plan = choice_features(&task);
        // Before any press: where the ways are known, from their last own press; else 0.
        hand_at(&task, None, Some(&last), &mut plan);
        assert_eq!(plan[2][6], near(Colour::Orange, Colour::Red));
        assert_eq!(plan[3][6], near(Colour::Brown, Colour::Red));
        assert_eq!(plan[1][6], 0.0, "the robot's edge");
        assert_eq!((plan[0][6], plan[6][6]), (0.0, 0.0));
        // The hand on green: what the ways do not tell is from there.
        hand_at(
            &task,
            Some(board.position(Colour::Green)),
            Some(&last),
            &mut plan,
        );
        assert_eq!(plan[6][6], near(Colour::Rose, Colour::Green));
        assert_eq!(plan[7][6], near(Colour::LightBlue, Colour::Green));
        assert_eq!(plan[2][6], near(Colour::Orange, Colour::Red));
        // On the spot, from the hand alone; the same button is 1, the far corner 0.
        let mut spot = choice_features(&task);
        hand_at(&task, Some(board.position(Colour::Green)), None, &mut spot);
        assert_eq!(spot[2][6], near(Colour::Orange, Colour::Green));
        assert_eq!(spot[4][6], 1.0);
        // An edge whose button is in a corner, the hand in the opposite one.
        let (e, (r, c)) = (2..8)
            .map(|e| (e, board.position(task.edges()[e].colour)))
            .find(|(_, (r, c))| r % 2 == 0 && c % 2 == 0)
            .expect("a button of the task's in a corner");
        let opposite = Colour::ALL
            .into_iter()
            .find(|&x| board.position(x) == (2 - r, 2 - c))
            .unwrap();
        hand_at(&task, Some(board.position(opposite)), None, &mut spot);
        assert!(spot[e][6].abs() < 1e-12, "the far corner: {}", spot[e][6]);
    }

    #[test]
    fn the_hand_stays_on_the_place_of_the_last_press_into_the_next_episode_not_on_its_colour() {
        use crate::task::fixtures;
        let mut f = AdaptiveFilter::new(AdaptiveConfig::default());
        f.start_participant();
        f.start_episode(&fixtures::five_presses());
        // Red is the top left button of the canonical board.
        f.hand_on(Actor::Human, Colour::Red);
        // The next task's board has brown there and red in the far corner; its start offers
        // both.
        let mut board = BoardLayout::CANONICAL;
        board.buttons.swap(0, 8);
        let edge = |from, to, colour| crate::task::Edge {
            from: StateId(from),
            to: StateId(to),
            actor: Actor::Human,
            colour,
        };
        let next = TaskGraph::new(crate::task::TaskSpec {
            n_states: 3,
            start: StateId(0),
            goal: StateId(2),
            edges: vec![
                edge(0, 1, Colour::Brown),
                edge(0, 1, Colour::Red),
                edge(1, 2, Colour::Green),
            ],
            human_board: board,
            robot_board: BoardLayout::CANONICAL,
        })
        .unwrap();
        f.start_episode(&next);
        for x in [&f.edge_features, &f.plan_features] {
            assert_eq!(x[0][6], 1.0, "brown, where the hand is");
            assert!(x[1][6].abs() < 1e-12, "red, in the far corner: {}", x[1][6]);
        }
        // A new person's hand is nowhere yet.
        f.start_participant();
        f.start_episode(&next);
        assert_eq!((f.edge_features[0][6], f.edge_features[1][6]), (0.0, 0.0));
        assert_eq!((f.plan_features[0][6], f.plan_features[1][6]), (0.0, 0.0));
    }

    #[test]
    fn in_a_plan_the_robot_is_expected_to_choose_near_its_own_last_press() {
        use crate::task::fixtures;
        // The robot red, the person green, then a branch of the robot's: orange (next to red
        // on the robot's board) or brown (in the far corner); the person rose into the goal.
        let task = fixtures::task(
            &[
                (0, 1, Actor::Robot, Colour::Red),
                (1, 2, Actor::Human, Colour::Green),
                (2, 3, Actor::Robot, Colour::Orange),
                (2, 3, Actor::Robot, Colour::Brown),
                (3, 4, Actor::Human, Colour::Rose),
            ],
            5,
        );
        let mut f = AdaptiveFilter::new(AdaptiveConfig::default());
        f.start_participant();
        f.start_episode(&task);
        let near = |a: Colour, b: Colour| {
            let board = task.robot_board();
            nearness(board.position(a), board.position(b))
        };
        // Every way into the branch has the robot's red last: its ways are read from there
        // before the robot has pressed anything.
        let (orange, brown) = (f.plan_features[2][6], f.plan_features[3][6]);
        assert_eq!(orange, near(Colour::Orange, Colour::Red));
        assert!(brown.abs() < 1e-12, "brown, in the far corner: {brown}");
        assert_eq!(
            f.plan_features[0][6], 0.0,
            "no robot press before the start"
        );
        // Its press of yellow puts its hand there for the states no way agrees on.
        f.hand_on(Actor::Robot, Colour::Yellow);
        assert_eq!(f.plan_features[0][6], near(Colour::Red, Colour::Yellow));
        assert_eq!(f.plan_features[2][6], orange);
        // The person's own choices on the spot are not the robot's.
        assert!((0..4).all(|e| e == 1 || f.edge_features[e][6] == 0.0));
        // With the choices of a person who takes the nearest, the plan expects orange.
        f.choice.weight = [0.0; Choice::VARIANTS];
        f.choice.weight[Choice::VARIANTS - 2] = 1.0;
        f.choose_ways();
        assert!(
            f.choice_p[2] > 0.9 && f.choice_p[3] < 0.1,
            "{:?}",
            f.choice_p
        );
    }

    #[test]
    fn along_a_planned_way_a_branch_is_read_from_the_last_press_on_that_way() {
        use crate::task::fixtures;
        // Red or brown first; then green after red, dark blue after brown, into one state
        // whose branch is purple (next to green) or brown (next to dark blue): the ways into
        // it disagree on the last press, and the hand is nowhere yet.
        let task = fixtures::task(
            &[
                (0, 1, Actor::Human, Colour::Red),
                (0, 2, Actor::Human, Colour::Brown),
                (1, 3, Actor::Human, Colour::Green),
                (2, 3, Actor::Human, Colour::DarkBlue),
                (3, 4, Actor::Human, Colour::Purple),
                (3, 4, Actor::Human, Colour::Brown),
            ],
            5,
        );
        let mut f = AdaptiveFilter::new(AdaptiveConfig::default());
        f.start_participant();
        f.start_episode(&task);
        // A person who takes the button nearest its hand.
        f.choice.weight = [0.0; Choice::VARIANTS];
        f.choice.weight[Choice::VARIANTS - 2] = 1.0;
        f.choose_ways();
        f.ways_after();
        let n = task.edges().len();
        let (purple, brown) = (4, 5);
        assert_eq!(
            (f.choice_p[purple], f.choice_p[brown]),
            (0.5, 0.5),
            "no way tells the hand there"
        );
        let after = |c: Colour, e: usize| f.choice_after[c.index() * n + e];
        assert!(
            after(Colour::Green, purple) > 0.9,
            "{}",
            after(Colour::Green, purple)
        );
        assert!(after(Colour::DarkBlue, brown) > 0.9);
        assert!(after(Colour::Green, brown) < 0.1);
        // So the ways a task display shows: red, green, purple as likely as red first;
        // red, green, brown hardly; brown, dark blue, brown as likely as brown first.
        let ways = &f.structure.tables.memorise[0];
        let way = |edges: &[usize]| {
            ways.iter()
                .find(|w| w.edges.iter().map(|e| e.index()).eq(edges.iter().copied()))
                .map(|w| w.chosen(&f.choice_p, &f.choice_after))
                .expect("a way of the task")
        };
        assert!((way(&[0, 2, purple]) - 0.5 * after(Colour::Green, purple)).abs() < 1e-12);
        assert!(way(&[0, 2, brown]) < 0.05);
        assert!(way(&[1, 3, brown]) > 0.45);
        // Without the rule the table is empty and the ways are read as before.
        let mut plain = AdaptiveFilter::new(AdaptiveConfig {
            nearest: false,
            ..AdaptiveConfig::default()
        });
        plain.start_participant();
        plain.start_episode(&task);
        plain.ways_after();
        assert!(plain.choice_after.is_empty());
    }

    #[test]
    fn a_choice_another_way_of_choosing_made_teaches_nothing() {
        let mut c = Choice::default();
        for (edges, x, lowest) in &branches() {
            c.learn(edges, edges[*lowest], x, 0.0);
        }
        for (a, b) in c.weight.iter().zip(Choice::prior()) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    /// A person's end as the population prior reads it: `choice` planned, the prior on the
    /// spot, and `habits`' biases.
    fn ended(choice: &Choice, habits: &Habits) -> PersonPosterior {
        PersonPosterior {
            habits: habits.biases(),
            choice: choice
                .weight
                .iter()
                .chain(&Choice::prior())
                .copied()
                .collect(),
            ..PersonPosterior::default()
        }
    }

    #[test]
    fn a_population_of_lowest_colour_choosers_starts_a_new_person_there_and_it_stays_home() {
        let b = branches();
        let mut taught = Choice::default();
        for (edges, x, lowest) in &b[..6] {
            taught.learn(edges, edges[*lowest], x, 1.0);
        }
        let people = [
            ended(&taught, &Habits::new()),
            ended(&taught, &Habits::new()),
        ];
        let refs: Vec<&PersonPosterior> = people.iter().collect();
        let start = Choice::population(&refs, 0, false, false);
        let fresh = Choice::default();
        for (edges, x, lowest) in &b[6..] {
            let (p, p0) = (
                p_of(&start, edges, edges[*lowest], x),
                p_of(&fresh, edges, edges[*lowest], x),
            );
            assert!(
                p > 0.7 && p0 < 0.6,
                "lowest colour: {p} from the population, {p0} fresh"
            );
        }
        // The prior keeps a share: the random rule is not ruled out.
        assert!(start.weight[0] >= Choice::PRIOR_SHARE * Choice::RANDOM - 1e-12);
        // On the spot nobody learnt anything: the prior.
        let spot = Choice::population(&refs, Choice::VARIANTS, false, true);
        for (a, p) in spot.weight.iter().zip(Choice::prior()) {
            assert!((a - p).abs() < 1e-12);
        }
        // It fades back to the population's start, not to the prior.
        let mut c = start.clone();
        for (edges, x, lowest) in &b {
            c.learn(edges, edges[(lowest + 1) % edges.len()], x, 1.0);
        }
        for _ in 0..400 {
            c.temper();
        }
        for (a, s) in c.weight.iter().zip(start.weight) {
            assert!((a - s).abs() < 1e-3, "{a} against the start's {s}");
        }
        // Nobody before, or people without a record of their ways: the prior.
        let bare = [PersonPosterior::default()];
        for who in [&[][..], &bare[..]] {
            let refs: Vec<&PersonPosterior> = who.iter().collect();
            assert_eq!(
                Choice::population(&refs, 0, false, false).weight,
                Choice::prior()
            );
        }
    }

    #[test]
    fn the_spots_start_multiplies_the_evidence_of_the_people_before_where_the_plans_averages() {
        let b = branches();
        // Person k saw two of the branches, chosen by the lowest colour: a little evidence each.
        let person = |k: usize| {
            let mut taught = Choice::default();
            for (edges, x, lowest) in &b[2 * k % b.len()..][..2] {
                taught.learn(edges, edges[*lowest], x, 1.0);
            }
            PersonPosterior {
                choice: taught
                    .weight
                    .iter()
                    .chain(&taught.weight)
                    .copied()
                    .collect(),
                ..PersonPosterior::default()
            }
        };
        let lowest = |c: &Choice| {
            b.iter()
                .map(|(edges, x, lowest)| p_of(c, edges, edges[*lowest], x))
                .sum::<f64>()
                / b.len() as f64
        };
        let start = |n: usize, pool: bool| {
            let people: Vec<PersonPosterior> = (0..n).map(person).collect();
            let refs: Vec<&PersonPosterior> = people.iter().collect();
            Choice::population(&refs, Choice::VARIANTS, false, pool)
        };
        let fresh = lowest(&Choice::default());
        let (one, mean, pooled) = (
            lowest(&start(1, true)),
            lowest(&start(6, false)),
            lowest(&start(6, true)),
        );
        // One person: the two starts agree.
        assert!((one - lowest(&start(1, false))).abs() < 1e-9);
        // The mean of six people who each saw a little stays near one of them; the pooled
        // start has seen all they saw.
        assert!(mean < fresh + 0.15, "mean {mean}, fresh {fresh}");
        assert!(
            pooled > mean + 0.15 && pooled > 0.7,
            "pooled {pooled}, mean {mean}"
        );
        // The prior keeps its share: the random rule is not ruled out.
        assert!(start(6, true).weight[0] >= Choice::PRIOR_SHARE * Choice::RANDOM - 1e-12);
    }

    #[test]
    fn a_new_person_starts_with_each_earlier_persons_posterior_mean_among_its_profiles() {
        // Two people whose posteriors are spread: no draw from them lies at their means.
        let spread = |a: f64, b: f64| PersonPosterior {
            points: vec![([a; DIMS], 1.0), ([b; DIMS], 3.0)],
            ..PersonPosterior::default()
        };
        let people = [spread(0.1, 0.5), spread(0.9, 0.3)];
        let means = [[0.4; DIMS], [0.45; DIMS]];
        for (p, m) in people.iter().zip(&means) {
            assert!(
                p.mean_point()
                    .iter()
                    .zip(m)
                    .all(|(x, y)| (x - y).abs() < 1e-12)
            );
        }
        let mut f = AdaptiveFilter::new(AdaptiveConfig::default());
        f.set_population(&people);
        f.start_participant();
        let k = f.profiles().len();
        let near = |p: &Profile, m: &[f64; DIMS]| {
            p.coords().iter().zip(m).all(|(x, y)| (x - y).abs() < 1e-9)
        };
        for m in &means {
            assert_eq!(
                f.profiles().iter().filter(|p| near(p, m)).count(),
                1,
                "{m:?}"
            );
        }
        // The design's quarter stays; the rest are draws from the two posteriors.
        let design = Profile::design(k);
        assert_eq!(f.profiles()[..k / 4], design[..k / 4]);
        let drawn = [0.1, 0.5, 0.9, 0.3].map(|x| Profile::at(&[x; DIMS]));
        assert!(f.profiles()[k / 4 + 2..].iter().all(|p| drawn.contains(p)));
        // Nobody weighs: the centre of the cube.
        assert_eq!(PersonPosterior::default().mean_point(), [0.5; DIMS]);
    }

    #[test]
    fn the_profiles_holding_a_population_are_the_fewest_that_do() {
        assert_eq!(AdaptiveConfig::default().people_held(), 24);
        for n in 1..300 {
            let k = AdaptiveConfig::profiles_holding(n);
            let held = |profiles| {
                AdaptiveConfig {
                    profiles,
                    ..AdaptiveConfig::default()
                }
                .people_held()
            };
            assert!(
                held(k) >= n && (k == 1 || held(k - 1) < n),
                "{n} people: {k} profiles"
            );
        }
    }

    #[test]
    fn more_people_than_the_design_holds_are_taken_from_the_whole_list() {
        // Four sessions of nine: more people than the 24 places beside the design's quarter.
        let person = |i: usize| PersonPosterior {
            points: vec![([(i as f64 + 0.5) / 36.0; DIMS], 1.0)],
            ..PersonPosterior::default()
        };
        let people: Vec<PersonPosterior> = (0..36).map(person).collect();
        let mut f = AdaptiveFilter::new(AdaptiveConfig::default());
        f.set_population(&people);
        f.start_participant();
        let k = f.profiles().len();
        let whose: Vec<usize> = f.profiles()[k / 4..]
            .iter()
            .map(|p| (p.coords()[0] * 36.0 - 0.5).round() as usize)
            .collect();
        assert_eq!(whose.len(), 24);
        // Every stretch of the list is there, the last session's people too, none twice.
        for session in 0..4 {
            let of = whose.iter().filter(|&&i| i / 9 == session).count();
            assert!(
                (5..=7).contains(&of),
                "session {session}: {of} of {whose:?}"
            );
        }
        let mut unique = whose.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), whose.len(), "{whose:?}");
    }

    #[test]
    fn a_new_persons_habits_start_from_the_mean_of_other_peoples_and_fade_back_to_it() {
        // One person who looked at the state where the model said a press: a bias.
        let mut looker = Habits::new();
        let mut model = [0.0; HumanAction::COUNT];
        model[0] = 0.9;
        model[10] = 0.1;
        for _ in 0..30 {
            looker.learn(
                &model,
                (1, 7),
                HumanAction::Gather(GatherKind::State),
                0.3,
                0.0,
            );
        }
        let (coarse, fine) = (looker.coarse[1][2], looker.fine[7][2]);
        assert!(
            coarse > 0.5 && fine > 1.0,
            "the biases learnt: {coarse}, {fine}"
        );
        let people = [
            ended(&Choice::default(), &looker),
            ended(&Choice::default(), &Habits::new()),
            // A record of another size (another build's) is left out.
            PersonPosterior {
                habits: vec![9.0; 3],
                ..PersonPosterior::default()
            },
        ];
        let refs: Vec<&PersonPosterior> = people.iter().collect();
        let mut h = Habits::population(&refs);
        assert!((h.coarse[1][2] - coarse / 2.0).abs() < 1e-12);
        assert!((h.fine[7][2] - fine / 2.0).abs() < 1e-12);
        assert_eq!(h.fine[8], [0.0; KINDS]);
        // The start predicts the look more than the model does.
        let p = h.apply(&model, (1, 7));
        assert!(p[10] > 0.2, "p(state) = {}", p[10]);
        // Unused, the biases fade to that start, not to none.
        for _ in 0..200 {
            h.learn(&model, (1, 7), HumanAction::Press(Colour::ALL[0]), 0.0, 0.1);
        }
        assert!((h.fine[7][2] - fine / 2.0).abs() < 1e-9);
        // Nobody before: no biases.
        assert_eq!(Habits::population(&[]).biases(), Habits::new().biases());
    }

    #[test]
    fn a_short_look_teaches_only_the_first_buttons_of_the_way() {
        let mut looks = Looks::default();
        looks.clear();
        let s = 1_000_000_000;
        looks.preview_start = Some(0);
        looks.push(3 * s, Some(3 * s), false); // the preview: 3 s
        looks.push(10 * s, None, false); // a task display, still on
        let preview = source::tag(source::PREVIEW, 2) | source::ON_PATH;
        let task = source::tag(source::TASK, 2) | source::ON_PATH;
        assert_eq!(looks.looked_s(3 * s, preview, 20 * s), 3.0);
        assert_eq!(looks.looked_s(10 * s, task, 11 * s), 1.0);
        assert_eq!(
            looks.looked_s(10 * s, source::tag(source::STATE, 0), 11 * s),
            f64::INFINITY
        );
        looks.end(12 * s);
        assert_eq!(looks.looked_s(10 * s, task, 30 * s), 2.0);
        // Shown unasked: until the human acts; a new look ends the last.
        looks.push(40 * s, None, true);
        looks.end_unasked(41 * s);
        assert_eq!(looks.looked_s(40 * s, task, 50 * s), 1.0);
        looks.push(60 * s, None, false);
        looks.end_unasked(61 * s);
        assert_eq!(
            looks.looked_s(60 * s, task, 62 * s),
            2.0,
            "asked for: on until released"
        );
        looks.push(70 * s, None, false);
        assert_eq!(looks.looked_s(60 * s, task, 80 * s), 10.0);
        // A preview it did not see begin is not limited.
        looks.push(90 * s, Some(u64::MAX), false);
        assert_eq!(looks.looked_s(90 * s, preview, 91 * s), f64::INFINITY);
        let p = Profile {
            encode_s: 1.0,
            ..Profile::at(&[0.5; DIMS])
        };
        let item = |tag: u8, looked_s: f64| Item {
            tag,
            rank: 0,
            after: 0,
            decay: [1.0; 3],
            looked_s,
        };
        // Two seconds at a second a button: the third of the way (position 2) was not learnt.
        assert_eq!(item(task, 2.0).recall(&p), 0.0);
        let first = source::tag(source::TASK, 0) | source::ON_PATH;
        assert!(item(first, 2.0).recall(&p) > 0.5);
        assert!(item(task, 2.5).recall(&p) < item(task, 3.0).recall(&p));
        // One whose looking time does not limit what it learns.
        let unlimited = p.with(Memory {
            encode_s: 0.0,
            ..p.memory()
        });
        assert!(item(task, 0.1).recall(&unlimited) > 0.5);
    }

    #[test]
    fn the_memory_grid_holds_every_memory_once_and_neighbours_differ() {
        let grid = Memory::grid();
        assert_eq!(grid.len(), 3 * HALF_LIVES_S.len() * ENCODE_S.len());
        for (i, a) in grid.iter().enumerate() {
            assert!(grid[i + 1..].iter().all(|b| b != a), "{a:?} twice");
        }
        for w in grid.windows(2) {
            assert!(w[0].n_mem != w[1].n_mem || w[0].encode_s != w[1].encode_s);
        }
        // The first few (the ones a new person's prediction mixes first) span each factor.
        let first = &grid[..4];
        let distinct = |f: fn(&Memory) -> f64| {
            let mut v: Vec<f64> = first.iter().map(f).collect();
            v.sort_by(f64::total_cmp);
            v.dedup();
            v.len()
        };
        assert!(distinct(|m| m.n_mem as f64) >= 2);
        assert!(distinct(|m| m.half_life as f64) >= 2);
        assert!(distinct(|m| m.encode_s) >= 3);
        // A profile keeps its costs with another memory.
        let p = Profile::at(&[0.3; DIMS]);
        let q = p.with(grid[1]);
        assert_eq!(q.memory(), grid[1]);
        assert_eq!(q.coords(), p.coords());
    }

    #[test]
    fn the_odds_average_the_softmax_over_how_many_buttons_it_lacks() {
        let values = [-0.4, -0.9, -0.2, -1.3];
        let beta = 7.0;
        let plain = crate::stats::softmax(&values, beta);
        let once = Odds::new(values, beta).by_count(2.0, 1.0, &[1.0]);
        for (a, b) in once.iter().zip(&plain) {
            assert!((a - b).abs() < 1e-12, "{once:?} against {plain:?}");
        }
        // Lacking one or three buttons, a quarter and three quarters: each worth `per`.
        let per = 0.3;
        let lacking = |c: f64| {
            let mut v = values;
            v[1] += per * c;
            crate::stats::softmax(&v, beta)
        };
        let (one, three) = (lacking(1.0), lacking(3.0));
        let gain = (beta * per).exp();
        let mixed = Odds::new(values, beta).by_count(gain, 1.0, &[0.0, 0.25, 0.0, 0.75]);
        for k in 0..4 {
            let want = 0.25 * one[k] + 0.75 * three[k];
            assert!(
                (mixed[k] - want).abs() < 1e-12,
                "{k}: {} against {want}",
                mixed[k]
            );
        }
        assert!((mixed.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_heaviest_hold_all_but_the_negligible_share() {
        let w = [0.05, 0.5, 0.3, 0.15, 0.0];
        let (mut order, mut out) = (Vec::new(), Vec::new());
        assert_eq!(heaviest(&w, 0.1, 10, &mut order, &mut out), 3);
        assert_eq!(out, [1, 2, 3], "ascending, the heaviest first in mass");
        assert_eq!(heaviest(&w, 0.0, 2, &mut order, &mut out), 2);
        assert_eq!(out, [1, 2]);
        // Ties go to the lower index; never fewer than one.
        assert_eq!(heaviest(&[0.25; 4], 0.5, 10, &mut order, &mut out), 2);
        assert_eq!(out, [0, 1]);
        assert_eq!(heaviest(&[0.0; 3], 0.0, 0, &mut order, &mut out), 1);
    }

    #[test]
    fn slips_land_next_to_the_button_meant_and_their_rate_is_learnt() {
        let mut s = Slips::new();
        s.set_board(&BoardLayout::CANONICAL);
        // Meant: red (top left), whose neighbours are orange and green.
        let mut q = [0.0; HumanAction::COUNT];
        q[0] = 0.8;
        q[10] = 0.2;
        let p = s.apply(&q);
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert_eq!(p[10], 0.2);
        assert!(p[1] > 0.0 && (p[1] - p[3]).abs() < 1e-12);
        assert_eq!(p[8], 0.0, "brown is not next to red");
        let prior = s.rate();
        let mut careless = s;
        for _ in 0..20 {
            careless.learn(&q, 1);
        }
        for _ in 0..20 {
            s.learn(&q, 0);
        }
        assert!(careless.rate() > 0.4, "{}", careless.rate());
        assert!(s.rate() < prior * 0.6, "{} against {prior}", s.rate());
    }

    #[test]
    fn a_random_press_lands_again_on_the_last_button_or_near_the_hand_as_this_persons_did() {
        let board = BoardLayout::CANONICAL;
        // The model: yellow meant (0.6), the rest of the presses at random (0.3 over nine),
        // a look at the task 0.1.
        let model = || {
            let mut q = [0.0; HumanAction::COUNT];
            for v in q[..9].iter_mut() {
                *v = 0.3 / 9.0;
            }
            q[2] += 0.6;
            q[9] = 0.1;
            q
        };
        let centre = board.position(Colour::LightBlue);
        // Before any press there is nowhere else for a random press to go.
        let mut g = Guesses::new();
        let mut q = model();
        g.apply(&mut q, &board, None);
        assert_eq!(q, model());
        assert!((g.random - 0.3).abs() < 1e-12);
        // Its last press was the middle button (light blue), whose neighbours are orange,
        // purple, green and dark blue.
        g.learn(Colour::LightBlue.index());
        let mut q = model();
        g.apply(&mut q, &board, Some(centre));
        assert!(
            (q.iter().sum::<f64>() - 1.0).abs() < 1e-12,
            "nothing is lost"
        );
        assert_eq!(q[9], 0.1, "the looks keep theirs");
        let (same, near) = g.rates();
        assert!((q[4] - (0.3 / 9.0 * (1.0 - same - near) + 0.3 * same)).abs() < 1e-12);
        assert!(
            q[1] > q[0] && (q[1] - q[7]).abs() < 1e-12,
            "the neighbours share theirs"
        );
        assert!(q[2] > 0.6, "what is meant stays meant");
        // One person presses the middle again at random, another one next to it, a third
        // anywhere (the corners): each is learnt, and the press meant teaches nothing.
        let (mut stays, mut near_by, mut anywhere) = (g, g, g);
        for i in 0..30 {
            for (who, c) in [
                (&mut stays, Colour::LightBlue),
                (&mut near_by, [Colour::Orange, Colour::Green][i % 2]),
                (&mut anywhere, [Colour::Red, Colour::Brown][i % 2]),
            ] {
                // It presses the middle button between, as predicted each time (its hand
                // on its last press: the middle before its own, its own before the middle).
                for (c, hand) in [(c, centre), (Colour::LightBlue, board.position(c))] {
                    let mut q = model();
                    who.apply(&mut q, &board, Some(hand));
                    who.learn(c.index());
                }
            }
        }
        assert!(stays.rates().0 > 0.3, "{:?}", stays.rates());
        assert!(near_by.rates().1 > 0.3, "{:?}", near_by.rates());
        let (s, n) = anywhere.rates();
        assert!(
            s < same * 0.7 && n < near * 0.7,
            "{s} {n} against {same} {near}"
        );
        let mut meant = g;
        for _ in 0..30 {
            let mut q = model();
            meant.apply(&mut q, &board, Some(board.position(Colour::Yellow)));
            meant.learn(Colour::Yellow.index());
        }
        let counted: f64 = meant.counts.iter().sum();
        assert!(
            counted < 30.0 * 0.3,
            "{counted}: the meant presses counted as random"
        );
        // A new episode forgets the last button, not the hand.
        let mut next = stays;
        next.last = None;
        assert_eq!(next.rates().0, 0.0);
        assert!(next.rates().1 > 0.0);
    }

    #[test]
    fn a_new_persons_guesses_start_from_what_one_person_before_made_on_average() {
        let person = |counts: [f64; 3]| PersonPosterior {
            guesses: counts.to_vec(),
            ..PersonPosterior::default()
        };
        let people = [person([1.0, 4.0, 0.0]), person([3.0, 0.0, 2.0])];
        let start = Guesses::population(&people.iter().collect::<Vec<_>>());
        assert_eq!(start.counts, [2.0, 2.0, 1.0]);
        assert_eq!(start.last, None);
        assert_eq!(Guesses::population(&[]).counts, [0.0; 3]);
        // A person of a build without them, or of a broken file, is no evidence.
        let none = PersonPosterior::default();
        let one = Guesses::population(&[&none, &people[0]]);
        assert_eq!(one.counts, [1.0, 4.0, 0.0]);
        let bad = PersonPosterior {
            points: vec![([0.5; DIMS], 1.0)],
            memory: vec![1.0; Memory::grid().len()],
            guesses: vec![1.0, -2.0, 0.0],
            ..PersonPosterior::default()
        };
        assert!(bad.check().unwrap_err().contains("guesses"));
        let short = PersonPosterior {
            guesses: vec![1.0],
            ..bad.clone()
        };
        assert!(short.check().unwrap_err().contains("guesses has 1"));
    }

    #[test]
    fn a_ritual_check_after_the_robot_is_learnt_and_explains_only_what_the_model_does_not() {
        let prior = Ritual::new().rate();
        // The model gives the state display 0.1 at the moment; one person always looks.
        let (mut checker, mut presser, mut expected) =
            (Ritual::new(), Ritual::new(), Ritual::new());
        for _ in 0..20 {
            checker.learn(0.1, Ritual::STATE);
            presser.learn(0.1, 0);
            // Where the model itself expects the look, the look is hardly a ritual.
            expected.learn(0.95, Ritual::STATE);
        }
        assert!(checker.rate() > 0.6, "{}", checker.rate());
        assert!(
            presser.rate() < prior * 0.5,
            "{} against {prior}",
            presser.rate()
        );
        assert!(
            expected.rate() < checker.rate() * 0.6,
            "{}",
            expected.rate()
        );
        // Out of its moment it changes nothing; at it, the probabilities still sum to one.
        assert_eq!(Ritual::at(0.3, 0, 0.0), 0.3);
        let r = checker.rate();
        let q = [0.5, 0.2, 0.3];
        let total =
            Ritual::at(q[0], 0, r) + Ritual::at(q[1], 9, r) + Ritual::at(q[2], Ritual::STATE, r);
        assert!((total - 1.0).abs() < 1e-12);
        // It fades between episodes towards the prior.
        let mut faded = checker;
        for _ in 0..30 {
            faded.fade(0.9);
        }
        assert!((faded.rate() - prior).abs() < (checker.rate() - prior).abs() * 0.2);
    }

    /// A simulated session of the default population's first `people`, one habituation
    /// episode and `episodes` more each.
    fn session(people: usize, episodes: usize, seed: u64) -> Vec<crate::record::EpisodeRecord> {
        let config = crate::experiment::SessionConfig {
            habituation_episodes: 1,
            episodes,
            task: crate::TaskGenConfig::default(),
            ..Default::default()
        };
        crate::sim::simulate(&crate::default_population()[..people], &config, seed).unwrap()
    }

    /// The filter's log-loss (nats) of the presses `people` of `model` made at branches of
    /// their own, over a session of `episodes` each, and how many there were.
    fn branch_log_loss(
        config: AdaptiveConfig,
        model: crate::experiment::PopulationModel,
        people: u32,
        episodes: usize,
        seed: u64,
    ) -> (f64, usize) {
        let session = crate::experiment::SessionConfig {
            habituation_episodes: 1,
            episodes,
            task: crate::TaskGenConfig::default(),
            ..Default::default()
        };
        let who = crate::experiment::population(model, people, seed);
        let eps = crate::sim::simulate(&who, &session, seed).unwrap();
        // As `aware eval` and the live filter: the people before are a new person's prior.
        let mut f = crate::belief::BeliefFilter::new(crate::belief::FilterConfig {
            adaptive: config,
            ..Default::default()
        });
        let (mut nats, mut n) = (0.0, 0);
        for ep in &eps {
            f.start_episode_of(ep.participant, &ep.task);
            let mut state = ep.task.start();
            for e in &ep.events {
                if let Event::HumanPress { colour } = e.event {
                    let out = ep.task.outgoing(state);
                    let own = out.len() > 1 && ep.task.actor_at(state) == Some(Actor::Human);
                    if own && out.iter().any(|&x| ep.task.edge(x).colour == colour) {
                        nats -= f.predict()[HumanAction::Press(colour).index()].ln();
                        n += 1;
                    }
                }
                if let Event::Transition { to, .. } = e.event {
                    state = to;
                }
                f.update(e.t_ns, &e.event);
            }
        }
        (nats, n)
    }

    /// (The rule's small prior is learnt by a person alone in about ten branches; the
    /// people before, as a new person's prior, carry it to the next one.)
    #[test]
    fn people_who_take_the_button_nearest_their_hand_are_predicted_better_with_the_rule() {
        use crate::experiment::PopulationModel;
        let off = AdaptiveConfig {
            nearest: false,
            ..AdaptiveConfig::default()
        };
        for seed in [3, 4] {
            let (with, n) = branch_log_loss(
                AdaptiveConfig::default(),
                PopulationModel::Spatial,
                9,
                20,
                seed,
            );
            let (without, m) = branch_log_loss(off.clone(), PopulationModel::Spatial, 9, 20, seed);
            assert_eq!(n, m);
            assert!(n > 100, "only {n} presses at branches");
            assert!(
                with < 0.95 * without,
                "seed {seed}: {with:.1} nats over {n} presses at branches with the rule, \
                 {without:.1} without"
            );
        }
    }

    #[test]
    fn the_choice_of_what_counts_kept_over_events_is_the_one_chosen_afresh() {
        let eps = session(2, 6, 9);
        let mut f = AdaptiveFilter::new(AdaptiveConfig::default());
        let (mut kept, mut moves, mut last) = (0, 0, None);
        for (i, ep) in eps.iter().enumerate() {
            if i == 0 || ep.participant != eps[i - 1].participant {
                f.start_participant();
            }
            f.start_episode(&ep.task);
            for e in &ep.events {
                f.update(e.t_ns, &e.event);
                kept += usize::from(last == Some(f.chosen_from.clone()));
                moves += usize::from(last.as_ref().is_some_and(|l| l.2 != f.moved));
                last = Some(f.chosen_from.clone());
                let mut fresh = f.clone();
                fresh.chosen_from.2 = u64::MAX;
                fresh.choose_active();
                assert_eq!(fresh.active, f.active);
                assert_eq!(fresh.active_memory, f.active_memory);
                assert_eq!(fresh.rows, f.rows);
                assert_eq!(fresh.row_w, f.row_w);
                assert_eq!((fresh.profile_w, fresh.memory_w), (f.profile_w, f.memory_w));
                assert_eq!(fresh.lead, f.lead);
            }
        }
        // Most events keep the choice; the profiles moved (a new person, rejuvenations).
        assert!(kept > 50, "only {kept} events kept the choice");
        assert!(moves >= 2, "the profiles moved {moves} times");
    }

    #[test]
    fn the_deferred_weighing_once_applied_is_every_memory_weighed_at_once() {
        let eps = session(1, 5, 5);
        let mut f = AdaptiveFilter::new(AdaptiveConfig::default());
        f.start_participant();
        let (mut checked, mut worst) = (0, 0.0_f64);
        for ep in &eps {
            f.start_episode(&ep.task);
            for e in &ep.events {
                f.update(e.t_ns, &e.event);
                if !f.deferred.pending {
                    continue;
                }
                // Every memory weighed at once, from what the weighing was given.
                let d = f.deferred.clone();
                let lead = d.lead.unwrap();
                let lik = |k: usize| -> f64 {
                    d.weights
                        .iter()
                        .zip(&d.features)
                        .filter(|(w, _)| **w > 0.0)
                        .map(|(w, x)| {
                            let q =
                                policy_with(&lead.with(f.memories[k]), &Prepared::new(&lead, x), x);
                            w * Ritual::at(f.slips.at(&q, d.action, d.rate), d.action, d.ritual)
                        })
                        .sum()
                };
                let heavy: Vec<usize> = (0..d.before.len())
                    .filter(|&k| d.before[k] >= d.heavy)
                    .collect();
                let liks: Vec<f64> = heavy.iter().map(|&k| lik(k)).collect();
                let mass: f64 = heavy.iter().map(|&k| d.before[k]).sum();
                let mixed = heavy
                    .iter()
                    .zip(&liks)
                    .map(|(&k, l)| d.before[k] * l)
                    .sum::<f64>()
                    / mass;
                let mut expected: Vec<f64> = d.before.iter().map(|w| w * mixed).collect();
                for (&k, l) in heavy.iter().zip(&liks) {
                    expected[k] = d.before[k] * l;
                }
                normalise(&mut expected);
                assert!(!d.outside.is_empty());
                f.apply_deferred();
                for (got, want) in f.memory.iter().zip(&expected) {
                    worst = worst.max((got - want).abs() / want.max(1e-12));
                }
                checked += 1;
            }
        }
        assert!(checked > 20, "only {checked} deferred weighings");
        assert!(worst < 1e-9, "relative error {worst}");
    }
}
