//! Surveyed calibration cages and control fields: one TOML file format, its reader (with
//! validation that names the file, line and field), its writer, and generators for the shipped
//! files in `calib-cages/`.
//!
//! # The format (`calib-cages/README.md` has the same text)
//! ```toml
//! format = "boresight-cage"      # required, exactly this
//! version = 1                    # required, 1
//! name = "terrestrial-cage"      # required
//! description = "…"              # optional
//! frame = "local"                # "local" (an arbitrary right-handed frame, Z up) or "enu"
//! dot_radius_m = 0.006           # printed centre-dot radius of every target, metres (> 0)
//!
//! [origin]                       # required when frame = "enu": the ENU tangent point (WGS84)
//! lat_deg = 43.5933
//! lon_deg = -79.6425
//! h_m = 160.0
//!
//! [[target]]
//! label = 17                     # integer ≥ 1, unique; a coded target's label is its number
//! family = "metashape12"         # a family name (see targets::Family) or "uncoded"
//! xyz_m = [1.0, 0.0, 0.5]        # centre of the centre dot, metres, in `frame`
//! sigma_m = [0.0002, 0.0002, 0.0002]  # survey σ of X, Y, Z, metres (> 0)
//! normal = [0.0, -1.0, 0.0]      # outward normal of the print (towards the viewer), any length ≠ 0
//! role = "control"               # optional: "control" or "check"
//! dot_radius_m = 0.3             # optional, overrides the file's dot_radius_m
//!
//! [[scale_bar]]
//! from = 1                       # labels of the two end targets (must exist, differ)
//! to = 2
//! distance_m = 1.20004           # > 0
//! sigma_m = 0.00005              # > 0
//! ```
//! The in-plane orientation of a print (needed to render a coded ring) is fixed by the rule of
//! [`CageTarget::print_axes`]: the print's "up" is the frame's +Z projected onto the target
//! plane, or +Y when the normal is within 10° of ±Z.
//!
//! The reader rejects unknown keys, duplicate labels, an unknown family, a coded label that is
//! not a number of its family, σ or radius that is not positive and finite, a zero normal, and
//! a scale bar that names an unknown label; [`CageError`] names the file, the 1-based line and
//! column, and the field.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::Deserialize;
use toml::Spanned;

use crate::targets::Family;

/// Errors of the cage reader and writer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CageError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The TOML does not parse or does not have the expected shape.
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line (0 when unknown).
        line: usize,
        /// 1-based column (0 when unknown).
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// A value is not acceptable.
    #[error("{path}:{line}:{column}: field `{field}`: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The field, e.g. `target[3].family`.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The cage could not be written.
    #[error(transparent)]
    Output(#[from] crate::io_util::OutputError),
}

/// The coordinate frame of a cage file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CageFrame {
    /// An arbitrary local right-handed frame with Z up (a cage's survey frame).
    Local,
    /// A local east-north-up tangent frame at [`Cage::origin`].
    Enu,
}

/// WGS84 origin of an ENU cage frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CageOrigin {
    /// Geodetic latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees (east positive).
    pub lon_deg: f64,
    /// Ellipsoidal height, metres.
    pub h_m: f64,
}

/// Role of a point in an adjustment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Used as control.
    Control,
    /// Held out as an independent check point.
    Check,
}

/// What is printed at a target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TargetKind {
    /// A coded ring target of a family; its number is the target's label.
    Coded(Family),
    /// A plain dot (or a ground mark).
    Uncoded,
}

/// One surveyed target.
#[derive(Debug, Clone, PartialEq)]
pub struct CageTarget {
    /// Label (≥ 1, unique in the file; a coded target's number).
    pub label: u32,
    /// What is printed.
    pub kind: TargetKind,
    /// Centre of the dot in the cage frame, metres.
    pub xyz_m: Vector3<f64>,
    /// Survey σ of X, Y, Z, metres.
    pub sigma_m: Vector3<f64>,
    /// Unit outward normal of the print (pointing towards the viewer).
    pub normal: Vector3<f64>,
    /// Role, if given.
    pub role: Option<Role>,
    /// Printed centre-dot radius, metres.
    pub dot_radius_m: f64,
}

impl CageTarget {
    /// The print's in-plane axes `(x_print, y_print)` in the cage frame: y on the print (its
    /// "up") is +Z projected onto the target plane, or +Y when the normal is within 10° of ±Z;
    /// x = y × normal, so (x, y, normal) is right-handed and x is "right" for a viewer facing
    /// the print.
    #[must_use]
    pub fn print_axes(&self) -> (Vector3<f64>, Vector3<f64>) {
        let n = self.normal;
        let up = if n.z.abs() > 10f64.to_radians().cos() {
            Vector3::y()
        } else {
            Vector3::z()
        };
        let y = (up - n * n.dot(&up)).normalize();
        let x = y.cross(&n);
        (x, y)
    }
}

/// A scale bar between two targets.
#[derive(Debug, Clone, PartialEq)]
pub struct ScaleBar {
    /// Label of one end.
    pub from: u32,
    /// Label of the other end.
    pub to: u32,
    /// Calibrated distance, metres.
    pub distance_m: f64,
    /// σ of the distance, metres.
    pub sigma_m: f64,
}

/// A cage or control field.
#[derive(Debug, Clone, PartialEq)]
pub struct Cage {
    /// Name.
    pub name: String,
    /// Optional description (one line).
    pub description: Option<String>,
    /// The coordinate frame.
    pub frame: CageFrame,
    /// WGS84 origin (required for [`CageFrame::Enu`]).
    pub origin: Option<CageOrigin>,
    /// Default printed dot radius, metres.
    pub dot_radius_m: f64,
    /// The targets, in file order.
    pub targets: Vec<CageTarget>,
    /// Scale bars.
    pub scale_bars: Vec<ScaleBar>,
}

impl Cage {
    /// The target with `label`.
    #[must_use]
    pub fn target(&self, label: u32) -> Option<&CageTarget> {
        self.targets.iter().find(|t| t.label == label)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCage {
    format: Spanned<String>,
    version: Spanned<i64>,
    name: String,
    description: Option<String>,
    frame: Spanned<String>,
    dot_radius_m: Spanned<f64>,
    origin: Option<RawOrigin>,
    #[serde(default)]
    target: Vec<RawTarget>,
    #[serde(default)]
    scale_bar: Vec<RawBar>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOrigin {
    lat_deg: Spanned<f64>,
    lon_deg: Spanned<f64>,
    h_m: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTarget {
    label: Spanned<i64>,
    family: Spanned<String>,
    xyz_m: Spanned<[f64; 3]>,
    sigma_m: Spanned<[f64; 3]>,
    normal: Spanned<[f64; 3]>,
    role: Option<Spanned<String>>,
    dot_radius_m: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBar {
    from: Spanned<i64>,
    to: Spanned<i64>,
    distance_m: Spanned<f64>,
    sigma_m: Spanned<f64>,
}

/// 1-based (line, column) of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(offset, |p| offset - p - 1) + 1;
    (line, col)
}

struct Ctx<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Ctx<'_> {
    fn err(&self, span: std::ops::Range<usize>, field: String, message: String) -> CageError {
        let (line, column) = line_col(self.text, span.start);
        CageError::Invalid {
            path: self.path.to_path_buf(),
            line,
            column,
            field,
            message,
        }
    }
}

fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

/// Parses a cage file's text; `path` only names the file in errors.
///
/// # Errors
/// [`CageError::Parse`] for TOML syntax or shape errors, [`CageError::Invalid`] for values that
/// fail validation (see the module documentation).
pub fn parse_cage(text: &str, path: &Path) -> Result<Cage, CageError> {
    let raw: RawCage = toml::from_str(text).map_err(|e| {
        let (line, column) = e.span().map_or((0, 0), |s| line_col(text, s.start));
        CageError::Parse {
            path: path.to_path_buf(),
            line,
            column,
            message: e.message().to_string(),
        }
    })?;
    let cx = Ctx { path, text };
    if raw.format.get_ref() != "boresight-cage" {
        return Err(cx.err(
            raw.format.span(),
            "format".into(),
            format!(
                "expected \"boresight-cage\", got {:?}",
                raw.format.get_ref()
            ),
        ));
    }
    if *raw.version.get_ref() != 1 {
        return Err(cx.err(
            raw.version.span(),
            "version".into(),
            format!("only version 1 is known, got {}", raw.version.get_ref()),
        ));
    }
    let frame = match raw.frame.get_ref().as_str() {
        "local" => CageFrame::Local,
        "enu" => CageFrame::Enu,
        other => {
            return Err(cx.err(
                raw.frame.span(),
                "frame".into(),
                format!("expected \"local\" or \"enu\", got {other:?}"),
            ))
        }
    };
    let origin = match raw.origin {
        Some(o) => {
            for (v, name, lim) in [
                (&o.lat_deg, "origin.lat_deg", 90.0),
                (&o.lon_deg, "origin.lon_deg", 180.0),
                (&o.h_m, "origin.h_m", 1.0e5),
            ] {
                let x = *v.get_ref();
                if !(x.is_finite() && x.abs() <= lim) {
                    return Err(cx.err(
                        v.span(),
                        name.into(),
                        format!("{x} is out of range (|value| ≤ {lim})"),
                    ));
                }
            }
            Some(CageOrigin {
                lat_deg: *o.lat_deg.get_ref(),
                lon_deg: *o.lon_deg.get_ref(),
                h_m: *o.h_m.get_ref(),
            })
        }
        None => None,
    };
    if frame == CageFrame::Enu && origin.is_none() {
        return Err(cx.err(
            raw.frame.span(),
            "origin".into(),
            "frame = \"enu\" needs an [origin] table".into(),
        ));
    }
    if !positive(*raw.dot_radius_m.get_ref()) {
        return Err(cx.err(
            raw.dot_radius_m.span(),
            "dot_radius_m".into(),
            "must be positive and finite".into(),
        ));
    }
    let default_radius = *raw.dot_radius_m.get_ref();
    let mut targets: Vec<CageTarget> = Vec::with_capacity(raw.target.len());
    let mut first_seen: std::collections::HashMap<u32, usize> = Default::default();
    for (i, t) in raw.target.iter().enumerate() {
        let f = |name: &str| format!("target[{i}].{name}");
        let label_i = *t.label.get_ref();
        let label = u32::try_from(label_i)
            .ok()
            .filter(|&l| l >= 1)
            .ok_or_else(|| {
                cx.err(
                    t.label.span(),
                    f("label"),
                    format!("{label_i} is not an integer in 1..=4294967295"),
                )
            })?;
        if let Some(&j) = first_seen.get(&label) {
            let (line, _) = line_col(text, raw.target[j].label.span().start);
            return Err(cx.err(
                t.label.span(),
                f("label"),
                format!("duplicate label {label} (first used on line {line})"),
            ));
        }
        first_seen.insert(label, i);
        let kind = if t.family.get_ref() == "uncoded" {
            TargetKind::Uncoded
        } else {
            let fam = Family::from_name(t.family.get_ref()).map_err(|e| {
                cx.err(
                    t.family.span(),
                    f("family"),
                    format!("{e} (or \"uncoded\")"),
                )
            })?;
            if fam.code_of(label).is_none() {
                return Err(cx.err(
                    t.label.span(),
                    f("label"),
                    format!(
                        "{label} is not a target number of {} (1..={})",
                        fam.name(),
                        fam.count()
                    ),
                ));
            }
            TargetKind::Coded(fam)
        };
        let xyz = *t.xyz_m.get_ref();
        if xyz.iter().any(|v| !v.is_finite()) {
            return Err(cx.err(t.xyz_m.span(), f("xyz_m"), "non-finite coordinate".into()));
        }
        let sig = *t.sigma_m.get_ref();
        if sig.iter().any(|&v| !positive(v)) {
            return Err(cx.err(
                t.sigma_m.span(),
                f("sigma_m"),
                "every σ must be positive and finite".into(),
            ));
        }
        let n = Vector3::from(*t.normal.get_ref());
        let norm = n.norm();
        if !(norm.is_finite() && norm > 1e-12) {
            return Err(cx.err(
                t.normal.span(),
                f("normal"),
                "the normal must be finite and non-zero".into(),
            ));
        }
        let role = match &t.role {
            None => None,
            Some(r) => Some(match r.get_ref().as_str() {
                "control" => Role::Control,
                "check" => Role::Check,
                other => {
                    return Err(cx.err(
                        r.span(),
                        f("role"),
                        format!("expected \"control\" or \"check\", got {other:?}"),
                    ))
                }
            }),
        };
        let dot_radius_m = match &t.dot_radius_m {
            None => default_radius,
            Some(r) => {
                if !positive(*r.get_ref()) {
                    return Err(cx.err(
                        r.span(),
                        f("dot_radius_m"),
                        "must be positive and finite".into(),
                    ));
                }
                *r.get_ref()
            }
        };
        targets.push(CageTarget {
            label,
            kind,
            xyz_m: Vector3::from(xyz),
            sigma_m: Vector3::from(sig),
            normal: n / norm,
            role,
            dot_radius_m,
        });
    }
    let mut scale_bars = Vec::with_capacity(raw.scale_bar.len());
    for (i, b) in raw.scale_bar.iter().enumerate() {
        let f = |name: &str| format!("scale_bar[{i}].{name}");
        let mut ends = [0u32; 2];
        for (k, (v, name)) in [(&b.from, "from"), (&b.to, "to")].into_iter().enumerate() {
            let l = *v.get_ref();
            let known = u32::try_from(l).ok().filter(|l| first_seen.contains_key(l));
            ends[k] = known
                .ok_or_else(|| cx.err(v.span(), f(name), format!("no target has label {l}")))?;
        }
        if ends[0] == ends[1] {
            return Err(cx.err(
                b.to.span(),
                f("to"),
                "a scale bar needs two different targets".into(),
            ));
        }
        for (v, name) in [(&b.distance_m, "distance_m"), (&b.sigma_m, "sigma_m")] {
            if !positive(*v.get_ref()) {
                return Err(cx.err(v.span(), f(name), "must be positive and finite".into()));
            }
        }
        scale_bars.push(ScaleBar {
            from: ends[0],
            to: ends[1],
            distance_m: *b.distance_m.get_ref(),
            sigma_m: *b.sigma_m.get_ref(),
        });
    }
    Ok(Cage {
        name: raw.name,
        description: raw.description,
        frame,
        origin,
        dot_radius_m: default_radius,
        targets,
        scale_bars,
    })
}

/// Reads and validates a cage file.
///
/// # Errors
/// [`CageError::Io`] when the file cannot be read, otherwise as [`parse_cage`].
pub fn read_cage(path: &Path) -> Result<Cage, CageError> {
    let text = std::fs::read_to_string(path).map_err(|source| CageError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_cage(&text, path)
}

fn fmt_f(v: f64) -> String {
    // Rust's shortest round-trip representation, always with a decimal point (TOML float).
    let s = format!("{v:?}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

fn fmt_v(v: &Vector3<f64>) -> String {
    format!("[{}, {}, {}]", fmt_f(v.x), fmt_f(v.y), fmt_f(v.z))
}

fn toml_str(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c if c.is_control() => out.push_str(&format!("\\u{:04X}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// The cage as text in the cage TOML format (deterministic: the same cage gives the same
/// bytes; floats in Rust's shortest round-trip form, so [`parse_cage`] gives the cage back
/// exactly, normals after normalisation).
#[must_use]
pub fn cage_to_toml(cage: &Cage) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# boresight cage / control file (format: calib-cages/README.md)"
    );
    let _ = writeln!(s, "format = \"boresight-cage\"");
    let _ = writeln!(s, "version = 1");
    let _ = writeln!(s, "name = {}", toml_str(&cage.name));
    if let Some(d) = &cage.description {
        let _ = writeln!(s, "description = {}", toml_str(d));
    }
    let frame = match cage.frame {
        CageFrame::Local => "local",
        CageFrame::Enu => "enu",
    };
    let _ = writeln!(s, "frame = \"{frame}\"");
    let _ = writeln!(s, "dot_radius_m = {}", fmt_f(cage.dot_radius_m));
    if let Some(o) = &cage.origin {
        let _ = writeln!(s, "\n[origin]");
        let _ = writeln!(s, "lat_deg = {}", fmt_f(o.lat_deg));
        let _ = writeln!(s, "lon_deg = {}", fmt_f(o.lon_deg));
        let _ = writeln!(s, "h_m = {}", fmt_f(o.h_m));
    }
    for t in &cage.targets {
        let _ = writeln!(s, "\n[[target]]");
        let _ = writeln!(s, "label = {}", t.label);
        let fam = match t.kind {
            TargetKind::Coded(f) => f.name(),
            TargetKind::Uncoded => "uncoded",
        };
        let _ = writeln!(s, "family = \"{fam}\"");
        let _ = writeln!(s, "xyz_m = {}", fmt_v(&t.xyz_m));
        let _ = writeln!(s, "sigma_m = {}", fmt_v(&t.sigma_m));
        let _ = writeln!(s, "normal = {}", fmt_v(&t.normal));
        if let Some(r) = t.role {
            let r = match r {
                Role::Control => "control",
                Role::Check => "check",
            };
            let _ = writeln!(s, "role = \"{r}\"");
        }
        if t.dot_radius_m != cage.dot_radius_m {
            let _ = writeln!(s, "dot_radius_m = {}", fmt_f(t.dot_radius_m));
        }
    }
    for b in &cage.scale_bars {
        let _ = writeln!(s, "\n[[scale_bar]]");
        let _ = writeln!(s, "from = {}", b.from);
        let _ = writeln!(s, "to = {}", b.to);
        let _ = writeln!(s, "distance_m = {}", fmt_f(b.distance_m));
        let _ = writeln!(s, "sigma_m = {}", fmt_f(b.sigma_m));
    }
    s
}

/// Writes the cage atomically with [`crate::io_util::write_atomic`].
///
/// # Errors
/// [`CageError::Output`] when the file exists and `force` is false, or on I/O failure.
pub fn write_cage(cage: &Cage, path: &Path, force: bool) -> Result<(), CageError> {
    crate::io_util::write_text_atomic(path, &cage_to_toml(cage), force)?;
    Ok(())
}

/// Rounds to 0.1 mm so that generated files print short numbers.
fn r4(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

/// A deterministic jitter in [-1, 1] from an integer (a hash; no random state).
fn jitter(i: u32, salt: u32) -> f64 {
    let mut x = u64::from(i).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ u64::from(salt) << 32;
    x ^= x >> 31;
    x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x ^= x >> 29;
    (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

/// Assigns labels: every third target (by position in `points`) is a coded target of `family`
/// numbered 1, 2, …; the others are uncoded with labels 1001, 1002, ….
fn assign(
    points: Vec<(Vector3<f64>, Vector3<f64>)>,
    family: Family,
    sigma: Vector3<f64>,
    dot_radius_m: f64,
) -> Vec<CageTarget> {
    let mut coded = 0;
    let mut plain = 1000;
    points
        .into_iter()
        .enumerate()
        .map(|(i, (p, n))| {
            let (label, kind) = if i % 3 == 0 {
                coded += 1;
                (coded, TargetKind::Coded(family))
            } else {
                plain += 1;
                (plain, TargetKind::Uncoded)
            };
            CageTarget {
                label,
                kind,
                xyz_m: p.map(r4),
                sigma_m: sigma,
                normal: n,
                role: None,
                dot_radius_m,
            }
        })
        .collect()
}

/// The terrestrial calibration cage, modelled on the seed's Figure 13: a frame 3 m wide (X),
/// 1.5 m deep (Y, away from the camera stations at Y < 0) and 2 m high (Z up), local frame,
/// origin at the front-left-bottom corner. 124 targets: a back wall grid (Y = 1.5 m), vertical
/// rods at Y = 0.5 m and 1.0 m, the front frame (Y = 0), and a floor grid; every print faces
/// −Y (the floor faces +Z); every third target is a coded `metashape12` target (41 coded,
/// numbers 1–41), the others uncoded (labels 1001…). Dot radius 6 mm, survey σ 0.2 mm, four
/// scale bars (σ 0.05 mm) whose distances are the true distances.
#[must_use]
pub fn terrestrial_cage() -> Cage {
    let toward = Vector3::new(0.0, -1.0, 0.0);
    let up = Vector3::z();
    let mut pts = Vec::new();
    let mut k = 0u32;
    let mut jit = |p: Vector3<f64>, amp: f64| {
        k += 1;
        p + Vector3::new(jitter(k, 1), 0.0, jitter(k, 2)) * amp
    };
    // Back wall: 9 × 6 grid.
    for iz in 0..6 {
        for ix in 0..9 {
            let p = Vector3::new(0.1 + 0.35 * f64::from(ix), 1.5, 0.1 + 0.36 * f64::from(iz));
            pts.push((jit(p, 0.02), toward));
        }
    }
    // Rods: 5 vertical rods, 6 targets each.
    for (x, y) in [(0.75, 0.5), (2.25, 0.5), (0.4, 1.0), (1.5, 1.0), (2.6, 1.0)] {
        for iz in 0..6 {
            let p = Vector3::new(x, y, 0.2 + 0.32 * f64::from(iz));
            pts.push((jit(p, 0.01), toward));
        }
    }
    // Front frame: top and bottom bars 8 targets each, side posts 4 each.
    for ix in 0..8 {
        let x = 0.15 + 0.386 * f64::from(ix);
        pts.push((jit(Vector3::new(x, 0.0, 0.05), 0.01), toward));
        pts.push((jit(Vector3::new(x, 0.0, 1.95), 0.01), toward));
    }
    for iz in 0..4 {
        let z = 0.45 + 0.36 * f64::from(iz);
        pts.push((jit(Vector3::new(0.05, 0.0, z), 0.01), toward));
        pts.push((jit(Vector3::new(2.95, 0.0, z), 0.01), toward));
    }
    // Floor grid: 4 × 4, facing up.
    for iy in 0..4 {
        for ix in 0..4 {
            let p = Vector3::new(0.5 + 0.65 * f64::from(ix), 0.2 + 0.35 * f64::from(iy), 0.0);
            pts.push((jit(p, 0.02), up));
        }
    }
    let targets = assign(pts, Family::Metashape12, Vector3::repeat(0.0002), 0.006);
    let bar = |a: u32, b: u32| -> ScaleBar {
        let pa = targets.iter().find(|t| t.label == a).map(|t| t.xyz_m);
        let pb = targets.iter().find(|t| t.label == b).map(|t| t.xyz_m);
        let d = match (pa, pb) {
            (Some(pa), Some(pb)) => (pa - pb).norm(),
            _ => 0.0,
        };
        ScaleBar {
            from: a,
            to: b,
            distance_m: (d * 1e6).round() / 1e6,
            sigma_m: 0.00005,
        }
    };
    // Coded targets 1 and 3 lie on the back wall's bottom row, 1 and 16 span it diagonally,
    // rods and front frame give two more.
    let scale_bars = vec![bar(1, 3), bar(1, 16), bar(19, 21), bar(29, 33)];
    Cage {
        name: "terrestrial-cage".into(),
        description: Some(
            "Simulated calibration cage after Mostafa's Figure 13: 3 m x 1.5 m x 2 m frame, \
             back wall, rods, front frame and floor; one third coded (metashape12)"
                .into(),
        ),
        frame: CageFrame::Local,
        origin: None,
        dot_radius_m: 0.006,
        targets,
        scale_bars,
    }
}

/// A planar test field: a wall (the plane Y = 0 of the local frame, prints facing −Y) with a
/// 10 × 7 grid of targets at 0.2 m spacing, every third one coded (`metashape12`), dot radius
/// 5 mm, σ 0.1 mm, two scale bars along the diagonals.
#[must_use]
pub fn planar_field() -> Cage {
    let mut pts = Vec::new();
    for iz in 0..7 {
        for ix in 0..10 {
            let p = Vector3::new(0.2 * f64::from(ix), 0.0, 0.2 * f64::from(iz));
            pts.push((p, Vector3::new(0.0, -1.0, 0.0)));
        }
    }
    let targets = assign(pts, Family::Metashape12, Vector3::repeat(0.0001), 0.005);
    let first = targets.first().map(|t| (t.label, t.xyz_m));
    let last = targets.last().map(|t| (t.label, t.xyz_m));
    let mut scale_bars = Vec::new();
    if let (Some((a, pa)), Some((b, pb))) = (first, last) {
        scale_bars.push(ScaleBar {
            from: a,
            to: b,
            distance_m: ((pa - pb).norm() * 1e6).round() / 1e6,
            sigma_m: 0.00005,
        });
    }
    Cage {
        name: "planar-field".into(),
        description: Some(
            "Planar test field: 10 x 7 grid, 0.2 m spacing, on the wall Y = 0".into(),
        ),
        frame: CageFrame::Local,
        origin: None,
        dot_radius_m: 0.005,
        targets,
        scale_bars,
    }
}

/// The airborne control field, after the seed's Square One calibration flight: 60 uncoded
/// ground marks (painted discs, dot radius 0.4 m, facing up) spread over about 1.5 km (east) ×
/// 1 km (north) in a local ENU frame at 43.5933° N, 79.6425° W, 160 m; labels 1–60; σ 1 cm
/// horizontal, 2 cm vertical; odd labels are control, even labels check points.
#[must_use]
pub fn airborne_field() -> Cage {
    let mut targets = Vec::new();
    for i in 0..60u32 {
        let (col, row) = (i % 10, i / 10);
        let e = -700.0 + 155.0 * f64::from(col) + 40.0 * jitter(i, 3);
        let n = -450.0 + 180.0 * f64::from(row) + 40.0 * jitter(i, 4);
        let u = 3.0 * jitter(i, 5);
        targets.push(CageTarget {
            label: i + 1,
            kind: TargetKind::Uncoded,
            xyz_m: Vector3::new(e, n, u).map(|v| (v * 100.0).round() / 100.0),
            sigma_m: Vector3::new(0.01, 0.01, 0.02),
            normal: Vector3::z(),
            role: Some(if i % 2 == 0 {
                Role::Control
            } else {
                Role::Check
            }),
            dot_radius_m: 0.4,
        });
    }
    Cage {
        name: "airborne-field".into(),
        description: Some(
            "Simulated airborne control field after Mostafa's Square One flight: 60 ground marks \
             over 1.5 km x 1 km, half control, half check"
                .into(),
        ),
        frame: CageFrame::Enu,
        origin: Some(CageOrigin {
            lat_deg: 43.5933,
            lon_deg: -79.6425,
            h_m: 160.0,
        }),
        dot_radius_m: 0.4,
        targets,
        scale_bars: Vec::new(),
    }
}
