//! Image → measurements: ring-coded targets, uncoded dots and chessboard corners, to subpixel
//! precision.
//!
//! ## Conventions
//! - **Pixels**: OpenCV's convention, the centre of the top-left pixel is (0, 0), x right,
//!   y down. Every coordinate in this module (detections, ellipses, chessboard corners) uses it.
//! - **Intensities**: read as `f32` on the 8-bit scale 0–255 from a [`GrayImage`] of `u8`,
//!   `u16` (value / 257) or `f32` samples ([`GrayImageU8`], [`GrayImageU16`],
//!   [`GrayImageF32`]); contrast thresholds in [`DetectOptions`] are in those units.
//!
//! ## Memory
//! The coded-target detector works on the image in its own sample type, so an 8-bit image is
//! never widened (an `f32` copy would be 4× the 8-bit image): JPEG files decode straight to
//! their 8-bit luma channel, PNG files row by row and TIFF files strip by strip (or tile by
//! tile) straight to grey of their bit depth, `u16` for 16-bit data, without a full-size
//! colour buffer and without holding the file in memory ([`batch::load_gray`]); the
//! candidate stage allocates nothing of image size (threshold statistics on an 8 × 8-pixel
//! tile grid, run-length labelling in bands of rows with band-local buffers, see
//! `candidates`); each candidate then only samples the image around itself. The steps after
//! detection are generic over the sample type too ([`ground::locate_ground_marks`],
//! [`detect_chessboard`], [`overlay::write_overlay`]; labelling reads no pixels), and
//! `boresight detect` runs them on the narrow image ([`batch::detect_image_file_any`]), so no
//! `f32` copy is made anywhere on the CLI path. Peak memory of a whole detection is about the
//! grey image (1 byte per pixel, 2 for 16-bit files) plus the compressed JPEG file and a few
//! bands' runs (issue 4, deliverable 7: ≤ 3× the 8-bit image); an overlay adds one byte per
//! overlay pixel (an indexed-colour drawing) and its compressed PNG; a chessboard search
//! adds two `f32` blurred copies. Measured in BENCHMARKS.md, "Detection speed".
//! - **Ring codes**: sector `s` of the code ring spans `[s·360°/N, (s+1)·360°/N)`
//!   *counter-clockwise as seen on the print*, starting at 3 o'clock, filled iff bit `s` is set.
//!   Because the image y axis points down, counter-clockwise on the print is *clockwise on the
//!   screen* (decreasing `atan2(y, x)` in pixel coordinates) for a frontal, non-mirrored view.
//!   The reader therefore walks the ring with the orientation-reversing parametrisation
//!   `c + A·(cos φ, −sin φ)` of the fitted dot ellipse (`A` with positive determinant, see
//!   [`Ellipse::affine`]); a mirrored image reads the mirror code (another valid id or none),
//!   which no detector can tell apart from a genuine target.
//!
//! ## Pipeline (coded targets and dots, [`detect_coded_targets`])
//! 1. Candidates: a tile min/max adaptive threshold and connected components of dark and
//!    bright pixels over run-length encoded rows (`candidates`), bands of rows in parallel;
//!    cheap fill-ratio and contrast checks drop texture before any edge work.
//!    Candidates are then processed in parallel (rayon).
//! 2. Dot ellipse: subpixel edge points along rays from the blob centre (maximum of the
//!    directional derivative of the interpolated image, parabolic peak; a coarse bilinear
//!    pass of at most 64 rays, then a measured pass whose rays are scanned bilinearly and
//!    resampled bicubically around the peak, repeated only when it moved the ellipse by more
//!    than a fifth of its search range) and a
//!    gradient-weighted direct least-squares fit (Halíř–Flusser) with rejection of edge points
//!    by their Sampson distance; then the final ellipse from image gradients without edge
//!    points, the dual-conic fit of Ouellet & Hébert ([`ellipse::fit_dual_conic`]) over a band
//!    around the edge that stays inside the gap between dot and ring.
//! 3. Code: the ring is sampled at three radii between the inner and the outer ring radius
//!    along the dot ellipse, normalised by the dot and background (gap) intensities, aligned to
//!    the sector grid (phase refined to a fraction of a sample) and voted per sector; a sector
//!    that is not clearly filled or empty, a non-uniform gap between dot and ring, a disturbed
//!    quiet zone, a code that is not in the family, or any sample outside the image rejects the
//!    candidate (never a guess). A dot whose ring band is empty is an `uncoded` dot.
//! 4. Centre: the outer ring boundary is fitted on the filled sectors from image gradients as
//!    the dot ellipse scaled and shifted (support-function least squares, well posed on partial
//!    arcs); the image of the true centre is the singular point of the degenerate member of the
//!    pencil of the dot conic and that ring conic ([`ellipse::concentric_centre`]), which
//!    removes the perspective (eccentricity) bias of the plain ellipse centre. The correction
//!    is applied when it is significant and plausibly small; [`Detection::ellipse`] keeps the
//!    plain dot ellipse.
//! 5. `sigma_px`: the standard error of each centre coordinate, px, biases included (`sigma`,
//!    sigma1), the quadrature sum of (a) the fit's statistical error — for small dots (≤ 6 px)
//!    the intensity-model refinement's covariance scaled by its residual variance, otherwise
//!    the RMS Sampson residual of the ray edge points × √(2/n), n counting independent points
//!    (at most one per perimeter pixel on a small dot whose refinement failed); (b) for the
//!    intensity refinement a model floor of 0.005 px (pixel integration and grid phase that
//!    the model does not represent); (c) where the eccentricity correction was not evaluated
//!    (uncoded dots, no usable ring fit) the expected perspective bias of the ellipse centre,
//!    r²·sin θ·cos θ / f over √2, f taken as the larger image dimension. (a) and (b) are
//!    × k²/(k²−1) when the correction (ring radius k dot radii) was applied. Measured against
//!    simulator truth by the accuracy benchmark's σ-honesty table (z = error/σ RMS ≈ 1).
//!
//! Chessboards: [`detect_chessboard`] (see [`chessboard`] for the corner order).
//!
//! Uncoded cage targets: [`label::label_uncoded`] labels the dots from a cage after resecting
//! the image from its coded targets. Ground marks in aerial images:
//! [`ground::locate_ground_marks`] from approximate exterior orientations.

// `!(x > 0.0)` is used on purpose: it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod batch;
mod candidates;
pub mod centroid;
pub mod chessboard;
mod coded;
pub mod ellipse;
pub mod exif;
pub mod ground;
mod image;
pub mod label;
pub mod overlay;
pub mod plain_ecc;
mod profile;
mod refine;
mod ring_check;
mod ring_parts;
mod sigma;
#[cfg(test)]
mod test_rng;

pub use self::chessboard::{
    chessboard_detections, corner_subpix, detect_chessboard, ChessboardError, ChessboardOptions,
};
pub use self::coded::detect_coded_targets;
pub use self::ellipse::Ellipse;
pub use self::image::{
    GrayImage, GrayImageAny, GrayImageF32, GrayImageU16, GrayImageU8, ImageView, Pixel,
};

pub use crate::targets::{canonical_code, Polarity};

use crate::targets::Family;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// Errors of the detectors.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DetectError {
    /// An image buffer does not match its declared size.
    #[error(
        "image buffer of {len} elements does not hold {width}x{height} pixels with stride {stride}"
    )]
    BadImageBuffer {
        /// Declared width, px.
        width: usize,
        /// Declared height, px.
        height: usize,
        /// Declared row stride, elements.
        stride: usize,
        /// Actual buffer length, elements.
        len: usize,
    },
    /// An option is out of range.
    #[error("detect option {key} = {value} is invalid: expected {expected}")]
    BadOption {
        /// Option name.
        key: &'static str,
        /// Value given.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// A code book is inconsistent.
    #[error("code book {name}: {problem}")]
    BadCodeBook {
        /// Code book name.
        name: String,
        /// What is wrong.
        problem: String,
    },
}

/// What a detection is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DetectionKind {
    /// A ring-coded target with a decoded id.
    Coded,
    /// A dot without a code ring.
    Uncoded,
    /// A chessboard inner corner (id = row-major corner index).
    Chessboard,
    /// A ground mark in an aerial image (id = the mark's label), written `groundmark`.
    #[serde(rename = "groundmark")]
    Groundmark,
}

/// The code book of a ring-coded target family, as the detector needs it: the number of bits,
/// the ring radii in units of the dot radius, and the map from canonical code (minimum over
/// cyclic rotations) to target id.
#[derive(Debug, Clone, PartialEq)]
pub struct CodeBook {
    name: String,
    bits: u32,
    ring_inner: f64,
    ring_outer: f64,
    ids: HashMap<u32, u32>,
}

impl CodeBook {
    /// The code book of a [`Family`] (its codes, numbering and ring radii).
    #[must_use]
    pub fn from_family(family: Family) -> Self {
        let (ring_inner, ring_outer) = family.ring_radii();
        let ids = family
            .codes()
            .iter()
            .enumerate()
            .map(|(i, &c)| (c, i as u32 + 1))
            .collect();
        Self {
            name: family.name().to_string(),
            bits: family.bits(),
            ring_inner,
            ring_outer,
            ids,
        }
    }

    /// Builds a code book. `codes[i]` is the canonical code of target id `first_id + i`
    /// (ids are 1-based as printed for all supported families, so `first_id` is normally 1).
    /// `ring_inner`, `ring_outer` are the code ring's radii in dot radii (Metashape 2.25 and
    /// 3.5, AICON 2.0 and 3.0).
    ///
    /// # Errors
    /// [`DetectError::BadCodeBook`] for `bits` outside 8..=24, radii not `1 < inner < outer`,
    /// a code that is not canonical, or a duplicate code.
    pub fn new(
        name: &str,
        bits: u32,
        ring_inner: f64,
        ring_outer: f64,
        codes: &[u32],
        first_id: u32,
    ) -> Result<Self, DetectError> {
        let bad = |problem: String| DetectError::BadCodeBook {
            name: name.to_string(),
            problem,
        };
        if !(8..=24).contains(&bits) {
            return Err(bad(format!("bits = {bits}, expected 8..=24")));
        }
        if !(ring_inner > 1.0 && ring_outer > ring_inner && ring_outer.is_finite()) {
            return Err(bad(format!(
                "ring radii {ring_inner}..{ring_outer}, expected 1 < inner < outer"
            )));
        }
        let mut ids = HashMap::with_capacity(codes.len());
        for (i, &c) in codes.iter().enumerate() {
            if canonical_code(c, bits) != c {
                return Err(bad(format!("code {c} (index {i}) is not canonical")));
            }
            if ids.insert(c, first_id + i as u32).is_some() {
                return Err(bad(format!("code {c} appears twice")));
            }
        }
        Ok(Self {
            name: name.to_string(),
            bits,
            ring_inner,
            ring_outer,
            ids,
        })
    }

    /// Family name, as written into detections (`metashape12`, `aicon14`, …).
    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of code sectors.
    #[must_use]
    pub fn bits(&self) -> u32 {
        self.bits
    }

    /// Ring radii (inner, outer) in dot radii.
    #[must_use]
    pub fn ring_radii(&self) -> (f64, f64) {
        (self.ring_inner, self.ring_outer)
    }

    /// The id of a code read in any rotation; `None` if it is not in the family.
    #[must_use]
    pub fn id_of(&self, code: u32) -> Option<u32> {
        self.ids.get(&canonical_code(code, self.bits)).copied()
    }
}

/// Options of [`detect_coded_targets`].
#[derive(Debug, Clone)]
pub struct DetectOptions {
    /// The coded target family; `None` detects dots only (every dot is `uncoded`).
    pub codebook: Option<CodeBook>,
    /// Which contrast to look for; `None` for both.
    pub polarity: Option<Polarity>,
    /// Smallest dot radius to detect, px (≥ 2).
    pub min_dot_radius_px: f64,
    /// Largest dot radius to detect, px.
    pub max_dot_radius_px: f64,
    /// Minimum local contrast between dot and background, 8-bit intensity units.
    pub min_contrast: f32,
    /// Report dots without a code ring (`kind: uncoded`).
    pub report_uncoded: bool,
    /// Correct the perspective (eccentricity) bias of coded targets from the ring boundaries.
    pub eccentricity_correction: bool,
    /// Largest RMS edge residual accepted for the dot ellipse, in units of the semi-minor axis.
    pub max_relative_edge_rms: f64,
    /// An approximate camera (OpenCV pixel convention) to correct the perspective
    /// (eccentricity) bias of uncoded dots from their ellipse shape and their neighbours
    /// ([`plain_ecc::correct_plain_dot_eccentricity`] with default options); `None` (the
    /// default) reports the plain ellipse centre. Coded targets are corrected from their ring
    /// either way.
    pub plain_dot_lens: Option<crate::camera::AnyLens>,
}

impl Default for DetectOptions {
    fn default() -> Self {
        Self {
            codebook: None,
            polarity: None,
            min_dot_radius_px: 3.0,
            max_dot_radius_px: 80.0,
            min_contrast: 12.0,
            report_uncoded: true,
            eccentricity_correction: true,
            max_relative_edge_rms: 0.08,
            plain_dot_lens: None,
        }
    }
}

impl DetectOptions {
    /// Checks the options.
    ///
    /// # Errors
    /// [`DetectError::BadOption`] naming the first invalid option.
    pub fn validate(&self) -> Result<(), DetectError> {
        let bad = |key, value: f64, expected| {
            Err(DetectError::BadOption {
                key,
                value,
                expected,
            })
        };
        if !(self.min_dot_radius_px >= 2.0) {
            return bad("min_dot_radius_px", self.min_dot_radius_px, ">= 2");
        }
        if !(self.max_dot_radius_px >= self.min_dot_radius_px && self.max_dot_radius_px <= 1000.0) {
            return bad(
                "max_dot_radius_px",
                self.max_dot_radius_px,
                "min_dot_radius_px ..= 1000",
            );
        }
        if !(self.min_contrast > 0.0 && self.min_contrast < 255.0) {
            return bad("min_contrast", f64::from(self.min_contrast), "0 < c < 255");
        }
        if !(self.max_relative_edge_rms > 0.0) {
            return bad("max_relative_edge_rms", self.max_relative_edge_rms, "> 0");
        }
        Ok(())
    }
}

/// One detected target or corner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// Target id (1-based as printed) for coded targets, row-major corner index for chessboard
    /// corners, `None` for unlabelled dots.
    pub id: Option<u32>,
    /// Family name (`aicon14`, …) for coded targets, `None` otherwise.
    pub family: Option<String>,
    /// What was detected.
    pub kind: DetectionKind,
    /// Best estimate of the image of the target centre (eccentricity-corrected for coded
    /// targets), px, OpenCV convention.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// Standard error of (x, y) per coordinate, px.
    pub sigma_px: f64,
    /// Dot radius, px (geometric mean of the ellipse semi-axes); 0 for chessboard corners.
    pub radius_px: f64,
    /// Confidence in 0..1 (1 = clean code, sharp edge fit).
    pub confidence: f64,
    /// Contrast of the target.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub polarity: Option<Polarity>,
    /// The fitted dot ellipse (its centre is not eccentricity-corrected).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub ellipse: Option<Ellipse>,
    /// The code as read, canonical (minimum over rotations), for coded targets.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub code: Option<u32>,
}

/// Why a candidate was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RejectReason {
    /// Too few edge points or a poor ellipse fit (not a dot).
    BadEdgeFit,
    /// The target (dot, ring or quiet zone) reaches beyond the image border.
    BorderCut,
    /// Dot and background differ by less than `min_contrast`.
    LowContrast,
    /// The gap between dot and ring is not uniform background (occlusion, clutter).
    GapNotClean,
    /// The zone outside the ring is not uniform background (occlusion, clutter).
    QuietZoneNotClean,
    /// A sector is neither clearly filled nor clearly empty, or the radii disagree.
    AmbiguousSector,
    /// The code read is not in the family (parity or other rule failed).
    UnknownCode,
    /// The ring is partly hidden or overlaid: the dark parts of the ring are not the printed
    /// sectors of the code read (a filled sector's inner or outer edge is not on the ring's
    /// circles, or it is not dark over its whole width at every reading radius), as when an
    /// object in front cuts a sector or a neighbouring print reaches into the ring.
    PartialOcclusion,
    /// The ring's sectors are decided clearly better on another family's sector count than on
    /// this family's: a target of another family (same ring radii, other number of sectors),
    /// whose ring can read as a valid code on the wrong grid.
    SectorCountMismatch,
    /// The code transitions (the angles where the ring changes between filled and empty) are
    /// not on one grid of the family's equal sectors: their RMS distance from the best-phased
    /// grid exceeds what noise, blur and the ellipse's error allow. A filled sector partly
    /// hidden under an occluding edge or a white carrier, or a foreign shape in the ring,
    /// moves a transition off the grid while the sector means can still read as a valid code.
    OffGridTransition,
    /// The ring's angular profile is not explained clearly better by this family's sector
    /// count than by another family's: a blurred model of the printed runs (phase, levels and
    /// blur fitted) leaves about as small a residual on another sector count, which happens
    /// when the blur is a large part of the ring's narrow runs or of its band (small dots,
    /// heavy blur, oblique views). The ring could be another family's: not read.
    AmbiguousSectorCount,
    /// A ring was seen but no code book was given.
    NoCodeBook,
}

/// A rejected candidate, for diagnostics and overlays.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rejected {
    /// Candidate centre, px, OpenCV convention.
    pub x: f64,
    /// Candidate centre, px.
    pub y: f64,
    /// Why it was rejected.
    pub reason: RejectReason,
}

/// The detections of one image.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DetectionResult {
    /// Accepted detections.
    pub targets: Vec<Detection>,
    /// Candidates that looked like dots with a ring but were rejected.
    pub rejected: Vec<Rejected>,
}
