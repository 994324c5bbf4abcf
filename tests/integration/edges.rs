//! Issue 26, one regression test per reproducer, through the CLI as a user
//! types it: exit code, message, nothing left behind, no panic text.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::cli::{fx, outdir, python, stderr, trri};
use crate::common::repo_path;
use crate::robustness::{assert_no_panic_text, bin, names};

fn py(code: &str) -> String {
    let o = python(&["-c", code]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A wide inventory of runs `(id, elevations in m)` at 0.25 m.
fn write_inventory(path: &Path, runs: &[(&str, &str)]) {
    let rows: Vec<String> = runs.iter().map(|(id, expr)| format!("({id}, {expr})")).collect();
    py(&format!(
        r#"
import math, pyarrow as pa, pyarrow.parquet as pq
runs = [{rows}]
elev = pa.field("item", pa.float64())
schema = pa.schema([pa.field("run_id", pa.string()), pa.field("dx_m", pa.float64()),
    pa.field("left_elev", pa.list_(elev), metadata={{"unit": "m"}}), pa.field("right_elev", pa.list_(elev), metadata={{"unit": "m"}})])
pq.write_table(pa.table({{"run_id": [r[0] for r in runs], "dx_m": [0.25] * len(runs),
    "left_elev": [r[1] for r in runs], "right_elev": [r[1] for r in runs]}}, schema=schema), {path:?})
"#,
        rows = rows.join(", "),
        path = path.display().to_string()
    ));
}

/// A gentle 400 m road (about 1.5 m/km).
const SMOOTH: &str =
    "[0.002 * math.sin(2 * math.pi * k * 0.25 / 7.0) + 0.001 * math.sin(2 * math.pi * k * 0.25 / 2.3) for k in range(1601)]";

/// Rewrites a set's file with pyarrow (`edit` is Python on table `t`), then
/// re-seals the manifest (bytes, CRC32, rows), as a careful tamperer would.
fn tamper_and_reseal(out: &Path, name: &str, edit: &str) {
    let set = std::fs::canonicalize(out.join(".trri/current")).unwrap();
    py(&format!(
        r#"
import json, zlib, pyarrow as pa, pyarrow.compute as pc, pyarrow.parquet as pq
d = {d:?}
p = d + "/{name}.set"
t = pq.read_table(p)
meta = t.schema.metadata
{edit}
t = t.replace_schema_metadata(meta)
pq.write_table(t, p)
m = json.load(open(d + "/manifest.json"))
for f in m["files"]:
    if f["name"] == "{name}":
        b = open(p, "rb").read()
        f["bytes"], f["crc32"], f["rows"] = len(b), "%08x" % zlib.crc32(b), t.num_rows
json.dump(m, open(d + "/manifest.json", "w"))
"#,
        d = set.display().to_string()
    ));
}

#[test]
fn merge_refuses_shards_of_a_replaced_input_and_accepts_one_file_however_it_is_spelled() {
    let dir = outdir("merge-inputs");
    std::fs::create_dir_all(&dir).unwrap();
    let net = dir.join("net.parquet");
    std::fs::copy(repo_path("datasets/demo-network.parquet"), &net).unwrap();
    let shard = |k: u32, input: &str| {
        let out = dir.join(format!("s{k}"));
        let o = Command::new(bin())
            .current_dir(&dir)
            .args(["run", input, "-o", out.to_str().unwrap(), "--shard", &format!("{k}/3"), "--overwrite"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        out
    };
    // The same file as `net.parquet`, `./net.parquet` and an absolute path: one job.
    let spelled = [shard(1, "net.parquet"), shard(2, "./net.parquet"), shard(3, net.to_str().unwrap())];
    let merged = dir.join("merged");
    let mut args = vec!["merge"];
    args.extend(spelled.iter().map(|p| p.to_str().unwrap()));
    args.extend(["-o", merged.to_str().unwrap()]);
    let o = trri(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    // Shard 1 on this season's file; the file then replaced by next season's for shards 2 and 3.
    std::fs::copy(repo_path("datasets/demo-network-next-season.parquet"), &net).unwrap();
    let later = [shard(2, "net.parquet"), shard(3, "net.parquet")];
    let mixed = dir.join("mixed");
    let o = trri(&[
        "merge",
        spelled[0].to_str().unwrap(),
        later[0].to_str().unwrap(),
        later[1].to_str().unwrap(),
        "-o",
        mixed.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("read another input 1") && err.contains("footer CRC32") && err.contains("changed between the shards' runs"),
        "{err}"
    );
    assert!(!mixed.exists(), "nothing is written");
    // Another setting is named by its field.
    let s3 = dir.join("s3-dt");
    let o = Command::new(bin())
        .current_dir(&dir)
        .args(["run", "net.parquet", "-o", s3.to_str().unwrap(), "--shard", "3/3", "--lead-in-s", "0.7"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let o = trri(&["merge", later[0].to_str().unwrap(), s3.to_str().unwrap(), "-o", mixed.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("`settings.lead_in_s` differs"), "{}", stderr(&o));
}

#[test]
fn merge_refuses_an_output_that_is_one_of_its_shards() {
    let dir = outdir("merge-onto-shard");
    let mut shards = Vec::new();
    for k in 1..=2 {
        let out = dir.join(format!("s{k}"));
        assert!(trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--shard", &format!("{k}/2")]).status.success());
        shards.push(out);
    }
    let before = std::fs::read_to_string(shards[0].join("_config.json")).unwrap();
    let o = trri(&["merge", shards[0].to_str().unwrap(), shards[1].to_str().unwrap(), "-o", shards[0].to_str().unwrap(), "--overwrite"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is also the output directory"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(shards[0].join("_config.json")).unwrap(), before, "the shard is untouched");
}

#[test]
fn implausible_indices_are_flagged_warned_and_never_ranked() {
    let dir = outdir("implausible-values");
    std::fs::create_dir_all(&dir).unwrap();
    let inv = dir.join("net.parquet");
    // ±5999 m every sample: no road; beside a real one.
    write_inventory(&inv, &[("'wild'", "[5999.0 * (-1) ** k for k in range(1601)]"), ("'road'", SMOOTH)]);
    let out = dir.join("out");
    let o = trri(&["run", inv.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("flagged `implausible_roughness`") && err.contains("run 'wild'"), "{err}");
    let flags = py(&format!(
        "import pyarrow.parquet as pq\nt = pq.read_table({:?}).to_pylist()\nprint(sorted({{(r['run_id'], 'implausible_roughness' in (r['flags'] or '')) for r in t}}))",
        out.join("intervals.parquet").display().to_string()
    ));
    assert_eq!(flags.trim(), "[('road', False), ('wild', True)]");
    let o = trri(&["rank", out.to_str().unwrap(), "--by", "mri_m_per_km"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("flagged implausible_roughness") && stderr(&o).contains("left out of the tables"), "{}", stderr(&o));
    assert!(!String::from_utf8_lossy(&o.stdout).contains("wild"), "{}", String::from_utf8_lossy(&o.stdout));
}

#[test]
fn a_tampered_and_resealed_result_is_refused_naming_the_row_and_column() {
    let base = outdir("tampered");
    let fresh = |name: &str| {
        let out = base.join(name);
        assert!(trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--interval", "100"]).status.success());
        out
    };
    let cases: [(&str, &str, &str, &[&str]); 5] = [
        (
            "nan",
            "intervals.parquet",
            "v = t.column('mri_m_per_km').to_pylist(); v[1] = float('nan'); t = t.set_column(t.schema.get_field_index('mri_m_per_km'), t.schema.field('mri_m_per_km'), pa.array(v, pa.float64()))",
            &["column 'mri_m_per_km'", "run 'run-0', interval 1", "NaN"],
        ),
        (
            "negative-length",
            "intervals.parquet",
            "v = t.column('to_m').to_pylist(); v[0] = -1000.0; t = t.set_column(t.schema.get_field_index('to_m'), t.schema.field('to_m'), pa.array(v, pa.float64()))",
            &["column 'to_m'", "ends where or before it starts"],
        ),
        ("duplicated", "intervals.parquet", "t = pa.concat_tables([t, t])", &["appears more than once", "run 'run-0'"]),
        (
            "huge",
            "responses.parquet",
            "v = t.column('accel_rms_m_s2').to_pylist(); v[2] = 1e308; t = t.set_column(t.schema.get_field_index('accel_rms_m_s2'), t.schema.field('accel_rms_m_s2'), pa.array(v, pa.float64()))",
            &["column 'accel_rms_m_s2'", "beyond 1e100"],
        ),
        ("no-status", "intervals.parquet", "t = t.drop(['status'])", &["column 'status'", "no such column"]),
    ];
    for (name, file, edit, needles) in cases {
        let out = fresh(name);
        tamper_and_reseal(&out, file, edit);
        for cmd in [&["rank", out.to_str().unwrap(), "--by", "mri_m_per_km"][..], &["fleet", out.to_str().unwrap()][..]] {
            let o = trri(cmd);
            let err = stderr(&o);
            assert_eq!(o.status.code(), Some(2), "{name}: {cmd:?}: {err}");
            assert!(needles.iter().all(|n| err.contains(n)), "{name}: {err}");
            assert!(err.len() < 600, "{name}: a short message, not a query plan: {err}");
            assert!(err.contains(&out.join(file).display().to_string()), "{name}: names the file under the directory given: {err}");
            assert_no_panic_text(&err);
        }
    }
}

#[test]
fn run_ids_of_65536_characters_are_refused_and_wide_cells_are_cut() {
    let dir = outdir("long-ids");
    std::fs::create_dir_all(&dir).unwrap();
    let inv = dir.join("long.parquet");
    write_inventory(&inv, &[("'R' * 65536", SMOOTH)]);
    let out = dir.join("out");
    let o = trri(&["run", inv.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("a run id of 65536 characters") && stderr(&o).contains("at most 1024"), "{}", stderr(&o));
    assert!(stderr(&o).len() < 600);
    assert!(!out.exists());
    // 1024 characters pass, and every table command shows them cut.
    write_inventory(&inv, &[("'R' * 1024", SMOOTH)]);
    let o = trri(&["run", inv.to_str().unwrap(), "-o", out.to_str().unwrap(), "--fleet", &fx("fleet_ok.toml")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o_dir = out.to_str().unwrap();
    for cmd in
        [vec!["rank", o_dir, "--by", "mri_m_per_km"], vec!["compare", o_dir, o_dir], vec!["truck-vs-car", o_dir], vec!["fleet", o_dir]]
    {
        let o = trri(&cmd);
        assert!(o.status.success(), "{cmd:?}: {}", stderr(&o));
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains(&format!("{}…", "R".repeat(59))) && !text.contains(&"R".repeat(61)), "{cmd:?}: {text}");
    }
}

#[test]
fn a_closed_or_full_stderr_never_changes_the_exit_code_or_loses_the_result() {
    let dir = outdir("closed-stderr");
    std::fs::create_dir_all(&dir).unwrap();
    let sh = |cmd: String| {
        let o = Command::new("bash").arg("-c").arg(format!("set -o pipefail; {cmd}")).output().unwrap();
        (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let (inv, b) = (fx("wide.parquet"), bin());
    for (k, tail) in ["2>&1 | true", "2>&1 | head -1 >/dev/null", "2>/dev/full"].iter().enumerate() {
        let out = dir.join(format!("out{k}"));
        let (code, err) = sh(format!("'{b}' run '{inv}' -o '{}' {tail}", out.display()));
        assert_eq!(code, Some(0), "run … {tail}: {err}");
        assert!(trri(&["info", out.to_str().unwrap()]).status.success(), "run … {tail}: the result is published");
    }
    let shards: Vec<PathBuf> = (1..=2)
        .map(|k| {
            let s = dir.join(format!("shard{k}"));
            assert!(trri(&["run", &inv, "-o", s.to_str().unwrap(), "--shard", &format!("{k}/2")]).status.success());
            s
        })
        .collect();
    let merged = dir.join("merged");
    let (code, err) = sh(format!("'{b}' merge '{}' '{}' -o '{}' 2>&1 | true", shards[0].display(), shards[1].display(), merged.display()));
    assert_eq!(code, Some(0), "{err}");
    assert!(trri(&["info", merged.to_str().unwrap()]).status.success());
    let (code, err) = sh(format!("'{b}' rank '{}' --by mri_m_per_km 2>/dev/full | head -1 >/dev/null", merged.display()));
    assert_eq!(code, Some(0), "{err}");
}

#[test]
fn an_infinite_station_in_a_resealed_result_is_refused_before_anything_is_drawn() {
    let out = outdir("infinite-station");
    assert!(trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--interval", "100"]).status.success());
    tamper_and_reseal(
        &out,
        "intervals.parquet",
        "v = t.column('to_m').to_pylist(); v[0] = float('inf'); t = t.set_column(t.schema.get_field_index('to_m'), t.schema.field('to_m'), pa.array(v, pa.float64()))",
    );
    let dir = outdir("infinite-station-plots");
    std::fs::create_dir_all(&dir).unwrap();
    let png = dir.join("h.png");
    let html = dir.join("r.html");
    for cmd in [
        vec!["plot", out.to_str().unwrap(), "--chart", "histogram", "--by", "mri_m_per_km", "-o", png.to_str().unwrap()],
        vec!["report", out.to_str().unwrap(), "-o", html.to_str().unwrap()],
    ] {
        let t0 = Instant::now();
        let o = trri(&cmd);
        assert_eq!(o.status.code(), Some(2), "{cmd:?}: {}", stderr(&o));
        assert!(t0.elapsed() < Duration::from_secs(30), "{cmd:?} took {:?}", t0.elapsed());
        assert!(stderr(&o).contains("column 'to_m'"), "{}", stderr(&o));
    }
    assert!(names(&dir).is_empty(), "left behind: {:?}", names(&dir));
}

#[test]
fn analysis_commands_stop_on_the_first_signal_and_leave_nothing() {
    let (inv, fleet) = crate::robustness::slow_job();
    let out = outdir("signals-analysis");
    let o = trri(&["run", inv.to_str().unwrap(), "-o", out.to_str().unwrap(), "--fleet", fleet.to_str().unwrap(), "--interval", "10"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let dir = outdir("signals-analysis-files");
    std::fs::create_dir_all(&dir).unwrap();
    let report = dir.join("report.html");
    let fleet_csv = dir.join("fleet.csv");
    let plot = dir.join("h.png");
    let cases: [(&str, Vec<&str>); 3] = [
        ("-INT", vec!["report", out.to_str().unwrap(), "-o", report.to_str().unwrap()]),
        ("-TERM", vec!["fleet", out.to_str().unwrap(), "-o", fleet_csv.to_str().unwrap()]),
        ("-INT", vec!["plot", out.to_str().unwrap(), "--chart", "scatter", "-o", plot.to_str().unwrap()]),
    ];
    for (sig, args) in cases {
        let mut child = Command::new(bin()).args(&args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
        // Well after the handlers are installed, well before the command ends (the quickest, plot, takes 0.3 s here).
        std::thread::sleep(Duration::from_millis(80));
        assert!(Command::new("sh").arg("-c").arg(format!("kill {sig} {}", child.id())).status().unwrap().success());
        let t0 = Instant::now();
        let status = child.wait().unwrap();
        assert!(t0.elapsed() < Duration::from_secs(2), "{args:?}: took {:?} after the signal", t0.elapsed());
        let expected = if sig == "-INT" { 130 } else { 143 };
        assert_eq!(status.code(), Some(expected), "{args:?}");
        assert!(names(&dir).is_empty(), "{args:?} left {:?}", names(&dir));
    }
}

#[test]
fn a_full_disk_leaves_no_temporary_file_from_report_plot_or_rank() {
    let out = outdir("full-disk-analysis");
    assert!(trri(&["run", &repo_path("datasets/demo-network.parquet").display().to_string(), "-o", out.to_str().unwrap()])
        .status
        .success());
    let dir = outdir("full-disk-analysis-files");
    std::fs::create_dir_all(&dir).unwrap();
    let o_dir = out.to_str().unwrap().to_string();
    let files = [dir.join("r.html"), dir.join("p.png"), dir.join("rank.csv"), dir.join("rank.parquet")];
    let f = |k: usize| files[k].to_str().unwrap().to_string();
    for args in [
        vec!["report".to_string(), o_dir.clone(), "-o".into(), f(0)],
        vec!["plot".into(), o_dir.clone(), "--chart".into(), "histogram".into(), "-o".into(), f(1)],
        vec!["rank".into(), o_dir.clone(), "--by".into(), "mri_m_per_km".into(), "--top".into(), "100000".into(), "-o".into(), f(2)],
        vec!["rank".into(), o_dir.clone(), "--by".into(), "mri_m_per_km".into(), "--top".into(), "100000".into(), "-o".into(), f(3)],
    ] {
        let quoted: Vec<String> = args.iter().map(|a| format!("'{a}'")).collect();
        let o =
            Command::new("sh").arg("-c").arg(format!("trap '' XFSZ; ulimit -f 4; exec '{}' {}", bin(), quoted.join(" "))).output().unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("File too large") || err.contains("cannot write"), "{args:?}: {err}");
        assert!(!err.contains("DrawingAreaErrorKind") && !err.contains("BackendError("), "no Debug dump: {err}");
        assert!(names(&dir).is_empty(), "{args:?} left {:?}", names(&dir));
    }
}

#[test]
fn merge_past_the_descriptor_limit_says_so() {
    let dir = outdir("emfile");
    let n = 40;
    let shards: Vec<String> = (1..=n)
        .map(|k| {
            let s = dir.join(format!("s{k}"));
            let o = trri(&["run", &fx("wide.parquet"), "-o", s.to_str().unwrap(), "--shard", &format!("{k}/{n}")]);
            assert!(o.status.success(), "{}", stderr(&o));
            format!("'{}'", s.display())
        })
        .collect();
    let merged = dir.join("merged");
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -n 20; exec '{}' merge {} -o '{}'", bin(), shards.join(" "), merged.display()))
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("may open only 20 files at once") && err.contains("ulimit -n"), "{err}");
    assert!(!err.contains("see `trri import`"), "{err}");
    assert!(!merged.exists());
}

#[test]
fn a_large_fleet_is_summarised_on_the_terminal_and_in_the_report() {
    let dir = outdir("large-fleet");
    std::fs::create_dir_all(&dir).unwrap();
    let inv = dir.join("net.parquet");
    write_inventory(&inv, &[("'road'", SMOOTH)]);
    let fleet = dir.join("sweep.toml");
    let sweep =
        "[[vehicle]]\nname = \"truck\"\nk1 = { from = 300, to = 900, steps = 400 }\nk2 = 118\nc = 4.7\nmu = 0.146\nspeeds_kmh = [80]\n";
    std::fs::write(&fleet, sweep).unwrap();
    let out = dir.join("out");
    let o = trri(&["run", inv.to_str().unwrap(), "-o", out.to_str().unwrap(), "--fleet", fleet.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = trri(&["fleet", out.to_str().unwrap(), "--top", "3", "-o", dir.join("fleet.csv").to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let lines = String::from_utf8_lossy(&o.stdout).lines().count();
    assert!(lines < 40, "{lines} lines on the terminal");
    assert!(stderr(&o).contains("the full tables are written by"), "{}", stderr(&o));
    // The file has every row: 400 variants × 3 wheel paths, sorted by k1's value.
    let csv = std::fs::read_to_string(dir.join("fleet.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 1200);
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let k1 = header.iter().position(|h| *h == "k1").expect("vehicle parameters in the file");
    let k1s: Vec<f64> = csv.lines().skip(1).map(|l| l.split(',').nth(k1).unwrap().parse().unwrap()).collect();
    assert!(k1s.windows(2).all(|w| w[0] <= w[1]), "variants sort by k1's value");
    let report = dir.join("r.html");
    let o = trri(&["report", out.to_str().unwrap(), "-o", report.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let size = std::fs::metadata(&report).unwrap().len();
    assert!(size < 2_000_000, "report of {size} bytes");
}

#[test]
fn the_report_escapes_control_and_bidirectional_characters_of_run_ids() {
    let dir = outdir("bidi-report");
    std::fs::create_dir_all(&dir).unwrap();
    let inv = dir.join("net.parquet");
    write_inventory(&inv, &[("'R1\\u202e2R\\x1b[31m\\x00'", SMOOTH), ("'R2'", SMOOTH)]);
    let out = dir.join("out");
    assert!(trri(&["run", inv.to_str().unwrap(), "-o", out.to_str().unwrap(), "--interval", "100"]).status.success());
    let report = dir.join("r.html");
    let o = trri(&["report", out.to_str().unwrap(), "-o", report.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let html = std::fs::read_to_string(&report).unwrap();
    assert!(!html.contains('\u{202e}') && !html.contains('\x1b') && !html.contains('\0'), "raw control or bidi characters in the page");
    assert!(html.contains("R1\\u{202e}2R\\u{1b}[31m\\0"), "shown as escapes");
    let o = trri(&["rank", out.to_str().unwrap(), "--by", "mri_m_per_km"]);
    assert!(!String::from_utf8_lossy(&o.stdout).contains('\u{202e}'));
}

/// Minimum over each 50 m interval of the tyre force per static load,
/// 1 + k1·(y − z_u)/((1+mu)g), of a quarter car driven over `y` (sampled
/// every `dx`, linear between samples) at `v`, by RK4 in the elevation
/// domain from rest: independent of the engine's slope-domain recursion.
fn rk4_min_tyre_force(y: &[f64], dx: f64, (k1, k2, c, mu): (f64, f64, f64, f64), v: f64, interval_m: f64) -> Vec<f64> {
    let g = 9.81;
    let road = |x: f64| {
        let k = ((x / dx).floor() as usize).min(y.len() - 2);
        let t = x / dx - k as f64;
        y[k] + t * (y[k + 1] - y[k])
    };
    // z = [zs, zs', zu, zu'] per unit sprung mass.
    let deriv = |z: [f64; 4], x: f64| {
        let spring = k2 * (z[2] - z[0]) + c * (z[3] - z[1]);
        [z[1], spring, z[3], (-spring + k1 * (road(x) - z[2])) / mu]
    };
    let n_steps = ((y.len() - 1) as f64 * dx / v / 1e-4) as usize;
    let h = (y.len() - 1) as f64 * dx / v / n_steps as f64;
    let mut z = [y[0], 0.0, y[0], 0.0];
    let mut mins = vec![f64::INFINITY; ((y.len() - 1) as f64 * dx / interval_m).ceil() as usize];
    for k in 0..n_steps {
        let t = k as f64 * h;
        let add = |a: [f64; 4], b: [f64; 4], f: f64| [a[0] + f * b[0], a[1] + f * b[1], a[2] + f * b[2], a[3] + f * b[3]];
        let q1 = deriv(z, v * t);
        let q2 = deriv(add(z, q1, h / 2.0), v * (t + h / 2.0));
        let q3 = deriv(add(z, q2, h / 2.0), v * (t + h / 2.0));
        let q4 = deriv(add(z, q3, h), v * (t + h));
        for i in 0..4 {
            z[i] += h / 6.0 * (q1[i] + 2.0 * q2[i] + 2.0 * q3[i] + q4[i]);
        }
        let x = v * (t + h);
        let slot = ((x / interval_m) as usize).min(mins.len() - 1);
        mins[slot] = mins[slot].min(1.0 + k1 * (road(x) - z[2]) / ((1.0 + mu) * g));
    }
    mins
}

#[test]
fn a_profile_built_to_lift_the_tyre_is_flagged_where_an_independent_simulation_lifts_it() {
    let dir = outdir("lift-off");
    std::fs::create_dir_all(&dir).unwrap();
    let inv = dir.join("net.parquet");
    // 200 m flat but for 1 mm waves, and a 10 cm, 1 m cosine bump at 100 m (a curb at speed).
    let bump = "[0.001 * math.sin(2 * math.pi * k * 0.25 / 5.0) + (0.05 * (1 - math.cos(2 * math.pi * (k * 0.25 - 100.0))) if 100.0 <= k * 0.25 <= 101.0 else 0.0) for k in range(801)]";
    let flat = "[0.001 * math.sin(2 * math.pi * k * 0.25 / 5.0) for k in range(801)]";
    write_inventory(&inv, &[("'bump'", bump), ("'flat'", flat)]);
    let y: Vec<f64> = (0..801)
        .map(|k| {
            let x = k as f64 * 0.25;
            let b = if (100.0..=101.0).contains(&x) { 0.05 * (1.0 - (2.0 * std::f64::consts::PI * (x - 100.0)).cos()) } else { 0.0 };
            0.001 * (2.0 * std::f64::consts::PI * x / 5.0).sin() + b
        })
        .collect();
    let car = (653.0, 63.3, 6.0, 0.15);
    let reference = rk4_min_tyre_force(&y, 0.25, car, 80.0 / 3.6, 50.0);
    let lifted: Vec<bool> = reference.iter().map(|&q| q < 0.0).collect();
    assert_eq!(lifted, [false, false, true, false], "the reference: only the bump's interval lifts the car's tyre ({reference:?})");
    let out = dir.join("out");
    let o = trri(&["run", inv.to_str().unwrap(), "-o", out.to_str().unwrap(), "--interval", "50"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("lift a tyre off the road") && stderr(&o).contains("run 'bump'"), "{}", stderr(&o));
    let rows = py(&format!(
        "import duckdb\nfor r in duckdb.sql(\"select run_id, interval_index, bool_or(flags like '%wheel_lift_off') from '{}' where vehicle = 'golden_car' group by all order by all\").fetchall(): print(*r)",
        out.join("responses.parquet").display()
    ));
    let expected: String =
        lifted.iter().enumerate().map(|(i, l)| format!("bump {i} {}\n", if *l { "True" } else { "False" })).collect::<String>()
            + &(0..4).map(|i| format!("flat {i} False\n")).collect::<String>();
    assert_eq!(rows, expected);
    // The spectral method flags where the DLC reaches 1 (2 cm waves near the
    // car's wheel hop), and its rows stay `ok`.
    let waves = dir.join("waves.parquet");
    write_inventory(&waves, &[("'waves'", "[0.02 * math.sin(2 * math.pi * k * 0.25 / 2.2) for k in range(801)]"), ("'flat'", flat)]);
    let spectral = dir.join("spectral");
    assert!(trri(&["run", waves.to_str().unwrap(), "-o", spectral.to_str().unwrap(), "--interval", "50", "--method", "spectral"])
        .status
        .success());
    let check = py(&format!(
        "import duckdb\nprint(duckdb.sql(\"select count(*) filter ((dlc >= 1) != (flags like '%wheel_lift_off')), count(*) filter (status != 'ok'), count(*) filter (dlc >= 1) from '{}'\").fetchall()[0])",
        spectral.join("responses.parquet").display()
    ));
    let (mismatch, not_ok, lifted) = {
        let v: Vec<u64> = check.trim().trim_matches(['(', ')']).split(", ").map(|x| x.parse().unwrap()).collect();
        (v[0], v[1], v[2])
    };
    assert_eq!((mismatch, not_ok), (0, 0), "{check}");
    assert!(lifted >= 1, "the bump's DLC reaches 1 for some row: {check}");
}

/// Regression (fuzzing, `fuzz/regressions/inventory/crash-1a6ba9d1…`): a
/// footer placing the elevation chunks past the end of a truncated file made
/// the decoder read a dictionary page header from whatever bytes were there,
/// and reserve 1 GB for the 134 M doubles it claimed. A chunk past the end is
/// now refused before decoding, naming the file and column.
#[test]
fn a_column_chunk_past_the_end_of_the_file_is_refused_before_decoding() {
    let crash = repo_path("fuzz/regressions/inventory/crash-1a6ba9d1c7884e2f86dd09fdc911cfc46b1ee88b");
    let bytes = bytes::Bytes::from(std::fs::read(&crash).unwrap());
    let label = Path::new("crash.parquet");
    let errors: Vec<String> = match trri::io::inventory::InventoryReader::from_bytes(label, bytes, None) {
        Err(e) => vec![e.to_string()],
        Ok(reader) => reader.take(64).filter_map(|item| item.err().map(|e| e.to_string())).collect(),
    };
    assert!(
        errors
            .iter()
            .any(|e| e.contains("crash.parquet: column 'left_elev'") && e.contains("lies outside the file") && e.contains("truncated")),
        "{errors:?}"
    );
}

/// A dictionary page inside the file whose header claims more values than
/// its bytes hold (written by pyarrow, its num_values patched from 3 to 63)
/// is refused before the decoder sizes a buffer by it.
#[test]
fn a_dictionary_page_claiming_more_values_than_its_bytes_is_refused_before_decoding() {
    let (dir, inv) = patched_dir("dictionary-claims");
    py(&format!(
        r#"{ONE_PATH_SCHEMA}
t = pa.table({{"run_id": ["a"], "dx_m": [0.25], "left_elev": [[0.001, 0.002, 0.003] * 100]}}, schema=schema)
path = {path:?}
pq.write_table(t, path, compression="none", use_dictionary=True)
b = bytearray(open(path, "rb").read())
m = pq.ParquetFile(path).metadata.row_group(0).column(2)
p = m.dictionary_page_offset
def varint(p):
    v, s = 0, 0
    while True:
        x = b[p]; p += 1; v |= (x & 0x7f) << s; s += 7
        if not x & 0x80: return v, p
# PageHeader: walk to field 7 (DictionaryPageHeader), then its field 1 (num_values).
last = 0
while True:
    h = b[p]; p += 1
    fid = last + (h >> 4); last = fid
    if fid == 7:
        assert b[p] == 0x15, hex(b[p])
        v, end = varint(p + 1)
        assert v == 6 and end == p + 2, (v, end)  # zigzag(3)
        b[p + 1] = 126                            # zigzag(63)
        break
    _, p = varint(p)
open(path, "wb").write(bytes(b))
"#,
        path = inv.display().to_string()
    ));
    let err = refused(&dir, &inv);
    assert!(err.contains("column 'left_elev'") && err.contains("claims 63 values in 24 bytes"), "{err}");
}

/// A data page whose first row does not begin a list (its first
/// repetition level patched from 0 to 1, in a pyarrow file) is an error
/// naming the column and row group: the elevations decoded from the levels
/// (issue 24) check what Arrow's list reader checked, and do not shift the
/// rows after it (review of the decoder).
#[test]
fn a_row_that_does_not_begin_a_list_is_an_error_naming_column_and_row_group() {
    let (dir, inv) = patched_dir("first-repetition-level");
    py(&format!(
        r#"{ONE_PATH_SCHEMA}
t = pa.table({{"run_id": ["a", "b"], "dx_m": [0.25, 0.25],
    "left_elev": [[0.001 * i for i in range(300)], [0.002 * i for i in range(300)]]}}, schema=schema)
path = {path:?}
pq.write_table(t, path, compression="none", use_dictionary=False, data_page_version="1.0")
b = bytearray(open(path, "rb").read())
m = pq.ParquetFile(path).metadata.row_group(0).column(2)
p = m.data_page_offset
# The repetition levels: 10 bytes (length prefix), eight bit-packed (0, then 1s), 292 ones.
at = bytes(b[p:p + m.total_compressed_size]).find(bytes.fromhex("0a00000003fe"))
assert at > 0, "repetition levels not found"
b[p + at + 5] = 0xff
open(path, "wb").write(bytes(b))
"#,
        path = inv.display().to_string()
    ));
    let err = refused(&dir, &inv);
    assert!(err.contains("left_elev") && err.contains("row group 0") && err.contains("does not begin a list"), "{err}");
}

/// The schema of the pyarrow inventories patched above: one path, in metres.
const ONE_PATH_SCHEMA: &str = r#"
import pyarrow as pa, pyarrow.parquet as pq
elev = pa.field("item", pa.float64())
schema = pa.schema([pa.field("run_id", pa.string()), pa.field("dx_m", pa.float64()),
    pa.field("left_elev", pa.list_(elev), metadata={"unit": "m"})])"#;

/// A fresh directory for a patched inventory, and the inventory's path in it.
fn patched_dir(name: &str) -> (PathBuf, PathBuf) {
    let dir = outdir(name);
    std::fs::create_dir_all(&dir).unwrap();
    let inv = dir.join("net.parquet");
    (dir, inv)
}

/// Runs `inv`, which must be refused (exit 2, no panic, no output); its message.
fn refused(dir: &Path, inv: &Path) -> String {
    let out = dir.join("out");
    let o = trri(&["run", inv.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_no_panic_text(&err);
    assert!(!out.exists());
    err
}

/// Issue 21: `--interval` takes its unit; `0.1mi` and `528ft` are the same
/// sections as `160.9344` (metres), bit for bit, and a unit it does not know
/// is refused by name.
#[test]
fn interval_with_its_unit_gives_the_sections_of_the_same_length_in_metres() {
    let demo = repo_path("datasets/demo-network.parquet");
    let read = |dir: &std::path::Path| -> Vec<arrow_array::RecordBatch> {
        let f = std::fs::File::open(dir.join("intervals.parquet")).unwrap();
        parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f).unwrap().build().unwrap().map(Result::unwrap).collect()
    };
    let mut tables = Vec::new();
    for interval in ["160.9344", "0.1mi", "528ft", "0.1609344 km"] {
        let out = outdir(&format!("interval-{}", interval.replace([' ', '.'], "_")));
        let o = trri(&["run", demo.to_str().unwrap(), "-o", out.to_str().unwrap(), "--interval", interval]);
        assert!(o.status.success(), "--interval {interval}: {}", stderr(&o));
        let batches: Vec<arrow_array::RecordBatch> = read(&out)
            .into_iter()
            .map(|b| {
                let plain =
                    std::sync::Arc::new(b.schema().as_ref().clone().with_metadata(std::collections::HashMap::<String, String>::new()));
                b.with_schema(plain).unwrap()
            })
            .collect();
        tables.push((interval, batches));
        let _ = std::fs::remove_dir_all(&out);
    }
    let (_, metres) = &tables[0];
    assert!(metres.iter().map(|b| b.num_rows()).sum::<usize>() > 100);
    for (interval, t) in &tables[1..] {
        assert_eq!(t, metres, "--interval {interval} gives other sections than --interval 160.9344");
    }
    let out = outdir("interval-furlongs");
    let o = trri(&["run", demo.to_str().unwrap(), "-o", out.to_str().unwrap(), "--interval", "1furlong"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("unknown unit 'furlong' (expected m, km, ft or mi)"), "{}", stderr(&o));
    assert!(!out.exists());
}

/// Issue 21: an analysis command never replaces a file without `--overwrite`
/// (last season's report is not lost to a repeated command line), and
/// refuses before it writes anything.
#[test]
fn analysis_outputs_are_not_replaced_without_overwrite() {
    let demo = repo_path("datasets/demo-network.parquet");
    let out = outdir("no-replace");
    assert!(trri(&["run", demo.to_str().unwrap(), "-o", out.to_str().unwrap()]).status.success());
    let dir = out.to_str().unwrap();
    let keep = |name: &str| {
        let p = crate::common::scratch().join(format!("trri-no-replace-{}-{name}", std::process::id()));
        std::fs::write(&p, "last season's file").unwrap();
        p
    };
    let (table, page, chart, hist) = (keep("worst.csv"), keep("report.html"), keep("strip.svg"), keep("hist.svg"));
    let (table_s, page_s, chart_s, hist_s) =
        (table.to_str().unwrap(), page.to_str().unwrap(), chart.to_str().unwrap(), hist.to_str().unwrap());
    let commands: Vec<Vec<&str>> = vec![
        vec!["rank", dir, "--by", "mri_m_per_km", "-o", table_s],
        vec!["rank", dir, "--by", "mri_m_per_km", "--plot", hist_s],
        vec!["report", dir, "-o", page_s],
        vec!["plot", dir, "--chart", "strip", "-o", chart_s],
        vec!["fleet", dir, "-o", table_s],
        vec!["truck-vs-car", dir, "-o", table_s],
        vec!["compare", dir, dir, "-o", table_s],
    ];
    for args in &commands {
        let o = trri(args);
        assert_eq!(o.status.code(), Some(2), "{args:?} should refuse: {}", stderr(&o));
        assert!(stderr(&o).contains("exists already; pass --overwrite to replace it (nothing was written)"), "{args:?}: {}", stderr(&o));
        for p in [&table, &page, &chart, &hist] {
            assert_eq!(std::fs::read_to_string(p).unwrap(), "last season's file", "{args:?} changed {}", p.display());
        }
    }
    for args in &commands {
        let mut with = args.clone();
        with.push("--overwrite");
        let o = trri(&with);
        assert!(o.status.success(), "{with:?}: {}", stderr(&o));
    }
    assert_ne!(std::fs::read_to_string(&page).unwrap(), "last season's file");
    for p in [&table, &page, &chart, &hist] {
        let _ = std::fs::remove_file(p);
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// Issue 21: elevations in metres imported as millimetres give an IRI no road
/// has (0.004 m/km for profile_1, 0.26 in/mi): `trri import` says so, naming the
/// file and the likely mistake, and `trri run` repeats it in its warnings;
/// read in the right unit, neither warns.
#[test]
fn metres_imported_as_millimetres_warn_at_import_and_run() {
    let src = repo_path("datasets/real/profile_1.txt");
    let dir = outdir("unit-doubt");
    std::fs::create_dir_all(&dir).unwrap();
    for (unit, doubted) in [("mm", true), ("m", false)] {
        let inv = dir.join(format!("as-{unit}.parquet"));
        let o = trri(&["import", src.to_str().unwrap(), "-o", inv.to_str().unwrap(), "--elev-unit", unit, "--station-unit", "m"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let said = stderr(&o).contains("profile_1.txt: median IRI") && stderr(&o).contains("metres read as millimetres");
        assert_eq!(said, doubted, "import --elev-unit {unit}: {}", stderr(&o));
        let out = dir.join(format!("out-{unit}"));
        let o = trri(&["run", inv.to_str().unwrap(), "-o", out.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        let said = stderr(&o).contains("median IRI beyond any paved road; run 'profile_1'") && stderr(&o).contains("--elev-unit");
        assert_eq!(said, doubted, "run of the --elev-unit {unit} import: {}", stderr(&o));
        // Every computed interval of the run carries the flag; the report puts the warning first.
        let flags = crate::cli::python(&[
            "-c",
            "import sys, pyarrow.parquet as pq; t = pq.read_table(sys.argv[1]); print(sorted({(s, f) for s, f in zip(t.column('status').to_pylist(), t.column('flags').to_pylist())}))",
            out.join("intervals.parquet").to_str().unwrap(),
        ]);
        let flags = String::from_utf8_lossy(&flags.stdout).to_string();
        assert_eq!(flags.contains("unit_doubt"), doubted, "{flags}");
        let page = dir.join(format!("report-{unit}.html"));
        let o = trri(&["report", out.to_str().unwrap(), "-o", page.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        let html = std::fs::read_to_string(&page).unwrap();
        assert_eq!(html.contains("class=\"warn\"") && html.contains("unit"), doubted, "the report's warning");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
