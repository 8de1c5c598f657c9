//! spindrift's pipeline inside an engine, with no file read or written.
//!
//! 1. A scene built in code (TOML text, here a small pool with a sphere dropped into it,
//!    plus a `--set`-style override) runs frame by frame in a [`Pipeline`]: spindrift's
//!    FLIP solver, then capture, analysis and the diffuse stage; the engine reads the
//!    diffuse particles after each frame.
//! 2. An engine that moves its own liquid hands its particles to an [`Enhancer`] each frame
//!    and gets spray, foam and bubbles for them: here a toy pool at rest whose middle is
//!    thrown up at frame 4 and falls back ballistically.
//!
//! `cargo run --release -p spindrift-pipeline --example engine_pipeline`

use spindrift_core::diffuse::Class;
use spindrift_pipeline::{enhancer_config, scene, Enhancer, Error, Pipeline};

/// A pool 0.6 m × 0.4 m × 0.3 m, 24×16×12 cells, filled to a third, and a sphere that dips
/// through its surface.
const SCENE: &str = r#"
name = "engine-pool"
[domain]
size = [0.6, 0.4, 0.3]
cells = [24, 16, 12]
open = ["y+"]
[time]
frames = 40
fps = 60
[[fluid]]
min = [0.0, 0.0, 0.0]
max = [0.6, 0.14, 0.3]
[[solid]]
type = "sphere"
center = [0.3, 0.16, 0.15]
radius = 0.05
amplitude = [0.0, 0.1, 0.0]
period = 0.3
[analysis]
layers = 2
"#;

/// Living diffuse particles per class.
fn counts(p: &[spindrift_cpu::diffuse::DiffuseParticle]) -> [usize; 3] {
    let mut n = [0; 3];
    for q in p {
        n[match q.class() {
            Class::Spray => 0,
            Class::Foam => 1,
            Class::Bubble => 2,
        }] += 1;
    }
    n
}

fn main() -> Result<(), Error> {
    // 1. The whole pipeline on a scene from text; an override as `--set` takes it.
    let sets = ["diffuse.rate=2.0".to_string()];
    let scene = scene::from_toml(SCENE, "engine-pool", &sets)?;
    let frames = scene.frames;
    let mut pipe = Pipeline::new(scene)?;
    println!("pipeline: {frames} frames of {}", pipe.scene().name);
    for _ in 0..frames {
        let out = pipe.step_frame()?;
        if out.frame % 8 != 7 {
            continue;
        }
        let [spray, foam, bubble] = counts(pipe.diffuse().unwrap_or_default());
        println!(
            "  frame {}: {} fluid particles, max speed {:.2} m/s; {spray} spray, {foam} foam, {bubble} bubbles",
            out.frame, out.stats.fluid_particles, out.stats.max_speed
        );
    }

    // 2. The engine's own particles through the enhancer: the same camera, analysis and
    //    diffuse settings as the scene (`enhancer_config`), fed the engine's positions and
    //    velocities every frame.
    let scene = scene::from_toml(SCENE, "engine-pool", &[])?;
    let dp = scene.particle_diameter;
    let mut enhancer =
        Enhancer::with_backend(enhancer_config(&scene)?, spindrift_cpu::CpuBackend::new())?;
    // The engine's pool: a lattice of spacing d_p below y = 0.12 m.
    let mut pos = Vec::new();
    let h = 0.8 * dp;
    let (nx, ny, nz) = ((0.6 / h) as usize, (0.12 / h) as usize, (0.3 / h) as usize);
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                pos.push([
                    (i as f32 + 0.5) * h,
                    (j as f32 + 0.5) * h,
                    (k as f32 + 0.5) * h,
                ]);
            }
        }
    }
    let mut vel = vec![[0.0f32; 3]; pos.len()];
    let dt = (1.0 / scene.fps) as f32;
    println!("enhancer: {} engine particles", pos.len());
    for frame in 0..10 {
        if frame == 4 {
            // A projectile hits the middle: the surface particles there fly up.
            for (p, v) in pos.iter().zip(vel.iter_mut()) {
                let (dx, dz) = (p[0] - 0.3, p[2] - 0.15);
                if dx * dx + dz * dz < 0.06 * 0.06 && p[1] > 0.12 - 3.0 * h {
                    *v = [dx * 8.0, 2.0, dz * 8.0];
                }
            }
        }
        let e = enhancer.process(&pos, &vel, None)?;
        let [spray, foam, bubble] = counts(enhancer.diffuse().unwrap_or_default());
        println!(
            "  frame {frame}: {} layers analysed in {:.1} ms; {spray} spray, {foam} foam, {bubble} bubbles",
            e.layers.len(),
            e.times.and_.max(e.times.an)
        );
        // The engine moves its liquid: ballistic until it lands back on the pool.
        for (p, v) in pos.iter_mut().zip(vel.iter_mut()) {
            if v[1] != 0.0 || p[1] > 0.12 {
                v[1] -= 9.81 * dt;
                for a in 0..3 {
                    p[a] += v[a] * dt;
                }
                if p[1] < 0.12 - h {
                    p[1] = 0.12 - 0.5 * h;
                    *v = [0.0; 3];
                }
                p[0] = p[0].clamp(0.0, 0.6 - 1e-4);
                p[2] = p[2].clamp(0.0, 0.3 - 1e-4);
            }
        }
    }
    Ok(())
}
