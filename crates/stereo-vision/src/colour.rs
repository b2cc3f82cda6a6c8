//! Colour segmentation with OpenCV's semantics: RGB→HSV (8-bit convention: H in 0..180, S and V in
//! 0..=255, bit-exact with `cvtColor(…, COLOR_RGB2HSV)`), channel subtraction, k×k median
//! (`medianBlur`, replicated borders), thresholds and connected components with statistics
//! (`connectedComponentsWithStats`: label 0 is the background; components are numbered as OpenCV
//! numbers them — raster order of the first pixel for 4-connectivity, of the first 2×2 block for
//! 8-connectivity).

use serde::{Deserialize, Serialize};

use crate::error::{Result, VisionError};
use crate::image::{Image, check_same_shape};

const HSV_SHIFT: u32 = 12;

fn round_div(num: f64) -> i32 {
    num.round() as i32
}

/// RGB → HSV with OpenCV's 8-bit integer arithmetic (H = degrees/2).
pub fn rgb_to_hsv(rgb: &Image<u8>) -> Result<Image<u8>> {
    if rgb.channels() != 3 {
        return Err(VisionError::param("channels", rgb.channels(), "3 (RGB)"));
    }
    let mut sdiv = [0i32; 256];
    let mut hdiv = [0i32; 256];
    for i in 1..256 {
        sdiv[i] = round_div((255u32 << HSV_SHIFT) as f64 / i as f64);
        hdiv[i] = round_div((180u32 << HSV_SHIFT) as f64 / (6.0 * i as f64));
    }
    let half = 1 << (HSV_SHIFT - 1);
    let mut out = Image::<u8>::new(rgb.width(), rgb.height(), 3);
    for (src, dst) in rgb.data().chunks_exact(3).zip(out.data_mut().chunks_exact_mut(3)) {
        let (r, g, b) = (src[0] as i32, src[1] as i32, src[2] as i32);
        let v = r.max(g).max(b);
        let vmin = r.min(g).min(b);
        let diff = v - vmin;
        let s = (diff * sdiv[v as usize] + half) >> HSV_SHIFT;
        let h = if v == r {
            g - b
        } else if v == g {
            b - r + 2 * diff
        } else {
            r - g + 4 * diff
        };
        let mut h = (h * hdiv[diff as usize] + half) >> HSV_SHIFT;
        if h < 0 {
            h += 180;
        }
        dst[0] = h as u8;
        dst[1] = s as u8;
        dst[2] = v as u8;
    }
    Ok(out)
}

/// Saturating difference `a − b` per sample (OpenCV `subtract` / MATLAB `imsubtract` on u8).
pub fn subtract(a: &Image<u8>, b: &Image<u8>) -> Result<Image<u8>> {
    check_same_shape("subtract operands", a, b)?;
    let data = a.data().iter().zip(b.data()).map(|(&x, &y)| x.saturating_sub(y)).collect();
    Image::from_vec(a.width(), a.height(), a.channels(), data)
}

/// Channel `c` of an RGB image minus its grey image (OpenCV weights), saturating at 0 — the
/// "channel subtraction" that isolates red (0), green (1) or blue (2) objects.
pub fn channel_minus_gray(rgb: &Image<u8>, c: usize) -> Result<Image<u8>> {
    if rgb.channels() != 3 {
        return Err(VisionError::param("channels", rgb.channels(), "3 (RGB)"));
    }
    subtract(&rgb.channel(c)?, &rgb.to_gray())
}

/// OpenCV `threshold(…, THRESH_BINARY)`: `maxval` where `v > thresh`, else 0.
pub fn threshold_binary(img: &Image<u8>, thresh: u8, maxval: u8) -> Image<u8> {
    img.map(|v| if v > thresh { maxval } else { 0 })
}

/// Binary mask (255/0) of `v > level·255` for a level in [0, 1] (MATLAB's `im2bw` convention).
pub fn threshold_fraction(img: &Image<u8>, level: f64) -> Result<Image<u8>> {
    if !(0.0..=1.0).contains(&level) {
        return Err(VisionError::param("level", level, "within 0..=1"));
    }
    let t = level * 255.0;
    Ok(img.map(|v| if v as f64 > t { 255 } else { 0 }))
}

/// OpenCV `inRange` for 3 channels: 255 where `lo[c] <= v[c] <= hi[c]` for every channel.
pub fn in_range(img: &Image<u8>, lo: [u8; 3], hi: [u8; 3]) -> Result<Image<u8>> {
    if img.channels() != 3 {
        return Err(VisionError::param("channels", img.channels(), "3"));
    }
    let data = img
        .data()
        .chunks_exact(3)
        .map(|p| if (0..3).all(|c| p[c] >= lo[c] && p[c] <= hi[c]) { 255 } else { 0 })
        .collect();
    Image::from_vec(img.width(), img.height(), 1, data)
}

/// k×k median with replicated borders, per channel (OpenCV `medianBlur` for u8; k odd ≥ 1).
pub fn median_blur(img: &Image<u8>, k: usize) -> Result<Image<u8>> {
    if k == 0 || k.is_multiple_of(2) {
        return Err(VisionError::param("k", k, "odd and positive"));
    }
    let (w, h, ch) = (img.width(), img.height(), img.channels());
    let r = (k / 2) as i64;
    let mut out = Image::<u8>::new(w, h, ch);
    let src = img.data();
    let half = (k * k / 2) as u32; // the median is the (k²/2)-th smallest (0-based)
    let clampx = |x: i64| x.clamp(0, w as i64 - 1) as usize;
    let clampy = |y: i64| y.clamp(0, h as i64 - 1) as usize;
    for c in 0..ch {
        for y in 0..h {
            // Histogram of the window at x = 0, then slide.
            let mut hist = [0u32; 256];
            for dy in -r..=r {
                let yy = clampy(y as i64 + dy);
                for dx in -r..=r {
                    let xx = clampx(dx);
                    hist[src[(yy * w + xx) * ch + c] as usize] += 1;
                }
            }
            for x in 0..w {
                if x > 0 {
                    let xo = clampx(x as i64 - 1 - r);
                    let xn = clampx(x as i64 + r);
                    for dy in -r..=r {
                        let yy = clampy(y as i64 + dy);
                        hist[src[(yy * w + xo) * ch + c] as usize] -= 1;
                        hist[src[(yy * w + xn) * ch + c] as usize] += 1;
                    }
                }
                let mut acc = 0u32;
                let mut m = 0usize;
                for (v, &n) in hist.iter().enumerate() {
                    acc += n;
                    if acc > half {
                        m = v;
                        break;
                    }
                }
                out.data_mut()[(y * w + x) * ch + c] = m as u8;
            }
        }
    }
    Ok(out)
}

/// Pixel connectivity for [`connected_components`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Connectivity {
    /// Edge neighbours.
    Four,
    /// Edge and corner neighbours.
    Eight,
}

/// Statistics of one component (OpenCV's `CC_STAT_*` and centroid).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Blob {
    /// Label in the label image.
    pub label: u32,
    /// Number of pixels.
    pub area: usize,
    /// Leftmost column.
    pub left: usize,
    /// Top row.
    pub top: usize,
    /// Bounding-box width.
    pub width: usize,
    /// Bounding-box height.
    pub height: usize,
    /// Mean x of the pixels.
    pub cx: f64,
    /// Mean y of the pixels.
    pub cy: f64,
}

/// Labels of a binary image (non-zero = foreground) and the statistics of each component.
#[derive(Clone, Debug, PartialEq)]
pub struct Components {
    /// Label per pixel (0 = background, 1..=n components).
    pub labels: Image<u32>,
    /// `blobs[i]` describes label `i + 1`.
    pub blobs: Vec<Blob>,
}

fn find(parent: &mut [u32], mut a: u32) -> u32 {
    while parent[a as usize] != a {
        let p = parent[a as usize];
        parent[a as usize] = parent[p as usize];
        a = p;
    }
    a
}

/// Connected components with statistics, labels and statistics equal to OpenCV's
/// `connectedComponentsWithStats` (default algorithm).
pub fn connected_components(mask: &Image<u8>, conn: Connectivity) -> Result<Components> {
    if mask.channels() != 1 {
        return Err(VisionError::param("channels", mask.channels(), "1 (binary mask)"));
    }
    let (w, h) = mask.size();
    let m = mask.data();
    let mut prov = vec![0u32; w * h];
    let mut parent: Vec<u32> = vec![0];
    for y in 0..h {
        for x in 0..w {
            if m[y * w + x] == 0 {
                continue;
            }
            let mut nbrs = [0u32; 4];
            let mut n = 0;
            if x > 0 && prov[y * w + x - 1] != 0 {
                nbrs[n] = prov[y * w + x - 1];
                n += 1;
            }
            if y > 0 {
                if prov[(y - 1) * w + x] != 0 {
                    nbrs[n] = prov[(y - 1) * w + x];
                    n += 1;
                }
                if conn == Connectivity::Eight {
                    if x > 0 && prov[(y - 1) * w + x - 1] != 0 {
                        nbrs[n] = prov[(y - 1) * w + x - 1];
                        n += 1;
                    }
                    if x + 1 < w && prov[(y - 1) * w + x + 1] != 0 {
                        nbrs[n] = prov[(y - 1) * w + x + 1];
                        n += 1;
                    }
                }
            }
            if n == 0 {
                let l = parent.len() as u32;
                parent.push(l);
                prov[y * w + x] = l;
            } else {
                let mut root = find(&mut parent, nbrs[0]);
                for &b in &nbrs[1..n] {
                    let rb = find(&mut parent, b);
                    if rb != root {
                        let (lo, hi) = if rb < root { (rb, root) } else { (root, rb) };
                        parent[hi as usize] = lo;
                        root = lo;
                    }
                }
                prov[y * w + x] = root;
            }
        }
    }
    // Final labels, consecutive. OpenCV numbers 4-connected components (SAUF) in raster order of
    // their first pixel and 8-connected ones (Spaghetti, 2×2 blocks) in raster order of their first
    // 2×2 block; every foreground pixel of a 2×2 block belongs to the same 8-connected component.
    let mut first_key = vec![(usize::MAX, usize::MAX); parent.len()];
    for y in 0..h {
        for x in 0..w {
            let p = prov[y * w + x];
            if p == 0 {
                continue;
            }
            let r = find(&mut parent, p) as usize;
            let key = match conn {
                Connectivity::Four => (y, x),
                Connectivity::Eight => (y / 2, x / 2),
            };
            if key < first_key[r] {
                first_key[r] = key;
            }
        }
    }
    let mut roots: Vec<usize> = (1..parent.len()).filter(|&l| first_key[l].0 != usize::MAX).collect();
    roots.sort_by_key(|&l| first_key[l]);
    let mut final_label = vec![0u32; parent.len()];
    for (i, &r) in roots.iter().enumerate() {
        final_label[r] = i as u32 + 1;
    }
    let next = roots.len() as u32;
    let mut labels = Image::<u32>::new(w, h, 1);
    let mut acc: Vec<(usize, usize, usize, usize, usize, f64, f64)> =
        vec![(0, usize::MAX, usize::MAX, 0, 0, 0.0, 0.0); next as usize];
    for y in 0..h {
        for x in 0..w {
            let p = prov[y * w + x];
            if p == 0 {
                continue;
            }
            let l = final_label[find(&mut parent, p) as usize];
            labels.data_mut()[y * w + x] = l;
            let a = &mut acc[(l - 1) as usize];
            a.0 += 1;
            a.1 = a.1.min(x);
            a.2 = a.2.min(y);
            a.3 = a.3.max(x);
            a.4 = a.4.max(y);
            a.5 += x as f64;
            a.6 += y as f64;
        }
    }
    let blobs = acc
        .iter()
        .enumerate()
        .map(|(i, a)| Blob {
            label: i as u32 + 1,
            area: a.0,
            left: a.1,
            top: a.2,
            width: a.3 - a.1 + 1,
            height: a.4 - a.2 + 1,
            cx: a.5 / a.0 as f64,
            cy: a.6 / a.0 as f64,
        })
        .collect();
    Ok(Components { labels, blobs })
}
