//! Recordings in Parquet files (feature `parquet`): the CSV data contract with the same column
//! names (`t`, `event`, `x`, `y`, `z`, optional `label`, optional `event:<name>` channels), one
//! recording per file, or one long table of many with a `recording` column naming each row's
//! recording (docs/data-format.md).
//!
//! Types: `t`, `x`, `y`, `z` any integer or floating-point column; `event` and the channels
//! booleans or integers 0/1; `label` and `recording` strings (`label` null or empty: no label).
//! Other columns are ignored and never decoded. A row with a null in a required column, a
//! value of the wrong type or a defect the CSV reader refuses is an error naming the file, the
//! row (1-based, in file order) and the column. The file size, the rows the footer claims and
//! the rows actually decoded are bounded, so a small hostile file cannot claim a huge table.

use crate::data::channels::{self, Channel, COLUMN_PREFIX, MAX_CHANNELS};
use crate::data::recording::{Recording, MAX_ABS_COORD, MAX_RECORDING_BYTES};
use crate::error::{excerpt, Error, Result};
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::record::Field;
use parquet::schema::types::Type;
use std::path::Path;
use std::sync::Arc;

/// The column naming each row's recording in a long table.
pub const RECORDING_COLUMN: &str = "recording";

/// Most rows one Parquet file may hold (all its recordings together): about what the CSV
/// reader's byte limit admits (~50 bytes a row), so both formats bound memory alike.
pub const MAX_ROWS: u64 = MAX_RECORDING_BYTES / 50;

/// One recording's columns while rows are read.
#[derive(Default)]
struct Columns {
    name: String,
    /// 1-based file row of each sample, for errors found when the recording is built.
    rows: Vec<u64>,
    t: Vec<f64>,
    event: Vec<bool>,
    xyz: Vec<[f64; 3]>,
    labels: Vec<Option<String>>,
    channels: Vec<Vec<bool>>,
}

/// Where each used column sits in the projected rows.
struct Layout {
    t: usize,
    event: usize,
    x: usize,
    y: usize,
    z: usize,
    label: Option<usize>,
    recording: Option<usize>,
    /// (index, channel name, column name)
    channels: Vec<(usize, String, String)>,
}

/// The recordings of a Parquet file, in order of first appearance: one named after the file
/// stem when it has no `recording` column, else one per distinct `recording` value.
pub fn load_all(path: &Path) -> Result<Vec<(String, Recording)>> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if !meta.is_file() {
        return Err(Error::input(
            path,
            "not a regular file, expected a Parquet file",
        ));
    }
    if meta.len() > MAX_RECORDING_BYTES {
        return Err(Error::input(
            path,
            format!(
                "file is {} bytes, above the {MAX_RECORDING_BYTES} byte limit",
                meta.len()
            ),
        ));
    }
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    // The decoder is third-party code reading untrusted bytes: a panic inside it is a refused
    // file, never a crash.
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| decode(path, file))) {
        Ok(r) => r,
        Err(_) => Err(Error::input(
            path,
            "malformed Parquet file (the decoder failed)",
        )),
    }
}

/// The one recording of a Parquet file (`Recording::load` of a `.parquet` path).
pub fn load_one(path: &Path) -> Result<Recording> {
    let mut all = load_all(path)?;
    match all.len() {
        1 => Ok(all.remove(0).1),
        n => Err(Error::at(
            path,
            None,
            Some(RECORDING_COLUMN),
            format!(
                "holds {n} recordings; one is expected here (one recording per file, or read \
                 the long table as a list of recordings)"
            ),
        )),
    }
}

fn pq_err(path: &Path, e: parquet::errors::ParquetError) -> Error {
    Error::input(path, format!("not a readable Parquet file: {e}"))
}

fn decode(path: &Path, file: std::fs::File) -> Result<Vec<(String, Recording)>> {
    let reader = SerializedFileReader::new(file).map_err(|e| pq_err(path, e))?;
    let claimed = reader.metadata().file_metadata().num_rows();
    if claimed < 0 || claimed as u64 > MAX_ROWS {
        return Err(Error::input(
            path,
            format!("the file claims {claimed} rows, outside 0..={MAX_ROWS}"),
        ));
    }
    let root = reader
        .metadata()
        .file_metadata()
        .schema_descr()
        .root_schema();
    let fields = root.get_fields();
    let names: Vec<&str> = fields.iter().map(|f| f.name()).collect();
    // Projection: the used columns only, in this order.
    let mut used: Vec<Arc<Type>> = Vec::new();
    let mut find = |name: &str, required: bool| -> Result<Option<usize>> {
        let hits: Vec<usize> = (0..names.len()).filter(|&i| names[i] == name).collect();
        match hits.len() {
            0 if !required => Ok(None),
            0 => Err(Error::at(
                path,
                None,
                Some(name),
                format!(
                    "required column missing (columns: {})",
                    excerpt(&names.join(","))
                ),
            )),
            1 => {
                if !fields[hits[0]].is_primitive() {
                    return Err(Error::at(
                        path,
                        None,
                        Some(name),
                        "a nested column; expected plain values",
                    ));
                }
                used.push(fields[hits[0]].clone());
                Ok(Some(used.len() - 1))
            }
            _ => Err(Error::at(
                path,
                None,
                Some(name),
                "column appears more than once",
            )),
        }
    };
    let req = |v: Option<usize>| v.expect("required columns are found or refused");
    let t = req(find("t", true)?);
    let event = req(find("event", true)?);
    let x = req(find("x", true)?);
    let y = req(find("y", true)?);
    let z = req(find("z", true)?);
    let label = find("label", false)?;
    let recording = find(RECORDING_COLUMN, false)?;
    let mut chans = Vec::new();
    for &n in &names {
        let Some(name) = n.strip_prefix(COLUMN_PREFIX) else {
            continue;
        };
        if let Some(p) = channels::name_problem(name) {
            return Err(Error::at(path, None, Some(n), p));
        }
        if chans.len() == MAX_CHANNELS {
            return Err(Error::at(
                path,
                None,
                Some(n),
                format!("more than {MAX_CHANNELS} event channels (`{COLUMN_PREFIX}...` columns)"),
            ));
        }
        let i = req(find(n, true)?);
        chans.push((i, name.to_string(), n.to_string()));
    }
    let layout = Layout {
        t,
        event,
        x,
        y,
        z,
        label,
        recording,
        channels: chans,
    };
    let projection = Type::group_type_builder(root.name())
        .with_fields(used)
        .build()
        .map_err(|e| pq_err(path, e))?;
    let rows = reader
        .get_row_iter(Some(projection))
        .map_err(|e| pq_err(path, e))?;

    let stem = path
        .file_stem()
        .unwrap_or_default()
        .to_string_lossy()
        .to_string();
    let mut recs: Vec<Columns> = Vec::new();
    let mut index: std::collections::HashMap<String, usize> = Default::default();
    let mut n: u64 = 0;
    for row in rows {
        n += 1;
        if n > MAX_ROWS {
            return Err(Error::input(path, format!("more than {MAX_ROWS} rows")));
        }
        let row = row
            .map_err(|e| Error::input(path, format!("row {n}: not a readable Parquet row: {e}")))?;
        let cells: Vec<&Field> = row.get_column_iter().map(|(_, f)| f).collect();
        let at =
            |col: &str, msg: String| Error::at(path, None, Some(col), format!("row {n}: {msg}"));
        let name = match layout.recording {
            None => stem.clone(),
            Some(i) => match cells[i] {
                Field::Str(s) if !s.is_empty() => s.clone(),
                other => {
                    return Err(at(
                        RECORDING_COLUMN,
                        format!("expected a recording name, found {}", shown(other)),
                    ))
                }
            },
        };
        let slot = match index.get(&name) {
            Some(&k) => k,
            None => {
                if let Some(p) = crate::names::problem(&name) {
                    return Err(at(RECORDING_COLUMN, p));
                }
                index.insert(name.clone(), recs.len());
                recs.push(Columns {
                    name,
                    channels: vec![Vec::new(); layout.channels.len()],
                    ..Default::default()
                });
                recs.len() - 1
            }
        };
        let num = |i: usize, col: &str| -> Result<f64> {
            let v = number(cells[i])
                .ok_or_else(|| at(col, format!("expected a number, found {}", shown(cells[i]))))?;
            if !v.is_finite() {
                return Err(at(col, format!("not finite: {v}")));
            }
            if col != "t" && v.abs() > MAX_ABS_COORD {
                return Err(at(
                    col,
                    format!("coordinate {v:e} is outside +-{MAX_ABS_COORD:e}"),
                ));
            }
            Ok(v)
        };
        let flag = |i: usize, col: &str| -> Result<bool> {
            flag_of(cells[i])
                .ok_or_else(|| at(col, format!("expected 0 or 1, found {}", shown(cells[i]))))
        };
        let tv = num(layout.t, "t")?;
        let c = &mut recs[slot];
        if let Some(&prev) = c.t.last() {
            if tv <= prev {
                return Err(at(
                    "t",
                    format!(
                        "time must be strictly increasing within recording {}: {tv} after {prev}",
                        excerpt(&c.name)
                    ),
                ));
            }
        }
        let ev = flag(layout.event, "event")?;
        let p = [
            num(layout.x, "x")?,
            num(layout.y, "y")?,
            num(layout.z, "z")?,
        ];
        let lab = match layout.label.map(|i| cells[i]) {
            None | Some(Field::Null) => None,
            Some(Field::Str(s)) if s.trim().is_empty() => None,
            Some(Field::Str(s)) => {
                let s = s.trim();
                if let Some(p) = crate::names::problem(s) {
                    return Err(at("label", p));
                }
                Some(s.to_string())
            }
            Some(other) => {
                return Err(at(
                    "label",
                    format!("expected a string, found {}", shown(other)),
                ))
            }
        };
        for (k, (i, _, col)) in layout.channels.iter().enumerate() {
            let b = flag(*i, col.as_str())?;
            c.channels[k].push(b);
        }
        c.rows.push(n);
        c.t.push(tv);
        c.event.push(ev);
        c.xyz.push(p);
        c.labels.push(lab);
    }
    if recs.is_empty() {
        return Err(Error::input(path, "no rows: expected at least one sample"));
    }
    recs.into_iter()
        .map(|c| {
            let refs: Vec<Option<&str>> = c.labels.iter().map(|l| l.as_deref()).collect();
            let chans = layout
                .channels
                .iter()
                .zip(c.channels)
                .map(|((_, name, _), bits)| Channel {
                    name: name.clone(),
                    bits,
                })
                .collect();
            // Every row was checked above, so this only restates what holds.
            let rec = Recording::new(c.t, c.event, c.xyz, &refs)
                .and_then(|r| r.with_channels(chans))
                .map_err(|e| Error::input(path, format!("recording {}: {e}", excerpt(&c.name))))?;
            Ok((c.name, rec))
        })
        .collect()
}

/// A numeric cell as f64: every integer and floating-point physical type; `None` otherwise
/// (null, strings, dates: `t` is seconds, so a timestamp column is refused, not guessed at).
fn number(f: &Field) -> Option<f64> {
    Some(match *f {
        Field::Byte(v) => v as f64,
        Field::Short(v) => v as f64,
        Field::Int(v) => v as f64,
        Field::Long(v) => v as f64,
        Field::UByte(v) => v as f64,
        Field::UShort(v) => v as f64,
        Field::UInt(v) => v as f64,
        Field::ULong(v) => v as f64,
        Field::Float16(v) => f64::from(v),
        Field::Float(v) => v as f64,
        Field::Double(v) => v,
        _ => return None,
    })
}

/// A flag cell: a boolean, or an integer 0 or 1.
fn flag_of(f: &Field) -> Option<bool> {
    match *f {
        Field::Bool(b) => Some(b),
        _ => match number(f) {
            Some(v) if v == 0.0 && !matches!(f, Field::Float(_) | Field::Double(_)) => Some(false),
            Some(v) if v == 1.0 && !matches!(f, Field::Float(_) | Field::Double(_)) => Some(true),
            _ => None,
        },
    }
}

/// A cell for an error message: its type and a short excerpt of its value.
fn shown(f: &Field) -> String {
    match f {
        Field::Null => "null".to_string(),
        Field::Str(s) => format!("the string {}", excerpt(s)),
        Field::Double(v) => format!("the floating-point value {v}"),
        Field::Float(v) => format!("the floating-point value {v}"),
        other => excerpt(&other.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
    use parquet::file::properties::WriterProperties;
    use parquet::file::writer::SerializedFileWriter;
    use parquet::schema::parser::parse_message_type;

    /// Columns of a test file: (name, values) of one physical type each.
    enum Col<'a> {
        F64(&'a str, Vec<f64>),
        I64(&'a str, Vec<i64>),
        Bool(&'a str, Vec<bool>),
        /// Optional strings (nulls where `None`).
        Str(&'a str, Vec<Option<&'a str>>),
    }

    fn write(path: &Path, cols: &[Col]) {
        let fields: Vec<String> = cols
            .iter()
            .map(|c| match c {
                Col::F64(n, _) => format!("required double {n};"),
                Col::I64(n, _) => format!("required int64 {n};"),
                Col::Bool(n, _) => format!("required boolean {n};"),
                Col::Str(n, _) => format!("optional binary {n} (UTF8);"),
            })
            .collect();
        let schema = Arc::new(
            parse_message_type(&format!("message schema {{ {} }}", fields.join(" "))).unwrap(),
        );
        let file = std::fs::File::create(path).unwrap();
        let props = Arc::new(WriterProperties::builder().build());
        let mut w = SerializedFileWriter::new(file, schema, props).unwrap();
        let mut rg = w.next_row_group().unwrap();
        for c in cols {
            let mut cw = rg.next_column().unwrap().unwrap();
            match c {
                Col::F64(_, v) => {
                    cw.typed::<DoubleType>().write_batch(v, None, None).unwrap();
                }
                Col::I64(_, v) => {
                    cw.typed::<Int64Type>().write_batch(v, None, None).unwrap();
                }
                Col::Bool(_, v) => {
                    cw.typed::<BoolType>().write_batch(v, None, None).unwrap();
                }
                Col::Str(_, v) => {
                    let vals: Vec<ByteArray> =
                        v.iter().flatten().map(|s| ByteArray::from(*s)).collect();
                    let def: Vec<i16> = v.iter().map(|s| s.is_some() as i16).collect();
                    cw.typed::<ByteArrayType>()
                        .write_batch(&vals, Some(&def), None)
                        .unwrap();
                }
            }
            cw.close().unwrap();
        }
        rg.close().unwrap();
        w.close().unwrap();
    }

    fn csv_of(rec: &Recording) -> String {
        rec.to_csv()
    }

    #[test]
    fn one_recording_per_file_matches_the_same_csv() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("rec_7.parquet");
        write(
            &p,
            &[
                Col::F64("t", vec![0.0, 0.1, 0.2]),
                Col::I64("event", vec![0, 1, 0]),
                Col::Bool("event:cup", vec![false, true, false]),
                Col::F64("x", vec![1.0, 2.0, 3.0]),
                Col::F64("y", vec![0.5, 0.5, 0.5]),
                Col::F64("z", vec![-1.0, 0.0, 1.0]),
                Col::Str("label", vec![Some("grasp"), None, Some("")]),
                Col::Str("other", vec![None, None, None]),
            ],
        );
        let all = load_all(&p).unwrap();
        assert_eq!(all.len(), 1);
        assert_eq!(all[0].0, "rec_7");
        let csv = "t,event,event:cup,x,y,z,label\n0,0,0,1,0.5,-1,grasp\n0.1,1,1,2,0.5,0,\n0.2,0,0,3,0.5,1,\n";
        let want = Recording::parse(csv.as_bytes(), Path::new("r.csv")).unwrap();
        assert_eq!(all[0].1, want);
        assert_eq!(csv_of(&load_one(&p).unwrap()), csv_of(&want));
        // Recording::load dispatches on the extension.
        assert_eq!(Recording::load(&p).unwrap(), want);
    }

    #[test]
    fn a_long_table_splits_on_the_recording_column() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("all.parquet");
        write(
            &p,
            &[
                Col::Str(
                    "recording",
                    vec![Some("a"), Some("b"), Some("a"), Some("b")],
                ),
                Col::F64("t", vec![0.0, 5.0, 0.1, 5.1]),
                Col::Bool("event", vec![true, false, false, true]),
                Col::F64("x", vec![1.0, 2.0, 3.0, 4.0]),
                Col::F64("y", vec![0.0; 4]),
                Col::F64("z", vec![0.0; 4]),
            ],
        );
        let all = load_all(&p).unwrap();
        let names: Vec<&str> = all.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["a", "b"]);
        assert_eq!(all[0].1.t, vec![0.0, 0.1]);
        assert_eq!(all[1].1.event, vec![false, true]);
        assert_eq!(all[1].1.xyz[1], [4.0, 0.0, 0.0]);
        let e = load_one(&p).unwrap_err().to_string();
        assert!(
            e.contains("field `recording`") && e.contains("holds 2 recordings"),
            "{e}"
        );
    }

    #[test]
    fn defects_name_the_file_the_column_and_the_row() {
        let dir = tempfile::tempdir().unwrap();
        let base = |t: Vec<f64>, ev: Vec<i64>, x: Vec<f64>| {
            vec![
                Col::F64("t", t),
                Col::I64("event", ev),
                Col::F64("x", x),
                Col::F64("y", vec![0.0; 3]),
                Col::F64("z", vec![0.0; 3]),
            ]
        };
        let case = |name: &str, cols: Vec<Col>| {
            let p = dir.path().join(name);
            write(&p, &cols);
            load_all(&p).unwrap_err().to_string()
        };
        let e = case(
            "a.parquet",
            base(vec![0.0, 0.1, 0.1], vec![0, 0, 0], vec![0.0; 3]),
        );
        assert!(
            e.contains("a.parquet, field `t`: row 3: time must be strictly increasing"),
            "{e}"
        );
        let e = case(
            "b.parquet",
            base(vec![0.0, 0.1, 0.2], vec![0, 2, 0], vec![0.0; 3]),
        );
        assert!(
            e.contains("b.parquet, field `event`: row 2: expected 0 or 1"),
            "{e}"
        );
        let e = case(
            "c.parquet",
            base(vec![0.0, 0.1, 0.2], vec![0; 3], vec![0.0, f64::NAN, 0.0]),
        );
        assert!(e.contains("c.parquet, field `x`: row 2: not finite"), "{e}");
        let e = case(
            "d.parquet",
            base(vec![0.0, 0.1, 0.2], vec![0; 3], vec![0.0, 0.0, 2e6]),
        );
        assert!(e.contains("field `x`: row 3: coordinate"), "{e}");
        let mut cols = base(vec![0.0, 0.1, 0.2], vec![0; 3], vec![0.0; 3]);
        cols.remove(2);
        let e = case("e.parquet", cols);
        assert!(
            e.contains("e.parquet, field `x`: required column missing"),
            "{e}"
        );
        let mut cols = base(vec![0.0, 0.1, 0.2], vec![0; 3], vec![0.0; 3]);
        cols.push(Col::Str("label", vec![Some("ok"), Some("../../x"), None]));
        let e = case("f.parquet", cols);
        assert!(e.contains("f.parquet, field `label`: row 2: name"), "{e}");
        let mut cols = base(vec![0.0, 0.1, 0.2], vec![0; 3], vec![0.0; 3]);
        cols.push(Col::Str("recording", vec![Some("a"), None, Some("a")]));
        let e = case("g.parquet", cols);
        assert!(
            e.contains("field `recording`: row 2: expected a recording name, found null"),
            "{e}"
        );
        // Not Parquet at all, and an empty file: refused, never a panic.
        let p = dir.path().join("h.parquet");
        std::fs::write(&p, b"t,event,x,y,z\n0,0,0,0,0\n").unwrap();
        let e = load_all(&p).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!("{}: not a readable Parquet file", p.display())),
            "{e}"
        );
        std::fs::write(&p, b"").unwrap();
        assert!(load_all(&p).is_err());
    }

    #[test]
    fn truncated_and_corrupted_files_are_refused_without_a_panic() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("ok.parquet");
        write(
            &p,
            &[
                Col::F64("t", (0..200).map(|k| k as f64 * 0.1).collect()),
                Col::I64("event", vec![0; 200]),
                Col::F64("x", vec![0.0; 200]),
                Col::F64("y", vec![0.0; 200]),
                Col::F64("z", vec![0.0; 200]),
            ],
        );
        let bytes = std::fs::read(&p).unwrap();
        let q = dir.path().join("bad.parquet");
        // Cut anywhere, or one byte flipped in each stretch of the file: an error or (where
        // the flip hits a value) a recording, never a panic out of `load_all`.
        for cut in (0..bytes.len()).step_by(7) {
            std::fs::write(&q, &bytes[..cut]).unwrap();
            let _ = load_all(&q);
        }
        for at in (0..bytes.len()).step_by(3) {
            let mut b = bytes.clone();
            b[at] ^= 0x5a;
            std::fs::write(&q, &b).unwrap();
            let _ = load_all(&q);
        }
    }
}
