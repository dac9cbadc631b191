//! `dataset`: balanced types, the UBFC layout against our own frames, shards merged against
//! one run, a killed run resumed against an uninterrupted one, bad configs; and
//! `synthesize --skin-type`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use assert_cmd::Command;
use biofacenet::physics::skin::Preset;
use biofacenet::video::synthesize::retone::tone_ranges;

fn bin() -> Command {
    Command::cargo_bin("biofacenet").unwrap()
}

fn data_ppg() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/ppg")
}

/// 4 identities × 3 types = 12 videos of `seconds` at 48 px, both layouts.
fn config(dir: &Path, seconds: f64, extra: &str) -> PathBuf {
    let text = format!(
        r#"seed = 11
seconds = {seconds}
size = 48
layouts = ["ubfc", "biofacenet"]
[identities]
simulated = 4
[skin]
types = ["I", "II", "III", "IV", "V", "VI"]
per_identity = 3
[split]
train = 0.5
val = 0.25
[ppg]
recordings = "{}"
hr_bpm = [50.0, 120.0]
hrv = [0.0, 0.05]
[scene]
illuminants = ["daylight", "a", "f11"]
sh_strength = [0.1, 0.5]
sh_max_deg = 30.0
flicker = [0.0, 0.01]
flicker_hz = [0.5, 10.0]
exposure_target = [0.12, 0.25]
{extra}"#,
        data_ppg().display()
    );
    let p = dir.join("dataset.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn run(cfg: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let o = bin()
        .args([
            "dataset",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// Every file under `root` (relative path → bytes).
fn tree(root: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    p.strip_prefix(root).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

fn copy_into(from: &Path, to: &Path) {
    for (rel, bytes) in tree(from) {
        let p = to.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, bytes).unwrap();
    }
}

#[test]
fn a_dataset_is_balanced_and_its_ubfc_videos_are_our_frames() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config(tmp.path(), 2.0, "");
    let out = tmp.path().join("ds");
    let s = run(&cfg, &out, &[]);
    assert_eq!(s["videos"], 12);
    assert_eq!(s["made"], 12);
    assert!(
        !out.join(".staging").exists(),
        "a finished run left its staging folder"
    );
    // Every type within one of N/6 = 2.
    for t in s["types"].as_array().unwrap() {
        assert_eq!(t["videos"], 2, "{t}");
    }
    // Each measured group's mean Lab in its measured ranges (the layered preset).
    let groups = s["groups"].as_array().unwrap();
    assert_eq!(groups.len(), 4);
    for g in groups {
        assert!(
            g["within"].as_array().unwrap().iter().all(|w| w == true),
            "{g}"
        );
    }
    let csv = std::fs::read_to_string(out.join("dataset.csv")).unwrap();
    let rows: Vec<Vec<String>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    assert_eq!(rows.len(), 12);
    // One identity never spans two splits; all three splits are used.
    let mut split_of: BTreeMap<String, String> = BTreeMap::new();
    for r in &rows {
        let prev = split_of.insert(r[2].clone(), r[12].clone());
        assert!(prev.is_none_or(|p| p == r[12]), "{r:?}");
    }
    let splits: std::collections::BTreeSet<&String> = split_of.values().collect();
    assert_eq!(splits.len(), 3, "{split_of:?}");
    // The UBFC layout: vid.avi holds exactly our 8-bit frames; ground_truth.txt line 1 is the
    // PPG, one value per frame, equal to ppg.csv's.
    for r in &rows {
        let subject = &r[1];
        let (w, h, rgb) =
            biofacenet::video::avi::read_avi(&out.join("ubfc").join(subject).join("vid.avi"))
                .unwrap();
        assert_eq!((w, h), (48, 48));
        let frames = rgb.len() / (48 * 48 * 3);
        assert_eq!(frames, 60);
        let gt = std::fs::read_to_string(out.join("ubfc").join(subject).join("ground_truth.txt"))
            .unwrap();
        let line1: Vec<f64> = gt
            .lines()
            .next()
            .unwrap()
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(line1.len(), frames);
        let own = out.join("videos").join(subject);
        let ppg_csv = std::fs::read_to_string(own.join("ppg.csv")).unwrap();
        for (k, line) in ppg_csv.lines().skip(1).enumerate() {
            let v: f64 = line.split(',').nth(2).unwrap().parse().unwrap();
            assert!(
                (v - line1[k]).abs() <= 1e-7 * v.abs().max(1.0),
                "{subject} frame {k}"
            );
        }
        for k in [0, frames / 2, frames - 1] {
            let png = image::open(own.join("frames").join(format!("frame_{k:05}.png")))
                .unwrap()
                .to_rgb8();
            let n = 48 * 48 * 3;
            assert_eq!(
                png.as_raw()[..],
                rgb[k * n..(k + 1) * n],
                "{subject} frame {k}"
            );
        }
    }
}

#[test]
fn shards_merge_to_one_run_and_a_killed_run_resumes_to_the_same_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config(tmp.path(), 12.0, "");
    let one = tmp.path().join("one");
    run(&cfg, &one, &[]);
    let reference = tree(&one);

    // Two shards into two folders, merged by copying: byte for byte one run's dataset.
    let merged = tmp.path().join("merged");
    for s in ["0/2", "1/2"] {
        let part = tmp.path().join(format!("part{}", &s[..1]));
        let r = run(&cfg, &part, &["--shard", s]);
        assert_eq!(r["made"], 6);
        copy_into(&part, &merged);
    }
    assert_eq!(
        tree(&merged).keys().collect::<Vec<_>>(),
        reference.keys().collect::<Vec<_>>()
    );
    assert!(
        tree(&merged) == reference,
        "merged shards differ from one run"
    );

    // Killed mid-video: once a video is being staged after at least two finished, SIGKILL.
    let killed = tmp.path().join("killed");
    let mut child = std::process::Command::new(assert_cmd::cargo::cargo_bin("biofacenet"))
        .args([
            "dataset",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            killed.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    let done = |d: &Path| std::fs::read_dir(d).map(|r| r.count()).unwrap_or(0);
    loop {
        let staging = killed.join(".staging");
        if done(&killed.join("videos")) >= 2 && done(&staging) > 0 {
            break;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it could be killed"
        );
        assert!(started.elapsed().as_secs() < 300);
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let finished = done(&killed.join("videos"));
    assert!(finished < 12, "killed after every video was done");
    let r = run(&cfg, &killed, &[]);
    assert_eq!(
        r["skipped"].as_u64().unwrap() + r["made"].as_u64().unwrap(),
        12
    );
    assert!(r["made"].as_u64().unwrap() >= 1);
    assert!(
        tree(&killed) == reference,
        "the resumed dataset differs from one run"
    );
    assert!(!killed.join(".staging").exists());
    // Without --force, a different config into the same folder is refused.
    let other = config(tmp.path(), 3.0, "");
    let o = bin()
        .args([
            "dataset",
            "--config",
            other.to_str().unwrap(),
            "--out",
            one.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
}

#[test]
fn bad_configs_exit_2_naming_the_field_and_leave_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let empty = tmp.path().join("no_photos");
    std::fs::create_dir_all(&empty).unwrap();
    let short = tmp.path().join("short_ppg");
    std::fs::create_dir_all(&short).unwrap();
    let csv: String = std::iter::once("time_s,ppg\n".to_string())
        .chain((0..100).map(|k| format!("{},{}\n", k as f64 / 30.0, (k as f64 * 0.7).sin() + 2.0)))
        .collect();
    std::fs::write(short.join("short.csv"), csv).unwrap();
    let base = config(tmp.path(), 4.0, "");
    let text = std::fs::read_to_string(&base).unwrap();
    let cases: Vec<(String, &str, &[&str])> = vec![
        (
            text.replace("seed = 11", "seed = 11\ncolour = 3"),
            "colour",
            &[],
        ),
        (
            text.replace(
                "simulated = 4",
                &format!("simulated = 4\nphotos = \"{}\"", empty.display()),
            ),
            "identities.photos",
            &["--checkpoint", "runs/none"],
        ),
        (
            text.replace(
                &data_ppg().display().to_string(),
                &short.display().to_string(),
            )
            .replace("hr_bpm = [50.0, 120.0]\n", ""),
            "ppg.recordings",
            &[],
        ),
        (text.replace("\"VI\"]", "\"VII\"]"), "skin.types", &[]),
        (text.clone(), "--shard", &["--shard", "3/2"]),
        (
            text.replace("per_identity = 3", "per_identity = 9"),
            "skin.per_identity",
            &[],
        ),
        (text.replace("sh_max_deg", "sh_maxdeg"), "sh_maxdeg", &[]),
        (
            text.replace("flicker = [0.0, 0.01]", "flicker = [0.2, 0.01]"),
            "scene.flicker",
            &[],
        ),
        (
            text.replace(
                "exposure_target",
                "specular_f0 = [0.0, 0.5]\nexposure_target",
            ),
            "scene.specular_f0",
            &[],
        ),
    ];
    for (k, (toml, field, extra)) in cases.iter().enumerate() {
        let cfg = tmp.path().join(format!("bad{k}.toml"));
        std::fs::write(&cfg, toml).unwrap();
        let out = tmp.path().join(format!("out{k}"));
        let o = bin()
            .args([
                "dataset",
                "--config",
                cfg.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
            .args(*extra)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{field}: {err}");
        assert!(err.contains(field), "{field}: {err}");
        assert!(!out.exists(), "{field}: left {}", out.display());
    }
}

#[test]
fn synthesize_re_tones_a_face_to_the_type_asked_for() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = tmp.path().join("sim");
    bin()
        .args([
            "simulate",
            "--out",
            sim.to_str().unwrap(),
            "--count",
            "1",
            "--size",
            "32",
            "--seed",
            "5",
        ])
        .assert()
        .success();
    let out = tmp.path().join("vid");
    bin()
        .args([
            "synthesize",
            "--truth",
            sim.join("sim_00000").to_str().unwrap(),
        ])
        .args([
            "--ppg",
            "synthetic:hr=70",
            "--seconds",
            "1",
            "--skin-type",
            "VI",
            "--out",
            out.to_str().unwrap(),
        ])
        .assert()
        .success();
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("meta.json")).unwrap()).unwrap();
    let edit = &meta["skin_type_edit"];
    assert_eq!(edit["skin_type"], 6);
    // Type VI's re-tone range in the set's skin model (`retone::tone_ranges`).
    let preset = match meta["preset"].as_str().unwrap() {
        "layered" => Preset::Layered,
        _ => Preset::Paper,
    };
    let (lo, hi) = tone_ranges(preset).unwrap()[5];
    let after = edit["level_after"].as_f64().unwrap();
    assert!((lo..=hi).contains(&after), "{edit}");
    let o = bin()
        .args([
            "synthesize",
            "--truth",
            sim.join("sim_00000").to_str().unwrap(),
        ])
        .args([
            "--ppg",
            "synthetic:hr=70",
            "--seconds",
            "1",
            "--skin-type",
            "VII",
            "--out",
        ])
        .arg(tmp.path().join("bad"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--skin-type"));
}

/// A tiny trained run (as `tests/export_decompose.rs` trains), to decompose photos.
fn tiny_run(dir: &Path) -> PathBuf {
    let cfg = dir.join("tiny.toml");
    std::fs::write(
        &cfg,
        "seed = 11\n[data]\nsize = 16\nsimulate_count = 8\nval_fraction = 0.25\n[model]\nfilters = [4, 8]\nhead_hidden = 8\n[train]\nepochs = 1\nbatch_size = 4\n",
    )
    .unwrap();
    let run = dir.join("run");
    bin()
        .args([
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
        ])
        .assert()
        .success();
    run
}

#[test]
fn photo_identities_are_decomposed_once_and_re_toned_in_their_checkpoints_units() {
    let tmp = tempfile::tempdir().unwrap();
    let ckpt = tiny_run(tmp.path());
    let photos = tmp.path().join("photos");
    std::fs::create_dir_all(&photos).unwrap();
    let samples = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/samples");
    for f in ["astronaut.png", "astronaut_landmarks.csv"] {
        std::fs::copy(samples.join(f), photos.join(f)).unwrap();
    }
    let text = std::fs::read_to_string(config(tmp.path(), 1.0, "")).unwrap();
    let text = text
        .replace(
            "simulated = 4",
            &format!("simulated = 0\nphotos = \"{}\"", photos.display()),
        )
        .replace("per_identity = 3", "per_identity = 2")
        .replace(
            "types = [\"I\", \"II\", \"III\", \"IV\", \"V\", \"VI\"]",
            "types = [\"II\", \"VI\"]",
        );
    let cfg = tmp.path().join("photos.toml");
    std::fs::write(&cfg, text).unwrap();
    let out = tmp.path().join("ds");
    // Without a checkpoint: exit 2 naming it, nothing written.
    let o = bin()
        .args([
            "dataset",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--checkpoint"));
    assert!(!out.exists());
    let s = run(&cfg, &out, &["--checkpoint", ckpt.to_str().unwrap()]);
    assert_eq!(s["made"], 2);
    let csv = std::fs::read_to_string(out.join("dataset.csv")).unwrap();
    assert!(
        csv.lines()
            .skip(1)
            .all(|l| l.contains(",photo_astronaut,photo,")),
        "{csv}"
    );
    let ranges = tone_ranges(Preset::Paper).unwrap();
    for (subject, (lo, hi)) in [("subject1", ranges[1]), ("subject2", ranges[5])] {
        // The tiny run is trained with the `paper` preset: its re-tone ranges, as light as the
        // calibrated model's types II and VI.
        let meta: serde_json::Value = serde_json::from_slice(
            &std::fs::read(out.join("videos").join(subject).join("meta.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(meta["preset"], "paper");
        let after = meta["skin_type_edit"]["level_after"].as_f64().unwrap();
        assert!((lo..=hi).contains(&after), "{subject}: {after}");
        assert_eq!(
            std::fs::read_dir(out.join("videos").join(subject).join("frames"))
                .unwrap()
                .count(),
            30
        );
    }
}
