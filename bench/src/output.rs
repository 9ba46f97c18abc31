//! Where a benchmark writes.

use std::path::{Path, PathBuf};

use crate::error::BenchError;

/// `out` if given, else `runs/<UTC timestamp>-bench/`; created, and proved writable before
/// anything is measured.
pub fn run_dir(out: Option<&Path>) -> Result<PathBuf, BenchError> {
    let dir = out.map(Path::to_path_buf).unwrap_or_else(|| {
        let stamp = chrono::Utc::now().format("%Y%m%d-%H%M%S");
        Path::new("runs").join(format!("{stamp}-bench"))
    });
    let given = out.is_some();
    let unwritable = |source| {
        if given {
            BenchError::OutUnwritable {
                path: dir.clone(),
                source,
            }
        } else {
            BenchError::io(format!("writing into {} (give --out)", dir.display()))(source)
        }
    };
    std::fs::create_dir_all(&dir).map_err(unwritable)?;
    tempfile::tempfile_in(&dir).map_err(unwritable)?;
    Ok(dir)
}

/// `--out`'s parser: a directory or a path that can become one, so that a mistaken path is a
/// usage error (exit 2, the option named) before minutes of measuring, not a failure after.
pub fn out_dir(arg: &str) -> Result<PathBuf, String> {
    if arg.is_empty() {
        return Err("is empty (give a directory)".to_string());
    }
    // Without a trailing slash, which would make a file's or a dead link's lstat fail.
    let path = Path::new(arg).components().as_path().to_path_buf();
    if path.symlink_metadata().is_ok() && !path.is_dir() {
        return Err(if path.exists() {
            "exists and is not a directory".to_string()
        } else {
            "is a link to nothing".to_string()
        });
    }
    // The nearest part of the path that exists must be a directory to make the rest in.
    if let Some(file) = path
        .ancestors()
        .skip(1)
        .find(|a| a.symlink_metadata().is_ok())
        .filter(|a| !a.is_dir())
    {
        return Err(format!("{} is not a directory", file.display()));
    }
    Ok(path)
}

/// Writes `text` to `dir/name`.
pub fn write(dir: &Path, name: &str, text: &str) -> Result<(), BenchError> {
    let path = dir.join(name);
    std::fs::write(&path, text).map_err(BenchError::io(format!("writing {}", path.display())))
}
