//! Controllers in **physical form**: a network of virtual masses, springs
//! and dashpots connected to plant *ports* (collocated sensor/actuator
//! points), to each other and to virtual ground.
//!
//! Every point has an absolute coordinate, linear in `w = [z; xc]`, where
//! `z = T x` are the port coordinates (`T` is `q × n`, one row per port)
//! and `xc` the controller DOFs: a port is `z_i`, a virtual mass is
//! `xc_j` — or `z_r + xc_j` when it is declared *relative to* port `r`
//! (Example 4: `xc` is the position of `mc` relative to `m`) — and ground
//! is `0`. An element of value `c` between points `P` and `Q` adds
//! `c a aᵀ`, `a = abs(P) − abs(Q)`, to the quadratic form of its kind:
//! springs to `K_w`, dashpots to `D_w`, inerters (and each virtual mass,
//! an inerter to ground) to `M_w`. With `B = Tᵀ` and one sensor per port
//! and kind that the network touches, the closed loop of Eq. 12 is
//!
//! $$ X_t = \begin{bmatrix} X + T^T X_{zz} T & T^T X_{zc} \\ X_{cz} T & X_{cc} \end{bmatrix},
//!    \quad X \in \{M, D, K\}, $$
//!
//! i.e. the controller matrices are read back from the network:
//! `Mc = M_cc`, `Dc = D_cc`, `Kc = K_cc`, `Hdc = −K_zc`, `Hvc = −D_zc`,
//! `Hac = −M_zc`, `Bc = [−K_cz, −D_cz, −M_cz]` on the displacement,
//! velocity and acceleration sensors, `G = [K_zz, D_zz, M_zz]`. Every
//! element with a non-negative value is passive, so `Kt, Dt ⪰` the plant's
//! and `Mt ≻ 0`: the matrix form ([`crate::design`]) with the same
//! elements gives the same closed loop.
//!
//! ```
//! use dashpot_control::network::{Element, ElementKind, Network, Port, VirtualMass};
//! use dashpot_control::instrument::DofRef;
//! // Example 1: mc on a spring kc to the plant mass, dashpot dc to ground
//! let net = Network {
//!     ports: vec![Port::at("m", DofRef::label("x1"))],
//!     masses: vec![VirtualMass { name: "mc".into(), mass: 0.5, relative_to: None }],
//!     elements: vec![
//!         Element::new(ElementKind::Spring, "m", "mc", 10.0),
//!         Element::new(ElementKind::Dashpot, "mc", "ground", 0.3),
//!     ],
//! };
//! let r = net.realize().unwrap();
//! assert_eq!((r.sensors.len(), r.actuators.len(), r.controller.nc()), (1, 1, 1));
//! let g = r.controller.G.to_dense();
//! assert_eq!(g[(0, 0)], 10.0); // u = kc (xc − x)
//! ```
use std::collections::HashMap;

use faer::Mat;
use serde::Serialize;

use crate::controller::Controller;
use crate::dense;
use crate::error::{ControlError, Result};
use crate::instrument::{Actuator, DofRef, Quantity, Sensor};

/// A plant port: a collocated actuator (force distribution `Σ c_k e_k`)
/// and sensor (`Σ c_k x_k`, its displacement, velocity or acceleration).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Port {
    pub name: String,
    pub terms: Vec<(DofRef, f64)>,
}

impl Port {
    /// A port on one DOF.
    pub fn at(name: impl Into<String>, dof: DofRef) -> Self {
        Port {
            name: name.into(),
            terms: vec![(dof, 1.0)],
        }
    }
    /// A relative port `x_a − x_b` (a strut between two nodes).
    pub fn relative(name: impl Into<String>, a: DofRef, b: DofRef) -> Self {
        Port {
            name: name.into(),
            terms: vec![(a, 1.0), (b, -1.0)],
        }
    }
}

/// A virtual mass: one controller DOF.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct VirtualMass {
    pub name: String,
    /// Its mass (an inerter to ground on its absolute coordinate).
    pub mass: f64,
    /// If set, the DOF is the displacement relative to this port
    /// (absolute position `z_r + xc`).
    pub relative_to: Option<String>,
}

/// What an element contributes to.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize)]
pub enum ElementKind {
    /// Stiffness `k (a − b)²/2` in the potential energy.
    Spring,
    /// Damping `c (a' − b')²/2` in the dissipation function.
    Dashpot,
    /// Inertance `b (a' − b')²/2` in the kinetic energy (to ground: a mass).
    Inerter,
}

/// A two-point element; `a` and `b` name ports, virtual masses or `ground`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Element {
    pub kind: ElementKind,
    pub a: String,
    pub b: String,
    pub value: f64,
}

impl Element {
    pub fn new(kind: ElementKind, a: impl Into<String>, b: impl Into<String>, value: f64) -> Self {
        Element {
            kind,
            a: a.into(),
            b: b.into(),
            value,
        }
    }
}

/// A mechanical network of virtual elements (see the module docs).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Network {
    pub ports: Vec<Port>,
    pub masses: Vec<VirtualMass>,
    pub elements: Vec<Element>,
}

/// A network read back as plant channels and a controller.
#[derive(Clone, Debug)]
pub struct Realization {
    /// One sensor per (port, kind) the network touches, displacement
    /// sensors first, then velocity, then acceleration; labels
    /// `PORT.d`, `PORT.v`, `PORT.a`.
    pub sensors: Vec<Sensor>,
    /// One actuator per coupled port, labelled by the port name.
    pub actuators: Vec<Actuator>,
    pub controller: Controller,
}

/// The name of virtual ground in a network.
pub const GROUND: &str = "ground";

impl Network {
    /// Adds a port `name` on `dof` carrying a grounded virtual absorber
    /// (a virtual mass `NAME.mc` of `mass` on a spring `stiffness` to the
    /// port, with a dashpot `absorber_damping` from the mass to ground) and
    /// a direct-velocity dashpot `port_damping` from the port to ground.
    /// Every element is passive, so the closed loop stays certifiable.
    pub fn add_absorber_port(
        &mut self,
        name: &str,
        dof: DofRef,
        mass: f64,
        stiffness: f64,
        absorber_damping: f64,
        port_damping: f64,
    ) {
        self.ports.push(Port::at(name, dof));
        let mc = format!("{name}.mc");
        self.masses.push(VirtualMass {
            name: mc.clone(),
            mass,
            relative_to: None,
        });
        self.elements
            .push(Element::new(ElementKind::Spring, name, &mc, stiffness));
        self.elements.push(Element::new(
            ElementKind::Dashpot,
            &mc,
            GROUND,
            absorber_damping,
        ));
        self.elements.push(Element::new(
            ElementKind::Dashpot,
            name,
            GROUND,
            port_damping,
        ));
    }

    /// Builds `M_w, D_w, K_w` and reads back the controller (module docs).
    pub fn realize(&self) -> Result<Realization> {
        let q = self.ports.len();
        let nc = self.masses.len();
        let nw = q + nc;
        let mut index: HashMap<&str, usize> = HashMap::new();
        for (i, p) in self.ports.iter().enumerate() {
            if p.name == GROUND || index.insert(&p.name, i).is_some() {
                return Err(ControlError::DuplicateLabel(p.name.clone()));
            }
        }
        for (j, m) in self.masses.iter().enumerate() {
            if m.name == GROUND || index.insert(&m.name, q + j).is_some() {
                return Err(ControlError::DuplicateLabel(m.name.clone()));
            }
            if !(m.mass.is_finite() && m.mass > 0.0) {
                return Err(ControlError::Design(format!(
                    "virtual mass `{}`: mass = {} must be positive",
                    m.name, m.mass
                )));
            }
        }
        // abs(point) as a vector over w
        let abs = |name: &str, element: &str| -> Result<Vec<(usize, f64)>> {
            if name == GROUND {
                return Ok(Vec::new());
            }
            let &i = index.get(name).ok_or_else(|| ControlError::UnknownPoint {
                element: element.to_string(),
                point: name.to_string(),
            })?;
            let mut v = vec![(i, 1.0)];
            if i >= q {
                if let Some(r) = &self.masses[i - q].relative_to {
                    match index.get(r.as_str()) {
                        Some(&ri) if ri < q => v.push((ri, 1.0)),
                        _ => {
                            return Err(ControlError::UnknownPoint {
                                element: format!("virtual mass `{name}` relative_to"),
                                point: r.clone(),
                            })
                        }
                    }
                }
            }
            Ok(v)
        };
        let mut forms = [
            Mat::<f64>::zeros(nw, nw),
            Mat::zeros(nw, nw),
            Mat::zeros(nw, nw),
        ]; // M, D, K
        let mut add = |form: usize, a: &[(usize, f64)], b: &[(usize, f64)], c: f64| {
            let mut v: Vec<(usize, f64)> = a.to_vec();
            v.extend(b.iter().map(|&(i, x)| (i, -x)));
            for &(i, vi) in &v {
                for &(j, vj) in &v {
                    forms[form][(i, j)] += c * vi * vj;
                }
            }
        };
        for m in &self.masses {
            let a = abs(&m.name, &m.name)?;
            add(0, &a, &[], m.mass);
        }
        for (e_i, e) in self.elements.iter().enumerate() {
            let label = format!("{:?} #{} ({} – {})", e.kind, e_i + 1, e.a, e.b);
            if !(e.value.is_finite() && e.value >= 0.0) {
                return Err(ControlError::Design(format!(
                    "{label}: value {} must be non-negative (a negative element is not passive)",
                    e.value
                )));
            }
            let a = abs(&e.a, &label)?;
            let b = abs(&e.b, &label)?;
            let form = match e.kind {
                ElementKind::Inerter => 0,
                ElementKind::Dashpot => 1,
                ElementKind::Spring => 2,
            };
            add(form, &a, &b, e.value);
        }
        // which ports are coupled, and which sensors they need
        let kinds = [
            (2usize, Quantity::Displacement, "d"),
            (1, Quantity::Velocity, "v"),
            (0, Quantity::Acceleration, "a"),
        ];
        let touches = |form: usize, i: usize| (0..nw).any(|j| forms[form][(i, j)] != 0.0);
        let mut act_of = vec![None; q];
        let mut actuators = Vec::new();
        for (i, p) in self.ports.iter().enumerate() {
            if (0..3).any(|f| touches(f, i)) {
                act_of[i] = Some(actuators.len());
                actuators.push(Actuator {
                    label: p.name.clone(),
                    terms: p.terms.clone(),
                });
            }
        }
        let mut sensors = Vec::new();
        let mut sensor_of = vec![[None; 3]; q];
        for &(form, quantity, suffix) in &kinds {
            for (i, p) in self.ports.iter().enumerate() {
                if touches(form, i) {
                    sensor_of[i][form] = Some(sensors.len());
                    sensors.push(Sensor {
                        label: format!("{}.{suffix}", p.name),
                        quantity,
                        terms: p.terms.clone(),
                    });
                }
            }
        }
        let (m, pa) = (sensors.len(), actuators.len());
        let mut bc = Mat::<f64>::zeros(nc, m);
        let mut g = Mat::<f64>::zeros(pa, m);
        let mut hc = [
            Mat::<f64>::zeros(pa, nc),
            Mat::zeros(pa, nc),
            Mat::zeros(pa, nc),
        ];
        for f in 0..3 {
            let x = &forms[f];
            for i in 0..q {
                let Some(a) = act_of[i] else { continue };
                for c in 0..nc {
                    hc[f][(a, c)] = -x[(i, q + c)];
                }
                for i2 in 0..q {
                    if let Some(s) = sensor_of[i2][f] {
                        g[(a, s)] += x[(i, i2)];
                    }
                }
            }
            for i in 0..q {
                if let Some(s) = sensor_of[i][f] {
                    for c in 0..nc {
                        bc[(c, s)] = -x[(q + c, i)];
                    }
                }
            }
        }
        let block = |f: usize| Mat::from_fn(nc, nc, |i, j| forms[f][(q + i, q + j)]);
        let mut dofs = dashpot_core::DofMap::new();
        for mm in &self.masses {
            dofs.push(dashpot_core::Dof::Internal {
                label: mm.name.clone(),
            });
        }
        let [ha, hv, hd] = hc;
        Ok(Realization {
            sensors,
            actuators,
            controller: Controller {
                dofs,
                Mc: dense::to_sparse(&block(0)),
                Dc: dense::to_sparse(&block(1)),
                Kc: dense::to_sparse(&block(2)),
                Bc: dense::to_sparse(&bc),
                Hac: dense::to_sparse(&ha),
                Hvc: dense::to_sparse(&hv),
                Hdc: dense::to_sparse(&hd),
                G: dense::to_sparse(&g),
            },
        })
    }
}
