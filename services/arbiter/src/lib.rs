//! The SA arbiter, first version: after every event of the stream it compares the best action
//! under the inferred human belief with the best action under the true state (paper II.E) and
//! publishes the assessment. It runs its own copy of the filter on the same stream (a pure
//! function of it), which saves a hop on the hot path.

use aware_core::belief::{BeliefFilter, FilterConfig};
use aware_core::rules::Event;
use aware_core::sa::{MissingPiece, assess};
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
    /// The filter the arbiter infers the belief with.
    filter: FilterConfig,
    /// Also publish the filter's prediction and estimate: one process for belief and SA, one
    /// hop and one listener fewer on the hot path (run it without a belief process).
    publish_filter: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            threshold: 0.25,
            filter: FilterConfig::default(),
            publish_filter: false,
        }
    }
}

/// The assessment message after event `seq`.
pub fn assessment_msg(
    filter: &BeliefFilter,
    threshold: f64,
    seq: u64,
    t_ns: u64,
) -> SaAssessmentMsg {
    let a = assess(filter, threshold);
    SaAssessmentMsg {
        seq,
        t_ns,
        regret: a.regret,
        aware: u8::from(a.aware),
        missing: match a.missing {
            MissingPiece::None => missing_piece::NONE,
            MissingPiece::State => missing_piece::STATE,
            MissingPiece::Task => missing_piece::TASK,
            MissingPiece::Robot => missing_piece::ROBOT,
        },
    }
}

/// Runs the arbiter until a signal arrives.
pub fn run(args: &ServiceArgs) -> Result<Exit, RuntimeError> {
    let file: File = args.parse()?;
    let settings = file.process;
    settings
        .filter
        .validate()
        .map_err(|what| RuntimeError::Config {
            process: args.name.clone(),
            what,
        })?;
    let rt = args.runtime()?;
    let graphs = rt.subscriber::<TaskGraphMsg>(services::TASK_GRAPH)?;
    let events = rt.subscriber::<TaskEventMsg>(services::TASK_EVENTS)?;
    let out = rt.publisher::<SaAssessmentMsg>(services::SA_ASSESSMENT)?;
    let filter_out = if settings.publish_filter {
        Some((
            rt.publisher::<ActionPredictionMsg>(services::BELIEF_PREDICTION)?,
            rt.publisher::<BeliefEstimateMsg>(services::BELIEF_ESTIMATE)?,
        ))
    } else {
        None
    };
    let _ready = announce_ready(&rt)?;
    let mut filter = BeliefFilter::new(settings.filter.clone());
    let mut stream = EpisodeStream::default();
    let mut failure: Option<RuntimeError> = None;
    let listeners = [graphs.listener(), events.listener()];
    run_loop(&listeners, || {
        stream.feed(&graphs, &events, |item| {
            if matches!(item.event, Event::PreviewStart) {
                filter.start_episode(item.task);
            }
            filter.update(item.t_ns, &item.event);
            let mut sent = out.send(assessment_msg(
                &filter,
                settings.threshold,
                item.seq,
                item.t_ns,
            ));
            if let Some((predictions, estimates)) = &filter_out {
                sent = sent
                    .and_then(|()| {
                        predictions.send(aware_belief::prediction_msg(&filter, item.seq, item.t_ns))
                    })
                    .and_then(|()| {
                        estimates.send(aware_belief::estimate_msg(&filter, item.seq, item.t_ns))
                    });
            }
            if let Err(e) = sent {
                failure.get_or_insert(e);
            }
        })?;
        match failure.take() {
            Some(e) => Err(e),
            None => Ok(Next::Wait(None)),
        }
    })
}
