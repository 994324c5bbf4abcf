//! The output directory as a dataset (issue 22): real readers (pyarrow's
//! dataset, DuckDB and polars globs) read each row once; of two writers one
//! publishes and the other is told; clean-up touches only trri's own debris,
//! whatever the pid namespace; readers racing a replacement do not fail; a
//! manifest that does not list exactly the set's files is refused.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use crate::cli::{fx, outdir, python, stderr, trri};
use crate::robustness::bin;

/// Rows of each result file as trri itself counts them (the manifest).
fn manifest_rows(out: &Path) -> (u64, u64) {
    let o = trri(&["info", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let set = std::fs::canonicalize(out.join(".trri/current")).unwrap();
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(set.join("manifest.json")).unwrap()).unwrap();
    let rows = |name: &str| m["files"].as_array().unwrap().iter().find(|f| f["name"] == name).unwrap()["rows"].as_u64().unwrap();
    (rows("intervals.parquet"), rows("responses.parquet"))
}

/// What each reader counts in `out`, one line `reader count` each.
fn reader_counts(out: &Path) -> Vec<(String, u64)> {
    let code = format!(
        r#"
import duckdb, polars as pl, pyarrow.dataset as ds, pyarrow.parquet as pq
out = {out:?}
print("pyarrow_dataset_dir", ds.dataset(out, format="parquet").count_rows())
print("pyarrow_read_table", pq.read_table(out + "/intervals.parquet").num_rows)
print("duckdb_glob_intervals", duckdb.sql(f"select count(*) from '{{out}}/**/intervals.parquet'").fetchall()[0][0])
print("duckdb_glob_all", duckdb.sql(f"select count(*) from read_parquet('{{out}}/**/*.parquet', union_by_name=true)").fetchall()[0][0])
print("duckdb_dir", duckdb.sql(f"select count(*) from read_parquet('{{out}}/*.parquet', union_by_name=true)").fetchall()[0][0])
print("polars_glob_intervals", pl.scan_parquet(out + "/**/intervals.parquet").select(pl.len()).collect().item())
print("polars_glob_responses", pl.scan_parquet(out + "/**/responses.parquet").select(pl.len()).collect().item())
"#,
        out = out.display().to_string()
    );
    let o = python(&["-c", &code]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| {
            let (k, v) = l.split_once(' ').unwrap();
            (k.to_string(), v.trim().parse().unwrap())
        })
        .collect()
}

fn assert_each_row_once(out: &Path, when: &str) {
    let (iv, resp) = manifest_rows(out);
    for (reader, n) in reader_counts(out) {
        let expected = match reader.as_str() {
            "pyarrow_dataset_dir" | "duckdb_glob_all" | "duckdb_dir" => iv + resp,
            "polars_glob_responses" => resp,
            _ => iv,
        };
        assert_eq!(n, expected, "{when}: {reader} counted {n} rows, the set has {expected}");
    }
}

#[test]
fn globs_and_directory_readers_read_each_row_once_after_a_run_an_overwrite_and_a_kill() {
    let out = outdir("dataset-readers");
    let o = trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--interval", "100"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_each_row_once(&out, "after a run");
    // The replaced set stays on disk for its grace period: still once.
    let o = trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--interval", "50", "--overwrite"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read_dir(out.join(".trri/sets")).unwrap().count(), 2, "the replaced set is kept for readers");
    assert_each_row_once(&out, "after --overwrite");
    // Killed while its files are written and while publishing: whatever it left is not read.
    for delay_ms in [30, 120, 400] {
        let mut child = Command::new(bin())
            .args(["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--interval", "25", "--overwrite"])
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(delay_ms));
        let _ = child.kill();
        let _ = child.wait();
        assert_each_row_once(&out, &format!("after a kill at {delay_ms} ms"));
    }
}

#[test]
fn two_jobs_racing_into_one_new_directory_exactly_one_publishes() {
    for k in 0..12 {
        let out = outdir(&format!("race-{k}"));
        let spawn = |interval: &str| {
            Command::new(bin())
                .args(["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--interval", interval])
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        };
        let (a, b) = (spawn("100"), spawn("50"));
        let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
        let codes = [a.status.code(), b.status.code()];
        assert!(codes == [Some(0), Some(2)] || codes == [Some(2), Some(0)], "try {k}: exit codes {codes:?}");
        let loser = if a.status.success() { &b } else { &a };
        let msg = stderr(loser);
        assert!(msg.contains("a result appeared while the job ran") || msg.contains("holds a result already"), "try {k}: {msg}");
        assert!(trri(&["info", out.to_str().unwrap()]).status.success());
        assert_eq!(std::fs::read_dir(out.join(".trri/sets")).unwrap().count(), 1, "try {k}: only the winner's set");
        let staging = std::fs::read_dir(out.join(".trri/staging")).map_or(0, |d| d.count());
        assert_eq!(staging, 0, "try {k}: the loser left its staging");
    }
}

#[test]
fn user_files_with_leftover_like_names_and_a_symlinked_store_are_never_removed() {
    // A non-empty directory that is not a result set is refused, its files untouched.
    let mine = outdir("mydir");
    std::fs::create_dir_all(mine.join("sets/photos-2019")).unwrap();
    std::fs::write(mine.join("sets/photos-2019/a.jpg"), b"jpeg").unwrap();
    std::fs::write(mine.join("thesis.4242.tmp"), b"draft").unwrap();
    let wide = fx("wide.parquet");
    for extra in [&[][..], &["--overwrite"][..]] {
        let mut args = vec!["run", wide.as_str(), "-o", mine.to_str().unwrap()];
        args.extend_from_slice(extra);
        let o = trri(&args);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("is not empty") && stderr(&o).contains("holds no trri result set"), "{}", stderr(&o));
    }
    assert!(mine.join("sets/photos-2019/a.jpg").exists() && mine.join("thesis.4242.tmp").exists());

    // In a result directory, files of the user's beside the set survive every job.
    let out = outdir("user-files");
    assert!(trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap()]).status.success());
    std::fs::write(out.join("thesis.4242.tmp"), b"draft").unwrap();
    std::fs::create_dir_all(out.join("sets/photos-2019")).unwrap();
    std::fs::create_dir_all(out.join(".trri/staging/photos-2019")).unwrap();
    std::fs::create_dir_all(out.join(".trri/sets/backup-2023")).unwrap();
    let o = Command::new(bin())
        .args(["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--overwrite"])
        .env("TRRI_REPLACED_GRACE_S", "0")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    for kept in ["thesis.4242.tmp", "sets/photos-2019", ".trri/staging/photos-2019", ".trri/sets/backup-2023"] {
        assert!(out.join(kept).exists(), "{kept} was removed");
    }

    // A store whose sets folder is a link elsewhere is refused, never cleaned through.
    let victim = outdir("victim");
    std::fs::create_dir_all(victim.join("20200101T000000Z-host-0badf00d")).unwrap();
    std::fs::create_dir_all(victim.join("backup-2023")).unwrap();
    let out = outdir("linked-store");
    assert!(trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap()]).status.success());
    let sets = out.join(".trri/staging");
    std::fs::remove_dir_all(&sets).unwrap();
    std::os::unix::fs::symlink(&victim, &sets).unwrap();
    let o = trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--overwrite"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("not a directory trri made"), "{}", stderr(&o));
    assert!(victim.join("20200101T000000Z-host-0badf00d").exists() && victim.join("backup-2023").exists());
}

#[test]
fn a_job_in_another_pid_namespace_leaves_a_running_jobs_staging_alone() {
    if !Command::new("unshare").args(["--pid", "--fork", "true"]).status().is_ok_and(|s| s.success()) {
        panic!("this test needs `unshare --pid --fork` (util-linux, as root): it is how another container's job is made here");
    }
    let (inv, fleet) = crate::robustness::slow_job();
    let out = outdir("pidns");
    assert!(trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap()]).status.success());
    // A: the slow job, running in this namespace.
    let a = Command::new(bin())
        .args(["run", inv.to_str().unwrap(), "-o", out.to_str().unwrap(), "--fleet", fleet.to_str().unwrap(), "--interval", "10"])
        .arg("--overwrite")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let staging = out.join(".trri/staging");
    let t0 = std::time::Instant::now();
    while std::fs::read_dir(&staging).unwrap().count() == 0 {
        assert!(t0.elapsed() < Duration::from_secs(20), "job A never staged");
        std::thread::sleep(Duration::from_millis(10));
    }
    // B: a job in a new pid namespace (where it is pid 1 and A's pid means nothing).
    let b = Command::new("unshare")
        .args(["--pid", "--fork", bin(), "run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--overwrite"])
        .output()
        .unwrap();
    assert!(b.status.success(), "{}", stderr(&b));
    assert!(!stderr(&b).contains("removed"), "B removed something: {}", stderr(&b));
    let a = a.wait_with_output().unwrap();
    assert!(a.status.success(), "A lost its staging set: {}", stderr(&a));
    let cfg: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("_config.json")).unwrap()).unwrap();
    assert_eq!(cfg["reporting"]["interval_m"], 10.0, "A published last");
}

#[test]
fn readers_racing_an_overwrite_never_fail() {
    let out = outdir("reader-race");
    assert!(trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap()]).status.success());
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let writer = {
        let (out, stop) = (out.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut n = 0;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) && n < 40 {
                let interval = if n % 2 == 0 { "50" } else { "100" };
                let o = trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--interval", interval, "--overwrite"]);
                assert!(o.status.success(), "{}", stderr(&o));
                n += 1;
            }
            n
        })
    };
    let mut calls = 0;
    for k in 0..60 {
        let args: Vec<&str> = match k % 3 {
            0 => vec!["info", out.to_str().unwrap()],
            1 => vec!["rank", out.to_str().unwrap(), "--by", "mri_m_per_km", "--top", "3"],
            _ => vec!["fleet", out.to_str().unwrap(), "--top", "3"],
        };
        let o = trri(&args);
        assert!(o.status.success(), "{args:?} failed while a job replaced the set: {}", stderr(&o));
        calls += 1;
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let writes = writer.join().unwrap();
    assert!(writes >= 2 && calls == 60, "{writes} replacements during {calls} reads");
}

#[test]
fn a_manifest_that_does_not_list_exactly_the_sets_files_is_refused() {
    let out = outdir("manifest-exact");
    assert!(trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap()]).status.success());
    let set = std::fs::canonicalize(out.join(".trri/current")).unwrap();
    let mpath = set.join("manifest.json");
    let text = std::fs::read_to_string(&mpath).unwrap();
    let mut m: serde_json::Value = serde_json::from_str(&text).unwrap();
    m["files"] = serde_json::json!([]);
    std::fs::write(&mpath, serde_json::to_string(&m).unwrap()).unwrap();
    let o = trri(&["info", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("the manifest lists []"), "{}", stderr(&o));
    assert!(!stderr(&o).contains(".trri/sets"), "messages name the directory the user gave: {}", stderr(&o));
    // A path component in a listed name.
    let mut m: serde_json::Value = serde_json::from_str(&text).unwrap();
    m["files"][0]["name"] = serde_json::json!("../intervals.parquet");
    std::fs::write(&mpath, serde_json::to_string(&m).unwrap()).unwrap();
    let o = trri(&["info", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("not a bare file name"), "{}", stderr(&o));
    // The manifest restored, a foreign file copied into the set.
    std::fs::write(&mpath, &text).unwrap();
    assert!(trri(&["info", out.to_str().unwrap()]).status.success());
    std::fs::copy(fx("wide.parquet"), set.join("intervals.parquet")).unwrap();
    for args in [vec!["info", out.to_str().unwrap()], vec!["rank", out.to_str().unwrap(), "--by", "mri_m_per_km"]] {
        let o = trri(&args);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("which its manifest does not list"), "{}", stderr(&o));
    }
}

#[test]
fn the_configuration_and_units_are_one_sql_line_away() {
    let out = outdir("sql-config");
    assert!(trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap()]).status.success());
    let code = format!(
        r#"
import duckdb
out = {out:?}
v, s = duckdb.sql(f"select iri.vehicle, iri.speed_kmh from read_json('{{out}}/_config.json')").fetchall()[0]
print(v, s)
print(duckdb.sql(f"select unit from '{{out}}/_columns.csv' where file = 'intervals.parquet' and \"column\" = 'mri_m_per_km'").fetchall()[0][0])
print(duckdb.sql(f"select count(*) from '{{out}}/_columns.csv' where description is null").fetchall()[0][0])
"#,
        out = out.display().to_string()
    );
    let o = python(&["-c", &code]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines, ["golden_car 80.0", "m/km", "0"], "{text}");
}

#[test]
fn the_documented_query_joining_a_fleet_view_to_the_responses_and_vehicles_runs() {
    let readme = std::fs::read_to_string(crate::common::repo_path("docs/analysis.md")).unwrap();
    let after = readme.split("<!-- fleet-join -->").nth(1).expect("docs/analysis.md has the fleet-join query");
    let sql = after.split("```sql").nth(1).and_then(|b| b.split("```").next()).expect("a sql block").trim();
    let dir = outdir("readme-join");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("out");
    let o = trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--fleet", &fx("fleet_ok.toml")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = Command::new(bin()).current_dir(&dir).args(["fleet", "out/", "-o", "fleet.parquet"]).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let code = format!(
        "import duckdb, os\nos.chdir({:?})\nrows = duckdb.sql({sql:?}).fetchall()\nprint(len(rows))\nfor r in rows: print(r[0], r[7] is not None, r[8] is not None, r[6] is not None)",
        dir.display().to_string()
    );
    let o = python(&["-c", &code]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("5"), "{text}");
    assert!(lines.all(|l| l.ends_with("True True True")), "every row joined its response and its vehicle:\n{text}");
}
