//! The WGSL sources, one file per kernel family under `shaders/`.

/// A WGSL module compiled into the binary.
pub struct Shader {
    pub name: &'static str,
    pub source: &'static str,
    /// Uses subgroup builtins: only for adapters with a fixed subgroup size.
    pub subgroups: bool,
}

macro_rules! shaders {
    ($($id:ident = $file:literal $(, $sg:literal)?;)*) => {
        $(pub static $id: Shader = Shader {
            name: $file,
            source: include_str!(concat!("../shaders/", $file, ".wgsl")),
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
    CONV2D = "conv2d";
    CONV2D_SUBGROUP = "conv2d_subgroup", true;
    RESIZE = "resize";
    BATCH_NORM = "batch_norm";
    RENDER = "render";
    ROI_ALIGN = "roi_align";
    BICUBIC = "bicubic";
}
