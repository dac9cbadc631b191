//! The colour of a skin pixel under a video's fixed light and camera: the spectral decode
//! (f64, the scene's grid), or the RGB table over (fmel, fblood) built from it once per video.

use crate::error::{Error, Result};
use crate::physics::camera::{self, Rgb};
use crate::physics::image::render_pixel;
use crate::physics::skin::SkinModel;
use crate::video::synthesize::sources::Source;

/// The spectral decode of one pixel (linear sRGB).
pub struct Spectral {
    skin: SkinModel,
    light: Vec<f64>,
    camera: Rgb<Vec<f64>>,
    t: [[f64; 3]; 3],
}

impl Spectral {
    pub fn new(source: &Source, preset: crate::physics::skin::Preset) -> Result<Self> {
        let cmf = camera::cmf_on_grid(&source.grid)?;
        Ok(Self {
            skin: SkinModel::new(preset, &source.grid)?,
            t: camera::t_matrix(&source.camera, &cmf)?,
            light: source.light.clone(),
            camera: source.camera.clone(),
        })
    }

    pub fn rgb(&self, fmel: f64, fblood: f64) -> [f64; 3] {
        render_pixel(
            &self.skin.reflectance(fmel, fblood),
            &self.light,
            &self.camera,
            &self.t,
        )
        .linear_srgb
    }
}

/// x^(1/3) for x ≥ 0 to within 1e-14 relative of `f64::cbrt` (a few tens of ulp, far below
/// the table's interpolation error), about 3.5× as fast (perf: `cbrt` was 17 % of a flat 128 px
/// video): a bit-pattern first guess and two Halley steps, y ← y·(y³ + 2x)/(2y³ + x), each
/// cubing the relative error, one division each.
/// Zero, subnormal and non-finite inputs go to `f64::cbrt`.
#[inline]
pub fn cube_root(x: f64) -> f64 {
    if !(1e-290..1e290).contains(&x) {
        return x.cbrt();
    }
    let mut y = f64::from_bits(0x2a9f_7893_782d_a1ce + x.to_bits() / 3);
    for _ in 0..2 {
        let y3 = y * y * y;
        y *= (y3 + 2.0 * x) / (2.0 * y3 + x);
    }
    y
}

/// RGB over (fmel, fblood) on cube-root axes spanning [lo, hi] of each.
pub struct RgbTable {
    pub size: usize,
    /// Each axis's start and nodes per unit of cube root.
    u_mel: (f64, f64),
    u_blood: (f64, f64),
    values: Vec<[f64; 3]>,
}

impl RgbTable {
    pub fn build(
        spec: &Spectral,
        size: usize,
        fmel: (f64, f64),
        fblood: (f64, f64),
    ) -> Result<Self> {
        if size < 2 {
            return Err(Error::invalid(
                "--table-size",
                format!("at least 2, got {size}"),
            ));
        }
        let axis = |(lo, hi): (f64, f64)| {
            let (a, b) = (lo.max(0.0).cbrt(), hi.max(0.0).cbrt());
            if b - a < 1e-9 { (a, a + 1e-6) } else { (a, b) }
        };
        let (um, ub) = (axis(fmel), axis(fblood));
        let node = |(a, b): (f64, f64), i: usize| {
            let u = a + (b - a) * i as f64 / (size - 1) as f64;
            u * u * u
        };
        // Rows on every core (each node's decode is independent; the order is kept).
        use rayon::prelude::*;
        let values: Vec<[f64; 3]> = (0..size)
            .into_par_iter()
            .flat_map_iter(|i| {
                let b = node(ub, i);
                (0..size).map(move |j| spec.rgb(node(um, j), b))
            })
            .collect();
        let per_unit = |(a, b): (f64, f64)| (a, (size - 1) as f64 / (b - a));
        Ok(Self {
            size,
            u_mel: per_unit(um),
            u_blood: per_unit(ub),
            values,
        })
    }

    #[inline]
    pub fn rgb(&self, fmel: f64, fblood: f64) -> [f64; 3] {
        let n = self.size;
        let pos = |f: f64, (a, per): (f64, f64)| {
            ((cube_root(f.max(0.0)) - a) * per).clamp(0.0, (n - 1) as f64)
        };
        let (px, py) = (pos(fmel, self.u_mel), pos(fblood, self.u_blood));
        let (x0, y0) = ((px as usize).min(n - 2), (py as usize).min(n - 2));
        let (tx, ty) = (px - x0 as f64, py - y0 as f64);
        let v = &self.values;
        let (a, b, c, d) = (
            v[y0 * n + x0],
            v[y0 * n + x0 + 1],
            v[(y0 + 1) * n + x0],
            v[(y0 + 1) * n + x0 + 1],
        );
        std::array::from_fn(|k| {
            (1.0 - ty) * ((1.0 - tx) * a[k] + tx * b[k]) + ty * ((1.0 - tx) * c[k] + tx * d[k])
        })
    }
}

/// A video's pixel colour of (fmel, fblood), linear sRGB: [`RgbTable`], or any closure (the
/// spectral decode).
pub trait Colour: Sync {
    fn rgb(&self, fmel: f64, fblood: f64) -> [f64; 3];

    /// `rgb(fmel[i], fblood[i] · scale)` for every i, into `out`.
    fn rgb_scaled(&self, fmel: &[f64], fblood: &[f64], scale: f64, out: &mut Vec<[f64; 3]>) {
        out.clear();
        out.extend(
            fmel.iter()
                .zip(fblood)
                .map(|(&m, &b)| self.rgb(m, b * scale)),
        );
    }
}

impl<F: Fn(f64, f64) -> [f64; 3] + Sync> Colour for F {
    fn rgb(&self, fmel: f64, fblood: f64) -> [f64; 3] {
        self(fmel, fblood)
    }
}

impl Colour for RgbTable {
    #[inline]
    fn rgb(&self, fmel: f64, fblood: f64) -> [f64; 3] {
        RgbTable::rgb(self, fmel, fblood)
    }

    /// Four at a time with AVX2 where the CPU has it: the same operations in the same order
    /// as [`RgbTable::rgb`], so the same values bit for bit (a test checks).
    fn rgb_scaled(&self, fmel: &[f64], fblood: &[f64], scale: f64, out: &mut Vec<[f64; 3]>) {
        let len = fmel.len().min(fblood.len());
        out.clear();
        out.resize(len, [0.0; 3]);
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked above); every slice access is in bounds.
            done = unsafe { self.rgb_scaled_avx2(&fmel[..len], &fblood[..len], scale, out) };
        }
        for i in done..len {
            out[i] = RgbTable::rgb(self, fmel[i], fblood[i] * scale);
        }
    }
}

#[cfg(target_arch = "x86_64")]
impl RgbTable {
    /// Table coordinates of four values on one cube-root axis, as `rgb`'s `pos`.
    #[target_feature(enable = "avx2")]
    fn pos4(
        &self,
        f: std::arch::x86_64::__m256d,
        (a, per): (f64, f64),
    ) -> std::arch::x86_64::__m256d {
        use std::arch::x86_64::*;
        let x = _mm256_max_pd(f, _mm256_setzero_pd()); // f.max(0.0), NaN → 0
        let mut xs = [0f64; 4];
        // SAFETY: `xs` holds four f64s.
        unsafe { _mm256_storeu_pd(xs.as_mut_ptr(), x) };
        // `cube_root`'s first guess lane by lane, its Halley steps four at a time; lanes
        // outside its fast range take `f64::cbrt`, as it does.
        let guess = xs.map(|v| f64::from_bits(0x2a9f_7893_782d_a1ce + v.to_bits() / 3));
        // SAFETY: `guess` holds four f64s.
        let mut y = unsafe { _mm256_loadu_pd(guess.as_ptr()) };
        let two = _mm256_set1_pd(2.0);
        for _ in 0..2 {
            let y3 = _mm256_mul_pd(_mm256_mul_pd(y, y), y);
            let num = _mm256_add_pd(y3, _mm256_mul_pd(two, x));
            let den = _mm256_add_pd(_mm256_mul_pd(two, y3), x);
            y = _mm256_mul_pd(y, _mm256_div_pd(num, den));
        }
        if xs.iter().any(|v| !(1e-290..1e290).contains(v)) {
            let mut ys = [0f64; 4];
            // SAFETY: `ys` holds four f64s.
            unsafe { _mm256_storeu_pd(ys.as_mut_ptr(), y) };
            for (yv, xv) in ys.iter_mut().zip(xs) {
                if !(1e-290..1e290).contains(&xv) {
                    *yv = xv.cbrt();
                }
            }
            // SAFETY: as above.
            y = unsafe { _mm256_loadu_pd(ys.as_ptr()) };
        }
        let p = _mm256_mul_pd(_mm256_sub_pd(y, _mm256_set1_pd(a)), _mm256_set1_pd(per));
        // clamp(0, n − 1): p is never NaN here.
        _mm256_max_pd(
            _mm256_min_pd(p, _mm256_set1_pd((self.size - 1) as f64)),
            _mm256_setzero_pd(),
        )
    }

    /// [`Colour::rgb_scaled`] four at a time; returns how many it did (a multiple of four).
    #[target_feature(enable = "avx2")]
    fn rgb_scaled_avx2(
        &self,
        fmel: &[f64],
        fblood: &[f64],
        scale: f64,
        out: &mut [[f64; 3]],
    ) -> usize {
        use std::arch::x86_64::*;
        let n = self.size;
        let last = _mm256_set1_pd((n - 2) as f64);
        let one = _mm256_set1_pd(1.0);
        let quads = fmel.len() / 4;
        for q in 0..quads {
            let i = q * 4;
            // SAFETY: i + 4 ≤ len for both slices.
            let (m, b) = unsafe {
                (
                    _mm256_loadu_pd(fmel.as_ptr().add(i)),
                    _mm256_mul_pd(
                        _mm256_loadu_pd(fblood.as_ptr().add(i)),
                        _mm256_set1_pd(scale),
                    ),
                )
            };
            let (px, py) = (self.pos4(m, self.u_mel), self.pos4(b, self.u_blood));
            // (p as usize).min(n − 2) for 0 ≤ p ≤ n − 1: the floor, capped.
            let x0 = _mm256_min_pd(
                _mm256_round_pd::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(px),
                last,
            );
            let y0 = _mm256_min_pd(
                _mm256_round_pd::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(py),
                last,
            );
            let (tx, ty) = (_mm256_sub_pd(px, x0), _mm256_sub_pd(py, y0));
            let (mut xi, mut yi) = ([0f64; 4], [0f64; 4]);
            // SAFETY: four f64s each.
            unsafe {
                _mm256_storeu_pd(xi.as_mut_ptr(), x0);
                _mm256_storeu_pd(yi.as_mut_ptr(), y0);
            }
            let corner: [usize; 4] = std::array::from_fn(|l| yi[l] as usize * n + xi[l] as usize);
            let v = &self.values;
            let (omx, omy) = (_mm256_sub_pd(one, tx), _mm256_sub_pd(one, ty));
            let mut rgb = [[0f64; 4]; 3];
            for (k, channel) in rgb.iter_mut().enumerate() {
                let at = |d: usize| {
                    _mm256_set_pd(
                        v[corner[3] + d][k],
                        v[corner[2] + d][k],
                        v[corner[1] + d][k],
                        v[corner[0] + d][k],
                    )
                };
                let (a, bb, c, d) = (at(0), at(1), at(n), at(n + 1));
                let top = _mm256_add_pd(_mm256_mul_pd(omx, a), _mm256_mul_pd(tx, bb));
                let bottom = _mm256_add_pd(_mm256_mul_pd(omx, c), _mm256_mul_pd(tx, d));
                let r = _mm256_add_pd(_mm256_mul_pd(omy, top), _mm256_mul_pd(ty, bottom));
                // SAFETY: four f64s.
                unsafe { _mm256_storeu_pd(channel.as_mut_ptr(), r) };
            }
            for l in 0..4 {
                out[i + l] = [rgb[0][l], rgb[1][l], rgb[2][l]];
            }
        }
        quads * 4
    }
}

/// The range of fmel and fblood · scale over the masked pixels (and their neighbours, for
/// motion's bilinear sampling).
pub fn map_ranges(source: &Source, scale: &[f64]) -> ((f64, f64), (f64, f64)) {
    let (slo, shi) = scale
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), v| (l.min(*v), h.max(*v)));
    let (mut m, mut b) = ((f64::MAX, f64::MIN), (f64::MAX, f64::MIN));
    for k in 0..source.fmel.len() {
        m = (m.0.min(source.fmel[k]), m.1.max(source.fmel[k]));
        b = (b.0.min(source.fblood[k]), b.1.max(source.fblood[k]));
    }
    (m, (b.0 * slo.min(1.0), b.1 * shi.max(1.0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A table of made-up smooth colours (the batch path reads only `values`).
    fn table(size: usize) -> RgbTable {
        let axis = |lo: f64, hi: f64| (lo, (size - 1) as f64 / (hi - lo));
        let (um, ub) = (
            axis(0.05f64.cbrt(), 0.45f64.cbrt()),
            axis(0.002f64.cbrt(), 0.2f64.cbrt()),
        );
        let values = (0..size * size)
            .map(|k| {
                let (i, j) = ((k / size) as f64, (k % size) as f64);
                [
                    (0.3 * i).sin() + j * 0.01,
                    (0.2 * j).cos() * i,
                    1.0 / (1.0 + i + j),
                ]
            })
            .collect();
        RgbTable {
            size,
            u_mel: um,
            u_blood: ub,
            values,
        }
    }

    #[test]
    fn the_batch_path_is_the_single_lookup_bit_for_bit() {
        let t = table(64);
        let mut fmel: Vec<f64> = (0..4003)
            .map(|i| 0.6 * ((i * 7919) % 4003) as f64 / 4003.0)
            .collect();
        let mut fblood: Vec<f64> = (0..4003)
            .map(|i| 0.25 * ((i * 104729) % 4003) as f64 / 4003.0)
            .collect();
        // Edges: zero, negative, NaN, tiny, huge, infinite, off both ends of the axes.
        for (k, v) in [
            0.0,
            -0.0,
            -0.1,
            f64::NAN,
            1e-300,
            1e300,
            f64::INFINITY,
            5.0,
            1e-5,
        ]
        .iter()
        .enumerate()
        {
            fmel[k] = *v;
            fblood[4002 - k] = *v;
        }
        let mut out = Vec::new();
        for scale in [1.0, 0.93, 1.07] {
            t.rgb_scaled(&fmel, &fblood, scale, &mut out);
            for i in 0..fmel.len() {
                let want = t.rgb(fmel[i], fblood[i] * scale);
                assert_eq!(
                    out[i].map(f64::to_bits),
                    want.map(f64::to_bits),
                    "sample {i}"
                );
            }
        }
    }

    #[test]
    fn cube_root_is_cbrt_to_1e_14() {
        let mut worst: f64 = 0.0;
        for i in 0..200_000 {
            // log-spaced from 1e-12 to 1e6, and the edges
            let x = 10f64.powf(-12.0 + 18.0 * i as f64 / 199_999.0);
            let (a, b) = (cube_root(x), x.cbrt());
            worst = worst.max(((a - b) / b).abs());
        }
        assert!(worst <= 1e-14, "worst relative error {worst:e}");
        for x in [0.0, 1e-300, 1e-310, f64::INFINITY, 1e300] {
            assert_eq!(cube_root(x), x.cbrt(), "{x:e}");
        }
        assert!(cube_root(f64::NAN).is_nan());
    }
}
