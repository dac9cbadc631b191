//! Learning the decomposition: the encoder (`model`), albedo datasets (`data`), the training
//! config (`config`), the loss (`loss`), the run's folder and checkpoints (`checkpoint`), the
//! training loop (`train`), physics-only supervision (`teacher`), per-pixel and scene refinement (`refine`), scoring (`evaluate`),
//! and the user-facing `decompose` and `export`.
//!
//! May import: the plumbing, `spectra`, `physics`, `scene`, `decoder`, `simulate`. Nothing in
//! `video` or `bench`.

pub mod checkpoint;
pub mod config;
pub mod data;
pub mod decompose;
pub mod evaluate;
pub mod export;
pub mod kernels;
pub mod loss;
pub mod model;
pub mod refine;
pub mod teacher;
pub mod train;
