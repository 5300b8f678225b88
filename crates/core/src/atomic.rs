//! Atomic file output: write to a temporary file beside the target, then
//! rename, so a failed or interrupted run never leaves a half-written file.
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Writes `path` through `write`, atomically. On any error the temporary
/// file is removed and the target is left untouched.
pub fn write_atomic<T>(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> io::Result<T>,
) -> io::Result<T> {
    let tmp = temp_path(path);
    let out = write_temp(&tmp, write)?;
    // a failed rename (e.g. the target is a directory) must not leave the
    // finished temporary file behind either
    std::fs::rename(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })?;
    Ok(out)
}

/// Writes several files as one output: each goes to its temporary name
/// first, and only when every one is complete are they renamed into
/// place, so a failure on any path (a read-only folder for the last of
/// three reports) leaves none of them new. On error the path that failed
/// comes with the error.
pub fn write_files_atomic(files: &[(&Path, &[u8])]) -> Result<(), (PathBuf, io::Error)> {
    let mut staged = Staged::default();
    for (path, bytes) in files {
        if let Err(e) = staged.write(path, |w| w.write_all(bytes)) {
            staged.discard();
            return Err((path.to_path_buf(), e));
        }
    }
    staged.commit()
}

/// Files written as one output through writers (what
/// [`write_files_atomic`] does for byte buffers): each
/// [`write`](Self::write) goes to the file's temporary name;
/// [`commit`](Self::commit) renames them all into place, in the order
/// written, and [`discard`](Self::discard) removes them, leaving the files
/// of an earlier run as they were.
#[derive(Debug, Default)]
pub struct Staged {
    /// `(temporary, final)` in the order of writing.
    files: Vec<(PathBuf, PathBuf)>,
}

impl Staged {
    /// Writes `path`'s temporary file through `write` (removed again on
    /// error, and nothing recorded).
    pub fn write<T>(
        &mut self,
        path: &Path,
        write: impl FnOnce(&mut BufWriter<File>) -> io::Result<T>,
    ) -> io::Result<T> {
        let tmp = temp_path(path);
        let out = write_temp(&tmp, write)?;
        self.files.push((tmp, path.to_path_buf()));
        Ok(out)
    }

    /// Removes the temporaries written.
    pub fn discard(self) {
        for (tmp, _) in &self.files {
            let _ = std::fs::remove_file(tmp);
        }
    }

    /// Renames every temporary into place. A rename that fails removes
    /// the temporaries not yet renamed and names its path.
    pub fn commit(self) -> Result<(), (PathBuf, io::Error)> {
        for (i, (tmp, path)) in self.files.iter().enumerate() {
            if let Err(e) = std::fs::rename(tmp, path) {
                for (rest, _) in &self.files[i..] {
                    let _ = std::fs::remove_file(rest);
                }
                return Err((path.clone(), e));
            }
        }
        Ok(())
    }
}

/// Writes the temporary file `tmp` through `write`, flushed and synced;
/// on any error it is removed.
fn write_temp<T>(
    tmp: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> io::Result<T>,
) -> io::Result<T> {
    let result = (|| {
        let mut w = BufWriter::new(File::create(tmp)?);
        let out = write(&mut w)?;
        w.flush()?;
        w.get_ref().sync_all()?;
        Ok(out)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(tmp);
    }
    result
}

/// The temporary name used for `path`: `.NAME.tmp-PID` in the same folder.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = format!(".{name}.tmp-{}", std::process::id());
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.join(tmp),
        _ => PathBuf::from(tmp),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leftovers(dir: &Path) -> Vec<String> {
        std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains(".tmp-"))
            .collect()
    }

    #[test]
    fn a_write_that_fails_leaves_nothing() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("out.json");
        let r = write_atomic(&path, |w| {
            w.write_all(b"half")?;
            Err::<(), _>(io::Error::other("disk full"))
        });
        assert!(r.is_err());
        assert!(!path.exists());
        assert!(leftovers(tmp.path()).is_empty());
    }

    #[test]
    fn a_rename_onto_a_directory_fails_and_leaves_no_temporary_file() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("out.json");
        std::fs::create_dir(&path).unwrap();
        let r = write_atomic(&path, |w| w.write_all(b"complete"));
        assert!(r.is_err(), "a file cannot replace a directory");
        assert!(path.is_dir(), "the directory is untouched");
        assert!(
            leftovers(tmp.path()).is_empty(),
            "{:?}",
            leftovers(tmp.path())
        );
    }

    #[test]
    fn a_set_of_files_with_one_unwritable_path_writes_none() {
        let tmp = tempfile::tempdir().unwrap();
        let (a, b) = (tmp.path().join("r.html"), tmp.path().join("r.json"));
        let bad = tmp.path().join("missing").join("r.md");
        let r = write_files_atomic(&[(&a, b"html"), (&b, b"json"), (&bad, b"md")]);
        let (path, _) = r.unwrap_err();
        assert_eq!(path, bad, "the error names the path that failed");
        assert!(!a.exists() && !b.exists(), "no report is half-delivered");
        assert!(leftovers(tmp.path()).is_empty());
        write_files_atomic(&[(&a, b"html"), (&b, b"json")]).unwrap();
        assert_eq!(std::fs::read_to_string(&b).unwrap(), "json");
        assert!(leftovers(tmp.path()).is_empty());
    }

    #[test]
    fn a_successful_write_replaces_the_target() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("out.json");
        std::fs::write(&path, "old").unwrap();
        write_atomic(&path, |w| w.write_all(b"new")).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new");
        assert!(leftovers(tmp.path()).is_empty());
    }
}
