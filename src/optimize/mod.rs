//! Optimisation over design variables: fminsearch-style Nelder–Mead ([`neldermead`]) and
//! multi-start refinement from grid cells ([`multistart`]).

pub mod multistart;
pub mod neldermead;

pub use neldermead::{Action, NelderMead, NmResult, OptionError, Simplex, Termination, bounded, clamp_into};
