//! A reward-server request as it arrives on either transport: arbitrary bytes decoded as a
//! `foundobj.v1.RewardRequest`, then answered by the real handler (limits, candidate checks,
//! scoring against one small synthetic scene with features, banks, listing). An inline
//! `LoadScene` goes through the upload's decoding and checks and the scene build on a core of
//! its own, so that the handler's core keeps its one scene whatever the inputs name. Nothing
//! may panic, no answer may be an internal error, and a Score answer has one result per
//! candidate.
#![no_main]

use std::path::Path;
use std::sync::{Arc, OnceLock};

use foundobj_core::scene_file::read_scene_bytes;
use foundobj_proto::v1 as pb;
use foundobj_reward_client::convert;
use foundobj_scoring::{RewardRule, ScoringConfig, ScoringCore};
use libfuzzer_sys::fuzz_target;
use pb::reward_reply::Result as Reply;
use pb::reward_request::Call;
use prost::Message;
use reward_server::batching::BatchConfig;
use reward_server::handler::{Limits, RewardHandler};
use reward_server::metrics::Metrics;

/// The scene every Score request may name (written by `fuzz/seeds`).
const SCENE_ID: &str = "row";
const SCENE: &[u8] = include_bytes!("../seeds/scene_file/row.safetensors");

struct Fixture {
    runtime: tokio::runtime::Runtime,
    core: Arc<ScoringCore>,
    handler: RewardHandler,
}

fn config() -> ScoringConfig {
    ScoringConfig {
        rule: RewardRule::SemanticOnly,
        ..Default::default()
    }
}

fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("a tokio runtime");
        let scene = read_scene_bytes(SCENE, Path::new("row.safetensors")).expect("the seed scene");
        let core = Arc::new(ScoringCore::new(config()).expect("a semantic scoring core"));
        core.load_scene(SCENE_ID, scene)
            .expect("the seed scene loads");
        let metrics = Arc::new(Metrics::new().expect("metrics"));
        let limits = Limits {
            max_candidates_per_request: 64,
            ..Default::default()
        };
        let handler = {
            let _guard = runtime.enter();
            RewardHandler::new(core.clone(), None, BatchConfig::default(), limits, metrics)
                .expect("a handler")
        };
        Fixture {
            runtime,
            core,
            handler,
        }
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(request) = pb::RewardRequest::decode(data) else {
        return;
    };
    let f = fixture();
    if let Some(Call::LoadScene(load)) = &request.call
        && let Some(inline) = &load.inline
    {
        // What the handler does with an upload (no dataset: no fixed feature dimension).
        if let Ok(scene) = convert::scene_from_data(&load.scene_id, inline, None) {
            let scratch = ScoringCore::new(config()).expect("a semantic scoring core");
            let _ = scratch.load_scene("upload", scene);
        }
        return;
    }
    let candidates = match &request.call {
        Some(Call::Score(s)) => Some(s.candidates.len()),
        _ => None,
    };
    // Every input starts from empty banks, so that an input always does the same.
    f.core.reset_bank(None).expect("banks reset");
    let reply = f
        .runtime
        .block_on(f.handler.call(request, "fuzz", data.len()));
    match reply {
        Reply::Error(status) => assert_ne!(
            status.code,
            tonic::Code::Internal as i32,
            "internal error: {}",
            status.message
        ),
        Reply::Score(scored) => assert_eq!(
            Some(scored.results.len()),
            candidates,
            "one result per candidate"
        ),
        _ => {}
    }
});
