//! A result set's id: its UTC time, this host's name and 32 random bits,
//! `20261218T102227Z-node7-3f9a01c2`, unique across hosts and pid
//! namespaces (where every job may be pid 1); clean-up removes only entries
//! with names of this exact shape.

use std::fs::File;
use std::io::Read;
use std::time::SystemTime;

/// This machine's name, as set ids carry it (letters, digits, `.` and `-` only).
fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is writable for its length.
    let ok = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } == 0;
    let raw = if ok {
        String::from_utf8_lossy(&buf[..buf.iter().position(|&b| b == 0).unwrap_or(buf.len())]).into_owned()
    } else {
        String::new()
    };
    let clean: String = raw.chars().filter(|c| c.is_ascii_alphanumeric() || *c == '.' || *c == '-').take(64).collect();
    if clean.is_empty() {
        "host".into()
    } else {
        clean
    }
}

/// 32 random bits (the kernel's, or a hash of time and process where that fails).
fn random_u32() -> u32 {
    let mut b = [0u8; 4];
    if File::open("/dev/urandom").and_then(|mut f| f.read_exact(&mut b)).is_ok() {
        return u32::from_le_bytes(b);
    }
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u128(SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_nanos()));
    h.write_u32(std::process::id());
    h.finish() as u32
}

/// A set id: UTC time, host and a random part, `20261218T102227Z-node7-3f9a01c2`
/// (unique across hosts and pid namespaces, where every job may be pid 1).
pub(super) fn new_set_id() -> String {
    let secs = SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z-{}-{:08x}", rem / 3600, rem % 3600 / 60, rem % 60, host_name(), random_u32())
}

/// Whether `name` is a set id this module makes (and so may be cleaned up).
pub fn is_set_id(name: &str) -> bool {
    let b = name.as_bytes();
    let digits = |r: std::ops::Range<usize>| b.get(r).is_some_and(|s| s.iter().all(u8::is_ascii_digit));
    if !(digits(0..8) && b.get(8) == Some(&b'T') && digits(9..15) && b.get(15..17) == Some(b"Z-")) {
        return false;
    }
    let Some((host, random)) = name[17..].rsplit_once('-') else { return false };
    !host.is_empty()
        && host.bytes().all(|c| c.is_ascii_alphanumeric() || c == b'.' || c == b'-')
        && random.len() == 8
        && random.bytes().all(|c| c.is_ascii_digit() || (b'a'..=b'f').contains(&c))
}

/// The name a staging directory is made under before it is renamed to its
/// set id (`.<set id>.new`: no set id, so clean-up passes it by while young).
pub(super) fn claim_name(set_id: &str) -> String {
    format!(".{set_id}.new")
}

/// The set id of a staging directory not yet renamed into place, if `name` is one.
///
/// ```
/// use trri::io::results::set_id::claimed_set_id;
/// assert_eq!(claimed_set_id(".20261218T102227Z-node7-3f9a01c2.new"), Some("20261218T102227Z-node7-3f9a01c2"));
/// assert_eq!(claimed_set_id("20261218T102227Z-node7-3f9a01c2"), None);
/// assert_eq!(claimed_set_id(".photos.new"), None);
/// ```
pub fn claimed_set_id(name: &str) -> Option<&str> {
    name.strip_prefix('.').and_then(|n| n.strip_suffix(".new")).filter(|id| is_set_id(id))
}
