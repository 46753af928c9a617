//! The element kernel (residual and tangent of the Kirchhoff–Love element as one GEMM per
//! element), the mass matrix and the assembly of the whole residual.

use super::*;

impl Shell {
    pub(super) fn assemble_mass(&mut self) {
        let rt = self.rho * self.section.thickness;
        let mut values = vec![0.0; self.pattern.row_idx().len()];
        for el in &self.elements {
            let nb = el.nodes.len();
            let n = 3 * nb;
            let mut me = vec![0.0; n * n];
            for q in &self.qps[el.qps.clone()] {
                let da = q.w * q.reference.area * rt;
                for a in 0..nb {
                    for b in 0..nb {
                        let m = da * q.basis[0][a] * q.basis[0][b];
                        for c in 0..3 {
                            me[(3 * a + c) * n + 3 * b + c] += m;
                        }
                    }
                }
            }
            for (k, &pos) in el.map.iter().enumerate() {
                values[pos] += me[k];
            }
        }
        self.mass.values_mut().copy_from_slice(&values);
    }

    /// Residual f_int − f_ext (unknown space) and, if asked, the tangent into `self.k`, at
    /// displacement `u` (node space). Returns the strain energy.
    pub(super) fn assemble(
        &mut self,
        u: &[f64],
        loads: &Loads,
        tangent: bool,
        r: &mut [f64],
    ) -> Result<f64, ShellError> {
        let t_start = std::time::Instant::now();
        let section = &self.section;
        let x0 = &self.x0;
        let qps = &self.qps;
        let patches = &self.patches;
        let qp_forces = loads.qp_forces.as_deref();
        let energies: Vec<Result<f64, ShellError>> = self
            .elements
            .par_iter()
            .zip(self.local_k.par_iter_mut())
            .zip(self.local_f.par_iter_mut())
            .map_init(Scratch::default, |scratch, ((el, ke), fe)| {
                ke.iter_mut().for_each(|v| *v = 0.0);
                fe.iter_mut().for_each(|v| *v = 0.0);
                let pressure = loads.pressure.get(el.patch).copied().unwrap_or(0.0);
                element(
                    el,
                    &qps[el.qps.clone()],
                    x0,
                    u,
                    section,
                    pressure,
                    loads.area_force,
                    qp_forces.map(|f| &f[3 * el.qps.start..3 * el.qps.end]),
                    tangent.then_some(ke.as_mut_slice()),
                    fe,
                    scratch,
                )
                .map_err(|e| ShellError::Element {
                    patch: patches[el.patch].name.clone(),
                    element: el.span,
                    detail: e.to_string(),
                })
            })
            .collect();
        let mut energy = 0.0;
        for e in energies {
            energy += e?;
        }
        r.iter_mut().for_each(|v| *v = 0.0);
        if tangent {
            self.k.values_mut().iter_mut().for_each(|v| *v = 0.0);
            // The kept factor is of an earlier tangent from now on.
            self.lu.values_changed();
        }
        for (i, el) in self.elements.iter().enumerate() {
            for (a, &d) in el.dofs.iter().enumerate() {
                r[d] += self.local_f[i][a];
            }
            if tangent {
                let vals = self.k.values_mut();
                for (k, &pos) in el.map.iter().enumerate() {
                    vals[pos] += self.local_k[i][k];
                }
            }
        }
        let t_contact = std::time::Instant::now();
        self.timing.assembly += (t_contact - t_start).as_secs_f64();
        energy += self.add_contact(u, tangent, r);
        self.timing.contact += t_contact.elapsed().as_secs_f64();
        if !self.wall_qps.is_empty() {
            if let Some(w) = &loads.wall {
                assert_eq!(
                    w.len(),
                    3 * self.wall_qps.len(),
                    "wall displacement: 3 per penalty point"
                );
            }
            energy += self.add_wall_penalty(u, loads.wall.as_deref(), tangent, r);
        }
        for em in &loads.moments {
            self.add_edge_moment(em, u, tangent, r);
        }
        // Point and edge loads (dead).
        for pl in &loads.points {
            let s = &self.patches[pl.patch].surface;
            let mut ws = s.workspace(2);
            let mut b = SurfaceBasis::default();
            s.basis_with(pl.uv[0], pl.uv[1], &mut ws, &mut b);
            for (i, rv) in b.index.iter().zip(&b.d[0]) {
                let n = i + self.offsets[pl.patch];
                for c in 0..3 {
                    r[self.dof_of[3 * n + c]] -= rv * pl.force[c];
                }
            }
        }
        for el in &loads.edges {
            let f = edge_load_vector(&self.patches[el.patch].surface, &el.edges, &el.force);
            for (i, fv) in f {
                let n = i + self.offsets[el.patch];
                for c in 0..3 {
                    r[self.dof_of[3 * n + c]] -= fv[c];
                }
            }
        }
        Ok(energy)
    }

    /// Internal and external virtual work residual (unknown space) at `u` (node space): for
    /// tests and diagnostics.
    ///
    /// # Errors
    /// Degenerate elements.
    pub fn residual(&mut self, u: &[f64], loads: &Loads) -> Result<Vec<f64>, ShellError> {
        let mut r = vec![0.0; self.num_dofs];
        self.assemble(u, loads, false, &mut r)?;
        Ok(r)
    }

    /// The strain energy at `u`.
    ///
    /// # Errors
    /// Degenerate elements.
    pub fn strain_energy(&mut self, u: &[f64]) -> Result<f64, ShellError> {
        let mut r = vec![0.0; self.num_dofs];
        self.assemble(u, &Loads::default(), false, &mut r)
    }

    /// The kinetic energy ½ vᵀ M v of node-space velocities `v`.
    pub fn kinetic_energy(&self, v: &[f64]) -> f64 {
        let x = self.compress(v);
        let mut mx = vec![0.0; self.num_dofs];
        self.mass.mul_vec(&x, &mut mx);
        0.5 * x.iter().zip(&mx).map(|(a, b)| a * b).sum::<f64>()
    }

    /// The tangent at `u` (static), constraints not applied: for tests.
    ///
    /// # Errors
    /// Degenerate elements.
    pub fn tangent(&mut self, u: &[f64], loads: &Loads) -> Result<&SparseMatrix, ShellError> {
        let mut r = vec![0.0; self.num_dofs];
        self.assemble(u, loads, true, &mut r)?;
        Ok(&self.k)
    }
}

/// q = (a₁, a₂, a₁₁, a₂₂, a₁₂) from the basis and control points (plus displacements).
pub(super) fn geometric_q(
    b: &SurfaceBasis,
    x0: &[V3],
    offset: usize,
    u: Option<&[f64]>,
) -> [V3; 5] {
    let mut q = [[0.0; 3]; 5];
    let order = [1, 2, 3, 4, 5];
    for (k, &i) in b.index.iter().enumerate() {
        let n = i + offset;
        let x: V3 = match u {
            Some(u) => std::array::from_fn(|c| x0[n][c] + u[3 * n + c]),
            None => x0[n],
        };
        for (r, &o) in order.iter().enumerate() {
            let w = b.d[o][k];
            for c in 0..3 {
                q[r][c] += w * x[c];
            }
        }
    }
    q
}

/// Per-thread buffers of the element tangent (B, T and Bᵀ T), kept across elements.
#[derive(Default)]
pub(super) struct Scratch {
    bmat: Vec<f64>,
    tmat: Vec<f64>,
    kint: Vec<f64>,
}

/// Rows of B and T per quadrature point: q (15) and the pressure's R (3).
pub(super) const ROWS: usize = 18;

/// −[a]×.
pub(super) fn skew_neg(a: &V3) -> [[f64; 3]; 3] {
    [[0.0, a[2], -a[1]], [-a[2], 0.0, a[0]], [a[1], -a[0], 0.0]]
}

/// [a]×.
pub(super) fn skew_pos(a: &V3) -> [[f64; 3]; 3] {
    [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]
}

/// The element residual (internal minus external) and tangent.
#[allow(clippy::too_many_arguments)]
pub(super) fn element(
    el: &Element,
    qps: &[QuadPoint],
    x0: &[V3],
    u: &[f64],
    section: &Section,
    pressure: f64,
    area_force: V3,
    qp_forces: Option<&[f64]>,
    ke: Option<&mut [f64]>,
    fe: &mut [f64],
    scratch: &mut Scratch,
) -> Result<f64, ShellError> {
    let nb = el.nodes.len();
    let n = 3 * nb;
    let xs: Vec<V3> = el
        .nodes
        .iter()
        .map(|&g| std::array::from_fn(|c| x0[g][c] + u[3 * g + c]))
        .collect();
    let mut h = [0.0; 225];
    let mut energy = 0.0;
    let Scratch { bmat, tmat, kint } = scratch;
    if ke.is_some() {
        // Every entry of T is written below; B only at its non-zeros.
        bmat.clear();
        bmat.resize(ROWS * qps.len() * n, 0.0);
        tmat.resize(ROWS * qps.len() * n, 0.0);
    }
    for (iq, q) in qps.iter().enumerate() {
        let mut qv = [[0.0; 3]; 5];
        for a in 0..nb {
            for r in 0..5 {
                let w = q.basis[r + 1][a];
                for c in 0..3 {
                    qv[r][c] += w * xs[a][c];
                }
            }
        }
        let da = q.w * q.reference.area;
        let (w, g) =
            energy_derivatives(section, &q.reference, &qv, ke.is_some().then_some(&mut h))?;
        energy += w * da;
        for a in 0..nb {
            for i in 0..3 {
                let mut s = 0.0;
                for r in 0..5 {
                    s += q.basis[r + 1][a] * g[3 * r + i];
                }
                fe[3 * a + i] += da * s;
            }
        }
        // External: dead area force, qp force, follower pressure.
        let fq: V3 = match qp_forces {
            Some(f) => [f[3 * iq], f[3 * iq + 1], f[3 * iq + 2]],
            None => [0.0; 3],
        };
        let at = cross(&qv[0], &qv[1]);
        for a in 0..nb {
            let ra = q.basis[0][a];
            for c in 0..3 {
                fe[3 * a + c] -= ra * (area_force[c] * da + fq[c] + pressure * at[c] * q.w);
            }
        }
        if ke.is_some() {
            // Per quadrature point 18 rows of B (the map from element dofs to q, then R for the
            // pressure) and of T = da H B (then the pressure's p w (−[a₂]× R,u + [a₁]× R,v)),
            // column-major with 18·nq rows: K = Bᵀ T as one GEMM after the loop.
            let rows = ROWS * qps.len();
            let row0 = ROWS * iq;
            let s1 = skew_neg(&qv[1]);
            let s2 = skew_pos(&qv[0]);
            let pw = -pressure * q.w;
            for a in 0..nb {
                let ns = [
                    q.basis[1][a],
                    q.basis[2][a],
                    q.basis[3][a],
                    q.basis[4][a],
                    q.basis[5][a],
                ];
                let (ru, rv) = (q.basis[1][a], q.basis[2][a]);
                for j in 0..3 {
                    let col = (3 * a + j) * rows + row0;
                    for (r, nr) in ns.iter().enumerate() {
                        bmat[col + 3 * r + j] = *nr;
                    }
                    bmat[col + 15 + j] = q.basis[0][a];
                    // T[(r,i), (a,j)] = da Σ_s H[(r,i),(s,j)] N_s(a).
                    for x in 0..15 {
                        let hrow = &h[15 * x..15 * x + 15];
                        let mut acc = 0.0;
                        for (sidx, nsv) in ns.iter().enumerate() {
                            acc += hrow[3 * sidx + j] * nsv;
                        }
                        tmat[col + x] = da * acc;
                    }
                    for i in 0..3 {
                        tmat[col + 15 + i] = pw * (s1[i][j] * ru + s2[i][j] * rv);
                    }
                }
            }
        }
    }
    if let Some(ke) = ke {
        // K = Bᵀ T, column-major; ke is row-major.
        let rows = ROWS * qps.len();
        kint.resize(n * n, 0.0);
        faer::linalg::matmul::matmul(
            faer::MatMut::from_column_major_slice_mut(kint, n, n),
            faer::Accum::Replace,
            faer::MatRef::from_column_major_slice(bmat, rows, n).transpose(),
            faer::MatRef::from_column_major_slice(tmat, rows, n),
            1.0,
            faer::Par::Seq,
        );
        for r in 0..n {
            for c in 0..n {
                ke[r * n + c] += kint[c * n + r];
            }
        }
    }
    Ok(energy)
}
