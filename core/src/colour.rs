//! Colour helpers shared by the synthetic generator and the renderings.

/// HSV (each in 0..1; the hue wraps) to RGB in 0..255.
pub fn hsv(h: f32, s: f32, v: f32) -> [f32; 3] {
    let h6 = (h.rem_euclid(1.0)) * 6.0;
    let i = h6.floor() as i32;
    let f = h6 - i as f32;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    let (r, g, b) = match i {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [r * 255.0, g * 255.0, b * 255.0]
}

#[cfg(test)]
mod tests {
    #[test]
    fn primaries_and_wrapping() {
        assert_eq!(super::hsv(0.0, 1.0, 1.0), [255.0, 0.0, 0.0]);
        assert_eq!(super::hsv(1.0 / 3.0, 1.0, 1.0)[1], 255.0);
        assert_eq!(super::hsv(1.0, 0.0, 0.5), [127.5, 127.5, 127.5]);
        assert_eq!(super::hsv(-1.0, 1.0, 1.0), super::hsv(0.0, 1.0, 1.0));
    }
}
