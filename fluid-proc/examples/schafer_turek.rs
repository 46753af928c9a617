//! Schäfer–Turek 3D-1Z at one refinement level:
//! `cargo run --release -p fluid-proc --example schafer_turek -- LEVEL [THREADS]`.

use fluid_proc::schafer_turek::{Resolution, run};
use fluid_proc::solver::NewtonParams;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let level: u32 = args.get(1).map_or(0, |a| a.parse().expect("LEVEL"));
    if let Some(t) = args.get(2) {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t.parse().expect("THREADS"))
            .build_global()
            .expect("thread pool");
    }
    let r = run(Resolution::level(level), &NewtonParams::default()).expect("3D-1Z");
    println!("{r:#?}");
}
