//! Progress of long runs on stderr.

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
