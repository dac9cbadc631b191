//! `biofacenet dataset` and `biofacenet rppg`: their arguments and what each calls.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};

use super::{is_tty, print_json, to_json};
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::video::synthesize::plan::parse_shard;

#[derive(Args, Debug)]
#[command(
    after_help = "Examples:\n  biofacenet dataset --config configs/dataset.toml --out datasets/seed480\n  biofacenet dataset --config configs/dataset.toml --out datasets/seed480 --shard 0/4   # one of 4 workers"
)]
pub struct DatasetArgs {
    /// The dataset's config (configs/dataset.toml: identities, skin types, PPG, scene draws, layouts).
    #[arg(long)]
    pub config: PathBuf,
    /// Output folder (dataset.csv, dataset.json, ubfc/subjectN/, videos/subjectN/).
    #[arg(long)]
    pub out: PathBuf,
    /// Make only the videos with index % N == I (`I/N`); shards into one folder make one dataset.
    #[arg(long, default_value = "0/1")]
    pub shard: String,
    /// A trained run, to decompose `identities.photos`.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Remake this shard's videos (and accept a folder another config made).
    #[arg(long)]
    pub force: bool,
}

#[derive(Subcommand, Debug)]
pub enum RppgCmd {
    /// Train PhysNet on videos (a dataset's `train` split validates on its `val` split).
    #[command(
        after_help = "Example:\n  biofacenet rppg train --data datasets/train60 --out runs/rppg"
    )]
    Train {
        /// Dataset or video folders.
        #[arg(long, num_args = 1.., required = true)]
        data: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        /// The run's TOML (default: the embedded configs/rppg.toml).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Where preprocessed chunks are cached (default: OUT/../rppg_cache).
        #[arg(long)]
        cache: Option<PathBuf>,
        /// Continue from the last checkpoint.
        #[arg(long, conflicts_with = "force")]
        resume: bool,
        #[arg(long)]
        force: bool,
    },
    /// Run PhysNet on clips: a float32 .npy [B, 3, T, H, W] in, [B, T] out.
    #[command(
        after_help = "Example:\n  biofacenet rppg predict --checkpoint PURE_PhysNet_DiffNormalized.pth --input clip.npy --out pred.npy"
    )]
    Predict {
        /// A trained run, or rPPG-Toolbox's PhysNet weights (.pth, which you bring).
        #[arg(long)]
        checkpoint: PathBuf,
        #[arg(long)]
        input: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
    /// Score a trained run on videos it never saw: HR per video, metrics overall and per skin group.
    #[command(
        after_help = "Example:\n  biofacenet rppg evaluate --checkpoint runs/rppg --data datasets/train60"
    )]
    Evaluate {
        /// A trained run, or rPPG-Toolbox's PhysNet weights (.pth, which you bring).
        #[arg(long)]
        checkpoint: PathBuf,
        #[arg(long, num_args = 1.., required = true)]
        data: Vec<PathBuf>,
        /// Which split of a dataset.
        #[arg(long, value_enum, default_value_t = super::Split::Test)]
        split: super::Split,
        #[arg(long)]
        cache: Option<PathBuf>,
        /// Also score POS and CHROM on the same videos through the same post-processing.
        #[arg(long)]
        baselines: bool,
        /// How each HR (the label's too) is read off the periodogram: `peak`, the toolbox's
        /// highest bin, or `harmonic`, the peak with the most power at itself plus its 2nd
        /// harmonic (`pulse`'s rule), so a slow pulse whose 2nd harmonic the detrend lifts above
        /// its fundamental is read at its rate.
        #[arg(long, value_enum, default_value_t = crate::video::pulse::HrEstimator::Peak)]
        hr: crate::video::pulse::HrEstimator,
        /// Read each HR on periodogram bins this many times finer than the toolbox's (the
        /// signal zero-padded to N × the next power of 2; 1, the default, is the toolbox's
        /// nfft): a power of 2 from 1 to 64.
        #[arg(long, default_value_t = 1, value_parser = parse_pad)]
        hr_pad: usize,
    },
}

fn parse_pad(s: &str) -> std::result::Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if n.is_power_of_two() && n <= 64 => Ok(n),
        _ => Err(format!("expected a power of 2 from 1 to 64, got `{s}`")),
    }
}

pub(super) fn dataset(a: DatasetArgs, backend: Backend) -> Result<()> {
    let opts = crate::dataset::Options {
        config: a.config,
        out: a.out,
        shard: parse_shard(&a.shard)?,
        force: a.force,
        checkpoint: a.checkpoint,
        backend,
        progress: is_tty(),
    };
    print_json(&to_json(&crate::dataset::run(&opts)?)?)
}

fn default_cache(out: &Path) -> PathBuf {
    out.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .join("rppg_cache")
}

pub(super) fn rppg(what: RppgCmd, backend: Backend) -> Result<()> {
    use crate::rppg::train::{DEFAULT_CONFIG, RppgConfig, TrainOptions};
    match what {
        RppgCmd::Train {
            data,
            out,
            config,
            cache,
            resume,
            force,
        } => {
            let saved = out.join("config.toml");
            let config = match (&config, resume && saved.is_file()) {
                (_, true) => RppgConfig::from_toml(
                    &std::fs::read_to_string(&saved).map_err(|e| Error::io(&saved, e))?,
                    &saved,
                )?,
                (Some(p), false) => RppgConfig::from_toml(
                    &std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?,
                    p,
                )?,
                (None, false) => {
                    RppgConfig::from_toml(DEFAULT_CONFIG, Path::new("configs/rppg.toml"))?
                }
            };
            let opts = TrainOptions {
                cache: cache.unwrap_or_else(|| default_cache(&out)),
                data,
                out,
                config,
                resume,
                force,
                progress: is_tty(),
                backend,
            };
            print_json(&crate::rppg::train::train(&opts)?)
        }
        RppgCmd::Predict {
            checkpoint,
            input,
            out,
        } => predict(&checkpoint, &input, &out, backend),
        RppgCmd::Evaluate {
            checkpoint,
            data,
            split,
            cache,
            baselines,
            hr,
            hr_pad,
        } => {
            let cache = cache.unwrap_or_else(|| default_cache(&checkpoint));
            let r = crate::rppg::evaluate::evaluate(
                &checkpoint,
                &data,
                split.name(),
                &cache,
                baselines,
                crate::rppg::post::HrRead {
                    estimator: hr,
                    pad: hr_pad,
                },
                backend,
            )?;
            eprint!("{}", crate::rppg::evaluate::markdown(&r));
            print_json(&to_json(&r)?)
        }
    }
}

/// `rppg predict`: a model's output on the clips of an .npy, written atomically as .npy.
fn predict(checkpoint: &Path, input: &Path, out: &Path, backend: Backend) -> Result<()> {
    use ndarray_npy::{ReadNpyExt, WriteNpyExt};
    let f = std::fs::File::open(input).map_err(|e| Error::io(input, e))?;
    let a = ndarray::Array5::<f32>::read_npy(f)
        .map_err(|e| Error::input(input, format!("a float32 .npy [B, 3, T, H, W] ({e})")))?;
    let dims: [usize; 5] = a
        .shape()
        .try_into()
        .map_err(|_| Error::input(input, "5 dimensions"))?;
    if a.iter().any(|v| !v.is_finite()) {
        return Err(Error::input(
            input,
            "finite values (the clip holds NaN or infinity)",
        ));
    }
    let device = backend.device()?;
    let (model, _) = crate::rppg::evaluate::open_model(checkpoint, &device)?;
    model
        .kind()
        .check_input(dims)
        .map_err(|e| Error::input(input, e.to_string()))?;
    let x = burn::tensor::Tensor::<5>::from_data(
        burn::tensor::TensorData::new(a.iter().copied().collect::<Vec<f32>>(), dims),
        &device,
    );
    let y = crate::decoder::to_vec(model.forward(x));
    let arr = ndarray::Array2::from_shape_vec((dims[0], dims[2]), y)
        .map_err(|e| Error::Internal(e.to_string()))?;
    let mut bytes = Vec::new();
    arr.write_npy(&mut bytes)
        .map_err(|e| Error::Internal(e.to_string()))?;
    crate::io::write_atomic(out, &bytes)?;
    print_json(&serde_json::json!({ "out": out, "clips": dims[0], "frames": dims[2] }))
}

#[cfg(test)]
mod tests {
    #[test]
    fn hr_pad_takes_powers_of_two_up_to_64() {
        for (s, n) in [("1", 1), ("8", 8), ("64", 64)] {
            assert_eq!(super::parse_pad(s), Ok(n));
        }
        for bad in ["0", "3", "128", "-2", "x", ""] {
            let e = super::parse_pad(bad).unwrap_err();
            assert!(e.contains("power of 2") && e.contains(bad), "{bad}: {e}");
        }
    }
}
