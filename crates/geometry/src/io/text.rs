//! The line and token reader shared by the text formats (OBJ, OFF, Medit, Gmsh, TetGen,
//! Matrix Market, DMAT).
//!
//! - [`decode`] turns the input bytes into `&str`, reporting invalid UTF-8 with its line.
//! - [`Lines`] hands out the lines that have content (blank lines and comments skipped),
//!   each as a [`Line`] whose [`Token`]s know their line number.
//! - [`Tokens`] hands out whitespace-separated tokens across lines, for the free-format
//!   files (Medit, Gmsh) where a record may be split over lines.
//! - [`Token`] parses numbers with messages that say what was expected and what was found.
//!   Floating-point values go through `str::parse::<f64>` (never through f32) and must be
//!   finite.
//!
//! Preallocation from a count in a file header is capped by [`capacity`], so a corrupt
//! count such as `999999999999` cannot make the reader allocate gigabytes before it finds
//! that the file is short.

use std::fmt::Display;
use std::str::SplitWhitespace;

use crate::error::{Error, Result};

/// Longest excerpt of a token quoted in an error message.
const SHOWN_CHARS: usize = 40;

/// Quotes `text` for an error message, shortened to [`SHOWN_CHARS`] characters.
pub(crate) fn show(text: &str) -> String {
    let mut out: String = text.chars().take(SHOWN_CHARS).collect();
    if text.chars().nth(SHOWN_CHARS).is_some() {
        out.push_str("...");
    }
    format!("'{out}'")
}

/// The input as UTF-8 text, without a leading byte-order mark. Invalid UTF-8 is a
/// [`Error::Parse`] naming the line and byte offset of the first bad byte.
pub(crate) fn decode<'a>(format: &'static str, bytes: &'a [u8]) -> Result<&'a str> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    std::str::from_utf8(bytes).map_err(|e| {
        let valid = e.valid_up_to();
        let line = bytes
            .get(..valid)
            .map_or(0, |b| b.iter().filter(|&&c| c == b'\n').count())
            + 1;
        Error::parse(
            format,
            line,
            format!("the file is not UTF-8 text (invalid byte at offset {valid})"),
        )
    })
}

/// How many elements to preallocate for `count` items announced by a header when the
/// input has `input_len` bytes: every record these readers preallocate for (a vertex, an
/// element, a matrix entry) holds at least three numbers and their separators, six bytes,
/// so more than `input_len / 6` cannot be present.
pub(crate) fn capacity(count: usize, input_len: usize) -> usize {
    count.min(input_len / 6 + 1)
}

/// Formats an f64 so that `str::parse::<f64>` gives back exactly the same value: plain
/// decimal notation for ordinary magnitudes, exponent notation for very large or very
/// small ones (where plain notation would print hundreds of zeros). Both forms are
/// Rust's shortest round-trip representations.
pub(crate) fn fmt_f64(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 || (1e-5..1e16).contains(&a) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// One whitespace-separated token and the line it is on.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Token<'a> {
    /// The file format, for error messages.
    pub format: &'static str,
    /// 1-based line number.
    pub line: usize,
    /// The token's text.
    pub text: &'a str,
}

impl<'a> Token<'a> {
    /// An [`Error::Parse`] at this token's line.
    pub fn error(&self, message: impl Into<String>) -> Error {
        Error::parse(self.format, self.line, message)
    }

    /// The token as a finite f64; `what` names the value (e.g. "x of vertex 3").
    pub fn finite_f64(&self, what: impl Display) -> Result<f64> {
        match self.text.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(self.error(format!(
                "{what} is {}, but values must be finite",
                show(self.text)
            ))),
            Err(_) => Err(self.error(format!(
                "expected a number for {what}, found {}",
                show(self.text)
            ))),
        }
    }

    /// The token as a non-negative integer.
    pub fn u64(&self, what: impl Display) -> Result<u64> {
        self.text.parse::<u64>().map_err(|_| {
            self.error(format!(
                "expected a non-negative integer for {what}, found {}",
                show(self.text)
            ))
        })
    }

    /// The token as a non-negative integer that fits `usize`.
    pub fn usize(&self, what: impl Display) -> Result<usize> {
        self.text.parse::<usize>().map_err(|_| {
            self.error(format!(
                "expected a non-negative integer for {what}, found {}",
                show(self.text)
            ))
        })
    }

    /// The token as a signed integer.
    pub fn i64(&self, what: impl Display) -> Result<i64> {
        self.text.parse::<i64>().map_err(|_| {
            self.error(format!(
                "expected an integer for {what}, found {}",
                show(self.text)
            ))
        })
    }

    /// The token as a vertex index with the file's `base` (0 or 1) subtracted, checked to be
    /// below `vertex_count`. `what` names the reference (e.g. "face 5").
    pub fn index(&self, base: u64, vertex_count: usize, what: impl Display) -> Result<u32> {
        let raw = self.text.parse::<i64>().map_err(|_| {
            self.error(format!(
                "expected a vertex index for {what}, found {}",
                show(self.text)
            ))
        })?;
        let first = base as i64;
        if raw < first {
            return Err(self.error(format!(
                "{what} refers to vertex {raw}, but indices start at {first}"
            )));
        }
        let index = (raw - first) as u64;
        match u32::try_from(index) {
            Ok(i) if (i as usize) < vertex_count => Ok(i),
            _ => Err(self.error(format!(
                "{what} refers to vertex {raw} but there are {vertex_count} vertices"
            ))),
        }
    }
}

/// Fails with a line-numbered error if an element uses the same vertex twice.
pub(crate) fn check_distinct(line: &Token<'_>, indices: &[u32], what: impl Display) -> Result<()> {
    for (k, i) in indices.iter().enumerate() {
        if indices[..k].contains(i) {
            return Err(line.error(format!("{what} uses vertex {i} twice")));
        }
    }
    Ok(())
}

/// One line with content, split into tokens.
#[derive(Debug)]
pub(crate) struct Line<'a> {
    format: &'static str,
    /// 1-based line number.
    pub number: usize,
    tokens: SplitWhitespace<'a>,
}

impl<'a> Line<'a> {
    /// The next token of the line, if any.
    pub fn token(&mut self) -> Option<Token<'a>> {
        let text = self.tokens.next()?;
        Some(Token {
            format: self.format,
            line: self.number,
            text,
        })
    }

    /// The next token, or an error "expected {what}, found the end of the line".
    pub fn expect(&mut self, what: impl Display) -> Result<Token<'a>> {
        self.token()
            .ok_or_else(|| self.error(format!("expected {what}, found the end of the line")))
    }

    /// How many tokens are left on the line.
    pub fn remaining(&self) -> usize {
        self.tokens.clone().count()
    }

    /// An [`Error::Parse`] at this line.
    pub fn error(&self, message: impl Into<String>) -> Error {
        Error::parse(self.format, self.number, message)
    }

    /// A token-less position on this line, for [`check_distinct`] and errors.
    pub fn here(&self) -> Token<'a> {
        Token {
            format: self.format,
            line: self.number,
            text: "",
        }
    }
}

/// The lines of a text that have content: blank lines and lines holding only a comment
/// are skipped, and the comment part of a line is cut off.
#[derive(Debug)]
pub(crate) struct Lines<'a> {
    format: &'static str,
    comment: Option<char>,
    lines: std::iter::Enumerate<std::str::Lines<'a>>,
    last: usize,
}

impl<'a> Lines<'a> {
    /// Lines of `text`; `comment` starts a comment that runs to the end of the line.
    pub fn new(format: &'static str, text: &'a str, comment: Option<char>) -> Self {
        Lines {
            format,
            comment,
            lines: text.lines().enumerate(),
            last: 0,
        }
    }

    /// The next line with content, or `None` at the end of the text.
    pub fn next_line(&mut self) -> Option<Line<'a>> {
        for (i, raw) in self.lines.by_ref() {
            self.last = i + 1;
            let text = match self.comment.and_then(|c| raw.find(c)) {
                Some(at) => &raw[..at],
                None => raw,
            };
            if !text.trim().is_empty() {
                return Some(Line {
                    format: self.format,
                    number: i + 1,
                    tokens: text.split_whitespace(),
                });
            }
        }
        None
    }

    /// The next line with content; at the end of the text an error whose message
    /// `on_end` gives (e.g. "file ends after 12 of 1000 faces").
    pub fn expect(&mut self, on_end: impl FnOnce() -> String) -> Result<Line<'a>> {
        match self.next_line() {
            Some(line) => Ok(line),
            None => Err(self.end_error(on_end())),
        }
    }

    /// An error at the last line read (used for "the file ends ..." messages).
    pub fn end_error(&self, message: impl Into<String>) -> Error {
        Error::parse(self.format, self.last.max(1), message)
    }
}

/// Whitespace-separated tokens across lines (comments skipped), for free-format files.
#[derive(Debug)]
pub(crate) struct Tokens<'a> {
    lines: Lines<'a>,
    current: Option<Line<'a>>,
}

impl<'a> Tokens<'a> {
    /// Tokens of `text`; `comment` starts a comment that runs to the end of the line.
    pub fn new(format: &'static str, text: &'a str, comment: Option<char>) -> Self {
        Tokens {
            lines: Lines::new(format, text, comment),
            current: None,
        }
    }

    /// The next token, or `None` at the end of the text.
    pub fn next_token(&mut self) -> Option<Token<'a>> {
        loop {
            if let Some(line) = self.current.as_mut()
                && let Some(token) = line.token()
            {
                return Some(token);
            }
            self.current = Some(self.lines.next_line()?);
        }
    }

    /// The next token; at the end of the text an error "file ends before {what}".
    pub fn expect(&mut self, what: impl Display) -> Result<Token<'a>> {
        match self.next_token() {
            Some(token) => Ok(token),
            None => Err(self.end_error(format!("the file ends before {what}"))),
        }
    }

    /// Drops the rest of the current line and the next `count` lines with content;
    /// `false` if the text ended first.
    pub fn skip_lines(&mut self, count: u64) -> bool {
        self.current = None;
        for _ in 0..count {
            if self.lines.next_line().is_none() {
                return false;
            }
        }
        true
    }

    /// Drops the rest of the current line.
    pub fn skip_rest_of_line(&mut self) {
        self.current = None;
    }

    /// An error at the last line read.
    pub fn end_error(&self, message: impl Into<String>) -> Error {
        self.lines.end_error(message)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_skip_comments_and_blanks() {
        let mut lines = Lines::new("T", "# c\n\n a b # x\r\nc\n", Some('#'));
        let mut l = lines.next_line().unwrap();
        assert_eq!(l.number, 3);
        assert_eq!(l.remaining(), 2);
        assert_eq!(l.token().unwrap().text, "a");
        let l = lines.next_line().unwrap();
        assert_eq!(l.number, 4);
        assert!(lines.next_line().is_none());
    }

    #[test]
    fn tokens_cross_lines_and_numbers_check() {
        let mut t = Tokens::new("T", "1 2\n\n3 nan x -4", None);
        let a = t.next_token().unwrap();
        assert_eq!(a.usize("a").unwrap(), 1);
        t.next_token();
        let c = t.next_token().unwrap();
        assert_eq!(c.line, 3);
        let nan = t.next_token().unwrap();
        assert!(nan.finite_f64("x").is_err());
        assert!(t.next_token().unwrap().finite_f64("y").is_err());
        let neg = t.next_token().unwrap();
        assert!(neg.index(0, 10, "face 1").is_err());
        assert!(t.next_token().is_none());
    }

    #[test]
    fn utf8_errors_name_the_line() {
        let err = decode("T", b"ok\nok\n\xff").unwrap_err();
        assert!(matches!(err, Error::Parse { line: 3, .. }), "{err}");
    }

    #[test]
    fn f64_formatting_round_trips() {
        for x in [
            0.0,
            -0.0,
            1.0,
            0.1,
            1.0 / 3.0,
            1e-300,
            6.02e23,
            -2.5e-7,
            f64::MAX,
        ] {
            assert_eq!(fmt_f64(x).parse::<f64>().unwrap().to_bits(), x.to_bits());
        }
        assert_eq!(fmt_f64(1e-300), "1e-300");
    }
}
