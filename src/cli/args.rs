//! The command line as clap reads it: one row per command and flag (as ripgrep's flag
//! definitions), with nothing of what the commands do. `FigureArgs::scale` checks the one
//! flag whose range clap cannot state.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use crate::error::{Error, Result};
use crate::sim::select::BackendChoice;

#[derive(Debug, Parser)]
#[command(name = "drivespace", version, about = "Map the design space of EV powertrains (Sieklucki 2021)")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, clap::Args)]
pub struct FileArgs {
    /// Scan file (TOML).
    pub file: PathBuf,
    /// Override a key of the file, e.g. `--set vehicle.gear_ratio=8.5` (repeatable).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub sets: Vec<String>,
}

/// What `scan` and `merge` write and print beyond the grid: the refinement's starts, the
/// summary on stdout, the figures' width and grid.csv.
#[derive(Debug, clap::Args)]
pub struct OutputArgs {
    /// Nelder–Mead starts per objective from the best distinct cells (overrides
    /// `scan.starts`; 0 skips refinement).
    #[arg(long, value_name = "K")]
    pub starts: Option<usize>,
    /// Print summary.json to stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub figure: FigureArgs,
    /// Write grid.csv also for grids of more than 10^6 cells (grid.parquet is always
    /// written).
    #[arg(long)]
    pub csv: bool,
}

/// Size of the figures.
#[derive(Debug, Clone, clap::Args)]
pub struct FigureArgs {
    /// Width of PNG figures in pixels (default 800; 1600 or 2400 for slides). The layout is
    /// the same at every width: text, lines and markers scale with it. SVG figures carry
    /// the same size as their nominal width.
    #[arg(long, value_name = "PX", default_value_t = 800)]
    image_width: u32,
}

impl FigureArgs {
    /// The scale factor from the figures' base width (800 px).
    pub fn scale(&self) -> Result<f32> {
        let w = self.image_width;
        if !(200..=8000).contains(&w) {
            return Err(Error::Argument {
                arg: format!("--image-width {w}"),
                message: "must be between 200 and 8000 pixels".into(),
            });
        }
        Ok(w as f32 / crate::plot::heatmap::W as f32)
    }
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate the file's nominal vehicle once.
    Simulate {
        #[command(flatten)]
        file: FileArgs,
        /// Print every metric as JSON, under its SI key.
        #[arg(long)]
        json: bool,
        /// Draw speed, distance, motor torque and power against time (PNG; SVG where the
        /// name ends in .svg); with drive cycles, each cycle from a full battery instead:
        /// speed, battery power, state of charge (with battery.usable_kwh) and current.
        #[arg(long, value_name = "PNG|SVG")]
        plot: Option<PathBuf>,
        /// Write the trace, one row per step (t_s, v_m_s, s_m, torque_nm, power_w); with
        /// drive cycles, one row per interval of each cycle instead.
        #[arg(long, value_name = "CSV")]
        trace_csv: Option<PathBuf>,
        /// Also drive this cycle (a built-in: wltc3b, udds, hwfet, us06; or a CSV trace,
        /// named by its file stem). Repeatable; adds to the file's `[[cycles]]`.
        #[arg(long = "cycle", value_name = "NAME|PATH")]
        cycles: Vec<String>,
        #[command(flatten)]
        figure: FigureArgs,
    },
    /// Run Nelder–Mead (fminsearch defaults) on one objective of the file.
    Optimize {
        #[command(flatten)]
        file: FileArgs,
        /// Objective name, as in the file's `[objectives.NAME]`.
        #[arg(long)]
        objective: String,
        /// Start point, one value per design variable in file order (default: the file's).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        start: Option<Vec<f64>>,
        #[arg(long)]
        json: bool,
    },
    /// Check a scan file and print what it resolves to.
    Validate {
        #[command(flatten)]
        file: FileArgs,
        /// Print what the file resolves to as JSON (SI, with datasheet units beside).
        #[arg(long)]
        json: bool,
    },
    /// Evaluate the file's grid on a backend; write grid.csv and summary.json.
    Scan {
        #[command(flatten)]
        file: FileArgs,
        /// Output folder (default out/<scan name>/).
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        backend: BackendArgs,
        /// Run every cell to t_end (otherwise cells stop once every event is reached, unless
        /// an objective needs v_end, s_end or v_peak).
        #[arg(long)]
        full: bool,
        #[command(flatten)]
        outputs: OutputArgs,
        /// Evaluate shard I of N only (cells ⌊I·cells/N⌋ up to ⌊(I+1)·cells/N⌋) and write
        /// OUT/parts/part-I-of-N.parquet and its manifest; `drivespace merge OUT` then makes
        /// the outputs. Defaults to the job array's task (SLURM_ARRAY_TASK_ID and
        /// SLURM_ARRAY_TASK_COUNT) or a Kubernetes Indexed Job's index (JOB_COMPLETION_INDEX
        /// with DRIVESPACE_SHARDS). A part that is already there and verifies is kept.
        #[arg(long, value_name = "I/N")]
        shard: Option<String>,
    },
    /// Merge the parts of a sharded scan (OUT/parts/) into the outputs an unsharded scan
    /// writes: grid, refinement, figures and reports, in OUT. Every part must be there and
    /// belong to the same scan.
    Merge {
        /// The sharded scan's output folder.
        dir: PathBuf,
        #[command(flatten)]
        outputs: OutputArgs,
    },
    /// Draw the motor + inverter efficiency map (motor speed x torque) with the
    /// full-throttle envelope and each drive cycle's operating points.
    MotorMap {
        #[command(flatten)]
        file: FileArgs,
        /// Drive cycles whose operating points to draw (adds to the file's `[[cycles]]`).
        #[arg(long = "cycle", value_name = "NAME|PATH")]
        cycles: Vec<String>,
        /// The image to write (PNG; SVG where the name ends in .svg).
        #[arg(long, value_name = "PNG|SVG")]
        out: PathBuf,
        #[command(flatten)]
        figure: FigureArgs,
    },
    /// Two or more variants of one car side by side: a table of metrics and, with `--plot`,
    /// speed, distance, torque and power over time for every variant.
    Compare {
        #[command(flatten)]
        file: FileArgs,
        /// One variant: overrides like --set, several separated by `;` (e.g.
        /// `--variant 'vehicle.gear_ratio=9; motor.max_torque_nm=300'`). Repeatable; the
        /// file as it is comes first.
        #[arg(long = "variant", value_name = "PATH=VALUE[; ...]")]
        variants: Vec<String>,
        /// Also drive these cycles.
        #[arg(long = "cycle", value_name = "NAME|PATH")]
        cycles: Vec<String>,
        /// Overlay of the variants' traces (PNG; SVG where the name ends in .svg).
        #[arg(long, value_name = "PNG|SVG")]
        plot: Option<PathBuf>,
        #[command(flatten)]
        figure: FigureArgs,
    },
    /// Overlay the Pareto fronts of several scans in one plot, from their output folders
    /// (each folder's pareto_<a>_<b>[_subject_to_<objective>].csv, which its scan writes
    /// for a scan.pareto entry).
    Fronts {
        /// The scans' output folders.
        #[arg(required = true, value_name = "DIR")]
        dirs: Vec<PathBuf>,
        /// The metric pair, as in scan.pareto: `a,b`.
        #[arg(long, value_name = "A,B")]
        pair: String,
        /// The fronts subject to this objective's constraints (each scan's file names it).
        #[arg(long, value_name = "OBJECTIVE")]
        subject_to: Option<String>,
        /// The image to write (PNG; SVG where the name ends in .svg; default
        /// out/fronts_<a>_<b>[_subject_to_<objective>].png).
        #[arg(long, value_name = "PNG|SVG")]
        out: Option<PathBuf>,
        #[command(flatten)]
        figure: FigureArgs,
    },
    /// List the GPU adapters wgpu finds.
    Devices,
    /// Every scan-file key (its kind, unit, default, when it is required), from the registry;
    /// with `--markdown`, the key and metric tables of docs/reference.md.
    Keys {
        #[arg(long)]
        markdown: bool,
    },
    /// Throughput of the reference workloads (acceleration, and WLTC 3b energy) on every
    /// available backend.
    Bench {
        #[command(flatten)]
        backend: BackendArgs,
        /// Grid points per axis (the reference is 512).
        #[arg(long, default_value_t = 512)]
        points: usize,
        /// Steps per configuration (the reference is 2000).
        #[arg(long, default_value_t = 2000)]
        steps: u32,
        /// Repetitions; the median is reported.
        #[arg(long, default_value_t = 3)]
        reps: usize,
        #[arg(long)]
        json: bool,
    },
}

/// `--backend`: the command-line spelling of [`BackendChoice`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendArg {
    /// A hardware GPU if there is one, else the CPU lockstep.
    Auto,
    /// A wgpu adapter (hardware or software); an error if there is none.
    Gpu,
    /// The CPU lockstep (f64).
    Cpu,
    /// The CPU lockstep in f32 with the GPU kernel's compensated sums where its kernels
    /// cover the run (Euler, one motor, one speed, no wind, limits or launch ramp; drive
    /// cycles without grade, map or circuit), f64 elsewhere.
    #[value(name = "cpu-f32")]
    CpuF32,
}

impl From<BackendArg> for BackendChoice {
    fn from(a: BackendArg) -> Self {
        match a {
            BackendArg::Auto => BackendChoice::Auto,
            BackendArg::Gpu => BackendChoice::Gpu,
            BackendArg::Cpu => BackendChoice::Cpu,
            BackendArg::CpuF32 => BackendChoice::CpuF32,
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct BackendArgs {
    /// auto: a hardware GPU if present, else the CPU lockstep; gpu: any wgpu adapter
    /// (error if none); cpu: the CPU lockstep.
    #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
    pub backend: BackendArg,
    /// Pick the adapter whose name contains this (case-insensitive); implies a GPU.
    #[arg(long)]
    pub adapter: Option<String>,
}
