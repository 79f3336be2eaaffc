//! Tests: projected control and trajectories (transverse Mercator / UTM in pure Rust, any CRS
//! through PROJ with the `proj` feature), orthometric heights (constant undulation, PROJ
//! geoid grids) and per-camera mounts in the project file.
//!
//! References: Karney's TMcoords test set (tests/data/tmcoords, exact to 0.1 pm), PROJ's
//! own UTM (feature `proj`), a GTX grid with a known undulation field written here, and the
//! simulator's truth for a two-camera rig whose control and trajectory are written in UTM.

use boresight::camera::io::{write_camera, CameraFormat, WriteOptions as CamWrite};
use boresight::camera::{AnyLens, Camera, OpenCv};
use boresight::geom::projection::{
    CoordinateConverter, Ellipsoid, HeightReference, ProjectedCrs, TransverseMercator,
};
use boresight::geom::{rot_z, Geodetic, LocalTangentFrame};
use boresight::project::{ControlCoordinates, Project, ProjectError};
use boresight::sim::dataset::{dataset_truth, pos_records};
use boresight::sim::hazards::scenario_prints;
use boresight::sim::{build_scenario, ScenarioConfig};
use nalgebra::{Matrix3, Vector3};
use serde_json::{json, Value};
use std::path::Path;

fn data(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// The TM of the TMcoords set: WGS84, central meridian 0, k0 0.9996, no false origin.
fn tmcoords_tm() -> TransverseMercator {
    TransverseMercator {
        central_meridian_rad: 0.0,
        scale: 0.9996,
        false_easting_m: 0.0,
        false_northing_m: 0.0,
        ellipsoid: Ellipsoid::WGS84,
    }
}

#[test]
fn tm_matches_karney_tmcoords() {
    let text = std::fs::read_to_string(data("tmcoords/tmcoords_excerpt.txt")).unwrap();
    let tm = tmcoords_tm();
    let mut n = 0;
    let (mut worst_xy, mut worst_inv, mut worst_g, mut worst_k) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|x| x.parse().unwrap())
            .collect();
        let (lat, lon, e, nn, gamma_deg, k) = (v[0], v[1], v[2], v[3], v[4], v[5]);
        let g = Geodetic::from_deg(lat, lon, 0.0);
        let p = tm.forward_full(&g);
        worst_xy = worst_xy.max((p.easting_m - e).abs().max((p.northing_m - nn).abs()));
        worst_g = worst_g.max((p.convergence_rad.to_degrees() - gamma_deg).abs());
        worst_k = worst_k.max((p.scale - k).abs());
        let back = tm.inverse(e, nn, 0.0);
        // Back to metres on the ground: 1e-9° ≈ 0.1 mm.
        let d_lat = (back.lat_rad - g.lat_rad).abs() * 6.4e6;
        let d_lon = (back.lon_rad - g.lon_rad).abs() * 6.4e6 * g.lat_rad.cos();
        worst_inv = worst_inv.max(d_lat.max(d_lon));
        n += 1;
    }
    assert_eq!(n, 35);
    // Karney: the 6th-order series is good to 5 nm within 3900 km of the central meridian.
    assert!(worst_xy < 1e-6, "forward error {worst_xy} m");
    assert!(worst_inv < 1e-6, "inverse error {worst_inv} m");
    assert!(worst_g < 1e-9, "convergence error {worst_g}°");
    assert!(worst_k < 1e-12, "scale error {worst_k}");
}

#[test]
fn utm_zones_parse_and_bad_ones_are_refused() {
    let z = TransverseMercator::utm_from_str("33N").unwrap();
    assert!((z.central_meridian_rad.to_degrees() - 15.0).abs() < 1e-12);
    assert_eq!(z.false_northing_m, 0.0);
    assert_eq!(z.scale, 0.9996);
    let s = TransverseMercator::utm_from_str("utm 56s").unwrap();
    assert!((s.central_meridian_rad.to_degrees() - 153.0).abs() < 1e-12);
    assert_eq!(s.false_northing_m, 10_000_000.0);
    for bad in ["61N", "0N", "33", "33X", "N33", "", "33NN"] {
        let e = TransverseMercator::utm_from_str(bad);
        assert!(e.is_err(), "{bad:?} accepted");
    }
    assert!(matches!(
        ProjectedCrs::from_crs_str("EPSG:32633"),
        ProjectedCrs::TransverseMercator(t) if t == z
    ));
    assert!(matches!(
        ProjectedCrs::from_crs_str("EPSG:32756"),
        ProjectedCrs::TransverseMercator(t) if t == s
    ));
    assert!(matches!(
        ProjectedCrs::from_crs_str("EPSG:25833"),
        ProjectedCrs::Proj(c) if c == "EPSG:25833"
    ));
}

#[test]
fn tm_round_trip_is_exact_across_the_zone_and_on_grs80() {
    for el in [Ellipsoid::WGS84, Ellipsoid::GRS80] {
        let mut tm = TransverseMercator::utm(32, true).unwrap();
        tm.ellipsoid = el;
        for lat in [-79.5, -45.0, -10.0, 0.0, 0.001, 23.4, 47.3, 66.0, 83.9] {
            for dlon in [-6.0, -3.0, -0.5, 0.0, 0.7, 3.0, 6.0] {
                let g = Geodetic::from_deg(lat, 9.0 + dlon, 1.0);
                let (e, n) = tm.forward(&g);
                let back = tm.inverse(e, n, 1.0);
                let dl = (back.lat_rad - g.lat_rad).abs() * 6.4e6;
                let dm = (back.lon_rad - g.lon_rad).abs() * 6.4e6 * g.lat_rad.cos();
                assert!(dl < 1e-7 && dm < 1e-7, "{lat} {dlon}: {dl} {dm} m");
                // The convergence is the bearing of grid north: check it against a grid step
                // projected back (independent of the series' derivative).
                let g1 = tm.inverse(e, n + 1.0, 0.0);
                let g0 = tm.inverse(e, n, 0.0);
                let bearing = boresight::geom::projection::bearing_of_step_rad(&g0, &g1, &el);
                let gamma = tm.meridian_convergence_rad(&g);
                assert!(
                    (bearing - gamma).abs() < 1e-6,
                    "{lat} {dlon}: {bearing} vs {gamma}"
                );
            }
        }
    }
}

#[test]
fn projected_control_is_converted_exactly_not_as_grid_metres() {
    // A point 3 km from the origin: the exact path reproduces its ENU position to < 1 mm,
    // while grid differences would be off by the scale (~0.9996 → 1.2 m) and the convergence.
    let origin = Geodetic::from_deg(47.3, 12.1, 500.0);
    let frame = LocalTangentFrame::new(origin);
    let tm = TransverseMercator::utm(33, true).unwrap();
    let truth_enu = Vector3::new(2100.0, -2140.0, 35.0);
    let g = frame.geodetic_from_enu(&truth_enu);
    let (e, n) = tm.forward(&g);
    let undulation = 47.25;
    let conv = CoordinateConverter::new(
        Some(&ProjectedCrs::TransverseMercator(tm)),
        &HeightReference::ConstantUndulation {
            undulation_m: undulation,
        },
    )
    .unwrap();
    let x = Vector3::new(e, n, g.h_m - undulation);
    let map = boresight::system::project::control_in_map(
        &frame,
        ControlCoordinates::Projected,
        &conv,
        &x,
    )
    .unwrap();
    assert!((map - truth_enu).norm() < 1e-3, "{map} vs {truth_enu}");
    // The naive grid difference is far off (scale + convergence): the test can fail.
    let (e0, n0) = tm.forward(&origin);
    let naive = Vector3::new(e - e0, n - n0, x.z + undulation - origin.h_m);
    assert!((naive - truth_enu).norm() > 0.5);
}

// ---------------------------------------------------------------------------------------
// Project file: validation of the new keys.

const MINIMAL: &str = r#"[project]
name = "t"
origin = { lat_deg = 47.3, lon_deg = 12.1, h_m = 500.0 }
[[camera]]
id = "a"
initial = "cam.json"
observations = "obs.json"
family = "metashape12"
"#;

fn setup() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let cam = Camera {
        lens: lens(),
        width_px: 3000,
        height_px: 2000,
    };
    let w = write_camera(&cam, CameraFormat::Json, &CamWrite::default()).unwrap();
    std::fs::write(dir.path().join("cam.json"), w.text).unwrap();
    std::fs::write(dir.path().join("obs.json"), r#"{"images": []}"#).unwrap();
    std::fs::write(dir.path().join("control.toml"), "").unwrap();
    std::fs::write(dir.path().join("traj.csv"), "").unwrap();
    std::fs::write(dir.path().join("events.csv"), "").unwrap();
    dir
}

fn parse(dir: &Path, text: &str) -> Result<Project, ProjectError> {
    Project::parse(text, &dir.join("project.toml"))
}

/// Asserts `text` fails with an error naming `field` whose message contains `message`.
fn fails(dir: &Path, text: &str, field: &str, message: &str) {
    let e = parse(dir, text).expect_err(&format!("accepted:\n{text}"));
    let shown = e.to_string();
    assert_eq!(
        e.field().map(ToString::to_string).as_deref(),
        Some(field),
        "{shown}"
    );
    assert!(shown.contains(message), "{shown:?} lacks {message:?}");
    assert!(e.line().is_some(), "no line: {shown}");
}

const MOUNT: &str = "[mount]\npreset = \"forward-looking\"\nfree = []\n";

#[test]
fn projected_control_keys_are_validated_by_name() {
    let dir = setup();
    let d = dir.path();
    let control =
        |keys: &str| format!("{MINIMAL}[control]\nfile = \"control.toml\"\n{keys}\n{MOUNT}");
    // Good: UTM zone, orthometric with a constant N.
    let p = parse(
        d,
        &control(
            "coordinates = \"projected\"\nutm_zone = \"33N\"\nheights = \"orthometric\"\ngeoid_undulation_m = 47.5",
        ),
    )
    .unwrap();
    let c = p.control.unwrap();
    assert_eq!(c.coordinates, ControlCoordinates::Projected);
    assert_eq!(
        c.reference.crs,
        Some(ProjectedCrs::TransverseMercator(
            TransverseMercator::utm(33, true).unwrap()
        ))
    );
    assert_eq!(
        c.reference.heights,
        HeightReference::ConstantUndulation { undulation_m: 47.5 }
    );
    // Geodetic with orthometric heights is fine too; EPSG:326zz is native.
    parse(
        d,
        &control("coordinates = \"geodetic\"\nheights = \"orthometric\"\ngeoid_undulation_m = -30"),
    )
    .unwrap();
    parse(
        d,
        &control("coordinates = \"projected\"\ncrs = \"EPSG:32633\""),
    )
    .unwrap();
    let cases = [
        (
            "coordinates = \"projected\"",
            "[control] utm_zone",
            "need `utm_zone`",
        ),
        (
            "coordinates = \"projected\"\nutm_zone = \"33N\"\ncrs = \"EPSG:32633\"",
            "[control] crs",
            "not both",
        ),
        (
            "coordinates = \"projected\"\nutm_zone = \"33Q\"",
            "[control] utm_zone",
            "N or S",
        ),
        (
            "coordinates = \"projected\"\nutm_zone = \"77N\"",
            "[control] utm_zone",
            "1 … 60",
        ),
        (
            "coordinates = \"local\"\nutm_zone = \"33N\"",
            "[control] utm_zone",
            "only for projected",
        ),
        (
            "coordinates = \"ecef\"\nheights = \"orthometric\"",
            "[control] heights",
            "only for geodetic or projected",
        ),
        (
            "coordinates = \"geodetic\"\nheights = \"orthometric\"",
            "[control] heights",
            "need `geoid_undulation_m`",
        ),
        (
            "coordinates = \"geodetic\"\ngeoid_undulation_m = 40",
            "[control] geoid_undulation_m",
            "heights = \"orthometric\"",
        ),
        (
            "coordinates = \"geodetic\"\nheights = \"orthometric\"\ngeoid_undulation_m = 400",
            "[control] geoid_undulation_m",
            "≤ 150",
        ),
        (
            "coordinates = \"geodetic\"\nheights = \"dynamic\"",
            "[control] heights",
            "unknown value",
        ),
        (
            "coordinates = \"geodetic\"\nheights = \"orthometric\"\ngeoid_grid = \"none.gtx\"",
            "[control] geoid_grid",
            "file not found",
        ),
        (
            "coordinates = \"projected\"\ncrs = \"\"",
            "[control] crs",
            "empty",
        ),
    ];
    for (keys, field, msg) in cases {
        fails(d, &control(keys), field, msg);
    }
}

#[cfg(not(feature = "proj"))]
#[test]
fn a_proj_crs_without_the_feature_says_how_to_get_it() {
    let dir = setup();
    let d = dir.path();
    let text = format!(
        "{MINIMAL}[control]\nfile = \"control.toml\"\ncoordinates = \"projected\"\ncrs = \"EPSG:25833\"\n{MOUNT}"
    );
    fails(d, &text, "[control] crs", "--features proj");
    fails(d, &text, "[control] crs", "EPSG:25833");
    std::fs::write(d.join("g.gtx"), b"x").unwrap();
    let text = format!(
        "{MINIMAL}[control]\nfile = \"control.toml\"\ncoordinates = \"geodetic\"\nheights = \"orthometric\"\ngeoid_grid = \"g.gtx\"\n{MOUNT}"
    );
    fails(d, &text, "[control] geoid_grid", "--features proj");
}

#[test]
fn trajectory_projection_keys_are_validated_by_name() {
    let dir = setup();
    let d = dir.path();
    let traj = |cols: &str, keys: &str| {
        format!(
            "{MINIMAL}[pos]\n[pos.trajectory]\ncsv = \"traj.csv\"\n{keys}\ncolumns = {{ time = 0, {cols}, height = 3, roll = 4, pitch = 5, heading = 6 }}\n[pos.exposure]\nsource = \"events\"\ncsv = \"events.csv\"\n{MOUNT}"
        )
    };
    let en = "easting = 1, northing = 2";
    let ll = "lat = 1, lon = 2";
    let p = parse(
        d,
        &traj(en, "utm_zone = \"32N\"\nheading_reference = \"grid\"\nheights = \"orthometric\"\ngeoid_undulation_m = 48.0"),
    )
    .unwrap();
    let pos = p.pos.unwrap();
    assert!(pos.grid_heading);
    assert_eq!(
        pos.reference.crs,
        Some(ProjectedCrs::TransverseMercator(
            TransverseMercator::utm(32, true).unwrap()
        ))
    );
    let p = parse(d, &traj(ll, "")).unwrap().pos.unwrap();
    assert!(!p.grid_heading && p.reference.crs.is_none());
    let cases = [
        (
            ll,
            "utm_zone = \"32N\"",
            "[pos.trajectory] utm_zone",
            "only for projected",
        ),
        (
            ll,
            "heading_reference = \"grid\"",
            "[pos.trajectory] heading_reference",
            "needs projected",
        ),
        (
            en,
            "utm_zone = \"32N\"\nheading_reference = \"magnetic\"",
            "[pos.trajectory] heading_reference",
            "unknown value",
        ),
        (
            "x = 1, y = 2",
            "heights = \"orthometric\"\ngeoid_undulation_m = 3",
            "[pos.trajectory] heights",
            "only for geodetic or projected",
        ),
    ];
    for (cols, keys, field, msg) in cases {
        fails(d, &traj(cols, keys), field, msg);
    }
}

#[test]
fn per_camera_mounts_override_the_project_mount_key_by_key() {
    let dir = setup();
    let d = dir.path();
    let second = "[[camera]]\nid = \"b\"\ninitial = \"cam.json\"\nobservations = \"obs.json\"\nfamily = \"metashape12\"\n";
    let global = "[mount]\npreset = \"forward-looking\"\nboresight_deg = [0.1, 0.2, 0.3]\nlever_arm_m = [0.5, 0.0, -0.1]\nfree = []\n";
    let text = format!(
        "{MINIMAL}{second}[camera.mount]\npreset = \"nadir-top-forward\"\nlever_arm_m = [0.2, 0.3, 0.4]\nboresight_sigma_deg = [2, 2, 2]\n{global}"
    );
    let p = parse(d, &text).unwrap();
    let (a, b) = (&p.cameras[0].mount, &p.cameras[1].mount);
    assert_eq!(a, &p.mount, "camera a inherits [mount] unchanged");
    assert_eq!(
        b.c_from_cam,
        boresight::project::mount_preset("nadir-top-forward").unwrap()
    );
    assert_eq!(b.preset.as_deref(), Some("nadir-top-forward"));
    assert_eq!(b.lever_arm_m, Vector3::new(0.2, 0.3, 0.4));
    assert_eq!(
        b.boresight_rad, p.mount.boresight_rad,
        "inherited bit for bit"
    );
    assert!((b.boresight_sigma_rad.x - 2f64.to_radians()).abs() < 1e-15);
    assert_eq!(b.free, p.mount.free);
    // Errors name the camera entry and the key.
    let bad = |m: &str| format!("{MINIMAL}{second}[camera.mount]\n{m}\n{global}");
    let text = bad("lever_arm_m = [0, 0, 0]\nboresight_deg = [1, 2]");
    fails(
        d,
        &text,
        "[[camera]] #2 mount.boresight_deg",
        "expected 3 numbers",
    );
    // The line is the key's line inside [camera.mount].
    let e = parse(d, &text).unwrap_err();
    let want = text
        .lines()
        .position(|l| l.starts_with("boresight_deg = [1, 2]"))
        .unwrap()
        + 1;
    assert_eq!(e.line(), Some(want), "{e}");
    // An inline mount table points at its line.
    let inline = format!("{MINIMAL}{second}mount = {{ preset = \"sideways\" }}\n{global}");
    let e = parse(d, &inline).unwrap_err();
    let want = inline
        .lines()
        .position(|l| l.starts_with("mount = {"))
        .unwrap()
        + 1;
    assert_eq!(e.line(), Some(want), "{e}");
    assert_eq!(e.field().unwrap().to_string(), "[[camera]] #2 mount.preset");
    fails(
        d,
        &bad("preset = \"sideways\""),
        "[[camera]] #2 mount.preset",
        "unknown mount preset",
    );
    fails(
        d,
        &bad("matrix = [[1, 0, 0], [0, 1, 0], [0, 0, 2]]"),
        "[[camera]] #2 mount.matrix",
        "not a rotation",
    );
    fails(
        d,
        &bad("free = [\"roll\"]"),
        "[[camera]] #2 mount.free",
        "unknown parameter",
    );
    // A free mount on one camera still needs POS.
    let e = parse(d, &bad("free = [\"boresight\"]")).unwrap_err();
    assert!(e.to_string().contains("needs POS data"), "{e}");
    // Unknown keys in a camera mount are refused by name.
    let e = parse(d, &bad("lever_arm = [1, 2, 3]")).unwrap_err();
    assert!(e.to_string().contains("lever_arm"), "{e}");
}

// ---------------------------------------------------------------------------------------
// A two-camera rig on one IMU, control and trajectory written in UTM with orthometric
// heights and a grid heading, through `prepare_project` and the integrated adjustment.

fn lens() -> AnyLens {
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

fn observations<L>(s: &boresight::sim::Scenario<L>, folder: &str, seed: u64) -> Value
where
    L: boresight::camera::LensModel + serde::Serialize,
{
    let truth = dataset_truth(s, &scenario_prints(s));
    let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
    let mut normal = move || {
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
                .filter(|t| {
                    t.kind == "coded" && !t.cut_by_border && !t.occluded && t.radius_px >= 3.0
                })
                .map(|t| {
                    json!({"id": t.id, "family": "metashape12", "kind": "coded",
                           "x": t.x + 0.05 * normal(), "y": t.y + 0.05 * normal(),
                           "sigma_px": 0.05, "radius_px": t.radius_px, "confidence": 1.0})
                })
                .collect();
            json!({"path": format!("{folder}/{}", im.name), "width": 3000, "height": 2000, "targets": targets})
        })
        .collect();
    json!({ "images": images })
}

fn rows(m: &Matrix3<f64>) -> String {
    let r: Vec<String> = (0..3)
        .map(|i| format!("[{:?}, {:?}, {:?}]", m[(i, 0)], m[(i, 1)], m[(i, 2)]))
        .collect();
    format!("[{}]", r.join(", "))
}

#[test]
fn two_camera_rig_with_utm_control_and_grid_heading_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut cfg = ScenarioConfig::terrestrial(lens(), 3000, 2000);
    cfg.seed = 11;
    cfg.noise.enabled = false; // the written POS is the truth: the test checks conversions
    let s_a = build_scenario(cfg).unwrap();
    // Camera b: its own nominal mount (turned 8° to the right about body z), boresight and
    // lever arm; same trajectory and exposures.
    let mut s_b = s_a.clone();
    s_b.config.mount.nominal_mount = rot_z(8f64.to_radians()) * s_a.config.mount.nominal_mount;
    s_b.config.mount.boresight_rad = [
        (-0.3f64).to_radians(),
        0.45f64.to_radians(),
        (-0.7f64).to_radians(),
    ];
    s_b.config.mount.lever_arm_body_m = Vector3::new(0.10, 0.30, -0.25);
    std::fs::write(d.join("obs_a.json"), observations(&s_a, "a", 1).to_string()).unwrap();
    std::fs::write(d.join("obs_b.json"), observations(&s_b, "b", 2).to_string()).unwrap();
    let frame = LocalTangentFrame::new(Geodetic::new(
        s_a.tangent.lat_rad,
        s_a.tangent.lon_rad,
        s_a.tangent.h_m,
    ));
    // UTM zone 18N: the site (79.4° W) is 4.4° from its central meridian (75° W), so the
    // convergence is about −3°: a heading or a control net left in grid terms would show.
    let tm = TransverseMercator::utm(18, true).unwrap();
    let undulation = -35.25;
    // Trajectory: easting, northing, orthometric height, roll, pitch, grid heading.
    let (sbet, _) = pos_records(&s_a);
    let mut csv = String::from("t,e,n,H,roll,pitch,grid_heading\n");
    let mut max_gamma = 0.0f64;
    for r in &sbet {
        let g = Geodetic::new(r.lat_rad, r.lon_rad, r.height_m);
        let p = tm.forward_full(&g);
        max_gamma = max_gamma.max(p.convergence_rad.abs());
        let grid_heading = r.true_heading_rad() - p.convergence_rad;
        csv.push_str(&format!(
            "{},{},{},{},{},{},{}\n",
            r.time_s,
            p.easting_m,
            p.northing_m,
            r.height_m - undulation,
            r.roll_rad.to_degrees(),
            r.pitch_rad.to_degrees(),
            grid_heading.to_degrees()
        ));
    }
    assert!(max_gamma > 2.5f64.to_radians(), "γ {max_gamma}");
    std::fs::write(d.join("traj_utm.csv"), csv).unwrap();
    // Events.
    let mut ev = String::from("image,time_s\n");
    for e in &s_a.exposures {
        ev.push_str(&format!("{},{}\n", e.name, e.time_s));
    }
    std::fs::write(d.join("events.csv"), ev).unwrap();
    // Control in UTM with orthometric heights.
    let mut cage = s_a.config.cage.clone();
    let mut truth_map = std::collections::BTreeMap::new();
    for t in &mut cage.targets {
        let w = s_a.world_from_cage(&t.xyz_m);
        truth_map.insert(u64::from(t.label), w);
        let g = frame.geodetic_from_enu(&w);
        let (e, n) = tm.forward(&g);
        t.xyz_m = Vector3::new(e, n, g.h_m - undulation);
        t.normal = s_a.world_from_cage_rotation * t.normal;
    }
    std::fs::write(
        d.join("control_utm.toml"),
        boresight::cage::cage_to_toml(&cage),
    )
    .unwrap();
    let control: Vec<String> = cage
        .targets
        .iter()
        .filter(|t| t.role != Some(boresight::cage::Role::Check))
        .map(|t| format!("\"{}\"", t.label))
        .collect();
    let mut init = Camera {
        lens: lens(),
        width_px: 3000,
        height_px: 2000,
    };
    if let AnyLens::OpenCv(m) = &mut init.lens {
        m.fx = 2357.0;
        m.fy = 2357.0;
        m.cx = 1499.5;
        m.cy = 999.5;
        m.dist.iter_mut().for_each(|x| *x = 0.0);
    }
    let w = write_camera(&init, CameraFormat::Json, &CamWrite::default()).unwrap();
    std::fs::write(d.join("camera_initial.json"), w.text).unwrap();
    let project = format!(
        r#"[project]
name = "two-camera rig in UTM"
origin = {{ lat_deg = {}, lon_deg = {}, h_m = {} }}
[[camera]]
id = "front"
initial = "camera_initial.json"
observations = "obs_a.json"
family = "metashape12"
[[camera]]
id = "right"
initial = "camera_initial.json"
observations = "obs_b.json"
family = "metashape12"
[camera.mount]
matrix = {}
lever_arm_m = [0.0, 0.2, -0.2]
[pos]
gps_week = {}
[pos.trajectory]
csv = "traj_utm.csv"
utm_zone = "18N"
heading_reference = "grid"
heights = "orthometric"
geoid_undulation_m = {undulation}
columns = {{ time = "t", easting = "e", northing = "n", height = "H", roll = "roll", pitch = "pitch", heading = "grid_heading" }}
[pos.exposure]
source = "events"
csv = "events.csv"
[control]
file = "control_utm.toml"
coordinates = "projected"
utm_zone = "18N"
heights = "orthometric"
geoid_undulation_m = {undulation}
control = [{}]
checkpoints = "all-others"
[mount]
preset = "forward-looking"
lever_arm_m = [0.1, -0.05, -0.2]
lever_arm_sigma_m = [0.05, 0.05, 0.05]
free = ["boresight", "lever_arm"]
[adjustment]
max_iterations = 100
"#,
        s_a.tangent.lat_rad.to_degrees(),
        s_a.tangent.lon_rad.to_degrees(),
        s_a.tangent.h_m,
        rows(&s_b.config.mount.nominal_mount),
        s_a.gps_week,
        control.join(", ")
    );
    let path = d.join("project.toml");
    std::fs::write(&path, &project).unwrap();
    // Without the trajectory's projection the project loads (older files), but preparing it
    // fails naming the key.
    let no_zone = project.replacen(
        "csv = \"traj_utm.csv\"\nutm_zone = \"18N\"",
        "csv = \"traj_utm.csv\"",
        1,
    );
    assert_ne!(no_zone, project);
    let p = Project::parse(&no_zone, &path).unwrap();
    let e = boresight::system::project::prepare_project(&p, &|_, _| {}).unwrap_err();
    assert!(e.to_string().contains("[pos.trajectory] utm_zone"), "{e}");
    let p = Project::load(&path).unwrap();
    let prep = boresight::system::project::prepare_project(&p, &|_, _| {}).unwrap();
    // Control lands on the truth (no scale, no convergence, heights made ellipsoidal).
    let mut worst = 0.0f64;
    for pt in &prep.points {
        worst = worst.max((pt.position_map_m - truth_map[&pt.label]).norm());
    }
    assert!(worst < 1e-3, "control off by {worst} m");
    // The POS at each exposure is the true IMU pose (true heading, ellipsoidal height).
    let by_name: std::collections::BTreeMap<&str, usize> = s_a
        .exposures
        .iter()
        .map(|e| (e.name.as_str(), e.sample))
        .collect();
    let mut worst_pos = 0.0f64;
    let mut worst_att = 0.0f64;
    for im in &prep.images {
        let smp = &s_a.trajectory[by_name[im.name.as_str()]];
        let enu = frame.enu_from_geodetic(&im.pos.geodetic);
        worst_pos = worst_pos.max((enu - smp.p_imu_world_m).norm());
        let m = frame.map_from_body(
            &im.pos.geodetic,
            im.pos.roll_rad,
            im.pos.pitch_rad,
            im.pos.heading_rad,
        );
        let d_rot = m.transpose() * smp.world_from_body;
        let angle = ((d_rot.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
        worst_att = worst_att.max(angle);
    }
    assert!(worst_pos < 2e-3, "trajectory position off by {worst_pos} m");
    assert!(worst_att < 1e-6, "attitude off by {worst_att} rad");
    // Both cameras, each with its own mount, through the integrated adjustment.
    assert_eq!(prep.cameras.len(), 2);
    assert_eq!(prep.cameras[1].mount, s_b.config.mount.nominal_mount);
    let r = boresight::system::integrated(
        &prep.frame,
        &prep.cameras,
        &prep.images,
        &prep.points,
        &prep.options,
    )
    .unwrap();
    for (k, s) in [&s_a, &s_b].iter().enumerate() {
        let cal = &r.calibrations[k];
        let truth = &s.config.mount;
        let got = [
            cal.angles.theta_x_rad,
            cal.angles.theta_y_rad,
            cal.angles.theta_z_rad,
            cal.lever_arm_body_m.x,
            cal.lever_arm_body_m.y,
            cal.lever_arm_body_m.z,
        ];
        let want = [
            truth.boresight_rad[0],
            truth.boresight_rad[1],
            truth.boresight_rad[2],
            truth.lever_arm_body_m.x,
            truth.lever_arm_body_m.y,
            truth.lever_arm_body_m.z,
        ];
        let sig = cal.sigma().expect("σ");
        for c in 0..6 {
            // Exact POS, 0.05 px image noise: within 5σ (σ from the default POS weights) and
            // within 0.01° / 1 cm outright.
            let lim = if c < 3 { 0.01f64.to_radians() } else { 0.01 };
            assert!(
                (got[c] - want[c]).abs() < (5.0 * sig[c]).max(1e-9)
                    && (got[c] - want[c]).abs() < lim,
                "camera {k} component {c}: {} vs truth {} (σ {})",
                got[c],
                want[c],
                sig[c]
            );
        }
        assert!((cal.mount - truth.nominal_mount).abs().max() < 1e-12);
    }
}

// ---------------------------------------------------------------------------------------
// Live PROJ (feature `proj`, Debian's libproj-dev).

#[cfg(feature = "proj")]
mod live {
    use super::*;
    use boresight::geom::proj_crs::{GeoidGrid, ProjCrs};

    /// Ground distance between two geodetic positions, m (small separations).
    fn ground_m(a: &Geodetic, b: &Geodetic) -> f64 {
        let dn = (a.lat_rad - b.lat_rad) * 6.37e6;
        let de = boresight::geom::wrap_pi(a.lon_rad - b.lon_rad) * 6.37e6 * a.lat_rad.cos();
        dn.hypot(de)
    }

    #[test]
    fn proj_utm_agrees_with_our_tm_below_a_millimetre() {
        // (PROJ CRS, our TM): WGS84 UTM by EPSG code and by PROJ string, and ETRS89 / UTM
        // (GRS80; PROJ's ETRS89 → WGS84 is the null transformation).
        let mut grs80_33 = TransverseMercator::utm(33, true).unwrap();
        grs80_33.ellipsoid = Ellipsoid::GRS80;
        let cases = [
            ("EPSG:32633", TransverseMercator::utm(33, true).unwrap()),
            ("EPSG:32756", TransverseMercator::utm(56, false).unwrap()),
            (
                "+proj=utm +zone=18 +datum=WGS84 +units=m +no_defs +type=crs",
                TransverseMercator::utm(18, true).unwrap(),
            ),
            ("EPSG:25833", grs80_33),
        ];
        let mut n = 0;
        for (crs, tm) in cases {
            let p = ProjCrs::new(crs).unwrap();
            let cm = tm.central_meridian_rad.to_degrees();
            let south = tm.false_northing_m > 0.0;
            for lat in [2.0, 15.0, 38.5, 52.0, 71.0] {
                let lat = if south { -lat } else { lat };
                for dlon in [-3.5, -1.0, 0.0, 0.4, 2.9] {
                    let g = Geodetic::from_deg(lat, cm + dlon, 0.0);
                    let (e, nn) = tm.forward(&g);
                    let ours = tm.inverse(e, nn, 0.0);
                    let theirs = p.geodetic(e, nn, 0.0).unwrap();
                    let d = ground_m(&ours, &theirs);
                    assert!(d < 1e-3, "{crs} at {lat}, {dlon}: {d} m");
                    let gamma = p.convergence_rad(&g).unwrap();
                    let ours_gamma = tm.meridian_convergence_rad(&g);
                    assert!(
                        (gamma - ours_gamma).abs() < 1e-6,
                        "{crs}: γ {gamma} vs {ours_gamma}"
                    );
                    n += 1;
                }
            }
        }
        assert_eq!(n, 100);
    }

    /// Writes a GTX grid: big-endian header (lower-left lat, lon, Δlat, Δlon as f64; rows,
    /// cols as i32), then f32 values row by row from the south, west to east.
    fn write_gtx(
        path: &Path,
        lat0: f64,
        lon0: f64,
        d: f64,
        rows: i32,
        cols: i32,
        f: impl Fn(f64, f64) -> f64,
    ) {
        let mut b = Vec::new();
        for v in [lat0, lon0, d, d] {
            b.extend_from_slice(&v.to_be_bytes());
        }
        b.extend_from_slice(&rows.to_be_bytes());
        b.extend_from_slice(&cols.to_be_bytes());
        for r in 0..rows {
            for c in 0..cols {
                let v = f(lat0 + f64::from(r) * d, lon0 + f64::from(c) * d) as f32;
                b.extend_from_slice(&v.to_be_bytes());
            }
        }
        std::fs::write(path, b).unwrap();
    }

    /// A known undulation field, linear in latitude and longitude (so PROJ's bilinear
    /// interpolation reproduces it exactly, up to f32 rounding of the nodes).
    fn field(lat: f64, lon: f64) -> f64 {
        40.0 + 2.5 * (lat - 45.0) - 1.75 * (lon - 5.0)
    }

    #[test]
    fn a_gtx_grid_written_here_is_interpolated_by_proj() {
        let dir = tempfile::tempdir().unwrap();
        let grid = dir.path().join("geoid.gtx");
        write_gtx(&grid, 45.0, 5.0, 0.5, 9, 9, field);
        let g = GeoidGrid::open(&grid).unwrap();
        for (lat, lon) in [(45.1, 5.2), (46.77, 7.31), (48.9, 8.95), (47.0, 6.0)] {
            let n = g.undulation_m(&Geodetic::from_deg(lat, lon, 0.0)).unwrap();
            assert!(
                (n - field(lat, lon)).abs() < 1e-4,
                "{lat} {lon}: {n} vs {}",
                field(lat, lon)
            );
        }
        assert!(g.undulation_m(&Geodetic::from_deg(30.0, 5.0, 0.0)).is_err());
        // Through the project file: control with orthometric heights on the grid, the path
        // relative to the project file; h = H + N.
        let d = dir.path();
        let cam = Camera {
            lens: lens(),
            width_px: 3000,
            height_px: 2000,
        };
        let w = write_camera(&cam, CameraFormat::Json, &CamWrite::default()).unwrap();
        std::fs::write(d.join("cam.json"), w.text).unwrap();
        std::fs::write(d.join("obs.json"), r#"{"images": []}"#).unwrap();
        std::fs::write(d.join("control.toml"), "").unwrap();
        let text = format!(
            "{MINIMAL}[control]\nfile = \"control.toml\"\ncoordinates = \"projected\"\ncrs = \"EPSG:25832\"\nheights = \"orthometric\"\ngeoid_grid = \"geoid.gtx\"\n{MOUNT}"
        );
        let p = Project::parse(&text, &d.join("project.toml")).unwrap();
        let c = p.control.unwrap();
        assert_eq!(
            c.reference.crs,
            Some(ProjectedCrs::Proj("EPSG:25832".into()))
        );
        let conv = c.reference.converter().unwrap();
        let mut tm = TransverseMercator::utm(32, true).unwrap();
        tm.ellipsoid = Ellipsoid::GRS80;
        let truth = Geodetic::from_deg(47.3, 8.1, 0.0);
        let (e, n) = tm.forward(&truth);
        let got = conv.geodetic(e, n, 500.0).unwrap();
        assert!(ground_m(&got, &truth) < 1e-3);
        assert!(
            (got.h_m - (500.0 + field(47.3, 8.1))).abs() < 1e-4,
            "{}",
            got.h_m
        );
        // A CRS PROJ does not know is refused by name.
        let bad = text.replace("EPSG:25832", "EPSG:999999");
        let e = Project::parse(&bad, &d.join("project.toml")).unwrap_err();
        assert_eq!(e.field().unwrap().to_string(), "[control] crs", "{e}");
        assert!(e.to_string().contains("PROJ"), "{e}");
    }

    #[test]
    fn debian_proj_data_egm96_grid_is_there_and_plausible() {
        // Debian's proj-data ships egm96_15.gtx; this checks it is installed and that PROJ
        // reads it (plausibility only: Switzerland lies 45–55 m above WGS84 in EGM96, the
        // Gulf of Guinea at (0°, 0°) about 17 m).
        let grid = Path::new("/usr/share/proj/egm96_15.gtx");
        assert!(
            grid.exists(),
            "install proj-data (Debian) for {}",
            grid.display()
        );
        let g = GeoidGrid::open(grid).unwrap();
        let ch = g.undulation_m(&Geodetic::from_deg(46.9, 7.4, 0.0)).unwrap();
        assert!((45.0..55.0).contains(&ch), "Bern: {ch}");
        let gg = g.undulation_m(&Geodetic::from_deg(0.0, 0.0, 0.0)).unwrap();
        assert!((15.0..19.0).contains(&gg), "(0, 0): {gg}");
    }
}
