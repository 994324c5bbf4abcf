//! Fleet views over `responses.parquet`: per vehicle, speed and wheel path,
//! the network-wide distribution of RMS acceleration, DLC and road stress
//! factor, and the sections each vehicle is most sensitive to.

use polars::prelude::*;

use super::table::{Table, TableColumn};
use super::{collect, index_column, int_column, numbers, station_columns, texts, AnalysisError, ResultSet};

/// The metrics whose distributions are shown.
pub const FLEET_METRICS: [&str; 3] = ["accel_rms_m_s2", "dlc", "road_stress_factor"];

#[derive(Debug, Clone, PartialEq)]
pub struct FleetOptions {
    /// The metric the sensitive sections are ranked by.
    pub by: String,
    /// Sections per vehicle and speed.
    pub top: usize,
}

impl Default for FleetOptions {
    fn default() -> Self {
        FleetOptions { by: "road_stress_factor".into(), top: 5 }
    }
}

#[derive(Debug, Clone)]
pub struct FleetView {
    pub distributions: Table,
    pub sensitive: Table,
}

const KEYS: [&str; 3] = ["vehicle", "speed_kmh", "wheel_path"];

pub fn fleet_view(set: &ResultSet, opts: &FleetOptions) -> Result<FleetView, AnalysisError> {
    set.response_index(&opts.by)?;
    let p = &set.responses;
    let rows = set.responses_with_values()?;
    let mut aggs = vec![len().alias("intervals")];
    for m in FLEET_METRICS {
        aggs.push(super::over_length(m).alias(format!("{m}:mean")));
        aggs.push(col(m).quantile(lit(0.5), QuantileMethod::Linear).alias(format!("{m}:p50")));
        aggs.push(col(m).quantile(lit(0.95), QuantileMethod::Linear).alias(format!("{m}:p95")));
        aggs.push(col(m).max().alias(format!("{m}:max")));
    }
    let keys: Vec<Expr> = KEYS.iter().map(|k| col(*k)).collect();
    let df = collect(rows.clone().group_by(keys.clone()).agg(aggs).sort(KEYS, Default::default()), p)?;
    let mut cols = vec![
        TableColumn::text("vehicle", texts(&df, "vehicle", p)?),
        index_column(&df, "speed_kmh", "speed", p)?,
        TableColumn::text("wheel_path", texts(&df, "wheel_path", p)?),
        int_column(&df, "intervals", p)?,
    ];
    for m in FLEET_METRICS {
        for stat in ["mean", "p50", "p95", "max"] {
            let name = format!("{m}:{stat}");
            let stat = if stat == "mean" { super::over_length_phrase(m).trim_start_matches("length-weighted ") } else { stat };
            cols.push(TableColumn::number(&format!("{m} {stat}"), ResultSet::unit_of(m), 3, numbers(&df, &name, p)?));
        }
    }
    let distributions = Table::new(
        "Fleet over the network per vehicle, speed and wheel path: length-weighted RMS (accel, DLC) or mean (road stress factor), then the median, 95th percentile and maximum of the intervals' values",
        cols,
    );

    // Per vehicle, speed and wheel path: its worst sections.
    let by = opts.by.as_str();
    let order = RankOptions { method: RankMethod::Ordinal, descending: true };
    let place = col(by)
        .rank(order, None)
        .over([col("vehicle"), col("speed_kmh"), col("wheel_path")])
        .map_err(|source| AnalysisError::Query { path: p.clone(), source })?
        .alias("place");
    let df = collect(
        rows.with_column(place)
            .filter(col("place").lt_eq(lit(opts.top as u32)).and(col(by).is_not_null()))
            .sort_by_exprs(vec![col("vehicle"), col("speed_kmh"), col("wheel_path"), col("place")], SortMultipleOptions::default()),
        p,
    )?;
    let mut cols = vec![
        TableColumn::text("vehicle", texts(&df, "vehicle", p)?),
        index_column(&df, "speed_kmh", "speed", p)?,
        TableColumn::text("wheel_path", texts(&df, "wheel_path", p)?),
        int_column(&df, "place", p)?,
        TableColumn::text("run_id", texts(&df, "run_id", p)?),
        int_column(&df, "interval_index", p)?,
    ];
    cols.extend(station_columns(&df, p)?);
    cols.push(index_column(&df, by, by, p)?);
    let sensitive = Table::new(format!("The {} sections each vehicle is most sensitive to, by {by}", opts.top), cols);
    Ok(FleetView { distributions, sensitive })
}
