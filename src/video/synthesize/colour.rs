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
        let mut values = Vec::with_capacity(size * size);
        for i in 0..size {
            let b = node(ub, i);
            for j in 0..size {
                values.push(spec.rgb(node(um, j), b));
            }
        }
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
    use super::cube_root;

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
