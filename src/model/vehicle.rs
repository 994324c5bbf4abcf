//! Quarter-vehicle parameters per unit sprung mass and the named presets.

use thiserror::Error;

/// Sprung mass for force outputs of an explicit vehicle given without
/// `ms_kg`: the report's programs use 10 000 lb.
pub const DEFAULT_MS_KG: f64 = 4535.9;

/// Sprung mass of the car presets [kg]: a passenger car's quarter (about a
/// tonne of body over four wheels; the usual quarter-car figure).
pub const CAR_MS_KG: f64 = 250.0;

/// Sprung mass of `todd_truck` [kg]: Todd's 22.9036 lb·s²/in (report Table 1).
pub const TODD_MS_KG: f64 = 22.9036 * 175.126_835_3;

/// A quarter vehicle, parameters per unit sprung mass (SPEC §3).
#[derive(Debug, Clone, PartialEq)]
pub struct Vehicle {
    /// Name used in outputs (`vehicle` column).
    pub name: String,
    /// Tyre stiffness kt/ms [s⁻²].
    pub k1: f64,
    /// Suspension stiffness ks/ms [s⁻²].
    pub k2: f64,
    /// Suspension damping cs/ms [s⁻¹].
    pub c: f64,
    /// Unsprung/sprung mass ratio [-].
    pub mu: f64,
    /// Sprung mass [kg], only used to turn per-unit-mass forces into newtons.
    pub ms_kg: f64,
}

/// Why a vehicle's parameters are impossible.
#[derive(Debug, Error, PartialEq)]
pub enum VehicleError {
    #[error("unknown vehicle preset '{0}' (known presets: {known})", known = preset_names())]
    UnknownPreset(String),
    #[error("vehicle '{vehicle}': {key} = {} is impossible ({why})", readable(*.value))]
    Impossible { vehicle: String, key: &'static str, value: f64, why: &'static str },
}

/// A value as written, or in exponent form when that is far shorter (4.1e91, not 92 digits).
fn readable(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e9).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// (name, k1, k2, c, mu, ms_kg) of each preset: parameters from the report
/// (SPEC §3 table); sprung masses that fit each vehicle, for the forces in kN
/// (cars 250 kg, the Wambold and TRRI trucks the report's 10 000 lb, Todd's
/// truck its own Table 1 mass).
pub const PRESETS: [(&str, f64, f64, f64, f64, f64); 6] = [
    ("golden_car", 653.0, 63.3, 6.0, 0.15, CAR_MS_KG),
    ("hsri_car", 667.0, 62.3, 6.0, 0.150, CAR_MS_KG),
    ("bpr_car", 667.0, 133.3, 5.0, 0.167, CAR_MS_KG),
    ("quarter_truck", 755.0, 118.0, 4.7, 0.146, DEFAULT_MS_KG),
    ("trri_truck", 200.0, 118.0, 4.7, 0.146, DEFAULT_MS_KG),
    ("todd_truck", 218.31, 283.80, 0.6549, 0.12994, TODD_MS_KG),
];

fn preset_names() -> String {
    PRESETS.iter().map(|p| p.0).collect::<Vec<_>>().join(", ")
}

impl Vehicle {
    /// A named preset (SPEC §3), with its sprung mass ([`PRESETS`]).
    ///
    /// ```
    /// let car = trri::model::Vehicle::preset("golden_car").unwrap();
    /// assert_eq!(car.k1, 653.0);
    /// assert!(trri::model::Vehicle::preset("tank").is_err());
    /// ```
    pub fn preset(name: &str) -> Result<Self, VehicleError> {
        let &(n, k1, k2, c, mu, ms_kg) =
            PRESETS.iter().find(|p| p.0 == name).ok_or_else(|| VehicleError::UnknownPreset(name.to_string()))?;
        Ok(Vehicle { name: n.to_string(), k1, k2, c, mu, ms_kg })
    }

    /// The IRI reference vehicle (ASTM E1926).
    pub fn golden_car() -> Self {
        Self::preset("golden_car").expect("preset exists")
    }

    /// The TRRI reference vehicle (report Table 3).
    pub fn trri_truck() -> Self {
        Self::preset("trri_truck").expect("preset exists")
    }

    /// Explicit parameters, validated.
    pub fn new(name: &str, k1: f64, k2: f64, c: f64, mu: f64, ms_kg: f64) -> Result<Self, VehicleError> {
        let v = Vehicle { name: name.to_string(), k1, k2, c, mu, ms_kg };
        v.validate()?;
        Ok(v)
    }

    /// Rejects parameters no physical vehicle has (and that would make the
    /// model singular, unstable or overflow): see [`LIMITS`].
    pub fn validate(&self) -> Result<(), VehicleError> {
        let bad = |key, value: f64, why| VehicleError::Impossible { vehicle: self.name.clone(), key, value, why };
        for (key, value) in [("k1", self.k1), ("k2", self.k2), ("mu", self.mu), ("ms_kg", self.ms_kg)] {
            if !value.is_finite() || value <= 0.0 {
                return Err(bad(key, value, "must be a finite number > 0"));
            }
        }
        if !self.c.is_finite() || self.c < 0.0 {
            return Err(bad("c", self.c, "damping must be a finite number >= 0"));
        }
        for (key, value, (lo, hi), why) in [
            ("k1", self.k1, LIMITS.stiffness, "stiffnesses per sprung mass lie in (0, 1e6] 1/s²; road vehicles have 60–800"),
            ("k2", self.k2, LIMITS.stiffness, "stiffnesses per sprung mass lie in (0, 1e6] 1/s²; road vehicles have 60–800"),
            ("c", self.c, LIMITS.damping, "damping per sprung mass lies in [0, 1e4] 1/s; road vehicles have 0.5–10"),
            ("mu", self.mu, LIMITS.mass_ratio, "the unsprung/sprung mass ratio lies in [0.001, 10]; road vehicles have 0.1–0.2"),
            ("ms_kg", self.ms_kg, LIMITS.sprung_mass_kg, "the sprung mass lies in (0, 1e6] kg; check the unit (kg)"),
        ] {
            if !(lo..=hi).contains(&value) {
                return Err(bad(key, value, why));
            }
        }
        Ok(())
    }

    /// Static tyre load per unit sprung mass `(1 + mu)·g` [m/s²].
    pub fn static_load(&self) -> f64 {
        (1.0 + self.mu) * super::G
    }

    /// Continuous-time state matrix A and input vector B of the slope form (SPEC §3).
    pub fn state_space(&self) -> ([[f64; 4]; 4], [f64; 4]) {
        let Vehicle { k1, k2, c, mu, .. } = *self;
        let a = [[0.0, 1.0, 0.0, 0.0], [-k2, -c, k2, c], [0.0, 0.0, 0.0, 1.0], [k2 / mu, c / mu, -(k1 + k2) / mu, -c / mu]];
        (a, [0.0, 0.0, 0.0, k1 / mu])
    }
}

/// Checks a speed [km/h] for use in a simulation.
pub fn validate_speed_kmh(vehicle: &str, kmh: f64) -> Result<(), VehicleError> {
    let bad = |why| VehicleError::Impossible { vehicle: vehicle.to_string(), key: "speeds_kmh", value: kmh, why };
    if !kmh.is_finite() || kmh <= 0.0 {
        return Err(bad("speed must be > 0 km/h"));
    }
    if !(LIMITS.speed_kmh.0..=LIMITS.speed_kmh.1).contains(&kmh) {
        return Err(bad("speeds lie in [1, 500] km/h; check the unit (km/h)"));
    }
    Ok(())
}

/// Plausibility limits of a vehicle's parameters, each given as (lowest,
/// highest) allowed: far beyond any road vehicle's, yet within them the
/// discrete model stays finite at every sample interval the inventory
/// limits allow (0.1 mm – 10 m; a fuzzed k1 of 4e91 gave NaN coefficients).
pub struct VehicleLimits {
    /// k1 and k2 [1/s²].
    pub stiffness: (f64, f64),
    /// c [1/s].
    pub damping: (f64, f64),
    /// mu.
    pub mass_ratio: (f64, f64),
    pub sprung_mass_kg: (f64, f64),
    pub speed_kmh: (f64, f64),
}

pub const LIMITS: VehicleLimits = VehicleLimits {
    stiffness: (f64::MIN_POSITIVE, 1e6),
    damping: (0.0, 1e4),
    mass_ratio: (1e-3, 10.0),
    sprung_mass_kg: (f64::MIN_POSITIVE, 1e6),
    speed_kmh: (1.0, 500.0),
};
