//! The shared token: where it comes from (`--token-file PATH`, else `FOUNDOBJ_TOKEN`), what a
//! usable one looks like, and the constant-time comparison the server makes.

use std::path::Path;
use std::sync::Arc;

use subtle::ConstantTimeEq;

use crate::error::{Result, SecurityError};

/// The environment variable a token is read from when no `--token-file` is given.
pub const TOKEN_ENV: &str = "FOUNDOBJ_TOKEN";

/// Shortest token accepted, bytes (`openssl rand -hex 32` makes 64).
pub const MIN_TOKEN_LEN: usize = 16;

/// A shared secret. `Debug` does not show it.
#[derive(Clone, PartialEq, Eq)]
pub struct Token(Arc<str>);

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Token(<{} bytes>)", self.0.len())
    }
}

impl Token {
    /// A token from `text` (surrounding whitespace removed), which came from `origin` (for
    /// errors). It must be at least [`MIN_TOKEN_LEN`] bytes of visible ASCII, so that it fits
    /// an HTTP/2 header unchanged.
    pub fn parse(text: &str, origin: &str) -> Result<Self> {
        let bad = |problem: String| SecurityError::Token {
            origin: origin.to_string(),
            problem,
        };
        let text = text.trim();
        if text.len() < MIN_TOKEN_LEN {
            return Err(bad(format!(
                "{} bytes, at least {MIN_TOKEN_LEN} needed (make one with `openssl rand -hex 32`)",
                text.len()
            )));
        }
        if let Some(i) = text.bytes().position(|b| !b.is_ascii_graphic()) {
            return Err(bad(format!(
                "byte {i} is not visible ASCII (letters, digits, punctuation; no spaces)"
            )));
        }
        Ok(Token(text.into()))
    }

    /// The token in file `path` (one line). Warns when others than the owner may read it.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| SecurityError::io(path, e))?;
        {
            use std::os::unix::fs::PermissionsExt;
            if let Ok(meta) = std::fs::metadata(path)
                && meta.permissions().mode() & 0o077 != 0
            {
                tracing::warn!(
                    path = %path.display(),
                    mode = format!("{:o}", meta.permissions().mode() & 0o777),
                    "the token file is readable by others than its owner (chmod 600 it)"
                );
            }
        }
        Token::parse(&text, &format!("--token-file {}", path.display()))
    }

    /// The token in `FOUNDOBJ_TOKEN`, if it is set.
    pub fn from_env() -> Result<Option<Self>> {
        match std::env::var(TOKEN_ENV) {
            Ok(text) => Token::parse(&text, TOKEN_ENV).map(Some),
            Err(std::env::VarError::NotPresent) => Ok(None),
            Err(std::env::VarError::NotUnicode(_)) => Err(SecurityError::Token {
                origin: TOKEN_ENV.into(),
                problem: "not valid UTF-8".into(),
            }),
        }
    }

    /// The configured token: `file` when given, else `FOUNDOBJ_TOKEN`, else none.
    pub fn resolve(file: Option<&Path>) -> Result<Option<Self>> {
        match file {
            Some(path) => Token::from_file(path).map(Some),
            None => Token::from_env(),
        }
    }

    /// Whether `presented` is this token, in time that depends only on the lengths.
    pub fn matches(&self, presented: &[u8]) -> bool {
        self.0.as_bytes().ct_eq(presented).into()
    }

    /// The token's text, for building the `authorization` header.
    pub(crate) fn as_str(&self) -> &str {
        &self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_trims_and_checks() {
        let t = Token::parse("  0123456789abcdef\n", "test").unwrap();
        assert!(t.matches(b"0123456789abcdef"));
        assert!(!t.matches(b"0123456789abcdeF"));
        assert!(!t.matches(b"0123456789abcde"));
        assert!(!t.matches(b""));
        let short = Token::parse("short", "test").unwrap_err().to_string();
        assert!(short.contains("at least 16"), "{short}");
        let spaced = Token::parse("0123456789 abcdef", "test")
            .unwrap_err()
            .to_string();
        assert!(spaced.contains("byte 10"), "{spaced}");
    }

    #[test]
    fn debug_hides_the_secret() {
        let t = Token::parse("0123456789abcdef", "test").unwrap();
        assert_eq!(format!("{t:?}"), "Token(<16 bytes>)");
    }

    #[test]
    fn file_token_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("token");
        std::fs::write(&path, "fedcba9876543210fedcba\n").unwrap();
        let t = Token::resolve(Some(&path)).unwrap().unwrap();
        assert!(t.matches(b"fedcba9876543210fedcba"));
        let missing = Token::from_file(&dir.path().join("nope")).unwrap_err();
        assert!(matches!(missing, SecurityError::Io { .. }), "{missing}");
        std::fs::write(&path, "tiny").unwrap();
        let e = Token::from_file(&path).unwrap_err().to_string();
        assert!(e.contains("--token-file") && e.contains("4 bytes"), "{e}");
    }
}
