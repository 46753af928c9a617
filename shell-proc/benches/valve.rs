//! Benchmarks of the leaflet shells (issue: shell-proc). `cargo bench -p shell-proc --bench valve`.
//!
//! - `newton_iteration/valve-609/{threads1,threads2}`: one Newton iteration (element residuals
//!   and tangents, contact search and pair terms, LU refactorization and solve) of a dynamic
//!   step of the analytic three-leaflet valve at the paper's leaflet resolution (21 × 29 = 609
//!   cubic elements per leaflet), Fung material, in the closed state under 80 mmHg with
//!   contact active (reached once by the damped quasi-static closure).
//! - printed once: the assembly / contact / solve split, the number of contact pairs, and the
//!   dynamic closure run of the issue: 0.1 s at Δt = 1e-4 under a prescribed 80 mmHg (ramped
//!   over 10 ms, mass-proportional damping 200 s⁻¹): wall time, Newton iterations per step.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use protocol::message::GenAlpha;
use shell_proc::kinematics::Section;
use shell_proc::material::Material;
use shell_proc::shell::{Loads, Shell, State, predict};
use shell_proc::valve::ValveGeometry;
use shell_proc::verify::{VALVE_CONTACT, valve_closure};

fn valve(nu: usize, nv: usize) -> Shell {
    let g = ValveGeometry::default();
    let mut s = Shell::new(
        g.leaflets(nu, nv),
        Section::new(Material::fung(2.0e6, 2.0e5, 100.0).unwrap(), 0.0386, 3),
        1.0,
        0.0,
        &g.constraints(),
    )
    .unwrap();
    s.set_contact(Some(VALVE_CONTACT)).unwrap();
    s
}

fn pressure(shell: &Shell, mmhg: f64) -> Loads {
    let zero = vec![0.0; 3 * shell.num_nodes()];
    let (normals, _) = shell.quadrature_normals(&zero);
    let mut sign = [0.0; 3];
    for (q, (patch, _, _)) in shell.quadrature_points().enumerate() {
        sign[patch] += normals[q][2];
    }
    Loads {
        pressure: sign.iter().map(|s| -s.signum() * mmhg * 1333.22).collect(),
        ..Loads::default()
    }
}

fn newton(c: &mut Criterion) {
    let (nu, nv) = (21, 29);
    // The closed state (quasi-static closure, ~7 min) is cached under target/.
    let cache =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/valve-closed-21x29.bin");
    let mut shell = valve(nu, nv);
    let cached = std::fs::read(&cache)
        .ok()
        .and_then(|b| State::decode(&b, 3 * shell.num_nodes(), "cached valve").ok());
    let state = match cached {
        Some(s) => s,
        None => {
            let t0 = std::time::Instant::now();
            let closed = valve_closure(nu, nv, 80.0, 0.01, 0.03, 2e-4, 2e4, VALVE_CONTACT).unwrap();
            println!(
                "closed state at 21 × 29 per leaflet: CA {:.4} cm², {} steps, {:.2} Newton/step, {:.1} s",
                closed.ca,
                closed.steps,
                closed.newton_per_step,
                t0.elapsed().as_secs_f64()
            );
            let _ = std::fs::write(&cache, closed.state.encode());
            closed.state
        }
    };
    println!(
        "valve: {} elements, {} unknowns",
        shell.num_elements(),
        shell.num_dofs()
    );
    let loads = pressure(&shell, 80.0);
    let alpha = GenAlpha::from_rho_inf(0.5);
    let dt = 1e-4;
    let prev = state;
    let mut next = predict(&prev, dt, alpha);
    shell
        .step_iteration(&prev, &mut next, dt, alpha, &loads)
        .unwrap();
    shell.reset_timing();
    let reps = 5;
    for _ in 0..reps {
        let mut next = predict(&prev, dt, alpha);
        shell
            .step_iteration(&prev, &mut next, dt, alpha, &loads)
            .unwrap();
    }
    let t = shell.timing();
    println!(
        "one Newton iteration (2 threads): assembly {:.3} s, contact {:.3} s ({} pairs), solve {:.3} s, total {:.3} s",
        t.assembly / reps as f64,
        t.contact / reps as f64,
        shell.contact_pairs().len(),
        t.solve / reps as f64,
        (t.assembly + t.contact + t.solve) / reps as f64
    );
    let mut group = c.benchmark_group("newton_iteration");
    group.sample_size(10);
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        group.bench_with_input(
            BenchmarkId::new("valve-609", format!("threads{threads}")),
            &threads,
            |b, _| {
                b.iter(|| {
                    pool.install(|| {
                        let mut next = predict(&prev, dt, alpha);
                        shell
                            .step_iteration(&prev, &mut next, dt, alpha, &loads)
                            .unwrap()
                    })
                })
            },
        );
    }
    group.finish();
}

fn dynamic_closure(_c: &mut Criterion) {
    let r = valve_closure(21, 29, 80.0, 0.01, 0.1, 1e-4, 200.0, VALVE_CONTACT);
    match r {
        Ok(c) => println!(
            "dynamic closure 0.1 s at Δt = 1e-4 (21 × 29 per leaflet): {:.1} s wall, {:.2} Newton iterations per step, {} steps retried with substeps, CA {:.4} cm²",
            c.seconds, c.newton_per_step, c.retried, c.ca
        ),
        Err(e) => println!("dynamic closure 0.1 s at Δt = 1e-4 FAILED: {e}"),
    }
}

criterion_group!(benches, newton, dynamic_closure);
criterion_main!(benches);
