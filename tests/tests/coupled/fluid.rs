//! The fluid solver as a process under the coupler, driven by a prescribed-pressure stub.

use valsalva_tests::*;

/// `cases/fluid/pipe-resistance.toml`: the inlet pressure (2 dyn/cm², ramped in 20 ms) drives
/// blood through a rigid pipe R 0.5, L 1 into a resistance outlet R = 20. The coupled run's
/// outlet flow after 100 steps equals that of the same steps taken by the library in this
/// process (the plumbing adds nothing: 1e-9), and after 0.5 s (8 time constants) it is the
/// Poiseuille-plus-resistance flow p_in/(R + 8μL/(πR⁴)) within 2 % (this pipe is two radii long
/// with 2 × 2 elements per patch across; entrance and resolution add ≈ 20 % to its own
/// resistance, 6 % of the total; `fluid-proc verify resistance` checks 1 % on a longer, finer
/// pipe).
/// The case's 100 steps taken by the library in this process; returns the solver and the
/// outlet flow at n + αf of the last step (what the coupled run reports).
fn library_run() -> (fluid_proc::solver::FluidSolver, f64) {
    use fluid_proc::solver::FluidSolver;
    use fluid_proc::vms::{Fluid, Stabilization};
    let (radius, length, r, p_in) = (0.5, 1.0, 20.0, 2.0);
    let mut s = FluidSolver::new(
        fluid_proc::verify::pipe(radius, length, 2, 4),
        Fluid::BLOOD,
        Stabilization::default(),
    )
    .unwrap();
    s.set_velocity(&["lumen"], |_| [0.0; 3]).unwrap();
    let inlet = s.add_traction("inlet", 0.0, 0.0).unwrap();
    let outlet = s.add_traction("outlet", 0.0, 0.5).unwrap();
    s.set_resistance(outlet, 0.0, r);
    let ga = timeint::GenAlpha::from_rho_inf(0.5);
    let dt = 0.005;
    let mut q_prev = 0.0;
    let mut q_lib = 0.0;
    for n in 0..100 {
        let t = (n as f64 + ga.alpha_f) * dt;
        s.set_pressure(inlet, p_in * (t / 0.02).min(1.0));
        s.step(dt, ga, &Default::default()).unwrap();
        // The coupled run reports the flow at n + αf (linear in the coefficients).
        let q_next = s.flow_rate("outlet").unwrap();
        q_lib = q_prev + ga.alpha_f * (q_next - q_prev);
        q_prev = q_next;
    }
    (s, q_lib)
}

#[test]
fn pressure_driven_pipe_reaches_the_resistance_flow() {
    let dir = scratch("fluid-resistance");
    let out = dir.join("out");
    let case = std::fs::read_to_string(repo().join("cases/fluid/pipe-resistance.toml")).unwrap();
    let o = run_case(&dir, &case, "run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let q = last_field_value(&out, "fluid", "outlet_flow_rate");
    let (mu, radius, length, r, p_in) = (0.03, 0.5, 1.0, 20.0, 2.0);
    let (_, q_lib) = library_run();
    assert!(
        (q / q_lib - 1.0).abs() < 1e-9,
        "coupled {q} vs library {q_lib}"
    );
    let r_pipe = 8.0 * mu * length / (std::f64::consts::PI * f64::powi(radius, 4));
    let exact = p_in / (r + r_pipe);
    assert!((q / exact - 1.0).abs() < 2e-2, "Q {q} vs {exact}");
    assert!(out.join("fluid.xdmf").is_file() && out.join("fluid.h5").is_file());
}

/// `valsalva check` asks `fluid-proc check`: a boundary on a face the mesh lacks and an unknown
/// boundary kind are refused with the field named, before any run starts.
#[test]
fn bad_fluid_parameters_are_refused_at_check_with_the_field_named() {
    let good = std::fs::read_to_string(repo().join("cases/fluid/pipe-resistance.toml")).unwrap();
    let dir = scratch("fluid-check");
    let o = run_case(&dir, &good, "check");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (from, to, field) in [
        ("face = \"outlet\"", "face = \"exit\"", "boundary[2].face"),
        (
            "kind = \"resistance\"",
            "kind = \"resistive\"",
            "boundary[2].kind",
        ),
        ("r = 20.0", "r = -20.0", "boundary[2].r"),
    ] {
        assert_refused_at_check(&dir, &good, from, to, field);
    }
}

/// `valsalva check` on `good` with `from` replaced by `to` exits with 2 and names `field`.
fn assert_refused_at_check(dir: &std::path::Path, good: &str, from: &str, to: &str, field: &str) {
    assert!(good.contains(from), "{from}");
    let o = run_case(dir, &good.replacen(from, to, 1), "check");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{from} → {to}: {err}");
    assert!(err.contains(field), "{from} → {to}: {err}");
}

/// The pipe-resistance case with the outputs a user reads off a run: a probe on the axis, a
/// cutting plane at mid-length and the wall shear stress of the lumen.
fn with_outputs(case: &str) -> String {
    let anchor = "output_every = 25\n";
    assert!(case.contains(anchor));
    case.replacen(
        anchor,
        "output_every = 25\nwss = [\"lumen\"]\n\
         [[participant.params.probe]]\nname = \"axis\"\nx = [0.0, 0.0, 0.5]\n\
         [[participant.params.plane]]\nname = \"mid\"\norigin = [0.0, 0.0, 0.5]\n\
         normal = [0.0, 0.0, 1.0]\nhalf_width = 0.55\nsamples = 41\n",
        1,
    )
}

/// The run's probe, plane and wall-shear outputs against what the flow must give: the plane's
/// flow rate equals the outlet's (mass conservation, within the 41-point grid's quadrature
/// and the scheme's mass error, 1e-3); the axis pressure at mid-length equals the outlet
/// pressure R Q plus half the pipe's Poiseuille drop (within 3 %: entrance flow); the wall
/// shear stress written is the library's for the same steps.
#[test]
fn probes_planes_and_wall_shear_stress_are_recorded() {
    let good = std::fs::read_to_string(repo().join("cases/fluid/pipe-resistance.toml")).unwrap();
    let dir = scratch("fluid-outputs");
    let o = run_case(&dir, &with_outputs(&good), "run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.join("out");
    let sum = summary(&out);
    let last = |k: &str| -> f64 {
        sum["series"][k]
            .as_array()
            .unwrap_or_else(|| panic!("series {k}"))
            .last()
            .unwrap()
            .as_f64()
            .unwrap()
    };
    let q = last("fluid.outlet_flow_rate");
    let q_plane = last("fluid.mid_flow_rate");
    assert!(
        (q_plane / q - 1.0).abs() < 1e-3,
        "plane {q_plane} vs outlet {q}"
    );
    let (mu, radius, length, r) = (0.03, 0.5, 1.0, 20.0);
    let pi = std::f64::consts::PI;
    let r_pipe = 8.0 * mu * length / (pi * f64::powi(radius, 4));
    let p_mid = q * (r + r_pipe / 2.0);
    let p = last("fluid.axis_pressure");
    assert!(
        (p / p_mid - 1.0).abs() < 3e-2,
        "axis pressure {p} vs {p_mid}"
    );
    assert!(last("fluid.axis_velocity_x").abs() < 1e-6 * last("fluid.axis_velocity_z"));
    // Wall shear stress, last written step (t = 0.5 s): the library's field of the same
    // steps, sampled alike (the formula itself is checked on developed Poiseuille flow in
    // `fluid-proc`, 1 %; here the pipe is two radii long with a pressure inlet, so the flow
    // is still developing and the wall shear 16 % above 4μQ/(πR³) at mid-length).
    let f = valsalva_tests::open_h5(&out.join("fluid_wss.h5")).unwrap();
    let steps = f.group("/fields/wss").unwrap().member_names().unwrap();
    let last_step = steps
        .iter()
        .max_by_key(|s| s.parse::<usize>().unwrap_or(0))
        .unwrap();
    let got: Vec<f64> = f
        .dataset(&format!("/fields/wss/{last_step}"))
        .unwrap()
        .read_raw()
        .unwrap();
    let (lib, _) = library_run();
    let tau = lib.wall_shear_stress_of("lumen", lib.state()).unwrap();
    let (surfaces, numbering) = lib.mesh().boundary_surfaces("lumen").unwrap();
    let tess = iga::output::Tessellation::surface(&surfaces, &numbering, 2);
    let mut want = Vec::new();
    tess.sample(&tau, 3, &mut want);
    assert_eq!(got.len(), want.len());
    let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let worst = got
        .iter()
        .zip(&want)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(
        worst < 1e-9 * scale,
        "WSS differs by {worst:e} (scale {scale:e})"
    );
    let exact = 4.0 * mu * q / (pi * radius.powi(3));
    assert!(scale > exact && scale < 2.0 * exact, "{scale} vs {exact}");
    assert!(out.join("fluid_plane_mid.xdmf").is_file());
    // A PNG frame of the plane per output time.
    let plane = valsalva_tests::open_h5(&out.join("fluid_plane_mid.h5")).unwrap();
    let times: Vec<f64> = plane.dataset("/times").unwrap().read_raw().unwrap();
    for k in 0..times.len() {
        assert!(
            out.join(format!("plane_mid/frame_{k:06}.png")).is_file(),
            "frame {k}"
        );
    }
    assert!(
        !out.join(format!("plane_mid/frame_{:06}.png", times.len()))
            .exists()
    );
    // `valsalva compare-plane` of the run against its own plane values at a third of its grid
    // points, as a CSV measurement, half-way between two outputs: the interpolations in
    // space (at grid points) and time (linear) give the mean of the two outputs exactly.
    let geom: Vec<f64> = plane.dataset("/mesh/geometry").unwrap().read_raw().unwrap();
    let field = |k: usize| -> Vec<f64> {
        plane
            .dataset(&format!("/fields/velocity/{k:06}"))
            .unwrap()
            .read_raw()
            .unwrap()
    };
    let (a, b) = (field(times.len() - 2), field(times.len() - 1));
    let t = 0.5 * (times[times.len() - 2] + times[times.len() - 1]);
    let mut csv = String::from("t,x,y,z,u,v,w\n");
    for p in (0..geom.len() / 3).step_by(3) {
        let u: Vec<f64> = (0..3)
            .map(|c| 0.5 * (a[3 * p + c] + b[3 * p + c]))
            .collect();
        csv.push_str(&format!(
            "{t:e},{:e},{:e},{:e},{:e},{:e},{:e}\n",
            geom[3 * p],
            geom[3 * p + 1],
            geom[3 * p + 2],
            u[0],
            u[1],
            u[2]
        ));
    }
    let measured = dir.join("measured.csv");
    std::fs::write(&measured, csv).unwrap();
    let o = valsalva()
        .arg("compare-plane")
        .arg(&out)
        .arg(&measured)
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let (rms, n) = (
        c["rms"].as_f64().unwrap(),
        c["points_compared"].as_u64().unwrap(),
    );
    assert_eq!(n as usize, (geom.len() / 3).div_ceil(3));
    assert!(rms < 1e-10, "RMS {rms:e} cm/s");
    // A measurement 10 s later than the run is refused, naming the times.
    let o = valsalva()
        .arg("compare-plane")
        .arg(&out)
        .arg(&measured)
        .args(["--time-offset", "10"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("no measured time") && err.contains("measured.csv"),
        "{err}"
    );
}

/// A probe outside the lumen and a plane that misses it are refused at check, field named.
#[test]
fn probes_and_planes_outside_the_lumen_are_refused_at_check() {
    let good = with_outputs(
        &std::fs::read_to_string(repo().join("cases/fluid/pipe-resistance.toml")).unwrap(),
    );
    let dir = scratch("fluid-outputs-check");
    for (from, to, field) in [
        ("x = [0.0, 0.0, 0.5]", "x = [0.0, 0.9, 0.5]", "probe[0].x"),
        (
            "origin = [0.0, 0.0, 0.5]",
            "origin = [0.0, 0.0, 7.0]",
            "plane[0]",
        ),
        ("wss = [\"lumen\"]", "wss = [\"wall\"]", "wss[0]"),
    ] {
        assert_refused_at_check(&dir, &good, from, to, field);
    }
}

/// A wall that breathes: a prescribed "artery" stub sends the lumen nodes' reference
/// positions (in reverse order, so that the fluid must match them), a uniform radial
/// displacement a(t) (x, y, 0)/R and its velocity, as the artery would. The fluid moves its
/// mesh with the wall, imposes no slip on it and returns the wall force. The control net
/// scaled about the axis is the exact cylinder r = R + a, on which the wall velocity's
/// normal component is ȧ, so mass conservation demands that the outward flow through both
/// ends equals −2π(R + a)L ȧ at n + αf; it holds to 1e-4 (measured 5e-6: the divergence
/// theorem between the volume and face quadratures of the rational geometry). The fluid's
/// force on the wall opposes the wall's motion and has no axial resultant (symmetry).
#[test]
fn a_breathing_wall_moves_the_mesh_and_conserves_mass() {
    let (radius, length) = (0.5, 1.0);
    let mesh = fluid_proc::verify::pipe(radius, length, 2, 4);
    let (x, _) = mesh.global_points();
    let mut wall = mesh.boundary_nodes("lumen").unwrap();
    wall.reverse();
    let list = |f: &dyn Fn(&[f64; 3]) -> [f64; 3]| -> String {
        wall.iter()
            .flat_map(|&a| f(&x[a]))
            .map(|v| format!("{v:e}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let n = 3 * wall.len();
    let reference = list(&|p| *p);
    let radial = list(&|p| [p[0] / radius, p[1] / radius, 0.0]);
    let (amp, freq) = (0.02, 2.0);
    let w = 2.0 * std::f64::consts::PI * freq;
    let case = format!(
        r#"[case]
name = "breathing-pipe"
[time]
dt = 0.005
steps = 40
rho_inf = 0.5

[[participant]]
name = "artery"
role = "artery"
kind = "prescribed"
writes = ["lumen_reference", "lumen_displacement", "lumen_velocity"]
reads = ["inlet_flow_rate", "outlet_flow_rate", "lumen_force"]
[participant.params.outputs.lumen_reference]
len = {n}
value = 1.0
profile = [{reference}]
[participant.params.outputs.lumen_displacement]
len = {n}
amplitude = {amp}
frequency = {freq}
profile = [{radial}]
[participant.params.outputs.lumen_velocity]
len = {n}
amplitude = {va}
frequency = {freq}
phase = 1.5707963267948966
profile = [{radial}]

[[participant]]
name = "fluid"
role = "fluid"
kind = "solver"
reads = ["lumen_reference", "lumen_displacement", "lumen_velocity"]
writes = ["inlet_flow_rate", "outlet_flow_rate", "lumen_force"]
[participant.params]
density = 1.0
viscosity = 0.03
output_every = 20
[participant.params.mesh]
radius = {radius}
length = {length}
elements = [2, 4]
[participant.params.wall]
face = "lumen"
[[participant.params.boundary]]
face = "inlet"
kind = "pressure"
value = 0.0
[[participant.params.boundary]]
face = "outlet"
kind = "pressure"
value = 0.0

[coupling]
max_iterations = 1
"#,
        va = amp * w,
    );
    let dir = scratch("fluid-breathing");
    let o = run_case(&dir, &case, "run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.join("out");
    let f = valsalva_tests::open_h5(&out.join("interface.h5")).unwrap();
    let last_row = |who: &str, field: &str, len: usize| -> Vec<f64> {
        let v: Vec<f64> = f
            .dataset(&format!("/fields/{who}/{field}/values"))
            .unwrap()
            .read_raw()
            .unwrap();
        v[v.len() - len..].to_vec()
    };
    let d = last_row("artery", "lumen_displacement", n);
    let v = last_row("artery", "lumen_velocity", n);
    // a and ȧ at the last step's n + αf, from a node off the y axis.
    let j = wall.iter().position(|&a| x[a][0].abs() > 0.1).unwrap();
    let s = radius / x[wall[j]][0];
    let (a, adot) = (d[3 * j] * s, v[3 * j] * s);
    assert!(
        adot.abs() > 0.3 * amp * w,
        "ȧ {adot} is near a zero: pick another step"
    );
    let q =
        last_row("fluid", "inlet_flow_rate", 1)[0] + last_row("fluid", "outlet_flow_rate", 1)[0];
    let want = -2.0 * std::f64::consts::PI * (radius + a) * length * adot;
    assert!((q / want - 1.0).abs() < 1e-4, "ends {q} vs −dV/dt {want}");
    // The fluid's force on the wall: its radial resultant opposes the wall velocity (the
    // pressure that drives the flow through the ends), its axial resultant vanishes.
    let force = last_row("fluid", "lumen_force", n);
    let radial_sum: f64 = wall
        .iter()
        .enumerate()
        .map(|(k, &a)| {
            let r = x[a][0].hypot(x[a][1]);
            (force[3 * k] * x[a][0] + force[3 * k + 1] * x[a][1]) / r
        })
        .sum();
    let axial_sum: f64 = (0..wall.len()).map(|k| force[3 * k + 2]).sum();
    assert!(
        radial_sum * adot < 0.0,
        "radial force {radial_sum}, ȧ {adot}"
    );
    assert!(
        axial_sum.abs() < 1e-2 * radial_sum.abs(),
        "axial {axial_sum} vs radial {radial_sum}"
    );
    assert!(out.join("fluid.xdmf").is_file());
}
