//! Shards of a job: `--shard K/N` computes the runs whose key hashes to K of
//! N (the key is the run id, or a passthrough column with `--partition-by`),
//! so that N machines compute a season and `trri merge` joins their results
//! into exactly what one machine writes.

use std::fmt;

use arrow_array::{Array, ArrayRef};
use serde::{Deserialize, Serialize};

/// What decides a run's shard.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShardKey {
    RunId,
    /// A passthrough column (all runs of one district on one shard).
    Column(String),
}

/// Shard `k` of `n` (1-based).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub k: u32,
    pub n: u32,
    pub key: ShardKey,
}

impl Shard {
    /// Parses `K/N` (1 ≤ K ≤ N).
    ///
    /// ```
    /// use trri::shard::{Shard, ShardKey};
    /// assert_eq!(Shard::parse("2/3", ShardKey::RunId).unwrap().k, 2);
    /// assert!(Shard::parse("0/3", ShardKey::RunId).is_err());
    /// assert!(Shard::parse("4/3", ShardKey::RunId).is_err());
    /// ```
    pub fn parse(text: &str, key: ShardKey) -> Result<Self, String> {
        let bad = || format!("--shard {text}: give K/N with 1 ≤ K ≤ N, e.g. 2/3 (the second of three shards)");
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let (k, n): (u32, u32) = (k.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if k == 0 || k > n {
            return Err(bad());
        }
        Ok(Shard { k, n, key })
    }

    /// Whether a run whose key is `value` belongs to this shard.
    pub fn holds(&self, value: &str) -> bool {
        shard_of(value, self.n) == self.k
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.key {
            ShardKey::RunId => write!(f, "shard {}/{} by run_id", self.k, self.n),
            ShardKey::Column(c) => write!(f, "shard {}/{} by {c}", self.k, self.n),
        }
    }
}

/// The shard (1..=n) of a key: FNV-1a over its UTF-8 bytes, so that every
/// machine and every version agrees.
///
/// ```
/// assert_eq!(trri::shard::shard_of("R001-NB-0001", 1), 1);
/// let k = trri::shard::shard_of("R001-NB-0001", 3);
/// assert!((1..=3).contains(&k) && k == trri::shard::shard_of("R001-NB-0001", 3));
/// ```
pub fn shard_of(value: &str, n: u32) -> u32 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in value.as_bytes() {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    (h % u64::from(n.max(1))) as u32 + 1
}

/// Whether a column of this type can key shards ([`key_of`] reads it).
pub fn is_key_type(t: &arrow_schema::DataType) -> bool {
    use arrow_schema::DataType::*;
    matches!(t, Utf8 | LargeUtf8 | Int8 | Int16 | Int32 | Int64 | UInt8 | UInt16 | UInt32 | UInt64)
}

/// The key of a run from a passthrough value (a length-1 array): strings
/// as they are, integers in decimal, null as the empty string.
pub fn key_of(value: &ArrayRef) -> Result<String, String> {
    use arrow_array::cast::AsArray;
    use arrow_array::types::*;
    use arrow_schema::DataType::*;
    if value.is_null(0) {
        return Ok(String::new());
    }
    Ok(match value.data_type() {
        Utf8 => value.as_string::<i32>().value(0).to_string(),
        LargeUtf8 => value.as_string::<i64>().value(0).to_string(),
        Int8 => value.as_primitive::<Int8Type>().value(0).to_string(),
        Int16 => value.as_primitive::<Int16Type>().value(0).to_string(),
        Int32 => value.as_primitive::<Int32Type>().value(0).to_string(),
        Int64 => value.as_primitive::<Int64Type>().value(0).to_string(),
        UInt8 => value.as_primitive::<UInt8Type>().value(0).to_string(),
        UInt16 => value.as_primitive::<UInt16Type>().value(0).to_string(),
        UInt32 => value.as_primitive::<UInt32Type>().value(0).to_string(),
        UInt64 => value.as_primitive::<UInt64Type>().value(0).to_string(),
        other => return Err(format!("is {other}: a partition column must hold strings or integers")),
    })
}

/// A shard's record in `trri.config`: which shard, and each of its runs'
/// position in the job's input order (what `trri merge` orders runs by).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardRecord {
    #[serde(flatten)]
    pub shard: Shard,
    /// Per run, in the order of the shard's rows: its position among all the job's runs.
    pub ordinals: Vec<u64>,
}

/// A merged set's record: the shards it came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MergedRecord {
    pub n: u32,
    pub key: ShardKey,
    pub shards: Vec<String>,
}
