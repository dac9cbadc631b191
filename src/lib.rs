//! biofacenet: biophysical face appearance (BioFaceNet decomposition, PPG-driven synthesis).

pub mod error;
pub mod physics;
pub mod spectra;

pub use error::{Error, Result};
pub mod backend;
pub mod bench;
pub mod bench_all;
pub mod bench_video;
pub mod cli;
pub mod data;
pub mod decoder;
pub mod decompose;
pub mod evaluate;
pub mod export;
pub mod inspect;
pub mod io;
pub mod model;
pub mod ppg;
pub mod progress;
pub mod pulse;
pub mod refine;
pub mod scene;
pub mod simulate;
pub mod train;
pub mod video;
