//! MCAP recording in the `ros2` profile, so that `ros2 bag info/play` (with the mcap storage
//! plugin) and Foxglove open the file as they open a rosbag2 recording:
//!
//! * one schema per message type: name `pkg/msg/Name`, encoding `ros2msg`, data the type's
//!   [`RosMessage::DEFINITION`] (rosbag2's concatenated `.msg` text);
//! * one channel per topic: the ROS topic name, message encoding `cdr`, metadata
//!   `offered_qos_profiles` (rosbag2's YAML of the writer's QoS);
//! * every message is the serialized payload RustDDS puts on the wire for it ([`cdr_bytes`]:
//!   4-byte encapsulation header `00 01 00 00` + little-endian CDR body), the bytes rosbag2
//!   stores; log and publish times are given by the caller (the plant uses simulated time);
//! * chunked ([`CHUNK_SIZE`], zstd-compressed: the `mcap` crate's `zstd` feature builds the
//!   zstd C sources with `cc`, no system library) with message indexes, chunk indexes,
//!   statistics and summary offsets, so readers can seek. The chunk indexes stay in memory
//!   until the summary is written at the end, one per chunk with an offset per channel: the
//!   one part of the recorder that grows with the run (see [`CHUNK_SIZE`]). A split recording
//!   ([`Recorder::create_split`], rosbag2's `--max-bag-duration`) bounds it: every `S` seconds
//!   of log time the file is finished (summary written, indexes freed) and the next one begun,
//!   `run_0.mcap`, `run_1.mcap`, ..., each a complete MCAP with every schema and channel;
//! * written on its own thread ([`Recorder::spawn`] -> [`RecorderThread`]): the caller only
//!   serializes (as the publisher does anyway) and queues the bytes, in batches the thread
//!   hands back for reuse, so compression (single-threaded zstd, on that thread) and file I/O
//!   are off the step's critical path. The queue is unbounded: no message is dropped.
//!
//! Errors name the file. [`Recorder::finish`] writes the summary section and the footer and
//! flushes the file; a recorder dropped without it leaves a file without summary (readable by
//! streaming readers, as `mcap recover` does), so callers finish on every exit path.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::marker::PhantomData;
use std::path::{Path, PathBuf};

use formation_msgs::RosMessage;
use ros2_client::dds::rustdds::{
    self,
    no_key::{DeserializerAdapter, SerializerAdapter},
    CDRDeserializerAdapter, CDRSerializerAdapter, SerializedPayload,
};
use ros2_client::qos::{Durability, History, Reliability};
use ros2_client::QosProfile;
use serde::Serialize;

use crate::{Error, Result};

/// The serialized payload that a ros2-client `Publisher` sends for `msg` (RustDDS's
/// `CDRSerializerAdapter`, little endian), encapsulation header included.
pub fn cdr_bytes<T: Serialize>(msg: &T) -> std::result::Result<Vec<u8>, String> {
    let mut out = Vec::new();
    cdr_append(msg, &mut out)?;
    Ok(out)
}

/// [`cdr_bytes`] appended to `out`: the representation identifier, the representation options
/// (zero) and the CDR body, as RustDDS's `SerializedPayload` lays them out on the wire (tested),
/// without building that payload and copying it twice. `out` is unchanged on an error.
pub fn cdr_append<T: Serialize>(msg: &T, out: &mut Vec<u8>) -> std::result::Result<(), String> {
    let body = <CDRSerializerAdapter<T> as SerializerAdapter<T>>::to_bytes(msg)
        .map_err(|e| format!("CDR serialization failed: {e}"))?;
    let encoding = <CDRSerializerAdapter<T> as SerializerAdapter<T>>::output_encoding();
    out.reserve(4 + body.len());
    out.extend_from_slice(&encoding.to_bytes());
    out.extend_from_slice(&[0, 0]);
    out.extend_from_slice(&body);
    Ok(())
}

/// Decodes a serialized payload (encapsulation header + CDR body) the way a ros2-client
/// `Subscription` does (RustDDS's `CDRDeserializerAdapter`). Errors name the message type.
pub fn decode_cdr<T: RosMessage>(bytes: &[u8]) -> std::result::Result<T, String> {
    let what = T::TYPE_NAME;
    let payload = SerializedPayload::from_bytes(&rustdds::bytes::Bytes::copy_from_slice(bytes))
        .map_err(|e| format!("{what}: bad serialized payload: {e}"))?;
    let encoding = payload.representation_identifier;
    if !<CDRDeserializerAdapter<T> as DeserializerAdapter<T>>::supported_encodings()
        .contains(&encoding)
    {
        return Err(format!(
            "{what}: unsupported representation identifier {encoding:?}"
        ));
    }
    <CDRDeserializerAdapter<T> as DeserializerAdapter<T>>::from_bytes(&payload.value, encoding)
        .map_err(|e| format!("{what}: CDR decoding failed: {e}"))
}

/// rosbag2's `offered_qos_profiles` YAML (one profile, numeric enums as rosbag2 writes them
/// since Foxy: history 1 keep last / 2 keep all, reliability 1 reliable / 2 best effort,
/// durability 1 transient local / 2 volatile, liveliness 1 automatic, infinite durations).
pub fn offered_qos_yaml(qos: &QosProfile) -> String {
    let (history, depth) = match qos.history {
        History::KeepAll => (2, 0),
        History::KeepLast { depth } => (1, depth),
    };
    let reliability = match qos.reliability {
        Reliability::BestEffort => 2,
        Reliability::Reliable { .. } => 1,
    };
    let durability = match qos.durability {
        Durability::TransientLocal => 1,
        Durability::Volatile => 2,
    };
    let inf = "\n    sec: 2147483647\n    nsec: 4294967295";
    format!(
        "- history: {history}\n  depth: {depth}\n  reliability: {reliability}\n  durability: {durability}\n  deadline:{inf}\n  lifespan:{inf}\n  liveliness: 1\n  liveliness_lease_duration:{inf}\n  avoid_ros_namespace_conventions: false"
    )
}

/// A channel of a [`Recorder`] carrying messages of type `T`.
#[derive(Debug)]
pub struct Channel<T> {
    id: u16,
    topic: String,
    _type: PhantomData<fn(&T)>,
}

impl<T> Channel<T> {
    /// The topic name.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// A schema or a channel as added, replayed at the start of each file of a split recording.
#[derive(Debug, Clone)]
enum Def {
    Schema {
        id: u16,
        name: &'static str,
        data: &'static str,
    },
    Channel {
        id: u16,
        schema: u16,
        topic: String,
        metadata: BTreeMap<String, String>,
    },
}

/// An MCAP recording being written (module documentation): one file, or one file per
/// `split` nanoseconds of log time.
pub struct Recorder {
    /// The file being written.
    path: PathBuf,
    /// The path given to [`Recorder::create_split`] (`DIR/run.mcap`): the files of a split
    /// recording are named after it (`DIR/run_K.mcap`).
    base: PathBuf,
    split: Option<std::num::NonZeroU64>,
    /// The log-time slot (`log_time / split`) of the file being written.
    slot: u64,
    /// The files finished so far and their sizes, in order.
    finished: Vec<(PathBuf, u64)>,
    defs: Vec<Def>,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    schemas: BTreeMap<&'static str, u16>,
    topics: BTreeMap<String, &'static str>,
    sequence: u32,
    messages: u64,
    bytes: u64,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .field("messages", &self.messages)
            .finish_non_exhaustive()
    }
}

/// Uncompressed size at which a chunk is closed: 4 MiB. Each closed chunk leaves its chunk
/// index (an offset per channel it holds) in memory until the file is finished, so the
/// recorder's memory grows with the run by about 2 kB per chunk at N = 20 (69 channels):
/// with 1 MiB chunks that was one chunk per 1.2 s and, measured, 3.8 kB/s of plant_sim's
/// resident memory in a real-time N = 20 run; 4 MiB chunks cut it to 1.2 kB/s for 4 MB more
/// of buffer, and the file is 2-4 % smaller (README, "Soak").
pub const CHUNK_SIZE: u64 = 4 << 20;

/// The MCAP writer of a new file at `path` (header written, profile `ros2`).
fn open_writer(path: &Path) -> Result<mcap::Writer<BufWriter<File>>> {
    let file = File::create(path)
        .map_err(|e| Error::config(format!("{}: cannot create: {e}", path.display())))?;
    mcap::WriteOptions::new()
        .profile("ros2")
        .library(concat!(
            "formation_ros ",
            env!("CARGO_PKG_VERSION"),
            " (mcap-rs)"
        ))
        .compression(Some(mcap::Compression::Zstd))
        // zstd on the writer thread itself: the mcap crate's default is zstd's multithreaded
        // mode with a worker per physical CPU, which took 50 MB of heap (42 MB of it at each
        // file's first chunk), added threads beside the step loop and DDS, and let the
        // resident memory creep up as its job buffers were reallocated (README, "Soak")
        .compression_threads(0)
        .chunk_size(Some(CHUNK_SIZE))
        .create(BufWriter::with_capacity(1 << 16, file))
        .map_err(|e| Error::runtime(format!("{}: cannot write: {e}", path.display())))
}

/// Writes the summary section and the footer of `w`, flushes and syncs its file; its size.
fn finish_writer(path: &Path, mut w: mcap::Writer<BufWriter<File>>) -> Result<u64> {
    let err = |what: &str, e: &dyn std::fmt::Display| {
        Error::runtime(format!("{}: {what}: {e}", path.display()))
    };
    w.finish()
        .map_err(|e| err("cannot write the summary", &e))?;
    let mut file = w.into_inner();
    file.flush().map_err(|e| err("cannot write", &e))?;
    let file = file
        .into_inner()
        .map_err(|e| err("cannot write", e.error()))?;
    file.sync_all().map_err(|e| err("cannot sync", &e))?;
    let len = file.metadata().map_err(|e| err("cannot stat", &e))?.len();
    Ok(len)
}

/// The `k`-th file of a split recording named after `base`: `DIR/run.mcap` -> `DIR/run_K.mcap`
/// (rosbag2's names).
pub fn split_path(base: &Path, k: usize) -> PathBuf {
    let stem = base
        .file_stem()
        .map_or_else(|| "run".to_string(), |s| s.to_string_lossy().into_owned());
    let name = match base.extension() {
        Some(ext) => format!("{stem}_{k}.{}", ext.to_string_lossy()),
        None => format!("{stem}_{k}"),
    };
    base.with_file_name(name)
}

impl Recorder {
    /// Creates (truncates) `path` and writes the MCAP header (profile `ros2`): one file.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        Self::create_split(path, None)
    }

    /// As [`Recorder::create`]; with `split_ns`, a new file is begun whenever a message's log
    /// time enters the next slot of `split_ns` nanoseconds (slots counted from log time 0), the
    /// files named [`split_path`]`(path, 0, 1, ...)` (module documentation).
    pub fn create_split(
        path: impl AsRef<Path>,
        split_ns: Option<std::num::NonZeroU64>,
    ) -> Result<Self> {
        let base = path.as_ref().to_path_buf();
        let path = match split_ns {
            Some(_) => split_path(&base, 0),
            None => base.clone(),
        };
        let writer = open_writer(&path)?;
        Ok(Recorder {
            path,
            base,
            split: split_ns,
            slot: 0,
            finished: Vec::new(),
            defs: Vec::new(),
            writer: Some(writer),
            schemas: BTreeMap::new(),
            topics: BTreeMap::new(),
            sequence: 0,
            messages: 0,
            bytes: 0,
        })
    }

    /// The files finished so far with their sizes (all of them after [`Recorder::finish`]).
    pub fn files(&self) -> &[(PathBuf, u64)] {
        &self.finished
    }

    /// Finishes the file being written and begins the next one of a split recording with
    /// every schema and channel added so far, under the same ids.
    fn next_file(&mut self) -> Result<()> {
        let Some(w) = self.writer.take() else {
            return Err(self.io_error("next file", "the recording is already finished"));
        };
        let size = finish_writer(&self.path, w)?;
        self.finished.push((self.path.clone(), size));
        self.path = split_path(&self.base, self.finished.len());
        let mut w = open_writer(&self.path)?;
        for def in &self.defs {
            let (want, got) = match def {
                Def::Schema { id, name, data } => {
                    (*id, w.add_schema(name, "ros2msg", data.as_bytes()))
                }
                Def::Channel {
                    id,
                    schema,
                    topic,
                    metadata,
                } => (*id, w.add_channel(*schema, topic, "cdr", metadata)),
            };
            let got = got.map_err(|e| self.io_error("cannot write a schema or channel", e))?;
            if got != want {
                return Err(self.io_error(
                    "cannot repeat the channels",
                    format!("id {got} instead of {want}"),
                ));
            }
        }
        self.writer = Some(w);
        Ok(())
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Message bytes (CDR payloads) written so far.
    pub fn payload_bytes(&self) -> u64 {
        self.bytes
    }

    fn io_error(&self, what: &str, e: impl std::fmt::Display) -> Error {
        Error::runtime(format!("{}: {what}: {e}", self.path.display()))
    }

    fn writer(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>> {
        let path = self.path.display().to_string();
        self.writer
            .as_mut()
            .ok_or_else(|| Error::runtime(format!("{path}: the recording is already finished")))
    }

    /// Adds the channel of `topic` with messages of type `T` (the schema once per type), the
    /// writer's QoS in `offered_qos_profiles`. A topic can be added once.
    pub fn channel<T: RosMessage>(&mut self, topic: &str, qos: &QosProfile) -> Result<Channel<T>> {
        if let Some(other) = self.topics.get(topic) {
            return Err(Error::runtime(format!(
                "{}: topic {topic} is already recorded (as {other})",
                self.path.display()
            )));
        }
        let schema = match self.schemas.get(T::TYPE_NAME) {
            Some(&id) => id,
            None => {
                let r =
                    self.writer()?
                        .add_schema(T::TYPE_NAME, "ros2msg", T::DEFINITION.as_bytes());
                let id = r.map_err(|e| self.io_error("cannot write a schema", e))?;
                self.schemas.insert(T::TYPE_NAME, id);
                self.defs.push(Def::Schema {
                    id,
                    name: T::TYPE_NAME,
                    data: T::DEFINITION,
                });
                id
            }
        };
        let mut metadata = BTreeMap::new();
        metadata.insert("offered_qos_profiles".to_string(), offered_qos_yaml(qos));
        let r = self.writer()?.add_channel(schema, topic, "cdr", &metadata);
        let id = r.map_err(|e| self.io_error("cannot write a channel", e))?;
        self.topics.insert(topic.to_string(), T::TYPE_NAME);
        self.defs.push(Def::Channel {
            id,
            schema,
            topic: topic.to_string(),
            metadata,
        });
        Ok(Channel {
            id,
            topic: topic.to_string(),
            _type: PhantomData,
        })
    }

    /// Writes already serialized bytes (from [`cdr_bytes`]) on `channel`.
    pub fn write_bytes<T>(
        &mut self,
        channel: &Channel<T>,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: &[u8],
    ) -> Result<()> {
        self.write_raw(
            channel.id,
            &channel.topic,
            log_time_ns,
            publish_time_ns,
            data,
        )
    }

    /// One message on the channel `id` (of `topic`, for errors).
    fn write_raw(
        &mut self,
        id: u16,
        topic: &str,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: &[u8],
    ) -> Result<()> {
        if let Some(every) = self.split {
            let slot = log_time_ns / every.get();
            if slot > self.slot && self.writer.is_some() {
                self.next_file()?;
                self.slot = slot;
            }
        }
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        let r = self.writer()?.write_to_known_channel(&header, data);
        r.map_err(|e| self.io_error(&format!("cannot write a {topic} message"), e))?;
        self.sequence = self.sequence.wrapping_add(1);
        self.messages += 1;
        self.bytes += data.len() as u64;
        Ok(())
    }

    /// Serializes `msg` as a publisher would and writes it on `channel`.
    pub fn write<T: RosMessage>(
        &mut self,
        channel: &Channel<T>,
        log_time_ns: u64,
        publish_time_ns: u64,
        msg: &T,
    ) -> Result<()> {
        let data = cdr_bytes(msg).map_err(|e| self.io_error(channel.topic(), e))?;
        self.write_bytes(channel, log_time_ns, publish_time_ns, &data)
    }

    /// Writes the summary section and the footer, flushes and syncs the file being written.
    /// Returns the size in bytes of the recording (every file of a split one, [`Recorder::files`]).
    pub fn finish(&mut self) -> Result<u64> {
        let Some(w) = self.writer.take() else {
            return Err(self.io_error("finish", "the recording is already finished"));
        };
        let size = finish_writer(&self.path, w)?;
        self.finished.push((self.path.clone(), size));
        Ok(self.finished.iter().map(|(_, b)| b).sum())
    }
}

/// Bytes of queued messages at which [`RecorderThread`] hands its batch to the writer thread.
const BATCH_BYTES: usize = 64 << 10;

/// One message of a [`Batch`].
struct Item {
    channel: u16,
    topic: std::sync::Arc<str>,
    log_time_ns: u64,
    publish_time_ns: u64,
    len: usize,
}

/// Messages for the writer thread, queued together, their bytes back to back in `data`. The
/// writer thread hands each batch back emptied and the caller fills it again: in a long run no
/// memory passes from one thread to the other and none is allocated once the batches in
/// circulation suffice. (Queueing each message in its own allocation, freed by the writer
/// thread, let a real-time N = 20 plant_sim's resident memory creep up by about 2 kB/s with
/// its live heap flat: README, "Soak".)
#[derive(Default)]
struct Batch {
    items: Vec<Item>,
    data: Vec<u8>,
}

/// A [`Recorder`] writing on its own thread (module documentation): [`RecorderThread::write`]
/// serializes on the caller's thread and queues, in batches of [`BATCH_BYTES`]; the thread
/// compresses and writes; the first write error stops the thread and is returned by a later
/// write (the one that hands over the next batch) and by [`RecorderThread::finish`].
pub struct RecorderThread {
    path: PathBuf,
    tx: Option<std::sync::mpsc::Sender<Batch>>,
    /// Batches the writer thread has emptied.
    spare: std::sync::mpsc::Receiver<Batch>,
    batch: Batch,
    handle: Option<std::thread::JoinHandle<(Recorder, Result<()>)>>,
    topics: BTreeMap<u16, std::sync::Arc<str>>,
    messages: u64,
    bytes: u64,
    files: Vec<(PathBuf, u64)>,
}

impl std::fmt::Debug for RecorderThread {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecorderThread")
            .field("path", &self.path)
            .field("messages", &self.messages)
            .finish_non_exhaustive()
    }
}

impl Recorder {
    /// Moves the recorder onto its own thread, once every channel is added (channels are not
    /// added from the thread).
    pub fn spawn(self) -> Result<RecorderThread> {
        let path = self.path.clone();
        let (tx, rx) = std::sync::mpsc::channel::<Batch>();
        let (back, spare) = std::sync::mpsc::channel::<Batch>();
        let mut rec = self;
        let handle = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || {
                for mut b in rx {
                    let mut at = 0;
                    for it in &b.items {
                        let data = &b.data[at..at + it.len];
                        at += it.len;
                        let r = rec.write_raw(
                            it.channel,
                            &it.topic,
                            it.log_time_ns,
                            it.publish_time_ns,
                            data,
                        );
                        if let Err(e) = r {
                            return (rec, Err(e));
                        }
                    }
                    b.items.clear();
                    b.data.clear();
                    // the caller may be gone (finishing): the batch is then simply dropped
                    let _ = back.send(b);
                }
                (rec, Ok(()))
            })
            .map_err(|e| {
                Error::runtime(format!(
                    "{}: cannot start the writer thread: {e}",
                    path.display()
                ))
            })?;
        Ok(RecorderThread {
            path,
            tx: Some(tx),
            spare,
            batch: Batch::default(),
            handle: Some(handle),
            topics: BTreeMap::new(),
            messages: 0,
            bytes: 0,
            files: Vec::new(),
        })
    }
}

impl RecorderThread {
    /// The files written and their sizes, in order, once [`RecorderThread::finish`]ed (one,
    /// or those of a split recording).
    pub fn files(&self) -> &[(PathBuf, u64)] {
        &self.files
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Messages queued so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Message bytes (CDR payloads) queued so far.
    pub fn payload_bytes(&self) -> u64 {
        self.bytes
    }

    /// Serializes `msg` as a publisher would and queues it for `channel`.
    pub fn write<T: RosMessage>(
        &mut self,
        channel: &Channel<T>,
        log_time_ns: u64,
        publish_time_ns: u64,
        msg: &T,
    ) -> Result<()> {
        if self.tx.is_none() {
            return Err(self.stop_error());
        }
        // serialized straight into the batch
        let start = self.batch.data.len();
        cdr_append(msg, &mut self.batch.data).map_err(|e| {
            Error::runtime(format!("{}: {}: {e}", self.path.display(), channel.topic))
        })?;
        let len = self.batch.data.len() - start;
        let topic = self
            .topics
            .entry(channel.id)
            .or_insert_with(|| channel.topic.as_str().into())
            .clone();
        self.batch.items.push(Item {
            channel: channel.id,
            topic,
            log_time_ns,
            publish_time_ns,
            len,
        });
        self.messages += 1;
        self.bytes += len as u64;
        if self.batch.data.len() >= BATCH_BYTES && !self.hand_over() {
            // the thread stopped on an error: finish() returns it
            return Err(self.stop_error());
        }
        Ok(())
    }

    /// Hands the batch to the writer thread, taking an emptied one back when there is one.
    /// False when the thread has stopped.
    fn hand_over(&mut self) -> bool {
        if self.batch.items.is_empty() {
            return true;
        }
        let next = self.spare.try_recv().unwrap_or_else(|_| Batch {
            items: Vec::with_capacity(self.batch.items.capacity()),
            data: Vec::with_capacity(BATCH_BYTES + (BATCH_BYTES >> 2)),
        });
        let full = std::mem::replace(&mut self.batch, next);
        self.tx.as_ref().is_some_and(|tx| tx.send(full).is_ok())
    }

    fn stop_error(&mut self) -> Error {
        match self.finish() {
            Err(e) => e,
            Ok(_) => Error::runtime(format!(
                "{}: the writer thread stopped",
                self.path.display()
            )),
        }
    }

    /// Waits until every queued message is written, then writes the summary section and the
    /// footer, flushes and syncs the file ([`Recorder::finish`]). Returns the file size.
    pub fn finish(&mut self) -> Result<u64> {
        // a stopped thread's error is returned below
        let _ = self.hand_over();
        self.tx = None;
        match self.handle.take().map(|h| h.join()) {
            Some(Ok((mut rec, Ok(())))) => {
                let r = rec.finish();
                self.files = rec.files().to_vec();
                r
            }
            Some(Ok((mut rec, Err(e)))) => {
                let _ = rec.finish();
                self.files = rec.files().to_vec();
                Err(e)
            }
            Some(Err(_)) => Err(Error::runtime(format!(
                "{}: the writer thread panicked",
                self.path.display()
            ))),
            None => Err(Error::runtime(format!(
                "{}: the recording is already finished",
                self.path.display()
            ))),
        }
    }
}

impl Drop for RecorderThread {
    fn drop(&mut self) {
        // a recording dropped without finish() still gets its summary written
        if self.handle.is_some() {
            let _ = self.finish();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_msgs::{Time, Vector3, Vector3Stamped};

    #[test]
    fn cdr_bytes_have_the_encapsulation_header() {
        let m = Vector3Stamped {
            header: formation_msgs::Header::world(Time::new(1, 2)),
            vector: Vector3::new(1.0, 2.0, 3.0),
        };
        let b = cdr_bytes(&m).unwrap();
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        // header: stamp 8, frame_id "world" = 4 + 6, pad to 8 -> 24, then 3 doubles
        assert_eq!(b.len(), 4 + 24 + 24);
        assert_eq!(f64::from_le_bytes(b[28..36].try_into().unwrap()), 1.0);
    }

    #[test]
    fn cdr_append_lays_out_the_payload_as_rustdds_puts_it_on_the_wire() {
        let m = Vector3Stamped {
            header: formation_msgs::Header::new(Time::new(3, 999_999_999), "agent_1"),
            vector: Vector3::new(-1.5, 0.0, 1e300),
        };
        let body =
            <CDRSerializerAdapter<Vector3Stamped> as SerializerAdapter<_>>::to_bytes(&m).unwrap();
        let encoding =
            <CDRSerializerAdapter<Vector3Stamped> as SerializerAdapter<_>>::output_encoding();
        let wire = rustdds::bytes::Bytes::from(SerializedPayload::new_from_bytes(encoding, body));
        let mut out = vec![7u8, 7];
        cdr_append(&m, &mut out).unwrap();
        assert_eq!(&out[..2], &[7, 7]);
        assert_eq!(&out[2..], &wire[..]);
        assert_eq!(cdr_bytes(&m).unwrap(), &wire[..]);
    }

    #[test]
    fn qos_yaml_follows_the_profile() {
        let y = offered_qos_yaml(&crate::qos::LOCKSTEP);
        assert!(y.contains("history: 1\n  depth: 16\n  reliability: 1\n  durability: 1\n"));
        let y = offered_qos_yaml(&crate::qos::CLOCK);
        assert!(y.contains("depth: 1\n  reliability: 2\n  durability: 2\n"));
    }

    #[test]
    fn the_writer_thread_writes_every_queued_message_in_order() {
        let dir = std::env::temp_dir().join(format!("bag-thread-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.mcap");
        let mut rec = Recorder::create(&path).unwrap();
        let ch = rec
            .channel::<Vector3Stamped>("/v", &crate::qos::LOCKSTEP)
            .unwrap();
        let mut t = rec.spawn().unwrap();
        for k in 0..5000u64 {
            let m = Vector3Stamped {
                header: formation_msgs::Header::world(Time::new(0, k as u32)),
                vector: Vector3::new(k as f64, 0.0, 0.0),
            };
            t.write(&ch, k, k, &m).unwrap();
        }
        assert_eq!(t.messages(), 5000);
        let size = t.finish().unwrap();
        let data = std::fs::read(&path).unwrap();
        assert_eq!(size, data.len() as u64);
        let summary = mcap::Summary::read(&data).unwrap().expect("a summary");
        assert_eq!(summary.stats.unwrap().message_count, 5000);
        assert!(summary
            .chunk_indexes
            .iter()
            .all(|c| c.compression == "zstd"));
        let xs: Vec<f64> = mcap::MessageStream::new(&data)
            .unwrap()
            .map(|m| {
                decode_cdr::<Vector3Stamped>(&m.unwrap().data)
                    .unwrap()
                    .vector
                    .x
            })
            .collect();
        assert_eq!(xs, (0..5000).map(|k| k as f64).collect::<Vec<_>>());
        assert!(t.finish().is_err(), "finished once");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_split_recording_is_complete_files_by_log_time_slot() {
        let dir = std::env::temp_dir().join(format!("bag-split-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let base = dir.join("run.mcap");
        let split = std::num::NonZeroU64::new(1_000_000_000);
        let mut rec = Recorder::create_split(&base, split).unwrap();
        let a = rec
            .channel::<Vector3Stamped>("/a", &crate::qos::LOCKSTEP)
            .unwrap();
        let b = rec
            .channel::<formation_msgs::Clock>("/clock", &crate::qos::CLOCK)
            .unwrap();
        let mut t = rec.spawn().unwrap();
        // 0.01 s steps over 3.5 s: slots 0, 1, 2, 3
        for k in 0..350u64 {
            let ns = k * 10_000_000;
            let m = Vector3Stamped {
                header: formation_msgs::Header::world(Time::new(0, 0)),
                vector: Vector3::new(k as f64, 0.0, 0.0),
            };
            t.write(&a, ns, ns, &m).unwrap();
            t.write(&b, ns, ns, &formation_msgs::Clock::default())
                .unwrap();
        }
        let total = t.finish().unwrap();
        let files = t.files().to_vec();
        let names: Vec<String> = files
            .iter()
            .map(|(p, _)| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            ["run_0.mcap", "run_1.mcap", "run_2.mcap", "run_3.mcap"]
        );
        assert!(!base.exists(), "no unsplit file");
        assert_eq!(total, files.iter().map(|(_, b)| b).sum::<u64>());
        let mut xs = Vec::new();
        for (i, (path, size)) in files.iter().enumerate() {
            let data = std::fs::read(path).unwrap();
            assert_eq!(*size, data.len() as u64);
            let summary = mcap::Summary::read(&data).unwrap().expect("a summary");
            let stats = summary.stats.unwrap();
            let want = if i == 3 { 50 } else { 100 };
            assert_eq!(stats.message_count, 2 * want, "{}", path.display());
            assert_eq!(stats.message_start_time, i as u64 * 1_000_000_000);
            let mut topics: Vec<(u16, &str)> = summary
                .channels
                .values()
                .map(|c| (c.id, c.topic.as_str()))
                .collect();
            topics.sort();
            assert_eq!(
                topics,
                [(a.id, "/a"), (b.id, "/clock")],
                "every channel in every file"
            );
            for m in mcap::MessageStream::new(&data).unwrap() {
                let m = m.unwrap();
                if m.channel.topic == "/a" {
                    xs.push(decode_cdr::<Vector3Stamped>(&m.data).unwrap().vector.x);
                }
            }
        }
        assert_eq!(xs, (0..350).map(|k| k as f64).collect::<Vec<_>>());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn split_files_are_named_as_rosbag2_names_them() {
        assert_eq!(
            split_path(Path::new("/o/run.mcap"), 3),
            PathBuf::from("/o/run_3.mcap")
        );
        assert_eq!(split_path(Path::new("bag"), 0), PathBuf::from("bag_0"));
    }

    #[test]
    fn unwritable_path_is_named() {
        let e = Recorder::create("/nonexistent-dir/run.mcap").unwrap_err();
        assert!(e.to_string().contains("/nonexistent-dir/run.mcap"), "{e}");
    }
}
