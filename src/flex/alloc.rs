//! Allocator tuning for the CPU backend.
//!
//! Every tensor op of a full-batch step allocates a fresh buffer of about half a megabyte.
//! glibc's malloc serves those with `mmap` and returns them with `munmap`, so each op pays for
//! page faults on memory it just gave back. Raising glibc's mmap and trim thresholds keeps that
//! memory in the heap: the 50 value steps of a Hopper-sized update drop from about 176 ms to
//! about 147 ms (`cargo bench --bench vpg_update`). The `critic` binary calls this at start;
//! programs that embed critic may call it too.

/// Keeps large allocations in glibc's heap (a no-op elsewhere). Safe to call more than once.
pub fn keep_large_allocations_in_heap() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        const M_TRIM_THRESHOLD: libc::c_int = -1;
        const M_MMAP_THRESHOLD: libc::c_int = -3;
        // SAFETY: mallopt only changes malloc's tuning parameters.
        unsafe {
            libc::mallopt(M_MMAP_THRESHOLD, 64 << 20);
            libc::mallopt(M_TRIM_THRESHOLD, 256 << 20);
        }
    }
}
