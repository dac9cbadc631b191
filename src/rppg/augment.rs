//! Two augmentations of a training chunk. Speed: the chunk replayed faster or slower, frames
//! and label together,
//! so that the heart rates a network sees cover a band evenly whatever the recordings' own
//! rates are. A set made from one resting recording and a few synthetic pulses has most of its
//! chunks at 80–110 BPM and few fast pulses on dark skin; replayed, every chunk can carry any
//! rate of the band, with its own face, light, camera and noise.
//!
//! A DiffNormalized sequence is a sequence of differences: its running sum is the level
//! (about half the log-intensity, over the video's spread). The chunk is read at times
//! `start + n·s` (n = 0..=T) on that level, linearly interpolated, and differenced again, then
//! scaled back to the spread of the frames it read. Consecutive chunks of a video are consecutive
//! pieces of one sequence, so a faster replay (s > 1) reads on into the next chunk.
//!
//! Noise (`with_noise`): sensor noise at a level the set did not draw. A camera's noise is
//! white in each pixel and frame; in DiffNormalized frames, `(x[t+1] − x[t]) / (x[t+1] + x[t])`,
//! it arrives differenced, `n[t+1] − n[t]`. So the chunk gets `σ·(z[t+1] − z[t])/√2` in every
//! pixel and channel (z standard normal, σ in units of the chunk's own spread) and is scaled
//! back to its spread, as the video's normalisation would: the pulse's share of the frames
//! falls as it does in a darker face or a dimmer room. The label is left as it is.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::rppg::data::Chunk;

/// The running sum of a sequence of `t` frames of `per` values each: `t + 1` levels, the first 0.
fn levels(d: &[f32], per: usize) -> Vec<f64> {
    let t = d.len() / per;
    let mut out = vec![0.0f64; (t + 1) * per];
    for k in 0..t {
        for i in 0..per {
            out[(k + 1) * per + i] = out[k * per + i] + d[k * per + i] as f64;
        }
    }
    out
}

fn spread(x: &[f32]) -> f64 {
    let n = x.len().max(1) as f64;
    let m = x.iter().map(|&v| v as f64).sum::<f64>() / n;
    (x.iter().map(|&v| (v as f64 - m).powi(2)).sum::<f64>() / n).sqrt()
}

/// `t` frames of the sequence `d` (`per` values a frame) replayed at speed `s` from frame
/// `start` (needs start + t·s ≤ the sequence's length), at the spread of the frames it reads.
pub fn replay(d: &[f32], per: usize, t: usize, start: f64, s: f64) -> Vec<f32> {
    let len = d.len() / per;
    assert!(
        s > 0.0 && start >= 0.0 && start + t as f64 * s <= len as f64 + 1e-9,
        "replay: {start} + {t}·{s} past {len} frames"
    );
    let lv = levels(d, per);
    let at = |tau: f64, i: usize| {
        let k = (tau.floor() as usize).min(len - 1);
        let f = tau - k as f64;
        lv[k * per + i] * (1.0 - f) + lv[(k + 1) * per + i] * f
    };
    let mut out = Vec::with_capacity(t * per);
    for n in 0..t {
        let (a, b) = (start + n as f64 * s, start + (n + 1) as f64 * s);
        for i in 0..per {
            out.push((at(b, i) - at(a, i)) as f32);
        }
    }
    // The spread of the frames it read, so that a replay at speed 1 is the chunk itself.
    let (a, b) = (
        start.floor() as usize,
        ((start + t as f64 * s).ceil() as usize).clamp(1, len),
    );
    let (want, got) = (spread(&d[a.min(b - 1) * per..b * per]), spread(&out));
    if got > 0.0 && want.is_finite() {
        let k = (want / got) as f32;
        out.iter_mut().for_each(|v| *v *= k);
    }
    out
}

/// Where a chunk's replay reads from: this chunk, or it and the next (or previous) chunk of
/// the same video.
pub struct Neighbours {
    pub prev: Option<usize>,
    pub next: Option<usize>,
}

/// Each chunk's neighbours in its video (`video[i]`: chunk i's video; chunks of a video in
/// order, as `train::load_chunks` gives them).
pub fn neighbours(video: &[usize]) -> Vec<Neighbours> {
    (0..video.len())
        .map(|i| Neighbours {
            prev: (i > 0 && video[i - 1] == video[i]).then(|| i - 1),
            next: (i + 1 < video.len() && video[i + 1] == video[i]).then_some(i + 1),
        })
        .collect()
}

/// Chunk `i` replayed so that its HR `hr_bpm` becomes a rate drawn evenly from `band`
/// (speeds 0.5–2, as far as its video's chunks reach), or None when the draw (`share`) leaves
/// it as it is.
#[allow(clippy::too_many_arguments)]
pub fn draw(
    chunks: &[Chunk],
    around: &Neighbours,
    i: usize,
    hr_bpm: Option<f64>,
    share: f64,
    band: (f64, f64),
    per: usize,
    rng: &mut ChaCha8Rng,
) -> Option<Chunk> {
    let hr = hr_bpm?;
    if share <= 0.0 || hr.is_nan() || hr <= 0.0 || rng.random::<f64>() >= share {
        return None;
    }
    let t = chunks[i].label.len();
    let target = band.0 + (band.1 - band.0) * rng.random::<f64>();
    // The span it reads: this chunk and the next, else the previous and this one.
    let (first, count) = match (around.prev, around.next) {
        (_, Some(_)) => (i, 2),
        (Some(p), None) => (p, 2),
        (None, None) => (i, 1),
    };
    let s = (target / hr).clamp(0.5, count as f64);
    let span = |f: &dyn Fn(&Chunk) -> &[f32]| -> Vec<f32> {
        (first..first + count)
            .flat_map(|k| f(&chunks[k]).iter().copied())
            .collect()
    };
    let (x, y) = (span(&|c| &c.input), span(&|c| &c.label));
    let room = (count * t) as f64 - t as f64 * s;
    let start = rng.random::<f64>() * room.max(0.0);
    Some(Chunk {
        input: replay(&x, per, t, start, s),
        label: replay(&y, 1, t, start, s),
    })
}

/// `input` (frames of `per` values) with differenced white noise of `sigma` × its spread
/// added to every value, then scaled back to its spread (`sigma` 0: the chunk itself).
pub fn with_noise(input: &[f32], per: usize, sigma: f64, rng: &mut ChaCha8Rng) -> Vec<f32> {
    let want = spread(input);
    if sigma <= 0.0 || per == 0 || want.is_nan() || want <= 0.0 {
        return input.to_vec();
    }
    let t = input.len() / per;
    let s = sigma * want / std::f64::consts::SQRT_2;
    // z[0..=t] per value; frame k gets z[k+1] − z[k].
    let mut prev: Vec<f64> = (0..per).map(|_| rng.sample(StandardNormal)).collect();
    let mut out = Vec::with_capacity(input.len());
    for k in 0..t {
        for (i, p) in prev.iter_mut().enumerate() {
            let z: f64 = rng.sample(StandardNormal);
            out.push((input[k * per + i] as f64 + s * (z - *p)) as f32);
            *p = z;
        }
    }
    let got = spread(&out);
    if got > 0.0 {
        let k = (want / got) as f32;
        out.iter_mut().for_each(|v| *v *= k);
    }
    out
}

/// Chunk `c` with noise (`with_noise`) at a level drawn evenly from `level`, or None when the
/// draw (`share`) leaves it as it is.
pub fn draw_noise(
    c: &Chunk,
    share: f64,
    level: (f64, f64),
    per: usize,
    rng: &mut ChaCha8Rng,
) -> Option<Chunk> {
    if share <= 0.0 || rng.random::<f64>() >= share {
        return None;
    }
    let sigma = level.0 + (level.1 - level.0) * rng.random::<f64>();
    Some(Chunk {
        input: with_noise(&c.input, per, sigma, rng),
        label: c.label.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn pulse(hr: f64, frames: usize) -> Vec<f64> {
        (0..=frames)
            .map(|n| {
                let ph = std::f64::consts::TAU * hr / 60.0 * n as f64 / 30.0;
                ph.sin() + 0.3 * (2.0 * ph + 0.5).sin()
            })
            .collect()
    }

    #[test]
    fn a_replay_at_speed_one_is_the_chunk_and_a_faster_one_raises_the_rate() {
        let d = crate::rppg::data::diff_normalize_label(&pulse(60.0, 256));
        let d = &d[..256];
        let same = replay(d, 1, 128, 0.0, 1.0);
        for (a, b) in same.iter().zip(&d[..128]) {
            assert!((a - b).abs() < 1e-4 * spread(d) as f32 + 1e-6, "{a} {b}");
        }
        for s in [0.8, 1.5, 2.0] {
            let r = replay(d, 1, 128, 0.0, s);
            let hr = crate::rppg::spectral::label_hr_bpm(&r, 30.0).unwrap();
            assert!((hr - 60.0 * s).abs() < 3.0, "{s}: {hr}");
            let read = &d[..(128.0 * s).ceil() as usize];
            assert!((spread(&r) - spread(read)).abs() < 1e-3 * spread(read));
        }
        // Several values a frame: each is replayed as its own sequence.
        let two: Vec<f32> = d.iter().flat_map(|&v| [v, -2.0 * v]).collect();
        let r = replay(&two, 2, 64, 10.5, 1.3);
        let alone = replay(d, 1, 64, 10.5, 1.3);
        let k = r
            .iter()
            .step_by(2)
            .zip(&alone)
            .map(|(a, b)| a * b)
            .sum::<f32>()
            / alone.iter().map(|b| b * b).sum::<f32>();
        let top = r.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        for n in 0..64 {
            assert!((r[2 * n] - k * alone[n]).abs() < 1e-4 * top, "{n}");
            assert!((r[2 * n + 1] + 2.0 * r[2 * n]).abs() < 1e-4 * top, "{n}");
        }
    }

    #[test]
    fn a_draw_reads_the_videos_next_chunk_and_lands_in_the_band() {
        let d = crate::rppg::data::diff_normalize_label(&pulse(75.0, 384));
        let chunks: Vec<Chunk> = (0..3)
            .map(|k| Chunk {
                input: d[k * 128..(k + 1) * 128]
                    .iter()
                    .flat_map(|&v| [v, v, v])
                    .collect(),
                label: d[k * 128..(k + 1) * 128].to_vec(),
            })
            .collect();
        let around = neighbours(&[0, 0, 0]);
        assert_eq!((around[0].prev, around[0].next), (None, Some(1)));
        assert_eq!((around[2].prev, around[2].next), (Some(1), None));
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut rates = Vec::new();
        for i in (0..40).map(|k| k % 3) {
            let c = draw(
                &chunks,
                &around[i],
                i,
                Some(75.0),
                1.0,
                (40.0, 150.0),
                3,
                &mut rng,
            )
            .unwrap();
            assert_eq!((c.input.len(), c.label.len()), (384, 128));
            assert!(c.input.iter().chain(&c.label).all(|v| v.is_finite()));
            let hr = crate::rppg::spectral::label_hr_bpm(&c.label, 30.0).unwrap();
            assert!((37.0..=153.0).contains(&hr), "{hr}");
            // The frames move with the label: each frame's three values are the label's.
            for n in 0..128 {
                assert!((c.input[3 * n] - c.label[n]).abs() < 1e-3, "{n}");
            }
            rates.push(hr);
        }
        assert!(
            rates.iter().any(|&r| r < 70.0) && rates.iter().any(|&r| r > 100.0),
            "{rates:?}"
        );
        // No share, or no HR: the chunk as it is.
        assert!(
            draw(
                &chunks,
                &around[0],
                0,
                Some(75.0),
                0.0,
                (40.0, 150.0),
                3,
                &mut rng
            )
            .is_none()
        );
        assert!(
            draw(
                &chunks,
                &around[0],
                0,
                None,
                1.0,
                (40.0, 150.0),
                3,
                &mut rng
            )
            .is_none()
        );
        // A video of one chunk replays only slower.
        let one = neighbours(&[7]);
        let c = draw(
            &chunks[..1],
            &one[0],
            0,
            Some(75.0),
            1.0,
            (140.0, 150.0),
            3,
            &mut rng,
        )
        .unwrap();
        let hr = crate::rppg::spectral::label_hr_bpm(&c.label, 30.0).unwrap();
        assert!((hr - 75.0).abs() < 3.0, "{hr}");
    }

    #[test]
    fn noise_arrives_differenced_keeps_the_spread_and_buries_the_pulse_as_asked() {
        // One "pixel" (3 values a frame) carrying a pulse, 4096 frames.
        let (t, per) = (4096, 3);
        let p = pulse(72.0, t);
        let clean: Vec<f32> = (0..t)
            .flat_map(|k| {
                let d = (p[k + 1] - p[k]) as f32;
                [d, 0.5 * d, 0.25 * d]
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        assert_eq!(with_noise(&clean, per, 0.0, &mut rng), clean);
        let r = |a: &[f32], b: &[f32]| {
            let f = |x: &[f32]| x.iter().map(|&v| v as f64).collect::<Vec<f64>>();
            crate::rppg::post::pearson(&f(a), &f(b))
        };
        for sigma in [0.5, 2.0] {
            let noisy = with_noise(&clean, per, sigma, &mut rng);
            assert!((spread(&noisy) / spread(&clean) - 1.0).abs() < 1e-5);
            // The noise is σ × the spread in power beside the chunk's own: r = 1/√(1 + σ²).
            let want = 1.0 / (1.0 + sigma * sigma).sqrt();
            let got = r(&noisy, &clean);
            assert!(
                (got - want).abs() < 0.03,
                "σ {sigma}: r {got} against {want}"
            );
            // What was added (less the chunk at the scale it was given back, by least squares)
            // is differenced white noise: lag-1 autocorrelation −1/2.
            let dot = |a: &[f32], b: &[f32]| {
                a.iter()
                    .zip(b)
                    .map(|(&x, &y)| x as f64 * y as f64)
                    .sum::<f64>()
            };
            let k = (dot(&noisy, &clean) / dot(&clean, &clean)) as f32;
            let added: Vec<f32> = noisy.iter().zip(&clean).map(|(&n, &c)| n - c * k).collect();
            let first: Vec<f32> = added.iter().step_by(per).copied().collect();
            let lag = r(&first[1..], &first[..first.len() - 1]);
            assert!((lag + 0.5).abs() < 0.05, "lag-1 autocorrelation {lag}");
        }
        // The draw keeps the label and leaves the chunk alone at share 0.
        let c = Chunk {
            input: clean.clone(),
            label: vec![1.0; t],
        };
        assert!(draw_noise(&c, 0.0, (0.0, 2.0), per, &mut rng).is_none());
        let n = draw_noise(&c, 1.0, (1.0, 2.0), per, &mut rng).unwrap();
        assert_eq!(n.label, c.label);
        assert!(r(&n.input, &clean) < 0.75);
    }
}
