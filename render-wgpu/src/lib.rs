//! spindrift-render-wgpu: the wgpu raster twin of `spindrift_render::Renderer`.
//!
//! [`GpuRenderer`] renders the same image as the CPU reference renderer through the same
//! passes, each a real raster pass on the GPU (Vulkan only):
//!
//! * `background` — a full-screen triangle whose fragment shader ray traces the sky, the
//!   floor, the solids (sphere, box, height-field terrain from a storage buffer) and the
//!   far walls into an Rgba32Float target (colour, opaque depth);
//! * `splat` — the fluid particles as instanced screen-aligned quads (6 vertices per
//!   instance, positions pulled from a storage buffer); the fragment shader computes the
//!   sphere's front depth (kept by the hardware depth buffer, compare Less, through
//!   `frag_depth`, and written to an R32Float target) and, in a second draw, adds the
//!   chord thickness into another R32Float target by additive blending;
//! * `smooth` — the narrow-range filter and the thickness blur as separable full-screen
//!   passes;
//! * `shade` — normals, Fresnel, refraction, Beer–Lambert, deep colour, sun;
//! * `whitewater` — spray, foam and bubble sprites as instanced quads, depth-tested in the
//!   fragment shader, their densities added by blending;
//! * `composite` — whitewater over the liquid and the CPU's 8-bit sRGB conversion, into an
//!   Rgba8Unorm target read back into an `RgbImage`.
//!
//! No pass needs compute: every one is a render pipeline (instanced quads or a full-screen
//! triangle), and each pass is one submission, timed by the wall clock around its upload,
//! encoding, submission and wait ([`GpuRenderer::timings`]; the image read-back counts in
//! `composite`).
//!
//! # Deviations from the CPU renderer
//!
//! * "No liquid" and the sky's depth are a finite sentinel (10³⁰) in textures instead of
//!   +∞, and the ±∞ that start the CPU's slab test are ±3·10³⁸; [`GpuBuffers`] turns the
//!   sentinel back into +∞.
//! * The depth buffer holds `z·2⁻ᵏ` (k from the farthest particle, at most 60), exact and
//!   order-preserving; particles farther than 2⁶⁰ from the eye are not drawn.
//! * The sky's `up.powf(0.5)` is `sqrt(up)` (equal where glibc's powf is correctly
//!   rounded, and a GPU `pow` is exp2∘log2); `pow(0, s)` is taken as 0 explicitly; Rust's
//!   `round` (half away from zero) is written out, WGSL's rounds half to even.
//! * The sRGB table is not uploaded: the composite shader computes the table entry
//!   `encode(i / 4096)` the CPU looks up (same index, same formula).
//! * Without `FLOAT32_BLENDABLE` there is no fallback: [`GpuRenderer::new`] returns
//!   [`GpuRenderError::Device`].
//! * A driver may contract `a·b + c` into an FMA and approximate `exp`, `pow` and `sqrt`;
//!   on Mesa lavapipe the depths, thickness and background match the CPU bit for bit and
//!   the shaded colour within 2·10⁻⁴ (images within one 8-bit level at a handful of
//!   pixels).
//!
//! The WGSL is in `shaders/<pass>.wgsl` (plus the shared `common`, `raster` and `optics`
//! parts), ported line for line from the CPU files. Additive blending of f32 targets needs
//! `wgpu::Features::FLOAT32_BLENDABLE`; an adapter without it is a
//! [`GpuRenderError::Device`]. Library code never panics on data: bad input is
//! [`GpuRenderError::Render`], device trouble [`GpuRenderError::Device`].
#![warn(missing_docs)]

mod background;
mod common;
mod composite;
mod context;
mod error;
mod renderer;
mod shade;
pub mod shaders;
mod smooth;
mod splat;
mod whitewater;

pub use error::GpuRenderError;
pub use renderer::{gpu_renderer, GpuBuffers, GpuRenderer};
