//! What the valve benches share: the closed state (cached under target/) and the timed Newton
//! iteration in it.

use criterion::{BenchmarkId, Criterion};
use shell_proc::shell::{Loads, Shell, State, predict};
use shell_proc::valve::aortic_pressure;
use shell_proc::verify::Closure;
use timeint::GenAlpha;

/// The closed state of `shell` from `target/<cache>`, or from `close` (then cached).
pub fn closed_state(shell: &Shell, cache: &str, close: impl FnOnce() -> Closure) -> State {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../target")
        .join(cache);
    if let Some(s) = std::fs::read(&path)
        .ok()
        .and_then(|b| protocol::message::decode::<State>(&b).ok())
        .filter(|s| s.check_len(3 * shell.num_nodes(), "cached valve").is_ok())
    {
        return s;
    }
    let closed = close();
    println!(
        "closed state: CA {:.4} cm² (pair count {:.4}), {} steps, {:.2} Newton/step, {:.1} s",
        closed.ca_surface, closed.ca, closed.steps, closed.newton_per_step, closed.seconds
    );
    let _ = std::fs::write(&path, protocol::message::encode(&closed.state));
    closed.state
}

/// `newton_iteration/<id>/{threads1,threads2}`: one Newton iteration of a dynamic step
/// (Δt 1e-4, ρ∞ 0.5) from `prev` under 80 mmHg on the aortic side; prints the assembly /
/// contact / solve split on two threads first.
pub fn newton_iteration(c: &mut Criterion, id: &str, shell: &mut Shell, prev: &State) {
    println!(
        "{id}: {} elements, {} unknowns",
        shell.num_elements(),
        shell.num_dofs()
    );
    let loads = Loads {
        pressure: aortic_pressure(shell, 80.0 * 1333.22),
        ..Loads::default()
    };
    let alpha = GenAlpha::from_rho_inf(0.5);
    let dt = 1e-4;
    let mut next = predict(prev, dt, alpha);
    shell
        .step_iteration(prev, &mut next, dt, alpha, &loads)
        .unwrap();
    shell.reset_timing();
    let reps = 5;
    for _ in 0..reps {
        let mut next = predict(prev, dt, alpha);
        shell
            .step_iteration(prev, &mut next, dt, alpha, &loads)
            .unwrap();
    }
    let t = shell.timing();
    println!(
        "one Newton iteration (2 threads): assembly {:.3} s, contact {:.3} s ({} pairs), solve {:.3} s, total {:.3} s",
        t.assembly / reps as f64,
        t.contact / reps as f64,
        shell.contact_pairs().len(),
        t.solve / reps as f64,
        (t.assembly + t.contact + t.solve) / reps as f64
    );
    let mut group = c.benchmark_group("newton_iteration");
    group.sample_size(10);
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        group.bench_with_input(
            BenchmarkId::new(id, format!("threads{threads}")),
            &threads,
            |b, _| {
                b.iter(|| {
                    pool.install(|| {
                        let mut next = predict(prev, dt, alpha);
                        shell
                            .step_iteration(prev, &mut next, dt, alpha, &loads)
                            .unwrap()
                    })
                })
            },
        );
    }
    group.finish();
}
