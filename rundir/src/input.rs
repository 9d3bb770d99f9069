//! Files a user names (a scenario, a graph file), read bounded: the one rule
//! every reader of user input goes through, below the formats that parse them.

use std::fs::File;
use std::path::Path;

/// Reads a file a user names (a scenario, a graph file) as text, refusing what
/// is not a regular file (a device such as `/dev/zero` is never read) or is
/// larger than `max` bytes.
pub fn read_bounded(path: &Path, max: u64) -> std::io::Result<String> {
    use std::io::{Error, Read};
    if !std::fs::metadata(path)?.is_file() {
        return Err(Error::other("not a regular file"));
    }
    let mut text = String::new();
    File::open(path)?.take(max + 1).read_to_string(&mut text)?;
    if text.len() as u64 > max {
        return Err(Error::other(format!("larger than {max} bytes")));
    }
    Ok(text)
}

/// The most bytes read from a scenario or from a scenario's graph file (a
/// graph of the runtime's 1,024 agents of degree 32 takes a fraction of it).
pub const MAX_INPUT_FILE: u64 = 16 << 20;
