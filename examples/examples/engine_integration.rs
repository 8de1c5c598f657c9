//! spindrift inside an engine that owns its liquid: the engine moves its own particles and
//! renders its own depth buffer; per frame it hands the depth and velocity images to
//! [`Analyzer`] (spindrift-core, on the spindrift-cpu backend) and gets back seeds for
//! spray, foam and bubbles from the core's seeding functions, which it then owns too.
//!
//! No spindrift solver, capture or diffuse system is used: only
//! * `Analyzer::{new, set_layer, analyze_layer, analyze_levels, y, end_frame}`,
//! * `seeding::{SeedContext, column_may_emit, Column, seed_slot, seed_particle}`,
//! * `diffuse::{classify, spray_step}` and `particles::bulk_count`.
//!
//! The "engine" is a toy: a pool at rest, and at frame 6 a projectile hits its middle and
//! throws the surface particles there up ballistically; they land back in the pool.
//!
//! `cargo run --release -p spindrift-examples --example engine_integration`

use glam::Vec3;
use spindrift_core::analysis::Analyzer;
use spindrift_core::diffuse::{classify, spray_step, Class, ClassThresholds};
use spindrift_core::particles::{bulk_count, DiffuseParticle};
use spindrift_core::rng::{uniform, Counter};
use spindrift_core::seeding::{
    column_may_emit, seed_particle, seed_slot, Column, LayerView, ProjectedGrid, SeedContext,
    SeedParams,
};
use spindrift_core::traits::Backend;
use spindrift_core::{AnalysisParams, Dims, SceneScales};
use spindrift_cpu::CpuBackend;

/// Particle spacing and diameter of the engine's liquid (m).
const H: f32 = 0.01;
/// Tank: 64 × 40 × 32 spacings; the camera plane is its top.
const SIZE: Vec3 = Vec3::new(0.64, 0.40, 0.32);
const FPS: f32 = 60.0;
const G: Vec3 = Vec3::new(0.0, -9.81, 0.0);

/// The engine's liquid: its particles, their rest heights, and its own depth buffer.
struct Engine {
    pos: Vec<Vec3>,
    vel: Vec<Vec3>,
    rest_y: Vec<f32>,
    dims: Dims,
    /// Depth below the camera plane per pixel, `f32::INFINITY` where there is no liquid.
    depth: Vec<f32>,
    /// The velocity of the particle seen at each pixel, 3 floats per pixel.
    velocity: Vec<f32>,
}

impl Engine {
    fn new() -> Self {
        let (mut pos, mut rest_y) = (Vec::new(), Vec::new());
        for i in 0..64 {
            for j in 0..12 {
                for k in 0..32 {
                    let p = (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * H;
                    pos.push(p);
                    rest_y.push(p.y);
                }
            }
        }
        let dims = Dims::new(64, 32); // one pixel per particle diameter
        Self {
            vel: vec![Vec3::ZERO; pos.len()],
            pos,
            rest_y,
            dims,
            depth: vec![f32::INFINITY; dims.len()],
            velocity: vec![0.0; 3 * dims.len()],
        }
    }

    /// The engine's physics: the impact at frame 6, ballistic flight, landing.
    fn step(&mut self, frame: u32) {
        let dt = 1.0 / FPS;
        if frame == 6 {
            for (i, p) in self.pos.iter().enumerate() {
                let d = Vec3::new(p.x - 0.32, 0.0, p.z - 0.16);
                if d.length() < 0.06 && p.y > 0.08 {
                    let r = |s| {
                        uniform(Counter {
                            seed: 9,
                            frame: 0,
                            node: i as u32,
                            index: s,
                        })
                    };
                    let out = d.normalize_or_zero() * (0.3 + 0.7 * r(0));
                    self.vel[i] = out + Vec3::Y * (1.0 + 1.5 * r(1));
                }
            }
        }
        for i in 0..self.pos.len() {
            if self.vel[i] == Vec3::ZERO {
                continue;
            }
            self.vel[i] += G * dt;
            self.pos[i] += self.vel[i] * dt;
            self.pos[i] = self.pos[i].clamp(Vec3::splat(0.5 * H), SIZE - 0.5 * H);
            if self.vel[i].y < 0.0 && self.pos[i].y <= self.rest_y[i] {
                self.pos[i].y = self.rest_y[i]; // landed back in the pool
                self.vel[i] = Vec3::ZERO;
            }
        }
    }

    /// The engine's own renderer: each particle's sphere top at its centre pixel, the
    /// nearest one wins (a point splat, not spindrift's capture).
    fn render(&mut self) {
        self.depth.fill(f32::INFINITY);
        self.velocity.fill(0.0);
        let w = self.dims.width as usize;
        for (p, v) in self.pos.iter().zip(&self.vel) {
            let (x, z) = ((p.x / H) as usize, (p.z / H) as usize);
            let px = z.min(self.dims.height as usize - 1) * w + x.min(w - 1);
            let d = SIZE.y - (p.y + 0.5 * H);
            if d < self.depth[px] {
                self.depth[px] = d;
                self.velocity[3 * px..3 * px + 3].copy_from_slice(&v.to_array());
            }
        }
    }

    /// The engine's neighbour query, for the class of a seed at birth.
    fn neighbours(&self, x: Vec3, r: f32) -> u32 {
        self.pos.iter().filter(|p| p.distance(x) < r).count() as u32
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let backend = CpuBackend::new();
    let mut engine = Engine::new();
    let mut params = AnalysisParams::default();
    params.set("mu", "1").map_err(|e| format!("{e:?}"))?; // reacts within a frame or two
    let scales = SceneScales::new(H, H, SIZE.y); // d_p, pixel, camera-to-floor
    let mut analyzer = Analyzer::new(&backend, engine.dims, 1, params, scales)?;
    let mut scratch = vec![0.0f32; 4 * engine.dims.len()];
    let mut y = vec![0.0f32; engine.dims.len()];
    let grid = ProjectedGrid {
        dims: engine.dims,
        origin_x: 0.0,
        origin_z: 0.0,
        pixel_size: H,
        camera_y: SIZE.y,
    };
    let seeding = SeedParams::default();
    let radius = 3.0 * H;
    let thresholds = ClassThresholds {
        bulk_count: bulk_count(radius, 1.0 / (H * H * H)),
        ..ClassThresholds::default()
    };
    let mut diffuse: Vec<DiffuseParticle> = Vec::new();
    let mut seeds_before_impact = 0;
    println!("frame  fluid_px  max_y   seeds(spray foam bubble)  flying_spray");
    for frame in 0..30u32 {
        engine.step(frame);
        engine.render();
        // 1. The analysis of the engine's depth buffer.
        analyzer.set_layer(
            &backend,
            0,
            &engine.depth,
            Some(&engine.velocity),
            &mut scratch,
        )?;
        analyzer.analyze_layer(&backend, 0)?;
        analyzer.analyze_levels(&backend)?; // no-op for one layer, kept for #D > 1
        backend.download(analyzer.y(0), &mut y)?;
        analyzer.end_frame(&backend)?;
        // 2. Seeds where the criterion is high (paper §5.1), classified by the engine.
        let ctx = SeedContext::new(&seeding, &grid, H, 9.81, 1, frame, 1.0 / FPS)?;
        let layers = [LayerView {
            depth_world: &engine.depth,
            velocity: &engine.velocity,
            y: &y,
        }];
        let mut seeded = [0u32; 3];
        for node in 0..engine.dims.len() {
            if !column_may_emit(node, &layers, ctx.y_min) {
                continue; // still water
            }
            let col = Column::gather(node, &layers);
            for slot in 0..ctx.n_seed {
                if let (Some(c), _) = seed_slot(&ctx, node as u32, &col, slot) {
                    let class = classify(engine.neighbours(c.position, radius), &thresholds);
                    if c.accepts(ctx.emission_scale[class as usize]) {
                        seeded[class as usize] += 1;
                        diffuse.push(seed_particle(&c, class, &ctx));
                    }
                }
            }
        }
        if frame < 6 {
            seeds_before_impact += seeded.iter().sum::<u32>();
        }
        // 3. The engine owns the diffuse particles: here spray flies ballistically and
        // everything lives out its lifetime (a real engine would render and collide them).
        for p in diffuse.iter_mut() {
            if p.class() == Class::Spray {
                let (x, v) = spray_step(p.pos(), p.vel(), G, 1.0 / FPS);
                p.position = x.to_array();
                p.velocity = v.to_array();
            }
            p.lifetime -= 1.0 / FPS;
        }
        diffuse.retain(|p| p.lifetime > 0.0 && p.position[1] > 0.0);
        let fluid_px = engine.depth.iter().filter(|d| d.is_finite()).count();
        let max_y = y.iter().fold(0.0f32, |a, &b| a.max(b));
        let flying = diffuse.iter().filter(|p| p.class() == Class::Spray).count();
        println!(
            "{frame:5}  {fluid_px:8}  {max_y:5.3}   {:5} {:4} {:6}          {flying:6}",
            seeded[0], seeded[1], seeded[2]
        );
    }
    println!("seeds before the impact (still water): {seeds_before_impact}");
    Ok(())
}
