//! The analytic valve's damped quasi-static closure (`shell_proc::verify::valve_closure`), or
//! with `design` first the same closure of the paper's design x* on the default root
//! (`shell_proc::verify::design_valve_closure`), every knob an option with the
//! `design-valve-closure` check's value as default:
//!
//! ```text
//! cargo run --release -p shell-proc --example closure -- [design] NU NV [--mmhg 80] [--ramp 0.01]
//!     [--t-end 0.03] [--dt 2e-4] [--damping 2e4] [--rc 0.05] [--kc 1e11] [--exclude 0.05]
//! cargo run --release -p shell-proc --example closure -- design 12 16
//! cargo run --release -p shell-proc --example closure -- 12 16 --exclude 0.1
//! ```
use shell_proc::verify::{ClosureParams, design_valve_closure, valve_closure};

fn main() {
    let usage = "usage: closure [design] NU NV [--mmhg P] [--ramp S] [--t-end S] [--dt S] \
                 [--damping 1/S] [--rc CM] [--kc DYN/CM6] [--exclude CM]";
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let design = args.first().map(String::as_str) == Some("design");
    if design {
        args.remove(0);
    }
    let num = |s: &str| -> f64 {
        s.parse()
            .unwrap_or_else(|_| panic!("`{s}` is not a number\n{usage}"))
    };
    assert!(args.len() >= 2, "{usage}");
    let (nu, nv) = (num(&args[0]) as usize, num(&args[1]) as usize);
    let mut p = ClosureParams::default();
    let mut it = args[2..].iter();
    while let Some(key) = it.next() {
        let v = num(it
            .next()
            .unwrap_or_else(|| panic!("{key} needs a value\n{usage}")));
        match key.as_str() {
            "--mmhg" => p.mmhg = v,
            "--ramp" => p.ramp = v,
            "--t-end" => p.t_end = v,
            "--dt" => p.dt = v,
            "--damping" => p.damping = v,
            "--rc" => p.contact.radius = v,
            "--kc" => p.contact.stiffness = v,
            "--exclude" => p.contact.exclude = v,
            other => panic!("unknown option `{other}`\n{usage}"),
        }
    }
    let run = if design {
        design_valve_closure(&Default::default(), nu, nv, &p)
    } else {
        valve_closure(nu, nv, &p)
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
