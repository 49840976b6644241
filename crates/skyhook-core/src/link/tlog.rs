//! Telemetry logs in QGroundControl's tlog format: each record is the time as 8 bytes of
//! big-endian microseconds since the Unix epoch, then one raw MAVLink frame.
//!
//! The writer appends a record with one `write` call on an unbuffered file, so a crash loses at
//! most the frame being written. SETUP_SIGNING (it carries the link's secret key) is never
//! logged. The reader walks a log record by record and checks every timestamp and checksum.

use super::codec::{Decoder, frame_length, frame_message_id};
use super::common::MavMessage;
use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// MAVLink message id of SETUP_SIGNING, which must never reach a log.
pub const SETUP_SIGNING_ID: u32 = 256;

/// Why a tlog could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum TlogError {
    /// The file could not be created, written or read.
    #[error("tlog {path}: {source}")]
    Io {
        /// The log's path.
        path: String,
        /// The operating system's error.
        source: io::Error,
    },
    /// A record is not a valid frame.
    #[error("tlog record {index} at byte {offset}: {reason}")]
    BadRecord {
        /// Record number (0-based).
        index: usize,
        /// Byte offset of the record.
        offset: usize,
        /// What is wrong.
        reason: String,
    },
}

/// Appends frames to a tlog.
#[derive(Debug)]
pub struct TlogWriter {
    file: File,
    path: PathBuf,
    records: u64,
    buf: Vec<u8>,
}

impl TlogWriter {
    /// Creates (or truncates) the log at `path`, creating its directory.
    pub fn create(path: impl AsRef<Path>) -> Result<TlogWriter, TlogError> {
        let path = path.as_ref().to_path_buf();
        let io_err = |source| TlogError::Io {
            path: path.display().to_string(),
            source,
        };
        if let Some(dir) = path.parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir).map_err(io_err)?;
        }
        let file = OpenOptions::new()
            .create(true)
            .write(true)
            .truncate(true)
            .open(&path)
            .map_err(io_err)?;
        Ok(TlogWriter {
            file,
            path,
            records: 0,
            buf: Vec::with_capacity(300),
        })
    }

    /// The log's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Records written.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Appends one frame stamped `unix_us`; SETUP_SIGNING frames are skipped. Returns whether
    /// the frame was logged.
    pub fn write_frame(&mut self, unix_us: u64, frame: &[u8]) -> Result<bool, TlogError> {
        if frame.is_empty() || frame_message_id(frame) == Some(SETUP_SIGNING_ID) {
            return Ok(false);
        }
        self.buf.clear();
        self.buf.extend_from_slice(&unix_us.to_be_bytes());
        self.buf.extend_from_slice(frame);
        self.file
            .write_all(&self.buf)
            .map_err(|source| TlogError::Io {
                path: self.path.display().to_string(),
                source,
            })?;
        self.records += 1;
        Ok(true)
    }
}

/// One record of a tlog.
#[derive(Debug, Clone, PartialEq)]
pub struct TlogRecord {
    /// Microseconds since the Unix epoch.
    pub unix_us: u64,
    /// The frame's sender system id.
    pub system_id: u32,
    /// The frame's sender component id.
    pub component_id: u8,
    /// The decoded message.
    pub message: MavMessage,
}

/// Reads a whole tlog, checking every record: a plausible timestamp (after 2000, not decreasing
/// by more than `max_backwards_us`) followed by exactly one frame with a valid checksum.
pub fn read_tlog(bytes: &[u8], max_backwards_us: u64) -> Result<Vec<TlogRecord>, TlogError> {
    const Y2000_US: u64 = 946_684_800_000_000;
    let mut out = Vec::new();
    let mut decoder = Decoder::new();
    let mut pos = 0;
    let mut last_us = 0u64;
    while pos < bytes.len() {
        let bad = |reason: String| TlogError::BadRecord {
            index: out.len(),
            offset: pos,
            reason,
        };
        if bytes.len() - pos < 8 + 8 {
            return Err(bad("truncated record".into()));
        }
        let unix_us = u64::from_be_bytes(bytes[pos..pos + 8].try_into().expect("8 bytes"));
        if unix_us < Y2000_US {
            return Err(bad(format!("timestamp {unix_us} us is before 2000")));
        }
        if unix_us + max_backwards_us < last_us {
            return Err(bad(format!(
                "timestamp went back from {last_us} to {unix_us} us"
            )));
        }
        last_us = last_us.max(unix_us);
        let frame = &bytes[pos + 8..];
        let len = frame_length(frame)
            .ok_or_else(|| bad("no MAVLink frame after the timestamp".into()))?;
        if len > frame.len() {
            return Err(bad(format!("frame of {len} bytes, {} left", frame.len())));
        }
        let decoded = decoder.decode(&frame[..len]);
        if !decoded.errors.is_empty() || decoded.frames.len() != 1 {
            return Err(bad(format!("frame does not decode: {:?}", decoded.errors)));
        }
        let f = decoded.frames.into_iter().next().expect("one frame");
        out.push(TlogRecord {
            unix_us,
            system_id: f.header.system_id,
            component_id: f.header.component_id,
            message: f.message,
        });
        pos += 8 + len;
    }
    Ok(out)
}

/// Reads and checks the tlog at `path` (see [`read_tlog`]).
pub fn read_tlog_file(
    path: impl AsRef<Path>,
    max_backwards_us: u64,
) -> Result<Vec<TlogRecord>, TlogError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| TlogError::Io {
        path: path.display().to_string(),
        source,
    })?;
    read_tlog(&bytes, max_backwards_us)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::codec::Encoder;
    use crate::link::common::{HEARTBEAT_DATA, SETUP_SIGNING_DATA};

    #[test]
    fn writes_and_reads_back_every_frame_but_setup_signing() {
        let dir = std::env::temp_dir().join(format!("skyhook-tlog-{}", std::process::id()));
        let path = dir.join("t.tlog");
        let mut w = TlogWriter::create(&path).unwrap();
        let mut enc = Encoder::new(255, 190);
        let t0 = 1_765_000_000_000_000u64;
        for k in 0..5u64 {
            let f = enc.encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::DEFAULT));
            assert!(w.write_frame(t0 + k * 1000, &f).unwrap());
        }
        let secret = enc.encode(&MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA::DEFAULT));
        assert!(!w.write_frame(t0 + 6000, &secret).unwrap());
        assert_eq!(w.records(), 5);
        drop(w);
        let recs = read_tlog_file(&path, 0).unwrap();
        assert_eq!(recs.len(), 5);
        assert_eq!(recs[4].unix_us, t0 + 4000);
        assert_eq!(recs[0].system_id, 255);
        // A flipped byte is found.
        let mut bytes = std::fs::read(&path).unwrap();
        let n = bytes.len();
        bytes[n - 3] ^= 0x55;
        let err = read_tlog(&bytes, 0).unwrap_err();
        assert!(err.to_string().contains("record 4"), "{err}");
        // A truncated last record is found.
        assert!(read_tlog(&bytes[..n - 1], 0).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }
}
