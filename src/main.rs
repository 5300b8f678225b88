//! The `dashpot` binary: everything lives in the library crates; this only
//! reports an error the way a command-line tool should (one message with
//! its causes on stderr, exit code 1 — no backtrace, no panic).
use std::process::ExitCode;

fn main() -> ExitCode {
    match dashpot_cli::run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", dashpot_cli::error_message(&e));
            ExitCode::FAILURE
        }
    }
}
