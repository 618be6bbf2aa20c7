//! `aifnav bench roofline --stages`: the training step's layers one by one
//! (forward, then the backward with its weight and input gradients), each
//! against the same limits as the whole rows, to show which layer's
//! kernel is furthest from its bound.

use aifnav_nn::layer_cost;
use aifnav_nn::layers::Layer;
use aifnav_nn::ops::layer_op::Need;
use candle_core::Tensor;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::bench_models::uniform;
use super::bench_timing::time_ms;
use super::roofline_row::{Limits, Row};

/// One row per layer and direction of `net` on `batch` samples, on
/// seeded uniform inputs (the kernels' cost does not depend on the values
/// but through the ReLU masks), the weights `params` (`weight, bias` per
/// layer, in order).
pub(super) fn stage_rows(
    net: &str,
    layers: &[Layer],
    params: &[Tensor],
    batch: usize,
    iters: usize,
    limits: &Limits,
) -> anyhow::Result<Vec<Row>> {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut rows = Vec::new();
    for (i, l) in layers.iter().enumerate() {
        let w = params[2 * i].flatten_all()?.to_vec1::<f32>()?;
        let b = params[2 * i + 1].flatten_all()?.to_vec1::<f32>()?;
        let x = uniform(&mut rng, &[batch * l.in_len()])?.to_vec1::<f32>()?;
        let g = uniform(&mut rng, &[batch * l.out_len()])?.to_vec1::<f32>()?;
        let t = time_ms(iters, || {
            std::hint::black_box(l.forward_raw(batch, &x, &w, Some(&b), l.relu));
            Ok(())
        })?;
        let n = batch as u64;
        rows.push(limits.row(
            &format!("{net} {} forward, batch {batch}", l.name),
            layer_cost::forward(std::slice::from_ref(l), n),
            true,
            t.wall,
            t.cpu,
        ));
        let res = l.forward_raw(batch, &x, &w, Some(&b), l.relu);
        let need = Need {
            x: i > 0,
            w: true,
            b: true,
        };
        let t = time_ms(iters, || {
            std::hint::black_box(l.backward_raw(batch, &x, &w, &res, &g, need));
            Ok(())
        })?;
        rows.push(limits.row(
            &format!("{net} {} backward, batch {batch}", l.name),
            layer_cost::backward(l, n, i > 0),
            true,
            t.wall,
            t.cpu,
        ));
    }
    Ok(rows)
}
