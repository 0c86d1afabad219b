//! The engine's error type: every failure names the op, the shapes or the file involved.

/// Errors of the GPU runtime, tensors, ops and autograd.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(
        "no usable GPU adapter: {0}\n\
         rope-gpu needs a Vulkan device. Install your GPU's Vulkan driver, or on a CPU-only \
         machine the Mesa lavapipe driver (Debian/Ubuntu: `apt-get install mesa-vulkan-drivers`)."
    )]
    NoAdapter(String),
    /// The shared device failed to open earlier; the message says why.
    #[error("{0}")]
    Unavailable(String),
    #[error("GPU device request failed on adapter '{adapter}': {reason}")]
    Device { adapter: String, reason: String },
    #[error("{op}: {msg}")]
    Shape { op: &'static str, msg: String },
    #[error("{op}: tensor of {bytes} bytes exceeds the adapter's storage binding limit of {limit} bytes")]
    TooLarge {
        op: &'static str,
        bytes: u64,
        limit: u64,
    },
    #[error("shader {shader}: {msg}")]
    Shader { shader: &'static str, msg: String },
    #[error("GPU readback failed: {0}")]
    Readback(String),
    #[error("autograd: {0}")]
    Autograd(String),
    #[error("{path}: {msg}")]
    File {
        path: std::path::PathBuf,
        msg: String,
    },
    #[error(transparent)]
    Data(Box<crate::data::error::DataError>),
    /// Training cannot go on (a non-finite loss, no data); the message says where and why.
    #[error("training stopped: {0}")]
    Training(String),
}

impl From<crate::data::error::DataError> for Error {
    fn from(e: crate::data::error::DataError) -> Self {
        match e {
            crate::data::error::DataError::Gpu(inner) => inner,
            other => Error::Data(Box::new(other)),
        }
    }
}

/// Result alias of the engine.
pub type Result<T> = std::result::Result<T, Error>;

/// Shape error helper: `shape_err("conv2d", format!(...))`.
pub(crate) fn shape_err<T>(op: &'static str, msg: impl Into<String>) -> Result<T> {
    Err(Error::Shape {
        op,
        msg: msg.into(),
    })
}
