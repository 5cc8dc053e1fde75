//! The one codec of aware: how a message becomes bytes (for recordings and anything else that
//! stores or forwards messages) and back. Call sites never name the serialisation library, so
//! that it can be swapped here alone; bincode 2.0.1 is behind it (3.0.0 is a tombstone that
//! does not compile, and 2.0.1 is unmaintained: RUSTSEC-2025-0141).

use serde::Serialize;
use serde::de::DeserializeOwned;

/// The encoding's name, as MCAP's `message_encoding`.
pub const ENCODING: &str = "bincode";
/// What exactly the bytes are, for a recording's metadata.
pub const ENCODING_DETAILS: &str =
    "bincode 2.0.1, serde, config::standard(): little-endian, variable-length integers";

/// A message that could not be encoded or decoded.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    #[error("cannot encode: {0}")]
    Encode(#[from] bincode::error::EncodeError),
    #[error("cannot decode: {0}")]
    Decode(#[from] bincode::error::DecodeError),
    #[error("{extra} bytes left over after the message")]
    Trailing { extra: usize },
}

fn config() -> bincode::config::Configuration {
    bincode::config::standard()
}

/// Encodes `value`.
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, CodecError> {
    Ok(bincode::serde::encode_to_vec(value, config())?)
}

/// Decodes a whole `T` from `bytes` (trailing bytes are an error).
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CodecError> {
    let (value, used) = bincode::serde::decode_from_slice(bytes, config())?;
    if used != bytes.len() {
        return Err(CodecError::Trailing {
            extra: bytes.len() - used,
        });
    }
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truncated_and_padded_bytes_are_errors() {
        let bytes = encode(&(1u64, 2.5f64, [7u8; 4])).unwrap();
        assert!(decode::<(u64, f64, [u8; 4])>(&bytes[..bytes.len() - 1]).is_err());
        let mut padded = bytes.clone();
        padded.push(0);
        assert!(matches!(
            decode::<(u64, f64, [u8; 4])>(&padded),
            Err(CodecError::Trailing { extra: 1 })
        ));
    }
}
