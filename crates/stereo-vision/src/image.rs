//! Owned images (u8, u16, i16, f32; one or three channels, interleaved) with PNG and PFM I/O.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;

use crate::error::{Result, VisionError};

/// An owned, row-major, channel-interleaved image.
#[derive(Clone, Debug, PartialEq)]
pub struct Image<T> {
    width: usize,
    height: usize,
    channels: usize,
    data: Vec<T>,
}

impl<T: Copy + Default> Default for Image<T> {
    /// An empty (0 × 0) grey image, e.g. a buffer to fill later.
    fn default() -> Self {
        Self::new(0, 0, 1)
    }
}

/// 8-bit image (grey or RGB).
pub type ImageU8 = Image<u8>;
/// 16-bit image (grey or RGB).
pub type ImageU16 = Image<u16>;
/// Float image (grey or RGB), e.g. a disparity map.
pub type ImageF32 = Image<f32>;

impl<T: Copy + Default> Image<T> {
    /// A `width`×`height` image with `channels` channels, filled with `T::default()`.
    pub fn new(width: usize, height: usize, channels: usize) -> Self {
        Self { width, height, channels, data: vec![T::default(); width * height * channels] }
    }

    /// A `width`×`height` image filled with `value`.
    pub fn filled(width: usize, height: usize, channels: usize, value: T) -> Self {
        Self { width, height, channels, data: vec![value; width * height * channels] }
    }

    /// Wraps `data` (row-major, interleaved); its length must be `width·height·channels`.
    pub fn from_vec(width: usize, height: usize, channels: usize, data: Vec<T>) -> Result<Self> {
        if channels != 1 && channels != 3 {
            return Err(VisionError::param("channels", channels, "1 or 3"));
        }
        if data.len() != width * height * channels {
            return Err(VisionError::param(
                "data.len()",
                data.len(),
                &format!("width*height*channels = {}", width * height * channels),
            ));
        }
        Ok(Self { width, height, channels, data })
    }

    /// Builds a grey image from a function of (x, y).
    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> T) -> Self {
        let mut data = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                data.push(f(x, y));
            }
        }
        Self { width, height, channels: 1, data }
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }
    /// Number of channels (1 or 3).
    pub fn channels(&self) -> usize {
        self.channels
    }
    /// (width, height).
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
    /// All samples, row-major, interleaved.
    pub fn data(&self) -> &[T] {
        &self.data
    }
    /// All samples, mutable.
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }
    /// Consumes the image, returning its samples.
    pub fn into_vec(self) -> Vec<T> {
        self.data
    }
    /// Samples of row `y`.
    pub fn row(&self, y: usize) -> &[T] {
        let s = self.width * self.channels;
        &self.data[y * s..(y + 1) * s]
    }
    /// Samples of row `y`, mutable.
    pub fn row_mut(&mut self, y: usize) -> &mut [T] {
        let s = self.width * self.channels;
        &mut self.data[y * s..(y + 1) * s]
    }
    /// Sample at (x, y, channel c). Panics when out of range (internal use; callers index checked sizes).
    #[inline]
    pub fn get(&self, x: usize, y: usize, c: usize) -> T {
        self.data[(y * self.width + x) * self.channels + c]
    }
    /// Sets the sample at (x, y, channel c).
    #[inline]
    pub fn set(&mut self, x: usize, y: usize, c: usize, v: T) {
        self.data[(y * self.width + x) * self.channels + c] = v;
    }
    /// Same width, height and channels as `other`?
    pub fn same_shape<U>(&self, other: &Image<U>) -> bool {
        self.width == other.width && self.height == other.height && self.channels == other.channels
    }
    /// Applies `f` to every sample.
    pub fn map<U: Copy + Default>(&self, f: impl Fn(T) -> U) -> Image<U> {
        Image {
            width: self.width,
            height: self.height,
            channels: self.channels,
            data: self.data.iter().map(|&v| f(v)).collect(),
        }
    }
    /// Channel `c` as a grey image.
    pub fn channel(&self, c: usize) -> Result<Image<T>> {
        if c >= self.channels {
            return Err(VisionError::param("channel", c, &format!("< {}", self.channels)));
        }
        Ok(Image {
            width: self.width,
            height: self.height,
            channels: 1,
            data: self.data.iter().skip(c).step_by(self.channels).copied().collect(),
        })
    }
}

/// Returns a [`VisionError::SizeMismatch`] unless `a` and `b` have the same shape.
pub fn check_same_shape<A: Copy + Default, B: Copy + Default>(
    what: &str,
    a: &Image<A>,
    b: &Image<B>,
) -> Result<()> {
    if a.same_shape(b) {
        Ok(())
    } else {
        Err(VisionError::SizeMismatch {
            what: what.to_string(),
            left_w: a.width,
            left_h: a.height,
            left_c: a.channels,
            right_w: b.width,
            right_h: b.height,
            right_c: b.channels,
        })
    }
}

impl Image<u8> {
    /// Grey version: copies a grey image; RGB uses OpenCV's `COLOR_RGB2GRAY` fixed-point weights
    /// (0.299, 0.587, 0.114 as 4899, 9617, 1868 over 2^14, rounded), bit-exact with OpenCV.
    pub fn to_gray(&self) -> Image<u8> {
        if self.channels == 1 {
            return self.clone();
        }
        let mut data = vec![0u8; self.width * self.height];
        gray_row(&self.data, &mut data);
        Image { width: self.width, height: self.height, channels: 1, data }
    }

    /// [`Image::to_gray`] of only the columns `[x0, x1)` of each row's span (`spans[y]`, clipped
    /// to the image; rows without a span are skipped), written into `out`, which is reshaped to a
    /// grey image of this size when it is not one; its other pixels keep what they held. A grey
    /// image's spans are copied.
    pub fn gray_spans_into(&self, spans: &[(u32, u32)], out: &mut Image<u8>) {
        if out.size() != self.size() || out.channels != 1 {
            *out = Image::new(self.width, self.height, 1);
        }
        let c = self.channels;
        for (y, &(a, b)) in spans.iter().enumerate().take(self.height) {
            let b = (b as usize).min(self.width);
            let a = (a as usize).min(b);
            let src = &self.data[(y * self.width + a) * c..(y * self.width + b) * c];
            let dst = &mut out.data[y * self.width + a..y * self.width + b];
            if c == 1 {
                dst.copy_from_slice(src);
            } else {
                gray_row(src, dst);
            }
        }
    }

    /// Converts to f32 (same scale, 0..255).
    pub fn to_f32(&self) -> Image<f32> {
        self.map(|v| v as f32)
    }
}

simd::multiversion! {
    /// OpenCV's `COLOR_RGB2GRAY` of the RGB pixels of `rgb` into `grey` (one per pixel; the
    /// shorter decides), compiled for every [`simd::Level`] (integer arithmetic: same bits).
    fn gray_row / gray_row_at(rgb: &[u8], grey: &mut [u8]) {
        for (g, p) in grey.iter_mut().zip(rgb.chunks_exact(3)) {
            *g = ((p[0] as u32 * 4899 + p[1] as u32 * 9617 + p[2] as u32 * 1868 + (1 << 13)) >> 14) as u8;
        }
    }
}

fn io_err(path: &Path, source: std::io::Error) -> VisionError {
    VisionError::Io { path: path.to_path_buf(), source }
}

fn png_err(path: &Path, e: impl std::fmt::Display) -> VisionError {
    VisionError::Png { path: path.to_path_buf(), message: e.to_string() }
}

/// Decoded PNG samples before conversion: (width, height, channels without alpha, bit depth, samples).
fn decode_png(path: &Path) -> Result<(usize, usize, usize, u8, Vec<u16>)> {
    let file = File::open(path).map_err(|e| io_err(path, e))?;
    let mut decoder = png::Decoder::new(BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().map_err(|e| png_err(path, e))?;
    let size = reader.output_buffer_size().ok_or_else(|| png_err(path, "image too large"))?;
    let mut buf = vec![0u8; size];
    let info = reader.next_frame(&mut buf).map_err(|e| png_err(path, e))?;
    let (w, h) = (info.width as usize, info.height as usize);
    let (src_c, keep_c) = match info.color_type {
        png::ColorType::Grayscale => (1, 1),
        png::ColorType::GrayscaleAlpha => (2, 1),
        png::ColorType::Rgb => (3, 3),
        png::ColorType::Rgba => (4, 3),
        other => return Err(png_err(path, format!("unsupported colour type {other:?}"))),
    };
    let depth = match info.bit_depth {
        png::BitDepth::Sixteen => 16u8,
        png::BitDepth::Eight => 8,
        other => return Err(png_err(path, format!("unexpected bit depth {other:?} after expansion"))),
    };
    let bytes = &buf[..info.buffer_size()];
    let n = w * h;
    let mut out = Vec::with_capacity(n * keep_c);
    for i in 0..n {
        for c in 0..keep_c {
            let k = i * src_c + c;
            let v = if depth == 16 {
                u16::from_be_bytes([bytes[2 * k], bytes[2 * k + 1]])
            } else {
                bytes[k] as u16
            };
            out.push(v);
        }
    }
    Ok((w, h, keep_c, depth, out))
}

/// Reads an 8-bit PNG (grey, grey+alpha, RGB, RGBA or palette; alpha is dropped) as grey or RGB.
/// A 16-bit PNG is an error ([`VisionError::PngFormat`]).
pub fn read_png_u8(path: impl AsRef<Path>) -> Result<Image<u8>> {
    let path = path.as_ref();
    let (w, h, c, depth, data) = decode_png(path)?;
    if depth != 8 {
        return Err(VisionError::PngFormat {
            path: path.to_path_buf(),
            expected: "an 8-bit PNG".into(),
            found: format!("{depth}-bit samples"),
        });
    }
    Image::from_vec(w, h, c, data.into_iter().map(|v| v as u8).collect())
}

/// Reads a 16-bit PNG as u16 samples. An 8-bit PNG is an error ([`VisionError::PngFormat`]).
pub fn read_png_u16(path: impl AsRef<Path>) -> Result<Image<u16>> {
    let path = path.as_ref();
    let (w, h, c, depth, data) = decode_png(path)?;
    if depth != 16 {
        return Err(VisionError::PngFormat {
            path: path.to_path_buf(),
            expected: "a 16-bit PNG".into(),
            found: format!("{depth}-bit samples"),
        });
    }
    Image::from_vec(w, h, c, data)
}

/// Writes `bytes` to `path` atomically (temporary file in the same folder, then rename).
pub(crate) fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> Result<()>,
) -> Result<()> {
    let file_name = path.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{file_name}.tmp{}", std::process::id()));
    let file = File::create(&tmp).map_err(|e| io_err(&tmp, e))?;
    let mut w = BufWriter::new(file);
    let res = write(&mut w).and_then(|_| w.flush().map_err(|e| io_err(&tmp, e)));
    drop(w);
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, path).map_err(|e| io_err(path, e))
}

fn write_png_bytes(
    path: &Path,
    w: usize,
    h: usize,
    c: usize,
    depth: png::BitDepth,
    bytes: &[u8],
) -> Result<()> {
    write_atomic(path, |out| {
        let mut enc = png::Encoder::new(out, w as u32, h as u32);
        enc.set_color(if c == 3 { png::ColorType::Rgb } else { png::ColorType::Grayscale });
        enc.set_depth(depth);
        let mut writer = enc.write_header().map_err(|e| png_err(path, e))?;
        writer.write_image_data(bytes).map_err(|e| png_err(path, e))?;
        writer.finish().map_err(|e| png_err(path, e))
    })
}

/// Writes an 8-bit grey or RGB PNG (atomically).
pub fn write_png_u8(img: &Image<u8>, path: impl AsRef<Path>) -> Result<()> {
    write_png_bytes(path.as_ref(), img.width, img.height, img.channels, png::BitDepth::Eight, &img.data)
}

/// Writes a 16-bit grey or RGB PNG (atomically).
pub fn write_png_u16(img: &Image<u16>, path: impl AsRef<Path>) -> Result<()> {
    let bytes: Vec<u8> = img.data.iter().flat_map(|v| v.to_be_bytes()).collect();
    write_png_bytes(path.as_ref(), img.width, img.height, img.channels, png::BitDepth::Sixteen, &bytes)
}

/// Reads a PFM file (`Pf` grey or `PF` RGB). A negative scale means little-endian, positive
/// big-endian; rows are stored bottom to top (Middlebury's convention) and returned top to bottom.
pub fn read_pfm(path: impl AsRef<Path>) -> Result<Image<f32>> {
    let path = path.as_ref();
    let mut bytes = Vec::new();
    File::open(path).and_then(|mut f| f.read_to_end(&mut bytes)).map_err(|e| io_err(path, e))?;
    let bad = |m: String| VisionError::Pfm { path: path.to_path_buf(), message: m };
    // Header: three whitespace-separated tokens after the magic, then exactly one whitespace byte.
    let mut pos = 0usize;
    let mut tokens = Vec::new();
    while tokens.len() < 4 {
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos || pos - start > 64 {
            return Err(bad(format!(
                "header ends after {} of 4 fields (magic, width, height, scale)",
                tokens.len()
            )));
        }
        tokens.push(String::from_utf8_lossy(&bytes[start..pos]).into_owned());
    }
    if pos >= bytes.len() {
        return Err(bad("no data after the header".into()));
    }
    pos += 1; // the single whitespace byte after the scale
    let channels = match tokens[0].as_str() {
        "Pf" => 1,
        "PF" => 3,
        m => return Err(bad(format!("magic `{m}`, expected `Pf` or `PF`"))),
    };
    let width: usize =
        tokens[1].parse().ok().filter(|&w| w > 0).ok_or_else(|| bad(format!("width `{}`", tokens[1])))?;
    let height: usize =
        tokens[2].parse().ok().filter(|&h| h > 0).ok_or_else(|| bad(format!("height `{}`", tokens[2])))?;
    let scale: f64 = tokens[3]
        .parse()
        .ok()
        .filter(|s: &f64| s.is_finite() && *s != 0.0)
        .ok_or_else(|| bad(format!("scale `{}`, expected a non-zero number", tokens[3])))?;
    let little = scale < 0.0;
    let n = width
        .checked_mul(height)
        .and_then(|v| v.checked_mul(channels))
        .ok_or_else(|| bad("size overflows".into()))?;
    let need = n.checked_mul(4).ok_or_else(|| bad("size overflows".into()))?;
    if bytes.len() - pos < need {
        return Err(bad(format!("{} data bytes, expected {need}", bytes.len() - pos)));
    }
    let body = &bytes[pos..pos + need];
    let mut data = vec![0f32; n];
    let row = width * channels;
    for y in 0..height {
        let src_row = height - 1 - y;
        for i in 0..row {
            let k = (src_row * row + i) * 4;
            let b = [body[k], body[k + 1], body[k + 2], body[k + 3]];
            data[y * row + i] = if little { f32::from_le_bytes(b) } else { f32::from_be_bytes(b) };
        }
    }
    Image::from_vec(width, height, channels, data)
}

/// Writes a PFM file: little-endian (scale −1), rows bottom to top (atomically).
pub fn write_pfm(img: &Image<f32>, path: impl AsRef<Path>) -> Result<()> {
    let path = path.as_ref();
    write_atomic(path, |out| {
        let magic = if img.channels == 3 { "PF" } else { "Pf" };
        let mut bytes = format!("{magic}\n{} {}\n-1\n", img.width, img.height).into_bytes();
        bytes.reserve(img.data.len() * 4);
        for y in (0..img.height).rev() {
            for v in img.row(y) {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        out.write_all(&bytes).map_err(|e| io_err(path, e))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_rgb(w: usize, h: usize, seed: u64) -> Image<u8> {
        let mut rng = crate::test_rng::xorshift(seed);
        let mut next = move || rng() as u8;
        Image::from_vec(w, h, 3, (0..w * h * 3).map(|_| next()).collect()).unwrap()
    }

    /// Every level's grey row gives the bits of the formula, every byte value in every channel.
    #[test]
    fn gray_row_is_the_opencv_formula_at_every_level() {
        let rgb: Vec<u8> = (0..3 * 256 * 7).map(|i| ((i * 37 + i / 768 * 11) % 256) as u8).collect();
        let want: Vec<u8> = rgb
            .chunks_exact(3)
            .map(|p| ((p[0] as u32 * 4899 + p[1] as u32 * 9617 + p[2] as u32 * 1868 + (1 << 13)) >> 14) as u8)
            .collect();
        for level in simd::levels() {
            let mut got = vec![0u8; want.len()];
            gray_row_at(level, &rgb, &mut got);
            assert_eq!(got, want, "level {level}");
        }
    }

    /// The spans of [`Image::gray_spans_into`] hold `to_gray`'s values, every other pixel what
    /// the buffer held; a buffer of another shape is replaced; a grey image's spans are copied.
    #[test]
    fn gray_spans_are_to_gray_inside_and_untouched_outside() {
        let (w, h) = (53, 9);
        let rgb = random_rgb(w, h, 77);
        let grey = rgb.to_gray();
        let spans: Vec<(u32, u32)> =
            vec![(0, 53), (3, 40), (0, 0), (52, 53), (10, 60), (7, 3), (20, 21), (0, 1), (1, 52)];
        let mut out = Image::filled(w, h, 1, 201u8);
        rgb.gray_spans_into(&spans, &mut out);
        for (y, &(a, b)) in spans.iter().enumerate() {
            let (a, b) = ((a as usize).min(w), (b as usize).min(w));
            for x in 0..w {
                let want = if (a..b).contains(&x) { grey.get(x, y, 0) } else { 201 };
                assert_eq!(out.get(x, y, 0), want, "({x}, {y})");
            }
        }
        let mut other = Image::filled(4, 4, 3, 1u8);
        rgb.gray_spans_into(&vec![(0, w as u32); h], &mut other);
        assert_eq!(other, grey);
        let mut copy = Image::default();
        grey.gray_spans_into(&vec![(0, w as u32); h], &mut copy);
        assert_eq!(copy, grey);
    }
}
