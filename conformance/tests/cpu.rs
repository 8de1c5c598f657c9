//! The conformance suite on the CPU backend, against the float64 reference.

spindrift_conformance::conformance_tests!(Some(spindrift_conformance::cpu()), None);
