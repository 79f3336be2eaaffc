//! Tests: cage / control files (`boresight::cage`): shipped files against their generators,
//! round trips, and the reader's errors.

use boresight::cage::{
    airborne_field, cage_to_toml, parse_cage, planar_field, read_cage, terrestrial_cage, Cage,
    CageError, Role, TargetKind,
};
use std::path::{Path, PathBuf};

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("calib-cages")
        .join(name)
}

/// Compares a shipped file with its generator. `BORESIGHT_REGENERATE=1` rewrites the file.
fn check_shipped(name: &str, cage: &Cage) {
    let path = shipped(name);
    let text = cage_to_toml(cage);
    if std::env::var_os("BORESIGHT_REGENERATE").is_some() {
        boresight::cage::write_cage(cage, &path, true).unwrap();
    }
    let on_disk = std::fs::read_to_string(&path).unwrap();
    assert_eq!(
        on_disk, text,
        "{name} differs from its generator (rerun with BORESIGHT_REGENERATE=1)"
    );
    let back = read_cage(&path).unwrap();
    assert_eq!(
        &back, cage,
        "{name} does not read back to the generated cage"
    );
}

#[test]
fn shipped_terrestrial_cage_matches_generator() {
    let c = terrestrial_cage();
    check_shipped("terrestrial-cage.toml", &c);
    assert!(c.targets.len() >= 120, "{} targets", c.targets.len());
    let coded = c
        .targets
        .iter()
        .filter(|t| matches!(t.kind, TargetKind::Coded(_)))
        .count();
    assert!(coded * 3 >= c.targets.len() - 2, "{coded} coded");
    // Extent about 3 m × 1.5 m × 2 m, several depth planes.
    let (mut lo, mut hi) = (c.targets[0].xyz_m, c.targets[0].xyz_m);
    for t in &c.targets {
        lo = lo.inf(&t.xyz_m);
        hi = hi.sup(&t.xyz_m);
    }
    let ext = hi - lo;
    assert!(
        (2.7..3.3).contains(&ext.x) && (1.3..1.7).contains(&ext.y) && (1.7..2.2).contains(&ext.z)
    );
    let mut depths: Vec<i64> = c
        .targets
        .iter()
        .map(|t| (t.xyz_m.y * 10.0).round() as i64)
        .collect();
    depths.sort_unstable();
    depths.dedup();
    assert!(depths.len() >= 4, "depth planes {depths:?}");
    assert!(c
        .targets
        .iter()
        .all(|t| t.sigma_m == nalgebra::Vector3::repeat(0.0002)));
    assert!(c.scale_bars.len() >= 3);
    for b in &c.scale_bars {
        let d = (c.target(b.from).unwrap().xyz_m - c.target(b.to).unwrap().xyz_m).norm();
        assert!((d - b.distance_m).abs() < 1e-6);
    }
}

#[test]
fn shipped_planar_field_matches_generator() {
    let c = planar_field();
    check_shipped("planar-field.toml", &c);
    assert!(c.targets.iter().all(|t| t.xyz_m.y == 0.0));
}

#[test]
fn shipped_airborne_field_matches_generator() {
    let c = airborne_field();
    check_shipped("airborne-field.toml", &c);
    assert_eq!(c.targets.len(), 60);
    let control = c
        .targets
        .iter()
        .filter(|t| t.role == Some(Role::Control))
        .count();
    let check = c
        .targets
        .iter()
        .filter(|t| t.role == Some(Role::Check))
        .count();
    assert_eq!((control, check), (30, 30));
    let e: Vec<f64> = c.targets.iter().map(|t| t.xyz_m.x).collect();
    let n: Vec<f64> = c.targets.iter().map(|t| t.xyz_m.y).collect();
    let span = |v: &[f64]| {
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!(
        (1300.0..1700.0).contains(&span(&e)),
        "east span {}",
        span(&e)
    );
    assert!(
        (850.0..1150.0).contains(&span(&n)),
        "north span {}",
        span(&n)
    );
    assert!(c
        .targets
        .iter()
        .all(|t| t.sigma_m.x == 0.01 && t.sigma_m.z == 0.02));
}

const GOOD: &str = r#"format = "boresight-cage"
version = 1
name = "t"
frame = "local"
dot_radius_m = 0.005

[[target]]
label = 1
family = "metashape12"
xyz_m = [0.0, 0.0, 0.0]
sigma_m = [0.001, 0.001, 0.001]
normal = [0.0, -2.0, 0.0]
role = "check"

[[target]]
label = 1001
family = "uncoded"
xyz_m = [1.0, 0.0, 0.0]
sigma_m = [0.001, 0.001, 0.001]
normal = [0.0, -1.0, 0.0]
dot_radius_m = 0.01

[[scale_bar]]
from = 1
to = 1001
distance_m = 1.0
sigma_m = 0.0001
"#;

fn invalid(text: &str) -> (usize, String, String) {
    match parse_cage(text, Path::new("cage.toml")) {
        Err(CageError::Invalid {
            path,
            line,
            field,
            message,
            ..
        }) => {
            assert_eq!(path, Path::new("cage.toml"));
            (line, field, message)
        }
        other => panic!("expected Invalid, got {other:?}"),
    }
}

#[test]
fn reader_accepts_and_normalises() {
    let c = parse_cage(GOOD, Path::new("x")).unwrap();
    assert_eq!(c.targets.len(), 2);
    assert_eq!(c.targets[0].normal, nalgebra::Vector3::new(0.0, -1.0, 0.0));
    assert_eq!(c.targets[1].dot_radius_m, 0.01);
    assert_eq!(c.targets[0].dot_radius_m, 0.005);
    assert_eq!(c.targets[0].role, Some(Role::Check));
    // The writer round-trips.
    assert_eq!(parse_cage(&cage_to_toml(&c), Path::new("y")).unwrap(), c);
}

#[test]
fn reader_rejects_duplicate_label() {
    let t = GOOD.replace("label = 1001", "label = 1");
    let (line, field, msg) = invalid(&t);
    assert_eq!((line, field.as_str()), (16, "target[1].label"));
    assert!(msg.contains("duplicate") && msg.contains("line 8"), "{msg}");
}

#[test]
fn reader_rejects_unknown_family() {
    let t = GOOD.replace("\"metashape12\"", "\"metashape13\"");
    let (line, field, _) = invalid(&t);
    assert_eq!((line, field.as_str()), (9, "target[0].family"));
}

#[test]
fn reader_rejects_code_not_in_family() {
    let t = GOOD
        .replace("label = 1\n", "label = 162\n")
        .replace("from = 1\n", "from = 162\n");
    let (line, field, msg) = invalid(&t);
    assert_eq!((line, field.as_str()), (8, "target[0].label"));
    assert!(msg.contains("161"), "{msg}");
}

#[test]
fn reader_rejects_bad_sigma() {
    for bad in [
        "[0.001, 0.0, 0.001]",
        "[0.001, -1.0, 0.001]",
        "[0.001, nan, 0.001]",
    ] {
        let t = GOOD.replacen(
            "sigma_m = [0.001, 0.001, 0.001]",
            &format!("sigma_m = {bad}"),
            1,
        );
        let (line, field, _) = invalid(&t);
        assert_eq!((line, field.as_str()), (11, "target[0].sigma_m"), "{bad}");
    }
    let t = GOOD.replace("sigma_m = 0.0001", "sigma_m = 0.0");
    let (line, field, _) = invalid(&t);
    assert_eq!((line, field.as_str()), (27, "scale_bar[0].sigma_m"));
}

#[test]
fn reader_rejects_scale_bar_to_unknown_label() {
    let t = GOOD.replace("to = 1001", "to = 77");
    let (line, field, msg) = invalid(&t);
    assert_eq!((line, field.as_str()), (25, "scale_bar[0].to"));
    assert!(msg.contains("77"));
}

#[test]
fn reader_rejects_zero_normal_and_bad_role() {
    let (line, field, _) = invalid(&GOOD.replace("[0.0, -2.0, 0.0]", "[0.0, 0.0, 0.0]"));
    assert_eq!((line, field.as_str()), (12, "target[0].normal"));
    let (line, field, _) = invalid(&GOOD.replace("\"check\"", "\"both\""));
    assert_eq!((line, field.as_str()), (13, "target[0].role"));
}

#[test]
fn reader_reports_syntax_and_unknown_keys_with_line() {
    let t = GOOD.replace("role = \"check\"", "colour = \"red\"");
    match parse_cage(&t, Path::new("c.toml")) {
        Err(CageError::Parse { line, message, .. }) => {
            assert_eq!(line, 13, "{message}");
            assert!(message.contains("colour"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    match parse_cage("format = \n", Path::new("c.toml")) {
        Err(CageError::Parse { line, .. }) => assert_eq!(line, 1),
        other => panic!("{other:?}"),
    }
    // The error message names the file.
    let e = parse_cage(
        &GOOD.replace("to = 1001", "to = 77"),
        Path::new("dir/c.toml"),
    )
    .unwrap_err();
    assert!(e.to_string().starts_with("dir/c.toml:25:"), "{e}");
}

#[test]
fn enu_frame_needs_origin() {
    let t = GOOD.replace("frame = \"local\"", "frame = \"enu\"");
    let (line, field, _) = invalid(&t);
    assert_eq!((line, field.as_str()), (4, "origin"));
}
