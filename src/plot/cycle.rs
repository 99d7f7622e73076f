//! Drive cycles against time, each from a full battery: speed, battery power, state of
//! charge (or the energy drawn, without a usable energy) and, with a battery circuit, the
//! current.

use super::canvas::Canvas;
use super::lines::{LinePlot, Panel, Series, render as render_lines};
use crate::sim::cycle::TraceRow;

const COLORS: [[u8; 3]; 4] = [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40]];

/// `cycles`: each cycle's name and rows; `circuit`: the battery has a circuit (currents).
pub fn render(name: &str, cycles: &[(String, Vec<TraceRow>)], circuit: bool) -> Canvas {
    let soc = cycles.iter().flat_map(|c| c.1.first()).all(|r| r.soc.is_some());
    let series = |f: &dyn Fn(&TraceRow) -> f64| -> Vec<Series> {
        cycles
            .iter()
            .enumerate()
            .map(|(k, (_, rows))| {
                let mut t = 0.0;
                let points = rows
                    .iter()
                    .map(|r| {
                        t += r.iv.dt_s;
                        (t, Some(f(r)))
                    })
                    .collect();
                Series { points, color: COLORS[k % COLORS.len()] }
            })
            .collect()
    };
    let panel =
        |label: &str, s: Vec<Series>| Panel { y_label: label.into(), series: s, vlines: vec![], markers: vec![] };
    let mut panels = vec![
        panel("speed v [km/h]", series(&|r| r.iv.v_mean_m_s * 3.6)),
        panel("battery power [kW]", series(&|r| r.out.battery_w / 1000.0)),
    ];
    if soc {
        panels.push(panel("state of charge [%]", series(&|r| 100.0 * r.soc.unwrap_or(f64::NAN))));
    } else {
        panels.push(panel("battery energy drawn [Wh]", series(&|r| r.energy_j / 3600.0)));
    }
    if circuit {
        panels.push(panel("battery current [A]", series(&|r| r.out.current_a)));
    }
    // Two motors: each one's torque, as the least-power split gives it.
    if cycles.iter().any(|(_, rows)| rows.iter().any(|r| r.out.torque_b_nm != 0.0)) {
        panels.push(panel("motor 0 torque [Nm]", series(&|r| r.out.torque_nm)));
        panels.push(panel("motor 1 torque [Nm]", series(&|r| r.out.torque_b_nm)));
    }
    let legend = cycles.iter().enumerate().map(|(k, (n, _))| (n.clone(), COLORS[k % COLORS.len()])).collect();
    let plot = LinePlot {
        title: format!("{name} - drive cycles from a full battery"),
        subtitle: String::new(),
        legend,
        x_label: "time t [s]".into(),
        panels,
    };
    render_lines(&plot).0
}
