//! The solves: the linear policy (a stale LU factor preconditions GMRES, [`iga::stale`]),
//! Newton (the shared driver of [`iga::newton`]) for static and generalized-α steps,
//! displacement control, the consistent initial acceleration.

use iga::newton::{self, LineSearch, LoadedSystem, NewtonError, NonlinearSystem};
use iga::stale::StaleParams;

use super::*;

/// Parameters of the Newton iteration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonParams {
    /// Iterations allowed.
    pub max_iterations: usize,
    /// Converged when ‖r‖ ≤ rtol ‖r₀‖ …
    pub rtol: f64,
    /// … or ‖r‖ ≤ atol (dyn) …
    pub atol: f64,
    /// … or the last correction ‖δu‖ ≤ dtol ‖u‖. (Also converged: a residual that fell by
    /// 1e6 and then stopped falling, the round-off floor.)
    pub dtol: f64,
}

impl Default for NewtonParams {
    fn default() -> Self {
        Self {
            max_iterations: 30,
            rtol: 1e-10,
            atol: 1e-12,
            dtol: 1e-12,
        }
    }
}

/// What a Newton solve did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NewtonInfo {
    /// ‖r‖ (free dofs) before each correction, and after the last.
    pub residuals: Vec<f64>,
    /// Seconds in assembly and in the linear solves.
    pub seconds: (f64, f64),
    /// Whether a dynamic step failed from its guess and was solved from the last accepted
    /// displacement instead ([`Shell::step`]); `residuals` are the second solve's.
    pub restarted: bool,
}

#[derive(Clone, Copy, Debug)]
pub(super) enum Time<'a> {
    Static,
    Dynamic {
        prev: &'a State,
        dt: f64,
        alpha: GenAlpha,
    },
}

impl NewtonParams {
    /// The shared driver's parameters: these tolerances, at least one correction, the
    /// round-off floor at 1e-6 of the first residual, and the growth line search (a trial that
    /// turns an element inside out, overflows or grows the residual a thousandfold is halved,
    /// up to ten times).
    pub fn driver(&self) -> newton::NewtonParams {
        newton::NewtonParams {
            max_iterations: self.max_iterations,
            rtol: self.rtol,
            atol: self.atol,
            dtol: self.dtol,
            min_iterations: 1,
            floor: 1e-6,
            line_search: LineSearch::Growth {
                factor: 1e3,
                max_halvings: 10,
            },
            lazy_tangent: false,
        }
    }
}

/// The shell's stale-factor policy: GMRES(40) to 1e-10 (40 iterations at most) preconditioned
/// by the LU of an earlier tangent, refreshed after a solve of more than 10 iterations.
pub(super) const STALE: StaleParams = StaleParams {
    gmres: GmresParams {
        restart: 40,
        rtol: 1e-10,
        atol: 0.0,
        max_iter: 40,
    },
    refactor_after: 10,
};

/// The shell's residual and tangent within one solve, for the Newton driver.
struct ShellSystem<'s, 'a> {
    shell: &'s mut Shell,
    loads: &'a Loads,
    time: Time<'a>,
    /// Seconds in assembly and in the linear solves.
    seconds: (f64, f64),
}

impl NonlinearSystem for ShellSystem<'_, '_> {
    type Error = ShellError;

    fn residual_len(&self) -> usize {
        self.shell.num_dofs
    }

    /// r (unknown space) at the displacement `u` (node space), with the inertia and damping of
    /// a dynamic step, and the tangent αf K + (αm/(βΔt²) + αf γ c/(βΔt)) M.
    fn residual(&mut self, u: &[f64], r: &mut [f64], tangent: bool) -> Result<f64, ShellError> {
        let t0 = std::time::Instant::now();
        let s = &mut *self.shell;
        // u at the level where forces act.
        let (u_eval, inertia) = match self.time {
            Time::Static => (u.to_vec(), None),
            Time::Dynamic { prev, dt, alpha } => {
                let lv = Levels::new(prev, u, dt, alpha);
                (lv.u_f, Some((lv.a_m, lv.v_f, Tangent::new(dt, alpha))))
            }
        };
        s.assemble(&u_eval, self.loads, tangent, r)?;
        // A residual that overflowed (the Fung exponential) counts as a bad trial.
        if r.iter().any(|x| !x.is_finite()) {
            return Err(ShellError::Degenerate {
                detail: "the residual overflowed".into(),
            });
        }
        if let Some((am, vf, t)) = &inertia {
            // M (a + c v): tied nodes carry the same value, so compress suffices.
            let acc: Vec<f64> = (0..am.len()).map(|i| am[i] + s.damping * vf[i]).collect();
            let mut m = vec![0.0; s.num_dofs];
            s.mass.mul_vec(&s.compress(&acc), &mut m);
            for (ri, mi) in r.iter_mut().zip(&m) {
                *ri += mi;
            }
            if tangent {
                let cm = t.mass + s.damping * t.velocity;
                let kf = t.stiffness;
                let mv = s.mass.values();
                for (kv, m) in s.k.values_mut().iter_mut().zip(mv) {
                    *kv = kf * *kv + cm * m;
                }
            }
            if let Some(p) = &self.loads.immersed_penalty {
                s.add_immersed_penalty(p, &u_eval, vf, tangent.then_some(t.velocity), r);
            }
        }
        self.seconds.0 += t0.elapsed().as_secs_f64();
        Ok(0.0)
    }

    fn correction(&mut self, r: &[f64], du: &mut [f64]) -> Result<(), ShellError> {
        let t1 = std::time::Instant::now();
        let s = &mut *self.shell;
        let mut rhs: Vec<f64> = r.iter().map(|x| -x).collect();
        let zeros = vec![0.0; s.fixed.len()];
        apply_dirichlet(&mut s.k, &mut rhs, &s.fixed, &zeros);
        s.linear_solve(&mut rhs)?;
        s.expand(&rhs, du);
        let dt = t1.elapsed().as_secs_f64();
        self.seconds.1 += dt;
        s.timing.solve += dt;
        Ok(())
    }

    fn recoverable(&self, e: &ShellError) -> bool {
        matches!(
            e,
            ShellError::Element { .. } | ShellError::Degenerate { .. }
        )
    }

    fn norm(&self, r: &[f64]) -> f64 {
        self.shell.free_norm(r)
    }
}

impl Shell {
    /// One Newton iteration of a generalized-α step (residual and tangent assembly, contact,
    /// factorization, solve, update of `next.u`), converged or not: for profiling.
    ///
    /// # Errors
    /// Degenerate elements, factorization failures.
    pub fn step_iteration(
        &mut self,
        prev: &State,
        next: &mut State,
        dt: f64,
        alpha: GenAlpha,
        loads: &Loads,
    ) -> Result<NewtonInfo, ShellError> {
        let time = Time::Dynamic { prev, dt, alpha };
        let (norm, seconds) = self.one_correction(&mut next.u, loads, time)?;
        Ok(NewtonInfo {
            residuals: vec![norm],
            seconds,
            restarted: false,
        })
    }

    /// One residual, tangent and correction from `u` (updated): (‖r‖, seconds).
    fn one_correction(
        &mut self,
        u: &mut [f64],
        loads: &Loads,
        time: Time<'_>,
    ) -> Result<(f64, (f64, f64)), ShellError> {
        let mut sys = ShellSystem {
            shell: self,
            loads,
            time,
            seconds: (0.0, 0.0),
        };
        let mut r = vec![0.0; sys.residual_len()];
        let mut du = vec![0.0; u.len()];
        sys.residual(u, &mut r, true)?;
        sys.correction(&r, &mut du)?;
        for (x, d) in u.iter_mut().zip(&du) {
            *x += d;
        }
        Ok((sys.norm(&r), sys.seconds))
    }

    /// Static equilibrium under `loads` from the initial guess `u` (node space, updated).
    ///
    /// # Errors
    /// [`ShellError::Newton`] with the residual history; degenerate elements.
    pub fn solve_static(
        &mut self,
        u: &mut [f64],
        loads: &Loads,
        params: &NewtonParams,
    ) -> Result<NewtonInfo, ShellError> {
        self.newton(u, loads, params, Time::Static)
    }

    /// The linear solution: one Newton correction from the reference configuration.
    ///
    /// # Errors
    /// As [`solve_static`](Self::solve_static).
    pub fn solve_linear(&mut self, loads: &Loads) -> Result<Vec<f64>, ShellError> {
        let mut u = vec![0.0; 3 * self.num_nodes];
        self.one_correction(&mut u, loads, Time::Static)?;
        Ok(u)
    }

    /// Solves K x = b in place (constraints applied to K and b) by the stale-factor policy
    /// ([`STALE`], [`iga::stale`]): the LU factor of an earlier tangent (same pattern)
    /// preconditions GMRES on this one — the Newton step stays that of the current tangent, to
    /// 1e-10 — and is refreshed when GMRES needs more than 10 iterations or fails; a new
    /// pattern (contact) is analysed anew.
    pub(super) fn linear_solve(&mut self, b: &mut [f64]) -> Result<(), ShellError> {
        let rhs = b.to_vec();
        self.lu.solve(&self.k, &self.k, true, &rhs, b)?;
        Ok(())
    }

    /// Static equilibrium with one displacement prescribed and the pressure as the unknown that
    /// holds it (displacement control, which passes limit points): `loads.pressure` is
    /// multiplied by the load factor `p` (updated), `dof` = (control point, component) is driven
    /// to `target`. Bordered Newton: K Δu + (∂r/∂p) Δp = −r, Δu_k = target − u_k, solved by two
    /// back-substitutions with one factorization.
    ///
    /// # Errors
    /// As [`solve_static`](Self::solve_static); a controlled component that is fixed or tied.
    pub fn solve_displacement_control(
        &mut self,
        u: &mut [f64],
        loads: &Loads,
        p: &mut f64,
        dof: (usize, usize),
        target: f64,
        params: &NewtonParams,
    ) -> Result<NewtonInfo, ShellError> {
        let k = self.dof_of[3 * dof.0 + dof.1];
        if self.fixed.binary_search(&k).is_ok() {
            return Err(ShellError::param(
                "control",
                format!("control point {} component {} is fixed", dof.0, dof.1),
            ));
        }
        let scaled = |f: f64| Loads {
            pressure: loads.pressure.iter().map(|x| x * f).collect(),
            ..loads.clone()
        };
        let n = self.num_dofs;
        let mut info = NewtonInfo::default();
        let mut r = vec![0.0; n];
        let mut r1 = vec![0.0; n];
        let mut du = vec![0.0; u.len()];
        let mut first = None;
        let zeros = vec![0.0; self.fixed.len()];
        for it in 0..=params.max_iterations {
            // ∂r/∂p = r(p + 1) − r(p) (r is affine in p).
            self.assemble(u, &scaled(*p + 1.0), false, &mut r1)?;
            self.assemble(u, &scaled(*p), true, &mut r)?;
            let gap = target - u[3 * dof.0 + dof.1];
            let norm = self.free_norm(&r);
            info.residuals.push(norm);
            // The reference is the largest residual seen (the first is 0 from a converged
            // state whose control value just changed).
            let f0 = first.map_or(norm, |f: f64| f.max(norm)).max(1e-300);
            first = Some(f0);
            if it > 0
                && gap.abs() <= 1e-14 * target.abs().max(1e-300)
                && (norm <= params.rtol * f0
                    || norm <= params.atol
                    || (it >= 2 && norm <= 1e-6 * f0 && norm > 0.5 * info.residuals[it - 1]))
            {
                return Ok(info);
            }
            if !norm.is_finite() || it == params.max_iterations {
                break;
            }
            let mut a: Vec<f64> = r.iter().map(|x| -x).collect();
            let mut b: Vec<f64> = (0..n).map(|i| r[i] - r1[i]).collect();
            apply_dirichlet(&mut self.k, &mut a, &self.fixed, &zeros);
            for &d in &self.fixed {
                b[d] = 0.0;
            }
            let lu = self.lu.fresh_factor(&self.k)?;
            lu.solve_in_place(&mut a);
            lu.solve_in_place(&mut b);
            iga::clear_upper_simd_state();
            let dp = (gap - a[k]) / b[k];
            let x: Vec<f64> = (0..n).map(|i| a[i] + dp * b[i]).collect();
            self.expand(&x, &mut du);
            for (ui, di) in u.iter_mut().zip(&du) {
                *ui += di;
            }
            *p += dp;
        }
        Err(ShellError::Newton {
            iterations: params.max_iterations,
            residuals: info.residuals,
            detail: format!("displacement control to {target:e} did not converge"),
        })
    }

    /// The acceleration in equilibrium with `loads` at displacement `u` and velocity `v` (node
    /// space): M a = f_ext − f_int − c M v, zero on fixed unknowns. The consistent start of a
    /// generalized-α run from a deformed state.
    ///
    /// # Errors
    /// Degenerate elements; a singular mass matrix (zero density).
    pub fn initial_acceleration(
        &mut self,
        u: &[f64],
        v: &[f64],
        loads: &Loads,
    ) -> Result<Vec<f64>, ShellError> {
        let mut r = vec![0.0; self.num_dofs];
        self.assemble(u, loads, false, &mut r)?;
        let mut rhs: Vec<f64> = r.iter().map(|x| -x).collect();
        let mut m = self.mass.clone();
        let zeros = vec![0.0; self.fixed.len()];
        apply_dirichlet(&mut m, &mut rhs, &self.fixed, &zeros);
        SparseLu::new(&m)?.solve_in_place(&mut rhs);
        let mut a = vec![0.0; u.len()];
        self.expand(&rhs, &mut a);
        for (ai, vi) in a.iter_mut().zip(v) {
            *ai -= self.damping * vi;
        }
        Ok(a)
    }

    /// One generalized-α step from `prev` to `next` (`next.u` holds the initial guess, e.g.
    /// [`predict`]); `loads` act at n+αf.
    ///
    /// A guess from which Newton fails is given up for the last accepted displacement
    /// `prev.u`, and the step solved again from there (`restarted` in the info): the
    /// same-velocity predictor uₙ + Δt vₙ + … can turn an element inside out where a leaflet
    /// moves fast against a stiff constraint (its extension held to the wall, a leaflet
    /// stopped by contact), while uₙ is a configuration the shell was in.
    ///
    /// # Errors
    /// As [`solve_static`](Self::solve_static); [`ShellError::Step`] with both failures when
    /// the step fails from the guess and from `prev.u`.
    pub fn step(
        &mut self,
        prev: &State,
        next: &mut State,
        dt: f64,
        alpha: GenAlpha,
        loads: &Loads,
        params: &NewtonParams,
    ) -> Result<NewtonInfo, ShellError> {
        let time = Time::Dynamic { prev, dt, alpha };
        let info = match self.newton(&mut next.u, loads, params, time) {
            Ok(info) => info,
            Err(from_guess) if next.u != prev.u => {
                next.u.copy_from_slice(&prev.u);
                let mut info =
                    self.newton(&mut next.u, loads, params, time)
                        .map_err(|from_prev| ShellError::Step {
                            guess: Box::new(from_guess),
                            accepted: Box::new(from_prev),
                        })?;
                info.restarted = true;
                info
            }
            Err(e) => return Err(e),
        };
        next.complete_step(prev, dt, alpha);
        Ok(info)
    }

    /// The shared Newton driver ([`iga::newton`]) on the shell's residual.
    fn newton(
        &mut self,
        u: &mut [f64],
        loads: &Loads,
        params: &NewtonParams,
        time: Time<'_>,
    ) -> Result<NewtonInfo, ShellError> {
        assert_eq!(u.len(), 3 * self.num_nodes, "displacement length");
        let mut sys = ShellSystem {
            shell: self,
            loads,
            time,
            seconds: (0.0, 0.0),
        };
        let result = newton::solve(&mut sys, u, &params.driver());
        let seconds = sys.seconds;
        match result {
            Ok(info) => Ok(NewtonInfo {
                residuals: info.residuals,
                seconds,
                restarted: false,
            }),
            Err(NewtonError::NoConvergence {
                iterations,
                residuals,
                detail,
            }) => Err(ShellError::Newton {
                iterations,
                residuals,
                detail,
            }),
            Err(NewtonError::System(e)) => Err(e),
        }
    }
}

/// The shell under loads whose follower pressures are scaled by the load factor λ (static),
/// for arc-length continuation.
struct PressureScaled<'s> {
    shell: &'s mut Shell,
    base: Loads,
    lambda: f64,
    /// The residual of the last evaluation and its load factor.
    last: Option<(f64, Vec<f64>)>,
}

impl PressureScaled<'_> {
    fn loads(&self, lambda: f64) -> Loads {
        Loads {
            pressure: self.base.pressure.iter().map(|p| p * lambda).collect(),
            ..self.base.clone()
        }
    }

    fn system<'a>(&'a mut self, loads: &'a Loads) -> ShellSystem<'a, 'a> {
        ShellSystem {
            shell: &mut *self.shell,
            loads,
            time: Time::Static,
            seconds: (0.0, 0.0),
        }
    }
}

impl NonlinearSystem for PressureScaled<'_> {
    type Error = ShellError;

    fn residual_len(&self) -> usize {
        self.shell.num_dofs
    }

    fn residual(&mut self, u: &[f64], r: &mut [f64], tangent: bool) -> Result<f64, ShellError> {
        let loads = self.loads(self.lambda);
        let scale = self.system(&loads).residual(u, r, tangent)?;
        self.last = Some((self.lambda, r.to_vec()));
        Ok(scale)
    }

    fn correction(&mut self, r: &[f64], du: &mut [f64]) -> Result<(), ShellError> {
        let loads = Loads::default();
        self.system(&loads).correction(r, du)
    }

    fn recoverable(&self, e: &ShellError) -> bool {
        matches!(
            e,
            ShellError::Element { .. } | ShellError::Degenerate { .. }
        )
    }

    fn norm(&self, r: &[f64]) -> f64 {
        self.shell.free_norm(r)
    }
}

impl LoadedSystem for PressureScaled<'_> {
    fn set_load(&mut self, lambda: f64) {
        self.lambda = lambda;
    }

    /// ∂r/∂λ = r(λ + 1) − r(λ): the residual is affine in the pressures (r(λ) is the last
    /// evaluation's, at the same point, as [`iga::newton::arc_length`] asks).
    fn load_derivative(&mut self, u: &[f64], q: &mut [f64]) -> Result<(), ShellError> {
        let r0 = match self.last.take() {
            Some((l, r)) if l == self.lambda => r,
            _ => {
                let mut r = vec![0.0; q.len()];
                let loads = self.loads(self.lambda);
                self.system(&loads).residual(u, &mut r, false)?;
                r
            }
        };
        let loads = self.loads(self.lambda + 1.0);
        self.system(&loads).residual(u, q, false)?;
        for (qi, ri) in q.iter_mut().zip(&r0) {
            *qi -= ri;
        }
        for &d in &self.shell.fixed {
            q[d] = 0.0;
        }
        Ok(())
    }
}

impl Shell {
    /// Follows the static equilibrium path of `loads` with their follower pressures scaled
    /// by the load factor λ, from the converged (`u`, `lambda`), by arc-length continuation
    /// ([`iga::newton::arc_length`]): it passes limit points of the pressure, where a
    /// pressure-controlled load path stalls, without prescribing a displacement.
    /// `on_point(λ, u)` sees every converged point and says whether to go on.
    ///
    /// # Errors
    /// A step that fails at the smallest arc length; degenerate elements.
    pub fn solve_arc_length(
        &mut self,
        u: &mut [f64],
        loads: &Loads,
        lambda: &mut f64,
        params: &newton::ArcLengthParams,
        on_point: impl FnMut(f64, &[f64]) -> bool,
    ) -> Result<Vec<newton::ArcPoint>, ShellError> {
        let mut sys = PressureScaled {
            shell: self,
            base: loads.clone(),
            lambda: *lambda,
            last: None,
        };
        match newton::arc_length(&mut sys, u, lambda, params, on_point) {
            Ok(p) => Ok(p),
            Err(NewtonError::NoConvergence {
                iterations,
                residuals,
                detail,
            }) => Err(ShellError::Newton {
                iterations,
                residuals,
                detail,
            }),
            Err(NewtonError::System(e)) => Err(e),
        }
    }
}
