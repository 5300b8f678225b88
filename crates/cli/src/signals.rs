//! How the process meets the signals a user sends it.
//!
//! - **Broken pipe.** The Rust runtime ignores `SIGPIPE`, so a `println!`
//!   into a closed pipe (`dashpot frf … | head -1`) panicked with "failed
//!   printing to stdout". [`default_sigpipe`] gives `SIGPIPE` back its
//!   default: the process ends quietly, as `cat` and `grep` do.
//! - **Ctrl-C, `kill`, a closed terminal** during a run that streams its
//!   output into temporary files (`simulate`, `export`, `modes --vtu`):
//!   while a [`Catch`] lives, the first `SIGINT`, `SIGTERM` or `SIGHUP`
//!   only sets a flag ([`received`]) that the run checks (`simulate`
//!   between steps, `export` while its writer thread works); it then stops
//!   with an error, its temporary files removed, and `main` ends the
//!   process by the same signal ([`reraise`]), so the shell sees an
//!   interrupted command. A second signal ends the process at once. A
//!   signal the process ignored when it started (as under `nohup`) stays
//!   ignored; before the first [`Catch`] and once none lives, the signals
//!   have their default action (they end the process).
//!
//! The handlers are signal-hook's (its registry chains them and runs only
//! async-signal-safe code in them): per signal, one permanent action
//! emulates the default action while no [`Catch`] lives
//! ([`signal_hook::flag::register_conditional_default`] on `IDLE`; the
//! registry's handler, once installed, stays, and without it a signal
//! after the last [`Catch`] would do nothing), and while one lives, a
//! second conditional default armed by the first signal, then the actions
//! that arm it and record the signal, unregistered when the last
//! [`Catch`] is dropped ([`signal_hook::low_level::unregister`]).
//! signal-hook can neither read a signal's disposition nor set one to
//! the default without raising it, so two `libc` calls remain: setting
//! `SIGPIPE` to `SIG_DFL` and reading (never changing) whether a signal
//! is ignored.
#[cfg(unix)]
use std::sync::atomic::AtomicBool;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The signal a [`Catch`] received, 0 for none.
static RECEIVED: AtomicUsize = AtomicUsize::new(0);

/// Set by the first signal a [`Catch`] received: the next one ends the
/// process.
#[cfg(unix)]
static ARMED: AtomicBool = AtomicBool::new(false);

/// True while no [`Catch`] lives: the signals have their default action.
#[cfg(unix)]
static IDLE: AtomicBool = AtomicBool::new(true);

/// `SIGPIPE` back to its default action (end the process).
pub fn default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to the default is always
    // sound (signal-hook has no call that does only this)
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(unix)]
mod unix {
    use std::sync::{Mutex, OnceLock};

    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    use signal_hook::flag;
    use signal_hook::low_level;
    use signal_hook::SigId;

    use super::{ARMED, IDLE, RECEIVED};

    /// The live [`super::Catch`]es and, while there are any, the actions
    /// they registered.
    pub(super) struct Live {
        count: usize,
        ids: Vec<SigId>,
    }

    pub(super) static LIVE: Mutex<Live> = Mutex::new(Live {
        count: 0,
        ids: Vec::new(),
    });

    /// Whether `sig` is ignored (`SIG_IGN`); only reads the disposition.
    fn ignored(sig: libc::c_int) -> bool {
        // SAFETY: an all-zero `sigaction` is a valid value to be written
        // into; a null new action only reads the current one
        unsafe {
            let mut old: libc::sigaction = std::mem::zeroed();
            libc::sigaction(sig, std::ptr::null(), &mut old) == 0
                && old.sa_sigaction == libc::SIG_IGN
        }
    }

    /// The signals caught: `SIGINT`, `SIGTERM`, `SIGHUP` less those the
    /// process ignored before the first [`super::Catch`], each with its
    /// permanent default-while-idle action registered.
    fn caught() -> &'static [libc::c_int] {
        static CAUGHT: OnceLock<Vec<libc::c_int>> = OnceLock::new();
        CAUGHT.get_or_init(|| {
            [SIGINT, SIGTERM, SIGHUP]
                .into_iter()
                .filter(|&sig| !ignored(sig))
                .filter(
                    |&sig| match flag::register_conditional_default(sig, &IDLE) {
                        Ok(_) => true,
                        Err(e) => {
                            tracing::warn!("signal {sig} cannot be caught ({e}): it ends the run");
                            false
                        }
                    },
                )
                .collect()
        })
    }

    impl Live {
        /// One more [`super::Catch`]: the first registers the actions.
        pub(super) fn enter(&mut self) {
            if self.count == 0 {
                for &sig in caught() {
                    // the order matters: the default runs only once the
                    // first signal has armed it
                    let ids = [
                        flag::register_conditional_default(sig, &ARMED),
                        flag::register(sig, &ARMED),
                        flag::register_usize(sig, &RECEIVED, sig as usize),
                    ];
                    for id in ids {
                        match id {
                            Ok(id) => self.ids.push(id),
                            Err(e) => tracing::warn!("signal {sig} cannot be caught: {e}"),
                        }
                    }
                }
                IDLE.store(false, std::sync::atomic::Ordering::SeqCst);
            }
            self.count += 1;
        }

        /// One [`super::Catch`] less: the last unregisters the actions
        /// (the default action first, so no signal meanwhile is lost).
        pub(super) fn leave(&mut self) {
            self.count -= 1;
            if self.count == 0 {
                IDLE.store(true, std::sync::atomic::Ordering::SeqCst);
                for id in self.ids.drain(..) {
                    low_level::unregister(id);
                }
            }
        }
    }
}

/// While alive, `SIGINT`, `SIGTERM` and `SIGHUP` set [`received`] instead
/// of ending the process (a signal the process ignored, as under `nohup`,
/// stays ignored); dropping the last one gives them back their default
/// action. Several may live at once.
pub struct Catch {
    _private: (),
}

/// Starts catching the interrupting signals (module docs).
pub fn catch() -> Catch {
    #[cfg(unix)]
    unix::LIVE.lock().unwrap_or_else(|e| e.into_inner()).enter();
    Catch { _private: () }
}

impl Drop for Catch {
    fn drop(&mut self) {
        #[cfg(unix)]
        unix::LIVE.lock().unwrap_or_else(|e| e.into_inner()).leave();
    }
}

/// The signal caught since the process started, if any.
pub fn received() -> Option<i32> {
    match RECEIVED.load(Ordering::SeqCst) {
        0 => None,
        sig => i32::try_from(sig).ok(),
    }
}

/// Ends the process by the signal a [`Catch`] received, with its default
/// action (the exit status a shell expects of an interrupted command,
/// 128 + the signal's number); returns when none was received.
pub fn reraise() {
    #[cfg(unix)]
    if let Some(sig) = received() {
        // restores the default action, unblocks the signal and raises it
        // (aborts if that does not end the process)
        let _ = signal_hook::low_level::emulate_default_handler(sig);
    }
}
