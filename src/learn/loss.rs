//! The training loss (`OptimConfig` chooses the terms):
//!
//! Loss = w_appearance · Σ_masked (decoded − input)² (linear RGB in [0, 1], summed over the
//! masked pixels and 3 channels of each image, averaged over the batch: the scale the paper's
//! w1 = 1e-3 is applied to here) + w_camera_prior · ‖b‖² (averaged over the batch)
//! [+ w_specular · Σ|specular| in a photo scene], and the opt-in terms: the Gauss–Newton map
//! term and the simulated-truth terms.

use burn::tensor::Tensor;

use crate::decoder::{Decoder, DecoderInput, DecoderOutput};
use crate::error::Result;
use crate::learn::config::{Appearance, OptimConfig};

/// The loss terms of one batch.
pub struct Loss {
    pub total: Tensor<1>,
    pub appearance: Tensor<1>,
}

pub fn loss(
    cfg: &OptimConfig,
    decoded: &DecoderOutput,
    target: Tensor<4>,
    mask: Tensor<4>,
) -> Loss {
    let n = target.dims()[0];
    let diff = (decoded.linear_srgb.clone() - target.clone()) * mask.clone();
    let per_image = diff.powi_scalar(2).sum_dims(&[1, 2, 3]); // [N, 1, 1, 1]
    let per_image = match cfg.appearance {
        Appearance::L2 => per_image,
        Appearance::RelativeL2 => {
            let energy = (target * mask.clone()).powi_scalar(2).sum_dims(&[1, 2, 3]);
            let count = mask.sum_dims(&[1, 2, 3]).mul_scalar(3.0).clamp_min(1.0);
            per_image / (energy / count).add_scalar(1e-6)
        }
    };
    let appearance = per_image.sum().div_scalar(n as f64);
    let n = n as f64;
    let mut total = appearance.clone().mul_scalar(cfg.w_appearance);
    if let Some(b) = &decoded.b {
        total = total
            + b.clone()
                .powi_scalar(2)
                .sum()
                .div_scalar(n)
                .mul_scalar(cfg.w_camera_prior);
    }
    if let Some(s) = &decoded.specular {
        total = total
            + s.clone()
                .abs()
                .sum()
                .div_scalar(n)
                .mul_scalar(cfg.w_specular);
    }
    Loss { total, appearance }
}

/// Mean over masked pixels of the squared table-coordinate error of both maps.
pub fn truth_term(
    input: &DecoderInput,
    truth: (Tensor<3>, Tensor<3>),
    mask: Tensor<4>,
) -> Tensor<1> {
    let [n, _, h, w] = mask.dims();
    let mask = mask.reshape([n, h, w]);
    let err = (input.u_mel.clone() - truth.0).powi_scalar(2)
        + (input.u_blood.clone() - truth.1).powi_scalar(2);
    (err * mask.clone()).sum() / mask.sum().clamp_min(1.0)
}

/// The light and camera heads against the simulated truth, averaged over the batch:
/// KL(w_true ‖ w_pred) of the mixture weights + w_D,true·((T − T_true)/21 000 K)² (the CCT
/// matters as much as daylight is in the mix) + Σ((b − b_true)/6)² where the camera is the PCA
/// model. Terms for a fixed light or camera are absent.
pub fn param_truth_term(
    enc: &crate::learn::model::EncoderOutput,
    dec: &DecoderOutput,
    truth: &crate::learn::data::ParamTruth,
) -> Option<Tensor<1>> {
    use crate::physics::light::{CCT_SPAN_K, N_ILLUMINANTS};
    use burn::tensor::activation::log_softmax;
    let mut total: Option<Tensor<1>> = None;
    let mut add = |t: Tensor<1>| {
        total = Some(match total.take() {
            Some(s) => s + t,
            None => t,
        })
    };
    if let (Some(z), Some(cct)) = (&enc.light_logits, &dec.cct) {
        let n = z.dims()[0] as f64;
        let w = truth.light_weights.clone();
        let log_p = log_softmax(z.clone().narrow(1, 0, N_ILLUMINANTS), 1);
        let kl = (w.clone() * (w.clone().clamp_min(1e-12).log() - log_p)).sum();
        let w_d = w.narrow(1, 1, 1);
        let cct_err = (((cct.clone() - truth.cct_k.clone()).div_scalar(CCT_SPAN_K)).powi_scalar(2)
            * w_d)
            .sum();
        add((kl + cct_err).div_scalar(n));
    }
    if let Some(b) = &dec.b {
        let n = b.dims()[0] as f64;
        let err = ((b.clone() - truth.camera_b.clone()).div_scalar(6.0)).powi_scalar(2)
            * truth.has_b.clone();
        add(err.sum().div_scalar(n));
    }
    total
}

/// Σ_pixels ‖Δu‖² / N, Δu = (JᵀJ + λI)⁻¹Jᵀr per pixel (see `OptimConfig::w_gauss_newton`).
pub fn gauss_newton_term(
    decoder: &Decoder,
    enc: &crate::learn::model::EncoderOutput,
    decoded: &DecoderOutput,
    target: Tensor<4>,
    mask: Tensor<4>,
) -> Result<Tensor<1>> {
    let input = enc.decoder_input();
    let n = target.dims()[0];
    let h = 1e-3;
    let (um, ub) = (input.u_mel.clone().detach(), input.u_blood.clone().detach());
    let shifted = |dm: f64, db: f64| -> Result<Tensor<4>> {
        Ok(decoder
            .forward(DecoderInput {
                u_mel: um.clone().add_scalar(dm),
                u_blood: ub.clone().add_scalar(db),
                light_logits: input.light_logits.clone().map(|t| t.detach()),
                camera_logits: input.camera_logits.clone().map(|t| t.detach()),
                shading: input.shading.clone().map(|t| t.detach()),
                specular: input.specular.clone().map(|t| t.detach()),
            })?
            .linear_srgb
            .detach())
    };
    let base = decoded.linear_srgb.clone().detach();
    // One-sided differences, stepping inwards at the table's upper edge.
    let jm = (shifted(-h, 0.0)? - base.clone()).div_scalar(-h);
    let jb = (shifted(0.0, -h)? - base).div_scalar(-h);
    let r = (decoded.linear_srgb.clone() - target) * mask.clone();
    let a = jm.clone().powi_scalar(2).sum_dim(1);
    let b = (jm.clone() * jb.clone()).sum_dim(1);
    let d = jb.clone().powi_scalar(2).sum_dim(1);
    let lambda = (a.clone() + d.clone()).mul_scalar(1e-3).add_scalar(1e-12);
    let (a, d) = (a + lambda.clone(), d + lambda);
    let gm = (jm * r.clone()).sum_dim(1);
    let gb = (jb * r).sum_dim(1);
    let det = a.clone() * d.clone() - b.clone().powi_scalar(2);
    let dm = (d * gm.clone() - b.clone() * gb.clone()) / det.clone();
    let db = (a * gb - b * gm) / det;
    Ok(((dm.powi_scalar(2) + db.powi_scalar(2)) * mask)
        .sum()
        .div_scalar(n as f64))
}
