//! The conformance suite on the CPU backend, against the float64 reference.

spindrift_conformance::conformance_tests!(Some(spindrift_conformance::cpu()), None);

#[test]
fn seeding_matches_reference() {
    let _serial = spindrift_conformance::serial();
    spindrift_conformance::check(spindrift_conformance::seeding::seeding_cpu());
}

#[test]
fn classify_matches_reference() {
    let _serial = spindrift_conformance::serial();
    let cpu = spindrift_conformance::cpu();
    spindrift_conformance::check(spindrift_conformance::particles::classification(cpu, None));
}

#[test]
fn advect_matches_reference() {
    let _serial = spindrift_conformance::serial();
    let cpu = spindrift_conformance::cpu();
    spindrift_conformance::check(spindrift_conformance::particles::advection(cpu, None));
}

#[test]
fn compact_matches_reference() {
    let _serial = spindrift_conformance::serial();
    let cpu = spindrift_conformance::cpu();
    spindrift_conformance::check(spindrift_conformance::particles::compaction(cpu));
}
