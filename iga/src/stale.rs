//! The one policy of "a stale factor preconditions GMRES" (the wall and the leaflets): the
//! sparse factorization of an earlier tangent (same pattern) preconditions GMRES on the current
//! one, whose solution is still the current tangent's Newton step to GMRES's tolerance; the
//! factor is refreshed when GMRES needed more than `refactor_after` iterations (before the
//! next solve) or failed (at once, and GMRES runs again). A fresh factor of the very operator
//! solves directly.
//!
//! Factoring costs tens of GMRES iterations at these sizes, and the tangent of a Newton step
//! or a time step changes little from the last, so the factor is kept as long as it works.

use crate::assembly::SparseMatrix;
use crate::knots::IgaError;
use crate::krylov::{Gmres, GmresParams, LinearOperator, Preconditioner};
use crate::solve::{Cholesky, SparseLu};

/// A sparse factorization that can take new values of the same pattern.
pub trait Factorization: Sized + Sync {
    /// Analysis and factorization of `a`.
    ///
    /// # Errors
    /// [`IgaError::Factorization`].
    fn new(a: &SparseMatrix) -> Result<Self, IgaError>;
    /// New values, same pattern.
    ///
    /// # Errors
    /// [`IgaError::Factorization`].
    fn factor(&mut self, a: &SparseMatrix) -> Result<(), IgaError>;
    /// x = A⁻¹ x.
    fn solve_in_place(&self, x: &mut [f64]);
}

impl Factorization for Cholesky {
    fn new(a: &SparseMatrix) -> Result<Self, IgaError> {
        Cholesky::new(a)
    }
    fn factor(&mut self, a: &SparseMatrix) -> Result<(), IgaError> {
        Cholesky::factor(self, a)
    }
    fn solve_in_place(&self, x: &mut [f64]) {
        Cholesky::solve_in_place(self, x)
    }
}

impl Factorization for SparseLu {
    fn new(a: &SparseMatrix) -> Result<Self, IgaError> {
        SparseLu::new(a)
    }
    fn factor(&mut self, a: &SparseMatrix) -> Result<(), IgaError> {
        SparseLu::factor(self, a)
    }
    fn solve_in_place(&self, x: &mut [f64]) {
        SparseLu::solve_in_place(self, x)
    }
}

struct Pre<'a, F>(&'a F);

impl<F: Factorization> Preconditioner for Pre<'_, F> {
    fn apply(&self, r: &[f64], z: &mut [f64]) {
        z.copy_from_slice(r);
        self.0.solve_in_place(z);
    }
}

/// Parameters of a [`StaleFactor`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StaleParams {
    /// GMRES on the current operator.
    pub gmres: GmresParams,
    /// A solve that took more GMRES iterations refreshes the factor before the next one.
    pub refactor_after: usize,
}

/// What one solve did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StaleInfo {
    /// GMRES iterations (0 for a direct solve).
    pub iterations: usize,
    /// Factorizations it made.
    pub factorizations: usize,
}

/// A kept factor and the policy of its use. See the [module docs](self).
pub struct StaleFactor<F> {
    params: StaleParams,
    factor: Option<F>,
    /// The factor is of the matrix as it is now.
    fresh: bool,
    /// Refresh before the next solve.
    refactor: bool,
    gmres: Gmres,
    /// Factorizations so far.
    pub factorizations: usize,
}

impl<F: Factorization> StaleFactor<F> {
    /// No factor yet.
    pub fn new(params: StaleParams) -> Self {
        Self {
            params,
            factor: None,
            fresh: false,
            refactor: false,
            gmres: Gmres::new(params.gmres),
            factorizations: 0,
        }
    }

    /// The factored matrix has new values (an assembly): the factor is stale from now on.
    pub fn values_changed(&mut self) {
        self.fresh = false;
    }

    /// The pattern changed: the next solve analyses and factors anew.
    pub fn pattern_changed(&mut self) {
        self.factor = None;
        self.fresh = false;
    }

    /// Forgets the factor and every decision about it: the next solve factors the matrix it
    /// is given, as a new `StaleFactor` would (a checkpoint: a run resumed there and one
    /// that went on solve alike).
    pub fn forget(&mut self) {
        self.factor = None;
        self.fresh = false;
        self.refactor = false;
    }

    /// Whether a factor is kept.
    pub fn has_factor(&self) -> bool {
        self.factor.is_some()
    }

    fn refresh(&mut self, m: &SparseMatrix) -> Result<(), IgaError> {
        match &mut self.factor {
            Some(f) => f.factor(m)?,
            None => self.factor = Some(F::new(m)?),
        }
        crate::clear_upper_simd_state();
        self.factorizations += 1;
        self.fresh = true;
        self.refactor = false;
        Ok(())
    }

    /// A factor of `m` as it is now (refreshed unless already fresh), for direct solves with
    /// several right-hand sides (bordered systems).
    ///
    /// # Errors
    /// [`IgaError::Factorization`].
    pub fn fresh_factor(&mut self, m: &SparseMatrix) -> Result<&F, IgaError> {
        if !self.fresh || self.factor.is_none() {
            self.refresh(m)?;
        }
        Ok(self.factor.as_ref().expect("factored"))
    }

    /// Solves A x = b, A the operator `a`, preconditioned by the factor of `m`; `a_is_m` says
    /// that A is M itself (a fresh factor then solves directly).
    ///
    /// # Errors
    /// [`IgaError::Factorization`] when M cannot be factored (e.g. not positive definite for
    /// Cholesky: the caller may fall back to another factorization); GMRES's failure with a
    /// fresh factor.
    pub fn solve(
        &mut self,
        a: &impl LinearOperator,
        m: &SparseMatrix,
        a_is_m: bool,
        b: &[f64],
        x: &mut [f64],
    ) -> Result<StaleInfo, IgaError> {
        let mut info = StaleInfo::default();
        if self.factor.is_none() || self.refactor {
            self.refresh(m)?;
            info.factorizations += 1;
        }
        loop {
            let f = self.factor.as_ref().expect("factored");
            if self.fresh && a_is_m {
                x.copy_from_slice(b);
                f.solve_in_place(x);
                crate::clear_upper_simd_state();
                return Ok(info);
            }
            x.iter_mut().for_each(|v| *v = 0.0);
            let res = self.gmres.solve(a, &Pre(f), b, x);
            crate::clear_upper_simd_state();
            match res {
                Ok(g) => {
                    info.iterations += g.iterations;
                    // A slowing preconditioner is refreshed at the next solve.
                    self.refactor = g.iterations > self.params.refactor_after;
                    return Ok(info);
                }
                Err(e) if self.fresh => return Err(e),
                Err(IgaError::NoConvergence { iterations, .. }) => {
                    info.iterations += iterations;
                    self.refresh(m)?;
                    info.factorizations += 1;
                }
                Err(e) => return Err(e),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Mass + elasticity on a small O-grid cylinder (symmetric positive definite), with the
    /// mass coefficient `m`.
    fn matrix(m: f64) -> SparseMatrix {
        use crate::assembly::{Assembler, Mode, kernels};
        let mp = crate::multipatch::ogrid_cylinder(1.0, 2.0, 0.45, None)
            .refined(2, 2)
            .unwrap();
        let asm = Assembler::new(&mp, 3);
        let k = kernels::MassElasticity {
            mass: m,
            lambda: 3.0,
            mu: 1.5,
        };
        let mut a = asm.matrix();
        asm.assemble(&mp, &k, Some(&mut a), None, Mode::Serial)
            .unwrap();
        a
    }

    #[test]
    fn stale_factor_preconditions_then_refreshes() {
        let a = matrix(2.0);
        let n = a.nrows();
        let params = StaleParams {
            gmres: GmresParams {
                restart: 40,
                rtol: 1e-12,
                atol: 0.0,
                max_iter: 40,
            },
            refactor_after: 8,
        };
        let mut s = StaleFactor::<Cholesky>::new(params);
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.1).sin()).collect();
        let mut x = vec![0.0; n];
        let check = |m: &SparseMatrix, x: &[f64]| {
            let mut y = vec![0.0; n];
            m.mul_vec(x, &mut y);
            let e = y
                .iter()
                .zip(&b)
                .map(|(a, c)| (a - c).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(e < 1e-9, "residual {e}");
        };
        // First solve: factor and solve directly.
        let i = s.solve(&a, &a, true, &b, &mut x).unwrap();
        assert_eq!((i.iterations, i.factorizations), (0, 1));
        check(&a, &x);
        // Close values: the stale factor preconditions GMRES, no factorization.
        s.values_changed();
        let a2 = matrix(2.02);
        let i = s.solve(&a2, &a2, true, &b, &mut x).unwrap();
        assert!(
            i.iterations > 0 && i.iterations <= 8 && i.factorizations == 0,
            "{i:?}"
        );
        check(&a2, &x);
        // Far values: slow → refreshed before the next solve, which is direct again.
        s.values_changed();
        let a3 = matrix(40.0);
        let i = s.solve(&a3, &a3, true, &b, &mut x).unwrap();
        assert!(i.iterations > 8 && i.factorizations == 0, "{i:?}");
        check(&a3, &x);
        s.values_changed();
        let i = s.solve(&a3, &a3, true, &b, &mut x).unwrap();
        assert_eq!((i.iterations, i.factorizations), (0, 1));
        assert_eq!(s.factorizations, 2);
    }
}
