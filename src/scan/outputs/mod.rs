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
use super::refine::Refinement;
use super::summary::ScanSummary;

/// How outputs are written (command-line options, not part of the scan).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputOptions {
    /// Scale of the PNG figures against their base width of 800 px (`--image-width`).
    pub image_scale: f32,
    /// Write `grid.csv` whatever the grid's size (`--csv`).
    pub write_csv: bool,
}

impl Default for OutputOptions {
    fn default() -> Self {
        OutputOptions { image_scale: 1.0, write_csv: false }
    }
}

/// Everything the reports are written from, as one value: the scan, its grid and
/// refinements, the finished summary, the inputs table and the figures with their PNG bytes.
pub struct Written<'a> {
    pub scan: &'a Scan,
    pub grid: &'a crate::scan::stream::Results,
    pub refs: &'a [Refinement],
    pub summary: &'a ScanSummary,
    pub inputs: &'a report::Inputs,
    pub images: &'a [(Image, Vec<u8>)],
}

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
