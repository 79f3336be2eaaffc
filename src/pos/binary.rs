//! Shared machinery of the header-less binary formats: fixed-size records of little-endian
//! `f64`, read as a stream or from a whole file, written atomically.

use std::io::Read;
use std::path::{Path, PathBuf};

use super::PosError;

/// Decodes `N` little-endian `f64` from `bytes` (`bytes.len() == 8 * N`).
pub(crate) fn decode<const N: usize>(bytes: &[u8]) -> [f64; N] {
    let mut out = [0.0; N];
    for (v, chunk) in out.iter_mut().zip(bytes.chunks_exact(8)) {
        let mut b = [0u8; 8];
        b.copy_from_slice(chunk);
        *v = f64::from_le_bytes(b);
    }
    out
}

/// Appends `values` as little-endian `f64` to `out`.
pub(crate) fn encode(values: &[f64], out: &mut Vec<u8>) {
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// Returns an error naming the first non-finite field of `values`.
pub(crate) fn check_finite(
    values: &[f64],
    names: &[&'static str],
    path: &Path,
    format: &'static str,
    record: u64,
    byte_offset: u64,
) -> Result<(), PosError> {
    for (v, name) in values.iter().zip(names) {
        if !v.is_finite() {
            return Err(PosError::NonFinite {
                path: path.to_path_buf(),
                format,
                record,
                byte_offset,
                field: name,
                value: *v,
            });
        }
    }
    Ok(())
}

/// A decoded record: (0-based index, byte offset, values).
pub(crate) type RawRecord<const N: usize> = (u64, u64, [f64; N]);

/// Streaming reader of `N`-`f64` records.
pub(crate) struct RecordStream<R, const N: usize> {
    pub(crate) inner: R,
    pub(crate) path: PathBuf,
    pub(crate) format: &'static str,
    pub(crate) record: u64,
    pub(crate) done: bool,
}

impl<R: Read, const N: usize> RecordStream<R, N> {
    /// Reads the next record: `None` at a clean end of data, an error for a partial record or
    /// an I/O failure (after which the stream is finished).
    pub(crate) fn next_raw(&mut self) -> Option<Result<RawRecord<N>, PosError>> {
        if self.done {
            return None;
        }
        let len = 8 * N;
        let mut buf = vec![0u8; len];
        let mut filled = 0;
        while filled < len {
            match self.inner.read(&mut buf[filled..]) {
                Ok(0) => break,
                Ok(n) => filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(source) => {
                    self.done = true;
                    return Some(Err(PosError::Io {
                        path: self.path.clone(),
                        source,
                    }));
                }
            }
        }
        let record = self.record;
        let byte_offset = record * len as u64;
        if filled == 0 {
            self.done = true;
            return None;
        }
        if filled < len {
            self.done = true;
            return Some(Err(PosError::Truncated {
                path: self.path.clone(),
                format: self.format,
                record,
                byte_offset,
                record_len: len,
                found: filled,
            }));
        }
        self.record += 1;
        Some(Ok((record, byte_offset, decode::<N>(&buf))))
    }
}

/// Decodes a whole in-memory file of `N`-`f64` records; the size must be a multiple of `8 N`.
pub(crate) fn decode_all<const N: usize>(
    bytes: &[u8],
    path: &Path,
    format: &'static str,
) -> Result<Vec<[f64; N]>, PosError> {
    let len = 8 * N;
    let full = bytes.len() / len;
    if bytes.len() % len != 0 {
        return Err(PosError::Truncated {
            path: path.to_path_buf(),
            format,
            record: full as u64,
            byte_offset: (full * len) as u64,
            record_len: len,
            found: bytes.len() % len,
        });
    }
    Ok(bytes.chunks_exact(len).map(decode::<N>).collect())
}

/// Reads a whole file into memory, naming it in the error.
pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>, PosError> {
    std::fs::read(path).map_err(|source| PosError::Io {
        path: path.to_path_buf(),
        source,
    })
}
