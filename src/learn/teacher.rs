//! Physics-only supervision: the decoder is the teacher. Smooth (u_mel, u_blood) maps, and
//! lights and cameras where the scene predicts them, are drawn from the model's priors and
//! decoded; the encoder is trained to invert them (`OptimConfig::physics_epochs`,
//! `w_physics`). Blood is then learned at melanin's rate, whatever the size of its colour
//! Jacobian. No dataset truth is read: only the batch's masks shape the drawn images.
//!
//! The priors: per image a base u uniform in [0.1, 1] for each map, three random plane waves
//! (0.5–3 cycles per image, summed amplitude up to 0.15) and independent per-pixel jitter of
//! ±0.06 (so every (u_mel, u_blood) pair is seen, not just those a face's fields correlate);
//! the light as `simulate` draws it (A, a daylight or an F lamp dominant by logit 3, the rest
//! 0.5·N(0, 1), CCT uniform in 4000–25 000 K); the camera b uniform in [-2, 2]².

use burn::tensor::activation::{log_softmax, sigmoid, softmax};
use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::decoder::{Decoder, DecoderInput, logit};
use crate::error::Result;
use crate::learn::loss::truth_term;
use crate::learn::model::{EncoderOutput, PixelBranch, condition};
use crate::physics::light::{CCT_MIN_K, CCT_SPAN_K, N_ILLUMINANTS, N_LIGHT_PARAMS};
use crate::physics::skin::U_MIN;
use crate::scene::Mode;
use crate::simulate::normal;

/// A drawn batch: the decoded images (masked), and what made them.
pub struct Lesson {
    pub x: Tensor<4>,
    pub mask: Tensor<4>,
    pub truth: DecoderInput,
}

/// One map of `n` images, `size`² pixels, from the prior.
fn draw_maps(rng: &mut ChaCha8Rng, n: usize, size: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(n * size * size);
    for _ in 0..n {
        let base: f64 = rng.random_range(0.1..1.0);
        let amp: f64 = rng.random_range(0.0..0.15);
        let waves: Vec<(f64, f64, f64, f64)> = (0..3)
            .map(|_| {
                let f: f64 = rng.random_range(0.5..3.0);
                let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                (
                    f * a.cos(),
                    f * a.sin(),
                    rng.random_range(0.0..std::f64::consts::TAU),
                    amp / 3.0,
                )
            })
            .collect();
        for yi in 0..size {
            for xi in 0..size {
                let (x, y) = (xi as f64 / size as f64, yi as f64 / size as f64);
                let smooth: f64 = waves
                    .iter()
                    .map(|&(fx, fy, ph, a)| {
                        a * (std::f64::consts::TAU * (fx * x + fy * y) + ph).cos()
                    })
                    .sum();
                let jitter: f64 = rng.random_range(-0.06..0.06);
                out.push((base + smooth + jitter).clamp(U_MIN + 0.01, 1.0) as f32);
            }
        }
    }
    out
}

/// Light logits [n, 15] as `simulate` draws lights.
fn draw_light(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    let mut out = vec![0f32; n * N_LIGHT_PARAMS];
    for i in 0..n {
        let dominant = match rng.random_range(0..3) {
            0 => 0,
            1 => 1,
            _ => rng.random_range(2..N_ILLUMINANTS),
        };
        for k in 0..N_ILLUMINANTS {
            let z = 0.5 * normal(rng) + if k == dominant { 3.0 } else { 0.0 };
            out[i * N_LIGHT_PARAMS + k] = z as f32;
        }
        let cct: f64 = rng.random_range(4000.0..25000.0);
        out[i * N_LIGHT_PARAMS + N_ILLUMINANTS] = logit((cct - CCT_MIN_K) / CCT_SPAN_K);
    }
    out
}

/// Camera logits [n, 2]: b uniform in [-2, 2]².
fn draw_camera(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    (0..2 * n)
        .map(|_| logit((rng.random_range(-2.0..2.0) + 3.0) / 6.0))
        .collect()
}

/// The lesson of maps `u_mel`, `u_blood` [N, H, W]: the light and camera the scene predicts
/// drawn from `rng` (light first), decoded, masked.
fn teach(
    decoder: &Decoder,
    rng: &mut ChaCha8Rng,
    (u_mel, u_blood): (Tensor<3>, Tensor<3>),
    mask: Tensor<4>,
) -> Result<Lesson> {
    let n = mask.dims()[0];
    let device: Device = mask.device();
    let scene = &decoder.scene;
    let light_logits = (scene.light.mode == Mode::Predicted).then(|| {
        Tensor::<2>::from_data(
            TensorData::new(draw_light(rng, n), [n, N_LIGHT_PARAMS]),
            &device,
        )
    });
    let camera_logits = (scene.camera.mode == Mode::Predicted)
        .then(|| Tensor::<2>::from_data(TensorData::new(draw_camera(rng, n), [n, 2]), &device));
    let truth = DecoderInput {
        u_mel,
        u_blood,
        light_logits,
        camera_logits,
        shading: None,
        specular: None,
    };
    let x = decoder.forward(truth.clone())?.linear_srgb.detach() * mask.clone();
    Ok(Lesson { x, mask, truth })
}

/// Draw and decode a batch shaped like `mask` ([N, 1, H, W]), from stream `stream` of `seed`.
pub fn lesson(decoder: &Decoder, mask: Tensor<4>, seed: u64, stream: u64) -> Result<Lesson> {
    let [n, _, h, w] = mask.dims();
    let device: Device = mask.device();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0074_6561_6368_6572);
    rng.set_stream(stream);
    let maps = |rng: &mut ChaCha8Rng| {
        Tensor::<3>::from_data(TensorData::new(draw_maps(rng, n, h), [n, h, w]), &device)
    };
    let u_mel = maps(&mut rng);
    let u_blood = maps(&mut rng);
    teach(decoder, &mut rng, (u_mel, u_blood), mask)
}

/// Images and pixels a side of a pixel lesson.
pub const PIXEL_LESSON: (usize, usize) = (32, 32);

/// A lesson for the per-pixel branch alone: `PIXEL_LESSON` images, each under its own light
/// and camera from the priors, every pixel's (u_mel, u_blood) drawn independently and
/// uniformly in [0.05, 1]² (the whole table a face may use).
pub fn pixel_lesson(decoder: &Decoder, seed: u64, stream: u64, device: &Device) -> Result<Lesson> {
    let (n, side) = PIXEL_LESSON;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7069_7865_6c73);
    rng.set_stream(stream);
    let uniform = |rng: &mut ChaCha8Rng| {
        let v: Vec<f32> = (0..n * side * side)
            .map(|_| rng.random_range(0.05f32..1.0))
            .collect();
        Tensor::<3>::from_data(TensorData::new(v, [n, side, side]), device)
    };
    let u_mel = uniform(&mut rng);
    let u_blood = uniform(&mut rng);
    let mask = Tensor::<4>::ones([n, 1, side, side], device);
    teach(decoder, &mut rng, (u_mel, u_blood), mask)
}

/// The per-pixel branch's mean squared table-coordinate error on a pixel lesson, conditioned
/// on the lesson's true light and camera logits.
pub fn pixel_term(branch: &PixelBranch, lesson: &Lesson) -> Tensor<1> {
    let t = &lesson.truth;
    let logits = branch.forward(
        lesson.x.clone(),
        condition(&t.light_logits, &t.camera_logits),
    );
    let [n, _, h, w] = logits.dims();
    let map =
        |i: usize| DecoderInput::u_from_logits(logits.clone().narrow(1, i, 1).reshape([n, h, w]));
    ((map(0) - t.u_mel.clone()).powi_scalar(2) + (map(1) - t.u_blood.clone()).powi_scalar(2)).mean()
}

/// The encoder's error on a lesson: the maps' mean squared table-coordinate error over the
/// masked pixels (`truth_term`), plus for predicted heads KL(w_true ‖ w_pred) of the mixture
/// weights, the CCT's sigmoid-coordinate error weighted by the daylight share, and the camera
/// weights' sigmoid-coordinate error (b/6), each averaged over the batch.
pub fn lesson_term(enc: &EncoderOutput, lesson: &Lesson) -> Tensor<1> {
    let t = &lesson.truth;
    let mut total = truth_term(
        &enc.decoder_input(),
        (t.u_mel.clone(), t.u_blood.clone()),
        lesson.mask.clone(),
    );
    if let (Some(z), Some(zt)) = (&enc.light_logits, &t.light_logits) {
        let n = z.dims()[0] as f64;
        let wt = softmax(zt.clone().narrow(1, 0, N_ILLUMINANTS), 1);
        let log_p = log_softmax(z.clone().narrow(1, 0, N_ILLUMINANTS), 1);
        let kl = (wt.clone() * (wt.clone().clamp_min(1e-12).log() - log_p)).sum();
        let cct = sigmoid(z.clone().narrow(1, N_ILLUMINANTS, 1));
        let cct_t = sigmoid(zt.clone().narrow(1, N_ILLUMINANTS, 1));
        let cct_err = ((cct - cct_t).powi_scalar(2) * wt.narrow(1, 1, 1)).sum();
        total = total + (kl + cct_err).div_scalar(n);
    }
    if let (Some(z), Some(zt)) = (&enc.camera_logits, &t.camera_logits) {
        let n = z.dims()[0] as f64;
        let err = (sigmoid(z.clone()) - sigmoid(zt.clone()))
            .powi_scalar(2)
            .sum();
        total = total + err.div_scalar(n);
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    /// Lessons are deterministic in (seed, stream), differ across streams, stay inside the
    /// table and decode to finite colours inside the mask and zero outside it.
    #[test]
    fn lessons_are_seeded_bounded_and_masked() {
        let d = Device::flex();
        let dec = Decoder::new(&Scene::default(), &d).unwrap();
        let mut m = vec![1f32; 2 * 8 * 8];
        m[5] = 0.0;
        let mask = Tensor::<4>::from_data(TensorData::new(m, [2, 1, 8, 8]), &d);
        let a = lesson(&dec, mask.clone(), 3, 7).unwrap();
        let b = lesson(&dec, mask.clone(), 3, 7).unwrap();
        let c = lesson(&dec, mask, 3, 8).unwrap();
        let (xa, xb, xc) = (
            crate::decoder::to_vec(a.x.clone()),
            crate::decoder::to_vec(b.x),
            crate::decoder::to_vec(c.x),
        );
        assert_eq!(xa, xb);
        assert_ne!(xa, xc);
        assert!(xa.iter().all(|v| v.is_finite() && *v >= 0.0));
        assert_eq!(xa[5], 0.0, "masked pixel");
        let u = crate::decoder::to_vec(a.truth.u_blood);
        assert!(u.iter().all(|&v| (U_MIN as f32..=1.0).contains(&v)));
        assert!(a.truth.light_logits.is_some() && a.truth.camera_logits.is_some());
    }
}
