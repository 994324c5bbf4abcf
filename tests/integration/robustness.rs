//! Issue 7, one test per class of reproducer: absurd geometry, a decoder
//! panic on a corrupt page, interrupts and kills, stale leftovers, damaged
//! result files, control characters in messages and a full disk. Each ends
//! as exit 2 (or 1 for a single failed run) with a message: no abort, no
//! panic text, no leftover file.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::cli::{fx, outdir, python, stderr, trri};
use crate::common::{repo_path, Rng};

pub(crate) fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_trri")
}

pub(crate) fn assert_no_panic_text(err: &str) {
    assert!(!err.contains("panicked") && !err.contains("bug in trri") && !err.contains("RUST_BACKTRACE"), "{err}");
}

/// Names in `dir`, sorted (empty when it does not exist).
pub(crate) fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).map(|d| d.map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect()).unwrap_or_default();
    v.sort();
    v
}

#[test]
fn absurd_geometry_fails_its_run_with_the_limit_named_never_an_abort() {
    let out = outdir("absurd");
    let o = trri(&["run", &fx("absurd_geometry.parquet"), "-o", out.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("run 'huge-dx' failed: dx_m = 1e6 m is outside the plausible range"), "{err}");
    assert!(err.contains("run 'dx-1e300' failed: dx_m = 1e300 m is outside"), "{err}");
    assert!(err.contains("run 'far-start' failed: start_station_m = 1e300 m is beyond"), "{err}");
    assert!(err.contains("3 runs (0 failed)") || err.contains("6 runs (3 failed)"), "{err}");
    assert_no_panic_text(&err);

    let out = outdir("far-long");
    let o = trri(&["run", &fx("far_stations_long.parquet"), "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("run 'far-apart' failed: dx_m = 1e8 m is outside"), "{}", stderr(&o));

    // An ERD x increment of 1e6 ft: refused by info and import alike.
    let dir = outdir("absurd-erd");
    std::fs::create_dir_all(&dir).unwrap();
    let erd = dir.join("wide.erd");
    std::fs::write(&erd, "ERDFILEV2.00\n1, 4, -1, 1, 5, 1e6, -1,\nSHORTNAMElev.\nUNITSNAMft\nXUNITS  ft\nEND\n1\n2\n3\n4\n").unwrap();
    for args in [vec!["info", erd.to_str().unwrap()], vec!["import", erd.to_str().unwrap(), "-o", dir.join("x.parquet").to_str().unwrap()]]
    {
        let o = trri(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains("x increment 1000000 ft") && stderr(&o).contains("plausible range"), "{}", stderr(&o));
    }
    assert!(!dir.join("x.parquet").exists());

    // Per-run limits name their flag; the memory bound names --memory-gb.
    for (flag, value, needle) in [("--max-run-intervals", "2", "--max-run-intervals 2"), ("--memory-gb", "0.00001", "--memory-gb")] {
        let out = outdir("limit-flag");
        let o = trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), flag, value]);
        assert_eq!(o.status.code(), Some(1), "{flag}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{flag}: {}", stderr(&o));
    }
}

/// Patches 12 bytes of 0xFF (an over-long varint) into the dictionary-index
/// pages of an uncompressed inventory until the parquet decoder panics on it
/// ("Num of bytes exceed MAX_VLQ_BYTE_LEN", an assert in its bit reader).
fn corrupt_page_inventory() -> Vec<u8> {
    corrupt_page_inventory_from(4)
}

/// [`corrupt_page_inventory`] with the damage at or after byte `first`.
fn corrupt_page_inventory_from(first: usize) -> Vec<u8> {
    trri::io::plumbing::guard::install_panic_hook();
    let clean = std::fs::read(fx("wide_plain.parquet")).unwrap();
    let footer = u32::from_le_bytes(clean[clean.len() - 8..clean.len() - 4].try_into().unwrap()) as usize;
    let data_end = clean.len() - 8 - footer;
    for at in first..data_end - 12 {
        let mut bytes = clean.clone();
        bytes[at..at + 12].fill(0xFF);
        let before = trri::io::plumbing::guard::panics_caught();
        let label = Path::new("corrupt.parquet");
        if let Ok(reader) = trri::io::inventory::InventoryReader::from_bytes(label, bytes::Bytes::from(bytes.clone()), None) {
            for item in reader {
                if item.is_err() {
                    break;
                }
            }
        }
        if trri::io::plumbing::guard::panics_caught() > before {
            return bytes;
        }
    }
    panic!("no patch made the parquet decoder panic: the guard is untested (did parquet stop panicking? then drop this test)");
}

#[test]
fn a_decoder_panic_on_a_corrupt_page_is_an_error_naming_file_and_column() {
    let dir = outdir("corrupt-page");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("corrupt.parquet");
    std::fs::write(&file, corrupt_page_inventory()).unwrap();
    let out = dir.join("out");
    let o = trri(&["run", file.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("corrupt.parquet") && err.contains("corrupt Parquet") && err.contains("row group"), "{err}");
    assert!(err.contains("column '"), "the column is named: {err}");
    assert_no_panic_text(&err);
    // The job found the damage while reading: no output directory is left.
    assert!(!out.exists(), "{:?}", names(&out));
    let o = trri(&["info", file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_no_panic_text(&stderr(&o));
    // Shards read only their own runs' pages: the shard whose data is damaged
    // reports it as the whole job does (file, row group, column), and leaves nothing.
    let mut failed = 0;
    for k in 1..=2 {
        let out = dir.join(format!("shard-{k}"));
        let o = trri(&["run", file.to_str().unwrap(), "-o", out.to_str().unwrap(), "--shard", &format!("{k}/2")]);
        let err = stderr(&o);
        assert_no_panic_text(&err);
        if o.status.code() == Some(2) {
            failed += 1;
            assert!(err.contains("corrupt Parquet") && err.contains("row group") && err.contains("column '"), "{err}");
            assert!(!out.exists(), "{:?}", names(&out));
        } else {
            assert!(o.status.success(), "{err}");
        }
    }
    assert!(failed >= 1, "the damage is reported by a shard");
}

/// The right path's column is decoded on a thread of its own: a decoder
/// panic there is caught and reported as one in the main decoder is, naming
/// the column, and the job leaves nothing.
#[test]
fn a_decoder_panic_in_the_right_paths_own_decoder_names_that_column() {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    let clean = bytes::Bytes::from(std::fs::read(fx("wide_plain.parquet")).unwrap());
    let md = SerializedFileReader::new(clean).unwrap().metadata().clone();
    let schema = md.file_metadata().schema_descr();
    let leaf = (0..schema.num_columns()).find(|&c| schema.column(c).path().string().starts_with("right_elev")).expect("a right path");
    let (start, _) = md.row_group(0).column(leaf).byte_range();
    let dir = outdir("corrupt-right-page");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("corrupt.parquet");
    std::fs::write(&file, corrupt_page_inventory_from(start as usize)).unwrap();
    let out = dir.join("out");
    let o = trri(&["run", file.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("corrupt Parquet") && err.contains("row group") && err.contains("column 'right_elev'"), "{err}");
    assert_no_panic_text(&err);
    assert!(!out.exists(), "{:?}", names(&out));
}

/// A network and a 16-entry fleet that take about a second to run here.
pub(crate) fn slow_job() -> (PathBuf, PathBuf) {
    let dir = crate::common::scratch().join(format!("trri-slow-{}", std::process::id()));
    let inv = dir.join("net.parquet");
    let fleet = dir.join("fleet.toml");
    if !inv.exists() {
        std::fs::create_dir_all(&dir).unwrap();
        let o = trri(&["synth", "-o", inv.to_str().unwrap(), "--lane-km", "100", "--dx", "0.05", "--overwrite"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let mut text = String::new();
        for (name, spec) in [
            ("car", "preset = \"golden_car\""),
            ("truck", "preset = \"trri_truck\""),
            ("soft", "k1 = 200.0\nk2 = 118.0\nc = 4.7\nmu = 0.146"),
            ("stiff", "k1 = 900.0\nk2 = 200.0\nc = 8.0\nmu = 0.1"),
        ] {
            text += &format!("[[vehicle]]\nname = \"{name}\"\n{spec}\nspeeds_kmh = [40, 60, 80, 100]\n\n");
        }
        std::fs::write(&fleet, text).unwrap();
    }
    (inv, fleet)
}

fn spawn_job(inv: &Path, fleet: &Path, out: &Path, interval: &str) -> std::process::Child {
    Command::new(bin())
        .args(["run", inv.to_str().unwrap(), "-o", out.to_str().unwrap(), "--fleet", fleet.to_str().unwrap()])
        .args(["--interval", interval, "--overwrite"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Sends a signal with the shell's `kill` builtin (no procps needed).
fn signal(child: &std::process::Child, sig: &str) {
    assert!(Command::new("sh").arg("-c").arg(format!("kill {sig} {}", child.id())).status().unwrap().success());
}

/// Rows of the current set's intervals file and its interval length, read by pyarrow.
fn current_set(out: &Path) -> Option<(u64, f64)> {
    let code = format!(
        "import json, pyarrow.parquet as pq\nt = pq.read_table('{0}/intervals.parquet')\nr = pq.read_table('{0}/responses.parquet')\n\
         a = json.loads(t.schema.metadata[b'trri.config'])\nb = json.loads(r.schema.metadata[b'trri.config'])\n\
         assert a == b, 'a mixed set'\nprint(t.num_rows, a['reporting']['interval_m'])",
        out.display()
    );
    let o = python(&["-c", &code]);
    assert!(o.status.success() || !out.join(".trri/current").exists(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let mut it = text.split_whitespace();
    Some((it.next()?.parse().ok()?, it.next()?.parse().ok()?))
}

/// `slow_job`'s fleet at 16 speeds each (64 variants): a job that lasts
/// well past the signal tests' 300 ms on the fastest machine here (the
/// 16-variant one finished in 0.4 s on a Zen 5, before its SIGINT landed).
fn slower_fleet(fleet: &Path) -> PathBuf {
    let slower = fleet.with_file_name("fleet-64.toml");
    let speeds: Vec<String> = (0..16).map(|k| (40 + 4 * k).to_string()).collect();
    let text =
        std::fs::read_to_string(fleet).unwrap().replace("speeds_kmh = [40, 60, 80, 100]", &format!("speeds_kmh = [{}]", speeds.join(", ")));
    std::fs::write(&slower, text).unwrap();
    slower
}

#[test]
fn sigint_and_sigterm_stop_the_job_cleanly_and_keep_the_previous_set() {
    let (inv, fleet) = slow_job();
    let fleet = slower_fleet(&fleet);
    // SIGINT into a fresh directory: exit 130, nothing left, not even the directory.
    let out = outdir("sigint");
    let mut child = spawn_job(&inv, &fleet, &out, "10");
    std::thread::sleep(Duration::from_millis(300));
    signal(&child, "-INT");
    let status = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted by SIGINT; no result written"), "{err}");
    assert!(!out.exists(), "left behind: {:?}", names(&out));

    // SIGTERM while replacing a result: exit 143, the previous set intact.
    let out = outdir("sigterm");
    assert!(trri(&["run", inv.to_str().unwrap(), "-o", out.to_str().unwrap(), "--interval", "100"]).status.success());
    let before = current_set(&out).unwrap();
    let mut child = spawn_job(&inv, &fleet, &out, "10");
    std::thread::sleep(Duration::from_millis(300));
    signal(&child, "-TERM");
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(143));
    assert_eq!(current_set(&out), Some(before));
    assert_eq!(names(&out.join(".trri/sets")).len(), 1, "{:?}", names(&out.join(".trri/sets")));
    assert!(names(&out.join(".trri/staging")).is_empty(), "{:?}", names(&out.join(".trri/staging")));
    assert!(trri(&["info", out.to_str().unwrap()]).status.success());
}

#[test]
fn kill_9_at_random_moments_leaves_the_previous_or_the_new_set_never_a_mix() {
    let (inv, fleet) = slow_job();
    let out = outdir("kill9");
    assert!(trri(&["run", inv.to_str().unwrap(), "-o", out.to_str().unwrap(), "--interval", "100"]).status.success());
    let old = current_set(&out).unwrap();
    // How long a full job takes, to spread the kills over it.
    let t0 = Instant::now();
    assert!(spawn_job(&inv, &fleet, &out, "50").wait().unwrap().success());
    let full = t0.elapsed();
    let new = current_set(&out).unwrap();
    assert_ne!(old, new);
    let mut rng = Rng::new(9);
    for k in 0..6 {
        // Alternate the set being replaced, so that either may be the survivor.
        let interval = if k % 2 == 0 { "100" } else { "50" };
        let prior = current_set(&out).unwrap();
        let mut child = spawn_job(&inv, &fleet, &out, interval);
        std::thread::sleep(full.mul_f64(rng.uniform() * 1.1));
        let _ = child.kill(); // SIGKILL
        let _ = child.wait();
        let now = current_set(&out).expect("a complete set is always there");
        assert!(now == prior || now == if interval == "100" { old } else { new }, "kill {k}: {now:?} (prior {prior:?})");
        let o = trri(&["info", out.to_str().unwrap()]);
        assert!(o.status.success(), "kill {k}: the current set does not verify: {}", stderr(&o));
    }
    // The next run (no grace period for replaced sets) cleans what the killed ones left.
    let mut job = spawn_job(&inv, &fleet, &out, "100");
    assert!(job.wait().unwrap().success());
    let mut job = Command::new(bin());
    job.args(["run", inv.to_str().unwrap(), "-o", out.to_str().unwrap(), "--interval", "100", "--overwrite"]);
    assert!(job.env("TRRI_REPLACED_GRACE_S", "0").output().unwrap().status.success());
    assert_eq!(names(&out.join(".trri/sets")).len(), 1, "{:?}", names(&out.join(".trri/sets")));
    assert!(names(&out.join(".trri/staging")).is_empty(), "{:?}", names(&out.join(".trri/staging")));
    assert!(names(&out.join(".trri")).iter().all(|n| !n.ends_with(".tmp")), "{:?}", names(&out.join(".trri")));
    assert_eq!(names(&out), [".trri", "_columns.csv", "_config.json", "intervals.parquet", "responses.parquet"]);
}

#[test]
fn leftovers_of_dead_jobs_are_removed_by_the_next_run() {
    let out = outdir("stale");
    assert!(trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap()]).status.success());
    // A killed job's staging: its owner lock is free (no process holds it).
    let dead = out.join(".trri/staging/20200101T000000Z-elsewhere-0badf00d");
    std::fs::create_dir_all(&dead).unwrap();
    std::fs::write(dead.join(".owner"), b"").unwrap();
    std::fs::write(dead.join(".intervals.parquet.raw"), vec![0u8; 4096]).unwrap();
    // A set whose publication was killed before it became current.
    std::fs::create_dir_all(out.join(".trri/sets/20200101T000001Z-elsewhere-0badf00e")).unwrap();
    std::fs::write(out.join(".trri/link-20200101T000002Z-elsewhere-0badf00f.tmp"), b"").unwrap();
    let o = trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--overwrite"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("removed 1 leftovers of interrupted jobs"), "{}", stderr(&o));
    assert!(names(&out.join(".trri/staging")).is_empty());
    assert!(!out.join(".trri/sets/20200101T000001Z-elsewhere-0badf00e").exists());
    assert!(!out.join(".trri/link-20200101T000002Z-elsewhere-0badf00f.tmp").exists());
    // The replaced set stays for readers that opened it (grace period); the current one is the other.
    assert_eq!(names(&out.join(".trri/sets")).len(), 2, "{:?}", names(&out.join(".trri/sets")));
    assert_eq!(names(&out.join(".trri/replaced")).len(), 1);
    assert_eq!(names(&out), [".trri", "_columns.csv", "_config.json", "intervals.parquet", "responses.parquet"]);
}

#[test]
fn a_damaged_result_file_is_caught_by_the_manifest_and_by_page_checksums() {
    let out = outdir("damaged");
    assert!(trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap()]).status.success());
    let real = std::fs::canonicalize(out.join("responses.parquet")).unwrap();
    // A copy without its manifest: the page CRCs catch a flipped byte in a page.
    let lone = out.with_extension("lone.parquet");
    std::fs::copy(&real, &lone).unwrap();
    let code = format!(
        "import pyarrow.parquet as pq\nm = pq.ParquetFile('{}').metadata\nc = max((m.row_group(g).column(k) for g in range(m.num_row_groups) for k in range(m.num_columns)), key=lambda c: c.total_compressed_size)\nprint(c.data_page_offset + c.total_compressed_size // 2)",
        lone.display()
    );
    let o = python(&["-c", &code]);
    let at: usize = String::from_utf8_lossy(&o.stdout).trim().parse().expect("an offset");
    let mut bytes = std::fs::read(&lone).unwrap();
    bytes[at] ^= 0x55;
    std::fs::write(&lone, &bytes).unwrap();
    let o = trri(&["info", lone.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).to_lowercase().contains("crc"), "{}", stderr(&o));
    assert_no_panic_text(&stderr(&o));
    // In place, any flipped byte: the manifest's CRC32 of the whole file.
    let mut bytes = std::fs::read(&real).unwrap();
    let third = bytes.len() / 3;
    bytes[third] ^= 1;
    std::fs::write(&real, &bytes).unwrap();
    for target in [out.clone(), out.join("responses.parquet")] {
        let o = trri(&["info", target.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("does not match") || stderr(&o).contains("changed or damaged"), "{}", stderr(&o));
    }
}

#[test]
fn control_characters_in_run_ids_are_escaped_in_messages() {
    let out = outdir("control-chars");
    let o = trri(&["run", &fx("control_chars.parquet"), "-o", out.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains(r"run 'evil\n\u{1b}[31mrun' failed"), "{err}");
    assert!(!err.contains('\x1b') && !err.lines().any(|l| l.starts_with("[31m") || l.starts_with("run' failed")), "{err:?}");
}

/// Runs `args` with writes beyond `kib` KiB failing (EFBIG, as a full disk would).
fn with_file_limit(kib: u32, args: &[&str]) -> std::process::Output {
    let quoted: Vec<String> = args.iter().map(|a| format!("'{a}'")).collect();
    Command::new("sh").arg("-c").arg(format!("trap '' XFSZ; ulimit -f {kib}; exec '{}' {}", bin(), quoted.join(" "))).output().unwrap()
}

#[test]
fn a_full_disk_is_an_error_naming_the_file_and_leaves_nothing() {
    let dir = outdir("full-disk");
    std::fs::create_dir_all(&dir).unwrap();
    let synth = dir.join("net.parquet");
    let o = with_file_limit(64, &["synth", "-o", synth.to_str().unwrap(), "--lane-km", "5"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains(&format!("{}: cannot write", synth.display())), "{}", stderr(&o));
    let imported = dir.join("erd.parquet");
    let erd = repo_path("datasets/real/basic.erd");
    let o = with_file_limit(64, &["import", erd.to_str().unwrap(), "-o", imported.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains(&format!("{}: cannot write", imported.display())), "{}", stderr(&o));
    let out = dir.join("out");
    let o = with_file_limit(32, &["run", repo_path("datasets/demo-network.parquet").to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains(out.to_str().unwrap()) && stderr(&o).contains("File too large"), "{}", stderr(&o));
    assert!(names(&dir).is_empty(), "left behind: {:?} {:?}", names(&dir), names(&out));
}

/// Regression (fuzzing, `fuzz/regressions/segments/crash-313ab…`): a segment
/// table whose row group claims -1 rows made the decoder ask for 5.4 GB, and
/// a variants table's corrupt page header for 8.5 GB. Both are refused
/// before anything is decoded, naming the file and what is wrong; the same
/// footer check guards inventories (`builder_of`).
#[test]
fn small_tables_with_impossible_footers_or_page_headers_are_refused_before_decoding() {
    let crash = |target: &str, prefix: &str| -> Vec<u8> {
        let dir = repo_path(&format!("fuzz/regressions/{target}"));
        let file = std::fs::read_dir(&dir).unwrap().flatten().find(|e| e.file_name().to_string_lossy().starts_with(prefix)).unwrap();
        std::fs::read(file.path()).unwrap()
    };
    let e = trri::io::segments::parse_segments(Path::new("segs.parquet"), crash("segments", "crash-313ab").into()).unwrap_err().to_string();
    assert!(e.starts_with("segs.parquet: ") && e.contains("row group 0 claims -1 rows"), "{e}");
    let dir = outdir("bad-variants-parquet");
    std::fs::create_dir_all(&dir).unwrap();
    let fleet = dir.join("variants.parquet");
    std::fs::write(&fleet, crash("fleet_table", "crash-6ee56")).unwrap();
    let o = trri(&["run", &fx("wide.parquet"), "-o", dir.join("out").to_str().unwrap(), "--fleet", fleet.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("variants.parquet: column 'preset': corrupt Parquet data in row group 0: page header"), "{}", stderr(&o));
    assert_no_panic_text(&stderr(&o));
    assert!(!dir.join("out").exists());
}
