//! A small raster canvas: pixels, lines, rectangles, markers and text from an embedded
//! public-domain 8×8 bitmap font (font8x8), so images render on headless machines without
//! system fonts or fontconfig. PNG output goes through an atomic write.

use std::path::Path;

use font8x8::UnicodeFonts;
use image::{ImageEncoder, Rgb, RgbImage};

use crate::error::{Error, Result};
use crate::io::write_atomic;

pub type Color = [u8; 3];
pub const WHITE: Color = [255, 255, 255];
pub const BLACK: Color = [0, 0, 0];
pub const GREY: Color = [110, 110, 110];
pub const LIGHT: Color = [225, 225, 225];
/// Colour of cells where a metric was not reached (outside the colour map).
pub const NOT_REACHED: Color = [204, 204, 204];
pub const RED: Color = [220, 40, 40];
pub const ORANGE: Color = [255, 140, 0];
pub const MAGENTA: Color = [230, 40, 200];
pub const CYAN: Color = [40, 200, 230];

pub struct Canvas {
    pub img: RgbImage,
}

impl Canvas {
    pub fn new(w: u32, h: u32) -> Self {
        Canvas { img: RgbImage::from_pixel(w, h, Rgb(WHITE)) }
    }

    pub fn width(&self) -> i32 {
        self.img.width() as i32
    }

    pub fn height(&self) -> i32 {
        self.img.height() as i32
    }

    #[inline]
    pub fn px(&mut self, x: i32, y: i32, c: Color) {
        if x >= 0 && y >= 0 && x < self.width() && y < self.height() {
            self.img.put_pixel(x as u32, y as u32, Rgb(c));
        }
    }

    pub fn get(&self, x: i32, y: i32) -> Color {
        self.img.get_pixel(x as u32, y as u32).0
    }

    pub fn rect(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Color) {
        for y in y0.min(y1)..=y0.max(y1) {
            for x in x0.min(x1)..=x0.max(x1) {
                self.px(x, y, c);
            }
        }
    }

    pub fn frame(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Color) {
        self.line(x0, y0, x1, y0, c, 1);
        self.line(x1, y0, x1, y1, c, 1);
        self.line(x1, y1, x0, y1, c, 1);
        self.line(x0, y1, x0, y0, c, 1);
    }

    /// Bresenham line of `width` pixels. Endpoints far outside the canvas are first clipped
    /// to it (so the loop is bounded by the canvas size, whatever the data).
    pub fn line(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Color, width: i32) {
        let m = width.max(1) + 2;
        let (w, h) = (self.img.width() as i32, self.img.height() as i32);
        let Some((x0, y0, x1, y1)) = clip_segment((x0, y0, x1, y1), (-m, -m, w + m, h + m)) else { return };
        let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
        let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
        let (mut x, mut y, mut err) = (x0, y0, dx + dy);
        let r = (width - 1) / 2;
        loop {
            for oy in -r..=(width - 1 - r) {
                for ox in -r..=(width - 1 - r) {
                    self.px(x + ox, y + oy, c);
                }
            }
            if x == x1 && y == y1 {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }

    pub fn lines(&mut self, pts: &[(i32, i32)], c: Color, width: i32) {
        for w in pts.windows(2) {
            self.line(w[0].0, w[0].1, w[1].0, w[1].1, c, width);
        }
    }

    pub fn circle(&mut self, cx: i32, cy: i32, r: i32, c: Color, filled: bool) {
        for y in -r..=r {
            for x in -r..=r {
                let d = x * x + y * y;
                if d <= r * r && (filled || d >= (r - 1) * (r - 1)) {
                    self.px(cx + x, cy + y, c);
                }
            }
        }
    }

    pub fn cross(&mut self, cx: i32, cy: i32, r: i32, c: Color, width: i32) {
        self.line(cx - r, cy - r, cx + r, cy + r, c, width);
        self.line(cx - r, cy + r, cx + r, cy - r, c, width);
    }

    pub fn diamond(&mut self, cx: i32, cy: i32, r: i32, fill: Color, edge: Color) {
        for y in -r..=r {
            let w = r - y.abs();
            for x in -w..=w {
                self.px(cx + x, cy + y, if x.abs() == w || y.abs() == r { edge } else { fill });
            }
        }
    }

    /// A five-pointed-ish star (filled cross and diagonal), for the overall best.
    pub fn star(&mut self, cx: i32, cy: i32, r: i32, fill: Color, edge: Color) {
        self.line(cx - r, cy, cx + r, cy, edge, 5);
        self.line(cx, cy - r, cx, cy + r, edge, 5);
        self.line(cx - r + 2, cy, cx + r - 2, cy, fill, 3);
        self.line(cx, cy - r + 2, cx, cy + r - 2, fill, 3);
        self.cross(cx, cy, r * 2 / 3, edge, 3);
    }

    /// Text at scale `s` (pixels per font pixel), top-left at (x, y). Returns its width.
    pub fn text(&mut self, x: i32, y: i32, s: &str, scale: i32, c: Color) -> i32 {
        let mut cx = x;
        for ch in s.chars() {
            let glyph = font8x8::BASIC_FONTS.get(ch).or_else(|| font8x8::BASIC_FONTS.get('?')).unwrap_or([0; 8]);
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        self.rect(
                            cx + col * scale,
                            y + row as i32 * scale,
                            cx + col * scale + scale - 1,
                            y + row as i32 * scale + scale - 1,
                            c,
                        );
                    }
                }
            }
            cx += 8 * scale;
        }
        cx - x
    }

    /// A title: scale 2 where it fits in `max_w` pixels, else scale 1.
    pub fn title(&mut self, x: i32, y: i32, s: &str, max_w: i32) {
        let scale = if text_width(s, 2) <= max_w { 2 } else { 1 };
        self.text(x, y + if scale == 1 { 4 } else { 0 }, s, scale, BLACK);
    }

    /// Text with a filled background box.
    pub fn label(&mut self, x: i32, y: i32, s: &str, scale: i32, fg: Color, bg: Color) {
        let w = text_width(s, scale);
        self.rect(x - 2, y - 2, x + w + 1, y + 8 * scale + 1, bg);
        self.text(x, y, s, scale, fg);
    }

    /// Text rotated 90° counter-clockwise (reads bottom to top), bottom-left at (x, y).
    pub fn text_vertical(&mut self, x: i32, y: i32, s: &str, scale: i32, c: Color) {
        let mut cy = y;
        for ch in s.chars() {
            let glyph = font8x8::BASIC_FONTS.get(ch).unwrap_or([0; 8]);
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        let px = x + row as i32 * scale;
                        let py = cy - col * scale;
                        self.rect(px, py - scale + 1, px + scale - 1, py, c);
                    }
                }
            }
            cy -= 8 * scale;
        }
    }

    /// Encode as PNG and write atomically.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        let mut bytes = Vec::new();
        image::codecs::png::PngEncoder::new(&mut bytes)
            .write_image(self.img.as_raw(), self.img.width(), self.img.height(), image::ExtendedColorType::Rgb8)
            .map_err(|e| Error::Write { path: path.to_path_buf(), source: std::io::Error::other(e.to_string()) })?;
        write_atomic(path, &bytes)
    }
}

pub fn text_width(s: &str, scale: i32) -> i32 {
    s.chars().count() as i32 * 8 * scale
}

/// Viridis (matplotlib's perceptually uniform map), 11 anchors, linear in between.
const VIRIDIS: [Color; 11] = [
    [68, 1, 84],
    [72, 36, 117],
    [65, 68, 135],
    [53, 95, 141],
    [42, 120, 142],
    [33, 145, 140],
    [34, 168, 132],
    [68, 191, 112],
    [122, 209, 81],
    [189, 223, 38],
    [253, 231, 37],
];

/// Colour of `t` in [0, 1] (clamped).
pub fn viridis(t: f64) -> Color {
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let k = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - k as f64;
    let (a, b) = (VIRIDIS[k], VIRIDIS[k + 1]);
    [0, 1, 2].map(|j| (a[j] as f64 + f * (b[j] as f64 - a[j] as f64)).round() as u8)
}

/// Liang–Barsky: the part of the segment inside the box `(x0, y0, x1, y1)`, or `None`.
fn clip_segment(s: (i32, i32, i32, i32), b: (i32, i32, i32, i32)) -> Option<(i32, i32, i32, i32)> {
    let inside = |x: i32, y: i32| x >= b.0 && x <= b.2 && y >= b.1 && y <= b.3;
    if inside(s.0, s.1) && inside(s.2, s.3) {
        return Some(s);
    }
    let (x0, y0, x1, y1) = (s.0 as f64, s.1 as f64, s.2 as f64, s.3 as f64);
    let (dx, dy) = (x1 - x0, y1 - y0);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, x0 - b.0 as f64), (dx, b.2 as f64 - x0), (-dy, y0 - b.1 as f64), (dy, b.3 as f64 - y0)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let at = |t: f64| ((x0 + t * dx).round() as i32, (y0 + t * dy).round() as i32);
    let (a, c) = (at(t0), at(t1));
    Some((a.0, a.1, c.0, c.1))
}

/// "Nice" tick values covering [lo, hi]: steps of 1, 2 or 5 × 10^k, about `n` of them.
pub fn ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if hi <= lo || !lo.is_finite() || !hi.is_finite() {
        return vec![lo];
    }
    let raw = (hi - lo) / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let mut v = (lo / step).ceil() * step;
    let mut out = Vec::new();
    // Bounded: a range narrower than the float spacing at `lo` would never advance `v`.
    let most = 4 * n.max(1) + 16;
    while v <= hi + step * 1e-9 && out.len() < most {
        out.push(if v.abs() < step * 1e-9 { 0.0 } else { v });
        let next = v + step;
        if next <= v {
            break;
        }
        v = next;
    }
    out
}

/// Short tick label.
pub fn fmt_tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.1e}")
    } else if a >= 100.0 || v.fract() == 0.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        let s = format!("{v:.1}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        let s = if a >= 1.0 { format!("{v:.2}") } else { format!("{v:.3}") };
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// Split text into lines of at most `max_chars`, at spaces.
pub fn wrap(s: &str, max_chars: usize) -> Vec<String> {
    let mut out = vec![String::new()];
    for word in s.split(' ') {
        let cur = out.last_mut().expect("non-empty");
        if !cur.is_empty() && cur.len() + 1 + word.len() > max_chars {
            out.push(word.to_string());
        } else {
            if !cur.is_empty() {
                cur.push(' ');
            }
            cur.push_str(word);
        }
    }
    out
}
