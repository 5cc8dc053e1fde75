//! Arm motion: the simulated UR5. At the robot's turn it picks one of its edges by the robot
//! policy (uniform random, seeded), publishes the motion start with its target, and presses
//! after the motion time of the button's place on its board (the core's `MotionModel`). With
//! the belief-aware policy (`[experiment.session] robot = "belief_aware"`) it also follows the
//! filter's estimate, and at a branch takes the one the human most probably knows.
//!
//! [`Arm`] is the step (the participants' arms and their timers, without ports or clock);
//! [`run`] is its glue.

use aware_core::RobotPolicy;
use aware_core::agent::RobotAgent;
use aware_core::experiment::{ExperimentConfig, robot_seed};
use aware_interfaces::messages::*;
use aware_interfaces::services::{ARM_MOTION, BELIEF_ESTIMATE, TASK_EVENTS, TASK_GRAPH};
use aware_runtime::{
    Audience, Cast, Exit, NoSettings, Ports, Process, ProcessDef, ProcessError, RuntimeError,
    ServiceArgs, ServiceFile, StreamItem, announce_ready, fire_due, run_loop,
};

/// The arm in the process table.
pub const PROCESS: ProcessDef = ProcessDef::new::<ArmProcess>("arm", "the simulated arm");

/// The process: [`Arm`] behind its ports.
#[derive(Debug)]
pub struct ArmProcess;

/// Whether the arm of `experiment` follows the filter's estimate.
fn follows_the_filter(experiment: &ExperimentConfig) -> bool {
    experiment.session.robot == RobotPolicy::BeliefAware
}

impl Process for ArmProcess {
    /// The arm has no settings of its own yet.
    type Settings = NoSettings;

    fn ports(config: &ServiceFile<NoSettings>) -> Ports {
        let ports = Ports::default()
            .publishes(ARM_MOTION)
            .needs(TASK_GRAPH)
            .needs(TASK_EVENTS);
        // Only the belief-aware arm listens to the filter (every listener is woken by every
        // sample).
        if follows_the_filter(&config.experiment) {
            ports.subscribes(BELIEF_ESTIMATE)
        } else {
            ports
        }
    }

    fn run(args: &ServiceArgs, config: ServiceFile<NoSettings>) -> Result<Exit, ProcessError> {
        Ok(run(args, &config.experiment)?)
    }
}

/// The arms of the experiment's participants (each its own seeded robot stream); the arm of
/// the running episode moves.
#[derive(Debug)]
pub struct Arm {
    arms: Cast<RobotAgent>,
    seq: u64,
}

impl Arm {
    pub fn new(experiment: &ExperimentConfig) -> Arm {
        let session = &experiment.session;
        let arms = experiment.population().into_iter().map(|p| {
            let seed = robot_seed(experiment.seed, p.id);
            let agent = RobotAgent::new(session.robot, session.motion.clone(), seed);
            (p.id, agent)
        });
        Arm {
            // Each arm follows its own participant's events, whichever episode runs.
            arms: Cast::new(arms, Audience::Own),
            seq: 0,
        }
    }

    /// One event of the stream.
    pub fn on_event(&mut self, item: &StreamItem<'_>) {
        self.arms.on_event(item);
    }

    /// The filter's estimate of which buttons the human knows; one of another task (its edges
    /// do not match) is ignored.
    pub fn on_estimate(&mut self, m: &BeliefEstimateMsg) {
        if let Some((arm, task)) = self.arms.running()
            && m.p_edge_known.len() == task.edges().len()
        {
            arm.observe_belief(&m.p_edge_known);
        }
    }

    /// The running arm takes up its part at `now` after catching up on the stream.
    pub fn rejoin(&mut self, now: u64) {
        self.arms.rejoin(now);
    }

    /// When the running arm's next motion or press is due.
    pub fn next_deadline(&self) -> Option<u64> {
        self.arms.next_deadline()
    }

    /// Fires the running arm's timer at `now`: a motion start or a press.
    pub fn on_deadline(&mut self, now: u64) -> Option<RobotMotionMsg> {
        let out = self.arms.on_deadline(now)?;
        self.seq += 1;
        Some(RobotMotionMsg {
            seq: self.seq - 1,
            t_ns: now,
            ..(&out).into()
        })
    }
}

/// Runs the arm until a signal arrives.
pub fn run(args: &ServiceArgs, config: &ExperimentConfig) -> Result<Exit, RuntimeError> {
    let clock = args.clock();
    let rt = args.runtime()?;
    let graphs = rt.subscriber(TASK_GRAPH)?;
    let events = rt.subscriber(TASK_EVENTS)?;
    let motion = rt.publisher(ARM_MOTION)?;
    let estimates = if follows_the_filter(config) {
        Some(rt.subscriber(BELIEF_ESTIMATE)?)
    } else {
        None
    };
    // Restarted: what was stamped before it says it is ready is the past, to catch up on.
    let mut stream = args.episode_stream();
    let _ready = announce_ready(&rt)?;
    let mut arm = Arm::new(config);
    let mut listeners = vec![graphs.listener(), events.listener()];
    listeners.extend(estimates.as_ref().map(|e| e.listener()));
    run_loop(&listeners, || {
        stream.feed(&graphs, &events, |item| {
            arm.on_event(&item);
            Ok(())
        })?;
        // Restarted during an episode: the arm goes on from where the stream stands.
        if stream.rejoined() {
            arm.rejoin(clock.now_ns());
        }
        if let Some(estimates) = &estimates {
            // The latest estimate is the one that counts.
            let mut latest = None;
            estimates.drain(|m| latest = Some(m.clone()))?;
            if let Some(m) = latest {
                arm.on_estimate(&m);
            }
        }
        fire_due(
            &clock,
            &mut arm,
            Arm::next_deadline,
            Arm::on_deadline,
            |msg, _| motion.send(msg),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use aware_core::agent::RobotOutput;
    use aware_core::generate::{TaskGenConfig, generate_task};
    use aware_core::rules::Event;
    use aware_core::task::Actor;

    /// One participant's experiment, and a task whose first turn is the robot's.
    fn robot_first() -> (ExperimentConfig, aware_core::task::TaskGraph) {
        let experiment = ExperimentConfig {
            participants: 1,
            ..Default::default()
        };
        let task = (1..)
            .map(|seed| generate_task(seed, &TaskGenConfig::default()).unwrap())
            .find(|t| t.actor_at(t.start()) == Some(Actor::Robot))
            .unwrap();
        (experiment, task)
    }

    #[test]
    fn a_restarted_arm_ends_a_started_motion_with_its_press_or_moves_at_its_turn() {
        let (experiment, task) = robot_first();
        let item = |seq, t_ns, event| StreamItem::new((1, 0), &task, seq, t_ns, event);
        let s = 1_000_000_000;
        let caught_up = |events: &[Event]| {
            let mut arm = Arm::new(&experiment);
            for (i, e) in events.iter().enumerate() {
                arm.on_event(&item(i as u64, i as u64 * s, *e));
            }
            arm.rejoin(10 * s);
            arm
        };
        let target = task.edges()[0].colour;
        let mut arm = caught_up(&[
            Event::PreviewStart,
            Event::PreviewEnd,
            Event::RobotMotionStart {
                target,
                duration_ns: s,
            },
        ]);
        assert_eq!(arm.next_deadline(), Some(10 * s), "the press at once");
        let press = arm.on_deadline(10 * s).unwrap();
        assert_eq!(
            RobotOutput::try_from(&press),
            Ok(RobotOutput::Press(target))
        );
        // No motion yet: it moves after its reaction, from now.
        let mut arm = caught_up(&[Event::PreviewStart, Event::PreviewEnd]);
        let due = arm.next_deadline().unwrap();
        assert!(due > 10 * s);
        assert!(matches!(
            RobotOutput::try_from(&arm.on_deadline(due).unwrap()),
            Ok(RobotOutput::MotionStart { .. })
        ));
        // In the preview: nothing until its end.
        let arm = caught_up(&[Event::PreviewStart]);
        assert_eq!(arm.next_deadline(), None);
    }

    #[test]
    fn at_its_turn_the_arm_moves_then_presses_its_target() {
        let (experiment, task) = robot_first();
        let mut arm = Arm::new(&experiment);
        let item = |seq, t_ns, event| StreamItem::new((1, 0), &task, seq, t_ns, event);
        arm.on_event(&item(0, 0, Event::PreviewStart));
        assert_eq!(arm.next_deadline(), None, "still in the preview");
        arm.on_event(&item(1, 3_000_000_000, Event::PreviewEnd));
        let due = arm.next_deadline().unwrap();
        assert!(due > 3_000_000_000, "after its reaction time");
        let start = arm.on_deadline(due).unwrap();
        let Ok(RobotOutput::MotionStart {
            target,
            duration_ns,
        }) = RobotOutput::try_from(&start)
        else {
            panic!("a motion first: {start:?}");
        };
        assert_eq!((start.seq, start.t_ns), (0, due));
        assert_eq!(arm.next_deadline(), Some(due + duration_ns));
        let press = arm.on_deadline(due + duration_ns).unwrap();
        assert_eq!(
            RobotOutput::try_from(&press),
            Ok(RobotOutput::Press(target))
        );
        assert_eq!(press.seq, 1);
        // An estimate of another task is ignored, not a panic.
        arm.on_estimate(&BeliefEstimateMsg::default());
    }
}
