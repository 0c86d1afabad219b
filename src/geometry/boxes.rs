//! Axis-aligned boxes `[x1, y1, x2, y2]` in pixels: area, IoU, NMS, clipping (torchvision semantics).

/// A box as `[x1, y1, x2, y2]`, pixels, torchvision's layout.
pub type BoxXyxy = [f32; 4];

/// Area of a box; zero for an empty or inverted one.
pub fn box_area(b: &BoxXyxy) -> f32 {
    (b[2] - b[0]).max(0.0) * (b[3] - b[1]).max(0.0)
}

/// Intersection over union of two boxes; zero when the union is empty (torchvision gives NaN).
pub fn iou(a: &BoxXyxy, b: &BoxXyxy) -> f32 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = w * h;
    let union = box_area(a) + box_area(b) - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

/// All pairwise IoUs as a row-major `a.len() x b.len()` matrix (torchvision's `box_iou`).
pub fn box_iou(a: &[BoxXyxy], b: &[BoxXyxy]) -> Vec<f32> {
    a.iter()
        .flat_map(|ba| b.iter().map(move |bb| iou(ba, bb)))
        .collect()
}

/// Greedy non-maximum suppression: indices of the kept boxes, highest score first.
///
/// A box is dropped when its IoU with a kept, higher-scoring box exceeds `iou_threshold`
/// (strictly, as torchvision). Equal scores keep input order; NaN scores rank last.
pub fn nms(boxes: &[BoxXyxy], scores: &[f32], iou_threshold: f32) -> Vec<usize> {
    let rank = |i: usize| {
        let s = scores.get(i).copied().unwrap_or(f32::NAN);
        if s.is_nan() {
            f32::NEG_INFINITY
        } else {
            s
        }
    };
    let mut order: Vec<usize> = (0..boxes.len().min(scores.len())).collect();
    order.sort_by(|&i, &j| rank(j).total_cmp(&rank(i)));
    let mut kept: Vec<usize> = Vec::new();
    for i in order {
        if kept
            .iter()
            .all(|&k| iou(&boxes[k], &boxes[i]) <= iou_threshold)
        {
            kept.push(i);
        }
    }
    kept
}

/// Clips a box to an image of `width x height` pixels (torchvision's `clip_boxes_to_image`).
pub fn clip_to_image(b: &BoxXyxy, width: f32, height: f32) -> BoxXyxy {
    [
        b[0].clamp(0.0, width),
        b[1].clamp(0.0, height),
        b[2].clamp(0.0, width),
        b[3].clamp(0.0, height),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_by_hand() {
        let a = [0.0, 0.0, 10.0, 10.0];
        let b = [5.0, 0.0, 15.0, 10.0];
        assert_eq!(iou(&a, &b), 50.0 / 150.0);
        assert_eq!(iou(&a, &a), 1.0);
        assert_eq!(iou(&a, &[20.0, 20.0, 30.0, 30.0]), 0.0);
        assert_eq!(iou(&[1.0, 1.0, 1.0, 1.0], &[1.0, 1.0, 1.0, 1.0]), 0.0);
    }

    #[test]
    fn pairwise_matrix_is_row_major() {
        let a = [[0.0, 0.0, 10.0, 10.0], [0.0, 0.0, 20.0, 20.0]];
        let b = [
            [0.0, 0.0, 10.0, 10.0],
            [5.0, 0.0, 15.0, 10.0],
            [0.0, 0.0, 20.0, 10.0],
        ];
        let m = box_iou(&a, &b);
        assert_eq!(m.len(), 6);
        assert_eq!(m[1], iou(&a[0], &b[1]));
        assert_eq!(m[3], 0.25);
        assert_eq!(m[5], 0.5);
    }

    #[test]
    fn nms_keeps_best_of_each_cluster() {
        let boxes = [
            [0.0, 0.0, 10.0, 10.0],
            [1.0, 0.0, 11.0, 10.0],
            [50.0, 50.0, 60.0, 60.0],
            [0.0, 0.0, 10.0, 10.0],
        ];
        let scores = [0.8, 0.9, 0.1, f32::NAN];
        assert_eq!(nms(&boxes, &scores, 0.5), vec![1, 2]);
        // IoU of boxes 0 and 1 is 9/11: at a threshold above it both survive.
        assert_eq!(nms(&boxes, &scores, 0.9), vec![1, 0, 2]);
        assert!(nms(&[], &[], 0.5).is_empty());
    }

    #[test]
    fn clipping() {
        assert_eq!(
            clip_to_image(&[-5.0, 3.0, 700.0, 500.0], 640.0, 480.0),
            [0.0, 3.0, 640.0, 480.0]
        );
    }
}
