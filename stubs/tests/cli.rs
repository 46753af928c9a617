//! The binary alone: bad arguments are refused with a usage message and exit code 2; `check`
//! builds a stub from its configuration and declares its fields.
use std::io::Write;
use std::process::{Command, Stdio};

#[test]
fn refuses_to_start_without_a_run() {
    let out = Command::new(env!("CARGO_BIN_EXE_valsalva-stub"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--run-id is required"), "{err}");
}

#[test]
fn check_builds_a_stub_and_refuses_bad_parameters_and_unknown_kinds() {
    let cfg = |kind: &str, split: usize| protocol::message::Configure {
        participant: "left".into(),
        kind: kind.into(),
        params_toml: format!(
            "side = \"left\"\nmasses = [1.0, 1.0]\nsprings = [1.0, 1.0]\n\
                      x0 = [0.0, 0.0]\nv0 = [1.0, 0.0]\nsplit = {split}\n"
        ),
        case_dir: ".".into(),
        out_dir: std::env::temp_dir().display().to_string(),
        inputs: vec!["force".into()],
        outputs: vec!["x".into()],
        dt: 0.1,
        steps: 1,
        alpha: timeint::GenAlpha::from_rho_inf(1.0),
        multiplier: None,
        resume: false,
    };
    let check = |kind: &str, split: usize| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_valsalva-stub"))
            .arg("check")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let bytes = protocol::message::encode(&cfg(kind, split));
        child.stdin.take().unwrap().write_all(&bytes).unwrap();
        child.wait_with_output().unwrap()
    };
    let out = check("spring-chain", 1);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = check("spring-chain", 2);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("split"));
    let out = check("warp-drive", 1);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown kind `warp-drive`"));
}
