//! Every measurement of accuracy against time (`biofacenet bench`): the decoder's knobs and
//! training steps (`decoder`), where an encoder step's time goes (`ops`), all of them side by
//! side with plots (`all`), learning curves (`curves`), and video synthesis speed and the
//! pulse round trip (`video`).
//!
//! May import everything but `cli`.

pub mod all;
pub mod curves;
pub mod decoder;
pub mod face;
pub mod fidelity;
pub mod ops;
pub mod rppg;
pub mod tone;
pub mod video;

use std::path::Path;

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::physics::skin::Preset;

/// `biofacenet bench`'s request.
pub struct Request<'a> {
    /// Which benchmark (`all` for the default set).
    pub only: &'a str,
    pub quick: bool,
    pub checkpoint: Option<&'a Path>,
    pub baseline: Option<&'a Path>,
    pub out: &'a Path,
    pub force: bool,
    /// `pulse`: the skin model of the simulated albedos and videos.
    pub preset: Preset,
}

/// Run the benchmark `a.only` and print its table(s).
pub fn run(a: &Request, backend: Backend) -> Result<()> {
    let quick = a.quick;
    match a.only {
        "all" => {
            let s = all::run(quick, a.out, a.force)?;
            print!("{}", all::markdown(&s));
            eprintln!(
                "wrote bench.csv, bench.json, bench.png, training.png to {}",
                a.out.display()
            );
        }
        "video" => {
            let (by_size, by_table) = video::video_speed(quick)?;
            print!(
                "{}\n{}",
                video::speed_markdown(&by_size),
                video::speed_markdown(&by_table)
            );
            // Faces rendered on the mesh: the paper-length clip, whole and per stage.
            print!("\n{}", face::face_speed(if quick { 300 } else { 2100 })?);
        }
        "curves" => {
            let run = a
                .checkpoint
                .ok_or_else(|| Error::invalid("--checkpoint", "a training run for `curves`"))?;
            let md = curves::learning_curves(run, a.baseline, a.out)?;
            print!("{md}");
            eprintln!("wrote {}", a.out.join("learning_curves.png").display());
        }
        "pulse" => {
            let rows = video::pulse_round_trip(quick, a.checkpoint, a.preset)?;
            print!("{}", video::pulse_markdown(&rows));
        }
        "face-pulse" => {
            let (rows, took) = face::face_pulse(if quick { 20.0 } else { 60.0 })?;
            print!("{}", face::face_pulse_markdown(&rows));
            eprintln!("12 videos synthesized and read back in {took:.1} s");
        }
        "face-speed" => {
            let frames = if quick { 300 } else { 2100 };
            print!("{}", face::face_speed(frames)?);
            print!("\n{}", face::anchored_speed(frames)?);
            print!("\n{}", face::driven_speed(frames)?);
        }
        "contact-sheet" => {
            let path = face::contact_sheet(a.out)?;
            eprintln!("wrote {}", path.display());
        }
        "fidelity" => {
            let (per_type, size) = if quick { (2, 48) } else { (6, 64) };
            let mut rows = Vec::new();
            for p in [Preset::Paper, Preset::Bioface, Preset::Layered] {
                rows.extend(fidelity::preset_rows(p, per_type, size)?);
            }
            print!("{}", fidelity::markdown(&rows));
            let mut frames = Vec::new();
            for p in [Preset::Paper, Preset::Bioface, Preset::Layered] {
                frames.extend(tone::frame_rows(p, per_type, size)?);
            }
            print!("\n{}", tone::markdown(&frames));
            let png = a.out.join("fidelity.png");
            let json = a.out.join("fidelity.json");
            if !a.force && (png.exists() || json.exists()) {
                return Err(Error::invalid(
                    "out",
                    format!(
                        "no fidelity.png or fidelity.json in {} yet (use --force to replace them)",
                        a.out.display()
                    ),
                ));
            }
            crate::io::create_output_dir(a.out, &png)?;
            fidelity::plot(&rows, &png)?;
            crate::io::write_json(
                &json,
                &serde_json::json!({
                    "rows": rows, "groups": fidelity::groups(&rows),
                    "frames": frames, "frame_groups": tone::frame_groups(&frames),
                    "light": "D65", "camera": "PCA mean (b = 0)", "per_type": per_type, "size": size,
                    "seed": 2026, "versions": crate::io::versions(),
                }),
            )?;
            eprintln!("wrote {} and fidelity.json", png.display());
        }
        "lut" => {
            let rows = decoder::lut_vs_analytic(backend, quick)?;
            print!("{}", decoder::lut_table_markdown(&rows));
        }
        "encoder-step" => {
            let rows = both_kernels(|| decoder::encoder_steps(backend, quick))?;
            print!("{}", decoder::steps_table_markdown(&rows));
        }
        "rppg-step" => {
            let rows = rppg::rppg_step(backend, quick)?;
            print!("{}", ops::ops_markdown(&rows));
        }
        "encoder-ops" => {
            let rows = both_kernels(|| ops::encoder_ops(backend, quick))?;
            print!("{}", ops::ops_markdown(&rows));
        }
        "train" => {
            let rows = both_kernels(|| decoder::train_steps(backend, quick))?;
            print!("{}", decoder::steps_table_markdown(&rows));
        }
        "direct-fit" => {
            println!(
                "| step | SSE (one 64² image) | fmel r | fblood r | fblood MAE |\n|---|---|---|---|---|"
            );
            for (it, sse, rm, rb, mae) in decoder::direct_fit(if quick { 300 } else { 600 })? {
                println!("| {it} | {sse:.2e} | {rm:.4} | {rb:.4} | {mae:.5} |");
            }
        }
        other => {
            return Err(Error::invalid(
                "only",
                format!(
                    "`all`, `fidelity`, `lut`, `train`, `encoder-step`, `encoder-ops`, `rppg-step`, `direct-fit`, `video`, `pulse`, `face-pulse`, `face-speed`, `contact-sheet` or `curves`, got `{other}`"
                ),
            ));
        }
    }
    Ok(())
}

/// Rows from burn's own operations, then from our kernels (`learn::kernels`), each model
/// labelled with which; the process's setting is restored afterwards.
fn both_kernels<R: Labelled>(run: impl Fn() -> Result<Vec<R>>) -> Result<Vec<R>> {
    let before = crate::learn::kernels::enabled();
    let mut rows = Vec::new();
    for on in [false, true] {
        crate::learn::kernels::set_enabled(on);
        let result = run();
        if result.is_err() {
            crate::learn::kernels::set_enabled(before);
        }
        for mut row in result? {
            row.label(if on { "our kernels" } else { "burn ops" });
            rows.push(row);
        }
    }
    crate::learn::kernels::set_enabled(before);
    Ok(rows)
}

/// A benchmark row whose model name can say which kernels ran.
trait Labelled {
    fn label(&mut self, what: &str);
}

impl Labelled for decoder::StepRow {
    fn label(&mut self, what: &str) {
        self.model = format!("{}, {what}", self.model);
    }
}

impl Labelled for ops::OpRow {
    fn label(&mut self, what: &str) {
        self.model = format!("{}, {what}", self.model);
    }
}
