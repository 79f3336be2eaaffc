//! Speed of camera calibration against the peers, in one run (issue 5, deliverable 7):
//!
//! 1. mrcal's figueroa observations (18,600 weighted corners, 10×10 board, 6016×4016,
//!    LENSMODEL_OPENCV8, board warp; `tests/data/mrcal_figueroa`): our `calibrate` from no initial
//!    guess (Zhang) to mrcal's solution, against `mrcal-calibrate-cameras` (Debian mrcal, run
//!    with `/usr/bin/python3`, `OPENBLAS_NUM_THREADS=1 --skip-outlier-rejection`, `--focal 2000`;
//!    mrcal 2.2 seeds the new distortion terms with unseeded `np.random`, and one unseeded run here
//!    ended in a local minimum (RMS 1.57 px, 22 px off), so the tool runs with
//!    `numpy.random.seed(MRCAL_SEED)` (default 0; seeds 0–3 all reproduce the stored model),
//!    the same corners as `corners.vnl` with decimation levels = −log₂ weight and `-` for the 3
//!    outliers) and OpenCV `calibrateCamera` with `CALIB_RATIONAL_MODEL` (python3-opencv; it needs
//!    an initial guess, the same fx = fy = 2000 and the image centre, `CALIB_USE_INTRINSIC_GUESS`;
//!    it has no weights and no warp). Every result is compared with mrcal's stored intrinsics by
//!    projection difference over mrcal's valid-intrinsics region.
//! 2. OpenCV's left chessboard set (702 corners, `tests/data/opencv_calib/left_corners.json`):
//!    our `calibrate` (OpenCv(5), Zhang) against `calibrateCamera(flags = 0)`.
//!
//! Environment: `FIGUEROA_REPEATS` (default 3; best time kept), `FIGUEROA_LOG=1` prints our
//! solver's iteration log, `FIGUEROA_SKIP_OPENCV=1` skips the
//! slow OpenCV figueroa run (~40 s), `FIGUEROA_SKIP_MRCAL=1` skips mrcal. Needs `/usr/bin/python3`
//! with cv2 and mrcal for the peers (a missing peer is reported and skipped).
//!
//! Run: `cargo bench --bench figueroa`.

use std::io::Read;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use boresight::calib::board::{mrcal_board_points, read_mrcal_observations};
use boresight::calib::{calibrate, CalibrationInput, CalibrationOptions, ModelFamily};
use boresight::camera::compare::{compare, CompareOptions};
use boresight::camera::io::{read_camera, ReadOptions};
use boresight::camera::{AnyLens, Camera, OpenCv};

mod common;
use common::cpu_s;

const W: u32 = 6016;
const H: u32 = 4016;

#[path = "../tests/left_set.rs"]
mod left_set;

fn data(rel: &str) -> String {
    format!("{}/tests/data/{rel}", env!("CARGO_MANIFEST_DIR"))
}

fn read_bz2(rel: &str) -> String {
    let bytes = std::fs::read(data(rel)).expect("data file");
    let mut s = String::new();
    bzip2::read::MultiBzDecoder::new(bytes.as_slice())
        .read_to_string(&mut s)
        .expect("bzip2");
    s
}

fn json(rel: &str) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(data(rel)).expect("json")).expect("json")
}

fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn opencv_camera(k: &[f64], w: u32, h: u32) -> Camera {
    Camera {
        lens: AnyLens::OpenCv(OpenCv::new(k[0], k[1], k[2], k[3], k[4..].to_vec()).expect("lens")),
        width_px: w,
        height_px: h,
    }
}

fn inside(poly: &[[f64; 2]], q: [f64; 2]) -> bool {
    let mut c = false;
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + n - 1) % n]);
        if (a[1] > q[1]) != (b[1] > q[1])
            && q[0] < (b[0] - a[0]) * (q[1] - a[1]) / (b[1] - a[1]) + a[0]
        {
            c = !c;
        }
    }
    c
}

/// Max projection difference (px) of `b` against mrcal's stored model over the valid region.
fn diff_to_mrcal(reference: &Camera, b: &Camera, poly: &[[f64; 2]]) -> f64 {
    match compare(reference, b, &CompareOptions::default()) {
        Ok(c) => c
            .points
            .iter()
            .filter(|p| inside(poly, p.q))
            .map(|p| p.diff_len().unwrap_or(f64::INFINITY))
            .fold(0.0, f64::max),
        Err(_) => f64::INFINITY,
    }
}

fn best(times: &[f64]) -> f64 {
    times.iter().copied().fold(f64::INFINITY, f64::min)
}

/// Our calibration `repeats` times: (best wall s, mean CPU s per run, camera, summary line).
fn time_ours(
    input: &CalibrationInput,
    repeats: usize,
    threads: Option<usize>,
) -> (f64, f64, Camera, String) {
    let mut input = input.clone();
    input.options.solver.num_threads = threads;
    let input = &input;
    let mut times = Vec::new();
    let mut last = None;
    let c0 = cpu_s();
    for _ in 0..repeats {
        let t = Instant::now();
        let out = calibrate(input).expect("calibration");
        times.push(t.elapsed().as_secs_f64());
        last = Some(out);
    }
    let cpu = (cpu_s() - c0) / repeats as f64;
    let out = last.expect("one run");
    let s = &out.summary;
    if std::env::var("FIGUEROA_LOG").is_ok_and(|v| v == "1") {
        for l in &s.log {
            println!(
                "  it {:>3} cost {:.6e} |g| {:.2e} step {:.2e} λ {:.1e} ρ {:.3} {} {:.3} s",
                l.iteration,
                l.cost,
                l.gradient_max_norm,
                l.step_norm,
                l.lambda,
                l.relative_decrease,
                if l.step_accepted { "ok " } else { "rej" },
                l.total_time_s
            );
        }
    }
    let info = format!(
        "{} iterations, solve {:.3} s (evaluation {:.3} s, linear {:.3} s), rms {:.4} px, {}",
        s.iterations,
        s.total_time_s,
        s.evaluation_time_s,
        s.linear_solver_time_s,
        out.rms_reprojection_px,
        s.message
    );
    (best(&times), cpu, out.camera, info)
}

/// Runs OpenCV's `calibrateCamera` through the Python helper; `(best time, intrinsics, rms)`.
fn run_opencv(
    dir: &Path,
    name: &str,
    input: &CalibrationInput,
    rational: bool,
    guess: Option<[f64; 4]>,
    repeats: usize,
) -> Option<(f64, Vec<f64>, f64)> {
    let mut obj = serde_json::Map::new();
    for p in &input.object_points {
        obj.insert(p.label.to_string(), serde_json::json!(p.xyz));
    }
    let images: Vec<Vec<serde_json::Value>> = input
        .images
        .iter()
        .map(|im| {
            im.observations
                .iter()
                .map(|o| serde_json::json!([o.label, o.x_px, o.y_px]))
                .collect()
        })
        .collect();
    let flags: Vec<&str> = if rational { vec!["rational"] } else { vec![] };
    let req = serde_json::json!({
        "width": input.width_px, "height": input.height_px, "flags": flags, "guess": guess,
        "repeats": repeats, "object_points": obj, "images": images,
    });
    let inp = dir.join(format!("{name}.in.json"));
    let outp = dir.join(format!("{name}.out.json"));
    std::fs::write(&inp, req.to_string()).expect("write");
    let script = format!(
        "{}/benches/figueroa/opencv_calibrate.py",
        env!("CARGO_MANIFEST_DIR")
    );
    let st = Command::new("/usr/bin/python3")
        .arg(script)
        .arg(&inp)
        .arg(&outp)
        .status();
    if !matches!(st, Ok(s) if s.success()) {
        eprintln!("OpenCV run {name} failed or python3-opencv is missing: {st:?}");
        return None;
    }
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&outp).expect("out")).expect("json");
    let cpu = f64s(&r["cpu_s"]);
    println!(
        "OpenCV {name}: {} threads, mean CPU per call {:.4} s",
        r["threads"],
        cpu.iter().sum::<f64>() / cpu.len().max(1) as f64
    );
    Some((
        best(&f64s(&r["times_s"])),
        f64s(&r["intrinsics"]),
        r["rms"].as_f64().unwrap_or(f64::NAN),
    ))
}

/// Writes the figueroa corners as mrcal's `corners.vnl` (`filename x y level`, row-major 10×10
/// per image, `-` for outliers) and runs `mrcal-calibrate-cameras`; `(wall s, camera)`.
fn run_mrcal(dir: &Path, text: &str, seed: u64) -> Option<(f64, Camera)> {
    let mut rows: Vec<Vec<Option<(f64, f64, f64)>>> = Vec::new();
    for line in text.lines() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let v: Vec<f64> = l
            .split_whitespace()
            .map(|t| t.parse().expect("number"))
            .collect();
        let (iobs, row, col) = (v[0] as usize, v[3] as usize, v[4] as usize);
        if rows.len() <= iobs {
            rows.resize(iobs + 1, vec![None; 100]);
        }
        rows[iobs][row * 10 + col] = Some((v[5], v[6], v[7]));
    }
    let mut vnl = String::from("# filename x y level\n");
    for (i, im) in rows.iter().enumerate() {
        for c in im {
            match c {
                Some((x, y, w)) if *w > 0.0 => {
                    vnl.push_str(&format!("frame{i:03}.jpg {x} {y} {}\n", -w.log2()));
                }
                _ => vnl.push_str(&format!("frame{i:03}.jpg - - -\n")),
            }
        }
    }
    let corners = dir.join("corners.vnl");
    std::fs::write(&corners, vnl).expect("write");
    let out = dir.join("mrcal");
    std::fs::create_dir_all(&out).expect("mkdir");
    let t = Instant::now();
    let timing = dir.join("mrcal.time");
    let st = Command::new("/usr/bin/time")
        .args(["-f", "%e %U %S", "-o"])
        .arg(&timing)
        .env("OPENBLAS_NUM_THREADS", "1")
        .arg("/usr/bin/python3")
        .arg("-c")
        .arg(format!(
            "import sys, numpy, runpy; numpy.random.seed({seed}); sys.argv = ['mrcal-calibrate-cameras'] + sys.argv[1:]; runpy.run_path('/usr/bin/mrcal-calibrate-cameras', run_name='__main__')"
        ))
        .args(["--corners-cache"])
        .arg(&corners)
        .args([
            "--lensmodel",
            "LENSMODEL_OPENCV8",
            "--focal",
            "2000",
            "--object-spacing",
            "0.077",
            "--object-width-n",
            "10",
            "--imagersize",
            "6016",
            "4016",
            "--skip-outlier-rejection",
            "--outdir",
        ])
        .arg(&out)
        .arg("frame*.jpg")
        .stdout(std::process::Stdio::null())
        .status();
    let wall = t.elapsed().as_secs_f64();
    if !matches!(st, Ok(s) if s.success()) {
        eprintln!("mrcal-calibrate-cameras failed or is missing: {st:?}");
        return None;
    }
    let cam = read_camera(&out.join("camera-0.cameramodel"), &ReadOptions::default())
        .expect("mrcal output")
        .camera;
    let cpu: f64 = std::fs::read_to_string(&timing)
        .unwrap_or_default()
        .split_whitespace()
        .skip(1)
        .filter_map(|t| t.parse::<f64>().ok())
        .sum();
    println!("mrcal-calibrate-cameras process CPU (user + system): {cpu:.3} s");
    Some((wall, cam))
}

fn python_startup(module: &str) -> Option<f64> {
    let t = Instant::now();
    let st = Command::new("/usr/bin/python3")
        .env("OPENBLAS_NUM_THREADS", "1")
        .args(["-c", &format!("import {module}")])
        .status()
        .ok()?;
    st.success().then(|| t.elapsed().as_secs_f64())
}

fn left_input() -> CalibrationInput {
    left_set::left_set_input(1.0)
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

fn main() {
    // `cargo bench` passes `--bench`; nothing else is accepted.
    let repeats: usize = std::env::var("FIGUEROA_REPEATS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let skip = |v: &str| std::env::var(v).is_ok_and(|s| s == "1");
    let dir = tempfile::tempdir().expect("tempdir");
    println!("load average at start: {}", load_average());

    // 1. figueroa.
    let text = read_bz2("mrcal_figueroa/observations_board.vnl.bz2");
    let obs =
        read_mrcal_observations(&text, "observations_board.vnl", 10, 10, 1.0).expect("corners");
    let scalars = json("mrcal_figueroa/optimization_inputs_scalars.json");
    let reference = opencv_camera(&f64s(&scalars["intrinsics"]), W, H);
    let poly: Vec<[f64; 2]> =
        std::fs::read_to_string(data("mrcal_figueroa/valid_intrinsics_region.vnl"))
            .expect("region")
            .lines()
            .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
            .map(|l| {
                let v: Vec<f64> = l
                    .split_whitespace()
                    .map(|t| t.parse().expect("number"))
                    .collect();
                [v[0], v[1]]
            })
            .collect();
    let input = CalibrationInput {
        model: ModelFamily::OpenCv(8),
        width_px: W,
        height_px: H,
        images: obs.images,
        object_points: mrcal_board_points(10, 10, 0.077),
        options: CalibrationOptions {
            board_warp: true,
            eliminate_poses: true,
            ..CalibrationOptions::default()
        },
    };
    let mut ours_s = f64::INFINITY;
    for threads in [Some(1), None] {
        let (s, cpu, cam, info) = time_ours(&input, repeats, threads);
        let d = diff_to_mrcal(&reference, &cam, &poly);
        println!(
            "figueroa ours ({threads:?} threads): best of {repeats} {s:.3} s wall, {cpu:.3} s CPU per run, max diff to mrcal {d:.4} px ({info})"
        );
        ours_s = ours_s.min(s);
    }
    let mut mrcal_s = None;
    if !skip("FIGUEROA_SKIP_MRCAL") {
        let seed: u64 = std::env::var("MRCAL_SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(0);
        if let Some((s, cam)) = run_mrcal(dir.path(), &text, seed) {
            let d = diff_to_mrcal(&reference, &cam, &poly);
            let py = python_startup("mrcal").unwrap_or(f64::NAN);
            println!("figueroa mrcal-calibrate-cameras (numpy seed {seed}): {s:.3} s wall (python + import mrcal alone {py:.3} s), max diff to stored {d:.4} px");
            mrcal_s = Some(s);
        }
    }
    let mut opencv_s = None;
    if !skip("FIGUEROA_SKIP_OPENCV") {
        let guess = [2000.0, 2000.0, 3007.5, 2007.5];
        if let Some((s, k, rms)) = run_opencv(dir.path(), "figueroa", &input, true, Some(guess), 1)
        {
            let d = diff_to_mrcal(&reference, &opencv_camera(&k, W, H), &poly);
            println!("figueroa OpenCV calibrateCamera (rational, guess): {s:.3} s, rms {rms:.4} px, max diff to mrcal {d:.4} px");
            opencv_s = Some(s);
        }
    }
    if let Some(m) = mrcal_s {
        println!("figueroa ratio ours / mrcal = {:.3}", ours_s / m);
    }
    if let Some(o) = opencv_s {
        println!("figueroa ratio ours / OpenCV = {:.3}", ours_s / o);
    }

    // 2. OpenCV's left set.
    let left = left_input();
    let n_left = 20 * repeats;
    let mut left_s = f64::INFINITY;
    let mut left_cam = None;
    for threads in [Some(1), None] {
        let (s, cpu, cam, info) = time_ours(&left, n_left, threads);
        println!(
            "left ours ({threads:?} threads): best of {n_left} {:.2} ms wall, {:.2} ms CPU per run ({info})",
            s * 1e3,
            cpu * 1e3
        );
        left_s = left_s.min(s);
        left_cam = Some(cam);
    }
    let left_cam = left_cam.expect("one run");
    if let Some((s, k, rms)) = run_opencv(dir.path(), "left", &left, false, None, n_left) {
        let d = compare(
            &opencv_camera(&k, 640, 480),
            &left_cam,
            &CompareOptions::default(),
        )
        .map(|c| c.max_px)
        .unwrap_or(f64::NAN);
        println!(
            "left OpenCV calibrateCamera (flags 0): best of {n_left} {:.2} ms, rms {rms:.5} px, max diff ours vs OpenCV {d:.4} px",
            s * 1e3
        );
        println!("left ratio ours / OpenCV = {:.3}", left_s / s);
    }
    println!("load average at end: {}", load_average());
}
