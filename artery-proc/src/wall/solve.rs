//! The wall's solves: Newton (the shared driver of [`iga::newton`]) for static equilibrium
//! and generalized-α steps, and the linear policy (the kept Cholesky factor of the symmetric
//! part preconditions GMRES on the full tangent, [`iga::stale`]; LU when it is indefinite).

use super::*;

/// Parameters of the Newton iteration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonParams {
    /// Iterations allowed.
    pub max_iterations: usize,
    /// Converged when ‖R‖ ≤ rtol · max(‖R₀‖, ‖f_ext‖) + atol over the free dofs.
    pub rtol: f64,
    /// Absolute residual tolerance, in dyn.
    pub atol: f64,
    /// Also converged when an update ‖Δy‖ ≤ `dtol` ‖y‖ (the residual has reached its
    /// round-off floor).
    pub dtol: f64,
    /// Corrections made at least (1 for a warm start from an earlier iterate, so that its
    /// result follows its loads, not only the tolerance).
    pub min_iterations: usize,
}

impl NewtonParams {
    /// The shared driver's parameters: these tolerances and the growth line search (a trial
    /// that inverts an element or grows the residual a thousandfold is halved).
    pub fn driver(&self) -> newton::NewtonParams {
        newton::NewtonParams {
            max_iterations: self.max_iterations,
            rtol: self.rtol,
            atol: self.atol,
            dtol: self.dtol,
            min_iterations: self.min_iterations,
            floor: 0.0,
            line_search: LineSearch::Growth {
                factor: 1e3,
                max_halvings: 10,
            },
            lazy_tangent: false,
        }
    }
}

impl Default for NewtonParams {
    fn default() -> Self {
        Self {
            max_iterations: 25,
            rtol: 1e-9,
            atol: 0.0,
            dtol: 1e-13,
            min_iterations: 0,
        }
    }
}

/// What a Newton solve did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NewtonInfo {
    /// Residual norms over the free dofs, one per iteration (before its update).
    pub residuals: Vec<f64>,
    /// GMRES iterations, summed.
    pub krylov_iterations: usize,
    /// Seconds in assembly and in linear solves.
    pub seconds: (f64, f64),
}

/// The wall's residual and tangent within one solve, for the Newton driver.
pub(super) struct WallSystem<'w, 'a> {
    wall: &'w mut Wall,
    loads: &'a Loads,
    time: Time<'a>,
    free: Vec<bool>,
    has_p: bool,
    /// GMRES iterations, summed.
    krylov: usize,
    /// Seconds in assembly and in linear solves.
    seconds: (f64, f64),
}

impl<'w, 'a> WallSystem<'w, 'a> {
    fn new(wall: &'w mut Wall, loads: &'a Loads, time: Time<'a>) -> Self {
        let mut free = vec![true; wall.num_dofs()];
        for &d in &wall.fixed {
            free[d] = false;
        }
        Self {
            wall,
            loads,
            time,
            free,
            has_p: false,
            krylov: 0,
            seconds: (0.0, 0.0),
        }
    }
}

impl NonlinearSystem for WallSystem<'_, '_> {
    type Error = ArteryError;

    fn residual_len(&self) -> usize {
        self.wall.num_dofs()
    }

    /// R(y) and the tangents; R is zero on the constrained dofs; returns ‖f_ext‖.
    fn residual(&mut self, u: &[f64], r: &mut [f64], _: bool) -> Result<f64, ArteryError> {
        let t0 = std::time::Instant::now();
        let (fext_norm, has_p) = self.wall.residual_tangent(u, self.loads, self.time, r)?;
        self.has_p = has_p;
        for &d in &self.wall.fixed {
            r[d] = 0.0;
        }
        self.seconds.0 += t0.elapsed().as_secs_f64();
        Ok(fext_norm)
    }

    /// (αf K) Δy = −R on the free dofs.
    fn correction(&mut self, r: &[f64], du: &mut [f64]) -> Result<(), ArteryError> {
        let t1 = std::time::Instant::now();
        let w = &mut *self.wall;
        let mut rhs: Vec<f64> = r.iter().map(|x| -x).collect();
        let zeros = vec![0.0; w.fixed.len()];
        apply_dirichlet(&mut w.k, &mut rhs, &w.fixed, &zeros);
        zero_rows_cols(&mut w.kp, &self.free);
        for ((f, k), p) in w
            .full
            .values_mut()
            .iter_mut()
            .zip(w.k.values())
            .zip(w.kp.values())
        {
            *f = k + p;
        }
        du.iter_mut().for_each(|x| *x = 0.0);
        self.krylov += w.linear_solve(&rhs, du, self.has_p)?;
        self.seconds.1 += t1.elapsed().as_secs_f64();
        Ok(())
    }

    fn recoverable(&self, e: &ArteryError) -> bool {
        matches!(e, ArteryError::Inverted { .. })
    }
}

/// The stale-factor policy of the wall: GMRES(40) to 1e-12 (80 iterations at most) on the full
/// tangent, the factor refreshed after a solve that took more than 12 iterations.
pub(super) const STALE: StaleParams = StaleParams {
    gmres: GmresParams {
        restart: 40,
        rtol: 1e-12,
        atol: 0.0,
        max_iter: 80,
    },
    refactor_after: 12,
};

impl Wall {
    /// Static equilibrium under `loads`: Newton from the displacement in `u`, whose
    /// constrained entries are first set to their prescribed values.
    ///
    /// # Errors
    /// [`ArteryError::Newton`] with the residual history; [`ArteryError::Inverted`]; linear
    /// solver failures.
    pub fn solve_static(
        &mut self,
        u: &mut [f64],
        loads: &Loads,
        params: &NewtonParams,
    ) -> Result<NewtonInfo, ArteryError> {
        self.newton(u, loads, params, Time::Static)
    }

    /// One Newton iteration of a generalized-α step (assembly, linear solve, update of
    /// `next.u`), whether or not it converges: for profiling.
    ///
    /// # Errors
    /// Element and linear-solver errors.
    pub fn step_iteration(
        &mut self,
        prev: &State,
        next: &mut State,
        dt: f64,
        alpha: GenAlpha,
        loads: &Loads,
    ) -> Result<NewtonInfo, ArteryError> {
        self.impose(&mut next.u);
        let mut sys = WallSystem::new(self, loads, Time::Dynamic { prev, dt, alpha });
        let mut r = vec![0.0; sys.residual_len()];
        let mut du = vec![0.0; r.len()];
        sys.residual(&next.u, &mut r, true)?;
        sys.correction(&r, &mut du)?;
        for (x, d) in next.u.iter_mut().zip(&du) {
            *x += d;
        }
        Ok(NewtonInfo {
            residuals: vec![sys.norm(&r)],
            krylov_iterations: sys.krylov,
            seconds: sys.seconds,
        })
    }

    /// One generalized-α step from `prev` to `next` (its `u` holds the initial guess, e.g.
    /// [`predict`]); `loads` act at n+αf. On success `next.v` and `next.a` are updated.
    ///
    /// # Errors
    /// As [`solve_static`](Self::solve_static).
    pub fn step(
        &mut self,
        prev: &State,
        next: &mut State,
        dt: f64,
        alpha: GenAlpha,
        loads: &Loads,
        params: &NewtonParams,
    ) -> Result<NewtonInfo, ArteryError> {
        let info = self.newton(
            &mut next.u,
            loads,
            params,
            Time::Dynamic { prev, dt, alpha },
        )?;
        next.complete_step(prev, dt, alpha);
        Ok(info)
    }

    /// Sets the constrained entries of `u` to their prescribed values.
    pub(super) fn impose(&self, u: &mut [f64]) {
        assert_eq!(u.len(), self.num_dofs(), "displacement length");
        for (&d, &v) in self.fixed.iter().zip(&self.fixed_value) {
            u[d] = v;
        }
    }

    /// The shared Newton driver ([`iga::newton`]) on the wall's residual.
    pub(super) fn newton(
        &mut self,
        u: &mut [f64],
        loads: &Loads,
        params: &NewtonParams,
        time: Time<'_>,
    ) -> Result<NewtonInfo, ArteryError> {
        self.impose(u);
        let mut sys = WallSystem::new(self, loads, time);
        let result = newton::solve(&mut sys, u, &params.driver());
        let (krylov_iterations, seconds) = (sys.krylov, sys.seconds);
        match result {
            Ok(info) => Ok(NewtonInfo {
                residuals: info.residuals,
                krylov_iterations,
                seconds,
            }),
            Err(NewtonError::NoConvergence {
                iterations,
                residuals,
                detail,
            }) => Err(ArteryError::Newton {
                iterations,
                residuals,
                detail,
            }),
            Err(NewtonError::System(e)) => Err(e),
        }
    }

    /// Solves the full tangent (`self.full`) x = b: GMRES preconditioned by the kept Cholesky
    /// factor of the symmetric part `k` (directly when fresh and `k` is the whole tangent,
    /// `!has_p`); the LU of the full tangent once `k` was found indefinite. Returns GMRES's
    /// iterations.
    pub(super) fn linear_solve(
        &mut self,
        b: &[f64],
        x: &mut [f64],
        has_p: bool,
    ) -> Result<usize, ArteryError> {
        if self.lu.is_none() {
            match self.chol.solve(&self.full, &self.k, !has_p, b, x) {
                Ok(info) => return Ok(info.iterations),
                Err(IgaError::Factorization { .. }) => {}
                Err(e) => return Err(e.into()),
            }
        }
        // Indefinite symmetric part (or a previous fallback): LU of the full tangent.
        match &mut self.lu {
            Some(lu) => lu.factor(&self.full)?,
            None => self.lu = Some(SparseLu::new(&self.full)?),
        }
        x.copy_from_slice(b);
        self.lu.as_ref().expect("factored").solve_in_place(x);
        iga::clear_upper_simd_state();
        Ok(0)
    }
}

pub(super) fn zero_rows_cols(m: &mut SparseMatrix, free: &[bool]) {
    let pattern = m.pattern().clone();
    let (cp, ri) = (pattern.col_ptr(), pattern.row_idx());
    let vals = m.values_mut();
    for j in 0..free.len() {
        for k in cp[j]..cp[j + 1] {
            if !free[j] || !free[ri[k]] {
                vals[k] = 0.0;
            }
        }
    }
}
