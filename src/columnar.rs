//! Columnar files: Parquet with typed, Snappy-compressed columns (nullable doubles, 64-bit
//! integers, UTF-8 strings) and key-value metadata, through the parquet crate's column API.
//! Written a row group at a time ([`GroupWriter`]) or from memory at once ([`write`],
//! atomically through [`crate::io::write_atomic`]); read a row group at a time
//! ([`GroupReader`]) or whole ([`read`]).

use std::borrow::Cow;
use std::path::Path;
use std::sync::Arc;

use parquet::basic::{Compression, ConvertedType, Repetition, Type as PhysicalType};
use parquet::column::reader::get_typed_column_reader;
use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::Type;

use crate::error::{Error, Result};
use crate::io::write_atomic;

/// Most rows per row group (a streamed grid writes one group per evaluated chunk, which is
/// smaller).
pub const ROW_GROUP: usize = 1 << 20;

/// One column's values.
#[derive(Debug, Clone, PartialEq)]
pub enum Data {
    /// Doubles; `None` is null (not reached).
    F64(Vec<Option<f64>>),
    I64(Vec<i64>),
    /// Text; a column of a few labels (`vmax_limited_by`) borrows them, read ones own theirs.
    Str(Vec<Cow<'static, str>>),
}

impl Data {
    /// Append `other`'s values (of the same type).
    pub fn append(&mut self, other: Data) {
        match (self, other) {
            (Data::F64(a), Data::F64(b)) => a.extend(b),
            (Data::I64(a), Data::I64(b)) => a.extend(b),
            (Data::Str(a), Data::Str(b)) => a.extend(b),
            (a, _) => debug_assert!(false, "appending another type to {a:?}"),
        }
    }

    /// The values from `at` on, removed.
    pub fn split_off(&mut self, at: usize) -> Data {
        match self {
            Data::F64(v) => Data::F64(v.split_off(at)),
            Data::I64(v) => Data::I64(v.split_off(at)),
            Data::Str(v) => Data::Str(v.split_off(at)),
        }
    }

    pub fn len(&self) -> usize {
        match self {
            Data::F64(v) => v.len(),
            Data::I64(v) => v.len(),
            Data::Str(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// No values, of the same type.
    pub fn empty_like(&self) -> Data {
        match self {
            Data::F64(_) => Data::F64(Vec::new()),
            Data::I64(_) => Data::I64(Vec::new()),
            Data::Str(_) => Data::Str(Vec::new()),
        }
    }
}

/// Key-value metadata of a file.
pub type Metadata = Vec<(String, String)>;

#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    pub name: String,
    pub data: Data,
}

fn perr(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Write { path: path.to_path_buf(), source: std::io::Error::other(e.to_string()) }
}

fn rerr(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Invalid { path: path.to_path_buf(), message: format!("not a readable Parquet file: {e}") }
}

thread_local! {
    /// Set while [`guarded`] runs the parquet crate: the panic hook stays silent then.
    static GUARDED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Run `f` (a call into the parquet crate's reader) so that a panic inside it — the crate
/// asserts and unwraps on some corrupt footers and pages — becomes an error naming the file,
/// as any other unreadable file, and prints nothing. The one boundary every read of a
/// Parquet file goes through.
fn guarded<T>(path: &Path, f: impl FnOnce() -> Result<T>) -> Result<T> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !GUARDED.with(|g| g.get()) {
                previous(info);
            }
        }));
    });
    let was = GUARDED.with(|g| g.replace(true));
    let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    GUARDED.with(|g| g.set(was));
    out.unwrap_or_else(|panic| {
        let what = panic
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| panic.downcast_ref::<&str>().copied())
            .unwrap_or("the reader failed");
        let what: String = what.lines().next().unwrap_or_default().chars().take(200).collect();
        Err(rerr(path, format!("corrupt metadata or pages ({what})")))
    })
}

/// The schema of `columns` (the same for every row group a [`GroupWriter`] writes).
fn schema_of(columns: &[Column]) -> std::result::Result<Arc<Type>, String> {
    let fields = columns
        .iter()
        .map(|c| {
            let b = match &c.data {
                Data::F64(_) => {
                    Type::primitive_type_builder(&c.name, PhysicalType::DOUBLE).with_repetition(Repetition::OPTIONAL)
                }
                Data::I64(_) => {
                    Type::primitive_type_builder(&c.name, PhysicalType::INT64).with_repetition(Repetition::REQUIRED)
                }
                Data::Str(_) => Type::primitive_type_builder(&c.name, PhysicalType::BYTE_ARRAY)
                    .with_repetition(Repetition::REQUIRED)
                    .with_converted_type(ConvertedType::UTF8),
            };
            b.build().map(Arc::new)
        })
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    Ok(Arc::new(Type::group_type_builder("grid").with_fields(fields).build().map_err(|e| e.to_string())?))
}

/// A Parquet file written a row group at a time (each group's columns carry min/max
/// statistics, so readers skip the groups a predicate excludes): the streaming form of
/// [`to_bytes`]. Every group has the columns of the first, in the same order and types.
pub struct GroupWriter<W: std::io::Write + Send> {
    w: SerializedFileWriter<W>,
    names: Vec<String>,
    rows: usize,
}

impl<W: std::io::Write + Send> GroupWriter<W> {
    /// A writer for columns shaped like `template` (its data is not written).
    pub fn new(out: W, template: &[Column], metadata: &[(String, String)]) -> std::result::Result<Self, String> {
        let schema = schema_of(template)?;
        let kv: Vec<KeyValue> = metadata.iter().map(|(k, v)| KeyValue::new(k.clone(), v.clone())).collect();
        let mut b = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .set_key_value_metadata(Some(kv))
            .set_created_by(format!("drivespace {}", env!("CARGO_PKG_VERSION")));
        // Doubles are written plain: a metric's values are nearly all distinct, so the
        // dictionary the writer tries first only costs time before it falls back (the Mini
        // scan's grid.parquet: 15 % less writing time, 7 % smaller).
        // So is the cell number (distinct in every row: its dictionary was a hash of every
        // cell before the fallback).
        for c in template {
            if matches!(c.data, Data::F64(_)) || (c.name == "cell" && matches!(c.data, Data::I64(_))) {
                b = b.set_column_dictionary_enabled(parquet::schema::types::ColumnPath::from(c.name.as_str()), false);
            }
        }
        let props = Arc::new(b.build());
        let w = SerializedFileWriter::new(out, schema, props).map_err(|e| e.to_string())?;
        Ok(GroupWriter { w, names: template.iter().map(|c| c.name.clone()).collect(), rows: 0 })
    }

    /// Write `columns` (all of one length) as row groups of at most [`ROW_GROUP`] rows.
    pub fn write(&mut self, columns: &[Column]) -> std::result::Result<(), String> {
        let rows = columns.first().map_or(0, |c| c.data.len());
        if columns.iter().any(|c| c.data.len() != rows) {
            return Err("columns of different lengths".into());
        }
        if columns.len() != self.names.len() || columns.iter().zip(&self.names).any(|(c, n)| &c.name != n) {
            return Err("a row group with other columns than the file's".into());
        }
        let mut start = 0;
        while start < rows {
            let end = (start + ROW_GROUP).min(rows);
            self.group(columns, start..end)?;
            start = end;
        }
        Ok(())
    }

    fn group(&mut self, columns: &[Column], r: std::ops::Range<usize>) -> std::result::Result<(), String> {
        let mut rg = self.w.next_row_group().map_err(|e| e.to_string())?;
        let mut k = 0;
        while let Some(mut col) = rg.next_column().map_err(|e| e.to_string())? {
            match &columns[k].data {
                Data::F64(v) => {
                    let part = &v[r.clone()];
                    let values: Vec<f64> = part.iter().flatten().copied().collect();
                    let def: Vec<i16> = part.iter().map(|x| x.is_some() as i16).collect();
                    col.typed::<DoubleType>().write_batch(&values, Some(&def), None).map_err(|e| e.to_string())?;
                }
                Data::I64(v) => {
                    col.typed::<Int64Type>().write_batch(&v[r.clone()], None, None).map_err(|e| e.to_string())?;
                }
                Data::Str(v) => {
                    // A label equal to the last shares its bytes (most neighbours are equal).
                    let mut values: Vec<ByteArray> = Vec::with_capacity(r.len());
                    for s in &v[r.clone()] {
                        let same = values.last().filter(|b| b.data() == s.as_bytes()).cloned();
                        values.push(same.unwrap_or_else(|| ByteArray::from(s.as_ref())));
                    }
                    col.typed::<ByteArrayType>().write_batch(&values, None, None).map_err(|e| e.to_string())?;
                }
            }
            col.close().map_err(|e| e.to_string())?;
            k += 1;
        }
        rg.close().map_err(|e| e.to_string())?;
        self.rows += r.len();
        Ok(())
    }

    /// Close the file (an empty file gets one empty row group); returns the writer.
    pub fn finish(mut self, template: &[Column]) -> std::result::Result<W, String> {
        if self.rows == 0 {
            let empty: Vec<Column> =
                template.iter().map(|c| Column { name: c.name.clone(), data: c.data.empty_like() }).collect();
            self.group(&empty, 0..0)?;
        }
        self.w.into_inner().map_err(|e| e.to_string())
    }
}

/// Parquet bytes of `columns` (all of one length) with `metadata` as key-value pairs.
pub fn to_bytes(columns: &[Column], metadata: &[(String, String)]) -> std::result::Result<Vec<u8>, String> {
    let mut w = GroupWriter::new(Vec::new(), columns, metadata)?;
    w.write(columns)?;
    w.finish(columns)
}

/// Write `columns` as a Parquet file, atomically.
pub fn write(path: &Path, columns: &[Column], metadata: &[(String, String)]) -> Result<()> {
    let bytes = to_bytes(columns, metadata).map_err(|e| perr(path, e))?;
    write_atomic(path, &bytes)
}

/// Read a Parquet file written by [`write`]: its columns and key-value metadata.
pub fn read(path: &Path) -> Result<(Vec<Column>, Metadata)> {
    let data = std::fs::read(path).map_err(|e| Error::Read { path: path.to_path_buf(), source: e })?;
    read_bytes(path, data)
}

/// [`read`] from the file's bytes already in memory (`path` names it in errors).
pub fn read_bytes(path: &Path, data: Vec<u8>) -> Result<(Vec<Column>, Metadata)> {
    let r = GroupReader::new(path, bytes::Bytes::from(data))?;
    let mut cols = r.empty_columns();
    for g in 0..r.groups() {
        for (col, part) in cols.iter_mut().zip(r.group(g)?) {
            match (&mut col.data, part.data) {
                (Data::F64(a), Data::F64(b)) => a.extend(b),
                (Data::I64(a), Data::I64(b)) => a.extend(b),
                (Data::Str(a), Data::Str(b)) => a.extend(b),
                _ => unreachable!("one schema"),
            }
        }
    }
    Ok((cols, r.metadata()))
}

/// A Parquet file read a row group at a time (memory set by a group, not the file).
pub struct GroupReader<R: parquet::file::reader::ChunkReader + 'static> {
    reader: SerializedFileReader<R>,
    path: std::path::PathBuf,
}

impl GroupReader<std::fs::File> {
    /// Open a file.
    pub fn open(path: &Path) -> Result<Self> {
        let f = std::fs::File::open(path).map_err(|e| Error::Read { path: path.to_path_buf(), source: e })?;
        GroupReader::new(path, f)
    }
}

impl<R: parquet::file::reader::ChunkReader + 'static> GroupReader<R> {
    pub fn new(path: &Path, data: R) -> Result<Self> {
        let reader = guarded(path, || SerializedFileReader::new(data).map_err(|e| rerr(path, e)))?;
        Ok(GroupReader { reader, path: path.to_path_buf() })
    }

    pub fn metadata(&self) -> Metadata {
        self.reader
            .metadata()
            .file_metadata()
            .key_value_metadata()
            .map(|v| v.iter().map(|k| (k.key.clone(), k.value.clone().unwrap_or_default())).collect())
            .unwrap_or_default()
    }

    pub fn groups(&self) -> usize {
        self.reader.num_row_groups()
    }

    /// Rows of group `g`.
    pub fn group_rows(&self, g: usize) -> usize {
        self.reader.metadata().row_group(g).num_rows() as usize
    }

    /// The file's columns, empty.
    pub fn empty_columns(&self) -> Vec<Column> {
        let schema = self.reader.metadata().file_metadata().schema_descr();
        (0..schema.num_columns())
            .map(|j| {
                let c = schema.column(j);
                let data = match c.physical_type() {
                    PhysicalType::DOUBLE => Data::F64(Vec::new()),
                    PhysicalType::INT64 => Data::I64(Vec::new()),
                    _ => Data::Str(Vec::new()),
                };
                Column { name: c.name().to_string(), data }
            })
            .collect()
    }

    /// Every column of row group `g`.
    pub fn group(&self, g: usize) -> Result<Vec<Column>> {
        guarded(&self.path, || self.group_unguarded(g))
    }

    fn group_unguarded(&self, g: usize) -> Result<Vec<Column>> {
        let path = &self.path;
        let rg = self.reader.get_row_group(g).map_err(|e| rerr(path, e))?;
        let rows = rg.metadata().num_rows() as usize;
        let mut cols = self.empty_columns();
        for (j, col) in cols.iter_mut().enumerate() {
            let cr = rg.get_column_reader(j).map_err(|e| rerr(path, e))?;
            match &mut col.data {
                Data::F64(out) => {
                    let mut r = get_typed_column_reader::<DoubleType>(cr);
                    let (mut vals, mut def) = (Vec::with_capacity(rows), Vec::with_capacity(rows));
                    r.read_records(rows, Some(&mut def), None, &mut vals).map_err(|e| rerr(path, e))?;
                    let mut it = vals.into_iter();
                    out.reserve(rows);
                    for d in def {
                        out.push(if d > 0 { it.next() } else { None });
                    }
                }
                Data::I64(out) => {
                    let mut r = get_typed_column_reader::<Int64Type>(cr);
                    r.read_records(rows, None, None, out).map_err(|e| rerr(path, e))?;
                }
                Data::Str(out) => {
                    let mut r = get_typed_column_reader::<ByteArrayType>(cr);
                    let mut vals = Vec::with_capacity(rows);
                    r.read_records(rows, None, None, &mut vals).map_err(|e| rerr(path, e))?;
                    out.extend(vals.iter().map(|b| Cow::Owned(String::from_utf8_lossy(b.data()).into_owned())));
                }
            }
            if col.data.len() != rows {
                return Err(rerr(
                    path,
                    format!("row group {g}: column {:?} has {} of {rows} rows", col.name, col.data.len()),
                ));
            }
        }
        Ok(cols)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_round_trip_exactly() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("t.parquet");
        let cols = vec![
            Column { name: "cell".into(), data: Data::I64(vec![0, 1, 2]) },
            Column { name: "vehicle.gear_ratio".into(), data: Data::F64(vec![Some(0.1 + 0.2), None, Some(-1e-300)]) },
            Column { name: "vmax_limited_by".into(), data: Data::Str(vec!["power".into(), "speed".into(), "".into()]) },
        ];
        write(&p, &cols, &[("drivespace.part".into(), "{}".into())]).unwrap();
        let (back, kv) = read(&p).unwrap();
        assert_eq!(back, cols);
        assert_eq!(kv, vec![("drivespace.part".to_string(), "{}".to_string())]);
    }
}
