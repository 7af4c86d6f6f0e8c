//! Where the model runs: `cpu`, `cuda[:N]`, or `auto` (CUDA when this build has it and a device
//! answers, else the CPU). The same model code runs on both; only the attention kernel differs (the
//! fused CPU kernel on the CPU, candle's kernels elsewhere, see [`tssr_kernels::attention`]).

use std::fmt;
use std::str::FromStr;

use candle_core::Device;

use crate::error::{ModelError, Result};

/// A device as asked for on a command line.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DeviceChoice {
    /// CUDA device 0 when the binary was built with CUDA and it answers, else the CPU.
    #[default]
    Auto,
    /// The CPU.
    Cpu,
    /// A CUDA device by ordinal.
    Cuda(usize),
}

impl FromStr for DeviceChoice {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "auto" => Ok(DeviceChoice::Auto),
            "cpu" => Ok(DeviceChoice::Cpu),
            "cuda" => Ok(DeviceChoice::Cuda(0)),
            _ => match s.strip_prefix("cuda:").map(str::parse::<usize>) {
                Some(Ok(n)) => Ok(DeviceChoice::Cuda(n)),
                _ => Err(format!("unknown device {s:?}: use cpu, cuda, cuda:N or auto")),
            },
        }
    }
}

impl fmt::Display for DeviceChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DeviceChoice::Auto => f.write_str("auto"),
            DeviceChoice::Cpu => f.write_str("cpu"),
            DeviceChoice::Cuda(n) => write!(f, "cuda:{n}"),
        }
    }
}

/// Whether this binary was built with CUDA (`--features cuda`).
pub const fn built_with_cuda() -> bool {
    cfg!(feature = "cuda")
}

/// An opened device and a line for the log saying which it is and why.
#[derive(Clone, Debug)]
pub struct Opened {
    /// The device.
    pub device: Device,
    /// Which device it is and why, for the log.
    pub description: String,
}

/// Open the device `choice` names. `cuda[:N]` is an error in a build without CUDA or when the device
/// does not answer; `auto` falls back to the CPU and says why.
pub fn open(choice: DeviceChoice) -> Result<Opened> {
    let cpu = |why: &str| Opened { device: Device::Cpu, description: format!("cpu ({why})") };
    match choice {
        DeviceChoice::Cpu => Ok(cpu("asked for")),
        DeviceChoice::Cuda(n) => {
            if !built_with_cuda() {
                return Err(ModelError::Device(format!(
                    "--device cuda:{n}: this binary was built without CUDA (build with `cargo build --release \
                     --features cuda`, or scripts/build-cuda.sh)"
                )));
            }
            let device = Device::new_cuda(n).map_err(|e| {
                ModelError::Device(format!("--device cuda:{n}: the CUDA device does not answer: {}", first_line(&e)))
            })?;
            Ok(Opened { device, description: format!("cuda:{n} (asked for)") })
        }
        DeviceChoice::Auto if !built_with_cuda() => Ok(cpu("this build has no CUDA")),
        DeviceChoice::Auto => match Device::new_cuda(0) {
            Ok(device) => Ok(Opened { device, description: "cuda:0 (auto: a CUDA device answered)".into() }),
            Err(e) => Ok(cpu(&format!("auto: no CUDA device answered: {}", first_line(&e)))),
        },
    }
}

/// A candle error's message without the backtrace it may carry.
fn first_line(e: &candle_core::Error) -> String {
    e.to_string().lines().next().unwrap_or_default().trim().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choices_parse_and_print() {
        for (s, c) in [
            ("auto", DeviceChoice::Auto),
            ("cpu", DeviceChoice::Cpu),
            ("cuda", DeviceChoice::Cuda(0)),
            ("cuda:3", DeviceChoice::Cuda(3)),
        ] {
            assert_eq!(s.parse::<DeviceChoice>().unwrap(), c);
        }
        assert_eq!(DeviceChoice::Cuda(2).to_string(), "cuda:2");
        for bad in ["gpu", "cuda:", "cuda:x", "CPU", ""] {
            assert!(bad.parse::<DeviceChoice>().unwrap_err().contains("cpu, cuda"), "{bad}");
        }
    }

    #[test]
    fn a_cpu_build_runs_on_the_cpu_and_refuses_cuda() {
        if built_with_cuda() {
            eprintln!("SKIPPED: this build has CUDA");
            return;
        }
        assert!(open(DeviceChoice::Cpu).unwrap().device.is_cpu());
        let auto = open(DeviceChoice::Auto).unwrap();
        assert!(auto.device.is_cpu() && auto.description.contains("no CUDA"), "{}", auto.description);
        let e = open(DeviceChoice::Cuda(0)).unwrap_err().to_string();
        assert!(e.contains("built without CUDA"), "{e}");
    }
}
