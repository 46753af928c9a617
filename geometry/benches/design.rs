//! Geometry pipeline benchmarks (`cargo bench -p geometry`), against the targets:
//! - `design/leaflets`: a leaflet set of the paper's design x* (lumen surface, key points,
//!   three leaflets with their checks, metrics and extensions; no volumes): target ≤ 1 s, as a
//!   design study builds hundreds;
//! - `design/volumes`: the lumen and wall volumes at the paper's resolution (66,960 + 8,928
//!   elements), morphing solve and quality checks included: target ≤ 30 s on 2 cores.

use criterion::{Criterion, criterion_group, criterion_main};
use geometry::design::{DesignCase, build};
use geometry::root::Root;
use geometry::volume::VolumeParams;

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("design");
    g.sample_size(10);
    let leaflets = DesignCase {
        volumes: false,
        ..DesignCase::default()
    };
    g.bench_function("leaflets", |b| b.iter(|| build(&leaflets).unwrap()));
    let root = Root::new(Default::default()).unwrap();
    let lumen = root.lumen_surface(36, 30).unwrap();
    let p = VolumeParams::default();
    g.bench_function("volumes", |b| {
        b.iter(|| geometry::volume::build(&lumen, (0.0, root.sinus_height()), 0.25, &p).unwrap())
    });
    g.finish();
}

criterion_group!(design, benches);
criterion_main!(design);
