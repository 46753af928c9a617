//! Newton (the shared driver of [`iga::newton`]) on the fluid's residual, steady solves and
//! generalized-α steps (with halving of a failing step), and the residual's assembly.

use super::*;

/// Parameters of Newton's method.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonParams {
    /// Iterations allowed.
    pub max_iter: usize,
    /// Stop when ‖R‖ ≤ rtol ‖R₀‖ (R₀ the residual of the predictor) …
    pub rtol: f64,
    /// … or ‖R‖ ≤ atol.
    pub atol: f64,
    /// The linear solver.
    pub linear: LinearSolver,
    /// How many times a failing time step may be halved ([`FluidSolver::step`]); 0: a step
    /// that fails is an error.
    pub substeps: usize,
    /// Halvings taken from the start, without trying the step whole ([`FluidSolver::step`]):
    /// a coupling window whose first iterations needed sub-steps keeps them, so that every
    /// iteration of the window solves the same discrete equations.
    pub halvings: usize,
}

impl Default for NewtonParams {
    fn default() -> Self {
        Self {
            max_iter: 20,
            rtol: 1e-8,
            atol: 1e-12,
            linear: LinearSolver::Gmres(GmresParams {
                restart: 100,
                rtol: 1e-6,
                atol: 0.0,
                max_iter: 2000,
            }),
            substeps: 0,
            halvings: 0,
        }
    }
}

impl NewtonParams {
    /// The shared driver's parameters: these tolerances, the Armijo line search (a
    /// correction is halved, up to six times, until the residual falls by at least 1e-4 of the
    /// step fraction; a full Newton step passes near the solution) and the lazy tangent.
    pub fn driver(&self) -> newton::NewtonParams {
        newton::NewtonParams {
            max_iterations: self.max_iter,
            rtol: self.rtol,
            atol: self.atol,
            dtol: 0.0,
            min_iterations: 0,
            floor: 0.0,
            line_search: LineSearch::Armijo {
                c: 1e-4,
                max_halvings: 6,
            },
            // The tangent costs several residuals (the element matrices): skip it at the
            // iterate that converges.
            lazy_tangent: true,
        }
    }
}

/// What a Newton solve did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NewtonInfo {
    /// Iterations (tangent solves).
    pub iterations: usize,
    /// Residual norm before each iteration and at the end.
    pub residuals: Vec<f64>,
    /// Krylov iterations per Newton iteration (empty with the direct solver).
    pub linear_iterations: Vec<usize>,
    /// Seconds spent assembling (volume and faces).
    pub assembly_seconds: f64,
    /// Seconds spent factorizing and solving.
    pub solve_seconds: f64,
    /// Steps of reduced size the step was taken in (0: the step was taken whole).
    pub substeps: usize,
    /// Of `assembly_seconds`, those spent on the immersed surface's terms.
    pub immersed_seconds: f64,
    /// Of `solve_seconds`, those spent factorizing the ILU(0) preconditioner (the rest is
    /// GMRES, or the direct solver's factorization and solve).
    pub preconditioner_seconds: f64,
}

impl NewtonInfo {
    /// The depth of the split: 0 for a whole step, k when the smallest sub-step was dt/2ᵏ
    /// (at most ⌈log₂ substeps⌉ halvings give `substeps` steps).
    pub fn halvings(&self) -> usize {
        match self.substeps {
            0 | 1 => 0,
            n => (usize::BITS - (n - 1).leading_zeros()) as usize,
        }
    }
}

impl FluidSolver {
    /// Solves the steady equations (no time term) from the current state.
    ///
    /// # Errors
    /// [`FluidError::Newton`] if Newton does not converge; mesh and linear-solver errors.
    pub fn solve_steady(&mut self, params: &NewtonParams) -> Result<NewtonInfo, FluidError> {
        let x0 = self.up.clone();
        let mut x = x0;
        self.impose(&mut x);
        let info = self.newton(&mut x, params, 0.0, |x| Levels::steady(x.to_vec()))?;
        self.up = x;
        Ok(info)
    }

    /// One generalized-α step of size `dt` with the parameters `alpha` (first-order form,
    /// [`timeint::first_order`]) from the current state; velocity data and pressures must hold
    /// their values at the new level (tractions at n + αf).
    ///
    /// With `params.substeps` > 0 a step whose Newton iteration fails (within at most 10
    /// iterations) or whose linear systems GMRES cannot solve is taken again as two steps of
    /// `dt`/2 (each may be halved again, `substeps` times in all): the first towards the
    /// velocity data halfway between the current state and the step's, the second to them;
    /// tractions, body force and mesh motion keep their values. Large steps defeat both Newton
    /// and the ILU(0)-preconditioned GMRES (the mass term that keeps the tangent diagonally
    /// dominant shrinks as 1/Δt, and the stabilization τ_M, no longer bounded by Δt/2, follows
    /// the velocity), where half steps are cheap: on the pipe below, Δt = 0.1 s fails after 20
    /// Newton iterations and 35 s of direct solves, Δt = 0.025 s takes 3–4 iterations of
    /// 20–40 GMRES iterations each. [`NewtonInfo::substeps`] reports the split
    /// ([`NewtonInfo::halvings`] its depth). With `params.halvings` > 0 the step is split that
    /// many times from the start.
    ///
    /// # Errors
    /// As [`solve_steady`](Self::solve_steady); `dt` must be positive.
    pub fn step(
        &mut self,
        dt: f64,
        alpha: GenAlpha,
        params: &NewtonParams,
    ) -> Result<NewtonInfo, FluidError> {
        let half = NewtonParams {
            substeps: params.substeps.saturating_sub(1),
            halvings: params.halvings.saturating_sub(1),
            ..*params
        };
        if params.halvings > 0 {
            // The guess of a warm start is the whole step's end, not the first half's.
            self.warm = None;
            return self.step_halves(dt, alpha, &half);
        }
        if params.substeps == 0 {
            return self.step_whole(dt, alpha, params);
        }
        // An attempt that may fail cheaply: a converging step takes a handful of iterations,
        // and a system GMRES cannot solve is a step too large, not one for sparse LU.
        let attempt = NewtonParams {
            max_iter: params.max_iter.min(10),
            ..*params
        };
        let fallback = std::mem::replace(&mut self.direct_fallback, false);
        let whole = self.step_whole(dt, alpha, &attempt);
        self.direct_fallback = fallback;
        match whole {
            Err(
                FluidError::Newton { .. }
                | FluidError::Mesh(IgaError::NoConvergence { .. } | IgaError::Factorization { .. }),
            ) => self.step_halves(dt, alpha, &half),
            other => other,
        }
    }

    /// The step as two of `dt`/2, each by [`step`](Self::step) with `half`: the first towards
    /// the velocity data halfway between the current state and the step's, the second to them.
    fn step_halves(
        &mut self,
        dt: f64,
        alpha: GenAlpha,
        half: &NewtonParams,
    ) -> Result<NewtonInfo, FluidError> {
        let target = self.fixed.clone();
        self.fixed = target
            .iter()
            .enumerate()
            .map(|(k, v)| v.map(|v| 0.5 * (self.up[k] + v)))
            .collect();
        let first = self.step(0.5 * dt, alpha, half);
        self.fixed = target;
        let mut info = first?;
        let second = self.step(0.5 * dt, alpha, half)?;
        info.substeps = info.substeps.max(1) + second.substeps.max(1);
        info.iterations += second.iterations;
        info.residuals.extend(second.residuals);
        info.linear_iterations.extend(second.linear_iterations);
        info.assembly_seconds += second.assembly_seconds;
        info.solve_seconds += second.solve_seconds;
        info.preconditioner_seconds += second.preconditioner_seconds;
        info.immersed_seconds += second.immersed_seconds;
        Ok(info)
    }

    /// One step as a whole.
    pub(super) fn step_whole(
        &mut self,
        dt: f64,
        alpha: GenAlpha,
        params: &NewtonParams,
    ) -> Result<NewtonInfo, FluidError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(FluidError::parameter(
                "dt",
                format!("must be positive, got {dt}"),
            ));
        }
        let af = alpha.alpha_f;
        let un = self.up.clone();
        let an = self.acc.clone();
        let (mut x, scale) = match self.warm.take() {
            Some(w) => (w.x, w.scale),
            None => (un.iter().map(|&y| first_order::predict(y)).collect(), 0.0),
        };
        self.impose(&mut x);
        // Velocities at n + αf and their rates at n + αm; the pressure (every fourth
        // unknown) has no rate and enters at n + 1.
        let level = |x: &[f64]| -> (Vec<f64>, Vec<f64>) {
            let mut up = vec![0.0; x.len()];
            let mut acc = vec![0.0; x.len()];
            for k in 0..x.len() {
                if k % 4 == 3 {
                    up[k] = x[k];
                    continue;
                }
                (up[k], acc[k]) = first_order::levels(dt, alpha, un[k], an[k], x[k]);
            }
            (up, acc)
        };
        let tangent = first_order::Tangent::new(dt, alpha);
        let info = self.newton(&mut x, params, scale, |x| {
            let (up, acc) = level(x);
            Levels {
                up,
                acc: Some(acc),
                dt: Some(dt),
                c_a: tangent.rate,
                c_u: tangent.value,
                af,
            }
        })?;
        // Windkessel states advance with the flow rate at n + αf of the converged step.
        let (up_af, _) = level(&x);
        for t in 0..self.tractions.len() {
            if let Outlet::Windkessel(mut w) = self.tractions[t].outlet {
                let q = self.flow_rate_faces(&self.tractions[t].faces, &up_af);
                w.advance(q, dt, af);
                self.tractions[t].outlet = Outlet::Windkessel(w);
            }
        }
        for k in 0..x.len() {
            if k % 4 != 3 {
                self.acc[k] = first_order::rate(dt, alpha, un[k], an[k], x[k]);
            }
        }
        self.up = x;
        Ok(info)
    }

    /// Residual (and tangent when `matrix`) at the levels `lv` into `r`. The tangent of a
    /// flow-dependent outlet pressure, (dp/dQ) c_u c cᵀ with c_(A,i) = ∫ N_A n_i dΓ, couples every
    /// dof of the face: it is returned as rank-one terms (coefficient, c) beside the sparse
    /// matrix, and the linear solvers apply it exactly (GMRES in the operator, LU by Woodbury).
    pub(super) fn residual(
        &self,
        lv: &Levels,
        matrix: Option<&mut SparseMatrix>,
        r: &mut [f64],
    ) -> Result<Vec<(f64, Vec<f64>)>, FluidError> {
        let mut rank_one = Vec::new();
        let kernel = VmsKernel {
            fluid: self.fluid,
            stab: self.stab,
            up: &lv.up,
            acc: lv.acc.as_deref(),
            mesh_velocity: self.mesh_velocity.as_deref(),
            dt: lv.dt,
            c_a: lv.c_a,
            c_u: lv.c_u,
            body_force: self.body_force,
            cut: self.immersed.as_ref().map(|i| &i.2),
            band: self.immersed.as_ref().and(self.band.as_ref()),
        };
        let mut matrix = matrix;
        self.asm.assemble(
            &self.mesh,
            &kernel,
            matrix.as_deref_mut(),
            Some(r),
            Mode::Parallel,
        )?;
        self.add_immersed_terms(lv, matrix.as_deref_mut(), r);
        self.add_traction_terms(lv, matrix, r, &mut rank_one)?;
        Ok(rank_one)
    }

    /// The shared Newton driver ([`iga::newton`], Armijo line search) on the residual at the
    /// levels `levels` gives for each iterate; the relative tolerance is taken against the
    /// larger of the first residual and `scale` (> 0: a warm start, corrected at least once).
    pub(super) fn newton(
        &mut self,
        x: &mut [f64],
        params: &NewtonParams,
        scale: f64,
        levels: impl Fn(&[f64]) -> Levels,
    ) -> Result<NewtonInfo, FluidError> {
        let n = x.len();
        let fixed: Vec<usize> = (0..n).filter(|&k| self.fixed[k].is_some()).collect();
        let matrix = self
            .matrix
            .take()
            .expect("the tangent storage is returned after each solve");
        let immersed0 = self
            .immersed_nanos
            .load(std::sync::atomic::Ordering::Relaxed);
        let preconditioner0 = self.preconditioner_seconds;
        let mut sys = FluidSystem {
            zeros: vec![0.0; fixed.len()],
            fixed,
            matrix,
            rank_one: Vec::new(),
            reaction: vec![0.0; n],
            levels,
            scale,
            linear: params.linear,
            info: NewtonInfo::default(),
            solver: self,
        };
        // A warm start (scale > 0) may already meet the tolerance at its boundary data's new
        // values while its interior still holds the last iterate's: one correction at least
        // (quadratic near the solution) makes the solve consistent with its data.
        let mut driver = params.driver();
        if scale > 0.0 {
            driver.min_iterations = driver.min_iterations.max(1);
        }
        let result = newton::solve(&mut sys, x, &driver);
        let FluidSystem {
            matrix,
            reaction,
            mut info,
            ..
        } = sys;
        self.matrix = Some(matrix);
        info.preconditioner_seconds = self.preconditioner_seconds - preconditioner0;
        info.immersed_seconds = 1e-9
            * (self
                .immersed_nanos
                .load(std::sync::atomic::Ordering::Relaxed)
                - immersed0) as f64;
        match result {
            Ok(d) => {
                self.reaction = Some(reaction);
                info.iterations = d.iterations;
                info.residuals = d.residuals;
                Ok(info)
            }
            Err(NewtonError::NoConvergence {
                iterations,
                residuals,
                detail,
            }) => Err(FluidError::Newton {
                iterations,
                residuals,
                detail,
            }),
            Err(NewtonError::System(e)) => Err(e),
        }
    }
}

/// The fluid's residual and tangent within one Newton solve, for the driver.
pub(super) struct FluidSystem<'s, L> {
    solver: &'s mut FluidSolver,
    /// The tangent (taken from the solver for the solve).
    matrix: SparseMatrix,
    /// The outlets' rank-one tangent terms of the last evaluation.
    rank_one: Vec<(f64, Vec<f64>)>,
    /// The residual on the Dirichlet dofs (the boundary reactions) of the last evaluation.
    reaction: Vec<f64>,
    fixed: Vec<usize>,
    zeros: Vec<f64>,
    levels: L,
    /// The residual scale reported to the driver (0: the first residual).
    scale: f64,
    linear: LinearSolver,
    info: NewtonInfo,
}

impl<L: Fn(&[f64]) -> Levels> NonlinearSystem for FluidSystem<'_, L> {
    type Error = FluidError;

    fn residual_len(&self) -> usize {
        self.reaction.len()
    }

    /// R at the levels of `x`; the rows of Dirichlet dofs are kept as reactions and zeroed.
    fn residual(&mut self, x: &[f64], r: &mut [f64], tangent: bool) -> Result<f64, FluidError> {
        let t0 = Instant::now();
        let lv = (self.levels)(x);
        self.rank_one = self
            .solver
            .residual(&lv, tangent.then_some(&mut self.matrix), r)?;
        for &k in &self.fixed {
            self.reaction[k] = r[k];
            r[k] = 0.0;
        }
        self.info.assembly_seconds += t0.elapsed().as_secs_f64();
        Ok(self.scale)
    }

    fn correction(&mut self, r: &[f64], dx: &mut [f64]) -> Result<(), FluidError> {
        let t1 = Instant::now();
        for (d, v) in dx.iter_mut().zip(r) {
            *d = -v;
        }
        apply_dirichlet(&mut self.matrix, dx, &self.fixed, &self.zeros);
        for (_, c) in &mut self.rank_one {
            for &k in &self.fixed {
                c[k] = 0.0;
            }
        }
        let lin = self
            .solver
            .solve_linear(&self.matrix, &self.rank_one, dx, self.linear)?;
        if let Some(k) = lin {
            self.info.linear_iterations.push(k);
        }
        if std::env::var_os("VALSALVA_FLUID_DEBUG").is_some() {
            eprintln!(
                "newton {}: |R| {:e}, linear {lin:?}, t {:.3}",
                self.info.linear_iterations.len(),
                self.norm(r),
                t1.elapsed().as_secs_f64()
            );
        }
        self.info.solve_seconds += t1.elapsed().as_secs_f64();
        Ok(())
    }
}
