//! Record batches into runs: the wide layout a row per run, the long layout
//! a run from consecutive rows of one run_id.

use super::elevations::Elevations;
use super::*;

impl InventoryReader {
    /// A wide-layout row (`b` holds one) and its elevations, read beside it.
    pub(super) fn wide_row(&mut self, b: &RecordBatch, elevations: [Option<Elevations>; 2]) -> Result<(), InputError> {
        let c = self.cols.clone();
        // The batch's one row.
        let i = 0;
        let run_id = string_at(b.column(c.run_id).as_ref(), i)
            .ok_or_else(|| InputError::column(&self.path, "run_id", "a row has a null run_id; every run needs an id"))?;
        check_run_id_length(&self.path, &run_id)?;
        let passthrough = c.passthrough.iter().map(|&k| b.column(k).slice(i, 1)).collect();
        let [left, right] = elevations.map(Option::flatten);
        let scalar = |col: Option<usize>| col.and_then(|j| to_f64(&b.column(j).slice(i, 1)).map(|v| v[0]));
        let start = scalar(c.start).filter(|v| !v.is_nan()).unwrap_or(0.0);
        let stations = match (c.station.and_then(|j| list_row_f64(b.column(j).as_ref(), i)), scalar(c.dx)) {
            (Some(x), _) => Ok(Stations::Irregular(x)),
            (None, Some(dx)) if dx > 0.0 && dx.is_finite() => Ok(Stations::Uniform { start_m: start, dx_m: dx }),
            (None, Some(dx)) => Err(format!("dx_m = {dx}: the sample interval must be > 0")),
            (None, None) => Err("neither dx_m nor station_m is set for this run".to_string()),
        };
        let run = stations.and_then(|stations| {
            if left.is_none() && right.is_none() {
                return Err("both left_elev and right_elev are null".into());
            }
            Ok(RawRun { run_id: run_id.clone(), stations, left, right, metadata: Vec::new() })
        });
        let mut item = RunItem { run_id, ordinal: 0, run, passthrough };
        self.check_unique(&mut item);
        self.pending.push_back(item);
        Ok(())
    }

    pub(super) fn finish_long(&mut self) {
        let Some(r) = self.long.take() else { return };
        self.place_long_run(Some(&r.run_id));
        let n = r.stations.len();
        let sorted = r.stations.windows(2).all(|w| w[0] <= w[1]);
        let (x, left, right) = if sorted {
            // The usual case: rows already in station order.
            let some = |v: Vec<f64>| (!v.is_empty()).then_some(v);
            (r.stations, some(r.left), some(r.right))
        } else {
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&a, &b| r.stations[a].total_cmp(&r.stations[b]));
            let pick = |v: &Vec<f64>| (!v.is_empty()).then(|| order.iter().map(|&i| v[i]).collect::<Vec<f64>>());
            (order.iter().map(|&i| r.stations[i]).collect::<Vec<f64>>(), pick(&r.left), pick(&r.right))
        };
        let run = match x.windows(2).position(|w| !(w[1] > w[0])) {
            _ if n < 2 => Err(format!("{n} sample: a run needs at least 2")),
            Some(k) if x[k] == x[k + 1] => Err(format!("duplicate station {} m (two rows of this run at the same station)", x[k])),
            Some(k) => Err(format!("station_m is not a number near {} m", x[k])),
            None => {
                Ok(RawRun { run_id: r.run_id.clone(), stations: crate::io::profiles::text::classify(x), left, right, metadata: Vec::new() })
            }
        };
        let mut item = RunItem { run_id: r.run_id, ordinal: 0, run, passthrough: r.passthrough };
        self.check_unique(&mut item);
        self.pending.push_back(item);
    }

    pub(super) fn long_batch(&mut self, b: &RecordBatch) -> Result<(), InputError> {
        let c = self.cols.clone();
        let station = to_f64(b.column(c.station.expect("long layout has station_m")).as_ref()).expect("checked numeric");
        let scale = |k: usize| self.units[k].map_or(1.0, LengthUnit::to_m);
        let left = c.left.map(|j| to_f64(b.column(j).as_ref()).expect("checked numeric"));
        let right = c.right.map(|j| to_f64(b.column(j).as_ref()).expect("checked numeric"));
        let (sl, sr) = (scale(0), scale(1));
        let ids = Strings::of(b.column(c.run_id).as_ref()).expect("checked string");
        let path = self.path.clone();
        let null_id = || InputError::column(&path, "run_id", "a row has a null run_id; every sample needs its run's id");
        let n = b.num_rows();
        let mut i = 0;
        while i < n {
            // Rows i..j belong to one run.
            let id = ids.get(i).ok_or_else(null_id)?;
            check_run_id_length(&path, id)?;
            let mut j = i + 1;
            while j < n && ids.get(j) == Some(id) {
                j += 1;
            }
            if self.long.as_ref().is_none_or(|r| r.run_id != id) {
                self.finish_long();
                if self.seen.contains(id) {
                    return Err(InputError::run(
                        &self.path,
                        id,
                        "rows of this run are not contiguous; sort the long-layout file by run_id (then station_m) so runs can be streamed",
                    ));
                }
                let passthrough = c.passthrough.iter().map(|&k| b.column(k).slice(i, 1)).collect();
                self.long =
                    Some(LongRun { run_id: id.to_string(), stations: Vec::new(), left: Vec::new(), right: Vec::new(), passthrough });
            }
            let r = self.long.as_mut().expect("started above");
            r.stations.extend_from_slice(&station[i..j]);
            if let Some(l) = &left {
                r.left.extend(l[i..j].iter().map(|v| v * sl));
            }
            if let Some(rv) = &right {
                r.right.extend(rv[i..j].iter().map(|v| v * sr));
            }
            i = j;
        }
        Ok(())
    }
}
