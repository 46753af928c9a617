//! Times the VMS assembly (tangent and residual, and the residual alone) on a pipe mesh, the
//! fastest of REPS, then the two halves of a GMRES iteration on its tangent (a node-block
//! product and a block ILU(0) solve, serial): `cargo run --release -p fluid-proc --example
//! assembly_time -- M NZ REPS`.
use fluid_proc::vms::{Fluid, Stabilization, VmsKernel};
use iga::assembly::{Assembler, Mode};
use iga::krylov::{BlockCsr, BlockIlu0, LinearOperator, Preconditioner};

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap())
        .collect();
    let (m, nz) = (
        args.first().copied().unwrap_or(4),
        args.get(1).copied().unwrap_or(20),
    );
    let reps = args.get(2).copied().unwrap_or(1).max(1);
    let mesh = fluid_proc::verify::pipe(0.5, 5.0, m, nz);
    let asm = Assembler::new(&mesh, 4);
    // As the solver does on a rigid mesh: the basis evaluations kept between assemblies.
    asm.keep_evaluations(1 << 30);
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
    let ne = asm.elements().len();
    for mode in [Mode::Serial, Mode::Parallel] {
        for tangent in [true, false] {
            let mut best = f64::INFINITY;
            for _ in 0..reps {
                let t = std::time::Instant::now();
                asm.assemble(&mesh, &k, tangent.then_some(&mut a), Some(&mut r), mode)
                    .unwrap();
                best = best.min(t.elapsed().as_secs_f64());
            }
            if std::env::var_os("CHECKSUM").is_some() {
                let bits = |v: &[f64]| v.iter().fold(0u64, |h, x| h.rotate_left(5) ^ x.to_bits());
                println!("checksum {:x} {:x}", bits(a.values()), bits(&r));
            }
            let what = if tangent {
                "tangent + residual"
            } else {
                "residual"
            };
            println!(
                "{mode:?}, {what}: {ne} elements, {n} dofs: {best:.3} s, {:.3} ms/element",
                1e3 * best / ne as f64
            );
        }
    }
    let csr = BlockCsr::<4>::from_csc(&a).unwrap();
    let ilu = BlockIlu0::new(&csr).unwrap();
    let x: Vec<f64> = (0..n).map(|k| ((k as f64) * 0.11).cos()).collect();
    let (mut y, mut z) = (vec![0.0; n], vec![0.0; n]);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let (mut best_a, mut best_m) = (f64::INFINITY, f64::INFINITY);
    pool.install(|| {
        for _ in 0..20 * reps {
            let t = std::time::Instant::now();
            csr.apply(&x, &mut y);
            best_a = best_a.min(t.elapsed().as_secs_f64());
            let t = std::time::Instant::now();
            Preconditioner::apply(&ilu, &x, &mut z);
            best_m = best_m.min(t.elapsed().as_secs_f64());
        }
    });
    if std::env::var_os("CHECKSUM").is_some() {
        let bits = |v: &[f64]| v.iter().fold(0u64, |h, x| h.rotate_left(5) ^ x.to_bits());
        println!("checksum {:x} {:x}", bits(&y), bits(&z));
    }
    println!(
        "block product {:.2} ms, block ILU(0) solve {:.2} ms ({} block rows, one thread)",
        1e3 * best_a,
        1e3 * best_m,
        n / 4
    );
}
