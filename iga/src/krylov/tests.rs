//! Tests of the Krylov solvers, the sparse formats and the preconditioners.

use super::*;
use crate::assembly::{Assembler, Mode, apply_dirichlet, kernels};
use crate::multipatch::ogrid_cylinder;
use crate::solve::SparseLu;

/// Convection-dominated flow along a pipe: b = U (1 − r²) e_z + swirl, Péclet U L/κ = 100.
fn system() -> (SparseMatrix, Vec<f64>) {
    let mp = ogrid_cylinder(1.0, 2.0, 0.45, None).refined(2, 4).unwrap();
    let asm = Assembler::new(&mp, 1);
    let k = kernels::ConvectionDiffusion {
        kappa: 0.02,
        velocity: |x: [f64; 3]| {
            let r2 = x[0] * x[0] + x[1] * x[1];
            [-0.3 * x[1], 0.3 * x[0], 1.0 - r2]
        },
        f: |x: [f64; 3]| 1.0 + x[0],
    };
    let mut a = asm.matrix();
    let mut b = vec![0.0; asm.num_dofs()];
    asm.assemble(&mp, &k, Some(&mut a), Some(&mut b), Mode::Parallel)
        .unwrap();
    let dofs = mp.boundary_nodes("inlet").unwrap();
    let vals = vec![0.0; dofs.len()];
    apply_dirichlet(&mut a, &mut b, &dofs, &vals);
    (a, b)
}

fn residual(a: &SparseMatrix, b: &[f64], x: &[f64]) -> f64 {
    let mut y = vec![0.0; b.len()];
    a.mul_vec(x, &mut y);
    let r: f64 = y
        .iter()
        .zip(b)
        .map(|(p, q)| (p - q).powi(2))
        .sum::<f64>()
        .sqrt();
    r / b.iter().map(|v| v * v).sum::<f64>().sqrt()
}

#[test]
fn gmres_with_ilu0_matches_the_direct_solve() {
    let (a, b) = system();
    let mut direct = b.clone();
    SparseLu::new(&a).unwrap().solve_in_place(&mut direct);
    let csr = CsrMatrix::from_csc(&a);
    let ilu = Ilu0::new(&csr).unwrap();
    let mut gm = Gmres::new(GmresParams {
        restart: 30,
        rtol: 1e-10,
        ..Default::default()
    });
    let mut x = vec![0.0; b.len()];
    let info = gm.solve(&csr, &ilu, &b, &mut x).unwrap();
    assert!(info.residual <= 1e-10, "{info:?}");
    assert!(
        (residual(&a, &b, &x) - info.residual).abs() < 1e-13,
        "reported residual is the true one"
    );
    let scale = direct.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let err = x
        .iter()
        .zip(&direct)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max);
    assert!(err < 1e-7 * scale, "{err} against {scale}");
    // ILU(0) needs far fewer iterations than Jacobi or nothing.
    let mut x2 = vec![0.0; b.len()];
    let jac = gm
        .solve(&csr, &Jacobi::new(&csr).unwrap(), &b, &mut x2)
        .unwrap();
    assert!(jac.iterations > 2 * info.iterations, "{jac:?} vs {info:?}");
    // Restarts with a warm start converge immediately.
    let again = gm.solve(&csr, &ilu, &b, &mut x).unwrap();
    assert_eq!(again.iterations, 0);
    // A limited solve stops at its limit; continuing from its iterate converges to the
    // same solution.
    let mut x3 = vec![0.0; b.len()];
    match gm.solve_limited(&csr, &ilu, &b, &mut x3, 3) {
        Err(IgaError::NoConvergence { iterations, .. }) => assert_eq!(iterations, 3),
        other => panic!("{other:?}"),
    }
    let rest = gm.solve(&csr, &ilu, &b, &mut x3).unwrap();
    assert!(rest.residual <= 1e-10 && rest.iterations > 0, "{rest:?}");
    let err3 = x3
        .iter()
        .zip(&direct)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max);
    assert!(err3 < 1e-7 * scale, "{err3} against {scale}");
}

#[test]
fn refactorization_and_refresh_follow_new_values() {
    let (mut a, _) = system();
    let mut csr = CsrMatrix::from_csc(&a);
    let mut ilu = Ilu0::new(&csr).unwrap();
    a.values_mut()
        .iter_mut()
        .enumerate()
        .for_each(|(k, v)| *v *= 1.0 + 0.1 * ((k % 7) as f64));
    csr.refresh(&a);
    ilu.refactor(&csr).unwrap();
    let fresh = Ilu0::new(&CsrMatrix::from_csc(&a)).unwrap();
    assert_eq!(ilu.lu, fresh.lu);
    let x: Vec<f64> = (0..a.nrows()).map(|i| (i as f64).sin()).collect();
    let (mut y1, mut y2) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    csr.apply(&x, &mut y1);
    a.mul_vec(&x, &mut y2);
    let d = y1
        .iter()
        .zip(&y2)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max);
    assert!(d < 1e-12, "{d}");
}

/// Vector mass + elasticity (3 unknowns per control point), with a nonsymmetric part in
/// each diagonal block so that the pivot blocks are general.
fn elasticity() -> SparseMatrix {
    let mp = ogrid_cylinder(1.0, 2.0, 0.45, None).refined(2, 3).unwrap();
    let asm = Assembler::new(&mp, 3);
    let k = kernels::MassElasticity {
        mass: 2.0,
        lambda: 3.0,
        mu: 1.5,
    };
    let mut a = asm.matrix();
    asm.assemble(&mp, &k, Some(&mut a), None, Mode::Parallel)
        .unwrap();
    let (cp, ri) = (
        a.pattern().col_ptr().to_vec(),
        a.pattern().row_idx().to_vec(),
    );
    for j in 0..a.nrows() {
        for k in cp[j]..cp[j + 1] {
            let i = ri[k];
            if i / 3 == j / 3 && i != j {
                a.values_mut()[k] += 0.3 * (i as f64 - j as f64);
            }
        }
    }
    a
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max)
}

#[test]
fn block_csr_multiplies_as_the_assembled_matrix() {
    let mut a = elasticity();
    let mut bsr = BlockCsr::<3>::from_csc(&a).unwrap();
    let x: Vec<f64> = (0..a.nrows()).map(|i| (0.37 * i as f64).sin()).collect();
    let (mut y1, mut y2) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    bsr.apply(&x, &mut y1);
    a.mul_vec(&x, &mut y2);
    let scale = y2.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(max_abs_diff(&y1, &y2) < 1e-13 * scale);
    // New values, same pattern.
    a.values_mut().iter_mut().for_each(|v| *v *= -2.0);
    bsr.refresh(&a);
    bsr.apply(&x, &mut y1);
    a.mul_vec(&x, &mut y2);
    assert!(max_abs_diff(&y1, &y2) < 2e-13 * scale);
    // An order that is not a multiple of the block size is refused.
    assert!(BlockCsr::<4>::from_csc(&a).is_err());
}

#[test]
fn block_ilu0_of_one_by_one_blocks_is_the_scalar_ilu0() {
    let (a, b) = system();
    let scalar = Ilu0::new(&CsrMatrix::from_csc(&a)).unwrap();
    let block = BlockIlu0::new(&BlockCsr::<1>::from_csc(&a).unwrap()).unwrap();
    let (mut z1, mut z2) = (vec![0.0; b.len()], vec![0.0; b.len()]);
    scalar.apply(&b, &mut z1);
    block.apply_f64(&b, &mut z2);
    let scale = z1.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(max_abs_diff(&z1, &z2) < 1e-12 * scale);
}

/// On a block-triangular matrix BILU(0) makes no fill to drop: it is the exact LU, so
/// A M⁻¹ r = r.
#[test]
fn block_ilu0_is_exact_on_block_triangular_matrices() {
    for lower in [false, true] {
        let mut a = elasticity();
        let (cp, ri) = (
            a.pattern().col_ptr().to_vec(),
            a.pattern().row_idx().to_vec(),
        );
        for j in 0..a.nrows() {
            for k in cp[j]..cp[j + 1] {
                let (ib, jb) = (ri[k] / 3, j / 3);
                if (lower && jb > ib) || (!lower && jb < ib) {
                    a.values_mut()[k] = 0.0;
                }
            }
        }
        let bsr = BlockCsr::<3>::from_csc(&a).unwrap();
        let ilu = BlockIlu0::new(&bsr).unwrap();
        let r: Vec<f64> = (0..a.nrows()).map(|i| (0.11 * i as f64).cos()).collect();
        let (mut z, mut y) = (vec![0.0; r.len()], vec![0.0; r.len()]);
        ilu.apply_f64(&r, &mut z);
        bsr.apply(&z, &mut y);
        let err = max_abs_diff(&y, &r);
        assert!(err < 1e-10, "lower {lower}: {err}");
        // Applied from the f32 copy, it is the exact LU to f32's rounding: the factors'
        // relative 2⁻²⁴ times the growth through the sweeps.
        let mut z32 = vec![0.0; r.len()];
        Preconditioner::apply(&ilu, &r, &mut z32);
        let scale = z.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let dev = max_abs_diff(&z32, &z) / scale;
        assert!(
            dev < 5e-7 && dev > 1e-10,
            "lower {lower}: f32 vs f64 factors {dev:e}"
        );
        eprintln!("lower {lower}: f32 factors deviate by {dev:e} (relative)");
    }
}

#[test]
fn gmres_with_block_ilu0_matches_the_direct_solve() {
    let a = elasticity();
    let b: Vec<f64> = (0..a.nrows())
        .map(|i| 1.0 + (0.2 * i as f64).sin())
        .collect();
    let mut direct = b.clone();
    SparseLu::new(&a).unwrap().solve_in_place(&mut direct);
    let bsr = BlockCsr::<3>::from_csc(&a).unwrap();
    let ilu = BlockIlu0::new(&bsr).unwrap();
    let mut gm = Gmres::new(GmresParams {
        restart: 30,
        rtol: 1e-10,
        ..Default::default()
    });
    let mut x = vec![0.0; b.len()];
    let info = gm.solve(&bsr, &ilu, &b, &mut x).unwrap();
    assert!(info.residual <= 1e-10, "{info:?}");
    let scale = direct.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(max_abs_diff(&x, &direct) < 1e-7 * scale);
    // A singular pivot block is refused, naming its block row.
    let mut bad = a.clone();
    let (cp, ri) = (
        bad.pattern().col_ptr().to_vec(),
        bad.pattern().row_idx().to_vec(),
    );
    for j in 0..3 {
        for k in cp[j]..cp[j + 1] {
            if ri[k] < 3 {
                bad.values_mut()[k] = 1.0;
            }
        }
    }
    match BlockIlu0::new(&BlockCsr::<3>::from_csc(&bad).unwrap()) {
        Err(IgaError::Factorization { detail, .. }) => {
            assert!(detail.contains("block row 0"), "{detail}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn exhausted_iterations_are_an_error_with_the_true_residual() {
    let (a, b) = system();
    let csr = CsrMatrix::from_csc(&a);
    let mut gm = Gmres::new(GmresParams {
        restart: 5,
        max_iter: 7,
        ..Default::default()
    });
    let mut x = vec![0.0; b.len()];
    match gm.solve(&csr, &Identity, &b, &mut x) {
        Err(IgaError::NoConvergence {
            iterations,
            residual: r,
            ..
        }) => {
            assert_eq!(iterations, 7);
            assert!((r - residual(&a, &b, &x)).abs() < 1e-12);
        }
        other => panic!("{other:?}"),
    }
}
