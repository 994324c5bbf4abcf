//! The f32 lane kernel: N lanes (each one chunk × vehicle variant) advance in
//! lock step so the compiler vectorises across lanes. One step is
//!
//! ```text
//! z ← z + (ST − I)·z + PR·s   (4×4 affine recursion, increment form)
//! r = |z3 − z1|, a = v·z2, f = a + v·mu·z4, q = 1 + f/((1+mu)g)
//! ```
//!
//! The increment form keeps `ST − I` (computed in f64) as the coefficient:
//! ST's diagonal is within 1e-3 of 1 at fine sampling, and rounding ST itself
//! to f32 would move the model's poles by ~1e-4 relative.
//!
//! The sums of r, a², f, f², q⁴ and max |a| go into per-lane
//! accumulators. Summation is cascaded and compensated: plain f32 partial sums
//! over at most [`BLOCK`] steps, Kahan-compensated f32 sums across blocks
//! within a segment, f64 across segments (on the host).
//!
//! Dispatch: an AVX-512 build (16 lanes, one vector), an AVX2+FMA build (16 lanes as two
//! 8-wide halves that hide the FMA latency) and a portable build (8 lanes, no
//! fused multiply-add), chosen at run time.

use super::transpose::{self, Interleave};
use super::Sums;

/// Accumulation target meaning "integrate, but keep nothing" (lead-in before
/// the first interval, padding lanes).
pub const NO_SLOT: u32 = u32::MAX;

/// Lanes of the AVX-512 build: one 16-wide vector per operation (32 lanes as
/// two vectors measured 35 % slower: register spills).
const AVX512_LANES: usize = 16;

/// Steps summed in plain f32 before a compensated add.
pub const BLOCK: usize = 32;

/// Steps of input transposed into the lane-interleaved buffer at a time.
const TILE: usize = 512;

/// A run of `len` consecutive steps whose sums go to output slot `slot`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Segment {
    pub len: u32,
    pub slot: u32,
}

/// One vehicle variant's coefficients in f32 (cast from the f64 discretisation).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct LaneCoeffs {
    /// ST − I.
    pub st_minus_i: [[f32; 4]; 4],
    pub pr: [f32; 4],
    /// Speed [m/s].
    pub v: f32,
    /// v·mu [m/s].
    pub v_mu: f32,
    /// 1/((1 + mu)·g) [s²/m].
    pub inv_static_load: f32,
    pub _pad: f32,
}

impl LaneCoeffs {
    pub fn new(d: &crate::model::Discrete, vehicle: &crate::model::Vehicle) -> Self {
        let mut st = [[0.0f32; 4]; 4];
        for i in 0..4 {
            for j in 0..4 {
                st[i][j] = (d.st[i][j] - if i == j { 1.0 } else { 0.0 }) as f32;
            }
        }
        LaneCoeffs {
            st_minus_i: st,
            pr: d.pr.map(|p| p as f32),
            v: d.v as f32,
            v_mu: (d.v * vehicle.mu) as f32,
            inv_static_load: (1.0 / vehicle.static_load()) as f32,
            _pad: 0.0,
        }
    }
}

/// One lane's work: its slope input, coefficients, start state and the
/// segments (summing to `input.len()`) its steps are accumulated into.
#[derive(Debug, Clone, Copy)]
pub struct Lane<'a> {
    pub input: &'a [f32],
    pub coeffs: &'a LaneCoeffs,
    pub z0: [f32; 4],
    /// Empty for every lane of a batch: integrate only (pass 1) and return
    /// the end states.
    pub segments: &'a [Segment],
}

/// Output of one batch: end state per lane, and `(lane, slot, sums)` for every
/// completed segment in lane order, then step order.
#[derive(Debug, Default)]
pub struct BatchOut {
    pub end_states: Vec<[f32; 4]>,
    pub sums: Vec<(usize, u32, Sums)>,
}

/// Lanes per batch of the build chosen for this CPU.
pub fn lanes_per_batch() -> usize {
    match isa() {
        Isa::Avx512 => AVX512_LANES,
        Isa::Avx2 => 16,
        Isa::Portable => 8,
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    Avx512,
    Avx2,
    Portable,
}

/// The instruction set the kernel dispatches to (override with
/// `TRRI_ISA=portable|avx2|avx512` for benchmarks and tests).
pub fn isa() -> Isa {
    static ISA: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
    *ISA.get_or_init(|| {
        let detected = detect();
        match std::env::var("TRRI_ISA").as_deref() {
            Ok("portable") => Isa::Portable,
            Ok("avx2") if detected != Isa::Portable => Isa::Avx2,
            _ => detected,
        }
    })
}

fn detect() -> Isa {
    #[cfg(target_arch = "x86_64")]
    {
        if is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("fma") {
            return Isa::Avx512;
        }
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            return Isa::Avx2;
        }
    }
    Isa::Portable
}

/// Runs up to [`lanes_per_batch`] lanes (the CPU twin of one GPU workgroup).
pub fn integrate_batch(lanes: &[Lane]) -> BatchOut {
    integrate_batch_with(isa(), lanes)
}

/// [`integrate_batch`] with an explicit instruction set (tests compare them).
pub fn integrate_batch_with(isa: Isa, lanes: &[Lane]) -> BatchOut {
    let isa = if isa == Isa::Portable { isa } else { detect().min_with(isa) };
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: only dispatched to when the CPU reports the features.
        Isa::Avx512 => unsafe { batch_avx512(lanes) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Isa::Avx2 => unsafe { batch_avx2(lanes) },
        _ => batch::<8, Separate, transpose::Scalar>(lanes),
    }
}

impl Isa {
    fn rank(self) -> u8 {
        match self {
            Isa::Portable => 0,
            Isa::Avx2 => 1,
            Isa::Avx512 => 2,
        }
    }
    /// The weaker of two instruction sets (never dispatch beyond the CPU).
    fn min_with(self, other: Isa) -> Isa {
        if self.rank() <= other.rank() {
            self
        } else {
            other
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn batch_avx512(lanes: &[Lane]) -> BatchOut {
    batch::<AVX512_LANES, Fused, transpose::Avx512>(lanes)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn batch_avx2(lanes: &[Lane]) -> BatchOut {
    batch::<16, Fused, transpose::Avx2>(lanes)
}

/// Multiply-add, fused where the build has FMA.
trait MulAdd {
    fn mul_add(a: f32, b: f32, c: f32) -> f32;
}
struct Fused;
struct Separate;
impl MulAdd for Fused {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}
impl MulAdd for Separate {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a * b + c
    }
}

/// Lane-major copies of the coefficients.
struct Coeffs<const N: usize> {
    /// ST − I.
    st: [[[f32; N]; 4]; 4],
    pr: [[f32; N]; 4],
    v: [f32; N],
    v_mu: [f32; N],
    inv_w: [f32; N],
}

/// Compensated running sums of one segment per lane.
#[derive(Clone, Copy)]
struct Acc<const N: usize> {
    sum: [[f32; N]; 5],
    comp: [[f32; N]; 5],
    a_max: [f32; N],
}

impl<const N: usize> Acc<N> {
    const ZERO: Self = Acc { sum: [[0.0; N]; 5], comp: [[0.0; N]; 5], a_max: [0.0; N] };

    /// Kahan-adds one block's plain partial sums.
    #[inline(always)]
    fn add_block(&mut self, part: &[[f32; N]; 5]) {
        for k in 0..5 {
            for l in 0..N {
                let y = part[k][l] - self.comp[k][l];
                let t = self.sum[k][l] + y;
                self.comp[k][l] = (t - self.sum[k][l]) - y;
                self.sum[k][l] = t;
            }
        }
    }

    fn take(&mut self, l: usize, n: u64) -> Sums {
        let v = |k: usize| self.sum[k][l] as f64 - self.comp[k][l] as f64;
        let s = Sums { n, r: v(0), a2: v(1), a_max: self.a_max[l] as f64, f: v(2), f2: v(3), q4: v(4) };
        for k in 0..5 {
            self.sum[k][l] = 0.0;
            self.comp[k][l] = 0.0;
        }
        self.a_max[l] = 0.0;
        s
    }
}

/// Advances all lanes over `input` (one interleaved row per step), adding the
/// signals into plain per-block partial sums. `ACC = false` integrates only.
#[inline(always)]
fn lane_step<const N: usize, M: MulAdd, const ACC: bool>(
    c: &Coeffs<N>,
    z: &mut [[f32; N]; 4],
    input: &[[f32; N]],
    part: &mut [[f32; N]; 5],
    a_max: &mut [f32; N],
) {
    for s in input {
        let mut n = [[0.0f32; N]; 4];
        for i in 0..4 {
            for l in 0..N {
                // Two short chains instead of one long one: the loop-carried
                // latency is mul + fma + add rather than four chained FMAs.
                let a = M::mul_add(c.st[i][1][l], z[1][l], c.st[i][0][l] * z[0][l]);
                let b = M::mul_add(c.st[i][3][l], z[3][l], M::mul_add(c.st[i][2][l], z[2][l], c.pr[i][l] * s[l]));
                n[i][l] = z[i][l] + (a + b);
            }
        }
        *z = n;
        if ACC {
            for l in 0..N {
                let r = (z[2][l] - z[0][l]).abs();
                let a = c.v[l] * z[1][l];
                let f = M::mul_add(c.v_mu[l], z[3][l], a);
                let q = M::mul_add(f, c.inv_w[l], 1.0);
                let q2 = q * q;
                part[0][l] += r;
                part[1][l] = M::mul_add(a, a, part[1][l]);
                part[2][l] += f;
                part[3][l] = M::mul_add(f, f, part[3][l]);
                part[4][l] += q2 * q2;
                a_max[l] = a_max[l].max(a.abs());
            }
        }
    }
}

/// Per-lane segment cursor.
struct Cursor<'a> {
    segments: &'a [Segment],
    next: usize,
    slot: u32,
    left: usize,
    len: usize,
}

impl<'a> Cursor<'a> {
    fn new(segments: &'a [Segment]) -> Self {
        let mut c = Cursor { segments, next: 0, slot: NO_SLOT, left: 0, len: 0 };
        c.advance();
        c
    }
    fn advance(&mut self) {
        // Skip empty segments; past the last one, the lane only pads.
        while self.next < self.segments.len() && self.segments[self.next].len == 0 {
            self.next += 1;
        }
        if let Some(s) = self.segments.get(self.next) {
            self.slot = s.slot;
            self.left = s.len as usize;
            self.len = s.len as usize;
            self.next += 1;
        } else {
            self.slot = NO_SLOT;
            self.left = usize::MAX;
            self.len = 0;
        }
    }
}

#[inline(always)]
fn batch<const N: usize, M: MulAdd, X: Interleave<N>>(lanes: &[Lane]) -> BatchOut {
    assert!(lanes.len() <= N, "batch of {} lanes exceeds the kernel's {N}", lanes.len());
    let zero = LaneCoeffs::default();
    let coeff = |l: usize| lanes.get(l).map_or(&zero, |lane| lane.coeffs);
    let mut c = Coeffs::<N> { st: [[[0.0; N]; 4]; 4], pr: [[0.0; N]; 4], v: [0.0; N], v_mu: [0.0; N], inv_w: [0.0; N] };
    let mut z = [[0.0f32; N]; 4];
    for l in 0..N {
        let k = coeff(l);
        for i in 0..4 {
            for j in 0..4 {
                c.st[i][j][l] = k.st_minus_i[i][j];
            }
            c.pr[i][l] = k.pr[i];
            z[i][l] = lanes.get(l).map_or(0.0, |lane| lane.z0[i]);
        }
        c.v[l] = k.v;
        c.v_mu[l] = k.v_mu;
        c.inv_w[l] = k.inv_static_load;
    }
    let steps = lanes.iter().map(|l| l.input.len()).max().unwrap_or(0);
    let accumulate = lanes.iter().any(|l| !l.segments.is_empty());
    let mut cursors: Vec<Cursor> = (0..N).map(|l| Cursor::new(lanes.get(l).map_or(&[][..], |lane| lane.segments))).collect();
    let mut acc = Acc::<N>::ZERO;
    let mut out = BatchOut::default();
    let mut tile = vec![[0.0f32; N]; TILE];
    let mut t0 = 0;
    while t0 < steps {
        let len = TILE.min(steps - t0);
        // Pass 1 right-aligns shorter inputs behind zeros (a zero state stays
        // zero under zero input) so every end state is at `steps`; pass 2
        // left-aligns and pads the tail, which lands in NO_SLOT.
        let window = |l: usize| -> Option<&[f32]> {
            let lane = lanes.get(l)?;
            let lead = if accumulate { 0 } else { steps - lane.input.len() };
            (t0 >= lead).then(|| lane.input.get(t0 - lead..t0 - lead + len)).flatten()
        };
        if let Some(full) = (0..N).map(window).collect::<Option<Vec<&[f32]>>>() {
            if full.iter().all(|s| std::ptr::eq(s.as_ptr(), full[0].as_ptr())) {
                // Lanes are vehicle variants of one chunk: broadcast, no transpose.
                for (row, &v) in tile[..len].iter_mut().zip(full[0]) {
                    *row = [v; N];
                }
            } else {
                let src: [&[f32]; N] = std::array::from_fn(|l| full[l]);
                // SAFETY: `batch` is instantiated with X only inside the
                // #[target_feature] function of X's instruction set.
                unsafe { X::fill(&mut tile[..len], &src, len) };
            }
        } else {
            for l in 0..N {
                let lane = lanes.get(l);
                let input = lane.map_or(&[][..], |lane| lane.input);
                let lead = if accumulate { 0 } else { steps - input.len() };
                for (k, row) in tile[..len].iter_mut().enumerate() {
                    let t = t0 + k;
                    row[l] = if t < lead { 0.0 } else { input.get(t - lead).copied().unwrap_or(0.0) };
                }
            }
        }
        let mut p = 0;
        while p < len {
            // Steps until the tile ends, a block fills or some lane's segment ends.
            let run = if accumulate { cursors.iter().map(|c| c.left).min().unwrap_or(usize::MAX) } else { usize::MAX };
            let run = run.min(len - p).min(BLOCK);
            let mut part = [[0.0f32; N]; 5];
            if accumulate {
                lane_step::<N, M, true>(&c, &mut z, &tile[p..p + run], &mut part, &mut acc.a_max);
                acc.add_block(&part);
                for (l, cur) in cursors.iter_mut().enumerate() {
                    if cur.left == usize::MAX {
                        continue;
                    }
                    cur.left -= run;
                    if cur.left == 0 {
                        let sums = acc.take(l, cur.len as u64);
                        if cur.slot != NO_SLOT {
                            out.sums.push((l, cur.slot, sums));
                        }
                        cur.advance();
                    }
                }
            } else {
                lane_step::<N, M, false>(&c, &mut z, &tile[p..p + run], &mut part, &mut acc.a_max);
            }
            p += run;
        }
        t0 += len;
    }
    out.end_states = (0..lanes.len()).map(|l| [z[0][l], z[1][l], z[2][l], z[3][l]]).collect();
    // Lane order, then step order: deterministic whatever the schedule.
    out.sums.sort_by_key(|&(l, _, _)| l);
    out
}
