//! The two simulated agents as reactive state machines over the sequenced event stream: the
//! [`HumanAgent`] (a simulated person of any model with its timing) and the [`RobotAgent`] (policy and
//! motion). Both only see what the stream says and what the screen would show, keep their own
//! timers in experiment time, and say what they do when a timer fires. The offline simulation
//! and the board and arm processes drive the very same code.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::people::AnyPerson;
pub use crate::person::WorldView;
use crate::person::{BeliefSnapshot, Decision, Delay, Person};
use crate::robot::RobotPolicy;
use crate::rules::{Event, GatherKind, HumanAction, MotionModel};
use crate::task::{Actor, Colour, TaskGraph};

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
    person: AnyPerson,
    view: Option<WorldView>,
    due: Option<(u64, HumanDue)>,
    holding: Option<GatherKind>,
}

impl HumanAgent {
    pub fn new(person: AnyPerson) -> HumanAgent {
        HumanAgent {
            person,
            view: None,
            due: None,
            holding: None,
        }
    }

    /// A new episode of `task` begins (before its first event).
    pub fn begin_episode(&mut self, task: &TaskGraph) {
        self.person.begin_episode(task);
        self.view = Some(WorldView::new(task));
        self.due = None;
        self.holding = None;
    }

    /// When the next action is due, in experiment time.
    pub fn next_deadline(&self) -> Option<u64> {
        self.due.map(|(t, _)| t)
    }

    /// The participant's belief now (what a SAGAT probe would find).
    pub fn belief(&self, t_ns: u64) -> BeliefSnapshot {
        self.person.snapshot(t_ns)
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

    /// Reacts to one event of the stream: the person perceives it, then its timing follows
    /// (when it thinks next, when it releases a gathering button).
    pub fn on_event(&mut self, task: &TaskGraph, t_ns: u64, event: &Event) {
        let Some(view) = self.view.as_mut() else {
            return;
        };
        view.apply(event);
        let view = *view;
        self.person.perceive(task, &view, t_ns, event);
        match *event {
            Event::PreviewEnd => {
                let d = self.person.delay_ns(Delay::Act);
                self.think_at(t_ns + d);
            }
            Event::GatherDisplay { kind } if self.holding == Some(kind) => {
                let d = self.person.delay_ns(Delay::Read(kind));
                self.due = Some((t_ns + d, HumanDue::Release(kind)));
            }
            // An intervention: the information appears without being asked for; the
            // participant takes it in and thinks again after a reaction.
            Event::Shown { .. } if self.holding.is_none() => {
                let d = self.person.delay_ns(Delay::Reaction);
                self.think_at(t_ns + d);
            }
            Event::Transition {
                actor: Actor::Robot,
                ..
            } => {
                let d = self.person.delay_ns(Delay::Reaction);
                self.think_at(t_ns + d);
            }
            Event::EpisodeEnd { mistakes, .. } => {
                self.person.end_episode(task, mistakes);
                self.due = None;
                self.holding = None;
            }
            // The session ended under it (the person left): nothing more to do or learn.
            Event::Aborted { .. } => {
                self.due = None;
                self.holding = None;
            }
            _ => {}
        }
    }

    /// Takes up its part at `t_ns` after catching up on the episode from the stream (the
    /// board process was restarted during it): what it held is still held and is released
    /// once read; otherwise it thinks again after a reaction. In the preview it waits for the
    /// preview's end, as always.
    pub fn rejoin(&mut self, _task: &TaskGraph, t_ns: u64) {
        let Some(view) = self.view else {
            return;
        };
        self.due = None;
        self.holding = None;
        if !view.running {
            return;
        }
        match view.held {
            Some(kind) => {
                self.holding = Some(kind);
                // Not yet shown: the display's event sets the release, as it does live.
                if view.shown {
                    let d = self.person.delay_ns(Delay::Read(kind));
                    self.due = Some((t_ns + d, HumanDue::Release(kind)));
                }
            }
            None => {
                let d = self.person.delay_ns(Delay::Reaction);
                self.think_at(t_ns + d);
            }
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
                let d = self.person.delay_ns(Delay::Act) / 2;
                self.think_at(t_ns + d);
                Some(HumanOutput::Release(kind))
            }
            HumanDue::Think => {
                let decision: Decision = self.person.decide(task, t_ns);
                match decision.chosen {
                    None => {
                        let d = self.person.delay_ns(Delay::Recheck);
                        self.think_at(t_ns + d);
                        None
                    }
                    Some(HumanAction::Press(c)) => {
                        let d = self.person.delay_ns(Delay::Act);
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

    /// Takes up its part at `t_ns` after catching up on the episode from the stream (the arm
    /// process was restarted during it): at the robot's turn, a motion already started ends
    /// with its press at once; else it moves after its reaction.
    pub fn rejoin(&mut self, task: &TaskGraph, t_ns: u64) {
        let Some(view) = self.view else {
            return;
        };
        self.due = None;
        if !(view.running && task.actor_at(view.state) == Some(Actor::Robot)) {
            return;
        }
        self.due = Some(match view.robot_target {
            Some(target) => (t_ns, RobotDue::Press(target)),
            None => (t_ns + self.motion.reaction_ms * 1_000_000, RobotDue::Move),
        });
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
