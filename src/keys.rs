//! The reference of every scan-file key and every metric, generated from their rows: the
//! input registry ([`crate::model::registry::keys`]) and the metric rows
//! ([`crate::metrics::SCALAR_ROWS`], [`crate::metrics::CYCLE_ROWS`]). `drivespace keys`
//! prints it; `docs/reference.md` holds the Markdown form, which a test compares with
//! [`markdown`], so that the documented keys cannot drift from the parsed ones.

use crate::metrics::{CYCLE_ROWS, Gate, SCALAR_ROWS};
use crate::model::registry::{Key, Kind, Need, When, keys};

/// What a key holds, as the reference says it.
fn kind_text(k: Kind) -> String {
    match k {
        Kind::Number => "number".into(),
        Kind::Element { list, index } => format!("number: element {index} of {}", list.name()),
        Kind::Text => "text".into(),
        Kind::Flag => "true or false".into(),
        Kind::List => "list of numbers".into(),
        Kind::Points => "list of [x, y] points".into(),
        Kind::Choice(words) => words.iter().map(|w| format!("\"{w}\"")).collect::<Vec<_>>().join(" or "),
    }
}

fn list(keys: &[&str]) -> String {
    keys.iter().map(|k| format!("`{k}`")).collect::<Vec<_>>().join(" or ")
}

/// When the key is required, and which motors it is for.
fn need_text(k: &Key) -> String {
    let mut s = match k.need {
        Need::Optional => String::new(),
        Need::Always => "required".into(),
        Need::Unless(keys) => format!("required unless {} is given", list(keys)),
        Need::ForKinds(kinds, []) => format!("required for kind {}", kinds.join(", ")),
        Need::ForKinds(kinds, unless) => format!("required for kind {} unless {}", kinds.join(", "), list(unless)),
        Need::InSection => "required in its section".into(),
    };
    if !k.for_kinds.is_empty() {
        let only = format!("kind {} only", k.for_kinds.join(", "));
        s = if s.is_empty() { only } else { format!("{s}; {only}") };
    }
    if let Some(base) = k.form_of {
        let form = format!("a form of `{}`", base.name());
        s = if s.is_empty() { form } else { format!("{s}; {form}") };
    }
    s
}

/// The key's default and when it applies.
fn default_text(k: &Key) -> String {
    let Some(f) = k.default else { return String::new() };
    let when = match f.when {
        When::Always => String::new(),
        When::Cycles => " (with drive cycles)".into(),
        When::CyclesOr(key) => format!(" (with drive cycles or `{key}`)"),
        When::With(key) => format!(" (with `{key}`)"),
        When::Without(key) => format!(" (without `{key}`)"),
    };
    format!("{}{when}", f.text)
}

/// A table cell: pipes escaped.
fn cell(s: &str) -> String {
    s.replace('|', "\\|")
}

/// Which scans carry a gated metric, as the reference says it.
fn gate_text(g: Gate) -> &'static str {
    match g {
        Gate::Always => "every scan",
        Gate::Epa => "cycles `udds` and `hwfet`",
        Gate::Gears => "a gearbox",
        Gate::BatteryLimit => "a discharge limit (`battery.max_discharge_power_kw`)",
        Gate::Circuit => "a battery circuit",
        Gate::Motors => "two motors or more",
        Gate::ContinuousRating => "a continuous rating (`motor.continuous_power_kw`)",
        Gate::Elasticity => "the elasticity (`simulation.elasticity = true`)",
    }
}

/// The reference in Markdown: one table of keys, one of metrics.
pub fn markdown() -> String {
    let mut s = String::from(
        "### Every key\n\nEvery key of the physical sections and the settings whose defaults `validate` reports, \
         in the registry's order. Numeric keys can be `--set`, grid axes and design variables.\n\n\
         | key | holds | unit | default | required |\n|---|---|---|---|---|\n",
    );
    for k in keys() {
        s.push_str(&format!(
            "| `{}` | {} | {} | {} | {} |\n",
            k.path,
            cell(&kind_text(k.kind)),
            cell(k.unit),
            cell(&default_text(k)),
            cell(&need_text(k))
        ));
    }
    s.push_str(
        "\n### Every metric\n\nThe columns of `grid.csv` and `grid.parquet`, in their order, and the names \
         objectives, contours and maps take. Values are SI; tables and figures show m/s as km/h and W as kW.\n\n\
         | metric | what | unit | carried by | map by default |\n|---|---|---|---|---|\n",
    );
    let row = |s: &mut String, name: &str, label: &str, unit: &str, by: &str, drawn: bool| {
        let what = label.rsplit_once(" [").map_or(label, |(t, _)| t);
        s.push_str(&format!(
            "| `{name}` | {} | {} | {} | {} |\n",
            cell(what),
            cell(unit),
            by,
            if drawn { "yes" } else { "no" }
        ));
    };
    row(&mut s, "t100_s", "0-100 km/h time t100", "s", gate_text(Gate::Always), true);
    row(&mut s, "t_quarter_s", "quarter-mile time", "s", gate_text(Gate::Always), true);
    row(&mut s, "v_quarter_m_s", "quarter-mile speed", "m/s", gate_text(Gate::Always), true);
    row(&mut s, "<speed target>", "time to a `[[simulation.speed_targets]]` entry", "s", gate_text(Gate::Always), true);
    row(
        &mut s,
        "<distance target>",
        "time to a `[[simulation.distance_targets]]` entry (and its speed)",
        "s",
        gate_text(Gate::Always),
        true,
    );
    for gate in Gate::ALL {
        for r in SCALAR_ROWS.iter().filter(|r| r.gate == gate) {
            row(&mut s, r.name, r.label, r.unit, gate_text(gate), r.drawn);
        }
        match gate {
            Gate::Epa => {
                row(
                    &mut s,
                    "epa_combined_wall_wh_per_km",
                    "EPA label consumption at the wall",
                    "Wh/km",
                    gate_text(gate),
                    true,
                );
                row(&mut s, "epa_label_range_km", "EPA label range", "km", gate_text(gate), true);
            }
            Gate::Motors => {
                for (_, suffix, what, unit) in crate::metrics::MOTOR_ROWS {
                    let name = format!("motor<k>_{suffix}");
                    row(&mut s, &name, &format!("motor k's {what} (k from 1)"), unit, gate_text(gate), false);
                }
            }
            Gate::Elasticity => row(&mut s, "t80_120_s", "80-120 km/h elasticity", "s", gate_text(gate), true),
            _ => {}
        }
        for r in CYCLE_ROWS.iter().filter(|r| r.gate == gate) {
            let unit = r.label.rsplit_once(" [").map_or("", |(_, u)| u.trim_end_matches(']'));
            let by = if gate == Gate::Always { "each `[[cycles]]` entry" } else { gate_text(gate) };
            row(&mut s, &format!("<cycle>_{}", r.suffix), r.label, unit, by, r.drawn);
        }
        if gate == Gate::Gears {
            row(
                &mut s,
                "<cycle>_gear<k>_share",
                "share of the cycle distance in gear k",
                "-",
                "a gearbox, per `[[cycles]]` entry",
                true,
            );
        }
    }
    s
}

/// The reference as plain text: one line per key and per metric.
pub fn text() -> String {
    let mut s = String::new();
    let w = keys().iter().map(|k| k.path.len()).max().unwrap_or(0);
    for k in keys() {
        let mut line = format!("{:w$}  {}", k.path, kind_text(k.kind));
        if !k.unit.is_empty() {
            line.push_str(&format!(" [{}]", k.unit));
        }
        let d = default_text(k);
        if !d.is_empty() {
            line.push_str(&format!("; default {d}"));
        }
        let n = need_text(k);
        if !n.is_empty() {
            line.push_str(&format!("; {n}"));
        }
        s.push_str(line.trim_end());
        s.push('\n');
    }
    s
}
