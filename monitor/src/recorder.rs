//! `samples.csv`, written by its own thread so the receive loop never waits on the disk.

use std::fs::File;
use std::io;
use std::path::Path;
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::{Pair, sample_record};

/// Rows the receive loop may be ahead of the disk (8 s of a 2 ms loop).
const QUEUE: usize = 4096;
/// The file is flushed at least this often, so a killed monitor leaves all but the last moments.
pub const FLUSH_EVERY: Duration = Duration::from_millis(100);

/// One line of `samples.csv`: a state, its command and the error between them.
pub type Row = Pair;

/// Sends rows to the writer thread; never blocks.
pub struct Recorder {
    sender: Option<SyncSender<Row>>,
    writer: Option<JoinHandle<io::Result<u64>>>,
    /// Rows dropped because the disk fell more than [`QUEUE`] rows behind.
    pub dropped: u64,
}

impl Recorder {
    /// Creates `path` and starts its writer thread.
    pub fn create(path: &Path) -> io::Result<Recorder> {
        let mut file = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(File::create(path)?);
        // The header line goes out at once, so that even a file of no rows names its columns.
        file.write_record(&crate::samples::header())?;
        file.flush()?;
        let (sender, receiver) = sync_channel(QUEUE);
        let writer = std::thread::Builder::new()
            .name("samples.csv".into())
            .spawn(move || write_rows(file, receiver))?;
        Ok(Recorder {
            sender: Some(sender),
            writer: Some(writer),
            dropped: 0,
        })
    }

    #[inline]
    pub fn push(&mut self, row: Row) {
        if let Some(sender) = &self.sender
            && let Err(TrySendError::Full(_)) = sender.try_send(row)
        {
            self.dropped += 1;
        }
    }

    /// Stops the writer after the queued rows; returns how many rows the file holds.
    pub fn finish(mut self) -> io::Result<u64> {
        self.sender.take();
        match self.writer.take().map(JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(io::Error::other("the samples.csv writer panicked")),
            None => Ok(0),
        }
    }
}

fn write_rows(mut file: csv::Writer<File>, rows: Receiver<Row>) -> io::Result<u64> {
    let mut written = 0;
    let mut last_flush = Instant::now();
    let mut previous: Option<(u64, u64)> = None;
    loop {
        match rows.recv_timeout(FLUSH_EVERY) {
            Ok(row) => {
                let h = &row.state.header;
                let period = match previous {
                    Some((run, stamp)) if run == h.run_id => {
                        h.publish_stamp_ns.saturating_sub(stamp)
                    }
                    _ => 0,
                };
                previous = Some((h.run_id, h.publish_stamp_ns));
                file.serialize(sample_record(&row, period))?;
                written += 1;
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if last_flush.elapsed() >= FLUSH_EVERY {
            file.flush()?;
            last_flush = Instant::now();
        }
    }
    file.flush()?;
    Ok(written)
}
