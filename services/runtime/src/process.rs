//! What a process of the graph is to the rest of aware: one [`ProcessDef`] value per process
//! crate says its name, the ports it opens with a given configuration, its configuration type
//! and its `run`. The launcher (validation at load time, start order, the dry run,
//! `--replace`, `--record`) and `aware service NAME` read these values and nothing else, so a
//! process's ports are stated once, next to the code that opens them.

use std::fmt::Debug;

use aware_core::experiment::ExperimentConfig;
use aware_interfaces::services::Topic;
use serde::de::DeserializeOwned;

use crate::{Exit, ExperimentClock, Runtime, RuntimeError};

/// How the launcher starts a service process: its name, the domain, the shared experiment
/// clock, and its configuration (TOML text: `[experiment]` and `[process]` tables).
#[derive(Debug, Clone)]
pub struct ServiceArgs {
    pub name: String,
    pub domain: String,
    pub origin_ns: u64,
    pub speed: f64,
    pub config: String,
    /// A restart: the process joins a session that has begun.
    pub rejoining: bool,
}

impl ServiceArgs {
    /// The stream as this process reads it: a restarted process catches up on what came
    /// before it (see [`crate::EpisodeStream`]); one started with the graph has no past, so
    /// no stamp is compared with its start (a player's recorded stamps come from another
    /// clock). Take it just before announcing ready.
    pub fn episode_stream(&self) -> crate::EpisodeStream {
        if self.rejoining {
            crate::EpisodeStream::joining_at(self.clock().now_ns())
        } else {
            crate::EpisodeStream::default()
        }
    }

    /// The experiment clock of the run.
    pub fn clock(&self) -> ExperimentClock {
        ExperimentClock::new(self.origin_ns, self.speed)
    }

    /// The configuration, parsed (unknown keys are refused by the target type).
    pub fn parse<T: DeserializeOwned>(&self) -> Result<T, RuntimeError> {
        toml::from_str(&self.config).map_err(|e| self.config_error(e.to_string()))
    }

    /// An error in this process's configuration.
    pub fn config_error(&self, what: String) -> RuntimeError {
        RuntimeError::Config {
            process: self.name.clone(),
            what,
        }
    }

    /// Joins the domain as this process.
    pub fn runtime(&self) -> Result<Runtime, RuntimeError> {
        Runtime::new(&self.name, &self.domain)
    }
}

/// A process's whole configuration as the launcher hands it over: the experiment, and the
/// process's own settings (its `[process]` table, `config = { .. }` in a launch file). One
/// type for every process; unknown keys are refused.
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceFile<P> {
    #[serde(default)]
    pub experiment: ExperimentConfig,
    #[serde(default)]
    pub process: P,
}

/// Settings of a process that has none: an empty table, and nothing else, is accepted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct NoSettings {}

/// The services a process opens: what it publishes, what it subscribes to, and which of
/// those must exist before it starts (the launcher orders the start by them).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Ports {
    pub publishes: Vec<&'static str>,
    pub subscribes: Vec<&'static str>,
    pub needs: Vec<&'static str>,
}

impl Ports {
    /// It publishes `topic`.
    pub fn publishes<T>(mut self, topic: Topic<T>) -> Ports {
        self.publishes.push(topic.name());
        self
    }

    /// It subscribes to `topic` and cannot start before it exists.
    pub fn needs<T>(mut self, topic: Topic<T>) -> Ports {
        self.needs.push(topic.name());
        self.subscribes(topic)
    }

    /// It subscribes to `topic` (whoever publishes it may come later).
    pub fn subscribes<T>(mut self, topic: Topic<T>) -> Ports {
        self.subscribes.push(topic.name());
        self
    }
}

/// Why a process stopped with an error.
pub type ProcessError = Box<dyn std::error::Error + Send + Sync>;

/// A process of the graph: its settings, its ports, and its run. Implemented once per process
/// crate and turned into that crate's [`ProcessDef`] with [`ProcessDef::new`].
pub trait Process {
    /// Its own settings (the `[process]` table); `Default` is an empty table.
    type Settings: DeserializeOwned + Default;

    /// The ports it opens with `config`.
    fn ports(config: &ServiceFile<Self::Settings>) -> Ports;

    /// Refuses a configuration it cannot run with, saying why (checked when a launch file is
    /// loaded, and again when the process starts).
    fn validate(config: &ServiceFile<Self::Settings>) -> Result<(), String> {
        let _ = config;
        Ok(())
    }

    /// Runs the process until its work is done or a termination signal arrives.
    fn run(args: &ServiceArgs, config: ServiceFile<Self::Settings>) -> Result<Exit, ProcessError>;
}

/// One built-in process, as the launcher and `aware service` know it.
#[derive(Clone, Copy)]
pub struct ProcessDef {
    /// The name a launch file gives as `service = "..."`.
    pub name: &'static str,
    /// One line on what it does.
    pub about: &'static str,
    /// Why the launcher may never restart it, if it may not.
    pub never_restart: Option<&'static str>,
    /// Whether it is stopped after every other process (it must see everything).
    pub stop_last: bool,
    check: fn(&ExperimentConfig, &toml::Table) -> Result<Ports, String>,
    start: fn(&ServiceArgs) -> Result<Exit, ProcessError>,
}

impl Debug for ProcessDef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ProcessDef")
            .field("name", &self.name)
            .finish()
    }
}

impl PartialEq for ProcessDef {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
    }
}

impl ProcessDef {
    /// The process `P` under `name`: restartable, stopped in reverse start order.
    pub const fn new<P: Process>(name: &'static str, about: &'static str) -> ProcessDef {
        ProcessDef {
            name,
            about,
            never_restart: None,
            stop_last: false,
            check: check::<P>,
            start: start::<P>,
        }
    }

    /// Never restarted, because `why` (it owns state that a new instance would not have).
    pub const fn not_restartable(self, why: &'static str) -> ProcessDef {
        ProcessDef {
            never_restart: Some(why),
            ..self
        }
    }

    /// Stopped after every other process.
    pub const fn stopped_last(self) -> ProcessDef {
        ProcessDef {
            stop_last: true,
            ..self
        }
    }

    /// Parses and validates its settings (`process`, the `config = { .. }` of a launch file)
    /// with `experiment`, and says which ports it opens with them.
    pub fn ports(
        &self,
        experiment: &ExperimentConfig,
        process: &toml::Table,
    ) -> Result<Ports, String> {
        (self.check)(experiment, process)
    }

    /// Runs it with `args` (its configuration in `args.config`).
    pub fn run(&self, args: &ServiceArgs) -> Result<Exit, ProcessError> {
        (self.start)(args)
    }
}

fn check<P: Process>(
    experiment: &ExperimentConfig,
    process: &toml::Table,
) -> Result<Ports, String> {
    let config = ServiceFile {
        experiment: experiment.clone(),
        process: toml::Value::Table(process.clone())
            .try_into::<P::Settings>()
            .map_err(|e| e.to_string())?,
    };
    P::validate(&config)?;
    Ok(P::ports(&config))
}

fn start<P: Process>(args: &ServiceArgs) -> Result<Exit, ProcessError> {
    let config: ServiceFile<P::Settings> = args.parse()?;
    P::validate(&config).map_err(|what| args.config_error(what))?;
    P::run(args, config)
}
