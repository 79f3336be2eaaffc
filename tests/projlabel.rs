//! Tests: a project whose images are detected on the fly labels the uncoded cage targets from
//! the control cage (`system::project::prepare_project` → `detect::label`), so the bundle
//! observes every cage target, not only the coded third. Checked against the simulator's
//! truth: every labelled dot must sit on the true projection of the target it is labelled as.

use boresight::camera::AnyLens;
use boresight::sim::dataset::dataset_truth;
use boresight::sim::hazards::scenario_prints;
use boresight::sim::{build_scenario, ScenarioConfig};
use boresight::system::project::prepare_project;
use std::collections::BTreeMap;
use std::path::Path;

// The demo's camera (3000 x 2000 px: the cage's 6 mm dots are ~3.5 px at ~4 m).
use super::system_cli::{lens, van_test_project_toml, write_van_test_files};

/// Writes a rendered simulated van test (4 images) with its project file into `dir`.
fn rendered_project(dir: &Path) -> boresight::sim::Scenario<AnyLens> {
    let mut cfg = ScenarioConfig::terrestrial(lens(), 3000, 2000);
    cfg.seed = 7;
    cfg.max_images = Some(4);
    let s = build_scenario(cfg).unwrap();
    let cage = write_van_test_files(&s, dir, true);
    let control: Vec<String> = cage.targets.iter().map(|t| t.label.to_string()).collect();
    let project = van_test_project_toml(
        &s,
        "rendered van test",
        r#"images = { folder = "images", glob = "*.png" }"#,
        &control,
        "coordinates = \"local\"\n",
        r#"[mount]
preset = "forward-looking"
free = ["boresight", "lever_arm"]
"#,
    );
    std::fs::write(dir.join("project.toml"), project).unwrap();
    s
}

#[test]
fn detected_project_labels_uncoded_cage_targets_from_the_control() {
    let dir = tempfile::tempdir().unwrap();
    let s = rendered_project(dir.path());
    let p = boresight::project::Project::load(&dir.path().join("project.toml")).unwrap();
    let prep = prepare_project(&p, &|_, _| {}).unwrap();
    let truth = dataset_truth(&s, &scenario_prints(&s));
    let uncoded_labels: std::collections::BTreeSet<u64> = s
        .config
        .cage
        .targets
        .iter()
        .filter(|t| t.kind == boresight::cage::TargetKind::Uncoded)
        .map(|t| u64::from(t.label))
        .collect();
    assert!(!uncoded_labels.is_empty());
    let mut coded_obs = 0usize;
    let mut uncoded_obs = 0usize;
    let mut worst_px = 0f64;
    for im in &prep.images {
        let t = truth
            .images
            .iter()
            .find(|t| t.name == im.name)
            .expect("image in the truth");
        let by_label: BTreeMap<u64, (f64, f64)> = t
            .targets
            .iter()
            .filter_map(|x| x.id.map(|id| (u64::from(id), (x.x, x.y))))
            .collect();
        for pt in &im.points {
            let (tx, ty) = by_label[&pt.label];
            let e = (pt.x_px - tx).hypot(pt.y_px - ty);
            worst_px = worst_px.max(e);
            if uncoded_labels.contains(&pt.label) {
                uncoded_obs += 1;
            } else {
                coded_obs += 1;
            }
        }
    }
    // Labelling recall: the detected uncoded dots that sit on a true uncoded target's
    // projection (within 0.5 px) must nearly all be labelled.
    let mut matchable = 0usize;
    for d in &prep.detections {
        for im in &d.images {
            let name = Path::new(&im.path).file_name().unwrap().to_string_lossy();
            let t = truth.images.iter().find(|t| t.name == name).unwrap();
            matchable += im
                .targets
                .iter()
                .filter(|d| d.kind == boresight::detect::DetectionKind::Uncoded)
                .filter(|d| {
                    t.targets
                        .iter()
                        .any(|x| x.kind == "uncoded" && (d.x - x.x).hypot(d.y - x.y) < 0.5)
                })
                .count();
        }
    }
    // A wrong label would put the point a target spacing (tens of px) from its truth.
    assert!(worst_px < 0.5, "a point is {worst_px:.2} px from its truth");
    assert!(
        uncoded_obs > 0 && uncoded_obs as f64 >= 0.95 * matchable as f64,
        "{uncoded_obs} uncoded dots labelled of {matchable} detected on a true uncoded target \
         ({coded_obs} coded observations)"
    );
    assert_eq!(prep.uncoded_labelled, vec![uncoded_obs]);

    // The same project with its control read as ECEF: the control is not a local cage, so
    // the dots stay unlabelled and only coded targets are observed (those points are then far
    // from the trajectory; only the labelling decision is checked here).
    let toml = std::fs::read_to_string(dir.path().join("project.toml")).unwrap();
    let toml = toml.replace("coordinates = \"local\"", "coordinates = \"ecef\"");
    std::fs::write(dir.path().join("project.toml"), toml).unwrap();
    let p = boresight::project::Project::load(&dir.path().join("project.toml")).unwrap();
    let prep = prepare_project(&p, &|_, _| {}).unwrap();
    assert_eq!(prep.uncoded_labelled, vec![0]);
    let n: usize = prep.images.iter().map(|im| im.points.len()).sum();
    assert_eq!(n, coded_obs);
    assert!(prep
        .images
        .iter()
        .all(|im| im.points.iter().all(|q| !uncoded_labels.contains(&q.label))));
}

/// The simulator prints an uncoded cage target as a black dot on a white carrier of 3 dot
/// radii over the grey cage: the carrier's edge falls inside the Metashape ring radii, so the
/// ring zone reads as one uniform dark annulus. That is no code ring: the dot must be
/// reported as an uncoded target (it was rejected as `QuietZoneNotClean`), at its true centre.
#[test]
fn dots_on_small_carriers_are_uncoded_targets() {
    let mut cfg = ScenarioConfig::terrestrial(lens(), 3000, 2000);
    cfg.seed = 31;
    cfg.max_images = Some(2);
    let s = build_scenario(cfg).unwrap();
    let truth = dataset_truth(&s, &scenario_prints(&s));
    let opts = boresight::detect::DetectOptions {
        codebook: Some(boresight::detect::CodeBook::from_family(
            "metashape12".parse().unwrap(),
        )),
        ..boresight::detect::DetectOptions::default()
    };
    let (mut expected, mut found, mut sq) = (0usize, 0usize, 0f64);
    let prints = scenario_prints(&s);
    for (k, t) in truth.images.iter().enumerate() {
        let r = boresight::sim::dataset::render_exposure(&s, &prints, k).unwrap();
        assert_eq!(r.bit_depth, 8);
        let data: Vec<f32> = r.data.iter().map(|&v| f32::from(v)).collect();
        let img = boresight::detect::GrayImageF32::new(r.width as usize, r.height as usize, data)
            .unwrap();
        let res = boresight::detect::detect_coded_targets(&img, &opts).unwrap();
        for u in t.targets.iter().filter(|x| {
            x.kind == "uncoded"
                && !x.cut_by_border
                && !x.occluded
                && x.radius_px >= 4.0
                && x.viewing_angle_deg <= 60.0
        }) {
            expected += 1;
            if let Some(d) = res.targets.iter().find(|d| {
                d.kind == boresight::detect::DetectionKind::Uncoded
                    && (d.x - u.x).hypot(d.y - u.y) < 1.0
            }) {
                found += 1;
                sq += (d.x - u.x).powi(2) + (d.y - u.y).powi(2);
            }
        }
    }
    assert!(
        expected >= 20,
        "only {expected} uncoded dots of r >= 4 px in view"
    );
    let rms = (sq / found.max(1) as f64).sqrt();
    assert!(
        found as f64 >= 0.95 * expected as f64,
        "{found} of {expected} uncoded dots found"
    );
    assert!(rms < 0.05, "uncoded centre RMS {rms:.4} px");
}
