//! Typed errors of the fem crate. Spec errors carry `FILE:LINE:COL`; mesh
//! errors name the element id or node id they are about.
use thiserror::Error;

/// Result alias for the fem crate.
pub type Result<T, E = FemError> = std::result::Result<T, E>;

/// What can be wrong with a spec file or a mesh.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum FemError {
    /// A spec file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    /// A spec file is malformed (syntax, unknown key, wrong type, bad
    /// value, undefined node set). Printed as `FILE:LINE:COL: message`.
    #[error("{file}:{line}:{col}: {message}")]
    Spec {
        file: String,
        line: usize,
        col: usize,
        message: String,
    },
    /// An element refers to a node index that does not exist.
    #[error("element {element}: node index {node} is undefined (the mesh has {count} nodes)")]
    UndefinedNode {
        element: u64,
        node: usize,
        count: usize,
    },
    /// A point mass, discrete element or support refers to a node index
    /// that does not exist.
    #[error("{what}: node index {node} is undefined (the mesh has {count} nodes)")]
    UndefinedItemNode {
        what: String,
        node: usize,
        count: usize,
    },
    /// The two nodes of an element coincide, or nearly: the length is at
    /// most `10⁻¹²` of the coordinates' magnitude (at least 1 m).
    #[error("element {element}: zero length (nodes {a} and {b} coincide or nearly: length {length:e} m, at most 1e-12 of the coordinate scale {scale:e} m)")]
    ZeroLength {
        element: u64,
        a: u64,
        b: u64,
        length: f64,
        scale: f64,
    },
    /// An element longer than [`crate::MAX_ELEMENT_LENGTH`] (or whose
    /// length overflows).
    #[error("element {element}: length {length:e} m exceeds {max:e} m (its stiffness E I / L³ would underflow)")]
    TooLong { element: u64, length: f64, max: f64 },
    /// An element refers to a section that does not exist or has the
    /// wrong kind (a beam section on a truss element or vice versa).
    #[error("element {element}: {reason}")]
    MissingSection { element: u64, reason: String },
    /// A section refers to a material that does not exist.
    #[error("element {element}: section {section} refers to undefined material {material}")]
    MissingMaterial {
        element: u64,
        section: usize,
        material: usize,
    },
    /// A frame's orientation vector is parallel to its axis.
    #[error(
        "element {element}: orientation vector {orientation:?} is parallel to the element axis"
    )]
    OrientationParallel { element: u64, orientation: [f64; 3] },
    /// A property that must be positive (E, A, I, J, ρ ≥ 0) is not.
    #[error("element {element}: {what} = {value:e} must be {rule}")]
    BadProperty {
        element: u64,
        what: &'static str,
        value: f64,
        rule: &'static str,
    },
    /// A lumped item (point mass, spring, dashpot) has a bad value.
    #[error("{what}: {message}")]
    BadItem { what: String, message: String },
    /// A point mass sits on a node that has no active DOF (no element or
    /// spring touches it, or it is fully supported).
    #[error("point mass on node {node}: the node has no active DOF (no element or spring touches it, or it is fully supported)")]
    MassOnInactiveNode { node: u64 },
    /// The model has no DOF at all.
    #[error("the model has no active degree of freedom")]
    NoDofs,
    /// An error from the core crate.
    #[error(transparent)]
    Core(#[from] dashpot_core::CoreError),
}

impl FemError {
    /// A spec error at byte offset `offset` of `text`.
    pub fn spec_at(file: &str, text: &str, offset: usize, message: impl Into<String>) -> FemError {
        let (line, col) = line_col(text, offset);
        FemError::Spec {
            file: file.to_string(),
            line,
            col,
            message: message.into(),
        }
    }
}

/// 1-based line and column (in characters) of byte `offset` in `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..floor_char_boundary(text, offset)];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map(|p| before[p + 1..].chars().count())
        .unwrap_or_else(|| before.chars().count())
        + 1;
    (line, col)
}

fn floor_char_boundary(s: &str, mut i: usize) -> usize {
    while i > 0 && !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}
