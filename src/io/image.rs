//! The one image type of the baker: RGBA f32, row y = 0 first. Light maps (RGB = E/π,
//! A = 1 where geometry covers the texel), references, environment maps written for tests
//! and rendered previews (A = 1 where a surface was drawn) are all an [`Image`]; EXR and PNG
//! read and write it.

/// An RGBA f32 image, rows from the top (y = 0) down, four floats a pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<f32>,
}

impl Image {
    /// A `width × height` image of `rgba` (four floats a pixel).
    ///
    /// # Panics
    /// When `rgba` does not hold exactly `4 · width · height` floats (a programming error).
    pub fn new(width: u32, height: u32, rgba: Vec<f32>) -> Self {
        assert_eq!(
            rgba.len(),
            4 * width as usize * height as usize,
            "an RGBA image of {width}x{height} holds {} floats",
            4 * width as usize * height as usize
        );
        Self {
            width,
            height,
            rgba,
        }
    }

    /// Pixel (x, y) as [r, g, b, a].
    pub fn texel(&self, x: u32, y: u32) -> [f32; 4] {
        let i = 4 * (y * self.width + x) as usize;
        [
            self.rgba[i],
            self.rgba[i + 1],
            self.rgba[i + 2],
            self.rgba[i + 3],
        ]
    }

    /// Pixels whose alpha is positive: a light map's covered texels, a picture's drawn ones.
    pub fn covered_texels(&self) -> usize {
        self.rgba.chunks_exact(4).filter(|p| p[3] > 0.0).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texels_are_row_major_from_the_top() {
        let image = Image::new(2, 2, (0..16).map(|i| i as f32).collect());
        assert_eq!(image.texel(1, 0), [4.0, 5.0, 6.0, 7.0]);
        assert_eq!(image.texel(0, 1), [8.0, 9.0, 10.0, 11.0]);
        assert_eq!(image.covered_texels(), 4);
        let mut half = image.clone();
        half.rgba[3] = 0.0;
        half.rgba[15] = 0.0;
        assert_eq!(half.covered_texels(), 2);
    }

    #[test]
    #[should_panic(expected = "holds 16 floats")]
    fn a_wrong_length_is_a_programming_error() {
        Image::new(2, 2, vec![0.0; 15]);
    }
}
