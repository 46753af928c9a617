//! Generalized-α for second-order systems M a + C v + f(u) = F (the artery wall, the leaflets,
//! the verification models).
//!
//! The balance is taken at the intermediate levels,
//! M a_{n+αm} + C v_{n+αf} + f(u_{n+αf}) = F(t_{n+αf}), with
//! x_{n+α} = xₙ + α (xₙ₊₁ − xₙ), and closed by the Newmark relations
//!
//! uₙ₊₁ = uₙ + Δt vₙ + Δt² ((½ − β) aₙ + β aₙ₊₁),  vₙ₊₁ = vₙ + Δt ((1 − γ) aₙ + γ aₙ₊₁).
//!
//! The unknown of a step is uₙ₊₁: [`Levels`] gives u_{n+αf}, v_{n+αf}, a_{n+αm} from it, and
//! [`Tangent`] their derivatives, so the residual's Jacobian is
//! `Tangent::mass · M + Tangent::velocity · C + Tangent::stiffness · ∂f/∂u`.

use serde::{Deserialize, Serialize};

use crate::GenAlpha;

/// uₙ, vₙ, aₙ, one value per unknown (CGS: cm, cm/s, cm/s²).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// Displacement.
    pub u: Vec<f64>,
    /// Velocity.
    pub v: Vec<f64>,
    /// Acceleration.
    pub a: Vec<f64>,
}

impl State {
    /// At rest, undeformed.
    pub fn zeros(n: usize) -> Self {
        Self {
            u: vec![0.0; n],
            v: vec![0.0; n],
            a: vec![0.0; n],
        }
    }

    /// Sets v and a from u by the Newmark relations after a step of `dt` from `prev`.
    pub fn complete_step(&mut self, prev: &State, dt: f64, alpha: GenAlpha) {
        for i in 0..self.u.len() {
            let (a, v) = newmark(dt, alpha, prev.u[i], prev.v[i], prev.a[i], self.u[i]);
            self.a[i] = a;
            self.v[i] = v;
        }
    }

    /// Checks that a restored state holds `len` unknowns; `what` names the solver.
    ///
    /// # Errors
    /// A message naming both sizes.
    pub fn check_len(&self, len: usize, what: &str) -> Result<(), String> {
        if self.u.len() != len || self.v.len() != len || self.a.len() != len {
            return Err(format!(
                "{what} checkpoint of {} values; this {what} has {len}",
                self.u.len()
            ));
        }
        Ok(())
    }
}

/// Newmark: (aₙ₊₁, vₙ₊₁) of one unknown from uₙ₊₁ and (uₙ, vₙ, aₙ).
#[inline]
pub fn newmark(dt: f64, alpha: GenAlpha, u0: f64, v0: f64, a0: f64, u1: f64) -> (f64, f64) {
    let (b, g) = (alpha.beta, alpha.gamma);
    let a = (u1 - u0 - dt * v0) / (b * dt * dt) - (0.5 / b - 1.0) * a0;
    (a, v0 + dt * ((1.0 - g) * a0 + g * a))
}

/// The same-velocity predictor: vₙ₊₁ = vₙ, aₙ₊₁ = (γ − 1)/γ aₙ, uₙ₊₁ from the Newmark formula
/// (the Newmark relations hold between `prev` and the prediction).
pub fn predict(prev: &State, dt: f64, alpha: GenAlpha) -> State {
    let (b, g) = (alpha.beta, alpha.gamma);
    let a: Vec<f64> = prev.a.iter().map(|x| (g - 1.0) / g * x).collect();
    let u = (0..prev.u.len())
        .map(|i| prev.u[i] + dt * prev.v[i] + dt * dt * ((0.5 - b) * prev.a[i] + b * a[i]))
        .collect();
    State {
        u,
        v: prev.v.clone(),
        a,
    }
}

/// The values at the intermediate levels for a trial uₙ₊₁.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Levels {
    /// u_{n+αf}.
    pub u_f: Vec<f64>,
    /// v_{n+αf}.
    pub v_f: Vec<f64>,
    /// a_{n+αm}.
    pub a_m: Vec<f64>,
}

impl Levels {
    /// The levels of the trial `u` (= uₙ₊₁) after `prev`.
    pub fn new(prev: &State, u: &[f64], dt: f64, alpha: GenAlpha) -> Self {
        let mut lv = Self::default();
        lv.update(prev, u, dt, alpha);
        lv
    }

    /// The same into `self`'s buffers.
    pub fn update(&mut self, prev: &State, u: &[f64], dt: f64, alpha: GenAlpha) {
        for x in [&mut self.u_f, &mut self.v_f, &mut self.a_m] {
            x.resize(u.len(), 0.0);
        }
        let (am, af) = (alpha.alpha_m, alpha.alpha_f);
        for (i, &ui) in u.iter().enumerate() {
            let (a1, v1) = newmark(dt, alpha, prev.u[i], prev.v[i], prev.a[i], ui);
            self.u_f[i] = prev.u[i] + af * (ui - prev.u[i]);
            self.v_f[i] = prev.v[i] + af * (v1 - prev.v[i]);
            self.a_m[i] = prev.a[i] + am * (a1 - prev.a[i]);
        }
    }
}

/// Derivatives of the levels with respect to uₙ₊₁ (the same for every unknown).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tangent {
    /// ∂a_{n+αm}/∂uₙ₊₁ = αm/(β Δt²).
    pub mass: f64,
    /// ∂v_{n+αf}/∂uₙ₊₁ = αf γ/(β Δt).
    pub velocity: f64,
    /// ∂u_{n+αf}/∂uₙ₊₁ = αf.
    pub stiffness: f64,
}

impl Tangent {
    /// The coefficients for a step of `dt`.
    pub fn new(dt: f64, alpha: GenAlpha) -> Self {
        let b = alpha.beta;
        Self {
            mass: alpha.alpha_m / (b * dt * dt),
            velocity: alpha.alpha_f * alpha.gamma / (b * dt),
            stiffness: alpha.alpha_f,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The oscillator ü + ω² u = 0 stepped by this module (one exact solve of the linear
    /// residual per step): error at t = 1 against cos(ωt) for Δt and Δt/2.
    fn oscillator_error(alpha: GenAlpha, n: usize) -> f64 {
        let dt = 1.0 / n as f64;
        let w2 = 4.0;
        let mut st = State {
            u: vec![1.0],
            v: vec![0.0],
            a: vec![-w2],
        };
        let t = Tangent::new(dt, alpha);
        for _ in 0..n {
            let mut next = predict(&st, dt, alpha);
            let lv = Levels::new(&st, &next.u, dt, alpha);
            let r = lv.a_m[0] + w2 * lv.u_f[0];
            next.u[0] -= r / (t.mass + w2 * t.stiffness);
            next.complete_step(&st, dt, alpha);
            st = next;
        }
        (st.u[0] - 2f64.cos()).abs()
    }

    /// Second order for every ρ∞ of the shared set.
    #[test]
    fn second_order_accurate() {
        for rho in [0.0, 0.5, 1.0] {
            let a = GenAlpha::from_rho_inf(rho);
            let rate = (oscillator_error(a, 200) / oscillator_error(a, 400)).log2();
            assert!((rate - 2.0).abs() < 0.02, "ρ∞ = {rho}: rate {rate}");
        }
    }

    /// ρ∞ = 1 conserves the energy ½ v² + ½ ω² u² of the oscillator to round-off.
    #[test]
    fn energy_conserved_at_rho_one() {
        let alpha = GenAlpha::from_rho_inf(1.0);
        let (dt, w2) = (0.3, 9.0);
        let mut st = State {
            u: vec![1.0],
            v: vec![0.5],
            a: vec![-w2],
        };
        let e = |s: &State| 0.5 * s.v[0] * s.v[0] + 0.5 * w2 * s.u[0] * s.u[0];
        let e0 = e(&st);
        let t = Tangent::new(dt, alpha);
        for _ in 0..1000 {
            let mut next = predict(&st, dt, alpha);
            let lv = Levels::new(&st, &next.u, dt, alpha);
            next.u[0] -= (lv.a_m[0] + w2 * lv.u_f[0]) / (t.mass + w2 * t.stiffness);
            next.complete_step(&st, dt, alpha);
            st = next;
        }
        assert!(((e(&st) - e0) / e0).abs() < 1e-12, "{} vs {e0}", e(&st));
    }

    /// Constant acceleration is integrated exactly; the tangent matches finite differences of
    /// the levels.
    #[test]
    fn constant_acceleration_and_tangent() {
        let alpha = GenAlpha::from_rho_inf(0.5);
        let (acc, dt) = (3.0, 0.1);
        let prev = State {
            u: vec![0.0],
            v: vec![0.0],
            a: vec![acc],
        };
        let mut next = predict(&prev, dt, alpha);
        next.u = vec![0.5 * acc * dt * dt];
        next.complete_step(&prev, dt, alpha);
        assert!((next.a[0] - acc).abs() < 1e-12 && (next.v[0] - acc * dt).abs() < 1e-12);
        let t = Tangent::new(dt, alpha);
        let h = 1e-6;
        let l0 = Levels::new(&prev, &[0.01], dt, alpha);
        let l1 = Levels::new(&prev, &[0.01 + h], dt, alpha);
        let fd = |a: &[f64], b: &[f64]| (b[0] - a[0]) / h;
        assert!((fd(&l0.a_m, &l1.a_m) / t.mass - 1.0).abs() < 1e-6);
        assert!((fd(&l0.v_f, &l1.v_f) / t.velocity - 1.0).abs() < 1e-6);
        assert!((fd(&l0.u_f, &l1.u_f) / t.stiffness - 1.0).abs() < 1e-6);
        assert!(next.check_len(1, "shell").is_ok());
        assert!(
            next.check_len(2, "shell")
                .unwrap_err()
                .contains("this shell has 2")
        );
    }
}
