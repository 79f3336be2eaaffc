//! Residual statistics per axis: the columns of the seed's Tables 1-6 and more.
//!
//! For each axis (dX, dY, dZ): Mean, Minimum, Maximum, the **sample** standard deviation
//! (divisor n − 1, about the mean) and the RMS, sqrt(Σ d²/n) (about zero, so RMS² =
//! mean² + (n−1)/n · s²). The seed's Table 1 gives Mean, Max, Std Dev, RMS; Tables 2-4 give
//! Minimum, Maximum, Mean (Average), RMS; all are here.

use super::data::{CheckpointResidual, PointRole};
use serde::{Deserialize, Serialize};

/// Statistics of one residual component.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AxisStats {
    /// Arithmetic mean, metres.
    pub mean: f64,
    /// Smallest value, metres.
    pub min: f64,
    /// Largest value, metres.
    pub max: f64,
    /// Sample standard deviation about the mean (divisor n − 1), metres; `None` when n < 2.
    pub std_dev: Option<f64>,
    /// Root mean square about zero, sqrt(Σ d²/n), metres.
    pub rms: f64,
}

impl AxisStats {
    /// Statistics of `values`, or `None` when it is empty. One pass (Welford's update for the
    /// mean and the sum of squared deviations, which does not lose precision when the mean is
    /// large against the spread).
    #[must_use]
    pub fn from_values(values: &[f64]) -> Option<Self> {
        let first = *values.first()?;
        let (mut mean, mut m2, mut sum_sq) = (0.0_f64, 0.0_f64, 0.0_f64);
        let (mut min, mut max) = (first, first);
        for (k, &v) in values.iter().enumerate() {
            let delta = v - mean;
            mean += delta / (k + 1) as f64;
            m2 += delta * (v - mean);
            sum_sq += v * v;
            min = min.min(v);
            max = max.max(v);
        }
        let n = values.len() as f64;
        Some(Self {
            mean,
            min,
            max,
            std_dev: (values.len() >= 2).then(|| (m2 / (n - 1.0)).max(0.0).sqrt()),
            rms: (sum_sq / n).sqrt(),
        })
    }
}

/// Statistics of a set of 3-D residuals.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ResidualStats {
    /// Number of points.
    pub n: usize,
    /// dX (easting), dY (northing), dZ (height).
    pub axes: [AxisStats; 3],
}

impl ResidualStats {
    /// Statistics of `points`, or `None` when there are none.
    #[must_use]
    pub fn from_residuals<'a>(
        points: impl IntoIterator<Item = &'a CheckpointResidual>,
    ) -> Option<Self> {
        let (mut x, mut y, mut z) = (Vec::new(), Vec::new(), Vec::new());
        for p in points {
            x.push(p.dx_m);
            y.push(p.dy_m);
            z.push(p.dz_m);
        }
        Some(Self {
            n: x.len(),
            axes: [
                AxisStats::from_values(&x)?,
                AxisStats::from_values(&y)?,
                AxisStats::from_values(&z)?,
            ],
        })
    }
}

/// One statistics table: a title and the statistics it shows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StatsTable {
    /// A short file-name-safe key, e.g. `check_overall`, `check_model_6-7`.
    pub key: String,
    /// The caption, e.g. `"Statistics for Model # 6-7"`.
    pub title: String,
    /// Which points: control or checkpoints.
    pub role: PointRole,
    /// The group (stereo model), `None` for all points of the role.
    pub model: Option<String>,
    /// The statistics.
    pub stats: ResidualStats,
}

/// The statistics tables of a residual set: for checkpoints, then control points, one table
/// over all points of the role and, when any point names a `model`, one per model in order of
/// first appearance (points without a model form the group "(none)").
#[must_use]
pub fn checkpoint_tables(points: &[CheckpointResidual]) -> Vec<StatsTable> {
    let mut tables = Vec::new();
    for (role, noun, key) in [
        (PointRole::Check, "Check Point Residuals", "check"),
        (PointRole::Control, "Control Point Residuals", "control"),
    ] {
        let of_role: Vec<&CheckpointResidual> = points.iter().filter(|p| p.role == role).collect();
        let Some(all) = ResidualStats::from_residuals(of_role.iter().copied()) else {
            continue;
        };
        tables.push(StatsTable {
            key: format!("{key}_overall"),
            title: format!("Statistics of {noun}, all points"),
            role,
            model: None,
            stats: all,
        });
        if of_role.iter().all(|p| p.model.is_none()) {
            continue;
        }
        let mut models: Vec<Option<&str>> = Vec::new();
        for p in &of_role {
            let m = p.model.as_deref();
            if !models.contains(&m) {
                models.push(m);
            }
        }
        for m in models {
            let group = of_role.iter().copied().filter(|p| p.model.as_deref() == m);
            if let Some(stats) = ResidualStats::from_residuals(group) {
                let name = m.unwrap_or("(none)");
                let mut table_key = format!("{key}_model_{}", file_safe(name));
                // Distinct names can map to one file-safe key ("a b", "a_b"): number them.
                if tables.iter().any(|t| t.key == table_key) {
                    table_key = format!("{table_key}_{}", tables.len());
                }
                tables.push(StatsTable {
                    key: table_key,
                    title: format!("Statistics of {noun} for Model # {name}"),
                    role,
                    model: m.map(str::to_string),
                    stats,
                });
            }
        }
    }
    tables
}

/// `name` with every character other than ASCII letters, digits, `-` and `_` replaced by `_`.
#[must_use]
pub fn file_safe(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}
