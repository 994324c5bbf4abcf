//! `trri run --indices LIST`: a job computes, and writes, only the indices
//! asked for; the others' columns are absent (never zeros), `trri.config`
//! says which were computed, and the values computed are those of the job
//! that computes every index.

use crate::cli::{outdir, stderr, trri};
use crate::common::{repo_path, ResultTable};

/// The columns of a result file, by name.
fn columns(t: &ResultTable) -> Vec<String> {
    t.batch.schema().fields().iter().map(|f| f.name().clone()).collect()
}

/// The largest relative difference between two files' column `name`, row by row (both nulls at the same rows).
fn worst(a: &ResultTable, b: &ResultTable, name: &str) -> f64 {
    let (x, y) = (a.f64s(name), b.f64s(name));
    assert_eq!(x.len(), y.len(), "{name}: rows");
    x.iter()
        .zip(&y)
        .map(|(p, q)| match (p, q) {
            (Some(p), Some(q)) => crate::common::rel_diff(*p, *q, 1e-12),
            (None, None) => 0.0,
            _ => panic!("{name}: null in one file only"),
        })
        .fold(0.0, f64::max)
}

/// `--indices iri,mri` (a federal IRI run) and `--indices fleet` (a fleet
/// study) on the bundled network against the job computing everything:
/// only the asked columns, the same values (the plan's series hold fewer
/// vehicles, so chunks may differ: within 1e-6), the choice in trri.config,
/// and the analysis commands working on what is there.
#[test]
fn indices_asked_are_the_only_columns_written_with_the_full_jobs_values() {
    let out = outdir("indices-selection");
    let inv = repo_path("datasets/demo-network.parquet");
    let job = |name: &str, extra: &[&str]| {
        let dir = out.join(name);
        let mut args = vec!["run", inv.to_str().unwrap(), "-o", dir.to_str().unwrap()];
        args.extend(extra);
        let o = trri(&args);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        dir
    };
    let all = job("all", &[]);
    let iri = job("iri", &["--indices", "iri,mri"]);
    let fleet = job("fleet", &["--indices", "fleet"]);
    let read = |dir: &std::path::Path, f: &str| ResultTable::read(&dir.join(f));
    let (all_i, all_r) = (read(&all, "intervals.parquet"), read(&all, "responses.parquet"));

    // IRI and MRI only.
    let (iri_i, iri_r) = (read(&iri, "intervals.parquet"), read(&iri, "responses.parquet"));
    let cols = columns(&iri_i);
    for c in ["iri_left_m_per_km", "iri_right_m_per_km", "mri_m_per_km", "run_id", "from_mp", "status"] {
        assert!(cols.iter().any(|x| x == c), "iri,mri writes {c}: {cols:?}");
    }
    for absent in ["hri_m_per_km", "trri_m_s2", "trri_td_m_s2", "iso8608_gd_n0_m3", "iso8608_class"] {
        assert!(!cols.iter().any(|x| x == absent), "iri,mri does not write {absent}");
    }
    assert!(!cols.iter().any(|x| x.starts_with("rmsva_") || x.starts_with("mava_")), "no RMSVA family: {cols:?}");
    assert_eq!(iri_i.batch.num_rows(), all_i.batch.num_rows());
    for c in ["iri_left_m_per_km", "iri_right_m_per_km", "mri_m_per_km"] {
        let e = worst(&all_i, &iri_i, c);
        eprintln!("--indices iri,mri: {c} within {e:.1e} of the full job");
        assert!(e <= 1e-6, "{c}: {e}");
    }
    assert_eq!(iri_i.strings("status"), all_i.strings("status"), "the same statuses (the absent indices name no reason)");
    assert_eq!(iri_r.batch.num_rows(), 0, "no fleet: responses.parquet has no rows");
    assert!(!columns(&iri_r).iter().any(|c| c == "dlc" || c == "accel_rms_m_s2"), "and no response index columns");
    let cfg: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(iri.join("_config.json")).unwrap()).unwrap();
    assert_eq!(cfg["settings"]["indices"], serde_json::json!(["iri", "mri"]));
    assert_eq!(cfg["fleet"].as_array().map(Vec::len), Some(0), "no fleet entry recorded where none was computed");

    // The fleet only: the same responses, no interval index.
    let (fl_i, fl_r) = (read(&fleet, "intervals.parquet"), read(&fleet, "responses.parquet"));
    let cols = columns(&fl_i);
    assert!(!cols.iter().any(|c| c.ends_with("_m_per_km") || c.starts_with("trri") || c.starts_with("iso8608")), "{cols:?}");
    assert_eq!(fl_r.batch.num_rows(), all_r.batch.num_rows());
    for c in ["ars_m_per_km", "accel_rms_m_s2", "accel_peak_m_s2", "dlc", "road_stress_factor"] {
        let e = worst(&all_r, &fl_r, c);
        eprintln!("--indices fleet: {c} within {e:.1e} of the full job");
        assert!(e <= 1e-6, "{c}: {e}");
    }
    assert_eq!(fl_r.strings("vehicle"), all_r.strings("vehicle"));

    // What is there can be ranked and reported; what is not is named.
    let rank = trri(&["rank", iri.to_str().unwrap(), "--by", "mri_m_per_km"]);
    assert!(rank.status.success(), "{}", stderr(&rank));
    let rank = trri(&["rank", iri.to_str().unwrap(), "--by", "trri_m_s2"]);
    assert!(!rank.status.success() && stderr(&rank).contains("rerun it with trri among --indices"), "{}", stderr(&rank));
    let f = trri(&["fleet", iri.to_str().unwrap()]);
    assert!(!f.status.success() && stderr(&f).contains("rerun it with fleet among --indices"), "{}", stderr(&f));
    let info = trri(&["info", iri.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&info.stdout).contains("indices iri,mri"), "info says what was computed");
    let page = out.join("iri.html");
    let r = trri(&["report", iri.to_str().unwrap(), "-o", page.to_str().unwrap()]);
    assert!(r.status.success(), "the report of an IRI-only set: {}", stderr(&r));
}

/// Options that would do nothing under the indices asked are refused, naming the fix.
#[test]
fn indices_without_fleet_refuse_the_fleets_options() {
    let out = outdir("indices-refused");
    let inv = repo_path("datasets/demo-network.parquet");
    let o = out.join("x");
    for (extra, says) in [
        (&["--indices", "iri", "--hotspots"][..], "--hotspots"),
        (&["--indices", "iri", "--method", "spectral"][..], "--method spectral"),
        (&["--indices", "iri,ride"][..], "known: iri, mri"),
        (&["--indices", ""][..], "empty"),
    ] {
        let mut args = vec!["run", inv.to_str().unwrap(), "-o", o.to_str().unwrap()];
        args.extend(extra);
        let r = trri(&args);
        assert!(!r.status.success(), "{extra:?} accepted");
        assert!(stderr(&r).contains(says), "{extra:?}: {}", stderr(&r));
        assert!(!o.join("intervals.parquet").exists(), "{extra:?}: nothing written");
    }
}
