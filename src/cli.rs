//! Command-line interface: clap definitions and one function per command. Raw flags are
//! parsed here, then validated into library types; the library does the work.

use std::fmt::Write as _;
use std::path::PathBuf;

use clap::{Parser, Subcommand};
use serde_json::{Value, json};

use crate::error::{Error, Result};
use crate::metrics::{MetricId, Metrics};
use crate::model::params::ParamPath;
use crate::scan::output::metrics_json;
use crate::scan::{Optimum, Scan};
use crate::sim::{StopRule, simulate};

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

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate the file's nominal vehicle once.
    Simulate {
        #[command(flatten)]
        file: FileArgs,
        /// Print the SPEC §9 keys as JSON (SI units).
        #[arg(long)]
        json: bool,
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
    },
}

/// Run a parsed command; the caller maps errors to exit codes.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Simulate { file, json } => cmd_simulate(&file, json),
        Command::Optimize { file, objective, start, json } => cmd_optimize(&file, &objective, start, json),
        Command::Validate { file } => cmd_validate(&file),
    }
}

fn load(f: &FileArgs) -> Result<Scan> {
    Scan::load(&f.file, &f.sets)
}

fn kmh(v_m_s: f64) -> f64 {
    v_m_s * 3.6
}

fn fmt_time(t: Option<f64>) -> String {
    t.map_or("not reached".to_string(), |t| format!("{t:.3} s"))
}

/// A short human table of one configuration's metrics.
pub fn metrics_table(scan: &Scan, m: &Metrics) -> String {
    let mut s = String::new();
    let names = &scan.metric_names;
    let _ = writeln!(
        s,
        "  design      i = {:.4}, M_max = {:.1} Nm, P_N = {:.1} kW, M_mu = {:.2} Nm",
        m.gear_ratio,
        m.max_torque_nm,
        m.p_n_w / 1000.0,
        m.friction_torque_nm
    );
    let _ = writeln!(
        s,
        "  masses      m1 = {:.2} kg, m2 = {:.1} kg, m3 = {:.1} kg, m = {:.2} kg",
        m.m1_kg, m.m2_kg, m.m3_kg, m.m_total_kg
    );
    let _ = writeln!(s, "  0-100 km/h  {}", fmt_time(m.speed_time_s[0]));
    let vq = m.distance_speed_m_s[0]
        .map_or(String::new(), |v| format!(" @ {:.1} km/h ({:.1} mph)", kmh(v), v / crate::model::MPH_M_S));
    let _ = writeln!(s, "  1/4 mile    {}{vq}", fmt_time(m.distance_time_s[0]));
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
        "  top speed   {:.1} km/h ({:.2} m/s, {}-limited)",
        kmh(m.vmax_m_s),
        m.vmax_m_s,
        m.vmax_limited_by.as_str()
    );
    let _ = writeln!(s, "  v({:.0} s)    {:.1} km/h ({:.2} m/s)", scan.settings.t_end_s, kmh(m.v_end_m_s), m.v_end_m_s);
    s
}

fn cmd_simulate(f: &FileArgs, json_out: bool) -> Result<()> {
    let scan = load(f)?;
    let cfg = scan.nominal.resolve().map_err(|e| Error::Invalid { path: f.file.clone(), message: e.to_string() })?;
    let out = simulate(&cfg, &scan.settings, StopRule::RunToEnd);
    let m = Metrics::new(&cfg, &out);
    if json_out {
        let mut o = metrics_json(&m, &scan.metric_names);
        o.insert("scan".into(), json!(scan.name));
        println!("{}", serde_json::to_string_pretty(&Value::Object(o)).expect("json"));
    } else {
        println!(
            "{} — nominal vehicle ({:?}, dt {} s, t_end {} s)",
            scan.name, scan.settings.integrator, scan.settings.dt_s, scan.settings.t_end_s
        );
        print!("{}", metrics_table(&scan, &m));
    }
    Ok(())
}

/// `optimize --json` object (SPEC §9): metrics at the optimum plus the search's record.
pub fn optimum_json(scan: &Scan, o: &Optimum) -> serde_json::Map<String, Value> {
    let mut x = serde_json::Map::new();
    let mut start = serde_json::Map::new();
    for (j, d) in scan.design_vars.iter().enumerate() {
        x.insert(d.path.name().into(), json!(o.x[j]));
        start.insert(d.path.name().into(), json!(o.start[j]));
    }
    let mut r = metrics_json(&o.metrics, &scan.metric_names);
    r.insert("x".into(), Value::Object(x));
    r.insert("start".into(), Value::Object(start));
    r.insert("objective".into(), json!(o.objective));
    r.insert("iterations".into(), json!(o.iterations));
    r.insert("evaluations".into(), json!(o.evaluations));
    r.insert("termination".into(), json!(o.termination.as_str()));
    r.insert("metrics".into(), Value::Object(metrics_json(&o.metrics, &scan.metric_names)));
    r
}

fn cmd_optimize(f: &FileArgs, objective: &str, start: Option<Vec<f64>>, json_out: bool) -> Result<()> {
    let scan = load(f)?;
    let k = scan.objective_index(objective)?;
    if scan.design_vars.is_empty() {
        return Err(Error::Invalid {
            path: f.file.clone(),
            message: "design: no design variables to optimise ([[design]])".into(),
        });
    }
    let start = match start {
        Some(s) => {
            scan.check_start(&s)?;
            s
        }
        None => scan.design_vars.iter().map(|d| d.start).collect(),
    };
    let o = scan.optimize(k, &start);
    if json_out {
        let mut r = optimum_json(&scan, &o);
        r.insert("objective_name".into(), json!(objective));
        println!("{}", serde_json::to_string_pretty(&Value::Object(r)).expect("json"));
    } else {
        let obj = &scan.objectives[k].objective;
        println!("{} — objective {objective}: J = {}", scan.name, obj.formula(&scan.metric_names));
        let xs: Vec<String> =
            scan.design_vars.iter().zip(&o.x).map(|(d, x)| format!("{} = {x:.4}", d.path.name())).collect();
        println!("  optimum     {}", xs.join(", "));
        println!("  J           {:.6e}", o.objective);
        println!(
            "  search      {} iterations, {} evaluations, {}",
            o.iterations,
            o.evaluations,
            o.termination.as_str()
        );
        print!("{}", metrics_table(&scan, &o.metrics));
    }
    Ok(())
}

fn cmd_validate(f: &FileArgs) -> Result<()> {
    let scan = load(f)?;
    let cfg = scan.nominal.resolve().map_err(|e| Error::Invalid { path: f.file.clone(), message: e.to_string() })?;
    println!("{}: ok — {}", f.file.display(), scan.name);
    println!(
        "  nominal: i = {}, P_N = {:.1} kW, m = {:.2} kg, v_cap = {:.2} m/s",
        cfg.gear_ratio,
        cfg.p_n_w / 1000.0,
        cfg.m_total_kg,
        cfg.speed_cap_m_s()
    );
    println!(
        "  simulation: {:?}, dt {} s, t_end {} s ({} steps), events {:?}",
        scan.settings.integrator,
        scan.settings.dt_s,
        scan.settings.t_end_s,
        scan.settings.n_steps(),
        scan.settings.events
    );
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
    let _ = ParamPath::all_names();
    Ok(())
}
