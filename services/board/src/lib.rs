//! Board I/O: the human's board (9 colour buttons, 3 gathering buttons) as seen by the graph.
//! Backends, chosen in the launch file:
//! - `sim`: the simulated participants, reacting to the live event stream (what the screen
//!   shows, the robot's sound, the buzz of a mistake) in real or scaled time;
//! - `lines`: a line protocol on stdin/stdout that a lab's hardware bridge or a script speaks
//!   (see the README): one line per press, hold or release in; out, a `hello` with the
//!   protocol's version, each episode's task and boards, one line per screen update, sound
//!   and buzz; the end of its input is the person leaving (the session ends);
//! - `web`: a page in a browser on this machine (see [`web`]), for a person at a desk or a
//!   touch screen.
//!
//! [`view`] is what a person is told, whatever the front end.
//! (The benchmarks' load, presses at a fixed rate, is a process of its own: `aware_bench`'s.)

use std::io::{BufRead, Write};
use std::sync::atomic::{AtomicU32, Ordering};

use aware_core::agent::HumanAgent;
use aware_core::experiment::{ExperimentConfig, participant_seed};
use aware_core::rules::{GatherKind, RulesConfig, Screen, ScreenContent};
use aware_core::task::{Actor, BoardLayout, Colour, EdgeId, TaskGraph};
use aware_interfaces::messages::*;
use aware_interfaces::services::{BOARD_BUTTONS, SCREEN, TASK_EVENTS, TASK_GRAPH};
use aware_runtime::{
    Audience, Cast, Exit, Next, Ports, Process, ProcessDef, ProcessError, Rejects, RuntimeError,
    ServiceArgs, ServiceFile, StreamItem, announce_ready, fire_due, run_loop,
};

pub mod view;
pub mod web;

use view::{Update, View};

/// The board in the process table.
pub const PROCESS: ProcessDef = ProcessDef::new::<Board>("board", "the human's board");

/// The board's own settings.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    pub backend: Backend,
    /// The web board's port on 127.0.0.1 (0: any free port; the board prints its address).
    pub port: u16,
    /// The web board opens its page in this machine's browser (`xdg-open`), if there is one.
    pub open: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            backend: Backend::Sim,
            port: web::DEFAULT_PORT,
            open: false,
        }
    }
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
    /// A person, at a page in a browser.
    Web,
}

/// The process: one of the backends behind its ports.
#[derive(Debug)]
pub struct Board;

impl Process for Board {
    type Settings = Settings;

    fn ports(config: &ServiceFile<Settings>) -> Ports {
        let ports = Ports::default().publishes(BOARD_BUTTONS);
        match config.process.backend {
            // A person reads the screen (and is shown each task); the simulated participants
            // read the stream.
            Backend::Lines | Backend::Web => {
                ports.needs(TASK_GRAPH).needs(SCREEN).needs(TASK_EVENTS)
            }
            Backend::Sim => ports.needs(TASK_GRAPH).needs(TASK_EVENTS),
        }
    }

    fn run(args: &ServiceArgs, config: ServiceFile<Settings>) -> Result<Exit, ProcessError> {
        Ok(match config.process.backend {
            Backend::Sim => run_sim(args, &config.experiment),
            Backend::Lines => run_lines(args, &config.experiment.session.rules),
            Backend::Web => web::run(args, &config),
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

    /// The running participant takes up its part at `now` after catching up on the stream.
    pub fn rejoin(&mut self, now: u64) {
        self.people.rejoin(now);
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
    // Restarted: what was stamped before it says it is ready is the past, to catch up on.
    let mut stream = args.episode_stream();
    let _ready = announce_ready(&rt)?;
    let mut board = SimBoard::new(config);
    let listeners = [graphs.listener(), events.listener()];
    run_loop(&listeners, || {
        stream.feed(&graphs, &events, |item| {
            board.on_event(&item);
            Ok(())
        })?;
        // Restarted during an episode: the participant goes on from where the stream stands.
        if stream.rejoined() {
            board.rejoin(clock.now_ns());
        }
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
/// `release <task|state|robot>`; since version 2 also `hello <version>` (checked, then
/// `None`) and `leave` (the person is done: the session ends, as at the end of the input);
/// blank lines and `#` comments are `None`.
pub fn parse_line(line: &str) -> Result<Option<ButtonInput>, String> {
    let line = line.split('#').next().unwrap_or("").trim();
    if line.is_empty() {
        return Ok(None);
    }
    let mut words = line.split_whitespace();
    let verb = words.next().unwrap_or("");
    if verb == "leave" && words.next().is_none() {
        return Ok(Some(ButtonInput::Leave));
    }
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
        "hello" => match arg.parse::<u32>() {
            Ok(v) if (1..=LINES_VERSION).contains(&v) => Ok(None),
            _ => Err(format!(
                "protocol version {arg:?} is not spoken here (this board speaks 1 to {LINES_VERSION})"
            )),
        },
        other => Err(format!(
            "unknown command {other:?} (press, hold, release, leave or hello)"
        )),
    }
}

/// The version of the line protocol this board speaks: 2 adds the `hello` and `rules` lines,
/// each episode's `task` and `board` lines, `shown` and the `aborted` end (new lines, which a
/// version 1 driver skips), and the state display's `edge=` — a change to a line of version
/// 1, so written only to a driver that said `hello 2`. Version 1's input is read as it was.
pub const LINES_VERSION: u32 = 2;

/// The version a driver's `hello <version>` line asks for, if the line is one.
pub fn hello_version(line: &str) -> Option<u32> {
    let mut words = line.split('#').next()?.split_whitespace();
    let (Some("hello"), Some(v), None) = (words.next(), words.next(), words.next()) else {
        return None;
    };
    let v = v.parse().ok()?;
    (1..=LINES_VERSION).contains(&v).then_some(v)
}

/// The first lines the board writes: the protocol's version, then the rules' times.
pub fn hello_lines(rules: &RulesConfig) -> [String; 2] {
    [
        format!("hello aware-board {LINES_VERSION}"),
        format!(
            "rules preview_ms={} hold_ms=task:{},state:{},robot:{}",
            rules.preview_ms,
            rules.gather_delay_ns(GatherKind::Task) / 1_000_000,
            rules.gather_delay_ns(GatherKind::State) / 1_000_000,
            rules.gather_delay_ns(GatherKind::Robot) / 1_000_000,
        ),
    ]
}

fn board_line(name: &str, board: &BoardLayout) -> String {
    let names: Vec<&str> = board.buttons.iter().map(|c| c.name()).collect();
    format!("board {name} {}", names.join(","))
}

/// A task as one line: its states, start and goal, and its edges in order (an edge's index
/// there is its `edge=` on the state display), each `from>to:actor:colour`.
pub fn task_line(task: &TaskGraph) -> String {
    let edges: Vec<String> = task
        .edges()
        .iter()
        .map(|e| format!("{}>{}:{}:{}", e.from, e.to, e.actor.name(), e.colour.name()))
        .collect();
    format!(
        "task states={} start={} goal={} edges={}",
        task.n_states(),
        task.start(),
        task.goal(),
        edges.join(",")
    )
}

/// The lines of the protocol for one update: an episode's start (with its task and both
/// boards, row by row), the screen, the robot's sound, the buzz of a mistake, what an
/// intervention shows, an episode's end or abort. A press the rules saw has none. `version`
/// is the one the driver said it speaks (1 if it said nothing).
pub fn update_lines(u: &Update, version: u32) -> Vec<String> {
    match u {
        Update::EpisodeStart {
            participant,
            episode,
            task,
        } => vec![
            format!("episode {participant} {episode} start"),
            task_line(task),
            board_line("human", task.human_board()),
            board_line("robot", task.robot_board()),
        ],
        Update::Screen { screen, edge } => vec![screen_line(screen, *edge, version)],
        Update::Pressed { .. } => vec![],
        Update::Sound => vec!["sound".to_string()],
        Update::Buzz => vec!["buzz".to_string()],
        // An intervention: the robot shows the task, the state or its choice (the screen line
        // that follows says what).
        Update::Shown(kind) => vec![format!("shown {}", kind.name())],
        Update::EpisodeEnd {
            participant,
            episode,
            mistakes,
            duration_ns,
            score,
        } => vec![format!(
            "episode {participant} {episode} end mistakes={mistakes} time={:.3} score={score:.3}",
            *duration_ns as f64 * 1e-9
        )],
        Update::Aborted {
            participant,
            episode,
            mistakes,
            duration_ns,
        } => vec![format!(
            "episode {participant} {episode} aborted mistakes={mistakes} time={:.3}",
            *duration_ns as f64 * 1e-9
        )],
    }
}

fn colour_name(c: Option<Colour>) -> &'static str {
    c.map_or("-", Colour::name)
}

/// One line describing a screen update; from version 2 the state display names the edge
/// taken into its state by its index in the episode's `task` line (`edge=-` before the first).
pub fn screen_line(s: &Screen, edge: Option<EdgeId>, version: u32) -> String {
    match s.content {
        ScreenContent::Task => "screen task".to_string(),
        ScreenContent::State => {
            let next: Vec<&str> = s.next_colours.iter().map(|c| c.name()).collect();
            let v1 = format!(
                "screen state {} turn={} last={} next={}",
                s.state,
                s.turn.map_or("none", Actor::name),
                colour_name(s.last_colour),
                next.join(","),
            );
            if version < 2 {
                return v1;
            }
            format!(
                "{v1} edge={}",
                edge.map_or("-".to_string(), |e| e.0.to_string())
            )
        }
        ScreenContent::Robot => format!("screen robot {}", colour_name(s.robot_target)),
        ScreenContent::Blank => "screen blank".to_string(),
    }
}

/// Runs `read` on a thread of its own with a node of its own (its input blocks). `read` gets
/// a function that publishes one input, stamped with the experiment clock, and says whether
/// it could (`false`: the graph is gone). Returns once the thread's port is up.
fn spawn_input<F>(args: &ServiceArgs, read: F) -> Result<(), RuntimeError>
where
    F: FnOnce(&mut dyn FnMut(ButtonInput) -> bool) + Send + 'static,
{
    let clock = args.clock();
    // A node of its own under the process's name: the graph admits this process's
    // presses by that name (see `aware_runtime::Admission`).
    let input_args = args.clone();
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
        read(&mut |input| {
            let sent = buttons
                .send(ButtonMsg::new(seq, clock.now_ns(), input))
                .is_ok();
            seq += 1;
            sent
        });
    });
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(()),
        Ok(Err(e)) => Err(RuntimeError::Wait(e)),
        Err(_) => Err(RuntimeError::Wait("the input thread died".into())),
    }
}

/// The graph's side of a person's board: each step, the task graphs, the events and the
/// screens into `view`, and what it says to `tell` (see [`view`] for the order).
fn run_view(
    rt: &aware_runtime::Runtime,
    mut tell: impl FnMut(&View, Update),
    mut after: impl FnMut(),
) -> Result<Exit, RuntimeError> {
    let graphs = rt.subscriber(TASK_GRAPH)?;
    let screen = rt.subscriber(SCREEN)?;
    let events = rt.subscriber(TASK_EVENTS)?;
    let _ready = announce_ready(rt)?;
    let listeners = [graphs.listener(), screen.listener(), events.listener()];
    let mut view = View::default();
    let mut rejects = Rejects::default();
    run_loop(&listeners, || {
        graphs.drain(|g| {
            if let Err(e) = view.on_graph(g) {
                rejects.reject("task server", &e);
            }
        })?;
        events.drain(|e| match view.on_event(e) {
            Ok(Some(u)) => tell(&view, u),
            Ok(None) => {}
            Err(e) => rejects.reject("task server", &e),
        })?;
        screen.drain(|s| match view.on_screen(s) {
            Ok(u) => tell(&view, u),
            Err(e) => rejects.reject("task server", &e),
        })?;
        after();
        Ok(Next::Wait(None))
    })
}

fn run_lines(args: &ServiceArgs, rules: &RulesConfig) -> Result<Exit, RuntimeError> {
    let rt = args.runtime()?;
    // The version the driver speaks: what it said in its `hello`, else 1.
    let version = std::sync::Arc::new(AtomicU32::new(1));
    let said = std::sync::Arc::clone(&version);
    spawn_input(args, move |send| {
        // Lines as bytes: a line that is not UTF-8 is reported and skipped, not the end.
        for (i, line) in std::io::stdin().lock().split(b'\n').enumerate() {
            let Ok(bytes) = line else { break };
            let Ok(line) = std::str::from_utf8(&bytes) else {
                eprintln!("board: stdin line {}: not valid UTF-8; skipped", i + 1);
                continue;
            };
            if let Some(v) = hello_version(line) {
                said.store(v, Ordering::Release);
            }
            match parse_line(line) {
                Ok(Some(input)) => {
                    if !send(input) {
                        return;
                    }
                }
                Ok(None) => {}
                Err(e) => eprintln!("board: stdin line {}: {e}", i + 1),
            }
        }
        // The end of the input is the person leaving: the session ends, the running
        // episode is marked aborted.
        eprintln!("board: end of input: the session ends");
        send(ButtonInput::Leave);
    })?;
    let stdout = std::io::stdout();
    {
        let mut out = stdout.lock();
        for line in hello_lines(rules) {
            let _ = writeln!(out, "{line}");
        }
        let _ = out.flush();
    }
    run_view(
        &rt,
        |_, u| {
            let mut out = stdout.lock();
            for line in update_lines(&u, version.load(Ordering::Acquire)) {
                let _ = writeln!(out, "{line}");
            }
        },
        || {
            let _ = stdout.lock().flush();
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use aware_core::generate::{TaskGenConfig, generate_task};
    use aware_core::rules::Event;
    use aware_core::task::StateId;

    #[test]
    fn a_restarted_board_releases_what_its_participant_held_or_thinks_again() {
        use aware_core::rules::GatherKind;
        let experiment = ExperimentConfig {
            participants: 1,
            ..Default::default()
        };
        let task = generate_task(3, &TaskGenConfig::default()).unwrap();
        let item = |seq, t_ns, event| StreamItem::new((1, 0), &task, seq, t_ns, event);
        let s = 1_000_000_000;
        let caught_up = |events: &[Event]| {
            let mut board = SimBoard::new(&experiment);
            for (i, e) in events.iter().enumerate() {
                board.on_event(&item(i as u64, i as u64 * s, *e));
            }
            board.rejoin(10 * s);
            board
        };
        // It held the state button and the display was on: it releases it, after reading.
        let kind = GatherKind::State;
        let mut board = caught_up(&[
            Event::PreviewStart,
            Event::PreviewEnd,
            Event::GatherStart { kind },
            Event::GatherDisplay { kind },
        ]);
        let due = board.next_deadline().unwrap();
        assert!(due > 10 * s);
        let out = board.on_deadline(due).unwrap();
        assert_eq!(out.input(), Ok(ButtonInput::Release(kind)));
        // Held, not yet shown: the display's event sets the release, as live.
        let mut board = caught_up(&[
            Event::PreviewStart,
            Event::PreviewEnd,
            Event::GatherStart { kind },
        ]);
        assert_eq!(board.next_deadline(), None);
        board.on_event(&item(3, 11 * s, Event::GatherDisplay { kind }));
        let due = board.next_deadline().unwrap();
        assert_eq!(
            board.on_deadline(due).unwrap().input(),
            Ok(ButtonInput::Release(kind))
        );
        // Nothing held: it thinks again after a reaction (not at the old, lost timer).
        let board = caught_up(&[Event::PreviewStart, Event::PreviewEnd]);
        assert!(board.next_deadline().unwrap() > 10 * s);
        // In the preview: it waits for its end.
        let board = caught_up(&[Event::PreviewStart]);
        assert_eq!(board.next_deadline(), None);
    }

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
    fn the_line_protocol_writes_events_screens_and_each_episodes_task() {
        let lines = |events: &[Event]| -> Vec<String> {
            let mut view = View::default();
            let task = TaskGraph::single_press();
            view.on_graph(&TaskGraphMsg::from_task(2, 3, &task).unwrap())
                .unwrap();
            events
                .iter()
                .enumerate()
                .filter_map(|(i, e)| {
                    view.on_event(&TaskEventMsg::from_event(i as u64, 0, 2, 3, e))
                        .unwrap()
                })
                .flat_map(|u| update_lines(&u, 2))
                .collect()
        };
        assert_eq!(
            lines(&[Event::PreviewStart, Event::PreviewEnd]),
            [
                "episode 2 3 start",
                "task states=2 start=0 goal=1 edges=0>1:human:red",
                "board human red,orange,yellow,green,light_blue,dark_blue,purple,rose,brown",
                "board robot red,orange,yellow,green,light_blue,dark_blue,purple,rose,brown",
            ]
        );
        assert_eq!(
            lines(&[
                Event::RobotPress {
                    colour: Colour::Red
                },
                Event::Mistake {
                    state: StateId(0),
                    colour: Colour::Green
                },
                Event::Shown {
                    kind: GatherKind::Robot
                },
                Event::EpisodeEnd {
                    mistakes: 1,
                    duration_ns: 1_500_000_000,
                    score: -1.5,
                },
                Event::Aborted {
                    mistakes: 2,
                    duration_ns: 2_000_000_000,
                },
            ]),
            [
                "sound",
                "buzz",
                "shown robot",
                "episode 2 3 end mistakes=1 time=1.500 score=-1.500",
                "episode 2 3 aborted mistakes=2 time=2.000",
            ]
        );
        let screen = Screen {
            content: ScreenContent::State,
            state: StateId(4),
            turn: Some(Actor::Human),
            last_colour: Some(Colour::Yellow),
            next_colours: vec![Colour::Rose, Colour::Green],
            robot_target: None,
        };
        assert_eq!(
            screen_line(&screen, Some(EdgeId(2)), 2),
            "screen state 4 turn=human last=yellow next=rose,green edge=2"
        );
        // A driver that did not say `hello 2` gets version 1's line, unchanged.
        assert_eq!(
            screen_line(&screen, Some(EdgeId(2)), 1),
            "screen state 4 turn=human last=yellow next=rose,green"
        );
        let start = Screen {
            last_colour: None,
            ..screen.clone()
        };
        assert_eq!(
            screen_line(&start, None, 2),
            "screen state 4 turn=human last=- next=rose,green edge=-"
        );
        let robot = Screen {
            content: ScreenContent::Robot,
            robot_target: Some(Colour::Brown),
            ..screen
        };
        assert_eq!(screen_line(&robot, None, 2), "screen robot brown");
        let rules = RulesConfig::default();
        assert_eq!(
            hello_lines(&rules),
            [
                "hello aware-board 2".to_string(),
                "rules preview_ms=3000 hold_ms=task:500,state:1000,robot:0".to_string()
            ]
        );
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
        assert_eq!(parse_line("hello 2"), Ok(None));
        assert_eq!(hello_version("hello 2  # v2, please"), Some(2));
        assert_eq!(hello_version("hello 3"), None);
        assert_eq!(hello_version("press red"), None);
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
        assert_eq!(parse_line("leave"), Ok(Some(ButtonInput::Leave)));
        assert_eq!(parse_line("hello 2"), Ok(None));
        assert_eq!(parse_line("hello 1"), Ok(None));
        assert!(parse_line("hello 3").unwrap_err().contains("speaks 1 to 2"));
    }
}
