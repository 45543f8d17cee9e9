//! The reset-noise PRNG: SplitMix64, shared by every plugin through the ABI crate.

pub use maple_env_abi::SplitMix64;
