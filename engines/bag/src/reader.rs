//! Reading a rosbag2 recording with MCAP storage: its topics from the MCAP summary, and its
//! messages streamed in log-time order, chunk by chunk.
//!
//! The reading is the `mcap` crate's sans-io indexed reader: the summary (channels, schemas,
//! chunk indexes, statistics) is read from the end of the file, then every chunk is read
//! when the log-time order reaches it and dropped once its messages are out, so memory holds
//! one chunk (or the few that overlap in time) whatever the bag's size. A compressed chunk
//! (`zstd`, `lz4`) is decompressed here, by the `zstd` and `lz4` crates the `mcap` crate
//! itself uses, and handed to the reader as if it were stored uncompressed (its index
//! rewritten so), because the reader does not give out the data it decompresses: that way
//! the CRC-32 of the uncompressed records that the chunk record carries is checked on every
//! chunk, compressed or not, when the writer computed one (rosbags writes 0: not computed).
use crate::BagError;
use crate::error::seconds;
use mcap::sans_io::{
    IndexedReadEvent, IndexedReader, IndexedReaderOptions, SummaryReadEvent, SummaryReader,
};
use saphyr::{LoadableYamlNode, Yaml};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// The largest `metadata.yaml` read, bytes.
const MAX_METADATA_BYTES: u64 = 16 << 20;

/// The largest chunk read, bytes (a chunk holds at least one message; a 4K RGB image is
/// 25 MB).
pub(crate) const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// One topic of a bag, over all its files.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    /// The topic's name (`/camera/rgb/image_raw`).
    pub name: String,
    /// The message type (`sensor_msgs/msg/Image`).
    pub type_name: String,
    /// The message encoding (`cdr`).
    pub encoding: String,
    /// Messages, from the MCAP statistics.
    pub count: u64,
}

/// One MCAP file of a bag and its summary.
struct McapFile {
    path: PathBuf,
    summary: mcap::Summary,
}

/// A rosbag2 recording with MCAP storage: a directory with `metadata.yaml` and its `.mcap`
/// files (read in the order `metadata.yaml` lists them), or one `.mcap` file.
///
/// A clone is cheap (the summaries are shared): the message streams hold one, so that they
/// can outlive the borrow of the bag they were opened from.
#[derive(Clone)]
pub struct Bag {
    path: PathBuf,
    files: std::sync::Arc<[McapFile]>,
    topics: std::sync::Arc<[TopicInfo]>,
    /// The first and last log times over the bag, ns (from the statistics).
    span: Option<(u64, u64)>,
}

impl std::fmt::Debug for Bag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bag")
            .field("path", &self.path)
            .field("topics", &self.topics)
            .finish()
    }
}

/// A message as read: its topic, log time and CDR bytes.
#[derive(Debug, Clone, Copy)]
pub struct RawMessage<'a> {
    /// The topic.
    pub topic: &'a str,
    /// The message type.
    pub type_name: &'a str,
    /// When it was recorded, ns since the epoch.
    pub log_time: u64,
    /// Its serialized bytes (CDR with its encapsulation header).
    pub data: &'a [u8],
}

impl Bag {
    /// Opens the bag at `path` (a rosbag2 directory or an `.mcap` file) and reads its
    /// summary.
    ///
    /// # Errors
    /// A path that is neither; a `metadata.yaml` that is not YAML, names another storage than
    /// `mcap` or no file; an MCAP file without a summary (truncated, or written without one);
    /// a damaged summary.
    pub fn open(path: impl AsRef<Path>) -> Result<Bag, BagError> {
        let path = path.as_ref().to_path_buf();
        let paths = if path.is_dir() {
            files_of_directory(&path)?
        } else if path.is_file() {
            vec![path.clone()]
        } else {
            return Err(BagError::NotABag {
                path: path.display().to_string(),
                message: "no such file or directory".into(),
            });
        };
        let mut files = Vec::with_capacity(paths.len());
        for p in paths {
            let summary = read_summary(&p)?;
            files.push(McapFile { path: p, summary });
        }
        let (topics, span) = topics_of(&files);
        Ok(Bag {
            path,
            files: files.into(),
            topics: topics.into(),
            span,
        })
    }

    /// The path given to [`Bag::open`].
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The topics, sorted by name.
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// The first and last log times, ns; `None` for a bag without messages.
    pub fn span(&self) -> Option<(u64, u64)> {
        self.span
    }

    /// The topic `name`, of one of the types `types` (empty: any).
    ///
    /// # Errors
    /// [`BagError::Topic`] if the bag has no such topic (the message lists those it has), or
    /// the topic's type is not one of `types`.
    pub fn topic(&self, name: &str, types: &[&str]) -> Result<&TopicInfo, BagError> {
        let Some(t) = self.topics.iter().find(|t| t.name == name) else {
            let have: Vec<&str> = self.topics.iter().map(|t| t.name.as_str()).collect();
            return Err(BagError::Topic {
                path: self.path.display().to_string(),
                message: format!(
                    "topic {name} is not in the bag (its topics: {})",
                    have.join(", ")
                ),
            });
        };
        if !types.is_empty() && !types.contains(&t.type_name.as_str()) {
            return Err(BagError::Topic {
                path: self.path.display().to_string(),
                message: format!(
                    "topic {name} has type {}, which vislink does not read there (it reads {})",
                    t.type_name,
                    types.join(", ")
                ),
            });
        }
        if t.encoding != "cdr" {
            return Err(BagError::Topic {
                path: self.path.display().to_string(),
                message: format!(
                    "topic {name} has message encoding `{}`: only `cdr` is read",
                    t.encoding
                ),
            });
        }
        Ok(t)
    }

    /// The messages of `topics` (all topics if empty), in log-time order over the bag.
    ///
    /// # Errors
    /// Those of opening the first file.
    pub fn messages(&self, topics: &[&str]) -> Result<Messages, BagError> {
        let wanted: BTreeSet<String> = topics.iter().map(|t| t.to_string()).collect();
        let mut m = Messages {
            bag: self.clone(),
            wanted,
            file_index: 0,
            current: None,
            chunk: Vec::new(),
            plain: Vec::new(),
            data: Vec::new(),
            last: None,
            channel: 0,
            log_time: 0,
        };
        m.open_file(0)?;
        Ok(m)
    }

    /// The schema text (the `ros2msg` definition) of `topic`'s type, as the bag stores it.
    pub fn schema(&self, topic: &str) -> Option<(String, String, Vec<u8>)> {
        self.files.iter().find_map(|f| {
            f.summary.channels.values().find_map(|c| {
                let s = c.schema.as_ref()?;
                (c.topic == topic).then(|| (s.name.clone(), s.encoding.clone(), s.data.to_vec()))
            })
        })
    }
}

/// The `.mcap` files of a rosbag2 directory, from its `metadata.yaml`.
fn files_of_directory(dir: &Path) -> Result<Vec<PathBuf>, BagError> {
    let meta = dir.join("metadata.yaml");
    let bad = |message: String| BagError::NotABag {
        path: meta.display().to_string(),
        message,
    };
    let file = File::open(&meta).map_err(|source| BagError::Io {
        path: meta.display().to_string(),
        action: "open the bag's metadata",
        source,
    })?;
    let mut text = String::new();
    file.take(MAX_METADATA_BYTES)
        .read_to_string(&mut text)
        .map_err(|source| BagError::Io {
            path: meta.display().to_string(),
            action: "read",
            source,
        })?;
    let docs = Yaml::load_from_str(&text).map_err(|e| {
        bad(format!(
            "line {}, column {}: not YAML: {}",
            e.marker().line(),
            e.marker().col() + 1,
            e.info()
        ))
    })?;
    let info = docs
        .first()
        .and_then(|d| d.as_mapping_get("rosbag2_bagfile_information"))
        .ok_or_else(|| bad("no `rosbag2_bagfile_information` mapping".into()))?;
    let storage = info
        .as_mapping_get("storage_identifier")
        .and_then(|s| s.as_str())
        .unwrap_or("");
    if storage != "mcap" {
        return Err(bad(format!(
            "storage_identifier is `{storage}`: vislink reads rosbag2's MCAP storage (convert a \
             SQLite3 bag with `ros2 bag convert` or `rosbags-convert`)"
        )));
    }
    let list = info
        .as_mapping_get("relative_file_paths")
        .and_then(|s| s.as_vec())
        .ok_or_else(|| bad("no `relative_file_paths` list".into()))?;
    let mut out = Vec::with_capacity(list.len());
    for item in list {
        let name = item
            .as_str()
            .ok_or_else(|| bad("relative_file_paths: an entry is not a string".into()))?;
        let p = Path::new(name);
        if p.is_absolute() || p.components().any(|c| c == std::path::Component::ParentDir) {
            return Err(bad(format!(
                "relative_file_paths: `{name}` leaves the bag's directory"
            )));
        }
        out.push(dir.join(p));
    }
    if out.is_empty() {
        return Err(bad("relative_file_paths is empty".into()));
    }
    Ok(out)
}

/// The summary of the MCAP file at `path`.
fn read_summary(path: &Path) -> Result<mcap::Summary, BagError> {
    let name = path.display().to_string();
    let io = |action, source| BagError::Io {
        path: name.clone(),
        action,
        source,
    };
    let damaged = |message: String| BagError::Mcap {
        path: name.clone(),
        topic: None,
        log_time: None,
        message,
    };
    let mut file = File::open(path).map_err(|e| io("open", e))?;
    let size = file.metadata().map_err(|e| io("read", e))?.len();
    let mut reader = SummaryReader::new_with_options(
        mcap::sans_io::SummaryReaderOptions::default().with_file_size(size),
    );
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| damaged(summary_problem(&e)))? {
            SummaryReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).map_err(|e| io("read", e))?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let at = file.seek(to).map_err(|e| io("seek in", e))?;
                reader.notify_seeked(at);
            }
        }
    }
    reader.finish().ok_or_else(|| {
        damaged(
            "it has no summary section (the recording was cut before it was closed, or \
             written without an index): reindex it with `ros2 bag reindex` or `mcap recover`"
                .into(),
        )
    })
}

/// A summary reader's error in words.
fn summary_problem(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::BadMagic | mcap::McapError::BadFooter => format!(
            "{e}: the file is truncated (its footer is missing) or is not MCAP; reindex a cut \
             recording with `ros2 bag reindex` or `mcap recover`"
        ),
        other => other.to_string(),
    }
}

/// The topics of all files (sorted by name, counts added up) and the log-time span.
fn topics_of(files: &[McapFile]) -> (Vec<TopicInfo>, Option<(u64, u64)>) {
    let mut topics: BTreeMap<String, TopicInfo> = BTreeMap::new();
    let mut span: Option<(u64, u64)> = None;
    for f in files {
        let counts = f.summary.stats.as_ref().map(|s| &s.channel_message_counts);
        for (id, c) in &f.summary.channels {
            let count = counts.and_then(|m| m.get(id)).copied().unwrap_or(0);
            let entry = topics.entry(c.topic.clone()).or_insert_with(|| TopicInfo {
                name: c.topic.clone(),
                type_name: c
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                encoding: c.message_encoding.clone(),
                count: 0,
            });
            entry.count += count;
        }
        if let Some(s) = &f.summary.stats
            && s.message_count > 0
        {
            span = Some(match span {
                None => (s.message_start_time, s.message_end_time),
                Some((a, b)) => (a.min(s.message_start_time), b.max(s.message_end_time)),
            });
        }
    }
    (topics.into_values().collect(), span)
}

/// Where a chunk is in its file and what it holds, from its chunk index.
#[derive(Debug, Clone)]
struct ChunkAt {
    /// The chunk record's offset.
    start: u64,
    /// The offset of its (compressed) data.
    data_at: u64,
    /// Its compression (empty: none).
    compression: String,
    /// Its data's size in the file.
    compressed_size: u64,
    /// Its records' size once decompressed.
    uncompressed_size: u64,
    /// The first and last log times of its messages, ns.
    log_times: (u64, u64),
    /// Its channels (from the message index offsets).
    channels: Vec<u16>,
}

/// The open MCAP file of a [`Messages`] stream.
struct Current {
    file: File,
    reader: IndexedReader,
    /// The file's channels: topic and type by channel id, only the wanted ones.
    channels: HashMap<u16, (String, String)>,
    /// The chunks by the offset the reader asks for (that of their data as if stored
    /// uncompressed).
    chunks: HashMap<u64, ChunkAt>,
    /// The zstd decompression context, kept from chunk to chunk.
    zstd: Option<zstd::bulk::Decompressor<'static>>,
}

/// The messages of a bag in log-time order ([`Bag::messages`]); a lending stream: each
/// message borrows the stream until the next call.
pub struct Messages {
    bag: Bag,
    wanted: BTreeSet<String>,
    file_index: usize,
    current: Option<Current>,
    /// The chunk record as read from the file.
    chunk: Vec<u8>,
    /// A compressed chunk's records, decompressed.
    plain: Vec<u8>,
    data: Vec<u8>,
    /// The topic and log time of the last message, for messages about damage.
    last: Option<(String, u64)>,
    channel: u16,
    log_time: u64,
}

impl Messages {
    /// Opens the `index`-th file of the bag (nothing past the last).
    fn open_file(&mut self, index: usize) -> Result<(), BagError> {
        self.file_index = index;
        self.current = None;
        let Some(f) = self.bag.files.get(index) else {
            return Ok(());
        };
        let name = f.path.display().to_string();
        let file = File::open(&f.path).map_err(|source| BagError::Io {
            path: name.clone(),
            action: "open",
            source,
        })?;
        let channels: HashMap<u16, (String, String)> = f
            .summary
            .channels
            .iter()
            .filter(|(_, c)| self.wanted.is_empty() || self.wanted.contains(&c.topic))
            .map(|(id, c)| {
                let ty = c
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default();
                (*id, (c.topic.clone(), ty))
            })
            .collect();
        let mut options = IndexedReaderOptions::new()
            .with_order(mcap::sans_io::indexed_reader::ReadOrder::LogTime);
        if !self.wanted.is_empty() {
            options = options.include_topics(self.wanted.iter().cloned());
        }
        let (summary, chunks) = as_uncompressed(&f.summary);
        let reader = IndexedReader::new_with_options(&summary, options)
            .map_err(|e| self.damaged(&f.path, e.to_string()))?;
        self.current = Some(Current {
            file,
            reader,
            channels,
            chunks,
            zstd: None,
        });
        Ok(())
    }

    /// A [`BagError::Mcap`] for the file at `path`, after the last message read.
    fn damaged(&self, path: &Path, message: String) -> BagError {
        BagError::Mcap {
            path: path.display().to_string(),
            topic: self.last.as_ref().map(|l| l.0.clone()),
            log_time: self.last.as_ref().map(|l| l.1),
            message,
        }
    }

    /// The next message, or `None` after the last.
    ///
    /// # Errors
    /// [`BagError::Mcap`] for a chunk that is cut short, fails its CRC or does not
    /// decompress, naming the topic and log time of the last message read before it;
    /// [`BagError::Io`] for a read that fails.
    pub fn next_message(&mut self) -> Result<Option<RawMessage<'_>>, BagError> {
        loop {
            let Some(cur) = self.current.as_mut() else {
                return Ok(None);
            };
            let request = match cur.reader.next_event() {
                None => None,
                Some(Err(e)) => {
                    let path = self.bag.files[self.file_index].path.clone();
                    return Err(self.damaged(&path, e.to_string()));
                }
                Some(Ok(IndexedReadEvent::ReadChunkRequest { offset, .. })) => Some(offset),
                Some(Ok(IndexedReadEvent::Message { header, data })) => {
                    if !cur.channels.contains_key(&header.channel_id) {
                        continue;
                    }
                    self.data.clear();
                    self.data.extend_from_slice(data);
                    self.channel = header.channel_id;
                    self.log_time = header.log_time;
                    break;
                }
            };
            match request {
                None => self.open_file(self.file_index + 1)?,
                Some(offset) => self.load_chunk(offset)?,
            }
        }
        let cur = self
            .current
            .as_ref()
            .expect("a message came from the open file");
        let (topic, type_name) = &cur.channels[&self.channel];
        match &mut self.last {
            Some((t, l)) if t == topic => *l = self.log_time,
            last => *last = Some((topic.clone(), self.log_time)),
        }
        Ok(Some(RawMessage {
            topic,
            type_name,
            log_time: self.log_time,
            data: &self.data,
        }))
    }

    /// Reads the chunk the reader asks for at `offset` (its data's offset as if stored
    /// uncompressed), decompresses it, checks its CRC, and gives it to the reader.
    fn load_chunk(&mut self, offset: u64) -> Result<(), BagError> {
        let path = self.bag.files[self.file_index].path.clone();
        let cur = self.current.as_mut().expect("open");
        let Some(at) = cur.chunks.get(&offset).cloned() else {
            return Err(self.damaged(&path, format!("no chunk index at offset {offset}")));
        };
        let head = at.data_at - at.start;
        let total = head + at.compressed_size;
        let largest = total.max(at.uncompressed_size);
        if largest > MAX_CHUNK_BYTES {
            return Err(self.damaged(
                &path,
                format!("a chunk of {largest} bytes is larger than the {MAX_CHUNK_BYTES} read"),
            ));
        }
        self.chunk.resize(total as usize, 0);
        let read = cur
            .file
            .seek(SeekFrom::Start(at.start))
            .and_then(|_| cur.file.read_exact(&mut self.chunk));
        if let Err(e) = read {
            let message = if e.kind() == std::io::ErrorKind::UnexpectedEof {
                format!(
                    "the chunk at offset {} is cut short: the file is truncated",
                    at.start
                )
            } else {
                format!("cannot read the chunk at offset {}: {e}", at.start)
            };
            return Err(self.damaged(&path, message));
        }
        let last = self.last.as_ref().map(|l| l.1);
        let stored = &self.chunk[head as usize..];
        let data = if at.compression.is_empty() {
            stored
        } else {
            let done = decompress(&mut cur.zstd, &at, stored, &mut self.plain);
            if let Err(message) = done {
                return Err(chunk_error(&path, cur, &at, last, message));
            }
            &self.plain[..]
        };
        // The chunk record: opcode, length (8), start and end times (8 + 8), uncompressed
        // size (8), then the CRC-32 of the uncompressed records (0: not computed).
        let crc = u32::from_le_bytes(self.chunk[33..37].try_into().expect("4 bytes"));
        if crc != 0 {
            let computed = crc32fast::hash(data);
            if computed != crc {
                let message = format!(
                    "CRC mismatch: the record says {crc:08X}, its {} gives {computed:08X}",
                    if at.compression.is_empty() {
                        "data".to_string()
                    } else {
                        format!("decompressed {} data", at.compression)
                    }
                );
                return Err(chunk_error(&path, cur, &at, last, message));
            }
        }
        let result = cur.reader.insert_chunk_record_data(offset, data);
        result.map_err(|e| self.damaged(&path, e.to_string()))
    }
}

/// A copy of `summary` whose chunks are all indexed as stored uncompressed (the reader is
/// given them decompressed), and where each chunk really is, by the offset the reader will
/// ask for.
fn as_uncompressed(summary: &mcap::Summary) -> (mcap::Summary, HashMap<u64, ChunkAt>) {
    let mut out = summary.clone();
    let mut chunks = HashMap::with_capacity(out.chunk_indexes.len());
    for c in &mut out.chunk_indexes {
        let Ok(data_at) = c.compressed_data_offset() else {
            continue;
        };
        let at = ChunkAt {
            start: c.chunk_start_offset,
            data_at,
            compression: std::mem::take(&mut c.compression),
            compressed_size: c.compressed_size,
            uncompressed_size: c.uncompressed_size,
            log_times: (c.message_start_time, c.message_end_time),
            channels: c.message_index_offsets.keys().copied().collect(),
        };
        c.compressed_size = c.uncompressed_size;
        if let Ok(asked) = c.compressed_data_offset() {
            chunks.insert(asked, at);
        }
    }
    (out, chunks)
}

/// Decompresses the chunk `at`'s `stored` data into `out` (exactly its uncompressed size).
///
/// # Errors
/// An unknown compression, data that does not decompress or gives another size.
fn decompress(
    zstd: &mut Option<zstd::bulk::Decompressor<'static>>,
    at: &ChunkAt,
    stored: &[u8],
    out: &mut Vec<u8>,
) -> Result<(), String> {
    let size = at.uncompressed_size as usize;
    out.clear();
    let got = match at.compression.as_str() {
        "zstd" => {
            if zstd.is_none() {
                *zstd = Some(zstd::bulk::Decompressor::new().map_err(|e| e.to_string())?);
            }
            let d = zstd.as_mut().expect("just made");
            out.reserve(size);
            d.decompress_to_buffer(stored, out)
                .map_err(|e| format!("the zstd data does not decompress: {e}"))?
        }
        "lz4" => {
            out.resize(size, 0);
            let mut d = lz4::Decoder::new(stored).map_err(|e| e.to_string())?;
            d.read_exact(out)
                .map_err(|e| format!("the lz4 data does not decompress: {e}"))?;
            let mut rest = [0u8; 1];
            match d.read(&mut rest) {
                Ok(0) => size,
                Ok(_) => size + 1,
                Err(e) => return Err(format!("the lz4 data does not decompress: {e}")),
            }
        }
        other => return Err(format!("unknown chunk compression `{other}` (zstd, lz4)")),
    };
    if got != size {
        return Err(format!(
            "the {} data decompresses to {}{got} bytes, the index says {size}",
            at.compression,
            if got > size { "more than " } else { "" }
        ));
    }
    Ok(())
}

/// A damaged chunk's error: the file, the chunk's wanted topics, its offset and log times.
/// `last` is the log time of the last message read before it, if any.
fn chunk_error(
    path: &Path,
    cur: &Current,
    at: &ChunkAt,
    last: Option<u64>,
    message: String,
) -> BagError {
    BagError::Mcap {
        path: path.display().to_string(),
        topic: Some(chunk_topics(&cur.channels, &at.channels)),
        log_time: last,
        message: format!(
            "the {}chunk at offset {} (log times {} to {}): {message}",
            if at.compression.is_empty() {
                String::new()
            } else {
                format!("{} ", at.compression)
            },
            at.start,
            seconds(at.log_times.0),
            seconds(at.log_times.1)
        ),
    }
}

/// The wanted topics of a chunk (of the file if its index lists no channel), for a damaged
/// chunk's message.
fn chunk_topics(channels: &HashMap<u16, (String, String)>, ids: &[u16]) -> String {
    let names: BTreeSet<&str> = channels
        .iter()
        .filter(|(id, _)| ids.is_empty() || ids.contains(id))
        .map(|(_, (t, _))| t.as_str())
        .collect();
    names.into_iter().collect::<Vec<_>>().join(", ")
}

/// `ns` as seconds, for messages.
pub fn log_seconds(ns: u64) -> String {
    seconds(ns)
}
