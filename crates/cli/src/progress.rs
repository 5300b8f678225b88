//! Progress of long runs on stderr.
use std::time::Instant;

/// A bar of `len` items counted in `unit` (`"steps"`, `"frequencies"`),
/// when stderr is a terminal and not silenced by `-q`; `None` otherwise
/// (the caller then logs a line per tenth instead).
pub fn bar(len: usize, unit: &str) -> Option<indicatif::ProgressBar> {
    use std::io::IsTerminal;
    (std::io::stderr().is_terminal() && tracing::enabled!(tracing::Level::WARN)).then(|| {
        let b = indicatif::ProgressBar::new(len as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "{{bar:40}} {{pos}}/{{len}} {unit}  {{elapsed}} < {{eta}}"
            ))
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    })
}

/// When a run without a bar logs its progress: at each new tenth of the
/// work, and at least every 10 s.
pub struct Tenths {
    started: Instant,
    last_tenth: usize,
    last_time: Instant,
}

impl Tenths {
    pub fn new() -> Self {
        let now = Instant::now();
        Tenths {
            started: now,
            last_tenth: 0,
            last_time: now,
        }
    }

    /// `Some((elapsed, eta))` in seconds when a line is due after `done`
    /// of `total`. The 10 s rule reads the clock only when `check_time`
    /// (a caller called every few microseconds asks every so often).
    pub fn due(&mut self, done: usize, total: usize, check_time: bool) -> Option<(f64, f64)> {
        let tenth = done * 10 / total.max(1);
        if tenth > self.last_tenth || (check_time && self.last_time.elapsed().as_secs() >= 10) {
            self.last_tenth = tenth;
            self.last_time = Instant::now();
            let el = self.started.elapsed().as_secs_f64();
            Some((
                el,
                el / done.max(1) as f64 * total.saturating_sub(done) as f64,
            ))
        } else {
            None
        }
    }
}

impl Default for Tenths {
    fn default() -> Self {
        Self::new()
    }
}
