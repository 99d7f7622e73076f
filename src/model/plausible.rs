//! Plausibility warnings: inputs that resolve but lie far outside what production cars have,
//! each with the unit mistake that most often gives it. A warning, not an error: a study may
//! mean it (a truck, a kart, a thought experiment).

use super::Config;

/// One range check: the quantity's key, its value, the production range, and the likely
/// mistake.
struct Check {
    key: String,
    value: f64,
    lo: f64,
    hi: f64,
    /// What a value above `hi` most likely is.
    above: &'static str,
    /// What a value below `lo` most likely is.
    below: &'static str,
}

/// The warnings for a resolved design (empty when everything is in range).
pub fn warnings(cfg: &Config) -> Vec<String> {
    let mut checks = vec![
        Check {
            key: "vehicle.body_mass_kg (m2, after couplings)".into(),
            value: cfg.m2_kg,
            lo: 300.0,
            hi: 4500.0,
            above: "pounds? (1 kg = 2.205 lb)",
            below: "a kart or a bicycle?",
        },
        Check {
            key: "vehicle.wheel_diameter_m".into(),
            value: cfg.wheel_diameter_m,
            lo: 0.35,
            hi: 1.2,
            above: "inches or millimetres? (a 17-inch wheel with its tyre is about 0.65 m)",
            below: "the rim alone, or a radius?",
        },
    ];
    // Each motor's own checks: a [motor] file's, or each [[motors]] entry's under its path.
    let n = if cfg.second().is_some() { 2 } else { 1 };
    for k in 0..n {
        let m = cfg.motor_alone(k);
        let named = |single: &str, entry: &str| match cfg.motors {
            Some(_) => format!("motors[{k}].{entry}"),
            None => single.to_string(),
        };
        checks.extend(motor_checks(&m, named));
    }
    if cfg.road_c_kg_m > 0.0 && cfg.drag_coefficient > 0.0 {
        checks.push(Check {
            key: "vehicle.drag_coefficient".into(),
            value: cfg.drag_coefficient,
            lo: 0.15,
            hi: 1.2,
            above: "production cars have 0.2-0.4: Cd times area (CdA)?",
            below: "production cars have 0.2-0.4",
        });
        checks.push(Check {
            key: "vehicle.frontal_area_m2".into(),
            value: cfg.frontal_area_m2,
            lo: 1.0,
            hi: 6.0,
            above: "square feet? (1 m^2 = 10.76 ft^2)",
            below: "production cars have 1.8-3 m^2: CdA given as the area?",
        });
    }
    if cfg.rolling_coefficient > 0.0 {
        checks.push(Check {
            key: "vehicle.rolling_coefficient".into(),
            value: cfg.rolling_coefficient,
            lo: 0.003,
            hi: 0.05,
            above: "a percentage? (road tyres have 0.006-0.015: 1 % is 0.01)",
            below: "below any road tyre (0.006-0.015)",
        });
    }
    let mut out: Vec<String> = checks
        .iter()
        .filter_map(|c| {
            let (lim, why) = if c.value > c.hi {
                (format!("above {}", c.hi), c.above)
            } else if c.value < c.lo {
                (format!("below {}", c.lo), c.below)
            } else {
                return None;
            };
            Some(format!("{} = {}: {lim}, outside production cars; {why}", c.key, show(c.value)))
        })
        .collect();
    // A car that cannot get going: the resistance at standstill beats the full-throttle force.
    let c = cfg.coeffs();
    let force = cfg.curve.torque_nm(0.0) * cfg.speed_factor()
        + cfg.second().map_or(0.0, |b| b.curve.torque_nm(0.0) * b.speed_factor(cfg.wheel_diameter_m));
    if c.resist0_n >= force {
        out.push(format!(
            "the resistance at standstill ({:.0} N) is at least the full-throttle force ({:.0} N): the car cannot move; check the rolling coefficient, the grade and the masses",
            c.resist0_n, force
        ));
    }
    out
}

/// The checks of one motor (`m`: the motor as a one-motor car), named by `named(key of a
/// [motor] file, key of a [[motors]] entry)`.
fn motor_checks(m: &Config, named: impl Fn(&str, &str) -> String) -> Vec<Check> {
    vec![
        Check {
            key: named("vehicle.gear_ratio", "gear_ratio"),
            value: m.gear_ratio,
            lo: 1.5,
            hi: 25.0,
            above: "production single reductions are 7-12",
            below: "production single reductions are 7-12: an overall ratio, inverted?",
        },
        Check {
            key: named("motor.max_torque_nm", "max_torque_nm") + " (at the motor shaft)",
            value: m.curve.peak_torque_nm(),
            lo: 20.0,
            hi: 2000.0,
            above: "torque at the wheels (times the gear ratio)? Production EV motors give 150-1000 Nm at the shaft",
            below: "kNm, or torque in the wrong unit?",
        },
        Check {
            key: named("rated power P_N", "rated power P_N"),
            value: m.p_n_w / 1000.0,
            lo: 5.0,
            hi: 1500.0,
            above: "watts given as kW?",
            below: "kilowatts given as MW, or horsepower confused?",
        },
        Check {
            key: named("motor max speed", "max speed"),
            value: m.curve.max_speed_rad_s() * 30.0 / std::f64::consts::PI,
            lo: 2000.0,
            hi: 30_000.0,
            above: "rpm given as rad/s? (1 rad/s = 9.55 rpm)",
            below: "rad/s given as rpm?",
        },
    ]
}

/// A value for a warning: four significant digits, no float noise.
fn show(x: f64) -> String {
    let s = format!("{:.4}", x);
    let p = format!("{}", (x * 1e4).round() / 1e4);
    if p.len() <= s.len() { p } else { s }
}

#[cfg(test)]
mod tests {
    #[test]
    fn shows_plain_numbers() {
        assert_eq!(super::show(0.9), "0.9");
        assert_eq!(super::show(168000.0), "168000");
    }
}
