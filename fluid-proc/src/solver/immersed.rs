//! The immersed surface as points (the shell's quadrature points): their location in the
//! mesh, their multipliers, and their penalty and multiplier terms in the residual.

use super::*;

/// An immersed surface as points (the shell's quadrature points at t_{n+αf}), with the
/// immersogeometric coupling terms of Kamensky et al. (2015): the fluid residual gains
///
/// Σ_k w_k N_A(x_k) [β_NOR ((u − u_s)·n) n + β_TAN ((u − u_s) − ((u − u_s)·n) n) + λ n]_i,
///
/// the augmented-Lagrangian form with the tangential multiplier eliminated into the penalty
/// β_TAN and the normal multiplier λ per point held by the coupler; the tangent gains
/// Σ_k w_k N_A N_B c_u [β_NOR n nᵀ + β_TAN (I − n nᵀ)]. The points' basis rows lie in one element
/// each, inside the volume pattern.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Immersed {
    /// Positions x_k.
    pub x: Vec<[f64; 3]>,
    /// Velocities u_s.
    pub u: Vec<[f64; 3]>,
    /// Unit normals n.
    pub n: Vec<[f64; 3]>,
    /// Area weights w_k (cm²).
    pub w: Vec<f64>,
    /// Normal multipliers λ (dyn/cm²).
    pub lambda: Vec<f64>,
    /// β_NOR (g/(cm² s)).
    pub beta_nor: f64,
    /// β_TAN (g/(cm² s)).
    pub beta_tan: f64,
}

impl FluidSolver {
    /// Immerses a surface given by points (the shell's quadrature points): locates them in the
    /// mesh and adds, from the next solve on, the penalty and multiplier terms of
    /// [`Immersed`]. Returns the number of points outside the mesh, which are ignored when
    /// `allow_outside` and refused otherwise.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] for lengths that differ, non-finite data or penalties, or
    /// points outside the mesh when not allowed.
    pub fn set_immersed(
        &mut self,
        points: Immersed,
        allow_outside: bool,
    ) -> Result<usize, FluidError> {
        let n = points.x.len();
        if points.u.len() != n
            || points.n.len() != n
            || points.w.len() != n
            || points.lambda.len() != n
        {
            return Err(FluidError::parameter(
                "immersed",
                format!(
                    "{n} positions but {} velocities, {} normals, {} weights, {} multipliers",
                    points.u.len(),
                    points.n.len(),
                    points.w.len(),
                    points.lambda.len()
                ),
            ));
        }
        if !(points.beta_nor >= 0.0
            && points.beta_tan >= 0.0
            && points.beta_nor.is_finite()
            && points.beta_tan.is_finite())
        {
            return Err(FluidError::parameter(
                "immersed.beta",
                format!(
                    "penalties must be finite and ≥ 0, got β_NOR {} and β_TAN {}",
                    points.beta_nor, points.beta_tan
                ),
            ));
        }
        let locator = self
            .locator
            .get_or_insert_with(|| Locator::new(&self.mesh, LocateParams::default()));
        // The last locations of the same points are the hints (a point that moved out of its
        // element is located afresh).
        // In a window's later iterations (the cut set held) the points moved by a coupling
        // correction only: those outside stay outside until the next window searches again.
        let (mut loc, keep_outside) = if self.immersed_hints.len() == n {
            (std::mem::take(&mut self.immersed_hints), self.hold_cut)
        } else {
            (vec![Location::Outside; n], false)
        };
        if keep_outside {
            locator.relocate_all(&points.x, &mut loc);
        } else {
            locator.locate_all(&points.x, &mut loc);
        }
        let rows: Vec<Option<PointRow>> = {
            use rayon::prelude::*;
            loc.par_iter()
                .with_min_len(256)
                .map(|l| match *l {
                    Location::Inside { patch, xi } => self.row_at(patch, xi),
                    Location::Outside => None,
                })
                .collect()
        };
        let outside = rows.iter().filter(|r| r.is_none()).count();
        if outside > 0 && !allow_outside {
            let first = loc
                .iter()
                .position(|l| *l == Location::Outside)
                .unwrap_or(0);
            return Err(FluidError::parameter(
                "immersed",
                format!(
                    "{outside} of {n} immersed points lie outside the fluid mesh (the first, point {first}, at {:?})",
                    points.x[first]
                ),
            ));
        }
        let mut cut = HashSet::new();
        let mut by_element: std::collections::BTreeMap<(usize, [usize; 3]), Vec<usize>> =
            Default::default();
        for (k, l) in loc.iter().enumerate() {
            if rows[k].is_none() {
                continue;
            }
            if let Location::Inside { patch, xi } = *l
                && let Some(el) = self.asm.element_containing(patch, xi)
            {
                cut.insert((el.patch, el.span));
                by_element.entry((el.patch, el.span)).or_default().push(k);
            }
        }
        let cut = match (&self.held_cut, self.hold_cut) {
            (Some(held), true) => held.clone(),
            _ => {
                let mut band = HashSet::new();
                let d = self.stab.shell_band;
                if d > 0.0 {
                    // The band: the elements of x ± (d/2) n and x ± d n.
                    let off: Vec<[f64; 3]> = (0..n)
                        .filter(|&k| rows[k].is_some())
                        .flat_map(|k| {
                            let (x, nk) = (points.x[k], points.n[k]);
                            [-1.0, -0.5, 0.5, 1.0]
                                .map(|s| std::array::from_fn(|c| x[c] + s * d * nk[c]))
                        })
                        .collect();
                    let mut at = vec![Location::Outside; off.len()];
                    if let Some(locator) = &self.locator {
                        locator.locate_all(&off, &mut at);
                    }
                    for l in &at {
                        if let Location::Inside { patch, xi } = *l
                            && let Some(el) = self.asm.element_containing(patch, xi)
                            && !cut.contains(&(el.patch, el.span))
                        {
                            band.insert((el.patch, el.span));
                        }
                    }
                }
                self.band = Some(band);
                self.held_cut = Some(cut.clone());
                cut
            }
        };
        let groups = by_element.into_values().collect();
        self.immersed = Some((points, rows, cut, groups));
        self.immersed_hints = loc;
        Ok(outside)
    }

    /// Holds the set of elements the immersed surface cuts (where τ_M is scaled by
    /// `s_shell`) at the one of the last [`set_immersed`](Self::set_immersed) made without
    /// holding: a coupling window's later iterations keep its first iteration's set, so that
    /// the fluid's operator does not jump when a moving point crosses into another element
    /// between iterations (a jump the accelerated block iteration sees as noise and stalls
    /// on). Points keep their own, current elements for their terms.
    pub fn hold_cut_elements(&mut self, hold: bool) {
        self.hold_cut = hold;
    }

    /// Replaces the normal multipliers λ of the immersed points (the coupler's semi-implicit
    /// update λ ← λ + β_NOR (u − u_s)·n, or an Uzawa iteration of steady solves), keeping their
    /// locations.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] without an immersed surface, for a length other than its
    /// number of points, or a non-finite value.
    pub fn set_immersed_multipliers(&mut self, lambda: &[f64]) -> Result<(), FluidError> {
        let Some((pts, ..)) = &mut self.immersed else {
            return Err(FluidError::parameter(
                "immersed.lambda",
                "no immersed surface is set",
            ));
        };
        if lambda.len() != pts.lambda.len() || lambda.iter().any(|v| !v.is_finite()) {
            return Err(FluidError::parameter(
                "immersed.lambda",
                format!(
                    "{} values for {} points, or a non-finite value",
                    lambda.len(),
                    pts.lambda.len()
                ),
            ));
        }
        pts.lambda.copy_from_slice(lambda);
        Ok(())
    }

    /// The immersed points (with their current multipliers), if any.
    pub fn immersed(&self) -> Option<&Immersed> {
        self.immersed.as_ref().map(|i| &i.0)
    }

    /// Removes the immersed surface.
    pub fn clear_immersed(&mut self) {
        self.immersed = None;
    }

    /// The fluid velocity at the immersed points (zero at points outside), from the current
    /// state.
    pub fn immersed_velocity(&self) -> Vec<[f64; 3]> {
        self.immersed_velocity_of(&self.up)
    }

    /// The same for the coefficients `up` (e.g. the level n + αf).
    pub fn immersed_velocity_of(&self, up: &[f64]) -> Vec<[f64; 3]> {
        let Some((_, rows, _, _)) = &self.immersed else {
            return Vec::new();
        };
        rows.iter()
            .map(|r| match r {
                Some(r) => std::array::from_fn(|c| r.interpolate(up, 4, c)),
                None => [0.0; 3],
            })
            .collect()
    }

    /// The fluid's part of the force it exerts on the shell at each immersed point for the
    /// coefficients `up` (dyn; zero at points outside the mesh): the force on a shell point
    /// moving at u_s is
    ///
    /// F = w_k [β_NOR ((u − u_s)·n) n + β_TAN ((u − u_s) − ((u − u_s)·n) n) + λ n] = G − w C u_s,
    /// G = w_k (C u + λ n), C = β_TAN I + (β_NOR − β_TAN) n nᵀ,
    ///
    /// the reaction of the immersed terms the fluid's residual gains (see [`Immersed`]; by the
    /// partition of unity Σ_A N_A = 1 those terms sum, per component, to Σ_k F_k). This returns
    /// G, which does not depend on the shell's velocity: the shell adds −w C u_s implicitly in
    /// its own velocity, so its response is a function of G alone.
    pub fn immersed_force_of(&self, up: &[f64]) -> Vec<[f64; 3]> {
        let Some((pts, rows, _, _)) = &self.immersed else {
            return Vec::new();
        };
        rows.iter()
            .enumerate()
            .map(|(k, r)| match r {
                Some(r) => {
                    let uf: [f64; 3] = std::array::from_fn(|c| r.interpolate(up, 4, c));
                    // G is F at a shell point at rest.
                    immersed_point_force(pts, k, uf, [0.0; 3])
                }
                None => [0.0; 3],
            })
            .collect()
    }

    /// The rate (erg/s) at which the immersed terms take energy out of the fluid and the shell
    /// together, for the fluid coefficients `up`: with F_k = w_k (C Δu_k + λ_k n_k) the force
    /// on the shell and Δu_k = u_f − u_s at point k, the fluid loses F_k·u_f and the shell gains
    /// F_k·u_s, so the pair loses Σ_k F_k·Δu_k = Σ_k w_k (Δu_k·C Δu_k + λ_k Δu_k·n_k): the
    /// penalties' dissipation and the multiplier's work on the mismatch. Points outside the
    /// fluid add nothing; 0 without immersed points.
    pub fn immersed_dissipation_of(&self, up: &[f64]) -> f64 {
        let Some((pts, rows, _, _)) = &self.immersed else {
            return 0.0;
        };
        rows.iter()
            .enumerate()
            .filter_map(|(k, r)| {
                let r = r.as_ref()?;
                let uf: [f64; 3] = std::array::from_fn(|c| r.interpolate(up, 4, c));
                let f = immersed_point_force(pts, k, uf, pts.u[k]);
                Some((0..3).map(|c| f[c] * (uf[c] - pts.u[k][c])).sum::<f64>())
            })
            .sum()
    }

    /// The immersed surface's terms (see [`Immersed`]): per element (its points share the
    /// element's control points) the points' terms summed in parallel, then one scatter per
    /// element.
    pub(super) fn add_immersed_terms(
        &self,
        lv: &Levels,
        mut matrix: Option<&mut SparseMatrix>,
        r: &mut [f64],
    ) {
        if let Some((pts, rows, _, groups)) = &self.immersed {
            use rayon::prelude::*;
            let t_immersed = Instant::now();
            let want_k = matrix.is_some();
            let locals: Vec<(Vec<usize>, Vec<f64>, Vec<f64>)> = groups
                .par_iter()
                .map(|group| {
                    let nodes = rows[group[0]]
                        .as_ref()
                        .expect("grouped points are inside")
                        .nodes
                        .clone();
                    let nl = nodes.len();
                    let nd = 4 * nl;
                    let mut fe = vec![0.0; nd];
                    let np = group.len();
                    // Tangent of the penalty: Σ_p c_u w_p N_p N_pᵀ (β_T I + (β_N − β_T) n nᵀ),
                    // as two GEMMs over the element's points: the mass-like part Nᵀ S_T N
                    // (S_T = diag(c_u w_p β_T)) and the normal part Gᵀ S_N G with
                    // G[p, i·nl + a] = n_i N_a(x_p), S_N = diag(c_u w_p (β_N − β_T)).
                    let (mut nmat, mut nmat_s, mut gmat, mut gmat_s) =
                        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
                    if want_k {
                        nmat.resize(np * nl, 0.0);
                        nmat_s.resize(np * nl, 0.0);
                        gmat.resize(np * 3 * nl, 0.0);
                        gmat_s.resize(np * 3 * nl, 0.0);
                    }
                    for (p, &k) in group.iter().enumerate() {
                        let row = rows[k].as_ref().expect("grouped points are inside");
                        let n = pts.n[k];
                        let w = pts.w[k];
                        let uf: [f64; 3] = std::array::from_fn(|c| row.interpolate(&lv.up, 4, c));
                        let f = immersed_point_force(pts, k, uf, pts.u[k]);
                        for (a, &na) in row.values.iter().enumerate() {
                            for i in 0..3 {
                                fe[4 * a + i] += na * f[i];
                            }
                        }
                        if want_k {
                            let st = lv.c_u * w * pts.beta_tan;
                            let sn = lv.c_u * w * (pts.beta_nor - pts.beta_tan);
                            // Column-major, np rows.
                            for (a, &na) in row.values.iter().enumerate() {
                                nmat[a * np + p] = na;
                                nmat_s[a * np + p] = st * na;
                                for i in 0..3 {
                                    let c = (i * nl + a) * np + p;
                                    gmat[c] = n[i] * na;
                                    gmat_s[c] = sn * n[i] * na;
                                }
                            }
                        }
                    }
                    let ke = if want_k {
                        use faer::{Accum, MatMut, MatRef, Par};
                        let mut mass = vec![0.0; nl * nl];
                        let mut normal = vec![0.0; 9 * nl * nl];
                        faer::linalg::matmul::matmul(
                            MatMut::from_column_major_slice_mut(&mut mass, nl, nl),
                            Accum::Replace,
                            MatRef::from_column_major_slice(&nmat, np, nl).transpose(),
                            MatRef::from_column_major_slice(&nmat_s, np, nl),
                            1.0,
                            Par::Seq,
                        );
                        faer::linalg::matmul::matmul(
                            MatMut::from_column_major_slice_mut(&mut normal, 3 * nl, 3 * nl),
                            Accum::Replace,
                            MatRef::from_column_major_slice(&gmat, np, 3 * nl).transpose(),
                            MatRef::from_column_major_slice(&gmat_s, np, 3 * nl),
                            1.0,
                            Par::Seq,
                        );
                        iga::clear_upper_simd_state();
                        let mut ke = vec![0.0; nd * nd];
                        for a in 0..nl {
                            for b in 0..nl {
                                for i in 0..3 {
                                    let r0 = (4 * a + i) * nd + 4 * b;
                                    for j in 0..3 {
                                        // normal is column-major of order 3 nl.
                                        ke[r0 + j] = normal[(j * nl + b) * 3 * nl + i * nl + a]
                                            + if i == j { mass[b * nl + a] } else { 0.0 };
                                    }
                                }
                            }
                        }
                        ke
                    } else {
                        Vec::new()
                    };
                    (nodes, ke, fe)
                })
                .collect();
            for (nodes, ke, fe) in &locals {
                self.asm
                    .add_local(matrix.as_deref_mut(), Some(r), nodes, ke, fe);
            }
            self.immersed_nanos.fetch_add(
                t_immersed.elapsed().as_nanos() as u64,
                std::sync::atomic::Ordering::Relaxed,
            );
        }
    }
}

/// w_k [β_NOR ((u_f − u_s)·n) n + β_TAN (u_f − u_s)_t + λ_k n] at point k for the fluid velocity
/// `uf` and the shell velocity `us` there: with the point's own u_s the immersed term of the
/// fluid's residual (the force on the shell), with u_s = 0 the fluid's part G of that force.
fn immersed_point_force(pts: &Immersed, k: usize, uf: [f64; 3], us: [f64; 3]) -> [f64; 3] {
    let n = pts.n[k];
    let du: [f64; 3] = std::array::from_fn(|c| uf[c] - us[c]);
    let dn = du[0] * n[0] + du[1] * n[1] + du[2] * n[2];
    std::array::from_fn(|i| {
        pts.w[k]
            * (pts.beta_nor * dn * n[i] + pts.beta_tan * (du[i] - dn * n[i]) + pts.lambda[k] * n[i])
    })
}
