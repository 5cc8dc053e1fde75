//! The belief filter process: the core's filter over the authoritative stream; after every
//! event it publishes the action prediction and the belief estimate, tagged with the event's
//! sequence number. Its outputs are a pure function of the stream.

use aware_core::belief::{BeliefFilter, FilterConfig};
use aware_core::rules::Event;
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
    process: FilterConfig,
}

/// Runs the filter until a signal arrives.
pub fn run(args: &ServiceArgs) -> Result<Exit, RuntimeError> {
    let file: File = args.parse()?;
    file.process
        .validate()
        .map_err(|what| RuntimeError::Config {
            process: args.name.clone(),
            what,
        })?;
    let rt = args.runtime()?;
    let graphs = rt.subscriber(services::TASK_GRAPH)?;
    let events = rt.subscriber(services::TASK_EVENTS)?;
    let predictions = rt.publisher(services::BELIEF_PREDICTION)?;
    let estimates = rt.publisher(services::BELIEF_ESTIMATE)?;
    let _ready = announce_ready(&rt)?;
    let mut filter = BeliefFilter::new(file.process);
    let mut stream = EpisodeStream::default();
    let mut failure: Option<RuntimeError> = None;
    let listeners = [graphs.listener(), events.listener()];
    run_loop(&listeners, || {
        stream.feed(&graphs, &events, |item| {
            if matches!(item.event, Event::PreviewStart) {
                filter.start_episode(item.task);
            }
            filter.update(item.t_ns, &item.event);
            let (seq, t_ns) = (item.seq, item.t_ns);
            let sent = predictions
                .publish(ActionPredictionMsg {
                    seq,
                    t_ns,
                    ..(&filter).into()
                })
                .and_then(|()| {
                    estimates.publish(BeliefEstimateMsg {
                        seq,
                        t_ns,
                        ..(&filter).into()
                    })
                });
            if let Err(e) = sent {
                failure.get_or_insert(e);
            }
        })?;
        predictions.flush()?;
        estimates.flush()?;
        match failure.take() {
            Some(e) => Err(e),
            None => Ok(Next::Wait(None)),
        }
    })
}
