//! Depth capture and peeling against a brute-force reference: every particle tested against
//! every pixel with the same per-pixel functions of `spindrift_core::capture`.

use spindrift_core::capture::{
    distance2, particle_depth, peel_test, sphere_depth, surface_point, velocity_weight, Capture,
    CaptureParams,
};
use spindrift_core::rng::{uniform, Counter};
use spindrift_core::traits::Backend;
use spindrift_core::EMPTY;
use spindrift_cpu::capture::{capture_frame, peel, CaptureScratch};
use spindrift_cpu::CpuBackend;

/// Velocity tolerance (velocities are in [−1, 1]): the splat sums a pixel's weights in bin
/// order, the reference in particle order; the means agree to a few ulps.
const VEL_TOL: f32 = 4.0 * f32::EPSILON;

fn draw(seed: u32, i: u32, k: u32) -> f32 {
    uniform(Counter {
        seed,
        frame: 99,
        node: i,
        index: k,
    })
}

/// A random particle set in a 1 × 0.6 × 0.7 box: a dense slab of "water" with a rough
/// surface plus scattered "spray", velocities in [−1, 1]³.
fn particles(seed: u32, n: u32) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let mut pos = Vec::new();
    let mut vel = Vec::new();
    for i in 0..n {
        let x = draw(seed, i, 0);
        let z = 0.7 * draw(seed, i, 2);
        let y = if i % 5 == 0 {
            0.6 * draw(seed, i, 1)
        } else {
            0.25 * draw(seed, i, 1) + 0.05 * (7.0 * x).sin() * (5.0 * z).cos()
        };
        pos.push([x, y.max(0.0), z]);
        vel.push([
            2.0 * draw(seed, i, 3) - 1.0,
            2.0 * draw(seed, i, 4) - 1.0,
            2.0 * draw(seed, i, 5) - 1.0,
        ]);
    }
    (pos, vel)
}

/// The reference: every active particle against every pixel.
fn brute_force(
    p: &CaptureParams,
    pos: &[[f32; 3]],
    vel: &[[f32; 3]],
    active: &[bool],
) -> (Vec<f32>, Vec<f32>) {
    let (w, h) = (p.width, p.height);
    let mut depth = vec![f32::INFINITY; (w * h) as usize];
    let mut v = vec![0.0f32; 3 * (w * h) as usize];
    for z in 0..h {
        for x in 0..w {
            let i = (z * w + x) as usize;
            let (px, pz) = p.pixel_centre(x, z);
            for (k, c) in pos.iter().enumerate() {
                if !active[k] {
                    continue;
                }
                if let Some(d) = sphere_depth(p.camera_y, px, pz, *c, p.radius) {
                    depth[i] = depth[i].min(d);
                }
            }
            if !depth[i].is_finite() {
                continue;
            }
            let s = surface_point(p.camera_y, px, pz, depth[i]);
            let (mut acc, mut ws) = ([0.0f32; 3], 0.0f32);
            for (k, c) in pos.iter().enumerate() {
                if !active[k] {
                    continue;
                }
                let wt = velocity_weight(distance2(*c, s), p.kernel_radius);
                if wt > 0.0 {
                    for a in 0..3 {
                        acc[a] += wt * vel[k][a];
                    }
                    ws += wt;
                }
            }
            assert!(
                ws > 0.0,
                "a fluid pixel always has the depth-setting particle"
            );
            for a in 0..3 {
                v[3 * i + a] = acc[a] / ws;
            }
        }
    }
    (depth, v)
}

fn camera(dp: f32) -> CaptureParams {
    CaptureParams::new(1.0, 0.7, 0.6, dp, dp, 2.0 * dp).unwrap()
}

#[test]
fn capture_matches_reference() {
    for (seed, n, dp) in [(1u32, 3000u32, 0.02f32), (2, 6000, 0.015), (3, 1500, 0.03)] {
        let p = camera(dp);
        let (pos, vel) = particles(seed, n);
        let layers = 4;
        let lambda = dp;
        let mut scratch = CaptureScratch::default();
        let mut active = Vec::new();
        let (caps, _) = capture_frame(&p, &pos, &vel, layers, lambda, &mut scratch, &mut active);
        assert_eq!(caps.len(), layers);
        // Replay with the reference, peeling by the per-particle rule.
        let mut ref_active = vec![true; pos.len()];
        let mut total_peeled = 0;
        for (l, cap) in caps.iter().enumerate() {
            let (d, v) = brute_force(&p, &pos, &vel, &ref_active);
            let same_bits = d
                .iter()
                .zip(&cap.depth)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(
                same_bits,
                "seed {seed} layer {l}: depth differs from the reference"
            );
            let fluid = d.iter().filter(|x| x.is_finite()).count();
            assert!(
                fluid > 0,
                "seed {seed} layer {l}: an empty layer tests nothing"
            );
            let (mut max_e, mut sum_e) = (0.0f32, 0.0f64);
            for (a, b) in v.iter().zip(&cap.velocity) {
                let e = (a - b).abs();
                max_e = max_e.max(e);
                sum_e += e as f64;
            }
            println!(
                "seed {seed} layer {l}: {fluid} fluid pixels, {} particles; depth bit-exact; velocity mean |e| {:.2e}, max |e| {max_e:.2e}",
                cap.particles,
                sum_e / v.len() as f64
            );
            assert!(max_e <= VEL_TOL, "velocity error {max_e}");
            // Peeling: exactly the active particles within λ below this layer at their pixel.
            if l + 1 < layers {
                for (k, c) in pos.iter().enumerate() {
                    if !ref_active[k] {
                        continue;
                    }
                    let (x, z) = p.pixel_of(c[0], c[2]);
                    let dl = d[(z * p.width + x) as usize];
                    if peel_test(particle_depth(p.camera_y, c[1], p.radius), dl, lambda) {
                        ref_active[k] = false;
                        total_peeled += 1;
                    }
                }
            }
        }
        assert_eq!(active, ref_active, "seed {seed}: peeled sets differ");
        assert!(
            total_peeled > pos.len() / 10,
            "peeling removed too few to test"
        );
    }
}

#[test]
fn capture_peel_removes_exactly_the_particles_within_lambda() {
    // A hand-made column: particles stacked at depths 0.05, 0.10, …, under one pixel.
    let dp = 0.02;
    let p = CaptureParams::new(0.1, 0.1, 1.0, dp, dp, 2.0 * dp).unwrap();
    let (cx, cz) = p.pixel_centre(2, 2);
    let pos: Vec<[f32; 3]> = (0..10)
        .map(|i| [cx, 1.0 - 0.05 * (i + 1) as f32 - p.radius, cz])
        .collect();
    // Top of particle i (its peel depth) is 0.05·(i+1); the captured surface is the first.
    let mut scratch = CaptureScratch::default();
    let mut active = Vec::new();
    let vel = vec![[0.0; 3]; pos.len()];
    let (caps, _) = capture_frame(&p, &pos, &vel, 1, 0.0, &mut scratch, &mut active);
    let d0 = caps[0].depth[p.dims().index(2, 2)];
    assert!((d0 - 0.05).abs() < 1e-6);
    // #D = 1 peels nothing.
    assert!(active.iter().all(|&a| a));
    // λ = 0.12: particles whose top is within 0.12 below 0.05, i.e. down to depth 0.17.
    let n = peel(&p, &pos, &caps[0].depth, 0.12, &mut active);
    assert_eq!(n, 3);
    assert_eq!(&active[..4], &[false, false, false, true]);
    // The next layer's surface is the fourth particle's top.
    let (caps, _) = capture_frame(&p, &pos, &vel, 2, 0.12, &mut scratch, &mut active);
    let d1 = caps[1].depth[p.dims().index(2, 2)];
    assert!((d1 - 0.20).abs() < 1e-6, "{d1}");
    assert_eq!(caps[1].particles, 7);
}

#[test]
fn capture_trait_matches_the_host_path() {
    let dp = 0.02;
    let p = camera(dp);
    let (pos, vel) = particles(5, 2000);
    let b = CpuBackend::new();
    let flat = |v: &[[f32; 3]]| v.iter().flatten().copied().collect::<Vec<f32>>();
    let (fp, fv) = (flat(&pos), flat(&vel));
    let mut act = vec![1.0f32; pos.len()];
    let npx = p.dims().len();
    let mut depth = b.alloc(npx).unwrap();
    let mut velocity = b.alloc(3 * npx).unwrap();
    b.capture_layer(&p, &fp, &fv, &act, &mut depth, &mut velocity)
        .unwrap();
    let mut scratch = CaptureScratch::default();
    let mut active = Vec::new();
    let (caps, _) = capture_frame(&p, &pos, &vel, 2, 2.0 * dp, &mut scratch, &mut active);
    for (a, b) in depth.iter().zip(&caps[0].depth) {
        // The device buffer holds EMPTY where the host layer holds +∞.
        assert!(if b.is_finite() { a == b } else { *a == EMPTY });
    }
    assert_eq!(velocity, caps[0].velocity);
    let k = b.peel(&p, &fp, &depth, 2.0 * dp, &mut act).unwrap();
    let flags: Vec<bool> = act.iter().map(|&a| a > 0.5).collect();
    assert_eq!(flags, active);
    assert_eq!(k, active.iter().filter(|a| !**a).count());
    // Wrong lengths are typed errors, not panics.
    assert!(b
        .capture_layer(&p, &fp[..5].to_vec(), &fv, &act, &mut depth, &mut velocity)
        .is_err());
}

#[test]
fn capture_velocity_keeps_particles_whose_depth_ulp_exceeds_the_kernel() {
    // The camera 1e8 above a particle: ulp(1e8) = 8 ≫ h = 0.04, so the surface depth and
    // the particle's depth round to the same value. The particle lies on the surface it
    // made and must carry its velocity (an early out once formed `depth − h ≥ max depth`,
    // which rounds to `depth ≥ depth` and dropped it).
    let dp = 0.02;
    let p = CaptureParams::new(0.1, 0.1, 1.0e8, dp, dp, 2.0 * dp).unwrap();
    let (cx, cz) = p.pixel_centre(2, 2);
    let pos = vec![[cx, 0.0, cz]];
    let vel = vec![[0.25, -0.5, 0.75]];
    let mut scratch = CaptureScratch::default();
    let mut active = Vec::new();
    let (caps, _) = capture_frame(&p, &pos, &vel, 1, 0.0, &mut scratch, &mut active);
    let i = p.dims().index(2, 2);
    assert!(caps[0].depth[i].is_finite());
    let v = &caps[0].velocity[3 * i..3 * i + 3];
    for (a, b) in v.iter().zip(vel[0]) {
        assert!((a - b).abs() <= VEL_TOL, "{v:?} vs {:?}", vel[0]);
    }
}

#[test]
fn capture_frame_of_more_layers_than_head_tags_matches_the_chain() {
    // The velocity passes tag their heads with a byte that wraps after 255 passes; 300
    // layers, with a scratch reused from another frame, must still give each layer of the
    // chain of single-layer captures and peels.
    // A column of 320 particles 0.25·d_p apart at one pixel centre (λ = 0.1·d_p peels one
    // a layer), and one particle a pixel beside it at the height of the column's top in
    // layer 256: a head of layer 1 (its own surface), peeled after it, and in reach of the
    // column then, so a tag left from layer 1 would add its weight there.
    let dp = 0.02;
    let p = CaptureParams::new(1.0, 0.7, 5.0, dp, dp, 2.0 * dp).unwrap();
    let (cx, cz) = p.pixel_centre(20, 15);
    let (mut pos, mut vel) = (vec![[cx + dp, 64.0 * 0.25 * dp, cz]], vec![[3.0, 2.0, 1.0]]);
    for i in 0..320 {
        pos.push([cx, 0.25 * dp * i as f32, cz]);
        vel.push([0.1 * i as f32, -1.0, 0.5]);
    }
    let b = CpuBackend::new();
    let flat = |v: &[[f32; 3]]| v.iter().flatten().copied().collect::<Vec<f32>>();
    let (fp, fv) = (flat(&pos), flat(&vel));
    let (layers, lambda) = (300, 0.1 * dp);
    let mut scratch = CaptureScratch::default();
    let mut active = Vec::new();
    let half = pos.len() / 2;
    capture_frame(
        &p,
        &pos[..half],
        &vel[..half],
        3,
        lambda,
        &mut scratch,
        &mut active,
    );
    let (caps, _) = capture_frame(&p, &pos, &vel, layers, lambda, &mut scratch, &mut active);
    let npx = p.dims().len();
    let mut act = vec![1.0f32; pos.len()];
    let (mut depth, mut velocity) = (b.alloc(npx).unwrap(), b.alloc(3 * npx).unwrap());
    let mut nonempty = 0;
    for (l, cap) in caps.iter().enumerate() {
        b.capture_layer(&p, &fp, &fv, &act, &mut depth, &mut velocity)
            .unwrap();
        for (a, c) in depth.iter().zip(&cap.depth) {
            assert!(
                if c.is_finite() { a == c } else { *a == EMPTY },
                "layer {l}"
            );
        }
        let differ = velocity
            .iter()
            .zip(&cap.velocity)
            .position(|(a, c)| a.to_bits() != c.to_bits());
        assert_eq!(
            differ, None,
            "layer {l}: velocity differs at this component"
        );
        nonempty += usize::from(cap.fluid_pixels() > 0);
        b.peel(&p, &fp, &depth, lambda, &mut act).unwrap();
    }
    // Enough layers hold fluid for the tags to have wrapped while heads were found.
    assert!(nonempty > 256, "{nonempty} layers with fluid");
}

/// One trait frame on `b`: the layers' depths and velocities, the flags after the last
/// peel and the peel counts, as bits.
fn trait_frame(
    b: &CpuBackend,
    p: &CaptureParams,
    pos: &[[f32; 3]],
    vel: &[[f32; 3]],
    layers: usize,
) -> Vec<Vec<u32>> {
    let flat = |v: &[[f32; 3]]| v.iter().flatten().copied().collect::<Vec<f32>>();
    let (fp, fv) = (flat(pos), flat(vel));
    let px = p.dims().len();
    let mut act = b.host_buffer(vec![1.0; pos.len()]).unwrap();
    let mut ds: Vec<Vec<f32>> = (0..layers).map(|_| vec![0.0; px]).collect();
    let mut vs: Vec<Vec<f32>> = (0..layers).map(|_| vec![0.0; 3 * px]).collect();
    let mut k = vec![0usize; layers];
    b.capture_frame(p, &fp, &fv, 0.05, &mut act, &mut ds, &mut vs, &mut k)
        .unwrap();
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
    let mut out: Vec<Vec<u32>> = ds.iter().chain(&vs).map(|v| bits(v)).collect();
    out.push(bits(&act));
    out.push(k.iter().map(|&c| c as u32).collect());
    out
}

/// The backend keeps its capture scratch between frames: frames of other sizes and
/// cameras after one another, after `release_scratch`, and from two threads at once on one
/// backend (a call that finds the scratch taken uses its own) all give a fresh backend's
/// bits.
#[test]
fn capture_frames_on_a_kept_backend_are_those_of_a_fresh_backend() {
    let cams = [
        CaptureParams::new(1.0, 0.7, 0.8, 0.02, 0.02, 0.04).unwrap(),
        CaptureParams::new(1.0, 0.7, 0.8, 0.012, 0.012, 0.024).unwrap(),
    ];
    let frames: Vec<(usize, u32, u32)> = vec![(0, 1, 4000), (1, 2, 9000), (0, 3, 500), (1, 4, 0)];
    let kept = CpuBackend::new();
    for (round, &(c, seed, n)) in frames.iter().enumerate() {
        let (pos, vel) = particles(seed, n);
        let want = trait_frame(&CpuBackend::new(), &cams[c], &pos, &vel, 3);
        assert_eq!(
            trait_frame(&kept, &cams[c], &pos, &vel, 3),
            want,
            "frame {round}"
        );
        if round == 1 {
            kept.release_scratch();
        }
    }
    // Two threads, one backend.
    let (a, b) = (particles(5, 6000), particles(6, 7000));
    let want_a = trait_frame(&CpuBackend::new(), &cams[0], &a.0, &a.1, 3);
    let want_b = trait_frame(&CpuBackend::new(), &cams[1], &b.0, &b.1, 3);
    std::thread::scope(|s| {
        let ta = s.spawn(|| {
            (0..4)
                .map(|_| trait_frame(&kept, &cams[0], &a.0, &a.1, 3))
                .collect::<Vec<_>>()
        });
        let tb = s.spawn(|| {
            (0..4)
                .map(|_| trait_frame(&kept, &cams[1], &b.0, &b.1, 3))
                .collect::<Vec<_>>()
        });
        assert!(ta.join().unwrap().iter().all(|f| *f == want_a));
        assert!(tb.join().unwrap().iter().all(|f| *f == want_b));
    });
}
