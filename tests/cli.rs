//! End-to-end tests of the `aware` binary: what a user types, what a user sees.
#![allow(clippy::expect_used, clippy::unwrap_used)] // a failing test may panic

mod common;

use std::path::{Path, PathBuf};

use common::{COLOURS, aware, both, domain, p, python, repo, text, tmp};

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
    let check = python()
        .arg(repo().join("tests/schema_check.py"))
        .arg(&log)
        .output()
        .expect("python runs");
    assert!(
        check.status.success(),
        "{}{}",
        text(&check.stdout),
        text(&check.stderr)
    );
    assert!(text(&check.stdout).contains("0 problems"));
}

#[test]
fn drawn_people_are_simulated_and_evaluated_with_their_truth_and_draw_is_refused_elsewhere() {
    let dir = tmp();
    let run = |name: &str, extra: &[&str]| {
        let path = dir.path().join(name);
        let mut args = vec![
            "simulate",
            "--participants",
            "2",
            "--episodes",
            "2",
            "--habituation",
            "1",
            "-o",
            p(&path),
        ];
        args.extend(extra);
        let out = aware(&args);
        assert!(out.status.success(), "{}", text(&out.stderr));
        std::fs::read_to_string(path).unwrap()
    };
    let participants = |log: &str| -> Vec<String> {
        log.lines()
            .filter(|l| l.contains("\"type\":\"participant\""))
            .map(String::from)
            .collect()
    };
    let nine = run("nine.jsonl", &[]);
    let drawn = run("drawn.jsonl", &["--draw", "--seed", "4"]);
    assert_eq!(participants(&drawn).len(), 2);
    assert_ne!(participants(&drawn), participants(&nine));
    assert_eq!(drawn, run("again.jsonl", &["--draw", "--seed", "4"]));
    // aware eval reads their truth: the ideal observer and the filter with it pinned.
    let out = aware(&[
        "eval",
        p(&dir.path().join("drawn.jsonl")),
        "--json",
        "--bootstrap",
        "0",
        "--particles",
        "16",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in ["filter", "filter_known", "ideal"] {
        assert!(
            v["predictors"][k]["overall"]["hit_rate"].is_number(),
            "{k}: {v}"
        );
    }
    let err = aware(&["simulate", "--draw", "--model", "habitual"]);
    assert!(!err.status.success());
    assert!(
        text(&err.stderr).contains("--draw is for the memory-limited model"),
        "{}",
        text(&err.stderr)
    );
}

/// Four people of `model` simulated (3 episodes after 1 of habituation, seed 5), each of
/// `styles` among them, and the log `aware check`ed.
fn simulated_and_checked(dir: &Path, model: &str, styles: &[&str]) -> PathBuf {
    let log = dir.join(format!("{model}.jsonl"));
    let out = aware(&[
        "simulate",
        "--model",
        model,
        "--participants",
        "4",
        "--episodes",
        "3",
        "--habituation",
        "1",
        "--seed",
        "5",
        "-o",
        p(&log),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    for style in styles {
        assert!(stdout.contains(style), "{style}: {stdout}");
    }
    let check = aware(&["check", p(&log)]);
    assert!(check.status.success(), "{}", text(&check.stdout));
    log
}

/// `aware eval --json` of `log` with a small ideal observer and no bootstrap.
fn evaluated(log: &Path) -> serde_json::Value {
    let out = aware(&[
        "eval",
        p(log),
        "--json",
        "--bootstrap",
        "0",
        "--particles",
        "16",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// A model written blind to the filter: simulated and checked, its ideal observer run from the
/// log's numbers (no figure of the filter is asserted: the model is held out), and a
/// population file that names it, one of its presets and one of its numbers. Returns the
/// folder and that file.
fn blind_model_round_trip(
    model: &str,
    styles: &[&str],
    preset: &str,
    number: &str,
) -> (tempfile::TempDir, PathBuf) {
    let dir = tmp();
    let log = simulated_and_checked(dir.path(), model, styles);
    let v = evaluated(&log);
    assert!(
        v["predictors"]["ideal"]["overall"]["hit_rate"].is_number(),
        "{v}"
    );
    let config = dir.path().join("people.toml");
    std::fs::write(
        &config,
        format!("[[participants]]\nmodel = \"{model}\"\npreset = \"{preset}\"\n{number}\n"),
    )
    .unwrap();
    let out = aware(&["simulate", "--config", p(&config), "--episodes", "2"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains(preset), "{}", text(&out.stdout));
    (dir, config)
}

#[test]
fn the_fourth_model_is_simulated_checked_and_evaluated_against_its_own_ideal_observer() {
    let styles = ["mapper", "drifter", "cautious", "hasty"];
    let (dir, _) = blind_model_round_trip("spatial", &styles, "drifter", "lateral = \"left\"");
    // Its people lose patience with no event in between: the ideal observer explains them
    // at the action's time (the default) and not at the last event, and says which it did.
    let log = dir.path().join("spatial.jsonl");
    let ideal = |at: Option<&str>| {
        let mut args = vec![
            "eval",
            p(&log),
            "--json",
            "--bootstrap",
            "0",
            "--particles",
            "16",
        ];
        if let Some(at) = at {
            args.extend(["--ideal-at", at]);
        }
        let out = aware(&args);
        assert!(out.status.success(), "{}", text(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let ideal = &v["predictors"]["ideal"];
        (
            ideal["overall"]["unexplained"].as_u64().unwrap(),
            ideal["what"].as_str().unwrap().to_string(),
        )
    };
    let (at_action, what) = ideal(None);
    let (at_event, what_event) = ideal(Some("event"));
    assert!(what.ends_with("at each action's time"), "{what}");
    assert!(what_event.ends_with("at the last event"), "{what_event}");
    assert!(
        at_event > at_action,
        "{at_event} unexplained at the event, {at_action} at the action"
    );
}

/// A participant of `model` with `key` (a key of another model) is refused, the key named.
fn refuses_another_models_key(config: &Path, model: &str, key: &str) {
    std::fs::write(
        config,
        format!("[[participants]]\nmodel = \"{model}\"\n{key} = 2.0\n"),
    )
    .unwrap();
    let out = aware(&["simulate", "--config", p(config), "--episodes", "1"]);
    assert!(!out.status.success(), "{}", text(&out.stdout));
    assert!(text(&out.stderr).contains(key), "{}", text(&out.stderr));
}

#[test]
fn the_fifth_model_is_simulated_checked_and_evaluated_against_its_own_ideal_observer() {
    let styles = ["rehearser", "glancer", "gambler", "wanderer"];
    let (_dir, config) = blind_model_round_trip("rehearsal", &styles, "wanderer", "fatigue = 2.0");
    refuses_another_models_key(&config, "rehearsal", "caution_step");
}

#[test]
fn the_sixth_model_is_simulated_checked_and_evaluated_against_its_own_ideal_observer() {
    let styles = ["linker", "confirmer", "truster", "skimmer"];
    let (_dir, config) = blind_model_round_trip("associative", &styles, "truster", "slots = 3");
    refuses_another_models_key(&config, "associative", "fatigue");
}

#[test]
fn the_third_model_is_simulated_checked_and_evaluated_against_its_own_ideal_observer() {
    let dir = tmp();
    let log = simulated_and_checked(
        dir.path(),
        "chunked",
        &["grouper", "verifier", "optimist", "hurrier"],
    );
    let schema = python()
        .arg(repo().join("tests/schema_check.py"))
        .arg(&log)
        .output()
        .expect("python runs");
    assert!(
        schema.status.success(),
        "{}{}",
        text(&schema.stdout),
        text(&schema.stderr)
    );
    // The log carries each person's model and numbers: eval runs their ideal observer; the
    // filter cannot be pinned on a model it does not express.
    let v = evaluated(&log);
    for k in ["filter", "ideal", "rules"] {
        assert!(
            v["predictors"][k]["overall"]["hit_rate"].is_number(),
            "{k}: {v}"
        );
    }
    assert!(
        v["predictors"]["filter"]["vs_ideal"]["log_loss"].is_number(),
        "{v}"
    );
    assert!(v["predictors"].get("filter_known").is_none(), "{v}");
    // A population file names the model and a preset; a key of another model is refused
    // with the model's own keys.
    let config = dir.path().join("people.toml");
    std::fs::write(
        &config,
        "[[participants]]\nmodel = \"chunked\"\npreset = \"verifier\"\nslots = 2\n",
    )
    .unwrap();
    let out = aware(&[
        "simulate",
        "--config",
        p(&config),
        "--episodes",
        "1",
        "--habituation",
        "0",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(
        text(&out.stdout).contains("verifier"),
        "{}",
        text(&out.stdout)
    );
    std::fs::write(&config, "[[participants]]\nmodel = \"chunked\"\nspan = 4\n").unwrap();
    let err = aware(&["simulate", "--config", p(&config)]);
    assert!(!err.status.success());
    let msg = text(&err.stderr);
    assert!(
        msg.contains("participants[0]") && msg.contains("\"span\"") && msg.contains("interference"),
        "{msg}"
    );
    // `aware eval --model` simulates and scores the population named (once, however often
    // named), keyed by its name as the default two are.
    let out = aware(&[
        "eval",
        "--model",
        "chunked,chunked",
        "--seed",
        "2",
        "--json",
        "--bootstrap",
        "0",
        "--particles",
        "8",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let pops = v["populations"].as_object().expect("populations");
    assert_eq!(pops.len(), 1, "{v}");
    let (name, pop) = pops.iter().next().unwrap();
    assert!(
        name.contains("chunked") && name.contains("seed 2"),
        "{name}"
    );
    assert!(
        pop["predictors"]["ideal"]["overall"]["hit_rate"].is_number(),
        "{pop}"
    );
    let err = aware(&["eval", "--model", "sloppy"]);
    assert!(!err.status.success());
    assert!(
        text(&err.stderr).contains("memory_limited, habitual, chunked"),
        "{}",
        text(&err.stderr)
    );
    let err = aware(&["simulate", "--draw", "--model", "chunked"]);
    assert!(!err.status.success());
    assert!(
        text(&err.stderr).contains("the chunked people are drawn from the seed"),
        "{}",
        text(&err.stderr)
    );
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
    // The same as one JSON object.
    let json = aware(&["check", p(&log), "--json"]);
    assert_eq!(json.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    let problems = v["problems"].as_array().unwrap();
    assert_eq!(problems.len(), 2, "{v}");
    assert!(
        problems[0]
            .as_str()
            .unwrap()
            .starts_with(&format!("line {}:", victim + 1)),
        "{v}"
    );
    assert!(v["episodes"].as_u64().unwrap() > 0 && v["skipped"].as_u64().unwrap() >= 1);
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
    let colour = COLOURS
        .into_iter()
        .find(|c| from_1.iter().all(|e| e["colour"] != *c))
        .unwrap();
    let edge =
        serde_json::json!({"from": 1, "to": 0, "actor": from_1[0]["actor"], "colour": colour});
    v["edges"].as_array_mut().unwrap().push(edge);
    std::fs::write(&task, v.to_string()).unwrap();
    let out = aware(&["task", "check", p(&task)]);
    assert_eq!(out.status.code(), Some(1));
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
    assert_eq!(out.status.code(), Some(1));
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
fn a_participant_number_no_model_could_mean_is_refused_with_file_and_key() {
    let dir = tmp();
    let cfg = dir.path().join("people.toml");
    for (line, named, why) in [
        (
            "lapse_p = 7.0",
            "participants[0].lapse_p = 7",
            "a probability",
        ),
        (
            "act_rt = { median_ms = -5.0, sigma = 0.3 }",
            "participants[0].act_rt.median_ms = -5",
            "a duration",
        ),
        ("beta = nan", "participants[0].beta = NaN", "finite"),
    ] {
        std::fs::write(
            &cfg,
            format!("[[participants]]\npreset = \"planner\"\n{line}\n"),
        )
        .unwrap();
        let out = aware(&["simulate", "--config", p(&cfg), "--episodes", "1"]);
        assert_eq!(out.status.code(), Some(1), "{line}");
        let err = text(&out.stderr);
        assert!(
            err.contains("people.toml") && err.contains(named) && err.contains(why),
            "{line}: {err}"
        );
    }
    // Each of the other models too (the check does not depend on the model).
    std::fs::write(
        &cfg,
        "[[participants]]\nmodel = \"associative\"\nwatch_p = -0.5\n",
    )
    .unwrap();
    let err = text(&aware(&["simulate", "--config", p(&cfg), "--episodes", "1"]).stderr);
    assert!(err.contains("participants[0].watch_p"), "{err}");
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

fn simulated(dir: &Path, args: &[&str]) -> PathBuf {
    let log = dir.join("sessions.jsonl");
    let mut all = vec!["simulate", "-o", p(&log)];
    all.extend_from_slice(args);
    let out = aware(&all);
    assert!(out.status.success(), "{}", text(&out.stderr));
    log
}

#[test]
fn eval_on_the_default_population_beats_every_baseline() {
    let dir = tmp();
    let log = simulated(dir.path(), &[]);
    let out = aware(&["eval", p(&log), "--json", "--bootstrap", "200"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let hit = |name: &str| {
        v["predictors"][name]["overall"]["hit_rate"]
            .as_f64()
            .unwrap()
    };
    let lik = |name: &str| {
        v["predictors"][name]["overall"]["likelihood"]
            .as_f64()
            .unwrap()
    };
    assert_eq!(v["episodes"], 180);
    let n = v["predictions"].as_u64().unwrap();
    assert!(n > 500);
    for baseline in ["frequency", "frequency_by_turn"] {
        assert!(
            hit("filter") > hit(baseline) + 0.1,
            "{baseline}: {}",
            v["predictors"]
        );
        assert!(lik("filter") > lik(baseline) + 0.05, "{baseline}");
        // The intervals do not overlap.
        let lo = v["predictors"]["filter"]["overall"]["hit_rate_ci95"][0]
            .as_f64()
            .unwrap();
        let hi = v["predictors"][baseline]["overall"]["hit_rate_ci95"][1]
            .as_f64()
            .unwrap();
        assert!(lo > hi, "{baseline}: {lo} <= {hi}");
    }
    // The adaptive filter beats the hand-written rules and the paper's filter by a margin,
    // and comes near the ideal observer (a particle filter that knows the true model).
    assert!(hit("filter") > hit("rules") + 0.05, "{}", v["predictors"]);
    assert!(hit("filter") > hit("paper") + 0.15);
    assert!(lik("filter") > lik("paper") + 0.15);
    let vs_ideal = |what: &str| {
        v["predictors"]["filter"]["vs_ideal"][what]
            .as_f64()
            .unwrap()
    };
    assert!(
        vs_ideal("hit_rate") > 0.85,
        "{}",
        v["predictors"]["filter"]["vs_ideal"]
    );
    assert!(vs_ideal("likelihood") > 0.8);
    assert!(vs_ideal("log_loss") < 1.4);
    // The learning curve: later episodes are predicted better than the first ones.
    let curve = v["predictors"]["filter"]["learning_curve"]
        .as_array()
        .unwrap();
    let block = |i: usize| curve[i]["likelihood"].as_f64().unwrap();
    assert!(block(4) > block(0), "{curve:?}");
    // Each part of the paper's model earns something: gathering everywhere, state inference
    // where the participant was unsure of its state.
    assert!(hit("paper") > hit("lesion_no_gathering") + 0.05);
    let unsure = |name: &str| {
        v["predictors"][name]["participant_unsure_of_state"]["hit_rate"]
            .as_f64()
            .unwrap()
    };
    assert!(unsure("paper") > unsure("lesion_knows_state") + 0.1);
    // The ideal observer and the participant's own policy bound every predictor.
    assert!(hit("oracle") > hit("ideal") && hit("ideal") > hit("filter"));
    assert!(lik("oracle") > lik("ideal") && lik("ideal") > lik("filter"));
    // The filter with the participants' true parameters fixed lies between.
    assert!(lik("ideal") > lik("filter_known"), "{}", v["predictors"]);
    assert!(v["predictors"]["filter_known"]["overall"]["n"].as_u64() == Some(n));
    assert!(v["predictors"]["paper_q_cost_to_go"]["overall"]["n"].as_u64() == Some(n));
    let confusion: u64 = v["confusion"]["rows_actual_columns_predicted"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap().iter().map(|x| x.as_u64().unwrap()))
        .sum();
    assert_eq!(confusion, n);
    // The presses by where they were made add up to the task presses.
    let per_press = &v["predictors"]["filter"]["per_press"];
    let pressed: u64 = ["branch", "one_way", "wrong"]
        .iter()
        .map(|at| per_press[at]["n"].as_u64().unwrap())
        .sum();
    assert_eq!(
        Some(pressed),
        v["predictors"]["filter"]["per_kind"]["task_press"]["n"].as_u64(),
        "{per_press}"
    );
    assert_eq!(v["paper_real_people"][0]["value"], 0.56);

    let table = aware(&[
        "eval",
        p(&log),
        "--bootstrap",
        "0",
        "--slices",
        "--learnt",
        "--known-parts",
    ]);
    let table = text(&table.stdout);
    assert!(
        table.contains("what learning each part of the person costs")
            && table.contains("memory   n_mem, half_life, encode_s")
            && table.contains("p9"),
        "{table}"
    );
    // Fixing parts of what the adaptive filter learns needs the adaptive filter.
    let paper = dir.path().join("paper.toml");
    std::fs::write(&paper, "model = \"paper\"\n").unwrap();
    let out = aware(&["eval", p(&log), "--config", p(&paper), "--known-parts"]);
    assert_eq!(out.status.code(), Some(1), "{}", both(&out));
    assert!(
        text(&out.stderr).contains("--known-parts fixes parts of what the adaptive filter learns"),
        "{}",
        both(&out)
    );
    assert!(
        table.contains("what the adaptive filter learnt of each person"),
        "{table}"
    );
    assert!(
        table.contains("1 learnt") && table.contains("9 true"),
        "{table}"
    );
    assert!(table.contains("measured on 9 real people"), "{table}");
    assert!(
        table.contains("where the filter loses most to the ideal"),
        "{table}"
    );
    assert!(table.contains("lesion_knows_state"), "{table}");
    assert!(table.contains("learning curve"), "{table}");
    assert!(
        table.contains("task presses by where they were made"),
        "{table}"
    );
    // The participants' table comes in blocks of predictors that fit 100 columns, every
    // predictor in one of them.
    let per = table
        .split("per participant (hit rate / likelihood):")
        .nth(1)
        .and_then(|t| t.split("\n\nfilter confusion").next())
        .unwrap_or_else(|| panic!("{table}"));
    assert!(per.lines().all(|l| l.chars().count() <= 100), "{per}");
    for name in ["filter", "paper", "rules", "ideal", "oracle"] {
        assert!(
            per.lines()
                .any(|l| l.starts_with("  id") && l.split_whitespace().any(|w| w == name)),
            "{name}: {per}"
        );
    }
}

#[test]
fn eval_without_a_file_scores_both_simulated_populations_and_draws_the_learning_curve() {
    let dir = tmp();
    let curve = dir.path().join("curve.svg");
    let csv = dir.path().join("predictions.csv");
    let out = aware(&[
        "eval",
        "--json",
        "--bootstrap",
        "0",
        "--particles",
        "64",
        "--plot",
        p(&curve),
        "--predictions",
        p(&csv),
        "--slices",
        "5",
        "--best-fixed",
        "2",
        "--lopo",
        "--pilot",
        "101",
        "--learnt",
        "--known-parts",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let pops = v["populations"].as_object().unwrap();
    assert_eq!(pops.len(), 2, "{:?}", pops.keys());
    // What the filter learnt of each person: one entry each, the heaviest memories first;
    // beside it the filter's reading of the true parameters where it has one (memory-limited
    // people, not habitual ones); and what it learnt tells the people who find the state
    // display cheap (the state checkers) from the others.
    for (name, pop) in pops {
        let learnt = pop["learnt"].as_array().unwrap();
        let people = pop["participants"].as_array().unwrap();
        assert_eq!(learnt.len(), people.len(), "{name}");
        for l in learnt {
            let w: Vec<f64> = l["memories"]
                .as_array()
                .unwrap()
                .iter()
                .map(|m| m["weight"].as_f64().unwrap())
                .collect();
            assert!(w.windows(2).all(|x| x[0] >= x[1]), "{l}");
            assert_eq!(
                l["true"].is_null(),
                name.contains("habitual"),
                "{name}: {l}"
            );
        }
        if !name.contains("habitual") {
            let state = |l: &serde_json::Value, k: &str| l[k]["cost_state"].as_f64().unwrap();
            let mean = |cheap: bool| {
                let v: Vec<f64> = learnt
                    .iter()
                    .filter(|l| (state(l, "true") < 0.2) == cheap)
                    .map(|l| state(l, "learnt"))
                    .collect();
                assert!(!v.is_empty(), "{name}: no one with cheap = {cheap}");
                v.iter().sum::<f64>() / v.len() as f64
            };
            assert!(mean(true) + 0.2 < mean(false), "{name}: {learnt:?}");
        }
    }
    // Each part of the true parameters fixed alone, where the filter can express them (the
    // memory-limited people): a row each, what its predictor scored, between the filter and
    // filter_known as the share of that gap it closes, its nats by participant; none for the
    // habitual people, and the user is told why.
    for (name, pop) in pops {
        let parts = &pop["known_parts"];
        if name.contains("habitual") {
            assert!(parts.is_null(), "{name}: {parts}");
            continue;
        }
        let loss = |k: &str| {
            pop["predictors"][k]["overall"]["log_loss"]
                .as_f64()
                .unwrap()
        };
        let (learnt, known) = (loss("filter"), loss("filter_known"));
        assert_eq!(parts["filter_log_loss"].as_f64(), Some(learnt), "{parts}");
        assert_eq!(parts["known_log_loss"].as_f64(), Some(known), "{parts}");
        let rows = parts["parts"].as_array().unwrap();
        let names: Vec<&str> = rows.iter().map(|r| r["part"].as_str().unwrap()).collect();
        assert_eq!(names, ["costs", "values", "choice", "learn", "memory"]);
        let n = pop["predictions"].as_f64().unwrap();
        for r in rows {
            let l = loss(r["predictor"].as_str().unwrap());
            assert_eq!(r["log_loss"].as_f64(), Some(l), "{r}");
            assert_ne!(l, learnt, "fixing a part changed nothing: {r}");
            let closed = (learnt - l) / (learnt - known);
            assert!(
                (r["gap_closed"].as_f64().unwrap() - closed).abs() < 1e-9,
                "{r}"
            );
            let saved: f64 = r["nats_saved"]
                .as_object()
                .unwrap()
                .values()
                .map(|x| x.as_f64().unwrap())
                .sum();
            assert!((saved - (learnt - l) * n).abs() < 1e-6 * n, "{r}");
        }
        // The costs, where the state checkers differ from the others, are worth learning.
        assert!(rows[0]["gap_closed"].as_f64().unwrap() > 0.1, "{parts}");
    }
    assert!(
        text(&out.stderr).contains("note: --known-parts: simulated habitual population"),
        "{}",
        text(&out.stderr)
    );
    // A pilot cohort's people join the others in each person's prior: the same actions,
    // other predictions than the others' alone give.
    for (name, pop) in pops {
        let (lopo, pilot) = (
            &pop["predictors"]["filter_lopo"],
            &pop["predictors"]["filter_pilot"],
        );
        assert_eq!(pilot["overall"]["n"], pop["predictions"], "{name}");
        assert!(pilot["what"].as_str().unwrap().contains("pilot"), "{name}");
        assert_ne!(
            lopo["overall"]["log_loss"], pilot["overall"]["log_loss"],
            "{name}: the pilot changed nothing"
        );
    }
    // A pilot of the people evaluated would be in-sample: refused, and named.
    let out = aware(&["eval", "--seed", "7", "--pilot", "101,7"]);
    assert_eq!(out.status.code(), Some(1), "{}", both(&out));
    assert!(
        text(&out.stderr).contains("--pilot 7: the pilot cohort must be other people"),
        "{}",
        both(&out)
    );
    // Where the filter loses to the ideal: the slices' excess adds up to the difference of
    // the log-losses, the five heaviest first.
    for (name, pop) in pops {
        let slices = &pop["slices"];
        assert_eq!(slices["reference"], "ideal", "{name}");
        // The best fixed profile's bound is there for either population, in the slices too.
        let best = &pop["predictors"]["filter_best_fixed"]["overall"];
        assert_eq!(best["n"], pop["predictions"], "{name}");
        assert!(
            slices["rows"][0]["mean_nats"]["filter_best_fixed"].is_f64(),
            "{name}"
        );
        // Beside it the Bayesian mixture of the same two profiles: online, so it cannot
        // know which fits the person best, but it does not predict like either one alone.
        let bayes = &pop["predictors"]["filter_bayes_fixed"]["overall"];
        assert_eq!(bayes["n"], pop["predictions"], "{name}");
        assert_ne!(bayes["log_loss"], best["log_loss"], "{name}");
        assert!(
            slices["rows"][0]["mean_nats"]["filter_bayes_fixed"].is_f64(),
            "{name}"
        );
        let n = pop["predictions"].as_f64().unwrap();
        let loss = |k: &str| {
            pop["predictors"][k]["overall"]["log_loss"]
                .as_f64()
                .unwrap()
        };
        let gap = (loss("filter") - loss("ideal")) * n;
        let total = slices["excess_nats"].as_f64().unwrap();
        assert!(
            (total - gap).abs() < 1e-6 * gap.abs().max(1.0),
            "{name}: {total} vs {gap}"
        );
        let rows = slices["rows"].as_array().unwrap();
        assert_eq!(rows.len(), 5, "{name}");
        let excess: Vec<f64> = rows
            .iter()
            .map(|r| r["excess_nats"].as_f64().unwrap())
            .collect();
        assert!(excess.windows(2).all(|w| w[0] >= w[1]), "{excess:?}");
        for r in rows {
            let m = &r["mean_nats"];
            let d = (m["filter"].as_f64().unwrap() - m["ideal"].as_f64().unwrap())
                * r["n"].as_f64().unwrap();
            assert!((d - r["excess_nats"].as_f64().unwrap()).abs() < 1e-6, "{r}");
            assert!(r["slice"].as_str().unwrap().contains('→'), "{r}");
        }
    }
    // The per-action table agrees with the scores: every action a row, each predictor's
    // probabilities a distribution whose argmax and p(actual) the row states.
    let table = std::fs::read_to_string(&csv).unwrap();
    let mut lines = table.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.iter().all(|r| r.len() == header.len()));
    for (name, pop) in pops {
        let key = if name.contains("habitual") {
            "habitual"
        } else {
            "memory_limited"
        };
        let scored: Vec<&Vec<&str>> = rows
            .iter()
            .filter(|r| r[col("population")] == key && r[col("habituation")] == "0")
            .collect();
        let n = pop["predictions"].as_u64().unwrap() as usize;
        assert_eq!(scored.len(), n, "{key}");
        let hits = scored
            .iter()
            .filter(|r| r[col("filter.hit")] == "1")
            .count();
        let hit_rate = pop["predictors"]["filter"]["overall"]["hit_rate"]
            .as_f64()
            .unwrap();
        assert!((hits as f64 / n as f64 - hit_rate).abs() < 1e-9, "{key}");
        // And so does a log-loss computed from it (tiny probabilities are not rounded away).
        for predictor in ["filter", "ideal"] {
            let loss: f64 = scored
                .iter()
                .map(|r| {
                    let p: f64 = r[col(&format!("{predictor}.p_actual"))].parse().unwrap();
                    -p.max(1e-12).ln()
                })
                .sum::<f64>()
                / n as f64;
            let want = pop["predictors"][predictor]["overall"]["log_loss"]
                .as_f64()
                .unwrap();
            assert!(
                (loss - want).abs() < 1e-4 * want,
                "{key} {predictor}: {loss} vs {want}"
            );
        }
        for r in &scored {
            let p = |a: &str| r[col(&format!("filter.{a}"))].parse::<f64>().unwrap();
            let names =
                common::COLOURS
                    .iter()
                    .chain(&["gather_task", "gather_state", "gather_robot"]);
            let sum: f64 = names.map(|a| p(a)).sum();
            assert!((sum - 1.0).abs() < 1e-4, "{r:?}");
            assert!((p(r[col("actual")]) - p("p_actual")).abs() < 1e-9, "{r:?}");
            // A predictor of the other population only: its cells are empty here.
            let known = r[col("filter_known.p_actual")];
            assert_eq!(known.is_empty(), key == "habitual", "{r:?}");
        }
    }
    for (name, p) in pops {
        let hit = |n: &str| p["predictors"][n]["overall"]["hit_rate"].as_f64().unwrap();
        assert!(hit("filter") > hit("rules"), "{name}");
        assert!(hit("ideal") >= hit("filter") - 0.02, "{name}");
    }
    assert!(pops.keys().any(|k| k.contains("habitual")));
    let svg = std::fs::read_to_string(&curve).unwrap();
    assert!(svg.contains("episode of the session"));
    assert!(curve.with_extension("png").exists());
}

#[test]
fn eval_skips_a_broken_episode_names_its_line_and_evaluates_the_rest() {
    let dir = tmp();
    let log = simulated(
        dir.path(),
        &[
            "--participants",
            "2",
            "--episodes",
            "3",
            "--habituation",
            "0",
        ],
    );
    let content = std::fs::read_to_string(&log).unwrap();
    let mut lines: Vec<String> = content.lines().map(String::from).collect();
    let victim = lines
        .iter()
        .position(|l| l.contains("\"kind\":\"transition\""))
        .unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&lines[victim]).unwrap();
    v["to"] = serde_json::json!(42);
    lines[victim] = v.to_string();
    std::fs::write(&log, lines.join("\n")).unwrap();
    let out = aware(&["eval", p(&log), "--json", "--bootstrap", "0"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let err = text(&out.stderr);
    assert!(
        err.contains(&format!("line {}:", victim + 1)) && err.contains("state 42 does not exist"),
        "{err}"
    );
    assert!(err.contains("1 episodes skipped"), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["episodes"], 5);
    assert_eq!(v["skipped_episodes"], 1);
}

#[test]
fn a_filter_config_with_an_unknown_key_or_bad_value_is_refused() {
    let dir = tmp();
    let log = simulated(dir.path(), &["--participants", "1", "--episodes", "1"]);
    let cfg = dir.path().join("filter.toml");
    std::fs::write(&cfg, "tau = 3\nnmem = 4\n").unwrap();
    let err = text(&aware(&["eval", p(&log), "--config", p(&cfg)]).stderr);
    assert!(err.contains("filter.toml") && err.contains("nmem"), "{err}");
    std::fs::write(&cfg, "n_mem = 12\n").unwrap();
    let err = text(&aware(&["eval", p(&log), "--config", p(&cfg)]).stderr);
    assert!(
        err.contains("filter.toml") && err.contains("n_mem = 12"),
        "{err}"
    );
    // The shipped config is the defaults.
    let shipped = repo().join("launch/filter.toml");
    let a = aware(&[
        "eval",
        p(&log),
        "--json",
        "--bootstrap",
        "0",
        "--config",
        p(&shipped),
    ]);
    let b = aware(&["eval", p(&log), "--json", "--bootstrap", "0"]);
    assert!(a.status.success(), "{}", text(&a.stderr));
    let (a, b): (serde_json::Value, serde_json::Value) = (
        serde_json::from_slice(&a.stdout).unwrap(),
        serde_json::from_slice(&b.stdout).unwrap(),
    );
    assert_eq!(a["predictors"], b["predictors"]);
}

#[test]
fn sweep_writes_a_table_and_a_chart() {
    let dir = tmp();
    let log = simulated(
        dir.path(),
        &[
            "--participants",
            "3",
            "--episodes",
            "4",
            "--habituation",
            "0",
        ],
    );
    let csv = dir.path().join("sweep.csv");
    let svg = dir.path().join("sweep.svg");
    let out = aware(&["sweep", p(&log), "-o", p(&csv), "--plot", p(&svg)]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let table = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<&str> = table.lines().collect();
    assert_eq!(
        rows[0],
        "param,value,q_model,n,hit_rate,likelihood,log_loss"
    );
    // (7 n_mem + 8 tau + 5 gamma + 7 w values) x 2 Q models.
    assert_eq!(rows.len() - 1, 27 * 2);
    assert!(rows.iter().any(|r| r.starts_with("w,100,cost_to_go,")));
    for r in &rows[1..] {
        let hit: f64 = r.split(',').nth(4).unwrap().parse().unwrap();
        assert!((0.0..=1.0).contains(&hit), "{r}");
    }
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    let png = std::fs::read(svg.with_extension("png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // The table as JSON: the CSV's rows.
    let json = aware(&["sweep", p(&log), "-o", p(&csv), "--plot", p(&svg), "--json"]);
    assert!(json.status.success(), "{}", text(&json.stderr));
    let v: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    assert_eq!(v["rows"].as_array().unwrap().len(), rows.len() - 1);
}

#[test]
fn plot_draws_fig5_and_a_belief_snapshot() {
    let dir = tmp();
    let log = simulated(
        dir.path(),
        &[
            "--participants",
            "3",
            "--episodes",
            "3",
            "--habituation",
            "0",
        ],
    );
    let plots = dir.path().join("plots");
    let out = aware(&["plot", p(&log), "--out", p(&plots)]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    for name in ["fig5a_hit_rate", "fig5b_likelihood", "fig4_belief"] {
        let svg = std::fs::read_to_string(plots.join(format!("{name}.svg"))).unwrap();
        assert!(svg.contains("<svg"), "{name}");
        let png = std::fs::read(plots.join(format!("{name}.png"))).unwrap();
        assert_eq!(&png[1..4], b"PNG", "{name}");
    }
    let fig4 = std::fs::read_to_string(plots.join("fig4_belief.svg")).unwrap();
    assert!(
        fig4.contains("predicted next action"),
        "the snapshot names the prediction"
    );
    let bad = aware(&["plot", p(&log), "--out", p(&plots), "--participant", "77"]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(text(&bad.stderr).contains("participant 77"));
}

#[test]
fn ab_compares_the_conditions_scores_the_arbiter_and_draws_the_sweep() {
    let dir = tmp();
    let plot = dir.path().join("ab.svg");
    let probes = dir.path().join("probes.csv");
    let args = [
        "ab",
        "launch/sim.toml",
        "--seeds",
        "2",
        "--participants",
        "3",
        "--habituation",
        "1",
        "--episodes",
        "4",
        "--costs",
        "0,5",
        "--bootstrap",
        "100",
        "--plot",
        p(&plot),
        "--probes",
        p(&probes),
        "--json",
    ];
    let out = aware(&args);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let conditions = v["conditions"].as_array().unwrap();
    assert_eq!(conditions.len(), 4);
    for c in conditions {
        assert_eq!(c["episodes"], 2 * 3 * 4, "{c}");
    }
    assert_eq!(conditions[0]["condition"], "arbiter off");
    assert_eq!(conditions[0]["interventions"][0], 0.0);
    // A free interruption is made whenever it pays; one that costs five mistakes never is.
    let sweep = v["sweep"].as_array().unwrap();
    assert!(sweep[0]["figures"]["interventions"][0].as_f64().unwrap() > 0.0);
    assert_eq!(sweep[1]["figures"]["interventions"][0], 0.0);
    // SAGAT: every piece scored, probabilities in range, on the launch file's people and on
    // both held-out populations.
    for table in [
        "sagat_arbiter_off",
        "sagat_habitual_population",
        "sagat_chunked_population",
    ] {
        for piece in ["state", "task", "robot", "aware"] {
            let s = &v[table][piece];
            assert!(s["n"].as_u64().unwrap() > 0, "{table} {piece}: {s}");
            let brier = s["brier"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&brier), "{table} {piece}: {s}");
        }
    }
    assert!(plot.exists() && plot.with_extension("png").exists());
    // Every probe scored is a row of the CSV, under its population, with its context and the
    // same truth: as many rows truly knowing the state as the table counts.
    let csv = std::fs::read_to_string(&probes).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|&h| h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    for (population, table) in [
        ("launch_file", "sagat_arbiter_off"),
        ("habitual", "sagat_habitual_population"),
        ("chunked", "sagat_chunked_population"),
    ] {
        let these: Vec<&Vec<&str>> = rows
            .iter()
            .filter(|r| r[col("population")] == population)
            .collect();
        let s = &v[table]["state"];
        assert_eq!(these.len() as u64, s["n"].as_u64().unwrap(), "{population}");
        let knew = these.iter().filter(|r| r[col("knew_state")] == "1").count();
        let rate = s["truly_known"].as_f64().unwrap();
        assert!(
            (knew as f64 / these.len() as f64 - rate).abs() < 1e-9,
            "{population}"
        );
        assert!(these.iter().all(|r| r.len() == header.len()
            && ["0", "1"].contains(&r[col("robot_seen")])
            && (0.0..=1.0).contains(&r[col("p_state")].parse::<f64>().unwrap())));
        assert!(
            these
                .iter()
                .any(|r| r[col("last_event")] == "robot_press"
                    || r[col("last_event")] == "transition")
        );
    }
    // The same seeds give the same figures.
    let again = aware(&args);
    let w: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert_eq!(v["conditions"], w["conditions"]);
}

/// The benchmark refuses CPUs it cannot use, naming them, before it starts anything.
#[test]
fn bench_latency_refuses_a_cpu_it_may_not_use() {
    let out = aware(&["bench", "latency", "--cpus", "0,4095", "--events", "10"]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(
        err.contains("--cpus: CPU 4095 is not one this process may use"),
        "{err}"
    );
}

/// `bench filter` counts the filter's own work per event and digests its predictions: the
/// digest is the predictions' (the paper's filter has another), and the counts are there or
/// the report says why not.
#[test]
fn bench_filter_counts_the_filters_work_and_digests_its_predictions() {
    let run = |extra: &[&str]| -> serde_json::Value {
        let mut args = vec![
            "bench", "filter", "--model", "habitual", "--rounds", "2", "--json",
        ];
        args.extend_from_slice(extra);
        let out = aware(&args);
        assert!(out.status.success(), "{}", text(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&out.stdout)))
    };
    let v = run(&[]);
    assert_eq!(v["filter"], "adaptive");
    assert_eq!(v["populations"], serde_json::json!(["habitual"]));
    assert_eq!(v["rounds"].as_array().map(Vec::len), Some(2));
    // Nine people's session: thousands of events, an action in a few of them.
    let events = v["events"].as_u64().unwrap();
    let predictions = v["predictions"].as_u64().unwrap();
    assert!(
        events > 1000 && predictions > 200 && predictions < events,
        "{v}"
    );
    let digest = v["digest_crc32"].as_str().unwrap();
    assert_eq!(digest.len(), 8, "{v}");
    match v["counters_unavailable"].as_str() {
        Some(why) => assert!(why.contains("perf_event_open"), "{why}"),
        None => {
            let per = v["instructions_per_event"]["median"].as_f64().unwrap();
            assert!(per > 1000.0, "{v}");
        }
    }
    assert!(v["ns_per_event"]["median"].as_f64().unwrap() > 0.0, "{v}");
    // The paper's filter predicts otherwise: another digest.
    let dir = tmp();
    let config = dir.path().join("paper.toml");
    std::fs::write(&config, "model = \"paper\"\n").unwrap();
    let paper = run(&["--config", config.to_str().unwrap()]);
    assert_eq!(paper["filter"], "paper");
    assert_eq!(paper["events"], v["events"]);
    assert_ne!(paper["digest_crc32"], v["digest_crc32"], "{paper}");
}

/// `bench figure` times the view's drawing of the belief and says what it measured.
#[test]
fn bench_figure_times_the_drawing_of_the_belief() {
    let out = aware(&["bench", "figure", "--n", "2"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let said = text(&out.stdout);
    assert!(
        said.contains("2 drawings of the belief (1100 x 520)"),
        "{said}"
    );
    // The PNG holds the drawing: tens of kilobytes, not an empty image.
    let bytes: u64 = said
        .split(" bytes")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{said}"));
    assert!(bytes > 10_000, "{said}");
}

/// The command-line conventions, for every subcommand that reads a file: a missing file and a
/// junk one fail the work (exit 1) with a message that names the file; an option the command
/// does not have is a usage error (exit 2).
#[test]
fn every_command_names_the_bad_file_and_exits_1_and_a_bad_option_exits_2() {
    let dir = tmp();
    let out = dir.path().join("out");
    let play_domain = domain("conventions");
    let junk_bytes: &[u8] = b"garbage \xff\x00 and more\n{not json\n";
    let cases: &[(&[&str], &str)] = &[
        (&["simulate", "--config", "F"], "toml"),
        (&["check", "F"], "jsonl"),
        (&["eval", "F"], "jsonl"),
        (&["eval", "F"], "mcap"),
        (&["sweep", "F"], "jsonl"),
        (&["plot", "F", "--out", "OUT"], "jsonl"),
        (&["ab", "F"], "toml"),
        (&["launch", "F"], "toml"),
        (&["graph", "F"], "toml"),
        (&["info", "F"], "mcap"),
        (&["export", "F", "--jsonl", "OUT/x.jsonl"], "mcap"),
        (&["compare", "F", "F"], "mcap"),
        (&["play", "F", "--domain", "DOMAIN"], "mcap"),
        (&["task", "check", "F"], "json"),
    ];
    let mut failures = Vec::new();
    for (args, ext) in cases {
        let junk = dir.path().join(format!("junk.{ext}"));
        std::fs::write(&junk, junk_bytes).unwrap();
        let missing = dir.path().join(format!("missing.{ext}"));
        for (what, file) in [("missing", &missing), ("junk", &junk)] {
            let argv: Vec<String> = args
                .iter()
                .map(|a| {
                    a.replace("OUT", p(&out))
                        .replace("DOMAIN", &play_domain)
                        .replace('F', p(file))
                })
                .collect();
            let argv: Vec<&str> = argv.iter().map(String::as_str).collect();
            let o = aware(&argv);
            let msg = both(&o);
            let named = msg.contains(&*file.file_name().unwrap().to_string_lossy());
            if o.status.code() != Some(1) || !named || msg.contains("panicked") {
                failures.push(format!(
                    "{what}: aware {}: exit {:?}, {msg}",
                    argv.join(" "),
                    o.status.code()
                ));
            }
        }
        let mut argv: Vec<&str> = args.iter().take_while(|a| **a != "F").copied().collect();
        argv.push("--no-such-option");
        let o = aware(&argv);
        if o.status.code() != Some(2) {
            failures.push(format!(
                "bad option: aware {}: exit {:?}",
                argv.join(" "),
                o.status.code()
            ));
        }
    }
    // Options a command does not use are not offered: ab runs offline, without a domain or a
    // speed.
    for opt in ["--speed", "--domain"] {
        let o = aware(&["ab", opt, "2"]);
        if o.status.code() != Some(2) {
            failures.push(format!("aware ab {opt} 2: exit {:?}", o.status.code()));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A lab fits the population prior on the people it ran before; a filter config that names it
/// starts every new person from them too, and a bad prior is refused with its file and fault.
#[test]
fn a_prior_fitted_on_earlier_people_starts_new_ones_and_a_bad_one_is_named() {
    let dir = tmp();
    let prior = common::fitted_prior(dir.path(), "101", "3", "6");
    let after = common::drawn_session(dir.path(), "102", "3", "6");
    // More people than a new person's prior holds as profiles of their own: said, with the
    // profiles that would hold them; as many as it holds: nothing said.
    let before = common::drawn_session(dir.path(), "101", "3", "6");
    for (profiles, note) in [(2, true), (4, false)] {
        let settings = dir.path().join(format!("profiles-{profiles}.toml"));
        std::fs::write(&settings, format!("[adaptive]\nprofiles = {profiles}\n")).unwrap();
        let out_file = dir.path().join(format!("prior-{profiles}.json"));
        let out = aware(&[
            "prior",
            p(&before),
            "-o",
            p(&out_file),
            "--config",
            p(&settings),
        ]);
        assert!(out.status.success(), "{}", both(&out));
        let err = text(&out.stderr);
        let said = "note: 3 people, more than the 2 profiles of their own a new person's prior \
                    gives them with 2 profiles";
        assert_eq!(err.contains(said), note, "{err}");
        assert_eq!(err.contains("profiles = 3 under [adaptive]"), note, "{err}");
    }
    let config = dir.path().join("filter.toml");
    std::fs::write(&config, format!("prior = {:?}\n", p(&prior))).unwrap();
    let log_loss_of = |predictor: &str, extra: &[&str]| -> f64 {
        let args = [
            &[p(&after), "--json", "--bootstrap", "0", "--particles", "0"],
            extra,
        ]
        .concat();
        let out = aware(&[&["eval"], &args[..]].concat());
        assert!(out.status.success(), "{}", both(&out));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        v["predictors"][predictor]["overall"]["log_loss"]
            .as_f64()
            .unwrap_or_else(|| panic!("no {predictor} in {v}"))
    };
    let log_loss = |extra: &[&str]| log_loss_of("filter", extra);
    let (alone, fitted) = (log_loss(&[]), log_loss(&["--config", p(&config)]));
    assert_ne!(alone, fitted, "the prior changed nothing");
    // The leave-one-participant-out filter starts from the prior's people too.
    let lopo = |extra: &[&str]| log_loss_of("filter_lopo", &[&["--lopo"], extra].concat());
    assert_ne!(
        lopo(&[]),
        lopo(&["--config", p(&config)]),
        "filter_lopo ignored the prior"
    );
    // The same prior, twice: the same predictions (a pure function of prior and stream).
    assert_eq!(
        fitted.to_bits(),
        log_loss(&["--config", p(&config)]).to_bits()
    );
    std::fs::write(&prior, r#"{"format": "aware.prior.v0", "people": []}"#).unwrap();
    let out = aware(&["eval", p(&after), "--config", p(&config)]);
    assert_eq!(out.status.code(), Some(1), "{}", both(&out));
    let err = text(&out.stderr);
    assert!(
        err.contains("prior-101.json is format aware.prior.v0; this build reads aware.prior.v1"),
        "{err}"
    );
}
