//! How a dataset's skin tones land: each albedo's mean CIELAB as `bench --only fidelity`
//! measures it (its reflectance under D65, the PCA-mean camera, white = a perfect diffuse
//! reflector), and per Fitzpatrick group whether the mean lies in measured skin's ranges
//! (`simulate::MEASURED`).

use serde::Serialize;

use crate::simulate::{FITZPATRICK_NAMES, MEASURED};

/// The CIELAB meter (moved to `video::synthesize::retone`, whose re-tone aims by it).
pub use crate::video::synthesize::retone::LabMeter;

/// Per type: how many videos and their albedos' mean Lab.
#[derive(Debug, Clone, Serialize)]
pub struct TypeBalance {
    pub skin_type: String,
    pub videos: usize,
    pub lab: [f64; 3],
}

/// Per measured group: the types' mean Lab and whether L*, a*, b* lie in the measured ranges.
#[derive(Debug, Clone, Serialize)]
pub struct GroupBalance {
    pub group: &'static str,
    pub lab: [f64; 3],
    pub within: [bool; 3],
}

/// Tally (skin type, Lab) pairs per type and per measured group.
pub fn tally(items: &[(u8, [f64; 3])]) -> (Vec<TypeBalance>, Vec<GroupBalance>) {
    let types: Vec<TypeBalance> = (1..=6u8)
        .filter_map(|t| {
            let sel: Vec<&[f64; 3]> = items
                .iter()
                .filter(|(s, _)| *s == t)
                .map(|(_, l)| l)
                .collect();
            (!sel.is_empty()).then(|| TypeBalance {
                skin_type: FITZPATRICK_NAMES[t as usize - 1].into(),
                videos: sel.len(),
                lab: std::array::from_fn(|c| {
                    sel.iter().map(|l| l[c]).sum::<f64>() / sel.len() as f64
                }),
            })
        })
        .collect();
    let groups = MEASURED
        .iter()
        .filter_map(|g| {
            // The group's mean over its types' means (as the fidelity bench averages).
            let sel: Vec<&TypeBalance> = types
                .iter()
                .filter(|r| {
                    g.types
                        .iter()
                        .any(|&t| FITZPATRICK_NAMES[t as usize - 1] == r.skin_type)
                })
                .collect();
            if sel.is_empty() {
                return None;
            }
            let lab: [f64; 3] = std::array::from_fn(|c| {
                sel.iter().map(|r| r.lab[c]).sum::<f64>() / sel.len() as f64
            });
            let inside = |v: f64, (lo, hi): (f64, f64)| (lo..=hi).contains(&v);
            Some(GroupBalance {
                group: g.name,
                lab,
                within: [
                    inside(lab[0], g.l),
                    inside(lab[1], g.a),
                    inside(lab[2], g.b),
                ],
            })
        })
        .collect();
    (types, groups)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::skin::Preset;
    use crate::video::synthesize::retone::{masked_pearson, retone};

    #[test]
    fn a_type_i_face_re_toned_to_vi_lands_in_vi_and_keeps_its_pattern() {
        let scene = crate::scene::Scene {
            spectral: crate::scene::Spectral {
                preset: Preset::Layered,
                ..Default::default()
            },
            ..Default::default()
        };
        let sim = crate::simulate::Simulator::new(64, &scene)
            .unwrap()
            .with_layout(crate::simulate::Layout::Mesh)
            .unwrap();
        let meter = LabMeter::new(Preset::Layered).unwrap();
        let darkest = MEASURED.iter().find(|g| g.types == [6]).unwrap();
        // Samples 0 and 6 are type I.
        for index in [0, 6] {
            let s = sim.sample(3, index).unwrap();
            assert_eq!(s.truth.skin_type, 1);
            let fmel0: Vec<f64> = s.fmel.iter().map(|&v| v as f64).collect();
            let fblood: Vec<f64> = s.fblood.iter().map(|&v| v as f64).collect();
            for at in [0.0, 0.5, 1.0] {
                let mut fmel = fmel0.clone();
                let rt = retone(&mut fmel, &s.mask, Preset::Layered, 6, at).unwrap();
                let lab = meter.mean_lab(&fmel, &fblood, &s.mask, 1);
                // The pattern as re-toning keeps it: the log map (a multiplicative change is a
                // shift there); only texels clamped at FMEL_MAX (moles) move otherwise.
                let ln = |v: &[f64]| v.iter().map(|x| x.ln()).collect::<Vec<f64>>();
                let r = masked_pearson(&ln(&fmel0), &ln(&fmel), &s.mask);
                let r_lin = masked_pearson(&fmel0, &fmel, &s.mask);
                assert!(
                    r >= 0.95 && r_lin >= 0.9,
                    "sample {index} at {at}: pattern r {r} (linear {r_lin}, {} clamped)",
                    rt.clamped_share
                );
                // L* (the tone) anywhere in VI's melanin range; a* and b* too at its middle
                // (the measured ranges are of group means: b* spans 13–15 only).
                let inside = |v: f64, (lo, hi): (f64, f64)| (lo..=hi).contains(&v);
                assert!(
                    inside(lab[0], darkest.l),
                    "sample {index} at {at}: Lab {lab:?}"
                );
                if at == 0.5 {
                    assert!(
                        inside(lab[1], darkest.a) && inside(lab[2], darkest.b),
                        "sample {index}: Lab {lab:?}"
                    );
                }
                assert!(lab.iter().all(|v| v.is_finite()));
            }
        }
    }
}
