//! The discrete artery wall: total-Lagrangian hyperelastic solid on multipatch NURBS, with
//! prestress, damping, follower pressure, constraints and generalized-α dynamics.
//!
//! # Weak form (paper eq. 3)
//! Find the displacement y ∈ [Vₕ]³ (one NURBS space per Cartesian component) such that for all
//! test functions w
//! ```text
//! ∫_Ω₀ w·ρ (ÿ + C_damp ẏ − b) dΩ + ∫_Ω₀ ∇_X w : F (S(C) + S₀) dΩ
//!     + Σ_faces ∫_Γₜ p w·n da − w·f_nodal = 0
//! ```
//! with F = I + ∇_X y, C = FᵀF, S of [`NeoHookean`], S₀ the prestress stored per quadrature
//! point, p a follower pressure on the current surface (n the outward normal of the solid, so
//! a positive lumen pressure pushes the wall out) and f_nodal consistent nodal forces given by a
//! caller (the fluid traction in coupled runs).
//!
//! # Linearization
//! With Bₐ the 6 × 3 matrix of δE (doubled shears) for a variation of node a,
//! `(Bₐ)_{IJ,k} = F_kI ∂_J Rₐ + F_kJ ∂_I Rₐ` (I ≠ J), `F_kI ∂_I Rₐ` (I = J):
//! ```text
//! f_int,a = Σ_q w_q Bₐᵀ Σ,                 Σ = S + S₀ (Voigt)
//! K_ab    = Σ_q w_q (Bₐᵀ ℂ B_b + (∇Rₐ·Σ ∇R_b) I)
//! ```
//! evaluated as two GEMMs per element over all quadrature points at once. The follower pressure
//! adds p Rₐ (∂(x,ξ × x,η)/∂y_b) ω — the only unsymmetric part of the tangent.
//!
//! # Time integration (generalized-α, [`timeint::second_order`])
//! Unknown y_{n+1}; a_{n+1} = (y_{n+1} − y_n − Δt v_n)/(βΔt²) − (1/(2β) − 1) a_n,
//! v_{n+1} = v_n + Δt((1 − γ) a_n + γ a_{n+1}); the residual is evaluated with inertia at
//! n+αm and everything else at n+αf, so the tangent is
//! αf K + (αm/(βΔt²) + αf γ C_damp/(βΔt)) M. The parameters are the coupled run's shared set
//! (the coupler sends them); Newton is the shared driver of [`iga::newton`].
//!
//! # Linear solves
//! The symmetric part (all but the follower pressure) is factored by sparse Cholesky with its
//! symbolic analysis kept for the whole run. The factor is reused across Newton iterations and
//! time steps as the preconditioner of GMRES on the current full tangent (solved to 1e-12, so
//! Newton stays consistent and converges quadratically); when GMRES needs more than 12
//! iterations the next solve refactors ([`iga::stale`], the policy the leaflets share). If the
//! symmetric part is not positive definite the full tangent goes to sparse LU.

use std::collections::{BTreeMap, HashMap};
use std::sync::Mutex;

use iga::IgaError;
use iga::assembly::{
    Assembler, Element, ElementEval, Kernel, Mode, SparseMatrix, apply_dirichlet, face_elements,
};
use iga::krylov::GmresParams;
use iga::multipatch::{Multipatch, PatchFace};
use iga::newton::{self, LineSearch, NewtonError, NonlinearSystem};
use iga::solve::{Cholesky, SparseLu};
use iga::stale::{StaleFactor, StaleParams};
use nalgebra::Vector3;
use timeint::GenAlpha;
use timeint::second_order::{Levels, Tangent};

use crate::ArteryError;
use crate::material::{NeoHookean, Sym, VOIGT, right_cauchy_green, sym_to_mat};

/// A constraint on named faces or on a coordinate plane.
#[derive(Clone, Debug, PartialEq)]
pub enum Constraint {
    /// Every component zero on the face.
    Clamped(String),
    /// The displacement on the face equals a given vector (dyn-free: cm).
    Displacement(String, [f64; 3]),
    /// The paper's end condition: the face (planar, normal to a coordinate axis) keeps its
    /// plane; it slides in it and deforms freely within it.
    Sliding(String),
    /// Control points on the plane x_axis = at keep that component: a symmetry plane, also the
    /// way to remove rigid modes a problem's symmetry allows.
    Symmetry {
        /// Coordinate axis (0, 1, 2).
        axis: usize,
        /// Position of the plane.
        at: f64,
    },
}

/// Loads at one solve (evaluated at n+αf in a dynamic step).
#[derive(Clone, Debug, Default)]
pub struct Loads {
    /// Follower pressure per named face, in dyn/cm² (positive pushes against the outward normal
    /// of the solid, into the wall).
    pub pressure: Vec<(String, f64)>,
    /// Consistent nodal forces (3 per control point), in dyn.
    pub nodal: Option<Vec<f64>>,
    /// Body force per unit mass, in cm/s².
    pub body: [f64; 3],
}

/// Parameters of the Newton iteration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonParams {
    /// Iterations allowed.
    pub max_iterations: usize,
    /// Converged when ‖R‖ ≤ rtol · max(‖R₀‖, ‖f_ext‖) + atol over the free dofs.
    pub rtol: f64,
    /// Absolute residual tolerance, in dyn.
    pub atol: f64,
    /// Also converged when an update ‖Δy‖ ≤ `dtol` ‖y‖ (the residual has reached its
    /// round-off floor).
    pub dtol: f64,
}

impl NewtonParams {
    /// The shared driver's parameters: these tolerances and the growth line search (a trial
    /// that inverts an element or grows the residual a thousandfold is halved).
    pub fn driver(&self) -> newton::NewtonParams {
        newton::NewtonParams {
            max_iterations: self.max_iterations,
            rtol: self.rtol,
            atol: self.atol,
            dtol: self.dtol,
            min_iterations: 0,
            floor: 0.0,
            line_search: LineSearch::Growth {
                factor: 1e3,
                max_halvings: 10,
            },
        }
    }
}

impl Default for NewtonParams {
    fn default() -> Self {
        Self {
            max_iterations: 25,
            rtol: 1e-9,
            atol: 0.0,
            dtol: 1e-13,
        }
    }
}

/// What a Newton solve did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NewtonInfo {
    /// Residual norms over the free dofs, one per iteration (before its update).
    pub residuals: Vec<f64>,
    /// GMRES iterations, summed.
    pub krylov_iterations: usize,
    /// Seconds in assembly and in linear solves.
    pub seconds: (f64, f64),
}

pub use timeint::second_order::{State, predict};

/// How a Newton solve treats time.
#[derive(Clone, Copy, Debug)]
enum Time<'a> {
    Static,
    Dynamic {
        prev: &'a State,
        dt: f64,
        alpha: GenAlpha,
    },
}

/// The wall's residual and tangent within one solve, for the Newton driver.
struct WallSystem<'w, 'a> {
    wall: &'w mut Wall,
    loads: &'a Loads,
    time: Time<'a>,
    free: Vec<bool>,
    has_p: bool,
    /// GMRES iterations, summed.
    krylov: usize,
    /// Seconds in assembly and in linear solves.
    seconds: (f64, f64),
}

impl<'w, 'a> WallSystem<'w, 'a> {
    fn new(wall: &'w mut Wall, loads: &'a Loads, time: Time<'a>) -> Self {
        let mut free = vec![true; wall.num_dofs()];
        for &d in &wall.fixed {
            free[d] = false;
        }
        Self {
            wall,
            loads,
            time,
            free,
            has_p: false,
            krylov: 0,
            seconds: (0.0, 0.0),
        }
    }
}

impl NonlinearSystem for WallSystem<'_, '_> {
    type Error = ArteryError;

    fn residual_len(&self) -> usize {
        self.wall.num_dofs()
    }

    /// R(y) and the tangents; R is zero on the constrained dofs; returns ‖f_ext‖.
    fn residual(&mut self, u: &[f64], r: &mut [f64], _: bool) -> Result<f64, ArteryError> {
        let t0 = std::time::Instant::now();
        let (fext_norm, has_p) = self.wall.residual_tangent(u, self.loads, self.time, r)?;
        self.has_p = has_p;
        for &d in &self.wall.fixed {
            r[d] = 0.0;
        }
        self.seconds.0 += t0.elapsed().as_secs_f64();
        Ok(fext_norm)
    }

    /// (αf K) Δy = −R on the free dofs.
    fn correction(&mut self, r: &[f64], du: &mut [f64]) -> Result<(), ArteryError> {
        let t1 = std::time::Instant::now();
        let w = &mut *self.wall;
        let mut rhs: Vec<f64> = r.iter().map(|x| -x).collect();
        let zeros = vec![0.0; w.fixed.len()];
        apply_dirichlet(&mut w.k, &mut rhs, &w.fixed, &zeros);
        zero_rows_cols(&mut w.kp, &self.free);
        for ((f, k), p) in w
            .full
            .values_mut()
            .iter_mut()
            .zip(w.k.values())
            .zip(w.kp.values())
        {
            *f = k + p;
        }
        du.iter_mut().for_each(|x| *x = 0.0);
        self.krylov += w.linear_solve(&rhs, du, self.has_p)?;
        self.seconds.1 += t1.elapsed().as_secs_f64();
        Ok(())
    }

    fn recoverable(&self, e: &ArteryError) -> bool {
        matches!(e, ArteryError::Inverted { .. })
    }
}

/// The wall: mesh, material, constraints, prestress and the reused linear-algebra structures.
pub struct Wall {
    mesh: Multipatch,
    asm: Assembler,
    material: NeoHookean,
    rho: f64,
    c_damp: f64,
    elem_of: HashMap<(usize, [usize; 3]), usize>,
    qp_offset: Vec<usize>,
    s0: Vec<Sym>,
    fixed: Vec<usize>,
    fixed_value: Vec<f64>,
    faces: BTreeMap<String, Vec<(PatchFace, Element)>>,
    k: SparseMatrix,
    kp: SparseMatrix,
    /// k + kp after the constraints: the full tangent GMRES and LU see.
    full: SparseMatrix,
    /// Cholesky of the symmetric part, kept and used as GMRES's preconditioner
    /// ([`iga::stale`]).
    chol: StaleFactor<Cholesky>,
    /// LU of the full tangent, once the symmetric part was found indefinite.
    lu: Option<SparseLu>,
    mode: Mode,
}

/// The stale-factor policy of the wall: GMRES(40) to 1e-12 (80 iterations at most) on the full
/// tangent, the factor refreshed after a solve that took more than 12 iterations.
const STALE: StaleParams = StaleParams {
    gmres: GmresParams {
        restart: 40,
        rtol: 1e-12,
        atol: 0.0,
        max_iter: 80,
    },
    refactor_after: 12,
};

impl Wall {
    /// A wall on `mesh` (reference configuration) of density `rho` (g/cm³) and mass-proportional
    /// damping `c_damp` (s⁻¹), with the given constraints.
    ///
    /// # Errors
    /// [`ArteryError::Parameter`] for a negative density or damping, an unknown face, or a
    /// sliding face that is not planar and normal to a coordinate axis; spline errors.
    pub fn new(
        mesh: Multipatch,
        material: NeoHookean,
        rho: f64,
        c_damp: f64,
        constraints: &[Constraint],
    ) -> Result<Self, ArteryError> {
        if !(rho.is_finite() && rho > 0.0) {
            return Err(ArteryError::param(
                "density",
                format!("must be positive, got {rho}"),
            ));
        }
        if !(c_damp.is_finite() && c_damp >= 0.0) {
            return Err(ArteryError::param(
                "damping",
                format!("must be non-negative, got {c_damp}"),
            ));
        }
        let asm = Assembler::new(&mesh, 3);
        let mut elem_of = HashMap::new();
        let mut qp_offset = Vec::with_capacity(asm.elements().len() + 1);
        let mut nq = 0;
        for (e, el) in asm.elements().iter().enumerate() {
            elem_of.insert((el.patch, el.span), e);
            qp_offset.push(nq);
            let p = &mesh.patches()[el.patch];
            nq += (0..3).map(|d| p.knots()[d].degree() + 1).product::<usize>();
        }
        qp_offset.push(nq);
        let (k, kp, full) = (asm.matrix(), asm.matrix(), asm.matrix());
        let mut wall = Self {
            mesh,
            asm,
            material,
            rho,
            c_damp,
            elem_of,
            qp_offset,
            s0: vec![[0.0; 6]; nq],
            fixed: Vec::new(),
            fixed_value: Vec::new(),
            faces: BTreeMap::new(),
            k,
            kp,
            full,
            chol: StaleFactor::new(STALE),
            lu: None,
            mode: Mode::Parallel,
        };
        wall.set_constraints(constraints)?;
        Ok(wall)
    }

    /// Replaces the constraints.
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn set_constraints(&mut self, constraints: &[Constraint]) -> Result<(), ArteryError> {
        let mut fixed: BTreeMap<usize, f64> = BTreeMap::new();
        let (pts, _) = self.mesh.global_points();
        for c in constraints {
            match c {
                Constraint::Clamped(face) | Constraint::Displacement(face, _) => {
                    let value = match c {
                        Constraint::Displacement(_, v) => *v,
                        _ => [0.0; 3],
                    };
                    for g in self.face_nodes(face)? {
                        for (k, v) in value.iter().enumerate() {
                            fixed.insert(3 * g + k, *v);
                        }
                    }
                }
                Constraint::Sliding(face) => {
                    let axis = self.face_axis(face)?;
                    for g in self.face_nodes(face)? {
                        fixed.insert(3 * g + axis, 0.0);
                    }
                }
                Constraint::Symmetry { axis, at } => {
                    if *axis > 2 {
                        return Err(ArteryError::param(
                            "symmetry.axis",
                            format!("must be 0, 1 or 2, got {axis}"),
                        ));
                    }
                    let scale = pts
                        .iter()
                        .map(|p| p[0].abs().max(p[1].abs()).max(p[2].abs()))
                        .fold(0.0, f64::max);
                    let mut any = false;
                    for (g, p) in pts.iter().enumerate() {
                        if (p[*axis] - at).abs() <= 1e-10 * scale {
                            fixed.insert(3 * g + axis, 0.0);
                            any = true;
                        }
                    }
                    if !any {
                        return Err(ArteryError::param(
                            "symmetry",
                            format!("no control point lies on the plane x{axis} = {at}"),
                        ));
                    }
                }
            }
        }
        self.fixed = fixed.keys().copied().collect();
        self.fixed_value = fixed.values().copied().collect();
        Ok(())
    }

    fn face_nodes(&self, face: &str) -> Result<Vec<usize>, ArteryError> {
        self.mesh
            .boundary_nodes(face)
            .map_err(|_| self.unknown_face(face))
    }

    fn unknown_face(&self, face: &str) -> ArteryError {
        let names: Vec<&str> = self.mesh.boundaries().keys().map(String::as_str).collect();
        ArteryError::param(
            "face",
            format!(
                "no boundary named `{face}` on the wall mesh (it has {})",
                names.join(", ")
            ),
        )
    }

    /// The coordinate axis a planar face is normal to.
    fn face_axis(&mut self, face: &str) -> Result<usize, ArteryError> {
        let fe = self.face_elements(face)?;
        let mut axis = None;
        for (pf, el) in fe {
            let mut ev = ElementEval::new(&self.mesh, pf.patch, [3; 3]);
            ev.compute_face(&self.mesh, &el, pf.face)?;
            for q in 0..ev.num_points() {
                if ev.dx(q) == 0.0 {
                    continue;
                }
                let n = ev.normal(q);
                let k = (0..3)
                    .max_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
                    .expect("three");
                if (n[k].abs() - 1.0).abs() > 1e-10 || axis.is_some_and(|a| a != k) {
                    return Err(ArteryError::param(
                        "sliding",
                        format!(
                            "face `{face}` must be planar and normal to a coordinate axis \
                             (normal {n:?} at {:?})",
                            ev.x(q)
                        ),
                    ));
                }
                axis = Some(k);
            }
        }
        axis.ok_or_else(|| self.unknown_face(face))
    }

    fn face_elements(&mut self, face: &str) -> Result<Vec<(PatchFace, Element)>, ArteryError> {
        if !self.faces.contains_key(face) {
            let pfs = self
                .mesh
                .boundary(face)
                .map_err(|_| self.unknown_face(face))?
                .to_vec();
            self.faces
                .insert(face.to_string(), face_elements(&self.mesh, &pfs));
        }
        Ok(self.faces[face].clone())
    }

    /// The reference mesh.
    pub fn mesh(&self) -> &Multipatch {
        &self.mesh
    }

    /// Unknowns (3 per control point).
    pub fn num_dofs(&self) -> usize {
        self.asm.num_dofs()
    }

    /// Number of elements.
    pub fn num_elements(&self) -> usize {
        self.asm.elements().len()
    }

    /// The material.
    pub fn material(&self) -> NeoHookean {
        self.material
    }

    /// Serial or parallel assembly.
    pub fn set_mode(&mut self, mode: Mode) {
        self.mode = mode;
    }

    /// The prestress S₀ per quadrature point (elements in assembly order, Gauss points
    /// u-fastest).
    pub fn prestress(&self) -> &[Sym] {
        &self.s0
    }

    /// Replaces the prestress.
    ///
    /// # Errors
    /// [`ArteryError::Parameter`] if the length differs from the number of quadrature points.
    pub fn set_prestress(&mut self, s0: Vec<Sym>) -> Result<(), ArteryError> {
        if s0.len() != self.s0.len() {
            return Err(ArteryError::param(
                "prestress",
                format!(
                    "{} quadrature points given, the wall has {}",
                    s0.len(),
                    self.s0.len()
                ),
            ));
        }
        self.s0 = s0;
        Ok(())
    }

    /// Number of quadrature points (the length of the prestress).
    pub fn num_points(&self) -> usize {
        self.s0.len()
    }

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

    fn eval_for(&self, patch: usize) -> ElementEval {
        let p = &self.mesh.patches()[patch];
        let deg: [usize; 3] = std::array::from_fn(|d| p.knots()[d].degree());
        ElementEval::new(&self.mesh, patch, deg.map(|d| d + 1))
    }

    /// Static equilibrium under `loads`: Newton from the displacement in `u`, whose
    /// constrained entries are first set to their prescribed values.
    ///
    /// # Errors
    /// [`ArteryError::Newton`] with the residual history; [`ArteryError::Inverted`]; linear
    /// solver failures.
    pub fn solve_static(
        &mut self,
        u: &mut [f64],
        loads: &Loads,
        params: &NewtonParams,
    ) -> Result<NewtonInfo, ArteryError> {
        self.newton(u, loads, params, Time::Static)
    }

    /// One Newton iteration of a generalized-α step (assembly, linear solve, update of
    /// `next.u`), whether or not it converges: for profiling.
    ///
    /// # Errors
    /// Element and linear-solver errors.
    pub fn step_iteration(
        &mut self,
        prev: &State,
        next: &mut State,
        dt: f64,
        alpha: GenAlpha,
        loads: &Loads,
    ) -> Result<NewtonInfo, ArteryError> {
        self.impose(&mut next.u);
        let mut sys = WallSystem::new(self, loads, Time::Dynamic { prev, dt, alpha });
        let mut r = vec![0.0; sys.residual_len()];
        let mut du = vec![0.0; r.len()];
        sys.residual(&next.u, &mut r, true)?;
        sys.correction(&r, &mut du)?;
        for (x, d) in next.u.iter_mut().zip(&du) {
            *x += d;
        }
        Ok(NewtonInfo {
            residuals: vec![sys.norm(&r)],
            krylov_iterations: sys.krylov,
            seconds: sys.seconds,
        })
    }

    /// One generalized-α step from `prev` to `next` (its `u` holds the initial guess, e.g.
    /// [`predict`]); `loads` act at n+αf. On success `next.v` and `next.a` are updated.
    ///
    /// # Errors
    /// As [`solve_static`](Self::solve_static).
    pub fn step(
        &mut self,
        prev: &State,
        next: &mut State,
        dt: f64,
        alpha: GenAlpha,
        loads: &Loads,
        params: &NewtonParams,
    ) -> Result<NewtonInfo, ArteryError> {
        let info = self.newton(
            &mut next.u,
            loads,
            params,
            Time::Dynamic { prev, dt, alpha },
        )?;
        next.complete_step(prev, dt, alpha);
        Ok(info)
    }

    /// Sets the constrained entries of `u` to their prescribed values.
    fn impose(&self, u: &mut [f64]) {
        assert_eq!(u.len(), self.num_dofs(), "displacement length");
        for (&d, &v) in self.fixed.iter().zip(&self.fixed_value) {
            u[d] = v;
        }
    }

    /// The shared Newton driver ([`iga::newton`]) on the wall's residual.
    fn newton(
        &mut self,
        u: &mut [f64],
        loads: &Loads,
        params: &NewtonParams,
        time: Time<'_>,
    ) -> Result<NewtonInfo, ArteryError> {
        self.impose(u);
        let mut sys = WallSystem::new(self, loads, time);
        let result = newton::solve(&mut sys, u, &params.driver());
        let (krylov_iterations, seconds) = (sys.krylov, sys.seconds);
        match result {
            Ok(info) => Ok(NewtonInfo {
                residuals: info.residuals,
                krylov_iterations,
                seconds,
            }),
            Err(NewtonError::NoConvergence {
                iterations,
                residuals,
                detail,
            }) => Err(ArteryError::Newton {
                iterations,
                residuals,
                detail,
            }),
            Err(NewtonError::System(e)) => Err(e),
        }
    }

    /// Solves the full tangent (`self.full`) x = b: GMRES preconditioned by the kept Cholesky
    /// factor of the symmetric part `k` (directly when fresh and `k` is the whole tangent,
    /// `!has_p`); the LU of the full tangent once `k` was found indefinite. Returns GMRES's
    /// iterations.
    fn linear_solve(
        &mut self,
        b: &[f64],
        x: &mut [f64],
        has_p: bool,
    ) -> Result<usize, ArteryError> {
        if self.lu.is_none() {
            match self.chol.solve(&self.full, &self.k, !has_p, b, x) {
                Ok(info) => return Ok(info.iterations),
                Err(IgaError::Factorization { .. }) => {}
                Err(e) => return Err(e.into()),
            }
        }
        // Indefinite symmetric part (or a previous fallback): LU of the full tangent.
        match &mut self.lu {
            Some(lu) => lu.factor(&self.full)?,
            None => self.lu = Some(SparseLu::new(&self.full)?),
        }
        x.copy_from_slice(b);
        self.lu.as_ref().expect("factored").solve_in_place(x);
        iga::clear_upper_simd_state();
        Ok(0)
    }

    /// Residual R (into `r`) and the tangents (into `self.k`, `self.kp`) at the iterate `u`
    /// (= y_{n+1}); returns ‖f_ext‖ and whether pressure loads act.
    fn residual_tangent(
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
    fn pressure_load(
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

    /// A displacement field `u` at the parametric point `xi` of `patch`: reference position,
    /// displacement and deformation gradient.
    ///
    /// # Errors
    /// Spline errors.
    pub fn evaluate(
        &self,
        u: &[f64],
        patch: usize,
        xi: [f64; 3],
    ) -> Result<PointEval, ArteryError> {
        let ev = self.eval_at(patch, xi)?;
        let mut d = [0.0; 3];
        for (r, &node) in ev.values(0).iter().zip(ev.nodes()) {
            for c in 0..3 {
                d[c] += r * u[3 * node + c];
            }
        }
        Ok(PointEval {
            x: ev.x(0),
            displacement: d,
            f: deformation_gradient(&ev, 0, u),
        })
    }

    /// Basis and geometry at the single parametric point `xi` of `patch`.
    fn eval_at(&self, patch: usize, xi: [f64; 3]) -> Result<ElementEval, ArteryError> {
        Ok(self.asm.point_eval(&self.mesh, patch, xi)?)
    }
}

/// Reference points inside the wall (the leaflet attachment, eq. 12), located once: the wall
/// displacement there is y(X_k) = Σₐ Rₐ(ξ_k) yₐ, and a penalty reaction F_k at X_k enters the
/// wall as the consistent nodal forces fₐ = Rₐ(ξ_k) F_k (so Σₐ fₐ·yₐ = F_k·y(X_k)).
#[derive(Clone, Debug, PartialEq)]
pub struct Attachment {
    /// Per point: (global control points, basis values).
    rows: Vec<(Vec<usize>, Vec<f64>)>,
}

impl Attachment {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// True without points.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The displacement `u` at the points into `out` (3 per point).
    pub fn displacement(&self, u: &[f64], out: &mut [f64]) {
        for (k, (nodes, vals)) in self.rows.iter().enumerate() {
            for c in 0..3 {
                out[3 * k + c] = nodes.iter().zip(vals).map(|(&g, r)| r * u[3 * g + c]).sum();
            }
        }
    }

    /// Adds the nodal forces of point forces `f` (3 per point, dyn) to `nodal`.
    pub fn add_forces(&self, f: &[f64], nodal: &mut [f64]) {
        for (k, (nodes, vals)) in self.rows.iter().enumerate() {
            for (&g, r) in nodes.iter().zip(vals) {
                for c in 0..3 {
                    nodal[3 * g + c] += r * f[3 * k + c];
                }
            }
        }
    }
}

impl Wall {
    /// Locates reference points in the wall (once, in the reference configuration).
    ///
    /// # Errors
    /// [`ArteryError::Parameter`] naming the first point outside the wall.
    pub fn attach(&self, points: &[[f64; 3]]) -> Result<Attachment, ArteryError> {
        let loc = iga::locate::Locator::new(&self.mesh, iga::locate::LocateParams::default());
        let mut rows = Vec::with_capacity(points.len());
        for (k, x) in points.iter().enumerate() {
            match loc.locate(*x) {
                iga::locate::Location::Inside { patch, xi } => {
                    let ev = self.eval_at(patch, xi)?;
                    rows.push((ev.nodes().to_vec(), ev.values(0).to_vec()));
                }
                iga::locate::Location::Outside => {
                    return Err(ArteryError::param(
                        &format!("attachment[{k}]"),
                        format!("the point {x:?} lies outside the wall"),
                    ));
                }
            }
        }
        Ok(Attachment { rows })
    }
}

/// A displacement field at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointEval {
    /// Reference position, cm.
    pub x: [f64; 3],
    /// Displacement, cm.
    pub displacement: [f64; 3],
    /// Deformation gradient F = I + ∇_X y.
    pub f: [[f64; 3]; 3],
}

/// F = I + ∇_X y at quadrature point q.
fn deformation_gradient(ev: &ElementEval, q: usize, u: &[f64]) -> [[f64; 3]; 3] {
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

fn zero_rows_cols(m: &mut SparseMatrix, free: &[bool]) {
    let pattern = m.pattern().clone();
    let (cp, ri) = (pattern.col_ptr(), pattern.row_idx());
    let vals = m.values_mut();
    for j in 0..free.len() {
        for k in cp[j]..cp[j + 1] {
            if !free[j] || !free[ri[k]] {
                vals[k] = 0.0;
            }
        }
    }
}

/// The element kernel of the internal force, inertia and damping (see the module docs).
struct Internal<'a> {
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
type Buffers = [Vec<f64>; 9];

thread_local! {
    static BUF: std::cell::RefCell<Buffers> = std::cell::RefCell::new(Default::default());
}

fn gemm_tn(out: &mut [f64], a: &[f64], b: &[f64], k: usize, m: usize, n: usize) {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn tube() -> Multipatch {
        iga::multipatch::ring_tube(1.0, 1.3, 0.6)
            .refined_with(|_| ([2, 2, 2], [1, 2, 1]))
            .unwrap()
    }

    /// Points on faces, edges and corners that sit on knots of an 8 × 8 × 1 quadratic patch
    /// (the outer face at an interior knot, [1, 0.5, 0.5], among them) evaluate to the
    /// geometry's own point, and a displacement linear in x to its exact value there; so do
    /// attachment points located on such a face.
    #[test]
    fn evaluation_on_knots_is_the_geometrys() {
        let mesh = iga::multipatch::ring_tube_mesh(1.0, 1.5, 1.0, 8, 8, 1);
        let mat = NeoHookean::from_young_poisson(1e7, 0.45).unwrap();
        let wall = Wall::new(mesh, mat, 1.0, 0.0, &[]).unwrap();
        let lin = |x: [f64; 3]| {
            [
                0.1 + 0.2 * x[0] - 0.3 * x[2],
                0.05 * x[1],
                -0.4 + 0.01 * x[0],
            ]
        };
        let (ctrl, _) = wall.mesh().global_points();
        let u: Vec<f64> = ctrl.iter().flat_map(|p| lin(*p)).collect();
        let vol = &wall.mesh().patches()[0];
        let mut ws = vol.workspace();
        let mut worst = 0.0f64;
        let mut xs = Vec::new();
        for xi in [
            [1.0, 0.5, 0.5],
            [1.0, 0.5, 1.0],
            [0.0, 0.25, 0.0],
            [0.5, 0.375, 1.0],
            [1.0, 1.0, 1.0],
            [0.625, 0.5, 0.5],
        ] {
            let pe = wall.evaluate(&u, 0, xi).unwrap();
            let (x, _) = vol.eval(xi, &mut ws);
            let want = lin(x);
            for c in 0..3 {
                worst = worst
                    .max((pe.x[c] - x[c]).abs())
                    .max((pe.displacement[c] - want[c]).abs());
            }
            xs.push(x);
        }
        assert!(worst < 1e-12, "{worst:e}");
        let att = wall.attach(&xs).unwrap();
        let mut d = vec![0.0; 3 * xs.len()];
        att.displacement(&u, &mut d);
        for (k, x) in xs.iter().enumerate() {
            let want = lin(*x);
            for c in 0..3 {
                assert!((d[3 * k + c] - want[c]).abs() < 1e-9, "point {k}: {d:?}");
            }
        }
    }

    /// K δ against central differences of the residual, with prestress, follower pressure,
    /// nodal forces and inertia (dynamic step) at a random deformed state.
    #[test]
    fn tangent_matches_finite_differences_of_the_residual() {
        let mat = NeoHookean::from_young_poisson(1e7, 0.45).unwrap();
        let mut wall = Wall::new(tube(), mat, 1.0, 1e4, &[]).unwrap();
        let n = wall.num_dofs();
        let mut seed = 12345u64;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let u: Vec<f64> = (0..n).map(|_| 0.05 * rnd()).collect();
        let dir: Vec<f64> = (0..n).map(|_| rnd()).collect();
        let s0: Vec<Sym> = (0..wall.num_points())
            .map(|_| std::array::from_fn(|_| 1e5 * rnd()))
            .collect();
        wall.set_prestress(s0).unwrap();
        let loads = Loads {
            pressure: vec![("inner".into(), 1.3e5), ("outlet".into(), -4e4)],
            nodal: Some((0..n).map(|_| rnd()).collect()),
            body: [0.0, 0.0, -981.0],
        };
        let prev = State {
            u: (0..n).map(|_| 0.02 * rnd()).collect(),
            v: (0..n).map(|_| rnd()).collect(),
            a: (0..n).map(|_| 100.0 * rnd()).collect(),
        };
        let alpha = GenAlpha::from_rho_inf(0.5);
        for time in [
            Time::Static,
            Time::Dynamic {
                prev: &prev,
                dt: 1e-3,
                alpha,
            },
        ] {
            let mut r = vec![0.0; n];
            wall.residual_tangent(&u, &loads, time, &mut r).unwrap();
            let mut kd = vec![0.0; n];
            let mut kpd = vec![0.0; n];
            wall.k.mul_vec(&dir, &mut kd);
            wall.kp.mul_vec(&dir, &mut kpd);
            kd.iter_mut().zip(&kpd).for_each(|(a, b)| *a += b);
            let h = 1e-6;
            let up: Vec<f64> = u.iter().zip(&dir).map(|(a, b)| a + h * b).collect();
            let um: Vec<f64> = u.iter().zip(&dir).map(|(a, b)| a - h * b).collect();
            let (mut rp, mut rm) = (vec![0.0; n], vec![0.0; n]);
            wall.residual_tangent(&up, &loads, time, &mut rp).unwrap();
            wall.residual_tangent(&um, &loads, time, &mut rm).unwrap();
            let fd: Vec<f64> = rp
                .iter()
                .zip(&rm)
                .map(|(a, b)| (a - b) / (2.0 * h))
                .collect();
            let norm = kd.iter().map(|x| x * x).sum::<f64>().sqrt();
            let err = kd
                .iter()
                .zip(&fd)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
                .sqrt();
            assert!(
                err < 1e-6 * norm,
                "{time:?}: |Kδ − FD| / |Kδ| = {:.3e}",
                err / norm
            );
        }
    }

    #[test]
    fn parallel_assembly_equals_serial() {
        let mat = NeoHookean::from_young_poisson(1e7, 0.45).unwrap();
        let mut wall = Wall::new(tube(), mat, 1.0, 0.0, &[]).unwrap();
        let n = wall.num_dofs();
        let u: Vec<f64> = (0..n).map(|i| 1e-3 * ((i * 7919) % 101) as f64).collect();
        let loads = Loads::default();
        let mut r1 = vec![0.0; n];
        wall.residual_tangent(&u, &loads, Time::Static, &mut r1)
            .unwrap();
        let k1 = wall.k.values().to_vec();
        wall.set_mode(Mode::Serial);
        let mut r2 = vec![0.0; n];
        wall.residual_tangent(&u, &loads, Time::Static, &mut r2)
            .unwrap();
        let scale = k1.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let dk = k1
            .iter()
            .zip(wall.k.values())
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(dk <= 1e-13 * scale, "{dk:e}");
    }

    /// Interpolation at attachment points reproduces a linear field; point forces give nodal
    /// forces of the same resultant and the same work; an outside point is named.
    #[test]
    fn attachment_points_interpolate_and_spread_forces_consistently() {
        let mat = NeoHookean::from_young_poisson(1e7, 0.45).unwrap();
        let wall = Wall::new(tube(), mat, 1.0, 0.0, &[]).unwrap();
        let pts = [[1.1, 0.2, 0.3], [-0.3, 1.2, 0.1], [0.0, -1.25, 0.55]];
        let att = wall.attach(&pts).unwrap();
        assert_eq!(att.len(), 3);
        let (ctrl, _) = wall.mesh().global_points();
        let lin = |x: [f64; 3]| {
            [
                0.1 + 0.2 * x[0] - 0.3 * x[2],
                0.05 * x[1],
                -0.4 + x[0] * 0.01,
            ]
        };
        let u: Vec<f64> = ctrl.iter().flat_map(|p| lin(*p)).collect();
        let mut d = vec![0.0; 9];
        att.displacement(&u, &mut d);
        for (k, p) in pts.iter().enumerate() {
            let e = lin(*p);
            for c in 0..3 {
                assert!(
                    (d[3 * k + c] - e[c]).abs() < 1e-12,
                    "point {k}: {:?} vs {e:?}",
                    &d[3 * k..3 * k + 3]
                );
            }
        }
        let f = [1.0, -2.0, 3.0, 0.5, 0.25, -1.0, 2.0, 0.0, 1.0];
        let mut nodal = vec![0.0; wall.num_dofs()];
        att.add_forces(&f, &mut nodal);
        for c in 0..3 {
            let total: f64 = nodal.iter().skip(c).step_by(3).sum();
            let expect = f[c] + f[3 + c] + f[6 + c];
            assert!(
                (total - expect).abs() < 1e-12,
                "resultant {c}: {total} vs {expect}"
            );
        }
        let work_nodal: f64 = nodal.iter().zip(&u).map(|(a, b)| a * b).sum();
        let work_points: f64 = f.iter().zip(&d).map(|(a, b)| a * b).sum();
        assert!((work_nodal - work_points).abs() < 1e-12);
        let err = wall
            .attach(&[[1.1, 0.0, 0.3], [2.0, 0.0, 0.3]])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("attachment[1]") && err.contains("outside"),
            "{err}"
        );
    }

    #[test]
    fn an_inverted_element_is_named() {
        let mat = NeoHookean::from_young_poisson(1e7, 0.45).unwrap();
        let mut wall = Wall::new(tube(), mat, 1.0, 0.0, &[]).unwrap();
        let (pts, _) = wall.mesh().global_points();
        // Mirror the mesh through the axis plane x = 0: every element inverts.
        let mut u = vec![0.0; wall.num_dofs()];
        for (g, p) in pts.iter().enumerate() {
            u[3 * g] = -2.0 * p[0];
        }
        let mut r = vec![0.0; u.len()];
        let err = wall
            .residual_tangent(&u, &Loads::default(), Time::Static, &mut r)
            .unwrap_err()
            .to_string();
        assert!(err.contains("inverted element: patch"), "{err}");
    }
}
