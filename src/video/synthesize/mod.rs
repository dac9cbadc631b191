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

pub mod anchor;
pub mod colour;
pub mod drive;
pub mod effects;
pub mod face;
pub mod fullres;
pub mod maps;
pub(crate) mod offmesh;
pub mod output;
pub mod photo;
pub mod plan;
pub mod retone;
pub mod skin_colour;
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
use crate::video::synthesize::plan::{
    BEAT_WINDOW_S, Job, PhotoVideo, RenderPath, blood_scale, typical_beat,
};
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
            let (s, start) = photo::from_photo(
                p,
                landmarks,
                c,
                (rounds, job.photo_fit, job.maps_at),
                backend,
            )?;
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

/// A job made ready to render: its scene (the photo's light in `[render]`), source (re-toned
/// when the job asks), the PPG at the video rate and what describes it, frames and seed.
pub struct Prepared {
    pub scene: Scene,
    pub source: Source,
    /// A re-toned photo's maps before the re-toning (what its pixels show).
    pub photo_maps: Option<Source>,
    pub start: Option<photo::PhotoStart>,
    /// The head pose the render starts at (a photo's own).
    pub start_pose: Option<crate::render::pose::Pose>,
    pub ppg: Vec<f64>,
    pub ppg_describe: serde_json::Value,
    pub frames: usize,
    pub seed: u64,
    pub retoned: Option<retone::Retoned>,
}

/// Read and check everything a job needs before any output is written.
pub fn prepare(job: &Job, backend: crate::backend::Backend) -> Result<Prepared> {
    let mut scene = match &job.scene {
        Some(p) => Scene::load(p)?,
        None => Scene::default(),
    };
    check_job(job)?;
    scene.spectral.preset = job_preset(job, &scene)?;
    if let (Some(photo), PhotoVideo::Anchored) = (&job.photo, job.photo_video) {
        // Before the decomposition: an anchored video's frames are the (square) photo's.
        let (w, h) = image::image_dimensions(photo)
            .map_err(|e| Error::input(photo, format!("a PNG or JPEG photo ({e})")))?;
        anchor::require_square(w as usize, h as usize, Some(photo))?;
    }
    let (mut source, start) = job_source(job, &scene, backend)?;
    if let Some(s) = &start {
        // A photo's video is a rendered face, lit as the photo was.
        let mut spec = scene.render.take().unwrap_or_default();
        spec.sh = crate::render::sh::ShSpec::Coefficients(s.sh.to_vec());
        scene.render = Some(spec);
    }
    if job.write_landmarks && scene.render.is_none() {
        return Err(Error::invalid(
            "--write-landmarks",
            "a face video: a scene with [render], or --photo",
        ));
    }
    // An anchored video's skin changes by the ratio to the photo's own maps.
    let photo_maps = (start.is_some() && job.skin_type.is_some()).then(|| source.clone());
    let retoned = match job.skin_type {
        Some(t) => Some(retone::retone(
            &mut source.fmel,
            &source.mask,
            scene.spectral.preset,
            t,
            job.skin_level.unwrap_or(0.5),
        )?),
        None => None,
    };
    let frames = (job.seconds * job.fps).round() as usize;
    if frames < 2 {
        return Err(Error::invalid("--seconds", "at least 2 frames"));
    }
    let ppg = PpgSource::parse(&job.ppg, job.ppg_rate)?;
    Ok(Prepared {
        ppg: ppg.at_rate(job.fps, frames)?,
        ppg_describe: ppg.describe(),
        scene,
        source,
        photo_maps,
        start_pose: start.as_ref().map(|s| s.pose),
        start,
        frames,
        seed: job.seed.unwrap_or(0),
        retoned,
    })
}

/// What `render` made besides its files.
pub struct Rendered {
    pub frames: usize,
    pub size: usize,
    pub path: &'static str,
    pub table_max_abs_err: Option<f64>,
    /// The frames as 8-bit sRGB, [T·H·W·3] (with `keep_rgb8`).
    pub rgb8: Vec<u8>,
    /// The per-frame blood scale.
    pub scale: Vec<f64>,
    /// meta.json's contents.
    pub meta: serde_json::Value,
}

/// Render a prepared job into the folder `root` (frames/, masks/, ppg.csv, mask.png,
/// meta.json, and what the job adds); with `keep_rgb8`, also hand back the 8-bit frames.
pub fn render(
    job: &Job,
    prep: &Prepared,
    root: &std::path::Path,
    keep_rgb8: bool,
    bar: &indicatif::ProgressBar,
) -> Result<Rendered> {
    let (scene, source, start, p, frames, seed) = (
        &prep.scene,
        &prep.source,
        &prep.start,
        &prep.ppg,
        prep.frames,
        prep.seed,
    );
    let scale = blood_scale(p, job.fps, job.modulation.resolve(scene.spectral.preset))?;
    let beat = typical_beat(p, job.fps);
    let spectral = Spectral::new(source, scene.spectral.preset)?;
    let use_table = job.path != RenderPath::Full;
    let table = if use_table {
        let (m, b) = map_ranges(source, &scale);
        Some(RgbTable::build(&spectral, job.table_size, m, b)?)
    } else {
        None
    };
    let table_err = table
        .as_ref()
        .map(|t| table_spot_check(t, &spectral, source, scale[0]));
    let mut plan = Plan::new(source, &scale, job.fps, &scene.video, seed);
    if let Some(spec) = &scene.render {
        let mut face = face::FacePlan::new(spec, frames, seed)?;
        if let Some(pose) = &prep.start_pose {
            face.start_at(pose);
        }
        plan.face = Some(face);
        if let (Some(s), Some(photo), PhotoVideo::Anchored) = (start, &job.photo, job.photo_video) {
            let fit = &s.unwrapped.fit;
            plan.anchor = Some(
                anchor::Anchor::new(
                    &crate::photo::unwrap::Photo::load(photo)?,
                    (fit.pose, fit.px_per_cm),
                    s.sh,
                    spec,
                    frames,
                    seed,
                )?
                .with_photo_maps(prep.photo_maps.clone()),
            );
        }
    }
    // The pixel colour of (fmel, fblood), linear sRGB: the table or the spectral decode,
    // each its own monomorphised render loop.
    let table_rgb = table.as_ref();
    let spectral_rgb = |m, b| spectral.rgb(m, b);
    match &table_rgb {
        Some(l) => plan.expose(*l),
        None => plan.expose(&spectral_rgb),
    }

    let frames_dir = root.join("frames");
    if !job.no_png {
        std::fs::create_dir_all(&frames_dir).map_err(|e| Error::io(&frames_dir, e))?;
    }
    let n = plan.side();
    let outputs = output::FrameOutputs {
        bits: job.bits,
        png: !job.no_png,
        npy: job.npy,
        rgb8: keep_rgb8,
    };
    let kept = match &table_rgb {
        Some(l) => write_frames(&plan, *l, frames, outputs, &frames_dir, bar)?,
        None => write_frames(&plan, &spectral_rgb, frames, outputs, &frames_dir, bar)?,
    };
    if job.npy {
        write_npy(root, kept.values, frames, n)?;
    }
    if job.encode {
        crate::video::ffmpeg::encode(&frames_dir, job.fps, &root.join("video.mkv"))?;
    }
    write_ppg_csv(root, job.fps, p, &scale)?;
    if job.write_landmarks {
        write_landmarks(root, &plan)?;
    }
    if let (Some(s), Some(photo), Some(landmarks)) = (start, &job.photo, &job.landmarks) {
        photo::write(&root.join("photo"), s, photo, landmarks)?;
    }
    match (&plan.face, &kept.every_frame_skin) {
        (Some(face), Some(skin)) => {
            write_mask(root, skin, n)?;
            crate::io::write_atomic(&root.join("poses.csv"), face.poses_csv(job.fps).as_bytes())?;
        }
        _ => write_mask(root, &video_mask(source, &scene.video), n)?,
    }
    let path_name = if use_table { "table" } else { "full" };
    let meta = json!({
            "command": "synthesize",
            "job": job,
            "scene": scene,
            "seed": seed,
            "source": source.describe,
            "skin_type_edit": prep.retoned,
            "ppg": prep.ppg_describe,
            "ppg_mean_hr_bpm": plan::ppg_mean_hr_bpm(p, job.fps),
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
    });
    write_json(&root.join("meta.json"), &meta)?;
    Ok(Rendered {
        frames,
        size: n,
        path: path_name,
        table_max_abs_err: table_err,
        rgb8: kept.rgb8,
        scale,
        meta,
    })
}

/// `landmarks/frame_NNNNN.csv`: each frame's mesh vertices where the frame shows them, as
/// `scripts/landmarks.py` writes a face's landmarks (the canonical mesh only).
fn write_landmarks(root: &std::path::Path, plan: &Plan) -> Result<()> {
    let (mesh, camera, poses, side) = match (&plan.anchor, &plan.face) {
        (Some(a), _) => (&a.mesh, a.camera, &a.poses, a.side),
        (None, Some(f)) => (&f.mesh, f.camera, &f.poses, f.spec.size),
        _ => return Err(Error::invalid("--write-landmarks", "a face video")),
    };
    if mesh.positions.len() != crate::photo::landmarks::COUNT {
        return Err(Error::invalid(
            "--write-landmarks",
            format!(
                "the canonical face mesh ({} vertices), got a mesh of {}",
                crate::photo::landmarks::COUNT,
                mesh.positions.len()
            ),
        ));
    }
    let dir = root.join("landmarks");
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    for (k, pose) in poses.iter().enumerate() {
        crate::io::write_atomic(
            &dir.join(format!("frame_{k:05}.csv")),
            camera.landmarks_csv(mesh, pose, side).as_bytes(),
        )?;
    }
    Ok(())
}

/// Make one video.
pub fn synthesize(
    job: &Job,
    force: bool,
    backend: crate::backend::Backend,
    progress: bool,
) -> Result<Report> {
    if job.video.is_some() {
        return drive::synthesize(job, force, backend, progress);
    }
    let started = std::time::Instant::now();
    let prep = prepare(job, backend)?;
    let staged = StagedDir::new(&job.out, force)?;
    let bar = crate::progress::bar(prep.frames as u64, "synthesize", progress);
    let r = render(job, &prep, staged.path(), false, &bar)?;
    bar.finish_and_clear();
    let out = staged.finish()?;
    Ok(Report {
        out,
        frames: r.frames,
        size: r.size,
        seconds_taken: started.elapsed().as_secs_f64(),
        path: r.path,
        table_max_abs_err: r.table_max_abs_err,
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
