//! The one float policy of every file precog writes (the run's files, the worker's, the
//! report's): a float is written as the shortest text that reads back to the same bits (`0.1`,
//! `1.0`, `1e-9`), and the non-finite values as `inf`, `-inf` and `NaN`. CSV cells hold that text; JSON holds finite values as numbers and the three
//! non-finite ones as those strings, because plain JSON would write `null` and lose them (a failed
//! fit scores `-inf`, a real result that a resumed run must read back exactly).

use serde::de::{self, Deserializer};
use serde::{Deserialize, Serialize, Serializer};

/// The text of `v` in a results file.
pub fn text(v: f64) -> String {
    if v == f64::INFINITY {
        "inf".into()
    } else if v == f64::NEG_INFINITY {
        "-inf".into()
    } else {
        format!("{v:?}")
    }
}

/// The text of `v` in a derived table (the report's CSV files, read by people and spreadsheets):
/// the same shortest round-trip digits as [`text`] in positional notation (`1`, `0.000022`, never
/// an exponent), and the same `inf`, `-inf` and `NaN`. It reads back to the same bits.
pub fn plain(v: f64) -> String {
    v.to_string()
}

/// The value of a float's text (also accepts `nan`, `infinity` and the other spellings Rust
/// reads), `None` when it is not a number.
pub fn parse(s: &str) -> Option<f64> {
    s.trim().parse::<f64>().ok()
}

#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum Json {
    Number(f64),
    Text(String),
}

fn to_json(v: f64) -> Json {
    if v.is_finite() {
        Json::Number(v)
    } else {
        Json::Text(text(v))
    }
}

fn from_json<E: de::Error>(j: Json) -> Result<f64, E> {
    match j {
        Json::Number(v) => Ok(v),
        Json::Text(s) => match parse(&s) {
            Some(v) if !v.is_finite() => Ok(v),
            _ => Err(E::custom(format!(
                "expected a number, \"inf\", \"-inf\" or \"NaN\", got {s:?}"
            ))),
        },
    }
}

/// Serde for an `f64` field in JSON (`#[serde(with = "results::float::json")]`).
pub mod json {
    use super::*;

    /// Serialize one float.
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        to_json(*v).serialize(s)
    }

    /// Deserialize one float.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        from_json(Json::deserialize(d)?)
    }

    /// The same for `Option<f64>`: `null` is `None`, never a non-finite value.
    pub mod option {
        use super::*;

        /// Serialize an optional float.
        pub fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
            v.map(to_json).serialize(s)
        }

        /// Deserialize an optional float.
        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
            Option::<Json>::deserialize(d)?.map(from_json).transpose()
        }
    }

    /// The same for `Vec<f64>`.
    pub mod vec {
        use super::*;

        /// Serialize a list of floats.
        pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
            s.collect_seq(v.iter().map(|x| to_json(*x)))
        }

        /// Deserialize a list of floats.
        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
            Vec::<Json>::deserialize(d)?
                .into_iter()
                .map(from_json)
                .collect()
        }
    }
}

/// Serialization of an `f64` cell in CSV: the policy's text, so that the `csv` crate (whose own
/// float formatting differs from Rust's shortest round-trip text at some magnitudes) writes the
/// same bytes as every other writer. Reading needs nothing special: the `csv` crate parses cells
/// with Rust's own float parser, which reads that text (`-inf` and `NaN` included) exactly.
pub mod cell {
    use super::*;

    /// Serialize one float as its text.
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&text(*v))
    }

    /// The same for an optional cell: empty when `None`.
    pub mod option {
        use super::*;

        /// Serialize an optional float (empty when `None`).
        pub fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
            s.serialize_str(&v.map(text).unwrap_or_default())
        }
    }
}

/// Serialization of an `f64` cell of a derived table: the text of [`plain()`].
pub mod plain {
    use super::*;

    /// Serialize one float as its positional text.
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&super::plain(*v))
    }

    /// The same for an optional cell: empty when `None`.
    pub mod option {
        use super::*;

        /// Serialize an optional float (empty when `None`).
        pub fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
            s.serialize_str(&v.map(super::super::plain).unwrap_or_default())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Both {
        #[serde(with = "json")]
        v: f64,
        #[serde(with = "json::option")]
        o: Option<f64>,
    }

    #[derive(Debug, Serialize, Deserialize)]
    struct List {
        #[serde(with = "json::vec")]
        c: Vec<f64>,
    }

    #[test]
    fn lists_keep_non_finite_values_and_old_spellings_read() {
        let l = List {
            c: vec![1.5, f64::NAN, f64::INFINITY, f64::NEG_INFINITY],
        };
        let j = serde_json::to_string(&l).unwrap();
        assert_eq!(j, r#"{"c":[1.5,"NaN","inf","-inf"]}"#);
        let back: List = serde_json::from_str(&j).unwrap();
        assert!(back.c[1].is_nan() && back.c[2] == f64::INFINITY && back.c[3] == f64::NEG_INFINITY);
        // Files written before the one policy spelled NaN `nan`.
        let old: List = serde_json::from_str(r#"{"c":["nan"]}"#).unwrap();
        assert!(old.c[0].is_nan());
        assert!(serde_json::from_str::<List>(r#"{"c":["x"]}"#).is_err());
    }

    #[test]
    fn text_is_shortest_and_exact() {
        assert_eq!(text(1.0), "1.0");
        assert_eq!(text(0.1), "0.1");
        assert_eq!(text(1e-9), "1e-9");
        assert_eq!(text(f64::NEG_INFINITY), "-inf");
        assert_eq!(text(f64::INFINITY), "inf");
        assert_eq!(text(f64::NAN), "NaN");
        for v in [0.1, 1e300, -2.5e-308, 123456.789, f64::MIN_POSITIVE] {
            assert_eq!(parse(&text(v)).map(f64::to_bits), Some(v.to_bits()));
        }
        assert!(parse(&text(f64::NAN)).unwrap().is_nan());
        assert_eq!(parse("x"), None);
        assert_eq!(plain(1.0), "1");
        assert_eq!(plain(2.2592243112740107e-5), "0.000022592243112740107");
        assert_eq!(plain(f64::NEG_INFINITY), "-inf");
        for v in [0.1, 1e300, -2.5e-308, 123456.789] {
            assert_eq!(parse(&plain(v)).map(f64::to_bits), Some(v.to_bits()));
        }
    }

    #[test]
    fn json_keeps_non_finite_values() {
        for v in [f64::NEG_INFINITY, f64::INFINITY, 0.25] {
            let b = Both { v, o: Some(v) };
            let s = serde_json::to_string(&b).unwrap();
            assert!(!s.contains("null"), "{s}");
            assert_eq!(serde_json::from_str::<Both>(&s).unwrap(), b);
        }
        let s = serde_json::to_string(&Both { v: 1.0, o: None }).unwrap();
        assert_eq!(s, r#"{"v":1.0,"o":null}"#);
        let nan: Both = serde_json::from_str(r#"{"v":"NaN","o":"-inf"}"#).unwrap();
        assert!(nan.v.is_nan());
        assert_eq!(nan.o, Some(f64::NEG_INFINITY));
        assert!(serde_json::from_str::<Both>(r#"{"v":"2.0","o":null}"#).is_err());
        assert!(serde_json::from_str::<Both>(r#"{"v":null,"o":null}"#).is_err());
    }
}
