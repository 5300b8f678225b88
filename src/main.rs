//! The `dashpot` binary: everything lives in the library crates; this only
//! reports an error the way a command-line tool should (one message with
//! its causes on stderr, exit code 1 — no backtrace, no panic; a run
//! interrupted by a signal ends by that signal).
use std::process::ExitCode;

/// mimalloc, not the system allocator: the solvers allocate and free
/// `n × k` blocks of 10⁶–10⁸ bytes per shift and per Lanczos run, and
/// glibc's malloc returns each to the kernel, which faults it in again,
/// zeroed, on the next use. Medium station, 20 modes, 8 alternating runs
/// (2026-12-14): process wall 1.49 → 1.20 s, kernel time 0.47 → 0.18 s.
/// mimalloc's own defaults are kept: turning off its transparent huge
/// pages (`MIMALLOC_ALLOW_THP=0`) or its purging (`MIMALLOC_PURGE_DELAY=-1`)
/// measured no faster on the medium or the large station.
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    match dashpot_cli::run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", dashpot_cli::error_message(&e));
            // a run stopped by Ctrl-C (after removing its partial output)
            // ends by that signal, as the shell expects
            dashpot_cli::signals::reraise();
            ExitCode::FAILURE
        }
    }
}
