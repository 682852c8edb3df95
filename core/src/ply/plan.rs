//! What to extract from each element (the vertex roles, faces, elements to skip).

use super::*;

/// Where a vertex property's value goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Role {
    X,
    Y,
    Z,
    R,
    G,
    B,
    A,
    Nx,
    Ny,
    Nz,
    Skip,
}

pub(super) const ROLES: usize = 10;

#[derive(Debug)]
pub(super) struct VertexPlan {
    /// Role of every property, in property order.
    pub(super) roles: Vec<Role>,
    /// Type of the colour channels (R, G, B, A), for scaling.
    pub(super) colour_types: [Scalar; 4],
    pub(super) colours: bool,
    pub(super) alpha: bool,
    pub(super) normals: bool,
}

#[derive(Debug)]
pub(super) enum ElementPlan {
    Vertex(VertexPlan),
    /// Face element; the index of the vertex-index list property.
    Face(usize),
    Skip,
}

pub(super) struct Plan {
    pub(super) elements: Vec<ElementPlan>,
    pub(super) num_vertices: usize,
}

impl Plan {
    pub(super) fn new(header: &Header, origin: &Path) -> Result<Plan> {
        let Some(vertex) = header.elements.iter().find(|e| e.name == "vertex") else {
            return Err(Error::format(
                origin,
                "PLY header declares no vertex element",
            ));
        };
        let mut elements = Vec::with_capacity(header.elements.len());
        for el in &header.elements {
            elements.push(match el.name.as_str() {
                "vertex" => ElementPlan::Vertex(VertexPlan::new(el, origin)?),
                "face" => {
                    let Some(i) = el.props.iter().position(|p| {
                        matches!(p.kind, PropKind::List { .. })
                            && (p.name == "vertex_indices" || p.name == "vertex_index")
                    }) else {
                        return Err(Error::format(
                            origin,
                            "element face has no list property vertex_indices (or vertex_index)",
                        ));
                    };
                    ElementPlan::Face(i)
                }
                _ => ElementPlan::Skip,
            });
        }
        Ok(Plan {
            elements,
            num_vertices: vertex.count,
        })
    }
}

impl VertexPlan {
    pub(super) fn new(el: &Element, origin: &Path) -> Result<VertexPlan> {
        let mut roles = Vec::with_capacity(el.props.len());
        let mut types: [Option<Scalar>; ROLES] = [None; ROLES];
        for p in &el.props {
            let role = match p.name.as_str() {
                "x" => Role::X,
                "y" => Role::Y,
                "z" => Role::Z,
                "red" | "r" => Role::R,
                "green" | "g" => Role::G,
                "blue" | "b" => Role::B,
                "alpha" | "a" => Role::A,
                "nx" => Role::Nx,
                "ny" => Role::Ny,
                "nz" => Role::Nz,
                _ => Role::Skip,
            };
            let role = match (role, &p.kind) {
                (Role::Skip, _) => Role::Skip,
                (r, PropKind::Scalar(t)) => {
                    if types[r as usize].is_some() {
                        return Err(Error::format(
                            origin,
                            format!(
                                "element vertex: property {} duplicates another name for the \
                                 same value",
                                p.name
                            ),
                        ));
                    }
                    types[r as usize] = Some(*t);
                    r
                }
                (_, PropKind::List { .. }) => {
                    if matches!(role, Role::X | Role::Y | Role::Z) {
                        return Err(Error::format(
                            origin,
                            format!(
                                "element vertex: property {} is a list, expected a scalar",
                                p.name
                            ),
                        ));
                    }
                    Role::Skip
                }
            };
            roles.push(role);
        }
        for (r, name) in [(Role::X, "x"), (Role::Y, "y"), (Role::Z, "z")] {
            if types[r as usize].is_none() {
                return Err(Error::format(
                    origin,
                    format!("element vertex has no property {name}"),
                ));
            }
        }
        let has = |r: Role| types[r as usize].is_some();
        let colours = has(Role::R) && has(Role::G) && has(Role::B);
        let alpha = colours && has(Role::A);
        let normals = has(Role::Nx) && has(Role::Ny) && has(Role::Nz);
        // Properties whose value is not used become Skip, so they cost nothing.
        for r in &mut roles {
            let used = match r {
                Role::R | Role::G | Role::B => colours,
                Role::A => alpha,
                Role::Nx | Role::Ny | Role::Nz => normals,
                _ => true,
            };
            if !used {
                *r = Role::Skip;
            }
        }
        let t = |r: Role| types[r as usize].unwrap_or(Scalar::U8);
        Ok(VertexPlan {
            roles,
            colour_types: [t(Role::R), t(Role::G), t(Role::B), t(Role::A)],
            colours,
            alpha,
            normals,
        })
    }
}
