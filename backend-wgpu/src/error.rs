//! The backend's typed error: every wgpu failure (no adapter, device, shader, mapping) and
//! the core's shape and parameter errors.

use spindrift_core::{CoreError, Error, ErrorKind};
use std::fmt;

/// What the Vulkan setup needs, named in every "no adapter" message.
pub const DRIVER_HINT: &str = "install a Vulkan driver: on Debian/Ubuntu `apt-get install \
     mesa-vulkan-drivers libvulkan1` (Mesa's lavapipe runs on any CPU; select it with \
     VK_ICD_FILENAMES=/usr/share/vulkan/icd.d/lvp_icd.x86_64.json), or use --backend cpu";

/// Errors of the wgpu backend.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum WgpuError {
    /// No Vulkan adapter: no driver installed, or none that wgpu accepts.
    NoAdapter {
        /// wgpu's reason.
        reason: String,
    },
    /// The adapter refused to create a device, or the device was lost.
    Device {
        /// wgpu's reason.
        reason: String,
    },
    /// A shader or pipeline failed validation on this device.
    Shader {
        /// The kernel (`stage::entry`).
        kernel: &'static str,
        /// The validation message.
        message: String,
    },
    /// A command failed validation or ran out of memory on the device.
    Command {
        /// The operation (`guided_filter`, `download`, …).
        what: &'static str,
        /// wgpu's message.
        message: String,
    },
    /// Mapping a staging buffer for a read-back failed.
    Map {
        /// wgpu's reason.
        reason: String,
    },
    /// A shape, parameter or capacity error of the core.
    Core(CoreError),
}

impl WgpuError {
    /// True when no GPU adapter was found (tests skip on this outside CI).
    pub fn is_no_adapter(&self) -> bool {
        matches!(self, WgpuError::NoAdapter { .. })
    }
}

impl fmt::Display for WgpuError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WgpuError::NoAdapter { reason } => {
                write!(f, "no GPU adapter ({reason}); {DRIVER_HINT}")
            }
            WgpuError::Device { reason } => write!(f, "GPU device: {reason}"),
            WgpuError::Shader { kernel, message } => {
                write!(f, "shader `{kernel}` failed on this device: {message}")
            }
            WgpuError::Command { what, message } => write!(f, "GPU {what}: {message}"),
            WgpuError::Map { reason } => write!(f, "GPU read-back: {reason}"),
            WgpuError::Core(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for WgpuError {}

impl Error for WgpuError {
    fn kind(&self) -> ErrorKind {
        match self {
            WgpuError::Core(e) => e.kind(),
            _ => ErrorKind::Backend,
        }
    }
}

impl From<CoreError> for WgpuError {
    fn from(e: CoreError) -> Self {
        WgpuError::Core(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_adapter_message_names_the_driver_package() {
        let e = WgpuError::NoAdapter {
            reason: "none found".into(),
        };
        let s = e.to_string();
        assert!(s.contains("mesa-vulkan-drivers"), "{s}");
        assert!(e.is_no_adapter());
        assert_eq!(e.kind(), ErrorKind::Backend);
        let c = WgpuError::from(CoreError::Shape {
            what: "x",
            expected: 1,
            actual: 2,
        });
        assert_eq!(c.kind(), ErrorKind::Shape);
        assert!(!c.is_no_adapter());
    }
}
