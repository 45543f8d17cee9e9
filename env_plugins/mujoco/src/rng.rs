//! The reset-noise PRNG: SplitMix64, shared by every plugin through the ABI crate
//! (see `maple_env_abi::rng` for why a plugin has its own PRNG).

pub(crate) use maple_env_abi::SplitMix64;
