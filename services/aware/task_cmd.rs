//! `aware task`: generate a task, check a task file, draw a task as Graphviz DOT.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use aware_core::generate::{TaskGenConfig, generate_task};
use aware_core::task::{Actor, TaskGraph};
use aware_interfaces::log::TaskRecord;

#[derive(Debug, clap::Subcommand)]
pub enum TaskCommand {
    /// Generate the task of a seed and print it as JSON (or DOT)
    Generate {
        /// The seed: the same seed gives the same task on every machine
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Number of states, start and goal included
        #[arg(long, default_value_t = 8)]
        states: usize,
        /// Print Graphviz DOT instead of JSON
        #[arg(long)]
        dot: bool,
        /// Write to this file instead of standard output
        #[arg(short, long = "out", alias = "output", value_name = "FILE")]
        output: Option<PathBuf>,
    },
    /// Validate a task file (JSON, as in the session log's `task` field)
    Check {
        file: PathBuf,
        /// Also write the task as Graphviz DOT here
        #[arg(long, value_name = "FILE")]
        dot: Option<PathBuf>,
    },
}

pub fn run(cmd: TaskCommand) -> Result<ExitCode> {
    match cmd {
        TaskCommand::Generate {
            seed,
            states,
            dot,
            output,
        } => {
            let config = TaskGenConfig {
                n_states: states,
                ..Default::default()
            };
            let task = generate_task(seed, &config).context("cannot generate the task")?;
            let text = if dot {
                task.to_dot(&format!("task seed {seed}"))
            } else {
                serde_json::to_string_pretty(&TaskRecord::from(&task))? + "\n"
            };
            match output {
                Some(path) => std::fs::write(&path, text)
                    .with_context(|| format!("cannot write {}", path.display()))?,
                None => print!("{text}"),
            }
            Ok(ExitCode::SUCCESS)
        }
        TaskCommand::Check { file, dot } => {
            let text = aware_interfaces::text::read_text(&file)?;
            let record: TaskRecord = serde_json::from_str(&text)
                .with_context(|| format!("{} is not a task record", file.display()))?;
            let task = record
                .to_task()
                .with_context(|| format!("{} is not a valid task", file.display()))?;
            println!("{}: valid; {}", file.display(), describe(&task));
            if let Some(path) = dot {
                std::fs::write(&path, task.to_dot(&file.display().to_string()))
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn describe(task: &TaskGraph) -> String {
    let list = |it: &mut dyn Iterator<Item = aware_core::task::StateId>| {
        let v: Vec<String> = it.map(|s| s.to_string()).collect();
        if v.is_empty() {
            "none".into()
        } else {
            v.join(", ")
        }
    };
    let (short, long) = task.path_length_range(task.start());
    format!(
        "{} states, {} edges, robot branches at {}, human branches at {}, merges at {}, paths of {}..{} edges",
        task.n_states(),
        task.edges().len(),
        list(&mut task.branch_states(Actor::Robot)),
        list(&mut task.branch_states(Actor::Human)),
        list(&mut task.merge_states()),
        short,
        long
    )
}
