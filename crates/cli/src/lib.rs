//! The `dashpot` command line. Parses text into typed options once, at the
//! edge, and dispatches to the library crates; no physics lives here.
use clap::{CommandFactory, FromArgMatches};

pub mod commands;
pub mod given;
pub mod hz;
pub mod memory;
pub mod model;
pub mod output;
pub mod progress;
pub mod signals;

/// Parses the command line, sets up logging and runs the chosen command.
pub fn run() -> anyhow::Result<()> {
    signals::default_sigpipe();
    let matches = command().get_matches();
    given::record(&matches);
    let cli = commands::Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    init_logging(cli.global.verbose, cli.global.quiet);
    if let Some(threads) = cli.global.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(usize::from(threads))
            .build_global()
            .map_err(|e| anyhow::anyhow!("cannot set up {threads} threads: {e}"))?;
    }
    commands::dispatch(cli.command)
}

/// The command line of [`commands::Cli`], with every option that takes a
/// value accepting one that starts with a minus sign: `--count -3` is then
/// refused by the option's own parser (`invalid value '-3' for '--count
/// <N>'`, or the command's range check for a float such as `--min-freq
/// -1`) instead of clap's `unexpected argument '-3' found`, whose tip
/// (`use '-- -3'`) does not work for an option.
pub fn command() -> clap::Command {
    fn allow_negative(cmd: clap::Command) -> clap::Command {
        cmd.mut_args(|a| {
            if a.get_action().takes_values() && !a.is_positional() {
                a.allow_negative_numbers(true)
            } else {
                a
            }
        })
        .mut_subcommands(allow_negative)
    }
    allow_negative(commands::Cli::command())
}

fn init_logging(verbose: u8, quiet: bool) {
    use tracing_subscriber::EnvFilter;
    let default = if quiet {
        "error"
    } else {
        match verbose {
            // the dashpot crates' info lines (the progress of a run whose
            // stderr is not a terminal), but not batch's line per case
            // (dashpot_batch::runner::PROGRESS_TARGET): -v shows those
            0 => "warn,dashpot=info,dashpot_batch::case=warn",
            // -v: the dashpot crates' debug lines too (per-restart Lanczos
            // residuals, each Sturm count); before, -v was "info", which
            // the default already showed for them
            1 => "info,dashpot=debug",
            2 => "debug",
            _ => "trace",
        }
    };
    let filter = EnvFilter::try_from_env("DASHPOT_LOG").unwrap_or_else(|_| EnvFilter::new(default));
    use std::io::IsTerminal;
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        // colour codes only for a terminal: in a log file or a pipe they
        // were `ESC[2m…` noise around every line
        .with_ansi(std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none())
        .with_target(false)
        .try_init();
}

/// The one-line message of an error and its causes, `outer: cause: …`,
/// as `{e:#}` would print it but without repeating a cause that its
/// parent's message already ends with (library errors such as
/// `"{path}: {source}"` show their source and also return it from
/// `source()`, for callers that print only the top message).
pub fn error_message(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.ends_with(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg
}

#[cfg(test)]
mod tests {
    use super::error_message;

    #[test]
    fn a_cause_already_in_its_parents_message_is_printed_once() {
        #[derive(Debug)]
        struct Io {
            source: std::io::Error,
        }
        impl std::fmt::Display for Io {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "m.toml: {}", self.source)
            }
        }
        impl std::error::Error for Io {
            fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
                Some(&self.source)
            }
        }
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let e = anyhow::Error::new(Io { source: io }).context("loading the controller");
        assert_eq!(
            error_message(&e),
            "loading the controller: m.toml: no such file"
        );
        // a cause the parent does not show is kept
        let e = anyhow::anyhow!("disk full").context("writing report.html");
        assert_eq!(error_message(&e), "writing report.html: disk full");
    }
}
