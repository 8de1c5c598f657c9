//! The sweep's outputs: the Pareto marks, the CSV, the SVG plot and the printed table.

use super::*;

/// Marks the Pareto front: the rows that solve the scene's own problem (one layer at the
/// scene's resolution) with a schedule of the sweep (solver, iteration cap, tolerance) and
/// that no other such row beats in both time and error. Left out: more layers or another
/// resolution (another problem), and more alternations per frame (`outer`: measured
/// against their own reference, which drifts to the near-blank labelling — a different
/// answer, not a cheaper way to the same one).
pub(super) fn mark_pareto(rows: &mut [Row]) {
    let pts: Vec<(usize, f64, f64)> = rows
        .iter()
        .enumerate()
        .filter(|(_, r)| {
            r.stage == "analysis"
                && matches!(r.group, "solver" | "cap" | "tolerance")
                && !r.setting.contains("#D=")
                && r.rel_l2.is_finite()
        })
        .map(|(i, r)| (i, r.ms, r.rel_l2))
        .collect();
    for &(i, t, e) in &pts {
        let dominated = pts
            .iter()
            .any(|&(j, t2, e2)| j != i && t2 <= t && e2 <= e && (t2 < t || e2 < e));
        rows[i].pareto = !dominated;
    }
}

/// The CSV columns.
pub(super) const COLUMNS: [&str; 11] = [
    "group", "setting", "stage", "backend", "ms", "rel_l2", "max_abs", "pixels", "mean_y",
    "mean_ref", "pareto",
];

impl Row {
    /// The row's cells in [`COLUMNS`] order, as the CSV and the printed table show them.
    fn cells(&self) -> [String; 11] {
        [
            self.group.to_string(),
            self.setting.clone(),
            self.stage.to_string(),
            self.backend.clone(),
            format!("{:.4}", self.ms),
            format!("{:.4e}", self.rel_l2),
            format!("{:.4e}", self.max_abs),
            self.pixels.to_string(),
            format!("{:.5}", self.mean_y),
            format!("{:.5}", self.mean_ref),
            self.pareto.to_string(),
        ]
    }
}

pub(super) fn write_outputs(dir: &Path, rows: &[Row]) -> Result<()> {
    let mut csv = COLUMNS.join(",") + "\n";
    for r in rows {
        let mut c = r.cells();
        c[1] = format!("\"{}\"", c[1]);
        csv.push_str(&c.join(","));
        csv.push('\n');
    }
    // Both outputs exist in memory before anything is written.
    let svg = plot(rows)?;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    for (name, text) in [("error_vs_time.csv", csv), ("error_vs_time.svg", svg)] {
        write_atomic(&dir.join(name), |f| Ok(f.write_all(text.as_bytes())?))?;
    }
    Ok(())
}

/// The SVG plot of the whole-step rows (log-log), the Pareto front drawn as a line.
pub(super) fn plot(rows: &[Row]) -> Result<String> {
    use plotters::prelude::*;
    let pts: Vec<&Row> = rows
        .iter()
        .filter(|r| r.stage == "analysis" && r.rel_l2.is_finite() && r.ms > 0.0)
        .collect();
    if pts.is_empty() {
        bail!("nothing to plot: no whole-step row has a finite error");
    }
    let floor = 1e-9;
    let e = |r: &Row| r.rel_l2.max(floor);
    let (tmin, tmax) = pts
        .iter()
        .fold((f64::MAX, 0.0f64), |(a, b), r| (a.min(r.ms), b.max(r.ms)));
    let (emin, emax) = pts
        .iter()
        .fold((f64::MAX, 0.0f64), |(a, b), r| (a.min(e(r)), b.max(e(r))));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (960, 640)).into_drawing_area();
        let fail = |e: &dyn std::fmt::Display| anyhow!("plot: {e}");
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "spindrift analysis: error vs run time (whole step per frame)",
                ("sans-serif", 20),
            )
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(72)
            .build_cartesian_2d(
                ((tmin * 0.7)..(tmax * 1.6)).log_scale(),
                ((emin * 0.3)..(emax * 3.0).max(emin * 10.0)).log_scale(),
            )
            .map_err(|e| fail(&e))?;
        chart
            .configure_mesh()
            .x_desc("median ms per frame (AN of each layer + ANL)")
            .y_desc("relative L2 error of y vs float64 (tight)")
            .x_label_formatter(&|v| format!("{v}"))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()
            .map_err(|e| fail(&e))?;
        let groups = [
            "solver",
            "cap",
            "outer",
            "tolerance",
            "resolution",
            "layers",
            "backend",
        ];
        for (gi, g) in groups.iter().enumerate() {
            let color = Palette99::pick(gi).to_rgba();
            let gp: Vec<&&Row> = pts.iter().filter(|r| r.group == *g).collect();
            if gp.is_empty() {
                continue;
            }
            chart
                .draw_series(
                    gp.iter()
                        .map(|r| Circle::new((r.ms, e(r)), 5, color.filled())),
                )
                .map_err(|e| fail(&e))?
                .label(*g)
                .legend(move |(x, y)| Circle::new((x, y), 5, color.filled()));
            chart
                .draw_series(gp.iter().map(|r| {
                    Text::new(
                        format!("{} [{}]", r.setting, r.backend),
                        (r.ms, e(r)),
                        ("sans-serif", 10).into_font().color(&BLACK),
                    )
                }))
                .map_err(|e| fail(&e))?;
        }
        let mut front: Vec<(f64, f64)> = pts
            .iter()
            .filter(|r| r.pareto)
            .map(|r| (r.ms, e(r)))
            .collect();
        front.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart
            .draw_series(LineSeries::new(front, BLACK.stroke_width(2)))
            .map_err(|e| fail(&e))?
            .label("Pareto front")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| fail(&e))?;
        root.present().map_err(|e| fail(&e))?;
    }
    Ok(svg)
}

pub(super) fn print_table(rows: &[Row]) {
    let cells: Vec<[String; 11]> = rows.iter().map(Row::cells).collect();
    let width = |c: usize| {
        cells
            .iter()
            .map(|r| r[c].chars().count())
            .chain([COLUMNS[c].len()])
            .max()
            .unwrap_or(0)
    };
    let widths: Vec<usize> = (0..COLUMNS.len()).map(width).collect();
    let line = |r: &[String]| {
        r.iter()
            .zip(&widths)
            .enumerate()
            .map(|(c, (v, w))| {
                if c < 4 {
                    format!("{v:<w$}")
                } else {
                    format!("{v:>w$}")
                }
            })
            .collect::<Vec<_>>()
            .join(" ")
    };
    println!("{}", line(&COLUMNS.map(String::from)));
    for r in &cells {
        println!("{}", line(r));
    }
}
