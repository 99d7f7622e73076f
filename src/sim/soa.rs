//! The structure-of-arrays copies of a block of configurations that the CPU lockstep kernels
//! read ([`define_soa`]), and the one rule of what fits their f32 element ([`fits_f32`]).
//! A leaf: the kernels ([`super::cpu`], [`super::cycle`]) and the backend choice
//! ([`super::select`]) use it.

/// Generate `$soa<E, N>`, the structure-of-arrays copy of a block of `N` `$c` (one array per
/// coefficient of its list, `N` = `$lanes` by default) in the element `E` (f64 by default;
/// f32 for the f32 kernels, each coefficient rounded to nearest, as the GPU kernels'
/// parameters are). With `subset`, only the listed coefficients (a lean kernel's), and no
/// `lane`.
macro_rules! define_soa {
    ($soa:ident, $c:ident ; $($(#[$doc:meta])* $name:ident),* $(,)?) => {
        define_soa! { $soa, $c, LANES ; $($name),* }
    };
    ($soa:ident, $c:ident, $lanes:tt, subset ; $($name:ident),* $(,)?) => {
        // (A kernel reads the fields its body needs; the lean kernels leave some unread.)
        #[allow(dead_code)]
        pub(crate) struct $soa<E = f64, const N: usize = $lanes> {
            $($name: [E; N],)*
        }

        impl<E: $crate::sim::vector::Elem, const N: usize> $soa<E, N> {
            /// Lanes past the end of `c` repeat its last configuration.
            pub(crate) fn new(c: &[$c]) -> Self {
                let last = c.len() - 1;
                $soa { $($name: std::array::from_fn(|l| E::of_f64(c[l.min(last)].$name)),)* }
            }
        }

        impl<E, const N: usize> $soa<E, N> {
            /// The coefficients it holds.
            #[allow(dead_code)]
            pub(crate) const FIELDS: &'static [&'static str] = &[$(stringify!($name)),*];
        }

        impl<const N: usize> $soa<f32, N> {
            /// [`Self::new`] in f32, and whether every listed coefficient of `c` fits f32
            /// ([`crate::sim::soa::fits_f32`]).
            #[allow(dead_code)]
            pub(crate) fn new_f32(c: &[$c]) -> (Self, bool) {
                let fits = c.iter().fold(true, |a, k| a $(& $crate::sim::soa::fits_f32(k.$name))*);
                (Self::new(c), fits)
            }
        }
    };
    ($soa:ident, $c:ident, $lanes:tt ; $($(#[$doc:meta])* $name:ident),* $(,)?) => {
        define_soa! { $soa, $c, $lanes, subset ; $($name),* }

        impl<const N: usize> $soa<f64, N> {
            #[inline(always)]
            #[allow(dead_code)]
            pub(crate) fn lane(&self, l: usize) -> $c {
                $c { $($name: self.$name[l],)* }
            }
        }
    };
}
pub(crate) use define_soa;

/// Whether `x` survives the conversion to the kernel's f32: zero, or a normal f32 (not
/// overflowing to infinity, not flushed towards zero).
#[inline]
pub(crate) fn fits_f32(x: f64) -> bool {
    // (Without short cuts, so that a check over many values vectorises.)
    (x == 0.0) | ((x.abs() >= f32::MIN_POSITIVE as f64) & (x.abs() <= f32::MAX as f64))
}
