//! The SA arbiter: after every event of the stream it assesses the human's situation awareness
//! (`aware_core::sa`: the expected regret of its next action under the inferred belief, and
//! the missing piece) and publishes the assessment; with `interventions = true` it also tells
//! the human the missing piece when that pays (an intervention message, which the task server
//! sequences as a `shown` event). It runs its own copy of the filter on the same stream (a
//! pure function of it), which saves a hop on the hot path.

use aware_core::belief::{BeliefFilter, FilterConfig};
use aware_core::rules::Event;
use aware_core::rules::GatherKind;
use aware_core::sa::{Arbiter, ArbiterConfig};
use aware_interfaces::messages::*;
use aware_interfaces::services;
use aware_runtime::{
    EpisodeStream, Exit, Next, RuntimeError, ServiceArgs, announce_ready, run_loop,
};

#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default, rename = "experiment")]
    _experiment: toml::Table,
    #[serde(default)]
    process: Settings,
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Settings {
    /// Regret (in mistakes) still judged situation aware.
    threshold: f64,
    /// Tell the human the missing piece when its value exceeds the interruption cost.
    interventions: bool,
    /// The cost of interrupting the human, in mistakes.
    interruption_cost: f64,
    /// At most one intervention per this many seconds of experiment time.
    min_spacing_s: f64,
    /// The filter the arbiter infers the belief with.
    filter: FilterConfig,
    /// Also publish the filter's prediction and estimate: one process for belief and SA, one
    /// hop and one listener fewer on the hot path (run it without a belief process).
    publish_filter: bool,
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

/// Runs the arbiter until a signal arrives.
pub fn run(args: &ServiceArgs) -> Result<Exit, RuntimeError> {
    let file: File = args.parse()?;
    let settings = file.process;
    let sa = ArbiterConfig {
        threshold: settings.threshold,
        interventions: settings.interventions,
        interruption_cost: settings.interruption_cost,
        min_spacing_s: settings.min_spacing_s,
    };
    settings
        .filter
        .validate()
        .and_then(|()| sa.validate())
        .map_err(|what| RuntimeError::Config {
            process: args.name.clone(),
            what,
        })?;
    let rt = args.runtime()?;
    let graphs = rt.subscriber(services::TASK_GRAPH)?;
    let events = rt.subscriber(services::TASK_EVENTS)?;
    let out = rt.publisher(services::SA_ASSESSMENT)?;
    let interventions = rt.publisher(services::SA_INTERVENTION)?;
    let filter_out = if settings.publish_filter {
        Some((
            rt.publisher(services::BELIEF_PREDICTION)?,
            rt.publisher(services::BELIEF_ESTIMATE)?,
        ))
    } else {
        None
    };
    let _ready = announce_ready(&rt)?;
    let mut filter = BeliefFilter::new(settings.filter.clone());
    let mut arbiter = Arbiter::new(sa);
    // What the stream says of the screen: the human's own display, and the preview.
    let mut holding: Option<GatherKind> = None;
    let mut running = false;
    let mut stream = EpisodeStream::default();
    let mut failure: Option<RuntimeError> = None;
    let listeners = [graphs.listener(), events.listener()];
    run_loop(&listeners, || {
        stream.feed(&graphs, &events, |item| {
            match item.event {
                Event::PreviewStart => {
                    filter.start_episode(item.task);
                    arbiter.start_episode();
                    running = false;
                    holding = None;
                }
                Event::PreviewEnd => running = true,
                Event::GatherStart { kind } => holding = Some(kind),
                Event::GatherEnd { .. } => holding = None,
                Event::EpisodeEnd { .. } => running = false,
                _ => {}
            }
            filter.update(item.t_ns, &item.event);
            let (a, show) = arbiter.step(&filter, item.t_ns, holding.is_some() || !running);
            let (seq, t_ns) = (item.seq, item.t_ns);
            let mut sent = out.publish(SaAssessmentMsg {
                seq,
                t_ns,
                ..(&a).into()
            });
            if let Some(kind) = show {
                sent = sent.and_then(|()| {
                    interventions.publish(InterventionMsg::showing(item.seq, item.t_ns, kind))
                });
            }
            if let Some((predictions, estimates)) = &filter_out {
                sent = sent
                    .and_then(|()| {
                        predictions.publish(ActionPredictionMsg {
                            seq,
                            t_ns,
                            ..(&filter).into()
                        })
                    })
                    .and_then(|()| {
                        estimates.publish(BeliefEstimateMsg {
                            seq,
                            t_ns,
                            ..(&filter).into()
                        })
                    });
            }
            if let Err(e) = sent {
                failure.get_or_insert(e);
            }
        })?;
        // One wake-up per subscriber for the whole batch, the assessment first.
        out.flush()?;
        interventions.flush()?;
        if let Some((predictions, estimates)) = &filter_out {
            predictions.flush()?;
            estimates.flush()?;
        }
        match failure.take() {
            Some(e) => Err(e),
            None => Ok(Next::Wait(None)),
        }
    })
}
