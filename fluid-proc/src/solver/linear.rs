//! The linear strategy: GMRES with a node-block ILU(0) kept while it works (the outlets'
//! rank-one terms in the operator), sparse LU for small systems (Woodbury for the rank-one
//! terms) and as the fallback when GMRES with a fresh ILU(0) fails.

use super::*;

/// How the Newton systems are solved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LinearSolver {
    /// Sparse LU with the symbolic analysis reused (small problems).
    Direct,
    /// Restarted GMRES right-preconditioned by the node-block ILU(0) of the tangent
    /// ([`BlockIlu0`] over 4 × 4 blocks: the velocity and pressure of one control point).
    Gmres(GmresParams),
}

/// Linear-solver state kept across Newton iterations and steps.
pub(super) enum Factor {
    None,
    Lu(Box<SparseLu>),
    Ilu(Box<IluState>),
}

/// GMRES with a block ILU(0) preconditioner that is kept while it works: a solve with kept
/// factors stops at twice the iterations of the solve right after the last factorization
/// (at least 20); the factors are then refreshed and GMRES continues from its iterate.
pub(super) struct IluState {
    csr: BlockCsr<4>,
    ilu: BlockIlu0<4>,
    gmres: Gmres,
    /// Iterations of the first solve after the last factorization.
    base: Option<usize>,
}

/// Refactors `ilu` from the values of `csr`, adding its time to `seconds` and one to `count`.
pub(super) fn refactor_timed(
    ilu: &mut BlockIlu0<4>,
    csr: &BlockCsr<4>,
    seconds: &mut f64,
    count: &mut usize,
) -> Result<(), IgaError> {
    let t = Instant::now();
    ilu.refactor(csr)?;
    *seconds += t.elapsed().as_secs_f64();
    *count += 1;
    Ok(())
}

impl FluidSolver {
    /// Solves K δ = b in place; returns the Krylov iteration count for GMRES.
    pub(super) fn solve_linear(
        &mut self,
        k: &SparseMatrix,
        rank_one: &[(f64, Vec<f64>)],
        b: &mut [f64],
        how: LinearSolver,
    ) -> Result<Option<usize>, FluidError> {
        match how {
            LinearSolver::Direct => {
                if !matches!(self.factor, Factor::Lu(_)) {
                    self.factor = Factor::Lu(Box::new(SparseLu::analyze(k)?));
                }
                let Factor::Lu(lu) = &mut self.factor else {
                    unreachable!()
                };
                lu.factor(k)?;
                self.factorizations += 1;
                lu.solve_in_place(b);
                if !rank_one.is_empty() {
                    woodbury(lu, rank_one, b);
                }
                Ok(None)
            }
            LinearSolver::Gmres(gp) => {
                // Whether the ILU(0) is of this matrix (made or refactored in this call).
                let mut fresh = false;
                if !matches!(self.factor, Factor::Ilu(_)) {
                    let csr = BlockCsr::from_csc(k)?;
                    let t = Instant::now();
                    let ilu = match BlockIlu0::new(&csr) {
                        Ok(ilu) => ilu,
                        Err(e) => {
                            let rhs = b.to_vec();
                            return self.direct_fallback(k, rank_one, &rhs, b, e);
                        }
                    };
                    self.preconditioner_seconds += t.elapsed().as_secs_f64();
                    self.factor = Factor::Ilu(Box::new(IluState {
                        csr,
                        ilu,
                        gmres: Gmres::new(gp),
                        base: None,
                    }));
                    self.factorizations += 1;
                    fresh = true;
                } else if let Factor::Ilu(st) = &mut self.factor {
                    st.csr.refresh(k);
                    if !self.reuse_preconditioner {
                        if let Err(e) = refactor_timed(
                            &mut st.ilu,
                            &st.csr,
                            &mut self.preconditioner_seconds,
                            &mut self.factorizations,
                        ) {
                            // A singular pivot block: the kept ILU is of no matrix now.
                            self.factor = Factor::None;
                            let rhs = b.to_vec();
                            return self.direct_fallback(k, rank_one, &rhs, b, e);
                        }
                        fresh = true;
                    }
                }
                let Factor::Ilu(st) = &mut self.factor else {
                    unreachable!()
                };
                let rhs = b.to_vec();
                b.iter_mut().for_each(|v| *v = 0.0);
                let op = Augmented {
                    a: &st.csr,
                    terms: rank_one,
                };
                // A kept (stale) preconditioner gets twice the iterations it took when fresh
                // (at least 20, and 20 when that is unknown: after a failure); past that it is
                // refactored and GMRES goes on from where it stopped. (A stale factor that
                // was taken for a fresh one ran GMRES to its 2,000-iteration cap before the
                // sparse-LU fallback, every Newton iteration after a first failure.)
                let limit = if fresh {
                    usize::MAX
                } else {
                    st.base.map_or(20, |b0| (2 * b0).max(20))
                };
                let mut spent = 0;
                let info = match st.gmres.solve_limited(&op, &st.ilu, &rhs, b, limit) {
                    Ok(info) => info,
                    Err(IgaError::NoConvergence { iterations, .. }) if !fresh => {
                        spent = iterations;
                        if let Err(e) = refactor_timed(
                            &mut st.ilu,
                            &st.csr,
                            &mut self.preconditioner_seconds,
                            &mut self.factorizations,
                        ) {
                            self.factor = Factor::None;
                            return self.direct_fallback(k, rank_one, &rhs, b, e);
                        }
                        fresh = true;
                        if b.iter().any(|v| !v.is_finite()) {
                            b.iter_mut().for_each(|v| *v = 0.0);
                        }
                        match st.gmres.solve(&op, &st.ilu, &rhs, b) {
                            Ok(info) => info,
                            Err(e) => {
                                st.base = None;
                                return self.direct_fallback(k, rank_one, &rhs, b, e);
                            }
                        }
                    }
                    Err(e) => {
                        st.base = None;
                        return self.direct_fallback(k, rank_one, &rhs, b, e);
                    }
                };
                if fresh {
                    st.base = Some(info.iterations);
                }
                Ok(Some(info.iterations + spent))
            }
        }
    }
}

impl FluidSolver {
    /// When GMRES with a fresh ILU(0) fails (strongly convective systems can defeat ILU(0)),
    /// systems up to [`DIRECT_FALLBACK_DOFS`] unknowns are solved by sparse LU instead (the
    /// linear-iteration count then reads 0); larger ones report the GMRES failure.
    fn direct_fallback(
        &mut self,
        k: &SparseMatrix,
        rank_one: &[(f64, Vec<f64>)],
        rhs: &[f64],
        b: &mut [f64],
        err: IgaError,
    ) -> Result<Option<usize>, FluidError> {
        if rhs.len() > DIRECT_FALLBACK_DOFS || !self.direct_fallback {
            return Err(err.into());
        }
        let lu = SparseLu::new(k)?;
        self.factorizations += 1;
        b.copy_from_slice(rhs);
        lu.solve_in_place(b);
        if !rank_one.is_empty() {
            woodbury(&lu, rank_one, b);
        }
        Ok(Some(0))
    }
}

/// Largest system that [`FluidSolver`] solves by sparse LU when GMRES fails.
pub const DIRECT_FALLBACK_DOFS: usize = 60_000;

/// A sparse matrix plus rank-one terms Σ coef c cᵀ.
pub(super) struct Augmented<'a> {
    a: &'a BlockCsr<4>,
    terms: &'a [(f64, Vec<f64>)],
}

impl LinearOperator for Augmented<'_> {
    fn nrows(&self) -> usize {
        self.a.nrows()
    }

    fn apply(&self, x: &[f64], y: &mut [f64]) {
        self.a.apply(x, y);
        for (coef, c) in self.terms {
            let s = coef * c.iter().zip(x).map(|(a, b)| a * b).sum::<f64>();
            for (yi, ci) in y.iter_mut().zip(c) {
                *yi += s * ci;
            }
        }
    }
}

/// Turns y = K⁻¹ b (in `b`) into (K + C D Cᵀ)⁻¹ b by the Woodbury identity:
/// x = y − Z (D⁻¹ + Cᵀ Z)⁻¹ Cᵀ y with Z = K⁻¹ C.
pub(super) fn woodbury(lu: &SparseLu, terms: &[(f64, Vec<f64>)], b: &mut [f64]) {
    let k = terms.len();
    let z: Vec<Vec<f64>> = terms
        .iter()
        .map(|(_, c)| {
            let mut z = c.clone();
            lu.solve_in_place(&mut z);
            z
        })
        .collect();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    // S = D⁻¹ + Cᵀ Z (k × k) with the right-hand side Cᵀ y in its last column.
    let mut s = vec![vec![0.0; k + 1]; k];
    for i in 0..k {
        for j in 0..k {
            s[i][j] = dot(&terms[i].1, &z[j]) + if i == j { 1.0 / terms[i].0 } else { 0.0 };
        }
        s[i][k] = dot(&terms[i].1, b);
    }
    // Gaussian elimination with partial pivoting (k is the number of outlets).
    for col in 0..k {
        let piv = (col..k)
            .max_by(|&a, &b| s[a][col].abs().total_cmp(&s[b][col].abs()))
            .expect("non-empty");
        s.swap(col, piv);
        for row in col + 1..k {
            let f = s[row][col] / s[col][col];
            for j in col..=k {
                s[row][j] -= f * s[col][j];
            }
        }
    }
    let mut w = vec![0.0; k];
    for i in (0..k).rev() {
        let mut v = s[i][k];
        for j in i + 1..k {
            v -= s[i][j] * w[j];
        }
        w[i] = v / s[i][i];
    }
    for (zj, wj) in z.iter().zip(&w) {
        for (bi, zi) in b.iter_mut().zip(zj) {
            *bi -= wj * zi;
        }
    }
}
