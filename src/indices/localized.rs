//! Continuous IRI over a short moving base and the areas of localized
//! roughness (SPEC §5.2), as ProVAL's smoothness assurance reports them.
//!
//! The IRI car runs over each wheel path exactly as for the intervals (same
//! lead-in, same enveloping), its sums kept per *cell*: the run cut at
//! multiples of `step` from its first station. A window of base B = k·step
//! is k consecutive cells, so the value at station s (the mean rectified
//! slope of the steps whose span midpoint lies in [s − B/2, s + B/2), × 1000)
//! is exact, and no per-step signal is ever written out.

use super::intervals::Interval;
use crate::engine::Sums;

/// The default limit of an area: 170 in/mi, FHWA's "poor" IRI (HPMS Field
/// Manual, 2016: IRI > 170 in/mi is poor) [m/km].
pub const DEFAULT_THRESHOLD_M_PER_KM: f64 = 170.0 * 0.0254 / crate::profile::units::METRES_PER_MILE * 1000.0;

/// A roughness with its unit: `170in/mi`, `2.7m/km` (or `mm/m`, the same).
///
/// ```
/// use trri::indices::localized::parse_roughness;
/// assert!((parse_roughness("170in/mi").unwrap() - 2.6831).abs() < 1e-4);
/// assert_eq!(parse_roughness("2.7m/km").unwrap(), 2.7);
/// assert!(parse_roughness("170").unwrap_err().contains("unit"));
/// ```
pub fn parse_roughness(text: &str) -> Result<f64, String> {
    let t = text.trim();
    let (number, per) = if let Some(n) = t.strip_suffix("in/mi") {
        (n, 0.0254 / crate::profile::units::METRES_PER_MILE * 1000.0)
    } else if let Some(n) = t.strip_suffix("m/km").or_else(|| t.strip_suffix("mm/m")) {
        (n, 1.0)
    } else {
        return Err(format!("'{text}': give a roughness with its unit, for example 170in/mi or 2.7m/km"));
    };
    match number.trim().parse::<f64>() {
        Ok(v) if v > 0.0 && v.is_finite() => Ok(v * per),
        _ => Err(format!("'{text}': not a roughness > 0 (for example 170in/mi or 2.7m/km)")),
    }
}

/// A window's value needs this share of its steps simulated (not in a dropout).
pub const MIN_SIMULATED_FRACTION: f64 = 0.9;

/// Stations per base by default (a 25-ft base: a value every 5 ft).
pub const DEFAULT_STEPS_PER_BASE: usize = 5;

/// What `--continuous` asks for (recorded in `trri.config`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContinuousSettings {
    /// Base length B [m].
    pub base_m: f64,
    /// Distance between stations [m]; B is a whole number of steps.
    pub step_m: f64,
    /// An area is where the continuous value exceeds this [m/km].
    pub threshold_m_per_km: f64,
}

impl ContinuousSettings {
    /// Checks that the base is a whole number (≥ 1) of steps; `None` step: base / 5.
    ///
    /// ```
    /// use trri::indices::localized::ContinuousSettings;
    /// let c = ContinuousSettings::new(7.62, None, 2.68).unwrap();
    /// assert!((c.step_m - 1.524).abs() < 1e-12);
    /// assert_eq!(c.steps_per_base(), 5);
    /// assert!(ContinuousSettings::new(7.62, Some(2.0), 2.68).unwrap_err().contains("whole number"));
    /// ```
    pub fn new(base_m: f64, step_m: Option<f64>, threshold_m_per_km: f64) -> Result<Self, String> {
        if !(base_m > 0.0 && base_m.is_finite()) {
            return Err(format!("--continuous {base_m} m: the base must be a length > 0 (for example 25ft or 7.62m)"));
        }
        if !(threshold_m_per_km > 0.0 && threshold_m_per_km.is_finite()) {
            return Err(format!("--localized-threshold {threshold_m_per_km} m/km: must be > 0 (for example 170in/mi)"));
        }
        let step = step_m.unwrap_or(base_m / DEFAULT_STEPS_PER_BASE as f64);
        let k = (base_m / step).round();
        if !(step > 0.0) || k < 1.0 || ((k * step - base_m) / base_m).abs() > 1e-9 {
            return Err(format!(
                "--continuous-step {step} m: the base ({base_m} m) must be a whole number of steps (for example {} m)",
                base_m / DEFAULT_STEPS_PER_BASE as f64
            ));
        }
        Ok(ContinuousSettings { base_m, step_m: step, threshold_m_per_km })
    }

    /// k: cells per window.
    pub fn steps_per_base(&self) -> usize {
        (self.base_m / self.step_m).round() as usize
    }

    /// The cells of a run from `x0` to `end` [m]: every whole step.
    pub fn cells(&self, x0: f64, end: f64) -> Vec<Interval> {
        let n = ((end - x0) / self.step_m + 1e-9).floor().max(0.0) as usize;
        (0..n)
            .map(|i| Interval { from_m: x0 + i as f64 * self.step_m, to_m: x0 + (i + 1) as f64 * self.step_m, segment_id: None })
            .collect()
    }
}

/// A run's continuous IRI: one value per station and path (null where under
/// [`MIN_SIMULATED_FRACTION`] of the window was simulated: a dropout; or the path is absent).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ContinuousTrace {
    /// Window centres [m].
    pub station_m: Vec<f64>,
    pub iri_left: Vec<Option<f64>>,
    pub iri_right: Vec<Option<f64>>,
    /// (left + right) / 2 where both are given.
    pub mri: Vec<Option<f64>>,
}

/// A stretch whose continuous value exceeds the threshold.
#[derive(Debug, Clone, PartialEq)]
pub struct Area {
    /// `mri`, `iri_left` or `iri_right`; for a truck hot spot `dlc` or `lift_off`.
    pub metric: &'static str,
    /// A hot spot's fleet entry (index into the job's fleet); `None`: the IRI's car.
    pub fleet_entry: Option<usize>,
    /// `left`, `right`, or `both` (MRI).
    pub wheel_path: &'static str,
    /// The window edges of its first and last exceeding stations [m].
    pub from_m: f64,
    pub to_m: f64,
    pub peak_station_m: f64,
    pub peak_value: f64,
    /// Mean of the continuous values from its first to its last exceeding station.
    pub mean_value: f64,
    /// A truck hot spot's peak tyre force per static tyre load (1: static),
    /// the highest over the area's windows; `None` for the IRI's areas.
    pub peak_tyre_force: Option<f64>,
}

impl Area {
    pub fn length_m(&self) -> f64 {
        self.to_m - self.from_m
    }
}

/// The continuous IRI and its areas of one run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Localized {
    pub trace: ContinuousTrace,
    pub areas: Vec<Area>,
}

/// Window values [m/km] from per-cell sums: window j is cells j..j+k; a
/// value needs at least `full` simulated steps (the whole window).
fn windows(cells: &[Sums], k: usize, full: u64) -> Vec<Option<f64>> {
    cells
        .windows(k)
        .map(|w| {
            let (n, r) = w.iter().fold((0u64, 0.0f64), |(n, r), c| (n + c.n, r + c.r));
            (n >= full && n > 0).then(|| 1000.0 * r / n as f64)
        })
        .collect()
}

/// The trace and areas of a run whose IRI car's sums per cell are `left`
/// and `right` (either may be absent), cells from `x0`, samples every `dx`.
pub fn localized(left: Option<&[Sums]>, right: Option<&[Sums]>, x0: f64, dx: f64, cfg: &ContinuousSettings) -> Localized {
    let k = cfg.steps_per_base();
    // A window of B holds B/dx steps (their span midpoints in it); one with
    // under 90 % of them simulated straddles a dropout and gets no value
    // (the run's first and last windows miss half an enveloping base: kept).
    let full = (MIN_SIMULATED_FRACTION * cfg.base_m / dx).ceil() as u64;
    let n_cells = left.or(right).map_or(0, <[Sums]>::len);
    let n = (n_cells + 1).saturating_sub(k);
    let of = |p: Option<&[Sums]>| p.map_or_else(|| vec![None; n], |c| windows(c, k, full));
    let (iri_left, iri_right) = (of(left), of(right));
    let mri = iri_left.iter().zip(&iri_right).map(|(l, r)| Some(0.5 * (l.as_ref()? + r.as_ref()?))).collect();
    let station_m = (0..n).map(|j| x0 + j as f64 * cfg.step_m + 0.5 * cfg.base_m).collect();
    let trace = ContinuousTrace { station_m, iri_left, iri_right, mri };
    let mut areas = Vec::new();
    for (metric, values) in [("mri", &trace.mri), ("iri_left", &trace.iri_left), ("iri_right", &trace.iri_right)] {
        areas.extend(areas_above(&trace.station_m, values, cfg.threshold_m_per_km, cfg.base_m, metric));
    }
    Localized { trace, areas }
}

/// Maximal stretches of stations whose value exceeds `threshold`, merged
/// across gaps (between window edges) shorter than `base`.
///
/// ```
/// use trri::indices::localized::areas_above;
/// let s: Vec<f64> = (0..10).map(|j| 10.0 + j as f64).collect();
/// let v = [1.0, 3.0, 4.0, 1.0, 1.0, 1.0, 1.0, 1.0, 5.0, 1.0].map(Some);
/// let a = areas_above(&s, &v, 2.0, 2.0, "mri");
/// assert_eq!(a.len(), 2); // stations 11–12, and 18: 6 m apart, a gap of 4 m ≥ the 2-m base
/// assert_eq!((a[0].from_m, a[0].to_m, a[0].peak_station_m, a[0].peak_value), (10.0, 13.0, 12.0, 4.0));
/// assert_eq!(a[0].mean_value, 3.5);
/// let merged = areas_above(&s, &v, 2.0, 4.0, "mri"); // a gap of 2 m < 4 m
/// assert_eq!(merged.len(), 1);
/// ```
pub fn areas_above(station_m: &[f64], values: &[Option<f64>], threshold: f64, base: f64, metric: &'static str) -> Vec<Area> {
    let above: Vec<usize> = (0..values.len()).filter(|&j| values[j].is_some_and(|v| v > threshold)).collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < above.len() {
        let first = above[i];
        let mut last = first;
        while i + 1 < above.len() && (station_m[above[i + 1]] - 0.5 * base) - (station_m[last] + 0.5 * base) < base {
            i += 1;
            last = above[i];
        }
        let in_area: Vec<(f64, f64)> = (first..=last).filter_map(|j| Some((station_m[j], values[j]?))).collect();
        let (peak_station_m, peak_value) =
            in_area.iter().copied().fold((f64::NAN, f64::NEG_INFINITY), |a, b| if b.1 > a.1 { b } else { a });
        out.push(Area {
            metric,
            fleet_entry: None,
            wheel_path: match metric {
                "iri_left" => "left",
                "iri_right" => "right",
                _ => "both",
            },
            from_m: station_m[first] - 0.5 * base,
            to_m: station_m[last] + 0.5 * base,
            peak_station_m,
            peak_value,
            mean_value: in_area.iter().map(|p| p.1).sum::<f64>() / in_area.len() as f64,
            peak_tyre_force: None,
        });
        i += 1;
    }
    out
}

/// What `--hotspots` asks for (recorded in `trri.config`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HotspotSettings {
    /// Moving base [m] of the windowed dynamic load.
    pub base_m: f64,
    /// Distance between stations [m]; the base is a whole number of steps.
    pub step_m: f64,
    /// A hot spot is where the windowed DLC exceeds this, or the tyre lifts off.
    pub dlc_threshold: f64,
}

/// Default moving base of the truck hot spots [m].
pub const DEFAULT_HOTSPOT_BASE_M: f64 = 10.0;

/// Default DLC limit of a hot spot: 0.1, twice a heavy truck's DLC on a
/// smooth road (OECD DIVINE, 1998: DLC 0.05–0.1 on smooth roads, 0.2–0.3 on
/// rough ones). A 10-m window at a 25-mm dip gives the TRRI truck 0.11
/// (`truck_hot_spots_sit_at_the_defects_with_dlc_above_the_intervals`).
pub const DEFAULT_HOTSPOT_DLC: f64 = 0.1;

impl HotspotSettings {
    /// Checks the base against the step (default base / 5) and the limit.
    ///
    /// ```
    /// use trri::indices::localized::HotspotSettings;
    /// let h = HotspotSettings::new(10.0, None, 0.25).unwrap();
    /// assert_eq!((h.step_m, h.windows_per_base()), (2.0, 5));
    /// assert!(HotspotSettings::new(10.0, None, 0.0).is_err());
    /// ```
    pub fn new(base_m: f64, step_m: Option<f64>, dlc_threshold: f64) -> Result<Self, String> {
        if !(dlc_threshold > 0.0 && dlc_threshold.is_finite()) {
            return Err(format!("--hotspot-dlc {dlc_threshold}: must be > 0 (for example 0.25)"));
        }
        let c = ContinuousSettings::new(base_m, step_m, 1.0).map_err(|e| e.replace("--continuous", "--hotspot-base"))?;
        Ok(HotspotSettings { base_m, step_m: c.step_m, dlc_threshold })
    }

    pub fn windows_per_base(&self) -> usize {
        (self.base_m / self.step_m).round() as usize
    }

    /// The cells of a run (as [`ContinuousSettings::cells`]).
    pub fn cells(&self, x0: f64, end: f64) -> Vec<Interval> {
        ContinuousSettings { base_m: self.base_m, step_m: self.step_m, threshold_m_per_km: 1.0 }.cells(x0, end)
    }
}

/// A fleet entry's hot spots on one wheel path from its sums per cell:
/// areas where the windowed DLC (std of the tyre load over the base, per
/// static load) exceeds the limit (`dlc`), and where the tyre left the
/// road in the window (`lift_off`, its value the deepest lift per static
/// load); each with its peak tyre force (the highest over its windows).
pub fn hot_spots(
    cells: &[Sums],
    x0: f64,
    dx: f64,
    cfg: &HotspotSettings,
    static_load: f64,
    fleet_entry: usize,
    wheel_path: &'static str,
) -> Vec<Area> {
    let k = cfg.windows_per_base();
    let full = (MIN_SIMULATED_FRACTION * cfg.base_m / dx).ceil() as u64;
    if cells.len() < k {
        return Vec::new();
    }
    let n = cells.len() + 1 - k;
    let (mut dlc, mut lift, mut peak) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
    for window in cells.windows(k) {
        let w = window.iter().fold(Sums::default(), |mut w, c| {
            w.merge(c);
            w
        });
        let ok = w.n >= full && w.n > 0;
        dlc.push(ok.then(|| w.load_std() / static_load));
        lift.push(ok.then_some(w.lift));
        peak.push(ok.then_some(w.q_max));
    }
    let station_m: Vec<f64> = (0..n).map(|j| x0 + j as f64 * cfg.step_m + 0.5 * cfg.base_m).collect();
    let mut out = areas_above(&station_m, &dlc, cfg.dlc_threshold, cfg.base_m, "dlc");
    out.extend(areas_above(&station_m, &lift, 0.0, cfg.base_m, "lift_off"));
    for a in &mut out {
        a.fleet_entry = Some(fleet_entry);
        a.wheel_path = wheel_path;
        // The windows from the area's first exceeding station to its last (stations every step from station_m[0]).
        let at = |x: f64| ((x - station_m[0]) / cfg.step_m).round().clamp(0.0, (n - 1) as f64) as usize;
        let (first, last) = (at(a.from_m + 0.5 * cfg.base_m), at(a.to_m - 0.5 * cfg.base_m));
        a.peak_tyre_force = peak[first..=last].iter().flatten().copied().reduce(f64::max);
    }
    out
}
