//! Target-number lists as written on the command line: `1-60`, `1,5,9-12`.

use super::TargetError;

/// Largest number of ids one list may expand to (guards against `1-4000000000`).
pub const MAX_IDS: usize = 1_000_000;

/// Parses a comma-separated list of target numbers and inclusive ranges (`1-60`,
/// `1,5,9-12`, spaces allowed) into the numbers in the order written. Duplicates are an
/// error (a sheet would print the same target twice); whether the numbers exist in a family
/// is checked by the caller (e.g. [`super::Family::code_of`]).
///
/// # Errors
/// [`TargetError::InvalidIdList`] naming the offending item: empty items, non-numbers, 0,
/// descending ranges, duplicates, or more than [`MAX_IDS`] ids.
pub fn parse_id_list(text: &str) -> Result<Vec<u32>, TargetError> {
    let err = |reason: String| TargetError::InvalidIdList {
        text: text.to_string(),
        reason,
    };
    let number = |s: &str| -> Result<u32, TargetError> {
        let s = s.trim();
        match s.parse::<u32>() {
            Ok(0) => Err(err("target numbers start at 1".to_string())),
            Ok(v) => Ok(v),
            Err(_) => Err(err(format!("`{s}` is not a target number"))),
        }
    };
    let mut out = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for item in text.split(',') {
        let item = item.trim();
        if item.is_empty() {
            return Err(err("empty item".to_string()));
        }
        let (lo, hi) = match item.split_once('-') {
            Some((a, b)) => (number(a)?, number(b)?),
            None => {
                let v = number(item)?;
                (v, v)
            }
        };
        if hi < lo {
            return Err(err(format!("range `{item}` runs backwards")));
        }
        if out.len() + (hi - lo) as usize >= MAX_IDS {
            return Err(err(format!("more than {MAX_IDS} ids")));
        }
        for id in lo..=hi {
            if !seen.insert(id) {
                return Err(err(format!("target {id} is listed twice")));
            }
            out.push(id);
        }
    }
    Ok(out)
}
