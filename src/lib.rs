//! drivespace: map the design space of EV powertrains (Sieklucki 2021, Energies 14(3) 725).
//!
//! Layers, bottom up (a module imports only from layers below it; ARCHITECTURE.md):
//! [`model`] (vehicle, curves, dynamics — pure functions), [`sim`] (reference, CPU lockstep
//! and GPU simulators; [`sim::select`] chooses the backend), [`metrics`] and [`objective`],
//! [`optimize`] (Nelder–Mead), [`grid`] and [`io`] (shared helpers), [`plot`] (images, no
//! GPU code, no scan types), [`scan`] (the pipeline: parse → validate → evaluate → refine →
//! outputs), [`bench`], and [`cli`] (clap, and nothing below it knows clap).

pub mod alloc;
pub mod bench;
pub mod cli;
pub mod columnar;
pub mod error;
pub mod grid;
pub mod io;
pub mod keys;
pub mod metrics;
pub mod model;
pub mod objective;
pub mod optimize;
pub mod plot;
pub mod scan;
pub mod sim;
pub mod text;

pub use error::{Error, Result};
