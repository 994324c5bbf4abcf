//! Wide inventories with both wheel paths: the right path's column is
//! decoded on a thread of its own, a batch ahead, beside the other columns.
//! Decoding is most of an IRI job's time and one reader thread was its
//! critical path; two decoders put it on two cores.

use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Arc;

use arrow_array::RecordBatch;
use arrow_schema::{ArrowError, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReader;

use crate::io::plumbing::guard;

/// What one decoder step gives: a batch, the end, a decoder error, or the
/// message of a decoder panic (caught by [`guard::decode`]).
pub(super) type Decoded = Result<Option<Result<RecordBatch, ArrowError>>, String>;

/// Batches decoded ahead by the side thread (each holds one run's column).
const AHEAD: usize = 2;

/// The projected columns' batches, from one decoder or two.
pub(super) struct BatchReader {
    main: ParquetRecordBatchReader,
    side: Option<Side>,
}

/// The column a second decoder reads, and where it goes in the batch.
struct Side {
    /// Its position among the projected columns.
    at: usize,
    state: SideState,
}

enum SideState {
    /// Not started: the thread starts at the first batch, so that a job's
    /// readers, all opened up front, do not all decode at once.
    Idle(ParquetRecordBatchReader),
    Running(Receiver<Decoded>),
    Done,
}

impl BatchReader {
    /// All projected columns from one decoder.
    pub(super) fn whole(main: ParquetRecordBatchReader) -> Self {
        BatchReader { main, side: None }
    }

    /// The projected columns but one from `main`, that one (at position
    /// `at` among them) from `side`, on its own thread. Both must read the
    /// same rows in the same batches.
    pub(super) fn split(main: ParquetRecordBatchReader, side: ParquetRecordBatchReader, at: usize) -> Self {
        BatchReader { main, side: Some(Side { at, state: SideState::Idle(side) }) }
    }

    /// The next batch of all projected columns, in projection order.
    pub(super) fn next_batch(&mut self) -> Decoded {
        let main = guard::decode(|| self.main.next());
        let Some(side) = self.side.as_mut() else { return main };
        let other = side.next();
        match (main, other) {
            (Err(panic), _) | (_, Err(panic)) => Err(panic),
            (Ok(Some(Err(e))), _) | (_, Ok(Some(Err(e)))) => Ok(Some(Err(e))),
            (Ok(None), Ok(None)) => Ok(None),
            (Ok(Some(Ok(a))), Ok(Some(Ok(b)))) if a.num_rows() == b.num_rows() && b.num_columns() == 1 => Ok(Some(join(a, b, side.at))),
            // The decoders disagree on the rows: the caller finds the damaged column.
            _ => Ok(Some(Err(ArrowError::ParquetError("the columns of a row group hold different numbers of rows".into())))),
        }
    }
}

impl Side {
    fn next(&mut self) -> Decoded {
        let rx = match std::mem::replace(&mut self.state, SideState::Done) {
            SideState::Idle(reader) => start(reader)?,
            SideState::Running(rx) => rx,
            SideState::Done => return Ok(None),
        };
        let Ok(decoded) = rx.recv() else { return Err("the decoder thread stopped".into()) };
        // After the end or an error the thread has stopped: the state stays `Done`.
        if matches!(decoded, Ok(Some(Ok(_)))) {
            self.state = SideState::Running(rx);
        }
        decoded
    }
}

/// Starts the thread that decodes `reader` ahead, until its end, its first
/// error, or the receiver is dropped (the job stopped).
fn start(mut reader: ParquetRecordBatchReader) -> Result<Receiver<Decoded>, String> {
    let (tx, rx) = sync_channel(AHEAD);
    std::thread::Builder::new()
        .name("trri-decode".into())
        .spawn(move || loop {
            let decoded = guard::decode(|| reader.next());
            let last = !matches!(decoded, Ok(Some(Ok(_))));
            if tx.send(decoded).is_err() || last {
                break;
            }
        })
        .map_err(|e| format!("cannot start a decoder thread: {e}"))?;
    Ok(rx)
}

/// `a`'s columns with `b`'s one column inserted at position `at`.
fn join(a: RecordBatch, b: RecordBatch, at: usize) -> Result<RecordBatch, ArrowError> {
    let mut fields: Vec<_> = a.schema().fields().iter().cloned().collect();
    let mut columns = a.columns().to_vec();
    fields.insert(at, b.schema().field(0).clone().into());
    columns.insert(at, b.column(0).clone());
    RecordBatch::try_new(Arc::new(Schema::new(fields)), columns)
}
