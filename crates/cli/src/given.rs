//! Which options the command line gave explicitly, as opposed to their
//! defaults (clap's `ArgMatches::value_source`): an option that the chosen
//! mode of a command does not use is refused when given (`modes --damped
//! --block 4`, `frf --tol 1e-3` with the direct method were silently
//! ignored), while its default stays harmless.
use std::collections::BTreeSet;
use std::sync::OnceLock;

use clap::parser::ValueSource;

/// The ids (field names) of the options given on the command line.
static GIVEN: OnceLock<BTreeSet<String>> = OnceLock::new();

/// Records the options of the (innermost) subcommand that the command
/// line gave; called once, by [`crate::run`].
pub fn record(matches: &clap::ArgMatches) {
    let mut m = matches;
    while let Some((_, sub)) = m.subcommand() {
        m = sub;
    }
    let ids = m
        .ids()
        .filter(|id| m.value_source(id.as_str()) == Some(ValueSource::CommandLine))
        .map(|id| id.as_str().to_string())
        .collect();
    let _ = GIVEN.set(ids);
}

/// The option with id `id` (its field name: `"max_points"` for
/// `--max-points`) was given on the command line. False when nothing was
/// recorded (a command run from code).
pub fn given(id: &str) -> bool {
    GIVEN.get().is_some_and(|ids| ids.contains(id))
}
