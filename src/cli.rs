//! Command-line interface: clap definitions and one function per command. Raw flags are
//! parsed here, then validated into library types; the library does the work.

use std::path::PathBuf;

use clap::{Parser, Subcommand};
use serde::Serialize;

use crate::error::{Error, Result};
use crate::metrics::Metrics;
use crate::scan::Scan;
use crate::scan::inputs::{fmt_si, resolved};
use crate::scan::outputs::OutputOptions;
use crate::scan::pipeline::RunOptions;
use crate::scan::tables::{fmt_objective, metrics_table, scan_table};
use crate::scan::traces;
use crate::sim::select::{Backend, BackendChoice, Purpose, select, select_for};
use crate::sim::{StopRule, simulate};

/// Standard output that a closed pipe (`drivespace validate F | head -c1`) ends quietly:
/// once a write fails with `BrokenPipe`, the rest is dropped and the command still succeeds.
/// Any other write error is kept and returned by [`run`].
mod stdout {
    use std::io::Write;
    use std::sync::Mutex;

    static STATE: Mutex<(bool, Option<std::io::Error>)> = Mutex::new((false, None));

    pub fn emit(s: &str) {
        let mut st = STATE.lock().unwrap_or_else(|e| e.into_inner());
        if st.0 || st.1.is_some() {
            return;
        }
        let mut out = std::io::stdout().lock();
        match out.write_all(s.as_bytes()).and_then(|_| out.flush()) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => st.0 = true,
            Err(e) => st.1 = Some(e),
        }
    }

    /// The first write error other than a closed pipe.
    pub fn take_error() -> Option<std::io::Error> {
        STATE.lock().unwrap_or_else(|e| e.into_inner()).1.take()
    }
}

macro_rules! println {
    ($($t:tt)*) => { stdout::emit(&format!("{}\n", format_args!($($t)*))) };
}
macro_rules! print {
    ($($t:tt)*) => { stdout::emit(&format!($($t)*)) };
}

/// JSON with sorted keys, pretty-printed (as summary.json is written).
fn print_json(v: &impl Serialize) {
    let v = serde_json::to_value(v).expect("serialises");
    println!("{}", serde_json::to_string_pretty(&v).expect("prints"));
}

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
    fn scale(&self) -> Result<f32> {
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
        /// Nelder–Mead starts per objective from the best distinct cells (overrides
        /// `scan.starts`; 0 skips refinement).
        #[arg(long, value_name = "K")]
        starts: Option<usize>,
        /// Print summary.json to stdout.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        figure: FigureArgs,
        /// Evaluate shard I of N only (cells ⌊I·cells/N⌋ up to ⌊(I+1)·cells/N⌋) and write
        /// OUT/parts/part-I-of-N.parquet and its manifest; `drivespace merge OUT` then makes
        /// the outputs. Defaults to the job array's task (SLURM_ARRAY_TASK_ID and
        /// SLURM_ARRAY_TASK_COUNT) or a Kubernetes Indexed Job's index (JOB_COMPLETION_INDEX
        /// with DRIVESPACE_SHARDS). A part that is already there and verifies is kept.
        #[arg(long, value_name = "I/N")]
        shard: Option<String>,
        /// Write grid.csv also for grids of more than 10^6 cells (grid.parquet is always
        /// written).
        #[arg(long)]
        csv: bool,
    },
    /// Merge the parts of a sharded scan (OUT/parts/) into the outputs an unsharded scan
    /// writes: grid, refinement, figures and reports, in OUT. Every part must be there and
    /// belong to the same scan.
    Merge {
        /// The sharded scan's output folder.
        dir: PathBuf,
        /// Nelder–Mead starts per objective (overrides `scan.starts`).
        #[arg(long, value_name = "K")]
        starts: Option<usize>,
        /// Print summary.json to stdout.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        figure: FigureArgs,
        #[arg(long)]
        csv: bool,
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

/// `--adapter` picks a GPU: with `--backend cpu` or `cpu-f32` it has no effect, which is said.
fn warn_ignored_adapter(b: &BackendArgs) {
    let name = match b.backend {
        BackendArg::Cpu => "cpu",
        BackendArg::CpuF32 => "cpu-f32",
        BackendArg::Auto | BackendArg::Gpu => return,
    };
    if let Some(a) = &b.adapter {
        eprintln!("notice: --adapter {a:?} is ignored with --backend {name}");
    }
}

/// Run a parsed command; the caller maps errors to exit codes.
pub fn run(cli: Cli) -> Result<()> {
    let r = dispatch(cli);
    match stdout::take_error() {
        Some(e) if r.is_ok() => Err(Error::Write { path: "standard output".into(), source: e }),
        _ => r,
    }
}

fn dispatch(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Simulate { file, json, plot, trace_csv, cycles, figure } => {
            cmd_simulate(&file, json, plot, trace_csv, &cycles, figure.scale()?)
        }
        Command::Optimize { file, objective, start, json } => cmd_optimize(&file, &objective, start, json),
        Command::Validate { file, json } => cmd_validate(&file, json),
        Command::Scan { file, out, backend, full, starts, json, figure, shard, csv } => {
            let opts = ScanOpts { full, starts, json_out: json, image_scale: figure.scale()?, shard, csv };
            cmd_scan(&file, out, &backend, opts)
        }
        Command::Merge { dir, starts, json, figure, csv } => cmd_merge(&dir, starts, json, figure.scale()?, csv),
        Command::MotorMap { file, cycles, out, figure } => cmd_motor_map(&file, &cycles, &out, figure.scale()?),
        Command::Compare { file, variants, cycles, plot, figure } => {
            cmd_compare(&file, &variants, &cycles, plot.as_deref(), figure.scale()?)
        }
        Command::Fronts { dirs, pair, subject_to, out, figure } => {
            cmd_fronts(&dirs, &pair, subject_to.as_deref(), out.as_deref(), figure.scale()?)
        }
        Command::Devices => cmd_devices(),
        Command::Keys { markdown } => {
            print!("{}", if markdown { crate::keys::markdown() } else { crate::keys::text() });
            Ok(())
        }
        Command::Bench { backend, points, steps, reps, json } => cmd_bench(&backend, points, steps, reps, json),
    }
}

fn load(f: &FileArgs) -> Result<Scan> {
    Scan::load(&f.file, &f.sets).map(warned)
}

/// Print the scan's plausibility warnings (stderr; the run goes on) and pass it on.
fn warned(scan: Scan) -> Scan {
    for w in &scan.warnings {
        eprintln!("warning: {}: {w}", scan.path.display());
    }
    scan
}

fn cmd_simulate(
    f: &FileArgs,
    json_out: bool,
    plot: Option<PathBuf>,
    trace_csv: Option<PathBuf>,
    extra_cycles: &[String],
    image_scale: f32,
) -> Result<()> {
    let scan = warned(Scan::load_nominal(&f.file, &f.sets, extra_cycles)?);
    let cfg = scan.nominal.resolve().map_err(|e| Error::Invalid { path: f.file.clone(), message: e.to_string() })?;
    let cycle_metrics = crate::scan::evaluate::cycles_at(&scan, &cfg);
    let out = if !scan.cycles.is_empty() {
        // With cycles, the files are the cycles' traces, each traced once.
        if plot.is_some() || trace_csv.is_some() {
            let rows = traces::cycle_traces(&scan, &cfg);
            if let Some(p) = &trace_csv {
                traces::write_cycle_trace_csv(&cfg, &rows, p)?;
            }
            if let Some(p) = &plot {
                traces::ensure_parent(p)?;
                let cv = crate::plot::cycle::render(&scan.name, &rows, cfg.energy.circuit);
                traces::save_figure(&cv, p, image_scale)?;
            }
        }
        simulate(&cfg, &scan.settings, StopRule::RunToEnd)
    } else if plot.is_some() || trace_csv.is_some() {
        for p in plot.iter().chain(&trace_csv) {
            traces::ensure_parent(p)?;
        }
        let (out, trace) = traces::run_trace(&scan, &cfg, &f.file)?;
        if let Some(p) = &trace_csv {
            traces::write_trace_csv(&trace, p)?;
        }
        if let Some(p) = &plot {
            let m = Metrics::new(&cfg, &out);
            traces::save_figure(&crate::plot::trace::render(&scan.name, &m, &trace), p, image_scale)?;
        }
        out
    } else {
        simulate(&cfg, &scan.settings, StopRule::RunToEnd)
    };
    let m = Metrics::new(&cfg, &out).with_cycles(&cycle_metrics);
    if json_out {
        print_json(&crate::scan::api::simulate_json(&scan, &m));
    } else {
        println!(
            "{} — nominal vehicle ({:?}, dt {} s, t_end {} s)",
            scan.name, scan.settings.integrator, scan.settings.dt_s, scan.settings.t_end_s
        );
        print!("{}", metrics_table(&scan, &m, Some(&cfg)));
    }
    Ok(())
}

fn cmd_optimize(f: &FileArgs, objective: &str, start: Option<Vec<f64>>, json_out: bool) -> Result<()> {
    let scan = load(f)?;
    let (k, o) = crate::scan::api::optimize(&scan, objective, start)?;
    if json_out {
        print_json(&crate::scan::api::optimum_json(&scan, k, &o));
    } else {
        let obj = &scan.objectives[k].objective;
        println!("{} — objective {objective}: J = {}", scan.name, obj.formula(&scan.metric_names));
        // Keys in name order, as `scan` prints them.
        let mut xs: Vec<(&str, f64)> = scan.design_vars.iter().zip(&o.x).map(|(d, x)| (d.path.name(), *x)).collect();
        xs.sort_by(|a, b| a.0.cmp(b.0));
        let xs: Vec<String> = xs.iter().map(|(n, x)| format!("{n} = {x:.4}")).collect();
        println!("  optimum     {}", xs.join(", "));
        println!("  J           {}", fmt_objective(o.objective, obj, &scan.metric_names));
        for (j, b) in &o.on_bound {
            let d = &scan.design_vars[*j];
            let v = if *b == "min" { d.min } else { d.max };
            println!("  on bound    {} at its {b} {v} (the optimum may lie beyond the design box)", d.path.name());
        }
        let key = crate::scan::summary::key_metrics(&scan, obj, |id| o.metrics.value(id));
        println!("  found       {}", key.join(", "));
        if !obj.constraints().is_empty() {
            if obj.feasible(&o.metrics, &scan.settings) {
                println!("  feasible    every constraint holds at the optimum");
            } else {
                println!("  infeasible  a constraint term is violated at the optimum");
            }
        }
        println!(
            "  search      {} iterations, {} evaluations, {}",
            o.iterations,
            o.evaluations,
            o.termination.as_str()
        );
        let paths: Vec<_> = scan.design_vars.iter().map(|v| v.path).collect();
        let cfg = scan.design_at(&paths, &o.x).resolve().ok();
        print!("{}", metrics_table(&scan, &o.metrics, cfg.as_ref()));
    }
    Ok(())
}

fn cmd_validate(f: &FileArgs, json_out: bool) -> Result<()> {
    let scan = load(f)?;
    let cfg = scan.nominal.resolve().map_err(|e| Error::Invalid { path: f.file.clone(), message: e.to_string() })?;
    let r = resolved(&scan, &cfg);
    if json_out {
        print_json(&r);
        return Ok(());
    }
    println!("{}: ok — {}", f.file.display(), scan.name);
    let table = |title: &str, rows: &[crate::scan::inputs::Quantity]| {
        println!("  {title}");
        for (n, x, u, alt) in rows {
            let alt = if alt.is_empty() { String::new() } else { format!("  ({alt})") };
            println!("    {n:<36} {:>12} {u}{alt}", fmt_si(*x));
        }
    };
    for (title, rows) in r.sections() {
        table(title, rows);
    }
    println!(
        "  speed cap v_cap {:.2} m/s ({:.1} km/h), set by the {}",
        r.speed_cap_m_s,
        r.speed_cap_m_s * 3.6,
        r.speed_cap_set_by
    );
    println!(
        "  simulation: {:?}, dt {} s, t_end {} s ({} steps), events {:?}",
        scan.settings.integrator,
        scan.settings.dt_s,
        scan.settings.t_end_s,
        scan.settings.n_steps(),
        scan.settings.events
    );
    for c in &r.cycles {
        println!("  cycle {c}");
    }
    for d in &scan.design_vars {
        println!("  design variable {} in [{}, {}], start {}", d.path.name(), d.min, d.max, d.start);
    }
    for o in &scan.objectives {
        println!("  objective {}: {}", o.objective.name, o.objective.formula(&scan.metric_names));
    }
    if let Some(g) = &scan.grid {
        let axes: Vec<String> =
            g.axes.iter().map(|a| format!("{} [{}, {}] x {}", a.path.name(), a.min, a.max, a.points)).collect();
        println!("  grid: {}", axes.join(" by "));
    }
    if !r.defaults_applied.is_empty() {
        let d: Vec<String> = r.defaults_applied.iter().map(|(k, v)| format!("{k} = {v}")).collect();
        println!("  defaults applied: {}", d.join(", "));
    }
    Ok(())
}

/// Options of `scan` beyond the file, the folder and the backend.
struct ScanOpts {
    full: bool,
    starts: Option<usize>,
    json_out: bool,
    image_scale: f32,
    shard: Option<String>,
    csv: bool,
}

fn set_starts(scan: &mut Scan, starts: Option<usize>) -> Result<()> {
    let grid = scan.grid_spec_mut()?;
    if let Some(k) = starts {
        if k > 100 {
            return Err(Error::Argument {
                arg: format!("--starts {k}"),
                message: "at most 100 starts per objective".into(),
            });
        }
        grid.starts = k;
    }
    Ok(())
}

fn cmd_scan(f: &FileArgs, out: Option<PathBuf>, b: &BackendArgs, o: ScanOpts) -> Result<()> {
    let t0 = std::time::Instant::now();
    let src = crate::scan::ScanSource::read(&f.file, &f.sets)?;
    let mut scan = warned(Scan::from_source(&src)?);
    set_starts(&mut scan, o.starts)?;
    let shard = match &o.shard {
        Some(s) => Some(crate::scan::shard::Shard::parse(s)?),
        None => crate::scan::shard::Shard::from_env(|k| std::env::var(k).ok())?,
    };
    warn_ignored_adapter(b);
    let (backend, notice) = select(b.backend.into(), b.adapter.as_deref())?;
    if let Some(n) = &notice {
        eprintln!("{n}");
    }
    let out = out.unwrap_or_else(|| crate::scan::outputs::default_out_dir(&scan));
    if let Some(sh) = shard {
        let _lock = crate::io::share_output(&out)?;
        crate::io::mark_output_folder(&out)?;
        let cells = scan.grid_spec()?.shape().cells();
        let r = sh.range(cells);
        match crate::scan::shard::run_shard(&scan, &src, &backend, sh, &out, o.full)? {
            Some(_) => println!(
                "{}: shard {} of {}, cells {}..{} of {cells}, written to {}",
                scan.name,
                sh.index,
                sh.count,
                r.start,
                r.end,
                crate::scan::shard::parts_dir(&out).join(format!("{}.parquet", sh.file_stem())).display()
            ),
            None => println!(
                "{}: shard {} of {} is already there and verifies; kept (cells {}..{})",
                scan.name, sh.index, sh.count, r.start, r.end
            ),
        }
        return Ok(());
    }
    let opts = RunOptions {
        backend: &backend,
        notice: notice.as_deref(),
        full: o.full,
        outputs: OutputOptions { image_scale: o.image_scale, write_csv: o.csv },
        streaming: Default::default(),
        t0,
    };
    let summary = crate::scan::pipeline::run_scan(&scan, &opts, &out)?;
    let json_out = o.json_out;
    if json_out {
        println!("{}", summary.to_json());
    } else {
        print!("{}", scan_table(&scan, &summary, &backend));
        println!("  outputs in {}", out.display());
    }
    Ok(())
}

fn cmd_merge(dir: &std::path::Path, starts: Option<usize>, json_out: bool, image_scale: f32, csv: bool) -> Result<()> {
    let t0 = std::time::Instant::now();
    let manifests = crate::scan::shard::check_parts(dir)?;
    let m = &manifests[0];
    let mut scan = crate::scan::shard::scan_of(m, dir)?;
    set_starts(&mut scan, starts)?;
    let set = crate::io::OutputSet::prepare(dir)?;
    let parts = crate::scan::shard::parts_dir(dir);
    let carry: Vec<(PathBuf, String)> = manifests
        .iter()
        .flat_map(|m| {
            let stem = m.part_file.trim_end_matches(".parquet").to_string();
            [format!("{stem}.parquet"), format!("{stem}.json")]
        })
        .map(|f| (parts.join(&f), format!("parts/{f}")))
        .collect();
    let notice = format!("merged from {} parts, evaluated on {}", manifests.len(), m.backend);
    let backend = crate::sim::select::Backend::Cpu;
    let opts = RunOptions {
        backend: &backend,
        notice: Some(&notice),
        full: false,
        outputs: OutputOptions { image_scale, write_csv: csv },
        streaming: Default::default(),
        t0,
    };
    let summary = crate::scan::pipeline::merge_parts(&scan, dir, &manifests, &opts, set, &carry)?;
    if json_out {
        println!("{}", summary.to_json());
    } else {
        println!("{notice}");
        print!("{}", scan_table(&scan, &summary, &backend));
        println!("  outputs in {}", dir.display());
    }
    Ok(())
}

fn cmd_motor_map(f: &FileArgs, extra_cycles: &[String], out: &std::path::Path, image_scale: f32) -> Result<()> {
    let scan = warned(Scan::load_with_cycles(&f.file, &f.sets, extra_cycles)?);
    traces::ensure_parent(out)?;
    // With two motors, motor 1's map beside the given path.
    let two = scan.nominal.inputs.has_section("motors[1]");
    for k in 0..if two { 2 } else { 1 } {
        let map = crate::scan::motor_map::motor_map_of(&scan, k)?;
        let path = traces::motor_map_path(out, k);
        traces::save_figure(&crate::plot::heatmap::render(&map.spec).0, &path, image_scale)?;
        let which = if two { format!("motor {k} map") } else { "motor map".into() };
        println!("{}: {which} written to {}", scan.name, path.display());
        for l in &map.legend {
            println!("  {l}");
        }
    }
    Ok(())
}

fn cmd_compare(
    f: &FileArgs,
    variants: &[String],
    cycles: &[String],
    plot: Option<&std::path::Path>,
    image_scale: f32,
) -> Result<()> {
    use crate::scan::compare;
    let runs = compare::compare(&f.file, &f.sets, variants, cycles)?;
    print!("{}", compare::table(&runs));
    if let Some(p) = plot {
        traces::ensure_parent(p)?;
        traces::save_figure(&crate::plot::lines::render(&compare::plot(&runs)).0, p, image_scale)?;
        println!("  plot written to {}", p.display());
    }
    Ok(())
}

fn cmd_fronts(
    dirs: &[PathBuf],
    pair: &str,
    subject_to: Option<&str>,
    out: Option<&std::path::Path>,
    image_scale: f32,
) -> Result<()> {
    use crate::scan::fronts;
    let (a, b) = fronts::parse_pair(pair)?;
    let (plot, read) = fronts::overlay(dirs, &a, &b, subject_to)?;
    let out = out.map_or_else(|| traces::fronts_path(&a, &b, subject_to), std::path::Path::to_path_buf);
    traces::ensure_parent(&out)?;
    traces::save_figure(&crate::plot::scatter::render(&plot), &out, image_scale)?;
    println!("fronts of {a} vs {b} written to {}", out.display());
    for f in &read {
        println!("  {}: {} points", f.label, f.points.len());
    }
    Ok(())
}

fn cmd_devices() -> Result<()> {
    let list = crate::sim::gpu::adapters();
    if list.is_empty() {
        println!("no GPU adapters found (the CPU lockstep backend is always available)");
    }
    for a in list {
        println!("{}\t{}\t{}\t{}", a.name, a.device_type, a.backend, a.driver);
    }
    Ok(())
}

/// The Mini file, embedded: the vehicle of the reference workload.
const REFERENCE_SCAN: &str = include_str!("../scans/mini-cooper-se.toml");

fn cmd_bench(b: &BackendArgs, points: usize, steps: u32, reps: usize, json_out: bool) -> Result<()> {
    if points < 2 || steps == 0 {
        return Err(Error::Argument {
            arg: "--points/--steps".into(),
            message: "need at least 2 points and 1 step".into(),
        });
    }
    if reps == 0 {
        return Err(Error::Argument { arg: "--reps 0".into(), message: "need at least 1 repetition".into() });
    }
    let cells = points.checked_mul(points).filter(|&c| c <= crate::scan::validate::grid::MAX_CELLS);
    let Some(cells) = cells else {
        return Err(Error::TooLarge(format!(
            "--points {points}: {points} x {points} cells is more than the {} a grid may have",
            crate::scan::validate::grid::MAX_CELLS
        )));
    };
    crate::bench::check_memory(cells)?;
    let scan = Scan::from_text(std::path::Path::new("scans/mini-cooper-se.toml (embedded)"), REFERENCE_SCAN, &[])?;
    warn_ignored_adapter(b);
    let (backends, notice) = select_for(Purpose::Bench, b.backend.into(), b.adapter.as_deref())?;
    if let Some(n) = notice {
        eprintln!("{n}");
    }
    let mut figs = Vec::new();
    for backend in &backends {
        figs.push(crate::bench::bench_backend(backend, &scan, points, steps, reps)?);
        if matches!(backend, Backend::Cpu) {
            figs.push(crate::bench::bench_scalar(&scan, points, steps, reps, 32768));
        }
        figs.push(crate::bench::bench_cycle(backend, &scan, points, reps)?);
    }
    if json_out {
        #[derive(Serialize)]
        struct Figure<'a> {
            config_steps_per_s: f64,
            wall_s: f64,
            configs: usize,
            steps: u32,
            detail: &'a str,
            #[serde(skip_serializing_if = "Option::is_none")]
            kernel_s: Option<f64>,
            #[serde(skip_serializing_if = "Option::is_none")]
            kernel_config_steps_per_s: Option<f64>,
        }
        let o: std::collections::BTreeMap<&str, Figure> = figs
            .iter()
            .map(|f| {
                (
                    f.backend.as_str(),
                    Figure {
                        config_steps_per_s: f.config_steps_per_s,
                        wall_s: f.wall_s,
                        configs: f.configs,
                        steps: f.steps,
                        detail: &f.detail,
                        kernel_s: f.kernel_s,
                        kernel_config_steps_per_s: f.kernel_config_steps_per_s,
                    },
                )
            })
            .collect();
        print_json(&o);
    } else {
        println!(
            "reference workload: {points} x {points} cells, {steps} Euler steps each, no early exit (median of {reps}); cycle workload: the same cells over WLTC 3b (1800 intervals)"
        );
        for f in &figs {
            let unit = if f.backend.ends_with("-cycle") { "config-intervals/s" } else { "config-steps/s" };
            println!(
                "  {:<10} {:>10.3e} {unit:<18}  {:>8.3} s for {} configs  [{}]",
                f.backend, f.config_steps_per_s, f.wall_s, f.configs, f.detail
            );
            if let (Some(k), Some(r)) = (f.kernel_s, f.kernel_config_steps_per_s) {
                println!("  {:<10} {r:>10.3e} {unit:<18}  {k:>8.3} s in dispatches alone (the kernel's rate)", "");
            }
        }
    }
    Ok(())
}
