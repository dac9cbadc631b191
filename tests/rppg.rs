//! `rppg`: training on a dataset and resuming, evaluation per group, predict, and bad input.

use std::path::{Path, PathBuf};

use assert_cmd::Command;

fn bin() -> Command {
    Command::cargo_bin("biofacenet").unwrap()
}

/// A 6-video dataset (3 identities × 2 types, 8 s at 32 px, our layout and UBFC-rPPG's) in
/// `dir/ds`.
fn dataset(dir: &Path) -> PathBuf {
    let cfg = dir.join("ds.toml");
    std::fs::write(
        &cfg,
        "seed = 5\nseconds = 8.0\nsize = 32\nlayouts = [\"biofacenet\", \"ubfc\"]\n[identities]\nsimulated = 3\n[skin]\ntypes = [\"I\", \"II\", \"III\", \"IV\", \"V\", \"VI\"]\nper_identity = 2\n[split]\ntrain = 0.34\nval = 0.33\n[ppg]\nhr_bpm = [60.0, 100.0]\n",
    )
    .unwrap();
    let out = dir.join("ds");
    bin()
        .args([
            "dataset",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .assert()
        .success();
    out
}

/// The `method` of each entry of an evaluation report's `methods`.
fn method_names(r: &serde_json::Value) -> Vec<&str> {
    r["methods"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["method"].as_str().unwrap())
        .collect()
}

fn train_cfg(dir: &Path, epochs: usize) -> PathBuf {
    let p = dir.join(format!("rppg{epochs}.toml"));
    std::fs::write(
        &p,
        format!("seed = 2\n[data]\nsize = 16\nchunk = 32\n[train]\nepochs = {epochs}\nbatch_size = 4\nlr = 0.003\nspectral_weight = 0.5\nintegrated_weight = 0.25\nspeed_share = 0.5\nnoise_share = 0.5\n"),
    )
    .unwrap();
    p
}

fn train(data: &Path, out: &Path, cfg: &Path, extra: &[&str]) -> std::process::Output {
    bin()
        .args([
            "rppg",
            "train",
            "--data",
            data.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--config", cfg.to_str().unwrap()])
        .args(extra)
        .output()
        .unwrap()
}

/// The 6-video dataset and a PhysNet trained on it for one epoch, in `dir`.
fn trained(dir: &Path) -> (PathBuf, PathBuf) {
    let ds = dataset(dir);
    let run = dir.join("run");
    let o = train(&ds, &run, &train_cfg(dir, 1), &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (ds, run)
}

#[test]
fn training_resumes_to_the_uninterrupted_run_and_evaluate_scores_each_group() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path());
    let full = tmp.path().join("full");
    let o = train(&ds, &full, &train_cfg(tmp.path(), 2), &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let metrics = std::fs::read_to_string(full.join("metrics.csv")).unwrap();
    assert_eq!(metrics.lines().count(), 3, "{metrics}");
    // The objective and, apart, its Pearson and spectral terms, all finite.
    for row in metrics.lines().skip(1) {
        let f: Vec<f64> = row.split(',').map(|v| v.parse().unwrap()).collect();
        assert!(f.len() == 8 && f.iter().all(|v| v.is_finite()), "{row}");
        assert!(
            (f[2] - (f[5] + 0.5 * f[6] + 0.25 * f[7])).abs() < 1e-5,
            "{row}"
        );
    }
    assert!(full.join("best/model.bpk").is_file() && full.join("checkpoint/optim.bpk").is_file());
    // One epoch, then --resume with the two-epoch config saved in the run.
    let part = tmp.path().join("part");
    assert!(
        train(&ds, &part, &train_cfg(tmp.path(), 1), &[])
            .status
            .success()
    );
    std::fs::write(
        part.join("config.toml"),
        std::fs::read(full.join("config.toml")).unwrap(),
    )
    .unwrap();
    let o = train(&ds, &part, &train_cfg(tmp.path(), 1), &["--resume"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let losses = |run: &Path| -> Vec<String> {
        std::fs::read_to_string(run.join("metrics.csv"))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').take(3).collect::<Vec<_>>().join(","))
            .collect()
    };
    assert_eq!(losses(&part), losses(&full));
    // Without --force an existing run is not overwritten.
    let o = train(&ds, &full, &train_cfg(tmp.path(), 2), &[]);
    assert_eq!(o.status.code(), Some(2));
    // Evaluate on the test split, with the baselines: per group rows, finite metrics.
    let o = bin()
        .args([
            "rppg",
            "evaluate",
            "--checkpoint",
            full.to_str().unwrap(),
            "--data",
            ds.to_str().unwrap(),
            "--baselines",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["videos"].as_array().unwrap().len(), 2);
    let methods = method_names(&r);
    assert_eq!(methods, ["physnet", "pos", "chrom"]);
    for m in r["methods"].as_array().unwrap() {
        assert!(m["overall"]["mae_bpm"].as_f64().unwrap().is_finite(), "{m}");
        assert!(!m["groups"].as_array().unwrap().is_empty());
    }
    pulse_reads_with_the_trained_network(&full, &ds.join("videos/subject1"));
}

/// `pulse --method physnet` reads a video with the run beside the classical methods, through
/// the same preparation as training (the network's input equals the training chunks').
fn pulse_reads_with_the_trained_network(run: &Path, video: &Path) {
    let pulse = |method: &str, ckpt: bool| {
        let mut c = bin();
        c.args([
            "pulse",
            "--video",
            video.to_str().unwrap(),
            "--method",
            method,
        ]);
        c.args(["--gt", video.join("ppg.csv").to_str().unwrap()]);
        if ckpt {
            c.args(["--checkpoint", run.to_str().unwrap()]);
        }
        c.output().unwrap()
    };
    let names = |o: &std::process::Output| -> Vec<String> {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        for m in r["methods"].as_array().unwrap() {
            assert!(m["clip_hr_bpm"].as_f64().unwrap().is_finite(), "{m}");
            assert!(
                m["metrics"]["hr_mae_bpm"].as_f64().unwrap().is_finite(),
                "{m}"
            );
        }
        r["methods"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["method"].as_str().unwrap().to_string())
            .collect()
    };
    assert_eq!(names(&pulse("physnet", true)), ["physnet"]);
    assert_eq!(
        names(&pulse("all", true)),
        ["pos", "chrom", "green", "physnet"]
    );
    assert_eq!(names(&pulse("all", false)), ["pos", "chrom", "green"]);
    let o = pulse("physnet", false);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--checkpoint"));
    // The toolbox's weights with the wrong shapes: exit 2 naming the file.
    let fixture =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/physnet_wrong_shape.pth");
    let o = bin()
        .args([
            "pulse",
            "--video",
            video.to_str().unwrap(),
            "--method",
            "physnet",
        ])
        .args(["--checkpoint", fixture.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("physnet_wrong_shape.pth"));
    // The reader's prediction is the model's on the training chunks of the same video.
    use biofacenet::rppg::{data, evaluate, read, train};
    let reader = read::PhysNetReader::open(run, biofacenet::backend::Backend::Flex).unwrap();
    let frames = biofacenet::video::trace::Frames::load(video, None).unwrap();
    let got = reader.predict(&frames).unwrap();
    let device = burn::tensor::Device::flex();
    let (model, cfg) = evaluate::open_model(run, &device).unwrap();
    let chunks = data::chunks(&data::load_video(video).unwrap(), &cfg.data).unwrap();
    let refs: Vec<&data::Chunk> = chunks.iter().collect();
    let (x, _) = train::batch(&refs, &cfg.data, &device);
    let want: Vec<f64> = biofacenet::decoder::to_vec(model.forward(x))
        .iter()
        .map(|&v| v as f64)
        .collect();
    assert_eq!(got.len(), chunks.len() * cfg.data.chunk);
    let worst = got
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-5, "reader against the training chunks: {worst}");
}

/// A video filmed at 60 fps, in the UBFC layout (whose only record of its rate is vid.avi's
/// header), is read by a network trained at 30 fps at 30 fps: its label's HR is its pulse's,
/// where taken for 30 fps it would read half (every pulse here is 100–140 BPM).
#[test]
fn a_video_at_another_frame_rate_is_read_at_the_networks() {
    let tmp = tempfile::tempdir().unwrap();
    let (ds, run) = trained(tmp.path());
    let cfg = tmp.path().join("ds60.toml");
    std::fs::write(
        &cfg,
        "seed = 6\nfps = 60.0\nseconds = 8.0\nsize = 32\nlayouts = [\"ubfc\"]\n[identities]\nsimulated = 2\n[skin]\ntypes = [\"II\", \"V\"]\nper_identity = 1\n[split]\ntrain = 0.0\nval = 0.0\n[ppg]\nhr_bpm = [100.0, 140.0]\nsynthetic_share = 1.0\n",
    )
    .unwrap();
    let ds60 = tmp.path().join("ds60");
    bin()
        .args(["dataset", "--config", cfg.to_str().unwrap()])
        .args(["--out", ds60.to_str().unwrap()])
        .assert()
        .success();
    // As UBFC-rPPG's own folders are: no meta.json.
    for k in 1..=2 {
        std::fs::remove_file(ds60.join(format!("ubfc/subject{k}/meta.json"))).unwrap();
    }
    let cache = tmp.path().join("cache");
    let o = bin()
        .args(["rppg", "evaluate", "--checkpoint", run.to_str().unwrap()])
        .args(["--data", ds60.to_str().unwrap(), "--split", "all"])
        .args(["--cache", cache.to_str().unwrap(), "--baselines"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let videos = r["videos"].as_array().unwrap();
    assert_eq!(videos.len(), 2);
    for v in videos {
        let dir = PathBuf::from(v["video"].as_str().unwrap());
        let gt = std::fs::read_to_string(dir.join("ground_truth.txt")).unwrap();
        let hr: f64 = gt
            .lines()
            .nth(1)
            .unwrap()
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!((100.0..=140.0).contains(&hr), "{hr}");
        // The periodogram's bins are 7 BPM apart on these 7.5 s (224 frames at 30 fps).
        let label = v["hr_label_bpm"].as_f64().unwrap();
        assert!((label - hr).abs() < 8.0, "label {label} against {hr}");
        let pos = v["pos"]["hr_label_bpm"].as_f64().unwrap();
        assert!((pos - hr).abs() < 8.0, "POS's label {pos} against {hr}");
        assert_eq!(
            (v["source_fps"].as_f64(), v["fps"].as_f64()),
            (Some(60.0), Some(30.0))
        );
    }
    // The cache records both rates.
    let done: Vec<_> = walk(&cache)
        .into_iter()
        .filter(|p| p.ends_with("done.json"))
        .collect();
    assert_eq!(done.len(), 2);
    let d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&done[0]).unwrap()).unwrap();
    assert_eq!(
        (d["source_fps"].as_f64(), d["fps"].as_f64()),
        (Some(60.0), Some(30.0))
    );
    // `pulse` takes the AVI's rate from its header, reads it with the network at 30 fps and
    // scores it at 60.
    let avi = PathBuf::from(videos[0]["video"].as_str().unwrap()).join("vid.avi");
    let o = bin()
        .args(["pulse", "--video", avi.to_str().unwrap()])
        .args(["--method", "physnet", "--checkpoint", run.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let p: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(p["fps"], 60.0);
    assert_eq!(p["methods"][0]["method"], "physnet");
    assert!(p["methods"][0]["clip_hr_bpm"].as_f64().unwrap().is_finite());
}

/// One of our videos rewritten in PURE's layout (`01-01/01-01/Image<ts>.png`, `01-01/01-01.json`
/// with the PPG at twice the frame rate in `/FullPackage`) reads as the same video: the same
/// label HR; a JSON without `/FullPackage` exits 2 naming the file.
#[test]
fn a_video_in_pures_layout_reads_as_the_same_video() {
    let tmp = tempfile::tempdir().unwrap();
    let (ds, run) = trained(tmp.path());
    let ours = ds.join("videos/subject1");
    let pure = tmp.path().join("pure");
    let rec = pure.join("01-01");
    std::fs::create_dir_all(rec.join("01-01")).unwrap();
    let mut frames: Vec<PathBuf> = std::fs::read_dir(ours.join("frames"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    frames.sort();
    for (k, f) in frames.iter().enumerate() {
        let name = format!(
            "Image{}.png",
            1_401_000_000_000_000_000u64 + k as u64 * 33_333_333
        );
        std::fs::copy(f, rec.join("01-01").join(name)).unwrap();
    }
    let ppg: Vec<f64> = std::fs::read_to_string(ours.join("ppg.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
        .collect();
    // 60 Hz: each frame's value and the midpoint to the next.
    let json = rec.join("01-01.json");
    let write_wave = |at: &dyn Fn(usize) -> f64| {
        let wave: Vec<String> = (0..2 * ppg.len() - 1)
            .map(|i| {
                format!(
                    "{{\"Timestamp\": {i}, \"Value\": {{\"waveform\": {}, \"o2saturation\": 98}}}}",
                    at(i)
                )
            })
            .collect();
        let text = format!(
            "{{\"/FullPackage\": [{}], \"/Image\": []}}",
            wave.join(", ")
        );
        std::fs::write(&json, text).unwrap();
    };
    write_wave(&|i| {
        if i % 2 == 0 {
            ppg[i / 2]
        } else {
            0.5 * (ppg[i / 2] + ppg[i / 2 + 1])
        }
    });
    let evaluate = |data: &Path, cache: &str| {
        bin()
            .args(["rppg", "evaluate", "--checkpoint", run.to_str().unwrap()])
            .args(["--data", data.to_str().unwrap(), "--split", "all"])
            .args(["--cache", tmp.path().join(cache).to_str().unwrap()])
            .output()
            .unwrap()
    };
    let (a, b) = (evaluate(&pure, "c1"), evaluate(&ours, "c1"));
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    assert!(b.status.success(), "{}", String::from_utf8_lossy(&b.stderr));
    let label = |o: &std::process::Output| {
        let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(r["videos"].as_array().unwrap().len(), 1);
        r["videos"][0]["hr_label_bpm"].as_f64().unwrap()
    };
    assert_eq!(label(&a), label(&b));
    // The recording rewritten in place, with a 150-BPM wave, is read anew, not from the cache
    // its first reading left.
    write_wave(&|i| (std::f64::consts::TAU * 2.5 * i as f64 / 60.0).sin());
    let c = evaluate(&pure, "c1");
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
    // (The 10-s clip's periodogram has bins of 3.5 BPM.)
    assert!(
        (label(&c) - 150.0).abs() < 3.6,
        "{} then {}",
        label(&a),
        label(&c)
    );
    std::fs::write(&json, "{\"/Image\": []}").unwrap();
    let o = evaluate(&pure, "c1");
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("01-01.json") && e.contains("/FullPackage"),
        "{e}"
    );
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

#[test]
fn bad_input_exits_2_naming_what_is_wrong_and_leaves_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path());
    let cfg = train_cfg(tmp.path(), 1);
    let err = |o: &std::process::Output| String::from_utf8_lossy(&o.stderr).to_string();
    // A clip shorter than one chunk (8 s = 240 frames; chunks of 256).
    let long = tmp.path().join("long.toml");
    std::fs::write(&long, "seed = 2\n[data]\nsize = 16\nchunk = 256\n").unwrap();
    let out = tmp.path().join("run_long");
    let o = train(&ds, &out, &long, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", err(&o));
    assert!(err(&o).contains("at least one chunk"), "{}", err(&o));
    assert!(!out.exists());
    // A PPG whose length does not match the frames.
    let video = ds.join("videos/subject1");
    let text = std::fs::read_to_string(video.join("ppg.csv")).unwrap();
    let cut: String = text.lines().take(100).map(|l| format!("{l}\n")).collect();
    std::fs::write(video.join("ppg.csv"), cut).unwrap();
    let out = tmp.path().join("run_ppg");
    let o = train(
        &video,
        &out,
        &cfg,
        &["--cache", tmp.path().join("c1").to_str().unwrap()],
    );
    assert_eq!(o.status.code(), Some(2), "{}", err(&o));
    assert!(err(&o).contains("one PPG value per frame"), "{}", err(&o));
    assert!(!out.exists());
    // A UBFC-layout folder without its ground_truth.txt.
    let ubfc = tmp.path().join("ubfc/subject1");
    std::fs::create_dir_all(&ubfc).unwrap();
    let rgb = vec![128u8; 16 * 16 * 3 * 40];
    biofacenet::video::avi::write_avi(&ubfc.join("vid.avi"), &rgb, 16, 16, 30.0).unwrap();
    let o = train(
        &ubfc,
        &tmp.path().join("run_gt"),
        &cfg,
        &["--cache", tmp.path().join("c2").to_str().unwrap()],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(err(&o).contains("ground_truth.txt"), "{}", err(&o));
    // NaN frames into predict, and a weights file with the wrong shapes.
    let npy = tmp.path().join("nan.npy");
    {
        use ndarray_npy::WriteNpyExt;
        let mut a = ndarray::Array5::<f32>::zeros((1, 3, 8, 16, 16));
        a[[0, 1, 2, 3, 4]] = f32::NAN;
        a.write_npy(std::fs::File::create(&npy).unwrap()).unwrap();
    }
    let fixture =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/physnet_wrong_shape.pth");
    let pred = tmp.path().join("pred.npy");
    for (ckpt, want) in [
        (
            Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures"),
            "config.toml",
        ),
        (fixture.clone(), "physnet_wrong_shape.pth"),
    ] {
        let clean = tmp.path().join("clean.npy");
        {
            use ndarray_npy::WriteNpyExt;
            ndarray::Array5::<f32>::zeros((1, 3, 8, 16, 16))
                .write_npy(std::fs::File::create(&clean).unwrap())
                .unwrap();
        }
        let o = bin()
            .args([
                "rppg",
                "predict",
                "--checkpoint",
                ckpt.to_str().unwrap(),
                "--input",
                clean.to_str().unwrap(),
                "--out",
                pred.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{}", err(&o));
        assert!(err(&o).contains(want), "{want}: {}", err(&o));
        assert!(!pred.exists());
    }
    let o = bin()
        .args([
            "rppg",
            "predict",
            "--checkpoint",
            fixture.to_str().unwrap(),
            "--input",
            npy.to_str().unwrap(),
            "--out",
            pred.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(err(&o).contains("NaN"), "{}", err(&o));
    assert!(!pred.exists());
}

/// `model = "prn"` trains the residual network through the same command, `rppg evaluate`
/// names it, `pulse --method prn` reads with it, and `--method physnet` refuses its run.
#[test]
fn a_prn_run_trains_evaluates_and_reads_a_pulse() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path());
    let cfg = tmp.path().join("prn.toml");
    std::fs::write(
        &cfg,
        "seed = 2\nmodel = \"prn\"\n[data]\nsize = 16\nchunk = 32\n[train]\nepochs = 1\nbatch_size = 4\nlr = 0.003\n",
    )
    .unwrap();
    let run = tmp.path().join("prn");
    let o = train(&ds, &run, &cfg, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        std::fs::read_to_string(run.join("config.toml"))
            .unwrap()
            .contains("model = \"prn\"")
    );
    let o = bin()
        .args(["rppg", "evaluate", "--checkpoint", run.to_str().unwrap()])
        .args(["--data", ds.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["methods"][0]["method"], "prn");
    assert!(r["overall"]["mae_bpm"].as_f64().unwrap().is_finite(), "{r}");
    // Our videos carry their true HR, so the report scores against it too.
    for v in r["videos"].as_array().unwrap() {
        assert!(v["hr_true_bpm"].as_f64().unwrap() > 30.0, "{v}");
    }
    assert_eq!(r["against_truth"][0]["method"], "prn");
    let truth_mae = r["against_truth"][0]["overall"]["mae_bpm"]
        .as_f64()
        .unwrap();
    assert!(truth_mae.is_finite(), "{r}");
    let video = ds.join("videos/subject1");
    let pulse = |method: &str| {
        bin()
            .args(["pulse", "--video", video.to_str().unwrap()])
            .args(["--gt", video.join("ppg.csv").to_str().unwrap()])
            .args(["--method", method, "--checkpoint", run.to_str().unwrap()])
            .output()
            .unwrap()
    };
    let o = pulse("prn");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["methods"][0]["method"], "prn");
    assert!(r["methods"][0]["clip_hr_bpm"].as_f64().unwrap().is_finite());
    let o = pulse("physnet");
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("a physnet checkpoint") && e.contains("prn run"),
        "{e}"
    );
    // The same videos in the UBFC-rPPG layout (vid.avi, ground_truth.txt, no mask), with the
    // baselines: read without FFmpeg, scored for every method.
    let o = bin()
        .args(["rppg", "evaluate", "--checkpoint", run.to_str().unwrap()])
        .args([
            "--data",
            ds.join("ubfc").to_str().unwrap(),
            "--split",
            "all",
        ])
        .arg("--baselines")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["videos"].as_array().unwrap().len(), 6);
    let methods = method_names(&r);
    assert_eq!(methods, ["prn", "pos", "chrom"]);
    let avi = ds.join("ubfc/subject1/vid.avi");
    let o = bin()
        .args(["pulse", "--video", avi.to_str().unwrap(), "--method", "pos"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // A bad model name in the config names the field.
    std::fs::write(&cfg, "seed = 2\nmodel = \"resnet\"\n").unwrap();
    let o = train(&ds, &tmp.path().join("bad"), &cfg, &[]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("model") && e.contains("prn"), "{e}");
}
