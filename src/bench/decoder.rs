//! Accuracy against time for the decoder's knobs (`biofacenet bench`).

use std::time::Instant;

use burn::tensor::{Tensor, TensorData};

use crate::backend::Backend;
use crate::decoder::{Decoder, to_vec};
use crate::error::Result;
use crate::physics::skin::{Preset, SkinModel, fblood_from_u, fmel_from_u};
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
    pub preset: Preset,
    /// `analytic` or `lut N`.
    pub path: String,
    pub build_ms: f64,
    pub forward_ms: f64,
    pub forward_backward_ms: f64,
    pub max_abs_error: f64,
    pub rms_error: f64,
}

pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Reflectance of the table path (64..512 per side) and the analytic path (both f32 tensors)
/// against the f64 analytic model on 65 536 Halton points of the (u_mel, u_blood) square;
/// time of one forward and one forward+backward over those points; for each preset.
pub fn lut_vs_analytic(backend: Backend, quick: bool) -> Result<Vec<LutRow>> {
    let mut rows = Vec::new();
    for preset in [Preset::Paper, Preset::Bioface, Preset::Layered] {
        rows.extend(lut_vs_analytic_preset(backend, quick, preset)?);
    }
    Ok(rows)
}

fn lut_vs_analytic_preset(backend: Backend, quick: bool, preset: Preset) -> Result<Vec<LutRow>> {
    let n_points = 65_536;
    let reps = if quick { 3 } else { 7 };
    let grid = Grid::paper();
    let reference_model = SkinModel::new(preset, &grid)?;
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
        scene.spectral.preset = preset;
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
            preset,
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
        "| preset | path | build ms | forward ms (65 536 px × 33 bands) | forward+backward ms | max abs error | RMS error |\n|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s += &format!(
            "| {:?} | {} | {:.1} | {:.2} | {:.2} | {:.2e} | {:.2e} |\n",
            r.preset,
            r.path,
            r.build_ms,
            r.forward_ms,
            r.forward_backward_ms,
            r.max_abs_error,
            r.rms_error
        );
    }
    s
}

/// Time of one training step (forward, decoder, loss, backward, Adam) per model size.
#[derive(Debug, Clone, serde::Serialize)]
pub struct StepRow {
    pub model: String,
    pub filters: Vec<usize>,
    pub parameters: usize,
    pub image_size: usize,
    pub batch: usize,
    pub step_ms: f64,
    pub first_loss: f64,
    pub last_loss: f64,
}

const STEP_SIZE: usize = 64;
const STEP_BATCH: usize = 16;

/// Time `steps` Adam steps (after one warm-up) of each model size: `prepare` builds the fixed
/// batch (and anything else the loss needs) on the model's device once, after the model;
/// `loss` is the step's loss on it.
fn timed_steps<S>(
    backend: Backend,
    quick: bool,
    mut prepare: impl FnMut(&burn::tensor::Device) -> Result<S>,
    loss: impl Fn(&crate::learn::model::UNet, &S) -> Result<Tensor<1>>,
) -> Result<Vec<StepRow>> {
    use burn::module::Module;
    use burn::optim::{AdamConfig, GradientsParams};

    let steps = if quick { 3 } else { 6 };
    let scene = Scene::default();
    let mut rows = Vec::new();
    for (name, cfg) in crate::bench::ops::models() {
        let device = backend.autodiff_device()?;
        device.seed(1);
        let mut model = cfg.init(&scene, &device);
        let parameters = model.num_params();
        let batch = prepare(&device)?;
        let mut optim = AdamConfig::new().init();
        let mut times = Vec::new();
        let mut losses = Vec::new();
        for _ in 0..=steps {
            let t = Instant::now();
            let l = loss(&model, &batch)?;
            losses.push(to_vec(l.clone())[0] as f64);
            let grads = GradientsParams::from_grads(l.backward(), &model);
            model = optim.step(1e-3, model, grads);
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        times.remove(0); // warm-up
        rows.push(StepRow {
            model: name.into(),
            filters: cfg.filters.clone(),
            parameters,
            image_size: STEP_SIZE,
            batch: STEP_BATCH,
            step_ms: median(times),
            first_loss: losses[0],
            last_loss: *losses.last().expect("steps"),
        });
    }
    Ok(rows)
}

/// Median step time of the default and the paper-size encoder on a fixed simulated batch,
/// through the decoder with the paper's loss.
pub fn train_steps(backend: Backend, quick: bool) -> Result<Vec<StepRow>> {
    use crate::learn::config::OptimConfig;
    use crate::learn::loss::loss;

    let scene = Scene::default();
    let sim = crate::simulate::Simulator::new(STEP_SIZE, &scene)?;
    let samples = (0..STEP_BATCH)
        .map(|i| sim.sample(7, i))
        .collect::<Result<Vec<_>>>()?;
    let data = crate::learn::data::Dataset::from_samples(samples, STEP_SIZE, Default::default());
    let ocfg = OptimConfig::default();
    let idx: Vec<usize> = (0..STEP_BATCH).collect();
    timed_steps(
        backend,
        quick,
        |device| {
            let (x, mask) = data.batch(&idx, device);
            Ok((Decoder::new(&scene, device)?, x, mask))
        },
        |model, (dec, x, mask)| {
            let d = dec.forward(model.forward(x.clone()).decoder_input())?;
            Ok(loss(&ocfg, &d, x.clone(), mask.clone()).total)
        },
    )
}

/// Median step time of the encoder alone (loss = mean(maps²) + mean(light²) + mean(camera²),
/// Adam, batch 16, 64² inputs): the step `scripts/torch_reference.py` times in PyTorch.
pub fn encoder_steps(backend: Backend, quick: bool) -> Result<Vec<StepRow>> {
    timed_steps(
        backend,
        quick,
        |device| {
            Ok(Tensor::<4>::random(
                [STEP_BATCH, 3, STEP_SIZE, STEP_SIZE],
                burn::tensor::Distribution::Uniform(0.0, 1.0),
                device,
            ))
        },
        |model, x| Ok(crate::bench::ops::encoder_loss(model, x.clone())),
    )
}

pub fn steps_table_markdown(rows: &[StepRow]) -> String {
    let mut s = String::from(
        "| model | filters | parameters | batch × size | ms / step | loss first → last |\n|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s += &format!(
            "| {} | {:?} | {} | {} × {}² | {:.0} | {:.4} → {:.4} |\n",
            r.model,
            r.filters,
            r.parameters,
            r.batch,
            r.image_size,
            r.step_ms,
            r.first_loss,
            r.last_loss
        );
    }
    s
}

/// One `direct_fit` row: step, SSE, fmel r, fblood r, fblood MAE.
pub type FitRow = (usize, f64, f64, f64, f64);

/// Recovering the maps of one simulated albedo by optimising its per-pixel logits directly
/// (Adam on the logits, no encoder), with the light and camera known: shows whether the decoder
/// and the simulated data let fmel and fblood be identified at all, separate from how well an
/// encoder learns the inverse. Returns (step, SSE, fmel r, fblood r, fblood MAE) every 100 steps.
pub fn direct_fit(steps: usize) -> Result<Vec<FitRow>> {
    use crate::decoder::DecoderInput;
    use crate::learn::evaluate::Agreement;

    let scene = Scene::from_toml(
        "[light]\nmode = \"fixed\"\nilluminant = \"d65\"\n[camera]\nmode = \"fixed\"\nname = \"Canon 40D\"\n",
        std::path::Path::new("direct-fit scene"),
    )?;
    let size = 64;
    let sim = crate::simulate::Simulator::new(size, &scene)?;
    let data = crate::learn::data::Dataset::from_samples(
        vec![sim.sample(42, 1)?],
        size,
        Default::default(),
    );
    let item = &data.items[0];
    let truth = item
        .truth
        .as_ref()
        .ok_or_else(|| crate::error::Error::Internal("simulated truth".into()))?;
    let device = Backend::Flex.autodiff_device()?;
    let decoder = Decoder::new(&scene, &device)?;
    let (x, mask) = data.batch(&[0], &device);
    let mut z = [
        Tensor::<3>::zeros([1, size, size], &device),
        Tensor::<3>::zeros([1, size, size], &device),
    ];
    let mut m = [z[0].zeros_like(), z[0].zeros_like()];
    let mut v = [z[0].zeros_like(), z[0].zeros_like()];
    let (lr, b1, b2): (f64, f64, f64) = (0.05, 0.9, 0.999);
    let mut out = Vec::new();
    for it in 1..=steps {
        let leaves = [
            z[0].clone().detach().require_grad(),
            z[1].clone().detach().require_grad(),
        ];
        let dec = decoder.forward(DecoderInput {
            u_mel: DecoderInput::u_from_logits(leaves[0].clone()),
            u_blood: DecoderInput::u_from_logits(leaves[1].clone()),
            light_logits: None,
            camera_logits: None,
            shading: None,
            specular: None,
        })?;
        let (fmel, fblood) = (dec.fmel.clone(), dec.fblood.clone());
        let sse = ((dec.linear_srgb - x.clone()) * mask.clone())
            .powi_scalar(2)
            .sum();
        let grads = sse.backward();
        for k in 0..2 {
            let g = leaves[k]
                .grad(&grads)
                .ok_or_else(|| crate::error::Error::Internal("gradient".into()))?;
            let g = Tensor::<3>::from_data(g.into_data(), &device);
            m[k] = m[k].clone().mul_scalar(b1) + g.clone().mul_scalar(1.0 - b1);
            v[k] = v[k].clone().mul_scalar(b2) + g.powi_scalar(2).mul_scalar(1.0 - b2);
            let (c1, c2) = (1.0 - b1.powi(it as i32), 1.0 - b2.powi(it as i32));
            let step = m[k].clone().div_scalar(c1) / (v[k].clone().div_scalar(c2).sqrt() + 1e-8);
            z[k] = z[k].clone().detach() - step.mul_scalar(lr);
        }
        if it % 100 == 0 {
            let (pm, pb) = (to_vec(fmel), to_vec(fblood));
            let (mut am, mut ab) = (Agreement::default(), Agreement::default());
            for k in 0..size * size {
                if item.mask[k] > 0.5 {
                    am.add(pm[k] as f64, truth.fmel[k] as f64);
                    ab.add(pb[k] as f64, truth.fblood[k] as f64);
                }
            }
            out.push((
                it,
                to_vec(sse)[0] as f64,
                am.pearson(),
                ab.pearson(),
                ab.mae(),
            ));
        }
    }
    Ok(out)
}
