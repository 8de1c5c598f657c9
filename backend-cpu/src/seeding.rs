//! Seeding on the CPU (twin of `core::seeding` and `backend-wgpu/shaders/seeding.wgsl`): one
//! task per row of projected-grid nodes, each node's `n_seed` slots by
//! [`seed_slot`], candidates classified at birth against the fluid hash, seeds collected
//! per row and appended in row order — node order, slot order within a node — whatever
//! the thread count.

use crate::bin::FluidGrid;
use crate::compact::DiffusePool;
use crate::CpuError;
use rayon::prelude::*;
use spindrift_core::diffuse::classify;
use spindrift_core::level::MAX_LAYERS;
use spindrift_core::particles::{ClassCounts, ClassifyParams, DiffuseParticle, SeedReport};
use spindrift_core::seeding::{
    check_layer, column_may_emit, seed_particle, seed_slot, Column, LayerView, SeedContext,
};
use spindrift_core::CoreError;

/// Checks the layers against the projected grid: at most [`MAX_LAYERS`], each of the
/// grid's size.
pub(crate) fn check_layers(ctx: &SeedContext, layers: &[LayerView<'_>]) -> Result<(), CpuError> {
    if layers.len() > MAX_LAYERS {
        return Err(CoreError::Capacity {
            what: "depth layers",
            capacity: MAX_LAYERS,
        }
        .into());
    }
    let n = ctx.grid.dims.len();
    for l in layers {
        check_layer(l, n)?;
    }
    Ok(())
}

/// Seeds every node and appends the seeds to `pool` (see the module docs).
pub fn seed_nodes(
    ctx: &SeedContext,
    layers: &[LayerView<'_>],
    grid: &FluidGrid,
    classify_params: &ClassifyParams,
    pool: &mut DiffusePool,
) -> Result<SeedReport, CpuError> {
    check_layers(ctx, layers)?;
    let mut report = SeedReport::default();
    let (w, h) = (ctx.grid.dims.width as usize, ctx.grid.dims.height as usize);
    if layers.is_empty() || ctx.n_seed == 0 || ctx.p_unit.is_nan() || ctx.p_unit <= 0.0 || w == 0 {
        return Ok(report);
    }
    if ctx.grid.dims.len() > u32::MAX as usize {
        return Err(CoreError::Capacity {
            what: "projected-grid nodes",
            capacity: u32::MAX as usize,
        }
        .into());
    }
    let r = classify_params.radius;
    let th = classify_params.thresholds;
    let rows: Vec<(Vec<DiffuseParticle>, u32)> = (0..h)
        .into_par_iter()
        .map(|j| {
            let mut seeds = Vec::new();
            let mut saturated = 0u32;
            for i in 0..w {
                let node = j * w + i;
                // Still water (every layer's y ≤ y_min) is skipped before anything is drawn.
                if !column_may_emit(node, layers, ctx.y_min) {
                    continue;
                }
                let col = Column::gather(node, layers);
                for slot in 0..ctx.n_seed {
                    let (cand, sat) = seed_slot(ctx, node as u32, &col, slot);
                    saturated += sat as u32;
                    if let Some(c) = cand {
                        let class = classify(grid.count(c.position, r), &th);
                        if c.accepts(ctx.emission_scale[class as usize]) {
                            seeds.push(seed_particle(&c, class, ctx));
                        }
                    }
                }
            }
            (seeds, saturated)
        })
        .collect();
    let mut per_class = ClassCounts::default();
    for (seeds, saturated) in &rows {
        let (k, dropped) = pool.append(seeds);
        for s in &seeds[..k] {
            per_class.add(s.class());
        }
        report.seeded += k as u32;
        report.dropped += dropped as u32;
        report.saturated += saturated;
    }
    report.per_class = per_class;
    Ok(report)
}
