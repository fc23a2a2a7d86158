//! Software prefetch of the memory a step is about to touch.
//!
//! A batched step visits many worlds in turn, and the ~100 small heap blocks of one world
//! do not stay in cache between its steps. Announcing the next world's blocks while the
//! current one steps turns a chain of cache misses into fetches that overlap with work.
//! A prefetch is a hint only: it never faults and changes no value, so a block left out
//! of a list costs speed, never correctness.

/// Hint that the bytes `[p, p + len)` will be read soon.
#[inline(always)]
pub fn bytes(p: *const u8, len: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use core::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        const LINE: usize = 64;
        let start = (p as usize) & !(LINE - 1);
        let end = p as usize + len;
        let mut a = start;
        while a < end {
            // SAFETY: a prefetch is a hint; it reads nothing architecturally and never
            // faults, whatever the address (SSE is part of the x86-64 baseline).
            unsafe { _mm_prefetch::<_MM_HINT_T0>(a as *const i8) };
            a += LINE;
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (p, len);
}

/// Hint that a slice's elements will be read soon.
#[inline(always)]
pub fn slice<T>(s: &[T]) {
    bytes(s.as_ptr().cast(), std::mem::size_of_val(s));
}

/// Hint that a value's own bytes (not what it points to) will be read soon.
#[inline(always)]
pub fn value<T>(v: &T) {
    bytes((v as *const T).cast(), std::mem::size_of::<T>());
}
