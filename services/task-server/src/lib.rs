//! The task server: generates each episode's task, owns the true state, applies the rules
//! (preview, gathering delays, mistakes, score) and is the sequencer — every accepted input
//! becomes one numbered event on the one authoritative stream (`aware/task/events`), stamped
//! with its experiment time on arrival. The filter and the arbiter are pure functions of that
//! stream.

use aware_core::experiment::{ExperimentConfig, session_tasks};
use aware_core::rules::{Episode, Event, TimedEvent};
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
            if c.kind == control_kind::START && matches!(phase, Phase::Waiting) {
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
                let r = match (
                    m.kind,
                    aware_core::task::Colour::from_index(usize::from(m.colour)),
                ) {
                    (motion_kind::MOTION_START, Some(c)) => {
                        episode.robot_motion_start(now, c, m.duration_ns, &mut out)
                    }
                    (motion_kind::PRESS, Some(c)) => episode.robot_press(now, c, &mut out),
                    _ => {
                        rejects.reject(
                            "arm",
                            &format!("kind {} colour {} out of range", m.kind, m.colour),
                        );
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
                let next = screen_for(episode, seq - 1, e.t_ns, &e.event);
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
                        control_out.send(ControlMsg {
                            kind: control_kind::SESSION_END,
                            events: seq,
                        })?;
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
                        content: screen_content::TASK,
                        robot_target: NO_COLOUR,
                        last_colour: NO_COLOUR,
                        ..Default::default()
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

/// What the screen shows after `event`.
fn screen_for(episode: &Episode, seq: u64, t_ns: u64, event: &Event) -> ScreenMsg {
    let task = episode.task();
    let mut s = ScreenMsg {
        seq,
        t_ns,
        content: screen_content::BLANK,
        last_colour: NO_COLOUR,
        robot_target: episode
            .robot_target()
            .map_or(NO_COLOUR, |c| c.index() as u8),
        state: episode.state().0,
        turn: match episode.turn() {
            Some(aware_core::task::Actor::Robot) => 0,
            Some(aware_core::task::Actor::Human) => 1,
            None => 2,
        },
        ..Default::default()
    };
    if matches!(event, Event::PreviewStart) {
        s.content = screen_content::TASK;
    } else if let Event::Shown { kind } = event {
        s.content = match kind {
            aware_core::rules::GatherKind::Task => screen_content::TASK,
            aware_core::rules::GatherKind::State => screen_content::STATE,
            aware_core::rules::GatherKind::Robot => screen_content::ROBOT,
        };
    } else if episode.display_shown() {
        s.content = match episode.held() {
            Some(aware_core::rules::GatherKind::Task) => screen_content::TASK,
            Some(aware_core::rules::GatherKind::State) => screen_content::STATE,
            Some(aware_core::rules::GatherKind::Robot) => screen_content::ROBOT,
            None => screen_content::BLANK,
        };
    }
    if let Some(&e) = task.incoming(episode.state()).first() {
        s.last_colour = task.edge(e).colour.index() as u8;
    }
    for &e in task.outgoing(episode.state()) {
        let _ = iceoryx2_push(&mut s, task.edge(e).colour.index() as u8);
    }
    s
}

fn iceoryx2_push(s: &mut ScreenMsg, colour: u8) -> bool {
    use aware_interfaces::messages::Vector;
    s.next_colours.push(colour).is_ok()
}
