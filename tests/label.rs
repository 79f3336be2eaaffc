//! Tests: labelling of uncoded cage targets (`detect::label`) and ground marks in aerial
//! images (`detect::ground`), against simulator truth (the true projections of `sim::truth`
//! and the true poses of the scenarios) and synthetic poses.

use boresight::cage::{terrestrial_cage, Cage, TargetKind};
use boresight::camera::{AnyLens, LensModel, OpenCv};
use boresight::detect::batch::{DetectionOutput, ImageDetections};
use boresight::detect::ground::{
    locate_ground_marks, marks_from_cage, GroundError, GroundMarkOptions, MarkPose, MarkShape,
};
use boresight::detect::label::{
    label_uncoded, pinhole_from_exif, resect, Correspondence, LabelError, LabelOptions,
};
use boresight::detect::{
    detect_coded_targets, CodeBook, DetectOptions, Detection, DetectionKind, GrayImageF32,
};
use boresight::sim::dataset::effective_render_options;
use boresight::sim::hazards::{scenario_prints, PrintRole};
use boresight::sim::render::{render_image, Print, PrintPattern, RenderPose};
use boresight::sim::truth::image_truth;
use boresight::sim::{build_scenario, Scenario, ScenarioConfig};
use boresight::targets::Family;
use nalgebra::{Matrix3, Matrix6, Point2, Rotation3, Vector3, Vector6};

/// An OpenCV-5 lens with focal `f` px for a `w × h` image, principal point near the centre
/// shifted by `(ox, oy)` (a crop of a larger image is the same lens with a shifted principal
/// point).
fn lens(f: f64, w: u32, h: u32, ox: f64, oy: f64) -> AnyLens {
    AnyLens::OpenCv(
        OpenCv::new(
            f,
            f,
            (f64::from(w) - 1.0) / 2.0 + 3.2 - ox,
            (f64::from(h) - 1.0) / 2.0 - 2.1 - oy,
            vec![-0.08, 0.05, 1e-4, -5e-5, -0.01],
        )
        .unwrap(),
    )
}

/// A small deterministic Gaussian generator (Box–Muller on SplitMix64), independent of the
/// code under test.
struct Gauss(u64);
impl Gauss {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

fn angle_between(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    Rotation3::from_matrix_unchecked(a * b.transpose()).angle()
}

fn gray(img: &boresight::sim::render::RenderedImage) -> GrayImageF32 {
    let scale = if img.bit_depth >= 16 {
        1.0 / 257.0
    } else {
        1.0
    };
    GrayImageF32::new(
        img.width as usize,
        img.height as usize,
        img.data.iter().map(|&v| f32::from(v) * scale).collect(),
    )
    .unwrap()
}

// ---------------------------------------------------------------- resection, synthetic

fn synthetic(
    planar: bool,
    n: usize,
    noise_px: f64,
    outliers: usize,
    seed: u64,
) -> (AnyLens, Vec<Correspondence>, Matrix3<f64>, Vector3<f64>) {
    let lens = lens(1500.0, 1200, 800, 0.0, 0.0);
    let mut g = Gauss(seed);
    let r = Rotation3::from_euler_angles(0.3, -0.2, 0.7).into_inner();
    let t = Vector3::new(0.2, -0.1, 4.0);
    let mut corr = Vec::new();
    let mut label = 1;
    while corr.len() < n {
        let p = Vector3::new(
            3.0 * g.uniform() - 1.5,
            2.0 * g.uniform() - 1.0,
            if planar {
                0.0
            } else {
                1.5 * g.uniform() - 0.75
            },
        );
        let pc = r * p + t;
        let Ok(q) = lens.project(&pc) else { continue };
        if !(q.x > 0.0 && q.y > 0.0 && q.x < 1199.0 && q.y < 799.0) {
            continue;
        }
        let mut q = q + nalgebra::Vector2::new(g.normal(), g.normal()) * noise_px;
        if corr.len() < outliers {
            q.x += 40.0 + 100.0 * g.uniform();
        }
        corr.push(Correspondence {
            label,
            xyz_m: p,
            q_px: q,
        });
        label += 1;
    }
    (lens, corr, r, t)
}

#[test]
fn resection_recovers_the_pose_planar_and_3d_with_outliers() {
    for planar in [false, true] {
        for seed in 1..=4u64 {
            let (lens, corr, r, t) = synthetic(planar, 20, 0.05, 3, seed);
            // The known focal length: the pose alone (a free focal scale would trade off
            // against the distance).
            let o = LabelOptions {
                max_outlier_fraction: 0.2,
                refine_focal: false,
                ..LabelOptions::default()
            };
            let res = resect(&lens, &corr, 1442.0, &o).unwrap();
            // Precision of the geometry at 0.05 px noise (a plane seen in a narrow field
            // gives a weaker tilt).
            let k = if planar { 5.0 } else { 1.0 };
            let ang = angle_between(&res.cam_from_cage, &r);
            assert!(
                ang < 2e-4 * k,
                "planar {planar} seed {seed}: rotation off by {ang} rad"
            );
            assert!(
                (res.t_m - t).norm() < 2e-3 * k,
                "planar {planar} seed {seed}: translation off by {} m",
                (res.t_m - t).norm()
            );
            let mut out = res.outliers.clone();
            out.sort_unstable();
            assert_eq!(out, vec![1, 2, 3], "planar {planar} seed {seed}");
            assert!(res.rms_px < 0.15, "rms {}", res.rms_px);
            assert_eq!(res.focal_scale, 1.0);
            // With the focal scale free: still close, the scale near 1 (weaker: focal
            // length, distance and tilt trade off).
            let free = LabelOptions {
                refine_focal: true,
                ..o.clone()
            };
            let free = resect(&lens, &corr, 1442.0, &free).unwrap();
            assert!(
                (free.focal_scale - 1.0).abs() < 3e-3,
                "scale {}",
                free.focal_scale
            );
            assert!((free.t_m - t).norm() < 1e-2 * k);
            assert!(angle_between(&free.cam_from_cage, &r) < 5e-4 * k);
        }
    }
}

#[test]
fn resection_absorbs_a_wrong_focal_length_or_refuses() {
    // The measurements come from focal 1500 px; the camera given says 1800 px (20 % off).
    let (_, corr, r, t) = synthetic(false, 24, 0.05, 0, 7);
    let wrong = lens(1800.0, 1200, 800, 0.0, 0.0);
    let res = resect(&wrong, &corr, 1442.0, &LabelOptions::default()).unwrap();
    assert!(
        (res.focal_scale - 1500.0 / 1800.0).abs() < 2e-3,
        "focal scale {}",
        res.focal_scale
    );
    assert!(angle_between(&res.cam_from_cage, &r) < 1e-3);
    assert!((res.t_m - t).norm() < 0.01);
    // Without the focal refinement the pose cannot explain the 3-D points: a clear error,
    // or an honest (large) residual.
    let fixed = LabelOptions {
        refine_focal: false,
        ransac_threshold_px: Some(3.0),
        ..LabelOptions::default()
    };
    match resect(&wrong, &corr, 1442.0, &fixed) {
        Err(e @ (LabelError::TooManyOutliers { .. } | LabelError::ResectionFailed { .. })) => {
            assert!(!e.to_string().is_empty());
        }
        Ok(res) => assert!(res.rms_px > 0.3, "rms {}", res.rms_px),
        Err(e) => panic!("unexpected error {e}"),
    }
}

#[test]
fn resection_input_errors_are_clear() {
    let (lens, corr, _, _) = synthetic(false, 5, 0.0, 0, 3);
    let e = resect(&lens, &corr, 1442.0, &LabelOptions::default()).unwrap_err();
    assert_eq!(
        e,
        LabelError::TooFewCoded {
            found: 5,
            needed: 6
        }
    );
    assert!(e.to_string().contains("only 5 coded targets"), "{e}");
    let bad = LabelOptions {
        tolerance_px: Some(-1.0),
        ..LabelOptions::default()
    };
    assert!(matches!(
        resect(&lens, &corr, 1442.0, &bad),
        Err(LabelError::BadOption {
            key: "tolerance_px",
            ..
        })
    ));
    // All points on one line: no pose.
    let line: Vec<Correspondence> = (0..8)
        .map(|k| Correspondence {
            label: k + 1,
            xyz_m: Vector3::new(f64::from(k) * 0.1, 0.0, 0.0),
            q_px: Point2::new(600.0 + f64::from(k) * 10.0, 400.0),
        })
        .collect();
    assert!(matches!(
        resect(&lens, &line, 1442.0, &LabelOptions::default()),
        Err(LabelError::ResectionFailed { .. })
    ));
    assert!(pinhole_from_exif(None, (36.0, 24.0), 600, 400).is_err());
    assert!(pinhole_from_exif(Some(35.0), (0.0, 24.0), 600, 400).is_err());
    let p = pinhole_from_exif(Some(35.0), (36.0, 24.0), 6000, 4000).unwrap();
    let q = p.project(&Vector3::new(0.1, 0.0, 1.0)).unwrap();
    assert!((q.x - (2999.5 + 0.1 * 35.0 * 6000.0 / 36.0)).abs() < 1e-9);
}

// ---------------------------------------------------------------- terrestrial scenes

const W: u32 = 1200;
const H: u32 = 800;
const F: f64 = 1000.0;

/// The shipped terrestrial cage with 2 cm dots (≈ 4–5 px at 4 m in a 1200 × 800 image).
fn big_dot_cage() -> Cage {
    let mut c = terrestrial_cage();
    c.dot_radius_m = 0.02;
    for t in &mut c.targets {
        t.dot_radius_m = 0.02;
    }
    c
}

fn terrestrial(seed: u64, distractors: bool) -> Scenario<AnyLens> {
    let mut c = ScenarioConfig::terrestrial(lens(F, W, H, 0.0, 0.0), W, H);
    c.cage = big_dot_cage();
    c.seed = seed;
    c.max_images = Some(8);
    c.render.edge_subsamples = 6;
    // Targets on white boards: the carrier (quiet-zone) edge of the prints is invisible.
    c.render.background = c.render.light;
    c.hazards.distractors = distractors;
    build_scenario(c).unwrap()
}

struct Scene {
    dets: Vec<Detection>,
    truth: boresight::sim::truth::ImageTruth,
}

fn scene(s: &Scenario<AnyLens>, prints: &[(Print, PrintRole)], i: usize) -> Scene {
    let pose = s.camera_pose(i).unwrap();
    let only: Vec<Print> = prints.iter().map(|(p, _)| *p).collect();
    let img = render_image(
        &s.config.lens,
        W,
        H,
        &RenderPose {
            cam_from_world: pose.cam_from_world,
            centre_world_m: pose.centre_world_m,
        },
        &only,
        &effective_render_options(s),
        [0.0, 0.0],
        s.config.seed,
        i as u64 + 1,
    );
    let o = DetectOptions {
        codebook: Some(CodeBook::from_family(Family::Metashape12)),
        ..DetectOptions::default()
    };
    let dets = detect_coded_targets(&gray(&img), &o).unwrap().targets;
    Scene {
        dets,
        truth: image_truth(s, prints, i).unwrap(),
    }
}

#[derive(Default, Debug)]
struct Tally {
    images: usize,
    visible: usize,
    visible_detected: usize,
    labelled: usize,
    distractors: usize,
}

/// Checks one labelled image against the truth; returns the counts.
fn check_labels(
    sc: &Scene,
    dets: &[Detection],
    rep: &boresight::detect::label::LabelReport,
    cage: &Cage,
    t: &mut Tally,
    strict: bool,
) {
    let truth_of = |l: u32| sc.truth.targets.iter().find(|x| x.id == Some(l));
    let near = |d: &Detection, x: f64, y: f64, r: f64| (d.x - x).hypot(d.y - y) <= r;
    let uncoded_label = |l: u32| {
        cage.target(l)
            .is_some_and(|c| matches!(c.kind, TargetKind::Uncoded))
    };
    t.images += 1;
    // 1. Zero wrong labels: every labelled dot is at the truth of its label.
    for d in dets.iter().filter(|d| d.kind == DetectionKind::Uncoded) {
        if let Some(l) = d.id {
            assert!(
                uncoded_label(l),
                "{}: label {l} is not an uncoded cage target",
                sc.truth.name
            );
            let tt =
                truth_of(l).unwrap_or_else(|| panic!("{}: label {l} not in view", sc.truth.name));
            assert!(
                near(d, tt.x, tt.y, 1.0),
                "{}: dot at ({:.2}, {:.2}) labelled {l}, whose truth is ({:.2}, {:.2})",
                sc.truth.name,
                d.x,
                d.y,
                tt.x,
                tt.y
            );
            t.labelled += 1;
        }
    }
    assert_eq!(
        rep.labelled,
        dets.iter()
            .filter(|d| d.kind == DetectionKind::Uncoded && d.id.is_some())
            .count()
    );
    for tt in &sc.truth.targets {
        let Some(l) = tt.id else { continue };
        if !uncoded_label(l) {
            continue;
        }
        let inside = tt.x > tt.radius_px + 2.0
            && tt.y > tt.radius_px + 2.0
            && tt.x < f64::from(W) - 3.0 - tt.radius_px
            && tt.y < f64::from(H) - 3.0 - tt.radius_px;
        let detected = dets
            .iter()
            .find(|d| d.kind == DetectionKind::Uncoded && near(d, tt.x, tt.y, 1.0));
        let fully_visible = !tt.cut_by_border && !tt.occluded && inside;
        if fully_visible {
            t.visible += 1;
        }
        let ambiguous = rep.ambiguous.iter().any(|a| a.label == l);
        let unseen = rep.unseen.iter().any(|a| a.label == l);
        match detected {
            // 2. Every fully visible, detected dot has its true label.
            Some(d) if fully_visible && strict => {
                t.visible_detected += 1;
                assert_eq!(
                    d.id,
                    Some(l),
                    "{}: dot of {l} at ({:.1}, {:.1}) not labelled (ambiguous {ambiguous})",
                    sc.truth.name,
                    tt.x,
                    tt.y
                );
                assert!(!unseen);
            }
            Some(_) if strict => assert!(
                !unseen,
                "{}: {l} was detected but is listed unseen",
                sc.truth.name
            ),
            // 3. A target inside the image that was not detected is unseen (or ambiguous).
            None if strict && inside && tt.viewing_angle_deg < 80.0 => assert!(
                unseen || ambiguous,
                "{}: {l} at ({:.1}, {:.1}) not detected and not listed unseen",
                sc.truth.name,
                tt.x,
                tt.y
            ),
            _ => {}
        }
    }
    // 4. Unseen targets were really not detected; unlabelled dots are not labelled.
    for u in rep.unseen.iter().filter(|_| strict) {
        assert!(uncoded_label(u.label));
        if let Some(tt) = truth_of(u.label) {
            assert!(
                !dets
                    .iter()
                    .any(|d| d.kind == DetectionKind::Uncoded && near(d, tt.x, tt.y, 1.0)),
                "{}: {} listed unseen but its dot was detected",
                sc.truth.name,
                u.label
            );
            assert!(
                (u.x - tt.x).hypot(u.y - tt.y) < 1.0,
                "prediction of {} off",
                u.label
            );
        }
    }
    // 5. Distractor dots (plain circles that are not in the cage) never get a label.
    for dd in sc
        .truth
        .distractors
        .iter()
        .filter(|d| d.kind == "plain_circle")
    {
        for d in dets.iter().filter(|d| near(d, dd.x, dd.y, 2.0)) {
            assert_eq!(
                d.id, None,
                "{}: distractor at ({:.1}, {:.1}) labelled",
                sc.truth.name, dd.x, dd.y
            );
            t.distractors += 1;
        }
    }
    for u in &rep.unlabelled {
        let d = &dets[u.index];
        assert_eq!((d.kind, d.id), (DetectionKind::Uncoded, None));
        assert_eq!((d.x, d.y), (u.x, u.y));
    }
    assert_eq!(
        rep.unlabelled.len() + rep.labelled,
        dets.iter()
            .filter(|d| d.kind == DetectionKind::Uncoded)
            .count()
    );
}

#[test]
fn terrestrial_scenes_uncoded_dots_get_their_true_labels() {
    let mut tally = Tally::default();
    for seed in [3u64, 11] {
        let s = terrestrial(seed, seed == 11);
        let prints = scenario_prints(&s);
        for i in [0usize, 3, 5] {
            let sc = scene(&s, &prints, i);
            let mut dets = sc.dets.clone();
            let rep = label_uncoded(
                &mut dets,
                &s.config.cage,
                &s.config.lens,
                W,
                H,
                &LabelOptions::default(),
            )
            .unwrap_or_else(|e| panic!("seed {seed} image {i}: {e}"));
            eprintln!(
                "seed {seed} img {i}: coded {} inl {} rms {:.3} s {:.5} labelled {} unlabelled {} unseen {} ambiguous {}",
                rep.coded_found, rep.coded_inliers, rep.rms_px, rep.focal_scale, rep.labelled,
                rep.unlabelled.len(), rep.unseen.len(), rep.ambiguous.len()
            );
            assert!(rep.rms_px < 0.3, "rms {}", rep.rms_px);
            check_labels(&sc, &dets, &rep, &s.config.cage, &mut tally, true);
        }
    }
    eprintln!("{tally:?}");
    // The detector must find most dots, or the checks above say little (it rejects some
    // dots next to rods and frame parts, `QuietZoneNotClean`).
    assert!(
        tally.visible_detected as f64 >= 0.75 * tally.visible as f64,
        "{tally:?}"
    );
    assert!(tally.labelled >= 250 && tally.distractors >= 1, "{tally:?}");
}

#[test]
fn terrestrial_wrong_focal_length_never_gives_wrong_labels() {
    let s = terrestrial(5, false);
    let prints = scenario_prints(&s);
    // The camera says focal 1200 px; the truth is 1000 px (20 % off).
    let wrong = lens(1.2 * F, W, H, 0.0, 0.0);
    let mut tally = Tally::default();
    let mut refused = 0;
    for i in [1usize, 4] {
        let sc = scene(&s, &prints, i);
        // With the focal scale refined (default): labelling works as with the true camera.
        let mut dets = sc.dets.clone();
        let rep = label_uncoded(
            &mut dets,
            &s.config.cage,
            &wrong,
            W,
            H,
            &LabelOptions::default(),
        )
        .unwrap_or_else(|e| panic!("image {i}: {e}"));
        assert!(
            (rep.focal_scale - 1.0 / 1.2).abs() < 0.01,
            "scale {}",
            rep.focal_scale
        );
        check_labels(&sc, &dets, &rep, &s.config.cage, &mut tally, true);
        // With the focal length held: a clear error, or labels that are all right.
        let held = LabelOptions {
            refine_focal: false,
            ..LabelOptions::default()
        };
        let mut dets = sc.dets.clone();
        match label_uncoded(&mut dets, &s.config.cage, &wrong, W, H, &held) {
            Ok(rep) => check_labels(
                &sc,
                &dets,
                &rep,
                &s.config.cage,
                &mut Tally::default(),
                false,
            ),
            Err(e) => {
                assert!(dets
                    .iter()
                    .all(|d| d.kind != DetectionKind::Uncoded || d.id.is_none()));
                assert!(
                    e.to_string().contains("camera") || e.to_string().contains("resection"),
                    "{e}"
                );
                refused += 1;
            }
        }
    }
    eprintln!("{tally:?}, refused {refused}");
    assert!(tally.labelled >= 60, "{tally:?}");
}

// ---------------------------------------------------------------- ground marks

const AW: u32 = 6000;
const AH: u32 = 4000;
const AF: f64 = 6000.0;
const CROP: u32 = 96;

fn airborne(seed: u64) -> Scenario<AnyLens> {
    let mut c = ScenarioConfig::airborne(lens(AF, AW, AH, 0.0, 0.0), AW, AH);
    c.seed = seed;
    c.max_images = Some(60);
    build_scenario(c).unwrap()
}

/// (exposure, mark label, true image position in the full image) of marks well inside.
fn visible_marks(s: &Scenario<AnyLens>, n: usize) -> Vec<(usize, u32, Point2<f64>)> {
    let mut out = Vec::new();
    for i in 0..s.exposures.len() {
        let pose = s.camera_pose(i).unwrap();
        for t in &s.config.cage.targets {
            let pc = pose.to_cam(&s.world_from_cage(&t.xyz_m));
            let Ok(q) = s.config.lens.project(&pc) else {
                continue;
            };
            // Not a fold-over of the distortion far outside the field of view (the image
            // corners are at a normalised radius of 0.6).
            if pc.z > 0.0
                && (pc.x / pc.z).hypot(pc.y / pc.z) < 1.0
                && q.x > 100.0
                && q.y > 100.0
                && q.x < f64::from(AW) - 100.0
                && q.y < f64::from(AH) - 100.0
            {
                out.push((i, t.label, q));
                if out.len() == n {
                    return out;
                }
            }
        }
    }
    out
}

/// POS-level error: centre σ 3 cm per axis, attitude σ 0.005° per axis.
fn perturbed(pose: &boresight::sim::scenario::CamPose, g: &mut Gauss) -> MarkPose {
    let dc = Vector3::new(g.normal(), g.normal(), g.normal()) * 0.03;
    let dth = Vector3::new(g.normal(), g.normal(), g.normal()) * 0.005f64.to_radians();
    // map_from_cam' = exp([δθ]×)·map_from_cam.
    let map_from_cam = Rotation3::new(dth).into_inner() * pose.cam_from_world.transpose();
    MarkPose {
        cam_from_world: map_from_cam.transpose(),
        centre_map_m: pose.centre_world_m + dc,
        covariance: None,
    }
}

fn ground_mark_errors(cross: bool, seed: u64, with_covariance: bool) -> Vec<(f64, f64)> {
    let s = airborne(seed);
    let mut prints = scenario_prints(&s);
    if cross {
        for (p, role) in &mut prints {
            if let (PrintRole::Target(_), PrintPattern::Target(t)) = (*role, p.pattern) {
                p.pattern = PrintPattern::Cross {
                    half_length_m: t.dot_radius,
                    half_width_m: 0.25 * t.dot_radius,
                };
            }
        }
    }
    let only: Vec<Print> = prints.iter().map(|(p, _)| *p).collect();
    let marks = marks_from_cage(&s.config.cage, cross.then_some(0.25));
    let mut g = Gauss(seed * 77 + 5);
    let mut errors = Vec::new();
    for (i, label, q) in visible_marks(&s, 8) {
        let pose = s.camera_pose(i).unwrap();
        // Render only a crop around the mark: the same lens with a shifted principal point.
        let (ox, oy) = (
            (q.x.round() - f64::from(CROP / 2)),
            (q.y.round() - f64::from(CROP / 2)),
        );
        let crop = lens(AF, AW, AH, ox, oy);
        let img = render_image(
            &crop,
            CROP,
            CROP,
            &RenderPose {
                cam_from_world: pose.cam_from_world,
                centre_world_m: pose.centre_world_m,
            },
            &only,
            &effective_render_options(&s),
            [0.0, 0.0],
            seed,
            i as u64 + 1,
        );
        let mut mp = perturbed(&pose, &mut g);
        if with_covariance {
            let (p2, a2) = (0.03f64.powi(2), 0.005f64.to_radians().powi(2));
            mp.covariance = Some(Matrix6::from_diagonal(&Vector6::new(
                p2, p2, p2, a2, a2, a2,
            )));
        }
        let m = locate_ground_marks(
            &gray(&img),
            &crop,
            &mp,
            &marks,
            &GroundMarkOptions::default(),
        )
        .unwrap();
        let got = m
            .iter()
            .find(|m| m.label == label)
            .unwrap_or_else(|| panic!("mark {label} not predicted"));
        let d = got
            .detection
            .as_ref()
            .unwrap_or_else(|| panic!("image {i} mark {label}: {:?}", got.reason));
        assert_eq!((d.kind, d.id), (DetectionKind::Groundmark, Some(label)));
        let truth = crop
            .project(&pose.to_cam(&s.world_from_cage(&s.config.cage.target(label).unwrap().xyz_m)))
            .unwrap();
        let e = (Point2::new(d.x, d.y) - truth).norm();
        eprintln!("cross {cross} img {i} mark {label}: r {:.2} px err {e:.4} px sigma {:.4} search {:.1} pred off {:.2}", d.radius_px, d.sigma_px, got.search_radius_px, (Point2::new(got.predicted_x, got.predicted_y) - truth).norm());
        errors.push((e, d.radius_px));
    }
    assert!(errors.len() >= 6, "only {} marks in view", errors.len());
    errors
}

#[test]
fn ground_marks_circles_subpixel_from_pos_level_poses() {
    let mut all = Vec::new();
    for (seed, cov) in [(1u64, false), (2, true)] {
        all.extend(ground_mark_errors(false, seed, cov));
    }
    let rms = (all.iter().map(|e| e.0 * e.0).sum::<f64>() / all.len() as f64).sqrt();
    let max = all.iter().map(|e| e.0).fold(0.0, f64::max);
    eprintln!(
        "circles: rms {rms:.4} px, max {max:.4} px over {}",
        all.len()
    );
    assert!(rms < 0.04 && max < 0.08, "rms {rms}, max {max}");
}

#[test]
fn ground_marks_crosses_subpixel_from_pos_level_poses() {
    let mut all = Vec::new();
    for (seed, cov) in [(3u64, true), (4, false)] {
        all.extend(ground_mark_errors(true, seed, cov));
    }
    let rms = (all.iter().map(|e| e.0 * e.0).sum::<f64>() / all.len() as f64).sqrt();
    let max = all.iter().map(|e| e.0).fold(0.0, f64::max);
    eprintln!(
        "crosses: rms {rms:.4} px, max {max:.4} px over {}",
        all.len()
    );
    assert!(rms < 0.05 && max < 0.1, "rms {rms}, max {max}");
}

#[test]
fn ground_marks_bad_input_gives_clear_errors() {
    let lens = lens(AF, 200, 200, 0.0, 0.0);
    let img = GrayImageF32::new(200, 200, vec![200.0; 200 * 200]).unwrap();
    let pose = MarkPose {
        cam_from_world: Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0),
        centre_map_m: Vector3::new(0.0, 0.0, 500.0),
        covariance: None,
    };
    let mark = |shape| boresight::detect::ground::GroundMark {
        label: 7,
        xyz_map_m: Vector3::zeros(),
        normal: Vector3::z(),
        shape,
    };
    let o = GroundMarkOptions::default();
    // A flat image: the mark is not found, with a reason (no panic, no error).
    let m = locate_ground_marks(
        &img,
        &lens,
        &pose,
        &[mark(MarkShape::Circle { radius_m: 0.4 })],
        &o,
    )
    .unwrap();
    assert_eq!(m.len(), 1);
    assert!(m[0].detection.is_none());
    assert!(
        m[0].reason.as_deref().unwrap().contains("contrast"),
        "{:?}",
        m[0].reason
    );
    let err = |shape, pose: &MarkPose, o: &GroundMarkOptions| {
        locate_ground_marks(&img, &lens, pose, &[mark(shape)], o).unwrap_err()
    };
    let circle = MarkShape::Circle { radius_m: 0.4 };
    let e = err(MarkShape::Circle { radius_m: 0.0 }, &pose, &o);
    assert!(matches!(e, GroundError::BadMark { label: 7, .. }), "{e}");
    let e = err(
        MarkShape::Cross {
            half_length_m: 0.1,
            half_width_m: 0.2,
        },
        &pose,
        &o,
    );
    assert!(e.to_string().contains("ground mark 7"), "{e}");
    let mut bad = pose;
    bad.centre_map_m.x = f64::NAN;
    assert!(matches!(err(circle, &bad, &o), GroundError::BadPose { .. }));
    let mut bad = pose;
    bad.cam_from_world[(0, 0)] = 2.0;
    assert!(err(circle, &bad, &o).to_string().contains("not a rotation"));
    let bad_o = GroundMarkOptions {
        search_radius_px: Some(-3.0),
        ..o.clone()
    };
    assert!(matches!(
        err(circle, &pose, &bad_o),
        GroundError::BadOption {
            key: "search_radius_px",
            ..
        }
    ));
    let mut m = mark(circle);
    m.normal = Vector3::zeros();
    assert!(locate_ground_marks(&img, &lens, &pose, &[m], &o).is_err());
    // Pose files: a rotation that is not one, negative σ, and a good one read back.
    use boresight::detect::ground::parse_poses;
    let path = std::path::Path::new("poses.json");
    let e = parse_poses(
        r#"{"images": [{"name": "a.png", "cam_from_world": {"rotation": [[1,0,0],[0,1,0],[0,0,2]], "translation": [0,0,0]}}]}"#,
        path,
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("images[0] (a.png)") && e.to_string().contains("not a rotation"),
        "{e}"
    );
    let e = parse_poses(
        r#"{"images": [{"name": "a.png", "cam_from_world": {"rotation": [[1,0,0],[0,1,0],[0,0,1]], "translation": [0,0,0]}, "sigma_position_m": -1}]}"#,
        path,
    )
    .unwrap_err();
    assert!(e.to_string().contains("sigma"), "{e}");
    let ok = parse_poses(
        r#"{"images": [{"name": "b.png", "cam_from_world": {"rotation": [[1,0,0],[0,-1,0],[0,0,-1]], "translation": [1,2,500]}, "sigma_angle_deg": 0.01, "extra": 1}]}"#,
        path,
    )
    .unwrap();
    assert_eq!(ok[0].0, "b.png");
    // centre = −Rᵀ·t.
    assert!((ok[0].1.centre_map_m - Vector3::new(-1.0, 2.0, 500.0)).norm() < 1e-12);
    let cov = ok[0].1.covariance.unwrap();
    assert!((cov[(3, 3)] - 0.01f64.to_radians().powi(2)).abs() < 1e-20);
    assert!(
        (cov[(0, 0)] - 0.01).abs() < 1e-15,
        "default position σ 0.1 m"
    );
}

#[test]
fn labelling_and_ground_marks_extend_the_json_contract() {
    let s = terrestrial(3, false);
    let prints = scenario_prints(&s);
    let sc = scene(&s, &prints, 3);
    let mut dets = sc.dets.clone();
    let rep = label_uncoded(
        &mut dets,
        &s.config.cage,
        &s.config.lens,
        W,
        H,
        &LabelOptions::default(),
    )
    .unwrap();
    let img = ImageDetections {
        path: "img_0004.png".into(),
        width: Some(W),
        height: Some(H),
        targets: dets,
        labelling: Some(rep),
        ..ImageDetections::default()
    };
    let out = DetectionOutput { images: vec![img] };
    let json = out.to_json().unwrap();
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let t = v["images"][0]["targets"].as_array().unwrap();
    assert!(t
        .iter()
        .any(|d| d["kind"] == "uncoded" && d["id"].as_u64().is_some_and(|i| i > 1000)));
    let l = &v["images"][0]["labelling"];
    assert!(l["unseen"].as_array().is_some() && l["unlabelled"].as_array().is_some());
    assert!(l["rms_px"].as_f64().unwrap() < 0.3);
    assert_eq!(l["cage"], "terrestrial-cage");
    let back = DetectionOutput::from_json(&json, std::path::Path::new("x.json")).unwrap();
    assert_eq!(back, out);
    // An output of before the extension (no `labelling`) still reads.
    let old = r#"{"images":[{"path":"a.png","width":10,"height":10,"exif":{},"targets":[]}]}"#;
    let o = DetectionOutput::from_json(old, std::path::Path::new("old.json")).unwrap();
    assert!(o.images[0].labelling.is_none());
    assert!(!DetectionOutput {
        images: o.images.clone()
    }
    .to_json()
    .unwrap()
    .contains("labelling"));
    // Ground marks are written as kind "groundmark".
    let g = serde_json::to_value(DetectionKind::Groundmark).unwrap();
    assert_eq!(g, "groundmark");
}

// ---------------------------------------------------------------- command line

use super::cli_util::run_detect as detect_cli;

fn write_camera_yaml(path: &std::path::Path, lens: &AnyLens, w: u32, h: u32) {
    use boresight::camera::io::{write_camera, CameraFormat, WriteOptions};
    let cam = boresight::camera::Camera {
        lens: lens.clone(),
        width_px: w,
        height_px: h,
    };
    let text = write_camera(&cam, CameraFormat::OpenCvYaml, &WriteOptions::default())
        .unwrap()
        .text;
    std::fs::write(path, text).unwrap();
}

#[test]
fn cli_labels_dots_from_a_cage() {
    let dir = tempfile::tempdir().unwrap();
    let s = terrestrial(3, false);
    let prints = scenario_prints(&s);
    let i = 3;
    let pose = s.camera_pose(i).unwrap();
    let only: Vec<Print> = prints.iter().map(|(p, _)| *p).collect();
    let img = render_image(
        &s.config.lens,
        W,
        H,
        &RenderPose {
            cam_from_world: pose.cam_from_world,
            centre_world_m: pose.centre_world_m,
        },
        &only,
        &effective_render_options(&s),
        [0.0, 0.0],
        s.config.seed,
        i as u64 + 1,
    );
    let png = dir.path().join("img_0004.png");
    std::fs::write(
        &png,
        boresight::sim::dataset::encode_png(&img, Vec::new()).unwrap(),
    )
    .unwrap();
    let cage = dir.path().join("cage.toml");
    boresight::cage::write_cage(&s.config.cage, &cage, false).unwrap();
    let cam = dir.path().join("cam.yaml");
    write_camera_yaml(&cam, &s.config.lens, W, H);
    let out = dir.path().join("out.json");
    let p = |x: &std::path::Path| x.to_str().unwrap().to_string();
    let o = detect_cli(&[
        &p(&png),
        "--cage",
        &p(&cage),
        "--camera",
        &p(&cam),
        "--out",
        &p(&out),
    ]);
    assert!(o.status.success());
    let res = DetectionOutput::read(&out).unwrap();
    let im = &res.images[0];
    let rep = im.labelling.as_ref().unwrap();
    assert!(rep.error.is_none(), "{:?}", rep.error);
    // The same as the library on the same pixels, and right against the truth.
    let sc = Scene {
        dets: im
            .targets
            .iter()
            .cloned()
            .map(|mut d| {
                if d.kind == DetectionKind::Uncoded {
                    d.id = None;
                }
                d
            })
            .collect(),
        truth: image_truth(&s, &prints, i).unwrap(),
    };
    let mut dets = sc.dets.clone();
    let lib = label_uncoded(
        &mut dets,
        &s.config.cage,
        &s.config.lens,
        W,
        H,
        &LabelOptions::default(),
    )
    .unwrap();
    assert_eq!(dets, im.targets);
    assert_eq!(lib.unseen, rep.unseen);
    let mut tally = Tally::default();
    check_labels(&sc, &im.targets, rep, &s.config.cage, &mut tally, true);
    assert!(tally.labelled >= 40, "{tally:?}");
    // No camera file: a pinhole camera from the EXIF focal length and the sensor size (true
    // focal length 1000 px = 20 mm on a 24 mm wide sensor, but no distortion, which reaches
    // ~30 px in the corners): labels that are right, or a clear refusal.
    let exif = boresight::sim::exif::exif_bytes("2026:02:03 10:00:00", "125", "sim", Some(20.0));
    let png_exif = dir.path().join("exif.png");
    std::fs::write(
        &png_exif,
        boresight::sim::dataset::encode_png(&img, exif).unwrap(),
    )
    .unwrap();
    let out_exif = dir.path().join("exif.json");
    let o = detect_cli(&[
        &p(&png_exif),
        "--cage",
        &p(&cage),
        "--sensor-size-mm",
        "24x16",
        "--out",
        &p(&out_exif),
    ]);
    assert!(o.status.success());
    let res = DetectionOutput::read(&out_exif).unwrap();
    let im = &res.images[0];
    assert_eq!(im.exif.focal_length_mm, Some(20.0));
    let rep = im.labelling.as_ref().unwrap();
    match &rep.error {
        None => check_labels(
            &sc,
            &im.targets,
            rep,
            &s.config.cage,
            &mut Tally::default(),
            false,
        ),
        Some(e) => assert!(e.contains("camera") || e.contains("resection"), "{e}"),
    }
    eprintln!(
        "EXIF pinhole: labelled {}, rms {:.2} px, error {:?}",
        rep.labelled, rep.rms_px, rep.error
    );
    // A camera of another size: the image is detected, not labelled, and says why.
    let cam2 = dir.path().join("cam2.yaml");
    write_camera_yaml(&cam2, &s.config.lens, 600, 400);
    let out2 = dir.path().join("out2.json");
    let o = detect_cli(&[
        &p(&png),
        "--cage",
        &p(&cage),
        "--camera",
        &p(&cam2),
        "--out",
        &p(&out2),
    ]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not labelled"));
    let res = DetectionOutput::read(&out2).unwrap();
    let e = res.images[0]
        .labelling
        .as_ref()
        .unwrap()
        .error
        .clone()
        .unwrap();
    assert!(e.contains("camera is 600x400"), "{e}");
    assert!(res.images[0]
        .targets
        .iter()
        .all(|d| d.kind != DetectionKind::Uncoded || d.id.is_none()));
    // Usage errors.
    let o = detect_cli(&[
        &p(&png),
        "--cage",
        &p(&cage),
        "--out",
        &p(&dir.path().join("o3.json")),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--camera"));
    std::fs::write(
        dir.path().join("bad.toml"),
        "format = \"boresight-cage\"\nversion = 7\n",
    )
    .unwrap();
    let o = detect_cli(&[
        &p(&png),
        "--cage",
        &p(&dir.path().join("bad.toml")),
        "--camera",
        &p(&cam),
        "--out",
        &p(&dir.path().join("o4.json")),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("bad.toml"));
}

#[test]
fn cli_measures_ground_marks_from_a_pose_file() {
    let dir = tempfile::tempdir().unwrap();
    let s = airborne(9);
    let prints = scenario_prints(&s);
    let only: Vec<Print> = prints.iter().map(|(p, _)| *p).collect();
    let p = |x: &std::path::Path| x.to_str().unwrap().to_string();
    let mut g = Gauss(99);
    let mut poses = Vec::new();
    let mut images = Vec::new();
    let mut truth = Vec::new();
    let marks = visible_marks(&s, 1);
    // One image: a crop around the first mark, measured with the crop's camera (a camera
    // file of the crop size with the shifted principal point).
    let (_, _, q0) = marks[0];
    let (ox, oy) = (
        q0.x.round() - f64::from(CROP / 2),
        q0.y.round() - f64::from(CROP / 2),
    );
    let crop = lens(AF, AW, AH, ox, oy);
    for (k, &(i, label, _)) in marks.iter().enumerate().take(1) {
        let pose = s.camera_pose(i).unwrap();
        let img = render_image(
            &crop,
            CROP,
            CROP,
            &RenderPose {
                cam_from_world: pose.cam_from_world,
                centre_world_m: pose.centre_world_m,
            },
            &only,
            &effective_render_options(&s),
            [0.0, 0.0],
            9,
            k as u64 + 1,
        );
        let name = format!("mark_{k}.png");
        std::fs::write(
            dir.path().join(&name),
            boresight::sim::dataset::encode_png(&img, Vec::new()).unwrap(),
        )
        .unwrap();
        let mp = perturbed(&pose, &mut g);
        let t = -(mp.cam_from_world * mp.centre_map_m);
        let rows: Vec<Vec<f64>> = (0..3)
            .map(|r| (0..3).map(|c| mp.cam_from_world[(r, c)]).collect())
            .collect();
        poses.push(serde_json::json!({"name": name, "cam_from_world": {"rotation": rows, "translation": [t.x, t.y, t.z]}, "sigma_position_m": 0.03, "sigma_angle_deg": 0.005}));
        images.push(p(&dir.path().join(&name)));
        truth.push((
            label,
            crop.project(&pose.to_cam(&s.config.cage.target(label).unwrap().xyz_m))
                .unwrap(),
        ));
    }
    let poses_path = dir.path().join("poses.json");
    std::fs::write(
        &poses_path,
        serde_json::json!({"images": poses}).to_string(),
    )
    .unwrap();
    let field = dir.path().join("field.toml");
    boresight::cage::write_cage(&s.config.cage, &field, false).unwrap();
    let cam = dir.path().join("cam.yaml");
    write_camera_yaml(&cam, &crop, CROP, CROP);
    let out = dir.path().join("marks.json");
    let mut args: Vec<String> = images.clone();
    for a in [
        "--marks",
        &p(&field),
        "--poses",
        &p(&poses_path),
        "--camera",
        &p(&cam),
        "--out",
        &p(&out),
    ] {
        args.push(a.to_string());
    }
    let argv: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = detect_cli(&argv);
    assert!(o.status.success());
    let res = DetectionOutput::read(&out).unwrap();
    assert_eq!(res.images.len(), truth.len());
    for (im, (label, q)) in res.images.iter().zip(&truth) {
        let gm = im.ground_marks.as_ref().unwrap();
        assert!(gm.error.is_none() && gm.found >= 1, "{gm:?}");
        let d = im
            .targets
            .iter()
            .find(|d| d.kind == DetectionKind::Groundmark && d.id == Some(*label))
            .unwrap();
        let e = (d.x - q.x).hypot(d.y - q.y);
        assert!(e < 0.06, "{}: mark {label} off by {e} px", im.path);
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(v["images"][0]["targets"][0]["kind"], "groundmark");
    // A pose file without this image, and a corrupt pose file.
    std::fs::write(&poses_path, r#"{"images": []}"#).unwrap();
    let out2 = dir.path().join("m2.json");
    let o = detect_cli(&[
        &images[0],
        "--marks",
        &p(&field),
        "--poses",
        &p(&poses_path),
        "--camera",
        &p(&cam),
        "--out",
        &p(&out2),
    ]);
    assert!(o.status.success());
    let res = DetectionOutput::read(&out2).unwrap();
    assert!(res.images[0]
        .ground_marks
        .as_ref()
        .unwrap()
        .error
        .as_ref()
        .unwrap()
        .contains("no pose"));
    std::fs::write(&poses_path, "{\"images\": [{\"name\": 3}]}").unwrap();
    let o = detect_cli(&[
        &images[0],
        "--marks",
        &p(&field),
        "--poses",
        &p(&poses_path),
        "--camera",
        &p(&cam),
        "--out",
        &p(&dir.path().join("m3.json")),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("poses.json:1:"));
}

#[test]
fn ambiguous_missing_and_foreign_dots_are_reported_not_guessed() {
    use boresight::cage::{CageFrame, CageTarget};
    // A 3-D cage: coded targets 1..=12 and uncoded 1001..=1012 on two walls, seen from 4 m.
    let mut targets = Vec::new();
    for k in 0..24u32 {
        let (i, j) = (k % 6, k / 6);
        let x = -1.25 + 0.5 * f64::from(i);
        let y = -0.9 + 0.6 * f64::from(j);
        let z = if j % 2 == 0 { 0.0 } else { -0.5 };
        let coded = k % 2 == 0;
        targets.push(CageTarget {
            label: if coded { k / 2 + 1 } else { 1001 + k / 2 },
            kind: if coded {
                TargetKind::Coded(Family::Metashape12)
            } else {
                TargetKind::Uncoded
            },
            xyz_m: Vector3::new(x, y, z),
            sigma_m: Vector3::repeat(1e-4),
            normal: -Vector3::z(),
            role: None,
            dot_radius_m: 0.02,
        });
    }
    let cage = Cage {
        name: "synthetic".into(),
        description: None,
        frame: CageFrame::Local,
        origin: None,
        dot_radius_m: 0.02,
        targets,
        scale_bars: vec![],
    };
    let lens = lens(1000.0, 1200, 800, 0.0, 0.0);
    let r = Rotation3::from_euler_angles(0.05, -0.1, 0.02).into_inner();
    let t = Vector3::new(0.05, 0.02, 4.0);
    let det = |id: Option<u32>, coded: bool, q: Point2<f64>| Detection {
        id,
        family: coded.then(|| "metashape12".to_string()),
        kind: if coded {
            DetectionKind::Coded
        } else {
            DetectionKind::Uncoded
        },
        x: q.x,
        y: q.y,
        sigma_px: 0.02,
        radius_px: 5.0,
        confidence: 1.0,
        polarity: None,
        ellipse: None,
        code: None,
    };
    let mut dets = Vec::new();
    let mut g = Gauss(5);
    for c in &cage.targets {
        let q = lens.project(&(r * c.xyz_m + t)).unwrap()
            + nalgebra::Vector2::new(g.normal(), g.normal()) * 0.03;
        match c.label {
            // 1003 is missing (occluded): unseen.
            1003 => {}
            // 1005 has a second dot 2 px away: ambiguous, neither labelled.
            1005 => {
                dets.push(det(None, false, q));
                dets.push(det(None, false, q + nalgebra::Vector2::new(2.0, 0.0)));
            }
            l if l < 1000 => dets.push(det(Some(l), true, q)),
            _ => dets.push(det(None, false, q)),
        }
    }
    // A dot that is not in the cage, between targets.
    let foreign = lens
        .project(&(r * Vector3::new(-1.0, -0.6, 0.0) + t))
        .unwrap();
    dets.push(det(None, false, foreign));
    let rep = label_uncoded(&mut dets, &cage, &lens, 1200, 800, &LabelOptions::default()).unwrap();
    assert_eq!(rep.coded_found, 12);
    assert!(rep.rms_px < 0.1);
    assert_eq!(
        rep.unseen.iter().map(|u| u.label).collect::<Vec<_>>(),
        vec![1003]
    );
    assert_eq!(
        rep.ambiguous.iter().map(|u| u.label).collect::<Vec<_>>(),
        vec![1005]
    );
    assert_eq!(rep.labelled, 10);
    // The unlabelled dots: the two near 1005 and the foreign one.
    assert_eq!(rep.unlabelled.len(), 3);
    assert!(rep
        .unlabelled
        .iter()
        .any(|u| (u.x - foreign.x).hypot(u.y - foreign.y) < 1e-9));
    for d in &dets {
        if let (DetectionKind::Uncoded, Some(l)) = (d.kind, d.id) {
            let c = cage.target(l).unwrap();
            let q = lens.project(&(r * c.xyz_m + t)).unwrap();
            assert!((d.x - q.x).hypot(d.y - q.y) < 0.5, "{l} mislabelled");
        }
    }
    // A duplicated coded id is dropped, not used.
    let mut dup: Vec<Detection> = dets.clone();
    dup.push(det(Some(1), true, Point2::new(100.0, 100.0)));
    let rep = label_uncoded(&mut dup, &cage, &lens, 1200, 800, &LabelOptions::default()).unwrap();
    assert_eq!((rep.coded_found, rep.labelled), (11, 10));
    // Too few coded targets is a clear error.
    let few: Vec<Detection> = dets
        .iter()
        .filter(|d| d.kind != DetectionKind::Coded || d.id.is_some_and(|i| i <= 5))
        .cloned()
        .map(|mut d| {
            if d.kind == DetectionKind::Uncoded {
                d.id = None;
            }
            d
        })
        .collect();
    let mut few = few;
    let e = label_uncoded(&mut few, &cage, &lens, 1200, 800, &LabelOptions::default()).unwrap_err();
    assert!(
        matches!(
            e,
            LabelError::TooFewCoded {
                found: 5,
                needed: 6
            }
        ),
        "{e}"
    );
    assert!(few
        .iter()
        .all(|d| d.kind != DetectionKind::Uncoded || d.id.is_none()));
}
