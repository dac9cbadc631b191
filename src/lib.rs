//! biofacenet: biophysical face appearance (BioFaceNet decomposition, PPG-driven synthesis).

pub mod error;
pub mod physics;
pub mod spectra;

pub use error::{Error, Result};
pub mod backend;
pub mod bench;
pub mod cli;
pub mod decoder;
pub mod inspect;
pub mod scene;
