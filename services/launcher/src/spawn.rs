//! Starting and signalling processes: fork and exec with the process's environment, its own
//! process group (but a process on the launcher's terminal), death with the launcher (`PR_SET_PDEATHSIG`), its CPUs and its scheduling;
//! a thread per child that waits for it and reports its end. Every `unsafe` of aware outside
//! the runtime is in this module (and allocates nothing between fork and exec).

use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};
use std::sync::mpsc;

use crate::plan::{ProcessPlan, Scheduling, StdioMode};

/// What the thread of a child reports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Notice {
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

/// Where a process starts: its graph's domain and experiment clock.
#[derive(Debug, Clone)]
pub struct Place {
    pub domain: String,
    pub origin_ns: u64,
    pub speed: f64,
    /// It is a restart: it joins a running session (`aware service --rejoin`).
    pub rejoin: bool,
    /// Who may publish on the graph's services ([`aware_runtime::Admission::render`]).
    pub publishers: String,
}

/// Starts `p`; returns its pid. A thread waits for it, sends its end to `notices`, then calls
/// `woken` (to wake whoever waits on more than the channel).
pub fn spawn(
    p: &ProcessPlan,
    place: &Place,
    notices: mpsc::Sender<Notice>,
    woken: impl Fn() + Send + 'static,
) -> Result<u32, String> {
    let (pid_tx, pid_rx) = mpsc::channel();
    let p = p.clone();
    let name = p.name.clone();
    let place = place.clone();
    std::thread::spawn(move || {
        let mut cmd = Command::new(&p.program);
        cmd.args(&p.args);
        if p.builtin.is_some() {
            cmd.args([
                "--domain",
                &place.domain,
                "--origin-ns",
                &place.origin_ns.to_string(),
                "--speed",
                &place.speed.to_string(),
                "--name",
                &p.name,
            ]);
            if place.rejoin {
                cmd.arg("--rejoin");
            }
        }
        cmd.envs(&p.env)
            .env("AWARE_CONFIG", &p.config)
            .env("AWARE_DOMAIN", &place.domain)
            .env("AWARE_PROCESS", &p.name)
            .env(aware_runtime::PUBLISHERS_ENV, &place.publishers);
        match p.stdio {
            StdioMode::Null => {
                // Its own process group: a terminal's Ctrl-C reaches the launcher only, which
                // then stops the graph in order.
                cmd.stdin(Stdio::null())
                    .stdout(Stdio::null())
                    .process_group(0);
            }
            StdioMode::Inherit => {
                // The launcher's group: a process that reads the launcher's terminal must be
                // in its foreground group, or the terminal stops it (SIGTTIN) at its first
                // read. Ctrl-C reaches it too, and it ends as it would on the launcher's.
                cmd.stdin(Stdio::inherit()).stdout(Stdio::inherit());
            }
        }
        let cpus = p.cpus.clone();
        let scheduling = p.scheduling;
        // SAFETY: between fork and exec only async-signal-safe calls run: prctl,
        // sched_setaffinity, sched_setscheduler and setpriority, none of which allocates. The child gets
        // SIGKILL when this (waiting) thread's process dies, so no process of the graph
        // outlives the launcher, not even after a SIGKILL of the launcher.
        #[allow(unsafe_code)]
        unsafe {
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                if !cpus.is_empty() {
                    set_affinity(&cpus)?;
                }
                match scheduling {
                    Scheduling::Inherit => Ok(()),
                    Scheduling::Ordinary => set_realtime(None),
                    Scheduling::Fifo(q) => set_realtime(Some(q)),
                    Scheduling::Nice(n) => {
                        set_realtime(None)?;
                        set_nice(n)
                    }
                }
            });
        }
        match cmd.spawn() {
            Ok(mut child) => {
                let pid = child.id();
                let _ = pid_tx.send(Ok(pid));
                let (code, signal) = match child.wait() {
                    Ok(s) => {
                        use std::os::unix::process::ExitStatusExt;
                        (s.code(), s.signal())
                    }
                    Err(_) => (None, None),
                };
                let _ = notices.send(Notice::Exited {
                    name: p.name.clone(),
                    pid,
                    code,
                    signal,
                });
                woken();
            }
            Err(e) => {
                let error = match p.scheduling {
                    Scheduling::Fifo(q) if e.kind() == std::io::ErrorKind::PermissionDenied => {
                        format!(
                            "{e}: real-time priority {q} (SCHED_FIFO) needs root or CAP_SYS_NICE (or remove `priority`)"
                        )
                    }
                    _ => e.to_string(),
                };
                let _ = pid_tx.send(Err(error.clone()));
                let _ = notices.send(Notice::SpawnFailed {
                    name: p.name.clone(),
                    error,
                });
                woken();
            }
        }
    });
    match pid_rx.recv() {
        Ok(Ok(pid)) => Ok(pid),
        Ok(Err(e)) => Err(format!("cannot start {name}: {e}")),
        Err(_) => Err(format!("cannot start {name}")),
    }
}

/// The CPUs this process may use (its affinity mask).
pub fn usable_cpus() -> Vec<usize> {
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
pub fn set_realtime(priority: Option<i32>) -> std::io::Result<()> {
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

/// Gives the calling thread (and what it forks) niceness `n` (an ordinary thread's weight;
/// raising it needs no privilege). Allocates nothing: it runs between fork and exec.
pub fn set_nice(n: i32) -> std::io::Result<()> {
    // SAFETY: setpriority takes plain integers; async-signal-safe.
    #[allow(unsafe_code)]
    let r = unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, n) };
    if r != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Whether this process may make itself a SCHED_FIFO thread (root or CAP_SYS_NICE); the
/// calling thread is ordinary again afterwards.
pub fn realtime_allowed() -> bool {
    let allowed = set_realtime(Some(1)).is_ok();
    let _ = set_realtime(None);
    allowed
}

/// Restricts the calling thread (and what it forks) to `cpus`.
pub fn set_affinity(cpus: &[usize]) -> std::io::Result<()> {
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

/// The signals the launcher stops a process with, in turn.
pub const STOP_SIGNALS: [(i32, &str); 3] = [
    (libc::SIGINT, "SIGINT"),
    (libc::SIGTERM, "SIGTERM"),
    (libc::SIGKILL, "SIGKILL"),
];

/// Signals the process group of `pid` (a child leads its own), so that whatever a driver
/// script started goes with it; or `pid` alone, when it leads no group (a child on the
/// launcher's terminal, in the launcher's group).
pub fn signal_group(pid: u32, sig: i32) {
    // SAFETY: kill has no memory effects; a process that has gone is reported as ESRCH and
    // ignored.
    #[allow(unsafe_code)]
    unsafe {
        if libc::kill(-(pid as i32), sig) != 0 {
            libc::kill(pid as i32, sig);
        }
    }
}

/// Dies quietly on a closed pipe (`aware eval log | head`) instead of panicking in `print!`:
/// Rust ignores SIGPIPE by default, which turns a closed stdout into a panic. Call it first
/// thing in `main`, before any thread exists.
pub fn restore_sigpipe() {
    // SAFETY: called before any thread exists; SIG_DFL is a valid disposition for SIGPIPE.
    #[allow(unsafe_code)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
