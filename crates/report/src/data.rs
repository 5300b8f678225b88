//! What a report contains. Plain data, filled by the caller.
use serde::Serialize;

/// Everything the report shows.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ReportData {
    pub title: String,
    pub model: ModelSection,
    pub certificate: Option<CertificateSection>,
    pub open_loop: ModeTable,
    pub closed_loop: ModeTable,
    /// Poles `(Re λ, Im λ)` in rad/s (upper half plane).
    pub open_poles: Vec<(f64, f64)>,
    pub closed_poles: Vec<(f64, f64)>,
    pub frf: Vec<FrfCurve>,
    pub mode_shapes: Vec<ModeShape>,
    pub controller_matrices: Vec<NamedMatrix>,
    /// `(stage, seconds)`.
    pub timings: Vec<(String, f64)>,
}

/// Model summary lines.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ModelSection {
    pub source: String,
    pub nodes: usize,
    pub elements: usize,
    pub dof: usize,
    pub nnz: usize,
    pub total_mass: f64,
    pub centre_of_mass: [f64; 3],
    pub controller_dof: usize,
    pub actuators: Vec<String>,
    pub sensors: Vec<String>,
}

/// The stability certificate as the control crate states it.
#[derive(Clone, Debug, Default, Serialize)]
pub struct CertificateSection {
    pub verdict: String,
    pub reason: String,
    /// `(matrix, positive, zero, negative)` for Mt, Kt, Dt.
    pub inertia: Vec<(String, usize, usize, usize)>,
    pub uncontrolled_rigid_body_modes: usize,
}

/// A table of modes with its completeness statement.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ModeTable {
    /// The rigid-body and the oscillating (elastic) modes: in the
    /// closed-loop table as many elastic rows as in the open-loop one.
    pub rows: Vec<ModeRow>,
    /// The real (overdamped) poles found among them (closed loop: the
    /// controller's virtual masses on strong dashpots, which are not
    /// structural modes), listed apart from `rows` so that they do not
    /// take the place of a structural mode; kind
    /// [`ModeKind::Overdamped`], `damping_ratio` 1 (−1 for an unstable
    /// real pole), `λ = −ζ · 2π f`.
    pub overdamped: Vec<ModeRow>,
    pub completeness: String,
}

/// What kind of motion a mode is.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeKind {
    /// Zero frequency to rounding: its damping ratio is meaningless and
    /// is not shown.
    RigidBody,
    /// An oscillating (complex-pair) mode.
    #[default]
    Elastic,
    /// A real (non-oscillating) pole, e.g. a virtual mass on a strong dashpot.
    Overdamped,
}

impl ModeKind {
    /// Label for tables.
    pub fn label(self) -> &'static str {
        match self {
            ModeKind::RigidBody => "rigid body",
            ModeKind::Elastic => "elastic",
            ModeKind::Overdamped => "overdamped (real pole)",
        }
    }
}

/// One mode: frequency, damping ratio, and (closed loop) the open-loop
/// damping ratio of the mode it was paired with.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ModeRow {
    pub index: usize,
    pub frequency_hz: f64,
    pub damping_ratio: f64,
    pub open_loop_damping_ratio: Option<f64>,
    pub kind: ModeKind,
}

impl ModeRow {
    /// `|λ| = 2π f` (rad/s).
    pub fn magnitude(&self) -> f64 {
        2.0 * std::f64::consts::PI * self.frequency_hz
    }

    /// `Re λ = −ζ |λ|` (rad/s; for a real pole, λ itself).
    pub fn real_part(&self) -> f64 {
        -self.damping_ratio * self.magnitude()
    }
}

/// What the closed-loop list of real poles ([`ModeTable::overdamped`])
/// holds, in words (under its heading in the HTML and Markdown).
pub const OVERDAMPED_NOTE: &str = "Not structural modes and not counted among the modes above \
(typically the controller's virtual masses on strong dashpots): every real pole the damped-mode \
solve found with |λ| up to the highest mode tabulated above.";

/// One FRF magnitude curve, open versus closed loop.
#[derive(Clone, Debug, Default, Serialize)]
pub struct FrfCurve {
    pub label: String,
    pub frequency_hz: Vec<f64>,
    pub open: Vec<f64>,
    pub closed: Vec<f64>,
}

/// A mode shape as line segments, undeformed and deformed (already
/// scaled by the caller).
#[derive(Clone, Debug, Default, Serialize)]
pub struct ModeShape {
    pub title: String,
    pub undeformed: Vec<[[f64; 3]; 2]>,
    pub deformed: Vec<[[f64; 3]; 2]>,
}

/// A small matrix to print (controller matrices).
#[derive(Clone, Debug, Default, Serialize)]
pub struct NamedMatrix {
    pub name: String,
    pub rows: usize,
    pub cols: usize,
    /// `(row, col, value)` of the non-zeros.
    pub entries: Vec<(usize, usize, f64)>,
}

impl NamedMatrix {
    /// Dense row-major values (for printing; controller matrices are small).
    pub fn dense(&self) -> Vec<Vec<f64>> {
        let mut d = vec![vec![0.0; self.cols]; self.rows];
        for &(i, j, v) in &self.entries {
            d[i][j] += v;
        }
        d
    }
}
