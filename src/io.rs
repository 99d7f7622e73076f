//! Output files and output folders, written so that a reader never sees half of them.
//!
//! - [`write_atomic`]: one file, into a temporary file beside the target (an unpredictable
//!   name created with `O_EXCL`, so a planted symlink cannot redirect it), flushed and
//!   synced, then renamed over the target. Inside an output set's staging folder the sync
//!   runs on the set's own thread, and the commit waits for it. A target that is a
//!   character device or a FIFO (`/dev/stdout`, a named pipe) is written through instead; a
//!   target that is a symbolic link or a folder is refused.
//! - [`OutputSet`]: a whole output folder. Its files are written into a fresh staging folder
//!   beside it; [`OutputSet::commit`] swaps that folder in for the old one in one step
//!   (`renameat2(RENAME_EXCHANGE)` on Linux). A lock beside the folder makes a second
//!   concurrent writer fail at once; staging folders left by an interrupted run are removed
//!   by the next one.
//!
//! Every module that writes a file goes through here.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

fn werr(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |e| Error::Write { path: path.to_path_buf(), source: e }
}

fn refuse(path: &Path, message: impl Into<String>) -> Error {
    Error::Output { path: path.to_path_buf(), message: message.into() }
}

/// Read a text input of at most `limit` bytes (a scan file, a torque table): a larger input
/// (or an endless one, such as `/dev/zero`) is an error, never read whole.
pub fn read_text_limited(path: &Path, limit: u64) -> Result<String> {
    use std::io::Read;
    let rerr = |e| Error::Read { path: path.to_path_buf(), source: e };
    // Only a regular file (a link to one is fine): a FIFO or a device would block or never end.
    let meta = std::fs::metadata(path).map_err(rerr)?;
    if !meta.is_file() {
        return Err(Error::Invalid {
            path: path.to_path_buf(),
            message: if meta.is_dir() {
                "is a folder, not a file".into()
            } else {
                "is not a regular file (a pipe or a device); give a file".into()
            },
        });
    }
    let f = File::open(path).map_err(rerr)?;
    let mut buf = Vec::new();
    f.take(limit + 1).read_to_end(&mut buf).map_err(rerr)?;
    if buf.len() as u64 > limit {
        return Err(Error::Invalid {
            path: path.to_path_buf(),
            message: format!("larger than {} MiB; not a scan input", limit >> 20),
        });
    }
    READS.with(|r| {
        if let Some(log) = r.borrow_mut().as_mut() {
            log.push(FileRead { path: path.to_path_buf(), sha256: sha256_hex(&buf) });
        }
    });
    String::from_utf8(buf).map_err(|e| Error::Invalid {
        path: path.to_path_buf(),
        message: format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
    })
}

/// One input file read through [`read_text_limited`]: its path as given and the SHA-256 of
/// the bytes read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileRead {
    pub path: PathBuf,
    pub sha256: String,
}

thread_local! {
    static READS: std::cell::RefCell<Option<Vec<FileRead>>> = const { std::cell::RefCell::new(None) };
}

/// Run `f`, and return with its result every input file it read through
/// [`read_text_limited`], in the order read. This is the one rule by which a scan knows
/// the files it depends on (every motor's table and map, the OCV table, cycle traces, and
/// whatever input comes next): a reader that goes through here cannot be left out of a
/// shard's hash. Nested calls each see their own reads; the outer one sees them too.
pub fn recording_reads<T>(f: impl FnOnce() -> T) -> (T, Vec<FileRead>) {
    let outer = READS.with(|r| r.borrow_mut().replace(Vec::new()));
    let out = f();
    let mine = READS.with(|r| r.borrow_mut().take()).unwrap_or_default();
    READS.with(|r| {
        *r.borrow_mut() = outer.map(|mut o| {
            o.extend(mine.iter().cloned());
            o
        })
    });
    (out, mine)
}

/// Largest scan file read.
pub const MAX_SCAN_FILE_BYTES: u64 = 4 << 20;
/// Largest torque-table file read.
pub const MAX_TABLE_FILE_BYTES: u64 = 16 << 20;

/// Write `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// What is at an output path now.
enum Target {
    Absent,
    Regular,
    /// A character device or a FIFO: written through, never replaced.
    Stream,
}

fn target_kind(path: &Path) -> Result<Target> {
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Target::Absent),
        Err(e) => Err(werr(path)(e)),
        Ok(m) => {
            let t = m.file_type();
            if t.is_file() {
                return Ok(Target::Regular);
            }
            if t.is_symlink() {
                // A link to a terminal, a pipe or another stream (`/dev/stdout`) is written
                // through: nothing is replaced. A link to anything else is refused.
                #[cfg(unix)]
                {
                    use std::os::unix::fs::FileTypeExt;
                    if let Ok(m) = std::fs::metadata(path)
                        && (m.file_type().is_char_device() || m.file_type().is_fifo())
                    {
                        return Ok(Target::Stream);
                    }
                }
                return Err(refuse(path, "is a symbolic link; refusing to replace it or write through it"));
            }
            if t.is_dir() {
                return Err(refuse(path, "is a folder, not a file"));
            }
            #[cfg(unix)]
            {
                use std::os::unix::fs::FileTypeExt;
                if t.is_char_device() || t.is_fifo() {
                    return Ok(Target::Stream);
                }
            }
            Err(refuse(path, "is not a regular file; refusing to replace it"))
        }
    }
}

/// [`write_atomic`], streaming: `fill` writes into a buffered temporary file. The target's
/// folder must exist.
pub fn write_atomic_with(path: &Path, fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
    let werr = werr(path);
    match target_kind(path)? {
        Target::Stream => {
            let f = std::fs::OpenOptions::new().write(true).open(path).map_err(&werr)?;
            let mut w = std::io::BufWriter::with_capacity(1 << 16, f);
            fill(&mut w).and_then(|_| w.flush()).map_err(&werr)
        }
        Target::Absent | Target::Regular => {
            let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let prefix = format!(".{name}.");
            let mut b = tempfile::Builder::new();
            b.prefix(&prefix).suffix(".tmp");
            // An ordinary file's mode (0666 less the umask), not tempfile's private 0600: the
            // outputs are read by other users and by the jobs of a cluster.
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt as _;
                b.permissions(std::fs::Permissions::from_mode(0o666));
            }
            let tmp = b.tempfile_in(dir).map_err(&werr)?;
            let mut w = std::io::BufWriter::with_capacity(1 << 20, tmp);
            fill(&mut w).map_err(&werr)?;
            let tmp = w.into_inner().map_err(|e| werr(e.into_error()))?;
            match staging_syncer(dir) {
                // Synced on the set's own thread (the commit waits for it), so that the
                // thread writing the outputs does not wait on the disk.
                Some(tx) => {
                    let f = tmp.as_file().try_clone().map_err(&werr)?;
                    if let Err(std::sync::mpsc::SendError(f)) = tx.send(f) {
                        f.sync_all().map_err(&werr)?;
                    }
                }
                None => tmp.as_file().sync_all().map_err(&werr)?,
            }
            // The temporary file is removed if this fails (NamedTempFile's drop).
            tmp.persist(path).map_err(|e| werr(e.error))?;
            Ok(())
        }
    }
}

/// The staging folders of the [`OutputSet`]s open in this process, each with the channel to
/// the thread that syncs the files written into it.
type Staged = (PathBuf, std::sync::mpsc::Sender<File>);
static STAGING: std::sync::Mutex<Vec<Staged>> = std::sync::Mutex::new(Vec::new());

fn staging_dirs() -> std::sync::MutexGuard<'static, Vec<Staged>> {
    STAGING.lock().unwrap_or_else(|e| e.into_inner())
}

/// Where `dir` lies in an open output set's staging folder: the sender to that set's syncer.
/// A file there is synced by that thread rather than by its writer, which goes on (a sync of
/// one small file also waits for whatever else the file system has to write first: the grid
/// files, written on a thread of their own at the same time). [`OutputSet::commit`] waits for
/// every sync before the folder is swapped in.
fn staging_syncer(dir: &Path) -> Option<std::sync::mpsc::Sender<File>> {
    staging_dirs().iter().find(|(s, _)| dir.starts_with(s)).map(|(_, tx)| tx.clone())
}

/// The thread that syncs an output set's files, in the order they come; the first error.
fn spawn_syncer() -> (std::sync::mpsc::Sender<File>, std::thread::JoinHandle<std::io::Result<()>>) {
    let (tx, rx) = std::sync::mpsc::channel::<File>();
    let handle = std::thread::spawn(move || {
        let mut first = Ok(());
        for f in rx {
            if let Err(e) = f.sync_all()
                && first.is_ok()
            {
                first = Err(e);
            }
        }
        first
    });
    (tx, handle)
}

/// Sync `dir` and every folder inside it (the files in them are synced by their writers).
fn sync_folders(dir: &Path) -> std::io::Result<()> {
    for e in std::fs::read_dir(dir)? {
        let e = e?;
        if e.file_type()?.is_dir() {
            sync_folders(&e.path())?;
        }
    }
    File::open(dir)?.sync_all()
}

/// The marker a scan leaves in its output folder: a folder with it may be replaced whole.
pub const OUTPUT_MARKER: &str = ".drivespace-output";

/// Make `out` a drivespace output folder (create it and its marker) without replacing
/// anything in it: the shards of a scan write their parts into it side by side, and
/// `merge` later replaces it whole. A non-empty folder without the marker is refused.
pub fn mark_output_folder(out: &Path) -> Result<()> {
    let werr = |e| Error::Write { path: out.to_path_buf(), source: e };
    if out.exists() && !out.join(OUTPUT_MARKER).exists() {
        let empty = std::fs::read_dir(out).map_err(werr)?.next().is_none();
        if !empty {
            return Err(Error::Invalid {
                path: out.to_path_buf(),
                message: "is not empty and is not a drivespace output folder; choose another --out".into(),
            });
        }
    }
    std::fs::create_dir_all(out).map_err(werr)?;
    if !out.join(OUTPUT_MARKER).exists() {
        write_atomic(&out.join(OUTPUT_MARKER), MARKER_FIRST_LINE.as_bytes())?;
    }
    Ok(())
}

/// The shard of a part's file stem `part-<i>-of-<n>` in plain decimals (no sign, no leading
/// zeros, at most 7 digits), so that each shard has one name: the one rule for part names
/// (the shards', the merge's and the output folder's).
pub fn part_stem(stem: &str) -> Option<(usize, usize)> {
    let (i, n) = stem.strip_prefix("part-")?.split_once("-of-")?;
    let plain = |s: &str| {
        !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()) && (s == "0" || !s.starts_with('0')) && s.len() <= 7
    };
    if !plain(i) || !plain(n) {
        return None;
    }
    Some((i.parse().ok()?, n.parse().ok()?))
}

/// Whether `name` is one a shard writes inside `parts/`: a part or its manifest, or the
/// temporary file a shard writes its part into (`.part-<i>-of-<n>.parquet.<random>.tmp`,
/// left by a killed shard), or a manifest's temporary file.
fn is_part_entry(name: &str) -> bool {
    let stem_of = |n: &str| n.strip_suffix(".parquet").or_else(|| n.strip_suffix(".json")).map(str::to_string);
    if let Some(stem) = stem_of(name) {
        return part_stem(&stem).is_some();
    }
    // A temporary file: `.<part file>.<random>[.tmp]`.
    let Some(rest) = name.strip_prefix('.') else { return false };
    let rest = rest.strip_suffix(".tmp").unwrap_or(rest);
    match rest.rsplit_once('.') {
        Some((file, random)) => {
            !random.is_empty()
                && random.bytes().all(|b| b.is_ascii_alphanumeric())
                && stem_of(file).is_some_and(|s| part_stem(&s).is_some())
        }
        None => false,
    }
}

/// What the marker of a committed output set lists: one line per entry, `file NAME` or
/// `dir NAME`, after its first line.
fn marker_text(entries: &[(String, bool)]) -> String {
    let mut t = String::from(MARKER_FIRST_LINE);
    for (name, dir) in entries {
        t.push_str(if *dir { "dir " } else { "file " });
        t.push_str(name);
        t.push('\n');
    }
    t
}

const MARKER_FIRST_LINE: &str = "drivespace scan output: the next scan into this folder replaces it whole\n";

/// The entries a marker lists (`None` for a marker that lists none: a shards' folder).
fn marker_entries(text: &str) -> Option<Vec<(String, bool)>> {
    let listed: Vec<(String, bool)> = text
        .lines()
        .skip(1)
        .filter_map(|l| {
            l.strip_prefix("file ")
                .map(|n| (n.to_string(), false))
                .or_else(|| l.strip_prefix("dir ").map(|n| (n.to_string(), true)))
        })
        .collect();
    if listed.is_empty() { None } else { Some(listed) }
}

/// Whether `out` holds a committed output set (a scan's or a merge's: its marker lists the
/// files it wrote), not only the parts of shards.
pub fn is_committed_set(out: &Path) -> bool {
    read_marker(out).as_deref().and_then(marker_entries).is_some()
}

/// The text of `out`'s marker, where it is a regular file of sane size.
fn read_marker(out: &Path) -> Option<String> {
    let p = out.join(OUTPUT_MARKER);
    std::fs::symlink_metadata(&p).ok().filter(|m| m.is_file() && m.len() < 1 << 20)?;
    std::fs::read_to_string(p).ok()
}

/// The first entry of the output folder `out` that is not a drivespace output: a folder
/// holding one is not replaced (the user's file would go with it), marker or not. An entry
/// counts as an output only where the marker of the set that wrote the folder lists it by its
/// exact name and kind (a file or a folder); a folder whose marker lists nothing (a shards'
/// folder before its merge) may hold only the marker and `parts/`. Inside `parts/`, only
/// the shards' files ([`is_part_entry`]), and `parts/` itself is a folder, not a link.
fn first_foreign(out: &Path) -> Result<Option<String>> {
    let marker = read_marker(out);
    let listed = marker.as_deref().and_then(marker_entries);
    for e in std::fs::read_dir(out).map_err(werr(out))? {
        let e = e.map_err(werr(out))?;
        let n = e.file_name().to_string_lossy().into_owned();
        let t = e.file_type().map_err(werr(out))?;
        let ok = if n == OUTPUT_MARKER {
            t.is_file()
        } else if n == "parts" {
            t.is_dir() && first_foreign_part(&e.path()).is_empty()
        } else {
            marker.is_some()
                && listed
                    .as_ref()
                    .is_some_and(|l| l.iter().any(|(m, dir)| *m == n && *dir == t.is_dir() && !t.is_symlink()))
        };
        if !ok {
            return Ok(Some(if n == "parts" { format!("parts/{}", first_foreign_part(&e.path())) } else { n }));
        }
    }
    Ok(None)
}

/// The first entry of `parts/` that no shard wrote ("" where there is none).
fn first_foreign_part(dir: &Path) -> String {
    let Ok(entries) = std::fs::read_dir(dir) else { return String::new() };
    for e in entries.flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if !(is_part_entry(&n) && e.file_type().is_ok_and(|t| t.is_file())) {
            return n;
        }
    }
    String::new()
}

/// Open (never through a symbolic link) and lock `parent/.<name>.lock`: exclusively for a
/// writer that replaces the folder (a scan, a merge), shared for the shards of a sharded scan,
/// which write their parts side by side. Fails at once when the other kind holds it.
fn take_lock(out: &Path, parent: &Path, name: &str, shared: bool) -> Result<File> {
    let lock_path = parent.join(format!(".{name}.lock"));
    let mut opts = std::fs::OpenOptions::new();
    opts.create(true).truncate(false).write(true);
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::fs::OpenOptionsExt;
        opts.custom_flags(libc::O_NOFOLLOW);
    }
    let lock = opts.open(&lock_path).map_err(|e| match e.raw_os_error() {
        #[cfg(target_os = "linux")]
        Some(libc::ELOOP) => refuse(&lock_path, "is a symbolic link; remove it (a lock file is never followed)"),
        _ => werr(&lock_path)(e),
    })?;
    let taken = if shared { lock.try_lock_shared() } else { lock.try_lock() };
    match taken {
        Ok(()) => Ok(lock),
        Err(std::fs::TryLockError::WouldBlock) => Err(refuse(
            out,
            format!("another drivespace scan is writing into this folder (it holds {})", lock_path.display()),
        )),
        Err(std::fs::TryLockError::Error(e)) => Err(werr(&lock_path)(e)),
    }
}

/// The output folder's own name (refused for `/`, `.` and `..`).
fn folder_name(out: &Path) -> Result<String> {
    match out.file_name() {
        Some(n) => Ok(n.to_string_lossy().into_owned()),
        None => Err(refuse(out, "--out needs a folder name (not `/`, `.` or `..`)")),
    }
}

/// The folder `out` is in (the working folder for a bare name), created where missing: its
/// lock and the staging folder live there.
fn make_parent(out: &Path) -> Result<PathBuf> {
    let parent = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")).to_path_buf();
    std::fs::create_dir_all(&parent).map_err(werr(&parent))?;
    Ok(parent)
}

/// Hold the output folder `out` for one shard of a sharded scan: a shared lock, which other
/// shards may hold at once, and which a scan or merge into the same folder (an exclusive
/// lock) waits out by refusing to start. Keep the file open while the part is written.
pub fn share_output(out: &Path) -> Result<File> {
    let name = folder_name(out)?;
    let parent = make_parent(out)?;
    take_lock(out, &parent, &name, true)
}

/// A scan's output folder while it is being written (see the module documentation).
pub struct OutputSet {
    target: PathBuf,
    staging: Option<tempfile::TempDir>,
    /// The thread that syncs the files written into the staging folder.
    syncer: Option<std::thread::JoinHandle<std::io::Result<()>>>,
    _lock: File,
}

impl OutputSet {
    /// Check `out` and take it: it must be absent, empty, or a scan's output folder (a
    /// symlink to a folder is followed). Fails at once, before any work, when another
    /// writer holds it. Removes staging folders that interrupted runs left beside it.
    pub fn prepare(out: &Path) -> Result<OutputSet> {
        // `dir/.` and `lnk/` (tab completion's trailing slash) name the folder itself: drop the
        // trailing components, so that a link is seen as a link and the commit renames the
        // folder, not `dir/.`.
        let given = out;
        let out: PathBuf = out.components().collect();
        if out.as_os_str().is_empty() || matches!(out.components().next_back(), Some(std::path::Component::CurDir)) {
            return Err(refuse(given, "--out needs a folder name (not `/`, `.` or `..`)"));
        }
        let out = match std::fs::symlink_metadata(&out) {
            Ok(m) if m.file_type().is_symlink() => std::fs::canonicalize(&out).map_err(werr(&out))?,
            _ => out.to_path_buf(),
        };
        let name = folder_name(&out)?;
        match std::fs::metadata(&out) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(werr(&out)(e)),
            Ok(m) if !m.is_dir() => return Err(refuse(&out, "--out exists and is not a folder")),
            Ok(_) => {
                // Marked or not: the user's own files in the folder would go with it.
                if let Some(f) = first_foreign(&out)? {
                    return Err(refuse(
                        &out,
                        format!(
                            "--out is a folder that holds other files ({f:?}, ...); a scan replaces its output folder whole, so give a new or empty folder (or move them out)"
                        ),
                    ));
                }
            }
        }
        let parent = make_parent(&out)?;
        // A mount point cannot be swapped for the staging folder: refuse it now, not after
        // all the work.
        #[cfg(unix)]
        {
            use std::os::unix::fs::MetadataExt;
            if let (Ok(o), Ok(p)) = (std::fs::metadata(&out), std::fs::metadata(&parent))
                && o.dev() != p.dev()
            {
                return Err(refuse(
                    &out,
                    "--out is a mount point, which a scan cannot replace; give a folder inside it (e.g. --out /out/scan)",
                ));
            }
        }
        let lock = take_lock(&out, &parent, &name, false)?;
        // Holding the lock, any staging folder beside the target is a dead run's.
        let prefix = format!(".{name}.staging-");
        if let Ok(entries) = std::fs::read_dir(&parent) {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(&prefix) {
                    let _ = std::fs::remove_dir_all(e.path());
                }
            }
        }
        let staging = tempfile::Builder::new().prefix(&prefix).tempdir_in(&parent).map_err(werr(&parent))?;
        #[cfg(unix)]
        {
            // tempfile makes the folder private (0700); an output folder is an ordinary one.
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(staging.path(), std::fs::Permissions::from_mode(0o755))
                .map_err(werr(staging.path()))?;
        }
        let (tx, syncer) = spawn_syncer();
        staging_dirs().push((staging.path().to_path_buf(), tx));
        let set = OutputSet { target: out, staging: Some(staging), syncer: Some(syncer), _lock: lock };
        write_atomic(&set.dir().join(OUTPUT_MARKER), MARKER_FIRST_LINE.as_bytes())?;
        Ok(set)
    }

    /// Where the files go until [`OutputSet::commit`].
    pub fn dir(&self) -> &Path {
        self.staging.as_ref().expect("staging until commit").path()
    }

    /// The folder the outputs will be in.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Swap the finished folder in. A reader of the target sees the old set or the new
    /// one, never a mix. Dropping an `OutputSet` without committing removes the staging
    /// folder and leaves the target as it was.
    pub fn commit(mut self) -> Result<()> {
        // The marker lists what this set holds: the next run replaces those names and no
        // others (a user's file beside them is never taken for an output).
        let dir = self.dir().to_path_buf();
        let mut entries: Vec<(String, bool)> = std::fs::read_dir(&dir)
            .map_err(werr(&dir))?
            .flatten()
            .map(|e| (e.file_name().to_string_lossy().into_owned(), e.file_type().is_ok_and(|t| t.is_dir())))
            .filter(|(n, _)| n != OUTPUT_MARKER && n != "parts")
            .collect();
        entries.sort();
        write_atomic(&dir.join(OUTPUT_MARKER), marker_text(&entries).as_bytes())?;
        let staging = self.staging.take().expect("commit once").keep();
        unregister(&staging);
        let werr = werr(&self.target);
        // Every file first (the syncer ends once no writer can send it more), then the folders.
        if let Some(h) = self.syncer.take() {
            h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)).map_err(&werr)?;
        }
        sync_folders(&staging).map_err(&werr)?;
        if std::fs::symlink_metadata(&self.target).is_ok() {
            if exchange(&staging, &self.target).is_err() {
                // No atomic exchange here (not Linux, or a file system without it): move the
                // old folder aside, then the new one in.
                let aside = staging.with_extension("old");
                std::fs::rename(&self.target, &aside).map_err(&werr)?;
                std::fs::rename(&staging, &self.target).map_err(&werr)?;
                let _ = std::fs::remove_dir_all(&aside);
                return Ok(());
            }
            // `staging` now holds the old set.
            let _ = std::fs::remove_dir_all(&staging);
        } else {
            std::fs::rename(&staging, &self.target).map_err(&werr)?;
        }
        if let Some(p) = self.target.parent().filter(|p| !p.as_os_str().is_empty()) {
            let _ = File::open(p).and_then(|d| d.sync_all());
        }
        Ok(())
    }
}

fn unregister(staging: &Path) {
    staging_dirs().retain(|(s, _)| s != staging);
}

impl Drop for OutputSet {
    fn drop(&mut self) {
        if let Some(s) = &self.staging {
            unregister(s.path());
        }
    }
}

#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    let ca = CString::new(a.as_os_str().as_bytes())?;
    let cb = CString::new(b.as_os_str().as_bytes())?;
    // SAFETY: both are valid NUL-terminated paths; renameat2 only reads them.
    let r = unsafe { libc::renameat2(libc::AT_FDCWD, ca.as_ptr(), libc::AT_FDCWD, cb.as_ptr(), libc::RENAME_EXCHANGE) };
    if r == 0 { Ok(()) } else { Err(std::io::Error::last_os_error()) }
}

#[cfg(not(target_os = "linux"))]
fn exchange(_: &Path, _: &Path) -> std::io::Result<()> {
    Err(std::io::Error::from(std::io::ErrorKind::Unsupported))
}

/// SHA-256 of `bytes` as lowercase hex (the scan-file hash, parts and their manifests).
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}
