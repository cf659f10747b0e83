//! The float check of a decoded snapshot: one pass over every float of the body, through its
//! `Serialize` implementation (the same field list that wrote it), so that no field can be
//! forgotten when the state grows.
//!
//! Every float of an env's state is finite, save the closest-approach distances, which are
//! +infinity while no pair came within reach ([`INFINITE_FIELDS`]); distances, clocks and the
//! metrics' integrals are not negative ([`NON_NEGATIVE_FIELDS`]). A NaN or an infinity
//! anywhere else (in the cached geometry reused while a world is `sensed`, the perception
//! arrays, the metric accumulators, the outputs, ...) would be stepped into NaN observations,
//! rewards and summaries, so the loader refuses it and names the field.

use std::fmt::{self, Display};

use serde::ser::{self, Serialize};

/// Fields (by their innermost name) whose floats may be +infinity: a closest approach when
/// no pair came within the neighbour-search cell ([`crate::metrics::AgentMetrics`],
/// [`crate::env::Outputs::min_distance`], a world's last step).
const INFINITE_FIELDS: [&str; 2] = ["min_distance", "step_min_distance"];

/// Fields (by their innermost name) that cannot be negative: distances, clocks and the
/// metrics' integrals (a negative one would make a summary's square root NaN).
const NON_NEGATIVE_FIELDS: [&str; 10] = [
    "min_distance",
    "step_min_distance",
    "range",
    "time",
    "effort_l1",
    "effort_l2",
    "effort_excess",
    "tracking_sq",
    "tracking_time",
    "filter_correction",
];

/// The first float in `value` that its field does not allow (a NaN, an infinity outside
/// [`INFINITE_FIELDS`], a negative value in [`NON_NEGATIVE_FIELDS`]), with its path, as
/// "`worlds[0].metrics[3][0].effort_l2 = NaN`, where the state must be finite".
pub(super) fn first_bad_float<T: Serialize>(value: &T) -> Option<String> {
    let mut walker = Walker { path: Vec::new() };
    value.serialize(&mut walker).err().map(|Found(path)| path)
}

/// One step of the path to a float.
enum Segment {
    Field(&'static str),
    Index(usize),
}

struct Walker {
    path: Vec<Segment>,
}

/// The walk stopped at a float that is not allowed: its path and value.
#[derive(Debug)]
struct Found(String);

impl Display for Found {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Found {}

impl ser::Error for Found {
    fn custom<M: Display>(message: M) -> Self {
        Found(message.to_string())
    }
}

impl Walker {
    fn float(&self, value: f64) -> Result<(), Found> {
        let field = self.path.iter().rev().find_map(|s| match s {
            Segment::Field(name) => Some(*name),
            Segment::Index(_) => None,
        });
        let named = |list: &[&str]| field.is_some_and(|name| list.contains(&name));
        let rule = if value.is_nan() || (value.is_infinite() && !named(&INFINITE_FIELDS)) {
            "where the state must be finite"
        } else if value < 0.0 && named(&NON_NEGATIVE_FIELDS) {
            "where it cannot be negative"
        } else {
            return Ok(());
        };
        let mut path = String::new();
        for segment in &self.path {
            match segment {
                Segment::Field(name) if path.is_empty() => path.push_str(name),
                Segment::Field(name) => path.push_str(&format!(".{name}")),
                Segment::Index(k) => path.push_str(&format!("[{k}]")),
            }
        }
        Err(Found(format!("`{path} = {value}`, {rule}")))
    }

    fn inside<T: Serialize + ?Sized>(&mut self, at: Segment, value: &T) -> Result<(), Found> {
        self.path.push(at);
        let result = value.serialize(&mut *self);
        self.path.pop();
        result
    }
}

/// The elements of a sequence, tuple or map, counted for their path.
struct Elements<'a> {
    walker: &'a mut Walker,
    next: usize,
}

impl Elements<'_> {
    fn element<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), Found> {
        self.next += 1;
        self.walker.inside(Segment::Index(self.next - 1), value)
    }
}

/// Serializer methods that record nothing (integers, flags, text).
macro_rules! ignored {
    ($($method:ident: $ty:ty),+) => {
        $(fn $method(self, _: $ty) -> Result<(), Found> { Ok(()) })+
    };
}

impl<'a> ser::Serializer for &'a mut Walker {
    type Ok = ();
    type Error = Found;
    type SerializeSeq = Elements<'a>;
    type SerializeTuple = Elements<'a>;
    type SerializeTupleStruct = Elements<'a>;
    type SerializeTupleVariant = Elements<'a>;
    type SerializeMap = Elements<'a>;
    type SerializeStruct = &'a mut Walker;
    type SerializeStructVariant = &'a mut Walker;

    ignored!(serialize_bool: bool, serialize_i8: i8, serialize_i16: i16, serialize_i32: i32,
        serialize_i64: i64, serialize_i128: i128, serialize_u8: u8, serialize_u16: u16,
        serialize_u32: u32, serialize_u64: u64, serialize_u128: u128, serialize_char: char,
        serialize_str: &str, serialize_bytes: &[u8], serialize_unit_struct: &'static str);

    fn serialize_f32(self, value: f32) -> Result<(), Found> {
        self.float(f64::from(value))
    }
    fn serialize_f64(self, value: f64) -> Result<(), Found> {
        self.float(value)
    }
    fn serialize_none(self) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, value: &T) -> Result<(), Found> {
        value.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_unit_variant(self, _: &'static str, _: u32, _: &'static str) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        value: &T,
    ) -> Result<(), Found> {
        value.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        value: &T,
    ) -> Result<(), Found> {
        self.inside(Segment::Field(variant), value)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Elements<'a>, Found> {
        Ok(Elements {
            walker: self,
            next: 0,
        })
    }
    fn serialize_tuple(self, len: usize) -> Result<Elements<'a>, Found> {
        self.serialize_seq(Some(len))
    }
    fn serialize_tuple_struct(self, _: &'static str, len: usize) -> Result<Elements<'a>, Found> {
        self.serialize_seq(Some(len))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        len: usize,
    ) -> Result<Elements<'a>, Found> {
        self.serialize_seq(Some(len))
    }
    fn serialize_map(self, len: Option<usize>) -> Result<Elements<'a>, Found> {
        self.serialize_seq(len)
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self, Found> {
        Ok(self)
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<Self, Found> {
        self.path.push(Segment::Field(variant));
        Ok(self)
    }
}

impl ser::SerializeStruct for &mut Walker {
    type Ok = ();
    type Error = Found;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        name: &'static str,
        value: &T,
    ) -> Result<(), Found> {
        self.inside(Segment::Field(name), value)
    }
    fn end(self) -> Result<(), Found> {
        Ok(())
    }
}

impl ser::SerializeStructVariant for &mut Walker {
    type Ok = ();
    type Error = Found;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        name: &'static str,
        value: &T,
    ) -> Result<(), Found> {
        self.inside(Segment::Field(name), value)
    }
    fn end(self) -> Result<(), Found> {
        // The variant's name, pushed by `serialize_struct_variant`.
        self.path.pop();
        Ok(())
    }
}

/// The compound kinds that are walked element by element.
macro_rules! elements {
    ($($kind:ident: $method:ident),+) => {
        $(impl ser::$kind for Elements<'_> {
            type Ok = ();
            type Error = Found;
            fn $method<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), Found> {
                self.element(value)
            }
            fn end(self) -> Result<(), Found> {
                Ok(())
            }
        })+
    };
}

elements!(SerializeSeq: serialize_element, SerializeTuple: serialize_element,
    SerializeTupleStruct: serialize_field, SerializeTupleVariant: serialize_field);

impl ser::SerializeMap for Elements<'_> {
    type Ok = ();
    type Error = Found;
    fn serialize_key<T: Serialize + ?Sized>(&mut self, key: &T) -> Result<(), Found> {
        key.serialize(&mut *self.walker)
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), Found> {
        self.element(value)
    }
    fn end(self) -> Result<(), Found> {
        Ok(())
    }
}
