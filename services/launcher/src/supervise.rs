//! Running a plan: [`start`] the processes in order (each once the services it needs exist),
//! [`Graph::wait_ready`] until every built-in says its ports are up, [`Graph::begin_session`],
//! [`Graph::run`] while supervising (restarts with backoff, a required process that cannot be
//! kept alive fails the graph) and watching through an [`Observer`] until the session ends,
//! then [`Graph::stop`] in reverse start order (SIGINT, SIGTERM, SIGKILL; whoever must see
//! everything last) and [`Graph::close`] the domain.
//!
//! Each child has a thread that blocks in `wait()` and wakes the launcher's loop through a
//! control message of its own, so that the loop sleeps in the kernel like every process.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering::SeqCst};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use aware_interfaces::messages::{ControlKind, ControlMsg, ReadyMsg};
use aware_interfaces::services::{LAUNCH_CONTROL, LAUNCH_READY};
use aware_runtime::{Exit, Next, PortListener, Pub, Runtime, RuntimeError, Sub, run_loop};

use crate::plan::{Plan, ProcessPlan, Restart};
use crate::spawn::{Notice, Place, STOP_SIGNALS, signal_group, spawn};
use crate::{Console, LaunchError};

/// The launcher's node name in its domain.
const LAUNCHER_NODE: &str = "launcher";
/// The node that wakes the launcher's loop when a child ends.
const WAKE_NODE: &str = "launcher-wake";
/// The launcher's nodes, and what they publish (see [`Plan::admission`]).
pub const NODES: [&str; 2] = [LAUNCHER_NODE, WAKE_NODE];
pub const PUBLISHES: [&str; 1] = [LAUNCH_CONTROL.name()];

/// A domain taken by one launcher: an exclusive lock on a file of the domain, which holds the
/// launcher's pid. Looking for a live launcher node first and creating one after leaves a
/// window in which two launchers started together both find none; the lock has none. The lock
/// goes with the process, however it ends.
#[derive(Debug)]
pub struct DomainLock {
    _file: std::fs::File,
}

impl DomainLock {
    /// Takes `domain`, or says which launcher has it.
    pub fn take(domain: &str) -> Result<DomainLock, LaunchError> {
        use std::io::{Read, Write};
        use std::os::unix::fs::MetadataExt;
        let path = aware_runtime::launcher_lock_path(domain)?;
        let cleaning_since = Instant::now();
        let io = |what: &str| LaunchError::io(format!("{what} {}", path.display()));
        loop {
            let mut file = aware_runtime::open_lock(&path).map_err(io("cannot open"))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    let mut pid = String::new();
                    let _ = file.read_to_string(&mut pid);
                    let pid = pid.trim();
                    // A clean holds it for a moment (`remove_domain_unheld`): wait for it.
                    // Empty, it is being taken — by a clean that has yet to write "clean"
                    // (it makes the file, then locks, then writes), or by a launcher that
                    // has yet to write its pid: wait to see which.
                    let taking = pid == aware_runtime::CLEANING || pid.is_empty();
                    if taking && cleaning_since.elapsed() < CLEAN_WAIT {
                        std::thread::sleep(Duration::from_millis(5));
                        continue;
                    }
                    return Err(LaunchError::Failed(format!(
                        "domain {domain} is in use: its launcher runs as pid {}; stop it first, or pick another --domain",
                        if pid.is_empty() {
                            "(not yet written)"
                        } else {
                            pid
                        }
                    )));
                }
                Err(std::fs::TryLockError::Error(e)) => {
                    return Err(io("cannot lock")(e));
                }
            }
            // The launcher before may have removed the file (with its domain) after this one
            // opened it: a lock on a removed file is no lock; take the new one.
            let held = file.metadata().map_err(io("cannot read"))?;
            let now = std::fs::metadata(&path).ok();
            if now.is_none_or(|m| (m.dev(), m.ino()) != (held.dev(), held.ino())) {
                continue;
            }
            file.set_len(0).map_err(io("cannot write"))?;
            write!(file, "{}", std::process::id()).map_err(io("cannot write"))?;
            return Ok(DomainLock { _file: file });
        }
    }
}

/// The longest a launcher waits for a clean of its domain to finish.
/// The longest a launcher waits for a clean of its domain to finish.
const CLEAN_WAIT: Duration = Duration::from_secs(5);

/// The longest the launcher's loop sleeps without supervising: a child's end wakes it at once
/// through [`WakeSender`], but that wake-up makes a node in the domain, which can fail (and
/// did, rarely, on a loaded machine: the test of a process that cannot be kept alive waited
/// out its 30 s). A lost wake-up then costs this much, never the session; five wake-ups a
/// second cost the launcher nothing.
const SUPERVISE_EVERY: Duration = Duration::from_millis(200);

/// What the supervisor subscribes to.
pub const SUBSCRIBES: &[&str] = &[LAUNCH_READY.name(), LAUNCH_CONTROL.name()];

/// What watches the stream while the graph runs (the launcher's live output and checks). Its
/// methods take `&self`: the loop holds its listeners while it steps it, so it keeps what it
/// collects in a cell of its own.
pub trait Observer {
    /// The listeners of its subscribers: the loop wakes when they have data.
    fn listeners(&self) -> Vec<&PortListener>;
    /// Reads what has arrived.
    fn step(&self) -> Result<(), RuntimeError>;
    /// Whether everything that a session of `events` events causes has arrived.
    fn caught_up(&self, events: u64) -> bool;
    /// How far the session has come, for the watchdog: the episode it is in (from 1), the
    /// events seen, and the events of that episode (an episode that never ends, a person
    /// gathering while the arm never moves, is stuck although its stream goes on).
    fn progress(&self) -> (u64, u64, usize);
    /// The answering processes (filter, arbiter) that owe answers: each one's name, how long
    /// the oldest event after its latest answer has waited, and how many events wait.
    fn unanswered(&self) -> Vec<(String, Duration, u64)> {
        Vec::new()
    }
}

/// How long a filter or arbiter may leave the stream's events unanswered before the watchdog
/// takes it for hung (alive, but deaf: stopped, deadlocked) and kills it, so that its restart
/// policy brings it back (it answers within milliseconds; an adaptive filter's episode update
/// within a fraction of a second even in a debug build).
pub const ANSWER_TIMEOUT: Duration = Duration::from_secs(5);

/// The most events an episode may have before the watchdog calls it stuck (one has tens).
pub const EPISODE_EVENTS_MAX: usize = 1000;

/// How long the end of a session may wait for its last outputs (what has not come by then is
/// lost, and the launch fails: generous for a loaded machine).
const END_GRACE: Duration = Duration::from_secs(10);

/// Wakes the launcher's wait loop from a child's thread (through a notifier of its own).
#[derive(Clone)]
struct WakeSender {
    domain: String,
    /// Set once the launcher stops the graph: it waits on the channel then, and a late node
    /// would outlive the domain's cleanup.
    closing: Arc<AtomicBool>,
    /// Wake-ups under way (each makes a short-lived node in the domain).
    in_flight: Arc<AtomicUsize>,
}

impl WakeSender {
    fn new(domain: &str) -> WakeSender {
        WakeSender {
            domain: domain.to_string(),
            closing: Default::default(),
            in_flight: Default::default(),
        }
    }

    /// No more wake-ups: the graph is being stopped. Returns once none is under way.
    fn close(&self) {
        self.closing.store(true, SeqCst);
        let deadline = Instant::now() + Duration::from_secs(2);
        while self.in_flight.load(SeqCst) > 0 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn wake(&self) {
        self.in_flight.fetch_add(1, SeqCst);
        if !self.closing.load(SeqCst) && !wakes_lost() {
            let sent = Runtime::new(WAKE_NODE, &self.domain).and_then(|rt| {
                rt.publisher(LAUNCH_CONTROL)?.send(ControlMsg {
                    kind: ControlMsg::CHILD_EXITED,
                    events: 0,
                })
            });
            if let Err(e) = sent {
                tracing::debug!(error = %e, "a wake-up was lost; the next supervision finds the exit");
            }
        }
        self.in_flight.fetch_sub(1, SeqCst);
    }
}

/// Every wake-up is lost (for the test that the loop supervises without them).
#[cfg(test)]
pub static LOSE_WAKES: AtomicBool = AtomicBool::new(false);

/// Whether wake-ups are lost on purpose: never, but in that test.
fn wakes_lost() -> bool {
    #[cfg(test)]
    return LOSE_WAKES.load(SeqCst);
    #[cfg(not(test))]
    false
}

/// A started process.
#[derive(Debug)]
struct Child {
    plan: ProcessPlan,
    pid: Option<u32>,
    restarts: u32,
    restart_at: Option<Instant>,
    alive: bool,
    /// How it ended: its exit code.
    code: Option<i32>,
    /// When it was (re)started.
    since: Instant,
    /// The watchdog killed it: it stopped answering.
    silenced: bool,
}

/// A running graph: the launcher's ports in its domain, and the supervision of its children.
pub struct Graph<'a> {
    ports: LauncherPorts,
    sup: Supervisor<'a>,
    /// Held until the domain's files are gone.
    _lock: DomainLock,
}

/// The launcher's own ports.
struct LauncherPorts {
    rt: Runtime,
    ready: Sub<ReadyMsg>,
    control_in: Sub<ControlMsg>,
    control_out: Pub<ControlMsg>,
}

/// The children and what the launcher knows of them.
struct Supervisor<'a> {
    plan: &'a Plan,
    console: &'a dyn Console,
    origin_ns: u64,
    notices: mpsc::Receiver<Notice>,
    tx: mpsc::Sender<Notice>,
    wake: WakeSender,
    /// Who may publish on the graph's services, as every child is told.
    publishers: String,
    children: Vec<Child>,
    ready_names: Vec<String>,
    started: Instant,
    session_end: Option<(Instant, u64)>,
    failure: Option<String>,
    stopped: bool,
}

impl std::fmt::Debug for Graph<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Graph")
            .field("domain", &self.sup.plan.domain)
            .field("children", &self.sup.children)
            .finish()
    }
}

/// Removes what crashed or killed graphs left behind (domains whose nodes are all dead), but
/// `keep`'s.
pub fn clean_abandoned(keep: &str) {
    for d in aware_runtime::abandoned_domains(Duration::from_secs(30)) {
        if d != keep
            && let Ok(removed) = aware_runtime::remove_domain_unheld(&d)
        {
            tracing::info!(domain = d, removed, "cleaned an abandoned domain");
        }
    }
    let folders = aware_runtime::remove_empty_node_folders(Duration::from_secs(60));
    if folders > 0 {
        tracing::info!(folders, "removed empty folders of killed nodes");
    }
}

/// Starts the processes of `plan` in order, each after the services it needs exist (waiting
/// at most `ready_timeout` for each). A process that dies or cannot start meanwhile fails the
/// graph ([`Graph::failure`]); what started runs on until [`Graph::stop`].
pub fn start<'a>(
    plan: &'a Plan,
    console: &'a dyn Console,
    ready_timeout: Duration,
) -> Result<Graph<'a>, LaunchError> {
    let config = aware_runtime::domain_config(&plan.domain)?;
    let cleaned = aware_runtime::clean_stale(&config);
    if cleaned > 0 {
        console.notice(&format!(
            "removed the stale resources of {cleaned} dead nodes in domain {}",
            plan.domain
        ));
    }
    // Two graphs in one domain cross-talk, and the first to stop would remove the other's
    // files. (Others, such as `aware record` joining a graph's domain, are welcome.)
    let lock = DomainLock::take(&plan.domain)?;
    let admission = plan.admission();
    let rt = Runtime::new(LAUNCHER_NODE, &plan.domain)?.with_admission(admission.clone());
    let (tx, notices) = mpsc::channel();
    let ports = LauncherPorts {
        ready: rt.subscriber(LAUNCH_READY)?,
        control_in: rt.subscriber(LAUNCH_CONTROL)?,
        control_out: rt.publisher(LAUNCH_CONTROL)?,
        rt,
    };
    let mut sup = Supervisor {
        plan,
        console,
        origin_ns: aware_runtime::monotonic_ns(),
        notices,
        tx,
        wake: WakeSender::new(&plan.domain),
        publishers: admission.render(),
        children: Vec::new(),
        ready_names: Vec::new(),
        started: Instant::now(),
        session_end: None,
        failure: None,
        stopped: false,
    };
    // For a tool that joins later (`aware record --domain`): the clock and the experiment.
    let facts = aware_runtime::GraphFacts {
        launcher_pid: std::process::id(),
        origin_ns: sup.origin_ns,
        speed: plan.speed,
        experiment: serde_json::to_value(plan.experiment()).ok(),
    };
    if let Err(e) = aware_runtime::write_graph_facts(&plan.domain, &facts) {
        console.notice(&format!(
            "{e}; `aware record --domain` will not know the speed"
        ));
    }
    console.progress(&format!(
        "domain {}: starting {} processes",
        plan.domain,
        plan.processes.len()
    ));
    for p in &plan.processes {
        if let Err(why) = sup.await_needs(&ports.rt, p, ready_timeout) {
            sup.failure = Some(why);
            break;
        }
        match sup.spawn(p, false) {
            Ok(pid) => {
                console.progress(&format!("  started {:<12} pid {pid}", p.name));
                sup.children.push(Child::started(p.clone(), pid));
            }
            Err(e) => {
                sup.failure = Some(e);
                break;
            }
        }
    }
    Ok(Graph {
        ports,
        sup,
        _lock: lock,
    })
}

impl Child {
    fn started(plan: ProcessPlan, pid: u32) -> Child {
        Child {
            plan,
            pid: Some(pid),
            restarts: 0,
            restart_at: None,
            alive: true,
            code: None,
            since: Instant::now(),
            silenced: false,
        }
    }
}

impl Supervisor<'_> {
    /// Starts `p`; `rejoin` when it is a restart (it joins a running session).
    fn spawn(&self, p: &ProcessPlan, rejoin: bool) -> Result<u32, String> {
        let place = Place {
            domain: self.plan.domain.clone(),
            origin_ns: self.origin_ns,
            speed: self.plan.speed,
            rejoin,
            publishers: self.publishers.clone(),
        };
        let wake = self.wake.clone();
        spawn(p, &place, self.tx.clone(), move || wake.wake())
    }

    /// Waits until the services `p` needs exist, or says why not.
    fn await_needs(&self, rt: &Runtime, p: &ProcessPlan, timeout: Duration) -> Result<(), String> {
        let deadline = Instant::now() + timeout;
        while !p
            .needs
            .iter()
            .all(|s| aware_runtime::service_exists(rt.config(), s))
        {
            if let Ok(n) = self.notices.try_recv() {
                return Err(match n {
                    Notice::Exited {
                        name, code, signal, ..
                    } => format!(
                        "{name} exited (code {code:?}, signal {signal:?}) while the graph was starting"
                    ),
                    Notice::SpawnFailed { name, error } => format!("cannot start {name}: {error}"),
                });
            }
            if Instant::now() > deadline {
                return Err(format!(
                    "{}: the services it needs ({}) did not appear",
                    p.name,
                    p.needs.join(", ")
                ));
            }
            // Service creation has no notification to wait on; this is start-up, not the hot path.
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(())
    }

    /// Handles what the children's threads reported and the restarts that are due. A required
    /// process that cannot be kept alive fails the graph (and `false` is returned).
    fn supervise(&mut self) -> bool {
        while let Ok(n) = self.notices.try_recv() {
            let (name, detail) = match n {
                Notice::Exited {
                    name,
                    pid,
                    code,
                    signal,
                } => {
                    let done_ok = code == Some(0) && self.session_end.is_some();
                    if let Some(c) = self
                        .children
                        .iter_mut()
                        .find(|c| c.plan.name == name && c.pid == Some(pid))
                    {
                        c.alive = false;
                        c.pid = None;
                        c.code = code;
                        if done_ok {
                            continue;
                        }
                    }
                    let silenced = self
                        .children
                        .iter()
                        .any(|c| c.plan.name == name && c.silenced);
                    let detail = match (code, signal) {
                        _ if silenced => "killed: it stopped answering".into(),
                        (Some(c), _) => format!("exit code {c}"),
                        (_, Some(s)) => format!("signal {s}"),
                        _ => "unknown status".into(),
                    };
                    (name, detail)
                }
                Notice::SpawnFailed { name, error } => (name, error),
            };
            let Some(c) = self.children.iter_mut().find(|c| c.plan.name == name) else {
                continue;
            };
            match c.plan.restart {
                Restart::OnFailure {
                    max_restarts,
                    backoff_ms,
                } if c.restarts < max_restarts => {
                    let wait = backoff_ms.saturating_mul(1 << c.restarts.min(10));
                    self.console.notice(&format!(
                        "{name} died ({detail}); restarting in {wait} ms ({} of {max_restarts})",
                        c.restarts + 1
                    ));
                    tracing::warn!(process = name, detail, "restarting");
                    c.restarts += 1;
                    c.restart_at = Some(Instant::now() + Duration::from_millis(wait));
                }
                _ if c.plan.required => {
                    self.failure = Some(format!(
                        "required process {name} died ({detail}) and cannot be kept alive"
                    ));
                    return false;
                }
                _ => self.console.notice(&format!(
                    "{name} died ({detail}); it is not required, the graph goes on"
                )),
            }
        }
        let now = Instant::now();
        for i in 0..self.children.len() {
            if self.children[i].restart_at.is_some_and(|at| now >= at) {
                self.children[i].restart_at = None;
                match self.spawn(&self.children[i].plan, true) {
                    Ok(pid) => {
                        let c = &mut self.children[i];
                        c.pid = Some(pid);
                        c.alive = true;
                        c.since = Instant::now();
                        c.silenced = false;
                        self.console
                            .notice(&format!("restarted {} (pid {pid})", c.plan.name));
                    }
                    Err(e) => {
                        self.failure = Some(e);
                        return false;
                    }
                }
            }
        }
        true
    }

    /// Why the session is given up in episode `episode` after `events` events: no new event
    /// for `stall` (`quiet`), or too many events in one episode.
    fn stalled(&self, episode: u64, events: u64, quiet: Option<Duration>) -> String {
        let restarted: Vec<String> = self
            .children
            .iter()
            .filter(|c| c.restarts > 0)
            .map(|c| format!("{} ({}x)", c.plan.name, c.restarts))
            .collect();
        let why = match quiet {
            Some(stall) => format!(
                "no new event for {:.0} s (graph.stall_timeout_s = {} s of experiment time at speed {})",
                stall.as_secs_f64(),
                self.plan.stall_timeout_s,
                self.plan.speed,
            ),
            None => format!("{EPISODE_EVENTS_MAX} events in one episode without its end"),
        };
        format!(
            "the session stalled: {why}, in episode {episode} after {events} events{}",
            if restarted.is_empty() {
                String::new()
            } else {
                format!("; restarted during it: {}", restarted.join(", "))
            }
        )
    }

    /// Kills `name` if it has owed answers for longer than [`ANSWER_TIMEOUT`] (`waited`, for
    /// `events` events) since it was last (re)started: its death then goes the way of any
    /// death, to its restart policy.
    fn silence(&mut self, name: &str, waited: Duration, events: u64) {
        let Some(c) = self.children.iter_mut().find(|c| c.plan.name == name) else {
            return;
        };
        let Some(pid) = c.pid else {
            return;
        };
        if !c.alive || c.silenced || c.since.elapsed() < ANSWER_TIMEOUT {
            return;
        }
        c.silenced = true;
        self.console.notice(&format!(
            "{name} has not answered for {:.1} s ({} waiting): killing it",
            waited.as_secs_f64(),
            crate::counted(events, "event")
        ));
        tracing::warn!(process = name, "stopped answering; killed");
        signal_group(pid, libc::SIGKILL);
    }

    /// The loop's next wait: at most `left`, [`SUPERVISE_EVERY`] and until the next restart.
    fn wait_at_most(&self, left: Duration) -> Next {
        let restart = self.children.iter().filter_map(|c| c.restart_at).min();
        let restart = restart.map(|at| at.saturating_duration_since(Instant::now()));
        let wait = left.min(SUPERVISE_EVERY);
        Next::Wait(Some(restart.map_or(wait, |r| r.min(wait))))
    }

    /// Stops every child: see [`Graph::stop`].
    fn stop(&mut self) {
        if self.stopped {
            return;
        }
        self.stopped = true;
        self.wake.close();
        // Any exit notice marks its child dead, whichever child is being waited for.
        fn absorb(children: &mut [Child], n: Notice) {
            if let Notice::Exited {
                name, pid, code, ..
            } = n
                && let Some(c) = children
                    .iter_mut()
                    .find(|c| c.plan.name == name && c.pid == Some(pid))
            {
                c.alive = false;
                c.code = code;
            }
        }
        while let Ok(n) = self.notices.try_recv() {
            absorb(&mut self.children, n);
        }
        let mut order: Vec<usize> = (0..self.children.len()).rev().collect();
        order.sort_by_key(|&i| self.children[i].plan.stop_last);
        for i in order {
            let Some(pid) = self.children[i].pid else {
                continue;
            };
            for (sig, name) in STOP_SIGNALS {
                if !self.children[i].alive {
                    break;
                }
                signal_group(pid, sig);
                let deadline = Instant::now() + self.plan.stop_timeout;
                while self.children[i].alive {
                    match self
                        .notices
                        .recv_timeout(deadline.saturating_duration_since(Instant::now()))
                    {
                        Ok(n) => absorb(&mut self.children, n),
                        Err(_) => break,
                    }
                }
                tracing::debug!(
                    process = self.children[i].plan.name,
                    signal = name,
                    alive = self.children[i].alive,
                    "stop"
                );
                if !self.children[i].alive && sig != STOP_SIGNALS[0].0 {
                    self.console
                        .progress(&format!("  {} needed {name}", self.children[i].plan.name));
                }
            }
            self.children[i].pid = None;
        }
    }
}

impl Graph<'_> {
    /// The launcher's node in the graph's domain, for the observer's ports.
    pub fn runtime(&self) -> &Runtime {
        &self.ports.rt
    }

    /// The experiment clock's origin every process got.
    pub fn origin_ns(&self) -> u64 {
        self.sup.origin_ns
    }

    /// Since the graph started.
    pub fn elapsed(&self) -> Duration {
        self.sup.started.elapsed()
    }

    /// Why the graph failed, if it did.
    pub fn failure(&self) -> Option<&str> {
        self.sup.failure.as_deref()
    }

    /// The name and pid of every live child.
    pub fn pids(&self) -> Vec<(String, u32)> {
        self.sup
            .children
            .iter()
            .filter_map(|c| c.pid.map(|p| (c.plan.name.clone(), p)))
            .collect()
    }

    /// How each started process ended (its exit code, if it exited), once stopped.
    pub fn exit_codes(&self) -> Vec<(String, Option<i32>)> {
        self.sup
            .children
            .iter()
            .map(|c| (c.plan.name.clone(), c.code))
            .collect()
    }

    /// Starts `p` in the running graph (stopped with the rest, never restarted).
    pub fn add(&mut self, p: ProcessPlan) -> Result<u32, LaunchError> {
        let pid = self.sup.spawn(&p, false).map_err(LaunchError::Failed)?;
        let p = ProcessPlan {
            restart: Restart::Never,
            required: false,
            ..p
        };
        self.sup.children.push(Child::started(p, pid));
        Ok(pid)
    }

    /// Waits, supervising, until every built-in has announced that its ports are up (or the
    /// graph fails, or `timeout` passes: a failure too).
    pub fn wait_ready(&mut self, timeout: Duration) -> Result<Exit, LaunchError> {
        let (ports, sup) = (&self.ports, &mut self.sup);
        if sup.failure.is_some() {
            return Ok(Exit::Done);
        }
        let expected: Vec<String> = sup
            .plan
            .processes
            .iter()
            .filter(|p| p.builtin.is_some())
            .map(|p| p.name.clone())
            .collect();
        let deadline = Instant::now() + timeout;
        let listeners = [ports.ready.listener(), ports.control_in.listener()];
        let exit = run_loop(&listeners, || {
            // Only the children's wake-ups come here before the session.
            ports.control_in.drain(|_| {})?;
            if !sup.supervise() {
                return Ok(Next::Stop);
            }
            ports.ready.drain(|r| {
                let name = r.name.to_string();
                if !sup.ready_names.contains(&name) {
                    sup.ready_names.push(name);
                }
            })?;
            if expected.iter().all(|n| sup.ready_names.contains(n)) {
                return Ok(Next::Stop);
            }
            if Instant::now() > deadline {
                let missing: Vec<&String> = expected
                    .iter()
                    .filter(|n| !sup.ready_names.contains(n))
                    .collect();
                sup.failure = Some(format!(
                    "the graph was not ready after {} s; waiting for {missing:?}",
                    timeout.as_secs()
                ));
                return Ok(Next::Stop);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            Ok(sup.wait_at_most(left))
        })?;
        if exit == Exit::Done && sup.failure.is_none() {
            sup.console.progress(&format!(
                "graph ready after {:.2} s: {}",
                sup.started.elapsed().as_secs_f64(),
                sup.ready_names.join(", ")
            ));
            sup.console.progress(&format!(
                "  attach: aware record --domain {d} (a recording), aware domains (what runs)",
                d = sup.plan.domain
            ));
        }
        Ok(exit)
    }

    /// Tells the task server to begin the session.
    pub fn begin_session(&self) -> Result<(), LaunchError> {
        Ok(self.ports.control_out.send(ControlMsg::start())?)
    }

    /// Runs the session: supervises the children and steps `observer` on what arrives, until
    /// the task server has announced the end and `observer` caught up with it (or a grace
    /// period passed), the graph fails, or a termination signal arrives.
    pub fn run(&mut self, observer: &dyn Observer) -> Result<Exit, LaunchError> {
        let (ports, sup) = (&self.ports, &mut self.sup);
        if sup.failure.is_some() {
            return Ok(Exit::Done);
        }
        let mut listeners = vec![ports.ready.listener(), ports.control_in.listener()];
        listeners.extend(observer.listeners());
        // The watchdog: a new event within the plan's stall timeout, an episode's end within
        // EPISODE_EVENTS_MAX events.
        let stall = sup.plan.stall_timeout();
        let mut seen = (observer.progress().1, Instant::now());
        // The experimenter paused the session (`aware monitor`): no event is due, so the
        // stall watchdog waits too.
        let mut paused = false;
        let exit = run_loop(&listeners, || {
            // The session's end first: the task server says so before it exits.
            ports.control_in.drain(|c| {
                if c.is(ControlKind::SessionEnd) {
                    sup.session_end = Some((Instant::now(), c.events));
                } else if c.is(ControlKind::Paused) && !paused {
                    paused = true;
                    sup.console.notice(&format!(
                        "session paused by the experimenter after {} events: no episode begins until it resumes",
                        c.events
                    ));
                } else if c.is(ControlKind::Resumed) && paused {
                    paused = false;
                    seen.1 = Instant::now();
                    sup.console.notice("session resumed");
                }
            })?;
            if !sup.supervise() {
                return Ok(Next::Stop);
            }
            // A restarted process announces itself again; it is known already.
            ports.ready.drain(|_| {})?;
            observer.step()?;
            if let Some((at, n)) = sup.session_end {
                if observer.caught_up(n) || at.elapsed() > END_GRACE {
                    return Ok(Next::Stop);
                }
                return Ok(Next::Wait(Some(Duration::from_millis(50))));
            }
            for (name, waited, events) in observer.unanswered() {
                if waited > ANSWER_TIMEOUT {
                    sup.silence(&name, waited, events);
                }
            }
            let (episode, events, in_episode) = observer.progress();
            if events != seen.0 {
                seen = (events, Instant::now());
            }
            let Some(stall) = stall.filter(|_| !paused) else {
                return Ok(sup.wait_at_most(SUPERVISE_EVERY));
            };
            let left = stall.saturating_sub(seen.1.elapsed());
            if left.is_zero() || in_episode > EPISODE_EVENTS_MAX {
                let quiet = left.is_zero().then_some(stall);
                sup.failure = Some(sup.stalled(episode, events, quiet));
                return Ok(Next::Stop);
            }
            Ok(sup.wait_at_most(left))
        })?;
        Ok(exit)
    }

    /// Stops every child in reverse start order, whoever must see everything (the recorder)
    /// last: SIGINT, then SIGTERM, then SIGKILL, each given the plan's stop timeout.
    pub fn stop(&mut self) {
        self.sup.stop();
    }

    /// Stops the graph if it still runs, then removes everything of its domain. The ports the
    /// caller opened on [`Graph::runtime`] must be gone by now.
    pub fn close(mut self) -> usize {
        self.sup.stop();
        let domain = self.sup.plan.domain.clone();
        let LauncherPorts {
            rt,
            ready,
            control_in,
            control_out,
        } = self.ports;
        drop((ready, control_in, control_out));
        drop(rt);
        let removed = aware_runtime::remove_domain(&domain);
        tracing::debug!(removed, domain, "removed the domain's files");
        removed
    }
}
