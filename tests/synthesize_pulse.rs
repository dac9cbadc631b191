//! `synthesize` and `pulse`: outputs, determinism, the table path against the full decode, the
//! pulse round trip and its negative control, manifests and shards, and bad input.

use std::path::{Path, PathBuf};

use assert_cmd::Command;

fn bin() -> Command {
    Command::cargo_bin("biofacenet").unwrap()
}

/// Six simulated 32 px albedos (one per Fitzpatrick type) in `dir/sim`.
fn sim(dir: &Path) -> PathBuf {
    let out = dir.join("sim");
    bin()
        .args([
            "simulate",
            "--out",
            out.to_str().unwrap(),
            "--count",
            "6",
            "--size",
            "32",
            "--seed",
            "5",
        ])
        .assert()
        .success();
    out
}

const NOISE: &str = "[video.noise]\nfull_well_e = 10000\nread_e = 10\n[video]\nquantize_bits = 8\n[video.exposure]\ntarget = 0.18\n";

fn synth(args: &[&str]) -> std::process::Output {
    bin().arg("synthesize").args(args).output().unwrap()
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

fn pulse(video: &Path, method: &str, gt: bool) -> serde_json::Value {
    let mut cmd = bin();
    cmd.args([
        "pulse",
        "--video",
        video.to_str().unwrap(),
        "--method",
        method,
    ]);
    if gt {
        cmd.args(["--gt", video.join("ppg.csv").to_str().unwrap()]);
    }
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn synthesize_writes_frames_ground_truth_and_provenance_deterministically() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = sim(tmp.path());
    let scene = tmp.path().join("noise.toml");
    std::fs::write(&scene, NOISE).unwrap();
    let truth = sim.join("sim_00002");
    let run_with = |out: &Path, seed: &str, extra: &[&str]| {
        let mut args = vec![
            "--truth",
            truth.to_str().unwrap(),
            "--ppg",
            "synthetic:hr=80",
            "--seconds",
            "4",
            "--scene",
            scene.to_str().unwrap(),
            "--seed",
            seed,
            "--npy",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = synth(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    let run = |out: &Path, seed: &str| run_with(out, seed, &[]);
    let (a, b, c) = (
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("c"),
    );
    run(&a, "1");
    run(&b, "1");
    run(&c, "2");
    let frames: Vec<_> = std::fs::read_dir(a.join("frames")).unwrap().collect();
    assert_eq!(frames.len(), 120);
    let f = |d: &Path, k: usize| {
        std::fs::read(d.join("frames").join(format!("frame_{k:05}.png"))).unwrap()
    };
    for k in [0, 57, 119] {
        assert_eq!(f(&a, k), f(&b, k), "same seed, same frame {k}");
    }
    assert_ne!(f(&a, 3), f(&c, 3), "another seed draws other noise");
    let csv = std::fs::read_to_string(a.join("ppg.csv")).unwrap();
    assert_eq!(csv.lines().count(), 121);
    assert!(csv.starts_with("frame,time_s,ppg,fblood_scale\n"));
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("meta.json")).unwrap()).unwrap();
    assert_eq!(meta["seed"], 1);
    assert_eq!(meta["frames"], 120);
    assert_eq!(
        meta["camera"], "truth",
        "a simulated truth keeps its own camera"
    );
    assert!(meta["versions"]["biofacenet"].is_string());
    assert!(meta["scene"]["video"]["noise"]["full_well_e"].is_number());
    assert!(
        meta["table_spot_check_max_abs_err_linear"]
            .as_f64()
            .unwrap()
            < 1e-4
    );
    // video.npy: (T, H, W, 3) float32 equal to the 8-bit frames.
    let npy = std::fs::read(a.join("video.npy")).unwrap();
    let header = String::from_utf8_lossy(&npy[..128]).to_string();
    assert!(header.contains("(120, 32, 32, 3)"), "{header}");
    assert!(a.join("mask.png").is_file());
    // --no-png: the same frames, only in video.npy.
    let d = tmp.path().join("d");
    run_with(&d, "1", &["--no-png"]);
    assert!(!d.join("frames").exists(), "--no-png writes no frames/");
    assert_eq!(std::fs::read(d.join("video.npy")).unwrap(), npy);
    assert!(d.join("mask.png").is_file() && d.join("ppg.csv").is_file());
    // No overwrite without --force.
    let o = synth(&[
        "--truth",
        truth.to_str().unwrap(),
        "--ppg",
        "synthetic:hr=80",
        "--seconds",
        "2",
        "--out",
        a.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
}

#[test]
fn the_table_path_agrees_with_the_full_spectral_decode() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = sim(tmp.path());
    for id in ["sim_00000", "sim_00005"] {
        let truth = sim.join(id);
        let mut frames = Vec::new();
        for path in ["table", "full"] {
            let out = tmp.path().join(format!("{id}_{path}"));
            let o = synth(&[
                "--truth",
                truth.to_str().unwrap(),
                "--ppg",
                "synthetic:hr=70",
                "--seconds",
                "1",
                "--bits",
                "16",
                "--path",
                path,
                "--out",
                out.to_str().unwrap(),
            ]);
            assert!(o.status.success(), "{}", stderr(&o));
            let meta: serde_json::Value =
                serde_json::from_slice(&std::fs::read(out.join("meta.json")).unwrap()).unwrap();
            assert_eq!(meta["render_path"], path);
            frames.push(
                image::open(out.join("frames/frame_00011.png"))
                    .unwrap()
                    .to_rgb16()
                    .into_raw(),
            );
        }
        let max = frames[0]
            .iter()
            .zip(&frames[1])
            .map(|(a, b)| (*a as i32 - *b as i32).abs())
            .max()
            .unwrap();
        // 16-bit sRGB codes: the table (128², cube-root axes) is within a few codes of the decode.
        assert!(max <= 4, "{id}: max difference {max} codes of 65535");
    }
}

#[test]
fn pos_recovers_the_pulse_and_the_negative_control_is_detected() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = sim(tmp.path());
    let scene = tmp.path().join("noise.toml");
    std::fs::write(&scene, NOISE).unwrap();
    for id in ["sim_00000", "sim_00003", "sim_00005"] {
        let truth = sim.join(id);
        let make = |out: &Path, modulation: &str| {
            let o = synth(&[
                "--truth",
                truth.to_str().unwrap(),
                "--ppg",
                "synthetic:hr=84,seed=2",
                "--seconds",
                "40",
                "--scene",
                scene.to_str().unwrap(),
                "--modulation",
                modulation,
                "--size",
                "48",
                "--out",
                out.to_str().unwrap(),
            ]);
            assert!(o.status.success(), "{}", stderr(&o));
        };
        let (on, off) = (
            tmp.path().join(format!("{id}_on")),
            tmp.path().join(format!("{id}_off")),
        );
        make(&on, "depth");
        make(&off, "none");
        let r = pulse(&on, "pos", true);
        let m = &r["methods"][0]["metrics"];
        assert!(m["hr_mae_bpm"].as_f64().unwrap() < 1.0, "{id}: {m}");
        assert!(
            m["waveform_pearson_r"].as_f64().unwrap().abs() > 0.8,
            "{id}: {m}"
        );
        // The control has the same ground truth file; its pulse is noise.
        std::fs::copy(on.join("ppg.csv"), off.join("gt.csv")).unwrap();
        let out = bin()
            .args([
                "pulse",
                "--video",
                off.to_str().unwrap(),
                "--method",
                "pos",
                "--gt",
                off.join("gt.csv").to_str().unwrap(),
            ])
            .output()
            .unwrap();
        let c: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let cm = &c["methods"][0]["metrics"];
        assert!(
            cm["snr_db_mean"].as_f64().unwrap() < m["snr_db_mean"].as_f64().unwrap() - 6.0,
            "{id}: control SNR {cm} vs {m}"
        );
        assert!(
            cm["waveform_pearson_r"].as_f64().unwrap().abs() < 0.3,
            "{id}: {cm}"
        );
    }
}

#[test]
fn recordings_resample_and_ratio_needs_a_positive_signal() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = sim(tmp.path());
    let truth = sim.join("sim_00001");
    let rec = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/ppg/heartpy_data2_117hz.csv");
    let out = tmp.path().join("rec");
    let o = synth(&[
        "--truth",
        truth.to_str().unwrap(),
        "--ppg",
        rec.to_str().unwrap(),
        "--seconds",
        "5",
        "--modulation",
        "ratio",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // A zero-crossing PPG: ratio is refused, depth works.
    let zc = tmp.path().join("zc.csv");
    let mut text = String::from("time_s,ppg\n");
    for i in 0..600 {
        text += &format!("{},{}\n", i as f64 / 100.0, (i as f64 * 0.08).sin());
    }
    std::fs::write(&zc, text).unwrap();
    let o = synth(&[
        "--truth",
        truth.to_str().unwrap(),
        "--ppg",
        zc.to_str().unwrap(),
        "--seconds",
        "5",
        "--modulation",
        "ratio",
        "--out",
        tmp.path().join("r").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("strictly positive"), "{}", stderr(&o));
    assert!(!tmp.path().join("r").exists(), "nothing written on error");
    let o = synth(&[
        "--truth",
        truth.to_str().unwrap(),
        "--ppg",
        zc.to_str().unwrap(),
        "--seconds",
        "5",
        "--out",
        tmp.path().join("d").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Too short for the video.
    let o = synth(&[
        "--truth",
        truth.to_str().unwrap(),
        "--ppg",
        zc.to_str().unwrap(),
        "--seconds",
        "9",
        "--out",
        tmp.path().join("s").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("s long"), "{}", stderr(&o));
}

#[test]
fn bad_ppg_files_name_the_file_and_line() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = sim(tmp.path());
    let truth = sim.join("sim_00001");
    let cases = [
        ("time_s,ppg\n0,1\n0.01,abc\n", "line 3"),
        ("time_s,ppg\n0,1\n0.01,2\n0.05,3\n", "uniform"),
        ("a,b\n0,1\n", "time_s,ppg"),
        ("1\n2\n3\n", "--ppg-rate"),
        ("time_s,ppg\n0,1\n0.01,inf\n", "finite"),
        ("", "at least one row"),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let f = tmp.path().join(format!("bad{i}.csv"));
        std::fs::write(&f, text).unwrap();
        let o = synth(&[
            "--truth",
            truth.to_str().unwrap(),
            "--ppg",
            f.to_str().unwrap(),
            "--seconds",
            "1",
            "--out",
            tmp.path().join(format!("o{i}")).to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "case {i}");
        let e = stderr(&o);
        assert!(
            e.contains(want) && e.contains(&format!("bad{i}.csv")),
            "case {i}: {e}"
        );
    }
    // A scene with an unknown effect key is named, and so is an unknown noise generator, with
    // the two there are; neither writes anything.
    let scene = tmp.path().join("s.toml");
    let with_scene = |toml: &str, out: &Path| {
        std::fs::write(&scene, toml).unwrap();
        synth(&[
            "--truth",
            truth.to_str().unwrap(),
            "--ppg",
            "synthetic:hr=70",
            "--seconds",
            "1",
            "--scene",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let o = with_scene("[video.noise]\nfull_well = 3\n", &tmp.path().join("x"));
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("full_well"), "{}", stderr(&o));
    let out = tmp.path().join("y");
    let o = with_scene("[video.noise]\ngenerator = \"fast\"\n", &out);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("fast") && e.contains("ziggurat"), "{e}");
    assert!(!out.exists());
}

#[test]
fn manifest_shards_split_the_jobs_and_effects_stay_finite() {
    let tmp = tempfile::tempdir().unwrap();
    let _ = sim(tmp.path());
    let effects = tmp.path().join("effects.toml");
    std::fs::write(
        &effects,
        "[video.motion]\nstep_px = 0.3\nmax_px = 2\n[video.intensity]\nflicker = 0.02\nflicker_hz = 0.3\ndrift = 0.05\n[video.noise]\n",
    )
    .unwrap();
    let mut m = String::new();
    for i in 0..3 {
        m += &format!(
            "[[job]]\nout = \"v{i}\"\nppg = \"synthetic:hr={}\"\ntruth = \"sim/sim_0000{i}\"\nscene = \"effects.toml\"\nseconds = 2\n\n",
            60 + 10 * i
        );
    }
    std::fs::write(tmp.path().join("jobs.toml"), m).unwrap();
    let o = bin()
        .args([
            "synthesize",
            "--manifest",
            tmp.path().join("jobs.toml").to_str().unwrap(),
            "--shard",
            "1/2",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        !tmp.path().join("v0").exists()
            && tmp.path().join("v1").exists()
            && !tmp.path().join("v2").exists()
    );
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tmp.path().join("v1/meta.json")).unwrap()).unwrap();
    assert_eq!(
        meta["seed"], 1,
        "a manifest job's seed defaults to its index"
    );
    // Motion erodes the pulse mask inside the face.
    let mask = image::open(tmp.path().join("v1/mask.png"))
        .unwrap()
        .to_luma8();
    let src = image::open(tmp.path().join("sim/mask/sim_00001.png"))
        .unwrap()
        .to_luma8();
    let count = |m: &image::GrayImage| m.pixels().filter(|p| p[0] > 127).count();
    assert!(count(&mask) > 0 && count(&mask) < count(&src));
    let r = pulse(&tmp.path().join("v1"), "all", true);
    for m in r["methods"].as_array().unwrap() {
        assert!(m["clip_hr_bpm"].is_null() || m["clip_hr_bpm"].as_f64().unwrap().is_finite());
    }
    let o = bin()
        .args([
            "synthesize",
            "--manifest",
            tmp.path().join("jobs.toml").to_str().unwrap(),
            "--shard",
            "2/2",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_face_rendered_on_the_mesh_moves_keeps_its_pulse_and_writes_masks_and_poses() {
    let tmp = tempfile::tempdir().unwrap();
    let sim_dir = tmp.path().join("sim_mesh");
    bin()
        .args([
            "simulate",
            "--out",
            sim_dir.to_str().unwrap(),
            "--count",
            "6",
        ])
        .args(["--size", "64", "--seed", "5", "--layout", "mesh"])
        .assert()
        .success();
    let scene = tmp.path().join("face.toml");
    std::fs::write(
        &scene,
        format!(
            "{NOISE}[render]\nsize = 64\nsupersample = 2\n[render.motion]\nstep_deg = 0.3\nmax_deg = 6.0\nstep_cm = 0.03\nmax_cm = 0.8\n"
        ),
    )
    .unwrap();
    let run = |out: &Path| {
        let o = synth(&[
            "--truth",
            sim_dir.join("sim_00004").to_str().unwrap(),
            "--ppg",
            "synthetic:hr=75,seed=2",
            "--scene",
            scene.to_str().unwrap(),
            "--seconds",
            "20",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    let (a, b) = (tmp.path().join("face_a"), tmp.path().join("face_b"));
    run(&a);
    run(&b);
    // Deterministic given the seed: frames, masks and poses byte for byte.
    for f in [
        "frames/frame_00000.png",
        "frames/frame_00599.png",
        "masks/mask_00300.png",
        "poses.csv",
    ] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
    assert_eq!(std::fs::read_dir(a.join("masks")).unwrap().count(), 600);
    // The PPG's own HR is recorded, as `dataset` records a video's (what `rppg evaluate` scores
    // against as the truth).
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("meta.json")).unwrap()).unwrap();
    let hr = meta["ppg_mean_hr_bpm"].as_f64().unwrap();
    assert!((hr - 75.0).abs() < 2.0, "{hr}");
    // The head moves: poses change, and the masks of the first and a late frame differ.
    let poses = std::fs::read_to_string(a.join("poses.csv")).unwrap();
    let last: Vec<f64> = poses
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(last[2..5].iter().any(|v| v.abs() > 0.5), "{last:?}");
    let m0 = image::open(a.join("masks/mask_00000.png"))
        .unwrap()
        .to_luma8();
    let m1 = image::open(a.join("masks/mask_00599.png"))
        .unwrap()
        .to_luma8();
    let skin0 = m0.pixels().filter(|p| p[0] > 127).count();
    assert!(skin0 > 800, "{skin0} skin pixels in frame 0");
    assert_ne!(m0.as_raw(), m1.as_raw());
    // The pulse survives rendering and motion (per-frame masks), at the true rate.
    let r = pulse(&a, "pos", true);
    let m = &r["methods"][0]["metrics"];
    assert!(m["hr_mae_bpm"].as_f64().unwrap() < 3.0, "{m}");
    assert!(m["waveform_pearson_r"].as_f64().unwrap().abs() > 0.6, "{m}");
}

#[test]
fn video_files_go_through_ffmpeg_or_name_it() {
    let tmp = tempfile::tempdir().unwrap();
    let sims = sim(tmp.path());
    let out = tmp.path().join("enc");
    let have_ffmpeg = std::process::Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success());
    let o = synth(&[
        "--truth",
        sims.join("sim_00001").to_str().unwrap(),
        "--ppg",
        "synthetic:hr=70",
        "--seconds",
        "2",
        "--encode",
        "--out",
        out.to_str().unwrap(),
    ]);
    if !have_ffmpeg {
        // No ffmpeg: a clear error that names it, and nothing left behind.
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("ffmpeg"), "{}", stderr(&o));
        assert!(!out.exists());
        let fake = tmp.path().join("clip.mkv");
        std::fs::write(&fake, b"not a video").unwrap();
        let p = bin()
            .args(["pulse", "--video", fake.to_str().unwrap()])
            .output()
            .unwrap();
        assert_eq!(p.status.code(), Some(2));
        assert!(stderr(&p).contains("ffmpeg"), "{}", stderr(&p));
        return;
    }
    // With ffmpeg: the lossless file decodes to the frames' own trace.
    assert!(o.status.success(), "{}", stderr(&o));
    let from_frames = pulse(&out, "green", false);
    let video = out.join("video.mkv");
    let p = bin()
        .args([
            "pulse",
            "--video",
            video.to_str().unwrap(),
            "--method",
            "green",
        ])
        .output()
        .unwrap();
    assert!(p.status.success(), "{}", stderr(&p));
    let from_file: serde_json::Value = serde_json::from_slice(&p.stdout).unwrap();
    assert_eq!(from_frames["frames"], from_file["frames"]);
    assert_eq!(
        from_frames["methods"][0]["clip_hr_bpm"],
        from_file["methods"][0]["clip_hr_bpm"]
    );
}

#[test]
fn a_layered_truth_renders_with_its_preset_and_its_default_depth() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = tmp.path().join("sim");
    bin()
        .args([
            "simulate",
            "--out",
            sim.to_str().unwrap(),
            "--count",
            "2",
            "--size",
            "24",
            "--seed",
            "3",
            "--preset",
            "layered",
        ])
        .assert()
        .success();
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(sim.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["scene"]["spectral"]["preset"], "layered");
    let truth = sim.join("sim_00001");
    let video = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "--truth",
            truth.to_str().unwrap(),
            "--ppg",
            "synthetic:hr=70",
            "--seconds",
            "2",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = synth(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let meta: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("meta.json")).unwrap()).unwrap();
        let csv = std::fs::read_to_string(out.join("ppg.csv")).unwrap();
        let scale: Vec<f64> = csv
            .lines()
            .skip(1)
            .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
            .collect();
        let (lo, hi) = scale
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        assert_eq!(meta["preset"], meta["scene"]["spectral"]["preset"]);
        assert!((meta["modulation"]["depth"].as_f64().unwrap() - (hi - 1.0)).abs() < 1e-9);
        assert_eq!(meta["blood_scale"]["max"].as_f64().unwrap(), hi);
        assert_eq!(meta["blood_scale"]["min"].as_f64().unwrap(), lo);
        (meta["scene"]["spectral"]["preset"].clone(), lo, hi)
    };
    let (preset, lo, hi) = video(&tmp.path().join("a"), &[]);
    assert_eq!(preset, "layered", "the truth's preset");
    assert!(
        (lo - 0.985).abs() < 1e-9 && (hi - 1.015).abs() < 1e-9,
        "{lo} {hi}"
    );
    let (preset, lo, hi) = video(&tmp.path().join("b"), &["--preset", "paper"]);
    assert_eq!(preset, "paper", "--preset overrides");
    assert!(
        (lo - 0.95).abs() < 1e-9 && (hi - 1.05).abs() < 1e-9,
        "{lo} {hi}"
    );
    let (_, lo, hi) = video(&tmp.path().join("c"), &["--depth", "0.1"]);
    assert!(
        (lo - 0.9).abs() < 1e-9 && (hi - 1.1).abs() < 1e-9,
        "{lo} {hi}"
    );
}
