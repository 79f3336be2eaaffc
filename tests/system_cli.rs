//! Tests: `boresight calibrate PROJECT.toml` and `boresight georef` on a simulated van test
//! written as real files (SBET, SMRMSG, event CSV, control file, camera file, and the
//! observations in the detection contract, from the simulator's true projections with noise),
//! checked against the simulator's truth.

use boresight::cage::Cage;
use boresight::camera::io::{write_camera, CameraFormat, WriteOptions as CamWrite};
use boresight::camera::{AnyLens, Camera, OpenCv};
use boresight::sim::dataset::{dataset_truth, write_dataset, ImageFormat, WriteOptions};
use boresight::sim::hazards::scenario_prints;
use boresight::sim::{build_scenario, Scenario, ScenarioConfig};
use serde_json::{json, Value};
use std::path::Path;
use std::process::Command;

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_boresight"))
        .args(args)
        .output()
        .expect("run boresight")
}

/// The demo's true camera (3000 x 2000 px); also used by `projlabel`.
pub(crate) fn lens() -> AnyLens {
    AnyLens::OpenCv(
        OpenCv::new(
            2333.3,
            2333.3,
            1502.7,
            997.4,
            vec![-0.08, 0.05, 1e-4, -5e-5, -0.01],
        )
        .unwrap(),
    )
}

/// Writes the files of a simulated van test into `dir` (shared with `projlabel`): the
/// simulator's dataset (images rendered as PNG when `render`), `control.toml` (the cage in
/// the mapping frame) and `camera_initial.json` (an approximate initial camera: focal length
/// 1 % off, principal point at the image centre, no distortion). Returns the cage in the
/// mapping frame.
pub(crate) fn write_van_test_files(s: &Scenario<AnyLens>, dir: &Path, render: bool) -> Cage {
    write_dataset(
        s,
        dir,
        &WriteOptions {
            render,
            force: false,
            format: ImageFormat::Png,
            extra_files: Vec::new(),
        },
        |_, _| {},
    )
    .unwrap();
    let mut cage = s.config.cage.clone();
    for t in &mut cage.targets {
        t.xyz_m = s.world_from_cage(&t.xyz_m);
        t.normal = s.world_from_cage_rotation * t.normal;
    }
    std::fs::write(
        dir.join("control.toml"),
        boresight::cage::cage_to_toml(&cage),
    )
    .unwrap();
    let init = Camera {
        lens: AnyLens::OpenCv(OpenCv::new(2357.0, 2357.0, 1499.5, 999.5, vec![0.0; 5]).unwrap()),
        width_px: 3000,
        height_px: 2000,
    };
    let w = write_camera(&init, CameraFormat::Json, &CamWrite::default()).unwrap();
    std::fs::write(dir.join("camera_initial.json"), w.text).unwrap();
    cage
}

/// The project file of a van test written by [`write_van_test_files`] (shared with
/// `projlabel`): `name`; `measurements`, the camera's line saying where its measurements come
/// from (`observations = "…"` or `images = {…}`); `control`, the labels of the control
/// points; `control_extra`, further lines of `[control]`; `tail`, the `[mount]` section and
/// what follows.
pub(crate) fn van_test_project_toml(
    s: &Scenario<AnyLens>,
    name: &str,
    measurements: &str,
    control: &[String],
    control_extra: &str,
    tail: &str,
) -> String {
    let control: Vec<String> = control.iter().map(|l| format!("\"{l}\"")).collect();
    format!(
        r#"[project]
name = "{name}"
origin = {{ lat_deg = {}, lon_deg = {}, h_m = {} }}
output_dir = "results"
[[camera]]
id = "cam0"
initial = "camera_initial.json"
{measurements}
family = "metashape12"
[pos]
gps_week = {}
[pos.trajectory]
sbet = "pos/sbet.out"
smrmsg = "pos/smrmsg.out"
[pos.exposure]
source = "events"
csv = "pos/events.csv"
[control]
file = "control.toml"
{control_extra}control = [{}]
{tail}"#,
        s.tangent.lat_rad.to_degrees(),
        s.tangent.lon_rad.to_degrees(),
        s.tangent.h_m,
        s.gps_week,
        control.join(", ")
    )
}

/// Writes the simulated project into `dir`; returns the true boresight (rad) and lever arm.
fn simulated_project(dir: &Path, seed: u64) -> ([f64; 3], [f64; 3]) {
    let mut cfg = ScenarioConfig::terrestrial(lens(), 3000, 2000);
    cfg.seed = seed;
    let s = build_scenario(cfg).unwrap();
    let cage = write_van_test_files(&s, dir, false);
    // Observations: true projections of the coded targets + N(0, 0.05 px).
    let truth = dataset_truth(&s, &scenario_prints(&s));
    let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
    let mut normal = move || {
        // Box–Muller from a 64-bit LCG.
        let mut u = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (a, b) = (u(), u());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    };
    let images: Vec<Value> = truth
        .images
        .iter()
        .map(|im| {
            let targets: Vec<Value> = im
                .targets
                .iter()
                .filter(|t| t.kind == "coded" && !t.cut_by_border && !t.occluded && t.radius_px >= 3.0)
                .map(|t| {
                    json!({"id": t.id, "family": "metashape12", "kind": "coded",
                           "x": t.x + 0.05 * normal(), "y": t.y + 0.05 * normal(),
                           "sigma_px": 0.05, "radius_px": t.radius_px, "confidence": 1.0})
                })
                .collect();
            json!({"path": format!("images/{}", im.name), "width": 3000, "height": 2000, "targets": targets})
        })
        .collect();
    std::fs::write(
        dir.join("observations.json"),
        json!({"images": images}).to_string(),
    )
    .unwrap();
    let control: Vec<String> = cage
        .targets
        .iter()
        .filter(|t| t.role != Some(boresight::cage::Role::Check))
        .map(|t| t.label.to_string())
        .collect();
    let project = van_test_project_toml(
        &s,
        "simulated van test",
        r#"observations = "observations.json""#,
        &control,
        "",
        r#"checkpoints = "all-others"
[mount]
preset = "forward-looking"
lever_arm_m = [0.1, -0.05, -0.2]
lever_arm_sigma_m = [0.05, 0.05, 0.05]
free = ["boresight", "lever_arm"]
[adjustment]
pos_correlation_time_s = 60.0
max_iterations = 100
[outputs]
formats = ["opencv", "json"]
report = true
"#,
    );
    std::fs::write(dir.join("project.toml"), project).unwrap();
    let m = &s.config.mount;
    (
        m.boresight_rad,
        [
            m.lever_arm_body_m.x,
            m.lever_arm_body_m.y,
            m.lever_arm_body_m.z,
        ],
    )
}

fn check_result(path: &Path, theta: [f64; 3], lever: [f64; 3], what: &str) {
    let v: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let cal = boresight::calib::SystemCalibration::from_json_str(&v.to_string()).unwrap();
    let sig = cal.sigma().expect("σ");
    let got = [
        cal.angles.theta_x_rad,
        cal.angles.theta_y_rad,
        cal.angles.theta_z_rad,
        cal.lever_arm_body_m.x,
        cal.lever_arm_body_m.y,
        cal.lever_arm_body_m.z,
    ];
    let want = [theta[0], theta[1], theta[2], lever[0], lever[1], lever[2]];
    for k in 0..6 {
        assert!(
            (got[k] - want[k]).abs() < 5.0 * sig[k] && sig[k] > 0.0,
            "{what} component {k}: {} vs truth {} (σ {})",
            got[k],
            want[k],
            sig[k]
        );
    }
}

#[test]
fn calibrate_project_by_both_methods_then_georef() {
    let dir = tempfile::tempdir().unwrap();
    let (theta, lever) = simulated_project(dir.path(), 7);
    let project = dir.path().join("project.toml");
    let out = dir.path().join("res");
    let o = run(&[
        "calibrate",
        project.to_str().unwrap(),
        "--method",
        "both",
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(
        o.status.code() == Some(0) || o.status.code() == Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for m in ["integrated", "two_step"] {
        let d = out.join(m);
        check_result(&d.join("result.json"), theta, lever, m);
        for f in [
            "details.json",
            "mount_arcmin.txt",
            "tables.txt",
            "tables.csv",
            "camera_cam0.yml",
            "camera_cam0.json",
            "report.html",
        ] {
            assert!(d.join(f).exists(), "{m}: {f}");
        }
        let mount = std::fs::read_to_string(d.join("mount_arcmin.txt")).unwrap();
        let tx: f64 = mount
            .lines()
            .find(|l| l.starts_with("boresight_tx_arcmin"))
            .and_then(|l| l.split('=').nth(1))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap();
        assert!(
            (tx - theta[0].to_degrees() * 60.0).abs() < 0.5,
            "{tx} arcmin"
        );
    }
    // ω-φ-κ exterior orientations: one row per image, centres near the truth (4 m from the cage).
    let eo = std::fs::read_to_string(out.join("integrated/eo.csv")).unwrap();
    assert_eq!(
        eo.lines().next().unwrap(),
        "image,x_m,y_m,z_m,omega_deg,phi_deg,kappa_deg"
    );
    assert_eq!(eo.lines().count(), 34, "{eo}");
    // Refuses to overwrite.
    let o = run(&[
        "calibrate",
        project.to_str().unwrap(),
        "--out",
        out.join("integrated").to_str().unwrap(),
        "--method",
        "integrated",
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    // Direct georeferencing with the integrated result.
    let g = dir.path().join("georef");
    let o = run(&[
        "georef",
        project.to_str().unwrap(),
        "--calibration",
        out.join("integrated/result.json").to_str().unwrap(),
        "--out",
        g.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let tables: Value = serde_json::from_slice(&o.stdout).unwrap();
    let t = tables.as_array().unwrap();
    let overall = t
        .iter()
        .find(|t| t["key"] == "check_overall")
        .expect("overall table");
    let text = overall.to_string();
    assert!(text.contains("rms"), "{text}");
    // The van test at ~4 m with 2 cm POS: checkpoint RMS of a few cm.
    for ax in 0..3 {
        let rms = overall["stats"]["axes"][ax]["rms"]
            .as_f64()
            .unwrap_or(f64::NAN);
        assert!(rms < 0.08, "{ax}: {rms} ({text})");
    }
    assert!(g.join("tables.md").exists());
}
