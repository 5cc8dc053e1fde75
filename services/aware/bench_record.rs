//! `aware bench record`: the recorder process under the graph's message mix, as fast as it
//! takes it. The benchmark publishes N messages in the proportions of a simulated session (per
//! event: the event, the filter's prediction and estimate, the arbiter's assessment; a screen
//! or an input every other event; a task graph every 20 events) into a recorder process of its
//! own domain, then stops it and reads the file back: every message must be there, none missing.

use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use aware_interfaces::messages::*;
use aware_interfaces::services;
use aware_recorder::record::RecorderConfig;
use aware_runtime::{Next, Runtime, run_loop};

#[derive(Debug, clap::Args)]
pub struct RecordBenchArgs {
    /// Messages to publish
    #[arg(long, default_value_t = 200_000)]
    messages: u64,
    /// Keep the recording here (default: a temporary file)
    #[arg(short, long)]
    output: Option<std::path::PathBuf>,
    /// Print JSON instead of text
    #[arg(long)]
    json: bool,
}

pub fn record_bench(args: RecordBenchArgs) -> Result<ExitCode> {
    let dir = tempfile::tempdir()?;
    let output = args
        .output
        .clone()
        .unwrap_or_else(|| dir.path().join("bench.mcap"));
    let domain = format!("benchrec{}", std::process::id());
    let rt = Runtime::new("bench", &domain)?;
    let ready = rt.subscriber(services::LAUNCH_READY)?;
    let events = rt.publisher(services::TASK_EVENTS)?;
    let predictions = rt.publisher(services::BELIEF_PREDICTION)?;
    let estimates = rt.publisher(services::BELIEF_ESTIMATE)?;
    let assessments = rt.publisher(services::SA_ASSESSMENT)?;
    let screens = rt.publisher(services::SCREEN)?;
    let buttons = rt.publisher(services::BOARD_BUTTONS)?;
    let graphs = rt.publisher(services::TASK_GRAPH)?;

    let config = RecorderConfig {
        output: output.to_string_lossy().into_owned(),
        created_by: "aware bench record".into(),
        ..Default::default()
    };
    let text = toml::to_string(&toml::Table::from_iter([(
        "process".to_string(),
        toml::Value::try_from(&config)?,
    )]))?;
    let mut recorder = Command::new(std::env::current_exe()?)
        .args(["service", "recorder", "--domain", &domain, "--origin-ns"])
        .arg(aware_runtime::monotonic_ns().to_string())
        .env("AWARE_CONFIG", text)
        .stdin(Stdio::null())
        .spawn()
        .context("cannot start the recorder")?;
    // Ready once its subscribers are up.
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut is_ready = false;
    run_loop(&[ready.listener()], || {
        ready.drain(|_| is_ready = true)?;
        Ok(if is_ready || Instant::now() > deadline {
            Next::Stop
        } else {
            Next::Wait(Some(Duration::from_millis(100)))
        })
    })?;
    if !is_ready {
        let _ = recorder.kill();
        bail!("the recorder was not ready after 10 s");
    }
    let task = aware_core::generate::generate_task(1, &Default::default())?;
    let graph = TaskGraphMsg::from_task(1, 0, &task)?;
    let mut estimate = BeliefEstimateMsg::default();
    for _ in 0..task.n_states() {
        let _ = estimate.p_state.push(0.25);
    }
    for _ in 0..task.edges().len() {
        let _ = estimate.p_edge_known.push(0.5);
    }
    let started = Instant::now();
    let (mut sent, mut seq, mut input) = (0u64, 0u64, 0u64);
    while sent < args.messages {
        let t_ns = seq * 1_000_000;
        if seq.is_multiple_of(20) {
            graphs.send(graph.clone())?;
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
    crate::launch::signal_pid(recorder.id(), libc::SIGINT);
    let status = recorder.wait()?;
    let finished = started.elapsed();
    let r = aware_recorder::file::read(&output)?;
    // Its own ready message is recorded too; count the benchmark's.
    let ready_channel = r.channel_of(services::LAUNCH_READY.name());
    let recorded = r
        .messages
        .iter()
        .filter(|m| Some(m.channel) != ready_channel)
        .count();
    let missing: u64 = r
        .metadata
        .iter()
        .filter(|(n, _)| n == aware_recorder::file::META_GAP)
        .count() as u64;
    let rate = sent as f64 / finished.as_secs_f64();
    let report = serde_json::json!({
        "messages_published": sent,
        "messages_recorded": recorded,
        "gaps": missing,
        "complete": r.complete,
        "publish_s": published.as_secs_f64(),
        "until_file_finished_s": finished.as_secs_f64(),
        "messages_per_s": rate,
        "file_bytes": r.size,
        "bytes_per_message": r.size as f64 / sent.max(1) as f64,
        "recorder_exit": status.code(),
    });
    if args.json {
        println!("{report}");
    } else {
        println!(
            "recorder: {} of {sent} messages recorded, {missing} gaps, file {}: {:.0} messages/s \
             (published in {:.2} s, file finished after {:.2} s), {} bytes ({:.1} per message)",
            recorded,
            if r.complete {
                "complete"
            } else {
                "NOT complete"
            },
            rate,
            published.as_secs_f64(),
            finished.as_secs_f64(),
            r.size,
            r.size as f64 / sent.max(1) as f64
        );
    }
    aware_runtime::clean_stale(rt.config());
    drop((
        ready,
        events,
        predictions,
        estimates,
        assessments,
        screens,
        buttons,
        graphs,
    ));
    drop(rt);
    aware_runtime::remove_domain(&domain);
    if recorded as u64 != sent || missing > 0 || !r.complete {
        bail!("the recorder lost messages or did not finish its file");
    }
    Ok(ExitCode::SUCCESS)
}
