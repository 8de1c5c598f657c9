//! [`GpuRenderError`]: everything that can go wrong on the GPU path.

use spindrift_render::RenderError;

/// Everything that can go wrong.
#[derive(Debug, thiserror::Error)]
pub enum GpuRenderError {
    /// No usable Vulkan adapter (no GPU, no driver, no ICD).
    #[error("no GPU adapter: {reason}")]
    NoAdapter {
        /// Why none was found.
        reason: String,
    },
    /// The device refused something: a missing feature or limit, a validation or
    /// out-of-memory error, device loss, a failed read-back.
    #[error("GPU device: {reason}")]
    Device {
        /// What went wrong.
        reason: String,
    },
    /// Invalid input (camera, look, domain), as the CPU renderer reports it.
    #[error(transparent)]
    Render(#[from] RenderError),
}

impl GpuRenderError {
    /// Whether this is [`GpuRenderError::NoAdapter`] (tests skip on it outside CI).
    pub fn is_no_adapter(&self) -> bool {
        matches!(self, GpuRenderError::NoAdapter { .. })
    }

    pub(crate) fn device(reason: impl Into<String>) -> Self {
        GpuRenderError::Device {
            reason: reason.into(),
        }
    }
}

impl From<GpuRenderError> for RenderError {
    /// Invalid input stays itself; the device's failures become [`RenderError::Device`].
    fn from(e: GpuRenderError) -> Self {
        match e {
            GpuRenderError::Render(r) => r,
            other => RenderError::Device(other.to_string()),
        }
    }
}
