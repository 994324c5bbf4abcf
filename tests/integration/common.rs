//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Path of a file in the repository.
pub fn repo_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// This test process's scratch directory, `<target>/tmp/trri-tests/<pid>-<time>`,
/// under which every integration test writes its files. Its `.owner` file
/// is locked (`flock`) for the process's life; the directory is removed when
/// the process exits, and the first use of one removes those of test
/// processes that are gone (killed, or aborted by a panic), so that repeated
/// runs never fill the machine's temporary directory.
pub fn scratch() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    static OWNER: OnceLock<std::fs::File> = OnceLock::new();
    DIR.get_or_init(|| {
        let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("trri-tests");
        remove_dead_scratch(&root);
        // The time too: a pid names one process only within its pid namespace.
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        let name = format!("{}-{nanos:x}", std::process::id());
        // Locked under a name the sweep passes by while young, then renamed
        // into place: a directory under its final name always has its lock held.
        let (claim, dir) = (root.join(format!(".new-{name}")), root.join(&name));
        std::fs::create_dir_all(&claim).unwrap_or_else(|e| panic!("cannot create {}: {e}", claim.display()));
        let owner = lock_owner(&claim).unwrap_or_else(|| panic!("cannot lock {}/.owner", claim.display()));
        std::fs::rename(&claim, &dir).unwrap_or_else(|e| panic!("cannot rename {} into place: {e}", claim.display()));
        let _ = OWNER.set(owner);
        extern "C" fn remove_at_exit() {
            if let Some(dir) = DIR.get() {
                let _ = std::fs::remove_dir_all(dir);
            }
        }
        // SAFETY: registers a function without arguments that only removes files.
        unsafe { libc::atexit(remove_at_exit) };
        dir
    })
}

/// `dir/.owner`, created if need be and locked (exclusive, without
/// waiting): `None` where another open file holds its lock.
fn lock_owner(dir: &Path) -> Option<std::fs::File> {
    use std::os::fd::AsRawFd;
    let f = std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(dir.join(".owner")).ok()?;
    // SAFETY: flock on a descriptor this function owns; no memory is passed.
    (unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0).then_some(f)
}

/// Removes the scratch directories of test processes that no longer run:
/// those whose `.owner` lock nobody holds (the kernel releases a dead
/// process's locks, whatever its pid namespace: a pid told no such thing
/// across containers sharing the target directory), and claims (`.new-…`)
/// or directories without an owner a minute old (a live process renames
/// its claim at once; directories of older test builds have no owner).
/// (`flock` on NFS is emulated with POSIX locks, which one process's probe
/// of its own file would release: keep the target directory local.)
pub fn remove_dead_scratch(root: &Path) {
    let Ok(entries) = std::fs::read_dir(root) else { return };
    for e in entries.flatten() {
        let dir = e.path();
        // A live owner's lock, this process's own included, keeps its directory.
        if !dir.is_dir() {
            continue;
        }
        let old = || e.metadata().and_then(|m| m.modified()).ok().and_then(|t| t.elapsed().ok()).is_some_and(|age| age.as_secs() >= 60);
        let claim = e.file_name().to_string_lossy().starts_with(".new-");
        let dead = if dir.join(".owner").exists() { (!claim || old()) && lock_owner(&dir).is_some() } else { old() };
        if dead {
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
}

/// Runs one series through the engine on the CPU backend with a fixed chunk length:
/// per variant, the sums of each slot.
pub fn integrate_series(
    series: &[f32],
    vars: &[trri::engine::Variant],
    segs: &[trri::engine::Segment],
    n_slots: usize,
    chunk: usize,
) -> Vec<Vec<trri::engine::Sums>> {
    let mut plan = trri::engine::LanePlan::new();
    plan.add(series, vars.to_vec(), segs.to_vec(), n_slots, chunk);
    trri::engine::execute(&trri::engine::Backend::cpu(), &plan, &trri::interrupt::Cancel::new()).unwrap().remove(0)
}

/// Relative difference, with an absolute floor for values near zero.
pub fn rel_diff(a: f64, b: f64, abs_floor: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(abs_floor)
}

/// Deterministic xorshift-based normal samples for synthetic profiles.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// IRI [m/km] per reporting interval by the standard quarter-car algorithm,
/// written here independently of the engine, with its own discretisation
/// (RK4 over 64 sub-steps per sample instead of the engine's Padé matrix
/// exponential) and the conventions of the public "precise IRI" code:
/// * slopes over the 250 mm base, `ibase = max(round(0.25/dx), 1)`;
/// * initial z1 = z3 = slope over the first 11.11 m (0.5 s at 80 km/h), by
///   linear interpolation, or over the whole profile when it is shorter;
/// * step k (spanning `[x_k, x_k+ibase]`) counts in the interval holding its
///   midpoint `x0 + (k + ibase/2)·dx`; intervals are `[from, to)`, the last
///   also holds its end.
pub fn independent_iri(y: &[f64], dx: f64, x0: f64, bounds: &[(f64, f64)]) -> Vec<f64> {
    let mut sum = vec![0.0; bounds.len()];
    let mut count = vec![0usize; bounds.len()];
    let last = bounds.len() - 1;
    for (x, r) in independent_iri_steps(y, dx, x0) {
        if let Some(b) = bounds.iter().enumerate().position(|(i, &(lo, hi))| x >= lo && (x < hi || (i == last && x <= hi + 1e-9))) {
            sum[b] += r;
            count[b] += 1;
        }
    }
    sum.iter().zip(&count).map(|(s, &c)| if c > 0 { 1000.0 * s / c as f64 } else { f64::NAN }).collect()
}

/// Interval bounds of fixed `length` from `start` covering `[start, end]`,
/// a tail shorter than half an interval merged into the one before: the
/// rule stated in SPEC §10, written out here for the tests.
pub fn fixed_bounds(start: f64, end: f64, length: f64) -> Vec<(f64, f64)> {
    let n_full = ((end - start) / length + 1e-9).floor() as usize;
    let mut b: Vec<(f64, f64)> = (0..n_full).map(|k| (start + k as f64 * length, start + (k + 1) as f64 * length)).collect();
    let tail = end - start - n_full as f64 * length;
    if tail >= 0.5 * length || b.is_empty() {
        b.push((start + n_full as f64 * length, end));
    } else if tail > 1e-9 {
        b.last_mut().unwrap().1 = end;
    }
    b
}

/// The rows of a result file: every column read through the parquet crate,
/// floats as `Option<f64>`, strings as `Option<String>`.
pub struct ResultTable {
    pub batch: arrow_array::RecordBatch,
}

impl ResultTable {
    pub fn read(path: &std::path::Path) -> Self {
        let f = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let builder = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f).unwrap();
        let schema = builder.schema().clone();
        let batches: Vec<_> = builder.build().unwrap().map(|b| b.unwrap()).collect();
        // (A file of no rows has no batch: its schema still names the columns.)
        ResultTable { batch: arrow_select::concat::concat_batches(&schema, &batches).unwrap() }
    }
    pub fn f64s(&self, name: &str) -> Vec<Option<f64>> {
        use arrow_array::Array;
        let c = self.batch.column_by_name(name).unwrap_or_else(|| panic!("no column {name}"));
        let a = c.as_any().downcast_ref::<arrow_array::Float64Array>().unwrap_or_else(|| panic!("{name} is not f64"));
        (0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i))).collect()
    }
    pub fn strings(&self, name: &str) -> Vec<Option<String>> {
        use arrow_array::Array;
        let c = self.batch.column_by_name(name).unwrap_or_else(|| panic!("no column {name}"));
        let a = c.as_any().downcast_ref::<arrow_array::StringArray>().unwrap_or_else(|| panic!("{name} is not utf8"));
        (0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i).to_string())).collect()
    }
}

/// The IRI car's rectified slope step by step, written independently of the
/// engine as [`independent_iri`] is (RK4 in 64 substeps, the same lead-in and
/// attribution): per step, its span's midpoint station and |z3 − z1|.
pub fn independent_iri_steps(y: &[f64], dx: f64, x0: f64) -> Vec<(f64, f64)> {
    independent_states(y, dx, x0, (653.0, 63.3, 6.0, 0.15), 80.0 / 3.6).into_iter().map(|(x, z)| (x, (z[2] - z[0]).abs())).collect()
}

/// A quarter car's state step by step (slope form, SPEC §3: z1, ż1, z3, ż3
/// as slopes and their time rates), written independently of the engine as
/// [`independent_iri`] is: RK4 in 64 substeps, initial z1 = z3 = the slope
/// over the first 0.5 s, a step counted at its span's midpoint. `(k1, k2,
/// c, mu)` per unit sprung mass; `v` [m/s].
pub fn independent_states(y: &[f64], dx: f64, x0: f64, (k1, k2, c, mu): (f64, f64, f64, f64), v: f64) -> Vec<(f64, [f64; 4])> {
    let deriv = |z: [f64; 4], s: f64| -> [f64; 4] {
        [z[1], -k2 * z[0] - c * z[1] + k2 * z[2] + c * z[3], z[3], (k2 * z[0] + c * z[1] - (k1 + k2) * z[2] - c * z[3] + k1 * s) / mu]
    };
    let h = dx / v / 64.0;
    let add = |a: [f64; 4], b: [f64; 4], f: f64| [a[0] + f * b[0], a[1] + f * b[1], a[2] + f * b[2], a[3] + f * b[3]];
    let ibase = ((0.25 / dx).round() as usize).max(1);
    let lead = 0.5 * v;
    let n = y.len();
    let p = lead / dx;
    let i = p.floor() as usize;
    let s0 = if lead <= (n - 1) as f64 * dx {
        let yl = if i + 1 < n { y[i] + (p - i as f64) * (y[i + 1] - y[i]) } else { y[n - 1] };
        (yl - y[0]) / lead
    } else {
        (y[n - 1] - y[0]) / ((n - 1) as f64 * dx)
    };
    let mut z = [s0, 0.0, s0, 0.0];
    let mut out = Vec::with_capacity(n);
    for k in 0..n.saturating_sub(ibase) {
        let s = (y[k + ibase] - y[k]) / (ibase as f64 * dx);
        for _ in 0..64 {
            let q1 = deriv(z, s);
            let q2 = deriv(add(z, q1, h / 2.0), s);
            let q3 = deriv(add(z, q2, h / 2.0), s);
            let q4 = deriv(add(z, q3, h), s);
            for i in 0..4 {
                z[i] += h / 6.0 * (q1[i] + 2.0 * q2[i] + 2.0 * q3[i] + q4[i]);
            }
        }
        out.push((x0 + (k as f64 + ibase as f64 / 2.0) * dx, z));
    }
    out
}

/// Continuous IRI at `station` over base `b` from [`independent_iri_steps`]: the mean over
/// steps whose midpoint lies in [station − b/2, station + b/2), × 1000 [m/km].
pub fn independent_continuous(steps: &[(f64, f64)], station: f64, b: f64) -> f64 {
    let (lo, hi) = (station - b / 2.0, station + b / 2.0);
    let inside: Vec<f64> = steps.iter().filter(|(x, _)| *x >= lo - 1e-9 && *x < hi - 1e-9).map(|s| s.1).collect();
    1000.0 * inside.iter().sum::<f64>() / inside.len() as f64
}

/// Regression (test processes left 11 GB of directories in /tmp): a scratch
/// directory whose owner is gone is removed, a running one's is kept; and
/// (a review of the pid check) an owner in another pid namespace, whose pid
/// means nothing here, is told by its lock.
#[test]
fn scratch_of_a_test_process_that_is_gone_is_removed_and_a_running_ones_kept() {
    let mine = scratch();
    assert!(mine.starts_with(env!("CARGO_TARGET_TMPDIR")), "{} is not under the target directory", mine.display());
    let root = mine.parent().unwrap();
    let tag = format!("{}-test", std::process::id());
    let (gone_dir, running_dir) = (root.join(format!("{tag}-gone")), root.join(format!("{tag}-running")));
    for d in [&gone_dir, &running_dir] {
        std::fs::create_dir_all(d.join("out")).unwrap();
    }
    // An owner that died left its file unlocked; a running one holds its lock
    // (another open file, as another process's would be).
    drop(lock_owner(&gone_dir).unwrap());
    let running = lock_owner(&running_dir).unwrap();
    remove_dead_scratch(root);
    let kept = running_dir.exists();
    drop(running);
    remove_dead_scratch(root);
    assert!(!gone_dir.exists(), "{} outlived its owner", gone_dir.display());
    assert!(kept, "{} was removed while its owner ran", running_dir.display());
    assert!(!running_dir.exists(), "{} outlived its owner", running_dir.display());
    assert!(mine.exists(), "this process's own scratch was removed");
}
