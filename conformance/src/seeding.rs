//! Seeding decisions of the diffuse particles (`spindrift_core::seeding`): per (node, slot)
//! the counter-based draws, the column interpolation and the acceptance test
//! `u < p·max e_c`, on a backend against the host evaluation of the core (what the CPU
//! backend's `seed_nodes` runs) and against the float64 decision.
//!
//! Identical draws give identical decisions except where `u` lies within rounding of the
//! threshold `p·max e_c`: the float64 threshold is bracketed by a band of the float32
//! evaluation's error ([`Slot64::band`], from [`reference_slot`]); a decision that differs
//! inside the band is counted and reported, one that differs outside fails. The candidates' positions and
//! velocities are compared like any stage (stage `seed_candidates`).
//!
//! The float64 reference (gate, air gap, rounding bands) is in `seeding/reference.rs`; this
//! file holds the cases and the suite functions.

use crate::cases::{layers, Rng};
use crate::compare::{compare, Stats, Want};
use crate::suite::{Outcome, SuiteError, SuiteResult};
use crate::tolerance;
use spindrift_core::image::is_fluid;
use spindrift_core::level::MAX_LAYERS;
use spindrift_core::rng::uniform;
use spindrift_core::seeding::{
    column_may_emit, draw, seed_slot, slot_counter, slot_probability, Column, LayerView,
    ProjectedGrid, SeedContext, SeedParams,
};
use spindrift_core::{Dims, EMPTY};

mod reference;

pub use reference::{reference_slot, Slot64};

/// One seeding step: the context and the layers (world depth, 3-float velocity, y).
#[derive(Clone, Debug)]
pub struct SeedCase {
    /// What it exercises.
    pub name: String,
    /// The step's context.
    pub ctx: SeedContext,
    /// Per layer: (world depth, velocity, y).
    pub layers: Vec<(Vec<f32>, Vec<f32>, Vec<f32>)>,
}

impl SeedCase {
    /// The layers as host views.
    pub fn views(&self) -> Vec<LayerView<'_>> {
        self.layers
            .iter()
            .map(|(d, v, y)| LayerView {
                depth_world: d.as_slice(),
                velocity: v.as_slice(),
                y: y.as_slice(),
            })
            .collect()
    }
    /// Slots of the step (`nodes·n_seed`).
    pub fn slots(&self) -> usize {
        self.ctx.grid.dims.len() * self.ctx.n_seed as usize
    }
}

/// What a backend decided for one (node, slot) (the fields of `spindrift_wgpu::SlotDecision`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SlotRecord {
    /// Drawn at all (fluid, not still water).
    pub drawn: bool,
    /// `u < p·max e_c`.
    pub candidate: bool,
    /// The acceptance uniform.
    pub u: f32,
    /// `p_unit·ρ(y_All(d))` (0 where not drawn).
    pub p: f32,
    /// Position, velocity, fluid velocity of a candidate (0 otherwise).
    pub payload: [f32; 9],
}

const G: f32 = 9.81;

fn case(
    name: &str,
    dims: Dims,
    n_layers: usize,
    seed: u32,
    params: SeedParams,
    dt_factor: f32,
    world: f32,
) -> SeedCase {
    let dp = world * 0.0052;
    let grid = ProjectedGrid {
        dims,
        origin_x: -0.25 * world,
        origin_z: 0.1 * world,
        pixel_size: dp,
        camera_y: world,
    };
    let dt_max = params.max_invariant_dt(dp, G);
    // Zero rate: any step (nothing is emitted).
    let dt = if dt_max.is_finite() {
        dt_max * dt_factor
    } else {
        0.01
    };
    let ctx = SeedContext::new(&params, &grid, dp, G, seed, 3 + seed, dt)
        .unwrap_or_else(|e| panic!("seed case `{name}`: {e}"));
    let ds = layers(dims, n_layers, seed, 0.02, 0.15);
    let mut r = Rng::new(seed, 60);
    let n = dims.len();
    let layers = ds
        .into_iter()
        .map(|d| {
            let d: Vec<f32> = d
                .iter()
                .map(|&v| if v < 1e38 { v * world } else { EMPTY })
                .collect();
            let v: Vec<f32> = (0..3 * n).map(|_| r.range(-2.0, 2.0)).collect();
            // y: mostly still water, patches of breaking surface.
            let y: Vec<f32> = (0..n)
                .map(|_| {
                    let u = r.u();
                    if u < 0.5 {
                        0.05 * r.u()
                    } else {
                        r.u()
                    }
                })
                .collect();
            (d, v, y)
        })
        .collect();
    SeedCase {
        name: name.to_string(),
        ctx,
        layers,
    }
}

/// The seeding cases: seeded layers (1 to 8) with patches of breaking surface, per-class
/// emission scales, saturated steps, layers a few ULPs apart (an ill-conditioned
/// interpolation), NaN criteria and velocities, a scene of size 1e6, zero rate.
pub fn seed_cases() -> Vec<SeedCase> {
    let def = SeedParams::default();
    let classes = SeedParams {
        emission_scale: [1.0, 0.5, 2.0],
        n_seed: 6,
        ..def
    };
    let mut v = vec![
        case("4 layers 288x144", Dims::new(288, 144), 4, 1, def, 0.5, 1.0),
        case("1 layer 64x40", Dims::new(64, 40), 1, 2, def, 0.9, 1.0),
        case(
            "8 layers, class scales",
            Dims::new(48, 32),
            MAX_LAYERS,
            3,
            classes,
            0.7,
            1.0,
        ),
        case("saturated step", Dims::new(40, 24), 3, 4, def, 4.0, 1.0),
        case("scene size 1e6", Dims::new(64, 32), 3, 5, def, 0.5, 1.0e6),
        case(
            "zero rate",
            Dims::new(16, 8),
            2,
            6,
            SeedParams { rate: 0.0, ..def },
            0.5,
            1.0,
        ),
        case(
            "1x1 grid",
            Dims::new(1, 1),
            2,
            7,
            SeedParams { n_seed: 64, ..def },
            0.9,
            1.0,
        ),
    ];
    // Layers a few ULPs apart: t = (d − d_prev)/span is ill-conditioned.
    let mut close = case("layers ULPs apart", Dims::new(64, 40), 3, 8, def, 0.9, 1.0);
    let top = close.layers[0].0.clone();
    for (k, layer) in close.layers.iter_mut().enumerate().skip(1) {
        for (d, &t) in layer.0.iter_mut().zip(&top) {
            if is_fluid(t) {
                *d = f32::from_bits(t.to_bits() + 3 * k as u32);
            }
        }
    }
    v.push(close);
    // The criterion at the threshold: one layer, one slot, p_unit = 1, and each node's y set
    // so that ρ(y) is its slot's u up to the rounding of (y − y_min)/(1 − y_min): about
    // half the float32 decisions fall on either side of the float64 one.
    let mut edge = case(
        "y at the threshold",
        Dims::new(64, 40),
        1,
        10,
        SeedParams { n_seed: 1, ..def },
        0.5,
        1.0,
    );
    edge.ctx.p_unit = 1.0;
    let ctx = edge.ctx;
    for (node, y) in edge.layers[0].2.iter_mut().enumerate() {
        let u = uniform(slot_counter(
            ctx.seed,
            ctx.step,
            node as u32,
            0,
            draw::ACCEPT,
        ));
        *y = ctx.y_min + u * (1.0 - ctx.y_min);
    }
    v.push(edge);
    let mut nan = case(
        "NaN criteria and velocities",
        Dims::new(32, 24),
        2,
        9,
        def,
        0.9,
        1.0,
    );
    for (k, x) in nan.layers[0].2.iter_mut().enumerate() {
        if k % 5 == 0 {
            *x = f32::NAN;
        }
    }
    for (k, x) in nan.layers[1].1.iter_mut().enumerate() {
        if k % 7 == 0 {
            *x = f32::INFINITY;
        }
    }
    v.push(nan);
    v
}

/// The host evaluation of the core, slot by slot, as the CPU backend's `seed_nodes` runs
/// it (no draw when there are no layers, `n_seed = 0` or `p_unit ≤ 0`).
pub fn host_slots(c: &SeedCase) -> Vec<SlotRecord> {
    let ctx = &c.ctx;
    let views = c.views();
    let mut out = vec![SlotRecord::default(); c.slots()];
    if views.is_empty() || ctx.n_seed == 0 || ctx.p_unit.is_nan() || ctx.p_unit <= 0.0 {
        return out;
    }
    for node in 0..ctx.grid.dims.len() {
        if !column_may_emit(node, &views, ctx.y_min) {
            continue;
        }
        let col = Column::gather(node, &views);
        for slot in 0..ctx.n_seed {
            let (cand, _) = seed_slot(ctx, node as u32, &col, slot);
            // seed_slot's draws and p, for rejected slots too.
            let r = |k| uniform(slot_counter(ctx.seed, ctx.step, node as u32, slot, k));
            let top = col.depth[0];
            let bottom = col.depth[col.layers - 1] + ctx.pad;
            let d = top + (bottom - top) * r(draw::DEPTH);
            let p = slot_probability(ctx, &col, d);
            let rec = &mut out[node * ctx.n_seed as usize + slot as usize];
            rec.drawn = true;
            rec.u = r(draw::ACCEPT);
            rec.p = p;
            if let Some(cd) = cand {
                assert_eq!(
                    cd.p.to_bits(),
                    p.to_bits(),
                    "host p differs from seed_slot's"
                );
                rec.candidate = true;
                let (x, v, f) = (cd.position, cd.velocity, cd.fluid_velocity);
                rec.payload = [x.x, x.y, x.z, v.x, v.y, v.z, f.x, f.y, f.z];
            }
        }
    }
    out
}

/// Decision counts, reported in the outcome's note.
#[derive(Default)]
struct Counts {
    slots: usize,
    drawn: usize,
    candidates: usize,
    differ: usize,
    differ_in_band: usize,
    in_band: usize,
}

fn acc(stats: &mut Stats, worst: &mut String, s: Stats, case: &str) {
    let failing = s.failures + s.sentinel_mismatches > 0;
    if s.worst.is_some() && (worst.is_empty() || failing || s.max_abs > stats.max_abs) {
        *worst = case.to_string();
    }
    stats.merge(&s);
}

fn outcome(
    stage: &'static str,
    backend: &str,
    against: &'static str,
    s: Stats,
    worst: String,
    note: String,
) -> Outcome {
    Outcome {
        stage,
        backend: backend.to_string(),
        against,
        stats: s,
        worst_case: worst,
        tol: tolerance(stage),
        note,
    }
}

/// `seeding`: the decisions (`seed_decisions`) and candidates (`seed_candidates`) of every
/// case of [`seed_cases`] by `run` (a backend's per-slot evaluation, named `backend`),
/// against the float64 decision and, when `with_host`, against [`host_slots`] (the CPU
/// backend's evaluation).
pub fn seeding(
    backend: &str,
    run: &dyn Fn(&SeedCase) -> Result<Vec<SlotRecord>, SuiteError>,
    with_host: bool,
) -> SuiteResult {
    let (td, tc) = (tolerance("seed_decisions"), tolerance("seed_candidates"));
    let mut d_ref = (Stats::default(), String::new());
    let mut d_cpu = (Stats::default(), String::new());
    let mut c_ref = (Stats::default(), String::new());
    let mut c_cpu = (Stats::default(), String::new());
    let (mut n_ref, mut n_cpu) = (Counts::default(), Counts::default());
    for c in seed_cases() {
        let got = run(&c)?;
        if got.len() != c.slots() {
            return Err(SuiteError(format!(
                "seeding `{}`: {} slots, {} expected",
                c.name,
                got.len(),
                c.slots()
            )));
        }
        let host = with_host.then(|| host_slots(&c));
        let ns = c.ctx.n_seed as usize;
        let (mut g_flags, mut want_ref, mut want_cpu) = (Vec::new(), Vec::new(), Vec::new());
        let (mut g_pay, mut want_pay, mut g_pay_cpu, mut cpu_pay) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (k, g) in got.iter().enumerate() {
            let (node, slot) = (k / ns, (k % ns) as u32);
            n_ref.slots += 1;
            let live = !c.layers.is_empty() && c.ctx.p_unit > 0.0;
            let r = if live {
                reference_slot(&c, node, slot)
            } else {
                None
            };
            g_flags.push(g.drawn as u32 as f32 + g.candidate as u32 as f32);
            // Against float64: drawn must agree exactly; the decision within the band is
            // the backend's.
            let want_state = match &r {
                None => 0.0,
                Some(s) => {
                    n_ref.drawn += 1;
                    let dec = (g.u as f64) < s.threshold;
                    let in_band = ((g.u as f64) - s.threshold).abs() <= s.band;
                    n_ref.in_band += in_band as usize;
                    if dec != g.candidate {
                        n_ref.differ += 1;
                        n_ref.differ_in_band += in_band as usize;
                    }
                    let decided = if in_band { g.candidate } else { dec };
                    1.0 + decided as u32 as f32
                }
            };
            want_ref.push(Want::Value {
                v: want_state as f64,
                scale: 1.0,
            });
            n_ref.candidates += g.candidate as usize;
            if let (Some(s), true) = (&r, g.candidate) {
                if (g.u as f64) < s.threshold {
                    g_pay.extend_from_slice(&g.payload);
                    for e in 0..9 {
                        want_pay.push(Want::Value {
                            v: s.payload[e],
                            scale: s.scale[e],
                        });
                    }
                }
            }
            if let Some(h) = &host {
                let hs = &h[k];
                n_cpu.slots += 1;
                n_cpu.drawn += hs.drawn as usize;
                n_cpu.candidates += hs.candidate as usize;
                let mut state = hs.drawn as u32 as f32 + hs.candidate as u32 as f32;
                if hs.drawn && g.drawn && hs.candidate != g.candidate {
                    n_cpu.differ += 1;
                    // Within the band of the float64 threshold: the backend's call.
                    if let Some(s) = &r {
                        if ((g.u as f64) - s.threshold).abs() <= s.band {
                            n_cpu.differ_in_band += 1;
                            state = g_flags[k];
                        }
                    }
                }
                want_cpu.push(Want::Value {
                    v: state as f64,
                    scale: 1.0,
                });
                if hs.candidate && g.candidate {
                    g_pay_cpu.extend_from_slice(&g.payload);
                    // The float64 slot's error scales (a device may round divisions
                    // differently from the CPU).
                    for e in 0..9 {
                        cpu_pay.push(Want::Value {
                            v: hs.payload[e] as f64,
                            scale: r.as_ref().map_or(1.0, |s| s.scale[e]),
                        });
                    }
                }
                // The draws themselves are identical words.
                if hs.drawn && g.drawn && hs.u.to_bits() != g.u.to_bits() {
                    return Err(SuiteError(format!(
                        "seeding `{}` slot {k}: u {} vs the core's {}",
                        c.name, g.u, hs.u
                    )));
                }
            }
        }
        acc(
            &mut d_ref.0,
            &mut d_ref.1,
            compare(&g_flags, want_ref, &td),
            &c.name,
        );
        acc(
            &mut c_ref.0,
            &mut c_ref.1,
            compare(&g_pay, want_pay, &tc),
            &c.name,
        );
        if with_host {
            acc(
                &mut d_cpu.0,
                &mut d_cpu.1,
                compare(&g_flags, want_cpu, &td),
                &c.name,
            );
            acc(
                &mut c_cpu.0,
                &mut c_cpu.1,
                compare(&g_pay_cpu, cpu_pay, &tc),
                &c.name,
            );
        }
    }
    let note = |n: &Counts, what: &str| {
        format!(
            "{} slots, {} drawn, {} candidates; {} decisions differ from {what}, {} of them within \
             rounding of the threshold ({} draws lie that close)",
            n.slots, n.drawn, n.candidates, n.differ, n.differ_in_band, n_ref.in_band
        )
    };
    let mut out = vec![
        outcome(
            "seed_decisions",
            backend,
            "reference",
            d_ref.0,
            d_ref.1,
            note(&n_ref, "float64"),
        ),
        outcome(
            "seed_candidates",
            backend,
            "reference",
            c_ref.0,
            c_ref.1,
            String::new(),
        ),
    ];
    if with_host {
        let nc = note(&n_cpu, "the cpu");
        out.push(outcome(
            "seed_decisions",
            backend,
            "cpu",
            d_cpu.0,
            d_cpu.1,
            nc,
        ));
        out.push(outcome(
            "seed_candidates",
            backend,
            "cpu",
            c_cpu.0,
            c_cpu.1,
            String::new(),
        ));
    }
    Ok(out)
}

/// [`seeding`] of the host evaluation itself (the CPU backend's path) against float64.
pub fn seeding_cpu() -> SuiteResult {
    seeding("cpu", &|c| Ok(host_slots(c)), false)
}

/// [`seeding`] of the wgpu kernel `seed_slots`, against float64 and the CPU's path.
#[cfg(feature = "wgpu")]
pub fn seeding_wgpu(g: &spindrift_wgpu::WgpuBackend) -> SuiteResult {
    use spindrift_core::seeding::SeedLayer;
    use spindrift_core::traits::Backend;
    use spindrift_wgpu::{SlotDecision, SLOT_FLOATS};
    let e = |err: spindrift_wgpu::WgpuError| SuiteError(format!("seeding: {err}"));
    let run = |c: &SeedCase| -> Result<Vec<SlotRecord>, SuiteError> {
        let up = |v: &[f32]| -> Result<_, SuiteError> {
            let mut b = g.alloc(v.len()).map_err(e)?;
            g.upload(&mut b, v).map_err(e)?;
            Ok(b)
        };
        let bufs = c
            .layers
            .iter()
            .map(|(d, v, y)| Ok((up(d)?, up(v)?, up(y)?)))
            .collect::<Result<Vec<_>, SuiteError>>()?;
        let layers: Vec<SeedLayer<'_, spindrift_wgpu::WgpuBuffer>> = bufs
            .iter()
            .map(|(d, v, y)| SeedLayer {
                depth_world: d,
                velocity: v,
                y,
            })
            .collect();
        let mut out = g.alloc(SLOT_FLOATS * c.slots()).map_err(e)?;
        g.seed_slots(&c.ctx, &layers, &mut out).map_err(e)?;
        let mut host = vec![0.0f32; SLOT_FLOATS * c.slots()];
        g.download(&out, &mut host).map_err(e)?;
        Ok(host
            .chunks_exact(SLOT_FLOATS)
            .map(|f| {
                let s = SlotDecision::from_floats(f);
                let mut payload = [0.0; 9];
                payload[..3].copy_from_slice(&s.position);
                payload[3..6].copy_from_slice(&s.velocity);
                payload[6..].copy_from_slice(&s.fluid_velocity);
                SlotRecord {
                    drawn: s.drawn,
                    candidate: s.candidate,
                    u: s.u,
                    p: s.p,
                    payload,
                }
            })
            .collect())
    };
    seeding(g.name(), &run, true)
}
