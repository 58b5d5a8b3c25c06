//! Helpers shared by the integration tests: a deterministic generator of
//! test values and scratch files.
#![allow(dead_code)]

use std::path::PathBuf;

use amb_mdf::DataType;

/// SplitMix64: a small deterministic generator (no dependency).
pub struct Rng(pub u64);

impl Rng {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// A uniform integer in `lo..=hi`.
    pub fn range_i128(&mut self, lo: i128, hi: i128) -> i128 {
        let span = (hi - lo + 1) as u128;
        let r = (u128::from(self.next_u64()) << 64 | u128::from(self.next_u64())) % span;
        lo + r as i128
    }

    /// A value that a channel of type `t` stores exactly: random bit
    /// patterns for the floats (f32 without NaN, whose payload a
    /// conversion may change), random integers over the whole range
    /// (rounded to the f64 below them for 64-bit types).
    pub fn value(&mut self, t: DataType) -> f64 {
        match t {
            DataType::F64 => f64::from_bits(self.next_u64()),
            DataType::F32 => loop {
                let f = f32::from_bits(self.next_u64() as u32);
                if !f.is_nan() {
                    break f64::from(f);
                }
            },
            _ => {
                let (lo, hi) = int_range(t);
                // mostly spread over the whole range, sometimes small
                let (lo, hi) = if self.next_u64().is_multiple_of(4) {
                    (lo.max(-1000), hi.min(1000))
                } else {
                    (lo, hi)
                };
                let v = self.range_i128(lo, hi) as f64;
                // 64-bit extremes round up to 2^63 / 2^64: out of range
                if v > largest_below(t) {
                    largest_below(t)
                } else {
                    v
                }
            }
        }
    }
}

/// The integer range of an integer type.
pub fn int_range(t: DataType) -> (i128, i128) {
    match t {
        DataType::U8 => (0, u8::MAX.into()),
        DataType::U16 => (0, u16::MAX.into()),
        DataType::U32 => (0, u32::MAX.into()),
        DataType::U64 => (0, u64::MAX.into()),
        DataType::I8 => (i8::MIN.into(), i8::MAX.into()),
        DataType::I16 => (i16::MIN.into(), i16::MAX.into()),
        DataType::I32 => (i32::MIN.into(), i32::MAX.into()),
        DataType::I64 => (i64::MIN.into(), i64::MAX.into()),
        DataType::F64 | DataType::F32 => (0, 0),
    }
}

/// The largest f64 that the integer type holds.
pub fn largest_below(t: DataType) -> f64 {
    match t {
        DataType::U64 => 18_446_744_073_709_549_568.0, // 2^64 - 2048
        DataType::I64 => 9_223_372_036_854_774_784.0,  // 2^63 - 1024
        t => int_range(t).1 as f64,
    }
}

/// Edge values of each type, written first.
pub fn edges(t: DataType) -> Vec<f64> {
    match t {
        DataType::F64 => vec![
            f64::from_bits(1), // smallest subnormal
            -f64::from_bits(1),
            f64::from_bits(0x000f_ffff_ffff_ffff), // largest subnormal
            -0.0,
            0.0,
            1.0 / 3.0,
            1e300,
            -1e300,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            f64::EPSILON,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            f64::from_bits(0x7ff8_dead_beef_0001), // NaN with a payload
            f64::from_bits(0xfff0_0000_0000_0001), // negative signalling NaN
            std::f64::consts::PI,
            9_007_199_254_740_993.0, // 2^53 + 1 (rounds to 2^53)
        ],
        DataType::F32 => vec![
            f64::from(f32::from_bits(1)),
            -0.0,
            f64::from(1.0f32 / 3.0),
            f64::from(f32::MAX),
            f64::from(f32::MIN),
            f64::from(f32::MIN_POSITIVE),
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e300 * 1e300, // inf
        ],
        t => {
            let (lo, hi) = int_range(t);
            let mut v = vec![lo as f64, largest_below(t), 0.0, 1.0];
            if lo < 0 {
                v.push(-1.0);
            }
            if hi > 1 << 53 {
                v.extend([9_007_199_254_740_992.0, 9_007_199_254_740_991.0]);
            }
            v
        }
    }
}

/// A fresh scratch directory for test `name` under cargo's temporary
/// directory for integration tests.
pub fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("amb-mdf-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Asserts two value columns are bit-identical, naming the first
/// difference.
pub fn assert_bits(what: &str, got: &[f64], want: &[f64]) {
    assert_eq!(got.len(), want.len(), "{what}: number of values");
    if let Some(i) = (0..got.len()).find(|&i| got[i].to_bits() != want[i].to_bits()) {
        panic!(
            "{what}: record {i}: got {:?} ({:#018x}), wrote {:?} ({:#018x})",
            got[i],
            got[i].to_bits(),
            want[i],
            want[i].to_bits()
        );
    }
}
