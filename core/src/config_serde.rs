//! The configuration types as serde data (feature `serde`, off by default: for host tools such
//! as an override file; the firmware never needs it).
//!
//! Each configuration struct is a map whose keys are its field names, with unknown keys refused;
//! each enum is the kebab-case name of its variant (`"tracker-and-optimizer"`); a matrix is a list:
//! a vector (one row or one column) the list of its entries, any other matrix the list of its
//! rows. On reading, a matrix may also be given in short:
//!
//! | given | square matrix | vector |
//! |---|---|---|
//! | a number `s` | `s I` | every entry `s` |
//! | a list of numbers | the diagonal | the entries |
//! | a list of rows | the rows | the rows |
//!
//! so that `state_weight = 25.0`, `state_weight = [1, 25, 25, 100, 100]` and the full rows all
//! read as a matrix. A list of the wrong length is refused with its length and the one expected.

use core::fmt;
use core::marker::PhantomData;

use nalgebra::SMatrix;
use serde::de::{self, DeserializeOwned, DeserializeSeed, IntoDeserializer, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::Scalar;

/// A scalar a configuration can be written and read in (`f32`, `f64`).
pub trait ConfigScalar: Scalar + Serialize + DeserializeOwned {}

impl<T: Scalar + Serialize + DeserializeOwned> ConfigScalar for T {}

/// True for a matrix of one row or one column, written as the plain list of its entries.
const fn is_vector(rows: usize, columns: usize) -> bool {
    rows == 1 || columns == 1
}

/// A matrix written as a list (see the [module docs](self)).
struct AsList<'a, T, const R: usize, const C: usize>(&'a SMatrix<T, R, C>);

impl<T: ConfigScalar, const R: usize, const C: usize> Serialize for AsList<'_, T, R, C> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if is_vector(R, C) {
            s.collect_seq(self.0.iter())
        } else {
            s.collect_seq((0..R).map(|row| RowOf(self.0, row)))
        }
    }
}

/// One row of a matrix, written as the list of its entries.
struct RowOf<'a, T, const R: usize, const C: usize>(&'a SMatrix<T, R, C>, usize);

impl<T: ConfigScalar, const R: usize, const C: usize> Serialize for RowOf<'_, T, R, C> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq((0..C).filter_map(|column| self.0.get((self.1, column))))
    }
}

/// A number read as `T` (through serde's own conversion from `f64`).
fn number<T: ConfigScalar, E: de::Error>(v: f64) -> Result<T, E> {
    T::deserialize(IntoDeserializer::<E>::into_deserializer(v))
}

/// Reads a matrix in any of the forms of the [module docs](self).
struct MatrixVisitor<T, const R: usize, const C: usize>(PhantomData<T>);

impl<T, const R: usize, const C: usize> MatrixVisitor<T, R, C> {
    /// Entries of a list of numbers: all of them for a vector, the diagonal for a square matrix.
    const NUMBERS: usize = if is_vector(R, C) { R * C } else { R };
}

impl<'de, T: ConfigScalar, const R: usize, const C: usize> Visitor<'de> for MatrixVisitor<T, R, C> {
    type Value = SMatrix<T, R, C>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if is_vector(R, C) {
            write!(f, "a number or a list of {} numbers", R * C)
        } else if R == C {
            write!(f, "a number (times I), a diagonal of {R} numbers or {R} rows of {C} numbers")
        } else {
            write!(f, "{R} rows of {C} numbers")
        }
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<Self::Value, E> {
        let s: T = number(v)?;
        if R == C {
            Ok(SMatrix::<T, R, C>::identity().map(|x| x * s))
        } else if is_vector(R, C) {
            Ok(SMatrix::<T, R, C>::from_element(s))
        } else {
            Err(E::invalid_type(de::Unexpected::Float(v), &self))
        }
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<Self::Value, E> {
        self.visit_f64(v as f64)
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<Self::Value, E> {
        self.visit_f64(v as f64)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut m = SMatrix::<T, R, C>::zeros();
        let (mut numbers, mut rows) = (0usize, 0usize);
        while let Some(element) = seq.next_element_seed(ElementSeed::<T, C>(PhantomData))? {
            match element {
                Element::Number(x) => {
                    let slot =
                        if is_vector(R, C) { m.get_mut(numbers) } else { m.get_mut((numbers, numbers)) };
                    if let Some(slot) = slot {
                        *slot = x;
                    }
                    numbers += 1;
                }
                Element::Row(row) => {
                    if rows < R {
                        m.set_row(rows, &row);
                    }
                    rows += 1;
                }
            }
        }
        match (numbers, rows) {
            (0, r) if r == R => Ok(m),
            (0, r) => Err(de::Error::invalid_length(r, &self)),
            (n, 0) if n == Self::NUMBERS && (is_vector(R, C) || R == C) => Ok(m),
            (n, 0) => Err(de::Error::invalid_length(n, &self)),
            _ => Err(de::Error::custom("a matrix is a list of numbers or a list of rows, not both")),
        }
    }
}

/// One element of a matrix's list: a number or a row.
enum Element<T, const C: usize> {
    Number(T),
    Row(SMatrix<T, 1, C>),
}

/// Reads an [`Element`] of a matrix with C columns.
struct ElementSeed<T, const C: usize>(PhantomData<T>);

impl<'de, T: ConfigScalar, const C: usize> DeserializeSeed<'de> for ElementSeed<T, C> {
    type Value = Element<T, C>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de, T: ConfigScalar, const C: usize> Visitor<'de> for ElementSeed<T, C> {
    type Value = Element<T, C>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "a number or a row of {C} numbers")
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<Self::Value, E> {
        Ok(Element::Number(number(v)?))
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<Self::Value, E> {
        self.visit_f64(v as f64)
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<Self::Value, E> {
        self.visit_f64(v as f64)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut row = SMatrix::<T, 1, C>::zeros();
        let mut len = 0usize;
        while let Some(v) = seq.next_element::<f64>()? {
            if let Some(slot) = row.get_mut(len) {
                *slot = number(v)?;
            }
            len += 1;
        }
        if len == C { Ok(Element::Row(row)) } else { Err(de::Error::invalid_length(len, &self)) }
    }
}

/// `#[serde(with = "crate::config_serde::matrix")]` for an `SMatrix` field.
pub(crate) mod matrix {
    use super::*;

    pub(crate) fn serialize<T: ConfigScalar, const R: usize, const C: usize, S: Serializer>(
        m: &SMatrix<T, R, C>,
        s: S,
    ) -> Result<S::Ok, S::Error> {
        AsList(m).serialize(s)
    }

    pub(crate) fn deserialize<'de, T: ConfigScalar, const R: usize, const C: usize, D: Deserializer<'de>>(
        d: D,
    ) -> Result<SMatrix<T, R, C>, D::Error> {
        d.deserialize_any(MatrixVisitor::<T, R, C>(PhantomData))
    }
}

/// `#[serde(default, with = "crate::config_serde::optional_matrix")]` for an `Option<SMatrix>`
/// field: absent (or `None` when written, which TOML leaves out) is `None`.
pub(crate) mod optional_matrix {
    use super::*;

    pub(crate) fn serialize<T: ConfigScalar, const R: usize, const C: usize, S: Serializer>(
        m: &Option<SMatrix<T, R, C>>,
        s: S,
    ) -> Result<S::Ok, S::Error> {
        match m {
            Some(m) => s.serialize_some(&AsList(m)),
            None => s.serialize_none(),
        }
    }

    pub(crate) fn deserialize<'de, T: ConfigScalar, const R: usize, const C: usize, D: Deserializer<'de>>(
        d: D,
    ) -> Result<Option<SMatrix<T, R, C>>, D::Error> {
        struct Present<T, const R: usize, const C: usize>(SMatrix<T, R, C>);
        impl<'de, T: ConfigScalar, const R: usize, const C: usize> Deserialize<'de> for Present<T, R, C> {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                super::matrix::deserialize(d).map(Present)
            }
        }
        Ok(Option::<Present<T, R, C>>::deserialize(d)?.map(|m| m.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::de::value::{Error, F64Deserializer, SeqDeserializer};

    fn read<const R: usize, const C: usize>(entries: &[f64]) -> Result<SMatrix<f64, R, C>, Error> {
        matrix::deserialize(SeqDeserializer::<_, Error>::new(entries.iter().copied()))
    }

    #[test]
    fn a_number_is_a_multiple_of_the_identity_or_every_entry_of_a_vector() {
        let number = || F64Deserializer::<Error>::new(-2.0);
        let square: SMatrix<f64, 2, 2> = matrix::deserialize(number()).unwrap();
        assert_eq!(square, SMatrix::<f64, 2, 2>::new(-2.0, 0.0, 0.0, -2.0));
        let row: SMatrix<f64, 1, 3> = matrix::deserialize(number()).unwrap();
        assert_eq!(row, SMatrix::<f64, 1, 3>::new(-2.0, -2.0, -2.0));
        assert!(matrix::deserialize::<f64, 2, 3, _>(number()).is_err(), "2 x 3 is neither");
    }

    #[test]
    fn a_list_is_a_diagonal_or_the_entries_of_a_vector_of_its_length() {
        assert_eq!(read::<2, 2>(&[1.0, 4.0]).unwrap(), SMatrix::<f64, 2, 2>::new(1.0, 0.0, 0.0, 4.0));
        assert_eq!(read::<3, 1>(&[1.0, 2.0, 3.0]).unwrap(), SMatrix::<f64, 3, 1>::new(1.0, 2.0, 3.0));
        assert_eq!(read::<1, 1>(&[5.0]).unwrap()[0], 5.0);
        assert!(read::<2, 2>(&[1.0, 2.0, 3.0, 4.0]).is_err(), "a flat list of a square matrix's entries");
        assert!(read::<3, 1>(&[1.0, 2.0]).is_err());
        assert!(read::<1, 2>(&[]).is_err());
    }
}
