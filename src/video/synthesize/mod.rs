//! `biofacenet synthesize`: PPG-driven face videos (Wang et al. 2022).
//!
//! The blood map pulses per frame, fblood_t = fblood_ref · s_t, with s_t from the PPG
//! (`ratio`: p_t / mean p, the paper's; `depth`: 1 + d·p̃_t with the typical beat of p̃ spanning
//! [-1, 1], `plan::typical_beat`); each frame is
//! decoded under the fixed light and camera of the source. With light and camera fixed, the
//! spectral model collapses to an RGB table over (fmel, fblood) built once per video (cube-root
//! axes over exactly the range the video needs); each frame is then a 2-D lookup. `--path full`
//! runs the spectral decode per pixel instead.
//!
//! The stages, one file each: `plan` (the job, its manifest and shard, the PPG's blood scale),
//! `sources` (the maps, light and camera), `colour` (a pixel's colour: spectral or the table),
//! `effects` (motion, intensity, exposure, noise, quantisation per frame), `face` (the
//! scene's `[render]`: the albedo drawn on a face mesh, posed and SH-shaded), `photo` (`--photo`:
//! unwrap, decompose, and the photo's pose and light for the render) and `output` (the files).

pub mod colour;
pub mod effects;
pub mod face;
pub mod maps;
pub mod output;
pub mod photo;
pub mod plan;
pub mod sources;

use serde_json::json;

use crate::error::{Error, Result};
use crate::io::{StagedDir, write_json};
use crate::scene::Scene;
use crate::video::ppg::PpgSource;
use crate::video::synthesize::colour::{RgbTable, Spectral, map_ranges};
use crate::video::synthesize::effects::{Plan, video_mask};
use crate::video::synthesize::output::{
    Report, write_frames, write_mask, write_npy, write_ppg_csv,
};
use crate::video::synthesize::plan::{BEAT_WINDOW_S, Job, RenderPath, blood_scale, typical_beat};
use crate::video::synthesize::sources::Source;

/// A job's frame rate, duration and bit depth, checked.
fn check_job(job: &Job) -> Result<()> {
    if !(job.fps.is_finite() && (6.0..=1000.0).contains(&job.fps)) {
        return Err(Error::invalid(
            "--fps",
            format!("a frame rate in [6, 1000], got {}", job.fps),
        ));
    }
    if !(job.seconds.is_finite() && job.seconds > 0.0 && job.seconds <= 3600.0) {
        return Err(Error::invalid(
            "--seconds",
            format!("a duration in (0, 3600] s, got {}", job.seconds),
        ));
    }
    if job.bits != 8 && job.bits != 16 {
        return Err(Error::invalid(
            "--bits",
            format!("8 or 16, got {}", job.bits),
        ));
    }
    Ok(())
}

/// The job's source (truth, decomposition or photo) under the scene, resized as asked; with a
/// photo, what it fixes for the render.
fn job_source(
    job: &Job,
    scene: &Scene,
    backend: crate::backend::Backend,
) -> Result<(Source, Option<photo::PhotoStart>)> {
    let (mut source, start) = match (&job.truth, &job.albedo, &job.photo, &job.checkpoint) {
        (Some(t), None, None, None) => (Source::from_truth(t, scene)?, None),
        (None, Some(a), None, Some(c)) => (Source::from_decomposition(a, c, backend)?, None),
        (None, None, Some(p), Some(c)) => {
            let landmarks = job
                .landmarks
                .as_ref()
                .ok_or_else(|| Error::invalid("--landmarks", "the photo's landmarks CSV"))?;
            let rounds = job.exposure.unwrap_or(photo::DEFAULT_EXPOSURE_ROUNDS);
            let (s, start) = photo::from_photo(p, landmarks, c, (rounds, job.photo_fit), backend)?;
            (s, Some(start))
        }
        _ => {
            return Err(Error::invalid(
                "source",
                "either --truth SIM_DIR/ID, --albedo FILE with --checkpoint RUN, or --photo FILE with --landmarks FILE and --checkpoint RUN",
            ));
        }
    };
    source.apply_scene(scene)?;
    if let Some(size) = job.size {
        if !(8..=2048).contains(&size) {
            return Err(Error::invalid("--size", format!("8..=2048 px, got {size}")));
        }
        source.resize(size);
    }
    Ok((source, start))
}

/// A spot check of the table against the spectral decode on frame 0's maps (every 7th skin
/// pixel): the largest absolute error in linear RGB.
fn table_spot_check(t: &RgbTable, spectral: &Spectral, source: &Source, scale0: f64) -> f64 {
    let mut e: f64 = 0.0;
    for k in (0..source.fmel.len())
        .filter(|&k| source.mask[k])
        .step_by(7)
    {
        let (fm, fb) = (source.fmel[k], source.fblood[k] * scale0);
        let (a, b) = (t.rgb(fm, fb), spectral.rgb(fm, fb));
        e = e.max((0..3).map(|c| (a[c] - b[c]).abs()).fold(0.0, f64::max));
    }
    e
}

/// The skin model a job renders with: `preset` if it names one, else the simulated truth's
/// (its set's manifest), else the checkpoint's (its run's config), else the scene's.
fn job_preset(job: &Job, scene: &Scene) -> Result<crate::physics::skin::Preset> {
    if let Some(p) = job.preset {
        return Ok(p);
    }
    if let Some(set) = job.truth.as_deref().and_then(std::path::Path::parent)
        && let Some((_, sim_scene, _, _)) = crate::simulate::manifest_seed_scene(set)?
    {
        return Ok(sim_scene.spectral.preset);
    }
    if let Some(run) = job.checkpoint.as_deref() {
        return checkpoint_preset(run);
    }
    Ok(scene.spectral.preset)
}

/// The skin model a trained run decodes with: its maps are in that model's units.
fn checkpoint_preset(run: &std::path::Path) -> Result<crate::physics::skin::Preset> {
    let paths = crate::learn::checkpoint::RunPaths {
        root: run.to_path_buf(),
    };
    Ok(crate::learn::config::TrainConfig::load(&paths.config())?
        .scene
        .spectral
        .preset)
}

/// Make one video.
pub fn synthesize(
    job: &Job,
    force: bool,
    backend: crate::backend::Backend,
    progress: bool,
) -> Result<Report> {
    let started = std::time::Instant::now();
    let mut scene = match &job.scene {
        Some(p) => Scene::load(p)?,
        None => Scene::default(),
    };
    check_job(job)?;
    scene.spectral.preset = job_preset(job, &scene)?;
    let (source, start) = job_source(job, &scene, backend)?;
    if let Some(s) = &start {
        // A photo's video is a rendered face, lit as the photo was.
        let mut spec = scene.render.take().unwrap_or_default();
        spec.sh = crate::render::sh::ShSpec::Coefficients(s.sh.to_vec());
        scene.render = Some(spec);
    }
    let frames = (job.seconds * job.fps).round() as usize;
    if frames < 2 {
        return Err(Error::invalid("--seconds", "at least 2 frames"));
    }
    let seed = job.seed.unwrap_or(0);
    let ppg = PpgSource::parse(&job.ppg, job.ppg_rate)?;
    let p = ppg.at_rate(job.fps, frames)?;
    let scale = blood_scale(&p, job.fps, job.modulation.resolve(scene.spectral.preset))?;
    let beat = typical_beat(&p, job.fps);
    let spectral = Spectral::new(&source, scene.spectral.preset)?;
    let use_table = job.path != RenderPath::Full;
    let table = if use_table {
        let (m, b) = map_ranges(&source, &scale);
        Some(RgbTable::build(&spectral, job.table_size, m, b)?)
    } else {
        None
    };
    let table_err = table
        .as_ref()
        .map(|t| table_spot_check(t, &spectral, &source, scale[0]));
    let mut plan = Plan::new(&source, &scale, job.fps, &scene.video, seed);
    if let Some(spec) = &scene.render {
        let mut face = face::FacePlan::new(spec, frames, seed)?;
        if let Some(s) = &start {
            face.start_at(&s.pose);
        }
        plan.face = Some(face);
    }
    // The pixel colour of (fmel, fblood), linear sRGB: the table or the spectral decode,
    // each its own monomorphised render loop.
    let table_rgb = table.as_ref();
    let spectral_rgb = |m, b| spectral.rgb(m, b);
    match &table_rgb {
        Some(l) => plan.expose(*l),
        None => plan.expose(&spectral_rgb),
    }

    let staged = StagedDir::new(&job.out, force)?;
    let root = staged.path().to_path_buf();
    let frames_dir = root.join("frames");
    if !job.no_png {
        std::fs::create_dir_all(&frames_dir).map_err(|e| Error::io(&frames_dir, e))?;
    }
    let bar = crate::progress::bar(frames as u64, "synthesize", progress);
    let n = plan.side();
    let (values, every_frame_skin) = match &table_rgb {
        Some(l) => write_frames(&plan, *l, frames, job, &frames_dir, &bar)?,
        None => write_frames(&plan, &spectral_rgb, frames, job, &frames_dir, &bar)?,
    };
    bar.finish_and_clear();
    if job.npy {
        write_npy(&root, values, frames, n)?;
    }
    if job.encode {
        crate::video::ffmpeg::encode(&frames_dir, job.fps, &root.join("video.mkv"))?;
    }
    write_ppg_csv(&root, job.fps, &p, &scale)?;
    if let (Some(s), Some(photo), Some(landmarks)) = (&start, &job.photo, &job.landmarks) {
        photo::write(&root.join("photo"), s, photo, landmarks)?;
    }
    match (&plan.face, every_frame_skin) {
        (Some(face), Some(skin)) => {
            write_mask(&root, &skin, n)?;
            crate::io::write_atomic(&root.join("poses.csv"), face.poses_csv(job.fps).as_bytes())?;
        }
        _ => write_mask(&root, &video_mask(&source, &scene.video), n)?,
    }
    let path_name = if use_table { "table" } else { "full" };
    write_json(
        &root.join("meta.json"),
        &json!({
            "command": "synthesize",
            "job": job,
            "scene": scene,
            "seed": seed,
            "source": source.describe,
            "ppg": ppg.describe(),
            "frames": frames, "fps": job.fps, "size": n,
            "modulation": job.modulation.resolve(scene.spectral.preset), "preset": scene.spectral.preset,
            "blood_scale": { "min": scale.iter().copied().fold(f64::MAX, f64::min), "max": scale.iter().copied().fold(f64::MIN, f64::max),
                             "ppg_typical_beat": { "centre": beat.0, "half_peak_to_peak": beat.1, "window_s": BEAT_WINDOW_S } },
            "render_path": path_name,
            "camera": source.camera_from,
            "exposure_gain": plan.exposure_gain,
            "table_size": table.as_ref().map(|t| t.size),
            "table_spot_check_max_abs_err_linear": table_err,
            "outputs": { "frames": if job.no_png { "not written (--no-png): the frames are in video.npy" } else { "frames/frame_NNNNN.png, sRGB-encoded" }, "ppg.csv": "ground truth at the video rate: the PPG and the blood scale applied to frame k",
                         "mask.png": if scene.render.is_some() { "pixels that are skin in every frame" } else { "skin pixels that stay inside the face under the scene's motion" },
                         "masks": if scene.render.is_some() && !job.no_png { "masks/mask_NNNNN.png: each frame's skin (rasterised, eyes and mouth excluded, facing the camera)" } else { "not written (no [render])" },
                         "poses.csv": if scene.render.is_some() { "the head pose of every frame (degrees, cm)" } else { "not written (no [render])" },
                         "photo": if start.is_some() { "photo/: the unwrap (albedo.png, mask.png, shading.png, unwrap.json) and its decomposition (ID_fmel/fblood .npy and .png, ID_recon.png, ID_params.json)" } else { "not written (no --photo)" },
                         "video.npy": if job.npy { "float32 [T, H, W, 3], the frames' values in [0, 1]" } else { "not written (--npy)" } },
            "render_camera": plan.face.as_ref().map(|f| serde_json::to_value(f.camera).unwrap_or_default()),
            "versions": crate::io::versions(),
        }),
    )?;
    let out = staged.finish()?;
    Ok(Report {
        out,
        frames,
        size: n,
        seconds_taken: started.elapsed().as_secs_f64(),
        path: path_name,
        table_max_abs_err: table_err,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_checkpoint_renders_with_the_preset_it_was_trained_on() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let tmp = tempfile::tempdir().unwrap();
        for (config, preset) in [
            (
                "configs/layered.toml",
                crate::physics::skin::Preset::Layered,
            ),
            ("configs/default.toml", crate::physics::skin::Preset::Paper),
        ] {
            std::fs::copy(root.join(config), tmp.path().join("config.toml")).unwrap();
            assert_eq!(checkpoint_preset(tmp.path()).unwrap(), preset, "{config}");
        }
        assert!(checkpoint_preset(&tmp.path().join("missing")).is_err());
    }
}
