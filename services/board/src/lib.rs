//! Board I/O: the human's board (9 colour buttons, 3 gathering buttons) as seen by the graph.
//! Backends, chosen in the launch file:
//! - `sim`: the simulated participants, reacting to the live event stream (what the screen
//!   shows, the robot's sound, the buzz of a mistake) in real or scaled time;
//! - `lines`: a line protocol on stdin/stdout that a lab's hardware bridge or a script speaks
//!   (see the README): one line per press, hold or release in, one line per screen update,
//!   sound and buzz out.
//!
//! (The benchmarks' load, presses at a fixed rate, is a process of its own: `aware_bench`'s.)

use std::io::{BufRead, Write};

use aware_core::agent::HumanAgent;
use aware_core::experiment::{ExperimentConfig, participant_seed};
use aware_core::rules::{Event, GatherKind, Screen, ScreenContent};
use aware_core::task::{Actor, Colour};
use aware_interfaces::messages::*;
use aware_interfaces::services::{BOARD_BUTTONS, SCREEN, TASK_EVENTS, TASK_GRAPH};
use aware_runtime::{
    Audience, Cast, EpisodeStream, Exit, Next, Ports, Process, ProcessDef, ProcessError, Rejects,
    RuntimeError, ServiceArgs, ServiceFile, StreamItem, announce_ready, fire_due, run_loop,
};

/// The board in the process table.
pub const PROCESS: ProcessDef = ProcessDef::new::<Board>("board", "the human's board");

/// The board's own settings.
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    pub backend: Backend,
}

/// Who presses the buttons.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// The simulated participants.
    #[default]
    Sim,
    /// A person, through the line protocol on stdin/stdout.
    Lines,
}

/// The process: one of the backends behind its ports.
#[derive(Debug)]
pub struct Board;

impl Process for Board {
    type Settings = Settings;

    fn ports(config: &ServiceFile<Settings>) -> Ports {
        let ports = Ports::default().publishes(BOARD_BUTTONS);
        match config.process.backend {
            // A person reads the screen; the simulated participants read the stream.
            Backend::Lines => ports.needs(SCREEN).needs(TASK_EVENTS),
            Backend::Sim => ports.needs(TASK_GRAPH).needs(TASK_EVENTS),
        }
    }

    fn run(args: &ServiceArgs, config: ServiceFile<Settings>) -> Result<Exit, ProcessError> {
        Ok(match config.process.backend {
            Backend::Sim => run_sim(args, &config.experiment),
            Backend::Lines => run_lines(args),
        }?)
    }
}

/// The simulated participants at the board: the running episode's participant reacts to the
/// stream (what the screen shows, the robot's sound, the buzz of a mistake) and its timers.
#[derive(Debug)]
pub struct SimBoard {
    people: Cast<HumanAgent>,
    seq: u64,
}

impl SimBoard {
    /// The participants of `experiment`, each with its own seeded stream.
    pub fn new(experiment: &ExperimentConfig) -> SimBoard {
        let people = experiment.population().into_iter().map(|p| {
            let seed = participant_seed(experiment.seed, p.id);
            (p.id, HumanAgent::new(p.params.person(seed)))
        });
        SimBoard {
            people: Cast::new(people, Audience::Running),
            seq: 0,
        }
    }

    /// One event of the stream.
    pub fn on_event(&mut self, item: &StreamItem<'_>) {
        self.people.on_event(item);
    }

    /// When the running participant's next timer fires.
    pub fn next_deadline(&self) -> Option<u64> {
        self.people.next_deadline()
    }

    /// Fires the running participant's timer at `now`: what it presses, holds or releases.
    pub fn on_deadline(&mut self, now: u64) -> Option<ButtonMsg> {
        let out = self.people.on_deadline(now)?;
        self.seq += 1;
        Some(ButtonMsg::new(self.seq - 1, now, (&out).into()))
    }
}

fn run_sim(args: &ServiceArgs, config: &ExperimentConfig) -> Result<Exit, RuntimeError> {
    let clock = args.clock();
    let rt = args.runtime()?;
    let graphs = rt.subscriber(TASK_GRAPH)?;
    let events = rt.subscriber(TASK_EVENTS)?;
    let buttons = rt.publisher(BOARD_BUTTONS)?;
    let _ready = announce_ready(&rt)?;
    let mut board = SimBoard::new(config);
    let mut stream = EpisodeStream::default();
    let listeners = [graphs.listener(), events.listener()];
    run_loop(&listeners, || {
        stream.feed(&graphs, &events, |item| {
            board.on_event(&item);
            Ok(())
        })?;
        fire_due(
            &clock,
            &mut board,
            SimBoard::next_deadline,
            SimBoard::on_deadline,
            |msg, _| buttons.send(msg),
        )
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

/// The line of the protocol for an event of the stream, if it has one: an episode's start and
/// end, the robot's sound, the buzz of a mistake, and what an intervention shows.
pub fn event_line(e: &TaskEventMsg) -> Option<String> {
    Some(match e.to_event().ok()? {
        Event::PreviewStart => format!("episode {} {} start", e.participant, e.episode),
        Event::RobotPress { .. } => "sound".to_string(),
        Event::Mistake { .. } => "buzz".to_string(),
        // An intervention: the robot shows the task, the state or its choice (the screen line
        // that follows says what).
        Event::Shown { kind } => format!("shown {}", kind.name()),
        Event::EpisodeEnd {
            mistakes,
            duration_ns,
            score,
        } => format!(
            "episode {} {} end mistakes={mistakes} time={:.3} score={score:.3}",
            e.participant,
            e.episode,
            duration_ns as f64 * 1e-9
        ),
        _ => return None,
    })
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
    let screen = rt.subscriber(SCREEN)?;
    let events = rt.subscriber(TASK_EVENTS)?;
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
        let buttons = match rt.publisher(BOARD_BUTTONS) {
            Ok(p) => p,
            Err(e) => {
                let _ = ready_tx.send(Err(e.to_string()));
                return;
            }
        };
        let _ = ready_tx.send(Ok(()));
        let mut seq = 0u64;
        // Lines as bytes: a line that is not UTF-8 is reported and skipped, not the end.
        for (i, line) in std::io::stdin().lock().split(b'\n').enumerate() {
            let Ok(bytes) = line else { break };
            let Ok(line) = std::str::from_utf8(&bytes) else {
                eprintln!("board: stdin line {}: not valid UTF-8; skipped", i + 1);
                continue;
            };
            match parse_line(line) {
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
            if let Some(line) = event_line(e) {
                let _ = writeln!(out, "{line}");
            }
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
    use aware_core::generate::{TaskGenConfig, generate_task};
    use aware_core::task::StateId;

    #[test]
    fn a_simulated_participant_acts_after_the_preview_and_its_presses_are_numbered() {
        let experiment = ExperimentConfig {
            participants: 1,
            ..Default::default()
        };
        let task = generate_task(3, &TaskGenConfig::default()).unwrap();
        let mut board = SimBoard::new(&experiment);
        let item = |seq, t_ns, event| StreamItem::new((1, 0), &task, seq, t_ns, event);
        assert_eq!(board.next_deadline(), None, "nobody acts before an episode");
        board.on_event(&item(0, 0, Event::PreviewStart));
        board.on_event(&item(1, 3_000_000_000, Event::PreviewEnd));
        let mut msgs = Vec::new();
        for _ in 0..10 {
            let Some(due) = board.next_deadline() else {
                break;
            };
            msgs.extend(board.on_deadline(due));
        }
        assert!(!msgs.is_empty(), "the participant acts");
        for (i, m) in msgs.iter().enumerate() {
            assert_eq!(m.seq, i as u64);
            assert!(m.t_ns >= 3_000_000_000);
            assert!(m.input().is_ok());
        }
        // A participant the experiment does not have changes nothing.
        let before = board.next_deadline();
        board.on_event(&StreamItem {
            participant: 7,
            ..item(2, 0, Event::PreviewStart)
        });
        assert_eq!(board.next_deadline(), before);
    }

    #[test]
    fn the_line_protocol_writes_events_and_screens() {
        let end = TaskEventMsg::from_event(
            9,
            0,
            2,
            3,
            &Event::EpisodeEnd {
                mistakes: 1,
                duration_ns: 1_500_000_000,
                score: -1.5,
            },
        );
        assert_eq!(
            event_line(&end).unwrap(),
            "episode 2 3 end mistakes=1 time=1.500 score=-1.500"
        );
        let sound = TaskEventMsg::from_event(
            1,
            0,
            2,
            3,
            &Event::RobotPress {
                colour: Colour::Red,
            },
        );
        assert_eq!(event_line(&sound).unwrap(), "sound");
        assert_eq!(
            event_line(&TaskEventMsg::from_event(0, 0, 2, 3, &Event::PreviewEnd)),
            None
        );
        let screen = Screen {
            content: ScreenContent::State,
            state: StateId(4),
            turn: Some(Actor::Human),
            last_colour: None,
            next_colours: vec![Colour::Rose, Colour::Green],
            robot_target: None,
        };
        assert_eq!(
            screen_line(&screen),
            "screen state 4 turn=human last=- next=rose,green"
        );
        let robot = Screen {
            content: ScreenContent::Robot,
            robot_target: Some(Colour::Brown),
            ..screen
        };
        assert_eq!(screen_line(&robot), "screen robot brown");
    }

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
