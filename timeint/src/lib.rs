//! # timeint: the one time integrator of valsalva
//!
//! Every process of a coupled run advances its state with the generalized-α method, at the
//! same intermediate levels t + αf Δt and t + αm Δt, with one parameter set that the coupler
//! computes from ρ∞ and sends to everyone. This crate is that method, written once:
//!
//! | module | what it holds |
//! |---|---|
//! | [`GenAlpha`] (this page) | the parameters from ρ∞ |
//! | [`second_order`] | M a + C v + f(u) = F: the state (u, v, a), the same-velocity predictor, the Newmark updates, the values at n + αf / n + αm and their derivatives |
//! | [`first_order`] | M ẏ + f(y) = F (the fluid): predictor, rate update, levels |
//! | [`amplification`] | the amplification matrices of both in closed form and their spectral radii |
//! | [`multiplier`] | the semi-implicit update of the fluid–structure multiplier λ (dynamic augmented Lagrangian) |
//!
//! ## The parameter set of a coupled run
//! From the spectral radius at infinity ρ∞ ∈ [0, 1] (Jansen, Whiting & Hulbert 2000, for
//! first-order systems):
//!
//! αm = (3 − ρ∞)/(2(1 + ρ∞)),  αf = 1/(1 + ρ∞),  γ = ½ + αm − αf,  β = (1 + αm − αf)²/4.
//!
//! The paper's method (Bazilevs, Calo, Hughes & Zhang 2008; Hsu et al. 2014) uses this set for
//! the fluid *and* for the structures, so that fluid and structure evaluate their residuals at
//! the same levels and the interface velocity u_f = u_s holds at one time t + αf Δt on both
//! sides. Both are second-order accurate. The price is paid by the second-order systems: their
//! high-frequency spectral radius is (1 + 3ρ∞)/(3 + ρ∞) instead of ρ∞ (0.714 at ρ∞ = 0.5);
//! Chung & Hulbert's αm = (2 − ρ∞)/(1 + ρ∞) ([`GenAlpha::chung_hulbert`]) would reach ρ∞ on
//! a structure alone but put it at another αm level than the fluid. valsalva runs the shared
//! set everywhere, including every verification and benchmark of a solver.
//!
//! ## Example
//! ```
//! use timeint::GenAlpha;
//! use timeint::second_order::{predict, Levels, State, Tangent};
//! // ü + u = 0 from u = 1: one step, its (linear) residual solved exactly.
//! let alpha = GenAlpha::from_rho_inf(1.0);
//! let (dt, prev) = (0.1, State { u: vec![1.0], v: vec![0.0], a: vec![-1.0] });
//! let mut next = predict(&prev, dt, alpha);
//! let (lv, t) = (Levels::new(&prev, &next.u, dt, alpha), Tangent::new(dt, alpha));
//! next.u[0] -= (lv.a_m[0] + lv.u_f[0]) / (t.mass + t.stiffness);
//! next.complete_step(&prev, dt, alpha);
//! assert!((next.u[0] - 0.1f64.cos()).abs() < 1e-4);
//! ```
#![deny(missing_docs)]

pub mod amplification;
pub mod first_order;
pub mod multiplier;
pub mod second_order;

use serde::{Deserialize, Serialize};

/// Parameters of the generalized-α method, shared by every process of a run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GenAlpha {
    /// Spectral radius at infinite frequency ρ∞ (of a first-order system).
    pub rho_inf: f64,
    /// αm: the level n + αm at which inertia (rates) are evaluated.
    pub alpha_m: f64,
    /// αf: the level n + αf at which everything else, and every exchanged field, is evaluated.
    pub alpha_f: f64,
    /// γ of the velocity (rate) update.
    pub gamma: f64,
    /// β of the Newmark displacement update.
    pub beta: f64,
}

impl GenAlpha {
    /// The parameter set of a coupled run (see the [crate docs](crate)) for ρ∞, which the
    /// caller has checked to lie in [0, 1].
    pub fn from_rho_inf(rho_inf: f64) -> Self {
        Self::with_alpha_m(rho_inf, (3.0 - rho_inf) / (2.0 * (1.0 + rho_inf)))
    }

    /// Chung & Hulbert's set for a second-order system alone, αm = (2 − ρ∞)/(1 + ρ∞): its
    /// high-frequency spectral radius is ρ∞. Not used by a coupled run; kept to show, in tests,
    /// what the shared set gives up.
    pub fn chung_hulbert(rho_inf: f64) -> Self {
        Self::with_alpha_m(rho_inf, (2.0 - rho_inf) / (1.0 + rho_inf))
    }

    fn with_alpha_m(rho_inf: f64, alpha_m: f64) -> Self {
        let alpha_f = 1.0 / (1.0 + rho_inf);
        Self {
            rho_inf,
            alpha_m,
            alpha_f,
            gamma: 0.5 + alpha_m - alpha_f,
            beta: 0.25 * (1.0 + alpha_m - alpha_f).powi(2),
        }
    }

    /// t + αf Δt.
    pub fn t_alpha_f(&self, t: f64, dt: f64) -> f64 {
        t + self.alpha_f * dt
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed forms at the ends of the range: ρ∞ = 1 is the trapezoidal rule / the
    /// midpoint levels; ρ∞ = 0 annihilates the highest frequencies in one step.
    #[test]
    fn parameters_of_the_shared_set() {
        let a = GenAlpha::from_rho_inf(1.0);
        assert_eq!(
            (a.alpha_m, a.alpha_f, a.gamma, a.beta),
            (0.5, 0.5, 0.5, 0.25)
        );
        let a = GenAlpha::from_rho_inf(0.0);
        assert_eq!(
            (a.alpha_m, a.alpha_f, a.gamma, a.beta),
            (1.5, 1.0, 1.0, 0.5625)
        );
        // Chung–Hulbert's set coincides at ρ∞ = 1 and differs below.
        assert_eq!(GenAlpha::chung_hulbert(1.0), GenAlpha::from_rho_inf(1.0));
        let ch = GenAlpha::chung_hulbert(0.5);
        assert!((ch.alpha_m - 1.0).abs() < 1e-15 && (ch.gamma - (1.0 / 3.0 + 0.5)).abs() < 1e-15);
    }
}
