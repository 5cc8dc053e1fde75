//! `aware bench record`: the recorder process under the graph's message mix, as fast as it
//! takes it. The benchmark publishes N messages in the proportions of a simulated session (per
//! event: the event, the filter's prediction and estimate, the arbiter's assessment; a screen
//! or an input every other event; a task graph every 20 events) into a recorder of a graph of
//! its own, then stops it and reads the file back: every message must be there, none missing.

use std::path::Path;
use std::time::{Duration, Instant};

use aware_interfaces::messages::*;
use aware_interfaces::services::{
    BELIEF_ESTIMATE, BELIEF_PREDICTION, BOARD_BUTTONS, LAUNCH_READY, SA_ASSESSMENT, SCREEN,
    TASK_EVENTS, TASK_GRAPH,
};
use aware_launcher::plan::Plan;
use aware_recorder::record::RecorderConfig;
use serde_json::json;

use crate::{BenchError, start_ready};

/// What the recorder did with the benchmark's messages.
#[derive(Debug, Clone)]
pub struct RecordReport {
    pub sent: u64,
    pub recorded: u64,
    pub gaps: u64,
    pub complete: bool,
    pub publish_s: f64,
    pub finished_s: f64,
    pub file_bytes: u64,
    pub recorder_exit: Option<i32>,
}

impl RecordReport {
    fn rate(&self) -> f64 {
        self.sent as f64 / self.finished_s
    }

    fn bytes_per_message(&self) -> f64 {
        self.file_bytes as f64 / self.sent.max(1) as f64
    }

    /// Whether every message was recorded and the file finished.
    pub fn lossless(&self) -> bool {
        self.recorded == self.sent && self.gaps == 0 && self.complete
    }

    pub fn json(&self) -> serde_json::Value {
        json!({
            "messages_published": self.sent,
            "messages_recorded": self.recorded,
            "gaps": self.gaps,
            "complete": self.complete,
            "publish_s": self.publish_s,
            "until_file_finished_s": self.finished_s,
            "messages_per_s": self.rate(),
            "file_bytes": self.file_bytes,
            "bytes_per_message": self.bytes_per_message(),
            "recorder_exit": self.recorder_exit,
        })
    }

    pub fn text(&self) -> String {
        format!(
            "recorder: {} of {} messages recorded, {} gaps, file {}: {:.0} messages/s \
             (published in {:.2} s, file finished after {:.2} s), {} bytes ({:.1} per message)",
            self.recorded,
            self.sent,
            self.gaps,
            if self.complete {
                "complete"
            } else {
                "NOT complete"
            },
            self.rate(),
            self.publish_s,
            self.finished_s,
            self.file_bytes,
            self.bytes_per_message()
        )
    }
}

/// Publishes `messages` messages into a recorder writing `output`, stops it, and reads the
/// file back.
pub fn record_bench(messages: u64, output: &Path) -> Result<RecordReport, BenchError> {
    let config = RecorderConfig {
        output: output.to_string_lossy().into_owned(),
        created_by: "aware bench record".into(),
        ..Default::default()
    };
    let mut plan = Plan::new(Default::default())
        .with(&aware_recorder::record::PROCESS, &config)?
        .ordered()?;
    plan.domain = format!("benchrec{}", std::process::id());
    // SIGINT finishes the file with everything received: give it the time that takes.
    plan.stop_timeout = Duration::from_secs(60);
    let mut graph = start_ready(&plan, Duration::from_secs(10))?;
    let rt = graph.runtime();
    let events = rt.publisher(TASK_EVENTS)?;
    let predictions = rt.publisher(BELIEF_PREDICTION)?;
    let estimates = rt.publisher(BELIEF_ESTIMATE)?;
    let assessments = rt.publisher(SA_ASSESSMENT)?;
    let screens = rt.publisher(SCREEN)?;
    let buttons = rt.publisher(BOARD_BUTTONS)?;
    let graphs = rt.publisher(TASK_GRAPH)?;
    let task = aware_core::generate::generate_task(1, &Default::default())
        .map_err(|e| BenchError::Refused(e.to_string()))?;
    let graph_msg =
        TaskGraphMsg::from_task(1, 0, &task).map_err(|e| BenchError::Refused(e.to_string()))?;
    let mut estimate = BeliefEstimateMsg::default();
    for _ in 0..task.n_states() {
        let _ = estimate.p_state.push(0.25);
    }
    for _ in 0..task.edges().len() {
        let _ = estimate.p_edge_known.push(0.5);
    }
    let started = Instant::now();
    let (mut sent, mut seq, mut input) = (0u64, 0u64, 0u64);
    while sent < messages {
        let t_ns = seq * 1_000_000;
        if seq.is_multiple_of(20) {
            graphs.send(graph_msg.clone())?;
            sent += 1;
        }
        events.send(TaskEventMsg {
            seq,
            t_ns,
            ..Default::default()
        })?;
        predictions.send(ActionPredictionMsg {
            seq,
            t_ns,
            p_action: [1.0 / 12.0; 12],
        })?;
        estimates.send(BeliefEstimateMsg {
            seq,
            t_ns,
            ..estimate.clone()
        })?;
        assessments.send(SaAssessmentMsg {
            seq,
            t_ns,
            ..Default::default()
        })?;
        sent += 4;
        if seq.is_multiple_of(2) {
            screens.send(ScreenMsg {
                seq,
                t_ns,
                ..Default::default()
            })?;
        } else {
            buttons.send(ButtonMsg {
                seq: input,
                t_ns,
                ..Default::default()
            })?;
            input += 1;
        }
        sent += 1;
        seq += 1;
    }
    let published = started.elapsed();
    // SIGINT: the recorder drains what is left and finishes the file.
    graph.stop();
    let finished = started.elapsed();
    let recorder_exit = graph.exit_codes().into_iter().find_map(|(_, c)| c);
    drop((
        events,
        predictions,
        estimates,
        assessments,
        screens,
        buttons,
        graphs,
    ));
    graph.close();
    let r = aware_recorder::file::read(output)?;
    // Its own ready message is recorded too; count the benchmark's.
    let ready_channel = r.channel_of(LAUNCH_READY.name());
    let recorded = r
        .messages
        .iter()
        .filter(|m| Some(m.channel) != ready_channel)
        .count() as u64;
    let gaps = r
        .metadata
        .iter()
        .filter(|(n, _)| n == aware_recorder::file::META_GAP)
        .count() as u64;
    Ok(RecordReport {
        sent,
        recorded,
        gaps,
        complete: r.complete,
        publish_s: published.as_secs_f64(),
        finished_s: finished.as_secs_f64(),
        file_bytes: r.size,
        recorder_exit,
    })
}
