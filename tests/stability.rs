//! Property tests: random and adversarial pigments, logits, CCT, camera weights, pixel values
//! and masks through the decoder and the whole model, forward and backward; every value and
//! gradient finite. Then one training step on all-black, all-white and one-pixel-mask batches
//! (with every loss term), and the refinement of the maps, light and camera on them.

use biofacenet::decoder::{Decoder, DecoderInput, to_vec};
use biofacenet::learn::config::OptimConfig;
use biofacenet::learn::loss::loss;
use biofacenet::learn::model::{ModelConfig, Upsample};
use biofacenet::scene::{Reflectance, Scene, SceneKind};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use proptest::prelude::*;

fn device() -> Device {
    Device::flex().autodiff()
}

fn t3(v: &[f32], shape: [usize; 3], d: &Device) -> Tensor<3> {
    Tensor::from_data(TensorData::new(v.to_vec(), shape), d)
}

fn t2(v: &[f32], shape: [usize; 2], d: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v.to_vec(), shape), d)
}

fn t4(v: &[f32], shape: [usize; 4], d: &Device) -> Tensor<4> {
    Tensor::from_data(TensorData::new(v.to_vec(), shape), d)
}

fn finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Logits: ordinary, huge, tiny and exactly the special values.
fn logit() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => -8.0f32..8.0,
        1 => -1e4f32..1e4,
        1 => prop::sample::select(vec![0.0f32, -0.0, 1e4, -1e4, 88.0, -88.0, 1e-30, 3.4e38, -3.4e38]),
    ]
}

/// Pixel values: in range, black, white, and out-of-range (saturated sensors, bad encodings).
fn pixel() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => 0.0f32..1.0,
        1 => prop::sample::select(vec![0.0f32, 1.0, 1e-30, 1.5, -0.1]),
    ]
}

const N: usize = 2;
const S: usize = 4;
const P: usize = N * S * S;

fn scenes() -> Vec<Scene> {
    let mut out = Vec::new();
    for (reflectance, kind) in [
        (Reflectance::Lut, SceneKind::Albedo),
        (Reflectance::Analytic, SceneKind::Albedo),
        (Reflectance::Lut, SceneKind::Photo),
    ] {
        let mut s = Scene::default();
        s.spectral.reflectance = reflectance;
        s.kind = kind;
        out.push(s);
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    #[test]
    fn decoder_forward_and_gradients_stay_finite(
        zm in prop::collection::vec(logit(), P),
        zb in prop::collection::vec(logit(), P),
        light in prop::collection::vec(logit(), N * 15),
        cam in prop::collection::vec(logit(), N * 2),
        shade in prop::collection::vec(logit(), P),
        spec in prop::collection::vec(logit(), P),
        target in prop::collection::vec(pixel(), P * 3),
        mask in prop::collection::vec(prop::bool::weighted(0.7), N * S * S),
    ) {
        let d = device();
        for scene in scenes() {
            let dec = Decoder::new(&scene, &d).unwrap();
            let z_mel = t3(&zm, [N, S, S], &d).require_grad();
            let z_blood = t3(&zb, [N, S, S], &d).require_grad();
            let lz = t2(&light, [N, 15], &d).require_grad();
            let cz = t2(&cam, [N, 2], &d).require_grad();
            let photo = scene.kind == SceneKind::Photo;
            let sh = t3(&shade, [N, S, S], &d).require_grad();
            let sp = t3(&spec, [N, S, S], &d).require_grad();
            let out = dec
                .forward(DecoderInput {
                    u_mel: DecoderInput::u_from_logits(z_mel.clone()),
                    u_blood: DecoderInput::u_from_logits(z_blood.clone()),
                    light_logits: Some(lz.clone()),
                    camera_logits: Some(cz.clone()),
                    shading: photo.then(|| sh.clone()),
                    specular: photo.then(|| sp.clone()),
                })
                .unwrap();
            let img = to_vec(out.linear_srgb.clone());
            prop_assert!(finite(&img), "{:?} forward", scene.spectral.reflectance);
            let m: Vec<f32> = (0..N)
                .flat_map(|i| (0..3).flat_map(move |_| (0..S * S).map(move |k| (i, k))))
                .map(|(i, k)| if mask[i * S * S + k] { 1.0 } else { 0.0 })
                .collect();
            let target = t4(&target, [N, 3, S, S], &d);
            let m = t4(&m, [N, 3, S, S], &d).narrow(1, 0, 1);
            let l = loss(&OptimConfig::default(), &out, target, m);
            let value = to_vec(l.total.clone())[0];
            prop_assert!(value.is_finite(), "loss {value}");
            let grads = l.total.backward();
            let mut leaves = vec![("z_mel", &z_mel), ("z_blood", &z_blood)];
            if photo {
                leaves.push(("shading", &sh));
                leaves.push(("specular", &sp));
            }
            for (name, leaf) in leaves {
                let g = leaf.grad(&grads).map(to_vec).unwrap_or_default();
                prop_assert!(finite(&g), "{name} gradient");
            }
            for (name, leaf) in [("light", &lz), ("camera", &cz)] {
                let g = leaf.grad(&grads).map(to_vec).unwrap_or_default();
                prop_assert!(finite(&g), "{name} gradient");
            }
        }
    }

    #[test]
    fn the_whole_model_stays_finite_on_any_image(
        x in prop::collection::vec(pixel(), N * 3 * 16 * 16),
        keep in prop::collection::vec(prop::bool::weighted(0.5), N * 16 * 16),
        transposed in any::<bool>(),
    ) {
        let d = device();
        let scene = Scene::default();
        // Both upsampling modes (`model.upsample`).
        let upsample = if transposed { Upsample::Transposed } else { Upsample::Bilinear };
        let model = ModelConfig { filters: vec![4, 8], head_hidden: 8, upsample, ..ModelConfig::default() }.init(&scene, &d);
        let dec = Decoder::new(&scene, &d).unwrap();
        let x = t4(&x, [N, 3, 16, 16], &d).clamp(0.0, 1.0);
        let mask = t4(&keep.iter().map(|&k| if k { 1.0 } else { 0.0 }).collect::<Vec<_>>(), [N, 1, 16, 16], &d);
        let enc = model.forward(x.clone() * mask.clone());
        let out = dec.forward(enc.decoder_input()).unwrap();
        prop_assert!(finite(&to_vec(out.linear_srgb.clone())));
        let l = loss(&OptimConfig::default(), &out, x, mask);
        prop_assert!(to_vec(l.total.clone())[0].is_finite());
        let grads = GradientsParams::from_grads(l.total.backward(), &model);
        let stepped = AdamConfig::new().init().step(1e-3, model, grads);
        let again = stepped.valid().forward(Tensor::zeros([1, 3, 16, 16], &Device::flex()));
        prop_assert!(finite(&to_vec(again.maps)));
    }
}

/// One Adam step on a batch; the loss before and after and the maps after stay finite.
fn one_step(x: Tensor<4>, mask: Tensor<4>) {
    let d = device();
    let scene = Scene::default();
    let cfg = ModelConfig::default();
    let model = cfg.init(&scene, &d);
    let dec = Decoder::new(&scene, &d).unwrap();
    let enc = model.forward(x.clone());
    let out = dec.forward(enc.decoder_input()).unwrap();
    let l = loss(&OptimConfig::default(), &out, x.clone(), mask.clone());
    assert!(to_vec(l.total.clone())[0].is_finite());
    // The Gauss–Newton map term stays finite on the same batch (black, white, one pixel).
    let gn = biofacenet::learn::loss::gauss_newton_term(&dec, &enc, &out, x.clone(), mask.clone())
        .unwrap();
    assert!(to_vec(gn.clone())[0].is_finite());
    // The simulated-truth terms, at truths on the table's edges.
    let [n, _, h, w] = x.dims();
    let edge = Tensor::<3>::ones([n, h, w], &d);
    let truth = (edge.clone(), edge.zeros_like().add_scalar(0.01));
    let tt = biofacenet::learn::loss::truth_term(&enc.decoder_input(), truth, mask.clone());
    assert!(to_vec(tt.clone())[0].is_finite());
    let mut weights = vec![0f32; n * 14];
    weights.iter_mut().step_by(14).for_each(|v| *v = 1.0);
    let params = biofacenet::learn::data::ParamTruth {
        light_weights: Tensor::from_data(burn::tensor::TensorData::new(weights, [n, 14]), &d),
        cct_k: Tensor::<2>::ones([n, 1], &d).mul_scalar(25000.0),
        camera_b: Tensor::<2>::ones([n, 2], &d).mul_scalar(-2.0),
        has_b: Tensor::<2>::ones([n, 1], &d),
    };
    let pt = biofacenet::learn::loss::param_truth_term(&enc, &out, &params).unwrap();
    assert!(to_vec(pt.clone())[0].is_finite());
    let total = l.total + gn.mul_scalar(1e-3) + tt + pt;
    let grads = GradientsParams::from_grads(total.backward(), &model);
    let model = AdamConfig::new().init().step(1e-3, model, grads);
    let out = dec
        .forward(model.forward(x.clone()).decoder_input())
        .unwrap();
    assert!(finite(&to_vec(out.fmel.clone())) && finite(&to_vec(out.fblood.clone())));
    let l = loss(&OptimConfig::default(), &out, x, mask);
    assert!(to_vec(l.total)[0].is_finite());
}

#[test]
fn one_training_step_on_black_white_and_one_pixel_batches_stays_finite() {
    let d = device();
    let full = Tensor::<4>::ones([4, 1, 32, 32], &d);
    one_step(Tensor::zeros([4, 3, 32, 32], &d), full.clone());
    one_step(Tensor::ones([4, 3, 32, 32], &d), full);
    let mut m = vec![0f32; 4 * 32 * 32];
    m[17 * 32 + 9] = 1.0;
    let mask = t4(&m, [4, 1, 32, 32], &d);
    one_step(
        Tensor::<4>::ones([4, 3, 32, 32], &d).mul_scalar(0.3) * mask.clone(),
        mask,
    );
}

/// The per-pixel branch (`model.pixel_hidden`, FiLM on the heads' logits) and the physics
/// teacher's terms (`lesson_term`, `pixel_term`): one Adam step on black, white and random
/// images, every value and gradient-stepped output finite.
#[test]
fn pixel_branch_and_lesson_terms_stay_finite_on_black_white_and_random_images() {
    use biofacenet::learn::teacher::{lesson, lesson_term, pixel_lesson, pixel_term};
    let d = device();
    let calibrated = Scene::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("configs/scenes/calibrated_d65_canon40d.toml"),
    )
    .unwrap();
    for scene in scenes().into_iter().chain([calibrated]) {
        let cfg = ModelConfig {
            filters: vec![4, 8],
            head_hidden: 8,
            pixel_hidden: 8,
            ..ModelConfig::default()
        };
        let model = cfg.init(&scene, &d);
        let dec = Decoder::new(&scene, &d).unwrap();
        let n = 3;
        let mut x = vec![0f32; n * 3 * 16 * 16];
        x[3 * 256..6 * 256].iter_mut().for_each(|v| *v = 1.0);
        for (k, v) in x[6 * 256..].iter_mut().enumerate() {
            *v = ((k * 7919) % 1000) as f32 / 1000.0;
        }
        let x = t4(&x, [n, 3, 16, 16], &d);
        let mask = Tensor::<4>::ones([n, 1, 16, 16], &d);
        let enc = model.forward(x.clone());
        assert!(finite(&to_vec(enc.maps.clone())));
        let out = dec.forward(enc.decoder_input()).unwrap();
        let mut total = loss(&OptimConfig::default(), &out, x.clone(), mask.clone()).total;
        if scene.kind == SceneKind::Albedo {
            let taught = lesson(&dec, mask.clone(), 1, 2).unwrap();
            let lt = lesson_term(&model.forward(taught.x.clone()), &taught);
            assert!(to_vec(lt.clone())[0].is_finite());
            let px = pixel_lesson(&dec, 1, 2, &d).unwrap();
            let pt = pixel_term(model.pixel_branch().unwrap(), &px);
            assert!(to_vec(pt.clone())[0].is_finite());
            total = total + lt + pt;
        }
        assert!(to_vec(total.clone())[0].is_finite());
        let grads = GradientsParams::from_grads(total.backward(), &model);
        let model = AdamConfig::new().init().step(1e-3, model, grads);
        let out = dec.forward(model.forward(x).decoder_input()).unwrap();
        assert!(finite(&to_vec(out.fmel)) && finite(&to_vec(out.fblood)));
    }
}
