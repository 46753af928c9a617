//! Time steps of pulsatile pipe flow (R 0.5, L 5, blood, body-force driven, no slip; ρ∞ 0.5,
//! Δt 1e-3): `cargo run --release -p fluid-proc --example step_bench -- M NZ STEPS [POINTS]`
//! prints seconds per step and per Newton iteration; with POINTS, a disk of about that many
//! immersed points (a stub shell, moving with the flow's direction at 0.1 cm/s) is added and
//! the share of its terms in the step reported.
use fluid_proc::solver::{FluidSolver, NewtonParams};
use fluid_proc::verify::{disk_points, pipe};
use fluid_proc::vms::{Fluid, Stabilization};

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("integers"))
        .collect();
    let (m, nz, steps) = (args[0], args[1], args[2]);
    let points = args.get(3).copied();
    let mut s = FluidSolver::new(
        pipe(0.5, 5.0, m, nz),
        Fluid::BLOOD,
        Stabilization::default(),
    )
    .unwrap();
    s.set_velocity(&["lumen"], |_| [0.0; 3]).unwrap();
    s.add_traction("inlet", 0.0, 0.5).unwrap();
    s.add_traction("outlet", 0.0, 0.5).unwrap();
    if let Some(p) = points {
        let nr = ((p as f64 / 4.0).sqrt()).round().max(1.0) as usize;
        let pts = disk_points(0.45, 2.5, nr, 4 * nr, [0.0, 0.0, 0.1]);
        println!("immersed points: {}", pts.x.len());
        let t = std::time::Instant::now();
        s.set_immersed(pts, false).unwrap();
        println!("locating them: {:.3} s", t.elapsed().as_secs_f64());
    }
    let ga = timeint::GenAlpha::from_rho_inf(0.5);
    let dt = 1e-3;
    let params = NewtonParams {
        rtol: 1e-4,
        ..NewtonParams::default()
    };
    let (mut newton, mut asm, mut sol, mut imm, mut pre) = (0, 0.0, 0.0, 0.0, 0.0);
    let t0 = std::time::Instant::now();
    for n in 0..steps {
        let t = (n as f64 + ga.alpha_f) * dt;
        s.set_body_force([0.0, 0.0, 100.0 * (7.68 * t).cos()]);
        let info = s.step(dt, ga, &params).unwrap();
        newton += info.iterations;
        asm += info.assembly_seconds;
        sol += info.solve_seconds;
        imm += info.immersed_seconds;
        pre += info.preconditioner_seconds;
    }
    let total = t0.elapsed().as_secs_f64();
    let el = s.num_elements();
    println!(
        "{m}×{m}×{nz}: {el} elements, {} unknowns, {steps} steps: {:.3} s per step, {:.2} Newton iterations per step, {:.3} s per iteration (assembly {:.3}, solve {:.3}), {:.4} core-s per element-step on {} threads",
        s.num_dofs(),
        total / steps as f64,
        newton as f64 / steps as f64,
        total / newton.max(1) as f64,
        asm / newton.max(1) as f64,
        sol / newton.max(1) as f64,
        total * rayon::current_num_threads() as f64 / (el * steps) as f64,
        rayon::current_num_threads()
    );
    println!(
        "of the solve: ILU(0) factorizations {:.3} s, GMRES {:.3} s per Newton iteration",
        pre / newton.max(1) as f64,
        (sol - pre) / newton.max(1) as f64
    );
    if points.is_some() {
        println!(
            "immersed terms: {:.3} s per Newton iteration, {:.1} % of it",
            imm / newton.max(1) as f64,
            100.0 * imm / total
        );
    }
}
