//! drivespace: map the design space of EV powertrains (Sieklucki 2021, Energies 14(3) 725).
//!
//! Layers: [`model`] (vehicle, curves, dynamics — pure functions), [`sim`] (reference,
//! CPU lockstep and GPU simulators), [`metrics`] and [`objective`], [`optimize`]
//! (Nelder–Mead), [`scan`] (scan files, grids, outputs), [`plot`] (images, no GPU code).

pub mod bench;
pub mod cli;
pub mod error;
pub mod metrics;
pub mod model;
pub mod objective;
pub mod optimize;
pub mod plot;
pub mod report;
pub mod scan;
pub mod sim;

pub use error::{Error, Result};
