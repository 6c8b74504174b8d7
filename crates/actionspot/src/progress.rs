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
}
