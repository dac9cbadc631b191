//! `bench --only fidelity`: how each skin preset's simulated types compare with measured skin.
//! Per preset and Fitzpatrick type, `simulate`'s albedos under D65 and the PCA-mean camera:
//! CIELAB and ITA° (mean over skin pixels, then over samples; white = a perfect diffuse
//! reflector), from the rendered pixels and from the spectra directly (what a spectrophotometer
//! reports); and the blood volume pulse: AC/DC per channel of the skin's mean colour as fblood
//! moves by ±depth (the preset's default), its unit vector and angle to de Haan & van Leest's
//! [0.33, 0.77, 0.53], in white-balanced camera RGB (where that signature is defined) and in the
//! rendered linear sRGB frames. Also the L*–b* locus of each preset against the measured groups.

use std::path::Path;

use palette::white_point::{D65, WhitePoint};
use palette::{IntoColor, Lab, Xyz};
use plotters::prelude::*;
use serde::Serialize;

use crate::bench::all::plot_err;
use crate::error::Result;
use crate::physics::camera::{self, CameraPca, PcaVariant};
use crate::physics::image::render_pixel;
use crate::physics::light::{Illuminant, LightBasis};
use crate::physics::skin::{Preset, SkinModel};
use crate::scene::Scene;
use crate::simulate::{FITZPATRICK_NAMES, Simulator, render_step};
use crate::spectra::{CameraDatabase, Grid};

/// The blood volume pulse signature for a white-balanced camera (de Haan & van Leest 2014).
pub use crate::video::pulse::DE_HAAN_SIGNATURE as PBV;
pub use crate::video::pulse::angle_deg;
use crate::video::pulse::unit;

pub use crate::simulate::{MEASURED, Measured};

#[derive(Debug, Clone, Serialize)]
pub struct TypeRow {
    pub preset: Preset,
    pub skin_type: String,
    pub samples: usize,
    /// Rendered (D65, PCA-mean camera, linear sRGB → CIELAB): L*, a*, b*, ITA°.
    pub lab: [f64; 3],
    pub ita_deg: f64,
    /// From the spectra directly (CIE 1931 2°, D65).
    pub lab_spectral: [f64; 3],
    /// AC/DC (peak to peak over mean, %) per channel, white-balanced camera RGB.
    pub acdc_camera_pct: [f64; 3],
    pub signature_camera: [f64; 3],
    pub angle_camera_deg: f64,
    /// The same in the rendered linear sRGB.
    pub acdc_srgb_pct: [f64; 3],
    pub angle_srgb_deg: f64,
    pub depth: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct GroupRow {
    pub preset: Preset,
    pub group: String,
    pub lab: [f64; 3],
    pub within: [bool; 3],
}

pub fn lab_of(c: [f64; 3]) -> [f64; 3] {
    let l = crate::bench::all::lab(c);
    [l.l, l.a, l.b]
}

/// The presets of `rows`, in order.
fn presets(rows: &[TypeRow]) -> Vec<Preset> {
    let mut p: Vec<Preset> = rows.iter().map(|r| r.preset).collect();
    p.dedup();
    p
}

/// ITA° = atan((L* − 50)/b*) in degrees.
pub fn ita(lab: [f64; 3]) -> f64 {
    (lab[0] - 50.0).atan2(lab[2]).to_degrees()
}

/// XYZ of reflectance `r` under unit-sum `e` with CMFs `cmf`.
fn xyz(r: &[f64], e: &[f64], cmf: &[Vec<f64>]) -> [f64; 3] {
    std::array::from_fn(|c| (0..e.len()).map(|k| e[k] * r[k] * cmf[c][k]).sum())
}

/// The spectral CIELAB of reflectance `r` (XYZ relative to the perfect reflector's `white`,
/// scaled to palette's D65 white, then palette's Lab).
fn lab_spectral(r: &[f64], e: &[f64], cmf: &[Vec<f64>], white: [f64; 3]) -> [f64; 3] {
    let s = xyz(r, e, cmf);
    let n = <D65 as WhitePoint<f64>>::get_xyz();
    let l: Lab<D65, f64> = Xyz::<D65, f64>::new(
        s[0] / white[0] * n.x,
        s[1] / white[1] * n.y,
        s[2] / white[2] * n.z,
    )
    .into_color();
    [l.l, l.a, l.b]
}

/// The fidelity rows of one preset: `per_type` samples of each type at `size` px.
pub fn preset_rows(preset: Preset, per_type: usize, size: usize) -> Result<Vec<TypeRow>> {
    let text = "[light]\nmode = \"fixed\"\nilluminant = \"d65\"\n[camera]\nmode = \"fixed\"\nb = [0.0, 0.0]\n";
    let mut scene = Scene::from_toml(text, Path::new("fidelity.toml"))?;
    scene.spectral.preset = preset;
    let sim = Simulator::new(size, &scene)?;
    let grid = Grid::new(render_step(scene.spectral.step_nm))?;
    let skin = SkinModel::new(preset, &grid)?;
    let (w, cct) = Illuminant::parse("d65")?.one_hot();
    let e = LightBasis::new(&grid)?.mixture(&w, cct);
    let db = CameraDatabase::load()?;
    let s = CameraPca::compute(&db, PcaVariant::Biofaces)?.sensitivities([0.0, 0.0], &grid);
    let cmf = camera::cmf_on_grid(&grid)?;
    let t = camera::t_matrix(&s, &cmf)?;
    let depth = crate::video::synthesize::plan::default_depth(preset);
    // The rendered perfect diffuse reflector: CIELAB's white for the rendered pixels.
    let ones = vec![1.0; grid.len()];
    let white = render_pixel(&ones, &e, &s, &t).linear_srgb;
    let white_xyz = xyz(&ones, &e, &cmf);
    let mut rows = Vec::new();
    for ty in 1..=6u8 {
        let (mut lab, mut lab_s) = ([0.0; 3], [0.0; 3]);
        let (mut ac_cam, mut ac_srgb) = ([0.0; 3], [0.0; 3]);
        for i in 0..per_type {
            let sample = sim.sample(2026, (ty as usize - 1) + 6 * i)?;
            debug_assert_eq!(sample.truth.skin_type, ty);
            let skin_px: Vec<usize> = (0..sample.mask.len()).filter(|&k| sample.mask[k]).collect();
            let n = skin_px.len().max(1) as f64;
            let (mut l_img, mut ls_img) = ([0.0; 3], [0.0; 3]);
            let mut means = [[0.0; 3]; 3]; // camera wb at 1−d, 1, 1+d
            let mut means_srgb = [[0.0; 3]; 3];
            for &k in &skin_px {
                let rgb: [f64; 3] =
                    std::array::from_fn(|c| sample.linear_rgb[k * 3 + c] / white[c]);
                let px = lab_of(rgb);
                let (m, b) = (sample.fmel[k] as f64, sample.fblood[k] as f64);
                let r0 = skin.reflectance(m, b);
                let ps = lab_spectral(&r0, &e, &cmf, white_xyz);
                for c in 0..3 {
                    l_img[c] += px[c] / n;
                    ls_img[c] += ps[c] / n;
                }
                for (j, f) in [1.0 - depth, 1.0, 1.0 + depth].into_iter().enumerate() {
                    let r = if j == 1 {
                        r0.clone()
                    } else {
                        skin.reflectance(m, b * f)
                    };
                    let p = render_pixel(&r, &e, &s, &t);
                    for c in 0..3 {
                        means[j][c] += p.white_balanced[c] / n;
                        means_srgb[j][c] += p.linear_srgb[c] / n;
                    }
                }
            }
            for c in 0..3 {
                lab[c] += l_img[c] / per_type as f64;
                lab_s[c] += ls_img[c] / per_type as f64;
                ac_cam[c] += 100.0 * (means[0][c] - means[2][c]) / means[1][c] / per_type as f64;
                ac_srgb[c] += 100.0 * (means_srgb[0][c] - means_srgb[2][c])
                    / means_srgb[1][c].max(1e-12)
                    / per_type as f64;
            }
        }
        rows.push(TypeRow {
            preset,
            skin_type: FITZPATRICK_NAMES[ty as usize - 1].into(),
            samples: per_type,
            lab,
            ita_deg: ita(lab),
            lab_spectral: lab_s,
            acdc_camera_pct: ac_cam,
            signature_camera: unit(ac_cam),
            angle_camera_deg: angle_deg(ac_cam, PBV),
            acdc_srgb_pct: ac_srgb,
            angle_srgb_deg: angle_deg(ac_srgb, PBV),
            depth,
        });
    }
    Ok(rows)
}

/// Per preset and measured group, the mean of `rows`' CIELAB (each row: its preset, type name
/// and L* a* b*) over the group's types, and whether each of L*, a*, b* lies in its range.
pub fn group_means(rows: &[(Preset, &str, [f64; 3])]) -> Vec<GroupRow> {
    let mut presets: Vec<Preset> = rows.iter().map(|r| r.0).collect();
    presets.dedup();
    let mut out = Vec::new();
    for p in presets {
        for g in &MEASURED {
            let sel: Vec<[f64; 3]> = rows
                .iter()
                .filter(|(rp, ty, _)| {
                    *rp == p
                        && g.types
                            .iter()
                            .any(|&t| FITZPATRICK_NAMES[t as usize - 1] == *ty)
                })
                .map(|r| r.2)
                .collect();
            let n = sel.len().max(1) as f64;
            let lab: [f64; 3] = std::array::from_fn(|c| sel.iter().map(|l| l[c]).sum::<f64>() / n);
            let inside = |v: f64, (lo, hi): (f64, f64)| (lo..=hi).contains(&v);
            out.push(GroupRow {
                preset: p,
                group: g.name.into(),
                lab,
                within: [
                    inside(lab[0], g.l),
                    inside(lab[1], g.a),
                    inside(lab[2], g.b),
                ],
            });
        }
    }
    out
}

/// Group means of the rendered CIELAB and whether each lies in the measured range.
pub fn groups(rows: &[TypeRow]) -> Vec<GroupRow> {
    let labs: Vec<(Preset, &str, [f64; 3])> = rows
        .iter()
        .map(|r| (r.preset, r.skin_type.as_str(), r.lab))
        .collect();
    group_means(&labs)
}

/// The groups as a markdown table, `what` naming its group column.
pub fn groups_markdown(what: &str, groups: &[GroupRow]) -> String {
    let mut s = format!(
        "| preset | {what} | L* | a* | b* | L* in range | a* in range | b* in range |\n|---|---|---|---|---|---|---|---|\n"
    );
    for g in groups {
        let m = MEASURED
            .iter()
            .find(|m| m.name == g.group)
            .expect("a measured group");
        let yes = |ok: bool, (lo, hi): (f64, f64)| {
            format!("{} ({lo}–{hi})", if ok { "yes" } else { "no" })
        };
        s += &format!(
            "| {:?} | {} | {:.1} | {:.1} | {:.1} | {} | {} | {} |\n",
            g.preset,
            g.group,
            g.lab[0],
            g.lab[1],
            g.lab[2],
            yes(g.within[0], m.l),
            yes(g.within[1], m.a),
            yes(g.within[2], m.b)
        );
    }
    s
}

/// Whether a preset's L*–b* locus bends back as measured skin's does: b* peaks (≤ 22) at a
/// type between I and VI lying at L* 45–65 (measured: 18–20 near L* 50–60), and the darkest
/// type's b* is ≤ 15 and at least 2 below the peak (measured: 10–15 for dark skin).
pub fn bends_back(rows: &[TypeRow], preset: Preset) -> bool {
    let sel: Vec<&TypeRow> = rows.iter().filter(|r| r.preset == preset).collect();
    let Some((peak, top)) = sel
        .iter()
        .enumerate()
        .max_by(|x, y| x.1.lab[2].total_cmp(&y.1.lab[2]))
    else {
        return false;
    };
    let last = sel[sel.len() - 1].lab[2];
    peak > 0
        && peak + 1 < sel.len()
        && top.lab[2] <= 22.0
        && (45.0..=65.0).contains(&top.lab[0])
        && last <= 15.0
        && last < top.lab[2] - 2.0
}

/// The markdown tables.
pub fn markdown(rows: &[TypeRow]) -> String {
    let mut s = String::from(
        "| preset | type | L* | a* | b* | ITA° | spectral L* a* b* | AC/DC % R G B (camera) | signature (camera) | angle camera | angle sRGB | depth |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s += &format!(
            "| {:?} | {} | {:.1} | {:.1} | {:.1} | {:.0} | {:.1} {:.1} {:.1} | {:.3} {:.3} {:.3} | [{:.2}, {:.2}, {:.2}] | {:.1}° | {:.1}° | {} |\n",
            r.preset,
            r.skin_type,
            r.lab[0],
            r.lab[1],
            r.lab[2],
            r.ita_deg,
            r.lab_spectral[0],
            r.lab_spectral[1],
            r.lab_spectral[2],
            r.acdc_camera_pct[0],
            r.acdc_camera_pct[1],
            r.acdc_camera_pct[2],
            r.signature_camera[0],
            r.signature_camera[1],
            r.signature_camera[2],
            r.angle_camera_deg,
            r.angle_srgb_deg,
            r.depth
        );
    }
    s += "\n";
    s += &groups_markdown("measured group", &groups(rows));
    s += "\n| preset | L*–b* locus bends back |\n|---|---|\n";
    for p in presets(rows) {
        s += &format!(
            "| {p:?} | {} |\n",
            if bends_back(rows, p) { "yes" } else { "no" }
        );
    }
    s
}

/// The L*–b* plane: each preset's types (a line through I..VI) and the measured groups (boxes).
pub fn plot(rows: &[TypeRow], path: &Path) -> Result<()> {
    crate::bench::all::write_png(path, (900, 640), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(
                "L*–b* of simulated types (D65) against measured skin",
                ("sans-serif", 22),
            )
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0f64..50f64, 10f64..85f64)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("b*")
            .y_desc("L*")
            .draw()
            .map_err(plot_err)?;
        let grey = RGBColor(120, 120, 120);
        for m in &MEASURED {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(m.b.0, m.l.0), (m.b.1, m.l.1)],
                    grey.mix(0.25).filled(),
                )))
                .map_err(plot_err)?
                .label(format!("measured: {}", m.name))
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 10, y + 5)], grey.mix(0.4).filled())
                });
        }
        let colours = [
            RGBColor(200, 40, 40),
            RGBColor(40, 90, 200),
            RGBColor(20, 150, 60),
        ];
        for (i, p) in presets(rows).iter().enumerate() {
            let c = colours[i % colours.len()];
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.preset == *p)
                .map(|r| (r.lab[2], r.lab[0]))
                .collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                .map_err(plot_err)?
                .label(format!("{p:?}"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2))
                });
            chart
                .draw_series(pts.iter().map(|&xy| Circle::new(xy, 4, c.filled())))
                .map_err(plot_err)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(plot_err)?;
        Ok(())
    })
}
