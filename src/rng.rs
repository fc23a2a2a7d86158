//! A small, explicit, platform-independent random number generator.
//!
//! Determinism is a promise of the project (same config + seed → bit-identical
//! trajectories), so every random draw goes through this generator, whose output
//! depends only on its seed: xoshiro256** seeded by SplitMix64.

/// xoshiro256** pseudo-random generator (Blackman & Vigna), seeded with SplitMix64.
#[derive(Clone, Debug)]
pub struct Rng {
    s: [u64; 4],
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator whose whole stream is determined by `seed`.
    pub fn new(seed: u64) -> Self {
        let mut sm = seed;
        let s = [splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm)];
        Rng { s }
    }

    /// An independent stream derived from `seed` and a stream label, so that
    /// e.g. the disturbance of agent 3 does not shift when sensing noise is enabled.
    pub fn derive(seed: u64, stream: u64) -> Self {
        let mut sm = seed ^ stream.wrapping_mul(0xD605_BBB5_8C8A_BA75);
        let mixed = splitmix64(&mut sm);
        Rng::new(mixed ^ stream)
    }

    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal draw (Box–Muller; one value per call, the pair's twin discarded
    /// so that the stream position depends only on the number of calls).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    /// Uniform draw inside the ball of radius `radius` in `dim` dimensions.
    pub fn in_ball(&mut self, dim: usize, radius: f64, out: &mut [f64]) {
        debug_assert!(out.len() >= dim);
        let mut norm2 = 0.0;
        for v in out.iter_mut().take(dim) {
            *v = self.normal();
            norm2 += *v * *v;
        }
        let norm = norm2.sqrt().max(1e-300);
        let scale = radius * self.uniform().powf(1.0 / dim as f64) / norm;
        for v in out.iter_mut().take(dim) {
            *v *= scale;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream() {
        let mut a = Rng::new(42);
        let mut b = Rng::new(42);
        for _ in 0..100 {
            assert_eq!(a.next_u64(), b.next_u64());
        }
        let mut c = Rng::new(43);
        assert_ne!(Rng::new(42).next_u64(), c.next_u64());
    }

    #[test]
    fn uniform_in_unit_interval_and_ball_bounded() {
        let mut r = Rng::new(7);
        let mut p = [0.0; 6];
        for _ in 0..10_000 {
            let u = r.uniform();
            assert!((0.0..1.0).contains(&u));
            r.in_ball(6, 0.3, &mut p);
            let n: f64 = p.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!(n <= 0.3 + 1e-12);
        }
    }
}
