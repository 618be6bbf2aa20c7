//! Laplace covariance and its calibration on linear-Gaussian models with
//! known noise: the covariance is the analytic inverse Hessian, the 95%
//! ellipse covers the truth 95% of the time with independent pixel noise,
//! and with correlated noise the naive ellipse is over-confident until the
//! inflation is calibrated on held-out poses.

use aifnav_agent::ObservedImage;
use aifnav_agent::free_energy::{FreeEnergyParams, gauss_newton_curvature};
use aifnav_agent::gauss_newton::{LmParams, LmState, linearise};
use aifnav_agent::uncertainty::{
    Calibration, CalibrationConfig, CalibrationSample, NoiseModel, calibrate, calibration_samples,
    chi2_2_quantile, coverage, ellipse, fit_inflation, inverse, to_metres,
};
use aifnav_env::Area;
use aifnav_testkit::analytic::LinearImageModel;
use candle_core::{Device, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

const SHAPE: [usize; 3] = [3, 8, 8];
const N: usize = 192;
const AREA: Area = Area {
    x: [-8.0, 8.0],
    y: [-8.0, 8.0],
};

/// `o = g(truth) + noise`, where the noise has SD `sd` and is shared by
/// blocks of `block` consecutive pixels (1 = independent).
fn noisy(
    m: &LinearImageModel,
    truth: [f64; 2],
    sd: f64,
    block: usize,
    rng: &mut ChaCha8Rng,
) -> Tensor {
    let mut v = m.image(truth);
    let mut z = 0.0;
    for (i, x) in v.iter_mut().enumerate() {
        if i % block == 0 {
            let s: f64 = StandardNormal.sample(rng);
            z = sd * s;
        }
        *x += z;
    }
    let d: Vec<f32> = v.iter().map(|&x| x as f32).collect();
    Tensor::from_vec(d, (1, SHAPE[0], SHAPE[1], SHAPE[2]), &Device::Cpu).unwrap()
}

/// `W^T W` of a linear model.
fn wtw(m: &LinearImageModel) -> [[f64; 2]; 2] {
    let mut h = [[0.0; 2]; 2];
    for r in m.jacobian_rows() {
        for a in 0..2 {
            for b in 0..2 {
                h[a][b] += r[a] * r[b];
            }
        }
    }
    h
}

fn close(x: f64, y: f64, rel: f64) -> bool {
    (x - y).abs() <= rel * x.abs().max(y.abs())
}

#[test]
fn covariance_is_the_analytic_inverse_hessian_on_a_linear_model() {
    let m = LinearImageModel::random(SHAPE, 4);
    let obs = Tensor::from_vec(
        m.image([0.4, 0.6])
            .iter()
            .map(|&x| x as f32)
            .collect::<Vec<_>>(),
        (1, SHAPE[0], SHAPE[1], SHAPE[2]),
        &Device::Cpu,
    )
    .unwrap();
    let variance = 0.01;
    let cal = Calibration {
        noise: NoiseModel::Fixed { variance },
        ..Calibration::default()
    };
    let lin = linearise(&m, &[[0.3, 0.5]], &obs).unwrap().0[0];
    let cov = cal.covariance(&lin, N).unwrap();
    // The Hessian of -ln p(o | mu) = |o - W mu - b|^2 / (2 s^2): W^T W / s^2.
    let h = wtw(&m);
    let det = h[0][0] * h[1][1] - h[0][1] * h[1][0];
    let want = [
        [variance * h[1][1] / det, -variance * h[0][1] / det],
        [-variance * h[1][0] / det, variance * h[0][0] / det],
    ];
    // The Jacobian passes through f32: 1e-6 relative.
    for a in 0..2 {
        for b in 0..2 {
            assert!(close(cov[a][b], want[a][b], 1e-6), "{cov:?} vs {want:?}");
        }
    }
    // It is the inverse of the free energy's Gauss-Newton curvature when
    // Sigma_o is the noise variance.
    let p = FreeEnergyParams {
        sigma_o: variance,
        ..FreeEnergyParams::default()
    };
    let curv = gauss_newton_curvature(&m, &[[0.3, 0.5]], false, &p).unwrap()[0];
    let inv = inverse(curv).unwrap();
    for a in 0..2 {
        for b in 0..2 {
            assert!(close(cov[a][b], inv[a][b], 1e-6));
        }
    }
    // Inflation scales it; metres scale by the extent (16 m) squared.
    let inflated = Calibration {
        inflation: 4.0,
        ..cal.clone()
    }
    .covariance(&lin, N)
    .unwrap();
    assert!(close(inflated[0][1], 4.0 * cov[0][1], 1e-12));
    let cm = to_metres(cov, &AREA);
    assert!(close(cm[1][1], 256.0 * cov[1][1], 1e-12));
    assert_eq!(
        Calibration {
            inflation: 4.0,
            ..cal.clone()
        }
        .effective_pixels(N),
        48.0
    );
    // The ellipse: axes sqrt(chi2 * eigenvalue), angle of the major axis.
    let e = ellipse([1.0, 2.0], [[4.0, 0.0], [0.0, 1.0]], 0.95).unwrap();
    let k = chi2_2_quantile(0.95);
    assert!((k - 5.991_464_547_107_979).abs() < 1e-12);
    assert!(close(e.semi_major_m, (4.0 * k).sqrt(), 1e-12));
    assert!(close(e.semi_minor_m, k.sqrt(), 1e-12));
    assert_eq!(e.angle_rad, 0.0);
    let r = ellipse([0.0, 0.0], [[2.5, 1.5], [1.5, 2.5]], 0.95).unwrap();
    assert!(close(r.semi_major_m, (4.0 * k).sqrt(), 1e-12));
    assert!((r.angle_rad - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
    assert!(ellipse([0.0, 0.0], [[1.0, 2.0], [2.0, 1.0]], 0.95).is_none());
    assert!(inverse([[0.0; 2]; 2]).is_none());
}

/// Estimates and naive covariances of `trials` noisy observations of random
/// poses, by LM from a far start (the linear model converges in one GN step).
fn linear_gaussian_samples(
    m: &LinearImageModel,
    noise: NoiseModel,
    sd: f64,
    block: usize,
    trials: usize,
    seed: u64,
) -> Vec<CalibrationSample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cal = Calibration {
        noise,
        ..Calibration::default()
    };
    let lp = LmParams {
        lambda_init: 1e-9,
        max_step: 10.0,
        ..LmParams::default()
    };
    let mut out = Vec::with_capacity(trials);
    let batch = 250;
    for _ in 0..trials / batch {
        let truths: Vec<[f64; 2]> = (0..batch)
            .map(|_| [rng.random_range(0.2..0.8), rng.random_range(0.2..0.8)])
            .collect();
        let obs: Vec<Tensor> = truths
            .iter()
            .map(|t| noisy(m, *t, sd, block, &mut rng))
            .collect();
        let obs = Tensor::cat(&obs, 0).unwrap();
        let mut lm = LmState::new(m, &vec![[0.5, 0.5]; batch], &obs, &lp).unwrap();
        for _ in 0..3 {
            lm.step(m, &lp).unwrap();
        }
        for (h, t) in truths.iter().enumerate() {
            let b = lm.beliefs()[h];
            let cov = cal.naive_covariance(&lm.linearisations()[h], N).unwrap();
            out.push(CalibrationSample {
                error_m: [(b[0] - t[0]) * 16.0, (b[1] - t[1]) * 16.0],
                naive_covariance_m: to_metres(cov, &AREA),
                fit_mse: None,
            });
        }
    }
    out
}

#[test]
fn the_95_ellipse_covers_the_truth_95_percent_of_the_time_with_known_noise() {
    let m = LinearImageModel::random(SHAPE, 9);
    // 4000 trials: the coverage's Monte Carlo SD is 0.34%, so [94%, 96%] is
    // a +-2.9 SD band.
    for noise in [
        NoiseModel::Fixed {
            variance: 0.05 * 0.05,
        },
        NoiseModel::Residual,
    ] {
        let s = linear_gaussian_samples(&m, noise, 0.05, 1, 4000, 17);
        let c = coverage(&s, 1.0, 0.95);
        assert!((0.94..=0.96).contains(&c), "{noise:?}: coverage {c}");
        // The estimates are unbiased: the mean error is within 4 SE of 0.
        let mean: f64 = s.iter().map(|x| x.error_m[0]).sum::<f64>() / s.len() as f64;
        let sd = s
            .iter()
            .map(|x| x.naive_covariance_m[0][0])
            .sum::<f64>()
            .sqrt()
            / s.len() as f64;
        assert!(mean.abs() < 4.0 * sd, "{mean} vs {sd}");
    }
}

/// A linear model whose Jacobian is smooth over blocks of 16 pixels (as a
/// decoder's is along image structure): a base row per block plus 10%
/// per-pixel variation.
fn smooth_model() -> LinearImageModel {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let base: Vec<[f64; 2]> = (0..N / 16)
        .map(|_| [rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5)])
        .collect();
    let weights = (0..N)
        .map(|i| {
            let b = base[i / 16];
            [
                b[0] + rng.random_range(-0.05..0.05),
                b[1] + rng.random_range(-0.05..0.05),
            ]
        })
        .collect();
    let bias = (0..N).map(|_| rng.random_range(0.2..0.8)).collect();
    LinearImageModel::new(SHAPE, bias, weights).unwrap()
}

#[test]
fn correlated_noise_makes_the_naive_ellipse_over_confident_until_calibrated() {
    let m = smooth_model();
    // Noise shared by the same blocks of 16 pixels: 12 independent values,
    // not 192, along the Jacobian's structure.
    let block = 16;
    let held_out = linear_gaussian_samples(&m, NoiseModel::Residual, 0.05, block, 2000, 5);
    let naive = coverage(&held_out, 1.0, 0.95);
    assert!(naive < 0.6, "naive coverage {naive}");
    // Calibrate through the public routine on other poses: frames and
    // their true poses in metres.
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let truths: Vec<[f64; 2]> = (0..1000)
        .map(|_| [rng.random_range(-4.0..4.0), rng.random_range(-4.0..4.0)])
        .collect();
    let frames: Vec<Tensor> = truths
        .iter()
        .map(|t| noisy(&m, AREA.normalize(t[0], t[1]), 0.05, block, &mut rng))
        .collect();
    let obs: Vec<ObservedImage<'_>> = frames.iter().map(ObservedImage::from).collect();
    let config = CalibrationConfig {
        lm: LmParams {
            lambda_init: 1e-9,
            max_step: 10.0,
            ..LmParams::default()
        },
        steps: 3,
        batch: 250,
        ..CalibrationConfig::default()
    };
    let cal = calibrate(&m, &AREA, &obs, &truths, &config).unwrap();
    assert_eq!(cal.samples, 1000);
    assert!(cal.naive_coverage.unwrap() < 0.6);
    assert!(cal.coverage.unwrap() >= 0.95);
    // The inflation the theory predicts for block-constant J and noise:
    // the estimate's true covariance is 16 / (10/12 * 192/190) = 19.0 times
    // the naive one (the fit absorbs 2 of the 12 independent values from the
    // residual), and with s^2 estimated from ~10 independent values the
    // squared Mahalanobis distance is 2 F(2, 10)-distributed, whose 95%
    // quantile is 1.37 times chi2_2's: c ~ 26. Within 20% of that.
    assert!((20.8..31.2).contains(&cal.inflation), "{}", cal.inflation);
    // Validated by coverage on the held-out poses: 2000 trials, the band is
    // the Monte Carlo SD (0.5%) plus the calibration's own quantile error.
    let calibrated = coverage(&held_out, cal.inflation, 0.95);
    assert!((0.93..=0.97).contains(&calibrated), "{calibrated}");
    // Stored with the model: a JSON round trip.
    let path = std::env::temp_dir().join(format!("aifnav-cal-{}.json", std::process::id()));
    cal.save(&path).unwrap();
    assert_eq!(Calibration::load(&path).unwrap(), cal);
    std::fs::write(&path, r#"{"inflation": -1.0}"#).unwrap();
    assert!(Calibration::load(&path).is_err());
    std::fs::remove_file(&path).unwrap();
    // The samples behind it are the same as from the lower-level routine.
    let s = calibration_samples(&m, &AREA, &obs[..10], &truths[..10], &config).unwrap();
    assert_eq!(s.len(), 10);
    assert!(fit_inflation::<2>(&[], 0.95).is_err());
    assert!(calibration_samples(&m, &AREA, &obs[..3], &truths[..2], &config).is_err());
}
