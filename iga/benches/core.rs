//! Benchmarks of the spline core (issue: spline and assembly core). Run with
//! `cargo bench -p iga --bench core` (all) or with a filter, e.g. `-- assembly`.
//!
//! - `assembly/{laplace,vector}/{16,32}/{serial,threads1,threads2}`: element throughput of a
//!   p = 2 scalar Laplacian and a 3-component mass + elasticity operator on n³ elements of a box;
//! - `kernel/{laplace,vector}` and `dense/faer_matmul_512`: the element kernel's flop rate
//!   (throughput in flops) next to faer's single-thread dense GEMM;
//! - `direct/{cholesky,lu}_{factor,refactor,solve}`: the 3-D p = 2 Laplacian on 32³ elements;
//! - `gmres/ilu0/{n}`: convection–diffusion at Péclet 100 on three meshes up to > 2·10⁵
//!   unknowns (iteration counts printed to stderr);
//! - `locate/{cold,warm}`: 30,000 points in a ≈ 10,000-element deformed O-grid tube.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use iga::assembly::{Assembler, ElementEval, Kernel, Mode, apply_dirichlet, elements, kernels};
use iga::krylov::{CsrMatrix, Gmres, GmresParams, Ilu0};
use iga::locate::{LocateParams, Location, Locator};
use iga::multipatch::{Multipatch, block, ogrid_cylinder};
use iga::solve::{Cholesky, SparseLu};

fn pool(n: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .expect("thread pool")
}

fn laplace() -> kernels::Laplace<impl Fn([f64; 3]) -> f64 + Sync> {
    kernels::Laplace {
        f: |x: [f64; 3]| x[0] + 1.0,
    }
}

fn vector() -> kernels::MassElasticity {
    kernels::MassElasticity {
        mass: 1e3,
        lambda: 2.0,
        mu: 1.0,
    }
}

fn assemble_group<K: Kernel>(c: &mut Criterion, name: &str, kernel: &K) {
    let mut g = c.benchmark_group(format!("assembly/{name}"));
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    for n in [16usize, 32] {
        let mp = block([0.0; 3], [1.0; 3]).refined(2, n).unwrap();
        let asm = Assembler::new(&mp, kernel.components());
        let mut a = asm.matrix();
        g.throughput(Throughput::Elements(mp.num_elements() as u64));
        g.bench_function(BenchmarkId::new(format!("{n}"), "serial"), |b| {
            b.iter(|| {
                asm.assemble(&mp, kernel, Some(&mut a), None, Mode::Serial)
                    .unwrap()
            })
        });
        for t in [1, 2] {
            let p = pool(t);
            g.bench_function(
                BenchmarkId::new(format!("{n}"), format!("threads{t}")),
                |b| {
                    b.iter(|| {
                        p.install(|| {
                            asm.assemble(&mp, kernel, Some(&mut a), None, Mode::Parallel)
                                .unwrap()
                        })
                    })
                },
            );
        }
    }
    g.finish();
}

fn assembly(c: &mut Criterion) {
    assemble_group(c, "laplace", &laplace());
    assemble_group(c, "vector", &vector());
}

fn kernel_rate(c: &mut Criterion) {
    let mp = block([0.0; 3], [1.0; 3]).refined(2, 4).unwrap();
    let el = elements(&mp)[5];
    let mut ev = ElementEval::new(&mp, 0, [3, 3, 3]);
    ev.compute(&mp, &el).unwrap();
    let (n, nq) = (ev.num_local() as u64, ev.num_points() as u64);
    let mut g = c.benchmark_group("kernel");
    // Laplace: scaling 3 nq n, then the GEMM Gᵀ G with G (3 nq × n): 2 n² (3 nq).
    g.throughput(Throughput::Elements(3 * nq * n + 6 * n * n * nq));
    let mut ke = vec![0.0; (n * n) as usize];
    let k = laplace();
    g.bench_function("laplace", |b| {
        b.iter(|| {
            ke.iter_mut().for_each(|v| *v = 0.0);
            k.element(&ev, Some(&mut ke), None);
            black_box(&ke);
        })
    });
    // Mass + elasticity: scaling 4 nq n, GEMMs Gᵀ G (2 (3n)² nq) and R̃ᵀ R̃ (2 n² nq), then per
    // pair (a, b) 5 flops for the diagonal and 9 entries × 4.
    g.throughput(Throughput::Elements(
        4 * nq * n + 18 * n * n * nq + 2 * n * n * nq + 41 * n * n,
    ));
    let mut ke = vec![0.0; (9 * n * n) as usize];
    let k = vector();
    g.bench_function("vector", |b| {
        b.iter(|| {
            ke.iter_mut().for_each(|v| *v = 0.0);
            k.element(&ev, Some(&mut ke), None);
            black_box(&ke);
        })
    });
    // Basis and geometry of one element (27 points).
    g.throughput(Throughput::Elements(1));
    g.bench_function("element_eval", |b| b.iter(|| ev.compute(&mp, &el).unwrap()));
    g.finish();
    let mut g = c.benchmark_group("dense");
    let m = 512;
    let a = faer::Mat::<f64>::from_fn(m, m, |i, j| ((i * 7 + j * 3) % 11) as f64);
    let bm = faer::Mat::<f64>::from_fn(m, m, |i, j| ((i + 2 * j) % 5) as f64);
    let mut out = faer::Mat::<f64>::zeros(m, m);
    g.throughput(Throughput::Elements(2 * (m * m * m) as u64));
    g.bench_function("faer_matmul_512", |b| {
        b.iter(|| {
            faer::linalg::matmul::matmul(
                out.as_mut(),
                faer::Accum::Replace,
                a.as_ref(),
                bm.as_ref(),
                1.0,
                faer::Par::Seq,
            );
            black_box(&out);
        })
    });
    g.finish();
}

fn direct(c: &mut Criterion) {
    let mp = block([0.0; 3], [1.0; 3]).refined(2, 32).unwrap();
    let asm = Assembler::new(&mp, 1);
    let mut a = asm.matrix();
    let mut rhs = vec![0.0; asm.num_dofs()];
    asm.assemble(
        &mp,
        &laplace(),
        Some(&mut a),
        Some(&mut rhs),
        Mode::Parallel,
    )
    .unwrap();
    let mut bnd = Vec::new();
    for f in ["x0", "x1", "y0", "y1", "z0", "z1"] {
        bnd.extend(mp.boundary_nodes(f).unwrap());
    }
    bnd.sort_unstable();
    bnd.dedup();
    let zeros = vec![0.0; bnd.len()];
    apply_dirichlet(&mut a, &mut rhs, &bnd, &zeros);
    eprintln!(
        "direct: {} unknowns, {} stored entries",
        asm.num_dofs(),
        a.values().len()
    );
    let mut g = c.benchmark_group("direct");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    g.bench_function("cholesky_factor", |b| b.iter(|| Cholesky::new(&a).unwrap()));
    let mut ch = Cholesky::analyze(&a).unwrap();
    g.bench_function("cholesky_refactor", |b| b.iter(|| ch.factor(&a).unwrap()));
    g.bench_function("cholesky_solve", |b| {
        b.iter(|| {
            let mut x = rhs.clone();
            ch.solve_in_place(&mut x);
            black_box(x)
        })
    });
    g.bench_function("lu_factor", |b| b.iter(|| SparseLu::new(&a).unwrap()));
    let mut lu = SparseLu::analyze(&a).unwrap();
    g.bench_function("lu_refactor", |b| b.iter(|| lu.factor(&a).unwrap()));
    g.bench_function("lu_solve", |b| {
        b.iter(|| {
            let mut x = rhs.clone();
            lu.solve_in_place(&mut x);
            black_box(x)
        })
    });
    g.finish();
}

/// Convection–diffusion on the unit box, b = (1, 1, 1)/√3, κ = 0.01 (Péclet |b| L/κ = 100),
/// SUPG, u = 0 on the inflow faces x0, y0, z0.
fn cd_system(n: usize) -> (CsrMatrix, Vec<f64>) {
    let mp: Multipatch = block([0.0; 3], [1.0; 3]).refined(2, n).unwrap();
    let asm = Assembler::new(&mp, 1);
    let s = 1.0 / 3f64.sqrt();
    let k = kernels::ConvectionDiffusion {
        kappa: 0.01,
        velocity: move |_x: [f64; 3]| [s, s, s],
        f: |x: [f64; 3]| 1.0 + x[0] * x[1],
    };
    let mut a = asm.matrix();
    let mut rhs = vec![0.0; asm.num_dofs()];
    asm.assemble(&mp, &k, Some(&mut a), Some(&mut rhs), Mode::Parallel)
        .unwrap();
    let mut bnd = Vec::new();
    for f in ["x0", "y0", "z0"] {
        bnd.extend(mp.boundary_nodes(f).unwrap());
    }
    bnd.sort_unstable();
    bnd.dedup();
    let zeros = vec![0.0; bnd.len()];
    apply_dirichlet(&mut a, &mut rhs, &bnd, &zeros);
    (CsrMatrix::from_csc(&a), rhs)
}

fn gmres(c: &mut Criterion) {
    let mut g = c.benchmark_group("gmres");
    g.sample_size(10).measurement_time(Duration::from_secs(15));
    let mut counts = Vec::new();
    for n in [26usize, 40, 58] {
        let (a, b) = cd_system(n);
        let ilu = Ilu0::new(&a).unwrap();
        let mut solver = Gmres::new(GmresParams {
            restart: 50,
            rtol: 1e-8,
            max_iter: 5000,
            ..Default::default()
        });
        let mut x = vec![0.0; b.len()];
        let info = solver.solve(&a, &ilu, &b, &mut x).unwrap();
        eprintln!(
            "gmres: n = {n}: {} unknowns, {} iterations, residual {:.2e}",
            b.len(),
            info.iterations,
            info.residual
        );
        counts.push((b.len() as f64, info.iterations as f64));
        g.bench_function(BenchmarkId::new("ilu0", b.len()), |bch| {
            bch.iter(|| {
                x.iter_mut().for_each(|v| *v = 0.0);
                solver.solve(&a, &ilu, &b, &mut x).unwrap()
            })
        });
        g.bench_function(BenchmarkId::new("ilu0_setup", b.len()), |bch| {
            bch.iter(|| Ilu0::new(&a).unwrap())
        });
    }
    let (first, last) = (counts[0], counts[counts.len() - 1]);
    eprintln!(
        "gmres: growth exponent of iterations in unknowns: {:.3}",
        (last.1 / first.1).ln() / (last.0 / first.0).ln()
    );
    g.finish();
}

fn locate(c: &mut Criterion) {
    // Core a × a × c, rings r × a × c, wall rings t × a × c: a c (a + 4 r + 4 t) elements.
    let (a, r, t, cz) = (10, 5, 2, 26);
    let base = ogrid_cylinder(1.2, 6.0, 0.45, Some(0.2));
    let mp = base
        .refined_with(|p| {
            let parts = match p {
                0 => [a, a, cz],
                1..=4 => [r, a, cz],
                _ => [t, a, cz],
            };
            ([2; 3], parts)
        })
        .unwrap();
    let (x, _) = mp.global_points();
    let moved: Vec<[f64; 3]> = x
        .iter()
        .map(|p| {
            let s = 1.0 + 0.1 * (0.7 * p[2]).sin();
            [s * p[0] + 0.1 * (0.4 * p[2]).sin(), s * p[1], p[2]]
        })
        .collect();
    let mp = mp.deformed(&moved);
    let mut state = 12345u64;
    let mut rnd = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut ws: Vec<_> = mp.patches().iter().map(|p| p.workspace()).collect();
    let pts: Vec<[f64; 3]> = (0..30_000)
        .map(|_| {
            let p = ((rnd() * mp.patches().len() as f64) as usize).min(mp.patches().len() - 1);
            mp.patches()[p].eval([rnd(), rnd(), rnd()], &mut ws[p]).0
        })
        .collect();
    eprintln!(
        "locate: {} elements, {} points",
        mp.num_elements(),
        pts.len()
    );
    let loc = Locator::new(&mp, LocateParams::default());
    let mut g = c.benchmark_group("locate");
    g.sample_size(20);
    g.throughput(Throughput::Elements(pts.len() as u64));
    let mut out = vec![Location::Outside; pts.len()];
    g.bench_function("index", |b| {
        b.iter(|| Locator::new(&mp, LocateParams::default()))
    });
    g.bench_function("cold", |b| {
        b.iter(|| {
            out.iter_mut().for_each(|l| *l = Location::Outside);
            loc.locate_all(&pts, &mut out);
        })
    });
    let missing = out.iter().filter(|l| **l == Location::Outside).count();
    eprintln!("locate: {missing} points not found");
    g.bench_function("warm", |b| b.iter(|| loc.locate_all(&pts, &mut out)));
    g.finish();
}

criterion_group!(benches, assembly, kernel_rate, direct, gmres, locate);
criterion_main!(benches);
