//! Validated parameters, as linfa's `ParamGuard`: a parameter struct is built freely
//! (unchecked), [`ParamGuard::check`] refuses the first invalid field with
//! [`Error::Invalid`](crate::Error::Invalid) naming it, and code that relies on the values
//! (block sizes that divide, grids that must not be empty) takes the [`Checked`] form, so it
//! never patches a value it was given.

use crate::error::Result;

pub trait ParamGuard: Sized {
    /// The first invalid field, as `Error::Invalid { field, .. }`.
    fn check_ref(&self) -> Result<()>;

    fn check(self) -> Result<Checked<Self>> {
        self.check_ref()?;
        Ok(Checked(self))
    }
}

/// Parameters that passed [`ParamGuard::check`]; read-only (`Deref`).
#[derive(Clone, Debug, PartialEq)]
pub struct Checked<T>(T);

impl<T> Checked<T> {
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
