//! Robustness (issue 8, deliverable 5): property-based fuzzing (proptest; the number of cases
//! is `PROPTEST_CASES`, 64 when unset, as CI sets it) of the readers not fuzzed elsewhere
//! (cage files, detection observations, BAL problems, report.json, calibration JSON, id lists,
//! page sizes, shards; camera files, POS files and project files are fuzzed in
//! `camera_io`, `pos` and `project`), of image decoding (random bytes, truncated and corrupted
//! PNG / JPEG / TIFF) and of the detectors on random buffers of any size through the in-memory
//! API and the C ABI. Every reader must return a value or an error that names its input,
//! never panic. `cargo fuzz` needs a nightly toolchain, which the project's machines do not
//! have: these proptest targets are the fuzzing.
//!
//! Plus: outputs are atomic (`io_util::write_atomic`; a `boresight simulate` killed at random
//! moments leaves only complete files), and inputs are never modified (a detect +
//! calibrate-camera run leaves its input files byte-identical).

use boresight::adjust::bal::BalProblem;
use boresight::cage::parse_cage;
use boresight::capi::{bs_detect_u8, bs_detection, bs_detections_free, BS_ERR_INTERNAL};
use boresight::detect::batch::{load_image_bytes, DetectionOutput, Shard};
use boresight::detect::{
    detect_chessboard, detect_coded_targets, ChessboardOptions, CodeBook, DetectOptions, ImageView,
};
use boresight::io_util::{write_atomic, OutputError};
use boresight::report::data::ReportData;
use boresight::targets::sheet::PageSize;
use boresight::targets::{parse_id_list, Family};
use proptest::prelude::*;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Cases per property: `PROPTEST_CASES`, else 64.
fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(64)
}

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Applies byte edits (replace, delete, insert) to `base`.
fn mutate(base: &[u8], edits: &[(usize, u8, u8)]) -> Vec<u8> {
    let mut b = base.to_vec();
    for &(pos, byte, op) in edits {
        if b.is_empty() {
            b.push(byte);
            continue;
        }
        let p = pos % b.len();
        match op % 3 {
            0 => b[p] = byte,
            1 => {
                b.remove(p);
            }
            _ => b.insert(p, byte),
        }
    }
    b
}

fn edits() -> impl Strategy<Value = Vec<(usize, u8, u8)>> {
    prop::collection::vec((any::<usize>(), any::<u8>(), any::<u8>()), 1..8)
}

/// The first `n` targets of the terrestrial cage file (a valid cage, kept small).
fn cage_sample() -> String {
    let text = std::fs::read_to_string(repo("calib-cages/terrestrial-cage.toml")).expect("cage");
    let mut parts = text.split("[[target]]");
    let mut out = parts.next().expect("header").to_string();
    for p in parts.take(6) {
        out.push_str("[[target]]");
        out.push_str(p);
    }
    out
}

fn observations_sample() -> String {
    r#"{"images": [{"path": "img_0001.png", "width": 600, "height": 400,
  "exif": {"time": "2026-02-01T10:00:00.125", "focal_length_mm": 35.0, "camera": null,
           "make": null, "model": null, "serial": null},
  "targets": [{"id": 17, "family": "metashape12", "kind": "coded", "x": 123.5, "y": 89.25,
               "sigma_px": 0.01, "radius_px": 7.9, "confidence": 0.98},
              {"id": null, "family": null, "kind": "uncoded", "x": 12.0, "y": 8.0,
               "sigma_px": 0.02, "radius_px": 4.0, "confidence": 0.9}]},
  {"path": "img_0002.png", "error": "img_0002.png: empty file"}]}"#
        .to_string()
}

/// A tiny BAL problem: 2 cameras, 2 points, 3 observations.
fn bal_sample() -> String {
    let cam = "0.01\n-0.02\n0.03\n0.1\n0.2\n-3.0\n500\n-1e-7\n1e-13\n";
    format!(
        "2 2 3\n0 0 -10.5 3.25\n1 0 4.0 -2.0\n1 1 0.5 0.75\n{cam}{cam}0.1\n0.2\n1.0\n-0.3\n0.4\n1.2\n"
    )
}

fn check_named<E: std::fmt::Display>(r: Result<impl Sized, E>, name: &str) {
    if let Err(e) = r {
        let m = e.to_string();
        assert!(m.contains(name), "error does not name {name}: {m}");
    }
}

fn readers(bytes: &[u8]) {
    let text = String::from_utf8_lossy(bytes);
    check_named(
        parse_cage(&text, Path::new("fuzz-cage.toml")),
        "fuzz-cage.toml",
    );
    check_named(
        DetectionOutput::from_json(&text, Path::new("fuzz-obs.json")),
        "fuzz-obs.json",
    );
    check_named(
        BalProblem::parse(&text, Path::new("fuzz-bal.txt")),
        "fuzz-bal.txt",
    );
    check_named(
        ReportData::from_json(&text, "fuzz-report.json"),
        "fuzz-report.json",
    );
    let _ = boresight::calib::result::SystemCalibration::from_json_str(&text);
    let _ = parse_id_list(&text);
    let _ = PageSize::parse(&text);
    let _ = Shard::parse(&text);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn readers_survive_random_bytes(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        readers(&bytes);
    }

    #[test]
    fn readers_survive_random_text(s in "[-0-9a-z_ :,.=\\[\\]{}\"\n#]{0,400}") {
        readers(s.as_bytes());
    }

    #[test]
    fn cage_reader_survives_mutations(e in edits()) {
        let bytes = mutate(cage_sample().as_bytes(), &e);
        check_named(
            parse_cage(&String::from_utf8_lossy(&bytes), Path::new("m.toml")),
            "m.toml",
        );
    }

    #[test]
    fn observation_reader_survives_mutations(e in edits()) {
        let bytes = mutate(observations_sample().as_bytes(), &e);
        check_named(
            DetectionOutput::from_json(&String::from_utf8_lossy(&bytes), Path::new("m.json")),
            "m.json",
        );
    }

    #[test]
    fn bal_reader_survives_mutations(e in edits()) {
        let bytes = mutate(bal_sample().as_bytes(), &e);
        check_named(
            BalProblem::parse(&String::from_utf8_lossy(&bytes), Path::new("m.bal")),
            "m.bal",
        );
    }

    #[test]
    fn report_reader_survives_mutations(e in edits()) {
        let base = serde_json::to_string_pretty(&ReportData::default()).expect("json");
        let bytes = mutate(base.as_bytes(), &e);
        check_named(
            ReportData::from_json(&String::from_utf8_lossy(&bytes), "m-report.json"),
            "m-report.json",
        );
    }
}

#[test]
fn samples_are_valid_so_mutations_start_from_real_files() {
    parse_cage(&cage_sample(), Path::new("s.toml")).expect("cage sample");
    let obs = DetectionOutput::from_json(&observations_sample(), Path::new("s.json"))
        .expect("observations sample");
    assert_eq!(obs.images.len(), 2);
    assert_eq!(obs.images[0].targets[0].id, Some(17));
    let bal = BalProblem::parse(&bal_sample(), Path::new("s.bal")).expect("bal sample");
    assert_eq!(bal.observations.len(), 3);
}

// ---- images and detectors ----

/// A small grey test image with a few dark dots and a gradient.
fn sample_gray(w: u32, h: u32) -> image::GrayImage {
    image::GrayImage::from_fn(w, h, |x, y| {
        let d = ((f64::from(x) - 20.0).powi(2) + (f64::from(y) - 15.0).powi(2)).sqrt();
        image::Luma([if d < 6.0 {
            20
        } else {
            (180 + (x + y) % 50) as u8
        }])
    })
}

fn encoded(format: image::ImageFormat) -> Vec<u8> {
    let img = image::DynamicImage::ImageLuma8(sample_gray(48, 32));
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, format).expect("encode");
    out.into_inner()
}

fn detect_all(gray: &boresight::detect::GrayImageF32) {
    let opts = DetectOptions {
        codebook: Some(CodeBook::from_family(Family::Metashape12)),
        ..DetectOptions::default()
    };
    detect_coded_targets(gray, &opts).expect("valid options");
    detect_chessboard(gray, &ChessboardOptions::new(4, 3)).expect("valid pattern");
}

#[test]
fn truncated_images_are_clear_errors() {
    for format in [
        image::ImageFormat::Png,
        image::ImageFormat::Jpeg,
        image::ImageFormat::Tiff,
    ] {
        let bytes = encoded(format);
        let full = load_image_bytes(&bytes, Path::new("full.img")).expect("complete image");
        assert_eq!(full.gray.width(), 48);
        // Cut anywhere (every 8th length, and the last few bytes one by one).
        let cuts = (0..bytes.len())
            .step_by(8)
            .chain(bytes.len() - 4..bytes.len());
        for n in cuts {
            match load_image_bytes(&bytes[..n], Path::new("cut.img")) {
                Ok(img) => {
                    // A cut image may decode only when the cut lost no pixel (a trailer):
                    // never silently filled in.
                    assert!(
                        img.gray == full.gray,
                        "{format:?} cut at {n} of {} decoded to other pixels",
                        bytes.len()
                    );
                    detect_all(&img.gray);
                }
                Err(e) => assert!(e.to_string().contains("cut.img"), "{e}"),
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn corrupted_images_decode_or_fail_cleanly(
        which in 0usize..3,
        e in edits(),
    ) {
        let format = [image::ImageFormat::Png, image::ImageFormat::Jpeg, image::ImageFormat::Tiff][which];
        let bytes = mutate(&encoded(format), &e);
        match load_image_bytes(&bytes, Path::new("bad.img")) {
            Ok(img) => detect_all(&img.gray),
            Err(e) => prop_assert!(e.to_string().contains("bad.img")),
        }
    }

    #[test]
    fn random_bytes_are_not_images(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        match load_image_bytes(&bytes, Path::new("rnd.img")) {
            Ok(img) => detect_all(&img.gray),
            Err(e) => prop_assert!(e.to_string().contains("rnd.img")),
        }
    }

    /// Random buffers of any size (0-size and 1x1 included), with a random stride, through the
    /// in-memory API and through the C ABI: an error for invalid sizes, never a panic.
    #[test]
    fn detectors_survive_random_buffers(
        w in 0usize..70,
        h in 0usize..70,
        pad in 0usize..5,
        seed in any::<u64>(),
        smooth in any::<bool>(),
    ) {
        let stride = w + pad;
        let mut state = seed | 1;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut data: Vec<u8> = (0..stride * h).map(|_| next() as u8).collect();
        if smooth {
            // Blocky structure: runs of equal values make blobs and edges.
            for i in 1..data.len() {
                if next() % 8 != 0 {
                    data[i] = data[i - 1];
                }
            }
        }
        let view = ImageView::U8 { data: &data, width: w, height: h, stride };
        match view.to_gray_f32() {
            Ok(g) => {
                prop_assert!(w > 0 && h > 0);
                detect_all(&g);
            }
            Err(e) => {
                prop_assert!(w == 0 || h == 0);
                prop_assert!(e.to_string().contains("image buffer"));
            }
        }
        let mut dets: *mut bs_detection = std::ptr::null_mut();
        let mut n = 0usize;
        let dummy = [0u8];
        let ptr = if data.is_empty() { dummy.as_ptr() } else { data.as_ptr() };
        // SAFETY: `data` holds stride * h >= stride * (h - 1) + w bytes; outputs are locals.
        let rc = unsafe { bs_detect_u8(ptr, w, h, stride, std::ptr::null(), &mut dets, &mut n) };
        prop_assert!(rc != BS_ERR_INTERNAL);
        prop_assert_eq!(rc == 0, w > 0 && h > 0);
        // SAFETY: returned by bs_detect_u8 with its count.
        unsafe { bs_detections_free(dets, n) };
    }
}

#[test]
fn degenerate_buffers_through_the_c_abi() {
    use boresight::capi::{BS_ERR_INVALID_ARGUMENT, BS_ERR_NULL_POINTER, BS_OK};
    let one = [200u8];
    let mut dets: *mut bs_detection = std::ptr::null_mut();
    let mut n = 0usize;
    // SAFETY: valid pointers; the sizes are what is tested.
    unsafe {
        assert_eq!(
            bs_detect_u8(one.as_ptr(), 1, 1, 1, std::ptr::null(), &mut dets, &mut n),
            BS_OK
        );
        assert_eq!((dets.is_null(), n), (true, 0));
        assert_eq!(
            bs_detect_u8(one.as_ptr(), 0, 0, 0, std::ptr::null(), &mut dets, &mut n),
            BS_ERR_INVALID_ARGUMENT
        );
        // A size whose byte count overflows usize is refused before anything is read.
        assert_eq!(
            bs_detect_u8(
                one.as_ptr(),
                2,
                usize::MAX,
                usize::MAX / 2,
                std::ptr::null(),
                &mut dets,
                &mut n
            ),
            BS_ERR_INVALID_ARGUMENT
        );
        assert_eq!(
            bs_detect_u8(
                std::ptr::null(),
                1,
                1,
                1,
                std::ptr::null(),
                &mut dets,
                &mut n
            ),
            BS_ERR_NULL_POINTER
        );
        assert_eq!(
            bs_detect_u8(
                one.as_ptr(),
                1,
                1,
                1,
                std::ptr::null(),
                std::ptr::null_mut(),
                &mut n
            ),
            BS_ERR_NULL_POINTER
        );
    }
}

// ---- atomic outputs ----

#[test]
fn write_atomic_replaces_whole_files_and_leaves_no_temporaries() {
    let dir = tempfile::tempdir().expect("tmp");
    let p = dir.path().join("out.json");
    write_atomic(&p, b"first", false).expect("new file");
    // An existing file is refused without force, and left as it was.
    let e = write_atomic(&p, b"second", false).unwrap_err();
    assert!(matches!(e, OutputError::Exists { .. }), "{e}");
    assert!(e.to_string().contains("--force"));
    assert_eq!(std::fs::read(&p).expect("read"), b"first");
    write_atomic(&p, b"second, longer", true).expect("forced");
    assert_eq!(std::fs::read(&p).expect("read"), b"second, longer");
    // A write that cannot happen (the parent is a file) fails and changes nothing.
    let blocked = p.join("child.json");
    let e = write_atomic(&blocked, b"x", true).unwrap_err();
    assert!(e.to_string().contains("child.json"), "{e}");
    assert_eq!(std::fs::read(&p).expect("read"), b"second, longer");
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .expect("dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["out.json".to_string()]);
}

fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(dir).expect("under").to_path_buf());
            }
        }
    }
    out.sort();
    out
}

fn simulate(out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_boresight"));
    c.args([
        "simulate",
        "terrestrial",
        "--images",
        "4",
        "--size",
        "900x600",
        "--seed",
        "11",
        "-q",
        "--out",
    ])
    .arg(out);
    c
}

/// `boresight simulate` killed (SIGKILL) at several moments: every result file present is
/// byte-identical to the one of an uninterrupted run (the simulator is deterministic for a
/// seed), so no half-written result is ever visible under its name. Only hidden temporary
/// files (`.boresight-tmp-*`) may be left behind by a kill.
#[test]
fn a_killed_run_leaves_only_complete_files() {
    let dir = tempfile::tempdir().expect("tmp");
    let full = dir.path().join("full");
    let st = simulate(&full).status().expect("simulate");
    assert!(st.success());
    let reference = files_under(&full);
    assert!(reference.len() > 8, "{reference:?}");
    let mut partial_seen = false;
    for (k, delay_ms) in [30u64, 120, 300, 700, 1500].into_iter().enumerate() {
        let out = dir.path().join(format!("killed{k}"));
        let mut child = simulate(&out).spawn().expect("spawn");
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        let _ = child.kill();
        let _ = child.wait();
        let got = files_under(&out);
        for rel in &got {
            let name = rel.file_name().expect("name").to_string_lossy();
            if name.starts_with(".boresight-tmp-") {
                continue;
            }
            assert!(reference.contains(rel), "unexpected file {}", rel.display());
            assert!(
                std::fs::read(out.join(rel)).expect("read")
                    == std::fs::read(full.join(rel)).expect("read"),
                "{} differs from the complete run's (half-written?)",
                rel.display()
            );
        }
        partial_seen |= got.len() < reference.len();
    }
    // On a fast machine every run may finish before its kill; the check above still holds.
    eprintln!("interrupted before completion at least once: {partial_seen}");
}

// ---- inputs are never modified ----

fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>, std::time::SystemTime)> {
    files_under(dir)
        .into_iter()
        .map(|rel| {
            let p = dir.join(&rel);
            let bytes = std::fs::read(&p).expect("read");
            let mtime = std::fs::metadata(&p)
                .and_then(|m| m.modified())
                .expect("mtime");
            (rel, bytes, mtime)
        })
        .collect()
}

#[test]
fn detect_and_calibrate_never_modify_their_inputs() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let data = d.join("data");
    let st = Command::new(env!("CARGO_BIN_EXE_boresight"))
        .args(["simulate", "terrestrial", "--images", "4", "-q", "--out"])
        .arg(&data)
        .status()
        .expect("simulate");
    assert!(st.success());
    let before = snapshot(&data);
    let images: Vec<PathBuf> = std::fs::read_dir(data.join("images"))
        .expect("images")
        .map(|e| e.expect("entry").path())
        .collect();
    let det = d.join("det.json");
    let st = Command::new(env!("CARGO_BIN_EXE_boresight"))
        .args(["detect", "-q", "--out"])
        .arg(&det)
        .args(&images)
        .status()
        .expect("detect");
    assert!(st.success());
    let det_bytes = std::fs::read(&det).expect("det");
    let out = Command::new(env!("CARGO_BIN_EXE_boresight"))
        .args([
            "calibrate-camera",
            "-q",
            "--model",
            "opencv4",
            "--observations",
        ])
        .arg(&det)
        .arg("--cage")
        .arg(data.join("cage.toml"))
        .arg("--out")
        .arg(d.join("cal"))
        .output()
        .expect("calibrate");
    // Converged or not (exit 0 or 1), the outputs are written; what is checked is the inputs.
    assert!(
        matches!(out.status.code(), Some(0 | 1)),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(d.join("cal/calibration.json").is_file());
    let after = snapshot(&data);
    assert_eq!(before.len(), after.len());
    for (b, a) in before.iter().zip(&after) {
        assert_eq!(b.0, a.0);
        assert!(b.1 == a.1, "{} was modified", b.0.display());
        assert_eq!(b.2, a.2, "{} was touched", b.0.display());
    }
    assert!(
        std::fs::read(&det).expect("det") == det_bytes,
        "observations modified"
    );
}

// ---- the C ABI's camera functions on hostile input ----

fn c_path(p: &Path) -> std::ffi::CString {
    std::ffi::CString::new(p.to_str().expect("utf-8 path")).expect("no NUL")
}

/// A camera loaded through the C ABI from an OpenCV-5 YAML file.
fn c_camera(dir: &Path) -> *mut boresight::capi::bs_camera {
    use boresight::camera::io::{write_camera, CameraFormat, WriteOptions};
    use boresight::camera::{AnyLens, Camera, OpenCv};
    let lens = OpenCv::new(
        800.0,
        801.0,
        319.5,
        239.5,
        vec![-0.2, 0.05, 1e-3, -1e-3, 0.01],
    )
    .expect("lens");
    let cam = Camera {
        lens: AnyLens::OpenCv(lens),
        width_px: 640,
        height_px: 480,
    };
    let p = dir.join("cam.yml");
    let text = write_camera(&cam, CameraFormat::OpenCvYaml, &WriteOptions::default())
        .expect("yaml")
        .text;
    std::fs::write(&p, text).expect("write");
    let mut out = std::ptr::null_mut();
    // SAFETY: NUL-terminated path, writable out-pointer.
    let rc = unsafe { boresight::capi::bs_camera_load(c_path(&p).as_ptr(), -1, &mut out) };
    assert_eq!(rc, boresight::capi::BS_OK);
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    /// Any doubles (NaN, infinities, huge, behind the camera): each point gets a pixel or NaN,
    /// the status is BS_OK or BS_ERR_POINT, never an internal error; round trips hold for the
    /// points that project.
    #[test]
    fn c_camera_functions_survive_any_numbers(
        pts in prop::collection::vec(prop_oneof![any::<f64>(), -3.0..3.0f64], 0..30),
    ) {
        use boresight::capi::{bs_camera_free, bs_camera_project, bs_camera_unproject, BS_ERR_POINT, BS_OK};
        let dir = tempfile::tempdir().expect("tmp");
        let cam = c_camera(dir.path());
        let n = pts.len() / 3;
        let mut px = vec![0.0; 2 * n];
        let mut back = vec![0.0; 2 * n];
        // SAFETY: sizes 3n and 2n as the API requires; the camera is live.
        let (rc, rc2) = unsafe {
            (
                bs_camera_project(cam, pts.as_ptr(), n, px.as_mut_ptr()),
                bs_camera_unproject(cam, px.as_ptr(), n, back.as_mut_ptr()),
            )
        };
        prop_assert!(rc == BS_OK || rc == BS_ERR_POINT, "{rc}");
        prop_assert!(rc2 == BS_OK || rc2 == BS_ERR_POINT, "{rc2}");
        for i in 0..n {
            let (x, y, z) = (pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]);
            let ok = px[2 * i].is_finite() && back[2 * i].is_finite();
            if ok && z > 0.1 && (x / z).hypot(y / z) < 0.5 {
                prop_assert!((back[2 * i] - x / z).abs() < 1e-8, "{x} {y} {z}");
                prop_assert!((back[2 * i + 1] - y / z).abs() < 1e-8, "{x} {y} {z}");
            }
        }
        // SAFETY: from bs_camera_load, freed once.
        unsafe { bs_camera_free(cam) };
    }

    /// Random file contents through bs_camera_load: BS_OK or BS_ERR_FILE naming the file.
    #[test]
    fn c_camera_load_survives_random_files(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        use boresight::capi::{bs_camera_free, bs_camera_load, bs_last_error_message, BS_ERR_FILE, BS_OK};
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("random.yml");
        std::fs::write(&p, &bytes).expect("write");
        let mut cam = std::ptr::null_mut();
        // SAFETY: NUL-terminated path, writable out-pointer; the message is copied at once.
        let (rc, msg) = unsafe {
            let rc = bs_camera_load(c_path(&p).as_ptr(), -1, &mut cam);
            (rc, std::ffi::CStr::from_ptr(bs_last_error_message()).to_string_lossy().into_owned())
        };
        prop_assert!(rc == BS_OK || rc == BS_ERR_FILE, "{rc}");
        if rc == BS_ERR_FILE {
            prop_assert!(cam.is_null());
            prop_assert!(msg.contains("random.yml"), "{msg}");
        }
        // SAFETY: NULL or from bs_camera_load.
        unsafe { bs_camera_free(cam) };
    }
}

// ---- the detector on random target-like scenes ----

/// One random dot with a partial code ring: centre as a fraction of the image size (may lie
/// outside it), dot radius, ring sector mask, ellipse squash and angle, grey levels (mostly
/// dark on bright, sometimes any).
type Blob = (f64, f64, f64, u32, f64, f64, u8, u8);

fn blob() -> impl Strategy<Value = Blob> {
    (
        -0.1..1.1f64,
        -0.1..1.1f64,
        1.5..16.0f64,
        any::<u32>(),
        prop_oneof![0.3..1.0f64, 0.85..1.0f64],
        0.0..std::f64::consts::PI,
        prop_oneof![0u8..90, any::<u8>()],
        prop_oneof![160u8..=255, any::<u8>()],
    )
}

/// Renders dots with code rings (2.25–3.5 dot radii, Metashape geometry, 12 random sectors),
/// squashed into ellipses, over a random background with noise.
fn scene(w: usize, h: usize, blobs: &[Blob], noise: u8, seed: u64) -> Vec<f32> {
    let mut state = seed | 1;
    let mut img = vec![0f32; w * h];
    for (i, px) in img.iter_mut().enumerate() {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let n = (state % (u64::from(noise) + 1)) as f32;
        *px = 200.0 + n - f32::from(noise) / 2.0 + (i % 7) as f32;
    }
    for &(fx, fy, r, code, squash, angle, fg, bg) in blobs {
        let (cx, cy) = (fx * w as f64, fy * h as f64);
        let (s, c) = angle.sin_cos();
        for y in 0..h {
            for x in 0..w {
                let (dx, dy) = (x as f64 - cx, y as f64 - cy);
                let u = c * dx + s * dy;
                let v = (-s * dx + c * dy) / squash;
                let rho = u.hypot(v) / r;
                let sector = ((v.atan2(u).rem_euclid(std::f64::consts::TAU))
                    / std::f64::consts::TAU
                    * 12.0) as u32;
                let val = if rho < 1.0 || ((2.25..3.5).contains(&rho) && code >> sector & 1 == 1) {
                    Some(fg)
                } else if rho < 4.5 {
                    Some(bg)
                } else {
                    None
                };
                if let Some(v) = val {
                    img[y * w + x] = f32::from(v);
                }
            }
        }
    }
    img
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    /// Dots, rings, partial targets cut by the border, squashed ellipses, any contrast and
    /// noise: the detectors never panic, and every detection is finite, inside the image,
    /// with 0 <= confidence <= 1 and a finite non-negative sigma.
    #[test]
    fn detector_survives_random_target_scenes(
        w in prop_oneof![1usize..200, 60usize..200],
        h in prop_oneof![1usize..200, 60usize..200],
        blobs in prop::collection::vec(blob(), 0..6),
        noise in prop_oneof![0u8..20, any::<u8>()],
        seed in any::<u64>(),
    ) {
        let data = scene(w, h, &blobs, noise, seed);
        let gray = boresight::detect::GrayImageF32::new(w, h, data).expect("sizes");
        let opts = DetectOptions {
            codebook: Some(CodeBook::from_family(Family::Metashape12)),
            min_dot_radius_px: 2.0,
            ..DetectOptions::default()
        };
        let res = detect_coded_targets(&gray, &opts).expect("valid options");
        for d in &res.targets {
            prop_assert!(d.x.is_finite() && d.y.is_finite(), "{d:?}");
            prop_assert!(d.x >= -0.5 && d.y >= -0.5 && d.x <= w as f64 - 0.5 && d.y <= h as f64 - 0.5, "{d:?}");
            prop_assert!((0.0..=1.0).contains(&d.confidence), "{d:?}");
            prop_assert!(d.sigma_px.is_finite() && d.sigma_px >= 0.0, "{d:?}");
        }
        detect_chessboard(&gray, &ChessboardOptions::new(3, 3)).expect("valid pattern");
    }
}
