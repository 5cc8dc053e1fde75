//! The SA arbiter: after every event of the stream it assesses the human's situation awareness
//! (`aware_core::sa`: the expected regret of its next action under the inferred belief, and
//! the missing piece) and publishes the assessment; with `interventions = true` it also tells
//! the human the missing piece when that pays (an intervention message, which the task server
//! sequences as a `shown` event). It runs its own copy of the filter on the same stream (a
//! pure function of it), which saves a hop on the hot path; and as the assessment reads only
//! the belief over the hypotheses, it updates that first (`BeliefFilter::update_belief`) and
//! the rest once its outputs are out and the processes they woke have run (`when_idle`).
//!
//! [`Assessor`] is the step (filter, arbiter and what the stream says of the screen, without
//! ports); [`run`] its glue.

use aware_core::belief::{BeliefFilter, FilterConfig};
use aware_core::rules::{Event, GatherKind};
use aware_core::sa::{Arbiter, ArbiterConfig};
use aware_interfaces::messages::*;
use aware_interfaces::prior;
use aware_interfaces::services::{
    BELIEF_ESTIMATE, BELIEF_PREDICTION, SA_ASSESSMENT, SA_INTERVENTION, TASK_EVENTS, TASK_GRAPH,
};
use aware_runtime::{
    Exit, Ports, Process, ProcessDef, ProcessError, RuntimeError, ServiceArgs, ServiceFile,
    StreamItem, announce_ready, run_loop, when_idle,
};

/// The arbiter in the process table.
pub const PROCESS: ProcessDef =
    ProcessDef::new::<ArbiterProcess>("arbiter", "situation awareness and interventions");

/// The arbiter's own settings.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// Regret (in mistakes) still judged situation aware.
    pub threshold: f64,
    /// Tell the human the missing piece when its value exceeds the interruption cost.
    pub interventions: bool,
    /// The cost of interrupting the human, in mistakes.
    pub interruption_cost: f64,
    /// At most one intervention per this many seconds of experiment time.
    pub min_spacing_s: f64,
    /// The filter the arbiter infers the belief with.
    pub filter: FilterConfig,
    /// Also publish the filter's prediction and estimate: one process for belief and SA, one
    /// hop and one listener fewer on the hot path (run it without a belief process).
    pub publish_filter: bool,
}

impl Default for Settings {
    fn default() -> Self {
        let sa = ArbiterConfig::default();
        Settings {
            threshold: sa.threshold,
            interventions: sa.interventions,
            interruption_cost: sa.interruption_cost,
            min_spacing_s: sa.min_spacing_s,
            filter: FilterConfig::default(),
            publish_filter: false,
        }
    }
}

impl Settings {
    /// The arbiter's part of the settings.
    pub fn arbiter(&self) -> ArbiterConfig {
        ArbiterConfig {
            threshold: self.threshold,
            interventions: self.interventions,
            interruption_cost: self.interruption_cost,
            min_spacing_s: self.min_spacing_s,
        }
    }
}

/// The process: [`Assessor`] behind its ports.
#[derive(Debug)]
pub struct ArbiterProcess;

impl Process for ArbiterProcess {
    type Settings = Settings;

    fn ports(config: &ServiceFile<Settings>) -> Ports {
        let ports = Ports::default()
            .publishes(SA_ASSESSMENT)
            .publishes(SA_INTERVENTION);
        let ports = if config.process.publish_filter {
            ports
                .publishes(BELIEF_PREDICTION)
                .publishes(BELIEF_ESTIMATE)
        } else {
            ports
        };
        ports.needs(TASK_GRAPH).needs(TASK_EVENTS)
    }

    fn validate(config: &ServiceFile<Settings>) -> Result<(), String> {
        config.process.filter.validate()?;
        prior::resolve(&mut config.process.filter.clone()).map_err(|e| format!("filter: {e}"))?;
        config.process.arbiter().validate()
    }

    fn run(args: &ServiceArgs, config: ServiceFile<Settings>) -> Result<Exit, ProcessError> {
        let mut settings = config.process;
        prior::resolve(&mut settings.filter)?;
        Ok(run(args, &settings)?)
    }
}

/// What the arbiter publishes after one event.
#[derive(Debug, Clone, PartialEq)]
pub struct Assessed {
    pub assessment: SaAssessmentMsg,
    pub intervention: Option<InterventionMsg>,
    /// The filter's prediction and estimate, when the arbiter publishes them.
    pub filter: Option<(ActionPredictionMsg, BeliefEstimateMsg)>,
}

/// The arbiter over the stream: its own filter, the arbiter, and what the stream says of the
/// screen (the human's own display, and the preview).
#[derive(Debug)]
pub struct Assessor {
    filter: BeliefFilter,
    arbiter: Arbiter,
    holding: Option<GatherKind>,
    running: bool,
    publish_filter: bool,
}

impl Assessor {
    pub fn new(settings: &Settings) -> Assessor {
        Assessor {
            filter: BeliefFilter::new(settings.filter.clone()),
            arbiter: Arbiter::new(settings.arbiter()),
            holding: None,
            running: false,
            publish_filter: settings.publish_filter,
        }
    }

    /// Takes in one event: the assessment after it, and the intervention, if one pays.
    pub fn on_event(&mut self, item: &StreamItem<'_>) -> Assessed {
        match item.event {
            Event::PreviewStart => {
                self.filter.start_episode_of(item.participant, item.task);
                self.arbiter.start_episode();
                self.running = false;
                self.holding = None;
            }
            Event::PreviewEnd => self.running = true,
            Event::GatherStart { kind } => self.holding = Some(kind),
            Event::GatherEnd { .. } => self.holding = None,
            Event::EpisodeEnd { .. } | Event::Aborted { .. } => self.running = false,
            _ => {}
        }
        // The assessment reads only the belief over the hypotheses: the rest of the update
        // waits till the outputs are out ([`Assessor::settle`]), unless they include the
        // filter's prediction.
        if self.publish_filter {
            self.filter.update(item.t_ns, &item.event);
        } else {
            self.filter.update_belief(item.t_ns, &item.event);
        }
        let busy = self.holding.is_some() || !self.running;
        let (a, show) = self.arbiter.step(&self.filter, item.t_ns, busy);
        let (seq, t_ns) = (item.seq, item.t_ns);
        Assessed {
            assessment: SaAssessmentMsg {
                seq,
                t_ns,
                ..(&a).into()
            },
            intervention: show.map(|kind| InterventionMsg::showing(seq, t_ns, kind)),
            filter: self
                .publish_filter
                .then(|| filter_outputs(&self.filter, seq, t_ns)),
        }
    }

    /// The work the filter left for when the outputs are out (changes no output).
    pub fn settle(&mut self) {
        self.filter.settle();
    }

    /// Whether [`Assessor::settle`] has work to do.
    pub fn unsettled(&self) -> bool {
        self.filter.unsettled()
    }
}

/// Runs the arbiter until a signal arrives.
pub fn run(args: &ServiceArgs, settings: &Settings) -> Result<Exit, RuntimeError> {
    let rt = args.runtime()?;
    let graphs = rt.subscriber(TASK_GRAPH)?;
    let events = rt.subscriber(TASK_EVENTS)?;
    let out = rt.publisher(SA_ASSESSMENT)?;
    let interventions = rt.publisher(SA_INTERVENTION)?;
    let filter_out = if settings.publish_filter {
        Some((
            rt.publisher(BELIEF_PREDICTION)?,
            rt.publisher(BELIEF_ESTIMATE)?,
        ))
    } else {
        None
    };
    // Restarted: what was stamped before it says it is ready is the past, to catch up on.
    let mut stream = args.episode_stream();
    let _ready = announce_ready(&rt)?;
    let mut assessor = Assessor::new(settings);
    let listeners = [graphs.listener(), events.listener()];
    run_loop(&listeners, || {
        let fed = stream.feed(&graphs, &events, |item| {
            let assessed = assessor.on_event(&item);
            // What came before a restart is caught up on, not answered.
            if item.past {
                return Ok(());
            }
            out.publish(assessed.assessment)?;
            if let Some(i) = assessed.intervention {
                interventions.publish(i)?;
            }
            if let (Some((predictions, estimates)), Some((p, e))) = (&filter_out, assessed.filter) {
                predictions.publish(p)?;
                estimates.publish(e)?;
            }
            Ok(())
        })?;
        // One wake-up per subscriber for the whole batch, the assessment first.
        out.flush()?;
        interventions.flush()?;
        if let Some((predictions, estimates)) = &filter_out {
            predictions.flush()?;
            estimates.flush()?;
        }
        let pending = assessor.unsettled();
        Ok(when_idle(fed > 0, pending, || assessor.settle()))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use aware_core::generate::{TaskGenConfig, generate_task};
    use aware_core::sa::MissingPiece;

    #[test]
    fn every_event_is_assessed_and_interventions_wait_for_the_preview_to_end() {
        let task = generate_task(5, &TaskGenConfig::default()).unwrap();
        let settings = Settings {
            interventions: true,
            interruption_cost: 0.0,
            min_spacing_s: 0.0,
            publish_filter: true,
            ..Default::default()
        };
        let mut assessor = Assessor::new(&settings);
        let item = |seq, t_ns, event| StreamItem::new((1, 0), &task, seq, t_ns, event);
        let first = assessor.on_event(&item(0, 0, Event::PreviewStart));
        assert_eq!(first.assessment.seq, 0);
        assert_eq!(first.intervention, None, "never during the preview");
        let (p, e) = first.filter.unwrap();
        assert_eq!((p.seq, e.seq), (0, 0));
        let after = assessor.on_event(&item(1, 3_000_000_000, Event::PreviewEnd));
        let a = after.assessment;
        assert_eq!((a.seq, a.t_ns), (1, 3_000_000_000));
        // At a free interruption, an unaware human is told what it misses.
        if a.aware == 0 && a.missing != MissingPiece::None.code() {
            let i = after.intervention.unwrap();
            assert_eq!(i.seq, 1);
            assert_eq!(i.shows, a.missing);
        }
        let quiet = Assessor::new(&Settings::default()).on_event(&item(0, 0, Event::PreviewStart));
        assert_eq!(quiet.filter, None, "the filter's outputs only when asked");
    }

    #[test]
    fn the_assessment_is_the_same_whether_the_filter_updates_in_full_or_leaves_the_rest() {
        use aware_core::experiment::SessionConfig;
        let config = SessionConfig {
            habituation_episodes: 1,
            episodes: 2,
            ..Default::default()
        };
        let eps =
            aware_core::sim::simulate(&aware_core::default_population()[..2], &config, 7).unwrap();
        // In full (the prediction published too), and belief only with the rest settled now
        // and then, as the service does when it has time.
        let full = Settings {
            publish_filter: true,
            ..Default::default()
        };
        let (mut a, mut b) = (Assessor::new(&full), Assessor::new(&Settings::default()));
        let mut n = 0;
        for (k, ep) in eps.iter().enumerate() {
            for (seq, e) in ep.events.iter().enumerate() {
                let item = StreamItem::new(
                    (ep.participant, k as u32),
                    &ep.task,
                    seq as u64,
                    e.t_ns,
                    e.event,
                );
                let (x, y) = (a.on_event(&item), b.on_event(&item));
                assert_eq!(x.assessment, y.assessment, "event {seq} of episode {k}");
                assert_eq!(x.intervention, y.intervention);
                assert!(b.unsettled(), "the rest of the update is left");
                // Settled now and then: after events whose refresh nobody read (skipped),
                // what it gives is what the full update gave, to the bit.
                if seq % 3 == 0 {
                    b.settle();
                    assert!(!b.unsettled());
                    assert_eq!(a.filter.predict(), b.filter.predict(), "event {seq}");
                    assert_eq!(a.filter.p_knows(), b.filter.p_knows(), "event {seq}");
                }
                n += 1;
            }
        }
        assert!(n > 100, "{n} events");
    }
}
