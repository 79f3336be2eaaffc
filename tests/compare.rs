//! `camera::compare` and `boresight compare` against frozen `mrcal.projection_diff` outputs
//! (tests/data/compare/reference.json, written by tests/data/compare/gen.py with mrcal 2.2).

use boresight::camera::compare::{
    compare, rotation_cost, sample_imager, CompareError, CompareOptions, Comparison,
};
use boresight::camera::io::{read_camera, ReadOptions};
use boresight::camera::{AnyLens, Camera, Pinhole};
use std::path::{Path, PathBuf};

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(rel)
}

fn camera(rel: &str) -> Camera {
    read_camera(&data(rel), &ReadOptions::default())
        .unwrap()
        .camera
}

fn reference() -> serde_json::Value {
    let text = std::fs::read_to_string(data("compare/reference.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn opts_of(case: &serde_json::Value) -> CompareOptions {
    CompareOptions {
        gridn_width: case["gridn_width"].as_u64().unwrap() as usize,
        gridn_height: case["gridn_height"].as_u64().map(|v| v as usize),
        focus_radius: case["focus_radius"].as_f64(),
        focus_center: None,
        rotation: None,
    }
}

fn r10_of(case: &serde_json::Value) -> [f64; 3] {
    let r = case["r10"].as_array().unwrap();
    [0, 1, 2].map(|k| r[k].as_f64().unwrap())
}

fn worst_point_difference(c: &Comparison, case: &serde_json::Value) -> f64 {
    let diffs = case["diff"].as_array().unwrap();
    assert_eq!(diffs.len(), c.points.len());
    let mut worst = 0.0_f64;
    for (p, d) in c.points.iter().zip(diffs) {
        let ours = p.diff.unwrap();
        worst = worst
            .max((ours[0] - d[0].as_f64().unwrap()).abs())
            .max((ours[1] - d[1].as_f64().unwrap()).abs());
    }
    worst
}

/// With mrcal's own rotation (`implied_Rt10`), the grid, unprojection and projection reproduce
/// every frozen difference to 1e-6 px (the file holds 10 significant digits).
#[test]
fn reproduces_mrcal_differences_given_its_rotation() {
    let r = reference();
    for case in r["cases"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let a = camera(case["a"].as_str().unwrap());
        let b = camera(case["b"].as_str().unwrap());
        let opts = CompareOptions {
            rotation: Some(r10_of(case)),
            ..opts_of(case)
        };
        let c = compare(&a, &b, &opts).unwrap();
        let worst = worst_point_difference(&c, case);
        let tol = 1e-6 * case["max_px"].as_f64().unwrap().max(1.0);
        assert!(worst < tol, "{name}: worst per-point difference {worst} px");
    }
}

/// Our own fit against `mrcal.projection_diff`'s defaults: same grid shape; mean, rms and max
/// within 1e-3 relative (the brief allows 5 %; 3e-4 seen in `pinhole_focal`); each point within
/// 0.01 px; and our rotation's
/// cost (mrcal's cost function) no higher than mrcal's rotation's (to 1e-6 relative: both fits
/// stop where `1 − cos θ`, rounded to 1e-16 against θ² ≈ 1e-8, makes the cost noisy at ~1e-9).
///
/// Why not 1e-6 per point: mrcal's scipy fit starts from a random rotation and stops on
/// ftol/xtol 1e-8 where the cost `Σ θ⁴` is flat (roll about the axis for a symmetric change):
/// in `pinhole_focal` its rotation has a roll of 1e-5 rad where the optimum is the identity by
/// symmetry (0.008 px at the corners); ours is the identity. The other cases agree to ≲ 5e-4 px.
#[test]
fn matches_mrcal_projection_diff() {
    let r = reference();
    let cases = r["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 7);
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let a = camera(case["a"].as_str().unwrap());
        let b = camera(case["b"].as_str().unwrap());
        let opts = opts_of(case);
        let c = compare(&a, &b, &opts).unwrap();
        let shape = case["grid_shape"].as_array().unwrap();
        assert_eq!(
            (c.gridn_height as u64, c.gridn_width as u64),
            (shape[0].as_u64().unwrap(), shape[1].as_u64().unwrap()),
            "{name}"
        );
        let worst = worst_point_difference(&c, case);
        assert!(
            worst < 0.01,
            "{name}: worst per-point difference {worst} px, r10 {:?}",
            c.r10
        );
        for key in ["mean_px", "rms_px", "max_px"] {
            let theirs = case[key].as_f64().unwrap();
            let ours = match key {
                "mean_px" => c.mean_px,
                "rms_px" => c.rms_px,
                _ => c.max_px,
            };
            assert!(
                (ours - theirs).abs() <= 1e-3 * theirs.abs().max(1e-3),
                "{name} {key}: ours {ours} mrcal {theirs}"
            );
        }
        if opts.focus_radius != Some(0.0) {
            let ours = rotation_cost(&a, &b, &opts, c.r10).unwrap();
            let theirs = rotation_cost(&a, &b, &opts, r10_of(case)).unwrap();
            assert!(
                ours <= theirs * (1.0 + 1e-6),
                "{name}: cost {ours} > mrcal's {theirs}"
            );
        }
    }
}

/// The grid is exactly `mrcal.sample_imager`'s (6016×4016, 60 → 40 rows).
#[test]
fn grid_is_mrcal_sample_imager() {
    let r = reference();
    let case = &r["cases"][0];
    let q0 = case["q0"].as_array().unwrap();
    let (gw, gh, grid) = sample_imager(60, None, 6016, 4016).unwrap();
    assert_eq!((gw, gh), (60, 40));
    assert_eq!(grid.len(), q0.len());
    for (g, q) in grid.iter().zip(q0) {
        assert!((g[0] - q[0].as_f64().unwrap()).abs() < 1e-9);
        assert!((g[1] - q[1].as_f64().unwrap()).abs() < 1e-9);
    }
}

#[test]
fn identical_models_give_zero() {
    let a = camera("mrcal/opencv8-0.cameramodel");
    let c = compare(&a, &a, &CompareOptions::default()).unwrap();
    assert_eq!(c.valid_count, c.points.len());
    assert!(c.max_px < 1e-6, "max {}", c.max_px);
    assert!(c.fit_count > 3);
}

/// A principal-point shift of a pinhole is nearly a rotation: after the fit the difference
/// inside the focus region is tiny compared with the shift; without the fit it is the shift.
#[test]
fn principal_point_shift_is_absorbed_by_the_fit() {
    let pin = |cx: f64, cy: f64| Camera {
        lens: AnyLens::Pinhole(Pinhole::new(1200.0, 1200.0, cx, cy).unwrap()),
        width_px: 1280,
        height_px: 720,
    };
    let (a, b) = (pin(639.5, 359.5), pin(645.5, 355.5));
    let c = compare(&a, &b, &CompareOptions::default()).unwrap();
    let inside: f64 = c
        .points
        .iter()
        .filter(|p| {
            let (dx, dy) = (p.q[0] - c.focus_center[0], p.q[1] - c.focus_center[1]);
            dx.hypot(dy) < c.focus_radius
        })
        .filter_map(|p| p.diff_len())
        .fold(0.0, f64::max);
    assert!(inside < 0.1, "inside the focus region: {inside} px");
    let nofit = compare(
        &a,
        &b,
        &CompareOptions {
            focus_radius: Some(0.0),
            ..CompareOptions::default()
        },
    )
    .unwrap();
    let shift = 6.0_f64.hypot(4.0);
    assert!((nofit.mean_px - shift).abs() < 1e-9 && (nofit.max_px - shift).abs() < 1e-9);
}

#[test]
fn errors_are_typed() {
    let a = camera("mrcal/built-opencv4.mrcal22.cameramodel");
    let b = camera("mrcal/built-pinhole.mrcal22.cameramodel");
    assert!(matches!(
        compare(&a, &b, &CompareOptions::default()),
        Err(CompareError::ImagerMismatch { .. })
    ));
    let tiny = CompareOptions {
        focus_radius: Some(1.0),
        ..CompareOptions::default()
    };
    assert!(matches!(
        compare(&a, &a, &tiny),
        Err(CompareError::FocusTooFewPoints { .. })
    ));
    let bad = CompareOptions {
        gridn_width: 1,
        ..CompareOptions::default()
    };
    assert!(matches!(
        compare(&a, &a, &bad),
        Err(CompareError::BadGrid { .. })
    ));
}

fn run_cli(args: &[&std::ffi::OsStr]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_boresight"))
        .arg("compare")
        .args(args)
        .output()
        .unwrap()
}

/// `boresight compare --json` prints the library's numbers; figures are PNGs of the right
/// aspect ratio; an existing figure is refused (exit 2, file untouched) unless `--force`.
#[test]
fn cli_json_figures_and_overwrite() {
    let dir = tempfile::tempdir().unwrap();
    let a = data("mrcal/built-opencv4.mrcal22.cameramodel");
    let b = data("compare/built-opencv4-perturbed.cameramodel");
    let heat = dir.path().join("heat.png");
    let vec = dir.path().join("vec.png");
    let out = run_cli(&[
        a.as_os_str(),
        b.as_os_str(),
        "--json".as_ref(),
        "--gridn".as_ref(),
        "30".as_ref(),
        "--heatmap".as_ref(),
        heat.as_os_str(),
        "--vectors".as_ref(),
        vec.as_os_str(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let lib = compare(
        &camera("mrcal/built-opencv4.mrcal22.cameramodel"),
        &camera("compare/built-opencv4-perturbed.cameramodel"),
        &CompareOptions {
            gridn_width: 30,
            ..CompareOptions::default()
        },
    )
    .unwrap();
    assert_eq!(v["mean_px"].as_f64().unwrap(), lib.mean_px);
    assert_eq!(v["rms_px"].as_f64().unwrap(), lib.rms_px);
    assert_eq!(v["max_px"].as_f64().unwrap(), lib.max_px);
    assert_eq!(v["gridn_height"].as_u64().unwrap(), 17);
    for p in [&heat, &vec] {
        let img = image::open(p).unwrap();
        assert_eq!(img.width(), 1100);
        assert!(img.height() > 300 && img.height() < 900, "{}", img.height());
    }
    let before = std::fs::read(&heat).unwrap();
    let again = run_cli(&[
        a.as_os_str(),
        b.as_os_str(),
        "--focus-radius".as_ref(),
        "0".as_ref(),
        "--heatmap".as_ref(),
        heat.as_os_str(),
    ]);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    assert_eq!(std::fs::read(&heat).unwrap(), before);
    let forced = run_cli(&[
        a.as_os_str(),
        b.as_os_str(),
        "--focus-radius".as_ref(),
        "0".as_ref(),
        "--heatmap".as_ref(),
        heat.as_os_str(),
        "--force".as_ref(),
    ]);
    assert!(forced.status.success());
    assert_ne!(std::fs::read(&heat).unwrap(), before);
    // Different imagers: an error, exit 2.
    let bad = run_cli(&[
        a.as_os_str(),
        data("mrcal/built-pinhole.mrcal22.cameramodel").as_os_str(),
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("imagers differ"));
}

/// Live: /usr/bin/python3 with mrcal perturbs a model at random, runs `mrcal.projection_diff`
/// with its rotation, and we must reproduce the differences given that rotation, and the
/// statistics with our own fit.
#[cfg(feature = "mrcal")]
mod live {
    use super::*;

    const PY: &str = r#"
import sys, json, numpy as np, mrcal
src, out, seed = sys.argv[1], sys.argv[2], int(sys.argv[3])
rng = np.random.default_rng(seed)
a = mrcal.cameramodel(src)
lm, intr = a.intrinsics()
d = np.zeros_like(intr)
d[:4] = rng.normal(scale=2.0, size=4)
d[4:] = rng.normal(scale=1e-3, size=len(intr) - 4) * np.abs(intr[4:]).clip(1e-3)
b = mrcal.cameramodel(intrinsics=(lm, intr + d), imagersize=a.imagersize())
b.write(out)
a0 = mrcal.cameramodel(intrinsics=(lm, intr), imagersize=a.imagersize())
difflen, diff, q0, rt = mrcal.projection_diff((a0, b), use_uncertainties=False)
print(json.dumps({'diff': diff.reshape(-1, 2).tolist(), 'r10': mrcal.r_from_R(rt[:3, :]).tolist(),
                  'mean_px': float(np.nanmean(difflen)), 'max_px': float(np.nanmax(difflen))}))
"#;

    #[test]
    fn random_perturbations_match_mrcal() {
        let dir = tempfile::tempdir().unwrap();
        for (k, src) in [
            "mrcal/built-opencv4.mrcal22.cameramodel",
            "mrcal/built-pinhole.mrcal22.cameramodel",
            "mrcal/opencv8-0.cameramodel",
        ]
        .iter()
        .enumerate()
        {
            let out_path = dir.path().join(format!("b{k}.cameramodel"));
            let out = std::process::Command::new("/usr/bin/python3")
                .arg("-c")
                .arg(PY)
                .arg(data(src))
                .arg(&out_path)
                .arg(format!("{}", 17 + k))
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let case: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            let a = camera(src);
            let b = read_camera(&out_path, &ReadOptions::default())
                .unwrap()
                .camera;
            let given = compare(
                &a,
                &b,
                &CompareOptions {
                    rotation: Some(r10_of(&case)),
                    ..CompareOptions::default()
                },
            )
            .unwrap();
            let max_ref = case["max_px"].as_f64().unwrap();
            let worst = worst_point_difference(&given, &case);
            assert!(worst < 1e-6 * max_ref.max(1.0), "{src}: {worst} px");
            let ours = compare(&a, &b, &CompareOptions::default()).unwrap();
            for (key, v) in [("mean_px", ours.mean_px), ("max_px", ours.max_px)] {
                let theirs = case[key].as_f64().unwrap();
                assert!(
                    (v - theirs).abs() <= 1e-3 * theirs.max(1e-3),
                    "{src} {key}: ours {v}, mrcal {theirs}"
                );
            }
        }
    }
}
