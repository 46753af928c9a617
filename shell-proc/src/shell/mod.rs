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
use iga::krylov::GmresParams;
use iga::multipatch::{Face, find};
use iga::quadrature::GaussLegendre;
use iga::solve::SparseLu;
use iga::stale::StaleFactor;
use iga::surface::{NurbsSurface, SurfaceBasis};
use rayon::prelude::*;
use timeint::GenAlpha;
use timeint::second_order::{Levels, Tangent};

use crate::ShellError;
use crate::contact::{ContactParams, Pair, find_pairs, pair_response};
use crate::kinematics::{Reference, Section, V3, cross, energy_derivatives};

mod contact_terms;
mod element;
mod immersed;
mod loads;
mod penalty;
mod post;
mod solve;
#[cfg(test)]
mod tests;

use contact_terms::scatter_map;
use element::{geometric_q, skew_pos};
use loads::edge_load_vector;

pub use contact_terms::{ContactMemory, Crossing};
pub use immersed::ImmersedPenalty;
pub use loads::{EdgeLoad, EdgeMoment, Loads, PointLoad};
pub use penalty::{AttachmentGap, WallPenalty};
pub use solve::{NewtonInfo, NewtonParams};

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
    /// The kept LU factor and the policy of its use as GMRES's preconditioner.
    lu: StaleFactor<SparseLu>,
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
    /// The side (true: along its normal) of another patch's surface each quadrature point
    /// was on when last near it ([`Shell::check_crossings`]), by (point, other patch).
    contact_sides: HashMap<(usize, usize), bool>,
    /// Scatter maps of the element pairs in contact (for the current pattern).
    contact_maps: HashMap<(usize, usize), Vec<usize>>,
    timing: Timing,
    /// Leaflet–wall penalty points: (quadrature point, β).
    wall_qps: Vec<(usize, f64)>,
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

pub use timeint::second_order::{State, predict};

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
            contact_sides: HashMap::new(),
            contact_maps: HashMap::new(),
            timing: Timing::default(),
            wall_qps: Vec::new(),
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
            lu: StaleFactor::new(solve::STALE),
        };
        shell.assemble_mass();
        Ok(shell)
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

    /// Node space → unknown space (one representative per unknown).
    fn compress(&self, u: &[f64]) -> Vec<f64> {
        let mut x = vec![0.0; self.num_dofs];
        for (i, &d) in self.dof_of.iter().enumerate() {
            x[d] = u[i];
        }
        x
    }

    /// The unknown of each (node, component).
    pub fn dof_map(&self) -> &[usize] {
        &self.dof_of
    }

    /// The fixed unknowns.
    pub fn fixed(&self) -> &[usize] {
        &self.fixed
    }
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
