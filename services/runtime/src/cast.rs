//! The simulated agents of a process, one per participant (the board's participants, the arm's
//! robots): the stream's episodes say whose turn it is, and the agent of the running episode's
//! participant acts on its timers.

use std::collections::BTreeMap;

use aware_core::agent::{HumanAgent, HumanOutput, RobotAgent, RobotOutput};
use aware_core::rules::Event;
use aware_core::task::TaskGraph;

use crate::StreamItem;

/// A simulated agent driven by the stream and its own timers.
pub trait Agent {
    type Output;
    fn begin_episode(&mut self, task: &TaskGraph);
    fn on_event(&mut self, task: &TaskGraph, t_ns: u64, event: &Event);
    fn next_deadline(&self) -> Option<u64>;
    fn on_deadline(&mut self, task: &TaskGraph, t_ns: u64) -> Option<Self::Output>;
    /// Takes up its part at `t_ns` after catching up on the stream (its process restarted).
    fn rejoin(&mut self, task: &TaskGraph, t_ns: u64);
}

macro_rules! agent {
    ($($ty:ty => $out:ty),*) => {
        $(impl Agent for $ty {
            type Output = $out;
            fn begin_episode(&mut self, task: &TaskGraph) {
                <$ty>::begin_episode(self, task)
            }
            fn on_event(&mut self, task: &TaskGraph, t_ns: u64, event: &Event) {
                <$ty>::on_event(self, task, t_ns, event)
            }
            fn next_deadline(&self) -> Option<u64> {
                <$ty>::next_deadline(self)
            }
            fn on_deadline(&mut self, task: &TaskGraph, t_ns: u64) -> Option<$out> {
                <$ty>::on_deadline(self, task, t_ns)
            }
            fn rejoin(&mut self, task: &TaskGraph, t_ns: u64) {
                <$ty>::rejoin(self, task, t_ns)
            }
        })*
    };
}

agent!(HumanAgent => HumanOutput, RobotAgent => RobotOutput);

/// Which agents take in an event of the stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Audience {
    /// Only the running episode's participant (a late event of the last one is not for it).
    Running,
    /// The agent of the event's participant, whichever episode runs.
    Own,
}

/// One agent per participant, and the running episode's.
#[derive(Debug)]
pub struct Cast<A> {
    agents: BTreeMap<u32, A>,
    running: Option<(u32, TaskGraph)>,
    audience: Audience,
}

impl<A: Agent> Cast<A> {
    pub fn new(agents: impl IntoIterator<Item = (u32, A)>, audience: Audience) -> Cast<A> {
        Cast {
            agents: agents.into_iter().collect(),
            running: None,
            audience,
        }
    }

    /// One event of the stream: an episode's start makes its participant the running one.
    pub fn on_event(&mut self, item: &StreamItem<'_>) {
        let Some(agent) = self.agents.get_mut(&item.participant) else {
            return;
        };
        if matches!(item.event, Event::PreviewStart) {
            agent.begin_episode(item.task);
            self.running = Some((item.participant, item.task.clone()));
        }
        let running = self
            .running
            .as_ref()
            .is_some_and(|(p, _)| *p == item.participant);
        if running || self.audience == Audience::Own {
            agent.on_event(item.task, item.t_ns, &item.event);
        }
    }

    /// The running episode's agent and its task.
    pub fn running(&mut self) -> Option<(&mut A, &TaskGraph)> {
        let (pid, task) = self.running.as_ref()?;
        Some((self.agents.get_mut(pid)?, task))
    }

    /// When the running agent's next timer fires.
    pub fn next_deadline(&self) -> Option<u64> {
        let (pid, _) = self.running.as_ref()?;
        self.agents.get(pid)?.next_deadline()
    }

    /// The running agent takes up its part at `t_ns` (after catching up on the stream).
    pub fn rejoin(&mut self, t_ns: u64) {
        if let Some((pid, task)) = self.running.as_ref()
            && let Some(agent) = self.agents.get_mut(pid)
        {
            agent.rejoin(task, t_ns);
        }
    }

    /// Fires the running agent's timer at `t_ns`.
    pub fn on_deadline(&mut self, t_ns: u64) -> Option<A::Output> {
        let (agent, task) = self.running()?;
        agent.on_deadline(task, t_ns)
    }
}
