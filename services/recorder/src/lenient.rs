//! The record-level MCAP reader behind [`crate::file::parse`], which trusts no length in the
//! file: every length (of a string, a map, a schema's or an attachment's data, a chunk's data
//! and what it expands to) is checked against the bytes that remain before anything is
//! allocated. A damaged record is an error naming what is wrong, never a panic, an abort or an
//! allocation larger than the file allows. (The mcap crate's parser trusts the inner lengths:
//! a string length of 2^40 is an allocation of 2^40 bytes.)

use std::borrow::Cow;
use std::collections::BTreeMap;

use mcap::records::op;

/// The most a chunk may expand to, in bytes of its records per byte of its compressed data
/// (aware's chunks expand about 5 times; zstd cannot expand beyond ~32,000 times).
pub const CHUNK_EXPANSION_MAX: u64 = 256;
/// The most a chunk may expand to in all (the recorder writes chunks of 256 KiB).
pub const CHUNK_BYTES_MAX: u64 = 256 << 20;

/// One record as aware needs it; the data borrow the file's (or a chunk's) bytes.
#[derive(Debug)]
pub enum Rec<'a> {
    Header {
        profile: String,
        library: String,
    },
    Schema {
        id: u16,
        name: String,
        encoding: String,
        data: &'a [u8],
    },
    Channel {
        id: u16,
        schema_id: u16,
        topic: String,
        message_encoding: String,
        metadata: BTreeMap<String, String>,
    },
    Message {
        channel: u16,
        log_time: u64,
        publish_time: u64,
        data: &'a [u8],
    },
    Chunk {
        uncompressed_size: u64,
        uncompressed_crc: u32,
        compression: String,
        data: &'a [u8],
    },
    Metadata {
        name: String,
        metadata: BTreeMap<String, String>,
    },
    Attachment {
        name: String,
        media_type: String,
        data: &'a [u8],
    },
    /// Indexes, statistics and the like, which a linear reading does not need.
    Other,
}

/// The bytes of a record not read yet.
struct Cursor<'a> {
    rest: &'a [u8],
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: u64, what: &str) -> Result<&'a [u8], String> {
        if n > self.rest.len() as u64 {
            return Err(format!(
                "{what} of {n} bytes, but only {} remain in the record",
                self.rest.len()
            ));
        }
        let (head, tail) = self.rest.split_at(n as usize);
        self.rest = tail;
        Ok(head)
    }

    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], String> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N as u64, what)?);
        Ok(a)
    }

    fn u16(&mut self, what: &str) -> Result<u16, String> {
        self.array(what).map(u16::from_le_bytes)
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        self.array(what).map(u32::from_le_bytes)
    }

    fn u64(&mut self, what: &str) -> Result<u64, String> {
        self.array(what).map(u64::from_le_bytes)
    }

    /// A string: its u32 length, then UTF-8.
    fn string(&mut self, what: &str) -> Result<String, String> {
        let len = self.u32(what)?;
        let bytes = self.take(u64::from(len), what)?;
        String::from_utf8(bytes.to_vec()).map_err(|e| format!("{what} is not UTF-8: {e}"))
    }

    /// A map of strings: its u32 length in bytes, then key and value strings.
    fn string_map(&mut self, what: &str) -> Result<BTreeMap<String, String>, String> {
        let len = self.u32(what)?;
        let mut inner = Cursor {
            rest: self.take(u64::from(len), what)?,
        };
        let mut map = BTreeMap::new();
        while !inner.rest.is_empty() {
            let key = inner.string(what)?;
            let value = inner.string(what)?;
            map.insert(key, value);
        }
        Ok(map)
    }
}

/// Parses the body of one record of opcode `opcode`.
pub fn record(opcode: u8, body: &[u8]) -> Result<Rec<'_>, String> {
    let mut c = Cursor { rest: body };
    Ok(match opcode {
        op::HEADER => Rec::Header {
            profile: c.string("the profile")?,
            library: c.string("the library")?,
        },
        op::SCHEMA => {
            let id = c.u16("the schema id")?;
            let name = c.string("the schema name")?;
            let encoding = c.string("the schema encoding")?;
            let len = c.u32("the schema data")?;
            Rec::Schema {
                id,
                name,
                encoding,
                data: c.take(u64::from(len), "the schema data")?,
            }
        }
        op::CHANNEL => Rec::Channel {
            id: c.u16("the channel id")?,
            schema_id: c.u16("the channel's schema id")?,
            topic: c.string("the topic")?,
            message_encoding: c.string("the message encoding")?,
            metadata: c.string_map("the channel metadata")?,
        },
        op::MESSAGE => {
            let channel = c.u16("the message's channel")?;
            let _sequence = c.u32("the message's sequence")?;
            Rec::Message {
                channel,
                log_time: c.u64("the log time")?,
                publish_time: c.u64("the publish time")?,
                data: c.rest,
            }
        }
        op::CHUNK => {
            let _start = c.u64("the chunk's start time")?;
            let _end = c.u64("the chunk's end time")?;
            let uncompressed_size = c.u64("the chunk's uncompressed size")?;
            let uncompressed_crc = c.u32("the chunk's CRC")?;
            let compression = c.string("the chunk's compression")?;
            let len = c.u64("the chunk's records")?;
            Rec::Chunk {
                uncompressed_size,
                uncompressed_crc,
                compression,
                data: c.take(len, "the chunk's records")?,
            }
        }
        op::METADATA => Rec::Metadata {
            name: c.string("the metadata name")?,
            metadata: c.string_map("the metadata")?,
        },
        op::ATTACHMENT => {
            let _log_time = c.u64("the attachment's log time")?;
            let _create_time = c.u64("the attachment's create time")?;
            let name = c.string("the attachment name")?;
            let media_type = c.string("the attachment's media type")?;
            let len = c.u64("the attachment data")?;
            let data = c.take(len, "the attachment data")?;
            let crc = c.u32("the attachment's CRC")?;
            let covered = &body[..body.len() - c.rest.len() - 4];
            if crc != 0 && crc32fast::hash(covered) != crc {
                return Err("the attachment's CRC does not match its bytes".into());
            }
            Rec::Attachment {
                name,
                media_type,
                data,
            }
        }
        _ => Rec::Other,
    })
}

/// The records of a chunk, decompressed (at most [`CHUNK_EXPANSION_MAX`] times its compressed
/// size and [`CHUNK_BYTES_MAX`]) and checked against its CRC.
pub fn chunk_records<'a>(
    compression: &str,
    data: &'a [u8],
    uncompressed_size: u64,
    uncompressed_crc: u32,
) -> Result<Cow<'a, [u8]>, String> {
    let most = (data.len() as u64)
        .saturating_mul(CHUNK_EXPANSION_MAX)
        .saturating_add(4096)
        .min(CHUNK_BYTES_MAX);
    if uncompressed_size > most {
        return Err(format!(
            "it claims {uncompressed_size} bytes from {} compressed; at most {most} are believed",
            data.len()
        ));
    }
    let records: Cow<'a, [u8]> = match compression {
        "" => Cow::Borrowed(data),
        "zstd" => Cow::Owned(
            zstd::bulk::decompress(data, uncompressed_size as usize)
                .map_err(|e| format!("zstd: {e}"))?,
        ),
        other => return Err(format!("compression {other:?} is not one aware reads")),
    };
    if records.len() as u64 != uncompressed_size {
        return Err(format!(
            "it expands to {} bytes, not the {uncompressed_size} it claims",
            records.len()
        ));
    }
    if uncompressed_crc != 0 && crc32fast::hash(&records) != uncompressed_crc {
        return Err("its CRC does not match its records".into());
    }
    Ok(records)
}

/// The next record of `bytes` at `pos`: its opcode, its body and where the next one starts;
/// an error says why there is none (too few bytes left for its length).
pub fn next(bytes: &[u8], pos: usize) -> Result<(u8, &[u8], usize), String> {
    let rest = &bytes[pos.min(bytes.len())..];
    if rest.len() < 9 {
        return Err(format!(
            "truncated: {} bytes left, a record header needs 9",
            rest.len()
        ));
    }
    let opcode = rest[0];
    let mut len_bytes = [0u8; 8];
    len_bytes.copy_from_slice(&rest[1..9]);
    let len = u64::from_le_bytes(len_bytes);
    if len > (rest.len() - 9) as u64 {
        return Err(format!(
            "truncated: a record (opcode 0x{opcode:02x}) of {len} bytes, but the file ends {} bytes later",
            rest.len() - 9
        ));
    }
    let end = 9 + len as usize;
    Ok((opcode, &rest[9..end], pos + end))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_length_is_bounded_by_what_remains() {
        // A header whose profile claims 2^32-1 bytes.
        let body = [0xff, 0xff, 0xff, 0xff, b'a'];
        let e = record(op::HEADER, &body).unwrap_err();
        assert!(e.contains("the profile of 4294967295 bytes"), "{e}");
        // A map whose length is larger than the record.
        let mut body = vec![1, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0];
        body.extend_from_slice(&u32::MAX.to_le_bytes());
        let e = record(op::CHANNEL, &body).unwrap_err();
        assert!(e.contains("the channel metadata"), "{e}");
        // An attachment too short for its CRC.
        let e = record(op::ATTACHMENT, &[0; 20]).unwrap_err();
        assert!(e.contains("only"), "{e}");
        // A chunk that claims to expand 2^40 times.
        let e = chunk_records("zstd", &[0; 10], 1 << 40, 0).unwrap_err();
        assert!(e.contains("at most 6656 are believed"), "{e}");
        let e = chunk_records("lz5", &[0; 10], 10, 0).unwrap_err();
        assert!(e.contains("lz5"), "{e}");
        let e = chunk_records("", &[0; 10], 10, 1).unwrap_err();
        assert!(e.contains("CRC"), "{e}");
        assert_eq!(&*chunk_records("", &[7; 10], 10, 0).unwrap(), &[7; 10]);
    }

    #[test]
    fn a_record_longer_than_the_file_is_truncation() {
        let mut bytes = vec![op::MESSAGE];
        bytes.extend_from_slice(&u64::MAX.to_le_bytes());
        let e = next(&bytes, 0).unwrap_err();
        assert!(e.contains("of 18446744073709551615 bytes"), "{e}");
        assert!(next(&bytes, 100).is_err());
    }
}
