//! A recorded message as CSV cells: a serde serializer that flattens a struct of scalars,
//! options, unit enums and arrays into (column, cell) pairs, in field order, arrays as
//! `x_m_0`, `x_m_1`, …, floats in Rust's shortest round-trip form (module `export` writes
//! them; module `units` names their columns).

use std::fmt::{self, Write as _};

use serde::Serialize;
use serde::ser::{self, Impossible};

use super::error::FlattenError;

/// Flattens a struct of scalars, options, unit enums and arrays into (column, cell) pairs.
pub(crate) fn flatten_into<T: Serialize>(
    v: &T,
    prefix: &str,
    out: &mut Vec<(String, String)>,
) -> Result<(), FlattenError> {
    v.serialize(Leaf { name: prefix.to_string(), out, top: true })
}

impl ser::Error for FlattenError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        FlattenError(msg.to_string())
    }
}

/// Serializer of one value under column name `name`.
struct Leaf<'a> {
    name: String,
    out: &'a mut Vec<(String, String)>,
    /// The top-level struct: its fields take the prefix with no separator.
    top: bool,
}

impl Leaf<'_> {
    fn put(self, v: String) -> Result<(), FlattenError> {
        self.out.push((self.name, v));
        Ok(())
    }
    fn child(&mut self, key: &str) -> Leaf<'_> {
        let name = if self.top { format!("{}{key}", self.name) } else { format!("{}_{key}", self.name) };
        Leaf { name, out: self.out, top: false }
    }
}

fn float(v: f64) -> String {
    // {:?} is the shortest text that parses back to the same f64 ("0.1", "1e-7", "NaN").
    let mut s = String::new();
    let _ = write!(s, "{v:?}");
    s
}

macro_rules! unsupported {
    ($($f:ident($($t:ty),*)),* $(,)?) => {$(
        fn $f(self, $(_: $t),*) -> Result<(), FlattenError> {
            Err(FlattenError(format!("{}: cannot flatten a {} into CSV", self.name, stringify!($f))))
        }
    )*};
}

impl<'a> ser::Serializer for Leaf<'a> {
    type Ok = ();
    type Error = FlattenError;
    type SerializeSeq = Seq<'a>;
    type SerializeTuple = Seq<'a>;
    type SerializeTupleStruct = Impossible<(), FlattenError>;
    type SerializeTupleVariant = Impossible<(), FlattenError>;
    type SerializeMap = Impossible<(), FlattenError>;
    type SerializeStruct = Struct<'a>;
    type SerializeStructVariant = Impossible<(), FlattenError>;

    fn serialize_bool(self, v: bool) -> Result<(), FlattenError> {
        self.put(v.to_string())
    }
    fn serialize_i8(self, v: i8) -> Result<(), FlattenError> {
        self.put(v.to_string())
    }
    fn serialize_i16(self, v: i16) -> Result<(), FlattenError> {
        self.put(v.to_string())
    }
    fn serialize_i32(self, v: i32) -> Result<(), FlattenError> {
        self.put(v.to_string())
    }
    fn serialize_i64(self, v: i64) -> Result<(), FlattenError> {
        self.put(v.to_string())
    }
    fn serialize_u8(self, v: u8) -> Result<(), FlattenError> {
        self.put(v.to_string())
    }
    fn serialize_u16(self, v: u16) -> Result<(), FlattenError> {
        self.put(v.to_string())
    }
    fn serialize_u32(self, v: u32) -> Result<(), FlattenError> {
        self.put(v.to_string())
    }
    fn serialize_u64(self, v: u64) -> Result<(), FlattenError> {
        self.put(v.to_string())
    }
    fn serialize_f32(self, v: f32) -> Result<(), FlattenError> {
        self.put(float(f64::from(v)))
    }
    fn serialize_f64(self, v: f64) -> Result<(), FlattenError> {
        self.put(float(v))
    }
    fn serialize_char(self, v: char) -> Result<(), FlattenError> {
        self.put(v.to_string())
    }
    fn serialize_str(self, v: &str) -> Result<(), FlattenError> {
        self.put(v.to_string())
    }
    fn serialize_none(self) -> Result<(), FlattenError> {
        self.put(String::new())
    }
    fn serialize_some<T: ?Sized + Serialize>(self, v: &T) -> Result<(), FlattenError> {
        v.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), FlattenError> {
        self.put(String::new())
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<(), FlattenError> {
        self.put(String::new())
    }
    fn serialize_unit_variant(self, _: &'static str, _: u32, variant: &'static str) -> Result<(), FlattenError> {
        self.put(variant.to_string())
    }
    fn serialize_newtype_struct<T: ?Sized + Serialize>(self, _: &'static str, v: &T) -> Result<(), FlattenError> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<(), FlattenError> {
        Err(FlattenError(format!("{}: cannot flatten an enum with data into CSV", self.name)))
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Seq<'a>, FlattenError> {
        Ok(Seq { name: self.name, out: self.out, i: 0 })
    }
    fn serialize_tuple(self, _: usize) -> Result<Seq<'a>, FlattenError> {
        Ok(Seq { name: self.name, out: self.out, i: 0 })
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Struct<'a>, FlattenError> {
        Ok(Struct { leaf: self })
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Self::SerializeTupleStruct, FlattenError> {
        Err(FlattenError(format!("{}: cannot flatten a tuple struct into CSV", self.name)))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, FlattenError> {
        Err(FlattenError(format!("{}: cannot flatten an enum with data into CSV", self.name)))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, FlattenError> {
        Err(FlattenError(format!("{}: cannot flatten a map into CSV", self.name)))
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, FlattenError> {
        Err(FlattenError(format!("{}: cannot flatten an enum with data into CSV", self.name)))
    }
    unsupported!(serialize_bytes(&[u8]));
}

struct Seq<'a> {
    name: String,
    out: &'a mut Vec<(String, String)>,
    i: usize,
}

impl Seq<'_> {
    fn element<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), FlattenError> {
        let name = format!("{}_{}", self.name, self.i);
        self.i += 1;
        v.serialize(Leaf { name, out: self.out, top: false })
    }
}

impl ser::SerializeSeq for Seq<'_> {
    type Ok = ();
    type Error = FlattenError;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), FlattenError> {
        self.element(v)
    }
    fn end(self) -> Result<(), FlattenError> {
        Ok(())
    }
}

impl ser::SerializeTuple for Seq<'_> {
    type Ok = ();
    type Error = FlattenError;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), FlattenError> {
        self.element(v)
    }
    fn end(self) -> Result<(), FlattenError> {
        Ok(())
    }
}

struct Struct<'a> {
    leaf: Leaf<'a>,
}

impl ser::SerializeStruct for Struct<'_> {
    type Ok = ();
    type Error = FlattenError;
    fn serialize_field<T: ?Sized + Serialize>(&mut self, key: &'static str, v: &T) -> Result<(), FlattenError> {
        v.serialize(self.leaf.child(key))
    }
    /// A field the message leaves out this tick (no value, a float with no number: module
    /// `types`) keeps its column, empty, so every row has the columns of the first.
    fn skip_field(&mut self, key: &'static str) -> Result<(), FlattenError> {
        self.leaf.child(key).put(String::new())
    }
    fn end(self) -> Result<(), FlattenError> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize)]
    struct Inner {
        a: f64,
    }
    #[derive(Serialize)]
    struct T {
        tick: u64,
        x_m: Vec<f64>,
        o: Option<f64>,
        s: String,
        inner: Inner,
    }

    #[test]
    fn flattens_in_field_order() {
        let mut out = Vec::new();
        let t = T { tick: 3, x_m: vec![0.1, 1e-7], o: None, s: "a,b".into(), inner: Inner { a: f64::NAN } };
        flatten_into(&t, "p_", &mut out).unwrap();
        let names: Vec<&str> = out.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["p_tick", "p_x_m_0", "p_x_m_1", "p_o", "p_s", "p_inner_a"]);
        let vals: Vec<&str> = out.iter().map(|(_, v)| v.as_str()).collect();
        assert_eq!(vals, ["3", "0.1", "1e-7", "", "a,b", "NaN"]);
    }
}
