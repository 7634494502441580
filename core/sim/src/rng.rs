//! The random stream of the original environment: numpy's legacy `RandomState` (MT19937) seeded
//! through Gym 0.21's `seeding.np_random`, and the track draws made from it (docs/longicontrol-spec.md §9).

use sha2::{Digest, Sha512};

const N: usize = 624;
const M: usize = 397;

/// The 32-bit Mersenne Twister, reference algorithm (as numpy's `RandomState`).
#[derive(Clone)]
pub struct Mt19937 {
    mt: Box<[u32; N]>,
    idx: usize,
}

impl std::fmt::Debug for Mt19937 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mt19937")
            .field("idx", &self.idx)
            .finish_non_exhaustive()
    }
}

impl Mt19937 {
    fn init_genrand(s: u32) -> Self {
        let mut mt = Box::new([0u32; N]);
        mt[0] = s;
        for i in 1..N {
            mt[i] = 1812433253u32
                .wrapping_mul(mt[i - 1] ^ (mt[i - 1] >> 30))
                .wrapping_add(i as u32);
        }
        Mt19937 { mt, idx: N }
    }

    /// `init_by_array` of the reference implementation.
    pub fn from_key(key: &[u32]) -> Self {
        let mut r = Self::init_genrand(19650218);
        let mt = &mut r.mt;
        let (mut i, mut j) = (1usize, 0usize);
        let len = key.len().max(1);
        for _ in 0..N.max(len) {
            let prev = mt[i - 1] ^ (mt[i - 1] >> 30);
            mt[i] = (mt[i] ^ prev.wrapping_mul(1664525))
                .wrapping_add(key.get(j).copied().unwrap_or(0))
                .wrapping_add(j as u32);
            i += 1;
            j += 1;
            if i >= N {
                mt[0] = mt[N - 1];
                i = 1;
            }
            if j >= len {
                j = 0;
            }
        }
        for _ in 0..N - 1 {
            let prev = mt[i - 1] ^ (mt[i - 1] >> 30);
            mt[i] = (mt[i] ^ prev.wrapping_mul(1566083941)).wrapping_sub(i as u32);
            i += 1;
            if i >= N {
                mt[0] = mt[N - 1];
                i = 1;
            }
        }
        mt[0] = 0x8000_0000;
        r.idx = N;
        r
    }

    fn twist(&mut self) {
        const UPPER: u32 = 0x8000_0000;
        const LOWER: u32 = 0x7fff_ffff;
        const MATRIX_A: u32 = 0x9908_b0df;
        let mt = &mut self.mt;
        for k in 0..N {
            let y = (mt[k] & UPPER) | (mt[(k + 1) % N] & LOWER);
            let mag = if y & 1 == 1 { MATRIX_A } else { 0 };
            mt[k] = mt[(k + M) % N] ^ (y >> 1) ^ mag;
        }
        self.idx = 0;
    }

    /// Next 32-bit output (`genrand_int32`).
    pub fn next_u32(&mut self) -> u32 {
        if self.idx >= N {
            self.twist();
        }
        let mut y = self.mt[self.idx];
        self.idx += 1;
        y ^= y >> 11;
        y ^= (y << 7) & 0x9d2c_5680;
        y ^= (y << 15) & 0xefc6_0000;
        y ^ (y >> 18)
    }

    /// Uniform integer in `[0, r]` by masked rejection (numpy's legacy bounded draw).
    pub fn bounded(&mut self, r: u32) -> u32 {
        if r == 0 {
            return 0;
        }
        let mut mask = r;
        mask |= mask >> 1;
        mask |= mask >> 2;
        mask |= mask >> 4;
        mask |= mask >> 8;
        mask |= mask >> 16;
        loop {
            let v = self.next_u32() & mask;
            if v <= r {
                return v;
            }
        }
    }
}

/// The MT19937 key that Gym 0.21's `seeding.np_random(seed)` derives from a seed: the first
/// 8 bytes of SHA-512 of the seed's decimal string, as little-endian u32 words (high zero words
/// dropped, as Python's big-integer conversion does).
pub fn gym_seed_key(seed: u64) -> Vec<u32> {
    let digest = Sha512::digest(seed.to_string().as_bytes());
    let word =
        |k: usize| u32::from_le_bytes([digest[k], digest[k + 1], digest[k + 2], digest[k + 3]]);
    let mut key = vec![word(0), word(4)];
    while key.len() > 1 && key.last() == Some(&0) {
        key.pop();
    }
    key
}

/// The stream from which random tracks are drawn, one per reset.
#[derive(Debug, Clone)]
pub struct TrackRng {
    mt: Mt19937,
}

impl TrackRng {
    /// The generator the original environment has after `env.seed(seed)`.
    pub fn from_seed(seed: u64) -> Self {
        TrackRng {
            mt: Mt19937::from_key(&gym_seed_key(seed)),
        }
    }

    /// Draws a track exactly as `StochasticTrack.reset()` does: positions in m (starting at 0)
    /// and limits in km/h (multiples of 10).
    pub fn draw(&mut self) -> (Vec<f64>, Vec<u32>) {
        let n = self.mt.bounded(9).max(1) as usize;
        let mut perm: [u32; 9] = [0, 1, 2, 3, 4, 5, 6, 7, 8];
        for i in (1..9).rev() {
            let j = self.mt.bounded(i as u32) as usize;
            perm.swap(i, j);
        }
        let mut picked: Vec<u32> = perm[..n].iter().map(|p| 100 * (p + 1)).collect();
        picked.sort_unstable();
        let mut positions = Vec::with_capacity(n + 1);
        positions.push(0.0);
        positions.extend(picked.iter().map(|&p| p as f64));

        let mut limits = Vec::with_capacity(n + 1);
        let (mut v, mut prev) = (40u32, 20u32);
        let mut candidates = Vec::with_capacity(9);
        for _ in 0..positions.len() {
            let lo = 20.max(v.saturating_sub(40));
            let hi = 100.min(v + 40);
            candidates.clear();
            candidates.extend((lo..=hi).step_by(10).filter(|&c| c != prev));
            let pick = candidates[self.mt.bounded(candidates.len() as u32 - 1) as usize];
            v = pick;
            prev = pick;
            limits.push(pick);
        }
        (positions, limits)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mt19937_reference_output() {
        // First outputs of the reference mt19937ar.c with init_by_array({0x123, 0x234, 0x345, 0x456}).
        let mut mt = Mt19937::from_key(&[0x123, 0x234, 0x345, 0x456]);
        let first: Vec<u32> = (0..5).map(|_| mt.next_u32()).collect();
        assert_eq!(
            first,
            vec![1067595299, 955945823, 477289528, 4107218783, 4228976476]
        );
    }

    #[test]
    fn bounded_stays_in_range() {
        let mut mt = Mt19937::from_key(&[1]);
        for r in [0u32, 1, 5, 9, 17] {
            for _ in 0..200 {
                assert!(mt.bounded(r) <= r);
            }
        }
    }
}
