//! Seeded randomness shared by every stage.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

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
