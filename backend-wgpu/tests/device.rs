//! Device-level checks of the buffers and the error paths. Under `CI=true` a missing adapter
//! fails; elsewhere these tests print `SKIP: no GPU adapter (…)` and return.

use spindrift_core::capture::{Capture, CaptureParams};
use spindrift_core::traits::{Backend, ImageStages, Regression};
use spindrift_core::{Dims, ErrorKind, EMPTY};
use spindrift_wgpu::WgpuBackend;
use std::sync::OnceLock;

fn gpu() -> Option<&'static WgpuBackend> {
    static GPU: OnceLock<Option<WgpuBackend>> = OnceLock::new();
    GPU.get_or_init(|| match WgpuBackend::new() {
        Ok(b) => Some(b),
        Err(e) if e.is_no_adapter() && std::env::var("CI").as_deref() != Ok("true") => {
            eprintln!("SKIP: {e}");
            None
        }
        Err(e) => panic!("wgpu backend unavailable: {e}"),
    })
    .as_ref()
}

#[test]
fn adapter_has_a_name() {
    let Some(g) = gpu() else { return };
    let info = g.adapter_info();
    eprintln!(
        "adapter: {} ({:?}, {:?}, driver {} {})",
        info.name, info.device_type, info.backend, info.driver, info.driver_info
    );
    assert!(!g.name().trim().is_empty());
    assert_eq!(g.name(), info.name);
}

#[test]
fn buffers_round_trip_fill_and_copy() {
    let Some(g) = gpu() else { return };
    for len in [1usize, 3, 64, 1000, 70_001] {
        let data: Vec<f32> = (0..len).map(|i| i as f32 * 0.5 - 7.0).collect();
        let mut a = g.alloc(len).unwrap();
        assert_eq!(g.len(&a), len);
        let mut back = vec![1.0f32; len];
        g.download(&a, &mut back).unwrap();
        assert!(back.iter().all(|&v| v == 0.0), "alloc is zero-filled");
        g.upload(&mut a, &data).unwrap();
        g.download(&a, &mut back).unwrap();
        assert_eq!(back, data);
        let mut b = g.alloc(len).unwrap();
        g.copy(&a, &mut b).unwrap();
        g.fill(&mut a, EMPTY).unwrap();
        g.download(&b, &mut back).unwrap();
        assert_eq!(back, data);
        g.download(&a, &mut back).unwrap();
        assert!(back.iter().all(|&v| v == EMPTY));
    }
}

#[test]
fn wrong_lengths_and_parameters_are_typed_errors() {
    let Some(g) = gpu() else { return };
    let dims = Dims::new(4, 3);
    let a = g.alloc(12).unwrap();
    let mut short = g.alloc(11).unwrap();
    let e = g.guided_filter(dims, &a, 2, 0.01, &mut short).unwrap_err();
    assert_eq!(spindrift_core::Error::kind(&e), ErrorKind::Shape);
    let mut out = g.alloc(12).unwrap();
    let e = g.guided_filter(dims, &a, 2, -1.0, &mut out).unwrap_err();
    assert_eq!(spindrift_core::Error::kind(&e), ErrorKind::InvalidParameter);
    let e = g
        .logistic_moments(dims, &a, &a, &[1.0; 4], true, true)
        .unwrap_err();
    assert_eq!(spindrift_core::Error::kind(&e), ErrorKind::Shape);
    let mut host = vec![0.0; 5];
    let e = g.download(&a, &mut host).unwrap_err();
    assert_eq!(spindrift_core::Error::kind(&e), ErrorKind::Shape);
}

#[test]
fn guided_filter_of_a_constant_image_is_the_image() {
    let Some(g) = gpu() else { return };
    for (w, h) in [(1u32, 1u32), (1, 9), (17, 1), (40, 23)] {
        let dims = Dims::new(w, h);
        let n = dims.len();
        let mut a = g.alloc(n).unwrap();
        g.upload(&mut a, &vec![0.3f32; n]).unwrap();
        let mut q = g.alloc(n).unwrap();
        for eps in [0.0f32, 1e-30, 0.01, 1e6] {
            g.guided_filter(dims, &a, 3, eps, &mut q).unwrap();
            let mut out = vec![0.0; n];
            g.download(&q, &mut out).unwrap();
            assert!(out.iter().all(|&v| v == 0.3), "{w}x{h} eps {eps}: {out:?}");
        }
    }
}

/// A seeded cloud: positions over a 24×16 image of pixel 0.01 (some outside), velocities.
fn cloud(n: usize, seed: u64) -> (Vec<f32>, Vec<f32>) {
    let mut s = seed;
    let mut u = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 40) as f32) / (1u64 << 24) as f32
    };
    let mut pos = Vec::with_capacity(3 * n);
    let mut vel = Vec::with_capacity(3 * n);
    for _ in 0..n {
        pos.extend_from_slice(&[u() * 0.26 - 0.01, 0.3 + 0.4 * u(), u() * 0.18 - 0.01]);
        vel.extend_from_slice(&[u() * 4.0 - 2.0, u() * 4.0 - 2.0, u() * 4.0 - 2.0]);
    }
    (pos, vel)
}

fn capture_on(
    g: &WgpuBackend,
    p: &CaptureParams,
    pos: &[f32],
    vel: &[f32],
    active: &[f32],
) -> (Vec<f32>, Vec<f32>) {
    let up = |v: &[f32]| {
        let mut b = g.alloc(v.len()).unwrap();
        g.upload(&mut b, v).unwrap();
        b
    };
    let (pb, vb, ab) = (up(pos), up(vel), up(active));
    let px = p.dims().len();
    let mut d = g.alloc(px).unwrap();
    let mut v = g.alloc(3 * px).unwrap();
    g.capture_layer(p, &pb, &vb, &ab, &mut d, &mut v).unwrap();
    let mut dh = vec![0.0; px];
    let mut vh = vec![0.0; 3 * px];
    g.download(&d, &mut dh).unwrap();
    g.download(&v, &mut vh).unwrap();
    (dh, vh)
}

#[test]
fn capture_does_not_depend_on_the_particle_order() {
    // The velocity sums are exact fixed-point integers: reversing the particles (so every
    // atomic lands in another order) must give the same bits, depth and velocity.
    let Some(g) = gpu() else { return };
    let p = CaptureParams {
        width: 24,
        height: 16,
        pixel_size: 0.01,
        camera_y: 1.0,
        radius: 0.005,
        kernel_radius: 0.02,
    };
    let n = 4000;
    let (pos, vel) = cloud(n, 7);
    let active: Vec<f32> = (0..n).map(|i| (i % 7 != 0) as u32 as f32).collect();
    let (d1, v1) = capture_on(g, &p, &pos, &vel, &active);
    let rev3 = |v: &[f32]| -> Vec<f32> { v.chunks(3).rev().flatten().copied().collect() };
    let ra: Vec<f32> = active.iter().rev().copied().collect();
    let (d2, v2) = capture_on(g, &p, &rev3(&pos), &rev3(&vel), &ra);
    assert!(
        d1.iter().filter(|d| **d < 1e38).count() > 300,
        "the cloud covers the image"
    );
    assert!(v1.iter().any(|&v| v != 0.0));
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&d1), bits(&d2));
    assert_eq!(bits(&v1), bits(&v2));
}

#[test]
fn peel_counts_and_clears_flags() {
    let Some(g) = gpu() else { return };
    let p = CaptureParams {
        width: 24,
        height: 16,
        pixel_size: 0.01,
        camera_y: 1.0,
        radius: 0.005,
        kernel_radius: 0.02,
    };
    let n = 2000;
    let (pos, vel) = cloud(n, 11);
    let active = vec![1.0f32; n];
    let (d, _) = capture_on(g, &p, &pos, &vel, &active);
    let up = |v: &[f32]| {
        let mut b = g.alloc(v.len()).unwrap();
        g.upload(&mut b, v).unwrap();
        b
    };
    let (pb, db) = (up(&pos), up(&d));
    // λ = 0 peels at least the particle that set each pixel's depth, and leaves deeper ones.
    let mut ab = up(&active);
    let k = g.peel(&p, &pb, &db, 0.0, &mut ab).unwrap();
    let mut flags = vec![0.0; n];
    g.download(&ab, &mut flags).unwrap();
    let cleared = flags.iter().filter(|&&a| a == 0.0).count();
    assert_eq!(k, cleared);
    assert!(k > 0 && k < n, "{k} of {n}");
    assert!(flags.iter().all(|&a| a == 0.0 || a == 1.0));
    // Peeling again with λ = 0 peels nothing already peeled; λ = ∞ peels the rest.
    let k2 = g.peel(&p, &pb, &db, f32::INFINITY, &mut ab).unwrap();
    assert_eq!(k + k2, n);
    assert_eq!(g.peel(&p, &pb, &db, f32::INFINITY, &mut ab).unwrap(), 0);
    // A short depth buffer is a typed error.
    let short = g.alloc(p.dims().len() - 1).unwrap();
    let e = g.peel(&p, &pb, &short, 0.0, &mut ab).unwrap_err();
    assert_eq!(spindrift_core::Error::kind(&e), ErrorKind::Shape);
}

#[test]
fn seed_slots_draw_the_cores_numbers_and_check_their_inputs() {
    use spindrift_core::rng::uniform;
    use spindrift_core::seeding::{
        slot_counter, ProjectedGrid, SeedContext, SeedLayer, SeedParams,
    };
    use spindrift_wgpu::{SlotDecision, SLOT_FLOATS};
    let Some(g) = gpu() else { return };
    let dims = Dims::new(5, 3);
    let n = dims.len();
    let grid = ProjectedGrid {
        dims,
        origin_x: 0.0,
        origin_z: 0.0,
        pixel_size: 0.01,
        camera_y: 1.0,
    };
    // No kinetic gate: the slots' bookkeeping, not the emission law, is under test.
    let params = SeedParams {
        speed_max: 0.0,
        ..SeedParams::default()
    };
    let mut ctx = SeedContext::new(&params, &grid, 0.01, 9.81, 7, 2, 0.01).unwrap();
    ctx.p_unit = 2.0; // every slot over fluid with y = 1 saturates
    let up = |v: &[f32]| {
        let mut b = g.alloc(v.len()).unwrap();
        g.upload(&mut b, v).unwrap();
        b
    };
    // Node 0 has no fluid; node 1 is still water; the rest emit at full criterion.
    let mut depth = vec![0.2f32; n];
    depth[0] = EMPTY;
    let mut y = vec![1.0f32; n];
    y[1] = 0.0;
    let (d, v, yb) = (up(&depth), up(&vec![0.5; 3 * n]), up(&y));
    let layers = [SeedLayer {
        depth_world: &d,
        velocity: &v,
        y: &yb,
    }];
    let slots = n * ctx.n_seed as usize;
    let mut out = g.alloc(SLOT_FLOATS * slots).unwrap();
    g.seed_slots(&ctx, &layers, &mut out).unwrap();
    let mut host = vec![0.0; SLOT_FLOATS * slots];
    g.download(&out, &mut host).unwrap();
    for (k, f) in host.chunks_exact(SLOT_FLOATS).enumerate() {
        let s = SlotDecision::from_floats(f);
        let (node, slot) = (k / ctx.n_seed as usize, k % ctx.n_seed as usize);
        assert_eq!(s.drawn, node >= 2, "slot {k}");
        if node >= 2 {
            let u = uniform(slot_counter(7, 2, node as u32, slot as u32, 0));
            assert_eq!(s.u.to_bits(), u.to_bits());
            assert!(s.candidate && s.saturated && s.p == 2.0);
            assert_eq!(s.fluid_velocity, [0.5; 3]);
        }
    }
    // Nothing is drawn without emission; a short layer is a typed error.
    ctx.p_unit = 0.0;
    g.seed_slots(&ctx, &layers, &mut out).unwrap();
    g.download(&out, &mut host).unwrap();
    assert!(host.iter().all(|&x| x == 0.0));
    let short = up(&vec![0.0; n - 1]);
    let bad = [SeedLayer {
        depth_world: &short,
        velocity: &v,
        y: &yb,
    }];
    let e = g.seed_slots(&ctx, &bad, &mut out).unwrap_err();
    assert_eq!(spindrift_core::Error::kind(&e), ErrorKind::Shape);
}

#[test]
fn capture_frame_is_the_chain_of_trait_calls_in_one_submission() {
    let Some(g) = gpu() else { return };
    let p = CaptureParams {
        width: 24,
        height: 16,
        pixel_size: 0.01,
        camera_y: 1.0,
        radius: 0.005,
        kernel_radius: 0.02,
    };
    let n = 3000;
    let (pos, vel) = cloud(n, 5);
    let up = |v: &[f32]| {
        let mut b = g.alloc(v.len()).unwrap();
        g.upload(&mut b, v).unwrap();
        b
    };
    let (pb, vb) = (up(&pos), up(&vel));
    let px = p.dims().len();
    let layers = 4;
    let lambda = 0.01;
    // The chain of trait calls.
    let mut act = up(&vec![1.0; n]);
    let (mut want_d, mut want_v, mut want_k) = (Vec::new(), Vec::new(), Vec::new());
    for l in 0..layers {
        let mut d = g.alloc(px).unwrap();
        let mut v = g.alloc(3 * px).unwrap();
        g.capture_layer(&p, &pb, &vb, &act, &mut d, &mut v).unwrap();
        if l + 1 < layers {
            want_k.push(g.peel(&p, &pb, &d, lambda, &mut act).unwrap());
        }
        let (mut dh, mut vh) = (vec![0.0; px], vec![0.0; 3 * px]);
        g.download(&d, &mut dh).unwrap();
        g.download(&v, &mut vh).unwrap();
        want_d.push(dh);
        want_v.push(vh);
    }
    let mut want_a = vec![0.0; n];
    g.download(&act, &mut want_a).unwrap();
    // One submission.
    let mut act = up(&vec![1.0; n]);
    let mut ds: Vec<_> = (0..layers).map(|_| g.alloc(px).unwrap()).collect();
    let mut vs: Vec<_> = (0..layers).map(|_| g.alloc(3 * px).unwrap()).collect();
    let mut k = vec![usize::MAX; layers];
    g.capture_frame(&p, &pos, &vel, lambda, &mut act, &mut ds, &mut vs, &mut k)
        .unwrap();
    assert!(want_k.iter().all(|&k| k > 0), "{want_k:?}");
    want_k.push(0);
    assert_eq!(k, want_k);
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for l in 0..layers {
        let (mut dh, mut vh) = (vec![0.0; px], vec![0.0; 3 * px]);
        g.download(&ds[l], &mut dh).unwrap();
        g.download(&vs[l], &mut vh).unwrap();
        assert_eq!(bits(&dh), bits(&want_d[l]), "depth of layer {l}");
        assert_eq!(bits(&vh), bits(&want_v[l]), "velocity of layer {l}");
    }
    let mut a = vec![0.0; n];
    g.download(&act, &mut a).unwrap();
    assert_eq!(a, want_a);
    // Mismatched layer counts are a typed error.
    let e = g
        .capture_frame(
            &p,
            &pos,
            &vel,
            lambda,
            &mut act,
            &mut ds,
            &mut vs[..2],
            &mut k,
        )
        .unwrap_err();
    assert_eq!(spindrift_core::Error::kind(&e), ErrorKind::Shape);
}
