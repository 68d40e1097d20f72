//! Progress bars of the long commands (replay, blackout, noise), on a terminal only.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;
use vislink_io::Progress;

/// A progress bar drawn on standard error from a [`Progress`] count while a command runs,
/// by a thread of its own; nothing when standard error is not a terminal (a pipe, a file,
/// the tests), so that outputs stay exactly the program's results.
pub(crate) struct Bar {
    count: Progress,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Bar {
    /// Starts drawing `count` in `unit`s (`rows`, `seeds`, `schemes`), if standard error is a
    /// terminal.
    pub(crate) fn start(count: &Progress, unit: &'static str) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let thread = std::io::stderr().is_terminal().then(|| {
            let (count, stop) = (count.clone(), Arc::clone(&stop));
            std::thread::spawn(move || draw(&count, &stop, unit))
        });
        Bar {
            count: count.clone(),
            stop,
            thread,
        }
    }

    /// The count the command adds to.
    pub(crate) fn count(&self) -> &Progress {
        &self.count
    }
}

impl Drop for Bar {
    /// Stops and clears the bar.
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// Redraws the bar ten times a second until `stop`, from half a second on (a shorter run
/// shows no bar).
fn draw(count: &Progress, stop: &AtomicBool, unit: &'static str) {
    for _ in 0..5 {
        std::thread::sleep(Duration::from_millis(100));
        if stop.load(Ordering::Relaxed) {
            return;
        }
    }
    let bar = ProgressBar::hidden();
    bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
    let mut sized = false;
    while !stop.load(Ordering::Relaxed) {
        if let (Some(total), false) = (count.total(), sized) {
            bar.set_length(total);
            bar.set_style(
                ProgressStyle::with_template(&format!(
                    "{{bar:40}} {{pos}}/{{len}} {unit} ({{per_sec}}, {{eta}} left)"
                ))
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            sized = true;
        } else if !sized {
            bar.set_style(
                ProgressStyle::with_template(&format!("{{spinner}} {{pos}} {unit} ({{per_sec}})"))
                    .unwrap_or_else(|_| ProgressStyle::default_spinner()),
            );
        }
        bar.set_position(count.done());
        std::thread::sleep(Duration::from_millis(100));
    }
    bar.finish_and_clear();
}
