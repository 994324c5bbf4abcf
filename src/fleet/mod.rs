//! Fleet files (SPEC §6): TOML lists of vehicles with their speeds and
//! sweeps, or variants tables ([`table`]), one fleet entry per row.

pub mod table;

use std::path::Path;

use serde::Deserialize;
use thiserror::Error;

use crate::io::InputError;
use crate::model::vehicle::{validate_speed_kmh, DEFAULT_MS_KG};
use crate::model::FleetEntry;
use crate::model::Vehicle;

/// A fleet file that cannot be used, naming the file and the vehicle.
#[derive(Debug, Error)]
#[error("{path}: {msg}")]
pub struct FleetError {
    pub path: String,
    pub msg: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FleetFile {
    vehicle: Vec<VehicleSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct VehicleSpec {
    name: String,
    preset: Option<String>,
    k1: Option<Param>,
    k2: Option<Param>,
    c: Option<Param>,
    mu: Option<Param>,
    ms_kg: Option<Param>,
    /// One speed, a list or a sweep; 80 km/h when absent.
    #[serde(default)]
    speeds_kmh: Option<Speeds>,
}

/// `from`, `to` and the number of evenly spaced values, both ends included.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct Sweep {
    from: f64,
    to: f64,
    steps: u32,
}

/// A vehicle parameter: one value or a sweep.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(untagged)]
enum Param {
    One(f64),
    Sweep(Sweep),
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum Speeds {
    One(f64),
    Many(Vec<f64>),
    Sweep(Sweep),
}

/// Most fleet entries (vehicle variants × speeds) a fleet file may expand to.
pub const MAX_FLEET_ENTRIES: usize = 100_000;

impl Sweep {
    /// The values, rounded to 9 decimals so that names and values agree exactly.
    fn values(&self, key: &str) -> Result<Vec<f64>, String> {
        if !(self.from.is_finite() && self.to.is_finite()) {
            return Err(format!("{key} sweep from {} to {}: both must be numbers", self.from, self.to));
        }
        if self.steps == 0 || self.steps as usize > MAX_FLEET_ENTRIES {
            return Err(format!("{key} sweep has steps = {}; give 1 to {MAX_FLEET_ENTRIES}", self.steps));
        }
        if self.steps == 1 && self.from != self.to {
            return Err(format!("{key} sweep from {} to {} with steps = 1: give steps ≥ 2, or from = to", self.from, self.to));
        }
        let n = self.steps as usize;
        Ok((0..n)
            .map(|i| {
                let v = if n == 1 { self.from } else { self.from + (self.to - self.from) * i as f64 / (n - 1) as f64 };
                (v * 1e9).round() / 1e9
            })
            .collect())
    }
}

impl Param {
    fn values(&self, key: &str) -> Result<Vec<f64>, String> {
        match self {
            Param::One(v) => Ok(vec![*v]),
            Param::Sweep(s) => s.values(key),
        }
    }
}

/// A swept value in a variant's name: as few digits as say it exactly.
fn name_value(v: f64) -> String {
    format!("{v}")
}

/// Speed of a fleet vehicle given without `speeds_kmh` [km/h].
pub const DEFAULT_SPEED_KMH: f64 = 80.0;

/// The fleet used when none is given: the IRI car and the TRRI truck at 80 km/h.
pub fn default_fleet() -> Vec<FleetEntry> {
    vec![FleetEntry { vehicle: Vehicle::golden_car(), speed_kmh: 80.0 }, FleetEntry { vehicle: Vehicle::trri_truck(), speed_kmh: 80.0 }]
}

/// Parses fleet TOML text; `path` is only used in messages.
///
/// ```
/// let f = trri::fleet::parse("[[vehicle]]\nname = \"car\"\npreset = \"golden_car\"\nspeeds_kmh = [60, 80]\n", "f.toml").unwrap();
/// assert_eq!(f.len(), 2);
/// let f = trri::fleet::parse("[[vehicle]]\nname = \"car\"\npreset = \"golden_car\"\n", "f.toml").unwrap();
/// assert_eq!(f[0].speed_kmh, 80.0); // speeds_kmh is optional
/// let f = trri::fleet::parse("[[vehicle]]\nname = \"car\"\npreset = \"golden_car\"\nspeeds_kmh = 60\n", "f.toml").unwrap();
/// assert_eq!(f[0].speed_kmh, 60.0); // one number is a list of one
/// let e = trri::fleet::parse("[[vehicle]]\nname = \"x\"\npreset = \"golden_car\"\nspeeds_kmh = [80]\nk3 = 1\n", "f.toml").unwrap_err();
/// assert!(e.to_string().contains("k3"));
/// // Sweeps: every combination, named after what varies.
/// let text = "[[vehicle]]\nname = \"t\"\nk1 = { from = 400, to = 800, steps = 3 }\nk2 = 118\nc = 4.7\nmu = 0.146\n\
///             speeds_kmh = { from = 40, to = 100, steps = 4 }\n";
/// let f = trri::fleet::parse(text, "f.toml").unwrap();
/// assert_eq!(f.len(), 12);
/// assert_eq!((f[5].vehicle.name.as_str(), f[5].vehicle.k1, f[5].speed_kmh), ("t/k1=600", 600.0, 60.0));
/// ```
pub fn parse(text: &str, path: &str) -> Result<Vec<FleetEntry>, FleetError> {
    let err = |msg: String| FleetError { path: path.to_string(), msg };
    // TOML's message points at the line with a caret: keep its line breaks.
    let file: FleetFile = toml::from_str(text).map_err(|e| err(format!("not a valid fleet file:\n{}", e.to_string().trim_end())))?;
    if file.vehicle.is_empty() {
        return Err(err("no [[vehicle]] entries".into()));
    }
    let mut out = Vec::new();
    let mut names = std::collections::HashSet::new();
    for v in file.vehicle {
        let verr = |msg: String| err(format!("vehicle '{}': {msg}", v.name));
        if !names.insert(v.name.clone()) {
            return Err(verr("the name is used twice; vehicle names must be unique".into()));
        }
        let explicit = [("k1", v.k1), ("k2", v.k2), ("c", v.c), ("mu", v.mu)];
        // Each parameter's values (one unless swept); a preset gives the four it names.
        let mut axes: Vec<(&str, Vec<f64>, bool)> = Vec::new();
        match &v.preset {
            Some(p) => {
                if let Some((key, _)) = explicit.iter().find(|(_, x)| x.is_some()) {
                    return Err(verr(format!("gives both preset = \"{p}\" and {key}; use one or the other")));
                }
                let base = Vehicle::preset(p).map_err(|e| verr(e.to_string()))?;
                for (key, x) in [("k1", base.k1), ("k2", base.k2), ("c", base.c), ("mu", base.mu)] {
                    axes.push((key, vec![x], false));
                }
                let ms = match v.ms_kg {
                    Some(m) => m.values("ms_kg").map_err(verr)?,
                    None => vec![base.ms_kg],
                };
                let swept = matches!(v.ms_kg, Some(Param::Sweep(_)));
                axes.push(("ms_kg", ms, swept));
            }
            None => {
                for (key, x) in explicit {
                    let x = x.ok_or_else(|| verr(format!("needs {key} (or a preset)")))?;
                    axes.push((key, x.values(key).map_err(verr)?, matches!(x, Param::Sweep(_))));
                }
                let ms = v.ms_kg.map_or(Ok(vec![DEFAULT_MS_KG]), |m| m.values("ms_kg")).map_err(verr)?;
                axes.push(("ms_kg", ms, matches!(v.ms_kg, Some(Param::Sweep(_)))));
            }
        }
        let speeds = match &v.speeds_kmh {
            None => vec![DEFAULT_SPEED_KMH],
            Some(Speeds::One(s)) => vec![*s],
            Some(Speeds::Many(s)) => s.clone(),
            Some(Speeds::Sweep(s)) => s.values("speeds_kmh").map_err(verr)?,
        };
        if speeds.is_empty() {
            return Err(verr("speeds_kmh is empty".into()));
        }
        // Entries: every combination of the parameters (the first varies slowest), × speeds.
        let variants: usize = axes.iter().map(|(_, vals, _)| vals.len()).product();
        if variants.saturating_mul(speeds.len()).saturating_add(out.len()) > MAX_FLEET_ENTRIES {
            return Err(verr(format!(
                "expands to {} variants × {} speeds, more than the {MAX_FLEET_ENTRIES} fleet entries a job takes",
                variants,
                speeds.len()
            )));
        }
        for k in 0..variants {
            let mut rest = k;
            let mut pick = [0.0f64; 5];
            for (slot, (_, vals, _)) in axes.iter().enumerate().rev() {
                pick[slot] = vals[rest % vals.len()];
                rest /= vals.len();
            }
            let swept: Vec<String> = axes
                .iter()
                .zip(pick)
                .filter(|((_, _, swept), _)| *swept)
                .map(|((key, _, _), x)| format!("{key}={}", name_value(x)))
                .collect();
            // A swept vehicle's variants are named after what varies: `truck/k1=400,c=6`.
            let name = if swept.is_empty() { v.name.clone() } else { format!("{}/{}", v.name, swept.join(",")) };
            if !names.insert(name.clone()) && !swept.is_empty() {
                return Err(verr(format!("the variant name '{name}' is used twice; vehicle names must be unique")));
            }
            let vehicle = Vehicle { name, k1: pick[0], k2: pick[1], c: pick[2], mu: pick[3], ms_kg: pick[4] };
            vehicle.validate().map_err(|e| err(e.to_string()))?;
            for &s in &speeds {
                validate_speed_kmh(&v.name, s).map_err(|e| err(e.to_string()))?;
                out.push(FleetEntry { vehicle: vehicle.clone(), speed_kmh: s });
            }
        }
    }
    Ok(out)
}

/// Reads and parses a fleet file: a variants table when it is Parquet (by
/// its first bytes) or named `.csv`, else TOML.
pub fn read(path: &Path) -> Result<Vec<FleetEntry>, FleetError> {
    let name = path.display().to_string();
    let err = |msg: String| FleetError { path: name.clone(), msg };
    let bytes = std::fs::read(path).map_err(|e| err(format!("cannot read: {e}")))?;
    if bytes.starts_with(b"PAR1") {
        let (_, batches) = crate::io::read_small_parquet(path, bytes::Bytes::from(bytes)).map_err(|e| {
            // The message without the path, which FleetError names.
            err(match e {
                InputError::File { msg, .. } => msg,
                InputError::Column { column, msg, .. } => format!("column '{column}': {msg}"),
                e @ InputError::Run { .. } => e.to_string(),
            })
        })?;
        return table::from_batches(&batches, &name);
    }
    let text = String::from_utf8(bytes).map_err(|e| err(format!("cannot read (not Parquet, nor UTF-8 text: {e})")))?;
    if path.extension().is_some_and(|x| x.eq_ignore_ascii_case("csv")) {
        table::parse_csv(&text, &name)
    } else {
        parse(&text, &name)
    }
}
