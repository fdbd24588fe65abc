//! A rebuild's contact pairs as the ranks swap them: the gaps between consecutive pairs as
//! protobuf varints, packed into u64 words. The list is in (i, j) order with j > i, and along
//! the space-filling curve a contact's j lies a few particles after its i, so most gaps take
//! one byte where a pair takes eight.
//!
//! Each pair is one varint, and one more where its i is new:
//! - the previous pair's i: `2 (j - j_prev - 1)`;
//! - a new i: `2 (i - i_prev - 1) + 1` (`2 i + 1` for the first pair), then `j - i - 1`.
use prost::encoding::{decode_varint, encode_varint};

/// Encodes pairs in (i, j) order (j > i, a pair after its predecessor), one piece at a time.
#[derive(Default)]
pub(super) struct Encoder {
    prev: Option<[u32; 2]>,
}

impl Encoder {
    pub fn push(&mut self, [i, j]: [u32; 2], out: &mut Vec<u8>) {
        debug_assert!(j > i, "pair ({i}, {j}) not in (i, j > i) form");
        match self.prev {
            Some([pi, pj]) if pi == i => {
                debug_assert!(j > pj, "pairs of particle {i} out of order");
                encode_varint(u64::from(j - pj - 1) << 1, out);
            }
            prev => {
                let di = match prev {
                    None => u64::from(i),
                    Some([pi, _]) => {
                        debug_assert!(i > pi, "particle {i} after {pi}");
                        u64::from(i - pi - 1)
                    }
                };
                encode_varint(di << 1 | 1, out);
                encode_varint(u64::from(j - i - 1), out);
            }
        }
        self.prev = Some([i, j]);
    }
}

/// `bytes` as little-endian u64 words, the last one padded with zeros.
pub(super) fn pack(bytes: &[u8], words: &mut Vec<u64>) {
    words.clear();
    words.extend(bytes.chunks(8).map(|c| {
        let mut w = [0u8; 8];
        w[..c.len()].copy_from_slice(c);
        u64::from_le_bytes(w)
    }));
}

/// The `count` pairs of one piece from its words (`bytes` is scratch), each given to `f`.
///
/// # Panics
/// Where the words do not hold `count` pairs as [`Encoder`] writes them: the ranks of one run
/// disagree, a program error.
pub(super) fn decode(
    words: &[u64],
    count: usize,
    bytes: &mut Vec<u8>,
    mut f: impl FnMut([u32; 2]),
) {
    bytes.clear();
    bytes.extend(words.iter().flat_map(|w| w.to_le_bytes()));
    let mut buf = &bytes[..];
    let mut next = || decode_varint(&mut buf).expect("a rank's pairs cut short");
    let narrow = |v: u64| u32::try_from(v).expect("a pair's particle past u32");
    let mut prev: Option<[u32; 2]> = None;
    for _ in 0..count {
        let v = next();
        let pair = match prev {
            Some([pi, pj]) if v & 1 == 0 => [pi, narrow(u64::from(pj) + 1 + (v >> 1))],
            _ => {
                assert!(v & 1 == 1, "a rank's pairs begin without a particle");
                let i = narrow(prev.map_or(0, |[pi, _]| u64::from(pi) + 1) + (v >> 1));
                [i, narrow(u64::from(i) + 1 + next())]
            }
        };
        f(pair);
        prev = Some(pair);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip(pairs: &[[u32; 2]]) -> (Vec<[u32; 2]>, usize) {
        let (mut bytes, mut words) = (Vec::new(), Vec::new());
        let mut enc = Encoder::default();
        for &p in pairs {
            enc.push(p, &mut bytes);
        }
        let n = bytes.len();
        pack(&bytes, &mut words);
        assert_eq!(words.len(), n.div_ceil(8));
        let mut back = Vec::new();
        decode(&words, pairs.len(), &mut bytes, |p| back.push(p));
        (back, n)
    }

    #[test]
    fn pairs_come_back_as_they_went_in_and_near_ones_take_a_byte_or_two() {
        // A first pair far along, gaps of every varint length, the largest indices.
        let pairs = [
            [70_000, 70_001],
            [70_000, 70_003],
            [70_000, 90_000],
            [70_001, 70_002],
            [70_200, 70_205],
            [70_200, 70_206],
            [4_000_000_000, 4_000_000_001],
            [4_000_000_000, u32::MAX],
            [u32::MAX - 1, u32::MAX],
        ];
        let (back, _) = round_trip(&pairs);
        assert_eq!(back, pairs);
        // Pairs of neighbours along the curve: a new particle every other pair, j three on.
        let near: Vec<[u32; 2]> = (0..1000u32)
            .flat_map(|i| [[i, i + 3], [i, i + 5]])
            .collect();
        let (back, bytes) = round_trip(&near);
        assert_eq!(back, near);
        // Two bytes for a new i and its j, one for the next j (the first i is 0).
        assert_eq!(bytes, 3 * 1000);
        assert!(round_trip(&[]).0.is_empty());
    }
}
