//! The element kernel (internal forces and tangent as two GEMMs per element, inertia and
//! damping of a dynamic step, prestress), follower pressure on faces, and the residual and
//! tangent of the whole wall.

use super::*;

impl Wall {
    /// The hyperelastic stress S(C(y)) at every quadrature point (without S₀).
    ///
    /// # Errors
    /// [`ArteryError::Inverted`] at an element with det F ≤ 0.
    pub fn stress_at_points(&self, u: &[f64]) -> Result<Vec<Sym>, ArteryError> {
        let mut out = vec![[0.0; 6]; self.s0.len()];
        self.for_each_point(u, |_, _, _, f, q| {
            out[q] = self.material.stress(&right_cauchy_green(f), None);
        })?;
        Ok(out)
    }

    /// Calls `f(values, nodes, weight, F, point)` at every quadrature point for the
    /// displacement `u` (`point` indexes [`prestress`](Self::prestress)).
    ///
    /// # Errors
    /// [`ArteryError::Inverted`] at an element with det F ≤ 0; spline errors.
    pub fn for_each_point(
        &self,
        u: &[f64],
        mut f: impl FnMut(&[f64], &[usize], f64, &[[f64; 3]; 3], usize),
    ) -> Result<(), ArteryError> {
        let mut evs: Vec<Option<ElementEval>> = vec![None; self.mesh.patches().len()];
        for (e, el) in self.asm.elements().iter().enumerate() {
            let ev = evs[el.patch].get_or_insert_with(|| self.eval_for(el.patch));
            ev.compute(&self.mesh, el)?;
            for q in 0..ev.num_points() {
                let fq = deformation_gradient(ev, q, u);
                let (j, _) = iga::assembly::det_inv(&fq);
                if !(j > 0.0 && j.is_finite()) {
                    return Err(ArteryError::Inverted {
                        patch: el.patch,
                        element: el.span,
                        det: j,
                    });
                }
                f(
                    ev.values(q),
                    ev.nodes(),
                    ev.dx(q),
                    &fq,
                    self.qp_offset[e] + q,
                );
            }
        }
        Ok(())
    }

    pub(super) fn eval_for(&self, patch: usize) -> ElementEval {
        let p = &self.mesh.patches()[patch];
        let deg: [usize; 3] = std::array::from_fn(|d| p.knots()[d].degree());
        ElementEval::new(&self.mesh, patch, deg.map(|d| d + 1))
    }

    /// Residual R (into `r`) and the tangents (into `self.k`, `self.kp`) at the iterate `u`
    /// (= y_{n+1}); returns ‖f_ext‖ and whether pressure loads act.
    pub(super) fn residual_tangent(
        &mut self,
        u: &[f64],
        loads: &Loads,
        time: Time<'_>,
        r: &mut [f64],
    ) -> Result<(f64, bool), ArteryError> {
        let n = self.num_dofs();
        let (u_alpha, inertia, scale, mass_coef) = match time {
            Time::Static => (u.to_vec(), None, 1.0, 0.0),
            Time::Dynamic { prev, dt, alpha } => {
                let lv = Levels::new(prev, u, dt, alpha);
                let g: Vec<f64> = (0..n)
                    .map(|i| lv.a_m[i] + self.c_damp * lv.v_f[i])
                    .collect();
                // d(residual)/dy_{n+1} = αf K + (αm/(βΔt²) + αf γ c/(βΔt)) M; divided by αf.
                let t = Tangent::new(dt, alpha);
                let mc = self.rho * (t.mass + self.c_damp * t.velocity) / t.stiffness;
                (lv.u_f, Some(g), t.stiffness, mc)
            }
        };
        let bad = Mutex::new(None);
        let kernel = Internal {
            material: self.material,
            rho: self.rho,
            u: &u_alpha,
            inertia: inertia.as_deref(),
            body: loads.body,
            mass_coef,
            s0: &self.s0,
            qp_offset: &self.qp_offset,
            elem_of: &self.elem_of,
            bad: &bad,
        };
        self.asm
            .assemble(&self.mesh, &kernel, Some(&mut self.k), Some(r), self.mode)?;
        self.chol.values_changed();
        if let Some((patch, element, det)) = *bad.lock().expect("no panics while held") {
            return Err(ArteryError::Inverted {
                patch,
                element,
                det,
            });
        }
        self.kp.values_mut().iter_mut().for_each(|v| *v = 0.0);
        let mut fext2 = 0.0;
        let has_p = loads.pressure.iter().any(|(_, p)| *p != 0.0);
        for (face, p) in &loads.pressure {
            if *p == 0.0 {
                continue;
            }
            let fe = self.face_elements(face)?;
            fext2 += self.pressure_load(&fe, *p, &u_alpha, r)?;
        }
        if let Some(f) = &loads.nodal {
            if f.len() != n {
                return Err(ArteryError::param(
                    "nodal",
                    format!("{} nodal force values, the wall has {n} dofs", f.len()),
                ));
            }
            for (ri, fi) in r.iter_mut().zip(f) {
                *ri -= fi;
                fext2 += fi * fi;
            }
        }
        if scale != 1.0 {
            // Tangent w.r.t. y_{n+1} (the kernel's is w.r.t. y_{n+αf} plus mass/αf).
            self.k.values_mut().iter_mut().for_each(|v| *v *= scale);
            self.kp.values_mut().iter_mut().for_each(|v| *v *= scale);
        }
        Ok((fext2.sqrt(), has_p))
    }

    /// Adds the follower pressure `p` on `faces` to `r` (and its tangent to `kp`); returns the
    /// squared norm of the load.
    pub(super) fn pressure_load(
        &mut self,
        faces: &[(PatchFace, Element)],
        p: f64,
        u: &[f64],
        r: &mut [f64],
    ) -> Result<f64, ArteryError> {
        let mut f_only = vec![0.0; r.len()];
        let mut evs: Vec<Option<ElementEval>> = vec![None; self.mesh.patches().len()];
        let (mut ke, mut fe) = (Vec::new(), Vec::new());
        for (pf, el) in faces {
            let ev = evs[pf.patch].get_or_insert_with(|| self.eval_for(pf.patch));
            ev.compute_face(&self.mesh, el, pf.face)?;
            let nl = ev.num_local();
            let nd = 3 * nl;
            ke.clear();
            ke.resize(nd * nd, 0.0);
            fe.clear();
            fe.resize(nd, 0.0);
            let dir = pf.face.dir;
            let (a, b) = ((dir + 1) % 3, (dir + 2) % 3);
            let (a, b) = (a.min(b), a.max(b));
            let nodes = ev.nodes().to_vec();
            let mut da = vec![0.0; nl];
            let mut db = vec![0.0; nl];
            for q in 0..ev.num_points() {
                if ev.dx(q) == 0.0 {
                    continue;
                }
                let jac = ev.jacobian(q);
                let ta0 = Vector3::new(jac[0][a], jac[1][a], jac[2][a]);
                let tb0 = Vector3::new(jac[0][b], jac[1][b], jac[2][b]);
                let n0 = ta0.cross(&tb0);
                let sign = if n0.dot(&Vector3::from(ev.normal(q))) >= 0.0 {
                    1.0
                } else {
                    -1.0
                };
                let pw = p * sign * ev.dx(q) / n0.norm();
                let (mut ta, mut tb) = (ta0, tb0);
                for (k, (g, &node)) in ev.gradients(q).iter().zip(&nodes).enumerate() {
                    let g = Vector3::from(*g);
                    da[k] = g.dot(&ta0);
                    db[k] = g.dot(&tb0);
                    let uk = Vector3::new(u[3 * node], u[3 * node + 1], u[3 * node + 2]);
                    ta += uk * da[k];
                    tb += uk * db[k];
                }
                let nda = ta.cross(&tb);
                // ∂(ta × tb)/∂y_bk = ∂_a R_b (e_k × tb) + ∂_b R_b (ta × e_k).
                let d1: [Vector3<f64>; 3] =
                    std::array::from_fn(|k| Vector3::ith(k, 1.0).cross(&tb));
                let d2: [Vector3<f64>; 3] =
                    std::array::from_fn(|k| ta.cross(&Vector3::ith(k, 1.0)));
                for (ia, &ra) in ev.values(q).iter().enumerate() {
                    for i in 0..3 {
                        fe[3 * ia + i] += pw * ra * nda[i];
                    }
                    for ib in 0..nl {
                        for k in 0..3 {
                            let dk = d1[k] * da[ib] + d2[k] * db[ib];
                            for i in 0..3 {
                                ke[(3 * ia + i) * nd + 3 * ib + k] += pw * ra * dk[i];
                            }
                        }
                    }
                }
            }
            self.asm
                .add_local(Some(&mut self.kp), Some(&mut f_only), &nodes, &ke, &fe);
        }
        for (ri, fi) in r.iter_mut().zip(&f_only) {
            *ri += fi;
        }
        Ok(f_only.iter().map(|x| x * x).sum())
    }
}

/// F = I + ∇_X y at quadrature point q.
pub(super) fn deformation_gradient(ev: &ElementEval, q: usize, u: &[f64]) -> [[f64; 3]; 3] {
    let mut f = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for (g, &node) in ev.gradients(q).iter().zip(ev.nodes()) {
        for i in 0..3 {
            let ui = u[3 * node + i];
            for j in 0..3 {
                f[i][j] += ui * g[j];
            }
        }
    }
    f
}

/// The element kernel of the internal force, inertia and damping (see the module docs).
pub(super) struct Internal<'a> {
    material: NeoHookean,
    rho: f64,
    u: &'a [f64],
    inertia: Option<&'a [f64]>,
    body: [f64; 3],
    mass_coef: f64,
    s0: &'a [Sym],
    qp_offset: &'a [usize],
    elem_of: &'a HashMap<(usize, [usize; 3]), usize>,
    bad: &'a Mutex<Option<(usize, [usize; 3], f64)>>,
}

/// Per-thread buffers: B, DB, G, ΣG, R, mR, K_mat, K_geo, K_mass.
pub(super) type Buffers = [Vec<f64>; 9];

thread_local! {
    static BUF: std::cell::RefCell<Buffers> = std::cell::RefCell::new(Default::default());
}

pub(super) fn gemm_tn(out: &mut [f64], a: &[f64], b: &[f64], k: usize, m: usize, n: usize) {
    // out (m × n, column-major) = aᵀ b with a (k × m), b (k × n) column-major.
    let am = faer::MatRef::from_column_major_slice(a, k, m);
    let bm = faer::MatRef::from_column_major_slice(b, k, n);
    faer::linalg::matmul::matmul(
        faer::MatMut::from_column_major_slice_mut(out, m, n),
        faer::Accum::Replace,
        am.transpose(),
        bm,
        1.0,
        faer::Par::Seq,
    );
}

impl Kernel for Internal<'_> {
    fn components(&self) -> usize {
        3
    }

    fn element(&self, ev: &ElementEval, ke: Option<&mut [f64]>, fe: Option<&mut [f64]>) {
        let el = ev.element().expect("an element evaluation");
        let e = self.elem_of[&(el.patch, el.span)];
        let s0 = &self.s0[self.qp_offset[e]..self.qp_offset[e + 1]];
        let (n, nq) = (ev.num_local(), ev.num_points());
        let nd = 3 * n;
        let want_k = ke.is_some();
        BUF.with_borrow_mut(|[bm, dbm, gm, sgm, rm, mrm, kmat, kgeo, kmass]| {
            if want_k {
                for (buf, len) in [
                    (&mut *bm, 6 * nq * nd),
                    (&mut *dbm, 6 * nq * nd),
                    (&mut *gm, 3 * nq * n),
                    (&mut *sgm, 3 * nq * n),
                    (&mut *rm, nq * n),
                    (&mut *mrm, nq * n),
                ] {
                    buf.clear();
                    buf.resize(len, 0.0);
                }
            }
            let mut fe = fe;
            let mut dmat = [[0.0; 6]; 6];
            for q in 0..nq {
                let w = ev.dx(q);
                let f = deformation_gradient(ev, q, self.u);
                let (j, _) = iga::assembly::det_inv(&f);
                if !(j > 0.0 && j.is_finite()) {
                    let mut bad = self.bad.lock().expect("no panics while held");
                    if bad.is_none() {
                        *bad = Some((el.patch, el.span, j));
                    }
                    return;
                }
                let c = right_cauchy_green(&f);
                let mut s = self.material.stress(&c, want_k.then_some(&mut dmat));
                for p in 0..6 {
                    s[p] += s0[q][p];
                }
                let grads = ev.gradients(q);
                let vals = ev.values(q);
                // Inertia, damping and body force at q.
                let mut g = [-self.body[0], -self.body[1], -self.body[2]];
                if let Some(acc) = self.inertia {
                    for (r, &node) in vals.iter().zip(ev.nodes()) {
                        for i in 0..3 {
                            g[i] += r * acc[3 * node + i];
                        }
                    }
                }
                if let Some(fe) = fe.as_deref_mut() {
                    let sm = sym_to_mat(&s);
                    // P = F Σ; f_a,i += w P_iJ ∂_J R_a.
                    let mut pm = [[0.0; 3]; 3];
                    for i in 0..3 {
                        for jj in 0..3 {
                            pm[i][jj] = (0..3).map(|k| f[i][k] * sm[k][jj]).sum();
                        }
                    }
                    for (a, ga) in grads.iter().enumerate() {
                        for i in 0..3 {
                            fe[3 * a + i] += w
                                * (pm[i][0] * ga[0]
                                    + pm[i][1] * ga[1]
                                    + pm[i][2] * ga[2]
                                    + self.rho * vals[a] * g[i]);
                        }
                    }
                }
                if want_k {
                    let sm = sym_to_mat(&s);
                    let ld = 6 * nq;
                    for (a, ga) in grads.iter().enumerate() {
                        for k in 0..3 {
                            let col = (3 * a + k) * ld + 6 * q;
                            let mut brow = [0.0; 6];
                            for (p, &(ii, jj)) in VOIGT.iter().enumerate() {
                                brow[p] = if ii == jj {
                                    f[k][ii] * ga[ii]
                                } else {
                                    f[k][ii] * ga[jj] + f[k][jj] * ga[ii]
                                };
                            }
                            for p in 0..6 {
                                bm[col + p] = brow[p];
                                dbm[col + p] =
                                    w * (0..6).map(|t| dmat[p][t] * brow[t]).sum::<f64>();
                            }
                        }
                        let gl = 3 * nq;
                        for jj in 0..3 {
                            gm[a * gl + 3 * q + jj] = ga[jj];
                            sgm[a * gl + 3 * q + jj] =
                                w * (sm[jj][0] * ga[0] + sm[jj][1] * ga[1] + sm[jj][2] * ga[2]);
                        }
                        rm[a * nq + q] = vals[a];
                        mrm[a * nq + q] = w * self.mass_coef * vals[a];
                    }
                }
            }
            let Some(ke) = ke else { return };
            kmat.clear();
            kmat.resize(nd * nd, 0.0);
            kgeo.clear();
            kgeo.resize(n * n, 0.0);
            kmass.clear();
            kmass.resize(n * n, 0.0);
            gemm_tn(kmat, bm, dbm, 6 * nq, nd, nd);
            gemm_tn(kgeo, gm, sgm, 3 * nq, n, n);
            if self.mass_coef != 0.0 {
                gemm_tn(kmass, rm, mrm, nq, n, n);
            }
            iga::clear_upper_simd_state();
            for a in 0..n {
                for b in 0..n {
                    let diag = kgeo[b * n + a] + kmass[b * n + a];
                    for i in 0..3 {
                        let row = (3 * a + i) * nd + 3 * b;
                        for k in 0..3 {
                            // kmat column-major: (row 3a+i, col 3b+k).
                            ke[row + k] += kmat[(3 * b + k) * nd + 3 * a + i]
                                + if i == k { diag } else { 0.0 };
                        }
                    }
                }
            }
        });
    }
}
