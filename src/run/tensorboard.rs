//! TensorBoard event files, written by hand: TFRecord framing around `Event` protocol buffers.
//!
//! No maintained crate writes the format without protobuf 2.x (RUSTSEC-2024-0437), and the
//! part TensorBoard needs is small:
//! - a record is `length (u64 LE)`, `masked CRC-32C of length (u32 LE)`, `data`,
//!   `masked CRC-32C of data (u32 LE)`, where `masked(c) = ((c >> 15) | (c << 17)) + 0xa282ead8`;
//! - `Event { wall_time = 1 (double), step = 2 (int64), file_version = 3 (string),
//!   summary = 5 (Summary) }`, the first record holding `file_version = "brain.Event:2"`;
//! - `Summary { value = 1 (repeated Value) }`, `Value { tag = 1, simple_value = 2 (float),
//!   metadata = 9, tensor = 8 }`; text is a string tensor with the `text` plugin's metadata.
//!
//! [`EventWriter`] flushes after each iteration, so the file is valid up to the last whole
//! record after a kill; [`EventWriter::resume`] drops the records past a checkpoint, so a
//! resumed run never duplicates steps. [`read_events`] reads a file back and checks every CRC.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::TrainError;

/// The first part of an event file's name; TensorBoard looks for `tfevents` in names.
pub const EVENT_FILE_PREFIX: &str = "events.out.tfevents.";

/// The tag of the resolved config, a text summary at step 0.
pub const CONFIG_TAG: &str = "config";

/// TensorBoard tags of the `progress.csv` columns, grouped as CleanRL groups them. Every
/// numeric column is there but `env_steps`, which is the step of every event.
pub const TAGS: [(&str, &str); 23] = [
    ("iteration", "charts/iteration"),
    ("episodes", "charts/episodes"),
    ("episode_return", "charts/episodic_return"),
    ("episode_length", "charts/episodic_length"),
    ("eval_return", "charts/eval_return"),
    ("eval_length", "charts/eval_length"),
    ("policy_loss", "losses/policy_loss"),
    ("value_loss_before", "losses/value_loss_before"),
    ("value_loss_after", "losses/value_loss_after"),
    ("explained_variance", "losses/explained_variance"),
    ("entropy", "losses/entropy"),
    ("approx_kl", "losses/approx_kl"),
    ("clip_fraction", "losses/clipfrac"),
    ("ratio_max", "diagnostics/ratio_max"),
    ("ratio_min", "diagnostics/ratio_min"),
    ("policy_grad_norm", "diagnostics/policy_grad_norm"),
    ("value_grad_norm", "diagnostics/value_grad_norm"),
    ("value_error", "diagnostics/value_error"),
    ("steps_per_second", "perf/steps_per_second"),
    ("rollout_seconds", "perf/rollout_seconds"),
    ("update_seconds", "perf/update_seconds"),
    ("wall_seconds", "perf/wall_seconds"),
    ("resident_mb", "perf/resident_mb"),
];

/// The tag of a `progress.csv` column.
pub fn tag_of(column: &str) -> Option<&'static str> {
    TAGS.iter().find(|(c, _)| *c == column).map(|(_, t)| *t)
}

// ---- CRC-32C (Castagnoli), as TFRecord uses it: `crate::run::crc32c`.

pub use crate::run::crc32c::crc32c;

/// TFRecord's masked CRC.
pub(crate) fn masked_crc(bytes: &[u8]) -> u32 {
    let c = crc32c(bytes);
    c.rotate_right(15).wrapping_add(0xa282_ead8)
}

// ---- Protocol buffer encoding, the few wire types needed.

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn key(out: &mut Vec<u8>, field: u32, wire: u8) {
    varint(out, ((field as u64) << 3) | wire as u64);
}

fn bytes_field(out: &mut Vec<u8>, field: u32, bytes: &[u8]) {
    key(out, field, 2);
    varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

/// One `Summary.Value`: a scalar or a text.
enum Value<'a> {
    Scalar(&'a str, f32),
    Text(&'a str, &'a str),
}

fn encode_value(value: &Value<'_>) -> Vec<u8> {
    let mut v = Vec::new();
    match value {
        Value::Scalar(tag, x) => {
            bytes_field(&mut v, 1, tag.as_bytes());
            key(&mut v, 2, 5);
            v.extend_from_slice(&x.to_le_bytes());
        }
        Value::Text(tag, text) => {
            bytes_field(&mut v, 1, tag.as_bytes());
            // metadata = 9: SummaryMetadata { plugin_data = 1: PluginData { plugin_name = 1 } }
            let mut plugin = Vec::new();
            bytes_field(&mut plugin, 1, b"text");
            let mut metadata = Vec::new();
            bytes_field(&mut metadata, 1, &plugin);
            bytes_field(&mut v, 9, &metadata);
            // tensor = 8: TensorProto { dtype = 1: DT_STRING (7), tensor_shape = 2: scalar,
            // string_val = 8 }
            let mut tensor = Vec::new();
            key(&mut tensor, 1, 0);
            varint(&mut tensor, 7);
            bytes_field(&mut tensor, 2, &[]);
            bytes_field(&mut tensor, 8, text.as_bytes());
            bytes_field(&mut v, 8, &tensor);
        }
    }
    v
}

fn encode_event(
    wall_time: f64,
    step: i64,
    file_version: Option<&str>,
    values: &[Value<'_>],
) -> Vec<u8> {
    let mut e = Vec::new();
    key(&mut e, 1, 1);
    e.extend_from_slice(&wall_time.to_le_bytes());
    key(&mut e, 2, 0);
    varint(&mut e, step as u64);
    if let Some(v) = file_version {
        bytes_field(&mut e, 3, v.as_bytes());
    }
    if !values.is_empty() {
        let mut summary = Vec::new();
        for value in values {
            bytes_field(&mut summary, 1, &encode_value(value));
        }
        bytes_field(&mut e, 5, &summary);
    }
    e
}

fn frame(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc(data).to_le_bytes());
    out
}

fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

// ---- Reading back.

/// One event read back from a file.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// Seconds since the epoch.
    pub wall_time: f64,
    /// The step (env steps).
    pub step: i64,
    /// `file_version`, in the first event.
    pub file_version: Option<String>,
    /// Scalar values: `(tag, value)`.
    pub scalars: Vec<(String, f32)>,
    /// Text values: `(tag, text)`.
    pub texts: Vec<(String, String)>,
    /// The record's bytes, framing included.
    raw: Vec<u8>,
}

struct Reader<'a> {
    b: &'a [u8],
    i: usize,
}

impl<'a> Reader<'a> {
    fn varint(&mut self) -> Option<u64> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let byte = *self.b.get(self.i)?;
            self.i += 1;
            v |= ((byte & 0x7f) as u64) << shift;
            if byte < 0x80 {
                return Some(v);
            }
        }
        None
    }

    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let s = self.b.get(self.i..self.i.checked_add(n)?)?;
        self.i += n;
        Some(s)
    }

    /// The next `(field, wire type, payload)`; varints are returned as their 8 LE bytes.
    fn field(&mut self) -> Option<(u32, u8, Vec<u8>)> {
        let k = self.varint()?;
        let (field, wire) = ((k >> 3) as u32, (k & 7) as u8);
        let payload = match wire {
            0 => self.varint()?.to_le_bytes().to_vec(),
            1 => self.take(8)?.to_vec(),
            2 => {
                let n = self.varint()? as usize;
                self.take(n)?.to_vec()
            }
            5 => self.take(4)?.to_vec(),
            _ => return None,
        };
        Some((field, wire, payload))
    }

    fn fields(b: &'a [u8]) -> Option<Vec<(u32, u8, Vec<u8>)>> {
        let mut r = Reader { b, i: 0 };
        let mut out = Vec::new();
        while r.i < b.len() {
            out.push(r.field()?);
        }
        Some(out)
    }
}

fn decode_event(data: &[u8]) -> Option<Event> {
    let mut event = Event {
        wall_time: 0.0,
        step: 0,
        file_version: None,
        scalars: Vec::new(),
        texts: Vec::new(),
        raw: Vec::new(),
    };
    for (field, _, payload) in Reader::fields(data)? {
        match field {
            1 => event.wall_time = f64::from_le_bytes(payload.try_into().ok()?),
            2 => event.step = i64::from_le_bytes(payload.try_into().ok()?),
            3 => event.file_version = Some(String::from_utf8(payload).ok()?),
            5 => {
                for (f, _, value) in Reader::fields(&payload)? {
                    if f != 1 {
                        continue;
                    }
                    let (mut tag, mut scalar, mut text) = (String::new(), None, None);
                    for (g, _, p) in Reader::fields(&value)? {
                        match g {
                            1 => tag = String::from_utf8(p).ok()?,
                            2 => scalar = Some(f32::from_le_bytes(p.try_into().ok()?)),
                            8 => {
                                for (h, _, q) in Reader::fields(&p)? {
                                    if h == 8 {
                                        text = Some(String::from_utf8(q).ok()?);
                                    }
                                }
                            }
                            _ => {}
                        }
                    }
                    match (scalar, text) {
                        (Some(x), _) => event.scalars.push((tag, x)),
                        (None, Some(t)) => event.texts.push((tag, t)),
                        _ => {}
                    }
                }
            }
            _ => {}
        }
    }
    Some(event)
}

/// Reads the events of `path`, checking both CRCs of every record. A last record cut short
/// (a kill mid-write) ends the file; a CRC that does not match is an error.
pub fn read_events(path: &Path) -> Result<Vec<Event>, TrainError> {
    let (events, damage) = read_good_events(path)?;
    match damage {
        Some(damage) => Err(TrainError::corrupt(
            path,
            format!("{} is not a valid event file: {damage}", path.display()),
        )),
        None => Ok(events),
    }
}

/// The events of `path` up to its first damaged record (a CRC that does not match, an event
/// that does not decode), and what the damage is, if any. A last record cut short ends the
/// file without being damage.
fn read_good_events(path: &Path) -> Result<(Vec<Event>, Option<String>), TrainError> {
    let bytes = std::fs::read(path).map_err(|e| TrainError::io("read", &path, e))?;
    let mut events = Vec::new();
    let mut i = 0;
    let damage = |at: usize, what: &str| Some(format!("{what} at byte {at}"));
    while i < bytes.len() {
        let Some(head) = bytes.get(i..i + 12) else {
            break;
        };
        let (len, len_crc) = head.split_at(8);
        if masked_crc(len) != u32::from_le_bytes(len_crc.try_into().expect("4 bytes")) {
            return Ok((events, damage(i, "length CRC mismatch")));
        }
        let n = u64::from_le_bytes(len.try_into().expect("8 bytes")) as usize;
        let Some(data) = i.checked_add(12 + n).and_then(|end| bytes.get(i + 12..end)) else {
            break;
        };
        let Some(crc) = bytes.get(i + 12 + n..i + 16 + n) else {
            break;
        };
        if masked_crc(data) != u32::from_le_bytes(crc.try_into().expect("4 bytes")) {
            return Ok((events, damage(i, "data CRC mismatch")));
        }
        let Some(mut event) = decode_event(data) else {
            return Ok((events, damage(i, "undecodable event")));
        };
        event.raw = bytes[i..i + 16 + n].to_vec();
        events.push(event);
        i += 16 + n;
    }
    Ok((events, None))
}

/// The event file of a run folder, if it has one.
pub fn find_event_file(dir: &Path) -> Option<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with(EVENT_FILE_PREFIX))
        })
        .collect();
    files.sort();
    files.pop()
}

/// Appends events to a run folder's event file.
pub struct EventWriter {
    out: BufWriter<File>,
    path: PathBuf,
}

impl EventWriter {
    /// Creates a new event file in `dir`, with the file-version record and `config` as text.
    pub fn create(dir: &Path, config_toml: &str) -> Result<Self, TrainError> {
        let path = dir.join(format!("{EVENT_FILE_PREFIX}{}.critic", now() as u64));
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(|e| TrainError::io("create", &path, e))?;
        let mut w = Self {
            out: BufWriter::new(file),
            path,
        };
        w.record(&encode_event(now(), 0, Some("brain.Event:2"), &[]))?;
        w.write_config(config_toml)?;
        Ok(w)
    }

    /// Opens the event file of `dir` to continue a run from a checkpoint at `env_steps`: the
    /// records of later steps (and the old config text) are dropped, the current config is
    /// written again. Creates the file if there is none. A damaged record (garbage or zeros
    /// after a crash, a flipped byte) ends the file: it and the records after it are dropped,
    /// and the second value says so, for a warning.
    pub fn resume(
        dir: &Path,
        env_steps: u64,
        config_toml: &str,
    ) -> Result<(Self, Option<String>), TrainError> {
        let Some(path) = find_event_file(dir) else {
            return Ok((Self::create(dir, config_toml)?, None));
        };
        let (events, damage) = read_good_events(&path)?;
        let damage = damage.map(|d| {
            format!(
                "{} has a damaged record ({d}): it and the records after it were dropped, so \
                 TensorBoard shows no points after step {}",
                path.display(),
                events.last().map_or(0, |e| e.step)
            )
        });
        let kept: Vec<u8> = events
            .into_iter()
            .filter(|e| {
                e.texts.iter().all(|(t, _)| t != CONFIG_TAG)
                    && (e.file_version.is_some() || e.step as u64 <= env_steps)
            })
            .flat_map(|e| e.raw)
            .collect();
        crate::run::checkpoint::write_durably(&path, &kept)?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(|e| TrainError::io("open", &path, e))?;
        let mut w = Self {
            out: BufWriter::new(file),
            path,
        };
        w.write_config(config_toml)?;
        Ok((w, damage))
    }

    fn write_config(&mut self, config_toml: &str) -> Result<(), TrainError> {
        // TensorBoard's text plugin renders markdown: keep the TOML as a code block.
        let text = format!("```toml\n{config_toml}```");
        self.record(&encode_event(
            now(),
            0,
            None,
            &[Value::Text(CONFIG_TAG, &text)],
        ))
    }

    fn record(&mut self, data: &[u8]) -> Result<(), TrainError> {
        self.out
            .write_all(&frame(data))
            .map_err(|e| TrainError::io("write", &self.path, e))
    }

    /// Writes one event at `step` with the finite `(column, value)` pairs that have a tag and
    /// the update rule's finite scalars (tags `rule/NAME`), and flushes.
    pub fn write_scalars(
        &mut self,
        step: u64,
        values: &[(&str, f64)],
        rule: &[(String, f64)],
    ) -> Result<(), TrainError> {
        let rule_tags: Vec<(String, f64)> = rule
            .iter()
            .map(|(name, v)| (format!("rule/{name}"), *v))
            .collect();
        let scalars: Vec<Value<'_>> = values
            .iter()
            .filter_map(|(c, v)| tag_of(c).map(|t| (t, *v)))
            .chain(rule_tags.iter().map(|(t, v)| (t.as_str(), *v)))
            .filter(|(_, v)| v.is_finite())
            .map(|(t, v)| Value::Scalar(t, v as f32))
            .collect();
        self.record(&encode_event(now(), step as i64, None, &scalars))?;
        self.out
            .flush()
            .map_err(|e| TrainError::io("write", &self.path, e))
    }

    /// Flushes the events written so far to disk.
    pub fn sync(&mut self) -> Result<(), TrainError> {
        self.out
            .flush()
            .and_then(|_| self.out.get_ref().sync_all())
            .map_err(|e| TrainError::io("write", &self.path, e))
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_matches_the_standard_check_value() {
        // The CRC-32C check value of "123456789" (RFC 3720, appendix B.4).
        assert_eq!(crc32c(b"123456789"), 0xe306_9283);
        assert_eq!(crc32c(b""), 0);
    }

    #[test]
    fn every_column_but_env_steps_has_a_tag() {
        for column in crate::run::progress::COLUMNS {
            assert_eq!(tag_of(column).is_some(), column != "env_steps", "{column}");
        }
    }

    #[test]
    fn events_round_trip_and_a_cut_record_ends_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = EventWriter::create(dir.path(), "seed = 1\n").unwrap();
        w.write_scalars(
            2048,
            &[("episode_return", 12.5), ("value_error", f64::NAN)],
            &[],
        )
        .unwrap();
        w.write_scalars(4096, &[("episode_return", -3.25), ("approx_kl", 1e-3)], &[])
            .unwrap();
        drop(w);
        let path = find_event_file(dir.path()).unwrap();
        let events = read_events(&path).unwrap();
        assert_eq!(events[0].file_version.as_deref(), Some("brain.Event:2"));
        assert!(events[1].texts[0].1.contains("seed = 1"));
        assert_eq!(events[2].step, 2048);
        assert_eq!(
            events[2].scalars,
            vec![("charts/episodic_return".to_string(), 12.5)]
        );
        assert_eq!(events[3].scalars.len(), 2);

        // A kill mid-record: the whole records before it still read.
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 5]).unwrap();
        assert_eq!(read_events(&path).unwrap().len(), 3);
        // A flipped bit is caught by the CRC.
        let mut bad = bytes.clone();
        let n = bad.len();
        bad[n - 10] ^= 1;
        std::fs::write(&path, &bad).unwrap();
        assert!(read_events(&path).unwrap_err().to_string().contains("CRC"));

        // Resume at step 2048 drops the later event and the old config, writes the new one.
        std::fs::write(&path, &bytes).unwrap();
        let (w, damage) = EventWriter::resume(dir.path(), 2048, "seed = 2\n").unwrap();
        assert_eq!(damage, None);
        drop(w);
        let events = read_events(&path).unwrap();
        let steps: Vec<i64> = events
            .iter()
            .filter(|e| !e.scalars.is_empty())
            .map(|e| e.step)
            .collect();
        assert_eq!(steps, vec![2048]);
        let texts: Vec<&str> = events
            .iter()
            .flat_map(|e| e.texts.iter().map(|t| t.1.as_str()))
            .collect();
        assert_eq!(texts.len(), 1);
        assert!(texts[0].contains("seed = 2"));
    }

    #[test]
    fn a_garbage_or_zero_filled_tail_keeps_the_good_records_on_resume() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = EventWriter::create(dir.path(), "seed = 1\n").unwrap();
        for step in [2048, 4096, 6144] {
            w.write_scalars(step, &[("episode_return", step as f64)], &[])
                .unwrap();
        }
        let path = w.path().to_path_buf();
        drop(w);
        let good = std::fs::read(&path).unwrap();
        for tail in [vec![0u8; 4096], b"garbage after a crash".repeat(50)] {
            let mut bytes = good.clone();
            bytes.extend(&tail);
            std::fs::write(&path, &bytes).unwrap();
            assert!(read_events(&path).is_err());
            let (w, damage) = EventWriter::resume(dir.path(), 4096, "seed = 1\n").unwrap();
            drop(w);
            let damage = damage.expect("the damage is reported");
            assert!(
                damage.contains("damaged record") && damage.contains("after step 6144"),
                "{damage}"
            );
            let steps: Vec<i64> = read_events(&path)
                .unwrap()
                .iter()
                .filter(|e| !e.scalars.is_empty())
                .map(|e| e.step)
                .collect();
            assert_eq!(steps, vec![2048, 4096]);
        }
    }
}
