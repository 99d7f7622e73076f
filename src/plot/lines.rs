//! Line plots: one or more stacked panels sharing an x axis — a metric or objective along a
//! 1-D scan (like the paper's gear-ratio studies), or a trace against time (Fig. 8). Gaps
//! where a value is missing (not reached).

use super::canvas::*;

pub struct Series {
    pub points: Vec<(f64, Option<f64>)>,
    pub color: Color,
}

pub struct Panel {
    pub y_label: String,
    pub series: Vec<Series>,
    /// Vertical markers: x, label, colour.
    pub vlines: Vec<(f64, String, Color)>,
    /// Point markers (x, y, label).
    pub markers: Vec<(f64, f64, String)>,
}

pub struct LinePlot {
    pub title: String,
    pub subtitle: String,
    /// Series named by colour (a line swatch and its name), under the title, wrapped in rows.
    pub legend: Vec<(String, Color)>,
    pub x_label: String,
    pub panels: Vec<Panel>,
}

const W: i32 = 800;
const PANEL_H: i32 = 190;

/// Where a panel's plot area is.
#[derive(Debug, Clone, Copy)]
pub struct PanelGeometry {
    pub x0: i32,
    pub y0: i32,
    pub w: i32,
    pub h: i32,
}

pub fn render(p: &LinePlot) -> (Canvas, Vec<PanelGeometry>) {
    let n = p.panels.len().max(1) as i32;
    let th = text_height(1);
    // The legend's rows, below the subtitle's lines.
    let sub_lines = wrap_px(&p.subtitle, W - 100, 1).into_iter().take(2).collect::<Vec<_>>();
    let mut rows: Vec<Vec<usize>> = Vec::new();
    let mut used = W;
    for (k, (label, _)) in p.legend.iter().enumerate() {
        let need = 30 + text_width(label, 1) + 14;
        if used + need > W - 98 || rows.is_empty() {
            rows.push(Vec::new());
            used = 0;
        }
        used += need;
        rows.last_mut().expect("a row").push(k);
    }
    let legend_y = 34 + (th + 1) * sub_lines.len() as i32 + 2;
    let top = if rows.is_empty() { 64 } else { (legend_y + rows.len() as i32 * (th + 6) + 10).max(64) };
    let gap = 22;
    let h_total = top + n * PANEL_H + (n - 1) * gap + 70;
    let mut cv = Canvas::new(W as u32, h_total as u32);
    cv.title(90, 10, &p.title, W - 98);
    for (k, line) in sub_lines.iter().enumerate() {
        cv.text(90, 34 + (th + 1) * k as i32, line, 1, GREY);
    }
    for (r, row) in rows.iter().enumerate() {
        let (mut lx, ly) = (90, legend_y + r as i32 * (th + 6));
        for &k in row {
            let (label, color) = &p.legend[k];
            cv.line(lx, ly + th / 2, lx + 22, ly + th / 2, *color, 3);
            lx += 30 + cv.text(lx + 30, ly, label, 1, BLACK) + 14;
        }
    }
    let xs: Vec<f64> =
        p.panels.iter().flat_map(|q| q.series.iter().flat_map(|s| s.points.iter().map(|pt| pt.0))).collect();
    let (xlo, xhi) = xs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
    let (xlo, xhi) = if xhi > xlo { (xlo, xhi) } else { (xlo - 0.5, xlo + 0.5) };
    let mut geos = Vec::new();
    for (k, panel) in p.panels.iter().enumerate() {
        let g = PanelGeometry { x0: 90, y0: top + k as i32 * (PANEL_H + gap), w: W - 130, h: PANEL_H };
        let ys: Vec<f64> =
            panel.series.iter().flat_map(|s| s.points.iter().filter_map(|pt| pt.1)).filter(|v| v.is_finite()).collect();
        let (mut ylo, mut yhi) = ys.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
        if !ylo.is_finite() {
            (ylo, yhi) = (0.0, 1.0);
        }
        let pad = if yhi > ylo { 0.05 * (yhi - ylo) } else { 0.5 };
        let (ylo, yhi) = (ylo - pad, yhi + pad);
        let mx = |x: f64| g.x0 + ((x - xlo) / (xhi - xlo) * (g.w - 1) as f64).round() as i32;
        let my = |y: f64| g.y0 + g.h - 1 - ((y - ylo) / (yhi - ylo) * (g.h - 1) as f64).round() as i32;
        // Six steps asked: at least four ticks on any range (four asked gave 0 and 100
        // only on a 0-200 km/h speed axis).
        // Whole numbers only where every value is one (the gear panel); a tick is whole
        // within the rounding of its sum of steps.
        let whole = ys.iter().all(|v| v.fract() == 0.0);
        let near_whole = |v: &f64| (v - v.round()).abs() < 1e-9;
        for v in ticks(ylo, yhi, 6)
            .into_iter()
            .filter(|v| !whole || near_whole(v))
            .map(|v| if whole { v.round() } else { v })
        {
            let py = my(v);
            cv.line(g.x0, py, g.x0 + g.w - 1, py, LIGHT, 1);
            cv.line(g.x0 - 5, py, g.x0 - 1, py, BLACK, 1);
            let s = fmt_tick(v);
            cv.text(g.x0 - 8 - text_width(&s, 1), py - th / 2, &s, 1, BLACK);
        }
        for v in ticks(xlo, xhi, 8) {
            let px = mx(v);
            cv.line(px, g.y0, px, g.y0 + g.h - 1, LIGHT, 1);
            cv.line(px, g.y0 + g.h, px, g.y0 + g.h + 4, BLACK, 1);
            let s = fmt_tick(v);
            cv.text(px - text_width(&s, 1) / 2, g.y0 + g.h + 6, &s, 1, BLACK);
        }
        // Where the first series is not reached: shaded and labelled, instead of the line
        // simply stopping.
        if let Some(s0) = panel.series.first() {
            let missing = |pt: &(f64, Option<f64>)| !pt.1.is_some_and(f64::is_finite);
            let mut k = 0;
            let pts = &s0.points;
            let mut labelled = false;
            while k < pts.len() {
                if !missing(&pts[k]) {
                    k += 1;
                    continue;
                }
                let start = k;
                while k < pts.len() && missing(&pts[k]) {
                    k += 1;
                }
                // From halfway to the previous point to halfway to the next one.
                let left = if start > 0 { 0.5 * (pts[start - 1].0 + pts[start].0) } else { pts[start].0 };
                let right = if k < pts.len() { 0.5 * (pts[k - 1].0 + pts[k].0) } else { pts[k - 1].0 };
                let (a, b) = (mx(left).max(g.x0), mx(right).min(g.x0 + g.w - 1));
                cv.rect(a, g.y0, b.max(a + 1), g.y0 + g.h - 1, NOT_REACHED);
                if !labelled && b - a > text_width("not reached", 1) + 4 {
                    cv.text(a + 3, g.y0 + 4, "not reached", 1, GREY);
                    labelled = true;
                }
            }
        }
        cv.frame(g.x0 - 1, g.y0 - 1, g.x0 + g.w, g.y0 + g.h, BLACK);
        cv.text_vertical(8, g.y0 + g.h / 2 + text_width(&panel.y_label, 1) / 2, &panel.y_label, 1, BLACK);
        for s in &panel.series {
            let mut run: Vec<(i32, i32)> = Vec::new();
            for pt in &s.points {
                match pt.1 {
                    Some(y) if y.is_finite() => run.push((mx(pt.0), my(y))),
                    _ => {
                        cv.lines(&run, s.color, 2);
                        run.clear();
                    }
                }
            }
            cv.lines(&run, s.color, 2);
            if s.points.len() == 1 {
                for p in &run {
                    cv.circle(p.0, p.1, 3, s.color, true);
                }
            }
        }
        // A marker line shared by several panels is labelled in the first of them only.
        let mut row = 0;
        for (x, label, c) in &panel.vlines {
            let px = mx(*x);
            if px >= g.x0 && px < g.x0 + g.w {
                cv.line(px, g.y0, px, g.y0 + g.h - 1, *c, 1);
                let shown_above = p.panels[..k].iter().any(|q| q.vlines.iter().any(|v| v.0 == *x && &v.1 == label));
                if !shown_above {
                    let ly = g.y0 + g.h - th - 6 - (th + 4) * row;
                    cv.label((px + 4).min(g.x0 + g.w - text_width(label, 1) - 2), ly, label, 1, *c, WHITE);
                    row += 1;
                }
            }
        }
        for (x, y, _) in &panel.markers {
            let (px, py) = (mx(*x), my(*y));
            cv.diamond(px, py, 6, MAGENTA, BLACK);
            cv.place(BoxKind::Marker, "marker", (px - 7, py - 7, px + 7, py + 7));
        }
        for (x, y, label) in &panel.markers {
            if !label.is_empty() {
                cv.label_near((mx(*x), my(*y)), 7, label, (g.x0, g.y0, g.x0 + g.w - 1, g.y0 + g.h - 1));
            }
        }
        geos.push(g);
    }
    let last = geos.last().copied().unwrap_or(PanelGeometry { x0: 90, y0: top, w: W - 130, h: PANEL_H });
    cv.text(last.x0 + last.w / 2 - text_width(&p.x_label, 2) / 2, last.y0 + last.h + 26, &p.x_label, 2, BLACK);
    (cv, geos)
}
