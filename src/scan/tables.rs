//! The tables people read of one configuration and of a scan: a configuration's metrics
//! (`simulate`, `optimize`), an objective's value with its unit, and a scan's refined optima.
//! Library code, so that the command line and the Python binding print the same.

use std::fmt::Write as _;

use crate::metrics::{MetricId, Metrics};
use crate::scan::Scan;
use crate::scan::inputs::{Resolved, fmt_si};
use crate::scan::summary::ScanSummary;
use crate::sim::select::Backend;

pub fn kmh(v_m_s: f64) -> f64 {
    v_m_s * 3.6
}

pub fn fmt_time(t: Option<f64>) -> String {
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
        if m.value(MetricId::Motor(1, crate::metrics::MotorQuantity::GearRatio)).is_some() {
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

/// What `optimize` prints: the objective, the optimum and where it lies, what it reaches,
/// the search, and the optimum's metrics.
pub fn optimum_text(scan: &Scan, k: usize, o: &crate::scan::Optimum) -> String {
    let mut t = String::new();
    let objective = &scan.objectives[k].objective.name;
    let obj = &scan.objectives[k].objective;
    let _ = writeln!(t, "{} — objective {objective}: J = {}", scan.name, obj.formula(&scan.metric_names));
    // Keys in name order, as `scan` prints them.
    let mut xs: Vec<(&str, f64)> = scan.design_vars.iter().zip(&o.x).map(|(d, x)| (d.path.name(), *x)).collect();
    xs.sort_by(|a, b| a.0.cmp(b.0));
    let xs: Vec<String> = xs.iter().map(|(n, x)| format!("{n} = {x:.4}")).collect();
    let _ = writeln!(t, "  optimum     {}", xs.join(", "));
    let _ = writeln!(t, "  J           {}", fmt_objective(o.objective, obj, &scan.metric_names));
    for (j, b) in &o.on_bound {
        let d = &scan.design_vars[*j];
        let v = if *b == "min" { d.min } else { d.max };
        let _ =
            writeln!(t, "  on bound    {} at its {b} {v} (the optimum may lie beyond the design box)", d.path.name());
    }
    let key = crate::scan::summary::key_metrics(scan, obj, |id| o.metrics.value(id));
    let _ = writeln!(t, "  found       {}", key.join(", "));
    if !obj.constraints().is_empty() {
        if obj.feasible(&o.metrics, &scan.settings) {
            let _ = writeln!(t, "  feasible    every constraint holds at the optimum");
        } else {
            let _ = writeln!(t, "  infeasible  a constraint term is violated at the optimum");
        }
    }
    let _ = writeln!(
        t,
        "  search      {} iterations, {} evaluations, {}",
        o.iterations,
        o.evaluations,
        o.termination.as_str()
    );
    let paths: Vec<_> = scan.design_vars.iter().map(|v| v.path).collect();
    let cfg = scan.design_at(&paths, &o.x).resolve().ok();
    t.push_str(&metrics_table(scan, &o.metrics, cfg.as_ref()));
    t
}

/// What `validate` prints: the sections of the inputs as resolved ([`Resolved::sections`]),
/// the speed cap, the simulation, cycles, design variables, objectives, grid and defaults.
pub fn validate_text(scan: &Scan, r: &Resolved) -> String {
    let mut t = String::new();
    let _ = writeln!(t, "{}: ok — {}", scan.path.display(), scan.name);
    let mut table = |title: &str, rows: &[crate::scan::inputs::Quantity]| {
        let _ = writeln!(t, "  {title}");
        for (n, x, u, alt) in rows {
            let alt = if alt.is_empty() { String::new() } else { format!("  ({alt})") };
            let _ = writeln!(t, "    {n:<36} {:>12} {u}{alt}", fmt_si(*x));
        }
    };
    for (title, rows) in r.sections() {
        table(title, rows);
    }
    let _ = writeln!(
        t,
        "  speed cap v_cap {:.2} m/s ({:.1} km/h), set by the {}",
        r.speed_cap_m_s,
        r.speed_cap_m_s * 3.6,
        r.speed_cap_set_by
    );
    let _ = writeln!(
        t,
        "  simulation: {:?}, dt {} s, t_end {} s ({} steps), events {:?}",
        scan.settings.integrator,
        scan.settings.dt_s,
        scan.settings.t_end_s,
        scan.settings.n_steps(),
        scan.settings.events
    );
    for c in &r.cycles {
        let _ = writeln!(t, "  cycle {c}");
    }
    for d in &scan.design_vars {
        let _ = writeln!(t, "  design variable {} in [{}, {}], start {}", d.path.name(), d.min, d.max, d.start);
    }
    for o in &scan.objectives {
        let _ = writeln!(t, "  objective {}: {}", o.objective.name, o.objective.formula(&scan.metric_names));
    }
    if let Some(g) = &scan.grid {
        let axes: Vec<String> =
            g.axes.iter().map(|a| format!("{} [{}, {}] x {}", a.path.name(), a.min, a.max, a.points)).collect();
        let _ = writeln!(t, "  grid: {}", axes.join(" by "));
    }
    if !r.defaults_applied.is_empty() {
        let d: Vec<String> = r.defaults_applied.iter().map(|(k, v)| format!("{k} = {v}")).collect();
        let _ = writeln!(t, "  defaults applied: {}", d.join(", "));
    }
    t
}
