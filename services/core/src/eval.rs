//! Offline evaluation of action prediction (paper III.D): every human action of a set of
//! episodes (each press, mistakes included, and each gathering start) is predicted from the
//! events before it, and predictors are scored by hit rate (argmax = actual), mean likelihood
//! (probability given to the actual action) and log-loss, with bootstrap confidence intervals
//! that resample whole episodes.

use crate::belief::{BeliefFilter, FilterConfig};
use crate::record::EpisodeRecord;
use crate::rules::{Event, GatherKind, HumanAction};
use crate::stats::{self, argmax};
use crate::task::Actor;

/// The kind of a human action, as the paper breaks results down.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ActionKind {
    TaskPress,
    GatherTask,
    GatherState,
    GatherRobot,
}

impl ActionKind {
    pub const ALL: [ActionKind; 4] = [
        ActionKind::TaskPress,
        ActionKind::GatherTask,
        ActionKind::GatherState,
        ActionKind::GatherRobot,
    ];

    pub fn of(a: HumanAction) -> ActionKind {
        match a {
            HumanAction::Press(_) => ActionKind::TaskPress,
            HumanAction::Gather(GatherKind::Task) => ActionKind::GatherTask,
            HumanAction::Gather(GatherKind::State) => ActionKind::GatherState,
            HumanAction::Gather(GatherKind::Robot) => ActionKind::GatherRobot,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            ActionKind::TaskPress => "task press",
            ActionKind::GatherTask => "task gathering",
            ActionKind::GatherState => "state gathering",
            ActionKind::GatherRobot => "robot gathering",
        }
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

/// Where a press was made: where the filter's colour is hardest to call. At a branch the
/// person chooses its way on (which of its own buttons); with one way on the button is
/// given; a wrong button is a mistake (a slip, a guess or a false memory).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PressAt {
    Branch,
    OneWay,
    Wrong,
}

impl PressAt {
    pub const ALL: [PressAt; 3] = [PressAt::Branch, PressAt::OneWay, PressAt::Wrong];

    pub fn name(self) -> &'static str {
        match self {
            PressAt::Branch => "at a branch",
            PressAt::OneWay => "one way on",
            PressAt::Wrong => "a wrong button",
        }
    }

    /// Its name in JSON.
    pub fn key(self) -> &'static str {
        match self {
            PressAt::Branch => "branch",
            PressAt::OneWay => "one_way",
            PressAt::Wrong => "wrong",
        }
    }

    /// The press of `colour` in `state` of `task`.
    pub fn of(
        task: &crate::task::TaskGraph,
        state: crate::task::StateId,
        colour: crate::task::Colour,
    ) -> PressAt {
        let own = task
            .outgoing(state)
            .iter()
            .filter(|&&e| task.edge(e).actor == Actor::Human)
            .count();
        if task.transition(state, Actor::Human, colour).is_none() {
            PressAt::Wrong
        } else if own > 1 {
            PressAt::Branch
        } else {
            PressAt::OneWay
        }
    }
}

/// One human action and what the evaluated predictors said just before it.
#[derive(Debug, Clone, PartialEq)]
pub struct Moment {
    pub participant: u32,
    /// Index of the episode in the evaluated set (for the bootstrap).
    pub episode: usize,
    /// The episode's number in the participant's session (habituation included, from 0).
    pub session_episode: u32,
    /// A habituation episode's action (predicted, to learn from, but usually not scored).
    pub habituation: bool,
    pub t_ns: u64,
    pub actual: HumanAction,
    /// Whose turn it truly was.
    pub turn: Option<Actor>,
    /// The participant's own policy, where the log has it.
    pub oracle: Option<[f64; HumanAction::COUNT]>,
    /// The participant's own α_s (certainty about the state), where the log has it.
    pub own_alpha_s: Option<f64>,
    /// For a press: where it was made.
    pub press_at: Option<PressAt>,
    /// The kind of the person's previous action in the episode (`None` for its first).
    pub previous: Option<ActionKind>,
    /// Who made the episode's last move before this action (`None` before any).
    pub last_mover: Option<Actor>,
}

/// Runs `config`'s filter over `episodes` and returns, for every human action, the filter's
/// prediction just before it.
pub fn filter_predictions(
    episodes: &[EpisodeRecord],
    config: &FilterConfig,
) -> Vec<[f64; HumanAction::COUNT]> {
    let mut filter = BeliefFilter::new(config.clone());
    let mut out = Vec::new();
    for ep in episodes {
        filter.start_episode_of(ep.participant, &ep.task);
        for e in &ep.events {
            if action_of(&e.event).is_some() {
                out.push(filter.predict());
            }
            filter.update(e.t_ns, &e.event);
        }
    }
    out
}

/// A predictor that follows the stream as the filter does: one participant's session at a
/// time, each episode's events in order, predicting the next human action after each.
pub trait OnlinePredictor {
    /// A new participant's session begins (what was learnt of the previous one is kept only
    /// as far as the predictor learns across people).
    fn start_participant(&mut self, participant: u32);
    fn start_episode(&mut self, task: &crate::task::TaskGraph);
    fn update(&mut self, t_ns: u64, event: &Event);
    fn predict(&self) -> [f64; HumanAction::COUNT];
    /// The prediction for an action that comes at `t_ns` (after the last event; what it is,
    /// not yet known): by default the prediction at the last event.
    fn predict_at(&self, _t_ns: u64) -> [f64; HumanAction::COUNT] {
        self.predict()
    }
}

/// Runs `predictor` over `episodes` (in order; a change of participant starts a new session)
/// and returns its prediction just before every human action, aligned with [`moments`].
pub fn online_predictions(
    episodes: &[EpisodeRecord],
    predictor: &mut dyn OnlinePredictor,
) -> Vec<[f64; HumanAction::COUNT]> {
    let mut out = Vec::new();
    let mut current = None;
    for ep in episodes {
        if current != Some(ep.participant) {
            predictor.start_participant(ep.participant);
            current = Some(ep.participant);
        }
        predictor.start_episode(&ep.task);
        for e in &ep.events {
            if action_of(&e.event).is_some() {
                out.push(predictor.predict_at(e.t_ns));
            }
            predictor.update(e.t_ns, &e.event);
        }
    }
    out
}

/// The ideal observer of each participant whose true model and parameters are known
/// (`params`), over `episodes`; `None` if a participant's are not.
pub fn ideal_predictions(
    episodes: &[EpisodeRecord],
    params: &std::collections::BTreeMap<u32, crate::people::PersonParams>,
    config: crate::ideal::IdealConfig,
) -> Option<Vec<[f64; HumanAction::COUNT]>> {
    struct Ideal<'a> {
        params: &'a std::collections::BTreeMap<u32, crate::people::PersonParams>,
        config: crate::ideal::IdealConfig,
        observer: Option<crate::ideal::IdealObserver>,
    }
    impl OnlinePredictor for Ideal<'_> {
        fn start_participant(&mut self, participant: u32) {
            self.observer = self
                .params
                .get(&participant)
                .map(|p| crate::ideal::IdealObserver::new(p, participant, self.config));
        }
        fn start_episode(&mut self, task: &crate::task::TaskGraph) {
            if let Some(o) = self.observer.as_mut() {
                o.start_episode(task);
            }
        }
        fn update(&mut self, t_ns: u64, event: &Event) {
            if let Some(o) = self.observer.as_mut() {
                o.update(t_ns, event);
            }
        }
        fn predict(&self) -> [f64; HumanAction::COUNT] {
            self.observer
                .as_ref()
                .map_or([0.0; HumanAction::COUNT], |o| o.predict())
        }
        fn predict_at(&self, t_ns: u64) -> [f64; HumanAction::COUNT] {
            match self.observer.as_ref() {
                Some(o) if self.config.at_action => o.predict_at(t_ns),
                Some(o) => o.predict(),
                None => [0.0; HumanAction::COUNT],
            }
        }
    }
    if episodes
        .iter()
        .any(|e| !params.contains_key(&e.participant))
    {
        return None;
    }
    let mut ideal = Ideal {
        params,
        config,
        observer: None,
    };
    Some(online_predictions(episodes, &mut ideal))
}

impl OnlinePredictor for crate::belief::adaptive::AdaptiveFilter {
    fn start_participant(&mut self, _participant: u32) {
        crate::belief::adaptive::AdaptiveFilter::start_participant(self);
    }
    fn start_episode(&mut self, task: &crate::task::TaskGraph) {
        crate::belief::adaptive::AdaptiveFilter::start_episode(self, task);
    }
    fn update(&mut self, t_ns: u64, event: &Event) {
        crate::belief::adaptive::AdaptiveFilter::update(self, t_ns, event);
    }
    fn predict(&self) -> [f64; HumanAction::COUNT] {
        crate::belief::adaptive::AdaptiveFilter::predict(self)
    }
}

/// Each participant's session of `episodes` (its episodes in order), the participants in the
/// order they come.
fn sessions(episodes: &[EpisodeRecord]) -> Vec<(u32, Vec<EpisodeRecord>)> {
    let mut ids: Vec<u32> = episodes.iter().map(|e| e.participant).collect();
    ids.dedup();
    ids.iter()
        .map(|&id| {
            let eps = episodes
                .iter()
                .filter(|e| e.participant == id)
                .cloned()
                .collect();
            (id, eps)
        })
        .collect()
}

/// −ln p, with p floored at 1e-12: what an action costs a predictor that gave it `p`.
pub fn nats(p: f64) -> f64 {
    -p.max(1e-12).ln()
}

/// What each participant of some episodes turned out to be, to the adaptive filter that
/// followed it from the design prior alone: its posterior, model-free component and ways of
/// choosing at the end of its session. From these, a population prior for a participant is
/// fitted to the *other* participants (leave-one-participant-out).
#[derive(Debug, Clone, Default)]
pub struct Ends {
    ends: Vec<(u32, crate::belief::adaptive::PersonPosterior)>,
}

impl Ends {
    /// Follows every participant of `episodes` with a fresh filter of `config`.
    pub fn of(
        episodes: &[EpisodeRecord],
        config: &crate::belief::adaptive::AdaptiveConfig,
    ) -> Ends {
        use crate::belief::adaptive::AdaptiveFilter;
        let ends = sessions(episodes)
            .iter()
            .map(|(id, eps)| {
                let mut f = AdaptiveFilter::new(config.clone());
                let _ = online_predictions(eps, &mut f);
                (*id, f.posterior_points())
            })
            .collect();
        Ends { ends }
    }

    /// These and a pilot cohort's (people who are never the one predicted: their ids are
    /// set apart from every participant's).
    pub fn with_pilot(self, pilot: &Ends) -> Ends {
        self.with_people(pilot.ends.iter().map(|(_, e)| e))
    }

    /// These and `people` from elsewhere (a population prior's file), never the one
    /// predicted.
    pub fn with_people<'a>(
        mut self,
        people: impl IntoIterator<Item = &'a crate::belief::adaptive::PersonPosterior>,
    ) -> Ends {
        self.ends
            .extend(people.into_iter().map(|e| (u32::MAX, e.clone())));
        self
    }

    /// Each person with what they turned out to be, in the order they came.
    pub fn people(&self) -> &[(u32, crate::belief::adaptive::PersonPosterior)] {
        &self.ends
    }

    /// Everybody's but `participant`'s.
    pub fn others(&self, participant: u32) -> Vec<crate::belief::adaptive::PersonPosterior> {
        self.ends
            .iter()
            .filter(|(id, _)| *id != participant)
            .map(|(_, e)| e.clone())
            .collect()
    }
}

/// The adaptive filter's predictions over `episodes`, each participant starting from a
/// population prior fitted to the *other* participants (leave-one-participant-out: their
/// [`Ends`]).
pub fn adaptive_predictions_lopo(
    episodes: &[EpisodeRecord],
    config: &crate::belief::adaptive::AdaptiveConfig,
    ends: &Ends,
) -> Vec<[f64; HumanAction::COUNT]> {
    use crate::belief::adaptive::AdaptiveFilter;
    let mut out = Vec::new();
    for (id, eps) in sessions(episodes) {
        let mut f = AdaptiveFilter::new(config.clone());
        f.set_population(&ends.others(id));
        out.extend(online_predictions(&eps, &mut f));
    }
    out
}

/// The adaptive filter's profile of a simulated participant whose model it can express (the
/// memory-limited generator's, `participant.rs`): its costs, values, rationality, lapses,
/// learning, memory and the half-life class nearest its own; `None` for another model.
pub fn known_profile(
    params: &crate::people::PersonParams,
) -> Option<crate::belief::adaptive::Profile> {
    use crate::belief::adaptive::{HALF_LIVES_S, Memory, Profile};
    let crate::people::PersonParams::MemoryLimited(t) = params else {
        return None;
    };
    let half_life = (0..HALF_LIVES_S.len())
        .min_by(|&a, &b| {
            let d = |i: usize| (HALF_LIVES_S[i] - t.memory_half_life_s).abs();
            d(a).total_cmp(&d(b))
        })
        .unwrap_or(0);
    let p = Profile {
        cost_task: t.cost_task,
        cost_state: t.cost_state,
        cost_robot: t.cost_robot,
        value_plan: t.plan_value,
        value_track: t.track_value,
        value_state: t.state_value,
        wait_factor: t.wait_cost_factor,
        beta: t.beta,
        lapse: t.lapse_p,
        learn_preview: t.preview_encode_p,
        learn_task: t.task_encode_p,
        chain: 0.0,
        ..Profile::at(&[0.5; crate::belief::adaptive::DIMS])
    };
    Some(p.with(Memory {
        n_mem: t.n_mem,
        half_life,
        encode_s: 0.0,
    }))
}

/// The adaptive filter with the `parts` of each participant's true parameters fixed
/// ([`AdaptiveFilter::pin_parts`], [`known_profile`]) over `episodes`, the rest learnt. With
/// every part ([`Part::ALL`]) what is left of its gap to the ideal observer is its person
/// model's, not its learning's; with one, what the learning of that part costs. The rest
/// starts from the other participants' [`Ends`], as [`adaptive_predictions_lopo`] does.
/// `None` if a participant's model is not one it can express.
///
/// [`AdaptiveFilter::pin_parts`]: crate::belief::adaptive::AdaptiveFilter::pin_parts
/// [`Part::ALL`]: crate::belief::adaptive::Part::ALL
pub fn known_params_predictions(
    episodes: &[EpisodeRecord],
    params: &std::collections::BTreeMap<u32, crate::people::PersonParams>,
    config: &crate::belief::adaptive::AdaptiveConfig,
    ends: &Ends,
    parts: &[crate::belief::adaptive::Part],
) -> Option<Vec<[f64; HumanAction::COUNT]>> {
    let profiles = known_profiles(episodes, params)?;
    Some(pinned_predictions(episodes, config, profiles, ends, parts))
}

/// Every participant's [`known_profile`]; `None` if one's model is not one the filter can
/// express (or its parameters are not known).
pub fn known_profiles(
    episodes: &[EpisodeRecord],
    params: &std::collections::BTreeMap<u32, crate::people::PersonParams>,
) -> Option<std::collections::BTreeMap<u32, crate::belief::adaptive::Profile>> {
    let mut profiles = std::collections::BTreeMap::new();
    for ep in episodes {
        let p = known_profile(params.get(&ep.participant)?)?;
        profiles.insert(ep.participant, p);
    }
    Some(profiles)
}

/// The adaptive filter over `episodes` with the `parts` of each participant's profile fixed
/// on the one `profiles` names ([`AdaptiveFilter::pin_parts`]; learnt as always where it
/// names none), each participant's population prior fitted to the others' `ends`.
///
/// [`AdaptiveFilter::pin_parts`]: crate::belief::adaptive::AdaptiveFilter::pin_parts
fn pinned_predictions(
    episodes: &[EpisodeRecord],
    config: &crate::belief::adaptive::AdaptiveConfig,
    profiles: std::collections::BTreeMap<u32, crate::belief::adaptive::Profile>,
    ends: &Ends,
    parts: &[crate::belief::adaptive::Part],
) -> Vec<[f64; HumanAction::COUNT]> {
    use crate::belief::adaptive::{AdaptiveFilter, Part, Profile};
    struct Pinned<'a> {
        filter: AdaptiveFilter,
        profiles: std::collections::BTreeMap<u32, Profile>,
        ends: &'a Ends,
        parts: &'a [Part],
    }
    impl OnlinePredictor for Pinned<'_> {
        fn start_participant(&mut self, participant: u32) {
            self.filter.set_population(&self.ends.others(participant));
            self.filter.start_participant();
            if let Some(p) = self.profiles.get(&participant) {
                self.filter.pin_parts(*p, self.parts);
            }
        }
        fn start_episode(&mut self, task: &crate::task::TaskGraph) {
            self.filter.start_episode(task);
        }
        fn update(&mut self, t_ns: u64, event: &Event) {
            self.filter.update(t_ns, event);
        }
        fn predict(&self) -> [f64; HumanAction::COUNT] {
            self.filter.predict()
        }
    }
    let mut pinned = Pinned {
        filter: AdaptiveFilter::new(config.clone()),
        profiles,
        ends,
        parts,
    };
    online_predictions(episodes, &mut pinned)
}

/// What [`best_fixed_predictions`] gives for every action of the participants, in order.
#[derive(Debug, Clone, Default)]
pub struct FixedProfiles {
    /// The filter pinned on each person's best of the profiles tried (in-sample).
    pub best: Vec<[f64; HumanAction::COUNT]>,
    /// The Bayesian mixture of the same pinned filters: each weighed, from a uniform prior,
    /// by its probability of the person's actions before this one (online: no hindsight).
    pub bayes: Vec<[f64; HumanAction::COUNT]>,
}

/// For each participant of `episodes`, the adaptive filter pinned on the best of `n` fixed
/// profiles (the points of a design of `n` over the unit cube, each with a memory of the grid
/// in turn), best by the log-loss of that participant's own actions that
/// `scored` keeps: chosen in-sample, so an optimistic bound of what learning the person
/// could reach with this person model, for any population (no true parameters needed).
/// What separates it from the filter is the learning's; from the ideal observer, the
/// model's. Beside it, the exact Bayesian mixture of the same `n` pinned filters: what
/// learning over those profiles reaches without hindsight (on every participant's actions
/// its log-loss is at most the best one's plus ln `n`, the price of not knowing which).
/// The rest starts from the other participants' [`Ends`]. `tried` is told each
/// participant's number and the candidates' count as it goes.
pub fn best_fixed_predictions(
    episodes: &[EpisodeRecord],
    config: &crate::belief::adaptive::AdaptiveConfig,
    ends: &Ends,
    n: usize,
    scored: &dyn Fn(&Moment) -> bool,
    tried: &dyn Fn(u32, usize),
) -> FixedProfiles {
    let points = crate::belief::adaptive::Profile::design_points(n.max(1));
    let grid = crate::belief::adaptive::Memory::grid();
    let mut out = FixedProfiles::default();
    for (id, eps) in sessions(episodes) {
        let ms = moments(&eps);
        let mut best: Option<(f64, Vec<[f64; HumanAction::COUNT]>)> = None;
        // The mixture at each action: Σ wᵢ·predᵢ and Σ wᵢ, scaled by the largest log-weight
        // met so far at that action (wᵢ = Π of candidate i's probabilities of the actions
        // before it).
        let mut mix = vec![([0.0; HumanAction::COUNT], 0.0, f64::NEG_INFINITY); ms.len()];
        for (i, u) in points.iter().enumerate() {
            let p = crate::belief::adaptive::Profile::at(u).with(grid[i % grid.len()]);
            let preds = pinned_predictions(
                &eps,
                config,
                [(id, p)].into(),
                ends,
                &crate::belief::adaptive::Part::ALL,
            );
            // Its log-weight before each action, and its loss on the scored ones.
            let (mut log_w, mut loss) = (0.0, 0.0);
            for ((m, q), (sum, den, scale)) in ms.iter().zip(&preds).zip(mix.iter_mut()) {
                if log_w > *scale {
                    let f = (*scale - log_w).exp();
                    sum.iter_mut().for_each(|v| *v *= f);
                    *den *= f;
                    *scale = log_w;
                }
                let w = (log_w - *scale).exp();
                for (v, x) in sum.iter_mut().zip(q) {
                    *v += w * x;
                }
                *den += w;
                let cost = nats(q[m.actual.index()]);
                log_w -= cost;
                if scored(m) {
                    loss += cost;
                }
            }
            // The first of the least, as the points are listed.
            if best.as_ref().is_none_or(|b| loss < b.0) {
                best = Some((loss, preds));
            }
        }
        tried(id, points.len());
        out.best
            .extend(best.map_or_else(|| vec![[0.0; HumanAction::COUNT]; ms.len()], |b| b.1));
        out.bayes.extend(mix.iter().map(|(sum, den, _)| {
            let d = den.max(1e-300);
            std::array::from_fn(|a| sum[a] / d)
        }));
    }
    out
}

/// A hand-written rule predictor, the non-filter baseline a careful person would write down:
/// at the human's turn, after it looked at the task or the state (or at an episode's start
/// with few buttons to go) it presses the next button of a shortest way on, else it looks
/// at the state (or, early in the episode, at the task); while the robot moves at a branch it
/// looks at the robot, otherwise at the state.
pub fn rule_predictions(episodes: &[EpisodeRecord]) -> Vec<[f64; HumanAction::COUNT]> {
    let mut out = Vec::new();
    for ep in episodes {
        let task = &ep.task;
        let presses = task.own_presses();
        let mut state = task.start();
        let mut looked = false;
        let mut moving = false;
        let mut steps = 0usize;
        for e in &ep.events {
            if action_of(&e.event).is_some() {
                let mut p = [0.01; HumanAction::COUNT];
                match task.actor_at(state) {
                    Some(Actor::Human) => {
                        let short = task.outgoing(state).iter().copied().find(|&x| {
                            let edge = task.edge(x);
                            presses[edge.to.index()] + 1 == presses[state.index()]
                        });
                        let next = short.or_else(|| task.outgoing(state).first().copied());
                        let early = steps == 0 && presses[state.index()] <= 2;
                        if looked || early {
                            if let Some(x) = next {
                                p[task.edge(x).colour.index()] = 0.7;
                            }
                            p[10] = 0.15;
                            p[9] = 0.1;
                        } else if steps == 0 {
                            p[9] = 0.5;
                            p[10] = 0.3;
                        } else {
                            p[10] = 0.5;
                            p[9] = 0.3;
                        }
                    }
                    Some(Actor::Robot) => {
                        if moving && task.outgoing(state).len() > 1 {
                            p[11] = 0.6;
                            p[10] = 0.2;
                        } else {
                            p[10] = 0.5;
                            p[9] = 0.3;
                        }
                    }
                    None => p[10] = 0.8,
                }
                let total: f64 = p.iter().sum();
                out.push(p.map(|x| x / total));
            }
            match e.event {
                Event::GatherDisplay { kind } | Event::Shown { kind }
                    if kind != GatherKind::Robot =>
                {
                    looked = true
                }
                Event::RobotMotionStart { .. } => moving = true,
                Event::Transition { to, actor, .. } => {
                    state = to;
                    moving = false;
                    steps += 1;
                    looked = looked && actor == Actor::Human;
                }
                _ => {}
            }
        }
    }
    out
}

/// The human action an event is, if it is one.
pub fn action_of(event: &Event) -> Option<HumanAction> {
    match *event {
        Event::HumanPress { colour } => Some(HumanAction::Press(colour)),
        Event::GatherStart { kind } => Some(HumanAction::Gather(kind)),
        _ => None,
    }
}

/// Every human action of `episodes`, in order, with its context.
pub fn moments(episodes: &[EpisodeRecord]) -> Vec<Moment> {
    let mut out = Vec::new();
    for (i, ep) in episodes.iter().enumerate() {
        let mut state = ep.task.start();
        let mut previous = None;
        let mut last_mover = None;
        for e in &ep.events {
            if let Some(actual) = action_of(&e.event) {
                out.push(Moment {
                    participant: ep.participant,
                    episode: i,
                    session_episode: ep.index,
                    habituation: ep.habituation,
                    t_ns: e.t_ns,
                    actual,
                    turn: ep.task.actor_at(state),
                    oracle: e.decision.as_ref().map(|d| d.policy),
                    own_alpha_s: e
                        .decision
                        .as_ref()
                        .filter(|d| !d.belief.states.is_empty())
                        .map(|d| d.belief.alpha_s),
                    press_at: match actual {
                        HumanAction::Press(c) => Some(PressAt::of(&ep.task, state, c)),
                        HumanAction::Gather(_) => None,
                    },
                    previous,
                    last_mover,
                });
                previous = Some(ActionKind::of(actual));
            }
            if let Event::Transition { to, actor, .. } = e.event {
                state = to;
                last_mover = Some(actor);
            }
        }
    }
    out
}

/// Frequency baselines fitted on the evaluated actions themselves (as the paper's are).
pub fn frequency_predictions(moments: &[Moment], by_turn: bool) -> Vec<[f64; HumanAction::COUNT]> {
    let slot = |m: &Moment| -> usize {
        if !by_turn {
            0
        } else {
            match m.turn {
                Some(Actor::Human) => 0,
                Some(Actor::Robot) => 1,
                None => 2,
            }
        }
    };
    let mut counts = [[0.0f64; HumanAction::COUNT]; 3];
    for m in moments {
        counts[slot(m)][m.actual.index()] += 1.0;
    }
    for row in counts.iter_mut() {
        let total: f64 = row.iter().sum();
        if total > 0.0 {
            for v in row.iter_mut() {
                *v /= total;
            }
        }
    }
    moments.iter().map(|m| counts[slot(m)]).collect()
}

/// Below this probability an action counts as one the predictor did not explain.
pub const UNEXPLAINED: f64 = 1e-6;

/// Hit rate, likelihood and log-loss of one predictor over some moments.
#[derive(Debug, Clone, PartialEq)]
pub struct Score {
    pub n: usize,
    pub hit_rate: f64,
    pub likelihood: f64,
    /// Mean −ln p(actual), with p floored at 1e-12.
    pub log_loss: f64,
    /// How many actions it gave less than [`UNEXPLAINED`]: for the ideal observer, actions its
    /// model cannot explain (a model whose reported policy leaves out what it samples).
    pub unexplained: usize,
    /// Bootstrap 95% intervals (resampling episodes).
    pub hit_rate_ci: (f64, f64),
    pub likelihood_ci: (f64, f64),
}

/// Scores `predictions` (aligned with `moments`) on the moments `include` keeps.
pub fn score(
    moments: &[Moment],
    predictions: &[[f64; HumanAction::COUNT]],
    include: impl Fn(&Moment) -> bool,
    bootstrap: usize,
    seed: u64,
) -> Score {
    // Per episode sums, for the bootstrap.
    let episodes = moments.iter().map(|m| m.episode + 1).max().unwrap_or(0);
    let mut hits = vec![0.0; episodes];
    let mut lik = vec![0.0; episodes];
    let mut count = vec![0.0; episodes];
    let (mut h, mut l, mut ll, mut n, mut unexplained) = (0.0, 0.0, 0.0, 0usize, 0usize);
    for (m, p) in moments.iter().zip(predictions) {
        if !include(m) {
            continue;
        }
        let a = m.actual.index();
        let hit = f64::from(u8::from(argmax(p) == a));
        h += hit;
        l += p[a];
        ll += nats(p[a]);
        n += 1;
        unexplained += usize::from(p[a] < UNEXPLAINED);
        hits[m.episode] += hit;
        lik[m.episode] += p[a];
        count[m.episode] += 1.0;
    }
    let used: Vec<usize> = (0..episodes).filter(|&i| count[i] > 0.0).collect();
    let [hit_rate_ci, likelihood_ci] =
        stats::grouped_ratio_ci(&used, [&hits, &lik], &count, bootstrap, seed);
    let nf = n.max(1) as f64;
    Score {
        n,
        hit_rate: h / nf,
        likelihood: l / nf,
        log_loss: ll / nf,
        unexplained,
        hit_rate_ci,
        likelihood_ci,
    }
}

/// A slice of the actions, for finding where a predictor loses to another: the kind of the
/// person's previous action, the kind of this one, and who moved last.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Slice {
    pub previous: Option<ActionKind>,
    pub kind: ActionKind,
    pub last_mover: Option<Actor>,
}

impl Slice {
    pub fn of(m: &Moment) -> Slice {
        Slice {
            previous: m.previous,
            kind: ActionKind::of(m.actual),
            last_mover: m.last_mover,
        }
    }

    /// E.g. `task gathering → task press, after the robot`.
    pub fn describe(self) -> String {
        let after = match self.last_mover {
            None => "before any move",
            Some(Actor::Human) => "after the person's move",
            Some(Actor::Robot) => "after the robot's move",
        };
        format!(
            "{} → {}, {after}",
            self.previous.map_or("start", ActionKind::name),
            self.kind.name()
        )
    }
}

/// Per slice of the moments `include` keeps: the number of actions and each predictor's
/// summed −ln p(actual) (floored as in [`score`]). `predictions[j]` is predictor j's, aligned
/// with `moments`. Sorted by slice.
pub fn slice_nats(
    moments: &[Moment],
    predictions: &[&[[f64; HumanAction::COUNT]]],
    include: impl Fn(&Moment) -> bool,
) -> Vec<(Slice, usize, Vec<f64>)> {
    let mut by: std::collections::BTreeMap<Slice, (usize, Vec<f64>)> = Default::default();
    for (i, m) in moments.iter().enumerate() {
        if !include(m) {
            continue;
        }
        let (n, sums) = by
            .entry(Slice::of(m))
            .or_insert_with(|| (0, vec![0.0; predictions.len()]));
        *n += 1;
        for (sum, p) in sums.iter_mut().zip(predictions) {
            *sum += nats(p[i][m.actual.index()]);
        }
    }
    by.into_iter().map(|(s, (n, sums))| (s, n, sums)).collect()
}

/// Counts of (actual kind, predicted kind) of the argmax prediction.
pub fn confusion(moments: &[Moment], predictions: &[[f64; HumanAction::COUNT]]) -> [[usize; 4]; 4] {
    let mut m = [[0usize; 4]; 4];
    for (moment, p) in moments.iter().zip(predictions) {
        let predicted =
            HumanAction::from_index(argmax(p)).map_or(ActionKind::TaskPress, ActionKind::of);
        m[ActionKind::of(moment.actual).index()][predicted.index()] += 1;
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::{SessionConfig, default_population};
    use crate::sim::simulate;

    #[test]
    fn a_press_is_placed_at_a_branch_on_the_one_way_on_or_on_a_wrong_button() {
        use crate::task::{Colour, StateId, TaskGraph};
        let single = TaskGraph::single_press();
        let start = single.start();
        let way = single.edge(single.outgoing(start)[0]).colour;
        assert_eq!(PressAt::of(&single, start, way), PressAt::OneWay);
        let other = Colour::ALL.into_iter().find(|&c| c != way).unwrap();
        assert_eq!(PressAt::of(&single, start, other), PressAt::Wrong);
        // A generated task's human branch: each of its buttons is a press at a branch.
        let task = crate::generate::generate_task(1, &Default::default()).unwrap();
        let branch = (0..task.n_states())
            .map(|s| StateId(s as u16))
            .find(|&s| {
                task.outgoing(s)
                    .iter()
                    .filter(|&&e| task.edge(e).actor == Actor::Human)
                    .count()
                    > 1
            })
            .expect("the default task has a branch of the human's");
        for &e in task.outgoing(branch) {
            assert_eq!(
                PressAt::of(&task, branch, task.edge(e).colour),
                PressAt::Branch
            );
        }
        // Every simulated press is placed, and no gathering is.
        let config = SessionConfig {
            habituation_episodes: 0,
            episodes: 3,
            ..Default::default()
        };
        let eps = simulate(&default_population()[..2], &config, 3).unwrap();
        for m in moments(&eps) {
            assert_eq!(
                m.press_at.is_some(),
                matches!(m.actual, HumanAction::Press(_)),
                "{m:?}"
            );
        }
    }

    #[test]
    fn a_perfect_predictor_scores_one_and_a_uniform_one_a_twelfth() {
        let config = SessionConfig {
            habituation_episodes: 0,
            episodes: 3,
            ..Default::default()
        };
        let eps = simulate(&default_population()[..2], &config, 3).unwrap();
        let ms = moments(&eps);
        assert!(!ms.is_empty());
        let perfect: Vec<_> = ms
            .iter()
            .map(|m| {
                let mut p = [0.0; 12];
                p[m.actual.index()] = 1.0;
                p
            })
            .collect();
        let s = score(&ms, &perfect, |_| true, 200, 1);
        assert_eq!((s.hit_rate, s.likelihood, s.n), (1.0, 1.0, ms.len()));
        assert_eq!(s.hit_rate_ci, (1.0, 1.0));
        let uniform = vec![[1.0 / 12.0; 12]; ms.len()];
        let s = score(&ms, &uniform, |_| true, 200, 1);
        assert!((s.likelihood - 1.0 / 12.0).abs() < 1e-12);
        assert!((s.log_loss - 12f64.ln()).abs() < 1e-9);
        assert_eq!(s.unexplained, 0);
        // A predictor that gives the actual action no chance leaves it unexplained.
        let blind: Vec<_> = ms
            .iter()
            .map(|m| {
                let mut p = [1.0 / 11.0; 12];
                p[m.actual.index()] = 0.0;
                p
            })
            .collect();
        let s = score(&ms, &blind, |_| true, 0, 1);
        assert_eq!(s.unexplained, ms.len());
        let c = confusion(&ms, &perfect);
        let diagonal: usize = (0..4).map(|i| c[i][i]).sum();
        assert_eq!(diagonal, ms.len());
    }

    #[test]
    fn the_frequency_baseline_predicts_the_most_frequent_action() {
        let config = SessionConfig {
            habituation_episodes: 0,
            episodes: 4,
            ..Default::default()
        };
        let eps = simulate(&default_population(), &config, 2).unwrap();
        let ms = moments(&eps);
        let f = frequency_predictions(&ms, false);
        let mut counts = [0usize; 12];
        for m in &ms {
            counts[m.actual.index()] += 1;
        }
        let top = (0..12)
            .max_by_key(|&i| (counts[i], std::cmp::Reverse(i)))
            .unwrap();
        let s = score(&ms, &f, |_| true, 0, 1);
        assert!((s.hit_rate - counts[top] as f64 / ms.len() as f64).abs() < 1e-12);
    }

    #[test]
    fn the_slices_split_the_log_loss_by_the_previous_action_and_the_last_mover() {
        let config = SessionConfig {
            habituation_episodes: 0,
            episodes: 3,
            ..Default::default()
        };
        let eps = simulate(&default_population(), &config, 2).unwrap();
        let ms = moments(&eps);
        // Each episode's first action has no previous one; a move of the person's own comes
        // after a press of it.
        for (i, m) in ms.iter().enumerate() {
            let first = i == 0 || ms[i - 1].episode != m.episode;
            assert_eq!(m.previous.is_none(), first);
            if !first {
                assert_eq!(m.previous, Some(ActionKind::of(ms[i - 1].actual)));
            }
            if m.last_mover == Some(Actor::Human) {
                assert!(!first);
            }
        }
        assert!(ms.iter().any(|m| m.last_mover == Some(Actor::Robot)));
        let uniform = vec![[1.0 / 12.0; 12]; ms.len()];
        let f = frequency_predictions(&ms, true);
        let slices = slice_nats(&ms, &[&uniform, &f], |_| true);
        // The slices partition the actions, and their nats sum to the whole log-loss.
        let n: usize = slices.iter().map(|s| s.1).sum();
        assert_eq!(n, ms.len());
        let whole = score(&ms, &f, |_| true, 0, 1).log_loss * ms.len() as f64;
        let summed: f64 = slices.iter().map(|s| s.2[1]).sum();
        assert!((whole - summed).abs() < 1e-6 * whole, "{whole} vs {summed}");
        for (slice, n, nats) in &slices {
            assert!((nats[0] - *n as f64 * 12f64.ln()).abs() < 1e-9);
            assert!(!slice.describe().is_empty());
        }
        assert!(slices.windows(2).all(|w| w[0].0 < w[1].0));
    }

    #[test]
    fn the_best_fixed_profile_is_the_one_of_those_tried_that_predicted_the_person_best() {
        use crate::belief::adaptive::{AdaptiveConfig, Memory, Profile};
        let config = SessionConfig {
            habituation_episodes: 1,
            episodes: 2,
            ..Default::default()
        };
        let people = &default_population()[..2];
        let eps = simulate(people, &config, 4).unwrap();
        let scored = |m: &Moment| !m.habituation;
        let adaptive = AdaptiveConfig::default();
        let ends = Ends::of(&eps, &adaptive);
        // The population prior of a participant leaves it out: the other one's end alone,
        // as a fresh filter of that one alone ends.
        let (first, second) = (people[0].id, people[1].id);
        let alone: Vec<EpisodeRecord> = eps
            .iter()
            .filter(|e| e.participant == second)
            .cloned()
            .collect();
        let mut f = crate::belief::adaptive::AdaptiveFilter::new(adaptive.clone());
        let _ = online_predictions(&alone, &mut f);
        assert_eq!(ends.others(first), vec![f.posterior_points()]);
        assert_eq!(ends.others(second).len(), 1);
        assert_ne!(ends.others(second), ends.others(first));
        let fixed = best_fixed_predictions(&eps, &adaptive, &ends, 3, &scored, &|_, _| {});
        let best = fixed.best;
        let ms = moments(&eps);
        assert_eq!(best.len(), ms.len());
        assert_eq!(fixed.bayes.len(), ms.len());
        let loss = |preds: &[[f64; 12]], id: u32| -> f64 {
            ms.iter()
                .zip(preds)
                .filter(|(m, _)| m.participant == id && scored(m))
                .map(|(m, q)| nats(q[m.actual.index()]))
                .sum()
        };
        let points = Profile::design_points(3);
        let grid = Memory::grid();
        for spec in people {
            let tried: Vec<f64> = (0..3)
                .map(|i| {
                    let p = Profile::at(&points[i]).with(grid[i % grid.len()]);
                    loss(
                        &pinned_predictions(
                            &eps,
                            &adaptive,
                            [(spec.id, p)].into(),
                            &ends,
                            &crate::belief::adaptive::Part::ALL,
                        ),
                        spec.id,
                    )
                })
                .collect();
            let least = tried.iter().copied().fold(f64::INFINITY, f64::min);
            assert_eq!(loss(&best, spec.id), least, "{tried:?}");
            // The candidates differ: the choice is a real one.
            assert!(tried.iter().any(|&l| l != least), "{tried:?}");
        }
    }

    #[test]
    fn the_bayesian_mixture_of_fixed_profiles_costs_at_most_ln_n_more_than_any_of_them() {
        use crate::belief::adaptive::{AdaptiveConfig, Memory, Part, Profile};
        let config = SessionConfig {
            habituation_episodes: 1,
            episodes: 3,
            ..Default::default()
        };
        let people = &default_population()[..2];
        let eps = simulate(people, &config, 6).unwrap();
        let adaptive = AdaptiveConfig::default();
        let ends = Ends::of(&eps, &adaptive);
        let n = 4;
        let fixed = best_fixed_predictions(&eps, &adaptive, &ends, n, &|_| true, &|_, _| {});
        let ms = moments(&eps);
        let (points, grid) = (Profile::design_points(n), Memory::grid());
        // Over all of a participant's actions (the mixture learns from every one).
        let loss = |preds: &[[f64; 12]], id: u32| -> f64 {
            ms.iter()
                .zip(preds)
                .filter(|(m, _)| m.participant == id)
                .map(|(m, q)| nats(q[m.actual.index()]))
                .sum()
        };
        for spec in people {
            let candidates: Vec<Vec<[f64; 12]>> = (0..n)
                .map(|i| {
                    let p = Profile::at(&points[i]).with(grid[i % grid.len()]);
                    pinned_predictions(&eps, &adaptive, [(spec.id, p)].into(), &ends, &Part::ALL)
                })
                .collect();
            let mixed = loss(&fixed.bayes, spec.id);
            let each: Vec<f64> = candidates.iter().map(|c| loss(c, spec.id)).collect();
            let least = each.iter().copied().fold(f64::INFINITY, f64::min);
            let most = each.iter().copied().fold(0.0, f64::max);
            // Bayes' price of not knowing which: at most ln n over the best, and it beats
            // the worst (the weights move to the ones that predict).
            assert!(
                mixed <= least + (n as f64).ln() + 1e-9,
                "{mixed} vs {each:?}"
            );
            assert!(mixed < most, "{mixed} vs {each:?}");
            // At the participant's first action the weights are still uniform: the mean.
            let first = ms.iter().position(|m| m.participant == spec.id).unwrap();
            for a in 0..12 {
                let mean = candidates.iter().map(|c| c[first][a]).sum::<f64>() / n as f64;
                assert!((fixed.bayes[first][a] - mean).abs() < 1e-12);
            }
        }
        // Of one profile, the mixture is that profile's filter.
        let one = best_fixed_predictions(&eps, &adaptive, &ends, 1, &|_| true, &|_, _| {});
        for (b, q) in one.bayes.iter().zip(&one.best) {
            for (x, y) in b.iter().zip(q) {
                assert!((x - y).abs() < 1e-12);
            }
        }
    }
}
