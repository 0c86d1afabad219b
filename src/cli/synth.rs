//! `rope-gpu synth`: render a synthetic BOP dataset of one object.

#[derive(clap::Args)]
pub struct SynthArgs {
    /// A built-in object (elbow, mug, vase) or a mesh file (.ply or .obj, millimetres).
    #[arg(long)]
    pub object: String,
    /// Output folder (the dataset root).
    #[arg(long)]
    pub out: std::path::PathBuf,
    /// Training images.
    #[arg(long, default_value_t = 100)]
    pub train: usize,
    /// Test images.
    #[arg(long, default_value_t = 20)]
    pub test: usize,
    /// Put 1-3 random occluders in front of the object in the test images (visible 30-80%).
    #[arg(long)]
    pub occluded: bool,
    /// Fraction of the training images (0-1) given occluders the same way, as
    /// real training scenes have clutter.
    #[arg(long, default_value_t = 0.0)]
    pub occluded_train: f64,
    /// black, procedural, or a folder of png / jpg images.
    #[arg(long, default_value = "black")]
    pub background: String,
    /// BOP object id of the object.
    #[arg(long, default_value_t = 1)]
    pub obj_id: u32,
    /// Random seed (same seed, same dataset).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

pub fn run(args: SynthArgs) -> Result<(), Box<dyn std::error::Error>> {
    use rope_gpu::data::{bop::ModelInfo, builtin, mesh::Mesh, synth};
    let (mesh, info) = match builtin::builtin(&args.object) {
        Some(b) => (b.mesh, b.info),
        None if std::path::Path::new(&args.object).is_file() => {
            let mesh = Mesh::load(std::path::Path::new(&args.object))?;
            let info = ModelInfo::from_mesh(&mesh);
            (mesh, info)
        }
        None => {
            return Err(format!(
                "--object {}: neither a built-in object ({}) nor a mesh file",
                args.object,
                builtin::BUILTIN_NAMES.join(", ")
            )
            .into())
        }
    };
    let background = match args.background.as_str() {
        "black" => synth::Background::Black,
        "procedural" => synth::Background::Procedural,
        dir => synth::Background::Folder(dir.into()),
    };
    let cfg = synth::SynthConfig {
        train: args.train,
        test: args.test,
        occluded_test: args.occluded,
        occluded_train: args.occluded_train,
        background,
        seed: args.seed,
        ..synth::SynthConfig::default()
    };
    let gpu = rope_gpu::Gpu::shared()?;
    let object = synth::SynthObject {
        obj_id: args.obj_id,
        mesh: &mesh,
        info: &info,
    };
    synth::synthesize(&gpu, &object, &args.out, &cfg)?;
    println!(
        "wrote {} train and {} test images to {}",
        args.train,
        args.test,
        args.out.display()
    );
    Ok(())
}
