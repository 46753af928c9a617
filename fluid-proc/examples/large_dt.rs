//! Pulsatile pipe flow from rest at a large time step (R 0.5, L 5, blood, no slip, both ends
//! traction-free, ρ∞ 0.5), driven by a body force f_z = A sin(2πt/0.86):
//! `cargo run --release -p fluid-proc --example large_dt -- M NZ DT STEPS A [SUBSTEPS]`
//! prints each step's Newton iterations, residuals, GMRES iterations (0: the sparse-LU
//! fallback) and centreline velocity; SUBSTEPS (default 0) is `NewtonParams::substeps`, how
//! many times a failing step may be halved.
use fluid_proc::solver::{FluidSolver, NewtonParams};
use fluid_proc::verify::pipe;
use fluid_proc::vms::{Fluid, Stabilization};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize| -> f64 { args[i].parse().expect("a number") };
    let (m, nz, dt, steps, amp) = (
        arg(0) as usize,
        arg(1) as usize,
        arg(2),
        arg(3) as usize,
        arg(4),
    );
    let substeps = args.get(5).map_or(0, |_| arg(5) as usize);
    let mut s = FluidSolver::new(
        pipe(0.5, 5.0, m, nz),
        Fluid::BLOOD,
        Stabilization::default(),
    )
    .unwrap();
    s.set_velocity(&["lumen"], |_| [0.0; 3]).unwrap();
    s.add_traction("inlet", 0.0, 0.5).unwrap();
    s.add_traction("outlet", 0.0, 0.5).unwrap();
    let ga = timeint::GenAlpha::from_rho_inf(0.5);
    let params = NewtonParams {
        substeps,
        ..NewtonParams::default()
    };
    let t_all = std::time::Instant::now();
    for n in 0..steps {
        let t = (n as f64 + ga.alpha_f) * dt;
        s.set_body_force([
            0.0,
            0.0,
            amp * (2.0 * std::f64::consts::PI * t / 0.86).sin(),
        ]);
        let t0 = std::time::Instant::now();
        match s.step(dt, ga, &params) {
            Ok(info) => {
                let u = s.probe([0.0, 0.0, 2.5]).expect("inside").0[2];
                let res: Vec<String> = info.residuals.iter().map(|r| format!("{r:.1e}")).collect();
                println!(
                    "step {n}: {} substeps, {} Newton iterations, residuals {}, GMRES {:?}, u_c {u:.3} cm/s, {:.2} s",
                    info.substeps,
                    info.iterations,
                    res.join(" "),
                    info.linear_iterations,
                    t0.elapsed().as_secs_f64()
                );
            }
            Err(e) => {
                println!("step {n}: {e} ({:.2} s)", t0.elapsed().as_secs_f64());
                std::process::exit(1);
            }
        }
    }
    println!("{steps} steps in {:.2} s", t_all.elapsed().as_secs_f64());
}
