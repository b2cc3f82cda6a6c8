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

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// FNV-1a, 64 bit.
pub fn fnv1a64(data: &[u8]) -> u64 {
    fnv1a64_more(FNV_OFFSET, data)
}

/// FNV-1a 64 continued over `data` from the hash `h` of what came before.
fn fnv1a64_more(mut h: u64, data: &[u8]) -> u64 {
    for &b in data {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Write `bytes` to `path` atomically: a temporary file in the same folder (`.<name>.tmp<pid>-<n>`),
/// synced, then renamed; on any failure the temporary file is removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    write_atomic_with(path, |f| f.write_all(bytes))
}

/// [`write_atomic`] of what `fill` writes into the (buffered) temporary file.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), CheckpointError> {
    let io = |source| CheckpointError::Io { path: path.to_path_buf(), source };
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(io)?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    // Unique per process and call (parallel jobs of one process may write side by side).
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = dir.join(format!(".{name}.tmp{}-{n}", std::process::id()));
    let res = (|| {
        let mut f = std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(&tmp)?);
        fill(&mut f)?;
        let f = f.into_inner().map_err(|e| e.into_error())?;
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
        self.for_each_piece(|b| payload.extend_from_slice(b));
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

    /// Write atomically ([`write_atomic`]), streaming the sections: the file holds the bytes of
    /// [`Sections::to_bytes`] without a second copy of the payload in memory (a replay buffer
    /// can be gigabytes).
    pub fn write(&self, path: &Path) -> Result<(), CheckpointError> {
        let (mut len, mut sum) = (0u64, FNV_OFFSET);
        self.for_each_piece(|b| {
            len += b.len() as u64;
            sum = fnv1a64_more(sum, b);
        });
        write_atomic_with(path, |w| {
            w.write_all(MAGIC)?;
            w.write_all(&len.to_le_bytes())?;
            w.write_all(&sum.to_le_bytes())?;
            let mut res = Ok(());
            self.for_each_piece(|b| {
                if res.is_ok() {
                    res = w.write_all(b);
                }
            });
            res
        })
    }

    /// The payload's pieces in order: per section its name length, name, data length and data.
    fn for_each_piece(&self, mut f: impl FnMut(&[u8])) {
        for (k, v) in &self.map {
            f(&(k.len() as u32).to_le_bytes());
            f(k.as_bytes());
            f(&(v.len() as u64).to_le_bytes());
            f(v);
        }
    }

    /// Read and verify a file written by [`Sections::write`]. A large file (a replay buffer) is
    /// parsed as it is read, so that its payload is in memory once, not twice.
    pub fn read(path: &Path) -> Result<Self, CheckpointError> {
        let io = |source| CheckpointError::Io { path: path.to_path_buf(), source };
        let size = std::fs::metadata(path).map_err(io)?.len();
        if size > (64 << 20) {
            return Self::read_streaming(path);
        }
        let bytes = std::fs::read(path).map_err(io)?;
        Self::from_bytes(path, &bytes)
    }

    /// [`Sections::read`] section by section: the same checks and errors as
    /// [`Sections::from_bytes`] (magic, length, checksum, section framing).
    fn read_streaming(path: &Path) -> Result<Self, CheckpointError> {
        use std::io::Read;
        /// The payload still to read, and its hash so far.
        struct Cursor<R> {
            r: R,
            left: u64,
            h: u64,
        }
        let p = || path.to_path_buf();
        let io = |source| CheckpointError::Io { path: p(), source };
        let f = std::fs::File::open(path).map_err(io)?;
        let size = f.metadata().map_err(io)?.len();
        if size < 24 {
            let bytes = std::fs::read(path).map_err(io)?;
            return Self::from_bytes(path, &bytes);
        }
        let mut r = std::io::BufReader::with_capacity(1 << 20, f);
        let mut head = [0u8; 24];
        r.read_exact(&mut head).map_err(io)?;
        if &head[..8] != MAGIC {
            return Err(CheckpointError::BadMagic { path: p() });
        }
        let len = u64::from_le_bytes(head[8..16].try_into().unwrap_or_default());
        let sum = u64::from_le_bytes(head[16..24].try_into().unwrap_or_default());
        let got_len = size - 24;
        if got_len < len {
            return Err(CheckpointError::Truncated { path: p(), expected: len, got: got_len });
        }
        if got_len > len {
            return Err(CheckpointError::Malformed {
                path: p(),
                msg: format!("{} bytes after a payload of {len}", got_len - len),
            });
        }
        let bad = |m: &str| CheckpointError::Malformed { path: p(), msg: m.into() };
        let take = |c: &mut Cursor<std::io::BufReader<std::fs::File>>, n: u64, what: &str| {
            if n > c.left {
                return Err(bad(what));
            }
            let mut v = vec![0u8; n as usize];
            c.r.read_exact(&mut v).map_err(io)?;
            c.left -= n;
            c.h = fnv1a64_more(c.h, &v);
            Ok(v)
        };
        let mut c = Cursor { r, left: len, h: FNV_OFFSET };
        let mut map = BTreeMap::new();
        // framing errors are reported after the checksum, as `from_bytes` does: read on to the end
        let mut framing: Option<CheckpointError> = None;
        while c.left > 0 && framing.is_none() {
            let mut section = || {
                let n = take(&mut c, 4, "section name length")?;
                let n = u32::from_le_bytes(n.try_into().unwrap_or_default());
                let name = String::from_utf8(take(&mut c, u64::from(n), "section name")?)
                    .map_err(|_| bad("section name is not UTF-8"))?;
                let m = take(&mut c, 8, "section length")?;
                let m = u64::from_le_bytes(m.try_into().unwrap_or_default());
                let data = take(&mut c, m, "section data")?;
                Ok::<_, CheckpointError>((name, data))
            };
            match section() {
                Ok((name, data)) => {
                    map.insert(name, data);
                }
                Err(e) => framing = Some(e),
            }
        }
        if framing.is_some() {
            // hash the rest so that a corrupted file is reported as corrupted
            let mut rest = Vec::new();
            c.r.read_to_end(&mut rest).map_err(io)?;
            c.h = fnv1a64_more(c.h, &rest);
        }
        if c.h != sum {
            return Err(CheckpointError::Corrupted { path: p(), expected: sum, got: c.h });
        }
        match framing {
            Some(e) => Err(e),
            None => Ok(Sections { map }),
        }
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

/// The state of an environment whose episodes are a pure function of its random stream at the
/// reset and the actions taken since: it snapshots by remembering both and restores by replaying
/// them (a rebuilt physics world then holds the same bits as one that never stopped, without
/// serialising the engine). An environment keeps one, calls [`EpisodeLog::begin`] in `reset` after
/// seeding and [`EpisodeLog::push`] after each successful step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EpisodeLog {
    /// The stream as the current episode's reset found it (`None` before the first reset).
    start: Option<ChaCha8Rng>,
    actions: Vec<u32>,
}

/// A decoded [`EpisodeLog`] snapshot: what the environment replays on restore.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeReplay {
    /// The stream when the snapshot was taken (after the replay, the environment's must equal it).
    pub rng: ChaCha8Rng,
    /// The stream at the reset to replay from and the actions to step; `None`: no reset yet.
    pub episode: Option<(ChaCha8Rng, Vec<u32>)>,
}

impl EpisodeReplay {
    /// Restore `env` by replaying: with an episode, set its stream (`rng`) to the one its reset
    /// found, reset and step the actions; before any reset, set the stream and `clear` the env to
    /// "no episode yet". Afterwards the env's stream must equal the snapshot's, else the
    /// snapshot came from another configuration (`what` names the env in the error).
    pub fn replay_into<E>(
        self,
        env: &mut E,
        what: &str,
        rng: fn(&mut E) -> &mut ChaCha8Rng,
        clear: impl FnOnce(&mut E),
    ) -> Result<(), crate::env::EnvError>
    where
        E: crate::env::Env<Action = usize>,
    {
        match self.episode {
            None => {
                *rng(env) = self.rng.clone();
                clear(env);
            }
            Some((start, actions)) => {
                *rng(env) = start;
                env.reset(None)?;
                for &a in &actions {
                    env.step(a as usize)?;
                }
            }
        }
        if *rng(env) != self.rng {
            return Err(crate::env::EnvError::Other(format!(
                "{what} snapshot does not replay to its stream: it was taken from another configuration"
            )));
        }
        Ok(())
    }
}

impl EpisodeLog {
    const VERSION: u8 = 1;

    /// A new episode starts with the stream `rng` (before the reset draws from it).
    pub fn begin(&mut self, rng: &ChaCha8Rng) {
        self.start = Some(rng.clone());
        self.actions.clear();
    }

    /// The episode took `action`.
    pub fn push(&mut self, action: usize) {
        self.actions.push(action as u32);
    }

    /// Actions of the current episode so far.
    pub fn actions(&self) -> &[u32] {
        &self.actions
    }

    /// Snapshot bytes, given the environment's stream `rng` now.
    pub fn to_bytes(&self, rng: &ChaCha8Rng) -> Vec<u8> {
        let mut b = vec![Self::VERSION];
        b.extend(rng_bytes(rng));
        match &self.start {
            None => b.push(0),
            Some(r) => {
                b.push(1);
                b.extend(rng_bytes(r));
                b.extend_from_slice(&(self.actions.len() as u64).to_le_bytes());
                b.extend(u32_bytes(&self.actions));
            }
        }
        b
    }

    /// Decode [`EpisodeLog::to_bytes`]; `None` when the bytes are not such a snapshot.
    pub fn decode(b: &[u8]) -> Option<EpisodeReplay> {
        const RNG: usize = 56;
        let mut rd = Reader::new(b);
        if rd.u8()? != Self::VERSION {
            return None;
        }
        let rng = bytes_rng(rd.take(RNG)?)?;
        let episode = match rd.u8()? {
            0 => None,
            1 => {
                let start = bytes_rng(rd.take(RNG)?)?;
                let n = usize::try_from(rd.u64()?).ok()?;
                let actions = bytes_u32(rd.take(n.checked_mul(4)?)?)?;
                Some((start, actions))
            }
            _ => return None,
        };
        rd.done().then_some(EpisodeReplay { rng, episode })
    }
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

    #[test]
    fn episode_log_round_trips_and_refuses_garbage() {
        use rand::Rng;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut log = EpisodeLog::default();
        let none = EpisodeLog::decode(&log.to_bytes(&rng)).unwrap();
        assert_eq!(none, EpisodeReplay { rng: rng.clone(), episode: None });
        log.begin(&rng);
        let start = rng.clone();
        let _: u64 = rng.random();
        for a in [3, 0, 8] {
            log.push(a);
        }
        let b = log.to_bytes(&rng);
        let r = EpisodeLog::decode(&b).unwrap();
        assert_eq!(r.rng, rng);
        assert_eq!(r.episode, Some((start, vec![3, 0, 8])));
        assert!(EpisodeLog::decode(&b[..b.len() - 1]).is_none(), "truncated");
        let mut longer = b.clone();
        longer.push(0);
        assert!(EpisodeLog::decode(&longer).is_none(), "trailing bytes");
        let mut v = b;
        v[0] = 9;
        assert!(EpisodeLog::decode(&v).is_none(), "unknown version");
    }

    #[test]
    fn reading_section_by_section_gives_what_from_bytes_gives() {
        let mut s = Sections::default();
        s.put("replay", (0..50_000u32).flat_map(|i| i.to_le_bytes()).collect());
        s.put("meta", b"{}".to_vec());
        let good = s.to_bytes();
        let dir = std::env::temp_dir().join(format!("rl-core-read-streaming-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let kind = |r: &Result<Sections, CheckpointError>| match r {
            Ok(s) => format!("ok {}", s.map.len()),
            Err(e) => format!("{e}"),
        };
        let mut flipped_payload = good.clone();
        flipped_payload[40] ^= 1;
        let mut huge_section = good.clone();
        // the first section's name length (offset 24) claims more than the payload holds
        huge_section[24..28].copy_from_slice(&u32::MAX.to_le_bytes());
        // the same with a checksum that fits: the framing error itself
        let mut huge_framed = huge_section.clone();
        let sum = fnv1a64(&huge_framed[24..]);
        huge_framed[16..24].copy_from_slice(&sum.to_le_bytes());
        let cases: Vec<(&str, Vec<u8>)> = vec![
            ("good", good.clone()),
            ("truncated", good[..good.len() - 3].to_vec()),
            ("trailing", [good.as_slice(), b"xx"].concat()),
            ("flipped", flipped_payload),
            ("bad magic", [b"NOTCKPT!".as_slice(), &good[8..]].concat()),
            ("huge section", huge_section),
            ("huge section, checksum fits", huge_framed),
        ];
        for (name, bytes) in cases {
            let path = dir.join(format!("{}.bin", name.replace(' ', "_")));
            std::fs::write(&path, &bytes).unwrap();
            let whole = Sections::from_bytes(&path, &bytes);
            let streamed = Sections::read_streaming(&path);
            assert_eq!(kind(&streamed), kind(&whole), "{name}");
            if let (Ok(a), Ok(b)) = (&whole, &streamed) {
                assert_eq!(a, b, "{name}");
            }
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn streamed_sections_are_the_bytes_of_to_bytes_and_read_back() {
        let mut s = Sections::default();
        s.put("b", (0..100_000u32).flat_map(|i| (i.wrapping_mul(2_654_435_761)).to_le_bytes()).collect());
        s.put("a", b"first".to_vec());
        s.put("empty", Vec::new());
        let path = std::env::temp_dir().join(format!("rl-core-stream-{}.bin", std::process::id()));
        s.write(&path).unwrap();
        let on_disk = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).ok();
        assert_eq!(on_disk, s.to_bytes(), "the streamed file equals the in-memory serialisation");
        assert_eq!(Sections::from_bytes(&path, &on_disk).unwrap(), s);
        // the checksum covers the payload: one flipped bit is refused
        let mut bad = on_disk.clone();
        bad[30] ^= 4;
        assert!(matches!(Sections::from_bytes(&path, &bad), Err(CheckpointError::Corrupted { .. })));
    }
}
