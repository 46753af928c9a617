//! Convergence of the L² projection and of Poisson's problem −Δu = f (Dirichlet data
//! L²-projected onto the whole boundary) on curved multipatch 3-D domains, for p = 2 and 3:
//! errors must fall at rate p + 1 in L² and p in the H¹ seminorm.
//!
//! Domains: the thick-walled tube 0.5 ≤ r ≤ 1, 0 ≤ z ≤ 0.5 as four rational ring patches, with
//! (n/2, n, n/2) elements per patch (radial, around, axial: near-cubic elements), and the
//! five-patch O-grid cylinder (core square + four ring patches, three patches meeting at each
//! core corner) with n per direction.
//!
//! On these rational maps the measured rates approach the theory from above (p = 3: 4.65, 4.21,
//! 4.05 for n = 4 → 8 → 16 → 32), so the p = 3 rate is asserted on the four meshes
//! n = 4 … 32 in the ignored test `p3_rates_on_four_refinements` (≈ 30 s in release; run with
//! `cargo test -p iga --release -- --ignored`); the default test asserts p = 2 rates on both
//! domains and compares every error of its tables (p = 3 included) with the committed
//! reference `tests/reference/convergence.json` to 1e-6 relative (regenerate with
//! `VALSALVA_BLESS=1`).

use iga::assembly::{Assembler, Mode, apply_dirichlet, error_norms, kernels, project_boundary};
use iga::multipatch::{Multipatch, ogrid_cylinder, ring_tube};
use iga::solve::Cholesky;

const KX: f64 = 0.6;
const KY: f64 = 0.5;
const KZ: f64 = 0.4;

/// u = sin(k_x x + ½) cos(k_y y) e^{k_z z}: −Δu = (k_x² + k_y² − k_z²) u.
fn exact(x: [f64; 3]) -> (f64, [f64; 3]) {
    let (s, c) = (KX * x[0] + 0.5).sin_cos();
    let (sy, cy) = (KY * x[1]).sin_cos();
    let e = (KZ * x[2]).exp();
    (
        s * cy * e,
        [KX * c * cy * e, -KY * s * sy * e, KZ * s * cy * e],
    )
}

fn source(x: [f64; 3]) -> f64 {
    (KX * KX + KY * KY - KZ * KZ) * exact(x).0
}

fn ring(p: usize, n: usize) -> Multipatch {
    ring_tube(0.5, 1.0, 0.5)
        .refined_with(|_| ([p; 3], [(n / 2).max(1), n, (n / 2).max(1)]))
        .unwrap()
}

fn ogrid(p: usize, n: usize) -> Multipatch {
    ogrid_cylinder(1.0, 1.5, 0.4, None).refined(p, n).unwrap()
}

/// One mesh: [elements, dofs, L² error, H¹ error] of the projection and of Poisson's problem.
fn level(mp: &Multipatch, dirichlet: &[&str]) -> ([f64; 4], [f64; 4]) {
    let asm = Assembler::new(mp, 1);
    let n = asm.num_dofs();
    let mut a = asm.matrix();
    let mut b = vec![0.0; n];
    let size = [mp.num_elements() as f64, n as f64];
    let mass = kernels::Mass { f: |x| exact(x).0 };
    asm.assemble(mp, &mass, Some(&mut a), Some(&mut b), Mode::Parallel)
        .unwrap();
    Cholesky::new(&a).unwrap().solve_in_place(&mut b);
    let (l2p, h1p) = error_norms(mp, &b, 1, exact).unwrap();
    let lap = kernels::Laplace { f: source };
    asm.assemble(mp, &lap, Some(&mut a), Some(&mut b), Mode::Parallel)
        .unwrap();
    let (dofs, vals) = project_boundary(mp, dirichlet, 1, |x| vec![exact(x).0]).unwrap();
    apply_dirichlet(&mut a, &mut b, &dofs, &vals);
    Cholesky::new(&a).unwrap().solve_in_place(&mut b);
    let (l2, h1) = error_norms(mp, &b, 1, exact).unwrap();
    ([size[0], size[1], l2p, h1p], [size[0], size[1], l2, h1])
}

fn rates(rows: &[[f64; 4]], col: usize) -> Vec<f64> {
    rows.windows(2)
        .map(|w| (w[0][col] / w[1][col]).log2())
        .collect()
}

/// Runs the levels; returns the JSON tables and the failed rate checks.
fn study(
    name: &str,
    p: usize,
    meshes: Vec<Multipatch>,
    dirichlet: &[&str],
    check_rates: bool,
    table: &mut serde_json::Map<String, serde_json::Value>,
) -> Vec<String> {
    let rows: Vec<([f64; 4], [f64; 4])> = meshes.iter().map(|m| level(m, dirichlet)).collect();
    let mut failures = Vec::new();
    for (problem, tab) in [
        ("projection", rows.iter().map(|r| r.0).collect::<Vec<_>>()),
        ("poisson", rows.iter().map(|r| r.1).collect::<Vec<_>>()),
    ] {
        let (rl2, rh1) = (rates(&tab, 2), rates(&tab, 3));
        eprintln!("{name} p = {p} {problem}: L² rates {rl2:.3?}, H¹ rates {rh1:.3?}");
        if check_rates {
            for (r, theory, norm) in [(&rl2, p + 1, "L2"), (&rh1, p, "H1")] {
                let last = *r.last().unwrap();
                if (last - theory as f64).abs() > 0.15 {
                    failures.push(format!(
                        "{name} p={p} {problem} {norm}: rate {last:.3}, theory {theory}"
                    ));
                }
            }
        }
        table.insert(
            format!("{name}_p{p}_{problem}"),
            serde_json::json!({
                "elements": tab.iter().map(|r| r[0]).collect::<Vec<_>>(),
                "dofs": tab.iter().map(|r| r[1]).collect::<Vec<_>>(),
                "l2": tab.iter().map(|r| r[2]).collect::<Vec<_>>(),
                "h1": tab.iter().map(|r| r[3]).collect::<Vec<_>>(),
                "l2_rates": rl2,
                "h1_rates": rh1,
            }),
        );
    }
    failures
}

const RING_BOUNDARY: &[&str] = &["inlet", "outlet", "inner", "outer"];
const OGRID_BOUNDARY: &[&str] = &["inlet", "outlet", "lumen"];

#[test]
fn projection_and_poisson_converge_at_the_optimal_rates() {
    let mut table = serde_json::Map::new();
    let levels = [2, 4, 8, 16];
    let mut failures = Vec::new();
    failures.extend(study(
        "ring",
        2,
        levels.iter().map(|&n| ring(2, n)).collect(),
        RING_BOUNDARY,
        true,
        &mut table,
    ));
    failures.extend(study(
        "ogrid",
        2,
        levels.iter().map(|&n| ogrid(2, n)).collect(),
        OGRID_BOUNDARY,
        true,
        &mut table,
    ));
    // p = 3 is still pre-asymptotic at n = 16 (see the module docs): reference only here.
    failures.extend(study(
        "ring",
        3,
        levels.iter().map(|&n| ring(3, n)).collect(),
        RING_BOUNDARY,
        false,
        &mut table,
    ));
    assert!(failures.is_empty(), "{failures:#?}");
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference/convergence.json");
    let got = serde_json::Value::Object(table);
    if std::env::var_os("VALSALVA_BLESS").is_some() {
        std::fs::write(&path, serde_json::to_string_pretty(&got).unwrap() + "\n").unwrap();
        return;
    }
    let text =
        std::fs::read_to_string(&path).expect("reference table (bless with VALSALVA_BLESS=1)");
    let reference: serde_json::Value = serde_json::from_str(&text).unwrap();
    for (key, entry) in got.as_object().unwrap() {
        for norm in ["l2", "h1"] {
            let g = entry[norm].as_array().unwrap();
            let r = reference[key][norm]
                .as_array()
                .unwrap_or_else(|| panic!("{key} missing from the reference"));
            assert_eq!(g.len(), r.len(), "{key}");
            for (a, b) in g.iter().zip(r) {
                let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
                assert!(
                    (a - b).abs() <= 1e-6 * b,
                    "{key} {norm}: {a:e} against reference {b:e}"
                );
            }
        }
    }
}

#[test]
#[ignore = "≈ 30 s in release: the p = 3 rates on n = 4, 8, 16, 32"]
fn p3_rates_on_four_refinements() {
    let mut table = serde_json::Map::new();
    let failures = study(
        "ring",
        3,
        [4, 8, 16, 32].iter().map(|&n| ring(3, n)).collect(),
        RING_BOUNDARY,
        true,
        &mut table,
    );
    assert!(failures.is_empty(), "{failures:#?}");
}
