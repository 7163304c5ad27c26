//! Progress bars for long runs (load stepping, sweeps, calibration, discovery, optimization),
//! through `indicatif`. They draw on stderr and only when it is a terminal: a piped or
//! redirected run prints no bar, so logs and captured output stay clean.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::time::Duration;

/// A bar of `len` steps labelled `label` on stderr, hidden when stderr is not a terminal.
/// Lines printed through [`ProgressBar::println`] appear above it (and not at all when hidden).
pub fn progress_bar(len: u64, label: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let style = ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr()).with_style(style);
    bar.set_prefix(label.to_string());
    bar
}

/// A spinner labelled `label` for a run of unknown length (it ticks by itself), hidden when
/// stderr is not a terminal.
pub fn progress_spinner(label: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let style = ProgressStyle::with_template("{spinner} {prefix} {msg} ({elapsed})")
        .unwrap_or_else(|_| ProgressStyle::default_spinner());
    let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr()).with_style(style);
    bar.set_prefix(label.to_string());
    bar.enable_steady_tick(Duration::from_millis(200));
    bar
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bars_are_hidden_off_a_terminal() {
        // Test harnesses capture stderr, so it is not a terminal here (as in a piped run).
        if std::io::stderr().is_terminal() {
            return;
        }
        let bar = progress_bar(3, "test");
        assert!(bar.is_hidden());
        bar.inc(1);
        assert_eq!(bar.position(), 1, "a hidden bar still counts");
        assert!(progress_spinner("test").is_hidden());
    }
}
