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

#[test]
fn frames_show_the_skin_tone_against_a_grey_card() {
    // Issue 33: rendered, exposed, 8-bit frames in front of an 18 % grey card. The skin's
    // CIELAB against the card lies in every group's measured range, and metered on the whole
    // frame a darker type renders darker, where metered on the skin every type comes out alike.
    use biofacenet::bench::tone;
    let rows = tone::frame_rows(Preset::Layered, 6, 64).unwrap();
    for g in tone::frame_groups(&rows) {
        let m = MEASURED.iter().find(|m| m.name == g.group).unwrap();
        assert!(
            g.within.iter().all(|&w| w),
            "{}: L*a*b* {:?} against the card, outside L* {:?} a* {:?} b* {:?}",
            g.group,
            g.lab_vs_grey,
            m.l,
            m.a,
            m.b
        );
    }
    let (first, last) = (&rows[0], &rows[5]);
    let spread = |f: fn(&tone::FrameTone) -> f64| f(first) - f(last);
    assert!(spread(|r| r.l_skin_meter).abs() < 1.0, "{rows:?}");
    assert!(spread(|r| r.l_frame_meter) > 4.0, "{rows:?}");
    assert!(
        spread(|r| r.l_frame_meter_half) > spread(|r| r.l_frame_meter) + 5.0,
        "{rows:?}"
    );
    for w in rows.windows(2) {
        assert!(w[1].l_frame_meter < w[0].l_frame_meter, "{rows:?}");
    }
}
