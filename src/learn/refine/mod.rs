//! Per-pixel map refinement against the input (analysis by synthesis): the encoder's maps are
//! a starting point; a few Levenberg–Marquardt steps on each pixel's (u_mel, u_blood) make the
//! decoded colour match the albedo under the light and camera the encoder predicted. The light,
//! camera (and shading / specular) stay as predicted.
//!
//! Per pixel, with J = ∂rgb/∂(u_mel, u_blood) (3 × 2, forward differences, stepping into the
//! table) and r the colour residual: Δu = (JᵀJ + λ·tr(JᵀJ)/2·I)⁻¹ Jᵀr. A step is kept where it
//! lowers that pixel's squared error (then λ ← λ/3), else it is refused (λ ← 10λ).
//!
//! `maps`: those per-pixel steps. `scene`: the joint refinement of the maps with each image's light and camera, and the
//! coarse search over starting points that precedes it.

use burn::tensor::Tensor;

use crate::decoder::{Decoder, DecoderInput, DecoderOutput};
use crate::error::Result;
use crate::learn::refine::maps::refine;
use crate::learn::refine::scene::{refine_scene, search_scene};

pub mod maps;
pub mod scene;

/// How many refinement steps of each kind (see `ModelConfig::refine_steps`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Steps {
    pub scene: usize,
    pub maps: usize,
}

/// With `steps.scene` > 0: `search_scene`, then `steps.scene` joint steps (`refine_scene`);
/// then `steps.maps` maps-only steps (`refine`). The refined input and its decoded output.
pub fn refine_all(
    decoder: &Decoder,
    input: DecoderInput,
    target: Tensor<4>,
    mask: Tensor<4>,
    steps: Steps,
) -> Result<(DecoderInput, DecoderOutput)> {
    let scene_predicted = input.light_logits.is_some() || input.camera_logits.is_some();
    let input = if steps.scene > 0 && scene_predicted {
        let found = search_scene(decoder, input, target.clone(), mask.clone())?;
        refine_scene(decoder, found, target.clone(), mask.clone(), steps.scene)?.0
    } else {
        input
    };
    refine(decoder, input, target, mask, steps.maps)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::decoder::to_vec;
    use crate::scene::Scene;
    use burn::tensor::{Device, TensorData};
    use std::path::Path;

    fn t3(v: Vec<f32>, d: &Device) -> Tensor<3> {
        Tensor::from_data(TensorData::new(v, [1, 4, 4]), d)
    }

    /// Maps decoded under a known light and camera, refined from a flat start, come back.
    #[test]
    fn refinement_recovers_maps_under_a_known_light_and_camera() {
        let d = Device::flex();
        let scene = Scene::from_toml(
            "[light]\nmode = \"fixed\"\nilluminant = \"d65\"\n[camera]\nmode = \"fixed\"\nname = \"Canon 40D\"\n",
            Path::new("known.toml"),
        )
        .unwrap();
        let dec = Decoder::new(&scene, &d).unwrap();
        let um: Vec<f32> = (0..16).map(|k| 0.2 + 0.05 * k as f32).collect();
        let ub: Vec<f32> = (0..16).map(|k| 0.9 - 0.04 * k as f32).collect();
        let input = |m: Tensor<3>, b: Tensor<3>| DecoderInput {
            u_mel: m,
            u_blood: b,
            light_logits: None,
            camera_logits: None,
            shading: None,
            specular: None,
        };
        let target = dec
            .forward(input(t3(um.clone(), &d), t3(ub.clone(), &d)))
            .unwrap()
            .linear_srgb;
        let mask = Tensor::<4>::ones([1, 1, 4, 4], &d);
        let flat = || t3(vec![0.5; 16], &d);
        let start = dec.forward(input(flat(), flat())).unwrap().linear_srgb;
        let (got, out) = refine(
            &dec,
            input(flat(), flat()),
            target.clone(),
            mask.clone(),
            30,
        )
        .unwrap();
        let (gm, gb) = (to_vec(got.u_mel), to_vec(got.u_blood));
        for k in 0..16 {
            assert!(
                (gm[k] - um[k]).abs() < 1e-3,
                "u_mel {k}: {} vs {}",
                gm[k],
                um[k]
            );
            assert!(
                (gb[k] - ub[k]).abs() < 2e-3,
                "u_blood {k}: {} vs {}",
                gb[k],
                ub[k]
            );
        }
        let sse = |a: Tensor<4>| to_vec((a - target.clone()).powi_scalar(2).sum())[0];
        assert!(sse(out.linear_srgb) < 1e-3 * sse(start));
    }

    /// An albedo decoded under one light and camera, fitted from another guess: the search and
    /// joint steps bring the colour error down by orders of magnitude and never raise it.
    #[test]
    fn scene_refinement_fits_an_unknown_light_and_camera() {
        let d = Device::flex();
        let dec = Decoder::new(&Scene::default(), &d).unwrap();
        let maps = |base: f32, step: f32| t3((0..16).map(|k| base + step * k as f32).collect(), &d);
        let mut light = vec![0f32; 15];
        light[3] = 3.0; // F2-dominant
        let logits = |v: Vec<f32>, w: usize| Tensor::<2>::from_data(TensorData::new(v, [1, w]), &d);
        let truth = DecoderInput {
            u_mel: maps(0.2, 0.04),
            u_blood: maps(0.9, -0.03),
            light_logits: Some(logits(light, 15)),
            camera_logits: Some(logits(vec![0.7, -0.7], 2)),
            shading: None,
            specular: None,
        };
        let target = dec.forward(truth).unwrap().linear_srgb;
        let mask = Tensor::<4>::ones([1, 1, 4, 4], &d);
        let guess = || DecoderInput {
            u_mel: t3(vec![0.5; 16], &d),
            u_blood: t3(vec![0.5; 16], &d),
            light_logits: Some(Tensor::zeros([1, 15], &d)),
            camera_logits: Some(Tensor::zeros([1, 2], &d)),
            shading: None,
            specular: None,
        };
        let sse = |rgb: Tensor<4>| to_vec((rgb - target.clone()).powi_scalar(2).sum())[0];
        let (_, maps_only) = refine_all(
            &dec,
            guess(),
            target.clone(),
            mask.clone(),
            Steps { scene: 0, maps: 10 },
        )
        .unwrap();
        let (_, joint) = refine_all(
            &dec,
            guess(),
            target.clone(),
            mask,
            Steps {
                scene: 10,
                maps: 10,
            },
        )
        .unwrap();
        let (a, b) = (sse(maps_only.linear_srgb), sse(joint.linear_srgb));
        assert!(b.is_finite() && b < 1e-2 * a, "joint {b} vs maps only {a}");
    }

    /// No step is kept that raises a pixel's error, and zero steps change nothing.
    #[test]
    fn refinement_never_raises_a_pixels_error() {
        let d = Device::flex();
        let dec = Decoder::new(&Scene::default(), &d).unwrap();
        let input = || DecoderInput {
            u_mel: t3((0..16).map(|k| 0.1 + 0.05 * k as f32).collect(), &d),
            u_blood: t3(vec![0.6; 16], &d),
            light_logits: Some(Tensor::zeros([1, 15], &d)),
            camera_logits: Some(Tensor::zeros([1, 2], &d)),
            shading: None,
            specular: None,
        };
        // A target no maps can match exactly: saturated, black and grey pixels.
        let v: Vec<f32> = (0..48).map(|k| [1.0, 0.0, 0.3][k % 3]).collect();
        let target = Tensor::<4>::from_data(TensorData::new(v, [1, 3, 4, 4]), &d);
        let mask = Tensor::<4>::ones([1, 1, 4, 4], &d);
        let per_px = |rgb: Tensor<4>| to_vec((rgb - target.clone()).powi_scalar(2).sum_dim(1));
        let (_, before) = refine(&dec, input(), target.clone(), mask.clone(), 0).unwrap();
        let (_, after) = refine(&dec, input(), target.clone(), mask, 8).unwrap();
        let (b, a) = (per_px(before.linear_srgb), per_px(after.linear_srgb));
        for k in 0..16 {
            assert!(
                a[k].is_finite() && a[k] <= b[k] * (1.0 + 1e-5),
                "pixel {k}: {} > {}",
                a[k],
                b[k]
            );
        }
    }
}
