//! Acceleration of the coupling fixed point x ↦ x̃ = H(x) (preCICE's vocabulary): constant
//! relaxation, Aitken's dynamic relaxation, and IQN-ILS (interface quasi-Newton with an inverse
//! Jacobian from least squares, Degroote et al. 2009), with the reuse of past time windows and
//! the QR2 filter of near-dependent columns.
//!
//! Per coupling iteration k of a window, with xᵏ the values sent and x̃ᵏ = H(xᵏ) the outputs
//! that came back, rᵏ = x̃ᵏ − xᵏ:
//! - constant: xᵏ⁺¹ = ω x̃ᵏ + (1 − ω) xᵏ;
//! - Aitken: ωᵏ = −ωᵏ⁻¹ (rᵏ⁻¹ · (rᵏ − rᵏ⁻¹)) / ‖rᵏ − rᵏ⁻¹‖², restarting from ω₀ in every
//!   window. (preCICE starts a window from sign(ω_prev) min(ω₀, |ω_prev|). Aitken can stall in
//!   a window — one scalar ω cannot serve the stiff and the soft interface modes at once — and a
//!   stalled window accepted at the iteration cap leaves a poor state behind; on the elastic tube
//!   the preCICE rule then diverged in two of three runs that differed only in rounding
//!   (windows 29 and 69), the restart in none.)
//! - IQN-ILS: columns Vᵢ = rⁱ − rⁱ⁻¹, Wᵢ = x̃ⁱ − x̃ⁱ⁻¹ (newest first, never across windows),
//!   c = argmin ‖V c + rᵏ‖ (thin QR of the preconditioned V), xᵏ⁺¹ = x̃ᵏ + W c; with no column
//!   (the very first iteration) constant relaxation with ω₀.
//!
//! Reused windows carry the secant pairs of earlier windows into the next one; where the
//! interface's response changes from window to window (the valve's closure, contact coming
//! and going) they mislead the least squares: on the demo valve's closure a window that
//! reused one earlier window's 9 columns ran 30 passes unconverged, one without them
//! converged in 9. `stalled_after = N` makes a window still unconverged after N iterations
//! drop the columns of the earlier windows (it goes on with its own) and pass none of its own
//! on; reuse resumes after the next window that converges within N.

use std::collections::VecDeque;
use std::ops::Range;

use crate::case::{Acceleration as Params, Method};
use crate::fields::Field;

/// One acceleration group.
pub trait Accelerator {
    /// Given `x` = xᵏ (the values sent) and `xt` = x̃ᵏ (the outputs), writes xᵏ⁺¹ into `x`.
    fn update(&mut self, x: &mut [f64], xt: &[f64], first_in_window: bool);
    /// The window converged at (x, x̃); book-keeping for the next window.
    fn converged(&mut self, x: &[f64], xt: &[f64]);
    /// Columns in use (IQN-ILS), for reports.
    fn columns(&self) -> usize {
        0
    }
}

/// One acceleration group of the case: its fields' values packed, in order, into one vector.
pub(crate) struct Group {
    /// The member fields.
    pub fields: Vec<usize>,
    acc: Box<dyn Accelerator>,
    x: Vec<f64>,
    xt: Vec<f64>,
}

impl Group {
    /// The group of `p` over the fields `members` (their lengths known).
    pub fn new(p: &Params, members: Vec<usize>, fields: &[Field]) -> Self {
        let mut segments = Vec::new();
        let mut off = 0;
        for &f in &members {
            segments.push(off..off + fields[f].len);
            off += fields[f].len;
        }
        Self {
            fields: members,
            acc: build(p, segments),
            x: vec![0.0; off],
            xt: vec![0.0; off],
        }
    }

    /// After coupling iteration `k`: packs (x, x̃) of the members; if the window is `done`,
    /// records x as what the consumers used and sends x̃ on, else sends xᵏ⁺¹ = A(x, x̃).
    pub fn iterate(&mut self, fields: &mut [Field], k: u32, done: bool) {
        let mut off = 0;
        for &f in &self.fields {
            let fl = &fields[f];
            self.x[off..off + fl.len].copy_from_slice(&fl.value);
            self.xt[off..off + fl.len].copy_from_slice(&fl.raw);
            off += fl.len;
        }
        if done {
            let mut off = 0;
            for &f in &self.fields {
                let len = fields[f].len;
                fields[f].consumed.copy_from_slice(&self.x[off..off + len]);
                off += len;
            }
            self.acc.converged(&self.x, &self.xt);
            self.x.copy_from_slice(&self.xt);
        } else {
            self.acc.update(&mut self.x, &self.xt, k == 1);
        }
        let mut off = 0;
        for &f in &self.fields {
            let len = fields[f].len;
            fields[f].value.copy_from_slice(&self.x[off..off + len]);
            fields[f].version += 1;
            off += len;
        }
    }
}

/// Builds the accelerator of a group whose fields occupy `segments` of the group vector.
pub fn build(p: &Params, segments: Vec<Range<usize>>) -> Box<dyn Accelerator> {
    match p.method {
        Method::Constant => Box::new(Constant {
            omega: p.initial_relaxation,
        }),
        Method::Aitken => Box::new(Aitken {
            omega0: p.initial_relaxation,
            omega: p.initial_relaxation,
            prev_r: None,
        }),
        Method::IqnIls => Box::new(IqnIls::new(p, segments)),
    }
}

fn relax(x: &mut [f64], xt: &[f64], omega: f64) {
    for (x, t) in x.iter_mut().zip(xt) {
        *x = omega * t + (1.0 - omega) * *x;
    }
}

/// Dot product with four partial sums (vectorizes; a single running sum is latency-bound).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    let mut acc = [0.0; 4];
    for (x, y) in ca.zip(cb) {
        for j in 0..4 {
            acc[j] += x[j] * y[j];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Condition estimate max Lⱼⱼ/min Lⱼⱼ above which IQN-ILS refines its least-squares solution.
const REFINE_ABOVE: f64 = 100.0;

/// Constant relaxation.
pub struct Constant {
    omega: f64,
}

impl Accelerator for Constant {
    fn update(&mut self, x: &mut [f64], xt: &[f64], _: bool) {
        relax(x, xt, self.omega);
    }
    fn converged(&mut self, _: &[f64], _: &[f64]) {}
}

/// Aitken's dynamic relaxation.
pub struct Aitken {
    omega0: f64,
    omega: f64,
    prev_r: Option<Vec<f64>>,
}

impl Accelerator for Aitken {
    fn update(&mut self, x: &mut [f64], xt: &[f64], first_in_window: bool) {
        let r: Vec<f64> = xt.iter().zip(x.iter()).map(|(t, x)| t - x).collect();
        match (&self.prev_r, first_in_window) {
            (Some(pr), false) => {
                let d: Vec<f64> = r.iter().zip(pr).map(|(a, b)| a - b).collect();
                let dd = dot(&d, &d);
                if dd > 0.0 {
                    self.omega = -self.omega * dot(pr, &d) / dd;
                }
            }
            _ => self.omega = self.omega0,
        }
        relax(x, xt, self.omega);
        self.prev_r = Some(r);
    }
    fn converged(&mut self, _: &[f64], _: &[f64]) {
        self.prev_r = None;
    }
}

/// IQN-ILS with reuse of past windows and the QR2 filter.
///
/// The least-squares problem min ‖P(V c + r)‖ (P the residual-sum preconditioner, one weight
/// per field) is solved through the Gram matrix G = Vᵀ P² V, kept per field and updated by one
/// row when a column comes or goes: an iteration costs O(m n) (the new column's dot products,
/// Vᵀ P² r and W c) instead of the O(m² n) of a QR rebuilt every iteration. The QR2 filter
/// reads off the same Cholesky factor: with the columns newest first, Lⱼⱼ is the norm of the
/// part of column j orthogonal to the newer kept ones — the Gram–Schmidt quantity preCICE's
/// QR2 compares with `filter` × ‖column j‖.
pub struct IqnIls {
    omega0: f64,
    max_cols: usize,
    reused: usize,
    filter: f64,
    segments: Vec<Range<usize>>,
    /// Columns, newest first.
    v: VecDeque<Vec<f64>>,
    w: VecDeque<Vec<f64>>,
    /// Per segment s, the Gram matrix of the columns restricted to s (same order as `v`).
    gram: Vec<VecDeque<VecDeque<f64>>>,
    /// Per segment s, vⱼᵀ r over s for the residual of the last update (same order as `v`):
    /// updated by one entry per new column, since rᵏ = rᵏ⁻¹ + v₀.
    vr: Option<Vec<VecDeque<f64>>>,
    /// Columns per window, front = current window.
    windows: VecDeque<usize>,
    prev: Option<(Vec<f64>, Vec<f64>)>,
    /// Residual-sum preconditioner: weights and this window's sums per segment.
    weights: Vec<f64>,
    sums: Vec<f64>,
    first_window: bool,
    /// The iteration of the current window (1 at its first update).
    k: usize,
    /// [`Params::stalled_after`].
    stalled_after: Option<usize>,
    /// Whether the current window passed `stalled_after` iterations.
    stalled: bool,
}

impl IqnIls {
    fn new(p: &Params, segments: Vec<Range<usize>>) -> Self {
        let n = segments.len();
        Self {
            omega0: p.initial_relaxation,
            max_cols: p.max_used_iterations,
            reused: p.reused_windows,
            filter: p.filter,
            gram: vec![VecDeque::new(); n],
            vr: None,
            segments,
            v: VecDeque::new(),
            w: VecDeque::new(),
            windows: VecDeque::from([0]),
            prev: None,
            weights: vec![1.0; n],
            sums: vec![0.0; n],
            first_window: true,
            k: 0,
            stalled_after: p.stalled_after,
            stalled: false,
        }
    }

    /// Drops the columns of the earlier windows (the current window's, newest first, stay).
    fn drop_reused(&mut self) {
        let own = self.windows[0];
        while self.v.len() > own {
            self.remove_column(self.v.len() - 1);
        }
    }

    fn push_column(&mut self, r: &[f64], xt: &[f64]) {
        if let Some((pr, pxt)) = &self.prev {
            let col: Vec<f64> = r.iter().zip(pr).map(|(a, b)| a - b).collect();
            // New row and column of every segment's Gram matrix.
            for (s, g) in self.segments.iter().zip(&mut self.gram) {
                let c = &col[s.clone()];
                let mut row: VecDeque<f64> = self.v.iter().map(|v| dot(c, &v[s.clone()])).collect();
                for (gi, x) in g.iter_mut().zip(&row) {
                    gi.push_front(*x);
                }
                row.push_front(dot(c, c));
                g.push_front(row);
            }
            self.v.push_front(col);
            self.w
                .push_front(xt.iter().zip(pxt).map(|(a, b)| a - b).collect());
            self.windows[0] += 1;
        }
    }

    fn cap_columns(&mut self) {
        while self.v.len() > self.max_cols {
            self.remove_column(self.v.len() - 1);
        }
    }

    /// Removes column `j` (0 = newest) and counts it off its window.
    fn remove_column(&mut self, j: usize) {
        self.v.remove(j);
        self.w.remove(j);
        if let Some(vr) = &mut self.vr {
            for seg in vr.iter_mut() {
                seg.remove(j);
            }
        }
        for g in &mut self.gram {
            g.remove(j);
            for row in g.iter_mut() {
                row.remove(j);
            }
        }
        let mut acc = 0;
        for k in 0..self.windows.len() {
            acc += self.windows[k];
            if j < acc {
                self.windows[k] -= 1;
                break;
            }
        }
        while self.windows.len() > 1 && self.windows.back() == Some(&0) {
            self.windows.pop_back();
        }
    }

    fn update_weights(&mut self, r: &[f64]) {
        let total = dot(r, r).sqrt();
        if total == 0.0 {
            return;
        }
        let norms: Vec<f64> = self
            .segments
            .iter()
            .map(|s| dot(&r[s.clone()], &r[s.clone()]).sqrt() / total)
            .collect();
        for (s, n) in self.sums.iter_mut().zip(&norms) {
            *s += n;
        }
        let new: Vec<f64> = self
            .sums
            .iter()
            .map(|s| if *s > 0.0 { 1.0 / s } else { 1.0 })
            .collect();
        let leave = new
            .iter()
            .zip(&self.weights)
            .any(|(n, o)| !(0.1..=10.0).contains(&(o / n)));
        if self.first_window || leave {
            self.weights = new;
        }
    }
}

impl Accelerator for IqnIls {
    fn update(&mut self, x: &mut [f64], xt: &[f64], first_in_window: bool) {
        let r: Vec<f64> = xt.iter().zip(x.iter()).map(|(t, x)| t - x).collect();
        self.k = if first_in_window { 1 } else { self.k + 1 };
        if self.stalled_after == Some(self.k) {
            self.stalled = true;
            self.drop_reused();
        }
        let old_vr = self.vr.take();
        let before = self.v.len();
        if !first_in_window {
            self.push_column(&r, xt);
        }
        // vⱼᵀ r: from the last one plus the new Gram row when a column came (rᵏ = rᵏ⁻¹ + v₀),
        // else in full.
        let vr: Vec<VecDeque<f64>> = match old_vr {
            Some(mut old)
                if self.v.len() == before + 1 && old.first().is_none_or(|o| o.len() == before) =>
            {
                for ((seg, g), s) in old.iter_mut().zip(&self.gram).zip(&self.segments) {
                    for (j, x) in seg.iter_mut().enumerate() {
                        *x += g[j + 1][0];
                    }
                    seg.push_front(dot(&self.v[0][s.clone()], &r[s.clone()]));
                }
                old
            }
            _ => self
                .segments
                .iter()
                .map(|s| {
                    self.v
                        .iter()
                        .map(|v| dot(&v[s.clone()], &r[s.clone()]))
                        .collect()
                })
                .collect(),
        };
        self.vr = Some(vr);
        self.cap_columns();
        self.prev = Some((r.clone(), xt.to_vec()));
        if self.v.is_empty() {
            relax(x, xt, self.omega0);
            return;
        }
        self.update_weights(&r);
        let w2: Vec<f64> = self.weights.iter().map(|w| w * w).collect();
        // Cholesky of G = Σₛ wₛ² Gₛ, newest column first, dropping the near-dependent ones.
        let m = self.v.len();
        let g = |i: usize, j: usize| -> f64 {
            self.gram.iter().zip(&w2).map(|(gs, w)| w * gs[i][j]).sum()
        };
        let mut kept: Vec<usize> = Vec::new();
        let mut l: Vec<Vec<f64>> = Vec::new(); // row k of L over kept columns 0..=k
        let mut drop = Vec::new();
        for j in 0..m {
            let mut row = Vec::with_capacity(kept.len() + 1);
            for (k, &jk) in kept.iter().enumerate() {
                let mut x = g(j, jk);
                for t in 0..k {
                    x -= row[t] * l[k][t];
                }
                row.push(x / l[k][k]);
            }
            let gjj = g(j, j);
            let d2 = gjj - row.iter().map(|x| x * x).sum::<f64>();
            let ortho = d2.max(0.0).sqrt();
            if ortho < self.filter * gjj.sqrt() || ortho <= 1e-300 || kept.len() == x.len() {
                drop.push(j);
                continue;
            }
            row.push(ortho);
            l.push(row);
            kept.push(j);
        }
        for &j in drop.iter().rev() {
            self.remove_column(j);
        }
        if kept.is_empty() {
            relax(x, xt, self.omega0);
            return;
        }
        // b = Vᵀ P² r over the kept columns (they are now exactly the stored ones, in order).
        let vr = self.vr.as_ref().expect("set above");
        let b: Vec<f64> = (0..self.v.len())
            .map(|j| vr.iter().zip(&w2).map(|(seg, w)| w * seg[j]).sum())
            .collect();
        // L Lᵀ c = −b, then one step of iterative refinement against V itself (the normal
        // equations square the condition number; the correction restores the accuracy of a QR).
        let solve = |rhs: &[f64]| -> Vec<f64> {
            let m = rhs.len();
            let mut y = vec![0.0; m];
            for i in 0..m {
                let mut s = rhs[i];
                for t in 0..i {
                    s -= l[i][t] * y[t];
                }
                y[i] = s / l[i][i];
            }
            let mut c = vec![0.0; m];
            for i in (0..m).rev() {
                let mut s = y[i];
                for t in i + 1..m {
                    s -= l[t][i] * c[t];
                }
                c[i] = s / l[i][i];
            }
            c
        };
        let mut c = solve(&b.iter().map(|x| -x).collect::<Vec<_>>());
        // The normal equations lose about (max Lⱼⱼ/min Lⱼⱼ)² ε: refine only when that matters.
        let (lmin, lmax) = l
            .iter()
            .enumerate()
            .fold((f64::MAX, 0.0f64), |(a, b), (i, row)| {
                (a.min(row[i]), b.max(row[i]))
            });
        if lmax / lmin < REFINE_ABOVE {
            x.copy_from_slice(xt);
            for (k, ck) in c.iter().enumerate() {
                x.iter_mut()
                    .zip(&self.w[k])
                    .for_each(|(xv, wv)| *xv += ck * wv);
            }
            return;
        }
        let mut res = r.clone();
        for (k, ck) in c.iter().enumerate() {
            res.iter_mut()
                .zip(&self.v[k])
                .for_each(|(rv, vv)| *rv += ck * vv);
        }
        let vres: Vec<f64> = self
            .v
            .iter()
            .map(|v| {
                self.segments
                    .iter()
                    .zip(&w2)
                    .map(|(s, w)| w * dot(&v[s.clone()], &res[s.clone()]))
                    .sum()
            })
            .collect();
        let delta = solve(&vres.iter().map(|x| -x).collect::<Vec<_>>());
        c.iter_mut().zip(&delta).for_each(|(c, d)| *c += d);
        x.copy_from_slice(xt);
        for (k, ck) in c.iter().enumerate() {
            x.iter_mut()
                .zip(&self.w[k])
                .for_each(|(xv, wv)| *xv += ck * wv);
        }
    }

    fn converged(&mut self, x: &[f64], xt: &[f64]) {
        let r: Vec<f64> = xt.iter().zip(x).map(|(t, x)| t - x).collect();
        self.vr = None;
        self.push_column(&r, xt);
        self.cap_columns();
        let had_update = self.prev.is_some();
        self.prev = None;
        self.sums.iter_mut().for_each(|s| *s = 0.0);
        if had_update {
            self.first_window = false;
        }
        // Keep the columns of at most `reused` finished windows (a stalled window passes
        // nothing on).
        let keep = if std::mem::take(&mut self.stalled) {
            0
        } else {
            self.reused
        };
        if self.windows[0] == 0 {
            self.windows.pop_front();
        }
        while self.windows.len() > keep {
            let n = self.windows.pop_back().unwrap_or(0);
            for _ in 0..n {
                let last = self.v.len() - 1;
                self.v.pop_back();
                self.w.pop_back();
                for g in &mut self.gram {
                    g.pop_back();
                    for row in g.iter_mut() {
                        row.remove(last);
                    }
                }
            }
        }
        self.windows.push_front(0);
    }

    fn columns(&self) -> usize {
        self.v.len()
    }
}

#[cfg(test)]
#[allow(clippy::single_range_in_vec_init)]
mod tests {
    use super::*;

    fn params(method: Method) -> Params {
        Params {
            fields: vec!["x".into()],
            method,
            initial_relaxation: 0.1,
            max_used_iterations: 50,
            reused_windows: 0,
            filter: 1e-3,
            stalled_after: None,
        }
    }

    /// H(x) = b + A x, and whether ‖H(x) − x‖ ≤ `tol` ‖H(x)‖.
    fn image(a: &[Vec<f64>], b: &[f64], x: &[f64], tol: f64) -> (Vec<f64>, bool) {
        let xt: Vec<f64> = (0..b.len()).map(|i| b[i] + dot(&a[i], x)).collect();
        let r: f64 = xt
            .iter()
            .zip(x)
            .map(|(t, x)| (t - x).powi(2))
            .sum::<f64>()
            .sqrt();
        let done = r <= tol * dot(&xt, &xt).sqrt();
        (xt, done)
    }

    /// Windows of the fixed points x ↦ bᵥ + Aᵥ x, each from the last one's solution to a
    /// relative residual `tol`: the iterations of each and the columns each passes on.
    fn windows(
        p: &Params,
        problems: &[(Vec<Vec<f64>>, Vec<f64>)],
        tol: f64,
    ) -> Vec<(usize, usize)> {
        let n = problems[0].1.len();
        let mut acc = IqnIls::new(p, vec![0..n]);
        let mut x = vec![0.0; n];
        let mut out = Vec::new();
        for (a, b) in problems {
            let mut k = 1;
            loop {
                let (xt, done) = image(a, b, &x, tol);
                if done || k == 200 {
                    acc.converged(&x, &xt);
                    x.copy_from_slice(&xt);
                    out.push((k, acc.columns()));
                    break;
                }
                acc.update(&mut x, &xt, k == 1);
                k += 1;
            }
        }
        out
    }

    /// Fixed-point iteration x ↦ H(x) = b + A x with a contractive-or-not linear A of size n.
    fn iterations(method: Method, a: &[Vec<f64>], b: &[f64], tol: f64) -> usize {
        let n = b.len();
        let mut acc = build(&params(method), vec![0..n]);
        let mut x = vec![0.0; n];
        for k in 1..=500 {
            let (xt, done) = image(a, b, &x, tol);
            if done {
                return k;
            }
            acc.update(&mut x, &xt, k == 1);
        }
        usize::MAX
    }

    #[test]
    fn iqn_ils_solves_a_linear_fixed_point_in_n_plus_few_iterations() {
        // H(x) = b + A x with spectral radius 3 (plain iteration diverges). IQN-ILS is a
        // Krylov method on (A − I): it converges in at most n + 2 iterations.
        let n = 6;
        let a: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| {
                        if i == j {
                            -3.0 + 0.4 * i as f64
                        } else {
                            0.1 / (1.0 + (i + j) as f64)
                        }
                    })
                    .collect()
            })
            .collect();
        let b: Vec<f64> = (0..n).map(|i| 1.0 + i as f64).collect();
        let k = iterations(Method::IqnIls, &a, &b, 1e-10);
        assert!(k <= n + 2, "IQN-ILS took {k} iterations");
    }

    #[test]
    fn aitken_converges_on_a_scalar_problem_that_diverges_plainly() {
        // x̃ = 1 − 2.5 x: plain iteration diverges; Aitken finds ω = 1/3.5 in two iterations.
        let k = iterations(Method::Aitken, &[vec![-2.5]], &[1.0], 1e-12);
        assert!(k <= 4, "Aitken took {k}");
        // Constant relaxation 0.1 converges slowly: error factor |1 − 0.1·3.5| = 0.65 per iteration.
        let k = iterations(Method::Constant, &[vec![-2.5]], &[1.0], 1e-12);
        assert!((60..=70).contains(&k), "constant relaxation took {k}");
    }

    /// Reused windows pay while the operator stays; when it changes they mislead the least
    /// squares, and a window stalled past `stalled_after` drops them and passes nothing on.
    #[test]
    fn a_stalled_window_drops_the_reused_columns() {
        let n = 12;
        // Two operators, each a multiple of I plus a rank-2 part (plain iteration diverges on
        // both; a fresh window converges in a few iterations), the second with other
        // multiples and directions: four windows of the first, four of the second.
        let op = |c: f64, s: [f64; 2], f: [f64; 2]| -> Vec<Vec<f64>> {
            let u = |k: usize, i: usize| (f[k] * (i + 1) as f64).sin();
            (0..n)
                .map(|i| {
                    (0..n)
                        .map(|j| {
                            let d = if i == j { c } else { 0.0 };
                            d + (0..2).map(|k| s[k] * u(k, i) * u(k, j)).sum::<f64>() / n as f64
                        })
                        .collect()
                })
                .collect()
        };
        let problems: Vec<(Vec<Vec<f64>>, Vec<f64>)> = (0..8)
            .map(|w| {
                let a = if w < 4 {
                    op(-2.0, [3.0, -1.0], [0.7, 1.9])
                } else {
                    op(-1.2, [-2.5, 4.0], [0.3, 2.6])
                };
                let b = (0..n).map(|i| 1.0 + (i + w) as f64 * 0.1).collect();
                (a, b)
            })
            .collect();
        let tol = 1e-8;
        let mut p = params(Method::IqnIls);
        let fresh = windows(&p, &problems, tol);
        p.reused_windows = 4;
        let reused = windows(&p, &problems, tol);
        p.stalled_after = Some(6);
        let rule = windows(&p, &problems, tol);
        let its = |w: &[(usize, usize)]| w.iter().map(|x| x.0).collect::<Vec<_>>();
        let (fresh, reused, rule_its) = (its(&fresh), its(&reused), its(&rule));
        // Reuse pays on the second to fourth windows of one operator.
        for w in 1..4 {
            assert!(reused[w] < fresh[w], "{reused:?} against {fresh:?}");
        }
        // At the change the old columns mislead: the reusing window is slower than a fresh one.
        assert!(reused[4] > fresh[4], "{reused:?} against {fresh:?}");
        // With the rule that window drops them after 6 iterations (a fresh window needs
        // fewer, so reuse goes on until the change) and converges within 6 more than a fresh
        // one, and passes no column on ...
        assert!(
            rule_its[..4] == reused[..4],
            "{rule_its:?} against {reused:?}"
        );
        assert!(
            rule_its[4] > 6 && rule_its[4] <= 6 + fresh[4],
            "{rule_its:?} against {fresh:?}"
        );
        assert_eq!(rule[4].1, 0, "{rule:?}");
        assert_eq!(rule_its[5], fresh[5], "{rule_its:?} against {fresh:?}");
        // ... and the windows after the next reuse again.
        assert!(rule_its[6] < fresh[6], "{rule_its:?} against {fresh:?}");
        eprintln!("fresh {fresh:?}\nreused {reused:?}\nstalled_after 6 {rule_its:?}");
    }

    #[test]
    fn qr2_filter_drops_repeated_columns() {
        let p = params(Method::IqnIls);
        let mut acc = IqnIls::new(&p, vec![0..3]);
        // The same residual difference twice: the second column is dependent.
        let mut x = vec![0.0; 3];
        acc.update(&mut x, &[1.0, 0.0, 0.0], true);
        let mut x2 = vec![0.0; 3];
        acc.update(&mut x2, &[2.0, 0.0, 0.0], false);
        let mut x3 = vec![0.0; 3];
        acc.update(&mut x3, &[3.0, 0.0, 0.0], false);
        assert_eq!(acc.columns(), 1);
    }
}
