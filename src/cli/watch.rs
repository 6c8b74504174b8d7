//! `watch`: live extraction (`extract::live`) from CSV rows on stdin or a file still being
//! written, one JSON line per detection the moment it is final. Stream anomalies and their
//! answers (docs/live.md):
//!
//! - a repeated timestamp, or one going backwards: the row is skipped with a warning naming
//!   the line (the recording contract wants strictly increasing times);
//! - a gap (a step over `GAP_WARN_S`): kept, with a warning; the samples either side are
//!   consecutive for the models, as they are offline;
//! - a last line without its newline (a writer cut off): skipped with a warning; with
//!   `--follow` it is waited for;
//! - a header again, or any malformed row: an error naming the line and field, exit 2, after
//!   everything already final was written (nothing final is lost; the stream is not finished,
//!   since its end is unknown).

use super::*;
use actionspot::extract::live::{Final, LiveExtractor};
use actionspot::extract::{Detection, Extractor};
use serde_json::json;
use std::io::Read;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

// The arguments of `watch`; the command's doc comment (its `--help`) is on `Command`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A models directory (or one model file).
    #[arg(long)]
    pub models: PathBuf,
    /// The recording being written (`-` or nothing: stdin).
    pub input: Option<PathBuf>,
    /// Every non-overlapping occurrence above each model's threshold (the default).
    #[arg(long, conflicts_with_all = ["task", "open", "decode"])]
    pub all: bool,
    /// Decode the stream as task TASK's actions in their trained order.
    #[arg(long, conflicts_with_all = ["open", "decode"])]
    pub task: Option<String>,
    /// Open world: verifier and competition across models.
    #[arg(long, conflicts_with = "decode")]
    pub open: bool,
    /// Joint decoding with every loaded model.
    #[arg(long)]
    pub decode: bool,
    /// The method by name: all, decode (with --task), open, joint (`extract --method`);
    /// --all, --task, --open and --decode are its short forms.
    #[arg(long, value_name = "NAME", conflicts_with_all = ["all", "open", "decode"])]
    pub method: Option<String>,
    /// Keep reading the file as it grows, like `tail -f`.
    #[arg(long)]
    pub follow: bool,
    /// With --follow: end the stream after S seconds without a new row [default: never].
    #[arg(long, value_name = "S", requires = "follow")]
    pub idle: Option<f64>,
    /// Also write the current guess for what is not final yet, marked provisional.
    #[arg(long)]
    pub provisional: bool,
    /// Provisional guesses at most every S seconds of observation time.
    #[arg(
        long,
        value_name = "S",
        default_value_t = 1.0,
        requires = "provisional"
    )]
    pub every: f64,
    /// Seconds per sample of joint decoding's gap cost (the stream's own step is unknown
    /// until it ends; `extract --period` gives the same answer offline).
    #[arg(long, value_name = "S", default_value_t = 1.0 / 30.0)]
    pub period: f64,
    /// PSM proposals per block of 1,024 starts.
    #[arg(long = "psm-per-block", value_name = "K", default_value_t = actionspot::extract::pool::PSM_PER_BLOCK, value_parser = ranges::count::<1, { ranges::MAX_POOL }>)]
    pub psm_per_block: usize,
    #[command(flatten)]
    pub pool: PoolArgs,
    /// Compute backend: auto = a hardware GPU if there is one, else the CPU.
    #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
    pub backend: BackendKind,
}

/// `watch`: the arguments checked and turned into the library's types, then the command.
pub fn run(args: Args, backend: &dyn actionspot::backend::Backend) -> Result<()> {
    let Args {
        models,
        input,
        task,
        open,
        decode,
        method,
        follow,
        idle,
        provisional,
        every,
        period,
        psm_per_block,
        pool,
        ..
    } = args;
    let method = match task {
        task if method.is_some() => {
            extract::method_named(method.as_deref().unwrap_or_default(), None, None, task)?
        }
        _ if open => Method::Open,
        _ if decode => Method::Joint,
        Some(task) => Method::Decode { task },
        None => Method::All,
    };
    for (flag, v) in [("--every", Some(every)), ("--idle", idle)] {
        if let Some(v) = v.filter(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(Error::usage(format!("{flag} must be positive, found {v}")));
        }
    }
    cmd_watch(
        backend,
        &models,
        input.as_deref(),
        method,
        &pool,
        &WatchArgs {
            follow,
            provisional: provisional.then_some(every),
            idle,
            period,
            psm_per_block,
        },
    )
}

/// A step above this many seconds is reported as a gap.
pub const GAP_WARN_S: f64 = 1.0;

/// What `watch` was asked.
pub struct WatchArgs {
    pub follow: bool,
    /// Emit the current guess at most every this many seconds of observation time.
    pub provisional: Option<f64>,
    /// End a followed file after this many seconds without a new row.
    pub idle: Option<f64>,
    pub period: f64,
    pub psm_per_block: usize,
}

/// The columns a row needs, by position.
#[derive(Debug)]
struct Columns {
    t: usize,
    event: usize,
    x: usize,
    y: usize,
    z: usize,
    width: usize,
    header: String,
}

fn columns(line: &str, path: &Path) -> Result<Columns> {
    let names: Vec<&str> = line.split(',').map(str::trim).collect();
    let col = |name: &str| -> Result<usize> {
        let hits: Vec<usize> = (0..names.len()).filter(|&i| names[i] == name).collect();
        match hits[..] {
            [i] => Ok(i),
            [] => Err(Error::at(
                path,
                Some(1),
                Some(name),
                "required column missing from the header",
            )),
            _ => Err(Error::at(
                path,
                Some(1),
                Some(name),
                "column appears more than once",
            )),
        }
    };
    Ok(Columns {
        t: col("t")?,
        event: col("event")?,
        x: col("x")?,
        y: col("y")?,
        z: col("z")?,
        width: names.len(),
        header: names.join(","),
    })
}

/// One row: (t, event, xyz), or an error naming the line and field.
fn row(line: &str, c: &Columns, path: &Path, n: u64) -> Result<(f64, bool, [f64; 3])> {
    let fields: Vec<&str> = line.split(',').map(str::trim).collect();
    if fields.join(",") == c.header {
        return Err(Error::at(
            path,
            Some(n),
            None,
            "the header appears again mid-stream (a new recording?): start a new watch",
        ));
    }
    if fields.len() != c.width {
        return Err(Error::at(
            path,
            Some(n),
            None,
            format!("{} fields, the header has {}", fields.len(), c.width),
        ));
    }
    let num = |i: usize, name: &str| -> Result<f64> {
        let s = fields[i];
        let v: f64 = s
            .parse()
            .map_err(|_| Error::at(path, Some(n), Some(name), format!("not a number: {s:.40}")))?;
        if !v.is_finite() || (name != "t" && v.abs() > actionspot::data::recording::MAX_ABS_COORD) {
            return Err(Error::at(
                path,
                Some(n),
                Some(name),
                format!("out of range: {s:.40}"),
            ));
        }
        Ok(v)
    };
    let event = match fields[c.event] {
        "0" => false,
        "1" => true,
        s => {
            return Err(Error::at(
                path,
                Some(n),
                Some("event"),
                format!("expected 0 or 1, found {s:.40}"),
            ))
        }
    };
    Ok((
        num(c.t, "t")?,
        event,
        [num(c.x, "x")?, num(c.y, "y")?, num(c.z, "z")?],
    ))
}

/// Lines of stdin or of a file, following it as it grows (`--follow`). A line counts only
/// with its newline; what is left at the end is the truncated last line.
struct Lines {
    src: Box<dyn Read>,
    follow: bool,
    idle: Option<Duration>,
    buf: Vec<u8>,
    at: usize,
    eof: bool,
}

impl Lines {
    /// The next complete line, or None at the end (the truncated rest in `rest()`).
    fn next(&mut self, path: &Path) -> Result<Option<String>> {
        let mut waited = Instant::now();
        loop {
            if let Some(i) = self.buf[self.at..].iter().position(|&b| b == b'\n') {
                let line = std::str::from_utf8(&self.buf[self.at..self.at + i])
                    .map_err(|_| Error::input(path, "not valid UTF-8"))?
                    .trim_end_matches('\r')
                    .to_string();
                self.at += i + 1;
                if self.at > 1 << 16 {
                    self.buf.drain(..self.at);
                    self.at = 0;
                }
                return Ok(Some(line));
            }
            if self.buf.len() - self.at > actionspot::data::recording::MAX_LINE_BYTES {
                return Err(Error::input(path, "a line is longer than the line limit"));
            }
            if self.eof {
                return Ok(None);
            }
            let mut chunk = [0u8; 1 << 14];
            let k = self.src.read(&mut chunk).map_err(|e| Error::io(path, e))?;
            if k > 0 {
                self.buf.extend_from_slice(&chunk[..k]);
                waited = Instant::now();
            } else if self.follow && self.idle.is_none_or(|d| waited.elapsed() < d) {
                std::thread::sleep(Duration::from_millis(50));
            } else {
                self.eof = true;
            }
        }
    }

    fn rest(&self) -> &[u8] {
        &self.buf[self.at..]
    }
}

fn wall_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn emit(f: &Final) {
    let mut v = serde_json::to_value(f).unwrap_or_default();
    v["wall_s"] = json!(wall_s());
    println!("{v}");
}

fn emit_provisional(d: &Detection, at_s: f64) {
    let mut v = serde_json::to_value(d).unwrap_or_default();
    v["provisional"] = json!(true);
    v["at_s"] = json!(at_s);
    v["wall_s"] = json!(wall_s());
    println!("{v}");
}

pub(super) fn cmd_watch(
    backend: &dyn actionspot::backend::Backend,
    models: &Path,
    input: Option<&Path>,
    method: Method,
    pool: &PoolArgs,
    args: &WatchArgs,
) -> Result<()> {
    let models = actionspot::model::load_all(models)?;
    let mut cfg = pool.config()?;
    cfg.psm_per_block = Some(args.psm_per_block);
    let ex = Extractor::new(&models, backend, cfg)?;
    let mut live = LiveExtractor::new(ex, method, args.period)?;
    let file = input.filter(|p| *p != Path::new("-"));
    let stdin = file.is_none();
    let path = file.map_or_else(|| PathBuf::from("<stdin>"), Path::to_path_buf);
    if stdin && args.follow {
        return Err(Error::usage("--follow follows a file: give its path"));
    }
    let src: Box<dyn Read> = if stdin {
        Box::new(std::io::stdin())
    } else {
        Box::new(std::fs::File::open(&path).map_err(|e| Error::io(&path, e))?)
    };
    let mut lines = Lines {
        src,
        follow: args.follow,
        idle: args.idle.map(Duration::from_secs_f64),
        buf: Vec::new(),
        at: 0,
        eof: false,
    };
    let Some(header) = lines.next(&path)? else {
        return Err(Error::at(
            &path,
            Some(1),
            None,
            "empty input: expected a header row",
        ));
    };
    let cols = columns(&header, &path)?;
    let status = std::io::stderr().is_terminal();
    let clock = Instant::now();
    let mut last_status = Instant::now();
    let mut last_guess: Option<f64> = None;
    let (mut first_t, mut prev_t): (Option<f64>, Option<f64>) = (None, None);
    let mut n: u64 = 1;
    while let Some(line) = lines.next(&path)? {
        n += 1;
        if line.trim().is_empty() {
            continue;
        }
        let (t, event, xyz) = row(&line, &cols, &path, n)?;
        if let Some(p) = prev_t {
            if t == p {
                warn(format!(
                    "warning: {}: line {n}: repeated timestamp {t}: row skipped",
                    actionspot::error::shown_path(&path)
                ));
                continue;
            }
            if t < p {
                warn(format!(
                    "warning: {}: line {n}: time goes back from {p} to {t}: row skipped",
                    actionspot::error::shown_path(&path)
                ));
                continue;
            }
            if t - p > GAP_WARN_S {
                warn(format!(
                    "warning: {}: line {n}: a gap of {:.3} s after {p}: kept, the samples either \
                     side are consecutive",
                    actionspot::error::shown_path(&path),
                    t - p
                ));
            }
        }
        first_t.get_or_insert(t);
        prev_t = Some(t);
        for f in live.push(&[t], &[event], &[xyz])? {
            emit(&f);
        }
        if let Some(every) = args.provisional {
            if last_guess.is_none_or(|g| t - g >= every) {
                last_guess = Some(t);
                for d in live.provisional()? {
                    emit_provisional(&d, t);
                }
            }
        }
        if status && last_status.elapsed() > Duration::from_millis(500) {
            last_status = Instant::now();
            let obs = t - first_t.unwrap_or(t);
            eprint!(
                "\r{} samples, {:.1}x real time, {} open hypotheses   ",
                live.len(),
                obs / clock.elapsed().as_secs_f64().max(1e-9),
                live.open_hypotheses()
            );
        }
    }
    if status {
        eprintln!();
    }
    if !lines.rest().iter().all(|b| b.is_ascii_whitespace()) {
        warn(format!(
            "warning: {}: line {}: the last line has no newline (cut off?): skipped",
            actionspot::error::shown_path(&path),
            n + 1
        ));
    }
    if live.is_empty() {
        return Err(Error::input(&path, "the stream has no samples"));
    }
    for f in live.finish()? {
        emit(&f);
    }
    Ok(())
}

/// Lines of an in-memory text, for tests of the reader.
#[cfg(test)]
fn lines_of(text: &'static str) -> Lines {
    Lines {
        src: Box::new(text.as_bytes()),
        follow: false,
        idle: None,
        buf: Vec::new(),
        at: 0,
        eof: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_counts_with_its_newline_only() -> Result<()> {
        let p = Path::new("x");
        let mut l = lines_of("t,event,x,y,z\n0,0,1,2,3\r\n0.1,1,1,2");
        assert_eq!(l.next(p)?.as_deref(), Some("t,event,x,y,z"));
        assert_eq!(l.next(p)?.as_deref(), Some("0,0,1,2,3"));
        assert_eq!(l.next(p)?, None);
        assert_eq!(l.rest(), b"0.1,1,1,2");
        Ok(())
    }

    #[test]
    fn rows_name_line_and_field() -> Result<()> {
        let p = Path::new("x.csv");
        let c = columns("t,event,x,y,z,label", p)?;
        assert_eq!(row("0.5,1,1,2,3,", &c, p, 2)?, (0.5, true, [1.0, 2.0, 3.0]));
        let e = row("0.5,2,1,2,3,", &c, p, 7).unwrap_err().to_string();
        assert!(e.contains("7") && e.contains("event"), "{e}");
        let e = row("0.5,1,1,nan,3,", &c, p, 8).unwrap_err().to_string();
        assert!(e.contains("8") && e.contains("y"), "{e}");
        let e = row("t,event,x,y,z,label", &c, p, 9)
            .unwrap_err()
            .to_string();
        assert!(e.contains("9") && e.contains("header"), "{e}");
        let e = row("0.5,1,1,2", &c, p, 10).unwrap_err().to_string();
        assert!(e.contains("10") && e.contains("fields"), "{e}");
        assert!(columns("t,x,y,z", p)
            .unwrap_err()
            .to_string()
            .contains("event"));
        Ok(())
    }
}
