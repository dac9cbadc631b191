//! PPG waveforms: CSV recordings at any rate, band-limited resampling to the video rate, and a
//! seeded synthetic generator (heart rate, variability, dicrotic notch, respiration).

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};

/// A uniformly sampled signal starting at t = 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Signal {
    pub rate_hz: f64,
    pub samples: Vec<f64>,
}

impl Signal {
    pub fn duration_s(&self) -> f64 {
        self.samples.len() as f64 / self.rate_hz
    }
}

/// Read a PPG CSV: a header with `time_s` and `ppg` columns (others ignored), or a single
/// numeric column sampled at `rate_hz`. `time_s` must start near 0 and be uniform to 1 %.
pub fn load_csv(path: &Path, rate_hz: Option<f64>) -> Result<Signal> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let data_err = |line: usize, expected: String| Error::Data {
        file: path.display().to_string(),
        line,
        expected,
    };
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(bytes.as_slice());
    let mut records = Vec::new();
    for rec in reader.records() {
        let rec = rec.map_err(|e| {
            let line = e.position().map(|p| p.line() as usize).unwrap_or(0);
            data_err(line, format!("UTF-8 CSV ({e})"))
        })?;
        let line = rec.position().map(|p| p.line() as usize).unwrap_or(0);
        if rec.iter().all(str::is_empty) {
            continue;
        }
        records.push((line, rec));
    }
    let Some((first_no, first)) = records.first().cloned() else {
        return Err(data_err(1, "a PPG CSV with at least one row".into()));
    };
    let header: Vec<String> = first.iter().map(|c| c.to_lowercase()).collect();
    let is_header = header.iter().any(|c| c.parse::<f64>().is_err());
    let (time_col, ppg_col, rows): (Option<usize>, usize, &[(usize, csv::StringRecord)]) =
        if is_header {
            let ppg = header.iter().position(|c| c == "ppg");
            let time = header.iter().position(|c| c == "time_s");
            match (ppg, time, header.len()) {
                (Some(p), t, _) => (t, p, &records[1..]),
                (None, None, 1) => (None, 0, &records[1..]),
                _ => {
                    return Err(data_err(
                        first_no,
                        format!(
                            "a header with columns `time_s,ppg` (or one column with --ppg-rate), got `{}`",
                            header.join(",")
                        ),
                    ));
                }
            }
        } else {
            (None, 0, &records[..])
        };
    if time_col.is_none() && rate_hz.is_none() {
        return Err(data_err(
            first_no,
            "a `time_s` column, or --ppg-rate HZ for a single-column file".into(),
        ));
    }
    let mut times = Vec::new();
    let mut values = Vec::with_capacity(rows.len());
    for (no, rec) in rows {
        let no = *no;
        let cell = |c: usize, what: &str| -> Result<f64> {
            let s = rec
                .get(c)
                .ok_or_else(|| data_err(no, format!("a `{what}` value in column {}", c + 1)))?;
            let v: f64 = s
                .parse()
                .map_err(|_| data_err(no, format!("a number for `{what}`, got `{s}`")))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(data_err(no, format!("a finite `{what}`, got `{s}`")))
            }
        };
        values.push(cell(ppg_col, "ppg")?);
        if let Some(t) = time_col {
            times.push((no, cell(t, "time_s")?));
        }
    }
    if values.len() < 2 {
        return Err(data_err(first_no, "at least 2 PPG samples".into()));
    }
    let rate = match (rate_hz, times.is_empty()) {
        (Some(r), true) => {
            if !(r.is_finite() && r > 0.0) {
                return Err(Error::invalid(
                    "--ppg-rate",
                    format!("a positive rate in Hz, got {r}"),
                ));
            }
            r
        }
        (_, false) => rate_from_times(path, &times, rate_hz)?,
        (None, true) => unreachable!("checked above"),
    };
    Ok(Signal {
        rate_hz: rate,
        samples: values,
    })
}

/// The sample rate of a `time_s` column (line, value): it must start within one period of 0,
/// increase and be uniform to 1 %; a `--ppg-rate` given too must agree with it.
fn rate_from_times(path: &Path, times: &[(usize, f64)], rate_hz: Option<f64>) -> Result<f64> {
    let data_err = |line: usize, expected: String| Error::Data {
        file: path.display().to_string(),
        line,
        expected,
    };
    let (t0, t1) = (times[0].1, times[times.len() - 1].1);
    let dt = (t1 - t0) / (times.len() - 1) as f64;
    if t0.abs() > dt {
        return Err(data_err(
            times[0].0,
            format!("`time_s` starting at 0 (one sample period {dt:.4} s), got {t0}"),
        ));
    }
    if let Some(w) = times.windows(2).find(|w| w[1].1 <= w[0].1) {
        return Err(data_err(
            w[1].0,
            format!("increasing `time_s`, got {} after {}", w[1].1, w[0].1),
        ));
    }
    for w in times.windows(2) {
        let step = w[1].1 - w[0].1;
        if (step - dt).abs() > 0.01 * dt {
            return Err(data_err(
                w[1].0,
                format!("uniform `time_s` steps of {dt:.6} s (±1 %), got {step:.6} s"),
            ));
        }
    }
    if let Some(r) = rate_hz
        && (r - 1.0 / dt).abs() > 0.01 / dt
    {
        return Err(Error::invalid(
            "--ppg-rate",
            format!(
                "the rate of `time_s` ({:.4} Hz) or no --ppg-rate, got {r}",
                1.0 / dt
            ),
        ));
    }
    Ok(1.0 / dt)
}

/// Band-limited resampling to `rate_hz`, `count` samples from t = 0: a Blackman-windowed sinc
/// low-passed at 0.45 · min(rates), weights renormalised at the edges. The input must cover
/// the output span.
pub fn resample(signal: &Signal, rate_hz: f64, count: usize) -> Result<Vec<f64>> {
    let need = (count.max(1) - 1) as f64 / rate_hz;
    let have = (signal.samples.len() - 1) as f64 / signal.rate_hz;
    if need > have + 1e-9 {
        return Err(Error::invalid(
            "ppg",
            format!("a PPG at least {need:.2} s long for this video, got {have:.2} s"),
        ));
    }
    let cutoff = 0.45 * rate_hz.min(signal.rate_hz); // Hz
    let zero_crossings = 16.0;
    let half_width = zero_crossings / (2.0 * cutoff); // s
    let fs = signal.rate_hz;
    let n = signal.samples.len() as isize;
    Ok((0..count)
        .map(|k| {
            let t = k as f64 / rate_hz;
            let lo = (((t - half_width) * fs).ceil() as isize).max(0);
            let hi = (((t + half_width) * fs).floor() as isize).min(n - 1);
            let (mut acc, mut wsum) = (0.0, 0.0);
            for i in lo..=hi {
                let dt = t - i as f64 / fs;
                let x = 2.0 * cutoff * dt;
                let sinc = if x.abs() < 1e-12 {
                    1.0
                } else {
                    (std::f64::consts::PI * x).sin() / (std::f64::consts::PI * x)
                };
                let u = dt / half_width; // in [-1, 1]
                let win = 0.42
                    + 0.5 * (std::f64::consts::PI * u).cos()
                    + 0.08 * (2.0 * std::f64::consts::PI * u).cos();
                let w = sinc * win;
                acc += w * signal.samples[i as usize];
                wsum += w;
            }
            acc / wsum
        })
        .collect())
}

/// A seeded synthetic PPG: beats at a heart rate with Gaussian beat-to-beat variability and
/// respiratory sinus arrhythmia, each beat a systolic and a diastolic Gaussian (the dicrotic
/// notch between them), amplitude and baseline modulated by respiration. Strictly positive
/// (baseline 1).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Synthetic {
    pub hr_bpm: f64,
    /// Beat-to-beat RR standard deviation, as a fraction of the mean RR.
    pub hrv: f64,
    /// Diastolic-to-systolic peak ratio (0: no dicrotic wave).
    pub notch: f64,
    /// Breathing rate, breaths per minute (0: none).
    pub resp_bpm: f64,
    /// Respiratory amplitude and baseline modulation depth.
    pub resp_depth: f64,
    pub seed: u64,
}

impl Synthetic {
    /// Parse `synthetic:hr=72,hrv=0.03,notch=0.4,resp=15,resp_depth=0.1,seed=1` (all optional).
    pub fn parse(spec: &str) -> Result<Self> {
        let rest = spec.strip_prefix("synthetic").ok_or_else(|| {
            Error::invalid(
                "--ppg",
                format!("a CSV file or synthetic:hr=BPM,..., got `{spec}`"),
            )
        })?;
        let mut s = Synthetic {
            hr_bpm: 72.0,
            hrv: 0.03,
            notch: 0.4,
            resp_bpm: 15.0,
            resp_depth: 0.1,
            seed: 0,
        };
        let rest = rest.strip_prefix(':').unwrap_or(rest);
        for kv in rest.split(',').filter(|p| !p.trim().is_empty()) {
            let (k, v) = kv.split_once('=').ok_or_else(|| {
                Error::invalid(
                    "--ppg",
                    format!("key=value pairs after `synthetic:`, got `{kv}`"),
                )
            })?;
            let v: f64 = v.trim().parse().map_err(|_| {
                Error::invalid(
                    format!("--ppg {}", k.trim()),
                    format!("a number, got `{v}`"),
                )
            })?;
            match k.trim() {
                "hr" => s.hr_bpm = v,
                "hrv" => s.hrv = v,
                "notch" => s.notch = v,
                "resp" => s.resp_bpm = v,
                "resp_depth" => s.resp_depth = v,
                "seed" => s.seed = v as u64,
                other => {
                    return Err(Error::invalid(
                        format!("--ppg {other}"),
                        "one of hr, hrv, notch, resp, resp_depth, seed",
                    ));
                }
            }
        }
        let checks = [
            ("hr", s.hr_bpm, 30.0, 240.0),
            ("hrv", s.hrv, 0.0, 0.3),
            ("notch", s.notch, 0.0, 1.0),
            ("resp", s.resp_bpm, 0.0, 40.0),
            ("resp_depth", s.resp_depth, 0.0, 0.5),
        ];
        for (k, v, lo, hi) in checks {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(Error::invalid(
                    format!("--ppg {k}"),
                    format!("a value in [{lo}, {hi}], got {v}"),
                ));
            }
        }
        Ok(s)
    }

    /// The waveform at `count` samples of `rate_hz` from t = 0.
    pub fn generate(&self, rate_hz: f64, count: usize) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let duration = count as f64 / rate_hz + 2.0;
        let rr_mean = 60.0 / self.hr_bpm;
        let resp_hz = self.resp_bpm / 60.0;
        // Beat onsets, starting half a beat before t = 0.
        let mut onsets = vec![-rng.random_range(0.0..rr_mean)];
        while *onsets.last().unwrap_or(&0.0) < duration {
            let t = onsets[onsets.len() - 1];
            let rsa = 0.5 * self.resp_depth * (std::f64::consts::TAU * resp_hz * t).sin();
            let z = crate::simulate::normal(&mut rng);
            let rr = (rr_mean * (1.0 + self.hrv * z - rsa)).max(0.25 * rr_mean);
            onsets.push(t + rr);
        }
        let mut beat = 0;
        (0..count)
            .map(|k| {
                let t = k as f64 / rate_hz;
                while beat + 1 < onsets.len() && onsets[beat + 1] <= t {
                    beat += 1;
                }
                let rr = onsets[beat + 1] - onsets[beat];
                // Each beat's shape also reaches into the next one (diastolic run-off).
                let wave = |phase: f64| {
                    let g = |mu: f64, s: f64| (-(phase - mu).powi(2) / (2.0 * s * s)).exp();
                    g(0.18, 0.07) + self.notch * g(0.48, 0.10)
                };
                let phase = (t - onsets[beat]) / rr;
                let prev = if beat > 0 {
                    wave(1.0 + (t - onsets[beat]) / (onsets[beat] - onsets[beat - 1]))
                } else {
                    0.0
                };
                let resp = (std::f64::consts::TAU * resp_hz * t).sin();
                1.0 + 0.1 * self.resp_depth * resp
                    + 0.3 * (1.0 + self.resp_depth * resp) * (wave(phase) + prev)
            })
            .collect()
    }
}

/// A PPG source named on the command line: a CSV path or `synthetic:...`.
#[derive(Debug, Clone)]
pub enum PpgSource {
    Csv {
        path: std::path::PathBuf,
        rate_hz: Option<f64>,
    },
    Synthetic(Synthetic),
}

impl PpgSource {
    pub fn parse(spec: &str, rate_hz: Option<f64>) -> Result<Self> {
        if spec.starts_with("synthetic") {
            Ok(Self::Synthetic(Synthetic::parse(spec)?))
        } else {
            Ok(Self::Csv {
                path: spec.into(),
                rate_hz,
            })
        }
    }

    /// `count` samples at `rate_hz` from t = 0.
    pub fn at_rate(&self, rate_hz: f64, count: usize) -> Result<Vec<f64>> {
        match self {
            Self::Synthetic(s) => Ok(s.generate(rate_hz, count)),
            Self::Csv { path, rate_hz: r } => resample(&load_csv(path, *r)?, rate_hz, count)
                .map_err(|e| match e {
                    Error::Invalid { expected, .. } => Error::input(path, expected),
                    other => other,
                }),
        }
    }

    pub fn describe(&self) -> serde_json::Value {
        match self {
            Self::Synthetic(s) => serde_json::json!({ "synthetic": s }),
            Self::Csv { path, rate_hz } => {
                serde_json::json!({ "csv": path.display().to_string(), "rate_hz": rate_hz })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resampling_a_sine_is_exact_to_1e3() {
        let fs = 116.9878;
        let f = 1.3;
        let x: Vec<f64> = (0..(fs * 20.0) as usize)
            .map(|i| (std::f64::consts::TAU * f * i as f64 / fs).sin() + 2.0)
            .collect();
        let y = resample(
            &Signal {
                rate_hz: fs,
                samples: x,
            },
            30.0,
            500,
        )
        .unwrap();
        let err = y
            .iter()
            .enumerate()
            .skip(30)
            .take(440)
            .map(|(k, v)| (v - (std::f64::consts::TAU * f * k as f64 / 30.0).sin() - 2.0).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-3, "{err}");
    }

    #[test]
    fn resampling_needs_the_whole_span() {
        let s = Signal {
            rate_hz: 100.0,
            samples: vec![1.0; 100],
        };
        assert!(resample(&s, 30.0, 60).is_err());
        assert!(resample(&s, 30.0, 30).is_ok());
    }

    #[test]
    fn synthetic_ppg_is_positive_deterministic_and_at_its_rate() {
        let s = Synthetic::parse("synthetic:hr=90,seed=3").unwrap();
        let a = s.generate(30.0, 1800);
        assert_eq!(a, s.generate(30.0, 1800));
        assert!(a.iter().all(|v| *v > 0.5 && v.is_finite()));
        // Count systolic peaks: local maxima above the midpoint.
        let (lo, hi) = a
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), v| (l.min(*v), h.max(*v)));
        let mid = 0.5 * (lo + hi);
        let peaks = (1..a.len() - 1)
            .filter(|&i| a[i] > mid && a[i] >= a[i - 1] && a[i] > a[i + 1])
            .count();
        assert!(
            (85..=95).contains(&peaks),
            "{peaks} beats in 60 s at 90 BPM"
        );
        assert!(Synthetic::parse("synthetic:hr=10").is_err());
        assert!(Synthetic::parse("synthetic:bpm=60").is_err());
    }
}
