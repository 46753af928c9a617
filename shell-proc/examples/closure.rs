//! The analytic valve's damped quasi-static closure with every knob on the command line, for
//! studies of the coaptation area (`shell_proc::verify::valve_closure`), or with `design` first
//! the same closure of the paper's design x* on the default root
//! (`shell_proc::verify::design_valve_closure`):
//!
//! ```text
//! cargo run --release -p shell-proc --example closure -- [design] NU NV RAMP T_END DT DAMPING R_C K_C MMHG [EXCLUDE]
//! cargo run --release -p shell-proc --example closure -- 12 16 0.01 0.03 2e-4 2e4 0.05 1e11 80
//! cargo run --release -p shell-proc --example closure -- design 12 16 0.01 0.03 2e-4 2e4 0.05 1e11 80
//! ```
fn main() {
    let usage = "usage: closure [design] NU NV RAMP T_END DT DAMPING R_C K_C MMHG [EXCLUDE]";
    let design = std::env::args().nth(1).as_deref() == Some("design");
    let a: Vec<f64> = std::env::args()
        .skip(if design { 2 } else { 1 })
        .map(|x| {
            x.parse()
                .unwrap_or_else(|_| panic!("`{x}` is not a number\n{usage}"))
        })
        .collect();
    assert!(a.len() == 9 || a.len() == 10, "{usage}");
    let contact = shell_proc::contact::ContactParams {
        radius: a[6],
        stiffness: a[7],
        exclude: a.get(9).copied().unwrap_or(0.1),
    };
    let (nu, nv) = (a[0] as usize, a[1] as usize);
    let run = if design {
        shell_proc::verify::design_valve_closure(
            &Default::default(),
            nu,
            nv,
            a[8],
            a[2],
            a[3],
            a[4],
            a[5],
            contact,
        )
    } else {
        shell_proc::verify::valve_closure(nu, nv, a[8], a[2], a[3], a[4], a[5], contact)
    };
    match run {
        Ok(c) => println!(
            "CA {:.4} cm² (leaflets {:?}), against the surfaces {:.4} cm² ({:?}), max |u| {:.4} cm, {} steps, {:.2} Newton/step, {} retried, {:.1} s, kinetic ratio {:.1e}",
            c.ca,
            c.ca_leaflets,
            c.ca_surface,
            c.ca_surface_leaflets,
            c.max_displacement,
            c.steps,
            c.newton_per_step,
            c.retried,
            c.seconds,
            c.kinetic_ratio
        ),
        Err(e) => {
            eprintln!("closure: {e}");
            std::process::exit(1);
        }
    }
}
