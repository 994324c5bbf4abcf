//! `psd.parquet` (`trri run --psd`, SPEC §8): one row per interval, wheel
//! path and band of spatial frequency, with the band's Gd and the power law
//! fitted to the interval's bands. Keyed like the other files (run_id, the
//! passthrough columns, interval_index), with the interval's route measure
//! where the runs have one.

use std::sync::Arc;

use arrow_array::{ArrayRef, Float64Array, UInt32Array};
use arrow_schema::{DataType, FieldRef};

use super::job_columns::RunMilepost;
use super::localized_files::{field, repeat_value, repeated_text, text, OptionalPart};
use super::{OutputError, PSD_FILE};
use crate::indices::results::{PathKind, PathSpectrum, RunResult};
use crate::indices::road_spectrum::{bands, Band, BandWidth};

/// Writer of `psd.parquet`.
pub struct PsdSink {
    part: OptionalPart,
    bands: Vec<Band>,
    milepost: bool,
}

impl PsdSink {
    /// Opens the file for spectra in `width` bands; `milepost_unit`: the runs' `start_mp` unit (adds `from_mp`/`to_mp`).
    pub fn create(
        staging: &super::publish::Staging,
        passthrough: &[FieldRef],
        milepost_unit: Option<&str>,
        width: BandWidth,
    ) -> Result<Self, OutputError> {
        let mut f = vec![field("run_id", DataType::Utf8, false, None, "the run's id")];
        f.extend(passthrough.iter().map(|p| p.as_ref().clone()));
        f.push(field("interval_index", DataType::UInt32, false, None, "the interval's number in the run (as in intervals.parquet)"));
        f.push(field("from_m", DataType::Float64, false, Some("m"), "the interval's start station"));
        f.push(field("to_m", DataType::Float64, false, Some("m"), "the interval's end station"));
        if let Some(u) = milepost_unit {
            f.push(field("from_mp", DataType::Float64, true, Some(u), "route measure of the interval's start"));
            f.push(field("to_mp", DataType::Float64, true, Some(u), "route measure of the interval's end"));
        }
        f.push(field("wheel_path", DataType::Utf8, false, None, "left or right"));
        let what = match width {
            BandWidth::Octave => "octave",
            BandWidth::Third => "third-octave",
        };
        f.push(field(
            "band_centre_cycles_per_m",
            DataType::Float64,
            false,
            Some("cycles/m"),
            &format!("the ISO 8608 {what} band's centre"),
        ));
        f.push(field("band_lower_cycles_per_m", DataType::Float64, false, Some("cycles/m"), "the band's lower edge (inclusive)"));
        f.push(field("band_upper_cycles_per_m", DataType::Float64, false, Some("cycles/m"), "the band's upper edge (exclusive)"));
        f.push(field(
            "gd_m3",
            DataType::Float64,
            true,
            Some("m^3"),
            "displacement PSD Gd averaged over the band: the interval's power in the band over its width (null: the interval is too short \
             for the band, or the band reaches past the Nyquist frequency)",
        ));
        f.push(field(
            "fit_gd_n0_m3",
            DataType::Float64,
            true,
            Some("m^3"),
            "Gd(n0) at n0 = 0.1 cycles/m of the power law Gd(n0)·(n/n0)^-w fitted to the interval's bands (weighted by their frequencies)",
        ));
        f.push(field("fit_waviness", DataType::Float64, true, None, "the fitted power law's exponent w (ISO 8608's reference road: 2)"));
        Ok(PsdSink { part: OptionalPart::open(staging, PSD_FILE, f)?, bands: bands(width), milepost: milepost_unit.is_some() })
    }

    /// Appends one run's spectra.
    pub fn write_run(
        &mut self,
        run_id: &str,
        passthrough: &[ArrayRef],
        result: &RunResult,
        milepost: Option<&RunMilepost>,
    ) -> Result<(), OutputError> {
        let nb = self.bands.len();
        let n = result.spectra.len() * nb;
        if n == 0 {
            return Ok(());
        }
        let path = self.part.path.clone();
        let mut cols: Vec<ArrayRef> = vec![repeated_text(Some(run_id), n)];
        for a in passthrough {
            cols.push(repeat_value(a, n, &path)?);
        }
        let per_band =
            |f: &dyn Fn(&PathSpectrum) -> f64| -> Vec<f64> { result.spectra.iter().flat_map(|s| std::iter::repeat_n(f(s), nb)).collect() };
        cols.push(Arc::new(UInt32Array::from(
            result.spectra.iter().flat_map(|s| std::iter::repeat_n(s.interval as u32, nb)).collect::<Vec<_>>(),
        )));
        let from = per_band(&|s| result.intervals[s.interval].from_m);
        let to = per_band(&|s| result.intervals[s.interval].to_m);
        if self.milepost {
            let at =
                |x: &[f64]| -> ArrayRef { Arc::new(Float64Array::from(x.iter().map(|&s| milepost.map(|m| m.at(s))).collect::<Vec<_>>())) };
            let (a, b) = (at(&from), at(&to));
            cols.push(Arc::new(Float64Array::from(from)));
            cols.push(Arc::new(Float64Array::from(to)));
            cols.push(a);
            cols.push(b);
        } else {
            cols.push(Arc::new(Float64Array::from(from)));
            cols.push(Arc::new(Float64Array::from(to)));
        }
        let path = |k: PathKind| if k == PathKind::Left { "left" } else { "right" };
        cols.push(text(result.spectra.iter().flat_map(|s| std::iter::repeat_n(Some(path(s.wheel_path)), nb))));
        type Edge = fn(&Band) -> f64;
        let edges: [Edge; 3] = [|b| b.centre, |b| b.lower, |b| b.upper];
        for e in edges {
            cols.push(Arc::new(Float64Array::from(result.spectra.iter().flat_map(|_| self.bands.iter().map(e)).collect::<Vec<_>>())));
        }
        cols.push(Arc::new(Float64Array::from(result.spectra.iter().flat_map(|s| s.spectrum.gd.iter().copied()).collect::<Vec<_>>())));
        let fit = |f: fn(&crate::indices::road_spectrum::PowerLaw) -> f64| -> ArrayRef {
            Arc::new(Float64Array::from(
                result.spectra.iter().flat_map(|s| std::iter::repeat_n(s.spectrum.fit.as_ref().map(f), nb)).collect::<Vec<_>>(),
            ))
        };
        cols.push(fit(|p| p.gd_n0));
        cols.push(fit(|p| p.w));
        self.part.write(cols)
    }

    /// Closes the file; its name and rows for the set's manifest.
    pub fn finish(mut self, config_json: &str) -> Result<super::publish::SetFile, OutputError> {
        self.part.finish(config_json)
    }
}
