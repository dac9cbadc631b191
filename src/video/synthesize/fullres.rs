//! The maps at the albedo's own resolution (`synthesize --photo`, `--maps-at albedo`, the
//! default). The encoder and its refinement run at the trained run's size (64² by default), and
//! their light, camera and exposure gain stand; then each texel of the unwrapped albedo at its
//! own size gets the (fmel, fblood) whose colour under that light and camera is nearest its own:
//! Gauss–Newton on the decoder's RGB table (cube-root axes over [0, FMEL_MAX] × [0, FBLOOD_MAX],
//! 128 nodes each), from the run-size maps upsampled, held in that box, the better of each step
//! kept. Texels the unwrap kept but the run-size mask did not start from the skin's mean.

use serde::Serialize;

use crate::error::Result;
use crate::physics::skin::{FBLOOD_MAX, FMEL_MAX, Preset};
use crate::video::synthesize::colour::{Colour, RgbTable, Spectral};
use crate::video::synthesize::sources::Source;

/// Gauss–Newton steps per texel.
const STEPS: usize = 8;

/// How the refit went, over the texels it fitted.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Refit {
    pub size: usize,
    pub texels: usize,
    /// The albedo's relative error (‖c(maps) − albedo/gain‖ / ‖albedo/gain‖ over the texels)
    /// with the run-size maps upsampled, and with the refit maps.
    pub relative_error_upsampled: f64,
    pub relative_error_refit: f64,
}

/// The squared distance of `c` from `t`.
#[inline]
fn dist2(c: [f64; 3], t: [f64; 3]) -> f64 {
    (0..3).map(|i| (c[i] - t[i]).powi(2)).sum()
}

/// The (fmel, fblood) in the box nearest in colour to `t`, from `start`.
fn fit_texel<L: Colour + ?Sized>(lookup: &L, t: [f64; 3], start: (f64, f64)) -> (f64, f64) {
    let clamp = |m: f64, b: f64| (m.clamp(0.0, FMEL_MAX), b.clamp(0.0, FBLOOD_MAX));
    let (mut m, mut b) = clamp(start.0, start.1);
    let mut c = lookup.rgb(m, b);
    let mut e = dist2(c, t);
    let (hm, hb) = (1e-4, 2e-5);
    for _ in 0..STEPS {
        let (cm, cb) = (lookup.rgb(m + hm, b), lookup.rgb(m, b + hb));
        let jm: [f64; 3] = std::array::from_fn(|i| (cm[i] - c[i]) / hm);
        let jb: [f64; 3] = std::array::from_fn(|i| (cb[i] - c[i]) / hb);
        let r: [f64; 3] = std::array::from_fn(|i| c[i] - t[i]);
        let (a11, a12, a22) = (
            (0..3).map(|i| jm[i] * jm[i]).sum::<f64>(),
            (0..3).map(|i| jm[i] * jb[i]).sum::<f64>(),
            (0..3).map(|i| jb[i] * jb[i]).sum::<f64>(),
        );
        let (g1, g2) = (
            (0..3).map(|i| jm[i] * r[i]).sum::<f64>(),
            (0..3).map(|i| jb[i] * r[i]).sum::<f64>(),
        );
        // A little damping keeps the 2 × 2 system solvable where one map barely moves the colour.
        let (a11, a22) = (a11 * 1.001 + 1e-12, a22 * 1.001 + 1e-12);
        let det = a11 * a22 - a12 * a12;
        if !(det.is_finite() && det > 0.0) {
            break;
        }
        let dm = -(a22 * g1 - a12 * g2) / det;
        let db = -(a11 * g2 - a12 * g1) / det;
        let (m1, b1) = clamp(m + dm, b + db);
        let c1 = lookup.rgb(m1, b1);
        let e1 = dist2(c1, t);
        if e1.is_nan() || e1 >= e {
            break;
        }
        (m, b, c, e) = (m1, b1, c1, e1);
    }
    (m, b)
}

/// `coarse` (the run-size decomposition, its light and camera) refitted texel by texel to the
/// albedo `albedo` (linear RGB, `[size²·3]`) over `mask` (`[size²]`), the albedo divided by `gain`
/// (the exposure the decomposition found).
pub fn refit(
    coarse: &Source,
    (albedo, mask, size): (&[f64], &[bool], usize),
    gain: f64,
    preset: Preset,
) -> Result<(Source, Refit)> {
    let spectral = Spectral::new(coarse, preset)?;
    let table = RgbTable::build(&spectral, 128, (0.0, FMEL_MAX), (0.0, FBLOOD_MAX))?;
    let mean = |v: &[f64]| {
        let (s, n) = v
            .iter()
            .zip(&coarse.mask)
            .filter(|(_, m)| **m)
            .fold((0.0, 0usize), |(s, n), (x, _)| (s + x, n + 1));
        s / n.max(1) as f64
    };
    let (m0, b0) = (mean(&coarse.fmel), mean(&coarse.fblood));
    let mut fine = coarse.clone();
    fine.resize(size);
    let g = if gain.is_finite() && gain > 0.0 {
        gain
    } else {
        1.0
    };
    let (mut e_up, mut e_fit, mut norm, mut texels) = (0.0, 0.0, 0.0, 0usize);
    for k in 0..size * size {
        if !mask[k] {
            (fine.fmel[k], fine.fblood[k], fine.mask[k]) = (0.0, 0.0, false);
            continue;
        }
        let t: [f64; 3] = std::array::from_fn(|c| albedo[k * 3 + c] / g);
        if t.iter().any(|v| !v.is_finite()) {
            (fine.fmel[k], fine.fblood[k], fine.mask[k]) = (0.0, 0.0, false);
            continue;
        }
        let start = if fine.mask[k] {
            (fine.fmel[k], fine.fblood[k])
        } else {
            (m0, b0)
        };
        let (m, b) = fit_texel(&table, t, start);
        e_up += dist2(table.rgb(start.0, start.1), t);
        e_fit += dist2(table.rgb(m, b), t);
        norm += t.iter().map(|v| v * v).sum::<f64>();
        texels += 1;
        (fine.fmel[k], fine.fblood[k], fine.mask[k]) = (m, b, true);
    }
    let rel = |e: f64| (e / norm.max(1e-300)).sqrt();
    Ok((
        fine,
        Refit {
            size,
            texels,
            relative_error_upsampled: rel(e_up),
            relative_error_refit: rel(e_fit),
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A simulated face's colours at 64², from its own maps, light and camera; the maps at 16²
    /// as the coarse start: the refit finds the 64² maps, where upsampling the 16² ones cannot.
    #[test]
    fn the_refit_recovers_fine_maps_the_coarse_ones_blur() {
        let scene = crate::scene::Scene::default();
        let sim = crate::simulate::Simulator::new(64, &scene)
            .unwrap()
            .with_layout(crate::simulate::Layout::Mesh)
            .unwrap();
        let truth = Source::from_sample(&sim.sample(5, 3).unwrap(), 64, &scene).unwrap();
        let spectral = Spectral::new(&truth, scene.spectral.preset).unwrap();
        let albedo: Vec<f64> = (0..64 * 64)
            .flat_map(|k| spectral.rgb(truth.fmel[k], truth.fblood[k]))
            .collect();
        let mut coarse = truth.clone();
        coarse.resize(16);
        let (fine, stats) = refit(
            &coarse,
            (&albedo, &truth.mask, 64),
            1.0,
            scene.spectral.preset,
        )
        .unwrap();
        assert_eq!((fine.size, fine.fmel.len()), (64, 64 * 64));
        let mut up = coarse.clone();
        up.resize(64);
        let mae = |a: &[f64], b: &[f64]| {
            let inside: Vec<usize> = (0..a.len()).filter(|&k| truth.mask[k]).collect();
            inside.iter().map(|&k| (a[k] - b[k]).abs()).sum::<f64>() / inside.len() as f64
        };
        let (m_up, m_fit) = (mae(&up.fmel, &truth.fmel), mae(&fine.fmel, &truth.fmel));
        let (b_up, b_fit) = (
            mae(&up.fblood, &truth.fblood),
            mae(&fine.fblood, &truth.fblood),
        );
        eprintln!("fmel MAE {m_up:.2e} → {m_fit:.2e}, fblood {b_up:.2e} → {b_fit:.2e}, {stats:?}");
        assert!(
            m_fit < 0.2 * m_up && m_fit < 2e-3,
            "fmel MAE {m_fit} against {m_up}"
        );
        assert!(b_fit < 0.5 * b_up, "fblood MAE {b_fit} against {b_up}");
        assert!(
            stats.relative_error_refit < 0.2 * stats.relative_error_upsampled,
            "{stats:?}"
        );
        assert!(fine.fmel.iter().chain(&fine.fblood).all(|v| v.is_finite()));
        // Extreme input (black, saturated) stays finite and in the box.
        let extreme = vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1e-9, 0.5, 1.0, 0.3, 0.2, 0.1];
        let (f, _) = refit(
            &coarse,
            (&extreme, &[true; 4], 2),
            1.0,
            scene.spectral.preset,
        )
        .unwrap();
        for (m, b) in f.fmel.iter().zip(&f.fblood) {
            assert!((0.0..=FMEL_MAX).contains(m) && (0.0..=FBLOOD_MAX).contains(b));
        }
    }
}
