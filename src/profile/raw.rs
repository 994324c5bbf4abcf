//! One measured run as read from a file, in metres, and its preparation
//! onto a uniform grid (SPEC §4.1–4.2): geometry checked, irregular
//! stations resampled, holes left as dropouts.

use super::limits::{check_dx, check_station, Limits, MAX_STATION_M};
use super::{median_spacing, resample_uniform, RunProfile, PLAUSIBLE_ELEVATION_M};

/// Stations of a run: a uniform grid or explicit (irregular) positions.
#[derive(Debug, Clone, PartialEq)]
pub enum Stations {
    /// `start + k·dx` [m].
    Uniform { start_m: f64, dx_m: f64 },
    /// Strictly increasing stations [m], one per sample.
    Irregular(Vec<f64>),
}

/// One measured run as read from a file, in metres, before preparation.
#[derive(Debug, Clone, PartialEq)]
pub struct RawRun {
    pub run_id: String,
    pub stations: Stations,
    pub left: Option<Vec<f64>>,
    pub right: Option<Vec<f64>>,
    /// Passthrough (column or header keyword, value).
    pub metadata: Vec<(String, String)>,
}

impl RawRun {
    pub fn len(&self) -> usize {
        self.left.as_ref().or(self.right.as_ref()).map_or(0, Vec::len)
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl RawRun {
    /// Validates the run and brings it onto a uniform grid (`dx` override or,
    /// for irregular stations, their median spacing), SPEC §4.1–4.2.
    pub fn to_profile(&self, dx: Option<f64>) -> Result<RunProfile, String> {
        self.clone().into_profile(dx, 1.0, &Limits::default())
    }

    /// [`RawRun::to_profile`], reusing the run's buffers. Resampled points
    /// between stations more than `max_gap_m` apart are dropouts (NaN), so a
    /// hole in irregular stations is not bridged silently. The geometry is
    /// checked against `limits` before anything is resampled.
    pub fn into_profile(self, dx: Option<f64>, max_gap_m: f64, limits: &Limits) -> Result<RunProfile, String> {
        let (l, r) = (self.left.as_ref(), self.right.as_ref());
        if let (Some(l), Some(r)) = (l, r) {
            if l.len() != r.len() {
                return Err(format!(
                    "left_elev has {} samples but right_elev has {}; both wheel paths must share stations",
                    l.len(),
                    r.len()
                ));
            }
        }
        let n = self.len();
        if n < 2 {
            return Err(format!("{n} samples: a run needs at least 2"));
        }
        if ![l, r].iter().flatten().any(|p| p.iter().any(|y| y.abs() <= PLAUSIBLE_ELEVATION_M)) {
            return Err(format!(
                "no valid elevation sample (all NaN/null, or beyond ±{} m: check the elevation unit)",
                PLAUSIBLE_ELEVATION_M
            ));
        }
        if let Some(d) = dx {
            check_dx("--dx", d)?;
        }
        match &self.stations {
            Stations::Uniform { start_m, dx_m } => {
                let (start_m, dx_m) = (*start_m, *dx_m);
                check_dx("dx_m", dx_m)?;
                check_station("start_station_m", start_m)?;
                let span = (n - 1) as f64 * dx_m;
                check_station("the run's end station", start_m + span)?;
                limits.check_grid(span, dx.unwrap_or(dx_m))?;
                check_resample(n, span, dx)?;
                let resample = resampled_dx(dx, dx_m);
                let grid = |y: Vec<f64>| match resample {
                    Some(d) => {
                        let x: Vec<f64> = (0..y.len()).map(|i| start_m + i as f64 * dx_m).collect();
                        resample_uniform(&x, &y, d, hole_threshold(max_gap_m, dx_m))
                    }
                    None => y,
                };
                Ok(RunProfile {
                    dx: resample.unwrap_or(dx_m),
                    start_station_m: start_m,
                    left: self.left.map(grid),
                    right: self.right.map(grid),
                })
            }
            Stations::Irregular(x) => {
                if x.len() != n {
                    return Err(format!("station_m has {} values but the elevations have {n}", x.len()));
                }
                if let Some(i) = x.iter().position(|v| !(v.abs() <= MAX_STATION_M)) {
                    check_station(&format!("station_m[{i}]"), x[i])?;
                }
                if let Some(i) = x.windows(2).position(|w| !(w[1] > w[0])) {
                    let what = if x[i + 1] == x[i] { "duplicate" } else { "decreasing" };
                    return Err(format!(
                        "{what} station at index {}: {} m after {} m (stations must strictly increase)",
                        i + 1,
                        x[i + 1],
                        x[i]
                    ));
                }
                let median = median_spacing(x).unwrap_or(1.0);
                check_dx("the median station spacing", median)?;
                let d = dx.unwrap_or(median);
                limits.check_grid(x[n - 1] - x[0], d)?;
                check_resample(n, x[n - 1] - x[0], Some(d))?;
                let hole = hole_threshold(max_gap_m, median);
                Ok(RunProfile {
                    dx: d,
                    start_station_m: x[0],
                    left: l.map(|y| resample_uniform(x, y, d, hole)),
                    right: r.map(|y| resample_uniform(x, y, d, hole)),
                })
            }
        }
    }
}

/// Station spacing beyond which resampling leaves a dropout instead of
/// interpolating: the bridging limit, but never below three typical spacings
/// (coarse but regular stations are not holes).
/// The spacing a uniformly sampled run is resampled to: `--dx` where it
/// differs from the run's `dx_m` by more than 1e-9 of it (nearer, the run
/// keeps its own samples and `dx_m`).
pub fn resampled_dx(requested: Option<f64>, dx_m: f64) -> Option<f64> {
    requested.filter(|d| (d - dx_m).abs() > 1e-9 * dx_m)
}

fn hole_threshold(max_gap_m: f64, spacing_m: f64) -> f64 {
    max_gap_m.max(3.0 * spacing_m)
}

/// Refuses resampling that would multiply a run's samples beyond reason
/// (a typo in `--dx`, or stations in the wrong unit).
fn check_resample(n: usize, length_m: f64, dx: Option<f64>) -> Result<(), String> {
    if let Some(d) = dx {
        let points = length_m / d + 1.0;
        if points > 64.0 * n as f64 + 1e6 {
            return Err(format!(
                "resampling {n} samples over {length_m:.1} m at {d} m would make {points:.3e} points; check --dx and the station unit"
            ));
        }
    }
    Ok(())
}
