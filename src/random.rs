//! Seeded randomness shared by every stage.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// A standard normal draw (Box–Muller), the one every seeded stream in the crate uses except
/// the per-value sensor noise ([`fast_normal`]).
pub fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A standard normal draw by the Ziggurat method (`rand_distr`), several times cheaper than
/// [`normal`]: for streams drawn per pixel and frame (sensor noise), where Box–Muller's
/// `ln`/`cos` were most of a rendered clip's time.
pub fn fast_normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(rand_distr::StandardNormal)
}

/// How the per-value sensor noise draws its standard normals (`[video.noise] generator`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Generator {
    /// [`QuantileNormal`]: the inverse normal CDF at 4096 equal-probability steps, exact tails;
    /// 4–5× as fast as the Ziggurat.
    #[default]
    Table,
    /// [`fast_normal`], the Ziggurat (`rand_distr`): the noise of videos made before the table.
    Ziggurat,
}

/// Standard normal draws in bulk, for the per-value sensor noise: 32 random bits a draw. The
/// top 12 pick one of 4096 steps of equal probability, the inverse normal CDF at its edges
/// (`QuantileNormal::edges`, Φ⁻¹(i / 4096) to 1e-15, Newton on `libm::erfc`), and the other 20
/// place the draw linearly inside it. A draw in the outermost step each side (beyond
/// ±3.487σ, 1 in 2048 draws) comes from the exact normal tail instead (Marsaglia's method), so
/// the tails stay exact. In between, the distribution function is within 2e-5 of Φ (a test
/// measures it).
pub struct QuantileNormal {
    q: Box<[f64; QuantileNormal::STEPS + 1]>,
}

impl QuantileNormal {
    pub const STEPS: usize = 4096;

    /// The table, built once per process (about a millisecond).
    pub fn get() -> &'static QuantileNormal {
        static TABLE: std::sync::OnceLock<QuantileNormal> = std::sync::OnceLock::new();
        TABLE.get_or_init(|| {
            let n = Self::STEPS;
            let mut q = Box::new([0.0; Self::STEPS + 1]);
            (q[0], q[n]) = (f64::NEG_INFINITY, f64::INFINITY);
            let mut z = 0.0;
            for i in n / 2 + 1..n {
                let p = i as f64 / n as f64;
                for _ in 0..8 {
                    let cdf = 0.5 * libm::erfc(-z / std::f64::consts::SQRT_2);
                    let pdf = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
                    z -= (cdf - p) / pdf;
                }
                (q[i], q[n - i]) = (z, -z);
            }
            QuantileNormal { q }
        })
    }

    /// Φ⁻¹(i / 4096) for i = 0 … 4096 (±∞ at the ends).
    pub fn edges(&self) -> &[f64] {
        &self.q[..]
    }

    /// The draw of 32 random bits `w` (None: it falls in an outermost step, drawn from the tail).
    #[inline]
    fn inner(&self, w: u32) -> Option<f64> {
        let i = (w >> 20) as usize;
        if i == 0 || i == Self::STEPS - 1 {
            return None;
        }
        let f = (w & 0xf_ffff) as f64 * (1.0 / (1u64 << 20) as f64);
        Some(self.q[i] + f * (self.q[i + 1] - self.q[i]))
    }

    /// Fill `out` with standard normal draws from `rng`: first one block of random bits, 32 a
    /// draw, then the draws (those in an outermost step take their tail draws from `rng` after
    /// the block).
    pub fn fill(&self, rng: &mut ChaCha8Rng, out: &mut [f64]) {
        with_bits(rng, out.len(), |bits, rng| {
            let edge = self.q[Self::STEPS - 1];
            let draw = |w: u32, rng: &mut ChaCha8Rng| match self.inner(w) {
                Some(z) => z,
                None if w >> 20 == 0 => -tail(rng, edge),
                None => tail(rng, edge),
            };
            let mut done = 0;
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2 (checked above).
                done = unsafe { self.fill_avx2(rng, bits, out) };
            }
            let (out, bits) = (&mut out[done..], &bits[done / 2..]);
            let mut pairs = out.chunks_exact_mut(2);
            for (pair, &b) in (&mut pairs).zip(bits.iter()) {
                pair[0] = draw(b as u32, rng);
                pair[1] = draw((b >> 32) as u32, rng);
            }
            if let (Some(v), Some(&b)) = (pairs.into_remainder().first_mut(), bits.last()) {
                *v = draw(b as u32, rng);
            }
        });
    }
}

#[cfg(target_arch = "x86_64")]
impl QuantileNormal {
    /// [`QuantileNormal::fill`]'s draws four at a time from `bits` (two words each), the same
    /// operations in the same order, the tail draws taken from `rng` lane by lane in order;
    /// returns how many it did (a multiple of four).
    #[target_feature(enable = "avx2")]
    fn fill_avx2(&self, rng: &mut ChaCha8Rng, bits: &[u64], out: &mut [f64]) -> usize {
        use std::arch::x86_64::*;
        let quads = (out.len() / 4).min(bits.len() / 2);
        for q in 0..quads {
            let z = self.quad_avx2(rng, [bits[2 * q], bits[2 * q + 1]]);
            // SAFETY: 4q + 4 ≤ out.len().
            unsafe { _mm256_storeu_pd(out.as_mut_ptr().add(4 * q), z) };
        }
        quads * 4
    }

    /// The four draws of two words of random bits (low half first), tail draws from `rng` in
    /// lane order: [`QuantileNormal::fill`]'s values four at a time.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn quad_avx2(&self, rng: &mut ChaCha8Rng, bits: [u64; 2]) -> std::arch::x86_64::__m256d {
        use std::arch::x86_64::*;
        // SAFETY: `bits` is 16 bytes; `i` four u32s.
        let w = unsafe { _mm_loadu_si128(bits.as_ptr().cast()) };
        let mut i = [0u32; 4];
        unsafe { _mm_storeu_si128(i.as_mut_ptr().cast(), _mm_srli_epi32::<20>(w)) };
        let f = _mm256_mul_pd(
            _mm256_cvtepi32_pd(_mm_and_si128(w, _mm_set1_epi32(0xf_ffff))),
            _mm256_set1_pd(1.0 / (1u64 << 20) as f64),
        );
        let i = i.map(|v| v as usize & (Self::STEPS - 1));
        let lo = _mm256_set_pd(self.q[i[3]], self.q[i[2]], self.q[i[1]], self.q[i[0]]);
        let hi = _mm256_set_pd(
            self.q[i[3] + 1],
            self.q[i[2] + 1],
            self.q[i[1] + 1],
            self.q[i[0] + 1],
        );
        let z = _mm256_add_pd(lo, _mm256_mul_pd(f, _mm256_sub_pd(hi, lo)));
        if i.iter().all(|&v| v != 0 && v != Self::STEPS - 1) {
            return z;
        }
        let mut zs = [0f64; 4];
        // SAFETY: four f64s.
        unsafe { _mm256_storeu_pd(zs.as_mut_ptr(), z) };
        let edge = self.q[Self::STEPS - 1];
        for (zl, &il) in zs.iter_mut().zip(&i) {
            if il == 0 {
                *zl = -tail(rng, edge);
            } else if il == Self::STEPS - 1 {
                *zl = tail(rng, edge);
            }
        }
        // SAFETY: four f64s.
        unsafe { _mm256_loadu_pd(zs.as_ptr()) }
    }
}

thread_local! {
    /// A thread's random bits for [`QuantileNormal::fill`], reused.
    static BITS: std::cell::RefCell<Vec<u64>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// One block of random bits from `rng` for `draws` draws of [`QuantileNormal`] (32 bits a
/// draw), handed to `f` with the generator (for the tail draws, which come after the block).
fn with_bits<T>(
    rng: &mut ChaCha8Rng,
    draws: usize,
    f: impl FnOnce(&[u64], &mut ChaCha8Rng) -> T,
) -> T {
    let mut bits = BITS.take();
    bits.clear();
    bits.resize(draws.div_ceil(2), 0);
    rng.fill(&mut bits[..]);
    let out = f(&bits, rng);
    BITS.set(bits);
    out
}

/// A standard normal draw beyond `a` > 0 (Marsaglia 1964): x = −ln(u₁)/a, y = −ln(u₂) until
/// 2y > x², then a + x.
fn tail(rng: &mut ChaCha8Rng, a: f64) -> f64 {
    loop {
        let x = -(1.0 - rng.random::<f64>()).ln() / a;
        let y = -(1.0 - rng.random::<f64>()).ln();
        if 2.0 * y > x * x {
            return a + x;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn the_table_is_the_inverse_normal_cdf() {
        let t = QuantileNormal::get();
        let q = t.edges();
        let cdf = |z: f64| 0.5 * libm::erfc(-z / std::f64::consts::SQRT_2);
        for i in 1..QuantileNormal::STEPS {
            let p = i as f64 / QuantileNormal::STEPS as f64;
            assert!((cdf(q[i]) - p).abs() < 1e-15, "step {i}");
        }
        assert!((q[QuantileNormal::STEPS - 1] - 3.487_104_104_114_431).abs() < 1e-12);
        // Inside each step the draw is uniform in z: its distribution function is linear there,
        // against Φ's curve. The worst gap over every step, sampled at 64 points a step.
        let mut worst: f64 = 0.0;
        for i in 1..QuantileNormal::STEPS - 1 {
            for k in 1..64 {
                let f = k as f64 / 64.0;
                let z = q[i] + f * (q[i + 1] - q[i]);
                let ours = (i as f64 + f) / QuantileNormal::STEPS as f64;
                worst = worst.max((ours - cdf(z)).abs());
            }
        }
        assert!(worst < 2e-5, "worst distribution-function gap {worst:e}");
    }

    #[test]
    fn four_at_a_time_is_the_scalar_draw_bit_for_bit() {
        let t = QuantileNormal::get();
        let mut z = vec![0.0; 100_003];
        t.fill(&mut ChaCha8Rng::seed_from_u64(3), &mut z);
        // The same stream drawn one word at a time.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut bits = vec![0u64; z.len().div_ceil(2)];
        rng.fill(&mut bits[..]);
        let edge = t.q[QuantileNormal::STEPS - 1];
        let words = bits.iter().flat_map(|&b| [b as u32, (b >> 32) as u32]);
        let mut tails = 0;
        for (k, (w, &got)) in words.zip(&z).enumerate() {
            let want = t.inner(w).unwrap_or_else(|| {
                tails += 1;
                if w >> 20 == 0 {
                    -tail(&mut rng, edge)
                } else {
                    tail(&mut rng, edge)
                }
            });
            assert_eq!(got.to_bits(), want.to_bits(), "draw {k}");
        }
        assert!(tails > 20, "{tails} tail draws");
    }

    #[test]
    fn draws_have_the_normal_moments_and_tails() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut z = vec![0.0; 2_000_001];
        QuantileNormal::get().fill(&mut rng, &mut z);
        let n = z.len() as f64;
        let mean = z.iter().sum::<f64>() / n;
        let var = z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        let kurt = z.iter().map(|v| (v - mean).powi(4)).sum::<f64>() / n / (var * var);
        assert!(mean.abs() < 0.003, "mean {mean}");
        assert!((var - 1.0).abs() < 0.005, "variance {var}");
        assert!((kurt - 3.0).abs() < 0.05, "kurtosis {kurt}");
        // P(|Z| > 4) = 6.33e-5: the exact tails, 127 expected here.
        let beyond4 = z.iter().filter(|v| v.abs() > 4.0).count();
        assert!((85..175).contains(&beyond4), "{beyond4} beyond 4σ");
        assert!(z.iter().all(|v| v.is_finite()));
        // The same seed, the same draws.
        let mut again = vec![0.0; 1001];
        QuantileNormal::get().fill(&mut ChaCha8Rng::seed_from_u64(7), &mut again);
        assert_eq!(again[..], z[..1001]);
    }
}
