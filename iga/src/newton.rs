//! The one Newton driver of valsalva's solvers (the wall, the leaflets, the fluid), with a line
//! search, and the static load path that cuts its increment when Newton fails.
//!
//! For a residual r(x) = 0 with tangent J = ∂r/∂x, iteration k solves J(xₖ) Δx = −r(xₖ) and
//! sets xₖ₊₁ = xₖ + α Δx. The step length α starts at 1 and is halved (at most
//! [`LineSearch`]'s `max_halvings` times) while the trial is refused:
//! - [`LineSearch::Armijo`]: unless ‖r(xₖ + α Δx)‖ ≤ (1 − c α) ‖r(xₖ)‖ (sufficient decrease;
//!   a full Newton step passes near the solution, so quadratic convergence is kept);
//! - [`LineSearch::Growth`]: only if the residual grew by more than `factor`;
//! - always, when the system calls the trial inadmissible (an inverted element, an overflow:
//!   [`NonlinearSystem::recoverable`]).
//!
//! Convergence: ‖r(xₖ)‖ ≤ rtol · max(‖r(x₀)‖, s) + atol, s the load scale the system reports
//! (e.g. ‖f_ext‖), after at least `min_iterations` corrections; or the correction is below
//! `dtol` ‖x‖; or, with `floor` > 0, the residual has fallen by `floor` and stopped falling
//! (the round-off floor that a good predictor can put below rtol ‖r₀‖).
//!
//! [`LoadPath`] applies a load in increments of a factor λ ∈ [0, 1]: an increment whose Newton
//! solve fails is halved and retried from the last converged state; easy increments grow.

/// What Newton solves: a residual, its tangent and corrections.
pub trait NonlinearSystem {
    /// The system's error.
    type Error;

    /// Length of the residual (may differ from that of x, e.g. with tied unknowns).
    fn residual_len(&self) -> usize;

    /// Evaluates the residual at `x` into `r` (constrained entries zero) and, when `tangent`,
    /// the tangent for the next [`correction`](Self::correction). Returns a scale of the loads
    /// (e.g. ‖f_ext‖) against which the relative tolerance may be taken (0: none).
    ///
    /// # Errors
    /// The system's; a [recoverable](Self::recoverable) one makes the line search halve.
    fn residual(&mut self, x: &[f64], r: &mut [f64], tangent: bool) -> Result<f64, Self::Error>;

    /// Solves J Δx = −r with the tangent of the last evaluation, into `dx` (of x's length).
    ///
    /// # Errors
    /// The system's (linear solver failures).
    fn correction(&mut self, r: &[f64], dx: &mut [f64]) -> Result<(), Self::Error>;

    /// Whether `e` means the trial point is inadmissible (the line search halves the step)
    /// rather than that the solve failed. Default: never.
    fn recoverable(&self, e: &Self::Error) -> bool {
        let _ = e;
        false
    }

    /// The norm of a residual (default: Euclidean).
    fn norm(&self, r: &[f64]) -> f64 {
        r.iter().map(|v| v * v).sum::<f64>().sqrt()
    }
}

/// How a Newton step is shortened.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LineSearch {
    /// Full steps (inadmissible trials are still halved).
    None,
    /// Halve while the residual grows by more than `factor`.
    Growth {
        /// Growth refused, e.g. 1e3.
        factor: f64,
        /// Halvings at most per iteration.
        max_halvings: usize,
    },
    /// Halve until ‖r(x + αΔx)‖ ≤ (1 − c α) ‖r(x)‖.
    Armijo {
        /// Sufficient-decrease constant, e.g. 1e-4.
        c: f64,
        /// Halvings at most per iteration.
        max_halvings: usize,
    },
}

impl LineSearch {
    fn max_halvings(&self) -> usize {
        match self {
            LineSearch::None => 10,
            LineSearch::Growth { max_halvings, .. } | LineSearch::Armijo { max_halvings, .. } => {
                *max_halvings
            }
        }
    }

    /// Whether a trial of step length `alpha` with residual `norm` after `prev` is refused.
    fn refuses(&self, norm: f64, prev: f64, alpha: f64) -> bool {
        match self {
            LineSearch::None => false,
            LineSearch::Growth { factor, .. } => norm > factor * prev.max(1e-300),
            // (A NaN norm is refused too.)
            LineSearch::Armijo { c, .. } => norm.is_nan() || norm > (1.0 - c * alpha) * prev,
        }
    }
}

/// Parameters of [`solve`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonParams {
    /// Corrections at most.
    pub max_iterations: usize,
    /// Relative tolerance on the residual.
    pub rtol: f64,
    /// Absolute tolerance on the residual.
    pub atol: f64,
    /// Stop when ‖Δx‖ ≤ dtol ‖x‖ after the first correction (0: never).
    pub dtol: f64,
    /// Corrections before the residual test counts.
    pub min_iterations: usize,
    /// Round-off floor: stop from iteration 2 on when ‖r‖ ≤ floor · ‖r₀‖ and it fell by less
    /// than half in the last iteration (0: never).
    pub floor: f64,
    /// The line search.
    pub line_search: LineSearch,
    /// Evaluate the residual without the tangent where the iterate is expected to converge
    /// (the first iterate the residual test may accept, or where quadratic convergence
    /// predicts ‖r‖ below the tolerance), and the tangent only if it does not: for systems
    /// whose tangent costs much more than their residual, solved from a good start.
    pub lazy_tangent: bool,
}

impl Default for NewtonParams {
    /// 25 corrections, rtol 1e-9, the Armijo line search.
    fn default() -> Self {
        Self {
            max_iterations: 25,
            rtol: 1e-9,
            atol: 0.0,
            dtol: 0.0,
            min_iterations: 0,
            floor: 0.0,
            line_search: LineSearch::Armijo {
                c: 1e-4,
                max_halvings: 8,
            },
            lazy_tangent: false,
        }
    }
}

/// What a Newton solve did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NewtonInfo {
    /// ‖r‖ at every accepted iterate (the first is the start's).
    pub residuals: Vec<f64>,
    /// Corrections taken.
    pub iterations: usize,
    /// Step halvings of the line search, in all.
    pub halvings: usize,
}

/// Why Newton stopped without converging.
#[derive(Debug)]
pub enum NewtonError<E> {
    /// No convergence within the iterations, or a residual that is not finite.
    NoConvergence {
        /// Corrections taken.
        iterations: usize,
        /// ‖r‖ at every accepted iterate.
        residuals: Vec<f64>,
        /// What happened.
        detail: String,
    },
    /// The system failed.
    System(E),
}

impl<E> From<E> for NewtonError<E> {
    fn from(e: E) -> Self {
        NewtonError::System(e)
    }
}

/// Newton's method on `sys` from `x` (updated in place). See the [module docs](self).
///
/// # Errors
/// [`NewtonError::NoConvergence`] with the residual history; [`NewtonError::System`].
pub fn solve<S: NonlinearSystem>(
    sys: &mut S,
    x: &mut [f64],
    params: &NewtonParams,
) -> Result<NewtonInfo, NewtonError<S::Error>> {
    let mut r = vec![0.0; sys.residual_len()];
    let mut dx = vec![0.0; x.len()];
    let mut info = NewtonInfo::default();
    let (mut reference, mut r0) = (0.0, 0.0);
    let max_halvings = params.line_search.max_halvings();
    for it in 0..=params.max_iterations {
        let prev = info.residuals.last().copied();
        // Lazy: the residual alone where this iterate may well pass the test (quadratic
        // convergence from the last two residuals, r₂ ≈ r₁³/r₀², or, after the corrections
        // `min_iterations` asks for, a warm start's first admissible iterate).
        let lazy = params.lazy_tangent
            && it > 0
            && it >= params.min_iterations
            && match info.residuals.len() {
                0 | 1 => it == params.min_iterations,
                n => {
                    let (a, b) = (info.residuals[n - 2], info.residuals[n - 1]);
                    a > 0.0 && b * (b / a).powi(2) <= params.rtol * reference + params.atol
                }
            };
        let tangent = it < params.max_iterations && !lazy;
        // Evaluate the trial; halve the step while the line search refuses it.
        let (mut alpha, mut halvings) = (1.0, 0);
        let (norm, scale) = loop {
            let searching = it > 0 && it < params.max_iterations && halvings < max_halvings;
            match sys.residual(x, &mut r, tangent) {
                Ok(scale) => {
                    let norm = sys.norm(&r);
                    let refused = prev.is_some_and(|p| {
                        !norm.is_finite() || params.line_search.refuses(norm, p, alpha)
                    });
                    if !(searching && refused) {
                        break (norm, scale);
                    }
                }
                Err(e) if searching && sys.recoverable(&e) => {}
                Err(e) => return Err(NewtonError::System(e)),
            }
            alpha *= 0.5;
            for (xi, d) in x.iter_mut().zip(dx.iter_mut()) {
                *d *= 0.5;
                *xi -= *d;
            }
            halvings += 1;
            info.halvings += 1;
        };
        info.residuals.push(norm);
        if !norm.is_finite() {
            return Err(NewtonError::NoConvergence {
                iterations: it,
                residuals: info.residuals,
                detail: "the residual is not finite".into(),
            });
        }
        if it == 0 {
            r0 = norm;
            reference = norm.max(scale);
        }
        if it >= params.min_iterations && norm <= params.rtol * reference + params.atol {
            return Ok(info);
        }
        if params.floor > 0.0
            && it >= 2
            && norm <= params.floor * r0
            && norm > 0.5 * info.residuals[it - 1]
        {
            return Ok(info);
        }
        if it == params.max_iterations {
            break;
        }
        if lazy {
            // Not converged after all: the tangent at the same iterate.
            sys.residual(x, &mut r, true)?;
        }
        sys.correction(&r, &mut dx)?;
        info.iterations += 1;
        let (mut dn, mut xn) = (0.0, 0.0);
        for (xi, d) in x.iter_mut().zip(&dx) {
            *xi += d;
            dn += d * d;
            xn += *xi * *xi;
        }
        if params.dtol > 0.0 && it > 0 && dn.sqrt() <= params.dtol * xn.sqrt() {
            return Ok(info);
        }
    }
    Err(NewtonError::NoConvergence {
        iterations: params.max_iterations,
        residuals: info.residuals,
        detail: format!(
            "no convergence to rtol {:.1e} / atol {:.1e} in {} iterations",
            params.rtol, params.atol, params.max_iterations
        ),
    })
}

/// Parameters of a [`LoadPath`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadPathParams {
    /// The first increment of the load factor.
    pub first: f64,
    /// The smallest increment before the path gives up.
    pub min: f64,
    /// The largest increment.
    pub max: f64,
    /// An increment that converged in at most this many iterations makes the next one twice
    /// as large.
    pub easy: usize,
}

impl Default for LoadPathParams {
    fn default() -> Self {
        Self {
            first: 0.1,
            min: 1e-4,
            max: 0.25,
            easy: 4,
        }
    }
}

/// What a load path did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoadPathInfo {
    /// The load factors reached, in order.
    pub factors: Vec<f64>,
    /// Newton iterations per converged increment.
    pub iterations: Vec<usize>,
    /// Increments that failed and were halved.
    pub cuts: usize,
}

/// A static load applied in increments of a factor λ from 0 to 1.
pub struct LoadPath {
    /// Its parameters.
    pub params: LoadPathParams,
}

impl LoadPath {
    /// Drives `x` from the solution at λ = 0 to λ = 1: `solve(λ, x)` runs Newton at the load
    /// factor λ from the state in `x` (changing it). A failed solve restores the last
    /// converged x and halves the increment; `on_step(λ, x)` sees every converged state.
    ///
    /// # Errors
    /// The last failure, when the increment falls below `params.min`, with λ reached.
    pub fn run<E>(
        &self,
        x: &mut Vec<f64>,
        mut solve: impl FnMut(f64, &mut [f64]) -> Result<NewtonInfo, E>,
        mut on_step: impl FnMut(f64, &[f64]),
    ) -> Result<LoadPathInfo, (E, f64)> {
        let p = self.params;
        let (mut lambda, mut inc) = (0.0f64, p.first.min(p.max));
        let mut info = LoadPathInfo::default();
        let mut last = x.clone();
        while lambda < 1.0 {
            let target = (lambda + inc).min(1.0);
            match solve(target, x) {
                Ok(n) => {
                    lambda = target;
                    last.clone_from(x);
                    info.factors.push(lambda);
                    info.iterations.push(n.iterations);
                    on_step(lambda, x);
                    if n.iterations <= p.easy {
                        inc = (2.0 * inc).min(p.max);
                    }
                }
                Err(e) => {
                    x.clone_from(&last);
                    info.cuts += 1;
                    inc *= 0.5;
                    if inc < p.min {
                        return Err((e, lambda));
                    }
                }
            }
        }
        Ok(info)
    }
}

/// A system whose loads scale with a factor λ, for [`arc_length`] continuation.
pub trait LoadedSystem: NonlinearSystem {
    /// Sets the load factor for the residuals that follow.
    fn set_load(&mut self, lambda: f64);

    /// ∂r/∂λ at `x` (constrained entries zero) into `q`, at the load factor set.
    ///
    /// # Errors
    /// The system's.
    fn load_derivative(&mut self, x: &[f64], q: &mut [f64]) -> Result<(), Self::Error>;
}

/// Parameters of [`arc_length`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArcLengthParams {
    /// The arc length Δl of a step, in the norm of x (the load factor does not enter:
    /// Crisfield's cylindrical constraint ‖Δx‖ = Δl).
    pub length: f64,
    /// Corrections per step at most.
    pub max_iterations: usize,
    /// A step converges when ‖r‖ ≤ rtol ‖∂r/∂λ‖ + atol (the load's own size).
    pub rtol: f64,
    /// Absolute residual tolerance.
    pub atol: f64,
    /// Steps at most.
    pub max_steps: usize,
    /// A step that fails is retried with half the arc length, down to this.
    pub min_length: f64,
}

/// One converged point of an [`arc_length`] path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArcPoint {
    /// The load factor λ.
    pub lambda: f64,
    /// Corrections the step took.
    pub iterations: usize,
}

/// Follows the equilibrium path r(x, λ) = 0 from the converged (x, λ) by arc-length
/// continuation (Riks; Crisfield's cylindrical form), which passes limit points of the load
/// where load control stalls. Per step: the predictor along the tangent δx_q = −J⁻¹ ∂r/∂λ with
/// Δλ = ±Δl/‖δx_q‖ (the sign that keeps going the way the path went), then corrections
/// δx = δx_r + δλ δx_q, δx_r = −J⁻¹ r, with δλ the root of ‖Δx + δx‖ = Δl closer to the
/// previous increment. `on_point(λ, x)` sees every converged point and returns whether to go
/// on. `x` and `lambda` end at the last converged point.
///
/// # Errors
/// [`NewtonError::NoConvergence`] when a step fails at the smallest arc length;
/// [`NewtonError::System`].
pub fn arc_length<S: LoadedSystem>(
    sys: &mut S,
    x: &mut [f64],
    lambda: &mut f64,
    p: &ArcLengthParams,
    mut on_point: impl FnMut(f64, &[f64]) -> bool,
) -> Result<Vec<ArcPoint>, NewtonError<S::Error>> {
    let n = x.len();
    let (mut r, mut q) = (vec![0.0; sys.residual_len()], vec![0.0; sys.residual_len()]);
    let (mut dr, mut dq) = (vec![0.0; n], vec![0.0; n]);
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(u, v)| u * v).sum::<f64>();
    // The previous increment (direction of travel), and its load part.
    let mut prev: Option<(Vec<f64>, f64)> = None;
    let mut points = Vec::new();
    let mut length = p.length;
    'steps: while points.len() < p.max_steps {
        let (x0, l0) = (x.to_vec(), *lambda);
        // Predictor along the tangent at the converged point.
        sys.set_load(l0);
        sys.residual(x, &mut r, true)?;
        sys.load_derivative(x, &mut q)?;
        sys.correction(&q, &mut dq)?;
        let sign = match &prev {
            Some((dx, dl)) => {
                if dot(dx, &dq) + dl >= 0.0 {
                    1.0
                } else {
                    -1.0
                }
            }
            None => 1.0,
        };
        let mut dl = sign * length / dot(&dq, &dq).sqrt().max(f64::MIN_POSITIVE);
        let mut dx: Vec<f64> = dq.iter().map(|v| dl * v).collect();
        let mut converged = None;
        for it in 0..=p.max_iterations {
            for k in 0..n {
                x[k] = x0[k] + dx[k];
            }
            *lambda = l0 + dl;
            sys.set_load(*lambda);
            let tangent = it < p.max_iterations;
            sys.residual(x, &mut r, tangent)?;
            sys.load_derivative(x, &mut q)?;
            let (norm, scale) = (sys.norm(&r), sys.norm(&q));
            if !norm.is_finite() {
                break;
            }
            if it > 0 && norm <= p.rtol * scale + p.atol {
                converged = Some(it);
                break;
            }
            if !tangent {
                break;
            }
            sys.correction(&r, &mut dr)?;
            sys.correction(&q, &mut dq)?;
            // ‖dx + dr + δλ dq‖² = Δl²: a δλ² + b δλ + c = 0.
            let w: Vec<f64> = dx.iter().zip(&dr).map(|(a, b)| a + b).collect();
            let (a, b, c) = (
                dot(&dq, &dq),
                2.0 * dot(&dq, &w),
                dot(&w, &w) - length * length,
            );
            let disc = b * b - 4.0 * a * c;
            if disc < 0.0 || a == 0.0 {
                break;
            }
            let roots = [
                (-b + disc.sqrt()) / (2.0 * a),
                (-b - disc.sqrt()) / (2.0 * a),
            ];
            // The root whose increment stays closer to the step so far.
            let score = |d: f64| dot(&dx, &w) + d * dot(&dx, &dq) + dl * (dl + d);
            let d = if score(roots[0]) >= score(roots[1]) {
                roots[0]
            } else {
                roots[1]
            };
            for k in 0..n {
                dx[k] = w[k] + d * dq[k];
            }
            dl += d;
        }
        match converged {
            Some(iterations) => {
                points.push(ArcPoint {
                    lambda: *lambda,
                    iterations,
                });
                prev = Some((dx, dl));
                if !on_point(*lambda, x) {
                    break 'steps;
                }
                if iterations <= 4 {
                    length = (1.5 * length).min(p.length);
                }
            }
            None => {
                x.copy_from_slice(&x0);
                *lambda = l0;
                length *= 0.5;
                if length < p.min_length {
                    return Err(NewtonError::NoConvergence {
                        iterations: p.max_iterations,
                        residuals: Vec::new(),
                        detail: format!(
                            "arc-length step from λ = {l0:e} failed down to the arc length {length:e}"
                        ),
                    });
                }
            }
        }
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// r(x) = atan(x): Newton's full steps diverge from |x₀| > 1.39; the line search converges.
    struct Atan;

    impl NonlinearSystem for Atan {
        type Error = String;
        fn residual_len(&self) -> usize {
            1
        }
        fn residual(&mut self, x: &[f64], r: &mut [f64], _: bool) -> Result<f64, String> {
            r[0] = x[0].atan();
            Ok(0.0)
        }
        fn correction(&mut self, r: &[f64], dx: &mut [f64]) -> Result<(), String> {
            // J = 1/(1 + x²) at the x whose residual is r.
            let x = r[0].tan();
            dx[0] = -r[0] * (1.0 + x * x);
            Ok(())
        }
    }

    #[test]
    fn armijo_converges_where_full_steps_diverge() {
        let full = NewtonParams {
            line_search: LineSearch::None,
            max_iterations: 20,
            ..NewtonParams::default()
        };
        let mut x = [3.0];
        match solve(&mut Atan, &mut x, &full) {
            Err(NewtonError::NoConvergence { residuals, .. }) => {
                // The residual approaches ±π/2 (|x| grows without bound).
                assert!(residuals.last().unwrap().abs() > 1.5, "{residuals:?}");
            }
            other => panic!("{other:?}"),
        }
        let mut x = [3.0];
        let info = solve(&mut Atan, &mut x, &NewtonParams::default()).unwrap();
        assert!(x[0].abs() < 1e-8, "{x:?}");
        assert!(info.halvings >= 1 && info.iterations <= 10, "{info:?}");
        // From nearby, full steps: quadratic convergence, no halving.
        let mut x = [0.5];
        let info = solve(&mut Atan, &mut x, &NewtonParams::default()).unwrap();
        assert_eq!(info.halvings, 0);
        assert!(info.iterations <= 5, "{info:?}");
    }

    /// r(x) = x³ − 8 with the tangent counted: the lazy tangent reaches the same root in the
    /// same corrections and skips the tangent at the converged iterate (and, from a warm start
    /// that must correct once, at the first admissible one).
    #[test]
    fn a_lazy_tangent_skips_the_tangent_where_newton_converges() {
        struct Cube {
            x0: f64,
            tangents: usize,
        }
        impl NonlinearSystem for Cube {
            type Error = String;
            fn residual_len(&self) -> usize {
                1
            }
            fn residual(&mut self, x: &[f64], r: &mut [f64], t: bool) -> Result<f64, String> {
                r[0] = x[0].powi(3) - 8.0;
                if t {
                    self.x0 = x[0];
                    self.tangents += 1;
                }
                Ok(0.0)
            }
            fn correction(&mut self, r: &[f64], dx: &mut [f64]) -> Result<(), String> {
                dx[0] = -r[0] / (3.0 * self.x0 * self.x0);
                Ok(())
            }
        }
        let p = NewtonParams {
            rtol: 1e-12,
            ..NewtonParams::default()
        };
        let lazy = NewtonParams {
            lazy_tangent: true,
            ..p
        };
        let run = |params: &NewtonParams, x0: f64| {
            let mut sys = Cube {
                x0: 0.0,
                tangents: 0,
            };
            let mut x = [x0];
            let info = solve(&mut sys, &mut x, params).unwrap();
            assert!((x[0] - 2.0).abs() < 1e-12, "{x:?}");
            (info.iterations, sys.tangents)
        };
        let (it_eager, t_eager) = run(&p, 3.0);
        let (it_lazy, t_lazy) = run(&lazy, 3.0);
        assert_eq!(it_eager, it_lazy);
        assert_eq!(t_eager, it_eager + 1, "a tangent at every iterate");
        assert_eq!(t_lazy, it_lazy, "none at the converged one");
        // A warm start that must correct once and then converges: one tangent.
        let warm = NewtonParams {
            min_iterations: 1,
            rtol: 1e-6,
            ..lazy
        };
        let (it, t) = run(&warm, 2.0 + 1e-6);
        assert_eq!((it, t), (1, 1));
    }

    /// x² = λ·4 with a solve that refuses increments larger than 0.3 (as Newton does when a
    /// load step is too large): the path halves and reaches λ = 1.
    #[test]
    fn load_path_cuts_failed_increments() {
        let path = LoadPath {
            params: LoadPathParams {
                first: 0.5,
                max: 1.0,
                ..LoadPathParams::default()
            },
        };
        let mut last = 0.0;
        let mut x = vec![1.0];
        let mut seen = Vec::new();
        let info = path
            .run(
                &mut x,
                |l, x| {
                    if l - last > 0.3 {
                        return Err("too far");
                    }
                    last = l;
                    x[0] = (1.0 + 3.0 * l).sqrt();
                    Ok(NewtonInfo {
                        iterations: 2,
                        ..NewtonInfo::default()
                    })
                },
                |l, _| seen.push(l),
            )
            .unwrap();
        assert_eq!(x[0], 2.0);
        assert_eq!(*info.factors.last().unwrap(), 1.0);
        assert!(info.cuts >= 1);
        assert!(info.factors.windows(2).all(|w| w[1] - w[0] <= 0.3 + 1e-15));
        assert_eq!(seen, info.factors);
    }

    /// A snap-through in one unknown (the shape of the shallow two-bar truss):
    /// r = w³ − 3w² + 2w − λ has a limit point at w = 1 − 1/√3, λ = 2/(3√3), and another at
    /// w = 1 + 1/√3, λ = −2/(3√3): load control stalls at the first; the arc length passes
    /// both and stays on r = 0.
    struct Snap {
        lambda: f64,
        jac: f64,
    }

    impl NonlinearSystem for Snap {
        type Error = String;
        fn residual_len(&self) -> usize {
            1
        }
        fn residual(&mut self, x: &[f64], r: &mut [f64], _: bool) -> Result<f64, String> {
            let w = x[0];
            r[0] = w * w * w - 3.0 * w * w + 2.0 * w - self.lambda;
            self.jac = 3.0 * w * w - 6.0 * w + 2.0;
            Ok(0.0)
        }
        fn correction(&mut self, r: &[f64], dx: &mut [f64]) -> Result<(), String> {
            dx[0] = -r[0] / self.jac;
            Ok(())
        }
    }

    impl LoadedSystem for Snap {
        fn set_load(&mut self, lambda: f64) {
            self.lambda = lambda;
        }
        fn load_derivative(&mut self, _: &[f64], q: &mut [f64]) -> Result<(), String> {
            q[0] = -1.0;
            Ok(())
        }
    }

    #[test]
    fn arc_length_passes_both_limit_points() {
        let mut sys = Snap {
            lambda: 0.0,
            jac: 2.0,
        };
        let p = ArcLengthParams {
            length: 0.05,
            max_iterations: 12,
            rtol: 1e-12,
            atol: 1e-14,
            max_steps: 200,
            min_length: 1e-6,
        };
        let (mut x, mut l) = (vec![0.0], 0.0);
        let mut path = Vec::new();
        let pts = arc_length(&mut sys, &mut x, &mut l, &p, |lambda, x| {
            path.push((x[0], lambda));
            x[0] < 2.5
        })
        .unwrap();
        assert!(
            x[0] >= 2.5 && pts.len() > 20,
            "{x:?} after {} points",
            pts.len()
        );
        // The first limit (a maximum of λ for w < 1) and the second (a minimum for 1 < w < 2).
        let lmax = path
            .iter()
            .filter(|p| p.0 < 1.0)
            .map(|p| p.1)
            .fold(f64::MIN, f64::max);
        let lmin = path
            .iter()
            .filter(|p| p.0 > 1.0 && p.0 < 2.0)
            .map(|p| p.1)
            .fold(f64::MAX, f64::min);
        let crit = 2.0 / (3.0 * 3f64.sqrt());
        // Every point on the curve; the path rose to near the first limit and fell to near the
        // second (points 0.05 apart in w).
        for &(w, lambda) in &path {
            assert!((w * w * w - 3.0 * w * w + 2.0 * w - lambda).abs() < 1e-10);
        }
        assert!(
            lmax <= crit + 1e-12 && lmax > crit - 5e-3,
            "{lmax} vs {crit}"
        );
        assert!(
            lmin >= -crit - 1e-12 && lmin < -crit + 5e-3,
            "{lmin} vs {}",
            -crit
        );
        // The path is monotone in w: it never turned back.
        assert!(path.windows(2).all(|s| s[1].0 > s[0].0));
    }
}
