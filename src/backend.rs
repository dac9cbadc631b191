//! Run-time backend selection: burn 0.22 dispatches on a `Device`.

use burn::tensor::Device;

use crate::error::Result;

/// The CPU backends this build can use.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    clap::ValueEnum,
    serde::Serialize,
    serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// burn-flex (default; 24–36× faster than ndarray on our U-Net training step).
    #[default]
    Flex,
    /// burn-ndarray (needs the `ndarray` cargo feature; deprecated upstream).
    Ndarray,
}

impl Backend {
    /// The inference device of this backend.
    pub fn device(self) -> Result<Device> {
        match self {
            Backend::Flex => Ok(Device::flex()),
            #[cfg(feature = "ndarray")]
            #[allow(deprecated)]
            Backend::Ndarray => Ok(Device::ndarray()),
            #[cfg(not(feature = "ndarray"))]
            Backend::Ndarray => Err(crate::error::Error::invalid(
                "backend",
                "`flex` (this build has no ndarray backend: rebuild with `--features ndarray`)",
            )),
        }
    }

    /// The same device with autodiff, for training and gradient checks.
    pub fn autodiff_device(self) -> Result<Device> {
        Ok(self.device()?.autodiff())
    }
}
