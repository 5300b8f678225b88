//! Output paths, checked before a run: a solve of minutes must not end in
//! "cannot write" because a folder was mistyped.
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::bail;

/// The files this run reads ([`reads`]), as [`identity`] gives them.
static INPUTS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Names the files the command reads (its model, controller, scenario), so
/// that [`check_file`] refuses an output that would overwrite one of them
/// (`certify MODEL --controller C --json MODEL` replaced the model).
pub fn reads<'a>(paths: impl IntoIterator<Item = Option<&'a Path>>) {
    let mut inputs = INPUTS.lock().unwrap_or_else(|e| e.into_inner());
    inputs.extend(
        paths
            .into_iter()
            .flatten()
            .filter(|p| p.is_file())
            .map(identity),
    );
}

/// Refuses, before anything is computed, a file path that can only fail
/// when the result is written, or that would destroy an input: an
/// existing directory, a parent folder that does not exist, or a file
/// named by [`reads`]. `flag` names the option in the message.
pub fn check_file(flag: &str, path: &Path) -> anyhow::Result<()> {
    if path.is_dir() {
        bail!(
            "{flag} {}: is a directory; give the file to write",
            path.display()
        );
    }
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        if parent.exists() && !parent.is_dir() {
            bail!(
                "{flag} {}: {} is a file, not a folder",
                path.display(),
                parent.display()
            );
        }
        if !parent.is_dir() {
            bail!(
                "{flag} {}: the folder {} does not exist",
                path.display(),
                parent.display()
            );
        }
    }
    let inputs = INPUTS.lock().unwrap_or_else(|e| e.into_inner());
    if path.is_file() && inputs.contains(&identity(path)) {
        bail!(
            "{flag} {}: is a file this command reads; writing there would overwrite it, so give the output another path",
            path.display()
        );
    }
    Ok(())
}

/// Refuses, before anything is computed, a directory output (a set of
/// matrices) that can only fail: an existing file, or a path below one.
/// Missing folders are fine (they are created).
pub fn check_dir(flag: &str, path: &Path) -> anyhow::Result<()> {
    if path.exists() && !path.is_dir() {
        bail!(
            "{flag} {}: is a file; give the directory to write the matrices into",
            path.display()
        );
    }
    // the nearest existing ancestor must be a folder
    if let Some(file) = path
        .ancestors()
        .skip(1)
        .take_while(|a| !a.as_os_str().is_empty())
        .find(|a| a.exists())
        .filter(|a| !a.is_dir())
    {
        bail!(
            "{flag} {}: {} is a file, not a folder",
            path.display(),
            file.display()
        );
    }
    Ok(())
}

/// The extensions of the files dashpot reads or writes.
const FORMATS: &[&str] = &[
    "csv", "htm", "html", "inp", "json", "markdown", "mcap", "md", "mtx", "pvd", "toml", "vtu",
];

/// Refuses, before anything is computed, an output path whose extension
/// names another of dashpot's formats than the one written: `frf --csv
/// h.json --json h.csv` wrote each file in the other's format, `simulate
/// -o run.csv` an MCAP file called `.csv`. `what` names the format,
/// `expected` its extensions (the first one suggested); an unknown or no
/// extension is accepted.
pub fn check_format(flag: &str, path: &Path, what: &str, expected: &[&str]) -> anyhow::Result<()> {
    let Some(ext) = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
    else {
        return Ok(());
    };
    if FORMATS.contains(&ext.as_str()) && !expected.contains(&ext.as_str()) {
        bail!(
            "{flag} {}: writes {what}, not a .{ext} file; give it the extension .{}",
            path.display(),
            expected[0]
        );
    }
    Ok(())
}

/// [`check_format`] of an optional path.
pub fn check_format_opt(
    flag: &str,
    path: Option<&Path>,
    what: &str,
    expected: &[&str],
) -> anyhow::Result<()> {
    path.map_or(Ok(()), |p| check_format(flag, p, what, expected))
}

/// [`check_file`] of an optional path.
pub fn check_file_opt(flag: &str, path: Option<&Path>) -> anyhow::Result<()> {
    path.map_or(Ok(()), |p| check_file(flag, p))
}

/// [`check_file`] for each given `(flag, path)`; two flags naming the
/// same file are refused too (the outputs would overwrite each other).
pub fn check_files<'a>(
    files: impl IntoIterator<Item = (&'a str, Option<&'a Path>)>,
) -> anyhow::Result<()> {
    let given: Vec<(&str, &Path)> = files
        .into_iter()
        .filter_map(|(flag, path)| path.map(|p| (flag, p)))
        .collect();
    let mut seen: Vec<(&str, &Path, PathBuf)> = Vec::with_capacity(given.len());
    for (flag, path) in given {
        check_file(flag, path)?;
        let key = identity(path);
        if let Some((first, p, _)) = seen.iter().find(|(_, _, k)| *k == key) {
            bail!(
                "{first} {} and {flag} {}: the same file; give each output its own path",
                p.display(),
                path.display()
            );
        }
        seen.push((flag, path, key));
    }
    Ok(())
}

/// The file `path` names, for comparing two paths (`r.md` and `./r.md`
/// are one file): its folder resolved (where it exists), then its name.
pub fn identity(path: &Path) -> PathBuf {
    let parent = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let parent = std::fs::canonicalize(parent).unwrap_or_else(|_| parent.to_path_buf());
    match path.file_name() {
        Some(name) => parent.join(name),
        None => path.to_path_buf(),
    }
}
