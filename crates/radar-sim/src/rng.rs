//! Deterministic random streams: every random decision draws from a stream keyed by the
//! master seed, a purpose tag and an index, so any scan or object can be generated on its
//! own (random access, parallel) and the whole dataset is reproducible bit for bit.

use rand_pcg::Pcg64Mcg;

/// Purpose tags of the random streams (distinct constants keep streams independent).
pub(crate) mod tag {
    pub const ROUTE: u64 = 0x524f_5554;
    pub const WORLD: u64 = 0x574f_524c;
    pub const TRAFFIC: u64 = 0x5452_4146;
    pub const TIMING: u64 = 0x5449_4d45;
    pub const ROW: u64 = 0x524f_5753;
    pub const NOISE_BANK: u64 = 0x4e4f_4953;
    pub const PROTRUSION: u64 = 0x5052_4f54;
}

/// SplitMix64 finaliser: a good 64-bit mixer.
pub(crate) fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The random stream for (`seed`, `tag`, `index`).
pub(crate) fn stream(seed: u64, tag: u64, index: u64) -> Pcg64Mcg {
    let a = mix(seed ^ mix(tag));
    let b = mix(a ^ mix(index.wrapping_add(0x1234_5678)));
    let hi = mix(b ^ 0x5555);
    Pcg64Mcg::new(((hi as u128) << 64) | (b as u128 | 1))
}
