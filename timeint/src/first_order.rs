//! Generalized-α for first-order systems M ẏ + f(y) = F (the fluid's velocity; Jansen,
//! Whiting & Hulbert 2000).
//!
//! The balance is taken at M ẏ_{n+αm} + f(y_{n+αf}) = F(t_{n+αf}) and closed by
//! yₙ₊₁ = yₙ + Δt ((1 − γ) ẏₙ + γ ẏₙ₊₁). The unknown of a step is yₙ₊₁:
//!
//! ẏₙ₊₁ = (yₙ₊₁ − yₙ)/(γ Δt) − (1 − γ)/γ ẏₙ,  ∂ẏ_{n+αm}/∂yₙ₊₁ = αm/(γ Δt),
//! ∂y_{n+αf}/∂yₙ₊₁ = αf.
//!
//! Constraint unknowns without a rate (the fluid's pressure) take yₙ₊₁ itself at every level;
//! the caller applies these functions to the unknowns that have one.

use crate::GenAlpha;

/// ẏₙ₊₁ of one unknown from yₙ₊₁ and (yₙ, ẏₙ).
#[inline]
pub fn rate(dt: f64, alpha: GenAlpha, y0: f64, ydot0: f64, y1: f64) -> f64 {
    let g = alpha.gamma;
    (y1 - y0) / (g * dt) - (1.0 - g) / g * ydot0
}

/// (y_{n+αf}, ẏ_{n+αm}) of one unknown for the trial yₙ₊₁.
#[inline]
pub fn levels(dt: f64, alpha: GenAlpha, y0: f64, ydot0: f64, y1: f64) -> (f64, f64) {
    let yd1 = rate(dt, alpha, y0, ydot0, y1);
    (
        y0 + alpha.alpha_f * (y1 - y0),
        ydot0 + alpha.alpha_m * (yd1 - ydot0),
    )
}

/// The same-y predictor: yₙ₊₁ = yₙ (so ẏₙ₊₁ = (γ − 1)/γ ẏₙ by [`rate`]).
#[inline]
pub fn predict(y0: f64) -> f64 {
    y0
}

/// Derivatives of the levels with respect to yₙ₊₁.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tangent {
    /// ∂ẏ_{n+αm}/∂yₙ₊₁ = αm/(γ Δt).
    pub rate: f64,
    /// ∂y_{n+αf}/∂yₙ₊₁ = αf.
    pub value: f64,
}

impl Tangent {
    /// The coefficients for a step of `dt`.
    pub fn new(dt: f64, alpha: GenAlpha) -> Self {
        Self {
            rate: alpha.alpha_m / (alpha.gamma * dt),
            value: alpha.alpha_f,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ẏ = λ y stepped by this module, error at t = 1 against e^{λt}.
    fn decay_error(alpha: GenAlpha, lambda: f64, n: usize) -> f64 {
        let dt = 1.0 / n as f64;
        let (mut y, mut yd) = (1.0, lambda);
        let t = Tangent::new(dt, alpha);
        for _ in 0..n {
            let mut y1 = predict(y);
            let (yf, ydm) = levels(dt, alpha, y, yd, y1);
            y1 -= (ydm - lambda * yf) / (t.rate - lambda * t.value);
            yd = rate(dt, alpha, y, yd, y1);
            y = y1;
        }
        (y - lambda.exp()).abs()
    }

    #[test]
    fn second_order_accurate() {
        for rho in [0.0, 0.5, 1.0] {
            let a = GenAlpha::from_rho_inf(rho);
            let rate = (decay_error(a, -2.0, 100) / decay_error(a, -2.0, 200)).log2();
            assert!((rate - 2.0).abs() < 0.03, "ρ∞ = {rho}: rate {rate}");
        }
    }

    #[test]
    fn tangent_matches_finite_differences() {
        let (alpha, dt, h) = (GenAlpha::from_rho_inf(0.3), 0.02, 1e-6);
        let t = Tangent::new(dt, alpha);
        let (a0, b0) = levels(dt, alpha, 0.4, -1.0, 0.5);
        let (a1, b1) = levels(dt, alpha, 0.4, -1.0, 0.5 + h);
        assert!(((a1 - a0) / h / t.value - 1.0).abs() < 1e-6);
        assert!(((b1 - b0) / h / t.rate - 1.0).abs() < 1e-6);
    }
}
