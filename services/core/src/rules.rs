//! The rules of one episode (paper III.B) as a pure state machine: the 3 s preview, human
//! presses and mistakes, the three gathering buttons with their display delays, the robot's
//! motion and press, transitions, the goal and the score.
//!
//! [`Episode`] never reads a clock: every input carries the experiment time in nanoseconds,
//! and timers (preview end, a gathering display due) are exposed through
//! [`Episode::next_deadline`] for the caller to wait on. Each accepted input appends the events
//! it causes to an output vector; the task server numbers them into the authoritative stream.

use crate::task::{Actor, Colour, EdgeId, StateId, TaskGraph};

/// One of the three white gathering buttons of the human board.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum GatherKind {
    /// Shows the whole task graph.
    Task,
    /// Shows the current state with the last and the next actions.
    State,
    /// Shows which button the robot is moving to.
    Robot,
}

impl GatherKind {
    pub const ALL: [GatherKind; 3] = [GatherKind::Task, GatherKind::State, GatherKind::Robot];

    pub fn name(self) -> &'static str {
        match self {
            GatherKind::Task => "task",
            GatherKind::State => "state",
            GatherKind::Robot => "robot",
        }
    }

    pub fn from_name(name: &str) -> Option<GatherKind> {
        GatherKind::ALL.into_iter().find(|k| k.name() == name)
    }
}

impl std::fmt::Display for GatherKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One of the 12 actions of the human: a colour button (9) or a gathering button (3). The
/// index order (the colours of [`Colour::ALL`], then task, state, robot gathering) is the order
/// of every action distribution in aware.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum HumanAction {
    Press(Colour),
    Gather(GatherKind),
}

impl HumanAction {
    /// The number of human actions.
    pub const COUNT: usize = 12;

    pub fn index(self) -> usize {
        match self {
            HumanAction::Press(c) => c.index(),
            HumanAction::Gather(k) => 9 + k as usize,
        }
    }

    pub fn from_index(i: usize) -> Option<HumanAction> {
        match i {
            0..9 => Colour::from_index(i).map(HumanAction::Press),
            9..12 => Some(HumanAction::Gather(GatherKind::ALL[i - 9])),
            _ => None,
        }
    }

    /// All actions in index order.
    pub fn all() -> impl Iterator<Item = HumanAction> {
        (0..Self::COUNT).filter_map(HumanAction::from_index)
    }

    /// A short stable name: the colour, or `gather_task` / `gather_state` / `gather_robot`.
    pub fn name(self) -> &'static str {
        match self {
            HumanAction::Press(c) => c.name(),
            HumanAction::Gather(GatherKind::Task) => "gather_task",
            HumanAction::Gather(GatherKind::State) => "gather_state",
            HumanAction::Gather(GatherKind::Robot) => "gather_robot",
        }
    }

    pub fn from_name(name: &str) -> Option<HumanAction> {
        HumanAction::all().find(|a| a.name() == name)
    }
}

/// The durations and weights of the experiment. Defaults are the paper's.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RulesConfig {
    /// How long the whole task is shown at the start of an episode (paper: 3 s).
    pub preview_ms: u64,
    /// Delay before task gathering shows the graph (paper: 0.5 s).
    pub task_delay_ms: u64,
    /// Delay before state gathering shows the state (paper: 1 s).
    pub state_delay_ms: u64,
    /// Delay before robot gathering shows the robot's target (paper: none).
    pub robot_delay_ms: u64,
    /// How many seconds of episode time cost as much as one mistake in the score. The paper
    /// writes the error-to-time weight as "w = 3/s"; read as "one error is worth 3 s" it
    /// makes a 1 s state gathering cost a third of an error, which fits the frequent
    /// gathering it reports (the other reading, 3 errors per second, would make any
    /// gathering cost more than three mistakes).
    pub seconds_per_error: f64,
}

impl Default for RulesConfig {
    fn default() -> Self {
        RulesConfig {
            preview_ms: 3_000,
            task_delay_ms: 500,
            state_delay_ms: 1_000,
            robot_delay_ms: 0,
            seconds_per_error: 3.0,
        }
    }
}

impl RulesConfig {
    /// The display delay of a gathering button, in nanoseconds.
    pub fn gather_delay_ns(&self, kind: GatherKind) -> u64 {
        let ms = match kind {
            GatherKind::Task => self.task_delay_ms,
            GatherKind::State => self.state_delay_ms,
            GatherKind::Robot => self.robot_delay_ms,
        };
        ms.saturating_mul(1_000_000)
    }

    /// The episode score: minus (mistakes + time / seconds_per_error); higher is better.
    pub fn score(&self, mistakes: u32, duration_ns: u64) -> f64 {
        let seconds = duration_ns as f64 * 1e-9;
        -(f64::from(mistakes) + seconds / self.seconds_per_error)
    }
}

/// The UR5-like arm's motion-time model. The arm waits above a home point just beyond the far
/// edge of its board, in line with the middle column: grid position (row -1, column 1) with
/// rows and columns one button apart. A press takes `min_ms` for the nearest button (row 0,
/// column 1, one unit away) and `max_ms` for the farthest (row 2, column 0 or 2, √10 away),
/// linear in the Euclidean distance between, and the arm returns home while the human acts.
/// The paper says only "about 2 to 6 seconds, depending on the button location".
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionModel {
    pub min_ms: u64,
    pub max_ms: u64,
    /// Time from the robot's turn beginning to the arm starting to move.
    pub reaction_ms: u64,
}

impl Default for MotionModel {
    fn default() -> Self {
        MotionModel {
            min_ms: 2_000,
            max_ms: 6_000,
            reaction_ms: 300,
        }
    }
}

impl MotionModel {
    /// Time for a press of the button at (`row`, `col`) of the robot board, in nanoseconds.
    pub fn press_duration_ns(&self, row: usize, col: usize) -> u64 {
        let dr = row as f64 + 1.0;
        let dc = col as f64 - 1.0;
        let d = (dr * dr + dc * dc).sqrt();
        let (d_min, d_max) = (1.0, 10f64.sqrt());
        let frac = ((d - d_min) / (d_max - d_min)).clamp(0.0, 1.0);
        let ms = self.min_ms as f64 + frac * (self.max_ms.saturating_sub(self.min_ms)) as f64;
        (ms * 1e6).round() as u64
    }

    /// Time for the robot to press `colour` on `task`'s robot board.
    pub fn duration_for(&self, task: &TaskGraph, colour: Colour) -> u64 {
        let (row, col) = task.robot_board().position(colour);
        self.press_duration_ns(row, col)
    }
}

/// What happened, as the task server announces it. Times are experiment nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// The whole task is shown; the episode has begun.
    PreviewStart,
    /// The preview is over; the agents may act.
    PreviewEnd,
    /// The human pressed a colour button (followed by a `Transition` or a `Mistake`).
    HumanPress { colour: Colour },
    /// A press that is not a transition of the current state: reward -1, state unchanged.
    Mistake { state: StateId, colour: Colour },
    /// The human began holding a gathering button.
    GatherStart { kind: GatherKind },
    /// The information of a held gathering button appeared on the screen.
    GatherDisplay { kind: GatherKind },
    /// The human released the gathering button.
    GatherEnd { kind: GatherKind },
    /// The arm began moving towards the button of `target`, to press it after `duration_ns`.
    RobotMotionStart { target: Colour, duration_ns: u64 },
    /// The robot pressed a button (the sound the human hears; followed by a `Transition`).
    RobotPress { colour: Colour },
    /// The true state changed along `edge`.
    Transition {
        edge: EdgeId,
        from: StateId,
        to: StateId,
        actor: Actor,
    },
    /// The goal was reached.
    EpisodeEnd {
        mistakes: u32,
        duration_ns: u64,
        score: f64,
    },
    /// The robot showed the human the information of `kind` on the screen, unasked (an
    /// intervention of the SA arbiter).
    Shown { kind: GatherKind },
    /// The episode ended before its goal because the session did (the person left the
    /// board): what it had, with its time so far; it has no score.
    Aborted { mistakes: u32, duration_ns: u64 },
}

impl Event {
    /// The stable snake_case name of the event kind, as in the log format.
    pub fn kind_name(&self) -> &'static str {
        match self {
            Event::PreviewStart => "preview_start",
            Event::PreviewEnd => "preview_end",
            Event::HumanPress { .. } => "human_press",
            Event::Mistake { .. } => "mistake",
            Event::GatherStart { .. } => "gather_start",
            Event::GatherDisplay { .. } => "gather_display",
            Event::GatherEnd { .. } => "gather_end",
            Event::RobotMotionStart { .. } => "robot_motion_start",
            Event::RobotPress { .. } => "robot_press",
            Event::Transition { .. } => "transition",
            Event::EpisodeEnd { .. } => "episode_end",
            Event::Shown { .. } => "shown",
            Event::Aborted { .. } => "aborted",
        }
    }
}

/// An event with its experiment time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedEvent {
    pub t_ns: u64,
    pub event: Event,
}

/// What the screen shows as its main content.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScreenContent {
    Blank,
    /// The whole task (the preview, task gathering, or an intervention).
    Task,
    /// The current state with its last and next actions.
    State,
    /// The robot's target, or that it is not moving.
    Robot,
}

impl ScreenContent {
    /// The display of a gathering button.
    pub fn of(kind: GatherKind) -> ScreenContent {
        match kind {
            GatherKind::Task => ScreenContent::Task,
            GatherKind::State => ScreenContent::State,
            GatherKind::Robot => ScreenContent::Robot,
        }
    }
}

/// The screen at one moment: the task server fills it, a board shows it. The state display's
/// fields travel with every screen, whatever its content.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Screen {
    pub content: ScreenContent,
    pub state: StateId,
    /// Whose turn it is in `state` (`None`: the goal).
    pub turn: Option<Actor>,
    /// The colour of the last action into `state`.
    pub last_colour: Option<Colour>,
    /// The colours of the actions out of `state`.
    pub next_colours: Vec<Colour>,
    /// The button the robot is moving to.
    pub robot_target: Option<Colour>,
}

/// An input the rules did not accept. The episode is unchanged; the caller reports it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejected {
    #[error("the preview is still running until {until_ns} ns")]
    InPreview { until_ns: u64 },
    #[error("the episode is over")]
    Finished,
    #[error("time went backwards: {t_ns} ns is before the last input at {last_ns} ns")]
    TimeBackwards { t_ns: u64, last_ns: u64 },
    #[error("the {held} gathering button is already held")]
    AlreadyGathering { held: GatherKind },
    #[error("no gathering button is held")]
    NotGathering,
    #[error("the {held} gathering button is held, not the {released} one")]
    WrongRelease {
        held: GatherKind,
        released: GatherKind,
    },
    #[error("it is not the robot's turn in state {state}")]
    NotRobotTurn { state: StateId },
    #[error("colour {colour} is not a robot transition of state {state}")]
    NotRobotTransition { state: StateId, colour: Colour },
    #[error("the robot is already moving to {target}")]
    AlreadyMoving { target: Colour },
    #[error("the robot pressed {pressed} but was moving to {target}")]
    PressNotTarget { pressed: Colour, target: Colour },
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Preview { until_ns: u64 },
    Running,
    Done,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Held {
    kind: GatherKind,
    display_at_ns: u64,
    shown: bool,
}

/// One episode under the rules. See the module documentation.
#[derive(Debug, Clone)]
pub struct Episode {
    task: TaskGraph,
    rules: RulesConfig,
    state: StateId,
    phase: Phase,
    started_ns: u64,
    running_since_ns: u64,
    last_ns: u64,
    mistakes: u32,
    held: Option<Held>,
    robot_target: Option<Colour>,
    last_edge: Option<EdgeId>,
}

impl Episode {
    /// Starts an episode of `task` at `t_ns`: the preview begins.
    pub fn start(
        task: TaskGraph,
        rules: RulesConfig,
        t_ns: u64,
        out: &mut Vec<TimedEvent>,
    ) -> Episode {
        let state = task.start();
        let until_ns = t_ns.saturating_add(rules.preview_ms.saturating_mul(1_000_000));
        out.push(TimedEvent {
            t_ns,
            event: Event::PreviewStart,
        });
        Episode {
            task,
            rules,
            state,
            phase: Phase::Preview { until_ns },
            started_ns: t_ns,
            running_since_ns: until_ns,
            last_ns: t_ns,
            mistakes: 0,
            held: None,
            robot_target: None,
            last_edge: None,
        }
    }

    pub fn task(&self) -> &TaskGraph {
        &self.task
    }
    pub fn rules(&self) -> &RulesConfig {
        &self.rules
    }
    /// The true current state.
    pub fn state(&self) -> StateId {
        self.state
    }
    pub fn mistakes(&self) -> u32 {
        self.mistakes
    }
    pub fn started_ns(&self) -> u64 {
        self.started_ns
    }
    pub fn is_running(&self) -> bool {
        self.phase == Phase::Running
    }
    pub fn is_done(&self) -> bool {
        self.phase == Phase::Done
    }
    /// The gathering button being held, if any.
    pub fn held(&self) -> Option<GatherKind> {
        self.held.map(|h| h.kind)
    }
    /// Whether the held gathering button's information is on the screen.
    pub fn display_shown(&self) -> bool {
        self.held.is_some_and(|h| h.shown)
    }
    /// The button the robot is moving to, if it is moving.
    pub fn robot_target(&self) -> Option<Colour> {
        self.robot_target
    }
    /// Whose turn it is in the true state (`None` at the goal).
    pub fn turn(&self) -> Option<Actor> {
        self.task.actor_at(self.state)
    }
    /// The edge of the last transition (`None` before the first).
    pub fn last_edge(&self) -> Option<EdgeId> {
        self.last_edge
    }

    /// The next time at which [`Episode::advance`] has something to do.
    pub fn next_deadline(&self) -> Option<u64> {
        match self.phase {
            Phase::Preview { until_ns } => Some(until_ns),
            Phase::Done => None,
            Phase::Running => self.held.filter(|h| !h.shown).map(|h| h.display_at_ns),
        }
    }

    /// Fires every timer due at or before `t_ns`.
    pub fn advance(&mut self, t_ns: u64, out: &mut Vec<TimedEvent>) {
        if let Phase::Preview { until_ns } = self.phase
            && t_ns >= until_ns
        {
            self.phase = Phase::Running;
            self.last_ns = self.last_ns.max(until_ns);
            out.push(TimedEvent {
                t_ns: until_ns,
                event: Event::PreviewEnd,
            });
        }
        if self.phase == Phase::Running
            && let Some(held) = self.held.as_mut()
            && !held.shown
            && t_ns >= held.display_at_ns
        {
            held.shown = true;
            self.last_ns = self.last_ns.max(held.display_at_ns);
            out.push(TimedEvent {
                t_ns: held.display_at_ns,
                event: Event::GatherDisplay { kind: held.kind },
            });
        }
    }

    fn accept(&mut self, t_ns: u64, out: &mut Vec<TimedEvent>) -> Result<(), Rejected> {
        if t_ns < self.last_ns {
            return Err(Rejected::TimeBackwards {
                t_ns,
                last_ns: self.last_ns,
            });
        }
        self.advance(t_ns, out);
        match self.phase {
            Phase::Preview { until_ns } => Err(Rejected::InPreview { until_ns }),
            Phase::Done => Err(Rejected::Finished),
            Phase::Running => {
                self.last_ns = t_ns;
                Ok(())
            }
        }
    }

    /// The human pressed the button of `colour`.
    pub fn human_press(
        &mut self,
        t_ns: u64,
        colour: Colour,
        out: &mut Vec<TimedEvent>,
    ) -> Result<(), Rejected> {
        self.accept(t_ns, out)?;
        out.push(TimedEvent {
            t_ns,
            event: Event::HumanPress { colour },
        });
        match self.task.transition(self.state, Actor::Human, colour) {
            Some(edge) => self.take(t_ns, edge, out),
            None => {
                self.mistakes += 1;
                out.push(TimedEvent {
                    t_ns,
                    event: Event::Mistake {
                        state: self.state,
                        colour,
                    },
                });
            }
        }
        Ok(())
    }

    /// The human began holding the gathering button `kind`.
    pub fn gather_start(
        &mut self,
        t_ns: u64,
        kind: GatherKind,
        out: &mut Vec<TimedEvent>,
    ) -> Result<(), Rejected> {
        if let Some(held) = self.held {
            return Err(Rejected::AlreadyGathering { held: held.kind });
        }
        self.accept(t_ns, out)?;
        out.push(TimedEvent {
            t_ns,
            event: Event::GatherStart { kind },
        });
        self.held = Some(Held {
            kind,
            display_at_ns: t_ns.saturating_add(self.rules.gather_delay_ns(kind)),
            shown: false,
        });
        // A zero delay shows at once.
        self.advance(t_ns, out);
        Ok(())
    }

    /// The human released the gathering button `kind`.
    pub fn gather_end(
        &mut self,
        t_ns: u64,
        kind: GatherKind,
        out: &mut Vec<TimedEvent>,
    ) -> Result<(), Rejected> {
        let Some(held) = self.held else {
            return Err(Rejected::NotGathering);
        };
        if held.kind != kind {
            return Err(Rejected::WrongRelease {
                held: held.kind,
                released: kind,
            });
        }
        self.accept(t_ns, out)?;
        self.held = None;
        out.push(TimedEvent {
            t_ns,
            event: Event::GatherEnd { kind },
        });
        Ok(())
    }

    /// The robot shows the human the information of `kind` (an intervention). Refused while
    /// the human holds a gathering button (the screen is theirs then).
    pub fn show(
        &mut self,
        t_ns: u64,
        kind: GatherKind,
        out: &mut Vec<TimedEvent>,
    ) -> Result<(), Rejected> {
        self.accept(t_ns, out)?;
        if let Some(held) = self.held {
            return Err(Rejected::AlreadyGathering { held: held.kind });
        }
        out.push(TimedEvent {
            t_ns,
            event: Event::Shown { kind },
        });
        Ok(())
    }

    /// The arm began moving to press `target`, which will take `duration_ns`.
    pub fn robot_motion_start(
        &mut self,
        t_ns: u64,
        target: Colour,
        duration_ns: u64,
        out: &mut Vec<TimedEvent>,
    ) -> Result<(), Rejected> {
        self.check_robot(target)?;
        if let Some(target) = self.robot_target {
            return Err(Rejected::AlreadyMoving { target });
        }
        self.accept(t_ns, out)?;
        self.robot_target = Some(target);
        out.push(TimedEvent {
            t_ns,
            event: Event::RobotMotionStart {
                target,
                duration_ns,
            },
        });
        Ok(())
    }

    /// The robot pressed `colour` (the sound).
    pub fn robot_press(
        &mut self,
        t_ns: u64,
        colour: Colour,
        out: &mut Vec<TimedEvent>,
    ) -> Result<(), Rejected> {
        let edge = self.check_robot(colour)?;
        if let Some(target) = self.robot_target
            && target != colour
        {
            return Err(Rejected::PressNotTarget {
                pressed: colour,
                target,
            });
        }
        self.accept(t_ns, out)?;
        out.push(TimedEvent {
            t_ns,
            event: Event::RobotPress { colour },
        });
        self.take(t_ns, edge, out);
        Ok(())
    }

    /// The session ends at `t_ns` before this episode's goal: the episode is over, marked
    /// [`Event::Aborted`] (a held button goes with it). An episode that is over already stays so.
    pub fn abort(&mut self, t_ns: u64, out: &mut Vec<TimedEvent>) {
        if self.phase == Phase::Done {
            return;
        }
        // What was due before it happened first.
        self.advance(t_ns, out);
        let t_ns = t_ns.max(self.last_ns);
        self.last_ns = t_ns;
        self.phase = Phase::Done;
        self.held = None;
        self.robot_target = None;
        out.push(TimedEvent {
            t_ns,
            event: Event::Aborted {
                mistakes: self.mistakes,
                duration_ns: t_ns.saturating_sub(self.running_since_ns),
            },
        });
    }

    fn check_robot(&self, colour: Colour) -> Result<EdgeId, Rejected> {
        if self.phase == Phase::Done {
            return Err(Rejected::Finished);
        }
        if self.turn() != Some(Actor::Robot) {
            return Err(Rejected::NotRobotTurn { state: self.state });
        }
        self.task
            .transition(self.state, Actor::Robot, colour)
            .ok_or(Rejected::NotRobotTransition {
                state: self.state,
                colour,
            })
    }

    fn take(&mut self, t_ns: u64, edge: EdgeId, out: &mut Vec<TimedEvent>) {
        let e = *self.task.edge(edge);
        self.state = e.to;
        self.robot_target = None;
        self.last_edge = Some(edge);
        out.push(TimedEvent {
            t_ns,
            event: Event::Transition {
                edge,
                from: e.from,
                to: e.to,
                actor: e.actor,
            },
        });
        if self.state == self.task.goal() {
            self.phase = Phase::Done;
            self.held = None;
            let duration_ns = t_ns.saturating_sub(self.running_since_ns);
            out.push(TimedEvent {
                t_ns,
                event: Event::EpisodeEnd {
                    mistakes: self.mistakes,
                    duration_ns,
                    score: self.rules.score(self.mistakes, duration_ns),
                },
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    /// Robot branches at 0 (yellow -> 1, red -> 2), human presses purple (1) or light blue (2)
    /// into 3, the robot presses green into the goal 4.
    fn diamond() -> TaskGraph {
        crate::task::fixtures::diamond()
    }

    fn kinds(events: &[TimedEvent]) -> Vec<&'static str> {
        events.iter().map(|e| e.event.kind_name()).collect()
    }

    #[test]
    fn the_preview_blocks_input_for_three_seconds() {
        let mut out = Vec::new();
        let mut ep = Episode::start(diamond(), RulesConfig::default(), 0, &mut out);
        assert_eq!(ep.next_deadline(), Some(3 * S));
        assert_eq!(
            ep.gather_start(S, GatherKind::Task, &mut out),
            Err(Rejected::InPreview { until_ns: 3 * S })
        );
        ep.advance(3 * S, &mut out);
        assert!(ep.is_running());
        assert_eq!(kinds(&out), ["preview_start", "preview_end"]);
    }

    #[test]
    fn an_aborted_episode_is_over_with_its_mistakes_and_time_and_takes_no_more_input() {
        let mut out = Vec::new();
        let mut ep = Episode::start(diamond(), RulesConfig::default(), 0, &mut out);
        ep.advance(3 * S, &mut out);
        ep.robot_press(4 * S, Colour::Yellow, &mut out).unwrap();
        ep.human_press(5 * S, Colour::Red, &mut out).unwrap();
        ep.gather_start(6 * S, GatherKind::State, &mut out).unwrap();
        out.clear();
        // Before the state display is due.
        ep.abort(6 * S + S / 2, &mut out);
        assert_eq!(
            out,
            [TimedEvent {
                t_ns: 6 * S + S / 2,
                event: Event::Aborted {
                    mistakes: 1,
                    duration_ns: 3 * S + S / 2
                }
            }]
        );
        assert!(ep.is_done());
        assert_eq!(ep.held(), None);
        assert_eq!(ep.next_deadline(), None);
        assert_eq!(
            ep.human_press(8 * S, Colour::Purple, &mut out),
            Err(Rejected::Finished)
        );
        ep.abort(9 * S, &mut out);
        assert_eq!(out.len(), 1, "an episode is aborted once");
    }

    #[test]
    fn a_mistake_costs_one_and_keeps_the_state() {
        let mut out = Vec::new();
        let mut ep = Episode::start(diamond(), RulesConfig::default(), 0, &mut out);
        ep.advance(3 * S, &mut out);
        // State 0 is the robot's: any human press is a mistake.
        ep.human_press(4 * S, Colour::Purple, &mut out).unwrap();
        assert_eq!(ep.state(), StateId(0));
        assert_eq!(ep.mistakes(), 1);
        assert_eq!(
            out.last().unwrap().event,
            Event::Mistake {
                state: StateId(0),
                colour: Colour::Purple
            }
        );
    }

    #[test]
    fn gathering_shows_after_its_delay() {
        for (kind, delay) in [
            (GatherKind::Task, S / 2),
            (GatherKind::State, S),
            (GatherKind::Robot, 0),
        ] {
            let mut out = Vec::new();
            let mut ep = Episode::start(diamond(), RulesConfig::default(), 0, &mut out);
            ep.advance(3 * S, &mut out);
            out.clear();
            ep.gather_start(5 * S, kind, &mut out).unwrap();
            if delay == 0 {
                assert_eq!(kinds(&out), ["gather_start", "gather_display"]);
                assert_eq!(ep.next_deadline(), None);
            } else {
                assert_eq!(ep.next_deadline(), Some(5 * S + delay));
                ep.advance(5 * S + delay - 1, &mut out);
                assert!(!ep.display_shown());
                ep.advance(5 * S + delay, &mut out);
                assert!(ep.display_shown());
                assert_eq!(out[1].t_ns, 5 * S + delay);
            }
            assert_eq!(
                ep.gather_start(6 * S, GatherKind::Task, &mut out),
                Err(Rejected::AlreadyGathering { held: kind })
            );
            ep.gather_end(7 * S, kind, &mut out).unwrap();
            assert_eq!(out.last().unwrap().event, Event::GatherEnd { kind });
        }
    }

    #[test]
    fn a_whole_episode_ends_with_the_score() {
        let mut out = Vec::new();
        let rules = RulesConfig::default();
        let motion = MotionModel::default();
        let task = diamond();
        let d = motion.duration_for(&task, Colour::Red);
        let mut ep = Episode::start(task, rules.clone(), 0, &mut out);
        ep.advance(3 * S, &mut out);
        ep.robot_motion_start(3 * S, Colour::Red, d, &mut out)
            .unwrap();
        assert_eq!(
            ep.robot_press(3 * S + d, Colour::Yellow, &mut out),
            Err(Rejected::PressNotTarget {
                pressed: Colour::Yellow,
                target: Colour::Red
            })
        );
        ep.robot_press(3 * S + d, Colour::Red, &mut out).unwrap();
        assert_eq!(ep.state(), StateId(2));
        ep.human_press(10 * S, Colour::Purple, &mut out).unwrap();
        ep.human_press(11 * S, Colour::LightBlue, &mut out).unwrap();
        assert_eq!(
            ep.robot_press(12 * S, Colour::Yellow, &mut out),
            Err(Rejected::NotRobotTransition {
                state: StateId(3),
                colour: Colour::Yellow
            })
        );
        ep.robot_press(15 * S, Colour::Green, &mut out).unwrap();
        assert!(ep.is_done());
        let Event::EpisodeEnd {
            mistakes,
            duration_ns,
            score,
        } = out.last().unwrap().event
        else {
            panic!("no episode end: {out:?}");
        };
        assert_eq!((mistakes, duration_ns), (1, 12 * S));
        assert!((score - -(1.0 + 12.0 / 3.0)).abs() < 1e-12);
        assert_eq!(
            ep.human_press(16 * S, Colour::Red, &mut out),
            Err(Rejected::Finished)
        );
    }

    #[test]
    fn time_may_not_go_backwards() {
        let mut out = Vec::new();
        let mut ep = Episode::start(diamond(), RulesConfig::default(), 0, &mut out);
        ep.advance(3 * S, &mut out);
        ep.gather_start(5 * S, GatherKind::Task, &mut out).unwrap();
        assert!(matches!(
            ep.gather_end(4 * S, GatherKind::Task, &mut out),
            Err(Rejected::TimeBackwards { .. })
        ));
    }

    mod properties {
        use super::*;
        use crate::generate::{TaskGenConfig, generate_task};
        use proptest::prelude::*;

        #[derive(Debug, Clone)]
        enum Input {
            Press(usize),
            Hold(usize),
            Release,
            RobotMove(usize),
            RobotPress(usize),
            Wait,
        }

        fn input() -> impl Strategy<Value = (Input, u64)> {
            let kind = prop_oneof![
                (0usize..9).prop_map(Input::Press),
                (0usize..3).prop_map(Input::Hold),
                Just(Input::Release),
                (0usize..9).prop_map(Input::RobotMove),
                (0usize..9).prop_map(Input::RobotPress),
                Just(Input::Wait),
            ];
            (kind, 0u64..2_000_000_000)
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(300))]

            /// Whatever arrives, the rules keep their promises: the state only moves along
            /// edges, every mistake is counted and leaves the state alone, time in the output
            /// never goes backwards, and the episode ends exactly when the goal is reached.
            #[test]
            fn the_rules_hold_under_any_input(seed in any::<u64>(), inputs in proptest::collection::vec(input(), 1..80)) {
                let task = generate_task(seed, &TaskGenConfig::default()).unwrap();
                let mut out = Vec::new();
                let mut ep = Episode::start(task.clone(), RulesConfig::default(), 0, &mut out);
                let mut t = 0u64;
                let mut mistakes = 0u32;
                for (inp, dt) in inputs {
                    t += dt;
                    let before = ep.state();
                    let n = out.len();
                    let _ = match inp {
                        Input::Press(c) => ep.human_press(t, Colour::ALL[c], &mut out),
                        Input::Hold(k) => ep.gather_start(t, GatherKind::ALL[k], &mut out),
                        Input::Release => match ep.held() {
                            Some(k) => ep.gather_end(t, k, &mut out),
                            None => ep.gather_end(t, GatherKind::Task, &mut out),
                        },
                        Input::RobotMove(c) => ep.robot_motion_start(t, Colour::ALL[c], 1, &mut out),
                        Input::RobotPress(c) => ep.robot_press(t, Colour::ALL[c], &mut out),
                        Input::Wait => {
                            ep.advance(t, &mut out);
                            Ok(())
                        }
                    };
                    for e in &out[n..] {
                        match e.event {
                            Event::Mistake { state, .. } => {
                                mistakes += 1;
                                prop_assert_eq!(state, before);
                            }
                            Event::Transition { edge, from, to, .. } => {
                                let real = task.edge(edge);
                                prop_assert_eq!((real.from, real.to), (from, to));
                                prop_assert_eq!(from, before);
                            }
                            Event::EpisodeEnd { mistakes: m, .. } => {
                                prop_assert_eq!(m, mistakes);
                                prop_assert_eq!(ep.state(), task.goal());
                            }
                            _ => {}
                        }
                    }
                    if !out[n..].iter().any(|e| matches!(e.event, Event::Transition { .. })) {
                        prop_assert_eq!(ep.state(), before);
                    }
                    prop_assert_eq!(ep.mistakes(), mistakes);
                    prop_assert_eq!(ep.is_done(), ep.state() == task.goal());
                }
                prop_assert!(out.windows(2).all(|w| w[0].t_ns <= w[1].t_ns));
            }
        }
    }

    #[test]
    fn the_robot_needs_two_to_six_seconds_by_button_place() {
        let m = MotionModel::default();
        assert_eq!(m.press_duration_ns(0, 1), 2 * S);
        assert_eq!(m.press_duration_ns(2, 0), 6 * S);
        assert_eq!(m.press_duration_ns(2, 2), 6 * S);
        let mut all: Vec<u64> = (0..9).map(|i| m.press_duration_ns(i / 3, i % 3)).collect();
        all.sort_unstable();
        assert!(all.windows(2).all(|w| w[0] <= w[1]));
        assert!(all.iter().all(|&d| (2 * S..=6 * S).contains(&d)));
        // Farther rows take longer.
        assert!(m.press_duration_ns(1, 1) > m.press_duration_ns(0, 1));
        assert!(m.press_duration_ns(2, 1) > m.press_duration_ns(1, 1));
    }
}
