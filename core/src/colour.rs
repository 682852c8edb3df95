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

/// The one instance palette (exported PLYs, the quality report's renderings): a distinct,
/// saturated colour for instance `key` — an index or a label — with hues a golden-ratio step
/// apart, so that neighbouring keys never look alike.
pub fn instance_colour(key: u64) -> [u8; 3] {
    let h = (key as f64 * 0.618_033_988_749_895).fract() as f32;
    hsv(h, 0.75, 0.92).map(|x| x.round() as u8)
}

#[cfg(test)]
mod tests {
    #[test]
    fn primaries_and_wrapping() {
        assert_eq!(super::hsv(0.0, 1.0, 1.0), [255.0, 0.0, 0.0]);
        assert_eq!(super::hsv(1.0 / 3.0, 1.0, 1.0)[1], 255.0);
        assert_eq!(super::hsv(1.0, 0.0, 0.5), [127.5, 127.5, 127.5]);
        assert_eq!(super::hsv(-1.0, 1.0, 1.0), super::hsv(0.0, 1.0, 1.0));
        let c: Vec<[u8; 3]> = (0..8).map(super::instance_colour).collect();
        for (i, a) in c.iter().enumerate() {
            for b in &c[i + 1..] {
                let d: i32 = a
                    .iter()
                    .zip(b)
                    .map(|(x, y)| (*x as i32 - *y as i32).abs())
                    .sum();
                assert!(d > 30, "{a:?} and {b:?} look alike");
            }
        }
    }
}
