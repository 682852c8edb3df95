//! A `SubmitTrajectories` body as the learner receives it: arbitrary bytes decoded as a
//! `foundobj.v1.TrajectoryBatch`, then every trajectory decoded and checked against the
//! limits of a small policy. Nothing may panic, and a record the learner accepts encodes back
//! to the same bytes (the decoding loses nothing).
#![no_main]

use foundobj_trajectory::record::{RecordLimits, trajectory_from_record, trajectory_record};
use foundobj_proto::v1 as pb;
use libfuzzer_sys::fuzz_target;
use prost::Message;

const LIMITS: RecordLimits = RecordLimits {
    num_superpoints: 32,
    seed_candidates: 4,
    merge_neighbours: 3,
    max_steps: 5,
};

fuzz_target!(|data: &[u8]| {
    let Ok(batch) = pb::TrajectoryBatch::decode(data) else {
        return;
    };
    for record in &batch.trajectories {
        let Ok(t) = trajectory_from_record(record, 0, &LIMITS) else {
            continue;
        };
        let steps = 1 + t.merges.len();
        assert!(steps <= LIMITS.max_steps);
        assert_eq!(t.rewards.len(), steps);
        assert_eq!(t.dones.len(), steps);
        assert_eq!(t.seed.candidates.len(), LIMITS.seed_candidates);
        assert!(t.seed.action < LIMITS.seed_candidates);
        for m in &t.merges {
            assert_eq!(m.neighbours.len(), LIMITS.merge_neighbours);
            assert_eq!(m.actions.len(), LIMITS.merge_neighbours + 1);
            assert_eq!(m.log_probs.len(), LIMITS.merge_neighbours + 1);
        }
        assert_eq!(
            trajectory_record(&t).encode_to_vec(),
            record.encode_to_vec(),
            "an accepted record encodes back to the same bytes"
        );
    }
});
