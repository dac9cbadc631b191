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
pub use crate::learn::refine::maps::Fit;
use crate::learn::refine::maps::refine;
pub use crate::learn::refine::scene::Search;
use crate::learn::refine::scene::{refine_scene, search_scene};

pub mod maps;
pub mod scene;

/// How many refinement steps of each kind (see `ModelConfig::refine_steps`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Steps {
    pub scene: usize,
    pub maps: usize,
    /// The coarse light and camera search that comes before the `scene` steps.
    pub search: Search,
    /// How the final per-pixel map steps compare colours (`Fit::luminance_weight`; the light
    /// and camera fit always compares them as they are) and the camera prior: the paper's L2
    /// alone by default; `synthesize --photo` and `decompose --luminance-weight` set them.
    pub fit: Fit,
}

/// Maps-only steps at full resolution after a subsampled light and camera fit, at least: the
/// encoder's maps were predicted under another light and camera.
const MIN_MAP_STEPS_AFTER_SUBSAMPLED_FIT: usize = 5;

/// Every `stride`-th pixel of each per-pixel part of `input` (from pixel `stride / 2`), the
/// global parts as they are.
fn subsample_input(input: &DecoderInput, idx: &Tensor<1, burn::tensor::Int>) -> DecoderInput {
    let sub3 = |t: &Tensor<3>| t.clone().select(1, idx.clone()).select(2, idx.clone());
    DecoderInput {
        u_mel: sub3(&input.u_mel),
        u_blood: sub3(&input.u_blood),
        light_logits: input.light_logits.clone(),
        camera_logits: input.camera_logits.clone(),
        shading: input.shading.as_ref().map(sub3),
        specular: input.specular.as_ref().map(sub3),
    }
}

/// Each image's camera prior weight for a fit on `fitted` (its mask, maybe subsampled) of an
/// image whose full mask is `full`: `fit.camera_prior` times the share of its masked pixels the
/// fit sees (so the prior weighs against the colour error as over the whole image). Empty
/// without a prior.
fn prior_weights(fit: Fit, fitted: &Tensor<4>, full: &Tensor<4>) -> Vec<f64> {
    if fit.camera_prior <= 0.0 {
        return Vec::new();
    }
    let count = |m: &Tensor<4>| crate::decoder::to_vec(m.clone().sum_dims(&[1, 2, 3]));
    count(fitted)
        .iter()
        .zip(count(full))
        .map(|(&a, b)| {
            if b > 0.0 {
                fit.camera_prior * a as f64 / b as f64
            } else {
                0.0
            }
        })
        .collect()
}

/// The light and camera `search_scene` and `steps.scene` joint steps find, on a subsample of
/// the pixels (`Search::stride`); the returned input has the full-resolution maps of `input`
/// with the found light and camera, and how many subsampled pixels a side the fit used.
fn fit_scene(
    decoder: &Decoder,
    input: DecoderInput,
    target: &Tensor<4>,
    mask: &Tensor<4>,
    steps: Steps,
) -> Result<(DecoderInput, usize)> {
    let [_, _, h, w] = target.dims();
    let stride = steps.search.stride.min(h.min(w) / 16).max(1);
    if stride == 1 {
        let prior = prior_weights(steps.fit, mask, mask);
        let found = search_scene(
            decoder,
            input,
            target.clone(),
            mask.clone(),
            steps.search,
            &prior,
        )?;
        let fitted = refine_scene(
            decoder,
            found,
            target.clone(),
            mask.clone(),
            steps.scene,
            &prior,
        )?;
        return Ok((fitted.0, 1));
    }
    let side = h.min(w).div_ceil(stride);
    let offsets: Vec<i64> = (0..side)
        .map(|i| (i * stride + stride / 2) as i64)
        .collect();
    let idx = Tensor::<1, burn::tensor::Int>::from_data(
        burn::tensor::TensorData::new(offsets, [side]),
        &target.device(),
    );
    let sub4 = |t: &Tensor<4>| t.clone().select(2, idx.clone()).select(3, idx.clone());
    let (sub_target, sub_mask) = (sub4(target), sub4(mask));
    let prior = prior_weights(steps.fit, &sub_mask, mask);
    let sub = subsample_input(&input, &idx);
    let found = search_scene(
        decoder,
        sub,
        sub_target.clone(),
        sub_mask.clone(),
        steps.search,
        &prior,
    )?;
    let fitted = refine_scene(decoder, found, sub_target, sub_mask, steps.scene, &prior)?.0;
    Ok((
        DecoderInput {
            light_logits: fitted.light_logits,
            camera_logits: fitted.camera_logits,
            ..input
        },
        stride,
    ))
}

/// With `steps.scene` > 0: `search_scene`, then `steps.scene` joint steps (`refine_scene`),
/// on a subsample of the pixels (`Search::stride`); then `steps.maps` maps-only steps
/// (`refine`) at full resolution. The refined input and its decoded output.
pub fn refine_all(
    decoder: &Decoder,
    input: DecoderInput,
    target: Tensor<4>,
    mask: Tensor<4>,
    steps: Steps,
) -> Result<(DecoderInput, DecoderOutput)> {
    let scene_predicted = input.light_logits.is_some() || input.camera_logits.is_some();
    let (input, map_steps) = if steps.scene > 0 && scene_predicted {
        let (found, stride) = fit_scene(decoder, input, &target, &mask, steps)?;
        let min = if stride > 1 {
            MIN_MAP_STEPS_AFTER_SUBSAMPLED_FIT
        } else {
            0
        };
        (found, steps.maps.max(min))
    } else {
        (input, steps.maps)
    };
    refine(decoder, input, (target, mask), map_steps, steps.fit)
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

    /// A decoder whose light and camera are fixed and known (D65, the Canon 40D).
    fn known_decoder(d: &Device) -> Decoder {
        let scene = Scene::from_toml(
            "[light]\nmode = \"fixed\"\nilluminant = \"d65\"\n[camera]\nmode = \"fixed\"\nname = \"Canon 40D\"\n",
            Path::new("known.toml"),
        )
        .unwrap();
        Decoder::new(&scene, d).unwrap()
    }

    /// Maps decoded under a known light and camera, refined from a flat start, come back.
    #[test]
    fn refinement_recovers_maps_under_a_known_light_and_camera() {
        let d = Device::flex();
        let dec = known_decoder(&d);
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
            (target.clone(), mask.clone()),
            30,
            Fit::default(),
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
            Steps {
                scene: 0,
                maps: 10,
                ..Steps::default()
            },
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
                ..Steps::default()
            },
        )
        .unwrap();
        let (a, b) = (sse(maps_only.linear_srgb), sse(joint.linear_srgb));
        assert!(b.is_finite() && b < 1e-2 * a, "joint {b} vs maps only {a}");
    }

    /// A camera far from the PCA mean (b ≈ (2.2, −2.2)), fitted from the mean with and
    /// without the camera prior: with a strong prior the fitted |b| is smaller, and the fit
    /// (its maps and the logits' normal equations with the prior's terms) stays finite.
    #[test]
    fn the_camera_prior_pulls_the_fitted_camera_towards_the_mean() {
        let d = Device::flex();
        let dec = Decoder::new(&Scene::default(), &d).unwrap();
        let maps = |base: f32, step: f32| t3((0..16).map(|k| base + step * k as f32).collect(), &d);
        let logits = |v: Vec<f32>, w: usize| Tensor::<2>::from_data(TensorData::new(v, [1, w]), &d);
        let mut light = vec![0f32; 15];
        light[1] = 3.0;
        let truth = DecoderInput {
            u_mel: maps(0.2, 0.04),
            u_blood: maps(0.9, -0.03),
            light_logits: Some(logits(light.clone(), 15)),
            camera_logits: Some(logits(vec![2.5, -2.5], 2)),
            shading: None,
            specular: None,
        };
        let target = dec.forward(truth).unwrap().linear_srgb;
        let mask = Tensor::<4>::ones([1, 1, 4, 4], &d);
        let fitted_b = |camera_prior: f64| {
            let guess = DecoderInput {
                u_mel: t3(vec![0.5; 16], &d),
                u_blood: t3(vec![0.5; 16], &d),
                light_logits: Some(logits(light.clone(), 15)),
                camera_logits: Some(Tensor::zeros([1, 2], &d)),
                shading: None,
                specular: None,
            };
            let steps = Steps {
                scene: 10,
                maps: 5,
                fit: Fit {
                    camera_prior,
                    ..Fit::default()
                },
                ..Steps::default()
            };
            let (got, out) = refine_all(&dec, guess, target.clone(), mask.clone(), steps).unwrap();
            assert!(to_vec(out.linear_srgb).iter().all(|v| v.is_finite()));
            assert!(to_vec(got.u_blood).iter().all(|v| v.is_finite()));
            let b = to_vec(out.b.expect("a PCA camera"));
            (b[0] as f64).hypot(b[1] as f64)
        };
        let (free, held) = (fitted_b(0.0), fitted_b(1e3));
        assert!(
            held.is_finite() && held < 0.5 * free,
            "|b| {held} with the prior, {free} without"
        );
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
        // A target no maps can match exactly: saturated, black and grey pixels, one pixel
        // black in all three channels, one masked out.
        let mut v: Vec<f32> = (0..48).map(|k| [1.0, 0.0, 0.3][k % 3]).collect();
        for c in 0..3 {
            v[c * 16 + 5] = 0.0;
        }
        let target = Tensor::<4>::from_data(TensorData::new(v, [1, 3, 4, 4]), &d);
        let mut m = vec![1f32; 16];
        m[9] = 0.0;
        let mask = Tensor::<4>::from_data(TensorData::new(m, [1, 1, 4, 4]), &d);
        // The paper's L2, a partly free and a free shading.
        for luminance_weight in [1.0, 0.3, 0.0] {
            let fit = Fit {
                luminance_weight,
                ..Fit::default()
            };
            let per_px = |rgb: Tensor<4>| {
                to_vec(maps::residual(fit, rgb, &target).powi_scalar(2).sum_dim(1))
            };
            let (_, before) =
                refine(&dec, input(), (target.clone(), mask.clone()), 0, fit).unwrap();
            let (got, after) =
                refine(&dec, input(), (target.clone(), mask.clone()), 8, fit).unwrap();
            let (b, a) = (per_px(before.linear_srgb), per_px(after.linear_srgb));
            for k in 0..16 {
                assert!(
                    a[k].is_finite() && a[k] <= b[k] * (1.0 + 1e-5),
                    "α {luminance_weight}, pixel {k}: {} > {}",
                    a[k],
                    b[k]
                );
            }
            let (um, ub) = (to_vec(got.u_mel), to_vec(got.u_blood));
            assert!(
                um.iter()
                    .chain(&ub)
                    .all(|u| u.is_finite() && (0.0..=1.0).contains(u))
            );
        }
    }

    /// Maps decoded under a known light and camera, then shaded by a grey factor that varies
    /// from pixel to pixel (0.6 to 1.4, as a photo's leftover shading): a free-shading fit
    /// (`luminance_weight` 0) recovers the maps from a flat start; the paper's L2 takes the
    /// shading for pigment.
    #[test]
    fn a_free_shading_fit_recovers_maps_under_a_per_pixel_shading() {
        let d = Device::flex();
        let dec = known_decoder(&d);
        let um: Vec<f32> = (0..16).map(|k| 0.2 + 0.04 * k as f32).collect();
        let ub: Vec<f32> = (0..16).map(|k| 0.9 - 0.04 * k as f32).collect();
        let input = |m: Vec<f32>, b: Vec<f32>| DecoderInput {
            u_mel: t3(m, &d),
            u_blood: t3(b, &d),
            light_logits: None,
            camera_logits: None,
            shading: None,
            specular: None,
        };
        let albedo = dec
            .forward(input(um.clone(), ub.clone()))
            .unwrap()
            .linear_srgb;
        let shade: Vec<f32> = (0..16)
            .map(|k| 0.6 + 0.8 * ((k * 7) % 16) as f32 / 15.0)
            .collect();
        let shade = Tensor::<4>::from_data(TensorData::new(shade, [1, 1, 4, 4]), &d);
        let target = albedo * shade;
        let mask = Tensor::<4>::ones([1, 1, 4, 4], &d);
        let worst = |luminance_weight: f64| {
            let fit = Fit {
                luminance_weight,
                ..Fit::default()
            };
            let flat = || vec![0.5; 16];
            let (got, _) = refine(
                &dec,
                input(flat(), flat()),
                (target.clone(), mask.clone()),
                40,
                fit,
            )
            .unwrap();
            let (gm, gb) = (to_vec(got.u_mel), to_vec(got.u_blood));
            (0..16).fold((0f32, 0f32), |(a, b), k| {
                (a.max((gm[k] - um[k]).abs()), b.max((gb[k] - ub[k]).abs()))
            })
        };
        let (mel_free, blood_free) = worst(0.0);
        assert!(
            mel_free < 1e-4 && blood_free < 1e-4,
            "free shading: worst u_mel error {mel_free}, u_blood {blood_free}"
        );
        let (mel_l2, blood_l2) = worst(1.0);
        assert!(
            mel_l2.max(blood_l2) > 0.05,
            "the L2 fit should take the shading for pigment: {mel_l2}, {blood_l2}"
        );
    }

    /// The light and camera fitted on every 2nd pixel of a 32² image (`Search::stride`), the
    /// maps then at full resolution: the fit reproduces the image far better than the maps
    /// alone under the wrong guess, and its masked pixels and values stay finite.
    #[test]
    fn a_subsampled_scene_fit_recovers_the_full_image() {
        let d = Device::flex();
        let dec = Decoder::new(&Scene::default(), &d).unwrap();
        let side = 32;
        let n = side * side;
        let field = |a: f32, b: f32| {
            let v: Vec<f32> = (0..n)
                .map(|k| a + b * ((k % side) as f32 / side as f32 + (k / side) as f32 / 64.0))
                .collect();
            Tensor::<3>::from_data(TensorData::new(v, [1, side, side]), &d)
        };
        let mut light = vec![0f32; 15];
        light[0] = 3.0; // A-dominant
        let logits = |v: Vec<f32>, w: usize| Tensor::<2>::from_data(TensorData::new(v, [1, w]), &d);
        let truth = DecoderInput {
            u_mel: field(0.3, 0.4),
            u_blood: field(0.8, -0.5),
            light_logits: Some(logits(light, 15)),
            camera_logits: Some(logits(vec![-0.5, 0.4], 2)),
            shading: None,
            specular: None,
        };
        let target = dec.forward(truth).unwrap().linear_srgb;
        // A masked-out corner: zero colour there, as the data loader gives.
        let m: Vec<f32> = (0..n)
            .map(|k| {
                if k % side < 4 && k / side < 4 {
                    0.0
                } else {
                    1.0
                }
            })
            .collect();
        let mask = Tensor::<4>::from_data(TensorData::new(m, [1, 1, side, side]), &d);
        let target = target * mask.clone();
        let guess = || DecoderInput {
            u_mel: field(0.5, 0.0),
            u_blood: field(0.5, 0.0),
            light_logits: Some(logits(vec![0.0; 15], 15)),
            camera_logits: Some(logits(vec![0.0; 2], 2)),
            shading: None,
            specular: None,
        };
        let sse = |rgb: Tensor<4>| {
            to_vec(((rgb - target.clone()) * mask.clone()).powi_scalar(2).sum())[0]
        };
        let steps = |scene: usize| Steps {
            scene,
            maps: 10,
            search: Search {
                map_steps: 4,
                keep: 2,
                joint_steps: 4,
                stride: 2,
                ..Search::default()
            },
            fit: Fit::default(),
        };
        let (_, maps_only) =
            refine_all(&dec, guess(), target.clone(), mask.clone(), steps(0)).unwrap();
        let (got, joint) =
            refine_all(&dec, guess(), target.clone(), mask.clone(), steps(10)).unwrap();
        let (a, b) = (sse(maps_only.linear_srgb), sse(joint.linear_srgb));
        assert!(
            b.is_finite() && b < 1e-2 * a,
            "subsampled joint fit {b} vs maps only {a}"
        );
        assert_eq!(got.u_mel.dims(), [1, side, side], "maps at full resolution");
        assert!(to_vec(got.u_blood).iter().all(|v| v.is_finite()));
    }
}
