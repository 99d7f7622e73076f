//! Stage 5, outputs: everything a scan writes into its output folder — data files
//! ([`files`]: `grid.csv`, Pareto CSVs, `summary.json`), figures ([`figures`]: heatmaps, line
//! plots, Pareto plots) and the report ([`report`]: `report.md`). Every file is written
//! atomically through [`crate::io`].

pub mod figures;
pub mod files;
pub mod html;
pub mod report;

use std::path::PathBuf;

use super::Scan;

/// An image written into the output folder, with the caption the report gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub file: String,
    pub caption: String,
}

/// Default output folder `out/<scan name>/`.
pub fn default_out_dir(scan: &Scan) -> PathBuf {
    PathBuf::from("out").join(&scan.name)
}
