//! Every measurement of accuracy against time (`biofacenet bench`): the decoder's knobs and
//! training steps (`decoder`), all of them side by side with plots (`all`), learning curves (`curves`), and video
//! synthesis speed and the pulse round trip (`video`).
//!
//! May import everything but `cli`.

pub mod all;
pub mod curves;
pub mod decoder;
pub mod face;
pub mod video;
