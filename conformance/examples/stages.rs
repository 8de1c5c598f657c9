//! Per-stage timings at the paper's 288×144 depth buffer: median wall time of each kernel
//! on the CPU backend and (with `--features wgpu`) on the wgpu adapter, including the wait
//! for the GPU to finish — the analysis stages, depth capture and peeling of a fluid-like
//! cloud (d_p = pixel side), and the seeding decisions of one step.
//!
//! `cargo run --release -p spindrift-conformance --features wgpu --example stages [-- N]`

use spindrift_conformance::capture::fluid;
use spindrift_conformance::cases::{depth_like, layers, Rng};
use spindrift_core::analysis::Analyzer;
use spindrift_core::capture::{Capture, CaptureParams};
use spindrift_core::level::LevelScales;
use spindrift_core::regression::YUpdate;
use spindrift_core::surface::FeatureScales;
use spindrift_core::traits::{AnalysisBackend, Backend};
use spindrift_core::{AnalysisParams, Dims, SceneScales};
use std::time::Instant;

const DIMS: Dims = Dims::new(288, 144);

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Times `f` (after 2 warm-up calls) `n` times; `sync` waits for the backend.
fn time<E>(
    n: usize,
    mut f: impl FnMut() -> Result<(), E>,
    sync: &dyn Fn() -> Result<(), E>,
) -> Result<f64, E> {
    for _ in 0..2 {
        f()?;
    }
    sync()?;
    let mut t = Vec::with_capacity(n);
    for _ in 0..n {
        let s = Instant::now();
        f()?;
        sync()?;
        t.push(s.elapsed().as_secs_f64() * 1e6);
    }
    Ok(median(t))
}

fn upload<B: Backend>(b: &B, v: &[f32]) -> Result<B::Buffer, B::Error> {
    let mut buf = b.alloc(v.len())?;
    b.upload(&mut buf, v)?;
    Ok(buf)
}

/// Median microseconds per stage on one backend.
fn stages<B: AnalysisBackend + Capture>(
    b: &B,
    n: usize,
    sync: &dyn Fn() -> Result<(), B::Error>,
) -> Result<Vec<(String, f64)>, B::Error> {
    let np = DIMS.len();
    let mut out = Vec::new();
    let depth = upload(b, &depth_like(DIMS, 1))?;
    let mut q = [b.alloc(np)?, b.alloc(np)?, b.alloc(np)?];
    for (k, r) in [2u32, 5, 7].into_iter().enumerate() {
        let t = time(
            n,
            || b.guided_filter(DIMS, &depth, r, 0.01, &mut q[k]),
            sync,
        )?;
        out.push((format!("guided_filter r={r}"), t));
    }
    let mut rng = Rng::new(5, 0);
    let vel: Vec<f32> = (0..4 * np)
        .map(|i| {
            if i % 4 == 3 {
                1.0
            } else {
                rng.range(-1.0, 1.0)
            }
        })
        .collect();
    let (v0, v1) = (
        upload(b, &vel)?,
        upload(b, &vel.iter().rev().copied().collect::<Vec<_>>())?,
    );
    let fs = FeatureScales::from(&SceneScales::new(0.0078, 0.0052, 1.0));
    let mut feats = b.alloc(4 * np)?;
    let t = time(
        n,
        || {
            b.surface_features(
                DIMS,
                &depth,
                [&q[0], &q[1], &q[2]],
                Some((&v0, &v1)),
                &fs,
                &mut feats,
            )
        },
        sync,
    )?;
    out.push(("surface_features".into(), t));
    let ls = layers(DIMS, 4, 3, 0.03, 0.1);
    let lb: Vec<B::Buffer> = ls.iter().map(|d| upload(b, d)).collect::<Result<_, _>>()?;
    let lr: Vec<&B::Buffer> = lb.iter().collect();
    let vr = [&v0, &v1, &v0, &v1];
    let sc = LevelScales {
        depth_scale: 1.0,
        particle_diameter: 0.0078,
        lambda: 0.0234,
        inv_v_ref: 3.6,
    };
    let mut level = b.alloc(4 * np)?;
    let t = time(
        n,
        || b.level_features(DIMS, 2, &lr, Some(&vr), &sc, &mut level),
        sync,
    )?;
    out.push(("level_features (4 layers)".into(), t));
    let y1 = upload(b, &(0..np).map(|_| rng.u()).collect::<Vec<_>>())?;
    let y2 = upload(b, &(0..np).map(|_| rng.u()).collect::<Vec<_>>())?;
    let mut y = b.alloc(np)?;
    let t = time(
        n,
        || b.blend(DIMS, 2, &y1, Some((&y2, &level)), [0.7, 0.3], &mut y),
        sync,
    )?;
    out.push(("blend".into(), t));
    let t = time(
        n,
        || {
            b.logistic_moments(DIMS, &feats, &y1, &[0.5, 0.2, -0.1, 1.0], true, true)
                .map(|_| ())
        },
        sync,
    )?;
    out.push(("logistic_moments (+hessian, read-back)".into(), t));
    let t = time(
        n,
        || {
            b.update_y(
                DIMS,
                &feats,
                &y2,
                &[0.5, 0.2, -0.1, 1.0],
                true,
                YUpdate::Exact { inv_two_mu: 0.1 },
                &mut y,
            )
            .map(|_| ())
        },
        sync,
    )?;
    out.push(("update_y (read-back of max |dy|)".into(), t));
    // One layer's whole analysis per frame (3 filters, features, Newton solve).
    let scales = SceneScales::new(0.0078, 0.0052, 1.0);
    let mut an = Analyzer::new(b, DIMS, 1, AnalysisParams::default(), scales)?;
    let mut scratch = vec![0.0f32; 4 * np];
    let mut k = 0u32;
    let t = time(
        n,
        || {
            let d: Vec<f32> = depth_like(DIMS, 10 + k % 4);
            k += 1;
            let v3: Vec<f32> = (0..3 * np).map(|i| vel[4 * (i / 3) + i % 3]).collect();
            an.set_layer(b, 0, &d, Some(&v3), &mut scratch)?;
            an.analyze_layer(b, 0)?;
            an.end_frame(b)
        },
        sync,
    )?;
    out.push(("analyze_layer (frame, newton)".into(), t));
    // Depth capture and peeling of a fluid-like cloud (d_p = pixel side).
    let s = 1.5 / 288.0;
    let cp = CaptureParams::new(1.5, 0.75, 1.0, s, s, 2.0 * s).map_err(B::Error::from)?;
    let c = fluid("bench", cp, 1);
    let pos = upload(b, &c.positions)?;
    let cvel = upload(b, &c.velocities)?;
    let act = upload(b, &c.active)?;
    let mut cd = b.alloc(np)?;
    let mut cv = b.alloc(3 * np)?;
    let t = time(
        n,
        || b.capture_layer(&cp, &pos, &cvel, &act, &mut cd, &mut cv),
        sync,
    )?;
    out.push((format!("capture_layer ({} particles)", c.len()), t));
    let mut flags = b.alloc(c.len())?;
    let t = time(
        n,
        || {
            b.copy(&act, &mut flags)?;
            b.peel(&cp, &pos, &cd, 2.0 * s, &mut flags).map(|_| ())
        },
        sync,
    )?;
    out.push(("peel (+ copy of the flags, read-back)".into(), t));
    Ok(out)
}

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(20);
    let mut columns: Vec<(String, Vec<(String, f64)>)> = Vec::new();
    // The GPU first: on a software adapter (lavapipe) the CPU backend's rayon workers,
    // once started, compete with the device's threads for the same cores.
    #[cfg(feature = "wgpu")]
    match spindrift_wgpu::WgpuBackend::new() {
        Ok(g) => match stages(&g, n, &|| g.wait()) {
            Ok(t) => columns.push((g.name().to_string(), t)),
            Err(e) => eprintln!("error: {e}"),
        },
        Err(e) => eprintln!("SKIP: {e}"),
    }
    // Seeding decisions (288×144, 4 layers, 4 slots per node): the wgpu kernel, and the
    // core's per-slot evaluation on the host (one thread, the loop the CPU backend runs per
    // row before classifying; no CPU-backend stage computes the decisions alone).
    let seed_case = spindrift_conformance::seeding::seed_cases().swap_remove(0);
    let host_us = median(
        (0..n)
            .map(|_| {
                let s = Instant::now();
                std::hint::black_box(spindrift_conformance::seeding::host_slots(&seed_case));
                s.elapsed().as_secs_f64() * 1e6
            })
            .collect(),
    );
    #[cfg(feature = "wgpu")]
    if let Ok(g) = spindrift_wgpu::WgpuBackend::new() {
        if let Err(e) = seed_timing(&g, &seed_case, n, host_us) {
            eprintln!("error: {e}");
        }
        if let Err(e) = frame_timing(&g, n) {
            eprintln!("error: {e}");
        }
    }
    #[cfg(not(feature = "wgpu"))]
    println!("seed slots ({}): host {host_us:.0} µs", seed_case.name);
    let cpu = spindrift_cpu::CpuBackend::new();
    match stages(&cpu, n, &|| Ok(())) {
        Ok(c) => columns.insert(0, ("cpu".to_string(), c)),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
    println!("{}x{}, median of {n} (µs)", DIMS.width, DIMS.height);
    print!("{:<40}", "stage");
    for (name, _) in &columns {
        print!(" {:>14}", name.split_whitespace().next().unwrap_or(name));
    }
    println!();
    for (i, (stage, _)) in columns[0].1.iter().enumerate() {
        print!("{stage:<40}");
        for (_, col) in &columns {
            print!(" {:>14.0}", col[i].1);
        }
        println!();
    }
}

#[cfg(feature = "wgpu")]
fn seed_timing(
    g: &spindrift_wgpu::WgpuBackend,
    c: &spindrift_conformance::seeding::SeedCase,
    n: usize,
    host_us: f64,
) -> Result<(), spindrift_wgpu::WgpuError> {
    use spindrift_core::seeding::SeedLayer;
    let bufs = c
        .layers
        .iter()
        .map(|(d, v, y)| Ok((upload(g, d)?, upload(g, v)?, upload(g, y)?)))
        .collect::<Result<Vec<_>, spindrift_wgpu::WgpuError>>()?;
    let layers: Vec<SeedLayer<'_, _>> = bufs
        .iter()
        .map(|(d, v, y)| SeedLayer {
            depth_world: d,
            velocity: v,
            y,
        })
        .collect();
    let mut out = g.alloc(spindrift_wgpu::SLOT_FLOATS * c.slots())?;
    let t = time(n, || g.seed_slots(&c.ctx, &layers, &mut out), &|| g.wait())?;
    println!(
        "seed slots ({}, {} slots): {} {t:.0} µs, host core loop (1 thread) {host_us:.0} µs",
        c.name,
        c.slots(),
        g.name().split_whitespace().next().unwrap_or("gpu")
    );
    Ok(())
}

/// A frame's capture of 4 layers: `Capture::capture_frame` on the GPU (one submission) against the
/// CPU's `capture_frame`, same cloud as the per-layer rows.
#[cfg(feature = "wgpu")]
fn frame_timing(
    g: &spindrift_wgpu::WgpuBackend,
    n: usize,
) -> Result<(), spindrift_wgpu::WgpuError> {
    let s = 1.5 / 288.0;
    let cp = CaptureParams::new(1.5, 0.75, 1.0, s, s, 2.0 * s)?;
    let c = fluid("bench", cp, 1);
    let np = DIMS.len();
    let ones = upload(g, &c.active)?;
    let mut act = g.alloc(c.len())?;
    let mut ds: Vec<_> = (0..4).map(|_| g.alloc(np)).collect::<Result<_, _>>()?;
    let mut vs: Vec<_> = (0..4).map(|_| g.alloc(3 * np)).collect::<Result<_, _>>()?;
    let t = time(
        n,
        || {
            g.copy(&ones, &mut act)?;
            let mut k = [0; 4];
            g.capture_frame(
                &cp,
                &c.positions,
                &c.velocities,
                2.0 * s,
                &mut act,
                &mut ds,
                &mut vs,
                &mut k,
            )
        },
        &|| g.wait(),
    )?;
    let p3: Vec<[f32; 3]> = c.positions.chunks(3).map(|v| [v[0], v[1], v[2]]).collect();
    let v3: Vec<[f32; 3]> = c.velocities.chunks(3).map(|v| [v[0], v[1], v[2]]).collect();
    let mut scratch = spindrift_cpu::capture::CaptureScratch::default();
    let mut flags = Vec::new();
    let cpu_us = median(
        (0..n)
            .map(|_| {
                let st = Instant::now();
                std::hint::black_box(spindrift_cpu::capture::capture_frame(
                    &cp,
                    &p3,
                    &v3,
                    4,
                    2.0 * s,
                    &mut scratch,
                    &mut flags,
                ));
                st.elapsed().as_secs_f64() * 1e6
            })
            .collect(),
    );
    println!(
        "capture frame (4 layers, {} particles): {} {t:.0} µs, cpu capture_frame {cpu_us:.0} µs",
        c.len(),
        g.name().split_whitespace().next().unwrap_or("gpu")
    );
    Ok(())
}
