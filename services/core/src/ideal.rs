//! The ideal observer: the best prediction of a simulated participant's next action from what
//! the robot sees (the task, the sequenced events, their times), given the participant's true
//! model and parameters. It is a particle filter over the participant's hidden state — what
//! it remembers, which path it chose, where it thinks it is, what it has learnt over the
//! session — whose particles are copies of the participant run on the stream with random
//! streams of their own; each particle is weighted by the probability it gave to every action
//! the participant took, and the prediction is the weighted mixture of the particles'
//! policies. This is the honest ceiling of any predictor: the participant's own policy (the
//! oracle) sees its memory and cannot be reached.
//!
//! Reading of "what the robot sees": actions are evidence by what they are, not by when they
//! came (a particle's timing is not matched to the participant's); between two observed
//! events the participant waited, so each particle waits too (its waiting clock starts). An
//! action is predicted at its own time (`IdealConfig::at_action`, the default: each
//! particle's policy after the time since the last event, as the action's weighing reads it),
//! or at the last event's time, as the filter predicts.

use std::cell::RefCell;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::experiment::derive_seed;
use crate::people::{AnyPerson, PersonParams};
use crate::person::{Person, WorldView};
use crate::rules::{Event, HumanAction};
use crate::task::TaskGraph;

/// How the ideal observer runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdealConfig {
    /// Particles per participant.
    pub particles: usize,
    /// Resample when the effective sample size falls below this share of the particles.
    pub resample_below: f64,
    pub seed: u64,
    /// Predict each action at its own time (each particle's policy after the time that
    /// passed since the last event: memory faded, patience run), as the weighing of the action
    /// already reads it — the default; else at the last event, as every other predictor does.
    /// A model whose person acts on time alone (patience that runs out between events) is
    /// explained only at the action's time.
    pub at_action: bool,
}

impl Default for IdealConfig {
    fn default() -> Self {
        IdealConfig {
            particles: 256,
            resample_below: 0.5,
            seed: 1,
            at_action: true,
        }
    }
}

/// The ideal observer of one participant over its session.
#[derive(Debug, Clone)]
pub struct IdealObserver {
    config: IdealConfig,
    particles: Vec<AnyPerson>,
    weights: Vec<f64>,
    scratch: Vec<AnyPerson>,
    view: Option<WorldView>,
    task: Option<TaskGraph>,
    t_ns: u64,
    rng: ChaCha8Rng,
    reseeds: u64,
    /// The particles' policies as the last [`IdealObserver::predict_at`] computed them, and
    /// the time they are for (none once a particle changed): the action that comes at that
    /// time is weighed by them, not by computing each again.
    policies: RefCell<Option<(u64, Vec<[f64; HumanAction::COUNT]>)>>,
    /// Actions no particle could explain (the weights started again from equal).
    pub surprises: u64,
}

impl IdealObserver {
    /// An observer of a participant with `params` (id `participant`, for the seeds).
    pub fn new(params: &PersonParams, participant: u32, config: IdealConfig) -> IdealObserver {
        let n = config.particles.max(1);
        let base = u64::from(participant);
        let particles = (0..n)
            .map(|i| params.person(derive_seed(config.seed, 101, base, i as u64)))
            .collect();
        IdealObserver {
            config,
            particles,
            weights: vec![1.0 / n as f64; n],
            scratch: Vec::with_capacity(n),
            view: None,
            task: None,
            t_ns: 0,
            rng: ChaCha8Rng::seed_from_u64(derive_seed(config.seed, 102, base, 0)),
            reseeds: 0,
            policies: RefCell::new(None),
            surprises: 0,
        }
    }

    /// A new episode of `task` begins.
    pub fn start_episode(&mut self, task: &TaskGraph) {
        *self.policies.get_mut() = None;
        for p in self.particles.iter_mut() {
            p.begin_episode(task);
        }
        self.view = Some(WorldView::new(task));
        self.task = Some(task.clone());
    }

    /// One event of the stream.
    pub fn update(&mut self, t_ns: u64, event: &Event) {
        let (Some(task), Some(view)) = (self.task.as_ref(), self.view.as_mut()) else {
            return;
        };
        self.t_ns = t_ns;
        let action = match *event {
            Event::HumanPress { colour } => Some(HumanAction::Press(colour)),
            Event::GatherStart { kind } => Some(HumanAction::Gather(kind)),
            _ => None,
        };
        let policies = self.policies.get_mut().take();
        if let Some(a) = action {
            let cached = policies
                .as_ref()
                .filter(|(at, _)| *at == t_ns)
                .map(|(_, ps)| ps.as_slice());
            for (i, (p, w)) in self
                .particles
                .iter_mut()
                .zip(self.weights.iter_mut())
                .enumerate()
            {
                // A particle of no weight keeps none (its policy is not needed).
                if *w > 0.0 {
                    *w *= match cached {
                        Some(ps) => ps[i][a.index()],
                        None => p.policy(task, t_ns).given_acting()[a.index()],
                    };
                }
                p.commit(task, t_ns, Some(a));
            }
        }
        // Room for the next prediction's policies, kept between actions.
        if let Some((_, ps)) = policies {
            *self.policies.get_mut() = Some((u64::MAX, ps));
        }
        view.apply(event);
        let view = *view;
        for p in self.particles.iter_mut() {
            p.perceive(task, &view, t_ns, event);
        }
        match *event {
            Event::EpisodeEnd { mistakes, .. } => {
                for p in self.particles.iter_mut() {
                    p.end_episode(task, mistakes);
                }
            }
            // The participant did nothing until the next event: its waiting starts here.
            Event::PreviewEnd | Event::Transition { .. } | Event::GatherEnd { .. } => {
                for p in self.particles.iter_mut() {
                    p.commit(task, t_ns, None);
                }
            }
            _ => {}
        }
        if action.is_some() {
            self.normalise_and_resample();
        }
    }

    /// The predicted distribution over the 12 actions, at the time of the last event.
    pub fn predict(&self) -> [f64; HumanAction::COUNT] {
        self.predict_at(self.t_ns)
    }

    /// The same for an action that comes at `t_ns`: each particle's policy then (its memory
    /// faded and its patience run that much further), as the weighing of the action reads it.
    pub fn predict_at(&self, t_ns: u64) -> [f64; HumanAction::COUNT] {
        let t_ns = t_ns.max(self.t_ns);
        let mut out = [0.0; HumanAction::COUNT];
        let Some(task) = &self.task else {
            return out;
        };
        let mut cache = self.policies.borrow_mut();
        let (at, policies) = cache.get_or_insert_with(|| (u64::MAX, Vec::new()));
        policies.resize(self.particles.len(), [0.0; HumanAction::COUNT]);
        *at = t_ns;
        for ((p, &w), slot) in self.particles.iter().zip(&self.weights).zip(policies) {
            if w <= 0.0 {
                continue;
            }
            *slot = p.policy(task, t_ns).given_acting();
            for (o, q) in out.iter_mut().zip(*slot) {
                *o += w * q;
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

    /// The effective number of particles.
    pub fn effective_particles(&self) -> f64 {
        let s: f64 = self.weights.iter().map(|w| w * w).sum();
        if s > 0.0 { 1.0 / s } else { 0.0 }
    }

    fn normalise_and_resample(&mut self) {
        let n = self.particles.len();
        let total: f64 = self.weights.iter().sum();
        if !(total > 0.0 && total.is_finite()) {
            self.surprises += 1;
            self.weights.fill(1.0 / n as f64);
            return;
        }
        for w in self.weights.iter_mut() {
            *w /= total;
        }
        if self.effective_particles() >= self.config.resample_below * n as f64 {
            return;
        }
        // Systematic resampling; every copy gets a random stream of its own, so that copies
        // of one particle diverge in what they will remember, choose and forget.
        let step = 1.0 / n as f64;
        let mut u = self.rng.random::<f64>() * step;
        let mut acc = 0.0;
        self.scratch.clear();
        for (i, w) in self.weights.iter().enumerate() {
            acc += w;
            while u < acc && self.scratch.len() < n {
                let mut copy = self.particles[i].clone();
                self.reseeds += 1;
                copy.reseed(derive_seed(self.config.seed, 103, self.reseeds, 0));
                self.scratch.push(copy);
                u += step;
            }
        }
        while self.scratch.len() < n {
            let mut copy = self.particles[n - 1].clone();
            self.reseeds += 1;
            copy.reseed(derive_seed(self.config.seed, 103, self.reseeds, 0));
            self.scratch.push(copy);
        }
        std::mem::swap(&mut self.particles, &mut self.scratch);
        self.weights.fill(step);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::{PopulationModel, SessionConfig, population};

    #[test]
    fn an_action_weighs_the_particles_the_same_whether_or_not_it_was_predicted_first() {
        // The prediction at an action's time keeps the particles' policies for the action's
        // weighing; one that no prediction came before computes them itself. Both must
        // agree to the bit, and a prediction at a time other than the action's, or one
        // before an event that changes the particles, must not be read for it.
        let config = IdealConfig {
            particles: 32,
            ..Default::default()
        };
        for model in [PopulationModel::MemoryLimited, PopulationModel::Habitual] {
            let people = population(model, 2, 5);
            let episodes = crate::sim::simulate(&people, &SessionConfig::default(), 5).unwrap();
            for spec in &people {
                let mut asked = IdealObserver::new(&spec.params, spec.id, config);
                let mut blind = IdealObserver::new(&spec.params, spec.id, config);
                let mut actions = 0;
                for ep in episodes.iter().filter(|e| e.participant == spec.id) {
                    asked.start_episode(&ep.task);
                    blind.start_episode(&ep.task);
                    for (i, e) in ep.events.iter().enumerate() {
                        let action = matches!(
                            e.event,
                            Event::HumanPress { .. } | Event::GatherStart { .. }
                        );
                        if action {
                            actions += 1;
                            // Every third action is asked a moment too early instead.
                            let at = if i % 3 == 0 {
                                e.t_ns.saturating_sub(1_000_000)
                            } else {
                                e.t_ns
                            };
                            let p = asked.predict_at(at);
                            assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-9);
                        } else if i % 2 == 0 {
                            let _ = asked.predict();
                        }
                        asked.update(e.t_ns, &e.event);
                        blind.update(e.t_ns, &e.event);
                        assert_eq!(asked.weights, blind.weights, "{model:?} {}", spec.id);
                    }
                }
                assert!(actions > 50, "{actions}");
                assert_eq!(asked.predict(), blind.predict());
            }
        }
    }
}
