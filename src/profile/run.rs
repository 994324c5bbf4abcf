//! A run's profile on a uniform grid, ready for the indices.

/// One run's profile on a uniform grid, SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct RunProfile {
    pub dx: f64,
    pub start_station_m: f64,
    pub left: Option<Vec<f64>>,
    pub right: Option<Vec<f64>>,
}

impl RunProfile {
    pub fn len(&self) -> usize {
        self.left.as_ref().or(self.right.as_ref()).map_or(0, Vec::len)
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Station of the last sample.
    pub fn end_station_m(&self) -> f64 {
        self.start_station_m + self.len().saturating_sub(1) as f64 * self.dx
    }
}
