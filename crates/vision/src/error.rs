//! The errors of the matcher and the template loader. Each message names the offending value and what is allowed.

use std::path::PathBuf;

/// Why a match or a template load could not be carried out. "Not found" is NOT an error: it is a
/// [`MatchResult`](crate::MatchResult) with `found == false` and a reason.
#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    /// The template does not fit inside the image, so no window position exists.
    #[error(
        "template {template_w} x {template_h} px is larger than the image {image_w} x {image_h} px: the template's \
         width must be <= {image_w} and its height <= {image_h}"
    )]
    TemplateLargerThanImage { template_w: u32, template_h: u32, image_w: u32, image_h: u32 },
    /// The image is larger than the matcher's working buffers are sized for.
    #[error("image {width} x {height} px is too large: width and height must each be <= {max}")]
    ImageTooLarge { width: u32, height: u32, max: u32 },
    /// The image is too small for the noise estimate (it needs pixel pairs along both axes).
    #[error("image {width} x {height} px is too small for the noise estimate: width and height must each be >= {min}")]
    TooSmallForNoise { width: u32, height: u32, min: u32 },
    /// The image or the template has no pixels.
    #[error("{what} is empty ({width} x {height} px): width and height must both be >= 1")]
    Empty { what: &'static str, width: u32, height: u32 },
    /// All template pixels have the same value, so its normalised cross-correlation is undefined everywhere.
    #[error(
        "template {width} x {height} px is flat (every pixel = {value}, zero variance): NCC needs a template with \
         at least two different pixel values"
    )]
    FlatTemplate { width: u32, height: u32, value: u16 },
    /// A template file decoded to something other than 8- or 16-bit greyscale.
    #[error(
        "template file {path} has colour type {color_type}: only 8-bit (L8) or 16-bit (L16) greyscale without \
         alpha is accepted; convert it to greyscale first"
    )]
    NotGreyscale { path: PathBuf, color_type: String },
    /// A template file is missing, unreadable, or not a decodable image.
    #[error("template file {path} cannot be read as a PNG/TIFF image: {source}")]
    Unreadable {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    /// An NCC map handed to [`peaks_from_map`](crate::peaks_from_map) holds NaN or an infinity.
    #[error("NCC map value at ({x}, {y}) is {value}: every score must be a finite number (normally in [-1, 1])")]
    NonFiniteScore { x: u32, y: u32, value: f32 },
    /// A [`MatchConfig`](crate::MatchConfig) field is out of range.
    #[error("MatchConfig.{field} = {value} is out of range: allowed {allowed}")]
    InvalidConfig { field: &'static str, value: String, allowed: &'static str },
}
