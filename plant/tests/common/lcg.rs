//! A reproducible source of uniform numbers for tests, without a crate: Knuth's MMIX linear
//! congruential generator. Shared by this crate's tests and the controllers' (`#[path]`).

/// Knuth's MMIX LCG from the state it holds (the seed, then the last state).
pub struct Lcg(pub u64);

impl Lcg {
    /// The next number, uniform in [0, 1): the top 53 bits of the next state.
    pub fn next_f64(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}
