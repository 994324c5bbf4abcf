//! A vehicle at one speed: one entry of a fleet, one variant of the simulations.

use super::Vehicle;

/// A vehicle at one speed.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetEntry {
    pub vehicle: Vehicle,
    pub speed_kmh: f64,
}

impl FleetEntry {
    pub fn speed_m_s(&self) -> f64 {
        self.speed_kmh / 3.6
    }
    /// The same model at the same speed (whatever its name and mass): simulated once.
    pub fn same_model(&self, o: &FleetEntry) -> bool {
        let (a, b) = (&self.vehicle, &o.vehicle);
        a.k1 == b.k1 && a.k2 == b.k2 && a.c == b.c && a.mu == b.mu && self.speed_kmh == o.speed_kmh
    }
}
