//! The diffuse-particle stages on the GPU: `spindrift_core::particles::ParticleStages` for
//! [`WgpuBackend`] (twin of `backend-cpu/src/diffuse/`, `shaders/classify.wgsl`,
//! `shaders/advect.wgsl` and `shaders/scan.wgsl`).
//! (Over 600 lines: the pipelines of all five particle stages live here until each stage
//! file owns its own, issue 13 item 3.)
//!
//! * **Binning** (`bin_fluid`): a counting sort of the fluid particles over a
//!   [`HashGridSpec`] covering the domain with cells a hair above the radius (points outside
//!   clamp into border cells): atomic counts per cell, an exclusive prefix sum (blocks of 64,
//!   recursively), an atomic scatter, then a stable re-ordering within each cell (each
//!   particle's rank among the cell's smaller input indices, `O(k²)` per cell of `k`
//!   particles). The order is the trait's — cells ascending, input order within a cell —
//!   whatever order the atomics took, so every later sum is deterministic.
//! * **Classification** (`classify`): the pool's queries run in cell order (a counting sort
//!   of the pool by the grid's cells, unordered within a cell: each result depends on the
//!   particle's own position only, so the order changes nothing but the speed); per query
//!   the 3×3×3 cells around its clamped cell, rows the ball misses skipped and each row
//!   trimmed to the ball's chord with slack (only cells that cannot hold a neighbour are
//!   left out); squared distances are formed and rounded exactly as on the CPU (no fma), so the
//!   **neighbour counts and classes equal the CPU's bit for bit**. The kernel-weighted
//!   velocity is summed in this grid's order (z, y, x rows, input order within a cell), the
//!   CPU in its own (chord-trimmed rows of its bounding-box grid, four SIMD lanes): the two
//!   float32 sums of the same non-negative weights differ by a few roundings of
//!   `Σ w·|v| / Σ w` (`conformance/src/particles.rs` states the bound and measures it).
//! * **Advection** (`advect`): `core::particles::advect_and_collide` line for line
//!   (`expm1f` is the libm port); given the same samples it is **bit-identical to the CPU**
//!   on lavapipe. The [`Collider`] is a host trait: the force law runs on the GPU, the pool
//!   is read back and `collide_solid` runs on the host, the records it moved are written
//!   back, and the walls and the finiteness check run on the GPU. Without solids
//!   [`WgpuBackend::advect_without_solids`] does all of it in one pass, no read-back but
//!   the killed count.
//! * **Seeding** (`seed`): [`WgpuBackend::seed_slots`], then per slot the classification at
//!   birth (the neighbour count at the candidate), the per-class test `u < p·e_c`, a prefix
//!   sum over the accepted flags in slot order and the append: the CPU's seeds, in its
//!   order (node order, slot order within a node), bit for bit.
//! * **Compaction** (`compact`): the stable partition by a prefix sum over the alive flags
//!   (`t_life > 0` on the bits) and a scatter into a second buffer (swapped in).
//!
//! Read-backs: `classify` (3 counts), `advect` (the pool, with solids; the killed count),
//! `seed` (6 words), `compact` (the count alive), `download_pool`.
//!
//! (Over 600 lines: the host side of three WGSL stages (classification, advection,
//! compaction) that share one pool buffer; splitting per stage is issue 13's work.)

use crate::context::{padded, Access, KernelDesc, Recorder, Scratch, K};
use crate::{WgpuBackend, WgpuBuffer, WgpuError, SLOT_FLOATS};
use bytemuck::{Pod, Zeroable};
use spindrift_core::error::check_len;
use spindrift_core::level::MAX_LAYERS;
use spindrift_core::particles::{
    collide_solid, Aabb, AdvectParams, ClassCounts, ClassifyParams, Collider, DiffuseParticle,
    DragModel, HashGridSpec, ParticleStages, SeedReport,
};
use spindrift_core::seeding::{SeedContext, SeedLayer};
use spindrift_core::CoreError;

use Access::{Read, ReadWrite};

/// Words per particle record.
const WORDS: usize = 8;
/// Elements per block of the prefix sum (`WORKGROUP`).
const BLOCK: u32 = 64;
/// Relative margin of the cells over the radius (as the CPU grid's `SLACK`): rounding of
/// the cell coordinates never puts two points closer than the radius two cells apart.
const SLACK: f32 = 1e-4;

/// Uniform parameters of `scan.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct ScanUniforms {
    pub n: u32,
    pub one: f32,
    pub pad0: u32,
    pub pad1: u32,
}
const _: () = assert!(core::mem::size_of::<ScanUniforms>() == 16);

/// Uniform parameters of `classify.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub(crate) struct ClassifyUniforms {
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
const _: () = assert!(core::mem::size_of::<ClassifyUniforms>() == 112);

/// Uniform parameters of `advect.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct AdvectUniforms {
    pub n: u32,
    pub mode: u32,
    pub drag_kind: u32,
    pub open: u32,
    pub gravity: [f32; 3],
    pub k_b: f32,
    pub drag: f32,
    pub dt: f32,
    pub restitution: f32,
    pub one: f32,
    pub min: [f32; 3],
    pub max: [f32; 3],
    pub pad1: [f32; 2],
}
const _: () = assert!(core::mem::size_of::<AdvectUniforms>() == 80);

pub(crate) const SCAN_UP: KernelDesc = KernelDesc {
    stage: "scan",
    entry: "scan_up",
    label: "scan::up",
    storage: &[(1, ReadWrite), (2, ReadWrite)],
};
pub(crate) const SCAN_DOWN: KernelDesc = KernelDesc {
    stage: "scan",
    entry: "scan_down",
    label: "scan::down",
    storage: &[(1, ReadWrite), (2, ReadWrite)],
};
pub(crate) const COMPACT_FLAGS: KernelDesc = KernelDesc {
    stage: "scan",
    entry: "compact_flags",
    label: "scan::compact_flags",
    storage: &[(1, ReadWrite), (3, Read)],
};
pub(crate) const COMPACT_SCATTER: KernelDesc = KernelDesc {
    stage: "scan",
    entry: "compact_scatter",
    label: "scan::compact_scatter",
    storage: &[(1, ReadWrite), (3, Read), (4, ReadWrite)],
};
pub(crate) const BIN_COUNT: KernelDesc = KernelDesc {
    stage: "classify",
    entry: "bin_count",
    label: "classify::bin_count",
    storage: &[(1, Read), (3, ReadWrite), (4, ReadWrite)],
};
pub(crate) const BIN_SCATTER: KernelDesc = KernelDesc {
    stage: "classify",
    entry: "bin_scatter",
    label: "classify::bin_scatter",
    storage: &[
        (3, ReadWrite),
        (4, ReadWrite),
        (5, ReadWrite),
        (6, ReadWrite),
    ],
};
pub(crate) const BIN_ORDER: KernelDesc = KernelDesc {
    stage: "classify",
    entry: "bin_order",
    label: "classify::bin_order",
    storage: &[
        (1, Read),
        (2, Read),
        (3, ReadWrite),
        (5, ReadWrite),
        (6, ReadWrite),
        (7, ReadWrite),
    ],
};
pub(crate) const QUERY_COUNT: KernelDesc = KernelDesc {
    stage: "classify",
    entry: "query_count",
    label: "classify::query_count",
    storage: &[(8, ReadWrite), (14, ReadWrite), (15, ReadWrite)],
};
pub(crate) const QUERY_SCATTER: KernelDesc = KernelDesc {
    stage: "classify",
    entry: "query_scatter",
    label: "classify::query_scatter",
    storage: &[
        (14, ReadWrite),
        (15, ReadWrite),
        (16, ReadWrite),
        (17, ReadWrite),
    ],
};
pub(crate) const CLASSIFY: KernelDesc = KernelDesc {
    stage: "classify",
    entry: "classify_main",
    label: "classify::classify",
    storage: &[
        (5, ReadWrite),
        (7, ReadWrite),
        (8, ReadWrite),
        (9, ReadWrite),
        (10, ReadWrite),
        (17, ReadWrite),
    ],
};
pub(crate) const SEED_CLASSIFY: KernelDesc = KernelDesc {
    stage: "classify",
    entry: "seed_classify",
    label: "classify::seed_classify",
    storage: &[
        (5, ReadWrite),
        (7, ReadWrite),
        (11, Read),
        (12, ReadWrite),
        (13, ReadWrite),
    ],
};
pub(crate) const SEED_WRITE: KernelDesc = KernelDesc {
    stage: "classify",
    entry: "seed_write",
    label: "classify::seed_write",
    storage: &[
        (8, ReadWrite),
        (10, ReadWrite),
        (11, Read),
        (12, ReadWrite),
        (13, ReadWrite),
    ],
};
pub(crate) const ADVECT: KernelDesc = KernelDesc {
    stage: "advect",
    entry: "advect_main",
    label: "advect::advect",
    storage: &[(1, ReadWrite), (2, Read), (3, ReadWrite)],
};

fn capacity_error(what: &'static str, capacity: usize) -> WgpuError {
    CoreError::Capacity { what, capacity }.into()
}

fn to_u32(n: usize, what: &'static str) -> Result<u32, WgpuError> {
    u32::try_from(n)
        .ok()
        .filter(|&k| k < u32::MAX / WORDS as u32)
        .ok_or(capacity_error(what, (u32::MAX / WORDS as u32) as usize))
}

/// The block sums of a prefix sum of up to `cap` words, one buffer per level.
#[derive(Debug, Default)]
struct ScanLevels {
    cap: u32,
    bufs: Vec<wgpu::Buffer>,
}

impl ScanLevels {
    fn ensure(&mut self, g: &WgpuBackend, n: u32) -> Result<(), WgpuError> {
        if n <= self.cap && !self.bufs.is_empty() {
            return Ok(());
        }
        self.bufs.clear();
        let mut m = n.max(1);
        loop {
            let blocks = m.div_ceil(BLOCK);
            self.bufs
                .push(g.ctx.storage_buffer("scan sums", 4 * blocks as u64)?);
            if blocks <= 1 {
                break;
            }
            m = blocks;
        }
        self.cap = n;
        Ok(())
    }
}

/// Records the exclusive prefix sum of the first `n` words of `data` in place.
fn record_scan(
    rec: &mut Recorder<'_>,
    data: &wgpu::Buffer,
    n: u32,
    levels: &ScanLevels,
) -> Result<(), WgpuError> {
    if n > levels.cap {
        return Err(capacity_error("prefix-sum words", levels.cap as usize));
    }
    let u = |n| ScanUniforms {
        n,
        one: 1.0,
        pad0: 0,
        pad1: 0,
    };
    let mut chain: Vec<(&wgpu::Buffer, u32)> = vec![(data, n)];
    let mut k = 0;
    loop {
        let (buf, m) = chain[chain.len() - 1];
        let sums = &levels.bufs[k];
        rec.dispatch(K::ScanUp, &u(m), &[buf, sums], m)?;
        let blocks = m.div_ceil(BLOCK);
        if blocks <= 1 {
            break;
        }
        chain.push((sums, blocks));
        k += 1;
    }
    for j in (0..chain.len() - 1).rev() {
        let (buf, m) = chain[j];
        rec.dispatch(K::ScanDown, &u(m), &[buf, chain[j + 1].0], m)?;
    }
    Ok(())
}

/// Grows `slot` to at least `bytes`.
fn ensure_buffer(
    g: &WgpuBackend,
    slot: &mut Option<wgpu::Buffer>,
    label: &str,
    bytes: u64,
) -> Result<wgpu::Buffer, WgpuError> {
    match slot {
        Some(b) if b.size() >= padded(bytes) => Ok(b.clone()),
        _ => {
            let b = g.ctx.storage_buffer(label, bytes)?;
            *slot = Some(b.clone());
            Ok(b)
        }
    }
}

/// The query order of classification (a counting sort of the pool by the grid's cells),
/// kept with the pool.
#[derive(Debug, Default)]
struct QueryScratch {
    keys: Option<wgpu::Buffer>,
    counts: Option<wgpu::Buffer>,
    starts: Option<wgpu::Buffer>,
    order: Option<wgpu::Buffer>,
}

/// The per-step scratch of seeding, kept with the pool.
#[derive(Debug, Default)]
struct SeedScratch {
    slots: Option<WgpuBuffer>,
    flags: Option<wgpu::Buffer>,
    birth: Option<wgpu::Buffer>,
    scan: ScanLevels,
}

/// A device pool of [`DiffuseParticle`] records (8 words each, `DiffuseParticle::to_words`):
/// a fixed capacity, the living particles at the front.
#[derive(Debug)]
pub struct WgpuPool {
    records: wgpu::Buffer,
    spare: wgpu::Buffer,
    flags: wgpu::Buffer,
    scan: ScanLevels,
    seed: SeedScratch,
    query: QueryScratch,
    len: usize,
    capacity: usize,
}

impl WgpuPool {
    /// Particles in the pool.
    pub fn len(&self) -> usize {
        self.len
    }
    /// True without particles.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// The fixed capacity.
    pub fn capacity(&self) -> usize {
        self.capacity
    }
    /// The records buffer (`8·capacity` words, the first `8·len` alive).
    pub fn raw(&self) -> &wgpu::Buffer {
        &self.records
    }
}

/// The spatial hash of the fluid particles on the device (see the module docs).
#[derive(Debug)]
pub struct WgpuFluidGrid {
    spec: HashGridSpec,
    radius: f32,
    fluid: usize,
    counts: wgpu::Buffer,
    starts: wgpu::Buffer,
    keys: Option<wgpu::Buffer>,
    unordered: Option<wgpu::Buffer>,
    sorted: Option<wgpu::Buffer>,
    scan: ScanLevels,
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
    fn sorted(&self) -> Result<&wgpu::Buffer, WgpuError> {
        // Allocated by `alloc_fluid_grid`, so always present.
        self.sorted.as_ref().ok_or(capacity_error("fluid grid", 0))
    }
}

impl WgpuBackend {
    fn classify_uniforms(
        grid: &WgpuFluidGrid,
        params: &ClassifyParams,
    ) -> Result<ClassifyUniforms, WgpuError> {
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
        Ok(ClassifyUniforms {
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

    fn counters(rec: &mut Recorder<'_>) -> Result<wgpu::Buffer, WgpuError> {
        let c = rec.scratch(Scratch::ParticleCounters, 32)?;
        rec.clear(&c, 32);
        Ok(c)
    }

    /// Appends `particles` to the pool as seeds are appended (what does not fit is
    /// dropped); returns `(appended, dropped)`. For tests, restarts and custom emitters.
    pub fn append_pool(
        &self,
        pool: &mut WgpuPool,
        particles: &[DiffuseParticle],
    ) -> Result<(usize, usize), WgpuError> {
        let k = particles.len().min(pool.capacity - pool.len);
        if k > 0 {
            let words: Vec<u32> = particles[..k].iter().flat_map(|p| p.to_words()).collect();
            let rec = self.ctx.recorder("append_pool");
            self.ctx.queue.write_buffer(
                &pool.records,
                (WORDS * 4 * pool.len) as u64,
                bytemuck::cast_slice(&words),
            );
            rec.submit()?;
            pool.len += k;
        }
        Ok((k, particles.len() - k))
    }

    fn read_pool_words(&self, pool: &WgpuPool, n: usize) -> Result<Vec<u32>, WgpuError> {
        let mut words = vec![0u32; WORDS * n];
        if n > 0 {
            let rec = self.ctx.recorder("download_pool");
            rec.submit_and_read(&pool.records, 0, bytemuck::cast_slice_mut(&mut words))?;
        }
        Ok(words)
    }

    fn check_advect(pool: &WgpuPool, dt: f32, samples: &WgpuBuffer) -> Result<(), WgpuError> {
        if samples.len < 4 * pool.len {
            check_len("diffuse samples", 4 * pool.len, samples.len)?;
        }
        if !(dt.is_finite() && dt >= 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "dt",
                value: dt as f64,
            }
            .into());
        }
        Ok(())
    }

    fn advect_uniforms(params: &AdvectParams, dt: f32, n: u32, mode: u32) -> AdvectUniforms {
        let (drag_kind, drag) = match params.drag {
            DragModel::PerStep { k_d } => (0, k_d),
            DragModel::Rate { c_d } => (1, c_d),
        };
        AdvectUniforms {
            n,
            mode,
            drag_kind,
            open: params.open,
            gravity: params.gravity.to_array(),
            k_b: params.k_b,
            drag,
            dt,
            restitution: params.restitution,
            one: 1.0,
            min: params.domain.min.to_array(),
            max: params.domain.max.to_array(),
            pad1: [0.0; 2],
        }
    }

    /// Records one advect pass (the killed count goes to the counters' word 0).
    fn record_advect(
        rec: &mut Recorder<'_>,
        u: &AdvectUniforms,
        pool: &WgpuPool,
        samples: &WgpuBuffer,
        counters: &wgpu::Buffer,
    ) -> Result<(), WgpuError> {
        rec.dispatch(
            K::Advect,
            u,
            &[&pool.records, &samples.buffer, counters],
            u.n,
        )
    }

    /// [`ParticleStages::advect`] without solids: force law, walls and the finiteness check
    /// in one pass on the device (no read-back but the killed count).
    pub fn advect_without_solids(
        &self,
        params: &AdvectParams,
        dt: f32,
        samples: &WgpuBuffer,
        pool: &mut WgpuPool,
    ) -> Result<u32, WgpuError> {
        Self::check_advect(pool, dt, samples)?;
        if pool.len == 0 {
            return Ok(0);
        }
        let n = to_u32(pool.len, "diffuse particles")?;
        let mut rec = self.ctx.recorder("advect");
        let c = Self::counters(&mut rec)?;
        Self::record_advect(
            &mut rec,
            &Self::advect_uniforms(params, dt, n, 2),
            pool,
            samples,
            &c,
        )?;
        let mut out = [0u32; 1];
        rec.submit_and_read(&c, 0, bytemuck::cast_slice_mut(&mut out))?;
        Ok(out[0])
    }
}

impl ParticleStages for WgpuBackend {
    type Pool = WgpuPool;
    type FluidGrid = WgpuFluidGrid;

    fn alloc_pool(&self, capacity: usize) -> Result<WgpuPool, WgpuError> {
        let cap = to_u32(capacity, "diffuse particle pool")?;
        let bytes = (WORDS * 4 * capacity) as u64;
        let mut scan = ScanLevels::default();
        scan.ensure(self, cap + 1)?;
        Ok(WgpuPool {
            records: self.ctx.storage_buffer("diffuse pool", bytes)?,
            spare: self.ctx.storage_buffer("diffuse pool (spare)", bytes)?,
            flags: self
                .ctx
                .storage_buffer("diffuse alive flags", 4 * (capacity as u64 + 1))?,
            scan,
            seed: SeedScratch::default(),
            query: QueryScratch::default(),
            len: 0,
            capacity,
        })
    }

    fn pool_len(&self, pool: &WgpuPool) -> usize {
        pool.len
    }

    fn append_pool(
        &self,
        pool: &mut WgpuPool,
        particles: &[DiffuseParticle],
    ) -> Result<(usize, usize), WgpuError> {
        WgpuBackend::append_pool(self, pool, particles)
    }

    fn download_pool(&self, pool: &WgpuPool, dst: &mut [DiffuseParticle]) -> Result<(), WgpuError> {
        check_len("download_pool", pool.len, dst.len())?;
        let words = self.read_pool_words(pool, pool.len)?;
        for (d, w) in dst.iter_mut().zip(words.chunks_exact(WORDS)) {
            let mut a = [0u32; WORDS];
            a.copy_from_slice(w);
            *d = DiffuseParticle::from_words(a);
        }
        Ok(())
    }

    fn alloc_fluid_grid(&self, domain: &Aabb, radius: f32) -> Result<WgpuFluidGrid, WgpuError> {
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
        let mut sorted = None;
        ensure_buffer(self, &mut sorted, "fluid sorted", 32)?;
        Ok(WgpuFluidGrid {
            spec,
            radius,
            fluid: 0,
            counts: self.ctx.storage_buffer("fluid cell counts", words)?,
            starts: self.ctx.storage_buffer("fluid cell starts", words)?,
            keys: None,
            unordered: None,
            sorted,
            scan,
        })
    }

    fn bin_fluid(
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
        let keys = ensure_buffer(self, &mut grid.keys, "fluid keys", 4 * n as u64)?;
        let unordered = ensure_buffer(self, &mut grid.unordered, "fluid scatter", 4 * n as u64)?;
        let sorted = ensure_buffer(self, &mut grid.sorted, "fluid sorted", 32 * n as u64)?;
        let mut u = Self::classify_uniforms(
            grid,
            &ClassifyParams {
                radius: grid.radius,
                thresholds: Default::default(),
            },
        )?;
        u.n = nu;
        let mut rec = self.ctx.recorder("bin_fluid");
        rec.clear(&grid.counts, words);
        if n > 0 {
            let p = &positions.buffer;
            rec.dispatch(K::BinCount, &u, &[p, &keys, &grid.counts], nu)?;
        }
        rec.copy(&grid.counts, 0, &grid.starts, 0, words);
        record_scan(&mut rec, &grid.starts, cells as u32 + 1, &grid.scan)?;
        if n > 0 {
            let (p, v) = (&positions.buffer, &velocities.buffer);
            rec.clear(&grid.counts, words);
            let b = [&keys, &grid.counts, &grid.starts, &unordered];
            rec.dispatch(K::BinScatter, &u, &b, nu)?;
            let b = [p, v, &keys, &grid.starts, &unordered, &sorted];
            rec.dispatch(K::BinOrder, &u, &b, nu)?;
        }
        rec.submit()?;
        grid.fluid = n;
        Ok(())
    }

    fn seed(
        &self,
        ctx: &SeedContext,
        layers: &[SeedLayer<'_, WgpuBuffer>],
        grid: &WgpuFluidGrid,
        classify: &ClassifyParams,
        pool: &mut WgpuPool,
    ) -> Result<SeedReport, WgpuError> {
        if layers.len() > MAX_LAYERS {
            return Err(capacity_error("depth layers", MAX_LAYERS));
        }
        let nodes = ctx.grid.dims.len();
        for l in layers {
            check_len("layer depth_world", nodes, l.depth_world.len)?;
            check_len("layer velocity", 3 * nodes, l.velocity.len)?;
            check_len("layer y", nodes, l.y.len)?;
        }
        let live = !layers.is_empty()
            && ctx.n_seed > 0
            && ctx.p_unit > 0.0
            && ctx.grid.dims.width > 0
            && nodes > 0;
        if !live {
            return Ok(SeedReport::default());
        }
        let slots = nodes
            .checked_mul(ctx.n_seed as usize)
            .ok_or(capacity_error("seed slots", u32::MAX as usize))?;
        let ns = to_u32(slots, "seed slots")?;
        let mut u = Self::classify_uniforms(grid, classify)?;
        u.n = ns;
        u.base = pool.len as u32;
        u.capacity = pool.capacity as u32;
        u.emission = ctx.emission_scale;
        u.life = ctx.lifetime_per_speed;
        let s = &mut pool.seed;
        if s.slots
            .as_ref()
            .is_none_or(|b| b.len != SLOT_FLOATS * slots)
        {
            s.slots = Some(self.alloc_buffer(SLOT_FLOATS * slots)?);
        }
        let flags = ensure_buffer(self, &mut s.flags, "seed flags", 4 * (slots as u64 + 1))?;
        let birth = ensure_buffer(self, &mut s.birth, "seed classes", 4 * slots as u64)?;
        s.scan.ensure(self, ns + 1)?;
        let Some(slot_buf) = s.slots.as_mut() else {
            return Err(capacity_error("seed slots", 0));
        };
        self.seed_slots(ctx, layers, slot_buf)?;
        let mut rec = self.ctx.recorder("seed");
        let c = Self::counters(&mut rec)?;
        let seed_counts = rec.scratch(Scratch::SeedCounts, 16)?;
        let sorted = grid.sorted()?;
        let sb = &slot_buf.buffer;
        let b = [&grid.starts, sorted, sb, &flags, &birth];
        rec.dispatch(K::SeedClassify, &u, &b, ns + 1)?;
        record_scan(&mut rec, &flags, ns + 1, &s.scan)?;
        let b = [&pool.records, &c, sb, &flags, &birth];
        rec.dispatch(K::SeedWrite, &u, &b, ns)?;
        rec.copy(&flags, 4 * slots as u64, &c, 16, 4);
        rec.copy(&seed_counts, 4, &c, 20, 4);
        let mut out = [0u32; 6];
        rec.submit_and_read(&c, 0, bytemuck::cast_slice_mut(&mut out))?;
        let accepted = out[4] as usize;
        let seeded = accepted.min(pool.capacity - pool.len);
        pool.len += seeded;
        Ok(SeedReport {
            seeded: seeded as u32,
            dropped: (accepted - seeded) as u32,
            saturated: out[5],
            per_class: ClassCounts {
                spray: out[0],
                foam: out[1],
                bubble: out[2],
            },
        })
    }

    fn classify(
        &self,
        grid: &WgpuFluidGrid,
        params: &ClassifyParams,
        pool: &mut WgpuPool,
        samples: &mut WgpuBuffer,
    ) -> Result<ClassCounts, WgpuError> {
        let n = pool.len;
        if samples.len < 4 * n {
            check_len("diffuse samples", 4 * n, samples.len)?;
        }
        let mut u = Self::classify_uniforms(grid, params)?;
        if n == 0 {
            return Ok(ClassCounts::default());
        }
        u.n = to_u32(n, "diffuse particles")?;
        let cells = grid.spec.len();
        let words = 4 * (cells as u64 + 1);
        let q = &mut pool.query;
        let keys = ensure_buffer(self, &mut q.keys, "query keys", 4 * n as u64)?;
        let order = ensure_buffer(self, &mut q.order, "query order", 4 * n as u64)?;
        let counts = ensure_buffer(self, &mut q.counts, "query cell counts", words)?;
        let starts = ensure_buffer(self, &mut q.starts, "query cell starts", words)?;
        let mut rec = self.ctx.recorder("classify");
        let c = Self::counters(&mut rec)?;
        // The queries in cell order.
        rec.clear(&counts, words);
        rec.dispatch(K::QueryCount, &u, &[&pool.records, &keys, &counts], u.n)?;
        rec.copy(&counts, 0, &starts, 0, words);
        record_scan(&mut rec, &starts, cells as u32 + 1, &grid.scan)?;
        rec.clear(&counts, words);
        rec.dispatch(K::QueryScatter, &u, &[&keys, &counts, &starts, &order], u.n)?;
        let b = [
            &grid.starts,
            grid.sorted()?,
            &pool.records,
            &samples.buffer,
            &c,
            &order,
        ];
        rec.dispatch(K::Classify, &u, &b, u.n)?;
        let mut out = [0u32; 3];
        rec.submit_and_read(&c, 0, bytemuck::cast_slice_mut(&mut out))?;
        Ok(ClassCounts {
            spray: out[0],
            foam: out[1],
            bubble: out[2],
        })
    }

    fn advect(
        &self,
        params: &AdvectParams,
        dt: f32,
        samples: &WgpuBuffer,
        solid: &dyn Collider,
        pool: &mut WgpuPool,
    ) -> Result<u32, WgpuError> {
        if solid.is_empty() {
            return self.advect_without_solids(params, dt, samples, pool);
        }
        Self::check_advect(pool, dt, samples)?;
        let n = pool.len;
        if n == 0 {
            return Ok(0);
        }
        let nu = to_u32(n, "diffuse particles")?;
        // 1. The force law on the device, and the pool back to the host.
        let mut words = vec![0u32; WORDS * n];
        {
            let mut rec = self.ctx.recorder("advect (force)");
            let c = Self::counters(&mut rec)?;
            let u = Self::advect_uniforms(params, dt, nu, 0);
            Self::record_advect(&mut rec, &u, pool, samples, &c)?;
            rec.submit_and_read(&pool.records, 0, bytemuck::cast_slice_mut(&mut words))?;
        }
        // 2. Solids on the host (collide_solid); the records it changed go back.
        let e = params.restitution;
        let mut changed: Vec<(usize, [u32; WORDS])> = Vec::new();
        for (i, w) in words.chunks_exact(WORDS).enumerate() {
            let mut a = [0u32; WORDS];
            a.copy_from_slice(w);
            let mut p = DiffuseParticle::from_words(a);
            let (x, v) = collide_solid(p.pos(), p.vel(), solid, e);
            p.position = x.to_array();
            p.velocity = v.to_array();
            let b = p.to_words();
            if b != a {
                changed.push((i, b));
            }
        }
        // 3. Walls and the finiteness check on the device.
        let mut rec = self.ctx.recorder("advect (walls)");
        for (i, b) in &changed {
            self.ctx.queue.write_buffer(
                &pool.records,
                (WORDS * 4 * i) as u64,
                bytemuck::cast_slice(b),
            );
        }
        let c = Self::counters(&mut rec)?;
        let u = Self::advect_uniforms(params, dt, nu, 1);
        Self::record_advect(&mut rec, &u, pool, samples, &c)?;
        let mut out = [0u32; 1];
        rec.submit_and_read(&c, 0, bytemuck::cast_slice_mut(&mut out))?;
        Ok(out[0])
    }

    fn compact(&self, pool: &mut WgpuPool) -> Result<u32, WgpuError> {
        let n = pool.len;
        if n == 0 {
            return Ok(0);
        }
        let nu = to_u32(n, "diffuse particles")?;
        let u = ScanUniforms {
            n: nu,
            one: 1.0,
            pad0: 0,
            pad1: 0,
        };
        let mut rec = self.ctx.recorder("compact");
        rec.dispatch(K::CompactFlags, &u, &[&pool.flags, &pool.records], nu + 1)?;
        record_scan(&mut rec, &pool.flags, nu + 1, &pool.scan)?;
        let b = [&pool.flags, &pool.records, &pool.spare];
        rec.dispatch(K::CompactScatter, &u, &b, nu)?;
        let mut alive = [0u32; 1];
        rec.submit_and_read(
            &pool.flags,
            4 * n as u64,
            bytemuck::cast_slice_mut(&mut alive),
        )?;
        std::mem::swap(&mut pool.records, &mut pool.spare);
        let alive = alive[0] as usize;
        pool.len = alive.min(n);
        Ok((n - pool.len) as u32)
    }
}
