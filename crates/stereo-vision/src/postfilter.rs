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
    // (a longer slice: only its first width × height values are the image)
    let disp = &mut disp[..width * height];
    // The regions as a union of row runs: a run is a maximal stretch of one row whose horizontal
    // neighbours are all joined; two runs of neighbouring rows are joined when any column they
    // share is (union by size, path halving). One pass in memory order finds every region and
    // its size, a second clears the small ones.
    filter_speckles_within(disp, width, height, (0, width, 0, height), new_val, max_speckle_size, max_diff);
}

/// [`filter_speckles`] for an image whose pixels outside the window `[x0, x1) × [y0, y1)` all
/// equal `new_val`: only the window is scanned, with the same result (such pixels belong to no
/// region, join none, and are left as they are). Pixels outside the window that are not
/// `new_val` are left unchanged and joined to nothing.
///
/// # Panics
/// If the window does not lie inside the `width` × `height` image, or `disp` holds fewer than
/// `width · height` values.
pub fn filter_speckles_within(
    disp: &mut [i16],
    width: usize,
    height: usize,
    (x0, x1, y0, y1): (usize, usize, usize, usize),
    new_val: i16,
    max_speckle_size: usize,
    max_diff: i32,
) {
    assert!(x0 <= x1 && x1 <= width && y0 <= y1 && y1 <= height, "speckle window outside the image");
    if max_speckle_size == 0 || x0 == x1 || y0 == y1 {
        return;
    }
    // The window's rows, `width` apart, from its top-left pixel on.
    let disp = &mut disp[y0 * width + x0..(y1 - 1) * width + x1];
    let near = |a: i16, b: i16| (a as i32 - b as i32).abs() <= max_diff;
    let (w, h) = (x1 - x0, y1 - y0);
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut b) => speckle_regions(disp, w, h, width, new_val, max_speckle_size, near, &mut b),
        Err(_) => {
            speckle_regions(disp, w, h, width, new_val, max_speckle_size, near, &mut Scratch::default())
        }
    });
}

/// The buffers of [`filter_speckles`], reused from call to call on one thread.
#[derive(Default)]
struct Scratch {
    /// Columns `[x0, x1)` of each run.
    runs: Vec<(u32, u32)>,
    parent: Vec<usize>,
    size: Vec<usize>,
    /// The runs of row y: `row_runs[y] .. row_runs[y + 1]`.
    row_runs: Vec<usize>,
    /// Per pixel of a row: 0 invalid, 1 a run's first pixel, 2 joined to the pixel on its left.
    code: Vec<u8>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

/// The first `x ≥ from` with `code[x] != k` (`code.len()` when there is none), eight bytes at a time.
#[inline(always)]
fn first_not(code: &[u8], from: usize, k: u8) -> usize {
    let mut x = from;
    let kk = u64::from_ne_bytes([k; 8]);
    while x + 8 <= code.len() {
        let word = u64::from_le_bytes(code[x..x + 8].try_into().expect("8 bytes")) ^ kk;
        if word != 0 {
            return x + (word.trailing_zeros() / 8) as usize;
        }
        x += 8;
    }
    while x < code.len() && code[x] == k {
        x += 1;
    }
    x
}

/// The body of [`filter_speckles`] with its buffers in `b`: row `y` of the `width` × `height`
/// image is `disp[y · stride ..][..width]`.
#[allow(clippy::too_many_arguments)]
fn speckle_regions(
    disp: &mut [i16],
    width: usize,
    height: usize,
    stride: usize,
    new_val: i16,
    max_speckle_size: usize,
    near: impl Fn(i16, i16) -> bool,
    b: &mut Scratch,
) {
    let Scratch { runs, parent, size, row_runs, code } = b;
    runs.clear();
    parent.clear();
    size.clear();
    row_runs.clear();
    row_runs.push(0);
    code.clear();
    code.resize(width, 0);
    for y in 0..height {
        let row = &disp[y * stride..y * stride + width];
        // each pixel's code without branches, then the runs from the codes eight at a time
        code[0] = (row[0] != new_val) as u8;
        for ((c, &d), &l) in code[1..].iter_mut().zip(&row[1..]).zip(row) {
            let valid = d != new_val;
            *c = valid as u8 + (valid & (l != new_val) & near(d, l)) as u8;
        }
        let first = runs.len();
        let mut x = 0;
        while x < width {
            x = first_not(code, x, 0);
            if x >= width {
                break;
            }
            let start = x;
            x = first_not(code, x + 1, 2);
            parent.push(runs.len());
            size.push(x - start);
            runs.push((start as u32, x as u32));
        }
        row_runs.push(runs.len());
        if y > 0 {
            // the two rows' runs in column order, pair by overlapping pair
            let up = &disp[(y - 1) * stride..(y - 1) * stride + width];
            let (mut i, mut j) = (first, row_runs[y - 1]);
            while i < runs.len() && j < first {
                let ((s, e), (su, eu)) = (runs[i], runs[j]);
                let (lo, hi) = (s.max(su) as usize, e.min(eu) as usize);
                if lo < hi && row[lo..hi].iter().zip(&up[lo..hi]).any(|(&d, &u)| near(d, u)) {
                    union(parent, size, i, j);
                }
                if e <= eu {
                    i += 1;
                } else {
                    j += 1;
                }
            }
        }
    }
    let mut y = 0;
    for (r, &(x0, x1)) in runs.iter().enumerate() {
        while r >= row_runs[y + 1] {
            y += 1;
        }
        if size[find(parent, r)] <= max_speckle_size {
            disp[y * stride + x0 as usize..y * stride + x1 as usize].fill(new_val);
        }
    }
}

/// The root of `x`'s set (halving the path on the way).
#[inline]
fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

/// Merges the sets of `a` and `b` (the smaller under the larger), adding their sizes.
#[inline]
fn union(parent: &mut [usize], size: &mut [usize], a: usize, b: usize) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra == rb {
        return;
    }
    let (big, small) = if size[ra] >= size[rb] { (ra, rb) } else { (rb, ra) };
    parent[small] = big;
    size[big] += size[small];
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The flood fill as it was written first (a label image, every region's pixels listed).
    fn reference_filter_speckles(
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

    /// Random maps — smooth patches, noise, invalid pixels, values at the extremes of `i16` —
    /// filtered with many window sizes and ranges give the first flood fill's bits.
    #[test]
    fn filter_speckles_matches_the_label_image_flood_fill() {
        let mut next = crate::test_rng::xorshift(0x5eed_1234_abcd_0001u64);
        for (w, h) in [(1usize, 1usize), (1, 17), (23, 1), (31, 19), (64, 48), (97, 61)] {
            for trial in 0..8 {
                let new_val: i16 = if trial % 2 == 0 { -16 } else { i16::MIN };
                // patch values over a coarse grid plus noise; some pixels invalid, some extreme
                let cell = 2 + trial % 5;
                let grid: Vec<i16> =
                    (0..(w / cell + 2) * (h / cell + 2)).map(|_| (next() % 1024) as i16).collect();
                let disp: Vec<i16> = (0..w * h)
                    .map(|i| {
                        let (x, y) = (i % w, i / w);
                        let r = next();
                        match r % 17 {
                            0 => new_val,
                            1 => i16::MAX,
                            2 => i16::MIN + 1,
                            _ => grid[(y / cell) * (w / cell + 2) + x / cell] + (r >> 8) as i16 % 24,
                        }
                    })
                    .collect();
                for max_size in [0usize, 1, 3, 10, 40, 500, w * h] {
                    for max_diff in [-1, 0, 8, 16, 40, 70_000] {
                        let mut got = disp.clone();
                        let mut want = disp.clone();
                        filter_speckles(&mut got, w, h, new_val, max_size, max_diff);
                        reference_filter_speckles(&mut want, w, h, new_val, max_size, max_diff);
                        assert_eq!(got, want, "{w}x{h} trial {trial} size {max_size} diff {max_diff}");
                    }
                }
            }
        }
    }

    /// The same random maps with everything outside a random window invalid: filtering only the
    /// window gives the whole image's bits (the windows include empty ones, single rows and
    /// columns, and the whole image).
    #[test]
    fn filtering_the_window_equals_filtering_the_image() {
        let mut next = crate::test_rng::xorshift(0x5eed_1234_abcd_0002u64);
        for (w, h) in [(1usize, 1usize), (1, 17), (23, 1), (31, 19), (64, 48), (97, 61)] {
            for trial in 0..12 {
                let new_val: i16 = if trial % 2 == 0 { -16 } else { i16::MIN };
                let (x0, y0) = ((next() as usize) % (w + 1), (next() as usize) % (h + 1));
                let (x1, y1) = (x0 + (next() as usize) % (w + 1 - x0), y0 + (next() as usize) % (h + 1 - y0));
                let (x0, x1, y0, y1) = if trial == 0 { (0, w, 0, h) } else { (x0, x1, y0, y1) };
                let cell = 2 + trial % 5;
                let grid: Vec<i16> =
                    (0..(w / cell + 2) * (h / cell + 2)).map(|_| (next() % 1024) as i16).collect();
                let disp: Vec<i16> = (0..w * h)
                    .map(|i| {
                        let (x, y) = (i % w, i / w);
                        let r = next();
                        if x < x0 || x >= x1 || y < y0 || y >= y1 || r.is_multiple_of(17) {
                            new_val
                        } else {
                            grid[(y / cell) * (w / cell + 2) + x / cell] + (r >> 8) as i16 % 24
                        }
                    })
                    .collect();
                for max_size in [0usize, 1, 3, 10, 40, 500, w * h] {
                    for max_diff in [-1, 0, 8, 16, 40] {
                        let mut got = disp.clone();
                        let mut want = disp.clone();
                        filter_speckles_within(&mut got, w, h, (x0, x1, y0, y1), new_val, max_size, max_diff);
                        filter_speckles(&mut want, w, h, new_val, max_size, max_diff);
                        assert_eq!(got, want, "{w}x{h} window {x0}..{x1} x {y0}..{y1} size {max_size}");
                    }
                }
            }
        }
    }
}
