//! End-to-end tests of the `aware` binary: what a user types, what a user sees.
#![allow(clippy::expect_used, clippy::unwrap_used)] // a failing test may panic

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn aware(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_aware"))
        .args(args)
        .env_remove("RUST_LOG")
        .output()
        .expect("the aware binary runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("a temporary directory")
}

fn p(path: &Path) -> &str {
    path.to_str().expect("utf-8 path")
}

#[test]
fn simulate_prints_a_summary_and_writes_a_log_that_checks_clean() {
    let dir = tmp();
    let log = dir.path().join("sessions.jsonl");
    let out = aware(&[
        "simulate",
        "--participants",
        "9",
        "--episodes",
        "20",
        "--seed",
        "1",
        "-o",
        p(&log),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("state_checker"), "{stdout}");
    assert!(stdout.contains("(paper 2.4)"), "{stdout}");
    assert!(stdout.contains("225 episodes (45 habituation"), "{stdout}");

    let check = aware(&["check", p(&log)]);
    assert!(check.status.success(), "{}", text(&check.stdout));
    assert!(
        text(&check.stdout).contains("225 episodes valid"),
        "{}",
        text(&check.stdout)
    );
}

#[test]
fn every_line_of_a_simulated_log_validates_against_the_json_schema() {
    let dir = tmp();
    let log = dir.path().join("s.jsonl");
    let out = aware(&[
        "simulate",
        "--participants",
        "3",
        "--episodes",
        "3",
        "--habituation",
        "1",
        "-o",
        p(&log),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let check = Command::new("python3")
        .arg(repo().join("tests/schema_check.py"))
        .arg(&log)
        .output()
        .expect("python3 runs (with jsonschema installed, see .ci/run)");
    assert!(
        check.status.success(),
        "{}{}",
        text(&check.stdout),
        text(&check.stderr)
    );
    assert!(text(&check.stdout).contains("0 problems"));
}

#[test]
fn the_same_seed_gives_the_same_log_byte_for_byte() {
    let dir = tmp();
    let run = |name: &str, seed: &str| {
        let path = dir.path().join(name);
        let out = aware(&[
            "simulate",
            "--participants",
            "2",
            "--episodes",
            "4",
            "--seed",
            seed,
            "-o",
            p(&path),
        ]);
        assert!(out.status.success(), "{}", text(&out.stderr));
        std::fs::read(path).unwrap()
    };
    assert_eq!(run("a", "7"), run("b", "7"));
    assert_ne!(run("a", "7"), run("c", "8"));
}

#[test]
fn a_log_with_a_bad_line_is_reported_by_line_and_the_rest_is_kept() {
    let dir = tmp();
    let log = dir.path().join("s.jsonl");
    let out = aware(&[
        "simulate",
        "--participants",
        "1",
        "--episodes",
        "3",
        "--habituation",
        "0",
        "-o",
        p(&log),
    ]);
    assert!(out.status.success());
    let content = std::fs::read_to_string(&log).unwrap();
    let mut lines: Vec<String> = content.lines().map(String::from).collect();
    let victim = lines
        .iter()
        .position(|l| l.contains("\"kind\":\"gather_start\""))
        .unwrap();
    lines[victim] = lines[victim].replace("\"gather\":\"", "\"gather\":\"eyes_");
    let truncated = lines.len() - 3;
    lines[truncated].truncate(20);
    std::fs::write(&log, lines.join("\n")).unwrap();

    let check = aware(&["check", p(&log)]);
    assert_eq!(check.status.code(), Some(1));
    let stdout = text(&check.stdout);
    assert!(
        stdout.contains(&format!(
            "s.jsonl:line {}: unknown variant `eyes_",
            victim + 1
        )),
        "{stdout}"
    );
    assert!(
        stdout.contains(&format!("line {}: EOF while parsing", truncated + 1)),
        "{stdout}"
    );
    // The damaged episodes are skipped, the others kept.
    assert!(stdout.contains("episodes valid"), "{stdout}");
    assert!(!stdout.contains(" 0 episodes valid"), "{stdout}");
}

#[test]
fn a_generated_task_is_a_valid_task_file_and_draws_as_dot() {
    let dir = tmp();
    let task = dir.path().join("task.json");
    let dot = dir.path().join("task.dot");
    let out = aware(&["task", "generate", "--seed", "3", "-o", p(&task)]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let check = aware(&["task", "check", p(&task), "--dot", p(&dot)]);
    assert!(check.status.success(), "{}", text(&check.stderr));
    assert!(
        text(&check.stdout).contains("valid; 8 states"),
        "{}",
        text(&check.stdout)
    );
    let dot = std::fs::read_to_string(dot).unwrap();
    assert!(dot.contains("arrowhead=box") && dot.contains("arrowhead=dot"));
}

#[test]
fn a_broken_task_file_says_what_is_wrong_and_where() {
    let dir = tmp();
    let task = dir.path().join("task.json");
    assert!(
        aware(&["task", "generate", "--seed", "3", "-o", p(&task)])
            .status
            .success()
    );
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&task).unwrap()).unwrap();
    // A cycle back to the start: an edge out of state 1, by its actor, in a colour it lacks.
    let from_1: Vec<serde_json::Value> = v["edges"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["from"] == 1)
        .cloned()
        .collect();
    let colour = [
        "red",
        "orange",
        "yellow",
        "green",
        "light_blue",
        "dark_blue",
        "purple",
        "rose",
        "brown",
    ]
    .into_iter()
    .find(|c| from_1.iter().all(|e| e["colour"] != *c))
    .unwrap();
    let edge =
        serde_json::json!({"from": 1, "to": 0, "actor": from_1[0]["actor"], "colour": colour});
    v["edges"].as_array_mut().unwrap().push(edge);
    std::fs::write(&task, v.to_string()).unwrap();
    let out = aware(&["task", "check", p(&task)]);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(
        err.contains("is not a valid task") && err.contains("cycle through states 0 -> 1 -> 0"),
        "{err}"
    );

    std::fs::write(&task, "{\"n_states\": 8, \"start\": 0, \"goal\": 7, \"edges\": [{\"from\": 0, \"to\": 1, \"actor\": \"robot\", \"colour\": \"white\"}]}").unwrap();
    let err = text(&aware(&["task", "check", p(&task)]).stderr);
    assert!(
        err.contains("unknown variant `white`") && err.contains("line 1 column"),
        "{err}"
    );
}

#[test]
fn a_simulation_config_with_an_unknown_key_is_refused_with_file_and_key() {
    let dir = tmp();
    let cfg = dir.path().join("pop.toml");
    std::fs::write(&cfg, "[session]\nepisodes = 2\nepisdoes = 3\n").unwrap();
    let out = aware(&["simulate", "--config", p(&cfg)]);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(
        err.contains("pop.toml") && err.contains("episdoes"),
        "{err}"
    );

    std::fs::write(
        &cfg,
        "[[participants]]\npreset = \"planner\"\nmemory_halflife = 3\n",
    )
    .unwrap();
    let err = text(&aware(&["simulate", "--config", p(&cfg)]).stderr);
    assert!(
        err.contains("participants[0]") && err.contains("memory_halflife"),
        "{err}"
    );
}

#[test]
fn the_shipped_population_config_runs() {
    let out = aware(&[
        "simulate",
        "--config",
        p(&repo().join("launch/population.toml")),
        "--episodes",
        "2",
        "--json",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["all"]["episodes"], 9 * 2);
    assert_eq!(v["participants"].as_array().unwrap().len(), 9);
}

#[test]
fn the_shipped_sample_session_is_current_and_checks_clean() {
    let shipped = repo().join("recordings/sample-session.jsonl");
    let check = aware(&["check", p(&shipped)]);
    assert!(check.status.success(), "{}", text(&check.stdout));
    let dir = tmp();
    let fresh = dir.path().join("sample.jsonl");
    let out = aware(&[
        "simulate",
        "--participants",
        "2",
        "--habituation",
        "1",
        "--episodes",
        "3",
        "--seed",
        "1",
        "-o",
        p(&fresh),
    ]);
    assert!(out.status.success());
    assert!(
        std::fs::read(&fresh).unwrap() == std::fs::read(&shipped).unwrap(),
        "recordings/sample-session.jsonl is stale: regenerate it with the command in recordings/README.md"
    );
}

#[test]
fn help_names_every_command() {
    let out = aware(&["--help"]);
    let help = text(&out.stdout);
    for cmd in ["simulate", "task", "check"] {
        assert!(help.contains(cmd), "{help}");
    }
}
