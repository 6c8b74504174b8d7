//! Ranges of the numeric flags, checked by clap when the command line is parsed, so an
//! absurd number is refused with a one-line error before anything is read or allocated.

/// The library defines the ranges it checks (`k`, the pools), so Python refuses what the CLI
/// refuses.
pub use actionspot::backend::search::MAX_TOP_K;
pub use actionspot::extract::pool::MAX_POOL;
/// Samples of `bench --extraction`: at least a few actions, at most 24 hours at 30 Hz.
pub const MIN_BENCH_SAMPLES: usize = 1_000;
pub const MAX_BENCH_SAMPLES: usize = 24 * 3600 * 30;
/// Cross-validation folds of `tune`.
pub const MAX_FOLDS: usize = 100;

/// A whole number in `LO..=HI`.
pub fn count<const LO: usize, const HI: usize>(s: &str) -> Result<usize, String> {
    let v: usize = s
        .trim()
        .parse()
        .map_err(|_| format!("expected a whole number in {LO}..={HI}"))?;
    if (LO..=HI).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be in {LO}..={HI}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_outside_the_range_are_refused() {
        assert_eq!(count::<1, 10>("1"), Ok(1));
        assert_eq!(count::<1, 10>("10"), Ok(10));
        assert!(count::<1, 10>("0").is_err());
        assert!(count::<1, 10>("11").is_err());
        assert!(count::<1, 10>("-1").is_err());
        assert!(count::<1, 10>("1000000000000000000000").is_err());
        assert!(count::<1, 10>("1e3").is_err());
    }
}
