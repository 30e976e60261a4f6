//! The RL history record R (paper §3.3, Figure 3): a rooted forest of the optimisation history.
//! Each node is a policy the loop kept (a warm-up start or an offspring of a task); its parent is
//! the policy the task started from, and its weight the ω the task optimised. An edge i → j is one
//! entry (F(π_i), F(π_j), ω_j) of R, what the improvement-prediction model is fitted to.

use serde::{Deserialize, Serialize};

use crate::predict::Record;

/// One policy of the optimisation history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Node {
    /// Index of this node in the history.
    pub id: usize,
    /// The node the task started from (`None` for a warm-up start: a random policy).
    pub parent: Option<usize>,
    /// The weight ω the task optimised (sum-normalised).
    pub weight: Vec<f64>,
    /// F(π) of this policy.
    pub objectives: Vec<f64>,
    /// Generation that produced it (0: the warm-up).
    pub generation: u64,
    /// PPO iterations the policy had been trained for.
    pub iteration: u64,
}

/// The history: nodes in insertion order (a node's parent always comes before it).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct History {
    nodes: Vec<Node>,
}

impl History {
    /// An empty history.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a node and returns its id. A parent that is not yet in the history is a bug of the
    /// caller and is stored as no parent.
    pub fn insert(
        &mut self,
        parent: Option<usize>,
        weight: Vec<f64>,
        objectives: Vec<f64>,
        generation: u64,
        iteration: u64,
    ) -> usize {
        let id = self.nodes.len();
        let parent = parent.filter(|&p| p < id);
        self.nodes.push(Node { id, parent, weight, objectives, generation, iteration });
        id
    }

    /// Every node, in insertion order.
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// The node `id`, if it exists.
    pub fn node(&self, id: usize) -> Option<&Node> {
        self.nodes.get(id)
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether the history is empty.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The weights the children of `id` were trained with (to leave them out of its candidates).
    pub fn child_weights(&self, id: usize) -> Vec<Vec<f64>> {
        self.nodes.iter().filter(|n| n.parent == Some(id)).map(|n| n.weight.clone()).collect()
    }

    /// Every edge as an entry (F(parent), F(child), ω_child) of R, in insertion order of the children.
    pub fn records(&self) -> Vec<Record> {
        self.nodes
            .iter()
            .filter_map(|n| {
                let p = &self.nodes[n.parent?];
                Some(Record { before: p.objectives.clone(), after: n.objectives.clone(), weight: n.weight.clone() })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edges_become_records_and_child_weights_are_found() {
        let mut h = History::new();
        let root = h.insert(None, vec![0.5, 0.5], vec![1.0, 1.0], 0, 0);
        let a = h.insert(Some(root), vec![0.5, 0.5], vec![3.0, 2.0], 0, 10);
        let _b = h.insert(Some(a), vec![0.9, 0.1], vec![5.0, 1.5], 1, 20);
        let _c = h.insert(Some(a), vec![0.1, 0.9], vec![2.5, 4.0], 1, 20);
        let records = h.records();
        assert_eq!(records.len(), 3);
        assert_eq!(records[0].before, vec![1.0, 1.0]);
        assert_eq!(records[1], Record { before: vec![3.0, 2.0], after: vec![5.0, 1.5], weight: vec![0.9, 0.1] });
        assert_eq!(h.child_weights(a), vec![vec![0.9, 0.1], vec![0.1, 0.9]]);
        assert!(h.child_weights(3).is_empty());
        // A parent from the future is not linked.
        let d = h.insert(Some(99), vec![1.0, 0.0], vec![0.0, 0.0], 2, 0);
        assert_eq!(h.node(d).and_then(|n| n.parent), None);
    }
}
