//! The process graph end to end: real processes on iceoryx2, each test in its own domain.
#![allow(clippy::expect_used, clippy::unwrap_used)] // a failing test may panic

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use aware_core::belief::{BeliefFilter, FilterConfig};
use common::{Launch, aware, both, domain, kill, p, pids_in, repo, text, wait_all_gone};

#[test]
fn a_simulated_session_runs_and_the_live_filter_equals_the_offline_one() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("live.jsonl");
    let preds = dir.path().join("live.pred.jsonl");
    let d = domain("session");
    let launch = Launch::start(&[
        p(&repo().join("launch/sim.toml")),
        "--domain",
        &d,
        "--participants",
        "2",
        "--episodes",
        "2",
        "--habituation",
        "1",
        "--speed",
        "100",
        "--log",
        p(&log),
        "--predictions",
        p(&preds),
    ]);
    let (code, stderr) = launch.finish(Duration::from_secs(120));
    assert_eq!(code, Some(0), "{stderr}");
    assert!(stderr.contains("graph ready"), "{stderr}");
    assert!(stderr.contains("episode 6/6"), "{stderr}");
    // A finished graph leaves nothing in shared memory.
    let left = common::domain_files(&d);
    assert_eq!(left, 0, "files of domain {d} left behind");

    // Every episode completed.
    let loaded = read_log_file(&log);
    assert!(loaded.problems.is_empty(), "{:?}", loaded.problems);
    assert_eq!(loaded.episodes.len(), 6);
    for ep in &loaded.episodes {
        assert!(matches!(
            ep.events.last().unwrap().event,
            aware_core::rules::Event::EpisodeEnd { .. }
        ));
    }
    // Every event reached the filter, and its outputs equal the offline filter's on the same
    // stream, bit for bit.
    let live: Vec<(u64, Vec<f64>)> = std::fs::read_to_string(&preds)
        .unwrap()
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            let probs = v["p_action"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            (v["seq"].as_u64().unwrap(), probs)
        })
        .collect();
    let events: usize = loaded.episodes.iter().map(|e| e.events.len()).sum();
    assert_eq!(live.len(), events, "one prediction per event");
    let mut filter = BeliefFilter::new(FilterConfig::default());
    let mut k = 0;
    for ep in &loaded.episodes {
        filter.start_episode_of(ep.participant, &ep.task);
        for e in &ep.events {
            filter.update(e.t_ns, &e.event);
            let offline = filter.predict();
            assert_eq!(live[k].0, k as u64, "sequence numbers without gaps");
            for (a, b) in live[k].1.iter().zip(offline.iter()) {
                assert_eq!(
                    a.to_bits(),
                    b.to_bits(),
                    "event {k}: live {:?} offline {offline:?}",
                    live[k].1
                );
            }
            k += 1;
        }
    }
    assert!(
        stderr.contains("live filter outputs equal the offline filter's"),
        "{stderr}"
    );
    // Latency sanity, generous: a polling loop or a sleep on the hot path would miss it.
    let line = stderr
        .lines()
        .find(|l| l.contains("prediction after its event"))
        .unwrap();
    let p50: f64 = line
        .split("p50 ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(p50 < 20_000.0, "median hop latency {p50} µs: {line}");
    // The graph is gone.
    wait_all_gone(&pids_in(&stderr), Duration::from_secs(5));
}

/// A launched simulated session that outlasts its test (one participant, 50 episodes in real
/// time) in its own domain, once its graph is ready.
fn long_session(test: &str) -> (String, Launch) {
    let d = domain(test);
    let sim = repo().join("launch/sim.toml");
    let args = [
        "--domain",
        &d,
        "--participants",
        "1",
        "--episodes",
        "50",
        "--speed",
        "1",
    ];
    let mut launch = Launch::start(&[&[p(&sim)], &args[..]].concat());
    launch.wait_for("graph ready", Duration::from_secs(30));
    (d, launch)
}

#[test]
fn a_killed_process_comes_back_and_ctrl_c_stops_the_graph_in_order() {
    let (_, mut launch) = long_session("restart");
    let pids = launch.pids();
    assert_eq!(pids.len(), 5, "{pids:?}");
    let (_, board) = pids.iter().find(|(n, _)| n == "board").cloned().unwrap();
    kill(board, 9);
    let restarted = launch.wait_for("restarted board", Duration::from_secs(10));
    assert!(restarted.contains("pid"), "{restarted}");
    let all = launch.pids();
    assert_eq!(all.len(), 6, "{all:?}");
    // Ctrl-C.
    kill(launch.child.id(), 2);
    let (code, stderr) = launch.finish(Duration::from_secs(30));
    assert_eq!(code, Some(130), "{stderr}");
    assert!(
        stderr.contains("died") && stderr.contains("restarting"),
        "{stderr}"
    );
    assert!(
        stderr.contains("interrupted; the graph is stopped"),
        "{stderr}"
    );
    wait_all_gone(&all, Duration::from_secs(5));
}

#[test]
fn killing_the_launcher_leaves_no_process_behind() {
    let (d, mut launch) = long_session("orphans");
    let pids = launch.pids();
    assert_eq!(pids.len(), 5);
    launch.child.kill().unwrap();
    let _ = launch.child.wait();
    wait_all_gone(&pids, Duration::from_secs(5));
    // What the killed graph left in shared memory is cleaned (the next launcher does it too),
    // and `aware clean` counts every file that went.
    let left = common::domain_files(&d);
    assert!(left > 0, "a killed graph leaves shared memory behind");
    let out = aware(&["clean", "--domain", &d]);
    assert!(out.status.success(), "{}", both(&out));
    assert_eq!(common::domain_files(&d), 0);
    assert!(
        text(&out.stdout).contains(&format!("domain {d}: removed {left} files")),
        "{left} files: {}",
        both(&out)
    );
}

#[test]
fn a_required_process_that_cannot_be_kept_alive_stops_the_graph() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("dies.toml");
    std::fs::write(
        &file,
        "[experiment]\nparticipants = 1\nepisodes = 50\n\n\
         [[process]]\nname = \"task-server\"\nservice = \"task-server\"\n\n\
         [[process]]\nname = \"flaky\"\nexec = \"false\"\nrestart = { on_failure = { max_restarts = 1, backoff_ms = 10 } }\n",
    )
    .unwrap();
    let d = domain("dies");
    let launch = Launch::start(&[p(&file), "--domain", &d]);
    let (code, stderr) = launch.finish(Duration::from_secs(30));
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("restarting in 10 ms (1 of 1)"), "{stderr}");
    assert!(
        stderr.contains("required process flaky died (exit code 1) and cannot be kept alive"),
        "{stderr}"
    );
    wait_all_gone(&pids_in(&stderr), Duration::from_secs(5));
}

/// `aware launch` arguments of a short simulated session in domain `d`: one participant, two
/// episodes, no habituation, at a hundred times real time.
fn short_session(d: &str) -> Vec<String> {
    short_session_of(p(&repo().join("launch/sim.toml")), d)
}

/// The same of the launch file `file`.
fn short_session_of(file: &str, d: &str) -> Vec<String> {
    [
        file,
        "--domain",
        d,
        "--participants",
        "1",
        "--episodes",
        "2",
    ]
    .into_iter()
    .chain(["--habituation", "0", "--speed", "100"])
    .map(String::from)
    .collect()
}

#[test]
fn two_graphs_on_one_machine_do_not_see_each_other() {
    let args = short_session;
    let (a, b) = (domain("twin-a"), domain("twin-b"));
    let la = args(&a);
    let lb = args(&b);
    let first = Launch::start(&la.iter().map(String::as_str).collect::<Vec<_>>());
    let second = Launch::start(&lb.iter().map(String::as_str).collect::<Vec<_>>());
    for launch in [first, second] {
        let (code, stderr) = launch.finish(Duration::from_secs(60));
        assert_eq!(code, Some(0), "{stderr}");
        // Each saw exactly its own two episodes.
        assert!(stderr.contains("session: 2 episodes"), "{stderr}");
        assert!(stderr.contains("the filter answered"), "{stderr}");
    }
}

#[test]
fn aware_clean_beside_a_starting_graph_leaves_it_alone() {
    // A clean of the domain while its graph starts (before any of its processes lives) used
    // to remove the files the launcher had just made.
    let d = domain("cleaned");
    let args = short_session(&d);
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let cleaner = {
        let (done, d) = (done.clone(), d.clone());
        std::thread::spawn(move || {
            let mut refused = 0;
            while !done.load(std::sync::atomic::Ordering::Relaxed) {
                let out = aware(&["clean", "--domain", &d]);
                refused += usize::from(both(&out).contains("is held by"));
            }
            refused
        })
    };
    let launch = Launch::start(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let (code, stderr) = launch.finish(Duration::from_secs(60));
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    let refused = cleaner.join().unwrap();
    assert_eq!(code, Some(0), "{stderr}");
    assert!(stderr.contains("session: 2 episodes"), "{stderr}");
    assert!(refused > 0, "no clean ran while the graph held its domain");
}

#[test]
fn bad_launch_files_are_refused_with_file_line_and_key_before_anything_starts() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("[experiment]\nspeeed = 2\n", "unknown field `speeed`"),
        (
            "[[process]]\nname = \"a\"\nservice = \"task-server\"\n[[process]]\nname = \"a\"\nservice = \"belief\"\n",
            "bad.toml:5: process name \"a\" is used twice (first at line 2)",
        ),
        (
            "[[process]]\nname = \"driver\"\nexec = \"./no-such-driver\"\n",
            "bad.toml:3: exec = \"./no-such-driver\": no such executable",
        ),
        (
            "[[process]]\nname = \"x\"\nservice = \"plotter\"\n",
            "bad.toml:3: service = \"plotter\" is not a built-in service",
        ),
        (
            "[[process]]\nname = \"ts\"\nservice = \"task-server\"\nrestart = { on_failure = { max_restarts = 1 } }\n",
            "bad.toml:2: the task-server cannot be restarted",
        ),
        (
            "[[process]]\nname = \"ts\"\nservice = \"task-server\"\npriority = 100\n",
            "bad.toml:4: priority = 100: a SCHED_FIFO priority is 1 to 99",
        ),
        (
            "[[process]]\nname = \"ts\"\nservice = \"task-server\"\ncpus = [4096]\n",
            "bad.toml:4: cpus: CPU 4096 is not one this launcher may use",
        ),
        (
            "[[process]]\nname = \"ts\"\nservice = \"task-server\"\ncpus = []\n",
            "bad.toml:4: cpus = []: name at least one CPU",
        ),
        (
            "[[process]]\nname = \"belief\"\nservice = \"belief\"\nconfig = { prior = \"no-such-prior.json\" }\n",
            "cannot read the prior no-such-prior.json",
        ),
        (
            "[[process]]\nname = \"p\"\nexec = \"true\"\npublishes = [\"lab/p\"]\nneeds = [\"lab/q\"]\n\
             [[process]]\nname = \"q\"\nexec = \"true\"\npublishes = [\"lab/q\"]\nneeds = [\"lab/p\"]\n",
            "the required services form a cycle: p (line 2) -> q (line 7) -> p (line 2)",
        ),
    ];
    for (text, expected) in cases {
        let file = dir.path().join("bad.toml");
        std::fs::write(&file, text).unwrap();
        let out = aware(&["launch", p(&file)]);
        let err = both(&out);
        assert_eq!(out.status.code(), Some(1), "{text}: {err}");
        assert!(
            err.contains(expected),
            "{err:?} should contain {expected:?}"
        );
        assert!(err.contains("bad.toml"), "{err}");
        assert!(!err.contains("  started "), "nothing starts: {err}");
    }
    // The unknown key is reported with its line.
    std::fs::write(
        dir.path().join("bad.toml"),
        "[experiment]\nseed = 1\nspeeed = 2\n",
    )
    .unwrap();
    let out = aware(&["launch", p(&dir.path().join("bad.toml"))]);
    let err = both(&out);
    assert!(err.contains("line 3"), "{err}");
}

#[test]
fn dry_run_and_graph_show_who_publishes_and_subscribes_what() {
    let out = aware(&["launch", p(&repo().join("launch/sim.toml")), "--dry-run"]);
    assert!(out.status.success());
    let shown = text(&out.stdout);
    assert!(
        shown.contains("aware/task/events") && shown.contains("aware.TaskEvent.v1"),
        "{shown}"
    );
    assert!(
        shown.contains("subscribed by board, arm, belief, arbiter, launcher"),
        "{shown}"
    );
    let dot = aware(&["graph", p(&repo().join("launch/lab.toml"))]);
    let dot = text(&dot.stdout);
    assert!(dot.starts_with("digraph aware"), "{dot}");
    assert!(
        dot.contains("\"task-server\" -> \"aware/task/events\""),
        "{dot}"
    );
    assert!(dot.contains("\"aware/task/screen\" -> \"board\""), "{dot}");
    // Where each process runs, when the launch file says.
    let out = aware(&[
        "launch",
        p(&repo().join("launch/low-latency.toml")),
        "--dry-run",
    ]);
    assert!(out.status.success());
    let shown = text(&out.stdout);
    assert!(
        shown.contains("runs on:    CPUs [0], SCHED_FIFO 12"),
        "{shown}"
    );
    assert_eq!(shown.matches("runs on:").count(), 4, "{shown}");
    // A recorder added to that graph runs on the cores it leaves free.
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let out = aware(&[
        "launch",
        p(&repo().join("launch/low-latency.toml")),
        "--record",
        "unused.mcap",
        "--dry-run",
    ]);
    assert!(out.status.success(), "{}", both(&out));
    let shown = text(&out.stdout);
    // The recorder starts last: its block runs to the list of services.
    let recorder = shown.split("  recorder ").nth(1).unwrap_or_default();
    let recorder = recorder.split("\nservices:").next().unwrap_or_default();
    if cpus >= 2 {
        assert!(recorder.contains("runs on:    CPUs [1"), "{shown}");
    }
}

/// A lab's bridge, scripted: it speaks the line protocol on the launcher's stdin/stdout and
/// plays a whole episode by asking for the state before every press.
#[test]
fn the_line_protocol_board_plays_an_episode() {
    use std::io::Write;
    let d = domain("lines");
    let mut launch = Launch::start_piped(&[
        p(&repo().join("launch/lab.toml")),
        "--domain",
        &d,
        "--participants",
        "1",
        "--episodes",
        "1",
        "--habituation",
        "0",
        "--speed",
        "10",
    ]);
    let mut stdin = launch.child.stdin.take().unwrap();
    let stdout = BufReader::new(launch.child.stdout.take().unwrap());
    let (tx, rx) = mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in stdout.lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut seen = Vec::new();
    let mut next_line = |needles: &[&str]| -> String {
        loop {
            match rx.recv_timeout(Duration::from_secs(30)) {
                Ok(l) => {
                    seen.push(l.clone());
                    if needles.iter().any(|n| l.contains(n)) {
                        return l;
                    }
                }
                Err(_) => panic!(
                    "no {needles:?} on stdout within 30 s; stdout so far: {seen:?}; {}",
                    launch.said()
                ),
            }
        }
    };
    next_line(&["episode 1 0 start"]);
    std::thread::sleep(Duration::from_millis(400)); // the preview (3 s at x10)
    writeln!(stdin, "press white").unwrap(); // a bad line is reported on stderr and skipped
    stdin.write_all(b"press \xffred\n").unwrap(); // so is one that is not UTF-8
    let mut presses = 0;
    let end = loop {
        writeln!(stdin, "hold state").unwrap();
        let screen = next_line(&["screen state", "episode 1 0 end"]);
        if screen.contains("end") {
            break screen;
        }
        writeln!(stdin, "release state").unwrap();
        if screen.contains("turn=human") {
            let next = screen.split("next=").nth(1).unwrap();
            let colour = next.split(',').next().unwrap();
            writeln!(stdin, "press {colour}").unwrap();
            presses += 1;
        } else {
            let heard = next_line(&["sound", "episode 1 0 end"]);
            if heard.contains("end") {
                break heard;
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(end.contains("mistakes=0"), "{end}");
    assert!(presses >= 1);
    drop(stdin);
    let (code, stderr) = launch.finish(Duration::from_secs(30));
    assert_eq!(code, Some(0), "{stderr}");
    assert!(
        stderr.contains("board: stdin line 1: unknown button \"white\""),
        "{stderr}"
    );
    assert!(
        stderr.contains("board: stdin line 2: not valid UTF-8; skipped"),
        "{stderr}"
    );
    assert!(
        stderr.contains("session: 1 episode (1 recorded) of 1 participant"),
        "{stderr}"
    );
}

/// A neighbour's samples are rejected with their source: a press from a node that is not the
/// graph's board, well-formed or with an out-of-range field, never reaches the task server,
/// which names the intruder; the graph goes on. (A bad field from the board itself is dropped
/// by the task server's step: its unit tests.) A task loaded from a file is played in every
/// episode.
#[test]
fn a_foreign_publisher_is_rejected_with_its_source_and_a_task_file_is_played() {
    use aware_interfaces::messages::{ButtonInput, ButtonMsg};
    let dir = tempfile::tempdir().unwrap();
    let task = dir.path().join("task.json");
    let out = aware(&["task", "generate", "--seed", "11", "-o", p(&task)]);
    assert!(out.status.success());
    let file = dir.path().join("fixed.toml");
    let sim = std::fs::read_to_string(repo().join("launch/sim.toml")).unwrap();
    let fixed = sim.replace(
        "name = \"task-server\"       # the sequencer: owns the rules and the one event stream\nservice = \"task-server\"",
        &format!("name = \"task-server\"\nservice = \"task-server\"\nconfig = {{ task_file = {:?} }}", p(&task)),
    );
    assert_ne!(fixed, sim, "the launch file was patched");
    std::fs::write(&file, fixed).unwrap();
    let log = dir.path().join("live.jsonl");
    let d = domain("badmsg");
    let mut launch = Launch::start(&[
        p(&file),
        "--domain",
        &d,
        "--participants",
        "1",
        "--episodes",
        "3",
        "--habituation",
        "0",
        "--speed",
        "20",
        "--log",
        p(&log),
    ]);
    launch.wait_for("graph ready", Duration::from_secs(30));
    // Board messages from this test's own node in the graph's domain: a press of every
    // colour (one is the next button) and one with colour 42.
    let rt = aware_runtime::Runtime::new("intruder", &d).unwrap();
    let buttons = rt
        .publisher(aware_interfaces::services::BOARD_BUTTONS)
        .unwrap();
    for colour in aware_core::task::Colour::ALL {
        buttons
            .send(ButtonMsg::new(0, 0, ButtonInput::Press(colour)))
            .unwrap();
    }
    let mut bad = ButtonMsg::new(0, 0, ButtonInput::Press(aware_core::task::Colour::Red));
    bad.colour = 42;
    buttons.send(bad).unwrap();
    let line = launch.wait_for("rejected a sample from", Duration::from_secs(10));
    assert!(line.contains("node \"intruder\" (pid "), "{line}");
    assert!(line.contains("aware/board/buttons"), "{line}");
    assert!(line.contains("it admits board"), "{line}");
    launch.wait_for("rejected=3", Duration::from_secs(10));
    drop(buttons);
    drop(rt);
    let (code, stderr) = launch.finish(Duration::from_secs(60));
    assert_eq!(code, Some(0), "{stderr}");
    assert!(!stderr.contains("dropped a message"), "{stderr}");
    let loaded = read_log_file(&log);
    assert_eq!(loaded.episodes.len(), 3);
    let expected = aware_core::generate::generate_task(11, &Default::default()).unwrap();
    for ep in &loaded.episodes {
        assert_eq!(ep.task, expected);
    }
}

/// The latency harness end to end, with generous bounds: nothing is lost, and the median
/// board-to-assessment time stays far below what a polling loop or a sleep on the hot path
/// would give (the benchmark itself prints the real figures); also with the board behind a
/// Zenoh bridge in a second domain, measured from its true stamps.
#[test]
fn the_latency_harness_loses_nothing_and_has_no_sleep_on_the_hot_path() {
    let dir = tempfile::tempdir().unwrap();
    let chart = dir.path().join("latency.svg");
    let bench = |extra: &[&str]| {
        let mut args = vec![
            "bench", "latency", "--events", "160", "--rate", "100", "--pings", "100", "--rounds",
            "2", "--fused", "--record", "--paper", "--bridge", "--json", "--plot",
        ];
        args.push(p(&chart));
        args.extend_from_slice(extra);
        aware(&args)
    };
    // Real-time priorities where this machine allows them; where not, the refusal says why.
    let mut out = bench(&["--realtime"]);
    let mut realtime = true;
    if !out.status.success() {
        let err = both(&out);
        assert!(err.contains("CAP_SYS_NICE"), "{err}");
        out = bench(&[]);
        realtime = false;
    }
    assert!(out.status.success(), "{}", both(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let runs = v["runs"].as_array().unwrap();
    // Plain, the paper's filter, fused, recorded, fused and recorded, behind the bridge; and
    // each again at real-time priorities.
    assert_eq!(runs.len(), if realtime { 12 } else { 6 });
    assert_eq!(
        runs.iter().filter(|r| r["paper"] == true).count(),
        runs.len() / 6
    );
    let bridged: Vec<&serde_json::Value> = runs.iter().filter(|r| r["bridge"] == true).collect();
    assert_eq!(bridged.len(), runs.len() / 6);
    for run in &bridged {
        // Every press paired with the board's own stamp: the bridge's clock estimate is off by
        // at most its clock reading's round trip (well under a millisecond on loopback).
        let off = run["clock_error_us"]["p50"].as_f64().unwrap();
        assert!(off.abs() < 5_000.0, "{run}");
    }
    let added = v["bridge_added_us"].as_array().unwrap();
    assert_eq!(added.len(), bridged.len(), "{v}");
    assert!(added.iter().all(|a| a["p50"].as_f64().is_some()), "{v}");
    assert!(
        runs.iter()
            .any(|r| r["recorded"] == true && r["fused"] == true)
    );
    for run in runs {
        assert_eq!(run["placement"], "together");
        // Two rounds of 80 presses each, pooled. (100 presses a second: in a debug build the
        // adaptive filter, in the belief process and again in the arbiter, all on one core,
        // would fall behind 500 and the queue, not the hot path, would be measured.)
        assert_eq!(run["presses"], 160, "{run}");
        assert_eq!(run["lost"]["events"], 0);
        assert_eq!(run["lost"]["predictions"], 0);
        assert_eq!(run["lost"]["assessments"], 0);
        let stages = run["stages"].as_array().unwrap();
        assert_eq!(stages.len(), 4);
        let assessment = stages
            .iter()
            .find(|s| s["stage"].as_str().unwrap().starts_with("arbiter"))
            .unwrap();
        assert_eq!(assessment["n"], 160);
        let p50 = assessment["p50_us"].as_f64().unwrap();
        assert!(
            p50 > 0.0 && p50 < 20_000.0,
            "median board-to-assessment {p50} µs in {run}"
        );
    }
    assert!(runs.iter().any(|r| r["fused"] == true));
    // The distributions, drawn.
    let svg = std::fs::read_to_string(&chart).unwrap();
    assert!(svg.contains("board → SA assessment"), "{svg:.200}");
    assert!(chart.with_extension("png").metadata().unwrap().len() > 1000);
    for floor in [
        "unix_datagram",
        "iceoryx2_event",
        "iceoryx2_event_across_cores",
        "zenoh_loopback",
    ] {
        assert!(
            v["floor_one_way_us"][floor]["p50"].as_f64().unwrap() > 0.0,
            "{floor}: {v}"
        );
    }
}

/// The low-latency layout runs a real session where SCHED_FIFO is allowed, and where it is not,
/// the launch stops before the session with the reason.
#[test]
fn the_low_latency_launch_file_runs_a_session_or_says_why_not() {
    let d = domain("low-latency");
    let out = aware(&[
        "launch",
        p(&repo().join("launch/low-latency.toml")),
        "--domain",
        &d,
        "--participants",
        "1",
        "--habituation",
        "0",
        "--episodes",
        "2",
        "--speed",
        "100",
    ]);
    let err = both(&out);
    if out.status.success() {
        assert!(err.contains("session: 2 episodes"), "{err}");
    } else {
        assert!(err.contains("CAP_SYS_NICE"), "{err}");
    }
}

/// A task server stopped from outside before the session ended is a failure, not an end.
#[test]
fn a_task_server_killed_mid_session_stops_the_graph_with_an_error() {
    let (_, launch) = long_session("ts-killed");
    let pids = launch.pids();
    let (_, server) = pids
        .iter()
        .find(|(n, _)| n == "task-server")
        .cloned()
        .unwrap();
    kill(server, 15);
    let (code, stderr) = launch.finish(Duration::from_secs(30));
    assert_eq!(code, Some(1), "{stderr}");
    assert!(
        stderr.contains("required process task-server died (")
            && stderr.contains("cannot be kept alive"),
        "{stderr}"
    );
    wait_all_gone(&pids, Duration::from_secs(5));
}

#[test]
fn a_second_launch_into_a_domain_in_use_is_refused_naming_the_running_launcher() {
    let (d, launch) = long_session("in-use");
    let out = aware(&["launch", p(&repo().join("launch/sim.toml")), "--domain", &d]);
    assert!(!out.status.success(), "{}", both(&out));
    let expected = format!(
        "domain {d} is in use: its launcher runs as pid {}",
        launch.child.id()
    );
    assert!(text(&out.stderr).contains(&expected), "{}", both(&out));
    // The running graph goes on, its files untouched by the refused one.
    assert!(common::alive(launch.child.id()));
    let pids = launch.pids();
    kill(launch.child.id(), 2);
    let (code, stderr) = launch.finish(Duration::from_secs(30));
    assert_eq!(code, Some(130), "{stderr}");
    wait_all_gone(&pids, Duration::from_secs(5));
}

/// `launch/sim.toml` with a restart policy for the filter too, in `dir`.
fn sim_restarting_the_filter(dir: &std::path::Path) -> std::path::PathBuf {
    let sim = std::fs::read_to_string(repo().join("launch/sim.toml")).unwrap();
    let policy = "restart = { on_failure = { max_restarts = 3, backoff_ms = 200 } }";
    let with = sim.replacen(
        "service = \"belief\"\n",
        &format!("service = \"belief\"\n{policy}\n"),
        1,
    );
    assert_ne!(with, sim);
    let path = dir.join("restarting.toml");
    std::fs::write(&path, with).unwrap();
    path
}

/// Starts a session of seven episodes (one of habituation) at speed 20 from `file` in its own
/// domain, sends `victim` the signal `sig` once the first episode is over, and returns the
/// launch.
fn signal_during_the_second_episode(
    test: &str,
    file: &std::path::Path,
    victim: &str,
    sig: i32,
) -> Launch {
    let d = domain(test);
    let args = [
        p(file),
        "--domain",
        &d,
        "--participants",
        "1",
        "--episodes",
        "6",
        "--habituation",
        "1",
        "--speed",
        "20",
    ];
    let mut launch = Launch::start(&args);
    launch.wait_for("graph ready", Duration::from_secs(60));
    // The line of episode 1 comes with the second episode's first event.
    launch.wait_for("episode 1/7", Duration::from_secs(120));
    let (_, pid) = launch
        .pids()
        .into_iter()
        .find(|(n, _)| n == victim)
        .unwrap();
    kill(pid, sig);
    launch
}

/// [`signal_during_the_second_episode`] with SIGKILL, then waits for the launcher to restart
/// the victim.
fn kill_during_the_second_episode(test: &str, file: &std::path::Path, victim: &str) -> Launch {
    let mut launch = signal_during_the_second_episode(test, file, victim, 9);
    launch.wait_for(&format!("restarted {victim}"), Duration::from_secs(30));
    launch
}

#[test]
fn a_filter_restarted_mid_session_answers_again_from_the_next_episode_and_the_loss_fails_the_session()
 {
    let dir = tempfile::tempdir().unwrap();
    let file = sim_restarting_the_filter(dir.path());
    let launch = kill_during_the_second_episode("belief-restart", &file, "belief");
    let pids = launch.pids();
    let (code, stderr) = launch.finish(Duration::from_secs(300));
    // The session ran to its end, and says what the restart cost.
    assert!(stderr.contains("episode 7/7"), "{stderr}");
    assert_eq!(code, Some(1), "{stderr}");
    let lost = stderr
        .lines()
        .find(|l| l.contains("outputs lost: the filter answered"))
        .unwrap_or_else(|| panic!("{stderr}"));
    // "... the filter answered N of M events": the restarted filter answered again after the
    // episode it joined, so it lost far less than the rest of the session.
    let numbers: Vec<u64> = lost
        .split("answered ")
        .nth(1)
        .unwrap()
        .split(|c: char| !c.is_ascii_digit())
        .filter(|s| !s.is_empty())
        .take(2)
        .map(|s| s.parse().unwrap())
        .collect();
    let (answered, events) = (numbers[0], numbers[1]);
    assert!(
        answered < events && answered * 2 > events,
        "{answered} of {events}: {stderr}"
    );
    wait_all_gone(&pids, Duration::from_secs(5));
}

#[test]
fn aware_domains_and_aware_topic_look_at_a_running_graph_from_outside() {
    let d = domain("listed");
    let mut launch = Launch::start(&[
        "launch/sim.toml",
        "--domain",
        &d,
        "--participants",
        "1",
        "--episodes",
        "40",
        "--habituation",
        "0",
    ]);
    launch.wait_for(
        &format!("attach: aware record --domain {d}"),
        Duration::from_secs(60),
    );
    let out = aware(&["domains", "--json"]);
    assert!(out.status.success(), "{}", both(&out));
    let listed: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let ours = listed["domains"]
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["domain"] == d.as_str())
        .unwrap_or_else(|| panic!("{listed}"))
        .clone();
    assert_eq!(ours["running"], true);
    let names: Vec<&str> = ours["processes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    for (name, pid) in launch.pids() {
        let at = ours["processes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == name.as_str())
            .unwrap_or_else(|| panic!("{name} not in {names:?}"));
        assert_eq!(at["pid"], pid, "{ours}");
    }
    assert!(names.contains(&"launcher"), "{names:?}");
    // The topic tools on the same graph: the sequenced stream has its one publisher and the
    // graph's subscribers; echo prints named JSON lines; hz finds the events flowing.
    let list = aware(&["topic", "list", "--domain", &d, "--json"]);
    assert!(list.status.success(), "{}", both(&list));
    let list: serde_json::Value = serde_json::from_slice(&list.stdout).unwrap();
    let events = list["topics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["topic"] == "aware/task/events")
        .unwrap_or_else(|| panic!("{list}"));
    assert_eq!(events["publishers"], 1, "{list}");
    assert!(events["subscribers"].as_u64().unwrap() >= 4, "{list}");
    let echo_events = |extra: &[&str]| {
        let mut args = vec!["topic", "echo", "aware/task/events", "--domain", &d];
        args.extend_from_slice(extra);
        aware(&args)
    };
    let echo = echo_events(&["-n", "3"]);
    assert!(echo.status.success(), "{}", both(&echo));
    let lines: Vec<serde_json::Value> = common::text(&echo.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3, "{}", both(&echo));
    assert!(
        lines
            .iter()
            .all(|l| l["seq"].is_u64() && l["t_ns"].is_u64() && l["kind"].is_string()),
        "named: {lines:?}"
    );
    // The wire form on request: codes as numbers.
    let wire = echo_events(&["-n", "1", "--wire"]);
    assert!(wire.status.success(), "{}", both(&wire));
    let line: serde_json::Value =
        serde_json::from_str(common::text(&wire.stdout).lines().next().unwrap()).unwrap();
    assert!(line["kind"].is_u64() && line["colour"].is_u64(), "{line}");
    // One topic in detail: who publishes and subscribes (by node and pid), its history, the
    // fields of its named form.
    let info = aware(&[
        "topic",
        "info",
        "aware/task/events",
        "--domain",
        &d,
        "--json",
    ]);
    assert!(info.status.success(), "{}", both(&info));
    let info: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(info["publishers"][0]["node"], "task-server", "{info}");
    assert!(info["publishers"][0]["pid"].as_u64().unwrap() > 0, "{info}");
    let subscribers: Vec<&str> = info["subscribers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["node"].as_str().unwrap())
        .collect();
    for node in ["belief", "arbiter", "launcher"] {
        assert!(subscribers.contains(&node), "{node}: {info}");
    }
    assert_eq!(info["history"], 1024);
    assert!(
        info["fields"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f == "colour"),
        "{info}"
    );
    // iceoryx2's own tools: the domain's configuration as their config file.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("config/iceoryx2.toml");
    let written = aware(&["iox2-config", &d, "-o", p(&file)]);
    assert!(written.status.success(), "{}", both(&written));
    let config: toml::Table = std::fs::read_to_string(&file).unwrap().parse().unwrap();
    assert_eq!(
        config["global"]["prefix"].as_str(),
        Some(format!("aware_{d}_").as_str())
    );
    let hz = aware(&[
        "topic",
        "hz",
        "aware/task/events",
        "--domain",
        &d,
        "--seconds",
        "2",
    ]);
    let said = common::text(&hz.stdout);
    let rate: f64 = said
        .split(": ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|r| r.parse().ok())
        .unwrap_or_else(|| panic!("{}", both(&hz)));
    assert!(rate > 1.0, "{}", both(&hz));
    let unknown = aware(&["topic", "echo", "aware/nope", "--domain", &d]);
    assert_eq!(unknown.status.code(), Some(1));
    assert!(
        both(&unknown).contains("aware/task/events"),
        "{}",
        both(&unknown)
    );
    let text = aware(&["domains"]);
    assert!(
        common::text(&text.stdout).contains(&format!("{d}: launcher pid")),
        "{}",
        both(&text)
    );
    let pids = launch.pids();
    kill(launch.child.id(), 2);
    let (code, stderr) = launch.finish(Duration::from_secs(60));
    assert_eq!(code, Some(130), "{stderr}");
    wait_all_gone(&pids, Duration::from_secs(5));
}

#[test]
fn a_filter_that_stops_answering_is_killed_and_restarted_and_the_loss_fails_the_session() {
    // SIGSTOP: alive, but deaf. The watchdog kills it once it owes answers for 5 s, its
    // restart policy brings it back, and it answers again from the next event.
    let dir = tempfile::tempdir().unwrap();
    let file = sim_restarting_the_filter(dir.path());
    let mut launch = signal_during_the_second_episode("belief-deaf", &file, "belief", 19); // SIGSTOP
    launch.wait_for("belief has not answered for", Duration::from_secs(60));
    launch.wait_for("restarted belief", Duration::from_secs(30));
    let pids = launch.pids();
    let (code, stderr) = launch.finish(Duration::from_secs(300));
    assert!(
        stderr.contains("belief died (killed: it stopped answering)")
            && stderr.contains("episode 7/7")
            && stderr.contains("outputs lost: the filter answered"),
        "{stderr}"
    );
    assert_eq!(code, Some(1), "{stderr}");
    wait_all_gone(&pids, Duration::from_secs(5));
}

#[test]
fn a_board_or_arm_restarted_mid_episode_picks_up_the_episode_from_the_stream_and_the_session_ends()
{
    // The restarted process gets the running episode's task and events as the past (the task
    // server hands its history to whoever announces itself ready), catches up, and its
    // participant or robot goes on: every episode ends, nothing the filter answers is lost.
    for victim in ["board", "arm"] {
        let sim = repo().join("launch/sim.toml");
        let launch = kill_during_the_second_episode(&format!("{victim}-rejoin"), &sim, victim);
        let pids = launch.pids();
        let (code, stderr) = launch.finish(Duration::from_secs(300));
        assert_eq!(code, Some(0), "{stderr}");
        assert!(
            stderr.contains("episode 7/7") && stderr.contains("(0 missing)"),
            "{stderr}"
        );
        assert!(!stderr.contains("stalled"), "{stderr}");
        wait_all_gone(&pids, Duration::from_secs(5));
    }
}

/// The live Foxglove view, as the Foxglove app meets it: a WebSocket client speaking the
/// SDK's protocol (`foxglove.sdk.v1`) finds every topic advertised as a JSON channel with its
/// named schema, subscribes to the events, and receives them named and without a gap until
/// the session's last one; and the belief drawn on the task, as PNG images.
#[test]
fn the_foxglove_view_serves_every_topic_named_to_a_websocket_client() {
    use tungstenite::client::IntoClientRequest;
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let d = domain("foxglove");
    let sim = repo().join("launch/sim.toml");
    let mut args = vec![p(&sim)];
    args.extend(common::one_person(&d, "4"));
    let port_text = port.to_string();
    args.extend(["--speed", "5", "--foxglove", &port_text]);
    let mut launch = Launch::start(&args);
    launch.wait_for("graph ready", Duration::from_secs(60));
    let mut request = format!("ws://127.0.0.1:{port}/")
        .into_client_request()
        .unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, _) = tungstenite::connect(request).expect("the view accepts a client");
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_mut() {
        s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    }
    // The advertisements: every topic but the ready messages, JSON with its named schema.
    let mut channels: Vec<serde_json::Value> = Vec::new();
    let mut server_info = false;
    while channels.len() < 12 {
        let msg = ws.read().expect("advertisements arrive");
        let tungstenite::Message::Text(text) = msg else {
            continue;
        };
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        match v["op"].as_str() {
            Some("serverInfo") => server_info = true,
            Some("advertise") => channels.extend(v["channels"].as_array().unwrap().iter().cloned()),
            _ => {}
        }
    }
    assert!(server_info);
    let events = channels
        .iter()
        .find(|c| c["topic"] == "/aware/task/events")
        .unwrap_or_else(|| panic!("{channels:?}"));
    assert_eq!(events["encoding"], "json");
    assert_eq!(events["schemaName"], "aware.TaskEvent.v1");
    assert!(events["schema"].as_str().unwrap().contains("human_press"));
    assert!(!channels.iter().any(|c| c["topic"] == "/aware/launch/ready"));
    let figure = channels
        .iter()
        .find(|c| c["topic"] == "/aware/belief/figure")
        .unwrap_or_else(|| panic!("{channels:?}"));
    assert_eq!(figure["encoding"], "protobuf");
    assert_eq!(figure["schemaName"], "foxglove.CompressedImage");
    let subscribe = serde_json::json!({
        "op": "subscribe",
        "subscriptions": [
            { "id": 7, "channelId": events["id"] },
            { "id": 8, "channelId": figure["id"] },
        ],
    });
    ws.send(tungstenite::Message::Text(subscribe.to_string().into()))
        .unwrap();
    // Message data: opcode 1, the subscription (u32), the log time (u64), the JSON.
    let mut seqs = Vec::new();
    let mut kinds = std::collections::BTreeSet::new();
    let mut figures = 0;
    loop {
        let msg = match ws.read() {
            Ok(m) => m,
            Err(e) => panic!("the view stopped before the session's end: {e}; {kinds:?}"),
        };
        let tungstenite::Message::Binary(data) = msg else {
            continue;
        };
        assert_eq!(data[0], 1, "message data");
        let subscription = u32::from_le_bytes(data[1..5].try_into().unwrap());
        if subscription == 8 {
            // A CompressedImage (protobuf) holding the PNG: kept for a person to look at.
            let png = &data[13..];
            let at = png
                .windows(4)
                .position(|w| w == b"\x89PNG")
                .expect("the image is a PNG");
            assert!(png.windows(6).any(|w| w == b"belief"), "its frame id");
            if figures == 0 {
                let keep = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"));
                std::fs::write(keep.join("foxglove-belief.png"), &png[at..]).unwrap();
            }
            figures += 1;
            continue;
        }
        assert_eq!(subscription, 7);
        let v: serde_json::Value = serde_json::from_slice(&data[13..]).unwrap();
        seqs.push(v["seq"].as_u64().unwrap());
        let kind = v["kind"].as_str().unwrap().to_string();
        let last = kind == "episode_end" && v["episode"] == 3;
        kinds.insert(kind);
        if last {
            break;
        }
    }
    assert!(
        seqs.windows(2).all(|w| w[1] == w[0] + 1),
        "no gap after subscribing: {seqs:?}"
    );
    for kind in ["human_press", "transition", "episode_end"] {
        assert!(kinds.contains(kind), "{kind}: {kinds:?}");
    }
    assert!(figures >= 4, "{figures} drawings of the belief");
    drop(ws);
    let (code, stderr) = launch.finish(Duration::from_secs(60));
    assert_eq!(code, Some(0), "{stderr}");
    // The layout file opens these topics.
    let layout: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(repo().join("launch/foxglove-layout.json")).unwrap(),
    )
    .unwrap();
    let text = layout.to_string();
    for topic in [
        "/aware/task/events",
        "/aware/belief/prediction",
        "/aware/sa/assessment",
        "/aware/belief/figure",
    ] {
        assert!(text.contains(topic), "{topic}");
        assert!(channels.iter().any(|c| c["topic"] == topic), "{topic}");
    }
}

/// The session log at `path`, read.
fn read_log_file(path: &std::path::Path) -> aware_interfaces::log::LoadedLog {
    aware_interfaces::log::read_log(BufReader::new(std::fs::File::open(path).unwrap())).unwrap()
}

/// A TCP port of 127.0.0.1 that nothing listens on now (taken and given back).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The split launch files (launch/split/) in `dir`, with this test's site and port; `robot`
/// patches the robot's file further.
fn split_files(
    dir: &std::path::Path,
    site: &str,
    port: u16,
    robot: impl Fn(String) -> String,
) -> (std::path::PathBuf, std::path::PathBuf) {
    let patch = |name: &str| {
        let text = std::fs::read_to_string(repo().join("launch/split").join(name)).unwrap();
        let patched = text
            .replace("site = \"lab\"", &format!("site = {site:?}"))
            .replace("tcp/127.0.0.1:7447", &format!("tcp/127.0.0.1:{port}"));
        assert_ne!(patched, text, "{name} was patched");
        patched
    };
    let board = dir.join("board.toml");
    let robot_file = dir.join("robot.toml");
    std::fs::write(&board, patch("board.toml")).unwrap();
    std::fs::write(&robot_file, robot(patch("robot.toml"))).unwrap();
    (board, robot_file)
}

/// The tests' Python client of a session over Zenoh (tests/zenoh_client.py, eclipse-zenoh).
fn zenoh_client(port: u16, site: &str) -> Command {
    let mut c = common::python();
    c.arg(repo().join("tests/zenoh_client.py"));
    c.args([
        "--connect",
        &format!("tcp/127.0.0.1:{port}"),
        "--site",
        site,
    ]);
    c
}

/// The launcher's session line without its wall time: episodes, participants, events.
fn session_line(stderr: &str) -> String {
    let line = stderr
        .lines()
        .find(|l| l.starts_with("session: "))
        .unwrap_or_else(|| panic!("no session line:\n{stderr}"));
    let (head, tail) = line.split_once(" in ").unwrap();
    format!("{head} {}", tail.split_once(", ").unwrap().1)
}

#[test]
fn split_halves_over_zenoh_play_whole_episodes_and_a_python_client_reads_the_belief() {
    let dir = tempfile::tempdir().unwrap();
    let port = free_port();
    let site = format!("t{}split", std::process::id());
    // The robot's side also waits for the Python reader, so that it reads from the session's
    // first estimate however long Python takes to start on a loaded machine; only the board
    // is required (the reader leaves once it has read enough).
    let (board_file, robot_file) = split_files(dir.path(), &site, port, |s| {
        s.replace(
            "wait_for = [\"board\"]",
            "wait_for = [\"board\", \"python\"]\nrequired = [\"board\"]",
        )
    });
    let opts = [
        "--participants",
        "1",
        "--episodes",
        "3",
        "--habituation",
        "1",
        "--speed",
        "50",
    ];
    // The board's machine first: the robot's side begins the session once it is linked.
    let db = domain("split-board");
    let mut board_args = vec![p(&board_file), "--domain", &db];
    board_args.extend(opts);
    let mut board = Launch::start(&board_args);
    board.wait_for("graph ready", Duration::from_secs(30));
    // A Python client (eclipse-zenoh) on the robot's endpoint reads the named estimates.
    let reader = zenoh_client(port, &site)
        .args(["--estimates", "20", "--timeout", "90"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let dr = domain("split-robot");
    let log = dir.path().join("live.jsonl");
    let mut robot_args = vec![p(&robot_file), "--domain", &dr, "--log", p(&log)];
    robot_args.extend(opts);
    let robot = Launch::start(&robot_args);
    // The board's bridge dies during the session; its launcher restarts it, and it takes the
    // running episode from the robot's side again.
    board.wait_for("episode 2/4", Duration::from_secs(90));
    let bridge = board
        .pids()
        .into_iter()
        .find(|(n, _)| n == "zenoh")
        .unwrap()
        .1;
    kill(bridge, 9);
    let (code, robot_err) = robot.finish(Duration::from_secs(120));
    assert_eq!(code, Some(0), "{robot_err}");
    let (code, board_err) = board.finish(Duration::from_secs(60));
    assert_eq!(code, Some(0), "{board_err}");
    // The link came back, the board's side took the running episode again; whole episodes,
    // every event answered, the live filter equal to the offline one.
    for (err, needle) in [
        (&robot_err, "linked to [\"board\", \"python\"]"),
        (&robot_err, "lost the link to board"),
        (&robot_err, "the link to board is back after"),
        (&board_err, "zenoh died (signal 9); restarting"),
        (&board_err, "samples of the running episode from robot"),
        (&robot_err, "(0 missing)"),
        (&robot_err, "live filter outputs equal the offline filter's"),
        (&robot_err, "session: 4 episodes (3 recorded)"),
        (&board_err, "read the other side's experiment clock"),
        (&board_err, "no filter in this graph"),
    ] {
        assert!(err.contains(needle), "{needle}:\n{err}");
    }
    // The board's side saw the same session, in its own clock.
    assert_eq!(session_line(&board_err), session_line(&robot_err));
    // Nothing missing or refused (what the robot's side sent before the board's importer took
    // its link up came twice: from the running episode's past, and live; dropped).
    for err in [&robot_err, &board_err] {
        let done = err.lines().find(|l| l.contains("bridge done")).unwrap();
        assert!(
            done.contains(" gaps=0 ") && done.contains(" refused=0"),
            "{done}"
        );
    }
    let loaded = read_log_file(&log);
    assert_eq!(loaded.episodes.len(), 4);
    assert!(
        loaded.episodes.iter().all(|e| e
            .events
            .iter()
            .any(|x| matches!(x.event, aware_core::rules::Event::HumanPress { .. }))),
        "the remote board pressed in every episode"
    );
    let out = reader.wait_with_output().unwrap();
    let said: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}{}", text(&out.stdout), text(&out.stderr)));
    assert_eq!(said["finished"], true, "{said}");
    assert!(said["estimates"].as_u64().unwrap() >= 20, "{said}");
    let keys: Vec<&str> = said["estimate_keys"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k.as_str().unwrap())
        .collect();
    for k in ["alpha_s_mean", "p_edge_known", "p_state", "seq", "t_ns"] {
        assert!(keys.contains(&k), "{k}: {said}");
    }
    for s in said["p_state_sums"].as_array().unwrap() {
        assert!((s.as_f64().unwrap() - 1.0).abs() < 1e-6, "{said}");
    }
}

#[test]
fn a_python_board_over_zenoh_presses_and_leaves_and_a_lost_board_ends_the_session() {
    let dir = tempfile::tempdir().unwrap();
    let port = free_port();
    let site = format!("t{}py", std::process::id());
    // The robot's side waits for the Python client instead of a board machine.
    let (_, robot_file) = split_files(dir.path(), &site, port, |s| {
        s.replace("wait_for = [\"board\"]", "wait_for = [\"python\"]")
            .replace("link_timeout_ms = 10000", "link_timeout_ms = 1500")
    });
    let dr = domain("py-robot");
    let log = dir.path().join("live.jsonl");
    let start = |d: &str, log: Option<&std::path::Path>| {
        let mut args = vec![p(&robot_file), "--speed", "10"];
        args.extend(common::one_person(d, "3"));
        if let Some(log) = log {
            args.extend(["--log", p(log)]);
        }
        Launch::start(&args)
    };
    let client = |args: &[&str]| zenoh_client(port, &site).args(args).output().unwrap();
    let segments_before = zenoh_segments();
    let robot = start(&dr, Some(&log));
    let out = client(&["--press", "--timeout", "60"]);
    let said: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}{}", text(&out.stdout), text(&out.stderr)));
    let (code, stderr) = robot.finish(Duration::from_secs(60));
    assert_eq!(code, Some(0), "{stderr}");
    assert_eq!(said["finished"], true, "{said}\n{stderr}");
    assert_eq!(said["echoed"], true, "{said}");
    let colour = said["pressed"].as_str().unwrap().to_string();
    // The press reached the task server as the board's, and the leave ended the session
    // in its first episode.
    let loaded = read_log_file(&log);
    assert_eq!(loaded.episodes.len(), 1, "{stderr}");
    let pressed: Vec<String> = loaded.episodes[0]
        .events
        .iter()
        .filter_map(|e| match e.event {
            aware_core::rules::Event::HumanPress { colour, .. } => {
                Some(aware_interfaces::log::ColourName::from(colour))
            }
            _ => None,
        })
        .map(|c| {
            serde_json::to_value(c)
                .unwrap()
                .as_str()
                .unwrap()
                .to_string()
        })
        .collect();
    assert_eq!(pressed, [colour], "{stderr}");

    // A graph whose board never comes back: the session ends as when the person leaves.
    let dr2 = domain("py-lost");
    let robot = start(&dr2, None);
    let reader = client(&["--estimates", "1", "--timeout", "30"]);
    assert!(reader.status.success(), "{}", text(&reader.stderr));
    let (code, stderr) = robot.finish(Duration::from_secs(60));
    assert_eq!(code, Some(0), "{stderr}");
    assert!(stderr.contains("lost the link to python"), "{stderr}");
    assert!(
        stderr.contains("did not come back within 1.5 s: the person is taken to have left"),
        "{stderr}"
    );
    assert!(stderr.contains("session: 1 episode"), "{stderr}");
    // The client left no shared-memory segment of its Zenoh package behind.
    let left: Vec<String> = zenoh_segments()
        .difference(&segments_before)
        .cloned()
        .collect();
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
}

/// The Zenoh shared-memory segments in /dev/shm (`<hash>.zenoh`).
fn zenoh_segments() -> std::collections::BTreeSet<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.filter_map(|e| e.ok()?.file_name().into_string().ok())
                .filter(|n| n.ends_with(".zenoh"))
                .collect()
        })
        .unwrap_or_default()
}

/// A belief process whose filter names a population prior starts its people from it, as the
/// launcher's offline filter of the same config does: the live outputs equal the offline ones.
#[test]
fn a_belief_process_with_a_population_prior_equals_the_offline_filter_with_it() {
    let dir = tempfile::tempdir().unwrap();
    let prior = common::fitted_prior(dir.path(), "103", "2", "3");
    let sim = std::fs::read_to_string(repo().join("launch/sim.toml")).unwrap();
    let with = sim.replace(
        "# config = { n_mem = 4, tau = 3.0 }",
        &format!("config = {{ prior = {:?} }}", p(&prior)),
    );
    assert_ne!(with, sim, "the launch file was patched");
    let file = dir.path().join("prior.toml");
    std::fs::write(&file, with).unwrap();
    let d = domain("prior");
    let args = short_session_of(p(&file), &d);
    let launch = Launch::start(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let (code, stderr) = launch.finish(Duration::from_secs(120));
    assert_eq!(code, Some(0), "{stderr}");
    assert!(
        stderr.contains("live filter outputs equal the offline filter's"),
        "{stderr}"
    );
}
