//! Simulator scenes for the detection accuracy benchmark (`benches/detect_accuracy.rs`) and its
//! fast regression test (`tests/detacc.rs`), and the scoring of detections against the
//! simulator's truth.
//!
//! A scene is the terrestrial calibration scenario of `boresight::sim` (the shipped cage seen
//! from 11 stations, 3 exposures each) with every hazard of the simulator switched on
//! (occluding plates, all distractor kinds, border cuts; low contrast and motion blur in their
//! own scenes), a lens with radial and tangential distortion, and a seed-dependent variation:
//! the cage is turned by a random yaw (±15°) and pitch (±8°) about its centre (so the viewing
//! angles change from seed to seed), and the dot size and PSF are drawn per scene from ranges.
//! The seed also drives the image noise, the distractor ids and the occluder positions.
//! Two thirds of the cage's targets are coded (`metashape12`), one third uncoded.
//!
//! Pixel convention everywhere: OpenCV's (centre of the top-left pixel at (0, 0)), the same for
//! the simulator's truth and the detector, so no conversion is needed.
#![allow(dead_code)]

use boresight::cage::{terrestrial_cage, Cage, TargetKind};
use boresight::camera::{AnyLens, OpenCv};
use boresight::detect::{
    detect_coded_targets, CodeBook, DetectOptions, Detection, DetectionKind, DetectionResult,
    GrayImageF32,
};
use boresight::sim::dataset::render_exposure;
use boresight::sim::hazards::scenario_prints;
use boresight::sim::render::RenderOptions;
use boresight::sim::truth::{image_truth, TargetTruth};
use boresight::sim::{build_scenario, Hazards, ScenarioConfig};
use boresight::targets::Family;
use nalgebra::Matrix3;

/// The family of the cage's coded targets.
pub const FAMILY: Family = Family::Metashape12;

/// What a scene is for (its row in the results table).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum SceneKind {
    /// Mixed dot sizes, sharp to moderate PSF.
    Recall,
    /// PSF σ near 1 px.
    Blurred,
    /// Low contrast (the simulator's hazard).
    LowContrast,
    /// Motion blur (the simulator's hazard) on a sharp PSF.
    Motion,
    /// Heavy blur (PSF σ > 1 px): outside the recall goals, counted for wrong ids.
    HeavyBlur,
    /// Dots ≥ 5 px, PSF σ 0.8 px, noise 2 DN: the centre-accuracy goal.
    CentreLarge,
    /// Dots ≈ 3 px, PSF σ 0.8 px, noise 2 DN: the small-dot centre-accuracy goal.
    CentreSmall,
    /// The `boresight demo` scene ([`demo_frames`]): σ honesty only.
    Demo,
}

impl SceneKind {
    /// Short name for tables.
    pub fn name(self) -> &'static str {
        match self {
            SceneKind::Recall => "recall",
            SceneKind::Blurred => "blurred",
            SceneKind::LowContrast => "low-contrast",
            SceneKind::Motion => "motion",
            SceneKind::HeavyBlur => "heavy-blur",
            SceneKind::CentreLarge => "centre-r5",
            SceneKind::CentreSmall => "centre-r3",
            SceneKind::Demo => "demo",
        }
    }
}

/// One scene: a scenario configuration and how many of its exposures to use.
#[derive(Debug, Clone)]
pub struct SceneSpec {
    /// What the scene is for.
    pub kind: SceneKind,
    /// Seed of the scenario (noise, hazards) and of the variations drawn here.
    pub seed: u64,
    /// Image width, px (the lens is scaled with it: fx = 0.778 · width).
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Printed dot radius over the shipped cage's 6 mm.
    pub dot_scale: f64,
    /// Gaussian PSF σ, px.
    pub psf_sigma_px: f64,
    /// Total image noise σ at the background level, DN (8 bit); `None`: the renderer's default
    /// (shot noise of a 20 000 e⁻ well and 10 e⁻ read noise, ≈ 1.2 DN).
    pub noise_dn: Option<f64>,
    /// The simulator's low-contrast hazard.
    pub low_contrast: bool,
    /// Motion blur length, px.
    pub motion_blur_px: f64,
    /// Exposures used (evenly spread over the 33 of the scenario).
    pub images: usize,
    /// Cage yaw about its vertical axis, degrees.
    pub yaw_deg: f64,
    /// Cage pitch about its x axis, degrees.
    pub pitch_deg: f64,
}

impl SceneSpec {
    /// The effective Gaussian blur σ of the scene, px: PSF and the motion blur's σ (a box of
    /// length L has σ = L/√12) in quadrature.
    pub fn blur_sigma_px(&self) -> f64 {
        (self.psf_sigma_px.powi(2) + self.motion_blur_px.powi(2) / 12.0).sqrt()
    }
}

/// SplitMix64: the variations drawn from the seed (independent of the simulator's own RNG).
struct Mix(u64);

impl Mix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next() >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// The scenes of one seed. `width` × `height` is the image size, `images` the exposures per
/// scene; `full` adds the heavy-blur and the centre-accuracy scenes.
pub fn scenes_for_seed(
    seed: u64,
    width: u32,
    height: u32,
    images: usize,
    full: bool,
) -> Vec<SceneSpec> {
    let mut m = Mix(seed ^ 0xACC0_2026);
    let yaw = m.uniform(-15.0, 15.0);
    let pitch = m.uniform(-8.0, 8.0);
    // Dot radius in px ≈ 0.778·width · 6 mm · scale / distance (3.5–5.5 m): the scale that
    // gives radius r at 4.5 m.
    let scale_for = |r: f64| r * 4.5 / (0.778 * f64::from(width) * 0.006);
    let base = SceneSpec {
        kind: SceneKind::Recall,
        seed,
        width,
        height,
        dot_scale: 1.0,
        psf_sigma_px: 0.7,
        noise_dn: None,
        low_contrast: false,
        motion_blur_px: 0.0,
        images,
        yaw_deg: yaw,
        pitch_deg: pitch,
    };
    let mut v = vec![
        SceneSpec {
            kind: SceneKind::Recall,
            dot_scale: scale_for(m.uniform(4.0, 9.0)),
            psf_sigma_px: m.uniform(0.5, 0.9),
            ..base.clone()
        },
        SceneSpec {
            kind: SceneKind::Blurred,
            dot_scale: scale_for(m.uniform(4.5, 7.0)),
            psf_sigma_px: m.uniform(0.9, 1.0),
            noise_dn: Some(2.0),
            ..base.clone()
        },
        SceneSpec {
            kind: SceneKind::LowContrast,
            dot_scale: scale_for(m.uniform(5.0, 8.0)),
            psf_sigma_px: m.uniform(0.6, 0.9),
            low_contrast: true,
            ..base.clone()
        },
        SceneSpec {
            kind: SceneKind::Motion,
            dot_scale: scale_for(m.uniform(5.0, 8.0)),
            psf_sigma_px: 0.6,
            motion_blur_px: m.uniform(1.0, 2.5),
            ..base.clone()
        },
    ];
    if full {
        v.push(SceneSpec {
            kind: SceneKind::HeavyBlur,
            dot_scale: scale_for(m.uniform(5.0, 8.0)),
            psf_sigma_px: m.uniform(1.2, 1.5),
            ..base.clone()
        });
        v.push(SceneSpec {
            kind: SceneKind::CentreLarge,
            dot_scale: scale_for(m.uniform(6.5, 8.0)),
            psf_sigma_px: 0.8,
            noise_dn: Some(2.0),
            ..base.clone()
        });
        v.push(SceneSpec {
            kind: SceneKind::CentreSmall,
            dot_scale: scale_for(3.0),
            psf_sigma_px: 0.8,
            noise_dn: Some(2.0),
            ..base
        });
    }
    v
}

/// The cage of a scene: the shipped terrestrial cage turned about its centre, dots scaled,
/// every other uncoded target made coded (labels 42…, as long as the family has codes).
pub fn scene_cage(spec: &SceneSpec) -> Cage {
    let mut cage = terrestrial_cage();
    let (mut lo, mut hi) = (cage.targets[0].xyz_m, cage.targets[0].xyz_m);
    for t in &cage.targets {
        lo = lo.inf(&t.xyz_m);
        hi = hi.sup(&t.xyz_m);
    }
    let c = (lo + hi) / 2.0;
    let (yaw, pitch) = (spec.yaw_deg.to_radians(), spec.pitch_deg.to_radians());
    let rz = Matrix3::new(
        yaw.cos(),
        -yaw.sin(),
        0.0,
        yaw.sin(),
        yaw.cos(),
        0.0,
        0.0,
        0.0,
        1.0,
    );
    let rx = Matrix3::new(
        1.0,
        0.0,
        0.0,
        0.0,
        pitch.cos(),
        -pitch.sin(),
        0.0,
        pitch.sin(),
        pitch.cos(),
    );
    let r = rz * rx;
    let mut next = 42u32;
    let mut j = 0usize;
    for t in &mut cage.targets {
        t.xyz_m = c + r * (t.xyz_m - c);
        t.normal = (r * t.normal).normalize();
        t.dot_radius_m *= spec.dot_scale;
        if t.kind == TargetKind::Uncoded {
            if j % 2 == 0 && next <= FAMILY.count() {
                t.kind = TargetKind::Coded(FAMILY);
                t.label = next;
                next += 1;
            }
            j += 1;
        }
    }
    cage.dot_radius_m *= spec.dot_scale;
    cage
}

fn lens(w: u32, h: u32) -> AnyLens {
    let s = f64::from(w) / 3000.0;
    AnyLens::OpenCv(
        OpenCv::new(
            2333.3 * s,
            2333.3 * s,
            (f64::from(w) - 1.0) / 2.0 + 3.2 * s,
            (f64::from(h) - 1.0) / 2.0 - 2.1 * s,
            vec![-0.08, 0.05, 1e-4, -5e-5, -0.01],
        )
        .unwrap_or_else(|e| panic!("lens: {e}")),
    )
}

/// The detector options of the benchmark: the cage's family, dots from 2.5 px, otherwise the
/// library defaults.
pub fn detect_options() -> DetectOptions {
    DetectOptions {
        codebook: Some(CodeBook::from_family(FAMILY)),
        min_dot_radius_px: 2.5,
        eccentricity_correction: !std::env::var("DETACC_NO_ECC").is_ok_and(|v| v == "1"),
        ..DetectOptions::default()
    }
}

/// One rendered exposure: the image and its truth.
pub struct Frame {
    /// The image (8-bit values as f32).
    pub image: GrayImageF32,
    /// Cage targets in view.
    pub targets: Vec<TargetTruth>,
    /// Distractors and occluders in view.
    pub distractors: Vec<TargetTruth>,
}

/// Renders the exposures of a scene.
pub fn render_scene(spec: &SceneSpec) -> Vec<Frame> {
    let s = build_scenario(scene_config(spec)).unwrap_or_else(|e| panic!("scenario: {e}"));
    let prints = scenario_prints(&s);
    (0..s.exposures.len())
        .filter_map(|i| {
            let truth = image_truth(&s, &prints, i)?;
            let img = render_exposure(&s, &prints, i)?;
            let data: Vec<f32> = img.data.iter().map(|&v| f32::from(v)).collect();
            let image = GrayImageF32::new(img.width as usize, img.height as usize, data)
                .unwrap_or_else(|e| panic!("image: {e}"));
            Some(Frame {
                image,
                targets: truth.targets,
                distractors: truth.distractors,
            })
        })
        .collect()
}

/// The scenario of `spec`: the terrestrial cage of [`scene_cage`], every hazard, the render
/// options (PSF, edge subsamples, read noise for the spec's noise in DN) and `spec.images`
/// exposures. Callers may change the cage or the exposure count before building it.
pub fn scene_config(spec: &SceneSpec) -> ScenarioConfig<AnyLens> {
    let mut c = ScenarioConfig::terrestrial(lens(spec.width, spec.height), spec.width, spec.height);
    c.seed = spec.seed;
    c.max_images = Some(spec.images);
    c.cage = scene_cage(spec);
    c.hazards = Hazards {
        occlusions: 12,
        distractors: true,
        border_cuts: true,
        low_contrast: spec.low_contrast,
        motion_blur_px: spec.motion_blur_px,
        motion_direction_rad: (spec.seed % 7) as f64 * 0.45,
    };
    // The centre-accuracy scenes integrate edge pixels on 16 × 16 subsamples (the default,
    // integration error well below the 2 DN noise); the others on 8 × 8, four times faster
    // and plenty for recall and ids.
    let centre = matches!(spec.kind, SceneKind::CentreLarge | SceneKind::CentreSmall);
    c.render = RenderOptions {
        psf_sigma_px: spec.psf_sigma_px,
        edge_subsamples: if centre { 16 } else { 8 },
        ..RenderOptions::default()
    };
    if let Some(dn) = spec.noise_dn {
        // Total σ at the background level = gain · √(e_bg + read²).
        let o = &c.render;
        let gain = 255.0 / o.full_well_e;
        let bg = if spec.low_contrast {
            0.42
        } else {
            o.background
        };
        let e_bg = o.full_well_e * o.exposure * bg;
        c.render.read_noise_e = ((dn / gain).powi(2) - e_bg).max(0.0).sqrt();
    }
    c
}

/// Why a truth target is outside the recall population.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exclusion {
    /// Cut by the border, or its quiet zone reaches the border.
    Border,
    /// Part of it is hidden (by an occluder or a nearer print).
    Occluded,
    /// Another print's pattern reaches into its quiet zone in this view.
    Crowded,
}

/// A coded cage target in one image and what the detector made of it.
#[derive(Debug, Clone)]
pub struct TargetRecord {
    /// The scene.
    pub kind: SceneKind,
    /// Effective blur σ of the scene, px.
    pub blur_sigma_px: f64,
    /// True dot radius, px.
    pub radius_px: f64,
    /// Viewing angle, degrees.
    pub angle_deg: f64,
    /// Why it is not in the recall population, if it is not.
    pub excluded: Option<Exclusion>,
    /// Detected with the right id: the centre error (detection − truth), px.
    pub error_px: Option<(f64, f64)>,
    /// Label, true position (px) and image index, for diagnostics.
    pub label: u32,
    /// True x, px.
    pub x: f64,
    /// True y, px.
    pub y: f64,
    /// Image index in the scene.
    pub image: usize,
    /// The detector's reason for a rejected candidate at the target (diagnostics), or what
    /// else it reported there.
    pub note: Option<String>,
}

/// A coded detection that is not a correct id of a cage target.
#[derive(Debug, Clone)]
pub struct BadId {
    /// The scene.
    pub kind: SceneKind,
    /// What was there: `wrong id of <label>`, a distractor kind, or `nothing`.
    pub what: String,
    /// Position, px.
    pub x: f64,
    /// Position, px.
    pub y: f64,
    /// The id reported.
    pub id: u32,
    /// The cage target there is partly hidden (truth `occluded`); `false` for distractors and
    /// empty places.
    pub occluded: bool,
}

/// The scores of one image.
#[derive(Debug, Clone, Default)]
pub struct ImageScore {
    /// Every coded cage target in view.
    pub targets: Vec<TargetRecord>,
    /// Wrong ids (a cage target reported with another id, or an id where nothing is).
    pub wrong: Vec<BadId>,
    /// Ids reported on distractors.
    pub on_distractors: Vec<BadId>,
    /// Every detection (coded with the right id, or uncoded) matched to a fully visible cage
    /// target of its kind: the σ-honesty records.
    pub sigma: Vec<SigmaRecord>,
}

/// A detection matched to its truth target, for the σ-honesty table (sigma1): is the reported
/// `sigma_px` the standard error of the centre?
#[derive(Debug, Clone)]
pub struct SigmaRecord {
    /// The scene.
    pub kind: SceneKind,
    /// Coded target (else an uncoded dot).
    pub coded: bool,
    /// True dot radius, px.
    pub radius_px: f64,
    /// Viewing angle, degrees.
    pub angle_deg: f64,
    /// Effective blur σ of the scene, px.
    pub blur_sigma_px: f64,
    /// The detector's `sigma_px`.
    pub sigma_px: f64,
    /// Centre error (detection − truth), px.
    pub error_px: (f64, f64),
    /// Detected position, px.
    pub x: f64,
    /// See `x`.
    pub y: f64,
}

impl SigmaRecord {
    /// The normalised squared error |e|² / (2σ²) (mean 1 for an honest σ).
    pub fn z2(&self) -> f64 {
        (self.error_px.0.powi(2) + self.error_px.1.powi(2)) / (2.0 * self.sigma_px.powi(2))
    }
}

/// σ-honesty statistics of a group of [`SigmaRecord`]s.
#[derive(Debug, Clone, Copy)]
pub struct SigmaStats {
    /// Records in the group.
    pub n: usize,
    /// RMS of z = error / σ per axis, √(mean |e|²/(2σ²)) (≈ 1 when honest).
    pub z_rms: f64,
    /// Median reported σ, px.
    pub median_sigma_px: f64,
    /// RMS centre error per axis, √(mean |e|²/2), px.
    pub rms_error_px: f64,
}

/// The σ-honesty statistics of the records that pass `select` (`None` if there are none).
pub fn sigma_stats(
    records: &[SigmaRecord],
    select: impl Fn(&SigmaRecord) -> bool,
) -> Option<SigmaStats> {
    let g: Vec<&SigmaRecord> = records.iter().filter(|r| select(r)).collect();
    if g.is_empty() {
        return None;
    }
    let n = g.len();
    let z_rms = (g.iter().map(|r| r.z2()).sum::<f64>() / n as f64).sqrt();
    let rms_error_px = (g
        .iter()
        .map(|r| (r.error_px.0.powi(2) + r.error_px.1.powi(2)) / 2.0)
        .sum::<f64>()
        / n as f64)
        .sqrt();
    let mut s: Vec<f64> = g.iter().map(|r| r.sigma_px).collect();
    s.sort_by(f64::total_cmp);
    let median_sigma_px = if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    };
    Some(SigmaStats {
        n,
        z_rms,
        median_sigma_px,
        rms_error_px,
    })
}

/// The radius bins of the σ-honesty table, px (lower bound inclusive, upper exclusive).
pub const SIGMA_RADIUS_BINS: [(f64, f64); 6] = [
    (2.0, 3.0),
    (3.0, 4.0),
    (4.0, 6.0),
    (6.0, 10.0),
    (10.0, 20.0),
    (20.0, f64::INFINITY),
];

/// The scene of `boresight demo` / `boresight simulate terrestrial` (sigma1): the shipped cage
/// as it is (coded and uncoded targets), the renderer's defaults, no hazards, the default
/// camera at `width × height` (the demo's 3000 × 2000 unless smaller for speed), scenario seed
/// `seed`; `images` exposures evenly spread over the 33. Detected with the options of
/// `boresight calibrate` (the cage's family, library defaults otherwise), every coded (right
/// id) and uncoded detection of a fully visible target matched to its truth.
pub fn demo_sigma_records(seed: u64, width: u32, height: u32, images: usize) -> Vec<SigmaRecord> {
    let mut c = ScenarioConfig::terrestrial(lens(width, height), width, height);
    c.seed = seed;
    c.max_images = Some(images);
    let family = c
        .cage
        .targets
        .iter()
        .find_map(|t| match t.kind {
            TargetKind::Coded(f) => Some(f),
            _ => None,
        })
        .unwrap_or(FAMILY);
    let blur = c.render.psf_sigma_px;
    let s = build_scenario(c).unwrap_or_else(|e| panic!("scenario: {e}"));
    let prints = scenario_prints(&s);
    let opts = DetectOptions {
        codebook: Some(CodeBook::from_family(family)),
        ..DetectOptions::default()
    };
    let mut out = Vec::new();
    for i in 0..s.exposures.len() {
        let (Some(truth), Some(img)) =
            (image_truth(&s, &prints, i), render_exposure(&s, &prints, i))
        else {
            continue;
        };
        let data: Vec<f32> = img.data.iter().map(|&v| f32::from(v)).collect();
        let image = GrayImageF32::new(img.width as usize, img.height as usize, data)
            .unwrap_or_else(|e| panic!("image: {e}"));
        let res = detect_coded_targets(&image, &opts).unwrap_or_else(|e| panic!("detect: {e}"));
        let frame = Frame {
            image,
            targets: truth.targets,
            distractors: truth.distractors,
        };
        out.extend(match_sigma(SceneKind::Demo, blur, &frame, &res.targets));
    }
    out
}

/// Matches every coded (right id) and uncoded detection to the nearest fully visible cage
/// target of its kind within `max(0.8 r, 2)` px (and nearer than any distractor).
fn sigma_records(spec: &SceneSpec, frame: &Frame, dets: &[Detection]) -> Vec<SigmaRecord> {
    match_sigma(spec.kind, spec.blur_sigma_px(), frame, dets)
}

/// [`sigma_records`] with the scene kind and blur σ (px) given.
fn match_sigma(
    kind: SceneKind,
    blur_sigma_px: f64,
    frame: &Frame,
    dets: &[Detection],
) -> Vec<SigmaRecord> {
    let mut out = Vec::new();
    for d in dets {
        let coded = match d.kind {
            DetectionKind::Coded => true,
            DetectionKind::Uncoded => false,
            _ => continue,
        };
        let near = |t: &TargetTruth| {
            let dist = (t.x - d.x).hypot(t.y - d.y);
            (dist <= (0.8 * t.radius_px).max(2.0)).then_some(dist)
        };
        let best_t = frame
            .targets
            .iter()
            .filter_map(|t| near(t).map(|dd| (t, dd)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let best_d = frame
            .distractors
            .iter()
            .filter_map(near)
            .min_by(f64::total_cmp);
        let Some((t, dt)) = best_t else { continue };
        if best_d.is_some_and(|x| x < dt) || t.cut_by_border || t.occluded {
            continue;
        }
        let ok = if coded {
            t.kind == "coded" && t.id == d.id
        } else {
            t.kind == "uncoded"
        };
        if ok {
            out.push(SigmaRecord {
                kind,
                coded,
                radius_px: t.radius_px,
                angle_deg: t.viewing_angle_deg,
                blur_sigma_px,
                sigma_px: d.sigma_px,
                error_px: (d.x - t.x, d.y - t.y),
                x: d.x,
                y: d.y,
            });
        }
    }
    out
}

/// Quiet zone radius (metashape: outer ring 3.5 + 1 dot radii) and the radius up to which the
/// detector samples (quiet-zone circle at 3.94 dot radii, + interpolation).
const QZ_UNITS: f64 = 4.5;
const SAMPLED_UNITS: f64 = 4.0;

/// The semi-major axis of a target's image from its mean radius and viewing angle.
pub fn semi_major(t: &TargetTruth) -> f64 {
    let c = t.viewing_angle_deg.to_radians().cos().clamp(0.05, 1.0);
    t.radius_px * 2.0 / (1.0 + c)
}

/// How far a print's pattern reaches from its centre, px.
pub fn pattern_reach(t: &TargetTruth) -> f64 {
    let a = semi_major(t);
    match t.kind.as_str() {
        "coded" | "invalid_code" | "other_family" | "no_centre_dot" | "misprinted_sector" => {
            3.5 * a
        }
        "uncoded" | "plain_circle" => a,
        "occluder" => 2.6 * t.radius_px,
        _ => 1.5 * t.radius_px,
    }
}

/// Scores the detections of one frame against its truth.
pub fn score_frame(
    spec: &SceneSpec,
    image: usize,
    frame: &Frame,
    result: &DetectionResult,
) -> ImageScore {
    let dets = &result.targets;
    let (w, h) = (frame.image.width() as f64, frame.image.height() as f64);
    let mut out = ImageScore {
        sigma: sigma_records(spec, frame, dets),
        ..ImageScore::default()
    };
    let coded: Vec<&Detection> = dets
        .iter()
        .filter(|d| d.kind == DetectionKind::Coded)
        .collect();
    // Each coded detection: the nearest print within its match radius.
    let mut claimed: Vec<Option<(u32, f64, f64)>> = vec![None; frame.targets.len()];
    for d in &coded {
        let id = d.id.unwrap_or(0);
        let near = |t: &TargetTruth| {
            let dist = (t.x - d.x).hypot(t.y - d.y);
            (dist <= (0.8 * t.radius_px).max(2.0)).then_some(dist)
        };
        let best_t = frame
            .targets
            .iter()
            .enumerate()
            .filter_map(|(i, t)| near(t).map(|dd| (i, dd)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let best_d = frame
            .distractors
            .iter()
            .filter_map(|t| near(t).map(|dd| (t, dd)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let bad = |what: String, occluded: bool| BadId {
            kind: spec.kind,
            what,
            x: d.x,
            y: d.y,
            id,
            occluded,
        };
        match (best_t, best_d) {
            (Some((i, dt)), dd) if dd.is_none_or(|(_, x)| dt <= x) => {
                let t = &frame.targets[i];
                if t.kind == "coded" && t.id == Some(id) {
                    claimed[i] = Some((id, d.x - t.x, d.y - t.y));
                } else {
                    out.wrong.push(bad(format!(
                        "{} target {} read as {id} (r {:.2} px, angle {:.1}°, occluded {:.2}, cut {}, true ({:.1}, {:.1}))",
                        t.kind,
                        t.id.unwrap_or(0),
                        t.radius_px,
                        t.viewing_angle_deg,
                        t.occluded_fraction,
                        t.cut_by_border,
                        t.x,
                        t.y
                    ), t.occluded));
                }
            }
            (_, Some((t, _))) => out.on_distractors.push(bad(t.kind.clone(), false)),
            _ => out.wrong.push(bad("nothing".into(), false)),
        }
    }
    for (i, t) in frame.targets.iter().enumerate() {
        if t.kind != "coded" {
            continue;
        }
        let a = semi_major(t);
        let m = QZ_UNITS * a + 2.0;
        let excluded =
            if t.cut_by_border || t.x < m || t.y < m || t.x > w - 1.0 - m || t.y > h - 1.0 - m {
                Some(Exclusion::Border)
            } else if t.occluded {
                Some(Exclusion::Occluded)
            } else {
                let crowded = frame
                    .targets
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != i)
                    .map(|(_, q)| q)
                    .chain(frame.distractors.iter())
                    .any(|q| {
                        (q.x - t.x).hypot(q.y - t.y) < SAMPLED_UNITS * a + pattern_reach(q) + 1.0
                    });
                crowded.then_some(Exclusion::Crowded)
            };
        out.targets.push(TargetRecord {
            kind: spec.kind,
            blur_sigma_px: spec.blur_sigma_px(),
            radius_px: t.radius_px,
            angle_deg: t.viewing_angle_deg,
            excluded,
            error_px: claimed[i].map(|(_, ex, ey)| (ex, ey)),
            label: t.id.unwrap_or(0),
            x: t.x,
            y: t.y,
            image,
            note: if claimed[i].is_some() {
                None
            } else {
                let r = (0.8 * t.radius_px).max(2.0);
                result
                    .rejected
                    .iter()
                    .find(|q| (q.x - t.x).hypot(q.y - t.y) <= r)
                    .map(|q| format!("{:?}", q.reason))
                    .or_else(|| {
                        dets.iter()
                            .find(|q| (q.x - t.x).hypot(q.y - t.y) <= r)
                            .map(|q| format!("{:?}", q.kind))
                    })
            },
        });
    }
    out
}

/// Renders, detects and scores a scene: one score per image, and the detection time, s.
pub fn run_scene(spec: &SceneSpec) -> (Vec<ImageScore>, f64) {
    let frames = render_scene(spec);
    let opts = detect_options();
    let mut t = 0.0;
    let scores = frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let t0 = std::time::Instant::now();
            let res =
                detect_coded_targets(&f.image, &opts).unwrap_or_else(|e| panic!("detect: {e}"));
            t += t0.elapsed().as_secs_f64();
            score_frame(spec, i, f, &res)
        })
        .collect();
    (scores, t)
}

/// A recall count.
#[derive(Debug, Clone, Copy, Default)]
pub struct Recall {
    /// Targets in the population.
    pub total: usize,
    /// Of those, found with the right id.
    pub found: usize,
}

impl Recall {
    /// found / total in percent (100 for an empty population).
    pub fn percent(&self) -> f64 {
        if self.total == 0 {
            100.0
        } else {
            100.0 * self.found as f64 / self.total as f64
        }
    }
}

/// The recall over `records` of the fully visible targets that pass `select`.
pub fn recall(records: &[TargetRecord], select: impl Fn(&TargetRecord) -> bool) -> Recall {
    let mut r = Recall::default();
    for t in records.iter().filter(|t| t.excluded.is_none() && select(t)) {
        r.total += 1;
        if t.error_px.is_some() {
            r.found += 1;
        }
    }
    r
}

/// RMS of the centre error (√(mean(dx² + dy²)), px) and the count, over the correctly
/// identified, fully visible targets that pass `select`.
pub fn centre_rms(
    records: &[TargetRecord],
    select: impl Fn(&TargetRecord) -> bool,
) -> (f64, usize) {
    let e: Vec<f64> = records
        .iter()
        .filter(|t| t.excluded.is_none() && select(t))
        .filter_map(|t| t.error_px.map(|(x, y)| x * x + y * y))
        .collect();
    if e.is_empty() {
        (f64::NAN, 0)
    } else {
        ((e.iter().sum::<f64>() / e.len() as f64).sqrt(), e.len())
    }
}

/// The recall population of the first goal: dot radius ≥ 4 px, blur σ ≤ 1 px, viewing angle
/// ≤ 60°.
pub fn goal_recall_60(t: &TargetRecord) -> bool {
    t.radius_px >= 4.0 && t.blur_sigma_px <= 1.0 + 1e-9 && t.angle_deg <= 60.0
}

/// The second: the same between 60° and 70°.
pub fn goal_recall_70(t: &TargetRecord) -> bool {
    t.radius_px >= 4.0 && t.blur_sigma_px <= 1.0 + 1e-9 && t.angle_deg > 60.0 && t.angle_deg <= 70.0
}

/// Centre accuracy, large dots: dot radius ≥ 5 px in the centre-r5 scenes (σ 0.8 px, 2 DN),
/// viewing angle ≤ 70°.
pub fn goal_centre_large(t: &TargetRecord) -> bool {
    t.kind == SceneKind::CentreLarge && t.radius_px >= 5.0 && t.angle_deg <= 70.0
}

/// Centre accuracy, small dots: dot radius 2.5–3.5 px in the centre-r3 scenes, viewing angle
/// ≤ 70°.
pub fn goal_centre_small(t: &TargetRecord) -> bool {
    t.kind == SceneKind::CentreSmall && (2.5..=3.5).contains(&t.radius_px) && t.angle_deg <= 70.0
}
