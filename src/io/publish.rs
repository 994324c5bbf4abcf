//! Crash-safe publication of a job's result set.
//!
//! A result directory holds complete sets only, and switches from one to the
//! next in a single atomic step:
//!
//! ```text
//! OUTDIR/
//!   intervals.parquet -> current/intervals.parquet     (stable names for readers)
//!   responses.parquet -> current/responses.parquet
//!   manifest.json     -> current/manifest.json
//!   current -> sets/20261214T190512Z-4242               (replaced by rename: atomic)
//!   sets/20261214T190512Z-4242/{intervals,responses}.parquet, manifest.json
//! ```
//!
//! A job writes into `sets/.<id>.partial`, fsyncs, writes `manifest.json`
//! last (rows, bytes and CRC32 of each file, CRC32 of the configuration), renames the
//! directory to `sets/<id>` and then points `current` at it by renaming a new
//! link over the old one. Killed at any moment, `OUTDIR` shows either the
//! previous complete set or the new one, never a mix; what a killed job left
//! (a partial directory, or a set it could not yet make current) is removed
//! by the next job into that directory once its process is gone.
//!
//! A reader checks [`verify`]: the manifest is there and of a known
//! `format_version`, and each file has the rows, bytes and CRC32 it lists
//! and carries the configuration the manifest hashes.

use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::results::{OutputError, CONFIG_KEY, FORMAT_VERSION, INTERVALS_FILE, RESPONSES_FILE};
use super::InputError;

pub const MANIFEST_FILE: &str = "manifest.json";
const CURRENT: &str = "current";
const SETS: &str = "sets";
const PARTIAL_SUFFIX: &str = ".partial";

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

/// Whether a process of this id is running (a signal 0 probe; EPERM means it exists).
fn process_alive(pid: u32) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else { return false };
    // SAFETY: kill with signal 0 only checks that the process exists.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// The process id at the end of a set or partial name (`…-<pid>`).
fn pid_of(name: &str) -> Option<u32> {
    name.trim_end_matches(PARTIAL_SUFFIX).rsplit('-').next()?.parse().ok()
}

/// A set id: the UTC time and the process id, `20261214T190512Z-4242`.
fn new_set_id() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z-{}", rem / 3600, rem % 3600 / 60, rem % 60, std::process::id())
}

/// CRC32 and length of a file.
pub fn file_crc32(path: &Path) -> std::io::Result<(u32, u64)> {
    let mut f = File::open(path)?;
    let mut h = crc32fast::Hasher::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut n = 0u64;
    loop {
        let k = f.read(&mut buf)?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
        n += k as u64;
    }
    Ok((h.finalize(), n))
}

/// The set `current` points at, by name.
fn current_set(root: &Path) -> Option<String> {
    let target = std::fs::read_link(root.join(CURRENT)).ok()?;
    Some(target.file_name()?.to_string_lossy().into_owned())
}

/// Whether `root` holds a result already (a current set, or result files of the older, unversioned layout).
pub fn has_result(root: &Path) -> bool {
    root.join(CURRENT).symlink_metadata().is_ok()
        || [INTERVALS_FILE, RESPONSES_FILE].iter().any(|n| root.join(n).symlink_metadata().is_ok())
}

/// Removes what jobs that no longer run left in `root`: partial sets, sets
/// that never became current, and temporary files of the older layout.
/// Returns how many entries were removed.
pub fn remove_stale(root: &Path) -> usize {
    let mut removed = 0;
    let current = current_set(root);
    if let Ok(entries) = std::fs::read_dir(root.join(SETS)) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if Some(&name) == current.as_ref() {
                continue;
            }
            if pid_of(&name).is_some_and(|pid| !process_alive(pid)) && std::fs::remove_dir_all(e.path()).is_ok() {
                removed += 1;
            }
        }
    }
    // `.intervals.parquet.<pid>.tmp` and `current.<pid>.tmp` links of killed jobs.
    if let Ok(entries) = std::fs::read_dir(root) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(stem) = name.strip_suffix(".tmp") else { continue };
            let pid = stem.rsplit('.').next().and_then(|p| p.parse::<u32>().ok());
            if pid.is_some_and(|p| !process_alive(p)) && std::fs::remove_file(e.path()).is_ok() {
                removed += 1;
            }
        }
    }
    removed
}

/// A result set being written: `sets/.<id>.partial` until [`Staging::publish`].
pub struct Staging {
    root: PathBuf,
    dir: PathBuf,
    set_id: String,
    /// Directories this job created (removed again, if empty, when it fails).
    created: Vec<PathBuf>,
    published: bool,
    /// Leftovers of earlier jobs removed when the directory was opened.
    pub stale_removed: usize,
}

impl Staging {
    /// Checks that `root` may receive a result, removes stale leftovers, and
    /// creates the partial set directory.
    pub fn open(root: &Path, overwrite: bool) -> Result<Self, OutputError> {
        if root.exists() && !root.is_dir() {
            return Err(out_err(root, "exists and is not a directory; `trri run -o` names a directory"));
        }
        if has_result(root) && !overwrite {
            return Err(out_err(root, "holds a result already; pass --overwrite to replace it (nothing was written)"));
        }
        let mut created = Vec::new();
        for dir in [root.to_path_buf(), root.join(SETS)] {
            if !dir.exists() {
                std::fs::create_dir_all(&dir).map_err(|e| out_err(&dir, format!("cannot create the output directory: {e}")))?;
                created.push(dir);
            }
        }
        let stale_removed = remove_stale(root);
        let set_id = new_set_id();
        let dir = root.join(SETS).join(format!(".{set_id}{PARTIAL_SUFFIX}"));
        std::fs::create_dir(&dir).map_err(|e| out_err(&dir, format!("cannot write in the output directory: {e}")))?;
        Ok(Staging { root: root.to_path_buf(), dir, set_id, created, published: false, stale_removed })
    }

    /// Where a file of the set is written while the job runs.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Writes the manifest of the finished files, makes the set complete and
    /// then current; returns the published paths (`OUTDIR/<name>`).
    pub fn publish(mut self, files: &[(&str, u64)], config_json: &str, overwrite: bool) -> Result<Vec<PathBuf>, OutputError> {
        if !overwrite && has_result(&self.root) {
            return Err(out_err(&self.root, "a result appeared while the job ran; pass --overwrite to replace it (nothing was written)"));
        }
        let mut listed = Vec::new();
        for (name, rows) in files {
            let p = self.dir.join(name);
            File::open(&p).and_then(|f| f.sync_all()).map_err(|e| out_err(&p, format!("cannot flush to disk: {e}")))?;
            let (crc, bytes) = file_crc32(&p).map_err(|e| out_err(&p, format!("cannot read back: {e}")))?;
            listed.push(ManifestFile { name: name.to_string(), rows: *rows, bytes, crc32: format!("{crc:08x}") });
        }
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
        // The set is complete once its directory has its final name.
        let sets = self.root.join(SETS);
        let complete = sets.join(&self.set_id);
        std::fs::rename(&self.dir, &complete).map_err(|e| out_err(&complete, format!("cannot move the result set into place: {e}")))?;
        self.dir = complete;
        sync_dir(&sets)?;
        // It is current once `current` points at it: one rename.
        let previous = current_set(&self.root);
        replace_link(&self.root, CURRENT, &Path::new(SETS).join(&self.set_id))?;
        self.published = true;
        // Stable names for readers (made once; `current` does the switching).
        let mut out = Vec::new();
        for name in files.iter().map(|(n, _)| *n).chain([MANIFEST_FILE]) {
            let link = self.root.join(name);
            let target = Path::new(CURRENT).join(name);
            if std::fs::read_link(&link).ok().as_deref() != Some(target.as_path()) {
                replace_link(&self.root, name, &target)?;
            }
            out.push(link);
        }
        sync_dir(&self.root)?;
        if let Some(prev) = previous.filter(|p| *p != self.set_id) {
            let _ = std::fs::remove_dir_all(sets.join(prev));
        }
        Ok(out)
    }
}

impl Drop for Staging {
    /// A job that did not publish leaves nothing behind, not even the directories it created.
    fn drop(&mut self) {
        if !self.published {
            let _ = std::fs::remove_dir_all(&self.dir);
            for dir in self.created.iter().rev() {
                let _ = std::fs::remove_dir(dir);
            }
        }
    }
}

fn sync_dir(dir: &Path) -> Result<(), OutputError> {
    File::open(dir).and_then(|d| d.sync_all()).map_err(|e| out_err(dir, format!("cannot flush the directory to disk: {e}")))
}

/// Points `root/name` at `target` by renaming a new link over it (atomic).
fn replace_link(root: &Path, name: &str, target: &Path) -> Result<(), OutputError> {
    let link = root.join(name);
    let tmp = root.join(format!(".{name}.{}.tmp", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp).map_err(|e| out_err(&tmp, format!("cannot create a link: {e}")))?;
    std::fs::rename(&tmp, &link).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        out_err(&link, format!("cannot replace: {e}"))
    })
}

/// What [`verify`] found.
#[derive(Debug, Clone)]
pub struct Verified {
    pub manifest: Manifest,
    /// The set's directory (where the manifest and files are).
    pub dir: PathBuf,
}

/// Checks a result set, given its directory (`OUTDIR`, a set directory) or
/// one of its files: `Ok(None)` when there is no manifest beside the file
/// (a copied file, or the older layout: nothing to check against).
pub fn verify(path: &Path) -> Result<Option<Verified>, InputError> {
    let real = std::fs::canonicalize(path).map_err(|e| InputError::file(path, format!("cannot open: {e}")))?;
    let (dir, only) = if real.is_dir() {
        // OUTDIR: its current set.
        (std::fs::canonicalize(real.join(CURRENT)).unwrap_or(real.clone()), None)
    } else {
        (real.parent().map(Path::to_path_buf).unwrap_or_default(), real.file_name().map(|n| n.to_string_lossy().into_owned()))
    };
    let mpath = dir.join(MANIFEST_FILE);
    let text = match std::fs::read_to_string(&mpath) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            if real.is_dir() {
                return Err(InputError::file(
                    path,
                    "holds no result set (no manifest.json): not a `trri run` output directory, or its job did not finish",
                ));
            }
            return Ok(None);
        }
        Err(e) => return Err(InputError::file(&mpath, format!("cannot read: {e}"))),
    };
    let manifest: Manifest = serde_json::from_str(&text)
        .map_err(|e| InputError::file(&mpath, format!("not a valid result manifest ({e}): the set is damaged")))?;
    if manifest.format_version != FORMAT_VERSION {
        return Err(InputError::file(
            &mpath,
            format!(
                "result format_version {} is not the {FORMAT_VERSION} this trri reads; use the trri that wrote it",
                manifest.format_version
            ),
        ));
    }
    let mut config: Option<String> = None;
    for f in manifest.files.iter().filter(|f| only.as_ref().is_none_or(|o| *o == f.name)) {
        let p = dir.join(&f.name);
        let damaged = |what: String| {
            InputError::file(
                &p,
                format!("{what}: the file was changed or damaged after the job wrote it (rerun the job, or restore the set)"),
            )
        };
        let (crc, bytes) = file_crc32(&p).map_err(|e| InputError::file(&p, format!("listed in the manifest but cannot be read: {e}")))?;
        if bytes != f.bytes || format!("{crc:08x}") != f.crc32 {
            return Err(damaged(format!("{bytes} bytes with CRC32 {crc:08x}, but the manifest lists {} bytes with {}", f.bytes, f.crc32)));
        }
        let builder = super::inventory::open_builder(&p)?;
        let rows = builder.metadata().file_metadata().num_rows().max(0) as u64;
        if rows != f.rows {
            return Err(damaged(format!("{rows} rows, but the manifest lists {}", f.rows)));
        }
        let kv = builder.metadata().file_metadata().key_value_metadata();
        let cfg = kv.and_then(|kv| kv.iter().find(|e| e.key == CONFIG_KEY)).and_then(|e| e.value.clone()).unwrap_or_default();
        if format!("{:08x}", crc32fast::hash(cfg.as_bytes())) != manifest.config_crc32 {
            return Err(damaged("its trri.config is not the configuration the manifest was written for".into()));
        }
        if config.as_ref().is_some_and(|c| *c != cfg) {
            return Err(damaged("its trri.config differs from the other file's: the two files come from different jobs".into()));
        }
        config = Some(cfg);
    }
    if only.as_ref().is_some_and(|o| !manifest.files.iter().any(|f| f.name == *o) && o != MANIFEST_FILE) {
        return Ok(None);
    }
    Ok(Some(Verified { manifest, dir }))
}
