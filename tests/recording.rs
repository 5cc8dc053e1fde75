//! Recordings end to end: record a launched graph to MCAP, look at it, replay it in place of
//! processes, and read damaged files. Each launch runs in its own iceoryx2 domain.
#![allow(clippy::expect_used, clippy::unwrap_used)] // a failing test may panic

mod common;

use std::path::Path;
use std::process::Output;
use std::time::{Duration, Instant};

use common::{aware, both, domain, kill, p, python, repo, spawn_aware};

use aware_interfaces::services;

/// A short simulated session (1 participant, 1 + 2 episodes) with `extra` arguments.
fn launch(test: &str, extra: &[&str]) -> Output {
    launch_with("launch/sim.toml", ["1", "1", "2"], test, extra)
}

/// `aware launch FILE` with [participants, habituation, episodes], in the test's own domain;
/// it must succeed.
fn launch_with(file: &str, counts: [&str; 3], test: &str, extra: &[&str]) -> Output {
    let d = domain(test);
    let mut args = vec![
        "launch",
        file,
        "--participants",
        counts[0],
        "--habituation",
        counts[1],
        "--episodes",
        counts[2],
        "--quiet",
        "--domain",
        &d,
    ];
    args.extend_from_slice(extra);
    let out = aware(&args);
    assert_eq!(out.status.code(), Some(0), "{}", both(&out));
    out
}

fn info(file: &Path) -> serde_json::Value {
    let out = aware(&["info", p(file), "--json"]);
    assert!(out.status.success(), "{}", both(&out));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn count(info: &serde_json::Value, topic: &str) -> u64 {
    info["topics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["topic"] == topic)
        .map_or(0, |t| t["messages"].as_u64().unwrap())
}

#[test]
fn a_recorded_session_replays_into_the_filter_and_arbiter_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap");
    launch("replay-a", &["--record", p(&a)]);
    let i = info(&a);
    assert_eq!(i["complete"], true);
    assert_eq!(i["episodes"], 3);
    let events = count(&i, services::TASK_EVENTS.name());
    assert!(events > 20, "{i}");
    for t in [
        services::BELIEF_PREDICTION.name(),
        services::BELIEF_ESTIMATE.name(),
        services::SA_ASSESSMENT.name(),
    ] {
        assert_eq!(count(&i, t), events, "{t} answers every event");
    }
    assert!(
        i["topics"]
            .as_array()
            .unwrap()
            .iter()
            .all(|t| t["missing"] == 0)
    );
    assert!(
        i["attachments"]
            .as_array()
            .unwrap()
            .iter()
            .any(|a| a.as_str().unwrap().starts_with("launch/sim.toml")),
        "the launch file is stored: {i}"
    );

    // The task server, the board and the arm replaced by players: the filter and the arbiter
    // run live on the recorded stream, as fast as they take it and at a recorded pace.
    for (name, pace) in [("max", vec!["--max"]), ("rate", vec!["--rate", "4"])] {
        let b = dir.path().join(format!("{name}.mcap"));
        let mut args = vec![
            "--replace",
            "task-server,board,arm",
            "--from",
            p(&a),
            "--record",
            p(&b),
        ];
        args.extend(pace);
        launch(&format!("replay-{name}"), &args);
        let cmp = aware(&["compare", p(&a), p(&b)]);
        assert!(cmp.status.success(), "{name}: {}", both(&cmp));
        assert!(both(&cmp).contains("identical"), "{}", both(&cmp));
        // And the replayed inputs are the recorded ones.
        let cmp = aware(&[
            "compare",
            p(&a),
            p(&b),
            "--topics",
            "aware/task/events,aware/task/graph",
        ]);
        assert!(cmp.status.success(), "{name}: {}", both(&cmp));
    }

    // A difference is found and named.
    let other = dir.path().join("other.mcap");
    launch("replay-other", &["--seed", "2", "--record", p(&other)]);
    let cmp = aware(&["compare", p(&a), p(&other)]);
    assert_eq!(cmp.status.code(), Some(1), "{}", both(&cmp));
    assert!(both(&cmp).contains("DIFFERENT"), "{}", both(&cmp));
}

#[test]
fn players_replace_the_board_and_the_arm_of_a_live_graph() {
    let sample = repo().join("recordings/sample-session.mcap");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("live.mcap");
    let o = launch(
        "replace-board",
        &[
            "--replace",
            "board,arm",
            "--from",
            p(&sample),
            "--record",
            p(&out),
        ],
    );
    let i = info(&out);
    // The live task server sequenced the recorded presses into whole episodes.
    assert_eq!(i["episodes"], 3, "{}\n{i}", both(&o));
    assert_eq!(i["unfinished_episodes"], 0, "{i}");
    let recorded = info(&sample);
    assert_eq!(
        count(&i, services::BOARD_BUTTONS.name()),
        count(&recorded, services::BOARD_BUTTONS.name())
    );
    // Each recorded press and motion waited for the live event it followed, so the live
    // episodes are the recorded ones, event for event, however the load shifted their times;
    // none was refused by the task server.
    let what = |f: &Path| {
        let r = aware_recorder::file::read(f).unwrap();
        let (events, bad) =
            r.decode_all::<aware_interfaces::messages::TaskEventMsg>(services::TASK_EVENTS);
        assert_eq!(bad, 0);
        events
            .iter()
            .map(|e| (e.episode, e.kind, e.actor, e.colour, e.gather, e.to))
            .collect::<Vec<_>>()
    };
    assert_eq!(what(&out), what(&sample), "{}", both(&o));
    assert!(!both(&o).contains("dropped a message"), "{}", both(&o));
    // Naming a process the launch file does not have is refused, with the names it has.
    let bad = aware(&[
        "launch",
        "launch/sim.toml",
        "--replace",
        "camera",
        "--from",
        p(&sample),
    ]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(
        both(&bad).contains("no process \"camera\"") && both(&bad).contains("board"),
        "{}",
        both(&bad)
    );
}

#[test]
fn the_shipped_recording_is_current_readable_by_python_and_exports() {
    let sample = repo().join("recordings/sample-session.mcap");
    let size = std::fs::metadata(&sample).unwrap().len();
    assert!(size < 1 << 20, "the sample stays well under 1 MiB ({size})");
    let r = aware_recorder::file::read(&sample).unwrap();
    assert!(r.complete && r.damage.is_empty());
    // Recorded with this build's message versions (else: regenerate it, see recordings/README.md).
    r.check_versions(r.topics().map(|(_, c)| c.topic.as_str()))
        .unwrap();
    // The live arbiter's assessments are consistent: each piece's value of information lies
    // between nothing and the whole regret, the missing piece is the one worth most, and
    // "aware" agrees with the threshold of the launch file (0.25).
    let (assessments, bad) =
        r.decode_all::<aware_interfaces::messages::SaAssessmentMsg>(services::SA_ASSESSMENT);
    assert_eq!(bad, 0);
    assert!(assessments.len() > 10);
    assert!(
        assessments.iter().any(|a| a.aware == 0),
        "some regret in the sample"
    );
    for a in &assessments {
        assert!((0.0..=1.0).contains(&a.p_aware), "{a:?}");
        for v in a.voi {
            assert!((-1e-9..=a.regret + 1e-9).contains(&v), "{a:?}");
        }
        assert_eq!(a.aware == 1, a.regret <= 0.25, "{a:?}");
        let best = (0..3).fold(0, |b, i| if a.voi[i] > a.voi[b] + 1e-12 { i } else { b });
        let expected = if a.aware == 1 || a.voi[best] <= 1e-12 {
            0
        } else {
            best + 1
        };
        assert_eq!(usize::from(a.missing), expected, "{a:?}");
    }

    // The official Python reader agrees with our counts.
    let py = python()
        .arg(repo().join("tests/mcap_check.py"))
        .arg(&sample)
        .output()
        .expect("python3 runs");
    assert!(py.status.success(), "{}", both(&py));
    let py: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    let i = info(&sample);
    assert_eq!(py["profile"], "aware");
    for t in i["topics"].as_array().unwrap() {
        let topic = t["topic"].as_str().unwrap();
        assert_eq!(py["channels"][topic]["count"], t["messages"], "{topic}");
        assert_eq!(py["channels"][topic]["schema"], t["schema"], "{topic}");
        assert_eq!(py["channels"][topic]["message_encoding"], "bincode");
    }

    // JSON Lines: the same evaluation as the recording itself.
    let dir = tempfile::tempdir().unwrap();
    let jsonl = dir.path().join("s.jsonl");
    let json_mcap = dir.path().join("s.json.mcap");
    let o = aware(&[
        "export",
        p(&sample),
        "--jsonl",
        p(&jsonl),
        "--mcap-json",
        p(&json_mcap),
    ]);
    assert!(o.status.success(), "{}", both(&o));
    let from_log = aware(&["eval", p(&jsonl), "--json"]);
    let from_mcap = aware(&["eval", p(&sample), "--json"]);
    assert!(from_mcap.status.success(), "{}", both(&from_mcap));
    let strip = |o: &Output| {
        let mut v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let o = v.as_object_mut().unwrap();
        o.remove("elapsed_s");
        o.remove("session");
        v
    };
    assert_eq!(strip(&from_log), strip(&from_mcap));
    let check = python()
        .arg(repo().join("tests/schema_check.py"))
        .arg(&jsonl)
        .output()
        .unwrap();
    assert!(check.status.success(), "{}", both(&check));

    // The JSON-encoded copy: every message parses and validates against its channel's schema.
    let py = python()
        .arg(repo().join("tests/mcap_check.py"))
        .arg(&json_mcap)
        .arg("--json")
        .output()
        .unwrap();
    assert!(py.status.success(), "{}", both(&py));
    let py: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    assert_eq!(
        py["channels"]["aware/task/events"]["message_encoding"],
        "json"
    );
    assert_eq!(
        py["channels"]["aware/task/events"]["count"],
        count(&i, services::TASK_EVENTS.name())
    );
    // Named: words, not codes, in every topic a person reads; the file says it holds JSON.
    let exported = aware_recorder::file::read(&json_mcap).unwrap();
    let first = |topic: &str| -> serde_json::Value {
        let (id, _) = exported.topics().find(|(_, c)| c.topic == topic).unwrap();
        let m = exported.messages.iter().find(|m| m.channel == id).unwrap();
        serde_json::from_slice(&m.data).unwrap()
    };
    let kinds: std::collections::BTreeSet<String> = exported
        .topics()
        .filter(|(_, c)| c.topic == services::TASK_EVENTS.name())
        .flat_map(|(id, _)| exported.messages.iter().filter(move |m| m.channel == id))
        .map(|m| {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            v["kind"].as_str().unwrap().to_string()
        })
        .collect();
    for kind in ["preview_start", "human_press", "transition", "episode_end"] {
        assert!(kinds.contains(kind), "{kind} in {kinds:?}");
    }
    let prediction = first(services::BELIEF_PREDICTION.name());
    assert!(
        prediction["p_action"]["gather_state"].is_f64(),
        "{prediction}"
    );
    let assessment = first(services::SA_ASSESSMENT.name());
    assert!(assessment["aware"].is_boolean(), "{assessment}");
    assert!(assessment["missing"].is_string(), "{assessment}");
    let graph = first(services::TASK_GRAPH.name());
    assert!(graph["edges"][0]["colour"].is_string(), "{graph}");
    let how = exported
        .metadata_named(aware_recorder::file::META_RECORDING)
        .unwrap();
    assert_eq!(how["message_encoding"], "json");
    assert_eq!(how["recorded_message_encoding"], "bincode");
}

/// Byte offsets of the chunk records of an MCAP file (walking its record framing).
fn chunk_offsets(bytes: &[u8]) -> Vec<usize> {
    let mut pos = 8;
    let mut out = Vec::new();
    while pos + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        match bytes[pos] {
            0x06 => out.push(pos),
            0x02 => break,
            _ => {}
        }
        pos += 9 + len;
    }
    out
}

#[test]
fn truncated_recordings_keep_what_came_before_the_damage_and_junk_is_refused() {
    let sample = std::fs::read(repo().join("recordings/sample-session.mcap")).unwrap();
    let whole = aware_recorder::file::parse(&sample).unwrap();
    let dir = tempfile::tempdir().unwrap();

    // Cut off in the middle of the last chunk of messages.
    let last_chunk = chunk_offsets(&sample).pop().unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &sample[..last_chunk + 30]).unwrap();
    let i = info(&cut);
    assert_eq!(i["complete"], false);
    let damage = i["damage"][0].as_str().unwrap();
    assert!(
        damage.contains("at byte") && damage.contains("truncated"),
        "{damage}"
    );
    let recovered = i["recovered_messages"].as_u64().unwrap();
    assert!(
        recovered > 0 && recovered < whole.messages.len() as u64,
        "{i}"
    );
    // Evaluation goes on with what was recovered, and says so.
    let e = aware(&["eval", p(&cut)]);
    assert!(e.status.success(), "{}", both(&e));
    assert!(both(&e).contains("recovered"), "{}", both(&e));

    // Not MCAP at all: a clear error.
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"hello, world").unwrap();
    let o = aware(&["info", p(&junk)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(both(&o).contains("not an MCAP file"), "{}", both(&o));
}

#[test]
fn a_killed_recorder_leaves_every_complete_chunk_readable() {
    let d = domain("killed");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("killed.mcap");
    // A slower session, so that the recorder is killed in the middle of it.
    let mut graph = spawn_aware(&[
        "launch",
        "launch/sim.toml",
        "--participants",
        "1",
        "--habituation",
        "0",
        "--episodes",
        "3",
        "--speed",
        "10",
        "--quiet",
        "--domain",
        &d,
    ]);
    let mut recorder = spawn_aware(&["record", "--domain", &d, "--flush-ms", "50", "-o", p(&out)]);
    // Wait until the session's chunks follow the first one (the channels), then SIGKILL.
    let size = || std::fs::metadata(&out).map_or(0, |m| m.len());
    let deadline = Instant::now() + Duration::from_secs(30);
    while size() == 0 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(100));
    let first = size();
    while size() < first + 2_000 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    recorder.kill().unwrap();
    recorder.wait().unwrap();
    let status = graph.wait().unwrap();
    assert!(status.success(), "the graph goes on without its recorder");

    let i = info(&out);
    assert_eq!(i["complete"], false, "{i}");
    assert!(
        i["damage"][0]
            .as_str()
            .unwrap()
            .contains("without its footer")
            || i["damage"][0].as_str().unwrap().contains("truncated"),
        "{i}"
    );
    assert!(i["recovered_messages"].as_u64().unwrap() > 10, "{i}");
    assert!(count(&i, services::TASK_EVENTS.name()) > 0, "{i}");
    let r = aware_recorder::file::read(&out).unwrap();
    assert!(r.chunks >= 1);
    // Nothing recovered is garbage: every message decodes.
    for t in i["topics"].as_array().unwrap() {
        assert_eq!(t["undecodable"], 0, "{t}");
    }
}

/// `aware record --domain` joined to a session under way: it knows the graph's speed and
/// experiment from its launcher, notes what was published before it joined, finishes the file
/// by itself when the graph has gone (without iceoryx2's warnings of the removed domain), and
/// the whole episodes it holds are evaluated.
#[test]
fn a_recorder_that_joins_mid_session_records_the_gap_the_speed_and_ends_with_the_graph() {
    let d = domain("joined");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("joined.mcap");
    let mut graph = common::Launch::start(&[
        "launch/sim.toml",
        "--participants",
        "1",
        "--habituation",
        "0",
        "--episodes",
        "12",
        "--speed",
        "10",
        "--domain",
        &d,
    ]);
    graph.wait_for("episode 2/12", Duration::from_secs(60));
    let recorder = std::process::Command::new(env!("CARGO_BIN_EXE_aware"))
        .args(["record", "--domain", &d, "-o", p(&out)])
        .current_dir(repo())
        .stdin(std::process::Stdio::null())
        .output();
    let (code, stderr) = graph.finish(Duration::from_secs(120));
    assert_eq!(code, Some(0), "{stderr}");
    let recorder = recorder.unwrap();
    let said = both(&recorder);
    assert!(recorder.status.success(), "{said}");
    assert!(said.contains("joined the running graph"), "{said}");
    assert!(said.contains("published before it"), "{said}");
    assert!(!said.contains("static storage"), "{said}");
    assert!(!said.contains("[W]"), "{said}");

    let i = info(&out);
    assert_eq!(i["complete"], true, "{i}");
    assert_eq!(i["joined_late"], true, "{i}");
    assert_eq!(i["how_made"]["speed"], "10", "{i}");
    assert_eq!(i["how_made"]["joined"], "mid-session", "{i}");
    let before = |topic: &str| {
        i["topics"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["topic"] == topic)
            .map_or(0, |t| t["before_first"].as_u64().unwrap())
    };
    // The filter's answers have no history: those of the first episodes were missed. The
    // events arrive with their history (the running episode and those before), so none is
    // missing from them.
    assert!(before(services::BELIEF_PREDICTION.name()) > 0, "{i}");
    assert_eq!(before(services::TASK_EVENTS.name()), 0, "{i}");
    let text = aware(&["info", p(&out)]);
    assert!(
        common::text(&text.stdout).contains("joined      mid-session"),
        "{}",
        both(&text)
    );
    // The experiment came with the facts: no habituation, so every whole episode is scored.
    let e = aware(&["eval", p(&out), "--json", "--bootstrap", "0"]);
    assert!(e.status.success(), "{}", both(&e));
    let v: serde_json::Value = serde_json::from_slice(&e.stdout).unwrap();
    assert!(v["episodes"].as_u64().unwrap() >= 5, "{v}");
}

#[test]
fn a_recording_of_other_message_versions_is_refused_naming_topic_and_versions() {
    use aware_interfaces::messages::ButtonMsg;
    use aware_recorder::file::{About, Writer};
    let dir = tempfile::tempdir().unwrap();
    let old = dir.path().join("old.mcap");
    let mut spec = services::find(services::BOARD_BUTTONS.name()).unwrap();
    spec.type_name = "aware.Button.v0";
    let mut w = Writer::create(&old, &About::default()).unwrap();
    let ch = w.add_channel::<ButtonMsg>(spec).unwrap();
    let bytes = aware_interfaces::codec::encode(&ButtonMsg::default()).unwrap();
    w.write(ch, Default::default(), 1, 1, &bytes).unwrap();
    w.finish(&[]).unwrap();

    let o = aware(&[
        "launch",
        "launch/sim.toml",
        "--replace",
        "board",
        "--from",
        p(&old),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", both(&o));
    let t = both(&o);
    assert!(
        t.contains("aware/board/buttons")
            && t.contains("aware.Button.v0")
            && t.contains("aware.Button.v1"),
        "{t}"
    );
    let o = aware(&["play", p(&old), "--domain", &domain("old")]);
    assert_eq!(o.status.code(), Some(1), "{}", both(&o));
    assert!(both(&o).contains("aware.Button.v0"), "{}", both(&o));
}

#[test]
fn play_publishes_a_recording_that_record_captures_and_ctrl_c_finishes() {
    let sample = repo().join("recordings/sample-session.mcap");
    let d = domain("playrec");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("copy.mcap");
    let mut recorder = spawn_aware(&["record", "--domain", &d, "-o", p(&out)]);
    // The file is created once the recorder's subscribers are up.
    let deadline = Instant::now() + Duration::from_secs(20);
    while !out.exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let played = aware(&["play", p(&sample), "--domain", &d, "--max"]);
    assert!(played.status.success(), "{}", both(&played));
    assert!(both(&played).contains("played"), "{}", both(&played));
    std::thread::sleep(Duration::from_millis(300));
    kill(recorder.id(), 2);
    let status = recorder.wait().unwrap();
    assert!(
        status.success(),
        "Ctrl-C finishes the recording: {status:?}"
    );
    let i = info(&out);
    assert_eq!(i["complete"], true, "{i}");
    assert_eq!(i["episodes"], 3, "{i}");
    // Everything but the ready messages and START was played, byte for byte.
    let topics = [
        services::TASK_GRAPH.name(),
        services::TASK_EVENTS.name(),
        services::SCREEN.name(),
        services::BOARD_BUTTONS.name(),
        services::ARM_MOTION.name(),
        services::BELIEF_PREDICTION.name(),
        services::BELIEF_ESTIMATE.name(),
        services::SA_ASSESSMENT.name(),
    ]
    .join(",");
    let cmp = aware(&["compare", p(&sample), p(&out), "--topics", &topics]);
    assert!(cmp.status.success(), "{}", both(&cmp));
}

#[test]
fn interventions_flow_to_the_board_and_come_back_as_sequenced_events() {
    let dir = tempfile::tempdir().unwrap();
    // launch/sim.toml with the arbiter's interventions on.
    let sim = std::fs::read_to_string(repo().join("launch/sim.toml")).unwrap();
    let on = sim.replace(
        "config = { threshold = 0.25 }",
        "config = { threshold = 0.25, interventions = true, min_spacing_s = 2.0 }",
    );
    assert_ne!(on, sim, "launch/sim.toml configures the arbiter");
    let file = dir.path().join("sim-interventions.toml");
    std::fs::write(&file, on).unwrap();
    let a = dir.path().join("a.mcap");
    let counts = ["2", "0", "3"];
    launch_with(p(&file), counts, "interventions", &["--record", p(&a)]);
    let i = info(&a);
    let sent = count(&i, services::SA_INTERVENTION.name());
    assert!(sent > 0, "the arbiter intervened: {i}");
    // They came back through the task server as `shown` events of the one stream.
    let log = dir.path().join("a.jsonl");
    let o = aware(&["export", p(&a), "--jsonl", p(&log)]);
    assert!(o.status.success(), "{}", both(&o));
    let shown = std::fs::read_to_string(&log)
        .unwrap()
        .lines()
        .filter(|l| l.contains("\"kind\":\"shown\""))
        .count() as u64;
    assert!(shown > 0 && shown <= sent, "{shown} shown of {sent} sent");
    // The replayed stream reproduces the arbiter's outputs, interventions included.
    let b = dir.path().join("b.mcap");
    launch_with(
        p(&file),
        counts,
        "interventions-replay",
        &[
            "--replace",
            "task-server,board,arm",
            "--from",
            p(&a),
            "--max",
            "--record",
            p(&b),
        ],
    );
    let cmp = aware(&[
        "compare",
        p(&a),
        p(&b),
        "--topics",
        "aware/sa/assessment,aware/sa/intervention,aware/belief/prediction",
    ]);
    assert!(cmp.status.success(), "{}", both(&cmp));
}

#[test]
fn the_belief_aware_arm_follows_the_filter_live() {
    let dir = tempfile::tempdir().unwrap();
    let sim = std::fs::read_to_string(repo().join("launch/sim.toml")).unwrap();
    let file = dir.path().join("sim-belief-aware.toml");
    // A sub-table of [experiment] may come after the processes.
    std::fs::write(
        &file,
        format!("{sim}\n[experiment.session]\nrobot = \"belief_aware\"\n"),
    )
    .unwrap();
    let rec = dir.path().join("b.mcap");
    launch_with(
        p(&file),
        ["1", "0", "3"],
        "belief-aware",
        &["--record", p(&rec)],
    );
    let i = info(&rec);
    assert_eq!(i["episodes"], 3, "{i}");
    assert_eq!(i["unfinished_episodes"], 0, "{i}");
    assert!(count(&i, services::ARM_MOTION.name()) > 0, "{i}");
}
