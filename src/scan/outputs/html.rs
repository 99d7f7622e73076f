//! `report.html`: one self-contained file (no network, no other files) with the settings,
//! the resolved inputs, the refined optima, every figure (embedded PNG) and an interactive
//! map per objective: hovering a cell shows its design values, objective and metrics;
//! clicking pins a cell beside it (click it again to unpin).
//!
//! The interactive maps carry the cells' values as little-endian float32 (base64); grids
//! larger than [`MAX_MAP_CELLS_PER_AXIS`] per axis are shown at every k-th cell of that axis
//! (the values shown are those of the cell named, exactly; grid.csv has every cell).

use std::fmt::Write as _;
use std::path::Path;

use base64::Engine as _;

use super::Written;
use crate::error::Result;
use crate::io::write_atomic;
use crate::scan::Scan;
use crate::scan::drawn::MAX_MAP_CELLS_PER_AXIS;
use crate::scan::inputs::{fmt_clean, fmt_sig};
use crate::scan::refine::Refinement;
use crate::scan::stream::{MapView, Results};

fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c if c.is_control() => o.push(' '),
            c => o.push(c),
        }
    }
    o
}

/// JSON text safe inside a `<script>` element.
fn script_json(v: &serde_json::Value) -> String {
    v.to_string().replace("</", "<\\/").replace("<!--", "<\\!--")
}

fn f32_b64(values: impl Iterator<Item = f64>) -> String {
    let mut bytes = Vec::new();
    for v in values {
        bytes.extend_from_slice(&(v as f32).to_le_bytes());
    }
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

/// The data of the interactive maps (2-D scans: x × y; 1-D scans: one row).
fn map_data(scan: &Scan, res: &Results, refs: &[Refinement]) -> serde_json::Value {
    // More than two axes: the first view's slice through the first objective's best cell.
    let MapView { ax, bx, sx, sy, grid: cells_grid, .. } = &res.map;
    let (ax, bx, grid) = (*ax, *bx, res);
    let n = cells_grid.cells();
    let view: Vec<usize> = if grid.axes.len() > 1 { vec![ax, bx] } else { vec![0] };
    let axes: Vec<serde_json::Value> = view
        .iter()
        .map(|&j| (&grid.axes[j], &grid.values[j]))
        .zip([sx, sy])
        .map(|((a, v), s)| {
            serde_json::json!({
                "name": a.path.name(),
                "label": a.path.label(),
                "log": a.spacing == crate::scan::Spacing::Log,
                "values": s.iter().map(|&i| v[i]).collect::<Vec<f64>>(),
                "index": s,
                "points": a.points,
            })
        })
        .collect();
    let objectives: Vec<serde_json::Value> = scan
        .objectives
        .iter()
        .enumerate()
        .map(|(o, spec)| {
            let (all, infeasible) = super::figures::objective_values(scan, cells_grid, o);
            let (lo, hi) = super::figures::objective_color_range_of(spec, &res.stats.objectives[o].colour);
            // The refined optimum, where the map is the whole grid (an N-D scan's map is one
            // slice, which the optimum need not lie on).
            let best = refs
                .iter()
                .find(|r| r.objective == o)
                .filter(|_| grid.axes.len() <= 2)
                .map(|r| r.best().x.clone());
            let hatched = infeasible.iter().any(|&b| b);
            let mask: Vec<u8> = (0..n).map(|k| u8::from(infeasible.get(k).copied().unwrap_or(false))).collect();
            serde_json::json!({
                "best": best,
                "infeasible": if hatched { base64::engine::general_purpose::STANDARD.encode(mask) } else { String::new() },
                "hatch": if hatched { super::figures::hatch_label(scan, o) } else { String::new() },
                "name": spec.objective.name,
                "unit": spec.objective.unit(&scan.metric_names).unwrap_or("-"),
                "formula": spec.objective.formula(&scan.metric_names),
                "log": spec.log_color,
                "lo": lo,
                "hi": hi,
                "values": f32_b64(all.iter().map(|v| v.unwrap_or(f64::NAN))),
            })
        })
        .collect();
    let metrics: Vec<serde_json::Value> = scan
        .metric_names
        .entries
        .iter()
        .filter(|(_, id, _)| grid.full_run || !id.needs_full_run())
        .map(|(name, id, _)| {
            let (label, scale) = scan.metric_names.display_of(*id);
            serde_json::json!({
                "name": name,
                "label": label,
                "values": f32_b64((0..n).map(|k| cells_grid.metric(k, *id).map_or(f64::NAN, |v| v * scale))),
            })
        })
        .collect();
    serde_json::json!({ "axes": axes, "objectives": objectives, "metrics": metrics, "nx": sx.len(), "ny": sy.len() })
}

fn table(h: &mut String, head: &[&str], rows: &[Vec<String>]) {
    h.push_str("<table><thead><tr>");
    for c in head {
        let _ = write!(h, "<th>{}</th>", esc(c));
    }
    h.push_str("</tr></thead><tbody>\n");
    for r in rows {
        h.push_str("<tr>");
        for c in r {
            // A long unbroken token (a file hash, a --set of an inline table) may break
            // anywhere, so that the table fits the page; other cells keep their words whole.
            let long = c.split_whitespace().any(|w| w.chars().count() > 40);
            let _ = write!(h, "<td{}>{}</td>", if long { " class=\"long\"" } else { "" }, esc(c));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</tbody></table>\n");
}

/// The report's HTML text. `pngs` are the figures' bytes, in the order of `images`.
pub fn report_html(w: &Written<'_>) -> String {
    let (scan, s, grid, refs, inputs, images) = (w.scan, w.summary, w.grid, w.refs, w.inputs, w.images);
    let mut h = String::with_capacity(1 << 20);
    let _ = write!(
        h,
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
         <title>Scan report: {name}</title><style>{STYLE}</style></head><body>\n<h1>Scan report: {name}</h1>\n",
        name = esc(&scan.name)
    );
    if !scan.description.is_empty() {
        let _ = writeln!(h, "<p>{}</p>", esc(&scan.description));
    }
    h.push_str("<h2>Settings</h2>\n");
    let st = &scan.settings;
    let mut rows = vec![
        vec!["scan file".into(), format!("{} (sha256 {})", scan.path.display(), scan.file_sha256)],
        vec!["overrides".into(), if s.overrides.is_empty() { "none".into() } else { s.overrides.join("; ") }],
        vec!["backend".into(), s.backend_detail.clone()],
        vec![
            "grid".into(),
            grid.axes
                .iter()
                .map(|a| {
                    format!("{} from {} to {}, {} points", a.path.name(), fmt_clean(a.min), fmt_clean(a.max), a.points)
                })
                .collect::<Vec<_>>()
                .join("; "),
        ],
        vec![
            "simulation".into(),
            format!(
                "{:?}, dt {} s, t_end {} s, events {:?}",
                st.integrator,
                fmt_clean(st.dt_s),
                fmt_clean(st.t_end_s),
                st.events
            ),
        ],
        vec![
            "timings".into(),
            s.timings_s.entries().iter().map(|(k, v)| format!("{k} {v:.3} s")).collect::<Vec<_>>().join(", "),
        ],
    ];
    if !inputs.defaults_applied.is_empty() {
        rows.push(vec!["defaults applied".into(), inputs.defaults_applied.join(", ")]);
    }
    if !s.constant_metrics.is_empty() {
        rows.push(vec!["constant over the grid".into(), s.constant_metrics.join(", ")]);
    }
    table(&mut h, &["setting", "value"], &rows);
    h.push_str(
        "<h2>Inputs as resolved</h2>\n<p>The nominal design; scanned axes and design variables vary around it.</p>\n",
    );
    for (title, rows) in &inputs.sections {
        let _ = writeln!(h, "<h3>{}</h3>", esc(title));
        let rows: Vec<Vec<String>> = rows.iter().map(|r| r.to_vec()).collect();
        table(&mut h, &["quantity", "value", "unit", "datasheet form"], &rows);
    }
    h.push_str("<h2>Refined optima</h2>\n");
    let names: Vec<&str> = grid.axes.iter().map(|a| a.path.name()).collect();
    let mut head = vec!["objective"];
    head.extend(names.iter().copied());
    head.extend(["J", "what it is", "feasible", "at a bound", "termination"]);
    let rows: Vec<Vec<String>> = refs
        .iter()
        .map(|r| {
            let o = r.best();
            let mut row = vec![scan.objectives[r.objective].objective.name.clone()];
            row.extend(o.x.iter().map(|v| fmt_sig(*v, 6)));
            let feasible = scan.objectives[r.objective].objective.feasible(&o.metrics, &scan.settings);
            let key = crate::scan::summary::key_metrics(scan, &scan.objectives[r.objective].objective, |id| {
                o.metrics.value(id)
            });
            row.extend([
                fmt_sig(o.objective, 6),
                key.join(", "),
                if feasible { "yes".into() } else { "no".into() },
                if o.on_bound.is_empty() {
                    "no".into()
                } else {
                    o.on_bound
                        .iter()
                        .map(|(k, side)| format!("{} {side}", names.get(*k).unwrap_or(&"?")))
                        .collect::<Vec<_>>()
                        .join(", ")
                },
                o.termination.as_str().to_string(),
            ]);
            row
        })
        .collect();
    table(&mut h, &head, &rows);
    let gain = super::report::gearbox_gain_rows(scan, s);
    if !gain.is_empty() {
        h.push_str("<h2>What the gearbox buys</h2>\n<p>Each refined optimum against the best single ratio of the same car (one gear: no extra gear mass, no shift). Differences are gearbox minus single ratio.</p>\n");
        for (head_line, rows) in &gain {
            let _ = writeln!(h, "<p>{}</p>", esc(head_line));
            let rows: Vec<Vec<String>> = rows.iter().map(|r| r.to_vec()).collect();
            table(&mut h, &["quantity", "gearbox", "single ratio", "difference"], &rows);
        }
    }
    h.push_str("<h2>Interactive maps</h2>\n<p>Hover over a cell to read its design values, objective and metrics; click to pin a cell (click it again to unpin).");
    let sampled = grid.axes.iter().any(|a| a.points > MAX_MAP_CELLS_PER_AXIS);
    if sampled {
        let _ = write!(
            h,
            " The grid has more than {MAX_MAP_CELLS_PER_AXIS} points on an axis: the maps show every k-th cell of it, with that cell's exact values (grid.csv has every cell)."
        );
    }
    h.push_str("</p>\n");
    let along = |j: usize, dir: &str| {
        grid.axes.get(j).map_or(String::new(), |a| {
            format!("{dir}: {} from {} to {}", a.path.label(), fmt_clean(a.min), fmt_clean(a.max))
        })
    };
    let axes_note =
        [along(0, "across"), along(1, "up")].into_iter().filter(|s| !s.is_empty()).collect::<Vec<_>>().join("; ");
    let one_axis = grid.axes.len() == 1;
    let ch = if one_axis { 120 } else { 480 };
    for (o, spec) in scan.objectives.iter().enumerate() {
        let _ = writeln!(
            h,
            "<section class=\"map\" id=\"map-{o}\"><h3>{name}</h3><p class=\"axes\">{axes}</p><p class=\"key\" id=\"key-{o}\"></p><div class=\"row\">\
             <div class=\"plot\"><canvas class=\"yaxis\" id=\"yaxis-{o}\" width=\"64\" height=\"{ch}\"></canvas><canvas class=\"cells\" id=\"canvas-{o}\" width=\"480\" height=\"{ch}\"></canvas>\
             <canvas class=\"bar\" id=\"bar-{o}\" width=\"96\" height=\"{ch}\"></canvas><span></span><canvas class=\"xaxis\" id=\"xaxis-{o}\" width=\"480\" height=\"40\"></canvas><span></span></div>\
             <div class=\"panels\"><div class=\"info\" id=\"hover-{o}\"><b>hover</b>: move over the map</div><div class=\"info pinned\" id=\"pinned-{o}\"><b>pinned</b>: none</div></div></div></section>",
            name = esc(&spec.objective.name),
            axes = esc(&axes_note),
        );
    }
    h.push_str("<h2>Figures</h2>\n");
    for (img, png) in images {
        let b64 = base64::engine::general_purpose::STANDARD.encode(png);
        let _ = writeln!(
            h,
            "<figure><img alt=\"{f}\" src=\"data:image/png;base64,{b64}\"><figcaption><b>{f}</b>: {c}</figcaption></figure>",
            f = esc(&img.file),
            c = esc(&img.caption)
        );
    }
    h.push_str("<p>Data: grid.csv (one row per cell), summary.json (every start, optimum and timing).</p>\n");
    let _ = write!(
        h,
        "<script type=\"application/json\" id=\"scan-data\">{}</script>\n<script>{SCRIPT}</script>\n</body></html>\n",
        script_json(&map_data(scan, grid, refs))
    );
    h
}

/// Write `report.html`.
pub fn write_report_html(w: &Written<'_>, out: &Path) -> Result<()> {
    write_atomic(&out.join("report.html"), report_html(w).as_bytes())
}

const STYLE: &str = "body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:24px auto;max-width:1100px;padding:0 16px;color:#222}\
table{border-collapse:collapse;margin:8px 0 16px;max-width:100%}th,td{border:1px solid #ccc;padding:3px 8px;text-align:left;font-size:14px}td.long{overflow-wrap:anywhere}\
th{background:#f3f3f3}td:nth-child(2){font-variant-numeric:tabular-nums}\
.row{display:flex;gap:16px;align-items:flex-start;flex-wrap:wrap}canvas.cells{border:1px solid #000;cursor:crosshair;image-rendering:pixelated}\
.panels{display:flex;flex-direction:column;gap:8px;min-width:320px}.info{font-size:13px;border:1px solid #ddd;padding:6px;background:#fafafa}\
.info table{margin:4px 0}.info td{font-size:12px;padding:1px 6px}.pinned{background:#fff7e6}\
p.axes,p.key{font-size:13px;color:#555;margin:2px 0 6px}.plot{display:grid;grid-template-columns:64px 480px 96px;align-items:start}figure{margin:16px 0}figure img{max-width:100%;border:1px solid #eee}figcaption{font-size:13px;color:#555}";

/// The page's script: decodes the maps, draws them in viridis (the colour scale of the PNG
/// heatmaps), and fills the hover and pinned panels.
const SCRIPT: &str = r##"
"use strict";
(function () {
  const data = JSON.parse(document.getElementById("scan-data").textContent);
  const f32 = (b64) => { const s = atob(b64); const u = new Uint8Array(s.length); for (let i = 0; i < s.length; i++) u[i] = s.charCodeAt(i); return new Float32Array(u.buffer); };
  const V = [[68,1,84],[72,36,117],[65,68,135],[53,95,141],[42,120,142],[33,145,140],[34,168,132],[68,191,112],[122,209,81],[189,223,38],[253,231,37]];
  const viridis = (t) => { t = Math.min(1, Math.max(0, isFinite(t) ? t : 0)); const x = t * 10, k = Math.min(9, Math.floor(x)), f = x - k; return V[k].map((a, j) => Math.round(a + f * (V[k + 1][j] - a))); };
  const fmt = (v) => { if (!isFinite(v)) return "not reached"; const a = Math.abs(v); if (a !== 0 && (a >= 1e6 || a < 1e-3)) return v.toExponential(4); return String(Number(v.toPrecision(6))); };
  const nx = data.nx, ny = data.ny;
  // Ticks at 1, 2, 5 x 10^k steps, as the PNG figures place them.
  const nice = (lo, hi, n) => { if (!(hi > lo)) return [lo]; const raw = (hi - lo) / n, mag = Math.pow(10, Math.floor(Math.log10(raw))); const step = [1, 2, 5, 10].map((m) => m * mag).find((q) => q >= raw); const out = []; for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9 && out.length < 60; v += step) out.push(Math.abs(v) < step * 1e-9 ? 0 : v); return out; };
  const fmtTick = (v) => { const a = Math.abs(v); if (a === 0) return "0"; if (a >= 1e5 || a < 1e-3) return v.toExponential(1); return String(Number(v.toPrecision(4))); };
  // Where value v lies along a carried axis, as a fraction of the map: between the centres
  // of the carried cells (in log space on a log axis), extended by the end segments.
  const frac = (a, v) => {
    const t = a.log ? (x) => Math.log10(x) : (x) => x, n = a.values.length;
    if (n === 1) return 0.5;
    const u = t(v);
    let k = 0;
    while (k < n - 2 && u > t(a.values[k + 1])) k++;
    const p = t(a.values[k]), q = t(a.values[k + 1]);
    return (k + 0.5 + (q !== p ? (u - p) / (q - p) : 0)) / n;
  };
  const ticksOf = (a) => { const lo = a.values[0], hi = a.values[a.values.length - 1]; return nice(Math.min(lo, hi), Math.max(lo, hi), 6).filter((v) => { const f = frac(a, v); return f >= 0 && f <= 1; }); };
  const axisX = (c, a) => { const g = c.getContext("2d"); g.font = "12px sans-serif"; g.fillStyle = "#222"; g.textAlign = "center"; const t = ticksOf(a); t.forEach((v) => { const x = frac(a, v) * c.width; g.fillRect(Math.round(x), 0, 1, 5); g.fillText(fmtTick(v), Math.min(c.width - 14, Math.max(14, x)), 18); }); g.fillText(a.label, c.width / 2, 36); c.dataset.ticks = t.length; };
  const axisY = (c, a) => { const g = c.getContext("2d"); g.font = "12px sans-serif"; g.fillStyle = "#222"; g.textAlign = "right"; g.textBaseline = "middle"; const t = ticksOf(a); t.forEach((v) => { const y = (1 - frac(a, v)) * c.height; g.fillRect(c.width - 5, Math.round(y), 5, 1); g.fillText(fmtTick(v), c.width - 8, Math.min(c.height - 6, Math.max(6, y))); }); c.dataset.ticks = t.length; };
  const colourBar = (c, o) => {
    const g = c.getContext("2d"), h = c.height, top = 6, bot = h - 6;
    for (let y = top; y < bot; y++) { const col = viridis((bot - 1 - y) / (bot - top - 1)); g.fillStyle = "rgb(" + col.join(",") + ")"; g.fillRect(6, y, 16, 1); }
    g.strokeStyle = "#000"; g.strokeRect(5.5, top - 0.5, 17, bot - top + 1);
    g.font = "12px sans-serif"; g.fillStyle = "#222"; g.textBaseline = "middle";
    // A log scale: ticks at 1, 2, 5 x 10^k (every integer multiple on a narrow one, only the
    // powers of ten on a wide one), as the PNG colour bars.
    const logTicks = () => { const inside = (m) => { const out = []; for (let k = Math.floor(o.lo) - 1; k <= Math.ceil(o.hi); k++) m.forEach((f) => { const u = Math.log10(f) + k; if (u >= o.lo - 1e-9 && u <= o.hi + 1e-9) out.push(u); }); return out; }; let t = inside([1, 2, 5]); if (t.length < 3) t = inside([1, 2, 3, 4, 5, 6, 7, 8, 9]); if (t.length > 8) t = inside([1]); return t.length >= 2 ? t : nice(o.lo, o.hi, 5); };
    const t = !(o.hi > o.lo) ? [o.lo] : o.log ? logTicks() : nice(o.lo, o.hi, 5);
    t.forEach((u) => { const y = bot - (o.hi > o.lo ? (u - o.lo) / (o.hi - o.lo) : 0.5) * (bot - top); g.fillRect(22, Math.round(y), 4, 1); g.fillText(fmtTick(o.log ? Math.pow(10, u) : u), 29, y); });
    c.dataset.ticks = t.length;
  };
  const star = (g, x, y, r) => { g.beginPath(); for (let k = 0; k < 10; k++) { const q = k % 2 ? r * 0.45 : r, a = -Math.PI / 2 + k * Math.PI / 5; g.lineTo(x + q * Math.cos(a), y + q * Math.sin(a)); } g.closePath(); g.fillStyle = "red"; g.fill(); g.strokeStyle = "white"; g.lineWidth = 1.5; g.stroke(); };
  const metrics = data.metrics.map((m) => ({ name: m.name, label: m.label, v: f32(m.values) }));
  const cellInfo = (o, k) => {
    const ix = k % nx, iy = Math.floor(k / nx);
    const rows = [];
    const idx = [ix, iy];
    data.axes.forEach((a, j) => rows.push([a.name, fmt(a.values[idx[j]]), "axis"]));
    rows.push([o.name + " [" + o.unit + "]", fmt(o.v[k]), "objective"]);
    metrics.forEach((m) => rows.push([m.name, fmt(m.v[k]), m.label]));
    const cell = data.axes.map((a, j) => a.index[idx[j]]).join(",");
    return { cell, rows };
  };
  const render = (el, title, info) => {
    el.dataset.cell = info ? info.cell : "";
    el.innerHTML = "";
    const b = document.createElement("b"); b.textContent = title + (info ? ": cell (" + info.cell + ")" : ": none"); el.appendChild(b);
    if (!info) return;
    const t = document.createElement("table");
    info.rows.forEach((r) => { const tr = document.createElement("tr"); tr.dataset.key = r[0]; r.forEach((c, j) => { const td = document.createElement("td"); td.textContent = c; if (j === 1) td.className = "v"; tr.appendChild(td); }); t.appendChild(tr); });
    el.appendChild(t);
  };
  data.objectives.forEach((o, oi) => {
    o.v = f32(o.values);
    const cv = document.getElementById("canvas-" + oi);
    const hover = document.getElementById("hover-" + oi), pinned = document.getElementById("pinned-" + oi);
    const ctx = cv.getContext("2d");
    const img = ctx.createImageData(nx, ny);
    const bad = o.infeasible ? atob(o.infeasible) : "";
    const lo = o.lo, hi = o.hi;
    for (let iy = 0; iy < ny; iy++) for (let ix = 0; ix < nx; ix++) {
      const k = ix + nx * iy, v = o.v[k];
      let c = [204, 204, 204];
      if (isFinite(v)) { const u = o.log ? Math.log10(Math.max(v, 1e-300)) : v; c = viridis(hi > lo ? (u - lo) / (hi - lo) : 0.5); }
      const p = 4 * (ix + nx * (ny - 1 - iy));
      img.data[p] = c[0]; img.data[p + 1] = c[1]; img.data[p + 2] = c[2]; img.data[p + 3] = 255;
    }
    const off = document.createElement("canvas"); off.width = nx; off.height = ny; off.getContext("2d").putImageData(img, 0, 0);
    // Hatching: white diagonals over the cells that fail a constraint, as in the PNG maps.
    const tile = document.createElement("canvas"); tile.width = 6; tile.height = 6;
    const tc = tile.getContext("2d"); tc.strokeStyle = "white"; tc.lineWidth = 1; tc.beginPath(); tc.moveTo(0, 6); tc.lineTo(6, 0); tc.stroke();
    const hatch = ctx.createPattern(tile, "repeat");
    const cw = cv.width / nx, chh = cv.height / ny;
    const best = o.best ? data.axes.map((a, j) => frac(a, o.best[j])) : null;
    let pin = -1;
    const draw = () => {
      ctx.imageSmoothingEnabled = false; ctx.drawImage(off, 0, 0, cv.width, cv.height);
      if (bad) { ctx.fillStyle = hatch; for (let k = 0; k < bad.length; k++) if (bad.charCodeAt(k)) { const ix = k % nx, iy = Math.floor(k / nx); ctx.fillRect(ix * cw, (ny - 1 - iy) * chh, cw, chh); } }
      if (best) { const px = best[0] * cv.width, py = data.axes.length > 1 ? (1 - best[1]) * cv.height : cv.height / 2; star(ctx, px, py, 10); cv.dataset.optimum = Math.round(px) + "," + Math.round(py); }
      if (pin >= 0) { const ix = pin % nx, iy = Math.floor(pin / nx); const w = cv.width / nx, h = cv.height / ny; ctx.strokeStyle = "red"; ctx.lineWidth = 2; ctx.strokeRect(ix * w + 1, (ny - 1 - iy) * h + 1, Math.max(w - 2, 3), Math.max(h - 2, 3)); }
    };
    const at = (ev) => { const r = cv.getBoundingClientRect(); const ix = Math.min(nx - 1, Math.max(0, Math.floor((ev.clientX - r.left) / r.width * nx))); const iyTop = Math.min(ny - 1, Math.max(0, Math.floor((ev.clientY - r.top) / r.height * ny))); return ix + nx * (ny - 1 - iyTop); };
    cv.addEventListener("mousemove", (ev) => render(hover, "hover", cellInfo(o, at(ev))));
    cv.addEventListener("click", (ev) => { const k = at(ev); pin = pin === k ? -1 : k; render(pinned, "pinned", pin >= 0 ? cellInfo(o, pin) : null); draw(); });
    draw();
    axisX(document.getElementById("xaxis-" + oi), data.axes[0]);
    if (data.axes.length > 1) axisY(document.getElementById("yaxis-" + oi), data.axes[1]);
    colourBar(document.getElementById("bar-" + oi), o);
    const key = ["colour: " + o.name + " [" + o.unit + "]" + (o.log ? " (log scale)" : ""), "grey: not reached"];
    if (o.hatch) key.push("hatched: " + o.hatch);
    if (best) key.push("star: the refined optimum");
    document.getElementById("key-" + oi).textContent = key.join("; ");
  });
  document.body.dataset.ready = "1";
})();
"##;
