//! Compute pipelines, cached by (shader, entry point, override constants).
//!
//! Each shader module is parsed once by naga to learn which bindings every entry
//! point uses, so ops can pass all of a family's buffers and the recorder binds
//! only those the entry point's (automatic) layout expects.

use std::collections::HashMap;
use std::sync::Arc;

use crate::error::{Error, Result};
use crate::shaders::Shader;

/// Override constants of a pipeline, by WGSL name.
pub type Constants = &'static [(&'static str, f64)];

/// One cached pipeline and the binding numbers its entry point reads or writes.
pub struct Pipeline {
    pub pipeline: wgpu::ComputePipeline,
    pub layout: wgpu::BindGroupLayout,
    pub used_bindings: Vec<u32>,
}

struct Module {
    module: wgpu::ShaderModule,
    /// entry point name -> used binding numbers of group 0
    bindings: HashMap<String, Vec<u32>>,
}

/// (shader, entry point, override constants by name and bit pattern)
type PipelineKey = (&'static str, &'static str, Vec<(&'static str, u64)>);

#[derive(Default)]
pub struct PipelineCache {
    modules: HashMap<&'static str, Module>,
    pipelines: HashMap<PipelineKey, Arc<Pipeline>>,
}

/// Parses and validates a shader with naga; returns the bindings used per entry point.
pub fn reflect(shader: &Shader) -> Result<HashMap<String, Vec<u32>>> {
    let err = |msg: String| Error::Shader {
        shader: shader.name,
        msg,
    };
    let module = naga::front::wgsl::parse_str(shader.source)
        .map_err(|e| err(e.emit_to_string(shader.source)))?;
    let info = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .map_err(|e| err(e.emit_to_string(shader.source)))?;
    let mut out = HashMap::new();
    for (index, entry) in module.entry_points.iter().enumerate() {
        let uses = info.get_entry_point(index);
        let mut used: Vec<u32> = module
            .global_variables
            .iter()
            .filter(|(handle, _)| !uses[*handle].is_empty())
            .filter_map(|(_, var)| var.binding.as_ref().map(|b| b.binding))
            .collect();
        used.sort_unstable();
        out.insert(entry.name.clone(), used);
    }
    Ok(out)
}

impl PipelineCache {
    pub fn get(
        &mut self,
        device: &wgpu::Device,
        shader: &'static Shader,
        entry: &'static str,
        constants: Constants,
    ) -> Result<Arc<Pipeline>> {
        let key = (
            shader.name,
            entry,
            constants.iter().map(|(n, v)| (*n, v.to_bits())).collect(),
        );
        if let Some(p) = self.pipelines.get(&key) {
            return Ok(p.clone());
        }
        if !self.modules.contains_key(shader.name) {
            let bindings = reflect(shader)?;
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(shader.name),
                source: wgpu::ShaderSource::Wgsl(shader.source.into()),
            });
            self.modules
                .insert(shader.name, Module { module, bindings });
        }
        let module = &self.modules[shader.name];
        let used_bindings = module
            .bindings
            .get(entry)
            .cloned()
            .ok_or_else(|| Error::Shader {
                shader: shader.name,
                msg: format!("no entry point '{entry}'"),
            })?;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: None,
            module: &module.module,
            entry_point: Some(entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants,
                zero_initialize_workgroup_memory: false,
            },
            cache: None,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Shader {
                shader: shader.name,
                msg: format!("entry point '{entry}': {e}"),
            });
        }
        let layout = pipeline.get_bind_group_layout(0);
        let p = Arc::new(Pipeline {
            pipeline,
            layout,
            used_bindings,
        });
        self.pipelines.insert(key, p.clone());
        Ok(p)
    }
}
