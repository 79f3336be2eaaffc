//! Bundle Adjustment in the Large (BAL) problems: reader and the Snavely (Bundler) camera
//! residual, as in Ceres's `examples/bal_problem.cc` and `snavely_reprojection_error.h`.
//!
//! File layout (whitespace-separated, plain text or bzip2):
//! ```text
//! <num_cameras> <num_points> <num_observations>
//! <camera_index> <point_index> <x> <y>          × num_observations
//! <9 camera parameters>                         × num_cameras: angle-axis (3), t (3), f, k1, k2
//! <3 point coordinates>                         × num_points
//! ```
//! Model: P = R(ω)·X + t; p = −P_xy/P_z (the Bundler camera looks down −z);
//! d = 1 + k1‖p‖² + k2‖p‖⁴; predicted = f·d·p, in pixels with the origin at the image centre
//! (BAL's own convention, not the crate's OpenCV pixel origin: BAL has no principal point).
//! Residual = predicted − observed, σ = 1, no loss: the cost is Ceres's ½Σ‖r‖².
//! This module is a user of the generic engine: the camera model lives here, not in the engine.

use super::error::AdjustError;
use super::problem::{BlockId, Problem, Sigma};
use super::residual::{Jacobians, Residual};
use std::io::Read;
use std::path::{Path, PathBuf};

/// Errors reading a BAL file.
#[derive(Debug, thiserror::Error)]
pub enum BalError {
    /// The file cannot be read or decompressed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A token is missing or malformed.
    #[error("{path}:{line}: expected {expected}, found {found:?}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number (the last line for a truncated file).
        line: usize,
        /// What was expected.
        expected: String,
        /// What was found (empty at end of file).
        found: String,
    },
    /// An observation refers to a camera or point that does not exist.
    #[error("{path}:{line}: {what} index {index} out of range (count {count})")]
    Index {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// "camera" or "point".
        what: &'static str,
        /// The index found.
        index: usize,
        /// The number declared in the header.
        count: usize,
    },
}

/// One observation: camera index, point index, measured image coordinates (pixels, origin at
/// the image centre, as stored in the file).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BalObservation {
    /// Camera index.
    pub camera: usize,
    /// Point index.
    pub point: usize,
    /// Measured (x, y), pixels.
    pub xy: [f64; 2],
}

/// A BAL problem as read from a file.
#[derive(Clone, Debug, PartialEq)]
pub struct BalProblem {
    /// Camera parameters: angle-axis ω (rad, 3), t (3), f (px), k1, k2.
    pub cameras: Vec<[f64; 9]>,
    /// Points, world frame.
    pub points: Vec<[f64; 3]>,
    /// Observations.
    pub observations: Vec<BalObservation>,
}

struct Tokens<'a> {
    path: &'a Path,
    lines: std::iter::Enumerate<std::str::Lines<'a>>,
    cur: std::str::SplitWhitespace<'a>,
    line: usize,
}

impl<'a> Tokens<'a> {
    fn next_token(&mut self) -> Option<&'a str> {
        loop {
            if let Some(t) = self.cur.next() {
                return Some(t);
            }
            let (i, l) = self.lines.next()?;
            self.line = i + 1;
            self.cur = l.split_whitespace();
        }
    }
    fn parse<T: std::str::FromStr>(&mut self, expected: &str) -> Result<T, BalError> {
        let tok = self.next_token();
        match tok.and_then(|t| t.parse::<T>().ok()) {
            Some(v) => Ok(v),
            None => Err(BalError::Parse {
                path: self.path.to_path_buf(),
                line: self.line.max(1),
                expected: expected.to_string(),
                found: tok.unwrap_or("").to_string(),
            }),
        }
    }
    fn float(&mut self, expected: &str) -> Result<f64, BalError> {
        let v: f64 = self.parse(expected)?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(BalError::Parse {
                path: self.path.to_path_buf(),
                line: self.line,
                expected: format!("finite {expected}"),
                found: v.to_string(),
            })
        }
    }
}

impl BalProblem {
    /// Reads a BAL file, plain text or bzip2 (detected by the `BZh` magic).
    ///
    /// # Errors
    /// [`BalError::Io`] if the file cannot be read or decompressed, [`BalError::Parse`] /
    /// [`BalError::Index`] naming the line of a bad token.
    pub fn read(path: &Path) -> Result<Self, BalError> {
        let io = |source| BalError::Io {
            path: path.to_path_buf(),
            source,
        };
        let bytes = std::fs::read(path).map_err(io)?;
        let text = if bytes.starts_with(b"BZh") {
            let mut s = String::new();
            bzip2::read::MultiBzDecoder::new(bytes.as_slice())
                .read_to_string(&mut s)
                .map_err(io)?;
            s
        } else {
            String::from_utf8(bytes)
                .map_err(|e| io(std::io::Error::new(std::io::ErrorKind::InvalidData, e)))?
        };
        Self::parse(&text, path)
    }

    /// Parses the text of a BAL file; `path` is only used in error messages.
    ///
    /// # Errors
    /// As [`BalProblem::read`].
    pub fn parse(text: &str, path: &Path) -> Result<Self, BalError> {
        let mut t = Tokens {
            path,
            lines: text.lines().enumerate(),
            cur: "".split_whitespace(),
            line: 0,
        };
        let nc: usize = t.parse("number of cameras")?;
        let np: usize = t.parse("number of points")?;
        let no: usize = t.parse("number of observations")?;
        let mut observations = Vec::with_capacity(no.min(1 << 24));
        for _ in 0..no {
            let camera: usize = t.parse("camera index")?;
            let line = t.line;
            if camera >= nc {
                return Err(BalError::Index {
                    path: path.to_path_buf(),
                    line,
                    what: "camera",
                    index: camera,
                    count: nc,
                });
            }
            let point: usize = t.parse("point index")?;
            if point >= np {
                return Err(BalError::Index {
                    path: path.to_path_buf(),
                    line,
                    what: "point",
                    index: point,
                    count: np,
                });
            }
            let x = t.float("observation x")?;
            let y = t.float("observation y")?;
            observations.push(BalObservation {
                camera,
                point,
                xy: [x, y],
            });
        }
        let mut cameras = Vec::with_capacity(nc.min(1 << 20));
        for _ in 0..nc {
            let mut c = [0.0; 9];
            for v in c.iter_mut() {
                *v = t.float("camera parameter")?;
            }
            cameras.push(c);
        }
        let mut points = Vec::with_capacity(np.min(1 << 24));
        for _ in 0..np {
            let mut p = [0.0; 3];
            for v in p.iter_mut() {
                *v = t.float("point coordinate")?;
            }
            points.push(p);
        }
        if let Some(extra) = t.next_token() {
            return Err(BalError::Parse {
                path: path.to_path_buf(),
                line: t.line,
                expected: "end of file".to_string(),
                found: extra.to_string(),
            });
        }
        Ok(BalProblem {
            cameras,
            points,
            observations,
        })
    }

    /// Builds the least-squares problem: one 9-parameter block per camera, one point block per
    /// point, one [`SnavelyResidual`] per observation (σ = 1 px, no loss).
    ///
    /// # Errors
    /// Only on internal inconsistencies ([`AdjustError`]).
    pub fn to_problem(&self) -> Result<(Problem, Vec<BlockId>, Vec<BlockId>), AdjustError> {
        let mut p = Problem::new();
        let cams: Vec<BlockId> = self
            .cameras
            .iter()
            .map(|c| p.add_block(c.to_vec()))
            .collect();
        let pts: Vec<BlockId> = self
            .points
            .iter()
            .map(|x| p.add_point_block(x.to_vec()))
            .collect();
        for o in &self.observations {
            p.add_residual(
                SnavelyResidual { observed: o.xy },
                &[cams[o.camera], pts[o.point]],
                Sigma::Unit,
                None,
            )?;
        }
        Ok((p, cams, pts))
    }
}

/// Rotates `x` by the angle-axis vector `w` (Rodrigues), with ∂(R x)/∂w (row-major 3×3).
#[must_use]
pub fn angle_axis_rotate(w: &[f64; 3], x: &[f64; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let (y, j, _) = angle_axis_rotate_full(w, x);
    (y, j)
}

/// [`angle_axis_rotate`] that also returns the rotation matrix R(w) (row-major).
#[must_use]
#[allow(clippy::type_complexity)]
pub fn angle_axis_rotate_full(
    w: &[f64; 3],
    x: &[f64; 3],
) -> ([f64; 3], [[f64; 3]; 3], [[f64; 3]; 3]) {
    let th2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
    let cross = |a: &[f64; 3], b: &[f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    if th2 < 1e-16 {
        // First order: R x ≈ x + w × x, ∂/∂w = −[x]×.
        let wx = cross(w, x);
        let jac = [[0.0, x[2], -x[1]], [-x[2], 0.0, x[0]], [x[1], -x[0], 0.0]];
        let r = [[1.0, -w[2], w[1]], [w[2], 1.0, -w[0]], [-w[1], w[0], 1.0]];
        return ([x[0] + wx[0], x[1] + wx[1], x[2] + wx[2]], jac, r);
    }
    let th = th2.sqrt();
    let (s, c) = th.sin_cos();
    let k = [w[0] / th, w[1] / th, w[2] / th];
    let kx = cross(&k, x);
    let kd = k[0] * x[0] + k[1] * x[1] + k[2] * x[2];
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let kk = k[i] * k[j];
            let e = if i == j { 1.0 } else { 0.0 };
            r[i][j] = c * e + (1.0 - c) * kk;
        }
    }
    // [k]× part.
    r[0][1] -= s * k[2];
    r[0][2] += s * k[1];
    r[1][0] += s * k[2];
    r[1][2] -= s * k[0];
    r[2][0] -= s * k[1];
    r[2][1] += s * k[0];
    let y = [
        c * x[0] + s * kx[0] + (1.0 - c) * kd * k[0],
        c * x[1] + s * kx[1] + (1.0 - c) * kd * k[1],
        c * x[2] + s * kx[2] + (1.0 - c) * kd * k[2],
    ];
    // Gallego & Yezzi (2015): ∂(R x)/∂w = −R [x]× (w wᵀ + (Rᵀ − I)[w]×) / θ².
    let xs = [[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]];
    let ws = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]];
    let mut m = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let mut acc = w[i] * w[j];
            for l in 0..3 {
                let rt_i = r[l][i] - if l == i { 1.0 } else { 0.0 };
                acc += rt_i * ws[l][j];
            }
            m[i][j] = acc / th2;
        }
    }
    let mut rx = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            rx[i][j] = (0..3).map(|l| r[i][l] * xs[l][j]).sum();
        }
    }
    let mut jac = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            jac[i][j] = -(0..3).map(|l| rx[i][l] * m[l][j]).sum::<f64>();
        }
    }
    (y, jac, r)
}

/// The Snavely reprojection residual of one BAL observation over a camera block
/// (ω, t, f, k1, k2) and a 3-parameter point block: predicted − observed, pixels.
#[derive(Clone, Copy, Debug)]
pub struct SnavelyResidual {
    /// Observed image coordinates, pixels (origin at the image centre).
    pub observed: [f64; 2],
}

impl Residual for SnavelyResidual {
    fn num_residuals(&self) -> usize {
        2
    }
    fn block_sizes(&self) -> Vec<usize> {
        vec![9, 3]
    }
    fn evaluate(&self, params: &[&[f64]], r: &mut [f64], jac: Option<&mut Jacobians<'_>>) -> bool {
        let (Some(cam), Some(pt)) = (params.first(), params.get(1)) else {
            return false;
        };
        if cam.len() < 9 || pt.len() < 3 || r.len() < 2 {
            return false;
        }
        let w = [cam[0], cam[1], cam[2]];
        let x = [pt[0], pt[1], pt[2]];
        let (rx, drx_dw, rm) = angle_axis_rotate_full(&w, &x);
        let pc = [rx[0] + cam[3], rx[1] + cam[4], rx[2] + cam[5]];
        if pc[2] == 0.0 {
            return false;
        }
        let (f, k1, k2) = (cam[6], cam[7], cam[8]);
        let iz = 1.0 / pc[2];
        let p = [-pc[0] * iz, -pc[1] * iz];
        let r2 = p[0] * p[0] + p[1] * p[1];
        let d = 1.0 + r2 * (k1 + k2 * r2);
        r[0] = f * d * p[0] - self.observed[0];
        r[1] = f * d * p[1] - self.observed[1];
        let Some(j) = jac else { return true };
        // ∂pred/∂p = f (d I + p (∂d/∂p)ᵀ), ∂d/∂p = (2k1 + 4k2 r²) p.
        let dd = 2.0 * k1 + 4.0 * k2 * r2;
        let a = [
            [f * (d + dd * p[0] * p[0]), f * dd * p[0] * p[1]],
            [f * dd * p[1] * p[0], f * (d + dd * p[1] * p[1])],
        ];
        // ∂p/∂P.
        let dp = [[-iz, 0.0, pc[0] * iz * iz], [0.0, -iz, pc[1] * iz * iz]];
        // ∂pred/∂P (2×3).
        let mut b = [[0.0; 3]; 2];
        for i in 0..2 {
            for c in 0..3 {
                b[i][c] = a[i][0] * dp[0][c] + a[i][1] * dp[1][c];
            }
        }
        if let Some(jc) = j.block_mut(0) {
            for i in 0..2 {
                let row = &mut jc[i * 9..i * 9 + 9];
                for c in 0..3 {
                    row[c] = (0..3).map(|l| b[i][l] * drx_dw[l][c]).sum();
                    row[3 + c] = b[i][c];
                }
                row[6] = d * p[i];
                row[7] = f * r2 * p[i];
                row[8] = f * r2 * r2 * p[i];
            }
        }
        if let Some(jp) = j.block_mut(1) {
            // ∂P/∂X = R.
            for i in 0..2 {
                for c in 0..3 {
                    jp[i * 3 + c] = (0..3).map(|l| b[i][l] * rm[l][c]).sum();
                }
            }
        }
        true
    }
}
