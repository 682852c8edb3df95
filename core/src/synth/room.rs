//! Room layout: floor, walls, optional ceiling, furniture placed by rejection sampling,
//! deliberate touching same-class groups, flat objects on walls. [`super::tessellate`] turns a
//! layout into a scan.

use std::collections::HashMap;
use std::f32::consts::{FRAC_PI_2, PI, TAU};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::furniture::{self, Furniture, Kind, Mount, u};
use super::geometry::{Aabb, Pose, Shape};
use super::tessellate::tessellate;
use super::{RoomParams, SynthRoom};
use crate::{Error, Result};

/// Vertices a furniture instance must keep (ScanNet's evaluation drops instances under 100).
const MIN_OBJECT_VERTICES: usize = 150;
/// Target number of vertices tessellated per furniture object when the room spacing is coarse.
const OBJECT_VERTEX_BUDGET: f32 = 450.0;
/// Clearance between objects that are not in the same touching group.
const CLEARANCE: f32 = 0.03;

/// Room themes, which bias the furniture classes drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Theme {
    Office,
    Living,
    Bedroom,
    Kitchen,
    Bathroom,
}

impl Theme {
    fn weights(self) -> &'static [(Kind, f32)] {
        use Kind::*;
        match self {
            Theme::Office => &[
                (Chair, 3.0),
                (Table, 1.5),
                (Desk, 2.5),
                (Cabinet, 2.0),
                (Bookshelf, 1.5),
                (OtherFurniture, 1.0),
                (Sofa, 0.5),
                (Refrigerator, 0.2),
                (Counter, 0.3),
            ],
            Theme::Living => &[
                (Sofa, 2.0),
                (Table, 1.5),
                (Chair, 2.0),
                (Bookshelf, 1.0),
                (Cabinet, 1.5),
                (OtherFurniture, 1.5),
                (Desk, 0.5),
            ],
            Theme::Bedroom => &[
                (Bed, 2.0),
                (Cabinet, 2.0),
                (Desk, 1.0),
                (Chair, 1.5),
                (OtherFurniture, 1.5),
                (Bookshelf, 0.8),
                (Sofa, 0.4),
            ],
            Theme::Kitchen => &[
                (Counter, 2.0),
                (Cabinet, 2.0),
                (Refrigerator, 1.2),
                (Table, 1.2),
                (Chair, 2.0),
                (Sink, 0.8),
                (OtherFurniture, 0.6),
            ],
            Theme::Bathroom => &[
                (Toilet, 2.0),
                (Sink, 1.5),
                (Bathtub, 1.2),
                (Cabinet, 1.0),
                (OtherFurniture, 0.6),
                (Counter, 0.4),
            ],
        }
    }

    fn flat_weights(self) -> &'static [(Kind, f32)] {
        use Kind::*;
        match self {
            Theme::Bathroom => &[(Door, 2.0), (Picture, 1.0), (Window, 1.0), (Curtain, 0.5)],
            _ => &[(Picture, 3.0), (Window, 2.0), (Door, 1.5), (Curtain, 1.0)],
        }
    }
}

/// Kinds that a room rarely holds more than one of.
fn is_singular(kind: Kind) -> bool {
    matches!(
        kind,
        Kind::Bed | Kind::Bathtub | Kind::Refrigerator | Kind::Sofa | Kind::Door
    )
}

fn pick(rng: &mut ChaCha8Rng, weights: &[(Kind, f32)], counts: &HashMap<Kind, usize>) -> Kind {
    let w = |k: Kind, w: f32| {
        let c = counts.get(&k).copied().unwrap_or(0) as f32;
        if is_singular(k) {
            w / (1.0 + 4.0 * c)
        } else {
            w
        }
    };
    let total: f32 = weights.iter().map(|&(k, x)| w(k, x)).sum();
    let mut r = u(rng, 0.0, total);
    for &(k, x) in weights {
        r -= w(k, x);
        if r <= 0.0 {
            return k;
        }
    }
    weights[weights.len() - 1].0
}

/// An object inside a group, with its pose in the group frame.
#[derive(Debug, Clone)]
struct Member {
    furn: Furniture,
    pose: Pose,
}

/// Objects placed together (a touching same-class group, or a single object).
#[derive(Debug, Clone)]
struct Group {
    members: Vec<Member>,
    mount: Mount,
    /// Only quarter-turn orientations (rows that must stay aligned with each other).
    quarter_turns: bool,
}

impl Group {
    fn single(furn: Furniture) -> Self {
        let mount = furn.mount;
        Group {
            members: vec![Member {
                furn,
                pose: Pose::identity(),
            }],
            mount,
            quarter_turns: false,
        }
    }

    fn aabb(&self) -> Aabb {
        self.members.iter().fold(Aabb::empty(), |b, m| {
            b.union(&m.pose.transform_aabb(&m.furn.aabb()))
        })
    }
}

/// A placed object in world coordinates.
#[derive(Debug, Clone)]
pub(super) struct Placed {
    pub(super) furn: Furniture,
    pub(super) pose: Pose,
    pub(super) aabb: Aabb,
}

/// Everything about a room except its tessellation.
#[derive(Debug, Clone)]
pub(crate) struct Layout {
    pub(super) size: [f32; 3],
    pub(super) ceiling: bool,
    pub(super) placed: Vec<Placed>,
    pub(super) floor_color: [f32; 3],
    pub(super) wall_colors: [[f32; 3]; 4],
    pub(super) ceiling_color: [f32; 3],
    pub(super) light: [f32; 3],
    pub(super) spacing: f32,
}

impl Layout {
    /// Number of furniture objects.
    pub fn furniture_count(&self) -> usize {
        self.placed.len()
    }
}

fn wall_pose(
    wi: usize,
    local: &Aabb,
    gap: f32,
    size: [f32; 3],
    rng: &mut ChaCha8Rng,
) -> Option<Pose> {
    let yaw = [PI, 0.0, FRAC_PI_2, -FRAC_PI_2][wi];
    let r = Pose::new(yaw, [0.0; 3]).transform_aabb(local);
    let [w, d, _] = size;
    let t = match wi {
        0 | 1 => {
            let span = r.size(0);
            if span > w {
                return None;
            }
            let x = u(rng, 0.0, w - span) - r.min[0];
            let y = if wi == 0 {
                gap - r.min[1]
            } else {
                d - gap - r.max[1]
            };
            [x, y, 0.0]
        }
        _ => {
            let span = r.size(1);
            if span > d {
                return None;
            }
            let y = u(rng, 0.0, d - span) - r.min[1];
            let x = if wi == 2 {
                gap - r.min[0]
            } else {
                w - gap - r.max[0]
            };
            [x, y, 0.0]
        }
    };
    Some(Pose::new(yaw, t))
}

fn free_pose(local: &Aabb, quarter: bool, size: [f32; 3], rng: &mut ChaCha8Rng) -> Option<Pose> {
    let yaw = if quarter || rng.random_bool(0.5) {
        FRAC_PI_2 * rng.random_range(0..4) as f32
    } else {
        u(rng, 0.0, TAU)
    };
    let r = Pose::new(yaw, [0.0; 3]).transform_aabb(local);
    if r.size(0) > size[0] || r.size(1) > size[1] {
        return None;
    }
    let x = u(rng, 0.0, size[0] - r.size(0)) - r.min[0];
    let y = u(rng, 0.0, size[1] - r.size(1)) - r.min[1];
    Some(Pose::new(yaw, [x, y, 0.0]))
}

struct Placer {
    size: [f32; 3],
    placed: Vec<Placed>,
    counts: HashMap<Kind, usize>,
    styles: HashMap<Kind, Vec<[f32; 3]>>,
}

impl Placer {
    fn fits(&self, world: &Aabb) -> bool {
        let s = self.size;
        let eps = 1e-3;
        world.min[0] >= -eps
            && world.min[1] >= -eps
            && world.min[2] >= -eps
            && world.max[0] <= s[0] + eps
            && world.max[1] <= s[1] + eps
            && world.max[2] <= s[2] - 0.05
    }

    /// Tries to place a group; returns whether it was placed.
    fn place(&mut self, group: Group, tries: usize, rng: &mut ChaCha8Rng) -> bool {
        let local = group.aabb();
        for _ in 0..tries {
            let pose = match group.mount {
                Mount::Wall { gap } => {
                    let wi = rng.random_range(0..4);
                    wall_pose(wi, &local, gap, self.size, rng)
                }
                Mount::Free => free_pose(&local, group.quarter_turns, self.size, rng),
            };
            let Some(pose) = pose else { continue };
            let members: Vec<(Pose, Aabb)> = group
                .members
                .iter()
                .map(|m| {
                    let p = pose.compose(&m.pose);
                    (p, p.transform_aabb(&m.furn.aabb()))
                })
                .collect();
            let ok = members.iter().all(|(_, b)| {
                self.fits(b) && self.placed.iter().all(|o| !o.aabb.overlaps(b, CLEARANCE))
            });
            if !ok {
                continue;
            }
            for (m, (p, b)) in group.members.into_iter().zip(members) {
                *self.counts.entry(m.furn.kind).or_insert(0) += 1;
                self.placed.push(Placed {
                    furn: m.furn,
                    pose: p,
                    aabb: b,
                });
            }
            return true;
        }
        false
    }

    /// Builds a single object, sometimes reusing the room's colour style for its class.
    fn object(&mut self, kind: Kind, rng: &mut ChaCha8Rng) -> Furniture {
        let mut f = furniture::build(kind, rng, self.size[2]);
        match self.styles.get(&kind) {
            Some(style) if style.len() == f.palette.len() && rng.random_bool(0.5) => {
                f.palette = style.clone();
            }
            Some(_) => {}
            None => {
                self.styles.insert(kind, f.palette.clone());
            }
        }
        f
    }
}

/// Same-dimension copies of `template` with shared (probability `share`) or fresh colours.
fn copies(
    template: &Furniture,
    n: usize,
    share: f64,
    fresh: impl Fn(&mut ChaCha8Rng) -> Furniture,
    rng: &mut ChaCha8Rng,
) -> Vec<Furniture> {
    let shared = rng.random_bool(share);
    (0..n)
        .map(|_| {
            let mut f = template.clone();
            if !shared {
                let other = fresh(rng);
                if other.palette.len() == f.palette.len() {
                    f.palette = other.palette;
                }
            }
            f
        })
        .collect()
}

/// A row of `n` objects side by side along x, touching, all facing −y.
fn row(objects: Vec<Furniture>) -> Vec<Member> {
    let widths: Vec<(f32, f32)> = objects
        .iter()
        .map(|f| {
            let b = f.aabb();
            (b.min[0], b.max[0])
        })
        .collect();
    let total: f32 = widths.iter().map(|(a, b)| b - a).sum();
    let mut x = -total / 2.0;
    objects
        .into_iter()
        .zip(widths)
        .map(|(furn, (a, b))| {
            let pose = Pose::new(0.0, [x - a, 0.0, 0.0]);
            x += b - a;
            Member { furn, pose }
        })
        .collect()
}

fn chairs_at_table(rng: &mut ChaCha8Rng, budget: usize, height: f32) -> Group {
    let chair = furniture::build(Kind::Chair, rng, height);
    let cb = chair.aabb();
    let (cw, cd) = (cb.size(0), cb.size(1));
    let two_sides = budget >= 5 && rng.random_bool(0.5);
    let cap = if two_sides {
        (budget - 1) / 2
    } else {
        budget - 1
    };
    let per_side = rng.random_range(2..=cap.clamp(2, 4));
    let len = u(rng, 1.0, 1.9).max(per_side as f32 * cw + 0.15);
    let depth = u(rng, 0.75, 1.0);
    let (parts, palette, _) = furniture::table(rng, Some((len, depth)));
    let table = Furniture {
        kind: Kind::Table,
        parts,
        palette,
        mount: Mount::Free,
    };
    let mut members = vec![Member {
        furn: table,
        pose: Pose::identity(),
    }];
    let sides: &[f32] = if two_sides { &[-1.0, 1.0] } else { &[-1.0] };
    let chairs = copies(
        &chair,
        per_side * sides.len(),
        0.7,
        |r| furniture::build(Kind::Chair, r, height),
        rng,
    );
    let mut chairs = chairs.into_iter();
    for &side in sides {
        let under = u(rng, 0.0, 0.035);
        let yaw = if side < 0.0 { PI } else { 0.0 };
        let y = side * (depth / 2.0 + cd / 2.0 - under);
        let row_members = row(chairs.by_ref().take(per_side).collect());
        for m in row_members {
            members.push(Member {
                pose: Pose::new(yaw, [0.0, y, 0.0]).compose(&m.pose),
                furn: m.furn,
            });
        }
    }
    Group {
        members,
        mount: Mount::Free,
        quarter_turns: true,
    }
}

fn same_class_row(
    kind: Kind,
    rng: &mut ChaCha8Rng,
    budget: usize,
    height: f32,
    max: usize,
) -> Group {
    let n = rng.random_range(2..=budget.clamp(2, max));
    let template = furniture::build(kind, rng, height);
    let objects = copies(
        &template,
        n,
        0.75,
        |r| furniture::build(kind, r, height),
        rng,
    );
    let mount = match kind {
        Kind::Chair if rng.random_bool(0.5) => Mount::Wall {
            gap: u(rng, 0.03, 0.3),
        },
        Kind::Chair | Kind::Table => Mount::Free,
        _ => Mount::Wall { gap: 0.0 },
    };
    Group {
        members: row(objects),
        mount,
        quarter_turns: true,
    }
}

fn cabinet_row(rng: &mut ChaCha8Rng, budget: usize) -> Group {
    let n = rng.random_range(2..=budget.clamp(2, 3));
    let w = u(rng, 0.45, 0.9);
    let d = u(rng, 0.4, 0.6);
    let h = if rng.random_bool(0.3) {
        u(rng, 1.6, 2.0)
    } else {
        u(rng, 0.7, 1.0)
    };
    let make = |r: &mut ChaCha8Rng| {
        let (parts, palette, mount) = furniture::cabinet_sized(r, w, d, h);
        Furniture {
            kind: Kind::Cabinet,
            parts,
            palette,
            mount,
        }
    };
    let template = make(rng);
    let objects = copies(&template, n, 0.8, make, rng);
    Group {
        members: row(objects),
        mount: Mount::Wall { gap: 0.0 },
        quarter_turns: true,
    }
}

/// A touching same-class group suited to the theme, using at most `budget` objects (≥ 2).
fn touching_group(theme: Theme, rng: &mut ChaCha8Rng, budget: usize, height: f32) -> Group {
    let r: f32 = u(rng, 0.0, 1.0);
    let table_ok = budget >= 3;
    match theme {
        Theme::Bathroom => {
            if r < 0.5 {
                same_class_row(Kind::Sink, rng, budget, height, 3)
            } else {
                cabinet_row(rng, budget)
            }
        }
        Theme::Kitchen if r < 0.6 && table_ok => chairs_at_table(rng, budget, height),
        Theme::Kitchen => cabinet_row(rng, budget),
        Theme::Bedroom if r < 0.45 => cabinet_row(rng, budget),
        Theme::Living if r < 0.1 => same_class_row(Kind::Table, rng, budget, height, 2),
        _ if r < 0.55 && table_ok => chairs_at_table(rng, budget, height),
        _ if r < 0.85 => same_class_row(Kind::Chair, rng, budget, height, 4),
        _ => cabinet_row(rng, budget),
    }
}

/// Two or three objects of related classes side by side, touching (a desk against a table, a
/// cabinet beside a bookshelf, a chair beside a sofa, a refrigerator beside a cabinet, a toilet
/// beside a sink): the pairs a 2-D foundation model confuses.
fn related_group(theme: Theme, rng: &mut ChaCha8Rng, height: f32) -> Group {
    use Kind::*;
    let choices: &[&[Kind]] = match theme {
        Theme::Office => &[
            &[Desk, Table],
            &[Cabinet, Bookshelf],
            &[Bookshelf, Cabinet, OtherFurniture],
        ],
        Theme::Living => &[&[Sofa, Chair], &[Bookshelf, Cabinet], &[Table, Desk]],
        Theme::Bedroom => &[
            &[Cabinet, Bookshelf],
            &[OtherFurniture, Cabinet],
            &[Desk, Table],
        ],
        Theme::Kitchen => &[
            &[Refrigerator, Cabinet],
            &[Counter, Table],
            &[Cabinet, OtherFurniture],
        ],
        Theme::Bathroom => &[&[Sink, Toilet], &[Cabinet, OtherFurniture]],
    };
    let kinds = choices[rng.random_range(0..choices.len())];
    let objects: Vec<Furniture> = kinds
        .iter()
        .map(|&k| furniture::build(k, rng, height))
        .collect();
    let wall = objects
        .iter()
        .all(|f| matches!(f.mount, Mount::Wall { .. }));
    Group {
        members: row(objects),
        mount: if wall {
            Mount::Wall { gap: 0.0 }
        } else {
            Mount::Free
        },
        quarter_turns: true,
    }
}

/// A bathtub, sometimes with its shower curtain hanging in front of it.
fn bathtub_group(placer: &mut Placer, rng: &mut ChaCha8Rng, budget: usize) -> Group {
    let tub = placer.object(Kind::Bathtub, rng);
    let tb = tub.aabb();
    let mut g = Group::single(tub);
    if budget >= 2 && rng.random_bool(0.6) {
        let mut curtain = furniture::build(Kind::ShowerCurtain, rng, placer.size[2]);
        let cb = curtain.aabb();
        let scale = (tb.size(0) * u(rng, 0.6, 1.0) / cb.size(0)).min(1.0);
        for p in &mut curtain.parts {
            if let Shape::Sheet { x0, x1, .. } = &mut p.shape {
                *x0 *= scale;
                *x1 *= scale;
            }
        }
        let y = tb.min[1] - 0.02 - cb.max[1];
        let x = u(rng, -0.5, 0.5) * (tb.size(0) * (1.0 - scale));
        g.members.push(Member {
            furn: curtain,
            pose: Pose::new(0.0, [x, y, 0.0]),
        });
    }
    g
}

/// Draws a room layout. `attempt` > 0 enlarges the room (when objects did not fit).
pub(crate) fn layout(rng: &mut ChaCha8Rng, params: &RoomParams) -> Result<Layout> {
    let theme = [
        Theme::Office,
        Theme::Living,
        Theme::Bedroom,
        Theme::Kitchen,
        Theme::Bathroom,
    ][rng.random_range(0..5)];
    let target = rng.random_range(params.min_objects..=params.max_objects);
    let mut w = u(rng, params.min_room_size, params.max_room_size);
    let mut d = u(rng, params.min_room_size, params.max_room_size);
    let h = u(rng, params.min_height, params.max_height);
    let need = 1.1 * target as f32 + 4.0;
    if w * d < need {
        let f = (need / (w * d)).sqrt();
        w = (w * f).min(params.max_room_size.max(w));
        d = (d * f).min(params.max_room_size.max(d));
    }
    let ceiling = rng.random_bool(params.ceiling_probability);
    let with_group = rng.random_bool(params.touching_group_probability);

    for _grow in 0..6 {
        let mut placer = Placer {
            size: [w, d, h],
            placed: Vec::new(),
            counts: HashMap::new(),
            styles: HashMap::new(),
        };
        // 1. The touching same-class group (leaving one object for the wall).
        if with_group && target >= 2 {
            let budget = if target >= 3 { target - 1 } else { target };
            for _ in 0..6 {
                let g = touching_group(theme, rng, budget, h);
                if placer.place(g, 60, rng) {
                    break;
                }
            }
        }
        // 1b. A touching group of related classes (scanned rooms).
        if params.related_group_probability > 0.0
            && rng.random_bool(params.related_group_probability)
            && target >= placer.placed.len() + 3
        {
            for _ in 0..6 {
                let g = related_group(theme, rng, h);
                if placer.place(g, 60, rng) {
                    break;
                }
            }
        }
        // 2. Flat objects on walls: at least one.
        let flats = (1 + rng.random_range(0..=2usize))
            .min(target.saturating_sub(placer.placed.len()).max(1));
        let mut placed_flats = 0;
        for _ in 0..flats * 8 {
            if placed_flats == flats {
                break;
            }
            let kind = pick(rng, theme.flat_weights(), &placer.counts);
            let f = placer.object(kind, rng);
            if placer.place(Group::single(f), 40, rng) {
                placed_flats += 1;
            }
        }
        // 3. The rest, from the theme's classes; small objects as a fallback.
        let mut failures = 0;
        while placer.placed.len() < target && failures < 40 {
            let budget = target - placer.placed.len();
            let kind = if failures > 25 {
                [Kind::Picture, Kind::OtherFurniture, Kind::Chair][failures % 3]
            } else {
                pick(rng, theme.weights(), &placer.counts)
            };
            let group = if kind == Kind::Bathtub {
                bathtub_group(&mut placer, rng, budget)
            } else {
                Group::single(placer.object(kind, rng))
            };
            if !placer.place(group, 40, rng) {
                failures += 1;
            }
        }
        if placer.placed.len() >= params.min_objects && placed_flats > 0 {
            let floor_color = match rng.random_range(0..3) {
                0 => furniture::wood(rng),
                1 => furniture::neutral(rng, 90.0, 200.0),
                _ => furniture::fabric(rng).map(|v| v * 0.7 + 40.0),
            };
            let wall_base = if rng.random_bool(0.6) {
                furniture::neutral(rng, 195.0, 245.0)
            } else {
                furniture::fabric(rng).map(|v| v * 0.3 + 160.0)
            };
            let wall_colors =
                [0, 1, 2, 3].map(|_| wall_base.map(|v| (v + u(rng, -5.0, 5.0)).clamp(0.0, 255.0)));
            let ceiling_color = furniture::neutral(rng, 220.0, 250.0);
            let l = [u(rng, -0.5, 0.5), u(rng, -0.5, 0.5), 1.0];
            let n = (l[0] * l[0] + l[1] * l[1] + 1.0).sqrt();
            return Ok(Layout {
                size: [w, d, h],
                ceiling,
                placed: placer.placed,
                floor_color,
                wall_colors,
                ceiling_color,
                light: l.map(|v| v / n),
                spacing: u(rng, 0.02, 0.04),
            });
        }
        w *= 1.15;
        d *= 1.15;
    }
    Err(Error::invalid(format!(
        "synth: could not place {} objects in a room (min_objects too large for the room size range {}..{} m)",
        params.min_objects, params.min_room_size, params.max_room_size
    )))
}

/// Puts clutter where a lived-in room has it (scanned rooms only): boxes and books on tables,
/// desks, counters and low cabinets and shelves, pillows on sofas. Each item stands on the
/// surface below its footprint, so the scan fuses it with its support.
pub(crate) fn add_clutter(layout: &mut Layout, rng: &mut ChaCha8Rng) {
    let mut items = Vec::new();
    for p in &layout.placed {
        let (count, side, height, kind) = match p.furn.kind {
            Kind::Table | Kind::Desk | Kind::Counter => (
                rng.random_range(0..=3),
                [0.08, 0.35],
                [0.03, 0.3],
                Kind::Clutter,
            ),
            Kind::Cabinet | Kind::Bookshelf | Kind::OtherFurniture if p.aabb.max[2] < 1.3 => (
                rng.random_range(0..=2),
                [0.08, 0.3],
                [0.05, 0.3],
                Kind::Clutter,
            ),
            Kind::Sofa => (
                rng.random_range(0..=2),
                [0.3, 0.45],
                [0.1, 0.16],
                Kind::Pillow,
            ),
            _ => continue,
        };
        let local = p.furn.aabb();
        for _ in 0..count {
            let (parts, palette, mount) = furniture::clutter_box(rng, side, height);
            let item = Furniture {
                kind,
                parts,
                palette,
                mount,
            };
            let ib = item.aabb();
            let (hx, hy) = (ib.size(0) / 2.0 + 0.02, ib.size(1) / 2.0 + 0.02);
            if local.size(0) < 2.0 * hx || local.size(1) < 2.0 * hy {
                continue;
            }
            let x = u(rng, local.min[0] + hx, local.max[0] - hx);
            // Pillows lean on the sofa's back (+y); other clutter anywhere on top.
            let y = if kind == Kind::Pillow {
                local.max[1] - hy - u(rng, 0.12, 0.25)
            } else {
                u(rng, local.min[1] + hy, local.max[1] - hy)
            };
            let Some(z) = [
                [-1.0, -1.0],
                [1.0, -1.0],
                [-1.0, 1.0],
                [1.0, 1.0],
                [0.0, 0.0],
            ]
            .iter()
            .map(|c| {
                p.furn
                    .top_at([x + c[0] * (hx - 0.02), y + c[1] * (hy - 0.02)])
            })
            .collect::<Option<Vec<f32>>>()
            .and_then(|v| v.into_iter().reduce(f32::max)) else {
                continue;
            };
            let pose = p.pose.compose(&Pose::new(u(rng, -0.4, 0.4), [x, y, z]));
            let aabb = pose.transform_aabb(&ib);
            items.push(Placed {
                furn: item,
                pose,
                aabb,
            });
        }
    }
    layout.placed.extend(items);
}

/// Tessellation spacing of furniture object `o` at room spacing `spacing`.
pub(super) fn object_spacing(furn: &Furniture, spacing: f32, mult: f32) -> f32 {
    (spacing.min((furn.area() / OBJECT_VERTEX_BUDGET).sqrt()) * mult).max(0.004)
}

/// Estimated vertex count at a spacing (visible fractions are rough).
fn estimate(layout: &Layout, spacing: f32) -> f32 {
    let [w, d, h] = layout.size;
    let shell = w * d * if layout.ceiling { 1.5 } else { 1.0 } + 2.0 * (w + d) * h;
    let objects: f32 = layout
        .placed
        .iter()
        .map(|p| {
            let s = object_spacing(&p.furn, spacing, 1.0);
            0.6 * p.furn.area() / (s * s)
        })
        .sum();
    0.95 * shell / (spacing * spacing) + objects
}

/// Generates the room for `seed` (see [`super::generate_room`]).
pub(crate) fn generate(seed: u64, params: &RoomParams) -> Result<SynthRoom> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let layout = layout(&mut rng, params)?;
    let structural = 5 + usize::from(layout.ceiling);
    let (lo, hi) = (params.min_points as f32, params.max_points as f32);
    let window = (lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo));
    // Start from the drawn scanner spacing, moved so that the estimate falls in the range.
    let mut spacing = layout.spacing;
    let target = estimate(&layout, spacing).clamp(window.0, window.1);
    for _ in 0..30 {
        let e = estimate(&layout, spacing);
        if (e - target).abs() < 0.02 * target {
            break;
        }
        spacing *= (e / target).sqrt();
    }
    let mut mult = vec![1.0f32; layout.furniture_count()];
    let noise_seed: u64 = rng.random();
    let mut last = 0;
    for _ in 0..12 {
        let mut noise_rng = ChaCha8Rng::seed_from_u64(noise_seed);
        let room = tessellate(&layout, spacing, &mult, params, &mut noise_rng);
        let count = room.mesh.len();
        last = count;
        let mut counts = vec![0usize; room.objects.len()];
        for &i in &room.instance {
            counts[i as usize] += 1;
        }
        let mut small = false;
        for (o, &c) in counts[structural..].iter().enumerate() {
            if c < MIN_OBJECT_VERTICES {
                mult[o] *= 0.7;
                small = true;
            }
        }
        let in_range = count >= params.min_points && count <= params.max_points;
        if in_range && !small {
            return Ok(room);
        }
        if !in_range {
            let t = (count as f32).clamp(window.0, window.1);
            spacing *= (count as f32 / t).sqrt();
        }
    }
    Err(Error::invalid(format!(
        "synth: room for seed {seed} did not reach {}..{} vertices with every object above {MIN_OBJECT_VERTICES} (last try: {last}); widen the point range",
        params.min_points, params.max_points
    )))
}
