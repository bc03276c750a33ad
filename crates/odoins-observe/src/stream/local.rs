//! The local cross-check as a stream: PWCS stacks under way from the start of
//! a constant-attitude segment, each waiting for the coarse attitude of that
//! segment before its pieces are linearised.

use nalgebra::{Matrix3, Vector3};
use odoins_attitude::frame::{B, N};
use odoins_attitude::{Dcm, rotation_vector_to_matrix};
use odoins_strapdown::earth::earth_rate_n;

use crate::config::ObserveConfig;
use crate::pwcs::{PwcsStack, coarse_attitude};
use crate::stream::classifier::{Closed, K_T1, K_T2};
use crate::stream::smoother::Record;

/// A PWCS stack under way from the start of one constant-attitude segment.
#[derive(Debug, Clone)]
pub(crate) struct PwcsRun {
    pub start: usize,
    /// Samples per piece.
    piece: usize,
    /// Samples averaged at most for the coarse attitude.
    coarse_max: usize,
    /// Still averaging the start segment for the coarse attitude.
    averaging: bool,
    sum_f: Vector3<f64>,
    sum_w: Vector3<f64>,
    n_avg: usize,
    /// `C_b^n` at the start, once known.
    c0: Option<Dcm<B, N>>,
    /// `C_{b(0)}^{b(start)}`: body attitude at the start relative to the first sample.
    c_start_b0: Matrix3<f64>,
    pub notes: Vec<String>,
    /// Pieces waiting for `c0`.
    pending: Vec<Piece>,
    piece_first: usize,
    /// `C_{b(t)}^{b(0)}`, `ω̄` and `ȳ` at the first sample of the open piece.
    piece_head: Option<(Matrix3<f64>, Vector3<f64>, f64)>,
    piece_f: Vec<Vector3<f64>>,
    pub stack: PwcsStack,
}

#[derive(Debug, Clone, Copy)]
struct Piece {
    first: usize,
    c_b_b0: Matrix3<f64>,
    omega: Vector3<f64>,
    y: f64,
    f_mid: Vector3<f64>,
    len: usize,
}

impl PwcsRun {
    fn new(
        c: usize,
        c_b_b0: &Matrix3<f64>,
        piece: usize,
        coarse_max: usize,
        cfg: &ObserveConfig,
        dt: f64,
    ) -> Self {
        Self {
            start: c,
            piece,
            coarse_max,
            averaging: true,
            sum_f: Vector3::zeros(),
            sum_w: Vector3::zeros(),
            n_avg: 0,
            c0: None,
            c_start_b0: *c_b_b0,
            notes: Vec::new(),
            pending: Vec::with_capacity(coarse_max / piece + 2),
            piece_first: c,
            piece_head: None,
            piece_f: Vec::with_capacity(piece),
            stack: PwcsStack::new(cfg, dt),
        }
    }

    fn capacity(&self) -> usize {
        self.pending.capacity() + self.piece_f.capacity()
    }

    /// Fixes the coarse attitude from the samples averaged so far and
    /// linearises the pieces that waited for it.
    fn fix_coarse(&mut self, cfg: &ObserveConfig) {
        self.averaging = false;
        let nf = self.n_avg.max(1) as f64;
        let (f, w) = (self.sum_f / nf, self.sum_w / nf);
        let dt = self.stack.dt();
        let span = (
            self.start as f64 * dt,
            (self.start + self.n_avg) as f64 * dt,
        );
        let c0 = coarse_attitude(&f, &w, span, cfg.position.lat_rad, &mut self.notes);
        self.c0 = Some(c0);
        let pending = core::mem::take(&mut self.pending);
        for p in &pending {
            self.add_piece(cfg, p);
        }
        self.pending = pending;
        self.pending.clear();
    }

    fn add_piece(&mut self, cfg: &ObserveConfig, p: &Piece) {
        let c0 = self.c0.expect("coarse attitude fixed");
        let dt = self.stack.dt();
        // C_b^n(t) = E(t) C_b^n(start) C_{b(t)}^{b(start)}, E the Earth rotation since the start.
        let w_ie_n = earth_rate_n(cfg.position.lat_rad).into_vector();
        let e = rotation_vector_to_matrix(&(-w_ie_n * (dt * (p.first - self.start) as f64)));
        let body = self.c_start_b0.transpose() * p.c_b_b0;
        let c = Dcm::<B, N>::from_matrix_unchecked(e * c0.as_matrix() * body).orthonormalized();
        self.stack
            .add_piece(cfg, &c, &p.omega, p.y, &p.f_mid, p.len);
    }

    /// Sample `c` (record `r`, body attitude `c_b_b0` relative to the first sample).
    fn take(&mut self, cfg: &ObserveConfig, r: &Record, c: usize, c_b_b0: &Matrix3<f64>) {
        if self.averaging {
            self.sum_f += r.f;
            self.sum_w += r.omega;
            self.n_avg += 1;
        }
        if self.piece_head.is_none() {
            self.piece_first = c;
            self.piece_head = Some((*c_b_b0, r.omega, r.y));
            self.piece_f.clear();
        }
        self.piece_f.push(r.f);
        if self.piece_f.len() == self.piece {
            let (cb, omega, y) = self.piece_head.take().expect("set above");
            let p = Piece {
                first: self.piece_first,
                c_b_b0: cb,
                omega,
                y,
                f_mid: self.piece_f[self.piece / 2],
                len: self.piece,
            };
            if self.c0.is_some() {
                self.add_piece(cfg, &p);
            } else {
                self.pending.push(p);
            }
        }
        if self.averaging && self.n_avg >= self.coarse_max {
            self.fix_coarse(cfg);
        }
    }

    /// Ends the run at `end` (one past the last sample): fixes the coarse
    /// attitude if still averaging and adds the last, partial piece.
    fn finish(&mut self, cfg: &ObserveConfig, end: usize) {
        if self.averaging {
            self.fix_coarse(cfg);
        }
        if let Some((cb, omega, y)) = self.piece_head.take() {
            let len = end - self.piece_first;
            let p = Piece {
                first: self.piece_first,
                c_b_b0: cb,
                omega,
                y,
                f_mid: self.piece_f[len / 2],
                len,
            };
            self.add_piece(cfg, &p);
        }
    }
}

/// The candidate PWCS runs: from the first steady run (once it reaches the
/// minimum length it is the start), and from the first TYPE1 segment as a
/// fallback for drives without a steady run.
#[derive(Debug, Clone)]
pub(crate) struct LocalRuns {
    piece: usize,
    coarse_max: usize,
    dt: f64,
    pwcs: Option<PwcsRun>,
    pwcs_t1: Option<PwcsRun>,
    pwcs_t2: Option<PwcsRun>,
    seen_t1: bool,
}

impl LocalRuns {
    pub fn new(piece: usize, coarse_max: usize, dt: f64) -> Self {
        Self {
            piece,
            coarse_max,
            dt,
            pwcs: None,
            pwcs_t1: None,
            pwcs_t2: None,
            seen_t1: false,
        }
    }

    pub fn capacity(&self) -> usize {
        [&self.pwcs, &self.pwcs_t1, &self.pwcs_t2]
            .into_iter()
            .flatten()
            .map(PwcsRun::capacity)
            .sum()
    }

    fn runs(&mut self) -> impl Iterator<Item = &mut PwcsRun> {
        [&mut self.pwcs, &mut self.pwcs_t1, &mut self.pwcs_t2]
            .into_iter()
            .flatten()
    }

    /// A segment of kind `k` opened at `c`.
    pub fn segment_started(
        &mut self,
        k: usize,
        c: usize,
        c_b_b0: &Matrix3<f64>,
        cfg: &ObserveConfig,
    ) {
        if self.pwcs.is_some() {
            return;
        }
        let new = || PwcsRun::new(c, c_b_b0, self.piece, self.coarse_max, cfg, self.dt);
        if k == K_T2 {
            self.pwcs_t2 = Some(new());
        } else if k == K_T1 && !self.seen_t1 {
            self.seen_t1 = true;
            self.pwcs_t1 = Some(new());
        }
    }

    /// A segment closed: a run that started with it stops averaging; a run
    /// that started with a dropped (too short) steady run goes.
    pub fn segment_closed(&mut self, closed: &Closed, cfg: &ObserveConfig) {
        for run in self.runs() {
            if run.start == closed.first && run.averaging {
                run.fix_coarse(cfg);
            }
        }
        if closed.segment.is_none()
            && self
                .pwcs_t2
                .as_ref()
                .is_some_and(|r| r.start == closed.first)
        {
            self.pwcs_t2 = None;
        }
    }

    /// Sample `c`; `steady_start`: the open steady run has just reached the
    /// minimum length, so it is the start of the cross-check.
    pub fn sample(
        &mut self,
        cfg: &ObserveConfig,
        r: &Record,
        c: usize,
        c_b_b0: &Matrix3<f64>,
        steady_start: bool,
    ) {
        if self.pwcs.is_none() && steady_start {
            self.pwcs = self.pwcs_t2.take();
            self.pwcs_t1 = None;
        }
        for run in self.runs() {
            run.take(cfg, r, c, c_b_b0);
        }
    }

    /// Ends the stream at `end`: the run of the cross-check, if any.
    pub fn finish(&mut self, cfg: &ObserveConfig, end: usize) -> Option<PwcsRun> {
        if self.pwcs.is_none() {
            self.pwcs = self.pwcs_t1.take();
        }
        let mut run = self.pwcs.take()?;
        run.finish(cfg, end);
        Some(run)
    }
}
