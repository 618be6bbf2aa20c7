//! The learned-model half of 3-DoF (x, y, heading) localization end to end:
//! `train_bank` (what `aifnav train --world <file>` runs) on a world file
//! whose resets sample the heading trains a decoder of `(u, v, cos h,
//! sin h)`; its checkpoint round-trips; its Jacobian is that of its own
//! forward pass; and `Agent<3>`'s global localization runs on the bank.
//! Accuracy is not asserted: a tiny-profile decoder has seen 50 frames.

use std::f64::consts::PI;

use aifnav::agent::{AgentConfig, AgentModels, global_localize};
use aifnav::bank_training::{TrainRequest, train_bank};
use aifnav::env::{EnvBuilder, Frame, Pose, RenderQuality, World};
use aifnav::nn::model_bank::ModelBank;
use aifnav::nn::models::GenerativeModel;
use aifnav::nn::pose_input;
use aifnav::train::profile::{Profile, ProfileSpecs};
use candle_core::{Device, Tensor};

/// A room walled on its four sides, each wall its own colour, and a pillar
/// off centre: every heading sees something else.
const ROOM: &str = r#"
name = "room"
ground_rgb = [243, 243, 243]
background_rgb = [178, 178, 178]
start_yaw = 0.0
reset_heading = "uniform"

[area]
x = [-2.5, 2.5]
y = [-2.5, 2.5]

[[objects]]
name = "red wall, +y"
shape = "box"
center = [0.0, 4.0, 1.0]
rpy = [0.0, 0.0, 0.0]
size = [8.3, 0.3, 2.0]
rgb = [220, 30, 30]

[[objects]]
name = "green wall, -y"
shape = "box"
center = [0.0, -4.0, 1.0]
rpy = [0.0, 0.0, 0.0]
size = [8.3, 0.3, 2.0]
rgb = [30, 180, 60]

[[objects]]
name = "blue wall, +x"
shape = "box"
center = [4.0, 0.0, 1.0]
rpy = [0.0, 0.0, 0.0]
size = [0.3, 8.3, 2.0]
rgb = [40, 60, 220]

[[objects]]
name = "yellow wall, -x"
shape = "box"
center = [-4.0, 0.0, 1.0]
rpy = [0.0, 0.0, 0.0]
size = [0.3, 8.3, 2.0]
rgb = [230, 200, 20]

[[objects]]
name = "black pillar"
shape = "cylinder"
center = [3.2, 3.2, 1.0]
rpy = [0.0, 0.0, 0.0]
radius = 0.3
length = 2.0
rgb = [10, 10, 10]
"#;

fn scratch(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("aifnav-heading-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn request(world: World, out: &std::path::Path) -> TrainRequest {
    let mut spec = Profile::Tiny.spec();
    spec.decoder_epochs = 2;
    TrainRequest {
        spec,
        seed: 3,
        quality: RenderQuality::Fast,
        ..TrainRequest::new(vec![world], Profile::Tiny, out)
    }
}

fn values(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

/// The encoded `(k, 4)` input of normalised 3-DoF poses.
fn inputs(poses: &[[f64; 3]]) -> Tensor {
    let v: Vec<f32> = poses.iter().flat_map(|p| pose_input::encode(p)).collect();
    Tensor::from_vec(v, (poses.len(), 4), &Device::Cpu).unwrap()
}

#[test]
fn a_uniform_heading_world_trains_a_three_dof_bank_that_agent_3_localizes_on() {
    let dir = scratch("bank");
    let file = dir.join("room.toml");
    std::fs::write(&file, ROOM).unwrap();
    let world = World::from_file(&file).unwrap();
    assert_eq!(world.pose_dim(), 3);
    let out = dir.join("models");
    let (trained, lines) = train_bank(&request(world.clone(), &out)).unwrap();
    assert_eq!(lines.len(), 1);
    assert!(lines[0].summary.final_train_loss.is_finite());

    // The checkpoint: pose_dim 3 in its JSON, the same network back.
    let json = std::fs::read_to_string(out.join("decoder-room.json")).unwrap();
    assert!(json.contains("\"pose_dim\": 3"), "{json}");
    let bank = ModelBank::load(&out).unwrap();
    assert_eq!(bank.pose_dim().unwrap(), 3);
    let poses = [[0.2, 0.7, -2.5], [0.6, 0.4, 0.3], [0.8, 0.1, 2.9]];
    let mu = inputs(&poses);
    let (d, t) = (
        &bank.decoders().unwrap()[0].model,
        &trained.decoders().unwrap()[0].model,
    );
    assert_eq!((d.pose_dim(), d.input_width()), (3, 4));
    assert_eq!(
        values(&d.predict(&mu).unwrap()),
        values(&t.predict(&mu).unwrap())
    );

    // The trained decoder's pose Jacobian against central differences of
    // its own (f32) forward pass in x, y and h. With eps = 1e-3 the f32
    // rounding of the images (~3e-8 absolute) contributes ~3e-5 per pixel
    // against derivatives of order 0.1-1, the truncation ~eps^2, and ReLU
    // kinks crossed within +-eps a few pixels more: 1e-2 in relative
    // Frobenius distance separates that from a wrong column (which is off
    // by 100%).
    let mut decoder = (**d).clone();
    decoder.set_jacobian_precision(aifnav::nn::jacobian_pass::JacobianPrecision::F32);
    let (_, jac) = decoder.jacobian(&mu).unwrap();
    assert_eq!(jac.dims(), &[3, 19200, 3]);
    let jv = values(&jac);
    let eps = 1e-3;
    for col in 0..3 {
        let shifted = |s: f64| {
            let p: Vec<[f64; 3]> = poses
                .iter()
                .map(|p| {
                    let mut p = *p;
                    p[col] += s;
                    p
                })
                .collect();
            values(&decoder.predict(&inputs(&p)).unwrap())
        };
        let (p, m) = (shifted(eps), shifted(-eps));
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for i in 0..p.len() {
            let fd = (p[i] as f64 - m[i] as f64) / (2.0 * eps);
            num += (fd - jv[i * 3 + col] as f64).powi(2);
            den += fd * fd;
        }
        let rel = (num / den).sqrt();
        assert!(
            den > 0.0 && rel < 1e-2,
            "column {col}: relative error {rel}"
        );
    }

    // Agent<3>'s global localization over (x, y, heading) on the bank.
    let truth = Pose::new(0.5, -0.8, 2.0);
    let mut env = EnvBuilder::new(world)
        .quality(RenderQuality::Fast)
        .build()
        .unwrap();
    let mut frame = Frame::new(80, 80);
    env.render_at(&truth, &mut frame);
    let models = AgentModels::from_bank_for_poses::<3>(&bank).unwrap();
    let mut config = AgentConfig::global();
    config.global.hypotheses = 8;
    let steps = 3;
    let records = global_localize::<3>(
        &models,
        (&frame).into(),
        &config,
        steps,
        Some([truth.x, truth.y, truth.yaw]),
    )
    .unwrap();
    assert_eq!(records.len(), steps);
    let last = records.last().unwrap();
    assert_eq!(last.hypotheses.len(), 8);
    assert!(
        last.belief_m.iter().all(|v| v.is_finite()),
        "{:?}",
        last.belief_m
    );
    assert!((-PI..PI).contains(&last.belief_m[2]), "{:?}", last.belief_m);
    let cov = last.covariance_m.expect("a 3x3 covariance");
    assert!(cov.iter().flatten().all(|v| v.is_finite()), "{cov:?}");
    for a in 0..3 {
        assert!(cov[a][a] > 0.0, "{cov:?}");
        for b in 0..3 {
            assert!((cov[a][b] - cov[b][a]).abs() <= 1e-9 * (cov[a][a] * cov[b][b]).sqrt());
        }
    }
    assert!(last.pose_error_m.is_some_and(f64::is_finite));

    // The 2-DoF agent on this bank, or a fixed-heading world into it: refused.
    assert!(AgentModels::from_bank_for_poses::<2>(&bank).is_err());
    let mut mixed = request(World::builtin("squares").unwrap(), &out);
    mixed.worlds.push(World::from_file(&file).unwrap());
    let e = train_bank(&mixed).unwrap_err().to_string();
    assert!(e.contains("pose dimension mismatch"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
