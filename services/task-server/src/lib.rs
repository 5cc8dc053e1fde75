//! The task server: generates each episode's task, owns the true state, applies the rules
//! (preview, gathering delays, mistakes, score) and is the sequencer — every accepted input
//! becomes one numbered event on the one authoritative stream (`aware/task/events`), stamped
//! with its experiment time on arrival. The filter and the arbiter are pure functions of that
//! stream.
//!
//! [`TaskServer`] is the step, without ports or clock: inputs go in through its `on_*`
//! methods, and [`TaskServer::advance`] fills an [`Outbox`] with what to publish. [`run`]'s
//! glue drains the ports into it and publishes the outbox.

use aware_core::agent::RobotOutput;
use aware_core::experiment::{ExperimentConfig, session_tasks};
use aware_core::rules::{Episode, Event, RulesConfig, Screen, ScreenContent, TimedEvent};
use aware_core::task::{Actor, StateId, TaskGraph};
use aware_interfaces::messages::*;
use aware_interfaces::services::{
    ARM_MOTION, BOARD_BUTTONS, EXPERIMENTER, LAUNCH_CONTROL, LAUNCH_READY, SA_INTERVENTION, SCREEN,
    TASK_EVENTS, TASK_GRAPH,
};
use aware_runtime::{
    Due, Exit, Ports, Process, ProcessDef, ProcessError, Rejects, RuntimeError, ServiceArgs,
    ServiceFile, announce_ready, run_loop,
};

/// The task server in the process table.
pub const PROCESS: ProcessDef =
    ProcessDef::new::<TaskServerProcess>("task-server", "the rules and the one event stream")
        .not_restartable("it owns the session: the true state, the sequence numbers");

/// The task server's own settings.
#[derive(Debug, Default, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// Start at once instead of waiting for the launcher's START.
    pub autostart: bool,
    /// Play this task (JSON, as `aware task generate` writes it) in every episode instead of
    /// generating one per episode.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub task_file: Option<String>,
}

/// The process: [`TaskServer`] behind its ports.
#[derive(Debug)]
pub struct TaskServerProcess;

impl Process for TaskServerProcess {
    type Settings = Settings;

    fn ports(_: &ServiceFile<Settings>) -> Ports {
        Ports::default()
            .publishes(TASK_GRAPH)
            .publishes(TASK_EVENTS)
            .publishes(SCREEN)
            .publishes(LAUNCH_CONTROL)
            .subscribes(BOARD_BUTTONS)
            .subscribes(ARM_MOTION)
            .subscribes(LAUNCH_CONTROL)
            .subscribes(SA_INTERVENTION)
            .subscribes(LAUNCH_READY)
            .subscribes(EXPERIMENTER)
    }

    fn run(args: &ServiceArgs, config: ServiceFile<Settings>) -> Result<Exit, ProcessError> {
        Ok(run(args, &config)?)
    }
}

/// The task of every episode from `path`.
fn load_task(path: &str) -> Result<TaskGraph, String> {
    let text =
        aware_interfaces::text::read_text(std::path::Path::new(path)).map_err(|e| e.to_string())?;
    let record: aware_interfaces::log::TaskRecord =
        serde_json::from_str(&text).map_err(|e| format!("{path} is not a task record: {e}"))?;
    record
        .to_task()
        .map_err(|e| format!("{path} is not a valid task: {e}"))
}

/// The tasks of a session's episodes, in order: generated from the seed, or one task file.
pub fn tasks(config: &ServiceFile<Settings>) -> Result<Vec<TaskGraph>, String> {
    let experiment = &config.experiment;
    match &config.process.task_file {
        Some(path) => {
            let task = load_task(path)?;
            let n = experiment.session.habituation_episodes + experiment.session.episodes;
            Ok(vec![task; n])
        }
        None => Ok(session_tasks(&experiment.session, experiment.seed)
            .map_err(|e| e.to_string())?
            .into_iter()
            .map(|(_, t)| t)
            .collect()),
    }
}

/// Runs the task server until the session ends or a signal arrives.
pub fn run(args: &ServiceArgs, config: &ServiceFile<Settings>) -> Result<Exit, RuntimeError> {
    let clock = args.clock();
    let rt = args.runtime()?;
    let graph_out = rt.publisher(TASK_GRAPH)?;
    let events_out = rt.publisher(TASK_EVENTS)?;
    let screen_out = rt.publisher(SCREEN)?;
    let control_out = rt.publisher(LAUNCH_CONTROL)?;
    let buttons = rt.subscriber(BOARD_BUTTONS)?;
    let motion = rt.subscriber(ARM_MOTION)?;
    let control = rt.subscriber(LAUNCH_CONTROL)?;
    let interventions = rt.subscriber(SA_INTERVENTION)?;
    let ready = rt.subscriber(LAUNCH_READY)?;
    let experimenter = rt.subscriber(EXPERIMENTER)?;
    let _ready = announce_ready(&rt)?;
    let tasks = tasks(config).map_err(|what| args.config_error(what))?;
    let mut server = TaskServer::new(&config.experiment, tasks, config.process.autostart);
    let mut out = Outbox::default();
    let listeners = [
        buttons.listener(),
        motion.listener(),
        control.listener(),
        interventions.listener(),
        ready.listener(),
        experimenter.listener(),
    ];
    run_loop(&listeners, || {
        // A process that (re)joined: it gets the recent tasks and events now, not at the next
        // event, which may wait for it (a restarted board at the person's turn).
        if ready.drain(|_| {})? > 0 {
            graph_out.welcome()?;
            events_out.welcome()?;
        }
        let now = server.now(clock.now_ns());
        control.drain(|c| server.on_control(now, c))?;
        buttons.drain(|b| server.on_button(now, b))?;
        motion.drain(|m| server.on_motion(now, m))?;
        interventions.drain(|i| server.on_intervention(now, i))?;
        experimenter.drain(|m| server.on_experimenter(m))?;
        server
            .advance(now, &mut out)
            .map_err(|e| args.config_error(e.to_string()))?;
        // In order (a task before its events), then one wake-up per subscriber for everything
        // this step caused, the events first: they are the hot path.
        for g in out.graphs.drain(..) {
            graph_out.publish(g)?;
        }
        for e in out.events.drain(..) {
            events_out.publish(e)?;
        }
        for s in out.screens.drain(..) {
            screen_out.publish(s)?;
        }
        for c in out.control.drain(..) {
            control_out.publish(c)?;
        }
        events_out.flush()?;
        screen_out.flush()?;
        graph_out.flush()?;
        control_out.flush()?;
        tracing::debug!(now, seq = server.seq, "step");
        Ok(server.due().wait(&clock))
    })
}

/// What one step of the task server publishes: each list in order, the lists in this order.
#[derive(Debug, Default)]
pub struct Outbox {
    pub graphs: Vec<TaskGraphMsg>,
    pub events: Vec<TaskEventMsg>,
    pub screens: Vec<ScreenMsg>,
    pub control: Vec<ControlMsg>,
}

#[allow(clippy::large_enum_variant)] // one value, held for the whole run
#[derive(Debug)]
enum Phase {
    Waiting,
    Running { slot: usize, episode: Episode },
    Gap { slot: usize, until_ns: u64 },
    Done,
}

/// The session as a state machine: every participant meets every task, one episode (a slot)
/// after the other with a gap between them; inputs are applied to the running episode by the
/// rules, and what they cause is numbered into the stream.
#[derive(Debug)]
pub struct TaskServer {
    rules: RulesConfig,
    tasks: Vec<TaskGraph>,
    people: Vec<u32>,
    gap_ns: u64,
    phase: Phase,
    /// The next sequence number.
    seq: u64,
    last_ns: u64,
    /// The first event of the running episode: an intervention decided before it is stale.
    episode_first_seq: u64,
    /// What the screen shows now.
    screen: ScreenMsg,
    /// Events of the running episode not yet numbered, with the stamp of the input that
    /// caused each (0 for timers).
    pending: Vec<TimedEvent>,
    sources: Vec<u64>,
    /// The person left the board: the session ends after the running episode's abort.
    leaving: bool,
    /// The experimenter paused the session: no episode begins until it resumes.
    paused: bool,
    /// What the session's control says next (paused, resumed).
    said: Vec<ControlMsg>,
    pub rejects: Rejects,
}

impl TaskServer {
    /// A session of `experiment`'s participants over `tasks` (one per episode). It waits for
    /// the launcher's START unless `autostart`.
    pub fn new(experiment: &ExperimentConfig, tasks: Vec<TaskGraph>, autostart: bool) -> Self {
        TaskServer {
            rules: experiment.session.rules.clone(),
            tasks,
            people: experiment.population().iter().map(|p| p.id).collect(),
            gap_ns: experiment.session.episode_gap_ms * 1_000_000,
            phase: if autostart {
                Phase::Gap {
                    slot: 0,
                    until_ns: 0,
                }
            } else {
                Phase::Waiting
            },
            seq: 0,
            last_ns: 0,
            episode_first_seq: 0,
            screen: ScreenMsg::default(),
            pending: Vec::new(),
            sources: Vec::new(),
            leaving: false,
            paused: false,
            said: Vec::new(),
            rejects: Rejects::default(),
        }
    }

    /// The experiment time of this step: the clock's, never going back.
    pub fn now(&mut self, clock_ns: u64) -> u64 {
        self.last_ns = clock_ns.max(self.last_ns);
        self.last_ns
    }

    /// Events published so far.
    pub fn events(&self) -> u64 {
        self.seq
    }

    fn slots(&self) -> usize {
        self.people.len() * self.tasks.len()
    }

    /// The participant and the episode index of a slot.
    fn where_of(&self, slot: usize) -> (u32, u32) {
        let n = self.tasks.len().max(1);
        (self.people[slot / n], (slot % n) as u32)
    }

    /// The launcher's control: START begins the session.
    pub fn on_control(&mut self, now: u64, c: &ControlMsg) {
        if c.is(ControlKind::Start) && matches!(self.phase, Phase::Waiting) {
            self.phase = Phase::Gap {
                slot: 0,
                until_ns: now,
            };
        }
    }

    /// The experimenter's pause or resume (a mark is for the record, not for the session). A
    /// pause holds the session before its next episode: the one under way, if any, runs to its
    /// end, since a person is in the middle of it.
    pub fn on_experimenter(&mut self, m: &ExperimenterMsg) {
        let kind = match m.kind() {
            Ok(k) => k,
            Err(e) => return self.rejects.reject("experimenter", &e),
        };
        let (paused, said) = match kind {
            ExperimenterKind::Pause => (true, ControlKind::Paused),
            ExperimenterKind::Resume => (false, ControlKind::Resumed),
            ExperimenterKind::Mark => return,
        };
        if paused != self.paused && !matches!(self.phase, Phase::Done) {
            self.paused = paused;
            self.said.push(ControlMsg {
                kind: said.code(),
                events: self.seq,
            });
            tracing::info!(
                events = self.seq,
                "session {}",
                if paused { "paused" } else { "resumed" }
            );
        }
    }

    /// A press, hold or release of the human board; or that the person left, which ends the
    /// session: the running episode is aborted, no other begins.
    pub fn on_button(&mut self, now: u64, b: &ButtonMsg) {
        if let Ok(ButtonInput::Leave) = b.input() {
            self.leaving = true;
            match &mut self.phase {
                Phase::Running { episode, .. } => episode.abort(now, &mut self.pending),
                Phase::Done => {}
                _ => {
                    self.phase = Phase::Gap {
                        slot: self.slots(),
                        until_ns: now,
                    }
                }
            }
            self.sources.resize(self.pending.len(), b.t_ns);
            return;
        }
        let Phase::Running { episode, .. } = &mut self.phase else {
            // Inputs between episodes belong to no episode.
            return self.rejects.reject("board", &"input between episodes");
        };
        let applied = match b.input() {
            Ok(ButtonInput::Press(c)) => episode.human_press(now, c, &mut self.pending),
            Ok(ButtonInput::Hold(k)) => episode.gather_start(now, k, &mut self.pending),
            Ok(ButtonInput::Release(k)) => episode.gather_end(now, k, &mut self.pending),
            Ok(ButtonInput::Leave) => return,
            Err(e) => return self.rejects.reject("board", &e),
        };
        if let Err(e) = applied {
            self.rejects.reject("board", &e);
        }
        self.sources.resize(self.pending.len(), b.t_ns);
    }

    /// The arm's motion start or press.
    pub fn on_motion(&mut self, now: u64, m: &RobotMotionMsg) {
        let Phase::Running { episode, .. } = &mut self.phase else {
            return self.rejects.reject("arm", &"input between episodes");
        };
        let applied = match RobotOutput::try_from(m) {
            Ok(RobotOutput::MotionStart {
                target,
                duration_ns,
            }) => episode.robot_motion_start(now, target, duration_ns, &mut self.pending),
            Ok(RobotOutput::Press(c)) => episode.robot_press(now, c, &mut self.pending),
            Err(e) => return self.rejects.reject("arm", &e),
        };
        if let Err(e) = applied {
            self.rejects.reject("arm", &e);
        }
        self.sources.resize(self.pending.len(), m.t_ns);
    }

    /// The arbiter's intervention: shown to the human, unless it was decided in an earlier
    /// episode (or between episodes, when it is dropped).
    pub fn on_intervention(&mut self, now: u64, i: &InterventionMsg) {
        let Phase::Running { episode, .. } = &mut self.phase else {
            return;
        };
        if i.seq < self.episode_first_seq {
            return self
                .rejects
                .reject("arbiter", &"an intervention for an earlier episode");
        }
        match i.kind() {
            Ok(kind) => {
                if let Err(e) = episode.show(now, kind, &mut self.pending) {
                    self.rejects.reject("arbiter", &e);
                }
            }
            Err(e) => self.rejects.reject("arbiter", &e),
        }
        self.sources.resize(self.pending.len(), i.t_ns);
    }

    /// Fires the running episode's timers, numbers everything that happened into `out` (with
    /// the screens it changed), and moves between episodes: the next task and its preview, or
    /// the session's end.
    pub fn advance(&mut self, now: u64, out: &mut Outbox) -> Result<(), MessageError> {
        if let Phase::Running { episode, .. } = &mut self.phase {
            episode.advance(now, &mut self.pending);
        }
        self.number(out);
        out.control.append(&mut self.said);
        loop {
            match &mut self.phase {
                Phase::Running { slot, episode } if episode.is_done() => {
                    self.phase = if self.leaving {
                        Phase::Gap {
                            slot: self.people.len() * self.tasks.len(),
                            until_ns: now,
                        }
                    } else {
                        Phase::Gap {
                            slot: *slot + 1,
                            until_ns: now + self.gap_ns,
                        }
                    };
                }
                Phase::Gap { slot, until_ns } if *until_ns <= now && !self.paused => {
                    let slot = *slot;
                    if slot >= self.slots() {
                        out.control.push(ControlMsg::session_end(self.seq));
                        tracing::info!(
                            events = self.seq,
                            rejected = self.rejects.count,
                            "session over"
                        );
                        self.phase = Phase::Done;
                        continue;
                    }
                    self.begin(slot, now, out)?;
                }
                _ => return Ok(()),
            }
        }
    }

    /// Starts the episode of `slot` at `now`: its task, its preview, the task on the screen.
    fn begin(&mut self, slot: usize, now: u64, out: &mut Outbox) -> Result<(), MessageError> {
        let (pid, k) = self.where_of(slot);
        let task = self.tasks[k as usize].clone();
        out.graphs.push(TaskGraphMsg::from_task(pid, k, &task)?);
        let mut started = Vec::new();
        let episode = Episode::start(task, self.rules.clone(), now, &mut started);
        self.episode_first_seq = self.seq;
        for e in started {
            out.events
                .push(TaskEventMsg::from_event(self.seq, e.t_ns, pid, k, &e.event));
            self.seq += 1;
        }
        self.screen = ScreenMsg {
            seq: self.seq - 1,
            t_ns: now,
            ..(&preview_screen()).into()
        };
        out.screens.push(self.screen.clone());
        self.phase = Phase::Running { slot, episode };
        Ok(())
    }

    /// Numbers the pending events into `out`, each with the screen it leaves if that changed.
    fn number(&mut self, out: &mut Outbox) {
        let Phase::Running { slot, episode } = &self.phase else {
            self.pending.clear();
            self.sources.clear();
            return;
        };
        let (pid, k) = self.where_of(*slot);
        self.sources.resize(self.pending.len(), 0);
        for (e, source) in self.pending.drain(..).zip(self.sources.drain(..)) {
            let seq = self.seq;
            self.seq += 1;
            out.events.push(TaskEventMsg {
                input_ns: source,
                ..TaskEventMsg::from_event(seq, e.t_ns, pid, k, &e.event)
            });
            let next = ScreenMsg {
                seq,
                t_ns: e.t_ns,
                ..(&screen_after(episode, &e.event)).into()
            };
            if (next.content, next.state, next.robot_target)
                != (
                    self.screen.content,
                    self.screen.state,
                    self.screen.robot_target,
                )
            {
                self.screen = next.clone();
                out.screens.push(next);
            }
        }
    }

    /// When the next step is due: at once when waiting for START or an input, at the end of
    /// the gap between episodes, at the running episode's next timer; never once it is over.
    pub fn due(&self) -> Due {
        match &self.phase {
            Phase::Done => Due::Stop,
            Phase::Waiting => Due::OnInput,
            Phase::Gap { .. } if self.paused => Due::OnInput,
            Phase::Gap { until_ns, .. } => Due::At(*until_ns),
            Phase::Running { episode, .. } => episode.next_deadline().map_or(Due::OnInput, Due::At),
        }
    }
}

/// The screen as an episode begins: the task. Its state display is empty (state 0, the
/// robot's turn code, no colours), as the wire has always carried it.
fn preview_screen() -> Screen {
    Screen {
        content: ScreenContent::Task,
        state: StateId(0),
        turn: Some(Actor::Robot),
        last_colour: None,
        next_colours: Vec::new(),
        robot_target: None,
    }
}

/// What the screen shows after `event` (the episode as it is after the whole step).
fn screen_after(episode: &Episode, event: &Event) -> Screen {
    let task = episode.task();
    let content = match event {
        Event::PreviewStart => ScreenContent::Task,
        Event::Shown { kind } => ScreenContent::of(*kind),
        _ => match episode.held() {
            Some(kind) if episode.display_shown() => ScreenContent::of(kind),
            _ => ScreenContent::Blank,
        },
    };
    // The edge actually taken into the state (a state may have several incoming edges).
    let last = episode.last_edge();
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

#[cfg(test)]
mod tests {
    use super::*;
    use aware_core::rules::GatherKind;
    use aware_core::task::Colour;

    const S: u64 = 1_000_000_000;

    /// One participant, `episodes` episodes of the single-press task, a 1 s preview and a 2 s gap.
    fn server(episodes: usize) -> TaskServer {
        let mut experiment = ExperimentConfig {
            participants: 1,
            ..Default::default()
        };
        experiment.session.rules.preview_ms = 1000;
        experiment.session.episode_gap_ms = 2000;
        TaskServer::new(
            &experiment,
            vec![TaskGraph::single_press(); episodes],
            false,
        )
    }

    fn kinds(out: &Outbox) -> Vec<Event> {
        out.events.iter().map(|e| e.to_event().unwrap()).collect()
    }

    fn step(s: &mut TaskServer, now: u64) -> Outbox {
        let mut out = Outbox::default();
        s.advance(now, &mut out).unwrap();
        out
    }

    #[test]
    fn a_session_waits_for_start_and_a_press_becomes_numbered_events() {
        let mut s = server(1);
        assert!(step(&mut s, 0).events.is_empty(), "nothing before START");
        assert_eq!(s.due(), Due::OnInput);
        s.on_control(5, &ControlMsg::start());
        let out = step(&mut s, 5);
        assert_eq!(out.graphs.len(), 1);
        assert_eq!(kinds(&out), vec![Event::PreviewStart]);
        assert_eq!(out.screens[0].content, ScreenContent::Task.code());
        assert_eq!(s.due(), Due::At(5 + S), "the preview's end");
        let out = step(&mut s, 5 + S);
        assert_eq!(kinds(&out), vec![Event::PreviewEnd]);

        let press = ButtonMsg::new(0, 2 * S, ButtonInput::Press(Colour::Red));
        s.on_button(2 * S + 10, &press);
        let out = step(&mut s, 2 * S + 10);
        let seqs: Vec<u64> = out.events.iter().map(|e| e.seq).collect();
        assert_eq!(seqs, vec![2, 3, 4], "numbered on, without gaps");
        assert!(matches!(
            kinds(&out)[..],
            [
                Event::HumanPress {
                    colour: Colour::Red
                },
                Event::Transition { .. },
                Event::EpisodeEnd { .. }
            ]
        ));
        // Each carries the press's own stamp, and its arrival time.
        assert!(out.events.iter().all(|e| e.input_ns == 2 * S));
        assert!(out.events.iter().all(|e| e.t_ns == 2 * S + 10));
        assert_eq!(s.rejects.count, 0);
    }

    #[test]
    fn the_session_end_is_announced_after_the_last_slot() {
        let mut s = server(2);
        s.on_control(0, &ControlMsg::start());
        let mut now = 0;
        let mut ends = Vec::new();
        for _ in 0..20 {
            let mut out = step(&mut s, now);
            ends.append(&mut out.control);
            if s.due() == Due::Stop {
                break;
            }
            // Press red as soon as the preview is over.
            s.on_button(
                now,
                &ButtonMsg::new(0, now, ButtonInput::Press(Colour::Red)),
            );
            now += S;
        }
        assert_eq!(s.due(), Due::Stop);
        // Two episodes of preview start and end, press, transition, end: 10 events.
        assert_eq!(ends, vec![ControlMsg::session_end(10)]);
        assert_eq!(s.events(), 10);
    }

    #[test]
    fn an_intervention_for_an_earlier_episode_is_refused_and_a_timely_one_is_shown() {
        let mut s = server(2);
        s.on_control(0, &ControlMsg::start());
        step(&mut s, 0);
        step(&mut s, S);
        s.on_intervention(S, &InterventionMsg::showing(1, S, GatherKind::State));
        let out = step(&mut s, S);
        assert_eq!(
            kinds(&out),
            vec![Event::Shown {
                kind: GatherKind::State
            }]
        );
        assert_eq!(
            out.screens.last().unwrap().content,
            ScreenContent::State.code()
        );
        // The first episode ends; the second begins after the gap.
        s.on_button(
            2 * S,
            &ButtonMsg::new(0, 2 * S, ButtonInput::Press(Colour::Red)),
        );
        step(&mut s, 2 * S);
        let out = step(&mut s, 4 * S);
        assert_eq!(kinds(&out), vec![Event::PreviewStart]);
        let first_of_second = out.events[0].seq;
        s.on_intervention(
            5 * S,
            &InterventionMsg::showing(first_of_second - 1, 0, GatherKind::Task),
        );
        let out = step(&mut s, 5 * S);
        assert!(
            kinds(&out)
                .iter()
                .all(|e| !matches!(e, Event::Shown { .. }))
        );
        assert_eq!(s.rejects.count, 1);
    }

    #[test]
    fn the_state_display_shows_the_edge_taken_into_a_state_with_two_incoming_edges() {
        let experiment = ExperimentConfig {
            participants: 1,
            ..Default::default()
        };
        // State 3 has two incoming edges: purple from 1, light blue from 2.
        let mut s = TaskServer::new(&experiment, vec![TaskGraph::diamond()], true);
        step(&mut s, 0);
        let t = 4 * S;
        step(&mut s, t);
        let robot = |c| RobotMotionMsg::from(&RobotOutput::Press(c));
        let button = |input| ButtonMsg::new(0, t, input);
        let state_screen = |s: &mut TaskServer, at| {
            s.on_button(at, &button(ButtonInput::Hold(GatherKind::State)));
            step(s, at);
            let out = step(s, at + S);
            let screen = Screen::try_from(out.screens.last().unwrap()).unwrap();
            s.on_button(at + S, &button(ButtonInput::Release(GatherKind::State)));
            step(s, at + S);
            screen
        };
        // Into 2 by the robot's red, then into 3 by the human's light blue: the state display
        // names those, not the first edge into each state (yellow's 1 has one; 3's first is
        // purple).
        s.on_motion(t, &robot(Colour::Red));
        step(&mut s, t);
        let screen = state_screen(&mut s, t);
        assert_eq!(screen.content, ScreenContent::State);
        assert_eq!(screen.state, StateId(2));
        assert_eq!(screen.last_colour, Some(Colour::Red));
        assert_eq!(screen.next_colours, vec![Colour::LightBlue]);
        s.on_button(t + 2 * S, &button(ButtonInput::Press(Colour::LightBlue)));
        step(&mut s, t + 2 * S);
        let screen = state_screen(&mut s, t + 2 * S);
        assert_eq!(screen.state, StateId(3));
        assert_eq!(screen.last_colour, Some(Colour::LightBlue));
        assert_eq!(screen.turn, Some(Actor::Robot));
        assert_eq!(screen.next_colours, vec![Colour::Green]);
        assert_eq!(s.rejects.count, 0);
    }

    #[test]
    fn leaving_the_board_aborts_the_running_episode_and_ends_the_session() {
        let mut s = server(3);
        s.on_control(0, &ControlMsg::start());
        step(&mut s, 0);
        step(&mut s, S);
        s.on_button(S, &ButtonMsg::new(0, S, ButtonInput::Press(Colour::Green)));
        s.on_button(
            S,
            &ButtonMsg::new(1, S, ButtonInput::Hold(GatherKind::Task)),
        );
        step(&mut s, S);
        s.on_button(3 * S, &ButtonMsg::new(2, 3 * S, ButtonInput::Leave));
        let out = step(&mut s, 3 * S);
        assert_eq!(
            kinds(&out),
            vec![
                Event::GatherDisplay {
                    kind: GatherKind::Task
                },
                Event::Aborted {
                    mistakes: 1,
                    duration_ns: 2 * S
                }
            ],
            "what was due before, then the abort"
        );
        assert_eq!(out.events[1].input_ns, 3 * S);
        assert_eq!(out.control, vec![ControlMsg::session_end(s.events())]);
        assert_eq!(s.due(), Due::Stop, "no other episode begins");
        // Between episodes, the session ends at once.
        let mut s = server(3);
        s.on_control(0, &ControlMsg::start());
        step(&mut s, 0);
        s.on_button(S, &ButtonMsg::new(0, S, ButtonInput::Press(Colour::Red)));
        step(&mut s, S);
        s.on_button(S, &ButtonMsg::new(1, S, ButtonInput::Leave));
        let out = step(&mut s, S);
        assert!(out.events.is_empty());
        assert_eq!(out.control.len(), 1);
        assert_eq!(s.due(), Due::Stop);
    }

    #[test]
    fn a_pause_holds_the_next_episode_until_resumed_and_the_control_says_so() {
        let said = |out: &Outbox| -> Vec<u8> { out.control.iter().map(|c| c.kind).collect() };
        let ask =
            |s: &mut TaskServer, kind| s.on_experimenter(&ExperimenterMsg::new(0, 0, 0, kind, ""));
        let mut s = server(2);
        s.on_control(0, &ControlMsg::start());
        assert_eq!(step(&mut s, 0).graphs.len(), 1);
        // Paused during the first episode: it runs to its end.
        ask(&mut s, ExperimenterKind::Pause);
        ask(&mut s, ExperimenterKind::Pause);
        assert_eq!(
            said(&step(&mut s, S)),
            vec![ControlKind::Paused.code()],
            "said once"
        );
        s.on_button(S, &ButtonMsg::new(0, S, ButtonInput::Press(Colour::Red)));
        let out = step(&mut s, S);
        assert!(
            kinds(&out)
                .iter()
                .any(|e| matches!(e, Event::EpisodeEnd { .. }))
        );
        // The gap is over long ago; nothing begins while paused, and nothing is due.
        assert_eq!(s.due(), Due::OnInput);
        assert!(step(&mut s, 60 * S).graphs.is_empty());
        // A mark is for the record: the session does not hear it.
        ask(&mut s, ExperimenterKind::Mark);
        assert!(step(&mut s, 60 * S).control.is_empty());
        ask(&mut s, ExperimenterKind::Resume);
        let out = step(&mut s, 61 * S);
        assert_eq!(said(&out), vec![ControlKind::Resumed.code()]);
        assert_eq!(out.graphs.len(), 1, "the next episode begins");
        // A bad code is rejected with its source.
        let mut bad = ExperimenterMsg::new(1, 0, 0, ExperimenterKind::Pause, "");
        bad.kind = 7;
        let before = s.rejects.count;
        s.on_experimenter(&bad);
        assert_eq!(s.rejects.count, before + 1);
    }

    #[test]
    fn inputs_between_episodes_and_bad_codes_are_rejected_not_applied() {
        let mut s = server(1);
        s.on_button(0, &ButtonMsg::new(0, 0, ButtonInput::Press(Colour::Red)));
        assert_eq!(s.rejects.count, 1);
        s.on_control(0, &ControlMsg::start());
        step(&mut s, 0);
        step(&mut s, S);
        let mut bad = ButtonMsg::new(1, S, ButtonInput::Hold(GatherKind::Task));
        bad.gather = 9;
        s.on_button(S, &bad);
        let mut motion = RobotMotionMsg::from(&RobotOutput::Press(Colour::Red));
        motion.colour = 40;
        s.on_motion(S, &motion);
        assert!(step(&mut s, S).events.is_empty());
        assert_eq!(s.rejects.count, 3);
    }
}
