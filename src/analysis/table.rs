//! The tables the analysis commands produce, and their three outputs: a
//! readable terminal table, CSV with units in the header, and Parquet with a
//! `unit` in each numeric field's metadata.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use arrow_array::{ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};

use super::units::{convert, DisplayUnits, Quantity};
use super::AnalysisError;

/// The values of one column.
#[derive(Debug, Clone, PartialEq)]
pub enum Values {
    Text(Vec<Option<String>>),
    Int(Vec<Option<i64>>),
    /// Numbers shown with this many significant decimals.
    Number(Vec<Option<f64>>, usize),
}

impl Values {
    pub fn len(&self) -> usize {
        match self {
            Values::Text(v) => v.len(),
            Values::Int(v) => v.len(),
            Values::Number(v, _) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Row `i` as shown in a table (numbers rounded).
    pub fn cell(&self, i: usize) -> String {
        match self {
            Values::Text(v) => v[i].clone().unwrap_or_default(),
            Values::Int(v) => v[i].map(|x| x.to_string()).unwrap_or_default(),
            Values::Number(v, d) => v[i].map(|x| format_number(x, *d)).unwrap_or_default(),
        }
    }
}

/// A number with `decimals` decimals, or at least 4 significant digits
/// when it is smaller than 1 (scientific below 0.001: a Gd(n0) of 3.2e-5 m³
/// must not print as 0.000).
///
/// ```
/// use trri::analysis::table::format_number;
/// assert_eq!(format_number(36.4731, 3), "36.473");
/// assert_eq!(format_number(0.0123, 3), "0.01230");
/// assert_eq!(format_number(3.2e-5, 3), "3.200e-5");
/// assert_eq!(format_number(-0.0, 3), "0.000");
/// ```
pub fn format_number(x: f64, decimals: usize) -> String {
    // `+ 0.0`: an empty sum is -0.0, shown as 0.
    let x = x + 0.0;
    let a = x.abs();
    if a == 0.0 || !a.is_finite() || a >= 1.0 {
        return format!("{x:.decimals$}");
    }
    if a < 1e-3 {
        return format!("{x:.3e}");
    }
    let d = decimals.max((3 - a.log10().floor() as i32) as usize);
    format!("{x:.d$}")
}

/// One column: its name, unit (SI as stored, until [`Table::in_units`]) and values.
#[derive(Debug, Clone, PartialEq)]
pub struct TableColumn {
    pub name: String,
    pub unit: Option<String>,
    pub quantity: Quantity,
    pub values: Values,
}

impl TableColumn {
    pub fn text(name: &str, values: Vec<Option<String>>) -> Self {
        TableColumn { name: name.into(), unit: None, quantity: Quantity::Value, values: Values::Text(values) }
    }
    pub fn int(name: &str, values: Vec<Option<i64>>) -> Self {
        TableColumn { name: name.into(), unit: None, quantity: Quantity::Value, values: Values::Int(values) }
    }
    pub fn number(name: &str, unit: &str, decimals: usize, values: Vec<Option<f64>>) -> Self {
        TableColumn { name: name.into(), unit: Some(unit.into()), quantity: Quantity::Value, values: Values::Number(values, decimals) }
    }
    /// A length of road in metres, shown in km or mi.
    pub fn road_length(name: &str, metres: Vec<Option<f64>>) -> Self {
        TableColumn { name: name.into(), unit: Some("m".into()), quantity: Quantity::RoadLength, values: Values::Number(metres, 3) }
    }
    /// The numbers of a numeric column (as stored).
    pub fn numbers(&self) -> Option<&[Option<f64>]> {
        match &self.values {
            Values::Number(v, _) => Some(v),
            _ => None,
        }
    }
}

/// A titled table.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub title: String,
    pub columns: Vec<TableColumn>,
}

impl Table {
    pub fn new(title: impl Into<String>, columns: Vec<TableColumn>) -> Self {
        let t = Table { title: title.into(), columns };
        debug_assert!(t.columns.windows(2).all(|w| w[0].values.len() == w[1].values.len()), "columns of one length");
        t
    }

    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, |c| c.values.len())
    }

    pub fn column(&self, name: &str) -> Option<&TableColumn> {
        self.columns.iter().find(|c| c.name == name)
    }

    /// The same table in display units (numbers converted, units renamed).
    pub fn in_units(&self, units: DisplayUnits) -> Table {
        let columns = self
            .columns
            .iter()
            .map(|c| match (&c.unit, &c.values) {
                (Some(u), Values::Number(v, d)) => {
                    let (shown, f) = convert(u, c.quantity, units);
                    // Converted values keep about as many significant digits (road lengths: 3 decimals of km or mi).
                    let extra = if f < 0.1 && c.quantity == Quantity::Value { 2 } else { 0 };
                    TableColumn {
                        name: c.name.clone(),
                        unit: Some(shown.to_string()),
                        quantity: Quantity::Value,
                        values: Values::Number(v.iter().map(|x| x.map(|x| x * f)).collect(), d + extra),
                    }
                }
                _ => c.clone(),
            })
            .collect();
        Table { title: self.title.clone(), columns }
    }

    /// A column's header: its name and unit, as `mri_m_per_km [m/km]`.
    pub fn header(c: &TableColumn) -> String {
        match c.unit.as_deref() {
            Some(u) if !u.is_empty() && u != "1" => format!("{} [{u}]", c.name),
            _ => c.name.clone(),
        }
    }

    /// A readable terminal table: title, header with units, aligned rows.
    pub fn to_text(&self) -> String {
        let headers: Vec<String> = self.columns.iter().map(Self::header).collect();
        // Text from the inventories (run ids, routes) is shown printable, as errors are.
        let cells: Vec<Vec<String>> =
            (0..self.rows()).map(|i| self.columns.iter().map(|c| crate::io::printable(&c.values.cell(i)).into_owned()).collect()).collect();
        let widths: Vec<usize> = headers
            .iter()
            .enumerate()
            .map(|(k, h)| cells.iter().map(|r| r[k].chars().count()).chain([h.chars().count()]).max().unwrap_or(0))
            .collect();
        let right = |k: usize| !matches!(self.columns[k].values, Values::Text(_));
        let line = |row: &[String]| -> String {
            let parts: Vec<String> = row
                .iter()
                .enumerate()
                .map(|(k, s)| if right(k) { format!("{s:>w$}", w = widths[k]) } else { format!("{s:<w$}", w = widths[k]) })
                .collect();
            parts.join("  ").trim_end().to_string()
        };
        let mut out = format!("{}\n{}\n", self.title, line(&headers));
        out += &format!("{}\n", widths.iter().map(|w| "-".repeat(*w)).collect::<Vec<_>>().join("  "));
        for r in &cells {
            out += &line(r);
            out.push('\n');
        }
        if cells.is_empty() {
            out += "(none)\n";
        }
        out
    }

    /// CSV, units in the header (`mri_m_per_km [in/mi]`), RFC 4180 quoting.
    pub fn to_csv(&self) -> String {
        let quote = |s: &str| if s.contains([',', '"', '\n', '\r']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_string() };
        let mut out = self.columns.iter().map(|c| quote(&Self::header(c))).collect::<Vec<_>>().join(",");
        out.push('\n');
        for i in 0..self.rows() {
            let row: Vec<String> = self
                .columns
                .iter()
                .map(|c| match &c.values {
                    // Full precision in files.
                    Values::Number(v, _) => v[i].map(|x| x.to_string()).unwrap_or_default(),
                    other => quote(&other.cell(i)),
                })
                .collect();
            out += &row.join(",");
            out.push('\n');
        }
        out
    }

    /// An Arrow batch: numbers as f64 with `unit` metadata.
    pub fn to_batch(&self) -> Result<RecordBatch, arrow_schema::ArrowError> {
        let mut fields = Vec::new();
        let mut arrays: Vec<ArrayRef> = Vec::new();
        for c in &self.columns {
            let (t, a): (DataType, ArrayRef) = match &c.values {
                Values::Text(v) => (DataType::Utf8, Arc::new(StringArray::from(v.clone()))),
                Values::Int(v) => (DataType::Int64, Arc::new(Int64Array::from(v.clone()))),
                Values::Number(v, _) => (DataType::Float64, Arc::new(Float64Array::from(v.clone()))),
            };
            let mut f = Field::new(&c.name, t, true);
            if let Some(u) = &c.unit {
                f = f.with_metadata(HashMap::from([("unit".to_string(), u.clone())]));
            }
            fields.push(f);
            arrays.push(a);
        }
        RecordBatch::try_new(Arc::new(Schema::new(fields)), arrays)
    }

    /// Writes the table to FILE: .csv or .parquet, by the extension; replaces
    /// the file only when the whole table is written (a temporary name first).
    pub fn write(&self, path: &Path) -> Result<(), AnalysisError> {
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        let tmp = path.with_file_name(format!(".{}.tmp", path.file_name().and_then(|n| n.to_str()).unwrap_or("out")));
        let fail = |msg: String| AnalysisError::Output { path: path.to_path_buf(), msg };
        match ext.as_deref() {
            Some("csv") => std::fs::write(&tmp, self.to_csv()).map_err(|e| fail(format!("cannot write: {e}")))?,
            Some("parquet") => {
                let batch = self.to_batch().map_err(|e| fail(e.to_string()))?;
                let file = std::fs::File::create(&tmp).map_err(|e| fail(format!("cannot write: {e}")))?;
                let mut w = parquet::arrow::ArrowWriter::try_new(file, batch.schema(), None).map_err(|e| fail(e.to_string()))?;
                w.write(&batch).map_err(|e| fail(e.to_string()))?;
                w.close().map_err(|e| fail(e.to_string()))?;
            }
            _ => return Err(fail("the format follows the extension: .csv or .parquet".into())),
        }
        std::fs::rename(&tmp, path).map_err(|e| fail(format!("cannot write: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Table {
        Table::new(
            "worst",
            vec![
                TableColumn::text("run_id", vec![Some("a,b".into()), None]),
                TableColumn::number("mri_m_per_km", "m/km", 2, vec![Some(1.5), Some(3.0)]),
                TableColumn::road_length("length", vec![Some(1609.344), None]),
            ],
        )
    }

    #[test]
    fn csv_names_units_and_quotes() {
        let csv = sample().in_units(DisplayUnits::Us).to_csv();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], "run_id,mri_m_per_km [in/mi],length [mi]");
        let cells: Vec<&str> = lines[1].rsplitn(3, ',').collect();
        assert_eq!(cells[2], "\"a,b\"");
        assert!((cells[1].parse::<f64>().unwrap() - 95.04).abs() < 1e-9, "{}", lines[1]);
        assert!((cells[0].parse::<f64>().unwrap() - 1.0).abs() < 1e-12, "{}", lines[1]);
        assert!(lines[2].starts_with(",190.0") && lines[2].ends_with(','), "{}", lines[2]);
    }

    #[test]
    fn terminal_table_aligns_and_keeps_units() {
        let text = sample().in_units(DisplayUnits::Si).to_text();
        assert!(text.contains("mri_m_per_km [m/km]"), "{text}");
        assert!(text.contains("length [km]") && text.contains("1.609"), "{text}");
    }
}
