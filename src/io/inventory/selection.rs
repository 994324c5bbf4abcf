//! A shard's own runs: which runs an inventory decodes, and the row groups
//! and pages a selection needs (the others are never opened).

use super::*;

/// The row groups holding any of `ranges` (file rows, sorted, disjoint), and
/// the selection of those rows within them: a row group no selected row is
/// in is not opened at all (nor are its pages, damaged or not, decoded).
pub(super) fn select_in_groups(group_rows: &[u64], ranges: &[std::ops::Range<u64>]) -> (Vec<usize>, RowSelection) {
    let (mut groups, mut local) = (Vec::new(), Vec::new());
    let (mut start, mut kept_rows, mut next) = (0u64, 0u64, 0usize);
    for (g, &n) in group_rows.iter().enumerate() {
        let end = start + n;
        let first = next;
        // Ranges that touch this group; one may run on into the next.
        while next < ranges.len() && ranges[next].end <= end {
            next += 1;
        }
        let touching = ranges[first..(next + 1).min(ranges.len())].iter().filter(|r| r.start < end && r.end > start);
        let inside: Vec<std::ops::Range<usize>> =
            touching.map(|r| (r.start.max(start) - start + kept_rows) as usize..(r.end.min(end) - start + kept_rows) as usize).collect();
        if !inside.is_empty() {
            groups.push(g);
            local.extend(inside);
            kept_rows += n;
        }
        start = end;
    }
    (groups, RowSelection::from_consecutive_ranges(local.into_iter(), kept_rows as usize))
}

impl InventoryReader {
    /// Decodes only the runs `keep(run_id, passthrough)` accepts (a shard's):
    /// their ids and passthrough values are read first, then the elevations
    /// of those rows alone, skipping the other runs' pages. Every run is
    /// still returned in order, the others with `run = Err(NOT_SELECTED)`, so
    /// that positions and duplicate checks are those of the whole file. The
    /// long layout is selected by runs (stretches of rows of one id). Where
    /// selection cannot be used (runs not contiguous, data or a page index
    /// the first pass cannot read), the file is read whole, whose errors name
    /// the row group and column: `Ok(false)`.
    pub fn select_runs(&mut self, keep: &dyn Fn(&str, &[ArrayRef]) -> bool) -> Result<bool, InputError> {
        if self.rows_read > 0 || self.selection.is_some() || self.long_runs.is_some() {
            return Ok(false);
        }
        // Pass 1: ids and passthrough values (small: one value per run).
        let id_root = self.roots[self.cols.run_id];
        let pass_roots: Vec<usize> = self.cols.passthrough.iter().map(|&k| self.roots[k]).collect();
        let mut small: Vec<usize> = std::iter::once(id_root).chain(pass_roots.iter().copied()).collect();
        small.sort_unstable();
        let pos = |i: usize| small.iter().position(|&k| k == i).expect("projected");
        let reader = open_source(&self.path, &self.source, &small, 65_536, None)?;
        if self.layout == Layout::Long {
            return self.select_long_runs(reader, keep, pos(id_root), pass_roots.iter().map(|&r| pos(r)).collect());
        }
        let mut runs = VecDeque::new();
        for batch in guarded_batches(&self.path, reader) {
            // Data pass 1 cannot read: the whole read reports it, naming the row group and column.
            let Ok(b) = batch else { return Ok(false) };
            for i in 0..b.num_rows() {
                let passthrough: Vec<ArrayRef> = pass_roots.iter().map(|&r| b.column(pos(r)).slice(i, 1)).collect();
                // A null id is kept: decoding the run reports it.
                let (id, kept) = match string_at(b.column(pos(id_root)).as_ref(), i) {
                    Some(id) => {
                        let k = keep(&id, &passthrough);
                        (id, k)
                    }
                    None => (String::new(), true),
                };
                runs.push_back((id, passthrough, kept));
            }
        }
        if runs.len() as u64 != self.rows {
            return Ok(false); // the whole read reports the damage
        }
        // Pass 2: the selected rows, with the page index to skip whole pages of the others.
        let mut ranges: Vec<std::ops::Range<usize>> = Vec::new();
        for (row, (_, _, kept)) in runs.iter().enumerate() {
            if *kept {
                match ranges.last_mut() {
                    Some(r) if r.end == row => r.end = row + 1,
                    _ => ranges.push(row..row + 1),
                }
            }
        }
        let ranges: Vec<std::ops::Range<u64>> = ranges.into_iter().map(|r| r.start as u64..r.end as u64).collect();
        let selection = select_in_groups(&self.row_group_rows, &ranges);
        // A page index the reader cannot use: read the file whole instead.
        let Ok(reader) = self.open_batches(1, Some(selection)) else { return Ok(false) };
        self.reader = reader;
        self.selection = Some(runs);
        Ok(true)
    }

    /// [`InventoryReader::select_runs`] for the long layout: runs are the
    /// stretches of rows of one run id (pass 1 reads the ids and passthrough
    /// columns of every row); the selection keeps the rows of the chosen
    /// runs. Runs that are not contiguous are left to the whole read, which
    /// reports them.
    pub(super) fn select_long_runs(
        &mut self,
        reader: ParquetRecordBatchReader,
        keep: &dyn Fn(&str, &[ArrayRef]) -> bool,
        id_col: usize,
        pass_cols: Vec<usize>,
    ) -> Result<bool, InputError> {
        let mut runs: VecDeque<(String, Vec<ArrayRef>, bool)> = VecDeque::new();
        let mut spans: Vec<std::ops::Range<u64>> = Vec::new();
        let mut ids: HashSet<String> = HashSet::new();
        let mut row = 0u64;
        for batch in guarded_batches(&self.path, reader) {
            // Data pass 1 cannot read: the whole read reports it, naming the row group and column.
            let Ok(b) = batch else { return Ok(false) };
            let id_strings =
                Strings::of(b.column(id_col).as_ref()).ok_or_else(|| InputError::column(&self.path, "run_id", "is not a string column"))?;
            for i in 0..b.num_rows() {
                // A null id ends up in a run of its own name "", kept: decoding reports it.
                let id = id_strings.get(i);
                let same = runs.back().is_some_and(|(last, _, _)| id == Some(last.as_str()));
                if same {
                    spans.last_mut().expect("a run per entry").end = row + 1;
                } else {
                    let passthrough: Vec<ArrayRef> = pass_cols.iter().map(|&k| b.column(k).slice(i, 1)).collect();
                    let (id, kept) = match id.map(str::to_string) {
                        Some(id) => {
                            if !ids.insert(id.clone()) {
                                return Ok(false); // not contiguous: the whole read says so
                            }
                            let k = keep(&id, &passthrough);
                            (id, k)
                        }
                        None => (String::new(), true),
                    };
                    runs.push_back((id, passthrough, kept));
                    spans.push(row..row + 1);
                }
                row += 1;
            }
        }
        if row != self.rows {
            return Ok(false); // the whole read reports the damage
        }
        let mut ranges: Vec<std::ops::Range<u64>> = Vec::new();
        for ((_, _, kept), span) in runs.iter().zip(&spans) {
            if *kept {
                match ranges.last_mut() {
                    Some(r) if r.end == span.start => r.end = span.end,
                    _ => ranges.push(span.clone()),
                }
            }
        }
        let selection = select_in_groups(&self.row_group_rows, &ranges);
        let Ok(reader) = self.open_batches(65_536, Some(selection)) else { return Ok(false) };
        self.reader = reader;
        self.long_runs = Some(runs);
        self.long_ranges = ranges;
        Ok(true)
    }

    /// The file row of the `decoded`-th row read (rows of other shards' runs are skipped).
    pub(super) fn file_row(&self, decoded: u64) -> u64 {
        if self.long_runs.is_none() {
            return decoded;
        }
        let mut left = decoded;
        for r in &self.long_ranges {
            let n = r.end - r.start;
            if left < n {
                return r.start + left;
            }
            left -= n;
        }
        self.rows
    }

    /// Before a decoded long-layout run: the placeholders of the runs
    /// skipped before it, then its own entry (`None`: the end of the file,
    /// every remaining run skipped).
    pub(super) fn place_long_run(&mut self, run_id: Option<&str>) {
        let Some(runs) = self.long_runs.as_mut() else { return };
        let mut placeholders = Vec::new();
        while let Some((id, _, kept)) = runs.front() {
            if *kept && run_id.is_some_and(|r| r == id) {
                runs.pop_front();
                break;
            }
            if *kept {
                // A selected run the decoder did not deliver here: stop placing; the row counts will not add up.
                break;
            }
            let (id, passthrough, _) = runs.pop_front().expect("peeked");
            placeholders.push(RunItem { run_id: id, ordinal: 0, run: Err(NOT_SELECTED.into()), passthrough });
        }
        for mut item in placeholders {
            self.check_unique(&mut item);
            self.pending.push_back(item);
        }
    }
}

#[cfg(test)]
mod selection_tests {
    use super::select_in_groups;

    #[test]
    fn row_groups_without_a_selected_row_are_not_opened() {
        // Groups of 3, 3, 3, 3 rows; rows 1, 4..8 and 11 selected (one range across groups 1 and 2).
        let (groups, sel) = select_in_groups(&[3, 3, 3, 3], &[1..2, 4..8, 11..12]);
        assert_eq!(groups, vec![0, 1, 2, 3]);
        assert_eq!(sel.row_count(), 6);
        let (groups, sel) = select_in_groups(&[3, 3, 3, 3], &[4..5, 7..9]);
        assert_eq!(groups, vec![1, 2]);
        // Within groups 1 and 2 (6 rows): rows 1 and 4..6.
        let kept: Vec<std::ops::Range<usize>> = sel
            .iter()
            .scan(0, |at, s| {
                let r = *at..*at + s.row_count;
                *at += s.row_count;
                Some((!s.skip).then_some(r))
            })
            .flatten()
            .collect();
        assert_eq!(kept, vec![1..2, 4..6]);
        let (groups, sel) = select_in_groups(&[3, 3], &[]);
        assert!(groups.is_empty() && sel.row_count() == 0);
    }
}
