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
    /// The legend entry of the family this line belongs to ("t100 = 4, 6 s"); lines of one
    /// family share it.
    pub family: String,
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
    /// What the hatching means in the legend: the constraints the hatched cells fail
    /// (every one, also those whose boundary is no line on the map: a speed the cells never
    /// reach, a miss that is zero on one side).
    pub hatch_label: String,
    /// What the grey cells mean in the legend ("not reached").
    pub grey_label: String,
    /// The colour scale's ends in value units (`None`: the whole range of the values);
    /// values beyond are drawn in the end colours, and the bar says so.
    pub color_range: Option<(f64, f64)>,
    /// Data points drawn as squares `(x, y, colour, half side in px)` (operating points of a
    /// motor map, sized by the energy through them).
    pub dots: Vec<(f64, f64, Color, i32)>,
    /// The size of `values` (and `infeasible`) where it is not the axes' `n`: a grid larger
    /// than the plot reduced to its pixel raster ([`raster_indices`]).
    pub raster: Option<(usize, usize)>,
}

impl HeatmapSpec {
    /// A map of `values` over the axes `x` and `y` with nothing else: no titles or labels, no
    /// overlays, a linear colour scale over the whole range, grey cells "not reached". Set
    /// the rest with struct update syntax (`HeatmapSpec { title, ..HeatmapSpec::new(x, y, v) }`).
    pub fn new(x: AxisMap, y: AxisMap, values: Vec<Option<f64>>) -> HeatmapSpec {
        HeatmapSpec {
            title: String::new(),
            subtitle: String::new(),
            x_label: String::new(),
            y_label: String::new(),
            bar_label: String::new(),
            x,
            y,
            values,
            log_color: false,
            contours: vec![],
            paths: vec![],
            best: None,
            references: vec![],
            infeasible: vec![],
            hatch_label: "infeasible".into(),
            grey_label: "not reached".into(),
            color_range: None,
            dots: vec![],
            raster: None,
        }
    }
}

/// Pixels of the plot area per axis at scale 1 (the cells' raster is this many pixels
/// across and up).
pub const PLOT_PX: usize = 480;

/// The cells of an axis of `n` that a plot `px` pixels across shows, one per pixel: the
/// cell that the nearest-cell drawing of all `n` puts at pixel `k` (`floor(k n / px)`
/// across; rows counted from the top, as the raster is drawn). Drawing these `px` cells one
/// per pixel gives the same raster as drawing all `n`. `None` where `n <= px`.
pub fn raster_indices(n: usize, px: usize, rows: bool) -> Option<Vec<usize>> {
    if n <= px || px == 0 {
        return None;
    }
    Some(
        (0..px)
            .map(|k| match rows {
                false => k * n / px,
                // Raster row r' = px - 1 - py shows full row n - 1 - floor(py n / px).
                true => n - 1 - ((px - 1 - k) * n / px),
            })
            .collect(),
    )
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
    // Less than a decade with fewer than 3 of those: linear ticks of the values, placed on
    // the log scale (a narrow range still gets numbers).
    if all.len() < 3 {
        let (a, b) = (10f64.powf(lo), 10f64.powf(hi));
        return ticks(a, b, 5).into_iter().filter(|&v| v > 0.0).map(|v| (v.log10(), fmt_tick(v))).collect();
    }
    let pick = if all.len() > 8 { ones } else { all };
    if pick.len() > 8 {
        let step = pick.len().div_ceil(8);
        return pick.into_iter().step_by(step).collect();
    }
    pick
}

/// Base figure size in pixels (scale 1).
pub const W: u32 = 800;

/// Preferred spots for an iso-line label, as fractions along its segment list.
const LABEL_SPOTS: [f64; 9] = [0.66, 0.33, 0.5, 0.8, 0.2, 0.9, 0.1, 0.58, 0.42];

/// Render a heatmap. Returns the canvas and its geometry. Markers are placed first, then
/// the labels of reference points and iso-lines, each at the first candidate spot whose box
/// is free of every placed box and inside the plot ([`Canvas::placed`] keeps them all); an
/// iso-line label with no free spot is left out (its family is still in the legend).
pub fn render(spec: &HeatmapSpec) -> (Canvas, Geometry) {
    let mut cv = Canvas::new(W, 700);
    let full = color_range(&spec.values, spec.log_color);
    let (lo, hi) = match spec.color_range {
        Some((a, b)) if spec.log_color && a > 0.0 && b > a => (a.log10(), b.log10()),
        Some((a, b)) if !spec.log_color && b > a => (a, b),
        _ => full,
    };
    let g = Geometry { x0: 104, y0: 84, w: PLOT_PX as i32, h: PLOT_PX as i32, bar_x: 612, lo, hi, log: spec.log_color };
    let (nx, ny) = spec.raster.unwrap_or((spec.x.n, spec.y.n));
    let th = text_height(1);
    // Cells.
    let colors: Vec<Color> = spec
        .values
        .iter()
        .map(|v| match v {
            Some(v) => viridis(g.t(*v)),
            None => NOT_REACHED,
        })
        .collect();
    cv.cells((g.x0, g.y0, g.w, g.h), nx, ny, colors, spec.infeasible.clone());
    cv.frame(g.x0 - 1, g.y0 - 1, g.x0 + g.w, g.y0 + g.h, BLACK);
    // Titles.
    cv.title(g.x0, 10, &spec.title, W as i32 - g.x0 - 8);
    for (k, line) in wrap_px(&spec.subtitle, W as i32 - g.x0 - 10, 1).iter().take(3).enumerate() {
        cv.text(g.x0, 36 + (th + 1) * k as i32, line, 1, GREY);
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
        cv.text(px - text_width(&s, 1) / 2, g.y0 + g.h + 8, &s, 1, BLACK);
    }
    let xl = &spec.x_label;
    cv.text(g.x0 + g.w / 2 - text_width(xl, 2) / 2, g.y0 + g.h + 26, xl, 2, BLACK);
    // Y axis ticks.
    let yt = ticks(spec.y.first.min(spec.y.last), spec.y.first.max(spec.y.last), 6);
    let mut widest = 0;
    for v in yt {
        let f = spec.y.frac(v);
        if !(0.0..=1.0).contains(&f) {
            continue;
        }
        let (_, py) = g.frac_px(0.0, f);
        cv.line(g.x0 - 6, py, g.x0 - 1, py, BLACK, 1);
        let s = fmt_tick(v);
        widest = widest.max(text_width(&s, 1));
        cv.text(g.x0 - 9 - text_width(&s, 1), py - th / 2, &s, 1, BLACK);
    }
    let yl = &spec.y_label;
    let yl_x = (g.x0 - 9 - widest - 8 - text_height(2)).max(2);
    cv.text_vertical(yl_x, g.y0 + g.h / 2 + text_width(yl, 2) / 2, yl, 2, BLACK);
    // Colour bar.
    let bar: Vec<Color> = (0..256).map(|k| viridis(k as f64 / 255.0)).collect();
    cv.cells((g.bar_x, g.y0, 21, g.h), 1, 256, bar, vec![]);
    cv.frame(g.bar_x - 1, g.y0 - 1, g.bar_x + 21, g.y0 + g.h, BLACK);
    // Tick positions in colour-scale units (log10 for a log scale) and their labels.
    let bar_ticks: Vec<(f64, String)> = if spec.log_color {
        log_ticks(lo, hi)
    } else {
        ticks(lo, hi, 6).into_iter().map(|u| (u, fmt_tick(u))).collect()
    };
    let mut bar_w = 0;
    for (u, s) in bar_ticks {
        let t = if hi > lo { (u - lo) / (hi - lo) } else { 0.5 };
        let py = g.y0 + g.h - 1 - (t * (g.h - 1) as f64).round() as i32;
        cv.line(g.bar_x + 21, py, g.bar_x + 25, py, BLACK, 1);
        bar_w = bar_w.max(cv.text(g.bar_x + 28, py - th / 2, &s, 1, BLACK));
    }
    // Values beyond the scale's ends are drawn in the end colours: say so at the bar.
    if full.1 > hi + 1e-12 * hi.abs().max(1.0) {
        cv.text(g.bar_x - 2, g.y0 - th - 4, "more", 1, GREY);
    }
    if full.0 < lo - 1e-12 * lo.abs().max(1.0) {
        cv.text(g.bar_x - 2, g.y0 + g.h + 4, "less", 1, GREY);
    }
    // The bar's quantity and unit, beside its tick labels.
    let bl = if spec.log_color { format!("{} (log scale)", spec.bar_label) } else { spec.bar_label.clone() };
    let bl_x = (g.bar_x + 28 + bar_w + 8).min(W as i32 - text_height(2) - 2);
    cv.text_vertical(bl_x, g.y0 + g.h / 2 + text_width(&bl, 2) / 2, &bl, 2, BLACK);

    // Lines first (iso-lines, search paths, operating points), then markers, then labels.
    for c in &spec.contours {
        let segs = c
            .segments
            .iter()
            .map(|(a, b)| {
                let (p, q) = (frac_f(&g, *a), frac_f(&g, *b));
                [p.0, p.1, q.0, q.1]
            })
            .collect();
        cv.segments(segs, c.color, 2.0);
    }
    for (x, y, c, r) in &spec.dots {
        let (fx, fy) = (spec.x.frac(*x), spec.y.frac(*y));
        if (0.0..=1.0).contains(&fx) && (0.0..=1.0).contains(&fy) {
            let (px, py) = g.frac_px(fx, fy);
            // The larger ones outlined, so that they read on any colour of the map.
            if *r > 2 {
                cv.rect(px - r, py - r, px + r, py + r, BLACK);
            }
            let q = if *r > 2 { r - 1 } else { *r };
            cv.rect(px - q, py - q, px + q, py + q, *c);
        }
    }
    let inside = |(x, y): (i32, i32)| x >= g.x0 - 12 && x <= g.x0 + g.w + 12 && y >= g.y0 - 12 && y <= g.y0 + g.h + 12;
    for s in &spec.paths {
        let pts: Vec<(i32, i32)> = s.points.iter().map(|p| g.frac_px(spec.x.frac(p.0), spec.y.frac(p.1))).collect();
        cv.lines(&pts, WHITE, 2);
        if let (Some(a), Some(b)) = (pts.first(), pts.last()) {
            cv.circle(a.0, a.1, 5, WHITE, false);
            cv.cross(b.0, b.1, 5, ORANGE, 2);
            if inside(*a) {
                cv.place(BoxKind::Marker, "start", (a.0 - 6, a.1 - 6, a.0 + 6, a.1 + 6));
            }
            if inside(*b) {
                cv.place(BoxKind::Marker, "optimum", (b.0 - 6, b.1 - 6, b.0 + 6, b.1 + 6));
            }
        }
    }
    let refs: Vec<(String, (i32, i32))> =
        spec.references.iter().map(|(l, x, y)| (l.clone(), g.frac_px(spec.x.frac(*x), spec.y.frac(*y)))).collect();
    for (_, (px, py)) in &refs {
        cv.diamond(*px, *py, 7, MAGENTA, BLACK);
        if inside((*px, *py)) {
            cv.place(BoxKind::Marker, "reference", (px - 8, py - 8, px + 8, py + 8));
        }
    }
    let best = spec.best.map(|(x, y)| g.frac_px(spec.x.frac(x), spec.y.frac(y)));
    if let Some((px, py)) = best {
        cv.place(BoxKind::Marker, "best", (px - 10, py - 10, px + 10, py + 10));
    }
    let fits = |r: (i32, i32, i32, i32)| r.0 >= g.x0 && r.2 < g.x0 + g.w && r.1 >= g.y0 && r.3 < g.y0 + g.h;
    for (label, p) in &refs {
        cv.label_near(*p, 8, label, (g.x0, g.y0, g.x0 + g.w - 1, g.y0 + g.h - 1));
    }
    for c in &spec.contours {
        let segs = &c.segments;
        if segs.is_empty() {
            continue;
        }
        let (w, h) = (text_width(&c.label, 1), th);
        let mut spots: Vec<usize> =
            LABEL_SPOTS.iter().map(|f| ((segs.len() - 1) as f64 * f).round() as usize).collect();
        let step = (segs.len() / 24).max(1);
        spots.extend((0..segs.len()).step_by(step));
        for k in spots {
            let (a, b) = segs[k];
            let m = frac_f(&g, ((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0));
            let (x, y) = (m.0.round() as i32 - w / 2, m.1.round() as i32 - h / 2);
            let r = label_box(x, y, &c.label, 1);
            if fits(r) && cv.is_free(r) {
                let r = cv.label(x, y, &c.label, 1, BLACK, WHITE);
                cv.place(BoxKind::Label, &c.label, r);
                break;
            }
        }
    }
    if let Some((px, py)) = best {
        cv.star(px, py, 10, RED, WHITE);
    }

    // Legend: exactly what is drawn, in rows.
    let mut entries: Vec<(Swatch, String)> = Vec::new();
    if spec.values.iter().any(Option::is_none) {
        entries.push((Swatch::Grey, spec.grey_label.clone()));
    }
    if spec.infeasible.iter().any(|&b| b) {
        entries.push((Swatch::Hatch, spec.hatch_label.clone()));
    }
    for c in &spec.contours {
        if !c.segments.is_empty() && !entries.iter().any(|(_, t)| *t == c.family) {
            entries.push((Swatch::Line(c.color), c.family.clone()));
        }
    }
    if !spec.paths.is_empty() {
        entries.push((Swatch::Start, "Nelder-Mead start".into()));
        entries.push((Swatch::Optimum, "Nelder-Mead optimum".into()));
    }
    if best.is_some() {
        entries.push((Swatch::Best, "best".into()));
    }
    if !refs.is_empty() {
        entries.push((Swatch::Reference, "reference".into()));
    }
    let mut ly = g.y0 + g.h + 54;
    let mut lx = g.x0;
    for (sw, text) in &entries {
        let need = 22 + text_width(text, 1) + 16;
        if lx > g.x0 && lx + need > W as i32 - 8 {
            lx = g.x0;
            ly += th + 8;
        }
        let (cx, cy) = (lx + 7, ly + th / 2);
        match sw {
            Swatch::Grey => {
                cv.rect(lx, cy - 5, lx + 14, cy + 5, NOT_REACHED);
                cv.frame(lx, cy - 5, lx + 14, cy + 5, BLACK);
            }
            Swatch::Hatch => {
                cv.rect(lx, cy - 5, lx + 14, cy + 5, GREY);
                for k in [3, 7, 11] {
                    cv.line(lx + k - 2, cy + 3, lx + k + 2, cy - 3, WHITE, 1);
                }
                cv.frame(lx, cy - 5, lx + 14, cy + 5, BLACK);
            }
            Swatch::Line(c) => {
                cv.rect(lx - 2, cy - 6, lx + 16, cy + 6, GREY);
                cv.line(lx, cy, lx + 14, cy, *c, 2);
            }
            Swatch::Start => {
                cv.rect(lx - 2, cy - 8, lx + 16, cy + 8, GREY);
                cv.circle(cx, cy, 5, WHITE, false);
            }
            Swatch::Optimum => {
                cv.rect(lx - 2, cy - 8, lx + 16, cy + 8, GREY);
                cv.cross(cx, cy, 5, ORANGE, 2);
            }
            Swatch::Best => cv.star(cx, cy, 8, RED, GREY),
            Swatch::Reference => cv.diamond(cx, cy, 6, MAGENTA, BLACK),
        }
        let tw = cv.text(lx + 22, ly, text, 1, BLACK);
        cv.place(BoxKind::Legend, text, (lx - 2, ly - 2, lx + 22 + tw, ly + th + 1));
        lx += 22 + tw + 16;
    }
    cv.set_height((ly + th + 14) as u32);
    (cv, g)
}

enum Swatch {
    Grey,
    Hatch,
    Line(Color),
    Start,
    Optimum,
    Best,
    Reference,
}

/// A point in plot fractions to figure coordinates (not snapped).
fn frac_f(g: &Geometry, (fx, fy): (f64, f64)) -> (f32, f32) {
    ((g.x0 as f64 + fx * g.w as f64) as f32, (g.y0 as f64 + g.h as f64 - fy * g.h as f64) as f32)
}
