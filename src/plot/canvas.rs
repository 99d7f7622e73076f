//! A figure as a list of drawing operations, rendered two ways from the same list:
//!
//! * PNG through tiny-skia (analytic antialiasing of every line, marker and shape), at any
//!   scale, with glyphs rasterised from an embedded open-licence font (DejaVu Sans, read by
//!   ab_glyph);
//! * SVG with the same glyph outlines written as paths, so the vector file looks like the
//!   PNG in any viewer and needs no fonts installed.
//!
//! Coordinates are pixels of the figure at scale 1; integer arguments name pixels (a 1-px
//! line through row `y` is centred on `y + 0.5`). No system fonts or fontconfig are used.
//! The canvas also keeps the boxes of the labels and markers it placed
//! ([`Canvas::placed`]), so that placement can avoid collisions and tests can check it.

use std::cell::OnceCell;
use std::fmt::Write as _;
use std::path::Path;
use std::sync::OnceLock;

use ab_glyph::{Font, FontRef, OutlineCurve, PxScale, ScaleFont, point};
use base64::Engine as _;
use image::{ImageEncoder, Rgb, RgbImage};
use tiny_skia::{FillRule, Paint, PathBuilder, Pixmap, PremultipliedColorU8, Stroke, Transform};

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

/// DejaVu Sans (Bitstream Vera licence, data/fonts/DejaVuSans-LICENSE.txt).
static FONT_BYTES: &[u8] = include_bytes!("../../data/fonts/DejaVuSans.ttf");

fn font() -> &'static FontRef<'static> {
    static FONT: OnceLock<FontRef<'static>> = OnceLock::new();
    FONT.get_or_init(|| FontRef::try_from_slice(FONT_BYTES).expect("the embedded font parses"))
}

/// Text height (ascent to descent) in pixels for a text size: 1 for tick labels and notes,
/// 2 for axis labels, 3 for titles.
pub fn text_height(size: i32) -> i32 {
    match size {
        ..=1 => 13,
        2 => 16,
        _ => 19,
    }
}

fn px_scale(size: i32) -> PxScale {
    PxScale::from(text_height(size) as f32)
}

/// Width in pixels of `s` at `size`, with kerning.
pub fn text_width(s: &str, size: i32) -> i32 {
    text_width_f(s, px_scale(size)).ceil() as i32
}

fn text_width_f(s: &str, scale: PxScale) -> f32 {
    let f = font().as_scaled(scale);
    let mut w = 0.0;
    let mut prev = None;
    for ch in s.chars() {
        let id = f.glyph_id(ch);
        if let Some(p) = prev {
            w += f.kern(p, id);
        }
        w += f.h_advance(id);
        prev = Some(id);
    }
    w
}

/// What a placed box holds (for collision checks).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxKind {
    /// A text label that must not overlap other labels or markers.
    Label,
    /// A marker (optimum, best, reference point) that labels must avoid.
    Marker,
    /// A legend entry (swatch and text), named by its text.
    Legend,
}

/// A placed label or marker: `(x0, y0, x1, y1)` in figure pixels, inclusive.
#[derive(Debug, Clone)]
pub struct Placed {
    pub kind: BoxKind,
    pub what: String,
    pub rect: (i32, i32, i32, i32),
}

impl Placed {
    pub fn overlaps(&self, r: (i32, i32, i32, i32)) -> bool {
        rects_overlap(self.rect, r)
    }
}

pub fn rects_overlap(a: (i32, i32, i32, i32), b: (i32, i32, i32, i32)) -> bool {
    a.0 <= b.2 && b.0 <= a.2 && a.1 <= b.3 && b.1 <= a.3
}

#[derive(Debug, Clone)]
enum Op {
    /// Filled rectangle `[x0, x1) × [y0, y1)`.
    Rect {
        r: [f32; 4],
        c: Color,
    },
    /// Polyline (closed: polygon), stroked and/or filled.
    Path {
        pts: Vec<(f32, f32)>,
        closed: bool,
        fill: Option<Color>,
        stroke: Option<(Color, f32)>,
    },
    Circle {
        cx: f32,
        cy: f32,
        r: f32,
        fill: Option<Color>,
        stroke: Option<(Color, f32)>,
    },
    /// Separate straight segments stroked alike (iso-lines from marching squares).
    Segments {
        segs: Vec<[f32; 4]>,
        c: Color,
        width: f32,
    },
    /// Text with its box's top-left at (x, y); `vertical`: rotated a quarter turn
    /// counter-clockwise (reads bottom to top) with its box's bottom-left at (x, y).
    Text {
        x: f32,
        y: f32,
        s: String,
        size: i32,
        c: Color,
        vertical: bool,
    },
    /// Cells of a heatmap: `colors[ix + nx * iy]`, row `iy = 0` at the bottom; `hatch`
    /// cells get white diagonal hatching.
    Cells {
        r: [f32; 4],
        nx: usize,
        ny: usize,
        colors: Vec<Color>,
        hatch: Vec<bool>,
    },
}

pub struct Canvas {
    w: u32,
    h: u32,
    ops: Vec<Op>,
    placed: Vec<Placed>,
    raster: OnceCell<RgbImage>,
}

impl Canvas {
    pub fn new(w: u32, h: u32) -> Self {
        Canvas { w, h, ops: Vec::new(), placed: Vec::new(), raster: OnceCell::new() }
    }

    pub fn width(&self) -> i32 {
        self.w as i32
    }

    pub fn height(&self) -> i32 {
        self.h as i32
    }

    /// Change the height (figures whose legend wraps grow downwards).
    pub fn set_height(&mut self, h: u32) {
        self.h = h;
        self.raster = OnceCell::new();
    }

    fn push(&mut self, op: Op) {
        self.ops.push(op);
        self.raster = OnceCell::new();
    }

    /// The colour of pixel (x, y) at scale 1 (renders once, then reads).
    pub fn get(&self, x: i32, y: i32) -> Color {
        let img = self.raster.get_or_init(|| self.to_rgb(1.0));
        img.get_pixel(x.clamp(0, self.w as i32 - 1) as u32, y.clamp(0, self.h as i32 - 1) as u32).0
    }

    /// Boxes of the labels and markers placed so far.
    pub fn placed(&self) -> &[Placed] {
        &self.placed
    }

    /// Record a box (a label or marker drawn by the caller).
    pub fn place(&mut self, kind: BoxKind, what: &str, rect: (i32, i32, i32, i32)) {
        self.placed.push(Placed { kind, what: what.to_string(), rect });
    }

    /// Whether `rect` is free of every placed label and marker.
    pub fn is_free(&self, rect: (i32, i32, i32, i32)) -> bool {
        !self.placed.iter().any(|p| p.overlaps(rect))
    }

    /// Draw `s` as a label beside the marker at (px, py) of radius `r`, at the first spot
    /// (right, left, above, below, then farther out) whose box lies in `bounds` and is free
    /// of every placed box; records and returns the box. Where no spot is free it takes the
    /// first spot in bounds: the overlap is then visible to [`Canvas::placed`] checks.
    pub fn label_near(
        &mut self,
        (px, py): (i32, i32),
        r: i32,
        s: &str,
        bounds: (i32, i32, i32, i32),
    ) -> (i32, i32, i32, i32) {
        let (w, h) = (text_width(s, 1), text_height(1));
        let mut spots = Vec::new();
        for ring in 0..4 {
            let d = r + 4 + ring * (h + 4);
            spots.extend([
                (px + d, py - h / 2),
                (px - d - w, py - h / 2),
                (px - w / 2, py - d - h),
                (px - w / 2, py + d),
                (px + d, py - d - h / 2),
                (px - d - w, py - d - h / 2),
                (px + d, py + d - h / 2),
                (px - d - w, py + d - h / 2),
            ]);
        }
        let inside = |b: (i32, i32, i32, i32)| b.0 >= bounds.0 && b.2 <= bounds.2 && b.1 >= bounds.1 && b.3 <= bounds.3;
        let pick = spots
            .iter()
            .copied()
            .find(|&(x, y)| inside(label_box(x, y, s, 1)) && self.is_free(label_box(x, y, s, 1)))
            .or_else(|| spots.iter().copied().find(|&(x, y)| inside(label_box(x, y, s, 1))))
            .unwrap_or(spots[0]);
        let b = self.label(pick.0, pick.1, s, 1, BLACK, WHITE);
        self.place(BoxKind::Label, s, b);
        b
    }

    /// Filled rectangle covering pixels `x0..=x1`, `y0..=y1`.
    pub fn rect(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Color) {
        let (a, b) = (x0.min(x1) as f32, x0.max(x1) as f32 + 1.0);
        let (p, q) = (y0.min(y1) as f32, y0.max(y1) as f32 + 1.0);
        self.push(Op::Rect { r: [a, p, b, q], c });
    }

    /// 1-px outline through the pixels of the rectangle's edge.
    pub fn frame(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Color) {
        let p = |x: i32, y: i32| (x as f32 + 0.5, y as f32 + 0.5);
        let pts = vec![p(x0, y0), p(x1, y0), p(x1, y1), p(x0, y1)];
        self.push(Op::Path { pts, closed: true, fill: None, stroke: Some((c, 1.0)) });
    }

    /// A line of `width` pixels between pixel centres.
    pub fn line(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Color, width: i32) {
        self.lines(&[(x0, y0), (x1, y1)], c, width);
    }

    /// A polyline through pixel centres (round joins).
    pub fn lines(&mut self, pts: &[(i32, i32)], c: Color, width: i32) {
        if pts.len() >= 2 {
            let pts: Vec<(f32, f32)> = pts.iter().map(|&(x, y)| (x as f32 + 0.5, y as f32 + 0.5)).collect();
            self.push(Op::Path { pts, closed: false, fill: None, stroke: Some((c, (width as f32).max(0.5))) });
        }
    }

    /// Separate segments `[x0, y0, x1, y1]` in figure coordinates, one stroke style.
    pub fn segments(&mut self, segs: Vec<[f32; 4]>, c: Color, width: f32) {
        if !segs.is_empty() {
            self.push(Op::Segments { segs, c, width });
        }
    }

    pub fn circle(&mut self, cx: i32, cy: i32, r: i32, c: Color, filled: bool) {
        let (x, y) = (cx as f32 + 0.5, cy as f32 + 0.5);
        let op = if filled {
            Op::Circle { cx: x, cy: y, r: r as f32, fill: Some(c), stroke: None }
        } else {
            Op::Circle { cx: x, cy: y, r: r as f32 - 0.75, fill: None, stroke: Some((c, 1.5)) }
        };
        self.push(op);
    }

    pub fn cross(&mut self, cx: i32, cy: i32, r: i32, c: Color, width: i32) {
        self.line(cx - r, cy - r, cx + r, cy + r, c, width);
        self.line(cx - r, cy + r, cx + r, cy - r, c, width);
    }

    pub fn diamond(&mut self, cx: i32, cy: i32, r: i32, fill: Color, edge: Color) {
        let (x, y, r) = (cx as f32 + 0.5, cy as f32 + 0.5, r as f32);
        let pts = vec![(x, y - r), (x + r, y), (x, y + r), (x - r, y)];
        self.push(Op::Path { pts, closed: true, fill: Some(fill), stroke: Some((edge, 1.0)) });
    }

    /// A five-pointed star of outer radius `r`, for the overall best.
    pub fn star(&mut self, cx: i32, cy: i32, r: i32, fill: Color, edge: Color) {
        let (x, y, r) = (cx as f32 + 0.5, cy as f32 + 0.5, r as f32);
        let pts: Vec<(f32, f32)> = (0..10)
            .map(|k| {
                let a = std::f32::consts::PI * (k as f32 / 5.0 - 0.5);
                let rr = if k % 2 == 0 { r } else { r * 0.45 };
                (x + rr * a.cos(), y + rr * a.sin())
            })
            .collect();
        self.push(Op::Path { pts, closed: true, fill: Some(fill), stroke: Some((edge, 1.5)) });
    }

    /// Text at `size` (see [`text_height`]) with its box's top-left at (x, y). Returns its
    /// width.
    pub fn text(&mut self, x: i32, y: i32, s: &str, size: i32, c: Color) -> i32 {
        self.push(Op::Text { x: x as f32, y: y as f32, s: s.to_string(), size, c, vertical: false });
        text_width(s, size)
    }

    /// A title: the large size where it fits in `max_w` pixels, else the axis-label size.
    pub fn title(&mut self, x: i32, y: i32, s: &str, max_w: i32) {
        let size = if text_width(s, 3) <= max_w { 3 } else { 2 };
        self.text(x, y + text_height(3) - text_height(size), s, size, BLACK);
    }

    /// Text on a filled box (2 px of padding). Returns the box.
    pub fn label(&mut self, x: i32, y: i32, s: &str, size: i32, fg: Color, bg: Color) -> (i32, i32, i32, i32) {
        let r = label_box(x, y, s, size);
        self.rect(r.0, r.1, r.2, r.3, bg);
        self.text(x, y, s, size, fg);
        r
    }

    /// Text rotated a quarter turn counter-clockwise (reads bottom to top), its box's
    /// bottom-left at (x, y).
    pub fn text_vertical(&mut self, x: i32, y: i32, s: &str, size: i32, c: Color) {
        self.push(Op::Text { x: x as f32, y: y as f32, s: s.to_string(), size, c, vertical: true });
    }

    /// Heatmap cells filling pixels `x0..x0+w` × `y0..y0+h`.
    pub fn cells(
        &mut self,
        (x0, y0, w, h): (i32, i32, i32, i32),
        nx: usize,
        ny: usize,
        colors: Vec<Color>,
        hatch: Vec<bool>,
    ) {
        let r = [x0 as f32, y0 as f32, (x0 + w) as f32, (y0 + h) as f32];
        self.push(Op::Cells { r, nx, ny, colors, hatch });
    }

    fn to_pixmap(&self, scale: f32) -> Pixmap {
        let (w, h) = scaled_size(self.w, self.h, scale);
        let mut pm = Pixmap::new(w, h).expect("a figure has a positive size");
        pm.fill(tiny_skia::Color::WHITE);
        let t = Transform::from_scale(scale, scale);
        for op in &self.ops {
            match op {
                Op::Rect { r, c } => {
                    if let Some(rect) = tiny_skia::Rect::from_ltrb(r[0], r[1], r[2], r[3]) {
                        // Axis-aligned fills on the pixel grid stay crisp at scale 1.
                        let mut p = paint(*c);
                        p.anti_alias = scale.fract() != 0.0;
                        pm.fill_rect(rect, &p, t, None);
                    }
                }
                Op::Path { pts, closed, fill, stroke } => {
                    let mut pb = PathBuilder::new();
                    pb.move_to(pts[0].0, pts[0].1);
                    for p in &pts[1..] {
                        pb.line_to(p.0, p.1);
                    }
                    if *closed {
                        pb.close();
                    }
                    let Some(path) = pb.finish() else { continue };
                    if let Some(c) = fill {
                        pm.fill_path(&path, &paint(*c), FillRule::Winding, t, None);
                    }
                    if let Some((c, width)) = stroke {
                        let st = Stroke {
                            width: *width,
                            line_join: tiny_skia::LineJoin::Round,
                            line_cap: if *closed { tiny_skia::LineCap::Butt } else { tiny_skia::LineCap::Round },
                            ..Stroke::default()
                        };
                        pm.stroke_path(&path, &paint(*c), &st, t, None);
                    }
                }
                Op::Circle { cx, cy, r, fill, stroke } => {
                    let Some(path) = PathBuilder::from_circle(*cx, *cy, r.max(0.1)) else { continue };
                    if let Some(c) = fill {
                        pm.fill_path(&path, &paint(*c), FillRule::Winding, t, None);
                    }
                    if let Some((c, width)) = stroke {
                        let st = Stroke { width: *width, ..Stroke::default() };
                        pm.stroke_path(&path, &paint(*c), &st, t, None);
                    }
                }
                Op::Segments { segs, c, width } => {
                    let mut pb = PathBuilder::new();
                    for q in segs {
                        pb.move_to(q[0], q[1]);
                        pb.line_to(q[2], q[3]);
                    }
                    if let Some(path) = pb.finish() {
                        let st = Stroke { width: *width, line_cap: tiny_skia::LineCap::Round, ..Stroke::default() };
                        pm.stroke_path(&path, &paint(*c), &st, t, None);
                    }
                }
                Op::Text { x, y, s, size, c, vertical } => {
                    raster_text(&mut pm, scale, (*x, *y), s, *size, *c, *vertical)
                }
                Op::Cells { r, nx, ny, colors, hatch } => raster_cells(&mut pm, scale, *r, (*nx, *ny), colors, hatch),
            }
        }
        pm
    }

    fn to_rgb(&self, scale: f32) -> RgbImage {
        let pm = self.to_pixmap(scale);
        let mut img = RgbImage::new(pm.width(), pm.height());
        // The background is opaque white, so premultiplied RGBA is plain RGB here.
        for (dst, src) in img.pixels_mut().zip(pm.pixels()) {
            *dst = Rgb([src.red(), src.green(), src.blue()]);
        }
        img
    }

    /// PNG bytes at `scale` (1: the figure's own size in pixels).
    pub fn png_bytes(&self, scale: f32) -> std::result::Result<Vec<u8>, image::ImageError> {
        let img = self.to_rgb(scale);
        let mut bytes = Vec::new();
        image::codecs::png::PngEncoder::new(&mut bytes).write_image(
            img.as_raw(),
            img.width(),
            img.height(),
            image::ExtendedColorType::Rgb8,
        )?;
        Ok(bytes)
    }

    /// Encode as PNG at `scale` and write atomically; returns the bytes written.
    pub fn save_png(&self, path: &Path, scale: f32) -> Result<Vec<u8>> {
        let bytes = self
            .png_bytes(scale)
            .map_err(|e| Error::Write { path: path.to_path_buf(), source: std::io::Error::other(e.to_string()) })?;
        write_atomic(path, &bytes)?;
        Ok(bytes)
    }

    /// The figure as SVG: the same operations, text as glyph outlines, heatmap cells as one
    /// embedded PNG (nearest-neighbour scaling) with hatching from a pattern. `scale` sets
    /// the nominal size (width and height attributes); the view box stays in figure pixels.
    pub fn svg(&self, scale: f32) -> String {
        let (w, h) = scaled_size(self.w, self.h, scale);
        let mut s = String::with_capacity(64 * 1024);
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {} {}">"#,
            self.w, self.h
        );
        s.push_str(concat!(
            r#"<defs><pattern id="hatch" patternUnits="userSpaceOnUse" width="5.657" height="5.657" "#,
            r#"patternTransform="rotate(45)"><rect width="1.414" height="5.657" fill="white"/></pattern></defs>"#,
            "\n"
        ));
        let _ = writeln!(s, r#"<rect width="{}" height="{}" fill="white"/>"#, self.w, self.h);
        for op in &self.ops {
            match op {
                Op::Rect { r, c } => {
                    let _ = writeln!(
                        s,
                        r#"<rect x="{}" y="{}" width="{}" height="{}" fill="{}"/>"#,
                        r[0],
                        r[1],
                        r[2] - r[0],
                        r[3] - r[1],
                        hex(*c)
                    );
                }
                Op::Path { pts, closed, fill, stroke } => {
                    let mut d = String::new();
                    for (k, p) in pts.iter().enumerate() {
                        let _ = write!(d, "{}{:.2} {:.2}", if k == 0 { "M" } else { "L" }, p.0, p.1);
                    }
                    if *closed {
                        d.push('Z');
                    }
                    let _ = writeln!(s, r#"<path d="{d}" {}/>"#, paint_attrs(*fill, *stroke, !*closed));
                }
                Op::Circle { cx, cy, r, fill, stroke } => {
                    let _ =
                        writeln!(s, r#"<circle cx="{cx}" cy="{cy}" r="{r}" {}/>"#, paint_attrs(*fill, *stroke, false));
                }
                Op::Segments { segs, c, width } => {
                    let mut d = String::with_capacity(segs.len() * 28);
                    for q in segs {
                        let _ = write!(d, "M{:.1} {:.1}L{:.1} {:.1}", q[0], q[1], q[2], q[3]);
                    }
                    let _ = writeln!(
                        s,
                        r#"<path d="{d}" fill="none" stroke="{}" stroke-width="{width}" stroke-linecap="round"/>"#,
                        hex(*c)
                    );
                }
                Op::Text { x, y, s: text, size, c, vertical } => {
                    let d = glyph_path(text, *size);
                    let tr = if *vertical {
                        format!("translate({x} {y}) rotate(-90)")
                    } else {
                        format!("translate({x} {y})")
                    };
                    let _ = writeln!(s, r#"<path transform="{tr}" d="{d}" fill="{}"/>"#, hex(*c));
                }
                Op::Cells { r, nx, ny, colors, hatch } => {
                    let mut img = RgbImage::new(*nx as u32, *ny as u32);
                    for iy in 0..*ny {
                        for ix in 0..*nx {
                            img.put_pixel(ix as u32, (ny - 1 - iy) as u32, Rgb(colors[ix + nx * iy]));
                        }
                    }
                    let mut png = Vec::new();
                    let _ = image::codecs::png::PngEncoder::new(&mut png).write_image(
                        img.as_raw(),
                        img.width(),
                        img.height(),
                        image::ExtendedColorType::Rgb8,
                    );
                    let b64 = base64::engine::general_purpose::STANDARD.encode(&png);
                    let _ = writeln!(
                        s,
                        r#"<image x="{}" y="{}" width="{}" height="{}" preserveAspectRatio="none" style="image-rendering:pixelated" href="data:image/png;base64,{b64}"/>"#,
                        r[0],
                        r[1],
                        r[2] - r[0],
                        r[3] - r[1]
                    );
                    // Hatched cells as runs along each row.
                    let (cw, ch) = ((r[2] - r[0]) / *nx as f32, (r[3] - r[1]) / *ny as f32);
                    for iy in 0..*ny {
                        let mut ix = 0;
                        while ix < *nx {
                            if !hatch.get(ix + nx * iy).copied().unwrap_or(false) {
                                ix += 1;
                                continue;
                            }
                            let start = ix;
                            while ix < *nx && hatch.get(ix + nx * iy).copied().unwrap_or(false) {
                                ix += 1;
                            }
                            let _ = writeln!(
                                s,
                                r#"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}" fill="url(#hatch)"/>"#,
                                r[0] + start as f32 * cw,
                                r[3] - (iy + 1) as f32 * ch,
                                (ix - start) as f32 * cw,
                                ch
                            );
                        }
                    }
                }
            }
        }
        s.push_str("</svg>\n");
        s
    }

    pub fn save_svg(&self, path: &Path, scale: f32) -> Result<()> {
        write_atomic(path, self.svg(scale).as_bytes())
    }
}

/// The box of [`Canvas::label`] at (x, y).
pub fn label_box(x: i32, y: i32, s: &str, size: i32) -> (i32, i32, i32, i32) {
    (x - 2, y - 2, x + text_width(s, size) + 1, y + text_height(size) + 1)
}

fn scaled_size(w: u32, h: u32, scale: f32) -> (u32, u32) {
    (((w as f32 * scale).round() as u32).max(1), ((h as f32 * scale).round() as u32).max(1))
}

fn paint(c: Color) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(c[0], c[1], c[2], 255);
    p.anti_alias = true;
    p
}

fn hex(c: Color) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

fn paint_attrs(fill: Option<Color>, stroke: Option<(Color, f32)>, round: bool) -> String {
    let mut a = match fill {
        Some(c) => format!(r#"fill="{}""#, hex(c)),
        None => r#"fill="none""#.to_string(),
    };
    if let Some((c, w)) = stroke {
        let _ = write!(a, r#" stroke="{}" stroke-width="{w}" stroke-linejoin="round""#, hex(c));
        if round {
            a.push_str(r#" stroke-linecap="round""#);
        }
    }
    a
}

/// Glyph outlines of `s` as SVG path data, the text box's top-left at the origin.
fn glyph_path(s: &str, size: i32) -> String {
    let f = font().as_scaled(px_scale(size));
    let k = f.h_scale_factor();
    let base = f.ascent();
    let mut d = String::new();
    let mut pen = 0.0f32;
    let mut prev = None;
    for ch in s.chars() {
        let id = f.glyph_id(ch);
        if let Some(p) = prev {
            pen += f.kern(p, id);
        }
        if let Some(o) = font().outline(id) {
            let m = |p: ab_glyph::Point| (pen + p.x * k, base - p.y * k);
            let mut last: Option<(f32, f32)> = None;
            for c in &o.curves {
                let (from, seg) = match c {
                    OutlineCurve::Line(a, b) => {
                        let (b, a) = (m(*b), m(*a));
                        (a, format!("L{:.2} {:.2}", b.0, b.1))
                    }
                    OutlineCurve::Quad(a, b, c) => {
                        let (a, b, c) = (m(*a), m(*b), m(*c));
                        (a, format!("Q{:.2} {:.2} {:.2} {:.2}", b.0, b.1, c.0, c.1))
                    }
                    OutlineCurve::Cubic(a, b, c, e) => {
                        let (a, b, c, e) = (m(*a), m(*b), m(*c), m(*e));
                        (a, format!("C{:.2} {:.2} {:.2} {:.2} {:.2} {:.2}", b.0, b.1, c.0, c.1, e.0, e.1))
                    }
                };
                let joined = last.is_some_and(|l| (l.0 - from.0).abs() < 1e-3 && (l.1 - from.1).abs() < 1e-3);
                if !joined {
                    let _ = write!(d, "M{:.2} {:.2}", from.0, from.1);
                }
                d.push_str(&seg);
                last = Some(match c {
                    OutlineCurve::Line(_, b) | OutlineCurve::Quad(_, _, b) | OutlineCurve::Cubic(_, _, _, b) => m(*b),
                });
            }
        }
        pen += f.h_advance(id);
        prev = Some(id);
    }
    d
}

/// Blend `c` over pixel `i` with coverage `a` (the pixmap is opaque).
#[inline]
fn blend(px: &mut [PremultipliedColorU8], i: usize, c: Color, a: f32) {
    let a = a.clamp(0.0, 1.0);
    if a <= 0.0 {
        return;
    }
    let d = px[i];
    let mix = |dst: u8, src: u8| (dst as f32 + (src as f32 - dst as f32) * a).round() as u8;
    if let Some(p) = PremultipliedColorU8::from_rgba(mix(d.red(), c[0]), mix(d.green(), c[1]), mix(d.blue(), c[2]), 255)
    {
        px[i] = p;
    }
}

fn raster_text(pm: &mut Pixmap, scale: f32, (x, y): (f32, f32), s: &str, size: i32, c: Color, vertical: bool) {
    let sc = PxScale::from(text_height(size) as f32 * scale);
    let f = font().as_scaled(sc);
    let (w, h) = (pm.width() as i32, pm.height() as i32);
    let (ox, oy) = (x * scale, y * scale);
    let base = f.ascent();
    let mut pen = 0.0f32;
    let mut prev = None;
    let px = pm.pixels_mut();
    for ch in s.chars() {
        let id = f.glyph_id(ch);
        if let Some(p) = prev {
            pen += f.kern(p, id);
        }
        // Horizontal text is laid out at its device position (subpixel-exact); vertical text
        // is laid out along u (reading direction) and v (down from the top), then turned.
        let pos = if vertical { point(pen, base) } else { point(ox + pen, oy + base) };
        let g = id.with_scale_and_position(sc, pos);
        if let Some(og) = f.outline_glyph(g) {
            let b = og.px_bounds();
            og.draw(|gx, gy, cov| {
                let (u, v) = (b.min.x as i32 + gx as i32, b.min.y as i32 + gy as i32);
                let (dx, dy) = if vertical { (ox as i32 + v, oy as i32 - 1 - u) } else { (u, v) };
                if dx >= 0 && dy >= 0 && dx < w && dy < h {
                    blend(px, (dy * w + dx) as usize, c, cov);
                }
            });
        }
        pen += f.h_advance(id);
        prev = Some(id);
    }
}

fn raster_cells(pm: &mut Pixmap, scale: f32, r: [f32; 4], (nx, ny): (usize, usize), colors: &[Color], hatch: &[bool]) {
    let (w, h) = (pm.width() as i32, pm.height() as i32);
    let (x0, y0) = ((r[0] * scale).round() as i32, (r[1] * scale).round() as i32);
    let (x1, y1) = ((r[2] * scale).round() as i32, (r[3] * scale).round() as i32);
    let (cw, ch) = ((x1 - x0).max(1) as usize, (y1 - y0).max(1) as usize);
    let period = (8.0 * scale).round().max(2.0) as i32;
    let band = (2.0 * scale).round().max(1.0) as i32;
    let px = pm.pixels_mut();
    for py in 0..ch as i32 {
        let iy = ny - 1 - ((py as usize * ny) / ch).min(ny - 1);
        for qx in 0..cw as i32 {
            let ix = ((qx as usize * nx) / cw).min(nx - 1);
            let k = ix + nx * iy;
            let hatched = hatch.get(k).copied().unwrap_or(false) && (qx + py) % period < band;
            let c = if hatched { WHITE } else { colors[k] };
            let (dx, dy) = (x0 + qx, y0 + py);
            if dx >= 0
                && dy >= 0
                && dx < w
                && dy < h
                && let Some(p) = PremultipliedColorU8::from_rgba(c[0], c[1], c[2], 255)
            {
                px[(dy * w + dx) as usize] = p;
            }
        }
    }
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
    [0, 1, 2].map(|j| round_u8(a[j] as f64 + f * (b[j] as f64 - a[j] as f64)))
}

/// `x.round() as u8` for `x` in [0, 255], without the call to libm's `round` (x86-64's
/// baseline has no rounding instruction; a heatmap rounds three channels per cell): the
/// fraction above the truncation is exact, so ties go up as `round`'s do.
#[inline]
fn round_u8(x: f64) -> u8 {
    let i = x as u8;
    if x - i as f64 >= 0.5 && i < u8::MAX { i + 1 } else { i }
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

/// Split text into lines no wider than `max_px` at `size`, at spaces.
pub fn wrap_px(s: &str, max_px: i32, size: i32) -> Vec<String> {
    let mut out = vec![String::new()];
    for word in s.split(' ') {
        let cur = out.last_mut().expect("non-empty");
        let candidate = if cur.is_empty() { word.to_string() } else { format!("{cur} {word}") };
        if !cur.is_empty() && text_width(&candidate, size) > max_px {
            out.push(word.to_string());
        } else {
            *cur = candidate;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn round_u8_is_round() {
        for k in 0..=2_550_000u32 {
            let x = k as f64 / 10_000.0;
            assert_eq!(super::round_u8(x), x.round() as u8, "{x}");
        }
        for x in [0.5, 1.5, 254.5, 0.49999999999999994, 254.49999999999997, 255.0, 0.0] {
            assert_eq!(super::round_u8(x), x.round() as u8, "{x}");
        }
    }

    use super::*;

    #[test]
    fn text_is_antialiased_and_svg_has_its_outlines() {
        let mut cv = Canvas::new(120, 40);
        let w = cv.text(4, 4, "t100 [s]", 1, BLACK);
        assert!(w > 30 && w < 80, "width {w}");
        let mut grey = 0;
        let mut black = 0;
        for y in 0..40 {
            for x in 0..120 {
                match cv.get(x, y) {
                    [255, 255, 255] => {}
                    [r, ..] if r < 64 => black += 1,
                    _ => grey += 1,
                }
            }
        }
        assert!(grey > 20 && black > 5, "antialiased glyphs: {grey} partial, {black} dark");
        let svg = cv.svg(1.0);
        assert!(svg.contains("<path transform=\"translate(4 4)\" d=\"M"), "{svg}");
        // A scale factor scales the raster, not the layout.
        let big = cv.to_rgb(2.0);
        assert_eq!((big.width(), big.height()), (240, 80));
    }

    #[test]
    fn fills_on_the_pixel_grid_are_exact() {
        let mut cv = Canvas::new(20, 20);
        cv.rect(2, 2, 5, 5, RED);
        assert_eq!(cv.get(2, 2), RED);
        assert_eq!(cv.get(5, 5), RED);
        assert_eq!(cv.get(6, 6), WHITE);
        cv.cells((10, 10, 8, 8), 2, 2, vec![RED, BLACK, WHITE, CYAN], vec![]);
        assert_eq!(cv.get(11, 17), RED, "row 0 is at the bottom");
        assert_eq!(cv.get(16, 11), CYAN);
    }
}
