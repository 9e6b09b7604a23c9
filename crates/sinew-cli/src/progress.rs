//! Progress bars for the long commands (`bench`, `render` of a GIF, `sample` of several
//! animations): drawn on standard error when it is a terminal, nothing when it is not (a
//! pipe, a file, CI) or with `--quiet`.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};

use indicatif::{ProgressBar, ProgressStyle};

static QUIET: AtomicBool = AtomicBool::new(false);

/// `--quiet`: no progress bar for the rest of the process.
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

/// A bar of `len` steps saying `what`; hidden (every call on it does nothing) with `--quiet`
/// or when standard error is not a terminal. Clear it with `finish_and_clear` when done, so
/// that the command's own output is all that stays.
pub fn bar(len: u64, what: &str) -> ProgressBar {
    if QUIET.load(Ordering::Relaxed) || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    let style = ProgressStyle::with_template("{msg} [{bar:32}] {pos}/{len} ({elapsed})")
        .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style.progress_chars("=> "));
    bar.set_message(what.to_owned());
    bar
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Tests run with standard error captured (not a terminal), and `--quiet` hides it too.
    #[test]
    fn hidden_off_a_terminal_and_when_quiet() {
        assert!(bar(10, "test").is_hidden() || std::io::stderr().is_terminal());
        set_quiet(true);
        assert!(bar(10, "test").is_hidden());
        set_quiet(false);
    }
}
