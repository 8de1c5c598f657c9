//! The background pass (CPU twin: `spindrift_render::background`): a full-screen pass
//! that ray traces the sky, the floor, the solids and the far walls per pixel, into an
//! Rgba32Float target (rgb: linear colour, a: opaque view depth, `EMPTY` for the sky).
//! Solids are a storage buffer of [`GpuSolid`]; terrain heights another, flattened.

use crate::common::{self, GpuView, Growable, Target};
use crate::context::Gpu;
use crate::error::GpuRenderError;
use crate::shaders::{Shader, COMMON, OPTICS};
use bytemuck::{Pod, Zeroable};
use spindrift_render::{Domain, Look, Solid, View};

/// The module: common + optics + background.wgsl.
pub(crate) const SHADER: Shader = Shader {
    name: "background",
    parts: &[COMMON, OPTICS, include_str!("../shaders/background.wgsl")],
    params_size: Some(std::mem::size_of::<Params>()),
    fragment_entries: &["fs_main"],
};

/// background.wgsl `Params`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub(crate) struct Params {
    view: GpuView,
    dom_min: [f32; 3],
    d_p: f32,
    dom_max: [f32; 3],
    wall_alpha: f32,
    checker: u32,
    n_solids: u32,
    _pad: [u32; 2],
}
const _: () = assert!(std::mem::size_of::<Params>() == 128);

/// background.wgsl `Solid`: kind 0 sphere (a = centre, radius), 1 box (a.xyz = min,
/// b.xyz = max), 2 terrain (`nx` × `nz` heights from `offset`, a.w = the highest).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub(crate) struct GpuSolid {
    kind: u32,
    nx: u32,
    nz: u32,
    offset: u32,
    a: [f32; 4],
    b: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<GpuSolid>() == 48);

/// The solids of a frame as uploaded, with the flattened terrain heights. A terrain whose
/// grid the CPU's `terrain_height` rejects (fewer than 2 × 2 samples, ragged rows) is never
/// hit there, so it is left out.
fn pack_solids(
    solids: &[Solid],
    dom: &Domain,
) -> Result<(Vec<GpuSolid>, Vec<f32>), GpuRenderError> {
    let mut out = Vec::with_capacity(solids.len());
    let mut heights = Vec::new();
    for s in solids {
        match s {
            Solid::Sphere { center, radius } => out.push(GpuSolid {
                kind: 0,
                a: [center.x, center.y, center.z, *radius],
                ..GpuSolid::default()
            }),
            Solid::Box { min, max } => out.push(GpuSolid {
                kind: 1,
                a: [min.x, min.y, min.z, 0.0],
                b: [max.x, max.y, max.z, 0.0],
                ..GpuSolid::default()
            }),
            Solid::Terrain { heights: rows } => {
                let nz = rows.len();
                let nx = rows.first().map_or(0, Vec::len);
                if nx < 2 || nz < 2 || rows.iter().any(|r| r.len() != nx) {
                    continue;
                }
                // hit_terrain's `top`.
                let top = rows.iter().flatten().fold(dom.min.y, |m, &h| m.max(h));
                let offset = u32::try_from(heights.len())
                    .ok()
                    .filter(|o| (*o as u64) + (nx * nz) as u64 <= u32::MAX as u64)
                    .ok_or_else(|| GpuRenderError::device("terrain: too many height samples"))?;
                heights.extend(rows.iter().flatten());
                out.push(GpuSolid {
                    kind: 2,
                    nx: nx as u32,
                    nz: nz as u32,
                    offset,
                    a: [0.0, 0.0, 0.0, top],
                    b: [0.0; 4],
                });
            }
        }
    }
    Ok((out, heights))
}

/// The pass: pipeline, layout, uniform, solid buffers and its target.
pub(crate) struct Background {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    params: wgpu::Buffer,
    solids: Growable,
    heights: Growable,
    /// rgb: linear colour; a: opaque view depth.
    pub target: Target,
}

impl Background {
    /// Builds the pipeline and a `w` × `h` target.
    pub fn new(gpu: &Gpu, w: u32, h: u32) -> Background {
        let module = gpu.module(&SHADER);
        let frag = wgpu::ShaderStages::FRAGMENT;
        let layout = common::bind_group_layout(
            gpu,
            "background",
            &[
                common::uniform_entry(0, frag, std::mem::size_of::<Params>()),
                common::storage_entry(1, frag),
                common::storage_entry(2, frag),
            ],
        );
        let pl = common::pipeline_layout(gpu, "background", &layout);
        let format = wgpu::TextureFormat::Rgba32Float;
        let pipeline = common::pipeline(
            gpu,
            "background",
            &module,
            &pl,
            "fs_main",
            format,
            None,
            None,
        );
        Background {
            pipeline,
            layout,
            params: common::uniform_buffer(gpu, "background params", std::mem::size_of::<Params>()),
            solids: Growable::new(gpu, "background solids"),
            heights: Growable::new(gpu, "terrain heights"),
            target: common::target(gpu, "background", w, h, format),
        }
    }

    /// Uploads the frame's solids and records the pass.
    pub fn encode(
        &mut self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        view: &View,
        dom: &Domain,
        solids: &[Solid],
        look: &Look,
    ) -> Result<(), GpuRenderError> {
        let (packed, heights) = pack_solids(solids, dom)?;
        let params = Params {
            view: GpuView::new(view),
            dom_min: dom.min.to_array(),
            d_p: dom.particle_diameter,
            dom_max: dom.max.to_array(),
            wall_alpha: look.wall_alpha,
            checker: u32::from(look.checker),
            n_solids: packed.len() as u32,
            _pad: [0; 2],
        };
        gpu.queue
            .write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        self.solids.upload(gpu, bytemuck::cast_slice(&packed))?;
        self.heights.upload(gpu, bytemuck::cast_slice(&heights))?;
        let bg = common::bind_group(
            gpu,
            "background",
            &self.layout,
            &[
                self.params.as_entire_binding(),
                self.solids.buffer().as_entire_binding(),
                self.heights.buffer().as_entire_binding(),
            ],
        );
        common::fullscreen(
            encoder,
            "background",
            &self.pipeline,
            &bg,
            &self.target.view,
        );
        Ok(())
    }
}
