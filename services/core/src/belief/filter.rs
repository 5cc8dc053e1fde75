//! The belief filter the processes and the tools use: the adaptive filter (default) or the
//! paper's, chosen by [`FilterConfig::model`], behind one type. It follows the stream's
//! participants: a new person starts the adaptive filter's person posterior afresh, from a
//! population prior of the people of the config's prior file ([`FilterConfig::population`])
//! and of those it has followed before (what they turned out to be, each alike), so that a
//! session teaches it about people as well as about each person.

use nalgebra::DMatrix;

use super::adaptive::{AdaptiveFilter, PersonPosterior};
use super::{BeliefEstimate, FilterConfig, FilterModel, PaperFilter, RegretReport};
use crate::rules::{Event, GatherKind, HumanAction};
use crate::task::{Colour, StateId, TaskGraph};

#[derive(Debug, Clone)]
enum Inner {
    Paper(Box<PaperFilter>),
    Adaptive(Box<AdaptiveFilter>),
}

/// The belief filter. Feed it the stream in order: [`BeliefFilter::start_episode_of`] at each
/// episode's start, then [`BeliefFilter::update`] for each of its events.
#[derive(Debug, Clone)]
pub struct BeliefFilter {
    config: FilterConfig,
    inner: Inner,
    /// The participant it follows now.
    participant: Option<u32>,
    /// What each person it followed before turned out to be (the adaptive filter's
    /// posterior at the end of that person's session), after the people of the config's
    /// prior file.
    population: Vec<PersonPosterior>,
}

impl BeliefFilter {
    /// A filter with `config` (checked with [`FilterConfig::validate`] by the caller).
    pub fn new(config: FilterConfig) -> BeliefFilter {
        let inner = match config.model {
            FilterModel::Paper => Inner::Paper(Box::new(PaperFilter::new(config.clone()))),
            FilterModel::Adaptive => {
                Inner::Adaptive(Box::new(AdaptiveFilter::new(config.adaptive.clone())))
            }
        };
        BeliefFilter {
            population: config.population.clone(),
            config,
            inner,
            participant: None,
        }
    }

    pub fn config(&self) -> &FilterConfig {
        &self.config
    }

    /// The adaptive filter, when it is the one running.
    pub fn adaptive(&self) -> Option<&AdaptiveFilter> {
        match &self.inner {
            Inner::Adaptive(a) => Some(a),
            Inner::Paper(_) => None,
        }
    }

    /// The filter whose hypotheses carry the belief.
    fn structure(&self) -> &PaperFilter {
        match &self.inner {
            Inner::Paper(p) => p,
            Inner::Adaptive(a) => a.structure(),
        }
    }

    /// Begins an episode of `task` with participant `participant`: a participant it has
    /// not followed just before is a new person.
    pub fn start_episode_of(&mut self, participant: u32, task: &TaskGraph) {
        if self.participant != Some(participant) {
            if let Inner::Adaptive(a) = &mut self.inner {
                if self.participant.is_some() {
                    self.population.push(a.posterior_points());
                }
                a.set_population(&self.population);
                a.start_participant();
            }
            self.participant = Some(participant);
        }
        match &mut self.inner {
            Inner::Paper(p) => p.start_episode(task),
            Inner::Adaptive(a) => a.start_episode(task),
        }
    }

    /// Begins an episode of `task` with the participant of the last one.
    pub fn start_episode(&mut self, task: &TaskGraph) {
        let who = self.participant.unwrap_or(0);
        self.start_episode_of(who, task);
    }

    /// Applies one event of the stream.
    pub fn update(&mut self, t_ns: u64, event: &Event) {
        match &mut self.inner {
            Inner::Paper(p) => p.update(t_ns, event),
            Inner::Adaptive(a) => a.update(t_ns, event),
        }
    }

    /// Applies one event to the belief over the hypotheses — what
    /// [`BeliefFilter::regret_report`] and the arbiter's assessment read — and leaves the
    /// rest of the update (the adaptive filter's person model under the new belief) for
    /// [`BeliefFilter::settle`] or the next event: call `settle` before reading the
    /// prediction, the estimate or the knowledge. Every output is that of
    /// [`BeliefFilter::update`], bit for bit. (The paper's filter: its update.)
    pub fn update_belief(&mut self, t_ns: u64, event: &Event) {
        match &mut self.inner {
            Inner::Paper(p) => p.update(t_ns, event),
            Inner::Adaptive(a) => a.update_belief(t_ns, event),
        }
    }

    /// Does now the work the last update could leave for later (the adaptive filter's
    /// weighing of the memories outside its prediction): call it once the outputs are out.
    /// Whether and when it is called changes no output.
    pub fn settle(&mut self) {
        if let Inner::Adaptive(a) = &mut self.inner {
            a.settle();
        }
    }

    /// Whether [`BeliefFilter::settle`] has work to do.
    pub fn unsettled(&self) -> bool {
        match &self.inner {
            Inner::Adaptive(a) => a.unsettled(),
            Inner::Paper(_) => false,
        }
    }

    /// The predicted distribution over the 12 human actions (in [`HumanAction`] order).
    pub fn predict(&self) -> [f64; HumanAction::COUNT] {
        match &self.inner {
            Inner::Paper(p) => p.predict(),
            Inner::Adaptive(a) => a.predict(),
        }
    }

    /// The belief estimate now (for the adaptive filter: the buttons known by the person
    /// posterior's recall).
    pub fn estimate(&self) -> BeliefEstimate {
        match &self.inner {
            Inner::Paper(p) => p.estimate(),
            Inner::Adaptive(a) => {
                let mut e = a.structure().estimate();
                e.p_edge_known = a.p_edge_known();
                if let Some(task) = a.structure().scene().map(|s| s.task) {
                    let n = task.n_states();
                    let mut t_h = DMatrix::zeros(n, n);
                    for (i, edge) in task.edges().iter().enumerate() {
                        t_h[(edge.from.index(), edge.to.index())] = e.p_edge_known[i];
                    }
                    e.t_h = t_h;
                }
                e
            }
        }
    }

    /// The number of hypotheses.
    pub fn hypotheses(&self) -> usize {
        self.structure().hypotheses()
    }

    /// The true state as the stream told it.
    pub fn true_state(&self) -> StateId {
        self.structure().true_state()
    }

    /// The robot's current target as the stream told it.
    pub fn robot_target(&self) -> Option<Colour> {
        self.structure().robot_target()
    }

    /// Q of the 12 actions for a human who knows everything that matters.
    pub fn q_with_full_knowledge(&self) -> [f64; HumanAction::COUNT] {
        self.structure().q_with_full_knowledge()
    }

    /// The human's expected regret and the regret with each piece known (see
    /// [`PaperFilter::regret_report`]), over the hypotheses as this filter weighs them.
    pub fn regret_report<const N: usize>(&self, pieces: [GatherKind; N]) -> RegretReport<N> {
        self.structure().regret_report(pieces)
    }

    /// The probability that the human knows each piece: its state, the next button(s), the
    /// robot's current choice.
    pub fn p_knows(&self) -> [(GatherKind, f64); 3] {
        match &self.inner {
            Inner::Paper(p) => p.p_knows(),
            Inner::Adaptive(a) => a.p_knows(),
        }
    }

    /// The probability that the human knows all three pieces at once (SAGAT's "aware").
    pub fn p_aware(&self) -> f64 {
        match &self.inner {
            Inner::Paper(p) => p.p_aware(),
            Inner::Adaptive(a) => a.p_aware(),
        }
    }
}
