//! Contact between the leaflets in the shell's system: the pairs found by [`crate::contact`],
//! their residual and tangent terms, the pattern they grow, and the coaptation area.

use super::*;

impl Shell {
    /// Switches leaflet–leaflet contact on (or off with `None`).
    ///
    /// # Errors
    /// A radius or stiffness that is not positive, a negative exclusion distance.
    pub fn set_contact(&mut self, contact: Option<ContactParams>) -> Result<(), ShellError> {
        if let Some(c) = &contact {
            for (name, v, ok) in [
                ("contact.radius", c.radius, c.radius > 0.0),
                ("contact.stiffness", c.stiffness, c.stiffness > 0.0),
                ("contact.exclude", c.exclude, c.exclude >= 0.0),
            ] {
                if !(ok && v.is_finite()) {
                    return Err(ShellError::param(
                        name,
                        format!("must be positive, got {v}"),
                    ));
                }
            }
        }
        self.contact = contact;
        Ok(())
    }

    /// The active contact pairs of the last residual evaluation.
    pub fn contact_pairs(&self) -> &[Pair] {
        &self.pairs
    }

    /// Coaptation area per patch: the area weights of its quadrature points in contact at the
    /// last residual evaluation (cm²).
    pub fn contact_area(&self) -> Vec<f64> {
        let mut on = vec![false; self.qps.len()];
        for p in &self.pairs {
            on[p.a] = true;
            on[p.b] = true;
        }
        let mut area = vec![0.0; self.patches.len()];
        for (q, &c) in on.iter().enumerate() {
            if c {
                let qp = &self.qps[q];
                area[self.elements[self.qp_elem[q]].patch] += qp.w * qp.reference.area;
            }
        }
        area
    }

    /// The quadrature points' positions at `u` and, for each, the nearest point of another
    /// patch's surface within `reach` ([`crate::contact::nearest_on_surfaces`]; a point's cell
    /// reaches √(current area weight)/√2 from it, the half-diagonal of a square of its area).
    fn nearest_on_surfaces(
        &self,
        u: &[f64],
        cp: &ContactParams,
        reach: f64,
    ) -> (Vec<V3>, Vec<Option<crate::contact::Near>>) {
        let x = self.quadrature_positions(u);
        let (normals, w) = self.quadrature_normals(u);
        let cell: Vec<f64> = w
            .iter()
            .map(|w| w.sqrt() * std::f64::consts::FRAC_1_SQRT_2)
            .collect();
        let near = crate::contact::nearest_on_surfaces(
            &x,
            &normals,
            &cell,
            &self.qp_patch,
            &self.qp_ref,
            cp,
            reach,
        );
        (x, near)
    }

    /// Coaptation area per patch measured against the surfaces (cm², reference area): the
    /// area weights of the quadrature points within r_c of another patch's midsurface at `u`
    /// ([`crate::contact::near_surface`]; a point's cell reaches √(current area weight)/√2 from
    /// it, the half-diagonal of a square of its area, so no point inside a surface is missed
    /// and at most that band leaks past its edges: an O(h) error). The same
    /// quantity as [`contact_area`](Self::contact_area) in the limit, but without its
    /// dependence on how densely the *other* surface is sampled. Zeros without contact.
    pub fn coaptation_area(&self, u: &[f64]) -> Vec<f64> {
        let mut area = vec![0.0; self.patches.len()];
        let Some(cp) = self.contact else {
            return area;
        };
        let (_, near) = self.nearest_on_surfaces(u, &cp, cp.radius);
        let on = crate::contact::near_surface(&near, &cp);
        for (q, &c) in on.iter().enumerate() {
            if c {
                let qp = &self.qps[q];
                area[self.elements[self.qp_elem[q]].patch] += qp.w * qp.reference.area;
            }
        }
        area
    }

    /// Watches that no surface passes through another (a contact failure): every quadrature
    /// point A that lies over another patch's surface (its projection within half the cell of the
    /// nearest point B there, [`crate::contact::nearest_on_surfaces`]) within 2 r_c of it has
    /// its side, the sign of (x_A − x_B)·n_B, remembered; a point found over the same patch on
    /// the other side, more than r_c/4 beyond its midsurface, has passed through it (the
    /// penalty then pushes it on, out to r_c on the wrong side; less than r_c/4 is within the
    /// tangent-plane error of a curved surface and the sinking-in that point-pair contact
    /// allows between sparse points, and the old side stands). Called with the accepted states in order (the
    /// first call, e.g. at the reference, only records). A point that leaves the band is
    /// forgotten, so a surface that slides around a free edge is not a failure; one that
    /// crosses the whole band 4 r_c within one call is not seen. Without contact, nothing.
    ///
    /// Returns the points that have passed through, each with a message naming the point
    /// (patch, parameters, position), the surface it passed through and how far beyond it
    /// now lies ([`Crossing::error`]); a crossed point keeps its old side, so it is reported
    /// again while it stays beyond.
    pub fn check_crossings(&mut self, u: &[f64]) -> Vec<Crossing> {
        let Some(cp) = self.contact else {
            return Vec::new();
        };
        let (x, near) = self.nearest_on_surfaces(u, &cp, 2.0 * cp.radius);
        let mut sides = HashMap::new();
        let mut crossed = Vec::new();
        for (a, n) in near.iter().enumerate() {
            let Some(n) = n else { continue };
            if n.tangential >= 0.5 * n.cell || n.normal.abs() >= 2.0 * cp.radius {
                continue;
            }
            let key = (a, self.qp_patch[n.b]);
            let side = n.normal >= 0.0;
            let Some(before) = self.contact_sides.get(&key).copied() else {
                // A side is taken only clearly off the midsurface (a point that comes near
                // passes there first; one that starts within the band has no reliable side).
                if n.normal.abs() > 0.25 * cp.radius {
                    sides.insert(key, side);
                }
                continue;
            };
            // Within a quarter of r_c of the midsurface: the tangent plane of a point up to
            // a cell away, on a curved surface, or sparse pairs letting a point sink in a
            // little; the side it came from stands until it lies clearly beyond.
            sides.insert(key, before);
            if before != side && n.normal.abs() > 0.25 * cp.radius {
                let (pa, pb) = (self.qp_patch[a], self.qp_patch[n.b]);
                crossed.push(Crossing {
                    point: a,
                    detail: format!(
                        "quadrature point {a} of patch `{}` (u, v = {:.4}, {:.4}; x = [{:.4}, \
                         {:.4}, {:.4}] cm) has passed through patch `{}`: it now lies {:.3e} cm \
                         beyond that midsurface, on the other side from before (contact radius \
                         {} cm). The contact penalty did not hold the surfaces apart: raise \
                         `contact.stiffness` or `contact.radius`, or shorten the time step",
                        self.patches[pa].name,
                        self.qps[a].uv[0],
                        self.qps[a].uv[1],
                        x[a][0],
                        x[a][1],
                        x[a][2],
                        self.patches[pb].name,
                        n.normal.abs(),
                        cp.radius
                    ),
                });
            }
        }
        self.contact_sides = sides;
        crossed
    }

    /// 1 at the quadrature points in contact at the last residual evaluation, else 0.
    pub fn contact_status(&self) -> Vec<f64> {
        let mut on = vec![0.0; self.qps.len()];
        for p in &self.pairs {
            on[p.a] = 1.0;
            on[p.b] = 1.0;
        }
        on
    }

    /// What contact remembers from step to step: the element pairs the pattern couples (the
    /// pattern, hence the factorization's order, follows them) and the side of each nearby
    /// surface every quadrature point was on (the crossing check), in a fixed order.
    pub fn contact_memory(&self) -> ContactMemory {
        let mut sides: Vec<((usize, usize), bool)> =
            self.contact_sides.iter().map(|(k, v)| (*k, *v)).collect();
        sides.sort_unstable();
        ContactMemory {
            coupled: self.coupled.iter().copied().collect(),
            sides,
        }
    }

    /// Restores [`contact_memory`](Self::contact_memory) (a checkpoint), rebuilding the
    /// pattern for its element pairs.
    pub fn set_contact_memory(&mut self, m: &ContactMemory) {
        self.coupled = m.coupled.iter().copied().collect();
        self.contact_sides = m.sides.iter().copied().collect();
        self.rebuild_pattern();
        self.lu.forget();
    }

    /// Forgets the kept (stale) LU factor: the next solve factors afresh. A checkpoint calls
    /// it, so that a run resumed there and one that went on take the same iterations.
    pub fn drop_caches(&mut self) {
        self.lu.forget();
    }

    /// Rebuilds the pattern (elements and the coupled element pairs), the scatter maps, the
    /// mass matrix, and forgets the factorization.
    pub(super) fn rebuild_pattern(&mut self) {
        let pair_lists: Vec<Vec<usize>> = self
            .coupled
            .iter()
            .map(|&(a, b)| {
                [
                    self.elements[a].dofs.as_slice(),
                    self.elements[b].dofs.as_slice(),
                ]
                .concat()
            })
            .collect();
        let pattern = pattern_from_lists(
            self.num_dofs,
            1,
            self.elements
                .iter()
                .map(|e| e.dofs.as_slice())
                .chain(pair_lists.iter().map(Vec::as_slice)),
        );
        for el in &mut self.elements {
            el.map = scatter_map(&pattern, &el.dofs);
        }
        self.k = SparseMatrix::zeros(pattern.clone());
        self.mass = SparseMatrix::zeros(pattern.clone());
        self.pattern = pattern;
        self.contact_maps.clear();
        self.lu.pattern_changed();
        self.assemble_mass();
    }

    /// Finds the contact pairs at `u` (into `self.pairs`); returns the quadrature-point
    /// positions.
    pub(super) fn search_contact(&mut self, u: &[f64], cp: &ContactParams) -> Vec<V3> {
        let x = self.quadrature_positions(u);
        self.pairs = find_pairs(&x, &self.qp_patch, &self.qp_ref, cp);
        x
    }

    /// The contact pairs at `u` (what [`contact_area`](Self::contact_area) and
    /// [`contact_status`](Self::contact_status) report), without assembling anything.
    pub fn update_contact(&mut self, u: &[f64]) {
        match self.contact {
            Some(cp) => {
                self.search_contact(u, &cp);
            }
            None => self.pairs.clear(),
        }
    }

    /// Contact: finds the pairs, grows the pattern if needed, adds Ψ's gradient (and Hessian)
    /// into `r` (and `self.k`). Returns Ψ.
    pub(super) fn add_contact(&mut self, u: &[f64], tangent: bool, r: &mut [f64]) -> f64 {
        let Some(cp) = self.contact else {
            self.pairs.clear();
            return 0.0;
        };
        let x = self.search_contact(u, &cp);
        if tangent {
            let before = self.coupled.len();
            for p in &self.pairs {
                let (ea, eb) = (self.qp_elem[p.a], self.qp_elem[p.b]);
                self.coupled.insert((ea.min(eb), ea.max(eb)));
            }
            if self.coupled.len() != before {
                // The caller assembled into the old pattern: redo its values in the new one.
                let old = std::mem::replace(&mut self.k, SparseMatrix::zeros(self.pattern.clone()));
                self.rebuild_pattern();
                let (op, ov) = (old.pattern().clone(), old.values().to_vec());
                let (cp_old, ri_old) = (op.col_ptr(), op.row_idx());
                let (cp_new, ri_new) = (
                    self.pattern.col_ptr().to_vec(),
                    self.pattern.row_idx().to_vec(),
                );
                let vals = self.k.values_mut();
                for j in 0..self.num_dofs {
                    let rows = &ri_new[cp_new[j]..cp_new[j + 1]];
                    for k in cp_old[j]..cp_old[j + 1] {
                        let pos = rows
                            .binary_search(&ri_old[k])
                            .expect("the pattern only grows");
                        vals[cp_new[j] + pos] += ov[k];
                    }
                }
            }
        }
        let mut psi = 0.0;
        // Per element pair (e_A, e_B): for each of its A points the sum of H over the pair's
        // partners (the AA block is R_A R_Aᵀ ⊗ ΣH) and −Σ R_B ⊗ H (the AB block is R_A ⊗ that);
        // for each B point ΣH (the BB block). One outer product per point instead of per pair.
        type M3 = [[f64; 3]; 3];
        struct Group {
            /// A point → (Σ H, −Σ R_B ⊗ H per node of e_B).
            a: BTreeMap<usize, (M3, Vec<M3>)>,
            /// B point → Σ H.
            b: BTreeMap<usize, M3>,
        }
        let mut groups: BTreeMap<(usize, usize), Group> = BTreeMap::new();
        for p in &self.pairs {
            let (qa, qb) = (&self.qps[p.a], &self.qps[p.b]);
            let ww = qa.w * qa.reference.area * qb.w * qb.reference.area;
            let (e, f, h) = pair_response(&x[p.a], &x[p.b], ww, &cp);
            psi += e;
            let (ea, eb) = (
                &self.elements[self.qp_elem[p.a]],
                &self.elements[self.qp_elem[p.b]],
            );
            // ∂Ψ/∂x_A = −f, ∂Ψ/∂x_B = +f.
            for (el, q, sign) in [(ea, qa, -1.0), (eb, qb, 1.0)] {
                for (a, &n) in el.nodes.iter().enumerate() {
                    for c in 0..3 {
                        r[self.dof_of[3 * n + c]] += sign * q.basis[0][a] * f[c];
                    }
                }
            }
            if tangent {
                let g = groups
                    .entry((self.qp_elem[p.a], self.qp_elem[p.b]))
                    .or_insert_with(|| Group {
                        a: BTreeMap::new(),
                        b: BTreeMap::new(),
                    });
                let nbb = qb.basis[0].len();
                let ga =
                    g.a.entry(p.a)
                        .or_insert_with(|| ([[0.0; 3]; 3], vec![[[0.0; 3]; 3]; nbb]));
                for i in 0..3 {
                    for j in 0..3 {
                        ga.0[i][j] += h[i][j];
                    }
                }
                for (k, rb) in qb.basis[0].iter().enumerate() {
                    for i in 0..3 {
                        for j in 0..3 {
                            ga.1[k][i][j] -= rb * h[i][j];
                        }
                    }
                }
                let gb = g.b.entry(p.b).or_insert([[0.0; 3]; 3]);
                for i in 0..3 {
                    for j in 0..3 {
                        gb[i][j] += h[i][j];
                    }
                }
            }
        }
        // The element-pair blocks, computed in parallel a chunk at a time (bounded memory),
        // scattered serially into the shared matrix.
        let groups: Vec<((usize, usize), Group)> = groups.into_iter().collect();
        for &((ea, eb), _) in &groups {
            if !self.contact_maps.contains_key(&(ea, eb)) {
                let dofs: Vec<usize> = [
                    self.elements[ea].dofs.as_slice(),
                    self.elements[eb].dofs.as_slice(),
                ]
                .concat();
                let map = scatter_map(&self.pattern, &dofs);
                self.contact_maps.insert((ea, eb), map);
            }
        }
        let (elements, qps) = (&self.elements, &self.qps);
        let block = |&((ea, eb), ref g): &((usize, usize), Group)| -> Vec<f64> {
            let (na, nbn) = (elements[ea].nodes.len(), elements[eb].nodes.len());
            let n = 3 * (na + nbn);
            let mut ke = vec![0.0; n * n];
            for (qa, (hsum, cross_b)) in &g.a {
                let ra = &qps[*qa].basis[0];
                for a in 0..na {
                    for b in 0..na {
                        let s = ra[a] * ra[b];
                        for i in 0..3 {
                            for j in 0..3 {
                                ke[(3 * a + i) * n + 3 * b + j] += s * hsum[i][j];
                            }
                        }
                    }
                    for (k, m) in cross_b.iter().enumerate() {
                        let col = 3 * (na + k);
                        for i in 0..3 {
                            for j in 0..3 {
                                let v = ra[a] * m[i][j];
                                ke[(3 * a + i) * n + col + j] += v;
                                // H is symmetric: the BA block is the transpose.
                                ke[(col + j) * n + 3 * a + i] += v;
                            }
                        }
                    }
                }
            }
            for (qb, hsum) in &g.b {
                let rb = &qps[*qb].basis[0];
                for a in 0..nbn {
                    for b in 0..nbn {
                        let s = rb[a] * rb[b];
                        for i in 0..3 {
                            for j in 0..3 {
                                ke[(3 * (na + a) + i) * n + 3 * (na + b) + j] += s * hsum[i][j];
                            }
                        }
                    }
                }
            }
            ke
        };
        for chunk in groups.chunks(64) {
            let blocks: Vec<Vec<f64>> = chunk.par_iter().map(block).collect();
            let vals = self.k.values_mut();
            for (((ea, eb), _), ke) in chunk.iter().zip(&blocks) {
                for (k, &pos) in self.contact_maps[&(*ea, *eb)].iter().enumerate() {
                    vals[pos] += ke[k];
                }
            }
        }
        psi
    }
}

/// Positions in the value array of every (row a, column b) entry of a dense block over `dofs`
/// (row-major).
pub(super) fn scatter_map(pattern: &SymbolicSparseColMat<usize>, dofs: &[usize]) -> Vec<usize> {
    let cp = pattern.col_ptr();
    let ri = pattern.row_idx();
    let n = dofs.len();
    let mut map = vec![0; n * n];
    for (b, &j) in dofs.iter().enumerate() {
        let rows = &ri[cp[j]..cp[j + 1]];
        for (a, &i) in dofs.iter().enumerate() {
            map[a * n + b] = cp[j] + rows.binary_search(&i).expect("in the pattern");
        }
    }
    map
}

/// A quadrature point found beyond another patch's surface by [`Shell::check_crossings`].
#[derive(Clone, Debug, PartialEq)]
pub struct Crossing {
    /// The quadrature point.
    pub point: usize,
    /// Where, through what, how far, and what to change.
    pub detail: String,
}

impl Crossing {
    /// As the error that stops a run.
    pub fn error(&self) -> ShellError {
        ShellError::Contact {
            detail: self.detail.clone(),
        }
    }
}

/// Contact's memory across steps ([`Shell::contact_memory`]), as a checkpoint keeps it.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactMemory {
    /// Element pairs coupled in the pattern.
    pub coupled: Vec<(usize, usize)>,
    /// (quadrature point, other patch) → on the side its normal points to.
    pub sides: Vec<((usize, usize), bool)>,
}
