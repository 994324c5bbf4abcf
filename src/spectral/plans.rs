//! FFT plans (real and complex) shared by the process's threads, and
//! per-thread buffers and Welch estimators. Planning a length computes its
//! twiddles (a sine and a cosine each): when every run planned its own, that
//! cost as much as the transforms (11 % of a spectral job's CPU time at 25 mm
//! sampling); planned once per thread, it was still 3.5 % of a fleet-only
//! job, each thread planning the same lengths.

use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use realfft::{RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};

use super::Welch;

/// The transform length of a piece of `n` samples: `n` itself where its
/// prime factors are all at most 7 (the whole intervals of a job, such as
/// 40 000 = 2⁶·5⁴ samples of a km at 25 mm), else the least `c·2^e ≥ n`
/// with `c` one of the 7-smooth [`LADDER`] (9 lengths an octave, at most
/// 14 % of zero padding, 6 % on average). A run's last interval and a
/// sub-run's pieces have any length: padded, their bins sample the same
/// spectrum more finely (Parseval still holds, see `add_bins`), no
/// transform needs Bluestein's algorithm, and a job plans a few lengths an
/// octave for them. Padding to the next 7-smooth length instead planned
/// one length per odd interval, 119 of a 64-run job's 202 at 25 mm, each
/// computing its twiddles: 13 % of a fleet-only spectral job, more than
/// all its transforms.
///
/// ```
/// use trri::spectral::plans::transform_len;
/// assert_eq!(transform_len(40_000), 40_000); // 2⁶·5⁴
/// assert_eq!(transform_len(39_989), 40_960); // a prime: 20·2¹¹
/// assert_eq!(transform_len(38_131), 40_960);
/// assert_eq!(transform_len(11), 16);
/// assert_eq!(transform_len(12), 12);
/// ```
pub fn transform_len(n: usize) -> usize {
    let smooth = |mut m: usize| {
        for p in [2, 3, 5, 7] {
            while m.is_multiple_of(p) {
                m /= p;
            }
        }
        m == 1
    };
    let n = n.max(1);
    if smooth(n) {
        return n;
    }
    let mut octave = 1;
    loop {
        if let Some(c) = LADDER.iter().find(|&&c| c * octave >= n) {
            return c * octave;
        }
        octave *= 2;
    }
}

/// The 7-smooth numbers of one octave, `[16, 32)`: the lengths odd pieces
/// are padded to, times a power of two.
pub const LADDER: [usize; 9] = [16, 18, 20, 21, 24, 25, 27, 28, 30];

/// Most samples of FFT lengths kept planned, per kind (a plan holds about 16
/// bytes per sample: ≤ 32 MB). Fixed-length intervals give a few lengths per
/// job, the full ones and each run's last one; past the limit the cache
/// starts afresh, so memory stays bounded whatever the lengths.
const MAX_PLANNED_SAMPLES: usize = 1 << 21;

/// Most Welch segment lengths a thread keeps (ISO 8608 uses powers of two up
/// to 2¹⁶, TRRI one length).
const MAX_WELCH_LENGTHS: usize = 24;

/// A planner and the plans it made, by length.
struct Planned<P, T: ?Sized> {
    new_planner: fn() -> P,
    planner: P,
    plans: HashMap<usize, Arc<T>>,
    samples: usize,
}

impl<P, T: ?Sized> Planned<P, T> {
    fn new(new_planner: fn() -> P) -> Self {
        Planned { new_planner, planner: new_planner(), plans: HashMap::new(), samples: 0 }
    }

    /// The plan of length `n`, made by `plan` on a miss.
    fn get(&mut self, n: usize, plan: impl FnOnce(&mut P, usize) -> Arc<T>) -> Arc<T> {
        if let Some(p) = self.plans.get(&n) {
            return p.clone();
        }
        if self.samples + n > MAX_PLANNED_SAMPLES {
            // The planner caches the inner transforms too: start both afresh.
            *self = Planned::new(self.new_planner);
        }
        let p = plan(&mut self.planner, n);
        self.plans.insert(n, p.clone());
        self.samples += n;
        p
    }
}

type RealPlans = Planned<RealFftPlanner<f64>, dyn RealToComplex<f64>>;
type ComplexPlans = Planned<FftPlanner<f32>, dyn Fft<f32>>;

fn real_plans() -> &'static Mutex<RealPlans> {
    static PLANS: OnceLock<Mutex<RealPlans>> = OnceLock::new();
    PLANS.get_or_init(|| Mutex::new(Planned::new(RealFftPlanner::new)))
}

fn complex_plans() -> &'static Mutex<ComplexPlans> {
    static PLANS: OnceLock<Mutex<ComplexPlans>> = OnceLock::new();
    PLANS.get_or_init(|| Mutex::new(Planned::new(FftPlanner::new)))
}

/// A thread's input and scratch buffers for complex transforms.
#[derive(Default)]
struct Buffers {
    buf: Vec<Complex<f32>>,
    scratch: Vec<Complex<f32>>,
}

thread_local! {
    static BUFFERS: RefCell<Buffers> = RefCell::new(Buffers::default());
    static WELCH: RefCell<HashMap<usize, Welch>> = RefCell::new(HashMap::new());
}

/// The forward real FFT of length `n`, planned once per process.
pub fn real_fft(n: usize) -> Arc<dyn RealToComplex<f64>> {
    // A poisoned lock still holds whole plans: a panic cannot leave one half made.
    real_plans().lock().unwrap_or_else(|p| p.into_inner()).get(n, |planner, n| planner.plan_fft_forward(n))
}

/// Runs `f` with the forward complex FFT of length `n` in f32 (the fleet's
/// pair transforms, [`crate::spectral::fleet::NodePower::add_pair`]; planned once per
/// process, within the same bound as the real ones), a buffer to fill with
/// its input and its scratch, both this thread's and kept for its next call.
pub fn with_complex_fft<R>(n: usize, f: impl FnOnce(&dyn Fft<f32>, &mut Vec<Complex<f32>>, &mut [Complex<f32>]) -> R) -> R {
    let plan = complex_plans().lock().unwrap_or_else(|p| p.into_inner()).get(n, |planner, n| planner.plan_fft_forward(n));
    BUFFERS.with_borrow_mut(|b| {
        let need = plan.get_inplace_scratch_len();
        if b.scratch.len() < need {
            b.scratch.resize(need, Complex::default());
        }
        let Buffers { buf, scratch } = b;
        f(&*plan, buf, &mut scratch[..need])
    })
}

/// Runs `f` with this thread's Welch estimator of segment length `nfft`.
pub fn with_welch<R>(nfft: usize, f: impl FnOnce(&mut Welch) -> R) -> R {
    WELCH.with_borrow_mut(|cache| {
        if !cache.contains_key(&nfft) && cache.len() >= MAX_WELCH_LENGTHS {
            cache.clear();
        }
        f(cache.entry(nfft).or_insert_with(|| Welch::new(nfft)))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_length_is_planned_once_per_process_and_the_cache_stays_bounded() {
        let a = real_fft(1000);
        assert!(Arc::ptr_eq(&a, &real_fft(1000)), "the second request reuses the plan");
        let other = std::thread::spawn(|| real_fft(1000)).join().unwrap();
        assert!(Arc::ptr_eq(&a, &other), "another thread reuses it too");
        // Lengths past the limit start the cache afresh instead of growing it.
        for n in 0..40 {
            real_fft(100_000 + n);
        }
        assert!(real_plans().lock().unwrap().samples <= MAX_PLANNED_SAMPLES);
    }

    #[test]
    fn complex_plans_are_shared_and_each_threads_buffers_kept() {
        let first = with_complex_fft(1000, |fft, buf, _| {
            buf.resize(1000, Complex::default());
            fft.len()
        });
        assert_eq!(first, 1000);
        with_complex_fft(1000, |_, buf, _| assert_eq!(buf.len(), 1000, "the buffer comes back as it was left"));
        std::thread::spawn(|| with_complex_fft(1000, |_, buf, _| assert!(buf.is_empty(), "a thread's own buffer"))).join().unwrap();
        assert!(complex_plans().lock().unwrap().plans.contains_key(&1000));
    }

    #[test]
    fn welch_estimators_are_reused_by_length() {
        let first = with_welch(256, |w| w as *const Welch);
        assert_eq!(first, with_welch(256, |w| w as *const Welch));
        assert_eq!(with_welch(512, |w| w.nfft()), 512);
    }
}
