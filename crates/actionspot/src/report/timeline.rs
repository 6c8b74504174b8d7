//! Timeline of a long observation (`extract --plot`, `report`): one lane per action, its true
//! occurrences above the detections, accepted ones solid and rejected ones light. People find
//! false alarms and misses by eye here faster than in a table. Plain SVG, no scripts.

use crate::report::esc;
use std::fmt::Write as _;

/// One action's lane: intervals in seconds.
#[derive(Clone, Debug, Default)]
pub struct Lane {
    /// Lane label (`task/action`).
    pub name: String,
    /// True occurrences, (start, end) in seconds.
    pub truth: Vec<(f64, f64)>,
    /// Accepted detections, drawn solid.
    pub accepted: Vec<(f64, f64)>,
    /// Windows found but not accepted, drawn light: near misses of the threshold to judge by eye.
    pub rejected: Vec<(f64, f64)>,
}

const LEFT: f64 = 190.0;
const RIGHT: f64 = 20.0;
const TOP: f64 = 46.0;
const LANE: f64 = 26.0;

/// The timeline as an SVG document of `width` pixels; `t0..t1` is the time axis (seconds).
pub fn svg(title: &str, t0: f64, t1: f64, lanes: &[Lane], width: u32) -> String {
    let w = width.max(400) as f64;
    let h = TOP + LANE * lanes.len() as f64 + 40.0;
    // Halves, so timestamps spanning +-1.7e308 give a finite span instead of inf (and NaN).
    let half = (t1 / 2.0 - t0 / 2.0).max(0.5e-9);
    let x = |t: f64| {
        let f = (t / 2.0 - t0 / 2.0) / half;
        LEFT + (w - LEFT - RIGHT) * if f.is_nan() { 0.0 } else { f.clamp(0.0, 1.0) }
    };
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = write!(
        s,
        r#"<rect width="{w}" height="{h}" fill="white"/><text x="10" y="18" font-size="14">{}</text>"#,
        esc(title)
    );
    let _ = write!(
        s,
        r##"<rect x="{LEFT}" y="26" width="12" height="6" fill="#222"/><text x="{}" y="33">true</text><rect x="{}" y="26" width="12" height="6" fill="#1f77b4"/><text x="{}" y="33">accepted</text><rect x="{}" y="26" width="12" height="6" fill="#1f77b4" fill-opacity="0.25"/><text x="{}" y="33">rejected</text>"##,
        LEFT + 16.0,
        LEFT + 60.0,
        LEFT + 76.0,
        LEFT + 140.0,
        LEFT + 156.0
    );
    for (i, lane) in lanes.iter().enumerate() {
        let y = TOP + LANE * i as f64;
        let fill = if i % 2 == 0 { "#f4f4f4" } else { "#ffffff" };
        let _ = write!(
            s,
            r#"<rect x="0" y="{y}" width="{w}" height="{LANE}" fill="{fill}"/><text x="6" y="{}">{}</text>"#,
            y + 17.0,
            esc(&lane.name)
        );
        let bar = |s: &mut String, a: f64, b: f64, dy: f64, hgt: f64, style: &str| {
            let (xa, xb) = (x(a), x(b));
            let _ = write!(
                s,
                r#"<rect x="{xa:.2}" y="{:.2}" width="{:.2}" height="{hgt}" {style}/>"#,
                y + dy,
                (xb - xa).max(1.0)
            );
        };
        for &(a, b) in &lane.truth {
            bar(&mut s, a, b, 4.0, 7.0, r##"fill="#222""##);
        }
        for &(a, b) in &lane.rejected {
            bar(
                &mut s,
                a,
                b,
                14.0,
                8.0,
                r##"fill="#1f77b4" fill-opacity="0.25""##,
            );
        }
        for &(a, b) in &lane.accepted {
            bar(&mut s, a, b, 14.0, 8.0, r##"fill="#1f77b4""##);
        }
    }
    // Time axis: about 8 ticks at round steps.
    let ya = TOP + LANE * lanes.len() as f64 + 4.0;
    let _ = write!(
        s,
        r##"<line x1="{LEFT}" y1="{ya}" x2="{}" y2="{ya}" stroke="#444"/>"##,
        w - RIGHT
    );
    let raw = half / 4.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|v| *v >= raw)
        .unwrap_or(10.0 * mag);
    let first = (t0 / step).ceil() * step;
    // Ticks counted, not stepped: where `t + step == t` (a 1 s span at 1e17 s) stepping
    // would never end.
    for k in 0..=MAX_TICKS {
        let t = first + k as f64 * step;
        if t.is_nan() || t > t1 + 1e-9 {
            break;
        }
        let _ = write!(
            s,
            r##"<line x1="{0:.2}" y1="{ya}" x2="{0:.2}" y2="{1}" stroke="#444"/><text x="{0:.2}" y="{2}" text-anchor="middle">{3}</text>"##,
            x(t),
            ya + 5.0,
            ya + 18.0,
            fmt_s(t)
        );
    }
    let _ = write!(
        s,
        r#"<text x="{}" y="{}" text-anchor="end">time (s)</text></svg>"#,
        w - RIGHT,
        ya + 32.0
    );
    s
}

/// Most tick marks of the time axis (about 8 are drawn).
const MAX_TICKS: usize = 20;

fn fmt_s(t: f64) -> String {
    if t.abs() >= 1e15 {
        format!("{t:.3e}")
    } else if (t - t.round()).abs() < 1e-9 {
        format!("{}", t.round() as i64)
    } else {
        format!("{t:.1}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_bars_and_escaping() {
        let lanes = vec![
            Lane {
                name: "milk/pour <1>".into(),
                truth: vec![(10.0, 20.0)],
                accepted: vec![(11.0, 19.0)],
                rejected: vec![(50.0, 55.0), (70.0, 71.0)],
            },
            Lane {
                name: "box/open".into(),
                ..Default::default()
            },
        ];
        let s = svg("t & d", 0.0, 100.0, &lanes, 800);
        assert!(s.starts_with("<svg") && s.ends_with("</svg>"));
        assert!(s.contains("milk/pour &lt;1&gt;") && s.contains("t &amp; d"));
        // 3 legend swatches + 2 lane backgrounds + background + 4 bars.
        assert_eq!(s.matches("<rect").count(), 1 + 3 + 2 + 4);
        assert_eq!(s.matches(r#"fill-opacity="0.25""#).count(), 1 + 2);
        // Ticks at 0, 20, ..., 100 (step 20 for a 100 s span).
        assert!(s.contains(">100</text>") && s.contains(">20</text>") && !s.contains(">10</text>"));
    }

    /// A hostile recording still gives well-formed SVG: control characters of a file name
    /// escaped, timestamps at +-1.7e308 placed (no NaN, no inf), a span below the resolution
    /// of its times drawn with a bounded number of ticks.
    #[test]
    fn extreme_times_and_control_characters_give_valid_svg() {
        let lane = Lane {
            name: "a\u{1}b".into(),
            truth: vec![(-1.7e308, 0.0)],
            accepted: vec![(0.0, 1.7e308)],
            rejected: vec![],
        };
        let s = svg(
            "bad\nname\u{7}.csv",
            -1.7e308,
            1.7e308,
            std::slice::from_ref(&lane),
            800,
        );
        assert!(!s.contains("NaN") && !s.contains("inf"), "{s}");
        assert!(!s.chars().any(|c| c.is_control()), "{s}");
        assert!(
            s.contains("bad\\nname\\u{7}.csv") && s.contains("a\\u{1}b"),
            "{s}"
        );
        let ticks = |s: &str| s.matches("text-anchor=\"middle\"").count();
        assert!((1..=MAX_TICKS + 1).contains(&ticks(&s)), "{}", ticks(&s));
        let s = svg("t", 1e17, 1e17 + 16.0, &[lane], 800);
        assert!(!s.contains("NaN") && (1..=MAX_TICKS + 1).contains(&ticks(&s)));
    }
}
