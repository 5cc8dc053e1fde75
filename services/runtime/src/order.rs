//! Events that wait for their episode's task. The task server publishes each episode's task
//! before its events, and inside one graph a consumer reads them in that order. Behind a bridge
//! (Zenoh) the two topics travel apart and may cross: an episode's first events can arrive
//! before its task. A consumer then holds them, and every event after them, in order, until the
//! task comes — or until a later episode's task has come, which says that this one's never will
//! (a process that joined during the episode) — and at most a bound of them.
//!
//! What happens to an event released without its task is the consumer's own: the services'
//! stream skips it and counts it, the launcher's watch counts it and loses its episode.

use std::collections::VecDeque;

use aware_interfaces::messages::TaskEventMsg;

/// The events of a stream waiting, in order, for their episode's task.
#[derive(Debug)]
pub struct TaskOrder {
    held: VecDeque<TaskEventMsg>,
    max: usize,
}

/// Whether the task of an episode has come, as a consumer knows it.
pub trait KnownTasks {
    /// The task of `participant`'s `episode` has come.
    fn has(&self, participant: u32, episode: u32) -> bool;
    /// The task of an episode after `participant`'s `episode` has come.
    fn has_later(&self, participant: u32, episode: u32) -> bool;
}

impl Default for TaskOrder {
    /// Holds at most twice a subscriber's buffer: a late joiner's whole history of events, and
    /// what follows it.
    fn default() -> TaskOrder {
        TaskOrder::new(2 * crate::BUFFER)
    }
}

impl TaskOrder {
    /// Holds at most `max` events; past that the oldest goes on without its task.
    pub fn new(max: usize) -> TaskOrder {
        TaskOrder {
            held: VecDeque::new(),
            max: max.max(1),
        }
    }

    /// How many events wait.
    pub fn waiting(&self) -> usize {
        self.held.len()
    }

    /// Puts `arrived` behind the events that wait.
    pub fn push(&mut self, arrived: impl IntoIterator<Item = TaskEventMsg>) {
        self.held.extend(arrived);
    }

    /// The oldest event, unless it must wait: its task has not come, nor a later episode's,
    /// and no more than the bound wait. While it waits, every event behind it does.
    pub fn next_ready(&mut self, tasks: &impl KnownTasks) -> Option<TaskEventMsg> {
        let e = self.held.front()?;
        let (p, k) = (e.participant, e.episode);
        if !tasks.has(p, k) && !tasks.has_later(p, k) && self.held.len() <= self.max {
            return None;
        }
        self.held.pop_front()
    }

    /// Every event that waits, task or not (the stream ended), in order.
    pub fn release(&mut self) -> impl Iterator<Item = TaskEventMsg> + '_ {
        self.held.drain(..)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Tasks known by (participant, episode).
    struct Known(Vec<(u32, u32)>);

    impl KnownTasks for Known {
        fn has(&self, p: u32, k: u32) -> bool {
            self.0.contains(&(p, k))
        }
        fn has_later(&self, p: u32, k: u32) -> bool {
            self.0.iter().any(|&x| x > (p, k))
        }
    }

    fn event(seq: u64, episode: u32) -> TaskEventMsg {
        TaskEventMsg {
            seq,
            participant: 1,
            episode,
            ..TaskEventMsg::default()
        }
    }

    fn passed(order: &mut TaskOrder, arrived: Vec<TaskEventMsg>, known: &Known) -> Vec<u64> {
        order.push(arrived);
        std::iter::from_fn(|| order.next_ready(known))
            .map(|e| e.seq)
            .collect()
    }

    #[test]
    fn events_wait_in_order_for_their_task_and_go_on_when_it_or_a_later_one_comes() {
        let mut order = TaskOrder::new(16);
        // Episode 0's events before its task: all wait, the later ones behind the first.
        let none = Known(vec![]);
        assert!(passed(&mut order, vec![event(0, 0), event(1, 0)], &none).is_empty());
        assert_eq!(order.waiting(), 2);
        let first = Known(vec![(1, 0)]);
        assert_eq!(passed(&mut order, vec![event(2, 0)], &first), [0, 1, 2]);
        // Episode 1's task never comes; once episode 2's has, its events go on (the
        // consumer's to skip), and episode 2's follow in order.
        assert!(passed(&mut order, vec![event(3, 1)], &first).is_empty());
        let later = Known(vec![(1, 0), (1, 2)]);
        assert_eq!(passed(&mut order, vec![event(4, 2)], &later), [3, 4]);
        assert_eq!(order.waiting(), 0);
    }

    #[test]
    fn past_the_bound_the_oldest_goes_on_first_and_the_rest_stay_in_order() {
        let mut order = TaskOrder::new(2);
        let none = Known(vec![]);
        assert!(passed(&mut order, vec![event(0, 0), event(1, 0)], &none).is_empty());
        assert_eq!(passed(&mut order, vec![event(2, 0)], &none), [0]);
        assert_eq!(order.release().map(|e| e.seq).collect::<Vec<_>>(), [1, 2]);
    }
}
