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
            -self.lo[0], -self.lo[1], -self.lo[2], self.hi[0], self.hi[1], self.hi[2],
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

/// What a rank needs of the particles it does not own, as boxes: a particle is a ghost of
/// rank r when its current position lies within `width` of `current[r]`, or (PD family
/// members) its reference position lies within `ref_width` of `reference[r]`.
#[derive(Clone, Debug, PartialEq)]
pub struct GhostBoxes {
    /// Per rank, the box of its owned particles' current positions.
    pub current: Vec<Aabb>,
    /// Per rank, the box of the reference positions of its family members.
    pub reference: Vec<Aabb>,
    /// Width around `current`.
    pub width: f64,
    /// Width around `reference`.
    pub ref_width: f64,
}

impl GhostBoxes {
    /// Whether a particle at `x` (reference `x0`, family member or not) is needed by rank r.
    pub fn needs(&self, r: usize, x: &[f64; 3], x0: &[f64; 3], family_member: bool) -> bool {
        self.current[r].distance(x) <= self.width
            || (family_member && self.reference[r].distance(x0) <= self.ref_width)
    }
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
    /// Largest number of ranks one rank exchanges with.
    pub max_peers: usize,
}

/// The ghost counts of the RCB of `points` into `ranks` regions with ghost width `width`
/// (current = reference positions): what [`super::DistSim`] would hold and exchange per
/// step. `O(N · peers)`; the tree is walked per particle only for the regions whose boxes
/// are near it.
pub fn ghost_stats(points: &[[f64; 3]], dim: usize, ranks: usize, width: f64) -> GhostStats {
    let w = vec![1.0; points.len()];
    let rcb = Rcb::build(points, &w, dim, ranks);
    let owner: Vec<usize> = points.iter().map(|x| rcb.owner(x)).collect();
    let mut boxes = vec![Aabb::EMPTY; ranks];
    let mut owned = vec![0usize; ranks];
    for (x, &o) in points.iter().zip(&owner) {
        boxes[o].add(x);
        owned[o] += 1;
    }
    let mut ghosts = vec![0usize; ranks];
    let mut peers = vec![std::collections::BTreeSet::new(); ranks];
    for (x, &o) in points.iter().zip(&owner) {
        for r in 0..ranks {
            if r != o && boxes[r].distance(x) <= width {
                ghosts[r] += 1;
                peers[r].insert(o);
                peers[o].insert(r);
            }
        }
    }
    GhostStats {
        ranks,
        max_owned: owned.iter().copied().max().unwrap_or(0),
        mean_owned: points.len() as f64 / ranks as f64,
        max_ghosts: ghosts.iter().copied().max().unwrap_or(0),
        mean_ghosts: ghosts.iter().sum::<usize>() as f64 / ranks as f64,
        max_peers: peers.iter().map(|p| p.len()).max().unwrap_or(0),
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
        let left: f64 = (0..10).filter(|&i| rcb.owner(&pts[i]) == 0).map(|i| w[i]).sum();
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
        let g = ghost_stats(&pts, 3, 2, 2.0);
        assert_eq!(g.max_owned, 500);
        assert_eq!(g.max_ghosts, 200);
        assert_eq!(g.max_peers, 1);
    }
}
