//! Batched multi-hypothesis inference on a multi-modal analytic model
//! (a periodic texture plus a blob): the global optimum from far starts
//! where the thesis' gradient descent ends in wrong cells, one decoder call
//! per step, deterministic pruning and resampling.

use std::sync::atomic::{AtomicUsize, Ordering};

use aifnav_agent::GlobalConfig;
use aifnav_agent::free_energy::{FreeEnergyParams, perceptual_step};
use aifnav_agent::hypotheses::{Cover, ResampleParams, radical_inverse, select_for_resampling};
use aifnav_agent::perception::{MultiHypothesis, localize};
use aifnav_agent::{GenerativeModel, Result};
use aifnav_testkit::analytic::PeriodicBlobModel;
use candle_core::{Device, Tensor};

const SHAPE: [usize; 3] = [3, 16, 16];

fn model() -> PeriodicBlobModel {
    PeriodicBlobModel::new(SHAPE, 3.0, 0.3, 0.08, 0.6).unwrap()
}

fn tensor(v: &[f64]) -> Tensor {
    let d: Vec<f32> = v.iter().map(|&x| x as f32).collect();
    Tensor::from_vec(d, (1, SHAPE[0], SHAPE[1], SHAPE[2]), &Device::Cpu).unwrap()
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Counts the decoder calls and the rows they were given.
struct Counting<M> {
    inner: M,
    calls: AtomicUsize,
    rows: AtomicUsize,
}

impl<M: GenerativeModel> GenerativeModel for Counting<M> {
    fn image_shape(&self) -> [usize; 3] {
        self.inner.image_shape()
    }
    // A wrapper passes the pose dimension on (the default is 2).
    fn pose_dim(&self) -> usize {
        self.inner.pose_dim()
    }
    fn predict(&self, mu: &Tensor) -> Result<Tensor> {
        self.calls.fetch_add(1, Ordering::Relaxed);
        self.rows.fetch_add(mu.dim(0)?, Ordering::Relaxed);
        self.inner.predict(mu)
    }
    fn vjp(&self, mu: &Tensor, e: &Tensor) -> Result<Tensor> {
        self.calls.fetch_add(1, Ordering::Relaxed);
        self.rows.fetch_add(mu.dim(0)?, Ordering::Relaxed);
        self.inner.vjp(mu, e)
    }
    fn jacobian(&self, mu: &Tensor) -> Result<(Tensor, Tensor)> {
        self.calls.fetch_add(1, Ordering::Relaxed);
        self.rows.fetch_add(mu.dim(0)?, Ordering::Relaxed);
        self.inner.jacobian(mu)
    }
}

const TRUTHS: [[f64; 2]; 6] = [
    [0.62, 0.41],
    [0.15, 0.85],
    [0.9, 0.1],
    [0.33, 0.52],
    [0.5, 0.95],
    [0.77, 0.68],
];

#[test]
fn thesis_gradient_descent_from_far_starts_ends_in_wrong_cells() {
    // The baseline the global mode fixes: from starts a cell or more away,
    // eq. 3-4 descent (stable dt) settles in the nearest lattice minimum.
    let m = model();
    let p = FreeEnergyParams {
        sigma_o: 100.0,
        dt: 0.02,
        ..FreeEnergyParams::default()
    };
    let mut wrong = 0;
    for truth in TRUTHS {
        let obs = tensor(&m.image(truth));
        let starts = Cover::new(1).take(8);
        let mut mu = starts.clone();
        for _ in 0..300 {
            mu = perceptual_step(&m, &mu, &obs, &p).unwrap().0;
        }
        for (s, e) in starts.iter().zip(&mu) {
            if dist(*s, truth) > 0.3 && dist(*e, truth) > 0.1 {
                wrong += 1;
            }
        }
    }
    assert!(wrong >= 20, "{wrong} of the 48 runs ended in a wrong cell");
}

#[test]
fn global_inference_finds_the_global_optimum_in_one_batched_call_per_step() {
    let m = Counting {
        inner: model(),
        calls: AtomicUsize::new(0),
        rows: AtomicUsize::new(0),
    };
    let cfg = GlobalConfig {
        hypotheses: 16,
        ..GlobalConfig::default()
    };
    for seed in 0..3 {
        for truth in TRUTHS {
            let obs = tensor(&m.inner.image(truth));
            let cfg = GlobalConfig { seed, ..cfg };
            let (c0, r0) = (
                m.calls.load(Ordering::Relaxed),
                m.rows.load(Ordering::Relaxed),
            );
            let steps = 20;
            let mh = localize(&m, &obs, &cfg, steps).unwrap();
            let best = mh.best_belief();
            assert!(
                dist(best, truth) < 1e-4,
                "seed {seed} truth {truth:?}: {best:?}"
            );
            // At most 1 + steps calls on (a subset of) the K batch plus one
            // per resampling: batched, never one call per hypothesis.
            let calls = m.calls.load(Ordering::Relaxed) - c0;
            let rows = m.rows.load(Ordering::Relaxed) - r0;
            let resamplings = steps / cfg.resample.every;
            assert!(calls <= 1 + steps + resamplings, "{calls}");
            assert!(rows <= (1 + steps) * 16 + resamplings * 16, "{rows}");
        }
    }
}

#[test]
fn pruning_and_resampling_are_deterministic_with_a_seed() {
    let m = model();
    let obs = tensor(&m.image([0.62, 0.41]));
    let cfg = GlobalConfig {
        hypotheses: 16,
        seed: 7,
        ..GlobalConfig::default()
    };
    let run = |cfg: &GlobalConfig| {
        let mut mh = MultiHypothesis::new(&m, &obs, cfg, None).unwrap();
        let mut resampled = Vec::new();
        for _ in 0..12 {
            resampled.push(mh.step(&m, &obs).unwrap().resampled);
        }
        (mh.state().beliefs().to_vec(), resampled)
    };
    let (a, ra) = run(&cfg);
    let (b, rb) = run(&cfg);
    assert_eq!(a, b);
    assert_eq!(ra, rb);
    // Resampling happened (every 4 steps) and only then.
    for (i, r) in ra.iter().enumerate() {
        assert_eq!(r.is_empty(), (i + 1) % 4 != 0, "step {}: {r:?}", i + 1);
    }
    let (c, _) = run(&GlobalConfig { seed: 8, ..cfg });
    assert_ne!(a, c);

    // The cover: Halton points shifted mod 1, reproducible per seed.
    assert_eq!(radical_inverse(1, 2), 0.5);
    assert_eq!(radical_inverse(6, 2), 0.375);
    assert!((radical_inverse(5, 3) - 7.0 / 9.0).abs() < 1e-15);
    let p = Cover::new(3).take(64);
    assert_eq!(p, Cover::new(3).take(64));
    assert!(p.iter().flatten().all(|v| (0.0..1.0).contains(v)));
    // Low discrepancy: every cell of a 4x4 grid holds 2 to 6 of the 64
    // points (4 on average).
    let mut cells = [0usize; 16];
    for q in &p {
        cells[(q[0] * 4.0) as usize * 4 + (q[1] * 4.0) as usize] += 1;
    }
    assert!(cells.iter().all(|&c| (2..=6).contains(&c)), "{cells:?}");
    let mut cover = Cover::new(3);
    let first = cover.take(10);
    let next = cover.take(54);
    assert_eq!([first, next].concat(), p);
    assert_eq!(cover.taken(), 64);

    // Selection: the best is never replaced; duplicates of better ones and
    // the worst fraction are; non-finite ones always; ties by index.
    let beliefs = [
        [0.1, 0.1],
        [0.5, 0.5],
        [0.505, 0.5],
        [0.9, 0.9],
        [0.3, 0.7],
        [0.7, 0.3],
        [0.2, 0.2],
        [0.8, 0.2],
    ];
    let energy = [5.0, 1.0, 2.0, 9.0, f64::NAN, 3.0, 3.0, 4.0];
    let params = ResampleParams {
        every: 1,
        fraction: 0.25,
        merge_radius: 0.01,
    };
    // 2 duplicates 1, 4 is NaN; the worst two of the rest are 3 and 0.
    assert_eq!(
        select_for_resampling(&beliefs, &energy, &params),
        vec![0, 2, 3, 4]
    );
    let none = ResampleParams {
        fraction: 0.0,
        merge_radius: 0.0,
        ..params
    };
    assert_eq!(select_for_resampling(&beliefs, &energy, &none), vec![4]);
    assert!(
        ResampleParams {
            fraction: 1.0,
            ..params
        }
        .validate()
        .is_err()
    );
}
