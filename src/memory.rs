//! Allocator tuning for the training loops.
//!
//! A training step allocates and frees tensors of tens of megabytes (hash tables and their
//! gradients, per-pixel buffers). glibc serves every block above its mmap threshold (128 KiB
//! at first, raised adaptively only up to what it has seen freed) with a fresh `mmap`, and
//! returns it with `munmap`: each step then pays page faults and zeroing for memory it just gave
//! back. Raising the threshold to glibc's cap (32 MiB on 64-bit) and the trim threshold keeps
//! those blocks in the heap for reuse. Measured on the quiet 2-core machine, two runs each: the
//! NeRF step (`benches/nerf_step.rs`, fast preset) 0.41 → 0.35 s at 2048 rays and 0.88 → 0.66 s
//! at 4096; the splat step at 100k splats (`benches/gs_step.rs`) 173 → 145 ms at 320×240 and
//! 234 → 216–223 ms at 504×378. Other platforms' allocators are left alone.

/// Applies the tuning; call once at start-up, before the big allocations.
pub fn keep_large_buffers() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only changes allocator parameters; it is called before other threads
        // start and with values glibc documents as valid (the mmap threshold at its 64-bit cap).
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
            libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
        }
    }
}
