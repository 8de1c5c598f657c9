//! # spindrift-conformance
//!
//! One suite, generic over the kernel traits ([`suite`]), run against every backend: each
//! stage's output is compared with the float64 reference (`spindrift_core::reference`, and
//! [`mod@reference`] for the stages it lacks) and, for a GPU backend, with the CPU backend —
//! the reference implementation of every kernel. Inputs are seeded ([`cases`]) and include
//! the stiff and extreme cases. Tolerances come from the one table [`TOLERANCES`]; the suite
//! prints mean and max error and ULPs per stage so that the table stays honest.
//!
//! ```text
//! cargo test -p spindrift-conformance                      # CPU against the reference
//! cargo test -p spindrift-conformance --features wgpu      # and wgpu against both
//! cargo run  -p spindrift-conformance --features wgpu --example report   # the table
//! ```
//! Under `CI=true` a missing GPU adapter fails the wgpu tests; elsewhere they print
//! `SKIP: no GPU adapter (…)` and return.
#![warn(missing_docs)]

pub mod advect;
pub mod analysis;
pub mod capture;
pub mod capture_frame;
pub mod cases;
pub mod classify;
pub mod compact;
pub mod compare;
pub mod image;
pub mod particles;
pub mod regression;
/// The float64 oracles of the level features, the blend and the whole analysis: the
/// `spindrift-reference` crate, which the `spindrift` binary uses too.
pub use spindrift_reference as reference;
pub mod seeding;
pub mod suite;

/// The tolerance of one stage: an element passes when its absolute error is within
/// `max_abs` **or** it is within `max_ulp` ULPs of the oracle (rounded to f32); the stage
/// passes when every element does and the mean absolute error is within `mean_abs`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    /// Stage name (the `<stage>_matches_reference` test).
    pub stage: &'static str,
    /// Largest ULP distance accepted where the absolute bound is exceeded.
    pub max_ulp: u64,
    /// Largest absolute error accepted where the ULP bound is exceeded (for
    /// `logistic_moments` in units of the component's Σ|term|, see [`suite::moment_scale`]).
    pub max_abs: f64,
    /// Largest mean absolute error.
    pub mean_abs: f64,
}

/// 2⁻²⁴, the unit round-off of f32.
pub const U32: f64 = 1.0 / 16_777_216.0;

/// The one table of tolerances.
pub const TOLERANCES: &[Tolerance] = &[
    // Errors in units of the image's largest |value|. The two-float sums keep the GPU within
    // an ULP of the correctly rounded value like the CPU's float64 sums; the absolute bound
    // covers outputs far below the image's magnitude (near 0), whose ULP is far below the
    // rounding of the window's larger values.
    Tolerance {
        stage: "guided_filter",
        max_ulp: 4,
        max_abs: 2.0 * U32,
        // Rounding to f32 alone averages a quarter of an ULP against float64.
        mean_abs: 0.5 * U32,
    },
    // Features reach FEATURE_MAX = 1e3, so ULPs judge the large ones. The curvature's terms
    // cancel on a rough surface: x2's error is measured in units of the size of its terms
    // (reference::surface_feature_scales); x1 and x3 absolutely.
    Tolerance {
        stage: "surface_features",
        max_ulp: 4,
        max_abs: 1e-6,
        mean_abs: 1e-7,
    },
    // The reference forms world depths d·depth_scale in f32 as the core does; after that the
    // differences of eq. 13–14 are exact or within an ULP. Where a gap cancels against λ
    // (x1 ≈ 0) or the second difference vanishes (x2 ≈ 0), the result's ULP is meaningless
    // and an absolute bound of a few u on the O(1–10) operands in d_p applies.
    Tolerance {
        stage: "level_features",
        max_ulp: 4,
        max_abs: 1e-6,
        // Rounding alone: a quarter ULP of features up to ~20 d_p.
        mean_abs: 1e-6,
    },
    Tolerance {
        stage: "blend",
        max_ulp: 1,
        max_abs: U32,
        mean_abs: 0.1 * U32,
    },
    // The fixed-order bound of core::reduce: (CHUNK − 1 + ⌈log2 chunks⌉)·u·Σ|x| for up to
    // 2^16 chunks is 79·u; 16·u more for the float32 evaluation of each term (exp, ln_1p,
    // divisions: a few roundings on the term's magnitude).
    Tolerance {
        stage: "logistic_moments",
        max_ulp: 0,
        max_abs: 96.0 * U32,
        mean_abs: 8.0 * U32,
    },
    Tolerance {
        stage: "update_y",
        max_ulp: 4,
        max_abs: 1e-6,
        mean_abs: 1e-8,
    },
    // Depth capture: in units of the depth's conditioning |camera_y − y| + r + r²/√(r² − ρ²)
    // (capture.rs); the float32 sphere depth is a few roundings on that scale. Against the
    // CPU the line prints how many depths differ in their bits (0 on lavapipe).
    Tolerance {
        stage: "capture_depth",
        max_ulp: 4,
        max_abs: 4.0 * U32,
        mean_abs: 0.5 * U32,
    },
    // Velocity: in units of (Σ (W + 1)·‖v‖∞ + 2^−15·k·v_max)/Σ W (capture.rs): the float32
    // weights' absolute errors (~20 u each where 1 − d²/h² cancels), the float32 sums of the
    // CPU ((k − 1)·u), the GPU's fixed-point terms (2^−40·v_max each).
    Tolerance {
        stage: "capture_velocity",
        max_ulp: 4,
        max_abs: 32.0 * U32,
        mean_abs: 0.25 * U32,
    },
    // The whole-frame capture against the backend's own chain of layer and peel calls:
    // the same bits (capture_frame.rs).
    Tolerance {
        stage: "capture_frame",
        max_ulp: 0,
        max_abs: 0.0,
        mean_abs: 0.0,
    },
    // Peel flags (0/1) and the count: exact; decisions within rounding of the threshold or
    // of a pixel edge are the backend's (counted in the printed note).
    Tolerance {
        stage: "peel",
        max_ulp: 0,
        max_abs: 0.0,
        mean_abs: 0.0,
    },
    // Seeding: the state of each (node, slot) — 0 not drawn, 1 rejected, 2 candidate —
    // exactly; a decision within rounding of the threshold p·max e_c is the backend's
    // (counted in the printed note, seeding.rs).
    Tolerance {
        stage: "seed_decisions",
        max_ulp: 0,
        max_abs: 0.0,
        mean_abs: 0.0,
    },
    // Candidates' position, velocity and fluid velocity: a few roundings on the scale of
    // their parts (seeding.rs; the interpolation weight's error × the velocity jump).
    Tolerance {
        stage: "seed_candidates",
        max_ulp: 4,
        max_abs: 4.0 * U32,
        mean_abs: 0.5 * U32,
    },
    // Diffuse particles (particles.rs). Neighbour counts (encoded, −n − 1 without a
    // velocity) and classes: exact; against float64 a count is the backend's where the pairs
    // that make the difference lie within rounding of the radius (counted in the note).
    Tolerance {
        stage: "classify_count",
        max_ulp: 0,
        max_abs: 0.0,
        mean_abs: 0.0,
    },
    // Kernel-weighted fluid velocity, in units of u·((k + 8)·Σ w‖v‖∞ + 20·Σ t²·max‖v‖∞)/Σ w
    // (w = t³): the float32 sum of k terms in the backend's order and the weights' errors.
    Tolerance {
        stage: "classify_velocity",
        max_ulp: 4,
        max_abs: 1.0,
        mean_abs: 0.05,
    },
    // advect_and_collide: positions in units of ‖x‖∞ + dt·(‖v‖∞ + ‖v_f‖∞) + dt²·|g|,
    // velocities of ‖v‖∞ + ‖v_f‖∞ + |g|·(k_b + 1)·dt, lifetimes of 1 + dt: a few float32
    // roundings (expm1f within an ULP).
    Tolerance {
        stage: "advect",
        max_ulp: 4,
        max_abs: 16.0 * U32,
        mean_abs: 0.5 * U32,
    },
    // The stable partition: the records bit for bit.
    Tolerance {
        stage: "compact",
        max_ulp: 0,
        max_abs: 0.0,
        mean_abs: 0.0,
    },
    // A seeding step's pool (classification at birth, per-class test, append in node order):
    // the CPU's records bit for bit.
    Tolerance {
        stage: "seed_pool",
        max_ulp: 0,
        max_abs: 0.0,
        mean_abs: 0.0,
    },
    // y after the full solve (target: 1e-5 abs).
    Tolerance {
        stage: "analysis",
        max_ulp: 4,
        max_abs: 1e-5,
        mean_abs: 1e-6,
    },
];

/// The tolerance of a stage. Panics on a name missing from [`TOLERANCES`] (a bug in the
/// suite, never data-dependent).
pub fn tolerance(stage: &str) -> Tolerance {
    match TOLERANCES.iter().find(|t| t.stage == stage) {
        Some(t) => *t,
        None => panic!("no tolerance for stage `{stage}`"),
    }
}

/// Prints the outcomes (one line each) and panics, naming every failing line, unless all
/// pass. For tests.
pub fn check(outcomes: suite::SuiteResult) {
    let outcomes = match outcomes {
        Ok(o) => o,
        Err(e) => panic!("{e}"),
    };
    let mut failed = Vec::new();
    for o in &outcomes {
        let line = o.line();
        println!("{line}");
        if !o.passes() {
            failed.push(line);
        }
    }
    assert!(!outcomes.is_empty(), "no outcome");
    assert!(
        failed.is_empty(),
        "outside the tolerance:\n{}",
        failed.join("\n")
    );
}

/// The header of the printed table.
pub fn table_header() -> String {
    format!(
        "{:<18} {:<10} vs {:<9} {:<10} {:<18} {:<17} {:<14} tolerance",
        "stage", "backend", "oracle", "n", "mean_abs", "max_abs", "max_ulp"
    )
}

/// Serialises the suite's tests within a test binary. On a software GPU (lavapipe) the
/// device's worker threads and the CPU backend's rayon pool share the same cores; run side
/// by side, each read-back waits for a scheduler slice and a 5 s test takes minutes.
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    match LOCK.lock() {
        Ok(g) => g,
        // A failed test poisons the lock; the next one runs anyway.
        Err(p) => p.into_inner(),
    }
}

/// A process-wide CPU backend (it holds no state; shared so tests can borrow it `'static`).
pub fn cpu() -> &'static spindrift_cpu::CpuBackend {
    use std::sync::OnceLock;
    static CPU: OnceLock<spindrift_cpu::CpuBackend> = OnceLock::new();
    CPU.get_or_init(spindrift_cpu::CpuBackend::new)
}

/// The wgpu backend for tests: `None` (after printing `SKIP: no GPU adapter (…)`) when there
/// is no adapter and `CI` is not `true`; a panic under `CI=true` or on any other failure.
#[cfg(feature = "wgpu")]
pub fn wgpu_or_skip() -> Option<&'static spindrift_wgpu::WgpuBackend> {
    use std::sync::OnceLock;
    static GPU: OnceLock<Option<spindrift_wgpu::WgpuBackend>> = OnceLock::new();
    GPU.get_or_init(|| match spindrift_wgpu::WgpuBackend::new() {
        Ok(b) => Some(b),
        Err(e) if e.is_no_adapter() && std::env::var("CI").as_deref() != Ok("true") => {
            eprintln!("SKIP: {e}");
            None
        }
        Err(e) => panic!("wgpu backend unavailable (CI requires one): {e}"),
    })
    .as_ref()
}

/// Instantiates the `<stage>_matches_reference` tests for a backend: every image stage,
/// capture and peeling, the whole analysis, and the particle stages (classify, advect,
/// compact; the pool's seeding against the CPU's). `$backend` is an expression of type
/// `Option<&B>` (`None` skips), `$cpu` an `Option<&CpuBackend>` to compare with as well.
/// The seeding decisions stay a test per backend (`seeding::seeding_cpu`,
/// `seeding::seeding_wgpu`): the CPU's are host functions, not a trait method.
#[macro_export]
macro_rules! conformance_tests {
    ($backend:expr, $cpu:expr) => {
        #[test]
        fn guided_filter_matches_reference() {
            let _serial = $crate::serial();
            let Some(b) = $backend else { return };
            $crate::check($crate::suite::guided_filter(b, $cpu));
        }
        #[test]
        fn surface_features_matches_reference() {
            let _serial = $crate::serial();
            let Some(b) = $backend else { return };
            $crate::check($crate::suite::surface_features(b, $cpu));
        }
        #[test]
        fn level_features_matches_reference() {
            let _serial = $crate::serial();
            let Some(b) = $backend else { return };
            $crate::check($crate::suite::level_features(b, $cpu));
        }
        #[test]
        fn blend_matches_reference() {
            let _serial = $crate::serial();
            let Some(b) = $backend else { return };
            $crate::check($crate::suite::blend(b, $cpu));
        }
        #[test]
        fn logistic_moments_matches_reference() {
            let _serial = $crate::serial();
            let Some(b) = $backend else { return };
            $crate::check($crate::suite::logistic_moments(b, $cpu));
        }
        #[test]
        fn update_y_matches_reference() {
            let _serial = $crate::serial();
            let Some(b) = $backend else { return };
            $crate::check($crate::suite::update_y(b, $cpu));
        }
        #[test]
        fn capture_matches_reference() {
            let _serial = $crate::serial();
            let Some(b) = $backend else { return };
            $crate::check($crate::capture::capture(b, $cpu));
        }
        #[test]
        fn peel_matches_reference() {
            let _serial = $crate::serial();
            let Some(b) = $backend else { return };
            $crate::check($crate::capture::peel(b, $cpu));
        }
        #[test]
        fn capture_frame_matches_chain() {
            let _serial = $crate::serial();
            let Some(b) = $backend else { return };
            $crate::check($crate::capture_frame::capture_frame(b));
        }
        #[test]
        fn analysis_matches_reference() {
            let _serial = $crate::serial();
            let Some(b) = $backend else { return };
            $crate::check($crate::suite::analysis(b, $cpu));
        }
        #[test]
        fn classify_matches_reference() {
            let _serial = $crate::serial();
            let Some(b) = $backend else { return };
            $crate::check($crate::particles::classification(b, $cpu));
        }
        #[test]
        fn advect_matches_reference() {
            let _serial = $crate::serial();
            let Some(b) = $backend else { return };
            $crate::check($crate::particles::advection(b, $cpu));
        }
        #[test]
        fn compact_matches_reference() {
            let _serial = $crate::serial();
            let Some(b) = $backend else { return };
            $crate::check($crate::particles::compaction(b));
        }
        /// The whole seeding into the pool against the CPU's (on the CPU: against a second
        /// run of itself, so the pool's order is deterministic).
        #[test]
        fn seed_pool_matches_cpu() {
            let _serial = $crate::serial();
            let Some(b) = $backend else { return };
            let cpu = match $cpu {
                Some(c) => c,
                None => $crate::cpu(),
            };
            $crate::check($crate::particles::seeding_pool(b, cpu));
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_stage_has_one_tolerance() {
        let stages = [
            "guided_filter",
            "surface_features",
            "level_features",
            "blend",
            "logistic_moments",
            "update_y",
            "capture_depth",
            "capture_velocity",
            "peel",
            "capture_frame",
            "seed_decisions",
            "seed_candidates",
            "classify_count",
            "classify_velocity",
            "advect",
            "compact",
            "seed_pool",
            "analysis",
        ];
        assert_eq!(TOLERANCES.len(), stages.len());
        for s in stages {
            assert_eq!(TOLERANCES.iter().filter(|t| t.stage == s).count(), 1, "{s}");
        }
    }

    #[test]
    fn reduction_tolerance_covers_the_fixed_order_bound() {
        // 288×144 pixels and the largest image the tolerance is stated for (2^16 chunks).
        for n in [288 * 144, 64 << 16] {
            let bound = suite::reduction_bound(n) * U32;
            assert!(
                bound < tolerance("logistic_moments").max_abs,
                "{n}: {bound}"
            );
        }
    }
}
