//! Choosing where the networks run.

use tch::Device;

pub use foundobj_core::device::{DeviceSpec, UnknownDevice};

/// A device spec that cannot be parsed or used.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// The text is not `cpu`, `cuda`, `cuda:N` or `auto`.
    #[error(transparent)]
    Unknown(#[from] UnknownDevice),
    /// CUDA was asked for but libtorch sees no such GPU.
    #[error(
        "device cuda:{index} requested but {available} CUDA device(s) are usable \
         (build with the `cuda` feature on a machine with a GPU)"
    )]
    NoCuda {
        /// The index asked for.
        index: usize,
        /// CUDA devices libtorch sees.
        available: usize,
    },
}

/// Sets libtorch's intra-op threads of this process (`0` leaves libtorch's default, one per
/// core).
pub fn set_compute_threads(threads: usize) {
    if threads > 0 {
        tch::set_num_threads(threads as i32);
    }
}

/// Resolving a [`DeviceSpec`] on this machine.
pub trait ResolveDevice {
    /// Resolves the spec against what libtorch can use on this machine.
    fn resolve(self) -> Result<Device, DeviceError>;
}

impl ResolveDevice for DeviceSpec {
    fn resolve(self) -> Result<Device, DeviceError> {
        let available = if tch::Cuda::is_available() {
            tch::Cuda::device_count() as usize
        } else {
            0
        };
        match self {
            DeviceSpec::Cpu => Ok(Device::Cpu),
            DeviceSpec::Auto if available > 0 => Ok(Device::Cuda(0)),
            DeviceSpec::Auto => Ok(Device::Cpu),
            DeviceSpec::Cuda(index) if index < available => Ok(Device::Cuda(index)),
            DeviceSpec::Cuda(index) => Err(DeviceError::NoCuda { index, available }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolves_on_this_machine_and_runs_libtorch() {
        let device = DeviceSpec::Auto.resolve().unwrap();
        let x = tch::Tensor::arange(6, (tch::Kind::Float, device)).reshape([2, 3]);
        let y = x.matmul(&x.transpose(0, 1));
        assert_eq!(y.size(), vec![2, 2]);
        assert_eq!(y.double_value(&[1, 1]), 9.0 + 16.0 + 25.0);
        let missing = tch::Cuda::device_count() as usize + 1;
        assert!(DeviceSpec::Cuda(missing).resolve().is_err());
    }
}
