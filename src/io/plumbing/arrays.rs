//! Small conversions from Arrow arrays to plain values, with the accepted
//! types spelled out for error messages.

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int32Type, Int64Type};
use arrow_array::{Array, ArrayRef};
use arrow_schema::DataType;

/// Is this a floating or integer scalar type we read as f64?
pub fn is_numeric(t: &DataType) -> bool {
    matches!(t, DataType::Float32 | DataType::Float64 | DataType::Int32 | DataType::Int64)
}

pub fn is_string(t: &DataType) -> bool {
    matches!(t, DataType::Utf8 | DataType::LargeUtf8 | DataType::Utf8View)
}

/// Element type of a list column, if it is one.
pub fn list_item(t: &DataType) -> Option<&DataType> {
    match t {
        DataType::List(f) | DataType::LargeList(f) => Some(f.data_type()),
        _ => None,
    }
}

/// Numeric array to f64, nulls as NaN.
pub fn to_f64(a: &dyn Array) -> Option<Vec<f64>> {
    fn conv<T: arrow_array::ArrowPrimitiveType>(a: &dyn Array, cast: impl Fn(T::Native) -> f64) -> Vec<f64> {
        let p = a.as_primitive::<T>();
        if p.null_count() == 0 {
            // The common case, as one vectorised pass over the values (a
            // test of the validity bitmap per value was 6 % of a fleet job).
            return p.values().iter().map(|&v| cast(v)).collect();
        }
        (0..p.len()).map(|i| if p.is_null(i) { f64::NAN } else { cast(p.value(i)) }).collect()
    }
    Some(match a.data_type() {
        DataType::Float64 => conv::<Float64Type>(a, |v| v),
        DataType::Float32 => conv::<Float32Type>(a, |v| v as f64),
        DataType::Int32 => conv::<Int32Type>(a, |v| v as f64),
        DataType::Int64 => conv::<Int64Type>(a, |v| v as f64),
        _ => return None,
    })
}

/// Row `i` of a list column as f64 values (`None` when the row is null).
pub fn list_row_f64(a: &dyn Array, i: usize) -> Option<Vec<f64>> {
    to_f64(list_row(a, i)?.as_ref())
}

/// Row `i` of a list column (`None` when the row is null or `a` is no list).
fn list_row(a: &dyn Array, i: usize) -> Option<ArrayRef> {
    if a.is_null(i) {
        return None;
    }
    match a.data_type() {
        DataType::List(_) => Some(a.as_list::<i32>().value(i)),
        DataType::LargeList(_) => Some(a.as_list::<i64>().value(i)),
        _ => None,
    }
}

/// Row `i` of a string column.
pub fn string_at(a: &dyn Array, i: usize) -> Option<String> {
    if a.is_null(i) {
        return None;
    }
    Some(match a.data_type() {
        DataType::Utf8 => a.as_string::<i32>().value(i).to_string(),
        DataType::LargeUtf8 => a.as_string::<i64>().value(i).to_string(),
        DataType::Utf8View => a.as_string_view().value(i).to_string(),
        _ => return None,
    })
}

/// Borrowed view of a string column of any of Arrow's string types.
pub enum Strings<'a> {
    Utf8(&'a arrow_array::StringArray),
    Large(&'a arrow_array::LargeStringArray),
    View(&'a arrow_array::StringViewArray),
}

impl<'a> Strings<'a> {
    pub fn of(a: &'a dyn Array) -> Option<Self> {
        Some(match a.data_type() {
            DataType::Utf8 => Strings::Utf8(a.as_string::<i32>()),
            DataType::LargeUtf8 => Strings::Large(a.as_string::<i64>()),
            DataType::Utf8View => Strings::View(a.as_string_view()),
            _ => return None,
        })
    }

    /// Row `i`, without allocating (`None` when null).
    pub fn get(&self, i: usize) -> Option<&'a str> {
        match self {
            Strings::Utf8(a) => (!a.is_null(i)).then(|| a.value(i)),
            Strings::Large(a) => (!a.is_null(i)).then(|| a.value(i)),
            Strings::View(a) => (!a.is_null(i)).then(|| a.value(i)),
        }
    }
}
