//! Mesh motion (paper §2.1.2 and §2.4; Bazilevs et al. 2008 §3.2): the displacement of a
//! multipatch mesh's control points from the displacement of its boundary, by a fictitious
//! linear elastostatic problem with Jacobian-based stiffening. The fluid moves its ALE mesh
//! with it; the geometry pipeline morphs a tube of circular cross sections onto the root.
//!
//! Find d with d = g on the moved and held boundaries such that
//! ∫ s_e (λ (∇·d)(∇·w) + 2μ ε(d):ε(w)) dx = 0 for every w vanishing there, where the element
//! factor s_e = (V̄/V_e)^χ stiffens the small elements (V_e the element's reference volume,
//! V̄ the mean, χ ≥ 0; χ = 0 is plain elasticity). Small elements, which invert first, then
//! deform least. The operator is built on the reference mesh and factored once (Cholesky):
//! each step costs one pair of triangular solves.

use crate::IgaError;
use crate::assembly::{
    Assembler, ElementEval, Kernel, Mode, SparseMatrix, apply_dirichlet, kernels,
};
use crate::multipatch::Multipatch;
use crate::solve::Cholesky;

/// The elasticity kernel scaled per element by (V̄/V_e)^χ.
struct Stiffened {
    inner: kernels::MassElasticity,
    mean_volume: f64,
    chi: f64,
    /// Gauss points per direction beyond p + 1.
    extra: usize,
}

impl Kernel for Stiffened {
    fn components(&self) -> usize {
        3
    }

    fn quadrature(&self, degree: [usize; 3]) -> [usize; 3] {
        degree.map(|p| p + 1 + self.extra)
    }

    fn element(&self, ev: &ElementEval, ke: Option<&mut [f64]>, fe: Option<&mut [f64]>) {
        let Some(ke) = ke else { return };
        let vol: f64 = (0..ev.num_points()).map(|q| ev.dx(q)).sum();
        self.inner.element(ev, Some(&mut *ke), fe);
        let s = (self.mean_volume / vol).powf(self.chi);
        ke.iter_mut().for_each(|v| *v *= s);
    }
}

/// A kernel integrating the element volume into component 0 of its first node (for V̄).
struct Volume;

impl Kernel for Volume {
    fn element(&self, ev: &ElementEval, _ke: Option<&mut [f64]>, fe: Option<&mut [f64]>) {
        if let Some(fe) = fe {
            fe[0] += (0..ev.num_points()).map(|q| ev.dx(q)).sum::<f64>();
        }
    }
}

/// The factored mesh-motion operator of a reference mesh.
pub struct MeshMotion {
    reference: Multipatch,
    asm: Assembler,
    /// The operator before the constraints (for the lifting of boundary data).
    k: SparseMatrix,
    chol: Cholesky,
    /// Control points whose displacement is given (sorted).
    given: Vec<usize>,
}

impl std::fmt::Debug for MeshMotion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MeshMotion")
            .field("control_points", &self.reference.num_global())
            .field("given", &self.given.len())
            .finish_non_exhaustive()
    }
}

impl MeshMotion {
    /// The operator on `reference` with the displacement given on the boundaries `given`
    /// (every other boundary is free: traction-free), Poisson ratio 0.3, stiffening exponent
    /// `chi`.
    ///
    /// # Errors
    /// [`IgaError::Format`] for an unknown boundary or χ < 0; mesh and factorization
    /// errors.
    pub fn new(reference: &Multipatch, given: &[&str], chi: f64) -> Result<Self, IgaError> {
        Self::with_quadrature(reference, given, chi, 0)
    }

    /// As [`new`](Self::new) with `extra` Gauss points per direction beyond p + 1 (the
    /// integrands are rational: p + 1 points leave a quadrature error of order 1e-4 of the
    /// motion on coarse curved elements, harmless for a fictitious problem).
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn with_quadrature(
        reference: &Multipatch,
        given: &[&str],
        chi: f64,
        extra: usize,
    ) -> Result<Self, IgaError> {
        if !(chi >= 0.0 && chi.is_finite()) {
            return Err(IgaError::Format {
                what: "mesh_motion.chi".into(),
                detail: format!("must be ≥ 0, got {chi}"),
            });
        }
        let mut nodes = Vec::new();
        for name in given {
            nodes.extend(
                reference
                    .boundary_nodes(name)
                    .map_err(|_| IgaError::Format {
                        what: "mesh_motion.given".into(),
                        detail: format!(
                            "the mesh has no boundary `{name}`; it has: {}",
                            reference
                                .boundaries()
                                .keys()
                                .cloned()
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    })?,
            );
        }
        nodes.sort_unstable();
        nodes.dedup();
        let asm = Assembler::new(reference, 3);
        let vasm = Assembler::new(reference, 1);
        let mut vols = vec![0.0; vasm.num_dofs()];
        vasm.assemble(reference, &Volume, None, Some(&mut vols), Mode::Serial)?;
        let mean_volume = vols.iter().sum::<f64>() / asm.elements().len() as f64;
        let (e, nu) = (1.0, 0.3);
        let kernel = Stiffened {
            inner: kernels::MassElasticity {
                mass: 0.0,
                lambda: e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)),
                mu: e / (2.0 * (1.0 + nu)),
            },
            mean_volume,
            chi,
            extra,
        };
        let mut k = asm.matrix();
        asm.assemble(reference, &kernel, Some(&mut k), None, Mode::Parallel)?;
        let mut kc = k.clone();
        let dofs: Vec<usize> = nodes
            .iter()
            .flat_map(|&g| [3 * g, 3 * g + 1, 3 * g + 2])
            .collect();
        let mut scratch = vec![0.0; asm.num_dofs()];
        apply_dirichlet(&mut kc, &mut scratch, &dofs, &vec![0.0; dofs.len()]);
        let chol = Cholesky::new(&kc)?;
        Ok(Self {
            reference: reference.clone(),
            asm,
            k,
            chol,
            given: nodes,
        })
    }

    /// The reference mesh the operator lives on.
    pub fn reference(&self) -> &Multipatch {
        &self.reference
    }

    /// The control points whose displacement [`solve`](Self::solve) takes, sorted.
    pub fn given_nodes(&self) -> &[usize] {
        &self.given
    }

    /// The displacement of every control point from the displacement `g` of the given ones
    /// (in the order of [`given_nodes`](Self::given_nodes)).
    ///
    /// # Errors
    /// [`IgaError::Format`] for a length that differs from the given nodes'.
    pub fn solve(&self, g: &[[f64; 3]]) -> Result<Vec<[f64; 3]>, IgaError> {
        if g.len() != self.given.len() {
            return Err(IgaError::Format {
                what: "mesh motion".into(),
                detail: format!(
                    "{} boundary displacements for {} given control points",
                    g.len(),
                    self.given.len()
                ),
            });
        }
        let n = self.asm.num_dofs();
        let mut lift = vec![0.0; n];
        for (&node, d) in self.given.iter().zip(g) {
            lift[3 * node..3 * node + 3].copy_from_slice(d);
        }
        // b = −K g on the free rows, g on the given ones.
        let mut b = vec![0.0; n];
        self.k.mul_vec(&lift, &mut b);
        b.iter_mut().for_each(|v| *v = -*v);
        for (&node, d) in self.given.iter().zip(g) {
            b[3 * node..3 * node + 3].copy_from_slice(d);
        }
        self.chol.solve_in_place(&mut b);
        Ok(b.chunks(3).map(|c| [c[0], c[1], c[2]]).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::multipatch::ogrid_cylinder;

    fn pipe(radius: f64, length: f64, m: usize, nz: usize) -> Multipatch {
        ogrid_cylinder(radius, length, 0.45, None)
            .refined_with(|_| ([2, 2, 2], [m, m, nz]))
            .unwrap()
    }

    #[test]
    fn translations_are_exact_and_affine_motions_exact_without_stiffening() {
        let mesh = pipe(0.5, 1.0, 2, 3);
        let (x, _) = mesh.global_points();
        for chi in [0.0, 1.0] {
            let mm = MeshMotion::new(&mesh, &["inlet", "outlet", "lumen"], chi).unwrap();
            let t = [0.01, -0.02, 0.03];
            let d = mm.solve(&vec![t; mm.given_nodes().len()]).unwrap();
            let worst = d
                .iter()
                .flat_map(|v| (0..3).map(move |c| (v[c] - t[c]).abs()))
                .fold(0.0, f64::max);
            assert!(worst < 1e-12, "translation, χ = {chi}: {worst:e}");
        }
        // An affine map x ↦ A x has constant strain, an equilibrium of uniform elasticity: exact
        // up to the quadrature error of the rational integrands (5e-6 with p + 1 points here,
        // round-off with p + 5).
        let a = [[0.02, 0.01, -0.01], [0.0, -0.015, 0.02], [0.01, 0.0, 0.03]];
        let f = |p: [f64; 3]| -> [f64; 3] {
            std::array::from_fn(|i| (0..3).map(|j| a[i][j] * p[j]).sum())
        };
        let mm = MeshMotion::with_quadrature(&mesh, &["inlet", "outlet", "lumen"], 0.0, 4).unwrap();
        let g: Vec<[f64; 3]> = mm.given_nodes().iter().map(|&n| f(x[n])).collect();
        let d = mm.solve(&g).unwrap();
        let worst = d
            .iter()
            .zip(&x)
            .flat_map(|(v, p)| {
                let e = f(*p);
                (0..3).map(move |c| (v[c] - e[c]).abs())
            })
            .fold(0.0, f64::max);
        assert!(worst < 1e-10, "affine: {worst:e}");
    }

    /// min over all quadrature points of det J(moved)/det J(reference).
    fn min_jacobian_ratio(reference: &Multipatch, moved: &Multipatch) -> f64 {
        let mut worst = f64::INFINITY;
        for el in crate::assembly::elements(reference) {
            let mut e0 = ElementEval::new(reference, el.patch, [3; 3]);
            let mut e1 = ElementEval::new(moved, el.patch, [3; 3]);
            e0.compute(reference, &el).unwrap();
            e1.compute(moved, &el).unwrap();
            for q in 0..e0.num_points() {
                worst = worst.min(e1.dx(q) / e0.dx(q));
            }
        }
        worst
    }

    #[test]
    fn a_pinched_wall_moves_the_interior_without_inverting_it() {
        // The wall is pinched inward by up to 30 % of the radius mid-length. The moved mesh
        // stays valid: every Jacobian positive. Measured: the
        // smallest det J ratio is 0.566 with χ = 0 and 0.518 with χ = 1; on this uniform
        // O-grid the most compressed elements (by the wall) are not the smallest, so stiffening
        // the small core elements does not help them (it pays with refined boundary layers).
        let mesh = pipe(0.5, 1.0, 3, 4);
        let (x, _) = mesh.global_points();
        let mut ratios = Vec::new();
        for chi in [0.0, 1.0] {
            let mm = MeshMotion::new(&mesh, &["inlet", "outlet", "lumen"], chi).unwrap();
            let g: Vec<[f64; 3]> = mm
                .given_nodes()
                .iter()
                .map(|&n| {
                    let p = x[n];
                    let r = p[0].hypot(p[1]);
                    let bulge = -0.3 * (std::f64::consts::PI * p[2]).sin().powi(2);
                    if r > 0.49 {
                        [p[0] * bulge, p[1] * bulge, 0.0]
                    } else {
                        [0.0; 3]
                    }
                })
                .collect();
            let d = mm.solve(&g).unwrap();
            let moved: Vec<[f64; 3]> = x
                .iter()
                .zip(&d)
                .map(|(p, v)| [p[0] + v[0], p[1] + v[1], p[2] + v[2]])
                .collect();
            ratios.push(min_jacobian_ratio(&mesh, &mesh.deformed(&moved)));
        }
        eprintln!(
            "min det J ratio: χ = 0 {:.4}, χ = 1 {:.4}",
            ratios[0], ratios[1]
        );
        assert!(ratios[0] > 0.0 && ratios[1] > 0.0, "{ratios:?}");
    }
}
