//! Progress on long work, for a person at a terminal: a bar where the amount of work is known,
//! a spinner with the current step and the time so far where it is not. Neither is drawn when
//! stderr is not a terminal (indicatif hides them); the spinner's steps are then printed as
//! lines, so that a log still shows how far the work came.

use std::io::IsTerminal;
use std::time::Duration;

use aware_launcher::Console;
use indicatif::{ProgressBar, ProgressStyle};

/// A bar of `total` steps named `prefix`.
pub fn bar(prefix: &'static str, total: u64) -> ProgressBar {
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template("{prefix:>8} [{bar:40}] {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix(prefix);
    bar
}

/// A [`Console`] that shows each progress line as a spinner's message (at a terminal) or
/// prints it (elsewhere); notices are always printed. `quiet` keeps only the notices.
pub struct Spinner {
    bar: Option<ProgressBar>,
    quiet: bool,
}

impl Spinner {
    pub fn new(prefix: &'static str, quiet: bool) -> Spinner {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let bar = ProgressBar::new_spinner();
            bar.set_style(
                ProgressStyle::with_template("{spinner} {prefix} [{elapsed}] {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_spinner()),
            );
            bar.set_prefix(prefix);
            bar.enable_steady_tick(Duration::from_millis(200));
            bar
        });
        Spinner { bar, quiet }
    }

    /// Removes the spinner (the work is done).
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

impl Console for Spinner {
    fn progress(&self, line: &str) {
        match (&self.bar, self.quiet) {
            (_, true) => {}
            (Some(bar), false) => bar.set_message(line.to_string()),
            (None, false) => eprintln!("{line}"),
        }
    }
    fn notice(&self, line: &str) {
        match &self.bar {
            Some(bar) => bar.suspend(|| eprintln!("{line}")),
            None => eprintln!("{line}"),
        }
    }
}
