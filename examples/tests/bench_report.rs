//! `spindrift bench` (Tables 1 and 2, growth) and `spindrift report error-vs-time` at
//! reduced sizes (issue 6): the outputs exist, are well formed and say what they must;
//! bad arguments fail with one line and write nothing.

mod common;

use common::{ok, spindrift};

fn fails(args: &[&str]) -> String {
    let o = spindrift(args);
    assert!(!o.status.success(), "spindrift {args:?} should fail");
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(err.trim().lines().count(), 1, "one line expected: {err}");
    err
}

const SMALL: &str = "domain.cells=[24,16,12]";

#[test]
fn table1_reports_every_stage_the_scene_runs() {
    let t = tempfile::tempdir().unwrap();
    let csv = t.path().join("t1.csv");
    let out = ok(&[
        "bench",
        "--presets",
        "dam-break",
        "--set",
        SMALL,
        "--frames",
        "2",
        "--warmup",
        "1",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(out.contains("Table 1"), "{out}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 2, "{text}");
    let head: Vec<&str> = lines[0].split(',').collect();
    let row: Vec<&str> = lines[1].split(',').collect();
    assert_eq!(
        head,
        [
            "scene",
            "#FP",
            "GR",
            "#DPM",
            "paper #DPM",
            "DBR",
            "FLIP",
            "AN",
            "DP",
            "CAP",
            "Other",
            "#D",
            "λ/d_p",
            "AND",
            "ANL",
            "DPP",
            "REN",
            "MESH"
        ]
    );
    assert_eq!(row.len(), head.len());
    let col = |name: &str| row[head.iter().position(|h| *h == name).unwrap()];
    assert_eq!(col("scene"), "dam-break");
    assert_eq!(col("GR"), "24×16×12");
    assert_eq!(col("DBR"), "72×36");
    assert_eq!(col("#D"), "4");
    assert_eq!(col("paper #DPM"), "108.2k");
    assert_eq!(col("λ/d_p"), "3.0");
    // The dam break has no solids: the paper's Other (solid work) did not run.
    assert_eq!(col("Other"), "–");
    // #D = 4 with whitewater: every stage ran and took time, capture and peeling too.
    for stage in [
        "FLIP", "AN", "DP", "CAP", "AND", "ANL", "DPP", "REN", "MESH",
    ] {
        let v: f64 = col(stage)
            .parse()
            .unwrap_or_else(|_| panic!("{stage}: {}", col(stage)));
        assert!(v > 0.0, "{stage} = {v}");
    }
    // AND covers four layers' AN.
    let (an, and_): (f64, f64) = (col("AN").parse().unwrap(), col("AND").parse().unwrap());
    assert!(and_ >= an, "AND {and_} < AN {an}");
}

/// The cells of `preset`'s row in a one-frame Table 1 at 24×16×12 with `sets`.
fn table1_row(preset: &str, sets: &[&str]) -> Vec<String> {
    let mut a = vec!["bench", "--presets", preset, "--set", SMALL];
    for s in sets {
        a.extend(["--set", s]);
    }
    a.extend(["--frames", "1", "--warmup", "0"]);
    let out = ok(&a);
    let row = out
        .lines()
        .find(|l| l.trim_start().starts_with(preset))
        .unwrap_or_else(|| panic!("no {preset} row: {out}"));
    row.split_whitespace().map(str::to_string).collect()
}

#[test]
fn table1_marks_stages_a_single_layer_scene_does_not_run() {
    let cells = table1_row("dam-break", &["analysis.layers=1", "diffuse.enabled=false"]);
    // DP, Other (no solids), λ, AND, ANL, DPP are not run: printed as dashes.
    assert_eq!(cells.iter().filter(|c| *c == "–").count(), 6, "{cells:?}");
    // The interaction's moving sphere is solid work: Other is a time (column 11 of 16).
    let cells = table1_row("interaction", &[]);
    let other: f64 = cells[10]
        .parse()
        .unwrap_or_else(|_| panic!("Other: {cells:?}"));
    assert!(other > 0.0, "{cells:?}");
}

#[test]
fn bench_errors_are_one_line_and_write_nothing() {
    let t = tempfile::tempdir().unwrap();
    let csv = t.path().join("t.csv");
    let c = csv.to_str().unwrap();
    let e = fails(&["bench", "--presets", "no-such-scene", "--csv", c]);
    assert!(e.contains("no-such-scene"), "{e}");
    fails(&["bench", "--frames", "0", "--csv", c]);
    fails(&["bench", "table2", "--frames", "0", "--csv", c]);
    fails(&["bench", "growth", "--repeat", "0", "--csv", c]);
    assert!(!csv.exists());
}

#[test]
fn interactive_reports_the_small_dam_break_and_its_fps() {
    let out = ok(&["bench", "interactive", "--frames", "3", "--warmup", "1"]);
    assert!(out.contains("64×32×16 cells"), "{out}");
    assert!(out.contains("#D = 4"), "{out}");
    // The column of 12 × 24 × 16 cells at 8 per cell, less what left the open top.
    let fp: usize = out
        .split("cells, ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{out}"));
    assert!((30_000..=36_864).contains(&fp), "{fp}: {out}");
    let last = out.trim().lines().last().unwrap();
    let fps: f64 = last
        .strip_prefix("fps=")
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("last line {last}"));
    assert!(fps.is_finite() && fps > 0.0, "{last}");
    // Its own overrides come after the bench's: a smaller #D shows in the report.
    let out = ok(&[
        "bench",
        "interactive",
        "--frames",
        "1",
        "--warmup",
        "0",
        "--set",
        "analysis.layers=1",
    ]);
    assert!(out.contains("#D = 1"), "{out}");
    fails(&["bench", "interactive", "--frames", "0"]);
}

#[test]
fn capture_bench_times_one_frame_and_hashes_its_outputs() {
    let run_on = |layers: &str, lanes: &str| {
        let set = format!("analysis.layers={layers}");
        let out = ok(&[
            "bench", "capture", "--frames", "3", "--repeat", "2", "--set", SMALL, "--set", &set,
            "--lanes", lanes,
        ]);
        assert!(out.contains(&format!("#D = {layers}")), "{out}");
        if lanes == "portable" {
            assert!(out.contains("velocity splat on 4 lanes"), "{out}");
        }
        let hash = out
            .lines()
            .find_map(|l| l.strip_prefix("output hash "))
            .unwrap_or_else(|| panic!("{out}"))
            .to_string();
        let last = out.trim().lines().last().unwrap().to_string();
        let ms: f64 = last
            .strip_prefix("median_ms=")
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("last line {last}"));
        assert!(ms.is_finite() && ms > 0.0, "{last}");
        hash
    };
    let run = |layers: &str| run_on(layers, "best");
    // The same frame gives the same bits in another process, and with the splat on four
    // lanes (eight where the CPU has AVX2); another #D other layers.
    let four = run("4");
    assert_eq!(four, run("4"));
    assert_eq!(four, run_on("4", "portable"));
    assert_ne!(four, run("1"));
    fails(&["bench", "capture", "--repeat", "0"]);
    fails(&["bench", "capture", "--lanes", "sixteen"]);
    // `run`'s fluid PLY of that frame (numbered from 0) has its bits.
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("run");
    ok(&[
        "run",
        "dam-break",
        "--frames",
        "3",
        "--output",
        dir.to_str().unwrap(),
        "--set",
        SMALL,
        "--set",
        "diffuse.enabled=false",
        "--set",
        "output.heatmap_every=0",
    ]);
    let ply = dir.join("fluid_0002.ply");
    let out = ok(&[
        "bench",
        "capture",
        "--particles",
        ply.to_str().unwrap(),
        "--repeat",
        "1",
        "--set",
        SMALL,
    ]);
    assert!(out.contains(&format!("output hash {four}")), "{out}");
    let bad = t.path().join("bad.ply");
    std::fs::write(
        &bad,
        "ply\nformat ascii 1.0\nelement vertex 2\nend_header\n",
    )
    .unwrap();
    fails(&["bench", "capture", "--particles", bad.to_str().unwrap()]);
    fails(&[
        "bench",
        "capture",
        "--scene",
        "no-such-preset",
        "--frames",
        "1",
    ]);
}

#[test]
fn growth_prints_three_tables_and_writes_csv() {
    let t = tempfile::tempdir().unwrap();
    let csv = t.path().join("g.csv");
    let out = ok(&[
        "bench",
        "growth",
        "--repeat",
        "1",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(
        out.contains("against pixels") && out.contains("against #D") && out.contains("against r")
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<Vec<&str>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.iter().filter(|r| r[0] == "pixels").count(), 4);
    assert_eq!(rows.iter().filter(|r| r[0] == "layers").count(), 5);
    assert_eq!(rows.iter().filter(|r| r[0] == "radius").count(), 8);
    for r in &rows {
        let ms: f64 = r[2].parse().unwrap();
        assert!(ms.is_finite() && ms > 0.0, "{r:?}");
    }
}

/// Parsed `error_vs_time.csv`.
struct Report {
    head: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Report {
    fn get(&self, setting: &str, stage: &str, col: &str) -> f64 {
        let c = self.head.iter().position(|h| h == col).unwrap();
        let r = self
            .rows
            .iter()
            .find(|r| r[1].trim_matches('"') == setting && r[2] == stage)
            .unwrap_or_else(|| panic!("no row {setting}/{stage}"));
        r[c].parse().unwrap()
    }
}

#[test]
fn error_vs_time_report_measures_what_it_claims() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("evt");
    ok(&[
        "report",
        "error-vs-time",
        "--set",
        SMALL,
        "--set",
        "analysis.mu=1",
        "--start",
        "24",
        "--frames",
        "3",
        "--repeat",
        "1",
        "--output",
        dir.to_str().unwrap(),
    ]);
    let svg = std::fs::read_to_string(dir.join("error_vs_time.svg")).unwrap();
    assert!(
        svg.contains("<svg") && svg.contains("Pareto front"),
        "not an SVG plot"
    );
    let text = std::fs::read_to_string(dir.join("error_vs_time.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    let rep = Report { head, rows };
    // The per-pixel stages against float64 given the same input: float32 rounding only.
    assert!(rep.get("filter", "filter", "max_abs") < 1e-6);
    assert!(rep.get("features", "features", "max_abs") < 1e-3);
    // Every whole-step row has a time; the errors are finite or NaN (blank reference) and
    // y stays in [0, 1].
    for r in &rep.rows {
        let ms: f64 = r[4].parse().unwrap();
        assert!(ms > 0.0, "{r:?}");
        let max_abs: f64 = r[6].parse().unwrap();
        assert!((0.0..=1.0).contains(&max_abs), "{r:?}");
    }
    // Tighter θ tolerances are at least as close to the tight reference (within float32
    // noise), and tolerance 1e-7 is close.
    let e = |s: &str| rep.get(s, "analysis", "max_abs");
    assert!(e("newton tol_grad=1e-7") <= e("newton tol_grad=1e-2") + 1e-5);
    assert!(
        e("newton tol_grad=1e-7") < 1e-3,
        "{}",
        e("newton tol_grad=1e-7")
    );
    // Exactly one Pareto front, non-empty.
    let pc = rep.head.iter().position(|h| h == "pareto").unwrap();
    assert!(rep.rows.iter().any(|r| r[pc] == "true"));
}

#[test]
fn error_vs_time_bad_arguments_write_nothing() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("evt");
    let d = dir.to_str().unwrap();
    fails(&["report", "error-vs-time", "--frames", "0", "--output", d]);
    fails(&[
        "report",
        "error-vs-time",
        "--finest",
        "0.1",
        "--set",
        SMALL,
        "--output",
        d,
    ]);
    fails(&[
        "report",
        "error-vs-time",
        "--scene",
        "no-such",
        "--output",
        d,
    ]);
    assert!(!dir.exists());
}
