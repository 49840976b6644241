//! Whole numbers as JSON Schema counts them: `106` and `106.0` are the same integer (JSON
//! Schema's `"type": "integer"` matches any number whose fractional part is zero), so a request
//! field or query parameter the document declares an integer takes both. serde would refuse
//! `106.0` for a `u32`; these deserializers accept it, and still refuse `106.5`, negative
//! numbers and numbers beyond the target type, with a message for the 422's `field`.
//!
//! Use them with `#[serde(deserialize_with = "crate::api::whole::number")]`, or
//! `#[serde(default, deserialize_with = "crate::api::whole::optional")]` for an `Option` in a
//! JSON body (where `"7"`, a string, stays refused: the schema says integer), and
//! [`query`] for a query parameter, which arrives as text (`?limit=10.0`).

use serde::Deserializer;
use serde::de::{self, Visitor};
use std::fmt;
use std::marker::PhantomData;

/// 2^64: every integral `f64` below it is a `u64` exactly.
const TWO_POW_64: f64 = 18_446_744_073_709_551_616.0;

/// The visitor; `TEXT`: numbers written as text are read too (query strings).
struct Whole<T, const TEXT: bool>(PhantomData<T>);

impl<T: TryFrom<u64>, const TEXT: bool> Whole<T, TEXT> {
    fn fit<E: de::Error>(v: u64) -> Result<T, E> {
        T::try_from(v)
            .map_err(|_| E::custom(format!("number too large to fit in target type: {v}")))
    }

    fn from_f64<E: de::Error>(v: f64) -> Result<T, E> {
        if !v.is_finite() || v.fract() != 0.0 {
            return Err(E::custom(format!("must be a whole number, got {v}")));
        }
        if v < 0.0 {
            return Err(E::custom(format!("must be >= 0, got {v}")));
        }
        if v >= TWO_POW_64 {
            return Err(E::custom(format!(
                "number too large to fit in target type: {v}"
            )));
        }
        Self::fit(v as u64)
    }
}

impl<'de, T: TryFrom<u64>, const TEXT: bool> Visitor<'de> for Whole<T, TEXT> {
    type Value = T;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a whole number >= 0")
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<T, E> {
        Self::fit(v)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<T, E> {
        u64::try_from(v)
            .map_err(|_| E::custom(format!("must be >= 0, got {v}")))
            .and_then(Self::fit)
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<T, E> {
        Self::from_f64(v)
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<T, E> {
        if !TEXT {
            return Err(E::invalid_type(de::Unexpected::Str(v), &self));
        }
        let t = v.trim();
        if let Ok(n) = t.parse::<u64>() {
            return Self::fit(n);
        }
        match t.parse::<f64>() {
            Ok(x) => Self::from_f64(x),
            Err(_) => Err(E::custom(format!("`{v}` is not a whole number"))),
        }
    }
}

/// A whole number >= 0 of type `T` from a JSON integer or integral float.
pub fn number<'de, D: Deserializer<'de>, T: TryFrom<u64>>(d: D) -> Result<T, D::Error> {
    d.deserialize_any(Whole::<T, false>(PhantomData))
}

/// [`number`] for an optional field (`null` and absence are `None`; pair it with
/// `#[serde(default)]`).
pub fn optional<'de, D: Deserializer<'de>, T: TryFrom<u64>>(d: D) -> Result<Option<T>, D::Error> {
    d.deserialize_option(Maybe::<T, false>(PhantomData))
}

/// An optional query parameter: [`optional`] that also reads the number's text (`10`,
/// `10.0`), as query strings carry it.
pub fn query<'de, D: Deserializer<'de>, T: TryFrom<u64>>(d: D) -> Result<Option<T>, D::Error> {
    d.deserialize_option(Maybe::<T, true>(PhantomData))
}

/// The visitor of an optional whole number.
struct Maybe<T, const TEXT: bool>(PhantomData<T>);

impl<'de, T: TryFrom<u64>, const TEXT: bool> Visitor<'de> for Maybe<T, TEXT> {
    type Value = Option<T>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a whole number >= 0, or null")
    }

    fn visit_none<E: de::Error>(self) -> Result<Option<T>, E> {
        Ok(None)
    }

    fn visit_unit<E: de::Error>(self) -> Result<Option<T>, E> {
        Ok(None)
    }

    fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Option<T>, D::Error> {
        d.deserialize_any(Whole::<T, TEXT>(PhantomData)).map(Some)
    }
}

#[cfg(test)]
mod tests {
    use serde::Deserialize;
    use serde_json::json;

    #[derive(Debug, Deserialize, PartialEq)]
    struct Body {
        #[serde(deserialize_with = "super::number")]
        n: u32,
        #[serde(default, deserialize_with = "super::optional")]
        m: Option<u64>,
    }

    fn body(v: serde_json::Value) -> Result<Body, String> {
        serde_json::from_value(v).map_err(|e| e.to_string())
    }

    #[test]
    fn integral_floats_are_integers_and_the_rest_is_refused() {
        assert_eq!(
            body(json!({"n": 106.0, "m": 244.0})).unwrap(),
            Body {
                n: 106,
                m: Some(244)
            }
        );
        assert_eq!(body(json!({"n": 7})).unwrap(), Body { n: 7, m: None });
        // An integral float below 2^64 is that integer exactly.
        let big = body(json!({"n": 1, "m": 1.844_674_407_370_955e19})).unwrap();
        assert_eq!(big.m, Some(18_446_744_073_709_549_568));
        assert_eq!(body(json!({"n": 7, "m": null})).unwrap().m, None);
        for (bad, says) in [
            (json!(106.5), "whole number"),
            (json!(-1), ">= 0"),
            (json!(-1.0), ">= 0"),
            (json!(5e9), "too large"),
            (json!(1e300), "too large"),
            (json!(1.8446744073709552e19), "too large"),
            (json!("7"), "whole number"),
        ] {
            let e = body(json!({ "n": bad })).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    #[test]
    fn query_strings_read_the_same() {
        #[derive(Debug, Deserialize)]
        struct Query {
            #[serde(default, deserialize_with = "super::query")]
            limit: Option<u32>,
        }
        let q: Query = serde_urlencoded::from_str("limit=10.0").unwrap();
        assert_eq!(q.limit, Some(10));
        let q: Query = serde_urlencoded::from_str("limit=10").unwrap();
        assert_eq!(q.limit, Some(10));
        assert!(serde_urlencoded::from_str::<Query>("limit=1.5").is_err());
        assert!(serde_urlencoded::from_str::<Query>("limit=x").is_err());
        let q: Query = serde_urlencoded::from_str("").unwrap();
        assert_eq!(q.limit, None);
    }
}
