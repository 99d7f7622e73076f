//! Command-line interface: the flags (`args.rs`, clap) and the dispatch to one short
//! function per command, which calls the library and prints what it returns.

mod args;
mod stdout;

pub use args::{BackendArg, BackendArgs, Cli, Command, FigureArgs, FileArgs, OutputArgs};

use std::path::PathBuf;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::metrics::Metrics;
use crate::scan::Scan;
use crate::scan::inputs::resolved;
use crate::scan::outputs::OutputOptions;
use crate::scan::pipeline::RunOptions;
use crate::scan::tables::{metrics_table, scan_table};
use crate::scan::traces;
use crate::sim::select::{Purpose, select, select_for};
use crate::sim::{StopRule, simulate};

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
        Command::Scan { file, out, backend, full, outputs: o, shard } => {
            let opts = ScanOpts {
                full,
                starts: o.starts,
                json_out: o.json,
                image_scale: o.figure.scale()?,
                shard,
                csv: o.csv,
            };
            cmd_scan(&file, out, &backend, opts)
        }
        Command::Merge { dir, outputs: o } => cmd_merge(&dir, o.starts, o.json, o.figure.scale()?, o.csv),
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
        print!("{}", crate::scan::tables::optimum_text(&scan, k, &o));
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
    print!("{}", crate::scan::tables::validate_text(&scan, &r));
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

fn cmd_bench(b: &BackendArgs, points: usize, steps: u32, reps: usize, json_out: bool) -> Result<()> {
    crate::bench::check_workload(points, steps, reps)?;
    warn_ignored_adapter(b);
    let (backends, notice) = select_for(Purpose::Bench, b.backend.into(), b.adapter.as_deref())?;
    if let Some(n) = notice {
        eprintln!("{n}");
    }
    let figs = crate::bench::run_reference(&backends, points, steps, reps)?;
    if json_out {
        print_json(&crate::bench::figures_json(&figs));
    } else {
        print!("{}", crate::bench::figures_text(&figs, points, steps, reps));
    }
    Ok(())
}
