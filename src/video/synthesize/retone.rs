//! Re-toning a face to another Fitzpatrick type (`synthesize --skin-type`, `dataset`'s skin
//! types): the melanin map is scaled so its level — the median fmel over the skin — lands at a
//! point of the target type's range, its spatial pattern (freckles, moles, tone variation) kept
//! as ratios; the blood map is untouched.
//!
//! fmel' = L_T · (fmel / L)^g: g = 1 (a pure scaling, every ratio kept) unless that would take
//! the skin's 99.5th percentile past the skin model's largest melanin fraction (0.43: the
//! paper's range, and the table's), in which case g < 1 compresses the pattern in the log
//! domain just enough (a light face's moles, 7× its level, cannot stay 7× on type VI); the few
//! texels above the percentile are clamped. The log map is then an affine function of the
//! original's, so the log pattern's correlation with the original's is 1 but for those texels.
//!
//! The ranges are [`tone_ranges`], in the units of the skin model the maps are in. For `layered`
//! they are `simulate`'s per-type base melanin ranges, calibrated so each type's mean colour
//! under D65 lands in measured skin's CIELAB (`bench --only fidelity`: Xiao et al. 2017, light
//! I–II, medium III–IV, dark V, darkest VI). `paper` and `bioface` simulate from the paper's
//! 1.3–43 % split in six, which renders type VI at L* 16 (measured: 27–46), so a face
//! decomposed by a paper run and re-toned to VI by that split came out nearly black; a re-tone
//! in those models aims instead at the melanin that renders as light (L*) as `layered`'s range
//! ends do. `simulate` keeps the paper's split (the training data do not change).

use std::sync::OnceLock;

use palette::{IntoColor, Lab, LinSrgb, white_point::D65};

use crate::error::{Error, Result};
use crate::physics::camera::{self, CameraPca, PcaVariant, Rgb};
use crate::physics::image::render_pixel;
use crate::physics::light::{Illuminant, LightBasis};
use crate::physics::skin::{Preset, SkinModel};
use crate::simulate::{FBLOOD_BASE, FBLOOD_BASE_LAYERED, FITZPATRICK_FMEL_LAYERED, render_step};
use crate::spectra::{CameraDatabase, Grid};

/// The largest melanin fraction a re-toned map holds (within the skin model's 0.43, as
/// `simulate` clamps).
pub const FMEL_MAX: f64 = 0.42;
/// The share of skin texels the pattern's compression leaves above `FMEL_MAX` (clamped).
pub const CLAMP_QUANTILE: f64 = 0.995;
/// The smallest (as `simulate` clamps).
pub const FMEL_MIN: f64 = 0.001;

/// The median of `values` where `mask` holds (all values if none do).
pub fn masked_median(values: &[f64], mask: &[bool]) -> f64 {
    let mut v: Vec<f64> = values
        .iter()
        .zip(mask)
        .filter(|(_, m)| **m)
        .map(|(x, _)| *x)
        .collect();
    if v.is_empty() {
        v = values.to_vec();
    }
    crate::video::synthesize::plan::median(&mut v)
}

/// A Fitzpatrick type 1..=6 from `I`..`VI` or `1`..`6`.
pub fn parse_skin_type(s: &str, field: &str) -> Result<u8> {
    let t = match s.trim().to_ascii_uppercase().as_str() {
        "I" | "1" => 1,
        "II" | "2" => 2,
        "III" | "3" => 3,
        "IV" | "4" => 4,
        "V" | "5" => 5,
        "VI" | "6" => 6,
        _ => {
            return Err(Error::invalid(
                field,
                format!("a Fitzpatrick type I–VI (or 1–6), got `{s}`"),
            ));
        }
    };
    Ok(t)
}

/// The melanin level of type `skin_type` at position `at` ∈ [0, 1] of its range.
pub fn target_level(preset: Preset, skin_type: u8, at: f64) -> Result<f64> {
    if !(1..=6).contains(&skin_type) {
        return Err(Error::invalid(
            "skin_type",
            format!("a Fitzpatrick type I–VI, got {skin_type}"),
        ));
    }
    if !(at.is_finite() && (0.0..=1.0).contains(&at)) {
        return Err(Error::invalid(
            "skin_level",
            format!("a position in [0, 1] of the type's melanin range, got {at}"),
        ));
    }
    let (lo, hi) = tone_ranges(preset)?[skin_type as usize - 1];
    Ok(lo + at * (hi - lo))
}

/// What is fixed for measuring albedos' CIELAB under one skin model, as `bench --only
/// fidelity` does: the reflectance under D65 seen by the PCA-mean camera, in linear sRGB
/// relative to a perfect diffuse reflector rendered the same way.
pub struct LabMeter {
    skin: SkinModel,
    e: Vec<f64>,
    s: Rgb<Vec<f64>>,
    t: [[f64; 3]; 3],
    white: [f64; 3],
}

impl LabMeter {
    pub fn new(preset: Preset) -> Result<Self> {
        let grid = Grid::new(render_step(crate::scene::Spectral::default().step_nm))?;
        let skin = SkinModel::new(preset, &grid)?;
        let (w, cct) = Illuminant::parse("d65")?.one_hot();
        let e = LightBasis::new(&grid)?.mixture(&w, cct);
        let db = CameraDatabase::load()?;
        let s = CameraPca::compute(&db, PcaVariant::Biofaces)?.sensitivities([0.0, 0.0], &grid);
        let t = camera::t_matrix(&s, &camera::cmf_on_grid(&grid)?)?;
        let white = render_pixel(&vec![1.0; grid.len()], &e, &s, &t).linear_srgb;
        Ok(Self {
            skin,
            e,
            s,
            t,
            white,
        })
    }

    /// The CIELAB of one texel's melanin and blood.
    pub fn lab(&self, fmel: f64, fblood: f64) -> [f64; 3] {
        let p = render_pixel(
            &self.skin.reflectance(fmel, fblood),
            &self.e,
            &self.s,
            &self.t,
        );
        let c: [f64; 3] = std::array::from_fn(|i| (p.linear_srgb[i] / self.white[i]).max(0.0));
        let l: Lab<D65, f64> = LinSrgb::new(c[0], c[1], c[2]).into_color();
        [l.l, l.a, l.b]
    }

    /// The mean CIELAB over every `stride`-th skin texel of the maps.
    pub fn mean_lab(&self, fmel: &[f64], fblood: &[f64], mask: &[bool], stride: usize) -> [f64; 3] {
        let (mut acc, mut n) = ([0.0; 3], 0usize);
        for k in (0..fmel.len()).filter(|&k| mask[k]).step_by(stride.max(1)) {
            let l = self.lab(fmel[k], fblood[k]);
            for c in 0..3 {
                acc[c] += l[c];
            }
            n += 1;
        }
        acc.map(|v| v / n.max(1) as f64)
    }
}

/// The melanin ranges a re-tone aims at, per Fitzpatrick type, in `preset`'s units: `layered`'s
/// own (calibrated to measured skin); for `paper` and `bioface`, each end of `layered`'s range
/// carried to the melanin at which the preset's skin (at the middle of its blood range) renders
/// at the same L* as `layered`'s (at the middle of its own), found by bisection in
/// [`FMEL_MIN`, `FMEL_MAX`] (L* falls with melanin). Computed once per preset.
pub fn tone_ranges(preset: Preset) -> Result<[(f64, f64); 6]> {
    static PAPER: OnceLock<std::result::Result<[(f64, f64); 6], String>> = OnceLock::new();
    static BIOFACE: OnceLock<std::result::Result<[(f64, f64); 6], String>> = OnceLock::new();
    let cell = match preset {
        Preset::Layered => return Ok(FITZPATRICK_FMEL_LAYERED),
        Preset::Paper => &PAPER,
        Preset::Bioface => &BIOFACE,
    };
    cell.get_or_init(|| lightness_matched(preset).map_err(|e| e.to_string()))
        .clone()
        .map_err(|e| Error::Internal(format!("the {preset:?} re-tone ranges: {e}")))
}

fn lightness_matched(preset: Preset) -> Result<[(f64, f64); 6]> {
    let (reference, own) = (LabMeter::new(Preset::Layered)?, LabMeter::new(preset)?);
    let mid = |(lo, hi): (f64, f64)| 0.5 * (lo + hi);
    let (blood_ref, blood) = (mid(FBLOOD_BASE_LAYERED), mid(FBLOOD_BASE));
    let matched = |fmel_ref: f64| {
        let target = reference.lab(fmel_ref, blood_ref)[0];
        let (mut lo, mut hi) = (FMEL_MIN, FMEL_MAX);
        for _ in 0..60 {
            let m = 0.5 * (lo + hi);
            if own.lab(m, blood)[0] > target {
                lo = m;
            } else {
                hi = m;
            }
        }
        0.5 * (lo + hi)
    };
    Ok(FITZPATRICK_FMEL_LAYERED.map(|(lo, hi)| (matched(lo), matched(hi))))
}

/// The Fitzpatrick type whose re-tone range ([`tone_ranges`]) holds melanin level `level` (the
/// nearest range's type when it lies between or outside them).
pub fn type_of_level(preset: Preset, level: f64) -> Result<u8> {
    let ranges = tone_ranges(preset)?;
    let dist = |(lo, hi): (f64, f64)| {
        if level < lo {
            lo - level
        } else if level > hi {
            level - hi
        } else {
            0.0
        }
    };
    Ok((0..6)
        .min_by(|&a, &b| dist(ranges[a]).total_cmp(&dist(ranges[b])))
        .map_or(1, |k| k as u8 + 1))
}

/// What a re-toning did.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Retoned {
    pub skin_type: u8,
    /// The median fmel over the skin before and after.
    pub level_before: f64,
    pub level_after: f64,
    /// The factor the level was multiplied by, and the exponent g of the pattern (1: every
    /// ratio kept).
    pub factor: f64,
    pub exponent: f64,
    /// Share of skin texels clamped at `FMEL_MIN` / `FMEL_MAX`.
    pub clamped_share: f64,
}

/// Scale `fmel` (in the `preset`'s units) so its median over `mask` becomes the level of
/// `skin_type` at `at` of the type's range.
pub fn retone(
    fmel: &mut [f64],
    mask: &[bool],
    preset: Preset,
    skin_type: u8,
    at: f64,
) -> Result<Retoned> {
    let target = target_level(preset, skin_type, at)?;
    let before = masked_median(fmel, mask);
    if !(before.is_finite() && before > 0.0) {
        return Err(Error::invalid(
            "skin_type",
            format!("a face with melanin to scale: its median fmel is {before}"),
        ));
    }
    let factor = target / before;
    let mut skin_values: Vec<f64> = fmel
        .iter()
        .zip(mask)
        .filter(|(_, m)| **m)
        .map(|(v, _)| *v)
        .collect();
    skin_values.sort_by(f64::total_cmp);
    let q = |p: f64| {
        skin_values
            [((p * (skin_values.len() - 1) as f64).round() as usize).min(skin_values.len() - 1)]
    };
    let (hi, lo) = (q(CLAMP_QUANTILE), q(1.0 - CLAMP_QUANTILE));
    let mut exponent: f64 = 1.0;
    if target * hi / before > FMEL_MAX && hi > before {
        exponent = exponent.min((FMEL_MAX / target).ln() / (hi / before).ln());
    }
    if target * lo / before < FMEL_MIN && lo < before && lo > 0.0 {
        exponent = exponent.min((FMEL_MIN / target).ln() / (lo / before).ln());
    }
    let (mut clamped, mut skin) = (0usize, 0usize);
    for (v, m) in fmel.iter_mut().zip(mask) {
        let s = target * (v.max(1e-12) / before).powf(exponent);
        let c = s.clamp(FMEL_MIN, FMEL_MAX);
        if *m {
            skin += 1;
            if c != s {
                clamped += 1;
            }
        }
        *v = c;
    }
    Ok(Retoned {
        skin_type,
        level_before: before,
        level_after: masked_median(fmel, mask),
        factor,
        exponent,
        clamped_share: clamped as f64 / skin.max(1) as f64,
    })
}

/// Pearson correlation of two maps over `mask`.
pub fn masked_pearson(a: &[f64], b: &[f64], mask: &[bool]) -> f64 {
    let idx: Vec<usize> = (0..a.len()).filter(|&k| mask[k]).collect();
    let n = idx.len() as f64;
    let (ma, mb) = (
        idx.iter().map(|&k| a[k]).sum::<f64>() / n,
        idx.iter().map(|&k| b[k]).sum::<f64>() / n,
    );
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for &k in &idx {
        let (x, y) = (a[k] - ma, b[k] - mb);
        sab += x * y;
        saa += x * x;
        sbb += y * y;
    }
    sab / (saa * sbb).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::type_ranges;

    #[test]
    fn retoning_moves_the_level_into_the_type_and_keeps_the_pattern() {
        // A light face: level 0.035 with a ±20 % pattern and a few freckles.
        let n = 400;
        let fmel0: Vec<f64> = (0..n)
            .map(|k| {
                let x = k as f64 / n as f64;
                let freckle = if k % 37 == 0 { 0.02 } else { 0.0 };
                0.035 * (1.0 + 0.2 * (9.0 * x).sin()) + freckle
            })
            .collect();
        let mask: Vec<bool> = (0..n).map(|k| k % 11 != 0).collect();
        for preset in [Preset::Layered, Preset::Paper] {
            for ty in 1..=6u8 {
                let mut fmel = fmel0.clone();
                let r = retone(&mut fmel, &mask, preset, ty, 0.5).unwrap();
                let (lo, hi) = tone_ranges(preset).unwrap()[ty as usize - 1];
                assert!(
                    (lo..=hi).contains(&r.level_after),
                    "{preset:?} {ty}: {}",
                    r.level_after
                );
                assert_eq!(type_of_level(preset, r.level_after).unwrap(), ty);
                let corr = masked_pearson(&fmel0, &fmel, &mask);
                assert!(corr > 0.99, "{preset:?} {ty}: r {corr}");
                assert!(r.exponent > 0.0 && r.exponent <= 1.0);
                assert!(fmel.iter().all(|v| (FMEL_MIN..=FMEL_MAX).contains(v)));
                assert!(fmel.iter().all(|v| v.is_finite()));
            }
        }
        let mut fmel = fmel0.clone();
        assert!(retone(&mut fmel, &mask, Preset::Layered, 7, 0.5).is_err());
        assert!(retone(&mut fmel, &mask, Preset::Layered, 3, 1.5).is_err());
        let mut zero = vec![0.0; n];
        assert!(retone(&mut zero, &mask, Preset::Layered, 3, 0.5).is_err());
    }

    #[test]
    fn a_paper_re_tone_renders_each_type_as_light_as_the_calibrated_model_does() {
        let (layered, paper) = (
            LabMeter::new(Preset::Layered).unwrap(),
            LabMeter::new(Preset::Paper).unwrap(),
        );
        let mid = |(lo, hi): (f64, f64)| 0.5 * (lo + hi);
        let ranges = tone_ranges(Preset::Paper).unwrap();
        let darkest = crate::simulate::MEASURED
            .iter()
            .find(|g| g.types == [6])
            .unwrap();
        let mut last = 0.0;
        for ty in 0..6 {
            for (end, (r, c)) in [
                (ranges[ty].0, FITZPATRICK_FMEL_LAYERED[ty].0),
                (ranges[ty].1, FITZPATRICK_FMEL_LAYERED[ty].1),
            ]
            .into_iter()
            .enumerate()
            {
                let want = layered.lab(c, mid(FBLOOD_BASE_LAYERED))[0];
                let got = paper.lab(r, mid(FBLOOD_BASE))[0];
                assert!(
                    (got - want).abs() < 0.01,
                    "type {} end {end}: L* {got} for {want}",
                    ty + 1
                );
                // Ordered: each range above the last (the calibrated ranges I–IV touch).
                assert!(
                    r >= last && (FMEL_MIN..=FMEL_MAX).contains(&r),
                    "type {}: {r}",
                    ty + 1
                );
                last = r;
            }
            assert!(
                ranges[ty].1 > ranges[ty].0,
                "type {}: {:?}",
                ty + 1,
                ranges[ty]
            );
        }
        // Type VI's middle: in measured darkest skin's L* with the matched range, far below it
        // with the paper's own split (what a re-tone used before).
        let l_matched = paper.lab(mid(ranges[5]), mid(FBLOOD_BASE))[0];
        let l_split = paper.lab(mid(type_ranges(Preset::Paper).0[5]), mid(FBLOOD_BASE))[0];
        assert!(
            (darkest.l.0..=darkest.l.1).contains(&l_matched),
            "L* {l_matched}"
        );
        assert!(l_split < darkest.l.0, "L* {l_split}");
        assert_eq!(
            tone_ranges(Preset::Layered).unwrap(),
            type_ranges(Preset::Layered).0
        );
    }

    #[test]
    fn skin_types_parse_as_roman_or_arabic() {
        assert_eq!(parse_skin_type("vi", "t").unwrap(), 6);
        assert_eq!(parse_skin_type("3", "t").unwrap(), 3);
        let e = parse_skin_type("VII", "skin.types").unwrap_err();
        assert!(e.to_string().contains("skin.types"), "{e}");
    }
}
