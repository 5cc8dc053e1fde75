//! The live Foxglove view: a process of the graph that subscribes to every topic, as the
//! recorder does, and serves them to the Foxglove app over its WebSocket protocol with the
//! official SDK (`foxglove`). Every topic is a channel of JSON messages in their named form
//! (`aware_interfaces::named`: words for codes, each action's probability by name) with that
//! form's JSON Schema, so Foxglove's panels show and plot them by field name
//! (`/aware/belief/prediction.p_action.gather_state`, `.alpha_s_mean`, `.regret`, …); a
//! channel is its topic with a leading slash, as Foxglove's message paths expect. Beside them,
//! `/aware/belief/figure`: the belief on the running task as `aware plot` draws the paper's
//! Fig. 4, a `foxglove.CompressedImage` (PNG) for the Image panel, redrawn with each new
//! estimate at most four times a second (`figure_ms`; [`figure`]).
//!
//! Like the recorder it runs off the hot core (the launcher places it on a CPU the graph does
//! not use when the graph is pinned), but unlike it no publisher wakes it: it reads its
//! subscribers (taps, without listeners) every [`FRAME`], so the hot path pays only the
//! sample in its queue, never a wake-up of another core (the SDK's sockets run on its own
//! threads).

pub mod figure;

use aware_interfaces::codec::decode;
use aware_interfaces::services;
use aware_recorder::ports::{TapPort, inspect, named_schema, tap};
use aware_runtime::{
    Exit, Next, Ports, Process, ProcessDef, ProcessError, RuntimeError, ServiceArgs, ServiceFile,
    announce_ready, run_loop,
};

/// How often the view reads what the graph published (the Foxglove app draws at about this
/// rate; a tap holds [`aware_runtime::BUFFER`] samples, far more than a frame's).
pub const FRAME: std::time::Duration = std::time::Duration::from_millis(20);

/// The channel of the belief's drawing.
pub const FIGURE_CHANNEL: &str = "/aware/belief/figure";

/// Where it serves (`[process]` of its configuration; `aware launch --foxglove[=PORT]`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// The address to listen on: this machine only, by default.
    pub host: String,
    /// The port (Foxglove's default: 8765).
    pub port: u16,
    /// The least time (ms) between two drawings of the belief on `/aware/belief/figure`
    /// (each takes about 14 ms of the view's core); 0: no drawing.
    pub figure_ms: u64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            host: "127.0.0.1".into(),
            port: 8765,
            figure_ms: 250,
        }
    }
}

/// The process in the process table.
pub const PROCESS: ProcessDef = ProcessDef::new::<FoxgloveProcess>(
    "foxglove",
    "serves every topic to the Foxglove app (WebSocket)",
);

#[derive(Debug)]
pub struct FoxgloveProcess;

/// The topics it serves: all but the processes' ready messages.
pub fn topics() -> Vec<&'static str> {
    services::ALL
        .iter()
        .map(|s| s.name)
        .filter(|t| *t != services::LAUNCH_READY.name())
        .collect()
}

impl Process for FoxgloveProcess {
    type Settings = Settings;

    fn ports(_: &ServiceFile<Settings>) -> Ports {
        Ports {
            subscribes: topics(),
            ..Ports::default()
        }
    }

    fn validate(config: &ServiceFile<Settings>) -> Result<(), String> {
        if config.process.host.trim().is_empty() {
            return Err("host must not be empty (127.0.0.1: this machine only)".into());
        }
        Ok(())
    }

    fn run(args: &ServiceArgs, config: ServiceFile<Settings>) -> Result<Exit, ProcessError> {
        Ok(run(args, &config.process)?)
    }
}

/// Why the view could not start.
#[derive(Debug)]
pub enum FoxgloveError {
    Runtime(RuntimeError),
    Sdk(String),
}

impl std::fmt::Display for FoxgloveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FoxgloveError::Runtime(e) => write!(f, "{e}"),
            FoxgloveError::Sdk(e) => write!(f, "foxglove: {e}"),
        }
    }
}

impl std::error::Error for FoxgloveError {}

impl From<RuntimeError> for FoxgloveError {
    fn from(e: RuntimeError) -> Self {
        FoxgloveError::Runtime(e)
    }
}

/// Serves the graph until a termination signal arrives.
pub fn run(args: &ServiceArgs, settings: &Settings) -> Result<Exit, FoxgloveError> {
    let rt = args.runtime()?;
    let names = topics();
    // Taps, not subscribers with listeners: no publisher of the graph wakes the view (a
    // wake-up of another core is what would cost the hot path); it reads them FRAME apart,
    // woken only by the launcher's control (the session's start and end are rare).
    let ports: Vec<Box<dyn TapPort>> = names
        .iter()
        .map(|t| tap(&rt, t))
        .collect::<Result<_, _>>()?;
    let control = rt.subscriber(services::LAUNCH_CONTROL)?;
    // A context of its own: nothing else in the process logs to these channels.
    let ctx = foxglove::Context::new();
    let mut channels = Vec::with_capacity(names.len());
    for (name, port) in names.iter().zip(&ports) {
        let schema = named_schema(name).unwrap_or_default();
        // A leading slash, as Foxglove's message paths expect (`/aware/task/events.kind`).
        let channel = foxglove::ChannelBuilder::new(format!("/{name}"))
            .message_encoding("json")
            .schema(foxglove::Schema::new(
                port.spec().type_name,
                "jsonschema",
                schema,
            ))
            .context(&ctx)
            .build_raw()
            .map_err(|e| FoxgloveError::Sdk(format!("channel {name}: {e}")))?;
        channels.push(channel);
    }
    let figure_channel = foxglove::ChannelBuilder::new(FIGURE_CHANNEL)
        .context(&ctx)
        .build::<foxglove::messages::CompressedImage>();
    let drawing = settings.figure_ms > 0;
    let mut figure = figure::Figure::new(std::time::Duration::from_millis(settings.figure_ms));
    let server = foxglove::WebSocketServer::new()
        .name("aware")
        .bind(settings.host.clone(), settings.port)
        .context(&ctx)
        .start_blocking()
        .map_err(|e| {
            FoxgloveError::Sdk(format!(
                "cannot serve on {}:{}: {e}",
                settings.host, settings.port
            ))
        })?;
    tracing::info!(
        "foxglove: serving {} topics on ws://{}:{} (Foxglove: Open connection, Foxglove WebSocket)",
        channels.len() + 1,
        settings.host,
        server.port()
    );
    let _ready = announce_ready(&rt)?;
    let mut bad = 0u64;
    let mut serve = |bad: &mut u64| -> Result<(), RuntimeError> {
        for ((port, channel), name) in ports.iter().zip(&channels).zip(&names) {
            port.drain(&mut |_, bytes| match inspect(name, bytes) {
                Ok((_, json)) => {
                    if drawing {
                        feed(&mut figure, name, bytes);
                    }
                    match serde_json::to_vec(&json) {
                        Ok(text) => channel.log(&text),
                        Err(_) => *bad += 1,
                    }
                }
                Err(e) => {
                    *bad += 1;
                    if *bad <= 10 {
                        tracing::warn!(topic = *name, "not served: {e}");
                    }
                }
            })?;
        }
        let drawn = if drawing {
            figure.draw(std::time::Instant::now())
        } else {
            None
        };
        match drawn {
            Some(Ok(png)) => figure_channel.log(&foxglove::messages::CompressedImage {
                timestamp: None,
                frame_id: "belief".into(),
                data: png.into(),
                format: "png".into(),
            }),
            Some(Err(e)) => {
                *bad += 1;
                if *bad <= 10 {
                    tracing::warn!("{e}");
                }
            }
            None => {}
        }
        Ok(())
    };
    let exit = run_loop(&[control.listener()], || {
        control.drain(|_| {})?;
        serve(&mut bad)?;
        Ok(Next::Wait(Some(FRAME)))
    })?;
    // What came since the last frame: the session's end, the last answers.
    serve(&mut bad)?;
    drop(server.stop());
    if bad > 0 {
        tracing::warn!(bad, "messages that did not decode were not served");
    }
    Ok(exit)
}

/// Gives the drawing what it needs of a sample of `name` (already checked by `inspect`).
fn feed(figure: &mut figure::Figure, name: &str, bytes: &[u8]) {
    if name == services::TASK_GRAPH.name() {
        if let Ok(m) = decode(bytes)
            && let Err(e) = figure.task(&m)
        {
            tracing::warn!("{e}");
        }
    } else if name == services::TASK_EVENTS.name() {
        if let Ok(m) = decode(bytes) {
            figure.event(&m);
        }
    } else if name == services::BELIEF_ESTIMATE.name() {
        if let Ok(m) = decode(bytes) {
            figure.estimate(&m);
        }
    } else if name == services::BELIEF_PREDICTION.name()
        && let Ok(m) = decode(bytes)
    {
        figure.prediction(&m);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_served_topic_has_a_named_schema() {
        for t in topics() {
            let schema = named_schema(t).unwrap();
            let v: serde_json::Value = serde_json::from_slice(&schema).unwrap();
            assert!(v.is_object(), "{t}");
        }
        assert!(!topics().contains(&services::LAUNCH_READY.name()));
    }
}
