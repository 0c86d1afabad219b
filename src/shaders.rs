//! The WGSL sources, one file per kernel family under `shaders/`.

/// A WGSL module compiled into the binary.
pub struct Shader {
    pub name: &'static str,
    /// The shared file prepended to this one, if any.
    pub prelude: Option<&'static str>,
    pub source: &'static str,
    /// Uses subgroup builtins: only for adapters with a fixed subgroup size.
    pub subgroups: bool,
}

macro_rules! optional {
    () => {
        None
    };
    ($x:literal) => {
        Some($x)
    };
}

// `after "prelude"` prepends shaders/prelude.wgsl (WGSL has no includes).
macro_rules! shaders {
    ($($id:ident = $file:literal $(after $prelude:literal)? $(, $sg:literal)?;)*) => {
        $(pub static $id: Shader = Shader {
            name: $file,
            prelude: optional!($($prelude)?),
            source: concat!(
                $(include_str!(concat!("../shaders/", $prelude, ".wgsl")),)?
                include_str!(concat!("../shaders/", $file, ".wgsl"))
            ),
            subgroups: false $(|| $sg)?,
        };)*
        /// Every shader, for validation.
        pub static ALL: &[&Shader] = &[$(&$id),*];
    };
}

shaders! {
    FILL = "fill";
    ELEMENTWISE = "elementwise";
    REDUCE = "reduce";
    CHANNELS = "channels";
    MATMUL = "matmul";
    MATMUL_SUBGROUP = "matmul_subgroup", true;
    CONV2D = "conv2d";
    CONV2D_SUBGROUP = "conv2d_subgroup", true;
    CONV3X3_ROWS = "conv3x3_rows", true;
    RESIZE = "resize";
    BATCH_NORM = "batch_norm";
    RENDER = "render";
    ROI_ALIGN = "roi_align";
    BICUBIC = "bicubic";
    SOFTMAX = "softmax" after "map_softmax";
    JSD = "jsd" after "map_softmax";
    SOFT_ARGMAX = "soft_argmax" after "map_softmax";
    OPTIM = "optim";
    DET_LOSS = "det_loss";
}
