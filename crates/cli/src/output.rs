//! Output paths, checked before a run: a solve of minutes must not end in
//! "cannot write" because a folder was mistyped.
use std::path::Path;

use anyhow::bail;

/// Refuses, before anything is computed, a file path that can only fail
/// when the result is written: an existing directory, or a parent folder
/// that does not exist. `flag` names the option in the message.
pub fn check_file(flag: &str, path: &Path) -> anyhow::Result<()> {
    if path.is_dir() {
        bail!(
            "{flag} {}: is a directory; give the file to write",
            path.display()
        );
    }
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        if !parent.is_dir() {
            bail!(
                "{flag} {}: the folder {} does not exist",
                path.display(),
                parent.display()
            );
        }
    }
    Ok(())
}

/// [`check_file`] of an optional path.
pub fn check_file_opt(flag: &str, path: Option<&Path>) -> anyhow::Result<()> {
    path.map_or(Ok(()), |p| check_file(flag, p))
}

/// [`check_file`] for each given `(flag, path)`.
pub fn check_files<'a>(
    files: impl IntoIterator<Item = (&'a str, Option<&'a Path>)>,
) -> anyhow::Result<()> {
    files
        .into_iter()
        .try_for_each(|(flag, path)| check_file_opt(flag, path))
}
