//! Stage 1: the density field Psi over the world.
//!
//! Input: a [`Density`] (a sum of analytic terms and images, each optionally active only in
//! a time window) and a time `t` in seconds. Output: Psi >= 0 sampled at every cell centre.
//! The GPU evaluates the same resolved terms in `shaders/density.wgsl` ([`gpu`]); the CPU twin
//! ([`ResolvedDensity::value`]) evaluates them in f64 and is the reference.
//!
//! Invariants: every term is non-negative everywhere, so Psi >= 0; [`ResolvedDensity::bound`]
//! is an upper bound of Psi over the whole plane (the integral stage derives its fixed-point
//! scale from it).

//! Files, one job each: `model.rs` the terms, their validation and [`Density::at`];
//! `resolved.rs` a density at one instant ([`ResolvedDensity`], the CPU twin of the shader);
//! `rows.rs` the vectorised row kernels it samples with; `spec.rs` the SPEC grammar
//! ([`Density::parse`]); `exp.rs` the vectorisable exponential; [`gpu`] the density shader's
//! stage.

mod exp;
pub mod gpu;
mod image_field;
mod model;
mod resolved;
mod rows;
mod spec;
#[cfg(test)]
mod tests;

pub use image_field::ImageField;
pub use model::{Density, Gaussian, Radius, Ring, Shape, Term, Window};
pub(crate) use resolved::Resolved;
pub use resolved::ResolvedDensity;
pub(crate) use spec::{key_values, split_terms};
