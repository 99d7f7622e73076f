//! Figures of the shipped scans: no label collides with another label, a marker or the
//! legend (from the boxes the canvas records as it places them), and golden images with a
//! perceptual tolerance.
//!
//! Golden images live in tests/golden/. A missing one is written (and the test says so);
//! `DRIVESPACE_UPDATE_GOLDEN=1` rewrites them all. A mismatch saves the actual image and a
//! difference image under target/tmp/golden-failures/.

use crate::common;

use std::path::{Path, PathBuf};

use drivespace::plot::canvas::{BoxKind, Placed, rects_overlap};
use drivespace::scan::evaluate::evaluate;
use drivespace::scan::outputs::figures::{Figure, figures};
use drivespace::scan::outputs::files::pareto_fronts;
use drivespace::scan::refine::refine;
use drivespace::sim::select::Backend;
use image::{Rgb, RgbImage};

const SHIPPED: [&str; 4] = [
    "scans/mini-cooper-se.toml",
    "scans/mini-cooper-se-paper.toml",
    "scans/mini-cooper-se-range.toml",
    "scans/tesla-s-p85.toml",
];

fn shipped_figures(file: &str) -> Vec<Figure> {
    let scan = common::load(file, &[]);
    let grid = evaluate(&scan, &Backend::Cpu, false, false).unwrap();
    let refs = refine(&scan, &grid, scan.grid.as_ref().unwrap().starts);
    let fronts = pareto_fronts(&scan, &grid);
    let px = drivespace::plot::heatmap::PLOT_PX;
    let mut res = drivespace::scan::stream::Results::of_grid(&scan, &grid, px).unwrap();
    let plane = res.plane.take();
    figures(&scan, &res, plane, &refs, &fronts, px)
}

/// Pairs of recorded boxes that collide: a label with any other box, or two legend entries.
fn collisions(placed: &[Placed]) -> Vec<String> {
    let mut out = Vec::new();
    for (i, a) in placed.iter().enumerate() {
        for b in &placed[i + 1..] {
            let relevant = a.kind == BoxKind::Label
                || b.kind == BoxKind::Label
                || (a.kind == BoxKind::Legend && b.kind == BoxKind::Legend);
            if relevant && rects_overlap(a.rect, b.rect) {
                out.push(format!(
                    "{:?} {:?} {:?} overlaps {:?} {:?} {:?}",
                    a.kind, a.what, a.rect, b.kind, b.what, b.rect
                ));
            }
        }
    }
    out
}

#[test]
fn labels_of_the_shipped_scans_do_not_collide() {
    let mut labels = 0;
    for file in SHIPPED {
        for f in shipped_figures(file) {
            let placed = f.canvas.placed();
            let c = collisions(placed);
            assert!(c.is_empty(), "{file} {}: {c:#?}", f.image.file);
            for p in placed {
                let r = p.rect;
                assert!(
                    r.0 >= 0 && r.1 >= 0 && r.2 < f.canvas.width() && r.3 < f.canvas.height(),
                    "{file} {}: {:?} {:?} outside the image",
                    f.image.file,
                    p.what,
                    p.rect
                );
            }
            labels += placed.iter().filter(|p| p.kind == BoxKind::Label).count();
        }
    }
    // The check has something to check: iso-line and reference labels are placed.
    assert!(labels > 50, "only {labels} labels placed");
}

#[test]
fn collision_check_sees_an_overlap() {
    let a = Placed { kind: BoxKind::Label, what: "a".into(), rect: (0, 0, 10, 10) };
    let b = Placed { kind: BoxKind::Marker, what: "b".into(), rect: (10, 10, 20, 20) };
    let c = Placed { kind: BoxKind::Marker, what: "c".into(), rect: (11, 0, 20, 9) };
    assert_eq!(collisions(&[a.clone(), b.clone()]).len(), 1, "touching boxes overlap");
    assert!(collisions(&[a, c]).is_empty());
    // Markers may overlap markers (several searches end at one optimum).
    let d = Placed { kind: BoxKind::Marker, what: "d".into(), rect: (12, 12, 30, 30) };
    assert!(collisions(&[b, d]).is_empty());
}

/// CIELAB of an sRGB colour (D65).
fn lab(c: [u8; 3]) -> [f64; 3] {
    let lin = |u: u8| {
        let v = u as f64 / 255.0;
        if v <= 0.04045 { v / 12.92 } else { ((v + 0.055) / 1.055).powf(2.4) }
    };
    let (r, g, b) = (lin(c[0]), lin(c[1]), lin(c[2]));
    let x = (0.4124 * r + 0.3576 * g + 0.1805 * b) / 0.95047;
    let y = 0.2126 * r + 0.7152 * g + 0.0722 * b;
    let z = (0.0193 * r + 0.1192 * g + 0.9505 * b) / 1.08883;
    let f = |t: f64| if t > 0.008856 { t.cbrt() } else { 7.787 * t + 16.0 / 116.0 };
    let (fx, fy, fz) = (f(x), f(y), f(z));
    [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
}

/// Perceptual comparison: the share of pixels whose colour differs visibly (ΔE*76 > 10)
/// and the mean ΔE, with a difference image (red where visibly different).
fn compare(want: &RgbImage, got: &RgbImage) -> Result<(), (String, RgbImage)> {
    if want.dimensions() != got.dimensions() {
        return Err((format!("size {:?} instead of {:?}", got.dimensions(), want.dimensions()), got.clone()));
    }
    let mut diff = RgbImage::new(want.width(), want.height());
    let (mut visible, mut total) = (0usize, 0.0f64);
    for ((w, g), d) in want.pixels().zip(got.pixels()).zip(diff.pixels_mut()) {
        let (a, b) = (lab(w.0), lab(g.0));
        let de = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        total += de;
        if de > 10.0 {
            visible += 1;
            *d = Rgb([255, 0, 0]);
        } else {
            let v = 255 - ((255 - w.0.iter().map(|&u| u as u32).sum::<u32>() / 3) / 4) as u8;
            *d = Rgb([v, v, v]);
        }
    }
    let n = (want.width() * want.height()) as f64;
    let (share, mean) = (visible as f64 / n, total / n);
    // Tolerance: 0.2 % of the pixels visibly different, mean ΔE 0.5 (antialiasing and
    // rounding differences stay far below; a moved label or a changed colour scale does not).
    if share > 0.002 || mean > 0.5 {
        return Err((format!("{:.3} % of pixels differ visibly, mean dE {mean:.3}", 100.0 * share), diff));
    }
    Ok(())
}

fn check_golden(name: &str, img: &RgbImage) -> Option<String> {
    let golden = common::repo("tests/golden").join(name);
    let update = std::env::var("DRIVESPACE_UPDATE_GOLDEN").as_deref() == Ok("1");
    if update || !golden.exists() {
        std::fs::create_dir_all(golden.parent().unwrap()).unwrap();
        img.save(&golden).unwrap();
        eprintln!("notice: wrote golden image {}", golden.display());
        return None;
    }
    let want = image::open(&golden).unwrap().to_rgb8();
    let Err((why, diff)) = compare(&want, img) else { return None };
    let dir: PathBuf = Path::new(env!("CARGO_TARGET_TMPDIR")).join("golden-failures");
    std::fs::create_dir_all(&dir).unwrap();
    let stem = name.replace('/', "_");
    img.save(dir.join(format!("{stem}.actual.png"))).unwrap();
    diff.save(dir.join(format!("{stem}.diff.png"))).unwrap();
    Some(format!("{name}: {why} (actual and difference in {})", dir.display()))
}

#[test]
fn golden_images_of_the_shipped_scans() {
    let picks: [(&str, &[&str]); 4] = [
        ("scans/mini-cooper-se.toml", &["heatmap_j1.png", "heatmap_vmax_m_s.png", "pareto_t100_s_vmax_m_s.png"]),
        ("scans/mini-cooper-se-paper.toml", &["heatmap_j3.png"]),
        ("scans/mini-cooper-se-range.toml", &["heatmap_frugal_8s.png", "heatmap_wltc3b_wh_per_km.png"]),
        ("scans/tesla-s-p85.toml", &["line_t100_s.png"]),
    ];
    let mut failures = Vec::new();
    for (file, wanted) in picks {
        let stem = Path::new(file).file_stem().unwrap().to_string_lossy().into_owned();
        let figs = shipped_figures(file);
        for w in wanted {
            let f = figs.iter().find(|f| f.image.file == *w).unwrap_or_else(|| panic!("{file} draws no {w}"));
            let png = f.canvas.png_bytes(1.0).unwrap();
            let img = image::load_from_memory(&png).unwrap().to_rgb8();
            if let Some(e) = check_golden(&format!("{stem}/{w}"), &img) {
                failures.push(e);
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn the_perceptual_comparison_fails_on_a_visible_change() {
    let mut a = RgbImage::from_pixel(200, 200, Rgb([255, 255, 255]));
    for y in 50..150 {
        for x in 50..150 {
            a.put_pixel(x, y, Rgb([68, 1, 84]));
        }
    }
    // Off by one everywhere: invisible.
    let mut b = a.clone();
    for p in b.pixels_mut() {
        p.0 = p.0.map(|u| u.saturating_sub(1));
    }
    assert!(compare(&a, &b).is_ok());
    // A 20 x 20 block in another colour (1 % of the image): visible.
    let mut c = a.clone();
    for y in 60..80 {
        for x in 60..80 {
            c.put_pixel(x, y, Rgb([253, 231, 37]));
        }
    }
    assert!(compare(&a, &c).is_err());
    assert!(compare(&a, &RgbImage::new(100, 100)).is_err(), "a size change fails");
}

/// Elements of an SVG (its start tags).
fn svg_elements(svg: &str) -> usize {
    svg.matches('<').count() - svg.matches("</").count()
}

/// A heatmap of a grid larger than its plot is drawn from the cells the plot shows, one per
/// pixel: its raster equals the drawing of every cell, pixel for pixel, at scale 1 and at
/// the scale of --image-width 1600; its SVG embeds the raster, not the grid.
#[test]
fn a_large_grid_is_drawn_from_its_pixel_raster() {
    use drivespace::plot::heatmap::{AxisMap, HeatmapSpec, PLOT_PX, raster_indices, render};
    let (nx, ny) = (1500, 1100);
    let values: Vec<Option<f64>> = (0..nx * ny)
        .map(|c| {
            let (i, j) = ((c % nx) as f64, (c / nx) as f64);
            ((i - 700.0).powi(2) + (j - 400.0).powi(2) > 90_000.0).then(|| (i * 0.013).sin() + (j * 0.021).cos())
        })
        .collect();
    let spec = |values: Vec<Option<f64>>, raster: Option<(usize, usize)>| HeatmapSpec {
        raster,
        color_range: Some((-2.0, 2.0)),
        ..HeatmapSpec::new(
            AxisMap { first: 1.0, last: 2.0, n: nx, log: false },
            AxisMap { first: 0.0, last: 5.0, n: ny, log: false },
            values,
        )
    };
    for scale in [1.0f32, 2.0] {
        let px = (PLOT_PX as f32 * scale).round() as usize;
        let (ix, iy) = (raster_indices(nx, px, false).unwrap(), raster_indices(ny, px, true).unwrap());
        let small: Vec<Option<f64>> =
            iy.iter().flat_map(|&j| ix.iter().map(move |&i| (i, j))).map(|(i, j)| values[i + nx * j]).collect();
        let (full, g) = render(&spec(values.clone(), None));
        let (reduced, _) = render(&spec(small, Some((px, px))));
        let (a, b) = (
            image::load_from_memory(&full.png_bytes(scale).unwrap()).unwrap().to_rgb8(),
            image::load_from_memory(&reduced.png_bytes(scale).unwrap()).unwrap().to_rgb8(),
        );
        let s = |v: i32| (v as f32 * scale).round() as u32;
        let mut differ = 0;
        for y in s(g.y0)..s(g.y0 + g.h) {
            for x in s(g.x0)..s(g.x0 + g.w) {
                differ += usize::from(a.get_pixel(x, y) != b.get_pixel(x, y));
            }
        }
        assert_eq!(differ, 0, "scale {scale}: the raster is the drawing of every cell");
    }
    // Grids that fit are not reduced.
    assert!(raster_indices(480, 480, false).is_none() && raster_indices(2, 480, true).is_none());
}

/// No SVG of the shipped Mini scan (512 x 512 cells) carries more elements than its image
/// has pixels: the Pareto cloud of 262,144 cells is a density raster (it was a circle per
/// cell, 10.8 MB), the front stays a line through every non-dominated cell.
#[test]
fn svg_figures_are_bounded_by_their_pixels() {
    let dir = common::tmp("svg-bounded");
    for f in shipped_figures("scans/mini-cooper-se.toml") {
        let path = dir.join(f.image.file.replace(".png", ".svg"));
        f.canvas.save_svg(&path, 1.0).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        let (w, h) = (f.canvas.width() as usize, f.canvas.height() as usize);
        assert!(svg_elements(&svg) <= w * h, "{}: {} elements", f.image.file, svg_elements(&svg));
        assert!(svg.len() < 2_000_000, "{}: {} bytes", f.image.file, svg.len());
    }
}

/// A scan's maps are drawn from its plane gathered as columns from the stream (the metrics
/// the maps may read, each objective's infeasible cells), not from every cell's metrics:
/// they equal, pixel for pixel, the maps drawn from the grid in memory — with constraints
/// (hatched cells, constraint iso-lines), file contours, and an axis reduced to the raster.
#[test]
fn maps_from_the_gathered_plane_equal_the_maps_of_the_grid() {
    use drivespace::plot::heatmap::{PLOT_PX, render};
    let cases = [
        (
            "scans/mini-cooper-se-range.toml",
            r#"scan.axes=[{path="vehicle.gear_ratio",min=4,max=14,points=40},{path="motor.max_torque_nm",min=150,max=500,points=36}]"#,
        ),
        (
            "scans/mini-cooper-se.toml",
            r#"scan.axes=[{path="vehicle.gear_ratio",min=4,max=16,points=700},{path="motor.max_torque_nm",min=150,max=700,points=9}]"#,
        ),
    ];
    for (file, axes) in cases {
        let scan = common::load(file, &[axes, "scan.reference_points=[]"]);
        let grid = evaluate(&scan, &Backend::Cpu, false, false).unwrap();
        let mut res = drivespace::scan::stream::Results::of_grid(&scan, &grid, PLOT_PX).unwrap();
        assert!(matches!(res.plane, Some(drivespace::scan::stream::Plane::Map(_))), "{file}: a 2-D plane as columns");
        let reduced = res.plane_reduced;
        let plane = res.plane.take();
        let streamed = figures(&scan, &res, plane, &[], &[], PLOT_PX);
        let held = drivespace::scan::outputs::figures::heatmap_specs(&scan, &grid, &[]);
        assert!(held.len() > 4, "{file}: {} maps", held.len());
        for (image, spec) in &held {
            let f = streamed.iter().find(|f| f.image.file == image.file).unwrap_or_else(|| panic!("{}", image.file));
            let canvas = render(spec).0;
            let (w, h) = (canvas.width(), canvas.height());
            assert_eq!((w, h), (f.canvas.width(), f.canvas.height()), "{}", image.file);
            let differ = (0..h)
                .flat_map(|y| (0..w).map(move |x| (x, y)))
                .filter(|&(x, y)| canvas.get(x, y) != f.canvas.get(x, y))
                .count();
            assert_eq!(differ, 0, "{file} {}: {differ} pixels differ (reduced: {reduced})", image.file);
        }
        if file.ends_with("range.toml") {
            assert!(held.iter().any(|(_, s)| s.infeasible.iter().any(|&b| b)), "{file}: some cells hatched");
        } else {
            assert!(reduced, "{file}: 700 points on x are more than the plot's pixels");
        }
    }
}
