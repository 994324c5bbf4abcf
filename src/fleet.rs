//! Fleet files (SPEC §6): TOML lists of vehicles with their speeds.

use std::path::Path;

use serde::Deserialize;
use thiserror::Error;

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
    k1: Option<f64>,
    k2: Option<f64>,
    c: Option<f64>,
    mu: Option<f64>,
    ms_kg: Option<f64>,
    /// One speed or a list; 80 km/h when absent.
    #[serde(default)]
    speeds_kmh: Option<Speeds>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum Speeds {
    One(f64),
    Many(Vec<f64>),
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
        let vehicle = match &v.preset {
            Some(p) => {
                if let Some((key, _)) = explicit.iter().find(|(_, x)| x.is_some()) {
                    return Err(verr(format!("gives both preset = \"{p}\" and {key}; use one or the other")));
                }
                let mut base = Vehicle::preset(p).map_err(|e| verr(e.to_string()))?;
                base.name = v.name.clone();
                if let Some(m) = v.ms_kg {
                    base.ms_kg = m;
                }
                base
            }
            None => {
                let get = |key: &str, x: Option<f64>| x.ok_or_else(|| verr(format!("needs {key} (or a preset)")));
                Vehicle {
                    name: v.name.clone(),
                    k1: get("k1", v.k1)?,
                    k2: get("k2", v.k2)?,
                    c: get("c", v.c)?,
                    mu: get("mu", v.mu)?,
                    ms_kg: v.ms_kg.unwrap_or(DEFAULT_MS_KG),
                }
            }
        };
        vehicle.validate().map_err(|e| err(e.to_string()))?;
        let speeds = match v.speeds_kmh {
            None => vec![DEFAULT_SPEED_KMH],
            Some(Speeds::One(s)) => vec![s],
            Some(Speeds::Many(s)) => s,
        };
        if speeds.is_empty() {
            return Err(verr("speeds_kmh is empty".into()));
        }
        for &s in &speeds {
            validate_speed_kmh(&v.name, s).map_err(|e| err(e.to_string()))?;
            out.push(FleetEntry { vehicle: vehicle.clone(), speed_kmh: s });
        }
    }
    Ok(out)
}

/// Reads and parses a fleet file.
pub fn read(path: &Path) -> Result<Vec<FleetEntry>, FleetError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| FleetError { path: path.display().to_string(), msg: format!("cannot read: {e}") })?;
    parse(&text, &path.display().to_string())
}
