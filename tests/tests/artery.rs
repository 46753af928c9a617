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
    let f = hdf5::File::open(out.join("interface.h5")).unwrap();
    let v: Vec<f64> = f
        .dataset("/fields/artery/lumen_stretch/values")
        .unwrap()
        .read_raw()
        .unwrap();
    let computed = *v.last().unwrap();
    let m = NeoHookean::from_young_poisson(1e7, 0.45).unwrap();
    let p = 100.0 * 1333.22;
    let (mut lo, mut hi) = (1.0, 1.5);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if inflation_pressure(&m, 1.0, 1.25, mid, 2000) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let reference = 0.5 * (lo + hi);
    assert!(
        ((computed - reference) / (reference - 1.0)).abs() < 1e-3,
        "lumen stretch {computed} vs ODE {reference}"
    );
    assert!(out.join("artery.xdmf").is_file() && out.join("artery.h5").is_file());
}
