//! Fast CPU kernels for the two networks, as candle custom ops.
//!
//! candle 0.11's CPU convolution kernels are direct loops (conv-transpose is
//! parallel only over output channels, weight gradients run as a conv whose
//! kernel is a whole activation map) and its max-pool backward is wrong. The
//! ops here lower every convolution to im2col/col2im plus one `gemm` call per
//! sample, fuse bias and ReLU into the output pass, skip gradients of inputs
//! that are not tracked, and parallelise over the batch on the current rayon
//! pool. The convolution weight gradients with long dot products run on
//! an AVX-512 `A B^T` kernel ([`gemm_abt`]) instead. The data-movement
//! kernels (im2col, col2im, epilogues) are compiled for AVX2 and chosen at
//! run time. Each op is checked against the stock candle op in the tests.
//!
//! The raw slice kernels ([`conv2d`], [`conv_transpose2d`]) are also used
//! directly by the decoder's inference paths, which need no autograd graph.

pub mod amx;
pub mod amx_conv;
pub mod bias_relu;
pub mod conv2d;
pub mod conv_transpose2d;
pub mod dropout;
pub mod gemm;
pub mod gemm_abt;
pub mod gemv;
pub mod heap_retention;
pub mod im2col;
pub mod kernel_isa;
pub mod layer_op;
pub mod linear;
pub mod maxpool;
pub mod mse;
pub mod sample_groups;

use candle_core::{CpuStorage, Layout, Storage, Tensor};

/// The contiguous f32 data of a CPU storage under `layout`, or an error.
pub(crate) fn cpu_slice<'a>(s: &'a CpuStorage, l: &Layout) -> candle_core::Result<&'a [f32]> {
    let data = match s {
        CpuStorage::F32(v) => v.as_slice(),
        _ => candle_core::bail!("aifnav ops: only f32 tensors are supported"),
    };
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&data[a..b]),
        None => candle_core::bail!("aifnav ops: input must be contiguous"),
    }
}

/// The contiguous f32 data of a storage under `layout`, or an error.
pub(crate) fn storage_slice<'a>(s: &'a Storage, l: &Layout) -> candle_core::Result<&'a [f32]> {
    match s {
        Storage::Cpu(s) => cpu_slice(s, l),
        _ => candle_core::bail!("aifnav ops: only CPU tensors are supported"),
    }
}

/// Runs `f` on the contiguous f32 data of a CPU tensor (copying only when
/// the tensor is not contiguous).
pub fn with_slice<R>(t: &Tensor, f: impl FnOnce(&[f32]) -> R) -> candle_core::Result<R> {
    let t = t.contiguous()?;
    let (st, l) = t.storage_and_layout();
    match &*st {
        Storage::Cpu(s) => Ok(f(cpu_slice(s, l)?)),
        _ => candle_core::bail!("aifnav ops: only CPU tensors are supported"),
    }
}

/// Copies a CPU tensor's data out as a `Vec<f32>` in row-major order.
pub fn to_vec(t: &Tensor) -> candle_core::Result<Vec<f32>> {
    with_slice(t, <[f32]>::to_vec)
}

/// Whether the kernels compiled for AVX2 and FMA may run: the CPU has them
/// and `AIFNAV_KERNELS` does not ask for less ([`kernel_isa`]).
#[cfg(target_arch = "x86_64")]
pub fn has_avx2_fma() -> bool {
    kernel_isa::allowed() >= kernel_isa::KernelIsa::Avx2
}

/// Whether the kernels compiled for AVX-512F/BW may run (as [`has_avx2_fma`]).
#[cfg(target_arch = "x86_64")]
pub fn has_avx512() -> bool {
    kernel_isa::allowed() >= kernel_isa::KernelIsa::Avx512
}

/// Number of threads of the current rayon pool (what the kernels may use).
pub(crate) fn threads() -> usize {
    rayon::current_num_threads().max(1)
}

/// Samples per parallel chunk so that `batch` spreads over the pool.
pub(crate) fn chunk_len(batch: usize) -> usize {
    batch.div_ceil(threads()).max(1)
}

#[cfg(test)]
pub(crate) mod tests_util {
    use candle_core::{Device, Tensor};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// `len` uniform values in [-1, 1) from a fixed seed.
    pub fn rand_vec(len: usize, seed: u64) -> Vec<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..len).map(|_| rng.random_range(-1.0..1.0)).collect()
    }

    /// A tensor of uniform values in [-1, 1) from a fixed seed.
    pub fn rand_tensor(dims: &[usize], seed: u64) -> Tensor {
        let v = rand_vec(dims.iter().product(), seed);
        Tensor::from_vec(v, dims, &Device::Cpu).unwrap()
    }

    /// Asserts `max |a - b| <= tol * max(1, max |b|)`.
    pub fn assert_close(a: &Tensor, b: &Tensor, tol: f32, what: &str) {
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
}

thread_local! {
    static SCRATCH: std::cell::RefCell<(Vec<f32>, Vec<f32>)> =
        const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
}

/// Runs `f` with two per-thread scratch buffers of at least `a` and `b`
/// elements (contents unspecified). Reusing them avoids a fresh allocation,
/// page faults and zeroing of the im2col buffers in every call.
pub(crate) fn with_scratch<R>(
    a: usize,
    b: usize,
    f: impl FnOnce(&mut [f32], &mut [f32]) -> R,
) -> R {
    SCRATCH.with(|s| {
        // A nested call on the same thread (not done by these kernels) gets
        // fresh buffers instead of a borrow panic.
        match s.try_borrow_mut() {
            Ok(mut guard) => {
                let (x, y) = &mut *guard;
                if x.len() < a {
                    x.resize(a, 0.0);
                }
                if y.len() < b {
                    y.resize(b, 0.0);
                }
                f(&mut x[..a], &mut y[..b])
            }
            Err(_) => f(&mut vec![0.0; a], &mut vec![0.0; b]),
        }
    })
}
