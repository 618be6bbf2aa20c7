//! Serde of pose vectors `[f64; D]` and matrices `[[f64; D]; D]` for a
//! generic `D` (serde implements arrays for each concrete length only),
//! in serde's own array form: a tuple of `D` elements, i.e. the JSON
//! `[a, b]` and `[[a, b], [c, d]]` a `[f64; 2]` and `[[f64; 2]; 2]` have
//! always been. Use as `#[serde(with = "crate::pose::serde_arrays::vector")]`
//! (or `matrix`, `option_vector`, `option_matrix`, `vectors`).

use std::fmt;
use std::marker::PhantomData;

use serde::de::{Deserialize, Deserializer, Error, SeqAccess, Visitor};
use serde::ser::{Serialize, SerializeTuple, Serializer};

/// A `D`-tuple of `T`, serialised and deserialised as serde serialises
/// `[T; N]` for a concrete `N`.
struct Tuple<T, const D: usize>([T; D]);

impl<T: Serialize, const D: usize> Serialize for Tuple<T, D> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut t = serializer.serialize_tuple(D)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

struct TupleVisitor<T, const D: usize>(PhantomData<T>);

impl<'de, T: Deserialize<'de>, const D: usize> Visitor<'de> for TupleVisitor<T, D> {
    type Value = Tuple<T, D>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "an array of length {D}")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut items = Vec::with_capacity(D);
        for i in 0..D {
            match seq.next_element()? {
                Some(v) => items.push(v),
                None => return Err(A::Error::invalid_length(i, &self)),
            }
        }
        items
            .try_into()
            .map(Tuple)
            .map_err(|_| A::Error::custom("array length"))
    }
}

impl<'de, T: Deserialize<'de>, const D: usize> Deserialize<'de> for Tuple<T, D> {
    fn deserialize<De: Deserializer<'de>>(deserializer: De) -> Result<Self, De::Error> {
        deserializer.deserialize_tuple(D, TupleVisitor(PhantomData))
    }
}

/// `[f64; D]` as a `D`-tuple.
pub mod vector {
    use super::*;

    /// Serialises `v` as serde serialises `[f64; N]`.
    pub fn serialize<S: Serializer, const D: usize>(
        v: &[f64; D],
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        Tuple(*v).serialize(serializer)
    }

    /// Deserialises what [`serialize`] wrote.
    pub fn deserialize<'de, De: Deserializer<'de>, const D: usize>(
        deserializer: De,
    ) -> Result<[f64; D], De::Error> {
        Tuple::<f64, D>::deserialize(deserializer).map(|t| t.0)
    }
}

/// `[[f64; D]; D]` as a `D`-tuple of `D`-tuples.
pub mod matrix {
    use super::*;

    /// Serialises `m` as serde serialises `[[f64; N]; N]`.
    pub fn serialize<S: Serializer, const D: usize>(
        m: &[[f64; D]; D],
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        Tuple(m.map(Tuple)).serialize(serializer)
    }

    /// Deserialises what [`serialize`] wrote.
    pub fn deserialize<'de, De: Deserializer<'de>, const D: usize>(
        deserializer: De,
    ) -> Result<[[f64; D]; D], De::Error> {
        Tuple::<Tuple<f64, D>, D>::deserialize(deserializer).map(|t| t.0.map(|r| r.0))
    }
}

/// `Option<[f64; D]>` as `null` or a `D`-tuple (use with `#[serde(default)]`
/// where the field may be missing).
pub mod option_vector {
    use super::*;

    /// Serialises `v` as serde serialises `Option<[f64; N]>`.
    pub fn serialize<S: Serializer, const D: usize>(
        v: &Option<[f64; D]>,
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        v.map(Tuple).serialize(serializer)
    }

    /// Deserialises what [`serialize`] wrote.
    pub fn deserialize<'de, De: Deserializer<'de>, const D: usize>(
        deserializer: De,
    ) -> Result<Option<[f64; D]>, De::Error> {
        Option::<Tuple<f64, D>>::deserialize(deserializer).map(|t| t.map(|t| t.0))
    }
}

/// `Option<[[f64; D]; D]>` as `null` or a `D`-tuple of `D`-tuples.
pub mod option_matrix {
    use super::*;

    /// Serialises `m` as serde serialises `Option<[[f64; N]; N]>`.
    pub fn serialize<S: Serializer, const D: usize>(
        m: &Option<[[f64; D]; D]>,
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        m.map(|m| Tuple(m.map(Tuple))).serialize(serializer)
    }

    /// Deserialises what [`serialize`] wrote.
    pub fn deserialize<'de, De: Deserializer<'de>, const D: usize>(
        deserializer: De,
    ) -> Result<Option<[[f64; D]; D]>, De::Error> {
        Option::<Tuple<Tuple<f64, D>, D>>::deserialize(deserializer)
            .map(|t| t.map(|t| t.0.map(|r| r.0)))
    }
}

/// `Vec<[f64; D]>` as a sequence of `D`-tuples.
pub mod vectors {
    use super::*;

    /// Serialises `v` as serde serialises `Vec<[f64; N]>`.
    pub fn serialize<S: Serializer, const D: usize>(
        v: &[[f64; D]],
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        serializer.collect_seq(v.iter().map(|p| Tuple(*p)))
    }

    /// Deserialises what [`serialize`] wrote.
    pub fn deserialize<'de, De: Deserializer<'de>, const D: usize>(
        deserializer: De,
    ) -> Result<Vec<[f64; D]>, De::Error> {
        Vec::<Tuple<f64, D>>::deserialize(deserializer)
            .map(|v| v.into_iter().map(|t| t.0).collect())
    }
}

#[cfg(test)]
mod tests {
    use serde::{Deserialize, Serialize};

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Generic<const D: usize> {
        #[serde(with = "super::vector")]
        v: [f64; D],
        #[serde(with = "super::matrix")]
        m: [[f64; D]; D],
    }

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Concrete {
        v: [f64; 2],
        m: [[f64; 2]; 2],
    }

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct GenericOptions<const D: usize> {
        #[serde(default, with = "super::option_vector")]
        v: Option<[f64; D]>,
        #[serde(default, with = "super::option_matrix")]
        m: Option<[[f64; D]; D]>,
        #[serde(with = "super::vectors")]
        all: Vec<[f64; D]>,
    }

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct ConcreteOptions {
        #[serde(default)]
        v: Option<[f64; 2]>,
        #[serde(default)]
        m: Option<[[f64; 2]; 2]>,
        all: Vec<[f64; 2]>,
    }

    #[test]
    fn options_and_lists_are_serdes_own_json() {
        for (v, m) in [
            (None, None),
            (Some([0.5, -2.0]), Some([[1.0, 0.1], [0.1, 2.0]])),
        ] {
            let all = vec![[1.0, 2.0], [3.0, 4.5]];
            let g = GenericOptions::<2> {
                v,
                m,
                all: all.clone(),
            };
            let c = ConcreteOptions { v, m, all };
            let text = serde_json::to_string(&g).unwrap();
            assert_eq!(text, serde_json::to_string(&c).unwrap());
            assert_eq!(serde_json::from_str::<GenericOptions<2>>(&text).unwrap(), g);
        }
        // A missing optional field reads as `None`, as serde's own does.
        let g: GenericOptions<3> = serde_json::from_str(r#"{"all":[[1,2,3]]}"#).unwrap();
        assert_eq!((g.v, g.m, g.all), (None, None, vec![[1.0, 2.0, 3.0]]));
        assert!(serde_json::from_str::<GenericOptions<3>>(r#"{"all":[[1,2]]}"#).is_err());
    }

    #[test]
    fn the_json_is_serdes_own_array_json() {
        let g = Generic::<2> {
            v: [1.0, -0.25],
            m: [[3.5, f64::NAN], [1e-300, 0.1]],
        };
        let c = Concrete { v: g.v, m: g.m };
        let (a, b) = (
            serde_json::to_string(&g).unwrap(),
            serde_json::to_string(&c).unwrap(),
        );
        assert_eq!(a, b);
        assert_eq!(a, r#"{"v":[1.0,-0.25],"m":[[3.5,null],[1e-300,0.1]]}"#);
        assert_eq!(
            serde_json::to_string_pretty(&g).unwrap(),
            serde_json::to_string_pretty(&c).unwrap()
        );
        let text = r#"{"v":[1.0,2.0,3.0],"m":[[1,0,0],[0,1,0],[0,0,1]]}"#;
        let g3: Generic<3> = serde_json::from_str(text).unwrap();
        assert_eq!(g3.v, [1.0, 2.0, 3.0]);
        assert_eq!(g3.m[2], [0.0, 0.0, 1.0]);
        assert_eq!(
            serde_json::from_str::<Generic<3>>(&serde_json::to_string(&g3).unwrap()).unwrap(),
            g3
        );
        // Wrong lengths are errors, as for serde's arrays.
        for bad in [
            r#"{"v":[1.0,2.0],"m":[[1,0,0],[0,1,0],[0,0,1]]}"#,
            r#"{"v":[1.0,2.0,3.0,4.0],"m":[[1,0,0],[0,1,0],[0,0,1]]}"#,
            r#"{"v":[1.0,2.0,3.0],"m":[[1,0,0],[0,1],[0,0,1]]}"#,
        ] {
            assert!(serde_json::from_str::<Generic<3>>(bad).is_err(), "{bad}");
        }
    }
}
