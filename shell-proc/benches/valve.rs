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

use criterion::{Criterion, criterion_group, criterion_main};
use shell_proc::valve::{ValveGeometry, valve_shell};
use shell_proc::verify::{ClosureParams, VALVE_CONTACT, valve_closure};

mod common;

fn newton(c: &mut Criterion) {
    let (nu, nv) = (21, 29);
    let mut shell = valve_shell(
        ValveGeometry::default().leaflets(nu, nv),
        0.0,
        VALVE_CONTACT,
    )
    .unwrap();
    // The closed state (quasi-static closure, ~7 min) is cached under target/.
    let state = common::closed_state(&shell, "valve-closed-21x29.bin", || {
        valve_closure(
            nu,
            nv,
            &ClosureParams {
                contact: VALVE_CONTACT,
                ..ClosureParams::default()
            },
        )
        .unwrap()
    });
    common::newton_iteration(c, "valve-609", &mut shell, &state);
}

fn dynamic_closure(_c: &mut Criterion) {
    let r = valve_closure(
        21,
        29,
        &ClosureParams {
            t_end: 0.1,
            dt: 1e-4,
            damping: 200.0,
            contact: VALVE_CONTACT,
            ..ClosureParams::default()
        },
    );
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
