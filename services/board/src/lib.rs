//! Board I/O: the human's board (9 colour buttons, 3 gathering buttons) as seen by the graph.
//! Backends, chosen in the launch file:
//! - `sim`: the simulated participants, reacting to the live event stream (what the screen
//!   shows, the robot's sound, the buzz of a mistake) in real or scaled time;
//! - `lines`: a line protocol on stdin/stdout that a lab's hardware bridge or a script speaks
//!   (see the README): one line per press, hold or release in, one line per screen update,
//!   sound and buzz out.

use std::collections::BTreeMap;
use std::io::{BufRead, Write};

use aware_core::agent::HumanAgent;
use aware_core::experiment::{ExperimentConfig, participant_seed};
use aware_core::participant::Participant;
use aware_core::rules::{Event, GatherKind, Screen, ScreenContent};
use aware_core::task::{Actor, Colour, TaskGraph};
use aware_interfaces::messages::*;
use aware_interfaces::services;
use aware_runtime::{
    EpisodeStream, Exit, Next, Rejects, RuntimeError, ServiceArgs, announce_ready, fire_due,
    run_loop,
};

#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default)]
    experiment: ExperimentConfig,
    #[serde(default)]
    process: Settings,
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Settings {
    backend: Backend,
    /// `bench`: how many presses, how many per second, and of which colour (one that is no
    /// transition anywhere, so that every press is a mistake and the episode never ends).
    events: u64,
    rate_hz: f64,
    colour: String,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            backend: Backend::Sim,
            events: 10_000,
            rate_hz: 200.0,
            colour: "brown".into(),
        }
    }
}

#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
enum Backend {
    #[default]
    Sim,
    Lines,
    /// The latency benchmark's load: presses at a fixed rate.
    Bench,
}

/// Runs the board until a signal arrives.
pub fn run(args: &ServiceArgs) -> Result<Exit, RuntimeError> {
    let file: File = args.parse()?;
    match file.process.backend {
        Backend::Sim => run_sim(args, &file.experiment),
        Backend::Lines => run_lines(args),
        Backend::Bench => run_bench(args, &file.process),
    }
}

fn run_sim(args: &ServiceArgs, config: &ExperimentConfig) -> Result<Exit, RuntimeError> {
    let clock = args.clock();
    let rt = args.runtime()?;
    let graphs = rt.subscriber(services::TASK_GRAPH)?;
    let events = rt.subscriber(services::TASK_EVENTS)?;
    let buttons = rt.publisher(services::BOARD_BUTTONS)?;
    let _ready = announce_ready(&rt)?;
    let people: BTreeMap<u32, HumanAgent> = config
        .population()
        .into_iter()
        .map(|p| {
            let seed = participant_seed(config.seed, p.id);
            (p.id, HumanAgent::new(Participant::new(p.params, seed)))
        })
        .collect();
    let mut people = people;
    let mut stream = EpisodeStream::default();
    let mut current: Option<(u32, TaskGraph)> = None;
    let mut seq = 0u64;
    let listeners = [graphs.listener(), events.listener()];
    run_loop(&listeners, || {
        stream.feed(&graphs, &events, |item| {
            let Some(agent) = people.get_mut(&item.participant) else {
                return;
            };
            if matches!(item.event, Event::PreviewStart) {
                agent.begin_episode(item.task);
                current = Some((item.participant, item.task.clone()));
            }
            if current
                .as_ref()
                .is_some_and(|(p, _)| *p == item.participant)
            {
                agent.on_event(item.task, item.t_ns, &item.event);
            }
        })?;
        let Some((pid, task)) = &current else {
            return Ok(Next::Wait(None));
        };
        let Some(agent) = people.get_mut(pid) else {
            return Ok(Next::Wait(None));
        };
        fire_due(
            &clock,
            agent,
            |a| a.next_deadline(),
            |a, now| a.on_deadline(task, now),
            |out, now| {
                buttons.send(ButtonMsg::new(seq, now, (&out).into()))?;
                seq += 1;
                Ok(())
            },
        )
    })
}

fn run_bench(args: &ServiceArgs, settings: &Settings) -> Result<Exit, RuntimeError> {
    let colour = Colour::from_name(&settings.colour).ok_or_else(|| RuntimeError::Config {
        process: args.name.clone(),
        what: format!("unknown colour {:?}", settings.colour),
    })?;
    let clock = args.clock();
    let rt = args.runtime()?;
    let events = rt.subscriber(services::TASK_EVENTS)?;
    let buttons = rt.publisher(services::BOARD_BUTTONS)?;
    let _ready = announce_ready(&rt)?;
    let period = std::time::Duration::from_secs_f64(1.0 / settings.rate_hz.max(0.001));
    // Wait for the episode to run, then stop listening: the load generator must not add a
    // process to wake for every event it causes.
    let mut running = false;
    let exit = run_loop(&[events.listener()], || {
        events.drain(|e| running |= e.event_kind() == Ok(EventKind::PreviewEnd))?;
        Ok(if running {
            Next::Stop
        } else {
            Next::Wait(None)
        })
    })?;
    if exit == Exit::Signal {
        return Ok(exit);
    }
    drop(events);
    // The presses, paced by the clock (this is the human, not the graph under test).
    let mut next = std::time::Instant::now();
    for sent in 0..settings.events {
        let wait = next.saturating_duration_since(std::time::Instant::now());
        std::thread::sleep(wait);
        buttons.send(ButtonMsg::new(
            sent,
            clock.now_ns(),
            ButtonInput::Press(colour),
        ))?;
        next += period;
    }
    // Then sleep until stopped (the control service carries nothing for the board).
    let control = rt.subscriber(services::LAUNCH_CONTROL)?;
    run_loop(&[control.listener()], || {
        control.drain(|_| {})?;
        Ok(Next::Wait(None))
    })
}

/// Parses one line of the board protocol: `press <colour>`, `hold <task|state|robot>`,
/// `release <task|state|robot>`; blank lines and `#` comments are `None`.
pub fn parse_line(line: &str) -> Result<Option<ButtonInput>, String> {
    let line = line.split('#').next().unwrap_or("").trim();
    if line.is_empty() {
        return Ok(None);
    }
    let mut words = line.split_whitespace();
    let verb = words.next().unwrap_or("");
    let arg = words
        .next()
        .ok_or_else(|| format!("{verb:?} needs an argument"))?;
    if let Some(extra) = words.next() {
        return Err(format!("unexpected {extra:?} after {verb} {arg}"));
    }
    let gather = |a: &str| {
        GatherKind::from_name(a)
            .ok_or_else(|| format!("unknown gathering button {a:?} (task, state or robot)"))
    };
    match verb {
        "press" => Colour::from_name(arg)
            .map(|c| Some(ButtonInput::Press(c)))
            .ok_or_else(|| {
                let names: Vec<&str> = Colour::ALL.iter().map(|c| c.name()).collect();
                format!("unknown button {arg:?} (one of {})", names.join(", "))
            }),
        "hold" => Ok(Some(ButtonInput::Hold(gather(arg)?))),
        "release" => Ok(Some(ButtonInput::Release(gather(arg)?))),
        other => Err(format!(
            "unknown command {other:?} (press, hold or release)"
        )),
    }
}

fn colour_name(c: Option<Colour>) -> &'static str {
    c.map_or("-", Colour::name)
}

/// One line describing a screen update.
pub fn screen_line(s: &Screen) -> String {
    match s.content {
        ScreenContent::Task => "screen task".to_string(),
        ScreenContent::State => {
            let next: Vec<&str> = s.next_colours.iter().map(|c| c.name()).collect();
            format!(
                "screen state {} turn={} last={} next={}",
                s.state,
                s.turn.map_or("none", Actor::name),
                colour_name(s.last_colour),
                next.join(",")
            )
        }
        ScreenContent::Robot => format!("screen robot {}", colour_name(s.robot_target)),
        ScreenContent::Blank => "screen blank".to_string(),
    }
}

fn run_lines(args: &ServiceArgs) -> Result<Exit, RuntimeError> {
    let clock = args.clock();
    let rt = args.runtime()?;
    let screen = rt.subscriber(services::SCREEN)?;
    let events = rt.subscriber(services::TASK_EVENTS)?;
    // The input side runs on its own thread with its own node: stdin blocks.
    let input_args = ServiceArgs {
        name: format!("{}-input", args.name),
        ..args.clone()
    };
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), String>>();
    std::thread::spawn(move || {
        let rt = match input_args.runtime() {
            Ok(rt) => rt,
            Err(e) => {
                let _ = ready_tx.send(Err(e.to_string()));
                return;
            }
        };
        let buttons = match rt.publisher(services::BOARD_BUTTONS) {
            Ok(p) => p,
            Err(e) => {
                let _ = ready_tx.send(Err(e.to_string()));
                return;
            }
        };
        let _ = ready_tx.send(Ok(()));
        let mut seq = 0u64;
        for (i, line) in std::io::stdin().lock().lines().enumerate() {
            let Ok(line) = line else { break };
            match parse_line(&line) {
                Ok(Some(input)) => {
                    if buttons
                        .send(ButtonMsg::new(seq, clock.now_ns(), input))
                        .is_err()
                    {
                        break;
                    }
                    seq += 1;
                }
                Ok(None) => {}
                Err(e) => eprintln!("board: stdin line {}: {e}", i + 1),
            }
        }
    });
    match ready_rx.recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return Err(RuntimeError::Wait(e)),
        Err(_) => return Err(RuntimeError::Wait("the input thread died".into())),
    }
    let _ready = announce_ready(&rt)?;
    let listeners = [screen.listener(), events.listener()];
    let stdout = std::io::stdout();
    let mut rejects = Rejects::default();
    run_loop(&listeners, || {
        let mut out = stdout.lock();
        events.drain(|e| {
            let line = match e.to_event() {
                Ok(Event::PreviewStart) => format!("episode {} {} start", e.participant, e.episode),
                Ok(Event::RobotPress { .. }) => "sound".to_string(),
                Ok(Event::Mistake { .. }) => "buzz".to_string(),
                // An intervention: the robot shows the task, the state or its choice (the
                // screen line that follows says what).
                Ok(Event::Shown { kind }) => format!("shown {}", kind.name()),
                Ok(Event::EpisodeEnd {
                    mistakes,
                    duration_ns,
                    score,
                }) => format!(
                    "episode {} {} end mistakes={mistakes} time={:.3} score={score:.3}",
                    e.participant,
                    e.episode,
                    duration_ns as f64 * 1e-9
                ),
                _ => return,
            };
            let _ = writeln!(out, "{line}");
        })?;
        screen.drain(|s| match Screen::try_from(s) {
            Ok(s) => {
                let _ = writeln!(out, "{}", screen_line(&s));
            }
            Err(e) => rejects.reject("task server", &e),
        })?;
        let _ = out.flush();
        Ok(Next::Wait(None))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_line_protocol_parses_and_says_what_is_wrong() {
        assert_eq!(
            parse_line("press light_blue"),
            Ok(Some(ButtonInput::Press(Colour::LightBlue)))
        );
        assert_eq!(
            parse_line("  hold state  # looking"),
            Ok(Some(ButtonInput::Hold(GatherKind::State)))
        );
        assert_eq!(
            parse_line("release robot"),
            Ok(Some(ButtonInput::Release(GatherKind::Robot)))
        );
        assert_eq!(parse_line("# nothing"), Ok(None));
        assert!(
            parse_line("press white")
                .unwrap_err()
                .contains("unknown button \"white\"")
        );
        assert!(
            parse_line("hold eyes")
                .unwrap_err()
                .contains("unknown gathering button")
        );
        assert!(
            parse_line("jump red")
                .unwrap_err()
                .contains("unknown command")
        );
        assert!(
            parse_line("press")
                .unwrap_err()
                .contains("needs an argument")
        );
        assert!(
            parse_line("press red now")
                .unwrap_err()
                .contains("unexpected")
        );
    }
}
