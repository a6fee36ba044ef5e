//! The error type of `sinew-geometry`.
//!
//! Every variant names the culprit: the element, the vertex, the line or the byte offset, so
//! that a user can find the problem in their own data.

use std::path::PathBuf;

/// Errors from mesh construction, validation, operators and file formats.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An element refers to a vertex that does not exist.
    #[error(
        "{kind} {element} refers to vertex {index}, but there are only {vertex_count} vertices"
    )]
    InvalidIndex {
        /// `"triangle"` or `"tetrahedron"`.
        kind: &'static str,
        /// Index of the offending element.
        element: usize,
        /// The out-of-range vertex index.
        index: u64,
        /// Number of vertices in the mesh.
        vertex_count: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {vertex} has a non-finite coordinate")]
    NonFinite {
        /// Index of the offending vertex.
        vertex: usize,
    },
    /// An element uses the same vertex twice.
    #[error("{kind} {element} repeats vertex {index}")]
    RepeatedVertex {
        /// `"triangle"` or `"tetrahedron"`.
        kind: &'static str,
        /// Index of the offending element.
        element: usize,
        /// The repeated vertex.
        index: u32,
    },
    /// A mesh has no vertices or no elements where some are needed.
    #[error("the mesh is empty: {0}")]
    Empty(&'static str),
    /// A parameter is outside its valid range.
    #[error("invalid parameter `{name}`: {message}")]
    InvalidParameter {
        /// The parameter's name.
        name: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// A text file could not be parsed.
    #[error("{format} parse error at line {line}: {message}")]
    Parse {
        /// The file format (`"OFF"`, `"Medit"`, ...).
        format: &'static str,
        /// 1-based line number.
        line: usize,
        /// What was expected and what was found.
        message: String,
    },
    /// A binary file (or a binary chunk) could not be parsed.
    #[error("{format} parse error at byte {offset}: {message}")]
    ParseBinary {
        /// The file format (`"GLB"`, ...).
        format: &'static str,
        /// Byte offset of the problem.
        offset: usize,
        /// What was expected and what was found.
        message: String,
    },
    /// The file's format could not be recognised from its name or content.
    #[error("unsupported file format: {0}")]
    UnsupportedFormat(String),
    /// A glTF document is malformed or uses something this reader does not support.
    #[error("glTF: {0}")]
    Gltf(String),
    /// A glTF document lists an extension in `extensionsRequired` that the reader does
    /// not support (glTF 2.0 section 3.12: such a file must not be loaded).
    #[error("glTF: the file requires the extension {0}, which this reader does not support")]
    UnsupportedExtension(String),
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}

/// Result with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// Convenience constructor for [`Error::InvalidParameter`].
    pub fn invalid_parameter(name: &'static str, message: impl Into<String>) -> Self {
        Error::InvalidParameter {
            name,
            message: message.into(),
        }
    }

    /// Convenience constructor for [`Error::Parse`].
    pub fn parse(format: &'static str, line: usize, message: impl Into<String>) -> Self {
        Error::Parse {
            format,
            line,
            message: message.into(),
        }
    }

    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}
