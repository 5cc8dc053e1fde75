//! The recorder process: subscribes to every selected topic of the graph and writes each
//! message to one MCAP file as it arrives. Its subscribers are as deep as any (the runtime's
//! buffer) and publishers retry rather than drop, so a slow disk slows the graph instead of
//! losing messages; a gap in a topic's sequence numbers is still detected, counted and
//! written into the file. The current chunk is closed every `flush_ms`, so that a SIGKILL loses
//! at most that much; SIGINT or SIGTERM finish the file (summary, indexes, counts).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use aware_interfaces::services;
use aware_runtime::{
    Exit, Next, Ports, Process, ProcessDef, ProcessError, Runtime, RuntimeError, ServiceArgs,
    ServiceFile, announce_ready, run_loop,
};

use crate::file::{About, MEDIA_TOML, RecordingError, TopicStats, Writer, unix_ns};
use crate::ports::{RecordPort, select, subscribe};

/// What the recorder records and where (`[process]` of its configuration).
#[derive(Debug, Clone, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecorderConfig {
    /// The MCAP file to write.
    pub output: String,
    /// Topics to record: exact names or prefixes ending in `*` (empty: every topic).
    pub include: Vec<String>,
    /// Topics not to record (same patterns).
    pub exclude: Vec<String>,
    /// How often the current chunk is closed (what a kill can lose at most).
    pub flush_ms: u64,
    /// The command line that made the recording.
    pub created_by: String,
    /// The launch file, stored in the recording.
    pub launch_file: Option<String>,
    /// The resolved graph (as `aware launch --dry-run` prints it).
    pub resolved: Option<String>,
    /// Every process's configuration (TOML), by process name.
    pub processes: BTreeMap<String, String>,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        RecorderConfig {
            output: String::new(),
            include: Vec::new(),
            exclude: Vec::new(),
            flush_ms: 500,
            created_by: String::new(),
            launch_file: None,
            resolved: None,
            processes: BTreeMap::new(),
        }
    }
}

/// The recorder in the process table: stopped after every other process, so that it sees
/// everything they publish.
pub const PROCESS: ProcessDef =
    ProcessDef::new::<RecorderProcess>("recorder", "records every topic to MCAP").stopped_last();

/// The process: [`record`] with its settings from the launcher.
#[derive(Debug)]
pub struct RecorderProcess;

impl Process for RecorderProcess {
    type Settings = RecorderConfig;

    fn ports(config: &ServiceFile<RecorderConfig>) -> Ports {
        Ports {
            subscribes: topics(&config.process),
            ..Ports::default()
        }
    }

    fn run(args: &ServiceArgs, config: ServiceFile<RecorderConfig>) -> Result<Exit, ProcessError> {
        Ok(run(args, &config)?)
    }
}

/// The topics `config` records, the launcher's control first: within one wake-up the topics
/// are read in this order, so the session's START is logged before what it caused.
pub fn topics(config: &RecorderConfig) -> Vec<&'static str> {
    let mut all: Vec<&'static str> = services::ALL.iter().map(|s| s.name).collect();
    all.sort_by_key(|t| *t != services::LAUNCH_CONTROL.name());
    select(all, &config.include, &config.exclude)
}

/// What a finished recording holds.
#[derive(Debug, Clone)]
pub struct Recorded {
    pub path: PathBuf,
    pub stats: Vec<(&'static str, TopicStats)>,
    pub exit: Exit,
}

impl Recorded {
    pub fn messages(&self) -> u64 {
        self.stats.iter().map(|(_, s)| s.messages).sum()
    }
    pub fn missing(&self) -> u64 {
        self.stats.iter().map(|(_, s)| s.missing).sum()
    }
    /// Messages published before the first one of their topic (a recorder that joined late).
    pub fn before_first(&self) -> u64 {
        self.stats.iter().map(|(_, s)| s.before_first).sum()
    }
}

/// An error of the recorder, with the file it concerns.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    #[error(transparent)]
    File(#[from] RecordingError),
    #[error("recorder: {0}")]
    Config(String),
}

/// Runs the recorder as a process of a launched graph (its configuration from the launcher).
pub fn run(
    args: &ServiceArgs,
    config: &ServiceFile<RecorderConfig>,
) -> Result<Exit, RecorderError> {
    let experiment_json = serde_json::to_string(&config.experiment).ok();
    let rt = args.runtime()?;
    let recorded = record(
        &rt,
        &config.process,
        About {
            created_by: config.process.created_by.clone(),
            domain: args.domain.clone(),
            speed: args.speed,
            origin_ns: args.origin_ns,
            experiment_json,
            attachments: Vec::new(),
            joined_late: false,
        },
        &args.clock(),
        Joining::Graph,
    )?;
    Ok(recorded.exit)
}

fn attachments(config: &RecorderConfig) -> Vec<(String, String, Vec<u8>)> {
    let mut out = Vec::new();
    if let Some(path) = &config.launch_file {
        match std::fs::read(path) {
            Ok(bytes) => {
                let name = Path::new(path)
                    .file_name()
                    .map_or("launch.toml".into(), |n| n.to_string_lossy().into_owned());
                out.push((format!("launch/{name}"), MEDIA_TOML.to_string(), bytes));
            }
            Err(e) => tracing::warn!(path, "cannot store the launch file: {e}"),
        }
    }
    if let Some(text) = &config.resolved {
        out.push((
            "launch/resolved.txt".into(),
            crate::file::MEDIA_TEXT.to_string(),
            text.clone().into_bytes(),
        ));
    }
    for (name, text) in &config.processes {
        out.push((
            format!("process/{name}.toml"),
            MEDIA_TOML.to_string(),
            text.clone().into_bytes(),
        ));
    }
    out
}

/// How the recorder takes part.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Joining<'a> {
    /// A process of a launched graph: it tells the launcher when its subscribers are up and
    /// records until it is stopped.
    Graph,
    /// A tool that joined the graph running in this domain (`aware record --domain`): it
    /// records until a signal arrives or the graph is gone (every other node of the domain
    /// has left, after one was seen).
    Attached(&'a str),
}

/// How often an attached recorder looks whether the graph is still there.
const LOOK_EVERY: Duration = Duration::from_millis(500);

/// Records the selected topics of the domain of `rt` into `config.output` until a signal
/// arrives (or, attached, the graph goes away).
pub fn record(
    rt: &Runtime,
    config: &RecorderConfig,
    mut about: About,
    clock: &aware_runtime::ExperimentClock,
    joining: Joining<'_>,
) -> Result<Recorded, RecorderError> {
    if config.output.is_empty() {
        return Err(RecorderError::Config("no output file given".into()));
    }
    let topics = topics(config);
    if topics.is_empty() {
        return Err(RecorderError::Config(format!(
            "the include/exclude patterns ({:?} / {:?}) leave no topic to record",
            config.include, config.exclude
        )));
    }
    let ports: Vec<Box<dyn RecordPort>> = topics
        .iter()
        .map(|t| subscribe(rt, t))
        .collect::<Result<_, _>>()?;
    about.attachments.extend(attachments(config));
    let path = PathBuf::from(&config.output);
    let mut writer = Writer::create(&path, &about)?;
    let mut channel = Vec::with_capacity(ports.len());
    for p in &ports {
        channel.push(p.add_channel(&mut writer)?);
    }
    // The channels in a chunk of their own: a reader of a killed recording needs them.
    writer.flush()?;
    let _ready = if joining == Joining::Graph {
        Some(announce_ready(rt)?)
    } else {
        None
    };
    // An attached recorder: whether the graph was seen, and when it was last looked for.
    let mut graph_seen = false;
    let mut last_look = Instant::now();
    tracing::info!(output = config.output, topics = ports.len(), "recording");
    let flush_every = Duration::from_millis(config.flush_ms.max(1));
    let mut unflushed = 0usize;
    let mut last_flush = Instant::now();
    let mut failure: Option<RecordingError> = None;
    let listeners: Vec<_> = ports.iter().map(|p| p.listener()).collect();
    let mut drain_all = |writer: &mut Writer, unflushed: &mut usize| -> Result<(), RecorderError> {
        for (p, &ch) in ports.iter().zip(&channel) {
            p.drain(&mut |stamp, bytes| {
                if failure.is_some() {
                    return;
                }
                let publish = stamp.t_ns.unwrap_or_else(|| clock.now_ns());
                if let Err(e) = writer.write(ch, stamp, unix_ns(), publish, bytes) {
                    failure = Some(e);
                }
                *unflushed += 1;
            })?;
        }
        match failure.take() {
            Some(e) => Err(e.into()),
            None => Ok(()),
        }
    };
    let mut step_error: Option<RecorderError> = None;
    let exit = run_loop(&listeners, || {
        if let Err(e) = drain_all(&mut writer, &mut unflushed) {
            step_error = Some(e);
            return Ok(Next::Stop);
        }
        if unflushed > 0 && last_flush.elapsed() >= flush_every {
            if let Err(e) = writer.flush() {
                step_error = Some(e.into());
                return Ok(Next::Stop);
            }
            unflushed = 0;
            last_flush = Instant::now();
        }
        let flush_in = (unflushed > 0).then(|| flush_every.saturating_sub(last_flush.elapsed()));
        let Joining::Attached(domain) = joining else {
            return Ok(Next::Wait(flush_in));
        };
        if last_look.elapsed() >= LOOK_EVERY {
            last_look = Instant::now();
            if aware_runtime::other_live_nodes(domain) > 0 {
                graph_seen = true;
            } else if graph_seen {
                tracing::info!(domain, "the graph has gone: finishing the file");
                return Ok(Next::Stop);
            }
        }
        let look_in = LOOK_EVERY.saturating_sub(last_look.elapsed());
        Ok(Next::Wait(Some(
            flush_in.map_or(look_in, |f| f.min(look_in)),
        )))
    })?;
    if matches!(joining, Joining::Attached(_)) {
        aware_runtime::quiet_departure();
    }
    if let Some(e) = step_error {
        // Keep what was written readable before reporting.
        let _ = writer.flush();
        return Err(e);
    }
    // What arrived while the loop was stopping.
    drain_all(&mut writer, &mut unflushed)?;
    let stats = writer.stats();
    writer.finish(&[("exit", format!("{exit:?}"))])?;
    let recorded = Recorded { path, stats, exit };
    tracing::info!(
        messages = recorded.messages(),
        missing = recorded.missing(),
        "recording finished"
    );
    Ok(recorded)
}
