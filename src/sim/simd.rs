//! The one SIMD dispatch of the CPU lockstep kernels (acceleration in [`super::cpu`], drive
//! cycles in [`super::cycle`]).
//!
//! A kernel is a value implementing [`Kernel`] whose [`Kernel::run`] is `#[inline(always)]`
//! and calls only `#[inline(always)]` code; [`dispatch`] runs it inside a function compiled
//! for the chosen instruction set (`#[target_feature]`), so the whole body is generated for
//! that set. `bench-anchors/check-inlining.sh` disassembles the release binary and lists
//! every call left inside the per-level entries (BENCHMARKS.md shows its output).
//!
//! The level is detected once per process; `DRIVESPACE_SIMD=avx512|avx2|baseline` lowers it
//! (read once, when first asked), so that any machine can measure and test each level it
//! supports. A level above what the CPU has is refused with a notice on stderr and the best
//! supported level is used instead (running it would fault).

use std::sync::OnceLock;

/// An instruction-set level of the lockstep kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum SimdLevel {
    /// The x86-64 baseline (SSE2), or any other architecture's default.
    Baseline,
    /// AVX2 + FMA (256-bit).
    Avx2,
    /// AVX-512 F/DQ/VL (512-bit).
    Avx512,
}

impl SimdLevel {
    /// The name `DRIVESPACE_SIMD` takes and `bench` prints.
    pub fn name(self) -> &'static str {
        match self {
            SimdLevel::Baseline => "baseline",
            SimdLevel::Avx2 => "avx2",
            SimdLevel::Avx512 => "avx512",
        }
    }

    /// The level named `s` (`avx512`, `avx2`, `baseline`; case-insensitive).
    pub fn parse(s: &str) -> Option<SimdLevel> {
        match s.trim().to_ascii_lowercase().as_str() {
            "baseline" | "sse2" | "scalar" => Some(SimdLevel::Baseline),
            "avx2" => Some(SimdLevel::Avx2),
            "avx512" | "avx-512" => Some(SimdLevel::Avx512),
            _ => None,
        }
    }
}

/// The best level this CPU supports.
pub fn detected() -> SimdLevel {
    #[cfg(target_arch = "x86_64")]
    {
        if is_x86_feature_detected!("avx512f")
            && is_x86_feature_detected!("avx512dq")
            && is_x86_feature_detected!("avx512vl")
            && is_x86_feature_detected!("avx2")
            && is_x86_feature_detected!("fma")
        {
            return SimdLevel::Avx512;
        }
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            return SimdLevel::Avx2;
        }
    }
    SimdLevel::Baseline
}

/// The level the kernels run with: [`detected`], lowered by `DRIVESPACE_SIMD` where set.
pub fn level() -> SimdLevel {
    static LEVEL: OnceLock<SimdLevel> = OnceLock::new();
    *LEVEL.get_or_init(|| {
        let best = detected();
        match std::env::var("DRIVESPACE_SIMD") {
            Err(_) => best,
            Ok(s) if s.trim().is_empty() => best,
            Ok(s) => match SimdLevel::parse(&s) {
                Some(want) if want <= best => want,
                Some(want) => {
                    eprintln!(
                        "notice: DRIVESPACE_SIMD={} is not supported by this CPU; using {}",
                        want.name(),
                        best.name()
                    );
                    best
                }
                None => {
                    eprintln!(
                        "notice: DRIVESPACE_SIMD={s:?} is not one of avx512, avx2, baseline; using {}",
                        best.name()
                    );
                    best
                }
            },
        }
    })
}

/// An instruction-set level as a type, for kernels written with explicit vectors: `F64` and
/// `F32` are its vectors of f64 and f32 ([`super::vector`]), of the same width in bits.
pub trait Isa {
    type F64: super::vector::Vf64;
    type F32: super::vector::Vf32;
}

/// AVX-512 F/DQ/VL.
#[cfg(target_arch = "x86_64")]
pub struct Avx512;
#[cfg(target_arch = "x86_64")]
impl Isa for Avx512 {
    type F64 = super::vector::F64x8;
    type F32 = super::vector::F32x16;
}

/// AVX2 + FMA.
#[cfg(target_arch = "x86_64")]
pub struct Avx2;
#[cfg(target_arch = "x86_64")]
impl Isa for Avx2 {
    type F64 = super::vector::F64x4;
    type F32 = super::vector::F32x8;
}

/// The baseline: SSE2 on x86-64, one lane elsewhere.
pub struct Base;
impl Isa for Base {
    #[cfg(target_arch = "x86_64")]
    type F64 = super::vector::F64x2;
    #[cfg(not(target_arch = "x86_64"))]
    type F64 = super::vector::F64x1;
    #[cfg(target_arch = "x86_64")]
    type F32 = super::vector::F32x4;
    #[cfg(not(target_arch = "x86_64"))]
    type F32 = super::vector::F32x1;
}

/// A lockstep kernel: its whole body must be `#[inline(always)]` so that it is compiled
/// for the level [`dispatch`] picks, which it is handed as `S` (auto-vectorised kernels
/// ignore it; explicit ones take their vectors from it).
pub trait Kernel {
    type Out;
    fn run<S: Isa>(self) -> Self::Out;
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
#[inline(never)]
unsafe fn run_avx512<K: Kernel>(k: K) -> K::Out {
    k.run::<Avx512>()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline(never)]
unsafe fn run_avx2<K: Kernel>(k: K) -> K::Out {
    k.run::<Avx2>()
}

#[inline(never)]
fn run_baseline<K: Kernel>(k: K) -> K::Out {
    k.run::<Base>()
}

/// Run `k` compiled for [`level`].
pub fn dispatch<K: Kernel>(k: K) -> K::Out {
    match level() {
        // SAFETY: `level` never exceeds `detected`, which checked these features.
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Avx512 => unsafe { run_avx512(k) },
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Avx2 => unsafe { run_avx2(k) },
        _ => run_baseline(k),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for l in [SimdLevel::Baseline, SimdLevel::Avx2, SimdLevel::Avx512] {
            assert_eq!(SimdLevel::parse(l.name()), Some(l));
        }
        assert_eq!(SimdLevel::parse("AVX2"), Some(SimdLevel::Avx2));
        assert_eq!(SimdLevel::parse("neon"), None);
        assert!(level() <= detected());
    }
}
