//! A person at the board, end to end: the web board in a real browser (headless Chromium
//! driven by Playwright, tests/web_board_check.py), the lab terminal under tmux (a real
//! terminal: keys typed, the screen read), and the reference driver of the line protocol.
//!
//! Chromium and tmux are Debian packages: the tests install them when they are missing
//! (`common::system_program`), and fail saying why when they cannot.
#![allow(clippy::expect_used, clippy::unwrap_used)] // a failing test may panic

mod common;

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{
    COLOURS, Launch, aware, both, domain, one_person, p, python, repo, system_program, text,
};

/// Where a test leaves what a person would look at (screenshots, logs, recordings).
fn output_dir(test: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(test);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The diamond of the core's tests as a task file, with the human board's colours in reverse
/// (the page must show this task's layout, not the canonical one): the robot presses yellow
/// or red, the human purple or light blue, the robot green into the goal.
fn diamond_task(dir: &Path) -> PathBuf {
    let robot = COLOURS.to_vec();
    let mut colours = COLOURS.to_vec();
    colours.reverse();
    let task = serde_json::json!({
        "n_states": 5, "start": 0, "goal": 4,
        "edges": [
            {"from": 0, "to": 1, "actor": "robot", "colour": "yellow"},
            {"from": 0, "to": 2, "actor": "robot", "colour": "red"},
            {"from": 1, "to": 3, "actor": "human", "colour": "purple"},
            {"from": 2, "to": 3, "actor": "human", "colour": "light_blue"},
            {"from": 3, "to": 4, "actor": "robot", "colour": "green"},
        ],
        "human_board": colours,
        "robot_board": robot,
    });
    let path = dir.join("diamond.json");
    std::fs::write(&path, task.to_string()).unwrap();
    path
}

/// CPU time (user + system, in clock ticks) of `pids` so far.
fn cpu_ticks(pids: &[u32]) -> u64 {
    pids.iter()
        .filter_map(|pid| std::fs::read_to_string(format!("/proc/{pid}/stat")).ok())
        .map(|stat| {
            let rest = stat.rsplit(')').next().unwrap_or("");
            let f: Vec<&str> = rest.split_whitespace().collect();
            // After the command's ")": state is field 3, utime 14 and stime 15.
            f.get(11).and_then(|u| u.parse::<u64>().ok()).unwrap_or(0)
                + f.get(12).and_then(|s| s.parse::<u64>().ok()).unwrap_or(0)
        })
        .sum()
}

fn read_log(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn events_of<'a>(log: &'a [serde_json::Value], kind: &str) -> Vec<&'a serde_json::Value> {
    log.iter()
        .filter(|l| l["type"] == "event" && l["kind"] == kind)
        .collect()
}

/// The web board in a real browser: a whole episode played by mouse, finger and keyboard,
/// the session's log checked, screenshots of the task and the state display written, a reload
/// mid-episode that keeps the session, the press -> screen round trip, and the idle graph.
#[test]
fn a_person_plays_an_episode_at_the_web_board_in_a_real_browser() {
    let chromium = system_program("chromium", "chromium");
    let out = output_dir("web-board");
    let task = diamond_task(&out);
    let web = std::fs::read_to_string(repo().join("launch/web.toml")).unwrap();
    let launch = web
        .replace("port = 8640", "port = 0")
        .replace(
            "name = \"task-server\"\nservice = \"task-server\"",
            &format!(
                "name = \"task-server\"\nservice = \"task-server\"\nconfig = {{ task_file = {:?} }}",
                p(&task)
            ),
        )
        // The browser starts after the graph, so the preview lasts long enough for the page to
        // see it (with its countdown) even on a loaded machine; a long gap after the episode:
        // the idle graph is measured there, the page open.
        .replace(
            "speed = 1.0",
            "speed = 1.0\nsession = { episode_gap_ms = 12000, rules = { preview_ms = 20000 } }",
        );
    let file = out.join("web.toml");
    std::fs::write(&file, launch).unwrap();
    let (log, recording) = (out.join("session.jsonl"), out.join("session.mcap"));
    let d = domain("web");
    let mut graph = Launch::start(
        &[
            &[p(&file)][..],
            &one_person(&d, "1"),
            &["--log", p(&log), "--record", p(&recording)],
        ]
        .concat(),
    );
    let line = graph.wait_for("the participant's page is at", Duration::from_secs(60));
    let url = line.split("page is at ").nth(1).unwrap().trim().to_string();
    graph.wait_for("graph ready", Duration::from_secs(60));

    let mut check = python()
        .arg(repo().join("tests/web_board_check.py"))
        .args([&url, p(&out), p(&chromium)])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut said = String::new();
    let mut stdout = BufReader::new(check.stdout.take().unwrap());
    let mut idle = None;
    loop {
        let mut l = String::new();
        if stdout.read_line(&mut l).unwrap() == 0 {
            break;
        }
        print!("{l}");
        said.push_str(&l);
        if l.trim() == "READY-FOR-IDLE" {
            // The episode is over and the next would begin after the gap: nothing happens, the
            // page stays open. The graph's processes should sleep in the kernel.
            let mut pids: Vec<u32> = graph.pids().into_iter().map(|(_, p)| p).collect();
            pids.push(graph.child.id());
            let tick_hz = 100.0; // USER_HZ on Linux
            let (t0, c0) = (Instant::now(), cpu_ticks(&pids));
            std::thread::sleep(Duration::from_secs(5));
            let used = (cpu_ticks(&pids) - c0) as f64 / tick_hz;
            let share = used / t0.elapsed().as_secs_f64() * 100.0;
            println!(
                "idle graph with the page open: {share:.2} % of one CPU over 5 s ({} processes)",
                pids.len()
            );
            idle = Some(share);
            writeln!(check.stdin.as_mut().unwrap()).unwrap();
        }
    }
    let status = check.wait().unwrap();
    assert!(status.success(), "the browser check failed:\n{said}");
    let (code, stderr) = graph.finish(Duration::from_secs(60));
    assert_eq!(code, Some(0), "{stderr}");

    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap()).unwrap();
    println!("browser figures: {result:#}");
    assert_eq!(result["second_tab"], "viewer", "{result}");
    assert_eq!(result["reload"]["role"], "participant", "{result}");
    assert_eq!(result["end"]["t"], "end", "{result}");
    assert_eq!(result["end"]["mistakes"], 1, "{result}");
    assert_eq!(result["round_trip_ms"]["n"], 200, "{result}");
    assert_eq!(result["socket_round_trip_ms"]["n"], 200, "{result}");
    // A sanity bound, not a measurement: a round trip on loopback takes milliseconds.
    assert!(result["round_trip_ms"]["p50"].as_f64().unwrap() < 1000.0);
    assert!(idle.unwrap() < 25.0, "an idle graph must sleep: {idle:?} %");
    for shot in ["task-display.png", "state-display.png", "page.png"] {
        let png = std::fs::read(out.join(shot)).unwrap();
        assert!(png.starts_with(b"\x89PNG") && png.len() > 2000, "{shot}");
        println!("screenshot: {}", out.join(shot).display());
    }

    // The session's log has what the person did: the wrong press and its mistake, the state
    // gathering held across its delay, the 200 robot holds, the right press; and the score.
    let lines = read_log(&log);
    let presses = events_of(&lines, "human_press");
    assert_eq!(presses.len(), 2, "{presses:?}");
    assert_eq!(presses[0]["colour"], "brown");
    assert_eq!(events_of(&lines, "mistake").len(), 1);
    let starts = events_of(&lines, "gather_start");
    let state_hold = starts.iter().find(|e| e["gather"] == "state").unwrap();
    let state_shown = events_of(&lines, "gather_display")
        .into_iter()
        .find(|e| e["gather"] == "state")
        .unwrap();
    let delay = state_shown["t_ns"].as_u64().unwrap() - state_hold["t_ns"].as_u64().unwrap();
    assert_eq!(
        delay, 1_000_000_000,
        "the state display after its 1 s delay"
    );
    let robot_holds = starts.iter().filter(|e| e["gather"] == "robot").count();
    assert_eq!(robot_holds, 200);
    assert_eq!(
        events_of(&lines, "gather_end").len(),
        starts.len(),
        "every hold released"
    );
    let end = events_of(&lines, "episode_end");
    assert_eq!(end.len(), 1);
    assert_eq!(end[0]["mistakes"], 1);
    assert!(end[0]["score"].as_f64().unwrap() < 0.0);
    let info = aware(&["info", p(&recording), "--json"]);
    assert!(info.status.success(), "{}", both(&info));
    let info: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(info["episodes"], 1, "{info}");
    assert_eq!(info["unfinished_episodes"], 0, "{info}");
}

/// A tmux pane running the lab launch file: what a person types at the terminal. Its tmux
/// server is its own (a socket named after the session), so nothing else's tmux is touched.
struct Pane {
    tmux: PathBuf,
    session: String,
}

impl Pane {
    fn start(tmux: PathBuf, session: &str, command: &str) -> Pane {
        let pane = Pane {
            tmux,
            session: session.to_string(),
        };
        let ok = pane
            .tmux(&[
                "new-session",
                "-d",
                "-s",
                session,
                "-x",
                "200",
                "-y",
                "50",
                command,
            ])
            .status()
            .unwrap();
        assert!(ok.success());
        pane
    }

    /// `tmux ARGS` on this pane's own server.
    fn tmux(&self, args: &[&str]) -> Command {
        let mut cmd = Command::new(&self.tmux);
        cmd.args(["-L", &self.session]).args(args);
        cmd
    }

    fn keys(&self, keys: &[&str]) {
        let ok = self
            .tmux(&["send-keys", "-t", &self.session])
            .args(keys)
            .status()
            .unwrap();
        assert!(ok.success());
    }

    fn type_line(&self, line: &str) {
        self.keys(&["-l", line]);
        self.keys(&["Enter"]);
    }

    fn screen(&self) -> String {
        let out = self
            .tmux(&[
                "capture-pane",
                "-p",
                "-J",
                "-S",
                "-2000",
                "-t",
                &self.session,
            ])
            .output()
            .unwrap();
        // The pane's empty rows below what was written are not lines.
        text(&out.stdout).trim_end().to_string()
    }

    /// Waits until the pane shows `needle` after `from` lines of it; returns its lines.
    fn wait_for(&self, needle: &str, from: usize, timeout: Duration) -> Vec<String> {
        let deadline = Instant::now() + timeout;
        loop {
            let screen = self.screen();
            let lines: Vec<String> = screen.lines().map(str::to_string).collect();
            if lines.iter().skip(from).any(|l| l.contains(needle)) {
                return lines;
            }
            assert!(
                Instant::now() < deadline,
                "the terminal did not show {needle:?}:\n{screen}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Pane {
    fn drop(&mut self) {
        let _ = self.tmux(&["kill-server"]).output();
    }
}

/// The lab launch file in a real terminal (tmux): the board reads the terminal, a person
/// types a whole episode, then Ctrl-D ends the session in the second episode: exit 0, that
/// episode aborted in the log and the recording, the first one whole.
#[test]
fn the_lab_terminal_plays_an_episode_and_ctrl_d_ends_the_session() {
    let tmux = system_program("tmux", "tmux");
    let out = output_dir("lab-terminal");
    let (log, recording) = (out.join("session.jsonl"), out.join("session.mcap"));
    let code = out.join("exit-code");
    let d = domain("tmux");
    let command = format!(
        "cd {repo} && {aware} launch launch/lab.toml {opts} --speed 4 --log {log} --record {rec}; echo \"exit=$?\" > {code}; sleep 30",
        repo = p(&repo()),
        aware = env!("CARGO_BIN_EXE_aware"),
        opts = one_person(&d, "2").join(" "),
        log = p(&log),
        rec = p(&recording),
        code = p(&code),
    );
    let pane = Pane::start(tmux, &format!("aware-{d}"), &command);
    let mut lines = pane.wait_for("hello aware-board 2", 0, Duration::from_secs(60));
    pane.wait_for("episode 1 0 start", 0, Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(1000)); // the preview: 3 s at x4
    let mut presses = 0;
    // The terminal shows the board's stdout and the launcher's stderr as they come, so a
    // protocol line may share a terminal line with the launcher's: look for it anywhere.
    let count = |lines: &[String], what: &str| -> usize {
        lines.iter().map(|l| l.matches(what).count()).sum()
    };
    loop {
        let seen = lines.len();
        let sounds = count(&lines, "sound");
        pane.type_line("hold state");
        lines = pane.wait_for("screen state", seen, Duration::from_secs(30));
        let screen = lines
            .iter()
            .skip(seen)
            .find_map(|l| l.find("screen state").map(|i| l[i..].to_string()))
            .unwrap();
        pane.type_line("release state");
        if screen.contains("turn=none") {
            break;
        }
        if screen.contains("turn=human") {
            let next = screen.split("next=").nth(1).unwrap();
            let colour = next.split([',', ' ']).next().unwrap();
            pane.type_line(&format!("press {colour}"));
            presses += 1;
            std::thread::sleep(Duration::from_millis(300));
            lines = pane.wait_for("", 0, Duration::from_secs(5));
        } else {
            // The robot's turn: until its press is heard (maybe while the state was held).
            let deadline = Instant::now() + Duration::from_secs(30);
            while count(&lines, "sound") == sounds {
                assert!(Instant::now() < deadline, "no sound:\n{}", pane.screen());
                std::thread::sleep(Duration::from_millis(100));
                lines = pane.screen().lines().map(str::to_string).collect();
            }
        }
        if lines.iter().any(|l| l.contains("episode 1 0 end")) {
            break;
        }
    }
    let lines = pane.wait_for("episode 1 0 end", 0, Duration::from_secs(30));
    assert!(presses >= 1, "{lines:?}");
    pane.wait_for("episode 1 1 start", 0, Duration::from_secs(30));
    // The person is done: Ctrl-D, the end of the terminal's input.
    pane.keys(&["C-d"]);
    let deadline = Instant::now() + Duration::from_secs(60);
    while !code.exists() {
        assert!(
            Instant::now() < deadline,
            "the session did not end after Ctrl-D:\n{}",
            pane.screen()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(200));
    let screen = pane.screen();
    assert_eq!(
        std::fs::read_to_string(&code).unwrap().trim(),
        "exit=0",
        "{screen}"
    );
    assert!(screen.contains("board: end of input"), "{screen}");
    assert!(screen.contains("episode 1 1 aborted"), "{screen}");
    let log = read_log(&log);
    assert_eq!(events_of(&log, "episode_end").len(), 1);
    assert_eq!(events_of(&log, "aborted").len(), 1);
    let info = aware(&["info", p(&recording), "--json"]);
    assert!(info.status.success(), "{}", both(&info));
    let info: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(info["episodes"], 2, "{info}");
    assert_eq!(info["aborted_episodes"], 1, "{info}");
    assert_eq!(info["unfinished_episodes"], 0, "{info}");
    std::fs::write(out.join("terminal.txt"), screen).unwrap();
}

/// The reference driver of the line protocol (launch/board_driver.py, standard library only)
/// plays one episode through version 2: it reads the task and the boards, follows the state
/// display's taken edge, and ends the session by closing its input.
#[test]
fn the_reference_driver_plays_an_episode_through_line_protocol_v2() {
    let d = domain("driver");
    let out = python()
        .arg(repo().join("launch/board_driver.py"))
        .args([env!("CARGO_BIN_EXE_aware"), "launch"])
        .arg(repo().join("launch/lab.toml"))
        .args(one_person(&d, "2"))
        .args(["--speed", "10"])
        .current_dir(repo())
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let said = both(&out);
    assert!(out.status.success(), "{said}");
    assert!(said.contains("protocol 2"), "{said}");
    assert!(said.contains("episode 1 0 end"), "{said}");
    assert!(said.contains("episode 1 1 aborted"), "{said}");
    assert!(said.contains("the launcher exited with 0"), "{said}");
}

/// `aware launch --open` opens the web board's page; a launch file without a web board is
/// refused, not silently ignored.
#[test]
fn open_needs_a_web_board() {
    let out = aware(&["launch", "launch/sim.toml", "--open", "--dry-run"]);
    assert!(!out.status.success());
    assert!(
        both(&out).contains("--open: launch/sim.toml has no web board"),
        "{}",
        both(&out)
    );
    let out = aware(&["launch", "launch/web.toml", "--open", "--dry-run"]);
    assert!(out.status.success(), "{}", both(&out));
}

/// The experimenter's monitor in a real terminal (tmux) beside a running session: it shows
/// the episode, the belief, the prediction and the SA assessment; `m` marks the moment (the
/// recording keeps the mark), `p` pauses the session before its next episode (the launcher
/// says so, no episode begins) and `p` again resumes it; `q` quits.
#[test]
fn the_experimenters_monitor_shows_the_session_pauses_it_and_marks_it() {
    let tmux = system_program("tmux", "tmux");
    let out = output_dir("monitor");
    let recording = out.join("session.mcap");
    let d = domain("monitor");
    let sim = repo().join("launch/sim.toml");
    let mut args = vec![p(&sim)];
    args.extend(one_person(&d, "8"));
    args.extend(["--speed", "5", "--record", p(&recording)]);
    let mut graph = Launch::start(&args);
    graph.wait_for("graph ready", Duration::from_secs(60));
    let code = out.join("exit-code");
    let command = format!(
        "{aware} monitor --domain {d}; echo \"exit=$?\" > {code}; sleep 30",
        aware = env!("CARGO_BIN_EXE_aware"),
        code = p(&code),
    );
    let pane = Pane::start(tmux, &format!("aware-{d}"), &command);
    for needle in [
        "participant 1 episode",
        "believed state",
        "next action (prediction)",
        "situation awareness",
        "p: pause the session",
    ] {
        pane.wait_for(needle, 0, Duration::from_secs(60));
    }
    std::fs::write(out.join("monitor.txt"), pane.screen()).unwrap();
    pane.keys(&["m"]);
    pane.wait_for("mark 1 after event", 0, Duration::from_secs(10));
    pane.keys(&["p"]);
    graph.wait_for(
        "session paused by the experimenter",
        Duration::from_secs(30),
    );
    pane.wait_for("PAUSED", 0, Duration::from_secs(10));
    // The episode under way runs to its end (at most a few seconds at x5); then none begins.
    let episode = || {
        let screen = pane.screen();
        let at = screen.find("participant 1 episode ").unwrap() + "participant 1 episode ".len();
        screen[at..].split_whitespace().next().unwrap().to_string()
    };
    std::thread::sleep(Duration::from_secs(8));
    let held = episode();
    std::thread::sleep(Duration::from_secs(3));
    assert_eq!(
        episode(),
        held,
        "no episode begins while paused:\n{}",
        pane.screen()
    );
    pane.keys(&["p"]);
    graph.wait_for("session resumed", Duration::from_secs(10));
    let (status, stderr) = graph.finish(Duration::from_secs(180));
    assert_eq!(status, Some(0), "{stderr}");
    assert!(stderr.contains("session: 8 episodes"), "{stderr}");
    pane.wait_for("session over", 0, Duration::from_secs(10));
    pane.keys(&["q"]);
    let deadline = Instant::now() + Duration::from_secs(10);
    while !code.exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    assert_eq!(std::fs::read_to_string(&code).unwrap().trim(), "exit=0");

    // The recording holds the experimenter's mark, pause and resume, and the task server's
    // answers on the control topic.
    use aware_interfaces::messages::Code;
    use aware_interfaces::messages::{ControlKind, ControlMsg, ExperimenterKind, ExperimenterMsg};
    use aware_interfaces::services::{EXPERIMENTER, LAUNCH_CONTROL};
    let r = aware_recorder::file::read(&recording).unwrap();
    let (asked, bad) = r.decode_all::<ExperimenterMsg>(EXPERIMENTER);
    assert_eq!(bad, 0);
    let kinds: Vec<ExperimenterKind> = asked.iter().map(|m| m.kind().unwrap()).collect();
    assert_eq!(
        kinds,
        vec![
            ExperimenterKind::Mark,
            ExperimenterKind::Pause,
            ExperimenterKind::Resume
        ]
    );
    assert_eq!(asked[0].note.to_string(), "mark 1");
    let (control, _) = r.decode_all::<ControlMsg>(LAUNCH_CONTROL);
    for kind in [ControlKind::Paused, ControlKind::Resumed] {
        assert!(
            control.iter().any(|c| c.kind == kind.code()),
            "{kind:?}: {control:?}"
        );
    }
}
