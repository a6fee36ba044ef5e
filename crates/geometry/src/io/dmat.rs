//! libigl DMAT dense matrices, ASCII variant (`.dmat`).
//!
//! # Format
//!
//! ```text
//! cols rows          note the order: columns first
//! v                  cols * rows values in column-major order (libigl writes one a line)
//! ```
//!
//! The reader accepts any whitespace between values and requires exactly `cols * rows`
//! of them. The binary variant (header `0 0`, then `cols rows` and raw doubles) is not
//! supported. [`DenseMatrix`] stores the values in row-major order.

use std::io::Write;
use std::path::Path;

use super::text::{self, Tokens, fmt_f64};
use super::{read_bytes, stream_error, with_path};
use crate::error::{Error, Result};

const FORMAT: &str = "DMAT";

/// A dense matrix of f64 stored row by row.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DenseMatrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl DenseMatrix {
    /// A `rows` x `cols` matrix from its values in row-major order (`data.len()` must be
    /// `rows * cols`).
    pub fn new(rows: usize, cols: usize, data: Vec<f64>) -> Result<Self> {
        if rows.checked_mul(cols) != Some(data.len()) {
            return Err(Error::invalid_parameter(
                "data",
                format!(
                    "a {rows} x {cols} matrix needs {} values, got {}",
                    rows.saturating_mul(cols),
                    data.len()
                ),
            ));
        }
        Ok(DenseMatrix { rows, cols, data })
    }

    /// A matrix from its rows, which must all have the same length.
    pub fn from_rows(rows: &[Vec<f64>]) -> Result<Self> {
        let cols = rows.first().map_or(0, Vec::len);
        if let Some(r) = rows.iter().position(|r| r.len() != cols) {
            return Err(Error::invalid_parameter(
                "rows",
                format!("row {r} has {} values, row 0 has {cols}", rows[r].len()),
            ));
        }
        Ok(DenseMatrix {
            rows: rows.len(),
            cols,
            data: rows.concat(),
        })
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// All values in row-major order.
    pub fn data(&self) -> &[f64] {
        &self.data
    }

    /// The value at (`row`, `col`), or `None` outside the matrix.
    pub fn get(&self, row: usize, col: usize) -> Option<f64> {
        if row < self.rows && col < self.cols {
            self.data.get(row * self.cols + col).copied()
        } else {
            None
        }
    }

    /// Row `row`, or `None` outside the matrix.
    pub fn row(&self, row: usize) -> Option<&[f64]> {
        if row < self.rows {
            self.data.get(row * self.cols..(row + 1) * self.cols)
        } else {
            None
        }
    }

    /// Column `col` as a vector, or `None` outside the matrix.
    pub fn column(&self, col: usize) -> Option<Vec<f64>> {
        (col < self.cols).then(|| {
            (0..self.rows)
                .map(|r| self.data[r * self.cols + col])
                .collect()
        })
    }
}

/// Parses an ASCII DMAT file.
pub fn parse(input: &[u8]) -> Result<DenseMatrix> {
    let binary_header = input.strip_prefix(b"0 0").is_some_and(|rest| {
        let rest = rest.strip_prefix(b"\r").unwrap_or(rest);
        rest.len() > 1 && rest.starts_with(b"\n")
    });
    if binary_header {
        return Err(Error::parse(
            FORMAT,
            1,
            "binary DMAT (header '0 0') is not supported; write the matrix as ASCII",
        ));
    }
    let text = text::decode(FORMAT, input)?;
    let mut tokens = Tokens::new(FORMAT, text, None);
    let cols_token = tokens.expect("the header 'cols rows'")?;
    let cols = cols_token.usize("the number of columns")?;
    let rows = tokens
        .expect("the number of rows")?
        .usize("the number of rows")?;
    let count = rows
        .checked_mul(cols)
        .ok_or_else(|| cols_token.error(format!("{cols} x {rows} values do not fit in memory")))?;
    // Each value takes at least one character and one separator.
    if count > input.len().div_ceil(2) {
        return Err(cols_token.error(format!(
            "the header announces {cols} x {rows} = {count} values but the file has only {} bytes",
            input.len()
        )));
    }
    let mut data = vec![0.0; count];
    for k in 0..count {
        let token = tokens.expect(format_args!("value {} of {count}", k + 1))?;
        let (col, row) = (k / rows, k % rows);
        let v = token.finite_f64(format_args!("value ({row}, {col})"))?;
        if let Some(slot) = data.get_mut(row * cols + col) {
            *slot = v;
        }
    }
    if let Some(extra) = tokens.next_token() {
        return Err(extra.error(format!(
            "found {} after the {count} values that the header announces",
            text::show(extra.text)
        )));
    }
    Ok(DenseMatrix { rows, cols, data })
}

/// Reads a DMAT file (see [`parse`]).
pub fn read(path: &Path) -> Result<DenseMatrix> {
    parse(&read_bytes(path)?)
}

/// Writes `matrix` as ASCII DMAT: `cols rows`, then the values column by column, one a
/// line, with full f64 precision.
pub fn write(w: &mut impl Write, matrix: &DenseMatrix) -> Result<()> {
    let io = |w: &mut dyn Write| -> std::io::Result<()> {
        writeln!(w, "{} {}", matrix.cols, matrix.rows)?;
        for c in 0..matrix.cols {
            for r in 0..matrix.rows {
                writeln!(w, "{}", fmt_f64(matrix.data[r * matrix.cols + c]))?;
            }
        }
        Ok(())
    };
    io(w).map_err(stream_error)
}

/// Writes `matrix` to a DMAT file (see [`write()`]); I/O errors name the path.
pub fn write_file(path: &Path, matrix: &DenseMatrix) -> Result<()> {
    with_path(path, |w| write(w, matrix))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn column_major_in_row_major_out() {
        let m = parse(b"2 3\n1\n2\n3\n4\n5\n6\n").unwrap();
        assert_eq!((m.rows(), m.cols()), (3, 2));
        assert_eq!(m.row(0).unwrap(), &[1.0, 4.0]);
        assert_eq!(m.column(1).unwrap(), vec![4.0, 5.0, 6.0]);
        let mut out = Vec::new();
        write(&mut out, &m).unwrap();
        assert_eq!(parse(&out).unwrap(), m);
        assert!(parse(b"2 3\n1\n2\n").is_err());
        assert!(parse(b"1 1\n1\n2\n").is_err());
        assert!(parse(b"999999999999 999999999999\n1\n").is_err());
    }
}
