//! Steady pipe flow at Re 100 (R 0.5, L 5, parabolic inflow; the setup of the DOLFINx 0.11 comparison, measured outside this repository):
//! `cargo run --release -p fluid-proc --example pipe_bench -- M NZ [THREADS] [parallel]` prints
//! unknowns, the pressure-drop error (over 1 < z < 4, and the largest over its unit slabs),
//! Newton iterations and seconds per Newton iteration. `parallel` takes the parallel-outflow
//! outlet ([`fluid_proc::verify::PipeOutlet::Parallel`]) instead of the traction-free one.
use fluid_proc::solver::NewtonParams;
use fluid_proc::verify::PipeOutlet;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let outlet = if args.iter().any(|a| a == "parallel") {
        PipeOutlet::Parallel
    } else {
        PipeOutlet::TractionFree
    };
    let nums: Vec<usize> = args
        .iter()
        .filter(|a| *a != "parallel")
        .map(|a| a.parse().expect("integers"))
        .collect();
    let (m, nz) = (
        nums.first().copied().unwrap_or(4),
        nums.get(1).copied().unwrap_or(20),
    );
    if let Some(&t) = nums.get(2) {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()
            .expect("thread pool");
    }
    let t = std::time::Instant::now();
    let r = fluid_proc::verify::poiseuille(m, nz, 100.0, outlet, &NewtonParams::default())
        .expect("solve");
    println!(
        "{m}×{m}×{nz} ({outlet:?} outlet): {} elements, {} unknowns: Δp error {:.3e} (largest unit slab {:.3e}), centreline error {:.3e}, {} Newton iterations, {:.3} s per iteration, {:.1} s total",
        r.elements,
        r.dofs,
        r.pressure_drop / r.pressure_drop_exact - 1.0,
        r.slab_error,
        r.centreline / r.centreline_exact - 1.0,
        r.newton,
        r.seconds_per_iteration,
        t.elapsed().as_secs_f64()
    );
}
