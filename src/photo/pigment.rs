//! What the SH light is fitted to: a combination of log R, G and B that a grey shading change
//! moves one for one and a small change of melanin or blood does not move at all (to first
//! order), so that the skin's own structure (darker brows, redder cheeks and lips, freckles) is
//! not taken for shading. In log RGB, shading adds log s · (1, 1, 1); melanin and blood move the
//! colour along two directions m and h the skin model gives (Tsumura et al. 2003's
//! observation, with BioFaceNet's physics for the directions). w = n / (n · 1) with n = m × h
//! does both; an 8-bit photo's noise (dark channels are coarse in log) is weighed against the
//! leakage. The directions are taken at the skin model's colour nearest the face's median
//! chromaticity, under D65 and the camera PCA's mean (a white-balanced sRGB photo's look).

use crate::error::Result;
use crate::physics::camera::{self, CameraPca, PcaVariant};
use crate::physics::image::render_pixel;
use crate::physics::light::{Illuminant, LightBasis};
use crate::physics::skin::{Preset, SkinModel};
use crate::spectra::{CameraDatabase, Grid};

/// Linear RGB of the skin model under D65 and the mean camera.
struct SkinColour {
    skin: SkinModel,
    light: Vec<f64>,
    camera: camera::Rgb<Vec<f64>>,
    t: [[f64; 3]; 3],
}

impl SkinColour {
    fn new() -> Result<Self> {
        let grid = Grid::new(10)?;
        let light = LightBasis::new(&grid)?.relative(Illuminant::parse("d65")?);
        let db = CameraDatabase::load()?;
        let camera =
            CameraPca::compute(&db, PcaVariant::Biofaces)?.sensitivities([0.0, 0.0], &grid);
        let t = camera::t_matrix(&camera, &camera::cmf_on_grid(&grid)?)?;
        Ok(Self {
            skin: SkinModel::new(Preset::Paper, &grid)?,
            light,
            camera,
            t,
        })
    }

    fn log_rgb(&self, fmel: f64, fblood: f64) -> [f64; 3] {
        let r = self.skin.reflectance(fmel, fblood);
        render_pixel(&r, &self.light, &self.camera, &self.t)
            .linear_srgb
            .map(|v| v.max(1e-6).ln())
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|c| a[c] - b[c])
}

/// An 8-bit sRGB code below this carries no usable log colour (a channel the photo clips to black).
const DARKEST_CODE: f64 = 3.0;

/// The log-domain noise of an 8-bit sRGB channel whose linear value is `v`: the code step's
/// standard deviation, d ln v / d s = 2.4 / (s + 0.055) on the sRGB curve; unusable channels
/// get a huge one.
fn log_noise(v: f64) -> f64 {
    let s = crate::physics::image::linear_to_srgb(v.max(0.0));
    if s * 255.0 < DARKEST_CODE {
        return 1e3;
    }
    2.4 / (s + 0.055) / 255.0 / 12f64.sqrt()
}

/// How far a pigment varies inside a face, relatively (the scale of the leakage weighed
/// against the channels' noise).
const PIGMENT_SPREAD: f64 = 0.25;

/// The weights w (w · (1, 1, 1) = 1) for a face whose median linear RGB is `median`: least
/// leakage of melanin and blood changes (±25 %) plus 8-bit noise, wᵀ(m mᵀ + h hᵀ + Σ)w, under
/// the constraint; a channel the photo has clipped to black gets no weight. None where no
/// usable w exists (then red is used).
pub fn shading_weights(median: [f64; 3]) -> Result<Option<[f64; 3]>> {
    Ok(constrained_minimum(&pigment_matrix(median)?))
}

/// The model's leakage-plus-noise matrix m mᵀ + h hᵀ + Σ at the face's median colour
/// (`shading_weights`).
pub fn pigment_matrix(median: [f64; 3]) -> Result<nalgebra::Matrix3<f64>> {
    let model = SkinColour::new()?;
    let target = median.map(|v| v.max(1e-6).ln());
    let noise = median.map(log_noise);
    let usable: Vec<usize> = (0..3).filter(|&c| noise[c] < 1.0).collect();
    // The model's nearest colour in the usable channels' chromaticity, on its cube-root axes.
    let pairs: Vec<(usize, usize)> = usable
        .iter()
        .flat_map(|&a| usable.iter().filter(move |&&b| b > a).map(move |&b| (a, b)))
        .collect();
    let (mut best, mut best_d) = ((0.05, 0.03), f64::INFINITY);
    for i in 0..40 {
        for j in 0..20 {
            let fmel = 0.43 * (0.15 + 0.85 * i as f64 / 39.0).powi(3);
            let fblood = 0.07 * (0.5 + 0.5 * j as f64 / 19.0).powi(3);
            let l = model.log_rgb(fmel, fblood);
            let d: f64 = pairs
                .iter()
                .map(|&(a, b)| ((l[a] - l[b]) - (target[a] - target[b])).powi(2))
                .sum();
            if d < best_d {
                (best, best_d) = ((fmel, fblood), d);
            }
        }
    }
    let (fm, fb) = best;
    let e = PIGMENT_SPREAD / 2.0;
    let m = sub(
        model.log_rgb(fm * (1.0 + e), fb),
        model.log_rgb(fm * (1.0 - e), fb),
    );
    let h = sub(
        model.log_rgb(fm, fb * (1.0 + e)),
        model.log_rgb(fm, fb * (1.0 - e)),
    );
    Ok(nalgebra::Matrix3::from_fn(|r, c| {
        m[r] * m[c] + h[r] * h[c] + if r == c { noise[r].powi(2) } else { 0.0 }
    }))
}

/// argmin wᵀ A w subject to w · (1, 1, 1) = 1: A⁻¹1 / (1ᵀA⁻¹1); None if A is singular.
pub fn constrained_minimum(a: &nalgebra::Matrix3<f64>) -> Option<[f64; 3]> {
    let x = a.try_inverse()? * nalgebra::Vector3::new(1.0, 1.0, 1.0);
    let sum = x.sum();
    if !(sum.is_finite() && sum.abs() > 1e-12) {
        return None;
    }
    Some([x[0] / sum, x[1] / sum, x[2] / sum])
}

/// The fitted brightness of linear RGB `c` under weights `w`: exp(w · log c).
pub fn brightness(c: [f64; 3], w: &[f64; 3]) -> f64 {
    (0..3)
        .map(|k| w[k] * c[k].max(1e-4).ln())
        .sum::<f64>()
        .exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_weights_see_shading_and_not_pigment() {
        let model = SkinColour::new().unwrap();
        let rgb = |fm: f64, fb: f64| model.log_rgb(fm, fb).map(f64::exp);
        let base = rgb(0.08, 0.03);
        let w = shading_weights(base)
            .unwrap()
            .expect("grey is outside the pigment plane");
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let b0 = brightness(base, &w);
        // A 20 % darker shading: brightness 20 % lower.
        let dim = brightness(base.map(|v| 0.8 * v), &w);
        assert!((dim / b0 - 0.8).abs() < 1e-9, "{}", dim / b0);
        // 10 % more melanin or blood: brightness changes far less than red does.
        for (fm, fb) in [(0.088, 0.03), (0.08, 0.033)] {
            let c = rgb(fm, fb);
            let (db, dr) = ((brightness(c, &w) / b0).ln(), (c[0] / base[0]).ln());
            assert!(
                db.abs() < 0.2 * dr.abs(),
                "({fm}, {fb}): {db} against red's {dr}"
            );
        }
        // A channel clipped to black gets no weight; the rest still sum to 1.
        let w = shading_weights([0.36, 0.06, 0.0]).unwrap().unwrap();
        assert!(
            w[2].abs() < 1e-3 && (w[0] + w[1] - 1.0).abs() < 1e-3,
            "{w:?}"
        );
    }
}
