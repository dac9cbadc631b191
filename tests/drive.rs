//! Driving (`synthesize --video DIR --landmarks DIR`): a video the project makes stands in for
//! a real one, so its own pulse is known; the driven video's pulse follows our PPG and not the
//! removed one, and bad input exits 2 naming what is wrong, leaving nothing.

use std::path::{Path, PathBuf};

use assert_cmd::Command;

fn bin() -> Command {
    Command::cargo_bin("biofacenet").unwrap()
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// The tests' 16² toy encoder (as tests/export_decompose.rs trains it).
fn tiny_run(dir: &Path) -> PathBuf {
    let cfg = dir.join("tiny.toml");
    std::fs::write(
        &cfg,
        "seed = 11\n[data]\nsize = 16\nsimulate_count = 8\nval_fraction = 0.25\n[model]\nfilters = [4, 8]\nhead_hidden = 8\n[train]\nepochs = 1\nbatch_size = 4\n",
    )
    .unwrap();
    let run = dir.join("run");
    bin()
        .args(["train", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&run)
        .assert()
        .success();
    run
}

/// A 20-s rendered face with head motion and webcam noise, its PPG at 66 BPM, with landmarks.
fn real_video(dir: &Path) -> PathBuf {
    let sim = dir.join("sim");
    bin()
        .args(["simulate", "--out"])
        .arg(&sim)
        .args([
            "--count", "6", "--size", "64", "--seed", "5", "--layout", "mesh",
        ])
        .assert()
        .success();
    let scene = dir.join("face.toml");
    std::fs::write(
        &scene,
        "[video.noise]\nfull_well_e = 10000\nread_e = 10\n[video]\nquantize_bits = 8\n[video.exposure]\ntarget = 0.18\n[render]\nsize = 128\n[render.motion]\nstep_deg = 0.3\nmax_deg = 6.0\nstep_cm = 0.03\nmax_cm = 0.8\n",
    )
    .unwrap();
    let out = dir.join("real");
    bin()
        .args(["synthesize", "--truth"])
        .arg(sim.join("sim_00004"))
        .args([
            "--ppg",
            "synthetic:hr=66,seed=3",
            "--seconds",
            "20",
            "--scene",
        ])
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .arg("--write-landmarks")
        .assert()
        .success();
    out
}

fn drive(video: &Path, landmarks: &Path, run: &Path, out: &Path) -> std::process::Output {
    bin()
        .args(["synthesize", "--video"])
        .arg(video)
        .arg("--landmarks")
        .arg(landmarks)
        .arg("--checkpoint")
        .arg(run)
        .args(["--ppg", "synthetic:hr=96,seed=4", "--out"])
        .arg(out)
        .output()
        .unwrap()
}

/// POS on `video` against the PPG in `gt`: (clip HR, waveform r).
fn pos(video: &Path, gt: &Path) -> (f64, f64) {
    let o = bin()
        .args(["pulse", "--method", "pos", "--video"])
        .arg(video)
        .arg("--gt")
        .arg(gt)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let m = &v["methods"][0];
    (
        m["clip_hr_bpm"].as_f64().unwrap(),
        m["metrics"]["waveform_pearson_r"].as_f64().unwrap(),
    )
}

#[test]
fn a_driven_video_carries_our_pulse_and_not_its_own() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tiny_run(tmp.path());
    let real = real_video(tmp.path());
    let out = tmp.path().join("driven");
    let o = drive(&real, &real.join("landmarks"), &run, &out);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "frames/frame_00599.png",
        "masks/mask_00599.png",
        "ppg.csv",
        "removed.csv",
        "mask.png",
        "photo/albedo.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("meta.json")).unwrap()).unwrap();
    let own = meta["driving"]["own_hr_bpm"].as_f64().unwrap();
    assert!((own - 66.0).abs() < 2.0, "the video's own HR read as {own}");
    // Off the skin, the frames are the input's own bytes.
    let a = image::open(real.join("frames/frame_00300.png"))
        .unwrap()
        .to_rgb8();
    let b = image::open(out.join("frames/frame_00300.png"))
        .unwrap()
        .to_rgb8();
    let m = image::open(out.join("masks/mask_00300.png"))
        .unwrap()
        .to_luma8();
    let (mut same, mut off) = (0, 0);
    for (i, p) in m.pixels().enumerate() {
        let (x, y) = ((i % 128) as u32, (i / 128) as u32);
        if p[0] == 0 && a.get_pixel(x, y)[0] > 0 {
            off += 1;
            same += usize::from(a.get_pixel(x, y) == b.get_pixel(x, y));
        }
    }
    // Feathered edge pixels (weight ≤ ½) change a little and are not in the mask.
    assert!(
        same as f64 > 0.95 * off as f64,
        "{same} of {off} off-skin pixels kept"
    );
    let (hr, r_ours) = pos(&out, &out.join("ppg.csv"));
    assert!(
        (hr - 96.0).abs() < 2.0 && r_ours.abs() >= 0.8,
        "ours: {hr} BPM, r {r_ours}"
    );
    let (_, r_theirs) = pos(&out, &real.join("ppg.csv"));
    assert!(r_theirs.abs() <= 0.2, "the removed pulse: r {r_theirs}");
    // Before driving, POS reads the input's own pulse.
    let (hr0, _) = pos(&real, &real.join("ppg.csv"));
    assert!((hr0 - 66.0).abs() < 2.0, "{hr0}");

    // Bad input exits 2 naming what is wrong, and leaves no output.
    let bad = |video: &Path, landmarks: &Path, expect: &[&str]| {
        let out = tmp.path().join("bad");
        let o = drive(video, landmarks, &run, &out);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        for e in expect {
            assert!(stderr(&o).contains(e), "{e}: {}", stderr(&o));
        }
        assert!(!out.exists());
    };
    let copy = |from: &Path, to: &Path| {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    };
    // A landmark folder missing a frame.
    let lm = tmp.path().join("lm_missing");
    copy(&real.join("landmarks"), &lm);
    std::fs::remove_file(lm.join("frame_00123.csv")).unwrap();
    bad(&real, &lm, &["frame_00123.csv is missing", "600 frames"]);
    // A video whose size changes.
    let frames = tmp.path().join("frames_resized");
    copy(&real.join("frames"), &frames);
    image::RgbImage::new(96, 96)
        .save(frames.join("frame_00042.png"))
        .unwrap();
    bad(
        &frames,
        &real.join("landmarks"),
        &["frame 42 differs", "128×128"],
    );
    // A face that leaves the frame a little after frame 0 (its landmarks up to 16 px past the
    // left edge) drives; frame 0's face must be whole.
    let (shifted, lm) = (tmp.path().join("shifted"), tmp.path().join("lm_shifted"));
    std::fs::create_dir_all(shifted.join("frames")).unwrap();
    std::fs::create_dir_all(&lm).unwrap();
    for k in 0..600usize {
        let name = format!("frame_{k:05}");
        let dx = if k >= 300 { 16 } else { 0 };
        let img = image::open(real.join("frames").join(format!("{name}.png")))
            .unwrap()
            .to_rgb8();
        let moved = image::RgbImage::from_fn(128, 128, |x, y| {
            if x + dx < 128 {
                *img.get_pixel(x + dx, y)
            } else {
                image::Rgb([10, 10, 10])
            }
        });
        moved
            .save(shifted.join("frames").join(format!("{name}.png")))
            .unwrap();
        let text =
            std::fs::read_to_string(real.join("landmarks").join(format!("{name}.csv"))).unwrap();
        let mut rows = vec!["index,x,y,z".to_string()];
        for row in text.lines().skip(1) {
            let f: Vec<f64> = row.split(',').map(|v| v.parse().unwrap()).collect();
            rows.push(format!(
                "{},{:.4},{:.4},{:.4}",
                f[0],
                f[1] - dx as f64,
                f[2],
                f[3]
            ));
        }
        std::fs::write(lm.join(format!("{name}.csv")), rows.join("\n") + "\n").unwrap();
    }
    let shifted_out = tmp.path().join("driven_shifted");
    let o = drive(&shifted, &lm, &run, &shifted_out);
    assert!(o.status.success(), "{}", stderr(&o));
    let (hr, r) = pos(&shifted_out, &shifted_out.join("ppg.csv"));
    assert!(
        (hr - 96.0).abs() < 2.0 && r.abs() >= 0.8,
        "a face leaving the frame: {hr} BPM, r {r}"
    );
    // A landmark far past the edge is refused, naming the file and the margin.
    let far = tmp.path().join("lm_far");
    copy(&lm, &far);
    let text = std::fs::read_to_string(far.join("frame_00400.csv")).unwrap();
    let bad_row: Vec<String> = text
        .lines()
        .map(|l| {
            if l.starts_with("10,") {
                "10,-90.0,40.0,0.0".to_string()
            } else {
                l.to_string()
            }
        })
        .collect();
    std::fs::write(far.join("frame_00400.csv"), bad_row.join("\n") + "\n").unwrap();
    bad(&shifted, &far, &["frame_00400.csv", "within 25 %"]);
    // A frame whose landmarks the mesh does not fit.
    let lm = tmp.path().join("lm_scrambled");
    copy(&real.join("landmarks"), &lm);
    let text = std::fs::read_to_string(lm.join("frame_00007.csv")).unwrap();
    let rows: Vec<&str> = text.lines().skip(1).collect();
    let xy: Vec<String> = rows
        .iter()
        .map(|r| r.splitn(2, ',').nth(1).unwrap().to_string())
        .collect();
    let n = xy.len();
    let scrambled: Vec<String> = (0..n)
        .map(|i| format!("{i},{}", xy[(i * 191 + 17) % n]))
        .collect();
    std::fs::write(
        lm.join("frame_00007.csv"),
        format!("index,x,y,z\n{}\n", scrambled.join("\n")),
    )
    .unwrap();
    bad(&real, &lm, &["frame_00007.csv"]);
}
