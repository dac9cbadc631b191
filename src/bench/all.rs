//! `biofacenet bench [--quick] [--out DIR]`: every knob of the decoder side by side, error
//! against the f64 1 nm analytic reference and time, plus training (validation loss against
//! wall time, both model sizes) and synthesis frames/s. Writes `bench.csv`, `bench.json`,
//! `bench.png` (error vs time with the Pareto front) and `training.png`.

use std::path::Path;
use std::time::Instant;

use burn::tensor::{Tensor, TensorData};
use palette::color_difference::Ciede2000;
use palette::{IntoColor, Lab, LinSrgb, white_point::D65};
use serde::Serialize;

use crate::backend::Backend;
use crate::bench::decoder::{halton, median};
use crate::decoder::{Decoder, DecoderInput, to_vec};
use crate::error::{Error, Result};
use crate::physics::camera::{self, CameraPca, PcaVariant};
use crate::physics::image::render_pixel;
use crate::physics::light::{Illuminant, LightBasis};
use crate::physics::skin::{SkinModel, fblood_from_u, fmel_from_u};
use crate::scene::{Reflectance, Scene};
use crate::spectra::{CameraDatabase, Grid};

#[derive(Debug, Clone, Serialize)]
pub struct KnobRow {
    pub knob: String,
    pub variant: String,
    /// Median ms for one decode of all test points (forward only).
    pub time_ms: f64,
    pub reflectance_max: f64,
    pub reflectance_rms: f64,
    pub rgb_max: f64,
    pub rgb_rms: f64,
    pub de2000_max: f64,
    pub de2000_mean: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct TrainPoint {
    pub model: String,
    pub step: usize,
    pub seconds: f64,
    pub val_loss: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub points: usize,
    pub light: String,
    pub camera: String,
    pub reference: String,
    pub knobs: Vec<KnobRow>,
    pub pareto: Vec<String>,
    pub training: Vec<TrainPoint>,
    pub synthesis: Vec<crate::bench::video::SpeedRow>,
    pub defaults: serde_json::Value,
    pub versions: serde_json::Value,
}

/// Linear sRGB (negatives clipped) → CIELAB, D65.
pub(crate) fn lab(c: [f64; 3]) -> Lab<D65, f64> {
    LinSrgb::new(c[0].max(0.0), c[1].max(0.0), c[2].max(0.0)).into_color()
}

struct Reference {
    u: Vec<(f64, f64)>,
    /// 1 nm reflectance [P][321].
    reflectance: Vec<Vec<f64>>,
    rgb: Vec<[f64; 3]>,
    lab: Vec<Lab<D65, f64>>,
}

const LIGHT: &str = "d65";

fn reference(points: usize) -> Result<Reference> {
    let grid = Grid::new(1)?;
    let skin = SkinModel::new(Default::default(), &grid)?;
    let (w, cct) = Illuminant::parse(LIGHT)?.one_hot();
    let e = LightBasis::new(&grid)?.mixture(&w, cct);
    let db = CameraDatabase::load()?;
    let s = CameraPca::compute(&db, PcaVariant::Biofaces)?.sensitivities([0.0, 0.0], &grid);
    let t = camera::t_matrix(&s, &camera::cmf_on_grid(&grid)?)?;
    let u: Vec<(f64, f64)> = (1..=points)
        .map(|i| (0.01 + 0.99 * halton(i, 2), 0.01 + 0.99 * halton(i, 3)))
        .collect();
    let reflectance: Vec<Vec<f64>> = u
        .iter()
        .map(|&(a, b)| skin.reflectance(fmel_from_u(a), fblood_from_u(b)))
        .collect();
    let rgb: Vec<[f64; 3]> = reflectance
        .iter()
        .map(|r| render_pixel(r, &e, &s, &t).linear_srgb)
        .collect();
    let lab = rgb.iter().map(|&c| lab(c)).collect();
    Ok(Reference {
        u,
        reflectance,
        rgb,
        lab,
    })
}

fn scene(step: u32, reflectance: Reflectance, lut: usize) -> Scene {
    let mut s = Scene::default();
    s.spectral.step_nm = step;
    s.spectral.reflectance = reflectance;
    s.spectral.lut_size = lut;
    s.light.mode = crate::scene::Mode::Fixed;
    s.light.illuminant = Some(LIGHT.into());
    s.camera.mode = crate::scene::Mode::Fixed;
    s.camera.b = Some([0.0, 0.0]);
    s
}

/// Errors of a variant's reflectance (on its own grid) and colour against the reference.
fn score(r: &Reference, step: u32, refl: &[f64], bands: usize, rgb: &[[f64; 3]]) -> [f64; 6] {
    let (mut rmax, mut rsq, mut n) = (0.0f64, 0.0, 0usize);
    for (p, full) in r.reflectance.iter().enumerate() {
        for k in 0..bands {
            let e = (refl[p * bands + k] - full[k * step as usize]).abs();
            rmax = rmax.max(e);
            rsq += e * e;
            n += 1;
        }
    }
    let (mut cmax, mut csq, mut dmax, mut dsum) = (0.0f64, 0.0, 0.0f64, 0.0);
    for (p, c) in rgb.iter().enumerate() {
        for (ch, v) in c.iter().enumerate() {
            let e = (v - r.rgb[p][ch]).abs();
            cmax = cmax.max(e);
            csq += e * e;
        }
        let d = lab(*c).difference(r.lab[p]);
        dmax = dmax.max(d);
        dsum += d;
    }
    let np = rgb.len() as f64;
    [
        rmax,
        (rsq / n as f64).sqrt(),
        cmax,
        (csq / (3.0 * np)).sqrt(),
        dmax,
        dsum / np,
    ]
}

/// One tensor variant: build the decoder, decode the points, time it.
fn tensor_variant(
    r: &Reference,
    backend: Backend,
    knob: &str,
    variant: String,
    sc: &Scene,
    reps: usize,
) -> Result<KnobRow> {
    let device = backend.device()?;
    let dec = Decoder::new(sc, &device)?;
    let p = r.u.len();
    let col = |f: fn(&(f64, f64)) -> f64| {
        TensorData::new(r.u.iter().map(|x| f(x) as f32).collect::<Vec<_>>(), [p])
    };
    let (um, ub) = (col(|x| x.0), col(|x| x.1));
    let inputs = || {
        (
            Tensor::<1>::from_data(um.clone(), &device),
            Tensor::<1>::from_data(ub.clone(), &device),
        )
    };
    // The image of the points (the timed work): light and camera are fixed by the scene.
    let decode = |a: Tensor<1>, b: Tensor<1>| {
        dec.forward(DecoderInput {
            u_mel: a.reshape([1, 1, p]),
            u_blood: b.reshape([1, 1, p]),
            light_logits: None,
            camera_logits: None,
            shading: None,
            specular: None,
        })
        .map(|out| out.linear_srgb)
    };
    let (a, b) = inputs();
    let refl = to_vec(dec.reflectance(a.clone(), b.clone()));
    let img = to_vec(decode(a, b)?);
    let mut times = Vec::new();
    for _ in 0..reps {
        let t = Instant::now();
        let (a, b) = inputs();
        let _ = to_vec(decode(a, b)?.sum());
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let bands = dec.grid.len();
    let rgb: Vec<[f64; 3]> = (0..p)
        .map(|k| [img[k] as f64, img[p + k] as f64, img[2 * p + k] as f64])
        .collect();
    let refl: Vec<f64> = refl.iter().map(|&v| v as f64).collect();
    let [rmax, rrms, cmax, crms, dmax, dmean] = score(r, sc.spectral.step_nm, &refl, bands, &rgb);
    Ok(KnobRow {
        knob: knob.into(),
        variant,
        time_ms: median(times),
        reflectance_max: rmax,
        reflectance_rms: rrms,
        rgb_max: cmax,
        rgb_rms: crms,
        de2000_max: dmax,
        de2000_mean: dmean,
    })
}

/// The f64 scalar path (the references' own code) at `step`, one thread.
fn scalar_variant(r: &Reference, step: u32) -> Result<KnobRow> {
    let grid = Grid::new(step)?;
    let skin = SkinModel::new(Default::default(), &grid)?;
    let (w, cct) = Illuminant::parse(LIGHT)?.one_hot();
    let e = LightBasis::new(&grid)?.mixture(&w, cct);
    let db = CameraDatabase::load()?;
    let s = CameraPca::compute(&db, PcaVariant::Biofaces)?.sensitivities([0.0, 0.0], &grid);
    let t = camera::t_matrix(&s, &camera::cmf_on_grid(&grid)?)?;
    let t0 = Instant::now();
    let refl: Vec<Vec<f64>> =
        r.u.iter()
            .map(|&(a, b)| skin.reflectance(fmel_from_u(a), fblood_from_u(b)))
            .collect();
    let rgb: Vec<[f64; 3]> = refl
        .iter()
        .map(|x| render_pixel(x, &e, &s, &t).linear_srgb)
        .collect();
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    let flat: Vec<f64> = refl.concat();
    let [rmax, rrms, cmax, crms, dmax, dmean] = score(r, step, &flat, grid.len(), &rgb);
    Ok(KnobRow {
        knob: "precision".into(),
        variant: format!("f64 scalar, analytic, {step} nm"),
        time_ms: ms,
        reflectance_max: rmax,
        reflectance_rms: rrms,
        rgb_max: cmax,
        rgb_rms: crms,
        de2000_max: dmax,
        de2000_mean: dmean,
    })
}

/// Validation loss against wall time for a model size, training on simulated albedos.
fn training_curve(
    name: &str,
    model: crate::learn::model::ModelConfig,
    quick: bool,
) -> Result<Vec<TrainPoint>> {
    use burn::module::Module;
    use burn::optim::{AdamConfig, GradientsParams};

    use crate::learn::config::OptimConfig;

    use crate::learn::loss::loss;
    let (size, n_train, n_val, batch) = if quick {
        (32, 48, 16, 8)
    } else {
        (64, 96, 32, 16)
    };
    let steps = match (quick, name) {
        (true, "default") => 24,
        (true, _) => 8,
        (false, "default") => 120,
        (false, _) => 36,
    };
    let every = (steps / 6).max(1);
    let sc = Scene::default();
    let sim = crate::simulate::Simulator::new(size, &sc)?;
    let samples = (0..n_train + n_val)
        .map(|i| sim.sample(99, i))
        .collect::<Result<Vec<_>>>()?;
    let data = crate::learn::data::Dataset::from_samples(samples, size, Default::default());
    let device = Backend::Flex.autodiff_device()?;
    device.seed(3);
    let plain = Backend::Flex.device()?;
    let mut m = model.init(&sc, &device);
    let dec = Decoder::new(&sc, &device)?;
    let val_dec = Decoder::new(&sc, &plain)?;
    let ocfg = OptimConfig::default();
    let mut optim = AdamConfig::new().init();
    let val_idx: Vec<usize> = (n_train..n_train + n_val).collect();
    let mut out = Vec::new();
    let mut train_time = 0.0;
    let val = |m: &crate::learn::model::UNet| -> Result<f64> {
        let mv = m.valid();
        let (x, mask) = data.batch(&val_idx, &plain);
        let d = val_dec.forward(mv.forward(x.clone()).decoder_input())?;
        Ok(to_vec(loss(&ocfg, &d, x, mask).total)[0] as f64)
    };
    out.push(TrainPoint {
        model: name.into(),
        step: 0,
        seconds: 0.0,
        val_loss: val(&m)?,
    });
    for step in 1..=steps {
        let idx: Vec<usize> = (0..batch)
            .map(|k| ((step - 1) * batch + k) % n_train)
            .collect();
        let t = Instant::now();
        let (x, mask) = data.batch(&idx, &device);
        let d = dec.forward(m.forward(x.clone()).decoder_input())?;
        let l = loss(&ocfg, &d, x, mask);
        let grads = GradientsParams::from_grads(l.total.backward(), &m);
        m = optim.step(ocfg.lr, m, grads);
        train_time += t.elapsed().as_secs_f64();
        if step % every == 0 || step == steps {
            out.push(TrainPoint {
                model: name.into(),
                step,
                seconds: train_time,
                val_loss: val(&m)?,
            });
        }
    }
    Ok(out)
}

/// Indices of the rows not dominated in (time, max ΔE2000).
pub fn pareto(rows: &[KnobRow]) -> Vec<usize> {
    (0..rows.len())
        .filter(|&i| {
            !rows.iter().enumerate().any(|(j, o)| {
                j != i
                    && o.time_ms <= rows[i].time_ms
                    && o.de2000_max <= rows[i].de2000_max
                    && (o.time_ms < rows[i].time_ms || o.de2000_max < rows[i].de2000_max)
            })
        })
        .collect()
}

pub fn run(quick: bool, out: &Path, force: bool) -> Result<Summary> {
    let staged = crate::io::StagedDir::new(out, force)?;
    let points = if quick { 8_192 } else { 65_536 };
    let reps = if quick { 3 } else { 5 };
    let r = reference(points)?;
    let mut knobs = Vec::new();
    for step in [1u32, 5, 10, 20] {
        knobs.push(tensor_variant(
            &r,
            Backend::Flex,
            "spectral step",
            format!("analytic, {step} nm"),
            &scene(step, Reflectance::Analytic, 256),
            reps,
        )?);
    }
    for lut in [64usize, 128, 256, 512] {
        knobs.push(tensor_variant(
            &r,
            Backend::Flex,
            "reflectance",
            format!("table {lut}², 10 nm"),
            &scene(10, Reflectance::Lut, lut),
            reps,
        )?);
    }
    knobs.push(scalar_variant(&r, 10)?);
    for b in [Backend::Flex, Backend::Ndarray] {
        if b.device().is_ok() {
            knobs.push(tensor_variant(
                &r,
                b,
                "backend",
                format!("{b:?}, table 256², 10 nm").to_lowercase(),
                &scene(10, Reflectance::Lut, 256),
                reps,
            )?);
        }
    }
    let front = pareto(&knobs);
    let mut training = training_curve(
        "default",
        crate::learn::model::ModelConfig::default(),
        quick,
    )?;
    training.extend(training_curve(
        "paper",
        crate::learn::model::ModelConfig::paper(),
        quick,
    )?);
    let (synthesis, _) = crate::bench::video::video_speed(true)?;
    let summary = Summary {
        points,
        light: LIGHT.into(),
        camera: "PCA mean (b = 0)".into(),
        reference: "f64 analytic skin model on a 1 nm grid, same light and camera".into(),
        pareto: front
            .iter()
            .map(|&i| format!("{}: {}", knobs[i].knob, knobs[i].variant))
            .collect(),
        knobs,
        training,
        synthesis,
        defaults: serde_json::json!({
            "decoder": "table 256², 10 nm, f32, flex",
            "why": "at 10 nm the colour error is set by the spectral step, not by the table: every table size gives the analytic path's colour at a third of its time; 256² keeps the reflectance error near 2e-5 (64²: 3.5e-4) for the same time. 5 nm would cut the colour error by 2.5x at about twice the table's time; the paper's 10 nm grid stays the default",
            "synthesis": "RGB table 128² (see bench --only video)",
        }),
        versions: crate::io::versions(),
    };
    let root = staged.path();
    let mut w = csv::Writer::from_writer(Vec::new());
    for row in &summary.knobs {
        w.serialize(row)
            .map_err(|e| Error::Internal(e.to_string()))?;
    }
    let bytes = w.into_inner().map_err(|e| Error::Internal(e.to_string()))?;
    crate::io::write_atomic(&root.join("bench.csv"), &bytes)?;
    crate::io::write_json(&root.join("bench.json"), &summary)?;
    plot_knobs(&summary.knobs, &front, &root.join("bench.png"))?;
    plot_training(&summary.training, &root.join("training.png"))?;
    staged.finish()?;
    Ok(summary)
}

const FONT: &[u8] = include_bytes!("../../data/fonts/DejaVuSans.ttf");

fn register_font() {
    use std::sync::Once;
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let _ =
            plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, FONT);
    });
}

pub(crate) fn plot_err<E: std::fmt::Display>(e: E) -> Error {
    Error::Internal(format!("plot: {e}"))
}

pub(crate) type Root<'a> =
    plotters::drawing::DrawingArea<plotters::backend::BitMapBackend<'a>, plotters::coord::Shift>;

/// A white PNG of `size` drawn by `draw`, written aside and renamed into place.
pub(crate) fn write_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Root) -> Result<()>,
) -> Result<()> {
    use plotters::prelude::*;
    register_font();
    let tmp = path.with_extension("png.tmp.png");
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        draw(&root)?;
        root.present().map_err(plot_err)?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

fn plot_knobs(rows: &[KnobRow], front: &[usize], path: &Path) -> Result<()> {
    use plotters::prelude::*;
    write_png(path, (1000, 640), |root| {
        let (tmin, tmax) = rows.iter().fold((f64::MAX, f64::MIN), |(a, b), r| {
            (a.min(r.time_ms), b.max(r.time_ms))
        });
        let (emin, emax) = rows.iter().fold((f64::MAX, f64::MIN), |(a, b), r| {
            (a.min(r.de2000_max.max(1e-6)), b.max(r.de2000_max))
        });
        let mut chart = ChartBuilder::on(root)
            .caption(
                "Decoder knobs: colour error against time (lower left is better)",
                ("sans-serif", 22),
            )
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(
                (tmin * 0.7..tmax * 1.5).log_scale(),
                (emin * 0.5..emax * 2.0).log_scale(),
            )
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("time per decode of the test points (ms, log)")
            .y_desc("max CIEDE2000 vs f64 1 nm (log)")
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(plot_err)?;
        let mut f: Vec<(f64, f64)> = front
            .iter()
            .map(|&i| (rows[i].time_ms, rows[i].de2000_max.max(1e-6)))
            .collect();
        f.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart
            .draw_series(LineSeries::new(f, RED.stroke_width(2)))
            .map_err(plot_err)?
            .label("Pareto front")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
        let colours = [BLUE, GREEN, MAGENTA, BLACK, CYAN];
        let knobs: Vec<String> = rows.iter().fold(Vec::new(), |mut v, r| {
            if !v.contains(&r.knob) {
                v.push(r.knob.clone());
            }
            v
        });
        for (ki, k) in knobs.iter().enumerate() {
            let c = colours[ki % colours.len()];
            let pts: Vec<&KnobRow> = rows.iter().filter(|r| &r.knob == k).collect();
            chart
                .draw_series(
                    pts.iter()
                        .map(|r| Circle::new((r.time_ms, r.de2000_max.max(1e-6)), 5, c.filled())),
                )
                .map_err(plot_err)?
                .label(k.as_str())
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, c.filled()));
            chart
                .draw_series(pts.iter().enumerate().map(|(j, r)| {
                    // Stagger the labels of points that share an error level.
                    let lift = 1.15 * 1.22f64.powi(j as i32 * (k != "spectral step") as i32);
                    Text::new(
                        r.variant.clone(),
                        (r.time_ms * 1.05, r.de2000_max.max(1e-6) * lift),
                        ("sans-serif", 12),
                    )
                }))
                .map_err(plot_err)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(plot_err)?;
        Ok(())
    })
}

fn plot_training(points: &[TrainPoint], path: &Path) -> Result<()> {
    use plotters::prelude::*;
    write_png(path, (900, 560), |root| {
        let tmax = points
            .iter()
            .map(|p| p.seconds)
            .fold(0.0, f64::max)
            .max(1e-3);
        let (lmin, lmax) = points.iter().fold((f64::MAX, f64::MIN), |(a, b), p| {
            (a.min(p.val_loss), b.max(p.val_loss))
        });
        let mut chart = ChartBuilder::on(root)
            .caption(
                "Training: validation loss against wall time",
                ("sans-serif", 22),
            )
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..tmax * 1.05, (lmin * 0.7..lmax * 1.4).log_scale())
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("training seconds (2 cores)")
            .y_desc("validation loss (log)")
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(plot_err)?;
        for (name, c) in [("default", BLUE), ("paper", RED)] {
            let s: Vec<(f64, f64)> = points
                .iter()
                .filter(|p| p.model == name)
                .map(|p| (p.seconds, p.val_loss))
                .collect();
            chart
                .draw_series(LineSeries::new(s.clone(), c.stroke_width(2)))
                .map_err(plot_err)?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
            chart
                .draw_series(s.iter().map(|&p| Circle::new(p, 4, c.filled())))
                .map_err(plot_err)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(plot_err)?;
        Ok(())
    })
}

pub fn markdown(s: &Summary) -> String {
    let mut out = format!(
        "{} test points over the (u_mel, u_blood) square, light {}, camera {}; reference: {}.\n\n| knob | variant | ms | refl. max | refl. RMS | RGB max | RGB RMS | ΔE00 max | ΔE00 mean | Pareto |\n|---|---|---|---|---|---|---|---|---|---|\n",
        s.points, s.light, s.camera, s.reference
    );
    for r in &s.knobs {
        let on = s.pareto.contains(&format!("{}: {}", r.knob, r.variant));
        out += &format!(
            "| {} | {} | {:.1} | {:.1e} | {:.1e} | {:.1e} | {:.1e} | {:.3} | {:.4} | {} |\n",
            r.knob,
            r.variant,
            r.time_ms,
            r.reflectance_max,
            r.reflectance_rms,
            r.rgb_max,
            r.rgb_rms,
            r.de2000_max,
            r.de2000_mean,
            if on { "yes" } else { "" }
        );
    }
    out += "\n| model | step | training s | validation loss |\n|---|---|---|---|\n";
    for p in &s.training {
        out += &format!(
            "| {} | {} | {:.1} | {:.5} |\n",
            p.model, p.step, p.seconds, p.val_loss
        );
    }
    out += "\n";
    out += &crate::bench::video::speed_markdown(&s.synthesis);
    out
}
