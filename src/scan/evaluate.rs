//! Stage 3, evaluate: every cell of the grid on a backend ([`evaluate`]), and a single
//! point on the f64 reference ([`metrics_at`], what the optimiser calls).
//!
//! Per-cell derived quantities (couplings, masses, `P_N`, the steady top speed) are computed
//! once on the CPU by the same [`Design::resolve`](crate::model::Design::resolve) the
//! optimiser uses; only the time integration runs on the backend.

use std::io::IsTerminal;
use std::time::Instant;

use rayon::prelude::*;

use super::{Axis, Scan};
use crate::error::{Error, Result};
use crate::grid::GridShape;
use crate::metrics::{MetricId, Metrics};
use crate::model::energy::{CycleCoeffs, CycleMetrics};
use crate::model::params::ParamPath;
use crate::model::{Coeffs, Config, steady_top_speed};
use crate::sim::cycle::{range_to_reserve, simulate_cycle};
use crate::sim::select::Backend;
use crate::sim::{StopRule, params::GpuState, simulate};

/// Bytes of host memory a cell needs while a scan runs (configuration, coefficients,
/// outcome, metrics, objective values, and its share of a GPU chunk's staging).
pub fn bytes_per_cell(n_objectives: usize) -> usize {
    std::mem::size_of::<Config>()
        + std::mem::size_of::<Coeffs>()
        + std::mem::size_of::<crate::sim::Outcome>()
        + std::mem::size_of::<Metrics>()
        + std::mem::size_of::<CycleCoeffs>()
        + std::mem::size_of::<crate::sim::params::GpuCycleParams>()
        + 8 * n_objectives
        + 2 * std::mem::size_of::<GpuState>()
}

/// Memory this process can still take (`None` where nothing is known): the least of what
/// the machine has available (`MemAvailable`), what its cgroup allows beyond what the group
/// uses (`memory.max` of cgroup v2, `memory.limit_in_bytes` of v1: a Slurm `--mem` or a
/// Kubernetes memory limit), and its address-space limit (`RLIMIT_AS`, as `ulimit -v` or
/// `prlimit --as` set it) beyond the address space it already has.
pub fn available_memory_bytes() -> Option<u64> {
    [meminfo_available(), cgroup_available(), address_space_available()].into_iter().flatten().min()
}

fn meminfo_available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// A number in a cgroup file (`max` and the v1 "no limit" values give `None`).
fn cgroup_number(p: &std::path::Path) -> Option<u64> {
    let t = std::fs::read_to_string(p).ok()?;
    let v: u64 = t.trim().parse().ok()?;
    // cgroup v1 writes "no limit" as a page-rounded i64::MAX.
    (v < (1u64 << 62)).then_some(v)
}

fn cgroup_available() -> Option<u64> {
    let groups = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let root = std::path::Path::new("/sys/fs/cgroup");
    let mut best: Option<u64> = None;
    for line in groups.lines() {
        let mut f = line.splitn(3, ':');
        let (_, controllers, path) = (f.next()?, f.next()?, f.next()?);
        let rel = path.trim_start_matches('/');
        let (limit, usage) = if controllers.is_empty() {
            let d = root.join(rel);
            (cgroup_number(&d.join("memory.max")), cgroup_number(&d.join("memory.current")))
        } else if controllers.split(',').any(|c| c == "memory") {
            let d = root.join("memory").join(rel);
            (cgroup_number(&d.join("memory.limit_in_bytes")), cgroup_number(&d.join("memory.usage_in_bytes")))
        } else {
            continue;
        };
        if let Some(l) = limit {
            let free = l.saturating_sub(usage.unwrap_or(0));
            best = Some(best.map_or(free, |b| b.min(free)));
        }
    }
    best
}

/// Whether the process runs under an address-space limit (`RLIMIT_AS`).
pub fn address_space_limited() -> bool {
    #[cfg(target_os = "linux")]
    {
        let mut r = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
        // SAFETY: getrlimit writes the limit into `r`, a valid rlimit.
        unsafe { libc::getrlimit(libc::RLIMIT_AS, &mut r) == 0 && r.rlim_cur != libc::RLIM_INFINITY }
    }
    #[cfg(not(target_os = "linux"))]
    false
}

/// The least address space a run needs beyond what the process holds at its start: the
/// worker threads' stacks, the thread pool, the first buffers and the output writers.
pub const STARTUP_MEMORY_BYTES: u64 = 96 << 20;

/// The address space left under the process's limit (`RLIMIT_AS`) beyond what it maps
/// now, found without allocating (the first thing the binary does, where a limit may leave
/// no room for even a small allocation): `None` where there is no limit.
pub fn address_space_headroom() -> Option<u64> {
    #[cfg(target_os = "linux")]
    {
        let mut r = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
        // SAFETY: getrlimit writes the limit into `r`, a valid rlimit.
        if unsafe { libc::getrlimit(libc::RLIMIT_AS, &mut r) } != 0 || r.rlim_cur == libc::RLIM_INFINITY {
            return None;
        }
        // /proc/self/statm: the first field is the mapped size in pages.
        let mut buf = [0u8; 128];
        // SAFETY: a NUL-terminated path; the descriptor is closed below; `read` writes at
        // most `buf.len()` bytes into the stack buffer.
        let n = unsafe {
            let fd = libc::open(c"/proc/self/statm".as_ptr(), libc::O_RDONLY);
            if fd < 0 {
                return None;
            }
            let n = libc::read(fd, buf.as_mut_ptr().cast(), buf.len());
            libc::close(fd);
            n
        };
        let digits = buf[..n.max(0) as usize].iter().take_while(|b| b.is_ascii_digit());
        let pages = digits.fold(0u64, |a, b| a * 10 + u64::from(b - b'0'));
        // SAFETY: sysconf only reads a system value.
        let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) }.max(4096) as u64;
        Some(r.rlim_cur.saturating_sub(pages * page))
    }
    #[cfg(not(target_os = "linux"))]
    None
}

fn address_space_available() -> Option<u64> {
    #[cfg(target_os = "linux")]
    {
        let mut r = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
        // SAFETY: getrlimit writes the limit into `r`, a valid rlimit.
        if unsafe { libc::getrlimit(libc::RLIMIT_AS, &mut r) } != 0 || r.rlim_cur == libc::RLIM_INFINITY {
            return None;
        }
        let status = std::fs::read_to_string("/proc/self/status").ok()?;
        let kb: u64 = status.lines().find(|l| l.starts_with("VmSize:"))?.split_whitespace().nth(1)?.parse().ok()?;
        Some(r.rlim_cur.saturating_sub(kb * 1024))
    }
    #[cfg(not(target_os = "linux"))]
    None
}

/// Refuse a grid of more cells than one run evaluates
/// ([`crate::scan::validate::grid::MAX_CELLS`]: memory is bounded, but at about 1 µs a cell
/// on two cores such a run takes hours, and shards spread it over nodes).
pub fn check_one_run(scan: &Scan, cells: usize) -> Result<()> {
    if cells > crate::scan::validate::grid::MAX_CELLS {
        return Err(Error::TooLarge(format!(
            "{}: scan.axes: {cells} cells in one run, more than the {} one run evaluates; run it as shards (scan --shard I/N on each node, then merge)",
            scan.path.display(),
            crate::scan::validate::grid::MAX_CELLS
        )));
    }
    Ok(())
}

/// Refuse `cells` cells held at once that would not fit in memory (80 % of what is
/// available), or more than one run evaluates.
pub fn check_memory(scan: &Scan, cells: usize) -> Result<()> {
    check_one_run(scan, cells)?;
    let need = cells as u64 * bytes_per_cell(scan.objectives.len()) as u64;
    check_memory_bytes(scan, &format!("{cells} cells"), need)
}

/// Refuse a run that needs `need` bytes at its peak (`what` says for what) where they would
/// not fit in memory (80 % of what is available).
pub fn check_memory_bytes(scan: &Scan, what: &str, need: u64) -> Result<()> {
    if let Some(avail) = available_memory_bytes()
        && need > avail / 10 * 8
    {
        let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
        return Err(Error::TooLarge(format!(
            "{}: scan.axes: {what} need about {:.2} GiB of memory, more than the {:.2} GiB this process may still use (free memory, its cgroup's limit and its address-space limit); use fewer points, or run it as shards (scan --shard I/N, then merge)",
            scan.path.display(),
            gib(need),
            gib(avail)
        )));
    }
    Ok(())
}

/// The evaluated grid.
pub struct Grid {
    pub axes: Vec<Axis>,
    /// Axis values, per axis.
    pub values: Vec<Vec<f64>>,
    /// Metrics per cell (cell numbering: [`GridShape`], axis 0 fastest).
    pub metrics: Vec<Metrics>,
    /// `objectives[o][c]`: objective `o` at cell `c` (penalised, finite).
    pub objectives: Vec<Vec<f64>>,
    /// Whether every cell ran to `t_end` (so `v_end`, `s_end`, `v_peak` are meaningful).
    pub full_run: bool,
    /// With the traction limit on: launch force of the motor over the tyre limit, per cell
    /// (> 1 where the tyres, not the motor, limit the launch).
    pub traction_ratio: Option<Vec<f64>>,
    /// Wall time of each part of the evaluation [s].
    pub timings: EvalTimings,
}

/// Wall times of the evaluation stage [s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalTimings {
    pub setup: f64,
    pub simulate: f64,
    /// Drive cycles (0 without any).
    pub cycles: f64,
    pub metrics_objectives: f64,
}

/// Axis values of cell `c` of a grid over `values` (one list per axis).
pub fn cell_point(shape: &GridShape, values: &[Vec<f64>], c: usize) -> Vec<f64> {
    shape.indices(c).iter().zip(values).map(|(&i, v)| v[i]).collect()
}

impl Grid {
    pub fn shape(&self) -> Vec<usize> {
        self.axes.iter().map(|a| a.points).collect()
    }

    pub fn grid_shape(&self) -> GridShape {
        GridShape::new(&self.shape())
    }

    pub fn cells(&self) -> usize {
        self.metrics.len()
    }

    /// Axis values of cell `c`.
    pub fn point(&self, c: usize) -> Vec<f64> {
        cell_point(&self.grid_shape(), &self.values, c)
    }

    /// A metric value where it is meaningful (`None`: not reached, or not simulated).
    pub fn metric(&self, c: usize, id: MetricId) -> Option<f64> {
        if !self.full_run && id.needs_full_run() {
            return None;
        }
        self.metrics[c].value(id)
    }

    /// The best cell of objective `o`.
    pub fn best_cell(&self, o: usize) -> usize {
        let v = &self.objectives[o];
        (0..v.len()).min_by(|&a, &b| v[a].total_cmp(&v[b])).unwrap_or(0)
    }

    /// Whether every event metric objective `o` uses was reached in cell `c`.
    pub fn objective_valid(&self, scan: &Scan, o: usize, c: usize) -> bool {
        scan.objectives[o].objective.terms.iter().all(|t| self.metric(c, t.metric).is_some())
    }
}

/// Each metric of the scan's names ([`crate::metrics::MetricNames::entries`], in order) over
/// the cells of a grid, as published: `None` where the cell did not reach it, and in every
/// cell for a quantity that needs the run to `t_end` when the cells stopped early. A
/// chunk's are made once, in one pass over its cells' metrics, read by the folds
/// ([`Reductions::of_columns`](super::reduce::Reductions::of_columns)) and moved into its
/// grid files' columns ([`super::gridfile::grid_columns_of`]).
pub struct MetricColumns {
    /// Per entry, its value in each cell (empty where not made: [`MetricColumns::of_wanted`]).
    pub values: Vec<Vec<Option<f64>>>,
    made: Vec<bool>,
}

impl MetricColumns {
    /// The columns of `metrics`, published as they are where `full_run` is `None` (every
    /// entry shown), else as a grid whose cells went on to `t_end` or not.
    pub fn of(scan: &Scan, metrics: &[Metrics], full_run: Option<bool>) -> Self {
        Self::of_wanted(scan, metrics, full_run, None)
    }

    /// [`MetricColumns::of`] of the metrics `wanted` only (every one where `None`).
    pub fn of_wanted(scan: &Scan, metrics: &[Metrics], full_run: Option<bool>, wanted: Option<&[MetricId]>) -> Self {
        let ids = scan.metric_names.shown(full_run.unwrap_or(true));
        let made: Vec<bool> =
            scan.metric_names.entries.iter().map(|e| wanted.is_none_or(|w| w.contains(&e.1))).collect();
        let n = metrics.len();
        let mut values: Vec<Vec<Option<f64>>> =
            made.iter().map(|&m| if m { vec![None; n] } else { Vec::new() }).collect();
        // Every column of a block of cells at once, written in place: a pass over all the
        // cells per column reads a cache line of each cell's metrics (hundreds of bytes)
        // per column.
        let block = crate::metrics::CELL_BLOCK;
        // Per block of cells, each made column's piece of it.
        type Pieces<'a> = Vec<(MetricId, &'a mut [Option<f64>])>;
        let mut parts: Vec<Pieces<'_>> = (0..n.div_ceil(block)).map(|_| Vec::new()).collect();
        for (col, id) in values.iter_mut().zip(&ids) {
            if let Some(id) = *id {
                for (part, piece) in parts.iter_mut().zip(col.chunks_mut(block)) {
                    part.push((id, piece));
                }
            }
        }
        parts.into_par_iter().zip(metrics.par_chunks(block)).for_each(|(mut part, ms)| {
            for (id, piece) in part.iter_mut() {
                for (v, m) in piece.iter_mut().zip(ms) {
                    *v = m.value(*id);
                }
            }
        });
        MetricColumns { values, made }
    }

    /// The column of metric `id` (`None`: not one of the names, or not made;
    /// [`Grid::metric`] has it).
    pub fn get(&self, names: &crate::metrics::MetricNames, id: MetricId) -> Option<&[Option<f64>]> {
        let j = names.entries.iter().position(|e| e.1 == id)?;
        self.made[j].then_some(&self.values[j][..])
    }

    /// The values of metric `id` in each cell of `grid` (whose metrics these columns are).
    pub fn values_of<'a>(&'a self, scan: &Scan, grid: &Grid, id: MetricId) -> std::borrow::Cow<'a, [Option<f64>]> {
        match self.get(&scan.metric_names, id) {
            Some(col) => std::borrow::Cow::Borrowed(col),
            None => std::borrow::Cow::Owned((0..grid.cells()).map(|k| grid.metric(k, id)).collect()),
        }
    }

    /// Per objective, whether each cell reaches every event its terms use
    /// ([`Grid::objective_valid`] of every cell, from the columns: made as published,
    /// `Some(grid.full_run)`, so that a hidden quantity counts as not reached).
    pub fn objective_validity(&self, scan: &Scan, grid: &Grid) -> Vec<Vec<bool>> {
        self.validity(scan, grid.cells(), |id| self.values_of(scan, grid, id))
    }

    /// Columns gathered elsewhere: `values[j]` of entry `j` of the scan's metric names where
    /// `made[j]` (every one of `cells` cells).
    pub fn from_parts(values: Vec<Vec<Option<f64>>>, made: Vec<bool>) -> Self {
        MetricColumns { values, made }
    }

    /// The column of metric `id`, which was made: columns without their cells' metrics
    /// (a gathered plane) have no fallback, and a figure that reads a metric it did not ask
    /// for is a bug.
    pub fn made(&self, scan: &Scan, id: MetricId) -> &[Option<f64>] {
        self.get(&scan.metric_names, id).unwrap_or_else(|| panic!("the column of {id:?} was not made"))
    }

    /// [`MetricColumns::made`], taken out (the column is no longer made).
    pub fn take_made(&mut self, scan: &Scan, id: MetricId) -> Vec<Option<f64>> {
        self.made(scan, id);
        let j = scan.metric_names.entries.iter().position(|e| e.1 == id).expect("made above");
        self.made[j] = false;
        std::mem::take(&mut self.values[j])
    }

    /// [`MetricColumns::objective_validity`] of `cells` cells whose terms' columns were all
    /// made.
    pub fn made_validity(&self, scan: &Scan, cells: usize) -> Vec<Vec<bool>> {
        self.validity(scan, cells, |id| std::borrow::Cow::Borrowed(self.made(scan, id)))
    }

    fn validity<'a>(
        &'a self,
        scan: &Scan,
        n: usize,
        column: impl Fn(MetricId) -> std::borrow::Cow<'a, [Option<f64>]> + Sync,
    ) -> Vec<Vec<bool>> {
        scan.objectives
            .par_iter()
            .map(|o| {
                let mut valid = vec![true; n];
                for t in &o.objective.terms {
                    let col = column(t.metric);
                    valid.iter_mut().zip(col.iter()).for_each(|(ok, v)| *ok &= v.is_some());
                }
                valid
            })
            .collect()
    }
}

/// Whether the scan's cells run to `t_end` without `--full` (an objective needs a quantity
/// that only a full run gives).
pub fn runs_full(scan: &Scan) -> bool {
    scan.objectives.iter().any(|o| o.objective.needs_full_run())
}

/// Evaluate the scan's grid on `backend`. `full` forces every cell to run to `t_end`.
pub fn evaluate(scan: &Scan, backend: &Backend, full: bool, show_progress: bool) -> Result<Grid> {
    let cells = scan.grid_spec()?.shape().cells();
    evaluate_cells(scan, backend, full, show_progress, 0..cells)
}

/// [`evaluate`] for the cells `range` of the grid only (a shard): the returned grid has the
/// full grid's axes, and `metrics`, `objectives` and `traction_ratio` for those cells, in
/// order (index 0 is cell `range.start`).
pub fn evaluate_cells(
    scan: &Scan,
    backend: &Backend,
    full: bool,
    show_progress: bool,
    range: std::ops::Range<usize>,
) -> Result<Grid> {
    check_memory(scan, range.len())?;
    evaluate_chunk(scan, backend, full, show_progress, range)
}

/// [`evaluate_cells`] without its memory check: for a run that checked the memory of all
/// its chunks once, before the first ([`check_memory_bytes`]). Checked again per chunk, the
/// memory the earlier chunks' results hold (kept by the allocator for the next) would read
/// as taken, and a run that fits would be refused half-way.
pub fn evaluate_chunk(
    scan: &Scan,
    backend: &Backend,
    full: bool,
    show_progress: bool,
    range: std::ops::Range<usize>,
) -> Result<Grid> {
    let g = scan.grid_spec()?;
    let t0 = Instant::now();
    let values: Vec<Vec<f64>> = g.axes.iter().map(|a| a.values()).collect();
    let shape = g.shape();
    let paths: Vec<ParamPath> = g.paths();
    let point = |c: usize| cell_point(&shape, &values, c);
    // Collected in place, in order (a parallel collect into a `Result` goes through a list
    // of pieces appended one by one: a copy of every configuration and reallocations), then
    // the first error taken. Each task sets the axes' keys of one copy of the nominal design
    // cell after cell ([`super::set_point`]: [`Scan::design_at`] without a copy per cell).
    let configs: Vec<Result<Config>> = range
        .into_par_iter()
        .map_init(
            || (scan.nominal.clone(), vec![0.0; paths.len()]),
            |(d, x), c| {
                let mut rest = c;
                for ((xj, v), &n) in x.iter_mut().zip(&values).zip(&shape.dims) {
                    *xj = v[rest % n];
                    rest /= n;
                }
                super::set_point(d, &paths, x);
                d.resolve().map_err(|e| e.with_context(&scan.path, &format!("grid cell {c} at {:?}: ", point(c))))
            },
        )
        .collect();
    let configs: Vec<Config> = configs.into_iter().collect::<Result<_>>()?;
    let e = evaluate_configs(scan, backend, full, show_progress, &configs, t0)?;
    Ok(Grid {
        traction_ratio: e.traction_ratio,
        axes: g.axes.clone(),
        values,
        metrics: e.metrics,
        objectives: e.objectives,
        full_run: e.full_run,
        timings: e.timings,
    })
}

/// What [`evaluate_configs`] gives: per configuration, its metrics, each objective and,
/// with the traction limit on, the launch force over the tyre limit.
pub struct Evaluated {
    pub metrics: Vec<Metrics>,
    /// `objectives[o][k]`: objective `o` of configuration `k`.
    pub objectives: Vec<Vec<f64>>,
    pub full_run: bool,
    pub traction_ratio: Option<Vec<f64>>,
    pub timings: EvalTimings,
}

/// Design points (one row of `xs` per point, a value per path of `paths`) in one lockstep
/// run on `backend`: the batch evaluator behind the Python binding. A point that does not
/// resolve is an error naming its row.
pub fn evaluate_points(
    scan: &Scan,
    backend: &Backend,
    paths: &[ParamPath],
    xs: &[Vec<f64>],
    full: bool,
) -> Result<Evaluated> {
    evaluate_points_from(scan, backend, paths, xs, full, 0)
}

/// [`evaluate_points`] for rows `first..first + xs.len()` of a larger batch (errors name the
/// row in the whole batch): the Python binding evaluates a batch in pieces, so that a
/// Ctrl-C between two is delivered at once.
pub fn evaluate_points_from(
    scan: &Scan,
    backend: &Backend,
    paths: &[ParamPath],
    xs: &[Vec<f64>],
    full: bool,
    first: usize,
) -> Result<Evaluated> {
    let t0 = Instant::now();
    check_memory(scan, xs.len())?;
    let names: Vec<&str> = paths.iter().map(|p| p.name()).collect();
    // In place, then the first error (as in `evaluate_cells`).
    let configs: Vec<Result<Config>> = xs
        .par_iter()
        .enumerate()
        .map(|(k, x)| {
            let k = first + k;
            scan.design_at(paths, x)
                .resolve()
                .map_err(|e| e.with_context(&scan.path, &format!("point {k} ({names:?} = {x:?}): ")))
        })
        .collect();
    let configs: Vec<Config> = configs.into_iter().collect::<Result<_>>()?;
    evaluate_configs(scan, backend, full, false, &configs, t0)
}

/// Simulate resolved configurations on `backend` (the full-throttle run, then each drive
/// cycle) and compute their metrics and objectives; `t0` is when the set-up began.
pub fn evaluate_configs(
    scan: &Scan,
    backend: &Backend,
    full: bool,
    show_progress: bool,
    configs: &[Config],
    t0: Instant,
) -> Result<Evaluated> {
    let cells = configs.len();
    let coeffs: Vec<Coeffs> = configs.par_iter().map(Coeffs::new).collect();
    let tops: Vec<_> = configs.par_iter().map(steady_top_speed).collect();
    let t_setup = t0.elapsed().as_secs_f64();

    let full_run = full || runs_full(scan);
    let stop = if full_run { StopRule::RunToEnd } else { StopRule::AllEvents };
    let total = cells as u64 * scan.settings.n_steps() as u64;
    let bar = if show_progress && std::io::stderr().is_terminal() {
        let b = indicatif::ProgressBar::new(total);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} simulating [{bar:40}] {percent}% {per_sec} config-steps, eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let t1 = Instant::now();
    let progress = |n: u64| bar.inc(n);
    let outcomes = backend.run(configs, &coeffs, &scan.settings, stop, &progress)?;
    bar.finish_and_clear();
    let t_sim = t1.elapsed().as_secs_f64();

    // Drive cycles: every configuration over each trace, on the same backend.
    let t_c = Instant::now();
    let mut cycle_metrics: Vec<Vec<CycleMetrics>> = vec![Vec::with_capacity(scan.cycles.len()); cells];
    if !scan.cycles.is_empty() {
        let cc: Vec<CycleCoeffs> = configs.par_iter().map(CycleCoeffs::new).collect();
        for spec in &scan.cycles {
            let sums = backend.run_cycle(configs, &cc, &spec.intervals, spec.trace.has_grade(), &|_| {})?;
            let ranges = backend.run_range(configs, &cc, &spec.intervals, spec.trace.has_grade())?;
            for (c, (s, r)) in sums.iter().zip(ranges).enumerate() {
                cycle_metrics[c].push(CycleMetrics::new(s, spec.distance_m, &configs[c].energy, r));
            }
        }
    }
    let t_cycles = t_c.elapsed().as_secs_f64();

    let t2 = Instant::now();
    let metrics: Vec<Metrics> = (0..cells)
        .into_par_iter()
        .map(|c| {
            Metrics::with_top_speed(&configs[c], &outcomes[c], tops[c].0, tops[c].1).with_cycles(&cycle_metrics[c])
        })
        .collect();
    let objectives: Vec<Vec<f64>> = scan
        .objectives
        .iter()
        .map(|o| metrics.par_iter().map(|m| o.objective.value(m, &scan.settings)).collect())
        .collect();
    let t_obj = t2.elapsed().as_secs_f64();
    let traction_ratio = configs
        .first()
        .and_then(|c| c.traction)
        .map(|_| configs.par_iter().zip(&coeffs).map(|(cfg, k)| traction_ratio(cfg, k)).collect());
    Ok(Evaluated {
        traction_ratio,
        metrics,
        objectives,
        full_run,
        timings: EvalTimings { setup: t_setup, simulate: t_sim, cycles: t_cycles, metrics_objectives: t_obj },
    })
}

/// Launch force of the motor over the tyre limit (> 1 where the tyres limit the launch).
fn traction_ratio(cfg: &Config, k: &Coeffs) -> f64 {
    cfg.curve.torque_nm(0.0) * k.speed_factor / (k.traction_a_n - k.traction_b * k.resist0_n)
}

/// [`Grid::traction_ratio`] of the grid's cells `cells`, from their configurations (`None`
/// without the traction limit).
pub fn traction_ratios(scan: &Scan, cells: std::ops::Range<usize>) -> Result<Option<Vec<f64>>> {
    let g = scan.grid_spec()?;
    let (shape, paths) = (g.shape(), g.paths());
    let values: Vec<Vec<f64>> = g.axes.iter().map(|a| a.values()).collect();
    let resolve = |c: usize| {
        let x = cell_point(&shape, &values, c);
        scan.design_at(&paths, &x)
            .resolve()
            .map_err(|e| Error::Invalid { path: scan.path.clone(), message: format!("grid cell {c} at {x:?}: {e}") })
    };
    if cells.is_empty() || resolve(cells.start)?.traction.is_none() {
        return Ok(None);
    }
    cells
        .into_par_iter()
        .map(|c| resolve(c).map(|cfg| traction_ratio(&cfg, &Coeffs::new(&cfg))))
        .collect::<Result<Vec<f64>>>()
        .map(Some)
}

/// Metrics of the design with `paths = x` on the f64 reference; `None` if the design does
/// not resolve.
pub fn metrics_at(scan: &Scan, paths: &[ParamPath], x: &[f64], stop: StopRule) -> Option<Metrics> {
    let cfg = scan.design_at(paths, x).resolve().ok()?;
    let out = simulate(&cfg, &scan.settings, stop);
    Some(Metrics::new(&cfg, &out).with_cycles(&cycles_at(scan, &cfg)))
}

/// The drive-cycle metrics of one configuration on the f64 reference.
pub fn cycles_at(scan: &Scan, cfg: &Config) -> Vec<CycleMetrics> {
    if scan.cycles.is_empty() {
        return vec![];
    }
    let cc = CycleCoeffs::new(cfg);
    scan.cycles
        .iter()
        .map(|spec| {
            let s = simulate_cycle(cfg, &cc, &spec.intervals, spec.trace.has_grade());
            let r = range_to_reserve(cfg, &cc, &spec.intervals, spec.trace.has_grade());
            CycleMetrics::new(&s, spec.distance_m, &cfg.energy, r)
        })
        .collect()
}
