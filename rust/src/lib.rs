//! Native core of skoop, exposed to Python as `skoop._native` (feature
//! `python`). The modules below are plain Rust and are tested with `cargo test`.
//!
//! - [`sumtree`]: sum tree with max tracking for proportional prioritized sampling
//! - [`replay`]: prioritized replay of per-env trajectory windows
//! - [`representation`]: signed-permutation / dense mirroring of batched states
//! - [`analysis`]: eigenvalues, controllability and invariant modes of (A, B)

pub mod analysis;
pub mod error;
pub mod replay;
pub mod representation;
pub mod sumtree;

#[cfg(feature = "python")]
mod python;

pub use error::{Error, Result};
