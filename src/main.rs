//! The `dashpot` binary: everything lives in the library crates; this only
//! reports an error the way a command-line tool should (one message with
//! its causes on stderr, exit code 1 — no backtrace, no panic).
use std::process::ExitCode;

/// mimalloc, not the system allocator: the solvers allocate and free
/// `n × k` blocks of 10⁶–10⁸ bytes per shift and per Lanczos run, and
/// glibc's malloc returns each to the kernel, which faults it in again,
/// zeroed, on the next use.
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Two of mimalloc's options (`mimalloc.h`, `mi_option_e`, version 3; the
/// sys crate exports no constants for them) with their defaults.
const PURGE_DELAY: (libmimalloc_sys::mi_option_t, std::ffi::c_long) = (15, 10);
const ALLOW_THP: (libmimalloc_sys::mi_option_t, std::ffi::c_long) = (43, 1);

/// Tunes mimalloc for a few very large, short-lived blocks:
///
/// - freed memory stays committed for reuse instead of being purged after
///   10 ms (medium station, 20 modes, 8 alternating runs: solve 1.13 →
///   0.94 s, kernel time 0.35 → 0.11 s);
/// - no transparent huge pages: with the kernel's usual `defrag = madvise`
///   every huge-page fault of an madvised region may compact memory first
///   (large station, 20 modes: 11.7 → 9.8 s solve, kernel time 6.7 →
///   3.3 s).
///
/// An option is left alone when its value is not mimalloc's default (set
/// by the user through `MIMALLOC_PURGE_DELAY` / `MIMALLOC_ALLOW_THP`, or a
/// mimalloc whose option table differs).
fn tune_allocator() {
    for ((option, default), value) in [(PURGE_DELAY, -1), (ALLOW_THP, 0)] {
        // SAFETY: called first in `main`, before any other thread exists
        // (the option functions are not thread safe)
        unsafe {
            if libmimalloc_sys::mi_option_get(option) == default {
                libmimalloc_sys::mi_option_set(option, value);
            }
        }
    }
}

fn main() -> ExitCode {
    tune_allocator();
    match dashpot_cli::run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", dashpot_cli::error_message(&e));
            ExitCode::FAILURE
        }
    }
}
