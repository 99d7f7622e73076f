//! Streaming evaluation and mergeable reductions: chunked evaluation equals the one-shot
//! evaluation cell for cell; a chunk's metric columns equal the per-cell reads; reductions
//! folded over 1, 3 and 7 shards (in memory, and read back from their parts) equal those of
//! the whole grid; a scan of more cells than a chunk
//! writes exactly what the in-memory scan writes (2-D and N-D); a scan and a merge finish
//! under an address-space limit far below what holding their grid would need.

use std::path::Path;

use drivespace::scan::evaluate::{Grid, evaluate, evaluate_cells};
use drivespace::scan::gridfile::ParquetSource;
use drivespace::scan::pipeline::{RunOptions, run_scan, run_scan_grid};
use drivespace::scan::reduce::Reductions;
use drivespace::scan::shard::Shard;
use drivespace::scan::stream::Results;
use drivespace::sim::select::Backend;

use crate::common::{self, load, repo, tmp};

const MINI: &str = "scans/mini-cooper-se.toml";

/// The Mini over `nx × ny` cells.
fn axes(nx: usize, ny: usize) -> String {
    format!(
        "scan.axes=[{{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points={nx}}}, {{path=\"motor.max_torque_nm\", min=150.0, max=700.0, points={ny}}}]"
    )
}

/// The same published values (the metrics as grid.csv shows them, the top speed's limit,
/// every objective, the traction ratio) in every cell. (A run that stops early leaves its
/// end-of-run state, which no output shows, to the batch it ran in.)
fn assert_same_cells(scan: &drivespace::scan::Scan, a: &Grid, b: &Grid, what: &str) {
    assert_eq!(a.metrics.len(), b.metrics.len(), "{what}: cells");
    for c in 0..a.metrics.len() {
        for (name, id, _) in &scan.metric_names.entries {
            assert_eq!(
                a.metric(c, *id).map(f64::to_bits),
                b.metric(c, *id).map(f64::to_bits),
                "{what}: {name} of cell {c}"
            );
        }
        assert_eq!(a.metrics[c].vmax_limited_by, b.metrics[c].vmax_limited_by, "{what}: cell {c}");
        for o in 0..a.objectives.len() {
            assert_eq!(a.objectives[o][c].to_bits(), b.objectives[o][c].to_bits(), "{what}: objective {o} of cell {c}");
        }
    }
    assert_eq!(a.traction_ratio, b.traction_ratio, "{what}: traction ratio");
}

/// The chunks of `range` of `size` cells each, evaluated one after another and joined.
fn chunked(scan: &drivespace::scan::Scan, backend: &Backend, cells: usize, size: usize) -> Grid {
    let mut out: Option<Grid> = None;
    for start in (0..cells).step_by(size) {
        let g = evaluate_cells(scan, backend, false, false, start..(start + size).min(cells)).unwrap();
        match out.as_mut() {
            None => out = Some(g),
            Some(o) => {
                o.metrics.extend(g.metrics);
                for (a, b) in o.objectives.iter_mut().zip(g.objectives) {
                    a.extend(b);
                }
                if let (Some(a), Some(b)) = (o.traction_ratio.as_mut(), g.traction_ratio) {
                    a.extend(b);
                }
            }
        }
    }
    out.unwrap()
}

/// Chunk sizes that divide the grid (37, 29 of 1073) and that do not (100, 1000), on the CPU
/// and, where there is one, the GPU: every cell's metrics and objectives are bit for bit the
/// one-shot evaluation's (configurations run independently in the lockstep and the kernel).
#[test]
fn chunked_evaluation_equals_the_one_shot_evaluation() {
    // With the traction limit too, whose ratio is per cell.
    let sets = axes(37, 29);
    let scan = load(MINI, &[&sets]);
    let mut traction: Vec<&str> = vec![&sets];
    traction.extend(common::FRONT_TRACTION);
    let with_traction = load(MINI, &traction);
    let mut backends = vec![Backend::Cpu];
    if let Some(g) = common::gpu() {
        backends.push(Backend::Gpu(g));
    }
    for backend in &backends {
        for s in [&scan, &with_traction] {
            let whole = evaluate(s, backend, false, false).unwrap();
            assert_eq!(whole.cells(), 1073);
            for size in [37, 29, 100, 1000] {
                assert_same_cells(
                    s,
                    &chunked(s, backend, 1073, size),
                    &whole,
                    &format!("{} chunks of {size}", backend.name()),
                );
            }
        }
    }
    assert!(with_traction.nominal.resolve().unwrap().traction.is_some());
}

/// A chunk's metric columns, made once for its folds and files, hold what `Grid::metric`
/// reads cell by cell (hidden where the cells stopped early), and the objectives' validity
/// is `Grid::objective_valid`; columns not asked for fall back to the per-cell reads.
#[test]
fn metric_columns_equal_the_per_cell_reads() {
    use drivespace::scan::evaluate::MetricColumns;
    let sets = [axes(13, 11)];
    let scan = load("scans/mini-cooper-se-paper.toml", &[&sets[0]]);
    for full in [false, true] {
        let grid = evaluate(&scan, &Backend::Cpu, full, false).unwrap();
        let cols = MetricColumns::of(&scan, &grid.metrics, Some(grid.full_run));
        let mut hidden = 0;
        for (name, id, _) in &scan.metric_names.entries {
            let col = cols.get(&scan.metric_names, *id).unwrap();
            assert_eq!(col.len(), grid.cells());
            for (c, v) in col.iter().enumerate() {
                assert_eq!(
                    v.map(f64::to_bits),
                    grid.metric(c, *id).map(f64::to_bits),
                    "{name} of cell {c}, full {full}"
                );
            }
            hidden += usize::from(col.iter().all(|v| v.is_none()) && id.needs_full_run());
        }
        assert_eq!(hidden > 0, !grid.full_run, "quantities that need t_end are hidden exactly when cells stop early");
        let valid = cols.objective_validity(&scan, &grid);
        for (o, v) in valid.iter().enumerate() {
            for (c, ok) in v.iter().enumerate() {
                assert_eq!(*ok, grid.objective_valid(&scan, o, c), "objective {o}, cell {c}");
            }
        }
        assert!(valid.iter().any(|v| v.iter().any(|ok| !ok)) && valid.iter().all(|v| v.iter().any(|ok| *ok)));
        // Only some made: the others read cell by cell; a taken column is the same values.
        let (t100, vmax) = (scan.metric_names.entries[0].1, drivespace::metrics::MetricId::Vmax);
        let mut some = MetricColumns::of_wanted(&scan, &grid.metrics, Some(grid.full_run), Some(&[t100]));
        assert!(some.get(&scan.metric_names, vmax).is_none());
        assert_eq!(some.values_of(&scan, &grid, vmax).as_ref(), cols.get(&scan.metric_names, vmax).unwrap());
        assert_eq!(some.take_made(&scan, t100), cols.get(&scan.metric_names, t100).unwrap());
        assert!(some.get(&scan.metric_names, t100).is_none(), "taken");
        assert_eq!(some.values_of(&scan, &grid, t100).as_ref(), cols.get(&scan.metric_names, t100).unwrap());
    }
}

/// Reductions are associative: folded over the ranges of 1, 3 and 7 shards they equal those
/// of the whole grid, evaluated in memory and read back from the shards' parts.
#[test]
fn merged_reductions_equal_the_unsharded_ones() {
    let d = tmp("stream-reduce");
    // The paper's Mini has Pareto pairs (one of a maximised metric) and constraints.
    let scan_file = "scans/mini-cooper-se-paper.toml";
    let sets = [axes(31, 23)];
    let scan = load(scan_file, &[&sets[0]]);
    let src = drivespace::scan::ScanSource::read(&repo(scan_file), &sets).unwrap();
    let whole = evaluate(&scan, &Backend::Cpu, false, false).unwrap();
    let cells = whole.cells();
    let expected = Reductions::of_grid(&scan, &whole);
    assert!(!expected.fronts.is_empty() && expected.fronts.iter().all(|f| !f.front.is_empty()));
    for n in [1usize, 3, 7] {
        let mut merged = Reductions::empty(&scan);
        for i in 0..n {
            let r = Shard { index: i, count: n }.range(cells);
            let part = evaluate_cells(&scan, &Backend::Cpu, false, false, r.clone()).unwrap();
            merged.merge(Reductions::of_chunk(&scan, &part, r.start, cells), &scan);
        }
        assert_eq!(merged, expected, "{n} shards, in memory");
        // The same from the parts on disk, a row group at a time.
        let out = d.join(format!("parts-{n}"));
        drivespace::io::mark_output_folder(&out).unwrap();
        for i in 0..n {
            drivespace::scan::shard::run_shard(&scan, &src, &Backend::Cpu, Shard { index: i, count: n }, &out, false)
                .unwrap();
        }
        let manifests = drivespace::scan::shard::check_parts(&out).unwrap();
        let files = drivespace::scan::shard::verified_parts(&scan, &out, &manifests).unwrap();
        let source = ParquetSource { scan: &scan, files, full_run: whole.full_run };
        let mut from_parts = Reductions::empty(&scan);
        source
            .each(None, &mut |first, chunk| {
                from_parts.merge(Reductions::of_chunk(&scan, chunk, first, cells), &scan);
                Ok(())
            })
            .unwrap();
        assert_eq!(from_parts, expected, "{n} shards, from their parts");
    }
    // The seeds chosen among the candidates are the whole grid's.
    let res = Results::of_grid(&scan, &whole, drivespace::plot::heatmap::PLOT_PX).unwrap();
    let g = scan.grid.as_ref().unwrap();
    for (o, seeds) in &res.seeds {
        let valid: Vec<bool> = (0..cells).map(|c| whole.objective_valid(&scan, *o, c)).collect();
        let want =
            drivespace::optimize::multistart::select_starts(&whole.objectives[*o], &valid, &whole.shape(), g.starts);
        assert_eq!(seeds, &want, "seeds of objective {o}");
    }
    std::fs::remove_dir_all(&d).ok();
}

/// Every file two output folders share, byte for byte, but the timings of the summary and
/// the reports.
fn assert_same_folders(a: &Path, b: &Path) {
    let mut names: Vec<String> =
        std::fs::read_dir(a).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    let theirs: Vec<String> = {
        let mut v: Vec<String> =
            std::fs::read_dir(b).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    };
    assert_eq!(names, theirs, "the same files");
    for n in &names {
        let (x, y) = (std::fs::read(a.join(n)).unwrap(), std::fs::read(b.join(n)).unwrap());
        match n.as_str() {
            "summary.json" => {
                let mut x: serde_json::Value = serde_json::from_slice(&x).unwrap();
                let mut y: serde_json::Value = serde_json::from_slice(&y).unwrap();
                x.as_object_mut().unwrap().remove("timings_s");
                y.as_object_mut().unwrap().remove("timings_s");
                assert_eq!(x, y, "summary.json");
            }
            "report.md" | "report.html" | ".drivespace-output" => {}
            _ => assert!(x == y, "{n} differs"),
        }
    }
}

/// A grid of more cells than a chunk: the streamed scan (several chunks; the second pass
/// reading `grid.parquet` back for the seeds' neighbours and, in 3-D, the slices) writes
/// every file the in-memory scan writes, byte for byte, in 2-D and in 3-D; with the
/// default chunk (65,536 cells, values kept per cell) and with chunks of 1,000 cells and no
/// values kept (every row group of the file then holds cells of several chunks).
#[test]
fn a_streamed_scan_writes_what_the_in_memory_scan_writes() {
    let d = tmp("stream-equal");
    let three = "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points=46}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=40}, {path=\"vehicle.body_mass_kg\", min=1250.0, max=1650.0, points=37}]";
    let small = drivespace::scan::pipeline::Streaming { chunk_cells: 1000, values_kept_cells: 0 };
    let cases = [
        ("2d", vec![axes(300, 230)], Default::default()),
        ("3d", vec![three.to_string(), "scan.reference_points=[]".into()], Default::default()),
        ("2d-small", vec![axes(70, 61)], small),
        ("3d-small", vec![three.replace("points=46", "points=9"), "scan.reference_points=[]".into()], small),
        // Runs of 12 s: most cells miss the quarter mile (their objectives penalised, their
        // end-of-run quantities not published in grid.parquet, which the second pass reads).
        (
            "3d-missed",
            vec![
                three.replace("points=46", "points=9"),
                "scan.reference_points=[]".into(),
                "simulation.t_end_s=12.0".into(),
            ],
            small,
        ),
    ];
    for (tag, sets, streaming) in cases {
        let sets: Vec<&str> = sets.iter().map(|s| s.as_str()).collect();
        let scan = load(MINI, &sets);
        let cells = scan.grid.as_ref().unwrap().shape().cells();
        assert!(cells > streaming.chunk_cells, "{tag}: {cells} cells");
        let opts = RunOptions { streaming, ..RunOptions::new(&Backend::Cpu) };
        let (streamed, held) = (d.join(format!("{tag}-streamed")), d.join(format!("{tag}-held")));
        run_scan(&scan, &opts, &streamed).unwrap();
        run_scan_grid(&scan, &opts, &held).unwrap();
        assert_same_folders(&streamed, &held);
        let (cols, _) = drivespace::columnar::read(&streamed.join("grid.parquet")).unwrap();
        assert_eq!(cols[0].data.len(), cells, "{tag}");
    }
    std::fs::remove_dir_all(&d).ok();
}

/// A scan of 10⁶ cells and the merge of its three shards, each under an address-space
/// limit of 1.2 GB (`prlimit --as`): holding the grid while it evaluates would take about
/// 2.9 GB (3 kB a cell) and the old merge held 1.2 kB a cell. Both finish, and the merged
/// grid equals the unsharded one.
#[test]
fn a_scan_and_a_merge_run_on_bounded_memory() {
    let Some(exe) = crate::common::prlimit_exe() else { return };
    let d = tmp("stream-bounded");
    let grid = axes(1000, 1000);
    let limit = "--as=1200000000";
    let limited = |args: &[&str]| {
        let o = std::process::Command::new("prlimit")
            .arg(limit)
            .arg(&exe)
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(o.status.success(), "{args:?} under {limit}: {err}");
    };
    let whole = d.join("whole");
    limited(&["scan", MINI, "--backend", "cpu", "--set", &grid, "--out", whole.to_str().unwrap()]);
    let sharded = d.join("sharded");
    for i in 0..3 {
        let shard = format!("{i}/3");
        limited(&[
            "scan",
            MINI,
            "--backend",
            "cpu",
            "--set",
            &grid,
            "--shard",
            &shard,
            "--out",
            sharded.to_str().unwrap(),
        ]);
    }
    limited(&["merge", sharded.to_str().unwrap()]);
    for f in ["grid.parquet", "grid.csv", "heatmap_j1.png", "pareto_t100_s_p_n_w.csv"] {
        assert!(std::fs::read(whole.join(f)).unwrap() == std::fs::read(sharded.join(f)).unwrap(), "{f} differs");
    }
    std::fs::remove_dir_all(&d).ok();
}

/// A 1-D scan of more points than its line plots draw keeps every k-th cell and the last for
/// them (memory bounded in 1-D too), and still finds the best cell over every point.
#[test]
fn a_long_one_axis_scan_draws_a_sample_of_its_line() {
    use drivespace::scan::stream::LINE_POINTS;
    let n = LINE_POINTS + 4_000;
    let set = format!("scan.axes=[{{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points={n}}}]");
    let scan = load(MINI, &[&set, "scan.reference_points=[]"]);
    let whole = evaluate(&scan, &Backend::Cpu, false, false).unwrap();
    let res = Results::of_grid(&scan, &whole, drivespace::plot::heatmap::PLOT_PX).unwrap();
    let Some(drivespace::scan::stream::Plane::Line(plane)) = res.plane.as_ref() else {
        panic!("a 1-D scan plots a line")
    };
    assert!(res.plane_reduced);
    assert!(plane.cells() <= LINE_POINTS + 1 && plane.cells() > LINE_POINTS / 2, "{}", plane.cells());
    assert_eq!(plane.values[0].last(), whole.values[0].last(), "the last point is drawn");
    for o in 0..scan.objectives.len() {
        assert_eq!(res.best_cell(o), whole.best_cell(o), "objective {o}");
    }
    let out = tmp("stream-1d");
    run_scan(&scan, &RunOptions::new(&Backend::Cpu), &out).unwrap();
    assert!(out.join("line_j1.png").is_file());
    std::fs::remove_dir_all(&out).ok();
}
