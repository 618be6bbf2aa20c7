//! Per-thread rasteriser buffers, shared by every renderer on the thread.
//!
//! A `VectorEnv` holds many envs, each with its own renderer. With one
//! [`Raster`] (~200 KB at 80x80) per renderer, 16 envs stepped by one thread
//! cycle 3.3 MB of buffers through a 2 MB L2 cache every batch. The buffers
//! carry nothing from one frame to the next that another renderer could not
//! use (their flags describe the buffers themselves: which rows are clear,
//! whether the colour planes are zero; vertex stamps only ever grow), so the
//! renderers running on a thread share one set per frame size.

use std::cell::RefCell;

use super::raster::Raster;

thread_local! {
    static POOL: RefCell<Vec<Raster>> = const { RefCell::new(Vec::new()) };
}

/// Runs `f` with this thread's buffers for `w x h` frames and meshes of up
/// to `max_verts` vertices (created on first use).
pub fn with_raster<R>(w: usize, h: usize, max_verts: usize, f: impl FnOnce(&mut Raster) -> R) -> R {
    POOL.with(|pool| match pool.try_borrow_mut() {
        Ok(mut pool) => {
            let i = match pool.iter().position(|r| r.size() == [w, h]) {
                Some(i) => i,
                None => {
                    pool.push(Raster::new(w, h, max_verts));
                    pool.len() - 1
                }
            };
            let raster = &mut pool[i];
            raster.reserve_verts(max_verts);
            f(raster)
        }
        // A nested render on the same thread (none of the renderers does
        // this) gets buffers of its own.
        Err(_) => f(&mut Raster::new(w, h, max_verts)),
    })
}
