//! Loads of a solve: follower pressure, area, point and edge forces, edge moments,
//! quadrature-point forces (the fluid), and the edge-moment terms.

use super::*;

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
    /// With `qp_forces` the immersed fluid's part G of its force: the shell subtracts
    /// w C u_s in its own velocity in a dynamic step (see
    /// [`ImmersedPenalty`](super::ImmersedPenalty)).
    pub immersed_penalty: Option<super::ImmersedPenalty>,
}

impl Shell {
    /// Adds −∫ m θ ds's gradient (and Hessian) into `r` (and `self.k`).
    pub(super) fn add_edge_moment(
        &mut self,
        em: &EdgeMoment,
        u: &[f64],
        tangent: bool,
        r: &mut [f64],
    ) {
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
}

/// Consistent nodal forces of a dead load per unit reference length along `edges`.
pub(super) fn edge_load_vector(
    s: &NurbsSurface<3>,
    edges: &[Face],
    force: &V3,
) -> Vec<(usize, V3)> {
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
