//! Reading a published set back safely: its manifest checked against the
//! files (names, sizes, CRC32s), so that a reader never takes a damaged,
//! foreign or half-replaced set for a result.

use std::path::{Path, PathBuf};

use super::publish::*;
use crate::io::results::{CONFIG_KEY, FORMAT_VERSION};
use crate::io::InputError;

/// What [`verify`] found.
#[derive(Debug, Clone)]
pub struct Verified {
    pub manifest: Manifest,
    /// The set's directory (where the manifest and stored files are).
    pub dir: PathBuf,
}

impl Verified {
    /// The stored file of the set named `name` (`intervals.parquet`, ...).
    pub fn file(&self, name: &str) -> PathBuf {
        self.dir.join(stored_name(name))
    }
}

/// Checks a result set, given its output directory, a set directory or one
/// of its files: `Ok(None)` when there is no manifest beside the file (a
/// copied file: nothing to check against). Errors name the path the user gave.
pub fn verify(path: &Path) -> Result<Option<Verified>, InputError> {
    let real = std::fs::canonicalize(path).map_err(|e| InputError::file(path, format!("cannot open: {e}")))?;
    if real.is_dir() {
        remember_spelling(path);
    }
    let (dir, only) = if real.is_dir() {
        if is_real_dir(&real.join(STORE)) {
            let cur = real.join(STORE).join(CURRENT);
            let dir = std::fs::canonicalize(&cur)
                .map_err(|_| InputError::file(path, "holds no published result set yet: its first job has not finished, or was stopped"))?;
            (dir, None)
        } else if real.join(MANIFEST_FILE).is_file() && !has_previous_layout(&real) {
            (real.clone(), None)
        } else if has_previous_layout(&real) {
            return Err(InputError::file(path, previous_layout_msg()));
        } else {
            return Err(InputError::file(path, "holds no result set: not a `trri run` output directory, or its job did not finish"));
        }
    } else {
        let name = real.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let visible = name.strip_suffix(STORED_SUFFIX).map(str::to_string).unwrap_or(name);
        (real.parent().map(Path::to_path_buf).unwrap_or_default(), Some(visible))
    };
    // What messages call a file: under the path the user gave, never the internal set path.
    let shown = |name: &str| if only.is_some() { path.to_path_buf() } else { path.join(name) };
    let mpath = dir.join(MANIFEST_FILE);
    let text = match std::fs::read_to_string(&mpath) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound && only.is_some() => return Ok(None),
        Err(e) => return Err(InputError::file(path, format!("cannot read the result set's manifest: {e}"))),
    };
    let manifest: Manifest = serde_json::from_str(&text)
        .map_err(|e| InputError::file(path, format!("the result set's manifest is not valid ({e}): the set is damaged")))?;
    if manifest.format_version != FORMAT_VERSION {
        return Err(InputError::file(
            path,
            format!(
                "result format_version {} is not the {FORMAT_VERSION} this trri reads; {}",
                manifest.format_version,
                if manifest.format_version > FORMAT_VERSION { "use a newer trri" } else { "rerun `trri run` with this version" }
            ),
        ));
    }
    check_listing(path, &dir, &manifest)?;
    if only.as_ref().is_some_and(|o| !SET_FILES.contains(&o.as_str()) && !OPTIONAL_SET_FILES.contains(&o.as_str())) {
        return Ok(None);
    }
    let mut config: Option<String> = None;
    for f in manifest.files.iter().filter(|f| only.as_ref().is_none_or(|o| *o == f.name)) {
        let p = dir.join(stored_name(&f.name));
        let damaged = |what: String| {
            InputError::file(
                &shown(&f.name),
                format!("{what}: the file was changed or damaged after the job wrote it (rerun the job, or restore the set)"),
            )
        };
        let (crc, bytes) = file_crc32(&p).map_err(|e| {
            crate::io::too_many_open_files(&shown(&f.name), &e.to_string())
                .unwrap_or_else(|| damaged(format!("listed in the manifest but cannot be read ({e})")))
        })?;
        if bytes != f.bytes || format!("{crc:08x}") != f.crc32 {
            return Err(damaged(format!("{bytes} bytes with CRC32 {crc:08x}, but the manifest lists {} bytes with {}", f.bytes, f.crc32)));
        }
        let cfg = match f.name.as_str() {
            CONFIG_FILE => std::fs::read_to_string(&p).map_err(|e| damaged(format!("cannot be read ({e})")))?.trim_end().to_string(),
            COLUMNS_FILE => continue,
            _ => {
                let builder = crate::io::plumbing::checked::open_builder(&p).map_err(|e| damaged(e.to_string()))?;
                let rows = builder.metadata().file_metadata().num_rows().max(0) as u64;
                if rows != f.rows {
                    return Err(damaged(format!("{rows} rows, but the manifest lists {}", f.rows)));
                }
                let kv = builder.metadata().file_metadata().key_value_metadata();
                kv.and_then(|kv| kv.iter().find(|e| e.key == CONFIG_KEY)).and_then(|e| e.value.clone()).unwrap_or_default()
            }
        };
        if format!("{:08x}", crc32fast::hash(cfg.as_bytes())) != manifest.config_crc32 {
            return Err(damaged("its trri.config is not the configuration the manifest was written for".into()));
        }
        if config.as_ref().is_some_and(|c| *c != cfg) {
            return Err(damaged("its trri.config differs from the other files': they come from different jobs".into()));
        }
        config = Some(cfg);
    }
    Ok(Some(Verified { manifest, dir }))
}

/// The manifest lists exactly the set's files, by bare name, once each, and
/// the set's directory holds those and the manifest only.
fn check_listing(path: &Path, dir: &Path, manifest: &Manifest) -> Result<(), InputError> {
    let bad = |msg: String| InputError::file(path, format!("{msg}: the set is damaged or was changed by hand (rerun the job)"));
    let mut names: Vec<&str> = manifest.files.iter().map(|f| f.name.as_str()).collect();
    if let Some(n) = names.iter().find(|n| n.contains(['/', '\\']) || n.starts_with('.') || n.is_empty()) {
        return Err(bad(format!("the manifest lists '{}', which is not a bare file name", crate::io::printable(n))));
    }
    names.sort_unstable();
    let mut expected = SET_FILES.to_vec();
    expected.extend(OPTIONAL_SET_FILES.iter().filter(|n| names.contains(n)));
    expected.sort_unstable();
    if names != expected {
        return Err(bad(format!("the manifest lists [{}], not the set's files [{}]", names.join(", "), expected.join(", "))));
    }
    let entries = std::fs::read_dir(dir).map_err(|e| InputError::file(path, format!("cannot read the result set: {e}")))?;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let listed = name == MANIFEST_FILE || name.strip_suffix(STORED_SUFFIX).is_some_and(|n| expected.contains(&n));
        if !listed {
            return Err(bad(format!("the set holds '{}', which its manifest does not list", crate::io::printable(&name))));
        }
    }
    Ok(())
}

/// CRC32 and length of a file.
fn file_crc32(path: &Path) -> std::io::Result<(u32, u64)> {
    use std::io::Read;
    let mut f = std::fs::File::open(path)?;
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
