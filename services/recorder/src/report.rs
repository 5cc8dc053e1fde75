//! What a recording holds, for people and tools: [`info`] (`aware info`), [`compare`] (two
//! recordings topic by topic, byte for byte: `aware compare`) and [`export_json`] (the same
//! channels JSON-encoded: `aware export --mcap-json`).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use crate::file::{self, Recording, RecordingError, unix_ns};
use crate::ports::inspect;

/// One topic of a recording.
#[derive(Debug, Default, serde::Serialize)]
pub struct TopicInfo {
    pub topic: String,
    pub schema: String,
    pub messages: u64,
    pub bytes: u64,
    /// Sequence numbers missing in the file.
    pub missing: u64,
    /// A recording that joined mid-session: messages published before its first one of this
    /// topic (every stream starts at sequence number 0).
    pub before_first: u64,
    pub restarts: u64,
    pub undecodable: u64,
}

/// A recording in figures (`aware info`).
#[derive(Debug, serde::Serialize)]
pub struct Info {
    pub file: String,
    pub size_bytes: u64,
    pub complete: bool,
    pub damage: Vec<String>,
    pub recovered_messages: usize,
    pub chunks: usize,
    pub library: String,
    pub how_made: BTreeMap<String, String>,
    pub duration_s: f64,
    pub episodes: usize,
    pub unfinished_episodes: usize,
    /// Episodes that the session's end cut off (the person left): marked so in the stream.
    pub aborted_episodes: usize,
    pub participants: usize,
    pub gaps_seen_while_recording: usize,
    /// The recorder joined a running session (`aware record --domain`).
    pub joined_late: bool,
    pub topics: Vec<TopicInfo>,
    pub attachments: Vec<String>,
}

/// What `r` holds: its state, topics with their counts and losses, episodes and attachments.
pub fn info(r: &Recording) -> Info {
    let joined_late = r
        .metadata_named(file::META_RECORDING)
        .and_then(|m| m.get(file::JOINED))
        .is_some_and(|v| v == file::JOINED_LATE);
    let mut topics = Vec::new();
    for (id, ch) in r.topics() {
        let mut t = TopicInfo {
            topic: ch.topic.clone(),
            schema: ch.schema_name.clone(),
            ..Default::default()
        };
        let mut check = file::SeqCheck::default();
        let mut counts = file::TopicStats::default();
        for m in r.messages.iter().filter(|m| m.channel == id) {
            t.messages += 1;
            t.bytes += m.data.len() as u64;
            match crate::ports::stamp_of(&ch.topic, &m.data) {
                Ok(stamp) => {
                    if let Some(seq) = stamp.seq {
                        if joined_late && t.messages == 1 {
                            t.before_first = seq;
                        }
                        counts.count(check.see(seq));
                    }
                }
                Err(_) => t.undecodable += 1,
            }
        }
        t.missing = counts.missing;
        t.restarts = counts.restarts;
        topics.push(t);
    }
    let session = crate::episodes::session(r);
    let participants: std::collections::BTreeSet<u32> =
        session.episodes.iter().map(|e| e.participant).collect();
    let (first, last) = (
        r.messages.iter().map(|m| m.log_time).min().unwrap_or(0),
        r.messages.iter().map(|m| m.log_time).max().unwrap_or(0),
    );
    Info {
        file: r.path.display().to_string(),
        size_bytes: r.size,
        complete: r.complete,
        damage: r.damage.iter().map(|d| d.to_string()).collect(),
        recovered_messages: r.messages.len(),
        chunks: r.chunks,
        library: r.library.clone(),
        how_made: r
            .metadata_named(file::META_RECORDING)
            .cloned()
            .unwrap_or_default(),
        duration_s: last.saturating_sub(first) as f64 * 1e-9,
        episodes: session.episodes.len(),
        unfinished_episodes: session.unfinished,
        aborted_episodes: session.aborted,
        participants: participants.len(),
        joined_late,
        gaps_seen_while_recording: r
            .metadata
            .iter()
            .filter(|(n, _)| n == file::META_GAP)
            .count(),
        topics,
        attachments: r
            .attachments
            .iter()
            .map(|(n, m, d)| format!("{n} ({m}, {} bytes)", d.len()))
            .collect(),
    }
}

/// Per topic: the number of messages in each, and the first index where they differ.
pub fn compare(a: &Recording, b: &Recording, topics: &[String]) -> Vec<String> {
    let mut differences = Vec::new();
    for t in topics {
        let xs: Vec<&[u8]> = a.messages_of(t).map(|m| m.data.as_slice()).collect();
        let ys: Vec<&[u8]> = b.messages_of(t).map(|m| m.data.as_slice()).collect();
        if let Some(i) = xs.iter().zip(&ys).position(|(x, y)| x != y) {
            differences.push(format!(
                "{t}: message {i} differs ({} vs {} messages)",
                xs.len(),
                ys.len()
            ));
        } else if xs.len() != ys.len() {
            differences.push(format!(
                "{t}: {} vs {} messages (the shorter is a prefix of the longer)",
                xs.len(),
                ys.len()
            ));
        }
    }
    differences
}

/// How many messages an export wrote, and how many it left out (they do not decode).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Exported {
    pub messages: usize,
    pub undecodable: usize,
}

/// Writes the channels of `r` to `out` JSON-encoded, with their JSON Schemas (for Foxglove and
/// other viewers), metadata and attachments as they are. `done` hears how many of the
/// recording's messages are through, now and then (for a progress bar).
pub fn export_json(
    r: &Recording,
    out: &Path,
    done: &mut dyn FnMut(usize),
) -> Result<Exported, RecordingError> {
    let fail = |e: &dyn std::fmt::Display| RecordingError::Mcap {
        path: out.to_path_buf(),
        what: e.to_string(),
    };
    let f = File::create(out).map_err(|e| RecordingError::Io {
        path: out.to_path_buf(),
        what: format!("cannot create: {e}"),
    })?;
    let mut w = mcap::WriteOptions::new()
        .profile(file::PROFILE)
        .library(format!("aware {} export", env!("CARGO_PKG_VERSION")))
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .create(BufWriter::new(f))
        .map_err(|e| fail(&e))?;
    for (name, metadata) in &r.metadata {
        let mut metadata = metadata.clone();
        if name == file::META_RECORDING {
            // These messages are JSON now; where they came from is kept beside it.
            for key in ["message_encoding", "encoding_details"] {
                if let Some(v) = metadata.remove(key) {
                    metadata.insert(format!("recorded_{key}"), v);
                }
            }
            metadata.insert("message_encoding".into(), "json".into());
        }
        w.write_metadata(&mcap::records::Metadata {
            name: name.clone(),
            metadata,
        })
        .map_err(|e| fail(&e))?;
    }
    for (name, media_type, data) in &r.attachments {
        w.attach(&mcap::Attachment {
            log_time: unix_ns(),
            create_time: unix_ns(),
            name: name.clone(),
            media_type: media_type.clone(),
            data: Cow::Borrowed(data),
        })
        .map_err(|e| fail(&e))?;
    }
    let mut ids: BTreeMap<u16, u16> = BTreeMap::new();
    for (id, ch) in r.topics() {
        // The named form's schema; a topic this build does not know keeps its own (its
        // messages do not decode and are left out).
        let schema = crate::ports::named_schema(&ch.topic).unwrap_or_else(|| ch.schema.clone());
        let schema = w
            .add_schema(&ch.schema_name, "jsonschema", &schema)
            .map_err(|e| fail(&e))?;
        let mut metadata = ch.metadata.clone();
        metadata.remove("encoding");
        metadata.insert("encoding".into(), "json (named: words, not codes)".into());
        let channel = w
            .add_channel(schema, &ch.topic, "json", &metadata)
            .map_err(|e| fail(&e))?;
        ids.insert(id, channel);
    }
    let mut n = 0;
    let mut undecodable = 0usize;
    for (seq, m) in r.messages.iter().enumerate() {
        if seq % 4096 == 0 {
            done(seq);
        }
        let (Some(ch), Some(&id)) = (r.channels.get(&m.channel), ids.get(&m.channel)) else {
            continue;
        };
        let Ok((_, json)) = inspect(&ch.topic, &m.data) else {
            undecodable += 1;
            continue;
        };
        let bytes = serde_json::to_vec(&json).map_err(|e| fail(&e))?;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: id,
                sequence: seq as u32,
                log_time: m.log_time,
                publish_time: m.publish_time,
            },
            &bytes,
        )
        .map_err(|e| fail(&e))?;
        n += 1;
    }
    w.finish().map_err(|e| fail(&e))?;
    Ok(Exported {
        messages: n,
        undecodable,
    })
}
