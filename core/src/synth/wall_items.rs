//! The flat objects on walls — doors, windows, pictures, curtains — in the furniture's local
//! frame (see [`super::furniture`]).

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::furniture::*;
use super::geometry::*;

pub(super) fn door(rng: &mut ChaCha8Rng, height: f32) -> Built {
    let w = u(rng, 0.78, 0.95);
    let h = u(rng, 1.98, 2.12).min(height - 0.15);
    let t = u(rng, 0.035, 0.05);
    let c = if rng.random_bool(0.5) {
        wood(rng)
    } else {
        neutral(rng, 150.0, 245.0)
    };
    let handle = neutral(rng, 120.0, 200.0);
    let parts = vec![
        bx([-w / 2.0, -t / 2.0, 0.0], [w / 2.0, t / 2.0, h], 0),
        bx(
            [w / 2.0 - 0.14, -t / 2.0 - 0.05, 0.98],
            [w / 2.0 - 0.04, -t / 2.0, 1.02],
            1,
        ),
    ];
    (parts, vec![c, handle], Mount::Wall { gap: 0.0 })
}

pub(super) fn window(rng: &mut ChaCha8Rng, height: f32) -> Built {
    let w = u(rng, 0.8, 1.6);
    let sill = u(rng, 0.8, 1.05);
    let h = u(rng, 0.8, 1.3).min(height - sill - 0.2).max(0.5);
    let t = u(rng, 0.04, 0.07);
    let f = u(rng, 0.04, 0.07);
    let frame = neutral(rng, 180.0, 250.0);
    let glass = {
        let g = neutral(rng, 150.0, 215.0);
        [g[0] * 0.9, g[1] * 0.95, g[2]]
    };
    let (y0, y1) = (-t / 2.0, t / 2.0);
    let parts = vec![
        bx([-w / 2.0, y0, sill], [w / 2.0, y1, sill + f], 0),
        bx([-w / 2.0, y0, sill + h - f], [w / 2.0, y1, sill + h], 0),
        bx(
            [-w / 2.0, y0, sill + f],
            [-w / 2.0 + f, y1, sill + h - f],
            0,
        ),
        bx([w / 2.0 - f, y0, sill + f], [w / 2.0, y1, sill + h - f], 0),
        bx(
            [-w / 2.0 + f, 0.0, sill + f],
            [w / 2.0 - f, y1, sill + h - f],
            1,
        ),
        // The sill board.
        bx(
            [-w / 2.0 - 0.05, y0 - 0.06, sill - 0.03],
            [w / 2.0 + 0.05, y1, sill],
            0,
        ),
    ];
    (parts, vec![frame, glass], Mount::Wall { gap: 0.0 })
}

pub(super) fn picture(rng: &mut ChaCha8Rng) -> Built {
    let w = u(rng, 0.35, 1.0);
    let h = u(rng, 0.3, 0.8);
    let zc = u(rng, 1.25, 1.65);
    let t = u(rng, 0.02, 0.035);
    let f = u(rng, 0.02, 0.05);
    let frame = if rng.random_bool(0.5) {
        wood(rng)
    } else {
        neutral(rng, 20.0, 240.0)
    };
    let mut palette = vec![frame];
    let (z0, z1) = (zc - h / 2.0, zc + h / 2.0);
    let (y0, y1) = (-t / 2.0, t / 2.0);
    let mut parts = vec![
        bx([-w / 2.0, y0 - 0.008, z0], [w / 2.0, y1, z0 + f], 0),
        bx([-w / 2.0, y0 - 0.008, z1 - f], [w / 2.0, y1, z1], 0),
        bx(
            [-w / 2.0, y0 - 0.008, z0 + f],
            [-w / 2.0 + f, y1, z1 - f],
            0,
        ),
        bx([w / 2.0 - f, y0 - 0.008, z0 + f], [w / 2.0, y1, z1 - f], 0),
    ];
    let bands = rng.random_range(1..=3);
    let bw = (w - 2.0 * f) / bands as f32;
    for k in 0..bands {
        palette.push(bright(rng));
        let x0 = -w / 2.0 + f + k as f32 * bw;
        parts.push(bx(
            [x0, y0, z0 + f],
            [x0 + bw, y1, z1 - f],
            palette.len() - 1,
        ));
    }
    (parts, palette, Mount::Wall { gap: 0.0 })
}

pub(super) fn curtain(rng: &mut ChaCha8Rng, height: f32, shower: bool) -> Built {
    let w = u(rng, 0.9, 2.0);
    let (z0, z1) = if shower {
        (u(rng, 0.3, 0.55), u(rng, 1.85, 2.0).min(height - 0.1))
    } else {
        (u(rng, 0.02, 0.15), height - u(rng, 0.08, 0.2))
    };
    let amp = u(rng, 0.015, 0.035);
    let c = if shower {
        neutral(rng, 180.0, 245.0)
    } else {
        fabric(rng)
    };
    let parts = vec![Part {
        shape: Shape::Sheet {
            x0: -w / 2.0,
            x1: w / 2.0,
            z0,
            z1,
            y0: 0.0,
            amp,
            wavelength: u(rng, 0.12, 0.25),
        },
        color: 0,
    }];
    (
        parts,
        vec![c],
        Mount::Wall {
            gap: u(rng, 0.005, 0.025),
        },
    )
}
