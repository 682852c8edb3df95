//! `foundobj score`: asks a reward server whether a set of superpoints is an object, and why.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, bail};
use foundobj_core::dataset::Dataset;
use foundobj_proto::v1 as pb;
use foundobj_reward_client::client::RewardClient;
use foundobj_scoring::{Candidate, ScoreResult};

/// Arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Reward server: `shm://NAME`, `http://HOST:PORT` or `HOST:PORT`.
    #[arg(long)]
    server: String,
    /// Scene id (loaded on the server from its dataset if it is not loaded yet).
    #[arg(long)]
    scene: String,
    /// Superpoint ids of the candidate, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        conflicts_with = "mask_file",
        required_unless_present = "mask_file"
    )]
    superpoints: Vec<u32>,
    /// A candidate as a file: a ScanNet mask txt (one 0/1 line per scene point) or a PLY of
    /// points (each matched to its nearest scene point). A superpoint joins the candidate when
    /// at least half of its points are in the mask. Needs --dataset.
    #[arg(long)]
    mask_file: Option<PathBuf>,
    /// The dataset the scene comes from (read here to map --mask-file onto superpoints).
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// Print the result as JSON.
    #[arg(long)]
    json: bool,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 30)]
    timeout: u64,
    #[command(flatten)]
    security: foundobj_security::ClientSecurityArgs,
}

fn print_text(c: &Candidate, r: &ScoreResult) {
    let e = &r.evidence;
    println!(
        "scene {}  superpoints {}  →  reward {:+}  ({})",
        c.scene,
        c.superpoints.len(),
        r.reward,
        if r.success { "object" } else { "not an object" }
    );
    let el = &e.eligibility;
    println!(
        "eligibility: {}  voxels {}  possible superpoints {}  extent xy {:.2} m  z {:.2} m{}",
        if el.eligible {
            "eligible"
        } else {
            "ineligible"
        },
        el.voxels,
        el.possible_superpoints,
        el.extent_xy,
        el.extent_z,
        el.failed_gate
            .map(|g| format!("  failed gate: {g}"))
            .unwrap_or_default()
    );
    match &e.geometric {
        Some(g) => println!(
            "geometric: {}  dominant fraction {:.3}  clusters {}  points {}  moved share {:.3}{}",
            if g.pass { "pass" } else { "fail" },
            g.dominant_fraction,
            g.clusters,
            g.points,
            g.moved_share,
            g.skipped
                .as_ref()
                .map(|s| format!("  skipped: {s}"))
                .unwrap_or_default()
        ),
        None => println!("geometric: not run"),
    }
    match &e.semantic {
        Some(s) => println!(
            "semantic: {}  cost {:.4}  threshold {:.4}  bank rank {}  bank entries {}{}",
            if s.pass { "pass" } else { "fail" },
            s.cost,
            s.threshold,
            s.bank_rank.map_or("-".to_string(), |r| r.to_string()),
            s.bank_len,
            if s.degenerate {
                "  (degenerate: no affinity edge)"
            } else {
                ""
            }
        ),
        None => println!("semantic: not run"),
    }
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let superpoints = match &args.mask_file {
        Some(path) => {
            let dir = args
                .dataset
                .as_ref()
                .context("--mask-file needs --dataset (to map points onto superpoints)")?;
            let scene = Dataset::open(dir)?.load_scene(&args.scene)?;
            let marked = foundobj_core::point_mask::read_point_mask(&scene, path)?;
            let sp = foundobj_core::point_mask::superpoints_of_mask(&scene, &marked);
            if sp.is_empty() {
                bail!(
                    "{}: the mask covers no superpoint of scene {}",
                    path.display(),
                    args.scene
                );
            }
            sp
        }
        None => args.superpoints.clone(),
    };
    let candidate = Candidate {
        scene: args.scene.clone(),
        superpoints,
    };
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let result = runtime.block_on(async {
        let timeout = Duration::from_secs(args.timeout);
        let security = args.security.load()?;
        let mut client = RewardClient::connect(&args.server, timeout, 256 << 20, &security).await?;
        client
            .load_scene(pb::LoadSceneRequest {
                scene_id: args.scene.clone(),
                inline: None,
                replace: false,
            })
            .await?;
        let mut r = client.score(std::slice::from_ref(&candidate)).await?;
        anyhow::Ok(r.remove(0))
    })?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "scene": candidate.scene,
                "superpoints": candidate.superpoints,
                "result": result,
            }))?
        );
    } else {
        print_text(&candidate, &result);
    }
    Ok(())
}
