//! Times one VMS assembly (tangent and residual) on a pipe mesh: `cargo run --release -p fluid-proc --example assembly_time -- M NZ`.
use fluid_proc::vms::{Fluid, Stabilization, VmsKernel};
use iga::assembly::{Assembler, Mode};

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap())
        .collect();
    let (m, nz) = (
        args.first().copied().unwrap_or(4),
        args.get(1).copied().unwrap_or(20),
    );
    let mesh = fluid_proc::verify::pipe(0.5, 5.0, m, nz);
    let asm = Assembler::new(&mesh, 4);
    let n = asm.num_dofs();
    let up: Vec<f64> = (0..n).map(|k| ((k as f64) * 0.37).sin()).collect();
    let k = VmsKernel {
        fluid: Fluid::BLOOD,
        stab: Stabilization::default(),
        up: &up,
        acc: None,
        mesh_velocity: None,
        dt: None,
        c_a: 0.0,
        c_u: 1.0,
        body_force: [0.0; 3],
        cut: None,
        band: None,
    };
    let mut a = asm.matrix();
    let mut r = vec![0.0; n];
    for mode in [Mode::Serial, Mode::Parallel] {
        let t = std::time::Instant::now();
        asm.assemble(&mesh, &k, Some(&mut a), Some(&mut r), mode)
            .unwrap();
        let s = t.elapsed().as_secs_f64();
        println!(
            "{mode:?}: {} elements, {n} dofs: {s:.3} s, {:.3} ms/element",
            asm.elements().len(),
            1e3 * s / asm.elements().len() as f64
        );
    }
}
