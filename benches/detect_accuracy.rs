//! Detection accuracy over simulator scenes (issue 4, deliverable 6): recall of coded targets,
//! wrong ids and ids on distractors, centre error RMS, against the simulator's truth.
//!
//! `cargo bench --bench detect_accuracy` (a plain main, `harness = false`) renders the scenes of
//! `detect_accuracy/scenes.rs` for every seed, detects with `detect_coded_targets` and prints a
//! results table (Markdown) with the goals. Environment:
//! - `DETACC_SEEDS` (default `1,2,3`): comma-separated seeds. Seed 1 was the only one
//!   looked at while changing the detector (and seed 11 by the fast test); 2 and 3 were never used for tuning.
//! - `DETACC_IMAGES` (default 2): exposures per scene (evenly spread over the 33).
//! - `DETACC_SIZE` (default `2400x1600`): image size; the lens is scaled with it.
//! - `DETACC_VERBOSE=1`: also list every missed target of the recall populations, every
//!   bad id with the detector's reason, and the largest centre errors of each scene.
//! - `DETACC_SCENES=centre-r3,...`: only these scenes (diagnostics; the table is then partial).
//! - `DETACC_NO_ECC=1`: switch the eccentricity correction off (diagnostics).
//! - `DETACC_SIGMA_CSV=path`: also write every σ-honesty record (scene, kind, true radius,
//!   angle, blur, detected x/y, error, `sigma_px`) as CSV (diagnostics; the demo scene's
//!   records go to `path.demo.csv`).
//! - `DETACC_DEMO=N` (default 0): also the σ-honesty table of the `boresight demo` scene
//!   (3000 × 2000, the shipped cage, renderer defaults, no hazards), N of its 33 exposures, of
//!   scenario seed `DETACC_DEMO_SEED` (default 1, the demo's).
//!
//! After the goals table, a σ-honesty table (sigma1): for every coded (right id) and uncoded
//! detection of a fully visible cage target, z = error / `sigma_px` per axis; z RMS ≈ 1 when
//! the reported σ is the standard error of the centre, by kind × radius, blur and angle.

#[path = "detect_accuracy/scenes.rs"]
mod scenes;

use scenes::demo_sigma_records;
use scenes::{
    centre_rms, goal_centre_large, goal_centre_small, goal_recall_60, goal_recall_70, recall,
    run_scene, scenes_for_seed, sigma_stats, BadId, Exclusion, SceneKind, SigmaRecord,
    TargetRecord, SIGMA_RADIUS_BINS,
};
use std::time::Instant;

fn env_or(key: &str, default: &str) -> String {
    std::env::var(key).unwrap_or_else(|_| default.to_string())
}

fn main() {
    // `cargo bench` passes `--bench`; ignore all arguments.
    let seeds: Vec<u64> = env_or("DETACC_SEEDS", "1,2,3")
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    let images: usize = env_or("DETACC_IMAGES", "2").parse().unwrap_or(2);
    let size = env_or("DETACC_SIZE", "2400x1600");
    let (w, h) = size
        .split_once('x')
        .and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)))
        .unwrap_or((2400u32, 1600u32));
    let verbose = std::env::var("DETACC_VERBOSE").is_ok_and(|v| v == "1");
    // DETACC_SCENES=centre-r3,recall: only these scenes (diagnostics; the table is then partial).
    let only: Vec<String> = env_or("DETACC_SCENES", "")
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().to_string())
        .collect();
    println!(
        "detect_accuracy: seeds {seeds:?}, {images} images per scene, {w}x{h}, threads {}",
        rayon::current_num_threads()
    );
    let t_all = Instant::now();
    let mut records: Vec<TargetRecord> = Vec::new();
    let mut wrong: Vec<BadId> = Vec::new();
    let mut on_distr: Vec<BadId> = Vec::new();
    let mut sigmas: Vec<SigmaRecord> = Vec::new();
    let mut n_images = 0usize;
    let mut t_detect = 0.0;
    println!(
        "| seed | scene | dot scale | blur σ px | coded in view | recall (≤60°, r≥4) | wrong ids | ids on distractors | detect s |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for &seed in &seeds {
        for spec in scenes_for_seed(seed, w, h, images, true) {
            if !only.is_empty() && !only.iter().any(|n| n == spec.kind.name()) {
                continue;
            }
            let (scores, t) = run_scene(&spec);
            t_detect += t;
            n_images += scores.len();
            let recs: Vec<TargetRecord> = scores
                .iter()
                .flat_map(|s| s.targets.iter().cloned())
                .collect();
            let wr: Vec<BadId> = scores
                .iter()
                .flat_map(|s| s.wrong.iter().cloned())
                .collect();
            let od: Vec<BadId> = scores
                .iter()
                .flat_map(|s| s.on_distractors.iter().cloned())
                .collect();
            let r = recall(&recs, |t| t.radius_px >= 4.0 && t.angle_deg <= 60.0);
            println!(
                "| {seed} | {} | {:.2} | {:.2} | {} | {}/{} | {} | {} | {t:.1} |",
                spec.kind.name(),
                spec.dot_scale,
                spec.blur_sigma_px(),
                recs.len(),
                r.found,
                r.total,
                wr.len(),
                od.len()
            );
            if verbose {
                for t in recs.iter().filter(|t| {
                    t.excluded.is_none()
                        && t.error_px.is_none()
                        && t.radius_px >= 4.0
                        && t.angle_deg <= 70.0
                }) {
                    println!(
                        "    miss: seed {seed} {} image {} target {} at ({:.1}, {:.1}) r {:.2} px, angle {:.1}°: {}",
                        spec.kind.name(),
                        t.image,
                        t.label,
                        t.x,
                        t.y,
                        t.radius_px,
                        t.angle_deg,
                        t.note.as_deref().unwrap_or("no candidate")
                    );
                }
                let mut errs: Vec<&TargetRecord> = recs
                    .iter()
                    .filter(|t| t.excluded.is_none() && t.error_px.is_some())
                    .collect();
                let e2 = |t: &TargetRecord| t.error_px.map_or(0.0, |(x, y)| x.hypot(y));
                errs.sort_by(|a, b| e2(b).total_cmp(&e2(a)));
                if !errs.is_empty() {
                    let n = errs.len() as f64;
                    let mx = errs
                        .iter()
                        .filter_map(|t| t.error_px)
                        .map(|e| e.0)
                        .sum::<f64>()
                        / n;
                    let my = errs
                        .iter()
                        .filter_map(|t| t.error_px)
                        .map(|e| e.1)
                        .sum::<f64>()
                        / n;
                    let (rms, _) = centre_rms(&recs, |_| true);
                    println!(
                        "    centre error: mean ({mx:+.4}, {my:+.4}) px, RMS {rms:.4} px over {n}"
                    );
                }
                for t in errs.iter().take(6) {
                    let (ex, ey) = t.error_px.unwrap_or((0.0, 0.0));
                    println!(
                        "    error: image {} target {} r {:.2} px, angle {:.1}°: ({ex:+.3}, {ey:+.3}) px",
                        t.image, t.label, t.radius_px, t.angle_deg
                    );
                }
                for b in wr.iter().chain(&od) {
                    println!(
                        "    bad id: seed {seed} {} id {} at ({:.1}, {:.1}): {}",
                        spec.kind.name(),
                        b.id,
                        b.x,
                        b.y,
                        b.what
                    );
                }
            }
            records.extend(recs);
            sigmas.extend(scores.iter().flat_map(|s| s.sigma.iter().cloned()));
            wrong.extend(wr);
            on_distr.extend(od);
        }
    }
    let r60 = recall(&records, goal_recall_60);
    let r70 = recall(&records, goal_recall_70);
    let r_small = recall(&records, |t| {
        (3.0..4.0).contains(&t.radius_px) && t.blur_sigma_px <= 1.0 && t.angle_deg <= 60.0
    });
    let r_heavy = recall(&records, |t| {
        t.kind == SceneKind::HeavyBlur && t.radius_px >= 4.0 && t.angle_deg <= 60.0
    });
    let (rms5, n5) = centre_rms(&records, goal_centre_large);
    let (rms3, n3) = centre_rms(&records, goal_centre_small);
    let (rms5_60, n5_60) = centre_rms(&records, |t| goal_centre_large(t) && t.angle_deg <= 60.0);
    let (rms_all, n_all) = centre_rms(&records, |t| t.radius_px >= 5.0 && t.blur_sigma_px <= 1.0);
    let excl = |e: Exclusion| records.iter().filter(|t| t.excluded == Some(e)).count();
    let yes = |ok: bool| if ok { "yes" } else { "**no**" };
    println!();
    println!(
        "{} images, {} coded cage targets in view ({} cut by / near the border, {} occluded, {} crowded by a neighbouring print: not in the recall populations); detection {:.1} s, whole run {:.1} s",
        n_images,
        records.len(),
        excl(Exclusion::Border),
        excl(Exclusion::Occluded),
        excl(Exclusion::Crowded),
        t_detect,
        t_all.elapsed().as_secs_f64()
    );
    println!();
    println!("| measure | population | result | goal | met? |");
    println!("|---|---|---|---|---|");
    println!(
        "| recall | coded, fully visible, r ≥ 4 px, angle ≤ 60°, blur σ ≤ 1 px | {:.2} % ({}/{}) | ≥ 99.5 % | {} |",
        r60.percent(),
        r60.found,
        r60.total,
        yes(r60.percent() >= 99.5)
    );
    println!(
        "| recall | same, 60° < angle ≤ 70° | {:.2} % ({}/{}) | ≥ 95 % | {} |",
        r70.percent(),
        r70.found,
        r70.total,
        yes(r70.percent() >= 95.0)
    );
    println!(
        "| wrong ids | every coded detection, all scenes | {} | 0 | {} |",
        wrong.len(),
        yes(wrong.is_empty())
    );
    println!(
        "| ids on distractors | every coded detection, all scenes | {} | 0 | {} |",
        on_distr.len(),
        yes(on_distr.is_empty())
    );
    println!(
        "| centre RMS | centre-r5 scenes (σ 0.8 px, 2 DN), r ≥ 5 px, angle ≤ 70° | {rms5:.4} px (n = {n5}) | ≤ 0.02 px | {} |",
        yes(rms5 <= 0.02)
    );
    println!(
        "| centre RMS | centre-r3 scenes (σ 0.8 px, 2 DN), r 2.5–3.5 px, angle ≤ 70° | {rms3:.4} px (n = {n3}) | ≤ 0.05 px | {} |",
        yes(rms3 <= 0.05)
    );
    println!("| (info) centre RMS | centre-r5, angle ≤ 60° | {rms5_60:.4} px (n = {n5_60}) | | |");
    println!(
        "| (info) centre RMS | all scenes with blur σ ≤ 1 px, r ≥ 5 px | {rms_all:.4} px (n = {n_all}) | | |"
    );
    println!(
        "| (info) recall | r 3–4 px, angle ≤ 60°, blur σ ≤ 1 px | {:.2} % ({}/{}) | | |",
        r_small.percent(),
        r_small.found,
        r_small.total
    );
    println!(
        "| (info) recall | heavy-blur scenes (σ 1.2–1.5 px), r ≥ 4 px, angle ≤ 60° | {:.2} % ({}/{}) | | |",
        r_heavy.percent(),
        r_heavy.found,
        r_heavy.total
    );
    let csv = std::env::var("DETACC_SIGMA_CSV").ok();
    sigma_table("the benchmark's scenes", &sigmas, csv.as_deref());
    let demo: usize = env_or("DETACC_DEMO", "0").parse().unwrap_or(0);
    if demo > 0 {
        let seed: u64 = env_or("DETACC_DEMO_SEED", "1").parse().unwrap_or(1);
        let t = Instant::now();
        let recs = demo_sigma_records(seed, 3000, 2000, demo);
        let title = format!(
            "the demo scene (seed {seed}, {demo} exposures, 3000x2000; {:.1} s)",
            t.elapsed().as_secs_f64()
        );
        let path = csv.map(|p| format!("{p}.demo.csv"));
        sigma_table(&title, &recs, path.as_deref());
    }
}

/// Prints the σ-honesty table of `sigmas` and writes them to `csv` if given.
fn sigma_table(title: &str, sigmas: &[SigmaRecord], csv: Option<&str>) {
    if let Some(path) = csv {
        let mut csv =
            String::from("scene,kind,radius_px,angle_deg,blur_px,x,y,ex_px,ey_px,sigma_px\n");
        for r in sigmas {
            csv.push_str(&format!(
                "{},{},{},{},{},{:.17e},{:.17e},{},{},{}\n",
                r.kind.name(),
                if r.coded { "coded" } else { "uncoded" },
                r.radius_px,
                r.angle_deg,
                r.blur_sigma_px,
                r.x,
                r.y,
                r.error_px.0,
                r.error_px.1,
                r.sigma_px
            ));
        }
        if let Err(e) = std::fs::write(path, csv) {
            eprintln!("cannot write {path}: {e}");
        }
    }
    println!();
    println!(
        "σ honesty (sigma1), {title}: z = error / sigma_px per axis over every matched detection of a fully visible target (z RMS ≈ 1 when honest; groups of < 30 in brackets)"
    );
    println!();
    println!("| kind | group | n | z RMS | median σ px | RMS error px (per axis) |");
    println!("|---|---|---|---|---|---|");
    let row = |kind: &str, group: String, sel: &dyn Fn(&SigmaRecord) -> bool| {
        if let Some(s) = sigma_stats(sigmas, sel) {
            let z = if s.n >= 30 {
                format!("{:.2}", s.z_rms)
            } else {
                format!("({:.2})", s.z_rms)
            };
            println!(
                "| {kind} | {group} | {} | {z} | {:.4} | {:.4} |",
                s.n, s.median_sigma_px, s.rms_error_px
            );
        }
    };
    for (coded, kind) in [(true, "coded"), (false, "uncoded")] {
        row(kind, "all".into(), &|r| r.coded == coded);
        for (lo, hi) in SIGMA_RADIUS_BINS {
            row(kind, format!("r {lo}–{hi} px"), &|r| {
                r.coded == coded && r.radius_px >= lo && r.radius_px < hi
            });
        }
        for (lo, hi) in [(0.0, 0.75), (0.75, 1.0), (1.0, 1.25), (1.25, 9.0)] {
            row(kind, format!("blur σ {lo}–{hi} px"), &|r| {
                r.coded == coded && r.blur_sigma_px >= lo && r.blur_sigma_px < hi
            });
        }
        for (lo, hi) in [
            (0.0, 30.0),
            (30.0, 50.0),
            (50.0, 60.0),
            (60.0, 70.0),
            (70.0, 90.0),
        ] {
            row(kind, format!("angle {lo}–{hi}°"), &|r| {
                r.coded == coded && r.angle_deg >= lo && r.angle_deg < hi
            });
        }
        for k in [
            SceneKind::Recall,
            SceneKind::Blurred,
            SceneKind::LowContrast,
            SceneKind::Motion,
            SceneKind::HeavyBlur,
            SceneKind::CentreLarge,
            SceneKind::CentreSmall,
            SceneKind::Demo,
        ] {
            row(kind, format!("scene {}", k.name()), &|r| {
                r.coded == coded && r.kind == k
            });
        }
    }
}
