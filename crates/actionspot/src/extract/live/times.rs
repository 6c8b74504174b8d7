//! The sample times a stream holds: from the earliest a detection not yet final can read.

use super::*;

/// The samples' times from `base` on: every sample a detection not yet final (or a later
/// one) can read, so a stream's times do not grow with its length once its detections become
/// final. A detection is built over the times held by shifting its window to index them and
/// back; nothing else of a detection depends on where its window is.
#[derive(Default)]
pub(super) struct Times {
    base: usize,
    pub(super) held: Vec<f64>,
    /// The last sample's time (the next must be later).
    pub(super) last: Option<f64>,
}

impl Times {
    /// Samples pushed so far.
    pub(super) fn len(&self) -> usize {
        self.base + self.held.len()
    }

    pub(super) fn push(&mut self, t: f64) {
        self.held.push(t);
        self.last = Some(t);
    }

    /// Sample k's time (k at or after `base`).
    pub(super) fn at(&self, k: usize) -> f64 {
        self.held[k - self.base]
    }

    /// Drop the times before sample k: no detection not yet final starts there. The last
    /// sample's time stays: it is the decision time (`decided_s`) of whatever becomes final
    /// next, the end's included.
    pub(super) fn forget_before(&mut self, k: usize) {
        let k = k.min(self.len().saturating_sub(1));
        if k > self.base {
            self.held.drain(..k - self.base);
            self.base = k;
        }
    }

    pub(super) fn shift(&self, f: &Features) -> Features {
        Features {
            start: f.start - self.base,
            end: f.end - self.base,
            ..*f
        }
    }

    pub(super) fn unshift(&self, mut d: Detection) -> Detection {
        d.start += self.base;
        d.end += self.base;
        d
    }

    /// `make(window, times)`'s detection of window `f`.
    pub(super) fn pick(
        &self,
        f: &Features,
        make: impl FnOnce(&Features, &[f64]) -> Detection,
    ) -> Detection {
        self.unshift(make(&self.shift(f), &self.held))
    }

    /// `make(verified, times)`'s detection of verified window `d`.
    pub(super) fn verified(
        &self,
        d: &Verified,
        make: impl FnOnce(&Verified, &[f64]) -> Detection,
    ) -> Detection {
        let shifted = Verified {
            features: self.shift(&d.features),
            ..*d
        };
        self.unshift(make(&shifted, &self.held))
    }
}

#[cfg(test)]
mod tests {
    use super::Times;

    /// Forgetting everything a detection could read still keeps the last sample's time, the
    /// decision time of whatever becomes final next (a stream whose detections were all final
    /// before its end reads it at `finish`).
    #[test]
    fn times_keep_the_last_sample_when_everything_is_forgotten() {
        let mut t = Times::default();
        for k in 0..5 {
            t.push(k as f64 * 0.5);
        }
        t.forget_before(2);
        assert_eq!((t.base, t.at(2), t.at(4)), (2, 1.0, 2.0));
        t.forget_before(5);
        assert_eq!((t.base, t.len(), t.at(4)), (4, 5, 2.0));
        t.forget_before(usize::MAX);
        assert_eq!((t.base, t.at(4)), (4, 2.0));
        t.push(2.5);
        t.forget_before(6);
        assert_eq!((t.base, t.len(), t.at(5)), (5, 6, 2.5));
        let empty = {
            let mut e = Times::default();
            e.forget_before(3);
            e
        };
        assert_eq!((empty.base, empty.len()), (0, 0));
    }
}
