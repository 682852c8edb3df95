//! The scoring core shared by both transports and by in-process callers: eligibility gates
//! (REFERENCE §3.1), the geometric centre-field path (§3.4), the semantic cut-cost path with
//! per-scene cost banks (§4), and their combination (§4.4).
//!
//! [`ScoringCore`] is synchronous and thread-safe (`&self` everywhere). Candidates of one call
//! are scored in order; bank updates of one scene are atomic (judge and record under the scene's
//! lock), so any interleaving of concurrent calls leaves a bank some sequential order would
//! have left.
//!
//! Decisions beyond the reference:
//! * Only possible superpoints (REFERENCE §2.2) count for the gates, as the reference restricts
//!   every mask to them; a candidate may still name impossible ones.
//! * Training brings each scene's bank with its requests ([`SceneBank`]): the learner's
//!   deduplicated pseudo-label store as it stood when the task was planned, so a bank changes
//!   once per iteration, as the reference's does (REFERENCE §4.3). Such a bank is only read.
//! * A request without a bank is judged against the scene's own, which is updated as
//!   candidates are scored (official variant: a successful semantic candidate is recorded with
//!   the reference's pseudo-label score, `10·(1−cost)·s3d` when both rewards fired, `1−cost`
//!   otherwise; `update_banks = false` makes it read-only).
//! * A rule that needs a path the core cannot run is refused when the core is built, never
//!   silently degraded: the geometric path needs a centre field ([`ScoringCore::with_center_field`]), and a candidate of a scene
//!   without features is refused (`InvalidArgument`) when the rule needs the semantic path.

use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Mutex, RwLock};

use foundobj_core::Scene;
use foundobj_core::cutcost::{BankSnapshot, CostBank, CutCostVariant, StoreBank};
use foundobj_core::field_verdict::GeometricVerifier;
use serde::{Deserialize, Serialize};

use crate::config::ScoringConfig;
use crate::eligibility::{self, Eligibility};
use crate::error::{Error, Result};
use crate::scene_state::{LoadedScene, SceneInfo, SceneSource};
use crate::verdict::pseudo_score;

/// One object candidate: superpoint ids of a loaded scene.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Candidate {
    /// Scene id.
    pub scene: String,
    /// Superpoint ids: non-empty, distinct, in `0..K`.
    pub superpoints: Vec<u32>,
}

/// A scene's cost bank as the caller brings it with a request: made from the caller's
/// pseudo-label store (REFERENCE §4.3, [`CostBank::from_store`]). Candidates of that scene are
/// judged against it, and no bank of the core changes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SceneBank {
    /// Scene id.
    pub scene: String,
    /// The store's semantic masks and mask count.
    pub bank: StoreBank,
}

impl SceneBank {
    /// The bank `banks` bring for `scene`, if any.
    pub fn find<'a>(banks: &'a [SceneBank], scene: &str) -> Option<&'a StoreBank> {
        banks.iter().find(|b| b.scene == scene).map(|b| &b.bank)
    }
}

/// Evidence of the geometric path.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GeometricEvidence {
    /// Whether the geometric reward fired.
    pub pass: bool,
    /// Fraction of points in the dominant cluster (0 unless exactly one cluster).
    pub dominant_fraction: f32,
    /// Non-noise clusters of the shifted points.
    pub clusters: u32,
    /// Points the centre field saw.
    pub points: u32,
    /// Why the network did not run, when it did not (the candidate then fails the path).
    pub skipped: Option<String>,
    /// Fraction of the moved points in the largest cluster (what `verify.min_moved_share`
    /// bounds; 0 when no cluster formed or the network did not run).
    #[serde(default)]
    pub moved_share: f32,
}

/// Evidence of the semantic path.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SemanticEvidence {
    /// Whether the semantic reward fired.
    pub pass: bool,
    /// Cut cost (1.0 when degenerate).
    pub cost: f64,
    /// The bank's bar it was compared with.
    pub threshold: f64,
    /// 1-based position of the candidate in the bank after scoring; `None` = not stored.
    pub bank_rank: Option<usize>,
    /// Masks in the bank after scoring.
    pub bank_len: usize,
    /// The region has no affinity edge (undefined cost; never passes).
    pub degenerate: bool,
    /// Whether the cost passes the default threshold, the bar of an empty bank (both
    /// variants): a verdict on the region that does not depend on the bank's state.
    pub pass_at_default: bool,
}

/// Why a candidate got its reward.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evidence {
    /// The gates.
    pub eligibility: Eligibility,
    /// `None` when the geometric path did not run (ineligible, or not in the rule).
    pub geometric: Option<GeometricEvidence>,
    /// `None` when the semantic path did not run (ineligible, or not in the rule).
    pub semantic: Option<SemanticEvidence>,
}

/// The score of one candidate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScoreResult {
    /// `success_reward` or `failure_reward`.
    pub reward: f32,
    /// Whether the rule accepted the candidate.
    pub success: bool,
    /// Whether the rule would accept it with the semantic test at the default threshold
    /// ([`SemanticEvidence::pass_at_default`]); learning curves use it because it does not
    /// tighten as the banks fill.
    pub success_at_default: bool,
    /// Why.
    pub evidence: Evidence,
}

/// What the geometric cache keys a verdict by: the scene's generation and the sorted
/// superpoints.
type GeometricKey = (u64, Vec<u32>);

/// The scoring core (see the module documentation).
pub struct ScoringCore {
    config: ScoringConfig,
    /// The centre field (libtorch tensors are `Send` but not `Sync`: one forward at a time).
    center_field: Option<Mutex<Box<dyn GeometricVerifier>>>,
    scenes: RwLock<HashMap<String, Arc<LoadedScene>>>,
    /// Bank snapshots of scenes not loaded yet; applied when the scene loads.
    pending_banks: Mutex<BTreeMap<String, BankSnapshot>>,
    /// Geometric verdicts by (scene generation, sorted superpoints).
    geometric_cache: Mutex<HashMap<GeometricKey, GeometricEvidence>>,
    /// Candidates answered from the cache, and those the centre field ran on.
    geometric_counts: [std::sync::atomic::AtomicU64; 2],
    /// Seconds by phase of the in-process scorer's calls since the last
    /// [`ScoringCore::take_phases`].
    phases: Mutex<ScorePhases>,
}

/// Seconds a scorer spent on candidates, by phase: waiting in a reward server's queue (and
/// for its batch to fill), the eligibility gates, the centre field (the geometric path,
/// DBSCAN included), and the cut cost with its bank (the semantic path and the verdict).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ScorePhases {
    /// Queued at a reward server (0 in process).
    pub queue_s: f64,
    /// The eligibility gates.
    pub eligibility_s: f64,
    /// The centre field and its DBSCAN check.
    pub center_field_s: f64,
    /// The cut cost, its bank, and the verdict.
    pub cut_cost_s: f64,
}

impl ScorePhases {
    /// Adds `other` phase by phase.
    pub fn add(&mut self, other: &ScorePhases) {
        self.queue_s += other.queue_s;
        self.eligibility_s += other.eligibility_s;
        self.center_field_s += other.center_field_s;
        self.cut_cost_s += other.cut_cost_s;
    }

    /// `fraction` of every phase (a request's share of a batch).
    pub fn share(&self, fraction: f64) -> ScorePhases {
        ScorePhases {
            queue_s: self.queue_s * fraction,
            eligibility_s: self.eligibility_s * fraction,
            center_field_s: self.center_field_s * fraction,
            cut_cost_s: self.cut_cost_s * fraction,
        }
    }
}

impl std::fmt::Debug for ScoringCore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ScoringCore")
            .field("config", &self.config)
            .field("center_field", &self.center_field.is_some())
            .finish_non_exhaustive()
    }
}

/// Each candidate's brought bank from `banks` (`None`: its scene brought none).
fn per_candidate<'a>(
    candidates: &[Candidate],
    banks: &'a [SceneBank],
) -> Vec<Option<&'a StoreBank>> {
    candidates
        .iter()
        .map(|c| SceneBank::find(banks, &c.scene))
        .collect()
}

impl ScoringCore {
    /// A core with a centre field for the geometric path (any rule).
    pub fn with_center_field(
        config: ScoringConfig,
        center_field: impl GeometricVerifier + 'static,
    ) -> Result<Self> {
        config.validate()?;
        Ok(ScoringCore {
            config,
            center_field: Some(Mutex::new(Box::new(center_field))),
            scenes: RwLock::new(HashMap::new()),
            pending_banks: Mutex::new(BTreeMap::new()),
            geometric_cache: Mutex::new(HashMap::new()),
            geometric_counts: Default::default(),
            phases: Mutex::new(ScorePhases::default()),
        })
    }

    /// A core without a centre field. Errors if `config` is invalid or its rule needs the
    /// geometric path.
    pub fn new(config: ScoringConfig) -> Result<Self> {
        config.validate()?;
        if config.rule.uses_geometric() {
            return Err(Error::FailedPrecondition(format!(
                "reward rule {:?} needs the geometric path, which needs a centre field \
                 (reward-server --center-field CKPT), or use the semantic-only rule",
                config.rule
            )));
        }
        Ok(ScoringCore {
            config,
            center_field: None,
            scenes: RwLock::new(HashMap::new()),
            pending_banks: Mutex::new(BTreeMap::new()),
            geometric_cache: Mutex::new(HashMap::new()),
            geometric_counts: Default::default(),
            phases: Mutex::new(ScorePhases::default()),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ScoringConfig {
        &self.config
    }

    fn cache(&self) -> std::sync::MutexGuard<'_, HashMap<GeometricKey, GeometricEvidence>> {
        self.geometric_cache
            .lock()
            .unwrap_or_else(|e| e.into_inner())
    }

    /// Geometric verdicts so far: (answered from the cache or a copy in the same call, run
    /// through the centre field).
    pub fn geometric_counts(&self) -> (u64, u64) {
        let get = |i: usize| self.geometric_counts[i].load(std::sync::atomic::Ordering::Relaxed);
        (get(0), get(1))
    }

    fn scenes_read(&self) -> std::sync::RwLockReadGuard<'_, HashMap<String, Arc<LoadedScene>>> {
        self.scenes.read().unwrap_or_else(|e| e.into_inner())
    }

    fn scene(&self, id: &str) -> Result<Arc<LoadedScene>> {
        self.scenes_read()
            .get(id)
            .cloned()
            .ok_or_else(|| Error::scene_not_loaded(id))
    }

    /// Loads (or replaces) a scene under `id` with an empty bank — or the bank of a restored
    /// snapshot for that id, if one is pending. Errors name the invalid array.
    pub fn load_scene(&self, id: &str, scene: Scene) -> Result<SceneInfo> {
        self.load_scene_from(id, scene, SceneSource::Memory)
    }

    /// [`ScoringCore::load_scene`], recording where the scene came from.
    pub fn load_scene_from(
        &self,
        id: &str,
        mut scene: Scene,
        source: SceneSource,
    ) -> Result<SceneInfo> {
        if id.is_empty() {
            return Err(Error::invalid("scene id is empty"));
        }
        scene.name = id.to_string();
        let loaded = LoadedScene::build(&scene, &self.config, source)?;
        let pending = self
            .pending_banks
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(id);
        if let Some(snapshot) = pending {
            loaded.bank.restore(snapshot)?;
        }
        let info = loaded.info();
        self.scenes
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .insert(id.to_string(), Arc::new(loaded));
        Ok(info)
    }

    /// Whether `id` is loaded.
    pub fn is_loaded(&self, id: &str) -> bool {
        self.scenes_read().contains_key(id)
    }

    /// How many scenes are loaded.
    pub fn num_loaded(&self) -> usize {
        self.scenes_read().len()
    }

    /// Unloads `id` unless a request is using it now, keeping its bank as a pending snapshot
    /// that is restored when the scene is loaded again (and that [`ScoringCore::snapshot_banks`]
    /// still includes). Returns whether the scene was unloaded.
    pub fn unload_scene(&self, id: &str) -> bool {
        let mut scenes = self.scenes.write().unwrap_or_else(|e| e.into_inner());
        // Requests clone the scene's Arc under the read lock: with the write lock held, a
        // count of one means nobody is scoring against it.
        if scenes.get(id).is_none_or(|s| Arc::strong_count(s) > 1) {
            return false;
        }
        let scene = scenes.remove(id).expect("checked above");
        let snapshot = {
            let _guard = scene.bank_lock.lock().unwrap_or_else(|e| e.into_inner());
            scene.bank.snapshot()
        };
        self.pending_banks
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(id.to_string(), snapshot);
        true
    }

    /// Summaries of every loaded scene, by id.
    pub fn scenes(&self) -> Vec<SceneInfo> {
        let mut v: Vec<SceneInfo> = self.scenes_read().values().map(|s| s.info()).collect();
        v.sort_by(|a, b| a.scene_id.cmp(&b.scene_id));
        v
    }

    /// Summary of one loaded scene.
    pub fn scene_info(&self, id: &str) -> Result<SceneInfo> {
        Ok(self.scene(id)?.info())
    }

    /// Checks candidates without scoring them (no side effects): scene loaded, non-empty,
    /// distinct ids in range, within `max_candidate_superpoints`, features present when the
    /// rule needs the semantic path. The error names the candidate's index.
    pub fn check(&self, candidates: &[Candidate]) -> Result<()> {
        for (i, c) in candidates.iter().enumerate() {
            let scene = self.scene(&c.scene)?;
            self.check_one(&scene, c)
                .map_err(|e| prefix(e, &format!("candidate {i}")))?;
        }
        Ok(())
    }

    fn check_one(&self, scene: &LoadedScene, c: &Candidate) -> Result<()> {
        if c.superpoints.is_empty() {
            return Err(Error::invalid(format!(
                "no superpoints (scene {:?})",
                c.scene
            )));
        }
        if c.superpoints.len() > self.config.max_candidate_superpoints {
            return Err(Error::invalid(format!(
                "{} superpoints exceed the limit of {} per candidate",
                c.superpoints.len(),
                self.config.max_candidate_superpoints
            )));
        }
        let k = scene.num_superpoints();
        let mut seen = vec![false; k];
        for &s in &c.superpoints {
            let Some(slot) = seen.get_mut(s as usize) else {
                return Err(Error::invalid(format!(
                    "superpoint id {s} is out of range 0..{k} of scene {:?}",
                    c.scene
                )));
            };
            if std::mem::replace(slot, true) {
                return Err(Error::invalid(format!(
                    "superpoint id {s} appears more than once"
                )));
            }
        }
        if self.config.rule.uses_semantic() && scene.graph.is_none() {
            return Err(Error::invalid(format!(
                "scene {:?} has no semantic features, and the {:?} rule needs the semantic reward",
                c.scene, self.config.rule
            )));
        }
        Ok(())
    }

    /// Scores candidates in order; each gets its own result (an invalid candidate gets the
    /// error [`ScoringCore::check`] would give and changes nothing). The geometric path runs
    /// on all eligible candidates of the call in one batched verification.
    pub fn score(&self, candidates: &[Candidate]) -> Vec<Result<ScoreResult>> {
        self.score_banked(candidates, &vec![None; candidates.len()])
    }

    /// [`ScoringCore::score`] with the banks a caller brings ([`SceneBank`]): a candidate of a
    /// scene in `banks` is judged against that bank, and no bank of the core changes for it.
    pub fn score_with_banks(
        &self,
        candidates: &[Candidate],
        banks: &[SceneBank],
    ) -> Vec<Result<ScoreResult>> {
        self.score_banked(candidates, &per_candidate(candidates, banks))
    }

    /// [`ScoringCore::score_with_banks`] that adds its seconds by phase to what
    /// [`ScoringCore::take_phases`] returns: the core as the in-process [`RewardScorer`]
    /// (a reward server takes each batch's phases from [`ScoringCore::score_banked_timed`]).
    ///
    /// [`RewardScorer`]: crate::RewardScorer
    pub(crate) fn score_with_banks_recorded(
        &self,
        candidates: &[Candidate],
        banks: &[SceneBank],
    ) -> Vec<Result<ScoreResult>> {
        let (results, phases) =
            self.score_banked_timed(candidates, &per_candidate(candidates, banks));
        self.phases
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .add(&phases);
        results
    }

    /// [`ScoringCore::score`] with one optional brought bank per candidate (`banks[i]` for
    /// candidate `i`, `None` = the scene's own bank); each distinct bank is built once.
    pub fn score_banked(
        &self,
        candidates: &[Candidate],
        banks: &[Option<&StoreBank>],
    ) -> Vec<Result<ScoreResult>> {
        self.score_banked_timed(candidates, banks).0
    }

    /// [`ScoringCore::score_banked`], and the seconds it spent by phase.
    pub fn score_banked_timed(
        &self,
        candidates: &[Candidate],
        banks: &[Option<&StoreBank>],
    ) -> (Vec<Result<ScoreResult>>, ScorePhases) {
        assert_eq!(banks.len(), candidates.len(), "one bank slot per candidate");
        let start = std::time::Instant::now();
        let prepared: Vec<Result<(Arc<LoadedScene>, Eligibility)>> = candidates
            .iter()
            .map(|c| {
                let scene = self.scene(&c.scene)?;
                self.check_one(&scene, c)?;
                let e = eligibility::check(&scene, &c.superpoints, &self.config.eligibility);
                Ok((scene, e))
            })
            .collect();
        let eligibility_s = start.elapsed().as_secs_f64();
        let field_start = std::time::Instant::now();
        let geometric = self.geometric(candidates, &prepared);
        let center_field_s = field_start.elapsed().as_secs_f64();
        let cut_start = std::time::Instant::now();
        // Brought banks, built once per distinct bank and scene.
        let mut built: Vec<(*const StoreBank, String, Result<Arc<CostBank>>)> = Vec::new();
        let results = prepared
            .into_iter()
            .zip(geometric)
            .zip(candidates)
            .zip(banks)
            .map(|(((p, g), c), bank)| {
                let (scene, eligibility) = p?;
                let brought = match bank {
                    None => None,
                    Some(b) => Some(self.brought_bank(&mut built, &scene, b)?),
                };
                self.finish(&scene, c, eligibility, g?, brought.as_deref())
            })
            .collect();
        let phases = ScorePhases {
            queue_s: 0.0,
            eligibility_s,
            center_field_s,
            cut_cost_s: cut_start.elapsed().as_secs_f64(),
        };
        (results, phases)
    }

    /// The seconds the in-process scorer ([`crate::RewardScorer`] on the core) spent by
    /// phase since the last call (or since the core was made).
    pub fn take_phases(&self) -> ScorePhases {
        std::mem::take(&mut *self.phases.lock().unwrap_or_else(|e| e.into_inner()))
    }

    /// The bank `bank` makes for `scene`, from `built` or built now.
    fn brought_bank(
        &self,
        built: &mut Vec<(*const StoreBank, String, Result<Arc<CostBank>>)>,
        scene: &LoadedScene,
        bank: &StoreBank,
    ) -> Result<Arc<CostBank>> {
        let key: *const StoreBank = bank;
        if let Some((_, _, b)) = built
            .iter()
            .find(|(k, name, _)| std::ptr::eq(*k, key) && *name == scene.name)
        {
            return b.clone();
        }
        let made = match &scene.graph {
            // A scene without features has no semantic path: the bank is never consulted.
            None => CostBank::new(self.config.cut_cost.clone()),
            Some(graph) => CostBank::from_store(self.config.cut_cost.clone(), graph, bank),
        }
        .map(Arc::new)
        .map_err(|e| Error::invalid(format!("the bank brought for scene {:?}: {e}", scene.name)));
        built.push((key, scene.name.clone(), made.clone()));
        made
    }

    /// The geometric path for every prepared candidate (`None` = did not run).
    fn geometric(
        &self,
        candidates: &[Candidate],
        prepared: &[Result<(Arc<LoadedScene>, Eligibility)>],
    ) -> Vec<Result<Option<GeometricEvidence>>> {
        let mut out: Vec<Result<Option<GeometricEvidence>>> =
            prepared.iter().map(|_| Ok(None)).collect();
        let Some(cf) = self.center_field.as_ref() else {
            return out;
        };
        if !self.config.rule.uses_geometric() {
            return out;
        }
        let mut run = Vec::new();
        let mut points = Vec::new();
        // Candidates the centre field must see: the first of each distinct key (`first`: key
        // → index); the others (`copies`: index → index of the first) and cached ones are
        // filled in afterwards.
        let mut first: HashMap<GeometricKey, usize> = HashMap::new();
        let mut copies: Vec<(usize, usize)> = Vec::new();
        let use_cache = self.config.geometric_cache > 0;
        for (i, p) in prepared.iter().enumerate() {
            let Ok((scene, e)) = p else { continue };
            if !e.eligible {
                continue;
            }
            if !e.center_field_eligible {
                out[i] = Ok(Some(GeometricEvidence {
                    pass: false,
                    dominant_fraction: 0.0,
                    clusters: 0,
                    points: e.voxels,
                    skipped: Some(format!(
                        "{} voxels: the centre field takes fewer than {}",
                        e.voxels, self.config.eligibility.center_field_max_voxels_exclusive
                    )),
                    moved_share: 0.0,
                }));
                continue;
            }
            if use_cache {
                let mut sorted = candidates[i].superpoints.clone();
                sorted.sort_unstable();
                let key = (scene.generation, sorted);
                let hit = self.cache().get(&key).cloned();
                if let Some(evidence) = hit {
                    out[i] = Ok(Some(evidence));
                    self.geometric_counts[0].fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    continue;
                }
                if let Some(&j) = first.get(&key) {
                    copies.push((i, j));
                    self.geometric_counts[0].fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    continue;
                }
                first.insert(key, i);
            }
            run.push(i);
            points.push(eligibility::voxel_points(
                scene,
                &candidates[i].superpoints,
                &self.config.eligibility,
            ));
        }
        if run.is_empty() {
            return out;
        }
        self.geometric_counts[1].fetch_add(run.len() as u64, std::sync::atomic::Ordering::Relaxed);
        let sets: Vec<&[[f32; 3]]> = points.iter().map(Vec::as_slice).collect();
        let verified = cf
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .verify_sets(&sets, &self.config.verify);
        match verified {
            Ok(vs) => {
                for (&i, v) in run.iter().zip(vs) {
                    out[i] = Ok(Some(GeometricEvidence {
                        pass: v.pass,
                        dominant_fraction: v.fraction,
                        clusters: v.clusters as u32,
                        points: v.points as u32,
                        skipped: None,
                        moved_share: v.moved_share,
                    }));
                }
                for &(i, j) in &copies {
                    out[i] = out[j].clone();
                }
                if use_cache {
                    let limit = self.config.geometric_cache;
                    let mut c = self.cache();
                    if c.len() + first.len() > limit {
                        c.clear();
                    }
                    for (key, i) in first {
                        if let Ok(Some(e)) = &out[i] {
                            c.insert(key, e.clone());
                        }
                    }
                }
            }
            Err(e) => {
                for &i in run.iter().chain(copies.iter().map(|(i, _)| i)) {
                    out[i] = Err(Error::Internal(format!("centre field: {e}")));
                }
            }
        }
        out
    }

    fn finish(
        &self,
        scene: &LoadedScene,
        c: &Candidate,
        eligibility: Eligibility,
        geometric: Option<GeometricEvidence>,
        brought: Option<&CostBank>,
    ) -> Result<ScoreResult> {
        let semantic = if eligibility.eligible && self.config.rule.uses_semantic() {
            let g = geometric.as_ref().map(|g| (g.pass, g.dominant_fraction));
            Some(match brought {
                Some(bank) => self.semantic_brought(scene, bank, &c.superpoints)?,
                None => self.semantic(scene, &c.superpoints, g)?,
            })
        } else {
            None
        };
        let success = self.config.rule.combine(
            geometric.as_ref().map(|g| g.pass),
            semantic.as_ref().map(|s| s.pass),
        );
        let success_at_default = self.config.rule.combine(
            geometric.as_ref().map(|g| g.pass),
            semantic.as_ref().map(|s| s.pass_at_default),
        );
        Ok(ScoreResult {
            reward: if success {
                self.config.success_reward
            } else {
                self.config.failure_reward
            },
            success,
            success_at_default,
            evidence: Evidence {
                eligibility,
                geometric,
                semantic,
            },
        })
    }

    /// The semantic path: judge against the bank and, when the candidate succeeds, record it,
    /// all under the scene's lock. `geometric` is the geometric verdict and dominant fraction
    /// when that path ran (it decides success under AND and the pseudo-label score).
    fn semantic(
        &self,
        scene: &LoadedScene,
        superpoints: &[u32],
        geometric: Option<(bool, f32)>,
    ) -> Result<SemanticEvidence> {
        let graph = scene
            .graph
            .as_ref()
            .ok_or_else(|| Error::Internal("semantic path on a scene without features".into()))?;
        let _guard = scene.bank_lock.lock().unwrap_or_else(|e| e.into_inner());
        let verdict = if self.config.update_banks {
            scene.bank.judge(graph, superpoints)?
        } else {
            scene.bank.assess_batch(graph, &[superpoints])?.remove(0)
        };
        let success = self
            .config
            .rule
            .combine(geometric.map(|g| g.0), Some(verdict.ok));
        if self.config.update_banks
            && success
            && verdict.ok
            && self.config.cut_cost.variant == CutCostVariant::Official
        {
            let s3d = geometric.and_then(|(pass, s3d)| pass.then_some(f64::from(s3d)));
            let score = pseudo_score(Some(verdict.cost), s3d)
                .expect("the semantic test passed, so there is a score");
            scene.bank.record(graph, superpoints, score)?;
        }
        Ok(self.evidence(&scene.bank, superpoints, &verdict))
    }

    /// The semantic path against a brought bank: judged, nothing recorded.
    fn semantic_brought(
        &self,
        scene: &LoadedScene,
        bank: &CostBank,
        superpoints: &[u32],
    ) -> Result<SemanticEvidence> {
        let graph = scene
            .graph
            .as_ref()
            .ok_or_else(|| Error::Internal("semantic path on a scene without features".into()))?;
        let verdict = bank.assess_batch(graph, &[superpoints])?.remove(0);
        Ok(self.evidence(bank, superpoints, &verdict))
    }

    /// The evidence of a semantic verdict against `bank`.
    fn evidence(
        &self,
        bank: &CostBank,
        superpoints: &[u32],
        verdict: &foundobj_core::cutcost::SemanticVerdict,
    ) -> SemanticEvidence {
        let mut region = superpoints.to_vec();
        region.sort_unstable();
        let entries = bank.entries();
        let bank_rank = entries
            .iter()
            .position(|e| e.region == region)
            .map(|i| i + 1);
        SemanticEvidence {
            pass: verdict.ok,
            cost: verdict.cost,
            threshold: verdict.threshold,
            bank_rank,
            bank_len: entries.len(),
            degenerate: verdict.degenerate,
            pass_at_default: !verdict.degenerate
                && verdict.cost <= self.config.cut_cost.default_threshold,
        }
    }

    /// A copy of a scene's bank.
    pub fn bank(&self, id: &str) -> Result<BankSnapshot> {
        Ok(self.scene(id)?.bank.snapshot())
    }

    /// The bar a candidate of scene `id` is compared with now. Errors for a scene without
    /// features.
    pub fn bank_threshold(&self, id: &str) -> Result<f64> {
        let scene = self.scene(id)?;
        let graph = scene.graph.as_ref().ok_or_else(|| {
            Error::invalid(format!(
                "scene {id:?} has no semantic features, hence no bank threshold"
            ))
        })?;
        Ok(scene.bank.threshold(graph)?)
    }

    /// Empties the bank of `id`, or of every loaded scene (and drops pending snapshots) when
    /// `id` is `None`; returns how many banks were emptied.
    pub fn reset_bank(&self, id: Option<&str>) -> Result<usize> {
        match id {
            Some(id) => {
                let scene = self.scene(id)?;
                let _guard = scene.bank_lock.lock().unwrap_or_else(|e| e.into_inner());
                scene.bank.reset();
                Ok(1)
            }
            None => {
                self.pending_banks
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .clear();
                let scenes = self.scenes_read();
                for scene in scenes.values() {
                    let _guard = scene.bank_lock.lock().unwrap_or_else(|e| e.into_inner());
                    scene.bank.reset();
                }
                Ok(scenes.len())
            }
        }
    }

    /// Every bank (loaded scenes and snapshots still pending), by scene id.
    pub fn snapshot_banks(&self) -> BTreeMap<String, BankSnapshot> {
        let mut all = self
            .pending_banks
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone();
        for (id, scene) in self.scenes_read().iter() {
            all.insert(id.clone(), scene.bank.snapshot());
        }
        all
    }

    /// Restores banks: loaded scenes get theirs now, the others when they load. Errors (nothing
    /// restored for that scene) when a snapshot does not fit the configured bank.
    pub fn restore_banks(&self, banks: BTreeMap<String, BankSnapshot>) -> Result<()> {
        for (id, snapshot) in banks {
            if snapshot.config.variant != self.config.cut_cost.variant
                || snapshot.config.bank_size != self.config.cut_cost.bank_size
            {
                return Err(Error::invalid(format!(
                    "bank snapshot of scene {id:?} is {:?} with size {}, the server is {:?} with {}",
                    snapshot.config.variant,
                    snapshot.config.bank_size,
                    self.config.cut_cost.variant,
                    self.config.cut_cost.bank_size
                )));
            }
            match self.scenes_read().get(&id) {
                Some(scene) => scene.bank.restore(snapshot)?,
                None => {
                    self.pending_banks
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .insert(id, snapshot);
                }
            }
        }
        Ok(())
    }
}

/// Prefixes an error's message with `what` (keeps the variant).
fn prefix(e: Error, what: &str) -> Error {
    match e {
        Error::InvalidArgument(m) => Error::InvalidArgument(format!("{what}: {m}")),
        other => other,
    }
}
