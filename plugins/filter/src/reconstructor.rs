//! The filter as a [`Reconstructor`]: the interface every tool drives.

use crate::{Ekf, FilterError};
use vislink_core::{ComponentKind, CoreError, Feature, MeasurementReport, Reconstructor};

impl Reconstructor for Ekf {
    fn initialize(
        &mut self,
        t: f64,
        state: &[f64],
        configuration: &[f64],
    ) -> Result<(), CoreError> {
        Ekf::initialize(self, t, state, configuration).map_err(FilterError::into_core)
    }

    fn predict(&mut self, inputs: &[f64], period: f64) -> Result<(), CoreError> {
        Ekf::predict(self, inputs, period).map_err(FilterError::into_core)
    }

    fn set_configuration(&mut self, configuration: &[f64]) -> Result<(), CoreError> {
        Ekf::set_configuration(self, configuration).map_err(FilterError::into_core)
    }

    /// Fuses the measured components where `mask` is true ([`Ekf::update`]); a hidden
    /// component in the mask (a depth) is refused: the measurement model is the image.
    fn apply_measurement(
        &mut self,
        values: &[f64],
        mask: &[bool],
    ) -> Result<MeasurementReport, CoreError> {
        if let Some(index) = (0..self.dim.min(mask.len()))
            .find(|&i| mask[i] && self.mean.feature().component_kind(i) == ComponentKind::Hidden)
        {
            return Err(CoreError::Unsupported {
                what: "a measurement of a hidden component (a depth)",
                by: format!(
                    "the filter, for component {} (its measurement model is the image)",
                    self.mean.feature().component_name(index)
                ),
            });
        }
        let report = self
            .update(values, Some(mask))
            .map_err(FilterError::into_core)?;
        let largest_nis = (0..self.groups.len())
            .filter(|&g| {
                self.group_components(g)
                    .is_some_and(|c| c.iter().any(|&k| mask[k]))
            })
            // A statistic that is not a number overflowed: infinite.
            .map(|g| match self.group_nis[g] {
                d if d.is_nan() => f64::INFINITY,
                d => d,
            })
            .reduce(f64::max);
        Ok(MeasurementReport {
            flagged: report.flagged,
            largest_nis,
        })
    }

    fn state(&self) -> &[f64] {
        self.mean.state()
    }

    fn configuration(&self) -> &[f64] {
        self.mean.configuration()
    }

    fn time(&self) -> f64 {
        self.mean.time()
    }

    fn feature(&self) -> &dyn Feature {
        self.mean.feature()
    }

    fn evaluations(&self) -> u64 {
        self.mean.evaluations()
    }

    fn covariance(&self) -> Option<&[f64]> {
        Some(self.state_covariance())
    }
}
