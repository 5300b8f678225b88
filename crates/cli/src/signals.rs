//! How the process meets the signals a user sends it.
//!
//! - **Broken pipe.** The Rust runtime ignores `SIGPIPE`, so a `println!`
//!   into a closed pipe (`dashpot frf … | head -1`) panicked with "failed
//!   printing to stdout". [`default_sigpipe`] gives `SIGPIPE` back its
//!   default: the process ends quietly, as `cat` and `grep` do.
//! - **Ctrl-C, `kill`, a closed terminal** during a run that streams its
//!   output into temporary files (`simulate`, `export`): while a [`Catch`]
//!   lives, the first `SIGINT`, `SIGTERM` or `SIGHUP` only sets a flag
//!   ([`received`]) that the run checks (`simulate` between steps, `export`
//!   while its writer thread works); it then stops with an error, its
//!   temporary files removed, and `main` ends the process by the same
//!   signal ([`reraise`]), so the shell sees an interrupted command. A
//!   second signal ends the process at once.
use std::sync::atomic::{AtomicI32, Ordering};

/// The signal a [`Catch`] received, 0 for none.
static RECEIVED: AtomicI32 = AtomicI32::new(0);

/// `SIGPIPE` back to its default action (end the process).
pub fn default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to the default is always sound
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(unix)]
const CAUGHT: [libc::c_int; 3] = [libc::SIGINT, libc::SIGTERM, libc::SIGHUP];

#[cfg(unix)]
extern "C" fn on_signal(sig: libc::c_int) {
    // only async-signal-safe calls: an atomic swap, signal, raise
    if RECEIVED.swap(sig, Ordering::SeqCst) != 0 {
        // SAFETY: the default action ends the process
        unsafe {
            libc::signal(sig, libc::SIG_DFL);
            libc::raise(sig);
        }
    }
}

/// While alive, `SIGINT`, `SIGTERM` and `SIGHUP` set [`received`] instead
/// of ending the process (a signal the process ignored, as under `nohup`,
/// stays ignored); dropping it restores the previous handlers.
pub struct Catch {
    #[cfg(unix)]
    previous: Vec<(libc::c_int, libc::sighandler_t)>,
}

/// Starts catching the interrupting signals (module docs).
pub fn catch() -> Catch {
    #[cfg(unix)]
    {
        let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
        let previous = CAUGHT
            .iter()
            .filter_map(|&sig| {
                // SAFETY: `on_signal` makes only async-signal-safe calls
                let old = unsafe { libc::signal(sig, handler) };
                if old == libc::SIG_IGN {
                    // SAFETY: restoring the disposition just read
                    unsafe { libc::signal(sig, libc::SIG_IGN) };
                    return None;
                }
                Some((sig, old))
            })
            .collect();
        Catch { previous }
    }
    #[cfg(not(unix))]
    Catch {}
}

impl Drop for Catch {
    fn drop(&mut self) {
        #[cfg(unix)]
        for &(sig, old) in &self.previous {
            // SAFETY: restoring a disposition read from `signal`
            unsafe { libc::signal(sig, old) };
        }
    }
}

/// The signal caught since the process started, if any.
pub fn received() -> Option<i32> {
    match RECEIVED.load(Ordering::SeqCst) {
        0 => None,
        sig => Some(sig),
    }
}

/// Ends the process by the signal a [`Catch`] received, with its default
/// action (the exit status a shell expects of an interrupted command,
/// 128 + the signal's number); returns when none was received.
pub fn reraise() {
    #[cfg(unix)]
    if let Some(sig) = received() {
        // SAFETY: the default action of SIGINT/SIGTERM/SIGHUP ends the process
        unsafe {
            libc::signal(sig, libc::SIG_DFL);
            libc::raise(sig);
        }
    }
}
