//! The decoder's derived weights (the transposed fully connected weights,
//! the AMX pass) follow the parameter writes of an optimizer step: these
//! tests need both the networks (`aifnav-nn`) and the optimizers, so they
//! live with the optimizers (moved from `decoder.rs`'s unit tests).

use aifnav_nn::GenerativeModel;
use aifnav_nn::decoder::Decoder;
use aifnav_nn::jacobian_pass::JacobianPrecision;
use aifnav_nn::ops::mse::mse;
use aifnav_train::optim::{Optimizer, Sgd};
use candle_core::{Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A decoder whose Jacobian runs on the f32 kernels (as in `decoder.rs`'s
/// unit tests).
fn decoder() -> Decoder {
    let mut d = Decoder::new(&mut ChaCha8Rng::seed_from_u64(7)).unwrap();
    d.set_jacobian_precision(JacobianPrecision::F32);
    d
}

fn rel_dist(a: &Tensor, b: &Tensor) -> f64 {
    aifnav_nn::jacobian_pass::relative_distance(a, b).unwrap()
}

fn mus() -> Tensor {
    Tensor::from_vec(
        vec![0.3f32, 0.7, 0.55, 0.2, 0.9, 0.45],
        (3, 2),
        &Device::Cpu,
    )
    .unwrap()
}

// The test helpers of `aifnav_nn::ops` (crate-private there), as they are.

/// `len` uniform values in [-1, 1) from a fixed seed.
fn rand_vec(len: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..len).map(|_| rng.random_range(-1.0..1.0)).collect()
}

/// A tensor of uniform values in [-1, 1) from a fixed seed.
fn rand_tensor(dims: &[usize], seed: u64) -> Tensor {
    let v = rand_vec(dims.iter().product(), seed);
    Tensor::from_vec(v, dims, &Device::Cpu).unwrap()
}

/// Asserts `max |a - b| <= tol * max(1, max |b|)`.
fn assert_close(a: &Tensor, b: &Tensor, tol: f32, what: &str) {
    assert_eq!(a.dims(), b.dims(), "{what}: shapes");
    let a = a.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let b = b.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let scale = b.iter().fold(1.0f32, |m, v| m.max(v.abs()));
    let err = a
        .iter()
        .zip(&b)
        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
    assert!(
        err <= tol * scale,
        "{what}: max error {err} > {tol} * {scale}"
    );
}

#[test]
fn amx_jacobian_agrees_with_the_f32_kernels_to_its_precision() {
    if !aifnav_nn::ops::amx::available() {
        eprintln!("no AMX on this machine: the AMX Jacobian is not exercised");
        return;
    }
    let f32_path = decoder();
    let mut amx = f32_path.clone();
    amx.set_jacobian_precision(JacobianPrecision::Auto);
    assert!(amx.jacobian_precision().uses_amx());
    for mu in [
        mus(),
        Tensor::from_vec(vec![0.42f32, 0.61], (1, 2), &Device::Cpu).unwrap(),
    ] {
        let (img_f, j_f) = f32_path.jacobian(&mu).unwrap();
        let (img_a, j_a) = amx.jacobian(&mu).unwrap();
        assert_eq!(j_a.dims(), j_f.dims());
        // The image: three bf16 products per product (~2^-16 each).
        assert_close(&img_a, &img_f, 1e-4, "AMX vs f32 image");
        assert!(
            rel_dist(&img_a, &img_f) < 1e-4,
            "AMX image relative distance"
        );
        // bf16 operands (8 significant bits) through eight layers: the
        // Jacobian differs from the f32 one by ~0.65% (measured on this
        // decoder); 2% would mean a wrong tap or mask, not rounding.
        let rel = rel_dist(&j_a, &j_f);
        assert!(
            rel > 0.0 && rel < 0.02,
            "AMX Jacobian relative distance {rel}"
        );
        // The same directions: J^T e agrees with the f32 VJP as closely.
        let e = rand_tensor(img_f.dims(), 11);
        let k = mu.dims()[0];
        let jte = j_a
            .transpose(1, 2)
            .unwrap()
            .matmul(&e.reshape((k, 19200, 1)).unwrap())
            .unwrap()
            .reshape((k, 2))
            .unwrap();
        let rel = rel_dist(&jte, &f32_path.vjp(&mu, &e).unwrap());
        assert!(rel < 0.02, "AMX J^T e relative distance {rel}");
    }
    // Derived weights follow parameter writes: after an SGD step the
    // tangents are those of the new weights.
    let e = rand_tensor(&[3, 3, 80, 80], 12);
    let mut opt = Sgd::new(amx.params().vars(), 0.5, 0.0);
    let loss = mse(&amx.forward_t(&mus(), None).unwrap(), &e).unwrap();
    Optimizer::step(&mut opt, &loss.backward().unwrap()).unwrap();
    let (_, j_f) = f32_path.jacobian(&mus()).unwrap();
    let (_, j_a) = amx.jacobian(&mus()).unwrap();
    let rel = rel_dist(&j_a, &j_f);
    assert!(
        rel < 0.02,
        "after a step: AMX Jacobian relative distance {rel}"
    );
}

#[test]
fn amx_jacobian_of_a_three_dof_decoder_agrees_with_the_f32_kernels() {
    if !aifnav_nn::ops::amx::available() {
        eprintln!("no AMX on this machine: the 3-DoF AMX Jacobian is not exercised");
        return;
    }
    // Seed 10: a live (not all-zero) image, as in `decoder.rs`'s 3-DoF tests.
    let mut f32_path = Decoder::with_pose_dim(3, &mut ChaCha8Rng::seed_from_u64(10)).unwrap();
    f32_path.set_jacobian_precision(JacobianPrecision::F32);
    let mut amx = f32_path.clone();
    amx.set_jacobian_precision(JacobianPrecision::Auto);
    let poses = [[0.3, 0.7, 0.4], [0.55, 0.2, -2.9], [0.9, 0.45, 3.1]];
    let v: Vec<f32> = poses
        .iter()
        .flat_map(|p| aifnav_nn::pose_input::encode(p))
        .collect();
    let mu = Tensor::from_vec(v, (3, 4), &Device::Cpu).unwrap();
    let (img_f, j_f) = f32_path.jacobian(&mu).unwrap();
    let (img_a, j_a) = amx.jacobian(&mu).unwrap();
    assert_eq!(j_a.dims(), &[3, 19200, 3]);
    assert_eq!(j_a.dims(), j_f.dims());
    // The bounds of the 2-DoF test above, for the same reasons.
    assert!(
        rel_dist(&img_a, &img_f) < 1e-4,
        "AMX image relative distance"
    );
    let rel = rel_dist(&j_a, &j_f);
    assert!(
        rel > 0.0 && rel < 0.02,
        "AMX Jacobian relative distance {rel}"
    );
}

#[test]
fn single_hypothesis_paths_match_autograd_and_follow_weight_updates() {
    // Batch 1 runs the fully connected layers on the cached transposed
    // weights (jacobian: 3 columns); after an optimizer step the cache
    // must be rebuilt, so every check runs before and after one.
    let d = decoder();
    let mu = Tensor::from_vec(vec![0.42f32, 0.61], (1, 2), &Device::Cpu).unwrap();
    let e = rand_tensor(&[1, 3, 80, 80], 10);
    let mut opt = Sgd::new(d.params().vars(), 0.5, 0.0);
    for round in 0..2 {
        let mv = Var::from_tensor(&mu).unwrap();
        let graph = d.forward_t(&mv, None).unwrap();
        assert_close(&d.predict(&mu).unwrap(), &graph, 1e-5, "predict");
        let g = (&graph * &e)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let want = g.get(&mv).unwrap();
        assert_close(&d.vjp(&mu, &e).unwrap(), want, 1e-5, "vjp");
        let (img, j) = d.jacobian(&mu).unwrap();
        assert_close(&img, &graph, 1e-5, "jacobian primal");
        let jte = j
            .transpose(1, 2)
            .unwrap()
            .matmul(&e.reshape((1, 19200, 1)).unwrap())
            .unwrap()
            .reshape((1, 2))
            .unwrap();
        assert_close(&jte, want, 1e-5, "J^T e");
        if round == 0 {
            let loss = mse(&d.forward_t(&mu, None).unwrap(), &e).unwrap();
            Optimizer::step(&mut opt, &loss.backward().unwrap()).unwrap();
            let moved = (d.forward_t(&mu, None).unwrap() - &graph)
                .unwrap()
                .abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            assert!(moved > 1e-4, "the step must change the prediction");
        }
    }
}
