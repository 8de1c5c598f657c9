//! The synthetic sequence of `analysis_cpu` analysed on the wgpu backend, and compared with
//! the CPU frame by frame.
//!
//! `cargo run --release -p spindrift-examples --features wgpu --example analysis_wgpu`
//! Without a Vulkan adapter it exits with the fix in its message (install
//! `mesa-vulkan-drivers`).

#[path = "analysis_cpu.rs"]
mod analysis;

use spindrift_core::traits::Backend;

fn main() {
    let gpu = match spindrift_wgpu::WgpuBackend::new() {
        Ok(g) => g,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    let cpu = spindrift_cpu::CpuBackend::new();
    let (g, c) = match (analysis::analyse(&gpu), analysis::analyse(&cpu)) {
        (Ok(g), Ok(c)) => (g, c),
        (Err(e), _) => {
            eprintln!("error (wgpu): {e}");
            std::process::exit(1);
        }
        (_, Err(e)) => {
            eprintln!("error (cpu): {e}");
            std::process::exit(1);
        }
    };
    analysis::print(&format!("wgpu on {}", gpu.name()), &g);
    println!("frame  max |y_wgpu - y_cpu|");
    for (k, (a, b)) in g.iter().zip(&c).enumerate() {
        let d =
            a.y.iter()
                .zip(&b.y)
                .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
        println!("{k:>5}  {d:.2e}");
    }
}
