//! Developer entry points, not part of the engine's API: the backends'
//! benchmark and parity check (`trri bench`, `trri bench --parity`) and the
//! fuzz targets' harnesses (`fuzz/`).

pub mod bench;
pub mod fuzz;
pub mod parity;
