//! Batches for a training loop: a seeded shuffled order, samples made on a
//! worker pool ahead of the consumer, and the same batches whatever the
//! thread timing (each sample draws from its own RNG keyed by seed, epoch and
//! position).

use std::collections::BTreeMap;
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Arc;

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::augment::{augment, AugmentConfig};
use super::bop::Split;
use super::crop::crop_around_box;
use super::error::{DataError, Result};
use super::oba::{oba_copy, ObaConfig};
use super::sample::Sample;

/// Something that makes sample `index` (decoding, augmenting) with a given RNG.
pub trait SampleSource: Send + Sync {
    /// Number of samples.
    fn len(&self) -> usize;

    /// Whether there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Makes sample `index`; must depend only on `index` and `rng`.
    fn sample(&self, index: usize, rng: &mut ChaCha8Rng) -> Result<Sample>;
}

/// The instances of a BOP split: decodes the image, projects the object's
/// landmarks and, if configured, augments.
#[derive(Debug, Clone)]
pub struct BopSource {
    split: Split,
    landmarks: BTreeMap<u32, Vec<[f64; 3]>>,
    augment: Option<AugmentConfig>,
    synthetic: bool,
}

impl BopSource {
    /// `landmarks` by object id must cover every object of the split's
    /// instances; `synthetic` marks rendered images (scaled down first).
    pub fn new(
        split: Split,
        landmarks: BTreeMap<u32, Vec<[f64; 3]>>,
        augment: Option<AugmentConfig>,
        synthetic: bool,
    ) -> Result<Self> {
        for i in 0..split.instances.len() {
            let (image, a) = split.instance(i);
            if !landmarks.contains_key(&a.obj_id) {
                let problem = format!("no landmarks given for object {}", a.obj_id);
                return Err(DataError::invalid(&image.scene_dir, problem));
            }
        }
        Ok(Self {
            split,
            landmarks,
            augment,
            synthetic,
        })
    }

    /// The split the samples come from.
    pub fn split(&self) -> &Split {
        &self.split
    }
}

impl SampleSource for BopSource {
    fn len(&self) -> usize {
        self.split.instances.len()
    }

    fn sample(&self, index: usize, rng: &mut ChaCha8Rng) -> Result<Sample> {
        let (image, a) = self.split.instance(index);
        let mut sample = Sample::new(
            image.load_rgb()?,
            image.k,
            a.pose,
            &self.landmarks[&a.obj_id],
            a.obj_id,
        );
        sample.origin = (image.scene_id, image.im_id, a.gt_index);
        sample.synthetic = self.synthetic;
        Ok(match &self.augment {
            Some(config) => augment(sample, config, rng),
            None => sample,
        })
    }
}

/// How batches are made.
#[derive(Debug, Clone)]
pub struct LoaderConfig {
    /// Samples drawn per batch (a batch holds twice as many with OBA on).
    pub batch_size: usize,
    /// Seeds the order and every sample's augmentation.
    pub seed: u64,
    /// Shuffle each epoch (otherwise source order).
    pub shuffle: bool,
    /// Worker threads.
    pub workers: usize,
    /// Batches made ahead of the consumer.
    pub prefetch: usize,
    /// OBA; enabled doubles each batch: N clean samples, then their N OBA copies.
    pub oba: ObaConfig,
    /// Width and height of a random window holding the object that each
    /// sample is cut to before its OBA copy (None: whole images).
    pub crop: Option<[u32; 2]>,
}

impl Default for LoaderConfig {
    fn default() -> Self {
        Self {
            batch_size: 3,
            seed: 0,
            shuffle: true,
            workers: 2,
            prefetch: 2,
            oba: ObaConfig::default(),
            crop: None,
        }
    }
}

/// Iterates a [`SampleSource`] in batches.
pub struct Loader<S> {
    source: Arc<S>,
    config: LoaderConfig,
    pool: Arc<rayon::ThreadPool>,
}

/// One epoch's batches, made in the background; dropping it stops the work.
pub struct Batches {
    batches: Receiver<Result<Vec<Sample>>>,
}

impl Iterator for Batches {
    type Item = Result<Vec<Sample>>;

    fn next(&mut self) -> Option<Self::Item> {
        self.batches.recv().ok()
    }
}

const ORDER_STREAM: u64 = u64::MAX;

/// An RNG per (seed, epoch, stream): ChaCha keys are cheap and independent.
fn keyed_rng(seed: u64, epoch: u64, stream: u64) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    for (chunk, word) in key.chunks_exact_mut(8).zip([seed, epoch, stream, 0]) {
        chunk.copy_from_slice(&word.to_le_bytes());
    }
    ChaCha8Rng::from_seed(key)
}

impl<S: SampleSource + 'static> Loader<S> {
    /// A loader with its own pool of `config.workers` threads.
    pub fn new(source: S, config: LoaderConfig) -> Result<Self> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(config.workers.max(1))
            .thread_name(|i| format!("data-worker-{i}"))
            .build()?;
        Ok(Self {
            source: Arc::new(source),
            config,
            pool: Arc::new(pool),
        })
    }

    /// The source.
    pub fn source(&self) -> &S {
        &self.source
    }

    /// Batches per epoch (the last may be smaller).
    pub fn batches_per_epoch(&self) -> usize {
        self.source.len().div_ceil(self.config.batch_size.max(1))
    }

    /// The sample order of an epoch.
    pub fn order(&self, epoch: u64) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.source.len()).collect();
        if self.config.shuffle {
            order.shuffle(&mut keyed_rng(self.config.seed, epoch, ORDER_STREAM));
        }
        order
    }

    /// Starts making the batches of `epoch`.
    pub fn epoch(&self, epoch: u64) -> Batches {
        self.epoch_from(epoch, 0)
    }

    /// Starts making the batches of `epoch` from batch `first_batch` on (to
    /// resume mid-epoch: the batches are the same as those of a full epoch).
    pub fn epoch_from(&self, epoch: u64, first_batch: usize) -> Batches {
        let (tx, rx) = sync_channel(self.config.prefetch.max(1));
        let (source, pool, config) = (self.source.clone(), self.pool.clone(), self.config.clone());
        let order = self.order(epoch);
        std::thread::spawn(move || {
            let batches = order.chunks(config.batch_size.max(1)).enumerate();
            for (b, indices) in batches.skip(first_batch) {
                let first = b * config.batch_size.max(1);
                let made: Result<Vec<(Sample, Option<Sample>)>> = pool.install(|| {
                    indices
                        .par_iter()
                        .enumerate()
                        .map(|(i, &index)| {
                            let mut rng = keyed_rng(config.seed, epoch, (first + i) as u64);
                            let mut clean = source.sample(index, &mut rng)?;
                            if let Some(size) = config.crop {
                                clean = crop_around_box(clean, size, &mut rng);
                            }
                            let copy = config
                                .oba
                                .enabled
                                .then(|| oba_copy(&clean, &config.oba, &mut rng));
                            Ok((clean, copy))
                        })
                        .collect()
                });
                let batch = made.map(|pairs| {
                    let (clean, copies): (Vec<Sample>, Vec<Option<Sample>>) =
                        pairs.into_iter().unzip();
                    clean
                        .into_iter()
                        .chain(copies.into_iter().flatten())
                        .collect()
                });
                if tx.send(batch).is_err() {
                    return;
                }
            }
        });
        Batches { batches: rx }
    }
}
