//! Helpers shared by the test suites of every Sinew crate, so each rule lives in one
//! place: where the shared third-party test data is ([`testdata`]), allocation counting
//! for the per-frame no-allocation checks ([`allocations`]), the GPU adapter rule and
//! naga's view of WGSL layouts (`gpu`, feature `gpu`), and defective meshes as scanners
//! leave them (`scanned_mesh`, feature `meshes`).
//!
//! A dev-dependency only; it is not published.

#![warn(missing_docs)]

pub mod allocations;
#[cfg(feature = "gpu")]
pub mod gpu;
#[cfg(feature = "meshes")]
pub mod scanned_mesh;
pub mod testdata;
