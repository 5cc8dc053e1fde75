//! The plan of a graph: which processes, how each is started, in which order. A launch file
//! ([`load`]) and the typed builder ([`Plan::new`], [`Plan::with`], [`Plan::add`]) make the
//! same [`Plan`]; both validate a built-in's settings against its [`ProcessDef`] when the
//! process is added (a launch file's errors name the file and line), and order the start so
//! that each process starts after the publishers of what it needs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use aware_core::experiment::{ExperimentConfig, SessionConfig};
use aware_interfaces::services;
use aware_recorder::file::Recording;
use aware_recorder::play::PlayerConfig;
use aware_recorder::record::RecorderConfig;
use aware_runtime::ProcessDef;

use crate::LaunchError;

/// The built-in processes a launch file may name (`service = "..."`), in the order of the
/// binary's one table.
pub type Registry = [&'static ProcessDef];

fn plan_error(what: impl Into<String>) -> LaunchError {
    LaunchError::Plan(what.into())
}

// ---------------------------------------------------------------------------------------------
// The launch file

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct LaunchFile {
    #[serde(default)]
    graph: GraphSection,
    #[serde(default)]
    experiment: ExperimentSection,
    #[serde(default, rename = "process")]
    processes: Vec<ProcessSection>,
}

#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct GraphSection {
    /// The iceoryx2 domain; by default a new one per run.
    domain: Option<String>,
    /// How long a stopping process gets after SIGINT, then after SIGTERM, before SIGKILL.
    stop_timeout_ms: Option<u64>,
    /// Experiment seconds without a new event after which a running session has stalled.
    stall_timeout_s: Option<f64>,
}

#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ExperimentSection {
    seed: Option<toml::Spanned<u64>>,
    participants: Option<toml::Spanned<u32>>,
    /// Which simulated participant model the people follow (`memory_limited`, `habitual`, `chunked`,
    /// `spatial`, `rehearsal`).
    #[serde(default)]
    model: aware_core::experiment::PopulationModel,
    episodes: Option<toml::Spanned<usize>>,
    habituation: Option<toml::Spanned<usize>>,
    /// Experiment time runs this many times faster than real time.
    speed: Option<toml::Spanned<f64>>,
    /// Anything else of the session (rules, motion, task generator).
    session: Option<toml::Table>,
}

/// The ranges a launch file's values must lie in (the README lists them). A seed travels to
/// the processes inside TOML, whose integers are signed 64-bit.
pub const SPEED_MAX: f64 = 1000.0;
pub const SEED_MAX: u64 = i64::MAX as u64;
pub const PARTICIPANTS_MAX: u32 = 1000;
pub const EPISODES_MAX: usize = 10_000;
pub const STOP_TIMEOUT_MS_MAX: u64 = 600_000;
pub const RESTARTS_MAX: u32 = 1000;
pub const BACKOFF_MS_MAX: u64 = 60_000;
/// The longest `graph.stall_timeout_s` (a day), its default, and the least wall time the
/// watchdog waits whatever the speed (a loaded machine may pause a fast session for seconds).
pub const STALL_TIMEOUT_S_MAX: f64 = 86_400.0;
pub const STALL_TIMEOUT_S: f64 = 120.0;
pub const STALL_WALL_MIN: Duration = Duration::from_secs(15);

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ProcessSection {
    name: toml::Spanned<String>,
    /// A built-in service (see the registry).
    service: Option<toml::Spanned<String>>,
    /// Or any executable (a lab's own driver).
    exec: Option<toml::Spanned<String>>,
    #[serde(default)]
    args: Vec<String>,
    #[serde(default)]
    env: BTreeMap<String, String>,
    /// Services this process publishes (built-ins: known).
    #[serde(default)]
    publishes: Vec<String>,
    /// Services that must exist before it starts (built-ins: known).
    #[serde(default)]
    needs: Vec<toml::Spanned<String>>,
    /// The process's own settings (its `[process]` table).
    config: Option<toml::Spanned<toml::Table>>,
    #[serde(default)]
    restart: Restart,
    /// A required process that cannot be kept alive stops the graph.
    #[serde(default = "yes")]
    required: bool,
    /// `null` (default) or `inherit` (the launcher's stdin/stdout, for a line-protocol board).
    #[serde(default)]
    stdio: StdioMode,
    /// CPUs the process may run on (default: any the launcher may use).
    cpus: Option<toml::Spanned<Vec<usize>>>,
    /// A real-time priority (SCHED_FIFO, 1-99; default: an ordinary process). Needs root or
    /// CAP_SYS_NICE.
    priority: Option<toml::Spanned<i64>>,
    /// An ordinary process at this niceness (1-19: a smaller share of the CPU, and later on
    /// it when others are woken with it; no privileges needed). Not with `priority`.
    nice: Option<toml::Spanned<i64>>,
}

fn yes() -> bool {
    true
}

/// Whether a process that died is started again.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Restart {
    #[default]
    Never,
    OnFailure {
        #[serde(default = "three")]
        max_restarts: u32,
        #[serde(default = "backoff")]
        backoff_ms: u64,
    },
}

fn three() -> u32 {
    3
}
fn backoff() -> u64 {
    200
}

/// What a process's stdin and stdout are.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StdioMode {
    #[default]
    Null,
    /// The launcher's own (a line-protocol board speaks on them).
    Inherit,
}

/// How a process is scheduled.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Scheduling {
    /// As the launcher is.
    #[default]
    Inherit,
    /// An ordinary (SCHED_OTHER) process, whatever the launcher is.
    Ordinary,
    /// SCHED_FIFO at this priority (1-99; needs root or CAP_SYS_NICE).
    Fifo(i32),
    /// An ordinary process at this niceness (1-19; anyone may lower their own priority).
    Nice(i32),
}

/// Overrides of a launch file's experiment and domain (the command line's).
#[derive(Debug, Default, Clone)]
pub struct Overrides {
    pub domain: Option<String>,
    pub speed: Option<f64>,
    pub participants: Option<u32>,
    pub episodes: Option<usize>,
    pub habituation: Option<usize>,
    pub seed: Option<u64>,
}

// ---------------------------------------------------------------------------------------------
// The plan

/// A process of the plan.
#[derive(Debug, Clone)]
pub struct ProcessPlan {
    pub name: String,
    pub program: PathBuf,
    pub args: Vec<String>,
    pub env: BTreeMap<String, String>,
    /// The built-in it runs (`aware service NAME`), if it is one.
    pub builtin: Option<&'static ProcessDef>,
    pub publishes: Vec<String>,
    pub subscribes: Vec<String>,
    pub needs: Vec<String>,
    /// Its settings (the `[process]` table).
    pub settings: toml::Table,
    /// The configuration it is started with (AWARE_CONFIG): the experiment and its settings.
    pub config: String,
    pub restart: Restart,
    pub required: bool,
    pub stdio: StdioMode,
    /// CPUs the process may run on (empty: any).
    pub cpus: Vec<usize>,
    pub scheduling: Scheduling,
    /// Stopped after every other process (the recorder: it must see everything).
    pub stop_last: bool,
}

impl ProcessPlan {
    /// Any executable, with what it publishes and what it needs before it starts.
    pub fn exec(name: &str, program: PathBuf, args: Vec<String>) -> ProcessPlan {
        ProcessPlan {
            name: name.to_string(),
            program,
            args,
            env: BTreeMap::new(),
            builtin: None,
            publishes: Vec::new(),
            subscribes: Vec::new(),
            needs: Vec::new(),
            settings: toml::Table::new(),
            config: String::new(),
            restart: Restart::Never,
            required: true,
            stdio: StdioMode::Null,
            cpus: Vec::new(),
            scheduling: Scheduling::Inherit,
            stop_last: false,
        }
    }

    /// The name of the built-in it runs.
    pub fn builtin_name(&self) -> Option<&'static str> {
        self.builtin.map(|d| d.name)
    }
}

/// The resolved graph: processes in start order.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The launch file it was read from.
    pub file: Option<PathBuf>,
    pub domain: String,
    experiment: ExperimentConfig,
    /// Experiment time runs this many times faster than real time.
    pub speed: f64,
    pub processes: Vec<ProcessPlan>,
    /// How long a stopping process gets after SIGINT, then after SIGTERM, before SIGKILL.
    pub stop_timeout: Duration,
    /// Experiment seconds without a new event after which a running session has stalled
    /// and ends with an error (so does an episode of more than
    /// [`crate::supervise::EPISODE_EVENTS_MAX`] events); 0: never (a person at a board may
    /// pause as long as they like).
    pub stall_timeout_s: f64,
    /// The recording the recorder writes.
    pub recording: Option<PathBuf>,
}

/// A domain of its own for a run.
fn fresh_domain() -> String {
    format!(
        "run{}x{:x}",
        std::process::id(),
        aware_runtime::monotonic_ns() & 0xffff_ffff
    )
}

/// The `aware` binary: every built-in runs as `aware service NAME`.
fn me() -> Result<PathBuf, LaunchError> {
    std::env::current_exe().map_err(LaunchError::io("cannot find the aware binary itself"))
}

/// The configuration a process gets (AWARE_CONFIG): the experiment and its own table.
fn process_config(experiment: &ExperimentConfig, own: &toml::Table) -> Result<String, String> {
    let experiment = toml::Value::try_from(experiment).map_err(|e| e.to_string())?;
    toml::to_string(&toml::Table::from_iter([
        ("experiment".to_string(), experiment),
        ("process".to_string(), toml::Value::Table(own.clone())),
    ]))
    .map_err(|e| e.to_string())
}

/// Settings as a `[process]` table.
fn settings_table(settings: &impl serde::Serialize) -> Result<toml::Table, LaunchError> {
    toml::Table::try_from(settings).map_err(|e| plan_error(format!("settings: {e}")))
}

impl Plan {
    /// An empty plan of `experiment` in a new domain, at real-time speed.
    pub fn new(experiment: ExperimentConfig) -> Plan {
        Plan {
            file: None,
            domain: fresh_domain(),
            experiment,
            speed: 1.0,
            processes: Vec::new(),
            stop_timeout: Duration::from_millis(2_000),
            stall_timeout_s: STALL_TIMEOUT_S,
            recording: None,
        }
    }

    /// Who may publish on each service the plan's processes publish: those processes (their
    /// nodes carry their names), and on those the launcher publishes too, the launcher's
    /// own nodes. Every process of the plan gets it ([`aware_runtime::PUBLISHERS_ENV`]), so
    /// a sample of any other publisher is rejected with its source.
    pub fn admission(&self) -> aware_runtime::Admission {
        let mut admission = aware_runtime::Admission::default();
        for p in &self.processes {
            for service in &p.publishes {
                admission.admit(service, &p.name);
            }
        }
        for service in crate::supervise::PUBLISHES {
            if admission.of(service).is_some() {
                for node in crate::supervise::NODES {
                    admission.admit(service, node);
                }
            }
        }
        admission
    }

    /// The wall time without a new event after which the session has stalled, if ever.
    pub fn stall_timeout(&self) -> Option<Duration> {
        (self.stall_timeout_s > 0.0)
            .then(|| Duration::from_secs_f64(self.stall_timeout_s / self.speed).max(STALL_WALL_MIN))
    }

    /// The experiment every process gets.
    pub fn experiment(&self) -> &ExperimentConfig {
        &self.experiment
    }

    /// What the plan came from, for messages.
    pub fn source(&self) -> String {
        self.file
            .as_ref()
            .map_or("the plan".to_string(), |f| f.display().to_string())
    }

    /// The settings of the first process running the built-in `name`.
    pub fn builtin_config(&self, name: &str) -> Option<toml::Table> {
        self.processes
            .iter()
            .find(|p| p.builtin_name() == Some(name))
            .map(|p| p.settings.clone())
    }

    /// The built-in `def` as the process `name` with `settings`, which are validated, and
    /// from which its ports follow. The error says what is wrong with the settings.
    pub fn builtin(
        &self,
        def: &'static ProcessDef,
        name: &str,
        settings: toml::Table,
    ) -> Result<ProcessPlan, String> {
        let ports = def.ports(&self.experiment, &settings)?;
        let owned = |v: Vec<&str>| v.into_iter().map(str::to_string).collect();
        Ok(ProcessPlan {
            args: vec!["service".to_string(), def.name.to_string()],
            builtin: Some(def),
            publishes: owned(ports.publishes),
            subscribes: owned(ports.subscribes),
            needs: owned(ports.needs),
            config: process_config(&self.experiment, &settings)?,
            settings,
            stop_last: def.stop_last,
            ..ProcessPlan::exec(name, me().map_err(|e| e.to_string())?, Vec::new())
        })
    }

    /// Adds `p`; its name must be new.
    pub fn add(&mut self, p: ProcessPlan) -> Result<&mut ProcessPlan, LaunchError> {
        if self.processes.iter().any(|q| q.name == p.name) {
            return Err(plan_error(format!(
                "{}: a second process called {:?}",
                self.source(),
                p.name
            )));
        }
        self.processes.push(p);
        let last = self.processes.len() - 1;
        Ok(&mut self.processes[last])
    }

    /// Adds the built-in `def` under its own name with typed `settings`.
    pub fn with(
        self,
        def: &'static ProcessDef,
        settings: &impl serde::Serialize,
    ) -> Result<Plan, LaunchError> {
        self.with_as(def, def.name, settings)
    }

    /// Adds the built-in `def` as the process `name` with typed `settings`.
    pub fn with_as(
        mut self,
        def: &'static ProcessDef,
        name: &str,
        settings: &impl serde::Serialize,
    ) -> Result<Plan, LaunchError> {
        let p = self
            .builtin(def, name, settings_table(settings)?)
            .map_err(|e| plan_error(format!("config of {name}: {e}")))?;
        self.add(p)?;
        Ok(self)
    }

    /// Puts the processes in start order: each after the publishers of what it needs.
    pub fn ordered(mut self) -> Result<Plan, LaunchError> {
        self.order(|name| name.to_string())?;
        Ok(self)
    }

    /// [`Plan::ordered`] in place; a cycle is refused naming its processes by `label`.
    fn order(&mut self, label: impl Fn(&str) -> String) -> Result<(), LaunchError> {
        let order = start_order(&self.processes).map_err(|cycle| {
            let names: Vec<String> = cycle.iter().map(|n| label(n)).collect();
            plan_error(format!(
                "{}: the required services form a cycle: {}",
                self.source(),
                names.join(" -> ")
            ))
        })?;
        self.processes = order
            .into_iter()
            .map(|i| self.processes[i].clone())
            .collect();
        Ok(())
    }

    /// Turns the processes `names` into players of `recording` (read from `from`): each plays
    /// what the process it replaces published.
    pub fn replace_with_players(
        &mut self,
        names: &[String],
        recording: &Recording,
        from: &Path,
        rate: f64,
        max: bool,
    ) -> Result<(), LaunchError> {
        // With a live task server, the players follow its events (see PlayerConfig).
        let events = services::TASK_EVENTS.name();
        let follow_events = recording.channel_of(events).is_some()
            && self
                .processes
                .iter()
                .any(|p| p.publishes.iter().any(|s| s == events))
            && !self
                .processes
                .iter()
                .any(|p| names.contains(&p.name) && p.publishes.iter().any(|s| s == events));
        for name in names {
            let source = self.source();
            let all: Vec<String> = self.processes.iter().map(|p| p.name.clone()).collect();
            let Some(i) = self.processes.iter().position(|p| &p.name == name) else {
                return Err(plan_error(format!(
                    "--replace {name}: {source} has no process {name:?} (it has {})",
                    all.join(", ")
                )));
            };
            let replaced = &self.processes[i];
            if replaced.publishes.is_empty() {
                return Err(plan_error(format!(
                    "--replace {name}: the process publishes nothing a recording could replay"
                )));
            }
            let config = PlayerConfig {
                file: std::path::absolute(from)
                    .unwrap_or_else(|_| from.to_path_buf())
                    .to_string_lossy()
                    .into_owned(),
                topics: replaced.publishes.clone(),
                rate,
                max,
                wait_start: true,
                follow_events,
                ..Default::default()
            };
            aware_recorder::play::check(recording, &config)
                .map_err(|e| plan_error(format!("--replace {name}: {e}")))?;
            let player = self
                .builtin(
                    &aware_recorder::play::PROCESS,
                    name,
                    settings_table(&config)?,
                )
                .map_err(|e| plan_error(format!("--replace {name}: {e}")))?;
            // Where and how it runs stays as it was.
            let replaced = &self.processes[i];
            self.processes[i] = ProcessPlan {
                env: replaced.env.clone(),
                required: replaced.required,
                cpus: replaced.cpus.clone(),
                scheduling: replaced.scheduling,
                ..player
            };
        }
        Ok(())
    }

    /// Adds the recorder, which starts last and stops last, writing `output`. When the plan
    /// placed every process, it runs on the CPUs they leave free: it wakes on every message
    /// and is not part of the hot path.
    pub fn add_recorder(
        &mut self,
        output: &Path,
        include: Vec<String>,
        exclude: Vec<String>,
        created_by: String,
    ) -> Result<(), LaunchError> {
        let name = "recorder";
        if self.processes.iter().any(|p| p.name == name) {
            return Err(plan_error(format!(
                "--record: the launch file already has a process called {name:?}"
            )));
        }
        let mut config = RecorderConfig {
            output: std::path::absolute(output)
                .unwrap_or(output.to_path_buf())
                .to_string_lossy()
                .into_owned(),
            include,
            created_by,
            launch_file: self
                .file
                .as_ref()
                .and_then(|f| std::path::absolute(f).ok())
                .map(|p| p.to_string_lossy().into_owned()),
            resolved: Some(crate::describe::describe(self)),
            processes: self
                .processes
                .iter()
                .map(|p| (p.name.clone(), p.config.clone()))
                .collect(),
            ..Default::default()
        };
        if !exclude.is_empty() {
            config.exclude = exclude;
        }
        self.add_watcher(
            &aware_recorder::record::PROCESS,
            name,
            settings_table(&config)?,
        )
        .map_err(|e| plan_error(format!("--record: {e}")))?;
        self.recording = Some(output.to_path_buf());
        Ok(())
    }

    /// Adds the built-in `def` as `name` with `settings`: a process that only watches the graph
    /// (the recorder, the Foxglove view). When every process of the graph is pinned, it runs on
    /// the CPUs they leave (off the hot core); else anywhere.
    pub fn add_watcher(
        &mut self,
        def: &'static ProcessDef,
        name: &str,
        settings: toml::Table,
    ) -> Result<(), String> {
        if self.processes.iter().any(|p| p.name == name) {
            return Err(format!(
                "the launch file already has a process called {name:?}"
            ));
        }
        let mut cpus = Vec::new();
        if self.processes.iter().all(|p| !p.cpus.is_empty()) {
            cpus = crate::spawn::usable_cpus();
            cpus.retain(|c| !self.processes.iter().any(|p| p.cpus.contains(c)));
        }
        let watcher = self.builtin(def, name, settings)?;
        self.add(ProcessPlan { cpus, ..watcher })
            .map_err(|e| e.to_string())?;
        Ok(())
    }
}

/// 1-based line of a byte offset.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

fn find_in_path(program: &str, base: &Path) -> Option<PathBuf> {
    let p = Path::new(program);
    if p.components().count() > 1 {
        let candidate = if p.is_absolute() {
            p.to_path_buf()
        } else {
            base.join(p)
        };
        return candidate.is_file().then_some(candidate);
    }
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(program))
            .find(|c| c.is_file())
    })
}

/// Reads and validates the launch file at `path` (with `over` applied); `registry` is every
/// built-in a process may name.
pub fn load(path: &Path, over: &Overrides, registry: &Registry) -> Result<Plan, LaunchError> {
    let text = aware_interfaces::text::read_text(path).map_err(|e| plan_error(e.to_string()))?;
    parse(&text, path, over, registry)
}

/// [`load`] of the launch file `text`, read from `path`.
pub fn parse(
    text: &str,
    path: &Path,
    over: &Overrides,
    registry: &Registry,
) -> Result<Plan, LaunchError> {
    let file: LaunchFile =
        toml::from_str(text).map_err(|e| plan_error(format!("{}: {e}", path.display())))?;
    let at =
        |span: std::ops::Range<usize>| format!("{}:{}", path.display(), line_of(text, span.start));
    let base = path.parent().unwrap_or(Path::new("."));

    let mut session = match &file.experiment.session {
        Some(t) => toml::Value::Table(t.clone())
            .try_into::<SessionConfig>()
            .map_err(|e| plan_error(format!("{}: [experiment.session]: {e}", path.display())))?,
        None => SessionConfig::default(),
    };
    // Each value from the command line or the file, checked against its range; an error says
    // where the value came from (the flag, or the file and line).
    let x = &file.experiment;
    let setting =
        |flag: &str, over: bool, value: String, span: Option<std::ops::Range<usize>>| match (
            over, span,
        ) {
            (true, _) => format!("--{flag} {value}"),
            (false, Some(span)) => format!("{}: experiment.{flag} = {value}", at(span)),
            (false, None) => format!("{}: experiment.{flag} = {value}", path.display()),
        };
    fn pick<T: Copy>(over: Option<T>, file: &Option<toml::Spanned<T>>, default: T) -> T {
        over.or(file.as_ref().map(|s| *s.get_ref()))
            .unwrap_or(default)
    }
    fn span<T>(file: &Option<toml::Spanned<T>>) -> Option<std::ops::Range<usize>> {
        file.as_ref().map(|s| s.span())
    }
    let out_of_range = |flag: &str, over: bool, span, value: String, range: &str| {
        plan_error(format!(
            "{} is out of range: {range}",
            setting(flag, over, value, span)
        ))
    };
    let seed = pick(over.seed, &x.seed, 1);
    if seed > SEED_MAX {
        return Err(out_of_range(
            "seed",
            over.seed.is_some(),
            span(&x.seed),
            seed.to_string(),
            &format!("a seed is 0 to {SEED_MAX}"),
        ));
    }
    for (flag, o, v, default, slot) in [
        (
            "episodes",
            over.episodes,
            &x.episodes,
            20,
            &mut session.episodes,
        ),
        (
            "habituation",
            over.habituation,
            &x.habituation,
            5,
            &mut session.habituation_episodes,
        ),
    ] {
        *slot = pick(o, v, default);
        if *slot > EPISODES_MAX {
            return Err(out_of_range(
                flag,
                o.is_some(),
                span(v),
                slot.to_string(),
                &format!("0 to {EPISODES_MAX} per participant"),
            ));
        }
    }
    let participants = pick(over.participants, &x.participants, 9);
    if !(1..=PARTICIPANTS_MAX).contains(&participants) {
        return Err(out_of_range(
            "participants",
            over.participants.is_some(),
            span(&x.participants),
            participants.to_string(),
            &format!("1 to {PARTICIPANTS_MAX} participants"),
        ));
    }
    let speed = pick(over.speed, &x.speed, 1.0);
    if !(speed.is_finite() && speed > 0.0 && speed <= SPEED_MAX) {
        return Err(out_of_range(
            "speed",
            over.speed.is_some(),
            span(&x.speed),
            format!("{speed:?}"),
            &format!("experiment time runs 0 < speed <= {SPEED_MAX} times as fast as real time"),
        ));
    }
    let experiment = ExperimentConfig {
        seed,
        participants,
        model: x.model,
        session,
    };
    let mut plan = Plan::new(experiment);
    if let Some(d) = over.domain.clone().or(file.graph.domain.clone()) {
        plan.domain = d;
    }
    aware_runtime::domain_config(&plan.domain)
        .map_err(|e| plan_error(format!("{}: graph.domain: {e}", path.display())))?;
    plan.file = Some(path.to_path_buf());
    plan.speed = speed;
    let stop_timeout_ms = file.graph.stop_timeout_ms.unwrap_or(2_000);
    if !(1..=STOP_TIMEOUT_MS_MAX).contains(&stop_timeout_ms) {
        return Err(plan_error(format!(
            "{}: graph.stop_timeout_ms = {stop_timeout_ms} is out of range: 1 to {STOP_TIMEOUT_MS_MAX}",
            path.display()
        )));
    }
    plan.stop_timeout = Duration::from_millis(stop_timeout_ms);
    let stall = file.graph.stall_timeout_s.unwrap_or(STALL_TIMEOUT_S);
    if !(0.0..=STALL_TIMEOUT_S_MAX).contains(&stall) {
        return Err(plan_error(format!(
            "{}: graph.stall_timeout_s = {stall:?} is out of range: 0 (never) to {STALL_TIMEOUT_S_MAX:?} seconds of experiment time",
            path.display()
        )));
    }
    plan.stall_timeout_s = stall;

    let mut lines: BTreeMap<String, usize> = BTreeMap::new();
    for p in &file.processes {
        let name = p.name.get_ref().clone();
        if let Some(first) = lines.get(&name) {
            return Err(plan_error(format!(
                "{}: process name {name:?} is used twice (first at line {first})",
                at(p.name.span())
            )));
        }
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(plan_error(format!(
                "{}: process name {name:?}: use letters, digits, '-' and '_'",
                at(p.name.span())
            )));
        }
        lines.insert(name.clone(), line_of(text, p.name.span().start));
        let mut process = match (&p.service, &p.exec) {
            (Some(s), None) => {
                let service = s.get_ref();
                let Some(def) = registry.iter().find(|d| d.name == service) else {
                    let names: Vec<&str> = registry.iter().map(|d| d.name).collect();
                    return Err(plan_error(format!(
                        "{}: service = {service:?} is not a built-in service ({})",
                        at(s.span()),
                        names.join(", ")
                    )));
                };
                if let Some(why) = def.never_restart
                    && p.restart != Restart::Never
                {
                    return Err(plan_error(format!(
                        "{}: the {service} cannot be restarted ({why}); use restart = \"never\"",
                        at(p.name.span())
                    )));
                }
                let (settings, where_) = match &p.config {
                    Some(c) => (c.get_ref().clone(), at(c.span())),
                    None => (toml::Table::new(), at(p.name.span())),
                };
                plan.builtin(def, &name, settings)
                    .map_err(|e| plan_error(format!("{where_}: config of {name}: {e}")))?
            }
            (None, Some(e)) => {
                let program = find_in_path(e.get_ref(), base).ok_or_else(|| {
                    plan_error(format!(
                        "{}: exec = {:?}: no such executable",
                        at(e.span()),
                        e.get_ref()
                    ))
                })?;
                for n in &p.needs {
                    if services::find(n.get_ref()).is_none()
                        && !file
                            .processes
                            .iter()
                            .any(|q| q.publishes.contains(n.get_ref()))
                    {
                        return Err(plan_error(format!(
                            "{}: needs = {:?}: no process publishes it",
                            at(n.span()),
                            n.get_ref()
                        )));
                    }
                }
                let needs: Vec<String> = p.needs.iter().map(|n| n.get_ref().clone()).collect();
                let settings = p.config.as_ref().map(|c| c.get_ref().clone());
                ProcessPlan {
                    publishes: p.publishes.clone(),
                    subscribes: needs.clone(),
                    needs,
                    config: process_config(plan.experiment(), &settings.unwrap_or_default())
                        .map_err(plan_error)?,
                    ..ProcessPlan::exec(&name, program, p.args.clone())
                }
            }
            (Some(s), Some(_)) => {
                return Err(plan_error(format!(
                    "{}: a process has either service or exec, not both",
                    at(s.span())
                )));
            }
            (None, None) => {
                return Err(plan_error(format!(
                    "{}: process {name:?} needs service = ... or exec = ...",
                    at(p.name.span())
                )));
            }
        };
        if let Restart::OnFailure {
            max_restarts,
            backoff_ms,
        } = p.restart
            && (max_restarts > RESTARTS_MAX || backoff_ms > BACKOFF_MS_MAX)
        {
            return Err(plan_error(format!(
                "{}: restart of {name}: max_restarts is 0 to {RESTARTS_MAX}, backoff_ms 0 to {BACKOFF_MS_MAX} (got {max_restarts}, {backoff_ms})",
                at(p.name.span())
            )));
        }
        process.env = p.env.clone();
        process.restart = p.restart;
        process.required = p.required;
        process.stdio = p.stdio;
        if let Some(c) = &p.cpus {
            let usable = crate::spawn::usable_cpus();
            if c.get_ref().is_empty() {
                return Err(plan_error(format!(
                    "{}: cpus = []: name at least one CPU",
                    at(c.span())
                )));
            }
            if let Some(bad) = c.get_ref().iter().find(|c| !usable.contains(c)) {
                return Err(plan_error(format!(
                    "{}: cpus: CPU {bad} is not one this launcher may use (usable: {usable:?})",
                    at(c.span())
                )));
            }
            process.cpus = c.get_ref().clone();
        }
        // A scheduling number in its range, or the error that names it where it is.
        let ranged =
            |v: &toml::Spanned<i64>, key: &str, range: std::ops::RangeInclusive<i64>, why: &str| {
                if range.contains(v.get_ref()) {
                    Ok(*v.get_ref() as i32)
                } else {
                    Err(plan_error(format!(
                        "{}: {key} = {}: {why}",
                        at(v.span()),
                        v.get_ref()
                    )))
                }
            };
        if let Some(v) = &p.priority {
            let q = ranged(v, "priority", 1..=99, "a SCHED_FIFO priority is 1 to 99")?;
            process.scheduling = Scheduling::Fifo(q);
        }
        if let Some(n) = &p.nice {
            if p.priority.is_some() {
                return Err(plan_error(format!(
                    "{}: nice with priority: a process is either real-time (priority) or ordinary at a niceness (nice), not both",
                    at(n.span())
                )));
            }
            let why = "a niceness is 1 to 19 (a lower priority than the launcher's; 0 is the default, leave it out)";
            process.scheduling = Scheduling::Nice(ranged(n, "nice", 1..=19, why)?);
        }
        plan.add(process)?;
    }
    if plan.processes.is_empty() {
        return Err(plan_error(format!("{}: no [[process]]", path.display())));
    }
    plan.order(|n| format!("{n} (line {})", lines.get(n).copied().unwrap_or(0)))?;
    Ok(plan)
}

/// Processes ordered so that each starts after the publishers of what it needs; a cycle is
/// returned as the names along it.
fn start_order(plans: &[ProcessPlan]) -> Result<Vec<usize>, Vec<String>> {
    let producers = |service: &str| -> Vec<usize> {
        (0..plans.len())
            .filter(|&j| plans[j].publishes.iter().any(|s| s == service))
            .collect()
    };
    let deps: Vec<Vec<usize>> = plans
        .iter()
        .enumerate()
        .map(|(i, p)| {
            p.needs
                .iter()
                .flat_map(|s| producers(s))
                .filter(|&j| j != i)
                .collect()
        })
        .collect();
    let mut state = vec![0u8; plans.len()]; // 0 new, 1 on the stack, 2 done
    let mut order = Vec::new();
    fn visit(
        i: usize,
        deps: &[Vec<usize>],
        state: &mut [u8],
        order: &mut Vec<usize>,
        stack: &mut Vec<usize>,
    ) -> Result<(), Vec<usize>> {
        match state[i] {
            2 => return Ok(()),
            1 => {
                let from = stack.iter().position(|&x| x == i).unwrap_or(0);
                let mut cycle = stack[from..].to_vec();
                cycle.push(i);
                return Err(cycle);
            }
            _ => {}
        }
        state[i] = 1;
        stack.push(i);
        for &j in &deps[i] {
            visit(j, deps, state, order, stack)?;
        }
        stack.pop();
        state[i] = 2;
        order.push(i);
        Ok(())
    }
    for i in 0..plans.len() {
        let mut stack = Vec::new();
        visit(i, &deps, &mut state, &mut order, &mut stack).map_err(|c| {
            c.into_iter()
                .map(|k| plans[k].name.clone())
                .collect::<Vec<_>>()
        })?;
    }
    Ok(order)
}
