//! A parser for the YAML subset that OpenCV's `FileStorage` and ROS `camera_info` files use:
//! `%YAML:1.0` directives and `---`, block mappings and sequences by indentation, flow
//! sequences `[…]` and mappings `{…}` (over several lines), plain, single- and double-quoted
//! scalars, tags (`!!opencv-matrix`) and `#` comments. Anchors, aliases, block scalars (`|`,
//! `>`) and multi-line plain scalars are not supported and give a clear error.

use super::tree::{Node, Value};
use super::CameraFileError;

/// Maximum nesting depth (guards the stack against hostile input).
const MAX_DEPTH: usize = 64;

struct Parser<'a> {
    c: Vec<char>,
    i: usize,
    line: usize,
    col: usize,
    depth: usize,
    file: &'a str,
}

/// Parses a document into a tree (an empty document gives an empty mapping).
pub(crate) fn parse(text: &str, file: &str) -> Result<Node, CameraFileError> {
    let mut p = Parser {
        c: text.trim_start_matches('\u{feff}').chars().collect(),
        i: 0,
        line: 1,
        col: 1,
        depth: 0,
        file,
    };
    let node = match p.next_content_indent() {
        None => Node::new(Value::Map(Vec::new()), 1, 1),
        Some(n) => {
            p.advance(n);
            if p.at_dash() {
                p.block_seq(n)?
            } else {
                p.block_map(n)?
            }
        }
    };
    if p.next_content_indent().is_some() {
        return Err(p.err(
            "a key at the document's indentation",
            "text after the document",
        ));
    }
    Ok(node)
}

impl Parser<'_> {
    fn peek(&self) -> Option<char> {
        self.c.get(self.i).copied()
    }
    fn peek_at(&self, k: usize) -> Option<char> {
        self.c.get(self.i + k).copied()
    }
    fn bump(&mut self) -> Option<char> {
        let ch = self.peek()?;
        self.i += 1;
        if ch == '\n' {
            self.line += 1;
            self.col = 1;
        } else {
            self.col += 1;
        }
        Some(ch)
    }
    fn advance(&mut self, n: usize) {
        for _ in 0..n {
            self.bump();
        }
    }

    fn found(&self) -> String {
        match self.peek() {
            None => "end of file".into(),
            Some('\n') => "end of line".into(),
            Some(c) => {
                let rest: String = self.c[self.i..]
                    .iter()
                    .take_while(|c| **c != '\n')
                    .take(20)
                    .collect();
                if rest.is_empty() {
                    format!("`{c}`")
                } else {
                    format!("`{rest}`")
                }
            }
        }
    }

    fn err(&self, expected: &str, found: &str) -> CameraFileError {
        CameraFileError::Syntax {
            file: self.file.to_string(),
            line: self.line,
            column: self.col,
            expected: expected.to_string(),
            found: found.to_string(),
        }
    }

    fn err_here(&self, expected: &str) -> CameraFileError {
        self.err(expected, &self.found())
    }

    fn enter(&mut self) -> Result<(), CameraFileError> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return Err(self.err(
                &format!("at most {MAX_DEPTH} levels of nesting"),
                "deeper nesting",
            ));
        }
        Ok(())
    }

    /// At the start of a line: skips blank, comment, directive and document-marker lines and
    /// returns the indentation of the next content line, leaving the cursor at its start.
    fn next_content_indent(&mut self) -> Option<usize> {
        loop {
            self.peek()?;
            let mut k = 0;
            while self.peek_at(k) == Some(' ') {
                k += 1;
            }
            let first = self.peek_at(k);
            let line_rest = |p: &Self, from: usize| -> String {
                p.c[p.i + from..]
                    .iter()
                    .take_while(|c| **c != '\n')
                    .collect()
            };
            let skip = match first {
                None => return None,
                Some('\n') | Some('#') => true,
                Some('\r') if self.peek_at(k + 1) == Some('\n') => true,
                Some('%') if k == 0 => true,
                Some('-') | Some('.') if k == 0 => {
                    let rest = line_rest(self, 0);
                    let rest = rest.trim_end();
                    rest == "---" || rest == "..." || rest.starts_with("--- ")
                }
                _ => false,
            };
            if !skip {
                return Some(k);
            }
            while let Some(c) = self.bump() {
                if c == '\n' {
                    break;
                }
            }
        }
    }

    fn at_dash(&self) -> bool {
        self.peek() == Some('-') && matches!(self.peek_at(1), None | Some(' ' | '\n' | '\r'))
    }

    fn skip_inline_ws(&mut self) {
        while matches!(self.peek(), Some(' ' | '\t')) {
            self.bump();
        }
    }

    /// After a value on a line: optional spaces and comment, then the end of the line.
    fn end_of_line(&mut self) -> Result<(), CameraFileError> {
        self.skip_inline_ws();
        if self.peek() == Some('\r') {
            self.bump();
        }
        match self.peek() {
            None => Ok(()),
            Some('\n') => {
                self.bump();
                Ok(())
            }
            Some('#') => {
                while let Some(c) = self.bump() {
                    if c == '\n' {
                        break;
                    }
                }
                Ok(())
            }
            _ => Err(self.err_here("the end of the line")),
        }
    }

    /// A block mapping whose keys start at column `indent` (0-based); the cursor is at the
    /// first key.
    fn block_map(&mut self, indent: usize) -> Result<Node, CameraFileError> {
        self.enter()?;
        let (line, col) = (self.line, self.col);
        let mut entries: Vec<(String, Node)> = Vec::new();
        let mut first = true;
        loop {
            if !first {
                match self.next_content_indent() {
                    None => break,
                    Some(n) if n < indent => break,
                    Some(n) if n > indent => {
                        self.advance(n);
                        return Err(self.err_here(&format!(
                            "a key at column {} (same indentation as the keys above)",
                            indent + 1
                        )));
                    }
                    Some(n) => self.advance(n),
                }
                if self.at_dash() {
                    return Err(self.err_here("a key (`name: value`)"));
                }
            }
            first = false;
            let key = self.key()?;
            if entries.iter().any(|(k, _)| *k == key) {
                return Err(self.err("each key once", &format!("`{key}` again")));
            }
            let value = self.value_after_indicator(indent)?;
            entries.push((key, value));
        }
        self.depth -= 1;
        Ok(Node::new(Value::Map(entries), line, col))
    }

    fn key(&mut self) -> Result<String, CameraFileError> {
        let key = match self.peek() {
            Some('"') | Some('\'') => {
                let k = self.quoted()?;
                self.skip_inline_ws();
                k
            }
            _ => {
                let mut k = String::new();
                loop {
                    match self.peek() {
                        None | Some('\n') => {
                            return Err(self.err(
                                "`:` after the key",
                                &if k.is_empty() {
                                    "end of line".to_string()
                                } else {
                                    format!("`{}` and the end of the line", k.trim())
                                },
                            ))
                        }
                        Some(':')
                            if matches!(self.peek_at(1), None | Some(' ' | '\t' | '\n' | '\r')) =>
                        {
                            break
                        }
                        Some(c) if k.is_empty() && matches!(c, '[' | '{' | ']' | '}' | ',') => {
                            return Err(self.err_here("a key (`name: value`)"))
                        }
                        Some(c) => {
                            k.push(c);
                            self.bump();
                        }
                    }
                }
                k.trim_end().to_string()
            }
        };
        if self.peek() != Some(':') {
            return Err(self.err_here("`:` after the key"));
        }
        self.bump();
        if key.is_empty() {
            return Err(self.err("a key before `:`", "an empty key"));
        }
        Ok(key)
    }

    fn tag(&mut self) -> Option<String> {
        if self.peek() != Some('!') {
            return None;
        }
        let mut t = String::new();
        while let Some(c) = self.peek() {
            if c.is_whitespace() {
                break;
            }
            t.push(c);
            self.bump();
        }
        self.skip_inline_ws();
        Some(t)
    }

    /// The value after `key:` or `- `, for a parent at column `parent_indent`.
    fn value_after_indicator(&mut self, parent_indent: usize) -> Result<Node, CameraFileError> {
        self.skip_inline_ws();
        let tag = self.tag();
        let (line, col) = (self.line, self.col);
        let mut node = match self.peek() {
            None | Some('\n' | '#' | '\r') => {
                self.end_of_line()?;
                match self.next_content_indent() {
                    Some(n) if n > parent_indent => {
                        self.advance(n);
                        if self.at_dash() {
                            self.block_seq(n)?
                        } else {
                            self.block_map(n)?
                        }
                    }
                    Some(n)
                        if n == parent_indent && {
                            self.advance(n);
                            let dash = self.at_dash();
                            // Rewind to the line start: the caller re-reads the indentation.
                            self.i -= n;
                            self.col -= n;
                            dash
                        } =>
                    {
                        self.advance(n);
                        self.block_seq(n)?
                    }
                    _ => Node::new(Value::Null, line, col),
                }
            }
            Some('[' | '{') => {
                let n = self.flow()?;
                self.end_of_line()?;
                n
            }
            Some('|' | '>') => {
                return Err(self.err_here("a value (block scalars are not supported)"))
            }
            Some('&' | '*') => {
                return Err(self.err_here("a value (anchors and aliases are not supported)"))
            }
            Some('"' | '\'') => {
                let s = self.quoted()?;
                self.end_of_line()?;
                Node::new(
                    Value::Scalar {
                        text: s,
                        quoted: true,
                    },
                    line,
                    col,
                )
            }
            Some(_) => {
                let s = self.plain_to_eol();
                self.end_of_line()?;
                Node::new(
                    Value::Scalar {
                        text: s,
                        quoted: false,
                    },
                    line,
                    col,
                )
            }
        };
        if tag.is_some() {
            node.tag = tag;
        }
        Ok(node)
    }

    fn plain_to_eol(&mut self) -> String {
        let mut s = String::new();
        while let Some(c) = self.peek() {
            if c == '\n' || (c == '#' && s.ends_with([' ', '\t'])) {
                break;
            }
            s.push(c);
            self.bump();
        }
        s.trim_end().to_string()
    }

    /// A block sequence whose dashes are at column `indent`; the cursor is at the first dash.
    fn block_seq(&mut self, indent: usize) -> Result<Node, CameraFileError> {
        self.enter()?;
        let (line, col) = (self.line, self.col);
        let mut items = Vec::new();
        let mut first = true;
        loop {
            if !first {
                match self.next_content_indent() {
                    None => break,
                    Some(n) if n < indent => break,
                    Some(n) if n > indent => {
                        self.advance(n);
                        return Err(self.err_here(&format!("`- ` at column {}", indent + 1)));
                    }
                    Some(n) => {
                        self.advance(n);
                        if !self.at_dash() {
                            // A key at the parent mapping's indentation ends the sequence.
                            self.i -= n;
                            self.col -= n;
                            break;
                        }
                    }
                }
            }
            first = false;
            self.bump(); // '-'
            self.skip_inline_ws();
            let item_col = self.col - 1;
            if self.item_is_mapping() {
                items.push(self.block_map(item_col)?);
            } else {
                items.push(self.value_after_indicator(indent)?);
            }
        }
        self.depth -= 1;
        Ok(Node::new(Value::Seq(items), line, col))
    }

    /// Whether the rest of the line is `key: …` (a mapping starting on the dash line).
    fn item_is_mapping(&self) -> bool {
        let rest: Vec<char> = self.c[self.i..]
            .iter()
            .take_while(|c| **c != '\n')
            .copied()
            .collect();
        if matches!(
            rest.first(),
            None | Some('[' | '{' | '"' | '\'' | '!' | '#')
        ) {
            return false;
        }
        for (k, c) in rest.iter().enumerate() {
            if *c == '#' && k > 0 && rest[k - 1] == ' ' {
                return false;
            }
            if *c == ':' && matches!(rest.get(k + 1), None | Some(' ' | '\t' | '\r')) {
                return true;
            }
        }
        false
    }

    fn quoted(&mut self) -> Result<String, CameraFileError> {
        let q = self.bump().unwrap_or('"');
        let (line, col) = (self.line, self.col - 1);
        let mut s = String::new();
        loop {
            match self.bump() {
                None => {
                    return Err(CameraFileError::Syntax {
                        file: self.file.to_string(),
                        line,
                        column: col,
                        expected: format!("a closing {q} for the string opened here"),
                        found: "end of file".into(),
                    })
                }
                Some(c) if c == q => {
                    if q == '\'' && self.peek() == Some('\'') {
                        self.bump();
                        s.push('\'');
                    } else {
                        return Ok(s);
                    }
                }
                Some('\\') if q == '"' => match self.bump() {
                    Some('n') => s.push('\n'),
                    Some('t') => s.push('\t'),
                    Some(c) => s.push(c),
                    None => return Err(self.err("an escaped character", "end of file")),
                },
                Some(c) => s.push(c),
            }
        }
    }

    fn skip_flow_ws(&mut self) {
        loop {
            match self.peek() {
                Some(' ' | '\t' | '\n' | '\r') => {
                    self.bump();
                }
                Some('#') => {
                    while let Some(c) = self.bump() {
                        if c == '\n' {
                            break;
                        }
                    }
                }
                _ => return,
            }
        }
    }

    /// A flow collection `[…]` or `{…}` (may span lines).
    fn flow(&mut self) -> Result<Node, CameraFileError> {
        self.enter()?;
        let (line, col) = (self.line, self.col);
        let open = self.bump().unwrap_or('[');
        let close = if open == '[' { ']' } else { '}' };
        let mut items = Vec::new();
        let mut entries = Vec::new();
        loop {
            self.skip_flow_ws();
            if self.peek() == Some(close) {
                self.bump();
                break;
            }
            if open == '{' {
                let key = match self.peek() {
                    Some('"' | '\'') => self.quoted()?,
                    _ => {
                        let k = self.flow_plain(true);
                        if k.is_empty() {
                            return Err(self.err_here("a key or `}`"));
                        }
                        k
                    }
                };
                self.skip_flow_ws();
                if self.peek() != Some(':') {
                    return Err(self.err_here("`:` after the key"));
                }
                self.bump();
                self.skip_flow_ws();
                let v = self.flow_value()?;
                entries.push((key, v));
            } else {
                items.push(self.flow_value()?);
            }
            self.skip_flow_ws();
            match self.peek() {
                Some(',') => {
                    self.bump();
                }
                Some(c) if c == close => {
                    self.bump();
                    break;
                }
                _ => return Err(self.err_here(&format!("`,` or `{close}`"))),
            }
        }
        self.depth -= 1;
        let value = if open == '[' {
            Value::Seq(items)
        } else {
            Value::Map(entries)
        };
        Ok(Node::new(value, line, col))
    }

    fn flow_value(&mut self) -> Result<Node, CameraFileError> {
        let tag = self.tag();
        let (line, col) = (self.line, self.col);
        let mut node = match self.peek() {
            Some('[' | '{') => self.flow()?,
            Some('"' | '\'') => Node::new(
                Value::Scalar {
                    text: self.quoted()?,
                    quoted: true,
                },
                line,
                col,
            ),
            _ => {
                let s = self.flow_plain(false);
                if s.is_empty() {
                    return Err(self.err_here("a value"));
                }
                Node::new(
                    Value::Scalar {
                        text: s,
                        quoted: false,
                    },
                    line,
                    col,
                )
            }
        };
        if tag.is_some() {
            node.tag = tag;
        }
        Ok(node)
    }

    fn flow_plain(&mut self, key: bool) -> String {
        let mut s = String::new();
        while let Some(c) = self.peek() {
            if matches!(c, ',' | ']' | '}' | '[' | '{' | '\n' | '\r')
                || (c == '#' && s.ends_with(' '))
                || (key && c == ':')
            {
                break;
            }
            s.push(c);
            self.bump();
        }
        s.trim().to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &str) -> Node {
        match parse(s, "t") {
            Ok(n) => n,
            Err(e) => panic!("{e}"),
        }
    }

    #[test]
    fn opencv_matrix_and_ros_forms() {
        let n = p("%YAML:1.0\n---\nimage_width: 640\nK: !!opencv-matrix\n   rows: 1\n   cols: 2\n   dt: d\n   data: [ 1., 2.e+00,\n      ]\nD:\n  rows: 1\n  data: [1, 2]\nname: \"a b\" # c\nl:\n- 1\n- {a: 2}\n- x: 3\n  y: 4\n");
        let (_, k) = n.get(&["k"]).unwrap();
        assert_eq!(k.tag.as_deref(), Some("!!opencv-matrix"));
        let (_, data) = k.get(&["data"]).unwrap();
        assert_eq!(data.as_f64_list("t", "data").unwrap(), vec![1.0, 2.0]);
        let (_, l) = n.get(&["l"]).unwrap();
        let Value::Seq(items) = &l.value else {
            panic!()
        };
        assert_eq!(items.len(), 3);
        assert_eq!(
            items[2].get(&["y"]).unwrap().1.as_f64("t", "y").unwrap(),
            4.0
        );
        assert_eq!(n.get(&["name"]).unwrap().1.as_str("t", "n").unwrap(), "a b");
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse("a: 1\nb: [1, 2\n", "f.yml").unwrap_err().to_string();
        assert!(e.starts_with("f.yml:3:1:"), "{e}");
        let e = parse("a: 1\n  b: 2\n", "f.yml").unwrap_err().to_string();
        assert!(e.starts_with("f.yml:2:3:"), "{e}");
    }
}
