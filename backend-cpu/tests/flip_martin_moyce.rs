//! Dam break against Martin & Moyce (1952), n² = 2: the surge front in dimensionless form,
//! Z = x/a against T = t·√(2g/a), for a column a wide and 2a high, quasi-2-D (two cells
//! deep between free-slip walls), 16 cells across a.
//!
//! ## Tolerance
//! The simulation is inviscid with free-slip walls and an instantaneous release; the
//! experiment had a rough, no-slip bed and a gate that took time to lift. Inviscid
//! solvers therefore run ahead of the measured front, by about 0.2–0.4 in Z past T ≈ 1.5
//! (as MPS/SPH validations against these data show); the gap is not a resolution effect
//! (16 and 32 cells across a give fronts within 0.06 of each other, see docs/martin_moyce.svg).
//! So the test asks for
//! * every point: `−0.15 ≤ Z_sim − Z_exp ≤ 0.45` (a one-sided band: leading, not lagging,
//!   the measurement; 0.15 below covers the front's granularity, a particle spacing
//!   `a/32 ≈ 0.03` plus the experiment's scatter),
//! * the late front speed dZ/dT (least squares over T ∈ [1.4, 3.2]) within 10 % of the
//!   measured one,
//! * Froude scaling: the same column at 0.4× the size gives the same Z(T) within 0.1.
//!
//! `SPINDRIFT_WRITE_DOCS=1` also writes docs/martin_moyce.svg and docs/martin_moyce.csv
//! (16 and 32 cells across a).

use spindrift_core::flip::MacGrid;
use spindrift_cpu::flip::{FlipConfig, FlipSolver, FluidBox};

const DATA: &str = include_str!("../../docs/martin_moyce_data.csv");

fn experiment() -> Vec<(f64, f64)> {
    DATA.lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with('T'))
        .filter_map(|l| {
            let (t, z) = l.split_once(',')?;
            Some((t.trim().parse().ok()?, z.trim().parse().ok()?))
        })
        .collect()
}

/// The substeps: CFL number and largest step (s).
#[derive(Clone, Copy)]
struct Step {
    cfl: f32,
    max_dt: f32,
    /// Frames of 1/60 s (else 64 per unit of T, ≈ 1/740 s, which cap the step).
    frames_60: bool,
}

/// The reference steps: CFL 1, at most 1/240 s.
const FINE: Step = Step {
    cfl: 1.0,
    max_dt: 1.0 / 240.0,
    frames_60: false,
};

/// The presets' steps: CFL 5, at most half a 60 fps frame, 60 fps frames.
const PRESET: Step = Step {
    cfl: 5.0,
    max_dt: 0.008_333_4,
    frames_60: true,
};

/// One step per 60 fps frame (CFL 5, at most a frame): still within the bounds.
const FRAME_STEPS: Step = Step {
    cfl: 5.0,
    max_dt: 1.0 / 60.0 + 1e-7,
    frames_60: true,
};

/// The dam-break preset's steps before CFL 5: CFL 1, at most 0.004 s, 60 fps frames.
const SMALL_STEPS: Step = Step {
    cfl: 1.0,
    max_dt: 0.004,
    frames_60: true,
};

/// Runs the column of width `a` metres with `cells` cells across it; returns (T, Z).
fn simulate(a: f32, cells: u32, t_end: f64) -> Vec<(f64, f64)> {
    simulate_with(a, cells, t_end, FINE)
}

/// [`simulate`] with substeps `step`.
fn simulate_with(a: f32, cells: u32, t_end: f64, step: Step) -> Vec<(f64, f64)> {
    let dx = a / cells as f32;
    let grid = MacGrid {
        nx: 5 * cells,
        ny: 5 * cells / 2,
        nz: 2,
        dx,
    };
    let mut cfg = FlipConfig::new(grid);
    cfg.max_dt = step.max_dt;
    cfg.cfl = step.cfl;
    let mut s = FlipSolver::new(cfg, vec![], vec![]).unwrap();
    s.seed(&[FluidBox {
        min: [0.0; 3],
        max: [a, 2.0 * a, 2.0 * dx],
        velocity: [0.0; 3],
    }])
    .unwrap();
    let tscale = (2.0 * 9.81 / a as f64).sqrt();
    // The front: the largest x of the particles within 2·d_p of the floor (d_p = dx/3),
    // as `front_x` in stats.jsonl.
    let floor = 2.0 * dx / 3.0;
    let front = |s: &FlipSolver| {
        s.positions()
            .iter()
            .filter(|p| p[1] <= floor)
            .map(|p| p[0])
            .fold(0.0f32, f32::max) as f64
            / a as f64
    };
    let mut out = vec![(0.0, front(&s))];
    let mut substeps = 0u32;
    // 64 samples per unit of T, or 60 fps frames (≈ 0.19 in T) as the presets run.
    let frame = if step.frames_60 {
        1.0 / 60.0
    } else {
        (1.0 / (64.0 * tscale)) as f32
    };
    while s.time() * tscale < t_end {
        substeps += s.advance_frame(frame).unwrap().substeps;
        out.push((s.time() * tscale, front(&s)));
    }
    println!(
        "{cells} cells across a, CFL {}: {substeps} substeps, {:.2} per 1/60 s",
        step.cfl,
        substeps as f64 / (s.time() * 60.0)
    );
    out
}

fn at(curve: &[(f64, f64)], t: f64) -> f64 {
    let i = curve.partition_point(|p| p.0 < t).clamp(1, curve.len() - 1);
    let (a, b) = (curve[i - 1], curve[i]);
    a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0)
}

fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (mt, mz) = (
        points.iter().map(|p| p.0).sum::<f64>() / n,
        points.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let num: f64 = points.iter().map(|p| (p.0 - mt) * (p.1 - mz)).sum();
    let den: f64 = points.iter().map(|p| (p.0 - mt).powi(2)).sum();
    num / den
}

/// The band and front-speed checks of the module docs on `sim`; returns the worst |ΔZ|.
fn check_against_experiment(exp: &[(f64, f64)], sim: &[(f64, f64)]) -> f64 {
    // The front only advances.
    for w in sim.windows(2) {
        assert!(
            w[1].1 >= w[0].1 - 0.07,
            "front receded at T = {:.2}",
            w[1].0
        );
    }
    println!("   T    Z_exp  Z_sim   diff");
    let mut worst: f64 = 0.0;
    for &(t, z) in exp {
        let zs = at(sim, t);
        println!("{t:5.2}  {z:5.2}  {zs:5.2}  {:+.2}", zs - z);
        assert!(
            (-0.15..=0.45).contains(&(zs - z)),
            "T = {t}: Z_sim = {zs:.3}, Z_exp = {z}"
        );
        worst = worst.max((zs - z).abs());
    }
    let late = |v: &[(f64, f64)]| {
        v.iter()
            .copied()
            .filter(|p| (1.4..=3.2).contains(&p.0))
            .collect::<Vec<_>>()
    };
    let (se, ss) = (slope(&late(exp)), slope(&late(sim)));
    println!("front speed dZ/dT over T in [1.4, 3.2]: experiment {se:.3}, simulation {ss:.3}; largest |ΔZ| {worst:.2}");
    assert!((ss / se - 1.0).abs() < 0.10, "front speed {ss} vs {se}");
    worst
}

/// The presets' large steps (CFL 5, at most half a 60 fps frame; particles advected
/// through the mean velocity in sub-steps of at most a cell) and one step per frame meet
/// the same bounds, and stay within 0.08 of the steps the dam-break preset took before
/// (CFL 1, at most 0.004 s: 5.7 substeps per frame).
#[test]
fn flip_dam_break_front_at_cfl_5_matches_martin_moyce_and_the_fine_steps() {
    let exp = experiment();
    check_against_experiment(&exp, &simulate_with(0.146, 16, 3.3, FRAME_STEPS));
    let coarse = simulate_with(0.146, 16, 3.3, PRESET);
    check_against_experiment(&exp, &coarse);
    let fine = simulate_with(0.146, 16, 3.3, SMALL_STEPS);
    let mut worst: f64 = 0.0;
    for &(t, _) in &exp {
        worst = worst.max((at(&coarse, t) - at(&fine, t)).abs());
    }
    println!("CFL 5 vs CFL 1 (at most 0.004 s): largest |ΔZ| {worst:.3}");
    assert!(worst < 0.08, "CFL 5 runs {worst} from CFL 1");
}

#[test]
fn flip_dam_break_front_matches_martin_moyce() {
    let exp = experiment();
    assert_eq!(exp.len(), 14);
    let sim = simulate(0.146, 16, 3.3);
    check_against_experiment(&exp, &sim);
    // Froude scaling: a column 0.4× the size follows the same dimensionless curve.
    let small = simulate(0.0584, 16, 3.2);
    for &(t, _) in &exp {
        let d = (at(&small, t) - at(&sim, t)).abs();
        assert!(d < 0.1, "T = {t}: scaled runs differ by {d}");
    }
    if std::env::var_os("SPINDRIFT_WRITE_DOCS").is_some() {
        let fine = simulate(0.146, 32, 3.3);
        write_docs(
            &exp,
            &[("16 cells across a", &sim), ("32 cells across a", &fine)],
        );
    }
}

fn write_docs(exp: &[(f64, f64)], sims: &[(&str, &[(f64, f64)])]) {
    let docs = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs");
    let mut csv = String::from(
        "# spindrift FLIP dam break, quasi-2-D, a = 0.146 m; written by backend-cpu/tests/flip_martin_moyce.rs\nresolution,T,Z\n",
    );
    for (name, s) in sims {
        for (t, z) in s.iter().step_by(4) {
            csv.push_str(&format!(
                "{},{t:.4},{z:.4}\n",
                name.split(' ').next().unwrap_or("")
            ));
        }
    }
    std::fs::write(docs.join("martin_moyce.csv"), csv).unwrap();
    // A hand-written SVG: T ∈ [0, 3.5] → x, Z ∈ [1, 4.5] → y.
    let (w, h, m) = (640.0, 420.0, 60.0);
    let x = |t: f64| m + (w - 2.0 * m) * t / 3.5;
    let y = |z: f64| h - m - (h - 2.0 * m) * (z - 1.0) / 3.5;
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    );
    for i in 0..=7 {
        let t = i as f64 * 0.5;
        svg += &format!(
            "<line x1=\"{0:.1}\" y1=\"{1:.1}\" x2=\"{0:.1}\" y2=\"{2:.1}\" stroke=\"#ddd\"/><text x=\"{0:.1}\" y=\"{3:.1}\" text-anchor=\"middle\">{t:.1}</text>\n",
            x(t), y(1.0), y(4.5), y(1.0) + 16.0
        );
        let z = 1.0 + i as f64 * 0.5;
        svg += &format!(
            "<line x1=\"{1:.1}\" y1=\"{0:.1}\" x2=\"{2:.1}\" y2=\"{0:.1}\" stroke=\"#ddd\"/><text x=\"{3:.1}\" y=\"{4:.1}\" text-anchor=\"end\">{z:.1}</text>\n",
            y(z), x(0.0), x(3.5), x(0.0) - 6.0, y(z) + 4.0
        );
    }
    svg += &format!(
        "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">T = t·√(2g/a)</text>\n<text x=\"16\" y=\"{:.1}\" transform=\"rotate(-90 16 {:.1})\" text-anchor=\"middle\">Z = x/a</text>\n<text x=\"{:.1}\" y=\"24\" text-anchor=\"middle\" font-size=\"14\">Dam break (n² = 2): surge front, spindrift FLIP vs Martin &amp; Moyce (1952)</text>\n",
        w / 2.0, h - 14.0, h / 2.0, h / 2.0, w / 2.0
    );
    let colours = ["#1f77b4", "#d62728"];
    for (k, (name, s)) in sims.iter().enumerate() {
        let pts: Vec<String> = s
            .iter()
            .filter(|p| p.0 <= 3.5 && p.1 <= 4.5)
            .map(|p| format!("{:.1},{:.1}", x(p.0), y(p.1)))
            .collect();
        svg += &format!(
            "<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"2\" points=\"{}\"/>\n<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"{}\" stroke-width=\"2\"/><text x=\"{:.1}\" y=\"{:.1}\">FLIP, {}</text>\n",
            colours[k % 2], pts.join(" "),
            x(0.15), y(4.3) + 18.0 * k as f64, x(0.45), y(4.3) + 18.0 * k as f64, colours[k % 2],
            x(0.5), y(4.3) + 18.0 * k as f64 + 4.0, name
        );
    }
    for &(t, z) in exp {
        svg += &format!(
            "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"4\" fill=\"none\" stroke=\"black\" stroke-width=\"1.5\"/>\n",
            x(t),
            y(z)
        );
    }
    let ky = y(4.3) + 18.0 * sims.len() as f64;
    svg += &format!(
        "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"4\" fill=\"none\" stroke=\"black\" stroke-width=\"1.5\"/><text x=\"{:.1}\" y=\"{:.1}\">Martin &amp; Moyce 1952, n² = 2</text>\n</svg>\n",
        x(0.3), ky, x(0.5), ky + 4.0
    );
    std::fs::write(docs.join("martin_moyce.svg"), svg).unwrap();
}
