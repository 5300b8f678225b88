//! Directory exports that leave nothing half-written: every file goes into
//! a staging directory beside the target, and only when all of them are
//! complete are they moved into place (the staging directory renamed to a
//! new target, or its files renamed into an existing one). On failure the
//! staging directory is removed and the target is untouched.
//!
//! A process that stops an export from outside (the CLI on Ctrl-C)
//! takes [`hold`] first: while it is held no export creates its staging
//! directory or moves one into place, so the staging directory it then
//! removes is one no commit is reading, and the target is either
//! untouched or complete.
use std::path::Path;
use std::sync::{Mutex, MutexGuard};

use dashpot_core::atomic::temp_path;

/// Held while an export creates its staging directory or moves it into
/// place, and by [`hold`].
static STAGING: Mutex<()> = Mutex::new(());

/// Blocks every directory export of this process from creating its
/// staging directory (`temp_path(dir)`) or moving it into place until
/// the guard is dropped; waits for one doing so now. For a caller that
/// removes the staging directory of an export running on another thread
/// and then ends the process.
pub fn hold() -> MutexGuard<'static, ()> {
    // a poisoned lock guards no data: go on
    STAGING.lock().unwrap_or_else(|e| e.into_inner())
}

/// Runs `write` on a fresh staging directory for `dir`, then moves its
/// files into `dir`. `io_err` turns an OS error on a path into `E`.
///
/// `family` names every file an export of this kind can write. Those of
/// them that an earlier export left in an existing `dir` and this one did
/// not write (the `B.petsc` of a model with a controller, after an export
/// without one) are removed, so the directory never mixes two exports.
/// Other files in `dir` are left alone.
pub(crate) fn write_dir<E>(
    dir: &Path,
    family: &[&str],
    io_err: impl Fn(&Path, std::io::Error) -> E,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    let staging = temp_path(dir);
    {
        let _held = hold();
        let _ = std::fs::remove_dir_all(&staging);
        std::fs::create_dir_all(&staging).map_err(|e| io_err(&staging, e))?;
    }
    let result = write(&staging).and_then(|()| {
        let _held = hold();
        if dir.is_dir() {
            let entries = std::fs::read_dir(&staging).map_err(|e| io_err(&staging, e))?;
            let mut written = Vec::new();
            for entry in entries {
                let entry = entry.map_err(|e| io_err(&staging, e))?;
                let to = dir.join(entry.file_name());
                std::fs::rename(entry.path(), &to).map_err(|e| io_err(&to, e))?;
                written.push(entry.file_name());
            }
            for name in family {
                let stale = dir.join(name);
                if !written
                    .iter()
                    .any(|w| w.as_os_str() == std::ffi::OsStr::new(name))
                    && stale.is_file()
                {
                    std::fs::remove_file(&stale).map_err(|e| io_err(&stale, e))?;
                    tracing::info!("removed {} (left by an earlier export)", stale.display());
                }
            }
            std::fs::remove_dir(&staging).map_err(|e| io_err(&staging, e))
        } else {
            std::fs::rename(&staging, dir).map_err(|e| io_err(dir, e))
        }
    });
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&staging);
    }
    result
}

/// Removes an export's staging directory, retrying while files the
/// writer creates meanwhile make it non-empty (once it is gone the writer
/// can create none). For the holder of [`hold`].
pub fn remove_staging(dir: &Path) -> std::io::Result<()> {
    let staging = temp_path(dir);
    let mut last = Ok(());
    for _ in 0..100 {
        match std::fs::remove_dir_all(&staging) {
            Ok(()) => return Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
            Err(e) => last = Err(e),
        }
    }
    last
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fail_after_one_file(staging: &Path) -> Result<(), std::io::Error> {
        std::fs::write(staging.join("K.mtx"), "new")?;
        Err(std::io::Error::other("disk full"))
    }

    fn leftovers(parent: &Path) -> Vec<String> {
        std::fs::read_dir(parent)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains(".tmp-"))
            .collect()
    }

    #[test]
    fn a_failure_leaves_no_new_directory_and_no_staging() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("out");
        let r = write_dir(&dir, &[], |_, e| e, fail_after_one_file);
        assert!(r.is_err());
        assert!(!dir.exists(), "no half-written export");
        assert!(leftovers(tmp.path()).is_empty());
    }

    #[test]
    fn a_failure_leaves_an_existing_directory_as_it_was() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("out");
        std::fs::create_dir(&dir).unwrap();
        std::fs::write(dir.join("K.mtx"), "old").unwrap();
        std::fs::write(dir.join("M.mtx"), "old").unwrap();
        assert!(write_dir(&dir, &[], |_, e| e, fail_after_one_file).is_err());
        for f in ["K.mtx", "M.mtx"] {
            assert_eq!(std::fs::read_to_string(dir.join(f)).unwrap(), "old", "{f}");
        }
        assert!(leftovers(tmp.path()).is_empty());
    }

    #[test]
    fn success_moves_every_file_into_an_existing_directory() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("out");
        std::fs::create_dir(&dir).unwrap();
        std::fs::write(dir.join("K.mtx"), "old").unwrap();
        std::fs::write(dir.join("notes.txt"), "user").unwrap();
        // the earlier export had a controller: its B.mtx is stale now
        std::fs::write(dir.join("B.mtx"), "old").unwrap();
        write_dir(
            &dir,
            &["K.mtx", "M.mtx", "B.mtx"],
            |_, e| e,
            |s| {
                std::fs::write(s.join("K.mtx"), "new")?;
                std::fs::write(s.join("M.mtx"), "new")
            },
        )
        .unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("K.mtx")).unwrap(), "new");
        assert_eq!(std::fs::read_to_string(dir.join("M.mtx")).unwrap(), "new");
        assert_eq!(
            std::fs::read_to_string(dir.join("notes.txt")).unwrap(),
            "user",
            "a file outside the export's family is left alone"
        );
        assert!(
            !dir.join("B.mtx").exists(),
            "the earlier export's B.mtx is removed"
        );
        assert!(leftovers(tmp.path()).is_empty());
    }
}
