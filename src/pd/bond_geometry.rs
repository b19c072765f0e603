//! The bond geometry of the PD families: (ξ, ω(|ξ|) V_B) of each bond (Eqs. (1), (4)), and
//! the table of its distinct values (bitwise) with a 2- or 4-byte id per bond that the bond
//! loops stream instead of the per-bond values ([`crate::pd::family::Families::geo_table`]).

use crate::bonds::Influence;
use crate::exec::for_each_task_mut;
use crate::linalg::Vector;
use crate::neighbour::horizon::dist2;
use crate::neighbour::split_rows;
use crate::pd::family::GeoIds;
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

/// Largest number of distinct (ξ, ω V_B) with 2-byte ids.
const GEO_NARROW_MAX: usize = u16::MAX as usize + 1;

/// With [`BondTable::Compact`], the table is used when it has at most one entry per this
/// many bonds: a bond then takes a 4-byte id instead of its D + 1 reals, and each entry
/// D + 1 reals and the bond loops' entry of 8.
const GEO_BONDS_PER_ENTRY: usize = 4;

/// When the families keep a table of their distinct bond geometries (`[neighbour]
/// bond_table`). Results are bitwise the same either way.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BondTable {
    /// A table of at most 65,536 entries with 2-byte ids (a lattice); else ξ and ω V_B per
    /// bond: the fastest bond loops.
    #[default]
    Lattice,
    /// Also a larger table, with 4-byte ids, when it has at most one entry per 4 bonds (the
    /// paper's graded cube: one per 12): 28 bytes less per bond for a slower bond loop.
    Compact,
}

/// Particles per block of the parallel table build (fixed, so the result does not depend on
/// the thread count).
const GEO_BLOCK: usize = 1024;

/// Builds the bond geometry table: the distinct (ξ, ω V_B) (bitwise) in order of first
/// appearance in bond order, and one id per bond (`u16` for a table of at most
/// [`GEO_NARROW_MAX`] entries, else `u32`); `None` when there are more than `choice` allows
/// ([`BondTable`]). Each block of [`GEO_BLOCK`] particles dedups its bonds into its own
/// table in parallel; the block tables are then merged in block order (so the global order is
/// the first appearance in bond order, as a serial pass would give), and the bond ids are
/// remapped in parallel.
///
/// With [`BondTable::Lattice`] the ids are written as `u16` from the start (a table that
/// outgrows them is given up), so the set-up never holds a 4-byte id per bond as well.
#[allow(clippy::type_complexity)]
pub(crate) fn geo_table<T: Real, const D: usize>(
    geom: &BondGeometry<'_, T, D>,
    offsets: &[usize],
    neighbour: &[u32],
    choice: BondTable,
) -> Option<(Vec<(Vector<T, D>, T)>, GeoIds)> {
    let nb = neighbour.len();
    match choice {
        BondTable::Lattice => geo_ids::<T, D, u16>(geom, offsets, neighbour, GEO_NARROW_MAX)
            .map(|(table, geo)| (table, GeoIds::Narrow(geo))),
        BondTable::Compact => {
            let most = (nb / GEO_BONDS_PER_ENTRY).max(GEO_NARROW_MAX);
            let (table, geo) = geo_ids::<T, D, u32>(geom, offsets, neighbour, most)?;
            let ids = if table.len() <= GEO_NARROW_MAX {
                let mut narrow = vec![0u16; nb];
                crate::exec::for_each_mut(&mut narrow, |b, g| *g = geo[b] as u16);
                GeoIds::Narrow(narrow)
            } else {
                GeoIds::Wide(geo)
            };
            Some((table, ids))
        }
    }
}

/// A bond's id in the geometry table as stored per bond (`u16` or `u32`).
trait GeoId: Copy + Default + Send + Sync {
    /// The id `id`, which the caller keeps below the type's range.
    fn from_u32(id: u32) -> Self;
    fn index(self) -> usize;
}

impl GeoId for u16 {
    #[inline(always)]
    fn from_u32(id: u32) -> Self {
        debug_assert!(id <= u16::MAX as u32);
        id as u16
    }
    #[inline(always)]
    fn index(self) -> usize {
        self as usize
    }
}

impl GeoId for u32 {
    #[inline(always)]
    fn from_u32(id: u32) -> Self {
        id
    }
    #[inline(always)]
    fn index(self) -> usize {
        self as usize
    }
}

/// The table of at most `most` distinct (ξ, ω V_B) and the ids of the bonds in it, as
/// [`geo_table`] describes; `most` must not exceed the range of `I`.
#[allow(clippy::type_complexity)]
fn geo_ids<T: Real, const D: usize, I: GeoId>(
    geom: &BondGeometry<'_, T, D>,
    offsets: &[usize],
    neighbour: &[u32],
    most: usize,
) -> Option<(Vec<(Vector<T, D>, T)>, Vec<I>)> {
    let n = offsets.len() - 1;
    let nb = neighbour.len();
    let nblk = n.div_ceil(GEO_BLOCK);
    let blk_off: Vec<usize> = (0..=nblk)
        .map(|c| offsets[(c * GEO_BLOCK).min(n)])
        .collect();
    let mut geo = vec![I::default(); nb];
    struct Block<'a, T: Real, const D: usize, I> {
        geo: &'a mut [I],
        ids: Option<KeyIds>,
        values: Vec<(Vector<T, D>, T)>,
    }
    let mut blocks: Vec<Block<'_, T, D, I>> = split_rows(&mut geo, &blk_off)
        .into_iter()
        .map(|geo| Block {
            geo,
            ids: None,
            values: Vec::new(),
        })
        .collect();
    // The blocks build their tables in waves of a few per thread, each wave merged into the
    // global table (in block order) and its block tables freed before the next, so that at
    // most a wave's tables are held at once. The global order is that of first appearance
    // in bond order whatever the wave size.
    let wave = (2 * crate::exec::num_threads()).max(2);
    let mut global = KeyIds::new();
    let mut table: Vec<(Vector<T, D>, T)> = Vec::new();
    let mut maps: Vec<Vec<u32>> = Vec::with_capacity(nblk);
    for (w, blks) in blocks.chunks_mut(wave).enumerate() {
        for_each_task_mut(blks, |k, blk| {
            let c = w * wave + k;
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
                        if ids.keys.len() > most {
                            return; // the merge sees the overflow
                        }
                        blk.values.push((x, w));
                    }
                    *g = I::from_u32(id);
                }
            }
            blk.ids = Some(ids);
        });
        // merge in block order
        for blk in blks.iter_mut() {
            let ids = blk.ids.take()?;
            let values = std::mem::take(&mut blk.values);
            if ids.keys.len() > most {
                return None;
            }
            let mut map = Vec::with_capacity(ids.keys.len());
            for (key, v) in ids.keys.iter().zip(&values) {
                let (id, new) = global.id(*key);
                if new {
                    if table.len() == most {
                        return None;
                    }
                    table.push(*v);
                }
                map.push(id);
            }
            maps.push(map);
        }
    }
    let maps = &maps;
    for_each_task_mut(&mut blocks, |c, blk| {
        let map = &maps[c];
        for g in blk.geo.iter_mut() {
            *g = I::from_u32(map[g.index()]);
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
