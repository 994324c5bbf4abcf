//! Condition bands (good/fair/poor, ISO 8608 classes, …): one table, read
//! from TOML (the default is `bands.toml` beside this file), never constants
//! in the code.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::AnalysisError;

/// The default table (FHWA IRI bands and ISO 8608 classes).
pub const DEFAULT_BANDS_TOML: &str = include_str!("bands.toml");

/// One band: values below `below` (SI) that are in no earlier band.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    pub name: String,
    /// Upper limit in the column's stored SI unit; `None` for the last band.
    pub below: Option<f64>,
}

/// The bands of a set of columns.
#[derive(Debug, Clone, PartialEq)]
pub struct IndexBands {
    pub columns: Vec<String>,
    pub source: String,
    pub bands: Vec<Band>,
}

impl IndexBands {
    /// The band a value is in.
    pub fn band_of(&self, v: f64) -> &str {
        self.bands.iter().find(|b| b.below.is_none_or(|x| v < x)).map_or("", |b| b.name.as_str())
    }
    /// The limits between bands, in order (SI).
    pub fn limits(&self) -> Vec<f64> {
        self.bands.iter().filter_map(|b| b.below).collect()
    }
}

/// The whole table.
#[derive(Debug, Clone, PartialEq)]
pub struct BandTable {
    pub indices: Vec<IndexBands>,
    /// Where it came from (a path, or "built-in").
    pub origin: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileBand {
    name: String,
    below: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileIndex {
    columns: Vec<String>,
    unit: String,
    source: String,
    bands: Vec<FileBand>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileTable {
    index: Vec<FileIndex>,
}

impl BandTable {
    /// The built-in table.
    pub fn builtin() -> Self {
        Self::parse(DEFAULT_BANDS_TOML, "built-in").expect("the built-in bands table is valid")
    }

    /// A table from a file given with `--bands`.
    pub fn read(path: &Path) -> Result<Self, AnalysisError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| AnalysisError::Bands { path: path.to_path_buf(), msg: format!("cannot read: {e}") })?;
        Self::parse(&text, &path.display().to_string()).map_err(|msg| AnalysisError::Bands { path: path.to_path_buf(), msg })
    }

    /// Parses and checks a table: known units, increasing limits, only the last band open.
    pub fn parse(text: &str, origin: &str) -> Result<Self, String> {
        let file: FileTable = toml::from_str(text).map_err(|e| format!("not a bands table: {e}"))?;
        let mut indices = Vec::new();
        for (k, ix) in file.index.into_iter().enumerate() {
            let at = format!("[[index]] {} ({})", k + 1, ix.columns.join(", "));
            if ix.columns.is_empty() || ix.bands.len() < 2 {
                return Err(format!("{at}: needs at least one column and two bands"));
            }
            let mut bands = Vec::new();
            for (j, b) in ix.bands.iter().enumerate() {
                let last = j + 1 == ix.bands.len();
                let below = match (b.below, last) {
                    (Some(v), false) => {
                        let (si, _) = super::units::to_si(v, &ix.unit)
                            .ok_or_else(|| format!("{at}: unit '{}' is not known (m/km, in/mi, m/s2, ft/s2, 1, m3, …)", ix.unit))?;
                        Some(si)
                    }
                    (None, true) => None,
                    (Some(_), true) => {
                        return Err(format!("{at}: the last band ('{}') takes every higher value: drop its `below`", b.name))
                    }
                    (None, false) => return Err(format!("{at}: band '{}' needs `below` (only the last band has none)", b.name)),
                };
                if let (Some(v), Some(Band { below: Some(prev), .. })) = (below, bands.last()) {
                    if v <= *prev {
                        return Err(format!("{at}: limits must increase from band to band ('{}')", b.name));
                    }
                }
                bands.push(Band { name: b.name.clone(), below });
            }
            indices.push(IndexBands { columns: ix.columns, source: ix.source, bands });
        }
        Ok(BandTable { indices, origin: origin.to_string() })
    }

    /// The bands of a column, if the table has them.
    pub fn for_column(&self, column: &str) -> Option<&IndexBands> {
        self.indices.iter().find(|ix| ix.columns.iter().any(|c| c == column))
    }
}

/// Where the table to use comes from: `--bands FILE`, else the built-in one.
pub fn load(path: Option<&PathBuf>) -> Result<BandTable, AnalysisError> {
    match path {
        Some(p) => BandTable::read(p),
        None => Ok(BandTable::builtin()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_iri_bands_are_fhwa_in_si() {
        let t = BandTable::builtin();
        let iri = t.for_column("mri_m_per_km").unwrap();
        assert_eq!(iri.band_of(1.49), "good");
        assert_eq!(iri.band_of(1.51), "fair");
        assert_eq!(iri.band_of(2.70), "poor");
        assert_eq!(t.for_column("iso8608_gd_n0_m3").unwrap().band_of(100e-6), "B");
        assert!(t.for_column("trri_m_s2").is_none(), "no published TRRI limits are shipped");
    }

    #[test]
    fn bad_tables_say_what_to_fix() {
        let e = BandTable::parse(
            "[[index]]\ncolumns=['x']\nunit='in/mi'\nsource=''\nbands=[{name='a',below=2.0},{name='b',below=1.0},{name='c'}]",
            "t",
        )
        .unwrap_err();
        assert!(e.contains("limits must increase"), "{e}");
        let e = BandTable::parse("[[index]]\ncolumns=['x']\nunit='furlong'\nsource=''\nbands=[{name='a',below=2.0},{name='b'}]", "t")
            .unwrap_err();
        assert!(e.contains("unit 'furlong'"), "{e}");
        let e = BandTable::parse("[[index]]\ncolumns=['x']\nunit='m/km'\nsource=''\nbands=[{name='a'},{name='b'}]", "t").unwrap_err();
        assert!(e.contains("needs `below`"), "{e}");
    }
}
