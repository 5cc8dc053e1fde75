//! The filter's hyperparameters ([`FilterConfig`], the paper's values by default) and the
//! readings of the paper's ambiguous terms that they select.

use super::q::QModel;
use crate::rules::GatherKind;

/// The most buttons a hypothesis can hold (the paper varies n_mem from 2 to 8).
pub const MAX_MEM: usize = 8;

/// Which filter: the adaptive one (the default), or the paper's with its fixed parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FilterModel {
    /// The person's own parameters inferred online ([`super::adaptive`]).
    #[default]
    Adaptive,
    /// The paper's filter with the hand-made values below.
    Paper,
}

impl FilterModel {
    /// Its name, as in a filter config (`model = "…"`).
    pub fn name(self) -> &'static str {
        match self {
            FilterModel::Adaptive => "adaptive",
            FilterModel::Paper => "paper",
        }
    }
}

/// All hyperparameters of the filter. The paper's keys default to the paper's values (III.C).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// `adaptive` (default) or `paper`.
    pub model: FilterModel,
    /// The adaptive filter's settings.
    pub adaptive: super::adaptive::AdaptiveConfig,
    /// Buttons the human can remember (paper: 4).
    pub n_mem: usize,
    /// Rationality: p(a | θ) ∝ exp(τ Q(a, θ)) (paper: 3).
    pub tau: f64,
    /// Discount of the future benefit of task gathering (paper: 0.5).
    pub gamma: f64,
    /// The error-to-time weight w (paper: "w = 3/s"); see `cost_unit` for how it is read.
    pub w: f64,
    /// How gathering delays become costs.
    pub cost_unit: CostUnit,
    /// Display delays (paper: task 0.5 s, state 1 s, robot 0 s).
    pub task_delay_s: f64,
    pub state_delay_s: f64,
    pub robot_delay_s: f64,
    /// Which action-value function.
    pub q_model: QModel,
    /// How the paper's task-gathering term `α_s(1 + γ α_T,2)` is read (paper Q only).
    pub task_term: TaskTerm,
    /// Weigh hypotheses by how expected the robot's sound was under them (Eq. 1); off, the
    /// sound only moves the state belief (Eq. 4).
    pub sound_evidence: bool,
    /// The human hears the buzz of a mistake and sees that a press worked, and updates α_s.
    pub press_feedback: bool,
    /// After the buzz of a mistake the human may no longer trust what it remembered of the
    /// buttons out of its state (the memory that led it astray: even odds against a slip that
    /// leaves the memory as it was); off: it keeps them (paper).
    pub doubt_after_mistake: bool,
    /// After the buzz of a press that would have worked where the human thought it was, a
    /// human unsure which way the robot had gone (its state one branch of a robot's choice,
    /// the true state another) narrows its belief to the other branches where the press
    /// fails, as a person crossing off a candidate does; off: it is lost, its certainty
    /// 1/(n − 1) at the state it thought (paper).
    pub narrow_after_mistake: bool,
    /// A human whom a state display shows off the way it planned (at its turn, at a state no
    /// button of its way leads into or out of) drops the way: it picks on the spot from there,
    /// also where the way would lead again; off: it keeps the way for where it leads again
    /// (paper).
    pub drop_plan_off_way: bool,
    /// Median time a remembered button lasts; `None`: buttons are never forgotten (paper).
    pub memory_half_life_s: Option<f64>,
    /// Past this many hypotheses, only the heaviest are kept.
    pub max_hypotheses: usize,
    /// Lesion: gathering is ignored (no observation, no action evidence).
    pub ignore_gathering: bool,
    /// Lesion: the human always knows the true state (α_s = 1 at the true state).
    pub knows_true_state: bool,
    /// Mean time of one human press and of one robot press, for the cost-to-go Q.
    pub press_s: f64,
    pub robot_press_s: f64,
    /// The adaptive filter's population prior from people it ran before: a file of `aware
    /// prior` (relative to the working directory). A new person's prior is fitted to its
    /// people and to the people the stream brought before. Read by whoever builds the filter
    /// from this config (`aware_interfaces::prior::resolve`, into [`FilterConfig::population`]):
    /// the core reads no file.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prior: Option<std::path::PathBuf>,
    /// The people of [`FilterConfig::prior`], once read (none: empty).
    #[serde(skip)]
    pub population: Vec<super::adaptive::PersonPosterior>,
}

impl Default for FilterConfig {
    fn default() -> Self {
        FilterConfig {
            model: FilterModel::Adaptive,
            adaptive: super::adaptive::AdaptiveConfig::default(),
            n_mem: 4,
            tau: 3.0,
            gamma: 0.5,
            w: 3.0,
            cost_unit: CostUnit::SecondsPerError,
            task_delay_s: 0.5,
            state_delay_s: 1.0,
            robot_delay_s: 0.0,
            q_model: QModel::Paper,
            task_term: TaskTerm::UncertaintyRemoved,
            sound_evidence: true,
            press_feedback: true,
            doubt_after_mistake: false,
            narrow_after_mistake: false,
            drop_plan_off_way: false,
            memory_half_life_s: None,
            max_hypotheses: 512,
            ignore_gathering: false,
            knows_true_state: false,
            press_s: 1.0,
            robot_press_s: 4.0,
            prior: None,
            population: Vec::new(),
        }
    }
}

/// The reading of the paper's `Q(task) = α_s(1 + γ α_T,2) − c_task`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskTerm {
    /// `α_s(1 + γ(1 − α_T,2)) − c_task`: the bonus is the future uncertainty removed (default).
    UncertaintyRemoved,
    /// `α_s(1 + γ α_T,2) − c_task`, as printed.
    Literal,
}

/// How the paper's "w = 3/s" turns a delay into a cost in units of one mistake.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CostUnit {
    /// w seconds cost as much as one mistake: cost = delay / w (default; with w = 3 a 1 s
    /// state gathering costs 1/3, which reproduces the paper's Fig. 4 predictions).
    SecondsPerError,
    /// One second costs w mistakes: cost = delay × w (the literal "3/s"; it makes every
    /// gathering at a state where the human could progress cost more than pressing blind).
    ErrorsPerSecond,
}

impl FilterConfig {
    /// The cost (in mistakes) of a gathering action's delay.
    pub fn cost(&self, kind: GatherKind) -> f64 {
        let delay = match kind {
            GatherKind::Task => self.task_delay_s,
            GatherKind::State => self.state_delay_s,
            GatherKind::Robot => self.robot_delay_s,
        };
        self.time_cost(delay)
    }

    /// The cost of `seconds` of time, in mistakes.
    pub fn time_cost(&self, seconds: f64) -> f64 {
        match self.cost_unit {
            CostUnit::SecondsPerError => seconds / self.w.max(1e-9),
            CostUnit::ErrorsPerSecond => seconds * self.w,
        }
    }

    /// The paper's filter with these values (the adaptive filter's settings left as they are).
    pub fn paper(&self) -> FilterConfig {
        FilterConfig {
            model: FilterModel::Paper,
            ..self.clone()
        }
    }

    /// Checks the ranges; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        self.adaptive
            .validate()
            .map_err(|e| format!("adaptive.{e}"))?;
        if !(1..=MAX_MEM).contains(&self.n_mem) {
            return Err(format!("n_mem = {} must lie in 1..={MAX_MEM}", self.n_mem));
        }
        for (key, v) in [
            ("tau", self.tau),
            ("gamma", self.gamma),
            ("w", self.w),
            ("task_delay_s", self.task_delay_s),
            ("state_delay_s", self.state_delay_s),
            ("robot_delay_s", self.robot_delay_s),
            ("press_s", self.press_s),
            ("robot_press_s", self.robot_press_s),
        ] {
            if !v.is_finite() || v < 0.0 {
                return Err(format!("{key} = {v} must be a finite number >= 0"));
            }
        }
        if self.w <= 0.0 {
            return Err("w must be > 0".into());
        }
        if self.max_hypotheses < 1 {
            return Err("max_hypotheses must be at least 1".into());
        }
        if let Some(hl) = self.memory_half_life_s
            && (!hl.is_finite() || hl <= 0.0)
        {
            return Err(format!("memory_half_life_s = {hl} must be > 0"));
        }
        Ok(())
    }
}
