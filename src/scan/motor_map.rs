//! `motor-map`: the motor + inverter efficiency over the full-throttle envelope (both
//! quadrants), with iso-efficiency lines and each drive cycle's operating points, as a
//! heatmap spec for [`crate::plot::heatmap::render`].

use super::Scan;
use crate::error::{Error, Result};
use crate::model::energy::{CycleCoeffs, efficiency};
use crate::plot::canvas::{CYAN, MAGENTA, ORANGE, RED, WHITE};
use crate::plot::heatmap::{AxisMap, ContourOverlay, HeatmapSpec, contour_segments};

/// Cells of the map along each axis.
pub const MAP_CELLS: usize = 240;

/// Operating points are gathered on a `BINS` x `BINS` raster of the map: each occupied bin
/// is drawn once, at the energy-weighted mean of its points, larger the more energy
/// (|M w| dt, traction and braking alike) passes through it, so that the points that carry
/// a cycle stand out from the many that carry little.
pub const BINS: usize = 48;

/// The map's speed axis is in rpm, as datasheets and test benches give it.
const RPM_PER_RAD_S: f64 = 60.0 / std::f64::consts::TAU;

/// The map and one line per cycle (its colour, losses and their share of the traction
/// energy).
pub struct MotorMap {
    pub spec: HeatmapSpec,
    pub legend: Vec<String>,
}

/// The nominal design's motor map with the scan's cycles' operating points.
pub fn motor_map(scan: &Scan) -> Result<MotorMap> {
    motor_map_of(scan, 0)
}

/// The map of motor `k` (0, or 1 of a two-motor design): its efficiency over its own
/// envelope, with the operating points the cycles' split gives it.
pub fn motor_map_of(scan: &Scan, k: usize) -> Result<MotorMap> {
    let full =
        scan.nominal.resolve().map_err(|e| Error::Invalid { path: scan.path.clone(), message: e.to_string() })?;
    let cfg = full.motor_alone(k);
    let cc = CycleCoeffs::new(&cfg);
    let full_cc = CycleCoeffs::new(&full);
    // (torque, speed) of this motor in an interval.
    let point = |o: &crate::model::energy::IntervalOut| {
        if k == 1 { (o.torque_b_nm, o.motor_speed_b_rad_s) } else { (o.torque_nm, o.motor_speed_rad_s) }
    };
    let (w_max, m_max) = (cfg.curve.max_speed_rad_s(), cfg.curve.peak_torque_nm());
    let (nx, ny) = (MAP_CELLS, MAP_CELLS);
    let w_at = |i: usize| w_max * (i as f64 + 0.5) / nx as f64;
    let m_at = |j: usize| -m_max + 2.0 * m_max * (j as f64 + 0.5) / ny as f64;
    // Efficiency inside the envelope (both quadrants: motoring above 0, braking below).
    let values: Vec<Option<f64>> = (0..nx * ny)
        .map(|c| {
            let (w, m) = (w_at(c % nx), m_at(c / nx));
            if m.abs() > cfg.curve.torque_nm(w) {
                return None;
            }
            // Below 70 % drawn as 70 %, so that the colours resolve the region that matters.
            efficiency(&cc, cfg.loss_map.as_deref(), m, w).map(|e| (100.0 * e).clamp(70.0, 100.0))
        })
        .collect();
    let contours = [80.0, 85.0, 90.0, 93.0, 95.0]
        .iter()
        .map(|&level| ContourOverlay {
            segments: contour_segments(&values, nx, ny, level),
            label: format!("{level} %"),
            color: WHITE,
            family: "efficiency = 80, 85, 90, 93, 95 %".into(),
        })
        .collect();
    let colors = [RED, ORANGE, CYAN, MAGENTA];
    let color_names = ["red", "orange", "cyan", "magenta"];
    // With a gearbox the points are coloured by the gear engaged, otherwise by cycle.
    let by_gear = cfg.gear_ratios.len() > 1;
    let keys = if by_gear { cfg.gear_ratios.len() } else { scan.cycles.len().max(1) };
    // (energy, energy x speed, energy x torque) per colour and bin.
    let mut bins = vec![(0.0f64, 0.0f64, 0.0f64); keys * BINS * BINS];
    let bin = |w: f64, m: f64| {
        let i = ((w / w_max * BINS as f64) as usize).min(BINS - 1);
        let j = (((m + m_max) / (2.0 * m_max) * BINS as f64).max(0.0) as usize).min(BINS - 1);
        j * BINS + i
    };
    let mut legend = Vec::new();
    for (c_k, spec) in scan.cycles.iter().enumerate() {
        let rows = crate::sim::cycle::cycle_trace(&full, &full_cc, &spec.intervals, spec.trace.has_grade());
        let (mut e_motor, mut e_loss) = (0.0, 0.0);
        let two = full.second().is_some();
        for r in &rows {
            let iv = &r.iv;
            let (torque, w) = point(&r.out);
            let e = (torque * w).abs() * iv.dt_s;
            if w > 0.0 && e > 0.0 {
                let key = if by_gear { r.gear.min(keys - 1) } else { c_k };
                let b = &mut bins[key * BINS * BINS + bin(w, torque)];
                b.0 += e;
                b.1 += e * w;
                b.2 += e * torque;
            }
            if torque > 0.0 {
                e_motor += torque * w * iv.dt_s;
            }
            // This motor's own losses (with two motors, the interval's are both motors').
            e_loss += if two { if w > 0.0 { cc.loss_w(torque, w) } else { 0.0 } } else { r.out.loss_w } * iv.dt_s;
        }
        let losses = format!(
            "losses {:.0} Wh, {:.1} % of the traction energy",
            e_loss / 3600.0,
            100.0 * e_loss / e_motor.max(1e-9)
        );
        legend.push(match by_gear {
            true => format!("{} ({losses})", spec.name),
            false => format!("{} ({}; {losses})", spec.name, color_names[c_k % 4]),
        });
    }
    if by_gear && !legend.is_empty() {
        let gears: Vec<String> = (0..keys).map(|g| format!("gear {} {}", g + 1, color_names[g % 4])).collect();
        legend.push(format!("colour: {}", gears.join(", ")));
    }
    let e_most = bins.iter().map(|b| b.0).fold(0.0, f64::max);
    let dots = bins
        .iter()
        .enumerate()
        .filter(|(_, b)| b.0 > 0.0)
        .map(|(c, b)| {
            let half = 1 + (3.0 * (b.0 / e_most).sqrt()).round() as i32;
            (b.1 / b.0 * RPM_PER_RAD_S, b.2 / b.0, colors[(c / (BINS * BINS)) % colors.len()], half)
        })
        .collect();
    let subtitle = if legend.is_empty() {
        "motor + inverter efficiency inside the full-throttle envelope".to_string()
    } else {
        format!("operating points, sized by the energy through them: {}", legend.join("; "))
    };
    let title = match full.motors.as_ref().filter(|m| m.second.is_some()) {
        Some(m) => format!("Motor {k} ({} axle) efficiency map - {}", m.axles[k].as_str(), scan.name),
        None => format!("Motor efficiency map - {}", scan.name),
    };
    let spec = HeatmapSpec {
        title,
        subtitle,
        x_label: "motor speed n [rpm]".into(),
        y_label: "motor torque M [Nm]".into(),
        bar_label: "efficiency [%] (70 % and below in one colour)".into(),
        contours,
        dots,
        grey_label: "outside the envelope".into(),
        ..HeatmapSpec::new(
            AxisMap { first: w_at(0) * RPM_PER_RAD_S, last: w_at(nx - 1) * RPM_PER_RAD_S, n: nx, log: false },
            AxisMap { first: m_at(0), last: m_at(ny - 1), n: ny, log: false },
            values,
        )
    };
    Ok(MotorMap { spec, legend })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mini(cycles: &[String]) -> Scan {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scans/mini-cooper-se.toml");
        Scan::load_with_cycles(&p, &[], cycles).unwrap()
    }

    #[test]
    fn map_is_the_envelope_and_cycle_points_lie_inside() {
        let scan = mini(&["wltc3b".into()]);
        let m = motor_map(&scan).unwrap();
        let cfg = scan.nominal.resolve().unwrap();
        let s = &m.spec;
        assert_eq!(s.values.len(), MAP_CELLS * MAP_CELLS);
        // Inside the envelope: an efficiency in [70, 100] %; outside: none. Full torque at low
        // speed is inside, above the peak torque is outside.
        let cell = |i: usize, j: usize| s.values[j * MAP_CELLS + i];
        assert!(s.values.iter().flatten().all(|e| (70.0..=100.0).contains(e)));
        assert!(cell(2, MAP_CELLS - 2).is_some(), "low speed, near peak torque: inside");
        assert!(cell(MAP_CELLS - 1, MAP_CELLS - 1).is_none(), "top speed, peak torque: outside");
        // Symmetric in torque (the same losses motoring and braking have different
        // efficiencies, but the same envelope).
        for i in 0..MAP_CELLS {
            for j in 0..MAP_CELLS / 2 {
                assert_eq!(cell(i, j).is_some(), cell(i, MAP_CELLS - 1 - j).is_some(), "envelope at ({i}, {j})");
            }
        }
        assert!(!s.dots.is_empty() && m.legend.len() == 1 && m.legend[0].starts_with("wltc3b (red; losses"));
        for (n, t, _, half) in &s.dots {
            let w = n / RPM_PER_RAD_S;
            // An energy-weighted mean of points inside the envelope, within one bin of them.
            let slack = 2.0 * cfg.curve.peak_torque_nm() / BINS as f64;
            assert!(t.abs() <= cfg.curve.torque_nm(w) + slack, "point ({n} rpm, {t} Nm) outside the envelope");
            assert!((1..=4).contains(half));
        }
        assert!(s.dots.iter().any(|d| d.3 == 4) && s.dots.iter().any(|d| d.3 == 1), "sizes by energy");
        assert!(s.x_label.contains("[rpm]") && (s.x.last - cfg.curve.max_speed_rad_s() * RPM_PER_RAD_S).abs() < 100.0);
        assert_eq!(s.contours.len(), 5);
        assert!(motor_map(&mini(&[])).unwrap().legend.is_empty());
        // A gearbox: the points coloured by gear, the legend saying which.
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scans/two-speed.toml");
        let two = motor_map(&Scan::load_with_cycles(&p, &[], &["wltc3b".into()]).unwrap()).unwrap();
        assert!(two.legend.last().unwrap().starts_with("colour: gear 1 red, gear 2 orange"), "{:?}", two.legend);
        assert!([RED, ORANGE].iter().all(|c| two.spec.dots.iter().any(|d| d.2 == *c)), "both gears drive WLTC");
    }
}
