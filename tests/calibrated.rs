//! A calibrated capture (light and camera known, `train --scene`): the per-pixel branch taught
//! by the physics decoder recovers blood that the paper's encoder, trained on the same albedos
//! for the same epochs, does not.

use std::path::Path;

use assert_cmd::Command;

fn bin() -> Command {
    Command::cargo_bin("biofacenet").expect("the biofacenet binary")
}

fn scene() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("configs/scenes/calibrated_d65_canon40d.toml")
        .display()
        .to_string()
}

fn simulate(out: &Path, count: &str, seed: &str) {
    bin()
        .args(["simulate", "--out", out.to_str().unwrap(), "--count", count])
        .args(["--size", "16", "--seed", seed, "--scene", &scene()])
        .assert()
        .success();
}

/// Train `config` on `data` under the calibrated scene; evaluate on `held_out`: fblood r.
fn fblood_r(dir: &Path, name: &str, config: &str, data: &Path, held_out: &Path) -> f64 {
    let cfg = dir.join(format!("{name}.toml"));
    std::fs::write(&cfg, config).unwrap();
    let run = dir.join(name);
    bin()
        .args([
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--scene",
            &scene(),
        ])
        .args([
            "--data",
            data.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
        ])
        .assert()
        .success();
    let out = bin()
        .args(["evaluate", "--checkpoint", run.to_str().unwrap()])
        .args(["--data", held_out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    m["fblood_r"]
        .as_f64()
        .expect("fblood_r on a set with truth")
}

const BASE: &str = "seed = 1
[data]
size = 16
val_fraction = 0.25
[model]
filters = [4, 8]
head_hidden = 8
[train]
epochs = 2
batch_size = 8
";

#[test]
fn a_calibrated_mini_run_recovers_blood_the_paper_encoder_does_not() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, held_out) = (tmp.path().join("sim"), tmp.path().join("held_out"));
    simulate(&data, "24", "5");
    simulate(&held_out, "12", "6");
    let paper = fblood_r(tmp.path(), "paper", BASE, &data, &held_out);
    let taught = BASE
        .replace("head_hidden = 8", "head_hidden = 8\npixel_hidden = 16")
        .replace(
            "batch_size = 8",
            "batch_size = 8\npixel_steps = 600\npixel_lr = 0.01\nw_pixel = 1.0",
        );
    let ours = fblood_r(tmp.path(), "taught", &taught, &data, &held_out);
    assert!(
        ours > 0.5 && ours > paper + 0.4,
        "held-out fblood r: taught {ours:.3}, paper {paper:.3}"
    );
    assert!(tmp.path().join("taught/pixel_lessons.json").is_file());
}
