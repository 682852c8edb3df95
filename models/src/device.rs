//! Choosing where the networks run.

use std::str::FromStr;

use tch::Device;

/// Where to run: `cpu`, `cuda` / `cuda:N`, or `auto` (the first GPU when CUDA is usable).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DeviceSpec {
    /// The CPU.
    Cpu,
    /// CUDA device N.
    Cuda(usize),
    /// CUDA device 0 when CUDA is available, else the CPU.
    #[default]
    Auto,
}

/// A device spec that cannot be parsed or used.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// The text is not `cpu`, `cuda`, `cuda:N` or `auto`.
    #[error("unknown device {0:?}: expected cpu, cuda, cuda:N or auto")]
    Unknown(String),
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

impl FromStr for DeviceSpec {
    type Err = DeviceError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "cpu" => Ok(DeviceSpec::Cpu),
            "auto" => Ok(DeviceSpec::Auto),
            "cuda" | "gpu" => Ok(DeviceSpec::Cuda(0)),
            other => other
                .strip_prefix("cuda:")
                .and_then(|n| n.parse().ok())
                .map(DeviceSpec::Cuda)
                .ok_or_else(|| DeviceError::Unknown(s.to_string())),
        }
    }
}

impl DeviceSpec {
    /// Resolves the spec against what libtorch can use on this machine.
    pub fn resolve(self) -> Result<Device, DeviceError> {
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
    fn parses_every_form() {
        assert_eq!("cpu".parse::<DeviceSpec>().unwrap(), DeviceSpec::Cpu);
        assert_eq!("CUDA:2".parse::<DeviceSpec>().unwrap(), DeviceSpec::Cuda(2));
        assert_eq!("cuda".parse::<DeviceSpec>().unwrap(), DeviceSpec::Cuda(0));
        assert_eq!("auto".parse::<DeviceSpec>().unwrap(), DeviceSpec::Auto);
        assert!("tpu".parse::<DeviceSpec>().is_err());
        assert!("cuda:x".parse::<DeviceSpec>().is_err());
    }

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
