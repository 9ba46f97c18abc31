//! Where a benchmark writes.

use std::path::{Path, PathBuf};

use crate::error::BenchError;

/// `out` if given, else `runs/<UTC timestamp>-bench/`; created.
pub fn run_dir(out: Option<&Path>) -> Result<PathBuf, BenchError> {
    let dir = out.map(Path::to_path_buf).unwrap_or_else(|| {
        let stamp = chrono::Utc::now().format("%Y%m%d-%H%M%S");
        Path::new("runs").join(format!("{stamp}-bench"))
    });
    std::fs::create_dir_all(&dir).map_err(BenchError::io(format!("creating {}", dir.display())))?;
    Ok(dir)
}

/// `--out`'s parser: a path that is a directory or nothing yet, so that a file given by mistake
/// is a usage error (exit 2, the option named) before minutes of measuring, not a failure after.
pub fn out_dir(arg: &str) -> Result<PathBuf, String> {
    let path = PathBuf::from(arg);
    match path.metadata() {
        Ok(meta) if !meta.is_dir() => Err("exists and is not a directory".to_string()),
        _ => Ok(path),
    }
}

/// Writes `text` to `dir/name`.
pub fn write(dir: &Path, name: &str, text: &str) -> Result<(), BenchError> {
    let path = dir.join(name);
    std::fs::write(&path, text).map_err(BenchError::io(format!("writing {}", path.display())))
}
