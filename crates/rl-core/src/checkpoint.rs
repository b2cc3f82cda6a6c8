//! A checksummed, sectioned binary container for checkpoints, written atomically, and byte helpers.
//!
//! Layout: `RLCKPT\0\x01` (8 bytes), payload length (u64 LE), FNV-1a 64 of the payload (u64 LE),
//! then the payload: sections of `[u32 name length][name][u64 data length][data]`. Reading checks
//! the magic, the length (a truncated file is refused) and the checksum (a corrupted one is refused)
//! before anything is interpreted.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"RLCKPT\0\x01";

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: not a checkpoint (bad magic bytes; expected an rl-core checkpoint version 1)")]
    BadMagic { path: PathBuf },
    #[error("{path}: truncated checkpoint: header says {expected} payload bytes, file has {got}")]
    Truncated { path: PathBuf, expected: u64, got: u64 },
    #[error("{path}: corrupted checkpoint: checksum {got:016x} does not match the stored {expected:016x}")]
    Corrupted { path: PathBuf, expected: u64, got: u64 },
    #[error("{path}: malformed checkpoint: {msg}")]
    Malformed { path: PathBuf, msg: String },
    #[error("{path}: checkpoint lacks section `{name}`")]
    Missing { path: PathBuf, name: String },
    #[error("{path}: checkpoint does not fit this run: {msg}")]
    Mismatch { path: PathBuf, msg: String },
}

/// FNV-1a, 64 bit.
pub fn fnv1a64(data: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in data {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Write `bytes` to `path` atomically: a temporary file in the same folder (`.<name>.tmp<pid>-<n>`),
/// synced, then renamed; on any failure the temporary file is removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    let io = |source| CheckpointError::Io { path: path.to_path_buf(), source };
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(io)?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    // Unique per process and call (parallel jobs of one process may write side by side).
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = dir.join(format!(".{name}.tmp{}-{n}", std::process::id()));
    let res = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    if res.is_err() {
        // Nothing half-written is left behind.
        std::fs::remove_file(&tmp).ok();
    }
    res.map_err(io)
}

/// Sections by name, ordered.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Sections {
    pub map: BTreeMap<String, Vec<u8>>,
}

impl Sections {
    pub fn put(&mut self, name: &str, data: Vec<u8>) {
        self.map.insert(name.to_string(), data);
    }
    pub fn get<'a>(&'a self, path: &Path, name: &str) -> Result<&'a [u8], CheckpointError> {
        self.map
            .get(name)
            .map(Vec::as_slice)
            .ok_or_else(|| CheckpointError::Missing { path: path.to_path_buf(), name: name.into() })
    }

    /// Serialise with header and checksum.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut payload = Vec::new();
        for (k, v) in &self.map {
            payload.extend_from_slice(&(k.len() as u32).to_le_bytes());
            payload.extend_from_slice(k.as_bytes());
            payload.extend_from_slice(&(v.len() as u64).to_le_bytes());
            payload.extend_from_slice(v);
        }
        let mut out = Vec::with_capacity(payload.len() + 24);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        out.extend_from_slice(&fnv1a64(&payload).to_le_bytes());
        out.extend_from_slice(&payload);
        out
    }

    /// Parse and verify (`path` only names the source in errors).
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<Self, CheckpointError> {
        let p = || path.to_path_buf();
        if bytes.len() < 8 || &bytes[..8] != MAGIC {
            if bytes.len() < 8 && MAGIC.starts_with(bytes) {
                return Err(CheckpointError::Truncated { path: p(), expected: 24, got: bytes.len() as u64 });
            }
            return Err(CheckpointError::BadMagic { path: p() });
        }
        if bytes.len() < 24 {
            return Err(CheckpointError::Truncated { path: p(), expected: 24, got: bytes.len() as u64 });
        }
        let len = u64::from_le_bytes(bytes[8..16].try_into().unwrap_or_default());
        let sum = u64::from_le_bytes(bytes[16..24].try_into().unwrap_or_default());
        let payload = &bytes[24..];
        if payload.len() as u64 != len {
            if (payload.len() as u64) < len {
                return Err(CheckpointError::Truncated {
                    path: p(),
                    expected: len,
                    got: payload.len() as u64,
                });
            }
            return Err(CheckpointError::Malformed {
                path: p(),
                msg: format!("{} bytes after a payload of {len}", payload.len() as u64 - len),
            });
        }
        let got = fnv1a64(payload);
        if got != sum {
            return Err(CheckpointError::Corrupted { path: p(), expected: sum, got });
        }
        let mut map = BTreeMap::new();
        let mut r = Reader::new(payload);
        while !r.done() {
            let bad = |m: &str| CheckpointError::Malformed { path: p(), msg: m.into() };
            let n = r.u32().ok_or_else(|| bad("section name length"))? as usize;
            let name = String::from_utf8(r.take(n).ok_or_else(|| bad("section name"))?.to_vec())
                .map_err(|_| bad("section name is not UTF-8"))?;
            let m = r.u64().ok_or_else(|| bad("section length"))? as usize;
            let data = r.take(m).ok_or_else(|| bad("section data"))?.to_vec();
            map.insert(name, data);
        }
        Ok(Sections { map })
    }

    pub fn write(&self, path: &Path) -> Result<(), CheckpointError> {
        write_atomic(path, &self.to_bytes())
    }

    pub fn read(path: &Path) -> Result<Self, CheckpointError> {
        let bytes =
            std::fs::read(path).map_err(|source| CheckpointError::Io { path: path.to_path_buf(), source })?;
        Self::from_bytes(path, &bytes)
    }
}

/// Little-endian byte reader.
pub struct Reader<'a> {
    b: &'a [u8],
    i: usize,
}

impl<'a> Reader<'a> {
    pub fn new(b: &'a [u8]) -> Self {
        Reader { b, i: 0 }
    }
    pub fn done(&self) -> bool {
        self.i >= self.b.len()
    }
    pub fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.i.checked_add(n)?;
        let s = self.b.get(self.i..end)?;
        self.i = end;
        Some(s)
    }
    pub fn u8(&mut self) -> Option<u8> {
        self.take(1).map(|s| s[0])
    }
    pub fn u32(&mut self) -> Option<u32> {
        self.take(4).and_then(|s| s.try_into().ok()).map(u32::from_le_bytes)
    }
    pub fn u64(&mut self) -> Option<u64> {
        self.take(8).and_then(|s| s.try_into().ok()).map(u64::from_le_bytes)
    }
    pub fn u128(&mut self) -> Option<u128> {
        self.take(16).and_then(|s| s.try_into().ok()).map(u128::from_le_bytes)
    }
    pub fn f64(&mut self) -> Option<f64> {
        self.u64().map(f64::from_bits)
    }
    pub fn f32s(&mut self, n: usize) -> Option<Vec<f32>> {
        let s = self.take(n.checked_mul(4)?)?;
        Some(s.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }
}

/// f32 slice → LE bytes.
pub fn f32_bytes(v: &[f32]) -> Vec<u8> {
    let mut out = Vec::with_capacity(v.len() * 4);
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
    out
}

/// LE bytes → f32s (`None` if the length is not a multiple of 4).
pub fn bytes_f32(b: &[u8]) -> Option<Vec<f32>> {
    b.len()
        .is_multiple_of(4)
        .then(|| b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
}

/// u32 slice → LE bytes.
pub fn u32_bytes(v: &[u32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// LE bytes → u32s.
pub fn bytes_u32(b: &[u8]) -> Option<Vec<u32>> {
    b.len()
        .is_multiple_of(4)
        .then(|| b.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
}

/// A ChaCha8 stream's exact position: seed (32), stream (8), word position (16) bytes.
pub fn rng_bytes(r: &ChaCha8Rng) -> Vec<u8> {
    let mut out = r.get_seed().to_vec();
    out.extend_from_slice(&r.get_stream().to_le_bytes());
    out.extend_from_slice(&r.get_word_pos().to_le_bytes());
    out
}

/// Inverse of [`rng_bytes`].
pub fn bytes_rng(b: &[u8]) -> Option<ChaCha8Rng> {
    let mut rd = Reader::new(b);
    let seed: [u8; 32] = rd.take(32)?.try_into().ok()?;
    let stream = rd.u64()?;
    let pos = rd.u128()?;
    if !rd.done() {
        return None;
    }
    let mut r = ChaCha8Rng::from_seed(seed);
    r.set_stream(stream);
    r.set_word_pos(pos);
    Some(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_atomic_write_leaves_no_temporary_file() {
        let dir = std::env::temp_dir().join(format!("rl-core-atomic-fail-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        // The target is a non-empty folder: the rename fails after the temporary file was written.
        let target = dir.join("target");
        std::fs::create_dir_all(target.join("inside")).unwrap();
        assert!(write_atomic(&target, b"data").is_err());
        let left: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(left, vec!["target".to_string()], "only the target is left");
    }
}
