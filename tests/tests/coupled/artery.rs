//! The artery solver as a process under the coupler, loaded by a prescribed-pressure stub.

use artery_proc::material::NeoHookean;
use artery_proc::verify::inflation_pressure;
use valsalva_tests::*;

/// `cases/artery/pressurized-tube.toml`: 100 mmHg on a plane-strain neo-Hookean tube
/// (E = 1e7, ν = 0.45, a = 1, b = 1.25), heavily damped; after 30 ms the lumen stretch is the
/// static one of the radial equilibrium ODE (inverted here by bisection) within 1e-4.
#[test]
fn prescribed_pressure_inflates_the_artery_to_the_static_solution() {
    let dir = scratch("artery-pressure");
    let out = dir.join("out");
    let o = valsalva()
        .arg("run")
        .arg(repo().join("cases/artery/pressurized-tube.toml"))
        .arg("--out")
        .arg(&out)
        .arg("--quiet")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let computed = last_lumen_stretch(&out);
    let reference = static_stretch(100.0 * 1333.22);
    assert!(
        ((computed - reference) / (reference - 1.0)).abs() < 1e-3,
        "lumen stretch {computed} vs ODE {reference}"
    );
    assert!(out.join("artery.xdmf").is_file() && out.join("artery.h5").is_file());
}

/// The static lumen stretch of the pressurized-tube case under `p` (E = 1e7, ν = 0.45, a = 1,
/// b = 1.25, plane strain): the radial equilibrium ODE inverted by bisection.
fn static_stretch(p: f64) -> f64 {
    let m = NeoHookean::from_young_poisson(1e7, 0.45).unwrap();
    let (mut lo, mut hi) = (1.0, 1.5);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if inflation_pressure(&m, 1.0, 1.25, mid, 2000) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The artery's last `lumen_stretch` in a run's `interface.h5`.
fn last_lumen_stretch(out: &std::path::Path) -> f64 {
    last_field_value(out, "artery", "lumen_stretch")
}

/// `valsalva check` asks `artery-proc check` and refuses bad wall parameters with the field
/// named, before any run starts (and `valsalva run` refuses them at initialization).
#[test]
fn bad_artery_parameters_are_refused_at_check_with_the_field_named() {
    let good = std::fs::read_to_string(repo().join("cases/artery/pressurized-tube.toml")).unwrap();
    let dir = scratch("artery-check");
    let o = run_case(&dir, &good, "check");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("participant `artery` ok: lumen_stretch (1), pressure (1)"),
        "{stdout}"
    );
    let cases: [(String, &[&str]); 5] = [
        (
            good.replace("poisson_ratio = 0.45", "poisson_ratio = 0.5"),
            &["`poisson_ratio`", "0.5"],
        ),
        (
            good.replace("youngs_modulus = 1e7", "youngs_modulus = -1e7"),
            &["`youngs_modulus`"],
        ),
        (
            good.replace("face = \"outlet\"", "face = \"outflow\""),
            &["`constraint[1].face`", "outflow"],
        ),
        (
            good.replace("lumen = \"inner\"", "lumen = \"lumen\""),
            &["`lumen`"],
        ),
        (
            good.replace(
                "output_every = 50",
                "output_every = 50\nattachment = [[1.1, 0.1, 0.2], [3.0, 0.0, 0.2]]",
            ),
            &["`attachment[1]`", "outside the wall"],
        ),
    ];
    for (text, expect) in &cases {
        for cmd in ["check", "run"] {
            let o = run_case(&dir, text, cmd);
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(!o.status.success(), "{cmd} accepted {expect:?}");
            for e in *expect {
                assert!(err.contains(e), "{cmd}: `{e}` missing from: {err}");
            }
            assert!(
                err.contains("artery"),
                "{cmd}: participant not named: {err}"
            );
        }
    }
}

/// The same tube read from a geometry file (`iga::io`, coarse ring tube refined by the case)
/// gives the same static inflation as the built-in tube mesh: the ODE's stretch within 1e-3.
#[test]
fn wall_mesh_from_a_geometry_file_inflates_like_the_built_in_tube() {
    let dir = scratch("artery-geometry-file");
    let mut g = iga::io::GeometryFile::default();
    g.volumes.insert(
        "wall".into(),
        iga::io::VolumeSpec::from_multipatch(&iga::multipatch::ring_tube(1.0, 1.25, 0.5)),
    );
    g.write(&dir.join("geometry.json")).unwrap();
    let good = std::fs::read_to_string(repo().join("cases/artery/pressurized-tube.toml")).unwrap();
    let text = good.replace(
        "inner_radius = 1.0\nouter_radius = 1.25\nlength = 0.5\nelements = [2, 3, 1]",
        "file = \"geometry.json\"\nvolume = \"wall\"\nrefine = { degree = 2, parts = [2, 3, 1] }",
    );
    assert_ne!(text, good);
    let o = run_case(&dir, &text, "run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let computed = last_lumen_stretch(&dir.join("out"));
    let reference = static_stretch(100.0 * 1333.22);
    assert!(
        ((computed - reference) / (reference - 1.0)).abs() < 1e-3,
        "lumen stretch {computed} vs ODE {reference}"
    );
    // A volume the file does not have is refused at check, naming the field and the names.
    let o = run_case(
        &dir,
        &text.replace("volume = \"wall\"", "volume = \"lumen\""),
        "check",
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("mesh.volume") && err.contains("wall"),
        "{err}"
    );
}

fn final_stretch(dir: &std::path::Path, text: &str) -> f64 {
    let _ = std::fs::remove_dir_all(dir.join("out"));
    let o = run_case(dir, text, "run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    last_lumen_stretch(&dir.join("out"))
}

fn prestress(dir: &std::path::Path, text: &str, load: &[&str]) -> String {
    let case = dir.join("case.toml");
    std::fs::write(&case, text).unwrap();
    let o = valsalva()
        .arg("prestress")
        .arg(&case)
        .args(load)
        .arg("--out")
        .arg(dir.join("s0.h5"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    err
}

/// `valsalva prestress` under the case's pressure (100 mmHg) gives an S₀ with which the loaded
/// tube stays in its reference configuration: the lumen stretch moves by less than 1e-3 of
/// the unprestressed tube's.
#[test]
fn prestress_command_makes_the_loaded_tube_stay_put() {
    let dir = scratch("artery-prestress-command");
    let good = std::fs::read_to_string(repo().join("cases/artery/pressurized-tube.toml")).unwrap();
    let err = prestress(&dir, &good, &["--pressure", "100"]);
    assert!(err.contains("converged in"), "{err}");
    let free = final_stretch(&dir, &good) - 1.0;
    let held = final_stretch(
        &dir,
        &good.replace(
            "output_every = 50",
            "output_every = 50\nprestress = \"s0.h5\"",
        ),
    ) - 1.0;
    assert!(free > 0.02, "unprestressed stretch − 1 = {free}");
    eprintln!("stretch − 1: prestressed {held:e}, unprestressed {free:e}");
    assert!(
        held.abs() < 1e-3 * free,
        "prestressed {held} vs unprestressed {free}"
    );
}

/// The same from a traction file (`/lumen_force`, the fluid's consistent nodal forces on the
/// lumen nodes): radial forces on the lumen nodes, applied in the run by a prescribed stub
/// through the `lumen_force` input, move the prestressed tube by less than 1e-3 of the
/// unprestressed one.
#[test]
fn prestress_from_a_traction_file_balances_that_traction() {
    let dir = scratch("artery-prestress-traction");
    let good = std::fs::read_to_string(repo().join("cases/artery/pressurized-tube.toml")).unwrap();
    let case: toml::Table = toml::from_str(&good).unwrap();
    let params: artery_proc::participant::Params =
        case["participant"].as_array().unwrap()[1]["params"]
            .clone()
            .try_into()
            .unwrap();
    let wall = artery_proc::participant::build_wall(&params, &dir).unwrap();
    let lumen = wall.mesh().boundary_nodes("inner").unwrap();
    let (x, _) = wall.mesh().global_points();
    let mut forces = Vec::new();
    for &g in &lumen {
        let r = x[g][0].hypot(x[g][1]);
        forces.extend([2e4 * x[g][0] / r, 2e4 * x[g][1] / r, 0.0]);
    }
    let f = hdf5::File::create(dir.join("lumen_force.h5")).unwrap();
    f.new_dataset::<f64>()
        .shape((lumen.len(), 3))
        .create("lumen_force")
        .unwrap()
        .write_raw(&forces)
        .unwrap();
    drop(f);
    let profile: Vec<String> = forces.iter().map(|v| format!("{v:e}")).collect();
    let text = good
        .replace("writes = [\"pressure\"]", "writes = [\"lumen_force\"]")
        .replace("reads = [\"pressure\"]", "reads = [\"lumen_force\"]")
        .replace(
            "[participant.params.outputs.pressure]\nlen = 1\ntable = [[0.0, 0.0], [0.005, 133322.0]]",
            &format!(
                "[participant.params.outputs.lumen_force]\nlen = {}\ntable = [[0.0, 0.0], [0.005, 1.0]]\nprofile = [{}]",
                forces.len(),
                profile.join(", ")
            ),
        );
    assert!(text.contains("profile = ["));
    let err = prestress(
        &dir,
        &text,
        &["--traction", dir.join("lumen_force.h5").to_str().unwrap()],
    );
    assert!(err.contains("converged in"), "{err}");
    let free = final_stretch(&dir, &text) - 1.0;
    let held = final_stretch(
        &dir,
        &text.replace(
            "output_every = 50",
            "output_every = 50\nprestress = \"s0.h5\"",
        ),
    ) - 1.0;
    assert!(free > 0.005, "unprestressed stretch − 1 = {free}");
    eprintln!("stretch − 1: prestressed {held:e}, unprestressed {free:e}");
    assert!(
        held.abs() < 1e-3 * free,
        "prestressed {held} vs unprestressed {free}"
    );
}
