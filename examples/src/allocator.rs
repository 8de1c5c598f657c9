//! The allocator setting of the `spindrift` process (glibc only; libc stays out of the
//! library).

/// Lets glibc's allocator give large buffers back as soon as they are freed: a fixed mmap
/// threshold of 128 KiB (glibc raises it on every free of a large block, up to 32 MiB, after
/// which the FLIP step's per-substep buffers stay in the heap and the peak RSS of the dam
/// break with whitewater grows from 96 to 109 MB). A no-op on other C libraries. Call it
/// before any other thread starts.
pub fn return_large_buffers() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets an allocator parameter; it is called before other threads
    // exist, as glibc asks.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 128 << 10);
    }
}
