//! The simulation run: truth integration, exact increments, sensor errors.

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::{Dcm, MountingAngles, NavAttitude, RAD_PER_ARCMIN, RAD_PER_ARCSEC, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha12Rng;
use rand_distr::StandardNormal;

use crate::earth::{self, Position, STANDARD_GRAVITY_MPS2};
use crate::error::SimError;
use crate::output::{
    GnssSample, ImuSample, ManoeuvreSpan, OdoSample, SimOutput, TruthParams, TruthSample,
};
use crate::scenario::{GnssConfig, ImuErrors, Scenario};
use crate::trajectory::{Kinematics, Trajectory};

/// Gauss–Legendre 3-point nodes and weights on [−1, 1] (exact for degree 5).
/// On one smooth piece of a 10 ms interval the quadrature error is of order
/// `h⁷ f⁽⁶⁾ / 2 016 000`, far below the ~1e-15 rounding of the increment for
/// segments of a second or longer; `GL3_VS_GL5` in the tests measures it.
/// The middle node is the interval's midpoint, which the position RK4 step
/// evaluates anyway, so an interval inside one piece costs two new
/// trajectory evaluations, not three.
pub(crate) const GL3: [(f64, f64); 3] = [
    (-0.774_596_669_241_483_4, 5.0 / 9.0),
    (0.0, 8.0 / 9.0),
    (0.774_596_669_241_483_4, 5.0 / 9.0),
];

/// Boundaries closer than this to an epoch count as on it (s).
const BOUNDARY_EPS_S: f64 = 1e-9;

/// Independent noise streams: switching one sensor's noise on or off never
/// changes another sensor's noise realisation.
const STREAM_GYRO: u64 = 1;
const STREAM_ACCEL: u64 = 2;
const STREAM_ODO: u64 = 3;
const STREAM_GNSS: u64 = 4;

fn position(p: &Vector3<f64>) -> Position {
    Position {
        lat_rad: p.x,
        lon_rad: p.y,
        height_m: p.z,
    }
}

/// `(ω_ib^b, f^b)` of the exact ENU kinematics, eqs. (1)–(2) with truth
/// values: `ω_ib^b = ω_nb^b + C_n^b (ω_ie^n + ω_en^n)`,
/// `f^b = C_n^b (v̇^n + (2ω_ie^n + ω_en^n) × v^n − g^n)`.
pub(crate) fn inertial_rates(
    k: &Kinematics,
    c_a_b: &Matrix3<f64>,
    p: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let (w_ie, w_en, g_n) = earth::navigation_terms(&position(p), &k.v_p_n);
    let c_n_b = c_a_b * k.c_a_n.transpose();
    let omega_ib_b = c_a_b * k.omega_na_a + c_n_b * (w_ie + w_en);
    let f_b = c_n_b * (k.v_dot_p_n + (2.0 * w_ie + w_en).cross(&k.v_p_n) - g_n);
    (omega_ib_b, f_b)
}

/// Geodetic position integration by classic RK4. The state is the offset
/// from the start position, so that 60 000 additions of ~1e-8 rad steps do
/// not lose the ~1e-16 rad (1e-9 m) per step that adding to ~0.8 rad would.
/// `v_n` is an explicit function of time (the drive); only the Earth geometry
/// couples it to the position.
pub(crate) struct PositionIntegrator {
    origin: Vector3<f64>,
}

impl PositionIntegrator {
    pub(crate) fn new(origin: Vector3<f64>) -> Self {
        Self { origin }
    }
    /// `[L, λ, h]` of an offset.
    pub(crate) fn absolute(&self, d: &Vector3<f64>) -> Vector3<f64> {
        self.origin + d
    }
    /// Rate of the offset for a velocity.
    pub(crate) fn rate(&self, d: &Vector3<f64>, v_n: &Vector3<f64>) -> Vector3<f64> {
        earth::position_rate(&position(&self.absolute(d)), v_n)
    }
    /// One RK4 step of length `h`, given the rate at its start and the
    /// velocities at its middle and end (the simulator evaluates those once
    /// and reuses them for the increments and the truth record); returns the
    /// new offset and its rate.
    pub(crate) fn step_with(
        &self,
        d: &Vector3<f64>,
        ddot: &Vector3<f64>,
        h: f64,
        v_mid: &Vector3<f64>,
        v_end: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let k2 = self.rate(&(d + 0.5 * h * ddot), v_mid);
        let k3 = self.rate(&(d + 0.5 * h * k2), v_mid);
        let k4 = self.rate(&(d + h * k3), v_end);
        let d1 = d + h / 6.0 * (ddot + 2.0 * k2 + 2.0 * k3 + k4);
        (d1, self.rate(&d1, v_end))
    }
}

/// Cubic Hermite interpolation of the position inside one step (`σ ∈ [0, 1]`).
fn hermite(
    p0: &Vector3<f64>,
    m0: &Vector3<f64>,
    p1: &Vector3<f64>,
    m1: &Vector3<f64>,
    h: f64,
    s: f64,
) -> Vector3<f64> {
    let (s2, s3) = (s * s, s * s * s);
    p0 * (2.0 * s3 - 3.0 * s2 + 1.0)
        + m0 * (h * (s3 - 2.0 * s2 + s))
        + p1 * (3.0 * s2 - 2.0 * s3)
        + m1 * (h * (s3 - s2))
}

/// One IMU interval of the truth: its end points, the position step's end
/// values and rates (for the Hermite interpolation inside it) and the
/// kinematics at its midpoint (already evaluated for the position step).
pub(crate) struct Interval<'k> {
    pub t0: f64,
    pub t1: f64,
    pub p0: Vector3<f64>,
    pub pdot0: Vector3<f64>,
    pub p1: Vector3<f64>,
    pub pdot1: Vector3<f64>,
    pub k_mid: &'k Kinematics,
}

/// Exact increments `(Δθ, Δv)` of one interval: Gauss–Legendre with `rule`
/// on each smooth piece of it (segment boundaries split it, so no node sees
/// a jump in a higher derivative). `bi` is the index of the first boundary
/// not yet passed; it only moves forward, intervals must come in order.
pub(crate) fn exact_increments<const Q: usize>(
    tr: &Trajectory,
    c_a_b: &Matrix3<f64>,
    integ: &PositionIntegrator,
    boundaries: &[f64],
    bi: &mut usize,
    iv: &Interval<'_>,
    rule: &[(f64, f64); Q],
) -> (Vector3<f64>, Vector3<f64>) {
    let (t0, t1) = (iv.t0, iv.t1);
    let mut dtheta = Vector3::zeros();
    let mut dv = Vector3::zeros();
    let mut a = t0;
    loop {
        while *bi < boundaries.len() && boundaries[*bi] <= a + BOUNDARY_EPS_S {
            *bi += 1;
        }
        let b = match boundaries.get(*bi) {
            Some(&tb) if tb < t1 - BOUNDARY_EPS_S => tb,
            _ => t1,
        };
        let piece = tr.piece_at(0.5 * (a + b));
        let (mid, half) = (0.5 * (a + b), 0.5 * (b - a));
        // One piece spans the whole interval: its midpoint node is `k_mid`.
        let whole = a == t0 && b >= t1;
        for &(x, w) in rule {
            let t = mid + half * x;
            let kin = if whole && x == 0.0 {
                *iv.k_mid
            } else {
                tr.eval_in(piece, t)
            };
            let pt = hermite(
                &iv.p0,
                &iv.pdot0,
                &iv.p1,
                &iv.pdot1,
                t1 - t0,
                (t - t0) / (t1 - t0),
            );
            let (w_ib, f_b) = inertial_rates(&kin, c_a_b, &integ.absolute(&pt));
            dtheta += w_ib * (w * half);
            dv += f_b * (w * half);
        }
        if b >= t1 {
            return (dtheta, dv);
        }
        a = b;
    }
}

/// `I + S` from scale factors (ppm) and misalignments (arcsec, `[xy, xz, yx, yz, zx, zy]`).
fn scale_misalignment(sf_ppm: &[f64; 3], mis_arcsec: &[f64; 6]) -> Matrix3<f64> {
    let m = mis_arcsec.map(|x| x * RAD_PER_ARCSEC);
    Matrix3::new(
        1.0 + sf_ppm[0] * 1e-6,
        m[0],
        m[1],
        m[2],
        1.0 + sf_ppm[1] * 1e-6,
        m[3],
        m[4],
        m[5],
        1.0 + sf_ppm[2] * 1e-6,
    )
}

fn normal3(rng: &mut ChaCha12Rng) -> Vector3<f64> {
    Vector3::new(
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
    )
}

/// First-order Gauss–Markov process per axis, exactly discretised:
/// `b_k = φ b_{k−1} + σ √(1 − φ²) w_k`, `φ = exp(−dt/τ)`, started in steady state.
struct GaussMarkov {
    phi: f64,
    drive: f64,
    state: Vector3<f64>,
}

impl GaussMarkov {
    fn new(sigma: f64, tau_s: f64, dt: f64, rng: &mut ChaCha12Rng) -> Self {
        if sigma == 0.0 {
            return Self {
                phi: 0.0,
                drive: 0.0,
                state: Vector3::zeros(),
            };
        }
        let phi = (-dt / tau_s).exp();
        Self {
            phi,
            drive: sigma * (1.0 - phi * phi).sqrt(),
            state: sigma * normal3(rng),
        }
    }
    fn step(&mut self, rng: &mut ChaCha12Rng) -> Vector3<f64> {
        let b = self.state;
        if self.drive != 0.0 {
            self.state = self.phi * self.state + self.drive * normal3(rng);
        }
        b
    }
}

/// Quantiser with carried remainder: outputs whole quanta, never loses the rest.
struct Quantiser<const D: usize> {
    quantum: f64,
    carry: [f64; D],
}

impl<const D: usize> Quantiser<D> {
    fn new(quantum: f64) -> Self {
        Self {
            quantum,
            carry: [0.0; D],
        }
    }
    fn apply(&mut self, x: [f64; D]) -> [f64; D] {
        if self.quantum == 0.0 {
            return x;
        }
        let mut out = [0.0; D];
        for i in 0..D {
            let total = self.carry[i] + x[i];
            out[i] = self.quantum * (total / self.quantum).floor();
            self.carry[i] = total - out[i];
        }
        out
    }
}

/// The error model of one IMU triad (gyro or accelerometer).
struct TriadErrors {
    scale: Matrix3<f64>,
    bias: Vector3<f64>,
    white_sigma: f64,
    markov: GaussMarkov,
    quant: Quantiser<3>,
    rng: ChaCha12Rng,
}

impl TriadErrors {
    fn apply(&mut self, exact: &Vector3<f64>, dt: f64) -> Vector3<f64> {
        let markov = self.markov.step(&mut self.rng);
        let white = normal3(&mut self.rng) * (self.white_sigma * dt.sqrt());
        let y = self.scale * exact + (self.bias + markov) * dt + white;
        Vector3::from(self.quant.apply([y.x, y.y, y.z]))
    }
}

fn rng(seed: u64, stream: u64) -> ChaCha12Rng {
    let mut r = ChaCha12Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

struct SiImu {
    gyro_bias: Vector3<f64>,
    accel_bias: Vector3<f64>,
    arw: f64,
    vrw: f64,
    gyro_gm: f64,
    accel_gm: f64,
    gyro_q: f64,
}

fn si_imu(imu: &ImuErrors) -> SiImu {
    let dph = core::f64::consts::PI / 180.0 / 3600.0;
    let ug = 1e-6 * STANDARD_GRAVITY_MPS2;
    SiImu {
        gyro_bias: Vector3::from(imu.gyro_drift_deg_per_h) * dph,
        accel_bias: Vector3::from(imu.accel_bias_ug) * ug,
        // °/√h → rad/√s: √h = 60 √s.
        arw: imu.gyro_arw_deg_per_sqrt_h.to_radians() / 60.0,
        vrw: imu.accel_vrw_ug_per_sqrt_hz * ug,
        gyro_gm: imu.gyro_bias_instability_deg_per_h * dph,
        accel_gm: imu.accel_bias_instability_ug * ug,
        gyro_q: imu.gyro_quantum_arcsec * RAD_PER_ARCSEC,
    }
}

/// Simulates a scenario: truth, exact IMU increments with sensor errors, and
/// odometer readings, deterministically from `seed`.
///
/// Errors only if the scenario is invalid ([`Scenario::validate`]).
pub fn simulate(s: &Scenario, seed: u64) -> Result<SimOutput, SimError> {
    let n = s.sample_count()?;
    let rate = s.rate_hz;
    let dt = 1.0 / rate;
    let epoch = |k: usize| k as f64 / rate;

    let [mx, my, mz] = s.odometer.mounting_arcmin;
    let mounting = MountingAngles {
        alpha_x_rad: mx * RAD_PER_ARCMIN,
        alpha_y_rad: my * RAD_PER_ARCMIN,
        alpha_z_rad: mz * RAD_PER_ARCMIN,
    };
    let c_b_a = *mounting.c_b_m().as_matrix();
    let c_a_b = c_b_a.transpose();
    let l_b = Vector3::from(s.odometer.lever_arm_m);
    let k_odo = s.odometer.scale_factor_k;
    let tr = Trajectory::new(s, &c_b_a, &l_b);
    let boundaries: Vec<f64> = tr.boundaries().collect();

    let si = si_imu(&s.imu);
    let mut gyro_rng = rng(seed, STREAM_GYRO);
    let mut accel_rng = rng(seed, STREAM_ACCEL);
    let gyro_markov = GaussMarkov::new(
        si.gyro_gm,
        s.imu.gyro_bias_correlation_time_s,
        dt,
        &mut gyro_rng,
    );
    let accel_markov = GaussMarkov::new(
        si.accel_gm,
        s.imu.accel_bias_correlation_time_s,
        dt,
        &mut accel_rng,
    );
    let mut gyro = TriadErrors {
        scale: scale_misalignment(
            &s.imu.gyro_scale_factor_ppm,
            &s.imu.gyro_misalignment_arcsec,
        ),
        bias: si.gyro_bias,
        white_sigma: si.arw,
        markov: gyro_markov,
        quant: Quantiser::new(si.gyro_q),
        rng: gyro_rng,
    };
    let mut accel = TriadErrors {
        scale: scale_misalignment(
            &s.imu.accel_scale_factor_ppm,
            &s.imu.accel_misalignment_arcsec,
        ),
        bias: si.accel_bias,
        white_sigma: si.vrw,
        markov: accel_markov,
        quant: Quantiser::new(s.imu.accel_quantum_mps),
        rng: accel_rng,
    };
    let mut odo_rng = rng(seed, STREAM_ODO);
    let odo_speed_sigma = s.odometer.speed_noise_mps;
    let odo_dist_sigma = s.odometer.speed_noise_mps * dt;
    let mut pulses = Quantiser::<1>::new(s.odometer.distance_per_pulse_m);
    let delay = s.odometer.delay_s;

    let truth_at = |t: f64, k: &Kinematics, p: &Vector3<f64>| {
        let c_b_n: Dcm<_, _> = Dcm::from_matrix_unchecked(k.c_a_n * c_b_a);
        TruthSample {
            t_s: t,
            pos: position(p),
            v_n: Vec3::from_vector(k.v_p_n),
            attitude: NavAttitude::from_dcm(&c_b_n),
            c_b_n,
            omega_nb_b: Vec3::from_vector(c_a_b * k.omega_na_a),
        }
    };

    let loc = &s.location;
    let integ = PositionIntegrator::new(Vector3::new(
        loc.lat_deg.to_radians(),
        loc.lon_deg.to_radians(),
        loc.height_m,
    ));
    let mut p = Vector3::zeros();
    let k0 = tr.eval(0.0);
    let mut pdot = integ.rate(&p, &k0.v_p_n);
    let mut truth = Vec::with_capacity(n + 1);
    let mut imu = Vec::with_capacity(n);
    let mut odo = Vec::with_capacity(n);
    truth.push(truth_at(0.0, &k0, &integ.absolute(&p)));
    let mut bi = 0;
    let mut d_prev = tr.distance_m(-delay);
    for k in 1..=n {
        let (t0, t1) = (epoch(k - 1), epoch(k));
        let t_mid = 0.5 * (t0 + t1);
        let k_mid = tr.eval(t_mid);
        let k_end = tr.eval(t1);
        let (p1, pdot1) = integ.step_with(&p, &pdot, t1 - t0, &k_mid.v_p_n, &k_end.v_p_n);

        let iv = Interval {
            t0,
            t1,
            p0: p,
            pdot0: pdot,
            p1,
            pdot1,
            k_mid: &k_mid,
        };
        let (dtheta, dv) = exact_increments(&tr, &c_a_b, &integ, &boundaries, &mut bi, &iv, &GL3);
        let dtheta_meas = gyro.apply(&dtheta, dt);
        let dv_meas = accel.apply(&dv, dt);
        imu.push(ImuSample {
            t_s: t1,
            dtheta_b: Vec3::from_vector(dtheta_meas),
            dv_b: Vec3::from_vector(dv_meas),
        });

        let speed_noise: f64 = odo_rng.sample(StandardNormal);
        let dist_noise: f64 = odo_rng.sample(StandardNormal);
        let d_now = tr.distance_m(t1 - delay);
        let [dist] = pulses.apply([(d_now - d_prev) / k_odo + odo_dist_sigma * dist_noise]);
        d_prev = d_now;
        odo.push(OdoSample {
            t_s: t1,
            speed_mps: tr.speed_mps(t1 - delay) / k_odo + odo_speed_sigma * speed_noise,
            dist_m: dist,
        });

        truth.push(truth_at(t1, &k_end, &integ.absolute(&p1)));
        p = p1;
        pdot = pdot1;
    }

    let gnss = match &s.gnss {
        Some(g) => gnss_fixes(g, rate, &truth, seed),
        None => Vec::new(),
    };

    let to_rows = |m: &Matrix3<f64>| {
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x = m[(i, j)];
            }
        }
        r
    };
    let truth_params = TruthParams {
        seed,
        gyro_bias_b_radps: Vec3::from_vector(si.gyro_bias),
        accel_bias_b_mps2: Vec3::from_vector(si.accel_bias),
        gyro_scale_misalignment: to_rows(&gyro.scale),
        accel_scale_misalignment: to_rows(&accel.scale),
        gyro_arw_rad_per_sqrt_s: si.arw,
        accel_vrw_mps_per_sqrt_s: si.vrw,
        gyro_bias_instability_radps: si.gyro_gm,
        gyro_bias_correlation_time_s: s.imu.gyro_bias_correlation_time_s,
        accel_bias_instability_mps2: si.accel_gm,
        accel_bias_correlation_time_s: s.imu.accel_bias_correlation_time_s,
        gyro_quantum_rad: si.gyro_q,
        accel_quantum_mps: s.imu.accel_quantum_mps,
        odometer_k: k_odo,
        mounting,
        lever_arm_b_m: Vec3::from_vector(l_b),
        odometer_speed_noise_mps: odo_speed_sigma,
        odometer_distance_noise_m: odo_dist_sigma,
        odometer_distance_per_pulse_m: s.odometer.distance_per_pulse_m,
        odometer_delay_s: delay,
    };
    let manoeuvres = tr
        .manoeuvres()
        .into_iter()
        .map(|(kind, start_s, end_s)| ManoeuvreSpan {
            kind,
            start_s,
            end_s,
        })
        .collect();
    Ok(SimOutput {
        rate_hz: rate,
        imu,
        odo,
        truth,
        truth_params,
        manoeuvres,
        gnss,
    })
}

/// The GNSS fixes of a drive from its truth (every `rate_hz / g.rate_hz`-th
/// epoch from `t = 0`), with the errors of [`GnssConfig`]. The antenna sits at
/// `r_P + C_b^n l` and moves at `v_P^n + C_b^n (ω_nb^b × l)`, the prediction of
/// `odoins_filter::gnss` with true values.
fn gnss_fixes(g: &GnssConfig, rate_hz: f64, truth: &[TruthSample], seed: u64) -> Vec<GnssSample> {
    let mut rng = rng(seed, STREAM_GNSS);
    let every = (rate_hz / g.rate_hz).round().max(1.0) as usize;
    let dt_fix = every as f64 / rate_hz;
    let l = Vector3::from(g.lever_arm_m);
    let course_sigma = g.course_sigma_deg.to_radians();
    // The height error: an offset of the position σ, then a random walk whose
    // 1 s increment has σ `vertical_speed_sigma_mps` (see `GnssConfig`).
    let mut dh: f64 = g.position_sigma_m * rng.sample::<f64, _>(StandardNormal);
    let step_h = g.vertical_speed_sigma_mps * dt_fix.sqrt();
    let mut out = Vec::with_capacity(truth.len() / every + 1);
    for (k, tr) in truth.iter().enumerate().step_by(every) {
        if k > 0 {
            dh += step_h * rng.sample::<f64, _>(StandardNormal);
        }
        let c = *tr.c_b_n.as_matrix();
        let arm_n = c * l;
        let v = tr.v_n.as_vector() + c * tr.omega_nb_b.as_vector().cross(&l);
        let (w_e, w_n, w_s, w_c): (f64, f64, f64, f64) = (
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
        );
        let east = arm_n.x + g.position_sigma_m * w_e;
        let north = arm_n.y + g.position_sigma_m * w_n;
        let (r_m, r_n) = earth::radii_m(tr.pos.lat_rad);
        let h = tr.pos.height_m;
        let lat = tr.pos.lat_rad + north / (r_m + h);
        let lon = tr.pos.lon_rad + east / ((r_n + h) * tr.pos.lat_rad.cos());
        // The receiver's velocity error is Cartesian (a Doppler solution):
        // Gaussian along the track with the speed's σ and across it with
        // `s σ_χ`; speed and course are that noisy velocity's polar form, as
        // a receiver reports them (see `GnssConfig::course_sigma_deg`).
        let s_true = v.x.hypot(v.y);
        let (along_e, along_n) = if s_true > 0.0 {
            (v.x / s_true, v.y / s_true)
        } else {
            (0.0, 1.0)
        };
        let (e_a, e_c) = (g.speed_sigma_mps * w_s, s_true * course_sigma * w_c);
        let v_e = v.x + e_a * along_e + e_c * along_n;
        let v_n = v.y + e_a * along_n - e_c * along_e;
        let speed = v_e.hypot(v_n);
        let course = v_e.atan2(v_n).rem_euclid(core::f64::consts::TAU);
        out.push(GnssSample {
            t_s: tr.t_s,
            lat_deg: lat.to_degrees(),
            lon_deg: lon.to_degrees(),
            height_m: h + arm_n.z + dh,
            speed_mps: speed,
            // (`rem_euclid` can round up to exactly 2π.)
            course_deg: course.to_degrees() % 360.0,
        });
    }
    out
}
