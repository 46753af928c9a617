//! Linear solvers over faer: sparse Cholesky (symmetric positive definite) and LU (general)
//! that keep their symbolic analysis (ordering, elimination tree, supernodes) and refactor only
//! the values when the matrix changes but its pattern does not — every Newton iteration and
//! time step of the solvers. The iterative methods live in [`crate::krylov`].

use faer::linalg::solvers::SolveCore;
use faer::sparse::linalg::solvers::{Llt, Lu, SymbolicLlt, SymbolicLu};
use faer::{Conj, MatMut, Side};

use crate::assembly::SparseMatrix;
use crate::knots::IgaError;

fn fail(what: &'static str, e: impl std::fmt::Debug) -> IgaError {
    IgaError::Factorization {
        what,
        detail: format!("{e:?}"),
    }
}

/// Sparse Cholesky LLᵀ of a symmetric positive definite matrix (its lower triangle is read).
#[derive(Debug)]
pub struct Cholesky {
    symbolic: SymbolicLlt<usize>,
    numeric: Option<Llt<usize, f64>>,
}

impl Cholesky {
    /// The symbolic analysis of `a`'s pattern (AMD ordering), without numeric factorization.
    ///
    /// # Errors
    /// [`IgaError::Factorization`].
    pub fn analyze(a: &SparseMatrix) -> Result<Self, IgaError> {
        let symbolic = SymbolicLlt::try_new(a.as_faer().symbolic(), Side::Lower)
            .map_err(|e| fail("symbolic Cholesky", e))?;
        Ok(Self {
            symbolic,
            numeric: None,
        })
    }

    /// Analysis and factorization.
    ///
    /// # Errors
    /// [`IgaError::Factorization`], e.g. if `a` is not positive definite.
    pub fn new(a: &SparseMatrix) -> Result<Self, IgaError> {
        let mut c = Self::analyze(a)?;
        c.factor(a)?;
        Ok(c)
    }

    /// Numeric factorization of `a` (same pattern as analysed), reusing the symbolic analysis.
    ///
    /// # Errors
    /// [`IgaError::Factorization`].
    pub fn factor(&mut self, a: &SparseMatrix) -> Result<(), IgaError> {
        self.numeric = Some(
            Llt::try_new_with_symbolic(self.symbolic.clone(), a.as_faer(), Side::Lower)
                .map_err(|e| fail("Cholesky", e))?,
        );
        crate::clear_upper_simd_state();
        Ok(())
    }

    /// Solves A x = b in place.
    ///
    /// # Panics
    /// Before [`factor`](Self::factor).
    pub fn solve_in_place(&self, b: &mut [f64]) {
        let n = b.len();
        let m = MatMut::from_column_major_slice_mut(b, n, 1);
        self.numeric
            .as_ref()
            .expect("factor before solving")
            .solve_in_place_with_conj(Conj::No, m);
        crate::clear_upper_simd_state();
    }
}

/// Sparse LU with partial pivoting of a general square matrix.
#[derive(Debug)]
pub struct SparseLu {
    symbolic: SymbolicLu<usize>,
    numeric: Option<Lu<usize, f64>>,
}

impl SparseLu {
    /// The symbolic analysis of `a`'s pattern (COLAMD ordering).
    ///
    /// # Errors
    /// [`IgaError::Factorization`].
    pub fn analyze(a: &SparseMatrix) -> Result<Self, IgaError> {
        let symbolic =
            SymbolicLu::try_new(a.as_faer().symbolic()).map_err(|e| fail("symbolic LU", e))?;
        Ok(Self {
            symbolic,
            numeric: None,
        })
    }

    /// Analysis and factorization.
    ///
    /// # Errors
    /// [`IgaError::Factorization`], e.g. for a singular matrix.
    pub fn new(a: &SparseMatrix) -> Result<Self, IgaError> {
        let mut c = Self::analyze(a)?;
        c.factor(a)?;
        Ok(c)
    }

    /// Numeric factorization reusing the symbolic analysis.
    ///
    /// # Errors
    /// [`IgaError::Factorization`].
    pub fn factor(&mut self, a: &SparseMatrix) -> Result<(), IgaError> {
        self.numeric = Some(
            Lu::try_new_with_symbolic(self.symbolic.clone(), a.as_faer())
                .map_err(|e| fail("LU", e))?,
        );
        crate::clear_upper_simd_state();
        Ok(())
    }

    /// Solves A x = b in place.
    ///
    /// # Panics
    /// Before [`factor`](Self::factor).
    pub fn solve_in_place(&self, b: &mut [f64]) {
        let n = b.len();
        let m = MatMut::from_column_major_slice_mut(b, n, 1);
        self.numeric
            .as_ref()
            .expect("factor before solving")
            .solve_in_place_with_conj(Conj::No, m);
        crate::clear_upper_simd_state();
    }
}
