//! `boresight calibrate-camera`, run as the built binary on simulated terrestrial datasets:
//! the simulator (`boresight simulate terrestrial --no-render`) writes the cage, the true
//! camera (camera.yml) and truth.json with the exact projections of every cage target in
//! view; the observations are those projections plus Gaussian noise of a known σ, written
//! in the detection contract. The recovered intrinsics are checked against the true camera
//! within 4σ, the σ against the actual errors, the outputs are loaded back, and overwrite
//! protection and a malformed observations file are checked.

use super::cli_util::{path_str as s, read_json, run_boresight as run};
use boresight::camera::io::{read_camera, ReadOptions};
use boresight::camera::LensModel;
use boresight::sim::rng::Rng;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::Output;

/// Simulates a small terrestrial dataset (no images) into `dir` and writes `obs.json`: the
/// true projections plus N(0, σ²) noise per coordinate. Returns the observations path.
fn simulated(dir: &Path, images: usize, sigma_px: f64, seed: u64) -> PathBuf {
    let out = run(&[
        "simulate",
        "terrestrial",
        "--no-render",
        "--size",
        "1200x800",
        "--images",
        &images.to_string(),
        "--seed",
        &seed.to_string(),
        "--out",
        s(dir),
    ]);
    assert!(out.status.success(), "simulate failed");
    let truth = read_json(&dir.join("truth.json"));
    let (w, h) = (
        truth["width_px"].as_u64().expect("w"),
        truth["height_px"].as_u64().expect("h"),
    );
    let mut rng = Rng::new(seed, 77);
    let mut imgs = Vec::new();
    for im in truth["images"].as_array().expect("images") {
        let mut targets = Vec::new();
        for t in im["targets"].as_array().expect("targets") {
            let (x, y) = (t["x"].as_f64().expect("x"), t["y"].as_f64().expect("y"));
            if !(0.0..w as f64).contains(&x) || !(0.0..h as f64).contains(&y) {
                continue;
            }
            targets.push(json!({
                "id": t["id"], "family": t["family"], "kind": "coded",
                "x": x + sigma_px * rng.normal(), "y": y + sigma_px * rng.normal(),
                "sigma_px": sigma_px, "radius_px": t["radius_px"], "confidence": 1.0
            }));
        }
        imgs.push(json!({"path": im["name"], "width": w, "height": h, "targets": targets}));
    }
    let obs = dir.join("obs.json");
    std::fs::write(
        &obs,
        serde_json::to_string_pretty(&json!({ "images": imgs })).expect("ser"),
    )
    .expect("write obs");
    obs
}

fn calibrate(obs: &Path, cage: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "calibrate-camera",
        "--observations",
        s(obs),
        "--cage",
        s(cage),
        "--out",
        s(out),
    ];
    args.extend_from_slice(extra);
    run(&args)
}

#[test]
fn opencv5_recovers_the_simulated_camera_within_4_sigma_and_writes_loadable_outputs() {
    let dir = tempfile::tempdir().expect("tmp");
    let sigma_px = 0.15;
    let obs = simulated(dir.path(), 10, sigma_px, 3);
    let out = dir.path().join("cal");
    let r = calibrate(
        &obs,
        &dir.path().join("cage.toml"),
        &out,
        &["--model", "opencv5"],
    );
    assert!(r.status.success(), "calibrate-camera failed");

    let truth = read_camera(&dir.path().join("camera.yml"), &ReadOptions::default())
        .expect("true camera")
        .camera;
    let cal = read_json(&out.join("calibration.json"));
    let intr = cal["intrinsics"].as_array().expect("intrinsics");
    let true_values = truth.lens.params();
    let names: Vec<&str> = truth.lens.param_specs().iter().map(|p| p.name).collect();
    assert_eq!(intr.len(), true_values.len());
    let mut z2 = 0.0;
    for (k, p) in intr.iter().enumerate() {
        assert_eq!(p["name"].as_str(), Some(names[k]));
        let v = p["value"].as_f64().expect("value");
        let sg = p["sigma"].as_f64().expect("sigma of a free parameter");
        assert!(sg > 0.0 && sg.is_finite());
        let z = (v - true_values[k]) / sg;
        eprintln!("{}: {v} vs {} (σ {sg}, z {z:.2})", names[k], true_values[k]);
        assert!(
            z.abs() < 4.0,
            "{}: {v} vs true {} is {z:.2} σ",
            names[k],
            true_values[k]
        );
        z2 += z * z;
    }
    // The σ are plausible: normalised errors neither far too large nor far too small.
    let z_rms = (z2 / intr.len() as f64).sqrt();
    assert!(
        (0.1..2.5).contains(&z_rms),
        "RMS of normalised errors {z_rms}"
    );
    // σ0 near 1 (the observation σ are the simulated ones) and the RMS near σ·√2.
    let sigma0 = cal["sigma0"].as_f64().expect("sigma0");
    assert!((0.8..1.2).contains(&sigma0), "sigma0 {sigma0}");
    let rms = cal["rms_reprojection_px"].as_f64().expect("rms");
    assert!(
        (rms / (sigma_px * 2f64.sqrt()) - 1.0).abs() < 0.2,
        "rms {rms}"
    );
    assert_eq!(cal["images"].as_array().expect("images").len(), 10);
    assert_eq!(cal["solver"]["converged"], true);

    // Every camera file loads back and equals the estimate to the files' precision.
    let est: Vec<f64> = intr
        .iter()
        .map(|p| p["value"].as_f64().unwrap_or(f64::NAN))
        .collect();
    for name in [
        "camera.yml",
        "camera.xml",
        "camera.cameramodel",
        "camera.json",
    ] {
        let c = read_camera(&out.join(name), &ReadOptions::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"))
            .camera;
        assert_eq!((c.width_px, c.height_px), (truth.width_px, truth.height_px));
        for (a, b) in c.lens.params().iter().zip(&est) {
            assert!(
                (a - b).abs() <= 1e-9 * b.abs().max(1.0),
                "{name}: {a} vs {b}"
            );
        }
    }

    // The report: JSON with every section, HTML with the figures.
    let rep = read_json(&out.join("report.json"));
    let n_obs: usize = read_json(&obs)["images"]
        .as_array()
        .expect("images")
        .iter()
        .map(|i| i["targets"].as_array().map_or(0, Vec::len))
        .sum();
    assert_eq!(rep["image_residuals"].as_array().expect("res").len(), n_obs);
    assert_eq!(rep["parameters"].as_array().expect("params").len(), 9);
    let curve = &rep["distortion"][0];
    assert!(curve["valid_radius_px"].as_f64().expect("valid radius") > 300.0);
    // The curve follows the true OpenCV lens inside the valid region (along +x from the
    // principal point: r_d = f·x·(1 + k1 x² + k2 x⁴ + k3 x⁶) + 3·p2·f·x², x = r/f).
    let (tf, k1, k2, p2, k3) = (
        true_values[0],
        true_values[4],
        true_values[5],
        true_values[7],
        true_values[8],
    );
    let valid = curve["valid_radius_px"].as_f64().unwrap_or(0.0);
    let mut compared = 0;
    for smp in curve["samples"].as_array().expect("samples") {
        let r = smp["radius_px"].as_f64().expect("r");
        if r > valid {
            continue;
        }
        let x = r / tf;
        let x2 = x * x;
        let want = tf * x * (k1 * x2 + k2 * x2 * x2 + k3 * x2 * x2 * x2) + 3.0 * p2 * tf * x2;
        let got = smp["radial_px"].as_f64().expect("d");
        assert!((got - want).abs() < 0.3, "r {r}: {got} vs {want}");
        compared += 1;
    }
    assert!(compared > 20);
    for c in cal["high_correlations"].as_array().expect("correlations") {
        assert!(c["rho"].as_f64().expect("rho").abs() > 0.9, "{c}");
    }
    let names_c = rep["correlation"]["names"].as_array().expect("names");
    assert_eq!(names_c.len(), 9);
    // The full matrix (not only |ρ| > 0.9): fx and fy are strongly but not perfectly
    // correlated, and the matrix is symmetric.
    let m = &rep["correlation"]["values"];
    let fxfy = m[0][1].as_f64().expect("rho");
    assert!(fxfy > 0.5 && fxfy < 1.0, "fx/fy {fxfy}");
    assert_eq!(m[1][0].as_f64(), Some(fxfy));
    let nonzero = (0..9)
        .flat_map(|i| (0..9).map(move |j| (i, j)))
        .filter(|&(i, j)| i != j && m[i][j].as_f64().is_some_and(|v| v != 0.0))
        .count();
    assert_eq!(nonzero, 72, "every off-diagonal correlation is filled");
    let html = std::fs::read_to_string(out.join("report.html")).expect("html");
    assert!(html.contains("<svg"), "report.html has no inline figures");
    let figs: Vec<String> = std::fs::read_dir(out.join("figures"))
        .expect("figures")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    for key in ["distortion", "correlation"] {
        assert!(
            figs.iter().any(|f| f.contains(key) && f.ends_with(".svg")),
            "no {key} figure in {figs:?}"
        );
    }
    assert!(figs.len() >= 8, "figures: {figs:?}");

    // A second run into the same folder is refused without --force, accepted with it.
    let again = calibrate(
        &obs,
        &dir.path().join("cage.toml"),
        &out,
        &["--model", "opencv5"],
    );
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    let forced = calibrate(
        &obs,
        &dir.path().join("cage.toml"),
        &out,
        &["--model", "opencv5", "--force", "--json"],
    );
    assert!(forced.status.success());
    let printed: Value = serde_json::from_slice(&forced.stdout).expect("--json prints JSON");
    assert_eq!(printed["sigma0"], cal["sigma0"]);
}

#[test]
fn fixed_parameters_stay_at_their_initial_value_and_pinhole_misfit_shows_in_sigma0() {
    let dir = tempfile::tempdir().expect("tmp");
    let obs = simulated(dir.path(), 8, 0.2, 5);
    let cage = dir.path().join("cage.toml");
    let out = dir.path().join("fix");
    let r = calibrate(
        &obs,
        &cage,
        &out,
        &["--model", "opencv5", "--fix", "k3,p1,p2"],
    );
    assert!(r.status.success());
    let cal = read_json(&out.join("calibration.json"));
    for p in cal["intrinsics"].as_array().expect("intrinsics") {
        let fixed = ["k3", "p1", "p2"].contains(&p["name"].as_str().unwrap_or(""));
        assert_eq!(p["fixed"], fixed, "{p}");
        if fixed {
            assert_eq!(p["value"].as_f64(), Some(0.0));
            assert!(p["sigma"].is_null());
        }
    }
    // A pinhole cannot absorb the true k1 = -0.08: σ0 is well above 1 (≈ 3 here).
    let out = dir.path().join("pinhole");
    let r = calibrate(&obs, &cage, &out, &["--model", "pinhole"]);
    assert!(r.status.code() == Some(0) || r.status.code() == Some(1));
    let cal = read_json(&out.join("calibration.json"));
    let s0 = cal["sigma0"].as_f64().expect("sigma0");
    assert!(s0 > 2.0, "pinhole sigma0 {s0}");
    // An unknown parameter name is an error naming it.
    let r = calibrate(&obs, &cage, &dir.path().join("bad"), &["--fix", "k9"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("k9"));
}

#[test]
fn malformed_observations_give_an_error_naming_the_file() {
    let dir = tempfile::tempdir().expect("tmp");
    let obs = dir.path().join("broken_obs.json");
    std::fs::write(&obs, "{\"images\": [{\"path\": 3}]").expect("write");
    let cage = dir.path().join("cage.toml");
    std::fs::write(
        &cage,
        boresight::cage::cage_to_toml(&boresight::cage::terrestrial_cage()),
    )
    .expect("cage");
    let out = dir.path().join("out");
    let r = calibrate(&obs, &cage, &out, &[]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("broken_obs.json"), "{err}");
    assert!(!out.join("calibration.json").exists());
    // A missing file too.
    let r = calibrate(&dir.path().join("nothere.json"), &cage, &out, &[]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("nothere.json"));
}

#[test]
fn real_chain_simulate_detect_calibrate_recovers_the_camera() {
    // Rendered images (6 exposures at the default 3000x2000, the size the coded targets are
    // decodable at), the real detector, then calibrate-camera.
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let r = run(&[
        "simulate",
        "terrestrial",
        "--images",
        "6",
        "--out",
        s(d),
        "-q",
    ]);
    assert!(r.status.success(), "simulate failed");
    let mut images: Vec<String> = std::fs::read_dir(d.join("images"))
        .expect("images")
        .map(|e| e.expect("entry").path().to_string_lossy().into_owned())
        .collect();
    images.sort();
    assert_eq!(images.len(), 6);
    let det = d.join("det.json");
    let mut args = vec!["detect", "-q", "--out", s(&det)];
    args.extend(images.iter().map(String::as_str));
    assert!(run(&args).status.success(), "detect failed");
    let out = d.join("cal");
    let r = calibrate(&det, &d.join("cage.toml"), &out, &["--model", "opencv5"]);
    assert!(r.status.success(), "calibrate-camera failed");
    let truth = read_camera(&d.join("camera.yml"), &ReadOptions::default())
        .expect("true camera")
        .camera;
    let cal = read_json(&out.join("calibration.json"));
    assert!(cal["n_observations"].as_u64().expect("n") > 100);
    for (p, t) in cal["intrinsics"]
        .as_array()
        .expect("intrinsics")
        .iter()
        .zip(truth.lens.params())
    {
        let v = p["value"].as_f64().expect("value");
        let sg = p["sigma"].as_f64().expect("sigma");
        assert!(
            (v - t).abs() < 4.0 * sg,
            "{}: {v} vs {t} (σ {sg})",
            p["name"]
        );
    }
    // The detector's σ are realistic to a factor of a few, the fit is subpixel.
    let s0 = cal["sigma0"].as_f64().expect("sigma0");
    assert!((0.3..5.0).contains(&s0), "sigma0 {s0}");
    assert!(cal["rms_reprojection_px"].as_f64().expect("rms") < 0.3);
    assert!(out.join("report.html").exists());
    // The complete output folder of the real chain (issue 5: a complete report on a
    // simulator dataset): every camera file, calibration.json with the projection
    // uncertainty, report.json with every section, every figure as SVG and PNG, the tables.
    for f in [
        "camera.yml",
        "camera.xml",
        "camera.cameramodel",
        "camera_metashape.xml",
        "cameras.txt",
        "camera.json",
        "report.json",
        "tables/parameters.csv",
        "tables/parameters.md",
        "tables/parameters.txt",
        "tables/image_rms.csv",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let n_obs = cal["n_observations"].as_u64().expect("n") as usize;
    let pu = cal["projection_uncertainty"]
        .as_array()
        .expect("uncertainty");
    assert_eq!(pu.len(), 2, "at infinity and at the working distance");
    for u in pu {
        let c = u["centre_sigma_px"].as_f64().expect("centre σ");
        assert!(c > 0.0 && c < 1.0, "centre projection σ {c}");
    }
    let rep = read_json(&out.join("report.json"));
    assert_eq!(rep["summary"]["converged"], true);
    assert_eq!(rep["parameters"].as_array().expect("params").len(), 9);
    assert_eq!(
        rep["image_residuals"].as_array().expect("residuals").len(),
        n_obs
    );
    assert!(!rep["distortion"].as_array().expect("distortion").is_empty());
    assert_eq!(
        rep["correlation"]["names"].as_array().expect("names").len(),
        9
    );
    let rms_rows = std::fs::read_to_string(out.join("tables/image_rms.csv")).expect("csv");
    assert_eq!(rms_rows.lines().count(), 1 + 6, "{rms_rows}");
    let html = std::fs::read_to_string(out.join("report.html")).expect("html");
    for key in [
        "image_residuals",
        "sensor_residuals",
        "coverage",
        "distortion",
        "correlation",
    ] {
        for ext in ["svg", "png"] {
            let f = out.join("figures").join(format!("{key}.{ext}"));
            assert!(
                std::fs::metadata(&f).is_ok_and(|m| m.len() > 100),
                "{} missing or empty",
                f.display()
            );
        }
        assert!(html.contains(key), "report.html does not show {key}");
    }
    assert!(
        html.contains("Projection sigma"),
        "no projection σ in the report"
    );
}

#[test]
fn fisheye_and_brown_fraser_models_fit_and_formats_that_cannot_hold_them_are_skipped() {
    let dir = tempfile::tempdir().expect("tmp");
    let obs = simulated(dir.path(), 8, 0.2, 7);
    let cage = dir.path().join("cage.toml");
    for (model, extra, skipped) in [
        ("kannala_brandt", vec![], vec!["camera.cameramodel"]),
        (
            "brown_fraser",
            vec!["--pixel-pitch-mm", "0.005"],
            vec![
                "camera.yml",
                "camera.xml",
                "camera.cameramodel",
                "cameras.txt",
            ],
        ),
    ] {
        let out = dir.path().join(model);
        let mut args = vec!["--model", model];
        args.extend(extra);
        let r = calibrate(&obs, &cage, &out, &args);
        assert!(r.status.success(), "{model}");
        let err = String::from_utf8_lossy(&r.stderr);
        for f in &skipped {
            assert!(err.contains(f), "{model}: {f} not reported skipped: {err}");
            assert!(!out.join(f).exists(), "{model}: {f} written");
        }
        // The true OpenCV-5 lens is represented well by both: σ0 ≈ 1 with the simulated σ.
        let cal = read_json(&out.join("calibration.json"));
        let s0 = cal["sigma0"].as_f64().expect("sigma0");
        assert!((0.8..1.25).contains(&s0), "{model}: sigma0 {s0}");
        assert_eq!(cal["model"], model);
        let back = read_camera(&out.join("camera.json"), &ReadOptions::default())
            .expect("camera.json")
            .camera;
        for (a, p) in back
            .lens
            .params()
            .iter()
            .zip(cal["intrinsics"].as_array().expect("intrinsics"))
        {
            assert_eq!(Some(*a), p["value"].as_f64(), "{model}");
        }
    }
    let bf = read_json(&dir.path().join("brown_fraser/calibration.json"));
    assert_eq!(bf["intrinsics"][3]["unit"], "mm^-2", "K1 unit");
    // Brown–Fraser without the pixel pitch is refused.
    let r = calibrate(
        &obs,
        &cage,
        &dir.path().join("bf2"),
        &["--model", "brown_fraser"],
    );
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("--pixel-pitch-mm"));
}

/// `--data-snooping`: three observations given gross errors (4–6 px against σ 0.1 px) are
/// rejected — exactly those, listed with their image and label in calibration.json and the
/// report — and the RMS returns to the noise level; without snooping they stay in.
#[test]
fn data_snooping_rejects_the_injected_blunders() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let obs = simulated(d, 8, 0.1, 31);
    let mut doc = read_json(&obs);
    let mut blunders = Vec::new();
    for (i, (dx, dy)) in [(1usize, (5.0, 0.0)), (4, (0.0, -4.0)), (6, (3.5, 3.5))] {
        let im = &mut doc["images"][i];
        let path = im["path"].as_str().expect("path").to_string();
        let t = &mut im["targets"][3];
        t["x"] = json!(t["x"].as_f64().expect("x") + dx);
        t["y"] = json!(t["y"].as_f64().expect("y") + dy);
        blunders.push((path, t["id"].as_u64().expect("id")));
    }
    std::fs::write(&obs, serde_json::to_string(&doc).expect("ser")).expect("write");
    let cage = d.join("cage.toml");

    let plain = calibrate(&obs, &cage, &d.join("plain"), &["--json"]);
    assert!(plain.status.success());
    let plain: Value = serde_json::from_slice(&plain.stdout).expect("json");
    assert!(plain["rejected"].as_array().expect("rejected").is_empty());

    let snooped = calibrate(
        &obs,
        &cage,
        &d.join("snooped"),
        &["--data-snooping", "--json"],
    );
    assert!(snooped.status.success());
    let v: Value = serde_json::from_slice(&snooped.stdout).expect("json");
    let got: Vec<(String, u64, f64)> = v["rejected"]
        .as_array()
        .expect("rejected")
        .iter()
        .map(|r| {
            assert_eq!(r["kind"], "image point");
            (
                r["image"].as_str().expect("image").to_string(),
                r["label"].as_u64().expect("label"),
                r["w"].as_f64().expect("w").abs(),
            )
        })
        .collect();
    // The blunders are rejected first (largest |w|); Baarda's test at α0 = 0.001 per
    // component may then reject a few good observations out of the ~600 tested, but only
    // from the noise tail (|w| < 4.5 has probability 1 − 7e-6 per component).
    assert!(got.len() >= 3, "{got:?}");
    let mut first: Vec<(String, u64)> = got[..3].iter().map(|g| (g.0.clone(), g.1)).collect();
    first.sort();
    blunders.sort();
    assert_eq!(first, blunders, "{got:?}");
    assert!(got[..3].iter().all(|g| g.2 > 10.0), "{got:?}");
    assert!(
        got.len() <= 6 && got[3..].iter().all(|g| g.2 > 3.29 && g.2 < 4.5),
        "{got:?}"
    );
    let (rms_plain, rms) = (
        plain["rms_reprojection_px"].as_f64().expect("rms"),
        v["rms_reprojection_px"].as_f64().expect("rms"),
    );
    assert!(rms < 0.16 && rms_plain > 2.0 * rms, "{rms_plain} → {rms}");
    assert!((v["sigma0"].as_f64().expect("σ0") - 1.0).abs() < 0.2);
    let page = std::fs::read_to_string(d.join("snooped/report.html")).expect("report");
    assert!(page.contains("Rejected observations") && page.contains(&blunders[0].0));
    assert!(d.join("snooped/tables/rejected.csv").is_file());
}
