//! Reading a run's `config.toml`, for every process: the file is either sectioned (any of
//! `dataset`, `[train]`, `[reward]` at top level — a run's config.toml or a `--config` file) or
//! the bare fields of one section (what `learner --config` and `reward-server --config` took
//! before there was one file). [`ConfigText`] parses it once; a process takes the part it
//! needs — the whole file (`foundobj_training::run_config`, which owns the type of the whole)
//! or one section (the reward server's `[reward]`). Errors name the file.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// The top-level keys of a sectioned file.
pub const SECTIONS: [&str; 3] = ["dataset", "train", "reward"];

/// Why a configuration file cannot be used. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not TOML, or not a configuration (an unknown key, a wrong type, …).
    #[error("{path}: invalid configuration: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong, and where.
        message: String,
    },
    /// The file parses but a value is out of range.
    #[error("{path}: {message}")]
    Value {
        /// The file.
        path: PathBuf,
        /// Which value, and why.
        message: String,
    },
}

/// A configuration file, read and parsed as TOML.
#[derive(Debug, Clone)]
pub struct ConfigText {
    /// Where it came from.
    pub path: PathBuf,
    text: String,
    table: toml::Table,
}

impl ConfigText {
    /// Reads and parses `path`.
    pub fn read(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, text)
    }

    /// Parses `text` (as if read from `path`).
    pub fn parse(path: &Path, text: String) -> Result<Self, ConfigError> {
        let table = toml::from_str(&text).map_err(|e| ConfigError::Invalid {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Ok(ConfigText {
            path: path.to_path_buf(),
            text,
            table,
        })
    }

    /// Whether the file is sectioned (or empty) rather than the bare fields of one section.
    pub fn is_sectioned(&self) -> bool {
        self.table.is_empty() || SECTIONS.iter().any(|k| self.table.contains_key(*k))
    }

    /// The whole file as `T`.
    pub fn whole<T: DeserializeOwned>(&self) -> Result<T, ConfigError> {
        toml::from_str(&self.text).map_err(|e| self.invalid(e))
    }

    /// Section `name` as `T`: the `[name]` table of a sectioned file (`None` when it has
    /// none), or, when `bare_is_this` says the bare fields are this section's, the whole
    /// unsectioned file.
    pub fn section<T: DeserializeOwned>(
        &self,
        name: &str,
        bare_is_this: bool,
    ) -> Result<Option<T>, ConfigError> {
        if !self.is_sectioned() {
            return if bare_is_this {
                self.whole().map(Some)
            } else {
                Ok(None)
            };
        }
        match self.table.get(name) {
            Some(v) => v.clone().try_into().map(Some).map_err(|e| self.invalid(e)),
            None => Ok(None),
        }
    }

    /// Whether section `name` sets `key` itself (for a bare file: whether the file does, when
    /// its fields are this section's).
    pub fn sets(&self, name: &str, key: &str, bare_is_this: bool) -> bool {
        if !self.is_sectioned() {
            return bare_is_this && self.table.contains_key(key);
        }
        self.table
            .get(name)
            .and_then(toml::Value::as_table)
            .is_some_and(|t| t.contains_key(key))
    }

    fn invalid(&self, e: impl std::fmt::Display) -> ConfigError {
        ConfigError::Invalid {
            path: self.path.clone(),
            message: e.to_string(),
        }
    }
}
