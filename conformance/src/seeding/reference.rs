//! The float64 reference of the seeding decisions: per (node, slot) the gate, the air gap,
//! the column interpolation and the acceptance threshold in float64, with the band of the
//! float32 evaluation's rounding around it.

use super::SeedCase;
use crate::U32;
use spindrift_core::rng::uniform;
use spindrift_core::seeding::{column_may_emit, draw, slot_counter, Column};

/// The float64 evaluation of one drawn slot: (threshold p·max e_c, its error band, and the
/// payload with a per-element error scale).
pub struct Slot64 {
    /// `p·max e_c` in float64.
    pub threshold: f64,
    /// Half-width of the float32 evaluation's error around it.
    pub band: f64,
    /// Position, velocity, fluid velocity (float64).
    pub payload: [f64; 9],
    /// Their error scales.
    pub scale: [f64; 9],
}

/// The float64 seeding of slot `slot` at `node` from the float32 inputs (column gathered as
/// the core does); `None` where the core draws nothing.
pub fn reference_slot(c: &SeedCase, node: usize, slot: u32) -> Option<Slot64> {
    let ctx = &c.ctx;
    let views = c.views();
    if !column_may_emit(node, &views, ctx.y_min) {
        return None;
    }
    let col = Column::gather(node, &views);
    let n = col.layers;
    let r = |k| uniform(slot_counter(ctx.seed, ctx.step, node as u32, slot, k)) as f64;
    let dep: Vec<f64> = col.depth[..n].iter().map(|&d| d as f64).collect();
    let ys: Vec<f64> = col.y[..n].iter().map(|&y| y as f64).collect();
    let (top, bottom) = (dep[0], dep[n - 1] + ctx.pad as f64);
    let d = top + (bottom - top) * r(draw::DEPTH);
    // interpolate_column and lerp_weights in float64; `slope` is |dy/dd| on the interval.
    let (mut a, mut b, mut t, mut slope, mut span_mag) = (n - 1, n - 1, 0.0f64, 0.0f64, 0.0f64);
    if d <= dep[0] {
        (a, b) = (0, 0);
    } else {
        for l in 1..n {
            if d <= dep[l] {
                let span = dep[l] - dep[l - 1];
                t = if span > 0.0 {
                    ((d - dep[l - 1]) / span).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                if span > 0.0 {
                    slope = 1.0 / span;
                }
                span_mag = d.abs() + dep[l].abs() + dep[l - 1].abs();
                (a, b) = (l - 1, l);
                break;
            }
        }
    }
    let y = ys[a] + (ys[b] - ys[a]) * t;
    let y_min = ctx.y_min as f64;
    let rho = ((y - y_min) / (1.0 - y_min)).clamp(0.0, 1.0);
    let pu = ctx.p_unit as f64 * ctx.max_emission_scale as f64;
    let va = col.velocity[a].to_array().map(|x| x as f64);
    let vb = col.velocity[b].to_array().map(|x| x as f64);
    let vf: [f64; 3] = std::array::from_fn(|k| va[k] + (vb[k] - va[k]) * t);
    // The kinetic gate, linear in |v_f|², and the air-gap rule (core::seeding::seed_slot).
    let (lo2, inv) = (ctx.gate_lo2 as f64, ctx.gate_inv_span as f64);
    let v2: f64 = vf.iter().map(|v| v * v).sum();
    let kappa = if inv > 0.0 {
        ((v2 - lo2) * inv).clamp(0.0, 1.0)
    } else {
        1.0
    };
    let gap = d - dep[a];
    let gmax = ctx.max_gap as f64;
    let gap_round = 8.0 * U32 * (d.abs() + dep[a].abs() + gmax);
    let in_air = gap > gmax;
    let threshold = if in_air { 0.0 } else { pu * rho * kappa };
    // Float32 error: a few roundings on p, on y's parts, and the error of d (u·|d|) times
    // the interpolation's slope; divided by the ramp's 1 − y_min; the gate's roundings on
    // |v|² (and v's own interpolation); the whole p where d is within rounding of the gap.
    let dy = (ys[b] - ys[a]).abs() * slope * span_mag;
    let vmag: f64 = (0..3).map(|k| va[k].abs() + vb[k].abs()).sum();
    let gate_band = if inv > 0.0 {
        (vmag * vmag + lo2) * inv
    } else {
        0.0
    };
    let mut band = 8.0
        * U32
        * (threshold + pu * (1.0 + y.abs() + y_min + dy) / (1.0 - y_min) + pu * rho * gate_band);
    if (gap - gmax).abs() <= gap_round {
        band = band.max(pu);
    }
    let w = ctx.grid.dims.width as usize;
    let s = ctx.grid.pixel_size as f64;
    let (i, j) = ((node % w) as f64, (node / w) as f64);
    let jit = ctx.jitter as f64;
    let vj: [f64; 3] =
        std::array::from_fn(|k| vf[k] + jit * (2.0 * r(draw::JITTER + k as u32) - 1.0));
    let pos = [
        ctx.grid.origin_x as f64 + (i + r(draw::FOOT_X)) * s,
        ctx.grid.camera_y as f64 - d,
        ctx.grid.origin_z as f64 + (j + r(draw::FOOT_Z)) * s,
    ];
    let pscale = [
        (ctx.grid.origin_x as f64).abs() + (i + 1.0) * s,
        (ctx.grid.camera_y as f64).abs() + d.abs(),
        (ctx.grid.origin_z as f64).abs() + (j + 1.0) * s,
    ];
    let vs: [f64; 3] =
        std::array::from_fn(|k| (va[k].abs() + vb[k].abs()) * (1.0 + dy.max(slope * span_mag)));
    Some(Slot64 {
        threshold,
        band,
        payload: [
            pos[0], pos[1], pos[2], vj[0], vj[1], vj[2], vf[0], vf[1], vf[2],
        ],
        scale: [
            pscale[0],
            pscale[1],
            pscale[2],
            vs[0] + jit,
            vs[1] + jit,
            vs[2] + jit,
            vs[0],
            vs[1],
            vs[2],
        ],
    })
}
