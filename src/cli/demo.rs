//! `boresight demo`: the seed's experiments on simulated data, no input needed.
//!
//! - default (terrestrial): simulate the van test (33 convergent images of the cage at ~4 m,
//!   SBET/SMRMSG with time-correlated errors), write it as files with a project file, then run
//!   exactly what `boresight calibrate` does on it — detect the coded targets in the rendered
//!   images, label the uncoded ones from the cage, calibrate camera, boresight and lever arm by both methods — and georeference
//!   directly; print the results next to the truth, with σ, and the seed's tables.
//! - `--airborne`: the calibration flight (uncoded ground marks: their measurements are
//!   simulated from the true projections with 0.1 px noise, not detected); calibrate on day 1,
//!   check day 2 with the day-1 parameters (the seed's stability test).
//! - `--terrestrial-to-air`: the terrestrial calibration applied to a simulated flight of the
//!   same camera and IMU (the seed's Tables 5 and 6).
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use boresight::calib::result::SystemCalibration;
use boresight::camera::io::{write_camera, CameraFormat, WriteOptions as CamWrite};
use boresight::camera::{AnyLens, Camera, LensModel};
use boresight::georef::GeorefOptions;
use boresight::project::Method;
use boresight::report::table::tables_to_text;
use boresight::sim::dataset::camera_files;
use boresight::sim::{
    build_scenario, write_dataset, ImageFormat, Scenario, ScenarioConfig, WriteOptions,
};
use boresight::system::run::{georeference, georeference_with, MethodResult};
use boresight::system::simulated::{simulated_campaign, Campaign, CampaignOptions};
use boresight::system::{integrated, two_step, SystemImage, SystemOptions};

/// Arguments of `boresight demo`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  boresight demo\n  boresight demo --airborne\n  \
    boresight demo --terrestrial-to-air\n  boresight demo --out demo-data   (keep the simulated files)\n\n\
    The terrestrial demo writes a complete simulated project (images, pos/sbet.out, \
    pos/smrmsg.out, pos/events.csv, control.toml, camera_initial.json, project.toml) and runs \
    `boresight calibrate` on it, so `boresight calibrate DIR/project.toml` repeats it."
)]
pub struct DemoArgs {
    /// The flight instead of the van test: calibrate on day 1, check day 2.
    #[arg(long, conflicts_with = "terrestrial_to_air")]
    pub airborne: bool,
    /// Apply the terrestrial calibration to a simulated flight.
    #[arg(long)]
    pub terrestrial_to_air: bool,
    /// Folder for the simulated project (default: a new folder in the system's temp dir).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Random seed of the simulation.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Overwrite files in --out.
    #[arg(long)]
    pub force: bool,
}

fn lens(w: u32, h: u32) -> anyhow::Result<AnyLens> {
    Ok(super::simulate::default_camera(w, h)?.lens)
}

/// The initial camera a user would start from: the spec sheet's focal length (1 % off), the
/// principal point at the image centre, no distortion.
fn initial_camera(truth: &Camera) -> Camera {
    let mut c = truth.clone();
    if let AnyLens::OpenCv(m) = &mut c.lens {
        m.fx = (m.fx * 1.01).round();
        m.fy = m.fx;
        m.cx = (f64::from(c.width_px) - 1.0) / 2.0;
        m.cy = (f64::from(c.height_px) - 1.0) / 2.0;
        m.dist.iter_mut().for_each(|d| *d = 0.0);
    }
    c
}

fn row(name: &str, truth: f64, est: [(f64, Option<f64>); 2], unit: &str, scale: f64) -> String {
    let cell = |(v, s): (f64, Option<f64>)| match s {
        Some(s) => format!("{:>11.5} ± {:<8.5}", v * scale, s * scale),
        None => format!("{:>11.5}{:10}", v * scale, ""),
    };
    format!(
        "  {name:<10} {:>11.5}   {}   {}  {unit}\n",
        truth * scale,
        cell(est[0]),
        cell(est[1])
    )
}

/// The comparison of both methods with the truth.
fn truth_table(
    true_theta: [f64; 3],
    true_lever: [f64; 3],
    true_cam: &Camera,
    m2: &SystemCalibration,
    m1: &SystemCalibration,
) -> String {
    let mut t =
        String::from("               truth        Method 2 (integrated)     Method 1 (two-step)\n");
    let (s2, s1) = (m2.sigma(), m1.sigma());
    let th2 = [
        m2.angles.theta_x_rad,
        m2.angles.theta_y_rad,
        m2.angles.theta_z_rad,
    ];
    let th1 = [
        m1.angles.theta_x_rad,
        m1.angles.theta_y_rad,
        m1.angles.theta_z_rad,
    ];
    for (k, n) in ["Θx", "Θy", "Θz"].iter().enumerate() {
        t.push_str(&row(
            n,
            true_theta[k],
            [(th2[k], s2.map(|s| s[k])), (th1[k], s1.map(|s| s[k]))],
            "deg",
            180.0 / std::f64::consts::PI,
        ));
    }
    for (k, n) in ["lever x", "lever y", "lever z"].iter().enumerate() {
        t.push_str(&row(
            n,
            true_lever[k],
            [
                (m2.lever_arm_body_m[k], s2.map(|s| s[3 + k])),
                (m1.lever_arm_body_m[k], s1.map(|s| s[3 + k])),
            ],
            "m",
            1.0,
        ));
    }
    let names = true_cam.lens.param_specs();
    let (tv, v2, v1) = (
        true_cam.lens.params(),
        m2.camera.lens.params(),
        m1.camera.lens.params(),
    );
    for k in 0..names.len().min(4) {
        t.push_str(&row(
            names[k].name,
            tv[k],
            [(v2[k], None), (v1[k], None)],
            "px",
            1.0,
        ));
    }
    t
}

fn write_project(
    dir: &std::path::Path,
    s: &Scenario<AnyLens>,
    truth_cam: &Camera,
    force: bool,
) -> anyhow::Result<PathBuf> {
    use boresight::io_util::write_atomic;
    // The control file in the mapping frame (ENU at the simulator's origin).
    let mut cage = s.config.cage.clone();
    for t in &mut cage.targets {
        t.xyz_m = s.world_from_cage(&t.xyz_m);
        t.normal = s.world_from_cage_rotation * t.normal;
    }
    write_atomic(
        &dir.join("control.toml"),
        boresight::cage::cage_to_toml(&cage).as_bytes(),
        force,
    )?;
    let init = write_camera(
        &initial_camera(truth_cam),
        CameraFormat::Json,
        &CamWrite::default(),
    )?;
    write_atomic(
        &dir.join("camera_initial.json"),
        init.text.as_bytes(),
        force,
    )?;
    let control: Vec<String> = cage
        .targets
        .iter()
        .filter(|t| t.role != Some(boresight::cage::Role::Check))
        .map(|t| t.label.to_string())
        .collect();
    let lever = s
        .config
        .mount
        .lever_arm_body_m
        .map(|v| (v / 0.05).round() * 0.05);
    let project = format!(
        r#"# Simulated van test written by `boresight demo` (seed {seed}).
[project]
name = "boresight demo: terrestrial"
origin = {{ lat_deg = {lat:.10}, lon_deg = {lon:.10}, h_m = {h:.4} }}
output_dir = "results"

[[camera]]
id = "cam0"
initial = "camera_initial.json"
images = {{ folder = "images", glob = "*.png" }}
family = "metashape12"
fix = []

[pos]
gps_week = {week}

[pos.trajectory]
sbet = "pos/sbet.out"
smrmsg = "pos/smrmsg.out"

[pos.exposure]
source = "events"
csv = "pos/events.csv"

[control]
file = "control.toml"
coordinates = "local"
control = [{control}]
checkpoints = "all-others"

[mount]
preset = "forward-looking"
boresight_deg = [0.0, 0.0, 0.0]
boresight_sigma_deg = [1.0, 1.0, 1.0]
# The measured lever arm (tape, 5 cm).
lever_arm_m = [{lx:.2}, {ly:.2}, {lz:.2}]
lever_arm_sigma_m = [0.05, 0.05, 0.05]
free = ["boresight", "lever_arm"]

[adjustment]
method = "integrated"
pos_correlation_time_s = {tau}
max_iterations = 100

[outputs]
formats = ["opencv", "json"]
report = false
"#,
        seed = s.config.seed,
        lat = s.tangent.lat_rad.to_degrees(),
        lon = s.tangent.lon_rad.to_degrees(),
        h = s.tangent.h_m,
        week = s.gps_week,
        control = control
            .iter()
            .map(|l| format!("\"{l}\""))
            .collect::<Vec<_>>()
            .join(", "),
        lx = lever.x,
        ly = lever.y,
        lz = lever.z,
        tau = s.config.noise.correlation_time_s,
    );
    let p = dir.join("project.toml");
    write_atomic(&p, project.as_bytes(), force)?;
    Ok(p)
}

/// Prints the overall tables and the first `models` per-model tables (the seed's layout).
fn print_tables(tables: &[boresight::report::stats::StatsTable], models: usize, decimals: usize) {
    let overall: Vec<_> = tables
        .iter()
        .filter(|t| t.model.is_none())
        .cloned()
        .collect();
    print!("{}", tables_to_text(&overall, decimals));
    let per: Vec<_> = tables
        .iter()
        .filter(|t| t.model.is_some())
        .take(models)
        .cloned()
        .collect();
    print!("{}", tables_to_text(&per, decimals));
}

/// Runs `boresight demo`.
pub fn run(a: DemoArgs, quiet: bool) -> anyhow::Result<ExitCode> {
    let t0 = std::time::Instant::now();
    if a.airborne {
        return airborne(&a, quiet, t0);
    }
    let (w, h) = (3000, 2000);
    let truth_cam = Camera {
        lens: lens(w, h)?,
        width_px: w,
        height_px: h,
    };
    let mut cfg = ScenarioConfig::terrestrial(truth_cam.lens.clone(), w, h);
    cfg.seed = a.seed;
    let s = build_scenario(cfg)?;
    let dir = match &a.out {
        Some(d) => d.clone(),
        None => std::env::temp_dir().join(format!("boresight-demo-{}", std::process::id())),
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    if !quiet {
        eprintln!(
            "simulating the van test: {} images of the cage at ~4 m into {}",
            s.exposures.len(),
            dir.display()
        );
    }
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(s.exposures.len() as u64)
    };
    write_dataset(
        &s,
        &dir,
        &WriteOptions {
            render: true,
            force: a.force,
            format: ImageFormat::Png,
            extra_files: camera_files(&truth_cam),
        },
        |i, _| bar.set_position(i as u64),
    )?;
    bar.finish_and_clear();
    let project_path = write_project(&dir, &s, &truth_cam, a.force)?;
    if !quiet {
        eprintln!(
            "rendered in {:.1} s; detecting and calibrating {}",
            t0.elapsed().as_secs_f64(),
            project_path.display()
        );
    }
    let (_project, prepared) = super::system::load_prepared(&project_path, quiet)?;
    let m2 = super::system::run_method(&prepared, Method::Integrated, quiet)?;
    let m1 = super::system::run_method(&prepared, Method::TwoStep, quiet)?;
    let (c2, c1) = (m2.calibrations(), m1.calibrations());
    let m = &s.config.mount;
    println!(
        "\nboresight demo: the seed's terrestrial test, simulated ({} images, {} coded-target measurements)\n",
        prepared.images.len(),
        prepared.images.iter().map(|i| i.points.len()).sum::<usize>()
    );
    print!(
        "{}",
        truth_table(
            m.boresight_rad,
            [
                m.lever_arm_body_m.x,
                m.lever_arm_body_m.y,
                m.lever_arm_body_m.z
            ],
            &truth_cam,
            &c2[0],
            &c1[0]
        )
    );
    if let MethodResult::Integrated(r) = &m2 {
        println!(
            "\n  Method 2: σ0 {:.3}, rms_reprojection_px {:.4}, {} iterations",
            r.sigma0, r.rms_reprojection_px, r.summary.iterations
        );
        for w in &r.warnings {
            println!("  warning: {w}");
        }
    }
    if let MethodResult::TwoStep(v) = &m1 {
        let sp = v[0].spread;
        println!(
            "  Method 1: spread over images Θ {:.4}° {:.4}° {:.4}°, lever {:.4} {:.4} {:.4} m ({:.1} effective images)",
            sp[0].to_degrees(),
            sp[1].to_degrees(),
            sp[2].to_degrees(),
            sp[3],
            sp[4],
            sp[5],
            v[0].effective_images
        );
    }
    // As `boresight calibrate` does: the POS errors time-correlated with the project's τ, and
    // Method 2's cross-covariance with the POS errors of these same images.
    let m2_result = match &m2 {
        MethodResult::Integrated(r) => Some(r.as_ref()),
        MethodResult::TwoStep(_) => None,
    };
    let correlated = GeorefOptions {
        pos_correlation_time_s: prepared.options.pos_correlation_time_s,
        ..GeorefOptions::default()
    };
    for (name, c, r) in [("Method 2", &c2, m2_result), ("Method 1", &c1, None)] {
        let (_, tables) = georeference_with(
            &prepared.frame,
            c,
            &prepared.images,
            &prepared.points,
            &correlated,
            r,
        )?;
        println!("\nDirect georeferencing with {name}'s calibration (no control; estimated − surveyed, m):");
        print_tables(&tables, 2, 4);
    }
    if a.terrestrial_to_air {
        terrestrial_to_air(&a, &c2[0], quiet)?;
    }
    println!(
        "\nfinished in {:.1} s; the simulated project is in {} (boresight calibrate {} repeats it)",
        t0.elapsed().as_secs_f64(),
        dir.display(),
        project_path.display()
    );
    Ok(ExitCode::SUCCESS)
}

fn airborne_campaign(
    seed: u64,
    theta: Option<([f64; 3], nalgebra::Vector3<f64>)>,
) -> anyhow::Result<Campaign> {
    let (w, h) = (3000, 2000);
    let mut cfg = ScenarioConfig::airborne(lens(w, h)?, w, h);
    cfg.seed = seed;
    if let Some((t, l)) = theta {
        cfg.mount.boresight_rad = t;
        cfg.mount.lever_arm_body_m = l;
    }
    let s = build_scenario(cfg)?;
    Ok(simulated_campaign(
        &s,
        &CampaignOptions {
            pixel_sigma_px: 0.1,
            // The ground marks are about 2 px in radius from 500 m.
            min_radius_px: 0.0,
            seed,
            ..CampaignOptions::default()
        },
    ))
}

fn split_days(images: &[SystemImage], c: &Campaign) -> (Vec<SystemImage>, Vec<SystemImage>) {
    let _ = c;
    images.iter().cloned().partition(|i| {
        i.pos
            .strip
            .as_deref()
            .is_some_and(|s| s.starts_with("day 1"))
    })
}

fn airborne(a: &DemoArgs, quiet: bool, t0: std::time::Instant) -> anyhow::Result<ExitCode> {
    let c = airborne_campaign(a.seed, None)?;
    let (day1, day2) = split_days(&c.images, &c);
    if !quiet {
        eprintln!(
            "simulated flight: {} images on day 1 (500 m), {} on day 2 (800 m), 60 ground marks; measurements simulated (0.1 px)",
            day1.len(),
            day2.len()
        );
    }
    let progress = super::ui::AdjustmentProgress::new("day-1 bundles", quiet);
    let mut opts = SystemOptions {
        pos_correlation_time_s: c.pos_correlation_time_s,
        ..SystemOptions::default()
    };
    opts.solver.observer = progress.observer();
    let mut cam = c.camera.clone();
    // A flight calibration starts from the lab calibration of the camera: here the truth
    // with the principal distance 0.5 % off (a flat field gives the two-step resections no
    // start from a distortion-free guess).
    if let AnyLens::OpenCv(m) = &mut cam.initial.lens {
        m.fx *= 1.005;
        m.fy *= 1.005;
    }
    // From one flying height the lever arm is not separable from the principal distance and
    // the GNSS heights: as in the seed, it is measured (1 cm) and held.
    cam.lever_arm_body_m = c.true_lever_arm_m.map(|v| (v * 100.0).round() / 100.0);
    cam.free_lever_arm = [false; 3];
    let r2 = integrated(
        &c.frame,
        std::slice::from_ref(&cam),
        &day1,
        &c.points,
        &opts,
    )?;
    let r1 = two_step(
        &c.frame,
        std::slice::from_ref(&cam),
        &day1,
        &c.points,
        &opts,
    )?;
    progress.finish();
    println!(
        "\nboresight demo --airborne: calibration on day 1 ({} images)\n",
        day1.len()
    );
    print!(
        "{}",
        truth_table(
            c.true_boresight_rad,
            [
                c.true_lever_arm_m.x,
                c.true_lever_arm_m.y,
                c.true_lever_arm_m.z
            ],
            &c.true_camera,
            &r2.calibrations[0],
            &r1[0].calibration
        )
    );
    println!(
        "  Method 2: σ0 {:.3}, rms_reprojection_px {:.4}",
        r2.sigma0, r2.rms_reprojection_px
    );
    for w in &r2.warnings {
        println!("  warning: {w}");
    }
    for (name, cal) in [
        ("Method 2", &r2.calibrations[0]),
        ("Method 1", &r1[0].calibration),
    ] {
        let (_, tables) = georeference(
            &c.frame,
            std::slice::from_ref(cal),
            &day2,
            &c.points,
            &GeorefOptions {
                pos_correlation_time_s: c.pos_correlation_time_s,
                ..GeorefOptions::default()
            },
        )?;
        println!("\nDay 2 directly georeferenced with day-1 {name} parameters (estimated − surveyed, m):");
        print_tables(&tables, 0, 3);
    }
    println!("\nfinished in {:.1} s", t0.elapsed().as_secs_f64());
    Ok(ExitCode::SUCCESS)
}

fn terrestrial_to_air(a: &DemoArgs, cal: &SystemCalibration, quiet: bool) -> anyhow::Result<()> {
    // The same camera and IMU remounted for the flight: the nominal mount changes to nadir,
    // the boresight angles (relative to the nominal mount) and the lever arm stay.
    let theta = [
        cal.angles.theta_x_rad,
        cal.angles.theta_y_rad,
        cal.angles.theta_z_rad,
    ];
    let truth_t = ScenarioConfig::terrestrial(lens(3000, 2000)?, 3000, 2000).mount;
    let c = airborne_campaign(
        a.seed + 100,
        Some((truth_t.boresight_rad, truth_t.lever_arm_body_m)),
    )?;
    let mut air = cal.clone();
    air.mount = c.camera.mount;
    air.refresh_body_from_cam();
    air.angles = boresight::geom::BoresightAngles::new(theta[0], theta[1], theta[2]);
    air.refresh_body_from_cam();
    if !quiet {
        eprintln!(
            "applying the terrestrial calibration to a simulated flight ({} images)",
            c.images.len()
        );
    }
    let (_, tables) = georeference(
        &c.frame,
        std::slice::from_ref(&air),
        &c.images,
        &c.points,
        &GeorefOptions {
            pos_correlation_time_s: c.pos_correlation_time_s,
            ..GeorefOptions::default()
        },
    )?;
    println!("\nTerrestrial calibration applied to the flight (the seed's Tables 5 and 6; estimated − surveyed, m):");
    print_tables(&tables, 2, 3);
    Ok(())
}
