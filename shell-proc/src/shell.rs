//! The discrete shell: NURBS patches, degrees of freedom, constraints, loads, assembly and the
//! Newton solves (static and generalized-α).
//!
//! Weak form (paper eq. 8, total Lagrangian, per unit reference midsurface area dA):
//! ```text
//! ∫ w·ρ t ü dA + ∫ δW(u; w) dA − ∫ w·(ρ t f + b) dA − ∫_Γ w·p n da − Σ w(x_k)·F_k − ∫_edge w·f_e ds = 0,
//! ```
//! δW = ∂W/∂q · δq with W the energy density of [`crate::kinematics`]. The follower pressure p
//! acts along the current unit normal n = a₁ × a₂/|a₁ × a₂| on the current area (p n da =
//! p (a₁ × a₂) dξ¹dξ²), so its tangent is the non-symmetric p (−[a₂]× R,₁ + [a₁]× R,₂).
//!
//! Unknowns: the displacement of every control point, 3 components, numbered through a map
//! that lets constraints tie components together: a `symmetry` edge ties the in-plane
//! components of the second row of control points to the first (the surface keeps meeting the
//! plane at a right angle) and fixes the normal one; a `merge` edge collapses a degenerate
//! edge (a pole) into one point; `clamped` fixes the first two rows; `pinned`/`fixed` the first
//! row (optionally only some components, e.g. a rigid diaphragm).

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::sync::Arc;

use faer::sparse::SymbolicSparseColMat;
use iga::assembly::{SparseMatrix, apply_dirichlet, pattern_from_lists};
use iga::krylov::{Gmres, GmresParams, Preconditioner};
use iga::multipatch::{Face, find};
use iga::quadrature::GaussLegendre;
use iga::solve::SparseLu;
use iga::surface::{NurbsSurface, SurfaceBasis};
use rayon::prelude::*;
use timeint::GenAlpha;
use timeint::second_order::{Levels, Tangent};

use crate::ShellError;
use crate::contact::{ContactParams, Pair, find_pairs, pair_response};
use crate::kinematics::{Reference, Section, V3, cross, energy_derivatives};

/// One patch of the shell with its named edges.
#[derive(Clone, Debug)]
pub struct Patch {
    /// Name (for errors and the case file).
    pub name: String,
    /// The reference midsurface.
    pub surface: NurbsSurface<3>,
    /// Named sets of edges (`u0, u1, v0, v1` are always known by those names).
    pub edges: BTreeMap<String, Vec<Face>>,
}

/// A constraint on an edge of a patch.
#[derive(Clone, Debug, PartialEq)]
pub enum Constraint {
    /// The listed components of the edge's control points are fixed (a pinned edge with
    /// all three, a rigid diaphragm with the two in its plane).
    Fixed {
        /// Patch name.
        patch: String,
        /// Edge name.
        edge: String,
        /// Components fixed (0, 1, 2).
        components: Vec<usize>,
    },
    /// The first two rows of control points are fixed: no displacement, no rotation. (For
    /// `Fixed` and `Clamped` the edge `*` means every control point of the patch: a rigid,
    /// fixed patch.)
    Clamped {
        /// Patch name.
        patch: String,
        /// Edge name.
        edge: String,
    },
    /// A symmetry plane x_axis = const through the edge: the axis component of the edge row is
    /// fixed and the other two components of the second row follow the first.
    Symmetry {
        /// Patch name.
        patch: String,
        /// Edge name.
        edge: String,
        /// The plane's normal axis.
        axis: usize,
    },
    /// A degenerate edge (all control points at one point, e.g. a pole) moves as one point.
    Merge {
        /// Patch name.
        patch: String,
        /// Edge name.
        edge: String,
    },
}

/// A point load at parametric coordinates of a patch.
#[derive(Clone, Debug, PartialEq)]
pub struct PointLoad {
    /// Patch index.
    pub patch: usize,
    /// (u, v).
    pub uv: [f64; 2],
    /// Force, dyn.
    pub force: V3,
}

/// A dead load per unit reference length along edges of a patch.
#[derive(Clone, Debug, PartialEq)]
pub struct EdgeLoad {
    /// Patch index.
    pub patch: usize,
    /// The edges.
    pub edges: Vec<Face>,
    /// Force per unit reference length, dyn/cm.
    pub force: V3,
}

/// A moment per unit reference length on edges of a patch about a fixed axis e: the work
/// conjugate of the rotation θ about e of the surface tangent a across the edge, with
/// ∂θ/∂a = (e × a)/(a·a) and ∂²θ/∂a² = [e]×/(a·a) − 2 (e × a)⊗a/(a·a)² (a ⊥ e: plane
/// bending; the load stays a pure moment however far the edge turns).
#[derive(Clone, Debug, PartialEq)]
pub struct EdgeMoment {
    /// Patch index.
    pub patch: usize,
    /// The edges.
    pub edges: Vec<Face>,
    /// The axis e (unit).
    pub axis: V3,
    /// Moment per unit reference length, dyn·cm/cm.
    pub moment: f64,
}

/// The leaflet–wall penalty of paper eq. 12 over a parametric box of a patch (the part of the
/// leaflet, or its fictitious extension, inside the artery wall):
/// ```text
/// + ∫ β_disp (w_sh − w_so)·(y_sh − y_so) dΓ,
/// ```
/// with the wall displacement y_so given at the box's quadrature points ([`Loads::wall`]:
/// zero in standalone runs, the artery's in coupled ones).
#[derive(Clone, Debug, PartialEq)]
pub struct WallPenalty {
    /// Patch index.
    pub patch: usize,
    /// [u₀, u₁] × [v₀, v₁].
    pub region: [[f64; 2]; 2],
    /// β_disp, dyn/cm³.
    pub beta: f64,
}

/// Loads of one solve.
#[derive(Clone, Debug, Default)]
pub struct Loads {
    /// Wall displacement at the penalty points ([`Shell::wall_points`]), 3 per point (none:
    /// zero).
    pub wall: Option<Vec<f64>>,
    /// Edge moments.
    pub moments: Vec<EdgeMoment>,
    /// Follower pressure along the current normal a₁ × a₂ (dyn/cm²), per patch (empty: none).
    pub pressure: Vec<f64>,
    /// Dead force per unit reference area (dyn/cm², e.g. a self-weight).
    pub area_force: V3,
    /// Point loads.
    pub points: Vec<PointLoad>,
    /// Edge loads.
    pub edges: Vec<EdgeLoad>,
    /// Forces at the quadrature points (3 per point, dyn, in [`Shell::quadrature_points`]
    /// order): how the immersed fluid acts.
    pub qp_forces: Option<Vec<f64>>,
}

/// Parameters of the Newton iteration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonParams {
    /// Iterations allowed.
    pub max_iterations: usize,
    /// Converged when ‖r‖ ≤ rtol ‖r₀‖ …
    pub rtol: f64,
    /// … or ‖r‖ ≤ atol (dyn) …
    pub atol: f64,
    /// … or the last correction ‖δu‖ ≤ dtol ‖u‖. (Also converged: a residual that fell by
    /// 1e6 and then stopped falling, the round-off floor.)
    pub dtol: f64,
}

impl Default for NewtonParams {
    fn default() -> Self {
        Self {
            max_iterations: 30,
            rtol: 1e-10,
            atol: 1e-12,
            dtol: 1e-12,
        }
    }
}

/// What a Newton solve did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NewtonInfo {
    /// ‖r‖ (free dofs) before each correction, and after the last.
    pub residuals: Vec<f64>,
    /// Seconds in assembly and in the linear solves.
    pub seconds: (f64, f64),
}

pub use timeint::second_order::{State, predict};

#[derive(Clone, Copy, Debug)]
enum Time<'a> {
    Static,
    Dynamic {
        prev: &'a State,
        dt: f64,
        alpha: GenAlpha,
    },
}

struct Element {
    patch: usize,
    span: [usize; 2],
    /// Global control points.
    nodes: Vec<usize>,
    /// Unknown per (node, component), or `usize::MAX` for none (never: every component has one).
    dofs: Vec<usize>,
    /// Its quadrature points.
    qps: std::ops::Range<usize>,
    /// Position in the value array of every (row, column) of the element matrix.
    map: Vec<usize>,
}

struct QuadPoint {
    /// R, R_u, R_v, R_uu, R_vv, R_uv per local function.
    basis: [Vec<f64>; 6],
    reference: Reference,
    /// Gauss weight × parametric Jacobian (dξ¹dξ²).
    w: f64,
    /// Parametric position.
    uv: [f64; 2],
}

/// The discrete shell.
pub struct Shell {
    patches: Vec<Patch>,
    offsets: Vec<usize>,
    num_nodes: usize,
    section: Section,
    rho: f64,
    damping: f64,
    /// Reference positions of the control points.
    x0: Vec<V3>,
    /// Unknown of each (node, component).
    dof_of: Vec<usize>,
    num_dofs: usize,
    fixed: Vec<usize>,
    /// Whether each unknown is fixed.
    is_fixed: Vec<bool>,
    elements: Vec<Element>,
    qps: Vec<QuadPoint>,
    pattern: Arc<SymbolicSparseColMat<usize>>,
    k: SparseMatrix,
    mass: SparseMatrix,
    lu: Option<SparseLu>,
    local_k: Vec<Vec<f64>>,
    local_f: Vec<Vec<f64>>,
    contact: Option<ContactParams>,
    /// Element of each quadrature point.
    qp_elem: Vec<usize>,
    /// Reference position of each quadrature point.
    qp_ref: Vec<V3>,
    /// Patch of each quadrature point.
    qp_patch: Vec<usize>,
    /// Element pairs the pattern couples (contact).
    coupled: BTreeSet<(usize, usize)>,
    /// The active contact pairs of the last residual evaluation.
    pairs: Vec<Pair>,
    /// Scatter maps of the element pairs in contact (for the current pattern).
    contact_maps: HashMap<(usize, usize), Vec<usize>>,
    timing: Timing,
    /// Leaflet–wall penalty points: (quadrature point, β).
    wall_qps: Vec<(usize, f64)>,
    /// `lu` holds a numeric factor of an earlier tangent of the current pattern.
    factored: bool,
    /// The last GMRES was slow: factor at the next solve.
    refactor: bool,
}

/// GMRES iterations with a stale factor beyond which the next solve refactors.
const REFACTOR_AFTER: usize = 10;

/// The LU factor of an earlier tangent as a preconditioner.
struct LuPre<'a>(&'a SparseLu);

impl Preconditioner for LuPre<'_> {
    fn apply(&self, r: &[f64], z: &mut [f64]) {
        z.copy_from_slice(r);
        self.0.solve_in_place(z);
        iga::clear_upper_simd_state();
    }
}

/// Seconds spent so far, by part (see [`Shell::timing`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timing {
    /// Element residuals and tangents, and their scatter.
    pub assembly: f64,
    /// Contact search, pair residuals and tangents.
    pub contact: f64,
    /// Factorizations and solves.
    pub solve: f64,
}

impl Shell {
    /// A shell of `patches` with `section`, density `rho` (g/cm³), mass-proportional damping
    /// `damping` (s⁻¹) and `constraints`.
    ///
    /// # Errors
    /// [`ShellError::Parameter`] for unknown patches or edges, bad axes or components, an edge
    /// to merge that is not degenerate; [`ShellError::Element`] for a degenerate reference
    /// element or a patch of degree < 2 (Kirchhoff–Love needs C¹ inside a patch).
    pub fn new(
        patches: Vec<Patch>,
        section: Section,
        rho: f64,
        damping: f64,
        constraints: &[Constraint],
    ) -> Result<Self, ShellError> {
        if patches.is_empty() {
            return Err(ShellError::param("patches", "no patches".into()));
        }
        if !(rho >= 0.0 && damping >= 0.0) {
            return Err(ShellError::param(
                "density",
                format!("density {rho} and damping {damping} must be ≥ 0"),
            ));
        }
        if !(section.thickness.is_finite() && section.thickness > 0.0) {
            return Err(ShellError::param(
                "thickness",
                format!("must be positive, got {}", section.thickness),
            ));
        }
        let mut offsets = Vec::new();
        let mut x0 = Vec::new();
        for p in &patches {
            let (ku, kv) = p.surface.knot_vectors();
            for (d, k) in [ku, kv].iter().enumerate() {
                if k.degree() < 2 {
                    return Err(ShellError::param(
                        &format!("patch `{}`", p.name),
                        format!(
                            "degree {} in direction {d}: Kirchhoff–Love shells need at least quadratic (C¹) splines",
                            k.degree()
                        ),
                    ));
                }
                let p_deg = k.degree();
                for (s, _, _) in k.elements() {
                    // Interior knots of multiplicity p break C¹.
                    let t = k.knots()[s];
                    let mult = k.knots().iter().filter(|x| **x == t).count();
                    if s > p_deg && mult >= p_deg {
                        return Err(ShellError::param(
                            &format!("patch `{}`", p.name),
                            format!(
                                "knot {t} of direction {d} has multiplicity {mult}: the surface is only C⁰ there, Kirchhoff–Love needs C¹"
                            ),
                        ));
                    }
                }
            }
            offsets.push(x0.len());
            x0.extend_from_slice(p.surface.points());
        }
        let num_nodes = x0.len();
        // Constraints: ties by union–find over (node, component), fixed components.
        let mut parent: Vec<usize> = (0..3 * num_nodes).collect();
        let mut fixed_nc: Vec<usize> = Vec::new();
        let patch_of = |name: &str| -> Result<usize, ShellError> {
            patches.iter().position(|p| p.name == name).ok_or_else(|| {
                ShellError::param(
                    "constraint.patch",
                    format!(
                        "no patch `{name}` (the shell has {})",
                        patches
                            .iter()
                            .map(|p| p.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )
            })
        };
        for (k, c) in constraints.iter().enumerate() {
            let field = format!("constraint[{k}]");
            let (pname, ename) = match c {
                Constraint::Fixed { patch, edge, .. }
                | Constraint::Clamped { patch, edge }
                | Constraint::Symmetry { patch, edge, .. }
                | Constraint::Merge { patch, edge } => (patch, edge),
            };
            let pi = patch_of(pname)?;
            let whole = ename == "*";
            if whole && !matches!(c, Constraint::Fixed { .. } | Constraint::Clamped { .. }) {
                return Err(ShellError::param(
                    &format!("{field}.edge"),
                    "`*` (every control point) is only for fixed or clamped".into(),
                ));
            }
            let faces = if whole {
                Vec::new()
            } else {
                edge_faces(&patches[pi], ename)
                    .map_err(|d| ShellError::param(&format!("{field}.edge"), d))?
            };
            let all: Vec<usize> = (0..patches[pi].surface.points().len())
                .map(|i| i + offsets[pi])
                .collect();
            let rows = |depth: usize| -> Vec<Vec<usize>> {
                if whole {
                    return vec![all.clone(); depth];
                }
                faces
                    .iter()
                    .flat_map(|f| edge_rows(&patches[pi].surface, *f, depth))
                    .map(|r| r.into_iter().map(|i| i + offsets[pi]).collect())
                    .collect()
            };
            match c {
                Constraint::Fixed { components, .. } => {
                    if let Some(bad) = components.iter().find(|c| **c > 2) {
                        return Err(ShellError::param(
                            &format!("{field}.components"),
                            format!("component {bad}: must be 0, 1 or 2"),
                        ));
                    }
                    for row in rows(1) {
                        for n in row {
                            fixed_nc.extend(components.iter().map(|c| 3 * n + c));
                        }
                    }
                }
                Constraint::Clamped { .. } => {
                    for row in rows(2) {
                        for n in row {
                            fixed_nc.extend((0..3).map(|c| 3 * n + c));
                        }
                    }
                }
                Constraint::Symmetry { axis, .. } => {
                    if *axis > 2 {
                        return Err(ShellError::param(
                            &format!("{field}.axis"),
                            format!("must be 0, 1 or 2, got {axis}"),
                        ));
                    }
                    for pair in rows(2).chunks(2) {
                        let (first, second) = (&pair[0], &pair[1]);
                        for (&a, &b) in first.iter().zip(second) {
                            fixed_nc.push(3 * a + axis);
                            for c in (0..3).filter(|c| c != axis) {
                                let (ra, rb) =
                                    (find(&mut parent, 3 * a + c), find(&mut parent, 3 * b + c));
                                parent[rb] = ra;
                            }
                        }
                    }
                }
                Constraint::Merge { .. } => {
                    let all: Vec<usize> = rows(1).concat();
                    let p0 = x0[all[0]];
                    let size = bbox_size(&x0);
                    if let Some(&far) = all.iter().find(|&&n| dist(&x0[n], &p0) > 1e-10 * size) {
                        return Err(ShellError::param(
                            &format!("{field}.edge"),
                            format!(
                                "edge `{ename}` of patch `{pname}` is not degenerate: control point {:?} differs from {p0:?}",
                                x0[far]
                            ),
                        ));
                    }
                    for &n in &all[1..] {
                        for c in 0..3 {
                            let (ra, rb) = (
                                find(&mut parent, 3 * all[0] + c),
                                find(&mut parent, 3 * n + c),
                            );
                            parent[rb] = ra;
                        }
                    }
                }
            }
        }
        let mut dof_of = vec![usize::MAX; 3 * num_nodes];
        let mut root_dof: BTreeMap<usize, usize> = BTreeMap::new();
        for i in 0..3 * num_nodes {
            let r = find(&mut parent, i);
            let next = root_dof.len();
            dof_of[i] = *root_dof.entry(r).or_insert(next);
        }
        let num_dofs = root_dof.len();
        let mut fixed: Vec<usize> = fixed_nc.iter().map(|&i| dof_of[i]).collect();
        fixed.sort_unstable();
        fixed.dedup();
        let mut is_fixed = vec![false; num_dofs];
        for &d in &fixed {
            is_fixed[d] = true;
        }
        // Elements and quadrature points.
        let mut elements = Vec::new();
        let mut qps = Vec::new();
        for (pi, p) in patches.iter().enumerate() {
            let s = &p.surface;
            let (ku, kv) = s.knot_vectors();
            let (gu, gv) = (
                GaussLegendre::new(ku.degree() + 1),
                GaussLegendre::new(kv.degree() + 1),
            );
            let mut ws = s.workspace(2);
            let mut b = SurfaceBasis::default();
            let spans_u: Vec<_> = ku.elements().collect();
            let spans_v: Vec<_> = kv.elements().collect();
            for &(sv, v0, v1) in &spans_v {
                for &(su, u0, u1) in &spans_u {
                    let start = qps.len();
                    let mut nodes = Vec::new();
                    for (iv, (&xv, &wv)) in gv.nodes.iter().zip(&gv.weights).enumerate() {
                        for (iu, (&xu, &wu)) in gu.nodes.iter().zip(&gu.weights).enumerate() {
                            let u = u0 + 0.5 * (xu + 1.0) * (u1 - u0);
                            let v = v0 + 0.5 * (xv + 1.0) * (v1 - v0);
                            s.basis_with(u, v, &mut ws, &mut b);
                            if iu == 0 && iv == 0 {
                                nodes = b.index.iter().map(|i| i + offsets[pi]).collect();
                            }
                            let q = geometric_q(&b, &x0, offsets[pi], None);
                            let reference =
                                Reference::new(&q).map_err(|e| ShellError::Element {
                                    patch: p.name.clone(),
                                    element: [su, sv],
                                    detail: e.to_string(),
                                })?;
                            qps.push(QuadPoint {
                                basis: b.d.clone(),
                                reference,
                                w: wu * wv * 0.25 * (u1 - u0) * (v1 - v0),
                                uv: [u, v],
                            });
                        }
                    }
                    let dofs = nodes
                        .iter()
                        .flat_map(|n| (0..3).map(move |c| 3 * n + c))
                        .map(|i| dof_of[i])
                        .collect();
                    elements.push(Element {
                        patch: pi,
                        span: [su, sv],
                        nodes,
                        dofs,
                        qps: start..qps.len(),
                        map: Vec::new(),
                    });
                }
            }
        }
        let pattern = pattern_from_lists(num_dofs, 1, elements.iter().map(|e| e.dofs.as_slice()));
        for el in &mut elements {
            el.map = scatter_map(&pattern, &el.dofs);
        }
        let k = SparseMatrix::zeros(pattern.clone());
        let mut qp_elem = vec![0; qps.len()];
        let mut qp_ref = vec![[0.0; 3]; qps.len()];
        for (e, el) in elements.iter().enumerate() {
            for q in el.qps.clone() {
                qp_elem[q] = e;
                for (a, &n) in el.nodes.iter().enumerate() {
                    for c in 0..3 {
                        qp_ref[q][c] += qps[q].basis[0][a] * x0[n][c];
                    }
                }
            }
        }
        let qp_patch = qp_elem.iter().map(|&e| elements[e].patch).collect();
        let mut shell = Self {
            contact: None,
            qp_patch,
            qp_elem,
            qp_ref,
            coupled: BTreeSet::new(),
            pairs: Vec::new(),
            contact_maps: HashMap::new(),
            timing: Timing::default(),
            wall_qps: Vec::new(),
            factored: false,
            refactor: false,
            patches,
            offsets,
            num_nodes,
            section,
            rho,
            damping,
            x0,
            dof_of,
            num_dofs,
            fixed,
            is_fixed,
            local_k: elements
                .iter()
                .map(|e| vec![0.0; e.dofs.len().pow(2)])
                .collect(),
            local_f: elements.iter().map(|e| vec![0.0; e.dofs.len()]).collect(),
            elements,
            qps,
            mass: k.clone(),
            k,
            pattern,
            lu: None,
        };
        shell.assemble_mass();
        Ok(shell)
    }

    /// Sets the leaflet–wall penalty regions (replacing earlier ones).
    ///
    /// # Errors
    /// A patch that does not exist, β ≤ 0, or a region that holds no quadrature point.
    pub fn set_wall_penalty(&mut self, regions: &[WallPenalty]) -> Result<(), ShellError> {
        let mut pts = Vec::new();
        for (k, w) in regions.iter().enumerate() {
            if w.patch >= self.patches.len() {
                return Err(ShellError::param(
                    &format!("attach[{k}].patch"),
                    format!("no patch {}", w.patch),
                ));
            }
            if !(w.beta > 0.0 && w.beta.is_finite()) {
                return Err(ShellError::param(
                    &format!("attach[{k}].beta"),
                    format!("must be positive, got {}", w.beta),
                ));
            }
            let before = pts.len();
            for el in &self.elements {
                if el.patch != w.patch {
                    continue;
                }
                for q in el.qps.clone() {
                    let uv = self.qps[q].uv;
                    if (w.region[0][0]..=w.region[0][1]).contains(&uv[0])
                        && (w.region[1][0]..=w.region[1][1]).contains(&uv[1])
                    {
                        pts.push((q, w.beta));
                    }
                }
            }
            if pts.len() == before {
                return Err(ShellError::param(
                    &format!("attach[{k}].region"),
                    format!(
                        "{:?} holds no quadrature point of patch `{}`",
                        w.region, self.patches[w.patch].name
                    ),
                ));
            }
        }
        self.wall_qps = pts;
        Ok(())
    }

    /// Reference positions of the leaflet–wall penalty points (where the artery reports its
    /// displacement).
    pub fn wall_points(&self) -> Vec<V3> {
        self.wall_qps.iter().map(|&(q, _)| self.qp_ref[q]).collect()
    }

    /// The penalty forces on the wall at its points, β (y_sh − y_so) dA (3 per point), for
    /// shell displacement `u` and wall displacement `wall` (none: zero).
    pub fn wall_forces(&self, u: &[f64], wall: Option<&[f64]>) -> Vec<f64> {
        let y = self.quadrature_values(u);
        let mut f = Vec::with_capacity(3 * self.wall_qps.len());
        for (k, &(q, beta)) in self.wall_qps.iter().enumerate() {
            let da = self.qps[q].w * self.qps[q].reference.area;
            for c in 0..3 {
                let ys = wall.map_or(0.0, |w| w[3 * k + c]);
                f.push(beta * (y[q][c] - ys) * da);
            }
        }
        f
    }

    /// Adds the penalty's residual (and tangent).
    fn add_wall_penalty(
        &mut self,
        u: &[f64],
        wall: Option<&[f64]>,
        tangent: bool,
        r: &mut [f64],
    ) -> f64 {
        let mut energy = 0.0;
        for k in 0..self.wall_qps.len() {
            let (q, beta) = self.wall_qps[k];
            let el = &self.elements[self.qp_elem[q]];
            let qp = &self.qps[q];
            let da = qp.w * qp.reference.area;
            let mut y = [0.0; 3];
            for (a, &n) in el.nodes.iter().enumerate() {
                for c in 0..3 {
                    y[c] += qp.basis[0][a] * u[3 * n + c];
                }
            }
            let gap: V3 = std::array::from_fn(|c| y[c] - wall.map_or(0.0, |w| w[3 * k + c]));
            energy += 0.5 * beta * da * (gap[0] * gap[0] + gap[1] * gap[1] + gap[2] * gap[2]);
            for (a, &n) in el.nodes.iter().enumerate() {
                for c in 0..3 {
                    r[self.dof_of[3 * n + c]] += beta * da * qp.basis[0][a] * gap[c];
                }
            }
            if tangent {
                let nb = el.nodes.len();
                let n3 = 3 * nb;
                let mut ke = vec![0.0; n3 * n3];
                for a in 0..nb {
                    for b in 0..nb {
                        let v = beta * da * qp.basis[0][a] * qp.basis[0][b];
                        for c in 0..3 {
                            ke[(3 * a + c) * n3 + 3 * b + c] = v;
                        }
                    }
                }
                for (kk, &pos) in el.map.iter().enumerate() {
                    self.k.values_mut()[pos] += ke[kk];
                }
            }
        }
        energy
    }

    /// ‖r‖ over the unknowns that are not fixed.
    fn free_norm(&self, r: &[f64]) -> f64 {
        r.iter()
            .zip(&self.is_fixed)
            .filter(|(_, f)| !**f)
            .map(|(x, _)| x * x)
            .sum::<f64>()
            .sqrt()
    }

    /// The time spent so far in assembly, contact and linear solves.
    pub fn timing(&self) -> Timing {
        self.timing
    }

    /// Resets the timing counters.
    pub fn reset_timing(&mut self) {
        self.timing = Timing::default();
    }

    /// One Newton iteration of a generalized-α step (residual and tangent assembly, contact,
    /// factorization, solve, update of `next.u`), converged or not: for profiling.
    ///
    /// # Errors
    /// Degenerate elements, factorization failures.
    pub fn step_iteration(
        &mut self,
        prev: &State,
        next: &mut State,
        dt: f64,
        alpha: GenAlpha,
        loads: &Loads,
    ) -> Result<NewtonInfo, ShellError> {
        let params = NewtonParams {
            max_iterations: 1,
            rtol: 0.0,
            atol: 0.0,
            dtol: 0.0,
        };
        match self.newton(
            &mut next.u,
            loads,
            &params,
            Time::Dynamic { prev, dt, alpha },
        ) {
            Err(ShellError::Newton { residuals, .. }) => Ok(NewtonInfo {
                residuals,
                seconds: (0.0, 0.0),
            }),
            other => other,
        }
    }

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
        let x = self.quadrature_positions(u);
        let (normals, w) = self.quadrature_normals(u);
        let cell: Vec<f64> = w
            .iter()
            .map(|w| w.sqrt() * std::f64::consts::FRAC_1_SQRT_2)
            .collect();
        let on =
            crate::contact::near_surface(&x, &normals, &cell, &self.qp_patch, &self.qp_ref, &cp);
        for (q, &c) in on.iter().enumerate() {
            if c {
                let qp = &self.qps[q];
                area[self.elements[self.qp_elem[q]].patch] += qp.w * qp.reference.area;
            }
        }
        area
    }

    /// Von Mises of the midsurface Cauchy stress at each quadrature point, dyn/cm²: with the
    /// midsurface S^αβ (ξ₃ = 0), σ = S^αβ a_α ⊗ a_β / J in the tangent plane (J = 1 for the
    /// incompressible models, the area ratio for St. Venant–Kirchhoff), then
    /// √(σ₁² − σ₁σ₂ + σ₂²) of its principal values.
    ///
    /// # Errors
    /// A degenerate point.
    pub fn von_mises(&self, u: &[f64]) -> Result<Vec<f64>, ShellError> {
        let mut out = vec![0.0; self.qps.len()];
        for el in &self.elements {
            for q in el.qps.clone() {
                let qp = &self.qps[q];
                let mut qv = [[0.0; 3]; 5];
                for (a, &n) in el.nodes.iter().enumerate() {
                    for r in 0..5 {
                        for c in 0..3 {
                            qv[r][c] += qp.basis[r + 1][a] * (self.x0[n][c] + u[3 * n + c]);
                        }
                    }
                }
                let (st, _, len) = crate::kinematics::strains(&qp.reference, &qv);
                let (_, sv, _) = self.section.material.evaluate(
                    &qp.reference.metric,
                    &qp.reference.metric_inv,
                    &[st[0], st[1], st[2]],
                )?;
                let j = if self.section.material.is_incompressible() {
                    1.0
                } else {
                    len / qp.reference.area
                };
                // σ in the orthonormal tangent basis (e₁ = a₁/|a₁|, e₂ ⊥ in the plane).
                let (a1, a2) = (qv[0], qv[1]);
                let l1 = (a1[0] * a1[0] + a1[1] * a1[1] + a1[2] * a1[2]).sqrt();
                let e1 = a1.map(|x| x / l1);
                let nrm = cross(&a1, &a2).map(|x| x / len);
                let e2 = cross(&nrm, &e1);
                let comp = |a: &V3, e: &V3| a[0] * e[0] + a[1] * e[1] + a[2] * e[2];
                let g = [
                    [comp(&a1, &e1), comp(&a1, &e2)],
                    [comp(&a2, &e1), comp(&a2, &e2)],
                ];
                let sm = [[sv[0], sv[2]], [sv[2], sv[1]]];
                let mut sig = [[0.0; 2]; 2];
                for i in 0..2 {
                    for k in 0..2 {
                        for a in 0..2 {
                            for b in 0..2 {
                                sig[i][k] += sm[a][b] * g[a][i] * g[b][k] / j;
                            }
                        }
                    }
                }
                let (m, d) = (
                    0.5 * (sig[0][0] + sig[1][1]),
                    (0.25 * (sig[0][0] - sig[1][1]).powi(2) + sig[0][1] * sig[0][1]).sqrt(),
                );
                let (s1, s2) = (m + d, m - d);
                out[q] = (s1 * s1 - s1 * s2 + s2 * s2).sqrt();
            }
        }
        Ok(out)
    }

    /// Quadrature-point values lumped onto the control points: c_A = Σ_q R_A w_q f_q / Σ_q R_A w_q.
    pub fn lump(&self, f: &[f64]) -> Vec<f64> {
        let mut num = vec![0.0; self.num_nodes];
        let mut den = vec![0.0; self.num_nodes];
        for el in &self.elements {
            for q in el.qps.clone() {
                let w = self.qps[q].w * self.qps[q].reference.area;
                for (a, &n) in el.nodes.iter().enumerate() {
                    let r = self.qps[q].basis[0][a] * w;
                    num[n] += r * f[q];
                    den[n] += r;
                }
            }
        }
        num.iter()
            .zip(&den)
            .map(|(a, b)| if *b != 0.0 { a / b } else { 0.0 })
            .collect()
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

    /// A node-space field (3 per control point) at the quadrature points.
    pub fn quadrature_values(&self, f: &[f64]) -> Vec<V3> {
        let mut x = vec![[0.0; 3]; self.qps.len()];
        for el in &self.elements {
            for q in el.qps.clone() {
                for (a, &n) in el.nodes.iter().enumerate() {
                    let r = self.qps[q].basis[0][a];
                    for c in 0..3 {
                        x[q][c] += r * f[3 * n + c];
                    }
                }
            }
        }
        x
    }

    /// Current unit normals a₁ × a₂/|a₁ × a₂| and area weights |a₁ × a₂| dξ¹dξ² at the
    /// quadrature points.
    pub fn quadrature_normals(&self, u: &[f64]) -> (Vec<V3>, Vec<f64>) {
        let mut normals = vec![[0.0; 3]; self.qps.len()];
        let mut weights = vec![0.0; self.qps.len()];
        for el in &self.elements {
            for q in el.qps.clone() {
                let (mut a1, mut a2) = ([0.0; 3], [0.0; 3]);
                for (a, &n) in el.nodes.iter().enumerate() {
                    let (ru, rv) = (self.qps[q].basis[1][a], self.qps[q].basis[2][a]);
                    for c in 0..3 {
                        let x = self.x0[n][c] + u[3 * n + c];
                        a1[c] += ru * x;
                        a2[c] += rv * x;
                    }
                }
                let at = cross(&a1, &a2);
                let len = (at[0] * at[0] + at[1] * at[1] + at[2] * at[2]).sqrt();
                normals[q] = at.map(|x| x / len);
                weights[q] = len * self.qps[q].w;
            }
        }
        (normals, weights)
    }

    /// Current positions of the quadrature points.
    pub fn quadrature_positions(&self, u: &[f64]) -> Vec<V3> {
        let mut x = self.qp_ref.clone();
        for el in &self.elements {
            for q in el.qps.clone() {
                for (a, &n) in el.nodes.iter().enumerate() {
                    let r = self.qps[q].basis[0][a];
                    for c in 0..3 {
                        x[q][c] += r * u[3 * n + c];
                    }
                }
            }
        }
        x
    }

    /// Rebuilds the pattern (elements and the coupled element pairs), the scatter maps, the
    /// mass matrix, and forgets the factorization.
    fn rebuild_pattern(&mut self) {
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
        self.lu = None;
        self.factored = false;
        self.assemble_mass();
    }

    /// Finds the contact pairs at `u` (into `self.pairs`); returns the quadrature-point
    /// positions.
    fn search_contact(&mut self, u: &[f64], cp: &ContactParams) -> Vec<V3> {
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
    fn add_contact(&mut self, u: &[f64], tangent: bool, r: &mut [f64]) -> f64 {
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

    /// Adds −∫ m θ ds's gradient (and Hessian) into `r` (and `self.k`).
    fn add_edge_moment(&mut self, em: &EdgeMoment, u: &[f64], tangent: bool, r: &mut [f64]) {
        let s = &self.patches[em.patch].surface;
        let off = self.offsets[em.patch];
        let (ku, kv) = s.knot_vectors();
        let mut ws = s.workspace(2);
        let mut b = SurfaceBasis::default();
        let e = em.axis;
        for f in &em.edges {
            let (along, fixed) = if f.dir == 0 { (kv, ku) } else { (ku, kv) };
            let (lo, hi) = fixed.domain();
            let at = if f.upper { hi } else { lo };
            let g = GaussLegendre::new(along.degree() + 2);
            // Derivative across the edge and along it.
            let (dn, dt) = if f.dir == 0 { (1, 2) } else { (2, 1) };
            for (_, a0, a1) in along.elements() {
                for (&x, &w) in g.nodes.iter().zip(&g.weights) {
                    let t = a0 + 0.5 * (x + 1.0) * (a1 - a0);
                    let (uu, vv) = if f.dir == 0 { (at, t) } else { (t, at) };
                    s.basis_with(uu, vv, &mut ws, &mut b);
                    let (mut a, mut tan0) = ([0.0; 3], [0.0; 3]);
                    for (k, &i) in b.index.iter().enumerate() {
                        let n = i + off;
                        for c in 0..3 {
                            a[c] += b.d[dn][k] * (self.x0[n][c] + u[3 * n + c]);
                            tan0[c] += b.d[dt][k] * self.x0[n][c];
                        }
                    }
                    let ds = (tan0[0] * tan0[0] + tan0[1] * tan0[1] + tan0[2] * tan0[2]).sqrt()
                        * w
                        * 0.5
                        * (a1 - a0);
                    let aa = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
                    let exa = cross(&e, &a);
                    let md = em.moment * ds;
                    let nodes: Vec<usize> = b.index.iter().map(|i| i + off).collect();
                    for (k, &n) in nodes.iter().enumerate() {
                        for c in 0..3 {
                            r[self.dof_of[3 * n + c]] -= md * b.d[dn][k] * exa[c] / aa;
                        }
                    }
                    if tangent {
                        let sk = skew_pos(&e);
                        let h: [[f64; 3]; 3] = std::array::from_fn(|i| {
                            std::array::from_fn(|j| sk[i][j] / aa - 2.0 * exa[i] * a[j] / (aa * aa))
                        });
                        let nb = nodes.len();
                        let n3 = 3 * nb;
                        let mut ke = vec![0.0; n3 * n3];
                        for p in 0..nb {
                            for q in 0..nb {
                                let sc = -md * b.d[dn][p] * b.d[dn][q];
                                for i in 0..3 {
                                    for j in 0..3 {
                                        ke[(3 * p + i) * n3 + 3 * q + j] = sc * h[i][j];
                                    }
                                }
                            }
                        }
                        let dofs: Vec<usize> = nodes
                            .iter()
                            .flat_map(|&n| (0..3).map(move |c| 3 * n + c))
                            .map(|i| self.dof_of[i])
                            .collect();
                        self.k.add_dense(&dofs, &ke);
                    }
                }
            }
        }
    }

    /// The patches.
    pub fn patches(&self) -> &[Patch] {
        &self.patches
    }

    /// Number of control points (3 displacement values each).
    pub fn num_nodes(&self) -> usize {
        self.num_nodes
    }

    /// Number of unknowns after ties.
    pub fn num_dofs(&self) -> usize {
        self.num_dofs
    }

    /// Number of elements.
    pub fn num_elements(&self) -> usize {
        self.elements.len()
    }

    /// Reference control points.
    pub fn reference_points(&self) -> &[V3] {
        &self.x0
    }

    /// The first global control point of each patch.
    pub fn offsets(&self) -> &[usize] {
        &self.offsets
    }

    /// The section.
    pub fn section(&self) -> &Section {
        &self.section
    }

    /// Quadrature points: (patch, (u, v), reference area weight dA).
    pub fn quadrature_points(&self) -> impl Iterator<Item = (usize, [f64; 2], f64)> + '_ {
        self.elements.iter().flat_map(move |e| {
            self.qps[e.qps.clone()]
                .iter()
                .map(move |q| (e.patch, q.uv, q.w * q.reference.area))
        })
    }

    /// Number of quadrature points.
    pub fn num_quadrature_points(&self) -> usize {
        self.qps.len()
    }

    /// Position and displacement at (u, v) of patch `patch` for control-point displacements `u`.
    pub fn point(&self, patch: usize, uv: [f64; 2], u: &[f64]) -> (V3, V3) {
        let s = &self.patches[patch].surface;
        let mut ws = s.workspace(2);
        let mut b = SurfaceBasis::default();
        s.basis_with(uv[0], uv[1], &mut ws, &mut b);
        let mut x = [0.0; 3];
        let mut d = [0.0; 3];
        for (i, r) in b.index.iter().zip(&b.d[0]) {
            let n = i + self.offsets[patch];
            for c in 0..3 {
                x[c] += r * self.x0[n][c];
                d[c] += r * u[3 * n + c];
            }
        }
        (x, d)
    }

    /// Scatters an unknown-space vector to the (node, component) displacement vector.
    fn expand(&self, x: &[f64], u: &mut [f64]) {
        for (i, ui) in u.iter_mut().enumerate() {
            *ui = x[self.dof_of[i]];
        }
    }

    fn assemble_mass(&mut self) {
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
    fn assemble(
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

    /// Node space → unknown space (one representative per unknown).
    fn compress(&self, u: &[f64]) -> Vec<f64> {
        let mut x = vec![0.0; self.num_dofs];
        for (i, &d) in self.dof_of.iter().enumerate() {
            x[d] = u[i];
        }
        x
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

    /// The unknown of each (node, component).
    pub fn dof_map(&self) -> &[usize] {
        &self.dof_of
    }

    /// The fixed unknowns.
    pub fn fixed(&self) -> &[usize] {
        &self.fixed
    }

    /// Static equilibrium under `loads` from the initial guess `u` (node space, updated).
    ///
    /// # Errors
    /// [`ShellError::Newton`] with the residual history; degenerate elements.
    pub fn solve_static(
        &mut self,
        u: &mut [f64],
        loads: &Loads,
        params: &NewtonParams,
    ) -> Result<NewtonInfo, ShellError> {
        self.newton(u, loads, params, Time::Static)
    }

    /// The linear solution: one Newton correction from the reference configuration.
    ///
    /// # Errors
    /// As [`solve_static`](Self::solve_static).
    pub fn solve_linear(&mut self, loads: &Loads) -> Result<Vec<f64>, ShellError> {
        let mut u = vec![0.0; 3 * self.num_nodes];
        let params = NewtonParams {
            max_iterations: 1,
            rtol: 0.0,
            atol: 0.0,
            dtol: 0.0,
        };
        match self.newton(&mut u, loads, &params, Time::Static) {
            Ok(_) | Err(ShellError::Newton { .. }) => Ok(u),
            Err(e) => Err(e),
        }
    }

    /// Solves K x = b in place (constraints applied to K and b). The LU factor of an earlier
    /// tangent (same pattern) preconditions GMRES on this one — the Newton step stays that of
    /// the current tangent, to 1e-10 — and is refreshed when GMRES needs more than
    /// [`REFACTOR_AFTER`] iterations or fails; a new pattern (contact) is analysed anew.
    fn linear_solve(&mut self, b: &mut [f64]) -> Result<(), ShellError> {
        if let Some(lu) = self.lu.as_ref().filter(|_| self.factored && !self.refactor) {
            let mut gmres = Gmres::new(GmresParams {
                restart: 40,
                rtol: 1e-10,
                atol: 0.0,
                max_iter: 40,
            });
            let mut x = vec![0.0; b.len()];
            let res = gmres.solve(&self.k, &LuPre(lu), b, &mut x);
            iga::clear_upper_simd_state();
            if let Ok(info) = res {
                self.refactor = info.iterations > REFACTOR_AFTER;
                b.copy_from_slice(&x);
                return Ok(());
            }
        }
        if self.lu.is_none() {
            self.lu = Some(SparseLu::analyze(&self.k)?);
        }
        let lu = self.lu.as_mut().expect("analyzed");
        lu.factor(&self.k)?;
        lu.solve_in_place(b);
        iga::clear_upper_simd_state();
        self.factored = true;
        self.refactor = false;
        Ok(())
    }

    /// Static equilibrium with one displacement prescribed and the pressure as the unknown that
    /// holds it (displacement control, which passes limit points): `loads.pressure` is
    /// multiplied by the load factor `p` (updated), `dof` = (control point, component) is driven
    /// to `target`. Bordered Newton: K Δu + (∂r/∂p) Δp = −r, Δu_k = target − u_k, solved by two
    /// back-substitutions with one factorization.
    ///
    /// # Errors
    /// As [`solve_static`](Self::solve_static); a controlled component that is fixed or tied.
    pub fn solve_displacement_control(
        &mut self,
        u: &mut [f64],
        loads: &Loads,
        p: &mut f64,
        dof: (usize, usize),
        target: f64,
        params: &NewtonParams,
    ) -> Result<NewtonInfo, ShellError> {
        let k = self.dof_of[3 * dof.0 + dof.1];
        if self.fixed.binary_search(&k).is_ok() {
            return Err(ShellError::param(
                "control",
                format!("control point {} component {} is fixed", dof.0, dof.1),
            ));
        }
        let scaled = |f: f64| Loads {
            pressure: loads.pressure.iter().map(|x| x * f).collect(),
            ..loads.clone()
        };
        let n = self.num_dofs;
        let mut info = NewtonInfo::default();
        let mut r = vec![0.0; n];
        let mut r1 = vec![0.0; n];
        let mut du = vec![0.0; u.len()];
        let mut first = None;
        let zeros = vec![0.0; self.fixed.len()];
        for it in 0..=params.max_iterations {
            // ∂r/∂p = r(p + 1) − r(p) (r is affine in p).
            self.assemble(u, &scaled(*p + 1.0), false, &mut r1)?;
            self.assemble(u, &scaled(*p), true, &mut r)?;
            let gap = target - u[3 * dof.0 + dof.1];
            let norm = self.free_norm(&r);
            info.residuals.push(norm);
            // The reference is the largest residual seen (the first is 0 from a converged
            // state whose control value just changed).
            let f0 = first.map_or(norm, |f: f64| f.max(norm)).max(1e-300);
            first = Some(f0);
            if it > 0
                && gap.abs() <= 1e-14 * target.abs().max(1e-300)
                && (norm <= params.rtol * f0
                    || norm <= params.atol
                    || (it >= 2 && norm <= 1e-6 * f0 && norm > 0.5 * info.residuals[it - 1]))
            {
                return Ok(info);
            }
            if !norm.is_finite() || it == params.max_iterations {
                break;
            }
            let mut a: Vec<f64> = r.iter().map(|x| -x).collect();
            let mut b: Vec<f64> = (0..n).map(|i| r[i] - r1[i]).collect();
            apply_dirichlet(&mut self.k, &mut a, &self.fixed, &zeros);
            for &d in &self.fixed {
                b[d] = 0.0;
            }
            if self.lu.is_none() {
                self.lu = Some(SparseLu::analyze(&self.k)?);
            }
            let lu = self.lu.as_mut().expect("analyzed");
            lu.factor(&self.k)?;
            lu.solve_in_place(&mut a);
            lu.solve_in_place(&mut b);
            iga::clear_upper_simd_state();
            self.factored = true;
            let dp = (gap - a[k]) / b[k];
            let x: Vec<f64> = (0..n).map(|i| a[i] + dp * b[i]).collect();
            self.expand(&x, &mut du);
            for (ui, di) in u.iter_mut().zip(&du) {
                *ui += di;
            }
            *p += dp;
        }
        Err(ShellError::Newton {
            iterations: params.max_iterations,
            residuals: info.residuals,
            detail: format!("displacement control to {target:e} did not converge"),
        })
    }

    /// The acceleration in equilibrium with `loads` at displacement `u` and velocity `v` (node
    /// space): M a = f_ext − f_int − c M v, zero on fixed unknowns. The consistent start of a
    /// generalized-α run from a deformed state.
    ///
    /// # Errors
    /// Degenerate elements; a singular mass matrix (zero density).
    pub fn initial_acceleration(
        &mut self,
        u: &[f64],
        v: &[f64],
        loads: &Loads,
    ) -> Result<Vec<f64>, ShellError> {
        let mut r = vec![0.0; self.num_dofs];
        self.assemble(u, loads, false, &mut r)?;
        let mut rhs: Vec<f64> = r.iter().map(|x| -x).collect();
        let mut m = self.mass.clone();
        let zeros = vec![0.0; self.fixed.len()];
        apply_dirichlet(&mut m, &mut rhs, &self.fixed, &zeros);
        SparseLu::new(&m)?.solve_in_place(&mut rhs);
        let mut a = vec![0.0; u.len()];
        self.expand(&rhs, &mut a);
        for (ai, vi) in a.iter_mut().zip(v) {
            *ai -= self.damping * vi;
        }
        Ok(a)
    }

    /// One generalized-α step from `prev` to `next` (`next.u` holds the initial guess, e.g.
    /// [`predict`]); `loads` act at n+αf.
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
    ) -> Result<NewtonInfo, ShellError> {
        let info = self.newton(
            &mut next.u,
            loads,
            params,
            Time::Dynamic { prev, dt, alpha },
        )?;
        next.complete_step(prev, dt, alpha);
        Ok(info)
    }

    fn newton(
        &mut self,
        u: &mut [f64],
        loads: &Loads,
        params: &NewtonParams,
        time: Time<'_>,
    ) -> Result<NewtonInfo, ShellError> {
        let n = self.num_dofs;
        assert_eq!(u.len(), 3 * self.num_nodes, "displacement length");
        let mut info = NewtonInfo::default();
        let mut r = vec![0.0; n];
        let mut du_node = vec![0.0; u.len()];
        let mut r0 = None;
        for it in 0..=params.max_iterations {
            let t0 = std::time::Instant::now();
            // A correction that turns an element inside out or overflows the residual is halved
            // (up to 10 times).
            let tangent = it < params.max_iterations;
            let mut halvings = 0;
            let inertia = loop {
                // u at the level where forces act.
                let (u_eval, inertia) = match time {
                    Time::Static => (u.to_vec(), None),
                    Time::Dynamic { prev, dt, alpha } => {
                        let lv = Levels::new(prev, u, dt, alpha);
                        (lv.u_f, Some((lv.a_m, lv.v_f, Tangent::new(dt, alpha))))
                    }
                };
                let outcome = match self.assemble(&u_eval, loads, tangent, &mut r) {
                    // A residual that overflowed (the Fung exponential) counts as a bad step.
                    Ok(_) if r.iter().any(|x| !x.is_finite()) => Err(ShellError::Degenerate {
                        detail: "the residual overflowed".into(),
                    }),
                    other => other,
                };
                let norm = match outcome {
                    Ok(_) => {
                        if let Some((am, vf, t)) = &inertia {
                            let mut m = vec![0.0; n];
                            // M (a + c v): tied nodes carry the same value, so compress suffices.
                            let acc: Vec<f64> = (0..am.len())
                                .map(|i| am[i] + self.damping * vf[i])
                                .collect();
                            self.mass.mul_vec(&self.compress(&acc), &mut m);
                            for (ri, mi) in r.iter_mut().zip(&m) {
                                *ri += mi;
                            }
                            if tangent {
                                let cm = t.mass + self.damping * t.velocity;
                                let kf = t.stiffness;
                                let mv = self.mass.values();
                                for (kv, m) in self.k.values_mut().iter_mut().zip(mv) {
                                    *kv = kf * *kv + cm * m;
                                }
                            }
                        }
                        let norm = self.free_norm(&r);
                        // A correction that makes the residual explode is halved too.
                        let prev = info.residuals.last().copied().unwrap_or(f64::INFINITY);
                        if it > 0
                            && it < params.max_iterations
                            && halvings < 10
                            && norm > 1e3 * prev.max(1e-300)
                        {
                            None
                        } else {
                            Some(norm)
                        }
                    }
                    Err(ShellError::Element { .. } | ShellError::Degenerate { .. })
                        if it > 0 && halvings < 10 =>
                    {
                        None
                    }
                    Err(e) => return Err(e),
                };
                match norm {
                    Some(norm) => break (inertia, norm),
                    None => {
                        for (ui, di) in u.iter_mut().zip(du_node.iter_mut()) {
                            *di *= 0.5;
                            *ui -= *di;
                        }
                        halvings += 1;
                    }
                }
            };
            let (_, norm) = inertia;
            info.residuals.push(norm);
            info.seconds.0 += t0.elapsed().as_secs_f64();
            if !norm.is_finite() {
                return Err(ShellError::Newton {
                    iterations: it,
                    residuals: info.residuals,
                    detail: "the residual is not finite".into(),
                });
            }
            let first = *r0.get_or_insert(norm);
            if it > 0 && (norm <= params.rtol * first || norm <= params.atol) {
                return Ok(info);
            }
            // Round-off floor: the residual fell by 1e6 and stopped falling (a good predictor
            // makes r₀ small, so rtol × r₀ can lie below the floor).
            if it >= 2 && norm <= 1e-6 * first && norm > 0.5 * info.residuals[it - 1] {
                return Ok(info);
            }
            if it == params.max_iterations {
                break;
            }
            let t1 = std::time::Instant::now();
            let mut rhs: Vec<f64> = r.iter().map(|x| -x).collect();
            let zeros = vec![0.0; self.fixed.len()];
            apply_dirichlet(&mut self.k, &mut rhs, &self.fixed, &zeros);
            self.linear_solve(&mut rhs)?;
            info.seconds.1 += t1.elapsed().as_secs_f64();
            self.timing.solve += t1.elapsed().as_secs_f64();
            self.expand(&rhs, &mut du_node);
            let (mut dn, mut un) = (0.0, 0.0);
            for (ui, di) in u.iter_mut().zip(&du_node) {
                *ui += di;
                dn += di * di;
                un += *ui * *ui;
            }
            if dn.sqrt() <= params.dtol * un.sqrt() && it > 0 {
                info.residuals.push(f64::NAN);
                info.residuals.pop();
                return Ok(info);
            }
        }
        Err(ShellError::Newton {
            iterations: params.max_iterations,
            residuals: info.residuals,
            detail: format!(
                "no convergence to rtol {:e} / atol {:e}",
                params.rtol, params.atol
            ),
        })
    }
}

/// q = (a₁, a₂, a₁₁, a₂₂, a₁₂) from the basis and control points (plus displacements).
fn geometric_q(b: &SurfaceBasis, x0: &[V3], offset: usize, u: Option<&[f64]>) -> [V3; 5] {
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
struct Scratch {
    bmat: Vec<f64>,
    tmat: Vec<f64>,
    kint: Vec<f64>,
}

/// Rows of B and T per quadrature point: q (15) and the pressure's R (3).
const ROWS: usize = 18;

/// −[a]×.
fn skew_neg(a: &V3) -> [[f64; 3]; 3] {
    [[0.0, a[2], -a[1]], [-a[2], 0.0, a[0]], [a[1], -a[0], 0.0]]
}

/// [a]×.
fn skew_pos(a: &V3) -> [[f64; 3]; 3] {
    [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]
}

/// The element residual (internal minus external) and tangent.
#[allow(clippy::too_many_arguments)]
fn element(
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

/// Consistent nodal forces of a dead load per unit reference length along `edges`.
fn edge_load_vector(s: &NurbsSurface<3>, edges: &[Face], force: &V3) -> Vec<(usize, V3)> {
    let mut out: BTreeMap<usize, V3> = BTreeMap::new();
    let (ku, kv) = s.knot_vectors();
    let mut ws = s.workspace(2);
    let mut b = SurfaceBasis::default();
    for f in edges {
        let (along, fixed) = if f.dir == 0 { (kv, ku) } else { (ku, kv) };
        let (lo, hi) = fixed.domain();
        let at = if f.upper { hi } else { lo };
        let g = GaussLegendre::new(along.degree() + 2);
        for (_, a, bb) in along.elements() {
            for (&x, &w) in g.nodes.iter().zip(&g.weights) {
                let t = a + 0.5 * (x + 1.0) * (bb - a);
                let (u, v) = if f.dir == 0 { (at, t) } else { (t, at) };
                s.basis_with(u, v, &mut ws, &mut b);
                let dk = if f.dir == 0 { 2 } else { 1 };
                let mut tan = [0.0; 3];
                for (i, r) in b.index.iter().zip(&b.d[dk]) {
                    for c in 0..3 {
                        tan[c] += r * s.points()[*i][c];
                    }
                }
                let ds = (tan[0] * tan[0] + tan[1] * tan[1] + tan[2] * tan[2]).sqrt()
                    * w
                    * 0.5
                    * (bb - a);
                for (i, r) in b.index.iter().zip(&b.d[0]) {
                    let e = out.entry(*i).or_insert([0.0; 3]);
                    for c in 0..3 {
                        e[c] += r * force[c] * ds;
                    }
                }
            }
        }
    }
    out.into_iter().collect()
}

/// The faces of a named edge (or `u0 … v1`).
fn edge_faces(p: &Patch, name: &str) -> Result<Vec<Face>, String> {
    if let Some(f) = p.edges.get(name) {
        return Ok(f.clone());
    }
    iga::io::parse_face(name, 2, name)
        .map(|f| vec![f])
        .map_err(|_| {
            format!(
                "patch `{}` has no edge `{name}` (named: {}; or u0, u1, v0, v1)",
                p.name,
                p.edges.keys().cloned().collect::<Vec<_>>().join(", ")
            )
        })
}

/// The local indices of control-point rows parallel to an edge: depth 1 gives the edge row,
/// depth 2 the edge row then the next one.
fn edge_rows(s: &NurbsSurface<3>, f: Face, depth: usize) -> Vec<Vec<usize>> {
    let (ku, kv) = s.knot_vectors();
    let (nu, nv) = (ku.num_basis(), kv.num_basis());
    (0..depth)
        .map(|k| {
            if f.dir == 0 {
                let i = if f.upper { nu - 1 - k } else { k };
                (0..nv).map(|j| i + nu * j).collect()
            } else {
                let j = if f.upper { nv - 1 - k } else { k };
                (0..nu).map(|i| i + nu * j).collect()
            }
        })
        .collect()
}

fn dist(a: &V3, b: &V3) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn bbox_size(x: &[V3]) -> f64 {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in x {
        for c in 0..3 {
            lo[c] = lo[c].min(p[c]);
            hi[c] = hi[c].max(p[c]);
        }
    }
    dist(&lo, &hi)
}

/// Positions in the value array of every (row a, column b) entry of a dense block over `dofs`
/// (row-major).
fn scatter_map(pattern: &SymbolicSparseColMat<usize>, dofs: &[usize]) -> Vec<usize> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact::ContactParams;
    use crate::material::Material;
    use crate::verify::{arc, refine, segment};

    fn curved_shell(material: Material, n: usize) -> Shell {
        // A perturbed rational cylinder section, cubic: a generic curved patch.
        let a = arc(2.0, 1.2);
        let line = segment(1.5);
        let s = NurbsSurface::tensor(&a, &line, |c, z| [c[0], c[1], z[0]]).unwrap();
        let s = refine(s, 3, n, n);
        let pts: Vec<V3> = s
            .points()
            .iter()
            .enumerate()
            .map(|(i, p)| {
                [
                    p[0] + 0.03 * (i as f64).sin(),
                    p[1],
                    p[2] + 0.02 * (1.7 * i as f64).cos(),
                ]
            })
            .collect();
        let (ku, kv) = s.knot_vectors();
        let s = NurbsSurface::new(ku.clone(), kv.clone(), pts, s.weights().to_vec()).unwrap();
        Shell::new(
            vec![Patch {
                name: "p".into(),
                surface: s,
                edges: BTreeMap::new(),
            }],
            Section::new(material, 0.05, 3),
            1.0,
            0.0,
            &[Constraint::Clamped {
                patch: "p".into(),
                edge: "u0".into(),
            }],
        )
        .unwrap()
    }

    /// K(u) δ against central differences (r(u + hδ) − r(u − hδ))/2h, every row within
    /// `tol` × max |K δ|; the shell must have no ties (unknowns = node components).
    fn assert_tangent_matches_fd(
        shell: &mut Shell,
        u: &[f64],
        dir: &[f64],
        loads: &Loads,
        h: f64,
        tol: f64,
    ) {
        let n = u.len();
        assert_eq!(shell.num_dofs(), n, "no ties: unknown space = node space");
        let k = shell.tangent(u, loads).unwrap().clone();
        let pairs = shell.contact_pairs().len();
        let up: Vec<f64> = u.iter().zip(dir).map(|(a, b)| a + h * b).collect();
        let um: Vec<f64> = u.iter().zip(dir).map(|(a, b)| a - h * b).collect();
        let rp = shell.residual(&up, loads).unwrap();
        assert_eq!(
            pairs,
            shell.contact_pairs().len(),
            "the active set changed under +hδ"
        );
        let rm = shell.residual(&um, loads).unwrap();
        assert_eq!(
            pairs,
            shell.contact_pairs().len(),
            "the active set changed under −hδ"
        );
        let mut kd = vec![0.0; n];
        k.mul_vec(dir, &mut kd);
        let scale = kd.iter().map(|x| x.abs()).fold(0.0, f64::max);
        for i in 0..n {
            let fd = (rp[i] - rm[i]) / (2.0 * h);
            assert!(
                (fd - kd[i]).abs() <= tol * scale,
                "row {i}: K δ {} vs FD {fd}",
                kd[i]
            );
        }
    }

    /// K δ against central differences of the residual, with a follower pressure, at a finite
    /// displacement, for each material.
    #[test]
    fn tangent_matches_finite_differences_of_the_residual() {
        for m in [
            Material::st_venant_kirchhoff(1e6, 0.3).unwrap(),
            Material::neo_hookean(4e5).unwrap(),
            Material::fung(2.0e6, 2.0e5, 100.0).unwrap(),
        ] {
            let mut shell = curved_shell(m, 3);
            let nn = shell.num_nodes();
            let u: Vec<f64> = (0..3 * nn)
                .map(|i| 0.01 * ((0.37 * i as f64).sin()))
                .collect();
            let dir: Vec<f64> = (0..3 * nn).map(|i| (0.91 * i as f64).cos()).collect();
            let loads = Loads {
                pressure: vec![3e3],
                area_force: [10.0, -5.0, 2.0],
                moments: vec![EdgeMoment {
                    patch: 0,
                    edges: vec![Face::new(0, true)],
                    axis: [0.0, 0.6, 0.8],
                    moment: 40.0,
                }],
                ..Loads::default()
            };
            assert_tangent_matches_fd(&mut shell, &u, &dir, &loads, 1e-6, 1e-6);
        }
    }

    /// The residual is the gradient of the strain energy (no loads).
    #[test]
    fn residual_is_the_energy_gradient() {
        let mut shell = curved_shell(Material::fung(2.0e6, 2.0e5, 100.0).unwrap(), 2);
        let nn = shell.num_nodes();
        let u: Vec<f64> = (0..3 * nn)
            .map(|i| 0.02 * ((0.53 * i as f64).cos()))
            .collect();
        let r = shell.residual(&u, &Loads::default()).unwrap();
        let dir: Vec<f64> = (0..3 * nn).map(|i| (0.29 * i as f64).sin()).collect();
        let h = 1e-6;
        let up: Vec<f64> = u.iter().zip(&dir).map(|(a, b)| a + h * b).collect();
        let um: Vec<f64> = u.iter().zip(&dir).map(|(a, b)| a - h * b).collect();
        let fd =
            (shell.strain_energy(&up).unwrap() - shell.strain_energy(&um).unwrap()) / (2.0 * h);
        let rd: f64 = r.iter().zip(&dir).map(|(a, b)| a * b).sum();
        assert!((fd - rd).abs() <= 1e-6 * rd.abs(), "{rd} vs {fd}");
    }

    /// With contact active between two curved patches: K δ against central differences of
    /// the residual (the pattern grows to the contact pairs on the first tangent).
    #[test]
    fn contact_tangent_matches_finite_differences() {
        let a = curved_shell(Material::neo_hookean(4e5).unwrap(), 3);
        let mut p2 = a.patches()[0].clone();
        p2.name = "q".into();
        let pts: Vec<V3> = p2
            .surface
            .points()
            .iter()
            .map(|p| [p[0] * 1.004, p[1] * 1.004, p[2] + 0.01])
            .collect();
        let (ku, kv) = p2.surface.knot_vectors();
        p2.surface =
            NurbsSurface::new(ku.clone(), kv.clone(), pts, p2.surface.weights().to_vec()).unwrap();
        let mut shell = Shell::new(
            vec![a.patches()[0].clone(), p2],
            Section::new(Material::neo_hookean(4e5).unwrap(), 0.05, 3),
            1.0,
            0.0,
            &[],
        )
        .unwrap();
        shell
            .set_contact(Some(ContactParams {
                radius: 0.05,
                stiffness: 1e9,
                exclude: 0.0,
            }))
            .unwrap();
        let nn = shell.num_nodes();
        let u: Vec<f64> = (0..3 * nn)
            .map(|i| 0.002 * ((0.37 * i as f64).sin()))
            .collect();
        let dir: Vec<f64> = (0..3 * nn).map(|i| (0.91 * i as f64).cos()).collect();
        let loads = Loads::default();
        shell.update_contact(&u);
        assert!(
            shell.contact_pairs().len() > 10,
            "{} pairs",
            shell.contact_pairs().len()
        );
        assert_tangent_matches_fd(&mut shell, &u, &dir, &loads, 1e-7, 1e-5);
    }

    /// A plate held only by the leaflet–wall penalty over a band at one end: a prescribed
    /// rigid wall motion carries it along rigidly, and under an end load the wall forces
    /// balance the load (their resultant equals it).
    #[test]
    fn wall_penalty_carries_the_leaflet_and_balances_the_load() {
        let s =
            NurbsSurface::tensor(&segment(2.0), &segment(1.0), |x, y| [x[0], y[0], 0.0]).unwrap();
        let s = refine(s, 3, 8, 4);
        let mut shell = Shell::new(
            vec![Patch {
                name: "p".into(),
                surface: s,
                edges: BTreeMap::new(),
            }],
            Section::new(Material::st_venant_kirchhoff(1e6, 0.3).unwrap(), 0.05, 1),
            1.0,
            0.0,
            &[],
        )
        .unwrap();
        shell
            .set_wall_penalty(&[WallPenalty {
                patch: 0,
                region: [[0.0, 0.25], [0.0, 1.0]],
                beta: 1e8,
            }])
            .unwrap();
        let np = shell.wall_points().len();
        assert!(np > 0 && shell.wall_points().iter().all(|x| x[0] <= 0.5 + 1e-12));
        // Rigid wall motion: the whole plate follows.
        let d = [0.01, -0.02, 0.03];
        let wall: Vec<f64> = (0..np).flat_map(|_| d).collect();
        let loads = Loads {
            wall: Some(wall.clone()),
            ..Loads::default()
        };
        let mut u = vec![0.0; 3 * shell.num_nodes()];
        shell
            .solve_static(&mut u, &loads, &NewtonParams::default())
            .unwrap();
        for (k, x) in u.iter().enumerate() {
            assert!(
                (x - d[k % 3]).abs() < 1e-10,
                "control point {} moved {x}",
                k / 3
            );
        }
        // A transverse end load: the wall forces add up to it.
        let f = 0.5;
        let loads = Loads {
            wall: Some(vec![0.0; 3 * np]),
            edges: vec![EdgeLoad {
                patch: 0,
                edges: vec![Face::new(0, true)],
                force: [0.0, 0.0, f],
            }],
            ..Loads::default()
        };
        let mut u = vec![0.0; 3 * shell.num_nodes()];
        shell
            .solve_static(&mut u, &loads, &NewtonParams::default())
            .unwrap();
        let fw = shell.wall_forces(&u, None);
        let total: V3 = std::array::from_fn(|c| (0..np).map(|k| fw[3 * k + c]).sum());
        assert!(
            (total[2] - f).abs() < 1e-8 * f && total[0].abs() < 1e-8 && total[1].abs() < 1e-8,
            "{total:?}"
        );
    }

    /// Uniaxial stretch λ = 2 of an incompressible neo-Hookean sheet (μ 1.5e6) with the
    /// transverse stretch λ^(−1/2): the midsurface von Mises stress is the uniaxial Cauchy stress
    /// μ(λ² − 1/λ) = 5.25e6 at every quadrature point.
    #[test]
    fn von_mises_of_uniaxial_tension() {
        let s = refine(
            NurbsSurface::tensor(&segment(2.0), &segment(1.0), |x, y| [x[0], y[0], 0.0]).unwrap(),
            3,
            3,
            2,
        );
        let shell = Shell::new(
            vec![Patch {
                name: "p".into(),
                surface: s,
                edges: BTreeMap::new(),
            }],
            Section::new(Material::neo_hookean(1.5e6).unwrap(), 0.01, 3),
            1.0,
            0.0,
            &[],
        )
        .unwrap();
        let lam: f64 = 2.0;
        let u: Vec<f64> = shell
            .reference_points()
            .iter()
            .flat_map(|x| [(lam - 1.0) * x[0], (lam.powf(-0.5) - 1.0) * x[1], 0.0])
            .collect();
        let vm = shell.von_mises(&u).unwrap();
        for v in &vm {
            assert!((v - 5.25e6).abs() < 1e-9 * 5.25e6, "{v}");
        }
        let lumped = shell.lump(&vm);
        assert!(lumped.iter().all(|v| (v - 5.25e6).abs() < 1e-9 * 5.25e6));
    }

    #[test]
    fn bad_edges_and_c0_patches_are_refused() {
        let shell = |c: Constraint| {
            let a = arc(1.0, 1.0);
            let line = segment(1.0);
            let s = refine(
                NurbsSurface::tensor(&a, &line, |c, z| [c[0], c[1], z[0]]).unwrap(),
                2,
                2,
                2,
            );
            Shell::new(
                vec![Patch {
                    name: "p".into(),
                    surface: s,
                    edges: BTreeMap::new(),
                }],
                Section::new(Material::neo_hookean(1e5).unwrap(), 0.01, 3),
                1.0,
                0.0,
                &[c],
            )
        };
        let e = shell(Constraint::Clamped {
            patch: "p".into(),
            edge: "free".into(),
        })
        .err()
        .unwrap()
        .to_string();
        assert!(
            e.contains("constraint[0].edge") && e.contains("free"),
            "{e}"
        );
        let e = shell(Constraint::Clamped {
            patch: "q".into(),
            edge: "u0".into(),
        })
        .err()
        .unwrap()
        .to_string();
        assert!(e.contains("no patch `q`"), "{e}");
        let e = shell(Constraint::Merge {
            patch: "p".into(),
            edge: "u0".into(),
        })
        .err()
        .unwrap()
        .to_string();
        assert!(e.contains("not degenerate"), "{e}");
        // A C⁰ knot (multiplicity = degree) inside a patch.
        let a = arc(1.0, 1.0)
            .insert_knot(0.5)
            .unwrap()
            .insert_knot(0.5)
            .unwrap();
        let line = segment(1.0);
        let s = NurbsSurface::tensor(&a, &line, |c, z| [c[0], c[1], z[0]])
            .unwrap()
            .elevate_degree(1);
        let e = Shell::new(
            vec![Patch {
                name: "p".into(),
                surface: s,
                edges: BTreeMap::new(),
            }],
            Section::new(Material::neo_hookean(1e5).unwrap(), 0.01, 3),
            1.0,
            0.0,
            &[],
        )
        .err()
        .unwrap()
        .to_string();
        assert!(e.contains("C¹"), "{e}");
    }
}
