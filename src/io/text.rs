//! Two-column text profiles (station, elevation), whitespace or comma
//! separated, `#` comments, an optional header line. Units come from the
//! header (`station_m`, `elev [ft]`, …) or from the flags; never guessed.

use std::path::Path;

use super::{run_id_of, InputError, RawRun, Stations, UnitFlags};
use crate::profile::LengthUnit;

/// Unit named in a header token like `station_m`, `elev[mm]` or `x (ft)`.
fn unit_in(token: &str) -> Option<LengthUnit> {
    let t = token.to_ascii_lowercase();
    let inner = t.split(['[', '(']).nth(1).map(|s| s.trim_end_matches([']', ')']).to_string());
    inner.or_else(|| t.rsplit('_').next().map(str::to_string)).and_then(|u| u.parse().ok())
}

/// The two column names of a header line, with bracketed units kept with
/// their name (`station [m], elev [ft]`, `x (ft) z (in)`, `station_m elev_mm`).
/// `None` unless the header names exactly two columns.
fn header_fields(line: &str) -> Option<(String, String)> {
    let mut fields: Vec<String> = Vec::new();
    let separated = line.contains(',') || line.contains(';') || line.contains('\t');
    let parts: Vec<&str> = if separated { line.split([',', ';', '\t']).collect() } else { line.split_whitespace().collect() };
    for p in parts.iter().map(|p| p.trim()).filter(|p| !p.is_empty()) {
        match fields.last_mut() {
            // A bare "[m]" or "(ft)" belongs to the name before it.
            Some(last) if !separated && (p.starts_with('[') || p.starts_with('(')) => last.push_str(p),
            _ => fields.push(p.to_string()),
        }
    }
    match fields.as_slice() {
        [a, b] => Some((a.clone(), b.clone())),
        _ => None,
    }
}

/// Reads a two-column text profile; stations are kept as given (irregular
/// spacing is resampled later).
pub fn read_text(path: &Path, flags: UnitFlags) -> Result<RawRun, InputError> {
    let text = std::fs::read_to_string(path).map_err(|e| InputError::file(path, format!("cannot read: {e}")))?;
    let mut stations = Vec::new();
    let mut elev = Vec::new();
    let mut header_units: (Option<LengthUnit>, Option<LengthUnit>) = (None, None);
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let toks: Vec<&str> = line.split(|c: char| c.is_whitespace() || c == ',' || c == ';').filter(|t| !t.is_empty()).collect();
        let parsed: Vec<Option<f64>> = toks.iter().map(|t| t.parse::<f64>().ok()).collect();
        if stations.is_empty() && elev.is_empty() && parsed.iter().any(Option::is_none) {
            header_units = header_fields(line).map_or((None, None), |(a, b)| (unit_in(&a), unit_in(&b)));
            continue;
        }
        match parsed.as_slice() {
            [Some(x), Some(y), ..] => {
                stations.push(*x);
                elev.push(*y);
            }
            _ => return Err(InputError::file(path, format!("line {}: expected two numbers (station, elevation), got '{line}'", i + 1))),
        }
    }
    if stations.len() < 2 {
        return Err(InputError::file(path, "fewer than 2 data rows (station, elevation)"));
    }
    let su = super::resolve_unit(path, "station", header_units.0, flags.station, "--station-unit")?;
    let eu = super::resolve_unit(path, "elevation", header_units.1, flags.elev, "--elev-unit")?;
    let (su, eu) = match (su, eu) {
        (Some(s), Some(e)) => (s, e),
        // Every missing unit at once.
        (s, e) => {
            let mut missing = Vec::new();
            if s.is_none() {
                missing.push("the station unit (pass --station-unit m|ft, or mm|in|mil)");
            }
            if e.is_none() {
                missing.push("the elevation unit (pass --elev-unit m|mm|in|ft|mil)");
            }
            return Err(InputError::file(path, format!("the file does not name {}", missing.join(", nor "))));
        }
    };
    let stations: Vec<f64> = stations.iter().map(|x| x * su.to_m()).collect();
    for (i, w) in stations.windows(2).enumerate() {
        if !(w[1] > w[0]) {
            return Err(InputError::file(
                path,
                format!("stations must increase: row {} has {} m after {} m (sort the file or remove duplicates)", i + 2, w[1], w[0]),
            ));
        }
    }
    let elev: Vec<f64> = elev.iter().map(|y| y * eu.to_m()).collect();
    Ok(RawRun { run_id: run_id_of(path), stations: classify(stations), left: Some(elev), right: None, metadata: Vec::new() })
}

/// Uniform when every spacing equals the first within 1e-6 relative.
pub fn classify(stations: Vec<f64>) -> Stations {
    if stations.len() < 2 {
        return Stations::Irregular(stations);
    }
    let dx = stations[1] - stations[0];
    if stations.windows(2).all(|w| ((w[1] - w[0]) - dx).abs() <= 1e-6 * dx) {
        Stations::Uniform { start_m: stations[0], dx_m: (stations[stations.len() - 1] - stations[0]) / (stations.len() - 1) as f64 }
    } else {
        Stations::Irregular(stations)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_units_stay_with_their_column() {
        let f = |l: &str| header_fields(l).map(|(a, b)| (unit_in(&a), unit_in(&b)));
        assert_eq!(f("station [m], elev [ft]"), Some((Some(LengthUnit::M), Some(LengthUnit::Ft))));
        assert_eq!(f("station [m] elev [ft]"), Some((Some(LengthUnit::M), Some(LengthUnit::Ft))));
        assert_eq!(f("x (ft)\tz (in)"), Some((Some(LengthUnit::Ft), Some(LengthUnit::In))));
        assert_eq!(f("station_m elev_mm"), Some((Some(LengthUnit::M), Some(LengthUnit::Mm))));
        assert_eq!(f("station elevation"), Some((None, None)));
        assert_eq!(f("a b c"), None);
    }
}
