use super::{assert_names, fixture, scratch};
use crate::data::mesh::{write_ply, Mesh};

#[test]
fn ascii_and_binary_ply_read_identically_and_exactly() {
    let ascii = Mesh::load(&fixture("ply/cube_ascii.ply")).unwrap();
    let binary = Mesh::load(&fixture("ply/cube_binary.ply")).unwrap();
    assert_eq!(ascii, binary);
    assert_eq!(ascii.positions.len(), 8);
    assert_eq!(ascii.positions[7], [5.0, 10.0, 15.0]);
    assert_eq!(ascii.colors.as_ref().unwrap()[3], [90, 195, 231]);
    assert_eq!(ascii.uvs.as_ref().unwrap()[3], [1.0, 0.5]);
    assert!((ascii.normals.as_ref().unwrap()[0][0] + 0.57735).abs() < 1e-6);
    // Six quads, fan-triangulated in order.
    assert_eq!(ascii.faces.len(), 12);
    assert_eq!(&ascii.faces[..2], &[[0, 2, 3], [0, 3, 1]]);
    assert_eq!(ascii.texture, Some(fixture("ply/cube.png")));
}

#[test]
fn written_ply_reads_back() {
    let mesh = Mesh::load(&fixture("ply/cube_ascii.ply")).unwrap();
    let path = scratch("ply-roundtrip").join("cube.ply");
    write_ply(&path, &mesh).unwrap();
    let back = Mesh::load(&path).unwrap();
    assert_eq!(back.texture, Some(path.with_file_name("cube.png")));
    assert_eq!(
        Mesh {
            texture: None,
            ..back
        },
        Mesh {
            texture: None,
            ..mesh
        }
    );
}

#[test]
fn obj_with_mtl_texture() {
    let mesh = Mesh::load(&fixture("obj/quad.obj")).unwrap();
    assert_eq!(mesh.positions.len(), 4);
    assert_eq!(mesh.faces.len(), 2);
    assert_eq!(mesh.positions[2], [100.0, 50.0, 0.0]);
    assert_eq!(mesh.uvs.as_ref().unwrap()[2], [1.0, 1.0]);
    assert_eq!(mesh.texture, Some(fixture("obj/quad.png")));
    assert!(mesh.normals.is_none() && mesh.colors.is_none());
}

#[test]
fn per_face_texcoords_become_per_vertex() {
    let text = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
        element face 1\nproperty list uchar int vertex_indices\nproperty list uchar float texcoord\nend_header\n\
        0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3 8 0 0 1 0 1 1 0 1\n";
    let mesh = crate::data::mesh::parse_ply(text.as_bytes(), "t.ply".as_ref()).unwrap();
    assert_eq!(mesh.faces, vec![[0, 1, 2], [3, 4, 5]]);
    assert_eq!(mesh.positions[4], [1.0, 1.0, 0.0]);
    assert_eq!(mesh.uvs.unwrap()[5], [0.0, 1.0]);
}

#[test]
fn bad_meshes_are_errors_naming_the_file() {
    let dir = scratch("bad-ply");
    let header = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n";
    let cases = [
        ("unknown_type.ply", format!("{header}property float128 w\nend_header\n"), "unknown PLY property type 'float128'"),
        (
            "out_of_range.ply",
            format!("{header}element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n"),
            "face 0 uses vertex 7 but there are only 3 vertices",
        ),
        ("empty.ply", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n".into(), "empty mesh"),
        ("truncated.ply", format!("{header}end_header\n0 0 0\n1 0"), "ends early"),
        ("not_ply.ply", "solid cube\n".into(), "not a PLY file"),
        ("big_endian.ply", "ply\nformat binary_big_endian 1.0\nend_header\n".into(), "binary_big_endian"),
    ];
    for (name, text, what) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        assert_names(Mesh::load(&path).unwrap_err(), &path, what);
    }
    let missing = dir.join("missing.ply");
    assert_names(Mesh::load(&missing).unwrap_err(), &missing, "no such file");
    let obj = dir.join("broken.obj");
    std::fs::write(&obj, "v 0 0 0\nf 1 2 3\n").unwrap();
    assert_names(Mesh::load(&obj).unwrap_err(), &obj, "");
}
