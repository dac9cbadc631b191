//! A trained PhysNet as `pulse --method physnet` reads a video with it: the
//! [`PulseNetwork`](crate::video::pulse::PulseNetwork) that `video::pulse` calls without
//! importing this stage (the CLI hands it in).
//!
//! The video is prepared as for training and evaluation (the first frame's skin mask's box
//! × `box_coef`, area-resized, DiffNormalized, whole chunks), and the network's DiffNormalized
//! pulse is integrated and detrended as rPPG-Toolbox's post-processing does; `pulse` then
//! band-passes and scores it as it does POS, CHROM and GREEN. A video at another frame rate
//! than the network's is read at the network's (`rate`).

use std::path::Path;

use burn::tensor::Device;

use crate::error::{Error, Result};
use crate::rppg::data::{Chunk, mask_box, network_input};
use crate::rppg::net::RppgNet;
use crate::rppg::post::{DETREND_LAMBDA, detrend};
use crate::rppg::rate;
use crate::rppg::train::{RppgConfig, batch};
use crate::video::trace::Frames;

pub struct PhysNetReader {
    model: RppgNet,
    cfg: RppgConfig,
    device: Device,
}

impl PhysNetReader {
    /// A trained run or rPPG-Toolbox PhysNet weights (`.pth`), as `rppg evaluate` opens them.
    pub fn open(source: &Path, backend: crate::backend::Backend) -> Result<Self> {
        let device = backend.device()?;
        let (model, cfg) = crate::rppg::evaluate::open_model(source, &device)?;
        Ok(PhysNetReader { model, cfg, device })
    }

    /// The network the checkpoint holds.
    pub fn kind(&self) -> crate::rppg::net::ModelKind {
        self.model.kind()
    }

    /// The network's output for every whole chunk of `v`, joined (DiffNormalized).
    pub fn predict(&self, v: &Frames) -> Result<Vec<f64>> {
        let (size, chunk) = (self.cfg.data.size, self.cfg.data.chunk);
        let t = v.frames.len();
        if t < chunk {
            return Err(Error::invalid(
                "--video",
                format!("at least one chunk ({chunk} frames) for PhysNet, got {t} frames"),
            ));
        }
        let frames: Vec<u8> = v
            .frames
            .iter()
            .flat_map(|f| f.iter().map(|&x| (x.clamp(0.0, 1.0) * 255.0).round() as u8))
            .collect();
        let b = mask_box(Some(v.mask(0)), v.width, v.height, self.cfg.data.box_coef);
        let x = network_input(&frames, v.width, v.height, b, size);
        let per = chunk * size * size * 3;
        let chunks: Vec<Chunk> = (0..t / chunk)
            .map(|c| Chunk {
                input: x[c * per..(c + 1) * per].to_vec(),
                label: vec![0.0; chunk],
            })
            .collect();
        let mut pred = Vec::with_capacity(chunks.len() * chunk);
        for group in chunks.chunks(self.cfg.train.batch_size.max(1)) {
            let refs: Vec<&Chunk> = group.iter().collect();
            let (input, _) = batch(&refs, &self.cfg.data, &self.device);
            let out = crate::decoder::to_vec(self.model.forward(input));
            if let Some(k) = out.iter().position(|v| !v.is_finite()) {
                return Err(Error::invalid(
                    "--video",
                    format!("frames the network reads as finite (its output {k} is not)"),
                ));
            }
            pred.extend(out.iter().map(|&v| v as f64));
        }
        Ok(pred)
    }
}

impl crate::video::pulse::PulseNetwork for PhysNetReader {
    fn name(&self) -> String {
        self.model.kind().name().into()
    }

    /// The pulse at the video's frames. A video filmed at another rate than the network reads
    /// (`[data] fps`, beyond 1 %) is resampled to it first (`rate::taps`), and the pulse
    /// sampled back at the video's frame times.
    fn trace(&self, video: &Frames, fps: f64) -> Result<Vec<f64>> {
        let want = self.cfg.data.fps;
        let integrated = |v: &Frames| -> Result<Vec<f64>> {
            let pulse: Vec<f64> = self
                .predict(v)?
                .iter()
                .scan(0.0, |acc, v| {
                    *acc += v;
                    Some(*acc)
                })
                .collect();
            Ok(detrend(&pulse, DETREND_LAMBDA))
        };
        if rate::same(fps, want) {
            return integrated(video);
        }
        let n = video.frames.len();
        let frames = rate::taps(n, fps, want)
            .iter()
            .map(|t| {
                let mut f = vec![0.0f32; video.frames[0].len()];
                for &(i, w) in t {
                    f.iter_mut()
                        .zip(&video.frames[i])
                        .for_each(|(a, &v)| *a += w as f32 * v);
                }
                f
            })
            .collect();
        let at_rate = Frames {
            width: video.width,
            height: video.height,
            frames,
            masks: vec![video.mask(0).to_vec()],
            mask_origin: video.mask_origin.clone(),
        };
        let pulse = integrated(&at_rate)?;
        Ok(rate::resample_f64(
            &pulse,
            1,
            &rate::taps(pulse.len(), want, fps),
        ))
    }
}
