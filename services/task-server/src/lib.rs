//! The task server: generates each episode's task, owns the true state, applies the rules
//! (preview, gathering delays, mistakes, score) and is the sequencer — every accepted input
//! becomes one numbered event on the one authoritative stream (`aware/task/events`), stamped
//! with its experiment time on arrival. The filter and the arbiter are pure functions of that
//! stream.

use aware_core::agent::RobotOutput;
use aware_core::experiment::{ExperimentConfig, session_tasks};
use aware_core::rules::{Episode, Event, Screen, ScreenContent, TimedEvent};
use aware_core::task::TaskGraph;
use aware_interfaces::messages::*;
use aware_interfaces::services;
use aware_runtime::{Exit, Next, Rejects, RuntimeError, ServiceArgs, announce_ready, run_loop};

#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default)]
    experiment: ExperimentConfig,
    #[serde(default)]
    process: Settings,
}

#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Settings {
    /// Start at once instead of waiting for the launcher's START.
    autostart: bool,
    /// Play this task (JSON, as `aware task generate` writes it) in every episode instead of
    /// generating one per episode.
    task_file: Option<String>,
}

/// The task of every episode from `path`.
fn load_task(path: &str) -> Result<TaskGraph, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {path}: {e}"))?;
    let record: aware_interfaces::log::TaskRecord =
        serde_json::from_str(&text).map_err(|e| format!("{path} is not a task record: {e}"))?;
    record
        .to_task()
        .map_err(|e| format!("{path} is not a valid task: {e}"))
}

#[allow(clippy::large_enum_variant)] // one value, held for the whole run
enum Phase {
    Waiting,
    Running { slot: usize, episode: Episode },
    Gap { slot: usize, until_ns: u64 },
    Done,
}

/// Runs the task server until the session ends or a signal arrives.
pub fn run(args: &ServiceArgs) -> Result<Exit, RuntimeError> {
    let file: File = args.parse()?;
    let config = file.experiment;
    let clock = args.clock();
    let rt = args.runtime()?;
    let graph_out = rt.publisher(services::TASK_GRAPH)?;
    let events_out = rt.publisher(services::TASK_EVENTS)?;
    let screen_out = rt.publisher(services::SCREEN)?;
    let control_out = rt.publisher(services::LAUNCH_CONTROL)?;
    let buttons = rt.subscriber(services::BOARD_BUTTONS)?;
    let motion = rt.subscriber(services::ARM_MOTION)?;
    let control = rt.subscriber(services::LAUNCH_CONTROL)?;
    let interventions = rt.subscriber(services::SA_INTERVENTION)?;
    let _ready = announce_ready(&rt)?;

    let config_error = |what: String| RuntimeError::Config {
        process: args.name.clone(),
        what,
    };
    let tasks: Vec<TaskGraph> = match &file.process.task_file {
        Some(path) => {
            let task = load_task(path).map_err(config_error)?;
            let n = config.session.habituation_episodes + config.session.episodes;
            vec![task; n]
        }
        None => session_tasks(&config.session, config.seed)
            .map_err(|e| config_error(e.to_string()))?
            .into_iter()
            .map(|(_, t)| t)
            .collect(),
    };
    let people: Vec<u32> = config.population().iter().map(|p| p.id).collect();
    let slots = people.len() * tasks.len();
    let mut phase = if file.process.autostart {
        Phase::Gap {
            slot: 0,
            until_ns: 0,
        }
    } else {
        Phase::Waiting
    };
    let mut seq = 0u64;
    let mut last_ns = 0u64;
    let mut rejects = Rejects::default();
    let mut screen = ScreenMsg::default();
    let gap_ns = config.session.episode_gap_ms * 1_000_000;
    let mut out: Vec<TimedEvent> = Vec::new();
    // The stamp of the input that caused each event of `out` (0 for timers).
    let mut sources: Vec<u64> = Vec::new();
    let listeners = [
        buttons.listener(),
        motion.listener(),
        control.listener(),
        interventions.listener(),
    ];
    // The first event of the running episode: an intervention decided before it is stale.
    let mut episode_first_seq = 0u64;
    let where_of = |slot: usize| (people[slot / tasks.len()], slot % tasks.len());

    run_loop(&listeners, || {
        let now = clock.now_ns().max(last_ns);
        last_ns = now;
        control.drain(|c| {
            if c.is(ControlKind::Start) && matches!(phase, Phase::Waiting) {
                phase = Phase::Gap {
                    slot: 0,
                    until_ns: now,
                };
            }
        })?;
        if let Phase::Running { episode, .. } = &mut phase {
            buttons.drain(|b| match b.input() {
                Ok(input) => {
                    let r = match input {
                        ButtonInput::Press(c) => episode.human_press(now, c, &mut out),
                        ButtonInput::Hold(k) => episode.gather_start(now, k, &mut out),
                        ButtonInput::Release(k) => episode.gather_end(now, k, &mut out),
                    };
                    if let Err(e) = r {
                        rejects.reject("board", &e);
                    }
                    sources.resize(out.len(), b.t_ns);
                }
                Err(e) => rejects.reject("board", &e),
            })?;
            motion.drain(|m| {
                let r = match RobotOutput::try_from(m) {
                    Ok(RobotOutput::MotionStart {
                        target,
                        duration_ns,
                    }) => episode.robot_motion_start(now, target, duration_ns, &mut out),
                    Ok(RobotOutput::Press(c)) => episode.robot_press(now, c, &mut out),
                    Err(e) => {
                        rejects.reject("arm", &e);
                        return;
                    }
                };
                if let Err(e) = r {
                    rejects.reject("arm", &e);
                }
                sources.resize(out.len(), m.t_ns);
            })?;
            interventions.drain(|i| {
                if i.seq < episode_first_seq {
                    rejects.reject("arbiter", &"an intervention for an earlier episode");
                    return;
                }
                match i.kind() {
                    Ok(kind) => {
                        if let Err(e) = episode.show(now, kind, &mut out) {
                            rejects.reject("arbiter", &e);
                        }
                    }
                    Err(e) => rejects.reject("arbiter", &e),
                }
                sources.resize(out.len(), i.t_ns);
            })?;
            episode.advance(now, &mut out);
        } else {
            // Inputs between episodes belong to no episode.
            buttons.drain(|_| rejects.reject("board", &"input between episodes"))?;
            motion.drain(|_| rejects.reject("arm", &"input between episodes"))?;
            interventions.drain(|_| {})?;
        }
        // Publish what happened, in order, numbered.
        let (pid, k) = match &phase {
            Phase::Running { slot, .. } => where_of(*slot),
            _ => (0, 0),
        };
        sources.resize(out.len(), 0);
        for (e, source) in out.drain(..).zip(sources.drain(..)) {
            let mut msg = TaskEventMsg::from_event(seq, e.t_ns, pid, k as u32, &e.event);
            msg.input_ns = source;
            events_out.publish(msg)?;
            seq += 1;
            if let Phase::Running { episode, .. } = &phase {
                let next = ScreenMsg {
                    seq: seq - 1,
                    t_ns: e.t_ns,
                    ..(&screen_for(episode, &e.event)).into()
                };
                if next.content != screen.content
                    || next.state != screen.state
                    || next.robot_target != screen.robot_target
                {
                    screen = next.clone();
                    screen_out.publish(next)?;
                }
            }
        }
        // One wake-up per subscriber for everything this input caused, the events first: they
        // are the hot path.
        events_out.flush()?;
        screen_out.flush()?;
        // Move between episodes.
        loop {
            match &mut phase {
                Phase::Running { slot, episode } if episode.is_done() => {
                    let slot = *slot;
                    phase = Phase::Gap {
                        slot: slot + 1,
                        until_ns: now + gap_ns,
                    };
                }
                Phase::Gap { slot, until_ns } if *until_ns <= now => {
                    let slot = *slot;
                    if slot >= slots {
                        control_out.send(ControlMsg::session_end(seq))?;
                        tracing::info!(events = seq, rejected = rejects.count, "session over");
                        phase = Phase::Done;
                        continue;
                    }
                    let (pid, k) = where_of(slot);
                    let task = tasks[k].clone();
                    let msg = TaskGraphMsg::from_task(pid, k as u32, &task).map_err(|e| {
                        RuntimeError::Config {
                            process: "task-server".into(),
                            what: e.to_string(),
                        }
                    })?;
                    graph_out.publish(msg)?;
                    let episode = Episode::start(task, config.session.rules.clone(), now, &mut out);
                    episode_first_seq = seq;
                    for e in out.drain(..) {
                        events_out.publish(TaskEventMsg::from_event(
                            seq, e.t_ns, pid, k as u32, &e.event,
                        ))?;
                        seq += 1;
                    }
                    screen = ScreenMsg {
                        seq: seq - 1,
                        t_ns: now,
                        ..(&episode_start_screen()).into()
                    };
                    screen_out.publish(screen.clone())?;
                    phase = Phase::Running { slot, episode };
                }
                _ => break,
            }
        }
        graph_out.flush()?;
        events_out.flush()?;
        screen_out.flush()?;
        tracing::debug!(now, seq, "step");
        Ok(match &phase {
            Phase::Done => Next::Stop,
            Phase::Waiting => Next::Wait(None),
            Phase::Gap { until_ns, .. } => Next::Wait(Some(clock.until(*until_ns))),
            Phase::Running { episode, .. } => {
                Next::Wait(episode.next_deadline().map(|t| clock.until(t)))
            }
        })
    })
}

/// The screen as an episode begins: the task. Its state display is empty (state 0, the
/// robot's turn code, no colours), as the wire has always carried it.
fn episode_start_screen() -> Screen {
    Screen {
        content: ScreenContent::Task,
        state: aware_core::task::StateId(0),
        turn: Some(aware_core::task::Actor::Robot),
        last_colour: None,
        next_colours: Vec::new(),
        robot_target: None,
    }
}

/// What the screen shows after `event`.
fn screen_for(episode: &Episode, event: &Event) -> Screen {
    let task = episode.task();
    let content = match event {
        Event::PreviewStart => ScreenContent::Task,
        Event::Shown { kind } => ScreenContent::of(*kind),
        _ => match episode.held() {
            Some(kind) if episode.display_shown() => ScreenContent::of(kind),
            _ => ScreenContent::Blank,
        },
    };
    // Issue 14: the state display names the first edge into the state, not the edge taken
    // (`episode.last_edge()`); kept so until that fix.
    let last = task.incoming(episode.state()).first().copied();
    Screen {
        content,
        state: episode.state(),
        turn: episode.turn(),
        last_colour: last.map(|e| task.edge(e).colour),
        next_colours: task
            .outgoing(episode.state())
            .iter()
            .map(|&e| task.edge(e).colour)
            .collect(),
        robot_target: episode.robot_target(),
    }
}
