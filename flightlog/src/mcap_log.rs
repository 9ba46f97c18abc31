//! An `.mcap` file of a flight: the [`schema`](crate::schema) channels in zstd chunks.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;

use crate::schema::{Channel, Encoder};
use crate::{FlightLogError, Frame};

/// Bytes of messages a chunk holds before it is compressed and written: about 10 s of a live
/// flight, so that zstd sees enough repetition, and a monitor killed mid-chunk loses at most that
/// much (the CSV, flushed every 100 ms, is for flights that must survive a kill).
const CHUNK_BYTES: u64 = 2 << 20;
/// zstd level: 9 is within the writer thread's means at 500 frames/s and about 10 % smaller than
/// the default 3 (docs/outputs.md).
const ZSTD_LEVEL: u32 = 9;

/// Messages written per channel, and the file's size.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct McapStats {
    /// `(topic, messages)` of every channel of the file.
    pub messages: Vec<(&'static str, u64)>,
    pub bytes: u64,
}

/// Maps the simulated time of possibly several runs onto one increasing log time.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct LogClock {
    base_ns: u64,
    last_ns: Option<u64>,
}

impl LogClock {
    pub(crate) fn at(&mut self, sim_time_s: f64) -> u64 {
        let sim_ns = (sim_time_s.max(0.0) * 1e9).round() as u64;
        let mut t = self.base_ns + sim_ns;
        if let Some(last) = self.last_ns
            && t < last
        {
            // A new run starts over at t = 0: put it 1 ms after the last message.
            self.base_ns = last + 1_000_000 - sim_ns.min(last + 1_000_000);
            t = self.base_ns + sim_ns;
        }
        self.last_ns = Some(t.max(self.last_ns.unwrap_or(0)));
        t
    }
}

/// An open `.mcap` file.
pub struct McapLog {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    /// The file's channel id of each [`Channel`], if the file has it.
    ids: [Option<u16>; Channel::ALL.len()],
    counts: [u64; Channel::ALL.len()],
    encoder: Encoder,
    buf: Vec<u8>,
    clock: LogClock,
}

impl McapLog {
    /// Creates `path` with every channel (without `/loop` unless `live`: an offline episode has
    /// no loop) and a `quadloop` metadata record of `metadata`.
    pub fn create(
        path: &Path,
        live: bool,
        metadata: &[(&str, &str)],
    ) -> Result<McapLog, FlightLogError> {
        let file = File::create(path).map_err(|source| FlightLogError::Create {
            path: path.to_path_buf(),
            source,
        })?;
        let err = |source| FlightLogError::Mcap {
            path: path.to_path_buf(),
            source,
        };
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(ZSTD_LEVEL)
            .chunk_size(Some(CHUNK_BYTES))
            // 16 uncompressed bytes per message, as much as the compressed messages themselves;
            // readers find messages by the chunk indexes and read a chunk whole.
            .emit_message_indexes(false)
            .profile("")
            .library(concat!("quadloop-flightlog/", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(err)?;
        let mut ids = [None; Channel::ALL.len()];
        for channel in Channel::ALL {
            if channel == Channel::Loop && !live {
                continue;
            }
            let schema = channel.schema();
            let schema_id = writer
                .add_schema(&schema.name, &schema.encoding, &schema.data)
                .map_err(err)?;
            ids[channel as usize] = Some(
                writer
                    .add_channel(schema_id, channel.topic(), "protobuf", &BTreeMap::new())
                    .map_err(err)?,
            );
        }
        let metadata = mcap::records::Metadata {
            name: "quadloop".into(),
            metadata: metadata
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
        };
        writer.write_metadata(&metadata).map_err(err)?;
        Ok(McapLog {
            path: path.to_path_buf(),
            writer,
            ids,
            counts: [0; Channel::ALL.len()],
            encoder: Encoder::default(),
            buf: Vec::with_capacity(512),
            clock: LogClock::default(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes the messages of one period; returns its log time.
    pub fn write(&mut self, frame: &Frame) -> Result<u64, FlightLogError> {
        let log_time = self.clock.at(frame.sim_time_s);
        let (writer, ids, counts) = (&mut self.writer, &self.ids, &mut self.counts);
        let mut result = Ok(());
        self.encoder
            .encode(frame, log_time, &mut self.buf, |channel, bytes| {
                if let (Some(id), Ok(())) = (ids[channel as usize], &result) {
                    let header = MessageHeader {
                        channel_id: id,
                        sequence: counts[channel as usize] as u32,
                        log_time,
                        publish_time: log_time,
                    };
                    result = writer.write_to_known_channel(&header, bytes);
                    counts[channel as usize] += 1;
                }
            });
        result.map_err(|source| FlightLogError::Mcap {
            path: self.path.clone(),
            source,
        })?;
        Ok(log_time)
    }

    /// Writes an event (`kind`, its JSON) at simulated time `sim_time_s` on `/events`.
    pub fn event(
        &mut self,
        kind: &str,
        json: String,
        sim_time_s: f64,
    ) -> Result<(), FlightLogError> {
        let log_time = self.clock.at(sim_time_s);
        self.encoder.event(kind, json, log_time, &mut self.buf);
        let channel = Channel::Events as usize;
        let header = MessageHeader {
            channel_id: self.ids[channel].expect("every file has /events"),
            sequence: self.counts[channel] as u32,
            log_time,
            publish_time: log_time,
        };
        self.counts[channel] += 1;
        self.writer
            .write_to_known_channel(&header, &self.buf)
            .map_err(|source| FlightLogError::Mcap {
                path: self.path.clone(),
                source,
            })
    }

    /// Writes a whole offline episode (`runner::fly` at period `dt_s`) to `path`.
    pub fn write_trace(
        path: &Path,
        trace: &runner::trace::Trace,
        dt_s: f64,
        metadata: &[(&str, &str)],
    ) -> Result<McapStats, FlightLogError> {
        let mut log = McapLog::create(path, false, metadata)?;
        for row in &trace.rows {
            log.write(&Frame::offline(row, dt_s))?;
        }
        log.finish()
    }

    /// Writes the last chunk and the summary, and closes the file.
    pub fn finish(mut self) -> Result<McapStats, FlightLogError> {
        let err = |source| FlightLogError::Mcap {
            path: self.path.clone(),
            source,
        };
        self.writer.finish().map_err(err)?;
        drop(self.writer);
        let bytes = std::fs::metadata(&self.path).map_or(0, |m| m.len());
        Ok(McapStats {
            messages: Channel::ALL
                .iter()
                .filter(|c| self.ids[**c as usize].is_some())
                .map(|c| (c.topic(), self.counts[*c as usize]))
                .collect(),
            bytes,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_time_increases_across_runs() {
        let mut clock = LogClock::default();
        assert_eq!(clock.at(0.0), 0);
        assert_eq!(clock.at(0.004), 4_000_000);
        // A restarted plant starts over at t = 0.
        let t = clock.at(0.0);
        assert_eq!(t, 5_000_000);
        assert_eq!(clock.at(0.002), 7_000_000);
    }
}
