//! Progress on a terminal: one bar per run (indicatif hides itself when
//! stderr is not a terminal, so logs and CI stay clean).

use indicatif::{ProgressBar, ProgressStyle};
use maple_core::maple::Reporter;
use maple_core::search::IterRecord;

/// A [`Reporter`] drawing indicatif bars.
pub struct Progress {
    bar: Option<ProgressBar>,
}

impl Progress {
    pub fn new() -> Self {
        Self { bar: None }
    }
    pub fn finish(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
    }
}

impl Reporter for Progress {
    fn stage(&mut self, name: &str) {
        self.finish();
        if console_is_terminal() {
            eprintln!("== {name}");
        }
    }
    fn begin_run(&mut self, label: &str, iterations: u64, done: u64) {
        self.finish();
        let bar = ProgressBar::new(iterations);
        bar.set_style(
            ProgressStyle::with_template("{prefix:>14} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_prefix(label.to_string());
        bar.set_position(done);
        self.bar = Some(bar);
    }
    fn iteration(&mut self, _label: &str, r: &IterRecord) {
        if let Some(b) = &self.bar {
            b.set_position(r.iteration);
            b.set_message(format!("return {:.1}, {} steps", -r.best_cost, r.env_steps));
        }
    }
    fn end_run(&mut self, _label: &str) {
        self.finish();
    }
}

fn console_is_terminal() -> bool {
    use std::io::IsTerminal;
    std::io::stderr().is_terminal()
}
