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

use criterion::{Criterion, criterion_group, criterion_main};
use shell_proc::valve::{design_leaflets, valve_shell};
use shell_proc::verify::{DESIGN_VALVE_CONTACT, design_check_closure};

mod common;

fn newton(c: &mut Criterion) {
    let (nu, nv) = (21, 29);
    let leaflets = design_leaflets(&Default::default(), nu, nv).unwrap();
    let mut shell = valve_shell(leaflets, 0.0, DESIGN_VALVE_CONTACT).unwrap();
    let state = common::closed_state(&shell, "design-valve-closed-21x29.bin", || {
        design_check_closure(nu, nv).unwrap()
    });
    common::newton_iteration(c, "design-609", &mut shell, &state);
}

criterion_group!(benches, newton);
criterion_main!(benches);
