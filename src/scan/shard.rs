//! Columnar grids and sharded scans.
//!
//! * `grid.parquet`: the grid as typed columns (`cell`, the axes, every metric, the
//!   limit of the top speed, every objective), nulls where a quantity was not reached.
//! * A shard `i/n` evaluates cells `⌊iN/n⌋ … ⌊(i+1)N/n⌋ − 1` (axis 0 fastest) and writes
//!   `DIR/parts/part-<i>-of-<n>.parquet` (the same columns for its cells, plus what an exact
//!   merge needs) and then its manifest `part-<i>-of-<n>.json`: the scan file's text and
//!   hash, the `--set`s, the grid shape, the range, and the part's SHA-256. A part whose
//!   manifest exists and matches (same scan, same range, file hash verified) is kept, so a
//!   preempted array job can be resubmitted as it is.
//! * `merge DIR` checks that the parts are all there, belong to one scan and tile its grid,
//!   rebuilds the grid from them, and writes everything an unsharded scan writes.

use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::evaluate::{EvalTimings, Grid};
use super::gridfile::grid_columns;
use super::{Scan, ScanSource};
use crate::columnar::{Column, Data};
use crate::error::{Error, Result};
use crate::io::write_atomic;

/// Shard `index` of `count` (0-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

fn arg(a: &str, m: impl Into<String>) -> Error {
    Error::Argument { arg: a.to_string(), message: m.into() }
}

impl Shard {
    /// `i/n`, `0 <= i < n`.
    pub fn parse(s: &str) -> Result<Shard> {
        let a = format!("--shard {s}");
        let (i, n) = s.split_once('/').ok_or_else(|| arg(&a, "expected i/n, e.g. 0/4"))?;
        let (i, n): (usize, usize) = (
            i.trim().parse().map_err(|_| arg(&a, format!("{i:?} is not a shard index")))?,
            n.trim().parse().map_err(|_| arg(&a, format!("{n:?} is not a shard count")))?,
        );
        Shard::new(i, n).map_err(|m| arg(&a, m))
    }

    fn new(index: usize, count: usize) -> std::result::Result<Shard, String> {
        if count == 0 || count > 1_000_000 {
            return Err(format!("the shard count must be 1 to 1000000, got {count}"));
        }
        if index >= count {
            return Err(format!("the shard index must be below the count ({index} of {count})"));
        }
        Ok(Shard { index, count })
    }

    /// The shard the environment asks for: a Slurm job array (`SLURM_ARRAY_TASK_ID`, less
    /// `SLURM_ARRAY_TASK_MIN` where the array does not start at 0, of
    /// `SLURM_ARRAY_TASK_COUNT`), or a Kubernetes Indexed Job (`JOB_COMPLETION_INDEX` of
    /// `DRIVESPACE_SHARDS`). With `DRIVESPACE_SHARDS` set, a Slurm task is shard
    /// `SLURM_ARRAY_TASK_ID` of that many, whatever the array: so one failed task can be
    /// resubmitted alone (`sbatch --array=3`). `None` when none of these is set; a partial
    /// set (a task id without its count, a count without an index) is an error, never the
    /// whole grid.
    pub fn from_env(get: impl Fn(&str) -> Option<String>) -> Result<Option<Shard>> {
        let num = |k: &str| -> Result<Option<usize>> {
            match get(k) {
                None => Ok(None),
                Some(v) if v.trim().is_empty() => Ok(None),
                Some(v) => v
                    .trim()
                    .parse()
                    .map(Some)
                    .map_err(|_| arg(&format!("environment {k}={v}"), "not a non-negative integer")),
            }
        };
        let (id, count, min) =
            (num("SLURM_ARRAY_TASK_ID")?, num("SLURM_ARRAY_TASK_COUNT")?, num("SLURM_ARRAY_TASK_MIN")?);
        let (index, shards) = (num("JOB_COMPLETION_INDEX")?, num("DRIVESPACE_SHARDS")?);
        if let Some(id) = id {
            let what = format!("environment SLURM_ARRAY_TASK_ID={id}");
            if let Some(n) = shards {
                return Shard::new(id, n).map(Some).map_err(|m| arg(&format!("{what}, DRIVESPACE_SHARDS={n}"), m));
            }
            let Some(count) = count else {
                return Err(arg(
                    &what,
                    "SLURM_ARRAY_TASK_COUNT is not set (set DRIVESPACE_SHARDS to the number of shards)",
                ));
            };
            let min = min.unwrap_or(0);
            let what = format!("{what}, SLURM_ARRAY_TASK_COUNT={count}");
            if count == 1 && id != 0 {
                return Err(arg(
                    &what,
                    format!(
                        "a one-task array of task {id} looks like a resubmitted task: set DRIVESPACE_SHARDS to the scan's number of shards"
                    ),
                ));
            }
            let index = id.checked_sub(min).ok_or_else(|| arg(&what, "task id below SLURM_ARRAY_TASK_MIN"))?;
            return Shard::new(index, count).map(Some).map_err(|m| {
                arg(&what, format!("{m} (drivespace needs a contiguous array, e.g. --array=0-{})", count - 1))
            });
        }
        if count.is_some() {
            return Err(arg("environment SLURM_ARRAY_TASK_COUNT", "is set without SLURM_ARRAY_TASK_ID"));
        }
        match (index, shards) {
            (Some(i), Some(n)) => Shard::new(i, n)
                .map(Some)
                .map_err(|m| arg(&format!("environment JOB_COMPLETION_INDEX={i}, DRIVESPACE_SHARDS={n}"), m)),
            (Some(i), None) => Err(arg(
                &format!("environment JOB_COMPLETION_INDEX={i}"),
                "set DRIVESPACE_SHARDS to the Job's completions (the number of shards)",
            )),
            (None, Some(n)) => Err(arg(
                &format!("environment DRIVESPACE_SHARDS={n}"),
                "is set, but neither JOB_COMPLETION_INDEX nor SLURM_ARRAY_TASK_ID says which shard this is",
            )),
            (None, None) => Ok(None),
        }
    }

    /// The cells of this shard in a grid of `cells`: `⌊iN/n⌋ … ⌊(i+1)N/n⌋ − 1`.
    pub fn range(&self, cells: usize) -> Range<usize> {
        let at = |i: usize| ((i as u128 * cells as u128) / self.count as u128) as usize;
        at(self.index)..at(self.index + 1)
    }

    pub fn file_stem(&self) -> String {
        format!("part-{}-of-{}", self.index, self.count)
    }

    /// The shard of a file stem that is exactly `part-<i>-of-<n>` in plain decimals (no sign,
    /// no leading zeros), so that each shard has one name.
    pub fn from_stem(stem: &str) -> Option<Shard> {
        let (i, n) = crate::io::part_stem(stem)?;
        Shard::new(i, n).ok()
    }
}

/// What a part records about itself (`part-<i>-of-<n>.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub scan: String,
    /// SHA-256 of the scan file's text and the `--set`s: parts of one scan share it.
    pub scan_hash: String,
    pub scan_file: String,
    pub scan_text: String,
    pub overrides: Vec<String>,
    pub shape: Vec<usize>,
    pub shard: [usize; 2],
    pub cells: [usize; 2],
    pub full_run: bool,
    pub backend: String,
    /// The precision the part's cells were computed in (`f64`, or `f32` on the GPU and
    /// `cpu-f32` backends): parts of different precisions do not merge. The part file's own
    /// metadata says the same, with `full_run` ([`PartIdentity`]), under its SHA-256.
    #[serde(default)]
    pub precision: String,
    pub part_file: String,
    pub part_sha256: String,
    /// The build that wrote the part (`drivespace <version>`): parts of different builds
    /// do not merge.
    #[serde(default)]
    pub tool: String,
}

/// What a part file says about itself in its Parquet key-value metadata
/// (`drivespace.part`): the part's name, whether its cells ran to `t_end`, and the precision
/// they were computed in. The part's SHA-256 covers it, so a manifest edited to say another
/// `full_run` or precision than its data is refused at the merge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartIdentity {
    pub part: String,
    pub full_run: bool,
    pub precision: String,
}

/// The key of [`PartIdentity`] in a part's metadata.
pub const PART_METADATA_KEY: &str = "drivespace.part";

/// What [`Manifest::tool`] holds for this build.
pub fn tool_version() -> String {
    format!("drivespace {}", env!("CARGO_PKG_VERSION"))
}

/// The hash that identifies one scan across its parts: of the scan file's text, each
/// `--set`, every input file the scan read (by one rule: whatever went through
/// [`crate::io::recording_reads`] while it was validated, so that a new input file cannot be
/// left out), and each cycle trace's points (built-in cycles read no file), every piece
/// preceded by its length, so that no two different scans — nor one scan one of whose
/// files changed between two shards — share it.
pub fn scan_hash(src: &ScanSource, scan: &Scan) -> String {
    let mut h = Sha256::new();
    h.update(b"drivespace scan v4\0");
    let mut piece = |bytes: &[u8]| {
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    };
    piece(src.text.as_bytes());
    for s in &src.sets {
        piece(s.as_bytes());
    }
    // Their contents in the order read, not their paths: a shard's path may be relative,
    // the merge's is absolute.
    for f in &scan.files_read {
        piece(f.sha256.as_bytes());
    }
    let floats = |v: &[f64]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    for c in &scan.cycles {
        piece(c.name.as_bytes());
        piece(&floats(&c.trace.time_s));
        piece(&floats(&c.trace.speed_m_s));
        piece(&floats(c.trace.grade_percent.as_deref().unwrap_or(&[])));
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// The scan a part's manifest carries, as `merge` rebuilds it (its file path, absolute in
/// the manifest, anchors the files the scan reads), checked against the manifest's hash: a
/// file it reads changed since the shards ran, or an edited manifest, is refused.
pub fn scan_of(m: &Manifest, out: &Path) -> Result<Scan> {
    let src = ScanSource { path: PathBuf::from(&m.scan_file), text: m.scan_text.clone(), sets: m.overrides.clone() };
    let scan = Scan::from_source(&src)?;
    if scan_hash(&src, &scan) != m.scan_hash {
        return Err(bad_set(
            &parts_dir(out).join(&m.part_file),
            "carries a scan that does not hash to its scan_hash with the files it reads now (a cycle or table file changed since the shards ran, or the manifest was edited)",
        ));
    }
    Ok(scan)
}

/// SHA-256 of a file, read a megabyte at a time.
fn sha256_file(p: &Path) -> Result<String> {
    use std::io::Read;
    let rerr = |e| Error::Read { path: p.to_path_buf(), source: e };
    // Only a regular file (not through a link): a FIFO would block, a device never end.
    if !std::fs::symlink_metadata(p).map_err(rerr)?.is_file() {
        return Err(bad_set(p, "is not a regular file"));
    }
    let mut f = std::fs::File::open(p).map_err(rerr)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf).map_err(rerr)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// The parts folder of a scan's output folder.
pub fn parts_dir(out: &Path) -> PathBuf {
    out.join("parts")
}

/// Whether the part for `shard` already exists and verifies (same scan, same range, the
/// file's hash as its manifest says).
pub fn part_is_done(
    scan: &Scan,
    src: &ScanSource,
    shard: Shard,
    out: &Path,
    full: bool,
    backend_precision: &str,
) -> Result<bool> {
    let dir = parts_dir(out);
    let mpath = dir.join(format!("{}.json", shard.file_stem()));
    // Only a regular manifest is read (a FIFO would block; a device never end).
    if !std::fs::symlink_metadata(&mpath).is_ok_and(|m| m.is_file()) {
        return Ok(false);
    }
    let Ok(text) = crate::io::read_text_limited(&mpath, crate::io::MAX_SCAN_FILE_BYTES + (1 << 20)) else {
        return Ok(false);
    };
    let Ok(m) = serde_json::from_str::<Manifest>(&text) else { return Ok(false) };
    let cells = scan.grid_spec()?.shape().cells();
    let r = shard.range(cells);
    // Everything that changes a part's numbers is part of its identity.
    let same = m.scan_hash == scan_hash(src, scan)
        && m.cells == [r.start, r.end]
        && m.shard == [shard.index, shard.count]
        && m.full_run == full
        && m.precision == backend_precision
        && m.tool == tool_version()
        && m.part_file == format!("{}.parquet", shard.file_stem());
    let verified = same && sha256_file(&dir.join(&m.part_file)).is_ok_and(|h| h == m.part_sha256);
    Ok(verified)
}

/// A part's columns for the chunk of cells `cells`: the grid's columns as simulated, and
/// what an exact merge needs beyond them.
fn part_columns(scan: &Scan, chunk: &Grid, cells: Range<usize>) -> Vec<Column> {
    let mut cols = grid_columns(scan, chunk, cells, true);
    for (j, c) in scan.cycles.iter().enumerate() {
        let v = chunk.metrics.iter().map(|m| m.cycles[j].map(|x| x.missed_intervals as f64)).collect();
        cols.push(Column { name: format!("_{}_missed_intervals", c.name), data: Data::F64(v) });
    }
    if let Some(t) = &chunk.traction_ratio {
        cols.push(Column { name: "_traction_ratio".into(), data: Data::F64(t.iter().map(|x| Some(*x)).collect()) });
    }
    cols
}

/// Evaluate one shard and write its part and manifest (atomically, part first). Returns
/// the manifest, or `None` when a verified part was already there.
pub fn run_shard(
    scan: &Scan,
    src: &ScanSource,
    backend: &crate::sim::select::Backend,
    shard: Shard,
    out: &Path,
    full: bool,
) -> Result<Option<Manifest>> {
    let precision = backend.precision();
    let dir = parts_dir(out);
    // The parts folder is a folder of the output folder, never a link out of it.
    if std::fs::symlink_metadata(&dir).is_ok_and(|m| !m.is_dir()) {
        return Err(bad_set(
            &dir,
            "is not a folder (a symbolic link or a file): a shard writes its part only inside --out",
        ));
    }
    // A FIFO or a device where the part or its manifest goes would block the write (or
    // never end): refused, naming it.
    for name in [format!("{}.parquet", shard.file_stem()), format!("{}.json", shard.file_stem())] {
        let p = dir.join(&name);
        if std::fs::symlink_metadata(&p).is_ok_and(|m| !m.is_file()) {
            return Err(bad_set(
                &p,
                "is not a regular file (a FIFO, a device, a link or a folder); remove it and run the shard again",
            ));
        }
    }
    if part_is_done(scan, src, shard, out, full, precision)? {
        return Ok(None);
    }
    if crate::io::is_committed_set(out) {
        refuse_other_scans(&dir, &scan_hash(src, scan))?;
    }
    let g = scan.grid_spec()?;
    let shape = g.shape();
    let range = shard.range(shape.cells());
    // The memory of the whole shard is checked before any work, with smaller chunks where the
    // default ones do not fit (the part's bytes are the same).
    let chunk_cells = super::stream::fitting_chunk(scan, range.len(), super::gridfile::CHUNK_CELLS, false)?;
    std::fs::create_dir_all(&dir).map_err(|e| Error::Write { path: dir.clone(), source: e })?;
    let part = dir.join(format!("{}.parquet", shard.file_stem()));
    // Evaluated and written a chunk at a time into a temporary file beside the part, which
    // replaces the part once complete.
    let prefix = format!(".{}.parquet.", shard.file_stem());
    let mut b = tempfile::Builder::new();
    b.prefix(&prefix).suffix(".tmp");
    // An ordinary file's mode (0666 less the umask), as every output: the merge may run as
    // another user.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        b.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let tmp = b.tempfile_in(&dir).map_err(|e| Error::Write { path: part.clone(), source: e })?.into_temp_path();
    // Whether the cells run to t_end is known before the first chunk: the part's metadata
    // (written at its end) says so.
    let full_run = full || super::evaluate::runs_full(scan);
    let identity = PartIdentity { part: shard.file_stem(), full_run, precision: precision.to_string() };
    let identity =
        serde_json::to_string(&identity).map_err(|e| Error::Write { path: part.clone(), source: e.into() })?;
    let mut w = super::gridfile::ParquetStream::new(tmp.to_path_buf(), vec![(PART_METADATA_KEY.into(), identity)]);
    let bar = super::progress::progress_bar(range.len() as u64);
    let mut start = range.start;
    while start < range.end || start == range.start {
        let end = (start + chunk_cells).min(range.end);
        let chunk = super::evaluate::evaluate_chunk(scan, backend, full, false, start..end)?;
        if chunk.full_run != full_run {
            return Err(Error::Invalid {
                path: part.clone(),
                message: format!(
                    "cells {start}..{end} ran to t_end = {} where the part says {full_run}",
                    chunk.full_run
                ),
            });
        }
        w.write(part_columns(scan, &chunk, start..end))?;
        bar.inc((end - start) as u64);
        if end >= range.end {
            break;
        }
        start = end;
    }
    bar.finish_and_clear();
    w.finish()?;
    let part_sha256 = sha256_file(&tmp)?;
    tmp.persist(&part).map_err(|e| Error::Write { path: part.clone(), source: e.error })?;
    let m = Manifest {
        scan: scan.name.clone(),
        scan_hash: scan_hash(src, scan),
        // Absolute, so that merge finds the files the scan reads from any folder.
        scan_file: std::path::absolute(&scan.path).unwrap_or_else(|_| scan.path.clone()).display().to_string(),
        scan_text: src.text.clone(),
        overrides: src.sets.clone(),
        shape: shape.dims.clone(),
        shard: [shard.index, shard.count],
        cells: [range.start, range.end],
        full_run,
        backend: backend.describe(),
        precision: precision.to_string(),
        part_file: format!("{}.parquet", shard.file_stem()),
        part_sha256,
        tool: tool_version(),
    };
    let json = serde_json::to_string_pretty(&m).map_err(|e| Error::Write { path: part.clone(), source: e.into() })?;
    write_atomic(&dir.join(format!("{}.json", shard.file_stem())), json.as_bytes())?;
    Ok(Some(m))
}

/// Refuse to write a shard into a merged folder whose parts are another scan's (a merged
/// folder of another study, or a typo in --out): its part of the same number would be
/// replaced, and the published set would no longer merge. (In a folder of shards not yet
/// merged, a changed scan's shard replaces its own part, and merge refuses the mixed set
/// until every shard ran again.)
fn refuse_other_scans(dir: &Path, hash: &str) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(()) };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(stem) = name.strip_suffix(".json") else { continue };
        if Shard::from_stem(stem).is_none() || !e.file_type().is_ok_and(|t| t.is_file()) {
            continue;
        }
        let Ok(text) = crate::io::read_text_limited(&e.path(), crate::io::MAX_SCAN_FILE_BYTES + (1 << 20)) else {
            continue;
        };
        if let Ok(m) = serde_json::from_str::<Manifest>(&text)
            && m.scan_hash != hash
        {
            return Err(bad_set(
                &e.path(),
                format!(
                    "is a part of another scan ({} with hash {}…): a shard of this scan (hash {}…) would mix into its set; use another --out, or remove that scan's parts",
                    m.scan,
                    short(&m.scan_hash),
                    short(hash)
                ),
            ));
        }
    }
    Ok(())
}

fn bad_set(dir: &Path, m: impl Into<String>) -> Error {
    Error::Invalid { path: dir.to_path_buf(), message: m.into() }
}

/// The first characters of a hash, for messages.
fn short(h: &str) -> String {
    h.chars().take(12).collect()
}

/// The parts of `out` checked as one complete set, before any part is read: `out` is a
/// drivespace output folder; every `part-*.json` in `parts/` is a regular file named exactly
/// `part-<i>-of-<n>.json` whose manifest says that shard and names `part-<i>-of-<n>.parquet`
/// beside it; one scan (its hash the hash of the text and `--set`s it carries), one build,
/// one shard count, one `--full` setting; every shard exactly once. Returns the manifests in
/// shard order. Each part's hash is verified before it is read ([`verified_parts`]).
pub fn check_parts(out: &Path) -> Result<Vec<Manifest>> {
    if !out.join(crate::io::OUTPUT_MARKER).is_file() {
        return Err(bad_set(out, "is not a drivespace output folder (no .drivespace-output): nothing to merge"));
    }
    let dir = parts_dir(out);
    if std::fs::symlink_metadata(&dir).is_ok_and(|m| !m.is_dir()) {
        return Err(bad_set(
            &dir,
            "is not a folder (a symbolic link or a file): merge reads parts only inside the folder",
        ));
    }
    let entries = std::fs::read_dir(&dir).map_err(|e| Error::Read { path: dir.clone(), source: e })?;
    let mut manifests: Vec<Manifest> = Vec::new();
    for e in entries {
        let e = e.map_err(|x| Error::Read { path: dir.clone(), source: x })?;
        let name = e.file_name().to_string_lossy().into_owned();
        if !(name.starts_with("part-") && name.ends_with(".json")) {
            continue;
        }
        let path = e.path();
        let stem = &name[..name.len() - ".json".len()];
        let Some(shard) = Shard::from_stem(stem) else {
            return Err(bad_set(&path, "is not a part manifest name (part-<i>-of-<n>.json); move it out of parts/"));
        };
        if !e.file_type().map_err(|x| Error::Read { path: path.clone(), source: x })?.is_file() {
            return Err(bad_set(&path, "is not a regular file"));
        }
        let text = crate::io::read_text_limited(&path, crate::io::MAX_SCAN_FILE_BYTES + (1 << 20))?;
        let m: Manifest =
            serde_json::from_str(&text).map_err(|x| bad_set(&path, format!("not a drivespace part manifest: {x}")))?;
        if m.shard != [shard.index, shard.count] {
            return Err(bad_set(&path, format!("says it is shard {:?}, but is named {stem}", m.shard)));
        }
        if m.part_file != format!("{stem}.parquet") {
            return Err(bad_set(&path, format!("names the part {:?}, not {stem}.parquet beside it", m.part_file)));
        }
        if m.scan_hash.len() != 64 || !m.scan_hash.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(bad_set(&path, format!("has no SHA-256 scan_hash ({:?})", short(&m.scan_hash))));
        }
        manifests.push(m);
    }
    if manifests.is_empty() {
        return Err(bad_set(&dir, "no parts (part-<i>-of-<n>.json) in this folder"));
    }
    manifests.sort_by_key(|m| (m.shard[1], m.shard[0]));
    let first = manifests[0].clone();
    for m in &manifests {
        if m.scan_hash != first.scan_hash {
            return Err(bad_set(
                &dir.join(&m.part_file),
                format!(
                    "belongs to another scan ({} with hash {}…) than {} ({} with hash {}…)",
                    m.scan,
                    short(&m.scan_hash),
                    first.part_file,
                    first.scan,
                    short(&first.scan_hash)
                ),
            ));
        }
        if (&m.scan_text, &m.overrides, &m.scan_file) != (&first.scan_text, &first.overrides, &first.scan_file) {
            return Err(bad_set(
                &dir.join(&m.part_file),
                format!(
                    "carries another scan than {} under the same scan_hash (edited): it does not hash to its scan_hash",
                    first.part_file
                ),
            ));
        }
        if m.shard[1] != first.shard[1] {
            return Err(bad_set(
                &dir.join(&m.part_file),
                format!("is one of {} shards, {} is one of {}", m.shard[1], first.part_file, first.shard[1]),
            ));
        }
        if m.tool != tool_version() {
            let by = if m.tool.is_empty() { "an older build".to_string() } else { m.tool.clone() };
            return Err(bad_set(
                &dir.join(&m.part_file),
                format!("was written by {by}, not this {}: run the shards again", tool_version()),
            ));
        }
        if m.precision != first.precision {
            return Err(bad_set(
                &dir.join(&m.part_file),
                format!(
                    "was computed in {} and {} in {}: parts of one merge share a precision; run the shards again on one kind of backend",
                    show_precision(&m.precision),
                    first.part_file,
                    show_precision(&first.precision)
                ),
            ));
        }
        if m.full_run != first.full_run {
            return Err(bad_set(
                &dir.join(&m.part_file),
                format!(
                    "was run {} --full and {} {} --full: run the shards again the same way",
                    if m.full_run { "with" } else { "without" },
                    first.part_file,
                    if first.full_run { "with" } else { "without" }
                ),
            ));
        }
    }
    let n = first.shard[1];
    let cells: usize = first.shape.iter().product();
    // File names are unique per shard, so each shard has at most one manifest; a missing one
    // is named below.
    for i in 0..n {
        let shard = Shard { index: i, count: n };
        let Some(m) = manifests.iter().find(|m| m.shard[0] == i) else {
            return Err(bad_set(
                &dir,
                format!("{}.parquet is missing ({} of {n} parts present)", shard.file_stem(), manifests.len()),
            ));
        };
        let r = shard.range(cells);
        if m.cells != [r.start, r.end] || m.shape != first.shape {
            return Err(bad_set(
                &dir.join(&m.part_file),
                format!("covers cells {:?}, not {:?} of the grid", m.cells, r),
            ));
        }
        let p = dir.join(&m.part_file);
        match std::fs::symlink_metadata(&p) {
            Ok(md) if md.file_type().is_file() => {}
            Ok(_) => return Err(bad_set(&p, "is not a regular file")),
            Err(_) => return Err(bad_set(&p, "is missing (its manifest is there)")),
        }
    }
    Ok(manifests)
}

/// The parts of a checked set as `(file, first cell)`, each part's SHA-256 verified and its
/// grid shape the scan's.
pub fn verified_parts(scan: &Scan, out: &Path, manifests: &[Manifest]) -> Result<Vec<(PathBuf, usize)>> {
    let g = scan.grid_spec()?;
    let dir = parts_dir(out);
    let mut files = Vec::with_capacity(manifests.len());
    for m in manifests {
        let p = dir.join(&m.part_file);
        if m.shape != g.shape().dims {
            return Err(bad_set(
                &p,
                format!("has grid shape {:?}, but the scan it carries has {:?}", m.shape, g.shape().dims),
            ));
        }
        if sha256_file(&p)? != m.part_sha256 {
            return Err(bad_set(&p, "does not match its manifest's SHA-256 (damaged or from another run)"));
        }
        check_part_file(&p, m)?;
        files.push((p, m.cells[0]));
    }
    Ok(files)
}

/// A verified part's file against its manifest: its own metadata ([`PartIdentity`]: name,
/// `full_run`, precision) and its row count (the manifest's range of cells). Each row
/// group's `cell` column is checked as it is decoded ([`super::gridfile::decode`]).
fn check_part_file(p: &Path, m: &Manifest) -> Result<()> {
    let r = crate::columnar::GroupReader::open(p)?;
    let identity = r.metadata().into_iter().find(|(k, _)| k == PART_METADATA_KEY).map(|(_, v)| v);
    let identity: Option<PartIdentity> = identity.and_then(|v| serde_json::from_str(&v).ok());
    let Some(id) = identity else {
        return Err(bad_set(
            p,
            format!("has no {PART_METADATA_KEY} metadata saying what it holds: run its shard again"),
        ));
    };
    let stem = m.part_file.trim_end_matches(".parquet");
    if id.part != stem || id.full_run != m.full_run || id.precision != m.precision {
        return Err(bad_set(
            p,
            format!(
                "says it is {} (full_run = {}, {}) but its manifest says {stem} (full_run = {}, {}): the manifest was edited",
                id.part,
                id.full_run,
                show_precision(&id.precision),
                m.full_run,
                show_precision(&m.precision)
            ),
        ));
    }
    let rows: usize = (0..r.groups()).map(|g| r.group_rows(g)).sum();
    let want = m.cells[1].saturating_sub(m.cells[0]);
    if rows != want {
        return Err(bad_set(p, format!("holds {rows} rows, but its manifest's cells {:?} are {want}", m.cells)));
    }
    Ok(())
}

fn show_precision(p: &str) -> String {
    if p.is_empty() { "an unknown precision".into() } else { p.to_string() }
}

/// Rebuild the whole grid in memory from a checked set of parts, verifying each part's
/// hash (`merge` streams them instead: [`crate::scan::pipeline::merge_parts`]).
pub fn grid_from_parts(scan: &Scan, out: &Path, manifests: &[Manifest]) -> Result<Grid> {
    let g = scan.grid_spec()?;
    let cells = g.shape().cells();
    super::evaluate::check_memory(scan, cells)?;
    let files = verified_parts(scan, out, manifests)?;
    let full_run = manifests[0].full_run;
    let src = super::gridfile::ParquetSource { scan, files, full_run };
    let mut grid = Grid {
        axes: g.axes.clone(),
        values: g.axes.iter().map(|a| a.values()).collect(),
        metrics: Vec::with_capacity(cells),
        objectives: vec![Vec::with_capacity(cells); scan.objectives.len()],
        full_run,
        traction_ratio: None,
        timings: EvalTimings { setup: 0.0, simulate: 0.0, cycles: 0.0, metrics_objectives: 0.0 },
    };
    src.each(None, &mut |_, chunk| {
        grid.metrics.extend_from_slice(&chunk.metrics);
        for (a, b) in grid.objectives.iter_mut().zip(&chunk.objectives) {
            a.extend_from_slice(b);
        }
        if let Some(t) = &chunk.traction_ratio {
            grid.traction_ratio.get_or_insert_with(Vec::new).extend_from_slice(t);
        }
        Ok(())
    })?;
    Ok(grid)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_tile_the_grid_exactly_once() {
        for cells in [0usize, 1, 2, 7, 100, 1031] {
            for n in 1..=(cells + 3).min(40) {
                let mut next = 0;
                for i in 0..n {
                    let r = Shard { index: i, count: n }.range(cells);
                    assert_eq!(r.start, next, "cells {cells}, {i}/{n}");
                    assert!(r.end >= r.start);
                    next = r.end;
                }
                assert_eq!(next, cells, "cells {cells}, n {n}");
            }
        }
        // Huge grids do not overflow: 32^6 cells over 100 shards.
        let r = Shard { index: 99, count: 100 }.range(1 << 30);
        assert_eq!(r.end, 1 << 30);
    }

    #[test]
    fn shard_arguments_and_environment() {
        assert_eq!(Shard::parse("2/4").unwrap(), Shard { index: 2, count: 4 });
        for bad in ["4/4", "1", "a/2", "0/0", "-1/3"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| pairs.iter().find(|p| p.0 == k).map(|p| p.1.to_string())
        };
        assert_eq!(Shard::from_env(env(&[])).unwrap(), None);
        assert_eq!(
            Shard::from_env(env(&[("SLURM_ARRAY_TASK_ID", "3"), ("SLURM_ARRAY_TASK_COUNT", "4")])).unwrap(),
            Some(Shard { index: 3, count: 4 })
        );
        assert_eq!(
            Shard::from_env(env(&[
                ("SLURM_ARRAY_TASK_ID", "5"),
                ("SLURM_ARRAY_TASK_COUNT", "4"),
                ("SLURM_ARRAY_TASK_MIN", "2")
            ]))
            .unwrap(),
            Some(Shard { index: 3, count: 4 })
        );
        assert_eq!(
            Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "0"), ("DRIVESPACE_SHARDS", "8")])).unwrap(),
            Some(Shard { index: 0, count: 8 })
        );
        assert!(Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "0")])).is_err());
        assert!(Shard::from_env(env(&[("SLURM_ARRAY_TASK_ID", "4"), ("SLURM_ARRAY_TASK_COUNT", "4")])).is_err());
        // A resubmitted task (`sbatch --array=3`) without the shard count: refused, not the
        // whole grid as part-0-of-1; with DRIVESPACE_SHARDS, shard 3 of that many.
        const RESUBMITTED: [(&str, &str); 3] =
            [("SLURM_ARRAY_TASK_ID", "3"), ("SLURM_ARRAY_TASK_COUNT", "1"), ("SLURM_ARRAY_TASK_MIN", "3")];
        assert!(Shard::from_env(env(&RESUBMITTED)).is_err());
        const WITH_COUNT: [(&str, &str); 4] = [
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "1"),
            ("SLURM_ARRAY_TASK_MIN", "3"),
            ("DRIVESPACE_SHARDS", "4"),
        ];
        assert_eq!(Shard::from_env(env(&WITH_COUNT)).unwrap(), Some(Shard { index: 3, count: 4 }));
        // A partial scheduler environment is an error.
        assert!(Shard::from_env(env(&[("SLURM_ARRAY_TASK_ID", "1")])).is_err());
        assert!(Shard::from_env(env(&[("SLURM_ARRAY_TASK_COUNT", "4")])).is_err());
        assert!(Shard::from_env(env(&[("DRIVESPACE_SHARDS", "4")])).is_err());
        // One shard named one way only.
        assert_eq!(Shard::from_stem("part-2-of-7"), Some(Shard { index: 2, count: 7 }));
        for bad in
            ["part-02-of-7", "part-0-of-3.bak", "part-3-of-3", "part-0-of-0", "part--1-of-2", "../x", "part-1-of-2x"]
        {
            assert_eq!(Shard::from_stem(bad), None, "{bad}");
        }
    }
}
