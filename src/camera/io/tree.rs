//! A small document tree shared by the YAML, OpenCV XML and mrcal readers: scalars (kept as
//! text), sequences and mappings, each with the 1-based line and column where it starts.

use super::CameraFileError;

/// A value.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Value {
    /// Missing value (`key:` with nothing after it).
    Null,
    /// A scalar as written (quotes removed); `quoted` tells a quoted string from a number.
    Scalar { text: String, quoted: bool },
    /// A sequence.
    Seq(Vec<Node>),
    /// A mapping, in file order.
    Map(Vec<(String, Node)>),
}

/// A value with its position and tag (`!!opencv-matrix`, XML `type_id`).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Node {
    pub value: Value,
    pub line: usize,
    pub col: usize,
    pub tag: Option<String>,
}

/// Normalises a key for lookup: lower case, without `_` and `-` (`Camera_Matrix`,
/// `camera_matrix` and `cameraMatrix` are the same key).
pub(crate) fn norm_key(k: &str) -> String {
    k.chars()
        .filter(|c| *c != '_' && *c != '-')
        .flat_map(char::to_lowercase)
        .collect()
}

impl Node {
    pub fn new(value: Value, line: usize, col: usize) -> Node {
        Node {
            value,
            line,
            col,
            tag: None,
        }
    }

    /// The first entry of a mapping whose normalised key is one of `keys`.
    pub fn get(&self, keys: &[&str]) -> Option<(&str, &Node)> {
        let Value::Map(entries) = &self.value else {
            return None;
        };
        for want in keys {
            let want = norm_key(want);
            if let Some((k, n)) = entries.iter().find(|(k, _)| norm_key(k) == want) {
                return Some((k.as_str(), n));
            }
        }
        None
    }

    /// A short description of the value for error messages.
    pub fn describe(&self) -> String {
        match &self.value {
            Value::Null => "nothing".into(),
            Value::Scalar { text, .. } => {
                let t: String = text.chars().take(40).collect();
                if text.chars().count() > 40 {
                    format!("`{t}…`")
                } else {
                    format!("`{t}`")
                }
            }
            Value::Seq(items) => format!("a list of {} items", items.len()),
            Value::Map(e) => format!("a mapping of {} keys", e.len()),
        }
    }

    fn bad(&self, file: &str, key: &str, expected: &str) -> CameraFileError {
        CameraFileError::BadValue {
            file: file.to_string(),
            line: Some(self.line),
            key: key.to_string(),
            expected: expected.to_string(),
            found: self.describe(),
        }
    }

    /// The scalar text.
    pub fn as_str(&self, file: &str, key: &str) -> Result<&str, CameraFileError> {
        match &self.value {
            Value::Scalar { text, .. } => Ok(text.trim()),
            _ => Err(self.bad(file, key, "a single value")),
        }
    }

    /// A number (YAML `.inf`/`.nan` included, so that the range check can name them).
    pub fn as_f64(&self, file: &str, key: &str) -> Result<f64, CameraFileError> {
        match &self.value {
            Value::Scalar {
                text,
                quoted: false,
            } => parse_f64(text.trim()).ok_or_else(|| self.bad(file, key, "a number")),
            _ => Err(self.bad(file, key, "a number")),
        }
    }

    /// A non-negative integer that fits in `u32` (`640` or `640.`).
    pub fn as_u32(&self, file: &str, key: &str) -> Result<u32, CameraFileError> {
        let expected = "a non-negative integer";
        let v = self
            .as_f64(file, key)
            .map_err(|_| self.bad(file, key, expected))?;
        if v.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&v) {
            // Checked: integral and in range.
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            Ok(v as u32)
        } else {
            Err(self.bad(file, key, expected))
        }
    }

    /// A sequence of numbers.
    pub fn as_f64_list(&self, file: &str, key: &str) -> Result<Vec<f64>, CameraFileError> {
        match &self.value {
            Value::Seq(items) => items.iter().map(|n| n.as_f64(file, key)).collect(),
            _ => Err(self.bad(file, key, "a list of numbers")),
        }
    }
}

/// Parses a number as YAML 1.0 / OpenCV / Python write it: `1`, `-2.5`, `3.`, `1e-3`,
/// `6.5e+002`, `.Inf`, `-.inf`, `.NaN`.
pub(crate) fn parse_f64(t: &str) -> Option<f64> {
    let lower = t.to_ascii_lowercase();
    match lower.as_str() {
        ".inf" | "+.inf" | "inf" => return Some(f64::INFINITY),
        "-.inf" | "-inf" => return Some(f64::NEG_INFINITY),
        ".nan" | "nan" => return Some(f64::NAN),
        _ => {}
    }
    // Rust's parser accepts "inf", "nan", "infinity" itself: only digits, signs, '.', 'e'.
    if t.is_empty()
        || !t
            .chars()
            .all(|c| c.is_ascii_digit() || matches!(c, '+' | '-' | '.' | 'e' | 'E'))
        || !t.chars().any(|c| c.is_ascii_digit())
    {
        return None;
    }
    t.parse::<f64>().ok()
}
