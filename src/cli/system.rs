//! `boresight calibrate PROJECT.toml` (boresight, lever arm and camera by the seed's two
//! methods) and `boresight georef PROJECT.toml --calibration RESULT.json` (direct
//! georeferencing against checkpoints). Library: `boresight::system`.
//!
//! Exit codes: 0 done, 1 results written but the solver did not converge or σ0 fails the χ²
//! test, 2 errors.
use super::ui::AdjustmentProgress;
use anyhow::Context;
use boresight::adjust::TerminationType;
use boresight::calib::result::{RigCalibration, SystemCalibration};
use boresight::camera::io::{write_camera, CameraFormat, WriteOptions};
use boresight::georef::{GeorefOptions, PairSelection};
use boresight::io_util::write_atomic;
use boresight::project::{Method, Project};
use boresight::report::table::tables_to_text;
use boresight::system::project::{prepare_project, PreparedProject};
use boresight::system::run::{
    bundle_point_tables, georeference, georeference_with, write_method_outputs, MethodResult,
};
use boresight::system::{integrated, two_step};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Which method(s) to run.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum MethodArg {
    /// As the project says.
    Project,
    /// Method 2: one bundle with boresight and lever arm.
    Integrated,
    /// Method 1: bundle on control, boresight by comparison with the INS, averaged.
    TwoStep,
    /// Both, each into its own subfolder.
    Both,
}

/// Arguments of `boresight calibrate`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  boresight init project.toml && $EDITOR project.toml\n  \
    boresight calibrate project.toml\n  boresight calibrate project.toml --method both --out results --force\n\n\
    Writes into the output folder (the project's output_dir, or --out): result.json (Θx, Θy, Θz \
    in degrees, body_from_cam, lever_arm_m, σ and covariance, the camera), details.json, eo.csv \
    (ω-φ-κ exterior orientations for Metashape/Pix4D), mount_arcmin.txt (Applanix form), \
    tables.* (control/checkpoint statistics of the bundle and of direct georeferencing), and \
    the camera files of [outputs] formats. With --method both: integrated/ and two_step/."
)]
pub struct CalibrateArgs {
    /// The project file (see `boresight init`).
    pub project: PathBuf,
    /// Output folder (default: the project's output_dir).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Method.
    #[arg(long, value_enum, default_value_t = MethodArg::Project)]
    pub method: MethodArg,
    /// Overwrite existing outputs.
    #[arg(long)]
    pub force: bool,
    /// Print result.json (of the first method) to stdout instead of the summary.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `boresight georef`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  boresight georef project.toml --calibration out/result.json\n  \
    boresight georef day2.toml --calibration day1/result.json --pairs all --out day2-check\n\n\
    Directly georeferences every measured target from the POS and the calibration alone (no \
    control) and compares with every surveyed point of the control file: the seed's tables \
    per stereo model and overall (Mean, Min, Max, Std Dev, RMS of dX, dY, dZ; estimated − \
    surveyed, ENU metres)."
)]
pub struct GeorefArgs {
    /// The project file (images or observations, POS, control file).
    pub project: PathBuf,
    /// The calibration (result.json of `boresight calibrate`, one camera or a rig).
    #[arg(long)]
    pub calibration: PathBuf,
    /// Stereo models: consecutive image pairs, all overlapping pairs, or none.
    #[arg(long, value_enum, default_value_t = PairsArg::Consecutive)]
    pub pairs: PairsArg,
    /// Output folder for georef.json and the tables (default: print only).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Overwrite existing outputs.
    #[arg(long)]
    pub force: bool,
    /// Print the tables as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Stereo-model selection.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PairsArg {
    /// Images i and i+1.
    Consecutive,
    /// Every overlapping pair.
    All,
    /// No pair models (only the all-images model).
    None,
}

fn progress_bar(quiet: bool, what: &str) -> indicatif::ProgressBar {
    if quiet || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::new(0);
    b.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{bar:40}} {{pos}}/{{len}} {what}, {{elapsed}} elapsed, eta {{eta}}"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b
}

/// Loads and prepares a project with a detection progress bar.
pub fn load_prepared(path: &Path, quiet: bool) -> anyhow::Result<(Project, PreparedProject)> {
    let project = Project::load(path)?;
    let bar = progress_bar(quiet, "images detected");
    let prepared = prepare_project(&project, &|done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    if !quiet {
        for (img, why) in &prepared.skipped {
            eprintln!("boresight: skipped {img}: {why}");
        }
        for w in &prepared.warnings {
            eprintln!("boresight: warning: {w}");
        }
        for (cam, n) in prepared.cameras.iter().zip(&prepared.uncoded_labelled) {
            if *n > 0 {
                eprintln!(
                    "boresight: camera {}: {n} uncoded dots labelled from the control cage",
                    cam.id
                );
            }
        }
    }
    Ok((project, prepared))
}

fn deg_sigma(v: f64, s: Option<f64>) -> String {
    match s {
        Some(s) => format!("{:+.5}° ± {:.5}°", v.to_degrees(), s.to_degrees()),
        None => format!("{:+.5}°", v.to_degrees()),
    }
}

/// The human summary of a calibration.
pub fn calibration_text(c: &SystemCalibration) -> String {
    let sg = c.sigma();
    let s = |k: usize| sg.map(|v| v[k]);
    let mut t = format!(
        "camera {} ({}):\n  Θx {}  Θy {}  Θz {}\n  lever arm x {:+.4} m ± {:.4}, y {:+.4} m ± {:.4}, z {:+.4} m ± {:.4}\n",
        c.camera_id.as_deref().unwrap_or("-"),
        match c.method {
            boresight::calib::CalibrationMethod::Integrated => "integrated",
            boresight::calib::CalibrationMethod::TwoStep => "two-step",
            _ => "other",
        },
        deg_sigma(c.angles.theta_x_rad, s(0)),
        deg_sigma(c.angles.theta_y_rad, s(1)),
        deg_sigma(c.angles.theta_z_rad, s(2)),
        c.lever_arm_body_m.x,
        s(3).unwrap_or(0.0),
        c.lever_arm_body_m.y,
        s(4).unwrap_or(0.0),
        c.lever_arm_body_m.z,
        s(5).unwrap_or(0.0),
    );
    t.push_str("  body_from_cam =\n");
    for r in 0..3 {
        t.push_str(&format!(
            "    [{:+.9} {:+.9} {:+.9}]\n",
            c.body_from_cam[(r, 0)],
            c.body_from_cam[(r, 1)],
            c.body_from_cam[(r, 2)]
        ));
    }
    t
}

/// Runs one method on a prepared project, with a spinner following the adjustment (hidden
/// when `quiet`).
pub fn run_method(
    p: &PreparedProject,
    method: Method,
    quiet: bool,
) -> anyhow::Result<MethodResult> {
    let progress = AdjustmentProgress::new(
        match method {
            Method::Integrated => "integrated bundle (Method 2)",
            Method::TwoStep => "two-step bundle (Method 1)",
        },
        quiet,
    );
    let mut options = p.options.clone();
    options.solver.observer = progress.observer();
    let r = match method {
        Method::Integrated => MethodResult::Integrated(Box::new(integrated(
            &p.frame, &p.cameras, &p.images, &p.points, &options,
        )?)),
        Method::TwoStep => MethodResult::TwoStep(two_step(
            &p.frame, &p.cameras, &p.images, &p.points, &options,
        )?),
    };
    progress.finish();
    Ok(r)
}

/// File suffix of a camera format (`camera_<id>.<suffix>`).
fn suffix(f: CameraFormat) -> &'static str {
    match f {
        CameraFormat::OpenCvYaml => "yml",
        CameraFormat::OpenCvXml => "xml",
        CameraFormat::Mrcal => "cameramodel",
        CameraFormat::Metashape => "metashape.xml",
        CameraFormat::Colmap => "colmap.txt",
        _ => "json",
    }
}

/// `boresight calibrate`.
pub fn run_calibrate(a: &CalibrateArgs, quiet: bool) -> anyhow::Result<ExitCode> {
    let (project, prepared) = load_prepared(&a.project, quiet)?;
    let out = a.out.clone().unwrap_or_else(|| project.output_dir.clone());
    let methods: Vec<Method> = match a.method {
        MethodArg::Project => vec![project.adjustment.method],
        MethodArg::Integrated => vec![Method::Integrated],
        MethodArg::TwoStep => vec![Method::TwoStep],
        MethodArg::Both => vec![Method::Integrated, Method::TwoStep],
    };
    let mut code = ExitCode::SUCCESS;
    let mut first_json = None;
    for m in &methods {
        let dir = if methods.len() > 1 {
            out.join(match m {
                Method::Integrated => "integrated",
                Method::TwoStep => "two_step",
            })
        } else {
            out.clone()
        };
        let result = run_method(&prepared, *m, quiet || a.json)?;
        let calibs = result.calibrations();
        let mut tables = Vec::new();
        if let MethodResult::Integrated(r) = &result {
            tables.extend(bundle_point_tables(r));
            if r.summary.termination != TerminationType::Convergence || !r.chi2_passed {
                code = ExitCode::from(1);
            }
        }
        // Direct georeferencing of the same images with the new calibration: POS errors
        // time-correlated as in the adjustment, and (Method 2) the calibration's
        // cross-covariance with the POS errors of these same images.
        let dg = georeference_with(
            &prepared.frame,
            &calibs,
            &prepared.images,
            &prepared.points,
            &GeorefOptions {
                pos_correlation_time_s: prepared.options.pos_correlation_time_s,
                ..GeorefOptions::default()
            },
            match &result {
                MethodResult::Integrated(r) => Some(r.as_ref()),
                MethodResult::TwoStep(_) => None,
            },
        );
        match &dg {
            Ok((_, t)) => tables.extend(t.iter().cloned().map(|mut t| {
                t.key = format!("direct_{}", t.key);
                t.title = format!("Direct georeferencing: {}", t.title);
                t
            })),
            Err(e) => eprintln!("boresight: warning: direct georeferencing failed: {e}"),
        }
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        let mut files = write_method_outputs(&dir, &result, &tables, a.force)?;
        for (ci, c) in calibs.iter().enumerate() {
            for f in &project.outputs.formats {
                match write_camera(&c.camera, *f, &WriteOptions::default()) {
                    Ok(w) => {
                        let name = format!("camera_{}.{}", project.cameras[ci].id, suffix(*f));
                        let p = dir.join(name);
                        write_atomic(&p, w.text.as_bytes(), a.force)?;
                        files.push(p);
                    }
                    Err(e) => {
                        if !quiet {
                            eprintln!("boresight: not written as {f:?}: {e}");
                        }
                    }
                }
            }
        }
        if project.outputs.report {
            let rows: Vec<_> = dg
                .as_ref()
                .map(|(run, _)| run.residuals.iter().map(|r| r.to_report()).collect())
                .unwrap_or_default();
            let data = boresight::system::run::report_data(
                &format!("{}: {}", project.name, result.name()),
                &prepared.images,
                &result,
                &rows,
            );
            files.extend(boresight::report::write_report(
                &dir,
                &data,
                &boresight::report::ReportOptions::default(),
                a.force,
            )?);
        }
        if first_json.is_none() {
            first_json = Some(std::fs::read_to_string(dir.join("result.json"))?);
        }
        if !quiet && !a.json {
            println!("== {} ({} images) ==", result.name(), prepared.images.len());
            for c in &calibs {
                print!("{}", calibration_text(c));
            }
            if let MethodResult::Integrated(r) = &result {
                println!(
                    "  σ0 {:.3} (χ² {}), rms_reprojection_px {:.4}, redundancy {}, {}",
                    r.sigma0,
                    if r.chi2_passed { "passed" } else { "FAILED" },
                    r.rms_reprojection_px,
                    r.redundancy,
                    r.summary.message
                );
                for w in &r.warnings {
                    println!("  warning: {w}");
                }
                if !r.rejected.is_empty() {
                    println!(
                        "  data snooping rejected {} image observation(s) (|w| > 3.29; listed in details.json, the report and tables/rejected.csv)",
                        r.rejected.len()
                    );
                }
            }
            print!("{}", tables_to_text(&tables, 4));
            println!("  wrote {} files to {}", files.len(), dir.display());
        }
    }
    if a.json {
        if let Some(j) = first_json {
            println!("{j}");
        }
    }
    Ok(code)
}

/// `boresight georef`.
pub fn run_georef(a: &GeorefArgs, quiet: bool) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&a.calibration)
        .with_context(|| format!("cannot read {}", a.calibration.display()))?;
    let rig = RigCalibration::from_json_str(&text)
        .with_context(|| format!("{}", a.calibration.display()))?;
    let (project, prepared) = load_prepared(&a.project, quiet)?;
    // Calibrations in the project's camera order, by id (a single camera matches any id).
    let calibs: Vec<SystemCalibration> = project
        .cameras
        .iter()
        .map(|c| {
            rig.camera(&c.id)
                .or_else(|| (rig.cameras.len() == 1).then(|| &rig.cameras[0]))
                .cloned()
                .ok_or_else(|| {
                    anyhow::anyhow!(
                        "{}: no calibration for camera {:?}",
                        a.calibration.display(),
                        c.id
                    )
                })
        })
        .collect::<anyhow::Result<_>>()?;
    let opts = GeorefOptions {
        pairs: match a.pairs {
            PairsArg::Consecutive => PairSelection::Consecutive,
            PairsArg::All => PairSelection::AllOverlapping,
            PairsArg::None => PairSelection::None,
        },
        // The POS errors of the images are time-correlated as the project says.
        pos_correlation_time_s: prepared.options.pos_correlation_time_s,
        ..GeorefOptions::default()
    };
    let (run, tables) = georeference(
        &prepared.frame,
        &calibs,
        &prepared.images,
        &prepared.points,
        &opts,
    )?;
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let json = serde_json::to_string_pretty(&run)?;
        write_atomic(&dir.join("georef.json"), json.as_bytes(), a.force)?;
        use boresight::report::table::{tables_to_csv, tables_to_json, tables_to_markdown};
        write_atomic(
            &dir.join("tables.txt"),
            tables_to_text(&tables, 4).as_bytes(),
            a.force,
        )?;
        write_atomic(
            &dir.join("tables.md"),
            tables_to_markdown(&tables, 4).as_bytes(),
            a.force,
        )?;
        write_atomic(
            &dir.join("tables.csv"),
            tables_to_csv(&tables).as_bytes(),
            a.force,
        )?;
        write_atomic(
            &dir.join("tables.json"),
            tables_to_json(&tables).as_bytes(),
            a.force,
        )?;
    }
    if a.json {
        println!("{}", boresight::report::table::tables_to_json(&tables));
    } else if !quiet {
        print!("{}", tables_to_text(&tables, 4));
        if !run.failures.is_empty() {
            println!("{} intersections failed", run.failures.len());
        }
    }
    Ok(if tables.is_empty() {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
