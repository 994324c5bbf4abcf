//! Crash-safe, exclusive publication of a job's result set, in a layout that
//! dataset readers (globs, pyarrow/polars/DuckDB/Spark directories) read as
//! one copy of each row.
//!
//! ```text
//! OUTDIR/
//!   intervals.parquet -> .trri/current/intervals.parquet.set   (the only names readers see)
//!   responses.parquet -> .trri/current/responses.parquet.set
//!   _config.json      -> .trri/current/_config.json.set        (trri.config, for SQL)
//!   _columns.csv      -> .trri/current/_columns.csv.set        (file, column, type, unit, description)
//!   .trri/                                                     (hidden from every reader)
//!     current -> sets/20261218T102227Z-host-3f9a01c2           (switched by one rename: atomic)
//!     sets/<id>/manifest.json, <name>.set ...                  (the current set; replaced ones for a grace period)
//!     staging/<id>/.owner, <name>.set ...                      (a running job's set; .owner locked while it runs)
//!     replaced/<id>                                            (when set <id> stopped being current)
//!     lock                                                     (held while a set is published)
//! ```
//!
//! Why this shape: DuckDB's and polars' `**` globs descend into `.` and `_`
//! folders, so no file under `OUTDIR` but the visible links may end in
//! `.parquet`; pyarrow and Spark skip `.`/`_` names, so `.trri/` and the
//! `_` files are invisible to their directory readers.
//!
//! A job writes into `staging/<id>` (its `.owner` file locked with `flock`,
//! which the kernel or the NFS lock manager releases when the process dies,
//! in whatever pid namespace; locked under `.<id>.new`, then renamed, so that
//! no other job's clean-up finds it unlocked), fsyncs, writes `manifest.json` last (rows,
//! bytes and CRC32 of each file, CRC32 of the configuration), then takes
//! `.trri/lock`, renames the directory to `sets/<id>` and points `current` at
//! it. Without `--overwrite`, `current` is created only where none exists, so
//! of two jobs racing into one new directory exactly one publishes and the
//! other is told. Killed at any moment, `OUTDIR` shows the previous complete
//! set or the new one, never a mix. A replaced set stays readable for
//! [`REPLACED_GRACE`] (readers open the set they verified), then a later
//! publication removes it. Clean-up touches only entries of `.trri/` with
//! the exact names this module makes, never through a link.

use std::fs::{File, OpenOptions};
use std::os::unix::fs::OpenOptionsExt;
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};

pub use crate::io::plumbing::column_writer::WrittenFile;
use crate::io::results::durable::{sync_dir, sync_files};
pub use crate::io::results::set_id::is_set_id;
use crate::io::results::set_id::{claim_name, claimed_set_id, new_set_id};
pub use crate::io::results::OPTIONAL_SET_FILES;
use crate::io::results::{OutputError, FORMAT_VERSION, INTERVALS_FILE, RESPONSES_FILE};

pub const MANIFEST_FILE: &str = "manifest.json";
/// `trri.config` as a JSON file of the set (`select * from read_json('OUTDIR/_config.json')`).
pub const CONFIG_FILE: &str = "_config.json";
/// Every column of both files with its type, unit and description (`select * from 'OUTDIR/_columns.csv'`).
pub const COLUMNS_FILE: &str = "_columns.csv";
/// The files of every set, by the names readers see.
pub const SET_FILES: [&str; 4] = [INTERVALS_FILE, RESPONSES_FILE, CONFIG_FILE, COLUMNS_FILE];
/// The hidden directory of an output directory.
pub const STORE: &str = ".trri";
/// What a set's files are stored as: their visible name and this (so that no glob matches them).
pub const STORED_SUFFIX: &str = ".set";
pub(super) const CURRENT: &str = "current";
const SETS: &str = "sets";
const STAGING: &str = "staging";
const REPLACED: &str = "replaced";
const LOCK: &str = "lock";
const OWNER: &str = ".owner";
/// How long a replaced set stays readable for the readers that opened it.
pub const REPLACED_GRACE: Duration = Duration::from_secs(600);
/// How long a job waits for another's publication to finish.
const LOCK_WAIT: Duration = Duration::from_secs(120);
/// A staging directory without an owner file this old is debris (a job killed between two system calls).
const OWNERLESS_AGE: Duration = Duration::from_secs(3600);

/// Claims a job makes before it gives up its staging directory to other
/// jobs' clean-up (each takes one only in a window of microseconds).
const CLAIM_ATTEMPTS: u32 = 4;

/// One file of a result set, as the manifest lists it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestFile {
    pub name: String,
    pub rows: u64,
    pub bytes: u64,
    /// CRC32 (IEEE) of the whole file, hexadecimal.
    pub crc32: String,
}

/// `manifest.json`: what a complete result set holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format_version: u32,
    pub engine: String,
    pub version: String,
    pub set_id: String,
    /// CRC32 of the `trri.config` JSON both files carry, hexadecimal.
    pub config_crc32: String,
    pub files: Vec<ManifestFile>,
}

fn out_err(path: &Path, msg: impl Into<String>) -> OutputError {
    OutputError::Path { path: path.to_path_buf(), msg: msg.into() }
}

/// The stored name of a set's file.
pub fn stored_name(name: &str) -> String {
    format!("{name}{STORED_SUFFIX}")
}

/// The name a user reads a set's file by: `OUTDIR/intervals.parquet` for
/// `OUTDIR/.trri/sets/<id>/intervals.parquet.set` (messages never name the
/// internal path); other paths as they are.
pub fn shown_path(path: &Path) -> PathBuf {
    let (Some(name), Some(set)) = (path.file_name().and_then(|n| n.to_str()), path.parent()) else { return path.to_path_buf() };
    let (Some(visible), Some(sets)) = (name.strip_suffix(STORED_SUFFIX), set.parent()) else { return path.to_path_buf() };
    match (sets.parent(), set.file_name().and_then(|n| n.to_str())) {
        (Some(store), Some(id)) if sets.ends_with(SETS) && store.ends_with(STORE) && is_set_id(id) => {
            let Some(root) = store.parent() else { return path.to_path_buf() };
            let given = SPELLINGS.lock().ok().and_then(|s| s.iter().find(|(r, _)| r == root).map(|(_, g)| g.clone()));
            given.unwrap_or_else(|| root.to_path_buf()).join(visible)
        }
        _ => path.to_path_buf(),
    }
}

/// How the user spelled the output directories this process opened, by
/// their canonical paths (so that [`shown_path`] names `out/`, not `/tmp/x/out/`).
static SPELLINGS: std::sync::Mutex<Vec<(PathBuf, PathBuf)>> = std::sync::Mutex::new(Vec::new());

pub(super) fn remember_spelling(given: &Path) {
    if let (Ok(real), Ok(mut s)) = (std::fs::canonicalize(given), SPELLINGS.lock()) {
        if !s.iter().any(|(r, _)| *r == real) && s.len() < 64 {
            s.push((real, given.to_path_buf()));
        }
    }
}

/// Whether the set holding `path` is gone (replaced by a newer job and removed after its grace period).
pub fn set_was_removed(path: &Path) -> bool {
    shown_path(path) != path && path.parent().is_some_and(|d| !d.exists())
}

/// `flock` on an open file, exclusive; `Ok(false)` where another process holds it.
fn try_lock(f: &File) -> std::io::Result<bool> {
    // SAFETY: flock on a descriptor this File owns.
    if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0 {
        return Ok(true);
    }
    let e = std::io::Error::last_os_error();
    if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
        Ok(false)
    } else {
        Err(e)
    }
}

/// Opens a file for locking: never through a link.
fn open_lock_file(path: &Path, create: bool) -> std::io::Result<File> {
    OpenOptions::new().read(true).write(true).create(create).custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC).open(path)
}

/// The output directory's publication lock, held until dropped.
struct PublishLock(#[allow(dead_code)] File);

impl PublishLock {
    fn acquire(store: &Path) -> Result<Self, OutputError> {
        let path = store.join(LOCK);
        let f = open_lock_file(&path, true).map_err(|e| out_err(&path, format!("cannot open the publication lock: {e}")))?;
        let start = std::time::Instant::now();
        loop {
            match try_lock(&f) {
                Ok(true) => return Ok(PublishLock(f)),
                Ok(false) if start.elapsed() < LOCK_WAIT => std::thread::sleep(Duration::from_millis(20)),
                Ok(false) => {
                    return Err(out_err(
                        &path,
                        format!(
                            "another job has held the publication lock for {} s; is it hung? (nothing was written)",
                            LOCK_WAIT.as_secs()
                        ),
                    ))
                }
                Err(e) => {
                    return Err(out_err(&path, format!("cannot take the publication lock: {e} (does this file system support locks?)")))
                }
            }
        }
    }
}

/// A finished file of a set: its name, rows (for the manifest) and what was written.
#[derive(Debug, Clone, Copy)]
pub struct SetFile {
    pub name: &'static str,
    pub rows: u64,
    pub written: WrittenFile,
}

/// The set `current` points at, by name.
fn current_set(store: &Path) -> Option<String> {
    let target = std::fs::read_link(store.join(CURRENT)).ok()?;
    Some(target.file_name()?.to_string_lossy().into_owned())
}

/// A real directory (not a link to one).
pub(super) fn is_real_dir(p: &Path) -> bool {
    p.symlink_metadata().is_ok_and(|m| m.is_dir())
}

/// Whether `root` holds a result of the layout before format_version 5 (`current`, `sets/`, `manifest.json` at the top).
pub fn has_previous_layout(root: &Path) -> bool {
    root.join(CURRENT).symlink_metadata().is_ok_and(|m| m.file_type().is_symlink()) && root.join(MANIFEST_FILE).symlink_metadata().is_ok()
}

pub(super) fn previous_layout_msg() -> String {
    "holds a result of the layout before format_version 5 (`current`, `sets/` and `manifest.json` at the top, which dataset globs \
     read two or three times); this trri does not read or replace it: rerun `trri run` into a new directory (the inputs and \
     settings are in the old files' trri.config), then remove the old directory"
        .into()
}

/// Whether `root` holds a published result already.
pub fn has_result(root: &Path) -> bool {
    root.join(STORE).join(CURRENT).symlink_metadata().is_ok() || has_previous_layout(root)
}

/// Checks that `root` may receive a result: a new or empty directory, or one holding a trri result set.
fn check_root(root: &Path, overwrite: bool) -> Result<(), OutputError> {
    let Ok(meta) = std::fs::metadata(root) else { return Ok(()) };
    if !meta.is_dir() {
        return Err(out_err(root, "exists and is not a directory; `trri run -o` names a directory"));
    }
    let store = root.join(STORE);
    if store.symlink_metadata().is_ok() {
        // Never clean up through a link: the store and its folders must be real directories.
        for p in [store.clone(), store.join(SETS), store.join(STAGING), store.join(REPLACED)] {
            if p.symlink_metadata().is_ok_and(|m| !m.is_dir()) {
                return Err(out_err(&p, "is not a directory trri made (a link or a file); trri keeps its sets there: remove it, or give another output directory"));
            }
        }
    } else if has_previous_layout(root) {
        return Err(out_err(root, previous_layout_msg()));
    } else {
        let entries = std::fs::read_dir(root).map_err(|e| out_err(root, format!("cannot read the output directory: {e}")))?;
        // A store that appeared since the look above is another job's of this
        // directory, racing this one (publication decides between them), not foreign content.
        if let Some(e) = entries.flatten().find(|e| e.file_name() != STORE) {
            return Err(out_err(
                root,
                format!(
                    "is not empty (it holds '{}') and holds no trri result set; give a new or empty directory, so that readers of it see the result only (nothing was written)",
                    crate::io::printable(&e.file_name().to_string_lossy())
                ),
            ));
        }
    }
    if has_result(root) && !overwrite {
        return Err(out_err(root, "holds a result already; pass --overwrite to replace it (nothing was written)"));
    }
    Ok(())
}

fn older_than(p: &Path, age: Duration) -> bool {
    p.symlink_metadata().and_then(|m| m.modified()).ok().and_then(|t| t.elapsed().ok()).is_some_and(|e| e >= age)
}

/// Removes the staging directories of jobs that no longer run (their owner
/// lock is free) from `.trri/staging`; returns how many.
fn remove_dead_staging(store: &Path, own: Option<&str>) -> usize {
    let mut removed = 0;
    let Ok(entries) = std::fs::read_dir(store.join(STAGING)) else { return 0 };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let path = e.path();
        // A claim (`Staging::open`) is judged as a staging directory is: by
        // its owner's lock, by its age where it has no owner file yet. A live
        // job whose claim this takes, between creating its owner file and
        // locking it, claims again under a new id.
        if !(is_set_id(&name) || claimed_set_id(&name).is_some()) || Some(name.as_str()) == own || !is_real_dir(&path) {
            continue;
        }
        let dead = match open_lock_file(&path.join(OWNER), false) {
            Ok(f) => try_lock(&f).unwrap_or(false),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => older_than(&path, OWNERLESS_AGE),
            Err(_) => false,
        };
        if dead && std::fs::remove_dir_all(&path).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// Under the publication lock: removes sets that are not current and were
/// either never made current (a publication killed half-way) or replaced
/// longer than the grace period ago, with their markers and stray link files.
fn remove_old_sets(store: &Path, grace: Duration) -> usize {
    let mut removed = 0;
    let current = current_set(store);
    let sets = store.join(SETS);
    let replaced = store.join(REPLACED);
    if let Ok(entries) = std::fs::read_dir(&sets) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if !is_set_id(&name) || Some(&name) == current.as_ref() || !is_real_dir(&e.path()) {
                continue;
            }
            let marker = replaced.join(&name);
            let due = if marker.symlink_metadata().is_ok() { older_than(&marker, grace) } else { true };
            if due && std::fs::remove_dir_all(e.path()).is_ok() {
                let _ = std::fs::remove_file(&marker);
                removed += 1;
            }
        }
    }
    if let Ok(entries) = std::fs::read_dir(&replaced) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if is_set_id(&name) && !is_real_dir(&sets.join(&name)) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    if let Ok(entries) = std::fs::read_dir(store) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.strip_prefix("link-").and_then(|n| n.strip_suffix(".tmp")).is_some_and(is_set_id) {
                let _ = std::fs::remove_file(e.path());
                removed += 1;
            }
        }
    }
    removed
}

fn grace() -> Duration {
    // Tests shorten it; users have no reason to.
    std::env::var("TRRI_REPLACED_GRACE_S").ok().and_then(|s| s.parse().ok()).map_or(REPLACED_GRACE, Duration::from_secs)
}

/// A result set being written: `.trri/staging/<id>` until [`Staging::publish`].
pub struct Staging {
    root: PathBuf,
    dir: PathBuf,
    set_id: String,
    /// Directories this job created (removed again, if empty, when it fails).
    created: Vec<PathBuf>,
    /// Locked for the job's life: what tells other jobs this staging is alive.
    _owner: File,
    published: bool,
    /// Leftovers of earlier jobs removed when the directory was opened.
    pub stale_removed: usize,
}

impl Staging {
    /// Checks that `root` may receive a result, removes dead jobs' staging
    /// directories, and creates this job's.
    pub fn open(root: &Path, overwrite: bool) -> Result<Self, OutputError> {
        check_root(root, overwrite)?;
        let store = root.join(STORE);
        let mut created = Vec::new();
        for dir in [root.to_path_buf(), store.clone(), store.join(STAGING), store.join(SETS)] {
            if !dir.exists() {
                std::fs::create_dir_all(&dir).map_err(|e| out_err(&dir, format!("cannot create the output directory: {e}")))?;
                created.push(dir);
            }
        }
        let stale_removed = remove_dead_staging(&store, None);
        // Claimed under `.<id>.new`, its owner locked, then renamed into
        // place: under a set id, a staging directory's lock is always held.
        // Another job's clean-up may take a claim between its owner file's
        // creation and its lock (two jobs racing into one new directory);
        // this job then claims again under a new id.
        let mut attempt = 1;
        loop {
            let set_id = new_set_id();
            let dir = store.join(STAGING).join(&set_id);
            let claim = store.join(STAGING).join(claim_name(&set_id));
            std::fs::create_dir(&claim).map_err(|e| out_err(root, format!("cannot write in the output directory: {e}")))?;
            let owner = open_lock_file(&claim.join(OWNER), true)
                .and_then(|f| {
                    if try_lock(&f)? {
                        Ok(f)
                    } else {
                        Err(std::io::Error::new(std::io::ErrorKind::WouldBlock, "locked by another process"))
                    }
                })
                .and_then(|f| std::fs::rename(&claim, &dir).map(|_| f));
            match owner {
                Ok(owner) => {
                    return Ok(Staging { root: root.to_path_buf(), dir, set_id, created, _owner: owner, published: false, stale_removed })
                }
                // Taken by another job's clean-up: its lock held, or the claim already gone.
                Err(e) if attempt < CLAIM_ATTEMPTS && matches!(e.kind(), std::io::ErrorKind::NotFound | std::io::ErrorKind::WouldBlock) => {
                    let _ = std::fs::remove_dir_all(&claim);
                    attempt += 1;
                }
                Err(e) => {
                    let _ = std::fs::remove_dir_all(&claim);
                    return Err(out_err(
                        root,
                        format!("cannot lock this job's staging directory: {e} (does this file system support locks?)"),
                    ));
                }
            }
        }
    }

    /// Where a file of the set is written while the job runs (its stored name).
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(stored_name(name))
    }

    /// Writes `_config.json`, `_columns.csv` and the manifest of the
    /// finished Parquet files, then makes the set current; returns the
    /// published paths (`OUTDIR/<name>`). Each file's CRC32 in the manifest
    /// is of the bytes as they were written (the writers take it as they go).
    pub fn publish(mut self, files: &[SetFile], config_json: &str, overwrite: bool) -> Result<Vec<PathBuf>, OutputError> {
        let config = format!("{config_json}\n");
        let columns = columns_csv(&files.iter().map(|f| (f.name, self.path(f.name))).collect::<Vec<_>>())?;
        let mut all = files.to_vec();
        for (name, rows, text) in [(CONFIG_FILE, 1, config.as_bytes()), (COLUMNS_FILE, 0, columns.as_bytes())] {
            let p = self.path(name);
            std::fs::write(&p, text).map_err(|e| out_err(&p, format!("cannot write: {e}")))?;
            all.push(SetFile { name, rows, written: WrittenFile { crc32: crc32fast::hash(text), bytes: text.len() as u64 } });
        }
        // Every file durable before the manifest names it.
        let paths: Vec<PathBuf> = all.iter().map(|f| self.path(f.name)).collect();
        sync_files(&paths)?;
        let listed: Vec<ManifestFile> = all
            .iter()
            .map(|f| {
                let WrittenFile { crc32, bytes } = f.written;
                ManifestFile { name: f.name.to_string(), rows: f.rows, bytes, crc32: format!("{crc32:08x}") }
            })
            .collect();
        let manifest = Manifest {
            format_version: FORMAT_VERSION,
            engine: "trri".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            set_id: self.set_id.clone(),
            config_crc32: format!("{:08x}", crc32fast::hash(config_json.as_bytes())),
            files: listed,
        };
        let mpath = self.dir.join(MANIFEST_FILE);
        let text = serde_json::to_string_pretty(&manifest).map_err(|e| out_err(&mpath, e.to_string()))?;
        std::fs::write(&mpath, text + "\n")
            .and_then(|_| File::open(&mpath)?.sync_all())
            .map_err(|e| out_err(&mpath, format!("cannot write: {e}")))?;
        sync_dir(&self.dir)?;

        let store = self.root.join(STORE);
        let _lock = PublishLock::acquire(&store)?;
        if !overwrite && has_result(&self.root) {
            return Err(out_err(&self.root, "a result appeared while the job ran; pass --overwrite to replace it (nothing was written)"));
        }
        // The set is complete once its directory has its final name.
        let sets = store.join(SETS);
        let complete = sets.join(&self.set_id);
        std::fs::rename(&self.dir, &complete).map_err(|e| out_err(&self.root, format!("cannot move the result set into place: {e}")))?;
        self.dir = complete;
        let _ = std::fs::remove_file(self.dir.join(OWNER));
        sync_dir(&sets)?;
        // It is current once `current` points at it: one rename (or, where
        // nothing may be replaced, one exclusive create).
        let previous = current_set(&store);
        let target = Path::new(SETS).join(&self.set_id);
        if overwrite {
            replace_link(&store, &store.join(CURRENT), &target, &self.set_id)?;
        } else {
            std::os::unix::fs::symlink(&target, store.join(CURRENT)).map_err(|e| {
                if e.kind() == std::io::ErrorKind::AlreadyExists {
                    out_err(&self.root, "a result appeared while the job ran; pass --overwrite to replace it (nothing was written)")
                } else {
                    out_err(&self.root, format!("cannot make the result set current: {e}"))
                }
            })?;
        }
        self.published = true;
        sync_dir(&store)?;
        if let Some(prev) = previous.filter(|p| *p != self.set_id) {
            let replaced = store.join(REPLACED);
            let _ = std::fs::create_dir_all(&replaced);
            let _ = File::create(replaced.join(prev));
        }
        // Stable names for readers (made once; `current` does the switching).
        // An optional file this set lacks loses its link (only the link trri
        // made), so that no reader meets a previous set's file or a dangling name.
        let present: Vec<&str> = files.iter().map(|f| f.name).collect();
        for name in OPTIONAL_SET_FILES.iter().filter(|n| !present.contains(n)) {
            let (link, ours) = (self.root.join(name), Path::new(STORE).join(CURRENT).join(stored_name(name)));
            if std::fs::read_link(&link).ok().as_deref() == Some(ours.as_path()) {
                let _ = std::fs::remove_file(&link);
            }
        }
        let mut out = Vec::new();
        for name in present.iter().copied().chain([CONFIG_FILE, COLUMNS_FILE]) {
            let link = self.root.join(name);
            let target = Path::new(STORE).join(CURRENT).join(stored_name(name));
            if std::fs::read_link(&link).ok().as_deref() != Some(target.as_path()) {
                if link.symlink_metadata().is_ok_and(|m| !m.file_type().is_symlink()) {
                    return Err(out_err(&link, "is not the link trri made (a file put there by hand?): move it away, then rerun"));
                }
                replace_link(&store, &link, &target, &self.set_id)?;
            }
            out.push(link);
        }
        sync_dir(&self.root)?;
        remove_old_sets(&store, grace());
        Ok(out.into_iter().take(files.len()).collect())
    }
}

impl Drop for Staging {
    /// A job that did not publish leaves nothing behind, not even the directories it created.
    fn drop(&mut self) {
        if !self.published {
            let _ = std::fs::remove_dir_all(&self.dir);
            for dir in self.created.iter().rev() {
                if dir.ends_with(STORE) && !dir.join(SETS).exists() && !dir.join(STAGING).exists() {
                    let _ = std::fs::remove_file(dir.join(LOCK));
                }
                let _ = std::fs::remove_dir(dir);
            }
        }
    }
}

/// Points `link` at `target` by renaming a new link over it (atomic); the
/// new link is made in `.trri/` under a name [`remove_old_sets`] knows.
fn replace_link(store: &Path, link: &Path, target: &Path, set_id: &str) -> Result<(), OutputError> {
    let tmp = store.join(format!("link-{set_id}.tmp"));
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp).map_err(|e| out_err(link, format!("cannot create a link: {e}")))?;
    std::fs::rename(&tmp, link).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        out_err(link, format!("cannot replace: {e}"))
    })
}

/// `_columns.csv`: one row per column of each Parquet file, from the files'
/// own schemas (the `unit` and `description` field metadata).
fn columns_csv(files: &[(&str, PathBuf)]) -> Result<String, OutputError> {
    let quote = |s: &str| if s.contains([',', '"', '\n']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_string() };
    let mut text = String::from("file,column,type,unit,description\n");
    for (name, path) in files {
        let builder = crate::io::plumbing::checked::open_builder(path).map_err(|e| out_err(path, e.to_string()))?;
        for f in builder.schema().fields() {
            let m = f.metadata();
            let ty = match f.data_type() {
                arrow_schema::DataType::Dictionary(_, v) => v.to_string(),
                t => t.to_string(),
            };
            let unit = m.get("unit").map_or("", String::as_str);
            let description = m.get("description").map_or("carried through from the inputs", String::as_str);
            text += &format!("{},{},{},{},{}\n", quote(name), quote(f.name()), quote(&ty), quote(unit), quote(description));
        }
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regressions: two jobs racing into one new directory both failed (in
    /// CI under load: one's clean-up removed the other's directory); and a
    /// job killed while it claimed its directory left the claim for an hour
    /// (the kill -9 test, once). A claim with an unlocked owner file is
    /// removed, one without an owner file left alone while young, and a
    /// job's directory appears under its set id with its owner locked.
    #[test]
    fn a_claim_is_judged_by_its_owners_lock_and_an_ownerless_young_one_left_alone() {
        let store = std::env::temp_dir().join(format!("trri-claim-{}", std::process::id())).join(STORE);
        let _ = std::fs::remove_dir_all(&store);
        let staging = store.join(STAGING);
        let (dead_claim, young_claim, dead) =
            (staging.join(claim_name(&new_set_id())), staging.join(claim_name(&new_set_id())), staging.join(new_set_id()));
        for d in [&dead_claim, &young_claim, &dead] {
            std::fs::create_dir_all(d).unwrap();
        }
        for d in [&dead_claim, &dead] {
            std::fs::write(d.join(OWNER), b"").unwrap();
        }
        assert_eq!(remove_dead_staging(&store, None), 2);
        assert!(!dead_claim.exists() && !dead.exists(), "unlocked owners: removed");
        assert!(young_claim.exists(), "a young claim with no owner file yet is kept");
        let root = store.parent().unwrap();
        let live = Staging::open(root, false).unwrap();
        assert!(live.dir.join(OWNER).exists() && is_set_id(&live.set_id), "claimed, then renamed into place");
        assert_eq!(remove_dead_staging(&store, None), 0, "a live job's staging is kept");
        drop(live);
        std::fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn set_ids_are_recognised_exactly() {
        let id = new_set_id();
        assert!(is_set_id(&id), "{id}");
        assert_ne!(id, new_set_id(), "two ids in one second differ by their random part");
        for not in
            ["photos-2019", "20261218T102227Z-4242", "thesis.4242.tmp", "20261218T102227Z-host-3F9A01C2", "20261218T102227Z--3f9a01c2"]
        {
            assert!(!is_set_id(not), "{not}");
        }
        assert!(is_set_id("20261218T102227Z-node-7.lab-3f9a01c2"));
    }
}
