//! weldsight's inspection station: captures come in (HTTP uploads, watched
//! directories), each runs through its source's typed pipeline (`infer`),
//! its result is stored once (SQLite or PostgreSQL) and folded into its
//! part's verdict (the LPG paper's rules), and published over MQTT. This
//! is the only crate with a database, a network listener or an async runtime.

pub mod config;
pub mod engine;
pub mod http;
pub mod id;
pub mod load;
pub mod metrics;
pub mod mqtt;
pub mod parts;
mod pipeline;
pub mod service;
pub mod store;
pub mod streams;
pub mod watch;

use std::path::PathBuf;

/// Errors of the station.
#[derive(Debug, thiserror::Error)]
pub enum StationError {
    /// A configuration file or value that cannot be used.
    #[error("{}{}{message}", file.display(), if key.is_empty() { String::from(": ") } else { format!(": `{key}`: ") })]
    Config {
        /// The configuration file.
        file: PathBuf,
        /// The key at fault (empty when the file as a whole is).
        key: String,
        /// What is wrong and what was expected.
        message: String,
    },
    /// The results store failed.
    #[error("results store ({what}): {message}")]
    Store {
        /// The operation.
        what: String,
        /// The database's message.
        message: String,
    },
    /// A pipeline could not be set up for a source.
    #[error("source `{source_name}`: {message}")]
    Pipeline {
        /// The source.
        source_name: String,
        /// Why.
        message: String,
    },
    /// A file or directory operation failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

/// Result type of this crate.
pub type Result<T> = std::result::Result<T, StationError>;
