//! The inputs of a scan as resolved: every vehicle, motor and battery quantity in SI with
//! its datasheet form beside, as `validate` prints them and the reports tabulate them.

use serde::Serialize;

use super::Scan;

/// One resolved quantity: `(quantity, SI value, SI unit, datasheet form)`.
pub type Quantity = (String, f64, &'static str, String);

/// What `validate` prints: the resolved vehicle, every input and derived quantity.
#[derive(Debug, Clone, Serialize)]
pub struct Resolved {
    pub file: String,
    pub scan: String,
    /// `(quantity, SI value, SI unit, datasheet form)`.
    pub vehicle: Vec<Quantity>,
    pub motor: Vec<Quantity>,
    pub battery: Vec<Quantity>,
    /// The `[couplings]` the file gives (every key of the section, from the registry's rows).
    pub couplings: Vec<Quantity>,
    /// Whether the battery matters to the scan: it drives cycles, or its discharge limit
    /// bounds full throttle.
    #[serde(skip)]
    pub battery_shown: bool,
    pub speed_cap_m_s: f64,
    pub speed_cap_set_by: &'static str,
    pub cycles: Vec<String>,
    pub defaults_applied: Vec<(String, String)>,
}

pub fn resolved(scan: &Scan, cfg: &crate::model::Config) -> Resolved {
    let c = cfg.coeffs();
    let rpm = 30.0 / std::f64::consts::PI;
    let tyre = scan.nominal.inputs.text(crate::model::params::ParamPath::Tyre);
    let q = |name: &str, x: f64, unit: &'static str, alt: String| (name.to_string(), x, unit, alt);
    let corner = crate::model::energy::CycleCoeffs::new(cfg);
    let w_n = cfg.energy.corner_speed_rad_s;
    let mut vehicle = vec![
        q("gear ratio i", cfg.gear_ratio, "-", String::new()),
        q("wheel diameter d_w", cfg.wheel_diameter_m, "m", tyre.map_or(String::new(), |t| format!("from tyre {t}"))),
        q(
            "body mass m2 (after couplings)",
            cfg.m2_kg,
            "kg",
            format!("base {} kg", scan.nominal.get(crate::model::params::ParamPath::BodyMass).unwrap_or(f64::NAN)),
        ),
        q("rotating mass m3", cfg.m3_kg, "kg", String::new()),
        q("rotor inertia J1", cfg.rotor_inertia_kg_m2, "kg m^2", String::new()),
        q("rotor as mass m1 = J1 k^2", cfg.m1_kg, "kg", String::new()),
        q("total mass m", cfg.m_total_kg, "kg", String::new()),
        q("road load A (flat)", cfg.road_a_n, "N", format!("{:.2} lbf", cfg.road_a_n / crate::model::params::LBF_N)),
        q(
            "road load B",
            cfg.road_b_n_s_m,
            "N s/m",
            format!("{:.4} lbf/mph", cfg.road_b_n_s_m * crate::model::MPH_M_S / crate::model::params::LBF_N),
        ),
        q(
            "road load C",
            cfg.road_c_kg_m,
            "N s^2/m^2",
            format!("{:.6} lbf/mph^2", cfg.road_c_kg_m * crate::model::MPH_M_S.powi(2) / crate::model::params::LBF_N),
        ),
        q(
            "rolling resistance at 130 km/h",
            if cfg.road_a_n > 0.0 { 100.0 * cfg.road_b_n_s_m * 130.0 / 3.6 / cfg.road_a_n } else { 0.0 },
            "%",
            "above standstill: B v / A (the paper's speed term 1/161 per km/h gives 81 %; coast-down data their own)"
                .into(),
        ),
        q("drive friction M_mu", cfg.friction_torque_nm, "Nm", String::new()),
        q("drive efficiency on cycles eta_d", corner.drive_eff, "-", String::new()),
        q("grade", cfg.grade_rad.tan() * 100.0, "%", String::new()),
        q("wind (tailwind > 0)", cfg.wind_speed_m_s, "m/s", String::new()),
    ];
    if cfg.second().is_some() {
        // Two motors: the ratio is in the motor rows; the rest of motor 0's rows say so, and
        // the rotor mass is both rotors'.
        vehicle.remove(0);
        for row in vehicle.iter_mut() {
            row.0 = match row.0.as_str() {
                "rotor inertia J1" => "motor 0 rotor inertia J1".into(),
                "rotor as mass m1 = J1 k^2" => "both rotors as mass m1 = sum J k^2".into(),
                "drive friction M_mu" => "motor 0 drive friction M_mu".into(),
                "drive efficiency on cycles eta_d" => "motor 0 eta_d on cycles".into(),
                _ => std::mem::take(&mut row.0),
            };
        }
    }
    if cfg.gears() > 1 && cfg.second().is_none() {
        vehicle.remove(0);
        for g in (0..cfg.gears()).rev() {
            let c = cfg.in_gear(g);
            vehicle.insert(
                0,
                q(
                    &format!("gear {} ratio i_{}", g + 1, g + 1),
                    c.gear_ratio,
                    "-",
                    format!("m1 {:.1} kg, speed cap {:.1} km/h", c.m1_kg, c.speed_cap_m_s() * 3.6),
                ),
            );
        }
        vehicle.insert(cfg.gears(), q("shift time", cfg.shift_time_s, "s", String::new()));
    }
    if let Some(l) = cfg.speed_limit_m_s {
        vehicle.push(q("top-speed limiter", l, "m/s", format!("{:.1} km/h", l * 3.6)));
    }
    if let (Some(t), Some(m)) = (cfg.traction, cfg.motors.as_ref().filter(|m| m.second.is_some())) {
        for (grip, axle) in [(c.grip_a_n, m.axles[0]), (c.grip_b_n, m.axles[1])] {
            vehicle.push(q(
                &format!("{} axle grip at rest mu m2 g x", axle.as_str()),
                grip,
                "N",
                format!("mu {}; load moves rearwards as the car accelerates", t.friction_coefficient),
            ));
        }
    } else if let Some(t) = cfg.traction {
        let (a, b) = (c.traction_a_n, c.traction_b);
        vehicle.push(q(
            "tyre limit at standstill F <= A - B R",
            a - b * c.resist0_n,
            "N",
            format!("mu {}", t.friction_coefficient),
        ));
    }
    if cfg.launch_ramp_s > 0.0 {
        vehicle.push(q("launch torque ramp", cfg.launch_ramp_s, "s", String::new()));
    }
    // A motor's curve rows, named with `prefix` ("" for motor 0, "motor 1 " for motor 1).
    let curve_rows = |prefix: &str, curve: &crate::model::Curve, w_n: f64, p_n_w: f64| {
        let w_max = curve.max_speed_rad_s();
        [
            q(
                &format!("{prefix}peak torque M_max"),
                curve.peak_torque_nm(),
                "Nm",
                match curve {
                    crate::model::Curve::Table { table, scale } => {
                        format!("a table of {} points, torque x{:.4}", table.speeds_rad_s.len(), scale)
                    }
                    crate::model::Curve::Zones(_) => String::new(),
                },
            ),
            q(&format!("{prefix}corner speed w_N"), w_n, "rad/s", format!("{:.0} rpm", w_n * rpm)),
            q(&format!("{prefix}max speed w_max"), w_max, "rad/s", format!("{:.0} rpm", w_max * rpm)),
            q(&format!("{prefix}rated power P_N"), p_n_w, "W", format!("{:.1} kW", p_n_w / 1000.0)),
        ]
    };
    let mut motor = curve_rows("", &cfg.curve, w_n, cfg.p_n_w).to_vec();
    if let Some(p) = cfg.continuous_power_w {
        motor.push(q("continuous rating", p, "W", format!("{:.1} kW", p / 1000.0)));
    }
    let e = &cfg.energy;
    motor.push(q(
        "spin-loss size P_s",
        e.spin_power_w,
        "W",
        format!(
            "{:.1} kW; losses copper {}, inverter {}, iron {}, eddy {}, constant {}",
            e.spin_power_w / 1000.0,
            e.losses[0],
            e.losses[1],
            e.losses[2],
            e.losses[3],
            e.losses[4]
        ),
    ));
    // An efficiency map replaces the loss model on cycles.
    let map_row = |prefix: &str, map: &crate::model::lossmap::LossMap| {
        let n = (map.speeds_rad_s.len() * map.torques_nm.len()) as f64;
        let note = format!(
            "{} speeds x {} torques{}, read scaled to this motor; in place of the loss model on cycles",
            map.speeds_rad_s.len(),
            map.torques_nm.len(),
            if map.mirrored { ", motoring only (mirrored)" } else { "" }
        );
        q(&format!("{prefix}efficiency map points"), n, "-", note)
    };
    if let Some(map) = &cfg.loss_map {
        motor.push(map_row(if cfg.second().is_some() { "motor 0 " } else { "" }, map));
    }
    if let Some((b, m)) = cfg.second().zip(cfg.motors.as_ref()) {
        // Motor 0's rows above; motor 1's after them, each named.
        let axle = |k: usize| m.axles[k].as_str();
        // A motor's gearbox: its ratios and shift time beside its first gear.
        let gears = |r: &[f64], shift_s: f64| {
            if r.len() == 1 {
                String::new()
            } else {
                let list: Vec<String> = r.iter().map(|i| fmt_clean(*i)).collect();
                format!("; gears {}, shift {} s", list.join(" / "), fmt_clean(shift_s))
            }
        };
        let note0 = format!("{} axle{}", axle(0), gears(&cfg.gear_ratios, cfg.shift_time_s));
        let note1 = format!("{} axle{}", axle(1), gears(&b.gear_ratios, b.shift_time_s));
        motor.insert(0, q("motor 0 axle, ratio", cfg.gear_ratio, "-", note0));
        motor.push(q("motor 1 axle, ratio", b.gear_ratio, "-", note1));
        motor.extend(curve_rows("motor 1 ", &b.curve, b.corner_speed_rad_s, b.p_n_w));
        motor.extend([
            q("motor 1 rotor inertia", b.rotor_inertia_kg_m2, "kg m^2", format!("as mass {:.1} kg", b.m1_kg)),
            q("motor 1 drive friction M_mu", b.friction_torque_nm, "Nm", String::new()),
            q("motor 1 spin-loss size P_s", b.spin_power_w, "W", format!("{:.1} kW", b.spin_power_w / 1000.0)),
        ]);
        if let Some(map) = &b.loss_map {
            motor.push(map_row("motor 1 ", map));
        }
    }
    let mut battery = vec![
        q("round-trip efficiency eta_b", e.round_trip_efficiency, "-", String::new()),
        q("auxiliary power", e.aux_power_w, "W", String::new()),
        q("charger efficiency, wall to battery", e.charger_efficiency, "-", String::new()),
    ];
    if e.has_discharge_limit() {
        battery.push(q("discharge limit", e.discharge_max_w, "W", format!("{:.0} kW", e.discharge_max_w / 1000.0)));
    }
    if let Some(u) = e.usable_j {
        battery.insert(0, q("usable energy", u, "J", format!("{:.1} kWh", u / 3.6e6)));
    }
    if e.circuit {
        let ocv = match (&cfg.ocv, scan.nominal.inputs.text(crate::model::params::ParamPath::OcvFile)) {
            (Some(t), Some(f)) => format!("battery.ocv.file {f}: {} points, scaled x{}", t.soc.len(), e.ocv_scale_v),
            _ => "battery.nominal_voltage_v, constant".into(),
        };
        battery.push(q("mean open-circuit voltage", e.ocv_mean_v, "V", ocv));
        battery.push(q("internal resistance R", e.internal_resistance_ohm, "ohm", String::new()));
    }
    if e.usable_j.is_some() {
        battery.push(q("reserve state of charge (range run)", e.reserve_soc, "-", String::new()));
    }
    if e.regen_max_power_w < crate::model::energy::NO_REGEN_LIMIT_W {
        battery.push(q(
            "regeneration limit",
            e.regen_max_power_w,
            "W",
            format!("{:.0} kW", e.regen_max_power_w / 1000.0),
        ));
    }
    let couplings = crate::model::registry::keys()
        .iter()
        .zip(crate::model::params::ParamPath::ALL)
        .filter(|(k, _)| k.section() == "couplings")
        .filter_map(|(k, p)| {
            let text = k.label.rsplit_once(" [").map_or(k.label, |(t, _)| t);
            scan.nominal.get(*p).map(|x| q(text, x, k.unit, String::new()))
        })
        .collect();
    Resolved {
        file: scan.path.display().to_string(),
        scan: scan.name.clone(),
        vehicle,
        motor,
        battery,
        couplings,
        battery_shown: !scan.cycles.is_empty()
            || scan.nominal.get(crate::model::params::ParamPath::BatteryDischargeMax).is_some(),
        speed_cap_m_s: cfg.top_gear().speed_cap_m_s(),
        speed_cap_set_by: if cfg.top_gear().limiter_binds() { "limiter" } else { "motor speed" },
        cycles: scan
            .cycles
            .iter()
            .map(|c| format!("{} ({:.0} s, {:.3} km)", c.name, c.trace.duration_s(), c.distance_m / 1000.0))
            .collect(),
        defaults_applied: scan.defaults_applied.clone(),
    }
}

impl Resolved {
    /// The sections every view of the inputs shows (`validate`, report.md, report.html), in
    /// order: the vehicle, the motor, the couplings where the file gives some, the battery
    /// where it matters.
    pub fn sections(&self) -> Vec<(&'static str, &[Quantity])> {
        let mut s: Vec<(&'static str, &[Quantity])> = vec![("vehicle", &self.vehicle), ("motor", &self.motor)];
        if !self.couplings.is_empty() {
            s.push(("couplings", &self.couplings));
        }
        if self.battery_shown {
            s.push(("battery", &self.battery));
        }
        s
    }
}

/// A number for a table: plain decimals, 4 significant digits past the point where useful.
pub fn fmt_si(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 {
        "0".into()
    } else if a >= 1e6 {
        format!("{x:.0}")
    } else if a >= 100.0 {
        format!("{x:.1}")
    } else if a >= 1.0 {
        format!("{x:.3}")
    } else {
        format!("{x:.5}")
    }
}

/// `x` rounded to `sig` significant digits and printed without float noise or trailing
/// zeros (`9.600000000000009` → `9.6`, `2e5` → `200000`); exponent form only beyond 1e15 or
/// below 1e-5.
pub fn fmt_sig(x: f64, sig: usize) -> String {
    if !x.is_finite() {
        return x.to_string();
    }
    if x == 0.0 {
        return "0".into();
    }
    let sig = sig.clamp(1, 17);
    let e = x.abs().log10().floor() as i32;
    if !(-5..16).contains(&e) {
        let s = format!("{:.*e}", sig - 1, x);
        let (m, ex) = s.split_once('e').unwrap_or((&s, "0"));
        let m = if m.contains('.') { m.trim_end_matches('0').trim_end_matches('.') } else { m };
        return format!("{m}e{ex}");
    }
    let decimals = (sig as i32 - 1 - e).max(0) as usize;
    let s = format!("{x:.decimals$}");
    if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s }
}

/// A number as written in a scan file: the shortest form that reads back to within 1e-12
/// (`9.600000000000009` → `9.6`).
pub fn fmt_clean(x: f64) -> String {
    for sig in 1..=17 {
        let s = fmt_sig(x, sig);
        if s.parse::<f64>().is_ok_and(|y| (y - x).abs() <= 1e-12 * x.abs()) {
            return s;
        }
    }
    x.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_without_float_noise() {
        assert_eq!(fmt_clean(9.600000000000009), "9.6");
        assert_eq!(fmt_clean(41.666666666666664), "41.6666666667");
        assert_eq!(fmt_clean(200000.0), "200000");
        assert_eq!(fmt_clean(-0.25), "-0.25");
        assert_eq!(fmt_sig(1234.5678, 4), "1235");
        assert_eq!(fmt_sig(0.000123456, 3), "0.000123");
        assert_eq!(fmt_sig(3.0e-7, 3), "3e-7");
        assert_eq!(fmt_sig(0.1 + 0.2, 6), "0.3");
    }
}
