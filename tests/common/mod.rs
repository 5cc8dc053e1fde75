//! Helpers shared by the integration tests (each test binary includes this module): running
//! the binary, a launcher with its output, processes, domains, and a Python of our own.
#![allow(dead_code, clippy::expect_used, clippy::unwrap_used)] // not every binary uses all

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A Python interpreter with the pinned packages of `tests/requirements.txt`: a virtual
/// environment under `target/` that the first test to need it creates (from whatever
/// `python3` is on PATH, packages or not) and later tests and runs reuse. Test binaries may
/// run at once (nextest), so creation holds a lock file.
pub fn python() -> Command {
    static READY: std::sync::OnceLock<Result<PathBuf, String>> = std::sync::OnceLock::new();
    match READY.get_or_init(make_venv) {
        Ok(exe) => Command::new(exe),
        Err(e) => panic!("cannot prepare the tests' Python environment: {e}"),
    }
}

fn make_venv() -> Result<PathBuf, String> {
    let requirements = repo().join("tests/requirements.txt");
    let wanted = std::fs::read_to_string(&requirements)
        .map_err(|e| format!("{}: {e}", requirements.display()))?;
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("py");
    std::fs::create_dir_all(&root).map_err(|e| format!("{}: {e}", root.display()))?;
    let _lock = Lock::take(&root.join(".lock"))?;
    let venv = root.join("venv");
    let exe = venv.join("bin/python");
    let stamp = venv.join("aware-requirements.txt");
    if exe.is_file() && std::fs::read_to_string(&stamp).is_ok_and(|s| s == wanted) {
        return Ok(exe);
    }
    let _ = std::fs::remove_dir_all(&venv);
    run(Command::new("python3").args(["-m", "venv"]).arg(&venv))?;
    run(Command::new(&exe)
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "--no-input",
            "-r",
        ])
        .arg(&requirements))?;
    std::fs::write(&stamp, &wanted).map_err(|e| format!("{}: {e}", stamp.display()))?;
    Ok(exe)
}

fn run(cmd: &mut Command) -> Result<(), String> {
    let what = format!("{cmd:?}");
    let out = cmd.output().map_err(|e| format!("{what}: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{what} failed ({}):\n{}{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ))
    }
}

/// An exclusive lock on a file, held until dropped (released if the holder dies).
struct Lock(std::fs::File);

impl Lock {
    fn take(path: &Path) -> Result<Lock, String> {
        let f = std::fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
        f.lock().map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(Lock(f))
    }
}

/// The path of `program` (a Debian machine's `/usr/bin/<program>`), installed with apt from
/// `package` when it is missing, so `cargo test` brings what its tests drive (Chromium, tmux).
/// The install holds a lock in the system's temporary directory: parallel test binaries, of
/// this tree or another, install once. A test that cannot get its program fails saying why.
pub fn system_program(program: &str, package: &str) -> PathBuf {
    let found = || {
        std::env::var_os("PATH")
            .into_iter()
            .flat_map(|path| std::env::split_paths(&path).collect::<Vec<_>>())
            .map(|dir| dir.join(program))
            .find(|p| p.is_file())
    };
    if let Some(path) = found() {
        return path;
    }
    let lock = std::env::temp_dir().join("aware-apt.lock");
    let _lock = Lock::take(&lock).unwrap_or_else(|e| panic!("cannot lock the install: {e}"));
    if let Some(path) = found() {
        return path; // another test installed it while this one waited
    }
    eprintln!("{program} is missing: installing Debian's {package} with apt-get (once)");
    let install = || {
        run(Command::new("apt-get")
            .args([
                "install",
                "-y",
                "-qq",
                "-o",
                "DPkg::Lock::Timeout=600",
                package,
            ])
            .env("DEBIAN_FRONTEND", "noninteractive"))
    };
    // A fresh machine's package lists may be missing or stale: update once, then retry.
    let result = install().or_else(|first| {
        run(Command::new("apt-get").args(["update", "-qq"]))
            .and_then(|()| install())
            .map_err(|e| format!("{first}\nafter apt-get update: {e}"))
    });
    if let Err(e) = result {
        panic!(
            "this test needs {program} (Debian's {package}), which is not installed, and \
             installing it failed (the tests install it as root with apt-get; install it by \
             hand otherwise):\n{e}"
        );
    }
    found().unwrap_or_else(|| panic!("apt-get installed {package}, but no {program} is on PATH"))
}

/// `aware ARGS` in the repository, with no stdin and no RUST_LOG; waits for it.
pub fn aware(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_aware"))
        .args(args)
        .current_dir(repo())
        .env_remove("RUST_LOG")
        .stdin(Stdio::null())
        .output()
        .expect("the aware binary runs")
}

/// `aware ARGS` in the repository in the background, silent.
pub fn spawn_aware(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_aware"))
        .args(args)
        .current_dir(repo())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the aware binary starts")
}

/// Bytes as text.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// What a command wrote, standard output then standard error.
pub fn both(o: &Output) -> String {
    format!("{}{}", text(&o.stdout), text(&o.stderr))
}

/// A temporary directory, removed when dropped.
pub fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("a temporary directory")
}

/// A path as a command-line argument.
pub fn p(path: &Path) -> &str {
    path.to_str().expect("utf-8 path")
}

/// An iceoryx2 domain of this test alone (test binaries run at once, each its own process).
pub fn domain(test: &str) -> String {
    format!("t{}-{}", std::process::id(), test.replace('_', "-"))
}

/// The nine colours in the core's order (the canonical board, row by row).
pub const COLOURS: [&str; 9] = [
    "red",
    "orange",
    "yellow",
    "green",
    "light_blue",
    "dark_blue",
    "purple",
    "rose",
    "brown",
];

/// A launch's options for one participant's `episodes` (no habituation) in `domain`.
pub fn one_person<'a>(domain: &'a str, episodes: &'a str) -> [&'a str; 8] {
    [
        "--domain",
        domain,
        "--participants",
        "1",
        "--episodes",
        episodes,
        "--habituation",
        "0",
    ]
}

/// A simulated session of `participants` memory-limited people drawn at `seed`, `episodes`
/// each, written to `dir`.
pub fn drawn_session(dir: &Path, seed: &str, participants: &str, episodes: &str) -> PathBuf {
    let log = dir.join(format!("drawn-{seed}.jsonl"));
    let out = aware(&[
        "simulate",
        "--draw",
        "--seed",
        seed,
        "--participants",
        participants,
        "--episodes",
        episodes,
        "-o",
        p(&log),
    ]);
    assert!(out.status.success(), "{}", both(&out));
    log
}

/// A population prior fitted (`aware prior`) on such a session, in `dir`.
pub fn fitted_prior(dir: &Path, seed: &str, participants: &str, episodes: &str) -> PathBuf {
    let log = drawn_session(dir, seed, participants, episodes);
    let prior = dir.join(format!("prior-{seed}.json"));
    let out = aware(&["prior", p(&log), "-o", p(&prior)]);
    assert!(out.status.success(), "{}", both(&out));
    let said = format!("the prior of {participants} people");
    assert!(text(&out.stdout).contains(&said), "{}", both(&out));
    prior
}

/// A running launcher whose stderr lines arrive on a channel.
pub struct Launch {
    pub child: Child,
    lines: mpsc::Receiver<String>,
    pub seen: Vec<String>,
    started: Instant,
}

impl Launch {
    /// `aware launch ARGS`.
    pub fn start(args: &[&str]) -> Launch {
        Launch::spawn(args, Stdio::null(), Stdio::null())
    }

    /// `aware launch ARGS` with its stdin and stdout piped (a line-protocol board speaks on
    /// them): take them from `child`.
    pub fn start_piped(args: &[&str]) -> Launch {
        Launch::spawn(args, Stdio::piped(), Stdio::piped())
    }

    fn spawn(args: &[&str], stdin: Stdio, stdout: Stdio) -> Launch {
        let mut child = Command::new(env!("CARGO_BIN_EXE_aware"))
            .arg("launch")
            .args(args)
            .env_remove("RUST_LOG")
            .stdin(stdin)
            .stdout(stdout)
            .stderr(Stdio::piped())
            .spawn()
            .expect("the launcher starts");
        let stderr = child.stderr.take().unwrap();
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Launch {
            child,
            lines: rx,
            seen: Vec::new(),
            started: Instant::now(),
        }
    }

    /// What the launcher said so far, and since when it runs: for a failure's message.
    pub fn said(&mut self) -> String {
        while let Ok(line) = self.lines.try_recv() {
            self.seen.push(line);
        }
        format!(
            "the launcher, after {:.1} s, said:\n{}",
            self.started.elapsed().as_secs_f64(),
            self.seen.join("\n")
        )
    }

    /// Waits for a line containing `needle`, and returns it.
    pub fn wait_for(&mut self, needle: &str, timeout: Duration) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    self.seen.push(line.clone());
                    if line.contains(needle) {
                        return line;
                    }
                }
                Err(_) => panic!(
                    "no line with {needle:?} within {timeout:?}; {}",
                    self.said()
                ),
            }
        }
    }

    /// Waits for the launcher to exit; returns its code and all its stderr.
    pub fn finish(mut self, timeout: Duration) -> (Option<i32>, String) {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                while let Ok(line) = self.lines.recv_timeout(Duration::from_millis(200)) {
                    self.seen.push(line);
                }
                return (status.code(), self.seen.join("\n"));
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                panic!("it did not finish within {timeout:?}; {}", self.said());
            }
            while let Ok(line) = self.lines.try_recv() {
                self.seen.push(line);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The pids of the started processes seen so far.
    pub fn pids(&self) -> Vec<(String, u32)> {
        pids_in(&self.seen.join("\n"))
    }
}

/// A test that fails while its graph runs leaves nothing behind: the launcher is stopped as
/// Ctrl-C would (it stops its processes and removes its domain), killed if it does not end.
impl Drop for Launch {
    fn drop(&mut self) {
        if !matches!(self.child.try_wait(), Ok(None)) {
            return;
        }
        let _ = Command::new("kill")
            .args(["-INT", &self.child.id().to_string()])
            .status();
        let deadline = Instant::now() + Duration::from_secs(15);
        while matches!(self.child.try_wait(), Ok(None)) {
            if Instant::now() > deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

/// The pids of the processes a launcher's output says it started ("started NAME pid N" and
/// "restarted NAME (pid N)" lines).
pub fn pids_in(stderr: &str) -> Vec<(String, u32)> {
    stderr
        .lines()
        .filter_map(|l| {
            let l = l.trim();
            let rest = l
                .strip_prefix("started ")
                .or_else(|| l.strip_prefix("restarted "))?;
            let name = rest.split_whitespace().next()?.to_string();
            let pid = rest
                .rsplit(|c: char| !c.is_ascii_digit())
                .find(|w| !w.is_empty())?;
            Some((name, pid.parse().ok()?))
        })
        .collect()
}

/// Whether `pid` lives (a zombie does not): the runtime's own check.
pub use aware_runtime::process_lives as alive;

/// Waits until none of `pids` lives.
pub fn wait_all_gone(pids: &[(String, u32)], timeout: Duration) {
    let deadline = Instant::now() + timeout;
    while pids.iter().any(|(_, p)| alive(*p)) {
        assert!(
            Instant::now() < deadline,
            "processes left behind: {:?}",
            pids.iter().filter(|(_, p)| alive(*p)).collect::<Vec<_>>()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Sends signal `sig` to `pid` (with kill(1)).
pub fn kill(pid: u32, sig: i32) {
    let status = Command::new("kill")
        .arg(format!("-{sig}"))
        .arg(pid.to_string())
        .status()
        .unwrap();
    assert!(status.success());
}

/// How many files of iceoryx2 domain `d` exist (shared memory, and the records and sockets
/// under iceoryx2's root directory).
pub fn domain_files(d: &str) -> usize {
    fn count(dir: &Path, prefix: &str, depth: usize) -> usize {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return 0;
        };
        entries
            .flatten()
            .map(|e| {
                if e.file_type().is_ok_and(|t| t.is_dir()) {
                    if depth > 0 {
                        count(&e.path(), prefix, depth - 1)
                    } else {
                        0
                    }
                } else {
                    usize::from(e.file_name().to_string_lossy().starts_with(prefix))
                }
            })
            .sum()
    }
    let prefix = format!("aware_{d}_");
    count(Path::new("/dev/shm"), &prefix, 0) + count(Path::new("/tmp/iceoryx2"), &prefix, 3)
}
