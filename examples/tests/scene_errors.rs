//! Bad scene files give one clear error that names the key, and write nothing (docs/DESIGN.md §6.3).

use std::process::Command;

const GOOD: &str = r#"
[domain]
size = [1.0, 0.5, 0.25]
cells = [16, 8, 4]
[time]
frames = 1
fps = 60
[[fluid]]
min = [0.0, 0.0, 0.0]
max = [0.3, 0.3, 0.25]
[analysis]
layers = 2
lambda = 3.0
[diffuse]
enabled = false
[output]
heatmap_every = 0
"#;

/// Runs `spindrift run` on `scene` with extra args; returns (success, stderr, wrote).
fn run(scene: &str, extra: &[&str]) -> (bool, String, bool) {
    let t = tempfile::tempdir().unwrap();
    let file = t.path().join("scene.toml");
    std::fs::write(&file, scene).unwrap();
    let out = t.path().join("out");
    let mut args = vec![
        "run".to_string(),
        file.to_string_lossy().into_owned(),
        "--output".into(),
        out.to_string_lossy().into_owned(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let o = Command::new(env!("CARGO_BIN_EXE_spindrift"))
        .args(&args)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    (o.status.success(), err, out.exists())
}

fn bad(scene: &str, extra: &[&str], needles: &[&str]) {
    let (okay, err, wrote) = run(scene, extra);
    assert!(!okay, "accepted: {scene}");
    assert!(!wrote, "wrote output for a bad scene: {err}");
    assert_eq!(err.trim().lines().count(), 1, "not one line: {err}");
    assert!(err.starts_with("error:"), "{err}");
    for n in needles {
        assert!(err.contains(n), "`{n}` not in: {err}");
    }
}

#[test]
fn scene_good_file_runs() {
    let (okay, err, wrote) = run(GOOD, &[]);
    assert!(okay, "{err}");
    assert!(wrote);
}

#[test]
fn scene_unknown_keys_are_named() {
    bad(
        &GOOD.replace("size =", "sizes ="),
        &[],
        &["domain", "sizes"],
    );
    bad(&format!("{GOOD}\n[extra]\nx = 1\n"), &[], &["extra"]);
    bad(
        &GOOD.replace("[diffuse]\nenabled", "[diffuse]\nenable"),
        &[],
        &["diffuse", "enable"],
    );
    bad(
        GOOD,
        &["--set", "analysis.epsilon=0.1"],
        &["analysis.epsilon"],
    );
    bad(GOOD, &["--set", "flip.foo=1"], &["flip", "foo"]);
    bad(
        &format!("{GOOD}\n[[solid]]\ntype = \"cone\"\nradius = 1.0\n"),
        &[],
        &["solid", "cone"],
    );
    bad(
        &format!("{GOOD}\n[[solid]]\ntype = \"sphere\"\ncenter = [0.5, 0.2, 0.1]\nradius = 0.1\nspeed = 2\n"),
        &[],
        &["solid", "speed"],
    );
}

#[test]
fn scene_bad_values_are_named() {
    bad(
        &GOOD.replace("[1.0, 0.5, 0.25]", "[1.0, -0.5, 0.25]"),
        &[],
        &["domain.size[1]"],
    );
    bad(
        &GOOD.replace("[16, 8, 4]", "[0, 8, 4]"),
        &[],
        &["domain.cells[0]"],
    );
    bad(
        &GOOD.replace("[16, 8, 4]", "[16, 9, 4]"),
        &[],
        &["domain.cells", "cubic"],
    );
    bad(
        &GOOD.replace("max = [0.3, 0.3, 0.25]", "max = [0.3, 0.7, 0.25]"),
        &[],
        &["fluid[0].max[1]", "outside"],
    );
    bad(
        &GOOD.replace("min = [0.0, 0.0, 0.0]", "min = [0.4, 0.0, 0.0]"),
        &[],
        &["fluid[0].max[0]"],
    );
    bad(
        &GOOD.replace("layers = 2", "layers = 0"),
        &[],
        &["analysis.layers"],
    );
    bad(
        &GOOD.replace("frames = 1", "frames = -3"),
        &[],
        &["time.frames"],
    );
    bad(GOOD, &["--set", "analysis.eps=-1"], &["analysis.eps"]);
    bad(
        GOOD,
        &["--set", "flip.preconditioner=magic"],
        &["flip.preconditioner"],
    );
    bad(
        GOOD,
        &["--set", "domain.open=[\"x+\", \"top\"]"],
        &["domain.open[1]"],
    );
    bad(GOOD, &["--set", "time.fps=\"fast\""], &["time.fps"]);
    bad(
        &format!("{GOOD}\n[[emitter]]\nmin = [0.5, 0.3, 0.1]\nmax = [0.51, 0.31, 0.11]\nvelocity = [1.0, 0.0, 0.0]\n"),
        &[],
        &["emitter[0]", "cell"],
    );
    bad("[domain\nsize = 1", &[], &["TOML", "line"]);
    bad(GOOD, &["--frames", "0"], &["--frames"]);
    bad(GOOD, &["--set", "nonsense"], &["--set"]);
}

/// A command-line mistake is one line that keeps what clap says: the names of the missing
/// arguments, the subcommand it meant, the file that is not there. Exit 2, as clap's own.
#[test]
fn command_line_errors_keep_clap_s_details_on_one_line() {
    let t = tempfile::tempdir().unwrap();
    let missing = t.path().join("no_such_scene.toml");
    for (args, needles) in [
        (
            vec!["enhanse"],
            vec!["unrecognized subcommand 'enhanse'", "'enhance'"],
        ),
        (
            vec!["enhance", "--output", "x"],
            vec!["required arguments", "--particles", "--particle-diameter"],
        ),
        (
            vec!["run", "--frmes", "3", "dam-break"],
            vec!["'--frmes'", "--frames"],
        ),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_spindrift"))
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(
            err.trim().lines().count(),
            1,
            "{args:?}: not one line: {err}"
        );
        assert!(err.starts_with("error:"), "{err}");
        for n in needles {
            assert!(err.contains(n), "{args:?}: `{n}` not in: {err}");
        }
    }
    let o = Command::new(env!("CARGO_BIN_EXE_spindrift"))
        .args(["run", missing.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("not found"), "{err}");
}

/// `run`'s scene and `enhance --set` read the `[analysis]` keys with one parser
/// (`spindrift_pipeline::scene::analysis_keys`): the same bad value is refused with the same
/// message (the scene's names the scene first).
#[test]
fn run_and_enhance_refuse_bad_analysis_keys_alike() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("in");
    std::fs::create_dir(&dir).unwrap();
    std::fs::write(
        dir.join("frame_0.ply"),
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n",
    )
    .unwrap();
    let pattern = format!("{}/frame_*.ply", dir.display());
    for set in [
        "analysis.layers=99",
        "analysis.layers=2.5",
        "analysis.lambda=-1",
        "analysis.v_ref=0",
        "analysis.nope=1",
        "analysis.solver=\"bogus\"",
    ] {
        let line = |args: &[&str]| {
            let o = Command::new(env!("CARGO_BIN_EXE_spindrift"))
                .args(args)
                .output()
                .unwrap();
            assert!(!o.status.success(), "{args:?}");
            let e = String::from_utf8_lossy(&o.stderr).trim().to_string();
            assert_eq!(e.lines().count(), 1, "{e}");
            e
        };
        let out = t.path().join("out");
        let r = line(&[
            "run",
            "dam-break",
            "--output",
            out.to_str().unwrap(),
            "--set",
            set,
        ]);
        let e = line(&[
            "enhance",
            "--particles",
            &pattern,
            "--particle-diameter",
            "0.01",
            "--output",
            out.to_str().unwrap(),
            "--set",
            set,
        ]);
        let msg = e.strip_prefix("error: ").unwrap_or(&e);
        assert!(msg.starts_with("analysis."), "{set}: {e}");
        assert!(r.ends_with(msg), "{set}: run says `{r}`, enhance `{e}`");
    }
}
