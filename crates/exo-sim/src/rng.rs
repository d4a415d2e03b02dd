//! The simulator's own random numbers: xoshiro256++ (Blackman and Vigna, "Scrambled linear
//! pseudorandom number generators", ACM TOMS 47(4), 2021) seeded through splitmix64, with
//! standard normals by the Marsaglia polar method. Small, fast and fully specified here, so a
//! seed gives the same run on every platform and every version of the dependencies.
//!
//! Every noise source of a run gets its own stream, derived from the run's seed and a fixed
//! stream number ([`Rng::stream`]), so adding a fault or a sensor does not shift the noise of the
//! others.

/// One step of splitmix64 (Steele, Lea and Flood 2014), used to expand seeds.
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// xoshiro256++ with a cached second normal deviate.
#[derive(Debug, Clone, PartialEq)]
pub struct Rng {
    s: [u64; 4],
    spare: Option<f64>,
}

impl Rng {
    /// A generator whose state is four splitmix64 outputs of `seed`.
    pub fn new(seed: u64) -> Self {
        let mut sm = seed;
        let s = [splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm)];
        Self { s, spare: None }
    }

    /// The independent stream number `stream` of a run with seed `seed`.
    pub fn stream(seed: u64, stream: u64) -> Self {
        let mut sm = seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
        let mixed = splitmix64(&mut sm);
        Self::new(mixed)
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1), 53 bits.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    #[inline]
    pub fn uniform_in(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// A standard normal deviate (Marsaglia polar method; every second call is free).
    #[inline]
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        loop {
            let u = 2.0 * self.uniform() - 1.0;
            let v = 2.0 * self.uniform() - 1.0;
            let s = u * u + v * v;
            if s > 0.0 && s < 1.0 {
                let m = (-2.0 * s.ln() / s).sqrt();
                self.spare = Some(v * m);
                return u * m;
            }
        }
    }
}

/// An Ornstein-Uhlenbeck process (exact discretisation): zero-mean, stationary standard
/// deviation `sigma`, correlation time `tau`. Models slow sensor drift and physiological
/// fluctuation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrnsteinUhlenbeck {
    /// Current value.
    pub value: f64,
    decay: f64,
    kick: f64,
}

impl OrnsteinUhlenbeck {
    /// A process sampled every `dt` s, started from its stationary distribution.
    pub fn new(sigma: f64, tau: f64, dt: f64, rng: &mut Rng) -> Self {
        let decay = if tau > 0.0 { (-dt / tau).exp() } else { 0.0 };
        let kick = sigma * (1.0 - decay * decay).max(0.0).sqrt();
        Self { value: sigma * rng.normal(), decay, kick }
    }

    /// Advances one sample and returns the new value.
    #[inline]
    pub fn step(&mut self, rng: &mut Rng) -> f64 {
        self.value = self.decay * self.value + self.kick * rng.normal();
        self.value
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xoshiro_matches_the_reference_sequence() {
        // Reference: the C implementation at prng.di.unimi.it seeded with s = {1, 2, 3, 4}.
        let mut r = Rng { s: [1, 2, 3, 4], spare: None };
        let got: Vec<u64> = (0..4).map(|_| r.next_u64()).collect();
        assert_eq!(got, vec![41943041, 58720359, 3588806011781223, 3591011842654386]);
    }

    #[test]
    fn splitmix_matches_the_reference() {
        // Reference values of splitmix64 from seed 0 (Vigna's splitmix64.c).
        let mut s = 0u64;
        assert_eq!(splitmix64(&mut s), 0xE220_A839_7B1D_CDAF);
        assert_eq!(splitmix64(&mut s), 0x6E78_9E6A_A1B9_65F4);
    }

    #[test]
    fn normals_have_unit_variance() {
        let mut r = Rng::new(7);
        let n = 200_000;
        let (mut m, mut v) = (0.0, 0.0);
        for _ in 0..n {
            let z = r.normal();
            m += z;
            v += z * z;
        }
        let mean = m / n as f64;
        let var = v / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.01, "{var}");
    }

    #[test]
    fn streams_differ_and_repeat() {
        let a: Vec<u64> = (0..3).map({ let mut r = Rng::stream(5, 1); move |_| r.next_u64() }).collect();
        let b: Vec<u64> = (0..3).map({ let mut r = Rng::stream(5, 1); move |_| r.next_u64() }).collect();
        let c: Vec<u64> = (0..3).map({ let mut r = Rng::stream(5, 2); move |_| r.next_u64() }).collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }
}
