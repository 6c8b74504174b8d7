//! Validated parameters, as linfa's `ParamGuard`: a parameter struct is built freely
//! (unchecked), [`ParamGuard::check`] refuses the first invalid field with
//! [`Error::Invalid`](crate::Error::Invalid) naming it, and code that relies on the values
//! (block sizes that divide, grids that must not be empty) takes the [`Checked`] form, so it
//! never patches a value it was given.

use crate::error::Result;

/// A parameter struct that can check itself (linfa's pattern): built freely, checked once.
pub trait ParamGuard: Sized {
    /// The first invalid field, as `Error::Invalid { field, .. }`.
    fn check_ref(&self) -> Result<()>;

    /// `self` as [`Checked`], or the first invalid field.
    fn check(self) -> Result<Checked<Self>> {
        self.check_ref()?;
        Ok(Checked(self))
    }
}

/// Parameters that passed [`ParamGuard::check`]; read-only (`Deref`).
#[derive(Clone, Debug, PartialEq)]
pub struct Checked<T>(T);

impl<T> Checked<T> {
    /// The checked parameters, given back unchecked (to edit and check again).
    pub fn into_inner(self) -> T {
        self.0
    }
}

impl<T> std::ops::Deref for Checked<T> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.0
    }
}

impl<T> AsRef<T> for Checked<T> {
    fn as_ref(&self) -> &T {
        &self.0
    }
}

/// How each surface names a parameter that the library's checks name by field
/// ([`Error::Invalid`](crate::Error::Invalid)`{ field, .. }`): the CLI by its flag, the Python
/// package by its keyword. One table, so the two cannot drift apart.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParamName {
    /// The struct field a check names.
    pub field: &'static str,
    /// The CLI's flag for it.
    pub flag: &'static str,
    /// The Python package's keyword for it.
    pub keyword: &'static str,
}

const fn name(field: &'static str, flag: &'static str, keyword: &'static str) -> ParamName {
    ParamName {
        field,
        flag,
        keyword,
    }
}

/// Every parameter a user sets: `TrainConfig`, its `Regularisation` and `Augment`, the sizes
/// of `synth_subjects`, `PoolConfig`.
pub const PARAM_NAMES: &[ParamName] = &[
    name("psm_states", "--states", "psm_states"),
    name("epsilon", "--epsilon", "epsilon"),
    name("phmm_states", "--phmm-states", "phmm_states"),
    name("cov_shrink", "--cov-shrink", "cov_shrink"),
    name("cov_floor", "--cov-floor", "cov_floor"),
    name(
        "samples_per_state",
        "--phmm-samples-per-state",
        "samples_per_state",
    ),
    name("copies", "--augment", "augment"),
    name("subjects", "--subjects", "subjects"),
    name("per_subject", "--per-subject", "per_subject"),
    name("psm_pool", "--pool-size", "pool_size"),
    name("nms_iou", "--nms-iou", "nms_iou"),
    name("keep_per_block", "--pool-keep", "pool_keep"),
    name("k", "--top", "k"),
    name("task", "--task", "task"),
];

/// Who is being told about a bad parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Surface {
    /// The command line: flags.
    Cli,
    /// The Python package: keywords.
    Python,
}

/// `e` with a parameter error (an [`Error::Invalid`](crate::Error::Invalid), inside any
/// context) reworded with the name `surface` knows the parameter by: `--cov-shrink must be in
/// [0, 1], found 1.5` for the CLI, `` `cov_shrink` must be ...`` (still a parameter error) for
/// Python. Other errors pass.
pub fn named_for(e: crate::Error, surface: Surface) -> crate::Error {
    use crate::Error;
    match e {
        Error::Invalid { field, msg } => match PARAM_NAMES.iter().find(|n| n.field == field) {
            Some(n) => match surface {
                Surface::Cli => Error::usage(format!("{} {msg}", n.flag)),
                Surface::Python => Error::invalid(n.keyword, msg),
            },
            None => Error::Invalid { field, msg },
        },
        Error::Context { context, source } => named_for(*source, surface).context(context),
        e => e,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::TrainConfig;

    /// Every field a check can name has a flag and a keyword, and errors use them.
    #[test]
    fn parameter_errors_name_the_flag_or_the_keyword() {
        let bad = |edit: fn(&mut TrainConfig)| {
            let mut c = TrainConfig::default();
            edit(&mut c);
            c.check_ref().unwrap_err()
        };
        let e = bad(|c| c.regularisation.cov_shrink = 1.5);
        assert!(matches!(
            e,
            crate::Error::Invalid {
                field: "cov_shrink",
                ..
            }
        ));
        let e = named_for(e, Surface::Cli).to_string();
        assert_eq!(e, "--cov-shrink must be in [0, 1], found 1.5");
        let e = named_for(
            bad(|c| c.regularisation.samples_per_state = Some(0.0)),
            Surface::Cli,
        );
        assert!(
            e.to_string().starts_with("--phmm-samples-per-state "),
            "{e}"
        );
        let e = named_for(bad(|c| c.augment.copies = 99), Surface::Python).context("train");
        assert_eq!(
            e.to_string(),
            "train: `augment` must be in 0..=20, found 99"
        );
        let pool = crate::extract::pool::PoolConfig {
            keep_per_block: 0,
            ..Default::default()
        };
        let e = named_for(pool.check_ref().unwrap_err(), Surface::Python);
        assert!(e.to_string().starts_with("`pool_keep` "), "{e}");
        // Fields the user does not set pass unchanged.
        let e = crate::Error::invalid("grid_stride", "must be in (0, 1]");
        assert_eq!(
            named_for(e, Surface::Cli).to_string(),
            "`grid_stride` must be in (0, 1]"
        );
    }
}
