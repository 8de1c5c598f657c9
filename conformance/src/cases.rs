//! Seeded inputs (counter-based, `spindrift_core::rng`) and the stiff and extreme cases:
//! ε down to 1e-30, constant images, 1×1 and 1×N images, EMPTY pixels, logits of ±1e4,
//! μ up to 1e6, depths up to 1e6 normalised first.

use spindrift_core::image::normalise_depth;
use spindrift_core::level::LevelScales;
use spindrift_core::rng::{uniform, Counter};
use spindrift_core::surface::{FeatureScales, FEATURE_MAX};
use spindrift_core::{Dims, EMPTY};

/// A seeded stream of uniform numbers.
#[derive(Clone, Copy, Debug)]
pub struct Rng {
    seed: u32,
    stream: u32,
    next: u32,
}

impl Rng {
    /// Stream `stream` of `seed`.
    pub fn new(seed: u32, stream: u32) -> Self {
        Self {
            seed,
            stream,
            next: 0,
        }
    }
    /// Uniform in [0, 1).
    pub fn u(&mut self) -> f32 {
        let c = Counter {
            seed: self.seed,
            frame: self.stream,
            node: self.next,
            index: 0,
        };
        self.next = self.next.wrapping_add(1);
        uniform(c)
    }
    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.u()
    }
}

/// One guided-filter case.
#[derive(Clone, Debug)]
pub struct GuidedCase {
    /// What it exercises.
    pub name: String,
    /// Image size.
    pub dims: Dims,
    /// The image (EMPTY without fluid).
    pub image: Vec<f32>,
    /// Window radius.
    pub radius: u32,
    /// ε.
    pub eps: f32,
}

/// A smooth, depth-like image in [0, 1] with a step and fine ripples (as `spindrift bench`).
pub fn depth_like(dims: Dims, seed: u32) -> Vec<f32> {
    let (w, h) = (dims.width as usize, dims.height as usize);
    let mut r = Rng::new(seed, 1);
    let mut v = vec![0.0f32; w * h];
    for z in 0..h {
        for x in 0..w {
            let (fx, fz) = (x as f32 / w.max(1) as f32, z as f32 / h.max(1) as f32);
            let smooth = 0.5 + 0.15 * (6.0 * fx).sin() * (4.0 * fz).cos();
            let step = if fx > 0.6 { -0.2 } else { 0.0 };
            let noise = 0.01 * (r.u() - 0.5);
            v[z * w + x] = (smooth + step + noise).clamp(0.0, 1.0);
        }
    }
    v
}

fn random_image(dims: Dims, seed: u32, lo: f32, hi: f32) -> Vec<f32> {
    let mut r = Rng::new(seed, 2);
    (0..dims.len()).map(|_| r.range(lo, hi)).collect()
}

fn with_holes(mut v: Vec<f32>, seed: u32, fraction: f32) -> Vec<f32> {
    let mut r = Rng::new(seed, 3);
    for x in v.iter_mut() {
        if r.u() < fraction {
            *x = EMPTY;
        }
    }
    v
}

/// The guided-filter cases.
pub fn guided_cases() -> Vec<GuidedCase> {
    let mut out = Vec::new();
    let mut add = |name: &str, dims: Dims, image: Vec<f32>, radius: u32, eps: f32| {
        out.push(GuidedCase {
            name: format!(
                "{name} {}x{} r={radius} eps={eps:e}",
                dims.width, dims.height
            ),
            dims,
            image,
            radius,
            eps,
        })
    };
    let paper = Dims::new(288, 144);
    for r in [2, 5, 7] {
        add("depth-like", paper, depth_like(paper, 11), r, 0.01);
    }
    let d = Dims::new(64, 48);
    for (k, r) in [1u32, 2, 5, 7, 20].into_iter().enumerate() {
        add(
            "uniform [0,1]",
            d,
            random_image(d, 20 + k as u32, 0.0, 1.0),
            r,
            0.01,
        );
    }
    let s = Dims::new(40, 30);
    for (k, eps) in [0.0f32, 1e-30, 1e-12, 1e-6, 1.0, 1e6]
        .into_iter()
        .enumerate()
    {
        add(
            "stiff eps",
            s,
            random_image(s, 30 + k as u32, 0.0, 1.0),
            3,
            eps,
        );
    }
    // σ² ≈ ε: the regime where a one-pass f32 variance would be all rounding.
    let flat: Vec<f32> = random_image(s, 40, 0.0, 1.0)
        .iter()
        .map(|v| 0.75 + 1e-4 * v)
        .collect();
    add("near-flat 0.75+1e-4u", s, flat.clone(), 3, 1e-9);
    add("near-flat 0.75+1e-4u", s, flat, 3, 1e-30);
    for eps in [1e-30f32, 0.01] {
        add("constant", Dims::new(33, 17), vec![0.37; 33 * 17], 4, eps);
    }
    for r in [1u32, 3, 100] {
        add("1x1", Dims::new(1, 1), vec![0.42], r, 0.01);
        add(
            "1xN",
            Dims::new(1, 50),
            random_image(Dims::new(1, 50), 50 + r, 0.0, 1.0),
            r,
            0.01,
        );
        add(
            "Nx1",
            Dims::new(50, 1),
            random_image(Dims::new(50, 1), 60 + r, 0.0, 1.0),
            r,
            0.01,
        );
    }
    add(
        "20% EMPTY",
        d,
        with_holes(random_image(d, 70, 0.0, 1.0), 71, 0.2),
        3,
        0.01,
    );
    add(
        "depth-like 50% EMPTY",
        paper,
        with_holes(depth_like(paper, 72), 73, 0.5),
        5,
        0.01,
    );
    add("all EMPTY", Dims::new(9, 7), vec![EMPTY; 63], 2, 0.01);
    let mut single = vec![EMPTY; 63];
    single[31] = 0.6;
    add("one fluid pixel", Dims::new(9, 7), single, 2, 0.01);
    // World depths up to 1e6, normalised by the depth scale first (as the analysis does).
    let world: Vec<f32> = random_image(d, 80, 0.0, 1.0e6);
    let mut norm = vec![0.0; world.len()];
    normalise_depth(&world, 1.0e6, &mut norm);
    add("depths to 1e6 normalised", d, norm, 5, 0.01);
    // Far from zero and not normalised: the frame shift keeps the box sums exact.
    let offset: Vec<f32> = random_image(d, 81, 0.0, 1.0)
        .iter()
        .map(|v| 1000.0 + v)
        .collect();
    add("offset 1000+u", d, offset, 4, 0.01);
    let step: Vec<f32> = random_image(d, 82, 0.0, 0.01)
        .iter()
        .enumerate()
        .map(|(i, v)| if i % 64 < 32 { 0.1 + v } else { 0.9 + v })
        .collect();
    add("step edge", d, step, 5, 0.01);
    out
}

/// Inputs of the surface-feature stage.
#[derive(Clone, Debug)]
pub struct SurfaceCase {
    /// What it exercises.
    pub name: String,
    /// Image size.
    pub dims: Dims,
    /// Normalised depth (EMPTY without fluid).
    pub depth: Vec<f32>,
    /// (current, previous) 4-channel velocities, or none.
    pub velocity: Option<(Vec<f32>, Vec<f32>)>,
    /// Scales.
    pub scales: FeatureScales,
    /// Guided-filter radii and ε used to make q.
    pub radii: [u32; 3],
    /// ε of the filter.
    pub eps: f32,
}

fn velocities(n: usize, seed: u32, amp: f32, missing: f32) -> Vec<f32> {
    let mut r = Rng::new(seed, 4);
    let mut v = vec![0.0; 4 * n];
    for i in 0..n {
        let has = r.u() >= missing;
        for c in 0..3 {
            v[4 * i + c] = r.range(-amp, amp);
        }
        v[4 * i + 3] = if has { 1.0 } else { 0.0 };
    }
    v
}

/// The surface-feature cases.
pub fn surface_cases() -> Vec<SurfaceCase> {
    let paper = FeatureScales {
        depth_scale: 1.0,
        pixel_size: 0.0052,
        particle_diameter: 0.0078,
        inv_v_ref: 1.0 / (9.81f32 * 0.0078).sqrt(),
    };
    let d = Dims::new(96, 48);
    let n = d.len();
    vec![
        SurfaceCase {
            name: "depth-like with velocity".into(),
            dims: d,
            depth: depth_like(d, 90),
            velocity: Some((velocities(n, 91, 1.0, 0.1), velocities(n, 92, 1.0, 0.1))),
            scales: paper,
            radii: [2, 5, 7],
            eps: 0.01,
        },
        SurfaceCase {
            name: "30% EMPTY, no velocity".into(),
            dims: d,
            depth: with_holes(depth_like(d, 93), 94, 0.3),
            velocity: None,
            scales: paper,
            radii: [2, 5, 7],
            eps: 0.01,
        },
        SurfaceCase {
            name: "rough uniform depth, features clamp at FEATURE_MAX".into(),
            dims: d,
            depth: random_image(d, 95, 0.0, 1.0),
            velocity: Some((velocities(n, 96, 1e3, 0.0), velocities(n, 97, 1e3, 0.0))),
            scales: paper,
            radii: [2, 5, 7],
            eps: 1e-30,
        },
        SurfaceCase {
            name: "world depth scale 1e6".into(),
            dims: d,
            depth: depth_like(d, 98),
            velocity: None,
            scales: FeatureScales {
                depth_scale: 1e6,
                pixel_size: 1e4,
                particle_diameter: 1e3,
                inv_v_ref: 1e-3,
            },
            radii: [2, 5, 7],
            eps: 0.01,
        },
        SurfaceCase {
            name: "constant 1x1 and 1xN".into(),
            dims: Dims::new(1, 37),
            depth: vec![0.5; 37],
            velocity: Some((velocities(37, 99, 1.0, 0.0), velocities(37, 100, 1.0, 0.0))),
            scales: paper,
            radii: [2, 5, 7],
            eps: 0.01,
        },
    ]
}

/// Inputs of the level-feature stage: all layers of one frame.
#[derive(Clone, Debug)]
pub struct LevelCase {
    /// What it exercises.
    pub name: String,
    /// Image size.
    pub dims: Dims,
    /// Normalised depth per layer.
    pub depths: Vec<Vec<f32>>,
    /// 4-channel velocity per layer, or none.
    pub velocities: Option<Vec<Vec<f32>>>,
    /// Scales.
    pub scales: LevelScales,
}

/// Peeled layers: layer l at the surface depth plus l·gap plus jitter; deeper layers lose
/// fluid (EMPTY) where `hole` of the stream says so.
pub fn layers(dims: Dims, n_layers: usize, seed: u32, gap: f32, hole: f32) -> Vec<Vec<f32>> {
    let base = depth_like(dims, seed);
    let mut r = Rng::new(seed, 5);
    let mut out: Vec<Vec<f32>> = Vec::new();
    for l in 0..n_layers {
        let mut d = vec![EMPTY; dims.len()];
        for i in 0..dims.len() {
            let above = if l == 0 { base[i] } else { out[l - 1][i] };
            if above < 1e38 && (l == 0 || r.u() >= hole) {
                d[i] = if l == 0 {
                    above
                } else {
                    above + gap * (1.0 + 2.0 * r.u())
                };
            }
        }
        out.push(d);
    }
    out
}

/// The level-feature cases.
pub fn level_cases() -> Vec<LevelCase> {
    let d = Dims::new(64, 40);
    let n = d.len();
    let s = LevelScales {
        depth_scale: 1.0,
        particle_diameter: 0.0078,
        lambda: 3.0 * 0.0078,
        inv_v_ref: 1.0 / (9.81f32 * 0.0078).sqrt(),
    };
    let mut out = Vec::new();
    for (nl, vel) in [(2usize, true), (3, false), (4, true)] {
        out.push(LevelCase {
            name: format!("{nl} layers, velocity {vel}"),
            dims: d,
            depths: layers(d, nl, 110 + nl as u32, 0.03, 0.15),
            velocities: vel.then(|| {
                (0..nl)
                    .map(|l| velocities(n, 120 + l as u32, 2.0, 0.1))
                    .collect()
            }),
            scales: s,
        });
    }
    out.push(LevelCase {
        name: "4 layers, world scale 1e6".into(),
        dims: d,
        depths: layers(d, 4, 130, 0.03, 0.0),
        velocities: None,
        scales: LevelScales {
            depth_scale: 1e6,
            particle_diameter: 1e4,
            lambda: 3e4,
            inv_v_ref: 1e-2,
        },
    });
    out
}

/// Inputs of the regression kernels.
#[derive(Clone, Debug)]
pub struct RegressionCase {
    /// What it exercises.
    pub name: String,
    /// Image size.
    pub dims: Dims,
    /// 4-channel features `[x1, x2, x3, valid]`.
    pub features: Vec<f32>,
    /// Current labels.
    pub y: Vec<f32>,
    /// Previous frame's labels.
    pub y_prev: Vec<f32>,
    /// θ.
    pub theta: [f32; 4],
}

fn features(n: usize, seed: u32, hi: f32, invalid: f32) -> Vec<f32> {
    let mut r = Rng::new(seed, 6);
    let mut f = vec![0.0; 4 * n];
    for i in 0..n {
        if r.u() >= invalid {
            for c in 0..3 {
                f[4 * i + c] = r.range(0.0, hi);
            }
            f[4 * i + 3] = 1.0;
        }
    }
    f
}

/// The regression cases (moments and y updates).
pub fn regression_cases() -> Vec<RegressionCase> {
    let mut out = Vec::new();
    let mut add = |name: &str, dims: Dims, hi: f32, theta: [f32; 4], seed: u32, y: Option<f32>| {
        let n = dims.len();
        let mut r = Rng::new(seed, 7);
        let yv: Vec<f32> = (0..n).map(|_| y.unwrap_or_else(|| r.u())).collect();
        let yp: Vec<f32> = (0..n).map(|_| r.u()).collect();
        out.push(RegressionCase {
            name: format!("{name} {}x{}", dims.width, dims.height),
            dims,
            features: features(n, seed, hi, 0.1),
            y: yv,
            y_prev: yp,
            theta,
        });
    };
    add(
        "random",
        Dims::new(288, 144),
        3.0,
        [0.7, -1.2, 0.4, 1.0],
        140,
        None,
    );
    // 4800 chunks: the tree's workgroup loops over its levels many times.
    add(
        "random",
        Dims::new(640, 480),
        3.0,
        [0.3, 0.2, -0.4, 0.5],
        141,
        None,
    );
    for (k, w) in [1u32, 63, 64, 65, 1000].into_iter().enumerate() {
        add(
            "sizes",
            Dims::new(w, 1),
            3.0,
            [0.5, 0.5, -0.5, 0.2],
            150 + k as u32,
            None,
        );
    }
    add("1xN", Dims::new(1, 129), 2.0, [1.0; 4], 160, None);
    // θ·x up to ±1e4 (features at FEATURE_MAX): the softplus and sigmoid tails.
    add(
        "logits to +1e4",
        Dims::new(96, 48),
        FEATURE_MAX,
        [3.3, 3.3, 3.3, 0.0],
        170,
        None,
    );
    add(
        "logits to -1e4",
        Dims::new(96, 48),
        FEATURE_MAX,
        [-3.3, -3.3, -3.3, 0.0],
        171,
        None,
    );
    add(
        "all calm (y = 0)",
        Dims::new(96, 48),
        1.0,
        [1.0; 4],
        172,
        Some(0.0),
    );
    add(
        "all splash (y = 1)",
        Dims::new(96, 48),
        1.0,
        [1.0; 4],
        173,
        Some(1.0),
    );
    out
}

/// One layer of one frame: world depth (NaN without fluid) and optional 3-channel velocity.
pub type LayerInput = (Vec<f32>, Option<Vec<f32>>);

/// A short synthetic sequence for the full analysis: per frame, per layer, world depth
/// (NaN without fluid) and 3-channel velocity.
#[derive(Clone, Debug)]
pub struct Sequence {
    /// What it exercises.
    pub name: String,
    /// Image size.
    pub dims: Dims,
    /// `frames[k][l]` = (world depth, velocity) of layer l in frame k.
    pub frames: Vec<Vec<LayerInput>>,
    /// World length of one unit of normalised depth (the scene's size, `L`).
    pub depth_scale: f32,
}

impl Sequence {
    /// The scene scales of the sequence: the paper's particle diameter and pixel for a
    /// scene of size 1, scaled with `L` (so every feature is the same at any `L`).
    pub fn scales(&self) -> spindrift_core::SceneScales {
        let l = self.depth_scale;
        spindrift_core::SceneScales::new(0.0078 * l, 0.0052 * l, l)
    }
}

/// Travelling waves over a calm tank; from frame `splash.0` until before `splash.1` a
/// splash breaks the surface near the right wall (depth noise and fast vertical velocity),
/// so that θ moves and y rises there, then decays. Layers below the surface are peeled
/// 3–4 d_p apart with holes. The scene has size `l` (lengths × l, velocities × √l).
pub fn sequence(
    name: &str,
    dims: Dims,
    n_frames: u32,
    n_layers: usize,
    l: f32,
    splash: (u32, u32),
) -> Sequence {
    let (w, h) = (dims.width as usize, dims.height as usize);
    let vs = l.sqrt();
    let mut frames = Vec::new();
    for k in 0..n_frames {
        let mut r = Rng::new(200 + k, 8);
        let mut surface = vec![0.0f32; w * h];
        let mut vel = vec![0.0f32; 3 * w * h];
        for z in 0..h {
            for x in 0..w {
                let i = z * w + x;
                let phase = x as f32 * 0.2 - k as f32 * 0.3;
                let (cx, cz) = (x as f32 - 0.75 * w as f32, z as f32 - 0.5 * h as f32);
                surface[i] = 0.3 + 0.005 * phase.sin() + 0.001 * (r.u() - 0.5);
                vel[3 * i] = 0.2 * phase.cos();
                if (splash.0..splash.1).contains(&k) && cx * cx + cz * cz < 0.03 * (w * h) as f32 {
                    surface[i] += 0.04 * (r.u() - 0.5);
                    vel[3 * i + 1] = 2.0 * (r.u() - 0.5);
                }
            }
        }
        // A dry strip along the left wall: no fluid.
        for z in 0..h {
            for x in 0..3.min(w) {
                surface[z * w + x] = f32::NAN;
            }
        }
        let mut layers_k = Vec::new();
        let mut above = surface;
        for layer in 0..n_layers {
            if layer > 0 {
                above = above
                    .iter()
                    .map(|&a| {
                        if a.is_finite() && r.u() > 0.1 {
                            a + 0.0078 * (3.0 + r.u())
                        } else {
                            f32::NAN
                        }
                    })
                    .collect();
            }
            let world: Vec<f32> = above.iter().map(|&v| v * l).collect();
            let v = vel
                .iter()
                .map(|&v| v * vs * (1.0 - 0.2 * layer as f32))
                .collect();
            layers_k.push((world, Some(v)));
        }
        frames.push(layers_k);
    }
    Sequence {
        name: name.into(),
        dims,
        frames,
        depth_scale: l,
    }
}
