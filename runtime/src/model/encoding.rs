//! How dsm files are stored on disk: plain JSON, readable and diffable, for small graphs,
//! policies and snapshots; gzip-compressed JSON (`.json.gz`) for large ones. The choice on
//! writing is the path's extension; on reading it is the content (gzip's magic bytes), so
//! a renamed file still loads. Compression keeps the one versioned JSON schema (the
//! `format` and `version` fields inside), so every validator and error message is the
//! same whichever encoding a file has (docs/model.md, "Files").
//!
//! gzip (DEFLATE, RFC 1952) rather than a binary serde format: our types use internally
//! tagged enums and skipped empty fields, which postcard and bincode cannot decode, and a
//! compressed file stays readable with `zcat`. Measured on AS1's graph (docs/model.md):
//! 5.3 MB of JSON to about 0.3 MB.

use crate::model::limits::MAX_INPUT_BYTES;
use flate2::Compression;
use flate2::read::GzDecoder;
use flate2::write::GzEncoder;
use std::io::{self, Read, Write};
use std::path::Path;

/// The first two bytes of every gzip stream.
const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

/// Why stored bytes are not a dsm file's text.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error("{0}")]
    Io(#[from] io::Error),
    #[error("larger than {MAX_INPUT_BYTES} bytes, the limit for an input file")]
    TooLarge,
    #[error("not UTF-8 text")]
    NotText,
    #[error("corrupt gzip data: {0}")]
    Gzip(io::Error),
}

/// Whether a path asks for the compressed encoding (`graph.json.gz`).
pub fn is_compressed(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gz"))
}

/// A dsm file's text as stored at `path`: gzip-compressed when the path ends in `.gz`,
/// as is otherwise.
pub fn encode(path: &Path, text: &str) -> Vec<u8> {
    if !is_compressed(path) {
        return text.as_bytes().to_vec();
    }
    let mut enc = GzEncoder::new(Vec::new(), Compression::default());
    // Writing into a Vec cannot fail.
    let _ = enc.write_all(text.as_bytes());
    enc.finish().unwrap_or_default()
}

/// Stored bytes back to text: decompressed when they start with gzip's magic bytes, with
/// the input limit applied to the decompressed size (a small file may not expand into an
/// exhausted memory).
pub fn decode(bytes: Vec<u8>) -> Result<String, DecodeError> {
    let bytes = if bytes.starts_with(&GZIP_MAGIC) {
        let mut out = Vec::new();
        GzDecoder::new(bytes.as_slice())
            .take(MAX_INPUT_BYTES + 1)
            .read_to_end(&mut out)
            .map_err(DecodeError::Gzip)?;
        out
    } else {
        bytes
    };
    if bytes.len() as u64 > MAX_INPUT_BYTES {
        return Err(DecodeError::TooLarge);
    }
    String::from_utf8(bytes).map_err(|_| DecodeError::NotText)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compressed_text_round_trips_and_plain_text_passes_through() {
        let text = "{\"format\": \"dsm-graph\", \"version\": 1}\n".repeat(100);
        let gz = encode(Path::new("g.json.gz"), &text);
        assert!(gz.starts_with(&GZIP_MAGIC));
        assert!(gz.len() < text.len() / 10);
        assert_eq!(decode(gz).unwrap(), text);
        let plain = encode(Path::new("g.json"), &text);
        assert_eq!(plain, text.as_bytes());
        assert_eq!(decode(plain).unwrap(), text);
    }

    #[test]
    fn corrupt_and_non_text_streams_are_refused() {
        let mut gz = encode(Path::new("g.gz"), &"x".repeat(1000));
        let n = gz.len();
        gz.truncate(n / 2);
        assert!(matches!(decode(gz), Err(DecodeError::Gzip(_))));
        let bin = encode(Path::new("g.gz"), "ok");
        let mut bad = bin.clone();
        bad[10] ^= 0xff;
        assert!(decode(bad).is_err());
        assert!(matches!(
            decode(vec![0xff, 0xfe, 0x00]),
            Err(DecodeError::NotText)
        ));
    }
}
