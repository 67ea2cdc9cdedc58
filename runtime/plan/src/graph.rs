//! A small weighted graph and A* over it (the `pathfinding` crate), with integer costs so the search is
//! exact: lengths are rounded *up* to [`COST_UNITS_PER_M`] and the straight-line heuristic *down*, which
//! keeps the heuristic admissible and consistent.

use pathfinding::prelude::astar;

/// Cost units per metre: 0.1 mm.
pub const COST_UNITS_PER_M: f64 = 10_000.0;

/// A length in metres as an edge cost (rounded up).
pub fn edge_cost(length_m: f64) -> u64 {
    (length_m.max(0.0) * COST_UNITS_PER_M).ceil() as u64
}

/// A straight-line distance in metres as a heuristic (rounded down).
pub fn heuristic_cost(distance_m: f64) -> u64 {
    (distance_m.max(0.0) * COST_UNITS_PER_M).floor() as u64
}

/// An undirected graph as adjacency lists of `(neighbour, cost)`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WeightedGraph {
    adjacency: Vec<Vec<(usize, u64)>>,
}

impl WeightedGraph {
    /// A graph of `nodes` nodes and no edges.
    pub fn with_nodes(nodes: usize) -> Self {
        Self {
            adjacency: vec![Vec::new(); nodes],
        }
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.adjacency.len()
    }

    /// Number of undirected edges.
    pub fn edge_count(&self) -> usize {
        self.adjacency.iter().map(Vec::len).sum::<usize>() / 2
    }

    /// Adds the undirected edge `a`–`b`; out-of-range nodes are ignored and `false` returned.
    pub fn add_edge(&mut self, a: usize, b: usize, cost: u64) -> bool {
        if a >= self.adjacency.len() || b >= self.adjacency.len() || a == b {
            return false;
        }
        self.adjacency[a].push((b, cost));
        self.adjacency[b].push((a, cost));
        true
    }

    /// Neighbours of `node` with their costs (empty for an out-of-range node).
    pub fn neighbours(&self, node: usize) -> &[(usize, u64)] {
        self.adjacency.get(node).map_or(&[], Vec::as_slice)
    }

    /// The cheapest node sequence from `from` to `to` and its cost, by A* with `heuristic` (which must not
    /// overestimate; `|_| 0` gives Dijkstra). `None` when `to` is unreachable or out of range.
    pub fn shortest_path(
        &self,
        from: usize,
        to: usize,
        heuristic: impl FnMut(usize) -> u64,
    ) -> Option<(Vec<usize>, u64)> {
        if from >= self.node_count() || to >= self.node_count() {
            return None;
        }
        self.shortest_path_with(from, to, |n| self.neighbours(n).iter().copied(), heuristic)
    }

    /// As [`Self::shortest_path`], with extra successors supplied by `successors` in place of the stored
    /// adjacency (the planner adds its per-query start and goal edges this way without copying the graph).
    pub(crate) fn shortest_path_with<I: IntoIterator<Item = (usize, u64)>>(
        &self,
        from: usize,
        to: usize,
        mut successors: impl FnMut(usize) -> I,
        mut heuristic: impl FnMut(usize) -> u64,
    ) -> Option<(Vec<usize>, u64)> {
        astar(&from, |&n| successors(n), |&n| heuristic(n), |&n| n == to)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests fail loudly on purpose")]
    use super::*;

    #[test]
    fn rounding_keeps_the_heuristic_below_the_cost() {
        for d in [0.0, 0.00001, 0.1234567, 3.0, 17.77777] {
            assert!(heuristic_cost(d) <= edge_cost(d));
        }
    }

    #[test]
    fn picks_the_cheaper_of_two_routes() {
        let mut g = WeightedGraph::with_nodes(4);
        g.add_edge(0, 1, 5);
        g.add_edge(1, 3, 5);
        g.add_edge(0, 2, 3);
        g.add_edge(2, 3, 8);
        assert_eq!(g.shortest_path(0, 3, |_| 0), Some((vec![0, 1, 3], 10)));
        assert!(!g.add_edge(0, 9, 1));
        assert_eq!(g.shortest_path(0, 9, |_| 0), None);
    }
}
