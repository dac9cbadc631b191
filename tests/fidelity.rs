//! The `layered` preset against measured skin (issue 16's "done means"), on a small sample of
//! `simulate`'s albedos per type (D65, PCA-mean camera; `bench --only fidelity` is the full
//! report): every group's mean CIELAB in its measured range, the L*–b* locus bending back, the
//! pulse signature near de Haan & van Leest's, green AC/DC in 0.1–0.5 % and falling with melanin.

use biofacenet::bench::fidelity::{self, MEASURED};
use biofacenet::physics::skin::Preset;

#[test]
fn layered_types_look_like_measured_skin_and_pulse_like_it() {
    let rows = fidelity::preset_rows(Preset::Layered, 2, 48).unwrap();
    for g in fidelity::groups(&rows) {
        let m = MEASURED.iter().find(|m| m.name == g.group).unwrap();
        assert!(
            g.within.iter().all(|&w| w),
            "{}: L*a*b* {:?} outside L* {:?} a* {:?} b* {:?}",
            g.group,
            g.lab,
            m.l,
            m.a,
            m.b
        );
    }
    assert!(fidelity::bends_back(&rows, Preset::Layered));
    for (i, r) in rows.iter().enumerate() {
        let limit = if i < 4 { 10.0 } else { 20.0 };
        assert!(
            r.angle_camera_deg < limit,
            "type {}: signature {:?} is {:.1}° from PBV",
            r.skin_type,
            r.signature_camera,
            r.angle_camera_deg
        );
        assert!(
            (0.1..=0.5).contains(&r.acdc_camera_pct[1]),
            "type {}: green AC/DC {:.3} %",
            r.skin_type,
            r.acdc_camera_pct[1]
        );
        if i > 0 {
            for c in 0..3 {
                assert!(
                    r.acdc_camera_pct[c] < rows[i - 1].acdc_camera_pct[c],
                    "channel {c}: AC/DC rises from type {} to {}",
                    rows[i - 1].skin_type,
                    r.skin_type
                );
            }
        }
    }
}

#[test]
fn the_paper_preset_is_the_one_that_misses() {
    // The measurement can fail: the paper's two-layer model is far from measured skin.
    let rows = fidelity::preset_rows(Preset::Paper, 1, 32).unwrap();
    assert!(
        fidelity::groups(&rows)
            .iter()
            .any(|g| !g.within.iter().all(|&w| w))
    );
}
