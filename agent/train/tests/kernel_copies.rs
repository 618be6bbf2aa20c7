//! Every kernel copy this CPU can run (`generic`, `avx2`, `avx512`, `amx`:
//! `aifnav_nn::ops::kernel_isa`) gives the generic copy's results on the
//! same inputs: the inference paths (decoder forward, VJP, f32 Jacobian,
//! classifier logits) and the Adam update bit for bit (the copies are the
//! same code compiled for more lanes, which does not reorder a sum), the
//! training gradients within 1e-5 of each tensor's largest value (the
//! weight-gradient kernel's AVX-512 and AVX2 copies sum in 16 and 8 lanes,
//! the generic path in `gemm`'s order). On a CPU without AVX2 only the
//! generic copy runs, which is the reference here.
//!
//! One test in this binary: the kernel choice is process-wide.

use aifnav_nn::GenerativeModel;
use aifnav_nn::classifier::Classifier;
use aifnav_nn::decoder::Decoder;
use aifnav_nn::jacobian_pass::JacobianPrecision;
use aifnav_nn::ops::kernel_isa::{self, KernelIsa};
use aifnav_nn::ops::mse::mse;
use aifnav_train::optim::{Adam, Optimizer};
use candle_core::{Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn rand_tensor(dims: &[usize], seed: u64) -> Tensor {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let v: Vec<f32> = (0..dims.iter().product())
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    Tensor::from_vec(v, dims, &Device::Cpu).unwrap()
}

fn values(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

/// What one copy computes, by name: exact results and toleranced ones.
struct Results {
    exact: Vec<(&'static str, Vec<f32>)>,
    gradients: Vec<(String, Vec<f32>)>,
}

fn run() -> Results {
    let mut decoder = Decoder::new(&mut ChaCha8Rng::seed_from_u64(7)).unwrap();
    decoder.set_jacobian_precision(JacobianPrecision::F32);
    let mu1 = Tensor::from_vec(vec![0.42f32, 0.61], (1, 2), &Device::Cpu).unwrap();
    // Batch 9: the small-batch kernels (batch 1) and the grouped GEMMs.
    let mu9 = rand_tensor(&[9, 2], 3).affine(0.5, 0.5).unwrap();
    let e1 = rand_tensor(&[1, 3, 80, 80], 4);
    let e9 = rand_tensor(&[9, 3, 80, 80], 5);
    let mut exact = vec![
        ("predict b1", values(&decoder.predict(&mu1).unwrap())),
        ("predict b9", values(&decoder.predict(&mu9).unwrap())),
        ("vjp b1", values(&decoder.vjp(&mu1, &e1).unwrap())),
        ("vjp b9", values(&decoder.vjp(&mu9, &e9).unwrap())),
    ];
    for (name_img, name_j, mu) in [
        ("jacobian image b1", "jacobian b1", &mu1),
        ("jacobian image b9", "jacobian b9", &mu9),
    ] {
        let (img, j) = decoder.jacobian(mu).unwrap();
        exact.push((name_img, values(&img)));
        exact.push((name_j, values(&j)));
    }
    let classifier = Classifier::new(2, &mut ChaCha8Rng::seed_from_u64(8)).unwrap();
    let images = rand_tensor(&[4, 3, 80, 80], 6).affine(0.5, 0.5).unwrap();
    let logits = classifier.forward_t(&images).unwrap();
    exact.push(("classifier logits", values(&logits)));

    // The training gradients: the decoder's fused pass (no dropout) and the
    // classifier's backward.
    let mut gradients = Vec::new();
    let target = rand_tensor(&[9, 3, 80, 80], 9).affine(0.5, 0.5).unwrap();
    let (pred, pass) = decoder.forward_fused(&mu9, None).unwrap();
    let loss = mse(&pred, &target).unwrap();
    let mut grads = loss.backward().unwrap();
    pass.add_grads(&mut grads).unwrap();
    for (i, v) in decoder.params().vars().iter().enumerate() {
        gradients.push((
            format!("decoder gradient {i}"),
            values(grads.get(v.as_tensor()).unwrap()),
        ));
    }
    let labels = Tensor::from_vec(vec![0u32, 1, 1, 0], 4, &Device::Cpu).unwrap();
    let loss = candle_nn::loss::cross_entropy(&logits, &labels).unwrap();
    let grads = loss.backward().unwrap();
    for (i, v) in classifier.params().vars().iter().enumerate() {
        gradients.push((
            format!("classifier gradient {i}"),
            values(grads.get(v.as_tensor()).unwrap()),
        ));
    }

    // Adam: two steps on fixed gradients (the same for every copy).
    let p = Var::from_tensor(&rand_tensor(&[1000], 10)).unwrap();
    let mut adam = Adam::new(vec![p.clone()], 1e-2);
    for seed in [11, 12] {
        let loss = (p.as_tensor() * rand_tensor(&[1000], seed))
            .unwrap()
            .sum_all()
            .unwrap();
        Optimizer::step(&mut adam, &loss.backward().unwrap()).unwrap();
    }
    exact.push(("adam parameters", values(p.as_tensor())));
    let (m, v) = adam.moments();
    exact.push(("adam first moment", m[0].clone()));
    exact.push(("adam second moment", v[0].clone()));
    Results { exact, gradients }
}

#[test]
fn every_kernel_copy_gives_the_generic_results() {
    let copies = kernel_isa::available();
    assert_eq!(copies[0], KernelIsa::Generic);
    kernel_isa::force(KernelIsa::Generic).unwrap();
    let reference = run();
    for &isa in &copies[1..] {
        kernel_isa::force(isa).unwrap();
        assert_eq!(kernel_isa::allowed(), isa);
        let got = run();
        for ((name, want), (_, have)) in reference.exact.iter().zip(&got.exact) {
            assert_eq!(want.len(), have.len(), "{isa} {name}: lengths");
            let diff = want
                .iter()
                .zip(have)
                .filter(|(a, b)| a.to_bits() != b.to_bits())
                .count();
            assert_eq!(diff, 0, "{isa} {name}: {diff} values differ from generic");
        }
        for ((name, want), (_, have)) in reference.gradients.iter().zip(&got.gradients) {
            let scale = want.iter().fold(f32::MIN_POSITIVE, |s, v| s.max(v.abs()));
            let err = want
                .iter()
                .zip(have)
                .fold(0.0f32, |e, (a, b)| e.max((a - b).abs()));
            assert!(
                err <= 1e-5 * scale,
                "{isa} {name}: max difference {err} > 1e-5 * {scale}"
            );
        }
        eprintln!("{isa}: the generic results");
    }
    // A copy beyond this CPU is refused and changes nothing.
    let detected = KernelIsa::detected();
    if let Some(&beyond) = KernelIsa::ALL.iter().find(|&&i| i > detected) {
        let last = kernel_isa::allowed();
        assert!(kernel_isa::force(beyond).is_err());
        assert_eq!(kernel_isa::allowed(), last);
    }
}
