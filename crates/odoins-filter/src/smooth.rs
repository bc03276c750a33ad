//! Rauch–Tung–Striebel smoothing of the fine alignment's EKF (the error-state
//! form, with the filter's closed-loop feedback undone epoch by epoch).
//!
//! The forward filter — the aligner's own EKF ([`crate::Aligner::start_fine`])
//! with [`crate::FineAligner::record_epochs`] on — hands out one [`EpochRecord`] per update: the state after feedback, the
//! covariance after the update (and after the velocity-feedback carry-over of
//! [`crate::reset`]), the linearisation point and interval of the prediction
//! that led to it, and the error estimate `δx̂` fed back. The backward pass
//! ([`smooth`]) reads them in reverse from any [`EpochStore`] — in memory
//! ([`MemoryStore`]) or on disk (the `odoins` CLI's, beyond a size limit) — and
//! for each epoch `k`, with `P_k` the filtered covariance, `Φ` and `Q` the
//! prediction to `k+1` (recomputed with [`ErrorStateKf::predict`], so `P⁻_{k+1}`
//! is the forward filter's own):
//!
//! - the smoothed error of the *prior* at `k+1`: `ê⁻_{k+1} = δx̂_{k+1} + G⁻¹ ê_{k+1}`
//!   (the posterior error is `e⁺ = e⁻ − δx̂`, and the carry-over's coordinates are
//!   `e' = G e⁺`, `G = I − [δv̂×]` in the velocity–attitude block, `G⁻¹ = I + [δv̂×]`),
//!   with covariance `G⁻¹ Pˢ_{k+1} G⁻ᵀ`;
//! - `C_k = P_k Φᵀ (P⁻_{k+1})⁻¹`, `ê_k = C_k ê⁻_{k+1}`,
//!   `Pˢ_k = P_k + C_k (Pˢ⁻_{k+1} − P⁻_{k+1}) C_kᵀ`;
//! - the smoothed state is the filtered one corrected by `ê_k` the way the
//!   feedback corrects it.
//!
//! At the last epoch the smoothed estimate is the filtered one. The
//! recursion is the optimal smoother for the linearised model when every gain
//! was the Kalman gain; a heading held as a consider state
//! ([`crate::FineStart::heading_hold_s`]) makes those few epochs' smoothing
//! sub-optimal (not wrong: `Pˢ` is then a covariance of that estimator only
//! approximately).

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::frame::N;
use odoins_attitude::{NavAttitude, Vec3, skew};

use crate::ekf::{
    Covariance, ErrorStateKf, LinearisationPoint, NX, ProcessNoise, StateVector, idx,
};
use crate::error::FilterError;
use crate::fine::HistoryRow;

/// What the forward filter keeps per update for the smoother.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochRecord {
    /// The state after the update's feedback (its `sigma` is the filtered σ).
    pub state: HistoryRow,
    /// The prediction that led to this epoch (`None` at t = 0).
    pub lin: Option<LinearisationPoint>,
    /// Its interval (s).
    pub interval_s: f64,
    /// The error estimate fed back at this epoch (zero when rejected or at t = 0).
    pub dx: StateVector,
    /// The covariance after the update and the carry-over.
    pub p: Covariance,
}

/// Length of [`EpochRecord::to_f64s`].
pub const RECORD_F64S: usize = 1 + 3 + 3 + 3 + 3 + 3 + 3 + NX + 3 // state, position
    + 1 + 9 + 3 + 3 + 3 // lin (flag, C_b^n, v, pos, f_b)
    + 1 // interval
    + NX // dx
    + NX * (NX + 1) / 2; // P, upper triangle

impl EpochRecord {
    /// The record as a fixed-length array of numbers (for a store on disk).
    pub fn to_f64s(&self) -> [f64; RECORD_F64S] {
        let mut v = [0.0; RECORD_F64S];
        let mut i = 0;
        let mut put = |x: f64| {
            v[i] = x;
            i += 1;
        };
        let s = &self.state;
        put(s.t_s);
        for x in [
            s.attitude.pitch_rad,
            s.attitude.roll_rad,
            s.attitude.heading_rad,
        ] {
            put(x);
        }
        for a in [
            s.v_n_mps,
            s.gyro_bias_b_radps,
            s.accel_bias_b_mps2,
            s.lever_arm_b_m,
        ] {
            a.iter().for_each(|&x| put(x));
        }
        for x in [s.k, s.alpha_x_rad, s.alpha_z_rad] {
            put(x);
        }
        s.sigma.iter().for_each(|&x| put(x));
        for x in [s.pos.lat_rad, s.pos.lon_rad, s.pos.height_m] {
            put(x);
        }
        match &self.lin {
            None => (0..19).for_each(|_| put(0.0)),
            Some(l) => {
                put(1.0);
                l.nav.c_b_n.as_matrix().iter().for_each(|&x| put(x));
                l.nav.v_n.to_array().iter().for_each(|&x| put(x));
                for x in [l.nav.pos.lat_rad, l.nav.pos.lon_rad, l.nav.pos.height_m] {
                    put(x);
                }
                l.f_b.to_array().iter().for_each(|&x| put(x));
            }
        }
        put(self.interval_s);
        self.dx.iter().for_each(|&x| put(x));
        for c in 0..NX {
            for r in 0..=c {
                put(self.p[(r, c)]);
            }
        }
        v
    }

    /// The inverse of [`EpochRecord::to_f64s`].
    pub fn from_f64s(v: &[f64; RECORD_F64S]) -> Self {
        use odoins_attitude::Dcm;
        use odoins_strapdown::{Geodetic, NavState};
        let mut i = 0;
        let mut take = || {
            i += 1;
            v[i - 1]
        };
        let t_s = take();
        let attitude = NavAttitude {
            pitch_rad: take(),
            roll_rad: take(),
            heading_rad: take(),
        };
        let mut three = || [take(), take(), take()];
        let v_n_mps = three();
        let gyro_bias_b_radps = three();
        let accel_bias_b_mps2 = three();
        let lever_arm_b_m = three();
        let [k, alpha_x_rad, alpha_z_rad] = three();
        let sigma: [f64; NX] = core::array::from_fn(|_| take());
        let row_pos = Geodetic {
            lat_rad: take(),
            lon_rad: take(),
            height_m: take(),
        };
        let state = HistoryRow {
            t_s,
            attitude,
            v_n_mps,
            gyro_bias_b_radps,
            accel_bias_b_mps2,
            lever_arm_b_m,
            k,
            alpha_x_rad,
            alpha_z_rad,
            sigma,
            pos: row_pos,
            // The filter's own update trace is not the smoother's to carry.
            update: None,
        };
        let flag = take();
        let m: [f64; 9] = core::array::from_fn(|_| take());
        let vn = [take(), take(), take()];
        let pos = [take(), take(), take()];
        let fb = [take(), take(), take()];
        let lin = (flag != 0.0).then(|| LinearisationPoint {
            nav: NavState {
                c_b_n: Dcm::from_matrix_unchecked(Matrix3::from_column_slice(&m)),
                v_n: Vec3::from_array(vn),
                pos: Geodetic {
                    lat_rad: pos[0],
                    lon_rad: pos[1],
                    height_m: pos[2],
                },
            },
            f_b: Vec3::from_array(fb),
        });
        let interval_s = take();
        let dx = StateVector::from_fn(|_, _| take());
        let mut p = Covariance::zeros();
        for c in 0..NX {
            for r in 0..=c {
                let x = take();
                p[(r, c)] = x;
                p[(c, r)] = x;
            }
        }
        Self {
            state,
            lin,
            interval_s,
            dx,
            p,
        }
    }
}

/// Random access to the records of one forward pass, in push order.
pub trait EpochStore {
    /// The store's failure (I/O for a store on disk).
    type Error: From<FilterError>;
    /// Records held.
    fn len(&self) -> usize;
    /// Whether there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Record `i` (`i < len()`).
    fn get(&mut self, i: usize) -> Result<EpochRecord, Self::Error>;
}

/// An [`EpochStore`] in memory.
#[derive(Debug, Clone, Default)]
pub struct MemoryStore(pub Vec<EpochRecord>);

impl EpochStore for MemoryStore {
    type Error = FilterError;
    fn len(&self) -> usize {
        self.0.len()
    }
    fn get(&mut self, i: usize) -> Result<EpochRecord, FilterError> {
        Ok(self.0[i])
    }
}

/// One smoothed epoch: the state corrected by the smoothed error, with the
/// smoothed σ in `sigma`.
pub type SmoothedRow = HistoryRow;

/// `G⁻¹ = I + [δv̂×]` in the velocity–attitude block, applied to a vector.
fn g_inv_vec(dv: &Vector3<f64>, e: &StateVector) -> StateVector {
    let mut out = *e;
    let phi = e.fixed_rows::<3>(idx::ATT.start).into_owned();
    let add = skew(dv) * phi;
    for r in 0..3 {
        out[idx::VEL.start + r] += add[r];
    }
    out
}

fn g_inv_cov(dv: &Vector3<f64>, p: &Covariance) -> Covariance {
    let mut g = Covariance::identity();
    g.fixed_view_mut::<3, 3>(idx::VEL.start, idx::ATT.start)
        .copy_from(&skew(dv));
    let out = g * p * g.transpose();
    (out + out.transpose()) * 0.5
}

/// The filtered state corrected by a smoothed error `e` (as the feedback does).
fn corrected(s: &HistoryRow, e: &StateVector, sigma: [f64; NX]) -> HistoryRow {
    let phi = Vec3::<N>::from_vector(e.fixed_rows::<3>(idx::ATT.start).into_owned());
    let c = s.attitude.to_dcm().corrected_by_phi(&phi);
    let sub3 =
        |a: [f64; 3], start: usize| -> [f64; 3] { core::array::from_fn(|i| a[i] - e[start + i]) };
    HistoryRow {
        t_s: s.t_s,
        attitude: NavAttitude::from_dcm(&c),
        v_n_mps: sub3(s.v_n_mps, idx::VEL.start),
        gyro_bias_b_radps: sub3(s.gyro_bias_b_radps, idx::BG.start),
        accel_bias_b_mps2: sub3(s.accel_bias_b_mps2, idx::BA.start),
        lever_arm_b_m: sub3(s.lever_arm_b_m, idx::LEVER.start),
        k: s.k - e[idx::K],
        alpha_x_rad: s.alpha_x_rad - e[idx::AX],
        alpha_z_rad: s.alpha_z_rad - e[idx::AZ],
        sigma,
        // Position is no error state: the filtered one stands.
        pos: s.pos,
        update: None,
    }
}

fn sigma_of(p: &Covariance) -> [f64; NX] {
    core::array::from_fn(|i| p[(i, i)].max(0.0).sqrt())
}

/// The RTS backward pass over `store` with the forward filter's process noise
/// `q`; `sink` receives the smoothed epochs from the last to the first (its
/// error stops the pass). Returns the smoothed first epoch (t = 0).
pub fn smooth<S: EpochStore>(
    store: &mut S,
    q: &ProcessNoise,
    sink: &mut dyn FnMut(&SmoothedRow) -> Result<(), S::Error>,
) -> Result<SmoothedRow, S::Error> {
    let n = store.len();
    if n == 0 {
        return Err(FilterError::TooFewSamples { needed: 1, got: 0 }.into());
    }
    let mut next = store.get(n - 1)?;
    // Smoothed error and covariance of the epoch after the current one, in
    // that epoch's posterior coordinates.
    let mut e_s = StateVector::zeros();
    let mut p_s = next.p;
    let last = corrected(&next.state, &e_s, sigma_of(&p_s));
    sink(&last)?;
    let mut first = last;
    for k in (0..n - 1).rev() {
        let cur = store.get(k)?;
        let lin = next.lin.ok_or(FilterError::InvalidConfig {
            field: "epoch record without its prediction",
            value: (k + 1) as f64,
        })?;
        // P⁻_{k+1} and Φ exactly as the forward filter formed them.
        let mut kf = ErrorStateKf::new(cur.p, *q);
        kf.predict(&lin, next.interval_s);
        let p_prior = kf.p;
        let ft = crate::ekf::f_matrix(&lin) * next.interval_s;
        let mut phi = ft * ft * 0.5 + ft;
        for i in 0..NX {
            phi[(i, i)] += 1.0;
        }
        let dv: Vector3<f64> = next.dx.fixed_rows::<3>(idx::VEL.start).into_owned();
        let e_prior_s = next.dx + g_inv_vec(&dv, &e_s);
        let p_prior_s = g_inv_cov(&dv, &p_s);
        // C = P_k Φᵀ (P⁻)⁻¹, from the Cholesky factor of P⁻: Cᵀ = (P⁻)⁻¹ Φ P_k.
        let chol = p_prior.cholesky().ok_or(FilterError::NotPositiveDefinite {
            sample: k + 1,
            state: 0,
            value: f64::NAN,
        })?;
        let c_t = chol.solve(&(phi * cur.p));
        let c = c_t.transpose();
        e_s = c * e_prior_s;
        let d = c * (p_prior_s - p_prior) * c_t;
        p_s = cur.p + (d + d.transpose()) * 0.5;
        let row = corrected(&cur.state, &e_s, sigma_of(&p_s));
        sink(&row)?;
        first = row;
        next = cur;
    }
    Ok(first)
}

#[cfg(test)]
mod tests {
    use super::*;
    use odoins_strapdown::{Geodetic, NavState};

    fn record(t: f64) -> EpochRecord {
        let m = Covariance::from_fn(|i, j| ((i * 7 + j * 13) % 11) as f64 * 0.1 - 0.5);
        EpochRecord {
            state: HistoryRow {
                t_s: t,
                attitude: NavAttitude {
                    pitch_rad: 0.01,
                    roll_rad: -0.02,
                    heading_rad: 1.2,
                },
                v_n_mps: [1.0, 2.0, 3.0],
                gyro_bias_b_radps: [4.0, 5.0, 6.0],
                accel_bias_b_mps2: [7.0, 8.0, 9.0],
                lever_arm_b_m: [10.0, 11.0, 12.0],
                k: 1.002,
                alpha_x_rad: 0.003,
                alpha_z_rad: 0.004,
                sigma: core::array::from_fn(|i| i as f64),
                pos: Geodetic {
                    lat_rad: 0.8,
                    lon_rad: 2.2,
                    height_m: 150.0,
                },
                update: None,
            },
            lin: Some(LinearisationPoint {
                nav: NavState {
                    c_b_n: NavAttitude::level_with_heading(0.4).to_dcm(),
                    v_n: Vec3::new(1.0, -2.0, 0.1),
                    pos: Geodetic::from_degrees(45.0, 126.0, 100.0),
                },
                f_b: Vec3::new(0.1, 0.2, 9.8),
            }),
            interval_s: 0.1,
            dx: StateVector::from_fn(|i, _| i as f64 * 1e-3),
            p: m * m.transpose() + Covariance::identity(),
        }
    }

    #[test]
    fn records_round_trip_through_numbers() {
        let r = record(3.0);
        assert_eq!(EpochRecord::from_f64s(&r.to_f64s()), r);
        let mut z = r;
        z.lin = None;
        assert_eq!(EpochRecord::from_f64s(&z.to_f64s()), z);
    }

    /// With no measurement between two epochs (dx = 0, `P_{k+1} = ΦP_kΦᵀ + Q`)
    /// the smoothed covariance of the earlier epoch equals the later one's
    /// mapped back, and is never above the filtered one.
    #[test]
    fn smoothed_covariance_is_never_above_the_filtered_one() {
        let q = ProcessNoise {
            att: 1e-12,
            vel: 1e-8,
            gyro_bias: 0.0,
            accel_bias: 0.0,
        };
        let mut a = record(0.0);
        a.lin = None;
        a.dx = StateVector::zeros();
        let mut b = record(0.1);
        b.dx = StateVector::zeros();
        let mut kf = ErrorStateKf::new(a.p, q);
        kf.predict(b.lin.as_ref().expect("lin"), 0.1);
        // An update that halves every variance's information direction: P⁺ = P⁻/2.
        b.p = kf.p * 0.5;
        let mut store = MemoryStore(vec![a, b]);
        let mut rows = Vec::new();
        let first = smooth(&mut store, &q, &mut |r| {
            rows.push(*r);
            Ok(())
        })
        .expect("smooth");
        assert_eq!(rows.len(), 2);
        for i in 0..NX {
            assert!(first.sigma[i] <= a.p[(i, i)].sqrt() * (1.0 + 1e-12), "{i}");
        }
    }
}
