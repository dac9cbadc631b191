//! `bench --only fidelity`'s frame rows: the skin tone a rendered video's frames show. Per
//! Fitzpatrick type, a simulated face (mesh layout, D65, the PCA-mean camera) is rendered on the
//! mesh under ambient light in front of an 18 % grey card (0.18 × the rendered perfect
//! reflector), exposed, encoded to 8-bit sRGB, and read back: the skin's CIELAB against that
//! grey (what a colour chart beside the face measures), and its L* against the frame's full
//! scale, once with the exposure metered on the whole frame and once on the skin. Metered on
//! the skin every type comes out at the same brightness; metered on the frame a dark face stays
//! darker than the room around it.

use std::path::Path;

use serde::Serialize;

use crate::bench::fidelity::{GroupRow, group_means, groups_markdown, lab_of};
use crate::error::{Error, Result};
use crate::physics::camera::{self, CameraPca, PcaVariant};
use crate::physics::image::{render_pixel, srgb_to_linear};
use crate::physics::light::{Illuminant, LightBasis};
use crate::physics::skin::Preset;
use crate::render::sh::ShSpec;
use crate::render::spec::RenderSpec;
use crate::scene::{Exposure, Meter, Scene, VideoEffects};
use crate::simulate::{FITZPATRICK_NAMES, Layout, Simulator, render_step};
use crate::spectra::{CameraDatabase, Grid};
use crate::video::synthesize::colour::Spectral;
use crate::video::synthesize::effects::Plan;
use crate::video::synthesize::face::FacePlan;
use crate::video::synthesize::sources::Source;

/// The grey card's reflectance.
pub const GREY: f64 = 0.18;

#[derive(Debug, Clone, Serialize)]
pub struct FrameTone {
    pub preset: Preset,
    pub skin_type: String,
    pub samples: usize,
    /// The skin's CIELAB against the grey card (frame-metered 8-bit frames).
    pub lab_vs_grey: [f64; 3],
    /// The skin's L* against the frame's full scale, metered on the frame and on the skin.
    pub l_frame_meter: f64,
    pub l_skin_meter: f64,
    /// The same, frame-metered, with the face at half the frame's height (a webcam's framing).
    pub l_frame_meter_half: f64,
    /// The exposure gains of the two meters.
    pub gain_frame_meter: f64,
    pub gain_skin_meter: f64,
}

/// The rendered perfect reflector's linear sRGB under D65 and the PCA-mean camera.
fn white_under_d65(grid: &Grid) -> Result<[f64; 3]> {
    let (w, cct) = Illuminant::parse("d65")?.one_hot();
    let e = LightBasis::new(grid)?.mixture(&w, cct);
    let db = CameraDatabase::load()?;
    let s = CameraPca::compute(&db, PcaVariant::Biofaces)?.sensitivities([0.0, 0.0], grid);
    let t = camera::t_matrix(&s, &camera::cmf_on_grid(grid)?)?;
    Ok(render_pixel(&vec![1.0; grid.len()], &e, &s, &t).linear_srgb)
}

/// Frame 0 of `source` metered by `meter`: the skin's and the card's mean linear sRGB
/// (decoded from the 8-bit frame; skin pixels whose 4-neighbours are all skin), and the gain.
fn frame_means(
    source: &Source,
    spec: &RenderSpec,
    colour: &Spectral,
    meter: Meter,
) -> Result<([f64; 3], [f64; 3], f64)> {
    let effects = VideoEffects {
        quantize_bits: Some(8),
        exposure: Some(Exposure {
            meter,
            ..Default::default()
        }),
        ..Default::default()
    };
    let scale = [1.0];
    let mut plan = Plan::new(source, &scale, 30.0, &effects, 1);
    plan.face = Some(FacePlan::new(spec, 1, 1)?);
    let look = |m: f64, b: f64| colour.rgb(m, b);
    plan.expose(&look);
    let (frame, mask) = plan.frame(0, &look);
    let mask = mask.ok_or_else(|| Error::Internal("a rendered frame's skin mask".into()))?;
    let n = spec.size;
    let (mut skin, mut ns) = ([0.0; 3], 0usize);
    for y in 1..n - 1 {
        for x in 1..n - 1 {
            let k = y * n + x;
            if mask[k] && mask[k - 1] && mask[k + 1] && mask[k - n] && mask[k + n] {
                for c in 0..3 {
                    skin[c] += srgb_to_linear(frame[k * 3 + c] as f64);
                }
                ns += 1;
            }
        }
    }
    if ns == 0 {
        return Err(Error::Internal("no skin in the rendered frame".into()));
    }
    // The card: the frame's corner (the face never reaches it).
    let card: [f64; 3] = std::array::from_fn(|c| srgb_to_linear(frame[c] as f64));
    Ok((skin.map(|v| v / ns as f64), card, plan.exposure_gain))
}

/// The frame rows of `preset`: `per_type` simulated faces of each type at `size` px.
pub fn frame_rows(preset: Preset, per_type: usize, size: usize) -> Result<Vec<FrameTone>> {
    let text = "[light]\nmode = \"fixed\"\nilluminant = \"d65\"\n[camera]\nmode = \"fixed\"\nb = [0.0, 0.0]\n";
    let mut scene = Scene::from_toml(text, Path::new("tone.toml"))?;
    scene.spectral.preset = preset;
    let sim = Simulator::new(size, &scene)?.with_layout(Layout::Mesh)?;
    let white = white_under_d65(&Grid::new(render_step(scene.spectral.step_nm))?)?;
    let spec = RenderSpec {
        size: 2 * size,
        sh: ShSpec::Preset("ambient".into()),
        background: white.map(|w| GREY * w),
        motion: None,
        ..Default::default()
    };
    let half = RenderSpec {
        fill: 0.5,
        ..spec.clone()
    };
    let mut rows = Vec::new();
    for ty in 1..=6u8 {
        let (mut lab, mut l_frame, mut l_skin, mut g_frame, mut g_skin) =
            ([0.0; 3], 0.0, 0.0, 0.0, 0.0);
        let mut l_half = 0.0;
        for i in 0..per_type {
            let sample = sim.sample(2026, (ty as usize - 1) + 6 * i)?;
            let source = Source::from_sample(&sample, size, &scene)?;
            let colour = Spectral::new(&source, preset)?;
            let (skin, card, g) = frame_means(&source, &spec, &colour, Meter::Frame)?;
            let rel: [f64; 3] = std::array::from_fn(|c| skin[c] * GREY / card[c].max(1e-9));
            let l = lab_of(rel);
            let (skin_s, _, gs) = frame_means(&source, &spec, &colour, Meter::Skin)?;
            let (skin_h, _, _) = frame_means(&source, &half, &colour, Meter::Frame)?;
            let k = 1.0 / per_type as f64;
            for c in 0..3 {
                lab[c] += k * l[c];
            }
            l_frame += k * lab_of(skin)[0];
            l_skin += k * lab_of(skin_s)[0];
            l_half += k * lab_of(skin_h)[0];
            g_frame += k * g;
            g_skin += k * gs;
        }
        rows.push(FrameTone {
            preset,
            skin_type: FITZPATRICK_NAMES[ty as usize - 1].into(),
            samples: per_type,
            lab_vs_grey: lab,
            l_frame_meter: l_frame,
            l_skin_meter: l_skin,
            l_frame_meter_half: l_half,
            gain_frame_meter: g_frame,
            gain_skin_meter: g_skin,
        });
    }
    Ok(rows)
}

/// Per preset and measured group: the mean CIELAB against the grey card and whether each of
/// L*, a*, b* lies in the group's measured range.
#[derive(Debug, Clone, Serialize)]
pub struct FrameGroup {
    pub preset: Preset,
    pub group: String,
    pub lab_vs_grey: [f64; 3],
    pub within: [bool; 3],
}

fn grey_card_groups(rows: &[FrameTone]) -> Vec<GroupRow> {
    let labs: Vec<(Preset, &str, [f64; 3])> = rows
        .iter()
        .map(|r| (r.preset, r.skin_type.as_str(), r.lab_vs_grey))
        .collect();
    group_means(&labs)
}

pub fn frame_groups(rows: &[FrameTone]) -> Vec<FrameGroup> {
    grey_card_groups(rows)
        .into_iter()
        .map(|g| FrameGroup {
            preset: g.preset,
            group: g.group,
            lab_vs_grey: g.lab,
            within: g.within,
        })
        .collect()
}

/// The markdown tables.
pub fn markdown(rows: &[FrameTone]) -> String {
    let mut s = String::from(
        "| preset | type | L* a* b* against the grey card | L* of the frame, frame-metered | L* of the frame, skin-metered | L*, frame-metered, face half the frame high | gain (frame / skin meter) |\n|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s += &format!(
            "| {:?} | {} | {:.1} {:.1} {:.1} | {:.1} | {:.1} | {:.1} | {:.2} / {:.2} |\n",
            r.preset,
            r.skin_type,
            r.lab_vs_grey[0],
            r.lab_vs_grey[1],
            r.lab_vs_grey[2],
            r.l_frame_meter,
            r.l_skin_meter,
            r.l_frame_meter_half,
            r.gain_frame_meter,
            r.gain_skin_meter
        );
    }
    s += "\n";
    s += &groups_markdown(
        "frames: measured group, against the grey card",
        &grey_card_groups(rows),
    );
    s
}
