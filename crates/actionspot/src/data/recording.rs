//! The recording format: one CSV file per observation (docs/data-format.md "Data contract").
//!
//! Columns, in any order, one header row: `t` (seconds, strictly increasing, finite), `event`
//! (0 or 1), `x`, `y`, `z` (hand position, finite), optional `label` (ground-truth action, empty
//! = none), optional event channels `event:<name>` (0 or 1 each, at most
//! [`MAX_CHANNELS`]; see `data::channels`). Other columns
//! are ignored. Every defect is reported with file, line and field.

use crate::data::channels::{self, Channel, COLUMN_PREFIX, MAX_CHANNELS};
use crate::error::{excerpt, Error, Result};
use std::collections::HashMap;
use std::path::Path;

/// Refuse files larger than this before reading them (a 10-hour 30 Hz recording is ~60 MB).
pub const MAX_RECORDING_BYTES: u64 = 1 << 30;

/// Longest line of a recording (a row is six short fields): a stream without line breaks,
/// such as /dev/zero, is refused after this many bytes instead of after the file limit.
pub const MAX_LINE_BYTES: usize = 64 << 10;

/// Largest accepted coordinate magnitude (a kilometre in millimetres). Bounding the input keeps
/// every PHMM and DTW sum finite: a finite 1e308 would overflow to inf and NaN in scoring.
pub const MAX_ABS_COORD: f64 = 1e6;

const NO_LABEL: u32 = u32::MAX;

/// One observation: per-sample time, semantic-event flag, hand position and optional label.
#[derive(Clone, Debug)]
pub struct Recording {
    /// Time of each sample in seconds: finite and strictly increasing.
    pub t: Vec<f64>,
    /// Whether a semantic event (any object) was recorded at each sample: the stream the PSM
    /// bins into phase intervals (the paper's Eqs. 8 and 14).
    pub event: Vec<bool>,
    /// Hand position of each sample (metres in the shipped data), each coordinate within
    /// [`MAX_ABS_COORD`]: the PHMM's observation (Section 2.4).
    pub xyz: Vec<[f64; 3]>,
    /// Index into `label_names` per sample, `NO_LABEL` where unlabelled.
    label: Vec<u32>,
    label_names: Vec<String>,
    /// `label_names` inverted, so interning is linear in the number of samples.
    label_ids: HashMap<String, u32>,
    /// Per-object event channels (empty: the recording has only `event`).
    channels: Vec<Channel>,
}

impl PartialEq for Recording {
    fn eq(&self, o: &Self) -> bool {
        // `label_ids` is derived from `label_names`.
        self.t == o.t
            && self.event == o.event
            && self.xyz == o.xyz
            && self.label == o.label
            && self.label_names == o.label_names
            && self.channels == o.channels
    }
}

/// A maximal run of one label: samples `start..=end`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Run {
    /// First sample of the run.
    pub start: usize,
    /// Last sample of the run (inclusive, `>= start`).
    pub end: usize,
}

impl Run {
    /// Samples in the run (at least 1: `end` is inclusive).
    pub fn len(&self) -> usize {
        self.end - self.start + 1
    }
    /// Always false: a run holds at least one sample (for `len` without a clippy warning).
    pub fn is_empty(&self) -> bool {
        false
    }
}

impl Recording {
    /// Build from in-memory columns (numpy arrays, a ROS bag, a simulator): the same contract as
    /// the CSV file, checked. `labels` holds one entry per sample (`None` = unlabelled) or is
    /// empty for an unlabelled recording. A defect is [`Error::Invalid`] naming the field and
    /// the sample, never a panic.
    pub fn new(
        t: Vec<f64>,
        event: Vec<bool>,
        xyz: Vec<[f64; 3]>,
        labels: &[Option<&str>],
    ) -> Result<Self> {
        let n = t.len();
        let same = |field: &'static str, len: usize| {
            if len == n {
                Ok(())
            } else {
                Err(Error::invalid(
                    field,
                    format!("has {len} samples, `t` has {n}"),
                ))
            }
        };
        same("events", event.len())?;
        same("xyz", xyz.len())?;
        if !labels.is_empty() {
            same("labels", labels.len())?;
        }
        for (k, &tv) in t.iter().enumerate() {
            if !tv.is_finite() {
                return Err(Error::invalid(
                    "t",
                    format!("sample {k}: not finite ({tv})"),
                ));
            }
            if k > 0 && tv <= t[k - 1] {
                return Err(Error::invalid(
                    "t",
                    format!(
                        "sample {k}: time must be strictly increasing: {tv} after {}",
                        t[k - 1]
                    ),
                ));
            }
        }
        if let Some(k) = xyz.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
            return Err(Error::invalid(
                "xyz",
                format!("sample {k}: not finite ({:?})", xyz[k]),
            ));
        }
        if let Some(k) = xyz
            .iter()
            .position(|p| p.iter().any(|v| v.abs() > MAX_ABS_COORD))
        {
            return Err(Error::invalid(
                "xyz",
                format!("sample {k}: a coordinate is outside +-{MAX_ABS_COORD:e}"),
            ));
        }
        // Labels become action names, and so file names.
        for (k, l) in labels.iter().enumerate() {
            if let Some(p) = l.and_then(crate::names::problem) {
                return Err(Error::invalid("labels", format!("sample {k}: {p}")));
            }
        }
        let mut rec = Recording {
            t,
            event,
            xyz,
            label: Vec::with_capacity(labels.len()),
            label_names: Vec::new(),
            label_ids: HashMap::new(),
            channels: Vec::new(),
        };
        for l in labels {
            let id = rec.intern(*l);
            rec.label.push(id);
        }
        if labels.is_empty() {
            rec.label = vec![NO_LABEL; n];
        }
        Ok(rec)
    }

    fn intern(&mut self, label: Option<&str>) -> u32 {
        match label {
            None => NO_LABEL,
            Some(name) => match self.label_ids.get(name) {
                Some(&i) => i,
                None => {
                    let id = self.label_names.len() as u32;
                    self.label_names.push(name.to_string());
                    self.label_ids.insert(name.to_string(), id);
                    id
                }
            },
        }
    }

    /// The same recording with per-object event channels (replacing any it had), checked like
    /// the CSV columns: at most `MAX_CHANNELS`, valid distinct names, one flag per sample.
    pub fn with_channels(mut self, channels: Vec<Channel>) -> Result<Self> {
        channels::check(&channels, self.len())?;
        self.channels = channels;
        Ok(self)
    }

    /// The event channels, in column order (empty when the recording has only `event`).
    pub fn channels(&self) -> &[Channel] {
        &self.channels
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether the recording has no samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Ground-truth label of sample `k`, `None` where unlabelled. Panics if `k` is out of range.
    pub fn label(&self, k: usize) -> Option<&str> {
        match self.label[k] {
            NO_LABEL => None,
            i => Some(&self.label_names[i as usize]),
        }
    }

    /// Distinct label values in order of first appearance.
    pub fn label_names(&self) -> &[String] {
        &self.label_names
    }

    /// Whether any sample carries a label column value.
    pub fn has_labels(&self) -> bool {
        !self.label_names.is_empty()
    }

    /// Maximal runs of `name`, in time order: the action's occurrences (its training examples).
    pub fn runs_of(&self, name: &str) -> Vec<Run> {
        let Some(&id) = self.label_ids.get(name) else {
            return Vec::new();
        };
        let mut runs = Vec::new();
        let mut k = 0;
        while k < self.label.len() {
            if self.label[k] == id {
                let start = k;
                while k + 1 < self.label.len() && self.label[k + 1] == id {
                    k += 1;
                }
                runs.push(Run { start, end: k });
            }
            k += 1;
        }
        runs
    }

    /// Per-sample truth mask for one action (used by the evaluation).
    pub fn mask_of(&self, name: &str) -> Vec<bool> {
        let id = self.label_ids.get(name).copied();
        self.label.iter().map(|&l| id == Some(l)).collect()
    }

    /// Time-step regularity: the number of steps that differ from the median step by more than
    /// 50%, and the median. The data contract asks for a warning (not an error) when non-zero.
    pub fn irregular_steps(&self) -> (usize, f64) {
        if self.t.len() < 3 {
            return (0, 0.0);
        }
        let mut dt: Vec<f64> = self.t.windows(2).map(|w| w[1] - w[0]).collect();
        let mut sorted = dt.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        dt.retain(|d| (d - median).abs() > 0.5 * median);
        (dt.len(), median)
    }

    /// Parse CSV bytes; `path` is only used in error messages.
    pub fn parse(bytes: &[u8], path: &Path) -> Result<Recording> {
        let text = std::str::from_utf8(bytes).map_err(|e| {
            let line = bytes[..e.valid_up_to()]
                .iter()
                .filter(|&&b| b == b'\n')
                .count()
                + 1;
            Error::at(path, Some(line as u64), None, "not valid UTF-8")
        })?;
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(false)
            .from_reader(text.as_bytes());
        let headers = rdr
            .headers()
            .map_err(|e| csv_error(path, &e))?
            .iter()
            .map(|h| h.trim().to_string())
            .collect::<Vec<_>>();
        if headers.iter().all(|h| h.is_empty()) {
            return Err(Error::at(
                path,
                Some(1),
                None,
                "empty file: expected a header row",
            ));
        }
        let col = |name: &str| -> Result<usize> {
            let hits: Vec<usize> = (0..headers.len()).filter(|&i| headers[i] == name).collect();
            match hits.len() {
                1 => Ok(hits[0]),
                0 => Err(Error::at(
                    path,
                    Some(1),
                    Some(name),
                    format!(
                        "required column missing (header has: {})",
                        excerpt(&headers.join(","))
                    ),
                )),
                _ => Err(Error::at(
                    path,
                    Some(1),
                    Some(name),
                    "column appears more than once",
                )),
            }
        };
        let (ct, ce, cx, cy, cz) = (col("t")?, col("event")?, col("x")?, col("y")?, col("z")?);
        let cl = match col("label") {
            Ok(i) => Some(i),
            Err(_) if !headers.iter().any(|h| h == "label") => None,
            Err(e) => return Err(e),
        };
        let chan_cols = channel_columns(&headers, path)?;
        let mut chan_bits: Vec<Vec<bool>> = vec![Vec::new(); chan_cols.len()];

        let mut t = Vec::new();
        let mut event = Vec::new();
        let mut xyz = Vec::new();
        let mut labels: Vec<Option<String>> = Vec::new();
        let mut record = csv::StringRecord::new();
        loop {
            match rdr.read_record(&mut record) {
                Ok(false) => break,
                Ok(true) => {}
                Err(e) => return Err(csv_error(path, &e)),
            }
            let line = record.position().map(|p| p.line()).unwrap_or(0);
            let get = |i: usize| record.get(i).unwrap_or("").trim();
            let num = |i: usize, name: &str| -> Result<f64> {
                let s = get(i);
                let v: f64 = s.parse().map_err(|_| {
                    Error::at(
                        path,
                        Some(line),
                        Some(name),
                        format!("not a number: {}", excerpt(s)),
                    )
                })?;
                if !v.is_finite() {
                    return Err(Error::at(
                        path,
                        Some(line),
                        Some(name),
                        format!("not finite: {}", excerpt(s)),
                    ));
                }
                if name != "t" && v.abs() > MAX_ABS_COORD {
                    return Err(Error::at(
                        path,
                        Some(line),
                        Some(name),
                        format!("coordinate {v:e} is outside +-{MAX_ABS_COORD:e}"),
                    ));
                }
                Ok(v)
            };
            let tv = num(ct, "t")?;
            if let Some(&prev) = t.last() {
                if tv <= prev {
                    return Err(Error::at(
                        path,
                        Some(line),
                        Some("t"),
                        format!("time must be strictly increasing: {tv} after {prev}"),
                    ));
                }
            }
            let flag = |i: usize, field: &str| match get(i) {
                "0" => Ok(false),
                "1" => Ok(true),
                s => Err(Error::at(
                    path,
                    Some(line),
                    Some(field),
                    format!("expected 0 or 1, found {}", excerpt(s)),
                )),
            };
            let ev = flag(ce, "event")?;
            for ((i, _), bits) in chan_cols.iter().zip(&mut chan_bits) {
                bits.push(flag(*i, &headers[*i])?);
            }
            let p = [num(cx, "x")?, num(cy, "y")?, num(cz, "z")?];
            let label = cl.map(get).filter(|s| !s.is_empty()).map(str::to_string);
            // A label becomes an action name and so a file name (`<task>/<action>.json`).
            if let Some(problem) = label.as_deref().and_then(crate::names::problem) {
                return Err(Error::at(path, Some(line), Some("label"), problem));
            }
            t.push(tv);
            event.push(ev);
            xyz.push(p);
            labels.push(label);
        }
        let refs: Vec<Option<&str>> = labels.iter().map(|l| l.as_deref()).collect();
        let chans = chan_cols
            .into_iter()
            .zip(chan_bits)
            .map(|((_, name), bits)| Channel { name, bits })
            .collect();
        // The rows were checked one by one above, so this only restates what holds.
        Recording::new(t, event, xyz, &refs)
            .and_then(|r| r.with_channels(chans))
            .map_err(|e| Error::input(path, e.to_string()))
    }

    /// CSV text in the canonical column order `t,event,x,y,z,label`, with the event channels
    /// (in their order) after `event`. Floats use Rust's shortest round-trip form, so writing
    /// is deterministic and loading gives the same values back.
    pub fn to_csv(&self) -> String {
        use std::fmt::Write;
        let mut out = String::with_capacity(self.len() * (48 + 2 * self.channels.len()) + 32);
        out.push_str("t,event");
        for c in &self.channels {
            let _ = write!(out, ",{COLUMN_PREFIX}{}", c.name);
        }
        out.push_str(",x,y,z,label\n");
        for k in 0..self.len() {
            let [x, y, z] = self.xyz[k];
            let _ = write!(out, "{},{}", self.t[k], self.event[k] as u8);
            for c in &self.channels {
                out.push_str(if c.bits[k] { ",1" } else { ",0" });
            }
            let _ = writeln!(
                out,
                ",{},{},{},{}",
                x,
                y,
                z,
                csv_field(self.label(k).unwrap_or(""))
            );
        }
        out
    }
}

/// Whether `path` names a Parquet recording (`.parquet`, any case), with or without the
/// feature that reads it.
pub fn has_parquet_extension(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("parquet"))
}

/// The `event:<name>` columns of a header: (column, channel name) in header order; a bad name,
/// a repeated column or more than `MAX_CHANNELS` is an error on line 1 naming the column.
fn channel_columns(headers: &[String], path: &Path) -> Result<Vec<(usize, String)>> {
    let mut out: Vec<(usize, String)> = Vec::new();
    for (i, h) in headers.iter().enumerate() {
        let Some(name) = h.strip_prefix(COLUMN_PREFIX) else {
            continue;
        };
        let fail = |msg: String| Err(Error::at(path, Some(1), Some(h.as_str()), msg));
        if let Some(p) = channels::name_problem(name) {
            return fail(p);
        }
        if out.iter().any(|(_, n)| n == name) {
            return fail("column appears more than once".into());
        }
        if out.len() == MAX_CHANNELS {
            return fail(format!(
                "more than {MAX_CHANNELS} event channels (`{COLUMN_PREFIX}...` columns)"
            ));
        }
        out.push((i, name.to_string()));
    }
    Ok(out)
}

/// A label as one CSV field: quoted (with `"` doubled) when it holds a separator, a quote or a
/// line break, so labels read from a quoted CSV field are written back readable.
fn csv_field(s: &str) -> std::borrow::Cow<'_, str> {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\"")).into()
    } else {
        s.into()
    }
}

fn csv_error(path: &Path, e: &csv::Error) -> Error {
    let line = e.position().map(|p| p.line());
    let msg = match e.kind() {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => format!("row has {len} fields, the header has {expected_len}"),
        csv::ErrorKind::Utf8 { .. } => "not valid UTF-8".to_string(),
        _ => e.to_string(),
    };
    Error::at(path, line, None, msg)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<Recording> {
        Recording::parse(s.as_bytes(), Path::new("r.csv"))
    }

    #[test]
    fn from_arrays_refuses_defects_naming_the_field() {
        let ok = Recording::new(vec![0.0, 0.1], vec![false, true], vec![[0.0; 3]; 2], &[]).unwrap();
        assert!(!ok.has_labels());
        assert_eq!(ok.mask_of("a"), vec![false, false]);
        let err = |t: Vec<f64>, e: Vec<bool>, x: Vec<[f64; 3]>, l: &[Option<&str>]| {
            Recording::new(t, e, x, l).unwrap_err().to_string()
        };
        assert_eq!(
            err(vec![0.0, 0.1], vec![false], vec![[0.0; 3]; 2], &[]),
            "`events` has 1 samples, `t` has 2"
        );
        assert_eq!(
            err(vec![0.0], vec![false], vec![[0.0; 3]], &[None, None]),
            "`labels` has 2 samples, `t` has 1"
        );
        assert_eq!(
            err(vec![0.0, 0.0], vec![false; 2], vec![[0.0; 3]; 2], &[]),
            "`t` sample 1: time must be strictly increasing: 0 after 0"
        );
        assert_eq!(
            err(
                vec![0.0, 1.0],
                vec![false; 2],
                vec![[0.0, f64::NAN, 0.0]; 2],
                &[]
            ),
            "`xyz` sample 0: not finite ([0.0, NaN, 0.0])"
        );
        let labelled = Recording::new(
            vec![0.0, 1.0, 2.0],
            vec![false; 3],
            vec![[0.0; 3]; 3],
            &[Some("a"), Some("a"), None],
        )
        .unwrap();
        assert_eq!(labelled.runs_of("a"), vec![Run { start: 0, end: 1 }]);
    }

    #[test]
    fn columns_in_any_order_and_extra_columns_ignored() {
        let r = parse("z,foo,label,x,event,y,t\n3,a,grasp,1,1,2,0.0\n6,b,,4,0,5,0.5\n").unwrap();
        assert_eq!(r.len(), 2);
        assert_eq!(r.xyz[0], [1.0, 2.0, 3.0]);
        assert_eq!(r.xyz[1], [4.0, 5.0, 6.0]);
        assert_eq!(r.event, vec![true, false]);
        assert_eq!(r.label(0), Some("grasp"));
        assert_eq!(r.label(1), None);
    }

    #[test]
    fn errors_name_line_and_field() {
        let e = parse("t,event,x,y,z\n0,0,1,1,1\n0.1,2,1,1,1\n")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "r.csv: line 3, field `event`: expected 0 or 1, found \"2\""
        );
        let e = parse("t,event,x,y,z\n0,0,1,1,1\n0,0,1,1,1\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("r.csv: line 3, field `t`: time must be strictly increasing"),
            "{e}"
        );
        let e = parse("t,event,x,y,z\n0,0,1,nan,1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2, field `y`: not finite"), "{e}");
        let e = parse("t,event,x,y\n0,0,1,1\n").unwrap_err().to_string();
        assert!(
            e.contains("line 1, field `z`: required column missing"),
            "{e}"
        );
        let e = parse("t,event,x,y,z\n0,0,1,1\n").unwrap_err().to_string();
        assert!(e.contains("line 2: row has 4 fields"), "{e}");
        let e = parse("t,event,x,y,z\n0,0,1,abc,1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("field `y`: not a number: \"abc\""), "{e}");
        assert!(parse("").is_err());
    }

    #[test]
    fn runs_are_maximal_and_csv_round_trips() {
        let r = parse(
            "t,event,x,y,z,label\n0,0,0,0,0,a\n1,1,0,0,0,a\n2,0,0,0,0,\n3,0,0,0,0,a\n4,0,0.1,0,0,b\n",
        )
        .unwrap();
        assert_eq!(
            r.runs_of("a"),
            vec![Run { start: 0, end: 1 }, Run { start: 3, end: 3 }]
        );
        assert_eq!(r.runs_of("b"), vec![Run { start: 4, end: 4 }]);
        assert!(r.runs_of("c").is_empty());
        let back = parse(&r.to_csv()).unwrap();
        assert_eq!(back, r);
    }

    #[test]
    fn channels_round_trip_byte_for_byte() {
        let text = "t,event,event:cup,event:bowl,x,y,z,label\n0,1,1,0,0.5,0,0,a\n0.1,0,0,0,1,2,3,\n0.2,1,0,1,0,0,0,b\n";
        let r = parse(text).unwrap();
        let names: Vec<&str> = r.channels().iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["cup", "bowl"]);
        assert_eq!(r.channels()[1].bits, [false, false, true]);
        assert_eq!(r.to_csv(), text);
        assert_eq!(parse(&r.to_csv()).unwrap(), r);
        // Any column order reads the same channels; without channels the format is unchanged.
        let shuffled = parse("event:bowl,x,t,y,event,z,event:cup\n0,0.5,0,0,1,0,1\n0,1,0.1,2,0,3,0\n1,0,0.2,0,1,0,0\n").unwrap();
        assert_eq!(shuffled.channels()[0].name, "bowl");
        assert_eq!(shuffled.channels()[0].bits, r.channels()[1].bits);
        let plain = parse("t,event,x,y,z\n0,1,0,0,0\n").unwrap();
        assert!(plain.channels().is_empty());
        assert_eq!(plain.to_csv(), "t,event,x,y,z,label\n0,1,0,0,0,\n");
    }

    #[test]
    fn hostile_channel_columns_name_line_and_field() {
        let e = |s: &str| parse(s).unwrap_err().to_string();
        assert_eq!(
            e("t,event,event:cup,x,y,z\n0,0,1,0,0,0\n1,0,yes,0,0,0\n"),
            "r.csv: line 3, field `event:cup`: expected 0 or 1, found \"yes\""
        );
        assert_eq!(
            e("t,event,event:cup,x,y,z,event:cup\n0,0,1,0,0,0,1\n"),
            "r.csv: line 1, field `event:cup`: column appears more than once"
        );
        assert!(e("t,event,event:,x,y,z\n0,0,1,0,0,0\n")
            .starts_with("r.csv: line 1, field `event:`: a name must not be empty"));
        let many: String = (0..=MAX_CHANNELS).map(|i| format!(",event:c{i}")).collect();
        let row: String = (0..=MAX_CHANNELS).map(|_| ",0").collect();
        assert_eq!(
            e(&format!("t,event,x,y,z{many}\n0,0,0,0,0{row}\n")),
            "r.csv: line 1, field `event:c32`: more than 32 event channels (`event:...` columns)"
        );
        let err = Recording::new(vec![0.0], vec![false], vec![[0.0; 3]], &[])
            .unwrap()
            .with_channels(vec![Channel {
                name: "cup".into(),
                bits: vec![true, false],
            }])
            .unwrap_err();
        assert_eq!(
            err.to_string(),
            "`channels` channel \"cup\" has 2 samples, `t` has 1"
        );
    }

    #[test]
    fn irregular_steps_are_counted() {
        let r = parse("t,event,x,y,z\n0,0,0,0,0\n1,0,0,0,0\n2,0,0,0,0\n4,0,0,0,0\n5,0,0,0,0\n")
            .unwrap();
        assert_eq!(r.irregular_steps(), (1, 1.0));
    }
}
