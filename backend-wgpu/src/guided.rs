//! Guided filter (twin of `core::guided`, `backend-cpu/src/guided.rs` and
//! `shaders/guided.wgsl`): six dispatches in one submission, nothing read back.
//!
//! Precision: the CPU sums in float64; here every box sum is a two-float sum (≈ 48 bits)
//! over the input moved to a well-scaled frame (see the shader's header), so the result is
//! the exactly rounded float32 of the filter to within about one ULP. Cost: two passes over
//! the pixels plus four sliding passes, each O(pixels) whatever the radius (segments of
//! `max(64, 4(2r + 1))` pixels per invocation; the direct sum that starts a segment adds at
//! most 25%).

use crate::kernel::{Access, Grown, Kernel, KernelDesc, Module};
use crate::shaders::Stage;
use crate::{WgpuBackend, WgpuBuffer, WgpuError};
use bytemuck::{Pod, Zeroable};
use spindrift_core::error::check_len;
use spindrift_core::{CoreError, Dims};

/// Uniform parameters of every guided-filter kernel.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct GuidedParams {
    pub width: u32,
    pub height: u32,
    pub radius: u32,
    pub seg_len: u32,
    pub segs: u32,
    pub invocations: u32,
    pub eps: f32,
    pub one: f32,
}
const _: () = assert!(core::mem::size_of::<GuidedParams>() == 32);

use Access::{Read, ReadWrite};

const SHADER: Stage = Stage {
    name: "guided",
    source: include_str!("../shaders/guided.wgsl"),
    params_size: core::mem::size_of::<GuidedParams>(),
};
/// This stage's WGSL modules.
pub(crate) const SHADERS: &[Stage] = &[SHADER];

const RANGE: KernelDesc = KernelDesc {
    entry: "range_main",
    label: "guided::range",
    storage: &[(1, Read), (2, ReadWrite)],
};
const TERMS: KernelDesc = KernelDesc {
    entry: "terms_main",
    label: "guided::terms",
    storage: &[(1, Read), (2, ReadWrite), (4, ReadWrite), (6, ReadWrite)],
};
const ROWS: KernelDesc = KernelDesc {
    entry: "rows_main",
    label: "guided::rows",
    storage: &[(3, Read), (4, ReadWrite), (5, Read), (6, ReadWrite)],
};
const COEFFICIENTS: KernelDesc = KernelDesc {
    entry: "coefficients_main",
    label: "guided::coefficients",
    storage: &[(2, ReadWrite), (3, Read), (4, ReadWrite), (5, Read)],
};
const OUTPUT: KernelDesc = KernelDesc {
    entry: "output_main",
    label: "guided::output",
    storage: &[(1, Read), (2, ReadWrite), (3, Read), (7, ReadWrite)],
};

/// The pipelines of the guided filter.
pub(crate) struct Kernels {
    range: Kernel,
    terms: Kernel,
    rows: Kernel,
    coefficients: Kernel,
    output: Kernel,
}

impl Kernels {
    pub(crate) fn build(device: &wgpu::Device) -> Result<Self, WgpuError> {
        let m = Module::new(device, SHADER)?;
        Ok(Self {
            range: m.kernel(&RANGE)?,
            terms: m.kernel(&TERMS)?,
            rows: m.kernel(&ROWS)?,
            coefficients: m.kernel(&COEFFICIENTS)?,
            output: m.kernel(&OUTPUT)?,
        })
    }
}

/// The guided filter's scratch buffers.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    /// Two Df channels per pixel (terms, then (a, b)).
    a: Grown,
    /// Row sums.
    b: Grown,
    /// Fluid counts per pixel.
    count: Grown,
    /// Row-window fluid counts.
    row_count: Grown,
    /// The range atomics.
    range: Grown,
}

/// Pixels per invocation of a sliding pass: the direct sum of 2r + 1 terms that starts a
/// segment stays below a quarter of its cost.
pub fn segment_len(radius: u32) -> u32 {
    (4 * (2 * radius + 1)).max(64)
}

fn too_large() -> CoreError {
    CoreError::Capacity {
        what: "pixels per image",
        capacity: u32::MAX as usize / 16,
    }
}

impl WgpuBackend {
    pub(crate) fn guided_filter(
        &self,
        dims: Dims,
        input: &WgpuBuffer,
        radius: u32,
        eps: f32,
        out: &mut WgpuBuffer,
    ) -> Result<(), WgpuError> {
        let n = dims.len();
        check_len("guided_filter input", n, input.len)?;
        check_len("guided_filter output", n, out.len)?;
        if !(eps.is_finite() && eps >= 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "eps",
                value: eps as f64,
            }
            .into());
        }
        if n == 0 {
            return Ok(());
        }
        if n > u32::MAX as usize / 16 {
            return Err(too_large().into());
        }
        let (w, h) = (dims.width, dims.height);
        // A window wider than the image is the whole image once clipped.
        let r = radius.min(w.max(h));
        let seg_len = segment_len(r);
        let (row_segs, col_segs) = (w.div_ceil(seg_len), h.div_ceil(seg_len));
        let np = n as u32;
        let px = n as u64 * 4;
        let mut rec = self.ctx.recorder("guided_filter");
        let a = rec.scratch(|s| &mut s.guided.a, "guided a", 4 * px)?;
        let b = rec.scratch(|s| &mut s.guided.b, "guided b", 4 * px)?;
        let count = rec.scratch(|s| &mut s.guided.count, "guided count", px)?;
        let row_count = rec.scratch(|s| &mut s.guided.row_count, "guided row count", px)?;
        let range = rec.scratch(|s| &mut s.guided.range, "guided range", 16)?;
        let k = &self.ctx.kernels.guided;
        let p = |segs: u32, invocations: u32| GuidedParams {
            width: w,
            height: h,
            radius: r,
            seg_len,
            segs,
            invocations,
            eps,
            one: 1.0,
        };
        let rows = h.checked_mul(row_segs).ok_or_else(too_large)?;
        let cols = w.checked_mul(col_segs).ok_or_else(too_large)?;
        rec.clear(&range, 8);
        // 1. range of the fluid values (CHUNK pixels per invocation)
        let folds = np.div_ceil(64);
        rec.dispatch(
            &k.range,
            &p(1, folds),
            &[&input.buffer, &range],
            folds,
        )?;
        // 2. terms (1, p', p'²) → a, count
        rec.dispatch(
            &k.terms,
            &p(1, np),
            &[&input.buffer, &range, &a, &count],
            np,
        )?;
        // 3. row sums a → b, count → row_count
        rec.dispatch(
            &k.rows,
            &p(row_segs, rows),
            &[&a, &b, &count, &row_count],
            rows,
        )?;
        // 4. column sums of b, eq. 6–7 → (a, b) coefficients in a
        rec.dispatch(
            &k.coefficients,
            &p(col_segs, cols),
            &[&range, &b, &a, &row_count],
            cols,
        )?;
        // 5. row sums of the coefficients a → b (the counts are not needed again)
        rec.dispatch(
            &k.rows,
            &p(row_segs, rows),
            &[&a, &b, &count, &row_count],
            rows,
        )?;
        // 6. column sums of b, eq. 8 → out
        rec.dispatch(
            &k.output,
            &p(col_segs, cols),
            &[&input.buffer, &range, &b, &out.buffer],
            cols,
        )?;
        rec.submit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_keep_the_direct_sums_below_a_quarter() {
        for r in [1u32, 2, 5, 7, 8, 50, 1024] {
            let l = segment_len(r);
            assert!(l >= 64);
            assert!(4 * (2 * r + 1) <= l, "r {r}: {l}");
        }
    }
}
