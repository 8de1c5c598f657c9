//! The diffuse-particle stages on the GPU: `spindrift_core::particles::ParticleStages` for
//! [`WgpuBackend`] (twin of `backend-cpu/src/diffuse/`), and the device pool [`WgpuPool`].
//! Each stage lives in its own file with its kernels, scratch and shader:
//!
//! * **Binning** (`bin_fluid`): `bin.rs`, `shaders/bin.wgsl` — the fluid hash by a counting
//!   sort, cells ascending and input order within a cell (so every later sum is
//!   deterministic), and the queries' order for classification.
//! * **Seeding** (`seed`): `seeding.rs`, `shaders/seeding.wgsl` and
//!   `shaders/seeding_append.wgsl` — the CPU's seeds, in its order, bit for bit.
//! * **Classification** (`classify`): `classify.rs`, `shaders/classify.wgsl` — neighbour
//!   counts and classes equal to the CPU's; the kernel-weighted velocity a few roundings
//!   apart.
//! * **Advection** (`advect`): `advect.rs`, `shaders/advect.wgsl` — bit-identical to the CPU
//!   given the same samples; solids on the host.
//! * **Compaction** (`compact`, below): `compact.rs`, `shaders/compact.wgsl` — the stable
//!   partition by a prefix sum over the alive flags (`t_life > 0` on the bits) and a scatter
//!   into a second buffer (swapped in).
//!
//! Binning, classification and seeding share `shaders/grid.wgsl` (the hash's uniforms and
//! neighbour search); the prefix sums are `scan.rs`. Read-backs: `classify` (3 counts),
//! `advect` (the pool, with solids; the killed count), `seed` (6 words), `compact` (the
//! count alive), `download_pool`.

use crate::bin::QueryScratch;
use crate::scan::{record_scan, ScanLevels, ScanUniforms};
use crate::seeding::PoolScratch;
use crate::{WgpuBackend, WgpuBuffer, WgpuError, WgpuFluidGrid};
use spindrift_core::error::check_len;
use spindrift_core::particles::{
    Aabb, AdvectParams, ClassCounts, ClassifyParams, Collider, DiffuseParticle, ParticleStages,
    SeedReport,
};
use spindrift_core::seeding::{SeedContext, SeedLayer};
use spindrift_core::CoreError;

/// Words per particle record.
pub(crate) const WORDS: usize = 8;

pub(crate) fn capacity_error(what: &'static str, capacity: usize) -> WgpuError {
    CoreError::Capacity { what, capacity }.into()
}

/// `n` as a `u32` particle count (below `u32::MAX / WORDS`), `what` naming it in the error.
pub(crate) fn to_u32(n: usize, what: &'static str) -> Result<u32, WgpuError> {
    u32::try_from(n)
        .ok()
        .filter(|&k| k < u32::MAX / WORDS as u32)
        .ok_or(capacity_error(what, (u32::MAX / WORDS as u32) as usize))
}

/// A device pool of [`DiffuseParticle`] records (8 words each, `DiffuseParticle::to_words`):
/// a fixed capacity, the living particles at the front.
#[derive(Debug)]
pub struct WgpuPool {
    pub(crate) records: wgpu::Buffer,
    spare: wgpu::Buffer,
    flags: wgpu::Buffer,
    scan: ScanLevels,
    pub(crate) seed: PoolScratch,
    pub(crate) query: QueryScratch,
    pub(crate) len: usize,
    pub(crate) capacity: usize,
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

impl WgpuBackend {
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
            seed: PoolScratch::default(),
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
        WgpuBackend::alloc_fluid_grid(self, domain, radius)
    }

    fn bin_fluid(
        &self,
        positions: &WgpuBuffer,
        velocities: &WgpuBuffer,
        grid: &mut WgpuFluidGrid,
    ) -> Result<(), WgpuError> {
        WgpuBackend::bin_fluid(self, positions, velocities, grid)
    }

    fn seed(
        &self,
        ctx: &SeedContext,
        layers: &[SeedLayer<'_, WgpuBuffer>],
        grid: &WgpuFluidGrid,
        classify: &ClassifyParams,
        pool: &mut WgpuPool,
    ) -> Result<SeedReport, WgpuError> {
        WgpuBackend::seed(self, ctx, layers, grid, classify, pool)
    }

    fn classify(
        &self,
        grid: &WgpuFluidGrid,
        params: &ClassifyParams,
        pool: &mut WgpuPool,
        samples: &mut WgpuBuffer,
    ) -> Result<ClassCounts, WgpuError> {
        WgpuBackend::classify(self, grid, params, pool, samples)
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
        WgpuBackend::advect(self, params, dt, samples, solid, pool)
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
        let k = &self.ctx.kernels.compact;
        rec.dispatch(&k.flags, &u, &[&pool.flags, &pool.records], nu + 1)?;
        record_scan(&mut rec, &pool.flags, nu + 1, &pool.scan)?;
        let b = [&pool.flags, &pool.records, &pool.spare];
        rec.dispatch(&k.scatter, &u, &b, nu)?;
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
