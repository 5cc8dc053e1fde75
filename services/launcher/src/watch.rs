//! The launcher's watch over a running session: it reads the authoritative stream, the
//! filter's predictions and the arbiter's assessments; prints a line per episode; writes the
//! predictions as they come (`--predictions`); and at the end writes the session log (`--log`)
//! and sums up the session, with the check that the live filter's outputs equal the offline
//! filter's on the same stream, bit for bit.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use aware_core::belief::FilterConfig;
use aware_core::eval::{action_of, filter_predictions, moments, score};
use aware_core::record::{EpisodeRecord, LoggedEvent};
use aware_core::rules::{Event, HumanAction};
use aware_core::stats::{quantile, sorted};
use aware_core::summary::summarise;
use aware_core::task::TaskGraph;
use aware_interfaces::log::{HeaderLine, LOG_FORMAT, LOG_VERSION, write_log};
use aware_interfaces::messages::*;
use aware_interfaces::services::{BELIEF_PREDICTION, SA_ASSESSMENT, TASK_EVENTS, TASK_GRAPH};
use aware_runtime::{PortListener, Runtime, RuntimeError, Sub};

use crate::plan::Plan;
use crate::supervise::Observer;
use crate::{Console, LaunchError};

/// What the watch subscribes to.
pub const SUBSCRIBES: &[&str] = &[
    TASK_GRAPH.name(),
    TASK_EVENTS.name(),
    BELIEF_PREDICTION.name(),
    SA_ASSESSMENT.name(),
];

/// What the watch collected of a session.
#[derive(Debug, Default)]
pub struct Session {
    tasks: BTreeMap<(u32, u32), TaskGraph>,
    pub episodes: Vec<EpisodeRecord>,
    /// Events seen.
    pub events: u64,
    /// Episodes begun (their first event seen), and ended.
    pub begun: u64,
    pub ended: usize,
    predictions: BTreeMap<u64, [f64; HumanAction::COUNT]>,
    event_seqs: Vec<u64>,
    assessments: u64,
    last_assessment: Option<SaAssessmentMsg>,
    /// The newest event the filter and the arbiter answered.
    newest_predicted: Option<u64>,
    newest_assessed: Option<u64>,
    /// The sequence number of each event of each episode.
    episode_seqs: Vec<Vec<u64>>,
    /// When the watch received each event, and how long after it the prediction and the
    /// assessment of that event arrived (µs).
    event_seen: BTreeMap<u64, Instant>,
    prediction_lag_us: Vec<f64>,
    assessment_lag_us: Vec<f64>,
    /// The running episode, its events' sequence numbers, and its predicted actions.
    current: Option<EpisodeRecord>,
    current_seqs: Vec<u64>,
    episode_hits: usize,
    episode_actions: usize,
    /// Events read but not taken yet: from the first whose episode's task has not come (in
    /// order, so every later one waits behind it).
    backlog: aware_runtime::TaskOrder,
}

/// The tasks the watch has, as the events that wait for theirs ask.
struct Known<'a>(&'a BTreeMap<(u32, u32), TaskGraph>);

impl aware_runtime::KnownTasks for Known<'_> {
    fn has(&self, participant: u32, episode: u32) -> bool {
        self.0.contains_key(&(participant, episode))
    }

    fn has_later(&self, participant: u32, episode: u32) -> bool {
        self.0
            .range((participant, episode.saturating_add(1))..)
            .next()
            .is_some()
    }
}

/// The watch: its ports, and what it collects.
#[derive(Debug)]
pub struct SessionWatch<'a> {
    plan: &'a Plan,
    console: &'a dyn Console,
    graphs: Sub<TaskGraphMsg>,
    events: Sub<TaskEventMsg>,
    predictions: Sub<ActionPredictionMsg>,
    assessments: Sub<SaAssessmentMsg>,
    /// Whether the graph has a filter whose answers the end of the session waits for.
    has_filter: bool,
    has_arbiter: bool,
    state: RefCell<(Session, Option<BufWriter<File>>)>,
}

/// Whether `plan` runs the belief process.
fn has_builtin(plan: &Plan, name: &str) -> bool {
    plan.processes
        .iter()
        .any(|p| p.builtin_name() == Some(name))
}

/// The filter config the belief process of `plan` runs with.
fn filter_config_of(plan: &Plan) -> FilterConfig {
    let mut config: FilterConfig = plan
        .builtin_config("belief")
        .and_then(|t| toml::Value::Table(t).try_into::<FilterConfig>().ok())
        .unwrap_or_default();
    // Checked before the graph started (the belief process's validation): readable.
    if let Err(e) = aware_interfaces::prior::resolve(&mut config) {
        tracing::warn!(error = %e, "the offline check runs without the prior");
    }
    config
}

impl<'a> SessionWatch<'a> {
    /// Opens the watch's subscribers on `rt` (after the graph has started: see
    /// [`crate::supervise::start`]); `predictions` is where every live prediction is written.
    pub fn open(
        rt: &Runtime,
        plan: &'a Plan,
        console: &'a dyn Console,
        predictions: Option<&Path>,
    ) -> Result<SessionWatch<'a>, LaunchError> {
        let writer = match predictions {
            Some(p) => Some(BufWriter::new(
                File::create(p)
                    .map_err(LaunchError::io(format!("cannot create {}", p.display())))?,
            )),
            None => None,
        };
        Ok(SessionWatch {
            plan,
            console,
            graphs: rt.subscriber(TASK_GRAPH)?,
            events: rt.subscriber(TASK_EVENTS)?,
            predictions: rt.subscriber(BELIEF_PREDICTION)?,
            assessments: rt.subscriber(SA_ASSESSMENT)?,
            has_filter: has_builtin(plan, "belief"),
            has_arbiter: has_builtin(plan, "arbiter"),
            state: RefCell::new((Session::default(), writer)),
        })
    }

    /// Closes the ports and returns what was collected.
    pub fn finish(self) -> Result<Session, LaunchError> {
        let (mut session, writer) = self.state.into_inner();
        // What still waits for a task that never came is taken as it is (its episode is
        // named as lost by `on_event`).
        session.release(self.plan);
        session.close_episode();
        if let Some(mut w) = writer {
            w.flush()
                .map_err(LaunchError::io("cannot write the predictions"))?;
        }
        Ok(session)
    }
}

impl Observer for SessionWatch<'_> {
    fn listeners(&self) -> Vec<&PortListener> {
        vec![
            self.graphs.listener(),
            self.events.listener(),
            self.predictions.listener(),
            self.assessments.listener(),
        ]
    }

    fn step(&self) -> Result<(), RuntimeError> {
        let mut state = self.state.borrow_mut();
        let (s, writer) = &mut *state;
        // Events first, then graphs: the task server sends each graph before its events, so
        // every event read now has its graph among those read after it — in one graph. Behind
        // a bridge the two topics cross apart and a graph may come after its first events:
        // those wait for it ([`Session::take`]).
        let mut arrived: Vec<TaskEventMsg> = Vec::new();
        self.events.drain(|e| arrived.push(*e))?;
        self.graphs.drain(|g| {
            if let Ok(t) = g.to_task() {
                s.tasks.insert((g.participant, g.episode), t);
            }
        })?;
        for line in s.take(self.plan, arrived) {
            self.console.progress(&line);
            self.console.episodes(s.ended, total_episodes(self.plan));
        }
        self.predictions.drain(|p| {
            if let Some(seen) = s.event_seen.get(&p.seq) {
                s.prediction_lag_us
                    .push(seen.elapsed().as_secs_f64() * 1e6);
            }
            s.predictions.insert(p.seq, p.p_action);
            s.newest_predicted = s.newest_predicted.max(Some(p.seq));
            if let Some(w) = writer.as_mut() {
                let _ = writeln!(
                    w,
                    "{}",
                    serde_json::json!({"seq": p.seq, "t_ns": p.t_ns, "p_action": p.p_action.to_vec()})
                );
            }
        })?;
        self.assessments.drain(|a| {
            if let Some(seen) = s.event_seen.get(&a.seq) {
                s.assessment_lag_us.push(seen.elapsed().as_secs_f64() * 1e6);
            }
            s.assessments += 1;
            s.last_assessment = Some(*a);
            s.newest_assessed = s.newest_assessed.max(Some(a.seq));
        })?;
        Ok(())
    }

    /// Once the filter and the arbiter (those of them in the graph) have answered every event:
    /// the arbiter answers after the filter, so stopping at the filter's last answer would cut
    /// the arbiter's last ones from a recording.
    fn caught_up(&self, events: u64) -> bool {
        let state = self.state.borrow();
        let s = &state.0;
        let predicted = s.predictions.len() as u64 >= events || !self.has_filter;
        let assessed = s.assessments >= events || !self.has_arbiter;
        predicted && assessed && s.events >= events
    }

    fn progress(&self) -> (u64, u64, usize) {
        let s = &self.state.borrow().0;
        (s.begun, s.events, s.current_seqs.len())
    }

    fn unanswered(&self) -> Vec<(String, Duration, u64)> {
        let s = &self.state.borrow().0;
        let owed = |newest: Option<u64>| {
            let after = match newest {
                Some(n) => s.event_seen.range(n + 1..),
                None => s.event_seen.range(..),
            };
            let waiting = after.clone().count() as u64;
            let oldest = after.map(|(_, at)| at.elapsed()).next()?;
            Some((oldest, waiting))
        };
        let mut out = Vec::new();
        for (builtin, on, newest) in [
            ("belief", self.has_filter, s.newest_predicted),
            ("arbiter", self.has_arbiter, s.newest_assessed),
        ] {
            if let (true, Some((waited, n))) = (on, owed(newest)) {
                out.extend(
                    self.plan
                        .processes
                        .iter()
                        .filter(|p| p.builtin_name() == Some(builtin))
                        .map(|p| (p.name.clone(), waited, n)),
                );
            }
        }
        out
    }
}

/// The episodes of the session the plan runs.
pub fn total_episodes(plan: &Plan) -> usize {
    let experiment = plan.experiment();
    experiment.participants as usize
        * (experiment.session.episodes + experiment.session.habituation_episodes)
}

impl Session {
    /// Takes the events `arrived` after those still waiting, in order, each once its
    /// episode's task is known; returns the lines of the episodes that ended. An event waits
    /// while its task has not come, unless a later episode's task has (then its own is
    /// lost) or too many wait already ([`aware_runtime::TaskOrder`]).
    pub(crate) fn take(&mut self, plan: &Plan, arrived: Vec<TaskEventMsg>) -> Vec<String> {
        self.backlog.push(arrived);
        let mut lines = Vec::new();
        while let Some(e) = self.backlog.next_ready(&Known(&self.tasks)) {
            lines.extend(self.on_event(plan, &e));
        }
        lines
    }

    /// Takes every event still waiting, task or not.
    fn release(&mut self, plan: &Plan) {
        let waiting: Vec<TaskEventMsg> = self.backlog.release().collect();
        for e in waiting {
            self.on_event(plan, &e);
        }
    }

    /// Records the task of an episode (as the graph topic brings it).
    #[cfg(test)]
    pub(crate) fn add_task(&mut self, participant: u32, episode: u32, task: TaskGraph) {
        self.tasks.insert((participant, episode), task);
    }

    /// The running episode is over (or the stream ended).
    fn close_episode(&mut self) {
        if let Some(done) = self.current.take() {
            self.episodes.push(done);
            self.episode_seqs
                .push(std::mem::take(&mut self.current_seqs));
        }
    }

    /// One event of the stream; returns the episode's line when it ends.
    fn on_event(&mut self, plan: &Plan, e: &TaskEventMsg) -> Option<String> {
        // An event that comes again (a bridge that reconnected hands the running episode
        // over again) was counted already.
        if self.event_seqs.last().is_some_and(|&last| e.seq <= last) {
            return None;
        }
        self.event_seen.insert(e.seq, Instant::now());
        self.events += 1;
        self.event_seqs.push(e.seq);
        let event = e.to_event().ok()?;
        let experiment = plan.experiment();
        if matches!(event, Event::PreviewStart) {
            self.begun += 1;
            self.close_episode();
            match self.tasks.get(&(e.participant, e.episode)) {
                Some(task) => {
                    let at = (e.participant, e.episode);
                    self.current = Some(EpisodeRecord::begin(experiment, at, task.clone(), e.t_ns));
                }
                None => tracing::warn!("event {} came before its task", e.seq),
            }
            self.episode_hits = 0;
            self.episode_actions = 0;
        }
        if let Some(actual) = action_of(&event) {
            self.episode_actions += 1;
            let predicted = e.seq.checked_sub(1).and_then(|s| self.predictions.get(&s));
            if predicted.is_some_and(|p| aware_core::stats::argmax(p) == actual.index()) {
                self.episode_hits += 1;
            }
        }
        let ep = self.current.as_mut()?;
        ep.events.push(LoggedEvent {
            t_ns: e.t_ns,
            event,
            decision: None,
        });
        self.current_seqs.push(e.seq);
        let Event::EpisodeEnd {
            mistakes,
            duration_ns,
            score,
        } = event
        else {
            return None;
        };
        self.ended += 1;
        let total = total_episodes(plan);
        let prediction = if self.episode_actions > 0 && !self.predictions.is_empty() {
            format!(
                "; filter predicted {}/{} actions",
                self.episode_hits, self.episode_actions
            )
        } else {
            String::new()
        };
        let sa = self.last_assessment.map_or(String::new(), |a| {
            format!(
                "; SA {} (regret {:.2})",
                if a.aware == 1 { "aware" } else { "not aware" },
                a.regret
            )
        });
        Some(format!(
            "episode {}/{total}: participant {} #{}{}: {:.1} s, {}, score {score:.2}{prediction}{sa}",
            self.episodes.len() + 1,
            e.participant,
            e.episode,
            if ep.habituation { " (habituation)" } else { "" },
            duration_ns as f64 * 1e-9,
            crate::counted(mistakes, "mistake")
        ))
    }

    /// How many events have no prediction.
    fn unanswered(&self) -> usize {
        self.event_seqs
            .iter()
            .filter(|s| !self.predictions.contains_key(s))
            .count()
    }

    /// What the session lost: events that the filter or the arbiter of `plan` never answered
    /// (a process restarted during an episode answers again from the next one). A session
    /// that lost outputs must not report success.
    pub fn lost(&self, plan: &Plan) -> Option<String> {
        let mut lost = Vec::new();
        let unanswered = self.unanswered();
        if has_builtin(plan, "belief") && unanswered > 0 {
            lost.push(format!(
                "the filter answered {} of {} events",
                self.events as usize - unanswered,
                self.events
            ));
        }
        if has_builtin(plan, "arbiter") && self.assessments < self.events {
            lost.push(format!(
                "the arbiter answered {} of {} events",
                self.assessments, self.events
            ));
        }
        (!lost.is_empty()).then(|| format!("outputs lost: {}", lost.join("; ")))
    }

    /// Writes the session log of the stream to `path`.
    pub fn write_log(&self, plan: &Plan, path: &Path) -> Result<(), LaunchError> {
        let header = HeaderLine {
            format: LOG_FORMAT.into(),
            version: LOG_VERSION,
            created_by: format!(
                "aware {} launch {}",
                env!("CARGO_PKG_VERSION"),
                plan.source()
            ),
            seed: Some(plan.experiment().seed),
            config: serde_json::to_value(plan.experiment()).ok(),
        };
        let f = File::create(path)
            .map_err(LaunchError::io(format!("cannot create {}", path.display())))?;
        let mut w = BufWriter::new(f);
        write_log(&mut w, &header, &[], &self.episodes)
            .and_then(|()| w.flush())
            .map_err(LaunchError::io(format!("cannot write {}", path.display())))
    }

    /// The session in a few lines: episodes, per-episode figures, the filter's answers and
    /// their latency, and the live filter against the offline one.
    pub fn summary(&self, plan: &Plan, elapsed: Duration) -> Vec<String> {
        let mut out = Vec::new();
        let (per, all) = summarise(&self.episodes, |e| !e.habituation);
        out.push(format!(
            "\nsession: {} ({} recorded) of {} in {:.1} s wall time, {} events",
            crate::counted(self.episodes.len() as u64, "episode"),
            all.episodes,
            crate::counted(per.len() as u64, "participant"),
            elapsed.as_secs_f64(),
            self.events
        ));
        if all.episodes > 0 {
            out.push(format!(
                "  per recorded episode: {:.2} task actions, {:.2} gatherings, {:.1}% of task presses wrong, {:.1} s, score {:.2}",
                all.task_actions_per_episode(),
                all.gatherings_per_episode(),
                100.0 * all.mistake_rate(),
                all.mean_episode_s(),
                all.mean_score()
            ));
        }
        // A graph without the filter (a board machine's half of a split session) has no
        // answers to count, unless a bridge brings them.
        if has_builtin(plan, "belief") || !self.predictions.is_empty() {
            let missing = self.unanswered();
            out.push(format!(
                "  the filter answered {} of {} events ({missing} missing)",
                self.event_seqs.len() - missing,
                self.events
            ));
        } else {
            out.push("  no filter in this graph: its answers are not counted here".into());
        }
        for (what, lags) in [
            ("prediction", &self.prediction_lag_us),
            ("assessment", &self.assessment_lag_us),
        ] {
            let v = sorted(lags);
            if let Some(max) = v.last() {
                out.push(format!(
                    "  {what} after its event (both as the launcher saw them): p50 {:.0} µs, p99 {:.0} µs, max {max:.0} µs over {} events",
                    quantile(&v, 0.5),
                    quantile(&v, 0.99),
                    v.len()
                ));
            }
        }
        out.extend(self.filter_check(plan));
        out
    }

    /// The live predictions at each human action, and the same computed offline from the
    /// logged stream: they must be equal bit for bit.
    fn filter_check(&self, plan: &Plan) -> Vec<String> {
        // The filter follows the whole stream (it learns each person from the habituation
        // episodes on); the recorded episodes' actions are scored and compared.
        let mut live = Vec::new();
        let mut complete = true;
        for (ep, seqs) in self.episodes.iter().zip(&self.episode_seqs) {
            for (i, e) in ep.events.iter().enumerate() {
                if action_of(&e.event).is_some() {
                    match i
                        .checked_sub(1)
                        .and_then(|k| self.predictions.get(&seqs[k]))
                    {
                        Some(p) => live.push((ep.habituation, *p)),
                        None => complete = false,
                    }
                }
            }
        }
        let ms = moments(&self.episodes);
        if ms.iter().all(|m| m.habituation) {
            return Vec::new();
        }
        let offline = filter_predictions(&self.episodes, &filter_config_of(plan));
        let s = score(&ms, &offline, |m| !m.habituation, 0, 1);
        let mut out = vec![format!(
            "  action prediction over {} human actions of the recorded episodes: hit rate {:.1}%, likelihood {:.1}% (paper, real people: 56%, 51%)",
            s.n,
            100.0 * s.hit_rate,
            100.0 * s.likelihood
        )];
        let live: Vec<[f64; HumanAction::COUNT]> = live.into_iter().map(|(_, p)| p).collect();
        if complete && live.len() == offline.len() {
            let same = live.iter().zip(&offline).all(|(a, b)| {
                a.iter()
                    .zip(b.iter())
                    .all(|(x, y)| x.to_bits() == y.to_bits())
            });
            out.push(format!(
                "  live filter outputs {} the offline filter's on the same stream ({} predictions)",
                if same { "equal" } else { "DIFFER FROM" },
                live.len()
            ));
        } else if has_builtin(plan, "belief") {
            out.push(format!(
                "  live predictions incomplete: {} of {}",
                live.len(),
                offline.len()
            ));
        }
        out
    }
}
