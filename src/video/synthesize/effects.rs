//! The scene's `[video]` effects frame by frame: motion (a seeded random walk of the map),
//! intensity flicker and drift, locked auto-exposure, shot and read noise, quantisation. Each
//! runs only when its table is in the scene.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::physics::image::{Srgb8, linear_to_srgb};
use crate::random::fast_normal;
use crate::scene::VideoEffects;
use crate::simulate::normal;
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
        }
    }

    /// The frames' side in pixels.
    pub fn side(&self) -> usize {
        self.face.as_ref().map_or(self.source.size, |f| f.spec.size)
    }

    /// Set the exposure gain from the unmodulated face (a no-op without `[video.exposure]`).
    pub fn expose<L: Fn(f64, f64) -> [f64; 3] + ?Sized>(&mut self, lookup: &L) {
        if let Some(e) = &self.effects.exposure {
            let src = self.source;
            let (mut y, mut n) = (0.0, 0usize);
            let luminance = |c: &[f64]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
            match &self.face {
                Some(face) => {
                    // The rendered, shaded face of frame 0 at the unmodulated blood.
                    let f = face.frame(0, src, 1.0, lookup);
                    for k in (0..f.skin.len()).filter(|&k| f.skin[k]) {
                        y += luminance(&f.rgb[k * 3..k * 3 + 3]);
                        n += 1;
                    }
                }
                None => {
                    for k in (0..src.fmel.len()).filter(|&k| src.mask[k]) {
                        y += luminance(&lookup(src.fmel[k], src.fblood[k]));
                        n += 1;
                    }
                }
            }
            let mean = y / n.max(1) as f64;
            self.exposure_gain = if mean > 0.0 {
                (e.target / mean).min(e.max_gain)
            } else {
                e.max_gain
            };
        }
    }

    /// Frame `k` as encoded sRGB values in [0, 1], [side²·3], and its skin mask when the
    /// face is rendered on a mesh.
    pub fn frame<L: Fn(f64, f64) -> [f64; 3] + ?Sized>(
        &self,
        k: usize,
        lookup: &L,
    ) -> (Vec<f32>, Option<Vec<bool>>) {
        let (linear, mask) = match &self.face {
            Some(face) => {
                let f = face.frame(k, self.source, self.scale[k], lookup);
                (f.rgb, Some(f.skin))
            }
            None => (self.uv_frame(k, lookup), None),
        };
        (self.encode(k, linear), mask)
    }

    /// The UV map itself as frame `k`, moved by `[video.motion]`: linear RGB [H·W·3].
    fn uv_frame<L: Fn(f64, f64) -> [f64; 3] + ?Sized>(&self, k: usize, lookup: &L) -> Vec<f64> {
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
                    out[i * 3..i * 3 + 3].copy_from_slice(&lookup(fm, fb * s));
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
                for v in &mut out {
                    let g = *v * gain;
                    // Shot (variance v/full well) and read noise are independent Gaussians:
                    // one draw of their summed variance.
                    let var = g.max(0.0) / noise.full_well_e + read_var;
                    *v = g + var.sqrt() * fast_normal(&mut r);
                }
            }
            None => out.iter_mut().for_each(|v| *v *= gain),
        }
        match self.effects.quantize_bits {
            Some(8) => {
                let (srgb8, levels) = (Srgb8::get(), srgb8_levels());
                out.iter()
                    .map(|&v| levels[srgb8.code(v) as usize])
                    .collect()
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

/// The 256 8-bit codes as frame values, c / 255.
fn srgb8_levels() -> &'static [f32; 256] {
    static LEVELS: std::sync::OnceLock<[f32; 256]> = std::sync::OnceLock::new();
    LEVELS.get_or_init(|| std::array::from_fn(|c| c as f32 / 255.0))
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
