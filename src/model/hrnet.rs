//! The HRNet backbone (pose-estimation HRNet without its final layer): a stem
//! of two stride-2 convolutions, a layer of Bottleneck blocks, then stages of
//! parallel branches at halving resolutions, fused by sums after each module.
//! Only the highest-resolution branch (stride 4) comes out. Parameter names
//! follow the torch HRNet state dict.

use crate::autograd::Var;
use crate::error::{shape_err, Result};
use crate::gpu::Gpu;
use crate::model::blocks::{Block, ConvBn};
use crate::nn::{join, Entry, InitRng, Module};

/// One stage: `modules` repeats of parallel branches with `blocks` BasicBlocks each.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StageConfig {
    pub modules: usize,
    pub blocks: usize,
    /// Channels per branch, highest resolution first.
    pub widths: Vec<usize>,
}

/// The backbone's shape.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HrnetConfig {
    pub stem_width: usize,
    pub layer1_blocks: usize,
    /// Bottleneck planes of layer 1 (its output is 4x this).
    pub layer1_planes: usize,
    /// Stages 2, 3, ...; each adds one branch.
    pub stages: Vec<StageConfig>,
}

impl HrnetConfig {
    /// HRNet-W32 as ROPE uses it (ROPE-SPEC section 1).
    pub fn w32() -> Self {
        let stage = |modules, widths: &[usize]| StageConfig {
            modules,
            blocks: 4,
            widths: widths.to_vec(),
        };
        HrnetConfig {
            stem_width: 64,
            layer1_blocks: 4,
            layer1_planes: 64,
            stages: vec![
                stage(1, &[32, 64]),
                stage(4, &[32, 64, 128]),
                stage(3, &[32, 64, 128, 256]),
            ],
        }
    }

    /// Channels of the output map.
    pub fn out_channels(&self) -> usize {
        self.stages
            .last()
            .map_or(self.layer1_planes * 4, |s| s.widths[0])
    }
}

/// How branch j reaches the resolution of output i in a fusion.
enum Fuse {
    Same,
    /// 1x1 conv + BN to the output width, then nearest up-sampling.
    Up(ConvBn, usize),
    /// 3x3 stride-2 convs + BN, ReLU after all but the last.
    Down(Vec<ConvBn>),
}

struct HrModule {
    branches: Vec<Vec<Block>>,
    fuse: Vec<Vec<Fuse>>,
}

impl HrModule {
    fn new(
        gpu: &Gpu,
        widths: &[usize],
        blocks: usize,
        outputs: usize,
        rng: &mut InitRng,
    ) -> Result<Self> {
        let branches = widths
            .iter()
            .map(|&w| {
                (0..blocks)
                    .map(|_| Block::basic(gpu, w, w, rng))
                    .collect::<Result<Vec<_>>>()
            })
            .collect::<Result<Vec<_>>>()?;
        let mut fuse = Vec::new();
        for i in 0..outputs {
            let mut row = Vec::new();
            for j in 0..widths.len() {
                row.push(match j.cmp(&i) {
                    std::cmp::Ordering::Equal => Fuse::Same,
                    std::cmp::Ordering::Greater => Fuse::Up(
                        ConvBn::new(gpu, [widths[j], widths[i]], 1, 1, rng)?,
                        1 << (j - i),
                    ),
                    std::cmp::Ordering::Less => Fuse::Down(
                        (0..i - j)
                            .map(|k| {
                                let out = if k + 1 == i - j { widths[i] } else { widths[j] };
                                ConvBn::new(gpu, [widths[j], out], 3, 2, rng)
                            })
                            .collect::<Result<Vec<_>>>()?,
                    ),
                });
            }
            fuse.push(row);
        }
        Ok(HrModule { branches, fuse })
    }

    fn forward(&self, xs: &[Var], training: bool) -> Result<Vec<Var>> {
        let mut ys = Vec::with_capacity(xs.len());
        for (x, blocks) in xs.iter().zip(&self.branches) {
            let mut y = x.clone();
            for b in blocks {
                y = b.forward(&y, training)?;
            }
            ys.push(y);
        }
        let mut outs = Vec::with_capacity(self.fuse.len());
        for row in &self.fuse {
            let mut sum: Option<Var> = None;
            for (y, f) in ys.iter().zip(row) {
                let term = match f {
                    Fuse::Same => y.clone(),
                    Fuse::Up(cb, factor) => cb.forward(y, training)?.upsample_nearest(*factor)?,
                    Fuse::Down(chain) => {
                        let mut t = y.clone();
                        for (k, cb) in chain.iter().enumerate() {
                            t = cb.forward(&t, training)?;
                            if k + 1 < chain.len() {
                                t = t.relu()?;
                            }
                        }
                        t
                    }
                };
                sum = Some(match sum {
                    Some(s) => s.add(&term)?,
                    None => term,
                });
            }
            outs.push(sum.expect("a fusion has inputs").relu()?);
        }
        Ok(outs)
    }
}

impl Module for HrModule {
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
        for (b, blocks) in self.branches.iter().enumerate() {
            for (k, block) in blocks.iter().enumerate() {
                block.visit(&format!("{}.{b}.{k}", join(prefix, "branches")), f);
            }
        }
        for (i, row) in self.fuse.iter().enumerate() {
            for (j, op) in row.iter().enumerate() {
                let at = format!("{}.{i}.{j}", join(prefix, "fuse_layers"));
                match op {
                    Fuse::Same => {}
                    Fuse::Up(cb, _) => cb.visit_sequential(&at, 0, f),
                    Fuse::Down(chain) => chain
                        .iter()
                        .enumerate()
                        .for_each(|(k, cb)| cb.visit_sequential(&join(&at, &k.to_string()), 0, f)),
                }
            }
        }
    }
}

/// One branch of a transition between stages.
enum Step {
    Keep,
    /// An existing branch whose width changes: 3x3 conv + BN + ReLU.
    Change(ConvBn),
    /// A new branch: stride-2 3x3 convs (+ BN + ReLU) from the last old branch.
    New(Vec<ConvBn>),
}

/// Moves the previous stage's branches to the next stage's widths.
struct Transition {
    steps: Vec<Step>,
}

impl Transition {
    fn new(gpu: &Gpu, before: &[usize], after: &[usize], rng: &mut InitRng) -> Result<Self> {
        let last = *before.last().expect("a previous branch");
        let mut steps = Vec::new();
        for (i, &w) in after.iter().enumerate() {
            steps.push(match before.get(i) {
                Some(&b) if b == w => Step::Keep,
                Some(&b) => Step::Change(ConvBn::new(gpu, [b, w], 3, 1, rng)?),
                None => {
                    let n = i + 1 - before.len();
                    Step::New(
                        (0..n)
                            .map(|k| {
                                ConvBn::new(
                                    gpu,
                                    [last, if k + 1 == n { w } else { last }],
                                    3,
                                    2,
                                    rng,
                                )
                            })
                            .collect::<Result<Vec<_>>>()?,
                    )
                }
            });
        }
        Ok(Transition { steps })
    }

    fn forward(&self, xs: &[Var], training: bool) -> Result<Vec<Var>> {
        let last = xs.last().expect("inputs");
        self.steps
            .iter()
            .enumerate()
            .map(|(i, step)| match step {
                Step::Keep => Ok(xs[i].clone()),
                Step::Change(cb) => cb.forward(&xs[i], training)?.relu(),
                Step::New(chain) => chain
                    .iter()
                    .try_fold(last.clone(), |x, cb| cb.forward(&x, training)?.relu()),
            })
            .collect()
    }
}

impl Module for Transition {
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
        for (i, step) in self.steps.iter().enumerate() {
            let at = join(prefix, &i.to_string());
            match step {
                Step::Keep => {}
                Step::Change(cb) => cb.visit_sequential(&at, 0, f),
                Step::New(chain) => chain
                    .iter()
                    .enumerate()
                    .for_each(|(k, cb)| cb.visit_sequential(&join(&at, &k.to_string()), 0, f)),
            }
        }
    }
}

/// The backbone.
pub struct Hrnet {
    pub config: HrnetConfig,
    stem: [ConvBn; 2],
    layer1: Vec<Block>,
    transitions: Vec<Transition>,
    stages: Vec<Vec<HrModule>>,
}

impl Hrnet {
    pub fn new(gpu: &Gpu, config: &HrnetConfig, rng: &mut InitRng) -> Result<Self> {
        if config
            .stages
            .iter()
            .enumerate()
            .any(|(s, st)| st.widths.len() != s + 2 || st.modules == 0)
        {
            return shape_err(
                "hrnet",
                format!("stage k must have k + 1 branches and at least one module: {config:?}"),
            );
        }
        let sw = config.stem_width;
        let stem = [
            ConvBn::new(gpu, [3, sw], 3, 2, rng)?,
            ConvBn::new(gpu, [sw, sw], 3, 2, rng)?,
        ];
        let planes = config.layer1_planes;
        let layer1 = (0..config.layer1_blocks)
            .map(|k| Block::bottleneck(gpu, if k == 0 { sw } else { planes * 4 }, planes, rng))
            .collect::<Result<Vec<_>>>()?;
        let mut before = vec![planes * 4];
        let (mut transitions, mut stages) = (Vec::new(), Vec::new());
        for (s, stage) in config.stages.iter().enumerate() {
            transitions.push(Transition::new(gpu, &before, &stage.widths, rng)?);
            let last_stage = s + 1 == config.stages.len();
            let modules = (0..stage.modules)
                .map(|m| {
                    let outputs = if last_stage && m + 1 == stage.modules {
                        1
                    } else {
                        stage.widths.len()
                    };
                    HrModule::new(gpu, &stage.widths, stage.blocks, outputs, rng)
                })
                .collect::<Result<Vec<_>>>()?;
            stages.push(modules);
            before = stage.widths.clone();
        }
        Ok(Hrnet {
            config: config.clone(),
            stem,
            layer1,
            transitions,
            stages,
        })
    }

    /// [N, 3, H, W] image -> [N, out_channels, H / 4, W / 4] (H, W multiples of 32 for all branches).
    pub fn forward(&self, image: &Var, training: bool) -> Result<Var> {
        let mut x = image.clone();
        for cb in &self.stem {
            x = cb.forward(&x, training)?.relu()?;
        }
        for b in &self.layer1 {
            x = b.forward(&x, training)?;
        }
        let mut xs = vec![x];
        for (t, modules) in self.transitions.iter().zip(&self.stages) {
            xs = t.forward(&xs, training)?;
            for m in modules {
                xs = m.forward(&xs, training)?;
            }
        }
        Ok(xs.swap_remove(0))
    }
}

impl Module for Hrnet {
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
        for (i, cb) in self.stem.iter().enumerate() {
            cb.conv.visit(&join(prefix, &format!("conv{}", i + 1)), f);
            cb.bn.visit(&join(prefix, &format!("bn{}", i + 1)), f);
        }
        for (k, b) in self.layer1.iter().enumerate() {
            b.visit(&join(prefix, &format!("layer1.{k}")), f);
        }
        for (s, (t, modules)) in self.transitions.iter().zip(&self.stages).enumerate() {
            t.visit(&join(prefix, &format!("transition{}", s + 1)), f);
            for (m, module) in modules.iter().enumerate() {
                module.visit(&join(prefix, &format!("stage{}.{m}", s + 2)), f);
            }
        }
    }
}
