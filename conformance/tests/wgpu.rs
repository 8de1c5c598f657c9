//! The conformance suite on the wgpu backend, against the float64 reference and the CPU
//! backend. Under `CI=true` a missing adapter fails; elsewhere each test prints
//! `SKIP: no GPU adapter (…)` and returns.
#![cfg(feature = "wgpu")]

use spindrift_core::traits::Backend;

spindrift_conformance::conformance_tests!(
    spindrift_conformance::wgpu_or_skip(),
    Some(spindrift_conformance::cpu())
);

#[test]
fn adapter_name_is_reported() {
    let Some(g) = spindrift_conformance::wgpu_or_skip() else {
        return;
    };
    let info = g.adapter_info();
    eprintln!(
        "adapter: {} ({:?}, {})",
        info.name, info.device_type, info.driver_info
    );
    assert!(!g.name().trim().is_empty(), "the adapter has no name");
}

#[test]
fn seeding_matches_reference() {
    let _serial = spindrift_conformance::serial();
    let Some(g) = spindrift_conformance::wgpu_or_skip() else {
        return;
    };
    spindrift_conformance::check(spindrift_conformance::seeding::seeding_wgpu(g));
}
