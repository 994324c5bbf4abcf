//! Flushing a result set's files and directories to disk before it is
//! published (the manifest names only durable files; a directory's entries
//! are durable once it is flushed).

use std::fs::File;
use std::path::{Path, PathBuf};

use super::{out_err, OutputError};

/// Flushes `files` to disk, side by side: the disk then writes them at once
/// (one after another, each small file waited a flush of its own, 3–5 ms
/// of a fleet-only spectral job's last 10 ms). The first failure, in the
/// order given, names its file.
pub(super) fn sync_files(files: &[PathBuf]) -> Result<(), OutputError> {
    let sync = |p: &Path| File::open(p).and_then(|f| f.sync_all());
    std::thread::scope(|scope| {
        // A thread that cannot start leaves its file to this one.
        let syncs: Vec<_> = files.iter().map(|p| std::thread::Builder::new().spawn_scoped(scope, move || sync(p)).ok()).collect();
        files.iter().zip(syncs).try_for_each(|(p, started)| {
            let synced = match started {
                Some(t) => t.join().unwrap_or_else(|_| Err(std::io::Error::other("the fsync thread panicked"))),
                None => sync(p),
            };
            synced.map_err(|e| out_err(p, format!("cannot flush to disk: {e}")))
        })
    })
}

/// Flushes `dir`'s entries to disk.
pub(super) fn sync_dir(dir: &Path) -> Result<(), OutputError> {
    File::open(dir).and_then(|d| d.sync_all()).map_err(|e| out_err(dir, format!("cannot flush the directory to disk: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_file_is_flushed_and_a_missing_one_is_named() {
        let dir = std::env::temp_dir().join(format!("trri-durable-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let files: Vec<PathBuf> = (0..3).map(|k| dir.join(format!("f{k}"))).collect();
        for f in &files {
            std::fs::write(f, b"rows").unwrap();
        }
        sync_files(&files).unwrap();
        sync_dir(&dir).unwrap();
        let mut with_missing = files.clone();
        with_missing.insert(1, dir.join("gone"));
        let e = sync_files(&with_missing).unwrap_err().to_string();
        assert!(e.contains("gone") && e.contains("cannot flush to disk"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
