//! Sensor streams turned into the smoothed quantities the detectors and
//! metrics use. Allocates once per analysis, never per sample.

/// The smoothing window and the noise statistics of its averages.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Window {
    pub dt: f64,
    /// Half window (samples).
    pub half: usize,
}

impl Window {
    pub(crate) fn new(dt: f64, window_s: f64) -> Self {
        Self {
            dt,
            half: ((window_s / dt / 2.0).round() as usize).max(1),
        }
    }

    /// The averaging time of one moving average (s).
    pub fn window_s(&self) -> f64 {
        (2 * self.half + 1) as f64 * self.dt
    }

    /// 1σ of a moving average of white noise of density `d` (unit/√s).
    pub fn sigma_mean(&self, density: f64) -> f64 {
        density / self.window_s().sqrt()
    }

    /// 1σ of the rate of change of such an average.
    pub fn sigma_rate(&self, density: f64) -> f64 {
        // Two nearly independent averages 2h samples apart.
        core::f64::consts::SQRT_2 * self.sigma_mean(density) / (2 * self.half) as f64 / self.dt
    }
}
