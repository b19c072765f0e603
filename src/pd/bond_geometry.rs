//! The bond geometry of the PD families: (ξ, ω(|ξ|) V_B) of each bond (Eqs. (1), (4)), and
//! the table of its distinct values (bitwise) with a 2-byte id per bond that the bond loops
//! stream instead of the per-bond values ([`crate::pd::family::Families::geo_table`]).

use crate::bonds::Influence;
use crate::exec::for_each_task_mut;
use crate::linalg::Vector;
use crate::neighbour::horizon::dist2;
use crate::neighbour::split_rows;
use crate::real::Real;

/// The inputs of the per-bond geometry.
pub(crate) struct BondGeometry<'a, T: Real, const D: usize> {
    pub(crate) x0: &'a [Vector<T, D>],
    pub(crate) volume: &'a [T],
    pub(crate) pts: &'a [[f64; D]],
    pub(crate) h: &'a [f64],
    pub(crate) influence: Influence,
}

impl<T: Real, const D: usize> BondGeometry<'_, T, D> {
    /// (ξ, ω(|ξ|, δ_AB) V_B) of the bond a→b (Eqs. (1), (4)); ω = 1 needs no |ξ|.
    #[inline(always)]
    pub(crate) fn bond(&self, a: usize, b: usize) -> (Vector<T, D>, T) {
        self.bond_from(a, &self.x0[a], b)
    }

    /// [`Self::bond`] with X_A at hand.
    #[inline(always)]
    fn bond_from(&self, a: usize, xa: &Vector<T, D>, b: usize) -> (Vector<T, D>, T) {
        let xi = self.x0[b] - xa;
        let v = self.volume[b].to_f64();
        let w = match self.influence {
            // 1 · V_B is V_B exactly
            Influence::Constant => v,
            inf => {
                let r = dist2(&self.pts[a], &self.pts[b]).sqrt();
                inf.eval(r, 0.5 * (self.h[a] + self.h[b])) * v
            }
        };
        (xi, T::lit(w))
    }
}

/// The bit pattern of (ξ, ω V_B) that identifies a table entry.
#[inline(always)]
fn geo_key<T: Real, const D: usize>(x: &Vector<T, D>, w: T) -> [u64; 4] {
    let mut key = [0u64; 4];
    for d in 0..D {
        key[d] = x[d].to_f64().to_bits();
    }
    key[3] = w.to_f64().to_bits();
    key
}

/// Open-addressing map from a bit key to a dense id (ids in order of first insertion). A
/// slot holds its key, so a probe reads one place.
struct KeyIds {
    /// Per slot, the key and its id ([`KeyIds::EMPTY`]: free).
    slots: Vec<([u64; 4], u32)>,
    /// The keys in id order.
    keys: Vec<[u64; 4]>,
    shift: u32,
}

impl KeyIds {
    const EMPTY: u32 = u32::MAX;

    fn new() -> Self {
        let bits = 10;
        KeyIds {
            slots: vec![([0; 4], Self::EMPTY); 1 << bits],
            keys: Vec::new(),
            shift: 64 - bits,
        }
    }

    /// The home slot of `key`: a multiplicative hash of its words, rotated apart.
    #[inline(always)]
    fn slot(shift: u32, key: &[u64; 4]) -> usize {
        const C: u64 = 0x9E37_79B9_7F4A_7C15;
        let h = key[0] ^ key[1].rotate_left(21) ^ key[2].rotate_left(42) ^ key[3].rotate_left(11);
        (h.wrapping_mul(C) >> shift) as usize
    }

    /// The id of `key`, inserting it (as the next id) when absent; `true` when new. The key
    /// must not be all zero (a free slot's key): a bond's ξ is never zero.
    #[inline(always)]
    fn id(&mut self, key: [u64; 4]) -> (u32, bool) {
        debug_assert!(key != [0; 4]);
        let mask = self.slots.len() - 1;
        let mut s = Self::slot(self.shift, &key) & mask;
        loop {
            let (k, id) = &self.slots[s];
            // branch-free comparison of the four words (a free slot never matches)
            if (k[0] ^ key[0]) | (k[1] ^ key[1]) | (k[2] ^ key[2]) | (k[3] ^ key[3]) == 0 {
                return (*id, false);
            }
            if *id == Self::EMPTY {
                break;
            }
            s = (s + 1) & mask;
        }
        let id = self.keys.len() as u32;
        self.keys.push(key);
        self.slots[s] = (key, id);
        if 2 * self.keys.len() > self.slots.len() {
            self.grow();
        }
        (id, true)
    }

    fn grow(&mut self) {
        let bits = 64 - self.shift + 1;
        self.shift = 64 - bits;
        self.slots = vec![([0; 4], Self::EMPTY); 1 << bits];
        let mask = self.slots.len() - 1;
        for (id, key) in self.keys.iter().enumerate() {
            let mut s = Self::slot(self.shift, key) & mask;
            while self.slots[s].1 != Self::EMPTY {
                s = (s + 1) & mask;
            }
            self.slots[s] = (*key, id as u32);
        }
    }
}

/// Largest number of distinct (ξ, ω V_B) the table holds (the ids are `u16`).
const GEO_TABLE_MAX: usize = u16::MAX as usize + 1;

/// Particles per block of the parallel table build (fixed, so the result does not depend on
/// the thread count).
const GEO_BLOCK: usize = 1024;

/// Builds the bond geometry table: the distinct (ξ, ω V_B) (bitwise) in order of first
/// appearance in bond order, and one `u16` id per bond; `None` when there are more than
/// [`GEO_TABLE_MAX`]. Each block of [`GEO_BLOCK`] particles dedups its bonds into its own
/// table in parallel; the block tables are then merged in block order (so the global order is
/// the first appearance in bond order, as a serial pass would give), and the bond ids are
/// remapped in parallel.
#[allow(clippy::type_complexity)]
pub(crate) fn geo_table<T: Real, const D: usize>(
    geom: &BondGeometry<'_, T, D>,
    offsets: &[usize],
    neighbour: &[u32],
) -> Option<(Vec<(Vector<T, D>, T)>, Vec<u16>)> {
    let n = offsets.len() - 1;
    let nb = neighbour.len();
    let nblk = n.div_ceil(GEO_BLOCK);
    let blk_off: Vec<usize> = (0..=nblk)
        .map(|c| offsets[(c * GEO_BLOCK).min(n)])
        .collect();
    let mut geo = vec![0u16; nb];
    struct Block<'a, T: Real, const D: usize> {
        geo: &'a mut [u16],
        ids: Option<KeyIds>,
        values: Vec<(Vector<T, D>, T)>,
    }
    let mut blocks: Vec<Block<'_, T, D>> = split_rows(&mut geo, &blk_off)
        .into_iter()
        .map(|geo| Block {
            geo,
            ids: None,
            values: Vec::new(),
        })
        .collect();
    for_each_task_mut(&mut blocks, |c, blk| {
        let mut ids = KeyIds::new();
        let (a0, a1) = (c * GEO_BLOCK, ((c + 1) * GEO_BLOCK).min(n));
        let base = offsets[a0];
        for a in a0..a1 {
            let (r0, r1) = (offsets[a], offsets[a + 1]);
            let out = &mut blk.geo[r0 - base..r1 - base];
            let xa = geom.x0[a];
            for (g, &b) in out.iter_mut().zip(&neighbour[r0..r1]) {
                let (x, w) = geom.bond_from(a, &xa, b as usize);
                let (id, new) = ids.id(geo_key(&x, w));
                if new {
                    if ids.keys.len() > GEO_TABLE_MAX {
                        return; // the merge sees the overflow
                    }
                    blk.values.push((x, w));
                }
                *g = id as u16;
            }
        }
        blk.ids = Some(ids);
    });
    // merge in block order
    let mut global = KeyIds::new();
    let mut table: Vec<(Vector<T, D>, T)> = Vec::new();
    let mut maps: Vec<Vec<u16>> = Vec::with_capacity(nblk);
    for blk in &blocks {
        let ids = blk.ids.as_ref()?;
        if ids.keys.len() > GEO_TABLE_MAX {
            return None;
        }
        let mut map = Vec::with_capacity(ids.keys.len());
        for (key, v) in ids.keys.iter().zip(&blk.values) {
            let (id, new) = global.id(*key);
            if new {
                if table.len() == GEO_TABLE_MAX {
                    return None;
                }
                table.push(*v);
            }
            map.push(id as u16);
        }
        maps.push(map);
    }
    let maps = &maps;
    for_each_task_mut(&mut blocks, |c, blk| {
        let map = &maps[c];
        for g in blk.geo.iter_mut() {
            *g = map[*g as usize];
        }
    });
    drop(blocks);
    log::debug!(
        "bond geometry table: {} distinct (ξ, ωV) pairs for {} bonds",
        table.len(),
        nb
    );
    Some((table, geo))
}
