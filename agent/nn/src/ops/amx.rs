//! Matrix products on Intel AMX: bf16 tiles, f32 accumulation.
//!
//! One `tdpbf16ps` multiplies a 16x32 bf16 tile by a 32x16 one into a
//! 16x16 f32 tile (16,384 flops), about eight times what AVX-512 FMAs do in
//! the same cycles. The operands are rounded to bf16 (8 significant bits,
//! round to nearest even) and the products summed in f32, so a product has
//! a relative error of ~2^-8 per operand where the f32 GEMM has ~2^-24: the
//! decoder uses it only where that is measured not to matter (the Jacobian's
//! tangent columns, see `Decoder::jacobian`).
//!
//! Rust's AMX intrinsics are unstable, so the few instructions are inline
//! assembly. Linux hands out the 8 KiB tile state only on request
//! (`arch_prctl(ARCH_REQ_XCOMP_PERM)`), which [`available`] makes once per
//! process; without AMX (or on another OS) it answers `false` and callers
//! keep their f32 path.

use std::marker::PhantomData;
use std::sync::OnceLock;

use super::gemm::MatRef;

/// Tile geometry: 16 rows of 64 bytes (32 bf16 or 16 f32).
const ROWS: usize = 16;
/// bf16 elements of one tile row, i.e. the inner-dimension block.
const KB: usize = 32;
/// Output block of one kernel call: 2x2 tiles.
const BLOCK: usize = 2 * ROWS;

/// One 64-byte tile row (cache-line aligned).
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Line([u16; KB]);

const ZERO_LINE: Line = Line([0; KB]);

/// Whether AMX bf16 can be used by this process (asked once: CPU support
/// and the kernel's permission for the tile state).
pub fn available() -> bool {
    static AVAILABLE: OnceLock<bool> = OnceLock::new();
    *AVAILABLE.get_or_init(request_tiles)
}

#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
fn request_tiles() -> bool {
    use std::arch::x86_64::__cpuid_count;
    // CPUID.(7,0):EDX bit 22 = AMX-BF16, bit 24 = AMX-TILE.
    let edx = __cpuid_count(7, 0).edx;
    if edx & (1 << 22) == 0 || edx & (1 << 24) == 0 {
        return false;
    }
    const ARCH_REQ_XCOMP_PERM: libc::c_long = 0x1023;
    const XFEATURE_XTILEDATA: libc::c_long = 18;
    // SAFETY: a plain system call with integer arguments; it only changes
    // which XSAVE features this process may use.
    let rc = unsafe {
        libc::syscall(
            libc::SYS_arch_prctl,
            ARCH_REQ_XCOMP_PERM,
            XFEATURE_XTILEDATA,
        )
    };
    rc == 0
}

#[cfg(not(all(target_arch = "x86_64", target_os = "linux")))]
fn request_tiles() -> bool {
    false
}

/// Rounds to bf16, nearest even (inputs here are finite activations and
/// weights; a NaN stays a NaN or becomes an infinity, never a number).
#[inline(always)]
pub(crate) fn bf16(x: f32) -> u16 {
    let b = x.to_bits();
    (b.wrapping_add(0x7fff + ((b >> 16) & 1)) >> 16) as u16
}

/// `x` rounded to bf16 and back: the value a tile product sees.
#[inline(always)]
pub(crate) fn round_bf16(x: f32) -> f32 {
    f32::from_bits((bf16(x) as u32) << 16)
}

fn tiles(len: usize, per: usize) -> usize {
    len.div_ceil(per)
}

/// The left operand `a (m x k)` in tiles: for each block of 16 rows and 32
/// columns, 16 lines of 32 bf16. Rows are padded to a multiple of 32 and
/// columns to a multiple of 32 with zeros.
#[derive(Clone, Default)]
pub struct PackedA {
    lines: Vec<Line>,
    m: usize,
    k: usize,
}

impl PackedA {
    /// Packs `a (m x k)`.
    pub fn pack(a: MatRef<'_>, m: usize, k: usize) -> Self {
        let mut p = Self::default();
        p.repack(a, m, k);
        p
    }

    /// Packs `a (m x k)` into this buffer (reusing its allocation).
    pub fn repack(&mut self, a: MatRef<'_>, m: usize, k: usize) {
        a.check(m, k);
        let (mt, kt) = (tiles(m, BLOCK) * 2, tiles(k, KB));
        self.lines.clear();
        self.lines.resize(mt * kt * ROWS, ZERO_LINE);
        (self.m, self.k) = (m, k);
        for r in 0..m {
            let (rt, rr) = (r / ROWS, r % ROWS);
            for kb in 0..kt {
                let line = &mut self.lines[(rt * kt + kb) * ROWS + rr].0;
                let k0 = kb * KB;
                for (c, v) in line.iter_mut().enumerate().take(k.saturating_sub(k0)) {
                    *v = bf16(a.data[r * a.rs + (k0 + c) * a.cs]);
                }
            }
        }
    }

    fn kt(&self) -> usize {
        tiles(self.k, KB)
    }

    /// Rows and inner dimension `(m, k)` of the packed matrix.
    pub fn dims(&self) -> (usize, usize) {
        (self.m, self.k)
    }

    /// The first line of row tile `rt` (of 16 rows), for the convolutions,
    /// which step through its `ceil(k / 32)` inner blocks from there.
    pub(crate) fn row_tile(&self, rt: usize) -> *const u8 {
        self.lines[rt * self.kt() * ROWS..].as_ptr().cast()
    }
}

/// The right operand `b (k x n)` in tiles, pairs of rows interleaved (the
/// layout `tdpbf16ps` reads; a transposed operand is transposed first): for
/// each block of 32 rows and 16 columns, 16
/// lines holding `b[2p][j], b[2p+1][j]` for the 16 columns `j`. Padded with
/// zeros to multiples of 32 in both directions.
#[derive(Clone, Default)]
pub struct PackedB {
    lines: Vec<Line>,
    n: usize,
    k: usize,
}

impl PackedB {
    /// Packs `b (k x n)`, row-major f32 with row stride `ld`.
    pub fn pack_rows(b: &[f32], k: usize, n: usize, ld: usize) -> Self {
        let mut p = Self::default();
        p.repack_rows(b, k, n, ld);
        p
    }

    /// Packs `b (k x n)`, row-major f32 with row stride `ld`, into this
    /// buffer (reusing its allocation).
    pub fn repack_rows(&mut self, b: &[f32], k: usize, n: usize, ld: usize) {
        MatRef {
            data: b,
            rs: ld,
            cs: 1,
        }
        .check(k, n);
        let (nt, kt) = (tiles(n, BLOCK) * 2, tiles(k, KB));
        self.lines.clear();
        self.lines.resize(nt * kt * ROWS, ZERO_LINE);
        (self.n, self.k) = (n, k);
        for kk in (0..k).step_by(2) {
            let (kb, p) = (kk / KB, (kk % KB) / 2);
            let r0 = &b[kk * ld..kk * ld + n];
            let r1 = (kk + 1 < k).then(|| &b[(kk + 1) * ld..(kk + 1) * ld + n]);
            for ct in 0..tiles(n, ROWS) {
                let line = &mut self.lines[(ct * kt + kb) * ROWS + p].0;
                let j0 = ct * ROWS;
                let w = (n - j0).min(ROWS);
                for cj in 0..w {
                    line[2 * cj] = bf16(r0[j0 + cj]);
                    line[2 * cj + 1] = r1.map_or(0, |r| bf16(r[j0 + cj]));
                }
            }
        }
    }
}

/// The tile configuration (palette 1: eight tiles of 16 x 64 bytes) is
/// loaded for the life of a session on the current thread and released on
/// drop, so no tile state outlives one product. Not `Send`: tile state
/// belongs to a thread.
pub(crate) struct TileSession(PhantomData<*const ()>);

#[repr(C, align(64))]
struct TileConfig([u8; 64]);

impl TileSession {
    /// # Safety
    /// [`available`] must have returned `true`.
    pub(crate) unsafe fn start() -> Self {
        let mut cfg = TileConfig([0; 64]);
        cfg.0[0] = 1;
        for t in 0..8 {
            cfg.0[16 + 2 * t] = 64;
            cfg.0[48 + t] = ROWS as u8;
        }
        // SAFETY: AMX is enabled for this process (the caller's contract);
        // the config is a valid palette-1 layout in readable memory.
        #[cfg(target_arch = "x86_64")]
        unsafe {
            std::arch::asm!("ldtilecfg [{cfg}]", cfg = in(reg) cfg.0.as_ptr(), options(nostack));
        }
        Self(PhantomData)
    }

    /// Zeroes the four accumulator tiles (a 32 x 32 f32 block).
    pub(crate) fn zero(&self) {
        // SAFETY: tiles 0-3 are configured by `start`; no memory is touched.
        #[cfg(target_arch = "x86_64")]
        unsafe {
            std::arch::asm!(
                "tilezero tmm0",
                "tilezero tmm1",
                "tilezero tmm2",
                "tilezero tmm3",
                options(nostack, nomem)
            );
        }
        #[cfg(not(target_arch = "x86_64"))]
        unreachable!("AMX tiles exist only on x86-64");
    }

    /// Adds `count` steps of `[a0; a1] x [b0 b1]` to the accumulators: tiles
    /// of a are 16 lines of 64 bytes, those of b 16 rows `b_stride` bytes
    /// apart; after each step the a pointers move by 1024 bytes and the b
    /// pointers by `b_step` bytes.
    ///
    /// # Safety
    /// Every tile read (`count` steps of both pointers of each operand)
    /// must lie in readable memory.
    #[allow(clippy::too_many_arguments)]
    pub(crate) unsafe fn accumulate(
        &self,
        a0: *const u8,
        a1: *const u8,
        b0: *const u8,
        b1: *const u8,
        b_stride: usize,
        b_step: usize,
        count: usize,
    ) {
        if count == 0 {
            return;
        }
        // SAFETY: the caller's contract; tiles 0-3 accumulate, 4-5 hold a,
        // 6-7 hold b, all configured by `start`.
        #[cfg(target_arch = "x86_64")]
        unsafe {
            std::arch::asm!(
                "2:",
                "tileloadd tmm4, [{a0} + {sa}*1]",
                "tileloadd tmm6, [{b0} + {sb}*1]",
                "tdpbf16ps tmm0, tmm4, tmm6",
                "tileloadd tmm7, [{b1} + {sb}*1]",
                "tdpbf16ps tmm1, tmm4, tmm7",
                "tileloadd tmm5, [{a1} + {sa}*1]",
                "tdpbf16ps tmm2, tmm5, tmm6",
                "tdpbf16ps tmm3, tmm5, tmm7",
                "add {a0}, 1024",
                "add {a1}, 1024",
                "add {b0}, {step}",
                "add {b1}, {step}",
                "dec {n}",
                "jnz 2b",
                a0 = inout(reg) a0 => _,
                a1 = inout(reg) a1 => _,
                b0 = inout(reg) b0 => _,
                b1 = inout(reg) b1 => _,
                n = inout(reg) count => _,
                sa = in(reg) 64usize,
                sb = in(reg) b_stride,
                step = in(reg) b_step,
                options(nostack, readonly),
            );
        }
        #[cfg(not(target_arch = "x86_64"))]
        unreachable!("AMX tiles exist only on x86-64");
    }

    /// [`Self::accumulate`] for a single row tile of a (16 rows): only
    /// accumulators 0 and 1.
    ///
    /// # Safety
    /// As for [`Self::accumulate`].
    pub(crate) unsafe fn accumulate_half(
        &self,
        a0: *const u8,
        b0: *const u8,
        b1: *const u8,
        b_stride: usize,
        b_step: usize,
        count: usize,
    ) {
        if count == 0 {
            return;
        }
        // SAFETY: the caller's contract; tiles as in `accumulate`.
        #[cfg(target_arch = "x86_64")]
        unsafe {
            std::arch::asm!(
                "2:",
                "tileloadd tmm4, [{a0} + {sa}*1]",
                "tileloadd tmm6, [{b0} + {sb}*1]",
                "tdpbf16ps tmm0, tmm4, tmm6",
                "tileloadd tmm7, [{b1} + {sb}*1]",
                "tdpbf16ps tmm1, tmm4, tmm7",
                "add {a0}, 1024",
                "add {b0}, {step}",
                "add {b1}, {step}",
                "dec {n}",
                "jnz 2b",
                a0 = inout(reg) a0 => _,
                b0 = inout(reg) b0 => _,
                b1 = inout(reg) b1 => _,
                n = inout(reg) count => _,
                sa = in(reg) 64usize,
                sb = in(reg) b_stride,
                step = in(reg) b_step,
                options(nostack, readonly),
            );
        }
        #[cfg(not(target_arch = "x86_64"))]
        unreachable!("AMX tiles exist only on x86-64");
    }

    /// Stores accumulators 0 and 1 as a 16 x 32 f32 block at `c`, rows
    /// `ldc` floats apart.
    ///
    /// # Safety
    /// `c` must be valid for writing 16 rows of 32 floats, `ldc` apart.
    pub(crate) unsafe fn store_half(&self, c: *mut f32, ldc: usize) {
        // SAFETY: the caller's contract.
        #[cfg(target_arch = "x86_64")]
        unsafe {
            std::arch::asm!(
                "tilestored [{c0} + {sc}*1], tmm0",
                "tilestored [{c1} + {sc}*1], tmm1",
                sc = in(reg) ldc * 4,
                c0 = in(reg) c,
                c1 = in(reg) c.add(ROWS),
                options(nostack),
            );
        }
        #[cfg(not(target_arch = "x86_64"))]
        unreachable!("AMX tiles exist only on x86-64");
    }

    /// Stores the accumulators as a 32 x 32 f32 block at `c`, rows `ldc`
    /// floats apart.
    ///
    /// # Safety
    /// `c` must be valid for writing 32 rows of 32 floats, `ldc` apart.
    pub(crate) unsafe fn store(&self, c: *mut f32, ldc: usize) {
        // SAFETY: the caller's contract.
        #[cfg(target_arch = "x86_64")]
        unsafe {
            std::arch::asm!(
                "tilestored [{c0} + {sc}*1], tmm0",
                "tilestored [{c1} + {sc}*1], tmm1",
                "tilestored [{c2} + {sc}*1], tmm2",
                "tilestored [{c3} + {sc}*1], tmm3",
                sc = in(reg) ldc * 4,
                c0 = in(reg) c,
                c1 = in(reg) c.add(ROWS),
                c2 = in(reg) c.add(ROWS * ldc),
                c3 = in(reg) c.add(ROWS * ldc + ROWS),
                options(nostack),
            );
        }
        #[cfg(not(target_arch = "x86_64"))]
        unreachable!("AMX tiles exist only on x86-64");
    }
}

impl Drop for TileSession {
    fn drop(&mut self) {
        // SAFETY: a session exists only after a successful `ldtilecfg`.
        #[cfg(target_arch = "x86_64")]
        unsafe {
            std::arch::asm!("tilerelease", options(nostack, nomem))
        };
    }
}

/// `dst (m x n, row stride ldd) = a (m x k) * b (k x n)` on AMX, with `a`
/// and `b` packed for the same `k`. Panics if AMX is not [`available`] or
/// the shapes disagree (callers check both).
pub fn matmul(dst: &mut [f32], ldd: usize, a: &PackedA, b: &PackedB) {
    assert!(available(), "AMX matmul called without AMX");
    assert_eq!(a.k, b.k, "AMX operands of different inner dimensions");
    let (m, n) = (a.m, b.n);
    if m == 0 || n == 0 {
        return;
    }
    assert!(
        ldd >= n && dst.len() >= (m - 1) * ldd + n,
        "AMX destination too small"
    );
    let kt = a.kt();
    if kt == 0 {
        for r in 0..m {
            dst[r * ldd..r * ldd + n].fill(0.0);
        }
        return;
    }
    let tile = kt * ROWS;
    let mut scratch = [0.0f32; BLOCK * BLOCK];
    // SAFETY: `available` returned true above.
    let session = unsafe { TileSession::start() };
    // Column blocks outside: one block of b (2 x kt tiles) stays in L1
    // while every row block of a streams past it.
    for cb in 0..tiles(n, BLOCK) {
        let b0 = b.lines[2 * cb * tile..].as_ptr();
        let b1 = b.lines[(2 * cb + 1) * tile..].as_ptr();
        for rb in 0..tiles(m, BLOCK) {
            let a0 = a.lines[2 * rb * tile..].as_ptr();
            let a1 = a.lines[(2 * rb + 1) * tile..].as_ptr();
            let (r0, c0) = (rb * BLOCK, cb * BLOCK);
            let full = r0 + BLOCK <= m && c0 + BLOCK <= n;
            // SAFETY: both packings pad to whole 2x2 blocks of `kt` tiles,
            // so every pointer has `tile` lines; a full block lies inside
            // `dst` (checked above), a partial one goes to the scratch.
            unsafe {
                session.zero();
                session.accumulate(a0.cast(), a1.cast(), b0.cast(), b1.cast(), 64, 1024, kt);
                if full {
                    session.store(dst.as_mut_ptr().add(r0 * ldd + c0), ldd);
                } else {
                    session.store(scratch.as_mut_ptr(), BLOCK);
                }
            }
            if !full {
                for r in 0..BLOCK.min(m - r0) {
                    let w = BLOCK.min(n - c0);
                    dst[(r0 + r) * ldd + c0..][..w].copy_from_slice(&scratch[r * BLOCK..][..w]);
                }
            }
        }
    }
    drop(session);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::tests_util::rand_vec;

    fn round(x: f32) -> f64 {
        round_bf16(x) as f64
    }

    #[test]
    fn rounds_to_nearest_even() {
        assert_eq!(bf16(1.0), 0x3f80);
        // 1 + 2^-8 is halfway between 1 and 1 + 2^-7: ties go to even (1).
        assert_eq!(bf16(1.0 + 1.0 / 256.0), 0x3f80);
        assert_eq!(bf16(1.0 + 3.0 / 256.0), 0x3f82);
        assert_eq!(bf16(-2.5), 0xc020);
    }

    #[test]
    fn matches_an_f64_product_of_the_rounded_operands() {
        if !available() {
            eprintln!("no AMX on this machine: the tile kernel is not exercised");
            return;
        }
        // Shapes with ragged edges in every dimension, both packings of b,
        // a transposed a, and a destination with a wider row stride.
        for &(m, n, k) in &[
            (1, 1, 1),
            (16, 16, 32),
            (33, 47, 70),
            (64, 100, 576),
            (48, 1600, 16),
        ] {
            let a = rand_vec(m * k, 1);
            let b = rand_vec(k * n, 2);
            let at = super::super::linear::transpose(&a, m, k);
            let pa = PackedA::pack(MatRef::rows_t(&at, m), m, k);
            let pb = PackedB::pack_rows(&b, k, n, n);
            let ldd = n + 3;
            let mut dst = vec![f32::NAN; m * ldd];
            matmul(&mut dst, ldd, &pa, &pb);
            for r in 0..m {
                for j in 0..n {
                    let want: f64 = (0..k)
                        .map(|i| round(a[r * k + i]) * round(b[i * n + j]))
                        .sum();
                    let got = dst[r * ldd + j] as f64;
                    assert!(
                        (got - want).abs() <= 1e-5 * (k as f64).sqrt(),
                        "({m},{n},{k}) at ({r},{j}): {got} vs {want}"
                    );
                }
                assert!(
                    dst[r * ldd + n..r * ldd + ldd].iter().all(|v| v.is_nan()),
                    "wrote past the row"
                );
            }
        }
    }
}
