//! Classification on the CPU (twin of `core::classify` and
//! `backend-wgpu/shaders/classify.wgsl`): per particle, the fluid-neighbour count and the
//! kernel-weighted fluid velocity from the hash grid, then [`classify`].
//!
//! The queries run in the order of the particles' cells (a counting sort of the pool by
//! the fluid grid's cells), so that neighbouring queries reuse the same cached cells;
//! each particle's result depends only on its own position, so the order changes nothing
//! but the speed.

use crate::bin::{clone_atomics, counting_sort_by, FluidGrid, SortScratch};
use crate::CpuError;
use rayon::prelude::*;
use spindrift_core::diffuse::classify;
use spindrift_core::error::check_len;
use spindrift_core::particles::{ClassCounts, ClassifyParams, DiffuseParticle, FluidSample};
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};

/// Reusable buffers of [`classify_particles`].
#[derive(Debug, Default)]
pub struct ClassifyScratch {
    keys: Vec<u32>,
    start: Vec<u32>,
    order: Vec<AtomicU32>,
    rank: Vec<u32>,
    sorted: Vec<glam::Vec3>,
    sort: SortScratch,
    out: Vec<(u32, [f32; 4])>,
}

impl Clone for ClassifyScratch {
    fn clone(&self) -> Self {
        self.clone_with_room(0)
    }
}

/// A copy of `v` with room for `n` elements.
fn with_room<T: Clone>(v: &[T], n: usize) -> Vec<T> {
    let mut c = Vec::with_capacity(v.len().max(n));
    c.extend_from_slice(v);
    c
}

impl ClassifyScratch {
    /// A copy with room for `n` particles in every buffer (so that a copied system does
    /// not reallocate them in its next steps).
    pub(crate) fn clone_with_room(&self, n: usize) -> Self {
        let atomics = |v: &[AtomicU32]| {
            let mut c = Vec::with_capacity(v.len().max(n));
            c.extend(clone_atomics(v));
            c
        };
        Self {
            keys: with_room(&self.keys, n),
            start: self.start.clone(),
            order: atomics(&self.order),
            rank: with_room(&self.rank, n),
            sort: self.sort.clone(),
            sorted: with_room(&self.sorted, n),
            out: with_room(&self.out, n),
        }
    }
}

/// Classifies `particles` in place and writes one encoded [`FluidSample`] (4 floats) per
/// particle into `samples[..4·len]`. Returns the counts per class.
pub fn classify_particles(
    grid: &FluidGrid,
    params: &ClassifyParams,
    particles: &mut [DiffuseParticle],
    samples: &mut [f32],
    scratch: &mut ClassifyScratch,
) -> Result<ClassCounts, CpuError> {
    let n = particles.len();
    if samples.len() < 4 * n {
        check_len("diffuse samples", 4 * n, samples.len())?;
    }
    let spec = *grid.spec();
    let (r, th) = (params.radius, params.thresholds);
    let s = scratch;
    let parts: &[DiffuseParticle] = particles;
    counting_sort_by(
        n,
        |i| grid.cell_of(parts[i].pos()) as u32,
        spec.len(),
        &mut s.keys,
        &mut s.start,
        &mut s.order,
        Some(&mut s.rank),
        &mut s.sort,
    );
    // Gather the query positions in cell order first: independent loads the memory system
    // overlaps, instead of one dependent miss per query inside the search.
    s.order
        .par_iter()
        .with_min_len(4096)
        .map(|i| parts[i.load(Relaxed) as usize].pos())
        .collect_into_vec(&mut s.sorted);
    s.sorted
        .par_iter()
        .with_min_len(256)
        .map(|&p| {
            let (count, wv, w) = grid.sample(p, r);
            (
                classify(count, &th) as u32,
                FluidSample::from_sums(count, wv, w).encode(),
            )
        })
        .collect_into_vec(&mut s.out);
    let rank: &[u32] = &s.rank;
    let out = &s.out;
    let counts = particles
        .par_iter_mut()
        .zip(samples[..4 * n].par_chunks_mut(4))
        .zip(rank.par_iter())
        .with_min_len(4096)
        .map(|((p, smp), j)| {
            let (class, enc) = out[*j as usize];
            p.class = class;
            smp.copy_from_slice(&enc);
            let mut c = ClassCounts::default();
            c.add(p.class());
            c
        })
        .reduce(ClassCounts::default, ClassCounts::merged);
    Ok(counts)
}
