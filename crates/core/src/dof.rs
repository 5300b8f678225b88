//! Degrees of freedom: the map between a global index and what it means
//! physically, a `(node, direction)` pair or a named internal DOF (a
//! controller state, a virtual mass).
use std::collections::HashMap;
use std::fmt;

use serde::{Deserialize, Serialize};

/// A node's user-facing number, as written in a spec or an `.inp` deck.
pub type NodeId = u64;

/// One of the six nodal directions.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Direction {
    Ux,
    Uy,
    Uz,
    Rx,
    Ry,
    Rz,
}

impl Direction {
    /// All six, in the order FE tools number them (1..6).
    pub const ALL: [Direction; 6] = [
        Direction::Ux,
        Direction::Uy,
        Direction::Uz,
        Direction::Rx,
        Direction::Ry,
        Direction::Rz,
    ];

    /// 0-based component: 0..3 translations, 3..6 rotations.
    pub fn component(self) -> usize {
        self as usize
    }

    /// From a 0-based component (0..6).
    pub fn from_component(c: usize) -> Option<Direction> {
        Self::ALL.get(c).copied()
    }

    /// True for Rx, Ry, Rz.
    pub fn is_rotation(self) -> bool {
        self.component() >= 3
    }

    /// Parses `ux`, `UY`, `rz`, or an Abaqus DOF number `1`..`6`.
    pub fn parse(s: &str) -> Option<Direction> {
        match s.trim().to_ascii_lowercase().as_str() {
            "ux" | "x" | "1" => Some(Direction::Ux),
            "uy" | "y" | "2" => Some(Direction::Uy),
            "uz" | "z" | "3" => Some(Direction::Uz),
            "rx" | "4" => Some(Direction::Rx),
            "ry" | "5" => Some(Direction::Ry),
            "rz" | "6" => Some(Direction::Rz),
            _ => None,
        }
    }
}

impl fmt::Display for Direction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = ["ux", "uy", "uz", "rx", "ry", "rz"][self.component()];
        f.write_str(s)
    }
}

/// What one global DOF is.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Dof {
    /// A nodal displacement or rotation.
    Node { node: NodeId, dir: Direction },
    /// A DOF that belongs to no mesh node: a controller state `xc_i`, a
    /// virtual mass, a scalar spring-mass chain coordinate.
    Internal { label: String },
}

impl fmt::Display for Dof {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Dof::Node { node, dir } => write!(f, "node {node} {dir}"),
            Dof::Internal { label } => f.write_str(label),
        }
    }
}

/// Global index ↔ [`Dof`], both ways.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct DofMap {
    dofs: Vec<Dof>,
    #[serde(skip)]
    index: HashMap<Dof, usize>,
}

impl DofMap {
    /// An empty map.
    pub fn new() -> Self {
        Self::default()
    }

    /// `n` internal DOFs labelled `x1 … xn` (the paper's scalar examples).
    pub fn scalar_chain(n: usize) -> Self {
        let mut map = Self::new();
        for i in 0..n {
            map.push(Dof::Internal {
                label: format!("x{}", i + 1),
            });
        }
        map
    }

    /// Appends a DOF and returns its global index. A DOF already present
    /// keeps its index.
    pub fn push(&mut self, dof: Dof) -> usize {
        if let Some(&i) = self.index.get(&dof) {
            return i;
        }
        let i = self.dofs.len();
        self.index.insert(dof.clone(), i);
        self.dofs.push(dof);
        i
    }

    /// Number of DOFs.
    pub fn len(&self) -> usize {
        self.dofs.len()
    }

    /// True if there are none.
    pub fn is_empty(&self) -> bool {
        self.dofs.is_empty()
    }

    /// The DOF at global index `i`.
    pub fn dof(&self, i: usize) -> &Dof {
        &self.dofs[i]
    }

    /// All DOFs in index order.
    pub fn dofs(&self) -> &[Dof] {
        &self.dofs
    }

    /// Global index of a nodal DOF.
    pub fn index_of(&self, node: NodeId, dir: Direction) -> Option<usize> {
        self.index.get(&Dof::Node { node, dir }).copied()
    }

    /// The directions in which `node` has a DOF here (none for a node the
    /// map does not hold, or one whose DOFs are all constrained): what a
    /// message about a missing DOF of that node lists.
    pub fn free_directions(&self, node: NodeId) -> Vec<Direction> {
        Direction::ALL
            .into_iter()
            .filter(|&d| self.index_of(node, d).is_some())
            .collect()
    }

    /// Global index of any DOF.
    pub fn index(&self, dof: &Dof) -> Option<usize> {
        self.index.get(dof).copied()
    }

    /// A printable label for index `i` (`"node 12 uz"`, `"xc3"`, or
    /// `"#i"` past the end).
    pub fn label(&self, i: usize) -> String {
        self.dofs
            .get(i)
            .map(|d| d.to_string())
            .unwrap_or_else(|| format!("#{i}"))
    }

    /// A map from DOFs in index order (DOF `i` is `dofs[i]`), building the
    /// reverse index in one pass (for assemblers numbering 10⁶ DOFs).
    ///
    /// # Panics
    /// If a DOF appears twice: a numbering bug in the caller.
    pub fn from_dofs(dofs: Vec<Dof>) -> Self {
        let mut index = HashMap::with_capacity(dofs.len());
        for (i, d) in dofs.iter().enumerate() {
            let previous = index.insert(d.clone(), i);
            assert!(previous.is_none(), "DOF {d} numbered twice");
        }
        DofMap { dofs, index }
    }

    /// Rebuilds the reverse index (needed after deserialising).
    pub fn reindex(&mut self) {
        self.index = self
            .dofs
            .iter()
            .enumerate()
            .map(|(i, d)| (d.clone(), i))
            .collect();
    }

    /// This map followed by `other` (closed-loop assembly appends the
    /// controller DOFs after the plant's).
    pub fn concat(&self, other: &DofMap) -> DofMap {
        let mut out = self.clone();
        for d in &other.dofs {
            out.push(d.clone());
        }
        out
    }
}
