//! Scans end to end (CPU backend): outputs and their columns, refinement from grid cells,
//! images; plus the plotting primitives on synthetic data.

use drivespace::io::write_atomic;
use drivespace::plot::canvas::{BoxKind, NOT_REACHED, WHITE, viridis};
use drivespace::plot::heatmap::{self, AxisMap, HeatmapSpec, contour_segments};
use drivespace::scan::Scan;
use drivespace::sim::select::Backend;
use serde_json::Value;

use crate::common;
use crate::common::{bin, repo};

fn tmp(tag: &str) -> common::TmpDir {
    common::tmp(&format!("scan-{tag}"))
}

fn run_scan(file: &str, sets: &[&str], tag: &str) -> (common::TmpDir, Value) {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let scan = Scan::load(&repo(file), &sets).unwrap();
    let out = tmp(tag);
    let s =
        drivespace::scan::pipeline::run_scan(&scan, &drivespace::scan::pipeline::RunOptions::new(&Backend::Cpu), &out)
            .unwrap();
    (out, serde_json::to_value(&s).unwrap())
}

fn spec(values: Vec<Option<f64>>, nx: usize, ny: usize, log: bool) -> HeatmapSpec {
    HeatmapSpec {
        title: "test".into(),
        subtitle: "J = x".into(),
        x_label: "gear ratio i [-]".into(),
        y_label: "peak torque M_max [Nm]".into(),
        bar_label: "J [-]".into(),
        log_color: log,
        ..HeatmapSpec::new(
            AxisMap { first: 1.0, last: nx as f64, n: nx, log: false },
            AxisMap { first: 10.0, last: 10.0 * ny as f64, n: ny, log: false },
            values,
        )
    }
}

#[test]
fn heatmap_cell_colours_follow_the_colour_map() {
    let (nx, ny) = (8, 6);
    let mut values: Vec<Option<f64>> = (0..nx * ny).map(|c| Some(c as f64 * 1.5)).collect();
    values[13] = None;
    let (cv, g) = heatmap::render(&spec(values.clone(), nx, ny, false));
    for c in [0, 5, 13, 22, 47] {
        let (px, py) = g.cell_px(c % nx, c / nx, nx, ny);
        let want = match values[c] {
            Some(v) => viridis(g.t(v)),
            None => NOT_REACHED,
        };
        assert_eq!(cv.get(px, py), want, "cell {c}");
    }
    // The ends of the map: lowest value darkest, highest brightest.
    assert_eq!(cv.get(g.cell_px(0, 0, nx, ny).0, g.cell_px(0, 0, nx, ny).1), viridis(0.0));
    assert_eq!(cv.get(g.cell_px(7, 5, nx, ny).0, g.cell_px(7, 5, nx, ny).1), viridis(1.0));
    // Log scale: 1, 10, 100, 1000 at even steps of the map.
    let vals: Vec<Option<f64>> = (0..4).map(|k| Some(10f64.powi(k))).collect();
    let (cv, g) = heatmap::render(&spec(vals, 4, 1, true));
    for k in 0..4 {
        let (px, py) = g.cell_px(k, 0, 4, 1);
        assert_eq!(cv.get(px, py), viridis(k as f64 / 3.0), "log cell {k}");
    }
}

#[test]
fn heatmap_has_axes_colour_bar_and_legend() {
    let values: Vec<Option<f64>> = (0..100).map(|c| if c % 7 == 0 { None } else { Some(c as f64) }).collect();
    let (cv, g) = heatmap::render(&spec(values, 10, 10, false));
    let ink = |x0: i32, y0: i32, x1: i32, y1: i32| {
        let mut n = 0;
        for y in y0..y1 {
            for x in x0..x1 {
                n += (cv.get(x, y) != WHITE) as usize;
            }
        }
        n
    };
    assert!(ink(0, g.y0, g.x0 - 2, g.y0 + g.h) > 200, "y ticks and label");
    assert!(ink(g.x0, g.y0 + g.h + 2, g.x0 + g.w, g.y0 + g.h + 45) > 300, "x ticks and label");
    assert!(ink(g.bar_x, g.y0, g.bar_x + 20, g.y0 + g.h) > 20 * g.h as usize / 2, "colour bar");
    assert!(ink(g.bar_x + 22, g.y0, cv.width(), g.y0 + g.h) > 100, "colour bar ticks");
    let legend = ink(g.x0, g.y0 + g.h + 45, g.x0 + 300, g.y0 + g.h + 62);
    assert!(legend > 50, "legend");
    // The not-reached swatch is in the legend.
    let mut swatch = false;
    for y in g.y0 + g.h + 45..g.y0 + g.h + 62 {
        for x in g.x0..g.x0 + 16 {
            swatch |= cv.get(x, y) == NOT_REACHED;
        }
    }
    assert!(swatch);
}

#[test]
fn contours_of_a_plane_sit_where_the_level_is() {
    // v = ix on a 11 x 5 grid: the level 4.5 crosses halfway between columns 4 and 5.
    let v: Vec<Option<f64>> = (0..55).map(|c| Some((c % 11) as f64)).collect();
    let segs = contour_segments(&v, 11, 5, 4.5);
    assert_eq!(segs.len(), 4);
    for (a, b) in segs {
        assert!((a.0 - 5.0 / 11.0).abs() < 1e-12 && (b.0 - 5.0 / 11.0).abs() < 1e-12);
    }
}

#[test]
fn one_axis_scan_gives_line_plots_and_tesla_optimum() {
    let (out, s) = run_scan(
        "scans/tesla-s-p85.toml",
        &["scan.axes=[{path=\"vehicle.gear_ratio\", min=2.0, max=20.0, points=73}]"],
        "tesla",
    );
    for f in [
        "line_t100.png",
        "line_t_quarter.png",
        "line_vmax_100s.png",
        "line_t100_s.png",
        "grid.csv",
        "summary.json",
        "report.md",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let img = image::open(out.join("line_t_quarter.png")).unwrap().to_rgb8();
    let series = img.pixels().filter(|p| p.0 == [31, 119, 180]).count();
    assert!(series > 200, "the line is drawn ({series} px)");
    let best = &s["objectives"]["t_quarter"]["best"];
    let i = best["x"]["vehicle.gear_ratio"].as_f64().unwrap();
    assert!((i - 11.458).abs() <= 0.02, "refined argmin t_quarter {i}");
    assert!((best["objective"].as_f64().unwrap() - 12.850).abs() <= 0.005);
    // v_end is used by an objective, so every cell ran to t_end and the column is filled.
    let csv = std::fs::read_to_string(out.join("grid.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "v_end_m_s").unwrap();
    assert!(csv.lines().skip(1).all(|l| !l.split(',').nth(col).unwrap().is_empty()));
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn mini_grid_multistart_finds_spec_optima() {
    let (out, s) = run_scan(
        "scans/mini-cooper-se.toml",
        &[
            "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points=96}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=96}]",
        ],
        "mini",
    );
    let o = &s["objectives"];
    let x = |n: &str| {
        (
            o[n]["best"]["x"]["motor.max_torque_nm"].as_f64().unwrap(),
            o[n]["best"]["x"]["vehicle.gear_ratio"].as_f64().unwrap(),
        )
    };
    let t100 = |n: &str| o[n]["best"]["metrics"]["t100_s"].as_f64().unwrap();
    // SPEC §7 (the optimum is unique for J2 and J3; for J1 any point with t100 = 4 is).
    for (n, m, i, t) in [("j2", 447.5, 12.291, 4.543), ("j2_3_35", 507.9, 11.980, 4.055), ("j3", 383.6, 6.697, 6.165)] {
        let (mm, ii) = x(n);
        assert!((mm - m).abs() <= 1.0 && (ii - i).abs() <= 0.02, "{n}: ({mm}, {ii})");
        assert!((t100(n) - t).abs() <= 0.005, "{n} t100");
    }
    assert!((t100("j1") - 4.0).abs() <= 0.005);
    let starts = o["j3"]["starts"].as_array().unwrap();
    assert!(starts.len() >= 2 && starts.len() <= 5);
    for st in starts {
        for k in ["x", "objective", "metrics", "iterations", "evaluations", "termination", "start"] {
            assert!(st.get(k).is_some(), "start record lacks {k}");
        }
    }
    for f in [
        "heatmap_j1.png",
        "heatmap_j2.png",
        "heatmap_j3.png",
        "heatmap_t100_s.png",
        "heatmap_p_n_w.png",
        "pareto_t100_s_p_n_w.csv",
        "pareto_t100_s_p_n_w.png",
        "report.md",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let csv = std::fs::read_to_string(out.join("grid.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    for k in [
        "vehicle.gear_ratio",
        "motor.max_torque_nm",
        "t100_s",
        "t_quarter_s",
        "v_quarter_m_s",
        "vmax_m_s",
        "p_n_w",
        "j1",
        "j3",
    ] {
        assert!(header.contains(&k), "grid.csv lacks {k}");
    }
    assert_eq!(csv.lines().count(), 96 * 96 + 1);
    // Cells past the speed cap never reach 100 km/h: an empty field, not a number.
    let col = header.iter().position(|h| *h == "t100_s").unwrap();
    assert!(csv.lines().skip(1).any(|l| l.split(',').nth(col) == Some("")));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("![heatmap_j3.png](heatmap_j3.png)") && report.contains("| j3 |"));
    let sum: Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(sum["grid"]["cells"], 96 * 96);
    assert_eq!(sum["file_sha256"].as_str().unwrap().len(), 64);
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn atomic_write_replaces_whole_files_and_leaves_no_temporaries() {
    let d = tmp("atomic");
    let p = d.join("a.txt");
    write_atomic(&p, b"old").unwrap();
    write_atomic(&p, b"new contents").unwrap();
    assert_eq!(std::fs::read(&p).unwrap(), b"new contents");
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
    std::fs::remove_dir_all(&d).ok();
}

const SMALL: &str = "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points=24}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=20}]";

#[test]
fn cli_scan_backends_and_failures() {
    let out = tmp("cli");
    // No adapter (wgpu told to look only for Metal): auto falls back with a notice...
    let o = bin()
        .env("WGPU_BACKEND", "metal")
        .args(["scan", "scans/mini-cooper-se.toml", "--set", SMALL, "--out", out.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("notice: no GPU adapter found"));
    let s: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["backend"], "cpu");
    // ... and --backend gpu is an input error.
    let o = bin()
        .env("WGPU_BACKEND", "metal")
        .args(["scan", "scans/mini-cooper-se.toml", "--backend", "gpu", "--set", SMALL])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no GPU adapter"));
    // --starts overrides the file; 0 skips refinement and says so.
    let o = bin()
        .args(["scan", "scans/mini-cooper-se.toml", "--backend", "cpu", "--set", SMALL, "--starts", "2"])
        .args(["--out", out.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    let s: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(s["objectives"]["j3"]["starts"].as_array().unwrap().len() <= 2);
    let o = bin()
        .args(["scan", "scans/mini-cooper-se.toml", "--backend", "cpu", "--set", SMALL, "--starts", "0"])
        .args(["--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("not refined"));
    let o = bin().args(["scan", "scans/mini-cooper-se.toml", "--starts", "500"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    // An adapter filter that matches nothing is an input error naming the filter.
    let o =
        bin().args(["scan", "scans/mini-cooper-se.toml", "--adapter", "no-such-gpu", "--set", SMALL]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no-such-gpu"));
    // A grid larger than one run may evaluate (2^26 cells) is refused before anything runs,
    // pointing to shards.
    let huge = "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points=8192}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=8193}]";
    let o = bin()
        .args(["scan", "scans/mini-cooper-se.toml", "--backend", "cpu", "--set", huge, "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("as shards"), "{}", String::from_utf8_lossy(&o.stderr));
    let o = bin().args(["scan", "scans/mini-cooper-se.toml", "--set", "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points=100000}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=100000}]"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    // Axis errors name the key.
    let o = bin()
        .args([
            "scan",
            "scans/mini-cooper-se.toml",
            "--set",
            "scan.axes=[{path=\"vehicle.gear_ratio\", min=16.0, max=4.0, points=10}]",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("scan.axes[0]"));
    let o = bin()
        .args([
            "scan",
            "scans/mini-cooper-se.toml",
            "--set",
            "scan.axes=[{path=\"vehicle.gear_ratio\", min=0.0, max=0.5, points=10}]",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "a non-positive ratio inside the axis range is refused");
    std::fs::remove_dir_all(&out).ok();
}

/// With the traction limit on, the boundary where the tyres start to limit the launch is
/// drawn (in red) on the metric heatmaps, which carry no other red mark.
#[test]
fn traction_boundary_is_drawn() {
    let mut sets = vec![SMALL];
    sets.extend(common::FRONT_TRACTION);
    let (out, _) = run_scan("scans/mini-cooper-se.toml", &sets, "traction");
    let img = image::open(out.join("heatmap_t100_s.png")).unwrap().to_rgb8();
    let red = img.pixels().filter(|p| p.0 == drivespace::plot::canvas::RED).count();
    assert!(red > 100, "traction boundary drawn ({red} px)");
    let (out2, _) = run_scan("scans/mini-cooper-se.toml", &[SMALL], "no-traction");
    let img = image::open(out2.join("heatmap_t100_s.png")).unwrap().to_rgb8();
    assert_eq!(img.pixels().filter(|p| p.0 == drivespace::plot::canvas::RED).count(), 0);
    std::fs::remove_dir_all(&out).ok();
    std::fs::remove_dir_all(&out2).ok();
}

/// A scan where no cell reaches 100 km/h still completes: no refinement for the objectives
/// that need t100, a clear line saying so, and the grid written.
#[test]
fn scan_with_nothing_reached_completes() {
    let out = tmp("unreached");
    let o = bin()
        .args([
            "scan",
            "scans/mini-cooper-se.toml",
            "--backend",
            "cpu",
            "--set",
            SMALL,
            "--set",
            "simulation.t_end_s=1",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("no cell reaches every event"));
    let s: Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["objectives"]["j3"]["cells_reaching_all_events"], 0);
    assert!(s["objectives"]["j3"].get("best").is_none());
    assert!(out.join("heatmap_j3.png").exists());
    std::fs::remove_dir_all(&out).ok();
}

/// The legend lists "not reached" only where grey cells are drawn; a colour range clips the
/// scale (values beyond take the end colours); 1-D plots shade where a quantity is not
/// reached; a bad `color_range` is an input error.
#[test]
fn legend_colour_range_and_unreached_ranges() {
    // Grey cells in the plot, and the legend entry that names them.
    let grey = |(cv, g): &(drivespace::plot::Canvas, heatmap::Geometry)| {
        let mut n = 0;
        for y in g.y0..g.y0 + g.h {
            for x in g.x0..g.x0 + g.w {
                n += (cv.get(x, y) == NOT_REACHED) as usize;
            }
        }
        let legend = cv.placed().iter().any(|p| p.kind == BoxKind::Legend && p.what == "not reached");
        (n, legend)
    };
    let all: Vec<Option<f64>> = (0..100).map(|c| Some(c as f64)).collect();
    assert_eq!(grey(&heatmap::render(&spec(all.clone(), 10, 10, false))), (0, false), "no grey, no entry");
    let mut some = all.clone();
    some[55] = None;
    let (n, legend) = grey(&heatmap::render(&spec(some, 10, 10, false)));
    assert!(n > 0 && legend, "grey cells and their entry: {n} {legend}");
    // Colour range [0, 50]: cells above 50 take the top colour.
    let mut s = spec(all, 10, 10, false);
    s.color_range = Some((0.0, 50.0));
    let (cv, g) = heatmap::render(&s);
    let (px, py) = g.cell_px(9, 9, 10, 10);
    assert_eq!(cv.get(px, py), viridis(1.0));
    let (px, py) = g.cell_px(5, 2, 10, 10);
    assert_eq!(cv.get(px, py), viridis(25.0 / 50.0));
    // 1-D: a gap is shaded.
    use drivespace::plot::lines::{self, LinePlot, Panel, Series};
    let pts: Vec<(f64, Option<f64>)> =
        (0..40).map(|k| (k as f64, if (15..25).contains(&k) { None } else { Some(k as f64) })).collect();
    let lp = LinePlot {
        title: "t".into(),
        subtitle: String::new(),
        legend: vec![],
        x_label: "x".into(),
        panels: vec![Panel {
            y_label: "y".into(),
            series: vec![Series { points: pts, color: [31, 119, 180] }],
            vlines: vec![],
            markers: vec![],
        }],
    };
    let (cv, geo) = lines::render(&lp);
    let g = geo[0];
    let mid = g.x0 + g.w / 2;
    assert_eq!(cv.get(mid, g.y0 + g.h - 10), NOT_REACHED, "the gap is shaded");
    // A bad colour range.
    let o = bin()
        .args(["validate", "scans/mini-cooper-se.toml", "--set", "objectives.j3.color_range=[5.0, 1.0]"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("objectives.j3.color_range = [5.0, 1.0]"));
}

/// Metric figures speak engineering units: km/h for speeds, kW for powers.
#[test]
fn metric_figures_use_engineering_units() {
    let scan = common::load("scans/mini-cooper-se.toml", &[]);
    let names = &scan.metric_names;
    let (l, k) = names.display_of(names.find("vmax_m_s").unwrap());
    assert_eq!((l.as_str(), k), ("Top speed vmax [km/h]", 3.6));
    let (l, k) = names.display_of(names.find("p_n_w").unwrap());
    assert_eq!((l.as_str(), k), ("Rated power P_N [kW]", 1e-3));
    let (l, k) = names.display_of(names.find("t100_s").unwrap());
    assert_eq!((l.as_str(), k), ("0-100 km/h time t100 [s]", 1.0));
    // A cycle's metric names its cycle, a gear share its gear.
    let two = common::load("scans/two-speed.toml", &[]);
    let names = &two.metric_names;
    let (l, _) = names.display_of(names.find("wltc3b_gear2_share").unwrap());
    assert_eq!(l, "WLTC3B: Share of the cycle distance in gear 2 [-]");
}

/// The batch evaluator (the Python binding's `evaluate`) gives each point what the grid gives
/// its cell, bit for bit, in any order; a point that does not resolve is an error naming its
/// row.
#[test]
fn evaluate_points_equals_the_grid() {
    use drivespace::scan::evaluate::{evaluate, evaluate_points};
    let axes = r#"scan.axes=[{path="vehicle.gear_ratio",min=4,max=14,points=7},{path="motor.max_torque_nm",min=150,max=500,points=5}]"#;
    let scan = common::load("scans/mini-cooper-se-range.toml", &[axes]);
    let grid = evaluate(&scan, &Backend::Cpu, false, false).unwrap();
    let paths: Vec<_> = grid.axes.iter().map(|a| a.path).collect();
    // The cells in reverse order: lanes are independent of their neighbours.
    let order: Vec<usize> = (0..grid.cells()).rev().collect();
    let xs: Vec<Vec<f64>> = order.iter().map(|&c| grid.point(c)).collect();
    let e = evaluate_points(&scan, &Backend::Cpu, &paths, &xs, false).unwrap();
    for (k, &c) in order.iter().enumerate() {
        assert_eq!(e.metrics[k], grid.metrics[c], "cell {c}");
        for o in 0..scan.objectives.len() {
            assert_eq!(e.objectives[o][k].to_bits(), grid.objectives[o][c].to_bits());
        }
    }
    let Err(bad) = evaluate_points(&scan, &Backend::Cpu, &[paths[0]], &[vec![9.0], vec![-1.0]], false) else {
        panic!("a negative ratio resolves")
    };
    assert!(bad.is_input() && bad.to_string().contains("point 1 ([\"vehicle.gear_ratio\"] = [-1.0])"), "{bad}");
}
