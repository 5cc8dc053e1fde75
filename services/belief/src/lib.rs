//! The belief filter process: the core's filter over the authoritative stream; after every
//! event it publishes the action prediction and the belief estimate, tagged with the event's
//! sequence number. Its outputs are a pure function of the stream.
//!
//! [`Filter`] is the step (the filter over stream items, without ports); [`run`] its glue.

use aware_core::belief::{BeliefFilter, FilterConfig};
use aware_core::rules::Event;
use aware_interfaces::messages::*;
use aware_interfaces::prior;
use aware_interfaces::services::{BELIEF_ESTIMATE, BELIEF_PREDICTION, TASK_EVENTS, TASK_GRAPH};
use aware_runtime::{
    Exit, Ports, Process, ProcessDef, ProcessError, RuntimeError, ServiceArgs, ServiceFile,
    StreamItem, announce_ready, run_loop, when_idle,
};

/// The belief filter in the process table.
pub const PROCESS: ProcessDef =
    ProcessDef::new::<BeliefProcess>("belief", "the belief filter over the stream");

/// The process: [`Filter`] behind its ports. Its settings are the filter's hyperparameters.
#[derive(Debug)]
pub struct BeliefProcess;

impl Process for BeliefProcess {
    type Settings = FilterConfig;

    fn ports(_: &ServiceFile<FilterConfig>) -> Ports {
        Ports::default()
            .publishes(BELIEF_PREDICTION)
            .publishes(BELIEF_ESTIMATE)
            .needs(TASK_GRAPH)
            .needs(TASK_EVENTS)
    }

    fn validate(config: &ServiceFile<FilterConfig>) -> Result<(), String> {
        config.process.validate()?;
        // The prior it names is read now, so that a bad one stops the launch before it starts.
        prior::resolve(&mut config.process.clone()).map_err(|e| e.to_string())
    }

    fn run(args: &ServiceArgs, config: ServiceFile<FilterConfig>) -> Result<Exit, ProcessError> {
        let mut config = config.process;
        prior::resolve(&mut config)?;
        Ok(run(args, config)?)
    }
}

/// The filter over the stream: each episode starts it afresh, each event updates it.
#[derive(Debug)]
pub struct Filter {
    filter: BeliefFilter,
}

impl Filter {
    pub fn new(config: FilterConfig) -> Filter {
        Filter {
            filter: BeliefFilter::new(config),
        }
    }

    /// Takes in one event; returns the prediction and the estimate after it.
    pub fn on_event(&mut self, item: &StreamItem<'_>) -> (ActionPredictionMsg, BeliefEstimateMsg) {
        if matches!(item.event, Event::PreviewStart) {
            self.filter.start_episode_of(item.participant, item.task);
        }
        self.filter.update(item.t_ns, &item.event);
        filter_outputs(&self.filter, item.seq, item.t_ns)
    }

    /// The work the filter left for when its outputs are out (changes no output).
    pub fn settle(&mut self) {
        self.filter.settle();
    }

    /// Whether [`Filter::settle`] has work to do.
    pub fn unsettled(&self) -> bool {
        self.filter.unsettled()
    }
}

/// Runs the filter until a signal arrives.
pub fn run(args: &ServiceArgs, config: FilterConfig) -> Result<Exit, RuntimeError> {
    let rt = args.runtime()?;
    let graphs = rt.subscriber(TASK_GRAPH)?;
    let events = rt.subscriber(TASK_EVENTS)?;
    let predictions = rt.publisher(BELIEF_PREDICTION)?;
    let estimates = rt.publisher(BELIEF_ESTIMATE)?;
    // Restarted: what was stamped before it says it is ready is the past, to catch up on.
    let mut stream = args.episode_stream();
    let _ready = announce_ready(&rt)?;
    let mut filter = Filter::new(config);
    let listeners = [graphs.listener(), events.listener()];
    run_loop(&listeners, || {
        let fed = stream.feed(&graphs, &events, |item| {
            let (prediction, estimate) = filter.on_event(&item);
            // What came before a restart is caught up on, not answered.
            if item.past {
                return Ok(());
            }
            predictions.publish(prediction)?;
            estimates.publish(estimate)
        })?;
        predictions.flush()?;
        estimates.flush()?;
        let pending = filter.unsettled();
        Ok(when_idle(fed > 0, pending, || filter.settle()))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use aware_core::generate::{TaskGenConfig, generate_task};

    #[test]
    fn every_event_gets_a_prediction_and_an_estimate_with_its_seq() {
        let task = generate_task(2, &TaskGenConfig::default()).unwrap();
        let mut filter = Filter::new(FilterConfig::default());
        let item = |seq, t_ns, event| StreamItem::new((1, 0), &task, seq, t_ns, event);
        let (p, e) = filter.on_event(&item(7, 0, Event::PreviewStart));
        assert_eq!((p.seq, e.seq, p.t_ns), (7, 7, 0));
        assert!((p.p_action.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        assert_eq!(e.p_state.len(), task.n_states());
        assert_eq!(e.p_edge_known.len(), task.edges().len());
        // The same stream gives the same outputs, bit for bit.
        let (q, _) =
            Filter::new(FilterConfig::default()).on_event(&item(7, 0, Event::PreviewStart));
        assert_eq!(p, q);
    }
}
