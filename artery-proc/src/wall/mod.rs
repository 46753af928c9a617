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

mod kernel;
mod points;
mod solve;
#[cfg(test)]
mod tests;

use kernel::deformation_gradient;
pub use points::{Attachment, PointEval};
use solve::STALE;
pub use solve::{NewtonInfo, NewtonParams};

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
    /// The in-plane rigid motions a sliding face leaves (two translations and the rotation
    /// about its normal) removed by a statically determinate support: the face's control
    /// point farthest from its centroid keeps both in-plane components, the one farthest from
    /// that keeps the in-plane component most nearly normal to the line between them. With
    /// sliding ends this makes the static problem of the prestress well posed; the supports'
    /// reactions balance only the small net lateral load.
    Pinned(String),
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

impl Wall {
    /// Forgets the kept (stale) Cholesky factor: the next solve factors afresh. A
    /// checkpoint calls it, so that a run resumed there and one that went on solve alike.
    pub fn drop_caches(&mut self) {
        self.chol.forget();
    }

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
        // The reference mesh (total Lagrangian): evaluated once per run.
        asm.keep_evaluations(512 << 20);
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
                Constraint::Pinned(face) => {
                    let axis = self.face_axis(face)?;
                    let nodes = self.face_nodes(face)?;
                    let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
                    let inplane =
                        |g: usize, c: [f64; 2]| (pts[g][a1] - c[0]).hypot(pts[g][a2] - c[1]);
                    let k = nodes.len().max(1) as f64;
                    let centroid = [
                        nodes.iter().map(|&g| pts[g][a1]).sum::<f64>() / k,
                        nodes.iter().map(|&g| pts[g][a2]).sum::<f64>() / k,
                    ];
                    let farthest = |c: [f64; 2]| {
                        nodes
                            .iter()
                            .copied()
                            .max_by(|&x, &y| inplane(x, c).total_cmp(&inplane(y, c)))
                    };
                    let (Some(a), Some(b)) = (
                        farthest(centroid),
                        farthest(centroid).and_then(|a| farthest([pts[a][a1], pts[a][a2]])),
                    ) else {
                        return Err(ArteryError::param(
                            "pinned",
                            format!("face `{face}` has no control points"),
                        ));
                    };
                    let d = [pts[b][a1] - pts[a][a1], pts[b][a2] - pts[a][a2]];
                    fixed.insert(3 * a + a1, 0.0);
                    fixed.insert(3 * a + a2, 0.0);
                    // The rotation about the normal moves b along (−d₂, d₁).
                    let c = if d[1].abs() >= d[0].abs() { a1 } else { a2 };
                    fixed.insert(3 * b + c, 0.0);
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
}
