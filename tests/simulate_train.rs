//! `simulate`, data loading and `train` end to end (small sizes; release build).

use std::path::Path;

use assert_cmd::Command;
use biofacenet::learn::data::{Dataset, Transfer};
use biofacenet::scene::Scene;
use biofacenet::simulate::{SimulateOptions, simulate};

fn bin() -> Command {
    Command::cargo_bin("biofacenet").unwrap()
}

fn tree_bytes(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for sub in ["albedo", "mask", "truth"] {
        let mut files: Vec<_> = std::fs::read_dir(dir.join(sub))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        files.sort();
        for f in files {
            out.push((
                f.file_name().unwrap().to_string_lossy().to_string(),
                std::fs::read(&f).unwrap(),
            ));
        }
    }
    out
}

fn opts(count: usize, size: usize, seed: u64) -> SimulateOptions {
    SimulateOptions {
        count,
        size,
        seed,
        force: false,
        progress: false,
        layout: Default::default(),
    }
}

#[test]
fn simulate_is_deterministic_per_seed_and_complete() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("c"),
    );
    let scene = Scene::default();
    let truths = simulate(&a, &scene, &opts(12, 32, 5)).unwrap();
    simulate(&b, &scene, &opts(12, 32, 5)).unwrap();
    simulate(&c, &scene, &opts(12, 32, 6)).unwrap();
    assert_eq!(tree_bytes(&a), tree_bytes(&b), "same seed, same bytes");
    assert_ne!(tree_bytes(&a), tree_bytes(&c), "another seed, other data");
    // Equal shares of Fitzpatrick types I..VI.
    let mut counts = [0; 6];
    for t in &truths {
        counts[t.skin_type as usize - 1] += 1;
    }
    assert_eq!(counts, [2; 6]);
    assert_eq!(tree_bytes(&a).len(), 12 * 5);
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["options"]["seed"], 5);
    assert_eq!(manifest["render_step_nm"], 5);
    assert!(manifest["versions"]["biofacenet"].is_string());
    // Nothing left beside the output.
    let leftovers: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers.len(), 3, "{leftovers:?}");
}

#[test]
fn simulated_truth_loads_and_is_physical() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("sim");
    simulate(&dir, &Scene::default(), &opts(6, 32, 1)).unwrap();
    let data = Dataset::load(&dir, 32, Transfer::Srgb).unwrap();
    assert_eq!(data.items.len(), 6);
    for item in &data.items {
        let t = item.truth.as_ref().expect("simulated data has truth");
        assert!(t.fmel.iter().all(|&v| (0.0..=0.43).contains(&v)));
        assert!(t.fblood.iter().all(|&v| (0.0..=0.07).contains(&v)));
        let inside = item.mask.iter().filter(|&&m| m > 0.5).count();
        assert!(
            inside > 32 * 32 / 3 && inside < 32 * 32,
            "face mask covers part of the map"
        );
        // Skin inside the mask is lit and below white; outside it is black.
        for k in 0..32 * 32 {
            let px: Vec<f32> = (0..3).map(|c| item.rgb[c * 1024 + k]).collect();
            if item.mask[k] > 0.5 {
                // Lit and below white (a channel can clip to 0 at the sRGB gamut boundary).
                assert!(
                    px.iter().all(|&v| (0.0..0.6).contains(&v)) && px[0] > 0.0,
                    "{px:?}"
                );
            } else {
                assert!(px.iter().all(|&v| v == 0.0));
            }
        }
    }
    // Darker skin types render darker on average (same renderer, more melanin).
    let mean = |i: usize| {
        let it = &data.items[i];
        let (mut s, mut n) = (0.0, 0.0);
        for k in 0..1024 {
            if it.mask[k] > 0.5 {
                s += it.rgb[1024 + k];
                n += 1.0;
            }
        }
        s / n
    };
    assert!(mean(5) < mean(0), "type VI darker than type I");
    // The in-memory path gives the same linear values as writing and reading the PNGs.
    let sim = biofacenet::simulate::Simulator::new(32, &Scene::default()).unwrap();
    let mem = Dataset::from_samples(vec![sim.sample(1, 3).unwrap()], 32, Transfer::Srgb);
    let disk = &data.items[3];
    let max = mem.items[0]
        .rgb
        .iter()
        .zip(&disk.rgb)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    assert!(max < 1e-6, "{max}");
}

#[test]
fn simulate_cli_refuses_to_overwrite_without_force() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("s");
    bin()
        .args([
            "simulate",
            "--out",
            out.to_str().unwrap(),
            "--count",
            "2",
            "--size",
            "16",
        ])
        .assert()
        .success();
    let o = bin()
        .args([
            "simulate",
            "--out",
            out.to_str().unwrap(),
            "--count",
            "2",
            "--size",
            "16",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    bin()
        .args([
            "simulate",
            "--out",
            out.to_str().unwrap(),
            "--count",
            "3",
            "--size",
            "16",
            "--force",
        ])
        .assert()
        .success();
    assert_eq!(std::fs::read_dir(out.join("albedo")).unwrap().count(), 3);
}

#[test]
fn plain_image_folders_load_with_alpha_or_mask_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    // 8-bit RGBA with a transparent half, a 16-bit RGB, a grayscale and a palette-free JPEG.
    let mut rgba = image::RgbaImage::new(20, 20);
    for (x, _, p) in rgba.enumerate_pixels_mut() {
        *p = image::Rgba([200, 150, 120, if x < 10 { 255 } else { 0 }]);
    }
    rgba.save(dir.join("a.png")).unwrap();
    image::ImageBuffer::<image::Rgb<u16>, _>::from_pixel(
        24,
        24,
        image::Rgb([40000u16, 30000, 20000]),
    )
    .save(dir.join("b.png"))
    .unwrap();
    image::GrayImage::from_pixel(16, 16, image::Luma([128]))
        .save(dir.join("c.png"))
        .unwrap();
    image::RgbImage::from_pixel(16, 16, image::Rgb([180, 120, 100]))
        .save(dir.join("d.jpg"))
        .unwrap();
    let data = Dataset::load(dir, 16, Transfer::Gamma22).unwrap();
    assert_eq!(
        data.items.iter().map(|i| i.id.as_str()).collect::<Vec<_>>(),
        ["a", "b", "c", "d"]
    );
    let a = &data.items[0];
    assert_eq!(a.mask[0], 1.0);
    assert_eq!(a.mask[15], 0.0);
    assert!((a.rgb[0] - (200.0f32 / 255.0).powf(2.2)).abs() < 1e-3);
    let b = &data.items[1];
    assert!(
        (b.rgb[0] - (40000.0f32 / 65535.0).powf(2.2)).abs() < 1e-3,
        "16-bit precision kept"
    );
    assert!(
        data.items[2].rgb[0] == data.items[2].rgb[256],
        "grayscale becomes equal RGB"
    );
    // A mask folder overrides alpha and must match the image's size.
    std::fs::create_dir(dir.join("mask")).unwrap();
    image::GrayImage::from_pixel(20, 20, image::Luma([255]))
        .save(dir.join("mask/a.png"))
        .unwrap();
    image::GrayImage::from_pixel(10, 10, image::Luma([255]))
        .save(dir.join("mask/b.png"))
        .unwrap();
    let err = Dataset::load(dir, 16, Transfer::Srgb)
        .unwrap_err()
        .to_string();
    assert!(err.contains("mask/b.png") && err.contains("24×24"), "{err}");
}

const TINY: &str = r#"
seed = 3
[data]
size = 16
simulate_count = 12
val_fraction = 0.25
[model]
filters = [4, 8]
head_hidden = 8
[train]
epochs = 3
batch_size = 4
lr = 1e-3
"#;

fn metrics_rows(run: &Path) -> Vec<String> {
    std::fs::read_to_string(run.join("metrics.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(str::to_string)
        .collect()
}

fn val_losses(run: &Path) -> Vec<f64> {
    metrics_rows(run)
        .iter()
        .map(|r| r.split(',').nth(2).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn train_writes_metrics_and_checkpoints_and_resume_matches_an_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("tiny.toml");
    std::fs::write(&cfg, TINY).unwrap();
    let (full, part) = (tmp.path().join("full"), tmp.path().join("part"));
    let train = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        bin().args(&args).assert().success();
    };
    train(&full, &[]);
    assert_eq!(metrics_rows(&full).len(), 3);
    assert!(
        full.join("best/model.bpk").is_file()
            && full.join("config.toml").is_file()
            && full.join("run.json").is_file()
    );
    let state: serde_json::Value =
        serde_json::from_slice(&std::fs::read(full.join("checkpoint/state.json")).unwrap())
            .unwrap();
    assert_eq!(state["epoch"], 3);
    let ckpt: Vec<_> = std::fs::read_dir(full.join("checkpoint"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        ckpt.len(),
        3,
        "state + the latest model and optimizer only: {ckpt:?}"
    );

    // Refinement: on held-out albedos the refined maps fit better than the encoder's; under
    // the light and camera the albedos were rendered with, they are the truth.
    let scenes = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/scenes");
    let evaluate = |data: &Path, extra: &[&str]| -> serde_json::Value {
        let mut args = vec![
            "evaluate",
            "--checkpoint",
            full.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = bin().args(&args).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    for (name, scene) in [
        ("heldout", None),
        ("heldout_cal", Some("fixed_d65_canon40d.toml")),
    ] {
        let dir = tmp.path().join(name);
        let mut args = vec![
            "simulate",
            "--out",
            dir.to_str().unwrap(),
            "--count",
            "4",
            "--size",
            "16",
            "--seed",
            "77",
        ];
        let path = scene.map(|s| format!("{scenes}/{s}"));
        if let Some(p) = &path {
            args.extend(["--scene", p.as_str()]);
        }
        bin().args(&args).assert().success();
    }
    let (heldout, cal) = (tmp.path().join("heldout"), tmp.path().join("heldout_cal"));
    let raw = evaluate(&heldout, &["--refine", "0"]);
    let refined = evaluate(&heldout, &[]); // the run's refine_steps: 0 in TINY
    assert_eq!(raw["psnr_db"], refined["psnr_db"]);
    let refined = evaluate(&heldout, &["--refine", "10"]);
    let psnr = |v: &serde_json::Value| v["psnr_db"].as_f64().unwrap();
    assert!(
        psnr(&refined) > psnr(&raw) + 3.0,
        "{} vs {}",
        psnr(&refined),
        psnr(&raw)
    );
    let scene_file = format!("{scenes}/fixed_d65_canon40d.toml");
    let known = evaluate(&cal, &["--refine", "10", "--scene", &scene_file]);
    assert!(known["fblood_r"].as_f64().unwrap() > 0.95, "{known}");
    assert!(known["fmel_r"].as_f64().unwrap() > 0.99, "{known}");

    // Stop after one epoch, then resume.
    train(&part, &["--stop-after", "1"]);
    assert_eq!(metrics_rows(&part).len(), 1);
    bin()
        .args(["train", "--resume", "--out", part.to_str().unwrap()])
        .assert()
        .success();
    let (a, b) = (val_losses(&full), val_losses(&part));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert!(
            (x - y).abs() <= 1e-4 * x.abs().max(1e-6),
            "resumed {y} vs uninterrupted {x}"
        );
    }
    // Training into an existing run without --resume or --force is refused.
    let o = bin()
        .args([
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            full.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_diverging_run_stops_with_a_clear_message() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("bad.toml");
    std::fs::write(&cfg, TINY.replace("lr = 1e-3", "lr = 1e30")).unwrap();
    let out = tmp.path().join("run");
    let o = bin()
        .args([
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("diverged") && err.contains("last good checkpoint"),
        "{err}"
    );
    assert!(!err.contains("panicked"));
}

#[test]
fn config_errors_name_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("typo.toml");
    std::fs::write(&cfg, TINY.replace("batch_size", "batchsize")).unwrap();
    let o = bin()
        .args([
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            tmp.path().join("r").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        err.contains("batchsize") && err.contains("typo.toml"),
        "{err}"
    );
}

#[test]
fn shipped_configs_parse() {
    for name in [
        "default.toml",
        "paper.toml",
        "calibrated.toml",
        "unet_only.toml",
    ] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("configs")
            .join(name);
        biofacenet::learn::config::TrainConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
    }
    let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/scenes");
    let mut n = 0;
    for entry in std::fs::read_dir(&scenes).unwrap() {
        let path = entry.unwrap().path();
        biofacenet::scene::Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
        n += 1;
    }
    assert!(n >= 4, "{n} scene files");
}

#[test]
fn blood_visibility_counts_pixels_blood_colours_and_falls_with_melanin() {
    let sim = biofacenet::simulate::Simulator::new(24, &Scene::default()).unwrap();
    // Sample i is type i % 6 + 1: sample 0 is type I, sample 5 type VI.
    let share = |i: usize| {
        let s = sim.sample(7, i).unwrap();
        let (v, of) = sim.blood_visible(&s, 0.8).unwrap();
        assert!(v <= of && of == s.mask.iter().filter(|&&m| m).count());
        v as f64 / of as f64
    };
    let (light, dark) = (share(0), share(5));
    assert!(light > 0.9, "type I: a 20 % change shows in {light}");
    assert!(dark < 0.5 * light, "type VI {dark} against type I {light}");
    // No change shows nowhere; halving it shows on light skin everywhere.
    let s = sim.sample(7, 0).unwrap();
    assert_eq!(sim.blood_visible(&s, 1.0).unwrap().0, 0);
    let (v, of) = sim.blood_visible(&s, 0.5).unwrap();
    assert_eq!(v, of);
}
