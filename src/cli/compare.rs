//! `boresight compare A B`: the projection difference of two camera files, in mrcal's manner
//! (see `boresight::camera::compare`), with a heatmap and a vector-field figure.
use anyhow::Context;
use boresight::camera::compare::{compare, CompareOptions, Comparison};
use boresight::camera::io::{read_camera, ReadOptions};
use boresight::io_util::write_atomic;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `boresight compare`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:
  boresight compare cal/camera.yml sim/camera.yml
  boresight compare a.cameramodel b.yml --heatmap diff.png --vectors diff_vectors.png
  boresight compare a.yml b.yml --focus-radius 0 --json")]
pub struct CompareArgs {
    /// Camera A (any supported camera file): the grid spans its imager.
    pub a: PathBuf,
    /// Camera B, with the same image size.
    pub b: PathBuf,
    /// Write a heatmap of the difference length over the imager (PNG).
    #[arg(long, value_name = "OUT.png")]
    pub heatmap: Option<PathBuf>,
    /// Write the difference vectors over the imager (PNG).
    #[arg(long, value_name = "OUT.png")]
    pub vectors: Option<PathBuf>,
    /// Radius (px) around the imager centre whose rays fit the rotation between the cameras;
    /// 0: no fit (identity). Default min(W, H)/6, as mrcal.
    #[arg(long, value_name = "R")]
    pub focus_radius: Option<f64>,
    /// Grid points across the imager (rows follow from the aspect ratio, as mrcal).
    #[arg(long, value_name = "N", default_value_t = 60)]
    pub gridn: usize,
    /// Print the summary as JSON (keys mean_px, rms_px, max_px, …).
    #[arg(long)]
    pub json: bool,
    /// Accept lossy camera reads (e.g. Metashape terms we cannot represent).
    #[arg(long)]
    pub allow_lossy: bool,
    /// Overwrite existing figures.
    #[arg(long)]
    pub force: bool,
}

/// Runs `boresight compare`.
///
/// # Errors
/// Unreadable cameras, different image sizes, a bad grid or focus radius, or a figure that
/// cannot be drawn or written (exit code 2).
pub fn run(a: CompareArgs, quiet: bool) -> anyhow::Result<ExitCode> {
    let ro = ReadOptions {
        allow_lossy: a.allow_lossy,
        ..ReadOptions::default()
    };
    let cam_a = read_camera(&a.a, &ro).with_context(|| format!("reading {}", a.a.display()))?;
    let cam_b = read_camera(&a.b, &ro).with_context(|| format!("reading {}", a.b.display()))?;
    let opts = CompareOptions {
        gridn_width: a.gridn,
        focus_radius: a.focus_radius,
        ..CompareOptions::default()
    };
    let c = compare(&cam_a.camera, &cam_b.camera, &opts)?;
    // Refuse before drawing anything.
    for p in [&a.heatmap, &a.vectors].into_iter().flatten() {
        if !a.force && p.exists() {
            anyhow::bail!("{} exists; pass --force to overwrite it", p.display());
        }
    }
    let text = text_available();
    if let Some(p) = &a.heatmap {
        let png = render(&c, text, Figure::Heatmap)?;
        write_atomic(p, &png, a.force)?;
    }
    if let Some(p) = &a.vectors {
        let png = render(&c, text, Figure::Vectors)?;
        write_atomic(p, &png, a.force)?;
    }
    if a.json {
        let v = serde_json::json!({
            "a": a.a, "b": a.b,
            "width_px": c.width_px, "height_px": c.height_px,
            "gridn_width": c.gridn_width, "gridn_height": c.gridn_height,
            "focus_center": c.focus_center, "focus_radius": c.focus_radius,
            "fit_count": c.fit_count, "r10": c.r10,
            "valid_count": c.valid_count,
            "mean_px": c.mean_px, "rms_px": c.rms_px, "max_px": c.max_px,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else if !quiet {
        println!(
            "grid {}×{} over {}×{} px; {}",
            c.gridn_width,
            c.gridn_height,
            c.width_px,
            c.height_px,
            if c.focus_radius == 0.0 {
                "no rotation fit".to_string()
            } else {
                format!(
                    "rotation fitted to {} points within {:.1} px of ({:.1}, {:.1}): r = [{:.3e}, {:.3e}, {:.3e}] rad",
                    c.fit_count,
                    c.focus_radius,
                    c.focus_center[0],
                    c.focus_center[1],
                    c.r10[0],
                    c.r10[1],
                    c.r10[2]
                )
            }
        );
        println!(
            "difference over {} of {} points: mean {:.4} px, rms {:.4} px, max {:.4} px",
            c.valid_count,
            c.points.len(),
            c.mean_px,
            c.rms_px,
            c.max_px
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Which figure to draw.
#[derive(Clone, Copy, PartialEq)]
enum Figure {
    Heatmap,
    Vectors,
}

fn text_available() -> bool {
    boresight::report::figures::text_available()
}

/// A viridis-like colour map, `t` in [0, 1].
fn viridis(t: f64) -> RGBColor {
    const STOPS: [(u8, u8, u8); 6] = [
        (68, 1, 84),
        (65, 68, 135),
        (42, 120, 142),
        (34, 168, 132),
        (122, 209, 81),
        (253, 231, 37),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let lerp = |a: u8, b: u8| (f64::from(a) + f * (f64::from(b) - f64::from(a))).round() as u8;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    RGBColor(lerp(a.0, b.0), lerp(a.1, b.1), lerp(a.2, b.2))
}

/// Draws one figure into a PNG (RGB, 8 bit).
fn render(c: &Comparison, text: bool, fig: Figure) -> anyhow::Result<Vec<u8>> {
    // Width 1100 px; the plot area keeps the imager's aspect ratio (margins 2×15, y labels 65,
    // colour bar 150, caption ≈ 35 and x labels 45).
    let w = 1100_u32;
    let plot_w = f64::from(w) - 95.0 - if fig == Figure::Heatmap { 150.0 } else { 0.0 };
    let plot_h = plot_w * f64::from(c.height_px) / f64::from(c.width_px);
    let h = (plot_h + 110.0).clamp(200.0, 2000.0) as u32;
    let mut buf = vec![0_u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        draw(&root, c, text, fig).map_err(|e| anyhow::anyhow!("drawing the figure: {e}"))?;
        root.present()
            .map_err(|e| anyhow::anyhow!("drawing the figure: {e}"))?;
    }
    let mut png = Vec::new();
    {
        use image::ImageEncoder;
        image::codecs::png::PngEncoder::new(&mut png)
            .write_image(&buf, w, h, image::ExtendedColorType::Rgb8)
            .context("encoding the PNG")?;
    }
    Ok(png)
}

type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn draw(
    root: &DrawingArea<BitMapBackend, Shift>,
    c: &Comparison,
    text: bool,
    fig: Figure,
) -> DrawResult {
    root.fill(&WHITE)?;
    let (wpx, hpx) = (f64::from(c.width_px), f64::from(c.height_px));
    let max = if c.max_px.is_finite() && c.max_px > 0.0 {
        c.max_px
    } else {
        1.0
    };
    let (main, bar) = if fig == Figure::Heatmap {
        let (m, b) = root.split_horizontally(root.dim_in_pixel().0 - 150);
        (m, Some(b))
    } else {
        (root.clone(), None)
    };
    let step_x = (wpx - 1.0) / (c.gridn_width - 1) as f64;
    let step_y = (hpx - 1.0) / (c.gridn_height - 1) as f64;
    let mut b = ChartBuilder::on(&main);
    b.margin(15);
    if text {
        let title = match fig {
            Figure::Heatmap => format!(
                "Projection difference |q1 − q0| (px): mean {:.3}, rms {:.3}, max {:.3}",
                c.mean_px, c.rms_px, c.max_px
            ),
            Figure::Vectors => format!(
                "Projection difference q1 − q0, arrows ×{:.2} (longest {:.3} px)",
                arrow_scale(step_x, step_y, max),
                c.max_px
            ),
        };
        b.caption(title, ("sans-serif", 20))
            .x_label_area_size(45)
            .y_label_area_size(65);
    }
    let mut chart = b.build_cartesian_2d(-0.5..wpx - 0.5, hpx - 0.5..-0.5)?;
    let mut mesh = chart.configure_mesh();
    mesh.disable_mesh();
    if text {
        mesh.x_desc("x (px, pixel centres from 0)")
            .y_desc("y (px, down)")
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15));
    } else {
        mesh.disable_x_axis().disable_y_axis();
    }
    mesh.draw()?;

    match fig {
        Figure::Heatmap => {
            chart.draw_series(c.points.iter().map(|p| {
                let col = match p.diff_len() {
                    Some(l) => viridis(l / max).filled(),
                    None => RGBColor(200, 200, 200).filled(),
                };
                let (x0, x1) = (
                    (p.q[0] - step_x / 2.0).max(-0.5),
                    (p.q[0] + step_x / 2.0).min(wpx - 0.5),
                );
                let (y0, y1) = (
                    (p.q[1] - step_y / 2.0).max(-0.5),
                    (p.q[1] + step_y / 2.0).min(hpx - 0.5),
                );
                Rectangle::new([(x0, y0), (x1, y1)], col)
            }))?;
        }
        Figure::Vectors => {
            let s = arrow_scale(step_x, step_y, max);
            let ink = RGBColor(20, 40, 140);
            for p in &c.points {
                let Some(d) = p.diff else {
                    chart.draw_series(std::iter::once(Cross::new((p.q[0], p.q[1]), 3, RED)))?;
                    continue;
                };
                let tip = (p.q[0] + s * d[0], p.q[1] + s * d[1]);
                chart.draw_series(std::iter::once(Circle::new(
                    (p.q[0], p.q[1]),
                    1,
                    ink.filled(),
                )))?;
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(p.q[0], p.q[1]), tip],
                    ink,
                )))?;
                // Arrow head: two short strokes at ±25° from the shaft, 30 % of its length.
                let (dx, dy) = (tip.0 - p.q[0], tip.1 - p.q[1]);
                let len = dx.hypot(dy);
                if len > 0.0 {
                    let (ux, uy) = (dx / len, dy / len);
                    let hl = 0.3 * len;
                    for a in [25.0_f64.to_radians(), -25.0_f64.to_radians()] {
                        let (ca, sa) = (a.cos(), a.sin());
                        let (bx, by) = (-(ux * ca - uy * sa), -(ux * sa + uy * ca));
                        chart.draw_series(std::iter::once(PathElement::new(
                            vec![tip, (tip.0 + hl * bx, tip.1 + hl * by)],
                            ink,
                        )))?;
                    }
                }
            }
        }
    }
    // The focus region.
    if c.focus_radius > 0.0 {
        let n = 180;
        let circle: Vec<(f64, f64)> = (0..=n)
            .map(|i| {
                let t = i as f64 / n as f64 * std::f64::consts::TAU;
                (
                    c.focus_center[0] + c.focus_radius * t.cos(),
                    c.focus_center[1] + c.focus_radius * t.sin(),
                )
            })
            .collect();
        let col = if fig == Figure::Heatmap {
            WHITE
        } else {
            RGBColor(200, 60, 20)
        };
        chart.draw_series(std::iter::once(PathElement::new(
            circle,
            col.stroke_width(2),
        )))?;
    }

    if let Some(bar) = bar {
        let mut b = ChartBuilder::on(&bar);
        b.margin_top(60).margin_bottom(60).margin_right(20);
        if text {
            b.y_label_area_size(60).caption("px", ("sans-serif", 16));
        }
        let mut cb = b.build_cartesian_2d(0.0..1.0, 0.0..max)?;
        let mut mesh = cb.configure_mesh();
        mesh.disable_mesh().disable_x_axis();
        if text {
            mesh.label_style(("sans-serif", 14)).y_labels(8);
        } else {
            mesh.disable_y_axis();
        }
        mesh.draw()?;
        let n = 200;
        cb.draw_series((0..n).map(|i| {
            let (t0, t1) = (i as f64 / n as f64, (i + 1) as f64 / n as f64);
            Rectangle::new(
                [(0.0, t0 * max), (1.0, t1 * max)],
                viridis((t0 + t1) / 2.0).filled(),
            )
        }))?;
    }
    Ok(())
}

/// The arrow scale: the longest difference is drawn 1.8 grid steps long.
fn arrow_scale(step_x: f64, step_y: f64, max: f64) -> f64 {
    1.8 * step_x.min(step_y) / max
}
