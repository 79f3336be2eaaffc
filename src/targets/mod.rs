//! Coded circular target families, their geometry, and printable sheets ([`sheet`]).
//!
//! # Geometry (seen from the front of the print)
//! Lengths are in units of the centre-dot radius `r`. A target is a filled disc of radius `r`,
//! a code ring from `inner·r` to `outer·r` cut into `N` equal sectors, and a quiet zone
//! (background colour) around it:
//!
//! | family | N | ring (inner, outer) | numbering |
//! | --- | --- | --- | --- |
//! | `metashape12`, `metashape14`, `metashape16`, `metashape20` | 12, 14, 16, 20 | 2.25 r – 3.5 r | Metashape |
//! | `aicon12`, `aicon14` | 12, 14 | 2.0 r – 3.0 r | AICON / Petroff |
//!
//! **Sectors and bits.** Sector `s` (0 ≤ s < N) spans the angles `[s·360°/N, (s+1)·360°/N)`
//! measured **counter-clockwise from 3 o'clock as seen on the print** (x right, y *up*); it is
//! filled (dark on a black-on-white print) iff bit `s` of the code is 1. Targets are printed in
//! their canonical orientation, so the printed bit pattern *is* the canonical code, and bit 0
//! (sector 0, just above 3 o'clock) is always filled.
//!
//! An image has y pointing *down*: reading the sectors counter-clockwise in image coordinates
//! reads the print clockwise, i.e. the mirror image. The mirror image of a valid code is
//! another valid code ([`mirror_code`]), not an error (metashape12 #1 ↔ #12), so a y flip in a
//! detector silently mislabels targets.
//!
//! # Numbering
//! A target's identity is rotation invariant: its **canonical code** is the minimum over the
//! N cyclic rotations of the bit pattern ([`canonical_code`]). The target number (1-based, as
//! printed and as written by Metashape as "target N") is `1 +` the rank of the canonical code
//! in ascending order among the valid canonical codes of the family:
//!
//! - **Metashape** ("Circular N bit"): even popcount, popcount ≥ 4, not all sectors filled,
//!   and the longest circular run of empty sectors is at most N/2 − 1 (every half turn holds
//!   a filled sector). This gives 161 (12 bit; #1 = 71, #2 = 75, #161 = 2015), 561 (14 bit;
//!   #1 = 135, #561 = 8127), 2001 (16 bit) and 26 013 (20 bit) codes. The 12- and 14-bit
//!   tables equal the published ones (Metashape expert manual; `matthiashar/marker_detection`
//!   `include/codes.h`); the 16/20-bit order is the same rule, not checked against a real
//!   Metashape PDF.
//! - **AICON / Petroff** (`matthiashar/marker_detection` default numbering, natowi generator):
//!   even popcount, not all filled, and at least one pair of diametrically opposite sectors
//!   both filled. This gives 147 (12 bit) and 516 (14 bit; #1 = 129) codes.
//!
//! Codes with rotational symmetry (e.g. metashape12 #31 = 195) have a unique number but an
//! ambiguous ring orientation ([`Family::is_rotationally_symmetric`]).
//!
//! ```
//! use boresight::targets::{canonical_code, mirror_code, Family};
//! let f = Family::from_name("metashape12").unwrap();
//! assert_eq!(f.codes().len(), 161);
//! assert_eq!(f.code_of(1), Some(71));
//! assert_eq!(f.id_of(canonical_code(71 << 3, 12)), Some(1));
//! // Read in the wrong direction, target 1 looks like target 12.
//! assert_eq!(f.id_of(mirror_code(71, 12)), Some(12));
//! ```

pub mod ids;
pub mod sheet;

use serde::{Deserialize, Serialize};
use std::sync::OnceLock;

pub use ids::parse_id_list;

/// Errors of the target module.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TargetError {
    /// A family name that is not known.
    #[error("unknown target family `{name}`; valid names: {valid}")]
    UnknownFamily {
        /// The name given.
        name: String,
        /// The valid names, comma separated.
        valid: String,
    },
    /// A target number that the family does not have.
    #[error("{family} has no target #{id}: valid numbers are 1 to {count}")]
    UnknownId {
        /// The family.
        family: Family,
        /// The number asked for (1-based).
        id: u32,
        /// How many targets the family has.
        count: u32,
    },
    /// A centre-dot radius that is not a positive finite number.
    #[error("dot radius must be a positive finite number, got {value}")]
    InvalidDotRadius {
        /// The value given.
        value: f64,
    },
    /// An id list (`1-60`, `1,5,9-12`) that cannot be parsed.
    #[error("invalid id list `{text}`: {reason}")]
    InvalidIdList {
        /// The text given.
        text: String,
        /// What is wrong with it.
        reason: String,
    },
}

/// A coded target family: number of sectors, ring geometry and numbering rule.
///
/// Serialised (serde, command line, files) as `metashape12`, `metashape14`, `metashape16`,
/// `metashape20`, `aicon12`, `aicon14`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Family {
    /// Metashape "Circular 12 bit": 161 targets, ring 2.25 r – 3.5 r.
    Metashape12,
    /// Metashape "Circular 14 bit": 561 targets, ring 2.25 r – 3.5 r.
    Metashape14,
    /// Metashape "Circular 16 bit": 2001 targets, ring 2.25 r – 3.5 r.
    Metashape16,
    /// Metashape "Circular 20 bit": 26 013 targets, ring 2.25 r – 3.5 r.
    Metashape20,
    /// AICON / Petroff 12 bit: 147 targets, ring 2 r – 3 r.
    Aicon12,
    /// AICON / Petroff 14 bit: 516 targets, ring 2 r – 3 r.
    Aicon14,
}

impl Family {
    /// All families, in the order of the enum.
    pub const ALL: [Family; 6] = [
        Family::Metashape12,
        Family::Metashape14,
        Family::Metashape16,
        Family::Metashape20,
        Family::Aicon12,
        Family::Aicon14,
    ];

    /// The family of a name (`metashape12` … `aicon14`, ASCII case-insensitive).
    ///
    /// Inverse of [`Family::name`].
    ///
    /// # Errors
    /// [`TargetError::UnknownFamily`], listing the valid names.
    pub fn from_name(s: &str) -> Result<Family, TargetError> {
        let t = s.trim();
        Family::ALL
            .into_iter()
            .find(|f| f.name().eq_ignore_ascii_case(t))
            .ok_or_else(|| TargetError::UnknownFamily {
                name: s.to_string(),
                valid: Family::ALL.map(Family::name).join(", "),
            })
    }

    /// The name used on the command line and in files, e.g. `metashape12`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Family::Metashape12 => "metashape12",
            Family::Metashape14 => "metashape14",
            Family::Metashape16 => "metashape16",
            Family::Metashape20 => "metashape20",
            Family::Aicon12 => "aicon12",
            Family::Aicon14 => "aicon14",
        }
    }

    /// Number of ring sectors (code bits) N.
    #[must_use]
    pub fn bits(self) -> u32 {
        match self {
            Family::Metashape12 | Family::Aicon12 => 12,
            Family::Metashape14 | Family::Aicon14 => 14,
            Family::Metashape16 => 16,
            Family::Metashape20 => 20,
        }
    }

    /// Whether the family uses Metashape numbering (else AICON / Petroff).
    #[must_use]
    pub fn is_metashape(self) -> bool {
        matches!(
            self,
            Family::Metashape12 | Family::Metashape14 | Family::Metashape16 | Family::Metashape20
        )
    }

    /// The canonical codes in target-number order: `codes()[i]` is the code of target `i + 1`.
    /// Ascending. Computed once per family and cached.
    #[must_use]
    pub fn codes(self) -> &'static [u32] {
        static TABLES: [OnceLock<Vec<u32>>; Family::ALL.len()] =
            [const { OnceLock::new() }; Family::ALL.len()];
        // The discriminants are 0..6 in the order of `ALL`.
        TABLES[self as usize].get_or_init(|| enumerate_codes(self))
    }

    /// Number of targets in the family.
    #[must_use]
    pub fn count(self) -> u32 {
        // At most 2^19 codes, fits in u32.
        u32::try_from(self.codes().len()).unwrap_or(u32::MAX)
    }

    /// The canonical code of target number `id` (1-based), `None` if there is no such target.
    ///
    /// Inverse of [`Family::id_of`].
    #[must_use]
    pub fn code_of(self, id: u32) -> Option<u32> {
        let index = usize::try_from(id.checked_sub(1)?).ok()?;
        self.codes().get(index).copied()
    }

    /// The target number (1-based) of a *canonical* code, `None` if the code is not in the
    /// family (including non-canonical rotations: apply [`canonical_code`] first).
    ///
    /// Inverse of [`Family::code_of`].
    #[must_use]
    pub fn id_of(self, canonical_code: u32) -> Option<u32> {
        let index = self.codes().binary_search(&canonical_code).ok()?;
        u32::try_from(index + 1).ok()
    }

    /// The target number of a ring read in any rotation: `id_of(canonical_code(raw, bits))`.
    /// `raw` must be read counter-clockwise *as seen on the print* (in an image with y down,
    /// that is clockwise on screen); a ring read the other way gives the mirror's number.
    #[must_use]
    pub fn decode(self, raw_code: u32) -> Option<u32> {
        self.id_of(canonical_code(raw_code, self.bits()))
    }

    /// The code ring's (inner, outer) radii in units of the centre-dot radius:
    /// Metashape (2.25, 3.5), AICON (2.0, 3.0).
    #[must_use]
    pub fn ring_radii(self) -> (f64, f64) {
        if self.is_metashape() {
            (2.25, 3.5)
        } else {
            (2.0, 3.0)
        }
    }

    /// Whether target `id`'s code equals one of its own non-trivial rotations (so the ring
    /// orientation cannot be recovered from the code). `false` for ids not in the family.
    #[must_use]
    pub fn is_rotationally_symmetric(self, id: u32) -> bool {
        self.code_of(id)
            .is_some_and(|c| is_rotationally_symmetric_code(c, self.bits()))
    }

    /// Whether a canonical code is valid in this family (ignores whether it is canonical).
    fn accepts(self, k: u32) -> bool {
        let n = self.bits();
        let all = mask(n);
        let pop = k.count_ones();
        if k == 0 || k == all || pop % 2 != 0 {
            return false;
        }
        if self.is_metashape() {
            pop >= 4 && longest_zero_run(k, n) < n / 2
        } else {
            let half = n / 2;
            (k & (k >> half) & mask(half)) != 0
        }
    }
}

impl std::fmt::Display for Family {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Family {
    type Err = TargetError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Family::from_name(s)
    }
}

fn mask(bits: u32) -> u32 {
    if bits >= 32 {
        u32::MAX
    } else {
        (1u32 << bits) - 1
    }
}

/// Rotates an N-bit pattern by `k` sectors towards higher sector indices (counter-clockwise on
/// the print).
fn rotate_left(code: u32, k: u32, bits: u32) -> u32 {
    let m = mask(bits);
    let c = code & m;
    let k = k % bits;
    if k == 0 {
        c
    } else {
        ((c << k) | (c >> (bits - k))) & m
    }
}

/// The canonical form of an N-bit ring code: the minimum over its N cyclic rotations. Bits
/// above `bits` are ignored. `bits` must be 1..=31; other values return `code` unchanged.
#[must_use]
pub fn canonical_code(code: u32, bits: u32) -> u32 {
    if bits == 0 || bits > 31 {
        return code;
    }
    (0..bits)
        .map(|k| rotate_left(code, k, bits))
        .min()
        .unwrap_or(code)
}

/// The canonical code seen when the ring of `code` is read in the opposite direction (a
/// mirrored image, a print seen from behind, a y-up/y-down mix-up): the N-bit reversal of
/// `code` (sector s ↔ sector N−1−s), made canonical. Its own inverse on canonical codes.
/// `bits` must be 1..=31; other values return `code` unchanged.
#[must_use]
pub fn mirror_code(code: u32, bits: u32) -> u32 {
    if bits == 0 || bits > 31 {
        return code;
    }
    let reversed = (code & mask(bits)).reverse_bits() >> (32 - bits);
    canonical_code(reversed, bits)
}

fn is_rotationally_symmetric_code(code: u32, bits: u32) -> bool {
    (1..bits).any(|k| rotate_left(code, k, bits) == code & mask(bits))
}

/// Longest circular run of 0 bits in an N-bit pattern (N for the all-zero pattern).
fn longest_zero_run(code: u32, bits: u32) -> u32 {
    let mut best = 0;
    let mut run = 0;
    // Two passes around the ring catch runs that wrap past sector 0.
    for i in 0..2 * bits {
        if code >> (i % bits) & 1 == 0 {
            run += 1;
            best = best.max(run);
        } else {
            run = 0;
        }
    }
    best.min(bits)
}

fn enumerate_codes(family: Family) -> Vec<u32> {
    let n = family.bits();
    // A canonical code other than 0 is odd (else rotating right makes it smaller) and, unless
    // all bits are set, has its top bit clear, so only odd values below 2^(N-1) are tried.
    (1..1u32 << (n - 1))
        .step_by(2)
        .filter(|&k| canonical_code(k, n) == k && family.accepts(k))
        .collect()
}

/// Colours of a target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Polarity {
    /// Black dot and sectors on white (the usual print).
    #[default]
    BlackOnWhite,
    /// White dot and sectors on black (e.g. retro-reflective film on a dark carrier).
    WhiteOnBlack,
}

/// One target's pattern in its own plane, for rendering (simulator, sheets) and for checks.
///
/// Build it with [`TargetPattern::coded`] or [`TargetPattern::uncoded`], which validate the
/// fields; the fields are public for reading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TargetPattern {
    /// The family, `None` for an uncoded dot.
    pub family: Option<Family>,
    /// The canonical code as printed (bit s = sector s filled); 0 for an uncoded dot.
    pub code: u32,
    /// Colours.
    pub polarity: Polarity,
    /// Radius of the centre dot, in the caller's length unit (e.g. mm).
    pub dot_radius: f64,
}

impl TargetPattern {
    /// The coded target number `id` (1-based) of `family`, printed in canonical orientation.
    ///
    /// # Errors
    /// [`TargetError::UnknownId`] if the family has no such target;
    /// [`TargetError::InvalidDotRadius`] if `dot_radius` is not positive and finite.
    pub fn coded(
        family: Family,
        id: u32,
        polarity: Polarity,
        dot_radius: f64,
    ) -> Result<TargetPattern, TargetError> {
        if !(dot_radius.is_finite() && dot_radius > 0.0) {
            return Err(TargetError::InvalidDotRadius { value: dot_radius });
        }
        let code = family.code_of(id).ok_or(TargetError::UnknownId {
            family,
            id,
            count: family.count(),
        })?;
        Ok(TargetPattern {
            family: Some(family),
            code,
            polarity,
            dot_radius,
        })
    }

    /// An uncoded dot of radius `dot_radius` (a non-positive or non-finite radius gives a dot
    /// of no area).
    #[must_use]
    pub fn uncoded(polarity: Polarity, dot_radius: f64) -> TargetPattern {
        TargetPattern {
            family: None,
            code: 0,
            polarity,
            dot_radius,
        }
    }

    /// The target number, `None` for an uncoded dot (or a code not in the family).
    #[must_use]
    pub fn id(&self) -> Option<u32> {
        self.family
            .and_then(|f| f.id_of(canonical_code(self.code, f.bits())))
    }

    /// The code ring's (inner, outer) radii in the length unit of `dot_radius`; `None` for an
    /// uncoded dot.
    #[must_use]
    pub fn ring_radii(&self) -> Option<(f64, f64)> {
        self.family.map(|f| {
            let (a, b) = f.ring_radii();
            (a * self.dot_radius, b * self.dot_radius)
        })
    }

    /// Whether the print is dark at the point (x, y) of the target plane.
    ///
    /// Frame: origin at the target centre, **x right, y up as seen on the print** (not the
    /// image's y down), same length unit as `dot_radius`. Black on white: dark inside the dot
    /// (r ≤ dot radius, boundary included) and inside filled sectors of the ring
    /// (inner ≤ r < outer; sector s covers angles [s·360°/N, (s+1)·360°/N) counter-clockwise
    /// from +x and is filled iff bit s of `code` is set); light elsewhere. White on black is
    /// the exact complement everywhere (the carrier is dark beyond the quiet zone too).
    #[must_use]
    pub fn is_dark_at(&self, x: f64, y: f64) -> bool {
        let r = x.hypot(y);
        let mut mark = r <= self.dot_radius;
        if !mark {
            if let Some(f) = self.family {
                let (inner, outer) = f.ring_radii();
                if r >= inner * self.dot_radius && r < outer * self.dot_radius {
                    let n = f.bits();
                    let turn = y.atan2(x).rem_euclid(std::f64::consts::TAU);
                    // Truncation is the floor for non-negative values; clamp rounding at 2π.
                    let s = ((turn / std::f64::consts::TAU * f64::from(n)) as u32).min(n - 1);
                    mark = self.code >> s & 1 == 1;
                }
            }
        }
        match self.polarity {
            Polarity::BlackOnWhite => mark,
            Polarity::WhiteOnBlack => !mark,
        }
    }

    /// Radius of the area that belongs to the target (pattern plus background margin), in the
    /// unit of `dot_radius`: coded targets `(outer + 1)·r` (one dot radius of background
    /// beyond the ring: 4.5 r Metashape, 4 r AICON), uncoded dots 3 r. Neighbouring targets
    /// and other marks should stay outside it.
    #[must_use]
    pub fn quiet_zone_radius(&self) -> f64 {
        match self.family {
            Some(f) => (f.ring_radii().1 + 1.0) * self.dot_radius,
            None => 3.0 * self.dot_radius,
        }
    }
}
