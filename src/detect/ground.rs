//! Ground marks in aerial images: predict each mark from an approximate exterior orientation
//! (e.g. from POS), search a window around the prediction, and measure the centre to subpixel
//! precision, for circular and cross-shaped marks.
//!
//! ## Method ([`locate_ground_marks`])
//! 1. **Prediction**: `q₀ = π(cam_from_world · (X − C))` through the full lens model; the mark's
//!    size in pixels from projecting its outline (the mark lies in the plane with normal
//!    [`GroundMark::normal`], horizontal by default).
//! 2. **Search window**: radius [`GroundMarkOptions::search_radius_px`] if given, else
//!    `sigma_factor · σ` with σ² the largest eigenvalue of `J Σ Jᵀ`, `J` the Jacobian (finite
//!    differences) of `q₀` with respect to the pose perturbation (δc (m, map axes), δθ (rad, map
//!    axes)) of [`MarkPose`] and `Σ` its covariance, or `diag(σ_pos², σ_angle²)` from the options.
//! 3. **Coarse**: in the window the background is the median, the mark level the value
//!    exceeded (by polarity: darker or brighter) by a quarter of the predicted mark area; pixels beyond the midway threshold form 4-connected
//!    components; those with an area of 0.3–3 × the predicted area are candidates, and the
//!    one nearest `q₀` within the search radius is kept. A second candidate within the search
//!    radius makes the mark ambiguous (not measured: never a guess).
//! 4. **Subpixel centre**: the centre of point symmetry. Circles and crosses are symmetric
//!    under a 180° turn about their centre, and so are their images under any affine map (a
//!    perspective view of a small mark, blurred by a symmetric PSF). Gauss–Newton minimises
//!    `Σ_d (I(c + d) − I(c − d) − 2 g·d)²` over the centre `c` and a background gradient `g`
//!    (illumination, vignetting), for the grid offsets `d` of a half disc that covers the mark
//!    and its edge blur, with bicubic (Keys, a = −½) interpolation and its analytic gradient.
//!    `sigma_px` is the Gauss–Newton standard error of each coordinate.
//!
//! Frames: the map frame is any right-handed metric frame (typically the project's local ENU);
//! camera frame x right, y down, z forward; `p_cam = cam_from_world · (p_map − centre_map_m)`.
//! Pixels: OpenCV convention (centre of the top-left pixel at (0, 0)).

use nalgebra::{Matrix2, Matrix3, Matrix4, Matrix6, Point2, SMatrix, Vector3, Vector4};
use serde::{Deserialize, Serialize};

use super::{Detection, DetectionKind, GrayImage, Pixel};
use crate::cage::Cage;
use crate::camera::LensModel;
use crate::targets::Polarity;

/// Errors of the ground-mark measurement (bad input, not a mark that was not found).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GroundError {
    /// An option is out of range.
    #[error("ground mark option {key} = {value} is invalid: expected {expected}")]
    BadOption {
        /// Option name.
        key: &'static str,
        /// Value given.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// A mark is not acceptable.
    #[error("ground mark {label}: {reason}")]
    BadMark {
        /// The mark's label.
        label: u32,
        /// What is wrong.
        reason: String,
    },
    /// The pose is not usable.
    #[error("camera pose: {reason}")]
    BadPose {
        /// What is wrong.
        reason: String,
    },
}

/// The shape of a ground mark, in metres on the ground.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "shape")]
pub enum MarkShape {
    /// A filled disc.
    Circle {
        /// Radius, metres.
        radius_m: f64,
    },
    /// A filled cross (a "+" of two perpendicular bars of equal length), any orientation.
    Cross {
        /// Half the length of a bar (centre to tip), metres.
        half_length_m: f64,
        /// Half the width of a bar, metres.
        half_width_m: f64,
    },
}

impl MarkShape {
    /// Centre-to-edge extent (radius, or bar half length), metres.
    #[must_use]
    pub fn extent_m(&self) -> f64 {
        match *self {
            MarkShape::Circle { radius_m } => radius_m,
            MarkShape::Cross { half_length_m, .. } => half_length_m,
        }
    }

    /// Area, m².
    #[must_use]
    pub fn area_m2(&self) -> f64 {
        match *self {
            MarkShape::Circle { radius_m } => std::f64::consts::PI * radius_m * radius_m,
            MarkShape::Cross {
                half_length_m: l,
                half_width_m: w,
            } => 8.0 * l * w - 4.0 * w * w,
        }
    }

    fn check(&self, label: u32) -> Result<(), GroundError> {
        let bad = |reason: String| Err(GroundError::BadMark { label, reason });
        match *self {
            MarkShape::Circle { radius_m } if !(radius_m.is_finite() && radius_m > 0.0) => {
                bad(format!("radius {radius_m} m is not positive"))
            }
            MarkShape::Cross {
                half_length_m: l,
                half_width_m: w,
            } if !(l.is_finite() && w.is_finite() && w > 0.0 && l > w) => bad(format!(
                "cross half length {l} m and half width {w} m: expected 0 < width < length"
            )),
            _ => Ok(()),
        }
    }
}

/// A ground mark with known map coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundMark {
    /// Label (the `id` of its detection).
    pub label: u32,
    /// Centre in the map frame, metres.
    pub xyz_map_m: Vector3<f64>,
    /// Unit normal of the mark's plane (map frame); `(0, 0, 1)` for a mark on level ground in
    /// an ENU frame.
    pub normal: Vector3<f64>,
    /// Shape and size.
    pub shape: MarkShape,
}

/// The ground marks of a cage / control file: every target, at its `xyz_m` and normal, as a
/// circle of its `dot_radius_m`, or as a cross of half length `dot_radius_m` and half width
/// `cross_width_ratio · dot_radius_m` when `cross_width_ratio` is given.
#[must_use]
pub fn marks_from_cage(cage: &Cage, cross_width_ratio: Option<f64>) -> Vec<GroundMark> {
    cage.targets
        .iter()
        .map(|t| GroundMark {
            label: t.label,
            xyz_map_m: t.xyz_m,
            normal: t.normal,
            shape: match cross_width_ratio {
                Some(k) => MarkShape::Cross {
                    half_length_m: t.dot_radius_m,
                    half_width_m: k * t.dot_radius_m,
                },
                None => MarkShape::Circle {
                    radius_m: t.dot_radius_m,
                },
            },
        })
        .collect()
}

/// An approximate exterior orientation: `p_cam = cam_from_world · (p_map − centre_map_m)`.
///
/// The fields are those of `georef::CameraPose` (which lives in a higher layer): build it as
/// `MarkPose { cam_from_world: p.cam_from_world, centre_map_m: p.centre_map_m,
/// covariance: p.covariance }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MarkPose {
    /// Rotation map → camera.
    pub cam_from_world: Matrix3<f64>,
    /// Perspective centre, map frame, metres.
    pub centre_map_m: Vector3<f64>,
    /// Covariance of the perturbation (δc (m, map axes), δθ (rad, map axes)) with
    /// `centre' = centre + δc`, `map_from_cam' = exp([δθ]×) · map_from_cam`; `None`: use the
    /// σ of [`GroundMarkOptions`].
    #[serde(default)]
    pub covariance: Option<Matrix6<f64>>,
}

/// Options of [`locate_ground_marks`].
#[derive(Debug, Clone, PartialEq)]
pub struct GroundMarkOptions {
    /// Search radius around the prediction, px; `None`: from the pose σ.
    pub search_radius_px: Option<f64>,
    /// Position σ per axis used when the pose has no covariance, metres (default 0.1).
    pub sigma_position_m: f64,
    /// Attitude σ per axis used when the pose has no covariance, radians (default 0.05°).
    pub sigma_angle_rad: f64,
    /// Search radius in σ (default 5).
    pub sigma_factor: f64,
    /// Smallest search radius, px (default 3).
    pub min_search_radius_px: f64,
    /// Dark marks on light ground (`BlackOnWhite`, default) or light on dark.
    pub polarity: Polarity,
    /// Minimum contrast between mark and ground, 8-bit intensity units (default 12).
    pub min_contrast: f32,
}

impl Default for GroundMarkOptions {
    fn default() -> Self {
        Self {
            search_radius_px: None,
            sigma_position_m: 0.1,
            sigma_angle_rad: 0.05f64.to_radians(),
            sigma_factor: 5.0,
            min_search_radius_px: 3.0,
            polarity: Polarity::BlackOnWhite,
            min_contrast: 12.0,
        }
    }
}

impl GroundMarkOptions {
    /// Checks the options.
    ///
    /// # Errors
    /// [`GroundError::BadOption`] naming the first invalid option.
    pub fn validate(&self) -> Result<(), GroundError> {
        let bad = |key, value: f64, expected| {
            Err(GroundError::BadOption {
                key,
                value,
                expected,
            })
        };
        if let Some(r) = self.search_radius_px {
            if !(r.is_finite() && r > 0.0) {
                return bad("search_radius_px", r, "> 0");
            }
        }
        if !(self.sigma_position_m.is_finite() && self.sigma_position_m >= 0.0) {
            return bad("sigma_position_m", self.sigma_position_m, ">= 0");
        }
        if !(self.sigma_angle_rad.is_finite() && self.sigma_angle_rad >= 0.0) {
            return bad("sigma_angle_rad", self.sigma_angle_rad, ">= 0");
        }
        if !(self.sigma_factor.is_finite() && self.sigma_factor > 0.0) {
            return bad("sigma_factor", self.sigma_factor, "> 0");
        }
        if !(self.min_search_radius_px.is_finite() && self.min_search_radius_px >= 0.0) {
            return bad("min_search_radius_px", self.min_search_radius_px, ">= 0");
        }
        if !(self.min_contrast > 0.0 && self.min_contrast < 255.0) {
            return bad("min_contrast", f64::from(self.min_contrast), "0 < c < 255");
        }
        Ok(())
    }
}

/// The measurement of one ground mark.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarkMeasurement {
    /// The mark's label.
    pub label: u32,
    /// Predicted image of the centre, px (OpenCV convention).
    pub predicted_x: f64,
    /// See `predicted_x`.
    pub predicted_y: f64,
    /// Search radius used, px.
    pub search_radius_px: f64,
    /// The measured mark (kind `groundmark`, id = label); `None` when not found.
    pub detection: Option<Detection>,
    /// Why it was not measured (outside the image, no contrast, no or several candidates,
    /// no convergence); `None` when found.
    pub reason: Option<String>,
}

/// Projects a map point; `None` behind the camera or outside the lens model.
fn project(
    lens: &dyn LensModel,
    r: &Matrix3<f64>,
    c: &Vector3<f64>,
    p: &Vector3<f64>,
) -> Option<Point2<f64>> {
    let pc = r * (p - c);
    if !(pc.z > 0.0) {
        return None;
    }
    // Beyond the monotonic radius the distortion folds back: such points are not seen where
    // the model puts them.
    if let Some(rmax) = lens.monotonic_radius() {
        if (pc.x / pc.z).hypot(pc.y / pc.z) > rmax {
            return None;
        }
    }
    lens.project(&pc).ok()
}

/// Two unit axes spanning the plane with normal `n`.
fn plane_axes(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let a = n.cross(&helper).normalize();
    (a, n.cross(&a))
}

/// The predicted centre (px) of a mark, its extent in pixels, and the 1-σ search size (px,
/// the root of the largest eigenvalue of the propagated covariance).
fn predict(
    lens: &dyn LensModel,
    pose: &MarkPose,
    mark: &GroundMark,
    o: &GroundMarkOptions,
) -> Option<(Point2<f64>, f64, f64)> {
    let r = pose.cam_from_world;
    let c = pose.centre_map_m;
    let q0 = project(lens, &r, &c, &mark.xyz_map_m)?;
    let (a, b) = plane_axes(&mark.normal);
    let e = mark.shape.extent_m();
    let mut ext = 0.0;
    for k in 0..8 {
        let t = std::f64::consts::TAU * f64::from(k) / 8.0;
        let p = mark.xyz_map_m + (a * t.cos() + b * t.sin()) * e;
        ext += (project(lens, &r, &c, &p)? - q0).norm() / 8.0;
    }
    // Jacobian of q0 w.r.t. (δc, δθ) by central differences.
    let mut j = SMatrix::<f64, 2, 6>::zeros();
    let hc = 1e-3;
    let ha = 1e-6;
    for k in 0..6 {
        let mut dq = [Point2::origin(); 2];
        for (s, slot) in [1.0, -1.0].iter().zip(dq.iter_mut()) {
            let (rr, cc) = if k < 3 {
                let mut d = Vector3::zeros();
                d[k] = s * hc;
                (r, c + d)
            } else {
                let mut d = Vector3::zeros();
                d[k - 3] = s * ha;
                // map_from_cam' = exp([δθ]×)·map_from_cam ⇒ cam_from_world' = R·exp(−[δθ]×).
                let rot = nalgebra::Rotation3::new(d).into_inner();
                (r * rot.transpose(), c)
            };
            *slot = project(lens, &rr, &cc, &mark.xyz_map_m)?;
        }
        let h = if k < 3 { hc } else { ha };
        let d = (dq[0] - dq[1]) / (2.0 * h);
        j[(0, k)] = d.x;
        j[(1, k)] = d.y;
    }
    let cov = pose.covariance.unwrap_or_else(|| {
        let (sp, sa) = (o.sigma_position_m.powi(2), o.sigma_angle_rad.powi(2));
        Matrix6::from_diagonal(&nalgebra::Vector6::new(sp, sp, sp, sa, sa, sa))
    });
    let s: Matrix2<f64> = j * cov * j.transpose();
    let (tr, det) = (s.trace(), s.determinant());
    let lmax = tr / 2.0 + ((tr * tr / 4.0 - det).max(0.0)).sqrt();
    Some((q0, ext, lmax.max(0.0).sqrt()))
}

/// Bicubic (Keys a = −½) value and gradient at (x, y); `None` unless the 4 × 4 neighbourhood
/// is inside the image.
fn cubic_grad<P: Pixel>(img: &GrayImage<P>, x: f64, y: f64) -> Option<(f64, f64, f64)> {
    let x0 = x.floor();
    let y0 = y.floor();
    if !(x0 >= 1.0 && y0 >= 1.0) {
        return None;
    }
    let (ix, iy) = (x0 as usize, y0 as usize);
    let (w, h) = (img.width(), img.height());
    if ix + 2 >= w || iy + 2 >= h {
        return None;
    }
    let (wx, dwx) = keys_d(x - x0);
    let (wy, dwy) = keys_d(y - y0);
    let data = img.data();
    let (mut v, mut gx, mut gy) = (0.0, 0.0, 0.0);
    for j in 0..4 {
        let row = &data[(iy + j - 1) * w + ix - 1..];
        let (mut r, mut rd) = (0.0, 0.0);
        for i in 0..4 {
            let p = f64::from(row[i].to_f32());
            r += p * wx[i];
            rd += p * dwx[i];
        }
        v += r * wy[j];
        gx += rd * wy[j];
        gy += r * dwy[j];
    }
    Some((v, gx, gy))
}

/// Keys (a = −½) weights for samples at −1, 0, 1, 2 and their derivatives.
fn keys_d(t: f64) -> ([f64; 4], [f64; 4]) {
    let t2 = t * t;
    let t3 = t2 * t;
    (
        [
            -0.5 * t3 + t2 - 0.5 * t,
            1.5 * t3 - 2.5 * t2 + 1.0,
            -1.5 * t3 + 2.0 * t2 + 0.5 * t,
            0.5 * t3 - 0.5 * t2,
        ],
        [
            -1.5 * t2 + 2.0 * t - 0.5,
            4.5 * t2 - 5.0 * t,
            -4.5 * t2 + 4.0 * t + 0.5,
            1.5 * t2 - t,
        ],
    )
}

/// The centre of point symmetry near `start` (see the module documentation) over offsets of
/// length ≤ `support` px: (centre, σ per coordinate), or a reason.
/// `img` may hold any sample type ([`GrayImage<P>`]: `u8`, `u16`, `f32`), read on the 8-bit
/// scale, so an 8-bit image is never widened.
pub fn symmetry_centre<P: Pixel>(
    img: &GrayImage<P>,
    start: Point2<f64>,
    support: f64,
) -> Result<(Point2<f64>, f64), String> {
    let rad = support.ceil() as i64;
    let mut offs: Vec<(f64, f64)> = Vec::new();
    for dy in 0..=rad {
        for dx in -rad..=rad {
            if dy == 0 && dx <= 0 {
                continue;
            }
            let (fx, fy) = (dx as f64, dy as f64);
            if fx.hypot(fy) <= support {
                offs.push((fx, fy));
            }
        }
    }
    let mut c = start;
    let mut g = (0.0f64, 0.0f64);
    let scale = support.max(1.0);
    for _ in 0..30 {
        let mut jtj = Matrix4::<f64>::zeros();
        let mut jte = Vector4::<f64>::zeros();
        let mut n = 0usize;
        for &(dx, dy) in &offs {
            let (Some(a), Some(b)) = (
                cubic_grad(img, c.x + dx, c.y + dy),
                cubic_grad(img, c.x - dx, c.y - dy),
            ) else {
                return Err("the mark is too close to the image border".into());
            };
            let (ux, uy) = (dx / scale, dy / scale);
            let r = a.0 - b.0 - 2.0 * (g.0 * ux + g.1 * uy);
            let jr = Vector4::new(a.1 - b.1, a.2 - b.2, -2.0 * ux, -2.0 * uy);
            jtj += jr * jr.transpose();
            jte += jr * r;
            n += 1;
        }
        let Some(inv) = jtj.try_inverse() else {
            return Err("no edge structure around the mark (flat window)".into());
        };
        let step = -(inv * jte);
        let (sx, sy) = (step[0].clamp(-1.0, 1.0), step[1].clamp(-1.0, 1.0));
        c = Point2::new(c.x + sx, c.y + sy);
        g = (g.0 + step[2], g.1 + step[3]);
        if (c - start).norm() > support {
            return Err("the symmetry centre left the mark".into());
        }
        if sx.hypot(sy) < 1e-5 {
            // Standard error from the final residuals.
            let mut ss = 0.0;
            for &(dx, dy) in &offs {
                if let (Some(a), Some(b)) = (
                    cubic_grad(img, c.x + dx, c.y + dy),
                    cubic_grad(img, c.x - dx, c.y - dy),
                ) {
                    let (ux, uy) = (dx / scale, dy / scale);
                    let r = a.0 - b.0 - 2.0 * (g.0 * ux + g.1 * uy);
                    ss += r * r;
                }
            }
            let s2 = ss / (n.saturating_sub(4).max(1)) as f64;
            let sigma = (s2 * (inv[(0, 0)] + inv[(1, 1)]) / 2.0).max(0.0).sqrt();
            return Ok((c, sigma));
        }
    }
    Err("the centre did not converge".into())
}

/// A connected component of mark pixels.
struct Blob {
    area: usize,
    cx: f64,
    cy: f64,
}

/// 4-connected components of `mask` (w × h).
fn blobs(mask: &[bool], w: usize, h: usize) -> Vec<Blob> {
    let mut seen = vec![false; mask.len()];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for s in 0..mask.len() {
        if !mask[s] || seen[s] {
            continue;
        }
        seen[s] = true;
        stack.push(s);
        let (mut n, mut sx, mut sy) = (0usize, 0.0, 0.0);
        while let Some(p) = stack.pop() {
            let (x, y) = (p % w, p / w);
            n += 1;
            sx += x as f64;
            sy += y as f64;
            let mut push = |q: usize| {
                if mask[q] && !seen[q] {
                    seen[q] = true;
                    stack.push(q);
                }
            };
            if x > 0 {
                push(p - 1);
            }
            if x + 1 < w {
                push(p + 1);
            }
            if y > 0 {
                push(p - w);
            }
            if y + 1 < h {
                push(p + w);
            }
        }
        out.push(Blob {
            area: n,
            cx: sx / n as f64,
            cy: sy / n as f64,
        });
    }
    out
}

/// Finds and measures one mark given its prediction (see the module documentation).
fn measure<P: Pixel>(
    img: &GrayImage<P>,
    mark: &GroundMark,
    q0: Point2<f64>,
    ext: f64,
    search: f64,
    o: &GroundMarkOptions,
) -> Result<Detection, String> {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let inside =
        |x: f64, y: f64| x >= -0.5 && y >= -0.5 && x < w as f64 - 0.5 && y < h as f64 - 0.5;
    if !inside(q0.x, q0.y) {
        return Err("predicted outside the image".into());
    }
    if ext < 1.0 {
        return Err(format!("the mark is only {ext:.2} px large in the image"));
    }
    let half = search + 1.5 * ext + 4.0;
    let x0 = ((q0.x - half).floor() as i64).max(0);
    let y0 = ((q0.y - half).floor() as i64).max(0);
    let x1 = ((q0.x + half).ceil() as i64).min(w - 1);
    let y1 = ((q0.y + half).ceil() as i64).min(h - 1);
    let (ww, wh) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
    let data = img.data();
    let mut vals: Vec<f32> = Vec::with_capacity(ww * wh);
    for y in y0..=y1 {
        let row = &data[(y * w + x0) as usize..=(y * w + x1) as usize];
        vals.extend(row.iter().map(|v| v.to_f32()));
    }
    let dark = o.polarity == Polarity::BlackOnWhite;
    // Signed so that the mark is high: m = dark ? −v : v.
    let sgn = if dark { -1.0f32 } else { 1.0 };
    let mut sorted: Vec<f32> = vals.iter().map(|v| sgn * v).collect();
    sorted.sort_by(f32::total_cmp);
    let scale = ext / mark.shape.extent_m();
    let want = mark.shape.area_m2() * scale * scale;
    let n = sorted.len();
    let bg = sorted[n / 2];
    // The mark's level: the value exceeded by a quarter of the predicted mark area.
    let k = ((0.25 * want).round() as usize).clamp(1, n - 1);
    let peak = sorted[n - k];
    let contrast = peak - bg;
    if !(contrast >= o.min_contrast) {
        return Err(format!(
            "no mark: contrast {contrast:.1} below {} in the search window",
            o.min_contrast
        ));
    }
    let thr = bg + 0.5 * contrast;
    let mask: Vec<bool> = vals.iter().map(|v| sgn * v > thr).collect();
    let cands: Vec<Blob> = blobs(&mask, ww, wh)
        .into_iter()
        .filter(|b| {
            let a = b.area as f64;
            a >= 0.3 * want && a <= 3.0 * want + 4.0
        })
        .filter(|b| {
            let (bx, by) = (b.cx + x0 as f64, b.cy + y0 as f64);
            (bx - q0.x).hypot(by - q0.y) <= search + 0.5 * ext
        })
        .collect();
    let best = match cands.len() {
        0 => {
            return Err(format!(
                "no mark-sized blob within {search:.1} px of the prediction"
            ))
        }
        1 => &cands[0],
        k => {
            return Err(format!(
                "ambiguous: {k} mark-sized blobs within {search:.1} px of the prediction"
            ))
        }
    };
    let start = Point2::new(best.cx + x0 as f64, best.cy + y0 as f64);
    // Support: the mark and its edge blur.
    let support = ext + (0.5 * ext).clamp(3.0, 8.0);
    let (c, sigma) = symmetry_centre(img, start, support)?;
    if (c - start).norm() > 0.5 * ext + 1.0 {
        return Err("the symmetry centre is far from the blob".into());
    }
    let radius_px = match mark.shape {
        MarkShape::Circle { .. } => (best.area as f64 / std::f64::consts::PI).sqrt(),
        MarkShape::Cross { .. } => ext,
    };
    Ok(Detection {
        id: Some(mark.label),
        family: None,
        kind: DetectionKind::Groundmark,
        x: c.x,
        y: c.y,
        sigma_px: sigma,
        radius_px,
        confidence: (f64::from(contrast) / 60.0).clamp(0.0, 1.0),
        polarity: Some(o.polarity),
        ellipse: None,
        code: None,
    })
}

/// Predicts and measures ground marks in one image (see the module documentation). Marks
/// predicted behind the camera or farther than the search radius outside the image are
/// skipped; every other mark gets a [`MarkMeasurement`], with
/// a `reason` when it was not found (outside the image, too small, no contrast, no or several
/// candidates, too close to the border).
/// `img` may hold any sample type ([`GrayImage<P>`]: `u8`, `u16`, `f32`), read on the 8-bit
/// scale, so an 8-bit image is never widened.
///
/// # Errors
/// [`GroundError::BadOption`] for invalid options, [`GroundError::BadPose`] for a non-finite
/// pose or a rotation that is not orthonormal, [`GroundError::BadMark`] for a mark with
/// non-finite coordinates, a zero normal or an invalid shape.
pub fn locate_ground_marks<P: Pixel>(
    img: &GrayImage<P>,
    lens: &dyn LensModel,
    pose: &MarkPose,
    marks: &[GroundMark],
    o: &GroundMarkOptions,
) -> Result<Vec<MarkMeasurement>, GroundError> {
    o.validate()?;
    let r = pose.cam_from_world;
    if !(r.iter().all(|v| v.is_finite()) && pose.centre_map_m.iter().all(|v| v.is_finite())) {
        return Err(GroundError::BadPose {
            reason: "non-finite rotation or centre".into(),
        });
    }
    if !((r * r.transpose() - Matrix3::identity()).norm() < 1e-6 && r.determinant() > 0.0) {
        return Err(GroundError::BadPose {
            reason: "cam_from_world is not a rotation".into(),
        });
    }
    if let Some(c) = &pose.covariance {
        if !c.iter().all(|v| v.is_finite()) {
            return Err(GroundError::BadPose {
                reason: "non-finite covariance".into(),
            });
        }
    }
    let mut out = Vec::new();
    for m in marks {
        m.shape.check(m.label)?;
        if !m.xyz_map_m.iter().all(|v| v.is_finite()) {
            return Err(GroundError::BadMark {
                label: m.label,
                reason: "non-finite coordinates".into(),
            });
        }
        let nn = m.normal.norm();
        if !(nn.is_finite() && nn > 0.0) {
            return Err(GroundError::BadMark {
                label: m.label,
                reason: "zero or non-finite normal".into(),
            });
        }
        let mark = GroundMark {
            normal: m.normal / nn,
            ..*m
        };
        let Some((q0, ext, sigma)) = predict(lens, pose, &mark, o) else {
            continue;
        };
        let search = o
            .search_radius_px
            .unwrap_or(o.sigma_factor * sigma)
            .max(o.min_search_radius_px);
        let (w, h) = (img.width() as f64, img.height() as f64);
        if q0.x < -search || q0.y < -search || q0.x > w + search || q0.y > h + search {
            continue;
        }
        let (detection, reason) = match measure(img, &mark, q0, ext, search, o) {
            Ok(d) => (Some(d), None),
            Err(e) => (None, Some(e)),
        };
        out.push(MarkMeasurement {
            label: m.label,
            predicted_x: q0.x,
            predicted_y: q0.y,
            search_radius_px: search,
            detection,
            reason,
        });
    }
    Ok(out)
}

/// A ground mark that was predicted in an image but not measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissedMark {
    /// The mark's label.
    pub label: u32,
    /// Predicted image of the centre, px (OpenCV convention).
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// Search radius used, px.
    pub search_radius_px: f64,
    /// Why it was not measured.
    pub reason: String,
}

/// The ground marks of one image (`"ground_marks"` in the detection output).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GroundMarkReport {
    /// Marks predicted in (or within the search radius of) the image.
    pub predicted: usize,
    /// Marks measured (they are in the image's `targets`, kind `groundmark`).
    pub found: usize,
    /// Marks predicted but not measured.
    #[serde(default)]
    pub missed: Vec<MissedMark>,
    /// Why no mark could be searched (no pose for the image, no camera); absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub error: Option<String>,
}

impl GroundMarkReport {
    /// Splits measurements into the found detections and the report.
    #[must_use]
    pub fn from_measurements(m: Vec<MarkMeasurement>) -> (Vec<Detection>, GroundMarkReport) {
        let mut report = GroundMarkReport {
            predicted: m.len(),
            ..GroundMarkReport::default()
        };
        let mut found = Vec::new();
        for mm in m {
            match mm.detection {
                Some(d) => found.push(d),
                None => report.missed.push(MissedMark {
                    label: mm.label,
                    x: mm.predicted_x,
                    y: mm.predicted_y,
                    search_radius_px: mm.search_radius_px,
                    reason: mm.reason.unwrap_or_default(),
                }),
            }
        }
        report.found = found.len();
        (found, report)
    }
}

/// Errors of the pose file reader.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PoseFileError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The JSON does not parse or has the wrong shape.
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        /// The file.
        path: std::path::PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// A pose is not acceptable.
    #[error("{path}: images[{index}] ({name}): {message}")]
    Invalid {
        /// The file.
        path: std::path::PathBuf,
        /// 0-based index in `images`.
        index: usize,
        /// The image name.
        name: String,
        /// What is wrong.
        message: String,
    },
}

#[derive(Deserialize)]
struct RawRigid {
    rotation: [[f64; 3]; 3],
    translation: [f64; 3],
}

#[derive(Deserialize)]
struct RawPose {
    name: String,
    cam_from_world: RawRigid,
    #[serde(default)]
    sigma_position_m: Option<f64>,
    #[serde(default)]
    sigma_angle_deg: Option<f64>,
}

#[derive(Deserialize)]
struct RawPoses {
    images: Vec<RawPose>,
}

/// Reads approximate exterior orientations from a JSON pose file (the simulator's
/// `truth.json` is one; other fields are ignored):
///
/// ```json
/// {"images": [{"name": "img_0001.png",
///              "cam_from_world": {"rotation": [[1,0,0],[0,-1,0],[0,0,-1]],
///                                 "translation": [0.0, 0.0, 500.0]},
///              "sigma_position_m": 0.05, "sigma_angle_deg": 0.01}]}
/// ```
/// `p_cam = rotation · p_map + translation` (rows; camera x right, y down, z forward; map
/// frame of the marks, metres). The optional σ (per axis) become a diagonal covariance of
/// the pose (one of them missing: the default of [`GroundMarkOptions`] for it); without
/// either the options' σ are used. Returns (name, pose) in file order.
///
/// # Errors
/// [`PoseFileError`] naming the file and the line, or the entry, at fault (a rotation that is
/// not orthonormal with determinant +1, non-finite numbers, negative σ).
pub fn read_poses(path: &std::path::Path) -> Result<Vec<(String, MarkPose)>, PoseFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| PoseFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_poses(&text, path)
}

/// Parses the text of a pose file ([`read_poses`]); `path` only names it in errors.
///
/// # Errors
/// As [`read_poses`].
pub fn parse_poses(
    text: &str,
    path: &std::path::Path,
) -> Result<Vec<(String, MarkPose)>, PoseFileError> {
    let raw: RawPoses = serde_json::from_str(text).map_err(|e| PoseFileError::Parse {
        path: path.to_path_buf(),
        line: e.line(),
        column: e.column(),
        message: e.to_string(),
    })?;
    let mut out = Vec::with_capacity(raw.images.len());
    for (index, p) in raw.images.into_iter().enumerate() {
        let bad = |message: String| PoseFileError::Invalid {
            path: path.to_path_buf(),
            index,
            name: p.name.clone(),
            message,
        };
        let r = Matrix3::from_fn(|i, j| p.cam_from_world.rotation[i][j]);
        let t = Vector3::from(p.cam_from_world.translation);
        if !(r.iter().all(|v| v.is_finite()) && t.iter().all(|v| v.is_finite())) {
            return Err(bad("non-finite cam_from_world".into()));
        }
        if !((r * r.transpose() - Matrix3::identity()).norm() < 1e-6 && r.determinant() > 0.0) {
            return Err(bad(
                "cam_from_world.rotation is not a rotation (orthonormal, determinant +1)".into(),
            ));
        }
        let covariance = match (p.sigma_position_m, p.sigma_angle_deg) {
            (None, None) => None,
            (sp, sa) => {
                let d = GroundMarkOptions::default();
                let sp = sp.unwrap_or(d.sigma_position_m);
                let sa = sa.map_or(d.sigma_angle_rad, f64::to_radians);
                if !(sp.is_finite() && sp >= 0.0 && sa.is_finite() && sa >= 0.0) {
                    return Err(bad(
                        "sigma_position_m and sigma_angle_deg must be >= 0".into()
                    ));
                }
                let (p2, a2) = (sp * sp, sa * sa);
                Some(Matrix6::from_diagonal(&nalgebra::Vector6::new(
                    p2, p2, p2, a2, a2, a2,
                )))
            }
        };
        out.push((
            p.name.clone(),
            MarkPose {
                cam_from_world: r,
                centre_map_m: -(r.transpose() * t),
                covariance,
            },
        ));
    }
    Ok(out)
}
