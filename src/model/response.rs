//! Analytic frequency responses of the quarter vehicle to a sinusoidal
//! elevation input `y = Y·e^{jωt}` (per unit elevation amplitude).
//!
//! With `s = jω` the equations of motion per unit sprung mass give
//! `Zs/Y = k1(cs + k2)/D`, `Zu/Y = k1(s² + cs + k2)/D`,
//! `D = (mu·s² + cs + k1 + k2)(s² + cs + k2) − (cs + k2)²`.

use super::Vehicle;

/// Complex number, just enough for transfer functions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Complex {
    pub re: f64,
    pub im: f64,
}

impl Complex {
    fn new(re: f64, im: f64) -> Self {
        Complex { re, im }
    }
    fn mul(self, o: Self) -> Self {
        Complex::new(self.re * o.re - self.im * o.im, self.re * o.im + self.im * o.re)
    }
    fn sub(self, o: Self) -> Self {
        Complex::new(self.re - o.re, self.im - o.im)
    }
    fn scale(self, k: f64) -> Self {
        Complex::new(self.re * k, self.im * k)
    }
    fn div(self, o: Self) -> Self {
        let d = o.re * o.re + o.im * o.im;
        Complex::new((self.re * o.re + self.im * o.im) / d, (self.im * o.re - self.re * o.im) / d)
    }
    /// Modulus.
    pub fn abs(self) -> f64 {
        self.re.hypot(self.im)
    }
}

/// Responses per unit elevation amplitude at one temporal frequency.
#[derive(Debug, Clone, Copy)]
pub struct Response {
    /// Sprung-mass displacement Zs/Y.
    pub sprung: Complex,
    /// Unsprung-mass displacement Zu/Y.
    pub unsprung: Complex,
    /// Sprung-mass acceleration, (m/s²) per m.
    pub accel: Complex,
    /// Suspension velocity d(zs − zu)/dt, (m/s) per m.
    pub stroke_rate: Complex,
    /// Dynamic tyre load per unit sprung mass k1(y − zu), (m/s²) per m.
    pub tyre_load: Complex,
}

/// Frequency response at `freq_hz` (temporal frequency).
///
/// ```
/// use trri::model::{response::at, Vehicle};
/// // At low frequency the body follows the road: |Zs/Y| → 1.
/// assert!((at(&Vehicle::golden_car(), 0.001).sprung.abs() - 1.0).abs() < 1e-4);
/// ```
pub fn at(vehicle: &Vehicle, freq_hz: f64) -> Response {
    let Vehicle { k1, k2, c, mu, .. } = *vehicle;
    let w = 2.0 * std::f64::consts::PI * freq_hz;
    let s = Complex::new(0.0, w);
    let s2 = Complex::new(-w * w, 0.0);
    let cs_k2 = Complex::new(k2, c * w);
    let body = Complex::new(k2 - w * w, c * w); // s² + cs + k2
    let wheel = Complex::new(k1 + k2 - mu * w * w, c * w); // mu·s² + cs + k1 + k2
    let d = wheel.mul(body).sub(cs_k2.mul(cs_k2));
    let sprung = cs_k2.scale(k1).div(d);
    let unsprung = body.scale(k1).div(d);
    Response {
        sprung,
        unsprung,
        accel: s2.mul(sprung),
        stroke_rate: s.mul(sprung.sub(unsprung)),
        tyre_load: Complex::new(1.0, 0.0).sub(unsprung).scale(k1),
    }
}

/// |H_a(f)|: sprung-mass acceleration per unit elevation [(m/s²)/m].
pub fn accel_gain(vehicle: &Vehicle, freq_hz: f64) -> f64 {
    at(vehicle, freq_hz).accel.abs()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tyre_load_equals_sum_of_inertial_forces() {
        // k1(y − zu) = z̈s + mu·z̈u, per unit sprung mass.
        let v = Vehicle::preset("quarter_truck").unwrap();
        for f in [0.3, 1.7, 9.0, 31.0] {
            let r = at(&v, f);
            let w2 = (2.0 * std::f64::consts::PI * f).powi(2);
            let inertial = r.sprung.scale(-w2).sub(r.unsprung.scale(w2 * v.mu));
            assert!(r.tyre_load.sub(inertial).abs() < 1e-9 * r.tyre_load.abs());
        }
    }
}
