//! The command-line conventions of `boresight --help` (issue 8, deliverable 2), run as the
//! built binary: every subcommand's `--help` has examples; `--json` prints one JSON document
//! with the documented keys; exit codes 0 / 1 / 2 as documented; no colour when stdout is not
//! a terminal.

use super::cli_util::{path_str as s, run_boresight as run};
use boresight::camera::io::{write_camera, CameraFormat, WriteOptions};
use boresight::camera::{AnyLens, Camera, OpenCv};
use serde_json::{json, Value};
use std::path::Path;
use std::process::Output;

/// Parses stdout as one JSON document and checks it has `keys`.
fn json_with(out: &Output, keys: &[&str]) -> Value {
    let v: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not JSON ({e}):\n{}",
            String::from_utf8_lossy(&out.stdout)
        )
    });
    for k in keys {
        assert!(v.get(k).is_some(), "key {k} missing in {v}");
    }
    v
}

const SUBCOMMANDS: &[&[&str]] = &[
    &["simulate"],
    &["detect"],
    &["calibrate-camera"],
    &["compare"],
    &["camera", "show"],
    &["camera", "convert"],
    &["camera", "project"],
    &["camera", "unproject"],
    &["targets", "list"],
    &["targets", "print"],
    &["bal"],
    &["report"],
    &["init"],
    &["demo"],
    &["calibrate"],
    &["georef"],
    &["export"],
];

#[test]
fn every_subcommand_help_has_examples() {
    for sub in SUBCOMMANDS {
        let mut args = sub.to_vec();
        args.push("--help");
        let out = run(&args);
        assert!(out.status.success(), "{sub:?} --help");
        let text = String::from_utf8_lossy(&out.stdout);
        let example = format!("  boresight {}", sub.join(" "));
        assert!(
            text.contains("Examples:") && text.contains(&example),
            "{sub:?} --help has no example `{example} ...`:\n{text}"
        );
    }
    let top = run(&["--help"]);
    let text = String::from_utf8_lossy(&top.stdout);
    for needle in [
        "Exit codes:",
        "  0  success",
        "  1  ",
        "  2  ",
        "NO_COLOR",
        "--json",
    ] {
        assert!(
            text.contains(needle),
            "boresight --help lacks {needle:?}:\n{text}"
        );
    }
}

#[test]
fn bad_usage_and_bad_input_exit_2_naming_the_problem() {
    let dir = tempfile::tempdir().expect("tmp");
    let missing = dir.path().join("nothere.json");
    let m = s(&missing);
    let cases: Vec<Vec<&str>> = vec![
        vec!["detect", "--no-such-flag"],
        vec!["simulate"],
        vec!["nosuchcommand"],
        vec!["camera", "show", m],
        vec!["compare", m, m],
        vec!["bal", m],
        vec!["report", m],
        vec!["init", "--check", m],
        vec![
            "calibrate-camera",
            "--observations",
            m,
            "--cage",
            m,
            "--out",
            s(dir.path()),
        ],
        vec!["targets", "list", "--family", "nosuchfamily"],
        vec!["detect", "--family", "nosuchfamily", "--out", m, m],
    ];
    for args in cases {
        let out = run(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.trim().is_empty(), "{args:?}: no message");
        if args.contains(&m) && !args.contains(&"nosuchfamily") {
            assert!(err.contains("nothere.json"), "{args:?}: {err}");
        }
        assert!(out.stdout.is_empty() || !args.contains(&"--json"));
    }
    // An unreadable image is a failed result (exit 1), not an error: the others are processed.
    let bad = dir.path().join("bad.png");
    std::fs::write(&bad, b"not a png").expect("write");
    let out_json = dir.path().join("det.json");
    let out = run(&["detect", "--out", s(&out_json), s(&bad), "--json"]);
    assert_eq!(out.status.code(), Some(1));
    let v = json_with(&out, &["out", "images", "targets", "failed", "per_image"]);
    assert_eq!(v["failed"], 1);
    assert!(v["per_image"][0]["error"]
        .as_str()
        .expect("error")
        .contains("bad.png"));
    // An existing output without --force: 2, and the file is unchanged.
    let before = std::fs::read(&out_json).expect("det.json");
    let out = run(&["detect", "--out", s(&out_json), s(&bad)]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--force"));
    assert_eq!(std::fs::read(&out_json).expect("det.json"), before);
}

/// Observations from the simulator's truth (exact projections, inside the image).
fn observations_from_truth(dir: &Path) -> std::path::PathBuf {
    let truth: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).expect("truth"))
            .expect("json");
    let (w, h) = (
        truth["width_px"].as_f64().expect("w"),
        truth["height_px"].as_f64().expect("h"),
    );
    let mut imgs = Vec::new();
    for (k, im) in truth["images"]
        .as_array()
        .expect("images")
        .iter()
        .enumerate()
    {
        let mut targets = Vec::new();
        for (j, t) in im["targets"]
            .as_array()
            .expect("targets")
            .iter()
            .enumerate()
        {
            let (x, y) = (t["x"].as_f64().expect("x"), t["y"].as_f64().expect("y"));
            if !(0.0..w).contains(&x) || !(0.0..h).contains(&y) {
                continue;
            }
            // A deterministic ±0.1 px perturbation, so that σ0 is finite.
            let e = 0.1 * (((k * 31 + j * 17) % 11) as f64 / 5.0 - 1.0);
            targets.push(json!({
                "id": t["id"], "family": t["family"], "kind": "coded",
                "x": x + e, "y": y - e, "sigma_px": 0.1, "radius_px": t["radius_px"],
                "confidence": 1.0
            }));
        }
        imgs.push(json!({"path": im["name"], "width": truth["width_px"],
                         "height": truth["height_px"], "targets": targets}));
    }
    let obs = dir.join("obs.json");
    std::fs::write(&obs, json!({ "images": imgs }).to_string()).expect("obs");
    obs
}

#[test]
fn json_outputs_parse_with_the_documented_keys() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();

    // simulate (no rendering: fast) and a rendered small one for detect.
    let sim = d.join("sim");
    let out = run(&[
        "simulate",
        "terrestrial",
        "--no-render",
        "--size",
        "1200x800",
        "--images",
        "6",
        "--out",
        s(&sim),
        "--json",
    ]);
    assert!(out.status.success());
    let v = json_with(&out, &["kind", "out", "exposures", "images", "files"]);
    assert_eq!(v["kind"], "terrestrial");
    assert!(v["files"]
        .as_array()
        .expect("files")
        .iter()
        .any(|f| f == "truth.json"));
    let img = d.join("img");
    let out = run(&[
        "simulate",
        "terrestrial",
        "--size",
        "600x400",
        "--images",
        "1",
        "--out",
        s(&img),
        "--json",
    ]);
    assert!(out.status.success());
    assert_eq!(json_with(&out, &["images"])["images"], 1);

    // detect
    let png: Vec<String> = std::fs::read_dir(img.join("images"))
        .expect("images")
        .map(|e| e.expect("entry").path().to_string_lossy().into_owned())
        .collect();
    let det = d.join("det.json");
    let out = run(&["detect", "--out", s(&det), &png[0], "--json"]);
    assert!(out.status.success());
    let v = json_with(&out, &["out", "images", "targets", "failed", "per_image"]);
    let written: Value =
        serde_json::from_str(&std::fs::read_to_string(&det).expect("det")).expect("det json");
    assert_eq!(
        v["targets"].as_u64(),
        Some(written["images"][0]["targets"].as_array().expect("t").len() as u64)
    );
    for k in ["path", "targets", "coded", "error"] {
        assert!(v["per_image"][0].get(k).is_some(), "per_image.{k}");
    }

    // calibrate-camera and report
    let obs = observations_from_truth(&sim);
    let cal = d.join("cal");
    let out = run(&[
        "calibrate-camera",
        "--observations",
        s(&obs),
        "--cage",
        s(&sim.join("cage.toml")),
        "--model",
        "opencv5",
        "--out",
        s(&cal),
        "--json",
    ]);
    assert!(out.status.success());
    let v = json_with(
        &out,
        &[
            "intrinsics",
            "rms_reprojection_px",
            "sigma0",
            "n_observations",
        ],
    );
    assert!(v["rms_reprojection_px"].as_f64().expect("rms") < 0.3);
    let out = run(&["report", s(&cal), "--force", "--json"]);
    assert!(out.status.success());
    let v = json_with(&out, &["dir", "written"]);
    assert!(v["written"]
        .as_array()
        .expect("written")
        .iter()
        .any(|p| p.as_str().is_some_and(|p| p.ends_with("report.html"))));

    // camera show, compare
    let cam = sim.join("camera.yml");
    let out = run(&["camera", "show", s(&cam), "--json"]);
    assert!(out.status.success());
    json_with(&out, &["model", "width_px", "height_px", "parameters"]);
    let out = run(&[
        "compare",
        s(&cam),
        s(&sim.join("camera.cameramodel")),
        "--json",
    ]);
    assert!(out.status.success());
    let v = json_with(&out, &["mean_px", "rms_px", "max_px"]);
    assert!(
        v["max_px"].as_f64().expect("max") < 1e-6,
        "same camera: {v}"
    );

    // camera convert: the file written reads back as the same camera
    let conv = d.join("conv.cameramodel");
    let out = run(&["camera", "convert", s(&cam), s(&conv), "--json"]);
    assert!(out.status.success());
    let v = json_with(&out, &["input", "output", "format", "model", "lost"]);
    assert_eq!(v["output"], s(&conv));
    assert!(v["lost"].as_array().expect("lost").is_empty(), "{v}");
    let out = run(&["compare", s(&cam), s(&conv), "--json"]);
    assert!(
        json_with(&out, &["max_px"])["max_px"]
            .as_f64()
            .expect("max")
            < 1e-6
    );

    // export of the calibration, as JSON
    let exported = d.join("exported.yml");
    let out = run(&[
        "export",
        s(&cal.join("calibration.json")),
        "--to",
        "opencv-yaml",
        "--out",
        s(&exported),
        "--json",
    ]);
    assert!(out.status.success());
    let v = json_with(&out, &["result", "kind", "output", "format", "lost"]);
    assert_eq!(v["output"], s(&exported));
    assert!(exported.exists());

    // targets list and print
    let out = run(&["targets", "list", "--family", "metashape12", "--json"]);
    assert!(out.status.success());
    json_with(&out, &["family", "targets"]);
    let sheet = d.join("sheet.svg");
    let out = run(&[
        "targets",
        "print",
        "--family",
        "metashape12",
        "--ids",
        "1-6",
        "--dot-radius-mm",
        "4",
        "-o",
        s(&sheet),
        "--json",
    ]);
    assert!(out.status.success());
    let v = json_with(&out, &["files", "ids", "pages", "grid", "scale_bar_mm"]);
    assert_eq!(v["ids"].as_array().expect("ids").len(), 6);
    for f in v["files"].as_array().expect("files") {
        assert!(Path::new(f.as_str().expect("path")).exists(), "{f}");
    }

    // bal, on a tiny problem
    let bal = d.join("tiny.bal");
    let cam9 = "0.01\n-0.02\n0.03\n0.1\n0.2\n-3.0\n500\n0\n0\n";
    std::fs::write(
        &bal,
        format!("2 2 4\n0 0 -10.5 3.25\n1 0 4.0 -2.0\n0 1 0.5 0.75\n1 1 1.5 -0.5\n{cam9}{cam9}0.1\n0.2\n1.0\n-0.3\n0.4\n1.2\n"),
    )
    .expect("bal");
    let out = run(&["bal", s(&bal), "--json"]);
    assert!(matches!(out.status.code(), Some(0 | 1)));
    json_with(&out, &["initial_cost", "final_cost", "iterations"]);

    // init and init --check
    let proj = d.join("proj");
    std::fs::create_dir_all(proj.join("images")).expect("mkdir");
    let p = proj.join("project.toml");
    let out = run(&["init", s(&p), "--json"]);
    assert!(out.status.success());
    assert_eq!(json_with(&out, &["path", "written"])["written"], true);
    let lens = OpenCv::new(1000.0, 1001.0, 639.5, 479.5, vec![0.0; 5]).expect("lens");
    let camera = Camera {
        lens: AnyLens::OpenCv(lens),
        width_px: 1280,
        height_px: 960,
    };
    let text = write_camera(&camera, CameraFormat::OpenCvYaml, &WriteOptions::default())
        .expect("yaml")
        .text;
    std::fs::write(proj.join("camera.yml"), text).expect("camera");
    for name in ["img_0001.jpg", "img_0002.jpg", "img_0003.png"] {
        std::fs::write(proj.join("images").join(name), b"x").expect("img");
    }
    for name in ["sbet.out", "smrmsg.out", "events.csv", "cage.toml"] {
        std::fs::write(proj.join(name), b"x").expect("file");
    }
    let out = run(&["init", "--check", s(&p), "--json"]);
    assert!(out.status.success());
    let v = json_with(&out, &["path", "valid", "cameras", "base_dir"]);
    assert_eq!(v["valid"], true);
    assert_eq!(v["cameras"], 1);
}

#[test]
fn summaries_are_plain_text_when_not_on_a_terminal() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = run(&[
        "simulate",
        "terrestrial",
        "--no-render",
        "--size",
        "600x400",
        "--images",
        "2",
        "--out",
        s(dir.path()),
    ]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.starts_with("ok: terrestrial: "), "{text}");
    assert!(
        !text.contains('\x1b'),
        "colour codes in piped output: {text:?}"
    );
    // -q: nothing on stdout; -v: the files written.
    let q = run(&[
        "-q",
        "simulate",
        "terrestrial",
        "--no-render",
        "--size",
        "600x400",
        "--images",
        "2",
        "--out",
        s(dir.path()),
        "--force",
    ]);
    assert!(q.status.success() && q.stdout.is_empty());
    let v = run(&[
        "-v",
        "simulate",
        "terrestrial",
        "--no-render",
        "--size",
        "600x400",
        "--images",
        "2",
        "--out",
        s(dir.path()),
        "--force",
    ]);
    assert!(String::from_utf8_lossy(&v.stdout).contains("truth.json"));
    // -q and -v together are a usage error.
    assert_eq!(
        run(&["-q", "-v", "targets", "list", "--family", "metashape12"])
            .status
            .code(),
        Some(2)
    );
}
