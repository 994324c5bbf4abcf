//! Per-interval partial sums of the response signals, combined in f64.

/// Sums of the SPEC §3 signals over a set of steps.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sums {
    /// Number of steps.
    pub n: u64,
    /// Σ r, rectified slope |z3 − z1| [m/m].
    pub r: f64,
    /// Σ r² [(m/m)²].
    pub r2: f64,
    /// Σ a_s² [(m/s²)²].
    pub a2: f64,
    /// max |a_s| [m/s²].
    pub a_max: f64,
    /// Σ f, dynamic tyre load per unit sprung mass [m/s²].
    pub f: f64,
    /// Σ f² [(m/s²)²].
    pub f2: f64,
    /// Σ (1 + f/((1+mu)g))⁴ [-].
    pub q4: f64,
    /// max(0, max −(1 + f/((1+mu)g))) [-]: above 0 where the tyre left the road.
    pub lift: f64,
    /// max(0, max (1 + f/((1+mu)g))) [-]: the peak tyre force per static load.
    pub q_max: f64,
}

impl Sums {
    /// Adds another set of steps.
    pub fn merge(&mut self, o: &Sums) {
        self.n += o.n;
        self.r += o.r;
        self.r2 += o.r2;
        self.a2 += o.a2;
        self.a_max = self.a_max.max(o.a_max);
        self.lift = self.lift.max(o.lift);
        self.q_max = self.q_max.max(o.q_max);
        self.f += o.f;
        self.f2 += o.f2;
        self.q4 += o.q4;
    }

    /// Mean rectified slope [m/m]; ARS in m/km is 1000× this.
    pub fn mean_r(&self) -> f64 {
        self.r / self.n as f64
    }

    /// RMS of the suspension slope z3 − z1 [m/m]; × speed, the RMS suspension stroke rate.
    pub fn rms_r(&self) -> f64 {
        (self.r2 / self.n as f64).sqrt()
    }

    /// RMS sprung acceleration [m/s²].
    pub fn accel_rms(&self) -> f64 {
        (self.a2 / self.n as f64).sqrt()
    }

    /// Standard deviation of the dynamic tyre load per unit sprung mass [m/s²].
    pub fn load_std(&self) -> f64 {
        let n = self.n as f64;
        let mean = self.f / n;
        (self.f2 / n - mean * mean).max(0.0).sqrt()
    }

    /// Mean of the fourth-power load term.
    pub fn mean_q4(&self) -> f64 {
        self.q4 / self.n as f64
    }
}

impl Sums {
    /// The f64 sums of a segment's blocks (in block order), `n` steps in all.
    /// Every backend's blocks are reduced here, the same way.
    pub fn from_blocks(n: u64, blocks: &[crate::kernel::layout::BlockSums]) -> Sums {
        let mut s = Sums { n, ..Sums::default() };
        for b in blocks {
            s.r += b.r as f64;
            s.r2 += b.r2 as f64;
            s.a2 += b.a2 as f64;
            s.f += b.f as f64;
            s.f2 += b.f2 as f64;
            s.q4 += b.q4 as f64;
            s.a_max = s.a_max.max(b.a_max as f64);
            s.lift = s.lift.max(b.lift as f64);
            s.q_max = s.q_max.max(b.q_max as f64);
        }
        s
    }
}
