//! The readers of `maple`'s untrusted input as a library, for the fuzz
//! targets only (fuzz/, docs/RELIABILITY.md "Fuzzing"): without the feature
//! `fuzzing` this crate is empty and the binary (`src/main.rs`) is all there
//! is. The modules are the binary's own files, compiled a second time here;
//! nothing else of the binary is reachable.
#![cfg(feature = "fuzzing")]

pub mod config;
// What `config` names; only some of it is used here.
#[allow(dead_code)]
mod distributed;
#[allow(dead_code)]
mod limits;
#[allow(dead_code)]
mod optimizers;

/// What the single-process `distributed::Cluster::serve` names; no rank is
/// ever served here.
mod plugins {
    #[allow(dead_code)]
    pub struct PluginArgs;
}
