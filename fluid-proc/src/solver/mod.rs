//! The discrete fluid: the VMS kernel of [`crate::vms`] on a multipatch lumen mesh with its
//! boundary conditions, Newton's method, steady solves and generalized-α steps, and the
//! quantities users read off (flow rates, pressures and velocities at points).
//!
//! ## Boundary conditions
//! - Velocity on named faces, strongly: the L²-projected boundary data fix the velocity
//!   components of the face's control points (no-slip is zero). Later calls override earlier
//!   ones on shared control points, so give the walls last.
//! - Traction −p n on named faces (the natural condition of the weak form: the residual gains
//!   ∫_Γ N_A p n_i dΓ). The pressure is a given p, a resistance p = p₀ + R Q, or a three-element
//!   Windkessel ([`Rcr`]), with Q = ∫ u·n the face's outward flow rate at the level solved for.
//!   Q is *implicit* in Newton: the tangent gains (dp/dQ) c cᵀ, c_(A,i) = ∫ N_A n_i dΓ, which
//!   couples every control point of the face; it is kept beside the sparse matrix as a rank-one
//!   term, inside the GMRES operator and by the Woodbury identity with LU, so the pattern stays
//!   that of the volume and Newton stays quadratic (a lagged Q diverges in steady solves as soon
//!   as R exceeds the pipe's own resistance).
//! - Backflow stabilization on traction faces (Esmaily-Moghadam et al. 2011, as in the paper):
//!   −γ ρ ∫_Γ w·u {c·n}₋ dΓ with {a}₋ = (a − |a|)/2 enters the weak form, i.e. the residual
//!   gains −γ ρ ∫ N_A u_i {c·n}₋; it acts only where the flow enters through the face.
//!
//! ## Time integration
//! Generalized-α for first-order systems (Jansen, Whiting & Hulbert 2000) with the coupler's
//! (αm, αf, γ): u_{n+1} = u_n + Δt((1 − γ) u̇_n + γ u̇_{n+1}), the residual at u_{n+αf},
//! u̇_{n+αm}, p_{n+1}. The Newton unknowns are u_{n+1} and p_{n+1}, so that
//! ∂u̇_{n+αm}/∂u_{n+1} = αm/(γΔt) and ∂u_{n+αf}/∂u_{n+1} = αf; velocity data are imposed on
//! u_{n+1} directly. The predictor keeps the velocity (u_{n+1} = u_n).

use std::collections::HashSet;
use std::time::Instant;

use iga::IgaError;
use iga::assembly::{
    Assembler, Element, ElementEval, Mode, SparseMatrix, apply_dirichlet, face_elements,
    project_boundary,
};
use iga::krylov::{BlockCsr, BlockIlu0, Gmres, GmresParams, LinearOperator};
use iga::locate::{LocateParams, Location, Locator};
use iga::multipatch::{Multipatch, PatchFace};
use iga::newton::{self, LineSearch, NewtonError, NonlinearSystem};
use iga::solve::SparseLu;

use timeint::GenAlpha;
use timeint::first_order;

use crate::FluidError;
use crate::vms::{Fluid, Stabilization, VmsKernel};

mod immersed;
mod linear;
mod outlets;
mod quantities;
mod stepping;
#[cfg(test)]
mod tests;

pub use immersed::Immersed;
use linear::Factor;
pub use linear::{DIRECT_FALLBACK_DOFS, LinearSolver};
pub use outlets::{Outlet, Rcr};
pub use quantities::FastestPoint;
pub use stepping::{NewtonInfo, NewtonParams};

/// A saved state of the fluid ([`FluidSolver::save`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FluidState {
    /// Velocity and pressure coefficients.
    pub up: Vec<f64>,
    /// Their time derivatives.
    pub acc: Vec<f64>,
    /// P_c of each traction face (0 unless a Windkessel).
    pub windkessel: Vec<f64>,
}

/// The immersed surface, the basis rows of its points, the elements it cuts and its points
/// grouped by element (so that each element's terms are summed before one scatter).
type ImmersedState = (
    Immersed,
    Vec<Option<PointRow>>,
    HashSet<(usize, [usize; 3])>,
    Vec<Vec<usize>>,
);

/// Basis functions of a point: global control points and values.
#[derive(Clone, Debug, PartialEq)]
pub struct PointRow {
    /// Global control points.
    pub nodes: Vec<usize>,
    /// Basis values.
    pub values: Vec<f64>,
}

impl PointRow {
    /// Σₐ Rₐ `c[nodes[a]·nc + comp]`.
    pub fn interpolate(&self, c: &[f64], nc: usize, comp: usize) -> f64 {
        self.nodes
            .iter()
            .zip(&self.values)
            .map(|(&g, r)| r * c[g * nc + comp])
            .sum()
    }
}

/// A face carrying a traction −p n.
#[derive(Clone, Debug)]
struct TractionFace {
    name: String,
    faces: Vec<(PatchFace, Element)>,
    outlet: Outlet,
    backflow: f64,
}

/// The fluid on its mesh: state, boundary conditions, solvers.
pub struct FluidSolver {
    mesh: Multipatch,
    asm: Assembler,
    fluid: Fluid,
    stab: Stabilization,
    /// Constrained dofs (velocity components) and their values at the new level.
    fixed: Vec<Option<f64>>,
    tractions: Vec<TractionFace>,
    body_force: [f64; 3],
    /// u, p at level n (4 per control point).
    up: Vec<f64>,
    /// u̇ at level n (4 per control point, fourth zero).
    acc: Vec<f64>,
    mesh_velocity: Option<Vec<f64>>,
    /// The tangent's storage, reused by every Newton solve (taken out during one).
    matrix: Option<SparseMatrix>,
    factor: Factor,
    locator: Option<Locator>,
    /// The immersed surface and the basis rows of its points.
    immersed: Option<ImmersedState>,
    /// The immersed points' last locations: the hints of the next location (the points move
    /// little between coupling iterations and steps); kept across mesh motion.
    immersed_hints: Vec<Location>,
    /// The elements the immersed surface cut at the window's first location, held through
    /// the window's coupling iterations when `Some` (see [`FluidSolver::hold_cut_elements`]).
    held_cut: Option<HashSet<(usize, [usize; 3])>>,
    hold_cut: bool,
    /// Band elements (not cut) around the immersed surface; used only while there is one.
    band: Option<HashSet<(usize, [usize; 3])>>,
    /// Keep the ILU(0) factors across Newton iterations and steps while GMRES converges fast.
    reuse_preconditioner: bool,
    /// GMRES's failure with a fresh preconditioner falls back to sparse LU (small systems).
    direct_fallback: bool,
    /// Preconditioner factorizations so far.
    factorizations: usize,
    /// Nanoseconds spent on immersed terms so far (read by Newton for its info).
    immersed_nanos: std::sync::atomic::AtomicU64,
    /// Seconds spent factorizing ILU(0) preconditioners so far.
    preconditioner_seconds: f64,
    /// The residual rows of the constrained unknowns at the last converged solve or step,
    /// before the constraints replaced them (zero elsewhere): the consistent reactions.
    reaction: Option<Vec<f64>>,
    /// Where the next step's Newton iteration starts instead of the predictor
    /// ([`FluidSolver::warm_start`]), taken by that step.
    warm: Option<WarmStart>,
}

/// A start for the next step's Newton iteration other than the predictor: the unknowns at
/// n + 1 of an earlier solve of the same step (the previous coupling iteration's), and the
/// residual norm of that step's predictor, against which the relative tolerance is then taken
/// (so that a warm-started solve stops at the accuracy of a cold one, not rtol below its own
/// smaller first residual).
#[derive(Clone, Debug, PartialEq)]
pub struct WarmStart {
    /// u, p at n + 1 (velocity data are imposed on them again).
    pub x: Vec<f64>,
    /// ‖R‖ of the step's predictor.
    pub scale: f64,
}

impl std::fmt::Debug for FluidSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FluidSolver")
            .field("dofs", &self.asm.num_dofs())
            .field("elements", &self.asm.elements().len())
            .field("fluid", &self.fluid)
            .finish_non_exhaustive()
    }
}

/// Fluid and stabilization checked.
fn check_fluid(fluid: &Fluid) -> Result<(), FluidError> {
    let ok = |v: f64| v.is_finite() && v > 0.0;
    if !ok(fluid.density) {
        return Err(FluidError::parameter(
            "density",
            format!("must be positive, got {}", fluid.density),
        ));
    }
    if !ok(fluid.viscosity) {
        return Err(FluidError::parameter(
            "viscosity",
            format!("must be positive, got {}", fluid.viscosity),
        ));
    }
    Ok(())
}

impl FluidSolver {
    /// A fluid at rest on `mesh`.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] for a non-positive density or viscosity.
    pub fn new(mesh: Multipatch, fluid: Fluid, stab: Stabilization) -> Result<Self, FluidError> {
        check_fluid(&fluid)?;
        let asm = Assembler::new(&mesh, 4);
        // A mesh that does not move (a rigid wall) is evaluated once per run, not once per
        // residual: up to 1 GiB of kept evaluations (about 75 kB per element, with Hessians).
        asm.keep_evaluations(1 << 30);
        let n = asm.num_dofs();
        let matrix = Some(asm.matrix());
        Ok(Self {
            mesh,
            asm,
            fluid,
            stab,
            fixed: vec![None; n],
            tractions: Vec::new(),
            body_force: [0.0; 3],
            up: vec![0.0; n],
            acc: vec![0.0; n],
            mesh_velocity: None,
            matrix,
            factor: Factor::None,
            locator: None,
            immersed: None,
            immersed_hints: Vec::new(),
            held_cut: None,
            hold_cut: false,
            band: None,
            reuse_preconditioner: true,
            warm: None,
            direct_fallback: true,
            factorizations: 0,
            immersed_nanos: std::sync::atomic::AtomicU64::new(0),
            preconditioner_seconds: 0.0,
            reaction: None,
        })
    }

    /// Whether ILU(0) factors are kept across Newton iterations and steps while GMRES
    /// converges within twice its iterations after the last factorization (default true).
    pub fn set_reuse_preconditioner(&mut self, reuse: bool) {
        self.reuse_preconditioner = reuse;
    }

    /// Preconditioner (or LU) factorizations done so far.
    pub fn factorizations(&self) -> usize {
        self.factorizations
    }

    /// The mesh.
    pub fn mesh(&self) -> &Multipatch {
        &self.mesh
    }

    /// Number of unknowns (4 per control point).
    pub fn num_dofs(&self) -> usize {
        self.asm.num_dofs()
    }

    /// Number of elements.
    pub fn num_elements(&self) -> usize {
        self.asm.elements().len()
    }

    /// The fluid.
    pub fn fluid(&self) -> Fluid {
        self.fluid
    }

    /// Velocity and pressure coefficients (4 per control point) at the current level.
    pub fn state(&self) -> &[f64] {
        &self.up
    }

    /// Sets the state to the L² projections of the velocity `u(x)` and its time derivative
    /// `a(x)` (pressure zero), then re-imposes the velocity data.
    ///
    /// # Errors
    /// Mesh and factorization errors.
    pub fn set_initial(
        &mut self,
        u: impl Fn([f64; 3]) -> [f64; 3] + Sync,
        a: impl Fn([f64; 3]) -> [f64; 3] + Sync,
    ) -> Result<(), FluidError> {
        let asm = Assembler::new(&self.mesh, 1);
        let mut m = asm.matrix();
        asm.assemble(
            &self.mesh,
            &iga::assembly::kernels::Mass { f: |_| 0.0 },
            Some(&mut m),
            None,
            Mode::Parallel,
        )?;
        let chol = iga::solve::Cholesky::new(&m)?;
        let nn = self.mesh.num_global();
        let mut b = vec![0.0; nn];
        for c in 0..6 {
            let f = |x: [f64; 3]| if c < 3 { u(x)[c] } else { a(x)[c - 3] };
            asm.assemble(
                &self.mesh,
                &iga::assembly::kernels::Mass { f },
                None,
                Some(&mut b),
                Mode::Parallel,
            )?;
            chol.solve_in_place(&mut b);
            let dst = if c < 3 { &mut self.up } else { &mut self.acc };
            for g in 0..nn {
                dst[4 * g + c % 3] = b[g];
            }
        }
        for g in 0..nn {
            self.up[4 * g + 3] = 0.0;
        }
        let mut x = std::mem::take(&mut self.up);
        self.impose(&mut x);
        self.up = x;
        self.reaction = None;
        Ok(())
    }

    /// Moves the mesh (ALE): control points `x` (the configuration at the level the residual is
    /// evaluated at, n + αf) and mesh velocity `velocity` (3 per control point, at n + αf).
    /// The numbering and pattern stay; the point locator is rebuilt on demand and an immersed
    /// surface must be set again. The generalized-α unknowns are attached to the moving
    /// control points, so their time derivative is the ALE derivative at fixed mesh points.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] for lengths that differ or non-finite values;
    /// [`FluidError::Mesh`] naming the element if an element is inverted.
    pub fn set_mesh_motion(&mut self, x: &[[f64; 3]], velocity: &[f64]) -> Result<(), FluidError> {
        let nn = self.mesh.num_global();
        if x.len() != nn || velocity.len() != 3 * nn {
            return Err(FluidError::parameter(
                "mesh motion",
                format!(
                    "{} positions and {} velocity components for {nn} control points",
                    x.len(),
                    velocity.len()
                ),
            ));
        }
        if x.iter().flatten().chain(velocity).any(|v| !v.is_finite()) {
            return Err(FluidError::parameter(
                "mesh motion",
                "non-finite position or velocity",
            ));
        }
        let mesh = self.mesh.deformed(x);
        // Every element's Jacobian at its quadrature points, before the mesh is taken.
        let mut scratch = vec![0.0; self.asm.num_dofs()];
        self.asm.assemble(
            &mesh,
            &JacobianCheck,
            None,
            Some(&mut scratch),
            Mode::Parallel,
        )?;
        self.mesh = mesh;
        self.mesh_velocity = Some(velocity.to_vec());
        self.locator = None;
        self.immersed = None;
        Ok(())
    }

    /// The state at the current level: coefficients, their time derivatives and the
    /// Windkessel states (what a coupling iteration restarts from and a checkpoint holds).
    pub fn save(&self) -> FluidState {
        FluidState {
            up: self.up.clone(),
            acc: self.acc.clone(),
            windkessel: self
                .tractions
                .iter()
                .map(|t| match t.outlet {
                    Outlet::Windkessel(w) => w.pc,
                    _ => 0.0,
                })
                .collect(),
        }
    }

    /// Drops what is kept across steps for speed only, whose value still moves the iterates
    /// in the last bits: the kept ILU factors (refactored at the next solve) and the
    /// immersed points' location hints. A checkpoint calls it, so that a run resumed there
    /// and one that went on take the same iterations.
    pub fn drop_caches(&mut self) {
        self.factor = linear::Factor::None;
        self.immersed_hints.clear();
    }

    /// Restores a state from [`save`](Self::save).
    ///
    /// # Errors
    /// [`FluidError::Parameter`] for a state of another size.
    pub fn restore(&mut self, st: &FluidState) -> Result<(), FluidError> {
        if st.up.len() != self.up.len()
            || st.acc.len() != self.acc.len()
            || st.windkessel.len() != self.tractions.len()
        {
            return Err(FluidError::parameter(
                "state",
                format!(
                    "a state of {} unknowns and {} outlets for a fluid of {} and {}",
                    st.up.len(),
                    st.windkessel.len(),
                    self.up.len(),
                    self.tractions.len()
                ),
            ));
        }
        self.up.copy_from_slice(&st.up);
        self.acc.copy_from_slice(&st.acc);
        for (t, &pc) in self.tractions.iter_mut().zip(&st.windkessel) {
            if let Outlet::Windkessel(w) = &mut t.outlet {
                w.pc = pc;
            }
        }
        self.reaction = None;
        self.warm = None;
        Ok(())
    }

    /// Starts the next [`step`](Self::step)'s Newton iteration from `warm` instead of the
    /// predictor (until then; [`restore`](Self::restore) drops it). A coupled participant
    /// gives each coupling iteration after the first the previous one's solution: the state
    /// it steps from is still the accepted one, only Newton's first iterate differs, and with
    /// the tolerance taken against the predictor's residual the converged step is the same to
    /// that tolerance.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] if `warm.x` is not of the unknowns' length or its scale is
    /// not finite and non-negative.
    pub fn warm_start(&mut self, warm: WarmStart) -> Result<(), FluidError> {
        if warm.x.len() != self.up.len() || !(warm.scale.is_finite() && warm.scale >= 0.0) {
            return Err(FluidError::parameter(
                "warm start",
                format!(
                    "{} unknowns with scale {} for a fluid of {}",
                    warm.x.len(),
                    warm.scale,
                    self.up.len()
                ),
            ));
        }
        self.warm = Some(warm);
        Ok(())
    }

    /// Sets a body force per volume (dyn/cm³), e.g. a driving pressure gradient.
    pub fn set_body_force(&mut self, f: [f64; 3]) {
        self.body_force = f;
    }

    /// Prescribes the velocity `g(x)` on the named boundaries (L²-projected), the value at
    /// the new level of every later solve or step until changed. The current state (level n
    /// of the next step) is left as it is: overwriting it would make the next step see the
    /// new data at level n as well, i.e. impose them at n + αf and lose the boundary's
    /// acceleration.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] naming a boundary the mesh does not have.
    pub fn set_velocity(
        &mut self,
        names: &[&str],
        g: impl Fn([f64; 3]) -> [f64; 3],
    ) -> Result<(), FluidError> {
        self.set_velocity_components(names, [true; 3], g)
    }

    /// As [`set_velocity`](Self::set_velocity) for the components `which` only (e.g. the
    /// tangential ones on a pressure face: the normal traction stays natural).
    ///
    /// # Errors
    /// As [`set_velocity`](Self::set_velocity).
    pub fn set_velocity_components(
        &mut self,
        names: &[&str],
        which: [bool; 3],
        g: impl Fn([f64; 3]) -> [f64; 3],
    ) -> Result<(), FluidError> {
        let data = self.velocity_data(names, which, g)?;
        self.set_velocity_data(&data, 1.0);
        Ok(())
    }

    /// The (unknown, value) pairs that [`set_velocity_components`](Self::set_velocity_components)
    /// would prescribe: the L²-projected `g` on the named boundaries, components `which`.
    ///
    /// # Errors
    /// As [`set_velocity`](Self::set_velocity).
    pub fn velocity_data(
        &self,
        names: &[&str],
        which: [bool; 3],
        g: impl Fn([f64; 3]) -> [f64; 3],
    ) -> Result<Vec<(usize, f64)>, FluidError> {
        for name in names {
            self.mesh
                .boundary(name)
                .map_err(|_| self.unknown_boundary(name))?;
        }
        let (dofs, values) = project_boundary(&self.mesh, names, 3, |x| g(x).to_vec())?;
        Ok(dofs
            .iter()
            .zip(&values)
            .filter(|(d, _)| which[**d % 3])
            .map(|(&d, &v)| (4 * (d / 3) + d % 3, v))
            .collect())
    }

    /// Prescribes `factor` times the values of `data` ([`velocity_data`](Self::velocity_data)),
    /// at the new level like every velocity datum: a datum whose shape stays and whose size
    /// changes in time is projected once.
    pub fn set_velocity_data(&mut self, data: &[(usize, f64)], factor: f64) {
        for &(k, v) in data {
            self.fixed[k] = Some(factor * v);
        }
    }

    /// Prescribes the velocity coefficients of control points `nodes` directly (the wall
    /// velocity of a conforming solid, whose control points are the fluid's): values at the
    /// new level, like every velocity datum.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] for lengths that differ, a node out of range or a non-finite
    /// value.
    pub fn set_velocity_values(
        &mut self,
        nodes: &[usize],
        values: &[[f64; 3]],
    ) -> Result<(), FluidError> {
        let nn = self.mesh.num_global();
        if nodes.len() != values.len() || nodes.iter().any(|&a| a >= nn) {
            return Err(FluidError::parameter(
                "velocity values",
                format!(
                    "{} nodes (of {nn}) and {} values",
                    nodes.len(),
                    values.len()
                ),
            ));
        }
        if values.iter().flatten().any(|v| !v.is_finite()) {
            return Err(FluidError::parameter("velocity values", "non-finite value"));
        }
        for (&a, v) in nodes.iter().zip(values) {
            for c in 0..3 {
                self.fixed[4 * a + c] = Some(v[c]);
            }
        }
        Ok(())
    }

    fn unknown_boundary(&self, name: &str) -> FluidError {
        self.unknown_boundary_in("boundary", name)
    }

    fn unknown_boundary_in(&self, field: &str, name: &str) -> FluidError {
        FluidError::parameter(
            field,
            format!(
                "the mesh has no boundary `{name}`; it has: {}",
                self.mesh
                    .boundaries()
                    .keys()
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )
    }

    /// Whether the mesh has the boundary `name`; the error names the case field `field`.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] listing the boundaries the mesh has.
    pub fn check_boundary(&self, field: &str, name: &str) -> Result<(), FluidError> {
        match self.mesh.boundary(name) {
            Ok(_) => Ok(()),
            Err(_) => Err(self.unknown_boundary_in(field, name)),
        }
    }

    fn impose(&self, x: &mut [f64]) {
        for (k, f) in self.fixed.iter().enumerate() {
            if let Some(v) = f {
                x[k] = *v;
            }
        }
    }
}

/// A kernel that integrates nothing: assembling it evaluates every element's geometry, so an
/// inverted element is reported (with its patch and knot spans).
struct JacobianCheck;

impl iga::assembly::Kernel for JacobianCheck {
    fn components(&self) -> usize {
        4
    }

    fn element(&self, _: &ElementEval, _: Option<&mut [f64]>, _: Option<&mut [f64]>) {}
}

/// The levels the residual is evaluated at.
struct Levels {
    /// αf (1 in steady solves).
    af: f64,
    up: Vec<f64>,
    acc: Option<Vec<f64>>,
    dt: Option<f64>,
    c_a: f64,
    c_u: f64,
}

impl Levels {
    /// The steady levels of the coefficients `up` (no time term).
    fn steady(up: Vec<f64>) -> Self {
        Self {
            up,
            acc: None,
            dt: None,
            c_a: 0.0,
            c_u: 1.0,
            af: 1.0,
        }
    }
}

/// A workspace with p + 1 Gauss points per direction on `patch` (volume or face evaluations).
fn gauss_eval(mesh: &Multipatch, patch: usize) -> ElementEval {
    let p = &mesh.patches()[patch];
    let deg: [usize; 3] = std::array::from_fn(|d| p.knots()[d].degree());
    ElementEval::new(mesh, patch, deg.map(|d| d + 1))
}

impl From<IgaError> for FluidError {
    fn from(e: IgaError) -> Self {
        FluidError::Mesh(e)
    }
}
