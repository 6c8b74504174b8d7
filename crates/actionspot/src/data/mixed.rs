//! Long observations of mixed work, made of whole recordings of several tasks end to end
//! (the open-world benchmark, `evaluate --mixed`, and the negatives of open-world
//! calibration): seeded random order, time rebased to stay strictly increasing, labels kept as
//! `task.action` (a label cannot hold '/': labels become file names, `names`).

use crate::data::recording::Recording;
use crate::error::Result;
use crate::rng::Rng;

/// One part of a mixed observation: where a recording landed.
#[derive(Clone, Debug, PartialEq)]
pub struct Part {
    /// Task the recording comes from.
    pub task: String,
    /// Index of the recording in its task.
    pub recording: usize,
    /// First sample of the recording in the mixed observation (its samples are
    /// `start..=end`).
    pub start: usize,
    /// Last sample (inclusive) of the recording in the mixed observation.
    pub end: usize,
}

/// The truth label of `action` of `task` in a mixed observation.
pub fn label(task: &str, action: &str) -> String {
    format!("{task}.{action}")
}

/// The label a recording uses for `action` of `task`: `task.action` (a mixed observation) or
/// the plain `action` (one task's recording).
pub fn find_label(rec: &Recording, task: &str, action: &str) -> String {
    let names = rec.label_names();
    Some(label(task, action))
        .filter(|l| names.contains(l))
        .unwrap_or_else(|| action.to_string())
}

/// Concatenate `parts` (task, recording index, recording) in a seeded random order, `repeats`
/// times over (each pass in its own order). Each recording's times are shifted to start one
/// median step (of the recording before) after the previous end, so `t` stays strictly
/// increasing and the step stays regular. (An error only if a part breaks the recording
/// contract, which a loaded recording cannot.)
pub fn build(
    parts: &[(&str, usize, &Recording)],
    repeats: usize,
    seed: u64,
) -> Result<(Recording, Vec<Part>)> {
    let mut rng = Rng::derive(seed, 0x006d_6978_6564); // "mixed"
    let mut order: Vec<usize> = Vec::new();
    for _ in 0..repeats {
        let mut pass: Vec<usize> = (0..parts.len()).collect();
        rng.shuffle(&mut pass);
        order.extend(pass);
    }
    let (mut t, mut event, mut xyz) = (Vec::new(), Vec::new(), Vec::new());
    let mut labels: Vec<Option<String>> = Vec::new();
    let mut placed = Vec::new();
    let mut step = 1.0 / 30.0;
    for &i in &order {
        let (task, index, rec) = parts[i];
        if rec.is_empty() {
            continue;
        }
        let offset = t.last().map_or(0.0, |&last: &f64| last + step) - rec.t[0];
        let start = t.len();
        t.extend(rec.t.iter().map(|v| v + offset));
        event.extend_from_slice(&rec.event);
        xyz.extend_from_slice(&rec.xyz);
        labels.extend((0..rec.len()).map(|k| rec.label(k).map(|a| label(task, a))));
        let (_, median) = rec.irregular_steps();
        if median > 0.0 {
            step = median;
        }
        placed.push(Part {
            task: task.to_string(),
            recording: index,
            start,
            end: t.len() - 1,
        });
    }
    let refs: Vec<Option<&str>> = labels.iter().map(|l| l.as_deref()).collect();
    let chans: Vec<(&[crate::data::channels::Channel], usize)> = order
        .iter()
        .map(|&i| (parts[i].2.channels(), parts[i].2.len()))
        .collect();
    let rec = Recording::new(t, event, xyz, &refs)?
        .with_channels(crate::data::channels::concat(&chans))?;
    Ok((rec, placed))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(n: usize, t0: f64, label: &str) -> Recording {
        let t = (0..n).map(|k| t0 + k as f64 * 0.1).collect();
        let labels: Vec<Option<&str>> = (0..n).map(|k| (k % 4 == 1).then_some(label)).collect();
        Recording::new(t, vec![false; n], vec![[k_f(n), 0.0, 0.0]; n], &labels).unwrap()
    }

    fn k_f(n: usize) -> f64 {
        n as f64
    }

    #[test]
    fn times_increase_labels_carry_the_task_and_order_is_seeded() {
        let (a, b, c) = (
            rec(5, 3.0, "pour"),
            rec(7, 0.0, "pour"),
            rec(4, 9.0, "open"),
        );
        let parts = [("milk", 0, &a), ("cereal", 2, &b), ("box", 1, &c)];
        let (obs, placed) = build(&parts, 3, 7).unwrap();
        assert_eq!(obs.len(), 3 * 16);
        assert_eq!(placed.len(), 9);
        assert!(obs.t.windows(2).all(|w| w[1] > w[0]));
        assert!(obs.t.windows(2).all(|w| (w[1] - w[0] - 0.1).abs() < 1e-9));
        for p in &placed {
            let src = parts.iter().find(|x| x.0 == p.task).unwrap().2;
            assert_eq!(p.end - p.start + 1, src.len());
            assert_eq!(obs.xyz[p.start], src.xyz[0]);
            let want = src.label(1).map(|a| label(&p.task, a));
            assert_eq!(obs.label(p.start + 1).map(str::to_string), want);
            assert_eq!(obs.label(p.start), None);
        }
        // Each pass holds every recording once; another seed gives another order.
        for pass in placed.chunks(3) {
            let mut tasks: Vec<&str> = pass.iter().map(|p| p.task.as_str()).collect();
            tasks.sort_unstable();
            assert_eq!(tasks, ["box", "cereal", "milk"]);
        }
        let orders: Vec<Vec<String>> = (0..6)
            .map(|s| {
                build(&parts, 3, s)
                    .unwrap()
                    .1
                    .iter()
                    .map(|p| p.task.clone())
                    .collect()
            })
            .collect();
        assert!(orders.iter().any(|o| o != &orders[0]));
        assert_eq!(build(&parts, 3, 7).unwrap().1, placed);
    }
}
