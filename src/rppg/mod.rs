//! Networks that read pulses from face videos (issue 32, in progress), in rPPG-Toolbox's split:
//! `load` (video folders: ours, UBFC-rPPG's, PURE's), `rate` (a video's frame rate, and resampling to the network's), `data` (videos → face crops → DiffNormalized chunks, cached), `model` (PhysNet as the toolbox
//! builds it), `prn` (the seed's residual 3D CNN), `net` (either, as one type), `loss` (negative Pearson), `spectral` (the share of power at the HR), `augment` (chunks replayed at other speeds, or noisier), `objective` (the training loss's terms and the validation pass), `config` (the TOML's tables), `train` (Adam, checkpoints, resume), `post` (the
//! toolbox's post-processing and metrics), `evaluate` (per video and per skin group) and `read`
//! (a trained PhysNet as `pulse --method physnet` calls it).
//!
//! May import: everything up to `dataset`. Nothing in `bench`.

pub mod augment;
pub mod config;
pub mod data;
pub mod evaluate;
pub mod load;
pub mod loss;
pub mod model;
pub mod net;
pub mod objective;
pub mod post;
pub mod prn;
pub mod rate;
pub mod read;
pub mod spectral;
pub mod train;
pub mod weights;
