//! Arm motion: the simulated UR5. At the robot's turn it picks one of its edges by the robot
//! policy (uniform random, seeded), publishes the motion start with its target, and presses
//! after the motion time of the button's place on its board (the core's `MotionModel`). With
//! the belief-aware policy (`[experiment.session] robot = "belief_aware"`) it also follows the
//! filter's estimate, and at a branch takes the one the human most probably knows.

use std::collections::BTreeMap;

use aware_core::RobotPolicy;
use aware_core::agent::RobotAgent;
use aware_core::experiment::{ExperimentConfig, robot_seed};
use aware_core::rules::Event;
use aware_core::task::TaskGraph;
use aware_interfaces::messages::*;
use aware_interfaces::services;
use aware_runtime::{
    EpisodeStream, Exit, Next, RuntimeError, ServiceArgs, announce_ready, fire_due, run_loop,
};

#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default)]
    experiment: ExperimentConfig,
    /// The arm has no settings of its own yet; an empty table is accepted.
    #[serde(default, rename = "process")]
    _process: toml::Table,
}

/// Runs the arm until a signal arrives.
pub fn run(args: &ServiceArgs) -> Result<Exit, RuntimeError> {
    let file: File = args.parse()?;
    let config = file.experiment;
    let clock = args.clock();
    let rt = args.runtime()?;
    let graphs = rt.subscriber(services::TASK_GRAPH)?;
    let events = rt.subscriber(services::TASK_EVENTS)?;
    let motion = rt.publisher(services::ARM_MOTION)?;
    // Only the belief-aware arm listens to the filter (every listener is woken by every sample).
    let estimates = if config.session.robot == RobotPolicy::BeliefAware {
        Some(rt.subscriber(services::BELIEF_ESTIMATE)?)
    } else {
        None
    };
    let _ready = announce_ready(&rt)?;
    let mut arms: BTreeMap<u32, RobotAgent> = config
        .population()
        .iter()
        .map(|p| {
            let agent = RobotAgent::new(
                config.session.robot,
                config.session.motion.clone(),
                robot_seed(config.seed, p.id),
            );
            (p.id, agent)
        })
        .collect();
    let mut stream = EpisodeStream::default();
    let mut current: Option<(u32, TaskGraph)> = None;
    let mut seq = 0u64;
    let mut listeners = vec![graphs.listener(), events.listener()];
    listeners.extend(estimates.as_ref().map(|e| e.listener()));
    run_loop(&listeners, || {
        stream.feed(&graphs, &events, |item| {
            let Some(arm) = arms.get_mut(&item.participant) else {
                return;
            };
            if matches!(item.event, Event::PreviewStart) {
                arm.begin_episode(item.task);
                current = Some((item.participant, item.task.clone()));
            }
            arm.on_event(item.task, item.t_ns, &item.event);
        })?;
        let Some((pid, task)) = &current else {
            return Ok(Next::Wait(None));
        };
        let Some(arm) = arms.get_mut(pid) else {
            return Ok(Next::Wait(None));
        };
        if let Some(estimates) = &estimates {
            // The latest estimate is the one that counts.
            let mut latest = None;
            estimates.drain(|m| latest = Some(m.p_edge_known.clone()))?;
            if let Some(p) = latest
                && p.len() == task.edges().len()
            {
                arm.observe_belief(&p);
            }
        }
        fire_due(
            &clock,
            arm,
            |a| a.next_deadline(),
            |a, now| a.on_deadline(task, now),
            |out, now| {
                motion.send(RobotMotionMsg {
                    seq,
                    t_ns: now,
                    ..(&out).into()
                })?;
                seq += 1;
                Ok(())
            },
        )
    })
}
