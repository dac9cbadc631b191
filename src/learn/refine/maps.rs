//! Per-pixel map refinement: Levenberg–Marquardt on each pixel's (u_mel, u_blood) under the
//! light and camera given (see the module above for the step).

use burn::tensor::Tensor;

use crate::decoder::{Decoder, DecoderInput, DecoderOutput};
use crate::error::Result;
use crate::physics::skin::U_MIN;

/// Forward-difference step in table coordinates.
const H: f64 = 1e-3;

/// How the per-pixel map steps compare decoded colour f with the input t, and the camera
/// prior of the light and camera fit before them.
///
/// `luminance_weight` α ∈ [0, 1] weighs the residual's part along f (the pixel's brightness at
/// its own chromaticity) against the part across it (its chromaticity): the error is
/// |P⊥(f − t)|² + α·|P∥(f − t)|². That is the least error over a grey shading s per pixel with
/// a penalty μ·|f|²·(s − 1)², α = μ / (1 + μ): α = 1 is the paper's L2 (s = 1), α = 0 a free
/// shading (BioFaceNet's photo scene multiplies the diffuse colour by a shading map). A photo's
/// unwrapped albedo keeps what its SH light missed (cheekbones, the nose's sides); a lower α
/// leaves that to s and fits the maps to the colour's chromaticity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    pub luminance_weight: f64,
    /// The camera prior in the light and camera fit: each image's error gets
    /// `camera_prior` · ‖b‖², weighed against its squared colour error over all its masked
    /// pixels as the training loss weighs them (w_camera_prior / w_appearance); a subsampled
    /// fit scales it by its share of the pixels. 0: the colour alone.
    pub camera_prior: f64,
}

impl Default for Fit {
    fn default() -> Self {
        Self {
            luminance_weight: 1.0,
            camera_prior: 0.0,
        }
    }
}

/// Per pixel, at decoded colour f [N, 3, H, W] against the input t: the free shading
/// ŝ = max(0, ⟨f, t⟩ / ⟨f, f⟩), f's unit direction, and √α.
struct Shading {
    s: Tensor<4>,
    unit: Tensor<4>,
    root_alpha: f64,
}

impl Shading {
    /// None for α = 1 (colours compared as they are).
    fn at(fit: Fit, rgb: &Tensor<4>, target: &Tensor<4>) -> Option<Self> {
        let alpha = fit.luminance_weight.clamp(0.0, 1.0);
        if alpha >= 1.0 {
            return None;
        }
        let ff = rgb.clone().powi_scalar(2).sum_dim(1).clamp_min(1e-20);
        let s = ((rgb.clone() * target.clone()).sum_dim(1) / ff.clone()).clamp_min(0.0);
        Some(Self {
            s,
            unit: rgb.clone() / ff.sqrt(),
            root_alpha: alpha.sqrt(),
        })
    }

    /// The residual (ŝ + √α·(1 − ŝ))·f − t: its part across f is −P⊥t, its part along f
    /// √α·(1 − ŝ)·f, so its squared norm is the error above.
    fn residual(&self, rgb: Tensor<4>, target: &Tensor<4>) -> Tensor<4> {
        let a = self.root_alpha;
        let blend = self.s.clone().mul_scalar(1.0 - a).add_scalar(a);
        rgb * blend - target.clone()
    }

    /// The residual's Jacobian from df/du = `j`, to first order in the fit's residual:
    /// √α·j + (1 − √α)·ŝ·P⊥j (the second term is the variable projection of the free shading).
    fn project(&self, j: Tensor<4>) -> Tensor<4> {
        let a = self.root_alpha;
        let along = (self.unit.clone() * j.clone()).sum_dim(1);
        let across = (j.clone() - self.unit.clone() * along) * self.s.clone();
        j.mul_scalar(a) + across.mul_scalar(1.0 - a)
    }
}

/// The residual of decoded `rgb` against `target` under `fit`, [N, 3, H, W] (f − t for α = 1).
pub fn residual(fit: Fit, rgb: Tensor<4>, target: &Tensor<4>) -> Tensor<4> {
    match Shading::at(fit, &rgb, target) {
        Some(sh) => sh.residual(rgb, target),
        None => rgb - target.clone(),
    }
}

/// `input` with both maps replaced and every other part detached.
pub fn with_maps(input: &DecoderInput, u_mel: Tensor<3>, u_blood: Tensor<3>) -> DecoderInput {
    DecoderInput {
        u_mel,
        u_blood,
        light_logits: input.light_logits.clone().map(|t| t.detach()),
        camera_logits: input.camera_logits.clone().map(|t| t.detach()),
        shading: input.shading.clone().map(|t| t.detach()),
        specular: input.specular.clone().map(|t| t.detach()),
    }
}

/// The decoder's per-pixel Jacobian w.r.t. (u_mel, u_blood) at `input`, whose decoded colour
/// is `base`: forward differences stepping into the table (down in its upper half, up in its
/// lower half). Each [N, 3, H, W]; nothing is differentiated.
pub fn map_jacobian(
    decoder: &Decoder,
    input: &DecoderInput,
    base: Tensor<4>,
) -> Result<(Tensor<4>, Tensor<4>)> {
    let (um, ub) = (input.u_mel.clone().detach(), input.u_blood.clone().detach());
    let [n, h, w] = um.dims();
    let dir = |u: &Tensor<3>| {
        u.clone()
            .lower_elem(0.5)
            .float()
            .mul_scalar(2.0)
            .sub_scalar(1.0)
            .mul_scalar(H)
    };
    let (sm, sb) = (dir(&um), dir(&ub));
    let shifted = |u_mel: Tensor<3>, u_blood: Tensor<3>| -> Result<Tensor<4>> {
        Ok(decoder
            .forward(with_maps(input, u_mel, u_blood))?
            .linear_srgb
            .detach())
    };
    let per_px = |t: Tensor<3>| t.reshape([n, 1, h, w]);
    let jm = (shifted(um.clone() + sm.clone(), ub.clone())? - base.clone()) / per_px(sm);
    let jb = (shifted(um, ub + sb.clone())? - base) / per_px(sb);
    Ok((jm, jb))
}

/// The per-pixel damped Gauss–Newton step (Δu_mel, Δu_blood), each [N, H, W], at `input`,
/// whose decoded colour is `base`: u − Δu moves towards `target` (under `fit`). `damping`
/// [N, 1, H, W] is λ relative to tr(JᵀJ)/2. Nothing here is differentiated.
pub fn gauss_newton_step(
    decoder: &Decoder,
    input: &DecoderInput,
    (base, target, mask): (Tensor<4>, Tensor<4>, Tensor<4>),
    damping: Tensor<4>,
    fit: Fit,
) -> Result<(Tensor<3>, Tensor<3>)> {
    let [n, h, w] = input.u_mel.dims();
    let base = base.detach();
    let (jm, jb) = map_jacobian(decoder, input, base.clone())?;
    let (jm, jb) = match Shading::at(fit, &base, &target) {
        Some(sh) => (sh.project(jm), sh.project(jb)),
        None => (jm, jb),
    };
    let r = residual(fit, base, &target) * mask;
    let a = jm.clone().powi_scalar(2).sum_dim(1);
    let b = (jm.clone() * jb.clone()).sum_dim(1);
    let d = jb.clone().powi_scalar(2).sum_dim(1);
    let lambda = (a.clone() + d.clone()).mul_scalar(0.5) * damping + 1e-20;
    let (a, d) = (a + lambda.clone(), d + lambda);
    let gm = (jm * r.clone()).sum_dim(1);
    let gb = (jb * r).sum_dim(1);
    let det = (a.clone() * d.clone() - b.clone().powi_scalar(2)).clamp_min(1e-30);
    let dm = (d * gm.clone() - b.clone() * gb.clone()) / det.clone();
    let db = (a * gb - b * gm) / det;
    Ok((dm.reshape([n, h, w]), db.reshape([n, h, w])))
}

/// `steps` Levenberg–Marquardt steps of every pixel's maps (under `fit`); returns the refined
/// input and its decoded output (the input itself, decoded, for `steps` = 0).
pub fn refine(
    decoder: &Decoder,
    input: DecoderInput,
    (target, mask): (Tensor<4>, Tensor<4>),
    steps: usize,
    fit: Fit,
) -> Result<(DecoderInput, DecoderOutput)> {
    let mut input = with_maps(
        &input,
        input.u_mel.clone().detach(),
        input.u_blood.clone().detach(),
    );
    let mut out = decoder.forward(input.clone())?;
    if steps == 0 {
        return Ok((input, out));
    }
    let target = target.detach();
    let err = |rgb: Tensor<4>| residual(fit, rgb, &target).powi_scalar(2).sum_dim(1);
    let mut rgb = out.linear_srgb.clone();
    let mut current = err(rgb.clone());
    let mut damping = current.zeros_like().add_scalar(1e-3);
    for _ in 0..steps {
        let (dm, db) = gauss_newton_step(
            decoder,
            &input,
            (rgb.clone(), target.clone(), mask.clone()),
            damping.clone(),
            fit,
        )?;
        let cm = (input.u_mel.clone() - dm).clamp(U_MIN, 1.0);
        let cb = (input.u_blood.clone() - db).clamp(U_MIN, 1.0);
        let cand = decoder.forward(with_maps(&input, cm.clone(), cb.clone()))?;
        let cand_err = err(cand.linear_srgb.clone());
        // 1 where the step lowered the pixel's error.
        let keep = cand_err.clone().lower(current.clone()).float();
        let [n, _, h, w] = keep.dims();
        let keep3 = keep.clone().reshape([n, h, w]);
        let blend = |new: Tensor<3>, old: Tensor<3>| old.clone() + (new - old) * keep3.clone();
        let u_mel = blend(cm, input.u_mel.clone());
        let u_blood = blend(cb, input.u_blood.clone());
        current = current.clone() + (cand_err - current) * keep.clone();
        rgb = rgb.clone() + (cand.linear_srgb - rgb) * keep.clone();
        // λ/3 where kept, 10λ where refused.
        damping = (damping.clone() * (keep.clone().mul_scalar(1.0 / 3.0 - 10.0).add_scalar(10.0)))
            .clamp(1e-9, 1e9);
        input = with_maps(&input, u_mel, u_blood);
    }
    out = decoder.forward(input.clone())?;
    Ok((input, out))
}
