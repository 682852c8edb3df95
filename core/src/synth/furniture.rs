//! Parametric furniture of the 18 ScanNet benchmark classes, built from boxes, cylinders and
//! sheets in a local frame: footprint centred on the origin, standing on z = 0, back towards +y.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::geometry::{Aabb, Part, Shape, bx, cyl, cyl_capped};
use super::wall_items;

/// A furniture class (the 18 classes of the ScanNet instance benchmark).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Kind {
    Cabinet,
    Bed,
    Chair,
    Sofa,
    Table,
    Door,
    Window,
    Bookshelf,
    Picture,
    Counter,
    Desk,
    Curtain,
    Refrigerator,
    ShowerCurtain,
    Toilet,
    Sink,
    Bathtub,
    OtherFurniture,
    /// A pillow on a bed or a sofa (NYU40 pillow; not a benchmark class). Scanned rooms only.
    Pillow,
    /// Small clutter on furniture: boxes, books, a blanket (NYU40 otherprop; not evaluated).
    /// Scanned rooms only.
    Clutter,
}

impl Kind {
    /// The NYU40 label id.
    pub fn nyu40(self) -> u32 {
        match self {
            Kind::Cabinet => 3,
            Kind::Bed => 4,
            Kind::Chair => 5,
            Kind::Sofa => 6,
            Kind::Table => 7,
            Kind::Door => 8,
            Kind::Window => 9,
            Kind::Bookshelf => 10,
            Kind::Picture => 11,
            Kind::Counter => 12,
            Kind::Desk => 14,
            Kind::Curtain => 16,
            Kind::Refrigerator => 24,
            Kind::ShowerCurtain => 28,
            Kind::Toilet => 33,
            Kind::Sink => 34,
            Kind::Bathtub => 36,
            Kind::OtherFurniture => 39,
            Kind::Pillow => 18,
            Kind::Clutter => 40,
        }
    }

    /// The ScanNet benchmark class name.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Cabinet => "cabinet",
            Kind::Bed => "bed",
            Kind::Chair => "chair",
            Kind::Sofa => "sofa",
            Kind::Table => "table",
            Kind::Door => "door",
            Kind::Window => "window",
            Kind::Bookshelf => "bookshelf",
            Kind::Picture => "picture",
            Kind::Counter => "counter",
            Kind::Desk => "desk",
            Kind::Curtain => "curtain",
            Kind::Refrigerator => "refrigerator",
            Kind::ShowerCurtain => "shower curtain",
            Kind::Toilet => "toilet",
            Kind::Sink => "sink",
            Kind::Bathtub => "bathtub",
            Kind::OtherFurniture => "otherfurniture",
            Kind::Pillow => "pillow",
            Kind::Clutter => "otherprop",
        }
    }
}

/// Where an object goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Mount {
    /// Back (+y) against a wall, `gap` metres from it.
    Wall { gap: f32 },
    /// Anywhere on the floor, any orientation.
    Free,
}

/// One object in its local frame.
#[derive(Debug, Clone)]
pub(crate) struct Furniture {
    pub kind: Kind,
    pub parts: Vec<Part>,
    pub palette: Vec<[f32; 3]>,
    pub mount: Mount,
}

impl Furniture {
    /// Local bounding box of all parts.
    pub fn aabb(&self) -> Aabb {
        self.parts
            .iter()
            .fold(Aabb::empty(), |b, p| b.union(&p.shape.aabb()))
    }

    /// Total part surface area.
    pub fn area(&self) -> f32 {
        self.parts.iter().map(|p| p.shape.area()).sum()
    }
}

/// A uniform draw from `[a, b)`, or `a` when the range is empty.
pub(crate) fn u(rng: &mut ChaCha8Rng, a: f32, b: f32) -> f32 {
    if b > a { rng.random_range(a..b) } else { a }
}

pub(super) fn jitter(rng: &mut ChaCha8Rng, c: [f32; 3], amount: f32) -> [f32; 3] {
    let d = u(rng, -amount, amount);
    c.map(|v| (v + d + u(rng, -amount, amount) * 0.4).clamp(0.0, 255.0))
}

/// A wood tone.
pub(crate) fn wood(rng: &mut ChaCha8Rng) -> [f32; 3] {
    const W: [[f32; 3]; 6] = [
        [139.0, 94.0, 60.0],
        [160.0, 120.0, 80.0],
        [110.0, 75.0, 45.0],
        [190.0, 150.0, 105.0],
        [90.0, 60.0, 40.0],
        [205.0, 175.0, 130.0],
    ];
    let c = W[rng.random_range(0..W.len())];
    jitter(rng, c, 12.0)
}

/// A white, grey or black.
pub(crate) fn neutral(rng: &mut ChaCha8Rng, lo: f32, hi: f32) -> [f32; 3] {
    let v = u(rng, lo, hi);
    let tint = [u(rng, -6.0, 6.0), u(rng, -6.0, 6.0), u(rng, -6.0, 6.0)];
    [0, 1, 2].map(|i| (v + tint[i]).clamp(0.0, 255.0))
}

/// A muted fabric colour.
pub(crate) fn fabric(rng: &mut ChaCha8Rng) -> [f32; 3] {
    crate::colour::hsv(u(rng, 0.0, 1.0), u(rng, 0.2, 0.6), u(rng, 0.3, 0.8))
}

/// A saturated colour (pictures, books).
pub(super) fn bright(rng: &mut ChaCha8Rng) -> [f32; 3] {
    crate::colour::hsv(u(rng, 0.0, 1.0), u(rng, 0.4, 0.9), u(rng, 0.35, 0.95))
}

/// A surface colour for a furniture body: wood, neutral or fabric.
pub(super) fn body(rng: &mut ChaCha8Rng) -> [f32; 3] {
    match rng.random_range(0..3) {
        0 => wood(rng),
        1 => neutral(rng, 40.0, 230.0),
        _ => fabric(rng),
    }
}

/// A slightly different shade of `c` (a door panel on a cabinet body).
pub(super) fn shade_of(rng: &mut ChaCha8Rng, c: [f32; 3]) -> [f32; 3] {
    let f = if rng.random_bool(0.5) {
        u(rng, 0.75, 0.9)
    } else {
        u(rng, 1.1, 1.25)
    };
    c.map(|v| (v * f + u(rng, -8.0, 8.0)).clamp(0.0, 255.0))
}

/// Builds one object of `kind` with random dimensions and colours. `height` is the room
/// height (for doors, windows, curtains).
pub(crate) fn build(kind: Kind, rng: &mut ChaCha8Rng, height: f32) -> Furniture {
    let (parts, palette, mount) = match kind {
        Kind::Chair => chair(rng),
        Kind::Table => table(rng, None),
        Kind::Desk => desk(rng),
        Kind::Cabinet => cabinet(rng),
        Kind::Bed => bed(rng),
        Kind::Sofa => sofa(rng),
        Kind::Bookshelf => bookshelf(rng),
        Kind::Counter => counter(rng),
        Kind::Refrigerator => refrigerator(rng),
        Kind::Toilet => toilet(rng),
        Kind::Sink => sink(rng),
        Kind::Bathtub => bathtub(rng),
        Kind::OtherFurniture => other(rng),
        Kind::Door => wall_items::door(rng, height),
        Kind::Window => wall_items::window(rng, height),
        Kind::Picture => wall_items::picture(rng),
        Kind::Curtain => wall_items::curtain(rng, height, false),
        Kind::ShowerCurtain => wall_items::curtain(rng, height, true),
        Kind::Pillow | Kind::Clutter => clutter_box(rng, [0.1, 0.35], [0.04, 0.25]),
    };
    Furniture {
        kind,
        parts,
        palette,
        mount,
    }
}

pub(super) type Built = (Vec<Part>, Vec<[f32; 3]>, Mount);

fn chair(rng: &mut ChaCha8Rng) -> Built {
    let w = u(rng, 0.42, 0.56);
    let d = u(rng, 0.42, 0.55);
    let hs = u(rng, 0.42, 0.49);
    let ts = u(rng, 0.05, 0.08);
    let hb = u(rng, 0.35, 0.5);
    let tb = u(rng, 0.04, 0.07);
    let seat = body(rng);
    let legs = if rng.random_bool(0.5) {
        neutral(rng, 20.0, 90.0)
    } else {
        seat.map(|v| v * 0.8)
    };
    let mut parts = vec![
        bx([-w / 2.0, -d / 2.0, hs - ts], [w / 2.0, d / 2.0, hs], 0),
        bx([-w / 2.0, d / 2.0 - tb, hs], [w / 2.0, d / 2.0, hs + hb], 0),
    ];
    if rng.random_bool(0.7) {
        let r = u(rng, 0.014, 0.025);
        let (ix, iy) = (w / 2.0 - r - 0.01, d / 2.0 - r - 0.01);
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
            parts.push(cyl([sx * ix, sy * iy], r, 0.0, hs - ts, 1));
        }
    } else {
        // Office chair: a column on a disc base.
        let rb = (w.min(d) / 2.0 - 0.01).min(0.27);
        parts.push(cyl_capped([0.0, 0.0], rb, 0.0, 0.05, 1));
        parts.push(cyl([0.0, 0.0], 0.03, 0.05, hs - ts, 1));
    }
    (parts, vec![seat, legs], Mount::Free)
}

/// A rectangular table `len × depth` (random when `None`).
pub(crate) fn table(rng: &mut ChaCha8Rng, size: Option<(f32, f32)>) -> Built {
    let h = u(rng, 0.72, 0.78);
    let t = u(rng, 0.03, 0.05);
    let top = if rng.random_bool(0.6) {
        wood(rng)
    } else {
        neutral(rng, 60.0, 235.0)
    };
    let legc = if rng.random_bool(0.5) {
        neutral(rng, 20.0, 120.0)
    } else {
        top.map(|v| v * 0.85)
    };
    if size.is_none() && rng.random_bool(0.25) {
        let r = u(rng, 0.4, 0.6);
        let parts = vec![
            Part {
                shape: Shape::Cylinder {
                    c: [0.0, 0.0],
                    r,
                    z0: h - t,
                    z1: h,
                    top: true,
                    bottom: true,
                },
                color: 0,
            },
            cyl([0.0, 0.0], 0.05, 0.08, h - t, 1),
            cyl_capped([0.0, 0.0], 0.25, 0.0, 0.08, 1),
        ];
        return (parts, vec![top, legc], Mount::Free);
    }
    let (l, dd) = size.unwrap_or_else(|| (u(rng, 0.9, 1.9), u(rng, 0.7, 1.0)));
    let r = u(rng, 0.022, 0.04);
    let inset = u(rng, 0.04, 0.08);
    let mut parts = vec![bx([-l / 2.0, -dd / 2.0, h - t], [l / 2.0, dd / 2.0, h], 0)];
    let (ix, iy) = (l / 2.0 - inset - r, dd / 2.0 - inset - r);
    for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
        parts.push(cyl([sx * ix, sy * iy], r, 0.0, h - t, 1));
    }
    (parts, vec![top, legc], Mount::Free)
}

fn desk(rng: &mut ChaCha8Rng) -> Built {
    let l = u(rng, 1.0, 1.6);
    let d = u(rng, 0.55, 0.75);
    let h = u(rng, 0.72, 0.76);
    let t = 0.03;
    let p = 0.025;
    let top = body(rng);
    let side = shade_of(rng, top);
    let mut parts = vec![
        bx([-l / 2.0, -d / 2.0, h - t], [l / 2.0, d / 2.0, h], 0),
        bx(
            [l / 2.0 - p, -d / 2.0 + 0.02, 0.0],
            [l / 2.0, d / 2.0, h - t],
            1,
        ),
        bx(
            [-l / 2.0 + p, d / 2.0 - 0.02, 0.3],
            [l / 2.0 - p, d / 2.0, h - t],
            1,
        ),
    ];
    if rng.random_bool(0.5) {
        // A drawer pedestal on the left.
        let pw = u(rng, 0.35, 0.45);
        parts.push(bx(
            [-l / 2.0, -d / 2.0 + 0.02, 0.0],
            [-l / 2.0 + pw, d / 2.0, h - t],
            1,
        ));
        for k in 0..3 {
            let z0 = 0.05 + k as f32 * (h - t - 0.05) / 3.0;
            let z1 = z0 + (h - t - 0.05) / 3.0 - 0.02;
            parts.push(bx(
                [-l / 2.0 + 0.02, -d / 2.0 + 0.005, z0],
                [-l / 2.0 + pw - 0.02, -d / 2.0 + 0.02, z1],
                0,
            ));
        }
    } else {
        parts.push(bx(
            [-l / 2.0, -d / 2.0 + 0.02, 0.0],
            [-l / 2.0 + p, d / 2.0, h - t],
            1,
        ));
    }
    (parts, vec![top, side], Mount::Wall { gap: 0.0 })
}

pub(crate) fn cabinet_sized(rng: &mut ChaCha8Rng, w: f32, d: f32, h: f32) -> Built {
    let c = body(rng);
    let door = shade_of(rng, c);
    let handle = neutral(rng, 140.0, 200.0);
    let mut parts = vec![bx([-w / 2.0, -d / 2.0, 0.0], [w / 2.0, d / 2.0, h], 0)];
    let doors = if w > 0.7 { 2 } else { 1 };
    let dw = (w - 0.04) / doors as f32;
    for k in 0..doors {
        let x0 = -w / 2.0 + 0.02 + k as f32 * dw;
        parts.push(bx(
            [x0 + 0.005, -d / 2.0 - 0.018, 0.06],
            [x0 + dw - 0.005, -d / 2.0, h - 0.03],
            1,
        ));
        let hx = if k == 0 { x0 + dw - 0.06 } else { x0 + 0.03 };
        parts.push(bx(
            [hx, -d / 2.0 - 0.045, h * 0.5],
            [hx + 0.03, -d / 2.0 - 0.018, h * 0.5 + 0.12],
            2,
        ));
    }
    (parts, vec![c, door, handle], Mount::Wall { gap: 0.0 })
}

fn cabinet(rng: &mut ChaCha8Rng) -> Built {
    let w = u(rng, 0.45, 1.2);
    let d = u(rng, 0.35, 0.6);
    let h = if rng.random_bool(0.3) {
        u(rng, 1.6, 2.0)
    } else {
        u(rng, 0.6, 1.1)
    };
    cabinet_sized(rng, w, d, h)
}

fn bed(rng: &mut ChaCha8Rng) -> Built {
    let w = u(rng, 0.9, 1.8);
    let l = u(rng, 1.95, 2.15);
    let hf = u(rng, 0.22, 0.35);
    let hm = hf + u(rng, 0.15, 0.25);
    let hh = u(rng, 0.85, 1.2);
    let th = 0.06;
    let frame = wood(rng);
    let sheet = if rng.random_bool(0.5) {
        neutral(rng, 190.0, 245.0)
    } else {
        fabric(rng)
    };
    let blanket = fabric(rng);
    let pillow = neutral(rng, 200.0, 250.0);
    let mut parts = vec![
        bx([-w / 2.0, -l / 2.0, 0.0], [w / 2.0, l / 2.0 - th, hf], 0),
        bx([-w / 2.0, l / 2.0 - th, 0.0], [w / 2.0, l / 2.0, hh], 0),
        bx(
            [-w / 2.0 + 0.02, -l / 2.0 + 0.02, hf],
            [w / 2.0 - 0.02, l / 2.0 - th, hm],
            1,
        ),
        bx(
            [-w / 2.0 + 0.01, -l / 2.0 + 0.01, hm],
            [w / 2.0 - 0.01, l / 2.0 - th - 0.55, hm + 0.04],
            2,
        ),
    ];
    let pillows = if w > 1.3 { 2 } else { 1 };
    let pw = (w - 0.1) / pillows as f32;
    for k in 0..pillows {
        let x0 = -w / 2.0 + 0.05 + k as f32 * pw;
        parts.push(bx(
            [x0 + 0.02, l / 2.0 - th - 0.45, hm],
            [x0 + pw - 0.02, l / 2.0 - th - 0.05, hm + 0.12],
            3,
        ));
    }
    (
        parts,
        vec![frame, sheet, blanket, pillow],
        Mount::Wall { gap: 0.0 },
    )
}

fn sofa(rng: &mut ChaCha8Rng) -> Built {
    let w = u(rng, 1.5, 2.3);
    let d = u(rng, 0.8, 1.0);
    let hs = u(rng, 0.35, 0.42);
    let hb = u(rng, 0.75, 0.9);
    let ha = u(rng, 0.55, 0.68);
    let tb = u(rng, 0.15, 0.25);
    let ta = u(rng, 0.12, 0.2);
    let c = fabric(rng);
    let cushion = shade_of(rng, c);
    let mut parts = vec![
        bx(
            [-w / 2.0 + ta, -d / 2.0, 0.0],
            [w / 2.0 - ta, d / 2.0 - tb, hs],
            0,
        ),
        bx([-w / 2.0, d / 2.0 - tb, 0.0], [w / 2.0, d / 2.0, hb], 0),
        bx(
            [-w / 2.0, -d / 2.0, 0.0],
            [-w / 2.0 + ta, d / 2.0 - tb, ha],
            0,
        ),
        bx(
            [w / 2.0 - ta, -d / 2.0, 0.0],
            [w / 2.0, d / 2.0 - tb, ha],
            0,
        ),
    ];
    let n = if w > 1.9 { 3 } else { 2 };
    let cw = (w - 2.0 * ta) / n as f32;
    for k in 0..n {
        let x0 = -w / 2.0 + ta + k as f32 * cw;
        parts.push(bx(
            [x0 + 0.01, -d / 2.0 + 0.02, hs],
            [x0 + cw - 0.01, d / 2.0 - tb, hs + 0.1],
            1,
        ));
    }
    let mount = if rng.random_bool(0.7) {
        Mount::Wall {
            gap: u(rng, 0.0, 0.05),
        }
    } else {
        Mount::Free
    };
    (parts, vec![c, cushion], mount)
}

fn bookshelf(rng: &mut ChaCha8Rng) -> Built {
    let w = u(rng, 0.6, 1.2);
    let d = u(rng, 0.25, 0.4);
    let h = u(rng, 1.2, 2.0);
    let t = 0.02;
    let c = if rng.random_bool(0.6) {
        wood(rng)
    } else {
        neutral(rng, 30.0, 235.0)
    };
    let mut palette = vec![c];
    let mut parts = vec![
        bx([-w / 2.0, -d / 2.0, 0.0], [-w / 2.0 + t, d / 2.0, h], 0),
        bx([w / 2.0 - t, -d / 2.0, 0.0], [w / 2.0, d / 2.0, h], 0),
        bx(
            [-w / 2.0 + t, d / 2.0 - t, 0.0],
            [w / 2.0 - t, d / 2.0, h],
            0,
        ),
        bx(
            [-w / 2.0 + t, -d / 2.0, h - t],
            [w / 2.0 - t, d / 2.0 - t, h],
            0,
        ),
    ];
    let shelves = ((h / 0.38).floor() as usize).max(2);
    let step = (h - t) / shelves as f32;
    for k in 0..shelves {
        let z = k as f32 * step;
        let top = if k == 0 { 0.06 } else { z + t };
        parts.push(bx(
            [-w / 2.0 + t, -d / 2.0, z],
            [w / 2.0 - t, d / 2.0 - t, top],
            0,
        ));
        // Rows of books standing on the shelf, each row one colour block.
        let inner = w - 2.0 * t;
        let mut x = -w / 2.0 + t + u(rng, 0.0, 0.1);
        while x < w / 2.0 - t - 0.12 && rng.random_bool(0.8) {
            let bw = u(rng, 0.08, (inner * 0.5).max(0.12)).min(w / 2.0 - t - x);
            let bh = u(rng, 0.16, (step - t - 0.04).max(0.17));
            palette.push(bright(rng));
            parts.push(bx(
                [x, -d / 2.0 + u(rng, 0.02, 0.08), top],
                [x + bw, d / 2.0 - t, (top + bh).min(z + step - 0.02)],
                palette.len() - 1,
            ));
            x += bw + u(rng, 0.0, 0.12);
        }
    }
    (parts, palette, Mount::Wall { gap: 0.0 })
}

fn counter(rng: &mut ChaCha8Rng) -> Built {
    let l = u(rng, 1.2, 2.8);
    let d = u(rng, 0.55, 0.65);
    let h = u(rng, 0.86, 0.92);
    let base = body(rng);
    let top = neutral(rng, 40.0, 230.0);
    let plinth = base.map(|v| v * 0.6);
    let parts = vec![
        bx([-l / 2.0, -d / 2.0 + 0.07, 0.0], [l / 2.0, d / 2.0, 0.1], 2),
        bx(
            [-l / 2.0, -d / 2.0 + 0.03, 0.1],
            [l / 2.0, d / 2.0, h - 0.04],
            0,
        ),
        bx([-l / 2.0, -d / 2.0, h - 0.04], [l / 2.0, d / 2.0, h], 1),
    ];
    (parts, vec![base, top, plinth], Mount::Wall { gap: 0.0 })
}

fn refrigerator(rng: &mut ChaCha8Rng) -> Built {
    let w = u(rng, 0.6, 0.9);
    let d = u(rng, 0.6, 0.75);
    let h = u(rng, 1.6, 1.9);
    let c = if rng.random_bool(0.7) {
        neutral(rng, 190.0, 245.0)
    } else {
        neutral(rng, 90.0, 160.0)
    };
    let door = shade_of(rng, c);
    let handle = neutral(rng, 40.0, 120.0);
    let split = h * u(rng, 0.6, 0.7);
    let parts = vec![
        bx([-w / 2.0, -d / 2.0, 0.0], [w / 2.0, d / 2.0, h], 0),
        bx(
            [-w / 2.0, -d / 2.0 - 0.03, 0.08],
            [w / 2.0, -d / 2.0, split - 0.01],
            1,
        ),
        bx(
            [-w / 2.0, -d / 2.0 - 0.03, split + 0.01],
            [w / 2.0, -d / 2.0, h],
            1,
        ),
        bx(
            [w / 2.0 - 0.08, -d / 2.0 - 0.06, split - 0.45],
            [w / 2.0 - 0.05, -d / 2.0 - 0.03, split - 0.1],
            2,
        ),
    ];
    (parts, vec![c, door, handle], Mount::Wall { gap: 0.02 })
}

fn toilet(rng: &mut ChaCha8Rng) -> Built {
    let white = neutral(rng, 215.0, 250.0);
    let seat = if rng.random_bool(0.7) {
        white
    } else {
        neutral(rng, 30.0, 120.0)
    };
    let d = u(rng, 0.65, 0.75);
    let hb = u(rng, 0.38, 0.42);
    let back = d / 2.0;
    let rb = u(rng, 0.18, 0.21);
    let cy = back - 0.2 - rb + 0.04;
    let parts = vec![
        // Tank against the wall.
        bx([-0.22, back - 0.2, hb], [0.22, back, hb + 0.4], 0),
        // Pedestal and the block under the tank.
        bx([-0.12, cy - 0.1, 0.0], [0.12, back - 0.05, hb - 0.1], 0),
        bx([-0.15, back - 0.2, hb - 0.1], [0.15, back, hb], 0),
        // Bowl and seat.
        cyl([0.0, cy], rb, hb - 0.1, hb - 0.02, 0),
        cyl_capped([0.0, cy], rb + 0.01, hb - 0.02, hb + 0.01, 1),
    ];
    (parts, vec![white, seat], Mount::Wall { gap: 0.0 })
}

fn sink(rng: &mut ChaCha8Rng) -> Built {
    let white = neutral(rng, 210.0, 250.0);
    let metal = neutral(rng, 140.0, 200.0);
    let w = u(rng, 0.45, 0.6);
    let d = u(rng, 0.38, 0.48);
    let h = u(rng, 0.78, 0.86);
    let t = 0.04;
    let zb = h - 0.15;
    let parts = vec![
        cyl([0.0, d / 2.0 - 0.12], 0.08, 0.0, zb, 0),
        bx([-w / 2.0, -d / 2.0, zb], [w / 2.0, d / 2.0, zb + 0.04], 0),
        bx(
            [-w / 2.0, -d / 2.0, zb + 0.04],
            [w / 2.0, -d / 2.0 + t, h],
            0,
        ),
        bx(
            [-w / 2.0, d / 2.0 - 0.09, zb + 0.04],
            [w / 2.0, d / 2.0, h],
            0,
        ),
        bx(
            [-w / 2.0, -d / 2.0 + t, zb + 0.04],
            [-w / 2.0 + t, d / 2.0 - 0.09, h],
            0,
        ),
        bx(
            [w / 2.0 - t, -d / 2.0 + t, zb + 0.04],
            [w / 2.0, d / 2.0 - 0.09, h],
            0,
        ),
        cyl_capped([0.0, d / 2.0 - 0.05], 0.015, h, h + 0.12, 1),
    ];
    (parts, vec![white, metal], Mount::Wall { gap: 0.0 })
}

fn bathtub(rng: &mut ChaCha8Rng) -> Built {
    let l = u(rng, 1.5, 1.8);
    let w = u(rng, 0.7, 0.8);
    let h = u(rng, 0.5, 0.6);
    let t = u(rng, 0.06, 0.1);
    let white = neutral(rng, 210.0, 250.0);
    let parts = vec![
        bx([-l / 2.0, -w / 2.0, 0.0], [l / 2.0, w / 2.0, 0.08], 0),
        bx([-l / 2.0, -w / 2.0, 0.08], [l / 2.0, -w / 2.0 + t, h], 0),
        bx([-l / 2.0, w / 2.0 - t, 0.08], [l / 2.0, w / 2.0, h], 0),
        bx(
            [-l / 2.0, -w / 2.0 + t, 0.08],
            [-l / 2.0 + t, w / 2.0 - t, h],
            0,
        ),
        bx(
            [l / 2.0 - t, -w / 2.0 + t, 0.08],
            [l / 2.0, w / 2.0 - t, h],
            0,
        ),
    ];
    (parts, vec![white], Mount::Wall { gap: 0.0 })
}

fn other(rng: &mut ChaCha8Rng) -> Built {
    let c = body(rng);
    match rng.random_range(0..3) {
        0 => {
            // Nightstand / low dresser with drawers, against a wall.
            let w = u(rng, 0.4, 1.0);
            let d = u(rng, 0.35, 0.5);
            let h = u(rng, 0.45, 0.9);
            let front = shade_of(rng, c);
            let mut parts = vec![bx([-w / 2.0, -d / 2.0, 0.0], [w / 2.0, d / 2.0, h], 0)];
            let n = if h > 0.7 { 3 } else { 2 };
            let dh = (h - 0.06) / n as f32;
            for k in 0..n {
                let z0 = 0.04 + k as f32 * dh;
                parts.push(bx(
                    [-w / 2.0 + 0.02, -d / 2.0 - 0.015, z0],
                    [w / 2.0 - 0.02, -d / 2.0, z0 + dh - 0.02],
                    1,
                ));
            }
            (parts, vec![c, front], Mount::Wall { gap: 0.0 })
        }
        1 => {
            // Ottoman.
            let w = u(rng, 0.45, 0.8);
            let d = u(rng, 0.45, 0.8);
            let h = u(rng, 0.35, 0.45);
            (
                vec![bx([-w / 2.0, -d / 2.0, 0.0], [w / 2.0, d / 2.0, h], 0)],
                vec![c],
                Mount::Free,
            )
        }
        _ => {
            // Round stool.
            let r = u(rng, 0.17, 0.22);
            let h = u(rng, 0.45, 0.7);
            let legc = neutral(rng, 30.0, 150.0);
            let mut parts = vec![Part {
                shape: Shape::Cylinder {
                    c: [0.0, 0.0],
                    r,
                    z0: h - 0.05,
                    z1: h,
                    top: true,
                    bottom: true,
                },
                color: 0,
            }];
            for k in 0..4 {
                let phi = std::f32::consts::FRAC_PI_2 * k as f32 + 0.6;
                let rr = r - 0.04;
                parts.push(cyl(
                    [rr * phi.cos(), rr * phi.sin()],
                    0.018,
                    0.0,
                    h - 0.05,
                    1,
                ));
            }
            (parts, vec![c, legc], Mount::Free)
        }
    }
}

/// A box of clutter with sides in `side` and height in `height`, metres.
pub(crate) fn clutter_box(rng: &mut ChaCha8Rng, side: [f32; 2], height: [f32; 2]) -> Built {
    let (w, d, h) = (
        u(rng, side[0], side[1]),
        u(rng, side[0], side[1]),
        u(rng, height[0], height[1]),
    );
    let c = [
        u(rng, 30.0, 230.0),
        u(rng, 30.0, 230.0),
        u(rng, 30.0, 230.0),
    ];
    (
        vec![bx([-w / 2.0, -d / 2.0, 0.0], [w / 2.0, d / 2.0, h], 0)],
        vec![c],
        Mount::Free,
    )
}

impl Furniture {
    /// The height of the object's top surface over the local point `(x, y)`: the highest part
    /// whose footprint holds it (`None` off the object).
    pub fn top_at(&self, xy: [f32; 2]) -> Option<f32> {
        self.parts
            .iter()
            .map(|p| p.shape.aabb())
            .filter(|b| {
                b.min[0] <= xy[0] && xy[0] <= b.max[0] && b.min[1] <= xy[1] && xy[1] <= b.max[1]
            })
            .map(|b| b.max[2])
            .reduce(f32::max)
    }
}
