//! A dataset video's files: the scene and job its draws make, and the layouts it is written in.
//!
//! - `ubfc/subjectN/` — rPPG-Toolbox's UBFC-rPPG layout: `vid.avi` (lossless 8-bit BGR, or
//!   H.264 with `[encode]`) and `ground_truth.txt` (line 1: the PPG, one value per frame; line 2:
//!   the heart rate per frame; line 3: each frame's time in s), which `UBFCrPPGLoader` reads
//!   unchanged; and our `meta.json`.
//! - `videos/subjectN/` — `synthesize`'s folder: frames/, masks/, ppg.csv, mask.png,
//!   poses.csv, meta.json.
//!
//! Both are built under `.staging/subjectN/` and renamed into place.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::dataset::config::{DatasetConfig, LayoutName};
use crate::dataset::plan::VideoDraw;
use crate::error::{Error, Result};
use crate::physics::skin::Preset;
use crate::scene::{CameraSpec, Exposure, Intensity, LightSpec, Mode, Noise, Scene, VideoEffects};
use crate::video::synthesize::plan::{Job, Modulation};

/// Where videos are built before they are renamed into place.
pub const STAGING: &str = ".staging";

/// A video's finished folder in `layout`.
pub fn final_dir(out: &Path, layout: LayoutName, subject: &str) -> PathBuf {
    match layout {
        LayoutName::Ubfc => out.join("ubfc").join(subject),
        LayoutName::Biofacenet => out.join("videos").join(subject),
    }
}

/// The scene a video's draws make: its light and camera fixed, webcam-like exposure, noise
/// and 8-bit quantisation, flicker when drawn, and the face rendered on the mesh under a
/// white SH light (a photo's own when `photo_sh`), in front of a grey background, with head
/// motion.
pub fn scene_of(
    c: &DatasetConfig,
    v: &VideoDraw,
    preset: Preset,
    photo_sh: Option<&crate::render::sh::Coefficients>,
) -> Result<Scene> {
    let mut s = Scene::default();
    s.spectral.preset = preset;
    s.light = LightSpec {
        mode: Mode::Fixed,
        illuminant: Some(v.illuminant.clone()),
    };
    s.camera = CameraSpec {
        mode: Mode::Fixed,
        name: Some(v.camera.clone()),
        b: None,
    };
    s.video = VideoEffects {
        noise: Some(Noise {
            full_well_e: v.full_well_e,
            read_e: v.read_e,
            ..Default::default()
        }),
        quantize_bits: Some(8),
        intensity: (v.flicker[0] > 0.0).then_some(Intensity {
            flicker: v.flicker[0],
            flicker_hz: v.flicker[1],
            drift: 0.0,
        }),
        motion: None,
        exposure: Some(Exposure {
            target: v.exposure_target,
            meter: c.scene.meter,
            ..Default::default()
        }),
        decomposition_camera: None,
    };
    let sh = match photo_sh {
        Some(c) => c.to_vec(),
        None => {
            let [d, az, el] = v.sh;
            let (az, el) = (az.to_radians(), (el + 10.0).to_radians());
            let dir = [az.sin() * el.cos(), el.sin(), az.cos() * el.cos()];
            crate::render::sh::white(1.0 - d, d, dir).to_vec()
        }
    };
    s.render = Some(crate::render::spec::RenderSpec {
        size: c.size,
        sh: crate::render::sh::ShSpec::Coefficients(sh),
        background: [v.background; 3],
        specular: v
            .specular
            .map(|[f0, roughness]| crate::render::specular::Specular { f0, roughness }),
        motion: Some(crate::render::pose::HeadMotion {
            step_deg: v.motion_step_deg,
            max_deg: v.motion_max_deg,
            smooth_frames: v.motion_smooth_frames,
            ..Default::default()
        }),
        fill: v
            .fill
            .unwrap_or(crate::render::spec::RenderSpec::default().fill),
        ..Default::default()
    });
    s.validate()?;
    Ok(s)
}

/// The `synthesize` job a video is (for its meta.json and the renderer's settings).
pub fn job_of(c: &DatasetConfig, v: &VideoDraw, preset: Preset) -> Job {
    Job {
        seed: Some(v.seed),
        fps: c.fps,
        seconds: c.seconds,
        modulation: Modulation::DefaultDepth,
        npy: c.npy,
        no_png: !c.layouts.contains(&LayoutName::Biofacenet),
        preset: Some(preset),
        skin_type: Some(v.skin_type),
        skin_level: Some(v.skin_level_at),
        ..Job::new(
            PathBuf::from(&v.subject),
            serde_json::to_string(&v.ppg).unwrap_or_default(),
        )
    }
}

/// `ground_truth.txt` as UBFC-rPPG writes it: PPG, HR and time, one value per frame each.
pub fn ground_truth_txt(ppg: &[f64], hr_bpm: f64, fps: f64) -> String {
    let line = |f: &dyn Fn(usize) -> f64| {
        (0..ppg.len())
            .map(|k| format!("{:.8e}", f(k)))
            .collect::<Vec<_>>()
            .join(" ")
    };
    format!(
        "{}\n{}\n{}\n",
        line(&|k| ppg[k]),
        line(&|_| hr_bpm),
        line(&|k| k as f64 / fps)
    )
}

/// H.264 (libx264, yuv420p, constant rate factor `crf`) in AVI, through ffmpeg.
fn encode_h264(path: &Path, rgb: &[u8], n: usize, fps: f64, crf: u32) -> Result<()> {
    let mut child = std::process::Command::new("ffmpeg")
        .args([
            "-hide_banner",
            "-loglevel",
            "error",
            "-nostdin",
            "-y",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
        ])
        .args([
            "-s",
            &format!("{n}x{n}"),
            "-r",
            &format!("{fps}"),
            "-i",
            "-",
        ])
        .args([
            "-c:v",
            "libx264",
            "-crf",
            &crf.to_string(),
            "-pix_fmt",
            "yuv420p",
        ])
        .arg(path)
        .stdin(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .map_err(|e| Error::invalid("encode", format!("ffmpeg on PATH ({e})")))?;
    child
        .stdin
        .take()
        .ok_or_else(|| Error::Internal("ffmpeg stdin".into()))?
        .write_all(rgb)
        .map_err(|e| Error::io(path, e))?;
    let o = child.wait_with_output().map_err(|e| Error::io(path, e))?;
    if !o.status.success() {
        return Err(Error::input(
            path,
            format!(
                "an H.264 video ffmpeg writes: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            ),
        ));
    }
    Ok(())
}

/// Render a video and move its layouts into place.
pub fn write_video(
    c: &DatasetConfig,
    v: &VideoDraw,
    job: &Job,
    prep: &crate::video::synthesize::Prepared,
    extra: serde_json::Value,
    out: &Path,
) -> Result<()> {
    let stage = out.join(STAGING).join(&v.subject);
    let own = stage.join("videos");
    std::fs::create_dir_all(&own).map_err(|e| Error::io(&own, e))?;
    let ubfc = c.layouts.contains(&LayoutName::Ubfc);
    let hidden = indicatif::ProgressBar::hidden();
    let r = crate::video::synthesize::render(job, prep, &own, ubfc, &hidden)?;
    let mut meta = r.meta;
    meta["command"] = "dataset".into();
    meta["dataset"] = extra;
    crate::io::write_json(&own.join("meta.json"), &meta)?;
    if ubfc {
        let u = stage.join("ubfc");
        std::fs::create_dir_all(&u).map_err(|e| Error::io(&u, e))?;
        let vid = u.join("vid.avi");
        match v.crf {
            None => crate::video::avi::write_avi(&vid, &r.rgb8, r.size, r.size, c.fps)?,
            Some(crf) => encode_h264(&vid, &r.rgb8, r.size, c.fps, crf)?,
        }
        crate::io::write_atomic(
            &u.join("ground_truth.txt"),
            ground_truth_txt(&prep.ppg, v.mean_hr_bpm, c.fps).as_bytes(),
        )?;
        crate::io::write_json(&u.join("meta.json"), &meta)?;
    }
    for l in &c.layouts {
        let from = match l {
            LayoutName::Ubfc => stage.join("ubfc"),
            LayoutName::Biofacenet => own.clone(),
        };
        let to = final_dir(out, *l, &v.subject);
        let parent = to.parent().unwrap_or(out);
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
        std::fs::rename(&from, &to).map_err(|e| Error::io(&to, e))?;
    }
    std::fs::remove_dir_all(&stage).map_err(|e| Error::io(&stage, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drawn_smooth_head_reaches_the_videos_render() {
        let text = "seed = 5\nseconds = 4.0\nlayouts = [\"biofacenet\"]\n[identities]\nsimulated = 2\n[skin]\ntypes = [\"I\"]\nper_identity = 1\n[ppg]\nhr_bpm = [50.0, 120.0]\n[scene]\nmotion_smooth_frames = [5.0, 30.0]\n";
        let c = DatasetConfig::from_toml(text, Path::new("dataset.toml")).unwrap();
        let plan = crate::dataset::plan::Plan::new(&c, None).unwrap();
        let v = &plan.videos[0];
        assert!((5.0..=30.0).contains(&v.motion_smooth_frames));
        let scene = scene_of(&c, v, Preset::default(), None).unwrap();
        let motion = scene.render.unwrap().motion.unwrap();
        assert_eq!(motion.smooth_frames, v.motion_smooth_frames);
    }
}
