//! `spindrift bench` (the paper's Table 1 for the presets), `spindrift bench table2`
//! (pouring with #D = 1…5 and λ = 1…4·d_p) and `spindrift bench growth` (how the analysis
//! grows with pixels, #D and the filter radius).
//!
//! Tables 1 and 2 run `run`'s own [`Pipeline`] (`step_frame`, the code path of
//! `spindrift run`) and take medians of the per-stage milliseconds of its `stats.jsonl`
//! over the frames after the warm-up. A stage the table reports for a scene must have run
//! in every timed frame; otherwise the bench fails naming it (a stage a scene does not
//! run is printed as `–`).

use crate::backend::BackendChoice;
use crate::bench::{median, synthetic_frame};
use anyhow::{bail, Context, Result};
use spindrift_core::analysis::Analyzer;
use spindrift_core::traits::AnalysisBackend;
use spindrift_core::{AnalysisParams, Dims, SceneScales};
use spindrift_pipeline::scene::{self, Scene, PRESETS};
use spindrift_pipeline::{FrameStats, Pipeline};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options of the Table 1 / Table 2 benches.
#[derive(clap::Args, Clone, Debug)]
pub struct TableArgs {
    /// Timed frames per scene (after the warm-up).
    #[arg(long, default_value_t = 40)]
    pub frames: u32,
    /// Frames simulated before timing starts.
    #[arg(long, default_value_t = 20)]
    pub warmup: u32,
    /// Presets (comma separated) [all four]; Table 1 only.
    #[arg(long, value_delimiter = ',')]
    pub presets: Vec<String>,
    /// Scene overrides `section.key=VALUE` applied to every scene (e.g. a smaller grid).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Write the table as CSV here too.
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

/// One row of Table 1 / Table 2 (medians in ms per frame).
#[derive(Clone, Debug)]
pub struct TableRow {
    /// Scene name.
    pub scene: String,
    /// Fluid particles (median over the timed frames).
    pub fp: usize,
    /// Grid resolution.
    pub grid: [u32; 3],
    /// Most diffuse particles alive in any timed frame.
    pub dpm: u64,
    /// Depth-buffer resolution.
    pub dbr: (u32, u32),
    /// Stage medians.
    pub flip: f64,
    /// AN (layer 0).
    pub an: f64,
    /// DP (None: not run).
    pub dp: Option<f64>,
    /// CAP: depth and velocity capture and peeling of all layers (not a column of the
    /// paper, whose "Other" held it).
    pub cap: f64,
    /// Other, as the paper names it: the solid work (boundaries, solid velocities; the
    /// paper's deformable solids and coupling). None: a scene without solids.
    pub other: Option<f64>,
    /// #D.
    pub layers: usize,
    /// λ in particle diameters (None for #D = 1).
    pub lambda: Option<f32>,
    /// AND, ANL, DPP (None: not run).
    pub and_: Option<f64>,
    /// ANL.
    pub anl: Option<f64>,
    /// DPP.
    pub dpp: Option<f64>,
    /// REN: the CPU render (`spindrift_render`) of the frame at 1280×720, fluid and
    /// whitewater (Table 1 only; None: not measured).
    pub ren: Option<f64>,
    /// MESH: the splashsurf surface mesh of the frame's fluid (Table 1 only).
    pub mesh: Option<f64>,
}

/// REN and MESH are measured on every `RENDER_EVERY`-th timed frame (the first included).
pub const RENDER_EVERY: u32 = 4;

/// Renders and meshes frames of a running pipeline for Table 1's REN and MESH columns.
struct FrameLook {
    renderer: spindrift_render::Renderer,
    domain: spindrift_render::Domain,
    solids: Vec<spindrift_render::SolidTrack>,
    ren: Vec<f64>,
    mesh: Vec<f64>,
}

impl FrameLook {
    fn new(s: &Scene) -> Result<Self> {
        use spindrift_render::{Camera, Domain, Look, Renderer};
        let max = glam::Vec3::from_array(s.flip.grid.size());
        let renderer = Renderer::new(
            Camera::three_quarter(glam::Vec3::ZERO, max, 1280, 720),
            Look::default(),
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(Self {
            renderer,
            domain: Domain {
                min: glam::Vec3::ZERO,
                max,
                particle_diameter: s.particle_diameter,
            },
            solids: crate::render::solids(s),
            ren: Vec::new(),
            mesh: Vec::new(),
        })
    }

    fn measure<B: AnalysisBackend>(&mut self, p: &Pipeline<B>, time: f64) -> Result<()>
    where
        B::Error: std::error::Error + Send + Sync + 'static,
    {
        use spindrift_render::{Class, DiffusePoint, Frame};
        let fluid = p.solver().positions();
        let diffuse: Vec<DiffusePoint> = p
            .diffuse()
            .unwrap_or(&[])
            .iter()
            .map(|d| DiffusePoint {
                position: d.position,
                class: Class::from_code(d.class() as u8).unwrap_or(Class::Spray),
            })
            .collect();
        let solids: Vec<_> = self.solids.iter().map(|s| s.at(time)).collect();
        let frame = Frame {
            fluid,
            diffuse: &diffuse,
            solids: &solids,
        };
        self.renderer
            .render(&self.domain, &frame)
            .map_err(|e| anyhow::anyhow!("render: {e}"))?;
        self.ren.push(self.renderer.timings.total());
        let t = Instant::now();
        spindrift_render::mesh::reconstruct(
            fluid,
            self.domain.particle_diameter,
            &spindrift_render::mesh::MeshParams::default(),
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?;
        self.mesh.push(t.elapsed().as_secs_f64() * 1e3);
        Ok(())
    }
}

/// Runs `scene` for `warmup + frames` frames on backend `b` (after `prepare`, which moves
/// the backend's optional stages onto it) and takes the medians.
fn measure<B: AnalysisBackend>(
    scene: Scene,
    b: B,
    a: &TableArgs,
    look: bool,
    prepare: impl FnOnce(&mut Pipeline<B>) -> Result<()>,
) -> Result<TableRow>
where
    B::Error: std::error::Error + Send + Sync + 'static,
{
    let name = scene.name.clone();
    let multi = scene.layers > 1;
    let solids = !scene.solids.is_empty();
    let diffuse = scene.diffuse_enabled;
    let row0 = TableRow {
        scene: name.clone(),
        fp: 0,
        grid: [scene.flip.grid.nx, scene.flip.grid.ny, scene.flip.grid.nz],
        dpm: 0,
        dbr: (scene.capture.width, scene.capture.height),
        flip: 0.0,
        an: 0.0,
        dp: None,
        cap: 0.0,
        other: None,
        layers: scene.layers,
        lambda: multi.then_some(scene.scales.lambda / scene.particle_diameter),
        and_: None,
        anl: None,
        dpp: None,
        ren: None,
        mesh: None,
    };
    let mut looks = look.then(|| FrameLook::new(&scene)).transpose()?;
    let mut p = Pipeline::with_backend(scene, b)?;
    prepare(&mut p)?;
    let mut stats: Vec<FrameStats> = Vec::new();
    for k in 0..a.warmup + a.frames {
        let fo = p.step_frame()?;
        eprint!("\r{name}: frame {k}   ");
        if k >= a.warmup {
            if let Some(l) = looks.as_mut() {
                if (k - a.warmup).is_multiple_of(RENDER_EVERY) {
                    l.measure(&p, fo.stats.time)?;
                }
            }
            stats.push(fo.stats);
        }
    }
    eprintln!();
    // Every stage reported must have run in every timed frame.
    for s in &stats {
        let check = |stage: &str, ms: f64| -> Result<()> {
            if ms > 0.0 {
                Ok(())
            } else {
                bail!(
                    "{name}: stage {stage} was skipped in frame {} (reported 0 ms)",
                    s.frame
                )
            }
        };
        check("FLIP", s.flip)?;
        check("AN", s.an)?;
        if diffuse {
            check("DP", s.dp)?;
        }
        if multi {
            check("AND", s.and_)?;
            check("ANL", s.anl)?;
            if diffuse {
                check("DPP", s.dpp)?;
            }
        }
    }
    let med = |f: &dyn Fn(&FrameStats) -> f64| median(stats.iter().map(f).collect());
    Ok(TableRow {
        fp: med(&|s| s.fluid_particles as f64) as usize,
        dpm: stats
            .iter()
            .map(|s| s.diffuse.spray + s.diffuse.foam + s.diffuse.bubble)
            .max()
            .unwrap_or(0),
        // FLIP without the solid work, which is Other.
        flip: med(&|s| s.flip - s.flip_stages.solids),
        an: med(&|s| s.an),
        dp: diffuse.then(|| med(&|s| s.dp)),
        cap: med(&|s| s.capture + s.peel),
        other: solids.then(|| med(&|s| s.flip_stages.solids)),
        and_: multi.then(|| med(&|s| s.and_)),
        anl: multi.then(|| med(&|s| s.anl)),
        dpp: (multi && diffuse).then(|| med(&|s| s.dpp)),
        ren: looks.as_ref().map(|l| median(l.ren.clone())),
        mesh: looks.as_ref().map(|l| median(l.mesh.clone())),
        ..row0
    })
}

fn measure_on(scene: Scene, backend: BackendChoice, a: &TableArgs, look: bool) -> Result<TableRow> {
    match backend {
        BackendChoice::Cpu => measure(scene, spindrift_cpu::CpuBackend::new(), a, look, |_| Ok(())),
        BackendChoice::Wgpu => {
            #[cfg(feature = "wgpu")]
            {
                // The same stages on the GPU as `run --backend wgpu`: analysis, capture and
                // peeling, the diffuse stage (FLIP stays on the CPU).
                measure(scene, spindrift_wgpu::WgpuBackend::new()?, a, look, |p| {
                    p.use_gpu_capture();
                    Ok(p.use_gpu_diffuse()?)
                })
            }
            #[cfg(not(feature = "wgpu"))]
            Err(crate::backend::wgpu_unavailable())
        }
    }
}

const HEADER: [&str; 18] = [
    "scene",
    "#FP",
    "GR",
    "#DPM",
    "paper #DPM",
    "DBR",
    "FLIP",
    "AN",
    "DP",
    "CAP",
    "Other",
    "#D",
    "λ/d_p",
    "AND",
    "ANL",
    "DPP",
    "REN",
    "MESH",
];

/// The paper's #DPM (Table 1; its #DPM and DBR cells are printed swapped) for a preset.
pub fn paper_dpm(scene: &str) -> Option<u64> {
    match scene {
        "dam-break" => Some(108_200),
        "interaction" => Some(49_600),
        "pouring" => Some(38_700),
        "waterfall" => Some(40_800),
        _ => None,
    }
}

fn cells(r: &TableRow) -> Vec<String> {
    let o = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{v:.2}"));
    vec![
        r.scene.clone(),
        format!("{:.1}k", r.fp as f64 / 1e3),
        format!("{}×{}×{}", r.grid[0], r.grid[1], r.grid[2]),
        r.dpm.to_string(),
        paper_dpm(&r.scene).map_or("–".to_string(), |v| format!("{:.1}k", v as f64 / 1e3)),
        format!("{}×{}", r.dbr.0, r.dbr.1),
        format!("{:.1}", r.flip),
        format!("{:.2}", r.an),
        o(r.dp),
        format!("{:.2}", r.cap),
        o(r.other),
        r.layers.to_string(),
        r.lambda.map_or("–".to_string(), |v| format!("{v:.1}")),
        o(r.and_),
        o(r.anl),
        o(r.dpp),
        o(r.ren),
        o(r.mesh),
    ]
}

/// Prints the table and writes the CSV (atomically) when asked.
fn emit(title: &str, rows: &[TableRow], csv: Option<&Path>) -> Result<()> {
    let body: Vec<Vec<String>> = rows.iter().map(cells).collect();
    let widths: Vec<usize> = (0..HEADER.len())
        .map(|c| {
            body.iter()
                .map(|r| r[c].chars().count())
                .chain([HEADER[c].chars().count()])
                .max()
                .unwrap_or(0)
        })
        .collect();
    println!("{title}");
    let line = |r: &[String]| {
        r.iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c:>w$}"))
            .collect::<Vec<_>>()
            .join("  ")
    };
    println!("{}", line(&HEADER.map(String::from)));
    for r in &body {
        println!("{}", line(r));
    }
    if let Some(path) = csv {
        let mut text = HEADER.join(",") + "\n";
        for r in &body {
            text.push_str(&r.join(","));
            text.push('\n');
        }
        spindrift_pipeline::io::write_atomic(path, |f| {
            use std::io::Write;
            Ok(f.write_all(text.as_bytes())?)
        })
        .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

fn check(a: &TableArgs) -> Result<()> {
    if a.frames == 0 {
        bail!("--frames must be at least 1");
    }
    Ok(())
}

/// Table 1: the presets.
pub fn table1(backend: BackendChoice, a: &TableArgs) -> Result<()> {
    check(a)?;
    let names: Vec<String> = if a.presets.is_empty() {
        PRESETS.iter().map(|(n, _)| n.to_string()).collect()
    } else {
        a.presets.clone()
    };
    // Every scene is loaded (and so validated) before the first one runs.
    let scenes = names
        .iter()
        .map(|n| scene::load(n, &a.sets))
        .collect::<Result<Vec<_>, _>>()?;
    let mut rows = Vec::new();
    for s in scenes {
        rows.push(measure_on(s, backend, a, true)?);
    }
    emit(
        &format!(
            "Table 1 ({backend:?}): medians over {} frames after {} warm-up frames, ms per frame (REN: CPU render at 1280×720, MESH: surface mesh, every {RENDER_EVERY}th timed frame)",
            a.frames, a.warmup
        ),
        &rows,
        a.csv.as_deref(),
    )
}

/// Table 2: the pouring scene with #D = 1…5 and λ = 1…4·d_p.
pub fn table2(backend: BackendChoice, a: &TableArgs) -> Result<()> {
    check(a)?;
    let mut scenes = Vec::new();
    for layers in 1..=5u32 {
        let lambdas: &[f32] = if layers == 1 {
            &[2.0]
        } else {
            &[1.0, 2.0, 3.0, 4.0]
        };
        for &l in lambdas {
            let mut sets = a.sets.clone();
            sets.push(format!("analysis.layers={layers}"));
            sets.push(format!("analysis.lambda={l:.1}"));
            scenes.push(scene::load("pouring", &sets)?);
        }
    }
    let mut rows = Vec::new();
    for s in scenes {
        rows.push(measure_on(s, backend, a, false)?);
    }
    emit(
        &format!(
            "Table 2 ({backend:?}, pouring): medians over {} frames after {} warm-up frames, ms per frame",
            a.frames, a.warmup
        ),
        &rows,
        a.csv.as_deref(),
    )
}

/// Options of `bench growth`.
#[derive(clap::Args, Clone, Debug)]
pub struct GrowthArgs {
    /// Timed frames per point.
    #[arg(long, default_value_t = 30)]
    pub repeat: u32,
    /// Write the three tables as one CSV (`table,x,median_ms`) here too.
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

/// Median ms of one frame's analysis (every layer + the level analysis) on synthetic
/// frames: layer l is the frame offset by l·3·d_p, so the level features see gaps.
fn analysis_ms<B: AnalysisBackend>(b: &B, dims: Dims, layers: usize, repeat: u32) -> Result<f64>
where
    B::Error: std::error::Error + Send + Sync + 'static,
{
    let dp = 1.0 / 288.0;
    let scales = SceneScales::new(dp, dp, 1.0);
    let mut an = Analyzer::new(b, dims, layers, AnalysisParams::default(), scales)?;
    let frames: Vec<_> = (0..8).map(|k| synthetic_frame(dims, k)).collect();
    let mut scratch = vec![0.0f32; 4 * dims.len()];
    let mut y = vec![0.0f32; dims.len()];
    let mut times = Vec::new();
    let warm = 20;
    for k in 0..warm + repeat {
        let (d, v) = &frames[(k % 8) as usize];
        for l in 0..layers {
            let dl: Vec<f32> = d.iter().map(|x| x + (3 * l) as f32 * dp).collect();
            an.set_layer(b, l, &dl, Some(v), &mut scratch)?;
        }
        let t = Instant::now();
        for l in 0..layers {
            an.analyze_layer(b, l)?;
        }
        an.analyze_levels(b)?;
        b.download(an.y(0), &mut y)?;
        if k >= warm {
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        an.end_frame(b)?;
    }
    Ok(median(times))
}

/// Growth tables on the CPU backend.
pub fn growth(a: &GrowthArgs) -> Result<()> {
    if a.repeat == 0 {
        bail!("--repeat must be at least 1");
    }
    let b = spindrift_cpu::CpuBackend::new();
    let mut csv = String::from("table,x,median_ms\n");
    println!("analysis (#D = 1) against pixels, base 288×144:");
    println!(
        "{:>6} {:>10} {:>10} {:>12} {:>8}",
        "scale", "size", "pixels", "median_ms", "ratio"
    );
    let mut base = None;
    for (s, (w, h)) in [
        (0.25, (144, 72)),
        (1.0, (288, 144)),
        (4.0, (576, 288)),
        (16.0, (1152, 576)),
    ] {
        let ms = analysis_ms(&b, Dims::new(w, h), 1, a.repeat)?;
        let r = ms / *base.get_or_insert(ms);
        println!(
            "{s:>6} {:>10} {:>10} {ms:>12.3} {r:>8.2}",
            format!("{w}×{h}"),
            w * h
        );
        csv.push_str(&format!("pixels,{},{ms}\n", w * h));
    }
    println!("analysis against #D at 288×144 (every layer + level analysis):");
    println!("{:>6} {:>12} {:>8}", "#D", "median_ms", "ratio");
    let mut base = None;
    for layers in 1..=5 {
        let ms = analysis_ms(&b, Dims::new(288, 144), layers, a.repeat)?;
        let r = ms / *base.get_or_insert(ms);
        println!("{layers:>6} {ms:>12.3} {r:>8.2}");
        csv.push_str(&format!("layers,{layers},{ms}\n"));
    }
    println!("guided filter against r at 288×144:");
    println!("{:>6} {:>12} {:>8}", "r", "median_ms", "ratio");
    let dims = Dims::new(288, 144);
    let img = crate::bench::depth_like(dims, 1);
    let mut out = vec![0.0f32; dims.len()];
    let mut base = None;
    for r in [1u32, 2, 3, 5, 7, 10, 15, 20] {
        let mut times = Vec::new();
        for _ in 0..(10 * a.repeat) {
            let t = Instant::now();
            spindrift_cpu::guided::guided_filter(dims, &img, r, 0.01, &mut out)?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let ms = median(times);
        let q = ms / *base.get_or_insert(ms);
        println!("{r:>6} {ms:>12.4} {q:>8.2}");
        csv.push_str(&format!("radius,{r},{ms}\n"));
    }
    if let Some(p) = &a.csv {
        spindrift_pipeline::io::write_atomic(p, |f| {
            use std::io::Write;
            Ok(f.write_all(csv.as_bytes())?)
        })?;
    }
    Ok(())
}
