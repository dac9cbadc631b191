//! The scene's `[video]` effects frame by frame: motion (a seeded random walk of the map),
//! intensity flicker and drift, locked auto-exposure, shot and read noise, quantisation. Each
//! runs only when its table is in the scene.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::physics::image::{Srgb8, linear_to_srgb};
use crate::random::{Generator, QuantileNormal, fast_normal};
use crate::scene::{Meter, VideoEffects};
use crate::simulate::normal;
use crate::video::synthesize::colour::Colour;
use crate::video::synthesize::face::FacePlan;
use crate::video::synthesize::sources::{Source, bilinear};

/// A frame-rendering plan: maps, per-frame scales, effects.
pub struct Plan<'a> {
    pub source: &'a Source,
    pub scale: &'a [f64],
    pub fps: f64,
    pub effects: &'a VideoEffects,
    pub seed: u64,
    pub offsets: Vec<(f64, f64)>,
    pub intensity: Vec<f64>,
    /// The exposure gain (1 without `[video.exposure]`).
    pub exposure_gain: f64,
    /// The face mesh render (`[render]`); None: the UV map is the frame.
    pub face: Option<FacePlan>,
    /// A photo-anchored video: the photo's pixels warped, the skin's colour pulsing (over
    /// `face`, which it replaces).
    pub anchor: Option<crate::video::synthesize::anchor::Anchor>,
}

/// A frame's centre-weighted luminance: Σ w·Y and Σ w over a side × side linear RGB frame,
/// w a Gaussian of σ = side / 3 about the centre (`Meter::Frame`): the corners count a tenth
/// of the centre, the edges' midpoints a third.
pub fn centre_weighted(rgb: &[f64], side: usize) -> (f64, f64) {
    let c = (side as f64 - 1.0) / 2.0;
    let inv = 1.0 / (2.0 * (side as f64 / 3.0).powi(2));
    let (mut yw, mut w) = (0.0, 0.0);
    for (k, p) in rgb.chunks_exact(3).enumerate() {
        let (x, y) = ((k % side) as f64 - c, (k / side) as f64 - c);
        let wk = (-(x * x + y * y) * inv).exp();
        yw += wk * (0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]);
        w += wk;
    }
    (yw, w)
}

impl<'a> Plan<'a> {
    pub fn new(
        source: &'a Source,
        scale: &'a [f64],
        fps: f64,
        effects: &'a VideoEffects,
        seed: u64,
    ) -> Self {
        let t_frames = scale.len();
        let offsets = match &effects.motion {
            Some(m) => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6d6f_7469_6f6e);
                let mut p = (0.0, 0.0);
                (0..t_frames)
                    .map(|_| {
                        let (a, b) = (normal(&mut rng), normal(&mut rng));
                        p.0 = (p.0 + m.step_px * a).clamp(-m.max_px, m.max_px);
                        p.1 = (p.1 + m.step_px * b).clamp(-m.max_px, m.max_px);
                        p
                    })
                    .collect()
            }
            None => Vec::new(),
        };
        let intensity = match &effects.intensity {
            Some(i) => (0..t_frames)
                .map(|k| {
                    let t = k as f64 / fps;
                    let frac = k as f64 / (t_frames.max(2) - 1) as f64;
                    1.0 + i.flicker * (std::f64::consts::TAU * i.flicker_hz * t).sin()
                        + i.drift * frac
                })
                .collect(),
            None => Vec::new(),
        };
        Self {
            source,
            scale,
            fps,
            effects,
            seed,
            offsets,
            intensity,
            exposure_gain: 1.0,
            face: None,
            anchor: None,
        }
    }

    /// The frames' side in pixels.
    pub fn side(&self) -> usize {
        if let Some(a) = &self.anchor {
            return a.side;
        }
        self.face.as_ref().map_or(self.source.size, |f| f.spec.size)
    }

    /// Set the exposure gain from the unmodulated frame 0 as `[video.exposure] meter` says (a
    /// no-op without `[video.exposure]`).
    pub fn expose<L: Colour + ?Sized>(&mut self, lookup: &L) {
        if self.anchor.is_some() {
            // The photo was exposed when it was taken.
            self.exposure_gain = 1.0;
            return;
        }
        if let Some(e) = &self.effects.exposure {
            let src = self.source;
            let luminance = |c: &[f64]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
            // The metered luminance's weighted sum and its weight.
            let (y, w) = match &self.face {
                Some(face) if e.meter == Meter::Frame => {
                    // The whole of frame 0 at the unmodulated blood, centre-weighted.
                    let f = face.frame(0, src, 1.0, lookup);
                    centre_weighted(&f.rgb, face.spec.size)
                }
                Some(face) => {
                    // The rendered, shaded face of frame 0 at the unmodulated blood.
                    let f = face.frame(0, src, 1.0, lookup);
                    (0..f.skin.len())
                        .filter(|&k| f.skin[k])
                        .fold((0.0, 0.0), |(y, n), k| {
                            (y + luminance(&f.rgb[k * 3..k * 3 + 3]), n + 1.0)
                        })
                }
                None => {
                    (0..src.fmel.len())
                        .filter(|&k| src.mask[k])
                        .fold((0.0, 0.0), |(y, n), k| {
                            (
                                y + luminance(&lookup.rgb(src.fmel[k], src.fblood[k])),
                                n + 1.0,
                            )
                        })
                }
            };
            let mean = if w > 0.0 { y / w } else { 0.0 };
            self.exposure_gain = if mean > 0.0 {
                (e.target / mean).min(e.max_gain)
            } else {
                e.max_gain
            };
        }
    }

    /// Frame `k` as encoded sRGB values in [0, 1], [side²·3], and its skin mask when the
    /// face is rendered on a mesh.
    pub fn frame<L: Colour + ?Sized>(&self, k: usize, lookup: &L) -> (Vec<f32>, Option<Vec<bool>>) {
        let (linear, mask) = match (&self.anchor, &self.face) {
            (Some(a), _) => {
                let f = a.frame(k, self.source, self.scale[k], lookup);
                (f.rgb, Some(f.skin))
            }
            (None, Some(face)) => {
                let f = face.frame(k, self.source, self.scale[k], lookup);
                (f.rgb, Some(f.skin))
            }
            (None, None) => (self.uv_frame(k, lookup), None),
        };
        (self.encode(k, linear), mask)
    }

    /// The UV map itself as frame `k`, moved by `[video.motion]`: linear RGB [H·W·3].
    fn uv_frame<L: Colour + ?Sized>(&self, k: usize, lookup: &L) -> Vec<f64> {
        let src = self.source;
        let n = src.size;
        let s = self.scale[k];
        let offset = self.offsets.get(k).copied();
        let mut out = vec![0f64; n * n * 3];
        for y in 0..n {
            for x in 0..n {
                let i = y * n + x;
                let (inside, fm, fb) = match offset {
                    None => (src.mask[i], src.fmel[i], src.fblood[i]),
                    Some((dx, dy)) => {
                        let (sx, sy) = (x as f64 - dx, y as f64 - dy);
                        let (xn, yn) = (sx.round(), sy.round());
                        let inside = xn >= 0.0
                            && yn >= 0.0
                            && (xn as usize) < n
                            && (yn as usize) < n
                            && src.mask[yn as usize * n + xn as usize];
                        (
                            inside,
                            bilinear(&src.fmel, n, sx, sy),
                            bilinear(&src.fblood, n, sx, sy),
                        )
                    }
                };
                if inside {
                    out[i * 3..i * 3 + 3].copy_from_slice(&lookup.rgb(fm, fb * s));
                }
            }
        }
        out
    }

    /// Exposure and intensity gain, shot and read noise (seeded per frame), sRGB encoding and
    /// quantisation of frame `k`'s linear values.
    fn encode(&self, k: usize, linear: Vec<f64>) -> Vec<f32> {
        let gain = self.exposure_gain * self.intensity.get(k).copied().unwrap_or(1.0);
        let mut out = linear;
        match &self.effects.noise {
            Some(noise) => {
                let mut r = ChaCha8Rng::seed_from_u64(self.seed);
                r.set_stream(k as u64 + 1);
                let read_var = (noise.read_e / noise.full_well_e).powi(2);
                // The draws first (one serial stream), then the arithmetic over whole arrays.
                NORMALS.with_borrow_mut(|z| {
                    match noise.generator {
                        Generator::Table => {
                            z.resize(out.len(), 0.0);
                            QuantileNormal::get().fill(&mut r, z);
                        }
                        Generator::Ziggurat => {
                            z.clear();
                            z.extend((0..out.len()).map(|_| fast_normal(&mut r)));
                        }
                    }
                    add_noise(&mut out, z, gain, noise.full_well_e, read_var);
                });
            }
            None => out.iter_mut().for_each(|v| *v *= gain),
        }
        match self.effects.quantize_bits {
            Some(8) => {
                let mut levels = Vec::new();
                Srgb8::get().levels_into(&out, &mut levels);
                levels
            }
            Some(bits) => {
                let levels = ((1u32 << bits) - 1) as f64;
                out.iter()
                    .map(|&v| ((linear_to_srgb(v) * levels).round() / levels) as f32)
                    .collect()
            }
            None => out.iter().map(|&v| linear_to_srgb(v) as f32).collect(),
        }
    }
}

thread_local! {
    /// A render thread's noise draws, reused from frame to frame.
    static NORMALS: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Gain, then shot (variance v / full well) and read noise, which are independent Gaussians:
/// one draw `z` of their summed variance per value. Four at a time with AVX2 where the CPU has
/// it, the same operations in the same order (a test checks bit for bit).
fn add_noise(values: &mut [f64], z: &[f64], gain: f64, full_well: f64, read_var: f64) {
    let one = |v: f64, z: f64| {
        let g = v * gain;
        let var = g.max(0.0) / full_well + read_var;
        g + var.sqrt() * z
    };
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked above).
        done = unsafe { add_noise_avx2(values, z, gain, full_well, read_var) };
    }
    for (v, z) in values[done..].iter_mut().zip(&z[done..]) {
        *v = one(*v, *z);
    }
}

/// [`add_noise`] four at a time; returns how many it did.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn add_noise_avx2(
    values: &mut [f64],
    z: &[f64],
    gain: f64,
    full_well: f64,
    read_var: f64,
) -> usize {
    use std::arch::x86_64::*;
    let quads = values.len().min(z.len()) / 4;
    let (gain, full_well, read_var) = (
        _mm256_set1_pd(gain),
        _mm256_set1_pd(full_well),
        _mm256_set1_pd(read_var),
    );
    for q in 0..quads {
        // SAFETY: q·4 + 4 ≤ the length of both slices.
        unsafe {
            let p = values.as_mut_ptr().add(q * 4);
            let zq = _mm256_loadu_pd(z.as_ptr().add(q * 4));
            _mm256_storeu_pd(p, noise4(_mm256_loadu_pd(p), zq, gain, full_well, read_var));
        }
    }
    quads * 4
}

/// [`add_noise`]'s formula on four values.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn noise4(
    v: std::arch::x86_64::__m256d,
    z: std::arch::x86_64::__m256d,
    gain: std::arch::x86_64::__m256d,
    full_well: std::arch::x86_64::__m256d,
    read_var: std::arch::x86_64::__m256d,
) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    let g = _mm256_mul_pd(v, gain);
    // g.max(0.0): max_pd gives its second operand for NaN, as `max` does.
    let var = _mm256_add_pd(
        _mm256_div_pd(_mm256_max_pd(g, _mm256_setzero_pd()), full_well),
        read_var,
    );
    _mm256_add_pd(g, _mm256_mul_pd(_mm256_sqrt_pd(var), z))
}

/// The mask a pulse tool should average over: the source mask, eroded by the motion bound.
pub fn video_mask(source: &Source, effects: &VideoEffects) -> Vec<bool> {
    let n = source.size;
    let r = effects
        .motion
        .as_ref()
        .map(|m| m.max_px.ceil() as isize + 1)
        .unwrap_or(0);
    (0..n * n)
        .map(|i| {
            let (x, y) = ((i % n) as isize, (i / n) as isize);
            (-r..=r).all(|dy| {
                (-r..=r).all(|dx| {
                    let (xx, yy) = (x + dx, y + dy);
                    xx >= 0
                        && yy >= 0
                        && xx < n as isize
                        && yy < n as isize
                        && source.mask[yy as usize * n + xx as usize]
                })
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::add_noise;

    #[test]
    fn noise_four_at_a_time_is_the_scalar_formula_bit_for_bit() {
        let mut values: Vec<f64> = (0..1003)
            .map(|i| (i as f64 * 0.37).sin() * 0.6 + 0.3)
            .collect();
        values[0] = -0.0;
        values[1] = 0.0;
        values[2] = 1e-300;
        let z: Vec<f64> = (0..1003).map(|i| (i as f64 * 1.3).cos() * 2.0).collect();
        let (gain, full_well, read_var) = (3.7, 10000.0, 1e-6);
        let want: Vec<f64> = values
            .iter()
            .zip(&z)
            .map(|(&v, &z)| {
                let g = v * gain;
                g + (g.max(0.0) / full_well + read_var).sqrt() * z
            })
            .collect();
        add_noise(&mut values, &z, gain, full_well, read_var);
        for (i, (a, b)) in values.iter().zip(&want).enumerate() {
            assert_eq!(a.to_bits(), b.to_bits(), "value {i}");
        }
    }
}
