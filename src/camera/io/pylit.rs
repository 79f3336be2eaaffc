//! A tolerant parser of Python literals as mrcal writes them (`ast.literal_eval` input):
//! dicts, lists, tuples, strings (single, double or triple quotes, `b`/`r`/`u` prefixes,
//! adjacent strings joined), numbers (ints, floats, exponents, signs, `_` separators),
//! `True`/`False`/`None`, `#` comments and trailing commas. Large values such as mrcal's
//! base-85 `optimization_inputs` byte string are scanned once and kept as text.

use super::tree::{Node, Value};
use super::CameraFileError;

const MAX_DEPTH: usize = 64;

struct Parser<'a> {
    c: &'a [u8],
    i: usize,
    line: usize,
    col: usize,
    depth: usize,
    file: &'a str,
}

/// Parses one literal (the whole text must be that literal, plus comments).
pub(crate) fn parse(text: &str, file: &str) -> Result<Node, CameraFileError> {
    let mut p = Parser {
        c: text.as_bytes(),
        i: 0,
        line: 1,
        col: 1,
        depth: 0,
        file,
    };
    if text.starts_with('\u{feff}') {
        p.i = 3;
    }
    p.ws();
    let v = p.value()?;
    p.ws();
    if p.i < p.c.len() {
        return Err(p.err_here("the end of the file after the closing `}`"));
    }
    Ok(v)
}

impl Parser<'_> {
    fn peek(&self) -> Option<u8> {
        self.c.get(self.i).copied()
    }
    fn bump(&mut self) -> Option<u8> {
        let b = self.peek()?;
        self.i += 1;
        if b == b'\n' {
            self.line += 1;
            self.col = 1;
        } else if b & 0xC0 != 0x80 {
            // Count characters, not UTF-8 continuation bytes.
            self.col += 1;
        }
        Some(b)
    }
    fn col(&self) -> usize {
        self.col
    }
    fn found(&self) -> String {
        match self.peek() {
            None => "end of file".into(),
            Some(b'\n') => "end of line".into(),
            Some(_) => {
                let end = (self.i + 20).min(self.c.len());
                let s = String::from_utf8_lossy(&self.c[self.i..end]);
                let s: String = s.chars().take_while(|c| *c != '\n').collect();
                format!("`{s}`")
            }
        }
    }
    fn err(&self, expected: &str, found: &str) -> CameraFileError {
        CameraFileError::Syntax {
            file: self.file.to_string(),
            line: self.line,
            column: self.col(),
            expected: expected.to_string(),
            found: found.to_string(),
        }
    }
    fn err_here(&self, expected: &str) -> CameraFileError {
        self.err(expected, &self.found())
    }

    /// Whitespace (including newlines and `\` continuations) and comments.
    fn ws(&mut self) {
        while let Some(b) = self.peek() {
            match b {
                b' ' | b'\t' | b'\n' | b'\r' | b'\x0c' | b'\\' => {
                    self.bump();
                }
                b'#' => {
                    while let Some(b) = self.bump() {
                        if b == b'\n' {
                            break;
                        }
                    }
                }
                _ => return,
            }
        }
    }

    fn value(&mut self) -> Result<Node, CameraFileError> {
        let (line, col) = (self.line, self.col());
        match self.peek() {
            Some(b'{') => self.collection(b'{', b'}', line, col),
            Some(b'[') => self.collection(b'[', b']', line, col),
            Some(b'(') => self.collection(b'(', b')', line, col),
            Some(b'"' | b'\'') => self.strings(line, col),
            Some(b'b' | b'B' | b'r' | b'R' | b'u' | b'U') if self.string_prefix_len().is_some() => {
                self.strings(line, col)
            }
            Some(b) if b.is_ascii_digit() || matches!(b, b'-' | b'+' | b'.') => {
                self.number(line, col)
            }
            Some(b) if b.is_ascii_alphabetic() || b == b'_' => {
                let start = self.i;
                while self
                    .peek()
                    .is_some_and(|b| b.is_ascii_alphanumeric() || b == b'_')
                {
                    self.bump();
                }
                let word = String::from_utf8_lossy(&self.c[start..self.i]).to_string();
                match word.as_str() {
                    "True" | "False" | "None" => Ok(Node::new(
                        if word == "None" {
                            Value::Null
                        } else {
                            Value::Scalar {
                                text: word,
                                quoted: true,
                            }
                        },
                        line,
                        col,
                    )),
                    _ => Err(CameraFileError::Syntax {
                        file: self.file.to_string(),
                        line,
                        column: col,
                        expected:
                            "a Python literal (number, string, list, dict, True, False, None)"
                                .into(),
                        found: format!("the name `{word}`"),
                    }),
                }
            }
            _ => Err(self.err_here("a Python literal (number, string, list or dict)")),
        }
    }

    fn collection(
        &mut self,
        open: u8,
        close: u8,
        line: usize,
        col: usize,
    ) -> Result<Node, CameraFileError> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return Err(self.err(
                &format!("at most {MAX_DEPTH} levels of nesting"),
                "deeper nesting",
            ));
        }
        self.bump();
        let mut items = Vec::new();
        let mut entries = Vec::new();
        let close_c = close as char;
        loop {
            self.ws();
            if self.peek() == Some(close) {
                self.bump();
                break;
            }
            if open == b'{' {
                let key = self.value()?;
                let key = match key.value {
                    Value::Scalar { text, quoted: true } => text,
                    Value::Scalar { text, .. } => text,
                    _ => {
                        return Err(CameraFileError::Syntax {
                            file: self.file.to_string(),
                            line: key.line,
                            column: key.col,
                            expected: "a string or number as dict key".into(),
                            found: key.describe(),
                        })
                    }
                };
                self.ws();
                if self.peek() != Some(b':') {
                    return Err(self.err_here("`:` after the dict key"));
                }
                self.bump();
                self.ws();
                let v = self.value()?;
                entries.push((key, v));
            } else {
                items.push(self.value()?);
            }
            self.ws();
            match self.peek() {
                Some(b',') => {
                    self.bump();
                }
                Some(b) if b == close => {
                    self.bump();
                    break;
                }
                _ => return Err(self.err_here(&format!("`,` or `{close_c}`"))),
            }
        }
        self.depth -= 1;
        let value = if open == b'{' {
            Value::Map(entries)
        } else {
            Value::Seq(items)
        };
        Ok(Node::new(value, line, col))
    }

    /// Length of a string prefix (`b`, `rb`, …) if a quote follows it.
    fn string_prefix_len(&self) -> Option<usize> {
        let mut k = 0;
        while k < 2
            && self
                .c
                .get(self.i + k)
                .is_some_and(|b| b"bBrRuU".contains(b))
        {
            k += 1;
        }
        matches!(self.c.get(self.i + k), Some(b'"' | b'\'')).then_some(k)
    }

    /// One or more adjacent string literals, joined.
    fn strings(&mut self, line: usize, col: usize) -> Result<Node, CameraFileError> {
        let mut out: Vec<u8> = Vec::new();
        while let Some(k) = self.string_prefix_len() {
            let raw = self.c[self.i..self.i + k]
                .iter()
                .any(|b| *b == b'r' || *b == b'R');
            for _ in 0..k {
                self.bump();
            }
            self.string_body(raw, &mut out)?;
            // Adjacent literals on the same logical line are concatenated.
            let save = (self.i, self.line, self.col);
            self.ws();
            if self.string_prefix_len().is_none() {
                (self.i, self.line, self.col) = save;
                break;
            }
        }
        Ok(Node::new(
            Value::Scalar {
                text: String::from_utf8_lossy(&out).into_owned(),
                quoted: true,
            },
            line,
            col,
        ))
    }

    fn string_body(&mut self, raw: bool, out: &mut Vec<u8>) -> Result<(), CameraFileError> {
        let (line, col) = (self.line, self.col());
        let q = self.bump().unwrap_or(b'\'');
        let triple = self.peek() == Some(q) && self.c.get(self.i + 1) == Some(&q);
        if triple {
            self.bump();
            self.bump();
        }
        let unterminated = |p: &Self| CameraFileError::Syntax {
            file: p.file.to_string(),
            line,
            column: col,
            expected: format!("a closing {} for the string opened here", q as char),
            found: "end of file".into(),
        };
        loop {
            let Some(b) = self.bump() else {
                return Err(unterminated(self));
            };
            if b == q {
                if !triple {
                    return Ok(());
                }
                if self.peek() == Some(q) && self.c.get(self.i + 1) == Some(&q) {
                    self.bump();
                    self.bump();
                    return Ok(());
                }
                out.push(b);
            } else if b == b'\n' && !triple {
                return Err(CameraFileError::Syntax {
                    file: self.file.to_string(),
                    line,
                    column: col,
                    expected: format!("a closing {} on the same line", q as char),
                    found: "end of line".into(),
                });
            } else if b == b'\\' && !raw {
                match self.bump() {
                    None => return Err(unterminated(self)),
                    Some(b'n') => out.push(b'\n'),
                    Some(b't') => out.push(b'\t'),
                    Some(b'\n') => {}
                    Some(e) => out.push(e),
                }
            } else {
                out.push(b);
            }
        }
    }

    fn number(&mut self, line: usize, col: usize) -> Result<Node, CameraFileError> {
        let start = self.i;
        while self
            .peek()
            .is_some_and(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'+' | b'-'))
        {
            // A sign only at the start or after an exponent letter.
            if matches!(self.peek(), Some(b'+' | b'-'))
                && self.i > start
                && !matches!(self.c[self.i - 1], b'e' | b'E')
            {
                break;
            }
            self.bump();
        }
        let text: String = String::from_utf8_lossy(&self.c[start..self.i])
            .chars()
            .filter(|c| *c != '_')
            .collect();
        let t = text.strip_prefix('+').unwrap_or(&text);
        let ok = t.strip_prefix('-').unwrap_or(t);
        let valid = !ok.is_empty()
            && ok.chars().any(|c| c.is_ascii_digit())
            && ok
                .chars()
                .all(|c| c.is_ascii_digit() || matches!(c, '.' | 'e' | 'E' | '+' | '-'))
            && t.parse::<f64>().is_ok();
        if !valid {
            return Err(CameraFileError::Syntax {
                file: self.file.to_string(),
                line,
                column: col,
                expected: "a number".into(),
                found: format!("`{text}`"),
            });
        }
        Ok(Node::new(
            Value::Scalar {
                text: t.to_string(),
                quoted: false,
            },
            line,
            col,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn literals() {
        let n = parse(
            "# c\n{ 'a': [1, -2.5e-3, +3.,], \"b\": b'x\\'y' 'z', 'c': (1,), 'd': None, }\n",
            "t",
        )
        .unwrap();
        assert_eq!(
            n.get(&["a"]).unwrap().1.as_f64_list("t", "a").unwrap(),
            vec![1.0, -2.5e-3, 3.0]
        );
        assert_eq!(n.get(&["b"]).unwrap().1.as_str("t", "b").unwrap(), "x'yz");
    }

    #[test]
    fn errors() {
        let e = parse("{\n 'a': [1, 2\n}", "m").unwrap_err().to_string();
        assert!(e.starts_with("m:3:1:"), "{e}");
        let e = parse("{'a': 'x\n}", "m").unwrap_err().to_string();
        assert!(e.starts_with("m:1:7:"), "{e}");
    }
}
