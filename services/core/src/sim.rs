//! The offline experiment: a discrete-event simulation in virtual time (nothing sleeps) of
//! whole sessions, with the rules ([`Episode`]), the robot ([`RobotPolicy`] and its
//! [`crate::rules::MotionModel`]) and a [`Participant`] acting on what the screen and the
//! sounds tell it; and the same with the SA arbiter in the loop. The experiment's definition
//! and seeds are [`crate::experiment`]'s.

use crate::agent::{HumanAgent, HumanOutput, RobotAgent, RobotOutput};
use crate::belief::{BeliefFilter, FilterConfig};
use crate::experiment::{
    ParticipantSpec, SessionConfig, SessionTaskError, participant_seed, robot_seed, session_tasks,
};
use crate::person::Decision;
use crate::record::{EpisodeRecord, LoggedEvent};
use crate::robot::RobotPolicy;
use crate::rules::{Episode, Event, Rejected, TimedEvent};
use crate::sa::{Arbiter, ArbiterConfig};
use crate::task::{Actor, TaskGraph};

/// Why a simulation could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Task(#[from] SessionTaskError),
    /// An input the simulated agents made was refused: a bug in the agents, not in a user's data.
    #[error("participant {participant}, episode {episode}, t = {t_ns} ns: {source}")]
    Rejected {
        participant: u32,
        episode: usize,
        t_ns: u64,
        #[source]
        source: Rejected,
    },
}

/// Simulates the sessions of every participant, in order.
pub fn simulate(
    population: &[ParticipantSpec],
    config: &SessionConfig,
    seed: u64,
) -> Result<Vec<EpisodeRecord>, SimError> {
    let tasks = session_tasks(config, seed)?;
    let mut all = Vec::new();
    for spec in population {
        all.extend(simulate_participant(spec, config, seed, &tasks)?);
    }
    Ok(all)
}

/// Simulates one participant's session over `tasks`.
pub fn simulate_participant(
    spec: &ParticipantSpec,
    config: &SessionConfig,
    seed: u64,
    tasks: &[(u64, TaskGraph)],
) -> Result<Vec<EpisodeRecord>, SimError> {
    let mut human = HumanAgent::new(spec.params.person(participant_seed(seed, spec.id)));
    let mut robot = RobotAgent::new(
        config.robot,
        config.motion.clone(),
        robot_seed(seed, spec.id),
    );
    let mut t_ns = 0u64;
    let mut records = Vec::with_capacity(tasks.len());
    for (k, (task_seed, task)) in tasks.iter().enumerate() {
        let (events, timed_out, end_ns) = run_episode(
            config, task, t_ns, &mut human, &mut robot, None,
        )
        .map_err(|(t, source)| SimError::Rejected {
            participant: spec.id,
            episode: k,
            t_ns: t,
            source,
        })?;
        records.push(EpisodeRecord {
            participant: spec.id,
            index: k as u32,
            habituation: k < config.habituation_episodes,
            task_seed: *task_seed,
            task: task.clone(),
            start_ns: t_ns,
            events,
            timed_out,
        });
        t_ns = end_ns + config.episode_gap_ms * 1_000_000;
    }
    Ok(records)
}

/// The SA arbiter in the loop of simulated sessions (`aware ab`): the filter follows the
/// stream, the arbiter may intervene, the robot may use the filter's estimate, and the
/// participant's true belief is probed after every batch of events.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopConfig {
    pub filter: FilterConfig,
    pub arbiter: ArbiterConfig,
    /// The robot's policy in the loop (overrides the session's).
    pub robot: RobotPolicy,
}

impl Default for LoopConfig {
    fn default() -> Self {
        LoopConfig {
            filter: FilterConfig::default(),
            arbiter: ArbiterConfig::default(),
            robot: RobotPolicy::UniformRandom,
        }
    }
}

/// A SAGAT-style probe: what the participant truly knew, and what the arbiter thought.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Probe {
    pub t_ns: u64,
    /// Whether the participant knew its state, the next button(s), the robot's choice.
    pub truth: [bool; 3],
    /// The filter's probability of each.
    pub p_knows: [f64; 3],
    /// The arbiter's assessment: aware, and the probability that the choice has no regret.
    pub assessed_aware: bool,
    pub p_aware: f64,
    /// The filter's probability that the participant knows all three at once (SAGAT's
    /// "aware").
    pub p_all: f64,
}

impl Probe {
    /// Truly aware: it knew all three pieces.
    pub fn truly_aware(&self) -> bool {
        self.truth.iter().all(|&t| t)
    }
}

/// One episode of a closed-loop session.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopEpisode {
    pub record: EpisodeRecord,
    pub interventions: u32,
    pub probes: Vec<Probe>,
}

struct SaLoop {
    filter: BeliefFilter,
    arbiter: Arbiter,
    running: bool,
    interventions: u32,
    probes: Vec<Probe>,
}

impl SaLoop {
    /// After a batch of events: probe, let the robot see the estimate, maybe intervene.
    fn after_batch(
        &mut self,
        task: &TaskGraph,
        t_ns: u64,
        human: &HumanAgent,
        robot: &mut RobotAgent,
    ) -> Option<crate::rules::GatherKind> {
        if !self.running {
            return None;
        }
        let (a, show) = self.arbiter.step(&self.filter, t_ns, human.holding());
        let snap = human.belief(t_ns);
        let state = self.filter.true_state();
        let next: Vec<_> = task
            .outgoing(state)
            .iter()
            .copied()
            .filter(|&e| task.edge(e).actor == Actor::Human)
            .collect();
        let knows_next = next.is_empty()
            || next
                .iter()
                .any(|&e| snap.memory.iter().any(|&(m, _, c)| m == e && c > 0.5));
        let robot_target = self.filter.robot_target();
        let p = self.filter.p_knows();
        self.probes.push(Probe {
            t_ns,
            truth: [
                snap.mu_s == state,
                knows_next,
                robot_target.is_none() || snap.robot_target == robot_target,
            ],
            p_knows: [p[0].1, p[1].1, p[2].1],
            assessed_aware: a.aware,
            p_aware: a.p_aware,
            p_all: self.filter.p_aware(),
        });
        if robot.policy() == RobotPolicy::BeliefAware {
            robot.observe_belief(&self.filter.estimate().p_edge_known);
        }
        show
    }
}

/// Simulates the sessions of every participant with the SA arbiter in the loop.
pub fn simulate_closed_loop(
    population: &[ParticipantSpec],
    config: &SessionConfig,
    seed: u64,
    lc: &LoopConfig,
) -> Result<Vec<LoopEpisode>, SimError> {
    let tasks = session_tasks(config, seed)?;
    let mut all = Vec::new();
    for spec in population {
        let mut human = HumanAgent::new(spec.params.person(participant_seed(seed, spec.id)));
        let mut robot = RobotAgent::new(lc.robot, config.motion.clone(), robot_seed(seed, spec.id));
        let mut sa = SaLoop {
            filter: BeliefFilter::new(lc.filter.clone()),
            arbiter: Arbiter::new(lc.arbiter.clone()),
            running: false,
            interventions: 0,
            probes: Vec::new(),
        };
        let mut t_ns = 0u64;
        for (k, (task_seed, task)) in tasks.iter().enumerate() {
            sa.filter.start_episode_of(spec.id, task);
            sa.arbiter.start_episode();
            sa.interventions = 0;
            sa.probes.clear();
            let (events, timed_out, end_ns) =
                run_episode(config, task, t_ns, &mut human, &mut robot, Some(&mut sa)).map_err(
                    |(t, source)| SimError::Rejected {
                        participant: spec.id,
                        episode: k,
                        t_ns: t,
                        source,
                    },
                )?;
            all.push(LoopEpisode {
                record: EpisodeRecord {
                    participant: spec.id,
                    index: k as u32,
                    habituation: k < config.habituation_episodes,
                    task_seed: *task_seed,
                    task: task.clone(),
                    start_ns: t_ns,
                    events,
                    timed_out,
                },
                interventions: sa.interventions,
                probes: std::mem::take(&mut sa.probes),
            });
            t_ns = end_ns + config.episode_gap_ms * 1_000_000;
        }
    }
    Ok(all)
}

type RunResult = Result<(Vec<LoggedEvent>, bool, u64), (u64, Rejected)>;

/// One episode: the rules, the human and the robot, each woken at its next deadline (the
/// rules first on a tie, then the human, then the robot).
fn run_episode(
    config: &SessionConfig,
    task: &TaskGraph,
    t0: u64,
    human: &mut HumanAgent,
    robot: &mut RobotAgent,
    mut sa: Option<&mut SaLoop>,
) -> RunResult {
    let mut out = Vec::new();
    let mut log: Vec<LoggedEvent> = Vec::new();
    human.begin_episode(task);
    robot.begin_episode(task);
    let mut ep = Episode::start(task.clone(), config.rules.clone(), t0, &mut out);
    let deadline = t0 + config.max_episode_ms * 1_000_000;
    let mut decision: Option<Decision> = None;
    loop {
        // Hand the new events to the log and to both agents (and the arbiter's filter).
        let batch_end = out.last().map(|e| e.t_ns);
        for TimedEvent { t_ns, event } in out.drain(..) {
            let is_action = matches!(event, Event::HumanPress { .. } | Event::GatherStart { .. });
            human.on_event(task, t_ns, &event);
            robot.on_event(task, t_ns, &event);
            if let Some(l) = sa.as_deref_mut() {
                l.filter.update(t_ns, &event);
                match event {
                    Event::PreviewEnd => l.running = true,
                    Event::EpisodeEnd { .. } => l.running = false,
                    _ => {}
                }
            }
            log.push(LoggedEvent {
                t_ns,
                event,
                decision: if is_action { decision.take() } else { None },
            });
        }
        if ep.is_done() {
            let end = log.last().map_or(t0, |e| e.t_ns);
            return Ok((log, false, end));
        }
        if let (Some(l), Some(t)) = (sa.as_deref_mut(), batch_end)
            && let Some(kind) = l.after_batch(task, t, human, robot)
            && ep.show(t, kind, &mut out).is_ok()
        {
            l.interventions += 1;
            continue;
        }
        let next = [
            ep.next_deadline(),
            human.next_deadline(),
            robot.next_deadline(),
        ];
        let Some(t) = next.iter().flatten().copied().min() else {
            return Ok((log, true, deadline));
        };
        if t >= deadline {
            return Ok((log, true, deadline));
        }
        if next[0] == Some(t) {
            ep.advance(t, &mut out);
        } else if next[1] == Some(t) {
            match human.on_deadline(task, t) {
                Some(HumanOutput::Press(colour, d)) => {
                    decision = Some(d);
                    ep.human_press(t, colour, &mut out).map_err(|e| (t, e))?;
                }
                Some(HumanOutput::Hold(kind, d)) => {
                    decision = Some(d);
                    ep.gather_start(t, kind, &mut out).map_err(|e| (t, e))?;
                }
                Some(HumanOutput::Release(kind)) => {
                    ep.gather_end(t, kind, &mut out).map_err(|e| (t, e))?;
                }
                None => {}
            }
        } else {
            match robot.on_deadline(task, t) {
                Some(RobotOutput::MotionStart {
                    target,
                    duration_ns,
                }) => ep
                    .robot_motion_start(t, target, duration_ns, &mut out)
                    .map_err(|e| (t, e))?,
                Some(RobotOutput::Press(colour)) => {
                    ep.robot_press(t, colour, &mut out).map_err(|e| (t, e))?
                }
                None => {}
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::default_population;

    #[test]
    fn a_session_is_deterministic_and_every_episode_reaches_the_goal() {
        let config = SessionConfig {
            habituation_episodes: 1,
            episodes: 4,
            ..Default::default()
        };
        let population = default_population();
        let a = simulate(&population, &config, 5).unwrap();
        let b = simulate(&population, &config, 5).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.len(), 9 * 5);
        for ep in &a {
            assert!(
                !ep.timed_out,
                "participant {} episode {}",
                ep.participant, ep.index
            );
            assert!(matches!(
                ep.events.last().unwrap().event,
                Event::EpisodeEnd { .. }
            ));
            assert!(ep.events.windows(2).all(|w| w[0].t_ns <= w[1].t_ns));
            // Every human action carries the decision that produced it, and only those.
            for e in &ep.events {
                let action = matches!(
                    e.event,
                    Event::HumanPress { .. } | Event::GatherStart { .. }
                );
                assert_eq!(action, e.decision.is_some(), "{:?}", e.event);
            }
        }
        // Everybody meets the same tasks.
        assert_eq!(a[0].task, a[5].task);
    }

    #[test]
    fn the_default_population_lands_near_the_papers_statistics() {
        let config = SessionConfig::default();
        // Averaged over four seeds: one session of 9 x 20 episodes has only ~25 mistakes.
        let mut all = crate::summary::Counts::default();
        for seed in 1..=4 {
            let episodes = simulate(&default_population(), &config, seed).unwrap();
            let (_, counts) = crate::summary::summarise(&episodes, |e| !e.habituation);
            all.merge(&counts);
        }
        let episodes = simulate(&default_population(), &config, 1).unwrap();
        let (per, _) = crate::summary::summarise(&episodes, |e| !e.habituation);
        assert_eq!(all.episodes, 4 * 9 * 20);
        assert_eq!(all.timed_out, 0);
        // Paper (III.B): ~5% of task presses wrong, 2.4 task actions and 3 gatherings per episode.
        assert!(
            (0.03..0.08).contains(&all.mistake_rate()),
            "{}",
            all.mistake_rate()
        );
        let tasks = all.task_actions_per_episode();
        assert!((2.0..2.9).contains(&tasks), "{tasks}");
        let gathers = all.gatherings_per_episode();
        assert!((2.3..3.7).contains(&gathers), "{gathers}");
        // The strategies differ as the paper saw: 2-4 rely on state gathering, planners on the task.
        for id in [2, 3, 4] {
            let c = &per[&id];
            assert!(
                c.gatherings[1] > 5 * c.gatherings[0].max(1),
                "participant {id}: {c:?}"
            );
        }
        for id in [1, 6, 7] {
            let c = &per[&id];
            assert!(
                c.gatherings[0] > 5 * c.gatherings[1].max(1),
                "participant {id}: {c:?}"
            );
            assert!(c.gatherings[2] > 0, "planners track the robot: {c:?}");
        }
        // The hurried make more mistakes than the careful state checkers.
        let rate = |ids: &[u32]| {
            let (m, t) = ids.iter().fold((0, 0), |(m, t), id| {
                (m + per[id].mistakes, t + per[id].task_actions)
            });
            m as f64 / t as f64
        };
        assert!(rate(&[8, 9]) > rate(&[2, 3, 4]));
    }

    #[test]
    fn a_watching_arbiter_changes_nothing_and_an_intervening_one_is_heard() {
        let config = SessionConfig {
            habituation_episodes: 1,
            episodes: 4,
            ..Default::default()
        };
        let population = default_population();
        let open = simulate(&population, &config, 3).unwrap();
        let watching =
            simulate_closed_loop(&population, &config, 3, &LoopConfig::default()).unwrap();
        let records: Vec<EpisodeRecord> = watching.iter().map(|e| e.record.clone()).collect();
        assert_eq!(
            records, open,
            "an arbiter that only watches leaves the session as it was"
        );
        assert!(
            watching
                .iter()
                .all(|e| e.interventions == 0 && !e.probes.is_empty())
        );

        let on = LoopConfig {
            arbiter: ArbiterConfig {
                interventions: true,
                interruption_cost: 0.0,
                ..Default::default()
            },
            ..Default::default()
        };
        let intervened = simulate_closed_loop(&population, &config, 3, &on).unwrap();
        let sent: u32 = intervened.iter().map(|e| e.interventions).sum();
        assert!(sent > 0);
        for e in &intervened {
            let shown = e
                .record
                .events
                .iter()
                .filter(|l| matches!(l.event, Event::Shown { .. }))
                .count();
            assert_eq!(
                shown as u32, e.interventions,
                "every intervention is in the stream"
            );
            assert!(
                e.record
                    .events
                    .iter()
                    .any(|l| matches!(l.event, Event::EpisodeEnd { .. }))
            );
        }
        // Spacing: no two within min_spacing_s of one episode.
        for e in &intervened {
            let times: Vec<u64> = e
                .record
                .events
                .iter()
                .filter(|l| matches!(l.event, Event::Shown { .. }))
                .map(|l| l.t_ns)
                .collect();
            assert!(
                times.windows(2).all(|w| w[1] - w[0] >= 3_000_000_000),
                "{times:?}"
            );
        }
    }
}
