//! Disparity post-filters with OpenCV's semantics: `filterSpeckles` and the left–right
//! consistency check `validateDisparity`.

/// OpenCV's `filterSpeckles` on a fixed-point disparity image: every 4-connected region of
/// pixels whose neighbours differ by at most `max_diff` (same units as `disp`) and that has at most
/// `max_speckle_size` pixels is set to `new_val`. Pixels equal to `new_val` are never part of a region.
pub fn filter_speckles(
    disp: &mut [i16],
    width: usize,
    height: usize,
    new_val: i16,
    max_speckle_size: usize,
    max_diff: i32,
) {
    if max_speckle_size == 0 || width == 0 || height == 0 {
        return;
    }
    let n = width * height;
    debug_assert_eq!(disp.len(), n);
    // 0 = unlabelled; otherwise label index into `small`.
    let mut labels = vec![0u32; n];
    let mut small: Vec<bool> = vec![false];
    let mut stack: Vec<u32> = Vec::new();
    let mut region: Vec<u32> = Vec::new();
    for start in 0..n {
        if disp[start] == new_val || labels[start] != 0 {
            continue;
        }
        let label = small.len() as u32;
        labels[start] = label;
        stack.clear();
        region.clear();
        stack.push(start as u32);
        while let Some(p) = stack.pop() {
            let p = p as usize;
            region.push(p as u32);
            let dp = disp[p] as i32;
            let (x, y) = (p % width, p / width);
            let mut visit = |q: usize| {
                let dq = disp[q];
                if labels[q] == 0 && dq != new_val && (dp - dq as i32).abs() <= max_diff {
                    labels[q] = label;
                    stack.push(q as u32);
                }
            };
            if y + 1 < height {
                visit(p + width);
            }
            if y > 0 {
                visit(p - width);
            }
            if x + 1 < width {
                visit(p + 1);
            }
            if x > 0 {
                visit(p - 1);
            }
        }
        let is_small = region.len() <= max_speckle_size;
        small.push(is_small);
        if is_small {
            for &p in &region {
                disp[p as usize] = new_val;
            }
        }
    }
}

/// OpenCV's `validateDisparity` for one row: the left–right check. `disp` is the row's fixed-point
/// disparity (×16), `cost` the matching cost of each pixel; pixels whose disparity disagrees by more
/// than `disp12_max_diff` pixels with the best match seen from the right image are invalidated.
pub fn validate_disparity_row(
    disp: &mut [i16],
    cost: &[u32],
    min_disparity: i32,
    num_disparities: i32,
    disp12_max_diff: i32,
    buf: &mut Vec<(i32, u32)>,
) {
    const SHIFT: i32 = 4;
    const SCALE: i32 = 1 << SHIFT;
    let cols = disp.len() as i32;
    let min_d = min_disparity;
    let max_d = min_disparity + num_disparities;
    let min_x1 = max_d.max(0);
    let max_x1 = cols + min_d.min(0);
    let invalid = (min_d - 1) * SCALE;
    let max_diff = disp12_max_diff * SCALE;
    buf.clear();
    buf.resize(cols as usize, (invalid, u32::MAX));
    for x in min_x1..max_x1 {
        let d = disp[x as usize] as i32;
        if d == invalid {
            continue;
        }
        let x2 = x - ((d + SCALE / 2) >> SHIFT);
        if x2 < 0 || x2 >= cols {
            continue;
        }
        let c = cost[x as usize];
        let e = &mut buf[x2 as usize];
        if e.1 > c {
            *e = (d, c);
        }
    }
    for x in min_x1..max_x1 {
        let d = disp[x as usize] as i32;
        if d == invalid {
            continue;
        }
        let d0 = d >> SHIFT;
        let d1 = (d + SCALE - 1) >> SHIFT;
        let (x0, x1) = (x - d0, x - d1);
        let bad = |xx: i32| {
            xx >= 0 && xx < cols && {
                let b = buf[xx as usize].0;
                b > invalid && (b - d).abs() > max_diff
            }
        };
        if bad(x0) && bad(x1) {
            disp[x as usize] = invalid as i16;
        }
    }
}
