//! The synthetic renderer: meshes rasterised by the wgpu render pipeline (depth
//! buffer, vertex colours, ambient + Lambert light) with BOP's camera model,
//! returning the colour image and, per pixel, which instance is visible.

use image::{GrayImage, RgbImage};

use crate::data::camera::{Mat3, Pose};
use crate::data::mesh::Mesh;
use crate::error::{Error, Result};
use crate::gpu::Gpu;
use crate::shaders;

const COLOR: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const IDS: wgpu::TextureFormat = wgpu::TextureFormat::R8Uint;
const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// position, normal, colour, texture coordinate
const VERTEX_FLOATS: usize = 11;

/// A mesh uploaded for rendering.
pub struct GpuMesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
    /// The mesh's texture; a 1x1 white one when it has none.
    texture: wgpu::TextureView,
    textured: bool,
}

impl GpuMesh {
    /// Uploads positions, normals (computed when the mesh has none), vertex
    /// colours (mid grey when it has none) and the texture the mesh names.
    pub fn new(gpu: &Gpu, mesh: &Mesh) -> Result<GpuMesh> {
        let mut mesh = mesh.clone();
        if mesh.normals.is_none() {
            mesh.compute_normals();
        }
        let normals = mesh.normals.as_deref().unwrap_or_default();
        let mut data = Vec::with_capacity(mesh.positions.len() * VERTEX_FLOATS);
        for (i, p) in mesh.positions.iter().enumerate() {
            let color = mesh.colors.as_ref().map_or([128; 3], |c| c[i]);
            data.extend_from_slice(p);
            data.extend_from_slice(&normals.get(i).copied().unwrap_or([0.0, 0.0, 1.0]));
            data.extend(color.map(|c| c as f32 / 255.0));
            data.extend_from_slice(&mesh.uvs.as_ref().map_or([0.0; 2], |uv| uv[i]));
        }
        let image = match (&mesh.texture, &mesh.uvs) {
            (Some(path), Some(_)) => Some(
                image::open(path)
                    .map_err(|e| Error::File {
                        path: path.clone(),
                        msg: format!("texture: {e}"),
                    })?
                    .to_rgba8(),
            ),
            _ => None,
        };
        let textured = image.is_some();
        let image =
            image.unwrap_or_else(|| image::RgbaImage::from_pixel(1, 1, image::Rgba([255; 4])));
        let indices: Vec<u32> = mesh.faces.iter().flatten().copied().collect();
        let init = |contents: &[u8], usage| {
            wgpu::util::DeviceExt::create_buffer_init(
                gpu.device(),
                &wgpu::util::BufferInitDescriptor {
                    label: Some("mesh"),
                    contents,
                    usage,
                },
            )
        };
        let texture = wgpu::util::DeviceExt::create_texture_with_data(
            gpu.device(),
            gpu.queue(),
            &wgpu::TextureDescriptor {
                label: Some("mesh texture"),
                size: wgpu::Extent3d {
                    width: image.width(),
                    height: image.height(),
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba8Unorm,
                usage: wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            image.as_raw(),
        );
        Ok(GpuMesh {
            vertices: init(bytemuck::cast_slice(&data), wgpu::BufferUsages::VERTEX),
            indices: init(bytemuck::cast_slice(&indices), wgpu::BufferUsages::INDEX),
            index_count: indices.len() as u32,
            texture: texture.create_view(&Default::default()),
            textured,
        })
    }
}

/// One mesh placed in the scene; `id` (1..=255) marks its pixels in `Rendering::ids`.
pub struct Instance<'a> {
    pub mesh: &'a GpuMesh,
    pub pose: Pose,
    pub id: u8,
}

/// The camera and image.
#[derive(Clone, Copy, Debug)]
pub struct View {
    pub k: Mat3,
    pub width: u32,
    pub height: u32,
    /// Depth range in mm.
    pub near: f32,
    pub far: f32,
}

/// Directional light in the camera frame (towards the light), ambient share,
/// and a Blinn-Phong highlight (`specular` 0 for none).
#[derive(Clone, Copy, Debug)]
pub struct Light {
    pub direction: [f32; 3],
    pub ambient: f32,
    pub specular: f32,
    pub shininess: f32,
}

/// A rendered image: colour (black where nothing is) and the visible instance id per pixel.
pub struct Rendering {
    pub rgb: RgbImage,
    pub ids: GrayImage,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct InstanceUniform {
    rotation: [[f32; 4]; 3],
    intrinsics: [f32; 4],
    viewport: [f32; 4],
    light: [f32; 4],
    skew: f32,
    id: u32,
    textured: u32,
    specular: f32,
    shininess: f32,
    _pad: [u32; 3],
}

/// The render pipeline, made once.
pub struct Renderer {
    gpu: Gpu,
    pipeline: wgpu::RenderPipeline,
    sampler: wgpu::Sampler,
}

impl Renderer {
    pub fn new(gpu: &Gpu) -> Result<Renderer> {
        let device = gpu.device();
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(shaders::RENDER.name),
            source: wgpu::ShaderSource::Wgsl(shaders::RENDER.source.into()),
        });
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x3, 3 => Float32x2];
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("render"),
            layout: None,
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: (VERTEX_FLOATS * 4) as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &attributes,
                })],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs"),
                compilation_options: Default::default(),
                targets: &[Some(COLOR.into()), Some(IDS.into())],
            }),
            multiview_mask: None,
            cache: None,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Shader {
                shader: shaders::RENDER.name,
                msg: e.to_string(),
            });
        }
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            ..Default::default()
        });
        Ok(Renderer {
            gpu: gpu.clone(),
            pipeline,
            sampler,
        })
    }

    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }

    /// Renders the instances (nearest surface wins) into a view.
    pub fn render(&self, view: &View, light: &Light, instances: &[Instance]) -> Result<Rendering> {
        let device = self.gpu.device();
        let (w, h) = (view.width, view.height);
        let limit = device.limits().max_texture_dimension_2d;
        if w == 0 || h == 0 || w > limit || h > limit || !(0.0 < view.near && view.near < view.far)
        {
            return Err(Error::Shape {
                op: "render",
                msg: format!("image {w}x{h}, depth range {}..{}", view.near, view.far),
            });
        }
        let target = |format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: None,
                size: wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let copyable = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
        let (color, ids, depth) = (
            target(COLOR, copyable),
            target(IDS, copyable),
            target(DEPTH, wgpu::TextureUsages::RENDER_ATTACHMENT),
        );
        let groups: Vec<wgpu::BindGroup> = instances
            .iter()
            .map(|i| self.bind_instance(view, light, i))
            .collect();
        let mut encoder = device.create_command_encoder(&Default::default());
        {
            let (cv, iv, dv) = (
                color.create_view(&Default::default()),
                ids.create_view(&Default::default()),
                depth.create_view(&Default::default()),
            );
            let clear = |view| {
                Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                        store: wgpu::StoreOp::Store,
                    },
                })
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("render"),
                color_attachments: &[clear(&cv), clear(&iv)],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &dv,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.pipeline);
            for (inst, group) in instances.iter().zip(&groups) {
                pass.set_bind_group(0, group, &[]);
                pass.set_vertex_buffer(0, inst.mesh.vertices.slice(..));
                pass.set_index_buffer(inst.mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..inst.mesh.index_count, 0, 0..1);
            }
        }
        let rgba = self.read_texture(encoder, &color, 4, w, h)?;
        let rgb = rgba
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        let encoder = device.create_command_encoder(&Default::default());
        let id_bytes = self.read_texture(encoder, &ids, 1, w, h)?;
        Ok(Rendering {
            rgb: RgbImage::from_raw(w, h, rgb).expect("w x h x 3 bytes"),
            ids: GrayImage::from_raw(w, h, id_bytes).expect("w x h bytes"),
        })
    }

    fn bind_instance(&self, view: &View, light: &Light, inst: &Instance) -> wgpu::BindGroup {
        let (r, t) = (inst.pose.rotation, inst.pose.translation);
        let row = |i: usize| {
            [
                r[(i, 0)] as f32,
                r[(i, 1)] as f32,
                r[(i, 2)] as f32,
                t[i] as f32,
            ]
        };
        let k = view.k;
        let [lx, ly, lz] = light.direction;
        let norm = (lx * lx + ly * ly + lz * lz).sqrt().max(1e-12);
        let uniform = InstanceUniform {
            rotation: [row(0), row(1), row(2)],
            intrinsics: [k[0][0], k[1][1], k[0][2], k[1][2]].map(|v| v as f32),
            viewport: [view.width as f32, view.height as f32, view.near, view.far],
            light: [lx / norm, ly / norm, lz / norm, light.ambient],
            skew: k[0][1] as f32,
            id: inst.id as u32,
            textured: inst.mesh.textured as u32,
            specular: light.specular,
            shininess: light.shininess.max(1.0),
            _pad: [0; 3],
        };
        let device = self.gpu.device();
        let buffer = wgpu::util::DeviceExt::create_buffer_init(
            device,
            &wgpu::util::BufferInitDescriptor {
                label: Some("instance"),
                contents: bytemuck::bytes_of(&uniform),
                usage: wgpu::BufferUsages::UNIFORM,
            },
        );
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &self.pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&inst.mesh.texture),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&self.sampler),
                },
            ],
        })
    }

    /// Copies a texture of `texel` bytes per pixel to the host (rows unpadded).
    fn read_texture(
        &self,
        mut encoder: wgpu::CommandEncoder,
        texture: &wgpu::Texture,
        texel: u32,
        w: u32,
        h: u32,
    ) -> Result<Vec<u8>> {
        let device = self.gpu.device();
        let row = (w * texel).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("render readback"),
            size: (row * h) as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.copy_texture_to_buffer(
            texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &staging,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        let index = self.gpu.queue().submit([encoder.finish()]);
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(index),
                timeout: None,
            })
            .map_err(|e| Error::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| Error::Readback(e.to_string()))?
            .map_err(|e| Error::Readback(e.to_string()))?;
        let data = slice
            .get_mapped_range()
            .map_err(|e| Error::Readback(e.to_string()))?;
        let bytes = data
            .chunks(row as usize)
            .flat_map(|r| &r[..(w * texel) as usize])
            .copied()
            .collect();
        Ok(bytes)
    }
}
