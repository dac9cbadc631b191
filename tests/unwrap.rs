//! `unwrap`'s round trip: a simulated mesh-layout albedo rendered by our renderer at a known
//! pose and SH light (`photo::synthetic`), its projected vertices taken as the landmarks, then
//! unwrapped. The recovered albedo, shading and pose are scored against the truth.

use biofacenet::photo::synthetic::{UvAlbedo, render_photo};
use biofacenet::photo::unwrap::{LightFit, UnwrapOptions, texel_normal, unwrap, uv_fragments};
use biofacenet::render::mesh::Mesh;
use biofacenet::render::pose::Pose;
use biofacenet::render::sh::{Coefficients, ShSpec, basis, deca_constants};
use biofacenet::scene::Scene;
use biofacenet::simulate::{Layout, Simulator};

const PX_PER_CM: f64 = 24.0;

/// The least-squares gain g of g·a ≈ b.
fn gain(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>() / a.iter().map(|x| x * x).sum::<f64>()
}

/// The `side` preset, and the same with band-2 terms as a real directional light has; shading
/// within 5 % RMS (the bar) for both.
fn lights() -> Vec<(&'static str, Coefficients, f64)> {
    let side = ShSpec::Preset("side".into()).coefficients().unwrap();
    let mut band2 = side;
    for (j, v) in [(4, 0.15), (5, -0.1), (7, 0.1), (8, 0.12)] {
        band2[j] = [v; 3];
    }
    vec![("side", side, 0.05), ("side + band 2", band2, 0.05)]
}

#[test]
fn unwrap_recovers_albedo_shading_and_pose() {
    for (name, sh, max_shading_err) in lights() {
        let pigment = round_trip(name, &sh, LightFit::Pigment, max_shading_err, LIGHT_SKIN);
        // The light fitted to red (the skin's structure leaks into it) does worse.
        let red = round_trip(name, &sh, LightFit::Red, 0.10, LIGHT_SKIN);
        assert!(
            pigment < red,
            "{name}: pigment fit {pigment:.4}, red {red:.4}"
        );
    }
}

/// The simulated albedos (seed, sample): a light face, and a type VI one.
const LIGHT_SKIN: (u64, usize) = (11, 2);
const DARK_SKIN: (u64, usize) = (2027, 5);

/// On dark skin the skin model's directions (taken under D65 and the mean camera, at the median
/// colour) miss the melanin variation of a face under another light and camera; the weights
/// from the face's own colour variation do not.
#[test]
fn on_dark_skin_the_face_s_own_variation_beats_the_model_s_directions() {
    let (name, sh, bar) = lights().remove(0);
    let own = round_trip(name, &sh, LightFit::Pigment, bar, DARK_SKIN);
    let model = round_trip(name, &sh, LightFit::Model, 0.10, DARK_SKIN);
    assert!(own < 0.7 * model, "own {own:.4}, model {model:.4}");
}

/// Unwrap the photo of simulated albedo `sample` rendered under `sh`; the shading's relative
/// RMS error.
fn round_trip(
    name: &str,
    sh: &Coefficients,
    fit: LightFit,
    max_shading_err: f64,
    sample: (u64, usize),
) -> f64 {
    let n = 256;
    let sim = Simulator::new(n, &Scene::default())
        .unwrap()
        .with_layout(Layout::Mesh)
        .unwrap();
    let truth = sim.sample(sample.0, sample.1).unwrap();
    // The dark face exposed as a camera would (mean linear luminance 0.18 before shading):
    // unexposed, its green is a few 8-bit codes.
    let lit: Coefficients = if sample == DARK_SKIN {
        assert_eq!(truth.truth.skin_type, 6);
        let lum = |k: usize| {
            let c = &truth.linear_rgb[k * 3..k * 3 + 3];
            0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
        };
        let skin: Vec<usize> = (0..n * n).filter(|&k| truth.mask[k]).collect();
        let mean = skin.iter().map(|&k| lum(k)).sum::<f64>() / skin.len() as f64;
        sh.map(|c| c.map(|v| v * 0.18 / mean))
    } else {
        *sh
    };
    let sh = &lit;
    let mesh = Mesh::canonical().unwrap();
    let pose = Pose {
        yaw_deg: 12.0,
        pitch_deg: -6.0,
        roll_deg: 4.0,
        t_cm: [0.4, -0.3, 0.0],
    };
    let albedo = UvAlbedo {
        n,
        rgb: &truth.linear_rgb,
        mask: &truth.mask,
    };
    let (photo, landmarks) = render_photo(&albedo, &mesh, &pose, sh, 512, PX_PER_CM);
    let opts = UnwrapOptions {
        fit,
        ..UnwrapOptions::default()
    };
    let u = unwrap(&photo, &landmarks, &mesh, &opts).unwrap();
    let kept: Vec<usize> = (0..n * n).filter(|&k| u.mask[k] && truth.mask[k]).collect();
    assert!(
        kept.len() > n * n / 5,
        "{} of {} texels kept",
        kept.len(),
        n * n
    );
    // Albedo: PSNR over the linear range [0, 1], after the best global gain.
    let est: Vec<f64> = kept
        .iter()
        .flat_map(|&k| u.albedo[k * 3..k * 3 + 3].to_vec())
        .collect();
    let want: Vec<f64> = kept
        .iter()
        .flat_map(|&k| truth.linear_rgb[k * 3..k * 3 + 3].to_vec())
        .collect();
    let g = gain(&est, &want);
    let mse = est
        .iter()
        .zip(&want)
        .map(|(a, b)| (g * a - b).powi(2))
        .sum::<f64>()
        / est.len() as f64;
    let psnr = -10.0 * mse.log10();
    // Shading: against the true light on the true posed normals, up to a gain.
    let k9 = deca_constants();
    let frags = uv_fragments(&mesh, n);
    let rot = pose.rotation();
    let true_shading: Vec<f64> = kept
        .iter()
        .map(|&k| {
            let nrm = texel_normal(&mesh, &frags, k, &rot);
            basis(nrm, &k9).iter().zip(sh).map(|(b, c)| b * c[0]).sum()
        })
        .collect();
    let est_shading: Vec<f64> = kept.iter().map(|&k| u.shading[k]).collect();
    let gs = gain(&est_shading, &true_shading);
    let mean = true_shading.iter().sum::<f64>() / true_shading.len() as f64;
    let rel = (est_shading
        .iter()
        .zip(&true_shading)
        .map(|(a, b)| (gs * a - b).powi(2))
        .sum::<f64>()
        / est_shading.len() as f64)
        .sqrt()
        / mean;
    let f = &u.fit;
    println!(
        "{name}, {fit:?} fit, type {}: kept {} texels, albedo PSNR {psnr:.2} dB (gain {g:.4}), shading relative RMS {rel:.4}, yaw {:.3} pitch {:.3} roll {:.3}, scale {:.4} px/cm",
        truth.truth.skin_type,
        kept.len(),
        f.pose.yaw_deg,
        f.pose.pitch_deg,
        f.pose.roll_deg,
        f.px_per_cm
    );
    assert!(psnr >= 30.0, "{name}: albedo PSNR {psnr:.2} dB");
    assert!(
        rel <= max_shading_err,
        "{name}: shading relative RMS {rel:.4}"
    );
    for (got, want) in [
        (f.pose.yaw_deg, pose.yaw_deg),
        (f.pose.pitch_deg, pose.pitch_deg),
        (f.pose.roll_deg, pose.roll_deg),
    ] {
        assert!((got - want).abs() <= 1.0, "angle {got} against {want}");
    }
    assert!(
        (f.px_per_cm / PX_PER_CM - 1.0).abs() <= 0.01,
        "scale {}",
        f.px_per_cm
    );
    rel
}

/// The landmarks with row 5's x replaced by NaN (file line 7).
fn nan_row(lines: &[&str]) -> String {
    let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    let f: Vec<&str> = lines[6].split(',').collect();
    out[6] = format!("{},NaN,{},{}", f[0], f[2], f[3]);
    out.join("\n")
}

fn bin() -> assert_cmd::Command {
    assert_cmd::Command::cargo_bin("biofacenet").unwrap()
}

fn sample(name: &str) -> String {
    format!("{}/data/samples/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_sample_photo_unwraps_and_bad_inputs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("uw");
    let run = |photo: &str, landmarks: &str, out: &std::path::Path| {
        bin()
            .args([
                "unwrap",
                "--image",
                photo,
                "--landmarks",
                landmarks,
                "--out",
            ])
            .arg(out)
            .output()
            .unwrap()
    };
    let ok = run(
        &sample("astronaut.png"),
        &sample("astronaut_landmarks.csv"),
        &out,
    );
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    for f in ["albedo.png", "mask.png", "shading.png", "unwrap.json"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let mask = image::open(out.join("mask.png")).unwrap().to_luma8();
    let kept = mask.pixels().filter(|p| p.0[0] == 255).count();
    assert!(kept > 256 * 256 / 4, "{kept} texels kept");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("unwrap.json")).unwrap()).unwrap();
    // A near-frontal portrait: yaw and roll within a few degrees.
    assert!(meta["fit"]["pose"]["yaw_deg"].as_f64().unwrap().abs() < 10.0);
    assert!(meta["versions"]["biofacenet"].is_string());
    assert_eq!(meta["stats"]["edge_texels"], 0, "no edge margin by default");
    // `--edge-px 3`: fewer texels, every one of them kept before; a bad margin exits 2.
    let edged = dir.path().join("uw_edge");
    let o = bin()
        .args(["unwrap", "--image", &sample("astronaut.png")])
        .args([
            "--landmarks",
            &sample("astronaut_landmarks.csv"),
            "--edge-px",
            "3",
        ])
        .arg("--out")
        .arg(&edged)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mask_e = image::open(edged.join("mask.png")).unwrap().to_luma8();
    let kept_e = mask_e.pixels().filter(|p| p.0[0] == 255).count();
    assert!(kept_e > 0 && kept_e < kept, "{kept_e} of {kept}");
    assert!(
        mask_e
            .pixels()
            .zip(mask.pixels())
            .all(|(e, m)| e.0[0] <= m.0[0])
    );
    let o = bin()
        .args(["unwrap", "--image", &sample("astronaut.png")])
        .args([
            "--landmarks",
            &sample("astronaut_landmarks.csv"),
            "--edge-px=-1",
        ])
        .arg("--out")
        .arg(dir.path().join("uw_bad"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--edge-px"));
    assert!(!dir.path().join("uw_bad").exists());
    // Existing output without --force.
    let again = run(
        &sample("astronaut.png"),
        &sample("astronaut_landmarks.csv"),
        &out,
    );
    assert_eq!(again.status.code(), Some(2));

    let text = std::fs::read_to_string(sample("astronaut_landmarks.csv")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let mirrored: String = std::iter::once("index,x,y,z".to_string())
        .chain(lines[1..].iter().map(|l| {
            let f: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
            format!("{},{},{},{}", f[0], 512.0 - f[1], f[2], f[3])
        }))
        .collect::<Vec<_>>()
        .join("\n");
    let small = dir.path().join("small.png");
    image::open(sample("astronaut.png"))
        .unwrap()
        .resize_exact(256, 256, image::imageops::FilterType::Triangle)
        .save(&small)
        .unwrap();
    let cases: Vec<(&str, String, String, &str)> = vec![
        (
            "too few",
            lines[..400].join("\n"),
            sample("astronaut.png"),
            "468 landmarks",
        ),
        ("NaN", nan_row(&lines), sample("astronaut.png"), "line 7"),
        ("mirrored", mirrored, sample("astronaut.png"), "mirrored"),
        (
            "photo of another size",
            text.clone(),
            small.display().to_string(),
            "inside the 256×256 photo",
        ),
    ];
    for (name, landmarks, photo, want) in cases {
        let lm = dir.path().join(format!("{name}.csv"));
        std::fs::write(&lm, landmarks).unwrap();
        let o = dir.path().join(format!("out-{name}"));
        let r = run(&photo, lm.to_str().unwrap(), &o);
        let err = String::from_utf8_lossy(&r.stderr);
        println!("{name}: {err}");
        assert_eq!(r.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(want), "{name}: {err}");
        assert!(!o.exists(), "{name}: output left behind");
        let partial = std::fs::read_dir(dir.path())
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .file_name()
                    .to_string_lossy()
                    .contains("partial")
            })
            .count();
        assert_eq!(partial, 0, "{name}: a partial folder left behind");
    }
}
