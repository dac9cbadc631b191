//! Learning curves (`bench --only curves --checkpoint RUN [--baseline RUN]`): validation fmel
//! and fblood r from a run's `metrics.csv` against optimisation steps and wall time (the pixel
//! lessons' steps and seconds, `pixel_lessons.json`, counted before the first epoch), as
//! `learning_curves.png` and a markdown table.

use std::path::{Path, PathBuf};

use crate::bench::all::{plot_err, write_png};
use crate::error::{Error, Result};
use crate::learn::checkpoint::RunPaths;
use crate::learn::config::TrainConfig;

/// One epoch of a run: where it stood.
#[derive(Debug, Clone)]
pub struct CurvePoint {
    pub epoch: usize,
    /// Optimisation steps so far (pixel lessons included).
    pub steps: usize,
    /// Wall seconds so far (pixel lessons and epochs; data simulation excluded).
    pub seconds: f64,
    pub fmel_r: f64,
    pub fblood_r: f64,
}

/// A run's curve, read from its folder.
pub fn read_curve(run: &Path) -> Result<Vec<CurvePoint>> {
    let paths = RunPaths {
        root: run.to_path_buf(),
    };
    let cfg = TrainConfig::load(&paths.config())?;
    let run_json: serde_json::Value = read_json(&run.join("run.json"))?;
    let train_images = run_json["train_images"].as_u64().ok_or_else(|| {
        Error::input(
            run.join("run.json"),
            "a `train_images` count (a training run's run.json)",
        )
    })? as usize;
    let steps_per_epoch = train_images.div_ceil(cfg.train.batch_size.max(1));
    let lessons = run.join("pixel_lessons.json");
    let (mut steps, mut seconds) = (0usize, 0.0f64);
    if lessons.is_file() {
        let l = read_json(&lessons)?;
        steps = l["steps"].as_u64().unwrap_or(0) as usize;
        seconds = l["seconds"].as_f64().unwrap_or(0.0);
    }
    let metrics = paths.metrics();
    let text = std::fs::read_to_string(&metrics).map_err(|e| Error::io(&metrics, e))?;
    let mut out = Vec::new();
    for (no, line) in text.lines().enumerate().skip(1) {
        let cells: Vec<&str> = line.split(',').collect();
        let num = |i: usize| -> Result<f64> {
            cells
                .get(i)
                .and_then(|c| c.parse::<f64>().ok())
                .ok_or_else(|| Error::Data {
                    file: metrics.display().to_string(),
                    line: no + 1,
                    expected: format!("a number in column {}", i + 1),
                })
        };
        steps += steps_per_epoch;
        seconds += num(10)?;
        out.push(CurvePoint {
            epoch: num(0)? as usize,
            steps,
            seconds,
            fmel_r: num(5)?,
            fblood_r: num(7)?,
        });
    }
    Ok(out)
}

fn read_json(path: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::input(path, format!("JSON ({e})")))
}

/// Plot `runs` (label, curve) into `path`: r against steps (left) and wall time (right).
pub fn plot_curves(runs: &[(String, Vec<CurvePoint>)], path: &Path) -> Result<()> {
    use plotters::prelude::*;
    write_png(path, (1200, 520), |root| {
        let panels = root.split_evenly((1, 2));
        let smax = runs
            .iter()
            .flat_map(|r| r.1.iter().map(|p| p.steps))
            .max()
            .unwrap_or(1) as f64;
        let tmax = runs
            .iter()
            .flat_map(|r| r.1.iter().map(|p| p.seconds))
            .fold(1e-3, f64::max);
        let colours = [BLUE, RED, GREEN, MAGENTA];
        for (panel, (xdesc, xmax, by_time)) in panels.iter().zip([
            ("optimisation steps", smax, false),
            ("wall seconds (2 cores)", tmax, true),
        ]) {
            let mut chart = ChartBuilder::on(panel)
                .caption(
                    "Validation r: fmel (dashed), fblood (solid)",
                    ("sans-serif", 18),
                )
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(50)
                .build_cartesian_2d(0.0..xmax * 1.05, -0.3..1.0)
                .map_err(plot_err)?;
            chart
                .configure_mesh()
                .x_desc(xdesc)
                .y_desc("Pearson r")
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(plot_err)?;
            for ((label, curve), c) in runs.iter().zip(colours) {
                let x = |p: &CurvePoint| if by_time { p.seconds } else { p.steps as f64 };
                let blood: Vec<(f64, f64)> = curve.iter().map(|p| (x(p), p.fblood_r)).collect();
                let mel: Vec<(f64, f64)> = curve.iter().map(|p| (x(p), p.fmel_r)).collect();
                chart
                    .draw_series(LineSeries::new(blood, c.stroke_width(2)))
                    .map_err(plot_err)?
                    .label(label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
                chart
                    .draw_series(DashedLineSeries::new(mel, 6, 4, c.stroke_width(1)))
                    .map_err(plot_err)?;
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(plot_err)?;
        }
        Ok(())
    })
}

/// The curves of `run` (and `baseline`) into `out/learning_curves.png`; a markdown table of
/// the last epoch of each.
pub fn learning_curves(run: &Path, baseline: Option<&Path>, out: &Path) -> Result<String> {
    let mut runs: Vec<(String, PathBuf)> = Vec::new();
    if let Some(b) = baseline {
        runs.push((b.display().to_string(), b.to_path_buf()));
    }
    runs.push((run.display().to_string(), run.to_path_buf()));
    let curves: Vec<(String, Vec<CurvePoint>)> = runs
        .iter()
        .map(|(label, dir)| Ok((label.clone(), read_curve(dir)?)))
        .collect::<Result<_>>()?;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    plot_curves(&curves, &out.join("learning_curves.png"))?;
    let mut md = String::from(
        "| run | epochs | steps | wall s | val fmel r | val fblood r |\n|---|---|---|---|---|---|\n",
    );
    for (label, c) in &curves {
        if let Some(p) = c.last() {
            md += &format!(
                "| {label} | {} | {} | {:.0} | {:.3} | {:.3} |\n",
                p.epoch, p.steps, p.seconds, p.fmel_r, p.fblood_r
            );
        }
    }
    Ok(md)
}
