//! The two simulated agents as reactive state machines over the sequenced event stream: the
//! [`HumanAgent`] (a [`Participant`] with its timing) and the [`RobotAgent`] (policy and
//! motion). Both only see what the stream says and what the screen would show, keep their own
//! timers in experiment time, and say what they do when a timer fires. The offline simulation
//! and the board and arm processes drive the very same code.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::participant::{Decision, Participant};
use crate::robot::RobotPolicy;
use crate::rules::{Event, GatherKind, HumanAction, MotionModel};
use crate::task::{Actor, Colour, StateId, TaskGraph};

/// What the world looks like from the event stream: the true state, the robot's target, the
/// held gathering button and whether its display is up. The screen shows the state and the
/// target from this.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldView {
    pub state: StateId,
    pub robot_target: Option<Colour>,
    pub held: Option<GatherKind>,
    pub shown: bool,
    pub running: bool,
}

impl WorldView {
    pub fn new(task: &TaskGraph) -> WorldView {
        WorldView {
            state: task.start(),
            robot_target: None,
            held: None,
            shown: false,
            running: false,
        }
    }

    /// Follows one event.
    pub fn apply(&mut self, event: &Event) {
        match *event {
            Event::PreviewStart => self.running = false,
            Event::PreviewEnd => self.running = true,
            Event::GatherStart { kind } => {
                self.held = Some(kind);
                self.shown = false;
            }
            Event::GatherDisplay { .. } => self.shown = true,
            Event::GatherEnd { .. } => {
                self.held = None;
                self.shown = false;
            }
            Event::RobotMotionStart { target, .. } => self.robot_target = Some(target),
            Event::Transition { to, .. } => {
                self.state = to;
                self.robot_target = None;
            }
            Event::EpisodeEnd { .. } | Event::Aborted { .. } => {
                self.running = false;
                self.held = None;
            }
            Event::HumanPress { .. }
            | Event::Mistake { .. }
            | Event::RobotPress { .. }
            | Event::Shown { .. } => {}
        }
    }

    /// Whether the display of `kind` is on the screen.
    pub fn showing(&self, kind: GatherKind) -> bool {
        self.held == Some(kind) && self.shown
    }
}

/// What the human does when its timer fires.
#[derive(Debug, Clone, PartialEq)]
pub enum HumanOutput {
    Press(Colour, Decision),
    Hold(GatherKind, Decision),
    Release(GatherKind),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum HumanDue {
    Think,
    Release(GatherKind),
}

/// The simulated human at the board.
#[derive(Debug, Clone)]
pub struct HumanAgent {
    participant: Participant,
    view: Option<WorldView>,
    due: Option<(u64, HumanDue)>,
    holding: Option<GatherKind>,
}

impl HumanAgent {
    pub fn new(participant: Participant) -> HumanAgent {
        HumanAgent {
            participant,
            view: None,
            due: None,
            holding: None,
        }
    }

    /// A new episode of `task` begins (before its first event).
    pub fn begin_episode(&mut self, task: &TaskGraph) {
        self.participant.begin_episode(task);
        self.view = Some(WorldView::new(task));
        self.due = None;
        self.holding = None;
    }

    /// When the next action is due, in experiment time.
    pub fn next_deadline(&self) -> Option<u64> {
        self.due.map(|(t, _)| t)
    }

    /// The participant's belief now (what a SAGAT probe would find).
    pub fn belief(&self, t_ns: u64) -> crate::participant::BeliefSnapshot {
        self.participant.snapshot(t_ns)
    }

    /// Whether it holds a gathering button.
    pub fn holding(&self) -> bool {
        self.holding.is_some()
    }

    fn think_at(&mut self, t_ns: u64) {
        if self.holding.is_none() {
            self.due = Some((t_ns, HumanDue::Think));
        }
    }

    /// Reacts to one event of the stream.
    pub fn on_event(&mut self, task: &TaskGraph, t_ns: u64, event: &Event) {
        let Some(view) = self.view.as_mut() else {
            return;
        };
        view.apply(event);
        let view = *view;
        let p = &mut self.participant;
        match *event {
            Event::PreviewEnd => {
                p.see_task(task, t_ns, true);
                let d = p.act_delay_ns();
                self.think_at(t_ns + d);
            }
            Event::GatherDisplay { kind } => {
                match kind {
                    GatherKind::Task => p.see_task(task, t_ns, false),
                    GatherKind::State => p.see_state(task, view.state, t_ns),
                    GatherKind::Robot => p.see_robot(view.robot_target),
                }
                if self.holding == Some(kind) {
                    let d = p.read_time_ns(kind);
                    self.due = Some((t_ns + d, HumanDue::Release(kind)));
                }
            }
            Event::Shown { kind } => {
                // An intervention: the information appears without being asked for; the
                // participant takes it in and thinks again after a reaction.
                match kind {
                    GatherKind::Task => p.see_task(task, t_ns, false),
                    GatherKind::State => p.see_state(task, view.state, t_ns),
                    GatherKind::Robot => p.see_robot(view.robot_target),
                }
                if self.holding.is_none() {
                    let d = p.reaction_delay_ns();
                    self.think_at(t_ns + d);
                }
            }
            Event::RobotMotionStart { target, .. } if view.showing(GatherKind::Robot) => {
                // The robot display updates live.
                p.see_robot(Some(target));
            }
            Event::Mistake { colour, .. } => p.press_outcome(task, colour, true),
            Event::Transition {
                actor, edge, to, ..
            } => match actor {
                Actor::Human => p.press_outcome(task, task.edge(edge).colour, false),
                Actor::Robot => {
                    if view.showing(GatherKind::State) {
                        // The state display updates live.
                        p.see_state(task, to, t_ns);
                    } else {
                        p.hear_robot_press(task);
                    }
                    let d = p.reaction_delay_ns();
                    self.think_at(t_ns + d);
                }
            },
            Event::EpisodeEnd { .. } | Event::Aborted { .. } => {
                self.due = None;
                self.holding = None;
            }
            _ => {}
        }
    }

    /// Fires the due action if it is due at `t_ns`.
    pub fn on_deadline(&mut self, task: &TaskGraph, t_ns: u64) -> Option<HumanOutput> {
        let (due_at, what) = self.due?;
        if t_ns < due_at || !self.view.is_some_and(|v| v.running) {
            return None;
        }
        self.due = None;
        match what {
            HumanDue::Release(kind) => {
                self.holding = None;
                let d = self.participant.act_delay_ns() / 2;
                self.think_at(t_ns + d);
                Some(HumanOutput::Release(kind))
            }
            HumanDue::Think => {
                let decision = self.participant.decide(task, t_ns);
                match decision.chosen {
                    None => {
                        let d = self.participant.recheck_delay_ns();
                        self.think_at(t_ns + d);
                        None
                    }
                    Some(HumanAction::Press(c)) => {
                        let d = self.participant.act_delay_ns();
                        self.think_at(t_ns + d);
                        Some(HumanOutput::Press(c, decision))
                    }
                    Some(HumanAction::Gather(kind)) => {
                        self.holding = Some(kind);
                        Some(HumanOutput::Hold(kind, decision))
                    }
                }
            }
        }
    }
}

/// What the arm does when its timer fires.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RobotOutput {
    MotionStart { target: Colour, duration_ns: u64 },
    Press(Colour),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum RobotDue {
    Move,
    Press(Colour),
}

/// The simulated arm: at its turn it picks an edge by its policy, moves, and presses.
#[derive(Debug, Clone)]
pub struct RobotAgent {
    policy: RobotPolicy,
    motion: MotionModel,
    rng: ChaCha8Rng,
    view: Option<WorldView>,
    due: Option<(u64, RobotDue)>,
    /// The filter's latest p_edge_known (for the belief-aware policy).
    belief: Vec<f64>,
}

impl RobotAgent {
    pub fn new(policy: RobotPolicy, motion: MotionModel, seed: u64) -> RobotAgent {
        RobotAgent {
            policy,
            motion,
            rng: ChaCha8Rng::seed_from_u64(seed),
            view: None,
            due: None,
            belief: Vec::new(),
        }
    }

    pub fn begin_episode(&mut self, task: &TaskGraph) {
        self.view = Some(WorldView::new(task));
        self.due = None;
        self.belief.clear();
    }

    /// The filter's latest estimate of which buttons the human knows (by edge index).
    pub fn observe_belief(&mut self, p_edge_known: &[f64]) {
        self.belief.clear();
        self.belief.extend_from_slice(p_edge_known);
    }

    pub fn policy(&self) -> RobotPolicy {
        self.policy
    }

    pub fn next_deadline(&self) -> Option<u64> {
        self.due.map(|(t, _)| t)
    }

    /// Reacts to one event of the stream.
    pub fn on_event(&mut self, task: &TaskGraph, t_ns: u64, event: &Event) {
        let Some(view) = self.view.as_mut() else {
            return;
        };
        view.apply(event);
        let view = *view;
        match event {
            Event::PreviewEnd | Event::Transition { .. } => {
                if view.running && task.actor_at(view.state) == Some(Actor::Robot) {
                    let d = self.motion.reaction_ms * 1_000_000;
                    self.due = Some((t_ns + d, RobotDue::Move));
                } else {
                    self.due = None;
                }
            }
            Event::EpisodeEnd { .. } | Event::Aborted { .. } => self.due = None,
            _ => {}
        }
    }

    /// Fires the due motion or press if it is due at `t_ns`.
    pub fn on_deadline(&mut self, task: &TaskGraph, t_ns: u64) -> Option<RobotOutput> {
        let (due_at, what) = self.due?;
        if t_ns < due_at {
            return None;
        }
        self.due = None;
        let view = self.view?;
        match what {
            RobotDue::Move => {
                let edge = self.policy.choose_with_belief(
                    task,
                    view.state,
                    &self.belief,
                    &mut self.rng,
                )?;
                let target = task.edge(edge).colour;
                let duration_ns = self.motion.duration_for(task, target);
                self.due = Some((t_ns + duration_ns, RobotDue::Press(target)));
                Some(RobotOutput::MotionStart {
                    target,
                    duration_ns,
                })
            }
            RobotDue::Press(colour) => Some(RobotOutput::Press(colour)),
        }
    }
}
