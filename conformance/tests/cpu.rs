//! The conformance suite on the CPU backend, against the float64 reference.

spindrift_conformance::conformance_tests!(Some(spindrift_conformance::cpu()), None);

#[test]
fn seeding_matches_reference() {
    let _serial = spindrift_conformance::serial();
    spindrift_conformance::check(spindrift_conformance::seeding::seeding_cpu());
}
