//! Hazards for the detection benchmark, and the list of prints of a scenario.
//!
//! Distractors and occluders are real objects of the scene (prints in the cage's planes or on
//! the ground), so they are seen in perspective, blurred and occluded like the targets; each
//! one is listed in `truth.json` with its kind and its image position.

use nalgebra::Vector3;
use serde::Serialize;

use super::render::{text_half_size, Carrier, Print, PrintPattern};
use super::rng::Rng;
use super::scenario::Scenario;
use crate::cage::{CageTarget, TargetKind};
use crate::targets::{Family, Polarity, TargetPattern};

/// Hazards to include (all off by default).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Hazards {
    /// Number of occluding plates, each placed in front of a random target.
    pub occlusions: usize,
    /// Add distractors: plain circles, rings with invalid codes, rings of another family,
    /// rings without a centre dot, codes with one sector misprinted, checkerboard patches,
    /// printed text labels.
    pub distractors: bool,
    /// Aim every other terrestrial exposure off the cage centre (1.6 m sideways), so that
    /// targets are cut by the image border.
    pub border_cuts: bool,
    /// Low contrast (light 0.5, dark 0.35, background 0.42).
    pub low_contrast: bool,
    /// Motion blur length, px (0: none), along the image direction `motion_direction_rad`.
    pub motion_blur_px: f64,
    /// Direction of the motion blur, radians from the image +x axis.
    pub motion_direction_rad: f64,
}

/// What a print is, for the truth file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PrintRole {
    /// A cage / control target with this label.
    Target(u32),
    /// A plain circle (an uncoded dot that is not in the cage).
    PlainCircle,
    /// A ring whose code is not a valid code of its family.
    InvalidCode,
    /// A valid ring of another family than the cage's.
    OtherFamily,
    /// A ring without its centre dot.
    NoCentreDot,
    /// A valid code with one sector misprinted (flipped).
    MisprintedSector,
    /// A checkerboard patch.
    Checkerboard,
    /// Printed text (a short label in a dot-matrix font).
    Text,
    /// An occluding plate.
    Occluder,
}

/// The print of a cage target (carrier = its quiet zone; axes from
/// [`CageTarget::print_axes`]).
#[must_use]
pub fn target_print(
    t: &CageTarget,
    world_rot: &nalgebra::Matrix3<f64>,
    world_t: &Vector3<f64>,
) -> Print {
    let pattern = match t.kind {
        TargetKind::Coded(f) => {
            TargetPattern::coded(f, t.label, Polarity::BlackOnWhite, t.dot_radius_m)
                .unwrap_or_else(|_| TargetPattern::uncoded(Polarity::BlackOnWhite, t.dot_radius_m))
        }
        TargetKind::Uncoded => TargetPattern::uncoded(Polarity::BlackOnWhite, t.dot_radius_m),
    };
    let (x, y) = t.print_axes();
    Print {
        centre: world_rot * t.xyz_m + world_t,
        normal: world_rot * t.normal,
        x_axis: world_rot * x,
        y_axis: world_rot * y,
        pattern: PrintPattern::Target(pattern),
        carrier: Carrier::Disc(pattern.quiet_zone_radius()),
    }
}

/// All prints of a scenario (targets first, in cage order), with their roles.
#[must_use]
pub fn scenario_prints<L>(s: &Scenario<L>) -> Vec<(Print, PrintRole)> {
    let rot = s.world_from_cage_rotation;
    let tr = s.world_from_cage_translation_m;
    let cage = &s.config.cage;
    let mut out: Vec<(Print, PrintRole)> = cage
        .targets
        .iter()
        .map(|t| (target_print(t, &rot, &tr), PrintRole::Target(t.label)))
        .collect();
    let hz = &s.config.hazards;
    let mut rng = Rng::new(s.config.seed, 0xD15_7AC7);
    if hz.distractors {
        // Midpoints between neighbouring targets of the same plane, away from every target.
        let mut spots: Vec<(Vector3<f64>, &CageTarget)> = Vec::new();
        let nn: Vec<f64> = cage
            .targets
            .iter()
            .map(|a| {
                cage.targets
                    .iter()
                    .filter(|b| b.label != a.label)
                    .map(|b| (a.xyz_m - b.xyz_m).norm())
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        for (i, a) in cage.targets.iter().enumerate() {
            for b in cage.targets.iter().skip(i + 1) {
                if a.normal != b.normal || (a.xyz_m - b.xyz_m).dot(&a.normal).abs() > 1e-3 {
                    continue;
                }
                let m = (a.xyz_m + b.xyz_m) / 2.0;
                let clear = cage
                    .targets
                    .iter()
                    .all(|t| (t.xyz_m - m).norm() > 12.0 * t.dot_radius_m.max(a.dot_radius_m))
                    && spots
                        .iter()
                        .all(|(q, _)| (q - m).norm() > 12.0 * a.dot_radius_m);
                if clear && (a.xyz_m - b.xyz_m).norm() < 1.6 * nn[i] {
                    spots.push((m, a));
                }
            }
        }
        let kinds = [
            PrintRole::PlainCircle,
            PrintRole::InvalidCode,
            PrintRole::OtherFamily,
            PrintRole::NoCentreDot,
            PrintRole::MisprintedSector,
            PrintRole::Checkerboard,
            PrintRole::Text,
        ];
        const TEXTS: [&str; 4] = ["CAGE 07", "07", "A12", "TOP"];
        let fam = cage
            .targets
            .iter()
            .find_map(|t| match t.kind {
                TargetKind::Coded(f) => Some(f),
                TargetKind::Uncoded => None,
            })
            .unwrap_or(Family::Metashape12);
        let other = if fam == Family::Metashape14 {
            Family::Metashape12
        } else {
            Family::Metashape14
        };
        let take = spots.len().min(3 * kinds.len());
        for k in 0..take {
            let idx = (k * spots.len()) / take.max(1);
            let (m, like) = spots[idx];
            let kind = kinds[k % kinds.len()];
            let r = like.dot_radius_m;
            let bits = fam.bits();
            let pattern = match kind {
                PrintRole::PlainCircle => {
                    PrintPattern::Target(TargetPattern::uncoded(Polarity::BlackOnWhite, r))
                }
                PrintRole::InvalidCode => {
                    // An odd number of filled sectors is never a code of any family (the
                    // earlier 0b111 | 1 << (bits / 2) had four: metashape12's id 1).
                    let code = 0b11 | (1 << (bits / 2));
                    let mut t = TargetPattern::uncoded(Polarity::BlackOnWhite, r);
                    t.family = Some(fam);
                    t.code = code;
                    PrintPattern::Target(t)
                }
                PrintRole::OtherFamily => {
                    let id = 1 + (rng.next_u64() % u64::from(other.count())) as u32;
                    PrintPattern::Target(
                        TargetPattern::coded(other, id, Polarity::BlackOnWhite, r)
                            .unwrap_or_else(|_| TargetPattern::uncoded(Polarity::BlackOnWhite, r)),
                    )
                }
                PrintRole::NoCentreDot | PrintRole::MisprintedSector => {
                    let id = 1 + (rng.next_u64() % u64::from(fam.count())) as u32;
                    let mut t = TargetPattern::coded(fam, id, Polarity::BlackOnWhite, r)
                        .unwrap_or_else(|_| TargetPattern::uncoded(Polarity::BlackOnWhite, r));
                    if kind == PrintRole::NoCentreDot {
                        PrintPattern::RingNoDot(t)
                    } else {
                        // Flip one sector; the result is either invalid or another id.
                        t.code ^= 1 << (rng.next_u64() % u64::from(bits));
                        PrintPattern::Target(t)
                    }
                }
                PrintRole::Text => {
                    let text = TEXTS[(k / kinds.len()) % TEXTS.len()];
                    let cols = (6 * text.chars().count()).max(2) - 1;
                    // At most 12 r wide, so that it stays clear of the neighbouring targets.
                    let cell_m = (0.5 * r).min(12.0 * r / cols as f64);
                    PrintPattern::Text { text, cell_m }
                }
                _ => PrintPattern::Checkerboard {
                    square_m: 1.5 * r,
                    n: 4,
                },
            };
            let (x, y) = like.print_axes();
            let carrier = match pattern {
                PrintPattern::Target(t) | PrintPattern::RingNoDot(t) => {
                    let qz = match t.family {
                        Some(f) => (f.ring_radii().1 + 1.0) * r,
                        None => 3.0 * r,
                    };
                    Carrier::Disc(qz)
                }
                PrintPattern::Checkerboard { square_m, n } => {
                    let h = f64::from(n) * square_m / 2.0 + 0.5 * r;
                    Carrier::Rect(h, h)
                }
                PrintPattern::Text { text, cell_m } => {
                    let (hw, hh) = text_half_size(text, cell_m);
                    Carrier::Rect(hw + cell_m, hh + cell_m)
                }
                PrintPattern::Plate { .. } | PrintPattern::Cross { .. } => Carrier::Disc(r),
            };
            out.push((
                Print {
                    centre: rot * m + tr,
                    normal: rot * like.normal,
                    x_axis: rot * x,
                    y_axis: rot * y,
                    pattern,
                    carrier,
                },
                kind,
            ));
        }
    }
    for _ in 0..hz.occlusions {
        let n = cage.targets.len() as u64;
        let t = &cage.targets[(rng.next_u64() % n) as usize];
        let (x, y) = t.print_axes();
        let r = t.dot_radius_m;
        // A plate a little in front of the target, covering about half of it side-on.
        let shift = (rng.uniform() * 2.0 - 1.0) * 2.5 * r;
        let centre = t.xyz_m + t.normal * (6.0 * r) + x * (shift + 3.0 * r * shift.signum());
        out.push((
            Print {
                centre: rot * centre + tr,
                normal: rot * t.normal,
                x_axis: rot * x,
                y_axis: rot * y,
                pattern: PrintPattern::Plate { reflectance: 0.25 },
                carrier: Carrier::Rect(2.5 * r, 6.0 * r),
            },
            PrintRole::Occluder,
        ));
    }
    out
}
