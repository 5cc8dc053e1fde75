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

/// A [`Console`] at a terminal: a spinner whose message is the latest progress line, or a bar
/// of the session's episodes with the progress lines printed above it; elsewhere (or with
/// nothing drawn) the lines are printed. Notices are always printed. `quiet` keeps only the
/// notices.
pub struct Live {
    bar: Option<ProgressBar>,
    quiet: bool,
    /// Lines go above the bar (the episode bar) instead of into its message (the spinner).
    lines_above: bool,
}

impl Live {
    /// A spinner named `prefix`, with the time so far.
    pub fn new(prefix: &'static str, quiet: bool) -> Live {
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
        Live {
            bar,
            quiet,
            lines_above: false,
        }
    }

    /// A bar of `total` episodes named `prefix` under the lines; none when `shared`, the
    /// terminal being a person's screen (a line-protocol board speaks on it).
    pub fn episodes(prefix: &'static str, total: u64, quiet: bool, shared: bool) -> Live {
        let bar = (!quiet && !shared && std::io::stderr().is_terminal())
            .then(|| self::bar(prefix, total));
        Live {
            bar,
            quiet,
            lines_above: true,
        }
    }

    /// Removes the spinner or the bar (the work is done).
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

impl Console for Live {
    fn progress(&self, line: &str) {
        match (&self.bar, self.quiet) {
            (_, true) => {}
            (Some(bar), false) if self.lines_above => bar.println(line),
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
    fn episodes(&self, done: usize, _total: usize) {
        if let (Some(bar), true) = (&self.bar, self.lines_above) {
            bar.set_position(done as u64);
        }
    }
}
