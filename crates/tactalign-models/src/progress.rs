//! Progress of long work (training, aligning, rollouts, generation): an indicatif
//! bar on a terminal; where stderr is not a terminal (a pipeline stage's log, a
//! SLURM job, `--jobs 2`), one plain line at once and then every
//! [`LOG_INTERVAL`], with the count, the bar's message (the loss), the rate and
//! the time left.

use std::fmt;
use std::io::{IsTerminal, Write};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle, TermLike};

/// How often a log line is written where stderr is not a terminal.
pub const LOG_INTERVAL: Duration = Duration::from_secs(10);

/// A bar of `len` steps drawn with `terminal` (an indicatif template) on a
/// terminal, or written as lines of `log` (a template without the bar) every
/// [`LOG_INTERVAL`] otherwise.
pub fn bar(len: u64, terminal: &str, log: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    let on_terminal = std::io::stderr().is_terminal();
    let template = if on_terminal { terminal } else { log };
    let style = ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style.progress_chars("=> "));
    if !on_terminal {
        let lines = LogLines::new(Box::new(std::io::stderr()), LOG_INTERVAL);
        bar.set_draw_target(ProgressDrawTarget::term_like_with_hz(Box::new(lines), 1));
    }
    bar
}

/// The project's progress bar over `len` `unit`s, labelled `prefix` (with the
/// bar's message, for example the loss, after the count).
pub fn progress_bar(len: usize, prefix: &'static str, unit: &str) -> ProgressBar {
    let terminal = format!("{{prefix}} [{{bar:30}}] {{pos}}/{{len}} {unit} {{msg}} ({{per_sec}}, eta {{eta}})");
    let log = format!("{{prefix}}: {{pos}}/{{len}} {unit} {{msg}} ({{per_sec}}, {{elapsed}} in, eta {{eta}})");
    let bar = bar(len as u64, &terminal, &log);
    bar.set_prefix(prefix);
    bar
}

/// An indicatif terminal that keeps each drawn state as one line and writes it to
/// `out` at most once per `interval` (the first at once).
struct LogLines {
    interval: Duration,
    state: Mutex<LogState>,
}

struct LogState {
    /// The state being drawn, until the draw flushes.
    line: String,
    /// When the last line was written.
    written: Option<Instant>,
    out: Box<dyn Write + Send>,
}

impl LogLines {
    fn new(out: Box<dyn Write + Send>, interval: Duration) -> Self {
        Self { interval, state: Mutex::new(LogState { line: String::new(), written: None, out }) }
    }

    fn with_state(&self, f: impl FnOnce(&mut LogState) -> std::io::Result<()>) -> std::io::Result<()> {
        let mut state = self.state.lock().map_err(|_| std::io::Error::other("progress log poisoned"))?;
        f(&mut state)
    }
}

impl fmt::Debug for LogLines {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LogLines").field("interval", &self.interval).finish_non_exhaustive()
    }
}

impl TermLike for LogLines {
    fn width(&self) -> u16 {
        // Wide enough that no state wraps; the filler spaces are trimmed.
        400
    }

    fn height(&self) -> u16 {
        u16::MAX
    }

    fn move_cursor_up(&self, _: usize) -> std::io::Result<()> {
        Ok(())
    }

    fn move_cursor_down(&self, _: usize) -> std::io::Result<()> {
        Ok(())
    }

    fn move_cursor_right(&self, _: usize) -> std::io::Result<()> {
        Ok(())
    }

    fn move_cursor_left(&self, _: usize) -> std::io::Result<()> {
        Ok(())
    }

    fn write_line(&self, s: &str) -> std::io::Result<()> {
        self.write_str(s)
    }

    fn write_str(&self, s: &str) -> std::io::Result<()> {
        self.with_state(|state| {
            state.line.push_str(s.trim_matches('\r'));
            Ok(())
        })
    }

    fn clear_line(&self) -> std::io::Result<()> {
        self.with_state(|state| {
            state.line.clear();
            Ok(())
        })
    }

    fn flush(&self) -> std::io::Result<()> {
        self.with_state(|state| {
            let line = std::mem::take(&mut state.line);
            let due = state.written.is_none_or(|t| t.elapsed() >= self.interval);
            if due && !line.trim().is_empty() {
                writeln!(state.out, "{}", line.trim_end())?;
                state.out.flush()?;
                state.written = Some(Instant::now());
            }
            Ok(())
        })
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;

    /// A `Write` into a shared buffer.
    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);

    impl Write for Shared {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }

        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    fn draw(lines: &LogLines, text: &str) {
        lines.clear_line().unwrap();
        lines.write_str("\r").unwrap();
        lines.write_str(text).unwrap();
        lines.write_str("     ").unwrap();
        lines.flush().unwrap();
    }

    #[test]
    fn one_line_at_once_then_one_per_interval() {
        let out = Shared::default();
        let lines = LogLines::new(Box::new(out.clone()), Duration::from_secs(3600));
        draw(&lines, "train: 1/10 steps");
        draw(&lines, "train: 2/10 steps");
        draw(&lines, "   ");
        assert_eq!(String::from_utf8(out.0.lock().unwrap().clone()).unwrap(), "train: 1/10 steps\n");
        let every = Shared::default();
        let lines = LogLines::new(Box::new(every.clone()), Duration::ZERO);
        draw(&lines, "a");
        draw(&lines, "b");
        assert_eq!(String::from_utf8(every.0.lock().unwrap().clone()).unwrap(), "a\nb\n");
    }
}
