//! Values of the tools' TOML files that serde's defaults read too loosely.

use serde::de::{Deserialize, Deserializer, Error, SeqAccess, Visitor};
use std::fmt;
use std::marker::PhantomData;

/// A TOML array of exactly `N` values: `[f64; N]` as serde reads it takes the first `N`
/// elements of a longer array and drops the rest silently (`principal_point = [320, 240,
/// "junk"]` would read as `[320, 240]`); this refuses it, naming both lengths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exactly<const N: usize, T = f64>(pub [T; N]);

impl<'de, const N: usize, T: Deserialize<'de> + Copy + Default> Deserialize<'de> for Exactly<N, T> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Seq<const N: usize, T>(PhantomData<T>);

        impl<'de, const N: usize, T: Deserialize<'de> + Copy + Default> Visitor<'de> for Seq<N, T> {
            type Value = Exactly<N, T>;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "an array of exactly {N} values")
            }

            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
                let mut out = [T::default(); N];
                for (i, slot) in out.iter_mut().enumerate() {
                    *slot = seq.next_element()?.ok_or_else(|| {
                        A::Error::custom(format!(
                            "invalid length {i}, expected an array of exactly {N} values"
                        ))
                    })?;
                }
                let mut extra = 0usize;
                while seq.next_element::<serde::de::IgnoredAny>()?.is_some() {
                    extra += 1;
                }
                if extra > 0 {
                    return Err(A::Error::custom(format!(
                        "invalid length {}, expected an array of exactly {N} values",
                        N + extra
                    )));
                }
                Ok(Exactly(out))
            }
        }

        deserializer.deserialize_seq(Seq::<N, T>(PhantomData))
    }
}

/// Reads an array of exactly `N` values into `[T; N]` (for `#[serde(deserialize_with)]`;
/// see [`Exactly`]).
pub fn exactly<'de, D, T, const N: usize>(deserializer: D) -> Result<[T; N], D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de> + Copy + Default,
{
    Exactly::<N, T>::deserialize(deserializer).map(|e| e.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize, Debug)]
    struct Doc {
        p: Exactly<2>,
    }

    #[test]
    fn extra_or_missing_elements_are_refused() {
        assert_eq!(
            toml::from_str::<Doc>("p = [320, 240.5]\n").unwrap().p,
            Exactly([320.0, 240.5])
        );
        for (text, message) in [
            (
                "p = [320, 240, \"junk\"]\n",
                "invalid length 3, expected an array of exactly 2 values",
            ),
            (
                "p = [320]\n",
                "invalid length 1, expected an array of exactly 2 values",
            ),
        ] {
            let e = toml::from_str::<Doc>(text).unwrap_err();
            assert!(e.message().contains(message), "{}", e.message());
            assert_eq!(e.span().map(|s| s.start), Some(4));
        }
        let e = toml::from_str::<Doc>("p = [1, \"x\"]\n").unwrap_err();
        assert!(e.message().contains("invalid type"), "{}", e.message());
    }
}
