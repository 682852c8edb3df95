//! The pseudo-label store (REFERENCE §2.8): per scene, masks as superpoint sets with a score
//! and a domain (semantic or not), updated every iteration from the successful regions, and
//! kept on disk so that a killed run resumes with it intact.
//!
//! Layout under the store's folder: `<scene>.json` (the agent's masks) and
//! `ncut/<scene>.json` (the NCut masks of the scene, used for deduplication and exported with
//! the agent's). Every file is replaced atomically (temporary file, fsync, rename, fsync of the
//! folder), so a kill at any moment leaves each scene's last committed state readable.
//!
//! Update of one scene (new candidates first, then the stored masks, in order):
//! 1. masks with `min_voxels` voxels or fewer are dropped;
//! 2. among semantic masks the `top_k` best by score are kept (non-semantic masks are not
//!    capped);
//! 3. duplicates are removed (IoU `nms_iou`, inclusion `inclusion`, see [`crate::dedup`]);
//! 4. when NCut deduplication is on, the survivors are deduplicated once more together with
//!    the scene's NCut masks (scored `ncut_score`, so NCut masks win); only agent masks that
//!    survive are stored — and when none survives, the stored masks stay as they were (the
//!    reference does not rewrite the file then).

use foundobj_core::atomic::write_atomic_bytes;
use foundobj_core::cutcost::{StoreBank, StoreMask};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::dedup::{MaskRef, remove_duplications};
use crate::error::{Result, StoreError};

/// Rules of the store; defaults are the reference's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PseudoConfig {
    /// Semantic masks kept per scene (20).
    pub top_k: usize,
    /// IoU at which two masks are duplicates (0.5).
    pub nms_iou: f64,
    /// Share of a mask inside another that makes it a duplicate (0.8).
    pub inclusion: f64,
    /// Masks need more voxels than this (2).
    pub min_voxels: u32,
    /// Deduplicate against the scene's NCut masks (true).
    pub ncut_dedup: bool,
    /// Score given to NCut masks (100).
    pub ncut_score: f64,
    /// Feed the scorer's cost banks from this store (REFERENCE §4.3): every rollout task
    /// brings its scene's semantic masks as the store held them when the task was planned,
    /// so a bank is refreshed once per iteration from deduplicated masks (true). Off: the
    /// scorer fills its banks with the candidates it accepts (`reward.update_banks`).
    pub feed_banks: bool,
    /// Which stored masks count toward a full bank: `all` (the reference: the bar tightens
    /// only when the scene's store holds exactly `bank_size` masks, all semantic) or
    /// `semantic` (when it holds `bank_size` semantic masks, whatever else it holds).
    pub bank_counts: BankCounts,
}

/// Which of a scene's stored masks count toward a full cost bank ([`PseudoConfig::bank_counts`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BankCounts {
    /// Every stored mask, semantic or not (REFERENCE §4.3).
    All,
    /// The semantic masks only.
    Semantic,
}

impl Default for PseudoConfig {
    fn default() -> Self {
        PseudoConfig {
            top_k: 20,
            nms_iou: 0.5,
            inclusion: 0.8,
            min_voxels: 2,
            ncut_dedup: true,
            ncut_score: 100.0,
            feed_banks: true,
            bank_counts: BankCounts::All,
        }
    }
}

/// One pseudo mask.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PseudoMask {
    /// Superpoints, ascending and distinct.
    pub superpoints: Vec<u32>,
    /// Score (REFERENCE §2.8).
    pub score: f64,
    /// Whether the semantic reward fired for it.
    pub semantic: bool,
    /// Training iteration that found it.
    pub iteration: u64,
}

/// What one scene update did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateOutcome {
    /// New candidates that were stored.
    pub added: usize,
    /// Masks stored for the scene afterwards.
    pub total: usize,
    /// Semantic masks among them.
    pub semantic: usize,
}

/// The store.
#[derive(Debug)]
pub struct PseudoStore {
    dir: PathBuf,
    config: PseudoConfig,
    agent: BTreeMap<String, Vec<PseudoMask>>,
    ncut: BTreeMap<String, Vec<PseudoMask>>,
}

#[derive(Serialize, Deserialize)]
struct SceneFile {
    scene: String,
    masks: Vec<PseudoMask>,
}

impl PseudoStore {
    /// Opens (creating the folder if needed) the store in `dir`, reading every scene file.
    pub fn open(dir: &Path, config: PseudoConfig) -> Result<Self> {
        let ncut_dir = dir.join("ncut");
        std::fs::create_dir_all(&ncut_dir).map_err(|e| StoreError::io(&ncut_dir, e))?;
        Ok(PseudoStore {
            agent: read_dir(dir)?,
            ncut: read_dir(&ncut_dir)?,
            dir: dir.to_path_buf(),
            config,
        })
    }

    /// The store's folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The agent's masks of `scene` (empty if none).
    pub fn masks(&self, scene: &str) -> &[PseudoMask] {
        self.agent.get(scene).map(Vec::as_slice).unwrap_or(&[])
    }

    /// The NCut masks of `scene`, if they were set.
    pub fn ncut_masks(&self, scene: &str) -> Option<&[PseudoMask]> {
        self.ncut.get(scene).map(Vec::as_slice)
    }

    /// Scenes with agent masks.
    pub fn scenes(&self) -> impl Iterator<Item = &str> {
        self.agent.keys().map(String::as_str)
    }

    /// Agent masks over all scenes, and the semantic ones among them.
    pub fn counts(&self) -> (usize, usize) {
        let all = self.agent.values().map(Vec::len).sum();
        let semantic = self.agent.values().flatten().filter(|m| m.semantic).count();
        (all, semantic)
    }

    /// The cost bank `scene`'s masks make (REFERENCE §4.3): its semantic masks with their
    /// scores, and how many masks it holds in all (or how many semantic ones, with
    /// [`BankCounts::Semantic`]).
    pub fn bank(&self, scene: &str) -> StoreBank {
        let masks = self.masks(scene);
        StoreBank {
            masks: masks
                .iter()
                .filter(|m| m.semantic)
                .map(|m| StoreMask {
                    region: m.superpoints.clone(),
                    score: m.score,
                })
                .collect(),
            store_masks: match self.config.bank_counts {
                BankCounts::All => masks.len(),
                BankCounts::Semantic => masks.iter().filter(|m| m.semantic).count(),
            },
        }
    }

    /// Every scene's agent masks (what a checkpoint records).
    pub fn agent_masks(&self) -> &BTreeMap<String, Vec<PseudoMask>> {
        &self.agent
    }

    /// Puts the agent masks back to `masks` (a checkpoint's record): scene files that differ
    /// are rewritten atomically, those of scenes without masks in `masks` are removed. The
    /// NCut masks are untouched. Interrupted, it leaves every file whole, and running it again
    /// completes it.
    pub fn restore(&mut self, masks: BTreeMap<String, Vec<PseudoMask>>) -> Result<()> {
        for (scene, stored) in &masks {
            if self.agent.get(scene) != Some(stored) {
                write_scene(&self.dir, scene, stored)?;
            }
        }
        for scene in self.agent.keys() {
            if !masks.contains_key(scene) {
                let path = scene_path(&self.dir, scene);
                std::fs::remove_file(&path).map_err(|e| StoreError::io(&path, e))?;
            }
        }
        self.agent = masks;
        Ok(())
    }

    /// Stores the NCut masks of `scene` (written atomically).
    pub fn set_ncut(&mut self, scene: &str, masks: Vec<PseudoMask>) -> Result<()> {
        write_scene(&self.dir.join("ncut"), scene, &masks)?;
        self.ncut.insert(scene.to_string(), masks);
        Ok(())
    }

    /// Merges `candidates` into `scene`'s masks (see the module documentation);
    /// `sp_voxels[s]` is superpoint `s`'s voxel count. The scene file is rewritten only when
    /// its masks changed.
    pub fn update(
        &mut self,
        scene: &str,
        candidates: Vec<PseudoMask>,
        sp_voxels: &[u32],
    ) -> Result<UpdateOutcome> {
        let cfg = self.config;
        let stored = self.agent.get(scene).cloned().unwrap_or_default();
        let new_count = candidates.len();
        for m in candidates.iter().chain(&stored) {
            if let Some(&s) = m
                .superpoints
                .iter()
                .find(|&&s| s as usize >= sp_voxels.len())
            {
                return Err(StoreError::Corrupt(format!(
                    "scene {scene}: pseudo mask has superpoint {s}, beyond the {} superpoints",
                    sp_voxels.len()
                )));
            }
        }
        let mut pool: Vec<(bool, PseudoMask)> = candidates
            .into_iter()
            .map(|m| (true, m))
            .chain(stored.iter().cloned().map(|m| (false, m)))
            .filter(|(_, m)| {
                m.superpoints
                    .iter()
                    .map(|&s| sp_voxels[s as usize])
                    .sum::<u32>()
                    > cfg.min_voxels
            })
            .collect();
        // Top-k semantic masks by score (stable: earlier masks win ties).
        let mut semantic: Vec<usize> = (0..pool.len()).filter(|&i| pool[i].1.semantic).collect();
        semantic.sort_by(|&a, &b| pool[b].1.score.total_cmp(&pool[a].1.score));
        let dropped: std::collections::HashSet<usize> =
            semantic.into_iter().skip(cfg.top_k).collect();
        pool = pool
            .into_iter()
            .enumerate()
            .filter(|(i, _)| !dropped.contains(i))
            .map(|(_, m)| m)
            .collect();
        let refs: Vec<MaskRef<'_>> = pool
            .iter()
            .map(|(_, m)| MaskRef {
                superpoints: &m.superpoints,
                score: m.score,
            })
            .collect();
        let keep = remove_duplications(&refs, sp_voxels, cfg.nms_iou, cfg.inclusion);
        let mut survivors: Vec<(bool, PseudoMask)> = pool
            .into_iter()
            .zip(keep)
            .filter(|(_, k)| *k)
            .map(|(m, _)| m)
            .collect();
        if cfg.ncut_dedup
            && let Some(ncut) = self.ncut.get(scene)
            && !ncut.is_empty()
        {
            let refs: Vec<MaskRef<'_>> = survivors
                .iter()
                .map(|(_, m)| MaskRef {
                    superpoints: &m.superpoints,
                    score: m.score,
                })
                .chain(ncut.iter().map(|m| MaskRef {
                    superpoints: &m.superpoints,
                    score: cfg.ncut_score,
                }))
                .collect();
            let keep = remove_duplications(&refs, sp_voxels, cfg.nms_iou, cfg.inclusion);
            survivors = survivors
                .into_iter()
                .zip(keep)
                .filter(|(_, k)| *k)
                .map(|(m, _)| m)
                .collect();
        }
        if survivors.is_empty() && !stored.is_empty() {
            // As the reference: when no agent mask survives, the stored file is not rewritten.
            return Ok(UpdateOutcome {
                added: 0,
                total: stored.len(),
                semantic: stored.iter().filter(|m| m.semantic).count(),
            });
        }
        let added = survivors.iter().filter(|(new, _)| *new).count();
        debug_assert!(added <= new_count);
        let masks: Vec<PseudoMask> = survivors.into_iter().map(|(_, m)| m).collect();
        let outcome = UpdateOutcome {
            added,
            total: masks.len(),
            semantic: masks.iter().filter(|m| m.semantic).count(),
        };
        if masks != stored {
            write_scene(&self.dir, scene, &masks)?;
            self.agent.insert(scene.to_string(), masks);
        }
        Ok(outcome)
    }
}

fn scene_path(dir: &Path, scene: &str) -> PathBuf {
    dir.join(format!("{scene}.json"))
}

fn read_dir(dir: &Path) -> Result<BTreeMap<String, Vec<PseudoMask>>> {
    let mut out = BTreeMap::new();
    let entries = std::fs::read_dir(dir).map_err(|e| StoreError::io(dir, e))?;
    for entry in entries {
        let path = entry.map_err(|e| StoreError::io(dir, e))?.path();
        if path.extension().and_then(|e| e.to_str()) != Some("json") {
            continue;
        }
        let text = std::fs::read_to_string(&path).map_err(|e| StoreError::io(&path, e))?;
        let file: SceneFile = serde_json::from_str(&text).map_err(|e| {
            StoreError::Corrupt(format!("{}: not a pseudo-label file: {e}", path.display()))
        })?;
        out.insert(file.scene, file.masks);
    }
    Ok(out)
}

fn write_scene(dir: &Path, scene: &str, masks: &[PseudoMask]) -> Result<()> {
    let text = serde_json::to_string(&SceneFile {
        scene: scene.to_string(),
        masks: masks.to_vec(),
    })
    .map_err(|e| StoreError::Encode(format!("cannot encode pseudo labels of {scene}: {e}")))?;
    Ok(write_atomic_bytes(
        &scene_path(dir, scene),
        text.as_bytes(),
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mask(s: &[u32], score: f64, semantic: bool) -> PseudoMask {
        PseudoMask {
            superpoints: s.to_vec(),
            score,
            semantic,
            iteration: 0,
        }
    }

    #[test]
    fn twenty_near_copies_of_one_region_take_one_slot_of_the_bank() {
        let dir = tempfile::tempdir().unwrap();
        let mut store = PseudoStore::open(dir.path(), PseudoConfig::default()).unwrap();
        let sp_voxels = vec![10u32; 40];
        let base: Vec<u32> = (0..10).collect();
        // Each copy adds one superpoint of its own: IoU 10/11 with every other copy.
        let copies: Vec<PseudoMask> = (0..20u32)
            .map(|i| {
                let mut r = base.clone();
                r.push(10 + i);
                mask(&r, 0.5 + 0.01 * f64::from(i), true)
            })
            .collect();
        store.update("s", copies, &sp_voxels).unwrap();
        let other = mask(&[30, 31, 32], 0.2, false);
        store.update("s", vec![other], &sp_voxels).unwrap();
        let bank = store.bank("s");
        assert_eq!(bank.masks.len(), 1, "{bank:?}");
        // The best-scoring copy, and the store's count includes the non-semantic mask.
        assert_eq!(bank.masks[0].region, [base.clone(), vec![29]].concat());
        assert_eq!(bank.store_masks, 2);
        assert_eq!(store.bank("unknown"), StoreBank::default());
        store.config.bank_counts = BankCounts::Semantic;
        assert_eq!(store.bank("s").store_masks, 1);
    }

    #[test]
    fn top_k_nms_ncut_and_reopening() {
        let dir = tempfile::tempdir().unwrap();
        let config = PseudoConfig {
            top_k: 2,
            ..PseudoConfig::default()
        };
        let voxels = vec![10u32; 20];
        let mut store = PseudoStore::open(dir.path(), config).unwrap();
        store
            .set_ncut("s", vec![mask(&[10, 11, 12], 0.0, true)])
            .unwrap();
        let out = store
            .update(
                "s",
                vec![
                    mask(&[0, 1], 0.9, true),
                    mask(&[2, 3], 0.8, true),
                    mask(&[4, 5], 0.7, true), // beyond top 2 semantic
                    mask(&[6, 7], 0.1, false),
                    mask(&[6, 7, 8], 0.2, false), // IoU 2/3 with the one above, better
                    mask(&[10, 11, 12, 13], 5.0, true), // IoU 0.75 with the NCut mask
                    mask(&[19], 1.0, false),
                ],
                &voxels,
            )
            .unwrap();
        // top-2 semantic: [10..13] (5.0) and [0,1] (0.9); [10..13] then loses to NCut.
        assert_eq!(out.added, 3);
        let got: Vec<Vec<u32>> = store
            .masks("s")
            .iter()
            .map(|m| m.superpoints.clone())
            .collect();
        assert_eq!(got, vec![vec![0, 1], vec![6, 7, 8], vec![19]]);
        // Tiny masks are dropped: one superpoint of 2 voxels.
        let mut tiny = voxels.clone();
        tiny[15] = 2;
        let out = store
            .update("s", vec![mask(&[15], 9.0, false)], &tiny)
            .unwrap();
        assert_eq!(out.added, 0);
        assert_eq!(out.total, 3);
        let reopened = PseudoStore::open(dir.path(), config).unwrap();
        assert_eq!(reopened.masks("s"), store.masks("s"));
        assert_eq!(reopened.ncut_masks("s").unwrap().len(), 1);
        assert_eq!(reopened.counts(), (3, 1));
        // No temporary files are left behind.
        let leftovers = std::fs::read_dir(dir.path())
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .file_name()
                    .to_string_lossy()
                    .contains(".tmp-")
            })
            .count();
        assert_eq!(leftovers, 0);
        // A candidate that beats a stored mask by NMS and then loses to an NCut mask leaves
        // no survivor: the stored mask stays.
        store
            .set_ncut("t", vec![mask(&[2, 3, 4, 5, 6, 7], 0.0, true)])
            .unwrap();
        store
            .update("t", vec![mask(&[0, 1, 2, 3], 0.5, true)], &voxels)
            .unwrap();
        let out = store
            .update("t", vec![mask(&[1, 2, 3, 4, 5], 0.9, true)], &voxels)
            .unwrap();
        assert_eq!((out.added, out.total), (0, 1));
        assert_eq!(store.masks("t")[0].superpoints, vec![0, 1, 2, 3]);
        let bad = store.update("s", vec![mask(&[25], 1.0, true)], &voxels);
        assert!(bad.unwrap_err().to_string().contains("superpoint 25"));
    }

    #[test]
    fn restore_puts_a_checkpoints_masks_back() {
        let dir = tempfile::tempdir().unwrap();
        let voxels = vec![10u32; 20];
        let mut store = PseudoStore::open(dir.path(), PseudoConfig::default()).unwrap();
        store
            .set_ncut("a", vec![mask(&[9, 10], 0.0, true)])
            .unwrap();
        store
            .update("a", vec![mask(&[0, 1], 0.5, false)], &voxels)
            .unwrap();
        let checkpoint = store.agent_masks().clone();
        // Iterations after the checkpoint: another mask in a, a first one in b.
        store
            .update("a", vec![mask(&[4, 5], 0.9, false)], &voxels)
            .unwrap();
        store
            .update("b", vec![mask(&[2, 3], 0.9, false)], &voxels)
            .unwrap();
        assert_eq!(store.counts().0, 3);
        store.restore(checkpoint.clone()).unwrap();
        assert_eq!(store.agent_masks(), &checkpoint);
        let reopened = PseudoStore::open(dir.path(), PseudoConfig::default()).unwrap();
        assert_eq!(reopened.agent_masks(), &checkpoint);
        assert!(!dir.path().join("b.json").exists());
        assert_eq!(
            reopened.ncut_masks("a").unwrap().len(),
            1,
            "NCut masks stay"
        );
    }
}
