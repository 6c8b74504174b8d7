//! The paper's Sections 3.2-3.3: recognition of whole demonstrations, model comparison,
//! parameter tuning and phase mapping by dynamic time warping. `recognize` scores presegmented
//! examples (score matrices, classification, rejection); `recognize_run` is one `recognize` run
//! as a library call (every matrix and the models' distances, for the CLI and the report);
//! `train_run` is one `train` run of a dataset (the CLI's and Python's).

pub mod compare;
pub mod dtw;
pub mod recognize;
pub mod recognize_run;
pub mod train_run;
pub mod tune;
