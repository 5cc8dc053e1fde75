//! The launcher's planning without processes: launch files with two made-up built-ins, the
//! typed builder, the start order, and the dry run.
#![allow(clippy::unwrap_used)] // a failing test may panic

use std::path::Path;
use std::time::Duration;

use aware_interfaces::services::{SA_ASSESSMENT, TASK_EVENTS, TASK_GRAPH};
use aware_runtime::{
    Exit, NoSettings, Ports, Process, ProcessDef, ProcessError, ServiceArgs, ServiceFile,
};

use crate::describe::{describe, dot};
use crate::plan::{Overrides, Plan, Scheduling, parse};

/// Publishes the stream.
struct Source;

impl Process for Source {
    type Settings = NoSettings;
    fn ports(_: &ServiceFile<NoSettings>) -> Ports {
        Ports::default()
            .publishes(TASK_GRAPH)
            .publishes(TASK_EVENTS)
    }
    fn run(_: &ServiceArgs, _: ServiceFile<NoSettings>) -> Result<Exit, ProcessError> {
        Ok(Exit::Done)
    }
}

#[derive(Debug, Default, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
struct SinkSettings {
    loud: bool,
}

/// Needs the stream; publishes assessments when `loud`.
struct Sink;

impl Process for Sink {
    type Settings = SinkSettings;
    fn ports(config: &ServiceFile<SinkSettings>) -> Ports {
        let ports = Ports::default().needs(TASK_EVENTS);
        if config.process.loud {
            ports.publishes(SA_ASSESSMENT)
        } else {
            ports
        }
    }
    fn validate(config: &ServiceFile<SinkSettings>) -> Result<(), String> {
        match config.experiment.participants {
            0..=20 => Ok(()),
            n => Err(format!("{n} participants is too many for a sink")),
        }
    }
    fn run(_: &ServiceArgs, _: ServiceFile<SinkSettings>) -> Result<Exit, ProcessError> {
        Ok(Exit::Done)
    }
}

const SOURCE: ProcessDef =
    ProcessDef::new::<Source>("source", "the stream").not_restartable("it numbers the stream");
const SINK: ProcessDef = ProcessDef::new::<Sink>("sink", "a consumer");
const REGISTRY: &[&ProcessDef] = &[&SOURCE, &SINK];

fn load(text: &str) -> Result<Plan, String> {
    parse(text, Path::new("t.toml"), &Overrides::default(), REGISTRY).map_err(|e| e.to_string())
}

fn names(plan: &Plan) -> Vec<&str> {
    plan.processes.iter().map(|p| p.name.as_str()).collect()
}

#[test]
fn processes_start_after_the_publishers_of_what_they_need() {
    let plan = load(
        "[[process]]\nname = \"late\"\nservice = \"sink\"\nconfig = { loud = true }\n\
         [[process]]\nname = \"src\"\nservice = \"source\"\n",
    )
    .unwrap();
    assert_eq!(names(&plan), ["src", "late"]);
    let sink = &plan.processes[1];
    assert_eq!(
        sink.publishes,
        ["aware/sa/assessment"],
        "ports follow the settings"
    );
    assert_eq!(sink.needs, ["aware/task/events"]);
    assert!(sink.config.contains("[process]") && sink.config.contains("loud = true"));
    assert_eq!(
        plan.builtin_config("sink").unwrap()["loud"].as_bool(),
        Some(true)
    );
}

#[test]
fn bad_launch_files_say_what_and_where() {
    let cases = [
        (
            "[[process]]\nname = \"s\"\nservice = \"sink\"\nconfig = { lodu = true }\n",
            "t.toml:4: config of s: unknown field `lodu`",
        ),
        (
            "[experiment]\nparticipants = 30\n[[process]]\nname = \"s\"\nservice = \"sink\"\n",
            "t.toml:4: config of s: 30 participants is too many for a sink",
        ),
        (
            "[[process]]\nname = \"s\"\nservice = \"source\"\nrestart = { on_failure = {} }\n",
            "t.toml:2: the source cannot be restarted (it numbers the stream)",
        ),
        (
            "[[process]]\nname = \"x\"\nservice = \"plotter\"\n",
            "t.toml:3: service = \"plotter\" is not a built-in service (source, sink)",
        ),
        (
            "[[process]]\nname = \"s\"\nservice = \"source\"\npriority = 0\n",
            "t.toml:4: priority = 0: a SCHED_FIFO priority is 1 to 99",
        ),
        (
            "[[process]]\nname = \"s\"\nservice = \"source\"\nnice = 20\n",
            "t.toml:4: nice = 20: a niceness is 1 to 19",
        ),
        (
            "[[process]]\nname = \"s\"\nservice = \"source\"\npriority = 5\nnice = 3\n",
            "t.toml:5: nice with priority: a process is either real-time",
        ),
        (
            "[[process]]\nname = \"a b\"\nservice = \"source\"\n",
            "t.toml:2: process name \"a b\": use letters",
        ),
        (
            "[[process]]\nname = \"q\"\nexec = \"true\"\nneeds = [\"lab/nothing\"]\n",
            "t.toml:4: needs = \"lab/nothing\": no process publishes it",
        ),
        ("[graph]\n", "t.toml: no [[process]]"),
        // Values out of their range, with their line.
        (
            "[experiment]\nseed = 1\nspeed = inf\n",
            "t.toml:3: experiment.speed = inf is out of range: experiment time runs 0 < speed <= 1000",
        ),
        (
            "[experiment]\nspeed = 1e308\n",
            "t.toml:2: experiment.speed = 1e308 is out of range",
        ),
        (
            "[experiment]\nspeed = 0.0\n",
            "t.toml:2: experiment.speed = 0.0 is out of range",
        ),
        (
            "[experiment]\nseed = 18446744073709551615\n",
            "t.toml:2: experiment.seed = 18446744073709551615 is out of range: a seed is 0 to 9223372036854775807",
        ),
        (
            "[experiment]\n\nparticipants = 0\n",
            "t.toml:3: experiment.participants = 0 is out of range: 1 to 1000",
        ),
        (
            "[experiment]\nepisodes = 4000000000\n",
            "t.toml:2: experiment.episodes = 4000000000 is out of range: 0 to 10000",
        ),
        (
            "[graph]\nstop_timeout_ms = 0\n[[process]]\nname = \"s\"\nservice = \"source\"\n",
            "graph.stop_timeout_ms = 0 is out of range",
        ),
        (
            "[graph]\nstall_timeout_s = nan\n[[process]]\nname = \"s\"\nservice = \"source\"\n",
            "graph.stall_timeout_s = NaN is out of range: 0 (never) to 86400.0 seconds",
        ),
        (
            "[[process]]\nname = \"s\"\nservice = \"sink\"\nrestart = { on_failure = { backoff_ms = 18446744073709551615 } }\n",
            "t.toml:2: restart of s: max_restarts is 0 to 1000, backoff_ms 0 to 60000",
        ),
    ];
    for (text, expected) in cases {
        let err = load(text).unwrap_err();
        assert!(
            err.contains(expected),
            "{err:?} should contain {expected:?}"
        );
    }
}

#[test]
fn command_line_values_are_checked_and_named_by_their_flag() {
    let over = Overrides {
        speed: Some(1e308),
        ..Default::default()
    };
    let text = "[[process]]\nname = \"s\"\nservice = \"source\"\n";
    let err = parse(text, Path::new("t.toml"), &over, REGISTRY)
        .unwrap_err()
        .to_string();
    assert!(err.starts_with("--speed 1e308 is out of range"), "{err}");
    let over = Overrides {
        seed: Some(u64::MAX),
        ..Default::default()
    };
    let err = parse(text, Path::new("t.toml"), &over, REGISTRY)
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("--seed 18446744073709551615 is out of range"),
        "{err}"
    );
}

#[test]
fn a_cycle_is_named_with_its_lines() {
    let err = load(
        "[[process]]\nname = \"p\"\nexec = \"true\"\npublishes = [\"lab/p\"]\nneeds = [\"lab/q\"]\n\
         [[process]]\nname = \"q\"\nexec = \"true\"\npublishes = [\"lab/q\"]\nneeds = [\"lab/p\"]\n",
    )
    .unwrap_err();
    assert!(
        err.contains("the required services form a cycle: p (line 2) -> q (line 7) -> p (line 2)"),
        "{err}"
    );
}

#[test]
fn the_builder_makes_the_same_plan_and_the_dry_run_shows_it() {
    let mut plan = Plan::new(Default::default())
        .with(&SINK, &SinkSettings { loud: false })
        .unwrap()
        .with(&SOURCE, &NoSettings {})
        .unwrap()
        .ordered()
        .unwrap();
    assert_eq!(names(&plan), ["source", "sink"]);
    assert!(
        plan.clone().with(&SINK, &SinkSettings::default()).is_err(),
        "one name, one process"
    );
    plan.processes[0].cpus = vec![0];
    plan.processes[0].scheduling = Scheduling::Fifo(11);
    let text = describe(&plan);
    assert!(text.starts_with("a plan built in code\n"), "{text}");
    assert!(
        text.contains("runs on:    CPUs [0], SCHED_FIFO 11"),
        "{text}"
    );
    plan.processes[1].scheduling = Scheduling::Nice(7);
    let shown = describe(&plan);
    assert!(
        shown.contains("runs on:    any CPU, ordinary, nice 7"),
        "{shown}"
    );
    assert!(
        text.contains("aware/task/events          aware.TaskEvent.v1         published by source; subscribed by sink, launcher"),
        "{text}"
    );
    let dot = dot(&plan);
    assert!(
        dot.contains("\"source\" -> \"aware/task/events\";"),
        "{dot}"
    );
    assert!(
        dot.contains("\"aware/task/events\" -> \"sink\" [style=solid];"),
        "{dot}"
    );
}

#[test]
fn the_recorder_is_added_last_records_every_topic_and_stops_last() {
    let mut plan = Plan::new(Default::default())
        .with(&SOURCE, &NoSettings {})
        .unwrap();
    plan.add_recorder(
        Path::new("out.mcap"),
        Vec::new(),
        vec!["aware/sa/*".into()],
        "test".into(),
    )
    .unwrap();
    let recorder = plan.processes.last().unwrap();
    assert_eq!(recorder.builtin_name(), Some("recorder"));
    assert!(recorder.stop_last && recorder.publishes.is_empty());
    assert!(
        recorder
            .subscribes
            .contains(&"aware/task/events".to_string())
    );
    assert!(
        !recorder
            .subscribes
            .iter()
            .any(|t| t.starts_with("aware/sa/")),
        "what it excludes it does not subscribe to"
    );
    assert!(
        plan.add_recorder(
            Path::new("again.mcap"),
            Vec::new(),
            Vec::new(),
            "test".into()
        )
        .is_err()
    );
}

#[test]
fn a_domain_is_taken_by_one_launcher_at_a_time_and_free_again_when_it_goes() {
    use crate::supervise::DomainLock;
    let domain = format!("lock{}", std::process::id());
    let first = DomainLock::take(&domain).unwrap();
    let second = DomainLock::take(&domain).unwrap_err().to_string();
    assert!(
        second.contains(&format!(
            "domain {domain} is in use: its launcher runs as pid {}",
            std::process::id()
        )),
        "{second}"
    );
    // The first launcher removes its domain's files, the lock's among them, then goes.
    aware_runtime::remove_domain(&domain);
    drop(first);
    let again = DomainLock::take(&domain).unwrap();
    drop(again);
    aware_runtime::remove_domain(&domain);
}

/// A child's end wakes the launcher's loop through a node it makes in the domain, which can
/// fail; the loop then finds the end at its next supervision, not never (a session without a
/// stall watchdog, as a lab's, used to sleep until the next event that would never come).
#[test]
fn a_death_whose_wake_up_is_lost_is_still_found() {
    struct Idle;
    impl crate::supervise::Observer for Idle {
        fn listeners(&self) -> Vec<&aware_runtime::PortListener> {
            Vec::new()
        }
        fn step(&self) -> Result<(), aware_runtime::RuntimeError> {
            Ok(())
        }
        fn caught_up(&self, _: u64) -> bool {
            false
        }
        fn progress(&self) -> (u64, u64, usize) {
            (0, 0, 0)
        }
    }
    let domain = format!("lostwake{}", std::process::id());
    let over = Overrides {
        domain: Some(domain.clone()),
        ..Overrides::default()
    };
    let text = "[graph]\nstall_timeout_s = 0\n\n[[process]]\nname = \"brief\"\nexec = \"sh\"\n\
                args = [\"-c\", \"sleep 0.3; exit 3\"]\n";
    let plan = parse(text, Path::new("t.toml"), &over, REGISTRY).unwrap();
    crate::supervise::LOSE_WAKES.store(true, std::sync::atomic::Ordering::SeqCst);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut graph =
            crate::supervise::start(&plan, &crate::Silent, Duration::from_secs(5)).unwrap();
        graph.wait_ready(Duration::from_secs(5)).unwrap();
        graph.run(&Idle).unwrap();
        let failure = graph.failure().map(str::to_string);
        graph.close();
        let _ = tx.send(failure);
    });
    // Generous: the death comes after 0.3 s and is found within a supervision period.
    let failure = rx.recv_timeout(Duration::from_secs(60));
    aware_runtime::remove_domain(&domain);
    let failure = failure.expect("the loop slept through the death of its only process");
    assert_eq!(
        failure.as_deref(),
        Some("required process brief died (exit code 3) and cannot be kept alive")
    );
}

/// Behind a bridge the task's topic and the events' cross apart: the events of an episode
/// whose task has not come yet wait for it, and one whose task never comes is taken without
/// it once a later episode's has.
#[test]
fn events_that_come_before_their_task_wait_for_it() {
    use aware_core::rules::Event;
    use aware_core::task::{Actor, Colour, EdgeId, StateId, TaskGraph};
    use aware_interfaces::messages::TaskEventMsg;
    let plan = load("[[process]]\nname = \"src\"\nservice = \"source\"\n").unwrap();
    let ev = |seq: u64, episode: u32, e: Event| {
        TaskEventMsg::from_event(seq, seq * 1_000_000, 1, episode, &e)
    };
    let mut s = crate::watch::Session::default();
    let lines = s.take(
        &plan,
        vec![ev(0, 0, Event::PreviewStart), ev(1, 0, Event::PreviewEnd)],
    );
    assert!(lines.is_empty());
    assert_eq!(s.events, 0, "taken before its task");
    s.add_task(1, 0, TaskGraph::single_press());
    let lines = s.take(
        &plan,
        vec![
            ev(
                2,
                0,
                Event::HumanPress {
                    colour: Colour::Red,
                },
            ),
            ev(
                3,
                0,
                Event::Transition {
                    edge: EdgeId(0),
                    from: StateId(0),
                    to: StateId(1),
                    actor: Actor::Human,
                },
            ),
            ev(
                4,
                0,
                Event::EpisodeEnd {
                    mistakes: 0,
                    duration_ns: 4_000_000,
                    score: -1.0,
                },
            ),
        ],
    );
    assert_eq!(lines.len(), 1, "{lines:?}");
    assert!(lines[0].starts_with("episode 1/"), "{lines:?}");
    assert_eq!(s.events, 5);
    // Episode 1's task never comes; episode 2's does: episode 1's events are taken without
    // it (the episode is lost, as it was before), and episode 2's follow.
    assert!(
        s.take(&plan, vec![ev(5, 1, Event::PreviewStart)])
            .is_empty()
    );
    assert_eq!(s.events, 5);
    s.add_task(1, 2, TaskGraph::single_press());
    s.take(&plan, vec![ev(6, 2, Event::PreviewStart)]);
    assert_eq!(s.events, 7);
    assert_eq!((s.begun, s.episodes.len()), (3, 1), "episode 1 had no task");
    assert_eq!(
        s.episodes[0].events.len(),
        5,
        "every event of episode 0 kept"
    );
}

#[test]
fn a_process_given_a_niceness_runs_at_it_and_the_launch_file_names_it() {
    let plan = load("[[process]]\nname = \"s\"\nservice = \"source\"\nnice = 7\n").unwrap();
    assert_eq!(plan.processes[0].scheduling, Scheduling::Nice(7));
    let p = crate::plan::ProcessPlan {
        scheduling: Scheduling::Nice(7),
        ..crate::plan::ProcessPlan::exec("sleeper", "sleep".into(), vec!["30".into()])
    };
    let place = crate::spawn::Place {
        domain: "unused".into(),
        origin_ns: 0,
        speed: 1.0,
        rejoin: false,
        publishers: String::new(),
    };
    let (tx, rx) = std::sync::mpsc::channel();
    let pid = crate::spawn::spawn(&p, &place, tx, || {}).unwrap();
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"));
    crate::spawn::signal_group(pid, libc::SIGKILL);
    let _ = rx.recv_timeout(std::time::Duration::from_secs(10));
    // The fields after the command's parenthesis: state is the first, nice the 17th.
    let stat = stat.unwrap();
    let after = &stat[stat.rfind(')').unwrap() + 2..];
    let nice: i32 = after.split(' ').nth(16).unwrap().parse().unwrap();
    assert_eq!(nice, 7, "{stat}");
}
