use crate::data::builtin::{builtin, builtins, BUILTIN_NAMES};

#[test]
fn builtins_fit_the_brief() {
    let objects = builtins();
    assert_eq!(objects.len(), BUILTIN_NAMES.len());
    let mut symmetric = 0;
    for object in &objects {
        let mesh = &object.mesh;
        mesh.validate(object.name.as_ref()).unwrap();
        let d = object.info.diameter;
        assert!(
            (100.0..=250.0).contains(&d),
            "{} has diameter {d}",
            object.name
        );
        let (lo, hi) = mesh.bounds();
        for a in 0..3 {
            assert!(
                (lo[a] + hi[a]).abs() < 1e-3,
                "{} is not centred",
                object.name
            );
        }
        // Many distinct colours, so that landmarks differ in appearance.
        let mut colours = mesh.colors.clone().unwrap();
        colours.sort();
        colours.dedup();
        assert!(
            colours.len() >= 4,
            "{} has {} colours",
            object.name,
            colours.len()
        );
        // Outward winding: the enclosed volume is positive.
        let volume: f64 = mesh
            .faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|v| mesh.positions[v as usize].map(f64::from));
                a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                    + a[2] * (b[0] * c[1] - b[1] * c[0])
            })
            .sum::<f64>()
            / 6.0;
        assert!(volume > 0.0, "{} is wound inwards", object.name);
        symmetric += object.info.is_symmetric() as usize;
    }
    assert_eq!(symmetric, 1);
    assert!(builtin("vase").unwrap().info.is_symmetric());
    assert!(builtin("teapot").is_none());
}

#[test]
fn vase_colours_are_symmetric_about_its_axis() {
    let vase = builtin("vase").unwrap();
    let colours = vase.mesh.colors.unwrap();
    for (p, c) in vase.mesh.positions.iter().zip(&colours) {
        // The vertex at the same height on the opposite side has the same colour.
        let twin = vase.mesh.positions.iter().position(|q| {
            (q[0] + p[0]).abs() < 1e-3 && (q[1] + p[1]).abs() < 1e-3 && (q[2] - p[2]).abs() < 1e-3
        });
        if let Some(t) = twin {
            assert_eq!(colours[t], *c);
        }
    }
}
