//! The paper's Sections 3.2-3.3: recognition of whole demonstrations, model comparison,
//! parameter tuning and phase mapping by dynamic time warping.

pub mod compare;
pub mod dtw;
pub mod recognition;
pub mod recognize;
pub mod tune;
