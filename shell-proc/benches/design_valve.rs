//! One Newton iteration of the design valve (issue: shell-proc).
//! `cargo bench -p shell-proc --bench design_valve`.
//!
//! - `newton_iteration/design-609/{threads1,threads2}`: one Newton iteration (element residuals
//!   and tangents, contact search and pair terms, LU refactorization and solve) of a dynamic
//!   step of the leaflets of the paper's design x* on the default root (the geometry pipeline,
//!   21 × 29 = 609 cubic elements per leaflet, the paper's resolution), Fung material, in the
//!   closed state under 80 mmHg with contact active (reached once by the damped quasi-static
//!   closure of `design-valve-closure`, cached under target/).
//! - printed once: the assembly / contact / solve split and the number of contact pairs.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use protocol::message::GenAlpha;
use shell_proc::kinematics::Section;
use shell_proc::material::Material;
use shell_proc::shell::{Loads, Shell, State, predict};
use shell_proc::valve::{clamped_leaflets, design_leaflets};
use shell_proc::verify::{DESIGN_VALVE_CONTACT, design_valve_closure};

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
    let design = Default::default();
    let mut shell = Shell::new(
        design_leaflets(&design, nu, nv).unwrap(),
        Section::new(Material::fung(2.0e6, 2.0e5, 100.0).unwrap(), 0.0386, 3),
        1.0,
        0.0,
        &clamped_leaflets(),
    )
    .unwrap();
    shell.set_contact(Some(DESIGN_VALVE_CONTACT)).unwrap();
    let cache = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../target/design-valve-closed-21x29.bin");
    let cached = std::fs::read(&cache)
        .ok()
        .and_then(|b| State::decode(&b, 3 * shell.num_nodes(), "cached valve").ok());
    let state = match cached {
        Some(s) => s,
        None => {
            let closed = design_valve_closure(
                &design,
                nu,
                nv,
                80.0,
                0.01,
                0.03,
                2e-4,
                2e4,
                DESIGN_VALVE_CONTACT,
            )
            .unwrap();
            println!(
                "closed design valve at 21 × 29 per leaflet: CA {:.4} cm² (pair count {:.4}), {} steps, {:.2} Newton/step, {:.1} s",
                closed.ca_surface, closed.ca, closed.steps, closed.newton_per_step, closed.seconds
            );
            let _ = std::fs::write(&cache, closed.state.encode());
            closed.state
        }
    };
    println!(
        "design valve: {} elements, {} unknowns",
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
            BenchmarkId::new("design-609", format!("threads{threads}")),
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

criterion_group!(benches, newton);
criterion_main!(benches);
