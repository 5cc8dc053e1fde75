//! The belief on the task, drawn as `aware plot` draws the paper's Fig. 4 (node size: the
//! believed state; hollow: a button the human probably does not know; thick ring: the true
//! state), as an image channel of the view. [`Figure`] is fed the graph's messages and draws
//! the latest estimate on the running episode's task when asked, at most once per interval
//! (the view's `figure_ms`), so that a fast stream costs the view's core a bounded share.

use std::time::{Duration, Instant};

use aware_core::rules::Event;
use aware_core::task::{StateId, TaskGraph};
use aware_figures::{Rasteriser, Snapshot, belief_lines, belief_snapshot};
use aware_interfaces::messages::{
    ActionPredictionMsg, BeliefEstimateMsg, TaskEventMsg, TaskGraphMsg,
};

/// The drawing's size in pixels.
pub const SIZE: (u32, u32) = (1100, 520);

/// What the drawing needs of the stream, and when it last drew.
#[derive(Debug)]
pub struct Figure {
    task: Option<TaskGraph>,
    participant: u32,
    episode: u32,
    true_state: StateId,
    /// The last event: its number and its kind's name.
    last_event: Option<(u64, &'static str)>,
    estimate: Option<BeliefEstimateMsg>,
    prediction: Option<ActionPredictionMsg>,
    /// A new estimate since the last drawing.
    fresh: bool,
    every: Duration,
    drawn_at: Option<Instant>,
    raster: Rasteriser,
}

impl Figure {
    /// A drawing at most `every` (a person watches; a drawing takes milliseconds).
    pub fn new(every: Duration) -> Figure {
        Figure {
            task: None,
            participant: 0,
            episode: 0,
            true_state: StateId(0),
            last_event: None,
            estimate: None,
            prediction: None,
            fresh: false,
            every,
            drawn_at: None,
            raster: Rasteriser::new(),
        }
    }

    /// A task of the session (the next episode's): a malformed one is said and not drawn.
    pub fn task(&mut self, m: &TaskGraphMsg) -> Result<(), String> {
        let task = m
            .to_task()
            .map_err(|e| format!("a task that cannot be drawn: {e}"))?;
        self.true_state = task.start();
        self.task = Some(task);
        self.estimate = None;
        self.fresh = false;
        Ok(())
    }

    pub fn event(&mut self, m: &TaskEventMsg) {
        let Ok(event) = m.to_event() else { return };
        match event {
            Event::PreviewStart => {
                if let Some(task) = &self.task {
                    self.true_state = task.start();
                }
                self.estimate = None;
            }
            Event::Transition { to, .. } => self.true_state = to,
            _ => {}
        }
        self.participant = m.participant;
        self.episode = m.episode;
        self.last_event = Some((m.seq, event.kind_name()));
    }

    pub fn estimate(&mut self, m: &BeliefEstimateMsg) {
        self.estimate = Some(m.clone());
        self.fresh = true;
    }

    pub fn prediction(&mut self, m: &ActionPredictionMsg) {
        self.prediction = Some(*m);
    }

    /// A PNG of the belief now, if there is a new estimate on a known task and the last
    /// drawing is at least the interval old (`now`).
    pub fn draw(&mut self, now: Instant) -> Option<Result<Vec<u8>, String>> {
        if !self.fresh || self.drawn_at.is_some_and(|t| now - t < self.every) {
            return None;
        }
        let (task, est) = (self.task.as_ref()?, self.estimate.as_ref()?);
        // An estimate of another task (the last episode's, arriving late) is not drawn on this one.
        if est.p_state.len() != task.n_states() || est.p_edge_known.len() != task.edges().len() {
            self.fresh = false;
            return None;
        }
        self.fresh = false;
        self.drawn_at = Some(now);
        let p_action = self
            .prediction
            .filter(|p| p.seq == est.seq)
            .map(|p| p.p_action);
        let event = match self.last_event {
            Some((seq, kind)) if seq == est.seq => format!("event {seq} ({kind})"),
            _ => format!("event {}", est.seq),
        };
        let mut lines = belief_lines(
            est.alpha_s_mean,
            est.p_robot_known,
            &p_action.unwrap_or_default(),
        );
        if p_action.is_none() {
            lines.truncate(1);
        }
        let snap = Snapshot {
            task,
            p_state: &est.p_state,
            p_edge_known: &est.p_edge_known,
            true_state: self.true_state,
            title: format!(
                "participant {}, episode {}: belief after {event}",
                self.participant, self.episode
            ),
            lines,
        };
        Some(
            belief_snapshot(&snap, SIZE.0, SIZE.1)
                .and_then(|svg| self.raster.png(&svg))
                .map_err(|e| format!("the belief's drawing failed: {e}")),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aware_interfaces::messages::Vector;

    fn estimate(seq: u64, task: &TaskGraph, at: usize) -> BeliefEstimateMsg {
        let mut m = BeliefEstimateMsg {
            seq,
            alpha_s_mean: 0.8,
            ..Default::default()
        };
        for s in 0..task.n_states() {
            let _ = m.p_state.push(if s == at { 1.0 } else { 0.0 });
        }
        for _ in task.edges() {
            let _ = m.p_edge_known.push(0.7);
        }
        m
    }

    const EVERY: Duration = Duration::from_millis(250);

    #[test]
    fn it_draws_each_new_estimate_of_the_running_task_at_most_once_per_interval() {
        let task = TaskGraph::single_press();
        let mut fig = Figure::new(EVERY);
        let t0 = Instant::now();
        // Nothing to draw before a task and an estimate.
        assert!(fig.draw(t0).is_none());
        fig.task(&TaskGraphMsg::from_task(1, 2, &task).unwrap())
            .unwrap();
        assert!(fig.draw(t0).is_none());
        let start = TaskEventMsg::from_event(0, 0, 1, 2, &Event::PreviewStart);
        fig.event(&start);
        fig.estimate(&estimate(0, &task, 0));
        let png = fig.draw(t0).unwrap().unwrap();
        assert_eq!(&png[1..4], b"PNG");
        // PNG's header: its width and height, big-endian, at bytes 16..24.
        let width = u32::from_be_bytes(png[16..20].try_into().unwrap());
        let height = u32::from_be_bytes(png[20..24].try_into().unwrap());
        assert_eq!((width, height), SIZE);
        // Drawn once; a new estimate waits for the interval.
        assert!(fig.draw(t0 + EVERY).is_none());
        fig.estimate(&estimate(1, &task, 1));
        assert!(fig.draw(t0 + EVERY / 2).is_none());
        assert!(fig.draw(t0 + EVERY).unwrap().is_ok());
        // An estimate of another task's size is not drawn on this one.
        let mut wrong = estimate(2, &task, 0);
        let _ = wrong.p_state.push(0.0);
        fig.estimate(&wrong);
        assert!(fig.draw(t0 + 3 * EVERY).is_none());
    }

    #[test]
    fn the_true_state_follows_the_transitions_and_restarts_with_the_episode() {
        let task = TaskGraph::single_press();
        let mut fig = Figure::new(EVERY);
        fig.task(&TaskGraphMsg::from_task(1, 2, &task).unwrap())
            .unwrap();
        let edge = task.edges()[0];
        let moved = TaskEventMsg::from_event(
            3,
            0,
            1,
            2,
            &Event::Transition {
                from: edge.from,
                to: edge.to,
                edge: aware_core::task::EdgeId(0),
                actor: edge.actor,
            },
        );
        fig.event(&moved);
        assert_eq!(fig.true_state, edge.to);
        assert_eq!(fig.last_event, Some((3, "transition")));
        fig.event(&TaskEventMsg::from_event(4, 0, 1, 3, &Event::PreviewStart));
        assert_eq!(fig.true_state, task.start());
        assert_eq!(fig.episode, 3);
    }
}
