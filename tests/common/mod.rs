//! Helpers shared by the integration tests (each test binary includes this module).
#![allow(dead_code, clippy::expect_used, clippy::unwrap_used)] // not every binary uses all

use std::path::{Path, PathBuf};
use std::process::Command;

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

/// An exclusive lock on a file, held until dropped (flock: released if the holder dies).
struct Lock(std::fs::File);

impl Lock {
    fn take(path: &Path) -> Result<Lock, String> {
        use std::os::fd::AsRawFd;
        let f = std::fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
        // SAFETY: flock on a descriptor this function owns; no memory is involved.
        #[allow(unsafe_code)]
        let rc = unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX) };
        if rc != 0 {
            return Err(format!(
                "{}: {}",
                path.display(),
                std::io::Error::last_os_error()
            ));
        }
        Ok(Lock(f))
    }
}
