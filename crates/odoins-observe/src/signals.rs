//! Sensor streams turned into the smoothed quantities the detectors and
//! metrics use. Allocates once per analysis, never per sample.

#[cfg(test)]
use nalgebra::Vector3;
#[cfg(test)]
use odoins_strapdown::{ImuIncrement, SampleInterval};

/// The smoothing window and the noise statistics of its averages.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Window {
    pub dt: f64,
    /// Half window (samples).
    pub half: usize,
}

impl Window {
    pub fn new(dt: f64, window_s: f64) -> Self {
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

/// Smoothed per-sample signals: the batch reference of the streaming
/// analyser's (tests only). Sample `i` covers `[i·dt, (i+1)·dt]`.
#[cfg(test)]
#[derive(Debug, Clone)]
pub(crate) struct Signals {
    pub dt: f64,
    /// Half window (samples).
    pub half: usize,
    /// Moving average of `ω_ib^b` (rad/s).
    pub omega: Vec<Vector3<f64>>,
    /// Moving average of `f^b` (m/s²).
    pub f: Vec<Vector3<f64>>,
    /// Rate of change of the smoothed `f^b` (m/s³).
    pub f_dot: Vec<Vector3<f64>>,
    /// Rate of change of the smoothed `ω_ib^b` (rad/s²).
    pub omega_dot: Vec<Vector3<f64>>,
    /// Moving average of the odometer speed (m/s).
    pub y: Vec<f64>,
    /// Rate of change of the smoothed odometer speed (m/s²).
    pub y_dot: Vec<f64>,
}

/// Centred moving average of `x` over `2·half + 1` samples (shrunk at the ends).
#[cfg(test)]
fn moving_average<T>(x: &[T], half: usize) -> Vec<T>
where
    T: Copy
        + core::ops::Add<Output = T>
        + core::ops::Sub<Output = T>
        + core::ops::Mul<f64, Output = T>,
    T: Default,
{
    let n = x.len();
    let mut prefix = Vec::with_capacity(n + 1);
    prefix.push(T::default());
    let mut acc = T::default();
    for v in x {
        acc = acc + *v;
        prefix.push(acc);
    }
    (0..n)
        .map(|i| {
            let a = i.saturating_sub(half);
            let b = (i + half + 1).min(n);
            (prefix[b] - prefix[a]) * (1.0 / (b - a) as f64)
        })
        .collect()
}

/// Centred difference over the two adjacent half-windows: `(x̄[i+h] − x̄[i−h]) / (2h·dt)`.
#[cfg(test)]
fn rate_of_change<T>(x: &[T], half: usize, dt: f64) -> Vec<T>
where
    T: Copy + core::ops::Sub<Output = T> + core::ops::Mul<f64, Output = T>,
{
    let n = x.len();
    (0..n)
        .map(|i| {
            let a = i.saturating_sub(half);
            let b = (i + half).min(n - 1);
            let span = (b - a).max(1) as f64 * dt;
            (x[b] - x[a]) * (1.0 / span)
        })
        .collect()
}

#[cfg(test)]
impl Signals {
    pub fn new(
        imu: &[ImuIncrement],
        odo_speed_mps: &[f64],
        dt: SampleInterval,
        window_s: f64,
    ) -> Self {
        let dt = dt.seconds();
        let half = ((window_s / dt / 2.0).round() as usize).max(1);
        let omega_raw: Vec<Vector3<f64>> =
            imu.iter().map(|s| *s.dtheta_b.as_vector() / dt).collect();
        let f_raw: Vec<Vector3<f64>> = imu.iter().map(|s| *s.dv_b.as_vector() / dt).collect();
        let omega = moving_average(&omega_raw, half);
        let f = moving_average(&f_raw, half);
        let y = moving_average(odo_speed_mps, half);
        Self {
            dt,
            half,
            f_dot: rate_of_change(&f, half, dt),
            omega_dot: rate_of_change(&omega, half, dt),
            y_dot: rate_of_change(&y, half, dt),
            omega,
            f,
            y,
        }
    }

    pub fn len(&self) -> usize {
        self.omega.len()
    }

    fn window(&self) -> Window {
        Window {
            dt: self.dt,
            half: self.half,
        }
    }

    pub fn window_s(&self) -> f64 {
        self.window().window_s()
    }

    pub fn sigma_mean(&self, density: f64) -> f64 {
        self.window().sigma_mean(density)
    }

    pub fn sigma_rate(&self, density: f64) -> f64 {
        self.window().sigma_rate(density)
    }
}
