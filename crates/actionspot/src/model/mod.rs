//! What an action model is: the phase mapping (Eq. 2-7), the probabilistic semantic model
//! (Section 2.2-2.3), the parametric HMM (Section 2.4) and the validated model file that holds
//! both with their calibration.

pub mod channels;
pub mod open;
pub mod phase;
pub mod phmm;
pub mod psm;
pub mod regularise;

mod file;
pub mod limits;
pub use file::*;
