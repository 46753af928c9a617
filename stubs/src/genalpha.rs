//! The verification models' linear second-order systems M a + C v + K d = F, stepped by the
//! one generalized-α of [`timeint::second_order`]: the same predictor, levels and Newmark
//! update as the wall and the leaflets, with the residual
//! M a_{n+αm} + C v_{n+αf} + K d_{n+αf} − F_{n+αf} solved exactly (one Newton correction of a
//! linear residual, with the tangent of [`Tangent`]).

use nalgebra::{DMatrix, DVector};
use protocol::GenAlpha;
use timeint::second_order::{self as so, Levels, Tangent};

/// State (d, v, a) of a linear system at one time level.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// Displacements.
    pub d: DVector<f64>,
    /// Velocities.
    pub v: DVector<f64>,
    /// Accelerations.
    pub a: DVector<f64>,
}

/// A linear second-order system advanced by generalized-α.
#[derive(Clone, Debug)]
pub struct LinearGenAlpha {
    m: DMatrix<f64>,
    c: DMatrix<f64>,
    k: DMatrix<f64>,
    /// The accepted state at tₙ.
    pub state: State,
    /// The last trial state at tₙ₊₁ (after `solve`).
    pub trial: State,
    lhs: Option<(f64, nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>)>,
}

impl LinearGenAlpha {
    /// A system at rest in (d0, v0) under the force f0 at t = 0: a0 = M⁻¹ (f0 − C v0 − K d0).
    ///
    /// # Panics
    /// If M is singular or the sizes differ (the callers build both from validated data).
    pub fn new(
        m: DMatrix<f64>,
        c: DMatrix<f64>,
        k: DMatrix<f64>,
        d0: DVector<f64>,
        v0: DVector<f64>,
        f0: &DVector<f64>,
    ) -> Self {
        let a0 = m
            .clone()
            .lu()
            .solve(&(f0 - &c * &v0 - &k * &d0))
            .expect("the mass matrix is regular");
        let state = State {
            d: d0,
            v: v0,
            a: a0,
        };
        Self {
            m,
            c,
            k,
            trial: state.clone(),
            state,
            lhs: None,
        }
    }

    /// Solves one step for the force `f` at n+αf; the trial state holds the result.
    pub fn solve(&mut self, dt: f64, p: &GenAlpha, f: &DVector<f64>) {
        let key = dt * 1e3 + p.alpha_f;
        let t = Tangent::new(dt, *p);
        if self.lhs.as_ref().is_none_or(|(k, _)| *k != key) {
            let lhs = &self.m * t.mass + &self.c * t.velocity + &self.k * t.stiffness;
            self.lhs = Some((key, lhs.lu()));
        }
        let s = &self.state;
        let prev = so::State {
            u: s.d.as_slice().to_vec(),
            v: s.v.as_slice().to_vec(),
            a: s.a.as_slice().to_vec(),
        };
        let mut next = so::predict(&prev, dt, *p);
        let lv = Levels::new(&prev, &next.u, dt, *p);
        let col = |x: &[f64]| DVector::from_column_slice(x);
        let r = &self.m * col(&lv.a_m) + &self.c * col(&lv.v_f) + &self.k * col(&lv.u_f) - f;
        let du = self.lhs.as_ref().unwrap().1.solve(&r).expect("regular");
        for (u, d) in next.u.iter_mut().zip(du.iter()) {
            *u -= d;
        }
        next.complete_step(&prev, dt, *p);
        self.trial = State {
            d: col(&next.u),
            v: col(&next.v),
            a: col(&next.a),
        };
    }

    /// d at n+αf of the trial.
    pub fn d_alpha(&self, p: &GenAlpha) -> DVector<f64> {
        (1.0 - p.alpha_f) * &self.state.d + p.alpha_f * &self.trial.d
    }

    /// v at n+αf of the trial.
    pub fn v_alpha(&self, p: &GenAlpha) -> DVector<f64> {
        (1.0 - p.alpha_f) * &self.state.v + p.alpha_f * &self.trial.v
    }

    /// Accepts the trial as the state at tₙ₊₁.
    pub fn accept(&mut self) {
        self.state = self.trial.clone();
    }

    /// Energy ½ vᵀ M v + ½ dᵀ K d of the accepted state.
    pub fn energy(&self) -> f64 {
        let s = &self.state;
        0.5 * s.v.dot(&(&self.m * &s.v)) + 0.5 * s.d.dot(&(&self.k * &s.d))
    }

    /// The flat state (d, v, a) for checkpoints.
    pub fn to_flat(&self) -> Vec<f64> {
        let s = &self.state;
        s.d.iter()
            .chain(s.v.iter())
            .chain(s.a.iter())
            .copied()
            .collect()
    }

    /// Restores a state written by [`to_flat`](Self::to_flat).
    ///
    /// # Errors
    /// If the length does not fit this system.
    pub fn from_flat(&mut self, x: &[f64]) -> Result<(), String> {
        let n = self.state.d.len();
        if x.len() != 3 * n {
            return Err(format!(
                "checkpoint holds {} values, this system needs {}",
                x.len(),
                3 * n
            ));
        }
        self.state = State {
            d: DVector::from_column_slice(&x[..n]),
            v: DVector::from_column_slice(&x[n..2 * n]),
            a: DVector::from_column_slice(&x[2 * n..]),
        };
        self.trial = self.state.clone();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A two-mass system: after a step the balance at the levels holds to round-off, and the
    /// undamped energy is conserved at ρ∞ = 1.
    #[test]
    fn balance_holds_and_energy_is_conserved() {
        let m = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 1.0]);
        let k = DMatrix::from_row_slice(2, 2, &[3.0, -1.0, -1.0, 1.0]);
        let c = DMatrix::zeros(2, 2);
        let (d0, v0) = (
            DVector::from_vec(vec![0.1, -0.2]),
            DVector::from_vec(vec![0.0, 0.3]),
        );
        let mut s =
            LinearGenAlpha::new(m.clone(), c.clone(), k.clone(), d0, v0, &DVector::zeros(2));
        let p = GenAlpha::from_rho_inf(1.0);
        let e0 = s.energy();
        for _ in 0..500 {
            s.solve(0.2, &p, &DVector::zeros(2));
            let am = (1.0 - p.alpha_m) * &s.state.a + p.alpha_m * &s.trial.a;
            let r = &m * am + &k * s.d_alpha(&p);
            assert!(r.norm() < 1e-12, "{r}");
            s.accept();
        }
        assert!(((s.energy() - e0) / e0).abs() < 1e-12);
    }
}
