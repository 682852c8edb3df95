//! Bulk arrays as little-endian `bytes` fields: the encoding every message of the schema uses
//! for superpoint ids, features, log-probabilities and the like.

/// Encodes f32 values as little-endian bytes.
pub fn f32_bytes(values: impl IntoIterator<Item = f32>) -> Vec<u8> {
    values.into_iter().flat_map(f32::to_le_bytes).collect()
}

/// Encodes u32 values as little-endian bytes.
pub fn u32_bytes(values: impl IntoIterator<Item = u32>) -> Vec<u8> {
    values.into_iter().flat_map(u32::to_le_bytes).collect()
}

/// Decodes little-endian f32 values; `None` when the length is not a multiple of 4.
pub fn f32_values(bytes: &[u8]) -> Option<Vec<f32>> {
    words(bytes).map(|w| w.map(f32::from_le_bytes).collect())
}

/// Decodes little-endian u32 values; `None` when the length is not a multiple of 4.
pub fn u32_values(bytes: &[u8]) -> Option<Vec<u32>> {
    words(bytes).map(|w| w.map(u32::from_le_bytes).collect())
}

fn words(bytes: &[u8]) -> Option<impl Iterator<Item = [u8; 4]> + '_> {
    bytes
        .len()
        .is_multiple_of(4)
        .then(|| bytes.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_ragged_lengths() {
        let f = [1.5f32, -0.0, f32::MAX];
        assert_eq!(f32_values(&f32_bytes(f)).unwrap(), f);
        let u = [0u32, 7, u32::MAX];
        assert_eq!(u32_values(&u32_bytes(u)).unwrap(), u);
        assert_eq!(u32_bytes([1]), [1, 0, 0, 0]);
        assert!(f32_values(&[0, 0, 0]).is_none());
        assert!(u32_values(&[0; 5]).is_none());
        assert_eq!(u32_values(&[]).unwrap(), Vec::<u32>::new());
    }
}
