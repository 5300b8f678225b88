//! Which options the command line gave explicitly, as opposed to their
//! defaults (clap's `ArgMatches::value_source`): an option that the chosen
//! mode of a command does not use is refused when given (`modes --damped
//! --block 4`, `frf --tol 1e-3` with the direct method were silently
//! ignored), while its default stays harmless. A message that quotes an
//! option's value back quotes it as typed ([`shown`]): `--tol 1e-3`, not
//! the `--tol 0.001` of the parsed number's formatting.
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Display;
use std::sync::OnceLock;

use clap::parser::ValueSource;

/// The ids (field names) of the options given on the command line.
static GIVEN: OnceLock<BTreeSet<String>> = OnceLock::new();

/// The text each option given on the command line was given (its last
/// occurrence), by id.
static TYPED: OnceLock<BTreeMap<String, String>> = OnceLock::new();

/// Records the options of the (innermost) subcommand that the command
/// line gave; called once, by [`crate::run`].
pub fn record(matches: &clap::ArgMatches) {
    let mut m = matches;
    while let Some((_, sub)) = m.subcommand() {
        m = sub;
    }
    let ids: BTreeSet<String> = m
        .ids()
        .filter(|id| m.value_source(id.as_str()) == Some(ValueSource::CommandLine))
        .map(|id| id.as_str().to_string())
        .collect();
    let typed = ids
        .iter()
        .filter_map(|id| {
            let last = m.try_get_raw(id).ok().flatten()?.next_back()?;
            Some((id.clone(), last.to_string_lossy().into_owned()))
        })
        .collect();
    let _ = GIVEN.set(ids);
    let _ = TYPED.set(typed);
}

/// The option with id `id` (its field name: `"max_points"` for
/// `--max-points`) was given on the command line. False when nothing was
/// recorded (a command run from code).
pub fn given(id: &str) -> bool {
    GIVEN.get().is_some_and(|ids| ids.contains(id))
}

/// The text the command line gave for the option with id `id`, as typed
/// (`"1e-3"`, `" 5"`); `None` when it was not given (its default, or a
/// command run from code).
pub fn typed(id: &str) -> Option<&'static str> {
    TYPED.get()?.get(id).map(String::as_str)
}

/// The value of the option with id `id` for a message that quotes it
/// back: as the command line typed it, or else `value` formatted (a
/// default). Formatting the parsed number instead turned `--tol 1e-3`
/// into `--tol 0.001` and `--to 1e20` into `--to 100000000000000000000`,
/// a value the user never wrote.
pub fn shown(id: &str, value: impl Display) -> String {
    typed(id).map_or_else(|| value.to_string(), str::to_string)
}
