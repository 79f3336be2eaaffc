//! Tests of `boresight::project`: the template loads once its files exist, paths resolve
//! against the project file's folder, each kind of bad value gives an error naming its field
//! and line, unknown keys are rejected by name, the mount presets match their geometric
//! definition, `boresight init` refuses to overwrite, and fuzzing never panics.

use boresight::camera::io::{write_camera, CameraFormat, WriteOptions};
use boresight::camera::{AnyLens, Camera, OpenCv};
use boresight::project::{
    glob_match, mount_preset, template, write_template, ImageSource, LabelSet, Method, Project,
    ProjectError, TrajectorySource, MOUNT_PRESETS,
};
use nalgebra::Vector3;
use proptest::prelude::*;
use std::path::{Path, PathBuf};

/// Writes every input file the template names into `dir` (the camera is a real OpenCV YAML
/// file; the others are only checked for existence by `Project::load`).
fn populate(dir: &Path) {
    let lens = OpenCv::new(1000.0, 1001.0, 639.5, 479.5, vec![0.0; 5]).unwrap();
    let cam = Camera {
        lens: AnyLens::OpenCv(lens),
        width_px: 1280,
        height_px: 960,
    };
    let text = write_camera(&cam, CameraFormat::OpenCvYaml, &WriteOptions::default())
        .unwrap()
        .text;
    std::fs::write(dir.join("camera.yml"), text).unwrap();
    std::fs::create_dir_all(dir.join("images")).unwrap();
    for name in ["img_0002.jpg", "img_0001.jpg", "notes.txt", "img_0003.png"] {
        std::fs::write(dir.join("images").join(name), b"x").unwrap();
    }
    for name in ["sbet.out", "smrmsg.out", "events.csv", "cage.toml"] {
        std::fs::write(dir.join(name), b"x").unwrap();
    }
}

fn populated_dir() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    populate(dir.path());
    dir
}

/// Parses `text` as `dir/project.toml`.
fn parse_in(dir: &Path, text: &str) -> Result<Project, ProjectError> {
    Project::parse(text, &dir.join("project.toml"))
}

/// 1-based line of the first line containing `needle`.
fn line_of(text: &str, needle: &str) -> Option<usize> {
    text.lines().position(|l| l.contains(needle)).map(|i| i + 1)
}

/// Replaces exactly one occurrence (fails the test if `from` is absent).
fn replace_once(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "template lacks {from:?}");
    text.replacen(from, to, 1)
}

#[test]
fn template_loads_when_its_files_exist() {
    let dir = populated_dir();
    let path = dir.path().join("project.toml");
    write_template(&path, false).unwrap();
    let p = Project::load(&path).unwrap();
    assert_eq!(p.name, "boresight calibration");
    assert!((p.origin.lat_rad - 47f64.to_radians()).abs() < 1e-15);
    assert!((p.origin.lon_rad - 8f64.to_radians()).abs() < 1e-15);
    assert_eq!(p.origin.h_m, 500.0);
    assert_eq!(p.output_dir, dir.path().join("out"));
    assert_eq!(p.cameras.len(), 1);
    let c = &p.cameras[0];
    assert_eq!(c.id, "nadir");
    assert_eq!(c.initial_path, dir.path().join("camera.yml"));
    assert_eq!(c.initial.width_px, 1280);
    assert_eq!(c.fixed, vec!["k3".to_string()]);
    // Only *.jpg, sorted by name.
    assert_eq!(
        c.source,
        ImageSource::Images(vec![
            dir.path().join("images/img_0001.jpg"),
            dir.path().join("images/img_0002.jpg")
        ])
    );
    let pos = p.pos.as_ref().unwrap();
    assert_eq!(pos.gps_week, Some(2400));
    assert_eq!(
        pos.trajectory,
        TrajectorySource::Sbet {
            sbet: dir.path().join("sbet.out"),
            smrmsg: Some(dir.path().join("smrmsg.out")),
        }
    );
    let ctl = p.control.as_ref().unwrap();
    assert_eq!(ctl.control, LabelSet::Ranges(vec![1..=20]));
    assert_eq!(ctl.checkpoints, LabelSet::AllOthers);
    assert!(ctl.control.contains(20) && !ctl.control.contains(21));
    // Degrees in the file, radians inside.
    let one_deg = 1f64.to_radians();
    assert!((p.mount.boresight_sigma_rad - Vector3::repeat(one_deg)).norm() < 1e-15);
    assert_eq!(p.mount.free.boresight, [true; 3]);
    assert_eq!(p.mount.free.lever_arm, [false; 3]);
    assert_eq!(
        p.mount.c_from_cam,
        mount_preset("nadir-top-forward").unwrap()
    );
    assert_eq!(p.adjustment.method, Method::Integrated);
    assert_eq!(p.adjustment.max_iterations, 50);
    assert_eq!(
        p.outputs.formats,
        vec![
            CameraFormat::OpenCvYaml,
            CameraFormat::Mrcal,
            CameraFormat::Metashape,
            CameraFormat::Colmap
        ]
    );
    assert!(p.outputs.report);
}

#[test]
fn template_as_written_names_the_missing_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("project.toml");
    write_template(&path, false).unwrap();
    let err = Project::load(&path).unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(&err, ProjectError::FileNotFound { file, .. } if *file == dir.path().join("camera.yml")),
        "{msg}"
    );
    assert!(msg.contains("[[camera]] #1 initial"), "{msg}");
    assert!(msg.contains("file not found"), "{msg}");
    assert_eq!(err.line(), line_of(template(), "initial = "), "{msg}");
    assert!(
        msg.contains(&format!("project.toml:{}:", err.line().unwrap())),
        "{msg}"
    );
}

#[test]
fn paths_resolve_against_the_project_folder_not_the_cwd() {
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("flight").join("day1");
    std::fs::create_dir_all(&sub).unwrap();
    populate(&sub);
    let text = r#"
[project]
name = "p"
origin = { lat_deg = -33.5, lon_deg = 151.25, h_m = 10 }

[[camera]]
id = "a"
initial = "camera.yml"
images = { list = ["images/img_0002.jpg", "images/img_0001.jpg"] }
family = "aicon12"
fix = ["principal_point", "tangential"]

[[camera]]
id = "b"
initial = "./camera.yml"
observations = "events.csv"
family = "metashape16"
fix = ["all"]

[mount]
matrix = [[0, 0, 1], [1, 0, 0], [0, 1, 0]]
free = []
"#;
    let path = sub.join("p.toml");
    std::fs::write(&path, text).unwrap();
    // The current directory (the crate root) holds no camera.yml: resolving against it fails.
    assert!(!Path::new("camera.yml").exists());
    let p = Project::load(&path).unwrap();
    assert_eq!(p.base_dir, sub);
    assert_eq!(p.output_dir, sub.join("out"));
    assert_eq!(p.cameras[0].initial_path, sub.join("camera.yml"));
    assert_eq!(
        p.cameras[0].source,
        ImageSource::Images(vec![
            sub.join("images/img_0002.jpg"),
            sub.join("images/img_0001.jpg")
        ])
    );
    assert_eq!(p.cameras[0].fixed, ["cx", "cy", "p1", "p2"]);
    assert_eq!(
        p.cameras[1].fixed,
        ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"]
    );
    assert_eq!(
        p.cameras[1].source,
        ImageSource::Observations(sub.join("events.csv"))
    );
    assert!(p.pos.is_none() && p.control.is_none());
    assert_eq!(p.mount.c_from_cam, mount_preset("forward-looking").unwrap());
    // Defaults.
    assert_eq!(p.outputs.formats, vec![CameraFormat::OpenCvYaml]);
    assert_eq!(p.mount.lever_arm_sigma_m, Vector3::repeat(0.1));
}

/// A mutation of the template and what the error must say.
struct Case {
    from: &'static str,
    to: &'static str,
    field: &'static str,
    message: &'static str,
    /// Text on the line the error must point at ("": the last line of `to`).
    at: &'static str,
}

const CASES: &[Case] = &[
    Case {
        from: "boresight_deg = [0.0, 0.0, 0.0]",
        to: "boresight_deg = [0.0, 0.0]",
        field: "[mount] boresight_deg",
        message: "expected 3 numbers, got 2",
        at: "",
    },
    Case {
        from: "boresight_deg = [0.0, 0.0, 0.0]",
        to: "boresight_deg = \"zero\"",
        field: "[mount] boresight_deg",
        message: "invalid type",
        at: "",
    },
    Case {
        from: "boresight_sigma_deg = [1.0, 1.0, 1.0]",
        to: "boresight_sigma_deg = [1.0, 0.0, 1.0]",
        field: "[mount] boresight_sigma_deg",
        message: "σ must be > 0",
        at: "",
    },
    Case {
        from: "lever_arm_sigma_m = [0.1, 0.1, 0.1]",
        to: "lever_arm_sigma_m = [0.1, 0.1, -0.1]",
        field: "[mount] lever_arm_sigma_m",
        message: "σ must be > 0",
        at: "",
    },
    Case {
        from: "lever_arm_m = [0.0, 0.0, 0.0]",
        to: "lever_arm_m = [0.0, nan, 0.0]",
        field: "[mount] lever_arm_m",
        message: "finite",
        at: "",
    },
    Case {
        from: "preset = \"nadir-top-forward\"",
        to: "matrix = [[1, 0, 0], [0, 1, 0], [0, 0, 1.00001]]",
        field: "[mount] matrix",
        message: "not a rotation to 1e-6",
        at: "",
    },
    Case {
        from: "preset = \"nadir-top-forward\"",
        to: "matrix = [[1, 0, 0], [0, -1, 0], [0, 0, 1]]",
        field: "[mount] matrix",
        message: "det M",
        at: "",
    },
    Case {
        from: "preset = \"nadir-top-forward\"",
        to: "matrix = [[1, 0, 0], [0, 1, 0]]",
        field: "[mount] matrix",
        message: "expected 3 rows of 3 numbers",
        at: "",
    },
    Case {
        from: "preset = \"nadir-top-forward\"",
        to: "preset = \"sideways\"",
        field: "[mount] preset",
        message: "unknown mount preset",
        at: "",
    },
    Case {
        from: "free = [\"boresight\"]",
        to: "free = [\"boresight_w\"]",
        field: "[mount] free",
        message: "unknown parameter",
        at: "",
    },
    Case {
        from: "family = \"metashape12\"",
        to: "family = \"metashape13\"",
        field: "[[camera]] #1 family",
        message: "metashape13",
        at: "",
    },
    Case {
        from: "fix = [\"k3\"]",
        to: "fix = [\"k9\"]",
        field: "[[camera]] #1 fix",
        message: "not a parameter of the opencv5 model",
        at: "",
    },
    Case {
        from: "format = \"opencv-yaml\"",
        to: "format = \"png\"",
        field: "[[camera]] #1 format",
        message: "unknown camera format",
        at: "",
    },
    Case {
        from: "glob = \"*.jpg\"",
        to: "glob = \"*.tif\"",
        field: "[[camera]] #1 images.glob",
        message: "matches",
        at: "",
    },
    Case {
        from: "origin = { lat_deg = 47.0,",
        to: "origin = { lat_deg = 95.0,",
        field: "[project] origin.lat_deg",
        message: "expected −90 … 90",
        at: "",
    },
    Case {
        from: "name = \"boresight calibration\"",
        to: "name = \" \"",
        field: "[project] name",
        message: "must not be empty",
        at: "",
    },
    Case {
        from: "gps_week = 2400",
        to: "gps_week = -3",
        field: "[pos] gps_week",
        message: "GPS week",
        at: "",
    },
    Case {
        from: "sbet = \"sbet.out\"",
        to: "sbet = \"missing.out\"",
        field: "[pos.trajectory] sbet",
        message: "file not found",
        at: "",
    },
    Case {
        from: "source = \"events\"",
        to: "source = \"gps\"",
        field: "[pos.exposure] source",
        message: "expected one of events, exif",
        at: "",
    },
    Case {
        from: "clock_offset_s = 0.0",
        to: "clock_offset_s = 0.0\nleap_s = 18",
        field: "[pos.exposure] leap_s",
        message: "for source \"exif\"",
        at: "",
    },
    Case {
        from: "coordinates = \"local\"",
        to: "coordinates = \"utm\"",
        field: "[control] coordinates",
        message: "expected one of local, geodetic, ecef",
        at: "",
    },
    Case {
        from: "checkpoints = \"all-others\"",
        to: "checkpoints = [30, \"19-25\"]",
        field: "[control] checkpoints",
        message: "label 19 is listed both as control and as checkpoint",
        at: "",
    },
    Case {
        from: "checkpoints = \"all-others\"",
        to: "checkpoints = [\"9-3\"]",
        field: "[control] checkpoints",
        message: "range",
        at: "",
    },
    Case {
        from: "control = [\"1-20\"]",
        to: "control = \"all-others\"",
        field: "[control] checkpoints",
        message: "cannot both be",
        at: "checkpoints = ",
    },
    Case {
        from: "method = \"integrated\"",
        to: "method = \"three-step\"",
        field: "[adjustment] method",
        message: "integrated, two-step",
        at: "",
    },
    Case {
        from: "max_iterations = 50",
        to: "max_iterations = 0",
        field: "[adjustment] max_iterations",
        message: "expected 1 … 10000",
        at: "",
    },
    Case {
        from: "robust_scale = 3.0",
        to: "robust_scale = 0.0",
        field: "[adjustment] robust_scale",
        message: "must be > 0",
        at: "",
    },
    Case {
        from: "formats = [\"opencv\", \"mrcal\", \"metashape\", \"colmap\"]",
        to: "formats = [\"opencv\", \"pdf\"]",
        field: "[outputs] formats",
        message: "unknown format \"pdf\"",
        at: "",
    },
    Case {
        from: "formats = [\"opencv\", \"mrcal\", \"metashape\", \"colmap\"]",
        to: "formats = [\"mrcal\", \"mrcal\"]",
        field: "[outputs] formats",
        message: "listed twice",
        at: "",
    },
    Case {
        from: "report = true",
        to: "report = \"yes\"",
        field: "[outputs] report",
        message: "invalid type",
        at: "",
    },
];

#[test]
fn each_invalid_field_is_named_with_its_line() {
    let dir = populated_dir();
    for case in CASES {
        let text = replace_once(template(), case.from, case.to);
        let err = parse_in(dir.path(), &text)
            .err()
            .unwrap_or_else(|| panic!("{:?} was accepted", case.to));
        let msg = err.to_string();
        assert_eq!(
            err.field().map(ToString::to_string).as_deref(),
            Some(case.field),
            "{msg}"
        );
        assert!(msg.contains(case.field), "{msg}");
        assert!(msg.contains(case.message), "{:?}: {msg}", case.message);
        let first_line = if case.at.is_empty() {
            case.to.lines().last().unwrap_or(case.to)
        } else {
            case.at
        };
        assert_eq!(err.line(), line_of(&text, first_line), "{msg}");
        assert!(msg.starts_with(&format!("{}:", dir.path().join("project.toml").display())));
    }
}

#[test]
fn cross_section_consistency() {
    let dir = populated_dir();
    // two-step without control points.
    let no_control = {
        let t = replace_once(
            template(),
            "method = \"integrated\"",
            "method = \"two-step\"",
        );
        let start = t.find("[control]").unwrap();
        let end = t.find("[mount]").unwrap();
        format!("{}{}", &t[..start], &t[end..])
    };
    let msg = parse_in(dir.path(), &no_control).unwrap_err().to_string();
    assert!(
        msg.contains("[adjustment] method") && msg.contains("needs control points"),
        "{msg}"
    );
    // The same with control is fine.
    let with_control = replace_once(
        template(),
        "method = \"integrated\"",
        "method = \"two-step\"",
    );
    assert_eq!(
        parse_in(dir.path(), &with_control)
            .unwrap()
            .adjustment
            .method,
        Method::TwoStep
    );
    // A free boresight without [pos].
    let no_pos = {
        let start = template().find("[pos]").unwrap();
        let end = template().find("[control]").unwrap();
        format!("{}{}", &template()[..start], &template()[end..])
    };
    let msg = parse_in(dir.path(), &no_pos).unwrap_err().to_string();
    assert!(
        msg.contains("[mount] free") && msg.contains("needs POS data"),
        "{msg}"
    );
    // Two cameras with the same id.
    let start = template().find("\n[[camera]]").unwrap();
    let end = template().find("[pos]").unwrap();
    let cam = &template()[start..end];
    let twice = format!("{}{}{}", &template()[..end], cam, &template()[end..]);
    let err = parse_in(dir.path(), &twice).unwrap_err();
    assert_eq!(err.field().unwrap().to_string(), "[[camera]] #2 id");
    assert!(err.to_string().contains("used twice"));
    // Both images and observations.
    let both = replace_once(template(), "# observations = ", "observations = ");
    let err = parse_in(dir.path(), &both).unwrap_err();
    assert!(err.to_string().contains("not both"), "{err}");
}

#[test]
fn unknown_keys_are_rejected_by_name() {
    let dir = populated_dir();
    for (from, to, key, table) in [
        (
            "[mount]\n",
            "[mount]\ncolour = \"red\"\n",
            "colour",
            "[mount]",
        ),
        (
            "[adjustment]\n",
            "[adjustment]\nmax_iter = 3\n",
            "max_iter",
            "[adjustment]",
        ),
        (
            "[outputs]\n",
            "[extra]\nx = 1\n\n[outputs]\n",
            "extra",
            "[extra]",
        ),
        (
            "h_m = 500.0 }",
            "h_m = 500.0, datum = \"wgs84\" }",
            "datum",
            "[project]",
        ),
        (
            "family = \"metashape12\"",
            "family = \"metashape12\"\nfamilly = \"x\"",
            "familly",
            "[[camera]] #1",
        ),
    ] {
        let text = replace_once(template(), from, to);
        let err = parse_in(dir.path(), &text).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, ProjectError::Parse { .. }), "{msg}");
        assert!(msg.contains(&format!("unknown field `{key}`")), "{msg}");
        assert!(msg.contains(table), "{msg}");
        assert_eq!(err.line(), line_of(&text, key), "{msg}");
    }
}

#[test]
fn mount_presets_match_their_geometric_definition() {
    // Body x forward, y right, z down; camera z is the view direction and −y the image top.
    let fwd = Vector3::x();
    let right = Vector3::y();
    let down = Vector3::z();
    for (name, view, top) in [
        ("nadir-top-forward", down, fwd),
        ("nadir-top-backward", down, -fwd),
        ("nadir-top-right", down, right),
        ("nadir-top-left", down, -right),
        ("forward-looking", fwd, -down),
    ] {
        let m = mount_preset(name).unwrap();
        assert_eq!(m * Vector3::z(), view, "{name}");
        assert_eq!(m * -Vector3::y(), top, "{name}");
        assert!((m.determinant() - 1.0).abs() < 1e-15, "{name}");
    }
    assert_eq!(MOUNT_PRESETS.len(), 5);
    assert!(mount_preset("NADIR-TOP-FORWARD").is_some());
    assert!(mount_preset("nadir").is_none());
}

#[test]
fn glob_patterns() {
    assert!(glob_match("*.jpg", "img_0001.jpg"));
    assert!(!glob_match("*.jpg", "img_0001.jpeg"));
    assert!(glob_match("img_00??.*", "img_0012.tif"));
    assert!(!glob_match("img_00??.*", "img_012.tif"));
    assert!(glob_match("*", ""));
    assert!(glob_match("a*b*c", "aXXbYYc"));
    assert!(!glob_match("a*b*c", "aXXbYY"));
}

fn boresight_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_boresight"))
}

#[test]
fn init_writes_the_template_and_refuses_to_overwrite() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("new.toml");
    let run = |extra: &[&str]| {
        std::process::Command::new(boresight_bin())
            .arg("init")
            .arg(&path)
            .args(extra)
            .output()
            .unwrap()
    };
    let out = run(&[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(std::fs::read_to_string(&path).unwrap(), template());
    std::fs::write(&path, "mine").unwrap();
    let out = run(&[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--force"));
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "mine");
    let out = run(&["--force"]);
    assert!(out.status.success());
    assert_eq!(std::fs::read_to_string(&path).unwrap(), template());
    // Library call: the same refusal.
    assert!(write_template(&path, false).is_err());
    // `init --check` validates: the untouched template names its first missing file.
    let out = run(&["--check"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("[[camera]] #1 initial"), "{err}");
    assert!(err.contains("not found"), "{err}");
}

#[test]
fn every_key_of_the_template_is_commented() {
    // Each `key = value` line (not a comment) is preceded by a comment line or another
    // key of the same comment block.
    let lines: Vec<&str> = template().lines().collect();
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim();
        if t.is_empty() || t.starts_with('#') || t.starts_with('[') {
            continue;
        }
        let mut j = i;
        while j > 0
            && !lines[j - 1].trim().starts_with('#')
            && !lines[j - 1].trim().is_empty()
            && !lines[j - 1].trim().starts_with('[')
        {
            j -= 1;
        }
        assert!(
            j > 0 && lines[j - 1].trim().starts_with('#'),
            "uncommented: {l}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes);
        let _ = Project::parse(&text, Path::new("/nonexistent/project.toml"));
    }

    #[test]
    fn mutated_templates_never_panic(
        edits in proptest::collection::vec((0usize..6000, 0usize..40, any::<char>(), 0u8..3), 1..6)
    ) {
        let dir = populated_dir();
        let mut text: Vec<char> = template().chars().collect();
        for (pos, len, c, kind) in edits {
            let p = pos % (text.len() + 1);
            match kind {
                0 => { let e = (p + len).min(text.len()); text.drain(p..e); }
                1 => text.insert(p, c),
                _ => if p < text.len() { text[p] = c },
            }
        }
        let text: String = text.into_iter().collect();
        if let Err(e) = parse_in(dir.path(), &text) {
            // Every error names a field or is about the file itself.
            prop_assert!(!e.to_string().is_empty());
        }
    }
}

#[test]
fn csv_trajectory_and_exif_times_load() {
    let dir = populated_dir();
    std::fs::write(dir.path().join("traj.csv"), b"x").unwrap();
    let pos = r#"[pos]
[pos.trajectory]
csv = "traj.csv"
columns = { time = "t", easting = 1, northing = 2, height = 3, roll = 4, pitch = 5, heading = 6, angle_unit = "radians", delimiter = "whitespace", header = false, skip_lines = 2 }

[pos.exposure]
source = "exif"
clock_offset_s = -0.25
utc_offset_s = 3600
leap_s = 17

"#;
    let start = template().find("[pos]").unwrap();
    let end = template().find("[control]").unwrap();
    let text = format!("{}{pos}{}", &template()[..start], &template()[end..]);
    let p = parse_in(dir.path(), &text).unwrap();
    let pos = p.pos.unwrap();
    assert_eq!(pos.gps_week, None);
    let TrajectorySource::Csv {
        path,
        format,
        columns,
    } = pos.trajectory
    else {
        panic!("not csv")
    };
    assert_eq!(path, dir.path().join("traj.csv"));
    assert_eq!(format.delimiter, boresight::pos::Delimiter::Whitespace);
    assert!(!format.header);
    assert_eq!(format.skip_lines, 2);
    assert_eq!(columns.time, boresight::pos::CsvColumn::Name("t".into()));
    assert_eq!(columns.heading, boresight::pos::CsvColumn::Index(6));
    assert_eq!(columns.angle_unit, boresight::pos::AngleUnit::Radians);
    assert!(matches!(
        columns.position,
        boresight::pos::CsvPositionColumns::Projected { .. }
    ));
    let boresight::project::ExposureSource::Exif { clock } = pos.exposure else {
        panic!("not exif")
    };
    assert_eq!(clock.correction_s, -0.25);
    assert_eq!(clock.utc_offset_s, 3600.0);
    assert!(!clock.use_exif_offset);
    assert_eq!(clock.leap_s, Some(17));

    // lat without lon names the missing key.
    let bad = text.replace("easting = 1, northing = 2", "lat = 1");
    let err = parse_in(dir.path(), &bad).unwrap_err();
    assert_eq!(
        err.field().unwrap().to_string(),
        "[pos.trajectory.columns] lon",
        "{err}"
    );
}

#[test]
fn unreadable_camera_file_is_reported_with_the_field() {
    let dir = populated_dir();
    std::fs::write(dir.path().join("camera.yml"), "%YAML:1.0\nnonsense: [").unwrap();
    let err = parse_in(dir.path(), template()).unwrap_err();
    assert!(matches!(err, ProjectError::Camera { .. }), "{err}");
    assert_eq!(err.field().unwrap().to_string(), "[[camera]] #1 initial");
    assert!(std::error::Error::source(&err).is_some());
}

#[test]
fn initial_body_from_cam_follows_the_written_out_convention() {
    // Θ = (0, 0, 90°) with the nadir-top-forward preset: R_c^b = R3(90°) =
    // [[0, 1, 0], [-1, 0, 0], [0, 0, 1]] (passive), M = [[0, -1, 0], [1, 0, 0], [0, 0, 1]];
    // body_from_cam = R3 · M, which multiplies out to the identity.
    let dir = populated_dir();
    let text = replace_once(
        template(),
        "boresight_deg = [0.0, 0.0, 0.0]",
        "boresight_deg = [0.0, 0.0, 90.0]",
    );
    let p = parse_in(dir.path(), &text).unwrap();
    let r3 = nalgebra::Matrix3::new(0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let m = nalgebra::Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    assert!((p.mount.body_from_cam() - r3 * m).abs().max() < 1e-15);
    assert!(
        (p.mount.body_from_cam() - nalgebra::Matrix3::identity())
            .abs()
            .max()
            < 1e-15
    );
    assert!((p.mount.boresight().to_deg()[2] - 90.0).abs() < 1e-12);
}
