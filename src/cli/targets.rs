//! `boresight targets list|print`: code tables and printable sheets.
use anyhow::{bail, Context};
use boresight::io_util::{write_atomic, OutputError};
use boresight::targets::sheet::{self, PageSize, SheetSpec};
use boresight::targets::{mirror_code, parse_id_list, Family, Polarity};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Target subcommands.
#[derive(clap::Subcommand, Debug)]
pub enum TargetsCommand {
    /// Print the code table of a family: one `number code` line per target (decimal
    /// canonical code; sector s filled iff bit s is set, counter-clockwise from 3 o'clock).
    #[command(after_help = "Examples:
  boresight targets list --family metashape12
  boresight targets list --family aicon14 --json")]
    List(ListArgs),
    /// Write a printable sheet (SVG at exact scale, or PDF for a `.pdf` name).
    #[command(after_help = "Examples:
  boresight targets print --family metashape12 --ids 1-60 --dot-radius-mm 4 -o sheet.pdf
  boresight targets print --family uncoded --dot-radius-mm 3 --page A3 -o dots.svg
  boresight targets print --family aicon14 --dot-radius-mm 5 -o s.svg --json   # files written, layout")]
    Print(PrintArgs),
}

/// Arguments of `boresight targets list`.
#[derive(clap::Args, Debug)]
pub struct ListArgs {
    /// Family: metashape12, metashape14, metashape16, metashape20, aicon12, aicon14.
    #[arg(long)]
    pub family: String,
    /// Print JSON (with ring radii, symmetry and mirror ids) instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Colours on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum PolarityArg {
    /// Black dot and sectors on white paper.
    BlackOnWhite,
    /// White dot and sectors on a black square.
    WhiteOnBlack,
}

/// Arguments of `boresight targets print`.
#[derive(clap::Args, Debug)]
pub struct PrintArgs {
    /// Family: metashape12, metashape14, metashape16, metashape20, aicon12, aicon14, or
    /// `uncoded` for plain dots.
    #[arg(long)]
    pub family: String,
    /// Target numbers: a list of numbers and ranges, e.g. `1-60` or `1,5,9-12`. Default: the
    /// whole family (coded) or one full page (uncoded, numbered from 1).
    #[arg(long)]
    pub ids: Option<String>,
    /// Radius of the centre dot in millimetres.
    #[arg(long)]
    pub dot_radius_mm: f64,
    /// Paper: A4, A3, A2, Letter, or WxH in mm (e.g. 300x200).
    #[arg(long, default_value = "A4")]
    pub page: String,
    /// Page margin in millimetres.
    #[arg(long, default_value_t = SheetSpec::DEFAULT_MARGIN_MM)]
    pub margin_mm: f64,
    /// Colours.
    #[arg(long, value_enum, default_value = "black-on-white")]
    pub polarity: PolarityArg,
    /// Output file, `.svg` or `.pdf`. Several SVG pages are written as NAME-1.svg,
    /// NAME-2.svg, …; a PDF holds all pages.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Overwrite existing files.
    #[arg(long)]
    pub force: bool,
    /// Print the files written and the layout as JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs a targets subcommand.
pub fn run(c: TargetsCommand) -> anyhow::Result<ExitCode> {
    match c {
        TargetsCommand::List(a) => list(&a),
        TargetsCommand::Print(a) => print(&a),
    }
}

fn list(a: &ListArgs) -> anyhow::Result<ExitCode> {
    let f = Family::from_name(&a.family)?;
    let out = std::io::stdout();
    let mut out = std::io::BufWriter::new(out.lock());
    if a.json {
        let targets: Vec<serde_json::Value> = f
            .codes()
            .iter()
            .enumerate()
            .map(|(i, &code)| {
                let id = i as u32 + 1;
                serde_json::json!({
                    "id": id,
                    "code": code,
                    "binary": format!("{code:0width$b}", width = f.bits() as usize),
                    "rotationally_symmetric": f.is_rotationally_symmetric(id),
                    "mirror_id": f.id_of(mirror_code(code, f.bits())),
                })
            })
            .collect();
        let (inner, outer) = f.ring_radii();
        let doc = serde_json::json!({
            "family": f,
            "bits": f.bits(),
            "count": f.count(),
            "ring_radii": {"inner": inner, "outer": outer, "unit": "dot radius"},
            "targets": targets,
        });
        serde_json::to_writer_pretty(&mut out, &doc)?;
        writeln!(out)?;
    } else {
        for (i, code) in f.codes().iter().enumerate() {
            writeln!(out, "{} {}", i + 1, code)?;
        }
    }
    out.flush()?;
    Ok(ExitCode::SUCCESS)
}

/// Output files for `pages` pages: the name itself for one page, else NAME-1.ext, ….
fn page_paths(output: &Path, pages: usize) -> Vec<PathBuf> {
    if pages <= 1 {
        return vec![output.to_path_buf()];
    }
    let stem = output
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "sheet".into());
    let ext = output
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    (1..=pages)
        .map(|i| output.with_file_name(format!("{stem}-{i}{ext}")))
        .collect()
}

fn print(a: &PrintArgs) -> anyhow::Result<ExitCode> {
    let family = if a.family.trim().eq_ignore_ascii_case("uncoded") {
        None
    } else {
        Some(Family::from_name(&a.family).map_err(|e| anyhow::anyhow!("{e}, or uncoded"))?)
    };
    let page = PageSize::parse(&a.page)?;
    let polarity = match a.polarity {
        PolarityArg::BlackOnWhite => Polarity::BlackOnWhite,
        PolarityArg::WhiteOnBlack => Polarity::WhiteOnBlack,
    };
    let ids = match (&a.ids, family) {
        (Some(text), _) => parse_id_list(text).context("--ids")?,
        (None, Some(f)) => (1..=f.count()).collect(),
        (None, None) => {
            // One full page: lay out a single dot to learn the grid.
            let probe = sheet::layout(&SheetSpec {
                family: None,
                ids: vec![1],
                dot_radius_mm: a.dot_radius_mm,
                polarity,
                page,
                margin_mm: a.margin_mm,
            })?;
            (1..=(probe.grid.0 * probe.grid.1) as u32).collect()
        }
    };
    let spec = SheetSpec {
        family,
        ids,
        dot_radius_mm: a.dot_radius_mm,
        polarity,
        page,
        margin_mm: a.margin_mm,
    };
    let layout = sheet::layout(&spec)?;
    let is_pdf = a
        .output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("pdf"));
    let is_svg = a
        .output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("svg"));
    if !is_pdf && !is_svg {
        bail!(
            "{}: the output name must end in .svg or .pdf",
            a.output.display()
        );
    }
    let files: Vec<(PathBuf, Vec<u8>)> = if is_pdf {
        vec![(a.output.clone(), sheet::render_pdf(&layout))]
    } else {
        page_paths(&a.output, layout.pages.len())
            .into_iter()
            .enumerate()
            .map(|(i, p)| (p, sheet::render_svg(&layout, i).into_bytes()))
            .collect()
    };
    // Refuse before writing anything, so a refused run leaves no partial set of pages.
    if !a.force {
        if let Some((p, _)) = files.iter().find(|(p, _)| p.exists()) {
            return Err(OutputError::Exists { path: p.clone() }.into());
        }
    }
    for (p, bytes) in &files {
        write_atomic(p, bytes, a.force)?;
        if !a.json {
            println!("{}", p.display());
        }
    }
    if a.json {
        let v = serde_json::json!({
            "files": files.iter().map(|(p, _)| p.display().to_string()).collect::<Vec<_>>(),
            "family": family,
            "ids": spec.ids,
            "pages": layout.pages.len(),
            "grid": [layout.grid.0, layout.grid.1],
            "dot_radius_mm": spec.dot_radius_mm,
            "scale_bar_mm": layout.scale_bar_mm,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(ExitCode::SUCCESS);
    }
    eprintln!(
        "{} target(s) on {} page(s), {} x {} per page; print at 100 % (actual size) and check the {} mm scale bar",
        spec.ids.len(),
        layout.pages.len(),
        layout.grid.0,
        layout.grid.1,
        layout.scale_bar_mm
    );
    Ok(ExitCode::SUCCESS)
}
