//! Criterion benchmark of the camera renderer: one 80x80 frame per quality
//! at a few thesis poses (single thread).

use std::hint::black_box;

use aifnav_env::{Pose, RenderQuality, Renderer, Scene, World};
use criterion::{Criterion, criterion_group, criterion_main};

fn poses() -> Vec<(&'static str, Pose)> {
    let up = std::f64::consts::FRAC_PI_2;
    vec![
        ("squares", Pose::new(0.0, 0.0, up)),
        ("squares", Pose::new(-5.0, 6.0, up)),
        ("circles", Pose::new(-3.211, 6.513, up)),
        ("circles", Pose::new(4.0, -5.0, up)),
        ("two_walls", Pose::new(2.0, 1.0, 0.7)),
        ("two_walls", Pose::new(-1.0, -3.0, -up)),
    ]
}

fn bench(c: &mut Criterion) {
    for q in [RenderQuality::Fast, RenderQuality::Default] {
        let mut group = c.benchmark_group(format!("render_{q:?}").to_lowercase());
        for (world, pose) in poses() {
            let scene = Scene::new(&World::builtin(world).unwrap());
            let mut r = Renderer::new(&scene, q);
            let mut frame = r.new_frame();
            group.bench_function(
                format!("{world}_{:.1}_{:.1}_{:.1}", pose.x, pose.y, pose.yaw),
                |b| b.iter(|| r.render(&scene, black_box(&pose), &mut frame)),
            );
        }
        group.finish();
    }
    let scene = Scene::new(&World::builtin("circles").unwrap());
    let mut r = Renderer::new(&scene, RenderQuality::Reference);
    let mut frame = r.new_frame();
    let pose = Pose::new(-3.211, 6.513, std::f64::consts::FRAC_PI_2);
    let mut group = c.benchmark_group("render_reference");
    group.sample_size(10);
    group.bench_function("circles", |b| {
        b.iter(|| r.render(&scene, black_box(&pose), &mut frame))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
