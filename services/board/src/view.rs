//! What the person at the board is told, as one list of updates that every front end (the
//! line protocol, the web page) renders its own way: each episode's task and boards as it
//! begins, the screen with the edge actually taken into its state, the robot's press (the
//! sound), a mistake (the buzz), what an intervention shows, the episode's end or abort.
//!
//! Fed by the task graphs, the event stream and the screens, in that order within a step: the
//! task server publishes a task before its events and an event before the screen it causes.

use std::collections::BTreeMap;

use aware_core::rules::{Event, GatherKind, Screen};
use aware_core::task::{Colour, EdgeId, TaskGraph};
use aware_interfaces::messages::{MessageError, ScreenMsg, TaskEventMsg, TaskGraphMsg};

/// One thing to tell the person.
#[derive(Debug, Clone, PartialEq)]
pub enum Update {
    /// An episode begins (its preview): its task, with both boards.
    EpisodeStart {
        participant: u32,
        episode: u32,
        task: TaskGraph,
    },
    /// The screen changed; `edge` is the edge taken into its state (`None` before the first).
    Screen {
        screen: Screen,
        edge: Option<EdgeId>,
    },
    /// The person pressed a colour button (the press the rules saw).
    Pressed { colour: Colour },
    /// The robot pressed a button: the sound.
    Sound,
    /// A press that was not a transition: the buzz.
    Buzz,
    /// An intervention: the robot shows the display of `kind` (the screen update follows).
    Shown(GatherKind),
    EpisodeEnd {
        participant: u32,
        episode: u32,
        mistakes: u32,
        duration_ns: u64,
        score: f64,
    },
    /// The session ended before the episode's goal.
    Aborted {
        participant: u32,
        episode: u32,
        mistakes: u32,
        duration_ns: u64,
    },
}

/// The board's view of the session: the tasks announced and the running episode's last edge.
#[derive(Debug, Default)]
pub struct View {
    tasks: BTreeMap<(u32, u32), TaskGraph>,
    running: Option<(u32, u32)>,
    last_edge: Option<EdgeId>,
}

impl View {
    /// A task graph of the stream (before its episode's events).
    pub fn on_graph(&mut self, g: &TaskGraphMsg) -> Result<(), MessageError> {
        let task = g.to_task()?;
        self.tasks.insert((g.participant, g.episode), task);
        Ok(())
    }

    /// The task of the running episode, if its graph arrived.
    pub fn task(&self) -> Option<&TaskGraph> {
        self.tasks.get(&self.running?)
    }

    /// One event of the stream: what to tell, if anything.
    pub fn on_event(&mut self, e: &TaskEventMsg) -> Result<Option<Update>, MessageError> {
        let at = (e.participant, e.episode);
        Ok(Some(match e.to_event()? {
            Event::PreviewStart => {
                self.running = Some(at);
                self.last_edge = None;
                // Only the running episode's task is needed from now on.
                self.tasks.retain(|&k, _| k >= at);
                let Some(task) = self.tasks.get(&at) else {
                    return Ok(None);
                };
                Update::EpisodeStart {
                    participant: e.participant,
                    episode: e.episode,
                    task: task.clone(),
                }
            }
            Event::Transition { edge, .. } => {
                self.last_edge = Some(edge);
                return Ok(None);
            }
            Event::HumanPress { colour } => Update::Pressed { colour },
            Event::RobotPress { .. } => Update::Sound,
            Event::Mistake { .. } => Update::Buzz,
            Event::Shown { kind } => Update::Shown(kind),
            Event::EpisodeEnd {
                mistakes,
                duration_ns,
                score,
            } => Update::EpisodeEnd {
                participant: e.participant,
                episode: e.episode,
                mistakes,
                duration_ns,
                score,
            },
            Event::Aborted {
                mistakes,
                duration_ns,
            } => Update::Aborted {
                participant: e.participant,
                episode: e.episode,
                mistakes,
                duration_ns,
            },
            _ => return Ok(None),
        }))
    }

    /// A screen update, with the edge taken into its state.
    pub fn on_screen(&self, s: &ScreenMsg) -> Result<Update, MessageError> {
        let screen = Screen::try_from(s)?;
        // The edge must end in the screen's state (the preview's screen has none).
        let edge = self
            .last_edge
            .filter(|&e| self.task().is_some_and(|t| t.edge(e).to == screen.state));
        Ok(Update::Screen { screen, edge })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aware_core::rules::ScreenContent;
    use aware_core::task::{Actor, StateId};

    #[test]
    fn an_episode_start_carries_its_task_and_a_screen_its_taken_edge() {
        let task =
            aware_core::generate::generate_task(5, &aware_core::generate::TaskGenConfig::default())
                .unwrap();
        let mut view = View::default();
        view.on_graph(&TaskGraphMsg::from_task(1, 0, &task).unwrap())
            .unwrap();
        let start = TaskEventMsg::from_event(0, 0, 1, 0, &Event::PreviewStart);
        assert_eq!(
            view.on_event(&start).unwrap(),
            Some(Update::EpisodeStart {
                participant: 1,
                episode: 0,
                task: task.clone()
            })
        );
        let first = task.outgoing(task.start())[0];
        let e = *task.edge(first);
        let moved = Event::Transition {
            edge: first,
            from: e.from,
            to: e.to,
            actor: e.actor,
        };
        assert_eq!(
            view.on_event(&TaskEventMsg::from_event(1, 0, 1, 0, &moved))
                .unwrap(),
            None
        );
        let screen = Screen {
            content: ScreenContent::State,
            state: e.to,
            turn: task.actor_at(e.to),
            last_colour: Some(e.colour),
            next_colours: vec![],
            robot_target: None,
        };
        let Update::Screen { edge, .. } = view.on_screen(&(&screen).into()).unwrap() else {
            panic!("a screen");
        };
        assert_eq!(edge, Some(first));
        // A screen of another state has no edge into it.
        let other = Screen {
            state: StateId(task.goal().0),
            turn: Some(Actor::Human),
            ..screen
        };
        let Update::Screen { edge, .. } = view.on_screen(&(&other).into()).unwrap() else {
            panic!("a screen");
        };
        assert_eq!(edge, None);
    }
}
