//! `spindrift_wgpu::diffuse::GpuDiffuse` against the `ParticleStages` calls it chains.
//! Under `CI=true` a missing adapter fails; elsewhere these tests print
//! `SKIP: no GPU adapter (…)` and return. (Against the CPU's `DiffuseSystem`: the CLI tests
//! `run_backend_wgpu_matches_cpu_or_is_refused` and `enhance_backend_wgpu_…`.)

use glam::Vec3;
use spindrift_core::diffuse::ClassThresholds;
use spindrift_core::particles::{
    Aabb, AdvectParams, ClassifyParams, DiffuseParticle, DragModel, NoSolids, ParticleStages,
};
use spindrift_core::seeding::{time_scale, LayerView, ProjectedGrid, SeedContext, SeedLayer};
use spindrift_core::traits::Backend;
use spindrift_core::Dims;
use spindrift_wgpu::diffuse::{GpuDiffuse, GpuDiffuseSettings};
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

const D_P: f32 = 1.0 / 32.0;
const W: u32 = 32;
const H: u32 = 16;
const G: f32 = 9.81;

fn settings() -> GpuDiffuseSettings {
    let domain = Aabb::new(Vec3::ZERO, Vec3::new(1.0, 0.5, 0.5));
    let tau = time_scale(D_P, G);
    GpuDiffuseSettings {
        seed: 7,
        seeding: Default::default(),
        grid: ProjectedGrid {
            dims: Dims::new(W, H),
            origin_x: 0.0,
            origin_z: 0.0,
            pixel_size: D_P,
            camera_y: 0.5,
        },
        particle_diameter: D_P,
        classify: ClassifyParams {
            radius: 3.0 * D_P,
            thresholds: ClassThresholds::default(),
        },
        advect: AdvectParams::new(
            Vec3::new(0.0, -G, 0.0),
            0.5,
            DragModel::Rate { c_d: 0.5 },
            tau,
            domain,
            0.0,
        ),
        capacity: 4 * (W * H) as usize + 2000,
    }
}

/// A block of fluid moving up and sideways (positions, velocities), and one layer over it
/// with a high criterion (depth, velocity, y), frame `k` shifting it a little.
struct Frame {
    x: Vec<f32>,
    v: Vec<f32>,
    depth: Vec<f32>,
    vel: Vec<f32>,
    y: Vec<f32>,
}

fn frame(k: usize) -> Frame {
    let h = 0.5 * D_P;
    let shift = 0.01 * k as f32;
    let (mut x, mut v) = (Vec::new(), Vec::new());
    for i in 0..32 {
        for j in 0..12 {
            for l in 0..20 {
                let p = [0.3 + shift + h * i as f32, h * j as f32, 0.1 + h * l as f32];
                x.extend_from_slice(&p);
                v.extend_from_slice(&[1.0, 0.8 + 0.01 * (i % 3) as f32, 0.0]);
            }
        }
    }
    let n = (W * H) as usize;
    let (mut depth, mut vel, mut y) = (vec![f32::INFINITY; n], vec![0.0; 3 * n], vec![0.0; n]);
    for r in 0..H as usize {
        for c in 0..W as usize {
            let (px, pz) = ((c as f32 + 0.5) * D_P, (r as f32 + 0.5) * D_P);
            if (0.3 + shift..0.3 + shift + 16.0 * D_P).contains(&px) && (0.1..0.4).contains(&pz) {
                let i = r * W as usize + c;
                depth[i] = 0.5 - 11.0 * h;
                vel[3 * i..3 * i + 3].copy_from_slice(&[1.0, 0.8, 0.0]);
                y[i] = 0.5 + 0.4 * ((c + r) % 2) as f32;
            }
        }
    }
    Frame {
        x,
        v,
        depth,
        vel,
        y,
    }
}

fn view(f: &Frame) -> LayerView<'_> {
    LayerView {
        depth_world: &f.depth,
        velocity: &f.vel,
        y: &f.y,
    }
}

fn words(p: &[DiffuseParticle]) -> Vec<[u32; 8]> {
    p.iter().map(DiffuseParticle::to_words).collect()
}

const FRAMES: usize = 4;
const STEPS: u32 = 3;
const DT: f32 = 1.0 / 180.0;

#[test]
fn driver_is_the_chain_of_stage_calls() {
    let Some(g) = gpu() else { return };
    let s = settings();
    let mut sys = GpuDiffuse::new(g, s).unwrap();
    // By hand: the CPU's order, binning in every step.
    let mut pool = g.alloc_pool(s.capacity).unwrap();
    let mut grid = g
        .alloc_fluid_grid(&s.advect.domain, s.classify.radius)
        .unwrap();
    let mut samples = g.alloc(4 * s.capacity).unwrap();
    let mut step = 0;
    let mut alive = 0;
    for k in 0..FRAMES {
        let f = frame(k);
        sys.set_frame(g, &f.x, &f.v, &[view(&f)]).unwrap();
        let up = |src: &[f32]| {
            let mut b = g.alloc(src.len()).unwrap();
            g.upload(&mut b, src).unwrap();
            b
        };
        let (x, v) = (up(&f.x), up(&f.v));
        let (d, u, y) = (up(&f.depth), up(&f.vel), up(&f.y));
        let layers = [SeedLayer {
            depth_world: &d,
            velocity: &u,
            y: &y,
        }];
        for _ in 0..STEPS {
            let r = sys.step(g, DT, None).unwrap();
            assert_eq!(r.step, step);
            let ctx = SeedContext::new(&s.seeding, &s.grid, D_P, G, s.seed, step, DT).unwrap();
            g.bin_fluid(&x, &v, &mut grid).unwrap();
            let rep = g
                .seed(&ctx, &layers, &grid, &s.classify, &mut pool)
                .unwrap();
            assert_eq!(
                (rep.seeded, rep.dropped, rep.per_class),
                (r.seeded, r.dropped_seeds, r.seeded_per_class)
            );
            let c = g
                .classify(&grid, &s.classify, &mut pool, &mut samples)
                .unwrap();
            assert_eq!(c, r.classified);
            let killed = g
                .advect_without_solids(&s.advect, DT, &samples, &mut pool)
                .unwrap();
            assert_eq!(killed, r.invalid);
            assert_eq!(g.compact(&mut pool).unwrap(), r.removed);
            step += 1;
        }
        assert_eq!(sys.step_index(), step);
        assert_eq!(sys.len(g), g.pool_len(&pool));
        let mut host = vec![DiffuseParticle::default(); g.pool_len(&pool)];
        g.download_pool(&pool, &mut host).unwrap();
        let got = sys.read_back(g).unwrap().to_vec();
        assert_eq!(words(&got), words(&host), "frame {k}");
        assert_eq!(words(sys.particles()), words(&host));
        // The tags beside the pool: one per particle, ids in birth order, ages at most
        // the time run.
        let t = sys.tags();
        assert_eq!(t.len(), host.len());
        assert!(t.ids().windows(2).all(|w| w[0] < w[1]), "frame {k}");
        let run = step as f32 * DT;
        assert!(
            t.ages().iter().all(|&a| a > 0.0 && a <= run * 1.0001),
            "frame {k}"
        );
        alive = alive.max(host.len());
    }
    assert!(alive > 0, "the scene must seed");
}

#[test]
fn one_pass_advection_is_the_host_collider_path_without_solids() {
    let Some(g) = gpu() else { return };
    let (mut a, mut b) = (
        GpuDiffuse::new(g, settings()).unwrap(),
        GpuDiffuse::new(g, settings()).unwrap(),
    );
    for k in 0..FRAMES {
        let f = frame(k);
        a.set_frame(g, &f.x, &f.v, &[view(&f)]).unwrap();
        b.set_frame(g, &f.x, &f.v, &[view(&f)]).unwrap();
        for _ in 0..STEPS {
            let (ra, rb) = (
                a.step(g, DT, None).unwrap(),
                b.step(g, DT, Some(&NoSolids)).unwrap(),
            );
            assert_eq!(ra.seeded, rb.seeded);
            assert_eq!(ra.removed, rb.removed);
        }
        let pa = words(a.read_back(g).unwrap());
        assert_eq!(pa, words(b.read_back(g).unwrap()), "frame {k}");
    }
    assert!(!a.is_empty(g));
    // The walls bound every particle.
    let dom = settings().advect.domain;
    for p in a.particles() {
        let x = p.pos();
        assert!(x.cmpge(dom.min).all() && x.cmple(dom.max).all(), "{x}");
    }
}

#[test]
fn misuse_is_a_typed_error() {
    let Some(g) = gpu() else { return };
    let mut sys = GpuDiffuse::new(g, settings()).unwrap();
    assert!(sys.step(g, DT, None).is_err(), "a step before set_frame");
    let f = frame(0);
    let short = LayerView {
        depth_world: &f.depth[1..],
        velocity: &f.vel,
        y: &f.y,
    };
    assert!(sys.set_frame(g, &f.x, &f.v, &[short]).is_err());
    assert!(sys.set_frame(g, &f.x, &f.v[3..], &[view(&f)]).is_err());
    let nine: Vec<LayerView<'_>> = (0..9).map(|_| view(&f)).collect();
    assert!(sys.set_frame(g, &f.x, &f.v, &nine).is_err());
    sys.set_frame(g, &f.x, &f.v, &[view(&f)]).unwrap();
    assert!(sys.step(g, f32::NAN, None).is_err());
    // No layers: nothing seeded, the step still counts.
    sys.set_frame(g, &f.x, &f.v, &[]).unwrap();
    let r = sys.step(g, DT, None).unwrap();
    assert_eq!(r.seeded, 0);
    assert_eq!(sys.step_index(), 1);
    // Inserted particles are advected; what does not fit is dropped.
    let p = DiffuseParticle {
        position: [0.5, 0.25, 0.25],
        lifetime: 1.0,
        ..Default::default()
    };
    let cap = sys.capacity();
    assert_eq!(sys.insert(g, &vec![p; cap + 3]).unwrap(), 3);
    assert_eq!(sys.len(g), cap);
}
