//! Seeds: every random choice flows from the run's seed.
//!
//! Child seeds are derived by label and index (per task, prototype, episode,
//! candidate), never by drawing from a shared stream, so results do not depend
//! on the order in which threads finish. The PRNG is ChaCha8 (`rand_chacha`),
//! portable across platforms and versions.

use rand::SeedableRng;

/// The portable PRNG used everywhere in maple.
pub type Rng = rand_chacha::ChaCha8Rng;

/// SplitMix64 finaliser (Steele, Lea & Flood 2014): a bijective mixer with
/// good avalanche. The plugins' SplitMix64 stream is `maple_env_abi::rng`: the
/// core does not depend on the plugin ABI, and plugins not on the core.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// FNV-1a 64 of `bytes`: stable across Rust versions and platforms (unlike
/// `Hash`); hashes seed labels here and artifact payloads in [`crate::artifact`].
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

/// The seed of child `index` under `label` of `parent`.
pub fn derive(parent: u64, label: &str, index: u64) -> u64 {
    mix(mix(parent ^ fnv1a(label.as_bytes())).wrapping_add(mix(index)))
}

/// A PRNG for child `index` under `label` of `parent`.
pub fn rng(parent: u64, label: &str, index: u64) -> Rng {
    Rng::seed_from_u64(derive(parent, label, index))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn children_differ_by_label_and_index() {
        let a = derive(7, "task", 0);
        assert_ne!(a, derive(7, "task", 1));
        assert_ne!(a, derive(7, "episode", 0));
        assert_ne!(a, derive(8, "task", 0));
        assert_eq!(a, derive(7, "task", 0));
    }

    #[test]
    fn fnv1a_matches_the_reference() {
        // FNV-1a 64 test vectors (Fowler, Noll, Vo).
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
    }
}
