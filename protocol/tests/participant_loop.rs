//! The participant loop over the in-memory transport, driven by hand: the handshake is checked,
//! checkpoints round-trip the state bit for bit, and a failure comes back as `Up::Error` naming
//! the stage.

use std::time::Duration;

use protocol::message::{
    self, Configure, Down, FieldDecl, FieldSpec, PROTOCOL_VERSION, Quantity, StepInfo, Up,
};
use protocol::participant::{self, LoopOptions};
use protocol::{Endpoint, FieldHeader, GenAlpha, Inputs, Outputs, SolverResult, Subsolver, memory};

/// x ↦ state + x; accept adds the output to the state; fails on a negative input.
struct Accumulator {
    state: f64,
    out: f64,
}

impl Subsolver for Accumulator {
    fn initialize(&mut self, _: &Configure) -> SolverResult<Vec<FieldDecl>> {
        Ok(vec![
            FieldDecl {
                name: "in".into(),
                len: Some(1),
                follows: None,
            },
            FieldDecl {
                name: "out".into(),
                len: Some(1),
                follows: None,
            },
        ])
    }
    fn initial_outputs(&mut self, o: &mut Outputs<'_, '_>) -> SolverResult<()> {
        o.at(0)[0] = self.state;
        Ok(())
    }
    fn solve(
        &mut self,
        _: &StepInfo,
        _: u32,
        i: &Inputs<'_>,
        o: &mut Outputs<'_, '_>,
    ) -> SolverResult<()> {
        let x = i.get("in")?[0];
        if x < 0.0 {
            return Err(format!("negative input {x}").into());
        }
        self.out = self.state + x;
        o.get("out")?[0] = self.out;
        Ok(())
    }
    fn accept(&mut self, _: &StepInfo) -> SolverResult<Vec<Quantity>> {
        self.state = self.out;
        Ok(vec![Quantity {
            name: "state".into(),
            value: self.state,
        }])
    }
    fn write_checkpoint(&mut self) -> SolverResult<Vec<u8>> {
        Ok(self.state.to_le_bytes().to_vec())
    }
    fn read_checkpoint(&mut self, b: &[u8]) -> SolverResult<()> {
        self.state = f64::from_le_bytes(b.try_into().map_err(|_| "bad checkpoint")?);
        Ok(())
    }
}

fn alive() -> bool {
    true
}

fn start() -> (
    memory::MemoryEndpoint,
    std::thread::JoinHandle<Result<(), String>>,
) {
    let (c, mut p) = memory::pair();
    let h = std::thread::spawn(move || {
        let opts = LoopOptions {
            run_id: "r1".into(),
            participant: "acc".into(),
            timeout: Duration::from_secs(5),
            coupler_alive: alive,
        };
        let mut f = |_: &Configure| -> SolverResult<Box<dyn Subsolver>> {
            Ok(Box::new(Accumulator {
                state: 1.0,
                out: 0.0,
            }))
        };
        participant::run(&mut p, opts, &mut f)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
    (c, h)
}

fn call(c: &mut memory::MemoryEndpoint, m: &Down) -> Up {
    c.send(&message::encode(m)).unwrap();
    message::decode(&c.recv(Duration::from_secs(5)).unwrap().expect("an answer")).unwrap()
}

fn setup(c: &mut memory::MemoryEndpoint) -> StepInfo {
    assert!(matches!(
        call(
            c,
            &Down::Handshake {
                version: PROTOCOL_VERSION,
                run_id: "r1".into(),
                participant: "acc".into()
            }
        ),
        Up::Hello { .. }
    ));
    let alpha = GenAlpha::from_rho_inf(1.0);
    let cfg = Configure {
        participant: "acc".into(),
        kind: "test".into(),
        params_toml: String::new(),
        case_dir: ".".into(),
        out_dir: ".".into(),
        inputs: vec!["in".into()],
        outputs: vec!["out".into()],
        dt: 0.1,
        steps: 3,
        alpha,
        multiplier: None,
        resume: false,
    };
    assert!(matches!(
        call(c, &Down::Configure(Box::new(cfg))),
        Up::Configured { .. }
    ));
    let i = FieldSpec {
        id: 0,
        name: "in".into(),
        len: 1,
    };
    let o = FieldSpec {
        id: 1,
        name: "out".into(),
        len: 1,
    };
    c.open_fields(std::slice::from_ref(&i), std::slice::from_ref(&o))
        .unwrap();
    assert_eq!(
        call(
            c,
            &Down::OpenFields {
                publish: vec![o],
                subscribe: vec![i]
            }
        ),
        Up::FieldsOpen
    );
    let mut init = 0.0;
    c.read_field(1, &mut |_, x| init = x[0]).unwrap();
    assert_eq!(init, 1.0);
    StepInfo {
        step: 0,
        t: 0.0,
        dt: 0.1,
        alpha,
    }
}

fn step(c: &mut memory::MemoryEndpoint, info: &StepInfo, input: f64) -> f64 {
    assert_eq!(call(c, &Down::BeginStep(*info)), Up::Predicted);
    c.write_field(
        0,
        FieldHeader::new(0, info.step, 1, protocol::message::TimeLevel::AlphaF, 0.0),
        &mut |x| x[0] = input,
    )
    .unwrap();
    assert!(matches!(
        call(
            c,
            &Down::Iterate {
                step: info.step,
                iteration: 1,
                fresh: vec![0]
            }
        ),
        Up::Iterated { .. }
    ));
    let mut out = 0.0;
    c.read_field(1, &mut |_, x| out = x[0]).unwrap();
    match call(c, &Down::AcceptStep { step: info.step }) {
        Up::Accepted { quantities, .. } => assert_eq!(quantities[0].value, out),
        u => panic!("{u:?}"),
    }
    out
}

#[test]
fn checkpoint_restores_the_state_bit_for_bit() {
    let (mut c, h) = start();
    let info = setup(&mut c);
    assert_eq!(step(&mut c, &info, 0.25), 1.25);
    let path = std::env::temp_dir().join(format!("valsalva-ckpt-{}.bin", std::process::id()));
    let p = path.display().to_string();
    assert_eq!(
        call(&mut c, &Down::WriteCheckpoint { path: p.clone() }),
        Up::CheckpointDone
    );
    let after = step(&mut c, &StepInfo { step: 1, ..info }, 0.5);
    assert_eq!(after, 1.75);
    assert_eq!(
        call(&mut c, &Down::ReadCheckpoint { path: p }),
        Up::CheckpointDone
    );
    // From the checkpoint the same step gives the same bits again.
    assert_eq!(
        step(&mut c, &StepInfo { step: 1, ..info }, 0.5).to_bits(),
        after.to_bits()
    );
    assert!(matches!(call(&mut c, &Down::Shutdown), Up::Bye { .. }));
    h.join().unwrap().unwrap();
    let _ = std::fs::remove_file(path);
}

#[test]
fn a_failing_solve_is_reported_with_its_stage() {
    let (mut c, h) = start();
    let info = setup(&mut c);
    assert_eq!(call(&mut c, &Down::BeginStep(info)), Up::Predicted);
    c.write_field(
        0,
        FieldHeader::new(0, 0, 1, protocol::message::TimeLevel::AlphaF, 0.0),
        &mut |x| x[0] = -1.0,
    )
    .unwrap();
    match call(
        &mut c,
        &Down::Iterate {
            step: 0,
            iteration: 1,
            fresh: vec![0],
        },
    ) {
        Up::Error { stage, message } => {
            assert_eq!(stage, "step 0 iteration 1 (solve)");
            assert!(message.contains("negative input -1"), "{message}");
        }
        u => panic!("{u:?}"),
    }
    let e = h.join().unwrap().unwrap_err();
    assert!(e.contains("negative input"), "{e}");
}

#[test]
fn a_handshake_of_another_version_or_run_is_refused() {
    for (version, run) in [(PROTOCOL_VERSION + 1, "r1"), (PROTOCOL_VERSION, "other")] {
        let (mut c, h) = start();
        let hello = call(
            &mut c,
            &Down::Handshake {
                version,
                run_id: run.into(),
                participant: "acc".into(),
            },
        );
        assert!(matches!(
            hello,
            Up::Hello {
                version: PROTOCOL_VERSION,
                ..
            }
        ));
        match message::decode::<Up>(&c.recv(Duration::from_secs(5)).unwrap().unwrap()).unwrap() {
            Up::Error { stage, message } => assert!(
                stage == "handshake" && message.contains("handshake refused"),
                "{message}"
            ),
            u => panic!("{u:?}"),
        }
        assert!(h.join().unwrap().is_err());
    }
}

#[test]
fn an_input_from_another_iteration_is_refused_with_both_headers() {
    let (mut c, h) = start();
    let info = setup(&mut c);
    assert_eq!(call(&mut c, &Down::BeginStep(info)), Up::Predicted);
    // The sample says iteration 2; the coupler asks for iteration 1.
    c.write_field(
        0,
        FieldHeader::new(0, 0, 2, protocol::message::TimeLevel::AlphaF, 0.0),
        &mut |x| x[0] = 0.5,
    )
    .unwrap();
    match call(
        &mut c,
        &Down::Iterate {
            step: 0,
            iteration: 1,
            fresh: vec![0],
        },
    ) {
        Up::Error { stage, message } => {
            assert_eq!(stage, "step 0 iteration 1 (solve)");
            assert!(
                message.contains("channel 0 step 0 iteration 2")
                    && message.contains("expected channel 0 step 0 iteration 1"),
                "{message}"
            );
        }
        u => panic!("{u:?}"),
    }
    assert!(h.join().unwrap().is_err());
}
