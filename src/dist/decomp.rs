//! Domain decomposition by recursive coordinate bisection (RCB), and the boxes the ghost
//! layers are cut from.
//!
//! The RCB tree splits the particles' bounding box along its longest axis at the weighted
//! median (the left part gets ⌊n/2⌋ of n ranks and that share of the weight), then each half
//! again, until every rank has one region. Regions tile all of space (the outer ones are
//! open), so every position has exactly one owner, [`Rcb::owner`]. The build only sorts by
//! (coordinate, index), so it is the same on every rank given the same input.

/// An axis-aligned box (possibly empty: lo > hi).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub lo: [f64; 3],
    /// Upper corner.
    pub hi: [f64; 3],
}

impl Aabb {
    /// The empty box (contains nothing, grows with [`Aabb::add`]).
    pub const EMPTY: Aabb = Aabb {
        lo: [f64::INFINITY; 3],
        hi: [f64::NEG_INFINITY; 3],
    };

    /// Grows the box to contain `x`.
    pub fn add(&mut self, x: &[f64; 3]) {
        for k in 0..3 {
            self.lo[k] = self.lo[k].min(x[k]);
            self.hi[k] = self.hi[k].max(x[k]);
        }
    }

    /// `true` when the box contains no point.
    pub fn is_empty(&self) -> bool {
        (0..3).any(|k| self.lo[k] > self.hi[k])
    }

    /// Euclidean distance from `x` to the box (0 inside; infinite for an empty box).
    pub fn distance(&self, x: &[f64; 3]) -> f64 {
        if self.is_empty() {
            return f64::INFINITY;
        }
        let mut d2 = 0.0;
        for k in 0..3 {
            let d = (self.lo[k] - x[k]).max(x[k] - self.hi[k]).max(0.0);
            d2 += d * d;
        }
        d2.sqrt()
    }

    /// The box as 6 numbers (−lo, hi): the element-wise max of several boxes' numbers is
    /// their union's ([`Aabb::from_max6`]), so boxes unite by a max-reduction.
    pub fn to_max6(&self) -> [f64; 6] {
        [
            -self.lo[0],
            -self.lo[1],
            -self.lo[2],
            self.hi[0],
            self.hi[1],
            self.hi[2],
        ]
    }

    /// Inverse of [`Aabb::to_max6`].
    pub fn from_max6(a: &[f64]) -> Aabb {
        Aabb {
            lo: [-a[0], -a[1], -a[2]],
            hi: [a[3], a[4], a[5]],
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
enum Node {
    Leaf(usize),
    Split {
        axis: usize,
        at: f64,
        left: usize,
        right: usize,
    },
}

/// A recursive-coordinate-bisection tree over `ranks` regions.
#[derive(Clone, Debug, PartialEq)]
pub struct Rcb {
    nodes: Vec<Node>,
    ranks: usize,
}

impl Rcb {
    /// The RCB of `points` (padded to 3D; only the first `dim` axes are split) with weights
    /// `weight` into `ranks` regions.
    pub fn build(points: &[[f64; 3]], weight: &[f64], dim: usize, ranks: usize) -> Rcb {
        assert!(ranks >= 1 && points.len() == weight.len());
        let mut idx: Vec<u32> = (0..points.len() as u32).collect();
        let mut nodes = Vec::new();
        build_node(points, weight, dim, &mut idx, 0, ranks, &mut nodes);
        Rcb { nodes, ranks }
    }

    /// Number of regions.
    pub fn ranks(&self) -> usize {
        self.ranks
    }

    /// The rank whose region contains `x` (a coordinate equal to a split goes right).
    pub fn owner(&self, x: &[f64; 3]) -> usize {
        let mut n = 0;
        loop {
            match &self.nodes[n] {
                Node::Leaf(r) => return *r,
                Node::Split {
                    axis,
                    at,
                    left,
                    right,
                } => n = if x[*axis] < *at { *left } else { *right },
            }
        }
    }
}

fn build_node(
    points: &[[f64; 3]],
    weight: &[f64],
    dim: usize,
    idx: &mut [u32],
    first_rank: usize,
    ranks: usize,
    nodes: &mut Vec<Node>,
) -> usize {
    let me = nodes.len();
    if ranks == 1 {
        nodes.push(Node::Leaf(first_rank));
        return me;
    }
    nodes.push(Node::Leaf(first_rank)); // placeholder
    let mut b = Aabb::EMPTY;
    for &i in idx.iter() {
        b.add(&points[i as usize]);
    }
    let axis = if b.is_empty() {
        0
    } else {
        (0..dim)
            .max_by(|&a, &c| {
                (b.hi[a] - b.lo[a])
                    .partial_cmp(&(b.hi[c] - b.lo[c]))
                    .unwrap()
                    .then(c.cmp(&a))
            })
            .unwrap_or(0)
    };
    idx.sort_unstable_by(|&a, &c| {
        points[a as usize][axis]
            .total_cmp(&points[c as usize][axis])
            .then(a.cmp(&c))
    });
    let nl = ranks / 2;
    let total: f64 = idx.iter().map(|&i| weight[i as usize]).sum();
    let target = total * nl as f64 / ranks as f64;
    // the m whose prefix weight Σ_{<m} w is nearest the target, then moved to a change of
    // coordinate
    let mut acc = 0.0;
    let mut m = idx.len();
    for (k, &i) in idx.iter().enumerate() {
        if acc >= target {
            if k == 0 {
                m = 0;
                break;
            }
            let before = acc - weight[idx[k - 1] as usize];
            m = if k > 1 && target - before < acc - target {
                k - 1
            } else {
                k
            };
            break;
        }
        acc += weight[i as usize];
    }
    let coord = |k: usize| points[idx[k] as usize][axis];
    let mut split = m;
    while split > 0 && split < idx.len() && coord(split - 1) == coord(split) {
        split += 1;
    }
    if split >= idx.len() {
        split = m;
        while split > 0 && split < idx.len() && coord(split - 1) == coord(split) {
            split -= 1;
        }
    }
    let at = if idx.is_empty() {
        0.0
    } else if split == 0 {
        coord(0)
    } else if split >= idx.len() {
        f64::INFINITY
    } else {
        0.5 * (coord(split - 1) + coord(split))
    };
    let (l, r) = idx.split_at_mut(split.min(idx.len()));
    let left = build_node(points, weight, dim, l, first_rank, nl, nodes);
    let right = build_node(points, weight, dim, r, first_rank + nl, ranks - nl, nodes);
    nodes[me] = Node::Split {
        axis,
        at,
        left,
        right,
    };
    me
}

/// Boxes with an index from points to the boxes within a distance of them: a uniform grid
/// over the inflated boxes, each cell listing the boxes that overlap it.
struct BoxIndex {
    boxes: Vec<Aabb>,
    reach: f64,
    lo: [f64; 3],
    cell: [f64; 3],
    dims: [usize; 3],
    start: Vec<u32>,
    items: Vec<u32>,
}

impl BoxIndex {
    fn new(boxes: Vec<Aabb>, reach: f64, dim: usize) -> BoxIndex {
        let mut all = Aabb::EMPTY;
        for b in boxes.iter().filter(|b| !b.is_empty()) {
            all.add(&b.lo);
            all.add(&b.hi);
        }
        let per_axis = ((boxes.len() as f64).powf(1.0 / dim as f64).ceil() as usize * 2).max(1);
        let mut dims = [1usize; 3];
        let (mut lo, mut cell) = ([0.0; 3], [1.0; 3]);
        if !all.is_empty() {
            for k in 0..3 {
                lo[k] = all.lo[k] - reach;
                let ext = all.hi[k] + reach - lo[k];
                // cells a little wider than ext / dims, so that a point on the far edge
                // (exactly `reach` from the outermost box) falls in the last cell
                if k < dim && ext > 0.0 {
                    dims[k] = per_axis;
                    cell[k] = ext / per_axis as f64 * (1.0 + 1e-9);
                } else {
                    cell[k] = ext.max(1.0) * (1.0 + 1e-9);
                }
            }
        }
        let ncell = dims[0] * dims[1] * dims[2];
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); ncell];
        for (r, b) in boxes.iter().enumerate() {
            if b.is_empty() {
                continue;
            }
            let range = |k: usize| {
                let a = ((b.lo[k] - reach - lo[k]) / cell[k]).floor().max(0.0) as usize;
                let z = ((b.hi[k] + reach - lo[k]) / cell[k]).floor().max(0.0) as usize;
                (a.min(dims[k] - 1), z.min(dims[k] - 1))
            };
            let (r0, r1, r2) = (range(0), range(1), range(2));
            for c2 in r2.0..=r2.1 {
                for c1 in r1.0..=r1.1 {
                    for c0 in r0.0..=r0.1 {
                        lists[(c2 * dims[1] + c1) * dims[0] + c0].push(r as u32);
                    }
                }
            }
        }
        let mut start = vec![0u32];
        let mut items = Vec::new();
        for l in lists {
            items.extend(l);
            start.push(items.len() as u32);
        }
        BoxIndex {
            boxes,
            reach,
            lo,
            cell,
            dims,
            start,
            items,
        }
    }

    /// The boxes within the index's reach of `x` (in box order).
    fn near<'a>(&'a self, x: &[f64; 3]) -> impl Iterator<Item = usize> + 'a {
        let mut c = [0usize; 3];
        let mut inside = true;
        for k in 0..3 {
            let f = ((x[k] - self.lo[k]) / self.cell[k]).floor();
            if !(f >= 0.0 && (f as usize) < self.dims[k]) {
                inside = false;
            } else {
                c[k] = f as usize;
            }
        }
        let cell = (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0];
        let list: &[u32] = if inside {
            &self.items[self.start[cell] as usize..self.start[cell + 1] as usize]
        } else {
            &[]
        };
        let x = *x;
        list.iter()
            .map(|&r| r as usize)
            .filter(move |&r| self.boxes[r].distance(&x) <= self.reach)
    }
}

/// A decomposition: the owner of every particle and every rank's local set (owned and
/// ghosts, sorted by index).
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Owner rank of each particle.
    pub owner: Vec<u32>,
    /// Per rank, the particles it holds, in increasing index.
    pub local: Vec<Vec<u32>>,
}

/// What the layer cut knows of every particle of the run (the same on every rank).
#[derive(Clone, Debug, Default)]
pub struct Points {
    /// Current positions.
    pub x: Vec<[f64; 3]>,
    /// Reference positions.
    pub x0: Vec<[f64; 3]>,
    /// PD family members.
    pub family_member: Vec<bool>,
    /// Gas particles.
    pub gas: Vec<bool>,
    /// Particles whose current-position neighbourhood every rank owning them holds, near
    /// the gas or not: the soil of a run with contact (its pairs join particles close now,
    /// whatever their reference distance). Empty: none.
    pub current: Vec<bool>,
    /// Per particle, the source of a mirror image ([`NO_SOURCE`] for the model's own
    /// particles). Empty: no images. An image is owned by no rank: a rank that holds it
    /// holds its source too and copies it from there ([`crate::symmetry`]).
    pub source: Vec<u32>,
    /// Work of each particle, for the RCB.
    pub weight: Vec<f64>,
}

/// [`Points::source`] of the model's own particles; [`Plan::owner`] of a mirror image.
pub const NO_SOURCE: u32 = u32::MAX;

impl Points {
    /// The model's own particles: those that are no mirror image (the first ones).
    pub fn n_real(&self) -> usize {
        if self.source.is_empty() {
            return self.x.len();
        }
        self.source.iter().take_while(|&&s| s == NO_SOURCE).count()
    }

    /// The RCB of the model's own particles over `ranks`.
    pub fn rcb(&self, dim: usize, ranks: usize) -> Rcb {
        let n = self.n_real();
        Rcb::build(&self.x[..n], &self.weight[..n], dim, ranks)
    }
}

/// The particles each rank needs, for the particles `pts`, the owners from `rcb`, the
/// current-position ghost width `width` and the largest horizon `delta`. A rank holds,
/// besides its own particles:
/// 1. every particle within `width` of the box of its owned SPH-active particles' current
///    positions (the SPH chains: a neighbour's corrected gradient sums over that neighbour's
///    neighbours). SPH-active are the gas, everything within `width` of the gas's box and
///    the particles marked [`Points::current`]: a particle farther than that has no SPH
///    neighbour until the next cut;
/// 2. every family member within 2δ (reference) of the box of its owned family members'
///    reference positions (an owned particle reads P K⁻¹ of its family, which sums over
///    theirs);
/// 3. every family member within δ (reference) of the box of the family members of 1 (their
///    J and stress set the pressure and volume the SPH reads);
/// 4. the source of every mirror image it holds (an image is held as 1–3 say, and owned by
///    no rank: its owner is [`NO_SOURCE`]).
///
/// With `thin` (the ghosts' P K⁻¹, F, M⁻ᵀ and soil pressure come from their owners in the
/// step), 1 is one reach wide (the caller's `width`), 2 is one horizon, and 3 is not needed.
pub fn plan(pts: &Points, rcb: &Rcb, dim: usize, width: f64, delta: f64, thin: bool) -> Plan {
    let (x, x0, family_member, gas) = (&pts.x, &pts.x0, &pts.family_member, &pts.gas);
    let current = |i: usize| pts.current.get(i).copied().unwrap_or(false);
    let source = |i: usize| pts.source.get(i).copied().unwrap_or(NO_SOURCE);
    let ranks = rcb.ranks();
    let n = x.len();
    let owner: Vec<u32> = (0..n)
        .map(|i| {
            if source(i) == NO_SOURCE {
                rcb.owner(&x[i]) as u32
            } else {
                NO_SOURCE
            }
        })
        .collect();
    let mut gas_box = Aabb::EMPTY;
    for i in 0..n {
        if gas[i] {
            gas_box.add(&x[i]);
        }
    }
    let mut cur = vec![Aabb::EMPTY; ranks];
    let mut refb = vec![Aabb::EMPTY; ranks];
    for i in 0..n {
        if owner[i] == NO_SOURCE {
            continue;
        }
        let o = owner[i] as usize;
        if current(i) || gas_box.distance(&x[i]) <= width {
            cur[o].add(&x[i]);
        }
        if family_member[i] {
            refb[o].add(&x0[i]);
        }
    }
    let slack = 1.0 + 1e-9;
    let cur = BoxIndex::new(cur, width, dim);
    let refb = BoxIndex::new(refb, if thin { 1.0 } else { 2.0 } * delta * slack, dim);
    let mut local: Vec<Vec<u32>> = vec![Vec::new(); ranks];
    let mut b2 = vec![Aabb::EMPTY; ranks];
    let mut mark = vec![u32::MAX; ranks];
    for i in 0..n {
        if owner[i] != NO_SOURCE {
            let o = owner[i] as usize;
            local[o].push(i as u32);
            mark[o] = i as u32;
            if family_member[i] {
                b2[o].add(&x0[i]);
            }
        }
        for r in cur.near(&x[i]) {
            if mark[r] != i as u32 {
                mark[r] = i as u32;
                local[r].push(i as u32);
                if family_member[i] {
                    b2[r].add(&x0[i]);
                }
            }
        }
        if family_member[i] {
            for r in refb.near(&x0[i]) {
                if mark[r] != i as u32 {
                    mark[r] = i as u32;
                    local[r].push(i as u32);
                }
            }
        }
    }
    let b2 = BoxIndex::new(b2, delta * slack, dim);
    let mut extra: Vec<Vec<u32>> = vec![Vec::new(); ranks];
    for i in 0..n {
        if !family_member[i] || thin {
            continue;
        }
        for r in b2.near(&x0[i]) {
            if local[r].binary_search(&(i as u32)).is_err() {
                extra[r].push(i as u32);
            }
        }
    }
    for (l, e) in local.iter_mut().zip(extra) {
        let len = l.len();
        l.extend(e);
        // the sources of the images held
        let sources: Vec<u32> = l
            .iter()
            .map(|&i| source(i as usize))
            .filter(|&s| s != NO_SOURCE)
            .collect();
        l.extend(sources);
        if l.len() > len {
            l.sort_unstable();
            l.dedup();
        }
    }
    Plan { owner, local }
}

/// Ghost counts of a decomposition, for the communication model.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GhostStats {
    /// Ranks.
    pub ranks: usize,
    /// Largest number of owned particles of a rank.
    pub max_owned: usize,
    /// Mean owned particles per rank.
    pub mean_owned: f64,
    /// Largest number of ghosts of a rank.
    pub max_ghosts: usize,
    /// Mean ghosts per rank.
    pub mean_ghosts: f64,
    /// Largest number of ranks one rank receives ghosts from.
    pub max_peers: usize,
}

/// The ghost counts of [`plan`] for the RCB of `x` (unit weights, current = reference
/// positions) into `ranks` regions: what a distributed run would hold and exchange per
/// step. Every particle is a family member when `delta` > 0, and SPH-active where `gas`.
pub fn ghost_stats(
    x: &[[f64; 3]],
    gas: &[bool],
    dim: usize,
    ranks: usize,
    width: f64,
    delta: f64,
    thin: bool,
) -> GhostStats {
    let pts = Points {
        x: x.to_vec(),
        x0: x.to_vec(),
        family_member: vec![delta > 0.0; x.len()],
        gas: gas.to_vec(),
        weight: vec![1.0; x.len()],
        ..Points::default()
    };
    let rcb = pts.rcb(dim, ranks);
    let pl = plan(&pts, &rcb, dim, width, delta, thin);
    let mut owned = vec![0usize; ranks];
    for &o in &pl.owner {
        owned[o as usize] += 1;
    }
    let ghosts: Vec<usize> = (0..ranks).map(|r| pl.local[r].len() - owned[r]).collect();
    let peers = (0..ranks)
        .map(|r| {
            let mut p: Vec<u32> = pl.local[r]
                .iter()
                .map(|&i| pl.owner[i as usize])
                .filter(|&o| o as usize != r)
                .collect();
            p.sort_unstable();
            p.dedup();
            p.len()
        })
        .max()
        .unwrap_or(0);
    GhostStats {
        ranks,
        max_owned: owned.iter().copied().max().unwrap_or(0),
        mean_owned: x.len() as f64 / ranks as f64,
        max_ghosts: ghosts.iter().copied().max().unwrap_or(0),
        mean_ghosts: ghosts.iter().sum::<usize>() as f64 / ranks as f64,
        max_peers: peers,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice(n: usize) -> Vec<[f64; 3]> {
        let mut v = Vec::new();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    v.push([i as f64, j as f64, k as f64]);
                }
            }
        }
        v
    }

    #[test]
    fn rcb_balances_counts_and_every_point_has_one_owner() {
        let pts = lattice(10);
        for ranks in 1..=7 {
            let rcb = Rcb::build(&pts, &vec![1.0; pts.len()], 3, ranks);
            let mut count = vec![0usize; ranks];
            for x in &pts {
                count[rcb.owner(x)] += 1;
            }
            let ideal = pts.len() as f64 / ranks as f64;
            // a split moves to a whole lattice plane: at most one 10 × 10 plane off per level
            let levels = (ranks as f64).log2().ceil() as usize;
            for &c in &count {
                assert!(
                    (c as f64 - ideal).abs() <= 100.0 * levels as f64,
                    "{ranks} ranks: {count:?}"
                );
            }
            assert_eq!(count.iter().sum::<usize>(), pts.len());
        }
    }

    #[test]
    fn rcb_follows_the_weights() {
        // the left half weighs 3× the right: two ranks split it near x = 3.33 of 0..9
        let pts: Vec<[f64; 3]> = (0..10).map(|i| [i as f64, 0.0, 0.0]).collect();
        let w: Vec<f64> = (0..10).map(|i| if i < 5 { 3.0 } else { 1.0 }).collect();
        let rcb = Rcb::build(&pts, &w, 1, 2);
        let left: f64 = (0..10)
            .filter(|&i| rcb.owner(&pts[i]) == 0)
            .map(|i| w[i])
            .sum();
        // Σw = 20; the prefix weights are 3, 6, 9, 12, …: 9 is nearest the half
        assert_eq!(left, 9.0);
    }

    #[test]
    fn box_distance_is_euclidean() {
        let mut b = Aabb::EMPTY;
        assert_eq!(b.distance(&[0.0; 3]), f64::INFINITY);
        b.add(&[0.0, 0.0, 0.0]);
        b.add(&[1.0, 1.0, 1.0]);
        assert_eq!(b.distance(&[0.5, 0.5, 0.5]), 0.0);
        assert_eq!(b.distance(&[4.0, 5.0, 1.0]), 5.0);
        assert_eq!(Aabb::from_max6(&b.to_max6()), b);
    }

    #[test]
    fn ghosts_of_two_slabs_are_the_planes_within_the_width() {
        // 10³ lattice, 2 ranks split at x = 4.5: with width 2 each rank sees 2 planes
        let pts = lattice(10);
        let gas = vec![true; pts.len()];
        let g = ghost_stats(&pts, &gas, 3, 2, 2.0, 0.0, false);
        assert_eq!(g.max_owned, 500);
        assert_eq!(g.max_ghosts, 200);
        assert_eq!(g.max_peers, 1);
        // with PD, δ = 1.5: two horizons reach 3 planes, and the families of the 2 planes of
        // the current width reach one plane further: 3 planes either way
        let g = ghost_stats(&pts, &gas, 3, 2, 2.0, 1.5, false);
        assert_eq!(g.max_ghosts, 300);
        // soil only, δ = 1.0: no SPH layer, two horizons = 2 planes
        let g = ghost_stats(&pts, &vec![false; pts.len()], 3, 2, 2.0, 1.0, false);
        assert_eq!(g.max_ghosts, 200);
        // gas at x ≤ 1 of the cube split at x = 4.5: the SPH-active particles (within 2 of the
        // gas) are x ≤ 3, all on the left rank, whose layer of width 2 reaches the plane x = 5
        // (exactly 2 away: the far edge of the box index); the right rank needs nothing
        let rcb = Rcb::build(&pts, &vec![1.0; pts.len()], 3, 2);
        assert!(
            rcb.owner(&[4.0, 0.0, 0.0]) != rcb.owner(&[5.0, 0.0, 0.0]),
            "split along x"
        );
        let gas: Vec<bool> = pts.iter().map(|p| p[0] <= 1.0).collect();
        let g = ghost_stats(&pts, &gas, 3, 2, 2.0, 0.0, false);
        assert_eq!(g.max_ghosts, 100);
        assert_eq!(g.mean_ghosts, 50.0);
    }

    #[test]
    fn the_box_index_finds_exactly_the_boxes_within_reach() {
        let pts = lattice(12);
        let rcb = Rcb::build(&pts, &vec![1.0; pts.len()], 3, 7);
        let mut boxes = vec![Aabb::EMPTY; 7];
        for x in &pts {
            boxes[rcb.owner(x)].add(x);
        }
        // 2.0 puts lattice points exactly at the reach, on the far edge of the index
        for reach in [1.7, 2.0] {
            let idx = BoxIndex::new(boxes.clone(), reach, 3);
            for x in pts
                .iter()
                .chain([[-5.0, 0.0, 0.0], [20.0, 20.0, 20.0], [-2.0, 0.0, 0.0]].iter())
            {
                let got: Vec<usize> = idx.near(x).collect();
                let want: Vec<usize> = (0..7).filter(|&r| boxes[r].distance(x) <= reach).collect();
                assert_eq!(got, want, "at {x:?}, reach {reach}");
            }
        }
    }
}
