//! Planar calibration boards as mrcal models them: the grid of corners, mrcal's 2-parameter
//! board warp, per-corner weights, and mrcal's board observations as text.
//!
//! # The board
//! mrcal's calibration object is a grid of `width_n × height_n` corners spaced `spacing`
//! apart, in its own frame: corner (row `j`, column `i`) at `(i·spacing, j·spacing, 0)`, x along
//! the columns, y along the rows (so y points down the printed board as seen from the front),
//! z = 0 for a flat board. [`mrcal_board_points`] builds it with label `j·width_n + i`
//! (row-major, i fastest: the same corner order as OpenCV's `findChessboardCorners`).
//!
//! # The board warp (`calobject_warp`)
//! mrcal 2.x models a bowed board by two parameters `(w_x, w_y)` (object units, metres for
//! mrcal): a parabola along each axis, added to z, with maximum deflection `w` at the centre
//! and zero at the edges (mrcal's `ref_calibration_object` and its C solver):
//! ```text
//! x_r = i/(width_n − 1),  y_r = j/(height_n − 1)
//! z = w_x · 4·x_r·(1 − x_r) + w_y · 4·y_r·(1 − y_r)
//! ```
//! equivalently `z = w_x(1 − u²) + w_y(1 − v²)` with `u = 2x_r − 1`, `v = 2y_r − 1` in [−1, 1].
//! [`crate::calib::calibrate`] estimates it with
//! [`crate::calib::CalibrationOptions::board_warp`]; there `x_r`, `y_r` come from the extent of
//! the board points in world x and y ([`warp_factors`]), which for mrcal's grid is exactly the
//! formula above.
//!
//! # Weights
//! mrcal multiplies each corner's reprojection error by a per-corner weight `w` (from its
//! detector: `0.5^level` of the image pyramid) and ignores corners with `w < 0` (outliers,
//! marked by negating the weight). Minimising `Σ w²|e|²` is a weighted least-squares fit with
//! σ = 1/w: [`sigma_from_mrcal_weight`] converts. We also treat `w = 0` as ignored (it carries
//! no information and would give σ = ∞).

use std::collections::BTreeMap;

use super::selfcal::{ImageObservations, ObjectPoint, Observation, PointStatus};

/// Errors reading board observation text.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BoardFileError {
    /// A data line has the wrong number of fields or a field that is not a number.
    #[error("{file}:{line}: field {field:?}: expected {expected}, found {found:?}")]
    BadField {
        /// File name (for messages).
        file: String,
        /// 1-based line number.
        line: usize,
        /// Field name.
        field: &'static str,
        /// What was expected.
        expected: &'static str,
        /// What was found.
        found: String,
    },
    /// A corner index is outside the board.
    #[error(
        "{file}:{line}: corner (row {row}, col {col}) is outside the {width_n}×{height_n} board"
    )]
    CornerOutside {
        /// File name.
        file: String,
        /// 1-based line number.
        line: usize,
        /// Row index.
        row: u64,
        /// Column index.
        col: u64,
        /// Corners across.
        width_n: u64,
        /// Corners down.
        height_n: u64,
    },
    /// The same corner appears twice in one observation.
    #[error("{file}:{line}: corner (row {row}, col {col}) of observation {iobs} is given twice")]
    DuplicateCorner {
        /// File name.
        file: String,
        /// 1-based line number.
        line: usize,
        /// Observation index.
        iobs: u64,
        /// Row index.
        row: u64,
        /// Column index.
        col: u64,
    },
    /// The board needs at least 2 corners each way.
    #[error("a board needs at least 2×2 corners (got {width_n}×{height_n})")]
    BoardTooSmall {
        /// Corners across.
        width_n: u64,
        /// Corners down.
        height_n: u64,
    },
    /// No data line.
    #[error("{file}: no observation")]
    Empty {
        /// File name.
        file: String,
    },
}

/// mrcal's board: `width_n × height_n` fixed corners at `(i·spacing, j·spacing, 0)`, label
/// `j·width_n + i` (row `j`, column `i`), in label order. Units: those of `spacing`.
#[must_use]
pub fn mrcal_board_points(width_n: u64, height_n: u64, spacing: f64) -> Vec<ObjectPoint> {
    let mut out = Vec::with_capacity((width_n * height_n) as usize);
    for j in 0..height_n {
        for i in 0..width_n {
            out.push(ObjectPoint {
                label: j * width_n + i,
                xyz: [i as f64 * spacing, j as f64 * spacing, 0.0],
                status: PointStatus::Fixed,
            });
        }
    }
    out
}

/// The σ (px) of a corner with mrcal weight `weight`: `sigma_unit_px / weight` for a finite
/// weight above 0, `None` for an outlier or ignored corner (`weight ≤ 0` or not finite).
/// `sigma_unit_px` is the σ of a weight-1 corner (any positive value gives the same solution;
/// mrcal's `observed_pixel_uncertainty` is the natural choice for σ0 ≈ 1).
#[must_use]
pub fn sigma_from_mrcal_weight(weight: f64, sigma_unit_px: f64) -> Option<f64> {
    (weight.is_finite() && weight > 0.0).then(|| sigma_unit_px / weight)
}

/// The warp factors `(4·x_r(1 − x_r), 4·y_r(1 − y_r))` of a board point at `(x, y)` on a board
/// spanning `[x_min, x_max] × [y_min, y_max]` (`x_r = (x − x_min)/(x_max − x_min)`): the point
/// moves by `w_x·f_x + w_y·f_y` along z. A degenerate extent gives factor 0 on that axis.
#[must_use]
pub fn warp_factors(x: f64, y: f64, x_range: [f64; 2], y_range: [f64; 2]) -> [f64; 2] {
    let f = |v: f64, r: [f64; 2]| {
        let d = r[1] - r[0];
        if d > 0.0 {
            let t = (v - r[0]) / d;
            4.0 * t * (1.0 - t)
        } else {
            0.0
        }
    };
    [f(x, x_range), f(y, y_range)]
}

/// Board observations read from mrcal-style text ([`read_mrcal_observations`]).
#[derive(Debug, Clone, PartialEq)]
pub struct MrcalBoardObservations {
    /// One entry per board observation (mrcal's `iobs`), in file order, named `obs <iobs>`;
    /// outlier corners are left out.
    pub images: Vec<ImageObservations>,
    /// mrcal's `iobs` of each entry of `images`.
    pub iobs: Vec<u64>,
    /// Corners read (inliers and outliers).
    pub corners: usize,
    /// Corners left out as outliers (weight ≤ 0).
    pub outliers: usize,
}

fn field<T: std::str::FromStr>(
    file: &str,
    line: usize,
    name: &'static str,
    tok: Option<&str>,
    expected: &'static str,
) -> Result<T, BoardFileError> {
    let bad = |found: String| BoardFileError::BadField {
        file: file.to_string(),
        line,
        field: name,
        expected,
        found,
    };
    let t = tok.ok_or_else(|| bad("end of line".into()))?;
    t.parse().map_err(|_| bad(t.to_string()))
}

/// Reads board observations in the layout `iobs iframe icam row col x y weight` (one corner per
/// line; `#` starts a comment; the layout of `observations_board.vnl` extracted from an mrcal
/// `optimization_inputs`), for a board of `width_n × height_n` corners labelled as
/// [`mrcal_board_points`]. Pixels in mrcal's convention, which is OpenCV's (centre of the
/// top-left pixel at (0, 0)). σ from the weight by [`sigma_from_mrcal_weight`] with
/// `sigma_unit_px`; corners with weight ≤ 0 are outliers and left out, as mrcal does.
/// `iframe` and `icam` are read and not used (one camera; one pose per observation).
///
/// # Errors
/// [`BoardFileError`] naming the file and line of a malformed line, a corner outside the
/// board, a corner given twice in one observation, a board smaller than 2×2, or no data.
pub fn read_mrcal_observations(
    text: &str,
    file: &str,
    width_n: u64,
    height_n: u64,
    sigma_unit_px: f64,
) -> Result<MrcalBoardObservations, BoardFileError> {
    if width_n < 2 || height_n < 2 {
        return Err(BoardFileError::BoardTooSmall { width_n, height_n });
    }
    let mut by_obs: BTreeMap<u64, usize> = BTreeMap::new();
    let mut images: Vec<ImageObservations> = Vec::new();
    let mut iobs_list = Vec::new();
    let mut seen: Vec<std::collections::HashSet<u64>> = Vec::new();
    let (mut corners, mut outliers) = (0, 0);
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let data = raw.split('#').next().unwrap_or("").trim();
        if data.is_empty() {
            continue;
        }
        let mut t = data.split_whitespace();
        let iobs: u64 = field(file, line, "iobs", t.next(), "an integer ≥ 0")?;
        let _iframe: u64 = field(file, line, "iframe", t.next(), "an integer ≥ 0")?;
        let _icam: u64 = field(file, line, "icam", t.next(), "an integer ≥ 0")?;
        let row: u64 = field(file, line, "row", t.next(), "an integer ≥ 0")?;
        let col: u64 = field(file, line, "col", t.next(), "an integer ≥ 0")?;
        let x: f64 = field(file, line, "x", t.next(), "a number (px)")?;
        let y: f64 = field(file, line, "y", t.next(), "a number (px)")?;
        let w: f64 = field(file, line, "weight", t.next(), "a number")?;
        if let Some(extra) = t.next() {
            return Err(BoardFileError::BadField {
                file: file.to_string(),
                line,
                field: "(end of line)",
                expected: "8 fields",
                found: extra.to_string(),
            });
        }
        for (name, v) in [("x", x), ("y", y)] {
            if !v.is_finite() {
                return Err(BoardFileError::BadField {
                    file: file.to_string(),
                    line,
                    field: name,
                    expected: "a finite number (px)",
                    found: v.to_string(),
                });
            }
        }
        if row >= height_n || col >= width_n {
            return Err(BoardFileError::CornerOutside {
                file: file.to_string(),
                line,
                row,
                col,
                width_n,
                height_n,
            });
        }
        let idx = *by_obs.entry(iobs).or_insert_with(|| {
            images.push(ImageObservations {
                name: format!("obs {iobs}"),
                observations: Vec::new(),
            });
            iobs_list.push(iobs);
            seen.push(std::collections::HashSet::new());
            images.len() - 1
        });
        let label = row * width_n + col;
        if !seen[idx].insert(label) {
            return Err(BoardFileError::DuplicateCorner {
                file: file.to_string(),
                line,
                iobs,
                row,
                col,
            });
        }
        corners += 1;
        match sigma_from_mrcal_weight(w, sigma_unit_px) {
            Some(sigma_px) => images[idx].observations.push(Observation {
                label,
                x_px: x,
                y_px: y,
                sigma_px,
            }),
            None => outliers += 1,
        }
    }
    if images.is_empty() {
        return Err(BoardFileError::Empty {
            file: file.to_string(),
        });
    }
    Ok(MrcalBoardObservations {
        images,
        iobs: iobs_list,
        corners,
        outliers,
    })
}

#[cfg(test)]
mod unit {
    use super::*;

    #[test]
    fn warp_factors_match_mrcal_parabola() {
        // 10 corners: x_r = i/9; centre value 4·0.5·0.5 = 1 is between corners 4 and 5.
        let f = warp_factors(0.0, 9.0, [0.0, 9.0], [0.0, 9.0]);
        assert_eq!(f, [0.0, 0.0]);
        let f = warp_factors(3.0, 4.5, [0.0, 9.0], [0.0, 9.0]);
        let u = 2.0 * 3.0 / 9.0 - 1.0;
        assert!((f[0] - (1.0 - u * u)).abs() < 1e-15);
        assert!((f[1] - 1.0).abs() < 1e-15);
    }

    #[test]
    fn weights_and_outliers() {
        assert_eq!(sigma_from_mrcal_weight(0.5, 1.0), Some(2.0));
        assert_eq!(sigma_from_mrcal_weight(-0.5, 1.0), None);
        assert_eq!(sigma_from_mrcal_weight(0.0, 1.0), None);
        let text = "# iobs iframe icam row col x y weight\n0 0 0 0 0 1.5 2.5 1\n0 0 0 0 1 3 4 -1\n1 1 0 1 1 5 6 0.25\n";
        let o = read_mrcal_observations(text, "t.vnl", 2, 2, 1.0).unwrap();
        assert_eq!((o.corners, o.outliers, o.images.len()), (3, 1, 2));
        assert_eq!(o.images[1].observations[0].label, 3);
        assert_eq!(o.images[1].observations[0].sigma_px, 4.0);
        let e = read_mrcal_observations("0 0 0 0 2 1 1 1\n", "t.vnl", 2, 2, 1.0).unwrap_err();
        assert!(
            matches!(e, BoardFileError::CornerOutside { line: 1, .. }),
            "{e}"
        );
        let e = read_mrcal_observations("0 0 0 0 x 1 1 1\n", "t.vnl", 2, 2, 1.0).unwrap_err();
        assert!(e.to_string().contains("t.vnl:1"), "{e}");
    }
}
