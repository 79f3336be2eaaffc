//! A small deterministic generator for the detection tests (no test dependency on `rand`):
//! the 64-bit linear congruential generator with Knuth's MMIX constants.

/// The generator's state; [`Lcg::next_u64`] advances it.
pub(crate) struct Lcg(pub u64);

impl Lcg {
    /// The next state (its high bits are the best ones).
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0
    }

    /// Uniform in [0, 1), from the state's top 53 bits.
    pub fn next(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}
