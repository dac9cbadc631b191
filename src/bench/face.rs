//! Faces rendered on the mesh: `bench --only face-pulse` (does the pulse survive rendering and
//! head motion? POS and GREEN per Fitzpatrick type and recording), `bench --only face-speed`
//! (frames per second and ms per stage at 128 px with motion and PNG writes) and
//! `bench --only contact-sheet` (six skin types × three poses, one PNG).

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::error::{Error, Result};
use crate::render::pose::Pose;
use crate::scene::Scene;
use crate::simulate::{Layout, SimulateOptions, Simulator};
use crate::video::pulse::{HrEstimator, Method};
use crate::video::synthesize::colour::{RgbTable, Spectral, map_ranges};
use crate::video::synthesize::effects::Plan;
use crate::video::synthesize::face::FacePlan;
use crate::video::synthesize::plan::{Job, Modulation};
use crate::video::synthesize::sources::Source;

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `count` albedos in the mesh layout (seed 2027, 128 px) into `dir`.
fn mesh_samples(dir: &Path, count: usize) -> Result<Vec<crate::simulate::Truth>> {
    crate::simulate::simulate(
        dir,
        &Scene::default(),
        &SimulateOptions {
            count,
            size: 128,
            seed: 2027,
            force: true,
            progress: false,
            layout: Layout::Mesh,
        },
    )
}

/// A `configs/video_face.toml` video of simulated sample `truth` at 30 fps from the shipped
/// recording `recording`, ±5 % blood, 8-bit frames.
fn face_job(out: PathBuf, recording: &str, truth: PathBuf, seed: u64, seconds: f64) -> Job {
    let ppg = manifest_dir()
        .join("data/ppg")
        .join(format!("{recording}.csv"))
        .display()
        .to_string();
    Job {
        truth: Some(truth),
        scene: Some(manifest_dir().join("configs/video_face.toml")),
        seed: Some(seed),
        seconds,
        modulation: Modulation::Depth {
            depth: crate::video::synthesize::plan::DEFAULT_DEPTH,
        },
        ..Job::new(out, ppg)
    }
}

/// One row of the face pulse table.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FacePulseRow {
    pub skin_type: String,
    pub ppg: String,
    pub method: Method,
    pub hr_mae_bpm: f64,
    pub waveform_r: Option<f64>,
    pub snr_db: Option<f64>,
}

/// One simulated albedo per type I–VI in the mesh layout (seed 2027, 128 px), each rendered
/// `seconds` at 30 fps with `configs/video_face.toml` (webcam, head motion) from both shipped
/// recordings; POS and GREEN read back through `pulse`'s trace (per-frame masks).
pub fn face_pulse(seconds: f64) -> Result<(Vec<FacePulseRow>, f64)> {
    let root = std::env::temp_dir().join(format!("biofacenet-face-pulse-{}", std::process::id()));
    let sim_dir = root.join("sim");
    let truths = mesh_samples(&sim_dir, 6)?;
    let started = Instant::now();
    let mut rows = Vec::new();
    for (i, t) in truths.iter().enumerate() {
        for rec in ["heartpy_data2_117hz", "heartpy_data3_100hz"] {
            let job = face_job(root.join("v"), rec, sim_dir.join(&t.id), i as u64, seconds);
            crate::video::synthesize::synthesize(&job, true, crate::backend::Backend::Flex, false)?;
            let rgb = crate::video::trace::mean_rgb(&job.out, None)?;
            let gt = crate::video::ppg::PpgSource::Csv {
                path: job.out.join("ppg.csv"),
                rate_hz: None,
            }
            .at_rate(job.fps, rgb.len())?;
            for m in [Method::Pos, Method::Green] {
                let r = crate::video::pulse::analyse(
                    &rgb,
                    job.fps,
                    m,
                    Some(&gt),
                    HrEstimator::Harmonic,
                )?;
                let met = r
                    .metrics
                    .ok_or_else(|| Error::Internal("metrics with a ground truth".into()))?;
                rows.push(FacePulseRow {
                    skin_type: crate::simulate::FITZPATRICK_NAMES[t.skin_type as usize - 1].into(),
                    ppg: rec.into(),
                    method: m,
                    hr_mae_bpm: met.hr_mae_bpm,
                    waveform_r: met.waveform_pearson_r,
                    snr_db: met.snr_db_mean,
                });
            }
            std::fs::remove_dir_all(&job.out).map_err(|e| Error::io(&job.out, e))?;
        }
    }
    let took = started.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&root);
    Ok((rows, took))
}

pub fn face_pulse_markdown(rows: &[FacePulseRow]) -> String {
    let mut s = String::from(
        "| type | PPG | method | HR MAE (BPM) | \\|r\\| | SNR (dB) |\n|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s += &format!(
            "| {} | {} | {:?} | {:.2} | {} | {} |\n",
            r.skin_type,
            r.ppg,
            r.method,
            r.hr_mae_bpm,
            r.waveform_r
                .map_or("—".into(), |v| format!("{:.2}", v.abs())),
            r.snr_db.map_or("—".into(), |v| format!("{v:.2}")),
        );
    }
    s
}

/// The paper-length clip: `frames` frames at 128 px with head motion and PNG writes, through
/// `synthesize` (both cores), and the per-frame cost of each stage measured alone (one core).
pub fn face_speed(frames: usize) -> Result<String> {
    let root = std::env::temp_dir().join(format!("biofacenet-face-speed-{}", std::process::id()));
    let sim_dir = root.join("sim");
    mesh_samples(&sim_dir, 3)?;
    let job = face_job(
        root.join("v"),
        "heartpy_data2_117hz",
        sim_dir.join("sim_00002"),
        1,
        frames as f64 / 30.0,
    );
    // The whole command, rendered face and flat UV map (`configs/video_webcam.toml`: the same
    // effects, no [render]), with and without PNG frames; the first is the stage table's clip.
    let mut whole_rows = String::from(
        "| video | PNG frames | frames | whole `synthesize` (s, both cores) | frames/s |\n|---|---|---|---|---|\n",
    );
    let mut first = None;
    for (video, scene) in [
        ("face (video_face.toml)", "configs/video_face.toml"),
        (
            "flat UV map (video_webcam.toml)",
            "configs/video_webcam.toml",
        ),
    ] {
        for png in [true, false] {
            let mut j = job.clone();
            j.scene = Some(manifest_dir().join(scene));
            j.no_png = !png;
            let t0 = Instant::now();
            let r = crate::video::synthesize::synthesize(
                &j,
                true,
                crate::backend::Backend::Flex,
                false,
            )?;
            let took = t0.elapsed().as_secs_f64();
            whole_rows += &format!(
                "| {video} | {} | {} | {took:.2} | {:.0} |\n",
                if png { "yes" } else { "no" },
                r.frames,
                r.frames as f64 / took
            );
            first.get_or_insert((r, took));
        }
    }
    let (report, whole) = first.ok_or_else(|| Error::Internal("no clip".into()))?;
    // The stages alone, on one core.
    let scene = Scene::load(&manifest_dir().join("configs/video_face.toml"))?;
    let spec = scene
        .render
        .clone()
        .ok_or_else(|| Error::Internal("[render]".into()))?;
    let source = Source::from_truth(&sim_dir.join("sim_00002"), &scene)?;
    let spectral = Spectral::new(&source, scene.spectral.preset)?;
    let scale = vec![1.0; 300];
    let (m, b) = map_ranges(&source, &scale);
    let table = RgbTable::build(&spectral, 128, m, b)?;
    let plan = FacePlan::new(&spec, scale.len(), 1)?;
    let look = &table;
    let n = scale.len();
    let t0 = Instant::now();
    let mut sink = 0usize;
    for k in 0..n {
        sink += plan.fragments(k).0.tri.len();
    }
    let raster_ms = t0.elapsed().as_secs_f64() * 1e3 / n as f64;
    let t0 = Instant::now();
    let mut frames_rgb = Vec::new();
    for k in 0..n {
        let f = plan.frame(k, &source, 1.0, look);
        sink += f.skin.len();
        if k < 4 {
            frames_rgb.push(f.rgb);
        }
    }
    let frame_ms = t0.elapsed().as_secs_f64() * 1e3 / n as f64;
    // The same frames through the scene's exposure, noise, sRGB and 8-bit quantisation.
    let mut whole_plan = Plan::new(&source, &scale, 30.0, &scene.video, 1);
    whole_plan.face = Some(plan);
    whole_plan.expose(look);
    let t0 = Instant::now();
    let mut encoded = Vec::new();
    for k in 0..n {
        let f = whole_plan.frame(k, look).0;
        sink += f.len();
        if k < 16 {
            encoded.push(f);
        }
    }
    let encode_ms = t0.elapsed().as_secs_f64() * 1e3 / n as f64 - frame_ms;
    let compression = png_levels(&encoded, n)?;
    let t0 = Instant::now();
    for k in 0..n {
        let f = &frames_rgb[k % frames_rgb.len()];
        let img: Vec<u8> = f
            .iter()
            .map(|v| (v.clamp(0.0, 1.0) * 255.0) as u8)
            .collect();
        let im = image::RgbImage::from_raw(128, 128, img)
            .ok_or_else(|| Error::Internal("frame".into()))?;
        sink += crate::io::png_bytes(im.into())?.len();
    }
    let png_ms = t0.elapsed().as_secs_f64() * 1e3 / n as f64;
    std::hint::black_box(sink);
    let _ = std::fs::remove_dir_all(&root);
    Ok(format!(
        "| frames | size | whole `synthesize` (s, both cores) | frames/s | rasterise (ms/frame, 1 core) | rasterise + shade + pulse (ms/frame) | exposure + noise + sRGB + 8 bit (ms/frame) | PNG encode (ms/frame) |\n|---|---|---|---|---|---|---|---|\n| {} | {} | {whole:.2} | {:.0} | {raster_ms:.3} | {frame_ms:.3} | {encode_ms:.3} | {png_ms:.3} |\n\n{whole_rows}\n{compression}",
        report.frames,
        report.size,
        report.frames as f64 / whole,
    ))
}

/// PNG size against time for the `image` crate's compression levels, on 8-bit webcam frames
/// (`frames`, cycled `n` times; one core). `Fast` (fdeflate) is the crate's default and what
/// every PNG here is written with.
fn png_levels(frames: &[Vec<f32>], n: usize) -> Result<String> {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let mut md = String::from(
        "| PNG compression (8-bit 128² webcam frames) | ms / frame | KiB / frame |\n|---|---|---|\n",
    );
    let bytes: Vec<Vec<u8>> = frames
        .iter()
        .map(|f| f.iter().map(|v| (v * 255.0).round() as u8).collect())
        .collect();
    for (name, level) in [
        ("Fast (default)", CompressionType::Fast),
        ("Default", CompressionType::Default),
        ("Best", CompressionType::Best),
        ("Uncompressed", CompressionType::Uncompressed),
    ] {
        let (t0, mut total) = (Instant::now(), 0usize);
        for k in 0..n {
            let mut out = Vec::new();
            PngEncoder::new_with_quality(&mut out, level, FilterType::Adaptive)
                .write_image(
                    &bytes[k % bytes.len()],
                    128,
                    128,
                    image::ExtendedColorType::Rgb8,
                )
                .map_err(|e| Error::Internal(format!("PNG encoding: {e}")))?;
            total += out.len();
        }
        let ms = t0.elapsed().as_secs_f64() * 1e3 / n as f64;
        md += &format!(
            "| {name} | {ms:.3} | {:.1} |\n",
            total as f64 / n as f64 / 1024.0
        );
    }
    Ok(md)
}

/// Six skin types (simulated in the mesh layout with the layered skin model, measured skin's
/// colours, seed 2027) × three poses, rendered under `configs/video_face.toml`'s light at 128
/// px, into one PNG (sRGB, 8 bit).
pub fn contact_sheet(out: &Path) -> Result<PathBuf> {
    let mut scene = Scene::load(&manifest_dir().join("configs/video_face.toml"))?;
    scene.spectral.preset = crate::physics::skin::Preset::Layered;
    let mut spec = scene
        .render
        .clone()
        .ok_or_else(|| Error::Internal("[render]".into()))?;
    // An 18 % grey room behind each face, each exposed as a webcam would, on the whole frame.
    spec.background = [0.18; 3];
    let sim = Simulator::new(128, &scene)?.with_layout(Layout::Mesh)?;
    let poses = [
        Pose::default(),
        Pose {
            yaw_deg: 25.0,
            pitch_deg: 5.0,
            ..Pose::default()
        },
        Pose {
            yaw_deg: -20.0,
            pitch_deg: -8.0,
            roll_deg: 6.0,
            ..Pose::default()
        },
    ];
    let mut plan = FacePlan::new(&spec, 1, 0)?;
    let side = spec.size;
    let mut sheet = image::RgbImage::new((side * 6) as u32, (side * 3) as u32);
    for ty in 0..6 {
        let sample = sim.sample(2027, ty)?;
        let source = Source::from_sample(&sample, 128, &scene)?;
        let spectral = Spectral::new(&source, scene.spectral.preset)?;
        // Each frame metered as the webcam scene meters (`meter = "frame"`, target 0.18).
        let look = |m: f64, b: f64| spectral.rgb(m, b);
        for (row, pose) in poses.iter().enumerate() {
            plan.poses = vec![*pose];
            let f = plan.frame(0, &source, 1.0, &look);
            let (yw, w) = crate::video::synthesize::effects::centre_weighted(&f.rgb, side);
            let gain = (0.18 * w / yw.max(1e-9)).min(64.0);
            for py in 0..side {
                for px in 0..side {
                    let k = (py * side + px) * 3;
                    let c: [u8; 3] = std::array::from_fn(|ch| {
                        let v = crate::physics::image::linear_to_srgb(
                            (f.rgb[k + ch] * gain).clamp(0.0, 1.0),
                        );
                        (v * 255.0).round() as u8
                    });
                    sheet.put_pixel(
                        (ty * side + px) as u32,
                        (row * side + py) as u32,
                        image::Rgb(c),
                    );
                }
            }
        }
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let path = out.join("contact_sheet.png");
    crate::io::write_atomic(&path, &crate::io::png_bytes(sheet.into())?)?;
    Ok(path)
}

/// The photo-anchored path (`synthesize --photo`'s default video) at 128 px, `frames` frames
/// written as PNG on both cores: the sample photo's fit and light (`unwrap`), a simulated
/// face's maps in the mesh layout (where the maps come from costs nothing per frame),
/// `configs/video_face.toml`'s motion, noise and 8 bits, frames and masks written.
pub fn anchored_speed(frames: usize) -> Result<String> {
    let root = std::env::temp_dir().join(format!("biofacenet-anchored-{}", std::process::id()));
    let sim_dir = root.join("sim");
    mesh_samples(&sim_dir, 3)?;
    let scene = Scene::load(&manifest_dir().join("configs/video_face.toml"))?;
    let spec = scene
        .render
        .clone()
        .ok_or_else(|| Error::Internal("[render]".into()))?;
    let samples = manifest_dir().join("data/samples");
    let photo_path = samples.join("astronaut.png");
    let u = crate::photo::unwrap_files(
        &photo_path,
        &samples.join("astronaut_landmarks.csv"),
        &crate::photo::unwrap::UnwrapOptions::default(),
    )?;
    let source = Source::from_truth(&sim_dir.join("sim_00002"), &scene)?;
    let spectral = Spectral::new(&source, scene.spectral.preset)?;
    let scale: Vec<f64> = (0..frames)
        .map(|k| 1.0 + 0.05 * (k as f64 * 0.2).sin())
        .collect();
    let (m, b) = map_ranges(&source, &scale);
    let table = RgbTable::build(&spectral, 128, m, b)?;
    let t0 = Instant::now();
    let mut plan = Plan::new(&source, &scale, 30.0, &scene.video, 1);
    plan.face = Some(FacePlan::new(&spec, frames, 1)?);
    plan.anchor = Some(crate::video::synthesize::anchor::Anchor::new(
        &crate::photo::unwrap::Photo::load(&photo_path)?,
        (u.fit.pose, u.fit.px_per_cm),
        u.sh,
        &spec,
        frames,
        1,
    )?);
    plan.expose(&table);
    let setup = t0.elapsed().as_secs_f64();
    let dir = root.join("frames");
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let outputs = crate::video::synthesize::output::FrameOutputs {
        bits: 8,
        png: true,
        npy: false,
        rgb8: false,
    };
    let t0 = Instant::now();
    crate::video::synthesize::output::write_frames(
        &plan,
        &table,
        frames,
        outputs,
        &dir,
        &indicatif::ProgressBar::hidden(),
    )?;
    let took = t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&root);
    Ok(format!(
        "| anchored photo video | size | frames | set-up (s) | frames + masks as PNG (s, both cores) | frames/s |\n|---|---|---|---|---|---|\n| astronaut.png, video_face.toml | {} | {frames} | {setup:.2} | {took:.2} | {:.0} |\n",
        spec.size,
        frames as f64 / took
    ))
}

/// A driven video (`synthesize --video`) at 128 px, `frames` frames, frames and masks written
/// as PNG on both cores. A rendered face with `configs/video_face.toml`'s motion, noise and 8
/// bits stands in for the real video, its landmarks written by `--write-landmarks`; the maps are
/// a simulated face's (frame 0's decomposition costs once per video, not per frame). Set-up:
/// reading the video and its landmarks; then both passes (the skin's traces and the removal,
/// then the frames).
pub fn driven_speed(frames: usize) -> Result<String> {
    use crate::video::synthesize::drive;
    let root = std::env::temp_dir().join(format!("biofacenet-driven-{}", std::process::id()));
    let sim_dir = root.join("sim");
    mesh_samples(&sim_dir, 3)?;
    let real = root.join("real");
    let mut job = face_job(
        real.clone(),
        "heartpy_data2_117hz",
        sim_dir.join("sim_00002"),
        1,
        frames as f64 / 30.0,
    );
    job.write_landmarks = true;
    crate::video::synthesize::synthesize(&job, true, crate::backend::Backend::Flex, false)?;
    let driving = Job::new(root.join("driven"), "synthetic:hr=90,seed=1".into());
    let t0 = Instant::now();
    let input = drive::read_input(&driving, &real, &real.join("landmarks"))?;
    let setup = t0.elapsed().as_secs_f64();
    let scene = Scene::load(&manifest_dir().join("configs/video_face.toml"))?;
    let source = Source::from_truth(&sim_dir.join("sim_00002"), &scene)?;
    let out = root.join("driven");
    std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, e))?;
    let opts = drive::DriveOptions {
        preset: scene.spectral.preset,
        modulation: Modulation::Depth {
            depth: crate::video::synthesize::plan::DEFAULT_DEPTH,
        },
        table_size: 128,
        fps: 30.0,
        seed: 1,
    };
    let t0 = Instant::now();
    drive::drive_frames(
        &out,
        &input,
        &source,
        &opts,
        &indicatif::ProgressBar::hidden(),
    )?;
    let took = t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&root);
    Ok(format!(
        "| driven video | size | frames | set-up: read video + landmarks (s) | traces, removal, frames + masks as PNG (s, both cores) | frames/s |\n|---|---|---|---|---|---|\n| a rendered face, video_face.toml | {}×{} | {frames} | {setup:.2} | {took:.2} | {:.0} |\n",
        input.width,
        input.height,
        frames as f64 / took
    ))
}
