//! The native request engine of dronerange: the Python reference's kernels, bit for bit.
//!
//! The pure-Rust core ([`belief`], [`dijkstra`], [`evaluate`], [`jumping`], [`learn`], [`physics`], [`plan`]) is tested by `cargo test` without Python;
//! the `python` feature adds the PyO3 module `dronerange_native` that `dronerange.engines`
//! loads when it is installed. No `unsafe` code anywhere in the crate.
#![forbid(unsafe_code)]

pub mod belief;
pub mod dijkstra;
pub mod evaluate;
pub mod heap;
pub mod jumping;
pub mod learn;
pub mod physics;
pub mod plan;

#[cfg(feature = "python")]
mod pybelief;
#[cfg(feature = "python")]
mod pyphysics;
#[cfg(feature = "python")]
mod pyplan;
#[cfg(feature = "python")]
mod python;
