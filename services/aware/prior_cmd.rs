//! `aware prior`: fits the adaptive filter's population prior on the sessions of people a lab
//! ran before (each followed alone from the design), for a filter config to name.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};
use aware_core::belief::FilterModel;
use aware_core::eval::Ends;

use crate::eval::{load_filter_config, load_session};

#[derive(Debug, clap::Args)]
#[command(
    after_help = "Then name it in the filter settings of the belief and arbiter processes and of \
                  `aware eval --config`: prior = \"prior.json\". Fit it on other people than those \
                  you evaluate it on."
)]
pub struct Args {
    /// The sessions of the people before: JSON Lines logs or MCAP recordings
    #[arg(required = true, value_name = "SESSION")]
    sessions: Vec<PathBuf>,
    /// Where to write the prior (JSON, `aware.prior.v1`)
    #[arg(short, long, value_name = "FILE.json")]
    output: PathBuf,
    /// Filter settings (TOML; see launch/filter.toml): the adaptive filter that follows them
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<ExitCode> {
    let config = load_filter_config(args.config.as_deref())?;
    if config.model != FilterModel::Adaptive {
        bail!("a population prior is the adaptive filter's; the config sets model = \"paper\"");
    }
    let mut people = Vec::new();
    for file in &args.sessions {
        let session = load_session(file)?;
        let ends = Ends::of(&session.episodes, &config.adaptive);
        eprintln!(
            "{}: {} followed ({} episodes)",
            file.display(),
            people_count(ends.people().len()),
            session.episodes.len()
        );
        people.extend(ends.people().iter().cloned());
    }
    if people.is_empty() {
        bail!("no person in the sessions: nothing to fit the prior on");
    }
    let fitted_on = args
        .sessions
        .iter()
        .map(|f| f.display().to_string())
        .collect();
    aware_interfaces::prior::write(&args.output, &people, fitted_on)?;
    let held = config.adaptive.people_held();
    if people.len() > held {
        eprintln!(
            "note: {}, more than the {held} profiles of their own a new person's prior gives \
             them with {} profiles (a quarter stay the design's): {held} of them, spread over \
             the list, get one (the memories, habits and way choices of all count); profiles = \
             {} under [adaptive] in the filter settings gives each one",
            people_count(people.len()),
            config.adaptive.profiles,
            aware_core::belief::adaptive::AdaptiveConfig::profiles_holding(people.len())
        );
    }
    println!(
        "{}: the prior of {}; name it in a filter config: prior = {:?}",
        args.output.display(),
        people_count(people.len()),
        args.output.display().to_string()
    );
    Ok(ExitCode::SUCCESS)
}

fn people_count(n: usize) -> String {
    if n == 1 {
        "1 person".into()
    } else {
        format!("{n} people")
    }
}
