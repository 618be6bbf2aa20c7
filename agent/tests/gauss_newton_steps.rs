//! Levenberg-Marquardt steps on analytic models with exact Jacobians and
//! known optima: convergence where the thesis' fixed-dt step oscillates or
//! crawls, adaptive damping, batching.

use aifnav_agent::free_energy::{FreeEnergyParams, perceptual_step};
use aifnav_agent::gauss_newton::{LmParams, LmState, damped_step, linearise};
use aifnav_agent::{GenerativeModel, Result};
use aifnav_testkit::analytic::{GaussianBlobModel, LinearImageModel, PeriodicBlobModel};
use candle_core::{DType, Device, Tensor};

const SHAPE: [usize; 3] = [3, 10, 10];

fn tensor(v: &[f64]) -> Tensor {
    let d: Vec<f32> = v.iter().map(|&x| x as f32).collect();
    Tensor::from_vec(d, (1, SHAPE[0], SHAPE[1], SHAPE[2]), &Device::Cpu).unwrap()
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The largest eigenvalue of `W^T W` of a linear model.
fn lambda_max(m: &LinearImageModel) -> f64 {
    let (mut a, mut b, mut d) = (0.0, 0.0, 0.0);
    for w in m.jacobian_rows() {
        a += w[0] * w[0];
        b += w[0] * w[1];
        d += w[1] * w[1];
    }
    0.5 * (a + d) + (0.25 * (a - d) * (a - d) + b * b).sqrt()
}

#[test]
fn lm_solves_a_linear_model_where_the_fixed_dt_step_oscillates() {
    let m = LinearImageModel::random(SHAPE, 21);
    let truth = [0.62, 0.27];
    let obs = tensor(&m.image(truth));
    let target = m.least_squares(&m.image(truth)).unwrap();
    // The thesis step with dt * lambda_max / Sigma_o = 2.2 > 2: unstable.
    let lmax = lambda_max(&m);
    let p = FreeEnergyParams {
        sigma_o: 0.02 * lmax / 2.2,
        ..FreeEnergyParams::default()
    };
    let start = [0.3, 0.6];
    let mut mu = vec![start];
    let mut errors = vec![dist(start, target)];
    for _ in 0..30 {
        mu = perceptual_step(&m, &mu, &obs, &p).unwrap().0;
        errors.push(dist(mu[0], target));
    }
    // It overshoots back and forth with growing amplitude.
    assert!(errors[30] > errors[0], "{errors:?}");
    // LM (no trust cap in the way) reaches the optimum in one step.
    let lp = LmParams {
        lambda_init: 1e-6,
        max_step: 10.0,
        ..LmParams::default()
    };
    let mut lm = LmState::new(&m, &[start], &obs, &lp).unwrap();
    assert!(lm.step(&m, &lp).unwrap()[0].accepted);
    // f32 observations and predictions: ~1e-6.
    assert!(dist(lm.beliefs()[0], target) < 1e-5, "{:?}", lm.beliefs());
}

#[test]
fn lm_converges_in_a_few_steps_where_the_stable_fixed_dt_step_crawls() {
    let m = GaussianBlobModel::new(SHAPE, 0.2, vec![0.8, 0.5, 0.3], vec![0.1; 3]).unwrap();
    let truth = [0.45, 0.6];
    let obs = tensor(&m.image(truth));
    let start = [0.3, 0.4];
    // The thesis step at a stable dt (Sigma_o tuned so that the step near
    // the answer is 0.2 of the stability limit, as in agent_api.rs).
    let lin = linearise(&m, &[truth], &obs).unwrap().0[0];
    let jtj = lin.jtj;
    let lmax = 0.5 * (jtj[0][0] + jtj[1][1])
        + (0.25 * (jtj[0][0] - jtj[1][1]).powi(2) + jtj[0][1].powi(2)).sqrt();
    let p = FreeEnergyParams {
        sigma_o: 0.02 * lmax / 0.2,
        ..FreeEnergyParams::default()
    };
    let mut mu = vec![start];
    for _ in 0..10 {
        mu = perceptual_step(&m, &mu, &obs, &p).unwrap().0;
    }
    let gd_error = dist(mu[0], truth);
    let lp = LmParams::default();
    let mut lm = LmState::new(&m, &[start], &obs, &lp).unwrap();
    let mut lm_steps = None;
    for s in 1..=10 {
        lm.step(&m, &lp).unwrap();
        if lm_steps.is_none() && dist(lm.beliefs()[0], truth) < 1e-5 {
            lm_steps = Some(s);
        }
    }
    let lm_steps = lm_steps.expect("LM converges within 10 steps");
    assert!(lm_steps <= 8, "{lm_steps}");
    assert!(gd_error > 0.01, "fixed dt after 10 steps: {gd_error}");
}

#[test]
fn lm_damping_adapts_and_the_free_energy_never_rises() {
    let m = PeriodicBlobModel::new(SHAPE, 3.0, 0.3, 0.08, 0.6).unwrap();
    let truth = [0.5, 0.5];
    let obs = tensor(&m.image(truth));
    // Start heavily damped (short gradient-like steps): every accepted step
    // with a good quadratic model (rho ~ 1) divides lambda by 3 (Nielsen),
    // so the steps lengthen to Gauss-Newton ones. At the optimum no trial
    // lowers F any more: rejections double, quadruple, ... lambda and the
    // steps shrink to nothing instead of oscillating.
    let lp = LmParams {
        lambda_init: 1e3,
        max_step: 10.0,
        ..LmParams::default()
    };
    let mut lm = LmState::new(&m, &[[0.42, 0.46]], &obs, &lp).unwrap();
    let mut sq = vec![lm.linearisations()[0].sq_error];
    let mut lambda = vec![lp.lambda_init];
    let mut outcomes = Vec::new();
    for _ in 0..40 {
        let o = lm.step(&m, &lp).unwrap()[0];
        outcomes.push(o);
        lambda.push(o.lambda);
        sq.push(lm.linearisations()[0].sq_error);
    }
    assert!(sq.windows(2).all(|w| w[1] <= w[0]), "{sq:?}");
    assert!(dist(lm.beliefs()[0], truth) < 1e-5, "{:?}", lm.beliefs());
    // Accepted steps never raise lambda, and the first ones divide it by 3.
    for (i, o) in outcomes.iter().enumerate() {
        if o.accepted {
            assert!(lambda[i + 1] <= lambda[i], "step {i}: {outcomes:?}");
        }
    }
    assert!(outcomes[..3].iter().all(|o| o.accepted));
    assert!(
        (lambda[3] / lambda[0] - 1.0 / 27.0).abs() < 1e-3,
        "{lambda:?}"
    );
    let converged = (1..=40).find(|&s| lambda[s] < 1e-2).expect("lambda falls");
    assert!(converged <= 12, "{lambda:?}");
}

/// `g_i(mu) = a_i sin(mu_0) + b_i sin(mu_1)`: with an observation beyond
/// its range (`sin = 1.5`), the best fit is `mu = (pi/2, pi/2)`, where `J`
/// vanishes and the Gauss-Newton model (which ignores the residual's
/// curvature) predicts a far larger reduction than it gets: trials overshoot.
struct Saturating;

impl Saturating {
    fn rows(i: usize) -> [f64; 2] {
        [1.0 + (i % 3) as f64 * 0.25, 0.5 + (i % 5) as f64 * 0.1]
    }
    fn image(mu: [f64; 2], s: [f64; 2]) -> Vec<f32> {
        (0..SHAPE.iter().product::<usize>())
            .map(|i| {
                let r = Self::rows(i);
                (r[0] * s[0] + r[1] * s[1]) as f32 + 0.0 * mu[0] as f32
            })
            .collect()
    }
}

impl GenerativeModel for Saturating {
    fn image_shape(&self) -> [usize; 3] {
        SHAPE
    }
    fn predict(&self, mu: &Tensor) -> Result<Tensor> {
        Ok(self.jacobian(mu)?.0)
    }
    fn vjp(&self, _mu: &Tensor, _e: &Tensor) -> Result<Tensor> {
        unimplemented!("LM uses the full Jacobian")
    }
    fn jacobian(&self, mu: &Tensor) -> Result<(Tensor, Tensor)> {
        let rows = mu.to_dtype(DType::F64)?.to_vec2::<f64>()?;
        let n: usize = SHAPE.iter().product();
        let (mut img, mut jac) = (Vec::new(), Vec::new());
        for m in &rows {
            let m = [m[0], m[1]];
            img.extend(Self::image(m, [m[0].sin(), m[1].sin()]));
            for i in 0..n {
                let r = Self::rows(i);
                jac.extend([(r[0] * m[0].cos()) as f32, (r[1] * m[1].cos()) as f32]);
            }
        }
        let k = rows.len();
        Ok((
            Tensor::from_vec(img, (k, SHAPE[0], SHAPE[1], SHAPE[2]), &Device::Cpu)?,
            Tensor::from_vec(jac, (k, n, 2), &Device::Cpu)?,
        ))
    }
}

#[test]
fn rejected_trials_raise_the_damping_geometrically() {
    let m = Saturating;
    let o = Saturating::image([0.0; 2], [1.5, 1.5]);
    let obs = Tensor::from_vec(o, (1, SHAPE[0], SHAPE[1], SHAPE[2]), &Device::Cpu).unwrap();
    let lp = LmParams {
        lambda_init: 1e-6,
        max_step: 100.0,
        bounds: [-10.0, 10.0],
        ..LmParams::default()
    };
    let mut lm = LmState::new(&m, &[[0.3, 0.2]], &obs, &lp).unwrap();
    let mut lambda = vec![lp.lambda_init];
    let mut outcomes = Vec::new();
    let mut sq = vec![lm.linearisations()[0].sq_error];
    for _ in 0..40 {
        let out = lm.step(&m, &lp).unwrap()[0];
        lambda.push(out.lambda);
        outcomes.push(out);
        sq.push(lm.linearisations()[0].sq_error);
    }
    assert!(sq.windows(2).all(|w| w[1] <= w[0]), "{sq:?}");
    // Rejections after an acceptance multiply lambda by 2, 4, 8, ... (nu
    // doubles) and an acceptance resets nu to 2.
    let r = (1..40)
        .find(|&i| outcomes[i - 1].accepted && !outcomes[i].accepted)
        .expect("an overshooting trial");
    assert!(outcomes[r].gain_ratio < 0.0, "{:?}", outcomes[r]);
    let mut nu = 2.0;
    for i in r..40 {
        if outcomes[i].accepted || !outcomes[i].gain_ratio.is_finite() {
            break;
        }
        let ratio = lambda[i + 1] / lambda[i];
        assert!((ratio - nu).abs() < 1e-9 * nu, "step {i}: {lambda:?}");
        nu *= 2.0;
    }
    assert!(nu >= 4.0, "at least two rejections in a row");
    // Meanwhile it descends towards the best fit (slowly: J vanishes there).
    let b = lm.beliefs()[0];
    let h = std::f64::consts::FRAC_PI_2;
    assert!((b[0] - h).abs() < 0.05 && (b[1] - h).abs() < 0.05, "{b:?}");
    assert!(sq[40] < 0.5 * sq[0]);
}

#[test]
fn batched_lm_equals_single_runs_and_the_trust_cap_holds() {
    let m = GaussianBlobModel::new(SHAPE, 0.2, vec![0.9, 0.0, 0.5], vec![0.1; 3]).unwrap();
    let obs = tensor(&m.image([0.5, 0.45]));
    let starts = [[0.3, 0.3], [0.6, 0.5], [0.55, 0.7], [0.1, 0.9]];
    let lp = LmParams {
        max_step: 0.03,
        ..LmParams::default()
    };
    let mut batch = LmState::new(&m, &starts, &obs, &lp).unwrap();
    let mut singles: Vec<LmState> = starts
        .iter()
        .map(|s| LmState::new(&m, &[*s], &obs, &lp).unwrap())
        .collect();
    for _ in 0..12 {
        let out = batch.step(&m, &lp).unwrap();
        for (k, s) in singles.iter_mut().enumerate() {
            let o = s.step(&m, &lp).unwrap()[0];
            // Bitwise (the gain ratio is NaN once converged).
            assert_eq!(
                (o.step, o.accepted, o.lambda, o.gain_ratio.to_bits()),
                (
                    out[k].step,
                    out[k].accepted,
                    out[k].lambda,
                    out[k].gain_ratio.to_bits()
                )
            );
            assert!(o.step[0].hypot(o.step[1]) <= lp.max_step * (1.0 + 1e-12));
        }
    }
    for (k, s) in singles.iter().enumerate() {
        assert_eq!(s.beliefs()[0], batch.beliefs()[k]);
        assert_eq!(s.linearisations()[0], batch.linearisations()[k]);
    }
    // The damped system: lambda -> 0 is Gauss-Newton, large lambda a short
    // diagonally scaled gradient step.
    let (h, g) = ([[4.0, 1.0], [1.0, 2.0]], [1.0, 3.0]);
    let gn = damped_step(h, g, 0.0);
    assert!((4.0 * gn[0] + gn[1] - 1.0).abs() < 1e-12 && (gn[0] + 2.0 * gn[1] - 3.0).abs() < 1e-12);
    let big = damped_step(h, g, 1e8);
    assert!((big[0] * 4e8 - 1.0).abs() < 1e-6 && (big[1] * 2e8 - 3.0).abs() < 1e-6);
    assert_eq!(damped_step([[0.0; 2]; 2], [0.0; 2], 1.0), [0.0, 0.0]);
    assert!(
        LmParams {
            max_step: 0.0,
            ..lp
        }
        .validate()
        .is_err()
    );
    assert!(
        LmParams {
            lambda_init: 1e10,
            ..lp
        }
        .validate()
        .is_err()
    );
}
