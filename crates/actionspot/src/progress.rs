//! Progress of long library calls, for callers that show it (the CLI's bars on stderr). The
//! library never prints: it calls the hook, which is a no-op unless the caller sets one.

use std::sync::Arc;

/// A progress hook: `report(done, total)` in the call's own unit (samples of the observation
/// for extraction; recordings for training, evaluation, the report and import, reported
/// after each recording). Cheap to clone; the default does nothing.
#[derive(Clone, Default)]
pub struct Progress(Option<Arc<dyn Fn(u64, u64) + Send + Sync>>);

impl Progress {
    /// Report through `f(done, total)`.
    pub fn new(f: impl Fn(u64, u64) + Send + Sync + 'static) -> Progress {
        Progress(Some(Arc::new(f)))
    }

    /// `done` of `total` units finished (nothing without a callback).
    pub fn report(&self, done: u64, total: u64) {
        if let Some(f) = &self.0 {
            f(done, total);
        }
    }

    /// A hook for a part of this call: its `done` counts from `base` of this hook's `total`
    /// (the part's own total is ignored). None stays none.
    pub fn part(&self, base: u64, total: u64) -> Progress {
        match &self.0 {
            None => Progress(None),
            Some(f) => {
                let f = f.clone();
                Progress::new(move |done, _| f(base + done, total))
            }
        }
    }
}

/// Run `n` independent jobs (one per task) at once on rayon's pool, as if one after the other:
/// each job's results, warnings and errors come back in job order. Job `i` gets its own
/// warning sink and progress hook: the warnings are handed to `warn` in job order once all
/// jobs are done, and `progress` hears the sum of what every job has reported (each job's
/// `done` counts from 0, its totals are ignored) against `total`, under one lock so the
/// positions it hears never go back. An error is the first failing job's in job order, after
/// the warnings of the jobs before it and its own; jobs after a failed one that have not
/// started yet are skipped (their results could not be returned).
pub fn concurrently<T: Send>(
    n: usize,
    progress: &Progress,
    total: u64,
    warn: &mut dyn FnMut(String),
    job: impl Fn(usize, &mut dyn FnMut(String), &Progress) -> crate::error::Result<T> + Sync,
) -> crate::error::Result<Vec<T>> {
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Mutex;
    let done = Arc::new(Mutex::new(vec![0u64; n]));
    let first_failed = AtomicUsize::new(usize::MAX);
    let results: Vec<(Option<crate::error::Result<T>>, Vec<String>)> = (0..n)
        .into_par_iter()
        .map(|i| {
            if first_failed.load(Ordering::Relaxed) < i {
                return (None, Vec::new());
            }
            let hook = {
                let (done, outer) = (done.clone(), progress.clone());
                Progress::new(move |d, _| {
                    let mut done = done.lock().unwrap_or_else(|e| e.into_inner());
                    done[i] = done[i].max(d);
                    outer.report(done.iter().sum(), total);
                })
            };
            let mut warnings = Vec::new();
            let r = job(i, &mut |w| warnings.push(w), &hook);
            if r.is_err() {
                first_failed.fetch_min(i, Ordering::Relaxed);
            }
            (Some(r), warnings)
        })
        .collect();
    let mut out = Vec::with_capacity(n);
    for (r, warnings) in results {
        warnings.into_iter().for_each(&mut *warn);
        match r {
            Some(r) => out.push(r?),
            None => unreachable!("a job is skipped only after an earlier one failed"),
        }
    }
    Ok(out)
}

impl std::fmt::Debug for Progress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "Progress(hook)"
        } else {
            "Progress(none)"
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[test]
    fn part_maps_onto_the_whole() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let s = seen.clone();
        let p = Progress::new(move |d, t| s.lock().unwrap().push((d, t)));
        p.part(3, 10).report(2, 4);
        p.report(5, 10);
        assert_eq!(*seen.lock().unwrap(), [(5, 10), (5, 10)]);
        // No hook: nothing to call, and a part of nothing is nothing.
        assert_eq!(
            format!("{:?}", Progress::default().part(1, 2)),
            "Progress(none)"
        );
    }

    /// Jobs finishing out of order: results and warnings still in job order, the hook's
    /// positions never go back and end at the total, the first error in job order wins.
    #[test]
    fn concurrent_jobs_come_back_in_job_order() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let s = seen.clone();
        let p = Progress::new(move |d, t| s.lock().unwrap().push((d, t)));
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(4)
            .build()
            .unwrap();
        let steps = [3u64, 1, 4, 2];
        let mut warnings = Vec::new();
        let out = pool
            .install(|| {
                concurrently(4, &p, 10, &mut |w| warnings.push(w), |i, warn, hook| {
                    // The first jobs sleep longest: they finish last.
                    std::thread::sleep(std::time::Duration::from_millis(40 - 10 * i as u64));
                    for d in 1..=steps[i] {
                        hook.report(d, 99);
                        warn(format!("{i}.{d}"));
                    }
                    Ok(i * 10)
                })
            })
            .unwrap();
        assert_eq!(out, [0, 10, 20, 30]);
        let want: Vec<String> = (0..4)
            .flat_map(|i| (1..=steps[i]).map(move |d| format!("{i}.{d}")))
            .collect();
        assert_eq!(warnings, want);
        let seen = seen.lock().unwrap().clone();
        assert_eq!(seen.len(), 10);
        assert!(seen.windows(2).all(|w| w[0].0 < w[1].0), "{seen:?}");
        assert!(seen.iter().all(|s| s.1 == 10));
        assert_eq!(seen.last(), Some(&(10, 10)));

        // Jobs 1 and 3 fail, 3 first: job 1's error, after the warnings of jobs 0 and 1.
        let mut warnings = Vec::new();
        let e = pool
            .install(|| {
                concurrently(
                    4,
                    &Progress::default(),
                    0,
                    &mut |w| warnings.push(w),
                    |i, warn, _| {
                        std::thread::sleep(std::time::Duration::from_millis(40 - 10 * i as u64));
                        warn(format!("w{i}"));
                        match i {
                            1 | 3 => Err(crate::error::Error::usage(format!("job {i}"))),
                            _ => Ok(i),
                        }
                    },
                )
            })
            .unwrap_err();
        assert_eq!(e.to_string(), "job 1");
        assert_eq!(warnings, ["w0", "w1"]);
    }
}
