//! The fixed physics of the decoder: pure functions, scalar f64 references (this module's
//! submodules) and their tensor counterparts (`crate::decoder`).

pub mod camera;
pub mod image;
pub mod layered;
pub mod light;
pub mod skin;
