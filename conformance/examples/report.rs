//! Prints the conformance table: every stage, every backend, mean and max error and ULPs,
//! against the float64 reference (and wgpu against the CPU), with the tolerance applied.
//!
//! `cargo run --release -p spindrift-conformance --features wgpu --example report`

use spindrift_conformance::{particles, seeding, suite, table_header};
use spindrift_cpu::CpuBackend;

fn print(outcomes: &[suite::Outcome]) -> bool {
    let mut ok = true;
    for o in outcomes {
        println!("{}", o.line());
        ok &= o.passes();
    }
    ok
}

fn main() {
    let cpu = CpuBackend::new();
    println!("{}", table_header());
    #[allow(unused_mut)] // only the wgpu part updates it
    let mut ok = match suite::all(&cpu, None).and_then(|mut o| {
        o.extend(seeding::seeding_cpu()?);
        o.extend(particles::classification(&cpu, None)?);
        o.extend(particles::advection(&cpu, None)?);
        o.extend(particles::compaction(&cpu)?);
        Ok(o)
    }) {
        Ok(o) => print(&o),
        Err(e) => {
            eprintln!("error: {e}");
            false
        }
    };
    #[cfg(feature = "wgpu")]
    match spindrift_wgpu::WgpuBackend::new() {
        Ok(g) => {
            eprintln!("adapter: {}", g.adapter_info().name);
            match suite::all(&g, Some(&cpu)).and_then(|mut o| {
                o.extend(seeding::seeding_wgpu(&g)?);
                o.extend(particles::classification(&g, Some(&cpu))?);
                o.extend(particles::advection(&g, Some(&cpu))?);
                o.extend(particles::compaction(&g)?);
                o.extend(particles::seeding_pool(&g, &cpu)?);
                Ok(o)
            }) {
                Ok(o) => ok &= print(&o),
                Err(e) => {
                    eprintln!("error: {e}");
                    ok = false;
                }
            }
        }
        Err(e) => eprintln!("SKIP: {e}"),
    }
    if !ok {
        std::process::exit(1);
    }
}
