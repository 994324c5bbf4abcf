//! The decoders of an inventory: its scalar columns in Arrow batches and,
//! in the wide layout, each wheel path's elevations a row at a time
//! ([`ElevationColumn`]). With both paths the right one is decoded on a
//! thread of its own, rows ahead: decoding is most of an IRI job's time
//! and one reader thread was its critical path; two put it on two cores.

use std::sync::mpsc::{sync_channel, Receiver};

use arrow_array::RecordBatch;
use arrow_schema::ArrowError;
use parquet::arrow::arrow_reader::ParquetRecordBatchReader;

use super::elevations::{ElevationColumn, Elevations};
use crate::io::plumbing::guard;

/// One step of the decoders: the batch of the columns other than the
/// elevations and, in the wide layout, the row's elevations per wheel path
/// (`None` where the file has no such column).
pub(super) struct Step {
    pub batch: RecordBatch,
    pub elevations: [Option<Elevations>; 2],
}

/// What one decoder step gives: a step, the end, a decoder error, or the
/// message of a decoder panic (caught by [`guard::decode`]).
pub(super) type Decoded = Result<Option<Result<Step, ArrowError>>, String>;

/// What the side thread gives per row: its elevations, the end, a decoder
/// error, or a decoder panic's message.
type SideDecoded = Result<Option<Result<Elevations, String>>, String>;

/// Rows decoded ahead by the side thread.
const AHEAD: usize = 2;

/// The projected columns' batches, and the elevation columns of a wide
/// inventory (the right one on its own thread where there are both).
pub(super) struct BatchReader {
    main: ParquetRecordBatchReader,
    left: Option<ElevationColumn>,
    right: Option<Right>,
}

/// The right path's column: read inline (the only path), or on a thread of its own.
enum Right {
    Inline(Box<ElevationColumn>),
    Side(SideState),
}

enum SideState {
    /// Not started: the thread starts at the first row, so that a job's
    /// readers, all opened up front, do not all decode at once.
    Idle(Box<ElevationColumn>),
    Running(Receiver<SideDecoded>),
    Done,
}

impl BatchReader {
    /// `main`'s batches, with the elevation columns `[left, right]` read a
    /// row per batch beside them (the wide layout: `main` in batches of one
    /// row over the same rows).
    pub(super) fn new(main: ParquetRecordBatchReader, elevations: [Option<ElevationColumn>; 2]) -> Self {
        let [left, right] = elevations;
        let right = right.map(|r| if left.is_some() { Right::Side(SideState::Idle(Box::new(r))) } else { Right::Inline(Box::new(r)) });
        BatchReader { main, left, right }
    }

    /// The next batch of the projected columns, with the row's elevations.
    pub(super) fn next_batch(&mut self) -> Decoded {
        // The side thread first: its first row (a dictionary page and a data
        // page to decode) then overlaps the left path's and the batch's
        // instead of following them (10–20 ms of a job's start, one core idle).
        if let Some(Right::Side(side)) = self.right.as_mut() {
            side.start()?;
        }
        let main = guard::decode(|| self.main.next())?;
        if self.left.is_none() && self.right.is_none() {
            return Ok(main.map(|b| b.map(|batch| Step { batch, elevations: [None, None] })));
        }
        let left = match self.left.as_mut() {
            Some(c) => Some(guard::decode(|| c.next_run())?),
            None => None,
        };
        let right = match self.right.as_mut() {
            Some(Right::Inline(c)) => Some(guard::decode(|| c.next_run())?),
            Some(Right::Side(side)) => Some(match side.next()? {
                None => Ok(None),
                Some(Ok(e)) => Ok(Some(e)),
                Some(Err(e)) => Err(e),
            }),
            None => None,
        };
        let damaged = |why: String| Ok(Some(Err(ArrowError::ParquetError(why))));
        let (mut elevations, mut columns, mut ended) = ([None, None], 0, 0);
        for (k, column) in [left, right].into_iter().enumerate() {
            match column {
                None => continue,
                Some(Err(why)) => return damaged(why),
                Some(Ok(None)) => ended += 1,
                Some(Ok(Some(e))) => elevations[k] = Some(e),
            }
            columns += 1;
        }
        match main {
            Some(Err(e)) => Ok(Some(Err(e))),
            None if ended == columns => Ok(None),
            Some(Ok(batch)) if ended == 0 && batch.num_rows() == 1 => Ok(Some(Ok(Step { batch, elevations }))),
            // The decoders disagree on the rows: the caller finds the damaged column.
            _ => damaged("the columns of a row group hold different numbers of rows".into()),
        }
    }
}

impl SideState {
    /// Starts the thread if it has not started yet.
    fn start(&mut self) -> Result<(), String> {
        if let SideState::Idle(_) = self {
            let SideState::Idle(column) = std::mem::replace(self, SideState::Done) else { unreachable!("matched above") };
            *self = SideState::Running(start(*column)?);
        }
        Ok(())
    }

    fn next(&mut self) -> SideDecoded {
        self.start()?;
        // Started above: running, or done.
        let SideState::Running(rx) = std::mem::replace(self, SideState::Done) else { return Ok(None) };
        let Ok(decoded) = rx.recv() else { return Err("the decoder thread stopped".into()) };
        // After the end or an error the thread has stopped: the state stays `Done`.
        if matches!(decoded, Ok(Some(Ok(_)))) {
            *self = SideState::Running(rx);
        }
        decoded
    }
}

/// Starts the thread that decodes `column` ahead, until its end, its first
/// error, or the receiver is dropped (the job stopped).
fn start(mut column: ElevationColumn) -> Result<Receiver<SideDecoded>, String> {
    let (tx, rx) = sync_channel(AHEAD);
    std::thread::Builder::new()
        .name("trri-decode".into())
        .spawn(move || loop {
            let decoded = guard::decode(|| column.next_run()).map(Result::transpose);
            let last = !matches!(decoded, Ok(Some(Ok(_))));
            if tx.send(decoded).is_err() || last {
                break;
            }
        })
        .map_err(|e| format!("cannot start a decoder thread: {e}"))?;
    Ok(rx)
}
