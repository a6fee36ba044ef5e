//! Matrix Market sparse matrices (`.mtx`), coordinate format with real values.
//!
//! # Format
//!
//! ```text
//! %%MatrixMarket matrix coordinate real general      (or: symmetric; field may be integer)
//! % comment lines
//! rows cols entries
//! i j value                                          `entries` lines, 1-based indices
//! ```
//!
//! In a `symmetric` file only the lower triangle (`i >= j`) is stored; the reader mirrors
//! every off-diagonal entry. Duplicate entries are summed (as in a COO to CSR conversion).
//! The `array` format and the `pattern`, `complex`, `skew-symmetric` and `hermitian`
//! qualifiers are not supported. A dimension above [`MAX_DIMENSION`] is rejected rather
//! than allocated.
//!
//! The writer emits `general` (every stored entry) or `symmetric` (the lower triangle of
//! a matrix that must be exactly symmetric), values in shortest round-trip exponent
//! notation (`{:e}`), so reading back gives the same f64 bits.

use std::io::Write;
use std::path::Path;

use nalgebra_sparse::{CooMatrix, CsrMatrix};

use super::text::{self, Lines, capacity};
use super::{read_bytes, stream_error, with_path};
use crate::error::{Error, Result};

const FORMAT: &str = "Matrix Market";

/// Largest number of rows or columns the reader accepts.
pub const MAX_DIMENSION: usize = 50_000_000;

/// Which entries a Matrix Market file stores.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Symmetry {
    /// Every entry.
    #[default]
    General,
    /// Only the lower triangle of a symmetric matrix.
    Symmetric,
}

/// Parses a Matrix Market coordinate file into a CSR matrix.
pub fn parse(input: &[u8]) -> Result<CsrMatrix<f64>> {
    let text = text::decode(FORMAT, input)?;
    let first = text.lines().next().unwrap_or_default();
    let words: Vec<String> = first
        .split_whitespace()
        .map(str::to_ascii_lowercase)
        .collect();
    let header_error = |message: String| Error::parse(FORMAT, 1, message);
    match words.first().map(String::as_str) {
        Some("%%matrixmarket") => {}
        _ => {
            return Err(header_error(format!(
                "expected the header '%%MatrixMarket matrix coordinate real general', found {}",
                text::show(first)
            )));
        }
    }
    let word = |i: usize| words.get(i).map_or("", String::as_str);
    if word(1) != "matrix" {
        return Err(header_error(format!(
            "expected object 'matrix', found {}",
            text::show(word(1))
        )));
    }
    if word(2) != "coordinate" {
        return Err(header_error(format!(
            "expected format 'coordinate' (the 'array' format is not supported), found {}",
            text::show(word(2))
        )));
    }
    if !matches!(word(3), "real" | "double" | "integer") {
        return Err(header_error(format!(
            "expected field 'real' or 'integer', found {}",
            text::show(word(3))
        )));
    }
    let symmetry = match word(4) {
        "general" => Symmetry::General,
        "symmetric" => Symmetry::Symmetric,
        other => {
            return Err(header_error(format!(
                "expected symmetry 'general' or 'symmetric', found {}",
                text::show(other)
            )));
        }
    };

    let mut lines = Lines::new(FORMAT, text, Some('%'));
    let mut size =
        lines.expect(|| "the file ends before the size line 'rows cols entries'".into())?;
    let mut dimension = |what: &str| -> Result<usize> {
        let token = size.expect(what)?;
        let n = token.usize(what)?;
        if n > MAX_DIMENSION {
            return Err(token.error(format!(
                "{n} {what} is more than this reader accepts ({MAX_DIMENSION})"
            )));
        }
        Ok(n)
    };
    let rows = dimension("rows")?;
    let cols = dimension("columns")?;
    let nnz = size.expect("the entry count")?.usize("the entry count")?;
    if symmetry == Symmetry::Symmetric && rows != cols {
        return Err(size.error(format!(
            "a symmetric matrix must be square, found {rows} x {cols}"
        )));
    }

    let cap = capacity(nnz, input.len());
    let (mut ri, mut ci, mut vs) = (
        Vec::with_capacity(cap),
        Vec::with_capacity(cap),
        Vec::with_capacity(cap),
    );
    for e in 0..nnz {
        let mut line = lines.expect(|| format!("the file ends after {e} of {nnz} entries"))?;
        let mut index = |what: &str, n: usize| -> Result<usize> {
            let token = line.expect(format_args!("the {what} of entry {}", e + 1))?;
            let i = token.usize(format_args!("the {what} of entry {}", e + 1))?;
            if i == 0 || i > n {
                return Err(token.error(format!("entry {} has {what} {i}, outside 1..={n}", e + 1)));
            }
            Ok(i - 1)
        };
        let i = index("row", rows)?;
        let j = index("column", cols)?;
        let v = line
            .expect(format_args!("the value of entry {}", e + 1))?
            .finite_f64(format_args!("the value of entry {}", e + 1))?;
        if symmetry == Symmetry::Symmetric {
            if i < j {
                return Err(line.error(format!(
                    "entry ({}, {}) is above the diagonal; a symmetric file stores the lower triangle",
                    i + 1,
                    j + 1
                )));
            }
            if i != j {
                ri.push(j);
                ci.push(i);
                vs.push(v);
            }
        }
        ri.push(i);
        ci.push(j);
        vs.push(v);
    }
    let coo = CooMatrix::try_from_triplets(rows, cols, ri, ci, vs)
        .map_err(|e| lines.end_error(format!("invalid matrix: {e}")))?;
    Ok(CsrMatrix::from(&coo))
}

/// Reads a Matrix Market file (see [`parse`]).
pub fn read(path: &Path) -> Result<CsrMatrix<f64>> {
    parse(&read_bytes(path)?)
}

/// Writes `matrix` in coordinate format. With [`Symmetry::Symmetric`] the matrix must be
/// square and exactly symmetric (else [`Error::InvalidParameter`]) and only entries with
/// `row >= column` are written.
pub fn write(w: &mut impl Write, matrix: &CsrMatrix<f64>, symmetry: Symmetry) -> Result<()> {
    let keep = |i: usize, j: usize| symmetry == Symmetry::General || i >= j;
    if symmetry == Symmetry::Symmetric {
        if matrix.nrows() != matrix.ncols() {
            return Err(Error::invalid_parameter(
                "matrix",
                format!(
                    "a symmetric matrix must be square, found {} x {}",
                    matrix.nrows(),
                    matrix.ncols()
                ),
            ));
        }
        for (i, j, &v) in matrix.triplet_iter() {
            let mirror = matrix.get_entry(j, i).map_or(0.0, |e| e.into_value());
            if mirror != v {
                return Err(Error::invalid_parameter(
                    "matrix",
                    format!("not symmetric: entry ({i}, {j}) = {v} but ({j}, {i}) = {mirror}"),
                ));
            }
        }
    }
    let count = matrix
        .triplet_iter()
        .filter(|&(i, j, _)| keep(i, j))
        .count();
    let io = |w: &mut dyn Write| -> std::io::Result<()> {
        let name = match symmetry {
            Symmetry::General => "general",
            Symmetry::Symmetric => "symmetric",
        };
        writeln!(w, "%%MatrixMarket matrix coordinate real {name}")?;
        writeln!(w, "% written by sinew-geometry")?;
        writeln!(w, "{} {} {count}", matrix.nrows(), matrix.ncols())?;
        for (i, j, v) in matrix.triplet_iter() {
            if keep(i, j) {
                writeln!(w, "{} {} {v:e}", i + 1, j + 1)?;
            }
        }
        Ok(())
    };
    io(w).map_err(stream_error)
}

/// Writes `matrix` to a Matrix Market file (see [`write()`]); I/O errors name the path.
pub fn write_file(path: &Path, matrix: &CsrMatrix<f64>, symmetry: Symmetry) -> Result<()> {
    with_path(path, |w| write(w, matrix, symmetry))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symmetric_files_are_mirrored() {
        let src = "%%MatrixMarket matrix coordinate real symmetric\n% c\n3 3 3\n1 1 2.0\n2 1 -1\n3 3 4e0\n";
        let m = parse(src.as_bytes()).unwrap();
        assert_eq!(m.nnz(), 4);
        assert_eq!(m.get_entry(0, 1).unwrap().into_value(), -1.0);
        let upper = src.replace("2 1 -1", "1 2 -1");
        assert!(parse(upper.as_bytes()).is_err());
        let big = src.replace("3 3 3", "999999999999 3 3");
        assert!(parse(big.as_bytes()).is_err());
    }
}
