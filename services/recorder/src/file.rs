//! The MCAP file of a recording: writing it (so that every complete chunk survives a crash of
//! the writer) and reading it back leniently (every message before any damage is kept, and
//! the damage is reported with its byte offset).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use aware_interfaces::codec;
use aware_interfaces::services::{self, Message, ServiceSpec, Stamp, Topic};
use mcap::records::{MessageHeader, Metadata, op};

use crate::lenient::{self, Rec};

/// The MCAP profile of aware's recordings.
pub const PROFILE: &str = "aware";
/// Metadata: how the recording was made (command, domain, clock).
pub const META_RECORDING: &str = "aware.recording";
/// Metadata: the experiment configuration (JSON under the key `json`).
pub const META_EXPERIMENT: &str = "aware.experiment";
/// Key of [`META_RECORDING`]: when the recorder joined the session, and its value for a
/// recorder that joined a running one.
pub const JOINED: &str = "joined";
pub const JOINED_LATE: &str = "mid-session";

/// Metadata: a gap in a topic's sequence numbers, written when it is seen.
pub const META_GAP: &str = "aware.gap";
/// Metadata: per-topic counts, written when the recording is finished.
pub const META_STATS: &str = "aware.stats";
/// Attachment media types.
pub const MEDIA_TOML: &str = "application/toml";
pub const MEDIA_TEXT: &str = "text/plain";

/// A recording that cannot be written or read at all.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{path}: {what}")]
    Io { path: PathBuf, what: String },
    #[error("{path}: not an MCAP file ({what})")]
    NotMcap { path: PathBuf, what: String },
    #[error("{path}: {what}")]
    Mcap { path: PathBuf, what: String },
}

/// What a recording says about how it was made.
#[derive(Debug, Clone, Default)]
pub struct About {
    /// The command line that made it.
    pub created_by: String,
    pub domain: String,
    /// The experiment clock's speed and origin (CLOCK_MONOTONIC ns) of the recorded run.
    pub speed: f64,
    pub origin_ns: u64,
    /// The experiment configuration as JSON, if the recorder knows it.
    pub experiment_json: Option<String>,
    /// Files stored with the recording: (name, media type, bytes), e.g. the launch file.
    pub attachments: Vec<(String, String, Vec<u8>)>,
    /// It joined a running session (`aware record --domain`): what was published before its
    /// first message of a topic is a gap (every stream starts at sequence number 0).
    pub joined_late: bool,
}

/// Counts of one topic while recording.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TopicStats {
    pub messages: u64,
    pub bytes: u64,
    /// Sequence numbers that never arrived.
    pub missing: u64,
    /// Times the sequence started again from a lower number (a restarted publisher).
    pub restarts: u64,
    /// A recorder that joined late: messages published before its first one of the topic.
    #[serde(default)]
    pub before_first: u64,
}

/// Follows one publisher's sequence numbers (which go up by one per message).
#[derive(Debug, Clone, Copy, Default)]
pub struct SeqCheck {
    next: Option<u64>,
}

/// What one sequence number says about the stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeqStep {
    InOrder,
    /// `missing` numbers from `expected` on never arrived.
    Gap {
        expected: u64,
        missing: u64,
    },
    /// The sequence started again lower (a restarted publisher).
    Restart,
}

impl SeqCheck {
    /// A stream whose first number should be 0 (one joined late: what it missed counts).
    pub fn from_zero() -> SeqCheck {
        SeqCheck { next: Some(0) }
    }

    pub fn see(&mut self, seq: u64) -> SeqStep {
        let step = match self.next {
            Some(next) if seq > next => SeqStep::Gap {
                expected: next,
                missing: seq - next,
            },
            Some(next) if seq < next => SeqStep::Restart,
            _ => SeqStep::InOrder,
        };
        self.next = Some(seq + 1);
        step
    }
}

impl TopicStats {
    /// Counts what `step` says.
    pub fn count(&mut self, step: SeqStep) {
        match step {
            SeqStep::Gap { missing, .. } => self.missing += missing,
            SeqStep::Restart => self.restarts += 1,
            SeqStep::InOrder => {}
        }
    }
}

struct ChannelOut {
    id: u16,
    topic: &'static str,
    seq: SeqCheck,
    stats: TopicStats,
}

/// Writes one recording. Chunks are zstd-compressed; [`Writer::flush`] closes the current
/// chunk, so that a reader can use everything up to it even if the writer is killed.
pub struct Writer {
    inner: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    channels: Vec<ChannelOut>,
    sequence: u32,
    /// Every stream is expected from sequence number 0 (a recorder that joined late).
    from_zero: bool,
}

impl std::fmt::Debug for Writer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Writer").field("path", &self.path).finish()
    }
}

/// Nanoseconds since the Unix epoch (MCAP's customary log time).
pub fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// The JSON Schema of a message type, as stored in the recording's schema records.
pub fn schema_of<T: Message>() -> Vec<u8> {
    let schema = schemars::schema_for!(T);
    serde_json::to_vec(&schema).unwrap_or_default()
}

impl Writer {
    /// Creates `path` and writes the header, the metadata and the attachments of `about`.
    pub fn create(path: &Path, about: &About) -> Result<Writer, RecordingError> {
        let io = |what: String| RecordingError::Io {
            path: path.to_path_buf(),
            what,
        };
        let file = File::create(path).map_err(|e| io(format!("cannot create: {e}")))?;
        let options = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(format!("aware {}", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            // One thread: the recorder shares two cores with the whole graph.
            .compression_threads(0)
            .chunk_size(Some(256 * 1024));
        let inner = options
            .create(BufWriter::new(file))
            .map_err(|e| io(e.to_string()))?;
        let mut w = Writer {
            inner,
            path: path.to_path_buf(),
            channels: Vec::new(),
            sequence: 0,
            from_zero: about.joined_late,
        };
        let now = unix_ns();
        w.metadata(
            META_RECORDING,
            [
                ("created_by", about.created_by.clone()),
                ("domain", about.domain.clone()),
                ("speed", about.speed.to_string()),
                ("origin_ns", about.origin_ns.to_string()),
                ("started_unix_ns", now.to_string()),
                ("message_encoding", codec::ENCODING.to_string()),
                ("encoding_details", codec::ENCODING_DETAILS.to_string()),
                (
                    JOINED,
                    if about.joined_late {
                        JOINED_LATE
                    } else {
                        "at start"
                    }
                    .to_string(),
                ),
            ],
        )?;
        if let Some(json) = &about.experiment_json {
            w.metadata(META_EXPERIMENT, [("json", json.clone())])?;
        }
        for (name, media_type, data) in &about.attachments {
            w.inner
                .attach(&mcap::Attachment {
                    log_time: now,
                    create_time: now,
                    name: name.clone(),
                    media_type: media_type.clone(),
                    data: Cow::Borrowed(data),
                })
                .map_err(|e| w.err(e))?;
        }
        Ok(w)
    }

    fn err(&self, e: mcap::McapError) -> RecordingError {
        RecordingError::Mcap {
            path: self.path.clone(),
            what: e.to_string(),
        }
    }

    fn metadata<const N: usize>(
        &mut self,
        name: &str,
        pairs: [(&str, String); N],
    ) -> Result<(), RecordingError> {
        let metadata = Metadata {
            name: name.to_string(),
            metadata: pairs.into_iter().map(|(k, v)| (k.to_string(), v)).collect(),
        };
        self.inner
            .write_metadata(&metadata)
            .map_err(|e| self.err(e))
    }

    /// Adds the channel of a service carrying `T`; returns its index for [`Writer::write`].
    pub fn add_channel<T: Message>(&mut self, spec: ServiceSpec) -> Result<usize, RecordingError> {
        let schema = schema_of::<T>();
        let schema_id = self
            .inner
            .add_schema(spec.type_name, "jsonschema", &schema)
            .map_err(|e| self.err(e))?;
        let metadata = BTreeMap::from([
            ("encoding".to_string(), codec::ENCODING_DETAILS.to_string()),
            ("publisher".to_string(), spec.publisher.to_string()),
        ]);
        let id = self
            .inner
            .add_channel(schema_id, spec.name, codec::ENCODING, &metadata)
            .map_err(|e| self.err(e))?;
        self.channels.push(ChannelOut {
            id,
            topic: spec.name,
            seq: if self.from_zero {
                SeqCheck::from_zero()
            } else {
                SeqCheck::default()
            },
            stats: TopicStats::default(),
        });
        Ok(self.channels.len() - 1)
    }

    /// Writes one message of channel `index`, counting gaps and restarts of its sequence.
    pub fn write(
        &mut self,
        index: usize,
        stamp: Stamp,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), RecordingError> {
        let Some(ch) = self.channels.get_mut(index) else {
            return Err(RecordingError::Mcap {
                path: self.path.clone(),
                what: format!("no channel {index}"),
            });
        };
        let mut gap = None;
        if let Some(seq) = stamp.seq {
            let step = ch.seq.see(seq);
            let first = ch.stats.messages == 0;
            match step {
                // Not a loss of this recording: published before it joined.
                SeqStep::Gap { missing, .. } if first => ch.stats.before_first = missing,
                _ => ch.stats.count(step),
            }
            if let SeqStep::Gap { expected, .. } = step {
                gap = Some((ch.topic, expected, seq, first));
            }
        }
        ch.stats.messages += 1;
        ch.stats.bytes += data.len() as u64;
        let header = MessageHeader {
            channel_id: ch.id,
            sequence: self.sequence,
            log_time,
            publish_time,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.inner
            .write_to_known_channel(&header, data)
            .map_err(|e| self.err(e))?;
        if let Some((topic, expected, got, first)) = gap {
            if first {
                tracing::info!(
                    topic,
                    missed = got,
                    "joined late: {got} messages of {topic} were published before the first it recorded"
                );
            } else {
                tracing::warn!(topic, expected, got, "gap in a recorded topic");
            }
            self.metadata(
                META_GAP,
                [
                    ("topic", topic.to_string()),
                    ("expected", expected.to_string()),
                    ("got", got.to_string()),
                    ("log_time", log_time.to_string()),
                ],
            )?;
        }
        Ok(())
    }

    /// Closes the current chunk and flushes the file: what was written so far survives a kill.
    pub fn flush(&mut self) -> Result<(), RecordingError> {
        self.inner.flush().map_err(|e| self.err(e))
    }

    /// The counts so far, by topic.
    pub fn stats(&self) -> Vec<(&'static str, TopicStats)> {
        self.channels
            .iter()
            .map(|c| (c.topic, c.stats.clone()))
            .collect()
    }

    /// Writes the per-topic counts (plus `extra` pairs) and the summary, and closes the file.
    pub fn finish(mut self, extra: &[(&str, String)]) -> Result<(), RecordingError> {
        let mut pairs: BTreeMap<String, String> = self
            .stats()
            .into_iter()
            .map(|(t, s)| (t.to_string(), serde_json::to_string(&s).unwrap_or_default()))
            .collect();
        for (k, v) in extra {
            pairs.insert(k.to_string(), v.clone());
        }
        let metadata = Metadata {
            name: META_STATS.to_string(),
            metadata: pairs,
        };
        self.inner
            .write_metadata(&metadata)
            .map_err(|e| self.err(e))?;
        self.inner.finish().map_err(|e| self.err(e))?;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Reading

/// A channel of a recording.
#[derive(Debug, Clone, Default)]
pub struct ChannelInfo {
    pub topic: String,
    /// The message type name with its version.
    pub schema_name: String,
    pub schema_encoding: String,
    pub schema: Vec<u8>,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
}

/// One recorded message.
#[derive(Debug, Clone)]
pub struct RecordedMessage {
    pub channel: u16,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

/// Damage found while reading, at a byte offset of the file.
#[derive(Debug, Clone, PartialEq)]
pub struct Damage {
    pub offset: u64,
    pub what: String,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "at byte {}: {}", self.offset, self.what)
    }
}

/// A recording as read: everything that could be read, and where it was damaged.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    pub path: PathBuf,
    pub size: u64,
    pub profile: String,
    pub library: String,
    pub channels: BTreeMap<u16, ChannelInfo>,
    /// Schema records by id: (name, encoding, data).
    pub schemas: BTreeMap<u16, (String, String, Vec<u8>)>,
    /// In file order (the recorder writes in receive order).
    pub messages: Vec<RecordedMessage>,
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    pub attachments: Vec<(String, String, Vec<u8>)>,
    pub chunks: usize,
    pub damage: Vec<Damage>,
    /// The file ended with its footer: the writer finished it.
    pub complete: bool,
    /// Bytes read before the first damage that stopped reading (the whole file if none).
    pub readable_bytes: u64,
}

/// Reads the recording at `path` (see [`parse`]).
pub fn read(path: &Path) -> Result<Recording, RecordingError> {
    let bytes = std::fs::read(path).map_err(|e| RecordingError::Io {
        path: path.to_path_buf(),
        what: format!("cannot read: {e}"),
    })?;
    let mut r = parse(&bytes).map_err(|what| RecordingError::NotMcap {
        path: path.to_path_buf(),
        what,
    })?;
    r.path = path.to_path_buf();
    Ok(r)
}

/// Reads a recording from its bytes, record by record. A damaged record inside the file is
/// skipped (its length is known) and reported; a truncated file is read up to its last whole
/// record. Only a file that does not start as MCAP is an error. No length in the file is
/// trusted ([`crate::lenient`]): what is held stays proportional to the file's size.
pub fn parse(bytes: &[u8]) -> Result<Recording, String> {
    if bytes.len() < mcap::MAGIC.len() || &bytes[..mcap::MAGIC.len()] != mcap::MAGIC {
        return Err("it does not start with the MCAP magic bytes".into());
    }
    let mut r = Recording {
        size: bytes.len() as u64,
        ..Default::default()
    };
    let mut pos = mcap::MAGIC.len();
    loop {
        if pos == bytes.len() {
            r.damage.push(Damage {
                offset: pos as u64,
                what: "the file ends here without its footer (the writer did not finish: killed or still writing)".into(),
            });
            break;
        }
        let (opcode, body, next) = match lenient::next(bytes, pos) {
            Ok(record) => record,
            Err(what) => {
                r.damage.push(Damage {
                    offset: pos as u64,
                    what,
                });
                break;
            }
        };
        let at = pos as u64;
        pos = next;
        if opcode == op::FOOTER {
            if bytes[pos..].starts_with(mcap::MAGIC) {
                r.complete = true;
            } else {
                r.damage.push(Damage {
                    offset: pos as u64,
                    what: "the footer is not followed by the closing magic bytes".into(),
                });
            }
            break;
        }
        match lenient::record(opcode, body) {
            Ok(record) => take(&mut r, record, at, true),
            Err(e) => r.damage.push(Damage {
                offset: at,
                what: format!("a record (opcode 0x{opcode:02x}) does not parse: {e}; skipped"),
            }),
        }
    }
    // Reading stops at the footer or at the damage that ended it.
    r.readable_bytes = if r.complete { r.size } else { pos as u64 };
    Ok(r)
}

/// Keeps what `record` (at byte `at`) holds; a chunk's records only at the top level
/// (`top`), as MCAP has no chunks in chunks.
fn take(r: &mut Recording, record: Rec<'_>, at: u64, top: bool) {
    match record {
        Rec::Header { profile, library } => {
            r.profile = profile;
            r.library = library;
        }
        Rec::Chunk {
            uncompressed_size,
            uncompressed_crc,
            compression,
            data,
        } => {
            if !top {
                r.damage.push(Damage {
                    offset: at,
                    what: "a chunk inside a chunk; skipped".into(),
                });
                return;
            }
            r.chunks += 1;
            let records = match lenient::chunk_records(
                &compression,
                data,
                uncompressed_size,
                uncompressed_crc,
            ) {
                Ok(records) => records,
                Err(e) => {
                    r.damage.push(Damage {
                        offset: at,
                        what: format!("a chunk cannot be opened: {e}; skipped"),
                    });
                    return;
                }
            };
            let mut pos = 0;
            while pos < records.len() {
                let parsed = lenient::next(&records, pos).and_then(|(opcode, body, next)| {
                    pos = next;
                    lenient::record(opcode, body)
                });
                match parsed {
                    Ok(rec) => take(r, rec, at, false),
                    Err(e) => {
                        r.damage.push(Damage {
                            offset: at,
                            what: format!(
                                "a chunk is damaged: {e}; the rest of this chunk is skipped"
                            ),
                        });
                        return;
                    }
                }
            }
        }
        Rec::Schema {
            id,
            name,
            encoding,
            data,
        } => {
            r.schemas.insert(id, (name, encoding, data.to_vec()));
        }
        Rec::Channel {
            id,
            schema_id,
            topic,
            message_encoding,
            metadata,
        } => {
            let (schema_name, schema_encoding, schema) =
                r.schemas.get(&schema_id).cloned().unwrap_or_default();
            r.channels.insert(
                id,
                ChannelInfo {
                    topic,
                    schema_name,
                    schema_encoding,
                    schema,
                    message_encoding,
                    metadata,
                },
            );
        }
        Rec::Message {
            channel,
            log_time,
            publish_time,
            data,
        } => r.messages.push(RecordedMessage {
            channel,
            log_time,
            publish_time,
            data: data.to_vec(),
        }),
        Rec::Metadata { name, metadata } => r.metadata.push((name, metadata)),
        Rec::Attachment {
            name,
            media_type,
            data,
        } => r.attachments.push((name, media_type, data.to_vec())),
        Rec::Other => {}
    }
}

impl Recording {
    /// The channels, by id.
    pub fn topics(&self) -> impl Iterator<Item = (u16, &ChannelInfo)> {
        self.channels.iter().map(|(id, c)| (*id, c))
    }

    /// The channel id of `topic`.
    pub fn channel_of(&self, topic: &str) -> Option<u16> {
        self.topics()
            .find(|(_, c)| c.topic == topic)
            .map(|(id, _)| id)
    }

    /// The messages of `topic`, in order.
    pub fn messages_of<'a>(&'a self, topic: &str) -> impl Iterator<Item = &'a RecordedMessage> {
        let id = self.channel_of(topic);
        self.messages.iter().filter(move |m| Some(m.channel) == id)
    }

    /// The messages of `topic` decoded as `T`; those that do not decode are counted.
    pub fn decode_all<T: Message>(&self, topic: Topic<T>) -> (Vec<T>, usize) {
        let mut bad = 0;
        let out = self
            .messages_of(topic.name())
            .filter_map(|m| match codec::decode::<T>(&m.data) {
                Ok(v) => Some(v),
                Err(_) => {
                    bad += 1;
                    None
                }
            })
            .collect();
        (out, bad)
    }

    /// The first metadata record called `name`.
    pub fn metadata_named(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, m)| m)
    }

    /// Refuses topics whose message type or version differs from this build's, naming both.
    /// Topics this build does not know are refused too.
    pub fn check_versions<'a>(
        &self,
        topics: impl IntoIterator<Item = &'a str>,
    ) -> Result<(), String> {
        let mut problems = Vec::new();
        for topic in topics {
            let Some(id) = self.channel_of(topic) else {
                continue;
            };
            let recorded = &self.channels[&id];
            match services::find(topic) {
                None => problems.push(format!("topic {topic}: this build has no such service")),
                Some(spec) if spec.type_name != recorded.schema_name => problems.push(format!(
                    "topic {topic}: the recording carries {}, this build {}",
                    recorded.schema_name, spec.type_name
                )),
                Some(_) if recorded.message_encoding != codec::ENCODING => problems.push(format!(
                    "topic {topic}: message encoding {:?}, this build reads {:?}",
                    recorded.message_encoding,
                    codec::ENCODING
                )),
                Some(_) => {}
            }
        }
        if problems.is_empty() {
            Ok(())
        } else {
            Err(problems.join("; "))
        }
    }

    /// A one-line account of what could not be read, if anything.
    pub fn damage_report(&self) -> Option<String> {
        if self.damage.is_empty() {
            return None;
        }
        let what: Vec<String> = self.damage.iter().map(|d| d.to_string()).collect();
        Some(format!(
            "{}: {}; recovered {} messages in {} chunks ({} of {} bytes readable)",
            self.path.display(),
            what.join("; "),
            self.messages.len(),
            self.chunks,
            self.readable_bytes,
            self.size
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aware_interfaces::messages::TaskEventMsg;

    /// A recording of `chunks` chunks of `per_chunk` events each, in memory.
    fn recording(chunks: u64, per_chunk: u64) -> Vec<u8> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mcap");
        let mut w = Writer::create(&path, &About::default()).unwrap();
        let spec = services::find(services::TASK_EVENTS.name()).unwrap();
        let ch = w.add_channel::<TaskEventMsg>(spec).unwrap();
        w.flush().unwrap();
        for c in 0..chunks {
            for i in 0..per_chunk {
                let seq = c * per_chunk + i;
                let m = TaskEventMsg {
                    seq,
                    t_ns: seq * 10,
                    ..Default::default()
                };
                let bytes = codec::encode(&m).unwrap();
                w.write(ch, m.stamp(), seq, seq * 10, &bytes).unwrap();
            }
            w.flush().unwrap();
        }
        w.finish(&[]).unwrap();
        std::fs::read(&path).unwrap()
    }

    #[test]
    fn a_whole_file_reads_back_with_its_stats() {
        let bytes = recording(3, 50);
        let r = parse(&bytes).unwrap();
        assert!(r.complete && r.damage.is_empty(), "{:?}", r.damage);
        assert_eq!(r.messages.len(), 150);
        assert_eq!(r.profile, PROFILE);
        let ch = r.channel_of(services::TASK_EVENTS.name()).unwrap();
        assert_eq!(r.channels[&ch].schema_name, "aware.TaskEvent.v1");
        let (events, bad) = r.decode_all(services::TASK_EVENTS);
        assert_eq!(bad, 0);
        assert!(events.iter().enumerate().all(|(i, e)| e.seq == i as u64));
        let stats = r.metadata_named(META_STATS).unwrap();
        let s: TopicStats = serde_json::from_str(&stats[services::TASK_EVENTS.name()]).unwrap();
        assert_eq!((s.messages, s.missing), (150, 0));
    }

    #[test]
    fn a_cut_anywhere_never_panics_and_keeps_a_prefix() {
        let bytes = recording(4, 30);
        let mut last = 0;
        for cut in (0..bytes.len()).step_by(7) {
            match parse(&bytes[..cut]) {
                Err(_) => assert!(cut < mcap::MAGIC.len()),
                Ok(r) => {
                    assert!(!r.complete);
                    assert!(!r.damage.is_empty());
                    // More file, never fewer messages; and they are the first ones.
                    assert!(r.messages.len() >= last, "cut {cut}");
                    last = r.messages.len();
                    for (i, m) in r.messages.iter().enumerate() {
                        assert_eq!(m.log_time, i as u64);
                    }
                }
            }
        }
        assert!(
            last >= 90,
            "whole chunks before the last one survive: {last}"
        );
    }

    #[test]
    fn a_corrupt_chunk_is_skipped_and_the_others_are_kept() {
        let bytes = recording(3, 40);
        let r = parse(&bytes).unwrap();
        assert_eq!(r.messages.len(), 120);
        // Find the second message chunk by walking the records, and damage its data.
        let mut pos = mcap::MAGIC.len();
        let mut chunk_starts = Vec::new();
        while pos + 9 <= bytes.len() {
            let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
            if bytes[pos] == op::CHUNK {
                chunk_starts.push((pos, len));
            }
            if bytes[pos] == op::FOOTER {
                break;
            }
            pos += 9 + len;
        }
        // Chunk 0 holds the channel; chunks 1..=3 the messages.
        let (at, len) = chunk_starts[2];
        let mut damaged = bytes.clone();
        for b in &mut damaged[at + len - 20..at + len] {
            *b ^= 0x5a;
        }
        let r = parse(&damaged).unwrap();
        assert!(r.complete);
        assert_eq!(r.damage.len(), 1, "{:?}", r.damage);
        assert_eq!(r.damage[0].offset, at as u64);
        assert!(
            r.messages.len() >= 80 && r.messages.len() < 120,
            "{}",
            r.messages.len()
        );
        // The chunks after the damage are read.
        assert!(r.messages.iter().any(|m| m.log_time >= 80));
    }

    /// Writes `seqs` of the events topic with a recorder that joined late or not; returns
    /// its counts and the gaps it noted (expected, got).
    fn write_seqs(joined_late: bool, seqs: &[u64]) -> (TopicStats, Vec<(String, String)>) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.mcap");
        let about = About {
            joined_late,
            ..About::default()
        };
        let mut w = Writer::create(&path, &about).unwrap();
        let ch = w
            .add_channel::<TaskEventMsg>(services::find(services::TASK_EVENTS.name()).unwrap())
            .unwrap();
        for &seq in seqs {
            let stamp = Stamp {
                seq: Some(seq),
                t_ns: None,
            };
            w.write(ch, stamp, seq, seq, b"x").unwrap();
        }
        let stats = w.stats()[0].1.clone();
        w.finish(&[]).unwrap();
        let r = read(&path).unwrap();
        let gaps = r
            .metadata
            .iter()
            .filter(|(n, _)| n == META_GAP)
            .map(|(_, m)| (m["expected"].clone(), m["got"].clone()))
            .collect();
        (stats, gaps)
    }

    #[test]
    fn gaps_and_restarts_are_counted_and_noted() {
        let (stats, gaps) = write_seqs(false, &[0, 1, 2, 5, 6, 0, 1]);
        assert_eq!(
            (stats.missing, stats.restarts, stats.before_first),
            (2, 1, 0)
        );
        assert_eq!(gaps, vec![("3".into(), "5".into())]);
        // Joined late: what came before its first message is counted apart, and noted.
        let (stats, gaps) = write_seqs(true, &[40, 41, 43]);
        assert_eq!((stats.missing, stats.before_first), (1, 40));
        assert_eq!(
            gaps,
            vec![("0".into(), "40".into()), ("42".into(), "43".into())]
        );
        // A stream that began with it has nothing before.
        let (stats, gaps) = write_seqs(true, &[0, 1]);
        assert_eq!((stats.missing, stats.before_first, gaps.len()), (0, 0, 0));
    }

    #[test]
    fn other_versions_are_refused_naming_both() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v.mcap");
        let mut w = Writer::create(&path, &About::default()).unwrap();
        let mut spec = services::find(services::TASK_EVENTS.name()).unwrap();
        spec.type_name = "aware.TaskEvent.v9";
        w.add_channel::<TaskEventMsg>(spec).unwrap();
        w.finish(&[]).unwrap();
        let r = read(&path).unwrap();
        let e = r
            .check_versions([services::TASK_EVENTS.name()])
            .unwrap_err();
        assert!(
            e.contains("aware/task/events")
                && e.contains("aware.TaskEvent.v9")
                && e.contains("aware.TaskEvent.v1"),
            "{e}"
        );
    }
}
