//! The choice of one configuration per pose as a shortest path through layers (issue 12): layer
//! k holds the feasible candidates of pose k, an edge joins a candidate of layer k to one of
//! layer k+1 when no robot moves more than the step bound between them, and a path costs the
//! sum of its nodes' costs and its edges' costs. The planner minimizes
//! sum_k D(q^{k+1}, q^k) subject to the bound, which is exactly this: D_distance is an edge
//! cost, D_frequency (which depends on q^{k+1} alone) a node cost.
//!
//! Why not greedy: choosing pose by pose can dead-end (a choice with no candidate of the next
//! pose within the bound), and even where it does not, a locally best choice can force worse
//! ones later. Dynamic programming over the layers is exact for the sampled candidates and costs
//! one scan of the candidate pairs within the bound per pass:
//!
//! 1. forward: which candidates are reachable from the first pose within the bound (the first
//!    pose whose candidates are all unreachable is the error the planner reports, and the
//!    unreachable ones are its `robot_step` rejections);
//! 2. backward: the cost to go of every reachable candidate to the end, and its best successor.
//!
//! The caller picks the start among the first pose's candidates with a finite cost to go, and
//! follows the successors. Pairs are found through each layer sorted by robot 1's x: only the
//! window |x - x'| <= bound is scanned. Ties go to the lower candidate index (the sample order),
//! so the result does not depend on the thread count.

use crate::mechanics::Vec3;
use rayon::prelude::*;

/// Nodes per parallel task in a pass.
const MIN_PER_TASK: usize = 32;

/// One candidate as the search sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Node {
    /// The configuration: three robot positions (m).
    pub robots_m: [Vec3; 3],
    /// The node's cost, added when a path passes through it.
    pub cost: f64,
}

/// The cost of an edge between consecutive configurations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum EdgeCost {
    /// Free: only the step bound joins layers.
    Zero,
    /// The Euclidean norm of the stacked 9-vector q' - q (m).
    Distance,
}

impl EdgeCost {
    fn of(self, a: &[Vec3; 3], b: &[Vec3; 3]) -> f64 {
        match self {
            EdgeCost::Zero => 0.0,
            EdgeCost::Distance => configuration_distance(a, b),
        }
    }
}

/// D_distance: the Euclidean norm of the stacked 9-vector q - q_prev (m).
pub fn configuration_distance(q: &[Vec3; 3], prev: &[Vec3; 3]) -> f64 {
    (0..3)
        .map(|i| (q[i] - prev[i]).norm_squared())
        .sum::<f64>()
        .sqrt()
}

/// True when no robot moves more than `bound_m` from `a` to `b`.
pub(crate) fn within_step(a: &[Vec3; 3], b: &[Vec3; 3], bound_m: f64) -> bool {
    let b2 = bound_m * bound_m;
    (0..3).all(|i| (a[i] - b[i]).norm_squared() <= b2)
}

/// The first layer none of whose candidates is within the bound of a reachable candidate of
/// the layer before.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Unreachable {
    /// The layer (pose index).
    pub layer: usize,
}

/// The search's result: per layer, which candidates are reachable, their cost to go and best
/// successor.
#[derive(Debug, Clone)]
pub(crate) struct Paths {
    reachable: Vec<Vec<bool>>,
    cost_to_go: Vec<Vec<f64>>,
    next: Vec<Vec<u32>>,
}

/// A layer's candidates sorted by robot 1's x, for window scans.
struct Sorted {
    order: Vec<u32>,
    xs: Vec<f64>,
}

impl Sorted {
    fn new(layer: &[Node]) -> Sorted {
        let mut order: Vec<u32> = (0..layer.len() as u32).collect();
        order.sort_by(|&a, &b| {
            let (xa, xb) = (
                layer[a as usize].robots_m[0].x,
                layer[b as usize].robots_m[0].x,
            );
            xa.total_cmp(&xb).then(a.cmp(&b))
        });
        let xs = order
            .iter()
            .map(|&i| layer[i as usize].robots_m[0].x)
            .collect();
        Sorted { order, xs }
    }

    /// The candidates whose robot 1 is within `bound` of `x` in x (a superset of those within
    /// the step bound).
    fn window(&self, x: f64, bound: f64) -> &[u32] {
        let lo = self.xs.partition_point(|&v| v < x - bound);
        let hi = self.xs.partition_point(|&v| v <= x + bound);
        &self.order[lo..hi.max(lo)]
    }
}

impl Paths {
    /// Searches `layers` (at least one, none empty) with steps bounded by `bound_m` (m) and
    /// edges costing `edge`.
    pub fn search(
        layers: &[Vec<Node>],
        bound_m: f64,
        edge: EdgeCost,
    ) -> Result<Paths, Unreachable> {
        let sorted: Vec<Sorted> = layers.iter().map(|l| Sorted::new(l)).collect();
        let reachable = forward(layers, &sorted, bound_m)?;
        let n = layers.len();
        let mut cost_to_go: Vec<Vec<f64>> = vec![Vec::new(); n];
        let mut next: Vec<Vec<u32>> = vec![Vec::new(); n];
        cost_to_go[n - 1] = layers[n - 1]
            .iter()
            .zip(&reachable[n - 1])
            .map(|(c, &r)| if r { c.cost } else { f64::INFINITY })
            .collect();
        next[n - 1] = vec![u32::MAX; layers[n - 1].len()];
        for k in (0..n - 1).rev() {
            let (later, here) = (&cost_to_go[k + 1], &layers[k]);
            let best: Vec<(f64, u32)> = here
                .par_iter()
                .with_min_len(MIN_PER_TASK)
                .zip(&reachable[k])
                .map(|(node, &r)| {
                    if !r {
                        return (f64::INFINITY, u32::MAX);
                    }
                    let mut best = (f64::INFINITY, u32::MAX);
                    for &j in sorted[k + 1].window(node.robots_m[0].x, bound_m) {
                        let after = later[j as usize];
                        if !after.is_finite() {
                            continue;
                        }
                        let succ = &layers[k + 1][j as usize];
                        if !within_step(&node.robots_m, &succ.robots_m, bound_m) {
                            continue;
                        }
                        let c = edge.of(&node.robots_m, &succ.robots_m) + after;
                        if c < best.0 || (c == best.0 && j < best.1) {
                            best = (c, j);
                        }
                    }
                    (node.cost + best.0, best.1)
                })
                .collect();
            cost_to_go[k] = best.iter().map(|b| b.0).collect();
            next[k] = best.iter().map(|b| b.1).collect();
        }
        Ok(Paths {
            reachable,
            cost_to_go,
            next,
        })
    }

    /// Candidates of `layer` reachable from the first layer within the bound.
    pub fn reachable(&self, layer: usize) -> &[bool] {
        &self.reachable[layer]
    }

    /// The cost of the best path from candidate `i` of the first layer to the last layer
    /// (including `i`'s own cost); infinite when there is none.
    pub fn cost_from(&self, i: usize) -> f64 {
        self.cost_to_go[0][i]
    }

    /// The best path from candidate `start` of the first layer (one with a finite
    /// [`Paths::cost_from`]): a candidate index per layer.
    pub fn path_from(&self, start: usize) -> Vec<usize> {
        let mut path = Vec::with_capacity(self.next.len());
        let mut i = start;
        path.push(i);
        for k in 0..self.next.len() - 1 {
            i = self.next[k][i] as usize;
            path.push(i);
        }
        path
    }
}

/// Forward reachability: layer 0 entirely, then every candidate within the bound of a
/// reachable one of the layer before.
fn forward(
    layers: &[Vec<Node>],
    sorted: &[Sorted],
    bound_m: f64,
) -> Result<Vec<Vec<bool>>, Unreachable> {
    let mut reachable = Vec::with_capacity(layers.len());
    reachable.push(vec![true; layers[0].len()]);
    for k in 1..layers.len() {
        let before: &Vec<bool> = &reachable[k - 1];
        let here: Vec<bool> = layers[k]
            .par_iter()
            .with_min_len(MIN_PER_TASK)
            .map(|node| {
                sorted[k - 1]
                    .window(node.robots_m[0].x, bound_m)
                    .iter()
                    .any(|&i| {
                        before[i as usize]
                            && within_step(
                                &layers[k - 1][i as usize].robots_m,
                                &node.robots_m,
                                bound_m,
                            )
                    })
            })
            .collect();
        if !here.iter().any(|&r| r) {
            return Err(Unreachable { layer: k });
        }
        reachable.push(here);
    }
    Ok(reachable)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(x: f64, cost: f64) -> Node {
        let p = Vec3::new(x, 0.0, 2.0);
        Node {
            robots_m: [p, p + Vec3::x(), p + Vec3::y()],
            cost,
        }
    }

    /// Every path through the layers by brute force: the least cost among those within the
    /// bound from `start`.
    fn brute(layers: &[Vec<Node>], bound: f64, edge: EdgeCost, start: usize) -> f64 {
        fn go(layers: &[Vec<Node>], k: usize, i: usize, bound: f64, edge: EdgeCost) -> f64 {
            let here = &layers[k][i];
            if k + 1 == layers.len() {
                return here.cost;
            }
            let mut best = f64::INFINITY;
            for (j, succ) in layers[k + 1].iter().enumerate() {
                if within_step(&here.robots_m, &succ.robots_m, bound) {
                    best = best.min(
                        edge.of(&here.robots_m, &succ.robots_m) + go(layers, k + 1, j, bound, edge),
                    );
                }
            }
            here.cost + best
        }
        go(layers, 0, start, bound, edge)
    }

    #[test]
    fn greedy_dead_ends_where_the_search_does_not() {
        // From x = 0 the nearest next candidate is x = 0.1, which has no successor within
        // 0.3; x = -0.25 leads on to x = -0.3.
        let layers = vec![
            vec![node(0.0, 0.0)],
            vec![node(0.1, 0.0), node(-0.25, 0.0)],
            vec![node(-0.3, 0.0)],
        ];
        let p = Paths::search(&layers, 0.3, EdgeCost::Distance).unwrap();
        assert_eq!(p.path_from(0), vec![0, 1, 0]);
        let expect = (0.25 + 0.05) * 3f64.sqrt();
        assert!(
            (p.cost_from(0) - expect).abs() < 1e-12,
            "{}",
            p.cost_from(0)
        );
        assert_eq!(p.reachable(1), &[true, true]);
        // Node costs: the path through the cheapest reachable nodes, not the cheapest nodes.
        let layers = vec![
            vec![node(0.0, -1.0), node(1.0, -3.0)],
            vec![node(0.2, -2.0), node(2.0, -9.0)],
        ];
        let p = Paths::search(&layers, 0.3, EdgeCost::Zero).unwrap();
        assert_eq!(p.cost_from(0), -3.0);
        assert_eq!(p.cost_from(1), f64::INFINITY);
        assert_eq!(p.reachable(1), &[true, false]);
    }

    #[test]
    fn a_step_of_exactly_the_bound_is_within_it_either_way() {
        // 0.25 m steps (exact in binary) with a bound of 0.25 m: down in x, then up.
        for xs in [[0.0, 0.25, 0.0], [0.25, 0.0, 0.25]] {
            let layers: Vec<Vec<Node>> = xs.iter().map(|&x| vec![node(x, 0.0)]).collect();
            let p = Paths::search(&layers, 0.25, EdgeCost::Distance).unwrap();
            assert_eq!(p.path_from(0), vec![0, 0, 0], "{xs:?}");
            assert_eq!(p.cost_from(0), 2.0 * 0.25 * 3f64.sqrt(), "{xs:?}");
            // A hair more is out of reach.
            let e = Paths::search(&layers, 0.25 - 1e-9, EdgeCost::Distance).unwrap_err();
            assert_eq!(e, Unreachable { layer: 1 });
        }
        assert!(within_step(
            &node(0.0, 0.0).robots_m,
            &node(0.25, 0.0).robots_m,
            0.25
        ));
    }

    #[test]
    fn equal_costs_go_to_the_lower_candidate_index() {
        // Candidate 0 lies farther along x than 1, so the window meets it second.
        let layers = vec![vec![node(0.0, 0.0)], vec![node(0.2, -1.0), node(0.1, -1.0)]];
        let p = Paths::search(&layers, 0.3, EdgeCost::Zero).unwrap();
        assert_eq!(p.path_from(0), vec![0, 0]);
        assert_eq!(p.cost_from(0), -1.0);
        // And met first, it stays.
        let layers = vec![vec![node(0.0, 0.0)], vec![node(0.1, -1.0), node(0.2, -1.0)]];
        let p = Paths::search(&layers, 0.3, EdgeCost::Zero).unwrap();
        assert_eq!(p.path_from(0), vec![0, 0]);
        // A strictly cheaper one met second wins whatever its index.
        let layers = vec![vec![node(0.0, 0.0)], vec![node(0.1, -1.0), node(0.2, -2.0)]];
        let p = Paths::search(&layers, 0.3, EdgeCost::Zero).unwrap();
        assert_eq!(p.path_from(0), vec![0, 1]);
    }

    #[test]
    fn an_unreachable_layer_is_named() {
        let layers = vec![
            vec![node(0.0, 0.0)],
            vec![node(0.2, 0.0)],
            vec![node(0.9, 0.0)],
        ];
        let e = Paths::search(&layers, 0.3, EdgeCost::Distance).unwrap_err();
        assert_eq!(e, Unreachable { layer: 2 });
    }

    #[test]
    fn matches_brute_force_on_random_layers() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for trial in 0..50 {
            let layers: Vec<Vec<Node>> = (0..5)
                .map(|_| {
                    (0..rng.random_range(1..6usize))
                        .map(|_| node(rng.random_range(-0.6..0.6), rng.random_range(-2.0..0.0)))
                        .collect()
                })
                .collect();
            for edge in [EdgeCost::Zero, EdgeCost::Distance] {
                match Paths::search(&layers, 0.3, edge) {
                    Ok(p) => {
                        for start in 0..layers[0].len() {
                            let want = brute(&layers, 0.3, edge, start);
                            let got = p.cost_from(start);
                            assert!(
                                got == want || (got - want).abs() < 1e-12,
                                "trial {trial} {edge:?} start {start}: {got} vs {want}"
                            );
                            if got.is_finite() {
                                let path = p.path_from(start);
                                let mut c = 0.0;
                                for (k, &i) in path.iter().enumerate() {
                                    c += layers[k][i].cost;
                                    if k > 0 {
                                        let (a, b) = (&layers[k - 1][path[k - 1]], &layers[k][i]);
                                        assert!(within_step(&a.robots_m, &b.robots_m, 0.3));
                                        c += edge.of(&a.robots_m, &b.robots_m);
                                    }
                                }
                                assert!((c - got).abs() < 1e-12);
                            }
                        }
                    }
                    Err(Unreachable { layer }) => {
                        // No start reaches past `layer`.
                        let cut: Vec<Vec<Node>> = layers[..=layer].to_vec();
                        for start in 0..layers[0].len() {
                            assert_eq!(brute(&cut, 0.3, edge, start), f64::INFINITY);
                        }
                    }
                }
            }
        }
    }
}
