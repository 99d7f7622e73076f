//! Columnar files: Parquet with typed, Snappy-compressed columns (nullable doubles, 64-bit
//! integers, UTF-8 strings) and key-value metadata, through the parquet crate's column API.
//! Written in memory, then atomically ([`crate::io::write_atomic`]); read back whole.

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

/// Rows per row group (bounded memory for readers; a grid of 10⁶ cells is one group).
const ROW_GROUP: usize = 1 << 20;

/// One column's values.
#[derive(Debug, Clone, PartialEq)]
pub enum Data {
    /// Doubles; `None` is null (not reached).
    F64(Vec<Option<f64>>),
    I64(Vec<i64>),
    Str(Vec<String>),
}

impl Data {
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

/// Parquet bytes of `columns` (all of one length) with `metadata` as key-value pairs.
pub fn to_bytes(columns: &[Column], metadata: &[(String, String)]) -> std::result::Result<Vec<u8>, String> {
    let rows = columns.first().map_or(0, |c| c.data.len());
    if columns.iter().any(|c| c.data.len() != rows) {
        return Err("columns of different lengths".into());
    }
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
    let schema = Arc::new(Type::group_type_builder("grid").with_fields(fields).build().map_err(|e| e.to_string())?);
    let kv: Vec<KeyValue> = metadata.iter().map(|(k, v)| KeyValue::new(k.clone(), v.clone())).collect();
    let props = Arc::new(
        WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .set_key_value_metadata(Some(kv))
            .set_created_by(format!("drivespace {}", env!("CARGO_PKG_VERSION")))
            .build(),
    );
    let mut buf = Vec::new();
    {
        let mut w = SerializedFileWriter::new(&mut buf, schema, props).map_err(|e| e.to_string())?;
        let mut start = 0;
        while start < rows || (rows == 0 && start == 0) {
            let end = (start + ROW_GROUP).min(rows);
            let mut rg = w.next_row_group().map_err(|e| e.to_string())?;
            let mut k = 0;
            while let Some(mut col) = rg.next_column().map_err(|e| e.to_string())? {
                match &columns[k].data {
                    Data::F64(v) => {
                        let part = &v[start..end];
                        let values: Vec<f64> = part.iter().flatten().copied().collect();
                        let def: Vec<i16> = part.iter().map(|x| x.is_some() as i16).collect();
                        col.typed::<DoubleType>().write_batch(&values, Some(&def), None).map_err(|e| e.to_string())?;
                    }
                    Data::I64(v) => {
                        col.typed::<Int64Type>().write_batch(&v[start..end], None, None).map_err(|e| e.to_string())?;
                    }
                    Data::Str(v) => {
                        let values: Vec<ByteArray> =
                            v[start..end].iter().map(|s| ByteArray::from(s.as_str())).collect();
                        col.typed::<ByteArrayType>().write_batch(&values, None, None).map_err(|e| e.to_string())?;
                    }
                }
                col.close().map_err(|e| e.to_string())?;
                k += 1;
            }
            rg.close().map_err(|e| e.to_string())?;
            if rows == 0 {
                break;
            }
            start = end;
        }
        w.close().map_err(|e| e.to_string())?;
    }
    Ok(buf)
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
    let reader = SerializedFileReader::new(bytes::Bytes::from(data)).map_err(|e| rerr(path, e))?;
    let meta = reader.metadata();
    let kv: Vec<(String, String)> = meta
        .file_metadata()
        .key_value_metadata()
        .map(|v| v.iter().map(|k| (k.key.clone(), k.value.clone().unwrap_or_default())).collect())
        .unwrap_or_default();
    let schema = meta.file_metadata().schema_descr();
    let mut cols: Vec<Column> = (0..schema.num_columns())
        .map(|j| {
            let c = schema.column(j);
            let data = match c.physical_type() {
                PhysicalType::DOUBLE => Data::F64(Vec::new()),
                PhysicalType::INT64 => Data::I64(Vec::new()),
                _ => Data::Str(Vec::new()),
            };
            Column { name: c.name().to_string(), data }
        })
        .collect();
    for g in 0..reader.num_row_groups() {
        let rg = reader.get_row_group(g).map_err(|e| rerr(path, e))?;
        let rows = rg.metadata().num_rows() as usize;
        for (j, col) in cols.iter_mut().enumerate() {
            let cr = rg.get_column_reader(j).map_err(|e| rerr(path, e))?;
            match &mut col.data {
                Data::F64(out) => {
                    let mut r = get_typed_column_reader::<DoubleType>(cr);
                    let (mut vals, mut def) = (Vec::with_capacity(rows), Vec::with_capacity(rows));
                    r.read_records(rows, Some(&mut def), None, &mut vals).map_err(|e| rerr(path, e))?;
                    let mut it = vals.into_iter();
                    for d in def {
                        out.push(if d > 0 { it.next() } else { None });
                    }
                }
                Data::I64(out) => {
                    let mut r = get_typed_column_reader::<Int64Type>(cr);
                    let mut vals = Vec::with_capacity(rows);
                    r.read_records(rows, None, None, &mut vals).map_err(|e| rerr(path, e))?;
                    out.extend(vals);
                }
                Data::Str(out) => {
                    let mut r = get_typed_column_reader::<ByteArrayType>(cr);
                    let mut vals = Vec::with_capacity(rows);
                    r.read_records(rows, None, None, &mut vals).map_err(|e| rerr(path, e))?;
                    out.extend(vals.iter().map(|b| String::from_utf8_lossy(b.data()).into_owned()));
                }
            }
        }
    }
    Ok((cols, kv))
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
