//! Re-toning measured: simulated faces of type I (mesh layout, 128 px, the `layered` preset)
//! moved to every type I–VI at the low end, middle and top of its melanin range; per target,
//! the mean CIELAB of the re-toned albedos (D65, the PCA-mean camera, as `bench --only
//! fidelity`), the measured group's ranges, and the melanin pattern's correlation with the
//! original's (log and linear; the worst face), the pattern exponent g and the clamped share.
//!
//! `cargo run --release --example retone_check [FACES]` (default 12 faces, seed 2026).

use biofacenet::dataset::balance::LabMeter;
use biofacenet::physics::skin::Preset;
use biofacenet::simulate::{FITZPATRICK_NAMES, Layout, MEASURED, Simulator};
use biofacenet::video::synthesize::retone::{masked_pearson, retone};

fn main() -> biofacenet::Result<()> {
    let faces: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(12);
    let scene = biofacenet::scene::Scene {
        spectral: biofacenet::scene::Spectral {
            preset: Preset::Layered,
            ..Default::default()
        },
        ..Default::default()
    };
    let sim = Simulator::new(128, &scene)?.with_layout(Layout::Mesh)?;
    let meter = LabMeter::new(Preset::Layered)?;
    let samples: Vec<_> = (0..faces)
        .map(|i| sim.sample(2026, 6 * i)) // indices 0, 6, 12, …: type I
        .collect::<biofacenet::Result<_>>()?;
    println!(
        "| target | at | mean L* a* b* | measured L* / a* / b* | worst log r | worst linear r | least g | most clamped |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for ty in 1..=6u8 {
        let g = MEASURED
            .iter()
            .find(|g| g.types.contains(&ty))
            .expect("every type has a measured group");
        for at in [0.0, 0.5, 1.0] {
            let (mut lab, mut worst_log, mut worst_lin, mut least_g, mut clamped) =
                ([0.0; 3], 1.0f64, 1.0f64, 1.0f64, 0.0f64);
            for s in &samples {
                let f0: Vec<f64> = s.fmel.iter().map(|&v| v as f64).collect();
                let b: Vec<f64> = s.fblood.iter().map(|&v| v as f64).collect();
                let mut f = f0.clone();
                let r = retone(&mut f, &s.mask, Preset::Layered, ty, at)?;
                let l = meter.mean_lab(&f, &b, &s.mask, 1);
                for c in 0..3 {
                    lab[c] += l[c] / samples.len() as f64;
                }
                let ln = |v: &[f64]| v.iter().map(|x| x.ln()).collect::<Vec<f64>>();
                worst_log = worst_log.min(masked_pearson(&ln(&f0), &ln(&f), &s.mask));
                worst_lin = worst_lin.min(masked_pearson(&f0, &f, &s.mask));
                least_g = least_g.min(r.exponent);
                clamped = clamped.max(r.clamped_share);
            }
            println!(
                "| {} | {at} | {:.1} {:.1} {:.1} | {:.0}–{:.0} / {:.0}–{:.0} / {:.0}–{:.0} | {worst_log:.3} | {worst_lin:.3} | {least_g:.2} | {:.2} % |",
                FITZPATRICK_NAMES[ty as usize - 1],
                lab[0],
                lab[1],
                lab[2],
                g.l.0,
                g.l.1,
                g.a.0,
                g.a.1,
                g.b.0,
                g.b.1,
                100.0 * clamped
            );
        }
    }
    Ok(())
}
