//! Diagnostic: each video's PPG through the toolbox's post-processing, power at the true HR
//! and at its 2nd harmonic. Usage: label_harmonics DATASET
use biofacenet::rppg::{data, post};
fn main() {
    let root = std::path::PathBuf::from(std::env::args().nth(1).expect("DATASET"));
    for dir in data::video_dirs(&root).expect("videos") {
        let ppg = data::load_video_ppg(&dir).expect("ppg");
        let lab = data::diff_normalize_label(&ppg);
        let lab: Vec<f64> = lab.iter().map(|&v| v as f64).collect();
        let cum: Vec<f64> = lab
            .iter()
            .scan(0.0, |a, v| {
                *a += v;
                Some(*a)
            })
            .collect();
        let z = post::bandpass(&post::detrend(&cum, post::DETREND_LAMBDA), 30.0).unwrap();
        let (f, p) = post::periodogram(&z, 30.0);
        let hr = post::fft_hr(&z, 30.0);
        let near = |hz: f64| {
            (0..f.len())
                .filter(|&k| (f[k] - hz).abs() < 0.05)
                .map(|k| p[k])
                .fold(0.0, f64::max)
        };
        let h = biofacenet::video::pulse::heart_rate(&cum, 30.0).unwrap_or(f64::NAN);
        let f0 = h / 60.0;
        println!(
            "{} hr_peak {:.1} harmonic_est {:.1} P(f0)/P(2f0) {:.2}",
            dir.display(),
            hr,
            h,
            near(f0) / near(2.0 * f0)
        );
    }
}
