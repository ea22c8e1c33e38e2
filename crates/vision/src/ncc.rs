//! Zero-mean normalised cross-correlation over every valid window position, by FFT (numerator) and
//! summed-area tables (the window sums of the denominator).
//!
//! For a template `T` (`w x h`, `n = w h` pixels, mean `t̄`) and an image `I`, the score at window position
//! `(u, v)` (the template's top-left corner) is
//!
//! ```text
//!            Σ (I(u+x, v+y) - Ī(u,v)) (T(x,y) - t̄)              Σ I(u+x, v+y) T'(x,y)
//! ncc(u,v) = ------------------------------------------  =  ---------------------------------
//!            sqrt( Σ (I - Ī(u,v))² · Σ (T - t̄)² )             sqrt( D_I(u,v) · Σ T'² )
//! ```
//!
//! with `T' = T - t̄` and `D_I = Σ I² - (Σ I)² / n` over the window. The numerator needs no window mean because
//! `Σ T' = 0`; it is one circular cross-correlation of the image with `T'`, computed as
//! `IFFT(FFT(I) · conj(FFT(T')))` on an FFT grid at least as large as the image (the valid windows never wrap).
//! Image and template share one complex forward FFT (image in the real part, template in the imaginary part,
//! separated by Hermitian symmetry), so a match costs two 2-D FFTs. The image's global mean is subtracted first
//! (it leaves the numerator unchanged because `Σ T' = 0`) so that the f64 FFT works on the zero-mean signal.
//!
//! `D_I` comes from integer summed-area tables of `I` and `I²` (u64, wrapping: window differences are exact as
//! long as a window's true sum fits in 64 bits) and `n Σ I² - (Σ I)²` is formed in u128, so a flat window is
//! recognised exactly (`D_I == 0`) and scores 0 instead of NaN.

use crate::{Gray16, VisionError};
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// The NCC over all valid positions: `w = image_w - template_w + 1` columns, `h = image_h - template_h + 1` rows.
pub(crate) struct NccMap {
    pub w: usize,
    pub h: usize,
    /// Row-major scores in [-1, 1].
    pub data: Vec<f64>,
}

impl NccMap {
    pub fn at(&self, x: usize, y: usize) -> f64 {
        self.data[y * self.w + x]
    }
}

/// Rejects empty inputs, a template that does not fit, and a flat (zero-variance) template.
pub(crate) fn check_inputs(image: &Gray16, template: &Gray16) -> Result<(), VisionError> {
    let (iw, ih) = image.dimensions();
    let (tw, th) = template.dimensions();
    if iw == 0 || ih == 0 {
        return Err(VisionError::Empty { what: "image", width: iw, height: ih });
    }
    if tw == 0 || th == 0 {
        return Err(VisionError::Empty { what: "template", width: tw, height: th });
    }
    if iw > crate::MAX_IMAGE_SIDE || ih > crate::MAX_IMAGE_SIDE {
        return Err(VisionError::ImageTooLarge { width: iw, height: ih, max: crate::MAX_IMAGE_SIDE });
    }
    if tw > iw || th > ih {
        return Err(VisionError::TemplateLargerThanImage { template_w: tw, template_h: th, image_w: iw, image_h: ih });
    }
    let first = template.as_raw()[0];
    if template.as_raw().iter().all(|&p| p == first) {
        return Err(VisionError::FlatTemplate { width: tw, height: th, value: first });
    }
    Ok(())
}

/// Smallest length >= `n` whose only prime factors are 2, 3 and 5 (fast for rustfft).
fn fast_len(n: usize) -> usize {
    let mut m = n.max(1);
    loop {
        let mut r = m;
        for p in [2, 3, 5] {
            while r.is_multiple_of(p) {
                r /= p;
            }
        }
        if r == 1 {
            return m;
        }
        m += 1;
    }
}

/// Transposes `src` (`rows` rows of `cols`) into `dst` (`cols` rows of `rows`), in cache-friendly blocks.
fn transpose(src: &[Complex<f64>], dst: &mut [Complex<f64>], rows: usize, cols: usize) {
    const B: usize = 32;
    for r0 in (0..rows).step_by(B) {
        for c0 in (0..cols).step_by(B) {
            for r in r0..(r0 + B).min(rows) {
                for c in c0..(c0 + B).min(cols) {
                    dst[c * rows + r] = src[r * cols + c];
                }
            }
        }
    }
}

struct Plans {
    row_fwd: Arc<dyn Fft<f64>>,
    col_fwd: Arc<dyn Fft<f64>>,
    row_inv: Arc<dyn Fft<f64>>,
    col_inv: Arc<dyn Fft<f64>>,
    scratch: Vec<Complex<f64>>,
}

impl Plans {
    fn new(fw: usize, fh: usize) -> Self {
        let mut planner = FftPlanner::<f64>::new();
        let row_fwd = planner.plan_fft_forward(fw);
        let col_fwd = planner.plan_fft_forward(fh);
        let row_inv = planner.plan_fft_inverse(fw);
        let col_inv = planner.plan_fft_inverse(fh);
        let len = [&row_fwd, &col_fwd, &row_inv, &col_inv].iter().map(|f| f.get_inplace_scratch_len()).max();
        let scratch = vec![Complex::new(0.0, 0.0); len.unwrap_or(0)];
        Plans { row_fwd, col_fwd, row_inv, col_inv, scratch }
    }
}

/// The zero-mean NCC map of `template` over `image` (inputs must have passed [`check_inputs`]).
pub(crate) fn ncc_fft(image: &Gray16, template: &Gray16) -> NccMap {
    let (iw, ih) = (image.width() as usize, image.height() as usize);
    let (tw, th) = (template.width() as usize, template.height() as usize);
    let (mw, mh) = (iw - tw + 1, ih - th + 1);
    let n = (tw * th) as f64;

    // Zero-mean template T' and its energy.
    let t_mean = template.as_raw().iter().map(|&p| p as f64).sum::<f64>() / n;
    let t_energy: f64 = template.as_raw().iter().map(|&p| (p as f64 - t_mean).powi(2)).sum();
    let i_mean = image.as_raw().iter().map(|&p| p as f64).sum::<f64>() / (iw * ih) as f64;

    // One packed forward FFT: image (minus its mean) real, T' imaginary.
    let (fw, fh) = (fast_len(iw), fast_len(ih));
    let mut plans = Plans::new(fw, fh);
    let mut z = vec![Complex::new(0.0, 0.0); fw * fh];
    for (y, row) in image.as_raw().chunks_exact(iw).enumerate() {
        for (x, &p) in row.iter().enumerate() {
            z[y * fw + x].re = p as f64 - i_mean;
        }
    }
    for (y, row) in template.as_raw().chunks_exact(tw).enumerate() {
        for (x, &p) in row.iter().enumerate() {
            z[y * fw + x].im = p as f64 - t_mean;
        }
    }
    plans.row_fwd.process_with_scratch(&mut z, &mut plans.scratch);
    let mut zt = vec![Complex::new(0.0, 0.0); fw * fh];
    transpose(&z, &mut zt, fh, fw);
    plans.col_fwd.process_with_scratch(&mut zt, &mut plans.scratch);

    // Spectrum layout now: zt[kx * fh + ky]. Separate F_I and F_T by Hermitian symmetry and form
    // F_I · conj(F_T) into `z` (same transposed layout).
    for kx in 0..fw {
        let nkx = (fw - kx) % fw;
        for ky in 0..fh {
            let nky = (fh - ky) % fh;
            let a = zt[kx * fh + ky];
            let b = zt[nkx * fh + nky].conj();
            let fi = (a + b) * 0.5;
            // (a - b) / (2i) = -i (a - b) / 2
            let d = (a - b) * 0.5;
            let ft = Complex::new(d.im, -d.re);
            z[kx * fh + ky] = fi * ft.conj();
        }
    }
    plans.col_inv.process_with_scratch(&mut z, &mut plans.scratch);
    transpose(&z, &mut zt, fw, fh);
    plans.row_inv.process_with_scratch(&mut zt, &mut plans.scratch);
    let norm = 1.0 / (fw * fh) as f64;

    // Summed-area tables of I and I² (u64, wrapping), (iw+1) x (ih+1) with a zero first row and column.
    let sw = iw + 1;
    let mut s1 = vec![0u64; sw * (ih + 1)];
    let mut s2 = vec![0u64; sw * (ih + 1)];
    for (y, row) in image.as_raw().chunks_exact(iw).enumerate() {
        let (mut r1, mut r2) = (0u64, 0u64);
        for (x, &p) in row.iter().enumerate() {
            r1 = r1.wrapping_add(p as u64);
            r2 = r2.wrapping_add(p as u64 * p as u64);
            let i = (y + 1) * sw + x + 1;
            s1[i] = s1[i - sw].wrapping_add(r1);
            s2[i] = s2[i - sw].wrapping_add(r2);
        }
    }
    let win = |s: &[u64], u: usize, v: usize| -> u64 {
        let (a, b) = (v * sw + u, (v + th) * sw + u);
        s[b + tw].wrapping_sub(s[a + tw]).wrapping_sub(s[b]).wrapping_add(s[a])
    };

    let nn = (tw * th) as u128;
    let mut data = vec![0.0f64; mw * mh];
    for v in 0..mh {
        for u in 0..mw {
            let w1 = win(&s1, u, v) as u128;
            let w2 = win(&s2, u, v) as u128;
            let nd = nn * w2 - w1 * w1; // n · D_I, exact; >= 0 by Cauchy-Schwarz
            if nd == 0 {
                continue; // flat window: no information, score 0
            }
            let d_i = nd as f64 / n;
            let num = zt[v * fw + u].re * norm;
            data[v * mw + u] = (num / (d_i * t_energy).sqrt()).clamp(-1.0, 1.0);
        }
    }
    NccMap { w: mw, h: mh, data }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_len_is_5_smooth_and_minimal() {
        assert_eq!(fast_len(512), 512);
        assert_eq!(fast_len(7), 8);
        assert_eq!(fast_len(11), 12);
        assert_eq!(fast_len(1), 1);
        assert_eq!(fast_len(97), 100);
    }

    #[test]
    fn transpose_moves_every_element() {
        let src: Vec<Complex<f64>> = (0..12).map(|i| Complex::new(i as f64, 0.0)).collect();
        let mut dst = vec![Complex::new(0.0, 0.0); 12];
        transpose(&src, &mut dst, 3, 4); // 3 rows of 4
        assert_eq!(dst[0].re, 0.0);
        assert_eq!(dst[1].re, 4.0); // dst row 0 = src column 0: 0, 4, 8
        assert_eq!(dst[2].re, 8.0);
        assert_eq!(dst[3].re, 1.0);
        assert_eq!(dst[11].re, 11.0);
    }
}
