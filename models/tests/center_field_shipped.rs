//! The shipped checkpoint (`assets/center_field/small.safetensors`): it loads as `small`, and
//! on fresh synthetic scans it passes most whole objects and fails most non-object crops.
//! The thresholds are loose floors under the rates in `assets/center_field/small.json`.

use foundobj_core::synth::objects::{ObjectDataParams, SampleKind, generate_object_samples};
use foundobj_models::center_field::{CenterField, CenterFieldConfig, default_checkpoint};
use tch::Device;

#[test]
fn shipped_checkpoint_loads_and_separates_objects_from_crops() {
    let path = default_checkpoint();
    let net = CenterField::load(&path, Device::Cpu)
        .unwrap_or_else(|e| panic!("shipped checkpoint {}: {e}", path.display()));
    let small = CenterFieldConfig::small();
    assert_eq!(net.config().grid, small.grid);
    assert_eq!(net.config().channels, small.channels);
    assert_eq!(net.config().head, small.head);
    assert!(
        std::fs::metadata(&path).unwrap().len() < 20 << 20,
        "checkpoint over 20 MB"
    );
    let params = ObjectDataParams::default();
    let (mut objects, mut crops) = (Vec::new(), Vec::new());
    for seed in 50_000..50_012u64 {
        for s in generate_object_samples(seed, &params, &[]) {
            match s.kind {
                SampleKind::Object => objects.push(s.points),
                SampleKind::Crop | SampleKind::Fragment => crops.push(s.points),
                _ => {}
            }
        }
    }
    let rate = |sets: &[Vec<[f32; 3]>]| {
        let refs: Vec<&[[f32; 3]]> = sets.iter().map(Vec::as_slice).collect();
        let v = net.verify_batch(&refs).unwrap();
        v.iter().filter(|v| v.pass).count() as f64 / v.len() as f64
    };
    let (pass_objects, pass_crops) = (rate(&objects), rate(&crops));
    eprintln!("objects pass {pass_objects:.2}, crops/fragments pass {pass_crops:.2}");
    assert!(
        pass_objects >= 0.5,
        "only {pass_objects:.2} of whole objects pass"
    );
    assert!(
        pass_crops <= 0.5,
        "{pass_crops:.2} of crops and fragments pass"
    );
}

/// A candidate's field does not depend on the other candidates of its forward batch (nor on
/// the batch's size, one included), so that a scorer may batch candidates from any callers
/// and still give every candidate the verdict it would get alone.
#[test]
fn a_candidates_field_is_the_same_alone_and_in_any_batch() {
    let net = CenterField::load(&default_checkpoint(), Device::Cpu).unwrap();
    let params = ObjectDataParams::default();
    let mut sets: Vec<Vec<[f32; 3]>> = Vec::new();
    for seed in 60_000..60_003u64 {
        for s in generate_object_samples(seed, &params, &[]) {
            if let Some(n) = foundobj_models::center_field::verify::normalise(&s.points) {
                sets.push(n);
            }
        }
    }
    sets.truncate(9);
    let refs: Vec<&[[f32; 3]]> = sets.iter().map(Vec::as_slice).collect();
    let together = net.predict(&refs);
    let pairs: Vec<Vec<[f32; 3]>> = refs.chunks(2).flat_map(|c| net.predict(c)).collect();
    for (i, set) in refs.iter().enumerate() {
        let alone = net.predict(&[set]).remove(0);
        assert_eq!(
            alone,
            together[i],
            "candidate {i} alone and in a batch of {}",
            refs.len()
        );
        assert_eq!(alone, pairs[i], "candidate {i} alone and in a pair");
    }
}
