//! Classification on the CPU (twin of `core::particles` and a future
//! `shaders/classify.wgsl`): per particle, the fluid-neighbour count and the
//! kernel-weighted fluid velocity from the hash grid, then [`classify`].
//!
//! The queries run in the order of the particles' cells (a counting sort of the pool by
//! the fluid grid's cells), so that neighbouring queries reuse the same cached cells;
//! each particle's result depends only on its own position, so the order changes nothing
//! but the speed.

use super::grid::{clone_atomics, counting_sort, FluidGrid, SortScratch};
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
    rank: Vec<AtomicU32>,
    sorted: Vec<glam::Vec3>,
    sort: SortScratch,
    out: Vec<(u32, [f32; 4])>,
}

impl Clone for ClassifyScratch {
    fn clone(&self) -> Self {
        Self {
            keys: self.keys.clone(),
            start: self.start.clone(),
            order: clone_atomics(&self.order),
            rank: clone_atomics(&self.rank),
            sort: self.sort.clone(),
            sorted: self.sorted.clone(),
            out: self.out.clone(),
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
    particles
        .par_iter()
        .with_min_len(4096)
        .map(|p| grid.cell_of(p.pos()) as u32)
        .collect_into_vec(&mut s.keys);
    counting_sort(&s.keys, spec.len(), &mut s.start, &mut s.order, &mut s.sort);
    // Gather the query positions in cell order first: independent loads the memory system
    // overlaps, instead of one dependent miss per query inside the search.
    let parts: &[DiffuseParticle] = particles;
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
    s.rank.resize_with(n, || AtomicU32::new(0));
    let rank: &[AtomicU32] = &s.rank;
    s.order
        .par_iter()
        .enumerate()
        .with_min_len(4096)
        .for_each(|(j, i)| rank[i.load(Relaxed) as usize].store(j as u32, Relaxed));
    let out = &s.out;
    let counts = particles
        .par_iter_mut()
        .zip(samples[..4 * n].par_chunks_mut(4))
        .zip(rank.par_iter())
        .with_min_len(4096)
        .map(|((p, smp), j)| {
            let (class, enc) = out[j.load(Relaxed) as usize];
            p.class = class;
            smp.copy_from_slice(&enc);
            let mut c = ClassCounts::default();
            c.add(p.class());
            c
        })
        .reduce(ClassCounts::default, ClassCounts::merged);
    Ok(counts)
}
