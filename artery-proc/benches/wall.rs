//! Benchmarks of the artery wall (issue: artery-proc). `cargo bench -p artery-proc --bench wall`.
//!
//! - `newton_iteration/8928/{threads1,threads2}`: one Newton iteration (assembly of residual and
//!   tangent, Cholesky refactorization, GMRES on the follower-pressure tangent) of a dynamic step
//!   at the paper's wall resolution: a ring tube of 4 × 2 × 18 × 62 = 8,928 quadratic elements
//!   (radial × around per quarter × axial), sliding ends, 100 mmHg on the lumen.
//! - printed once: the assembly / solve split, peak memory (VmHWM), and the prestress fixed point
//!   for 100 mmHg on the same wall (iterations, max |y| history, wall time).

use artery_proc::material::NeoHookean;
use artery_proc::prestress::{PrestressParams, compute_prestress};
use artery_proc::verify::{MMHG, tube};
use artery_proc::wall::{Constraint, Loads, State, Wall, predict};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

/// 4 patches × `around` × 2 radial × `axial` = 8,928 elements for (18, 62) and (9, 124).
fn paper_wall(constraints: &[Constraint], around: usize, axial: usize) -> Wall {
    let mesh = tube(1.3, 1.55, 10.0, 2, around, axial);
    let mat = NeoHookean::from_young_poisson(1e7, 0.45).unwrap();
    Wall::new(mesh, mat, 1.0, 1e4, constraints).unwrap()
}

fn sliding() -> Vec<Constraint> {
    vec![
        Constraint::Sliding("inlet".into()),
        Constraint::Sliding("outlet".into()),
    ]
}

fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|v| v.parse::<f64>().ok())
            })
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn newton(c: &mut Criterion) {
    let mut wall = paper_wall(&sliding(), 18, 62);
    println!(
        "wall: {} elements, {} dofs",
        wall.num_elements(),
        wall.num_dofs()
    );
    let n = wall.num_dofs();
    // The parameters the wall runs with under the coupler.
    let alpha = timeint::GenAlpha::from_rho_inf(0.5);
    let dt = 1e-4;
    let prev = State::zeros(n);
    let loads = Loads {
        pressure: vec![("inner".into(), 100.0 * MMHG)],
        ..Loads::default()
    };
    // Warm-up: symbolic analysis, then report the split of one steady iteration.
    let mut next = predict(&prev, dt, alpha);
    wall.step_iteration(&prev, &mut next, dt, alpha, &loads)
        .unwrap();
    let info = wall
        .step_iteration(&prev, &mut next, dt, alpha, &loads)
        .unwrap();
    println!(
        "one iteration (2 threads): assembly {:.3} s, solve {:.3} s ({} GMRES iterations); peak memory {:.0} MiB",
        info.seconds.0,
        info.seconds.1,
        info.krylov_iterations,
        peak_rss_mib()
    );
    let mut g = c.benchmark_group("newton_iteration");
    g.sample_size(10);
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        g.bench_function(BenchmarkId::new("8928", format!("threads{threads}")), |b| {
            b.iter(|| {
                pool.install(|| {
                    let mut next = predict(&prev, dt, alpha);
                    wall.step_iteration(&prev, &mut next, dt, alpha, &loads)
                        .unwrap()
                })
            })
        });
    }
    g.finish();
}

fn prestress(_c: &mut Criterion) {
    // Static fixed point: sliding ends plus the two symmetry planes that remove rigid modes.
    let mut cons = sliding();
    cons.push(Constraint::Symmetry { axis: 0, at: 0.0 });
    cons.push(Constraint::Symmetry { axis: 1, at: 0.0 });
    // An odd count around puts control points on the symmetry planes.
    let mut wall = paper_wall(&cons, 9, 124);
    let loads = Loads {
        pressure: vec![("inner".into(), 100.0 * MMHG)],
        ..Loads::default()
    };
    let info = compute_prestress(&mut wall, &loads, &PrestressParams::default()).unwrap();
    println!(
        "prestress (8,928 elements, 100 mmHg): {} iterations, Newton iterations {:?}, max |y| {:?} cm, {:.1} s",
        info.history.len(),
        info.newton_iterations,
        info.history,
        info.seconds
    );
}

criterion_group!(benches, newton, prestress);
criterion_main!(benches);
