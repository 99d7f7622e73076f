//! Objective and metric landscapes of a 2-D scan: viridis cells, axes with ticks and units,
//! a colour bar (linear or log), "not reached" cells in their own colour with a legend,
//! labelled iso-lines, Nelder–Mead paths with their end points, the overall best and
//! labelled reference points.

use super::canvas::*;

/// Maps an axis value to a fraction of the plot width: cell centres at `(j + ½)/n`.
#[derive(Debug, Clone, Copy)]
pub struct AxisMap {
    pub first: f64,
    pub last: f64,
    pub n: usize,
    pub log: bool,
}

impl AxisMap {
    pub fn frac(&self, v: f64) -> f64 {
        let u = |x: f64| if self.log { x.ln() } else { x };
        let span = u(self.last) - u(self.first);
        let t = if span == 0.0 { 0.5 } else { (u(v) - u(self.first)) / span };
        (t * (self.n - 1) as f64 + 0.5) / self.n as f64
    }

    /// Axis value at a fraction (inverse of [`AxisMap::frac`]).
    pub fn value(&self, f: f64) -> f64 {
        let t = (f * self.n as f64 - 0.5) / (self.n - 1) as f64;
        if self.log {
            (self.first.ln() + t * (self.last.ln() - self.first.ln())).exp()
        } else {
            self.first + t * (self.last - self.first)
        }
    }
}

/// An iso-line overlay: segments from [`contour_segments`], computed once per scan.
#[derive(Clone)]
pub struct ContourOverlay {
    pub segments: Vec<((f64, f64), (f64, f64))>,
    pub label: String,
    pub color: Color,
}

/// A Nelder–Mead search to draw: its path (data coordinates) ends at its optimum.
pub struct SearchPath {
    pub points: Vec<(f64, f64)>,
}

pub struct HeatmapSpec {
    pub title: String,
    pub subtitle: String,
    pub x_label: String,
    pub y_label: String,
    pub bar_label: String,
    pub x: AxisMap,
    pub y: AxisMap,
    /// Cell `ix + nx * iy`; `None`: not reached.
    pub values: Vec<Option<f64>>,
    pub log_color: bool,
    pub contours: Vec<ContourOverlay>,
    pub paths: Vec<SearchPath>,
    pub best: Option<(f64, f64)>,
    pub references: Vec<(String, f64, f64)>,
    /// Cells that violate a constraint of the objective, hatched (empty: none).
    pub infeasible: Vec<bool>,
    /// What the grey cells mean in the legend ("not reached").
    pub grey_label: String,
    /// The colour scale's ends in value units (`None`: the whole range of the values);
    /// values beyond are drawn in the end colours, and the bar says so.
    pub color_range: Option<(f64, f64)>,
    /// Data points drawn as small dots `(x, y, colour)` (operating points of a motor map).
    pub dots: Vec<(f64, f64, Color)>,
}

/// Where things are on the image (for overlays and tests).
#[derive(Debug, Clone, Copy)]
pub struct Geometry {
    pub x0: i32,
    pub y0: i32,
    pub w: i32,
    pub h: i32,
    pub bar_x: i32,
    /// Colour-scale range (in log10 units when `log`).
    pub lo: f64,
    pub hi: f64,
    pub log: bool,
}

impl Geometry {
    /// Pixel centre of cell (ix, iy).
    pub fn cell_px(&self, ix: usize, iy: usize, nx: usize, ny: usize) -> (i32, i32) {
        let px = self.x0 + (((ix as f64 + 0.5) / nx as f64) * self.w as f64) as i32;
        let py = self.y0 + self.h - 1 - (((iy as f64 + 0.5) / ny as f64) * self.h as f64) as i32;
        (px, py)
    }

    pub fn frac_px(&self, fx: f64, fy: f64) -> (i32, i32) {
        (self.x0 + (fx * self.w as f64).round() as i32, self.y0 + self.h - (fy * self.h as f64).round() as i32)
    }

    /// Colour-map position of a value.
    pub fn t(&self, v: f64) -> f64 {
        let u = if self.log { v.max(1e-300).log10() } else { v };
        if self.hi > self.lo { (u - self.lo) / (self.hi - self.lo) } else { 0.5 }
    }
}

/// Colour range over the reached values (log10 when `log`; non-positive values are left out
/// of a log range and drawn at its bottom).
pub fn color_range(values: &[Option<f64>], log: bool) -> (f64, f64) {
    let it = values
        .iter()
        .flatten()
        .filter(|v| v.is_finite() && (!log || **v > 0.0))
        .map(|v| if log { v.log10() } else { *v });
    let (lo, hi) = it.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi > lo { (lo, hi) } else { (lo - 0.5, hi + 0.5) }
}

/// Marching squares on cell centres: segments at `level`, in fractions of the plot.
pub fn contour_segments(values: &[Option<f64>], nx: usize, ny: usize, level: f64) -> Vec<((f64, f64), (f64, f64))> {
    let mut segs = Vec::new();
    let at = |i: usize, j: usize| values[i + nx * j];
    for j in 0..ny.saturating_sub(1) {
        for i in 0..nx.saturating_sub(1) {
            let (Some(a), Some(b), Some(c), Some(d)) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)) else {
                continue;
            };
            // Corners in order around the square: (i,j) (i+1,j) (i+1,j+1) (i,j+1).
            let corners = [
                (i as f64, j as f64, a),
                (i as f64 + 1.0, j as f64, b),
                (i as f64 + 1.0, j as f64 + 1.0, c),
                (i as f64, j as f64 + 1.0, d),
            ];
            let mut pts = Vec::with_capacity(4);
            for e in 0..4 {
                let (x0, y0, v0) = corners[e];
                let (x1, y1, v1) = corners[(e + 1) % 4];
                if (v0 < level) != (v1 < level) {
                    let t = (level - v0) / (v1 - v0);
                    let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
                    pts.push(((x + 0.5) / nx as f64, (y + 0.5) / ny as f64));
                }
            }
            for p in pts.chunks(2) {
                if p.len() == 2 {
                    segs.push((p[0], p[1]));
                }
            }
        }
    }
    segs
}

/// Ticks of a log colour scale spanning `10^lo ..= 10^hi`: 1, 2, 5 per decade (only 1 per
/// decade where that would be more than 8), labelled with the values themselves.
pub fn log_ticks(lo: f64, hi: f64) -> Vec<(f64, String)> {
    let mut all = Vec::new();
    let mut ones = Vec::new();
    for d in (lo.floor() as i32)..=(hi.ceil() as i32) {
        for m in [1.0, 2.0, 5.0] {
            let u = (m * 10f64.powi(d)).log10();
            if u >= lo - 1e-9 && u <= hi + 1e-9 {
                let label = if (-3..=4).contains(&d) { fmt_tick(10f64.powf(u)) } else { format!("{m:.0}e{d}") };
                if m == 1.0 {
                    ones.push((u, label.clone()));
                }
                all.push((u, label));
            }
        }
    }
    let pick = if all.len() > 8 { ones } else { all };
    if pick.len() > 8 {
        let step = pick.len().div_ceil(8);
        return pick.into_iter().step_by(step).collect();
    }
    pick
}

const W: u32 = 800;
const H: u32 = 660;

/// Render a heatmap. Returns the canvas and its geometry.
pub fn render(spec: &HeatmapSpec) -> (Canvas, Geometry) {
    let mut cv = Canvas::new(W, H);
    let full = color_range(&spec.values, spec.log_color);
    let (lo, hi) = match spec.color_range {
        Some((a, b)) if spec.log_color && a > 0.0 && b > a => (a.log10(), b.log10()),
        Some((a, b)) if !spec.log_color && b > a => (a, b),
        _ => full,
    };
    let g = Geometry { x0: 96, y0: 72, w: 480, h: 480, bar_x: 612, lo, hi, log: spec.log_color };
    let (nx, ny) = (spec.x.n, spec.y.n);
    // Cells.
    for py in 0..g.h {
        let iy = ny - 1 - ((py as usize * ny) / g.h as usize).min(ny - 1);
        for px in 0..g.w {
            let ix = ((px as usize * nx) / g.w as usize).min(nx - 1);
            let c = match spec.values[ix + nx * iy] {
                Some(v) => viridis(g.t(v)),
                None => NOT_REACHED,
            };
            // Infeasible cells: white diagonal hatching over the colour.
            let hatch = spec.infeasible.get(ix + nx * iy).copied().unwrap_or(false) && (px + py) % 8 < 2;
            cv.px(g.x0 + px, g.y0 + py, if hatch { WHITE } else { c });
        }
    }
    cv.frame(g.x0 - 1, g.y0 - 1, g.x0 + g.w, g.y0 + g.h, BLACK);
    // Titles.
    cv.title(g.x0, 10, &spec.title, W as i32 - g.x0 - 8);
    for (k, line) in wrap(&spec.subtitle, ((W as i32 - g.x0 - 10) / 8) as usize).iter().take(3).enumerate() {
        cv.text(g.x0, 32 + 11 * k as i32, line, 1, GREY);
    }
    // X axis ticks.
    let xt = ticks(spec.x.first.min(spec.x.last), spec.x.first.max(spec.x.last), 6);
    for v in xt {
        let f = spec.x.frac(v);
        if !(0.0..=1.0).contains(&f) {
            continue;
        }
        let (px, _) = g.frac_px(f, 0.0);
        cv.line(px, g.y0 + g.h, px, g.y0 + g.h + 5, BLACK, 1);
        let s = fmt_tick(v);
        cv.text(px - text_width(&s, 1) / 2, g.y0 + g.h + 9, &s, 1, BLACK);
    }
    let xl = &spec.x_label;
    cv.text(g.x0 + g.w / 2 - text_width(xl, 2) / 2, g.y0 + g.h + 24, xl, 2, BLACK);
    // Y axis ticks.
    let yt = ticks(spec.y.first.min(spec.y.last), spec.y.first.max(spec.y.last), 6);
    for v in yt {
        let f = spec.y.frac(v);
        if !(0.0..=1.0).contains(&f) {
            continue;
        }
        let (_, py) = g.frac_px(0.0, f);
        cv.line(g.x0 - 6, py, g.x0 - 1, py, BLACK, 1);
        let s = fmt_tick(v);
        cv.text(g.x0 - 9 - text_width(&s, 1), py - 4, &s, 1, BLACK);
    }
    let yl = &spec.y_label;
    cv.text_vertical(14, g.y0 + g.h / 2 + text_width(yl, 2) / 2, yl, 2, BLACK);
    // Colour bar.
    for py in 0..g.h {
        let t = 1.0 - py as f64 / (g.h - 1) as f64;
        cv.rect(g.bar_x, g.y0 + py, g.bar_x + 20, g.y0 + py, viridis(t));
    }
    cv.frame(g.bar_x - 1, g.y0 - 1, g.bar_x + 21, g.y0 + g.h, BLACK);
    // Tick positions in colour-scale units (log10 for a log scale) and their labels.
    let bar_ticks: Vec<(f64, String)> = if spec.log_color {
        log_ticks(lo, hi)
    } else {
        ticks(lo, hi, 6).into_iter().map(|u| (u, fmt_tick(u))).collect()
    };
    for (u, s) in bar_ticks {
        let t = if hi > lo { (u - lo) / (hi - lo) } else { 0.5 };
        let py = g.y0 + g.h - 1 - (t * (g.h - 1) as f64).round() as i32;
        cv.line(g.bar_x + 21, py, g.bar_x + 25, py, BLACK, 1);
        cv.text(g.bar_x + 28, py - 4, &s, 1, BLACK);
    }
    // Values beyond the scale's ends are drawn in the end colours: say so at the bar.
    if full.1 > hi + 1e-12 * hi.abs().max(1.0) {
        cv.text(g.bar_x - 4, g.y0 - 12, "more", 1, GREY);
    }
    if full.0 < lo - 1e-12 * lo.abs().max(1.0) {
        cv.text(g.bar_x - 4, g.y0 + g.h + 4, "less", 1, GREY);
    }
    let bl = if spec.log_color { format!("{} (log)", spec.bar_label) } else { spec.bar_label.clone() };
    cv.text_vertical(W as i32 - 26, g.y0 + g.h / 2 + text_width(&bl, 1) / 2, &bl, 1, BLACK);
    // Iso-lines with labels.
    for c in &spec.contours {
        let segs = &c.segments;
        for (a, b) in segs {
            let (p, q) = (g.frac_px(a.0, a.1), g.frac_px(b.0, b.1));
            cv.line(p.0, p.1, q.0, q.1, c.color, 2);
        }
        if let Some((a, _)) = segs.get(segs.len() * 2 / 3) {
            let (px, py) = g.frac_px(a.0, a.1);
            let x = px.min(g.x0 + g.w - text_width(&c.label, 1) - 4).max(g.x0 + 2);
            cv.label(x, (py - 12).max(g.y0 + 2), &c.label, 1, BLACK, WHITE);
        }
    }
    for (x, y, c) in &spec.dots {
        let (fx, fy) = (spec.x.frac(*x), spec.y.frac(*y));
        if (0.0..=1.0).contains(&fx) && (0.0..=1.0).contains(&fy) {
            let (px, py) = g.frac_px(fx, fy);
            cv.rect(px - 1, py - 1, px + 1, py + 1, *c);
        }
    }
    // Searches: path in white, start circle, end cross.
    for s in &spec.paths {
        let pts: Vec<(i32, i32)> = s.points.iter().map(|p| g.frac_px(spec.x.frac(p.0), spec.y.frac(p.1))).collect();
        cv.lines(&pts, WHITE, 2);
        if let (Some(a), Some(b)) = (pts.first(), pts.last()) {
            cv.circle(a.0, a.1, 5, WHITE, false);
            cv.cross(b.0, b.1, 5, ORANGE, 2);
        }
    }
    for (label, x, y) in &spec.references {
        let (px, py) = g.frac_px(spec.x.frac(*x), spec.y.frac(*y));
        cv.diamond(px, py, 7, MAGENTA, BLACK);
        cv.label(px + 10, py - 4, label, 1, BLACK, WHITE);
    }
    if let Some((x, y)) = spec.best {
        let (px, py) = g.frac_px(spec.x.frac(x), spec.y.frac(y));
        cv.star(px, py, 9, RED, WHITE);
    }
    // Legend.
    let ly = g.y0 + g.h + 48;
    let mut lx = g.x0;
    // The grey entry only where grey cells are drawn.
    if spec.values.iter().any(Option::is_none) {
        cv.rect(lx, ly, lx + 14, ly + 10, NOT_REACHED);
        cv.frame(lx, ly, lx + 14, ly + 10, BLACK);
        lx += 20 + cv.text(lx + 20, ly + 1, &spec.grey_label, 1, BLACK) + 16;
    }
    if !spec.paths.is_empty() {
        cv.rect(lx, ly - 3, lx + 14, ly + 13, GREY);
        cv.circle(lx + 7, ly + 5, 5, WHITE, false);
        lx += 20 + cv.text(lx + 20, ly + 1, "start", 1, BLACK) + 12;
        cv.rect(lx, ly - 3, lx + 14, ly + 13, GREY);
        cv.cross(lx + 7, ly + 5, 5, ORANGE, 2);
        lx += 20 + cv.text(lx + 20, ly + 1, "Nelder-Mead optimum", 1, BLACK) + 12;
    }
    if spec.infeasible.iter().any(|&b| b) {
        cv.rect(lx, ly, lx + 14, ly + 10, GREY);
        for k in [3, 7, 11] {
            cv.line(lx + k - 2, ly + 8, lx + k + 2, ly + 2, WHITE, 1);
        }
        cv.frame(lx, ly, lx + 14, ly + 10, BLACK);
        lx += 20 + cv.text(lx + 20, ly + 1, "infeasible", 1, BLACK) + 12;
    }
    if spec.best.is_some() {
        cv.star(lx + 7, ly + 5, 7, RED, GREY);
        lx += 20 + cv.text(lx + 20, ly + 1, "best", 1, BLACK) + 12;
    }
    if !spec.references.is_empty() {
        cv.diamond(lx + 7, ly + 5, 6, MAGENTA, BLACK);
        cv.text(lx + 20, ly + 1, "reference", 1, BLACK);
    }
    (cv, g)
}
