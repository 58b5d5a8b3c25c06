//! What `amb sim` reports about a run's displacements and its figures:
//! [`amb_hil::series`] (kept here as a path for `amb sim`).
pub use amb_hil::series::{AxisFigures, Series, SeriesError};
