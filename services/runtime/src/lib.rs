//! The runtime every process of the graph shares, so that a service's own code is only its
//! logic: the iceoryx2 domain of a run, node creation (with the stale resources of crashed
//! processes cleaned away), publishers that wake their subscribers, subscribers that count what
//! they could not read, the event-driven wait loop, and the experiment clock.
//!
//! A port pair is a publish-subscribe service plus an event service of the same name: a
//! publisher sends its sample and then notifies; a subscriber's listener is attached to the
//! loop's WaitSet, so a process sleeps in the kernel until one of its inputs has data or its
//! next deadline passes. Nothing spins and nothing polls.

use std::fmt::Debug;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::messaging_pattern::MessagingPattern;
use iceoryx2::waitset::WaitSetRunResult;

pub use aware_interfaces::services::{GraphFacts, Topic};

/// A subscriber's listener, as the wait loop attaches it.
pub type PortListener = Listener<ipc::Service>;

mod admit;
mod cast;
mod order;
mod process;
pub use admit::{Admission, PUBLISHERS_ENV};
pub use cast::{Agent, Audience, Cast};
pub use order::{KnownTasks, TaskOrder};
pub use process::{NoSettings, Ports, Process, ProcessDef, ProcessError, ServiceArgs, ServiceFile};

/// Samples a subscriber can hold before its publisher waits: large enough for the recorder and
/// the slowest consumer; publishers retry rather than drop.
pub const BUFFER: usize = 4096;

/// What a subscriber that joins late (a process restarted during a session) receives of a
/// service's past when it connects: the last tasks, and the events of the running episode (an
/// episode has tens; the launcher's watchdog ends one of a thousand). Other services have no
/// history: their samples are answers to events, worth nothing late.
pub fn history_of(service: &str) -> usize {
    use aware_interfaces::services::{TASK_EVENTS, TASK_GRAPH};
    if service == TASK_GRAPH.name() {
        4
    } else if service == TASK_EVENTS.name() {
        1024
    } else {
        0
    }
}

/// What can go wrong in the runtime, with the service or node it concerns.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    #[error("invalid domain {0:?}: use letters, digits and '-' (at most 64)")]
    Domain(String),
    #[error("invalid name {0:?}")]
    Name(String),
    #[error("node {node}: {what}")]
    Node { node: String, what: String },
    #[error("service {service}: {what}")]
    Service { service: String, what: String },
    #[error("waiting failed: {0}")]
    Wait(String),
    #[error("config of {process}: {what}")]
    Config { process: String, what: String },
}

fn service_err(service: &str, e: impl Debug) -> RuntimeError {
    RuntimeError::Service {
        service: service.to_string(),
        what: format!("{e:?}"),
    }
}

/// The iceoryx2 configuration of one domain: every shared-memory resource of the run carries
/// the prefix `aware_<domain>_`, so two graphs on one machine never see each other.
pub fn domain_config(domain: &str) -> Result<iceoryx2::config::Config, RuntimeError> {
    let ok = !domain.is_empty()
        && domain.len() <= 64
        && domain
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-');
    if !ok {
        return Err(RuntimeError::Domain(domain.to_string()));
    }
    let mut config = iceoryx2::config::Config::default();
    let prefix = format!("aware_{domain}_");
    config.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(|_| RuntimeError::Domain(domain.to_string()))?;
    // iceoryx2 cleans up dead nodes by itself whenever a node is created or dropped and a
    // service is opened, and it can take a node that another process is creating that very
    // moment for dead; removing its files then breaks that process. Only `clean_stale`, which
    // spares a node whose process runs, cleans: every process calls it as it joins.
    config.global.node.cleanup_dead_nodes_on_creation = false;
    config.global.node.cleanup_dead_nodes_on_destruction = false;
    config.global.service.cleanup_dead_nodes_on_open = false;
    Ok(config)
}

/// How long [`clean_stale`] waits for another cleaner of a dead node to finish (one of this
/// process takes well under a millisecond; a cleaner that crashed midway holds it for good, and
/// then the node is left for the next to join).
pub const DEAD_NODE_WAIT: std::time::Duration = std::time::Duration::from_millis(250);

/// Removes what crashed processes of `domain` left in shared memory. Returns how many dead
/// nodes were cleaned. A node that looks dead but whose process lives is left alone: iceoryx2
/// can see a node that another process is creating that very moment as dead, and removing
/// its files then breaks that process ("the static storage was already removed"), which is
/// how one of a graph's processes starting beside the others failed to come up. (For the same
/// reason [`domain_config`] turns iceoryx2's own unguarded cleanups off.)
///
/// It waits (up to [`DEAD_NODE_WAIT`] a node) while another cleans: iceoryx2 lets one thread of a
/// process clean at a time and the others' `try_remove_stale_resources` fail at once, so a
/// process whose threads join domains side by side (the tests do) would skip a dead node.
pub fn clean_stale(config: &iceoryx2::config::Config) -> usize {
    use iceoryx2::node::NodeView;
    let mut cleaned = 0;
    let _ = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(view) = state
            && !process_lives(node_pid(view.id()))
            && view.blocking_remove_stale_resources(DEAD_NODE_WAIT).is_ok()
        {
            cleaned += 1;
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// The pid of the process that made node `id` (0 if unknown).
fn node_pid(id: &iceoryx2::identifiers::UniqueNodeId) -> u32 {
    id.pid::<ipc::Service>().map_or(0, |p| p.value() as u32)
}

/// Whether process `pid` runs on this machine (0: unknown, and a zombie: gone).
pub fn process_lives(pid: u32) -> bool {
    if pid == 0 {
        return false;
    }
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return false;
    };
    // "pid (name) S ...": the state follows the last parenthesis.
    stat.rsplit_once(')')
        .and_then(|(_, rest)| rest.trim_start().chars().next())
        .is_some_and(|state| state != 'Z' && state != 'X')
}

/// Where iceoryx2 keeps the files of a domain: shared memory, and its root directory (event
/// sockets, service and node records).
fn domain_roots(config: &iceoryx2::config::Config) -> Vec<std::path::PathBuf> {
    let root = std::path::PathBuf::from(config.global.root_path().to_string());
    vec![std::path::PathBuf::from("/dev/shm"), root]
}

fn collect_files(
    dir: &std::path::Path,
    prefix: &str,
    out: &mut Vec<std::path::PathBuf>,
    depth: usize,
) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        if entry.file_type().is_ok_and(|t| t.is_dir()) {
            if depth > 0 {
                collect_files(&path, prefix, out, depth - 1);
            }
        } else if name.starts_with(prefix) {
            out.push(path);
        }
    }
}

/// Every file of every aware domain on this machine.
fn aware_files() -> Vec<std::path::PathBuf> {
    let config = iceoryx2::config::Config::default();
    let mut files = Vec::new();
    for root in domain_roots(&config) {
        collect_files(&root, "aware_", &mut files, 3);
    }
    files
}

/// The domain a file of `aware_<domain>_…` belongs to.
fn domain_of(f: &std::path::Path) -> Option<String> {
    let name = f.file_name()?.to_string_lossy().into_owned();
    let rest = name.strip_prefix("aware_")?;
    Some(rest.split('_').next()?.to_string())
}

/// The domains that have files on this machine (running graphs, and what dead ones left),
/// sorted.
pub fn domains() -> Vec<String> {
    domains_of(&aware_files())
}

/// The domains `files` belong to, sorted.
fn domains_of(files: &[std::path::PathBuf]) -> Vec<String> {
    let mut domains: Vec<String> = files.iter().filter_map(|f| domain_of(f)).collect();
    domains.sort();
    domains.dedup();
    domains
}

/// How long ago `f` was last changed (`None` if it cannot be read).
fn file_age(f: &std::path::Path) -> Option<Duration> {
    std::fs::metadata(f)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.elapsed().ok())
}

/// The files of `domain` (shared memory, sockets, service and node records).
fn domain_files(domain: &str) -> Vec<std::path::PathBuf> {
    let mut files = Vec::new();
    if let Ok(config) = domain_config(domain) {
        let prefix = format!("aware_{domain}_");
        for root in domain_roots(&config) {
            collect_files(&root, &prefix, &mut files, 3);
        }
    }
    files
}

/// Takes group and others' access from the files of `domain` that this user owns: iceoryx2
/// creates one shared-memory file per domain (its node-id counter, `…global_mgmt`) writable by
/// everyone, and a process of another user that overwrote it made every later node of the
/// domain fail. The graph's processes all run as this user. Files of other users are left as
/// they are (the change is refused).
pub fn restrict_domain_files(domain: &str) {
    use std::os::unix::fs::PermissionsExt;
    for f in domain_files(domain) {
        let Ok(meta) = std::fs::metadata(&f) else {
            continue;
        };
        let mode = meta.permissions().mode();
        if mode & 0o077 != 0
            && let Err(e) =
                std::fs::set_permissions(&f, std::fs::Permissions::from_mode(mode & 0o700))
        {
            tracing::debug!(file = %f.display(), "cannot restrict: {e}");
        }
    }
}

/// Removes the empty folders of iceoryx2 nodes (`<root>/nodes/<id>/`) unchanged for `min_age`;
/// returns how many. A process killed between making its node's folder and writing its records
/// leaves one, holding no file of any domain, so no domain's cleanup finds it; a node being made
/// writes its records within milliseconds of its folder, so an empty folder a while old is
/// nobody's (and `remove_dir` only removes an empty one).
pub fn remove_empty_node_folders(min_age: Duration) -> usize {
    let config = iceoryx2::config::Config::default();
    let nodes = std::path::PathBuf::from(config.global.node_dir().to_string());
    let Ok(entries) = std::fs::read_dir(&nodes) else {
        return 0;
    };
    entries
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
        .filter(|e| file_age(&e.path()).is_some_and(|a| a >= min_age))
        .filter(|e| std::fs::remove_dir(e.path()).is_ok())
        .count()
}

/// Removes every file of `domain`, the stale resources of its dead nodes first; returns how
/// many files are gone (whoever removed them: iceoryx2's cleanup or this). Only call it when
/// no process of the domain lives: the launcher does so after it has stopped its graph, and
/// for domains whose nodes are all dead.
pub fn remove_domain(domain: &str) -> usize {
    let before = domain_files(domain).len();
    if let Ok(config) = domain_config(domain) {
        clean_stale(&config);
    }
    for f in domain_files(domain) {
        let _ = std::fs::remove_file(f);
    }
    before.saturating_sub(domain_files(domain).len())
}

/// Where the launcher of `domain` leaves its [`GraphFacts`].
fn facts_path(domain: &str) -> Result<std::path::PathBuf, RuntimeError> {
    let config = domain_config(domain)?;
    Ok(
        std::path::PathBuf::from(config.global.root_path().to_string())
            .join(format!("aware_{domain}_graph.json")),
    )
}

/// The launcher of `domain` says what a tool joining it later needs to know (its file is
/// removed with the domain's files). Only the user may read it.
pub fn write_graph_facts(domain: &str, facts: &GraphFacts) -> Result<(), RuntimeError> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let path = facts_path(domain)?;
    let fail = |e: &dyn std::fmt::Display| RuntimeError::Node {
        node: "launcher".into(),
        what: format!("cannot write {}: {e}", path.display()),
    };
    let json = serde_json::to_vec(facts).map_err(|e| fail(&e))?;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(&path)
        .map_err(|e| fail(&e))?;
    f.write_all(&json).map_err(|e| fail(&e))
}

/// What the launcher of `domain` left for joiners, if a launcher runs it (None: no file, or
/// not readable as facts).
pub fn graph_facts(domain: &str) -> Option<GraphFacts> {
    let bytes = std::fs::read(facts_path(domain).ok()?).ok()?;
    serde_json::from_slice(&bytes).ok()
}

/// For a tool that joined someone else's domain and is leaving it: the graph may already have
/// removed the domain's files, and iceoryx2 would warn of every port the tool drops ("the
/// static storage was already removed"), which is expected — only its errors are shown from
/// here on.
pub fn quiet_departure() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
}

/// How many live nodes of `domain` belong to other processes than this one: a tool that joined
/// a graph (`aware record`, `aware monitor`) sees by this that the graph has gone.
pub fn other_live_nodes(domain: &str) -> usize {
    alive_nodes(domain)
        .iter()
        .filter(|(_, pid)| *pid != std::process::id())
        .count()
}

/// How many nodes of `domain` are alive.
pub fn live_nodes(domain: &str) -> usize {
    alive_nodes(domain).len()
}

/// The live nodes of `domain`: each one's name and the pid of its process (0 if unknown).
pub fn alive_nodes(domain: &str) -> Vec<(String, u32)> {
    let Ok(config) = domain_config(domain) else {
        return Vec::new();
    };
    live_node_list(&config)
        .into_iter()
        .map(|(_, name, pid)| (name, pid))
        .collect()
}

/// The live nodes of the domain of `config`: id, name ("" if unreadable) and pid (0 if
/// unknown).
pub(crate) fn live_node_list(
    config: &iceoryx2::config::Config,
) -> Vec<(iceoryx2::identifiers::UniqueNodeId, String, u32)> {
    use iceoryx2::node::NodeView;
    let mut alive = Vec::new();
    let _ = Node::<ipc::Service>::list(config, |s| {
        if let NodeState::Alive(view) = s {
            let name = view
                .details()
                .as_ref()
                .map_or_else(String::new, |d| d.name().to_string());
            alive.push((*view.id(), name, node_pid(view.id())));
        }
        CallbackProgression::Continue
    });
    alive
}

/// For a tool that joined someone else's domain (`aware record`, `aware play`) and has left
/// it: the last one out removes the domain's files; while a process of it lives, nothing.
pub fn leave_domain(domain: &str) -> usize {
    let Ok(config) = domain_config(domain) else {
        return 0;
    };
    clean_stale(&config);
    if live_nodes(domain) > 0 {
        return 0;
    }
    remove_domain(domain)
}

/// The domains that left files behind but have no live node (their graph crashed or was
/// killed) and whose files are older than `min_age` (a graph that is just starting has files
/// before its first node): cleaned by the next launcher.
pub fn abandoned_domains(min_age: Duration) -> Vec<String> {
    let young = |f: &std::path::PathBuf| file_age(f).is_none_or(|a| a < min_age);
    // One listing for both: a domain whose first files appeared between two listings would
    // have none young in the first and be taken for abandoned by the second.
    let files = aware_files();
    let recent: Vec<String> = files
        .iter()
        .filter(|f| young(f))
        .filter_map(|f| domain_of(f))
        .collect();
    domains_of(&files)
        .into_iter()
        .filter(|d| !recent.contains(d))
        .filter(|d| launcher_holding(d).is_none())
        .filter(|d| {
            let Ok(config) = domain_config(d) else {
                return false;
            };
            let mut alive = false;
            let _ = Node::<ipc::Service>::list(&config, |state| {
                if matches!(state, NodeState::Alive(_)) {
                    alive = true;
                    return CallbackProgression::Stop;
                }
                CallbackProgression::Continue
            });
            !alive
        })
        .collect()
}

/// Where the launcher of `domain` keeps its lock (it holds the domain while it runs).
pub fn launcher_lock_path(domain: &str) -> Result<std::path::PathBuf, RuntimeError> {
    let config = domain_config(domain)?;
    let dir = std::path::PathBuf::from(config.global.root_path().to_string());
    Ok(dir.join(format!("aware_{domain}_launcher.lock")))
}

/// Removes every file of `domain` unless a launcher holds it, holding the domain's lock
/// meanwhile so that no launcher takes the domain between the check and the removal (a
/// launcher that finds a clean at work waits for it). `Err` with the launcher's pid (0: one
/// that is taking it) when it is held.
pub fn remove_domain_unheld(domain: &str) -> Result<usize, u32> {
    use std::io::{Read, Write};
    let Ok(path) = launcher_lock_path(domain) else {
        return Ok(0);
    };
    let existed = path.exists();
    let Ok(mut file) = open_lock(&path) else {
        return Err(0);
    };
    match file.try_lock() {
        Ok(()) => {}
        Err(_) => {
            let mut pid = String::new();
            let _ = file.read_to_string(&mut pid);
            return Err(pid.trim().parse().unwrap_or(0));
        }
    }
    let _ = file.set_len(0);
    let _ = write!(file, "{CLEANING}");
    // The lock file goes with the rest; the lock is let go after.
    let removed = remove_domain(domain);
    drop(file);
    // Not counted: a lock file only this made.
    Ok(removed.saturating_sub(usize::from(!existed)))
}

/// Opens (or makes, only for this user) the lock file at `path`, and its folder.
pub fn open_lock(path: &std::path::Path) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .mode(0o600)
        .open(path)
}

/// What a clean writes into a domain's lock while it holds it.
pub const CLEANING: &str = "clean";

/// The launcher that holds `domain` now: its pid (0 while it is taking the lock, before it
/// wrote its pid: a lock file younger than 30 s with no pid), or `None`.
pub fn launcher_holding(domain: &str) -> Option<u32> {
    let lock = launcher_lock_path(domain).ok()?;
    let text = std::fs::read_to_string(&lock).ok()?;
    match text.trim().parse::<u32>() {
        Ok(pid) => process_lives(pid).then_some(pid),
        Err(_) => file_age(&lock)
            .is_some_and(|a| a < Duration::from_secs(30))
            .then_some(0),
    }
}

/// Whether the publish-subscribe service `name` exists in the domain of `config`.
pub fn service_exists(config: &iceoryx2::config::Config, name: &str) -> bool {
    let Ok(service_name) = ServiceName::new(name) else {
        return false;
    };
    <ipc::Service as iceoryx2::service::Service>::does_exist(
        &service_name,
        config,
        MessagingPattern::PublishSubscribe,
    )
    .unwrap_or(false)
}

/// One process's place in the graph: its node in its domain.
pub struct Runtime {
    node: Node<ipc::Service>,
    config: iceoryx2::config::Config,
    name: String,
    /// Who may publish on the graph's services, as the launcher declared them.
    admission: Admission,
}

impl Debug for Runtime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runtime").field("name", &self.name).finish()
    }
}

impl Runtime {
    /// Joins `domain` as the node `name`, after cleaning what crashed processes left.
    pub fn new(name: &str, domain: &str) -> Result<Runtime, RuntimeError> {
        let config = domain_config(domain)?;
        let cleaned = clean_stale(&config);
        if cleaned > 0 {
            tracing::info!(cleaned, domain, "removed stale resources of dead nodes");
        }
        let node_name = NodeName::new(name).map_err(|_| RuntimeError::Name(name.to_string()))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            // The wait loop reports SIGINT/SIGTERM; the node must not swallow them.
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| RuntimeError::Node {
                node: name.to_string(),
                what: format!("{e:?}"),
            })?;
        restrict_domain_files(domain);
        Ok(Runtime {
            node,
            config,
            name: name.to_string(),
            admission: Admission::from_env(),
        })
    }

    /// Its subscribers take samples only from the publishers `admission` names (a process
    /// the launcher starts has the graph's from its environment).
    pub fn with_admission(mut self, admission: Admission) -> Runtime {
        self.admission = admission;
        self
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn config(&self) -> &iceoryx2::config::Config {
        &self.config
    }

    fn pubsub<T: ZeroCopySend + Debug + 'static>(
        &self,
        service: &str,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
        RuntimeError,
    > {
        let name = ServiceName::new(service).map_err(|e| service_err(service, e))?;
        self.node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(BUFFER)
            .history_size(history_of(service))
            .enable_safe_overflow(false)
            .max_publishers(16)
            .max_subscribers(16)
            .max_nodes(64)
            .open_or_create()
            .map_err(|e| service_err(service, e))
    }

    fn event(
        &self,
        service: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, RuntimeError>
    {
        let name = ServiceName::new(service).map_err(|e| service_err(service, e))?;
        self.node
            .service_builder(&name)
            .event()
            .max_notifiers(32)
            .max_listeners(32)
            .max_nodes(64)
            .open_or_create()
            .map_err(|e| service_err(service, e))
    }

    /// How many publishers and subscribers the service `topic` has now (None: it does not
    /// exist in this domain; looking does not create it).
    pub fn port_counts<T: ZeroCopySend + Debug + 'static>(
        &self,
        topic: Topic<T>,
    ) -> Result<Option<(usize, usize)>, RuntimeError> {
        use iceoryx2::service::port_factory::PortFactory as _;
        if !service_exists(&self.config, topic.name()) {
            return Ok(None);
        }
        let factory = self.pubsub::<T>(topic.name())?;
        let ports = factory.dynamic_config();
        Ok(Some((
            ports.number_of_publishers(),
            ports.number_of_subscribers(),
        )))
    }

    /// The nodes (name and pid) of the publishers and of the subscribers of the service
    /// `topic` now, the tool's own ports left out (None: it does not exist in this domain).
    #[allow(clippy::type_complexity)]
    pub fn port_nodes<T: ZeroCopySend + Debug + 'static>(
        &self,
        topic: Topic<T>,
    ) -> Result<Option<(Vec<(String, u32)>, Vec<(String, u32)>)>, RuntimeError> {
        use iceoryx2::service::port_factory::PortFactory as _;
        if !service_exists(&self.config, topic.name()) {
            return Ok(None);
        }
        let factory = self.pubsub::<T>(topic.name())?;
        let ports = factory.dynamic_config();
        let (mut publishers, mut subscribers) = (Vec::new(), Vec::new());
        ports.list_publishers(|p| {
            publishers.push(p.node_id);
            CallbackProgression::Continue
        });
        ports.list_subscribers(|s| {
            subscribers.push(s.node_id);
            CallbackProgression::Continue
        });
        let names = live_node_list(&self.config);
        let own = *self.node.id();
        let resolve = |ids: Vec<iceoryx2::identifiers::UniqueNodeId>| -> Vec<(String, u32)> {
            let mut out: Vec<(String, u32)> = ids
                .into_iter()
                .filter(|id| *id != own)
                .map(|id| {
                    names
                        .iter()
                        .find(|(n, _, _)| *n == id)
                        .map_or(("(gone)".to_string(), 0), |(_, name, pid)| {
                            (name.clone(), *pid)
                        })
                })
                .collect();
            out.sort();
            out
        };
        Ok(Some((resolve(publishers), resolve(subscribers))))
    }

    /// A publisher on `topic` that wakes its subscribers.
    pub fn publisher<T: ZeroCopySend + Debug + 'static>(
        &self,
        topic: Topic<T>,
    ) -> Result<Pub<T>, RuntimeError> {
        let service = topic.name();
        let publisher = self
            .pubsub::<T>(service)?
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .create()
            .map_err(|e| service_err(service, e))?;
        let notifier = self
            .event(service)?
            .notifier_builder()
            .create()
            .map_err(|e| service_err(service, e))?;
        Ok(Pub {
            service,
            publisher,
            notifier,
            pending: std::cell::Cell::new(false),
        })
    }

    /// A subscriber on `topic` with its listener.
    pub fn subscriber<T: ZeroCopySend + Debug + 'static>(
        &self,
        topic: Topic<T>,
    ) -> Result<Sub<T>, RuntimeError> {
        let service = topic.name();
        let tap = self.tap(topic)?;
        let listener = self
            .event(service)?
            .listener_builder()
            .create()
            .map_err(|e| service_err(service, e))?;
        Ok(Sub { tap, listener })
    }

    /// A subscriber on `topic` without a listener: no publisher wakes it (see [`Tap`]).
    pub fn tap<T: ZeroCopySend + Debug + 'static>(
        &self,
        topic: Topic<T>,
    ) -> Result<Tap<T>, RuntimeError> {
        let service = topic.name();
        let factory = self.pubsub::<T>(service)?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(BUFFER)
            .create()
            .map_err(|e| service_err(service, e))?;
        let guard = self
            .admission
            .of(service)
            .map(|names| admit::Guard::new(service, names, factory, self.config.clone()));
        Ok(Tap {
            service,
            subscriber,
            guard,
        })
    }
}

/// A publisher with its notifier: [`Pub::send`] publishes and wakes the subscribers at once;
/// [`Pub::publish`] only publishes, and [`Pub::flush`] wakes them once for everything published
/// since, so that a step that emits several samples costs each subscriber one wake-up.
pub struct Pub<T: ZeroCopySend + Debug + 'static> {
    service: &'static str,
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    pending: std::cell::Cell<bool>,
}

impl<T: ZeroCopySend + Debug + 'static> Debug for Pub<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pub")
            .field("service", &self.service)
            .finish()
    }
}

impl<T: ZeroCopySend + Debug + 'static> Pub<T> {
    /// Sends `value` (written straight into shared memory) and wakes the subscribers.
    pub fn send(&self, value: T) -> Result<(), RuntimeError> {
        self.publish(value)?;
        self.flush()
    }

    /// Writes `value` into shared memory for the subscribers without waking them: the next
    /// [`Pub::flush`] (or [`Pub::send`]) does.
    pub fn publish(&self, value: T) -> Result<(), RuntimeError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| service_err(self.service, e))?;
        sample
            .write_payload(value)
            .send()
            .map_err(|e| service_err(self.service, e))?;
        self.pending.set(true);
        Ok(())
    }

    /// Connects subscribers that joined since the last send, handing them the service's
    /// history (see [`history_of`]) at once and waking them: a restarted process then catches
    /// up without waiting for the next sample, which may wait for it.
    pub fn welcome(&self) -> Result<(), RuntimeError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher
            .update_connections()
            .map_err(|e| service_err(self.service, e))?;
        self.notifier
            .notify()
            .map_err(|e| service_err(self.service, e))?;
        Ok(())
    }

    /// Wakes the subscribers if anything was published since the last wake-up.
    pub fn flush(&self) -> Result<(), RuntimeError> {
        if self.pending.replace(false) {
            self.notifier
                .notify()
                .map_err(|e| service_err(self.service, e))?;
        }
        Ok(())
    }
}

/// A subscriber with its listener.
pub struct Sub<T: ZeroCopySend + Debug + 'static> {
    tap: Tap<T>,
    listener: Listener<ipc::Service>,
}

/// A subscriber that nobody wakes: its owner reads it when it likes ([`Tap::drain`]). A
/// publisher's notification wakes every listener of the service, one on another core too;
/// a process that only needs to look now and then (the Foxglove view, at its frame rate)
/// costs the publishers nothing that way but the sample in its queue.
pub struct Tap<T: ZeroCopySend + Debug + 'static> {
    service: &'static str,
    subscriber: Subscriber<ipc::Service, T, ()>,
    /// Takes samples only from the graph's publishers of the service, if it declares them.
    guard: Option<admit::Guard<T>>,
}

impl<T: ZeroCopySend + Debug + 'static> Debug for Sub<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sub")
            .field("service", &self.tap.service)
            .finish()
    }
}

impl<T: ZeroCopySend + Debug + 'static> Debug for Tap<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tap")
            .field("service", &self.service)
            .finish()
    }
}

impl<T: ZeroCopySend + Debug + 'static> Sub<T> {
    /// Calls `f` for every sample waiting, in order; returns how many there were. A sample
    /// of a publisher that is not the graph's is rejected (see [`Admission`]), not counted.
    pub fn drain(&self, f: impl FnMut(&T)) -> Result<usize, RuntimeError> {
        self.tap.drain(f)
    }

    /// Samples rejected because their publisher is not one of the graph's.
    pub fn foreign(&self) -> u64 {
        self.tap.foreign()
    }

    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }

    /// Its subscriber alone (to read it as a [`Tap`] is read).
    pub fn tap(&self) -> &Tap<T> {
        &self.tap
    }

    pub fn service(&self) -> &'static str {
        self.tap.service
    }
}

impl<T: ZeroCopySend + Debug + 'static> Tap<T> {
    /// As [`Sub::drain`].
    pub fn drain(&self, mut f: impl FnMut(&T)) -> Result<usize, RuntimeError> {
        let mut n = 0;
        if let Some(guard) = &self.guard {
            guard.look();
        }
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(|e| service_err(self.service, e))?
        {
            if let Some(guard) = &self.guard
                && !guard.admits(sample.origin())
            {
                continue;
            }
            f(&sample);
            n += 1;
        }
        Ok(n)
    }

    /// Samples rejected because their publisher is not one of the graph's.
    pub fn foreign(&self) -> u64 {
        self.guard.as_ref().map_or(0, admit::Guard::rejected)
    }

    pub fn service(&self) -> &'static str {
        self.service
    }
}

/// What the loop's step asks for next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Next {
    /// Sleep until an input has data or, if given, this much time has passed.
    Wait(Option<Duration>),
    /// Leave the loop.
    Stop,
}

/// When a step wants to run again, in experiment time: a step of a process is clock-free, and
/// its glue turns this into the loop's wait with [`Due::wait`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Due {
    /// When an input arrives.
    OnInput,
    /// When an input arrives, or at this experiment time at the latest.
    At(u64),
    /// Never: the work is done.
    Stop,
}

impl Due {
    /// The loop's wait for this, by `clock`.
    pub fn wait(self, clock: &ExperimentClock) -> Next {
        match self {
            Due::OnInput => Next::Wait(None),
            Due::At(t_ns) => Next::Wait(Some(clock.until(t_ns))),
            Due::Stop => Next::Stop,
        }
    }
}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// The step asked to stop.
    Done,
    /// SIGINT or SIGTERM.
    Signal,
}

/// How long a process with work left for when it is idle ([`when_idle`]) waits for more input
/// before it does the work: long enough for every process its outputs woke, and any other on
/// its core (a filter's prediction, ~50 µs), to run first, whatever their priorities.
pub const IDLE_GRACE: Duration = Duration::from_micros(500);

/// The loop's wait after a step that may leave work for when its process is idle (work that
/// changes no output, such as `BeliefFilter::settle`): with work `pending`, a wake-up after
/// [`IDLE_GRACE`] unless an input comes first; once a wake-up brought no input (`fed` false:
/// the grace passed) it does `work` and waits for input. Input first: the step does the work
/// itself before the input, as a filter's update does. A yield would not do: a process of
/// higher real-time priority keeps the core through it.
pub fn when_idle(fed: bool, pending: bool, work: impl FnOnce()) -> Next {
    if !pending {
        return Next::Wait(None);
    }
    if fed {
        return Next::Wait(Some(IDLE_GRACE));
    }
    work();
    Next::Wait(None)
}

/// Runs `step` once, then again after every wake-up (an input has data, or the timeout it
/// asked for passed), until it stops or a termination signal arrives. Every listener's
/// notifications are consumed before `step` runs, so the step only drains its subscribers.
pub fn run_loop(
    listeners: &[&PortListener],
    mut step: impl FnMut() -> Result<Next, RuntimeError>,
) -> Result<Exit, RuntimeError> {
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(|e| RuntimeError::Wait(format!("{e:?}")))?;
    let mut guards = Vec::with_capacity(listeners.len());
    for l in listeners {
        guards.push(
            waitset
                .attach_notification(*l)
                .map_err(|e| RuntimeError::Wait(format!("{e:?}")))?,
        );
    }
    let spin = spin_window();
    // Which listeners woke the current wait: only those hold a notification to consume (an
    // empty try_wait still costs two system calls, and a process may have several inputs).
    let mut fired = vec![false; listeners.len()];
    let mut next = step()?;
    loop {
        let timeout = match next {
            Next::Stop => return Ok(Exit::Done),
            Next::Wait(t) => t,
        };
        // Optionally spin a little before sleeping: a wake-up from an idle core is what costs
        // on a small VM. Off by default (AWARE_SPIN_US); it trades CPU for latency.
        if !spin.is_zero() && spin_once(listeners, spin.min(timeout.unwrap_or(spin))) {
            next = step()?;
            continue;
        }
        fired.fill(false);
        let on_event = |id: WaitSetAttachmentId<ipc::Service>| {
            for (f, g) in fired.iter_mut().zip(&guards) {
                *f |= id.has_event_from(g);
            }
            CallbackProgression::Continue
        };
        let result = match timeout {
            Some(t) => waitset.wait_and_process_once_with_timeout(on_event, t),
            None => waitset.wait_and_process_once(on_event),
        }
        .map_err(|e| RuntimeError::Wait(format!("{e:?}")))?;
        if matches!(
            result,
            WaitSetRunResult::Interrupt | WaitSetRunResult::TerminationRequest
        ) {
            return Ok(Exit::Signal);
        }
        for (l, _) in listeners.iter().zip(&fired).filter(|(_, f)| **f) {
            let _ = l.try_wait(|_| {});
        }
        next = step()?;
    }
}

/// How long a loop spins before it sleeps, from `AWARE_SPIN_US` (default 0: never).
pub fn spin_window() -> Duration {
    std::env::var("AWARE_SPIN_US")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
        .map_or(Duration::ZERO, Duration::from_micros)
}

/// Polls the listeners for up to `window`; true if one had a notification (now consumed).
fn spin_once(listeners: &[&Listener<ipc::Service>], window: Duration) -> bool {
    let until = Instant::now() + window;
    loop {
        let mut woke = false;
        for l in listeners {
            if l.try_wait(|_| {}).is_ok_and(|n| n > 0) {
                woke = true;
            }
        }
        if woke {
            return true;
        }
        if Instant::now() >= until {
            return false;
        }
        std::hint::spin_loop();
    }
}

/// Nanoseconds of CLOCK_MONOTONIC: the same clock in every process of the machine, so that the
/// launcher can hand all processes one experiment origin.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into the valid, exclusively borrowed `ts`.
    #[allow(unsafe_code)]
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec as u64).saturating_mul(1_000_000_000) + ts.tv_nsec as u64
}

/// Experiment time: nanoseconds since a shared origin, scaled by `speed` (20 = twenty times
/// faster than real time). Live and scaled runs take the same code path.
#[derive(Debug, Clone, Copy)]
pub struct ExperimentClock {
    origin_ns: u64,
    speed: f64,
}

impl ExperimentClock {
    pub fn new(origin_ns: u64, speed: f64) -> ExperimentClock {
        ExperimentClock {
            origin_ns,
            speed: if speed.is_finite() && speed > 0.0 {
                speed
            } else {
                1.0
            },
        }
    }

    /// A clock whose origin is now.
    pub fn starting_now(speed: f64) -> ExperimentClock {
        ExperimentClock::new(monotonic_ns(), speed)
    }

    pub fn origin_ns(&self) -> u64 {
        self.origin_ns
    }

    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// Experiment time now.
    pub fn now_ns(&self) -> u64 {
        (monotonic_ns().saturating_sub(self.origin_ns) as f64 * self.speed) as u64
    }

    /// The wall-clock wait until experiment time `t_ns` (zero if it has passed).
    pub fn until(&self, t_ns: u64) -> Duration {
        let now = self.now_ns();
        Duration::from_nanos((t_ns.saturating_sub(now) as f64 / self.speed).ceil() as u64)
    }
}

/// Fires every timer of `agent` that is due by the experiment clock, handing each output to
/// `emit` with the time it fired, and says how long the loop may sleep until the next one.
/// The board's and the arm's simulated agents are driven this one way.
pub fn fire_due<A, O>(
    clock: &ExperimentClock,
    agent: &mut A,
    deadline: impl Fn(&A) -> Option<u64>,
    mut fire: impl FnMut(&mut A, u64) -> Option<O>,
    mut emit: impl FnMut(O, u64) -> Result<(), RuntimeError>,
) -> Result<Next, RuntimeError> {
    loop {
        let Some(due) = deadline(agent) else {
            return Ok(Next::Wait(None));
        };
        let now = clock.now_ns();
        if now < due {
            return Ok(Next::Wait(Some(clock.until(due))));
        }
        if let Some(out) = fire(agent, now) {
            emit(out, now)?;
        }
    }
}

/// Wall-clock instants for measurements (not experiment time).
pub fn wall_now() -> Instant {
    Instant::now()
}

/// Tells the launcher that this process's ports are up.
pub fn announce_ready(
    rt: &Runtime,
) -> Result<Pub<aware_interfaces::messages::ReadyMsg>, RuntimeError> {
    let ready = rt.publisher(aware_interfaces::services::LAUNCH_READY)?;
    let mut msg = aware_interfaces::messages::ReadyMsg {
        pid: std::process::id(),
        ..Default::default()
    };
    msg.name = iceoryx2_bb_container::string::StaticString::from_str_truncated(rt.name())
        .unwrap_or_default();
    ready.send(msg)?;
    Ok(ready)
}

/// Counts and reports messages that could not be used, by source.
#[derive(Debug, Default)]
pub struct Rejects {
    pub count: u64,
}

impl Rejects {
    /// Logs one rejected message from `source` (the first few loudly, then every 100th).
    pub fn reject(&mut self, source: &str, why: &dyn std::fmt::Display) {
        self.count += 1;
        if self.count <= 10 || self.count.is_multiple_of(100) {
            tracing::warn!(source, rejected = self.count, "dropped a message: {why}");
        }
    }
}

/// The authoritative stream as a consumer sees it: each episode's task, then its events in
/// order. A process restarted during a session receives the recent past of the stream when it
/// connects (see [`history_of`]); what was published before it joined comes as items marked
/// [`StreamItem::past`], to catch up on without answering. Events of an episode whose task it
/// never saw are skipped until the next episode; gaps in the sequence numbers and messages
/// that do not decode are counted and logged; an event that comes again is dropped.
#[derive(Debug, Default)]
pub struct EpisodeStream {
    /// When (experiment time) this process joined: events stamped before are the past.
    joined_ns: u64,
    /// Past items were handed out since the last [`EpisodeStream::rejoined`].
    caught_up: bool,
    /// Events whose task has not come yet, and every event after them (in order): a late
    /// joiner's histories of the two services may arrive in either order, and behind a
    /// bridge an episode's task and its first events may cross apart, so they wait for it.
    order: TaskOrder,
    /// The most recent tasks (an episode's last events may arrive after the next task).
    tasks: RecentTasks,
    next_seq: Option<u64>,
    /// Events missing from the sequence.
    pub gaps: u64,
    /// Events skipped because their task never came (the process joined during an episode).
    pub skipped: u64,
    /// Events that came again (a bridge that reconnected hands over the running episode):
    /// dropped, the stream goes on.
    pub duplicates: u64,
    pub rejects: Rejects,
}

/// The tasks a stream keeps: the most recent few, by participant and episode.
#[derive(Debug, Default)]
struct RecentTasks(std::collections::VecDeque<(u32, u32, aware_core::task::TaskGraph)>);

impl RecentTasks {
    fn get(&self, participant: u32, episode: u32) -> Option<&aware_core::task::TaskGraph> {
        self.0
            .iter()
            .find(|(p, k, _)| (*p, *k) == (participant, episode))
            .map(|(_, _, t)| t)
    }
}

impl KnownTasks for RecentTasks {
    fn has(&self, participant: u32, episode: u32) -> bool {
        self.get(participant, episode).is_some()
    }

    fn has_later(&self, participant: u32, episode: u32) -> bool {
        self.0
            .iter()
            .any(|(p, k, _)| (*p, *k) > (participant, episode))
    }
}

/// One event of the stream, with its episode's task.
#[derive(Debug)]
pub struct StreamItem<'a> {
    pub participant: u32,
    pub episode: u32,
    pub seq: u64,
    pub t_ns: u64,
    pub event: aware_core::rules::Event,
    pub task: &'a aware_core::task::TaskGraph,
    /// Published before this process joined (a restarted process catching up): update what it
    /// knows, answer nothing.
    pub past: bool,
}

impl<'a> StreamItem<'a> {
    /// Event `seq` of episode `episode` of `participant`, at `t_ns`, of `task`.
    pub fn new(
        (participant, episode): (u32, u32),
        task: &'a aware_core::task::TaskGraph,
        seq: u64,
        t_ns: u64,
        event: aware_core::rules::Event,
    ) -> StreamItem<'a> {
        StreamItem {
            participant,
            episode,
            seq,
            t_ns,
            event,
            task,
            past: false,
        }
    }
}

impl EpisodeStream {
    /// The stream of a process that joins at experiment time `t_ns` (its start): events
    /// stamped before it are the past.
    pub fn joining_at(t_ns: u64) -> EpisodeStream {
        EpisodeStream {
            joined_ns: t_ns,
            ..EpisodeStream::default()
        }
    }

    /// Whether the last feeds caught up on the past (once: the call resets it), so that an
    /// agent can take up its part from where the stream stands.
    pub fn rejoined(&mut self) -> bool {
        std::mem::take(&mut self.caught_up)
    }

    /// Reads what has arrived on the two services and hands each event to `f`, in order, and
    /// says how many it handed; the first error of `f` ends the feed and is returned.
    ///
    /// The publisher sends each task before its events, so once an event is read, its task is
    /// there to read: events are read first, then tasks. Behind a bridge the two may cross:
    /// an event whose task has not come waits for it (and every event after it, in order)
    /// until a later episode's task has come. Then its own never will: it is one of an
    /// episode this process joined late (it was restarted during it), skipped and counted in
    /// [`EpisodeStream::skipped`], and the stream goes on with the next episode.
    pub fn feed(
        &mut self,
        graphs: &Sub<aware_interfaces::messages::TaskGraphMsg>,
        events: &Sub<aware_interfaces::messages::TaskEventMsg>,
        mut f: impl FnMut(StreamItem<'_>) -> Result<(), RuntimeError>,
    ) -> Result<usize, RuntimeError> {
        let mut arrived = Vec::new();
        events.drain(|e| arrived.push(*e))?;
        let mut tasks = Vec::new();
        graphs.drain(|g| tasks.push(g.clone()))?;
        let mut fed = 0;
        self.take(graphs.service(), tasks, events.service(), arrived, |item| {
            fed += 1;
            f(item)
        })?;
        Ok(fed)
    }

    /// [`EpisodeStream::feed`] on what was read: `tasks` from service `graphs`, then `arrived`
    /// from service `events`.
    fn take(
        &mut self,
        graphs: &str,
        tasks: Vec<aware_interfaces::messages::TaskGraphMsg>,
        events: &str,
        arrived: Vec<aware_interfaces::messages::TaskEventMsg>,
        mut f: impl FnMut(StreamItem<'_>) -> Result<(), RuntimeError>,
    ) -> Result<(), RuntimeError> {
        for g in tasks {
            match g.to_task() {
                Ok(t) => self.tasks.0.push_back((g.participant, g.episode, t)),
                Err(e) => self.rejects.reject(graphs, &e),
            }
        }
        // In order; one whose task has not come waits with every one after it, and is let go
        // without it once a later episode's task has come.
        self.order.push(arrived);
        while let Some(e) = self.order.next_ready(&self.tasks) {
            if self.next_seq.is_some_and(|next| e.seq < next) {
                self.duplicates += 1;
                continue;
            }
            let Some(task) = self.tasks.get(e.participant, e.episode) else {
                // The older past of a restarted process: nothing to catch up on.
                if e.t_ns < self.joined_ns {
                    self.next_seq = Some(e.seq + 1);
                    continue;
                }
                if self.skipped == 0 {
                    tracing::warn!(
                        seq = e.seq,
                        participant = e.participant,
                        episode = e.episode,
                        "joined during an episode whose task it never saw: its events are skipped"
                    );
                }
                self.skipped += 1;
                self.next_seq = Some(e.seq + 1);
                continue;
            };
            if let Some(expected) = self.next_seq
                && e.seq != expected
            {
                self.gaps += e.seq.saturating_sub(expected);
                tracing::warn!(expected, got = e.seq, "gap in the event stream");
            }
            self.next_seq = Some(e.seq + 1);
            let past = e.t_ns < self.joined_ns;
            self.caught_up |= past;
            match e.to_event() {
                Ok(event) => f(StreamItem {
                    participant: e.participant,
                    episode: e.episode,
                    seq: e.seq,
                    t_ns: e.t_ns,
                    event,
                    task,
                    past,
                })?,
                Err(err) => self.rejects.reject(events, &err),
            }
        }
        // Keep a few recent tasks (an episode's last events may come after the next task).
        while self.tasks.0.len() > 4 {
            self.tasks.0.pop_front();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A message of these tests alone, on two topics of their own.
    #[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
    #[type_name("aware.test.Probe.v1")]
    #[repr(C)]
    struct Probe {
        seq: u64,
    }

    const A: Topic<Probe> = Topic::new("aware/test/a");
    const B: Topic<Probe> = Topic::new("aware/test/b");

    #[test]
    fn a_process_lives_while_it_runs_and_not_once_it_is_reaped_or_a_zombie() {
        assert!(process_lives(std::process::id()));
        assert!(!process_lives(0));
        let mut child = std::process::Command::new("sleep")
            .arg("30")
            .spawn()
            .unwrap();
        let pid = child.id();
        assert!(process_lives(pid));
        child.kill().unwrap();
        // Killed, not yet reaped: a zombie, gone for the cleanup.
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        while process_lives(pid) && std::time::Instant::now() < deadline {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert!(
            !process_lives(pid),
            "a killed child is a zombie until reaped"
        );
        child.wait().unwrap();
        assert!(!process_lives(pid));
    }

    #[test]
    fn idle_work_waits_out_the_grace_and_is_done_once_a_wake_up_brings_nothing() {
        let mut done = 0;
        // Input came: the work waits for a quiet grace.
        assert_eq!(
            when_idle(true, true, || done += 1),
            Next::Wait(Some(IDLE_GRACE))
        );
        assert_eq!(done, 0);
        // The grace passed with nothing: now.
        assert_eq!(when_idle(false, true, || done += 1), Next::Wait(None));
        assert_eq!(done, 1);
        // Nothing left: wait for input, whatever came.
        assert_eq!(when_idle(true, false, || done += 1), Next::Wait(None));
        assert_eq!(when_idle(false, false, || done += 1), Next::Wait(None));
        assert_eq!(done, 1);
    }

    /// A domain of this test alone, removed when dropped.
    struct Domain(String);

    impl Domain {
        fn new(test: &str) -> Domain {
            Domain(format!("rt{}{test}", std::process::id()))
        }
    }

    impl Drop for Domain {
        fn drop(&mut self) {
            remove_domain(&self.0);
        }
    }

    /// The episodes whose tasks come in one read, and the events (sequence number, episode).
    type Batch<'a> = (&'a [u32], &'a [(u64, u32)]);

    /// A stream fed `batches` in turn, each the episodes whose tasks come (participant 0) and
    /// the events (sequence number, episode; all previews) that come with them; and what it
    /// handed out, as (episode, sequence number).
    fn fed(batches: &[Batch<'_>]) -> (EpisodeStream, Vec<(u32, u64)>) {
        use aware_core::rules::Event;
        use aware_interfaces::messages::{TaskEventMsg, TaskGraphMsg};
        let task = aware_core::task::TaskGraph::single_press();
        let mut stream = EpisodeStream::default();
        let mut seen = Vec::new();
        for (tasks, events) in batches {
            let tasks = tasks
                .iter()
                .map(|&k| TaskGraphMsg::from_task(0, k, &task).unwrap())
                .collect();
            let events = events
                .iter()
                .map(|&(seq, k)| TaskEventMsg::from_event(seq, seq, 0, k, &Event::PreviewStart))
                .collect();
            stream
                .take("g", tasks, "e", events, |item| {
                    seen.push((item.episode, item.seq));
                    Ok(())
                })
                .unwrap();
        }
        (stream, seen)
    }

    #[test]
    fn a_late_joiner_skips_to_the_next_episode_and_counts_what_it_skipped() {
        let (stream, seen) = fed(&[
            // Joined during episode 3: its events never get their task, and hold nothing up.
            (&[], &[(10, 3), (11, 3)]),
            (&[4], &[(12, 3), (13, 4)]),
            // An episode's last events after the next task are still its own.
            (&[5], &[(14, 4), (15, 5)]),
        ]);
        assert_eq!(seen, vec![(4, 13), (4, 14), (5, 15)]);
        assert_eq!((stream.skipped, stream.gaps), (3, 0));
    }

    #[test]
    fn an_episode_whose_task_crosses_its_first_events_behind_a_bridge_is_kept_whole() {
        let (stream, seen) = fed(&[
            (&[0], &[(0, 0), (1, 0)]),
            // Episode 1's first events before its task: they wait, and so does what follows.
            (&[], &[(2, 1), (3, 1)]),
            (&[1], &[(4, 1)]),
        ]);
        assert_eq!(seen, vec![(0, 0), (0, 1), (1, 2), (1, 3), (1, 4)]);
        assert_eq!((stream.skipped, stream.gaps), (0, 0));
    }

    #[test]
    fn an_event_that_comes_again_is_dropped_and_a_gap_before_it_counted_once() {
        use aware_core::rules::Event;
        use aware_interfaces::messages::{TaskEventMsg, TaskGraphMsg};
        let task = aware_core::task::TaskGraph::single_press();
        let event = |seq| TaskEventMsg::from_event(seq, seq, 0, 0, &Event::PreviewStart);
        let mut stream = EpisodeStream::default();
        let mut seen = Vec::new();
        let graph = TaskGraphMsg::from_task(0, 0, &task).unwrap();
        // A reconnected bridge hands the running episode over again: 1 and 2 come twice,
        // then the one it had missed (3 was lost), then the live stream.
        let batches = [
            vec![event(1), event(2)],
            vec![event(1), event(2), event(4)],
            vec![event(4), event(5)],
        ];
        for (i, events) in batches.into_iter().enumerate() {
            let tasks = if i == 0 { vec![graph.clone()] } else { vec![] };
            stream
                .take("g", tasks, "e", events, |item| {
                    seen.push(item.seq);
                    Ok(())
                })
                .unwrap();
        }
        assert_eq!(seen, [1, 2, 4, 5]);
        assert_eq!((stream.duplicates, stream.gaps), (3, 1));
    }

    #[test]
    fn a_restarted_subscriber_gets_the_running_episode_as_the_past_and_then_the_live_stream()
    -> Result<(), RuntimeError> {
        use aware_core::rules::Event;
        use aware_interfaces::messages::{TaskEventMsg, TaskGraphMsg};
        use aware_interfaces::services::{TASK_EVENTS, TASK_GRAPH};
        let d = Domain::new("history");
        let task = aware_core::task::TaskGraph::single_press();
        let rt = Runtime::new("t", &d.0)?;
        let graphs_out = rt.publisher(TASK_GRAPH)?;
        let events_out = rt.publisher(TASK_EVENTS)?;
        let event = |seq, t_ns, k, e: &Event| TaskEventMsg::from_event(seq, t_ns, 0, k, e);
        // Episodes 0 and 1 ran before the process (re)joined at t = 100.
        for k in 0..2u32 {
            graphs_out.send(TaskGraphMsg::from_task(0, k, &task).unwrap())?;
            let at = u64::from(k) * 40;
            events_out.send(event(u64::from(k) * 2, at, k, &Event::PreviewStart))?;
            events_out.send(event(u64::from(k) * 2 + 1, at + 10, k, &Event::PreviewEnd))?;
        }
        let graphs = rt.subscriber(TASK_GRAPH)?;
        let events = rt.subscriber(TASK_EVENTS)?;
        let mut stream = EpisodeStream::joining_at(100);
        let mut seen = Vec::new();
        let mut feed = |stream: &mut EpisodeStream| {
            stream
                .feed(&graphs, &events, |item| {
                    seen.push((item.episode, item.seq, item.past));
                    Ok(())
                })
                .unwrap();
        };
        // Nothing until the publisher welcomes the new subscriber (the task server does on
        // every ready message), then the history, marked as the past. The two histories may
        // come in either order (a live event delivers the events' first): events wait for
        // their tasks.
        feed(&mut stream);
        assert!(!stream.rejoined());
        events_out.welcome()?;
        feed(&mut stream);
        assert!(!stream.rejoined(), "no task yet");
        graphs_out.welcome()?;
        feed(&mut stream);
        assert!(stream.rejoined(), "caught up on the past");
        assert!(!stream.rejoined(), "said once");
        events_out.send(event(
            4,
            120,
            1,
            &Event::HumanPress {
                colour: aware_core::task::Colour::Red,
            },
        ))?;
        feed(&mut stream);
        assert!(!stream.rejoined());
        assert_eq!(
            seen,
            vec![
                (0, 0, true),
                (0, 1, true),
                (1, 2, true),
                (1, 3, true),
                (1, 4, false)
            ]
        );
        Ok(())
    }

    /// Not a test of its own: the process `a_crashed_process_is_cleaned_by_the_next_to_join`
    /// starts, which joins the domain it is given, publishes and waits to be killed.
    #[test]
    fn joins_and_waits_to_be_killed() -> Result<(), RuntimeError> {
        let Ok(domain) = std::env::var("AWARE_TEST_JOIN") else {
            return Ok(());
        };
        let rt = Runtime::new("doomed", &domain)?;
        let _out = rt.publisher(A)?;
        let _sub = rt.subscriber(B)?;
        println!("joined");
        std::thread::sleep(Duration::from_secs(60));
        Ok(())
    }

    /// Runs a process that joins `domain` and publishes; calls `while_alive` while it runs,
    /// then kills and reaps it. Returns what `while_alive` returned and the dead pid.
    fn crashed_member<R>(domain: &str, while_alive: impl FnOnce() -> R) -> (R, u32) {
        use std::io::BufRead;
        let mut child = std::process::Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "tests::joins_and_waits_to_be_killed",
                "--nocapture",
            ])
            .env("AWARE_TEST_JOIN", domain)
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let mut line = String::new();
        let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
        while !line.contains("joined") {
            line.clear();
            if out.read_line(&mut line).unwrap() == 0 {
                break;
            }
        }
        let r = while_alive();
        let pid = child.id();
        child.kill().unwrap();
        child.wait().unwrap();
        (r, pid)
    }

    #[test]
    fn a_crashed_process_is_cleaned_by_the_next_to_join_and_a_live_one_is_not()
    -> Result<(), RuntimeError> {
        let d = Domain::new("crash");
        let config = domain_config(&d.0)?;
        // Alive: its node is kept by anyone joining.
        let ((kept, alive), _) = crashed_member(&d.0, || (clean_stale(&config), live_nodes(&d.0)));
        assert_eq!((kept, alive), (0, 1));
        // Killed: iceoryx2's own cleanups are off, so a node made and dropped outside the
        // runtime leaves it, and it stays until a process joins ...
        assert_eq!(live_nodes(&d.0), 0);
        let listed = || {
            let mut nodes = 0;
            let _ = Node::<ipc::Service>::list(&config, |_| {
                nodes += 1;
                CallbackProgression::Continue
            });
            nodes
        };
        drop(NodeBuilder::new().config(&config).create::<ipc::Service>());
        assert_eq!(listed(), 1, "iceoryx2 cleaned the dead node by itself");
        let rt = Runtime::new("next", &d.0)?;
        // ... and the one who joined removed it: only the newcomer is left.
        assert_eq!(clean_stale(&config), 0);
        assert_eq!(live_nodes(&d.0), 1);
        assert_eq!(listed(), 1, "the dead node is still listed");
        // Its services are usable by the newcomer.
        let _out = rt.publisher(B)?;
        let _sub = rt.subscriber(A)?;
        Ok(())
    }

    #[test]
    fn processes_joining_side_by_side_each_clean_their_crashed_node() -> Result<(), RuntimeError> {
        // iceoryx2 lets one thread of a process remove stale resources at a time; the others'
        // tries fail at once. Joiners in four domains at the same moment must each still
        // clean the node a crash left in theirs (a joiner once skipped it under CI's load).
        let domains: Vec<Domain> = (0..4).map(|i| Domain::new(&format!("side{i}"))).collect();
        for d in &domains {
            crashed_member(&d.0, || ());
            assert_eq!(live_nodes(&d.0), 0);
        }
        let start = std::sync::Barrier::new(domains.len());
        std::thread::scope(|s| {
            let joined: Vec<_> = domains
                .iter()
                .map(|d| {
                    let start = &start;
                    s.spawn(move || {
                        start.wait();
                        let rt = Runtime::new("next", &d.0)?;
                        let config = domain_config(&d.0)?;
                        // Nothing left to clean: the joiner did it.
                        Ok::<_, RuntimeError>((clean_stale(&config), live_nodes(&d.0), rt))
                    })
                })
                .collect();
            for j in joined {
                let (left, alive, _rt) = j.join().expect("a joiner panicked")?;
                assert_eq!((left, alive), (0, 1));
            }
            Ok(())
        })
    }

    #[test]
    fn a_domain_whose_launcher_lives_is_not_abandoned_whatever_its_nodes() {
        let d = Domain::new("held");
        let ((), dead) = crashed_member(&d.0, || ());
        assert_eq!(live_nodes(&d.0), 0);
        assert!(
            !domain_files(&d.0).is_empty(),
            "the killed process left nothing"
        );
        // No launcher: what the crash left is abandoned.
        assert!(abandoned_domains(Duration::ZERO).contains(&d.0));
        // A launcher that lives holds it; one that is gone does not.
        let lock = launcher_lock_path(&d.0).unwrap();
        std::fs::write(&lock, std::process::id().to_string()).unwrap();
        assert!(!abandoned_domains(Duration::ZERO).contains(&d.0));
        std::fs::write(&lock, dead.to_string()).unwrap();
        assert!(abandoned_domains(Duration::ZERO).contains(&d.0));
        // A lock not yet written is a launcher taking the domain.
        std::fs::write(&lock, "").unwrap();
        assert!(!abandoned_domains(Duration::ZERO).contains(&d.0));
    }

    #[test]
    fn removing_a_crashed_domain_leaves_no_folder_of_its_nodes() {
        let d = Domain::new("folders");
        let ((), _) = crashed_member(&d.0, || ());
        // The killed process's node records, each in a folder of its node.
        let folders: Vec<std::path::PathBuf> = domain_files(&d.0)
            .iter()
            .filter_map(|f| f.parent())
            .filter(|dir| {
                dir.parent()
                    .and_then(|p| p.file_name())
                    .is_some_and(|n| n == "nodes")
            })
            .map(std::path::Path::to_path_buf)
            .collect();
        assert!(!folders.is_empty(), "{:?}", domain_files(&d.0));
        assert!(remove_domain(&d.0) > 0);
        assert!(domain_files(&d.0).is_empty());
        for dir in folders {
            assert!(!dir.exists(), "{} is left", dir.display());
        }
    }

    #[test]
    fn an_empty_node_folder_goes_once_it_is_old_and_a_young_or_full_one_stays() {
        let config = iceoryx2::config::Config::default();
        let nodes = std::path::PathBuf::from(config.global.node_dir().to_string());
        std::fs::create_dir_all(&nodes).unwrap();
        let id = std::process::id();
        let (old, young, full) = (
            nodes.join(format!("9{id}001")),
            nodes.join(format!("9{id}002")),
            nodes.join(format!("9{id}003")),
        );
        for dir in [&old, &young, &full] {
            std::fs::create_dir_all(dir).unwrap();
        }
        std::fs::write(full.join("record"), b"x").unwrap();
        let ago = std::time::SystemTime::now() - Duration::from_secs(3600);
        for dir in [&old, &full] {
            std::fs::File::open(dir).unwrap().set_modified(ago).unwrap();
        }
        remove_empty_node_folders(Duration::from_secs(60));
        let (o, y, f) = (old.exists(), young.exists(), full.exists());
        let _ = std::fs::remove_dir_all(&young);
        let _ = std::fs::remove_dir_all(&full);
        assert!(!o, "the old empty folder is left");
        assert!(y, "the young one went");
        assert!(f, "the one with a record went");
    }

    #[test]
    fn no_file_of_a_domain_is_open_to_other_users() -> Result<(), RuntimeError> {
        use std::os::unix::fs::PermissionsExt;
        let d = Domain::new("perm");
        let rt = Runtime::new("t", &d.0)?;
        let _out = rt.publisher(A)?;
        let _sub = rt.subscriber(A)?;
        let files = domain_files(&d.0);
        assert!(files.len() > 3, "{files:?}");
        for f in files {
            let mode = std::fs::metadata(&f).unwrap().permissions().mode();
            assert_eq!(mode & 0o077, 0, "{} is {mode:o}", f.display());
        }
        Ok(())
    }

    fn probe(seq: u64) -> Probe {
        Probe { seq }
    }

    #[test]
    fn publish_wakes_nobody_and_flush_wakes_once_for_the_batch() -> Result<(), RuntimeError> {
        let d = Domain::new("flush");
        {
            let rt = Runtime::new("t", &d.0)?;
            let out = rt.publisher(A)?;
            let sub = rt.subscriber(A)?;
            let notifications = |s: &Sub<Probe>| s.listener().try_wait(|_| {}).unwrap_or(0);
            for seq in 0..3 {
                out.publish(probe(seq))?;
            }
            assert_eq!(notifications(&sub), 0, "publish alone must not notify");
            out.flush()?;
            assert_eq!(notifications(&sub), 1, "one notification for three samples");
            out.flush()?;
            assert_eq!(
                notifications(&sub),
                0,
                "nothing published since: no notification"
            );
            let mut seen = Vec::new();
            sub.drain(|m| seen.push(m.seq))?;
            assert_eq!(seen, vec![0, 1, 2]);
            out.send(probe(3))?;
            assert_eq!(notifications(&sub), 1, "send notifies at once");
        }
        Ok(())
    }

    /// The loop consumes the notification of each listener that woke it, and only those: an
    /// input that arrives while the step runs wakes the next wait, none is lost, and the loop
    /// never spins on a notification it left behind.
    #[test]
    fn run_loop_consumes_what_woke_it_and_loses_nothing() -> Result<(), RuntimeError> {
        let d = Domain::new("loop");
        {
            let rt = Runtime::new("t", &d.0)?;
            let a_out = rt.publisher(A)?;
            let b_out = rt.publisher(B)?;
            let a = rt.subscriber(A)?;
            let b = rt.subscriber(B)?;
            let mut steps = 0;
            let mut got = Vec::new();
            let exit = run_loop(&[a.listener(), b.listener()], || {
                steps += 1;
                let before = got.len();
                a.drain(|m| got.push(("a", m.seq)))?;
                b.drain(|m| got.push(("b", m.seq)))?;
                match steps {
                    // The first step: feed the first input.
                    1 => a_out.send(probe(1))?,
                    // Woken by it: feed the other one.
                    2 => b_out.send(probe(2))?,
                    _ => {}
                }
                assert!(
                    steps == 1 || got.len() > before,
                    "step {steps} woke with nothing to read (a notification left behind, or a timeout)"
                );
                Ok(if got.len() >= 2 {
                    Next::Stop
                } else {
                    Next::Wait(Some(Duration::from_secs(10)))
                })
            })?;
            assert_eq!(exit, Exit::Done);
            assert_eq!(got, vec![("a", 1), ("b", 2)]);
            assert_eq!(steps, 3);
        }
        Ok(())
    }

    /// A subscriber of a declared service takes the samples of the declared node only; the
    /// others are counted, and one published after the subscriber came is judged too.
    #[test]
    fn a_subscriber_takes_samples_only_from_the_declared_publishers()
    -> Result<(), Box<dyn std::error::Error>> {
        let d = Domain::new("admit");
        let mut admission = Admission::default();
        admission.admit(A.name(), "board");
        let reader = Runtime::new("reader", &d.0)?.with_admission(admission);
        let sub = reader.subscriber(A)?;
        let open = reader.subscriber(B)?;
        let board = Runtime::new("board", &d.0)?;
        let intruder = Runtime::new("intruder", &d.0)?;
        let (from_board, from_intruder) = (board.publisher(A)?, intruder.publisher(A)?);
        let on_b = intruder.publisher(B)?;
        for seq in 0..3 {
            from_board.send(Probe { seq })?;
            from_intruder.send(Probe { seq: 100 + seq })?;
            on_b.send(Probe { seq: 200 + seq })?;
        }
        let mut got = Vec::new();
        assert_eq!(sub.drain(|p| got.push(p.seq))?, 3);
        assert_eq!(got, vec![0, 1, 2]);
        assert_eq!(sub.foreign(), 3);
        // A service the graph does not declare admits anyone.
        assert_eq!(open.drain(|_| {})?, 3);
        assert_eq!(open.foreign(), 0);
        // A second foreign publisher that came later.
        let late = Runtime::new("late", &d.0)?;
        let from_late = late.publisher(A)?;
        from_late.send(Probe { seq: 300 })?;
        from_board.send(Probe { seq: 3 })?;
        got.clear();
        assert_eq!(sub.drain(|p| got.push(p.seq))?, 1);
        assert_eq!(got, vec![3]);
        assert_eq!(sub.foreign(), 4);
        Ok(())
    }
}
