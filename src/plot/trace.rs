//! A run against time (the paper's Fig. 8): speed, distance, motor torque and power, with
//! t100 and the quarter mile marked.

use super::canvas::{Canvas, RED};
use super::lines::{LinePlot, Panel, Series, render as render_lines};
use crate::metrics::Metrics;
use crate::sim::TracePoint;

pub fn render(name: &str, m: &Metrics, trace: &[TracePoint]) -> Canvas {
    let mut marks = Vec::new();
    if let Some(t) = m.speed_time_s[0] {
        marks.push((t, format!("t100 {t:.2} s"), RED));
    }
    if let Some(t) = m.distance_time_s[0] {
        marks.push((t, format!("1/4 mile {t:.2} s"), [31, 119, 180]));
    }
    // Upshifts: where the gear changes, with the speed they begin at.
    let multi = trace.iter().any(|p| p.gear > 1);
    for w in trace.windows(2) {
        if w[1].gear > w[0].gear {
            marks.push((
                w[0].t_s,
                format!("shift {}-{} at {:.0} km/h", w[0].gear, w[1].gear, w[0].v_m_s * 3.6),
                [90, 90, 90],
            ));
        }
    }
    let series = |f: &dyn Fn(&TracePoint) -> f64, color| Series {
        points: trace.iter().map(|p| (p.t_s, Some(f(p)))).collect(),
        color,
    };
    let panel = |label: &str, s: Series| Panel {
        y_label: label.into(),
        series: vec![s],
        vlines: marks.clone(),
        markers: vec![],
    };
    let plot = LinePlot {
        title: format!("{name} - full-throttle run"),
        subtitle: format!(
            "i = {:.3}, M_max = {:.0} Nm, P_N = {:.1} kW, m = {:.0} kg; top speed {:.1} km/h ({}-limited)",
            m.gear_ratio,
            m.max_torque_nm,
            m.p_n_w / 1000.0,
            m.m_total_kg,
            m.vmax_m_s * 3.6,
            m.vmax_limited_by.as_str()
        ),
        legend: vec![],
        x_label: "time t [s]".into(),
        panels: vec![
            panel("speed v [km/h]", series(&|p| p.v_m_s * 3.6, [31, 119, 180])),
            panel("distance s [m]", series(&|p| p.s_m, [44, 160, 44])),
            panel("motor torque M_e [Nm]", series(&|p| p.torque_nm, [214, 39, 40])),
            panel("motor power [kW]", series(&|p| p.power_w / 1000.0, [148, 103, 189])),
        ],
    };
    let mut plot = plot;
    if trace.iter().any(|p| p.torque_b_nm != 0.0) {
        // Two motors: motor 0's torque above, motor 1's in its own panel.
        plot.panels[2].y_label = "motor 0 torque [Nm]".into();
        plot.panels.insert(3, panel("motor 1 torque [Nm]", series(&|p| p.torque_b_nm, [255, 127, 14])));
        plot.panels[4].y_label = "power, both motors [kW]".into();
    }
    if multi {
        // The gear engaged (0 while shifting: no torque reaches the wheels).
        plot.panels
            .push(panel("gear (0: shifting)", series(&|p| if p.shifting { 0.0 } else { p.gear as f64 }, [40, 40, 40])));
    }
    render_lines(&plot).0
}
