use super::*;
use crate::multipatch::{ogrid_cylinder, ring_tube};
use crate::solve::Cholesky;

fn linear(x: [f64; 3]) -> f64 {
    1.0 + 2.0 * x[0] - x[1] + 0.5 * x[2]
}

/// A kernel with `extra` more Gauss points per direction.
struct Finer<K>(K, usize);

impl<K: Kernel> Kernel for Finer<K> {
    fn components(&self) -> usize {
        self.0.components()
    }
    fn quadrature(&self, degree: [usize; 3]) -> [usize; 3] {
        degree.map(|p| p + 1 + self.1)
    }
    fn element(&self, ev: &ElementEval, ke: Option<&mut [f64]>, fe: Option<&mut [f64]>) {
        self.0.element(ev, ke, fe)
    }
}

/// Point evaluation on faces, edges and corners that sit on knots (the domain's ends and
/// the interior knots in every direction, combined with mid-span values) gives the
/// volume's own point and Jacobian on a curved patch refined 8 × 8 × 1: the basis must be
/// the evaluated element's (its span), not the span search's, which at an interior knot is
/// the next element's and belongs to other control points ([1, 0.5, 0.5] landed one span
/// away).
#[test]
fn point_eval_on_knots_matches_the_volume() {
    let mp = ring_tube(1.0, 1.5, 1.0)
        .refined_with(|_| ([2, 2, 2], [8, 8, 1]))
        .unwrap();
    let asm = Assembler::new(&mp, 1);
    let vol = &mp.patches()[0];
    let mut ws = vol.workspace();
    let values = |d: usize| {
        let mut k: Vec<f64> = vol.knots()[d].knots().to_vec();
        k.dedup();
        let mids: Vec<f64> = k.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
        (k, mids)
    };
    let (mut worst, mut count) = (0.0f64, 0);
    let (v0, v1, v2) = (values(0), values(1), values(2));
    let all = |v: &(Vec<f64>, Vec<f64>)| {
        let mut a = v.0.clone();
        a.extend(&v.1);
        a
    };
    for &a in &all(&v0) {
        for &b in &all(&v1) {
            for &c in &all(&v2) {
                let on_knot = v0.0.contains(&a) || v1.0.contains(&b) || v2.0.contains(&c);
                if !on_knot {
                    continue;
                }
                let xi = [a, b, c];
                let ev = asm.point_eval(&mp, 0, xi).unwrap();
                let (x, j) = vol.eval(xi, &mut ws);
                let je = ev.jacobian(0);
                for r in 0..3 {
                    worst = worst.max((ev.x(0)[r] - x[r]).abs());
                    for c in 0..3 {
                        worst = worst.max((je[r][c] - j[r][c]).abs());
                    }
                }
                count += 1;
            }
        }
    }
    assert!(count > 300, "{count} points");
    assert!(worst < 1e-12, "largest difference {worst:e}");
    // Outside the domain: refused.
    assert!(asm.point_eval(&mp, 0, [1.5, 0.5, 0.5]).is_err());
}

/// The indexed element search gives the element the definition names (the first, in
/// assembly order, whose closed box holds ξ) for points on a grid that hits every knot of a
/// multipatch domain and mid-spans between, and None outside the parameter domain or for NaN.
#[test]
fn element_containing_is_the_first_element_whose_box_holds_the_point() {
    let mp = ogrid_cylinder(1.0, 2.0, 0.45, None).refined(2, 3).unwrap();
    let asm = Assembler::new(&mp, 1);
    let scan = |patch: usize, xi: [f64; 3]| {
        asm.elements()
            .iter()
            .filter(|e| e.patch == patch)
            .find(|e| (0..3).all(|d| xi[d] >= e.lo[d] && xi[d] <= e.hi[d]))
            .copied()
    };
    let mut checked = 0;
    for (patch, p) in mp.patches().iter().enumerate() {
        let values: Vec<Vec<f64>> = (0..3)
            .map(|d| {
                let mut k: Vec<f64> = p.knots()[d].knots().to_vec();
                k.dedup();
                let mut v = k.clone();
                v.extend(k.windows(2).map(|w| 0.5 * (w[0] + w[1])));
                v.push(k[0] - 0.1);
                v.push(k[k.len() - 1] + 0.1);
                v
            })
            .collect();
        for &a in &values[0] {
            for &b in &values[1] {
                for &c in &values[2] {
                    let xi = [a, b, c];
                    let want = scan(patch, xi);
                    let got = asm.element_containing(patch, xi);
                    assert_eq!(
                        got.map(|e| (e.patch, e.span)),
                        want.map(|e| (e.patch, e.span)),
                        "{xi:?}"
                    );
                    checked += usize::from(want.is_some());
                }
            }
        }
        assert!(
            asm.element_containing(patch, [f64::NAN, 0.5, 0.5])
                .is_none()
        );
    }
    assert!(checked > 100, "{checked} points inside");
    assert!(
        asm.element_containing(mp.patches().len(), [0.5; 3])
            .is_none()
    );
}

#[test]
fn hessians_are_exact_for_quadratics_and_vanish_for_the_geometry() {
    // Affinely sheared quadratic B-spline block: the space holds every quadratic
    // polynomial, whose coefficients are its blossoms, so Σ c_a ∇²R_a is the polynomial's
    // Hessian 2Q exactly.
    let mp = crate::multipatch::block([0.0; 3], [1.0; 3])
        .refined(2, 3)
        .unwrap();
    let a_map = [[1.2, 0.3, -0.1], [0.2, 0.9, 0.25], [-0.15, 0.1, 1.4]];
    let b = [0.3, -0.2, 0.5];
    let (p0, _) = mp.global_points();
    let x: Vec<[f64; 3]> = p0
        .iter()
        .map(|p| std::array::from_fn(|i| b[i] + (0..3).map(|j| a_map[i][j] * p[j]).sum::<f64>()))
        .collect();
    let mpd = mp.deformed(&x);
    let q = [[0.7, -0.4, 0.2], [-0.4, 1.1, 0.35], [0.2, 0.35, -0.6]];
    let l = [0.5, -1.0, 2.0];
    // g(ξ) = f(Aξ + b) = ξᵀ M ξ + m·ξ + const with M = AᵀQA, m = 2AᵀQb + Aᵀl.
    let mut m2 = [[0.0; 3]; 3];
    let mut m1 = [0.0; 3];
    for i in 0..3 {
        for j in 0..3 {
            for k in 0..3 {
                for r in 0..3 {
                    m2[i][j] += a_map[k][i] * q[k][r] * a_map[r][j];
                }
            }
        }
        for k in 0..3 {
            m1[i] += a_map[k][i] * l[k];
            for r in 0..3 {
                m1[i] += 2.0 * a_map[k][i] * q[k][r] * b[r];
            }
        }
    }
    let patch = &mpd.patches()[0];
    let nb = patch.num_basis();
    let kv = patch.knots();
    let mut c = vec![0.0; mpd.num_global()];
    for i2 in 0..nb[2] {
        for i1 in 0..nb[1] {
            for i0 in 0..nb[0] {
                let idx = [i0, i1, i2];
                let t = |d: usize, k: usize| kv[d].knots()[idx[d] + k];
                let g: [f64; 3] = std::array::from_fn(|d| 0.5 * (t(d, 1) + t(d, 2)));
                let mut v = (0..3)
                    .map(|i| l[i] * b[i] + (0..3).map(|j| q[i][j] * b[i] * b[j]).sum::<f64>())
                    .sum::<f64>();
                for i in 0..3 {
                    v += m1[i] * g[i];
                    for j in 0..3 {
                        v += m2[i][j]
                            * if i == j {
                                t(i, 1) * t(i, 2)
                            } else {
                                g[i] * g[j]
                            };
                    }
                }
                c[mpd.global(0)[local_index(idx, nb)]] = v;
            }
        }
    }
    let want = [
        2.0 * q[0][0],
        2.0 * q[1][1],
        2.0 * q[2][2],
        2.0 * q[0][1],
        2.0 * q[0][2],
        2.0 * q[1][2],
    ];
    let mut worst = 0.0f64;
    for el in elements(&mpd) {
        let mut ev = ElementEval::with_hessians(&mpd, 0, [3; 3]);
        ev.compute(&mpd, &el).unwrap();
        for qp in 0..ev.num_points() {
            // The coefficients reproduce f itself.
            let xq = ev.x(qp);
            let f: f64 = (0..3)
                .map(|i| l[i] * xq[i] + (0..3).map(|j| q[i][j] * xq[i] * xq[j]).sum::<f64>())
                .sum();
            let fh: f64 = ev
                .values(qp)
                .iter()
                .zip(ev.nodes())
                .map(|(r, &g)| r * c[g])
                .sum();
            assert!((f - fh).abs() < 1e-12, "{f} vs {fh}");
            for m in 0..6 {
                let h: f64 = ev
                    .hessians(qp)
                    .iter()
                    .zip(ev.nodes())
                    .map(|(h, &g)| h[m] * c[g])
                    .sum();
                worst = worst.max((h - want[m]).abs());
            }
        }
    }
    assert!(worst < 1e-11, "{worst}");
    // Curved rational patches: the functions sum to one and reproduce x, so Σ ∇²R_a and
    // Σ x_a ∇²R_a vanish; this exercises the geometric correction of the Hessian.
    let mp = ogrid_cylinder(1.0, 2.0, 0.45, None).refined(2, 2).unwrap();
    let (x, _) = mp.global_points();
    let mut worst = 0.0f64;
    let mut scale = 0.0f64;
    for el in elements(&mp) {
        let mut ev = ElementEval::with_hessians(&mp, el.patch, [3; 3]);
        ev.compute(&mp, &el).unwrap();
        for qp in 0..ev.num_points() {
            for m in 0..6 {
                let mut s = [0.0; 4];
                for (h, &g) in ev.hessians(qp).iter().zip(ev.nodes()) {
                    s[0] += h[m];
                    for k in 0..3 {
                        s[k + 1] += h[m] * x[g][k];
                    }
                    scale = scale.max(h[m].abs());
                }
                worst = s.iter().fold(worst, |w, v| w.max(v.abs()));
            }
        }
    }
    assert!(worst < 1e-10 * scale, "{worst} against {scale}");
}

#[test]
fn patch_test_linear_fields_are_exact() {
    // Isoparametric NURBS reproduce linear fields, so the L²-projected boundary data are
    // the nodal values and the Laplace solution with f = 0 is the linear field itself (up
    // to quadrature error).
    let mp = ogrid_cylinder(1.0, 2.0, 0.45, None).refined(2, 2).unwrap();
    let asm = Assembler::new(&mp, 1);
    let mut a = asm.matrix();
    let mut b = vec![0.0; asm.num_dofs()];
    // The integrands are rational: with the default p + 1 Gauss points the quadrature error
    // alone leaves 4e-4 here (2 elements per patch), with p + 5 it is at round-off.
    let extra = 4;
    asm.assemble(
        &mp,
        &Finer(kernels::Laplace { f: |_| 0.0 }, extra),
        Some(&mut a),
        Some(&mut b),
        Mode::Serial,
    )
    .unwrap();
    let (dofs, vals) =
        project_boundary(&mp, &["inlet", "outlet", "lumen"], 1, |x| vec![linear(x)]).unwrap();
    let (x, _) = mp.global_points();
    for (&d, v) in dofs.iter().zip(&vals) {
        assert!((v - linear(x[d])).abs() < 1e-12, "boundary dof {d}: {v}");
    }
    apply_dirichlet(&mut a, &mut b, &dofs, &vals);
    Cholesky::new(&a).unwrap().solve_in_place(&mut b);
    let worst = b
        .iter()
        .zip(&x)
        .map(|(u, p)| (u - linear(*p)).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-11, "{worst}");
}

fn max_rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let scale = a.iter().map(|v| v.abs()).fold(0.0, f64::max);
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
        / scale
}

#[test]
fn parallel_assembly_equals_serial() {
    let mp = ogrid_cylinder(1.0, 2.0, 0.45, Some(0.2))
        .refined(2, 3)
        .unwrap();
    // Scalar Laplacian with a source.
    let asm = Assembler::new(&mp, 1);
    // The colouring's invariant: no node in two blocks of one colour.
    let mut owner = vec![usize::MAX; mp.num_global()];
    let mut nodes = Vec::new();
    for (c, color) in asm.colors.iter().enumerate() {
        for (b, block) in color.iter().enumerate() {
            for el in &asm.elements[block.clone()] {
                element_nodes(&mp, el, &mut nodes);
                for &g in &nodes {
                    let tag = c * 1_000_000 + b;
                    assert!(owner[g] == usize::MAX || owner[g] == tag || owner[g] / 1_000_000 != c);
                    owner[g] = tag;
                }
            }
        }
    }
    assert!(asm.num_colors() >= 2, "{} colours", asm.num_colors());
    let k = kernels::Laplace {
        f: |x: [f64; 3]| x[0].sin() + x[2],
    };
    let (mut a1, mut a2) = (asm.matrix(), asm.matrix());
    let (mut b1, mut b2) = (vec![0.0; asm.num_dofs()], vec![0.0; asm.num_dofs()]);
    asm.assemble(&mp, &k, Some(&mut a1), Some(&mut b1), Mode::Serial)
        .unwrap();
    asm.assemble(&mp, &k, Some(&mut a2), Some(&mut b2), Mode::Parallel)
        .unwrap();
    assert!(max_rel_diff(a1.values(), a2.values()) < 1e-13);
    assert!(max_rel_diff(&b1, &b2) < 1e-13);
    // Row sums of the stiffness vanish (constants are in the space).
    let mut y = vec![0.0; asm.num_dofs()];
    a1.mul_vec(&vec![1.0; asm.num_dofs()], &mut y);
    let diag = (0..asm.num_dofs())
        .map(|i| a1.get(i, i))
        .fold(0.0, f64::max);
    assert!(y.iter().all(|v| v.abs() < 1e-12 * diag));
    // Vector mass + elasticity.
    let asm3 = Assembler::new(&mp, 3);
    let k3 = kernels::MassElasticity {
        mass: 2.0,
        lambda: 3.0,
        mu: 1.5,
    };
    let (mut m1, mut m2) = (asm3.matrix(), asm3.matrix());
    asm3.assemble(&mp, &k3, Some(&mut m1), None, Mode::Serial)
        .unwrap();
    asm3.assemble(&mp, &k3, Some(&mut m2), None, Mode::Parallel)
        .unwrap();
    assert!(max_rel_diff(m1.values(), m2.values()) < 1e-13);
    // The mass part integrates the volume: 1ᵀ M 1 over one component = m · |Ω|.
    let mut ones = vec![0.0; asm3.num_dofs()];
    for i in 0..mp.num_global() {
        ones[3 * i] = 1.0;
    }
    let mut y = vec![0.0; asm3.num_dofs()];
    m1.mul_vec(&ones, &mut y);
    let vol: f64 = ones.iter().zip(&y).map(|(a, b)| a * b).sum::<f64>() / 2.0;
    let exact = std::f64::consts::PI * 1.2f64.powi(2) * 2.0;
    assert!((vol / exact - 1.0).abs() < 1e-5, "{vol} vs {exact}");
}

#[test]
fn elasticity_kernel_has_rigid_modes_and_the_energy_of_uniform_strain() {
    let mp = ogrid_cylinder(1.0, 2.0, 0.45, None).refined(2, 2).unwrap();
    let asm = Assembler::new(&mp, 3);
    let (lambda, mu) = (3.0, 1.5);
    let k = kernels::MassElasticity {
        mass: 0.0,
        lambda,
        mu,
    };
    let mut a = asm.matrix();
    asm.assemble(&mp, &k, Some(&mut a), None, Mode::Parallel)
        .unwrap();
    let (x, _) = mp.global_points();
    let field =
        |f: &dyn Fn([f64; 3]) -> [f64; 3]| -> Vec<f64> { x.iter().flat_map(|p| f(*p)).collect() };
    let scale = (0..asm.num_dofs()).map(|i| a.get(i, i)).fold(0.0, f64::max);
    let mut y = vec![0.0; asm.num_dofs()];
    // Translations and infinitesimal rotations ω × x carry no strain: K u = 0.
    let modes: [&dyn Fn([f64; 3]) -> [f64; 3]; 4] = [
        &|_| [1.0, 0.0, 0.0],
        &|_| [0.0, 0.0, 1.0],
        &|p| [-p[1], p[0], 0.0],
        &|p| [p[2], 0.0, -p[0]],
    ];
    for (m, f) in modes.iter().enumerate() {
        a.mul_vec(&field(f), &mut y);
        let worst = y.iter().map(|v| v.abs()).fold(0.0, f64::max);
        assert!(worst < 1e-12 * scale, "mode {m}: {worst}");
    }
    // u = E x with E symmetric: uᵀ K u = |Ω| (λ (tr E)² + 2μ E:E).
    let e = [[0.3, 0.1, -0.2], [0.1, -0.4, 0.05], [-0.2, 0.05, 0.25]];
    let u = field(&|p| std::array::from_fn(|i| e[i][0] * p[0] + e[i][1] * p[1] + e[i][2] * p[2]));
    a.mul_vec(&u, &mut y);
    let energy: f64 = u.iter().zip(&y).map(|(p, q)| p * q).sum();
    let tr = e[0][0] + e[1][1] + e[2][2];
    let ee: f64 = e.iter().flatten().map(|v| v * v).sum();
    let vol = std::f64::consts::PI * 2.0;
    let exact = vol * (lambda * tr * tr + 2.0 * mu * ee);
    // |Ω| by Gauss quadrature of the rational map: accurate to ~1e-5 at this mesh.
    assert!((energy / exact - 1.0).abs() < 1e-4, "{energy} vs {exact}");
}

#[test]
fn face_normals_point_outward_and_areas_add_up() {
    let mp = ring_tube(0.5, 1.0, 2.0).refined(2, 2).unwrap();
    let pi = std::f64::consts::PI;
    for (name, area, radial_sign) in [
        ("inner", 2.0 * pi * 0.5 * 2.0, -1.0),
        ("outer", 2.0 * pi * 1.0 * 2.0, 1.0),
        ("inlet", pi * 0.75, 0.0),
    ] {
        let mut total = 0.0;
        for (pf, el) in face_elements(&mp, mp.boundary(name).unwrap()) {
            let mut ev = ElementEval::new(&mp, pf.patch, [4, 4, 4]);
            ev.compute_face(&mp, &el, pf.face).unwrap();
            for q in 0..ev.num_points() {
                total += ev.dx(q);
                if ev.dx(q) == 0.0 {
                    continue;
                }
                let (x, n) = (ev.x(q), ev.normal(q));
                let r = x[0].hypot(x[1]);
                let nr = (n[0] * x[0] + n[1] * x[1]) / r;
                if radial_sign != 0.0 {
                    assert!((nr - radial_sign).abs() < 1e-12, "{name}: n·e_r = {nr}");
                } else {
                    assert!((n[2] + 1.0).abs() < 1e-12, "{name}: n = {n:?}");
                }
            }
        }
        assert!(
            (total / area - 1.0).abs() < 1e-6,
            "{name}: {total} vs {area}"
        );
    }
}

/// Kept evaluations: the second assembly of an unchanged mesh keeps them, and every assembly
/// (kept or fresh, serial or parallel, after the mesh moved and back) equals a plain
/// assembler's bit for bit.
#[test]
fn kept_evaluations_give_the_fresh_assembly_bit_for_bit() {
    let mp = ring_tube(1.0, 1.5, 2.0)
        .refined_with(|_| ([2, 2, 2], [3, 4, 2]))
        .unwrap();
    let k3 = kernels::MassElasticity {
        mass: 2.0,
        lambda: 3.0,
        mu: 1.5,
    };
    let plain = Assembler::new(&mp, 3);
    let kept = Assembler::new(&mp, 3);
    kept.keep_evaluations(64 << 20);
    let (pts, _) = mp.global_points();
    let moved = mp.deformed(
        &pts.iter()
            .map(|x| [1.1 * x[0], x[1] + 0.05 * x[2], x[2]])
            .collect::<Vec<_>>(),
    );
    let bits = |m: &SparseMatrix| m.values().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    for (k, (mesh, mode)) in [
        (&mp, Mode::Serial),
        (&mp, Mode::Parallel),
        (&mp, Mode::Serial),
        (&moved, Mode::Parallel),
        (&moved, Mode::Serial),
        (&moved, Mode::Parallel),
        (&mp, Mode::Serial),
    ]
    .into_iter()
    .enumerate()
    {
        let (mut a, mut b) = (plain.matrix(), kept.matrix());
        let (mut ra, mut rb) = (vec![0.0; plain.num_dofs()], vec![0.0; kept.num_dofs()]);
        plain
            .assemble(mesh, &k3, Some(&mut a), Some(&mut ra), mode)
            .unwrap();
        kept.assemble(mesh, &k3, Some(&mut b), Some(&mut rb), mode)
            .unwrap();
        assert_eq!(bits(&a), bits(&b), "assembly {k}");
        assert!(ra.iter().zip(&rb).all(|(x, y)| x.to_bits() == y.to_bits()));
        // Kept from the second assembly of a mesh on.
        let held = kept.cache.lock().unwrap().kept.is_some();
        assert_eq!(held, matches!(k, 1 | 2 | 4 | 5), "assembly {k}");
    }
    // Without budget, nothing is kept.
    let none = Assembler::new(&mp, 3);
    none.keep_evaluations(1000);
    for _ in 0..2 {
        let mut m = none.matrix();
        none.assemble(&mp, &k3, Some(&mut m), None, Mode::Serial)
            .unwrap();
    }
    assert!(none.cache.lock().unwrap().kept.is_none());
}
