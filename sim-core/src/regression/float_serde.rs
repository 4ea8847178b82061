//! Serde for scores that may be infinite or NaN (an R^2 of `-inf` is a real result), in the one
//! float policy of [`crate::float`]: finite values as JSON numbers, the others as the strings
//! `"-inf"`, `"inf"`, `"NaN"` (plain JSON would write `null` and lose them). Reading also takes the
//! other spellings Rust reads (`"nan"`, which this module wrote before the policy was one).

pub use crate::float::json::{deserialize, option, serialize, vec};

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
        assert_eq!(j, r#"{"a":"-inf","b":0.25,"c":[1.5,"NaN","inf"]}"#);
        let back: S = serde_json::from_str(&j).unwrap();
        assert_eq!(back.a, f64::NEG_INFINITY);
        assert_eq!(back.b, Some(0.25));
        assert!(back.c[1].is_nan() && back.c[2] == f64::INFINITY);
        assert!(serde_json::from_str::<S>(r#"{"a":"x","b":null,"c":[]}"#).is_err());
    }
}
