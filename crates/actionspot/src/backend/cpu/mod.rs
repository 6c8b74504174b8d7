//! The CPU backend (rayon): the fast forward path (f64, and f32 relative to a per-sample
//! maximum for band-1 models), and the f64 log-space oracle beside it.

mod phmm_f32;
pub mod phmm_fast;
pub mod phmm_forward;
mod phmm_prep;
pub mod psm_search;

use super::{Backend, Window};
use crate::backend::search::{Candidate, SearchSpec};
use crate::error::Result;
use crate::model::phmm::Phmm;

/// The CPU backend: rayon over windows and models, the fast forward path for the PHMM.
#[derive(Clone, Copy, Debug, Default)]
pub struct Cpu;

impl Backend for Cpu {
    fn name(&self) -> String {
        format!("cpu (rayon, {} threads)", rayon::current_num_threads())
    }

    fn psm_search(&self, events: &[bool], specs: &[SearchSpec]) -> Result<Vec<Vec<Candidate>>> {
        psm_search::psm_search(events, specs)
    }

    fn phmm_forward(
        &self,
        xyz: &[[f64; 3]],
        models: &[&Phmm],
        windows: &[Window],
    ) -> Result<Vec<f64>> {
        phmm_forward::phmm_forward(xyz, models, windows)
    }

    fn phmm_forward_above(
        &self,
        xyz: &[[f64; 3]],
        models: &[&Phmm],
        windows: &[Window],
        floors: &[f64],
    ) -> Result<Vec<f64>> {
        phmm_forward::phmm_forward_above(xyz, models, windows, floors)
    }
}
