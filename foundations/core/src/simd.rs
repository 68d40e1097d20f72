//! Run-time dispatch of the batch kernels (the point clouds' rates and rigid moves, RK4's
//! stage updates) between the portable code and an AVX2+FMA build of the same code.
//!
//! A kernel is written once, generic over its multiply-add ([`MulAdd`]: [`Unfused`], the
//! two roundings of `a · b + c`, or [`Fused`], one rounding), as a [`SimdKernel`]. A
//! [`SimdPath`] runs it: [`SimdPath::Portable`] compiles it for the build's target (the
//! x86-64 baseline: SSE2, two `f64` per instruction), [`SimdPath::Avx2`] and
//! [`SimdPath::Avx2Fma`] inside a function compiled with the x86-64-v3 features (AVX2 and
//! FMA: four `f64` or eight `f32` per instruction), where the compiler vectorizes the same
//! lane loops to 256-bit instructions. The CPU is asked once (the answer is cached), so one
//! binary serves every x86-64 machine; other targets, and builds without the standard
//! library, have the portable path only.
//!
//! What the paths compute:
//!
//! - [`SimdPath::Avx2`] performs the portable operations, in the same order, four or eight
//!   lanes at a time: its numbers are the portable ones, bit for bit;
//! - [`SimdPath::Avx2Fma`] (the default where the CPU has it) fuses the kernels'
//!   multiply-adds: each fused `a · b + c` is rounded once instead of twice, so its numbers
//!   agree with the portable ones to rounding, not bit for bit (each result within a few
//!   units in the last place, compounded over a period's sub-steps like any rounding).
//!
//! The path is chosen once per call of a whole-state kernel ([`SimdPath::for_len`]) and
//! handed to every piece of that call, pool threads included, so that all the pieces of
//! one result come from one path. States of fewer than [`SIMD_MIN_DIM`] components (a few
//! hundred points) always take the portable path: the small feature sets, and every
//! figure of the README, keep their numbers.
//!
//! The default is the best path the CPU offers; the environment variable `VISLINK_SIMD`
//! (`portable`, `avx2` or `avx2-fma`, read once) caps it for the process, and
//! [`with_path`] for the calling thread while a closure runs (benchmarks and tests compare
//! the paths in one process with it). A path the CPU lacks is never taken: the request
//! falls back to the best one below it.
//!
//! ```
//! use vislink_core::simd::{self, SimdPath};
//! let portable = simd::with_path(SimdPath::Portable, || SimdPath::for_len(1 << 20));
//! assert_eq!(portable, SimdPath::Portable);
//! // Small states are always portable.
//! assert_eq!(SimdPath::for_len(30), SimdPath::Portable);
//! assert!(SimdPath::for_len(1 << 20) <= SimdPath::best());
//! ```

use crate::Scalar;

/// The smallest state (components) that the SIMD paths serve: more than 960 components
/// (320 points), the size from which RK4 steps a separable state piece by piece.
pub const SIMD_MIN_DIM: usize = 961;

/// A multiply-add of the kernels: `a · b + c`, `a · b − c` and `c − a · b`, rounded twice
/// ([`Unfused`], the portable arithmetic) or once ([`Fused`]). The unfused forms are
/// exactly the expressions they name, so that a kernel written with them performs the
/// operations of the plain expression.
pub trait MulAdd: Copy + 'static {
    /// Whether the products are fused with the additions (one rounding).
    const FUSED: bool;

    /// `a · b + c`.
    fn mul_add<T: Scalar>(a: T, b: T, c: T) -> T;

    /// `a · b − c`.
    #[inline(always)]
    fn mul_sub<T: Scalar>(a: T, b: T, c: T) -> T {
        Self::mul_add(a, b, -c)
    }

    /// `c − a · b`.
    #[inline(always)]
    fn neg_mul_add<T: Scalar>(a: T, b: T, c: T) -> T {
        Self::mul_add(-a, b, c)
    }
}

/// The portable multiply-add: the product rounded, then the sum rounded.
#[derive(Debug, Clone, Copy)]
pub struct Unfused;

/// The fused multiply-add ([`Scalar::fused_mul_add`]): one rounding, one instruction under
/// the FMA feature.
#[derive(Debug, Clone, Copy)]
pub struct Fused;

impl MulAdd for Unfused {
    const FUSED: bool = false;

    #[inline(always)]
    fn mul_add<T: Scalar>(a: T, b: T, c: T) -> T {
        a * b + c
    }

    // The negations of the defaults are exact, but spelled out the expressions are the
    // plain ones, whatever the compiler does with a negated operand.
    #[inline(always)]
    fn mul_sub<T: Scalar>(a: T, b: T, c: T) -> T {
        a * b - c
    }

    #[inline(always)]
    fn neg_mul_add<T: Scalar>(a: T, b: T, c: T) -> T {
        c - a * b
    }
}

impl MulAdd for Fused {
    const FUSED: bool = true;

    #[inline(always)]
    fn mul_add<T: Scalar>(a: T, b: T, c: T) -> T {
        a.fused_mul_add(b, c)
    }
}

/// A kernel that a [`SimdPath`] runs: its body, generic over the multiply-add, must be
/// `#[inline(always)]` down to its lane loops, so that it is compiled inside the path's
/// function (with that function's instruction set).
pub trait SimdKernel {
    /// What the kernel returns.
    type Output;

    /// The kernel with multiply-add `M`.
    fn run<M: MulAdd>(self) -> Self::Output;
}

/// Which build of the batch kernels runs, in increasing order of capability.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum SimdPath {
    /// The build's target instructions (the x86-64 baseline: SSE2), unfused.
    Portable,
    /// AVX2 (four `f64` or eight `f32` lanes), unfused: the portable numbers, bit for bit.
    Avx2,
    /// AVX2 with fused multiply-adds: the portable numbers to rounding.
    Avx2Fma,
}

impl SimdPath {
    /// The best path this CPU runs (cached after the first call).
    pub fn best() -> SimdPath {
        if avx2_available() {
            SimdPath::Avx2Fma
        } else {
            SimdPath::Portable
        }
    }

    /// The path's name, as `VISLINK_SIMD` spells it: `portable`, `avx2` or `avx2-fma`.
    pub fn name(self) -> &'static str {
        match self {
            SimdPath::Portable => "portable",
            SimdPath::Avx2 => "avx2",
            SimdPath::Avx2Fma => "avx2-fma",
        }
    }

    /// The path named `name` (as [`SimdPath::name`] spells it), if any.
    pub fn from_name(name: &str) -> Option<SimdPath> {
        [SimdPath::Portable, SimdPath::Avx2, SimdPath::Avx2Fma]
            .into_iter()
            .find(|p| p.name() == name.trim())
    }

    /// The path the calling thread takes for a whole-state kernel on `dim` components:
    /// [`SimdPath::Portable`] below [`SIMD_MIN_DIM`], else the thread's [`with_path`] choice or
    /// the process's (`VISLINK_SIMD`, or the best the CPU has), never above
    /// [`SimdPath::best`].
    #[inline]
    pub fn for_len(dim: usize) -> SimdPath {
        if dim < SIMD_MIN_DIM {
            return SimdPath::Portable;
        }
        chosen().min(SimdPath::best())
    }

    /// Whether the path fuses multiply-adds (its numbers then agree with the portable
    /// ones to rounding, not bit for bit).
    pub fn fused(self) -> bool {
        self == SimdPath::Avx2Fma
    }

    /// Runs `kernel` on this path (on the portable path if the CPU lacks this one).
    #[inline(always)]
    pub fn run<K: SimdKernel>(self, kernel: K) -> K::Output {
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if self != SimdPath::Portable
            && let Some(v3) = pulp::x86::V3::try_new()
        {
            return if self == SimdPath::Avx2Fma {
                v3.vectorize(Run::<K, Fused>(kernel, core::marker::PhantomData))
            } else {
                v3.vectorize(Run::<K, Unfused>(kernel, core::marker::PhantomData))
            };
        }
        kernel.run::<Unfused>()
    }
}

/// A kernel and its multiply-add as a closure for pulp's `vectorize`, inlined into the
/// function compiled with the path's features.
#[cfg(all(feature = "std", target_arch = "x86_64"))]
struct Run<K, M>(K, core::marker::PhantomData<M>);

#[cfg(all(feature = "std", target_arch = "x86_64"))]
impl<K: SimdKernel, M: MulAdd> pulp::NullaryFnOnce for Run<K, M> {
    type Output = K::Output;

    #[inline(always)]
    fn call(self) -> K::Output {
        self.0.run::<M>()
    }
}

/// Whether the CPU has the x86-64-v3 features (AVX2, FMA and their companions).
fn avx2_available() -> bool {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    {
        pulp::x86::V3::is_available()
    }
    #[cfg(not(all(feature = "std", target_arch = "x86_64")))]
    {
        false
    }
}

#[cfg(feature = "std")]
std::thread_local! {
    /// The calling thread's choice ([`with_path`]), if any.
    static THREAD_PATH: core::cell::Cell<Option<SimdPath>> = const { core::cell::Cell::new(None) };
}

/// The thread's choice, else the process's.
fn chosen() -> SimdPath {
    #[cfg(feature = "std")]
    {
        if let Some(path) = THREAD_PATH.with(|p| p.get()) {
            return path;
        }
        static PROCESS: std::sync::OnceLock<SimdPath> = std::sync::OnceLock::new();
        *PROCESS.get_or_init(|| {
            std::env::var("VISLINK_SIMD")
                .ok()
                .and_then(|name| SimdPath::from_name(&name))
                .unwrap_or(SimdPath::Avx2Fma)
        })
    }
    #[cfg(not(feature = "std"))]
    {
        SimdPath::Portable
    }
}

/// Runs `f` with the calling thread's kernels capped at `path` (restored afterwards, also
/// when `f` panics): the way to compare the paths in one process. The path is the
/// thread's: whole-state kernels chosen on this thread hand it to their pool tasks.
#[cfg(feature = "std")]
pub fn with_path<R>(path: SimdPath, f: impl FnOnce() -> R) -> R {
    struct Restore(Option<SimdPath>);
    impl Drop for Restore {
        fn drop(&mut self) {
            THREAD_PATH.with(|p| p.set(self.0));
        }
    }
    let _restore = Restore(THREAD_PATH.with(|p| p.replace(Some(path))));
    f()
}
