use crate::data::targets::{gaussian_map, landmark_cells, roi_targets, GRID, SIGMAS};

#[test]
fn cells_follow_the_spec() {
    let roi = [10.0, 20.0, 122.0, 76.0]; // 112 px wide, 56 px tall
    let landmarks = [
        [10.0, 20.0],
        [10.99, 20.49],
        [121.999, 75.9],
        [122.0, 76.0],
        [66.5, 48.3],
        [9.9, 30.0],
        [50.0, 80.0],
        [-1.0, 30.0],
    ];
    let cells = landmark_cells(&landmarks, roi, 640, 480);
    assert_eq!(
        cells[..5],
        [
            Some([0, 0]),
            Some([0, 0]),
            Some([111, 111]),
            Some([111, 111]),
            Some([56, 56])
        ]
    );
    assert_eq!(cells[5..], [None, None, None]);
    // Inside the RoI but off the image is not supervised either.
    assert_eq!(
        landmark_cells(&[[639.5, 10.0]], [600.0, 0.0, 700.0, 100.0], 640, 480),
        [None]
    );
}

#[test]
fn gaussians_are_normalised_and_centred() {
    let mut map = vec![0.0; GRID * GRID];
    for sigma in SIGMAS {
        for cell in [[0, 0], [40, 77], [111, 5]] {
            gaussian_map(cell, sigma, &mut map);
            let sum: f64 = map.iter().map(|&v| v as f64).sum();
            assert!((sum - 1.0).abs() < 1e-5);
            let peak = map
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1))
                .unwrap()
                .0;
            assert_eq!([peak % GRID, peak / GRID], cell);
        }
    }
    // Exactly the separable normalised Gaussian over cell centres.
    gaussian_map([50, 60], 3.0, &mut map);
    let g = |d: f64| (-d * d / 18.0).exp();
    let norm: f64 = (0..GRID).map(|j| g(j as f64 - 50.0)).sum::<f64>()
        * (0..GRID).map(|j| g(j as f64 - 60.0)).sum::<f64>();
    let expected = g(3.0) * g(-2.0) / norm;
    assert!(((map[58 * GRID + 53] as f64) - expected).abs() < 1e-9);
}

#[test]
fn roi_targets_stack_heads_and_landmarks() {
    let targets = roi_targets(
        &[[15.0, 25.0], [500.0, 25.0]],
        [10.0, 20.0, 122.0, 76.0],
        640,
        480,
    );
    assert_eq!(targets.valid, [true, false]);
    let plane = GRID * GRID;
    assert_eq!(targets.maps.len(), 3 * 2 * plane);
    for head in 0..3 {
        let map = |l: usize| &targets.maps[(head * 2 + l) * plane..(head * 2 + l + 1) * plane];
        assert!((map(0).iter().sum::<f32>() - 1.0).abs() < 1e-4);
        assert!(map(1).iter().all(|&v| v == 0.0));
    }
    // Head 1 is the sharpest.
    assert!(targets.maps[10 * GRID + 5] > targets.maps[2 * plane + 10 * GRID + 5]);
}
