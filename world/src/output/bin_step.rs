//! One step of `trajectory.bin` ([`super::BinStep`]) encoded straight into
//! the file's gathered bytes: the very bytes `bincode::serde` writes with
//! `config::standard()` (little-endian, variable-length integers), without
//! first collecting the rows into a vector and without one `write` call
//! per field. A test checks the bytes against bincode's own.
//!
//! Very big flocks encode their rows on every core, in chunks whose bytes
//! are appended in robot order: the same bytes either way. (Below
//! [`PARALLEL_ROWS`] the rows are encoded faster than the pool is woken and
//! the chunks copied.)

/// Robots per chunk when the rows are encoded in parallel.
const CHUNK: usize = 1024;

/// Steps of at least this many rows are encoded in parallel.
const PARALLEL_ROWS: usize = 16 * CHUNK;

/// Bytes of one row: the id as a varint, then 7 f64.
const ROW_MAX: usize = 5 + 7 * 8;

/// Appends `v` as bincode's variable-length unsigned integer: one byte
/// below 251, else a marker (251, 252, 253) and 2, 4 or 8 bytes.
fn varint(out: &mut Vec<u8>, v: u64) {
    if v < 251 {
        out.push(v as u8);
    } else if v <= u16::MAX as u64 {
        out.push(251);
        out.extend_from_slice(&(v as u16).to_le_bytes());
    } else if v <= u32::MAX as u64 {
        out.push(252);
        out.extend_from_slice(&(v as u32).to_le_bytes());
    } else {
        out.push(253);
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// Appends one row (id, [x, y, θ, v, ω, τ_R, τ_L]).
fn row(out: &mut Vec<u8>, (id, xs): (u32, [f64; 7])) {
    varint(out, id as u64);
    for x in xs {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

/// Appends the record of step `k` whose rows are `row_of(i)` for every
/// `i` in `robots` (in that order) to `out`.
pub(crate) fn encode(
    out: &mut Vec<u8>,
    k: u64,
    robots: &[usize],
    row_of: impl Fn(usize) -> (u32, [f64; 7]) + Sync,
) {
    varint(out, k);
    varint(out, robots.len() as u64);
    if robots.len() < PARALLEL_ROWS {
        out.reserve(robots.len() * ROW_MAX);
        for &i in robots {
            row(out, row_of(i));
        }
        return;
    }
    use rayon::prelude::*;
    let chunks: Vec<Vec<u8>> = robots
        .par_chunks(CHUNK)
        .map(|c| {
            let mut b = Vec::with_capacity(c.len() * ROW_MAX);
            for &i in c {
                row(&mut b, row_of(i));
            }
            b
        })
        .collect();
    out.reserve(chunks.iter().map(Vec::len).sum());
    for c in &chunks {
        out.extend_from_slice(c);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::BinStep;
    use proptest::prelude::*;

    fn bincode_of(rec: &BinStep) -> Vec<u8> {
        bincode::serde::encode_to_vec(rec, bincode::config::standard()).unwrap()
    }

    fn ours(rec: &BinStep) -> Vec<u8> {
        let idx: Vec<usize> = (0..rec.rows.len()).collect();
        let mut out = vec![7u8]; // appended after what is there
        encode(&mut out, rec.k, &idx, |i| rec.rows[i]);
        out.remove(0);
        out
    }

    #[test]
    fn varints_at_every_width_boundary_are_bincodes() {
        for v in [
            0u64,
            250,
            251,
            252,
            65_535,
            65_536,
            u32::MAX as u64,
            u32::MAX as u64 + 1,
            u64::MAX,
        ] {
            let mut a = Vec::new();
            varint(&mut a, v);
            let b = bincode::serde::encode_to_vec(v, bincode::config::standard()).unwrap();
            assert_eq!(a, b, "{v}");
        }
    }

    #[test]
    fn a_big_flocks_parallel_encoding_is_the_same_bytes() {
        let rows: Vec<(u32, [f64; 7])> = (0..PARALLEL_ROWS as u32 + 17)
            .map(|i| {
                (
                    i * 37,
                    [i as f64 * 0.1, -1.5, f64::NAN, 0.0, -0.0, 1e300, 3.0],
                )
            })
            .collect();
        let rec = BinStep { k: 70_000, rows };
        assert_eq!(ours(&rec), bincode_of(&rec));
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, failure_persistence: None, ..ProptestConfig::default() })]

        #[test]
        fn a_step_is_bincodes_bytes(
            k in prop_oneof![0u64..300, any::<u64>()],
            rows in proptest::collection::vec(
                (prop_oneof![0u32..300, any::<u32>()], proptest::array::uniform7(any::<f64>())),
                0..40,
            ),
        ) {
            let rec = BinStep { k, rows };
            prop_assert_eq!(ours(&rec), bincode_of(&rec));
        }
    }
}
