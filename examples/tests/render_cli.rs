//! `run --render` and `enhance --render`: shaded frames and a movie after the frames, the
//! same images `spindrift render` makes of the folder, stale renders gone with `--force`,
//! and the settings that cannot work refused before anything runs.

mod common;

use common::{ok, spindrift};
use std::path::Path;

/// A small dam break with an explicit d_p, so that `render --particle-diameter` can repeat it.
const SMALL: [&str; 4] = [
    "--set",
    "domain.cells=[24, 16, 12]",
    "--set",
    "particles.diameter=0.04",
];
const SIZE: [&str; 4] = ["--set", "render.width=96", "--set", "render.height=64"];

fn names(dir: &Path, prefix: &str) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(prefix))
        .collect();
    v.sort();
    v
}

#[test]
fn run_render_writes_the_frames_and_a_movie_as_render_does() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("db");
    let o = out.to_str().unwrap();
    let base = [
        &["run", "dam-break", "--frames", "4", "--output", o][..],
        &SMALL,
        &SIZE,
    ]
    .concat();
    let said = ok(&[&base[..], &["--render", "--set", "render.movie=gif"]].concat());
    assert_eq!(
        names(&out, "render_"),
        [
            "render_0000.png",
            "render_0001.png",
            "render_0002.png",
            "render_0003.png"
        ]
    );
    assert!(out.join("movie.gif").is_file());
    assert!(
        said.contains("rendered 4 frames (cpu) at 96×64 in "),
        "{said}"
    );
    assert!(said.contains("movie: movie.gif"), "{said}");
    assert!(said.contains("render_*.png: 4"), "{said}");
    let img = image::open(out.join("render_0003.png")).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (96, 64));
    // Not blank: the tank, the water and the sky differ.
    let mut lum: Vec<u32> = img
        .pixels()
        .map(|p| p.0.iter().map(|&c| c as u32).sum())
        .collect();
    lum.sort_unstable();
    assert!(
        lum[lum.len() * 9 / 10] - lum[lum.len() / 10] > 30,
        "a flat image"
    );

    // `spindrift render` of the same folder with the scene makes the same images.
    let again = t.path().join("again");
    ok(&[
        "render",
        o,
        "--scene",
        "dam-break",
        "--particle-diameter",
        "0.04",
        "--width",
        "96",
        "--height",
        "64",
        "--movie",
        "none",
        "--output",
        again.to_str().unwrap(),
    ]);
    for n in names(&out, "render_") {
        assert_eq!(
            std::fs::read(out.join(&n)).unwrap(),
            std::fs::read(again.join(&n)).unwrap(),
            "{n}"
        );
    }

    // Rerun with --force and every other frame: the earlier renders do not linger.
    ok(&[
        &base[..],
        &[
            "--render",
            "--force",
            "--set",
            "render.every=2",
            "--set",
            "render.movie=none",
        ],
    ]
    .concat());
    assert_eq!(
        names(&out, "render_"),
        ["render_0000.png", "render_0002.png"]
    );
    assert!(!out.join("movie.gif").exists());
}

#[test]
fn render_settings_that_cannot_work_are_refused_before_running() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("db");
    let o = out.to_str().unwrap();
    for (set, needle) in [
        ("output.ply=false", "needs output.ply = true"),
        ("render.movie=\"avi\"", "must be auto, mp4, gif or none"),
        ("render.every=0", "every must be at least 1"),
        ("render.width=0", "width and height"),
    ] {
        let r = spindrift(
            &[
                &[
                    "run",
                    "dam-break",
                    "--frames",
                    "2",
                    "--output",
                    o,
                    "--render",
                ][..],
                &SMALL,
                &["--set", set],
            ]
            .concat(),
        );
        let e = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "{set}");
        assert!(e.contains(needle), "{set}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{e}");
        assert!(!out.exists(), "{set}: an output folder was left");
    }
}

#[test]
fn enhance_render_draws_the_whitewater_over_the_input_particles() {
    let t = tempfile::tempdir().unwrap();
    let run = t.path().join("run");
    ok(&[
        &[
            "run",
            "dam-break",
            "--frames",
            "3",
            "--output",
            run.to_str().unwrap(),
        ][..],
        &SMALL,
    ]
    .concat());
    let out = t.path().join("enh");
    let pattern = format!("{}/fluid_*.ply", run.display());
    let base = [
        "enhance",
        "--particles",
        &pattern,
        "--particle-diameter",
        "0.04",
        "--output",
        out.to_str().unwrap(),
        "--render",
    ];
    let said = ok(&[&base[..], &SIZE, &["--set", "render.movie=none"]].concat());
    assert_eq!(
        names(&out, "render_"),
        ["render_0000.png", "render_0001.png", "render_0002.png"]
    );
    assert!(said.contains("rendered 3 frames (cpu) at 96×64"), "{said}");
    // Every other input frame written: the renders follow the written frames.
    let out2 = t.path().join("enh2");
    let b2: Vec<&str> = base
        .iter()
        .map(|a| {
            if *a == out.to_str().unwrap() {
                out2.to_str().unwrap()
            } else {
                a
            }
        })
        .collect();
    ok(&[
        &b2[..],
        &SIZE,
        &["--set", "output.ply_every=2", "--set", "render.movie=none"],
    ]
    .concat());
    assert_eq!(
        names(&out2, "render_"),
        ["render_0000.png", "render_0002.png"]
    );
    // A non-PLY input cannot be rendered: refused before anything is written.
    let npy = t.path().join("npy");
    std::fs::create_dir(&npy).unwrap();
    std::fs::write(npy.join("frame_0.npy"), b"not read").unwrap();
    let r = spindrift(&[
        "enhance",
        "--particles",
        &format!("{}/frame_*.npy", npy.display()),
        "--particle-diameter",
        "0.04",
        "--output",
        t.path().join("enh3").to_str().unwrap(),
        "--render",
    ]);
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success());
    assert!(e.contains("needs .ply particle files"), "{e}");
    assert!(!t.path().join("enh3").exists());
}

/// PSNR (dB) of two 8-bit images of one size.
fn psnr(a: &Path, b: &Path) -> f64 {
    let (a, b) = (
        image::open(a).unwrap().to_rgb8(),
        image::open(b).unwrap().to_rgb8(),
    );
    assert_eq!(a.dimensions(), b.dimensions());
    let mse = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(&x, &y)| (x as f64 - y as f64).powi(2))
        .sum::<f64>()
        / a.as_raw().len() as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    }
}

#[test]
fn render_backend_wgpu_matches_the_cpu_or_is_refused() {
    let t = tempfile::tempdir().unwrap();
    let run = t.path().join("run");
    let r = run.to_str().unwrap();
    ok(&[
        &["run", "dam-break", "--frames", "3", "--output", r][..],
        &SMALL,
    ]
    .concat());
    let render = |backend: &str, out: &Path| {
        spindrift(&[
            "render",
            r,
            "--scene",
            "dam-break",
            "--particle-diameter",
            "0.04",
            "--width",
            "160",
            "--height",
            "90",
            "--movie",
            "none",
            "--backend",
            backend,
            "--output",
            out.to_str().unwrap(),
        ])
    };
    let cpu = t.path().join("cpu");
    assert!(render("cpu", &cpu).status.success());
    let gpu = t.path().join("gpu");
    let g = render("wgpu", &gpu);
    let err = String::from_utf8_lossy(&g.stderr);
    if !cfg!(feature = "wgpu") {
        assert!(!g.status.success());
        assert!(err.contains("without the wgpu backend"), "{err}");
        return;
    }
    if !g.status.success()
        && std::env::var("CI").as_deref() != Ok("true")
        && err.contains("adapter")
    {
        eprintln!("skipped: {err}");
        return;
    }
    assert!(g.status.success(), "{err}");
    let said = String::from_utf8_lossy(&g.stdout);
    assert!(said.contains("rendered by wgpu ("), "{said}");
    for n in names(&cpu, "render_") {
        let db = psnr(&cpu.join(&n), &gpu.join(&n));
        println!("{n}: wgpu vs cpu PSNR {db:.1} dB");
        assert!(db >= 35.0, "{n}: PSNR {db:.1} dB");
    }
}
