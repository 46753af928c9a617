//! Restarted GMRES with right preconditioning, and the ILU(0) and Jacobi preconditioners.
//!
//! faer 0.24 has neither GMRES nor incomplete factorizations; the crates that offer them were
//! tried here and found wanting (stale factors on refactorization, a hard-wired absolute
//! tolerance), so both are written out below, over a row-compressed copy of the assembled
//! matrix whose values can be refreshed in place for a fixed pattern.
//!
//! ## GMRES(m), right-preconditioned
//! Solve A M⁻¹ y = b, x = M⁻¹ y: from x₀, r₀ = b − A x₀, v₁ = r₀/β, build the Arnoldi basis
//! A M⁻¹ V_k = V_{k+1} H̄_k (modified Gram–Schmidt), keep zⱼ = M⁻¹ vⱼ, reduce H̄_k by Givens
//! rotations so that ‖β e₁ − H̄_k y‖ (the true residual norm in exact arithmetic, since with
//! right preconditioning the minimized residual is b − A x itself) is read off for free, and
//! set x = x₀ + Z_k y_k. After every cycle of m steps, and before accepting convergence, the
//! true residual ‖b − A x‖ is recomputed, so [`GmresInfo::residual`] is never an estimate.

use rayon::prelude::*;

use crate::assembly::SparseMatrix;
use crate::knots::IgaError;

/// y = A x for an operator of order n.
pub trait LinearOperator: Sync {
    /// Order.
    fn nrows(&self) -> usize;
    /// y = A x.
    fn apply(&self, x: &[f64], y: &mut [f64]);
}

/// z = M⁻¹ r.
pub trait Preconditioner: Sync {
    /// z = M⁻¹ r.
    fn apply(&self, r: &[f64], z: &mut [f64]);
}

/// No preconditioning.
#[derive(Clone, Copy, Debug, Default)]
pub struct Identity;

impl Preconditioner for Identity {
    fn apply(&self, r: &[f64], z: &mut [f64]) {
        z.copy_from_slice(r);
    }
}

/// A square matrix in compressed-row form, sharing the pattern of an assembled
/// [`SparseMatrix`] (whose compressed columns it transposes once).
#[derive(Clone, Debug)]
pub struct CsrMatrix {
    n: usize,
    row_ptr: Vec<usize>,
    col_idx: Vec<usize>,
    values: Vec<f64>,
    /// values[k] = csc.values()[source[k]].
    source: Vec<usize>,
}

impl CsrMatrix {
    /// The row-compressed copy of `a`.
    pub fn from_csc(a: &SparseMatrix) -> Self {
        let pat = a.pattern();
        let n = a.nrows();
        let (cp, ri) = (pat.col_ptr(), pat.row_idx());
        let mut row_ptr = vec![0usize; n + 1];
        for &i in ri {
            row_ptr[i + 1] += 1;
        }
        for i in 0..n {
            row_ptr[i + 1] += row_ptr[i];
        }
        let mut fill = row_ptr.clone();
        let mut col_idx = vec![0usize; ri.len()];
        let mut source = vec![0usize; ri.len()];
        for j in 0..n {
            for k in cp[j]..cp[j + 1] {
                let i = ri[k];
                col_idx[fill[i]] = j;
                source[fill[i]] = k;
                fill[i] += 1;
            }
        }
        let values = source.iter().map(|&k| a.values()[k]).collect();
        Self {
            n,
            row_ptr,
            col_idx,
            values,
            source,
        }
    }

    /// Copies new values of a matrix with the same pattern (each Newton iteration).
    ///
    /// # Panics
    /// If the pattern's size differs.
    pub fn refresh(&mut self, a: &SparseMatrix) {
        assert_eq!(a.values().len(), self.values.len(), "another pattern");
        let src = a.values();
        self.values
            .par_iter_mut()
            .zip(&self.source)
            .for_each(|(v, &k)| *v = src[k]);
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.values.len()
    }
}

impl LinearOperator for CsrMatrix {
    fn nrows(&self) -> usize {
        self.n
    }

    fn apply(&self, x: &[f64], y: &mut [f64]) {
        y.par_chunks_mut(4096).enumerate().for_each(|(c, chunk)| {
            let first = c * 4096;
            for (r, yi) in chunk.iter_mut().enumerate() {
                let i = first + r;
                let mut s = 0.0;
                for k in self.row_ptr[i]..self.row_ptr[i + 1] {
                    s += self.values[k] * x[self.col_idx[k]];
                }
                *yi = s;
            }
        });
    }
}

impl LinearOperator for SparseMatrix {
    fn nrows(&self) -> usize {
        SparseMatrix::nrows(self)
    }

    fn apply(&self, x: &[f64], y: &mut [f64]) {
        self.mul_vec(x, y);
    }
}

/// Point Jacobi: M = diag(A).
#[derive(Clone, Debug)]
pub struct Jacobi {
    inv_diag: Vec<f64>,
}

impl Jacobi {
    /// From the diagonal of `a`.
    ///
    /// # Errors
    /// [`IgaError::Factorization`] for a zero or non-finite diagonal entry (naming the row).
    pub fn new(a: &CsrMatrix) -> Result<Self, IgaError> {
        let mut inv_diag = vec![0.0; a.n];
        for (i, d) in inv_diag.iter_mut().enumerate() {
            let k = (a.row_ptr[i]..a.row_ptr[i + 1]).find(|&k| a.col_idx[k] == i);
            let v = k.map_or(0.0, |k| a.values[k]);
            if v == 0.0 || !v.is_finite() {
                return Err(IgaError::Factorization {
                    what: "Jacobi",
                    detail: format!("diagonal entry {v} in row {i}"),
                });
            }
            *d = 1.0 / v;
        }
        Ok(Self { inv_diag })
    }
}

impl Preconditioner for Jacobi {
    fn apply(&self, r: &[f64], z: &mut [f64]) {
        z.par_iter_mut()
            .zip(r)
            .zip(&self.inv_diag)
            .for_each(|((z, r), d)| *z = r * d);
    }
}

/// The position of each row's diagonal entry in a compressed-row pattern (`what` and `row`
/// name the factorization and the kind of row in the error).
fn diagonal_positions(
    row_ptr: &[usize],
    col_idx: &[usize],
    what: &'static str,
    row: &str,
) -> Result<Vec<usize>, IgaError> {
    (0..row_ptr.len() - 1)
        .map(|i| {
            (row_ptr[i]..row_ptr[i + 1])
                .find(|&k| col_idx[k] == i)
                .ok_or_else(|| IgaError::Factorization {
                    what,
                    detail: format!("{row} {i} has no diagonal entry"),
                })
        })
        .collect()
}

/// Incomplete LU without fill, ILU(0): L U with the pattern of A, computed row by row
/// (IKJ variant): for each row i and each k < i in its pattern, l_ik = a_ik / u_kk and
/// a_ij −= l_ik u_kj for the j > k in both rows' patterns.
#[derive(Clone, Debug)]
pub struct Ilu0 {
    n: usize,
    row_ptr: Vec<usize>,
    col_idx: Vec<usize>,
    lu: Vec<f64>,
    diag: Vec<usize>,
}

impl Ilu0 {
    /// Factors `a`.
    ///
    /// # Errors
    /// [`IgaError::Factorization`] for a missing, zero or non-finite pivot (naming the row).
    pub fn new(a: &CsrMatrix) -> Result<Self, IgaError> {
        let diag = diagonal_positions(&a.row_ptr, &a.col_idx, "ILU(0)", "row")?;
        let mut f = Self {
            n: a.n,
            row_ptr: a.row_ptr.clone(),
            col_idx: a.col_idx.clone(),
            lu: Vec::new(),
            diag,
        };
        f.refactor(a)?;
        Ok(f)
    }

    /// Factors new values of the same pattern.
    ///
    /// # Errors
    /// As [`new`](Self::new).
    ///
    /// # Panics
    /// If the pattern's size differs.
    pub fn refactor(&mut self, a: &CsrMatrix) -> Result<(), IgaError> {
        assert_eq!(a.values.len(), self.col_idx.len(), "another pattern");
        self.lu.clear();
        self.lu.extend_from_slice(&a.values);
        let (rp, ci, lu, diag) = (&self.row_ptr, &self.col_idx, &mut self.lu, &self.diag);
        let mut pos = vec![usize::MAX; self.n];
        for i in 0..self.n {
            for k in rp[i]..rp[i + 1] {
                pos[ci[k]] = k;
            }
            for p in rp[i]..diag[i] {
                let k = ci[p];
                let l = lu[p] / lu[diag[k]];
                lu[p] = l;
                for q in diag[k] + 1..rp[k + 1] {
                    let t = pos[ci[q]];
                    if t != usize::MAX {
                        lu[t] -= l * lu[q];
                    }
                }
            }
            for k in rp[i]..rp[i + 1] {
                pos[ci[k]] = usize::MAX;
            }
            let d = lu[diag[i]];
            if d == 0.0 || !d.is_finite() {
                return Err(IgaError::Factorization {
                    what: "ILU(0)",
                    detail: format!("pivot {d} in row {i}"),
                });
            }
        }
        Ok(())
    }
}

impl Preconditioner for Ilu0 {
    fn apply(&self, r: &[f64], z: &mut [f64]) {
        let (rp, ci, lu, diag) = (&self.row_ptr, &self.col_idx, &self.lu, &self.diag);
        for i in 0..self.n {
            let mut s = r[i];
            for k in rp[i]..diag[i] {
                s -= lu[k] * z[ci[k]];
            }
            z[i] = s;
        }
        for i in (0..self.n).rev() {
            let mut s = z[i];
            for k in diag[i] + 1..rp[i + 1] {
                s -= lu[k] * z[ci[k]];
            }
            z[i] = s / lu[diag[i]];
        }
    }
}

/// A square matrix of B × B blocks in compressed-row form (BSR), sharing the values of an
/// assembled [`SparseMatrix`] with B unknowns per control point (the fluid's velocity and
/// pressure: B = 4). One column index serves B² values, so products and the block ILU(0)
/// below move far fewer indices than their scalar versions. Entries that the scalar pattern
/// lacks inside a stored block are held as zeros.
#[derive(Clone, Debug)]
pub struct BlockCsr<const B: usize> {
    nb: usize,
    row_ptr: Vec<usize>,
    col_idx: Vec<usize>,
    /// Block k occupies values[k B² .. (k + 1) B²], row-major.
    values: Vec<f64>,
    /// values[s] = csc.values()[source[s]], or 0 where source[s] = usize::MAX.
    source: Vec<usize>,
}

impl<const B: usize> BlockCsr<B> {
    /// The block-row-compressed copy of `a`.
    ///
    /// # Errors
    /// [`IgaError::Factorization`] if the order of `a` is not a multiple of B.
    pub fn from_csc(a: &SparseMatrix) -> Result<Self, IgaError> {
        let n = a.nrows();
        if !n.is_multiple_of(B) {
            return Err(IgaError::Factorization {
                what: "block CSR",
                detail: format!("order {n} is not a multiple of the block size {B}"),
            });
        }
        let nb = n / B;
        let pat = a.pattern();
        let (cp, ri) = (pat.col_ptr(), pat.row_idx());
        // Block pattern, row by row: block columns come in increasing order.
        let mut rows: Vec<Vec<usize>> = vec![Vec::new(); nb];
        let mut seen = vec![usize::MAX; nb];
        for jb in 0..nb {
            for j in jb * B..(jb + 1) * B {
                for &i in &ri[cp[j]..cp[j + 1]] {
                    let ib = i / B;
                    if seen[ib] != jb {
                        seen[ib] = jb;
                        rows[ib].push(jb);
                    }
                }
            }
        }
        let mut row_ptr = Vec::with_capacity(nb + 1);
        row_ptr.push(0);
        for r in &rows {
            row_ptr.push(row_ptr.last().copied().unwrap_or(0) + r.len());
        }
        let col_idx: Vec<usize> = rows.into_iter().flatten().collect();
        let bb = B * B;
        let mut source = vec![usize::MAX; col_idx.len() * bb];
        for j in 0..n {
            for k in cp[j]..cp[j + 1] {
                let i = ri[k];
                let (ib, jb) = (i / B, j / B);
                let row = &col_idx[row_ptr[ib]..row_ptr[ib + 1]];
                let pos = row_ptr[ib] + row.binary_search(&jb).expect("block in its row");
                source[pos * bb + (i % B) * B + j % B] = k;
            }
        }
        let mut m = Self {
            nb,
            row_ptr,
            col_idx,
            values: vec![0.0; source.len()],
            source,
        };
        m.refresh(a);
        Ok(m)
    }

    /// Copies new values of a matrix with the same pattern (each Newton iteration).
    ///
    /// # Panics
    /// If the order differs.
    pub fn refresh(&mut self, a: &SparseMatrix) {
        assert_eq!(a.nrows(), self.nb * B, "another matrix");
        let src = a.values();
        self.values
            .par_iter_mut()
            .zip(&self.source)
            .for_each(|(v, &k)| *v = if k == usize::MAX { 0.0 } else { src[k] });
    }
}

impl<const B: usize> LinearOperator for BlockCsr<B> {
    fn nrows(&self) -> usize {
        self.nb * B
    }

    fn apply(&self, x: &[f64], y: &mut [f64]) {
        const ROWS: usize = 1024;
        y.par_chunks_mut(ROWS * B)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (r, yb) in chunk.chunks_exact_mut(B).enumerate() {
                    let i = c * ROWS + r;
                    let mut s = [0.0; B];
                    for k in self.row_ptr[i]..self.row_ptr[i + 1] {
                        let j = self.col_idx[k];
                        block_mul_add(&self.values[k * B * B..], &x[j * B..], &mut s, 1.0);
                    }
                    yb.copy_from_slice(&s);
                }
            });
    }
}

/// s += sign · A x for the row-major B × B block at the start of `a` (f64 or f32 entries).
#[inline(always)]
fn block_mul_add<const B: usize, T: Copy + Into<f64>>(
    a: &[T],
    x: &[f64],
    s: &mut [f64; B],
    sign: f64,
) {
    let a = &a[..B * B];
    let x = &x[..B];
    for r in 0..B {
        let mut t = 0.0;
        for c in 0..B {
            t += a[r * B + c].into() * x[c];
        }
        s[r] += sign * t;
    }
}

/// The inverse of a B × B block by Gauss–Jordan elimination with partial pivoting; None if
/// it is singular or not finite.
fn invert_block<const B: usize>(a: &[f64]) -> Option<[[f64; B]; B]> {
    let mut m = [[0.0; B]; B];
    let mut inv = [[0.0; B]; B];
    for r in 0..B {
        m[r].copy_from_slice(&a[r * B..(r + 1) * B]);
        inv[r][r] = 1.0;
    }
    let scale = a[..B * B].iter().fold(0.0f64, |s, v| s.max(v.abs()));
    for c in 0..B {
        let p = (c..B)
            .max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))
            .unwrap_or(c);
        let piv = m[p][c];
        if !piv.is_finite() || piv.abs() <= 1e-14 * scale || scale == 0.0 {
            return None;
        }
        m.swap(c, p);
        inv.swap(c, p);
        let d = 1.0 / piv;
        for k in 0..B {
            m[c][k] *= d;
            inv[c][k] *= d;
        }
        for r in 0..B {
            if r != c {
                let f = m[r][c];
                if f != 0.0 {
                    for k in 0..B {
                        m[r][k] -= f * m[c][k];
                        inv[r][k] -= f * inv[c][k];
                    }
                }
            }
        }
    }
    Some(inv)
}

/// Block incomplete LU without fill, BILU(0): L U with the block pattern of A, row by row
/// (IKJ): for each block row i and each k < i in its pattern, L_ik = A_ik U_kk⁻¹ and
/// A_ij −= L_ik U_kj for the j > k in both rows' patterns. The diagonal blocks are kept
/// inverted, so applying it is two block triangular sweeps of products only.
///
/// Against the scalar [`Ilu0`] of the same matrix: the coupling of the unknowns of one control
/// point (velocity and pressure) is factored exactly, and the factorization moves B² fewer
/// indices.
///
/// The factors are computed in f64 and applied from an f32 copy: the two sweeps read every
/// factor block once per application and are bound by memory, so half the bytes is most of
/// half the time, while the rounding (a relative 6e-8 on each entry) is far below the
/// incompleteness of the factorization itself. The preconditioned operator changes; the
/// solution GMRES converges to does not (its residual is of A, in f64).
#[derive(Clone, Debug)]
pub struct BlockIlu0<const B: usize> {
    nb: usize,
    row_ptr: Vec<usize>,
    col_idx: Vec<usize>,
    /// The factors, f64, as computed (the workspace of the next factorization).
    lu: Vec<f64>,
    /// The factors rounded to f32, as applied.
    lu32: Vec<f32>,
    diag: Vec<usize>,
}

impl<const B: usize> BlockIlu0<B> {
    /// Factors `a`.
    ///
    /// # Errors
    /// [`IgaError::Factorization`] for a missing or singular diagonal block (naming the block
    /// row).
    pub fn new(a: &BlockCsr<B>) -> Result<Self, IgaError> {
        let diag = diagonal_positions(&a.row_ptr, &a.col_idx, "block ILU(0)", "block row")?;
        let mut f = Self {
            nb: a.nb,
            row_ptr: a.row_ptr.clone(),
            col_idx: a.col_idx.clone(),
            lu: Vec::new(),
            lu32: Vec::new(),
            diag,
        };
        f.refactor(a)?;
        Ok(f)
    }

    /// Factors new values of the same pattern.
    ///
    /// # Errors
    /// As [`new`](Self::new).
    ///
    /// # Panics
    /// If the pattern's size differs.
    pub fn refactor(&mut self, a: &BlockCsr<B>) -> Result<(), IgaError> {
        assert_eq!(a.col_idx.len(), self.col_idx.len(), "another pattern");
        let bb = B * B;
        self.lu.clear();
        self.lu.extend_from_slice(&a.values);
        let (rp, ci, lu, diag) = (&self.row_ptr, &self.col_idx, &mut self.lu, &self.diag);
        let mut pos = vec![usize::MAX; self.nb];
        for i in 0..self.nb {
            for k in rp[i]..rp[i + 1] {
                pos[ci[k]] = k;
            }
            for p in rp[i]..diag[i] {
                let k = ci[p];
                // L_ik = A_ik D_k⁻¹ (the diagonal block is stored inverted).
                let mut l = [[0.0; B]; B];
                let (aik, dk) = (&lu[p * bb..(p + 1) * bb], &lu[diag[k] * bb..]);
                for r in 0..B {
                    for c in 0..B {
                        let mut t = 0.0;
                        for m in 0..B {
                            t += aik[r * B + m] * dk[m * B + c];
                        }
                        l[r][c] = t;
                    }
                }
                for r in 0..B {
                    lu[p * bb + r * B..p * bb + (r + 1) * B].copy_from_slice(&l[r]);
                }
                for q in diag[k] + 1..rp[k + 1] {
                    let t = pos[ci[q]];
                    if t == usize::MAX {
                        continue;
                    }
                    let mut ukj = [[0.0; B]; B];
                    for r in 0..B {
                        ukj[r].copy_from_slice(&lu[q * bb + r * B..q * bb + (r + 1) * B]);
                    }
                    let aij = &mut lu[t * bb..(t + 1) * bb];
                    for r in 0..B {
                        for c in 0..B {
                            let mut s = 0.0;
                            for m in 0..B {
                                s += l[r][m] * ukj[m][c];
                            }
                            aij[r * B + c] -= s;
                        }
                    }
                }
            }
            for k in rp[i]..rp[i + 1] {
                pos[ci[k]] = usize::MAX;
            }
            let d = diag[i] * bb;
            let inv = invert_block::<B>(&lu[d..d + bb]).ok_or_else(|| IgaError::Factorization {
                what: "block ILU(0)",
                detail: format!(
                    "singular pivot block in block row {i} (unknowns {}..{})",
                    i * B,
                    (i + 1) * B
                ),
            })?;
            for r in 0..B {
                lu[d + r * B..d + (r + 1) * B].copy_from_slice(&inv[r]);
            }
        }
        self.lu32.clear();
        self.lu32.extend(self.lu.iter().map(|&v| v as f32));
        Ok(())
    }
}

impl<const B: usize> BlockIlu0<B> {
    /// z = (LU)⁻¹ r with the factors `lu` (f64 or their f32 copy).
    fn sweeps<T: Copy + Into<f64>>(&self, lu: &[T], r: &[f64], z: &mut [f64]) {
        let (rp, ci, diag) = (&self.row_ptr, &self.col_idx, &self.diag);
        let bb = B * B;
        for i in 0..self.nb {
            let mut s = [0.0; B];
            s.copy_from_slice(&r[i * B..(i + 1) * B]);
            for k in rp[i]..diag[i] {
                block_mul_add(&lu[k * bb..], &z[ci[k] * B..], &mut s, -1.0);
            }
            z[i * B..(i + 1) * B].copy_from_slice(&s);
        }
        for i in (0..self.nb).rev() {
            let mut s = [0.0; B];
            s.copy_from_slice(&z[i * B..(i + 1) * B]);
            for k in diag[i] + 1..rp[i + 1] {
                block_mul_add(&lu[k * bb..], &z[ci[k] * B..], &mut s, -1.0);
            }
            let mut t = [0.0; B];
            block_mul_add(&lu[diag[i] * bb..], &s, &mut t, 1.0);
            z[i * B..(i + 1) * B].copy_from_slice(&t);
        }
    }

    /// z = (LU)⁻¹ r with the f64 factors (what [`Preconditioner::apply`] rounds).
    pub fn apply_f64(&self, r: &[f64], z: &mut [f64]) {
        self.sweeps(&self.lu, r, z);
    }
}

impl<const B: usize> Preconditioner for BlockIlu0<B> {
    /// z = (LU)⁻¹ r with the f32 copy of the factors.
    fn apply(&self, r: &[f64], z: &mut [f64]) {
        self.sweeps(&self.lu32, r, z);
    }
}

/// Parameters of [`Gmres`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GmresParams {
    /// Krylov vectors per cycle, m.
    pub restart: usize,
    /// Stop when ‖b − A x‖ ≤ rtol ‖b‖ + atol.
    pub rtol: f64,
    /// Absolute tolerance (default 0).
    pub atol: f64,
    /// Total iterations (matrix–vector products) allowed.
    pub max_iter: usize,
}

impl Default for GmresParams {
    fn default() -> Self {
        Self {
            restart: 50,
            rtol: 1e-8,
            atol: 0.0,
            max_iter: 2000,
        }
    }
}

/// What a solve did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GmresInfo {
    /// Iterations (preconditioned matrix–vector products).
    pub iterations: usize,
    /// Restart cycles begun.
    pub cycles: usize,
    /// True relative residual ‖b − A x‖/‖b‖ at exit.
    pub residual: f64,
}

/// Restarted, right-preconditioned GMRES with its workspace (kept between solves).
#[derive(Clone, Debug)]
pub struct Gmres {
    params: GmresParams,
    v: Vec<Vec<f64>>,
    z: Vec<Vec<f64>>,
    w: Vec<f64>,
    h: Vec<f64>,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.par_chunks(8192)
        .zip(b.par_chunks(8192))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>())
        .sum()
}

impl Gmres {
    /// A solver with `params`.
    pub fn new(params: GmresParams) -> Self {
        Self {
            params,
            v: Vec::new(),
            z: Vec::new(),
            w: Vec::new(),
            h: Vec::new(),
        }
    }

    /// Solves A x = b from the initial guess in `x`.
    ///
    /// # Errors
    /// [`IgaError::NoConvergence`] with the true residual if `max_iter` is reached (x then
    /// holds the last iterate); also if a non-finite residual appears.
    ///
    /// # Panics
    /// If the lengths of `b`, `x` and the operator differ.
    pub fn solve(
        &mut self,
        a: &impl LinearOperator,
        m: &impl Preconditioner,
        b: &[f64],
        x: &mut [f64],
    ) -> Result<GmresInfo, IgaError> {
        self.solve_limited(a, m, b, x, usize::MAX)
    }

    /// As [`solve`](Self::solve), with at most `limit` iterations (below the parameters'
    /// `max_iter`): a caller that holds a stale preconditioner stops early, refreshes it and
    /// continues from the iterate left in `x`.
    ///
    /// # Errors
    /// As [`solve`](Self::solve), at `limit` iterations.
    ///
    /// # Panics
    /// As [`solve`](Self::solve).
    pub fn solve_limited(
        &mut self,
        a: &impl LinearOperator,
        m: &impl Preconditioner,
        b: &[f64],
        x: &mut [f64],
        limit: usize,
    ) -> Result<GmresInfo, IgaError> {
        let n = a.nrows();
        assert!(b.len() == n && x.len() == n, "vector lengths");
        let mut p = self.params;
        p.max_iter = p.max_iter.min(limit);
        let mk = p.restart.max(1);
        self.v.resize_with(mk + 1, Vec::new);
        self.z.resize_with(mk, Vec::new);
        for v in self.v.iter_mut().chain(self.z.iter_mut()) {
            v.resize(n, 0.0);
        }
        self.w.resize(n, 0.0);
        self.h.resize((mk + 1) * mk, 0.0);
        let bnorm = dot(b, b).sqrt();
        let target = p.rtol * bnorm + p.atol;
        let rel = |r: f64| if bnorm > 0.0 { r / bnorm } else { r };
        let (mut it, mut cycles) = (0, 0);
        let (mut cs, mut sn, mut g) = (vec![0.0; mk], vec![0.0; mk], vec![0.0; mk + 1]);
        loop {
            a.apply(x, &mut self.w);
            let v0 = &mut self.v[0];
            v0.par_iter_mut()
                .zip(b.par_iter().zip(&self.w))
                .for_each(|(v, (b, w))| *v = b - w);
            let beta = dot(v0, v0).sqrt();
            if !beta.is_finite() {
                return Err(IgaError::NoConvergence {
                    method: "GMRES",
                    iterations: it,
                    residual: beta,
                    target: p.rtol,
                });
            }
            if beta <= target {
                return Ok(GmresInfo {
                    iterations: it,
                    cycles,
                    residual: rel(beta),
                });
            }
            if it >= p.max_iter {
                return Err(IgaError::NoConvergence {
                    method: "GMRES",
                    iterations: it,
                    residual: rel(beta),
                    target: p.rtol,
                });
            }
            cycles += 1;
            v0.par_iter_mut().for_each(|e| *e /= beta);
            g.iter_mut().for_each(|e| *e = 0.0);
            g[0] = beta;
            let h = &mut self.h;
            let hix = |i: usize, j: usize| i * mk + j;
            let mut k = 0;
            while k < mk && it < p.max_iter {
                m.apply(&self.v[k], &mut self.z[k]);
                a.apply(&self.z[k], &mut self.w);
                for j in 0..=k {
                    let hj = dot(&self.w, &self.v[j]);
                    h[hix(j, k)] = hj;
                    let vj = &self.v[j];
                    self.w
                        .par_iter_mut()
                        .zip(vj)
                        .for_each(|(w, v)| *w -= hj * v);
                }
                let hn = dot(&self.w, &self.w).sqrt();
                h[hix(k + 1, k)] = hn;
                if hn > 0.0 {
                    let (w, vk1) = (&self.w, &mut self.v[k + 1]);
                    vk1.par_iter_mut().zip(w).for_each(|(v, w)| *v = w / hn);
                }
                for j in 0..k {
                    let (a0, a1) = (h[hix(j, k)], h[hix(j + 1, k)]);
                    h[hix(j, k)] = cs[j] * a0 + sn[j] * a1;
                    h[hix(j + 1, k)] = -sn[j] * a0 + cs[j] * a1;
                }
                let r = h[hix(k, k)].hypot(hn);
                cs[k] = h[hix(k, k)] / r;
                sn[k] = hn / r;
                h[hix(k, k)] = r;
                h[hix(k + 1, k)] = 0.0;
                g[k + 1] = -sn[k] * g[k];
                g[k] *= cs[k];
                k += 1;
                it += 1;
                if g[k].abs() <= target || hn == 0.0 {
                    break;
                }
            }
            // y = H⁻¹ g (upper triangular), x += Z y.
            let mut y = vec![0.0; k];
            for i in (0..k).rev() {
                let mut s = g[i];
                for j in i + 1..k {
                    s -= h[hix(i, j)] * y[j];
                }
                y[i] = s / h[hix(i, i)];
            }
            let z = &self.z;
            x.par_chunks_mut(8192).enumerate().for_each(|(c, chunk)| {
                let o = c * 8192;
                for (j, yj) in y.iter().enumerate() {
                    let zj = &z[j][o..o + chunk.len()];
                    for (xi, zi) in chunk.iter_mut().zip(zj) {
                        *xi += yj * zi;
                    }
                }
            });
        }
    }
}

#[cfg(test)]
mod tests;
