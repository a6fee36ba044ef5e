//! Locating the shared third-party test data (`$SINEW_TESTDATA`).
//!
//! One rule for every crate's tests: with `SINEW_TESTDATA` unset a test that needs the
//! data says it was skipped and why; with it set, a missing file is a failure. A relative `SINEW_TESTDATA` is taken
//! relative to the workspace root (CI sets `SINEW_TESTDATA=../shared`), whichever crate's
//! directory the test runs in.

use std::path::{Path, PathBuf};

/// The workspace root: the nearest ancestor of this crate's manifest directory whose
/// `Cargo.toml` declares `[workspace]`.
pub fn workspace_root() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest
        .ancestors()
        .find(|dir| {
            std::fs::read_to_string(dir.join("Cargo.toml"))
                .is_ok_and(|toml| toml.lines().any(|l| l.trim() == "[workspace]"))
        })
        .unwrap_or(manifest)
        .to_path_buf()
}

/// The test-data root, or `None` when `SINEW_TESTDATA` is unset.
pub fn root() -> Option<PathBuf> {
    let value = std::env::var_os("SINEW_TESTDATA")?;
    let path = PathBuf::from(value);
    Some(if path.is_absolute() {
        path
    } else {
        workspace_root().join(path)
    })
}

/// `$SINEW_TESTDATA/<relative>`: `None` (with a printed reason) when the variable is unset;
/// a panic naming the file when it is set and the file is missing.
pub fn file(relative: &str) -> Option<PathBuf> {
    let Some(root) = root() else {
        eprintln!("skipped: SINEW_TESTDATA is not set, so {relative} is not available");
        return None;
    };
    let path = root.join(relative);
    assert!(
        path.exists(),
        "SINEW_TESTDATA is set to {} but {} is missing",
        root.display(),
        path.display()
    );
    Some(path)
}
