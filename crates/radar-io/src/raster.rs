//! Image files of 2-D float grids (Cartesian scans): NumPy `.npy` (`<f4`, C order) and
//! 16-bit greyscale PNG.

use std::path::Path;

use ndarray::{Array2, ArrayD, IxDyn};

use crate::error::{IoError, Result};
use crate::polar::write_atomically;

const NPY_MAGIC: &[u8] = b"\x93NUMPY";

/// Reads a little-endian float32 `.npy` file (format v1, v2 or v3, C order) of any rank.
pub fn read_npy_f32(path: impl AsRef<Path>) -> Result<ArrayD<f32>> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| IoError::io(path, e))?;
    parse_npy_f32(&bytes, path)
}

/// Reads a 2-D little-endian float32 `.npy` file; a trailing axis of length 1, as in the
/// SDK's `(w, w, 1)` images, is dropped.
pub fn read_npy_f32_2d(path: impl AsRef<Path>) -> Result<Array2<f32>> {
    let path = path.as_ref();
    let mut a = read_npy_f32(path)?;
    if a.ndim() == 3 && a.shape()[2] == 1 {
        a = a.index_axis_move(ndarray::Axis(2), 0);
    }
    let shape = a.shape().to_vec();
    a.into_dimensionality().map_err(|_| IoError::BadScan {
        path: path.to_path_buf(),
        reason: format!("expected a 2-D array, found shape {shape:?}"),
    })
}

/// Decodes `.npy` bytes holding `<f4` data; `source` names them in errors.
pub fn parse_npy_f32(bytes: &[u8], source: &Path) -> Result<ArrayD<f32>> {
    let bad = |reason: String| IoError::Parse {
        path: source.to_path_buf(),
        line: 1,
        reason: format!("not a float32 .npy file: {reason}"),
    };
    if bytes.len() < 10 || &bytes[..6] != NPY_MAGIC {
        return Err(bad("missing the \\x93NUMPY signature".into()));
    }
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10usize),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => return Err(bad(format!("unsupported format version {v}"))),
    };
    let header = bytes
        .get(start..start.saturating_add(header_len))
        .ok_or_else(|| bad("header is truncated".into()))?;
    let header = std::str::from_utf8(header).map_err(|_| bad("header is not text".into()))?;
    let descr = dict_value(header, "descr").ok_or_else(|| bad("no `descr`".into()))?;
    let descr = descr.trim().trim_matches(|c| c == '\'' || c == '"');
    if descr != "<f4" {
        return Err(bad(format!("dtype `{descr}`, expected `<f4`")));
    }
    let fortran =
        dict_value(header, "fortran_order").ok_or_else(|| bad("no `fortran_order`".into()))?;
    if fortran.trim() != "False" {
        return Err(bad("Fortran order is not supported".into()));
    }
    let shape_text = dict_value(header, "shape").ok_or_else(|| bad("no `shape`".into()))?;
    let shape: Vec<usize> = shape_text
        .trim()
        .trim_start_matches('(')
        .trim_end_matches(')')
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| bad(format!("bad shape `{shape_text}`")))?;
    let count = shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| bad("shape overflows".into()))?;
    let data = &bytes[start + header_len..];
    if Some(data.len()) != count.checked_mul(4) {
        return Err(bad(format!(
            "{} data bytes for shape {shape:?} ({count} float32 values)",
            data.len()
        )));
    }
    let values: Vec<f32> = data
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    ArrayD::from_shape_vec(IxDyn(&shape), values).map_err(|e| bad(e.to_string()))
}

/// The text after `'key':` in a NumPy header dict, up to the next top-level comma.
fn dict_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let at = header
        .find(&format!("'{key}'"))
        .or_else(|| header.find(&format!("\"{key}\"")))?;
    let rest = &header[at + key.len() + 2..];
    let rest = rest.trim_start().strip_prefix(':')?;
    let mut depth = 0i32;
    for (k, ch) in rest.char_indices() {
        match ch {
            '(' | '[' => depth += 1,
            ')' | ']' => depth -= 1,
            ',' | '}' if depth == 0 => return Some(&rest[..k]),
            _ => {}
        }
    }
    Some(rest)
}

/// Encodes a 2-D float32 array as `.npy` v1.0 bytes (`<f4`, C order), as NumPy writes them.
pub fn npy_f32_bytes(image: &Array2<f32>) -> Vec<u8> {
    let (rows, cols) = image.dim();
    let mut header =
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    // magic (6) + version (2) + length (2) + header + '\n' must be a multiple of 64
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + 4 * rows * cols);
    out.extend_from_slice(NPY_MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in image.iter() {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Writes a 2-D float32 array as a `.npy` file, atomically.
pub fn write_npy_f32(path: impl AsRef<Path>, image: &Array2<f32>) -> Result<()> {
    write_atomically(path.as_ref(), &npy_f32_bytes(image))
}

/// Encodes a 2-D array of values in [0, 1] as a 16-bit greyscale PNG:
/// `clip(round_half_even(v * 65535), 0, 65535)` (NaN becomes 0), like the golden images.
pub fn png16_bytes(image: &Array2<f32>) -> Result<Vec<u8>> {
    let (rows, cols) = image.dim();
    let mut data = Vec::with_capacity(rows * cols * 2);
    for &v in image.iter() {
        let q = (v as f64 * 65535.0).round_ties_even().clamp(0.0, 65535.0);
        let q = if q.is_nan() { 0 } else { q as u16 };
        data.extend_from_slice(&q.to_be_bytes());
    }
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, cols as u32, rows as u32);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Sixteen);
        let mut w = enc
            .write_header()
            .map_err(|e| IoError::InvalidArgument(format!("PNG header: {e}")))?;
        w.write_image_data(&data)
            .map_err(|e| IoError::InvalidArgument(format!("PNG data: {e}")))?;
    }
    Ok(out)
}

/// Writes a 2-D array of values in [0, 1] as a 16-bit greyscale PNG ([`png16_bytes`]),
/// atomically.
pub fn write_png16(path: impl AsRef<Path>, image: &Array2<f32>) -> Result<()> {
    write_atomically(path.as_ref(), &png16_bytes(image)?)
}

/// Reads a 16-bit greyscale PNG as raw `u16` values (rows x cols).
pub fn read_png16(path: impl AsRef<Path>) -> Result<Array2<u16>> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| IoError::io(path, e))?;
    let png_err = |reason: String| IoError::Png {
        path: path.to_path_buf(),
        reason,
    };
    let mut decoder = png::Decoder::new(std::io::Cursor::new(&bytes));
    decoder.set_transformations(png::Transformations::IDENTITY);
    let mut reader = decoder.read_info().map_err(|e| png_err(e.to_string()))?;
    let (color, depth) = reader.output_color_type();
    if color != png::ColorType::Grayscale || depth != png::BitDepth::Sixteen {
        return Err(png_err(format!(
            "expected 16-bit greyscale, found {color:?} with {} bits",
            depth as u8
        )));
    }
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let frame = reader
        .next_frame(&mut buf)
        .map_err(|e| png_err(e.to_string()))?;
    let (w, h) = (frame.width as usize, frame.height as usize);
    let values: Vec<u16> = buf[..w * h * 2]
        .chunks_exact(2)
        .map(|c| u16::from_be_bytes([c[0], c[1]]))
        .collect();
    Array2::from_shape_vec((h, w), values).map_err(|e| png_err(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_round_trip_and_alignment() {
        let a = Array2::from_shape_fn((3, 5), |(i, j)| i as f32 * 10.0 + j as f32 / 7.0);
        let bytes = npy_f32_bytes(&a);
        let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + header_len) % 64, 0);
        let back = parse_npy_f32(&bytes, Path::new("a.npy")).unwrap();
        assert_eq!(back.shape(), &[3, 5]);
        assert_eq!(back.into_dimensionality::<ndarray::Ix2>().unwrap(), a);
    }

    #[test]
    fn npy_rejects_other_dtypes_and_truncation() {
        let a = Array2::<f32>::zeros((2, 2));
        let bytes = npy_f32_bytes(&a);
        let p = Path::new("b.npy");
        let msg = parse_npy_f32(&bytes[..bytes.len() - 1], p)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("b.npy") && msg.contains("data bytes"), "{msg}");
        let f8 = String::from_utf8_lossy(&bytes).replace("<f4", "<f8");
        assert!(parse_npy_f32(f8.as_bytes(), p).is_err());
        assert!(parse_npy_f32(b"not numpy", p).is_err());
    }

    #[test]
    fn png16_round_trip_rounds_half_to_even() {
        let a = Array2::from_shape_vec((1, 4), vec![0.0f32, 1.0, 2.0, -1.0]).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.png");
        write_png16(&p, &a).unwrap();
        let back = read_png16(&p).unwrap();
        assert_eq!(back.as_slice().unwrap(), &[0, 65535, 65535, 0]);
    }
}
