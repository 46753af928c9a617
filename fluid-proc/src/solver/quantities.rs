//! What users read off the flow: flow rates, mean pressures, boundary forces (consistent
//! reactions) and wall shear stress on faces, the mean pressure gradient, velocities and
//! pressures at points.

use super::*;

/// The fastest point of the flow beyond a plane ([`FluidSolver::fastest_point_of`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FastestPoint {
    /// Where, cm.
    pub x: [f64; 3],
    /// |u| there, cm/s.
    pub speed: f64,
    /// The pressure there, dyn/cm².
    pub pressure: f64,
}

impl FluidSolver {
    /// Outward flow rate ∫ u·n dΓ (cm³/s) through the named boundary.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] for an unknown boundary.
    pub fn flow_rate(&self, name: &str) -> Result<f64, FluidError> {
        self.flow_rate_of(name, &self.up)
    }

    /// Outward flow rate through the named boundary for the coefficients `up` (e.g. a blend
    /// of two levels: the rate is linear in them). A traction face uses its stored face
    /// elements; another boundary has them found.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] for an unknown boundary.
    pub fn flow_rate_of(&self, name: &str, up: &[f64]) -> Result<f64, FluidError> {
        if let Some(t) = self.tractions.iter().find(|t| t.name == name) {
            return Ok(self.flow_rate_faces(&t.faces, up));
        }
        let faces = self
            .mesh
            .boundary(name)
            .map_err(|_| self.unknown_boundary(name))?;
        Ok(self.flow_rate_faces(&face_elements(&self.mesh, faces), up))
    }

    /// The kinetic energy carried out through the named boundary, ∫ ½ρ|u|² u·n dΓ (erg/s), for
    /// the coefficients `up`.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] for an unknown boundary.
    pub fn kinetic_flux_of(&self, name: &str, up: &[f64]) -> Result<f64, FluidError> {
        let faces = match self.tractions.iter().find(|t| t.name == name) {
            Some(t) => t.faces.clone(),
            None => face_elements(
                &self.mesh,
                self.mesh
                    .boundary(name)
                    .map_err(|_| self.unknown_boundary(name))?,
            ),
        };
        let rho = self.fluid.density;
        let mut flux = 0.0;
        self.for_face_points(&faces, |ev, k| {
            let n = ev.normal(k);
            let u: [f64; 3] = std::array::from_fn(|c| ev.interpolate(k, up, 4, c));
            let un = u[0] * n[0] + u[1] * n[1] + u[2] * n[2];
            flux += 0.5 * rho * (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]) * un * ev.dx(k);
        });
        Ok(flux)
    }

    /// Mean pressure (dyn/cm²) over the named boundary.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] for an unknown boundary.
    pub fn mean_pressure(&self, name: &str) -> Result<f64, FluidError> {
        let faces = self
            .mesh
            .boundary(name)
            .map_err(|_| self.unknown_boundary(name))?;
        let (mut pa, mut a) = (0.0, 0.0);
        self.for_face_points(&face_elements(&self.mesh, faces), |ev, q| {
            pa += ev.interpolate(q, &self.up, 4, 3) * ev.dx(q);
            a += ev.dx(q);
        });
        Ok(pa / a)
    }

    /// The force (dyn) the fluid exerts on the named boundary, from the residual of the last
    /// converged solve or step (the "consistent" or variational reaction, kept from Newton's
    /// last residual, so it costs no assembly): with
    /// w = Σ_{A on Γ} N_A e_i, which is 1 on Γ and vanishes one element layer away,
    ///
    /// F_i = −R(w) = −[∫_Ω w·ρ(u̇ + (u − û)·∇u) + ∇w : σ + stabilization dΩ − ∫_{Γ_N} w·h dΓ],
    ///
    /// which by the weak form equals −∫_Γ σ n dΓ (n out of the fluid) and converges at the rate
    /// of the energy norm squared, unlike the point-wise traction. Where Γ meets another
    /// no-slip face the strip of that face within one element of the junction is included.
    /// Before any solve the steady residual of the current state is used.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] for an unknown boundary; mesh errors.
    pub fn boundary_force(&self, name: &str) -> Result<[f64; 3], FluidError> {
        let (_, forces) = self.boundary_nodal_forces(name)?;
        let mut f = [0.0; 3];
        for g in forces {
            for i in 0..3 {
                f[i] += g[i];
            }
        }
        Ok(f)
    }

    /// The consistent nodal forces of [`boundary_force`](Self::boundary_force) per control
    /// point of the named boundary, F_(A,i) = −R_(A,i) (dyn; sorted global indices, forces):
    /// the traction a conforming solid takes, at the level of the last solve (n + αf).
    ///
    /// # Errors
    /// As [`boundary_force`](Self::boundary_force).
    pub fn boundary_nodal_forces(
        &self,
        name: &str,
    ) -> Result<(Vec<usize>, Vec<[f64; 3]>), FluidError> {
        let nodes = self
            .mesh
            .boundary_nodes(name)
            .map_err(|_| self.unknown_boundary(name))?;
        let forces = match &self.reaction {
            // Free rows of a converged solve vanish to the Newton tolerance.
            Some(r) => nodes
                .iter()
                .map(|&a| std::array::from_fn(|i| -r[4 * a + i]))
                .collect(),
            None => {
                let mut r = vec![0.0; self.up.len()];
                self.residual(&Levels::steady(self.up.clone()), None, &mut r)?;
                nodes
                    .iter()
                    .map(|&a| std::array::from_fn(|i| -r[4 * a + i]))
                    .collect()
            }
        };
        Ok((nodes, forces))
    }

    /// The force (dyn) the fluid exerts on the named boundary by quadrature of the traction of
    /// the current state, ∫_Γ (p n − μ(∇u + ∇uᵀ) n) dΓ with n out of the fluid (one order less
    /// accurate than [`boundary_force`](Self::boundary_force), but local to Γ).
    ///
    /// # Errors
    /// [`FluidError::Parameter`] for an unknown boundary.
    pub fn surface_force(&self, name: &str) -> Result<[f64; 3], FluidError> {
        let faces = self
            .mesh
            .boundary(name)
            .map_err(|_| self.unknown_boundary(name))?;
        let mu = self.fluid.viscosity;
        let mut f = [0.0; 3];
        self.for_face_points(&face_elements(&self.mesh, faces), |ev, q| {
            let n = ev.normal(q);
            let p = ev.interpolate(q, &self.up, 4, 3);
            let t = viscous_traction(ev, q, &self.up, mu);
            for i in 0..3 {
                f[i] += (p * n[i] - t[i]) * ev.dx(q);
            }
        });
        Ok(f)
    }

    /// Wall shear stress (dyn/cm²) on the named boundary for the coefficients `up`: the
    /// tangential part of the traction the fluid exerts on the wall,
    /// τ = −[μ(∇u + ∇uᵀ)n − ((μ(∇u + ∇uᵀ)n)·n) n] with n out of the fluid (for Poiseuille
    /// flow 4μQ/(πR³) along the flow), projected onto the face's control points by the
    /// row-sum-lumped L² projection τ_A = ∫ N_A τ dΓ / ∫ N_A dΓ (exact for constants). Returns
    /// 3 values per global control point, zero off the face.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] for an unknown boundary.
    pub fn wall_shear_stress_of(&self, name: &str, up: &[f64]) -> Result<Vec<f64>, FluidError> {
        let faces = self
            .mesh
            .boundary(name)
            .map_err(|_| self.unknown_boundary(name))?;
        let nn = self.mesh.num_global();
        let mu = self.fluid.viscosity;
        let (mut tau, mut mass) = (vec![0.0; 3 * nn], vec![0.0; nn]);
        self.for_face_points(&face_elements(&self.mesh, faces), |ev, q| {
            let n = ev.normal(q);
            let t = viscous_traction(ev, q, up, mu);
            let tn = t[0] * n[0] + t[1] * n[1] + t[2] * n[2];
            let dx = ev.dx(q);
            for (&a, &na) in ev.nodes().iter().zip(ev.values(q)) {
                mass[a] += na * dx;
                for i in 0..3 {
                    tau[3 * a + i] -= na * dx * (t[i] - tn * n[i]);
                }
            }
        });
        for (a, m) in mass.iter().enumerate() {
            if *m > 0.0 {
                for i in 0..3 {
                    tau[3 * a + i] /= m;
                }
            }
        }
        Ok(tau)
    }

    pub(super) fn flow_rate_faces(&self, faces: &[(PatchFace, Element)], up: &[f64]) -> f64 {
        let mut q = 0.0;
        self.for_face_points(faces, |ev, k| {
            let n = ev.normal(k);
            let u: [f64; 3] = std::array::from_fn(|c| ev.interpolate(k, up, 4, c));
            q += (u[0] * n[0] + u[1] * n[1] + u[2] * n[2]) * ev.dx(k);
        });
        q
    }

    pub(super) fn for_face_points(
        &self,
        faces: &[(PatchFace, Element)],
        mut f: impl FnMut(&ElementEval, usize),
    ) {
        let mut evs: Vec<Option<ElementEval>> = vec![None; self.mesh.patches().len()];
        for (pf, el) in faces {
            let ev = evs[pf.patch].get_or_insert_with(|| gauss_eval(&self.mesh, pf.patch));
            if ev.compute_face(&self.mesh, el, pf.face).is_err() {
                continue;
            }
            for k in 0..ev.num_points() {
                f(ev, k);
            }
        }
    }

    /// The kinetic energy ½∫_Ω ρ|u|² dΩ (erg) of the coefficients `kinetic_of` and the viscous
    /// dissipation rate ∫_Ω 2μ ε(u):ε(u) dΩ (erg/s, ε the symmetric gradient: what the viscous
    /// term of the weak form takes out of the flow) of `viscous_of` (a step's budget takes them
    /// at different levels), in one pass over the current mesh.
    ///
    /// # Errors
    /// Mesh errors.
    pub fn energy_of(
        &self,
        kinetic_of: &[f64],
        viscous_of: &[f64],
    ) -> Result<(f64, f64), FluidError> {
        let (rho, mu) = (self.fluid.density, self.fluid.viscosity);
        let [kinetic, viscous] = self.element_sums(false, |ev| {
            let (mut k, mut d) = (0.0, 0.0);
            for q in 0..ev.num_points() {
                let u: [f64; 3] = std::array::from_fn(|c| ev.interpolate(q, kinetic_of, 4, c));
                let g: [[f64; 3]; 3] =
                    std::array::from_fn(|c| ev.interpolate_gradient(q, viscous_of, 4, c));
                let mut ee = 0.0;
                for i in 0..3 {
                    for j in 0..3 {
                        let e = 0.5 * (g[i][j] + g[j][i]);
                        ee += e * e;
                    }
                }
                k += 0.5 * rho * (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]) * ev.dx(q);
                d += 2.0 * mu * ee * ev.dx(q);
            }
            [k, d]
        })?;
        Ok((kinetic, viscous))
    }

    /// Σ over the mesh's elements of `f` at each evaluated element (Gauss degree + 1 points,
    /// with Hessians if asked), in parallel over chunks of elements, summed in element order
    /// so that the result does not depend on the threads.
    fn element_sums<const N: usize>(
        &self,
        hessians: bool,
        f: impl Fn(&ElementEval) -> [f64; N] + Sync,
    ) -> Result<[f64; N], FluidError> {
        let add = |mut a: [f64; N], b: [f64; N]| {
            for k in 0..N {
                a[k] += b[k];
            }
            a
        };
        self.element_fold(hessians, [0.0; N], |acc, ev| add(acc, f(ev)), add)
    }

    /// Folds `f` over the mesh's evaluated elements (as [`element_sums`](Self::element_sums))
    /// from `init`, in parallel over chunks of elements whose results `combine` joins in
    /// element order.
    fn element_fold<T: Clone + Send + Sync>(
        &self,
        hessians: bool,
        init: T,
        f: impl Fn(T, &ElementEval) -> T + Sync,
        combine: impl Fn(T, T) -> T,
    ) -> Result<T, FluidError> {
        use rayon::prelude::*;
        let mesh = &self.mesh;
        let parts: Vec<Result<T, FluidError>> = self
            .asm
            .elements()
            .par_chunks(64)
            .map(|chunk| {
                let mut evs: Vec<Option<ElementEval>> = vec![None; mesh.patches().len()];
                let mut acc = init.clone();
                for el in chunk {
                    let ev = evs[el.patch].get_or_insert_with(|| {
                        if hessians {
                            let p = &mesh.patches()[el.patch];
                            let deg: [usize; 3] = std::array::from_fn(|d| p.knots()[d].degree());
                            ElementEval::with_hessians(mesh, el.patch, deg.map(|d| d + 1))
                        } else {
                            gauss_eval(mesh, el.patch)
                        }
                    });
                    ev.compute(mesh, el)?;
                    acc = f(acc, ev);
                }
                Ok(acc)
            })
            .collect();
        let mut total = init;
        for part in parts {
            total = combine(total, part?);
        }
        Ok(total)
    }

    /// The fastest point of the flow beyond a plane (the quadrature point of largest |u| with
    /// (x − origin)·normal > 0; the first in element order among equals): the jet's vena
    /// contracta downstream of a valve, where the Gorlin formula takes its pressure. `up` holds
    /// the velocity and pressure coefficients. `None` if no point lies beyond the plane.
    ///
    /// # Errors
    /// Mesh errors.
    pub fn fastest_point_of(
        &self,
        up: &[f64],
        origin: [f64; 3],
        normal: [f64; 3],
    ) -> Result<Option<FastestPoint>, FluidError> {
        let pick = |a: Option<FastestPoint>, b: Option<FastestPoint>| match (a, b) {
            (Some(a), Some(b)) => Some(if b.speed > a.speed { b } else { a }),
            (a, b) => a.or(b),
        };
        self.element_fold(
            false,
            None,
            |best, ev| {
                let mut best = best;
                for q in 0..ev.num_points() {
                    let x = ev.x(q);
                    let side: f64 = (0..3).map(|d| (x[d] - origin[d]) * normal[d]).sum();
                    if side <= 0.0 {
                        continue;
                    }
                    let u: [f64; 3] = std::array::from_fn(|c| ev.interpolate(q, up, 4, c));
                    let speed = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
                    if best.as_ref().is_none_or(|b: &FastestPoint| speed > b.speed) {
                        best = Some(FastestPoint {
                            x,
                            speed,
                            pressure: ev.interpolate(q, up, 4, 3),
                        });
                    }
                }
                best
            },
            pick,
        )
    }

    /// The power of the stabilization terms (erg/s, [`VmsKernel::stabilization_power`]) at the
    /// levels of a step: `up` at n + αf (velocity; pressure at n + 1), `acc` at n + αm, the
    /// step `dt` (τ_M's time part), on the current mesh with its velocity and the immersed
    /// surface's cut elements.
    ///
    /// # Errors
    /// Mesh errors.
    pub fn stabilization_dissipation_of(
        &self,
        up: &[f64],
        acc: Option<&[f64]>,
        dt: Option<f64>,
    ) -> Result<f64, FluidError> {
        let kernel = VmsKernel {
            fluid: self.fluid,
            stab: self.stab,
            up,
            acc,
            mesh_velocity: self.mesh_velocity.as_deref(),
            dt,
            c_a: 0.0,
            c_u: 0.0,
            body_force: self.body_force,
            cut: self.immersed.as_ref().map(|i| &i.2),
            band: self.immersed.as_ref().and(self.band.as_ref()),
        };
        let [power] = self.element_sums(true, |ev| [kernel.stabilization_power(ev)])?;
        Ok(power)
    }

    /// Volume and mean pressure gradient (dyn/cm³) over the elements whose centre satisfies
    /// `inside`. Over a slab a < z < b of a straight pipe the divergence theorem makes
    /// −(mean ∂p/∂z)(b − a) the drop of the section-averaged pressure from a to b, free of the
    /// point-wise wiggles of the stabilized pressure.
    ///
    /// # Errors
    /// Mesh errors.
    pub fn mean_pressure_gradient(
        &self,
        inside: impl Fn([f64; 3]) -> bool,
    ) -> Result<(f64, [f64; 3]), FluidError> {
        let mut vol = 0.0;
        let mut g = [0.0; 3];
        let mut evs: Vec<Option<ElementEval>> = vec![None; self.mesh.patches().len()];
        for el in self.asm.elements() {
            let ev = evs[el.patch].get_or_insert_with(|| gauss_eval(&self.mesh, el.patch));
            let mut centre = *el;
            centre.lo = std::array::from_fn(|d| 0.5 * (el.lo[d] + el.hi[d]));
            centre.hi = centre.lo;
            ev.compute(&self.mesh, &centre)?;
            if !inside(ev.x(0)) {
                continue;
            }
            ev.compute(&self.mesh, el)?;
            for q in 0..ev.num_points() {
                let gp = ev.interpolate_gradient(q, &self.up, 4, 3);
                vol += ev.dx(q);
                for d in 0..3 {
                    g[d] += gp[d] * ev.dx(q);
                }
            }
        }
        Ok((vol, g.map(|v| v / vol)))
    }

    /// The basis row of the physical point `x`: the global control points and basis values of
    /// the element holding it (None outside the mesh).
    pub fn point_row(&mut self, x: [f64; 3]) -> Option<PointRow> {
        let locator = self
            .locator
            .get_or_insert_with(|| Locator::new(&self.mesh, LocateParams::default()));
        let Location::Inside { patch, xi } = locator.locate(x) else {
            return None;
        };
        self.row_at(patch, xi)
    }

    pub(super) fn row_at(&self, patch: usize, xi: [f64; 3]) -> Option<PointRow> {
        let ev = self.asm.point_eval(&self.mesh, patch, xi).ok()?;
        Some(PointRow {
            nodes: ev.nodes().to_vec(),
            values: ev.values(0).to_vec(),
        })
    }

    /// Velocity and pressure at the parametric point `xi` of patch `patch` (None outside its
    /// parameter domain): for points on the boundary, where locating a physical point is
    /// ambiguous.
    pub fn probe_parametric(&self, patch: usize, xi: [f64; 3]) -> Option<([f64; 3], f64)> {
        if patch >= self.mesh.patches().len() {
            return None;
        }
        let row = self.row_at(patch, xi)?;
        let u = std::array::from_fn(|c| row.interpolate(&self.up, 4, c));
        Some((u, row.interpolate(&self.up, 4, 3)))
    }

    /// Velocity and pressure at the physical point `x` (None outside the mesh).
    pub fn probe(&mut self, x: [f64; 3]) -> Option<([f64; 3], f64)> {
        let row = self.point_row(x)?;
        let u = std::array::from_fn(|c| row.interpolate(&self.up, 4, c));
        Some((u, row.interpolate(&self.up, 4, 3)))
    }
}

/// μ(∇u + ∇uᵀ)n at face point `q` for the coefficients `up` (4 per control point).
pub(super) fn viscous_traction(ev: &ElementEval, q: usize, up: &[f64], mu: f64) -> [f64; 3] {
    let n = ev.normal(q);
    let g: [[f64; 3]; 3] = std::array::from_fn(|c| ev.interpolate_gradient(q, up, 4, c));
    std::array::from_fn(|i| (0..3).map(|j| mu * (g[i][j] + g[j][i]) * n[j]).sum())
}
