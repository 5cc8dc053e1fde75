//! Situation awareness (paper II.E) and what the robot does about it.
//!
//! **Assessment.** After every event, the human's expected regret: the value of the best action
//! under the true state minus the true value of the action the human would take under the
//! inferred belief, in expectation over the filter's hypotheses (each chooses its own best
//! action; values are the Q of a fully informed human, in mistakes). The human is aware when
//! the regret is at most a threshold. The missing piece is the one whose knowledge would remove
//! the most regret: the state, the next buttons (task), or the robot's choice — its value of
//! information (VoI) is the regret minus the regret with that piece set to the truth in every
//! hypothesis.
//!
//! **Interventions.** The arbiter tells the human the missing piece (shows the state, the task
//! with its next buttons, or the robot's choice) when its VoI exceeds the cost of interrupting,
//! at most once per `min_spacing_s`, never while the human holds a gathering button. The
//! intervention comes back through the task server as an [`crate::rules::Event::Shown`], so
//! the filter learns that the human now knows it.

use crate::belief::BeliefFilter;
use crate::rules::GatherKind;

/// What the human lacks when it is not aware.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissingPiece {
    None,
    State,
    Task,
    Robot,
}

impl MissingPiece {
    pub fn of(kind: GatherKind) -> MissingPiece {
        match kind {
            GatherKind::State => MissingPiece::State,
            GatherKind::Task => MissingPiece::Task,
            GatherKind::Robot => MissingPiece::Robot,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            MissingPiece::None => "none",
            MissingPiece::State => "state",
            MissingPiece::Task => "task",
            MissingPiece::Robot => "robot",
        }
    }
}

/// The pieces in the order of [`Assessment::voi`].
pub const PIECES: [GatherKind; 3] = [GatherKind::State, GatherKind::Task, GatherKind::Robot];

/// The assessment after one event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Assessment {
    /// The expected regret of the human's next action (mistakes).
    pub regret: f64,
    pub aware: bool,
    pub missing: MissingPiece,
    /// Regret removed by knowing each piece (state, task, robot).
    pub voi: [f64; 3],
    /// The probability that the human's choice has no regret.
    pub p_aware: f64,
}

/// Assesses the human from the filter's current belief; `threshold` is the regret still
/// counted as aware.
pub fn assess(filter: &BeliefFilter, threshold: f64) -> Assessment {
    assess_report(filter.regret_report(PIECES), threshold)
}

/// The assessment of a regret report over [`PIECES`].
pub fn assess_report(report: crate::belief::RegretReport<3>, threshold: f64) -> Assessment {
    let (regret, p_aware) = (report.regret, report.p_no_regret);
    let voi = report.knowing.map(|r| (regret - r).max(0.0));
    let aware = regret <= threshold;
    let best = (0..3).fold(0, |b, i| if voi[i] > voi[b] + 1e-12 { i } else { b });
    let missing = if aware || voi[best] <= 1e-12 {
        MissingPiece::None
    } else {
        MissingPiece::of(PIECES[best])
    };
    Assessment {
        regret,
        aware,
        missing,
        voi,
        p_aware,
    }
}

/// How the arbiter judges and acts.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArbiterConfig {
    /// Regret (mistakes) still judged situation aware.
    pub threshold: f64,
    /// Tell the human the missing piece when it pays.
    pub interventions: bool,
    /// The cost of interrupting the human, in mistakes: an intervention is made only when its
    /// value of information exceeds it.
    pub interruption_cost: f64,
    /// At most one intervention per this many seconds (experiment time).
    pub min_spacing_s: f64,
}

impl Default for ArbiterConfig {
    fn default() -> Self {
        ArbiterConfig {
            threshold: 0.25,
            interventions: false,
            interruption_cost: 0.3,
            min_spacing_s: 3.0,
        }
    }
}

impl ArbiterConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.threshold.is_finite() && self.threshold >= 0.0) {
            return Err(format!("threshold = {} must be >= 0", self.threshold));
        }
        if !(self.interruption_cost.is_finite() && self.interruption_cost >= 0.0) {
            return Err(format!(
                "interruption_cost = {} must be >= 0",
                self.interruption_cost
            ));
        }
        if !(self.min_spacing_s.is_finite() && self.min_spacing_s >= 0.0) {
            return Err(format!(
                "min_spacing_s = {} must be >= 0",
                self.min_spacing_s
            ));
        }
        Ok(())
    }
}

/// The arbiter's memory: when it last interrupted.
#[derive(Debug, Clone, Default)]
pub struct Arbiter {
    pub config: ArbiterConfig,
    last_ns: Option<u64>,
}

impl Arbiter {
    pub fn new(config: ArbiterConfig) -> Arbiter {
        Arbiter {
            config,
            last_ns: None,
        }
    }

    /// Begins an episode (spacing restarts).
    pub fn start_episode(&mut self) {
        self.last_ns = None;
    }

    /// Assesses the human after an event at `t_ns` and decides whether to show it something.
    /// `human_holding` is whether a gathering button is held (the screen is the human's then).
    pub fn step(
        &mut self,
        filter: &BeliefFilter,
        t_ns: u64,
        human_holding: bool,
    ) -> (Assessment, Option<GatherKind>) {
        let a = assess(filter, self.config.threshold);
        if !self.config.interventions || a.aware || human_holding {
            return (a, None);
        }
        let spaced = self.last_ns.is_none_or(|last| {
            t_ns.saturating_sub(last) as f64 * 1e-9 >= self.config.min_spacing_s
        });
        let kind = match a.missing {
            MissingPiece::None => return (a, None),
            MissingPiece::State => GatherKind::State,
            MissingPiece::Task => GatherKind::Task,
            MissingPiece::Robot => GatherKind::Robot,
        };
        let i = PIECES.iter().position(|&k| k == kind).unwrap_or(0);
        if spaced && a.voi[i] > self.config.interruption_cost {
            self.last_ns = Some(t_ns);
            return (a, Some(kind));
        }
        (a, None)
    }
}
