//! The binary's allocator: the system one, with large blocks advised as transparent huge
//! pages.
//!
//! A scan's chunk holds about 100 MB of fresh buffers (configurations, coefficients,
//! metrics, the grid files' columns), and the figures' views tens of MB more. The kernel
//! maps them on first touch, one fault per 4 KiB page. On the virtual machines this project
//! runs on, a fault costs about 3 µs, and the Mini scan took about 95,000 of them: about
//! 0.25 s of CPU, as much as all of its figures. Where the kernel's transparent huge pages
//! are set to `madvise` (Debian's default), a block of [`ADVISED_BYTES`] or more is advised
//! (`madvise(MADV_HUGEPAGE)`) over the 2 MiB pages it spans, so that one fault maps 2 MiB.
//! Smaller blocks, other systems and kernels with huge pages off are served as before.

use std::alloc::{GlobalAlloc, Layout, System};

/// Blocks of at least this many bytes are advised (at least one whole huge page inside).
pub const ADVISED_BYTES: usize = 4 << 20;

/// [`System`], advising large blocks as huge pages (Linux).
pub struct LargePages;

#[cfg(target_os = "linux")]
fn advise(p: *mut u8, len: usize) {
    const HUGE: usize = 2 << 20;
    if p.is_null() || len < ADVISED_BYTES {
        return;
    }
    let start = (p as usize).next_multiple_of(HUGE);
    let end = (p as usize + len) & !(HUGE - 1);
    if end > start {
        // SAFETY: the range lies inside the block just allocated; the advice changes how
        // its pages are backed, never their contents. A refusal (huge pages off) is harmless.
        unsafe { libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE) };
    }
}

#[cfg(not(target_os = "linux"))]
fn advise(_: *mut u8, _: usize) {}

// SAFETY: every call is passed to `System` unchanged; the advice does not touch the memory.
unsafe impl GlobalAlloc for LargePages {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        advise(p, layout.size());
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc_zeroed(layout) };
        advise(p, layout.size());
        p
    }

    unsafe fn dealloc(&self, p: *mut u8, layout: Layout) {
        unsafe { System.dealloc(p, layout) }
    }

    unsafe fn realloc(&self, p: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let q = unsafe { System.realloc(p, layout, new_size) };
        advise(q, new_size);
        q
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Blocks small and large, grown and zeroed, keep their contents.
    #[test]
    fn blocks_keep_their_contents() {
        let a = LargePages;
        for size in [16, ADVISED_BYTES - 1, ADVISED_BYTES, 3 * ADVISED_BYTES + 12345] {
            let layout = Layout::from_size_align(size, 16).unwrap();
            unsafe {
                let z = a.alloc_zeroed(layout);
                assert!(!z.is_null());
                assert!(std::slice::from_raw_parts(z, size).iter().all(|&b| b == 0));
                a.dealloc(z, layout);
                let p = a.alloc(layout);
                assert!(!p.is_null());
                for k in (0..size).step_by(4093) {
                    *p.add(k) = (k % 251) as u8;
                }
                let q = a.realloc(p, layout, 2 * size + ADVISED_BYTES);
                assert!(!q.is_null());
                for k in (0..size).step_by(4093) {
                    assert_eq!(*q.add(k), (k % 251) as u8);
                }
                a.dealloc(q, Layout::from_size_align(2 * size + ADVISED_BYTES, 16).unwrap());
            }
        }
    }
}
