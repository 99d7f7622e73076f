//! Command-line interface: clap definitions and one function per command. Raw flags are
//! parsed here, then validated into library types; the library does the work.

use std::fmt::Write as _;
use std::path::PathBuf;

use clap::{Parser, Subcommand};
use serde::Serialize;

use crate::error::{Error, Result};
use crate::io::write_atomic_with;
use crate::metrics::{MetricId, Metrics};
use crate::scan::Scan;
use crate::scan::inputs::{fmt_si, resolved};
use crate::scan::outputs::OutputOptions;
use crate::scan::pipeline::RunOptions;
use crate::scan::summary::ScanSummary;
use crate::sim::select::{Backend, BackendChoice, Purpose, select, select_for};
use crate::sim::{StopRule, simulate, simulate_trace};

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

/// Write a single figure: SVG where the name ends in `.svg`, otherwise PNG at `scale`.
fn save_figure(cv: &crate::plot::Canvas, path: &std::path::Path, scale: f32) -> Result<()> {
    if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("svg")) {
        cv.save_svg(path, scale)
    } else {
        cv.save_png(path, scale).map(|_| ())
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

fn kmh(v_m_s: f64) -> f64 {
    v_m_s * 3.6
}

fn fmt_time(t: Option<f64>) -> String {
    t.map_or("not reached".to_string(), |t| format!("{t:.3} s"))
}

/// A short human table of one configuration's metrics.
/// `cfg`, where given, is the configuration of `m`: with two motors, each is shown.
pub fn metrics_table(scan: &Scan, m: &Metrics, cfg: Option<&crate::model::Config>) -> String {
    let mut s = String::new();
    let names = &scan.metric_names;
    match cfg.and_then(|c| c.motors.as_ref().map(|k| (c, k))) {
        Some((c, k)) => {
            let kind = |j: usize| scan.nominal.inputs.text(crate::model::params::MOTORS[j].kind).unwrap_or("");
            let clutch = |j: usize| if k.disconnect[j] { ", disconnects when idle" } else { "" };
            // A gearbox's ratios, first gear first.
            let ratio_text = |r: &[f64]| {
                if r.len() == 1 {
                    format!("i = {:.4}", r[0])
                } else {
                    let list: Vec<String> = r.iter().map(|i| crate::scan::inputs::fmt_clean(*i)).collect();
                    format!("gears {}", list.join(" / "))
                }
            };
            let mut line = |j: usize, ratios: &[f64], curve: &crate::model::Curve, p_n_w: f64, friction: f64| {
                let _ = writeln!(
                    s,
                    "  motor {j}     {} axle, {}: {}, M_max = {:.1} Nm, P_N = {:.1} kW, M_mu = {friction:.2} Nm{}",
                    k.axles[j].as_str(),
                    kind(j),
                    ratio_text(ratios),
                    curve.peak_torque_nm(),
                    p_n_w / 1000.0,
                    clutch(j)
                );
            };
            line(0, &c.gear_ratios, &c.curve, c.p_n_w, c.friction_torque_nm);
            if let Some(b) = &k.second {
                line(1, &b.gear_ratios, &b.curve, b.p_n_w, b.friction_torque_nm);
                if c.has_two_motor_gearbox() {
                    let shift = m
                        .shift_speed_m_s
                        .map_or("no upshift".to_string(), |v| format!("first upshift at {:.1} km/h", kmh(v)));
                    let _ = writeln!(s, "  gearboxes   {shift} (either motor)");
                }
                let _ = writeln!(s, "  power       {:.1} kW from both motors", m.p_n_w / 1000.0);
            }
        }
        None => {
            let _ = writeln!(
                s,
                "  design      i = {:.4}, M_max = {:.1} Nm, P_N = {:.1} kW, M_mu = {:.2} Nm",
                m.gear_ratio,
                m.max_torque_nm,
                m.p_n_w / 1000.0,
                m.friction_torque_nm
            );
        }
    }
    let _ = writeln!(
        s,
        "  masses      m1 = {:.2} kg, m2 = {:.1} kg, m3 = {:.1} kg, m = {:.2} kg",
        m.m1_kg, m.m2_kg, m.m3_kg, m.m_total_kg
    );
    let ratios = scan.nominal.gear_ratios().filter(|r| r.len() > 1);
    if let Some(r) = ratios {
        let list: Vec<String> = r.iter().map(|i| crate::scan::inputs::fmt_clean(*i)).collect();
        let shift =
            m.shift_speed_m_s.map_or("no upshift".to_string(), |v| format!("first upshift at {:.1} km/h", kmh(v)));
        let _ = writeln!(s, "  gearbox     ratios {} ({shift})", list.join(" / "));
    }
    let _ = writeln!(s, "  0-100 km/h  {}", fmt_time(m.speed_time_s[0]));
    // mph beside km/h only where the file asks for a US metric (a target named in mph).
    let us = names.names().iter().any(|n| n.contains("mph"));
    let vq = m.distance_speed_m_s[0].map_or(String::new(), |v| {
        if us {
            format!(" @ {:.1} km/h ({:.1} mph)", kmh(v), v / crate::model::MPH_M_S)
        } else {
            format!(" @ {:.1} km/h", kmh(v))
        }
    });
    let _ = writeln!(s, "  1/4 mile    {}{vq}", fmt_time(m.distance_time_s[0]));
    if let Some(id) = names.find("t80_120_s") {
        let _ = writeln!(s, "  80-120 km/h {}", fmt_time(m.value(id)));
    }
    for (n, id, _) in &names.entries {
        match id {
            MetricId::SpeedTime(j) if *j > 0 => {
                let _ = writeln!(s, "  {n:<11} {}", fmt_time(m.speed_time_s[*j]));
            }
            MetricId::DistanceTime(j) if *j > 0 => {
                let _ = writeln!(s, "  {n:<11} {}", fmt_time(m.distance_time_s[*j]));
            }
            _ => {}
        }
    }
    let _ = writeln!(
        s,
        "  top speed   {:.1} km/h ({:.2} m/s, set by the {})",
        kmh(m.vmax_m_s),
        m.vmax_m_s,
        match m.vmax_limited_by {
            crate::model::TopSpeedLimit::Power => "power (drag balances the motor)",
            crate::model::TopSpeedLimit::Speed => "motor's speed limit",
            crate::model::TopSpeedLimit::Limiter => "top-speed limiter",
            crate::model::TopSpeedLimit::Battery => "battery's power limit",
        }
    );
    let grade = |g: Option<f64>| g.map_or("-".to_string(), |g| format!("{g:.1} %"));
    let _ = writeln!(
        s,
        "  max grade   {} from standstill, {} at 100 km/h",
        grade(m.max_grade_percent),
        grade(m.max_grade_100kmh_percent)
    );
    if let Some(v) = m.vmax_continuous_m_s {
        let _ = writeln!(s, "  sustained   {:.1} km/h on the continuous rating", kmh(v));
    }
    if names.find("battery_limited_from_m_s").is_some() {
        let _ = match m.battery_limited_from_m_s {
            Some(v) => writeln!(s, "  battery     limits the torque from {:.1} km/h", kmh(v)),
            None => writeln!(s, "  battery     never limits the torque"),
        };
    }
    let _ = writeln!(s, "  v({:.0} s)    {:.1} km/h ({:.2} m/s)", scan.settings.t_end_s, kmh(m.v_end_m_s), m.v_end_m_s);
    for (n, id, _) in &names.entries {
        if matches!(id, MetricId::EpaCombinedWall { .. } | MetricId::EpaLabelRange { .. })
            && let Some(x) = m.value(*id)
        {
            let unit = if n.ends_with("range_km") { "km" } else { "Wh/km at the wall" };
            let _ = writeln!(s, "  {n:<11} {x:.1} {unit} (EPA label: 55 % UDDS, 45 % HWFET, adjusted by 0.7)");
        }
    }
    for (spec, c) in scan.cycles.iter().zip(m.cycles.iter().flatten()) {
        let range = match (c.range_km, c.range_estimate_km) {
            (Some(r), Some(e)) => format!(", range {r:.0} km to reserve (usable / consumption {e:.0} km)"),
            (None, Some(e)) => format!(", range: none within the range run (usable / consumption {e:.0} km)"),
            _ => String::new(),
        };
        let _ = writeln!(
            s,
            "  {:<11} {:.1} Wh/km ({:.1} kWh/100 km), {:.3} kWh over {:.2} km, regen {:.3} kWh, missed {:.0} s{range}",
            spec.name,
            c.wh_per_km,
            c.wh_per_km / 10.0,
            c.wh / 1000.0,
            spec.distance_m / 1000.0,
            c.regen_wh / 1000.0,
            c.miss_s
        );
        let _ = writeln!(s, "  {:<11} at the wall {:.1} Wh/km (charger included)", "", c.wall_wh_per_km);
        if let (Some(i), Some(v)) = (c.peak_current_a, c.min_voltage_v) {
            let _ = writeln!(s, "  {:<11} battery: peak current {i:.0} A, lowest terminal voltage {v:.1} V", "");
        }
        if ratios.is_some() {
            let shares: Vec<String> = c
                .gear_share
                .iter()
                .take(ratios.map_or(1, |r| r.len()))
                .enumerate()
                .map(|(k, x)| format!("gear {} {:.1} %", k + 1, 100.0 * x))
                .collect();
            let _ = writeln!(s, "  {:<11} distance by gear: {}", "", shares.join(", "));
        }
        if m.motor1.is_some() {
            let _ = writeln!(
                s,
                "  {:<11} front axle {:.1} % of the traction energy (least-power split)",
                "",
                100.0 * c.front_share
            );
        }
    }
    s
}

/// A single-file output (`--plot`, `--trace-csv`, `--out map.png`) may name a folder that
/// does not exist yet: create it.
fn ensure_parent(p: &std::path::Path) -> Result<()> {
    match p.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => std::fs::create_dir_all(dir).map_err(|e| Error::Write { path: p.to_path_buf(), source: e }),
        None => Ok(()),
    }
}

/// `simulate --cycle ... --trace-csv`: one row per interval of each cycle.
fn write_cycle_trace_csv(scan: &Scan, cfg: &crate::model::Config, p: &std::path::Path) -> Result<()> {
    ensure_parent(p)?;
    let cc = crate::model::energy::CycleCoeffs::new(cfg);
    let rows: Vec<_> = scan
        .cycles
        .iter()
        .map(|spec| {
            let r = crate::sim::cycle::cycle_trace(cfg, &cc, &spec.intervals, spec.trace.has_grade());
            (spec, r)
        })
        .collect();
    let soc = cfg.energy.usable_j.is_some();
    let circuit = cfg.energy.circuit;
    let two = cfg.second().is_some();
    write_atomic_with(p, |w| {
        writeln!(
            w,
            "cycle,t_start_s,dt_s,speed_m_s,accel_m_s2,torque_nm,motor_speed_rad_s,loss_w,battery_w,energy_wh,missed{}{}{}{}",
            match (two, cfg.gear_states() > 1) {
                (false, true) => ",gear",
                (true, true) => ",gear,motor1_gear",
                _ => "",
            },
            if soc { ",soc" } else { "" },
            if circuit { ",current_a,terminal_voltage_v" } else { "" },
            if two { ",motor1_torque_nm,motor1_speed_rad_s,front_traction_j" } else { "" },
        )?;
        for (spec, r) in &rows {
            let mut t = 0.0;
            for row in r {
                let (iv, o) = (&row.iv, &row.out);
                // Two motors: the gear pair (motor 0's major), each motor's gear from 1.
                let [_, nb] = cfg.motor_gears();
                let gear = match (two, cfg.gear_states() > 1) {
                    (false, true) => format!(",{}", row.gear + 1),
                    (true, true) => format!(",{},{}", row.gear / nb + 1, row.gear % nb + 1),
                    _ => String::new(),
                };
                let soc = row.soc.map_or(String::new(), |s| format!(",{s}"));
                let circuit = if circuit { format!(",{},{}", o.current_a, o.voltage_v) } else { String::new() };
                let second = if two {
                    format!(",{},{},{}", o.torque_b_nm, o.motor_speed_b_rad_s, o.front_traction_j)
                } else {
                    String::new()
                };
                writeln!(
                    w,
                    "{},{t},{},{},{},{},{},{},{},{},{}{gear}{soc}{circuit}{second}",
                    spec.name,
                    iv.dt_s,
                    iv.v_mean_m_s,
                    iv.accel_m_s2,
                    o.torque_nm,
                    o.motor_speed_rad_s,
                    o.loss_w,
                    o.battery_w,
                    row.energy_j / 3600.0,
                    o.missed as u8
                )?;
                t += iv.dt_s;
            }
        }
        Ok(())
    })
}

/// Longest trace `simulate --plot/--trace-csv` records (8e7 steps: 3 GB in memory, 13 min
/// of simulated time at the default 0.01 s step).
pub const MAX_TRACE_STEPS: u64 = 80_000_000;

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
    if let (Some(p), false) = (&trace_csv, scan.cycles.is_empty()) {
        write_cycle_trace_csv(&scan, &cfg, p)?;
    }
    if let (Some(p), false) = (&plot, scan.cycles.is_empty()) {
        ensure_parent(p)?;
        let cc = crate::model::energy::CycleCoeffs::new(&cfg);
        let rows: Vec<(String, Vec<_>)> = scan
            .cycles
            .iter()
            .map(|spec| {
                let r = crate::sim::cycle::cycle_trace(&cfg, &cc, &spec.intervals, spec.trace.has_grade());
                (spec.name.clone(), r)
            })
            .collect();
        save_figure(&crate::plot::cycle::render(&scan.name, &rows, cfg.energy.circuit), p, image_scale)?;
    }
    let trace_csv = trace_csv.filter(|_| scan.cycles.is_empty());
    let plot = plot.filter(|_| scan.cycles.is_empty());
    let out = if plot.is_some() || trace_csv.is_some() {
        // The trace is held in memory (one point per step): refuse one that is longer than
        // any plot or CSV can use, or that would not fit.
        let steps = scan.settings.n_steps() as u64;
        let need = (steps + 1) * std::mem::size_of::<crate::sim::TracePoint>() as u64;
        let avail = crate::scan::evaluate::available_memory_bytes();
        if steps > MAX_TRACE_STEPS || avail.is_some_and(|a| need > a / 10 * 8) {
            return Err(Error::TooLarge(format!(
                "{}: --plot/--trace-csv: a trace of {steps} steps (about {:.1} GiB) is more than the {MAX_TRACE_STEPS} steps a trace may have, or than this machine's memory; use a larger simulation.dt_s or a shorter t_end_s",
                f.file.display(),
                need as f64 / (1u64 << 30) as f64,
            )));
        }
        for p in plot.iter().chain(&trace_csv) {
            ensure_parent(p)?;
        }
        let (out, trace) = simulate_trace(&cfg, &scan.settings);
        if let Some(p) = &trace_csv {
            write_atomic_with(p, |w| {
                writeln!(w, "t_s,v_m_s,s_m,torque_nm,power_w")?;
                for q in &trace {
                    writeln!(w, "{},{},{},{},{}", q.t_s, q.v_m_s, q.s_m, q.torque_nm, q.power_w)?;
                }
                Ok(())
            })?;
        }
        if let Some(p) = &plot {
            let m = Metrics::new(&cfg, &out);
            save_figure(&crate::plot::trace::render(&scan.name, &m, &trace), p, image_scale)?;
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
        let mut d = scan.nominal.clone();
        for (v, x) in scan.design_vars.iter().zip(&o.x) {
            d.set(v.path, *x);
        }
        print!("{}", metrics_table(&scan, &o.metrics, d.resolve().ok().as_ref()));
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
    let table = |title: &str, rows: &[(String, f64, &'static str, String)]| {
        println!("  {title}");
        for (n, x, u, alt) in rows {
            let alt = if alt.is_empty() { String::new() } else { format!("  ({alt})") };
            println!("    {n:<36} {:>12} {u}{alt}", fmt_si(*x));
        }
    };
    table("vehicle", &r.vehicle);
    table("motor", &r.motor);
    // The battery matters to drive cycles, and to full throttle where it limits the power.
    if !scan.cycles.is_empty() || cfg_has_limit(&scan) {
        table("battery", &r.battery);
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

/// An objective's value for people: plain decimals (scientific only when very small or
/// large), with the unit of its leading linear term where it has one (`t100_s + penalties`
/// is in seconds).
pub fn fmt_objective(j: f64, o: &crate::objective::Objective, names: &crate::metrics::MetricNames) -> String {
    let a = j.abs();
    let num = if a != 0.0 && !(1e-3..1e7).contains(&a) {
        format!("{j:.3e}")
    } else if a >= 100.0 {
        format!("{j:.2}")
    } else {
        format!("{j:.4}")
    };
    let unit = o.unit(names);
    match unit {
        Some(u) => format!("{num} {u}"),
        None => num,
    }
}

/// The human summary of a scan: each objective's refined optimum (or why there is none).
pub fn scan_table(scan: &Scan, s: &ScanSummary, backend: &Backend) -> String {
    let spec_of = |name: &str| {
        scan.objectives.iter().find(|o| o.objective.name == name).expect("summary objectives are the scan's")
    };
    let mut t = String::new();
    let _ = writeln!(t, "{} — scan on {}", s.scan, backend.describe());
    let wd = s.objectives.keys().map(|k| k.len()).max().unwrap_or(10).max(10);
    for (name, o) in &s.objectives {
        let Some(best) = &o.best else {
            if o.cells_reaching_all_events == 0 {
                let _ = writeln!(
                    t,
                    "  {name:<wd$} no cell reaches every event the objective uses (see grid.csv); nothing refined"
                );
            } else {
                let _ = writeln!(
                    t,
                    "  {name:<wd$} J = {} at the best grid cell (not refined)",
                    fmt_objective(o.best_cell.objective, &spec_of(name).objective, &scan.metric_names)
                );
            }
            continue;
        };
        let x: Vec<String> = best.x.iter().map(|(k, v)| format!("{k} = {v:.4}")).collect();
        let mut notes: Vec<String> = best.on_bound.iter().map(|(k, b)| format!("{k} at its {b}")).collect();
        if !best.feasible {
            notes.push("infeasible".into());
        }
        let notes = if notes.is_empty() { String::new() } else { format!(" ({})", notes.join(", ")) };
        let obj = &spec_of(name).objective;
        let j = fmt_objective(best.objective, obj, &scan.metric_names);
        let _ = writeln!(t, "  {name:<wd$} J = {j} at {}{notes}", x.join(", "));
        // What the optimum is: the metrics its terms name, t100, consumption and range, and
        // whether its constraints hold.
        let value = |id| best.metrics.values.get(scan.metric_names.name_of(id)).and_then(|v| v.0);
        let key = crate::scan::summary::key_metrics(scan, obj, value);
        let verdict = match (obj.constraints().is_empty(), best.feasible) {
            (true, _) => "",
            (false, true) => "; every constraint holds",
            (false, false) => "; a constraint is violated",
        };
        let _ = writeln!(t, "  {:<wd$} {}{verdict}", "", key.join(", "));
    }
    t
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
    ensure_parent(out)?;
    // With two motors, motor 1's map beside the given path: `<stem>-motor1.<ext>`.
    let two = scan.nominal.inputs.has_section("motors[1]");
    for k in 0..if two { 2 } else { 1 } {
        let map = crate::scan::motor_map::motor_map_of(&scan, k)?;
        let path = if k == 0 {
            out.to_path_buf()
        } else {
            let stem = out.file_stem().map_or("motor-map".into(), |s| s.to_string_lossy().into_owned());
            let ext = out.extension().map_or("png".into(), |e| e.to_string_lossy().into_owned());
            out.with_file_name(format!("{stem}-motor1.{ext}"))
        };
        save_figure(&crate::plot::heatmap::render(&map.spec).0, &path, image_scale)?;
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
        ensure_parent(p)?;
        save_figure(&crate::plot::lines::render(&compare::plot(&runs)).0, p, image_scale)?;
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
    let out = out.map_or_else(
        || {
            PathBuf::from("out")
                .join(format!("{}.png", fronts::base(&a, &b, subject_to).replacen("pareto", "fronts", 1)))
        },
        std::path::Path::to_path_buf,
    );
    ensure_parent(&out)?;
    save_figure(&crate::plot::scatter::render(&plot), &out, image_scale)?;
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

/// Whether the nominal design has a battery discharge limit (which acts at full throttle).
fn cfg_has_limit(scan: &Scan) -> bool {
    scan.nominal.get(crate::model::params::ParamPath::BatteryDischargeMax).is_some()
}
