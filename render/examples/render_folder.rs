//! Renders a folder of `spindrift run` outputs with the library alone:
//! `cargo run --release -p spindrift-render --example render_folder -- IN OUT [W H]`.

use spindrift_render::mesh::MeshParams;
use spindrift_render::movie::MovieFormat;
use spindrift_render::sequence::{render_folder, FolderOptions, Outputs};
use std::path::PathBuf;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 3 {
        eprintln!("usage: render_folder IN OUT [WIDTH HEIGHT]");
        std::process::exit(2);
    }
    let num = |i: usize, d: u32| a.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let opts = FolderOptions {
        fluid: Default::default(),
        size: [num(3, 640), num(4, 360)],
        eye: None,
        target: None,
        fov: None,
        domain: None,
        particle_diameter: None,
        solids: Vec::new(),
        look: Default::default(),
        outputs: Outputs {
            dir: PathBuf::from(&a[2]),
            mesh: false,
            pov: false,
            movie: MovieFormat::None,
            fps: 0.0,
            mesh_params: MeshParams::default(),
        },
        every: 1,
        renderer: None,
    };
    match render_folder(&PathBuf::from(&a[1]), &opts) {
        Ok(r) => println!(
            "{} frames, domain {:?} ({}, d_p {}), passes {:?}",
            r.frames, r.domain, r.domain_from, r.diameter_from, r.passes
        ),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
