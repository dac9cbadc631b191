//! A trained run's output on one video, post-processed as `rppg evaluate` does it (integrated,
//! detrended λ 100, band-passed 0.6–3.3 Hz), and the periodogram's local peaks in the band with
//! their power over the highest: what the harmonic rule chooses among.
//! Usage: cargo run --release --example hr_peaks -- RUN CACHE VIDEO_DIR [PAD]
use biofacenet::rppg::{data::cached_chunks, evaluate::open_model, objective::batch, post};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let pad: usize = a.get(4).map_or(1, |s| s.parse().unwrap());
    let device = biofacenet::backend::Backend::default().device().unwrap();
    let (model, cfg) = open_model(a[1].as_ref(), &device).unwrap();
    let (chunks, _) = cached_chunks(a[3].as_ref(), a[2].as_ref(), &cfg.data).unwrap();
    let mut pred = Vec::new();
    for b in chunks.chunks(cfg.train.batch_size) {
        let refs: Vec<_> = b.iter().collect();
        let (x, _) = batch(&refs, &cfg.data, &device);
        pred.extend(
            biofacenet::decoder::to_vec(model.forward(x))
                .iter()
                .map(|&v| v as f64),
        );
    }
    let p = post::processed(&pred, cfg.data.fps, true).unwrap();
    let (f, pw) = post::periodogram_padded(&p, cfg.data.fps, pad);
    let inside = |k: usize| f[k] >= post::BAND_HZ.0 && f[k] <= post::BAND_HZ.1;
    let top = (1..f.len() - 1)
        .filter(|&k| inside(k))
        .fold(0.0f64, |m, k| m.max(pw[k]));
    let mut peaks: Vec<(f64, f64)> = (1..f.len() - 1)
        .filter(|&k| inside(k) && pw[k] >= pw[k - 1] && pw[k] >= pw[k + 1])
        .map(|k| (60.0 * f[k], pw[k] / top))
        .filter(|&(_, r)| r >= 0.05)
        .collect();
    peaks.sort_by(|a, b| b.1.total_cmp(&a.1));
    for (hr, r) in peaks.iter().take(8) {
        println!("{hr:8.2} BPM  {r:.3}");
    }
}
