//! The LM state counts the decoder rows it spends: every belief at the
//! start, then only the hypotheses that still move; a converged batch costs
//! nothing more, and [`refine`] reaches the known optimum of a linear model.

use aifnav_agent::gauss_newton::{LmParams, LmState, refine};
use aifnav_testkit::analytic::LinearImageModel;
use candle_core::{Device, Tensor};

const SHAPE: [usize; 3] = [3, 10, 10];

#[test]
fn rows_are_counted_and_converged_hypotheses_cost_none() {
    let m = LinearImageModel::random(SHAPE, 5);
    let truth = [0.62, 0.27];
    let v: Vec<f32> = m.image(truth).iter().map(|&x| x as f32).collect();
    let obs = Tensor::from_vec(v, (1, SHAPE[0], SHAPE[1], SHAPE[2]), &Device::Cpu).unwrap();
    let p = LmParams::default();
    // One belief already at the optimum (no step worth trying), two away.
    let start = [truth, [0.5, 0.5], [0.7, 0.2]];
    let mut lm = LmState::new(&m, &start, &obs, &p).unwrap();
    assert_eq!(lm.decoder_rows(), 3);
    lm.step(&m, &p).unwrap();
    assert_eq!(lm.decoder_rows(), 3 + 2);
    for _ in 0..30 {
        lm.step(&m, &p).unwrap();
    }
    let spent = lm.decoder_rows();
    for b in lm.beliefs() {
        assert!((b[0] - truth[0]).hypot(b[1] - truth[1]) < 1e-4, "{b:?}");
    }
    lm.step(&m, &p).unwrap();
    assert_eq!(lm.decoder_rows(), spent, "a converged batch costs no row");

    let (at_start, refined) = refine(&m, &start[1..], &obs, &p, 30).unwrap();
    assert_eq!(at_start.len(), 2);
    assert!(at_start.iter().all(|l| l.sq_error > 1e-6));
    for b in refined.beliefs() {
        assert!((b[0] - truth[0]).hypot(b[1] - truth[1]) < 1e-4, "{b:?}");
    }
}
