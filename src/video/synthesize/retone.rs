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
//! The ranges are `simulate`'s per-type base melanin ranges for the skin model the maps are in
//! (`simulate::type_ranges`): for `layered` they were calibrated so each type's mean colour under
//! D65 lands in measured skin's CIELAB (`bench --only fidelity`: Xiao et al. 2017, light I–II,
//! medium III–IV, dark V, darkest VI); `paper`/`bioface` use the paper's 1.3–43 % split in six.

use crate::error::{Error, Result};
use crate::physics::skin::Preset;
use crate::simulate::type_ranges;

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
    let (lo, hi) = type_ranges(preset).0[skin_type as usize - 1];
    Ok(lo + at * (hi - lo))
}

/// The Fitzpatrick type whose range holds melanin level `level` (the nearest range's type
/// when it lies between or outside them).
pub fn type_of_level(preset: Preset, level: f64) -> u8 {
    let ranges = type_ranges(preset).0;
    let dist = |(lo, hi): (f64, f64)| {
        if level < lo {
            lo - level
        } else if level > hi {
            level - hi
        } else {
            0.0
        }
    };
    (0..6)
        .min_by(|&a, &b| dist(ranges[a]).total_cmp(&dist(ranges[b])))
        .map_or(1, |k| k as u8 + 1)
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
                let (lo, hi) = type_ranges(preset).0[ty as usize - 1];
                assert!(
                    (lo..=hi).contains(&r.level_after),
                    "{preset:?} {ty}: {}",
                    r.level_after
                );
                assert_eq!(type_of_level(preset, r.level_after), ty);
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
    fn skin_types_parse_as_roman_or_arabic() {
        assert_eq!(parse_skin_type("vi", "t").unwrap(), 6);
        assert_eq!(parse_skin_type("3", "t").unwrap(), 3);
        let e = parse_skin_type("VII", "skin.types").unwrap_err();
        assert!(e.to_string().contains("skin.types"), "{e}");
    }
}
