//! How a job prepares profiles and computes the indices: the settings
//! recorded in `trri.config`.

use super::rmsva;
use crate::engine::DEFAULT_CHUNK;

/// Profile-preparation and engine settings (recorded in `trri.config`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Settings {
    /// Tyre-enveloping base [m]; 0 = off.
    pub enveloping_base_m: f64,
    /// Longest dropout bridged linearly [m].
    pub max_gap_m: f64,
    /// Lead-in for the initial state [s of travel].
    pub lead_in_s: f64,
    /// Below this fraction of measured samples an interval's indices are null.
    pub min_valid_fraction: f64,
    /// TRRI time step per 6-in sample [s].
    pub trri_dt_s: f64,
    /// RMSVA/MAVA bases [m] (before rounding to whole samples).
    pub rmsva_bases_m: Vec<f64>,
    /// Shortest chunk of the chunked integration [samples]; longer chunks are
    /// used when a series has lanes enough without them.
    pub chunk: usize,
    /// How the fleet's responses are computed (the interval indices always by their own definitions).
    pub method: FleetMethod,
    /// Continuous IRI and areas of localized roughness (`--continuous`); `None`: not computed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub continuous: Option<super::localized::ContinuousSettings>,
    /// Truck hot spots (`--hotspots`); `None`: not computed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hotspots: Option<super::localized::HotspotSettings>,
    /// The indices computed and written (`--indices`; sets written before it computed every one).
    #[serde(default)]
    pub indices: super::selection::IndexSet,
    /// The road's spectrum per interval in ISO 8608 bands (`--psd`); `None`: not computed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub psd: Option<super::road_spectrum::BandWidth>,
}

/// How the fleet's responses are computed (SPEC §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FleetMethod {
    /// The §3 simulation per run, vehicle and speed (exact).
    #[default]
    Time,
    /// Per interval one slope spectrum, every variant a weighted sum over frequency nodes (RMS metrics).
    Spectral,
}

impl FleetMethod {
    pub fn as_str(self) -> &'static str {
        match self {
            FleetMethod::Time => "time",
            FleetMethod::Spectral => "spectral",
        }
    }
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            enveloping_base_m: 0.25,
            max_gap_m: 1.0,
            lead_in_s: 0.5,
            min_valid_fraction: 0.9,
            trri_dt_s: super::trri::DT_REF_S,
            rmsva_bases_m: rmsva::DEFAULT_BASES_M.to_vec(),
            chunk: DEFAULT_CHUNK,
            method: FleetMethod::Time,
            continuous: None,
            hotspots: None,
            indices: super::selection::IndexSet::all(),
            psd: None,
        }
    }
}

impl Settings {
    /// About how many vehicle simulations (the lanes of pass 2) a job runs
    /// per wheel-path sample: the IRI's car where an index needs it, TRRI_td's
    /// truck, and each fleet entry where the time method computes the fleet,
    /// twice with `--hotspots` (the spectral method simulates none). An
    /// estimate, which `--backend auto` weighs: the mean path's series and
    /// TRRI_td's coarser one are not counted apart.
    ///
    /// ```
    /// use trri::indices::settings::{FleetMethod, Settings};
    /// use trri::indices::selection::IndexSet;
    /// use trri::model::{FleetEntry, Vehicle};
    /// let fleet = vec![FleetEntry { vehicle: Vehicle::preset("quarter_truck").unwrap(), speed_kmh: 80.0 }; 4];
    /// let mut s = Settings::default();
    /// assert_eq!(s.lanes_per_sample(&fleet), 6); // IRI car, TRRI_td, 4 entries
    /// s.method = FleetMethod::Spectral;
    /// assert_eq!(s.lanes_per_sample(&fleet), 2);
    /// s.indices = IndexSet::parse("fleet").unwrap();
    /// assert_eq!(s.lanes_per_sample(&fleet), 0);
    /// ```
    pub fn lanes_per_sample(&self, fleet: &[crate::model::FleetEntry]) -> u64 {
        use super::selection::IndexKind;
        let asked = &self.indices;
        let iri_car = asked.iri_car_on_wheel_paths(self.continuous.is_some()) || asked.has(IndexKind::Hri);
        let fleet_lanes = if self.method == FleetMethod::Time { self.fleet_of(fleet).len() as u64 } else { 0 };
        let hot_spot_lanes = if self.hotspots.is_some() { fleet_lanes } else { 0 };
        u64::from(iri_car) + u64::from(asked.has(IndexKind::TrriTd)) + fleet_lanes + hot_spot_lanes
    }

    /// The fleet whose responses the job computes: none where `fleet` is not among the indices.
    pub fn fleet_of<'a>(&self, fleet: &'a [crate::model::FleetEntry]) -> &'a [crate::model::FleetEntry] {
        if self.indices.has(super::selection::IndexKind::Fleet) {
            fleet
        } else {
            &[]
        }
    }
}
