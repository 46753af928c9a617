//! A whole coupled case inside one test process: the participants run in threads over the
//! in-memory transport (the `ThreadLauncher`), and give the same bits as separate processes over
//! iceoryx2 — the transport carries the data and changes none of it.

use std::sync::Arc;

use coupler::case::Case;
use coupler::run::{RunOptions, run_case};
use coupler::supervisor::{ProcessLauncher, ThreadLauncher};
use valsalva_tests::*;

#[test]
fn threads_over_memory_equal_processes_over_iceoryx2() {
    let case = Case::load(&verify_cases().join("spring-chain.toml")).unwrap();
    let mut case = case;
    case.time.steps = Some(200);
    let dir = scratch("in-process");
    let opts = |d: &str| RunOptions {
        out_dir: dir.join(d),
        run_id: None,
        progress: false,
        timeout: Some(60.0),
        resume: false,
    };

    let mut threads = ThreadLauncher {
        factory: Arc::new(|c: &protocol::message::Configure| stubs::build(c)),
    };
    let a = run_case(&case, &opts("threads"), &mut threads)
        .map_err(|(e, _)| e)
        .unwrap();

    let mut procs = ProcessLauncher::new(Some(bin_dir()), protocol::ipc::default_root());
    let b = run_case(&case, &opts("processes"), &mut procs)
        .map_err(|(e, _)| e)
        .unwrap();

    assert_eq!(a.steps, 200);
    assert_eq!(a.mean_iterations, b.mean_iterations);
    for key in ["left.energy", "right.energy", "left.x3", "right.x4"] {
        let (sa, sb) = (&a.series[key], &b.series[key]);
        assert_eq!(sa.len(), 200);
        for (x, y) in sa.iter().zip(sb) {
            assert_eq!(x.to_bits(), y.to_bits(), "{key}: {x} against {y}");
        }
    }
}
