//! Column tables written as Parquet files by the `parquet` crate's column writers.
//!
//! Only the column kinds a LeRobot export needs: scalars (some nullable), fixed-width float
//! lists (a state or action vector per frame) and string lists (an episode's tasks). Lists use
//! the standard three-level LIST layout, which pyarrow and Hugging Face `datasets` read as
//! `list<element>`. Files are uncompressed, in one row group, and written atomically.

use std::path::Path;
use std::sync::Arc;

use parquet::basic::{LogicalType, Repetition, Type as Physical};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, FloatType, Int64Type};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use parquet::file::writer::{SerializedColumnWriter, SerializedFileWriter};
use parquet::schema::types::{Type, TypePtr};

use super::LeRobotError;

/// One column's values, one entry (or `width` entries) per row.
#[derive(Clone, Debug, PartialEq)]
pub enum Values {
    I64(Vec<i64>),
    /// Stored as INT64 with the unsigned 64-bit logical type (pyarrow reads `uint64`).
    U64(Vec<u64>),
    F32(Vec<f32>),
    Bool(Vec<bool>),
    Str(Vec<String>),
    OptBool(Vec<Option<bool>>),
    OptF64(Vec<Option<f64>>),
    OptStr(Vec<Option<String>>),
    /// `width ≥ 1` floats per row, row-major.
    F32List {
        width: usize,
        values: Vec<f32>,
    },
    StrList(Vec<Vec<String>>),
}

impl Values {
    fn rows(&self) -> usize {
        match self {
            Values::I64(v) => v.len(),
            Values::U64(v) => v.len(),
            Values::F32(v) => v.len(),
            Values::Bool(v) => v.len(),
            Values::Str(v) => v.len(),
            Values::OptBool(v) => v.len(),
            Values::OptF64(v) => v.len(),
            Values::OptStr(v) => v.len(),
            Values::F32List { width, values } => values.len() / (*width).max(1),
            Values::StrList(v) => v.len(),
        }
    }

    /// The column's Parquet type.
    fn schema(&self, name: &str) -> parquet::errors::Result<Type> {
        let prim = |t, rep, logical| {
            Type::primitive_type_builder(name, t)
                .with_repetition(rep)
                .with_logical_type(logical)
                .build()
        };
        let list = |t, logical| -> parquet::errors::Result<Type> {
            let element = Type::primitive_type_builder("element", t)
                .with_repetition(Repetition::REQUIRED)
                .with_logical_type(logical)
                .build()?;
            let repeated = Type::group_type_builder("list")
                .with_repetition(Repetition::REPEATED)
                .with_fields(vec![Arc::new(element)])
                .build()?;
            Type::group_type_builder(name)
                .with_repetition(Repetition::REQUIRED)
                .with_logical_type(Some(LogicalType::List))
                .with_fields(vec![Arc::new(repeated)])
                .build()
        };
        let (req, opt, string) = (
            Repetition::REQUIRED,
            Repetition::OPTIONAL,
            Some(LogicalType::String),
        );
        match self {
            Values::I64(_) => prim(Physical::INT64, req, None),
            Values::U64(_) => prim(Physical::INT64, req, Some(LogicalType::integer(64, false))),
            Values::F32(_) => prim(Physical::FLOAT, req, None),
            Values::Bool(_) => prim(Physical::BOOLEAN, req, None),
            Values::Str(_) => prim(Physical::BYTE_ARRAY, req, string),
            Values::OptBool(_) => prim(Physical::BOOLEAN, opt, None),
            Values::OptF64(_) => prim(Physical::DOUBLE, opt, None),
            Values::OptStr(_) => prim(Physical::BYTE_ARRAY, opt, string),
            Values::F32List { .. } => list(Physical::FLOAT, None),
            Values::StrList(_) => list(Physical::BYTE_ARRAY, string),
        }
    }

    fn write(&self, col: &mut SerializedColumnWriter<'_>) -> parquet::errors::Result<()> {
        let bytes = |v: &[String]| -> Vec<ByteArray> {
            v.iter()
                .map(|s| ByteArray::from(s.as_bytes().to_vec()))
                .collect()
        };
        match self {
            Values::I64(v) => col.typed::<Int64Type>().write_batch(v, None, None)?,
            Values::U64(v) => {
                // The unsigned logical type reads the same 64 bits back as u64.
                let bits: Vec<i64> = v.iter().map(|&x| x as i64).collect();
                col.typed::<Int64Type>().write_batch(&bits, None, None)?
            }
            Values::F32(v) => col.typed::<FloatType>().write_batch(v, None, None)?,
            Values::Bool(v) => col.typed::<BoolType>().write_batch(v, None, None)?,
            Values::Str(v) => col
                .typed::<ByteArrayType>()
                .write_batch(&bytes(v), None, None)?,
            Values::OptBool(v) => {
                let (vals, defs) = present(v.iter().map(|x| x.as_ref().copied()));
                col.typed::<BoolType>()
                    .write_batch(&vals, Some(&defs), None)?
            }
            Values::OptF64(v) => {
                let (vals, defs) = present(v.iter().map(|x| x.as_ref().copied()));
                col.typed::<DoubleType>()
                    .write_batch(&vals, Some(&defs), None)?
            }
            Values::OptStr(v) => {
                let (vals, defs) = present(v.iter().cloned());
                col.typed::<ByteArrayType>()
                    .write_batch(&bytes(&vals), Some(&defs), None)?
            }
            Values::F32List { width, values } => {
                let (defs, reps) = list_levels(values.chunks(*width).map(<[f32]>::len));
                col.typed::<FloatType>()
                    .write_batch(values, Some(&defs), Some(&reps))?
            }
            Values::StrList(v) => {
                let (defs, reps) = list_levels(v.iter().map(Vec::len));
                let flat: Vec<String> = v.iter().flatten().cloned().collect();
                col.typed::<ByteArrayType>()
                    .write_batch(&bytes(&flat), Some(&defs), Some(&reps))?
            }
        };
        Ok(())
    }
}

/// The present values of a nullable column and its definition levels (1 present, 0 null).
fn present<T>(v: impl Iterator<Item = Option<T>>) -> (Vec<T>, Vec<i16>) {
    let mut vals = Vec::new();
    let defs = v
        .map(|x| match x {
            Some(x) => {
                vals.push(x);
                1
            }
            None => 0,
        })
        .collect();
    (vals, defs)
}

/// Definition and repetition levels of a required list column with required elements, for
/// lists of the given lengths: an empty list is one level pair (0, 0) with no value.
fn list_levels(lengths: impl Iterator<Item = usize>) -> (Vec<i16>, Vec<i16>) {
    let (mut defs, mut reps) = (Vec::new(), Vec::new());
    for n in lengths {
        if n == 0 {
            defs.push(0);
            reps.push(0);
        }
        for i in 0..n {
            defs.push(1);
            reps.push(i16::from(i > 0));
        }
    }
    (defs, reps)
}

/// Named columns of equal length, and file-level key–value metadata.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    columns: Vec<(String, Values)>,
    metadata: Vec<(String, String)>,
}

impl Table {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a column (in file order).
    pub fn column(mut self, name: impl Into<String>, values: Values) -> Self {
        self.columns.push((name.into(), values));
        self
    }

    /// Adds a file-level metadata entry (pandas reads its index from `pandas`).
    pub fn metadata(mut self, key: impl Into<String>, value: impl Into<String>) -> Self {
        self.metadata.push((key.into(), value.into()));
        self
    }

    /// Rows, or an error if the columns disagree (or a list width is 0).
    pub fn rows(&self) -> Result<usize, LeRobotError> {
        let mut rows = None;
        for (name, v) in &self.columns {
            let ragged = matches!(v, Values::F32List { width, values }
                if *width == 0 || values.len() % width != 0);
            let n = v.rows();
            if ragged || rows.is_some_and(|r| r != n) {
                return Err(LeRobotError::Table(format!(
                    "column `{name}` has {n} rows{}, the first column {}",
                    if ragged { " (ragged)" } else { "" },
                    rows.unwrap_or(n)
                )));
            }
            rows = Some(n);
        }
        Ok(rows.unwrap_or(0))
    }

    /// The Parquet bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, LeRobotError> {
        self.rows()?;
        let fields: Vec<TypePtr> = self
            .columns
            .iter()
            .map(|(n, v)| v.schema(n).map(Arc::new))
            .collect::<Result<_, _>>()?;
        let schema = Type::group_type_builder("schema")
            .with_fields(fields)
            .build()?;
        let props = WriterProperties::builder()
            .set_created_by(format!("xdiffusion {}", env!("CARGO_PKG_VERSION")))
            .build();
        let mut w = SerializedFileWriter::new(Vec::new(), Arc::new(schema), Arc::new(props))?;
        let mut rg = w.next_row_group()?;
        for (_, v) in &self.columns {
            let mut col = rg
                .next_column()?
                .ok_or_else(|| LeRobotError::Table("fewer column writers than columns".into()))?;
            v.write(&mut col)?;
            col.close()?;
        }
        rg.close()?;
        for (k, v) in &self.metadata {
            w.append_key_value_metadata(KeyValue::new(k.clone(), v.clone()));
        }
        Ok(w.into_inner()?)
    }

    /// Writes the table to `path` atomically.
    pub fn write(&self, path: &Path) -> Result<(), LeRobotError> {
        let bytes = self.to_bytes()?;
        Ok(crate::fsutil::write_atomic(path, &bytes)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ragged_tables_are_refused() {
        let t = Table::new()
            .column("a", Values::I64(vec![1, 2]))
            .column("b", Values::F32(vec![1.0]));
        assert!(t.to_bytes().is_err());
        let t = Table::new().column(
            "v",
            Values::F32List {
                width: 3,
                values: vec![0.0; 4],
            },
        );
        assert!(t.rows().is_err());
        let t = Table::new().column(
            "v",
            Values::F32List {
                width: 0,
                values: vec![],
            },
        );
        assert!(t.rows().is_err());
    }

    #[test]
    fn list_levels_mark_row_starts_and_empty_lists() {
        assert_eq!(
            list_levels([2, 0, 1].into_iter()),
            (vec![1, 1, 0, 1], vec![0, 1, 0, 0])
        );
    }

    #[test]
    fn a_table_is_a_parquet_file() {
        let t = Table::new()
            .column("i", Values::I64(vec![1, 2]))
            .column("s", Values::OptStr(vec![Some("x".into()), None]))
            .metadata("k", "v");
        let b = t.to_bytes().expect("writes");
        assert_eq!(&b[..4], b"PAR1");
        assert_eq!(&b[b.len() - 4..], b"PAR1");
    }
}
