//! `aware launch`, `aware graph` and `aware service`: the launcher that reads a launch file,
//! starts the process graph in its own iceoryx2 domain, supervises and stops it; and the entry
//! point of each built-in process.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use aware_core::belief::FilterConfig;
use aware_core::eval::{filter_predictions, moments, score};
use aware_core::experiment::{ExperimentConfig, SessionConfig};
use aware_core::record::{EpisodeRecord, LoggedEvent};
use aware_core::rules::{Event, HumanAction};
use aware_core::summary::summarise;
use aware_interfaces::log::{HeaderLine, LOG_FORMAT, LOG_VERSION, write_log};
use aware_interfaces::messages::*;
use aware_interfaces::services;
use aware_recorder::play::PlayerConfig;
use aware_recorder::record::RecorderConfig;
use aware_runtime::{Exit, Next, Runtime, ServiceArgs, run_loop};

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
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
struct ExperimentSection {
    seed: u64,
    participants: u32,
    episodes: usize,
    habituation: usize,
    /// Experiment time runs this many times faster than real time.
    speed: f64,
    /// Anything else of the session (rules, motion, task generator).
    session: Option<toml::Table>,
}

impl Default for ExperimentSection {
    fn default() -> Self {
        ExperimentSection {
            seed: 1,
            participants: 9,
            episodes: 20,
            habituation: 5,
            speed: 1.0,
            session: None,
        }
    }
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ProcessSection {
    name: toml::Spanned<String>,
    /// A built-in service: task-server, board, arm, belief, arbiter.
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
    #[serde(default)]
    config: toml::Table,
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
}

fn yes() -> bool {
    true
}

#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
enum Restart {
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

#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
enum StdioMode {
    #[default]
    Null,
    Inherit,
}

/// A process of the resolved graph.
#[derive(Debug, Clone)]
pub(crate) struct ProcessPlan {
    pub(crate) name: String,
    program: PathBuf,
    args: Vec<String>,
    pub(crate) env: BTreeMap<String, String>,
    builtin: Option<String>,
    publishes: Vec<String>,
    subscribes: Vec<String>,
    needs: Vec<String>,
    config: String,
    restart: Restart,
    required: bool,
    stdio: StdioMode,
    /// CPUs the process may run on (empty: any).
    pub(crate) cpus: Vec<usize>,
    /// SCHED_FIFO priority (None: an ordinary process).
    pub(crate) priority: Option<i32>,
    /// Stopped after every other process (the recorder: it must see everything).
    stop_last: bool,
}

/// The resolved graph: processes in start order.
#[derive(Debug)]
pub(crate) struct Plan {
    file: PathBuf,
    pub(crate) domain: String,
    experiment: ExperimentConfig,
    speed: f64,
    pub(crate) processes: Vec<ProcessPlan>,
    stop_timeout: Duration,
    /// The recording `--record` writes.
    recording: Option<PathBuf>,
}

impl Plan {
    /// The experiment every process gets.
    pub(crate) fn experiment(&self) -> &ExperimentConfig {
        &self.experiment
    }

    /// The `[process]` table of the first process running the built-in `service`.
    pub(crate) fn builtin_config(&self, service: &str) -> Option<toml::Table> {
        let p = self
            .processes
            .iter()
            .find(|p| p.builtin.as_deref() == Some(service))?;
        let mut whole: toml::Table = toml::from_str(&p.config).ok()?;
        match whole.remove("process") {
            Some(toml::Value::Table(t)) => Some(t),
            _ => None,
        }
    }
}

/// What the launcher itself reads (for the live output, the log and the checks).
const LAUNCHER_SUBSCRIBES: [&str; 6] = [
    services::LAUNCH_READY.name(),
    services::LAUNCH_CONTROL.name(),
    services::TASK_GRAPH.name(),
    services::TASK_EVENTS.name(),
    services::BELIEF_PREDICTION.name(),
    services::SA_ASSESSMENT.name(),
];

const BUILTINS: [&str; 5] = ["task-server", "board", "arm", "belief", "arbiter"];

/// What a built-in subscribes to (a superset of what it needs).
fn builtin_subscribes(service: &str, config: &toml::Table) -> Vec<&'static str> {
    use services::*;
    match service {
        "task-server" => vec![
            BOARD_BUTTONS.name(),
            ARM_MOTION.name(),
            LAUNCH_CONTROL.name(),
            SA_INTERVENTION.name(),
        ],
        _ => builtin_ports(service, config).1,
    }
}

/// What a built-in publishes and needs.
fn builtin_ports(service: &str, config: &toml::Table) -> (Vec<&'static str>, Vec<&'static str>) {
    use services::*;
    match service {
        "task-server" => (
            vec![
                TASK_GRAPH.name(),
                TASK_EVENTS.name(),
                SCREEN.name(),
                LAUNCH_CONTROL.name(),
            ],
            vec![],
        ),
        "board" => {
            if config.get("backend").and_then(|v| v.as_str()) == Some("lines") {
                (
                    vec![BOARD_BUTTONS.name()],
                    vec![SCREEN.name(), TASK_EVENTS.name()],
                )
            } else {
                (
                    vec![BOARD_BUTTONS.name()],
                    vec![TASK_GRAPH.name(), TASK_EVENTS.name()],
                )
            }
        }
        "arm" => (
            vec![ARM_MOTION.name()],
            vec![TASK_GRAPH.name(), TASK_EVENTS.name()],
        ),
        "belief" => (
            vec![BELIEF_PREDICTION.name(), BELIEF_ESTIMATE.name()],
            vec![TASK_GRAPH.name(), TASK_EVENTS.name()],
        ),
        "arbiter" => (
            vec![SA_ASSESSMENT.name(), SA_INTERVENTION.name()],
            vec![TASK_GRAPH.name(), TASK_EVENTS.name()],
        ),
        _ => (vec![], vec![]),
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

/// Overrides from the command line.
#[derive(Debug, Default, Clone, clap::Args)]
pub struct Overrides {
    /// The iceoryx2 domain (default: the launch file's, else a new one per run)
    #[arg(long)]
    domain: Option<String>,
    /// Experiment time runs this many times faster than real time
    #[arg(long)]
    speed: Option<f64>,
    /// Participants of the experiment
    #[arg(long)]
    participants: Option<u32>,
    /// Recorded episodes per participant
    #[arg(long)]
    episodes: Option<usize>,
    /// Habituation episodes per participant
    #[arg(long)]
    habituation: Option<usize>,
    /// Seed of the experiment
    #[arg(long)]
    seed: Option<u64>,
}

pub(crate) fn load_plan(path: &Path, over: &Overrides) -> Result<Plan> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let file: LaunchFile = toml::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let at =
        |span: std::ops::Range<usize>| format!("{}:{}", path.display(), line_of(&text, span.start));
    let base = path.parent().unwrap_or(Path::new("."));

    let mut session = match &file.experiment.session {
        Some(t) => toml::Value::Table(t.clone())
            .try_into::<SessionConfig>()
            .map_err(|e| anyhow!("{}: [experiment.session]: {e}", path.display()))?,
        None => SessionConfig::default(),
    };
    session.episodes = over.episodes.unwrap_or(file.experiment.episodes);
    session.habituation_episodes = over.habituation.unwrap_or(file.experiment.habituation);
    let experiment = ExperimentConfig {
        seed: over.seed.unwrap_or(file.experiment.seed),
        participants: over.participants.unwrap_or(file.experiment.participants),
        model: Default::default(),
        session,
    };
    let speed = over.speed.unwrap_or(file.experiment.speed);
    if !(speed.is_finite() && speed > 0.0) {
        bail!("{}: experiment.speed = {speed} must be > 0", path.display());
    }
    if experiment.participants == 0 {
        bail!(
            "{}: experiment.participants must be at least 1",
            path.display()
        );
    }
    let domain = match over.domain.clone().or(file.graph.domain.clone()) {
        Some(d) => d,
        None => format!(
            "run{}x{:x}",
            std::process::id(),
            aware_runtime::monotonic_ns() & 0xffff_ffff
        ),
    };
    aware_runtime::domain_config(&domain)
        .map_err(|e| anyhow!("{}: graph.domain: {e}", path.display()))?;
    let me = std::env::current_exe().context("cannot find the aware binary itself")?;

    let mut plans: Vec<ProcessPlan> = Vec::new();
    let mut names: BTreeMap<String, usize> = BTreeMap::new();
    for p in &file.processes {
        let name = p.name.get_ref().clone();
        if let Some(first) = names.get(&name) {
            bail!(
                "{}: process name {name:?} is used twice (first at line {first})",
                at(p.name.span())
            );
        }
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            bail!(
                "{}: process name {name:?}: use letters, digits, '-' and '_'",
                at(p.name.span())
            );
        }
        names.insert(name.clone(), line_of(&text, p.name.span().start));
        let process_config = process_config(&experiment, p.config.clone())?;
        let subscribes: Vec<String> = match &p.service {
            Some(s) => builtin_subscribes(s.get_ref(), &p.config)
                .iter()
                .map(|x| x.to_string())
                .collect(),
            None => p.needs.iter().map(|n| n.get_ref().clone()).collect(),
        };
        let (program, args, builtin, publishes, needs) = match (&p.service, &p.exec) {
            (Some(s), None) => {
                let service = s.get_ref();
                if !BUILTINS.contains(&service.as_str()) {
                    bail!(
                        "{}: service = {service:?} is not a built-in service ({})",
                        at(s.span()),
                        BUILTINS.join(", ")
                    );
                }
                if service == "task-server" && p.restart != Restart::Never {
                    bail!(
                        "{}: the task-server cannot be restarted (it owns the session: the true state, the sequence numbers); use restart = \"never\"",
                        at(p.name.span())
                    );
                }
                let (publishes, needs) = builtin_ports(service, &p.config);
                (
                    me.clone(),
                    vec!["service".to_string(), service.clone()],
                    Some(service.clone()),
                    publishes.iter().map(|s| s.to_string()).collect(),
                    needs.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
                )
            }
            (None, Some(e)) => {
                let program = find_in_path(e.get_ref(), base).ok_or_else(|| {
                    anyhow!(
                        "{}: exec = {:?}: no such executable",
                        at(e.span()),
                        e.get_ref()
                    )
                })?;
                for n in &p.needs {
                    if services::find(n.get_ref()).is_none()
                        && !file
                            .processes
                            .iter()
                            .any(|q| q.publishes.contains(n.get_ref()))
                    {
                        bail!(
                            "{}: needs = {:?}: no process publishes it",
                            at(n.span()),
                            n.get_ref()
                        );
                    }
                }
                (
                    program,
                    p.args.clone(),
                    None,
                    p.publishes.clone(),
                    p.needs.iter().map(|n| n.get_ref().clone()).collect(),
                )
            }
            (Some(s), Some(_)) => bail!(
                "{}: a process has either service or exec, not both",
                at(s.span())
            ),
            (None, None) => bail!(
                "{}: process {name:?} needs service = ... or exec = ...",
                at(p.name.span())
            ),
        };
        let cpus = match &p.cpus {
            Some(c) => {
                let usable = usable_cpus();
                if c.get_ref().is_empty() {
                    bail!("{}: cpus = []: name at least one CPU", at(c.span()));
                }
                if let Some(bad) = c.get_ref().iter().find(|c| !usable.contains(c)) {
                    bail!(
                        "{}: cpus: CPU {bad} is not one this launcher may use (usable: {usable:?})",
                        at(c.span())
                    );
                }
                c.get_ref().clone()
            }
            None => Vec::new(),
        };
        let priority = match &p.priority {
            Some(v) if (1..=99).contains(v.get_ref()) => Some(*v.get_ref() as i32),
            Some(v) => bail!(
                "{}: priority = {}: a SCHED_FIFO priority is 1 to 99",
                at(v.span()),
                v.get_ref()
            ),
            None => None,
        };
        plans.push(ProcessPlan {
            name,
            program,
            args,
            env: p.env.clone(),
            builtin,
            publishes,
            subscribes,
            needs,
            config: process_config,
            restart: p.restart,
            required: p.required,
            stdio: p.stdio,
            cpus,
            priority,
            stop_last: false,
        });
    }
    if plans.is_empty() {
        bail!("{}: no [[process]]", path.display());
    }
    let order = start_order(&plans).map_err(|cycle| {
        let lines: Vec<String> = cycle
            .iter()
            .map(|n| format!("{n} (line {})", names.get(n).copied().unwrap_or(0)))
            .collect();
        anyhow!(
            "{}: the required services form a cycle: {}",
            path.display(),
            lines.join(" -> ")
        )
    })?;
    let processes = order.into_iter().map(|i| plans[i].clone()).collect();
    Ok(Plan {
        file: path.to_path_buf(),
        domain,
        experiment,
        speed,
        processes,
        stop_timeout: Duration::from_millis(file.graph.stop_timeout_ms.unwrap_or(2_000)),
        recording: None,
    })
}

/// The configuration a process gets (AWARE_CONFIG): the experiment and its own table.
fn process_config(experiment: &ExperimentConfig, own: toml::Table) -> Result<String> {
    toml::to_string(&toml::Table::from_iter([
        (
            "experiment".to_string(),
            toml::Value::try_from(experiment).context("serialising the experiment")?,
        ),
        ("process".to_string(), toml::Value::Table(own)),
    ]))
    .context("serialising a process config")
}

/// Recording and replacing, from the command line.
#[derive(Debug, Default, Clone, clap::Args)]
pub struct RecordOptions {
    /// Record every topic to this MCAP file (without a value: recordings/aware-<time>.mcap)
    #[arg(long, value_name = "FILE", num_args = 0..=1, default_missing_value = "")]
    pub(crate) record: Option<PathBuf>,
    /// Record only these topics (exact names, or prefixes ending in '*'); repeatable
    #[arg(long, value_name = "PATTERN", requires = "record")]
    record_include: Vec<String>,
    /// Do not record these topics; repeatable (default: aware/bench/*)
    #[arg(long, value_name = "PATTERN", requires = "record")]
    record_exclude: Vec<String>,
    /// Start players of a recording in place of these processes (comma-separated names)
    #[arg(long, value_name = "NAMES", value_delimiter = ',', requires = "from")]
    replace: Vec<String>,
    /// The recording the players play (with --replace)
    #[arg(long, value_name = "FILE", requires = "replace")]
    from: Option<PathBuf>,
    /// Players' pacing: recorded time runs this many times faster
    #[arg(long, default_value_t = 1.0, requires = "replace")]
    rate: f64,
    /// Players publish as fast as the graph takes the messages (none is dropped)
    #[arg(long, requires = "replace")]
    max: bool,
}

/// Turns the named processes into players of the recording, and adds the recorder.
pub(crate) fn apply_record_options(plan: &mut Plan, o: &RecordOptions) -> Result<()> {
    let me = std::env::current_exe().context("cannot find the aware binary itself")?;
    if let Some(from) = &o.from {
        let recording = crate::recording::open(from)?;
        for name in &o.replace {
            let Some(p) = plan.processes.iter_mut().find(|p| &p.name == name) else {
                let names: Vec<&str> = plan.processes.iter().map(|p| p.name.as_str()).collect();
                bail!(
                    "--replace {name}: {} has no process {name:?} (it has {})",
                    plan.file.display(),
                    names.join(", ")
                );
            };
            if p.publishes.is_empty() {
                bail!("--replace {name}: the process publishes nothing a recording could replay");
            }
            let config = PlayerConfig {
                file: std::path::absolute(from)
                    .unwrap_or_else(|_| from.clone())
                    .to_string_lossy()
                    .into_owned(),
                topics: p.publishes.clone(),
                rate: o.rate,
                max: o.max,
                wait_start: true,
                ..Default::default()
            };
            aware_recorder::play::check(&recording, &config)
                .map_err(|e| anyhow!("--replace {name}: {e}"))?;
            let table = toml::Table::try_from(&config).context("serialising a player config")?;
            p.config = process_config(&plan.experiment, table)?;
            p.program = me.clone();
            p.args = vec!["service".into(), "player".into()];
            p.builtin = Some("player".into());
            p.subscribes = vec![services::LAUNCH_CONTROL.name().to_string()];
            p.needs = Vec::new();
            p.restart = Restart::Never;
            p.stdio = StdioMode::Null;
        }
    }
    if let Some(out) = &o.record {
        let out = if out.as_os_str().is_empty() {
            crate::recording::default_name()
        } else {
            out.clone()
        };
        if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
        let mut config = RecorderConfig {
            output: std::path::absolute(&out)
                .unwrap_or(out.clone())
                .to_string_lossy()
                .into_owned(),
            include: o.record_include.clone(),
            created_by: std::env::args().collect::<Vec<_>>().join(" "),
            launch_file: std::path::absolute(&plan.file)
                .ok()
                .map(|p| p.to_string_lossy().into_owned()),
            resolved: Some(describe(plan)),
            processes: plan
                .processes
                .iter()
                .map(|p| (p.name.clone(), p.config.clone()))
                .collect(),
            ..Default::default()
        };
        if !o.record_exclude.is_empty() {
            config.exclude = o.record_exclude.clone();
        }
        let table = toml::Table::try_from(&config).context("serialising the recorder config")?;
        let name = "recorder";
        if plan.processes.iter().any(|p| p.name == name) {
            bail!("--record: the launch file already has a process called {name:?}");
        }
        // Off the graph's cores when the launch file placed every process: the recorder wakes
        // on every message and is not part of the hot path, so it does not get its core.
        let mut cpus = Vec::new();
        if plan.processes.iter().all(|p| !p.cpus.is_empty()) {
            cpus = usable_cpus();
            cpus.retain(|c| !plan.processes.iter().any(|p| p.cpus.contains(c)));
        }
        plan.processes.push(ProcessPlan {
            name: name.into(),
            program: me,
            args: vec!["service".into(), "recorder".into()],
            env: BTreeMap::new(),
            builtin: Some("recorder".into()),
            publishes: Vec::new(),
            subscribes: services::ALL.iter().map(|s| s.name.to_string()).collect(),
            needs: Vec::new(),
            config: process_config(&plan.experiment, table)?,
            restart: Restart::Never,
            required: true,
            stdio: StdioMode::Null,
            cpus,
            priority: None,
            stop_last: true,
        });
        plan.recording = Some(out);
    }
    Ok(())
}

/// Processes ordered so that each starts after the publishers of what it needs; a cycle is
/// returned as the names along it.
fn start_order(plans: &[ProcessPlan]) -> std::result::Result<Vec<usize>, Vec<String>> {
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
    ) -> std::result::Result<(), Vec<usize>> {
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

// ---------------------------------------------------------------------------------------------
// aware graph / --dry-run

fn describe(plan: &Plan) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "launch file {}\ndomain {} (iceoryx2 prefix aware_{}_)\nexperiment: {} participants x ({} habituation + {} recorded) episodes, seed {}, speed x{}\n\nprocesses in start order:\n",
        plan.file.display(),
        plan.domain,
        plan.domain,
        plan.experiment.participants,
        plan.experiment.session.habituation_episodes,
        plan.experiment.session.episodes,
        plan.experiment.seed,
        plan.speed
    ));
    for p in &plan.processes {
        let what = match &p.builtin {
            Some(b) => format!("built-in {b}"),
            None => format!("{} {}", p.program.display(), p.args.join(" ")),
        };
        let restart = match p.restart {
            Restart::Never => "never".to_string(),
            Restart::OnFailure {
                max_restarts,
                backoff_ms,
            } => {
                format!("on failure, up to {max_restarts} times, backoff {backoff_ms} ms doubling")
            }
        };
        s.push_str(&format!(
            "  {:<12} {what}\n               publishes:  {}\n               subscribes: {}\n               needs:      {}\n               restart:    {restart}{}\n",
            p.name,
            if p.publishes.is_empty() { "-".into() } else { p.publishes.join(", ") },
            if p.subscribes.is_empty() { "-".into() } else { p.subscribes.join(", ") },
            if p.needs.is_empty() { "-".into() } else { p.needs.join(", ") },
            if p.required { ", required" } else { "" }
        ));
        if !p.cpus.is_empty() || p.priority.is_some() {
            let cpus = if p.cpus.is_empty() {
                "any CPU".to_string()
            } else {
                format!("CPUs {:?}", p.cpus)
            };
            let sched = p
                .priority
                .map_or("ordinary".to_string(), |q| format!("SCHED_FIFO {q}"));
            s.push_str(&format!("               runs on:    {cpus}, {sched}\n"));
        }
    }
    s.push_str("\nservices:\n");
    let mut all: Vec<String> = plan
        .processes
        .iter()
        .flat_map(|p| p.publishes.clone())
        .collect();
    all.sort();
    all.dedup();
    for service in all {
        let by = |f: &dyn Fn(&ProcessPlan) -> &Vec<String>| -> Vec<String> {
            plan.processes
                .iter()
                .filter(|p| f(p).contains(&service))
                .map(|p| p.name.clone())
                .collect()
        };
        let type_name = services::find(&service).map_or("(custom)", |s| s.type_name);
        let subs = {
            let mut n = by(&|p| &p.subscribes);
            if LAUNCHER_SUBSCRIBES.contains(&service.as_str()) {
                n.push("launcher".into());
            }
            if n.is_empty() {
                "-".into()
            } else {
                n.join(", ")
            }
        };
        s.push_str(&format!(
            "  {service:<26} {type_name:<26} published by {}; subscribed by {subs}\n",
            by(&|p| &p.publishes).join(", "),
        ));
    }
    s
}

fn dot(plan: &Plan) -> String {
    let mut s = String::from("digraph aware {\n  rankdir=LR;\n  node [fontname=\"Helvetica\"];\n");
    for p in &plan.processes {
        s.push_str(&format!("  \"{}\" [shape=box, style=rounded];\n", p.name));
        for out in &p.publishes {
            s.push_str(&format!(
                "  \"{out}\" [shape=note, fontsize=10];\n  \"{}\" -> \"{out}\";\n",
                p.name
            ));
        }
        for sub in &p.subscribes {
            let style = if p.needs.contains(sub) {
                "solid"
            } else {
                "dashed"
            };
            s.push_str(&format!("  \"{sub}\" -> \"{}\" [style={style}];\n", p.name));
        }
    }
    s.push_str("}\n");
    s
}

#[derive(Debug, clap::Args)]
pub struct GraphArgs {
    /// The launch file
    file: PathBuf,
    /// Write the DOT here instead of standard output
    #[arg(short, long)]
    output: Option<PathBuf>,
}

pub fn graph(args: GraphArgs) -> Result<ExitCode> {
    let plan = load_plan(&args.file, &Overrides::default())?;
    let text = dot(&plan);
    match args.output {
        Some(p) => {
            std::fs::write(&p, text).with_context(|| format!("cannot write {}", p.display()))?
        }
        None => print!("{text}"),
    }
    Ok(ExitCode::SUCCESS)
}

// ---------------------------------------------------------------------------------------------
// aware service

#[derive(Debug, clap::Args)]
pub struct ServiceCmd {
    /// The built-in service: task-server, board, arm, belief, arbiter
    service: String,
    /// The iceoryx2 domain
    #[arg(long)]
    domain: String,
    /// The experiment clock's origin (CLOCK_MONOTONIC ns)
    #[arg(long)]
    origin_ns: u64,
    /// Experiment time speed
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// The process name (default: the service)
    #[arg(long)]
    name: Option<String>,
}

pub fn service(cmd: ServiceCmd) -> Result<ExitCode> {
    let args = ServiceArgs {
        name: cmd.name.clone().unwrap_or_else(|| cmd.service.clone()),
        domain: cmd.domain,
        origin_ns: cmd.origin_ns,
        speed: cmd.speed,
        config: std::env::var("AWARE_CONFIG").unwrap_or_default(),
    };
    let processes = [
        &aware_task_server::PROCESS,
        &aware_board::PROCESS,
        &aware_arm::PROCESS,
        &aware_belief::PROCESS,
        &aware_arbiter::PROCESS,
        &aware_recorder::record::PROCESS,
        &aware_recorder::play::PROCESS,
    ];
    let Some(def) = processes.iter().find(|d| d.name == cmd.service) else {
        bail!(
            "unknown service {:?} (one of {}, recorder, player)",
            cmd.service,
            BUILTINS.join(", ")
        )
    };
    let exit = def
        .run(&args)
        .map_err(|e| anyhow!(e))
        .with_context(|| format!("{} failed", args.name))?;
    tracing::info!(process = args.name, ?exit, "stopped");
    // Stopped by a signal is not a normal end: the launcher must not take it for one.
    Ok(match exit {
        Exit::Done => ExitCode::SUCCESS,
        Exit::Signal => ExitCode::from(130),
    })
}

// ---------------------------------------------------------------------------------------------
// aware launch

#[derive(Debug, clap::Args)]
pub struct LaunchArgs {
    /// The launch file (TOML; see launch/sim.toml)
    file: PathBuf,
    #[command(flatten)]
    over: Overrides,
    #[command(flatten)]
    rec: RecordOptions,
    /// Print the resolved graph and exit
    #[arg(long)]
    dry_run: bool,
    /// Write the session log (JSON Lines) of the authoritative stream here
    #[arg(long, value_name = "FILE")]
    log: Option<PathBuf>,
    /// Write every live prediction of the filter here (JSON Lines: seq, p_action)
    #[arg(long, value_name = "FILE")]
    predictions: Option<PathBuf>,
    /// Print only the summary
    #[arg(long)]
    quiet: bool,
    /// Give up if the graph is not ready after this many seconds
    #[arg(long, default_value_t = 30)]
    ready_timeout_s: u64,
}

/// Notices of children, from their supervisor threads.
pub(crate) enum Notice {
    Exited {
        name: String,
        pid: u32,
        code: Option<i32>,
        signal: Option<i32>,
    },
    SpawnFailed {
        name: String,
        error: String,
    },
}

pub(crate) struct Child {
    plan: ProcessPlan,
    pid: Option<u32>,
    restarts: u32,
    restart_at: Option<Instant>,
    alive: bool,
}

impl Child {
    pub(crate) fn started(plan: ProcessPlan, pid: u32) -> Child {
        Child {
            plan,
            pid: Some(pid),
            restarts: 0,
            restart_at: None,
            alive: true,
        }
    }

    pub(crate) fn pid(&self) -> Option<u32> {
        self.pid
    }

    pub(crate) fn name(&self) -> &str {
        &self.plan.name
    }
}

pub(crate) fn spawn(
    plan: &ProcessPlan,
    domain: &str,
    origin_ns: u64,
    speed: f64,
    tx: mpsc::Sender<Notice>,
    wake: WakeSender,
) -> Result<u32> {
    let (pid_tx, pid_rx) = mpsc::channel();
    let name = plan.name.clone();
    let plan = plan.clone();
    let domain = domain.to_string();
    std::thread::spawn(move || {
        let mut cmd = Command::new(&plan.program);
        cmd.args(&plan.args);
        if plan.builtin.is_some() {
            cmd.args([
                "--domain",
                &domain,
                "--origin-ns",
                &origin_ns.to_string(),
                "--speed",
                &speed.to_string(),
                "--name",
                &plan.name,
            ]);
        }
        cmd.envs(&plan.env)
            .env("AWARE_CONFIG", &plan.config)
            .env("AWARE_DOMAIN", &domain)
            .env("AWARE_PROCESS", &plan.name)
            // Its own process group: a terminal's Ctrl-C reaches the launcher only, which
            // then stops the graph in order.
            .process_group(0);
        match plan.stdio {
            StdioMode::Null => {
                cmd.stdin(Stdio::null()).stdout(Stdio::null());
            }
            StdioMode::Inherit => {
                cmd.stdin(Stdio::inherit()).stdout(Stdio::inherit());
            }
        }
        // SAFETY: between fork and exec only async-signal-safe calls are allowed; prctl is one.
        // The child gets SIGKILL when this (supervisor) thread's process dies, so no process of
        // the graph outlives the launcher, not even after a SIGKILL of the launcher.
        let cpus = plan.cpus.clone();
        let priority = plan.priority;
        #[allow(unsafe_code)]
        unsafe {
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                if !cpus.is_empty() {
                    set_affinity(&cpus)?;
                }
                if priority.is_some() {
                    set_realtime(priority)?;
                }
                Ok(())
            });
        }
        match cmd.spawn() {
            Ok(mut child) => {
                let pid = child.id();
                let _ = pid_tx.send(Ok(pid));
                let status = child.wait();
                let (code, signal) = match status {
                    Ok(s) => {
                        use std::os::unix::process::ExitStatusExt;
                        (s.code(), s.signal())
                    }
                    Err(_) => (None, None),
                };
                let _ = tx.send(Notice::Exited {
                    name: plan.name.clone(),
                    pid,
                    code,
                    signal,
                });
                wake.wake();
            }
            Err(e) => {
                let error = match plan.priority {
                    Some(p) if e.kind() == std::io::ErrorKind::PermissionDenied => format!(
                        "{e}: real-time priority {p} (SCHED_FIFO) needs root or CAP_SYS_NICE (or remove `priority`)"
                    ),
                    _ => e.to_string(),
                };
                let _ = pid_tx.send(Err(error.clone()));
                let _ = tx.send(Notice::SpawnFailed {
                    name: plan.name.clone(),
                    error,
                });
                wake.wake();
            }
        }
    });
    match pid_rx.recv() {
        Ok(Ok(pid)) => Ok(pid),
        Ok(Err(e)) => Err(anyhow!("cannot start {name}: {e}")),
        Err(_) => Err(anyhow!("cannot start {name}")),
    }
}

/// The CPUs this process may use (its affinity mask).
pub(crate) fn usable_cpus() -> Vec<usize> {
    // SAFETY: cpu_set_t is plain data that sched_getaffinity fills; CPU_ISSET reads it.
    #[allow(unsafe_code)]
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// Makes the calling thread (and what it forks) a SCHED_FIFO thread of `priority`, or, with
/// `None`, an ordinary (SCHED_OTHER) one again. Allocates nothing: it runs between fork and
/// exec too (the caller explains a refusal: it needs root or CAP_SYS_NICE).
pub(crate) fn set_realtime(priority: Option<i32>) -> std::io::Result<()> {
    let (policy, sched_priority) = match priority {
        Some(p) => (libc::SCHED_FIFO, p),
        None => (libc::SCHED_OTHER, 0),
    };
    let param = libc::sched_param { sched_priority };
    // SAFETY: sched_setscheduler reads the parameter struct; async-signal-safe.
    #[allow(unsafe_code)]
    let r = unsafe { libc::sched_setscheduler(0, policy, &param) };
    if r != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Restricts the calling thread (and what it forks) to `cpus`.
pub(crate) fn set_affinity(cpus: &[usize]) -> std::io::Result<()> {
    // SAFETY: cpu_set_t is plain data; CPU_ZERO/CPU_SET write within it; sched_setaffinity
    // reads it. All async-signal-safe (used between fork and exec).
    #[allow(unsafe_code)]
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        for &c in cpus {
            libc::CPU_SET(c, &mut set);
        }
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// Wakes the launcher's wait loop from a supervisor thread (through a notifier of its own).
#[derive(Clone)]
pub(crate) struct WakeSender {
    domain: String,
    /// Set once the launcher stops the graph: it waits on the channel then, and a late node
    /// would outlive the domain's cleanup.
    closing: std::sync::Arc<std::sync::atomic::AtomicBool>,
    /// Wake-ups under way (each makes a short-lived node in the domain).
    in_flight: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl WakeSender {
    pub(crate) fn new(domain: &str) -> WakeSender {
        WakeSender {
            domain: domain.to_string(),
            closing: Default::default(),
            in_flight: Default::default(),
        }
    }

    /// No more wake-ups: the graph is being stopped. Returns once none is under way.
    pub(crate) fn close(&self) {
        use std::sync::atomic::Ordering::SeqCst;
        self.closing.store(true, SeqCst);
        let deadline = Instant::now() + Duration::from_secs(2);
        while self.in_flight.load(SeqCst) > 0 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn wake(&self) {
        use std::sync::atomic::Ordering::SeqCst;
        self.in_flight.fetch_add(1, SeqCst);
        if !self.closing.load(SeqCst)
            && let Ok(rt) = Runtime::new(
                &format!("launcher-wake-{}", std::process::id()),
                &self.domain,
            )
            && let Ok(p) = rt.publisher(services::LAUNCH_CONTROL)
        {
            let _ = p.send(ControlMsg {
                kind: ControlMsg::CHILD_EXITED,
                events: 0,
            });
        }
        self.in_flight.fetch_sub(1, SeqCst);
    }
}

/// Signals the process group of `pid` (each child leads its own), so that whatever a driver
/// script started goes with it.
fn signal(pid: u32, sig: i32) {
    // SAFETY: kill has no memory effects; a group that has gone is reported as ESRCH and
    // ignored.
    #[allow(unsafe_code)]
    unsafe {
        libc::kill(-(pid as i32), sig);
    }
}

/// Sends `sig` to the one process `pid`.
pub(crate) fn signal_pid(pid: u32, sig: i32) {
    // SAFETY: as in `signal`, for one process.
    #[allow(unsafe_code)]
    unsafe {
        libc::kill(pid as i32, sig);
    }
}

/// The collected stream, for the log and the summary.
#[derive(Default)]
struct Collected {
    tasks: BTreeMap<(u32, u32), aware_core::task::TaskGraph>,
    episodes: Vec<EpisodeRecord>,
    events: u64,
    predictions: BTreeMap<u64, [f64; HumanAction::COUNT]>,
    event_seqs: Vec<(u64, bool)>,
    assessments: u64,
    last_assessment: Option<SaAssessmentMsg>,
    /// The sequence number of each event of each episode.
    episode_seqs: Vec<Vec<u64>>,
    /// When the launcher received each event, and how long after it the prediction and the
    /// assessment of that event arrived (µs).
    event_seen: BTreeMap<u64, Instant>,
    prediction_lag_us: Vec<f64>,
    assessment_lag_us: Vec<f64>,
}

pub fn launch(args: LaunchArgs) -> Result<ExitCode> {
    let mut plan = load_plan(&args.file, &args.over)?;
    apply_record_options(&mut plan, &args.rec)?;
    if args.dry_run {
        print!("{}", describe(&plan));
        return Ok(ExitCode::SUCCESS);
    }
    // What crashed or killed graphs left behind (their nodes are all dead).
    for d in aware_runtime::abandoned_domains(Duration::from_secs(30)) {
        if d != plan.domain {
            let config = aware_runtime::domain_config(&d)?;
            aware_runtime::clean_stale(&config);
            let removed = aware_runtime::remove_domain(&d);
            tracing::info!(domain = d, removed, "cleaned an abandoned domain");
        }
    }
    let config = aware_runtime::domain_config(&plan.domain)?;
    let cleaned = aware_runtime::clean_stale(&config);
    if cleaned > 0 {
        eprintln!(
            "removed the stale resources of {cleaned} dead nodes in domain {}",
            plan.domain
        );
    }
    let rt = Runtime::new("launcher", &plan.domain)?;
    let ready = rt.subscriber(services::LAUNCH_READY)?;
    let control_in = rt.subscriber(services::LAUNCH_CONTROL)?;
    let control_out = rt.publisher(services::LAUNCH_CONTROL)?;

    let origin_ns = aware_runtime::monotonic_ns();
    let (tx, rx) = mpsc::channel::<Notice>();
    let wake = WakeSender::new(&plan.domain);
    let start = |p: &ProcessPlan| {
        spawn(
            p,
            &plan.domain,
            origin_ns,
            plan.speed,
            tx.clone(),
            wake.clone(),
        )
    };
    let mut children: Vec<Child> = Vec::new();
    let started = Instant::now();
    let say = |quiet: bool, text: String| {
        if !quiet {
            eprintln!("{text}");
        }
    };
    say(
        args.quiet,
        format!(
            "domain {}: starting {} processes",
            plan.domain,
            plan.processes.len()
        ),
    );
    let mut failure: Option<String> = None;
    // Start in order, each after the services it needs exist.
    for p in &plan.processes {
        let deadline = Instant::now() + Duration::from_secs(args.ready_timeout_s);
        while !p
            .needs
            .iter()
            .all(|s| aware_runtime::service_exists(&config, s))
        {
            if let Ok(n) = rx.try_recv() {
                failure = Some(match n {
                    Notice::Exited {
                        name, code, signal, ..
                    } => {
                        format!(
                            "{name} exited (code {code:?}, signal {signal:?}) while the graph was starting"
                        )
                    }
                    Notice::SpawnFailed { name, error } => format!("cannot start {name}: {error}"),
                });
                break;
            }
            if Instant::now() > deadline {
                failure = Some(format!(
                    "{}: the services it needs ({}) did not appear",
                    p.name,
                    p.needs.join(", ")
                ));
                break;
            }
            // Service creation has no notification to wait on; this is start-up, not the hot path.
            std::thread::sleep(Duration::from_millis(5));
        }
        if failure.is_some() {
            break;
        }
        match start(p) {
            Ok(pid) => {
                say(args.quiet, format!("  started {:<12} pid {pid}", p.name));
                children.push(Child::started(p.clone(), pid));
            }
            Err(e) => {
                failure = Some(e.to_string());
                break;
            }
        }
    }

    // Only now the stream's subscribers: had the launcher opened these services first, "the
    // services a process needs exist" would hold before their publishers started. The session
    // starts after every process is ready, so nothing is missed.
    let graphs = rt.subscriber(services::TASK_GRAPH)?;
    let events = rt.subscriber(services::TASK_EVENTS)?;
    let predictions = rt.subscriber(services::BELIEF_PREDICTION)?;
    let assessments = rt.subscriber(services::SA_ASSESSMENT)?;
    let expected_ready: Vec<String> = plan
        .processes
        .iter()
        .filter(|p| p.builtin.is_some())
        .map(|p| p.name.clone())
        .collect();
    let mut ready_names: Vec<String> = Vec::new();
    let mut session_started = false;
    let mut session_end: Option<(Instant, u64)> = None;
    let mut collected = Collected::default();
    let mut log_writer = match &args.predictions {
        Some(p) => Some(BufWriter::new(
            File::create(p).with_context(|| format!("cannot create {}", p.display()))?,
        )),
        None => None,
    };
    let ready_deadline = Instant::now() + Duration::from_secs(args.ready_timeout_s);
    let listeners = [
        ready.listener(),
        control_in.listener(),
        graphs.listener(),
        events.listener(),
        predictions.listener(),
        assessments.listener(),
    ];
    let mut current: Option<EpisodeRecord> = None;
    let total_episodes = plan.experiment.participants as usize
        * (plan.experiment.session.episodes + plan.experiment.session.habituation_episodes);
    let quiet = args.quiet;
    let has_filter = plan
        .processes
        .iter()
        .any(|p| p.builtin.as_deref() == Some("belief"));
    let mut current_seqs: Vec<u64> = Vec::new();
    let (mut episode_hits, mut episode_actions) = (0usize, 0usize);

    let exit = if failure.is_some() {
        Exit::Done
    } else {
        run_loop(&listeners, || {
            // The session's end first: the task server says so before it exits.
            control_in.drain(|c| {
                if c.is(ControlKind::SessionEnd) {
                    session_end = Some((Instant::now(), c.events));
                }
            })?;
            // Children.
            while let Ok(n) = rx.try_recv() {
                let (name, detail) = match n {
                    Notice::Exited {
                        name,
                        pid,
                        code,
                        signal,
                    } => {
                        let done_ok = code == Some(0) && session_end.is_some();
                        if let Some(c) = children
                            .iter_mut()
                            .find(|c| c.plan.name == name && c.pid == Some(pid))
                        {
                            c.alive = false;
                            c.pid = None;
                            if done_ok {
                                continue;
                            }
                        }
                        (
                            name,
                            match (code, signal) {
                                (Some(c), _) => format!("exit code {c}"),
                                (_, Some(s)) => format!("signal {s}"),
                                _ => "unknown status".into(),
                            },
                        )
                    }
                    Notice::SpawnFailed { name, error } => (name, error),
                };
                let Some(c) = children.iter_mut().find(|c| c.plan.name == name) else {
                    continue;
                };
                match c.plan.restart {
                    Restart::OnFailure {
                        max_restarts,
                        backoff_ms,
                    } if c.restarts < max_restarts => {
                        let wait = backoff_ms.saturating_mul(1 << c.restarts.min(10));
                        eprintln!(
                            "{name} died ({detail}); restarting in {wait} ms ({} of {max_restarts})",
                            c.restarts + 1
                        );
                        tracing::warn!(process = name, detail, "restarting");
                        c.restarts += 1;
                        c.restart_at = Some(Instant::now() + Duration::from_millis(wait));
                    }
                    _ if c.plan.required => {
                        failure = Some(format!(
                            "required process {name} died ({detail}) and cannot be kept alive"
                        ));
                        return Ok(Next::Stop);
                    }
                    _ => eprintln!("{name} died ({detail}); it is not required, the graph goes on"),
                }
            }
            for c in children.iter_mut() {
                if let Some(at) = c.restart_at
                    && Instant::now() >= at
                {
                    c.restart_at = None;
                    match start(&c.plan) {
                        Ok(pid) => {
                            c.pid = Some(pid);
                            c.alive = true;
                            eprintln!("restarted {} (pid {pid})", c.plan.name);
                        }
                        Err(e) => {
                            failure = Some(e.to_string());
                            return Ok(Next::Stop);
                        }
                    }
                }
            }
            // Readiness.
            ready.drain(|r| {
                let name = r.name.to_string();
                if !ready_names.contains(&name) {
                    ready_names.push(name);
                }
            })?;
            if !session_started && expected_ready.iter().all(|n| ready_names.contains(n)) {
                session_started = true;
                if !quiet {
                    eprintln!(
                        "graph ready after {:.2} s: {}",
                        started.elapsed().as_secs_f64(),
                        ready_names.join(", ")
                    );
                }
                control_out.send(ControlMsg::start())?;
            }
            if !session_started && Instant::now() > ready_deadline {
                let missing: Vec<&String> = expected_ready
                    .iter()
                    .filter(|n| !ready_names.contains(n))
                    .collect();
                failure = Some(format!(
                    "the graph was not ready after {} s; waiting for {missing:?}",
                    args.ready_timeout_s
                ));
                return Ok(Next::Stop);
            }
            // The stream.
            // Events first, then graphs: the task server sends each graph before its events,
            // so every event read now has its graph among those read after it.
            let mut arrived: Vec<TaskEventMsg> = Vec::new();
            events.drain(|e| arrived.push(*e))?;
            graphs.drain(|g| {
                if let Ok(t) = g.to_task() {
                    collected.tasks.insert((g.participant, g.episode), t);
                }
            })?;
            let mut stream_error = None;
            for e in &arrived {
                collected.event_seen.insert(e.seq, Instant::now());
                collected.events += 1;
                collected.event_seqs.push((e.seq, false));
                let Ok(event) = e.to_event() else { continue };
                if matches!(event, Event::PreviewStart) {
                    if let Some(done) = current.take() {
                        collected.episodes.push(done);
                        collected
                            .episode_seqs
                            .push(std::mem::take(&mut current_seqs));
                    }
                    match collected.tasks.get(&(e.participant, e.episode)) {
                        Some(task) => {
                            current = Some(EpisodeRecord {
                                participant: e.participant,
                                index: e.episode,
                                habituation: (e.episode as usize)
                                    < plan.experiment.session.habituation_episodes,
                                task_seed: aware_core::experiment::task_seed(
                                    plan.experiment.seed,
                                    e.episode as usize,
                                ),
                                task: task.clone(),
                                start_ns: e.t_ns,
                                events: Vec::new(),
                                timed_out: false,
                            })
                        }
                        None => {
                            stream_error = Some(format!("event {} came before its task", e.seq))
                        }
                    }
                }
                if matches!(event, Event::PreviewStart) {
                    episode_hits = 0;
                    episode_actions = 0;
                }
                if let Some(actual) = aware_core::eval::action_of(&event) {
                    episode_actions += 1;
                    let predicted = e
                        .seq
                        .checked_sub(1)
                        .and_then(|s| collected.predictions.get(&s));
                    if predicted.is_some_and(|p| aware_core::stats::argmax(p) == actual.index()) {
                        episode_hits += 1;
                    }
                }
                if let Some(ep) = current.as_mut() {
                    ep.events.push(LoggedEvent {
                        t_ns: e.t_ns,
                        event,
                        decision: None,
                    });
                    current_seqs.push(e.seq);
                    if let Event::EpisodeEnd {
                        mistakes,
                        duration_ns,
                        score,
                    } = event
                        && !quiet
                    {
                        let done = collected.episodes.len() + 1;
                        let prediction = if episode_actions > 0 {
                            format!("; filter predicted {episode_hits}/{episode_actions} actions")
                        } else {
                            String::new()
                        };
                        let sa = collected.last_assessment.map_or(String::new(), |a| {
                            format!(
                                "; SA {} (regret {:.2})",
                                if a.aware == 1 { "aware" } else { "not aware" },
                                a.regret
                            )
                        });
                        eprintln!(
                            "episode {done}/{total_episodes}: participant {} #{}{}: {:.1} s, {mistakes} mistakes, score {score:.2}{prediction}{sa}",
                            e.participant,
                            e.episode,
                            if ep.habituation { " (habituation)" } else { "" },
                            duration_ns as f64 * 1e-9
                        );
                    }
                }
            }
            if let Some(e) = stream_error {
                tracing::warn!("{e}");
            }
            predictions.drain(|p| {
                if let Some(seen) = collected.event_seen.get(&p.seq) {
                    collected.prediction_lag_us.push(seen.elapsed().as_secs_f64() * 1e6);
                }
                collected.predictions.insert(p.seq, p.p_action);
                if let Some(w) = log_writer.as_mut() {
                    let _ = writeln!(w, "{}", serde_json::json!({"seq": p.seq, "t_ns": p.t_ns, "p_action": p.p_action.to_vec()}));
                }
            })?;
            assessments.drain(|a| {
                if let Some(seen) = collected.event_seen.get(&a.seq) {
                    collected
                        .assessment_lag_us
                        .push(seen.elapsed().as_secs_f64() * 1e6);
                }
                collected.assessments += 1;
                collected.last_assessment = Some(*a);
            })?;
            // The end: once the filter has answered every event (or a grace period passed).
            if let Some((at, n)) = session_end {
                let answered = collected.predictions.len() as u64 >= n || !has_filter;
                if (answered && collected.events >= n) || at.elapsed() > Duration::from_secs(5) {
                    return Ok(Next::Stop);
                }
                return Ok(Next::Wait(Some(Duration::from_millis(50))));
            }
            let next_restart = children.iter().filter_map(|c| c.restart_at).min();
            Ok(Next::Wait(match next_restart {
                Some(t) => Some(t.saturating_duration_since(Instant::now())),
                None if !session_started => {
                    Some(ready_deadline.saturating_duration_since(Instant::now()))
                }
                None => None,
            }))
        })?
    };
    if let Some(done) = current.take() {
        collected.episodes.push(done);
        collected
            .episode_seqs
            .push(std::mem::take(&mut current_seqs));
    }
    if let Some(w) = log_writer.as_mut() {
        w.flush()?;
    }
    // Stop in reverse start order: SIGINT, then SIGTERM, then SIGKILL; then leave nothing of
    // the domain behind.
    wake.closing
        .store(true, std::sync::atomic::Ordering::SeqCst);
    stop_all(&mut children, &rx, plan.stop_timeout, quiet);
    drop((
        ready,
        control_in,
        control_out,
        graphs,
        events,
        predictions,
        assessments,
    ));
    drop(rt);
    aware_runtime::clean_stale(&config);
    let removed = aware_runtime::remove_domain(&plan.domain);
    tracing::debug!(removed, domain = plan.domain, "removed the domain's files");
    if exit == Exit::Signal {
        eprintln!("interrupted; the graph is stopped");
    }
    if let Some(path) = &args.log {
        let header = HeaderLine {
            format: LOG_FORMAT.into(),
            version: LOG_VERSION,
            created_by: format!(
                "aware {} launch {}",
                env!("CARGO_PKG_VERSION"),
                plan.file.display()
            ),
            seed: Some(plan.experiment.seed),
            config: serde_json::to_value(&plan.experiment).ok(),
        };
        let f = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut w = BufWriter::new(f);
        write_log(&mut w, &header, &[], &collected.episodes)
            .and_then(|()| w.flush())
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    // A graph that failed before its first event has no session to sum up.
    if failure.is_none() || collected.events > 0 {
        summary(&plan, &collected, started.elapsed());
    }
    if let Some(path) = &plan.recording {
        match aware_recorder::file::read(path) {
            Ok(r) => eprintln!(
                "recorded {}: {} messages, {} bytes{}",
                path.display(),
                r.messages.len(),
                r.size,
                if r.complete {
                    ""
                } else {
                    " (not finished: see aware info)"
                }
            ),
            Err(e) => eprintln!("warning: the recording is not readable: {e}"),
        }
    }
    if let Some(f) = failure {
        eprintln!("error: {f}");
        return Ok(ExitCode::from(1));
    }
    Ok(if exit == Exit::Signal {
        ExitCode::from(130)
    } else {
        ExitCode::SUCCESS
    })
}

pub(crate) fn stop_all(
    children: &mut [Child],
    rx: &mpsc::Receiver<Notice>,
    timeout: Duration,
    quiet: bool,
) {
    // Any exit notice marks its child dead, whichever child we are waiting for.
    fn absorb(children: &mut [Child], n: Notice) {
        if let Notice::Exited { name, pid, .. } = n
            && let Some(c) = children
                .iter_mut()
                .find(|c| c.plan.name == name && c.pid == Some(pid))
        {
            c.alive = false;
        }
    }
    while let Ok(n) = rx.try_recv() {
        absorb(children, n);
    }
    // Reverse start order, but whoever must see everything (the recorder) last.
    let mut order: Vec<usize> = (0..children.len()).rev().collect();
    order.sort_by_key(|&i| children[i].plan.stop_last);
    for i in order {
        let Some(pid) = children[i].pid else { continue };
        for (sig, name) in [
            (libc::SIGINT, "SIGINT"),
            (libc::SIGTERM, "SIGTERM"),
            (libc::SIGKILL, "SIGKILL"),
        ] {
            if !children[i].alive {
                break;
            }
            signal(pid, sig);
            let deadline = Instant::now() + timeout;
            while children[i].alive {
                match rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
                    Ok(n) => absorb(children, n),
                    Err(_) => break,
                }
            }
            tracing::debug!(
                process = children[i].plan.name,
                signal = name,
                alive = children[i].alive,
                "stop"
            );
            if !children[i].alive && !quiet && sig != libc::SIGINT {
                eprintln!("  {} needed {name}", children[i].plan.name);
            }
        }
        children[i].pid = None;
    }
}

fn summary(plan: &Plan, c: &Collected, elapsed: Duration) {
    let (per, all) = summarise(&c.episodes, |e| !e.habituation);
    eprintln!(
        "\nsession: {} episodes ({} recorded) of {} participants in {:.1} s wall time, {} events",
        c.episodes.len(),
        all.episodes,
        per.len(),
        elapsed.as_secs_f64(),
        c.events
    );
    if all.episodes > 0 {
        eprintln!(
            "  per recorded episode: {:.2} task actions, {:.2} gatherings, {:.1}% of task presses wrong, {:.1} s, score {:.2}",
            all.task_actions_per_episode(),
            all.gatherings_per_episode(),
            100.0 * all.mistake_rate(),
            all.mean_episode_s(),
            all.mean_score()
        );
    }
    let missing = c
        .event_seqs
        .iter()
        .filter(|(s, _)| !c.predictions.contains_key(s))
        .count();
    eprintln!(
        "  the filter answered {} of {} events ({missing} missing)",
        c.event_seqs.len() - missing,
        c.events
    );
    for (what, lags) in [
        ("prediction", &c.prediction_lag_us),
        ("assessment", &c.assessment_lag_us),
    ] {
        if let Some((p50, p99, max)) = percentiles(lags) {
            eprintln!(
                "  {what} after its event (both as the launcher saw them): p50 {p50:.0} µs, p99 {p99:.0} µs, max {max:.0} µs over {} events",
                lags.len()
            );
        }
    }
    // The live predictions at each human action, and the same computed offline from the
    // logged stream: they must be equal bit for bit.
    let filter_config = filter_config_of(plan);
    let mut live = Vec::new();
    let mut offline_eps = Vec::new();
    let mut complete = true;
    for (ep, seqs) in c.episodes.iter().zip(&c.episode_seqs) {
        if ep.habituation {
            continue;
        }
        for (i, e) in ep.events.iter().enumerate() {
            if aware_core::eval::action_of(&e.event).is_some() {
                match i.checked_sub(1).and_then(|k| c.predictions.get(&seqs[k])) {
                    Some(p) => live.push(*p),
                    None => complete = false,
                }
            }
        }
        offline_eps.push(ep.clone());
    }
    let ms = moments(&offline_eps);
    if ms.is_empty() {
        return;
    }
    let offline = filter_predictions(&offline_eps, &filter_config);
    let s = score(&ms, &offline, |_| true, 0, 1);
    eprintln!(
        "  action prediction over {} human actions: hit rate {:.1}%, likelihood {:.1}% (paper, real people: 56%, 51%)",
        s.n,
        100.0 * s.hit_rate,
        100.0 * s.likelihood
    );
    if complete && live.len() == offline.len() {
        let same = live.iter().zip(&offline).all(|(a, b)| {
            a.iter()
                .zip(b.iter())
                .all(|(x, y)| x.to_bits() == y.to_bits())
        });
        eprintln!(
            "  live filter outputs {} the offline filter's on the same stream ({} predictions)",
            if same { "equal" } else { "DIFFER FROM" },
            live.len()
        );
    } else if has_belief(plan) {
        eprintln!(
            "  live predictions incomplete: {} of {}",
            live.len(),
            offline.len()
        );
    }
}

/// p50, p99 and max of `v`.
pub(crate) fn percentiles(v: &[f64]) -> Option<(f64, f64, f64)> {
    if v.is_empty() {
        return None;
    }
    let mut v = v.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    Some((at(0.5), at(0.99), v[v.len() - 1]))
}

fn has_belief(plan: &Plan) -> bool {
    plan.processes
        .iter()
        .any(|p| p.builtin.as_deref() == Some("belief"))
}

/// The filter config the belief process of `plan` runs with.
fn filter_config_of(plan: &Plan) -> FilterConfig {
    plan.builtin_config("belief")
        .and_then(|t| toml::Value::Table(t).try_into::<FilterConfig>().ok())
        .unwrap_or_default()
}

#[derive(Debug, clap::Args)]
pub struct CleanArgs {
    /// Clean this domain (refused while a process of it lives); default: every abandoned one
    #[arg(long)]
    domain: Option<String>,
}

/// `aware clean`: removes the shared memory and files of domains whose processes are all dead.
pub fn clean(args: CleanArgs) -> Result<ExitCode> {
    let domains = match args.domain {
        Some(d) => {
            let config = aware_runtime::domain_config(&d)?;
            aware_runtime::clean_stale(&config);
            let alive = aware_runtime::live_nodes(&d);
            if alive > 0 {
                bail!("domain {d} has {alive} live processes; stop its graph first");
            }
            vec![d]
        }
        None => aware_runtime::abandoned_domains(Duration::ZERO),
    };
    for d in &domains {
        let config = aware_runtime::domain_config(d)?;
        aware_runtime::clean_stale(&config);
        let removed = aware_runtime::remove_domain(d);
        println!("domain {d}: removed {removed} files");
    }
    if domains.is_empty() {
        println!("nothing to clean");
    }
    Ok(ExitCode::SUCCESS)
}
