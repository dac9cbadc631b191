//! The tensor decoder against the scalar f64 references, its gradients, and its hard cases.

use biofacenet::decoder::{
    Decoder, DecoderInput, daylight_tensor, lut_sample, r_dermis_tensor, tensor2, to_vec,
};
use biofacenet::physics::camera::{self, CameraPca, PcaVariant};
use biofacenet::physics::image::render_pixel;
use biofacenet::physics::light::{Illuminant, LightBasis, N_ILLUMINANTS};
use biofacenet::physics::skin::{
    self, Preset, SkinLut, SkinModel, fblood_from_u, fmel_from_u, u_from_logit,
};
use biofacenet::scene::{Reflectance, Scene, SceneKind};
use biofacenet::spectra::{CameraDatabase, Grid};
use burn::tensor::{Device, Tensor, TensorData};

fn device() -> Device {
    Device::flex().autodiff()
}

fn t1(v: &[f64], d: &Device) -> Tensor<1> {
    Tensor::from_data(
        TensorData::new(v.iter().map(|&x| x as f32).collect::<Vec<_>>(), [v.len()]),
        d,
    )
}

fn t3(v: &[f64], shape: [usize; 3], d: &Device) -> Tensor<3> {
    Tensor::from_data(
        TensorData::new(v.iter().map(|&x| x as f32).collect::<Vec<_>>(), shape),
        d,
    )
}

fn all_finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn analytic_scene(preset: Preset) -> Scene {
    let mut s = Scene::default();
    s.spectral.reflectance = Reflectance::Analytic;
    s.spectral.preset = preset;
    s
}

fn fixed_scene(reflectance: Reflectance, light: &str, camera: &str) -> Scene {
    let text = format!(
        "[spectral]\nreflectance = \"{}\"\n[light]\nmode = \"fixed\"\nilluminant = \"{light}\"\n[camera]\nmode = \"fixed\"\nname = \"{camera}\"\n",
        if reflectance == Reflectance::Lut {
            "lut"
        } else {
            "analytic"
        }
    );
    Scene::from_toml(&text, std::path::Path::new("test.toml")).unwrap()
}

#[test]
fn tensor_reflectance_matches_the_f64_reference_for_both_presets() {
    let d = device();
    for preset in [Preset::Paper, Preset::Bioface, Preset::Layered] {
        let dec = Decoder::new(&analytic_scene(preset), &d).unwrap();
        let model = SkinModel::new(preset, &dec.grid).unwrap();
        let pts = [
            (0.013, 0.02),
            (0.1, 0.05),
            (0.43, 0.07),
            (0.0, 0.0),
            (0.3, 0.001),
        ];
        let fm: Vec<f64> = pts.iter().map(|p| p.0).collect();
        let fb: Vec<f64> = pts.iter().map(|p| p.1).collect();
        let r = to_vec(dec.reflectance_fractions(t1(&fm, &d), t1(&fb, &d)).unwrap());
        let bands = dec.grid.len();
        for (i, &(a, b)) in pts.iter().enumerate() {
            for (k, want) in model.reflectance(a, b).iter().enumerate() {
                let got = r[i * bands + k] as f64;
                assert!(
                    (got - want).abs() <= 2e-6 + 1e-5 * want,
                    "{preset:?} ({a},{b}) band {k}: {got} vs {want}"
                );
            }
        }
    }
}

#[test]
fn lut_gather_matches_the_scalar_bilinear_sample() {
    let d = device();
    let grid = Grid::paper();
    let model = SkinModel::new(Preset::Paper, &grid).unwrap();
    let lut = SkinLut::build(&model, 32).unwrap();
    let rows: Vec<Vec<f64>> = lut.values.chunks(lut.bands).map(<[f64]>::to_vec).collect();
    let table = tensor2(&rows, &d);
    let pts = [
        (0.01, 0.01),
        (1.0, 1.0),
        (0.5, 0.25),
        (0.77, 0.013),
        (0.999, 0.5),
    ];
    let um: Vec<f64> = pts.iter().map(|p| p.0).collect();
    let ub: Vec<f64> = pts.iter().map(|p| p.1).collect();
    let r = to_vec(lut_sample(&table, 32, t1(&um, &d), t1(&ub, &d)));
    for (i, &(a, b)) in pts.iter().enumerate() {
        for (k, want) in lut.sample(a, b).iter().enumerate() {
            assert!(
                (r[i * 33 + k] as f64 - want).abs() < 2e-6,
                "({a},{b}) band {k}"
            );
        }
    }
}

/// d/du of Σ_k w_k·R_k by autodiff vs a central finite difference (on the f64 scalar model
/// for the analytic path, on the scalar table for the LUT path).
#[test]
fn reflectance_gradients_match_finite_differences() {
    let d = device();
    let grid = Grid::paper();
    let weights: Vec<f64> = (0..33).map(|k| 1.0 + 0.1 * k as f64).collect();
    let size = 64;
    // Points away from table nodes, so the piecewise-linear table has a derivative there.
    let pts = [(0.31, 0.47), (0.62, 0.18), (0.2, 0.83)];
    for (preset, reflectance) in [
        (Preset::Paper, Reflectance::Analytic),
        (Preset::Paper, Reflectance::Lut),
        (Preset::Layered, Reflectance::Analytic),
        (Preset::Layered, Reflectance::Lut),
    ] {
        let model = SkinModel::new(preset, &grid).unwrap();
        let lut = SkinLut::build(&model, size).unwrap();
        let mut scene = Scene::default();
        scene.spectral.preset = preset;
        scene.spectral.reflectance = reflectance;
        scene.spectral.lut_size = size;
        let dec = Decoder::new(&scene, &d).unwrap();
        let um: Vec<f64> = pts.iter().map(|p| p.0).collect();
        let ub: Vec<f64> = pts.iter().map(|p| p.1).collect();
        let (um_t, ub_t) = (t1(&um, &d).require_grad(), t1(&ub, &d).require_grad());
        let w = tensor2(&[weights.clone()], &d);
        let loss = (dec.reflectance(um_t.clone(), ub_t.clone()) * w).sum();
        let grads = loss.backward();
        let (gm, gb) = (
            to_vec(um_t.grad(&grads).unwrap()),
            to_vec(ub_t.grad(&grads).unwrap()),
        );
        let f = |a: f64, b: f64| -> f64 {
            let r = match reflectance {
                Reflectance::Analytic => model.reflectance(fmel_from_u(a), fblood_from_u(b)),
                Reflectance::Lut => lut.sample(a, b),
            };
            r.iter().zip(&weights).map(|(x, w)| x * w).sum()
        };
        let h = 1e-5;
        for (i, &(a, b)) in pts.iter().enumerate() {
            let fd_m = (f(a + h, b) - f(a - h, b)) / (2.0 * h);
            let fd_b = (f(a, b + h) - f(a, b - h)) / (2.0 * h);
            assert!(
                (gm[i] as f64 - fd_m).abs() <= 2e-3 * fd_m.abs() + 1e-3,
                "{preset:?} {reflectance:?} d/du_mel at {i}: {} vs {fd_m}",
                gm[i]
            );
            assert!(
                (gb[i] as f64 - fd_b).abs() <= 2e-3 * fd_b.abs() + 1e-3,
                "{preset:?} {reflectance:?} d/du_blood at {i}: {} vs {fd_b}",
                gb[i]
            );
        }
    }
}

#[test]
fn daylight_tensor_matches_scalar_and_has_a_gradient_in_t() {
    let d = device();
    let grid = Grid::paper();
    let basis = LightBasis::new(&grid).unwrap();
    let ts = [4000.0, 5500.0, 6999.0, 7001.0, 12345.6, 25000.0];
    let tt = Tensor::<1>::from_data(
        TensorData::new(ts.iter().map(|&x| x as f32).collect::<Vec<_>>(), [6]),
        &d,
    )
    .reshape([6, 1])
    .require_grad();
    let spd = daylight_tensor(tt.clone(), tensor2(&basis.s, &d));
    let v = to_vec(spd.clone());
    for (i, &t) in ts.iter().enumerate() {
        for (k, want) in basis.daylight(t).iter().enumerate() {
            assert!(
                (v[i * 33 + k] as f64 - want).abs() < 2e-3 * want.abs().max(1.0),
                "D{t} band {k}"
            );
        }
    }
    // d/dT of the 400 nm value (blue grows with T) by autodiff vs finite differences.
    let grads = spd.narrow(1, 0, 1).sum().backward();
    let g = to_vec(tt.grad(&grads).unwrap());
    for (i, &t) in ts.iter().enumerate().skip(1).take(4) {
        let h = 0.5;
        let fd = (basis.daylight(t + h)[0] - basis.daylight(t - h)[0]) / (2.0 * h);
        assert!(
            g[i] > 0.0 && ((g[i] as f64) - fd).abs() < 0.02 * fd.abs(),
            "T {t}: {} vs {fd}",
            g[i]
        );
    }
}

#[test]
fn predicted_camera_and_light_match_the_scalar_pipeline() {
    let d = device();
    let dec = Decoder::new(&analytic_scene(Preset::Paper), &d).unwrap();
    let grid = dec.grid.clone();
    // Logits chosen so b and the mixture are known exactly.
    let (b1, b2) = (1.2, -0.7);
    let logit_b = |b: f64| ((b + 3.0) / 6.0 / (1.0 - (b + 3.0) / 6.0)).ln();
    let cam_z = tensor2(&[vec![logit_b(b1), logit_b(b2)]], &d);
    let light_z_v: Vec<f64> = (0..15).map(|i| ((i * 7) % 5) as f64 * 0.4 - 0.5).collect();
    let light_z = tensor2(&[light_z_v.clone()], &d);
    let (um, ub) = (0.4, 0.6);
    let out = dec
        .forward(DecoderInput {
            u_mel: t3(&[um], [1, 1, 1], &d),
            u_blood: t3(&[ub], [1, 1, 1], &d),
            light_logits: Some(light_z),
            camera_logits: Some(cam_z),
            shading: None,
            specular: None,
        })
        .unwrap();
    let srgb = to_vec(out.linear_srgb);
    // Scalar pipeline.
    let mx = light_z_v[..14].iter().cloned().fold(f64::MIN, f64::max);
    let ex: Vec<f64> = light_z_v[..14].iter().map(|z| (z - mx).exp()).collect();
    let total: f64 = ex.iter().sum();
    let mut w = [0.0; N_ILLUMINANTS];
    for i in 0..14 {
        w[i] = ex[i] / total;
    }
    let cct = 4000.0 + 21000.0 * skin::sigmoid(light_z_v[14]);
    let e = LightBasis::new(&grid).unwrap().mixture(&w, cct);
    let db = CameraDatabase::load().unwrap();
    let s = CameraPca::compute(&db, PcaVariant::Biofaces)
        .unwrap()
        .sensitivities([b1, b2], &grid);
    let t = camera::t_matrix(&s, &camera::cmf_on_grid(&grid).unwrap()).unwrap();
    let r = SkinModel::new(Preset::Paper, &grid)
        .unwrap()
        .reflectance(fmel_from_u(um), fblood_from_u(ub));
    let p = render_pixel(&r, &e, &s, &t);
    for c in 0..3 {
        assert!(
            (srgb[c] as f64 - p.linear_srgb[c]).abs() < 1e-4,
            "channel {c}: {} vs {}",
            srgb[c],
            p.linear_srgb[c]
        );
    }
    let bv = to_vec(out.b.unwrap());
    assert!((bv[0] as f64 - b1).abs() < 1e-5 && (bv[1] as f64 - b2).abs() < 1e-5);
    let cv = to_vec(out.cct.unwrap());
    assert!((cv[0] as f64 - cct).abs() < 0.05);
}

#[test]
fn t_matrix_tensor_matches_the_readme_check_value() {
    let d = device();
    let dec = Decoder::new(&Scene::default(), &d).unwrap();
    let (_, t, _) = dec
        .camera(1, Some(tensor2(&[vec![-1e4, -1e4]], &d)))
        .unwrap();
    let v = to_vec(t);
    // b = (-3, -3): column-major check values from the spectra README.
    let want = [
        0.181755, 0.076412, 0.000787, 0.115308, 0.302119, -0.021822, 0.028237, -0.036031, 0.393335,
    ];
    for r in 0..3 {
        for c in 0..3 {
            assert!(
                (v[r * 3 + c] as f64 - want[c * 3 + r]).abs() < 2e-4,
                "T[{r}][{c}]"
            );
        }
    }
}

#[test]
fn fixed_light_and_camera_match_the_scalar_pipeline_on_both_paths() {
    let d = device();
    for reflectance in [Reflectance::Analytic, Reflectance::Lut] {
        let dec = Decoder::new(&fixed_scene(reflectance, "d:6500", "Nikon D700"), &d).unwrap();
        let grid = dec.grid.clone();
        let pts = [(0.3, 0.5), (0.8, 0.2), (0.05, 0.95)];
        let um: Vec<f64> = pts.iter().map(|p| p.0).collect();
        let ub: Vec<f64> = pts.iter().map(|p| p.1).collect();
        let out = dec
            .forward(DecoderInput {
                u_mel: t3(&um, [1, 1, 3], &d),
                u_blood: t3(&ub, [1, 1, 3], &d),
                light_logits: None,
                camera_logits: None,
                shading: None,
                specular: None,
            })
            .unwrap();
        let v = to_vec(out.linear_srgb); // [1, 3, 1, 3]
        let (w, cct) = Illuminant::D { cct: 6500.0 }.one_hot();
        let e = LightBasis::new(&grid).unwrap().mixture(&w, cct);
        let db = CameraDatabase::load().unwrap();
        let s = camera::named_sensitivities(&db, db.find("Nikon D700").unwrap(), &grid, true);
        let t = camera::t_matrix(&s, &camera::cmf_on_grid(&grid).unwrap()).unwrap();
        let model = SkinModel::new(Preset::Paper, &grid).unwrap();
        let tol = if reflectance == Reflectance::Lut {
            2e-3
        } else {
            1e-4
        };
        for (i, &(a, b)) in pts.iter().enumerate() {
            let p = render_pixel(
                &model.reflectance(fmel_from_u(a), fblood_from_u(b)),
                &e,
                &s,
                &t,
            );
            for c in 0..3 {
                assert!(
                    (v[c * 3 + i] as f64 - p.linear_srgb[c]).abs() < tol,
                    "{reflectance:?} px {i} ch {c}"
                );
            }
        }
    }
}

#[test]
fn stages_follow_the_scene() {
    let d = device();
    let albedo = Decoder::new(&Scene::default(), &d)
        .unwrap()
        .stages()
        .join("\n");
    assert!(
        !albedo.contains("shading") && !albedo.contains("specular"),
        "{albedo}"
    );
    assert!(albedo.contains("lut 256x256") && albedo.contains("predicted mixture"));
    let mut photo = Scene::default();
    photo.kind = SceneKind::Photo;
    let photo = Decoder::new(&photo, &d).unwrap().stages().join("\n");
    assert!(photo.contains("shading") && photo.contains("specular"));
    let fixed = Decoder::new(&fixed_scene(Reflectance::Analytic, "a", "Canon 40D"), &d)
        .unwrap()
        .stages()
        .join("\n");
    assert!(
        fixed.contains("light: fixed a")
            && fixed.contains("camera: fixed")
            && fixed.contains("analytic")
    );
}

// ---------------------------------------------------------------- numerical stability

#[test]
fn stability_fractions_at_0_1_and_1e_30_forward_and_gradient() {
    let d = device();
    for preset in [Preset::Paper, Preset::Bioface, Preset::Layered] {
        let dec = Decoder::new(&analytic_scene(preset), &d).unwrap();
        let vals = [0.0, 1.0, 1e-30];
        let mut fm = Vec::new();
        let mut fb = Vec::new();
        for a in vals {
            for b in vals {
                fm.push(a);
                fb.push(b);
            }
        }
        let (fm_t, fb_t) = (t1(&fm, &d).require_grad(), t1(&fb, &d).require_grad());
        let r = dec
            .reflectance_fractions(fm_t.clone(), fb_t.clone())
            .unwrap();
        let rv = to_vec(r.clone());
        assert!(
            all_finite(&rv) && rv.iter().all(|&x| (0.0..1.0).contains(&x)),
            "{preset:?} forward"
        );
        let grads = r.sum().backward();
        assert!(
            all_finite(&to_vec(fm_t.grad(&grads).unwrap())),
            "{preset:?} d/dfmel"
        );
        assert!(
            all_finite(&to_vec(fb_t.grad(&grads).unwrap())),
            "{preset:?} d/dfblood"
        );
    }
}

/// Every encoder output at ±1e4 (and 0) through both reflectance paths, predicted light and
/// camera, and a photo scene: outputs and gradients finite.
#[test]
fn stability_extreme_logits_forward_and_gradient() {
    let d = device();
    for (reflectance, kind) in [
        (Reflectance::Lut, SceneKind::Albedo),
        (Reflectance::Analytic, SceneKind::Photo),
    ] {
        let mut scene = Scene::default();
        scene.spectral.reflectance = reflectance;
        scene.kind = kind;
        let dec = Decoder::new(&scene, &d).unwrap();
        let zs = [-1e4, 0.0, 1e4];
        let mut zm = Vec::new();
        let mut zb = Vec::new();
        for a in zs {
            for b in zs {
                zm.push(a);
                zb.push(b);
            }
        }
        let n = 3;
        let rows = |k: usize, sign: f64| -> Vec<Vec<f64>> {
            (0..n)
                .map(|i| {
                    (0..k)
                        .map(|j| {
                            if (i + j) % 2 == 0 {
                                sign * 1e4
                            } else {
                                -sign * 1e4 * (i as f64 - 1.0)
                            }
                        })
                        .collect()
                })
                .collect()
        };
        let z_mel = t3(
            &[zm.clone(), zm.clone(), zm.clone()].concat(),
            [n, 3, 3],
            &d,
        )
        .require_grad();
        let z_blood = t3(
            &[zb.clone(), zb.clone(), zb.clone()].concat(),
            [n, 3, 3],
            &d,
        )
        .require_grad();
        let light_z = tensor2(&rows(15, 1.0), &d).require_grad();
        let cam_z = tensor2(&rows(2, -1.0), &d).require_grad();
        let (shade, spec) = if kind == SceneKind::Photo {
            (
                Some(t3(&vec![0.0; 27], [n, 3, 3], &d)),
                Some(t3(&vec![-1e4; 27], [n, 3, 3], &d)),
            )
        } else {
            (None, None)
        };
        let out = dec
            .forward(DecoderInput {
                u_mel: DecoderInput::u_from_logits(z_mel.clone()),
                u_blood: DecoderInput::u_from_logits(z_blood.clone()),
                light_logits: Some(light_z.clone()),
                camera_logits: Some(cam_z.clone()),
                shading: shade,
                specular: spec,
            })
            .unwrap();
        let img = out.linear_srgb.clone();
        assert!(all_finite(&to_vec(img.clone())), "{reflectance:?} forward");
        let loss = img.powi_scalar(2).sum() + out.b.unwrap().powi_scalar(2).sum();
        let grads = loss.backward();
        for (name, g) in [
            ("z_mel", z_mel.grad(&grads).map(to_vec)),
            ("z_blood", z_blood.grad(&grads).map(to_vec)),
            ("light", light_z.grad(&grads).map(to_vec)),
            ("camera", cam_z.grad(&grads).map(to_vec)),
        ] {
            let g = g.unwrap_or_else(|| panic!("{name}: no gradient"));
            assert!(all_finite(&g), "{reflectance:?} {name} gradient {g:?}");
        }
    }
    // Sanity of the mapping at the extremes.
    assert_eq!(u_from_logit(1e4), 1.0);
    assert!((u_from_logit(-1e4) - 0.01).abs() < 1e-15);
}

#[test]
fn stability_kd_up_to_1e4() {
    let d = device();
    // μ_a·(μ_a + 2μ_s) large enough that K·d reaches 1e4 with d = 0.3 cm, and tiny absorption.
    let mu_a = [1e-30, 1e-6, 1.0, 100.0, 4e4];
    let mu_s = [50.0; 5];
    let a = t1(&mu_a, &d).require_grad();
    let s = t1(&mu_s, &d).require_grad();
    let r = r_dermis_tensor(a.clone(), s.clone(), 0.3);
    let rv = to_vec(r.clone());
    for (i, (&ma, &ms)) in mu_a.iter().zip(&mu_s).enumerate() {
        let want = skin::r_dermis(ma, ms, 0.3);
        assert!(
            (rv[i] as f64 - want).abs() < 1e-5,
            "μa {ma}: {} vs {want}",
            rv[i]
        );
    }
    let k = (4e4f64 * (4e4 + 100.0)).sqrt() * 0.3;
    assert!(k > 1e4);
    let grads = r.sum().backward();
    assert!(all_finite(&to_vec(a.grad(&grads).unwrap())));
    assert!(all_finite(&to_vec(s.grad(&grads).unwrap())));
}

/// An L2 appearance loss against a black and a saturated white target pixel, with some
/// pixels masked out: loss and gradients finite, and masked pixels get zero gradient.
#[test]
fn stability_black_white_and_masked_pixels() {
    let d = device();
    let dec = Decoder::new(&Scene::default(), &d).unwrap();
    let z = t3(&[0.0, 1e4, -1e4, 2.0], [1, 2, 2], &d).require_grad();
    let zb = t3(&[0.0, -1e4, 1e4, -2.0], [1, 2, 2], &d).require_grad();
    let out = dec
        .forward(DecoderInput {
            u_mel: DecoderInput::u_from_logits(z.clone()),
            u_blood: DecoderInput::u_from_logits(zb.clone()),
            light_logits: Some(tensor2(&[vec![0.0; 15]], &d)),
            camera_logits: Some(tensor2(&[vec![0.0; 2]], &d)),
            shading: None,
            specular: None,
        })
        .unwrap();
    // Targets: black, white, white, black; mask: 1, 1, 0, 0.
    let target = Tensor::<4>::from_data(
        TensorData::new(
            vec![
                0.0f32, 1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0,
            ],
            [1, 3, 2, 2],
        ),
        &d,
    );
    let mask = Tensor::<4>::from_data(
        TensorData::new(vec![1.0f32, 1.0, 0.0, 0.0], [1, 1, 2, 2]),
        &d,
    );
    let diff = (out.linear_srgb - target) * mask.clone();
    let loss = diff.powi_scalar(2).sum() / (mask.sum() * 3.0 + 1e-8);
    let lv = to_vec(loss.clone());
    assert!(all_finite(&lv));
    let grads = loss.backward();
    let g = to_vec(z.grad(&grads).unwrap());
    assert!(all_finite(&g) && all_finite(&to_vec(zb.grad(&grads).unwrap())));
    assert_eq!(&g[2..], &[0.0, 0.0], "masked pixels get no gradient");
}

#[test]
fn shipped_scene_files_parse_and_build() {
    let d = device();
    for entry in std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/scenes")).unwrap()
    {
        let path = entry.unwrap().path();
        let scene = Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
        Decoder::new(&scene, &d).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
}

/// With `--features ndarray`: the decoder gives the same image on burn-ndarray as on flex.
#[cfg(feature = "ndarray")]
#[test]
fn ndarray_backend_matches_flex() {
    use biofacenet::backend::Backend;
    let run = |backend: Backend| {
        let d = backend.device().unwrap();
        let dec = Decoder::new(&Scene::default(), &d).unwrap();
        let out = dec
            .forward(DecoderInput {
                u_mel: t3(&[0.3, 0.6], [1, 1, 2], &d),
                u_blood: t3(&[0.7, 0.2], [1, 1, 2], &d),
                light_logits: Some(tensor2(&[vec![0.3; 15]], &d)),
                camera_logits: Some(tensor2(&[vec![0.5, -0.5]], &d)),
                shading: None,
                specular: None,
            })
            .unwrap();
        to_vec(out.linear_srgb)
    };
    let (a, b) = (run(Backend::Flex), run(Backend::Ndarray));
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-5, "{a:?} vs {b:?}");
    }
}
