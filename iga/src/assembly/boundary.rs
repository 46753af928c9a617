//! Boundary conditions: Dirichlet elimination with lifting, face elements, and L²-projected
//! boundary data.

use super::*;

/// Imposes u_d = g_d for the dofs `dofs` by elimination with lifting, keeping the pattern:
/// b_i −= A_id g_d for every other row, then row and column d are zeroed, A_dd = 1, b_d = g_d.
/// A symmetric matrix stays symmetric (Cholesky still applies).
///
/// # Panics
/// If `values` and `dofs` differ in length or a dof is out of range.
pub fn apply_dirichlet(matrix: &mut SparseMatrix, rhs: &mut [f64], dofs: &[usize], values: &[f64]) {
    assert_eq!(dofs.len(), values.len(), "one value per constrained dof");
    let n = matrix.nrows();
    let mut fixed = vec![f64::NAN; n];
    for (&d, &g) in dofs.iter().zip(values) {
        fixed[d] = g;
    }
    let cp = matrix.pattern.col_ptr().to_vec();
    let ri = matrix.pattern.row_idx().to_vec();
    for j in 0..n {
        let gj = fixed[j];
        for k in cp[j]..cp[j + 1] {
            let i = ri[k];
            if !gj.is_nan() {
                if fixed[i].is_nan() {
                    rhs[i] -= matrix.values[k] * gj;
                }
                matrix.values[k] = if i == j { 1.0 } else { 0.0 };
            } else if !fixed[i].is_nan() {
                matrix.values[k] = 0.0;
            }
        }
    }
    for (&d, &g) in dofs.iter().zip(values) {
        rhs[d] = g;
    }
}

/// Face elements of a boundary: (face, element) pairs, the element being the one of its patch
/// adjacent to the face.
pub fn face_elements(mp: &Multipatch, faces: &[PatchFace]) -> Vec<(PatchFace, Element)> {
    let all = elements(mp);
    let mut out = Vec::new();
    for pf in faces {
        let kv = &mp.patches()[pf.patch].knots()[pf.face.dir];
        let (a, b) = kv.domain();
        for el in all.iter().filter(|e| e.patch == pf.patch) {
            let at = if pf.face.upper {
                el.hi[pf.face.dir]
            } else {
                el.lo[pf.face.dir]
            };
            if at == if pf.face.upper { b } else { a } {
                out.push((*pf, *el));
            }
        }
    }
    out
}

/// L² projection of boundary data g onto the trace space of the named boundaries (their union,
/// so shared edges get one value): find gₕ = Σ_d g_d R_d over the control points on those faces
/// with ∫_Γ R_c gₕ dΓ = ∫_Γ R_c g dΓ for every such c. Returns the constrained dofs
/// (node·n_c + comp, sorted) and their values, ready for [`apply_dirichlet`].
///
/// # Errors
/// [`IgaError::Boundary`] for an unknown name; [`IgaError::Factorization`] if the boundary
/// mass matrix is singular.
pub fn project_boundary(
    mp: &Multipatch,
    names: &[&str],
    components: usize,
    g: impl Fn([f64; 3]) -> Vec<f64>,
) -> Result<(Vec<usize>, Vec<f64>), IgaError> {
    let mut faces = Vec::new();
    let mut nodes = Vec::new();
    for name in names {
        faces.extend_from_slice(mp.boundary(name)?);
        nodes.extend(mp.boundary_nodes(name)?);
    }
    nodes.sort_unstable();
    nodes.dedup();
    let mut local = vec![usize::MAX; mp.num_global()];
    for (k, &g) in nodes.iter().enumerate() {
        local[g] = k;
    }
    let nb = nodes.len();
    let mut trip = Vec::new();
    let mut rhs = faer::Mat::<f64>::zeros(nb, components);
    let mut evs: Vec<Option<ElementEval>> = vec![None; mp.patches().len()];
    for (pf, el) in face_elements(mp, &faces) {
        let ev = evs[pf.patch].get_or_insert_with(|| {
            let p = &mp.patches()[pf.patch];
            let deg: [usize; 3] = std::array::from_fn(|d| p.knots()[d].degree());
            ElementEval::new(mp, pf.patch, deg.map(|p| p + 2))
        });
        ev.compute_face(mp, &el, pf.face)?;
        for q in 0..ev.num_points() {
            let w = ev.dx(q);
            if w == 0.0 {
                continue;
            }
            let gv = g(ev.x(q));
            let vals = ev.values(q);
            for (a, &ga) in ev.nodes().iter().enumerate() {
                let la = local[ga];
                if la == usize::MAX || vals[a] == 0.0 {
                    continue;
                }
                for c in 0..components {
                    rhs[(la, c)] += w * vals[a] * gv[c];
                }
                for (b, &gb) in ev.nodes().iter().enumerate() {
                    let lb = local[gb];
                    if lb != usize::MAX && vals[b] != 0.0 {
                        trip.push(Triplet::new(la, lb, w * vals[a] * vals[b]));
                    }
                }
            }
        }
    }
    let m = SparseColMat::<usize, f64>::try_new_from_triplets(nb, nb, &trip).map_err(|e| {
        IgaError::Factorization {
            what: "boundary mass assembly",
            detail: format!("{e:?}"),
        }
    })?;
    let llt = m
        .sp_cholesky(faer::Side::Lower)
        .map_err(|e| IgaError::Factorization {
            what: "boundary mass Cholesky",
            detail: format!("{e:?}"),
        })?;
    use faer::linalg::solvers::SolveCore;
    llt.solve_in_place_with_conj(faer::Conj::No, rhs.as_mut());
    let mut dofs = Vec::with_capacity(nb * components);
    let mut vals = Vec::with_capacity(nb * components);
    for (k, &g) in nodes.iter().enumerate() {
        for c in 0..components {
            dofs.push(g * components + c);
            vals.push(rhs[(k, c)]);
        }
    }
    Ok((dofs, vals))
}
