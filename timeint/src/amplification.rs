//! The method's amplification matrices in closed form, and their spectral radii: the
//! references that the dissipation of a stepped run is checked against.
//!
//! **Second order**, ü + ω² u = 0, Ω = ω Δt, X = (u, Δt v, Δt² a): the balance at the levels
//! and the Newmark relations give, with D = αm + αf β Ω²,
//!
//! Xₙ₊₁ = A Xₙ,  A₃· = −(Ω², αf Ω², (1 − αm) + αf (½ − β) Ω²)/D,
//! A₁· = (1, 1, ½ − β) + β A₃·,  A₂· = (0, 1, 1 − γ) + γ A₃·.
//!
//! **First order**, ẏ = λ y, z = λ Δt, Y = (y, Δt ẏ), with D = αm − αf γ z:
//!
//! A₂· = (z, αf (1 − γ) z − (1 − αm))/D,  A₁· = (1, 1 − γ) + γ A₂·.
//!
//! The spectral radius is the largest modulus of the roots of det(A − μ I).

use crate::GenAlpha;

/// The second-order amplification matrix at Ω = ω Δt.
pub fn second_order_matrix(omega_dt: f64, p: &GenAlpha) -> [[f64; 3]; 3] {
    let w2 = omega_dt * omega_dt;
    let d = p.alpha_m + p.alpha_f * p.beta * w2;
    let ra = [
        -w2 / d,
        -p.alpha_f * w2 / d,
        -((1.0 - p.alpha_m) + p.alpha_f * (0.5 - p.beta) * w2) / d,
    ];
    let ru = [
        1.0 + p.beta * ra[0],
        1.0 + p.beta * ra[1],
        0.5 - p.beta + p.beta * ra[2],
    ];
    let rv = [
        p.gamma * ra[0],
        1.0 + p.gamma * ra[1],
        1.0 - p.gamma + p.gamma * ra[2],
    ];
    [ru, rv, ra]
}

/// The first-order amplification matrix at z = λ Δt.
pub fn first_order_matrix(z: f64, p: &GenAlpha) -> [[f64; 2]; 2] {
    let d = p.alpha_m - p.alpha_f * p.gamma * z;
    let rd = [
        z / d,
        (p.alpha_f * (1.0 - p.gamma) * z - (1.0 - p.alpha_m)) / d,
    ];
    [[1.0 + p.gamma * rd[0], 1.0 - p.gamma + p.gamma * rd[1]], rd]
}

/// Spectral radius of the second-order method at Ω = ω Δt.
pub fn second_order_radius(omega_dt: f64, p: &GenAlpha) -> f64 {
    let a = second_order_matrix(omega_dt, p);
    // det(μI − A) = μ³ − c₂ μ² + c₁ μ − c₀.
    let c2 = a[0][0] + a[1][1] + a[2][2];
    let minor = |i: usize, j: usize| a[i][i] * a[j][j] - a[i][j] * a[j][i];
    let c1 = minor(0, 1) + minor(0, 2) + minor(1, 2);
    let c0 = a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
    cubic_roots_max_modulus(-c2, c1, -c0)
}

/// Spectral radius of the first-order method at z = λ Δt.
pub fn first_order_radius(z: f64, p: &GenAlpha) -> f64 {
    let a = first_order_matrix(z, p);
    let (tr, det) = (a[0][0] + a[1][1], a[0][0] * a[1][1] - a[0][1] * a[1][0]);
    quadratic_max_modulus(-tr, det)
}

/// max |μ| over the roots of μ² + b μ + c.
fn quadratic_max_modulus(b: f64, c: f64) -> f64 {
    let disc = b * b - 4.0 * c;
    if disc >= 0.0 {
        let s = disc.sqrt();
        ((-b + s) / 2.0).abs().max(((-b - s) / 2.0).abs())
    } else {
        // Complex pair: |μ|² = c.
        c.sqrt()
    }
}

/// max |μ| over the roots of μ³ + a μ² + b μ + c: one real root by bisection (a real cubic
/// has one), polished by Newton, then the quadratic left after deflation.
fn cubic_roots_max_modulus(a: f64, b: f64, c: f64) -> f64 {
    let f = |x: f64| ((x + a) * x + b) * x + c;
    let bound = 1.0 + a.abs().max(b.abs()).max(c.abs());
    let (mut lo, mut hi) = (-bound, bound);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let mut r = 0.5 * (lo + hi);
    for _ in 0..3 {
        let df = (3.0 * r + 2.0 * a) * r + b;
        if df != 0.0 {
            r -= f(r) / df;
        }
    }
    // μ³ + a μ² + b μ + c = (μ − r)(μ² + (a + r) μ + (b + (a + r) r)).
    let q1 = a + r;
    let q0 = b + q1 * r;
    r.abs().max(quadratic_max_modulus(q1, q0))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The high-frequency limits: ρ∞ for a first-order system under the shared set (what ρ∞
    /// means); (1 + 3ρ∞)/(3 + ρ∞) for a second-order one (its eigenvalue −ρ∞ and the double
    /// (δ − 1)/(δ + 1), δ = αm − αf); ρ∞ again for Chung–Hulbert's set on a second-order one.
    #[test]
    fn high_frequency_limits() {
        for rho in [0.0, 0.25, 0.5, 0.8, 1.0] {
            let p = GenAlpha::from_rho_inf(rho);
            let r1 = first_order_radius(-1e12, &p);
            assert!((r1 - rho).abs() < 1e-5, "first order, ρ∞ = {rho}: {r1}");
            let r2 = second_order_radius(1e9, &p);
            let lim = (1.0 + 3.0 * rho) / (3.0 + rho);
            assert!(
                (r2 - lim).abs() < 1e-4,
                "second order, ρ∞ = {rho}: {r2} vs {lim}"
            );
            let ch = second_order_radius(1e9, &GenAlpha::chung_hulbert(rho));
            assert!((ch - rho).abs() < 1e-4, "Chung–Hulbert, ρ∞ = {rho}: {ch}");
            // No damping of the resolved frequencies (1 − O(Ω⁴)); unconditionally stable.
            assert!((second_order_radius(1e-3, &p) - 1.0).abs() < 1e-9);
            // (At ρ∞ = 1 the roots have modulus 1 and the cubic is ill-conditioned at large
            // Ω: round-off of 1e-10 at Ω = 1e4.)
            for k in -30..=40 {
                let x = 10f64.powf(f64::from(k) / 10.0);
                assert!(second_order_radius(x, &p) <= 1.0 + 1e-9, "Ω = {x}");
                assert!(first_order_radius(-x, &p) <= 1.0 + 1e-12, "z = −{x}");
            }
        }
    }

    /// The matrix is the method: for the oscillator stepped by `second_order`, A Xₙ = Xₙ₊₁.
    #[test]
    fn matrix_reproduces_a_step() {
        use crate::second_order::{Levels, State, Tangent, predict};
        let (p, dt, w2) = (GenAlpha::from_rho_inf(0.3), 0.7, 5.0);
        let prev = State {
            u: vec![0.3],
            v: vec![-1.1],
            a: vec![0.4],
        };
        let mut next = predict(&prev, dt, p);
        let t = Tangent::new(dt, p);
        let lv = Levels::new(&prev, &next.u, dt, p);
        next.u[0] -= (lv.a_m[0] + w2 * lv.u_f[0]) / (t.mass + w2 * t.stiffness);
        next.complete_step(&prev, dt, p);
        let a = second_order_matrix(w2.sqrt() * dt, &p);
        let x = [prev.u[0], dt * prev.v[0], dt * dt * prev.a[0]];
        let y = [next.u[0], dt * next.v[0], dt * dt * next.a[0]];
        for i in 0..3 {
            let ax: f64 = (0..3).map(|j| a[i][j] * x[j]).sum();
            assert!((ax - y[i]).abs() < 1e-12, "row {i}: {ax} vs {}", y[i]);
        }
    }

    #[test]
    fn cubic_roots() {
        // (μ − 0.5)(μ² + 0.64) → max 0.8; (μ + 2)(μ − 1)(μ − 0.1) → 2.
        assert!((cubic_roots_max_modulus(-0.5, 0.64, -0.32) - 0.8).abs() < 1e-12);
        let (a, b, c) = (2.0 - 1.1, -2.0 * 1.1 + 0.1, 0.2);
        assert!((cubic_roots_max_modulus(a, b, c) - 2.0).abs() < 1e-12);
    }
}
