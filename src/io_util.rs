//! Safe output: every result file is written atomically (temporary file in the same folder,
//! then `rename`), and an existing result is never replaced unless the caller says so.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Errors of [`write_atomic`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OutputError {
    /// The target exists and overwriting was not allowed.
    #[error("{path} exists; pass --force to overwrite it")]
    Exists {
        /// The file that would have been replaced.
        path: PathBuf,
    },
    /// An I/O error while writing or renaming.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file being written.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// Writes `bytes` to `path` atomically: the data go to a temporary file beside `path`, are
/// flushed to disk, and the temporary file is renamed over `path`. An interrupted run leaves
/// either the old file or the new one, never a half-written one.
///
/// # Errors
/// [`OutputError::Exists`] when `path` exists and `force` is false; [`OutputError::Io`] on any
/// I/O failure (the temporary file is removed).
pub fn write_atomic(path: &Path, bytes: &[u8], force: bool) -> Result<(), OutputError> {
    let io = |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    if !force && path.exists() {
        return Err(OutputError::Exists {
            path: path.to_path_buf(),
        });
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&dir).map_err(io)?;
    let mut tmp = tempfile::Builder::new()
        .prefix(".boresight-tmp-")
        .tempfile_in(&dir)
        .map_err(io)?;
    tmp.write_all(bytes).map_err(io)?;
    // tempfile creates 0600 files; results are ordinary documents: keep the mode of the file
    // being replaced, or rw-r--r-- for a new one.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(path)
            .map(|m| m.permissions().mode() & 0o7777)
            .unwrap_or(0o644);
        std::fs::set_permissions(tmp.path(), std::fs::Permissions::from_mode(mode)).map_err(io)?;
    }
    tmp.as_file().sync_all().map_err(io)?;
    tmp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}

/// [`write_atomic`] for text.
///
/// # Errors
/// As [`write_atomic`].
pub fn write_text_atomic(path: &Path, text: &str, force: bool) -> Result<(), OutputError> {
    write_atomic(path, text.as_bytes(), force)
}
