//! MCAP logs: every topic as a JSON channel with its JSON Schema, zstd-compressed
//! chunks, plus Foxglove 3-D channels; and a reader that yields typed messages.
//!
//! The recorder closes a chunk at least every [`FLUSH_PERIOD`] of log time, so a
//! process killed without writing the summary loses at most that much: the
//! reader reads such a file up to its last complete chunk and says so.

use messages::{json_schema, Message};
use std::collections::{BTreeMap, HashMap};
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

/// Longest stretch of log time kept in an open chunk, s.
pub const FLUSH_PERIOD: f64 = 0.5;
/// Topic of the recorder's own notes (gaps, restarts), schema `hitter.LogNote`.
pub const NOTE_TOPIC: &str = "hitter/log";

/// Errors of logging and reading.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// File system.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The mcap crate.
    #[error("{path}: MCAP: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The error.
        source: mcap::McapError,
    },
    /// A topic carries another schema than the type asked for.
    #[error("{path}: topic `{topic}` has schema `{found}`, expected `{expected}`")]
    WrongSchema {
        /// The file.
        path: PathBuf,
        /// Topic.
        topic: String,
        /// Schema the type needs.
        expected: &'static str,
        /// Schema in the file.
        found: String,
    },
    /// A message that is not valid JSON of its type.
    #[error("{path}: topic `{topic}` message {index} (log time {log_time_s} s): {source}")]
    BadMessage {
        /// The file.
        path: PathBuf,
        /// Topic.
        topic: String,
        /// Which message of the topic, counted from 1 (the MCAP sequence
        /// number counts every topic's messages).
        index: usize,
        /// Its log time, s.
        log_time_s: f64,
        /// serde_json's error.
        source: serde_json::Error,
    },
    /// The MCAP reader failed on corrupt input it does not check.
    #[error("{path}: the MCAP reader failed on this file (it is corrupt)")]
    ReaderFailed {
        /// The file.
        path: PathBuf,
    },
    /// Not an MCAP file at all.
    #[error("{path}: not an MCAP file ({detail})")]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// Why.
        detail: String,
    },
}

fn log_time_ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

/// Writes an MCAP log.
pub struct Recorder<W: Write + Seek> {
    writer: mcap::Writer<W>,
    path: PathBuf,
    channels: HashMap<String, u16>,
    sequence: u32,
    last_flush: f64,
    counts: BTreeMap<String, u64>,
}

impl Recorder<BufWriter<std::fs::File>> {
    /// Creates (truncates) `path`.
    pub fn create(path: &Path) -> Result<Self, LogError> {
        let file = std::fs::File::create(path).map_err(|source| LogError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::new(BufWriter::new(file), path)
    }
}

impl<W: Write + Seek> Recorder<W> {
    /// A recorder on any seekable writer; `path` names it in errors.
    pub fn new(writer: W, path: &Path) -> Result<Self, LogError> {
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(256 * 1024))
            .profile("")
            .library(concat!("hitter-rs ", env!("CARGO_PKG_VERSION")));
        let writer = options.create(writer).map_err(|source| LogError::Mcap {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self {
            writer,
            path: path.to_path_buf(),
            channels: HashMap::new(),
            sequence: 0,
            last_flush: 0.0,
            counts: BTreeMap::new(),
        })
    }

    fn mcap<T>(&self, r: Result<T, mcap::McapError>) -> Result<T, LogError> {
        r.map_err(|source| LogError::Mcap {
            path: self.path.clone(),
            source,
        })
    }

    fn channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: impl FnOnce() -> String,
    ) -> Result<u16, LogError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let schema_id = self
            .writer
            .add_schema(schema_name, "jsonschema", schema().as_bytes());
        let schema_id = self.mcap(schema_id)?;
        let id = self
            .writer
            .add_channel(schema_id, topic, "json", &BTreeMap::new());
        let id = self.mcap(id)?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    /// Writes raw JSON on `topic` with the given schema.
    pub fn write_json(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: impl FnOnce() -> String,
        t: f64,
        json: &[u8],
    ) -> Result<(), LogError> {
        let channel_id = self.channel(topic, schema_name, schema)?;
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: log_time_ns(t),
            publish_time: log_time_ns(t),
        };
        let r = self.writer.write_to_known_channel(&header, json);
        self.mcap(r)?;
        *self.counts.entry(topic.to_string()).or_default() += 1;
        if t - self.last_flush >= FLUSH_PERIOD {
            self.flush()?;
            self.last_flush = t;
        }
        Ok(())
    }

    /// Writes one typed message on its topic.
    pub fn write<T: Message>(&mut self, message: &T) -> Result<(), LogError> {
        let json = serde_json::to_vec(message).expect("messages serialize");
        self.write_json(T::TOPIC, T::SCHEMA, json_schema::<T>, message.time(), &json)
    }

    /// Writes a note (gap, restart, warning) on [`NOTE_TOPIC`].
    pub fn note(&mut self, t: f64, kind: &str, text: &str) -> Result<(), LogError> {
        let json = serde_json::json!({"t": t, "kind": kind, "text": text});
        let bytes = serde_json::to_vec(&json).expect("notes serialize");
        self.write_json(NOTE_TOPIC, "hitter.LogNote", note_schema, t, &bytes)
    }

    /// Closes the current chunk and flushes it to the file.
    pub fn flush(&mut self) -> Result<(), LogError> {
        let r = self.writer.flush();
        self.mcap(r)
    }

    /// Messages written per topic so far.
    pub fn counts(&self) -> &BTreeMap<String, u64> {
        &self.counts
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<BTreeMap<String, u64>, LogError> {
        let r = self.writer.finish();
        self.mcap(r)?;
        Ok(self.counts)
    }
}

fn note_schema() -> String {
    r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"hitter.LogNote","type":"object","properties":{"t":{"type":"number"},"kind":{"type":"string"},"text":{"type":"string"}},"required":["t","kind","text"]}"#.to_string()
}

/// One message as stored.
#[derive(Debug, Clone)]
pub struct RawMessage {
    /// Topic.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Log time, ns.
    pub log_time: u64,
    /// Sequence number.
    pub sequence: u32,
    /// JSON bytes.
    pub data: Vec<u8>,
}

/// A log read into memory, in file order.
#[derive(Debug, Clone)]
pub struct Log {
    /// The file.
    pub path: PathBuf,
    /// Every message read.
    pub messages: Vec<RawMessage>,
    /// Set when the file was cut (no summary, or a broken last chunk): what was lost.
    pub warning: Option<String>,
}

/// The MCAP opcodes the checks below and [`read_messages`] look at.
mod op {
    pub const FOOTER: u8 = 0x02;
    pub const CHUNK: u8 = 0x06;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
}

/// The little-endian u32 at `i`, if the bytes are there.
fn le_u32(bytes: &[u8], i: usize) -> Option<usize> {
    let b = bytes.get(i..i.checked_add(4)?)?;
    Some(u32::from_le_bytes(b.try_into().ok()?) as usize)
}

/// The little-endian u64 at `i`, if the bytes are there.
fn le_u64(bytes: &[u8], i: usize) -> Option<u64> {
    let b = bytes.get(i..i.checked_add(8)?)?;
    Some(u64::from_le_bytes(b.try_into().ok()?))
}

/// Checks that every length a schema or channel record declares for its
/// strings and maps fits in the record, before mcap's parser reserves it (it
/// reserved a declared 3 GB string: found by `scripts/fuzz mcap`).
fn check_declared_lengths(opcode: u8, body: &[u8]) -> Result<(), mcap::McapError> {
    struct Cursor<'a>(&'a [u8]);
    impl Cursor<'_> {
        fn skip(&mut self, n: usize) -> Option<()> {
            self.0 = self.0.get(n..)?;
            Some(())
        }
        fn u32(&mut self) -> Option<usize> {
            let v = le_u32(self.0, 0)?;
            self.skip(4)?;
            Some(v)
        }
        /// A u32-length-prefixed string or byte run.
        fn prefixed(&mut self) -> Option<()> {
            let n = self.u32()?;
            self.skip(n)
        }
    }
    let mut c = Cursor(body);
    let fits = match opcode {
        // id u16, name, encoding, data (u32 length; mcap checks that one).
        op::SCHEMA => c
            .skip(2)
            .and_then(|_| c.prefixed())
            .and_then(|_| c.prefixed()),
        // id u16, schema id u16, topic, message encoding, metadata map.
        op::CHANNEL => c
            .skip(4)
            .and_then(|_| c.prefixed())
            .and_then(|_| c.prefixed())
            .and_then(|_| {
                let map_len = c.u32()?;
                let mut map = Cursor(c.0.get(..map_len)?);
                while !map.0.is_empty() {
                    map.prefixed()?;
                    map.prefixed()?;
                }
                Some(())
            }),
        _ => Some(()),
    };
    fits.ok_or(mcap::McapError::UnexpectedEoc)
}

/// Walks the top-level records (opcode, u64 length, body) and, inside every
/// uncompressed chunk, the records' framing: mcap 0.26 subtracts an inner
/// record's length from the chunk's remaining size unchecked and panics (or,
/// without overflow checks, wraps) when it does not fit (found by
/// `scripts/fuzz mcap`). A framing that runs off the end of the file is left
/// for the reader to report.
fn check_uncompressed_chunks(bytes: &[u8]) -> Result<(), mcap::McapError> {
    let u64_at = |i: usize| le_u64(bytes, i);
    let u32_at = |i: usize| le_u32(bytes, i);
    let mut at = 8; // after the magic
    while let (Some(&op), Some(len)) = (bytes.get(at), u64_at(at + 1)) {
        let body = at + 9;
        let end = usize::try_from(len)
            .ok()
            .and_then(|l| body.checked_add(l))
            .unwrap_or(usize::MAX);
        if op == op::CHUNK {
            // start u64, end u64, uncompressed size u64, crc u32, compression
            // (u32 length + name), records length u64, records. A cut file may
            // end inside the chunk: the records there are checked as far as
            // they go, each against the chunk's declared records length.
            let Some(name_len) = u32_at(body + 28) else {
                break;
            };
            let name_end = body + 32 + name_len;
            let records_len = u64_at(name_end).and_then(|l| usize::try_from(l).ok());
            if let (0, Some(records_len)) = (name_len, records_len) {
                let records = name_end + 8;
                let Some(declared_end) = records.checked_add(records_len) else {
                    return Err(mcap::McapError::UnexpectedEoc);
                };
                let mut r = records;
                while r < declared_end {
                    let Some(inner) = u64_at(r + 1).and_then(|l| usize::try_from(l).ok()) else {
                        break; // the file ends here
                    };
                    match (r + 9).checked_add(inner).filter(|&e| e <= declared_end) {
                        Some(next) => r = next,
                        None => return Err(mcap::McapError::UnexpectedEoc),
                    }
                }
            }
        }
        if op == op::FOOTER || end >= bytes.len() {
            break;
        }
        at = end;
    }
    Ok(())
}

/// Every message of an MCAP file in file order, chunks unpacked, through
/// mcap's sans-io reader with a record length limit: the ready-made message
/// stream sets none, so a chunk's claimed size or a garbage record length
/// inside a chunk was allocated unchecked (8 garbage bytes: a 2.3e17-byte
/// allocation, an abort). Returns the messages read and the error that
/// stopped the reading, if any.
fn read_messages(bytes: &[u8], complete: bool) -> (Vec<RawMessage>, Option<mcap::McapError>) {
    use mcap::records::Record;
    // (Records other than schemas, channels and messages are skipped unparsed.)
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let limit = Log::record_length_limit(bytes.len());
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_end_magic(!complete)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(limit),
    );
    let mut rest = bytes;
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels: HashMap<u16, (String, u16)> = HashMap::new();
    let mut messages = Vec::new();
    while let Some(event) = reader.next_event() {
        let record = match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let n = need.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
                continue;
            }
            Ok(LinearReadEvent::Record { data, opcode }) => match opcode {
                // Only these carry what a log's reader needs; the others (header,
                // indexes, statistics, attachments...) are not parsed at all.
                op::SCHEMA | op::CHANNEL | op::MESSAGE => {
                    if let Err(e) = check_declared_lengths(opcode, data) {
                        return (messages, Some(e));
                    }
                    mcap::parse_record(opcode, data)
                }
                _ => continue,
            },
            Err(e) => return (messages, Some(e)),
        };
        match record {
            Ok(Record::Schema { header, .. }) => {
                schemas.insert(header.id, header.name);
            }
            Ok(Record::Channel(c)) => {
                channels.insert(c.id, (c.topic, c.schema_id));
            }
            Ok(Record::Message { header, data }) => {
                let Some((topic, schema_id)) = channels.get(&header.channel_id) else {
                    let e = mcap::McapError::UnknownChannel(header.sequence, header.channel_id);
                    return (messages, Some(e));
                };
                messages.push(RawMessage {
                    topic: topic.clone(),
                    schema: schemas.get(schema_id).cloned().unwrap_or_default(),
                    log_time: header.log_time,
                    sequence: header.sequence,
                    data: data.into_owned(),
                });
            }
            Ok(_) => {}
            Err(e) => return (messages, Some(e)),
        }
    }
    (messages, None)
}

impl Log {
    /// Reads `path`; a log cut by a crash is read up to its last complete
    /// chunk and `warning` says so.
    pub fn open(path: &Path) -> Result<Self, LogError> {
        let bytes = std::fs::read(path).map_err(|source| LogError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&bytes, path)
    }

    /// The longest record (or unpacked chunk) read from a file of `file_len`
    /// bytes: zstd on this project's JSON reaches about 10:1, so 1000 times
    /// the file (at least 1 MiB, at most 4 GiB) is far beyond any real record
    /// and far below the 2.3e17 bytes eight garbage bytes once claimed.
    pub fn record_length_limit(file_len: usize) -> usize {
        file_len.saturating_mul(1000).clamp(1 << 20, 4 << 30)
    }

    /// Reads a log from memory.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self, LogError> {
        const MAGIC: &[u8] = b"\x89MCAP0\r\n";
        if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
            return Err(LogError::NotMcap {
                path: path.to_path_buf(),
                detail: "no MCAP magic at the start".into(),
            });
        }
        let complete = bytes.len() >= 2 * MAGIC.len() && bytes.ends_with(MAGIC);
        let (messages, error) = match check_uncompressed_chunks(bytes) {
            Err(e) => (Vec::new(), Some(e)),
            // The checks above cover what fuzzing found in mcap's reader; a
            // panic it still has on corrupt input becomes an error, not a
            // crash of the program reading the log. (Fuzz builds abort in the
            // panic hook first, so scripts/fuzz still reports it.)
            Ok(()) => {
                std::panic::catch_unwind(|| read_messages(bytes, complete)).map_err(|_| {
                    LogError::ReaderFailed {
                        path: path.to_path_buf(),
                    }
                })?
            }
        };
        let mut warning = None;
        match error {
            Some(e) if !complete => {
                warning = Some(format!(
                    "{}: the log was cut (no summary section; {e}): read {} messages up to the last complete chunk",
                    path.display(),
                    messages.len()
                ));
            }
            Some(source) => {
                return Err(LogError::Mcap {
                    path: path.to_path_buf(),
                    source,
                })
            }
            None => {}
        }
        if !complete && warning.is_none() {
            warning = Some(format!(
                "{}: the log was cut (no summary section): read {} messages up to the last complete chunk",
                path.display(),
                messages.len()
            ));
        }
        Ok(Self {
            path: path.to_path_buf(),
            messages,
            warning,
        })
    }

    /// Every message of `T`'s topic, decoded, in file order.
    pub fn read<T: Message>(&self) -> Result<Vec<T>, LogError> {
        let mut out = Vec::new();
        for (i, m) in self
            .messages
            .iter()
            .filter(|m| m.topic == T::TOPIC)
            .enumerate()
        {
            if m.schema != T::SCHEMA {
                return Err(LogError::WrongSchema {
                    path: self.path.clone(),
                    topic: m.topic.clone(),
                    expected: T::SCHEMA,
                    found: m.schema.clone(),
                });
            }
            let value = serde_json::from_slice(&m.data).map_err(|source| LogError::BadMessage {
                path: self.path.clone(),
                topic: m.topic.clone(),
                index: i + 1,
                log_time_s: m.log_time as f64 * 1e-9,
                source,
            })?;
            out.push(value);
        }
        Ok(out)
    }

    /// Message count per topic.
    pub fn topics(&self) -> BTreeMap<String, usize> {
        let mut counts = BTreeMap::new();
        for m in &self.messages {
            *counts.entry(m.topic.clone()).or_default() += 1;
        }
        counts
    }

    /// The notes the recorder wrote (kind, text).
    pub fn notes(&self) -> Vec<(String, String)> {
        self.messages
            .iter()
            .filter(|m| m.topic == NOTE_TOPIC)
            .filter_map(|m| serde_json::from_slice::<serde_json::Value>(&m.data).ok())
            .map(|v| {
                (
                    v["kind"].as_str().unwrap_or("").to_string(),
                    v["text"].as_str().unwrap_or("").to_string(),
                )
            })
            .collect()
    }
}
