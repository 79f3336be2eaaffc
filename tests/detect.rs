//! Tests of `boresight::detect`: coded targets on synthetic images rendered here (known centre
//! and id), on a real image with ids from another detector, and chessboard corners against
//! OpenCV's ground truth and frozen OpenCV output.

use boresight::detect::ellipse::{concentric_centre, fit_ellipse_weighted, Ellipse};
use boresight::detect::{
    detect_coded_targets, CodeBook, DetectOptions, Detection, DetectionKind, GrayImageF32,
    Polarity, RejectReason,
};
use boresight::targets::Family;
use std::f64::consts::{PI, TAU};

// ---------------------------------------------------------------------------------------------
// Reference code tables, written here from the published rules (DESIGN.md "Target geometry"),
// independently of the library.

fn canon(c: u32, n: u32) -> u32 {
    let m = (1u32 << n) - 1;
    (0..n)
        .map(|k| ((c >> k) | (c << (n - k))) & m)
        .min()
        .unwrap_or(c)
}

/// AICON / Petroff numbering: even parity, at least one pair of opposite filled sectors, not
/// all filled; ascending canonical codes; id = index + 1.
fn aicon_codes(n: u32) -> Vec<u32> {
    let mut v: Vec<u32> = (0..1u32 << n)
        .map(|c| canon(c, n))
        .filter(|&k| {
            k.count_ones() % 2 == 0
                && k != (1 << n) - 1
                && (0..n / 2).any(|i| (k >> i) & 1 == 1 && (k >> (i + n / 2)) & 1 == 1)
        })
        .collect();
    v.sort_unstable();
    v.dedup();
    v
}

/// Metashape numbering: even popcount ≥ 4, not all ones, longest circular zero run ≤ N/2 − 1.
fn metashape_codes(n: u32) -> Vec<u32> {
    let mut v: Vec<u32> = (0..1u32 << n)
        .map(|c| canon(c, n))
        .filter(|&k| {
            let pc = k.count_ones();
            if pc % 2 != 0 || pc < 4 || k == (1 << n) - 1 {
                return false;
            }
            let mut run = 0;
            let mut best = 0;
            for i in 0..2 * n {
                if (k >> (i % n)) & 1 == 0 {
                    run += 1;
                    best = best.max(run);
                } else {
                    run = 0;
                }
            }
            best < n / 2
        })
        .collect();
    v.sort_unstable();
    v.dedup();
    v
}

fn mirror(c: u32, n: u32) -> u32 {
    (0..n).fold(0, |acc, i| acc | (((c >> i) & 1) << (n - 1 - i)))
}

fn aicon14() -> (CodeBook, Vec<u32>) {
    let codes = aicon_codes(14);
    assert_eq!(codes.len(), 516);
    assert_eq!(codes[0], 129);
    // The library's family table must agree with this independent enumeration.
    assert_eq!(Family::Aicon14.codes(), &codes[..]);
    let cb = CodeBook::from_family(Family::Aicon14);
    assert_eq!(
        cb,
        CodeBook::new("aicon14", 14, 2.0, 3.0, &codes, 1).expect("code book")
    );
    (cb, codes)
}

fn metashape12() -> (CodeBook, Vec<u32>) {
    let codes = metashape_codes(12);
    assert_eq!(codes.len(), 161);
    assert_eq!((codes[0], codes[1], codes[160]), (71, 75, 2015));
    assert_eq!(Family::Metashape12.codes(), &codes[..]);
    let cb = CodeBook::from_family(Family::Metashape12);
    assert_eq!(
        cb,
        CodeBook::new("metashape12", 12, 2.25, 3.5, &codes, 1).expect("code book")
    );
    (cb, codes)
}

// ---------------------------------------------------------------------------------------------
// A small supersampled renderer: targets on a plane under a homography, Gaussian blur, noise.

type H3 = [[f64; 3]; 3];

#[allow(clippy::needless_range_loop)]
fn mat_mul(a: &H3, b: &H3) -> H3 {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}

#[allow(clippy::needless_range_loop)]
fn inv3(m: &H3) -> H3 {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let (a, b) = ((j + 1) % 3, (j + 2) % 3);
            let (c, d) = ((i + 1) % 3, (i + 2) % 3);
            r[i][j] = (m[a][c] * m[b][d] - m[a][d] * m[b][c]) / det;
        }
    }
    r
}

fn apply(h: &H3, x: f64, y: f64) -> (f64, f64) {
    let w = h[2][0] * x + h[2][1] * y + h[2][2];
    (
        (h[0][0] * x + h[0][1] * y + h[0][2]) / w,
        (h[1][0] * x + h[1][1] * y + h[1][2]) / w,
    )
}

/// Homography from the print plane (units: dot radii, X right, Y up, as seen on the print) to
/// pixels: a pinhole camera with focal `f_px` looks at the target centre placed at pixel
/// (`u0`, `v0`) from `dist` dot radii; the target is tilted by `tilt` about the in-plane axis
/// at angle `axis` and turned by `spin` in its plane.
#[allow(clippy::too_many_arguments)]
fn target_homography(
    f_px: f64,
    pp: (f64, f64),
    u0: f64,
    v0: f64,
    dist: f64,
    tilt: f64,
    axis: f64,
    spin: f64,
) -> H3 {
    // Rotation of the target frame into a camera-aligned frame: spin about z, then tilt about
    // the axis (cos axis, sin axis, 0); then the flip diag(1, −1, −1) (print Y up, facing the
    // camera whose y points down and z forward).
    let rz = |t: f64| -> H3 {
        [
            [t.cos(), -t.sin(), 0.0],
            [t.sin(), t.cos(), 0.0],
            [0.0, 0.0, 1.0],
        ]
    };
    let (ax, ay) = (axis.cos(), axis.sin());
    let (s, c) = tilt.sin_cos();
    let rt: H3 = [
        [c + ax * ax * (1.0 - c), ax * ay * (1.0 - c), ay * s],
        [ay * ax * (1.0 - c), c + ay * ay * (1.0 - c), -ax * s],
        [-ay * s, ax * s, c],
    ];
    let flip: H3 = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
    let r = mat_mul(&flip, &mat_mul(&rt, &rz(spin)));
    // Camera-frame position of the centre: along the ray of pixel (u0, v0) at depth dist.
    let t = [(u0 - pp.0) / f_px * dist, (v0 - pp.1) / f_px * dist, dist];
    let k: H3 = [[f_px, 0.0, pp.0], [0.0, f_px, pp.1], [0.0, 0.0, 1.0]];
    let m: H3 = [
        [r[0][0], r[0][1], t[0]],
        [r[1][0], r[1][1], t[1]],
        [r[2][0], r[2][1], t[2]],
    ];
    mat_mul(&k, &m)
}

struct Target {
    h: H3,
    /// Code bits (bit s = sector s counter-clockwise from 3 o'clock on the print); 0 = uncoded.
    code: u32,
    bits: u32,
    ring: (f64, f64),
}

struct Scene {
    w: usize,
    h: usize,
    /// Background and mark intensities (8-bit scale).
    bg: f64,
    fg: f64,
    targets: Vec<Target>,
    /// Optional dark occluding rectangles (x0, y0, x1, y1) in pixels.
    occluders: Vec<(f64, f64, f64, f64)>,
    /// Illumination gain ramp across x: gain = 1 + ramp·(x/w − ½).
    ramp: f64,
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let u1 = self.next().max(1e-300);
        let u2 = self.next();
        (-2.0 * u1.ln()).sqrt() * (TAU * u2).cos()
    }
}

fn render(scene: &Scene, blur: f64, noise: f64, seed: u64) -> GrayImageF32 {
    let (w, h) = (scene.w, scene.h);
    // Coverage of "mark" colour per pixel, 0..1.
    let mut cov = vec![0.0f64; w * h];
    let ss = 6usize;
    for t in &scene.targets {
        let hinv = inv3(&t.h);
        let reach = t.ring.1 * 1.6;
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for i in 0..64 {
            let a = TAU * i as f64 / 64.0;
            let (u, v) = apply(&t.h, reach * a.cos(), reach * a.sin());
            x0 = x0.min(u);
            y0 = y0.min(v);
            x1 = x1.max(u);
            y1 = y1.max(v);
        }
        let xa = (x0.floor().max(0.0)) as usize;
        let ya = (y0.floor().max(0.0)) as usize;
        let xb = (x1.ceil().min(w as f64 - 1.0)) as usize;
        let yb = (y1.ceil().min(h as f64 - 1.0)) as usize;
        let sector = TAU / f64::from(t.bits);
        for py in ya..=yb {
            for px in xa..=xb {
                let mut n = 0usize;
                for sy in 0..ss {
                    for sx in 0..ss {
                        let u = px as f64 + (sx as f64 + 0.5) / ss as f64 - 0.5;
                        let v = py as f64 + (sy as f64 + 0.5) / ss as f64 - 0.5;
                        let (x, y) = apply(&hinv, u, v);
                        let r = (x * x + y * y).sqrt();
                        let mark = if r <= 1.0 {
                            true
                        } else if t.code != 0 && r >= t.ring.0 && r < t.ring.1 {
                            let s = (y.atan2(x).rem_euclid(TAU) / sector) as u32 % t.bits;
                            (t.code >> s) & 1 == 1
                        } else {
                            false
                        };
                        n += usize::from(mark);
                    }
                }
                let c = n as f64 / (ss * ss) as f64;
                cov[py * w + px] = cov[py * w + px].max(c);
            }
        }
    }
    let mut img: Vec<f64> = cov
        .iter()
        .enumerate()
        .map(|(i, &c)| {
            let x = (i % w) as f64;
            let y = (i / w) as f64;
            let occluded = scene
                .occluders
                .iter()
                .any(|&(a, b, cc, d)| x >= a && x <= cc && y >= b && y <= d);
            let v = if occluded {
                60.0
            } else {
                scene.bg + (scene.fg - scene.bg) * c
            };
            v * (1.0 + scene.ramp * (x / w as f64 - 0.5))
        })
        .collect();
    if blur > 0.0 {
        let rad = (3.5 * blur).ceil() as isize;
        let k: Vec<f64> = (-rad..=rad)
            .map(|i| (-(i * i) as f64 / (2.0 * blur * blur)).exp())
            .collect();
        let ks: f64 = k.iter().sum();
        let k: Vec<f64> = k.iter().map(|v| v / ks).collect();
        let mut tmp = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                let mut s = 0.0;
                for (j, kv) in k.iter().enumerate() {
                    let xx = (x as isize + j as isize - rad).clamp(0, w as isize - 1) as usize;
                    s += kv * img[y * w + xx];
                }
                tmp[y * w + x] = s;
            }
        }
        for y in 0..h {
            for x in 0..w {
                let mut s = 0.0;
                for (j, kv) in k.iter().enumerate() {
                    let yy = (y as isize + j as isize - rad).clamp(0, h as isize - 1) as usize;
                    s += kv * tmp[yy * w + x];
                }
                img[y * w + x] = s;
            }
        }
    }
    let mut rng = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let data: Vec<f32> = img
        .iter()
        .map(|&v| (v + noise * rng.gauss()).round().clamp(0.0, 255.0) as f32)
        .collect();
    GrayImageF32::new(w, h, data).expect("image")
}

fn flip_horizontal(img: &GrayImageF32) -> GrayImageF32 {
    let (w, h) = (img.width(), img.height());
    let mut d = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            d[y * w + x] = img.data()[y * w + (w - 1 - x)];
        }
    }
    GrayImageF32::new(w, h, d).expect("image")
}

/// A grid of `n` coded targets with ids from `ids`, at dot radius ≈ `r_px`, tilted by `tilt`.
fn grid_scene(
    codes: &[u32],
    ids: &[u32],
    bits: u32,
    ring: (f64, f64),
    r_px: f64,
    tilt: f64,
    seed: u64,
) -> (Scene, Vec<(u32, f64, f64)>) {
    let mut rng = Rng(seed | 1);
    let cell = (2.0 * ring.1 * r_px * 1.35 + 12.0).ceil();
    let cols = 3usize;
    let rows = ids.len().div_ceil(cols);
    let w = (cell * cols as f64) as usize + 20;
    let h = (cell * rows as f64) as usize + 20;
    let f = 1200.0;
    let pp = (w as f64 / 2.0, h as f64 / 2.0);
    let mut targets = Vec::new();
    let mut truth = Vec::new();
    for (i, &id) in ids.iter().enumerate() {
        let u0 = 10.0 + cell * ((i % cols) as f64 + 0.5) + rng.next() - 0.5;
        let v0 = 10.0 + cell * ((i / cols) as f64 + 0.5) + rng.next() - 0.5;
        let dist = f / r_px; // dot radius r_px at the centre (frontal)
        let axis = rng.next() * PI;
        let spin = rng.next() * TAU;
        let code = codes[(id - 1) as usize];
        // Rotate the printed code by a random number of sectors (the id is rotation-invariant).
        let rot = (rng.next() * f64::from(bits)) as u32 % bits;
        let m = (1u32 << bits) - 1;
        let code = ((code << rot) | (code >> (bits - rot))) & m;
        let hm = target_homography(f, pp, u0, v0, dist, tilt, axis, spin);
        let (cx, cy) = apply(&hm, 0.0, 0.0);
        targets.push(Target {
            h: hm,
            code,
            bits,
            ring,
        });
        truth.push((id, cx, cy));
    }
    (
        Scene {
            w,
            h,
            bg: 220.0,
            fg: 30.0,
            targets,
            occluders: vec![],
            ramp: 0.0,
        },
        truth,
    )
}

struct Score {
    /// RMS over found targets of the reported `sigma_px` (per coordinate).
    sigma: f64,
    found: usize,
    wrong: usize,
    rms: f64,
    rms_plain: f64,
}

fn score(dets: &[Detection], truth: &[(u32, f64, f64)], max_dist: f64) -> Score {
    let mut found = 0;
    let mut wrong = 0;
    let mut se = 0.0;
    let mut se_plain = 0.0;
    let mut ss = 0.0;
    for d in dets.iter().filter(|d| d.kind == DetectionKind::Coded) {
        let near = truth
            .iter()
            .find(|t| ((t.1 - d.x).powi(2) + (t.2 - d.y).powi(2)).sqrt() < max_dist);
        match near {
            Some(t) if Some(t.0) == d.id => {
                found += 1;
                ss += d.sigma_px * d.sigma_px;
                se += (t.1 - d.x).powi(2) + (t.2 - d.y).powi(2);
                let e = d.ellipse.expect("ellipse");
                se_plain += (t.1 - e.cx).powi(2) + (t.2 - e.cy).powi(2);
            }
            _ => wrong += 1,
        }
    }
    let n = found.max(1) as f64;
    Score {
        sigma: (ss / n).sqrt(),
        found,
        wrong,
        rms: (se / n).sqrt(),
        rms_plain: (se_plain / n).sqrt(),
    }
}

fn opts(cb: CodeBook) -> DetectOptions {
    DetectOptions {
        codebook: Some(cb),
        ..DetectOptions::default()
    }
}

// ---------------------------------------------------------------------------------------------
// Geometry primitives.

#[test]
fn ellipse_fit_recovers_exact_ellipse() {
    let e = Ellipse {
        cx: 12.3,
        cy: -4.5,
        semi_major_px: 9.0,
        semi_minor_px: 4.0,
        angle_rad: 0.7,
    };
    let pts: Vec<(f64, f64)> = (0..40).map(|i| e.point(TAU * i as f64 / 40.0)).collect();
    let q = fit_ellipse_weighted(&pts, &vec![1.0; pts.len()]).expect("fit");
    let f = boresight::detect::ellipse::conic_to_ellipse(&q).expect("ellipse");
    assert!(
        (f.cx - e.cx).abs() < 1e-9 && (f.cy - e.cy).abs() < 1e-9,
        "{f:?}"
    );
    assert!((f.semi_major_px - 9.0).abs() < 1e-9 && (f.semi_minor_px - 4.0).abs() < 1e-9);
    assert!((f.angle_rad - 0.7).abs() < 1e-9, "{f:?}");
}

/// The image of the centre of two concentric circles from their image conics, against the
/// homography applied to the centre; the plain ellipse centre is measurably off.
#[test]
fn concentric_conics_give_projected_centre() {
    let hm = target_homography(800.0, (320.0, 240.0), 300.0, 200.0, 6.0, 1.0, 0.4, 0.3);
    let (tx, ty) = apply(&hm, 0.0, 0.0);
    let fit_circle = |r: f64| -> [f64; 6] {
        let pts: Vec<(f64, f64)> = (0..60)
            .map(|i| {
                let a = TAU * i as f64 / 60.0;
                apply(&hm, r * a.cos(), r * a.sin())
            })
            .collect();
        fit_ellipse_weighted(&pts, &vec![1.0; pts.len()]).expect("fit")
    };
    let qi = fit_circle(1.0);
    let qo = fit_circle(3.5);
    let (cx, cy) = concentric_centre(&qi, &qo, 1.0 / 3.5).expect("centre");
    let ei = boresight::detect::ellipse::conic_to_ellipse(&qi).expect("ellipse");
    let plain = ((ei.cx - tx).powi(2) + (ei.cy - ty).powi(2)).sqrt();
    let corrected = ((cx - tx).powi(2) + (cy - ty).powi(2)).sqrt();
    assert!(
        plain > 0.2,
        "plain ellipse centre error {plain} should be visible here"
    );
    assert!(
        corrected < 1e-6,
        "corrected error {corrected} (plain {plain})"
    );
}

// ---------------------------------------------------------------------------------------------
// Coded targets, synthetic.

#[allow(clippy::too_many_arguments)]
fn run_grid(
    cb: &CodeBook,
    codes: &[u32],
    ids: &[u32],
    r_px: f64,
    tilt_deg: f64,
    blur: f64,
    noise: f64,
    seed: u64,
) -> Score {
    let (ri, ro) = cb.ring_radii();
    let (scene, truth) = grid_scene(
        codes,
        ids,
        cb.bits(),
        (ri, ro),
        r_px,
        tilt_deg.to_radians(),
        seed,
    );
    let img = render(&scene, blur, noise, seed);
    let res = detect_coded_targets(&img, &opts(cb.clone())).expect("detect");
    let s = score(&res.targets, &truth, r_px);
    eprintln!(
        "{} r={r_px} tilt={tilt_deg} blur={blur} noise={noise}: found {}/{} wrong {} rms {:.4} px (plain ellipse {:.4}), reported sigma {:.4} px/coord",
        cb.name(),
        s.found,
        ids.len(),
        s.wrong,
        s.rms,
        s.rms_plain,
        s.sigma
    );
    s
}

#[test]
fn coded_targets_frontal_and_tilted_accuracy() {
    let (cb, codes) = aicon14();
    let ids = [
        1, 3, 24, 43, 44, 49, 50, 70, 71, 91, 106, 107, 200, 333, 516,
    ];
    // (radius, tilt, allowed centre RMS): frontal meets the 0.02 px aim; at 45–60° the dot
    // fit on 3–4 px minor semi-axes limits it (see the report), so the bound is looser there.
    for (r, tilt, tol) in [
        (5.0, 0.0, 0.02),
        (8.0, 0.0, 0.02),
        (8.0, 45.0, 0.03),
        (8.0, 60.0, 0.05),
        (12.0, 60.0, 0.045),
    ] {
        let s = run_grid(
            &cb,
            &codes,
            &ids,
            r,
            tilt,
            0.8,
            2.0,
            7 + r as u64 + tilt as u64,
        );
        assert_eq!(s.wrong, 0, "wrong ids at r={r} tilt={tilt}");
        assert_eq!(s.found, ids.len(), "recall at r={r} tilt={tilt}");
        assert!(s.rms < tol, "centre rms {} px at r={r} tilt={tilt}", s.rms);
        // The reported sigma_px (per coordinate) predicts the actual per-coordinate error
        // within a factor 2.5 (it does not model the residual bias at strong tilt).
        let per_coord = s.rms / std::f64::consts::SQRT_2;
        assert!(
            s.sigma > per_coord / 2.5 && s.sigma < per_coord * 2.5,
            "sigma_px {} vs actual {per_coord} at r={r} tilt={tilt}",
            s.sigma
        );
    }
}

#[test]
fn coded_targets_metashape12_tilted() {
    let (cb, codes) = metashape12();
    let ids = [1, 2, 12, 31, 57, 100, 150, 161, 77];
    for (r, tilt) in [(6.0, 0.0), (10.0, 55.0)] {
        let s = run_grid(&cb, &codes, &ids, r, tilt, 0.8, 2.0, 99);
        assert_eq!(s.wrong, 0);
        assert_eq!(s.found, ids.len());
        let tol = if tilt == 0.0 { 0.02 } else { 0.04 };
        assert!(s.rms < tol, "centre rms {}", s.rms);
    }
}

#[test]
fn coded_targets_hard_conditions_no_wrong_ids() {
    // Blur 1.5 px, 70° tilt, noise 5 DN, small dots: recall may drop, wrong ids may not.
    let (cb, codes) = aicon14();
    let ids: Vec<u32> = (1..=12).map(|i| i * 41).collect();
    let s = run_grid(&cb, &codes, &ids, 10.0, 70.0, 1.0, 3.0, 5);
    assert_eq!(s.wrong, 0);
    assert!(s.found >= 8, "found {}", s.found);
    let s = run_grid(&cb, &codes, &ids, 6.0, 45.0, 1.5, 3.0, 5);
    assert_eq!(s.wrong, 0);
    assert!(s.found >= 8, "found {}", s.found);
    let s = run_grid(&cb, &codes, &ids, 3.5, 0.0, 1.0, 3.0, 6);
    assert_eq!(s.wrong, 0);
    assert!(s.found >= 6, "found {}", s.found);
}

#[test]
fn eccentricity_correction_beats_plain_ellipse_centre() {
    let (cb, codes) = metashape12();
    let (ri, ro) = cb.ring_radii();
    // Close range: large dots, strong perspective.
    let mut targets = Vec::new();
    let mut truth = Vec::new();
    let f = 700.0;
    let pp = (300.0, 300.0);
    for (i, (u0, v0)) in [
        (160.0, 160.0),
        (440.0, 170.0),
        (170.0, 440.0),
        (430.0, 430.0),
    ]
    .into_iter()
    .enumerate()
    {
        let hm = target_homography(f, pp, u0, v0, 30.0, 60f64.to_radians(), 0.5 + i as f64, 0.3);
        truth.push((i as u32 + 5, apply(&hm, 0.0, 0.0).0, apply(&hm, 0.0, 0.0).1));
        targets.push(Target {
            h: hm,
            code: codes[i + 4],
            bits: 12,
            ring: (ri, ro),
        });
    }
    let scene = Scene {
        w: 600,
        h: 600,
        bg: 220.0,
        fg: 30.0,
        targets,
        occluders: vec![],
        ramp: 0.0,
    };
    let img = render(&scene, 0.8, 2.0, 3);
    let res = detect_coded_targets(&img, &opts(cb)).expect("detect");
    let s = score(&res.targets, &truth, 10.0);
    eprintln!(
        "eccentricity: corrected rms {:.4}, plain {:.4}",
        s.rms, s.rms_plain
    );
    assert_eq!(s.found, 4);
    assert!(s.rms_plain > 0.1, "the plain centre should be biased here");
    assert!(s.rms < 0.3 * s.rms_plain, "{} vs {}", s.rms, s.rms_plain);
}

#[test]
fn white_on_black_and_uneven_illumination() {
    let (cb, codes) = aicon14();
    let ids = [5, 17, 99, 250, 400, 480];
    let (mut scene, truth) = grid_scene(&codes, &ids, 14, (2.0, 3.0), 7.0, 0.5, 11);
    scene.bg = 25.0;
    scene.fg = 235.0;
    scene.ramp = 0.8;
    let img = render(&scene, 1.0, 3.0, 11);
    let res = detect_coded_targets(&img, &opts(cb.clone())).expect("detect");
    let s = score(&res.targets, &truth, 7.0);
    assert_eq!((s.found, s.wrong), (ids.len(), 0));
    assert!(res
        .targets
        .iter()
        .all(|d| d.polarity == Some(Polarity::WhiteOnBlack)));
    // Restricting the polarity to black-on-white finds none of them.
    let o = DetectOptions {
        polarity: Some(Polarity::BlackOnWhite),
        ..opts(cb)
    };
    let res = detect_coded_targets(&img, &o).expect("detect");
    assert_eq!(score(&res.targets, &truth, 7.0).found, 0);
}

/// Reading direction: a frontal print reads its own id; the mirrored image reads the mirror
/// code (the id of the reflected pattern), never silently the original id.
#[test]
fn reading_direction_and_mirrored_image() {
    let (cb, codes) = metashape12();
    // #1 = 71 = 0b000001000111 and its mirror #12 (DESIGN.md: 12-bit #1 <-> #12).
    let mid = |id: u32| {
        let m = canon(mirror(codes[(id - 1) as usize], 12), 12);
        codes.iter().position(|&c| c == m).map(|p| p as u32 + 1)
    };
    assert_eq!(mid(1), Some(12));
    let ids = [1, 2, 3, 7];
    let (scene, truth) = grid_scene(&codes, &ids, 12, (2.25, 3.5), 8.0, 0.0, 21);
    let img = render(&scene, 0.8, 2.0, 21);
    let res = detect_coded_targets(&img, &opts(cb.clone())).expect("detect");
    let s = score(&res.targets, &truth, 8.0);
    assert_eq!((s.found, s.wrong), (4, 0));
    let flipped = flip_horizontal(&img);
    let w = img.width() as f64;
    let truth_m: Vec<(u32, f64, f64)> = truth
        .iter()
        .map(|&(id, x, y)| (mid(id).unwrap_or(0), w - 1.0 - x, y))
        .collect();
    let res = detect_coded_targets(&flipped, &opts(cb)).expect("detect");
    let s = score(&res.targets, &truth_m, 8.0);
    assert_eq!(
        (s.found, s.wrong),
        (4, 0),
        "mirrored image must read mirror ids"
    );
    for (t, tm) in truth.iter().zip(&truth_m) {
        assert_ne!(t.0, tm.0, "chosen ids are not mirror-symmetric");
    }
}

#[test]
fn border_cut_and_occluded_targets_are_rejected() {
    let (cb, codes) = aicon14();
    let ids = [10, 20, 30, 40, 50, 60];
    let (mut scene, truth) = grid_scene(&codes, &ids, 14, (2.0, 3.0), 8.0, 0.3, 31);
    // Occlude part of the ring of targets 0 and 1 with dark bars.
    let occ = |t: &(u32, f64, f64), dx: f64| (t.1 + dx, t.2 - 30.0, t.1 + dx + 5.0, t.2 + 30.0);
    scene.occluders.push(occ(&truth[0], 17.0));
    scene.occluders.push(occ(&truth[1], -22.0));
    // Cut targets 3 and 5 by the image border: crop the image so their rings leave it.
    let img = render(&scene, 0.8, 2.0, 31);
    let res = detect_coded_targets(&img, &opts(cb.clone())).expect("detect");
    let near = |d: &Detection, t: &(u32, f64, f64)| {
        ((d.x - t.1).powi(2) + (d.y - t.2).powi(2)).sqrt() < 8.0
    };
    for t in &truth[..2] {
        assert!(
            !res.targets.iter().any(|d| near(d, t)),
            "occluded target {} must not be reported",
            t.0
        );
        assert!(res
            .rejected
            .iter()
            .any(|r| ((r.x - t.1).powi(2) + (r.y - t.2).powi(2)).sqrt() < 8.0));
    }
    for t in &truth[2..] {
        assert!(res.targets.iter().any(|d| near(d, t) && d.id == Some(t.0)));
    }
    // Crop: keep columns up to the centre of the middle column's targets + 14 px.
    let xcut = (truth[1].1 + 14.0) as usize;
    let (w, h) = (img.width(), img.height());
    let mut d = Vec::with_capacity(xcut * h);
    for y in 0..h {
        d.extend_from_slice(&img.data()[y * w..y * w + xcut]);
    }
    let cropped = GrayImageF32::new(xcut, h, d).expect("crop");
    let res = detect_coded_targets(&cropped, &opts(cb)).expect("detect");
    for t in [&truth[1], &truth[4]] {
        assert!(
            !res.targets
                .iter()
                .any(|d| near(d, t) && d.kind == DetectionKind::Coded),
            "cut target {} must not be reported",
            t.0
        );
    }
    let t = &truth[4];
    assert!(res
        .rejected
        .iter()
        .any(|r| r.reason == RejectReason::BorderCut
            && ((r.x - t.1).powi(2) + (r.y - t.2).powi(2)).sqrt() < 8.0));
    // Targets of the first column are still read.
    let t = &truth[3];
    assert!(res.targets.iter().any(|d| near(d, t) && d.id == Some(t.0)));
}

#[test]
fn uncoded_dots_are_reported_without_id() {
    let (cb, _) = aicon14();
    let mut targets = Vec::new();
    let mut truth = Vec::new();
    for (i, (u, v)) in [(50.3, 60.7), (150.6, 62.1), (100.2, 150.9)]
        .into_iter()
        .enumerate()
    {
        let hm = target_homography(
            1000.0,
            (100.0, 100.0),
            u,
            v,
            1000.0 / 6.0,
            0.5 * i as f64,
            0.3,
            0.0,
        );
        truth.push(apply(&hm, 0.0, 0.0));
        targets.push(Target {
            h: hm,
            code: 0,
            bits: 14,
            ring: (2.0, 3.0),
        });
    }
    let scene = Scene {
        w: 200,
        h: 200,
        bg: 200.0,
        fg: 40.0,
        targets,
        occluders: vec![],
        ramp: 0.0,
    };
    let img = render(&scene, 0.8, 2.0, 41);
    let res = detect_coded_targets(&img, &opts(cb)).expect("detect");
    assert_eq!(res.targets.len(), 3, "{:?}", res.targets);
    for (x, y) in truth {
        let d = res
            .targets
            .iter()
            .find(|d| ((d.x - x).powi(2) + (d.y - y).powi(2)).sqrt() < 0.1)
            .expect("dot found");
        assert_eq!((d.kind, d.id), (DetectionKind::Uncoded, None));
    }
}

#[test]
fn detections_serialise_to_the_json_contract() {
    let (cb, codes) = aicon14();
    let (scene, _) = grid_scene(&codes, &[7], 14, (2.0, 3.0), 8.0, 0.0, 1);
    let img = render(&scene, 0.8, 1.0, 1);
    let res = detect_coded_targets(&img, &opts(cb)).expect("detect");
    let v = serde_json::to_value(&res.targets[0]).expect("json");
    assert_eq!(v["id"], 7);
    assert_eq!(v["family"], "aicon14");
    assert_eq!(v["kind"], "coded");
    for k in ["x", "y", "sigma_px", "radius_px", "confidence"] {
        assert!(v[k].is_f64(), "{k}");
    }
}

// ---------------------------------------------------------------------------------------------
// Real image: 13 AICON 14-bit targets, ids from the upstream detector (tests/data/coded_targets_real).

#[test]
fn real_aicon14_targets() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/coded_targets_real/in.jpg"
    );
    let img = image::open(path).expect("in.jpg");
    let g = GrayImageF32::from_dynamic(&img);
    let (cb, _) = aicon14();
    let expected: [(u32, f64, f64); 12] = [
        (1, 82.1, 82.8),
        (106, 149.1, 53.2),
        (107, 202.9, 52.9),
        (3, 77.1, 155.8),
        (24, 77.3, 189.5),
        (43, 140.8, 148.2),
        (44, 207.0, 133.9),
        (91, 154.1, 216.2),
        (49, 324.0, 68.0),
        (50, 385.3, 68.3),
        (70, 322.9, 193.0),
        (71, 384.6, 193.4),
    ];
    let o = DetectOptions {
        min_dot_radius_px: 2.5,
        min_contrast: 8.0,
        ..opts(cb)
    };
    let res = detect_coded_targets(&g, &o).expect("detect");
    let mut found = Vec::new();
    for d in res
        .targets
        .iter()
        .filter(|d| d.kind == DetectionKind::Coded)
    {
        let e = expected
            .iter()
            .find(|e| ((e.1 - d.x).powi(2) + (e.2 - d.y).powi(2)).sqrt() < 3.0);
        eprintln!(
            "coded id {:?} at ({:.2}, {:.2}) r {:.2} conf {:.2}: expected {:?}",
            d.id, d.x, d.y, d.radius_px, d.confidence, e
        );
        let e = e.expect("a coded detection away from any expected target");
        assert_eq!(Some(e.0), d.id, "wrong id");
        assert!(((e.1 - d.x).powi(2) + (e.2 - d.y).powi(2)).sqrt() < 1.5);
        found.push(e.0);
    }
    for r in &res.rejected {
        eprintln!("rejected ({:.1}, {:.1}) {:?}", r.x, r.y, r.reason);
    }
    found.sort_unstable();
    eprintln!("found {} of 12: {found:?}", found.len());
    assert!(found.len() >= 10, "found only {found:?}");
}

// ---------------------------------------------------------------------------------------------
// Chessboards (tests/data/opencv_calib).

fn data(rel: &str) -> String {
    format!(
        "{}/tests/data/opencv_calib/{rel}",
        env!("CARGO_MANIFEST_DIR")
    )
}

fn load_gray(path: &str) -> GrayImageF32 {
    GrayImageF32::from_dynamic(&image::open(path).unwrap_or_else(|e| panic!("{path}: {e}")))
}

/// All 13 left images: 54 corners each, in OpenCV's order, against OpenCV 4.6
/// findChessboardCorners + cornerSubPix (frozen by gen_opencv_corners.py).
#[test]
fn chessboard_left_set_matches_opencv() {
    let text = std::fs::read_to_string(data("opencv_left_corners.json")).expect("reference");
    let v: serde_json::Value = serde_json::from_str(&text).expect("json");
    let images = v["images"].as_object().expect("images");
    assert_eq!(images.len(), 13);
    let mut se = 0.0;
    let mut n = 0usize;
    let mut worst: f64 = 0.0;
    for (name, corners) in images {
        let img = load_gray(&data(&format!("stereo_chessboard_9x6/{name}")));
        let found = boresight::detect::detect_chessboard(
            &img,
            &boresight::detect::ChessboardOptions::new(9, 6),
        )
        .expect("options")
        .unwrap_or_else(|| panic!("{name}: board not found"));
        let reference: Vec<(f64, f64)> = corners
            .as_array()
            .expect("corners")
            .iter()
            .map(|p| (p[0].as_f64().expect("x"), p[1].as_f64().expect("y")))
            .collect();
        assert_eq!(found.len(), 54);
        let mut se_img = 0.0;
        for (k, (a, b)) in found.iter().zip(&reference).enumerate() {
            let d2 = (a.0 - b.0).powi(2) + (a.1 - b.1).powi(2);
            assert!(d2.sqrt() < 0.2, "{name} corner {k}: {a:?} vs OpenCV {b:?}");
            se_img += d2;
            worst = worst.max(d2.sqrt());
        }
        eprintln!("{name}: rms vs OpenCV {:.4} px", (se_img / 54.0).sqrt());
        let dets = boresight::detect::chessboard_detections(&found);
        let j = serde_json::to_value(&dets[53]).expect("json");
        assert_eq!(
            (j["id"].as_u64(), j["kind"].as_str()),
            (Some(53), Some("chessboard"))
        );
        se += se_img;
        n += 54;
    }
    let rms = (se / n as f64).sqrt();
    eprintln!("left set: {n} corners, rms difference to OpenCV cornerSubPix {rms:.4} px, worst {worst:.4} px");
    assert!(rms < 0.03, "rms {rms}");
}

fn read_opencv_corner_dat(path: &str) -> (usize, usize, Vec<(f64, f64)>) {
    let text = std::fs::read_to_string(path).expect("dat");
    let field = |k: &str| -> usize {
        text.lines()
            .find_map(|l| l.trim().strip_prefix(k))
            .and_then(|v| v.trim().parse().ok())
            .expect("field")
    };
    let (rows, cols) = (field("rows:"), field("cols:"));
    let data_start = text.find('[').expect("[") + 1;
    let data_end = text.rfind(']').expect("]");
    let vals: Vec<f64> = text[data_start..data_end]
        .split([',', ' ', '\n'])
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().parse().expect("number"))
        .collect();
    let pts = vals.chunks(2).map(|c| (c[0], c[1])).collect();
    (rows, cols, pts)
}

/// OpenCV's detector ground truth (test_chesscorners.cpp): pattern (cols, rows) of the stored
/// matrix; max |dx|,|dy| over the corners ≤ 2 px after refinement, the reversed order allowed
/// (as in OpenCV's test).
#[test]
fn chessboard_opencv_ground_truth() {
    let mut ok = 0;
    for i in 1..=9 {
        let img = load_gray(&data(&format!("cameracalibration/chess{i}.jpg")));
        let (rows, cols, truth) =
            read_opencv_corner_dat(&data(&format!("cameracalibration/chess_corners{i}.dat")));
        let found = boresight::detect::detect_chessboard(
            &img,
            &boresight::detect::ChessboardOptions::new(cols, rows),
        )
        .expect("options");
        let Some(found) = found else {
            eprintln!("chess{i}: not found ({cols}x{rows})");
            continue;
        };
        let err = |rev: bool| -> f64 {
            found
                .iter()
                .enumerate()
                .map(|(k, a)| {
                    let b = truth[if rev { truth.len() - 1 - k } else { k }];
                    (a.0 - b.0).abs().max((a.1 - b.1).abs())
                })
                .fold(0.0, f64::max)
        };
        let e = err(false).min(err(true));
        let order = if err(false) <= err(true) {
            "same order"
        } else {
            "reversed order"
        };
        eprintln!("chess{i}: {cols}x{rows} max |d| {e:.3} px ({order} as the ground truth)");
        assert!(e <= 2.0, "chess{i}: {e}");
        ok += 1;
    }
    assert_eq!(ok, 9, "boards found");
    // OpenCV's negatives: images without a 6x7 board.
    for i in 1..=3 {
        let img = load_gray(&data(&format!("cameracalibration/negative_{i}.jpg")));
        let found = boresight::detect::detect_chessboard(
            &img,
            &boresight::detect::ChessboardOptions::new(6, 7),
        )
        .expect("options");
        assert!(found.is_none(), "negative_{i}: a board was reported");
    }
}

/// A real 3000 × 2000 photo with about 100 AICON 14-bit targets (no reference upstream): the
/// image turned by 180° must give the same ids at the turned positions (a proper rotation
/// keeps the reading direction; a detector reading the ring the wrong way or guessing would
/// disagree with itself), and most targets must be found.
#[test]
fn real_photo_rotation_consistency() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/coded_targets_real/test_data_example.jpg"
    );
    let g = GrayImageF32::from_dynamic(&image::open(path).expect("image"));
    let (w, h) = (g.width(), g.height());
    let rot: Vec<f32> = g.data().iter().rev().copied().collect();
    let g180 = GrayImageF32::new(w, h, rot).expect("rotated");
    let o = DetectOptions {
        min_dot_radius_px: 2.5,
        min_contrast: 8.0,
        ..opts(CodeBook::from_family(Family::Aicon14))
    };
    let a = detect_coded_targets(&g, &o).expect("detect");
    let b = detect_coded_targets(&g180, &o).expect("detect");
    let coded = |r: &boresight::detect::DetectionResult| -> Vec<Detection> {
        r.targets
            .iter()
            .filter(|d| d.kind == DetectionKind::Coded)
            .cloned()
            .collect()
    };
    let (ca, cb) = (coded(&a), coded(&b));
    eprintln!(
        "coded {} / {} (turned), uncoded {}, rejected {}",
        ca.len(),
        cb.len(),
        a.targets.len() - ca.len(),
        a.rejected.len()
    );
    let mut matched = 0;
    let mut se = 0.0;
    for d in &ca {
        let (xr, yr) = (w as f64 - 1.0 - d.x, h as f64 - 1.0 - d.y);
        if let Some(e) = cb
            .iter()
            .find(|e| ((e.x - xr).powi(2) + (e.y - yr).powi(2)).sqrt() < 1.0)
        {
            assert_eq!(
                d.id, e.id,
                "id changed under a 180° turn at ({:.1}, {:.1})",
                d.x, d.y
            );
            matched += 1;
            se += (e.x - xr).powi(2) + (e.y - yr).powi(2);
        }
    }
    let rms = (se / matched.max(1) as f64).sqrt();
    eprintln!("matched {matched}, centre rms between the two runs {rms:.4} px");
    // 55 are decoded at the time of writing; the rest are cut by the border, have the sheet
    // edge inside their quiet zone, or are too blurred/small to read every sector.
    assert!(ca.len() >= 50, "only {} coded targets", ca.len());
    assert!(matched as f64 >= 0.9 * ca.len() as f64);
    assert!(rms < 0.05, "rms {rms}");
}

#[test]
fn image_views_and_options_are_checked() {
    use boresight::detect::{DetectError, ImageView};
    let data = [0u8, 10, 20, 99, 30, 40, 50, 99];
    let v = ImageView::U8 {
        data: &data,
        width: 3,
        height: 2,
        stride: 4,
    };
    let g = v.to_gray_f32().expect("view");
    assert_eq!(g.data(), &[0.0, 10.0, 20.0, 30.0, 40.0, 50.0]);
    // Bilinear sampling at a pixel centre and between centres (OpenCV convention).
    assert_eq!(g.sample(1.0, 0.0), Some(10.0));
    assert_eq!(g.sample(0.5, 0.5), Some(20.0));
    let short = ImageView::U16 {
        data: &[1, 2, 3],
        width: 2,
        height: 2,
        stride: 2,
    };
    assert!(matches!(
        short.to_gray_f32(),
        Err(DetectError::BadImageBuffer { len: 3, .. })
    ));
    let o = DetectOptions {
        min_dot_radius_px: f64::NAN,
        ..DetectOptions::default()
    };
    let err = detect_coded_targets(&g, &o).expect_err("NaN radius");
    assert!(err.to_string().contains("min_dot_radius_px"), "{err}");
    assert!(
        CodeBook::new("x", 12, 2.0, 3.0, &[72], 1).is_err(),
        "72 is not canonical"
    );
}

/// Degenerate inputs never panic: tiny images, flat images, pure noise (no coded target may
/// come out of noise), and boards larger than the image.
#[test]
fn degenerate_images_do_not_panic() {
    let o = opts(CodeBook::from_family(Family::Metashape12));
    for (w, h) in [(1, 1), (2, 3), (7, 5), (40, 1), (64, 64)] {
        let flat = GrayImageF32::new(w, h, vec![128.0; w * h]).expect("image");
        let r = detect_coded_targets(&flat, &o).expect("detect");
        assert!(r.targets.is_empty());
        let cb = boresight::detect::detect_chessboard(
            &flat,
            &boresight::detect::ChessboardOptions::new(9, 6),
        )
        .expect("options");
        assert!(cb.is_none());
    }
    let mut rng = Rng(12345);
    let (w, h) = (300, 200);
    let noise: Vec<f32> = (0..w * h).map(|_| (rng.next() * 255.0) as f32).collect();
    let img = GrayImageF32::new(w, h, noise).expect("image");
    let r = detect_coded_targets(&img, &o).expect("detect");
    assert!(
        r.targets.iter().all(|d| d.kind != DetectionKind::Coded),
        "{:?}",
        r.targets
    );
    let cb = boresight::detect::detect_chessboard(
        &img,
        &boresight::detect::ChessboardOptions::new(4, 3),
    )
    .expect("options");
    assert!(cb.is_none());
    assert!(boresight::detect::detect_chessboard(
        &img,
        &boresight::detect::ChessboardOptions::new(1, 3)
    )
    .is_err());
}

/// Large dots (up to the 80 px design limit): the threshold leaves the interior of big dots
/// unclassified, so their components are annuli; they must still be found and read.
#[test]
fn large_dots_are_read() {
    let (cb, codes) = aicon14();
    for (r, tilt, id) in [(40.0, 30.0, 77u32), (75.0, 0.0, 301)] {
        let size = (2.0 * 3.0 * r * 1.4) as usize;
        let c = size as f64 / 2.0 + 0.3;
        let hm = target_homography(
            2000.0,
            (c, c),
            c,
            c,
            2000.0 / r,
            f64::to_radians(tilt),
            0.4,
            1.0,
        );
        let scene = Scene {
            w: size,
            h: size,
            bg: 210.0,
            fg: 35.0,
            targets: vec![Target {
                h: hm,
                code: codes[(id - 1) as usize],
                bits: 14,
                ring: (2.0, 3.0),
            }],
            occluders: vec![],
            ramp: 0.3,
        };
        let img = render(&scene, 1.0, 2.0, id.into());
        let res = detect_coded_targets(&img, &opts(cb.clone())).expect("detect");
        let (tx, ty) = apply(&hm, 0.0, 0.0);
        let coded: Vec<&Detection> = res
            .targets
            .iter()
            .filter(|d| d.kind == DetectionKind::Coded)
            .collect();
        assert_eq!(coded.len(), 1, "r={r}: {:?}", res.targets);
        let d = coded[0];
        let err = ((d.x - tx).powi(2) + (d.y - ty).powi(2)).sqrt();
        eprintln!(
            "r={r} tilt={tilt}: id {:?} radius {:.2} error {err:.4} px",
            d.id, d.radius_px
        );
        assert_eq!(d.id, Some(id));
        assert!(err < 0.05, "r={r}: centre error {err}");
    }
}
