//! Binning on the GPU: the fluid hash of the diffuse-particle stages (twin of
//! `backend-cpu/src/bin.rs`, `shaders/grid.wgsl` and `shaders/bin.wgsl`).
//!
//! * **The fluid hash** (`bin_fluid`): a counting sort of the fluid particles over a
//!   [`HashGridSpec`] covering the domain with cells a hair above the radius (points outside
//!   clamp into border cells): atomic counts per cell, an exclusive prefix sum (`scan.rs`),
//!   an atomic scatter, then a stable re-ordering within each cell (each particle's rank
//!   among the cell's smaller input indices, `O(k²)` per cell of `k` particles). The order is
//!   the trait's — cells ascending, input order within a cell — whatever order the atomics
//!   took, so every later sum is deterministic.
//! * **The queries** ([`record_queries`], for classification): the same counting sort of the
//!   pool by the grid's cells, unordered within a cell (each result depends on the
//!   particle's own position only, so the order changes nothing but the speed).
//!
//! [`GridUniforms`] (the `Params` of `grid.wgsl`) serve bin, classify and seeding alike.

use crate::context::Recorder;
use crate::kernel::{Access, Grown, Kernel, KernelDesc, Module};
use crate::particles::{capacity_error, to_u32};
use crate::scan::{record_scan, ScanLevels};
use crate::shaders::{after, Stage};
use crate::{WgpuBackend, WgpuBuffer, WgpuError};
use bytemuck::{Pod, Zeroable};
use spindrift_core::error::check_len;
use spindrift_core::particles::{Aabb, ClassifyParams, HashGridSpec};
use spindrift_core::CoreError;

use Access::{Read, ReadWrite};

/// Relative margin of the cells over the radius (as the CPU grid's `SLACK`): rounding of
/// the cell coordinates never puts two points closer than the radius two cells apart.
const SLACK: f32 = 1e-4;

/// Uniform parameters of `grid.wgsl` (binning, classification and seeding at birth).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub(crate) struct GridUniforms {
    pub n: u32,
    pub cells: u32,
    pub dims: [u32; 3],
    pub base: u32,
    pub capacity: u32,
    pub fluid: u32,
    pub origin: [f32; 3],
    pub inv_cell: [f32; 3],
    pub r2: f32,
    pub inv_r2: f32,
    pub spray_limit: f32,
    pub bubble_limit: f32,
    pub emission: [f32; 3],
    pub life: [f32; 3],
    pub one: f32,
    pub cell: [f32; 3],
}
const _: () = assert!(core::mem::size_of::<GridUniforms>() == 112);

const SHADER: Stage = Stage {
    name: "bin",
    source: after!("grid", "bin"),
    params_size: core::mem::size_of::<GridUniforms>(),
};
/// This stage's WGSL modules.
pub(crate) const SHADERS: &[Stage] = &[SHADER];

const BIN_COUNT: KernelDesc = KernelDesc {
    entry: "bin_count",
    label: "bin::count",
    storage: &[(1, Read), (3, ReadWrite), (4, ReadWrite)],
};
const BIN_SCATTER: KernelDesc = KernelDesc {
    entry: "bin_scatter",
    label: "bin::scatter",
    storage: &[
        (3, ReadWrite),
        (4, ReadWrite),
        (5, ReadWrite),
        (6, ReadWrite),
    ],
};
const BIN_ORDER: KernelDesc = KernelDesc {
    entry: "bin_order",
    label: "bin::order",
    storage: &[
        (1, Read),
        (2, Read),
        (3, ReadWrite),
        (5, ReadWrite),
        (6, ReadWrite),
        (7, ReadWrite),
    ],
};
const QUERY_COUNT: KernelDesc = KernelDesc {
    entry: "query_count",
    label: "bin::query_count",
    storage: &[(8, ReadWrite), (14, ReadWrite), (15, ReadWrite)],
};
const QUERY_SCATTER: KernelDesc = KernelDesc {
    entry: "query_scatter",
    label: "bin::query_scatter",
    storage: &[
        (14, ReadWrite),
        (15, ReadWrite),
        (16, ReadWrite),
        (17, ReadWrite),
    ],
};

/// The pipelines of the fluid hash and of the queries' order.
pub(crate) struct Kernels {
    count: Kernel,
    scatter: Kernel,
    order: Kernel,
    query_count: Kernel,
    query_scatter: Kernel,
}

impl Kernels {
    pub(crate) fn build(device: &wgpu::Device) -> Result<Self, WgpuError> {
        let m = Module::new(device, SHADER)?;
        Ok(Self {
            count: m.kernel(&BIN_COUNT)?,
            scatter: m.kernel(&BIN_SCATTER)?,
            order: m.kernel(&BIN_ORDER)?,
            query_count: m.kernel(&QUERY_COUNT)?,
            query_scatter: m.kernel(&QUERY_SCATTER)?,
        })
    }
}

/// No scratch buffers: the grid and the pool keep theirs.
pub(crate) type Scratch = ();

/// The spatial hash of the fluid particles on the device (see the module docs).
#[derive(Debug)]
pub struct WgpuFluidGrid {
    pub(crate) spec: HashGridSpec,
    radius: f32,
    pub(crate) fluid: usize,
    counts: wgpu::Buffer,
    pub(crate) starts: wgpu::Buffer,
    keys: Grown,
    unordered: Grown,
    sorted: Grown,
    pub(crate) scan: ScanLevels,
}

impl WgpuFluidGrid {
    /// The cell layout: [`HashGridSpec::covering`] the domain with cells of
    /// `radius·(1 + 10⁻⁴)`, doubled while the grid would be too large.
    pub fn spec(&self) -> &HashGridSpec {
        &self.spec
    }
    /// The search radius the grid was made for (the largest `classify` accepts).
    pub fn radius(&self) -> f32 {
        self.radius
    }
    /// Fluid particles binned by the last `bin_fluid`.
    pub fn len(&self) -> usize {
        self.fluid
    }
    /// True when no fluid particle is binned.
    pub fn is_empty(&self) -> bool {
        self.fluid == 0
    }
    pub(crate) fn sorted(&self) -> Result<&wgpu::Buffer, WgpuError> {
        // Allocated by `alloc_fluid_grid`, so always present.
        self.sorted.buffer().ok_or(capacity_error("fluid grid", 0))
    }
}

/// The query order of classification (a counting sort of the pool by the grid's cells),
/// kept with the pool.
#[derive(Debug, Default)]
pub(crate) struct QueryScratch {
    keys: Grown,
    counts: Grown,
    starts: Grown,
    order: Grown,
}

/// The uniforms of a query of `grid` with `params` (`n`, and seeding's fields, left 0).
pub(crate) fn grid_uniforms(
    grid: &WgpuFluidGrid,
    params: &ClassifyParams,
) -> Result<GridUniforms, WgpuError> {
    let r = params.radius;
    if !(r.is_finite() && r > 0.0 && r <= grid.radius) {
        return Err(CoreError::InvalidParameter {
            name: "classify_radius",
            value: r as f64,
        }
        .into());
    }
    let s = &grid.spec;
    let inv = s.cell.recip();
    let th = params.thresholds;
    let r2 = r * r;
    Ok(GridUniforms {
        cells: s.len() as u32,
        dims: s.dims,
        fluid: grid.fluid as u32,
        origin: s.origin.to_array(),
        inv_cell: inv.to_array(),
        cell: s.cell.to_array(),
        r2,
        inv_r2: 1.0 / r2,
        spray_limit: th.spray_fraction * th.bulk_count,
        bubble_limit: th.bubble_fraction * th.bulk_count,
        one: 1.0,
        ..Default::default()
    })
}

/// Records the counting sort of the `u.n` pool particles of `records` by the grid's cells;
/// returns the pool indices in cell order.
pub(crate) fn record_queries(
    rec: &mut Recorder<'_>,
    grid: &WgpuFluidGrid,
    u: &GridUniforms,
    records: &wgpu::Buffer,
    q: &mut QueryScratch,
) -> Result<wgpu::Buffer, WgpuError> {
    let ctx = rec.ctx();
    let n = u.n as u64;
    let cells = grid.spec.len();
    let words = 4 * (cells as u64 + 1);
    let keys = q.keys.get(ctx, "query keys", 4 * n)?;
    let order = q.order.get(ctx, "query order", 4 * n)?;
    let counts = q.counts.get(ctx, "query cell counts", words)?;
    let starts = q.starts.get(ctx, "query cell starts", words)?;
    let k = &ctx.kernels.bin;
    rec.clear(&counts, words);
    rec.dispatch(&k.query_count, u, &[records, &keys, &counts], u.n)?;
    rec.copy(&counts, 0, &starts, 0, words);
    record_scan(rec, &starts, cells as u32 + 1, &grid.scan)?;
    rec.clear(&counts, words);
    rec.dispatch(&k.query_scatter, u, &[&keys, &counts, &starts, &order], u.n)?;
    Ok(order)
}

impl WgpuBackend {
    /// `ParticleStages::alloc_fluid_grid`.
    pub(crate) fn alloc_fluid_grid(
        &self,
        domain: &Aabb,
        radius: f32,
    ) -> Result<WgpuFluidGrid, WgpuError> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "classify_radius",
                value: radius as f64,
            }
            .into());
        }
        // Cells a hair above the radius, doubled (as the CPU grid does) while the grid would
        // exceed MAX_HASH_CELLS or a storage binding of the device: any cell at least the
        // radius keeps the 3×3×3 search complete.
        let limit = self.ctx.limits.max_storage_buffer_binding_size / 4 - 1;
        let mut cell = radius * (1.0 + SLACK);
        let spec = loop {
            match HashGridSpec::covering(domain, cell) {
                Ok(s) if (s.len() as u64) < limit => break s,
                Ok(_) | Err(CoreError::Capacity { .. }) if cell < f32::MAX / 4.0 => cell *= 2.0,
                Ok(_) => return Err(capacity_error("diffuse hash grid cells", limit as usize)),
                Err(e) => return Err(e.into()),
            }
        };
        let cells = spec.len();
        let mut scan = ScanLevels::default();
        scan.ensure(self, to_u32(cells + 1, "diffuse hash grid cells")?)?;
        let words = 4 * (cells as u64 + 1);
        let mut sorted = Grown::default();
        sorted.get(&self.ctx, "fluid sorted", 32)?;
        Ok(WgpuFluidGrid {
            spec,
            radius,
            fluid: 0,
            counts: self.ctx.storage_buffer("fluid cell counts", words)?,
            starts: self.ctx.storage_buffer("fluid cell starts", words)?,
            keys: Grown::default(),
            unordered: Grown::default(),
            sorted,
            scan,
        })
    }

    /// `ParticleStages::bin_fluid`.
    pub(crate) fn bin_fluid(
        &self,
        positions: &WgpuBuffer,
        velocities: &WgpuBuffer,
        grid: &mut WgpuFluidGrid,
    ) -> Result<(), WgpuError> {
        if !positions.len.is_multiple_of(3) {
            return Err(CoreError::Shape {
                what: "fluid positions",
                expected: positions.len / 3 * 3,
                actual: positions.len,
            }
            .into());
        }
        check_len("fluid velocities", positions.len, velocities.len)?;
        let n = positions.len / 3;
        let nu = to_u32(n, "fluid particles")?;
        let cells = grid.spec.len();
        let words = 4 * (cells as u64 + 1);
        let keys = grid.keys.get(&self.ctx, "fluid keys", 4 * n as u64)?;
        let unordered = grid.unordered.get(&self.ctx, "fluid scatter", 4 * n as u64)?;
        let sorted = grid.sorted.get(&self.ctx, "fluid sorted", 32 * n as u64)?;
        let mut u = grid_uniforms(
            grid,
            &ClassifyParams {
                radius: grid.radius,
                thresholds: Default::default(),
            },
        )?;
        u.n = nu;
        let k = &self.ctx.kernels.bin;
        let mut rec = self.ctx.recorder("bin_fluid");
        rec.clear(&grid.counts, words);
        if n > 0 {
            let p = &positions.buffer;
            rec.dispatch(&k.count, &u, &[p, &keys, &grid.counts], nu)?;
        }
        rec.copy(&grid.counts, 0, &grid.starts, 0, words);
        record_scan(&mut rec, &grid.starts, cells as u32 + 1, &grid.scan)?;
        if n > 0 {
            let (p, v) = (&positions.buffer, &velocities.buffer);
            rec.clear(&grid.counts, words);
            let b = [&keys, &grid.counts, &grid.starts, &unordered];
            rec.dispatch(&k.scatter, &u, &b, nu)?;
            let b = [p, v, &keys, &grid.starts, &unordered, &sorted];
            rec.dispatch(&k.order, &u, &b, nu)?;
        }
        rec.submit()?;
        grid.fluid = n;
        Ok(())
    }
}
