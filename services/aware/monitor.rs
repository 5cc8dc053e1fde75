//! `aware monitor --domain D`: the experimenter's view of a running session, in the terminal.
//! It joins the graph's domain as one more node and shows the episode, the true state and
//! the filter's belief (μ_s, α_s, which next buttons the person knows), the prediction of the
//! person's next action, the SA assessment and the interventions, and per episode the
//! mistakes, time, score and how often the prediction hit. Keys: `p` pauses the session
//! before its next episode (and resumes it), `m` marks the moment in the record, `q` quits.
//!
//! [`Monitor`] is the view's state, a plain struct fed the graph's messages (unit-tested
//! without a terminal); [`draw`] turns it into a screen with ratatui.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use aware_core::rules::{Event, HumanAction};
use aware_core::task::{Actor, StateId, TaskGraph};
use aware_interfaces::messages::{
    ActionPredictionMsg, BeliefEstimateMsg, Code, ControlKind, ControlMsg, ExperimenterKind,
    ExperimenterMsg, InterventionMsg, SaAssessmentMsg, TaskEventMsg, TaskGraphMsg,
};
use aware_interfaces::services::{
    BELIEF_ESTIMATE, BELIEF_PREDICTION, EXPERIMENTER, LAUNCH_CONTROL, SA_ASSESSMENT,
    SA_INTERVENTION, TASK_EVENTS, TASK_GRAPH,
};
use aware_runtime::{Next, Runtime, run_loop};
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Paragraph, Row, Table};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The iceoryx2 domain of the running graph (`aware launch` prints it)
    #[arg(long)]
    domain: String,
}

/// One finished (or running) episode, as the table shows it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EpisodeRow {
    pub participant: u32,
    pub episode: u32,
    pub mistakes: u32,
    pub duration_s: f64,
    pub score: f64,
    pub actions: u32,
    pub hits: u32,
    pub interventions: u32,
    pub done: bool,
}

/// What the monitor knows of the session.
#[derive(Debug, Default)]
pub struct Monitor {
    pub task: Option<TaskGraph>,
    pub state: Option<StateId>,
    pub last_seq: Option<u64>,
    pub last_event: String,
    pub t_ns: u64,
    /// The filter's latest estimate: the probability of each state, the mean certainty, of
    /// each edge's button being known.
    pub p_state: Vec<f64>,
    pub alpha_s: f64,
    pub p_edge_known: Vec<f64>,
    /// The latest prediction and the event it followed.
    pub prediction: Option<(u64, [f64; HumanAction::COUNT])>,
    pub assessment: Option<SaAssessmentMsg>,
    pub last_intervention: Option<String>,
    pub episodes: Vec<EpisodeRow>,
    pub paused: bool,
    pub marks: u32,
    pub session_over: bool,
    /// Notable lines, newest last.
    pub log: Vec<String>,
}

impl Monitor {
    fn note(&mut self, line: String) {
        self.log.push(line);
        if self.log.len() > 50 {
            self.log.remove(0);
        }
    }

    /// The newest episode's row, if it runs.
    fn row(&mut self) -> Option<&mut EpisodeRow> {
        self.episodes.last_mut().filter(|r| !r.done)
    }

    /// The row of an episode (a late joiner gets several tasks, then their events).
    fn row_of(&mut self, participant: u32, episode: u32) -> Option<&mut EpisodeRow> {
        self.episodes
            .iter_mut()
            .rev()
            .find(|r| (r.participant, r.episode) == (participant, episode))
    }

    pub fn on_graph(&mut self, g: &TaskGraphMsg) {
        let Ok(task) = g.to_task() else { return };
        self.state = Some(task.start());
        self.task = Some(task);
        self.p_state.clear();
        self.p_edge_known.clear();
        self.prediction = None;
        self.assessment = None;
        self.episodes.push(EpisodeRow {
            participant: g.participant,
            episode: g.episode,
            ..Default::default()
        });
    }

    pub fn on_event(&mut self, e: &TaskEventMsg) {
        let Ok(event) = e.to_event() else { return };
        self.last_seq = Some(e.seq);
        self.t_ns = e.t_ns;
        // The newest episode's events move the view; an earlier one's (caught up on after
        // joining) only fill in its row.
        let newest = self
            .episodes
            .last()
            .is_some_and(|r| (r.participant, r.episode) == (e.participant, e.episode));
        if !newest {
            if let Some(row) = self.row_of(e.participant, e.episode) {
                close(row, &event);
            }
            return;
        }
        self.last_event = describe(&event);
        let action = match event {
            Event::HumanPress { colour } => Some(HumanAction::Press(colour)),
            Event::GatherStart { kind } => Some(HumanAction::Gather(kind)),
            _ => None,
        };
        if let Some(a) = action {
            // The prediction made after the event before this one.
            let hit = self
                .prediction
                .is_some_and(|(seq, p)| seq < e.seq && aware_core::stats::argmax(&p) == a.index());
            if let Some(row) = self.row() {
                row.actions += 1;
                row.hits += u32::from(hit);
            }
        }
        match event {
            Event::Transition { to, .. } => self.state = Some(to),
            Event::Mistake { .. } => {
                if let Some(row) = self.row() {
                    row.mistakes += 1;
                }
            }
            Event::EpisodeEnd { .. } | Event::Aborted { .. } => {
                if let Some(row) = self.row() {
                    close(row, &event);
                }
            }
            _ => {}
        }
    }

    pub fn on_estimate(&mut self, m: &BeliefEstimateMsg) {
        self.p_state = m.p_state.iter().copied().collect();
        self.alpha_s = m.alpha_s_mean;
        self.p_edge_known = m.p_edge_known.iter().copied().collect();
    }

    pub fn on_prediction(&mut self, m: &ActionPredictionMsg) {
        self.prediction = Some((m.seq, m.p_action));
    }

    pub fn on_assessment(&mut self, m: &SaAssessmentMsg) {
        self.assessment = Some(*m);
    }

    pub fn on_intervention(&mut self, m: &InterventionMsg) {
        let what = m.kind().map_or("?", |k| k.name());
        self.last_intervention = Some(what.to_string());
        if let Some(row) = self.row() {
            row.interventions += 1;
        }
        self.note(format!("intervention: shows the {what}"));
    }

    pub fn on_control(&mut self, c: &ControlMsg) {
        if c.is(ControlKind::Paused) {
            self.paused = true;
            self.note("session paused: no episode begins until you resume (p)".into());
        } else if c.is(ControlKind::Resumed) {
            self.paused = false;
            self.note("session resumed".into());
        } else if c.is(ControlKind::SessionEnd) {
            self.session_over = true;
            self.note(format!("session over after {} events", c.events));
        }
    }

    /// The hit rate of the prediction over every scored action so far.
    pub fn hit_rate(&self) -> Option<f64> {
        let (a, h) = self
            .episodes
            .iter()
            .fold((0, 0), |(a, h), r| (a + r.actions, h + r.hits));
        (a > 0).then(|| f64::from(h) / f64::from(a))
    }

    /// The believed state (μ_s) and its probability.
    pub fn believed(&self) -> Option<(usize, f64)> {
        let i = aware_core::stats::argmax(&self.p_state);
        self.p_state.get(i).map(|&p| (i, p))
    }

    /// The next buttons of the true state (the person's, if it is their turn) with the
    /// probability that the person knows each.
    pub fn next_buttons(&self) -> Vec<(&'static str, f64)> {
        let (Some(task), Some(s)) = (&self.task, self.state) else {
            return Vec::new();
        };
        task.outgoing(s)
            .iter()
            .filter(|&&e| task.edge(e).actor == Actor::Human)
            .map(|&e| {
                (
                    task.edge(e).colour.name(),
                    self.p_edge_known.get(e.index()).copied().unwrap_or(0.0),
                )
            })
            .collect()
    }
}

/// An episode's end fills in its row.
fn close(row: &mut EpisodeRow, event: &Event) {
    match *event {
        Event::EpisodeEnd {
            mistakes,
            duration_ns,
            score,
        } => {
            row.mistakes = mistakes;
            row.duration_s = duration_ns as f64 * 1e-9;
            row.score = score;
            row.done = true;
        }
        Event::Aborted { .. } => row.done = true,
        _ => {}
    }
}

/// One line for an event.
fn describe(e: &Event) -> String {
    match e {
        Event::HumanPress { colour } => format!("human pressed {}", colour.name()),
        Event::Mistake { colour, .. } => format!("mistake: {}", colour.name()),
        Event::GatherStart { kind } => format!("human looks at the {}", kind.name()),
        Event::RobotMotionStart { target, .. } => format!("robot moves to {}", target.name()),
        Event::RobotPress { colour } => format!("robot pressed {}", colour.name()),
        Event::Transition { from, to, .. } => format!("state {} -> {}", from.0, to.0),
        other => other.kind_name().replace('_', " "),
    }
}

/// The screen of `m` (the domain in the title).
pub fn draw(f: &mut ratatui::Frame, m: &Monitor, domain: &str) {
    let bold = Style::default().add_modifier(Modifier::BOLD);
    let [head, middle, table, log, keys] = Layout::vertical([
        Constraint::Length(3),
        Constraint::Length(9),
        Constraint::Min(5),
        Constraint::Length(5),
        Constraint::Length(1),
    ])
    .areas(f.area());
    let row = m.episodes.last();
    let status = if m.session_over {
        Span::styled("session over", bold)
    } else if m.paused {
        Span::styled("PAUSED", bold.fg(Color::Yellow))
    } else {
        Span::raw("running")
    };
    let header = Line::from(vec![
        Span::styled(
            row.map_or("waiting for the first episode".into(), |r| {
                format!("participant {} episode {}", r.participant, r.episode)
            }),
            bold,
        ),
        Span::raw(format!(
            "   t {:.1} s   state {}   last: {}   ",
            m.t_ns as f64 * 1e-9,
            m.state.map_or("-".into(), |s| s.0.to_string()),
            m.last_event
        )),
        status,
    ]);
    f.render_widget(
        Paragraph::new(header)
            .block(Block::bordered().title(format!(" aware monitor — {domain} "))),
        head,
    );

    let [belief, prediction, sa] = Layout::horizontal([
        Constraint::Percentage(34),
        Constraint::Percentage(33),
        Constraint::Percentage(33),
    ])
    .areas(middle);
    let mut lines = vec![Line::from(match m.believed() {
        Some((s, p)) => format!("believed state μ_s {s} (p {p:.2})"),
        None => "no estimate yet".into(),
    })];
    lines.push(Line::from(format!("certainty α_s {:.2}", m.alpha_s)));
    lines.push(Line::from("next buttons: known?"));
    for (colour, p) in m.next_buttons() {
        lines.push(Line::from(format!(
            "  {colour:<11} {p:>5.2} {}",
            bar(p, 10)
        )));
    }
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" belief ")),
        belief,
    );

    let mut lines = Vec::new();
    if let Some((_, p)) = &m.prediction {
        let mut order: Vec<usize> = (0..p.len()).collect();
        order.sort_by(|&a, &b| p[b].total_cmp(&p[a]));
        for &i in order.iter().take(5) {
            let name = HumanAction::from_index(i).map_or("?", HumanAction::name);
            lines.push(Line::from(format!(
                "{name:<13} {:>5.2} {}",
                p[i],
                bar(p[i], 10)
            )));
        }
    } else {
        lines.push(Line::from("no prediction yet"));
    }
    lines.push(Line::from(format!(
        "hit rate so far: {}",
        m.hit_rate()
            .map_or("-".into(), |h| format!("{:.0}%", 100.0 * h))
    )));
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" next action (prediction) ")),
        prediction,
    );

    let mut lines = Vec::new();
    match &m.assessment {
        Some(a) => {
            lines.push(Line::from(Span::styled(
                if a.aware == 1 { "aware" } else { "NOT aware" },
                if a.aware == 1 {
                    bold.fg(Color::Green)
                } else {
                    bold.fg(Color::Red)
                },
            )));
            lines.push(Line::from(format!(
                "regret {:.2}   p_aware {:.2}",
                a.regret, a.p_aware
            )));
            let missing = aware_core::sa::MissingPiece::from_code("missing", a.missing)
                .map_or("?", |p| p.name());
            lines.push(Line::from(format!("missing: {missing}")));
            for (piece, v) in ["state", "task", "robot"].iter().zip(a.voi) {
                lines.push(Line::from(format!("  VoI {piece:<6} {v:.2}")));
            }
        }
        None => lines.push(Line::from("no assessment yet")),
    }
    lines.push(Line::from(format!(
        "last intervention: {}",
        m.last_intervention.as_deref().unwrap_or("none")
    )));
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" situation awareness ")),
        sa,
    );

    let rows: Vec<Row> = m
        .episodes
        .iter()
        .rev()
        .take(usize::from(table.height.saturating_sub(3)))
        .map(|r| {
            Row::new(vec![
                format!("{}", r.participant),
                format!("{}", r.episode),
                if r.done {
                    format!("{:.1}", r.duration_s)
                } else {
                    "…".into()
                },
                format!("{}", r.mistakes),
                if r.done {
                    format!("{:.2}", r.score)
                } else {
                    "".into()
                },
                format!("{}/{}", r.hits, r.actions),
                format!("{}", r.interventions),
            ])
        })
        .collect();
    let widths = [Constraint::Length(11); 7];
    f.render_widget(
        Table::new(rows, widths)
            .header(
                Row::new([
                    "participant",
                    "episode",
                    "time (s)",
                    "mistakes",
                    "score",
                    "predicted",
                    "interv.",
                ])
                .style(bold),
            )
            .block(Block::bordered().title(" episodes (newest first) ")),
        table,
    );
    let shown: Vec<Line> = m
        .log
        .iter()
        .rev()
        .take(usize::from(log.height.saturating_sub(2)))
        .rev()
        .map(|l| Line::from(l.as_str()))
        .collect();
    f.render_widget(
        Paragraph::new(shown).block(Block::bordered().title(" notes ")),
        log,
    );
    f.render_widget(
        Paragraph::new(format!(
            "p: {} the session   m: mark this moment ({} so far)   q: quit",
            if m.paused { "resume" } else { "pause" },
            m.marks
        )),
        keys,
    );
}

fn bar(p: f64, width: usize) -> String {
    let n = (p.clamp(0.0, 1.0) * width as f64).round() as usize;
    format!("{}{}", "█".repeat(n), "·".repeat(width - n))
}

/// Restores the terminal however the monitor ends.
struct TerminalGuard;

impl Drop for TerminalGuard {
    fn drop(&mut self) {
        ratatui::restore();
    }
}

pub fn run(args: Args) -> Result<ExitCode> {
    use std::io::IsTerminal;
    if !std::io::stdout().is_terminal() || !std::io::stdin().is_terminal() {
        bail!(
            "aware monitor draws on a terminal; for a pipe, `aware topic echo` prints the messages"
        );
    }
    aware_runtime::domain_config(&args.domain)?;
    if aware_runtime::live_nodes(&args.domain) == 0 {
        bail!(
            "domain {}: nothing runs there (`aware domains` lists the domains)",
            args.domain
        );
    }
    let facts = aware_runtime::graph_facts(&args.domain);
    let clock = facts.as_ref().map_or_else(
        || aware_runtime::ExperimentClock::starting_now(1.0),
        |f| aware_runtime::ExperimentClock::new(f.origin_ns, f.speed),
    );
    let rt = Runtime::new(&format!("monitor{}", std::process::id()), &args.domain)?;
    let graphs = rt.subscriber(TASK_GRAPH)?;
    let events = rt.subscriber(TASK_EVENTS)?;
    let estimates = rt.subscriber(BELIEF_ESTIMATE)?;
    let predictions = rt.subscriber(BELIEF_PREDICTION)?;
    let assessments = rt.subscriber(SA_ASSESSMENT)?;
    let interventions = rt.subscriber(SA_INTERVENTION)?;
    let control = rt.subscriber(LAUNCH_CONTROL)?;
    let commands = rt.publisher(EXPERIMENTER)?;
    let mut terminal = ratatui::init();
    let _guard = TerminalGuard;
    let mut m = Monitor::default();
    let mut sent = 0u64;
    let mut quit = false;
    let mut gone_checked = std::time::Instant::now();
    let mut last_draw = std::time::Instant::now() - Duration::from_secs(1);
    let listeners = [
        graphs.listener(),
        events.listener(),
        estimates.listener(),
        predictions.listener(),
        assessments.listener(),
        interventions.listener(),
        control.listener(),
    ];
    let result = run_loop(&listeners, || {
        graphs.drain(|g| m.on_graph(g))?;
        events.drain(|e| m.on_event(e))?;
        estimates.drain(|e| m.on_estimate(e))?;
        predictions.drain(|p| m.on_prediction(p))?;
        assessments.drain(|a| m.on_assessment(a))?;
        interventions.drain(|i| m.on_intervention(i))?;
        control.drain(|c| m.on_control(c))?;
        // Keys: what the experimenter asks.
        use ratatui::crossterm::event::{self, KeyCode, KeyEventKind, KeyModifiers};
        while event::poll(Duration::ZERO).unwrap_or(false) {
            let Ok(event::Event::Key(key)) = event::read() else {
                continue;
            };
            if key.kind != KeyEventKind::Press {
                continue;
            }
            let ask = match key.code {
                KeyCode::Char('q') | KeyCode::Esc => {
                    quit = true;
                    None
                }
                KeyCode::Char('c') if key.modifiers.contains(KeyModifiers::CONTROL) => {
                    quit = true;
                    None
                }
                KeyCode::Char('p') => Some(if m.paused {
                    ExperimenterKind::Resume
                } else {
                    ExperimenterKind::Pause
                }),
                KeyCode::Char('m') => Some(ExperimenterKind::Mark),
                _ => None,
            };
            if let Some(kind) = ask {
                let note = match kind {
                    ExperimenterKind::Mark => {
                        m.marks += 1;
                        format!("mark {}", m.marks)
                    }
                    _ => String::new(),
                };
                let after = m.last_seq.unwrap_or(0);
                commands.send(ExperimenterMsg::new(
                    sent,
                    clock.now_ns(),
                    after,
                    kind,
                    &note,
                ))?;
                sent += 1;
                m.note(match kind {
                    ExperimenterKind::Mark => format!("{note} after event {after}"),
                    ExperimenterKind::Pause => "asked to pause before the next episode".into(),
                    ExperimenterKind::Resume => "asked to resume".into(),
                });
            }
        }
        if gone_checked.elapsed() > Duration::from_millis(500) {
            gone_checked = std::time::Instant::now();
            if aware_runtime::other_live_nodes(&args.domain) == 0 && !m.session_over {
                m.session_over = true;
                m.note("the graph has gone".into());
            }
        }
        // At most 20 frames a second: a fast session wakes the monitor for every event.
        if last_draw.elapsed() >= Duration::from_millis(50) || quit {
            last_draw = std::time::Instant::now();
            let _ = terminal.draw(|f| draw(f, &m, &args.domain));
        }
        Ok(if quit {
            Next::Stop
        } else {
            Next::Wait(Some(Duration::from_millis(100)))
        })
    });
    drop(_guard);
    aware_runtime::quiet_departure();
    result.context("the monitor's loop")?;
    println!(
        "aware monitor: {} episodes seen, {} marks{}",
        m.episodes.len(),
        m.marks,
        m.hit_rate().map_or(String::new(), |h| format!(
            ", prediction hit rate {:.0}%",
            100.0 * h
        ))
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use aware_core::task::Colour;

    #[test]
    fn the_monitor_follows_an_episode_and_scores_the_predictions() {
        let task = TaskGraph::single_press();
        let mut m = Monitor::default();
        m.on_graph(&TaskGraphMsg::from_task(1, 0, &task).unwrap());
        assert_eq!(m.state, Some(task.start()));
        let event = |seq, e: &Event| TaskEventMsg::from_event(seq, seq * 1_000, 1, 0, e);
        m.on_event(&event(0, &Event::PreviewStart));
        // The prediction after event 0 says red; the human presses red: a hit.
        let mut p = ActionPredictionMsg {
            seq: 0,
            ..Default::default()
        };
        p.p_action[HumanAction::Press(Colour::Red).index()] = 0.9;
        m.on_prediction(&p);
        m.on_event(&event(
            1,
            &Event::HumanPress {
                colour: Colour::Red,
            },
        ));
        assert_eq!(m.hit_rate(), Some(1.0));
        assert_eq!(m.last_event, "human pressed red");
        m.on_event(&event(
            2,
            &Event::EpisodeEnd {
                mistakes: 0,
                duration_ns: 4_000_000_000,
                score: -1.5,
            },
        ));
        let row = &m.episodes[0];
        assert!(row.done && (row.duration_s - 4.0).abs() < 1e-9 && row.score == -1.5);
        // Joined late: two tasks, then the events of both; the first one's end fills its row.
        m.on_graph(&TaskGraphMsg::from_task(1, 1, &task).unwrap());
        m.on_graph(&TaskGraphMsg::from_task(1, 2, &task).unwrap());
        let end = Event::EpisodeEnd {
            mistakes: 1,
            duration_ns: 2_000_000_000,
            score: -2.0,
        };
        m.on_event(&TaskEventMsg::from_event(3, 5_000, 1, 1, &end));
        m.on_event(&TaskEventMsg::from_event(
            4,
            6_000,
            1,
            2,
            &Event::PreviewStart,
        ));
        assert!(m.episodes[1].done && m.episodes[1].mistakes == 1);
        assert!(!m.episodes[2].done);
        assert_eq!(m.last_event, "preview start");
        m.on_control(&ControlMsg {
            kind: ControlKind::Paused.code(),
            events: 3,
        });
        assert!(m.paused);
        // It draws (on a test backend): the pieces a person looks for are on the screen.
        let backend = ratatui::backend::TestBackend::new(120, 32);
        let mut terminal = ratatui::Terminal::new(backend).unwrap();
        terminal.draw(|f| draw(f, &m, "demo")).unwrap();
        let screen: String = terminal
            .backend()
            .buffer()
            .content()
            .iter()
            .map(|c| c.symbol())
            .collect();
        for needle in ["participant 1 episode 2", "PAUSED", "hit rate so far: 100%"] {
            assert!(screen.contains(needle), "{needle}");
        }
    }
}
