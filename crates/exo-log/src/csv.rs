//! `exo log export-csv`: one CSV file per channel, JSON flattened into columns.
//!
//! Nested objects become dotted columns (`front.force.x`), arrays indexed ones (`plan_p[3]`).
//! Columns are the union over the channel's messages in first-seen order, arrays as long as
//! their longest instance; a message without a value leaves the cell empty, as does `null`
//! (NaN). Every file starts with `log_time_ns` and `time_s`, seconds since the session start.

use std::collections::BTreeMap;
use std::fmt;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::de::{Deserialize, Deserializer, MapAccess, SeqAccess, Visitor};

use crate::LogError;
use crate::channels::START_KEY;

/// One CSV file written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CsvFile {
    /// The channel's topic.
    pub topic: String,
    /// The file.
    pub path: PathBuf,
    /// Data rows (one per message).
    pub rows: u64,
    /// Columns, including `log_time_ns` and `time_s`.
    pub columns: usize,
}

/// What [`export_csv`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CsvReport {
    /// The directory holding the files.
    pub dir: PathBuf,
    /// One entry per channel.
    pub files: Vec<CsvFile>,
}

impl fmt::Display for CsvReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "wrote {} CSV files to {}", self.files.len(), self.dir.display())?;
        for file in &self.files {
            writeln!(f, "  {:<18} {:>8} rows {:>5} columns  {}", file.topic, file.rows, file.columns, file.path.display())?;
        }
        Ok(())
    }
}

/// A JSON value that keeps object fields in file order (`serde_json::Value` sorts them), so
/// columns come out in the order the writer wrote the fields.
#[derive(Debug, Clone, PartialEq)]
enum Node {
    Null,
    /// A number, bool or string, as its CSV text (numbers in their shortest exact form).
    Scalar(String),
    Object(Vec<(String, Node)>),
    Array(Vec<Node>),
}

impl Node {
    fn get(&self, key: &str) -> Option<&Node> {
        match self {
            Node::Object(fields) => fields.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }

    fn item(&self, i: usize) -> Option<&Node> {
        match self {
            Node::Array(items) => items.get(i),
            _ => None,
        }
    }
}

impl<'de> Deserialize<'de> for Node {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct NodeVisitor;
        impl<'de> Visitor<'de> for NodeVisitor {
            type Value = Node;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a JSON value")
            }
            fn visit_unit<E>(self) -> Result<Node, E> {
                Ok(Node::Null)
            }
            fn visit_none<E>(self) -> Result<Node, E> {
                Ok(Node::Null)
            }
            fn visit_bool<E>(self, v: bool) -> Result<Node, E> {
                Ok(Node::Scalar(v.to_string()))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Node, E> {
                Ok(Node::Scalar(v.to_string()))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Node, E> {
                Ok(Node::Scalar(v.to_string()))
            }
            fn visit_f64<E>(self, v: f64) -> Result<Node, E> {
                // serde_json's own (shortest round-trip) formatting; JSON numbers are finite.
                Ok(serde_json::Number::from_f64(v).map_or(Node::Null, |n| Node::Scalar(n.to_string())))
            }
            fn visit_str<E>(self, v: &str) -> Result<Node, E> {
                let mut s = String::new();
                push_escaped(v, &mut s);
                Ok(Node::Scalar(s))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Node, A::Error> {
                let mut items = Vec::new();
                while let Some(item) = seq.next_element()? {
                    items.push(item);
                }
                Ok(Node::Array(items))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Node, A::Error> {
                let mut fields = Vec::new();
                while let Some((k, v)) = map.next_entry::<String, Node>()? {
                    fields.push((k, v));
                }
                Ok(Node::Object(fields))
            }
        }
        d.deserialize_any(NodeVisitor)
    }
}

/// The shape of a channel's messages: the union of every message's structure.
#[derive(Debug, Default)]
struct Shape {
    /// Some message has a scalar here.
    leaf: bool,
    /// Object fields, in first-seen order.
    fields: Vec<(String, Shape)>,
    /// Array items, as many as the longest array.
    items: Vec<Shape>,
}

impl Shape {
    fn merge(&mut self, value: &Node) {
        match value {
            Node::Object(map) => {
                for (key, v) in map {
                    let index = match self.fields.iter().position(|(k, _)| k == key) {
                        Some(i) => i,
                        None => {
                            self.fields.push((key.clone(), Shape::default()));
                            self.fields.len() - 1
                        }
                    };
                    self.fields[index].1.merge(v);
                }
            }
            Node::Array(items) => {
                if self.items.len() < items.len() {
                    self.items.resize_with(items.len(), Shape::default);
                }
                for (shape, v) in self.items.iter_mut().zip(items) {
                    shape.merge(v);
                }
            }
            Node::Null | Node::Scalar(_) => self.leaf = true,
        }
    }

    fn columns(&self, prefix: &str, out: &mut Vec<String>) {
        if self.leaf {
            out.push(prefix.to_owned());
        }
        for (key, shape) in &self.fields {
            let name = if prefix.is_empty() { key.clone() } else { format!("{prefix}.{key}") };
            shape.columns(&name, out);
        }
        for (i, shape) in self.items.iter().enumerate() {
            shape.columns(&format!("{prefix}[{i}]"), out);
        }
    }

    /// Appends this message's cells, in the order of [`Self::columns`].
    fn cells(&self, value: Option<&Node>, row: &mut String) {
        if self.leaf {
            row.push(',');
            if let Some(Node::Scalar(text)) = value {
                row.push_str(text);
            }
        }
        for (key, shape) in &self.fields {
            shape.cells(value.and_then(|v| v.get(key)), row);
        }
        for (i, shape) in self.items.iter().enumerate() {
            shape.cells(value.and_then(|v| v.item(i)), row);
        }
    }
}

/// RFC 4180 quoting when needed.
fn push_escaped(s: &str, row: &mut String) {
    if s.contains([',', '"', '\n', '\r']) {
        row.push('"');
        row.push_str(&s.replace('"', "\"\""));
        row.push('"');
    } else {
        row.push_str(s);
    }
}

/// The directory `exo log export-csv FILE` writes to by default: `FILE` without its extension,
/// plus `_csv`.
pub fn default_csv_dir(input: &Path) -> PathBuf {
    let stem = input.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "log".to_owned());
    input.with_file_name(format!("{stem}_csv"))
}

/// The file name of a topic's CSV: `/exo/knee` -> `exo_knee.csv`.
fn csv_name(topic: &str) -> String {
    let cleaned: String =
        topic.trim_start_matches('/').chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect();
    format!("{}.csv", if cleaned.is_empty() { "channel" } else { &cleaned })
}

fn matches(topic: &str, name: &str) -> bool {
    topic == name || topic.trim_start_matches('/') == name || topic.rsplit('/').next() == Some(name)
}

fn messages(path: &Path) -> Result<crate::limits::Messages, LogError> {
    let (file, size) = crate::limits::open_log(path)?;
    Ok(crate::limits::Messages::new(file, size))
}

fn read_error(path: &Path, e: String) -> LogError {
    LogError::invalid(
        path,
        format!("{e}; if the log was cut off mid-write, run `exo log recover` first"),
    )
}

/// Writes one CSV per channel of `input` into `dir` (`None`: [`default_csv_dir`]), or only of
/// the channels named in `only` (a topic such as `/exo/knee`, or `exo/knee`, or `knee`).
/// Reads the file twice: once for the columns, once for the rows.
pub fn export_csv(input: impl AsRef<Path>, dir: Option<&Path>, only: &[String]) -> Result<CsvReport, LogError> {
    let input = input.as_ref();
    crate::check::require_magic(&mut crate::limits::open_log(input)?.0, input)?;
    let dir = dir.map_or_else(|| default_csv_dir(input), Path::to_path_buf);

    // Pass 1: channels and their shapes.
    let mut shapes: BTreeMap<u16, (String, Shape, u64)> = BTreeMap::new();
    let mut first_time = None;
    let mut start: Option<u64> = None;
    for message in messages(input)? {
        let message = message.map_err(|e| read_error(input, e))?;
        first_time.get_or_insert(message.log_time);
        if start.is_none() {
            start = message.channel.metadata.get(START_KEY).and_then(|s| s.parse().ok());
        }
        let topic = &message.channel.topic;
        if !only.is_empty() && !only.iter().any(|n| matches(topic, n)) {
            continue;
        }
        let value: Node = serde_json::from_slice(&message.data)
            .map_err(|e| LogError::invalid(input, format!("{topic} message {} is not JSON: {e}", message.sequence)))?;
        let entry = shapes.entry(message.channel.id).or_insert_with(|| (topic.clone(), Shape::default(), 0));
        entry.1.merge(&value);
        entry.2 += 1;
    }
    for name in only {
        if !shapes.values().any(|(topic, _, _)| matches(topic, name)) {
            let topics: Vec<&str> = shapes.values().map(|(t, _, _)| t.as_str()).collect();
            return Err(LogError::invalid(
                input,
                format!(
                    "no messages on a channel named `{name}`{}",
                    if topics.is_empty() { String::new() } else { format!(" (selected so far: {})", topics.join(", ")) }
                ),
            ));
        }
    }
    let start = start.or(first_time).unwrap_or(0);

    std::fs::create_dir_all(&dir).map_err(|e| LogError::io("create the directory", &dir, e))?;
    let mut outputs: BTreeMap<u16, (BufWriter<File>, CsvFile)> = BTreeMap::new();
    for (id, (topic, shape, _)) in &shapes {
        let path = dir.join(csv_name(topic));
        let file = File::create(&path).map_err(|e| LogError::io("create", &path, e))?;
        let mut out = BufWriter::new(file);
        let mut columns = vec!["log_time_ns".to_owned(), "time_s".to_owned()];
        shape.columns("", &mut columns);
        let header: Vec<String> = columns
            .iter()
            .map(|c| {
                let mut s = String::new();
                push_escaped(c, &mut s);
                s
            })
            .collect();
        writeln!(out, "{}", header.join(",")).map_err(|e| LogError::io("write", &path, e))?;
        outputs.insert(*id, (out, CsvFile { topic: topic.clone(), path, rows: 0, columns: columns.len() }));
    }

    // Pass 2: rows.
    let mut row = String::new();
    for message in messages(input)? {
        let message = message.map_err(|e| read_error(input, e))?;
        let (Some((out, file)), Some((_, shape, _))) = (outputs.get_mut(&message.channel.id), shapes.get(&message.channel.id))
        else {
            continue;
        };
        let value: Node = serde_json::from_slice(&message.data)
            .map_err(|e| LogError::invalid(input, format!("{} message {} is not JSON: {e}", file.topic, message.sequence)))?;
        let since = message.log_time.saturating_sub(start);
        row.clear();
        row.push_str(&format!("{},{}.{:09}", message.log_time, since / 1_000_000_000, since % 1_000_000_000));
        shape.cells(Some(&value), &mut row);
        writeln!(out, "{row}").map_err(|e| LogError::io("write", &file.path, e))?;
        file.rows += 1;
    }
    let mut files = Vec::new();
    for (_, (mut out, file)) in outputs {
        out.flush().map_err(|e| LogError::io("write", &file.path, e))?;
        files.push(file);
    }
    Ok(CsvReport { dir, files })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn node(text: &str) -> Node {
        serde_json::from_str(text).unwrap()
    }

    #[test]
    fn shapes_flatten_to_dotted_and_indexed_columns() {
        let mut shape = Shape::default();
        shape.merge(&node(r#"{"tick": 1, "front": {"force": {"x": 1.5}}, "plan": [1, 2], "names": ["a"]}"#));
        shape.merge(&node(r#"{"tick": 2, "front": {"force": {"x": 2.5}}, "plan": [1, 2, 3], "names": []}"#));
        let mut cols = Vec::new();
        shape.columns("", &mut cols);
        assert_eq!(cols, ["tick", "front.force.x", "plan[0]", "plan[1]", "plan[2]", "names[0]"]);
        let mut row = String::new();
        shape.cells(Some(&node(r#"{"tick": 1, "front": {"force": {"x": null}}, "plan": [1e-7], "names": ["a,b"]}"#)), &mut row);
        assert_eq!(row, ",1,,1e-7,,,\"a,b\"");
        assert_eq!(csv_name("/exo/knee"), "exo_knee.csv");
        assert!(matches("/exo/knee", "knee") && matches("/exo/knee", "exo/knee") && !matches("/exo/knee", "kne"));
    }
}
