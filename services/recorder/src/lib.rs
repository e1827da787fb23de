//! The recorder (DESIGN §6): every topic at full rate to MCAP (`henre_runlog::mcap`: JSON
//! messages with JSON Schemas, log time = the deployment clock).
//!
//! [`Recorder`] orders what it receives before writing, so a lockstep recording depends on the
//! seed only, not on the order in which samples from different processes happened to arrive:
//! messages are sorted by (stamp, topic, source, sequence) and written once complete.
//!
//! - **Lockstep:** tick k is complete once valve-io's plant inputs of tick k + 2 have been
//!   received (every sample of tick k is published before them — the lockstep protocol orders
//!   it). The process drains `PLANT_INPUTS` first and the other topics after it, so the cutoff
//!   never runs ahead of what has arrived. Ticks past the plant's last tick minus 2 and the
//!   heartbeats of services outside the watchdog's view (the recorder's own: its pace is the
//!   machine's, not the run's) are not recorded.
//! - **Real time:** messages are written once they are `reorder_ms` older than the newest one.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use henre_runlog::mcap::{Compression, LogWriter, McapLogError, Recorded};
use henre_runtime::{ConfigError, Section, check_range};
use serde::Deserialize;

/// `[recorder]` section of the deployment file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecorderConfig {
    /// Chunk compression: "zstd", "lz4" or "none".
    pub compression: String,
    /// Real time: how long messages wait to be ordered before they are written (ms).
    pub reorder_ms: u32,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        Self { compression: "zstd".into(), reorder_ms: 200 }
    }
}

impl Section for RecorderConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        self.compression()?;
        check_range("reorder_ms", self.reorder_ms, 1, 60_000)
    }
}

impl RecorderConfig {
    pub fn compression(&self) -> Result<Compression, ConfigError> {
        match self.compression.as_str() {
            "zstd" => Ok(Compression::Zstd),
            "lz4" => Ok(Compression::Lz4),
            "none" => Ok(Compression::None),
            other => Err(ConfigError::invalid("compression", format!("{other:?}"), "\"zstd\", \"lz4\" or \"none\"")),
        }
    }
}

type Key = (u64, u8, u32, u64);

/// Orders and writes samples.
pub struct Recorder<W: Write + Seek> {
    writer: LogWriter<W>,
    pending: BTreeMap<Key, Recorded>,
    lockstep: bool,
    period_ns: u64,
    /// Lockstep: heartbeat sources recorded ([`henre_shared_types::ServiceId::bit`] mask).
    heartbeat_sources: u32,
    /// Lockstep: last tick recorded at most (the plant's last tick − 2), if the run is bounded.
    last_tick: Option<u64>,
    reorder_ns: u64,
    newest_stamp: u64,
    complete_tick: Option<u64>,
    dropped: u64,
}

impl<W: Write + Seek> Recorder<W> {
    /// `heartbeat_sources`/`plant_ticks` matter in lockstep only (`plant_ticks` 0: unbounded).
    pub fn new(
        writer: LogWriter<W>,
        lockstep: bool,
        period_ns: u64,
        heartbeat_sources: u32,
        plant_ticks: u64,
        reorder_ms: u32,
    ) -> Self {
        Self {
            writer,
            pending: BTreeMap::new(),
            lockstep,
            period_ns,
            heartbeat_sources,
            last_tick: (plant_ticks > 0).then(|| plant_ticks.saturating_sub(2)),
            reorder_ns: u64::from(reorder_ms) * 1_000_000,
            newest_stamp: 0,
            complete_tick: None,
            dropped: 0,
        }
    }

    /// Take one received sample.
    pub fn offer(&mut self, r: Recorded) {
        let h = *r.header();
        if self.lockstep {
            if let Recorded::Heartbeat(_) = r
                && self.heartbeat_sources & (1u32 << h.source.min(31)) == 0
            {
                return;
            }
            if let Recorded::PlantInputs(_) = r {
                let c = h.tick.saturating_sub(2);
                self.complete_tick = Some(self.complete_tick.map_or(c, |x| x.max(c)));
            }
            if self.last_tick.is_some_and(|t| h.tick > t) {
                self.dropped += 1;
                return;
            }
        }
        self.newest_stamp = self.newest_stamp.max(h.stamp_ns);
        self.pending.insert((h.stamp_ns, r.topic_index() as u8, h.source, h.seq), r);
    }

    /// Write what is complete.
    pub fn flush(&mut self) -> Result<(), McapLogError> {
        let bound = if self.lockstep {
            match self.complete_tick {
                Some(t) => t.saturating_mul(self.period_ns),
                None => return Ok(()),
            }
        } else {
            match self.newest_stamp.checked_sub(self.reorder_ns) {
                Some(b) => b,
                None => return Ok(()),
            }
        };
        self.write_until(bound)
    }

    fn write_until(&mut self, bound: u64) -> Result<(), McapLogError> {
        while let Some(entry) = self.pending.first_entry() {
            if entry.key().0 > bound {
                break;
            }
            let r = entry.remove();
            self.writer.write(&r)?;
        }
        Ok(())
    }

    /// Write the rest (lockstep: only complete ticks) and the summary.
    pub fn finish(mut self) -> Result<(W, u64), McapLogError> {
        if self.lockstep {
            self.flush()?;
        } else {
            self.write_until(u64::MAX)?;
        }
        let n = self.writer.messages();
        Ok((self.writer.finish()?, n))
    }

    /// Messages written so far.
    pub fn written(&self) -> u64 {
        self.writer.messages()
    }

    /// Samples past the last recorded tick.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use henre_shared_types::{Heartbeat, PlantInputs, SampleHeader, SensorFrame, ServiceId};

    fn hdr(s: ServiceId, tick: u64, seq: u64) -> SampleHeader {
        SampleHeader { tick, seq, stamp_ns: tick * 1_000_000, ..SampleHeader::new(s) }
    }

    fn lockstep_run(order: &[usize]) -> Vec<u8> {
        let w = LogWriter::new(std::io::Cursor::new(Vec::new()), Compression::Zstd).expect("writer");
        let mut rec = Recorder::new(w, true, 1_000_000, ServiceId::ValveIo.bit(), 0, 200);
        let mut all = Vec::new();
        for k in 1..=6u64 {
            all.push(Recorded::SensorFrame(SensorFrame {
                header: hdr(ServiceId::ValveIo, k, k),
                ..Default::default()
            }));
            all.push(Recorded::Heartbeat(Heartbeat { header: hdr(ServiceId::ValveIo, k, k), ..Default::default() }));
            all.push(Recorded::Heartbeat(Heartbeat { header: hdr(ServiceId::Recorder, k, k), ..Default::default() }));
            all.push(Recorded::PlantInputs(PlantInputs {
                header: hdr(ServiceId::ValveIo, k, k),
                ..Default::default()
            }));
        }
        for &i in order {
            rec.offer(all[i]);
            rec.flush().expect("flush");
        }
        rec.finish().expect("finish").0.into_inner()
    }

    #[test]
    fn lockstep_recording_does_not_depend_on_arrival_order() {
        let n = 24;
        let forward: Vec<usize> = (0..n).collect();
        // a different interleaving that respects the protocol: within a tick the plant inputs
        // come last, the other samples of tick k arrive in any order before inputs of k + 2
        let mut shuffled = Vec::new();
        for k in 0..6 {
            shuffled.extend([k * 4 + 2, k * 4 + 1, k * 4, k * 4 + 3]);
        }
        let a = lockstep_run(&forward);
        assert_eq!(a, lockstep_run(&shuffled));
        let back = henre_runlog::mcap::read_bytes(&a).expect("reads");
        // ticks 1..=4 complete (inputs of tick 6 seen), 3 recorded topics per tick, the
        // recorder's own heartbeat left out
        assert_eq!(back.len(), 4 * 3);
        assert!(back.iter().all(|r| r.header().source != ServiceId::Recorder as u32));
        let ticks: Vec<u64> = back.iter().map(|r| r.header().tick).collect();
        assert!(ticks.windows(2).all(|w| w[0] <= w[1]), "ordered by time");
    }

    #[test]
    fn a_bounded_run_records_up_to_the_last_tick_minus_two() {
        let w = LogWriter::new(std::io::Cursor::new(Vec::new()), Compression::None).expect("writer");
        let mut rec = Recorder::new(w, true, 1_000_000, 0, 10, 200);
        for k in 1..=10u64 {
            rec.offer(Recorded::PlantInputs(PlantInputs {
                header: hdr(ServiceId::ValveIo, k, k),
                ..Default::default()
            }));
        }
        let (bytes, n) = rec.finish().expect("finish");
        assert_eq!(n, 8, "ticks 1..=8");
        assert_eq!(henre_runlog::mcap::read_bytes(&bytes.into_inner()).expect("reads").len(), 8);
    }

    #[test]
    fn realtime_writes_everything_in_time_order_at_finish() {
        let w = LogWriter::new(std::io::Cursor::new(Vec::new()), Compression::None).expect("writer");
        let mut rec = Recorder::new(w, false, 1_000_000, 0, 0, 200);
        for k in [3u64, 1, 2] {
            rec.offer(Recorded::SensorFrame(SensorFrame {
                header: hdr(ServiceId::ValveIo, k, k),
                ..Default::default()
            }));
        }
        rec.flush().expect("flush");
        assert_eq!(rec.written(), 0, "within the reorder window");
        let (bytes, n) = rec.finish().expect("finish");
        assert_eq!(n, 3);
        let back = henre_runlog::mcap::read_bytes(&bytes.into_inner()).expect("reads");
        assert_eq!(back.iter().map(|r| r.header().tick).collect::<Vec<_>>(), vec![1, 2, 3]);
    }

    #[test]
    fn config_is_validated() {
        let c = RecorderConfig { compression: "brotli".into(), ..Default::default() };
        assert!(c.validate().unwrap_err().to_string().contains("compression"));
        assert!(RecorderConfig::default().validate().is_ok());
    }
}
