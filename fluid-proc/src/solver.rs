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

/// How the Newton systems are solved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LinearSolver {
    /// Sparse LU with the symbolic analysis reused (small problems).
    Direct,
    /// Restarted GMRES right-preconditioned by the node-block ILU(0) of the tangent
    /// ([`BlockIlu0`] over 4 × 4 blocks: the velocity and pressure of one control point).
    Gmres(GmresParams),
}

/// Parameters of Newton's method.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonParams {
    /// Iterations allowed.
    pub max_iter: usize,
    /// Stop when ‖R‖ ≤ rtol ‖R₀‖ (R₀ the residual of the predictor) …
    pub rtol: f64,
    /// … or ‖R‖ ≤ atol.
    pub atol: f64,
    /// The linear solver.
    pub linear: LinearSolver,
    /// How many times a failing time step may be halved ([`FluidSolver::step`]); 0: a step
    /// that fails is an error.
    pub substeps: usize,
}

impl Default for NewtonParams {
    fn default() -> Self {
        Self {
            max_iter: 20,
            rtol: 1e-8,
            atol: 1e-12,
            linear: LinearSolver::Gmres(GmresParams {
                restart: 100,
                rtol: 1e-6,
                atol: 0.0,
                max_iter: 2000,
            }),
            substeps: 0,
        }
    }
}

impl NewtonParams {
    /// The shared driver's parameters: these tolerances and the Armijo line search (a
    /// correction is halved, up to six times, until the residual falls by at least 1e-4 of the
    /// step fraction; a full Newton step passes near the solution).
    pub fn driver(&self) -> newton::NewtonParams {
        newton::NewtonParams {
            max_iterations: self.max_iter,
            rtol: self.rtol,
            atol: self.atol,
            dtol: 0.0,
            min_iterations: 0,
            floor: 0.0,
            line_search: LineSearch::Armijo {
                c: 1e-4,
                max_halvings: 6,
            },
        }
    }
}

/// What a Newton solve did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NewtonInfo {
    /// Iterations (tangent solves).
    pub iterations: usize,
    /// Residual norm before each iteration and at the end.
    pub residuals: Vec<f64>,
    /// Krylov iterations per Newton iteration (empty with the direct solver).
    pub linear_iterations: Vec<usize>,
    /// Seconds spent assembling (volume and faces).
    pub assembly_seconds: f64,
    /// Seconds spent factorizing and solving.
    pub solve_seconds: f64,
    /// Steps of reduced size the step was taken in (0: the step was taken whole).
    pub substeps: usize,
    /// Of `assembly_seconds`, those spent on the immersed surface's terms.
    pub immersed_seconds: f64,
    /// Of `solve_seconds`, those spent factorizing the ILU(0) preconditioner (the rest is
    /// GMRES, or the direct solver's factorization and solve).
    pub preconditioner_seconds: f64,
}

/// What sets the pressure p of a traction face −p n.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outlet {
    /// A given pressure (dyn/cm²).
    Pressure(f64),
    /// p = p₀ + R Q (dyn/cm², dyn s/cm⁵), Q the outward flow rate.
    Resistance {
        /// p₀.
        p0: f64,
        /// R.
        r: f64,
    },
    /// A three-element Windkessel.
    Windkessel(Rcr),
}

/// The three-element Windkessel (RCR): p = R_p Q + P_c, C dP_c/dt = Q − (P_c − P_d)/R_d.
///
/// Its state advances with the fluid's step at the level n + αf at which the traction acts:
/// with x = P_c^{n+1} − P_c^n, x = Δt/C (Q_{n+αf} − (P_c^n + αf x − P_d)/R_d), i.e.
/// x = Δt/C (Q − (P_c^n − P_d)/R_d)/(1 + αf Δt/(R_d C)), and p_{n+αf} = R_p Q_{n+αf} +
/// P_c^n + αf x (the midpoint rule for αf = 1/2: second order). A steady solve takes the
/// steady state P_c = P_d + R_d Q.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rcr {
    /// Proximal resistance R_p (dyn s/cm⁵).
    pub rp: f64,
    /// Compliance C (cm⁵/dyn).
    pub c: f64,
    /// Distal resistance R_d (dyn s/cm⁵).
    pub rd: f64,
    /// Distal pressure P_d (dyn/cm²).
    pub pd: f64,
    /// Capacitor pressure P_c at level n (dyn/cm²): the state.
    pub pc: f64,
}

impl Rcr {
    /// (p, dp/dQ) at the level n + αf for the flow rate `q` there (`dt` None: steady).
    pub fn pressure(&self, q: f64, dt: Option<f64>, af: f64) -> (f64, f64) {
        match dt {
            None => (self.pd + (self.rp + self.rd) * q, self.rp + self.rd),
            Some(dt) => {
                let den = 1.0 + af * dt / (self.rd * self.c);
                let x = dt / self.c * (q - (self.pc - self.pd) / self.rd) / den;
                (
                    self.rp * q + self.pc + af * x,
                    self.rp + af * dt / self.c / den,
                )
            }
        }
    }

    /// Advances P_c over a step whose flow rate at n + αf was `q`.
    pub fn advance(&mut self, q: f64, dt: f64, af: f64) {
        let den = 1.0 + af * dt / (self.rd * self.c);
        self.pc += dt / self.c * (q - (self.pc - self.pd) / self.rd) / den;
    }
}

impl Outlet {
    /// (p, dp/dQ) for the flow rate `q` at the level being solved.
    fn pressure(&self, q: f64, dt: Option<f64>, af: f64) -> (f64, f64) {
        match *self {
            Outlet::Pressure(p) => (p, 0.0),
            Outlet::Resistance { p0, r } => (p0 + r * q, r),
            Outlet::Windkessel(w) => w.pressure(q, dt, af),
        }
    }
}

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

/// A face carrying a traction −p n.
#[derive(Clone, Debug)]
struct TractionFace {
    name: String,
    faces: Vec<(PatchFace, Element)>,
    outlet: Outlet,
    backflow: f64,
}

/// Linear-solver state kept across Newton iterations and steps.
enum Factor {
    None,
    Lu(Box<SparseLu>),
    Ilu(Box<IluState>),
}

/// GMRES with a block ILU(0) preconditioner that is kept while it works: a solve with kept
/// factors stops at twice the iterations of the solve right after the last factorization
/// (at least 20); the factors are then refreshed and GMRES continues from its iterate.
struct IluState {
    csr: BlockCsr<4>,
    ilu: BlockIlu0<4>,
    gmres: Gmres,
    /// Iterations of the first solve after the last factorization.
    base: Option<usize>,
}

/// Refactors `ilu` from the values of `csr`, adding its time to `seconds` and one to `count`.
fn refactor_timed(
    ilu: &mut BlockIlu0<4>,
    csr: &BlockCsr<4>,
    seconds: &mut f64,
    count: &mut usize,
) -> Result<(), IgaError> {
    let t = Instant::now();
    ilu.refactor(csr)?;
    *seconds += t.elapsed().as_secs_f64();
    *count += 1;
    Ok(())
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
            reuse_preconditioner: true,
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
        for name in names {
            self.mesh
                .boundary(name)
                .map_err(|_| self.unknown_boundary(name))?;
        }
        let (dofs, values) = project_boundary(&self.mesh, names, 3, |x| g(x).to_vec())?;
        for (&d, &v) in dofs.iter().zip(&values) {
            if !which[d % 3] {
                continue;
            }
            let dof = 4 * (d / 3) + d % 3;
            self.fixed[dof] = Some(v);
        }
        Ok(())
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

    /// Adds a traction face −p n with pressure `pressure` (dyn/cm²) and backflow coefficient
    /// `backflow` (γ; 0 switches it off); returns its index.
    ///
    /// # Errors
    /// [`FluidError::Parameter`] for an unknown boundary or γ outside [0, 1].
    pub fn add_traction(
        &mut self,
        name: &str,
        pressure: f64,
        backflow: f64,
    ) -> Result<usize, FluidError> {
        let faces = self
            .mesh
            .boundary(name)
            .map_err(|_| self.unknown_boundary(name))?
            .to_vec();
        if !(0.0..=1.0).contains(&backflow) {
            return Err(FluidError::parameter(
                "backflow",
                format!("γ must lie in [0, 1], got {backflow}"),
            ));
        }
        self.tractions.push(TractionFace {
            name: name.to_string(),
            faces: face_elements(&self.mesh, &faces),
            outlet: Outlet::Pressure(pressure),
            backflow,
        });
        Ok(self.tractions.len() - 1)
    }

    /// Sets the pressure of traction face `k` (dyn/cm²).
    pub fn set_pressure(&mut self, k: usize, pressure: f64) {
        self.tractions[k].outlet = Outlet::Pressure(pressure);
    }

    /// Makes traction face `k` a resistance outlet p = p₀ + R Q (dyn/cm², dyn s/cm⁵).
    pub fn set_resistance(&mut self, k: usize, p0: f64, r: f64) {
        self.tractions[k].outlet = Outlet::Resistance { p0, r };
    }

    /// Sets the model of traction face `k`.
    pub fn set_outlet(&mut self, k: usize, outlet: Outlet) {
        self.tractions[k].outlet = outlet;
    }

    /// The model of traction face `k` (a Windkessel with its current state).
    pub fn outlet(&self, k: usize) -> Outlet {
        self.tractions[k].outlet
    }

    /// The pressure on traction face `k` at the current state (a Windkessel: its capacitor
    /// state plus R_p Q).
    pub fn applied_pressure(&self, k: usize) -> f64 {
        let t = &self.tractions[k];
        let q = self.flow_rate_faces(&t.faces, &self.up);
        match t.outlet {
            Outlet::Windkessel(w) => w.pc + w.rp * q,
            o => o.pressure(q, None, 1.0).0,
        }
    }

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

    fn flow_rate_faces(&self, faces: &[(PatchFace, Element)], up: &[f64]) -> f64 {
        let mut q = 0.0;
        self.for_face_points(faces, |ev, k| {
            let n = ev.normal(k);
            let u: [f64; 3] = std::array::from_fn(|c| ev.interpolate(k, up, 4, c));
            q += (u[0] * n[0] + u[1] * n[1] + u[2] * n[2]) * ev.dx(k);
        });
        q
    }

    fn for_face_points(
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

    fn row_at(&self, patch: usize, xi: [f64; 3]) -> Option<PointRow> {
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
        let mut loc = vec![Location::Outside; n];
        locator.locate_all(&points.x, &mut loc);
        let mut rows = Vec::with_capacity(n);
        let mut outside = 0;
        for l in &loc {
            let row = match *l {
                Location::Inside { patch, xi } => self.row_at(patch, xi),
                Location::Outside => None,
            };
            if row.is_none() {
                outside += 1;
            }
            rows.push(row);
        }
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
        let groups = by_element.into_values().collect();
        self.immersed = Some((points, rows, cut, groups));
        Ok(outside)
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

    /// Solves the steady equations (no time term) from the current state.
    ///
    /// # Errors
    /// [`FluidError::Newton`] if Newton does not converge; mesh and linear-solver errors.
    pub fn solve_steady(&mut self, params: &NewtonParams) -> Result<NewtonInfo, FluidError> {
        let x0 = self.up.clone();
        let mut x = x0;
        self.impose(&mut x);
        let info = self.newton(&mut x, params, |x| Levels::steady(x.to_vec()))?;
        self.up = x;
        Ok(info)
    }

    /// One generalized-α step of size `dt` with the parameters `alpha` (first-order form,
    /// [`timeint::first_order`]) from the current state; velocity data and pressures must hold
    /// their values at the new level (tractions at n + αf).
    ///
    /// With `params.substeps` > 0 a step whose Newton iteration fails (within at most 10
    /// iterations) or whose linear systems GMRES cannot solve is taken again as two steps of
    /// `dt`/2 (each may be halved again, `substeps` times in all): the first towards the
    /// velocity data halfway between the current state and the step's, the second to them;
    /// tractions, body force and mesh motion keep their values. Large steps defeat both Newton
    /// and the ILU(0)-preconditioned GMRES (the mass term that keeps the tangent diagonally
    /// dominant shrinks as 1/Δt, and the stabilization τ_M, no longer bounded by Δt/2, follows
    /// the velocity), where half steps are cheap: on the pipe below, Δt = 0.1 s fails after 20
    /// Newton iterations and 35 s of direct solves, Δt = 0.025 s takes 3–4 iterations of
    /// 20–40 GMRES iterations each. [`NewtonInfo::substeps`] reports the split.
    ///
    /// # Errors
    /// As [`solve_steady`](Self::solve_steady); `dt` must be positive.
    pub fn step(
        &mut self,
        dt: f64,
        alpha: GenAlpha,
        params: &NewtonParams,
    ) -> Result<NewtonInfo, FluidError> {
        if params.substeps == 0 {
            return self.step_whole(dt, alpha, params);
        }
        // An attempt that may fail cheaply: a converging step takes a handful of iterations,
        // and a system GMRES cannot solve is a step too large, not one for sparse LU.
        let attempt = NewtonParams {
            max_iter: params.max_iter.min(10),
            ..*params
        };
        let fallback = std::mem::replace(&mut self.direct_fallback, false);
        let whole = self.step_whole(dt, alpha, &attempt);
        self.direct_fallback = fallback;
        match whole {
            Err(
                FluidError::Newton { .. }
                | FluidError::Mesh(IgaError::NoConvergence { .. } | IgaError::Factorization { .. }),
            ) => {
                let half = NewtonParams {
                    substeps: params.substeps - 1,
                    ..*params
                };
                let target = self.fixed.clone();
                self.fixed = target
                    .iter()
                    .enumerate()
                    .map(|(k, v)| v.map(|v| 0.5 * (self.up[k] + v)))
                    .collect();
                let first = self.step(0.5 * dt, alpha, &half);
                self.fixed = target;
                let mut info = first?;
                let second = self.step(0.5 * dt, alpha, &half)?;
                info.substeps = info.substeps.max(1) + second.substeps.max(1);
                info.iterations += second.iterations;
                info.residuals.extend(second.residuals);
                info.linear_iterations.extend(second.linear_iterations);
                info.assembly_seconds += second.assembly_seconds;
                info.solve_seconds += second.solve_seconds;
                info.preconditioner_seconds += second.preconditioner_seconds;
                info.immersed_seconds += second.immersed_seconds;
                Ok(info)
            }
            other => other,
        }
    }

    /// One step as a whole.
    fn step_whole(
        &mut self,
        dt: f64,
        alpha: GenAlpha,
        params: &NewtonParams,
    ) -> Result<NewtonInfo, FluidError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(FluidError::parameter(
                "dt",
                format!("must be positive, got {dt}"),
            ));
        }
        let af = alpha.alpha_f;
        let un = self.up.clone();
        let an = self.acc.clone();
        let mut x: Vec<f64> = un.iter().map(|&y| first_order::predict(y)).collect();
        self.impose(&mut x);
        // Velocities at n + αf and their rates at n + αm; the pressure (every fourth
        // unknown) has no rate and enters at n + 1.
        let level = |x: &[f64]| -> (Vec<f64>, Vec<f64>) {
            let mut up = vec![0.0; x.len()];
            let mut acc = vec![0.0; x.len()];
            for k in 0..x.len() {
                if k % 4 == 3 {
                    up[k] = x[k];
                    continue;
                }
                (up[k], acc[k]) = first_order::levels(dt, alpha, un[k], an[k], x[k]);
            }
            (up, acc)
        };
        let tangent = first_order::Tangent::new(dt, alpha);
        let info = self.newton(&mut x, params, |x| {
            let (up, acc) = level(x);
            Levels {
                up,
                acc: Some(acc),
                dt: Some(dt),
                c_a: tangent.rate,
                c_u: tangent.value,
                af,
            }
        })?;
        // Windkessel states advance with the flow rate at n + αf of the converged step.
        let (up_af, _) = level(&x);
        for t in 0..self.tractions.len() {
            if let Outlet::Windkessel(mut w) = self.tractions[t].outlet {
                let q = self.flow_rate_faces(&self.tractions[t].faces, &up_af);
                w.advance(q, dt, af);
                self.tractions[t].outlet = Outlet::Windkessel(w);
            }
        }
        for k in 0..x.len() {
            if k % 4 != 3 {
                self.acc[k] = first_order::rate(dt, alpha, un[k], an[k], x[k]);
            }
        }
        self.up = x;
        Ok(info)
    }

    fn impose(&self, x: &mut [f64]) {
        for (k, f) in self.fixed.iter().enumerate() {
            if let Some(v) = f {
                x[k] = *v;
            }
        }
    }

    /// Residual (and tangent when `matrix`) at the levels `lv` into `r`. The tangent of a
    /// flow-dependent outlet pressure, (dp/dQ) c_u c cᵀ with c_(A,i) = ∫ N_A n_i dΓ, couples every
    /// dof of the face: it is returned as rank-one terms (coefficient, c) beside the sparse
    /// matrix, and the linear solvers apply it exactly (GMRES in the operator, LU by Woodbury).
    fn residual(
        &self,
        lv: &Levels,
        matrix: Option<&mut SparseMatrix>,
        r: &mut [f64],
    ) -> Result<Vec<(f64, Vec<f64>)>, FluidError> {
        let mut rank_one = Vec::new();
        let kernel = VmsKernel {
            fluid: self.fluid,
            stab: self.stab,
            up: &lv.up,
            acc: lv.acc.as_deref(),
            mesh_velocity: self.mesh_velocity.as_deref(),
            dt: lv.dt,
            c_a: lv.c_a,
            c_u: lv.c_u,
            body_force: self.body_force,
            cut: self.immersed.as_ref().map(|i| &i.2),
        };
        let mut matrix = matrix;
        self.asm.assemble(
            &self.mesh,
            &kernel,
            matrix.as_deref_mut(),
            Some(r),
            Mode::Parallel,
        )?;
        // Immersed surface: per element (its points share the element's control points), the
        // points' terms summed in parallel, then one scatter per element.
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
                        let du = [
                            uf[0] - pts.u[k][0],
                            uf[1] - pts.u[k][1],
                            uf[2] - pts.u[k][2],
                        ];
                        let dn = du[0] * n[0] + du[1] * n[1] + du[2] * n[2];
                        let f: [f64; 3] = std::array::from_fn(|i| {
                            pts.beta_nor * dn * n[i]
                                + pts.beta_tan * (du[i] - dn * n[i])
                                + pts.lambda[k] * n[i]
                        });
                        for (a, &na) in row.values.iter().enumerate() {
                            for i in 0..3 {
                                fe[4 * a + i] += w * na * f[i];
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
        // Traction faces.
        let rho = self.fluid.density;
        for t in &self.tractions {
            let q = self.flow_rate_faces(&t.faces, &lv.up);
            let (p, dpdq) = t.outlet.pressure(q, lv.dt, lv.af);
            let coupled = dpdq != 0.0 && matrix.is_some();
            let mut cvec = if coupled {
                vec![0.0; r.len()]
            } else {
                Vec::new()
            };
            let mut fc = Vec::new();
            let mut evs: Vec<Option<ElementEval>> = vec![None; self.mesh.patches().len()];
            let mut ke = Vec::new();
            let mut fe = Vec::new();
            for (pf, el) in &t.faces {
                let ev = evs[pf.patch].get_or_insert_with(|| gauss_eval(&self.mesh, pf.patch));
                ev.compute_face(&self.mesh, el, pf.face)?;
                let n = ev.num_local();
                let nd = 4 * n;
                fe.clear();
                fe.resize(nd, 0.0);
                ke.clear();
                ke.resize(nd * nd, 0.0);
                fc.clear();
                fc.resize(nd, 0.0);
                for q in 0..ev.num_points() {
                    let dx = ev.dx(q);
                    let nv = ev.values(q);
                    let nrm = ev.normal(q);
                    let u: [f64; 3] = std::array::from_fn(|c| ev.interpolate(q, &lv.up, 4, c));
                    let w: [f64; 3] = match &self.mesh_velocity {
                        Some(mv) => std::array::from_fn(|c| ev.interpolate(q, mv, 3, c)),
                        None => [0.0; 3],
                    };
                    let cn =
                        (u[0] - w[0]) * nrm[0] + (u[1] - w[1]) * nrm[1] + (u[2] - w[2]) * nrm[2];
                    let inflow = cn < 0.0;
                    let gm = t.backflow * rho;
                    for a in 0..n {
                        for i in 0..3 {
                            fc[4 * a + i] += dx * nv[a] * nrm[i];
                            let mut v = nv[a] * p * nrm[i];
                            if inflow {
                                v -= gm * nv[a] * u[i] * cn;
                            }
                            fe[4 * a + i] += dx * v;
                        }
                    }
                    if inflow && gm > 0.0 && matrix.is_some() {
                        for a in 0..n {
                            for b in 0..n {
                                let nn = nv[a] * nv[b] * lv.c_u * gm * dx;
                                for i in 0..3 {
                                    let row = (4 * a + i) * nd + 4 * b;
                                    ke[row + i] -= nn * cn;
                                    for k in 0..3 {
                                        ke[row + k] -= nn * u[i] * nrm[k];
                                    }
                                }
                            }
                        }
                    }
                }
                self.asm
                    .add_local(matrix.as_deref_mut(), Some(r), ev.nodes(), &ke, &fe);
                if coupled {
                    self.asm
                        .add_local(None, Some(&mut cvec), ev.nodes(), &[], &fc);
                }
            }
            if coupled {
                rank_one.push((dpdq * lv.c_u, cvec));
            }
        }
        Ok(rank_one)
    }

    /// The shared Newton driver ([`iga::newton`], Armijo line search) on the residual at the
    /// levels `levels` gives for each iterate.
    fn newton(
        &mut self,
        x: &mut [f64],
        params: &NewtonParams,
        levels: impl Fn(&[f64]) -> Levels,
    ) -> Result<NewtonInfo, FluidError> {
        let n = x.len();
        let fixed: Vec<usize> = (0..n).filter(|&k| self.fixed[k].is_some()).collect();
        let matrix = self
            .matrix
            .take()
            .expect("the tangent storage is returned after each solve");
        let immersed0 = self
            .immersed_nanos
            .load(std::sync::atomic::Ordering::Relaxed);
        let preconditioner0 = self.preconditioner_seconds;
        let mut sys = FluidSystem {
            zeros: vec![0.0; fixed.len()],
            fixed,
            matrix,
            rank_one: Vec::new(),
            reaction: vec![0.0; n],
            levels,
            linear: params.linear,
            info: NewtonInfo::default(),
            solver: self,
        };
        let result = newton::solve(&mut sys, x, &params.driver());
        let FluidSystem {
            matrix,
            reaction,
            mut info,
            ..
        } = sys;
        self.matrix = Some(matrix);
        info.preconditioner_seconds = self.preconditioner_seconds - preconditioner0;
        info.immersed_seconds = 1e-9
            * (self
                .immersed_nanos
                .load(std::sync::atomic::Ordering::Relaxed)
                - immersed0) as f64;
        match result {
            Ok(d) => {
                self.reaction = Some(reaction);
                info.iterations = d.iterations;
                info.residuals = d.residuals;
                Ok(info)
            }
            Err(NewtonError::NoConvergence {
                iterations,
                residuals,
                detail,
            }) => Err(FluidError::Newton {
                iterations,
                residuals,
                detail,
            }),
            Err(NewtonError::System(e)) => Err(e),
        }
    }

    /// Solves K δ = b in place; returns the Krylov iteration count for GMRES.
    fn solve_linear(
        &mut self,
        k: &SparseMatrix,
        rank_one: &[(f64, Vec<f64>)],
        b: &mut [f64],
        how: LinearSolver,
    ) -> Result<Option<usize>, FluidError> {
        match how {
            LinearSolver::Direct => {
                if !matches!(self.factor, Factor::Lu(_)) {
                    self.factor = Factor::Lu(Box::new(SparseLu::analyze(k)?));
                }
                let Factor::Lu(lu) = &mut self.factor else {
                    unreachable!()
                };
                lu.factor(k)?;
                self.factorizations += 1;
                lu.solve_in_place(b);
                if !rank_one.is_empty() {
                    woodbury(lu, rank_one, b);
                }
                Ok(None)
            }
            LinearSolver::Gmres(gp) => {
                // Whether the ILU(0) is of this matrix (made or refactored in this call).
                let mut fresh = false;
                if !matches!(self.factor, Factor::Ilu(_)) {
                    let csr = BlockCsr::from_csc(k)?;
                    let t = Instant::now();
                    let ilu = match BlockIlu0::new(&csr) {
                        Ok(ilu) => ilu,
                        Err(e) => {
                            let rhs = b.to_vec();
                            return self.direct_fallback(k, rank_one, &rhs, b, e);
                        }
                    };
                    self.preconditioner_seconds += t.elapsed().as_secs_f64();
                    self.factor = Factor::Ilu(Box::new(IluState {
                        csr,
                        ilu,
                        gmres: Gmres::new(gp),
                        base: None,
                    }));
                    self.factorizations += 1;
                    fresh = true;
                } else if let Factor::Ilu(st) = &mut self.factor {
                    st.csr.refresh(k);
                    if !self.reuse_preconditioner {
                        if let Err(e) = refactor_timed(
                            &mut st.ilu,
                            &st.csr,
                            &mut self.preconditioner_seconds,
                            &mut self.factorizations,
                        ) {
                            // A singular pivot block: the kept ILU is of no matrix now.
                            self.factor = Factor::None;
                            let rhs = b.to_vec();
                            return self.direct_fallback(k, rank_one, &rhs, b, e);
                        }
                        fresh = true;
                    }
                }
                let Factor::Ilu(st) = &mut self.factor else {
                    unreachable!()
                };
                let rhs = b.to_vec();
                b.iter_mut().for_each(|v| *v = 0.0);
                let op = Augmented {
                    a: &st.csr,
                    terms: rank_one,
                };
                // A kept (stale) preconditioner gets twice the iterations it took when fresh
                // (at least 20, and 20 when that is unknown: after a failure); past that it is
                // refactored and GMRES goes on from where it stopped. (A stale factor that
                // was taken for a fresh one ran GMRES to its 2,000-iteration cap before the
                // sparse-LU fallback, every Newton iteration after a first failure.)
                let limit = if fresh {
                    usize::MAX
                } else {
                    st.base.map_or(20, |b0| (2 * b0).max(20))
                };
                let mut spent = 0;
                let info = match st.gmres.solve_limited(&op, &st.ilu, &rhs, b, limit) {
                    Ok(info) => info,
                    Err(IgaError::NoConvergence { iterations, .. }) if !fresh => {
                        spent = iterations;
                        if let Err(e) = refactor_timed(
                            &mut st.ilu,
                            &st.csr,
                            &mut self.preconditioner_seconds,
                            &mut self.factorizations,
                        ) {
                            self.factor = Factor::None;
                            return self.direct_fallback(k, rank_one, &rhs, b, e);
                        }
                        fresh = true;
                        if b.iter().any(|v| !v.is_finite()) {
                            b.iter_mut().for_each(|v| *v = 0.0);
                        }
                        match st.gmres.solve(&op, &st.ilu, &rhs, b) {
                            Ok(info) => info,
                            Err(e) => {
                                st.base = None;
                                return self.direct_fallback(k, rank_one, &rhs, b, e);
                            }
                        }
                    }
                    Err(e) => {
                        st.base = None;
                        return self.direct_fallback(k, rank_one, &rhs, b, e);
                    }
                };
                if fresh {
                    st.base = Some(info.iterations);
                }
                Ok(Some(info.iterations + spent))
            }
        }
    }
}

impl FluidSolver {
    /// When GMRES with a fresh ILU(0) fails (strongly convective systems can defeat ILU(0)),
    /// systems up to [`DIRECT_FALLBACK_DOFS`] unknowns are solved by sparse LU instead (the
    /// linear-iteration count then reads 0); larger ones report the GMRES failure.
    fn direct_fallback(
        &mut self,
        k: &SparseMatrix,
        rank_one: &[(f64, Vec<f64>)],
        rhs: &[f64],
        b: &mut [f64],
        err: IgaError,
    ) -> Result<Option<usize>, FluidError> {
        if rhs.len() > DIRECT_FALLBACK_DOFS || !self.direct_fallback {
            return Err(err.into());
        }
        let lu = SparseLu::new(k)?;
        self.factorizations += 1;
        b.copy_from_slice(rhs);
        lu.solve_in_place(b);
        if !rank_one.is_empty() {
            woodbury(&lu, rank_one, b);
        }
        Ok(Some(0))
    }
}

/// Largest system that [`FluidSolver`] solves by sparse LU when GMRES fails.
pub const DIRECT_FALLBACK_DOFS: usize = 60_000;

/// A kernel that integrates nothing: assembling it evaluates every element's geometry, so an
/// inverted element is reported (with its patch and knot spans).
struct JacobianCheck;

impl iga::assembly::Kernel for JacobianCheck {
    fn components(&self) -> usize {
        4
    }

    fn element(&self, _: &ElementEval, _: Option<&mut [f64]>, _: Option<&mut [f64]>) {}
}

/// A sparse matrix plus rank-one terms Σ coef c cᵀ.
struct Augmented<'a> {
    a: &'a BlockCsr<4>,
    terms: &'a [(f64, Vec<f64>)],
}

impl LinearOperator for Augmented<'_> {
    fn nrows(&self) -> usize {
        self.a.nrows()
    }

    fn apply(&self, x: &[f64], y: &mut [f64]) {
        self.a.apply(x, y);
        for (coef, c) in self.terms {
            let s = coef * c.iter().zip(x).map(|(a, b)| a * b).sum::<f64>();
            for (yi, ci) in y.iter_mut().zip(c) {
                *yi += s * ci;
            }
        }
    }
}

/// Turns y = K⁻¹ b (in `b`) into (K + C D Cᵀ)⁻¹ b by the Woodbury identity:
/// x = y − Z (D⁻¹ + Cᵀ Z)⁻¹ Cᵀ y with Z = K⁻¹ C.
fn woodbury(lu: &SparseLu, terms: &[(f64, Vec<f64>)], b: &mut [f64]) {
    let k = terms.len();
    let z: Vec<Vec<f64>> = terms
        .iter()
        .map(|(_, c)| {
            let mut z = c.clone();
            lu.solve_in_place(&mut z);
            z
        })
        .collect();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    // S = D⁻¹ + Cᵀ Z (k × k) with the right-hand side Cᵀ y in its last column.
    let mut s = vec![vec![0.0; k + 1]; k];
    for i in 0..k {
        for j in 0..k {
            s[i][j] = dot(&terms[i].1, &z[j]) + if i == j { 1.0 / terms[i].0 } else { 0.0 };
        }
        s[i][k] = dot(&terms[i].1, b);
    }
    // Gaussian elimination with partial pivoting (k is the number of outlets).
    for col in 0..k {
        let piv = (col..k)
            .max_by(|&a, &b| s[a][col].abs().total_cmp(&s[b][col].abs()))
            .expect("non-empty");
        s.swap(col, piv);
        for row in col + 1..k {
            let f = s[row][col] / s[col][col];
            for j in col..=k {
                s[row][j] -= f * s[col][j];
            }
        }
    }
    let mut w = vec![0.0; k];
    for i in (0..k).rev() {
        let mut v = s[i][k];
        for j in i + 1..k {
            v -= s[i][j] * w[j];
        }
        w[i] = v / s[i][i];
    }
    for (zj, wj) in z.iter().zip(&w) {
        for (bi, zi) in b.iter_mut().zip(zj) {
            *bi -= wj * zi;
        }
    }
}

/// The fluid's residual and tangent within one Newton solve, for the driver.
struct FluidSystem<'s, L> {
    solver: &'s mut FluidSolver,
    /// The tangent (taken from the solver for the solve).
    matrix: SparseMatrix,
    /// The outlets' rank-one tangent terms of the last evaluation.
    rank_one: Vec<(f64, Vec<f64>)>,
    /// The residual on the Dirichlet dofs (the boundary reactions) of the last evaluation.
    reaction: Vec<f64>,
    fixed: Vec<usize>,
    zeros: Vec<f64>,
    levels: L,
    linear: LinearSolver,
    info: NewtonInfo,
}

impl<L: Fn(&[f64]) -> Levels> NonlinearSystem for FluidSystem<'_, L> {
    type Error = FluidError;

    fn residual_len(&self) -> usize {
        self.reaction.len()
    }

    /// R at the levels of `x`; the rows of Dirichlet dofs are kept as reactions and zeroed.
    fn residual(&mut self, x: &[f64], r: &mut [f64], tangent: bool) -> Result<f64, FluidError> {
        let t0 = Instant::now();
        let lv = (self.levels)(x);
        self.rank_one = self
            .solver
            .residual(&lv, tangent.then_some(&mut self.matrix), r)?;
        for &k in &self.fixed {
            self.reaction[k] = r[k];
            r[k] = 0.0;
        }
        self.info.assembly_seconds += t0.elapsed().as_secs_f64();
        Ok(0.0)
    }

    fn correction(&mut self, r: &[f64], dx: &mut [f64]) -> Result<(), FluidError> {
        let t1 = Instant::now();
        for (d, v) in dx.iter_mut().zip(r) {
            *d = -v;
        }
        apply_dirichlet(&mut self.matrix, dx, &self.fixed, &self.zeros);
        for (_, c) in &mut self.rank_one {
            for &k in &self.fixed {
                c[k] = 0.0;
            }
        }
        let lin = self
            .solver
            .solve_linear(&self.matrix, &self.rank_one, dx, self.linear)?;
        if let Some(k) = lin {
            self.info.linear_iterations.push(k);
        }
        if std::env::var_os("VALSALVA_FLUID_DEBUG").is_some() {
            eprintln!(
                "newton {}: |R| {:e}, linear {lin:?}, t {:.3}",
                self.info.linear_iterations.len(),
                self.norm(r),
                t1.elapsed().as_secs_f64()
            );
        }
        self.info.solve_seconds += t1.elapsed().as_secs_f64();
        Ok(())
    }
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

/// μ(∇u + ∇uᵀ)n at face point `q` for the coefficients `up` (4 per control point).
fn viscous_traction(ev: &ElementEval, q: usize, up: &[f64], mu: f64) -> [f64; 3] {
    let n = ev.normal(q);
    let g: [[f64; 3]; 3] = std::array::from_fn(|c| ev.interpolate_gradient(q, up, 4, c));
    std::array::from_fn(|i| (0..3).map(|j| mu * (g[i][j] + g[j][i]) * n[j]).sum())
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::verify::pipe;

    /// Probes at parametric points on faces, edges and corners that sit on knots give a
    /// linear velocity field exactly at the geometry's own point there.
    #[test]
    fn probes_on_knots_are_exact_for_linear_fields() {
        let mut s =
            FluidSolver::new(pipe(0.5, 1.0, 2, 4), Fluid::BLOOD, Stabilization::default()).unwrap();
        let lin = |x: [f64; 3]| [0.3 - x[2], 2.0 * x[0], 1.0 + x[1] - 0.5 * x[2]];
        s.set_initial(lin, |_| [0.0; 3]).unwrap();
        let mut worst = 0.0f64;
        for patch in [0, 1] {
            let vol = &s.mesh().patches()[patch];
            let mut ws = vol.workspace();
            let (lo, hi) = vol.knots()[2].domain();
            let mid = |a: f64, b: f64| 0.5 * (a + b);
            for xi in [
                [1.0, 0.5, mid(lo, hi)],
                [0.5, 1.0, hi],
                [0.0, 0.0, lo],
                [1.0, 1.0, mid(lo, hi)],
            ] {
                let (x, _) = vol.eval(xi, &mut ws);
                let (u, _) = s.probe_parametric(patch, xi).unwrap();
                let want = lin(x);
                for c in 0..3 {
                    worst = worst.max((u[c] - want[c]).abs());
                }
            }
        }
        assert!(worst < 1e-9, "{worst:e}");
    }

    /// Mass conservation of a generalized-α step at the level the residual is taken at:
    /// ∮ u_{n+αf}·n = 0 (the pressure test function 1 annihilates every stabilization term),
    /// with a radial wall velocity imposed by coefficients and both ends traction-free.
    #[test]
    fn a_step_conserves_mass_at_n_plus_alpha_f() {
        let mut s =
            FluidSolver::new(pipe(0.5, 1.0, 2, 4), Fluid::BLOOD, Stabilization::default()).unwrap();
        let wall = s.mesh().boundary_nodes("lumen").unwrap();
        let (x, _) = s.mesh().global_points();
        s.add_traction("inlet", 0.0, 0.5).unwrap();
        s.add_traction("outlet", 0.0, 0.5).unwrap();
        let ga = GenAlpha::from_rho_inf(0.5);
        let af = ga.alpha_f;
        let mut un = s.state().to_vec();
        for step in 0..3 {
            let v = 0.1 * (step + 1) as f64;
            let vals: Vec<[f64; 3]> = wall
                .iter()
                .map(|&a| {
                    let want = [v * x[a][0] / 0.5, v * x[a][1] / 0.5, 0.0];
                    std::array::from_fn(|c| un[4 * a + c] + (want[c] - un[4 * a + c]) / af)
                })
                .collect();
            s.set_velocity_values(&wall, &vals).unwrap();
            s.step(0.005, ga, &NewtonParams::default()).unwrap();
            let blend: Vec<f64> = un
                .iter()
                .zip(s.state())
                .map(|(a, b)| a + af * (b - a))
                .collect();
            let ends = s.flow_rate_of("inlet", &blend).unwrap()
                + s.flow_rate_of("outlet", &blend).unwrap();
            let side = s.flow_rate_of("lumen", &blend).unwrap();
            // (Gauss quadrature of the rational circle: 3e-7.)
            assert!(
                (side / (v * std::f64::consts::PI) - 1.0).abs() < 1e-6,
                "{side}"
            );
            // Exact up to the Gauss quadrature of the rational geometry (the divergence
            // theorem between volume and face rules): 3e-6 here.
            assert!(
                (ends + side).abs() < 1e-4 * side.abs(),
                "ends {ends}, wall {side}"
            );
            un = s.state().to_vec();
        }
    }

    /// The immersed terms' tangent (the two GEMMs per cut element) is the derivative of their
    /// residual: K v against central differences of R along v, for tilted normals and nonzero
    /// multipliers (with s_shell = 1 the volume terms do not depend on the surface, so the
    /// difference with and without it isolates the immersed part).
    #[test]
    fn immersed_tangent_matches_finite_differences() {
        let stab = Stabilization {
            s_shell: 1.0,
            ..Stabilization::default()
        };
        let mut s = FluidSolver::new(pipe(0.5, 1.0, 2, 2), Fluid::BLOOD, stab).unwrap();
        let mut pts = crate::verify::disk_points(0.4, 0.45, 3, 8, [0.05, -0.02, 0.1]);
        for (k, (n, l)) in pts.n.iter_mut().zip(&mut pts.lambda).enumerate() {
            let t = k as f64;
            let v = [0.4 * (0.7 * t).sin(), 0.3 * (1.3 * t).cos(), 1.0];
            let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            *n = v.map(|c| c / norm);
            *l = 5.0 * (0.9 * t).sin();
        }
        let nd = s.num_dofs();
        let up: Vec<f64> = (0..nd).map(|k| 0.3 * (0.37 * k as f64).sin()).collect();
        let v: Vec<f64> = (0..nd).map(|k| (1.1 * k as f64).cos()).collect();
        let eps = 1e-6;
        let shifted = |sign: f64| -> Vec<f64> {
            up.iter().zip(&v).map(|(a, b)| a + sign * eps * b).collect()
        };
        // (K v, central difference) of the full residual, with or without the surface.
        let measure = |s: &FluidSolver| -> (Vec<f64>, Vec<f64>) {
            let mut k = s.asm.matrix();
            let mut r = vec![0.0; nd];
            s.residual(&Levels::steady(up.clone()), Some(&mut k), &mut r)
                .unwrap();
            let mut kv = vec![0.0; nd];
            k.mul_vec(&v, &mut kv);
            let (mut rp, mut rm) = (vec![0.0; nd], vec![0.0; nd]);
            s.residual(&Levels::steady(shifted(1.0)), None, &mut rp)
                .unwrap();
            s.residual(&Levels::steady(shifted(-1.0)), None, &mut rm)
                .unwrap();
            let fd = rp
                .iter()
                .zip(&rm)
                .map(|(a, b)| (a - b) / (2.0 * eps))
                .collect();
            (kv, fd)
        };
        let (kv0, fd0) = measure(&s);
        assert!(
            s.set_immersed_multipliers(&[0.0]).is_err(),
            "no surface yet"
        );
        let np = pts.x.len();
        assert_eq!(s.set_immersed(pts, false).unwrap(), 0);
        assert!(s.set_immersed_multipliers(&vec![0.0; np + 1]).is_err());
        assert!(s.set_immersed_multipliers(&vec![f64::NAN; np]).is_err());
        let (kv1, fd1) = measure(&s);
        let kv: Vec<f64> = kv1.iter().zip(&kv0).map(|(a, b)| a - b).collect();
        let fd: Vec<f64> = fd1.iter().zip(&fd0).map(|(a, b)| a - b).collect();
        let norm = |x: &[f64]| x.iter().map(|a| a * a).sum::<f64>().sqrt();
        let diff: Vec<f64> = kv.iter().zip(&fd).map(|(a, b)| a - b).collect();
        assert!(norm(&kv) > 1.0, "the surface contributes: {}", norm(&kv));
        assert!(
            norm(&diff) < 1e-6 * norm(&kv),
            "{} against {}",
            norm(&diff),
            norm(&kv)
        );
    }
}
