//! The single-file outputs of `simulate`, `motor-map` and `fronts`: a figure saved as PNG or
//! SVG by its name, the folder made for it, a run's trace (limited to what memory holds) and
//! the drive cycles' traces, each traced once whatever is written of it.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::io::write_atomic_with;
use crate::model::Config;
use crate::scan::Scan;
use crate::sim::TracePoint;
use crate::sim::cycle::TraceRow;

/// Write a single figure: SVG where the name ends in `.svg`, otherwise PNG at `scale`.
pub fn save_figure(cv: &crate::plot::Canvas, path: &std::path::Path, scale: f32) -> Result<()> {
    if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("svg")) {
        cv.save_svg(path, scale)
    } else {
        cv.save_png(path, scale).map(|_| ())
    }
}

/// A single-file output (`--plot`, `--trace-csv`, `--out map.png`) may name a folder that
/// does not exist yet: create it.
pub fn ensure_parent(p: &std::path::Path) -> Result<()> {
    match p.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => std::fs::create_dir_all(dir).map_err(|e| Error::Write { path: p.to_path_buf(), source: e }),
        None => Ok(()),
    }
}

/// Each drive cycle of the scan traced once at `cfg`: `(cycle name, one row per interval)`,
/// for the trace CSV and the cycle plot alike.
pub fn cycle_traces(scan: &Scan, cfg: &Config) -> Vec<(String, Vec<TraceRow>)> {
    let cc = crate::model::energy::CycleCoeffs::new(cfg);
    scan.cycles
        .iter()
        .map(|spec| {
            (spec.name.clone(), crate::sim::cycle::cycle_trace(cfg, &cc, &spec.intervals, spec.trace.has_grade()))
        })
        .collect()
}

/// `simulate --cycle ... --trace-csv`: one row per interval of each cycle's trace
/// ([`cycle_traces`]).
pub fn write_cycle_trace_csv(cfg: &Config, rows: &[(String, Vec<TraceRow>)], p: &Path) -> Result<()> {
    ensure_parent(p)?;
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
        for (name, r) in rows {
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
                    name,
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

/// The full-throttle run of `cfg` with its trace (one point per step), where the trace is
/// no longer than [`MAX_TRACE_STEPS`] and fits in memory (`file` names the scan in the
/// error).
pub fn run_trace(scan: &Scan, cfg: &Config, file: &Path) -> Result<(crate::sim::Outcome, Vec<TracePoint>)> {
    let steps = scan.settings.n_steps() as u64;
    let need = (steps + 1) * std::mem::size_of::<TracePoint>() as u64;
    let avail = crate::scan::evaluate::available_memory_bytes();
    if steps > MAX_TRACE_STEPS || avail.is_some_and(|a| need > a / 10 * 8) {
        return Err(Error::TooLarge(format!(
            "{}: --plot/--trace-csv: a trace of {steps} steps (about {:.1} GiB) is more than the {MAX_TRACE_STEPS} steps a trace may have, or than this machine's memory; use a larger simulation.dt_s or a shorter t_end_s",
            file.display(),
            need as f64 / (1u64 << 30) as f64,
        )));
    }
    Ok(crate::sim::simulate_trace(cfg, &scan.settings))
}

/// `simulate --trace-csv` without cycles: one row per step.
pub fn write_trace_csv(trace: &[TracePoint], p: &Path) -> Result<()> {
    ensure_parent(p)?;
    write_atomic_with(p, |w| {
        writeln!(w, "t_s,v_m_s,s_m,torque_nm,power_w")?;
        for q in trace {
            writeln!(w, "{},{},{},{},{}", q.t_s, q.v_m_s, q.s_m, q.torque_nm, q.power_w)?;
        }
        Ok(())
    })
}

/// Where `motor-map` writes motor `k`'s map, given the path of motor 0's: motor 1's beside
/// it, `<stem>-motor1.<ext>`.
pub fn motor_map_path(out: &Path, k: usize) -> PathBuf {
    if k == 0 {
        return out.to_path_buf();
    }
    let stem = out.file_stem().map_or("motor-map".into(), |s| s.to_string_lossy().into_owned());
    let ext = out.extension().map_or("png".into(), |e| e.to_string_lossy().into_owned());
    out.with_file_name(format!("{stem}-motor{k}.{ext}"))
}

/// Where `fronts` writes its overlay where no `--out` is given: `out/fronts_<a>_<b>[...].png`.
pub fn fronts_path(a: &str, b: &str, subject_to: Option<&str>) -> PathBuf {
    PathBuf::from("out")
        .join(format!("{}.png", crate::scan::fronts::base(a, b, subject_to).replacen("pareto", "fronts", 1)))
}
