//! Serde for scores that may be infinite or NaN (an R^2 of `-inf` is a real result): finite values
//! as JSON numbers, the others as the strings `"-inf"`, `"inf"`, `"nan"` (plain JSON would write
//! `null` and lose them).

use serde::de::{self, Deserializer, Visitor};
use serde::{Deserialize, Serialize, Serializer};
use std::fmt;

#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum Repr {
    Num(f64),
    Text(String),
}

fn to_repr(v: f64) -> Repr {
    if v.is_finite() {
        Repr::Num(v)
    } else if v.is_nan() {
        Repr::Text("nan".to_owned())
    } else if v > 0.0 {
        Repr::Text("inf".to_owned())
    } else {
        Repr::Text("-inf".to_owned())
    }
}

fn from_repr<E: de::Error>(r: Repr) -> Result<f64, E> {
    match r {
        Repr::Num(v) => Ok(v),
        Repr::Text(s) => match s.as_str() {
            "nan" => Ok(f64::NAN),
            "inf" => Ok(f64::INFINITY),
            "-inf" => Ok(f64::NEG_INFINITY),
            other => Err(E::custom(format!(
                "expected a number, \"inf\", \"-inf\" or \"nan\", got \"{other}\""
            ))),
        },
    }
}

/// Serialize one `f64`.
pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    to_repr(*v).serialize(s)
}

/// Deserialize one `f64`.
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    from_repr(Repr::deserialize(d)?)
}

/// The same for `Option<f64>` (`null` is `None`).
pub mod option {
    use super::*;

    /// Serialize an optional `f64`.
    pub fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        v.map(to_repr).serialize(s)
    }

    /// Deserialize an optional `f64`.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        Option::<Repr>::deserialize(d)?.map(from_repr).transpose()
    }
}

/// The same for `Vec<f64>`.
pub mod vec {
    use super::*;

    /// Serialize a list of `f64`.
    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let mut seq = s.serialize_seq(Some(v.len()))?;
        for x in v {
            seq.serialize_element(&to_repr(*x))?;
        }
        seq.end()
    }

    /// Deserialize a list of `f64`.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Vec<f64>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a list of numbers")
            }
            fn visit_seq<A: de::SeqAccess<'de>>(self, mut a: A) -> Result<Vec<f64>, A::Error> {
                let mut out = Vec::with_capacity(a.size_hint().unwrap_or(0));
                while let Some(r) = a.next_element::<Repr>()? {
                    out.push(from_repr(r)?);
                }
                Ok(out)
            }
        }
        d.deserialize_seq(V)
    }
}

#[cfg(test)]
mod tests {
    #[derive(serde::Serialize, serde::Deserialize, Debug)]
    struct S {
        #[serde(with = "super")]
        a: f64,
        #[serde(with = "super::option")]
        b: Option<f64>,
        #[serde(with = "super::vec")]
        c: Vec<f64>,
    }

    #[test]
    fn nonfinite_values_survive_json() {
        let s = S {
            a: f64::NEG_INFINITY,
            b: Some(0.25),
            c: vec![1.5, f64::NAN, f64::INFINITY],
        };
        let j = serde_json::to_string(&s).unwrap();
        assert_eq!(j, r#"{"a":"-inf","b":0.25,"c":[1.5,"nan","inf"]}"#);
        let back: S = serde_json::from_str(&j).unwrap();
        assert_eq!(back.a, f64::NEG_INFINITY);
        assert_eq!(back.b, Some(0.25));
        assert!(back.c[1].is_nan() && back.c[2] == f64::INFINITY);
        assert!(serde_json::from_str::<S>(r#"{"a":"x","b":null,"c":[]}"#).is_err());
    }
}
