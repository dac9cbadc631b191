//! Accuracy against time for the decoder's knobs (`biofacenet bench`).

use std::time::Instant;

use burn::tensor::{Tensor, TensorData};

use crate::backend::Backend;
use crate::decoder::{Decoder, to_vec};
use crate::error::Result;
use crate::physics::skin::{SkinModel, fblood_from_u, fmel_from_u};
use crate::scene::{Reflectance, Scene};
use crate::spectra::Grid;

/// Radical inverse in base b (Halton sequence): deterministic, evenly spread test points.
pub fn halton(i: usize, base: usize) -> f64 {
    let (mut f, mut r, mut i) = (1.0, 0.0, i);
    while i > 0 {
        f /= base as f64;
        r += f * (i % base) as f64;
        i /= base;
    }
    r
}

/// One row of the table-vs-analytic comparison.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LutRow {
    /// `analytic` or `lut N`.
    pub path: String,
    pub build_ms: f64,
    pub forward_ms: f64,
    pub forward_backward_ms: f64,
    pub max_abs_error: f64,
    pub rms_error: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Reflectance of the table path (64..512 per side) and the analytic path (both f32 tensors)
/// against the f64 analytic model on 65 536 Halton points of the (u_mel, u_blood) square;
/// time of one forward and one forward+backward over those points.
pub fn lut_vs_analytic(backend: Backend, quick: bool) -> Result<Vec<LutRow>> {
    let n_points = 65_536;
    let reps = if quick { 3 } else { 7 };
    let grid = Grid::paper();
    let reference_model = SkinModel::new(Default::default(), &grid)?;
    let u: Vec<(f64, f64)> = (1..=n_points)
        .map(|i| (0.01 + 0.99 * halton(i, 2), 0.01 + 0.99 * halton(i, 3)))
        .collect();
    let reference: Vec<f64> = u
        .iter()
        .flat_map(|&(um, ub)| reference_model.reflectance(fmel_from_u(um), fblood_from_u(ub)))
        .collect();
    let device = backend.autodiff_device()?;
    let col = |f: fn(&(f64, f64)) -> f64| {
        Tensor::<1>::from_data(
            TensorData::new(
                u.iter().map(|p| f(p) as f32).collect::<Vec<_>>(),
                [n_points],
            ),
            &device,
        )
    };
    let (u_mel, u_blood) = (col(|p| p.0), col(|p| p.1));
    let mut rows = Vec::new();
    let configs: Vec<Option<usize>> = vec![None, Some(64), Some(128), Some(256), Some(512)];
    for size in configs {
        let mut scene = Scene::default();
        match size {
            Some(s) => scene.spectral.lut_size = s,
            None => scene.spectral.reflectance = Reflectance::Analytic,
        }
        let t0 = Instant::now();
        let decoder = Decoder::new(&scene, &device)?;
        let build_ms = t0.elapsed().as_secs_f64() * 1e3;
        let r = to_vec(decoder.reflectance(u_mel.clone(), u_blood.clone()));
        let (mut max, mut sq) = (0.0f64, 0.0f64);
        for (a, b) in r.iter().zip(&reference) {
            let e = (*a as f64 - b).abs();
            max = max.max(e);
            sq += e * e;
        }
        let mut fwd = Vec::new();
        let mut fwd_bwd = Vec::new();
        for _ in 0..reps {
            let t = Instant::now();
            let r = decoder.reflectance(u_mel.clone(), u_blood.clone());
            let _ = to_vec(r.sum());
            fwd.push(t.elapsed().as_secs_f64() * 1e3);
            let (um, ub) = (u_mel.clone().require_grad(), u_blood.clone().require_grad());
            let t = Instant::now();
            let loss = decoder.reflectance(um.clone(), ub.clone()).sum();
            let grads = loss.backward();
            let g = um.grad(&grads).expect("gradient w.r.t. u_mel");
            let _ = to_vec(g.sum());
            fwd_bwd.push(t.elapsed().as_secs_f64() * 1e3);
        }
        rows.push(LutRow {
            path: size.map_or("analytic".to_string(), |s| format!("lut {s}")),
            build_ms,
            forward_ms: median(fwd),
            forward_backward_ms: median(fwd_bwd),
            max_abs_error: max,
            rms_error: (sq / reference.len() as f64).sqrt(),
        });
    }
    Ok(rows)
}

pub fn lut_table_markdown(rows: &[LutRow]) -> String {
    let mut s = String::from(
        "| path | build ms | forward ms (65 536 px × 33 bands) | forward+backward ms | max abs error | RMS error |\n|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s += &format!(
            "| {} | {:.1} | {:.2} | {:.2} | {:.2e} | {:.2e} |\n",
            r.path, r.build_ms, r.forward_ms, r.forward_backward_ms, r.max_abs_error, r.rms_error
        );
    }
    s
}
