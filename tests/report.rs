//! Tests: report (statistics tables, figures, HTML in a headless browser, CLI).

use boresight::report::figures::{bin_residuals, text_available};
use boresight::report::stats::{checkpoint_tables, AxisStats};
use boresight::report::{
    html, table, write_report, CheckpointResidual, CorrelationMatrix, DistortionCurve,
    DistortionSample, Embed, ExposureStation, ImageResidual, ParameterEstimate, PointRole,
    ReportData, ReportError, ReportOptions, SensorSize, Summary, SummaryItem, TrajectoryPoint,
};
use proptest::prelude::*;
use std::path::Path;

// ------------------------------------------------------------------------------------------
// A small synthetic example, random with a fixed seed (the real pipeline feeds it later).
// ------------------------------------------------------------------------------------------

/// xorshift64* with Box–Muller normals: deterministic, no dependency.
struct Rng(u64);
impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1_u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

fn checkpoint(
    label: &str,
    role: PointRole,
    model: Option<&str>,
    rng: &mut Rng,
) -> CheckpointResidual {
    CheckpointResidual {
        label: label.to_string(),
        role,
        model: model.map(str::to_string),
        x_m: 100.0 * rng.uniform(),
        y_m: 60.0 * rng.uniform(),
        z_m: 2.0 * rng.uniform(),
        dx_m: 0.004 * rng.normal() - 0.001,
        dy_m: 0.003 * rng.normal(),
        dz_m: 0.002 * rng.normal() + 0.0009,
    }
}

/// The synthetic report: 3 stereo models of checkpoints, control points, 12 images with a
/// radial distortion pattern left in the residuals, a distortion curve, a correlation matrix,
/// a looped trajectory with exposure stations.
fn synthetic(seed: u64) -> ReportData {
    let mut rng = Rng(seed.max(1));
    let mut checkpoints = Vec::new();
    for (m, model) in ["6-7", "7-8", "8-9"].iter().enumerate() {
        for k in 0..8 {
            checkpoints.push(checkpoint(
                &format!("C{}", m * 8 + k + 1),
                PointRole::Check,
                Some(model),
                &mut rng,
            ));
        }
    }
    for k in 0..10 {
        checkpoints.push(checkpoint(
            &format!("G{}", k + 1),
            PointRole::Control,
            None,
            &mut rng,
        ));
    }
    let (w, h) = (3072.0, 2048.0);
    let mut image_residuals = Vec::new();
    for i in 0..12 {
        for _ in 0..40 {
            let (x, y) = (w * rng.uniform(), h * rng.uniform());
            // Unmodelled radial distortion: 0.5 px at the corners, plus noise.
            let (dx, dy) = ((x - w / 2.0) / (w / 2.0), (y - h / 2.0) / (w / 2.0));
            let r2 = dx * dx + dy * dy;
            image_residuals.push(ImageResidual {
                image: format!("img_{:04}.png", i + 1),
                x_px: x,
                y_px: y,
                ex_px: 0.3 * r2 * dx + 0.1 * rng.normal(),
                ey_px: 0.3 * r2 * dy + 0.1 * rng.normal(),
            });
        }
    }
    let samples = (0..=60)
        .map(|k| {
            let r = f64::from(k) * 1850.0 / 60.0;
            let rn = r / 1536.0;
            DistortionSample {
                radius_px: r,
                radial_px: r * (-0.08 * rn * rn + 0.01 * rn.powi(4)),
            }
        })
        .collect();
    let names: Vec<String> = [
        "f", "cx", "cy", "K1", "K2", "K3", "P1", "P2", "Θx", "Θy", "Θz",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    // A correlation matrix from a random covariance A·Aᵀ.
    let n = names.len();
    let a: Vec<Vec<f64>> = (0..n)
        .map(|_| (0..n).map(|_| rng.normal()).collect())
        .collect();
    let cov = |i: usize, j: usize| {
        (0..n).map(|k| a[i][k] * a[j][k]).sum::<f64>() + if i == j { 2.0 } else { 0.0 }
    };
    let values = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| cov(i, j) / (cov(i, i) * cov(j, j)).sqrt())
                .collect()
        })
        .collect();
    let trajectory: Vec<TrajectoryPoint> = (0..400)
        .map(|k| {
            let t = f64::from(k) * 0.05;
            TrajectoryPoint {
                t_s: Some(t),
                x_m: 50.0 + 45.0 * (0.3 * t).cos() + 10.0 * (0.9 * t).sin(),
                y_m: 30.0 + 30.0 * (0.3 * t).sin(),
                z_m: 0.0,
            }
        })
        .collect();
    let exposures = (0..12)
        .map(|i| {
            let p = trajectory[i * 30 + 10];
            let q = trajectory[i * 30 + 11];
            ExposureStation {
                image: format!("img_{:04}.png", i + 1),
                x_m: p.x_m,
                y_m: p.y_m,
                z_m: 1.5,
                heading_rad: Some((q.x_m - p.x_m).atan2(q.y_m - p.y_m)),
            }
        })
        .collect();
    ReportData {
        title: "Synthetic terrestrial calibration <test & check>".into(),
        summary: Summary {
            sigma0: Some(1.0213),
            rms_reprojection_px: Some(0.2871),
            converged: Some(true),
            iterations: Some(7),
            termination: Some("relative cost change below 1e-10".into()),
            n_observations: Some(480),
            items: vec![SummaryItem {
                name: "Boresight Θz".into(),
                value: "0.0123° ± 0.0004°".into(),
            }],
        },
        parameters: vec![
            ParameterEstimate {
                group: Some("camera".into()),
                name: "f".into(),
                value: 3456.789123,
                sigma: Some(0.0421),
                unit: "px".into(),
                fixed: false,
            },
            ParameterEstimate {
                group: Some("camera".into()),
                name: "K1".into(),
                value: -0.0812345,
                sigma: Some(0.00013),
                unit: String::new(),
                fixed: false,
            },
            ParameterEstimate {
                group: Some("camera".into()),
                name: "P1".into(),
                value: 0.0,
                sigma: None,
                unit: String::new(),
                fixed: true,
            },
            ParameterEstimate {
                group: Some("boresight".into()),
                name: "Θx".into(),
                value: 0.01234,
                sigma: Some(0.00041),
                unit: "deg".into(),
                fixed: false,
            },
        ],
        checkpoints,
        sensor: Some(SensorSize {
            width_px: 3072,
            height_px: 2048,
        }),
        image_residuals,
        distortion: vec![DistortionCurve {
            label: "Brown K1-K3".into(),
            valid_radius_px: Some(1700.0),
            samples,
        }],
        correlation: Some(CorrelationMatrix { names, values }),
        trajectory,
        exposures,
        rejected: vec![boresight::report::RejectedObservation {
            kind: "image point".into(),
            image: Some("img_0003.png".into()),
            label: Some("17".into()),
            w: 6.25,
            redundancy_number: 0.61,
            residual_px: Some([2.5, -1.0]),
        }],
    }
}

// ------------------------------------------------------------------------------------------
// Statistics
// ------------------------------------------------------------------------------------------

#[test]
fn axis_stats_by_hand() {
    // 1, 2, 3, 6: mean 3, deviations −2 −1 0 3 → Σ = 14, s² = 14/3; Σd² = 50 → RMS √12.5.
    let s = AxisStats::from_values(&[1.0, 2.0, 3.0, 6.0]).unwrap();
    assert!((s.mean - 3.0).abs() < 1e-15);
    assert_eq!((s.min, s.max), (1.0, 6.0));
    assert!((s.std_dev.unwrap() - (14.0_f64 / 3.0).sqrt()).abs() < 1e-15);
    assert!((s.rms - 12.5_f64.sqrt()).abs() < 1e-15);
    // One value: no sample standard deviation.
    let one = AxisStats::from_values(&[-0.25]).unwrap();
    assert_eq!(one.std_dev, None);
    assert_eq!(one.rms, 0.25);
    assert!(AxisStats::from_values(&[]).is_none());
}

/// A naive two-pass reference: mean first, then the squared deviations.
fn naive(v: &[f64]) -> (f64, f64, f64, f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let rms = (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
    let min = v.iter().copied().fold(f64::INFINITY, f64::min);
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (mean, min, max, var.sqrt(), rms)
}

proptest! {
    #[test]
    fn axis_stats_match_two_pass(v in prop::collection::vec(-5.0..5.0_f64, 2..200), offset in -1e3..1e3_f64) {
        let v: Vec<f64> = v.iter().map(|x| x + offset).collect();
        let s = AxisStats::from_values(&v).unwrap();
        let (mean, min, max, sd, rms) = naive(&v);
        let tol = 1e-9 * (1.0 + offset.abs());
        prop_assert!((s.mean - mean).abs() <= tol);
        prop_assert_eq!(s.min, min);
        prop_assert_eq!(s.max, max);
        prop_assert!((s.std_dev.unwrap() - sd).abs() <= 1e-9 * (1.0 + sd));
        prop_assert!((s.rms - rms).abs() <= tol);
    }
}

#[test]
fn tables_group_by_role_and_model() {
    let data = synthetic(7);
    let tables = checkpoint_tables(&data.checkpoints);
    let keys: Vec<&str> = tables.iter().map(|t| t.key.as_str()).collect();
    assert_eq!(
        keys,
        [
            "check_overall",
            "check_model_6-7",
            "check_model_7-8",
            "check_model_8-9",
            "control_overall"
        ]
    );
    assert_eq!(tables[0].stats.n, 24);
    assert_eq!(tables[4].stats.n, 10);
    assert_eq!(
        tables[1].title,
        "Statistics of Check Point Residuals for Model # 6-7"
    );
    // Per-model statistics are those of that model's points alone.
    let dz: Vec<f64> = data
        .checkpoints
        .iter()
        .filter(|c| c.model.as_deref() == Some("7-8"))
        .map(|c| c.dz_m)
        .collect();
    let (mean, min, max, sd, rms) = naive(&dz);
    let z = tables[2].stats.axes[2];
    assert!((z.mean - mean).abs() < 1e-15 && z.min == min && z.max == max);
    assert!((z.std_dev.unwrap() - sd).abs() < 1e-15 && (z.rms - rms).abs() < 1e-15);
}

/// The seed's Table 4 ("Statistics of Check Point Residuals"): header
/// `Coordinate Component | dX | dY | dZ`, rows Minimum, Maximum, Average, RMS (m). Our text
/// table must have that header, those rows in that order (Average is our Mean) plus the Std Dev
/// row, and right-aligned numeric columns.
#[test]
fn text_table_follows_seed_table4_layout() {
    const SEED_ROWS: [&str; 4] = ["Minimum", "Maximum", "Average", "RMS (m)"];
    let pts: Vec<CheckpointResidual> = [
        (-0.009, -0.088, -0.003),
        (0.0045, 0.009, 0.0045),
        (0.001, 0.0, 0.0),
    ]
    .iter()
    .enumerate()
    .map(|(i, &(dx, dy, dz))| CheckpointResidual {
        label: format!("T{i}"),
        role: PointRole::Check,
        model: None,
        x_m: 0.0,
        y_m: 0.0,
        z_m: 0.0,
        dx_m: dx,
        dy_m: dy,
        dz_m: dz,
    })
    .collect();
    let t = &checkpoint_tables(&pts)[0];
    let text = table::to_text(t, 4);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 7, "{text}");
    assert!(lines[0].ends_with("(n = 3)"));
    let header: Vec<&str> = lines[1]
        .split("  ")
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect();
    assert_eq!(
        header,
        ["Coordinate Component", "dX (m)", "dY (m)", "dZ (m)"]
    );
    let labels: Vec<&str> = lines[2..].iter().map(|l| l[..20].trim()).collect();
    let ours: Vec<&str> = labels
        .iter()
        .map(|l| if *l == "Mean" { "Average" } else { l })
        .collect();
    let mut it = ours.iter();
    assert!(SEED_ROWS.iter().all(|r| it.any(|o| o == r)), "{labels:?}");
    assert!(labels.contains(&"Std Dev (n-1)"));
    // Right alignment: every line has the same length.
    assert!(
        lines[1..].iter().all(|l| l.len() == lines[1].len()),
        "{text}"
    );
    // Values: min/max of dY are the seed's −0.0880 and 0.0090.
    assert!(
        lines[2].contains("-0.0880") && lines[3].contains("0.0090"),
        "{text}"
    );
}

#[test]
fn parameter_tables_round_to_sigma() {
    let data = synthetic(31);
    let text = table::parameters_to_text(&data.parameters);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "camera");
    assert!(lines[1].starts_with("Parameter") && lines[1].contains("Std Dev"));
    // σ = 0.0421 → two significant digits, 0.042, value to the same place.
    assert!(
        lines[2].contains("3456.789")
            && lines[2].contains("0.042")
            && !lines[2].contains("3456.7891"),
        "{text}"
    );
    assert!(
        lines[3].contains("-0.08123") && lines[3].contains("0.00013"),
        "{text}"
    );
    assert!(lines[4].contains("fixed"), "{text}");
    assert!(text.contains("\nboresight\n"));
    let csv = table::parameters_to_csv(&data.parameters);
    assert!(
        csv.lines().nth(1) == Some("camera,f,3456.789123,0.0421,px,false"),
        "{csv}"
    );
    let md = table::parameters_to_markdown(&data.parameters);
    assert!(md.contains("| Θx | 0.01234 | 0.00041 | deg |"), "{md}");
}

#[test]
fn per_image_rms_is_opencv_definition() {
    let data = synthetic(37);
    let rms = html::image_rms(&data);
    assert_eq!(rms.len(), 12);
    for (name, n, r) in rms {
        let e: Vec<f64> = data
            .image_residuals
            .iter()
            .filter(|o| o.image == name)
            .map(|o| o.ex_px.powi(2) + o.ey_px.powi(2))
            .collect();
        assert_eq!(n, e.len());
        assert!((r - (e.iter().sum::<f64>() / e.len() as f64).sqrt()).abs() < 1e-12);
    }
}

#[test]
fn csv_json_markdown_carry_the_statistics() {
    let data = synthetic(11);
    let tables = checkpoint_tables(&data.checkpoints);
    // CSV: full precision, parses back to the computed values.
    let csv = table::tables_to_csv(&tables);
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("table,role,model,n,statistic,dx_m,dy_m,dz_m")
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), tables.len() * 5);
    let rms_row = rows
        .iter()
        .find(|r| r[0] == "check_model_8-9" && r[4] == "rms")
        .unwrap();
    assert_eq!(rms_row[2], "8-9");
    assert_eq!(rms_row[3], "8");
    let z: f64 = rms_row[7].parse().unwrap();
    assert_eq!(z, tables[3].stats.axes[2].rms);
    // JSON round trip.
    let json: serde_json::Value = serde_json::from_str(&table::tables_to_json(&tables)).unwrap();
    assert_eq!(
        json[0]["stats"]["axes"][0]["mean"].as_f64().unwrap(),
        tables[0].stats.axes[0].mean
    );
    // Markdown: a header, alignment row and five rows per table.
    let md = table::to_markdown(&tables[0], 4);
    assert!(md.contains("| Coordinate Component | dX (m) | dY (m) | dZ (m) |"));
    assert_eq!(md.lines().filter(|l| l.starts_with('|')).count(), 7);
    assert!(md.contains(&format!("| RMS (m) | {:.4} |", tables[0].stats.axes[0].rms)));
}

// ------------------------------------------------------------------------------------------
// Figures
// ------------------------------------------------------------------------------------------

#[test]
fn binned_sensor_means_by_hand() {
    let o = |x: f64, y: f64, ex: f64, ey: f64| ImageResidual {
        image: "a".into(),
        x_px: x,
        y_px: y,
        ex_px: ex,
        ey_px: ey,
    };
    let obs = [
        o(10.0, 10.0, 1.0, 0.0),
        o(40.0, 5.0, 3.0, 2.0),
        o(150.0, 90.0, -1.0, -1.0),
        o(250.0, 5.0, 0.5, 0.5),
    ];
    // 200 × 100 frame, 2 × 2 cells; the last point lies outside and goes to the right column.
    let cells = bin_residuals(&obs, 200.0, 100.0, 2, 2);
    assert_eq!(cells[0].count, 2);
    assert_eq!((cells[0].ex_px, cells[0].ey_px), (2.0, 1.0));
    assert_eq!(cells[1].count, 1);
    assert_eq!(cells[2].count, 0);
    assert_eq!((cells[3].count, cells[3].ex_px), (1, -1.0));
}

fn png_stats(png: &[u8]) -> (u32, u32, usize) {
    let img = image::load_from_memory(png).unwrap().to_rgb8();
    let colours: std::collections::HashSet<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    (img.width(), img.height(), colours.len())
}

#[test]
fn figures_render_svg_and_png() {
    let data = synthetic(3);
    let text = text_available();
    let figs = boresight::report::build_figures(&data, &ReportOptions::default()).unwrap();
    let keys: Vec<&str> = figs.iter().map(|f| f.key.as_str()).collect();
    assert_eq!(
        keys,
        [
            "checkpoint_residuals",
            "control_residuals",
            "image_residuals",
            "sensor_residuals",
            "coverage",
            "distortion",
            "correlation",
            "trajectory"
        ]
    );
    for f in &figs {
        assert!(
            f.svg.contains("<svg") && f.svg.contains("</svg>"),
            "{}",
            f.key
        );
        let (w, h, colours) = png_stats(&f.png);
        assert!(w >= 400 && h >= 300, "{}: {w}x{h}", f.key);
        assert!(
            colours > 8,
            "{}: PNG looks blank ({colours} colours)",
            f.key
        );
        // The SVG has the same size as the PNG.
        assert!(
            f.svg.contains(&format!("width=\"{w}\"")) && f.svg.contains(&format!("height=\"{h}\"")),
            "{}",
            f.key
        );
    }
    if text {
        // Glyphs really reach the PNG: the title strip differs from the text-free drawing.
        let bare = boresight::report::build_figures(
            &data,
            &ReportOptions {
                figure_text: Some(false),
                ..ReportOptions::default()
            },
        )
        .unwrap();
        for (a, b) in figs.iter().zip(&bare) {
            let (a, b) = (
                image::load_from_memory(&a.png).unwrap().to_rgb8(),
                image::load_from_memory(&b.png).unwrap().to_rgb8(),
            );
            let differing = (0..a.width())
                .flat_map(|x| (0..36).map(move |y| (x, y)))
                .filter(|&(x, y)| a.get_pixel(x, y) != b.get_pixel(x, y))
                .count();
            assert!(
                differing > 200,
                "no title text drawn in the PNG ({differing} px)"
            );
        }
        assert!(figs[0].svg.contains("Easting (m)"));
        assert!(figs[6].svg.contains("K1") && figs[6].svg.contains("Θz"));
        assert!(figs[2].svg.contains("img_0012.png (40)"));
    } else {
        println!("no font on this machine: figures drawn without text");
    }
}

#[test]
fn figures_without_text_have_no_text_elements() {
    let data = synthetic(5);
    let options = ReportOptions {
        figure_text: Some(false),
        ..ReportOptions::default()
    };
    let figs = boresight::report::build_figures(&data, &options).unwrap();
    assert_eq!(figs.len(), 8);
    for f in &figs {
        assert!(!f.svg.contains("<text"), "{} has text", f.key);
        assert!(png_stats(&f.png).2 > 8, "{}", f.key);
    }
}

/// The residual map scale: the scale arrow is a 1-2-5 number not above the largest horizontal
/// residual; the SVG has one marker and one arrow head per point plus the legend arrow.
#[test]
fn residual_map_scale_is_nice_and_bounded() {
    let data = synthetic(9);
    let map = boresight::report::figures::ResidualMap::new(&data.checkpoints, PointRole::Check);
    let (scale, len, zmax) = map.scale();
    let hmax = map
        .points
        .iter()
        .map(|p| p.dx_m.hypot(p.dy_m))
        .fold(0.0, f64::max);
    assert!(len <= hmax && len > hmax / 5.0, "{len} {hmax}");
    let mantissa = len / 10_f64.powf(len.log10().floor());
    assert!(
        [1.0, 2.0, 5.0].iter().any(|m| (mantissa - m).abs() < 1e-9),
        "{len}"
    );
    assert!(
        scale > 100.0,
        "mm residuals on a 100 m map need a large exaggeration: {scale}"
    );
    assert_eq!(
        zmax,
        map.points.iter().map(|p| p.dz_m.abs()).fold(0.0, f64::max)
    );
}

// ------------------------------------------------------------------------------------------
// HTML and files
// ------------------------------------------------------------------------------------------

#[test]
fn html_is_self_contained_and_escaped() {
    let data = synthetic(13);
    let page = html::render(&data);
    assert!(page.starts_with("<!DOCTYPE html>"));
    assert!(page.contains("Synthetic terrestrial calibration &lt;test &amp; check&gt;"));
    assert!(!page.contains("<test & check>"));
    for external in ["src=\"http", "href=\"http", "<link", "@import", "url(http"] {
        assert!(!page.contains(external), "external resource: {external}");
    }
    assert_eq!(page.matches("<figure class=\"fig\"").count(), 8);
    assert!(page.contains("1.021") && page.contains("0.287 px") && page.contains("converged"));
    assert!(page.contains("Statistics of Check Point Residuals for Model # 7-8"));
    // The data-snooping rejections are listed.
    assert!(page.contains("<section id=\"rejected\">") && page.contains("img_0003.png"));
    assert!(page.contains("<td>6.25</td><td>0.610</td><td>(2.500, -1.000)</td>"));
    // PNG embedding: data URIs that decode to the figures' PNGs.
    let options = ReportOptions {
        embed: Embed::Png,
        ..ReportOptions::default()
    };
    let r = boresight::report::render_report(&data, &options).unwrap();
    assert_eq!(r.html.matches("src=\"data:image/png;base64,").count(), 8);
    assert!(r.html.contains(&html::base64(&r.figures[0].png)));
}

#[test]
fn base64_matches_rfc4648_vectors() {
    for (input, out) in [
        ("", ""),
        ("f", "Zg=="),
        ("fo", "Zm8="),
        ("foo", "Zm9v"),
        ("foob", "Zm9vYg=="),
        ("fooba", "Zm9vYmE="),
        ("foobar", "Zm9vYmFy"),
    ] {
        assert_eq!(html::base64(input.as_bytes()), out);
    }
}

#[test]
fn report_json_errors_name_the_place() {
    let err =
        ReportData::from_json("{\"title\": \"x\",\n \"checkpoint\": []}", "r.json").unwrap_err();
    match err {
        ReportError::Json { path, line, .. } => assert_eq!((path.as_str(), line), ("r.json", 2)),
        e => panic!("{e}"),
    }
    let bad = "{\"title\": \"x\", \"correlation\": {\"names\": [\"a\", \"b\"], \"values\": [[1.0, 0.2]]}}";
    match ReportData::from_json(bad, "r.json").unwrap_err() {
        ReportError::Invalid { field, .. } => assert_eq!(field, "correlation.values"),
        e => panic!("{e}"),
    }
    // The minimal document is just a title.
    let d = ReportData::from_json("{\"title\": \"only\"}", "r.json").unwrap();
    assert!(d.checkpoints.is_empty());
    // And the synthetic data round-trip through JSON.
    let s = synthetic(2);
    // Compared through the JSON text: serde_json's default float parsing may differ from the
    // original in the last bit.
    let text = serde_json::to_string(&s).unwrap();
    let back = ReportData::from_json(&text, "x").unwrap();
    assert!(back.title == s.title && back.checkpoints.len() == s.checkpoints.len());
    assert!(back.image_residuals.len() == s.image_residuals.len() && back.correlation.is_some());
    let close = back
        .checkpoints
        .iter()
        .zip(&s.checkpoints)
        .all(|(a, b)| (a.dz_m - b.dz_m).abs() <= 1e-15 && a.label == b.label);
    assert!(close, "JSON round trip changed the checkpoints");
}

#[test]
fn write_report_refuses_to_overwrite_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let data = synthetic(17);
    let written = write_report(dir.path(), &data, &ReportOptions::default(), false).unwrap();
    for name in [
        "report.html",
        "figures/coverage.svg",
        "figures/trajectory.png",
        "tables/checkpoint_stats.csv",
        "tables/checkpoint_stats.md",
        "tables/image_rms.csv",
        "tables/rejected.csv",
    ] {
        assert!(dir.path().join(name).is_file(), "{name}");
    }
    let rejected = std::fs::read_to_string(dir.path().join("tables/rejected.csv")).unwrap();
    assert_eq!(
        rejected.lines().nth(1),
        Some("1,image point,img_0003.png,17,6.25,0.61,2.5,-1")
    );
    assert_eq!(written.len(), 1 + 16 + 4 + 3 + 1 + 1);
    let err = write_report(dir.path(), &data, &ReportOptions::default(), false).unwrap_err();
    assert!(matches!(err, ReportError::Output(_)), "{err}");
    write_report(dir.path(), &data, &ReportOptions::default(), true).unwrap();
}

#[test]
fn cli_report_writes_the_folder() {
    let dir = tempfile::tempdir().unwrap();
    let exe = env!("CARGO_BIN_EXE_boresight");
    std::fs::write(
        dir.path().join("report.json"),
        serde_json::to_string_pretty(&synthetic(19)).unwrap(),
    )
    .unwrap();
    let out = std::process::Command::new(exe)
        .arg("report")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let md = std::fs::read_to_string(dir.path().join("tables/checkpoint_stats.md")).unwrap();
    assert!(md.contains("Model # 8-9"));
    // Again without --force: error exit 2 naming the file; with --force: success.
    let again = std::process::Command::new(exe)
        .arg("report")
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    let forced = std::process::Command::new(exe)
        .args(["report", "--force"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(forced.status.success());
    // A broken report.json: exit 2 with file and line.
    std::fs::write(dir.path().join("report.json"), "{\"title\": 3}").unwrap();
    let bad = std::process::Command::new(exe)
        .args(["report", "--force"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("report.json:1:"));
}

// ------------------------------------------------------------------------------------------
// Headless browser
// ------------------------------------------------------------------------------------------

const CHROMIUM: &str = "/usr/bin/chromium";

fn chromium(args: &[&str], url: &str) -> std::process::Output {
    let profile = tempfile::tempdir().unwrap();
    let user_data = format!("--user-data-dir={}", profile.path().display());
    std::process::Command::new(CHROMIUM)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--virtual-time-budget=10000",
        ])
        .arg(&user_data)
        .args(args)
        .arg(url)
        .output()
        .unwrap()
}

fn attr(dom: &str, name: &str) -> Option<usize> {
    let i = dom.find(&format!("{name}=\""))? + name.len() + 2;
    dom[i..].split('"').next()?.parse().ok()
}

fn check_in_browser(page: &Path, data: &ReportData, n_figures: usize) {
    let out = chromium(&["--dump-dom"], &format!("file://{}", page.display()));
    let dom = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "chromium failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        attr(&dom, "data-figures-total"),
        Some(n_figures),
        "DOM: {}",
        &dom[..dom.len().min(2000)]
    );
    assert_eq!(
        attr(&dom, "data-figures-loaded"),
        Some(n_figures),
        "not every figure loaded"
    );
    let tables = checkpoint_tables(&data.checkpoints);
    for t in &tables {
        assert!(
            dom.contains(&format!("{:.4}", t.stats.axes[2].rms)),
            "{} missing",
            t.key
        );
    }
    assert!(dom.contains("Model # 6-7"));
    assert!(dom.contains("3456.789") && dom.contains("boresight"));
}

#[test]
fn html_report_renders_in_headless_chromium() {
    if !Path::new(CHROMIUM).exists() {
        println!("SKIPPED html_report_renders_in_headless_chromium: {CHROMIUM} not installed");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let data = synthetic(23);
    for (embed, name) in [(Embed::Svg, "svg.html"), (Embed::Png, "png.html")] {
        let options = ReportOptions {
            embed,
            ..ReportOptions::default()
        };
        let r = boresight::report::render_report(&data, &options).unwrap();
        let page = dir.path().join(name);
        std::fs::write(&page, &r.html).unwrap();
        check_in_browser(&page, &data, r.figures.len());
    }
    // A broken figure must be detected: a PNG data URI with garbage does not load.
    let r = boresight::report::render_report(
        &data,
        &ReportOptions {
            embed: Embed::Png,
            ..ReportOptions::default()
        },
    )
    .unwrap();
    let b64 = html::base64(&r.figures[1].png);
    let broken = r.html.replacen(&b64, "AAAA", 1);
    let page = dir.path().join("broken.html");
    std::fs::write(&page, broken).unwrap();
    let out = chromium(&["--dump-dom"], &format!("file://{}", page.display()));
    let dom = String::from_utf8_lossy(&out.stdout);
    assert_eq!(attr(&dom, "data-figures-loaded"), Some(r.figures.len() - 1));
    // A screenshot for a human look (set BORESIGHT_REPORT_SCREENSHOT=path.png).
    if let Ok(shot) = std::env::var("BORESIGHT_REPORT_SCREENSHOT") {
        let page = dir.path().join("svg.html");
        let out = chromium(
            &[&format!("--screenshot={shot}"), "--window-size=1280,10000"],
            &format!("file://{}", page.display()),
        );
        assert!(out.status.success());
    }
}

/// On a machine without fonts (simulated with a fontconfig file that lists an empty font
/// folder) the report is still written, with figures drawn without text.
#[test]
fn cli_report_without_fonts_draws_figures_without_text() {
    let dir = tempfile::tempdir().unwrap();
    let fonts = dir.path().join("fonts");
    std::fs::create_dir_all(fonts.join("empty")).unwrap();
    let conf = fonts.join("fonts.conf");
    std::fs::write(
        &conf,
        format!(
            "<?xml version=\"1.0\"?>\n<fontconfig><dir>{0}/empty</dir><cachedir>{0}/cache</cachedir></fontconfig>\n",
            fonts.display()
        ),
    )
    .unwrap();
    let out_dir = dir.path().join("r");
    std::fs::create_dir_all(&out_dir).unwrap();
    std::fs::write(
        out_dir.join("report.json"),
        serde_json::to_string(&synthetic(29)).unwrap(),
    )
    .unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_boresight"))
        .args(["report", "-q"])
        .arg(&out_dir)
        .env("FONTCONFIG_FILE", &conf)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let svg = std::fs::read_to_string(out_dir.join("figures/trajectory.svg")).unwrap();
    assert!(svg.contains("<svg") && !svg.contains("<text"));
    let page = std::fs::read_to_string(out_dir.join("report.html")).unwrap();
    assert_eq!(page.matches("<figure class=\"fig\"").count(), 8);
}

/// Degenerate inputs still render: one point with zero residual, zero image residuals, a
/// 1 × 1 correlation matrix, a one-sample distortion curve, a single trajectory point.
#[test]
fn degenerate_inputs_render() {
    let data = ReportData {
        title: "edge".into(),
        checkpoints: vec![CheckpointResidual {
            label: "only".into(),
            role: PointRole::Check,
            model: Some("1-2".into()),
            x_m: 5.0,
            y_m: 5.0,
            z_m: 0.0,
            dx_m: 0.0,
            dy_m: 0.0,
            dz_m: 0.0,
        }],
        image_residuals: vec![ImageResidual {
            image: "a".into(),
            x_px: 10.0,
            y_px: 10.0,
            ex_px: 0.0,
            ey_px: 0.0,
        }],
        distortion: vec![DistortionCurve {
            label: "d".into(),
            valid_radius_px: None,
            samples: vec![DistortionSample {
                radius_px: 0.0,
                radial_px: 0.0,
            }],
        }],
        correlation: Some(CorrelationMatrix {
            names: vec!["f".into()],
            values: vec![vec![1.0]],
        }),
        trajectory: vec![TrajectoryPoint {
            t_s: None,
            x_m: 1.0,
            y_m: 1.0,
            z_m: 0.0,
        }],
        ..ReportData::default()
    };
    let r = boresight::report::render_report(&data, &ReportOptions::default()).unwrap();
    assert_eq!(r.figures.len(), 7);
    let text = table::to_text(&r.tables[0], 4);
    let sd_line = text.lines().find(|l| l.starts_with("Std Dev")).unwrap();
    assert_eq!(
        sd_line.split_whitespace().skip(3).collect::<Vec<_>>(),
        ["-", "-", "-"]
    );
    assert!(!text.contains("-0.0000"));
    let csv = table::tables_to_csv(&r.tables);
    assert!(csv.contains(",std_dev,,,\n"), "{csv}");
}

/// Per-image panels: the 95th percentile of |e| is drawn at 10 % of the frame width, and the
/// legend arrow is a 1-2-5 number.
#[test]
fn image_panel_scale_follows_the_95th_percentile() {
    let data = synthetic(41);
    let panels = boresight::report::figures::ImageResidualPanels {
        obs: &data.image_residuals,
        sensor: data.sensor,
    };
    let (scale, len) = panels.scale();
    let mut m: Vec<f64> = data
        .image_residuals
        .iter()
        .map(|o| o.ex_px.hypot(o.ey_px))
        .collect();
    m.sort_by(f64::total_cmp);
    let p95 = m[(m.len() as f64 * 0.95) as usize];
    assert!((scale * p95 - 0.1 * 3072.0).abs() < 1e-9, "{scale} {p95}");
    let mantissa = len / 10_f64.powf(len.log10().floor());
    assert!(
        [1.0, 2.0, 5.0].iter().any(|v| (mantissa - v).abs() < 1e-9)
            && len <= 2.5 * p95
            && len > 0.5 * p95
    );
}
