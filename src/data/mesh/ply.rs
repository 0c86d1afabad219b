//! PLY reader (ascii and binary_little_endian) and binary writer.
//!
//! Any element and property is accepted and skipped unless it is one the mesh
//! keeps: vertex x y z, nx ny nz, red green blue (alpha), texture_u texture_v
//! (or u v, s t), face vertex_indices / vertex_index and per-face texcoord.

use std::io::Write;
use std::path::Path;

use super::Mesh;
use crate::data::error::{DataError, Result};
use crate::data::files::write_atomic;

/// Parses PLY bytes; `path` names the file in errors and anchors the texture.
pub fn parse_ply(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let mut mesh = parse(bytes).map_err(|problem| DataError::invalid(path, problem))?;
    if let (Some(name), Some(dir)) = (mesh.texture.take(), path.parent()) {
        mesh.texture = Some(dir.join(name));
    }
    mesh.validate(path)?;
    Ok(mesh)
}

/// Writes a mesh as binary little-endian PLY (texture named by file name only).
pub fn write_ply(path: &Path, mesh: &Mesh) -> Result<()> {
    mesh.validate(path)?;
    write_atomic(path, |out| {
        writeln!(out, "ply\nformat binary_little_endian 1.0")?;
        if let Some(name) = mesh.texture.as_ref().and_then(|t| t.file_name()) {
            writeln!(out, "comment TextureFile {}", name.to_string_lossy())?;
        }
        writeln!(out, "element vertex {}", mesh.positions.len())?;
        writeln!(out, "property float x\nproperty float y\nproperty float z")?;
        if mesh.normals.is_some() {
            writeln!(
                out,
                "property float nx\nproperty float ny\nproperty float nz"
            )?;
        }
        if mesh.colors.is_some() {
            writeln!(
                out,
                "property uchar red\nproperty uchar green\nproperty uchar blue"
            )?;
        }
        if mesh.uvs.is_some() {
            writeln!(out, "property float texture_u\nproperty float texture_v")?;
        }
        writeln!(out, "element face {}", mesh.faces.len())?;
        writeln!(out, "property list uchar int vertex_indices\nend_header")?;
        for v in 0..mesh.positions.len() {
            let floats = mesh.positions[v].iter();
            let normals = mesh.normals.iter().flat_map(|n| n[v].iter());
            for x in floats.chain(normals) {
                out.write_all(&x.to_le_bytes())?;
            }
            if let Some(colors) = &mesh.colors {
                out.write_all(&colors[v])?;
            }
            for x in mesh.uvs.iter().flat_map(|uv| uv[v].iter()) {
                out.write_all(&x.to_le_bytes())?;
            }
        }
        for face in &mesh.faces {
            out.write_all(&[3])?;
            for &i in face {
                out.write_all(&(i as i32).to_le_bytes())?;
            }
        }
        Ok(())
    })
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Result<Self, String> {
        Ok(match name {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return Err(format!("unknown PLY property type '{name}'")),
        })
    }

    fn is_float(self) -> bool {
        matches!(self, Self::F32 | Self::F64)
    }
}

#[derive(Debug)]
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
struct Property {
    name: String,
    kind: Kind,
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

struct Header {
    binary: bool,
    elements: Vec<Element>,
    texture: Option<String>,
    body: usize,
}

fn parse_header(bytes: &[u8]) -> Result<Header, String> {
    let mut header = Header {
        binary: false,
        elements: Vec::new(),
        texture: None,
        body: 0,
    };
    let mut format_seen = false;
    let mut offset = 0;
    for (n, raw) in bytes.split(|&b| b == b'\n').enumerate() {
        offset += raw.len() + 1;
        let line = String::from_utf8_lossy(raw);
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["ply"] if n == 0 => {}
            _ if n == 0 => return Err("not a PLY file (no 'ply' magic)".into()),
            ["format", format, _] => {
                header.binary = match *format {
                    "ascii" => false,
                    "binary_little_endian" => true,
                    other => return Err(format!("unsupported PLY format '{other}'")),
                };
                format_seen = true;
            }
            ["comment", "TextureFile", name, ..] => header.texture = Some(name.to_string()),
            ["comment", ..] | ["obj_info", ..] | [] => {}
            ["element", name, count] => {
                let count = count
                    .parse()
                    .map_err(|_| format!("bad count '{count}' of element '{name}'"))?;
                header.elements.push(Element {
                    name: name.to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            ["property", rest @ ..] => {
                let element = header
                    .elements
                    .last_mut()
                    .ok_or("PLY property before any element")?;
                let (kind, name) = match rest {
                    ["list", count, item, name] => {
                        let count = Scalar::parse(count)?;
                        if count.is_float() {
                            return Err(format!("list '{name}' has a float count type"));
                        }
                        (
                            Kind::List {
                                count,
                                item: Scalar::parse(item)?,
                            },
                            name,
                        )
                    }
                    [ty, name] => (Kind::Scalar(Scalar::parse(ty)?), name),
                    _ => return Err(format!("malformed PLY header line '{line}'")),
                };
                element.properties.push(Property {
                    name: name.to_string(),
                    kind,
                });
            }
            ["end_header"] => {
                if !format_seen {
                    return Err("PLY header has no format line".into());
                }
                if let Some(e) = header.elements.iter().find(|e| e.properties.is_empty()) {
                    return Err(format!("element '{}' has no properties", e.name));
                }
                header.body = offset.min(bytes.len());
                return Ok(header);
            }
            _ => return Err(format!("malformed PLY header line '{line}'")),
        }
    }
    Err("PLY header has no end_header".into())
}

/// Reads the values of the body one at a time, whatever the encoding.
trait Values {
    fn next(&mut self, ty: Scalar) -> Result<f64, String>;
}

struct Ascii<'a> {
    rest: &'a [u8],
}

impl Values for Ascii<'_> {
    fn next(&mut self, _ty: Scalar) -> Result<f64, String> {
        let start = self.rest.iter().position(|b| !b.is_ascii_whitespace());
        let rest = &self.rest[start.ok_or("PLY data ends early")?..];
        let end = rest
            .iter()
            .position(u8::is_ascii_whitespace)
            .unwrap_or(rest.len());
        let (token, rest) = rest.split_at(end);
        self.rest = rest;
        std::str::from_utf8(token)
            .ok()
            .and_then(|t| t.parse::<f64>().ok())
            .ok_or_else(|| format!("bad number '{}'", String::from_utf8_lossy(token)))
    }
}

struct Binary<'a> {
    rest: &'a [u8],
}

impl Values for Binary<'_> {
    fn next(&mut self, ty: Scalar) -> Result<f64, String> {
        let size = match ty {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        };
        if self.rest.len() < size {
            return Err("PLY data ends early".into());
        }
        let (b, rest) = self.rest.split_at(size);
        self.rest = rest;
        Ok(match ty {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(b.try_into().expect("8 bytes")),
        })
    }
}

/// Where a vertex property goes in the mesh.
#[derive(Clone, Copy)]
enum Slot {
    Position(usize),
    Normal(usize),
    Color(usize),
    Uv(usize),
    Skip,
}

fn vertex_slot(name: &str) -> Slot {
    match name {
        "x" => Slot::Position(0),
        "y" => Slot::Position(1),
        "z" => Slot::Position(2),
        "nx" => Slot::Normal(0),
        "ny" => Slot::Normal(1),
        "nz" => Slot::Normal(2),
        "red" | "r" => Slot::Color(0),
        "green" | "g" => Slot::Color(1),
        "blue" | "b" => Slot::Color(2),
        "texture_u" | "u" | "s" => Slot::Uv(0),
        "texture_v" | "v" | "t" => Slot::Uv(1),
        _ => Slot::Skip,
    }
}

fn parse(bytes: &[u8]) -> Result<Mesh, String> {
    let header = parse_header(bytes)?;
    let body = &bytes[header.body..];
    let mut values: Box<dyn Values> = if header.binary {
        Box::new(Binary { rest: body })
    } else {
        Box::new(Ascii { rest: body })
    };
    // No allocation may trust a count from the header more than the bytes left.
    let cap = |count: usize| count.min(body.len());
    let mut mesh = Mesh {
        texture: header.texture.clone().map(Into::into),
        ..Mesh::default()
    };
    let mut face_uvs: Vec<[f32; 2]> = Vec::new();
    for element in &header.elements {
        match element.name.as_str() {
            "vertex" => read_vertices(element, values.as_mut(), &mut mesh, cap(element.count))?,
            "face" => read_faces(element, values.as_mut(), &mut mesh, &mut face_uvs)?,
            _ => skip(element, values.as_mut())?,
        }
    }
    if !face_uvs.is_empty() {
        unindex_face_uvs(&mut mesh, face_uvs)?;
    }
    Ok(mesh)
}

fn read_vertices(
    e: &Element,
    values: &mut dyn Values,
    mesh: &mut Mesh,
    cap: usize,
) -> Result<(), String> {
    let slots: Vec<Slot> = e.properties.iter().map(|p| vertex_slot(&p.name)).collect();
    let has = |f: fn(Slot) -> bool| slots.iter().filter(|&&s| f(s)).count();
    if has(|s| matches!(s, Slot::Position(_))) != 3 {
        return Err("vertex element lacks x, y or z".into());
    }
    let normals = has(|s| matches!(s, Slot::Normal(_))) == 3;
    let colors = has(|s| matches!(s, Slot::Color(_))) == 3;
    let uvs = has(|s| matches!(s, Slot::Uv(_))) == 2;
    mesh.positions.reserve(cap);
    let (mut ns, mut cs, mut ts) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..e.count {
        let (mut p, mut n, mut c, mut t) = ([0f32; 3], [0f32; 3], [0u8; 3], [0f32; 2]);
        for (prop, &slot) in e.properties.iter().zip(&slots) {
            let Kind::Scalar(ty) = prop.kind else {
                skip_value(&prop.kind, values)?;
                continue;
            };
            let x = values.next(ty)?;
            match slot {
                Slot::Position(a) => p[a] = x as f32,
                Slot::Normal(a) => n[a] = x as f32,
                Slot::Color(a) => c[a] = to_u8(x, ty),
                Slot::Uv(a) => t[a] = x as f32,
                Slot::Skip => {}
            }
        }
        mesh.positions.push(p);
        ns.push(n);
        cs.push(c);
        ts.push(t);
    }
    mesh.normals = normals.then_some(ns);
    mesh.colors = colors.then_some(cs);
    mesh.uvs = uvs.then_some(ts);
    Ok(())
}

fn to_u8(x: f64, ty: Scalar) -> u8 {
    let x = if ty.is_float() { x * 255.0 } else { x };
    x.round().clamp(0.0, 255.0) as u8
}

fn read_faces(
    e: &Element,
    values: &mut dyn Values,
    mesh: &mut Mesh,
    face_uvs: &mut Vec<[f32; 2]>,
) -> Result<(), String> {
    let is_indices = |p: &Property| matches!(p.name.as_str(), "vertex_indices" | "vertex_index");
    if !e
        .properties
        .iter()
        .any(|p| is_indices(p) && matches!(p.kind, Kind::List { .. }))
    {
        return Err("face element has no vertex_indices list".into());
    }
    let mut corners = Vec::new();
    let mut uvs = Vec::new();
    for f in 0..e.count {
        for prop in &e.properties {
            let target = match prop.name.as_str() {
                _ if is_indices(prop) => &mut corners,
                "texcoord" => &mut uvs,
                _ => {
                    skip_value(&prop.kind, values)?;
                    continue;
                }
            };
            let Kind::List { count, item } = prop.kind else {
                skip_value(&prop.kind, values)?;
                continue;
            };
            target.clear();
            for _ in 0..list_len(values, count)? {
                target.push(values.next(item)?);
            }
        }
        if corners.len() < 3 {
            return Err(format!(
                "face {f} has {} vertices (need 3 or more)",
                corners.len()
            ));
        }
        let index = |x: f64| {
            (x >= 0.0 && x.fract() == 0.0 && x <= u32::MAX as f64)
                .then_some(x as u32)
                .ok_or_else(|| format!("face {f} has a bad vertex index {x}"))
        };
        let has_uvs = uvs.len() == 2 * corners.len();
        for k in 1..corners.len() - 1 {
            let tri = [0, k, k + 1];
            mesh.faces.push([
                index(corners[tri[0]])?,
                index(corners[tri[1]])?,
                index(corners[tri[2]])?,
            ]);
            if has_uvs {
                face_uvs.extend(tri.map(|c| [uvs[2 * c] as f32, uvs[2 * c + 1] as f32]));
            }
        }
    }
    Ok(())
}

fn list_len(values: &mut dyn Values, count: Scalar) -> Result<usize, String> {
    let n = values.next(count)?;
    if n < 0.0 || n.fract() != 0.0 {
        return Err(format!("bad list length {n}"));
    }
    Ok(n as usize)
}

fn skip_value(kind: &Kind, values: &mut dyn Values) -> Result<(), String> {
    match *kind {
        Kind::Scalar(ty) => values.next(ty).map(drop),
        Kind::List { count, item } => {
            for _ in 0..list_len(values, count)? {
                values.next(item)?;
            }
            Ok(())
        }
    }
}

fn skip(e: &Element, values: &mut dyn Values) -> Result<(), String> {
    for _ in 0..e.count {
        for prop in &e.properties {
            skip_value(&prop.kind, values)?;
        }
    }
    Ok(())
}

/// Per-face texture coordinates (MeshLab's `texcoord`) become per-vertex ones
/// by giving every face corner its own vertex.
fn unindex_face_uvs(mesh: &mut Mesh, face_uvs: Vec<[f32; 2]>) -> Result<(), String> {
    if face_uvs.len() != 3 * mesh.faces.len() {
        return Err("texcoord present on only some faces".into());
    }
    let n = mesh.positions.len();
    let corners: Vec<usize> = mesh.faces.iter().flatten().map(|&v| v as usize).collect();
    if let Some(v) = corners.iter().find(|&&v| v >= n) {
        return Err(format!(
            "a face uses vertex {v} but there are only {n} vertices"
        ));
    }
    let pick = |attr: &Vec<[f32; 3]>| corners.iter().map(|&v| attr[v]).collect();
    mesh.normals = mesh.normals.as_ref().map(pick);
    mesh.colors = mesh
        .colors
        .as_ref()
        .map(|c| corners.iter().map(|&v| c[v]).collect());
    mesh.positions = pick(&mesh.positions);
    mesh.uvs = Some(face_uvs);
    mesh.faces = (0..mesh.faces.len() as u32)
        .map(|f| [3 * f, 3 * f + 1, 3 * f + 2])
        .collect();
    Ok(())
}
