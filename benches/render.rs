//! Render speed of the simulator: one terrestrial exposure (≈ 120 targets of the shipped
//! cage, default options: PSF, vignetting, gradient, shot and read noise, 8 bit) at 6 and
//! 24 megapixels, rendered into memory (PNG encoding not included). Results: BENCHMARKS.md.

use boresight::camera::{AnyLens, OpenCv};
use boresight::sim::dataset::render_exposure;
use boresight::sim::hazards::scenario_prints;
use boresight::sim::{build_scenario, ScenarioConfig};
use criterion::{criterion_group, criterion_main, Criterion};

fn lens(w: u32, h: u32) -> AnyLens {
    let s = f64::from(w) / 3000.0;
    AnyLens::OpenCv(
        OpenCv::new(
            2333.3 * s,
            2333.3 * s,
            (f64::from(w) - 1.0) / 2.0 + 3.2 * s,
            (f64::from(h) - 1.0) / 2.0 - 2.1 * s,
            vec![-0.08, 0.05, 1e-4, -5e-5, -0.01],
        )
        .expect("valid lens"),
    )
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("render");
    g.sample_size(10);
    for (name, w, h) in [
        ("terrestrial_6mp", 3000, 2000),
        ("terrestrial_24mp", 6000, 4000),
    ] {
        let mut cfg = ScenarioConfig::terrestrial(lens(w, h), w, h);
        cfg.max_images = Some(4);
        let s = build_scenario(cfg).expect("scenario");
        let prints = scenario_prints(&s);
        g.bench_function(name, |b| {
            b.iter(|| render_exposure(&s, &prints, 1).expect("exposure"));
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
