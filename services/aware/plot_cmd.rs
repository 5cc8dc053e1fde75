//! `aware plot`: the paper's Fig. 5 (hit rate and likelihood per participant, with the
//! baselines) and a Fig. 4-style view of one belief snapshot on the task graph.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use aware_core::EpisodeRecord;
use aware_core::belief::BeliefFilter;
use aware_core::eval::{moments, score};
use aware_core::rules::Event;

use crate::eval::{Extra, all_predictors, label_of, load_filter_config, load_session};
use aware_figures::{
    BarSeries, PALETTE, Snapshot, belief_lines, belief_snapshot, grouped_bars, write_svg_and_png,
};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The session: a JSON Lines log, or an MCAP recording (`aware launch --record`)
    file: PathBuf,
    /// Filter settings (TOML; see launch/filter.toml); default: the adaptive filter
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Where to write the pictures
    #[arg(
        short,
        long = "out",
        alias = "out-dir",
        value_name = "DIR",
        default_value = "plots"
    )]
    out_dir: PathBuf,
    /// Participant of the belief snapshot [default: the first]
    #[arg(long)]
    participant: Option<u32>,
    /// Episode of the belief snapshot [default: the participant's first evaluated one]
    #[arg(long)]
    episode: Option<u32>,
    /// Show the belief after this event of the episode (0-based) [default: the most
    /// informative moment: where the believed state is most in doubt, else just after the
    /// robot's first press at a branch; the chart's title says which]
    #[arg(long)]
    after_event: Option<usize>,
}

pub fn run(args: Args) -> Result<ExitCode> {
    let config = load_filter_config(args.config.as_deref())?;
    let session = load_session(&args.file)?;
    std::fs::create_dir_all(&args.out_dir)
        .with_context(|| format!("cannot create {}", args.out_dir.display()))?;
    // Every predictor follows the whole session; the recorded episodes are scored.
    let recorded = |m: &aware_core::eval::Moment| !m.habituation;
    let all_ms = moments(&session.episodes);
    let keep: Vec<bool> = all_ms.iter().map(recorded).collect();
    let ms: Vec<_> = all_ms.iter().filter(|m| recorded(m)).cloned().collect();
    let predictors: Vec<_> = all_predictors(
        &session.episodes,
        &session.params,
        &config,
        256,
        &Extra::default(),
        &recorded,
    )
    .0
    .into_iter()
    .map(|mut p| {
        let mut k = keep.iter();
        p.predictions.retain(|_| *k.next().unwrap_or(&false));
        p
    })
    .collect();
    let episodes: Vec<aware_core::EpisodeRecord> = session.episodes.clone();
    let mut ids: Vec<u32> = ms.iter().map(|m| m.participant).collect();
    ids.sort_unstable();
    ids.dedup();
    let shown: Vec<usize> = ["filter", "paper", "rules", "frequency", "ideal", "oracle"]
        .iter()
        .filter_map(|name| predictors.iter().position(|p| p.name == *name))
        .collect();
    let mut categories: Vec<String> = ids.iter().map(|id| format!("P{id}")).collect();
    categories.push("all".into());
    let paper_hit = vec![
        ("paper, real people: filter 56%".to_string(), 0.56),
        (
            "paper, real people: most-frequent baseline 26%".to_string(),
            0.26,
        ),
    ];
    let paper_lik = vec![("paper, real people: filter 51%".to_string(), 0.51)];
    for (metric, file, label, refs) in [
        (true, "fig5a_hit_rate.svg", "hit rate", &paper_hit),
        (
            false,
            "fig5b_likelihood.svg",
            "mean likelihood of the actual action",
            &paper_lik,
        ),
    ] {
        let series: Vec<BarSeries> = shown
            .iter()
            .enumerate()
            .map(|(k, &i)| {
                let p = &predictors[i];
                let value = |include: &dyn Fn(&aware_core::eval::Moment) -> bool| {
                    let s = score(&ms, &p.predictions, include, 1000, 1);
                    if metric {
                        (s.hit_rate, s.hit_rate_ci)
                    } else {
                        (s.likelihood, s.likelihood_ci)
                    }
                };
                let mut values: Vec<(f64, (f64, f64))> = ids
                    .iter()
                    .map(|&id| value(&|m| m.participant == id))
                    .collect();
                values.push(value(&|_| true));
                (label_of(p.name).to_string(), values, PALETTE[k])
            })
            .collect();
        let title = format!(
            "{label} per participant ({} predictions; bars: 95% bootstrap intervals over episodes)",
            ms.len()
        );
        let svg = grouped_bars(&title, label, &categories, &series, refs, 1100, 480)?;
        let path = args.out_dir.join(file);
        write_svg_and_png(&svg, &path)?;
        println!(
            "wrote {} and {}",
            path.display(),
            path.with_extension("png").display()
        );
    }

    // The belief snapshot: the asked-for moment, or the one where the state belief is most
    // split among the participant's (or the asked-for) episodes.
    let participant = args.participant.unwrap_or(ids[0]);
    let candidates: Vec<&aware_core::EpisodeRecord> = episodes
        .iter()
        .filter(|e| e.participant == participant && args.episode.is_none_or(|k| e.index == k))
        .collect();
    if candidates.is_empty() {
        bail!(
            "no evaluated episode {}of participant {participant} in {}",
            args.episode.map_or(String::new(), |k| format!("{k} ")),
            args.file.display()
        );
    }
    let mut filter = BeliefFilter::new(config.clone());
    let mut reason = "asked for".to_string();
    let (ep, at) = match args.after_event {
        Some(i) => {
            let ep = candidates[0];
            if i >= ep.events.len() {
                bail!(
                    "--after-event {i}: episode {} of participant {participant} has {} events",
                    ep.index,
                    ep.events.len()
                );
            }
            (ep, i)
        }
        None => {
            let (ep, at, why) = informative_moment(&mut filter, &candidates);
            reason = why;
            (ep, at)
        }
    };
    filter.start_episode(&ep.task);
    for e in &ep.events[..=at] {
        filter.update(e.t_ns, &e.event);
    }
    let est = filter.estimate();
    let p = filter.predict();
    let event = ep.events[at].event;
    let snap = Snapshot {
        task: &ep.task,
        p_state: &est.p_state,
        p_edge_known: &est.p_edge_known,
        true_state: filter.true_state(),
        title: format!(
            "participant {participant}, episode {}: belief after event {at} ({}; {reason})",
            ep.index,
            event.kind_name()
        ),
        lines: belief_lines(est.alpha_s_mean, est.p_robot_known, &p),
    };
    let svg = belief_snapshot(&snap, 1100, 520)?;
    let path = args.out_dir.join("fig4_belief.svg");
    write_svg_and_png(&svg, &path)?;
    println!(
        "wrote {} and {}",
        path.display(),
        path.with_extension("png").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The moment of `candidates` a reader learns most from: after the event where the believed
/// state is most in doubt (more than 5 % off the top state); else where the human most
/// probably lacks buttons of the task (forgotten or never learnt); else just after the
/// robot's first press at a branch; else the first episode's first event. Returns the
/// episode, the event and the reason, for the title.
fn informative_moment<'a>(
    filter: &mut BeliefFilter,
    candidates: &[&'a EpisodeRecord],
) -> (&'a EpisodeRecord, usize, String) {
    let mut doubt: Option<(&EpisodeRecord, usize, f64)> = None;
    let mut branch: Option<(&EpisodeRecord, usize)> = None;
    let mut lacking: Option<(&EpisodeRecord, usize, f64)> = None;
    for &ep in candidates {
        filter.start_episode(&ep.task);
        let mut acting = false;
        for (i, e) in ep.events.iter().enumerate() {
            filter.update(e.t_ns, &e.event);
            // Before the preview ends nothing is known yet: no moment to show.
            acting |= matches!(e.event, Event::PreviewEnd);
            // Nor at the goal, where the episode is over.
            if !acting || filter.true_state() == ep.task.goal() {
                continue;
            }
            // A press is followed at once by its transition: show the belief after that.
            if let Event::Transition { from, actor, .. } = e.event
                && actor == aware_core::task::Actor::Robot
                && branch.is_none()
            {
                let robot_branches = ep
                    .task
                    .outgoing(from)
                    .iter()
                    .filter(|&&x| ep.task.edge(x).actor == actor)
                    .count();
                if robot_branches > 1 {
                    branch = Some((ep, i));
                }
            }
            if matches!(e.event, Event::RobotPress { .. } | Event::HumanPress { .. }) {
                continue;
            }
            let est = filter.estimate();
            let off = 1.0 - est.p_state.iter().copied().fold(0.0, f64::max);
            let unknown: f64 = ep
                .task
                .edges()
                .iter()
                .zip(&est.p_edge_known)
                .filter(|(x, _)| x.actor == aware_core::task::Actor::Human)
                .map(|(_, p)| 1.0 - p)
                .sum();
            if unknown > 0.5 && lacking.is_none_or(|l| unknown > l.2 + 1e-9) {
                lacking = Some((ep, i, unknown));
            }
            if off > 0.05 && doubt.is_none_or(|d| off > d.2 + 1e-9) {
                doubt = Some((ep, i, off));
            }
        }
    }
    if let Some((ep, i, off)) = doubt {
        return (
            ep,
            i,
            format!(
                "chosen: the believed state most in doubt, {:.0}% off the top state",
                100.0 * off
            ),
        );
    }
    if let Some((ep, i, unknown)) = lacking {
        return (
            ep,
            i,
            format!("chosen: where the human most probably lacks buttons, {unknown:.1} of them"),
        );
    }
    if let Some((ep, i)) = branch {
        return (
            ep,
            i,
            "chosen: just after the robot's first press at a branch".into(),
        );
    }
    (
        candidates[0],
        0,
        "chosen: the first event; no moment of doubt or branch in these episodes".into(),
    )
}
