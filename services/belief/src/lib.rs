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

/// The prediction message of the filter's state after the event `seq` at `t_ns`.
pub fn prediction_msg(filter: &BeliefFilter, seq: u64, t_ns: u64) -> ActionPredictionMsg {
    ActionPredictionMsg {
        seq,
        t_ns,
        p_action: filter.predict(),
    }
}

/// The estimate message (capacities permitting: tasks beyond the message's capacity are
/// truncated, the rest is exact).
pub fn estimate_msg(filter: &BeliefFilter, seq: u64, t_ns: u64) -> BeliefEstimateMsg {
    let est = filter.estimate();
    let mut m = BeliefEstimateMsg {
        seq,
        t_ns,
        alpha_s_mean: est.alpha_s_mean,
        p_robot_known: est.p_robot_known,
        ..Default::default()
    };
    for &p in est.p_state.iter().take(MSG_MAX_STATES) {
        let _ = m.p_state.push(p);
    }
    for &p in est.p_edge_known.iter().take(MSG_MAX_EDGES) {
        let _ = m.p_edge_known.push(p);
    }
    m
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
            let sent = predictions
                .publish(prediction_msg(&filter, item.seq, item.t_ns))
                .and_then(|()| estimates.publish(estimate_msg(&filter, item.seq, item.t_ns)));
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
