//! Errors of loading and looking up plugins. Every message names the file.

use std::path::PathBuf;
use thiserror::Error;

/// Why a plugin could not be loaded or an env not be found.
#[derive(Debug, Error)]
pub enum HostError {
    /// `dlopen` refused the file (missing, not a shared library, wrong architecture, ...).
    #[error("plugin {}: not a loadable shared library: {source}", path.display())]
    NotALibrary {
        path: PathBuf,
        #[source]
        source: libloading::Error,
    },
    /// The library does not export `maple_env_entry`.
    #[error("plugin {}: no entry symbol `{symbol}` (is it a maple env plugin?)", path.display())]
    NoEntrySymbol { path: PathBuf, symbol: &'static str },
    /// The plugin speaks another major version of the ABI.
    #[error("plugin {}: ABI major version {found}, this maple speaks {expected}", path.display())]
    AbiMajor {
        path: PathBuf,
        found: u32,
        expected: u32,
    },
    /// Any other problem with the table or an env declaration.
    #[error("plugin {}: {problem}", path.display())]
    Invalid { path: PathBuf, problem: String },
    /// Two plugins (or one plugin twice) declare the same env id.
    #[error("env id `{id}` is declared twice: by plugin {} and by plugin {}", first.display(), second.display())]
    DuplicateId {
        id: String,
        first: PathBuf,
        second: PathBuf,
    },
    /// A directory of the search path could not be read.
    #[error("plugin directory {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// No loaded plugin declares this id.
    #[error("unknown env `{id}` (known: {known})")]
    UnknownEnv { id: String, known: String },
    /// A spec override contradicts what the plugin declares.
    #[error("env `{id}`: spec override refused: {problem}")]
    SpecOverride { id: String, problem: String },
    /// The options do not fit what the env declares (ABI 1.1 options format).
    #[error("env `{id}`: options refused: {problem}")]
    Options { id: String, problem: String },
    /// The options string contains a NUL byte.
    #[error("env `{id}`: options contain a NUL byte")]
    OptionsNul { id: String },
}
