//! What every file the runtime loads goes through: a size limit before anything is read
//! whole, JSON decoding that names the field it failed at, and [`Invalid`], the one shape of
//! a validator's finding (a field path and what is wrong with it). Files come from careless
//! scripts and hostile peers alike; code past a format's validator never panics on data.

use crate::model::encoding::{DecodeError, decode};
use crate::model::limits::MAX_INPUT_BYTES;
use std::fmt::Write as _;
use std::io::Read;
use std::path::{Path, PathBuf};

/// A field of a loaded file that is out of range or inconsistent: `field` is its path
/// (`states[12].actions[3]`), `problem` what is wrong
/// (`action 999 out of range (graph has 40 actions)`).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {problem}")]
pub struct Invalid {
    pub field: String,
    pub problem: String,
}

impl Invalid {
    pub fn new(field: impl Into<String>, problem: impl Into<String>) -> Invalid {
        Invalid {
            field: field.into(),
            problem: problem.into(),
        }
    }
}

/// A file's error with the file's path in front: `graph.json: states[3].id: ...`.
#[derive(Debug, thiserror::Error)]
#[error("{}: {error}", path.display())]
pub struct FileError<E: std::fmt::Display + std::fmt::Debug> {
    pub path: PathBuf,
    pub error: E,
}

/// Why a file could not be read: unreadable, too large, not text, or corrupt gzip (the
/// decoding's reasons; one type for both).
pub type ReadError = DecodeError;

/// A whole input file as text, refusing files over [`MAX_INPUT_BYTES`] (and endless ones
/// such as `/dev/zero`) before they exhaust memory; gzip-compressed files
/// ([`encoding`](crate::model::encoding)) are decompressed under the same limit.
pub fn read_text(path: &Path) -> Result<String, ReadError> {
    let file = std::fs::File::open(path)?;
    // A regular file says its size: one past the limit is refused before a byte is read.
    if file
        .metadata()
        .is_ok_and(|m| m.is_file() && m.len() > MAX_INPUT_BYTES)
    {
        return Err(ReadError::TooLarge);
    }
    read_limited(file)
}

/// [`read_text`] of an open file, from where it is.
pub fn read_limited(file: impl Read) -> Result<String, ReadError> {
    let mut bytes = Vec::new();
    file.take(MAX_INPUT_BYTES + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > MAX_INPUT_BYTES {
        return Err(ReadError::TooLarge);
    }
    decode(bytes)
}

/// Decodes JSON into `T`, naming the field where decoding stopped (`states[3].id`, or
/// `(top level)` when the document itself is wrong).
pub fn json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, Invalid> {
    let mut de = serde_json::Deserializer::from_str(text);
    let v = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let field = path_string(e.path());
        Invalid::new(field, e.into_inner().to_string())
    })?;
    de.end()
        .map_err(|e| Invalid::new("(top level)", e.to_string()))?;
    Ok(v)
}

fn path_string(p: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut out = String::new();
    for seg in p.iter() {
        match seg {
            Segment::Seq { index } => {
                let _ = write!(out, "[{index}]");
            }
            Segment::Map { key } | Segment::Enum { variant: key } => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(key);
            }
            Segment::Unknown => out.push_str(".?"),
        }
    }
    if out.is_empty() {
        "(top level)".into()
    } else {
        out
    }
}

/// Checks for one loaded file: each returns an [`Invalid`] naming `field`.
pub(crate) fn index(
    field: impl FnOnce() -> String,
    i: usize,
    n: usize,
    what: &str,
) -> Result<(), Invalid> {
    if i < n {
        Ok(())
    } else {
        Err(Invalid::new(
            field(),
            format!("{what} {i} out of range (there are {n} {what}s)"),
        ))
    }
}

/// A probability: finite and in [0, 1].
pub(crate) fn probability(field: impl FnOnce() -> String, p: f64) -> Result<(), Invalid> {
    if (0.0..=1.0).contains(&p) {
        Ok(())
    } else {
        Err(Invalid::new(
            field(),
            format!("{p} is not a probability in [0, 1]"),
        ))
    }
}

/// A finite number of magnitude at most `max`.
pub(crate) fn finite(field: impl FnOnce() -> String, x: f64, max: f64) -> Result<(), Invalid> {
    if x.is_finite() && x.abs() <= max {
        Ok(())
    } else {
        Err(Invalid::new(
            field(),
            format!("{x} is not a finite number of magnitude at most {max:e}"),
        ))
    }
}

/// The `format` and `version` every dsm file starts with, read before the rest so that a
/// file of another format or version gets a message saying what to do. `None` when the
/// text is not a JSON object: the full decoder then names the problem.
pub(crate) fn header(text: &str) -> Option<(Option<String>, u64)> {
    #[derive(serde::Deserialize)]
    struct Probe {
        #[serde(default)]
        format: Option<serde_json::Value>,
        #[serde(default)]
        version: Option<serde_json::Value>,
    }
    let p: Probe = serde_json::from_str(text).ok()?;
    let format = p
        .format
        .as_ref()
        .and_then(|f| f.as_str())
        .map(str::to_string);
    Some((
        format,
        p.version.as_ref().and_then(|x| x.as_u64()).unwrap_or(0),
    ))
}
