//! Scatter plot of two metrics with a highlighted front (Pareto plots).

use super::canvas::*;

pub struct Scatter {
    pub title: String,
    pub subtitle: String,
    pub x_label: String,
    pub y_label: String,
    /// All points (light), the front (connected, in order of x) and labelled markers.
    pub cloud: Vec<(f64, f64)>,
    pub front: Vec<(f64, f64)>,
    pub markers: Vec<(f64, f64, String)>,
    /// Fronts of other scans, each drawn in its own colour and named in the legend
    /// (`drivespace fronts`); where there are any, the legend lists them instead of the
    /// cells and the one front.
    pub overlay: Vec<(String, Vec<(f64, f64)>)>,
}

/// Clouds of more points than this are drawn as a density raster, one cell per pixel of
/// the plot (grey, darker the more cells fall on the pixel), so that a figure costs what its
/// pixels cost: a circle per cell made the SVG of a 512 x 512 scan 10.8 MB. The front is
/// drawn exactly either way.
pub const CLOUD_POINTS_MAX: usize = 20_000;

/// The overlay's colours (tab10), one per front.
pub const OVERLAY_COLORS: [Color; 6] =
    [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189], [140, 86, 75]];

pub fn render(s: &Scatter) -> Canvas {
    let (w, h) = (800, 620);
    let mut cv = Canvas::new(w, h);
    let (x0, y0, pw, ph) = (104, 64, 660, 470);
    let th = text_height(1);
    cv.title(x0, 10, &s.title, w as i32 - x0 - 8);
    cv.text(x0, 34, &s.subtitle, 1, GREY);
    let all = s
        .cloud
        .iter()
        .chain(&s.front)
        .chain(s.overlay.iter().flat_map(|o| o.1.iter()))
        .chain(s.markers.iter().map(|m| (m.0, m.1)).collect::<Vec<_>>().iter())
        .copied()
        .collect::<Vec<_>>();
    let fin: Vec<&(f64, f64)> = all.iter().filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
    let range = |f: &dyn Fn(&(f64, f64)) -> f64| {
        let (a, b) = fin.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(f(p)), b.max(f(p))));
        if !a.is_finite() {
            (0.0, 1.0)
        } else if b > a {
            (a - 0.03 * (b - a), b + 0.03 * (b - a))
        } else {
            (a - 0.5, a + 0.5)
        }
    };
    let (xlo, xhi) = range(&|p| p.0);
    let (ylo, yhi) = range(&|p| p.1);
    let mx = |x: f64| x0 + ((x - xlo) / (xhi - xlo) * (pw - 1) as f64).round() as i32;
    let my = |y: f64| y0 + ph - 1 - ((y - ylo) / (yhi - ylo) * (ph - 1) as f64).round() as i32;
    let dense = s.cloud.len() > CLOUD_POINTS_MAX;
    if dense {
        let (w_px, h_px) = (pw as usize, ph as usize);
        let mut count = vec![0u32; w_px * h_px];
        for p in s.cloud.iter().filter(|p| p.0.is_finite() && p.1.is_finite()) {
            let (i, j) = ((mx(p.0) - x0) as usize, (y0 + ph - 1 - my(p.1)) as usize);
            if i < w_px && j < h_px {
                count[i + w_px * j] += 1;
            }
        }
        let most = count.iter().copied().max().unwrap_or(1).max(1) as f64;
        let colors = count
            .iter()
            .map(|&n| match n {
                0 => WHITE,
                n => {
                    // 190 (one cell) to 80 (the densest pixel), on a log scale of the count.
                    let t = (n as f64).ln() / most.ln().max(1e-9);
                    let g = (190.0 - 110.0 * t.clamp(0.0, 1.0)).round() as u8;
                    [g, g, g]
                }
            })
            .collect();
        cv.cells((x0, y0, pw, ph), w_px, h_px, colors, vec![]);
    }
    for v in ticks(xlo, xhi, 8) {
        let px = mx(v);
        cv.line(px, y0, px, y0 + ph - 1, LIGHT, 1);
        let t = fmt_tick(v);
        cv.text(px - text_width(&t, 1) / 2, y0 + ph + 6, &t, 1, BLACK);
    }
    for v in ticks(ylo, yhi, 6) {
        let py = my(v);
        cv.line(x0, py, x0 + pw - 1, py, LIGHT, 1);
        let t = fmt_tick(v);
        cv.text(x0 - 8 - text_width(&t, 1), py - th / 2, &t, 1, BLACK);
    }
    cv.frame(x0 - 1, y0 - 1, x0 + pw, y0 + ph, BLACK);
    for p in s.cloud.iter().filter(|_| !dense) {
        if p.0.is_finite() && p.1.is_finite() {
            cv.circle(mx(p.0), my(p.1), 1, [150, 150, 150], true);
        }
    }
    let pts: Vec<(i32, i32)> = s.front.iter().map(|p| (mx(p.0), my(p.1))).collect();
    cv.lines(&pts, RED, 2);
    for p in &pts {
        cv.circle(p.0, p.1, 2, RED, true);
    }
    for (k, (_, pts)) in s.overlay.iter().enumerate() {
        let color = OVERLAY_COLORS[k % OVERLAY_COLORS.len()];
        let px: Vec<(i32, i32)> =
            pts.iter().filter(|p| p.0.is_finite() && p.1.is_finite()).map(|p| (mx(p.0), my(p.1))).collect();
        cv.lines(&px, color, 2);
        for p in &px {
            cv.circle(p.0, p.1, 3, color, true);
        }
    }
    for (x, y, _) in &s.markers {
        cv.diamond(mx(*x), my(*y), 6, MAGENTA, BLACK);
        cv.place(BoxKind::Marker, "optimum", (mx(*x) - 7, my(*y) - 7, mx(*x) + 7, my(*y) + 7));
    }
    // Labels beside their markers, at the first spot free of the others.
    for (x, y, l) in &s.markers {
        cv.label_near((mx(*x), my(*y)), 7, l, (x0, y0, x0 + pw - 1, y0 + ph - 1));
    }
    cv.text(x0 + pw / 2 - text_width(&s.x_label, 2) / 2, y0 + ph + 26, &s.x_label, 2, BLACK);
    cv.text_vertical(12, y0 + ph / 2 + text_width(&s.y_label, 2) / 2, &s.y_label, 2, BLACK);
    let ly = y0 + ph + 50;
    if !s.overlay.is_empty() {
        // One entry per front, in rows.
        let (mut lx, mut ly) = (x0, ly);
        for (k, (label, _)) in s.overlay.iter().enumerate() {
            let need = 26 + text_width(label, 1) + 16;
            if lx > x0 && lx + need > w as i32 - 8 {
                lx = x0;
                ly += th + 8;
            }
            let (cy, color) = (ly + th / 2, OVERLAY_COLORS[k % OVERLAY_COLORS.len()]);
            cv.line(lx, cy, lx + 18, cy, color, 2);
            cv.circle(lx + 9, cy, 3, color, true);
            lx += 26 + cv.text(lx + 26, ly, label, 1, BLACK) + 16;
        }
        cv.set_height((ly + th + 14).max(h as i32) as u32);
        return cv;
    }
    let cy = ly + th / 2;
    cv.circle(x0 + 2, cy, 2, [150, 150, 150], true);
    let cells = if dense { "grid cells (density)" } else { "grid cells" };
    let mut lx = x0 + 10 + cv.text(x0 + 10, ly, cells, 1, BLACK) + 16;
    cv.line(lx, cy, lx + 14, cy, RED, 2);
    lx += 20 + cv.text(lx + 20, ly, "non-dominated (Pareto front)", 1, BLACK) + 16;
    if !s.markers.is_empty() {
        cv.diamond(lx + 7, cy, 6, MAGENTA, BLACK);
        cv.text(lx + 20, ly, "refined optima", 1, BLACK);
    }
    cv
}
