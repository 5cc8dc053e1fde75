//! Text files of aware (launch files, task files): read as bytes and checked for UTF-8 here,
//! so that a bad byte is an error naming its file and line instead of "stream did not contain
//! valid UTF-8".

use std::path::{Path, PathBuf};

/// A text file that cannot be read, or is not UTF-8 (with its line).
#[derive(Debug, thiserror::Error)]
pub enum TextError {
    #[error("cannot read {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}:{line}: not valid UTF-8 (at byte {column} of the line)", path.display())]
    NotUtf8 {
        path: PathBuf,
        line: usize,
        column: usize,
    },
}

/// The text of `bytes`, or where its first invalid byte is: (1-based line, 1-based byte of
/// that line).
pub fn utf8(bytes: &[u8]) -> Result<&str, (usize, usize)> {
    std::str::from_utf8(bytes).map_err(|e| {
        let good = &bytes[..e.valid_up_to()];
        let line_start = good.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        let line = good.iter().filter(|&&b| b == b'\n').count() + 1;
        (line, e.valid_up_to() - line_start + 1)
    })
}

/// Reads the text file at `path`.
pub fn read_text(path: &Path) -> Result<String, TextError> {
    let bytes = std::fs::read(path).map_err(|source| TextError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    String::from_utf8(bytes).map_err(|e| {
        let (line, column) = utf8(e.as_bytes()).err().unwrap_or((1, 1));
        TextError::NotUtf8 {
            path: path.to_path_buf(),
            line,
            column,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_bad_byte_is_named_by_line_and_byte() {
        assert_eq!(utf8(b"a\nb"), Ok("a\nb"));
        assert_eq!(utf8(b"\xff"), Err((1, 1)));
        assert_eq!(utf8(b"ab\ncd\nef\xc3"), Err((3, 3)));
        let dir = std::env::temp_dir().join(format!("aware-text-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("t.toml");
        std::fs::write(&f, b"x = 1\ny = \"\xfe\"\n").unwrap();
        let e = read_text(&f).unwrap_err().to_string();
        assert!(
            e.ends_with("t.toml:2: not valid UTF-8 (at byte 6 of the line)"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
