//! Numbers as the run directory writes them: JSON has no infinity and no NaN, so
//! ∞ is written as the string "inf" (`topology::analysis::ser_f64_inf`) and
//! serde_json writes NaN as `null`. These read both back.

use serde::{Deserialize, Deserializer};

#[derive(Deserialize)]
#[serde(untagged)]
enum Num {
    N(f64),
    S(String),
    Null(()),
}

fn value<E: serde::de::Error>(n: Num) -> Result<f64, E> {
    match n {
        Num::N(v) => Ok(v),
        Num::Null(()) => Ok(f64::NAN),
        Num::S(s) => match s.as_str() {
            "inf" => Ok(f64::INFINITY),
            "-inf" => Ok(f64::NEG_INFINITY),
            "nan" | "NaN" => Ok(f64::NAN),
            other => Err(E::custom(format!("{other:?} is not a number"))),
        },
    }
}

/// An f64 written as a number, "inf", "-inf" or null (NaN).
pub fn f64<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    value(Num::deserialize(d)?)
}

/// A list of f64, each as [`f64`] reads it.
pub fn vec<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    Vec::<Num>::deserialize(d)?.into_iter().map(value).collect()
}

/// An optional f64: absent or null is None.
pub fn opt<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    Option::<Num>::deserialize(d)?
        .map(value)
        .transpose()
        .map(|v| v.filter(|x: &f64| !x.is_nan()))
}
